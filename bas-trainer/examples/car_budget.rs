//! Blob size against steps to the goal: BAS-FQI-trees car-on-the-hill policies at 0.5 s
//! (by default 8 bits, 160 FQI iterations, the `experiment car-on-hill` protocol) trained under
//! several `[deploy] max_blob_bytes` budgets, each from the same samples, over a few
//! training seeds. Each policy is driven from (-0.5, 0) without noise (one deterministic
//! episode); a row per (budget, seed): blob bytes, leaves per tree, steps to the goal.
//!
//! `cargo run --release -p bas-trainer --example car_budget -- [transitions] [trees] [seeds] [budgets KiB, comma-separated; 0 = unlimited]`
//!
//! Defaults: 3,000 transitions, 10 trees per block, seeds 1 to 3, budgets
//! 8,16,32,64,128,0 KiB. Unlimited is the compact encoding without a budget. `BITS=N`
//! sets the resolution (default 8), with 20 FQI iterations per bit (the same 20 steps of
//! lookahead).
use std::time::Instant;

use bas_runtime::{BasisSpec, Policy};
use bas_trainer::experiment::car::collect_exactly;
use bas_trainer::experiment::evaluate_full;
use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::{Architecture, Deploy, Limit, TreeEncoding};
use bas_trainer::progress::Silent;
use bas_trainer::{train, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map_or(3_000, |s| s.parse().unwrap());
    let trees: usize = args.get(2).map_or(10, |s| s.parse().unwrap());
    let seeds: u64 = args.get(3).map_or(3, |s| s.parse().unwrap());
    let budgets: Vec<usize> = args
        .get(4)
        .map_or("8,16,32,64,128,0", String::as_str)
        .split(',')
        .map(|s| s.trim().parse::<usize>().unwrap() * 1024)
        .collect();
    let bits: u8 = std::env::var("BITS").map_or(8, |s| s.parse().unwrap());
    let iterations = 20 * usize::from(bits);
    let plant_config = PlantConfig {
        noise: None,
        period: Some(0.5),
    };
    println!(
        "transitions {n}, {trees} trees per block, {bits} bits, {iterations} FQI iterations, period 0.5 s"
    );
    println!("budget_bytes seed blob_bytes format leaves_per_tree_max reached steps train_s");
    for seed in 1..=seeds {
        let plant = build(Domain::CarOnHill, &plant_config).unwrap();
        let mut base = TrainConfig::paper(
            Domain::CarOnHill,
            LearnerKind::FqiTrees,
            ControllerChoice::Bas,
        )
        .unwrap();
        base.problem.set_bits(bits);
        base.problem.learner.set_iterations(iterations);
        if let Architecture::Trees { trees: t, .. } = &mut base.problem.architecture {
            *t = trees;
        }
        base.seed = seed;
        let set = base.action_set().unwrap();
        let samples = collect_exactly(plant.as_ref(), &set, n, seed);
        for &budget in &budgets {
            let mut cfg = base.clone();
            cfg.problem.deploy = Deploy {
                max_blob_bytes: Some(if budget > 0 {
                    Limit::At(budget as u64)
                } else {
                    Limit::Unbounded
                }),
                max_cycles: Some(Limit::Unbounded),
                tree_encoding: Some(TreeEncoding::Compact),
                ..Deploy::default()
            };
            let t0 = Instant::now();
            let trained = match train(&samples, &cfg, &Silent) {
                Ok(t) => t,
                Err(e) => {
                    println!("{budget} {seed} - - - refused: {e}");
                    continue;
                }
            };
            let secs = t0.elapsed().as_secs_f64();
            let policy = Policy::new_checked(&trained.blob).unwrap();
            let most_leaves = match &trained.spec.basis {
                BasisSpec::CompactTrees { roots, splits, .. } => {
                    let mut ends: Vec<u32> = roots[1..].to_vec();
                    ends.push(splits.len() as u32);
                    roots
                        .iter()
                        .zip(&ends)
                        .map(|(a, b)| b - a + 1)
                        .max()
                        .unwrap_or(0)
                }
                _ => 0,
            };
            let test = build(Domain::CarOnHill, &plant_config).unwrap();
            let r = evaluate_full(&trained, test.as_ref(), 1, seed).unwrap();
            let e = &r.episodes[0];
            println!(
                "{} {seed} {} {} {most_leaves} {} {} {secs:.1}",
                if budget == 0 {
                    "unlimited".to_string()
                } else {
                    budget.to_string()
                },
                trained.blob.len(),
                policy.format_version(),
                e.success,
                e.steps,
            );
            if let Some(b) = cfg.problem.deploy.blob_budget() {
                assert!(trained.blob.len() <= b, "budget exceeded");
            }
        }
    }
}
