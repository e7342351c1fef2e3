//! Where the time of a 1,000-episode pendulum BAS-LSPI run goes.
//! `cargo run --release -p bas-trainer --example lspi_timing`
use std::time::Instant;

use bas_trainer::presets::ControllerChoice;
use bas_trainer::{dataset, expand, lspi, samples, Learner, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

fn main() {
    let cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let Learner::Lspi(lspi_cfg) = &cfg.problem.learner else {
        unreachable!("the pendulum spec learns with LSPI")
    };
    for _ in 0..3 {
        let t0 = Instant::now();
        let set = cfg.action_set().unwrap();
        let s = samples::collect(plant.as_ref(), 1000, &set, 1);
        let t1 = Instant::now();
        let t = cfg.template().unwrap();
        let p = t.policy();
        let b = expand::expand(&s, p.actions(), 0.95);
        let t2 = Instant::now();
        let d = dataset::bas(&b, &t);
        let t3 = Instant::now();
        let (w, r) = lspi::lspi(&d, &t, lspi_cfg, &bas_trainer::progress::Silent).unwrap();
        let t4 = Instant::now();
        let blob = t.blob_with(&w).unwrap();
        let t5 = Instant::now();
        println!(
            "collect {:?} expand {:?} features {:?} lspi {:?} ({} it) export {:?} total {:?} ({} bytes)",
            t1 - t0, t2 - t1, t3 - t2, t4 - t3, r.iterations, t5 - t4, t5 - t0, blob.len()
        );
    }
}
