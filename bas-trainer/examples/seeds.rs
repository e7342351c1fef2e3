//! Pendulum policies across training seeds: success at 10 N and 20 N, mean force.
//!
//! `cargo run --release -p bas-trainer --example seeds -- [episodes] [seeds] [algo] [controller]`
//! (defaults 1000 10 lspi bas). Knobs, for studying what makes a policy robust:
//! `RIDGE=x` (ridge per sample, default the trainer's), `START=w` (training episodes start
//! with theta and theta_dot uniform in [-w, w], default the plant's 0.2), `TESTS=n` (test
//! episodes per noise level, default 100), `FROM_REST=1` (test episodes start at (0, 0)),
//! `MIRROR=1` (learn from the samples and their mirror images, `train --mirror`),
//! `RBF=gaussian|distance SIGMA=s` (another radial function and width on the paper's
//! 3x3x3 grid, `TrainConfig::set_rbf`).
//! Seeds run in parallel; the last two lines summarise each noise level.
use bas_runtime::{Controller, Policy, RbfKernel};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::{samples, train, LearnerKind, TrainConfig};
use firmware_sim::closed_loop::{run, LoopConfig};
use firmware_sim::plants::{build, Domain, Outcome, Plant, PlantConfig, PlantSpec};
use rayon::prelude::*;

/// The pendulum with other start distributions: training starts uniform in
/// `[-train_start, train_start]^2` when given, test starts at rest when `from_rest`.
struct Starts {
    plant: Box<dyn Plant>,
    train_start: Option<f64>,
    from_rest: bool,
}

impl Plant for Starts {
    fn spec(&self) -> PlantSpec {
        self.plant.spec()
    }
    fn training_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        use rand::Rng;
        match self.train_start {
            Some(w) => out.iter_mut().for_each(|x| *x = rng.random_range(-w..=w)),
            None => self.plant.training_start(rng, out),
        }
    }
    fn test_start(&self, rng: &mut dyn rand::RngCore, out: &mut [f64]) {
        if self.from_rest {
            out.iter_mut().for_each(|x| *x = 0.0)
        } else {
            self.plant.test_start(rng, out)
        }
    }
    fn step(&self, s: &[f64], a: &[f64], rng: &mut dyn rand::RngCore, n: &mut [f64]) -> Outcome {
        self.plant.step(s, a, rng, n)
    }
}

fn env<T: std::str::FromStr>(key: &str) -> Option<T> {
    let v = std::env::var(key).ok()?;
    Some(
        v.parse()
            .unwrap_or_else(|_| panic!("{key}={v}: not a number")),
    )
}

fn pendulum(noise: f64, train_start: Option<f64>) -> Starts {
    let config = PlantConfig {
        noise: Some(noise),
        period: None,
    };
    Starts {
        plant: build(Domain::Pendulum, &config).expect("pendulum"),
        train_start,
        from_rest: std::env::var_os("FROM_REST").is_some(),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let episodes: usize = args.get(1).map_or(1000, |s| s.parse().unwrap());
    let seeds: u64 = args.get(2).map_or(10, |s| s.parse().unwrap());
    let algo: LearnerKind = args
        .get(3)
        .map_or(LearnerKind::Lspi, |s| s.parse().unwrap());
    let ctl: ControllerChoice = args
        .get(4)
        .map_or(ControllerChoice::Bas, |s| s.parse().unwrap());
    let tests: usize = env("TESTS").unwrap_or(100);
    let train_start: Option<f64> = env("START");
    let noises = [10.0, 20.0];
    // (seed, (success, mean |F|) per noise level, LSPI iterations)
    type Row = (u64, Vec<(f64, f64)>, Option<usize>);
    let rows: Vec<Row> = (0..seeds)
        .into_par_iter()
        .map(|seed| {
            let mut cfg = TrainConfig::paper(Domain::Pendulum, algo, ctl).unwrap();
            if let Some(r) = env("RIDGE") {
                cfg.problem.learner.set_ridge(r);
            }
            let source = pendulum(10.0, train_start);
            let set = cfg.action_set().unwrap();
            cfg.mirror = std::env::var_os("MIRROR").is_some();
            if let Ok(k) = std::env::var("RBF") {
                let kernel = match k.as_str() {
                    "gaussian" => RbfKernel::Gaussian,
                    "distance" => RbfKernel::Distance,
                    _ => panic!("RBF={k}: gaussian or distance"),
                };
                cfg.set_rbf(kernel, env("SIGMA").unwrap_or(1.0)).unwrap();
            }
            let data = samples::collect(&source, episodes, &set, seed);
            let t = train(&data, &cfg, &bas_trainer::progress::Silent).unwrap();
            let results = noises
                .iter()
                .map(|&noise| {
                    let mut c = Controller::new(Policy::new_checked(&t.blob).unwrap());
                    let loop_cfg = LoopConfig {
                        episodes: tests,
                        seed: 77,
                        ..LoopConfig::default()
                    };
                    let r = run(&pendulum(noise, None), &mut c, &loop_cfg).unwrap();
                    (r.success_rate, r.mean_abs_action[0])
                })
                .collect();
            (seed, results, t.report.lspi.as_ref().map(|l| l.iterations))
        })
        .collect();
    for (seed, results, iters) in &rows {
        let cols: Vec<String> = noises
            .iter()
            .zip(results)
            .map(|(n, (s, f))| format!(" {n} N: {s:.2} |F| {f:.2};"))
            .collect();
        println!("seed {seed}:{} iters {iters:?}", cols.concat());
    }
    for (k, noise) in noises.iter().enumerate() {
        let n = rows.len() as f64;
        let success = rows.iter().map(|r| r.1[k].0).sum::<f64>() / n;
        let force = rows.iter().map(|r| r.1[k].1).sum::<f64>() / n;
        let good = rows.iter().filter(|r| r.1[k].0 >= 0.99).count();
        println!(
            "{noise} N: mean success {success:.3}, {good} of {} seeds >= 0.99, mean |F| {force:.2} N",
            rows.len()
        );
    }
}
