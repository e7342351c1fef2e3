//! Issue 8's Extra-Trees target: 10,000 car-on-the-hill transitions expanded to 8 bits
//! (80,000 binary samples), 50 trees per block, 50 FQI iterations; prints the wall time
//! of each phase. Too long for criterion's ten samples, so it runs once.
//!
//! `cargo run --release -p bas-trainer --example car_fqi_timing -- [transitions] [iterations] [trees]`
use std::time::Instant;

use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::{Architecture, FqiTreesConfig};
use bas_trainer::progress::Silent;
use bas_trainer::samples::{self, Samples};
use bas_trainer::{train, Learner, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(10_000, |s| s.parse().unwrap());
    let iterations: usize = args.get(2).map_or(50, |s| s.parse().unwrap());
    let trees: usize = args.get(3).map_or(50, |s| s.parse().unwrap());
    let mut cfg = TrainConfig::paper(
        Domain::CarOnHill,
        LearnerKind::FqiTrees,
        ControllerChoice::Bas,
    )
    .unwrap();
    cfg.problem.learner = Learner::FqiTrees(FqiTreesConfig {
        iterations,
        tolerance: 0.0,
        ..FqiTreesConfig::default()
    });
    if let Architecture::Trees { trees: t, .. } = &mut cfg.problem.architecture {
        *t = trees;
    }
    let plant = build(Domain::CarOnHill, &PlantConfig::default()).unwrap();
    let set = cfg.action_set().unwrap();
    let t0 = Instant::now();
    // Random episodes until there are enough transitions, then exactly n of them.
    let mut episodes = n / 10 + 1;
    let mut s: Samples = samples::collect(plant.as_ref(), episodes, &set, 1);
    while s.rows.len() < n {
        episodes *= 2;
        s = samples::collect(plant.as_ref(), episodes, &set, 1);
    }
    s.rows.truncate(n);
    let t1 = Instant::now();
    let trained = train(&s, &cfg, &Silent).unwrap();
    let t2 = Instant::now();
    println!(
        "{} transitions, {} binary samples, {} trees per block, {} FQI iterations: collect {:.2?}, train {:.2?} ({:.2?} per iteration), blob {} bytes, threads {}",
        s.rows.len(),
        trained.report.learning_samples,
        trees,
        trained.report.fqi.as_ref().map_or(0, |f| f.iterations),
        t1 - t0,
        t2 - t1,
        (t2 - t1) / iterations as u32,
        trained.blob.len(),
        rayon::current_num_threads()
    );
}
