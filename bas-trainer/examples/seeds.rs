//! Pendulum BAS-LSPI across training seeds: success at 10 N and 20 N, mean force.
//! `cargo run --release -p bas-trainer --example seeds -- [episodes] [seeds] [algo]`
use bas_runtime::{Controller, Policy};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::{train_random, Algo, TrainConfig};
use firmware_sim::closed_loop::{run, LoopConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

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
