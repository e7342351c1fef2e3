//! Pendulum BAS-LSPI across training seeds: success at 10 N and 20 N, mean force.
//! `cargo run --release -p bas-trainer --example seeds -- [episodes] [seeds] [algo] [controller]`
//! (`FROM_REST=1` starts every test episode at (0, 0) instead of the plant's random start).
use bas_runtime::{Controller, Policy};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::{train_random, Algo, TrainConfig};
use firmware_sim::closed_loop::{run, LoopConfig};
use firmware_sim::plants::{build, Domain, Outcome, Plant, PlantConfig, PlantSpec};

/// The plant with every test episode started at the equilibrium (0, 0), to see how much
/// the start-state spread matters.
struct FromRest(Box<dyn Plant>);
impl Plant for FromRest {
    fn spec(&self) -> PlantSpec {
        self.0.spec()
    }
    fn training_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        self.0.training_start(rng, out)
    }
    fn test_start(&self, _rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        out.iter_mut().for_each(|x| *x = 0.0)
    }
    fn step(&self, s: &[f64], a: &[f64], rng: &mut dyn rand::RngCore, n: &mut [f64]) -> Outcome {
        self.0.step(s, a, rng, n)
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).map_or(1000, |s| s.parse().unwrap());
    let seeds: u64 = args.get(2).map_or(10, |s| s.parse().unwrap());
    let algo: Algo = args.get(3).map_or(Algo::Lspi, |s| s.parse().unwrap());
    let ctl: ControllerChoice = args
        .get(4)
        .map_or(ControllerChoice::Bas, |s| s.parse().unwrap());
    for seed in 0..seeds {
        let cfg = TrainConfig::new(Domain::Pendulum, algo, ctl);
        let t = train_random(&cfg, episodes, seed, &indicatif::ProgressBar::hidden()).unwrap();
        let mut line = format!("seed {seed}:");
        for noise in [10.0, 20.0] {
            let plant = build(
                Domain::Pendulum,
                &PlantConfig {
                    noise: Some(noise),
                    period: None,
                },
            )
            .unwrap();
            let plant: Box<dyn Plant> = if std::env::var_os("FROM_REST").is_some() {
                Box::new(FromRest(plant))
            } else {
                plant
            };
            let mut c = Controller::new(Policy::new_checked(&t.blob).unwrap());
            let r = run(
                plant.as_ref(),
                &mut c,
                &LoopConfig {
                    episodes: 100,
                    seed: 77,
                    ..LoopConfig::default()
                },
            )
            .unwrap();
            line += &format!(
                " {noise} N: {:.2} |F| {:.2};",
                r.success_rate, r.mean_abs_action[0]
            );
        }
        println!(
            "{line} iters {:?}",
            t.report.lspi.as_ref().map(|l| l.iterations)
        );
    }
}
