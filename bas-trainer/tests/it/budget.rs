//! Policies that fit the part: the compact tree encoding round trip (the trainer's
//! compact forests and the runtime's reading of their blob give the same bits), best-first
//! growth under a leaf cap, and `[deploy] max_blob_bytes` (honoured, or refused in one
//! line that gives both numbers).

use bas_runtime::basis::LeafCode;
use bas_runtime::trainer_support::PolicyValues;
use bas_runtime::{BasisSpec, Policy};
use bas_trainer::deploy::{DEFAULT_BLOB_BYTES, DEFAULT_CYCLES};
use bas_trainer::fqi::{export_compact_trees, tree_blob_bytes};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::{Architecture, Deploy, Limit, Problem, TreeEncoding};
use bas_trainer::progress::Silent;
use bas_trainer::samples::collect;
use bas_trainer::trees::{fit, fit_coded, Coding, ExtraTreesParams};
use bas_trainer::{train, LearnerKind, TrainConfig, TrainError};
use firmware_sim::plants::{build, Domain, PlantConfig};

/// splitmix64 in [-1, 1).
fn uniform(state: &mut u64) -> f32 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

/// The car problem at 0.5 s with `trees` trees, `bits` bits and `iterations` FQI
/// iterations, and 200 random episodes of it.
fn car(trees: usize, bits: u8, iterations: usize) -> (TrainConfig, bas_trainer::samples::Samples) {
    let mut cfg = TrainConfig::paper(
        Domain::CarOnHill,
        LearnerKind::FqiTrees,
        ControllerChoice::Bas,
    )
    .unwrap();
    cfg.problem.set_bits(bits);
    cfg.problem.learner.set_iterations(iterations);
    if let Architecture::Trees { trees: t, .. } = &mut cfg.problem.architecture {
        *t = trees;
    }
    cfg.seed = 5;
    let plant = build(
        Domain::CarOnHill,
        &PlantConfig {
            noise: None,
            period: Some(0.5),
        },
    )
    .unwrap();
    let samples = collect(plant.as_ref(), 200, &cfg.action_set().unwrap(), 3);
    (cfg, samples)
}

#[test]
fn compact_forests_load_and_decide_as_the_trainer_evaluates_them() {
    // Three inputs like the car's (p, v/3, u/4), the last on an 8-bit action grid.
    let (n, d) = (3000, 3);
    let mut st = 17u64;
    let x: Vec<f32> = (0..n * d)
        .map(|i| {
            let u = uniform(&mut st);
            if i % d == 2 {
                ((u + 1.0) * 127.5).floor() / 127.5 - 1.0
            } else {
                u
            }
        })
        .collect();
    let y: Vec<f64> = x
        .chunks(d)
        .map(|r| f64::from(r[0] * r[1]) - f64::from(r[2]).powi(2))
        .collect();
    let (cfg, _) = car(4, 8, 1);
    let template = cfg.template().unwrap().spec;
    for (leaves, max_leaves) in [
        (Coding::leaf_code_of(-2.0, 1.0), None),
        (LeafCode::F32, Some(40)),
    ] {
        let coding = Coding {
            grid: Coding::grid_of(&x, d),
            leaves,
        };
        let params = ExtraTreesParams {
            n_trees: 4,
            max_leaves,
            ..ExtraTreesParams::default()
        };
        // One forest per block, from different halves of the data.
        let forests: Vec<_> = (0..2)
            .map(|b| {
                let rows = (b * n / 2)..((b + 1) * n / 2);
                let xb = &x[rows.start * d..rows.end * d];
                fit_coded(xb, d, &y[rows], &params, Some(&coding), 9 + b as u64).unwrap()
            })
            .collect();
        for f in &forests {
            assert_eq!(f.codes.len(), f.nodes.len());
            for (node, &code) in f.nodes.iter().zip(&f.codes) {
                // Every threshold and leaf is its code's value: nothing left to round.
                let want = if node.is_leaf() {
                    match leaves {
                        LeafCode::F32 => node.value,
                        code_of => code_of.value(code),
                    }
                } else {
                    let (lo, step) = coding.grid[node.feature as usize];
                    bas_runtime::basis::grid_threshold(lo, step, code)
                };
                assert_eq!(node.value.to_bits(), want.to_bits());
            }
        }
        let wrapped: Vec<_> = forests.iter().cloned().map(Some).collect();
        let spec = export_compact_trees(&template, &wrapped, 4, &coding).unwrap();
        let blob = spec.to_blob().unwrap();
        let policy = Policy::new_checked(&blob).unwrap();
        assert_eq!(policy.format_version(), 2);
        assert_eq!(policy.to_spec(), spec);
        // Training rows, and points off the data.
        let mut points: Vec<Vec<f32>> = x.chunks(d).map(<[f32]>::to_vec).collect();
        points.extend((0..2000).map(|_| (0..d).map(|_| 1.2 * uniform(&mut st)).collect()));
        let mut preferred = [0usize; 2];
        for z in &points {
            let mut got = [0f32; 2];
            policy.block_values(z, &mut got);
            for b in 0..2 {
                assert_eq!(got[b].to_bits(), forests[b].predict(z).to_bits(), "{z:?}");
            }
            preferred[usize::from(got[1] > got[0])] += 1;
        }
        assert!(preferred[0] > 100 && preferred[1] > 100, "{preferred:?}");
    }
}

#[test]
fn a_leaf_cap_grows_trees_best_first_to_exactly_that_size() {
    let (n, d) = (2000, 2);
    let mut st = 3u64;
    let x: Vec<f32> = (0..n * d).map(|_| uniform(&mut st)).collect();
    let y: Vec<f64> = x
        .chunks(d)
        .map(|r| f64::from(r[0]).sin() + f64::from(r[1]))
        .collect();
    let full = fit(
        &x,
        d,
        &y,
        &ExtraTreesParams {
            n_trees: 3,
            ..Default::default()
        },
        1,
    )
    .unwrap();
    for cap in [1, 2, 17, 300] {
        let p = ExtraTreesParams {
            n_trees: 3,
            max_leaves: Some(cap),
            ..Default::default()
        };
        let f = fit(&x, d, &y, &p, 1).unwrap();
        for t in 0..3 {
            assert_eq!(f.leaves(t), cap.min(full.leaves(t)).min(n));
        }
        // Threads do not change it.
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(one.install(|| fit(&x, d, &y, &p, 1).unwrap()), f);
        // Best first: the largest errors are split first, so a small tree already fits
        // much better than a constant.
        if cap == 17 {
            let mse = |f: &bas_trainer::trees::Forest| {
                x.chunks(d)
                    .zip(&y)
                    .map(|(r, t)| (f64::from(f.predict(r)) - t).powi(2))
                    .sum::<f64>()
                    / n as f64
            };
            let mean = y.iter().sum::<f64>() / n as f64;
            let var = y.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / n as f64;
            assert!(mse(&f) < 0.2 * var, "{} vs {var}", mse(&f));
        }
    }
    assert!(fit(
        &x,
        d,
        &y,
        &ExtraTreesParams {
            max_leaves: Some(0),
            ..Default::default()
        },
        1
    )
    .is_err());
}

#[test]
fn the_budget_is_honoured_and_the_trees_use_it() {
    let (mut cfg, samples) = car(4, 6, 12);
    cfg.problem.deploy = Deploy {
        max_blob_bytes: Some(Limit::Unbounded),
        tree_encoding: Some(TreeEncoding::Compact),
        ..Deploy::default()
    };
    let free = train(&samples, &cfg, &Silent).unwrap();
    let budget = 6000;
    assert!(
        free.blob.len() > 2 * budget,
        "{} bytes unbounded",
        free.blob.len()
    );
    cfg.problem.deploy.max_blob_bytes = Some(Limit::At(budget as u64));
    let bounded = train(&samples, &cfg, &Silent).unwrap();
    assert!(bounded.blob.len() <= budget, "{}", bounded.blob.len());
    // Close to it: the cap is the most leaves that fit.
    assert!(
        bounded.blob.len() > budget * 9 / 10,
        "{}",
        bounded.blob.len()
    );
    let policy = bounded.policy().unwrap();
    assert_eq!(policy.format_version(), 2);
    // The wide encoding under the same budget: fewer, 12-byte nodes, still within it.
    cfg.problem.deploy.tree_encoding = Some(TreeEncoding::Wide);
    let wide = train(&samples, &cfg, &Silent).unwrap();
    assert!(wide.blob.len() <= budget);
    let nodes = |s: &bas_runtime::PolicySpec| match &s.basis {
        BasisSpec::Trees { nodes, .. } => nodes.len(),
        BasisSpec::CompactTrees { splits, roots, .. } => 2 * splits.len() + roots.len(),
        _ => 0,
    };
    assert!(nodes(&bounded.spec) > 3 * nodes(&wide.spec));
    // A cap is exactly what the byte count says.
    let t = cfg.template().unwrap().spec;
    let at = |l| tree_blob_bytes(&t, 2, 4, TreeEncoding::Compact, l).unwrap();
    assert!(at(2) < at(3) && at(3) < at(100));
    assert_eq!(at(101) - at(100), 2 * 4 * (5 + 2));
}

#[test]
fn distilled_blocks_keep_the_budget() {
    let (mut cfg, samples) = car(2, 4, 4);
    if let bas_trainer::Learner::FqiTrees(c) = &mut cfg.problem.learner {
        c.distill = true;
    }
    cfg.problem.deploy.max_blob_bytes = Some(Limit::At(6000));
    let bounded = train(&samples, &cfg, &Silent).unwrap();
    assert!(bounded.blob.len() <= 6000, "{}", bounded.blob.len());
    assert!(bounded.blob.len() > 6000 * 9 / 10, "{}", bounded.blob.len());
    // Each block: a mean forest and a deviation forest of 2 trees each.
    match &bounded.spec.basis {
        BasisSpec::CompactTrees {
            trees_per_block, ..
        } => assert_eq!(*trees_per_block, 4),
        other => panic!("{other:?}"),
    }
    bounded.policy().unwrap();
}

#[test]
fn a_budget_too_small_is_refused_with_both_numbers() {
    let (mut cfg, samples) = car(50, 6, 2);
    cfg.problem.deploy.max_blob_bytes = Some(Limit::At(1000));
    let err = train(&samples, &cfg, &Silent).unwrap_err();
    let TrainError::Budget { needed, budget, .. } = err else {
        panic!("{err}");
    };
    assert_eq!(budget, 1000);
    let t = cfg.template().unwrap().spec;
    assert_eq!(
        needed,
        tree_blob_bytes(&t, 2, 50, TreeEncoding::Compact, 2).unwrap()
    );
    let msg = err.to_string();
    assert!(!msg.contains('\n'), "{msg}");
    assert!(
        msg.contains(&format!("needs {needed} bytes"))
            && msg.contains("max_blob_bytes = 1000")
            && msg.contains(&format!("{} more", needed - 1000)),
        "{msg}"
    );
    // A linear policy over its budget is refused the same way, never truncated.
    let mut lspi =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    lspi.problem.deploy.max_blob_bytes = Some(Limit::At(100));
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let s = collect(plant.as_ref(), 20, &lspi.action_set().unwrap(), 1);
    let err = train(&s, &lspi, &Silent).unwrap_err().to_string();
    assert!(
        err.starts_with("deploy.max_blob_bytes = 100: the policy needs 3"),
        "{err}"
    );
}

#[test]
fn the_deploy_section_loads_and_is_checked() {
    let paper = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/specs/car-on-hill.toml"
    ))
    .unwrap();
    // The paper's spec opts out of every limit, and is stored as it always was.
    let p = Problem::from_toml(&paper, "car.toml").unwrap();
    assert_eq!(
        (p.deploy.blob_budget(), p.deploy.cycle_budget()),
        (None, None)
    );
    assert_eq!(p.deploy.tree_encoding(), TreeEncoding::Wide);
    // Without [deploy]: the default part's budget, compact trees.
    let base = &paper[..paper.find("\n[deploy]").unwrap()];
    let p = Problem::from_toml(base, "car.toml").unwrap();
    assert_eq!(p.deploy, Deploy::default());
    assert_eq!(p.deploy.blob_budget(), Some(DEFAULT_BLOB_BYTES));
    assert_eq!(p.deploy.cycle_budget(), Some(DEFAULT_CYCLES));
    assert_eq!(p.deploy.tree_encoding(), TreeEncoding::Compact);
    let with = format!("{base}\n[deploy]\nmax_blob_bytes = 65536\n");
    let p = Problem::from_toml(&with, "car.toml").unwrap();
    assert_eq!(p.deploy.max_blob_bytes, Some(Limit::At(65536)));
    assert_eq!(p.deploy.tree_encoding(), TreeEncoding::Compact);
    assert_eq!(Problem::from_toml(&p.to_toml(), "again.toml").unwrap(), p);
    // A part: its flash less the firmware's share, its clock over the period.
    let part = format!("{base}\n[deploy]\npart = \"nrf52840\"\nperiod = 0.01\n");
    let p = Problem::from_toml(&part, "car.toml").unwrap();
    assert_eq!(p.deploy.blob_budget(), Some((1 << 20) - (64 << 10)));
    assert_eq!(p.deploy.cycle_budget(), Some(640_000));
    assert_eq!(Problem::from_toml(&p.to_toml(), "again.toml").unwrap(), p);
    let unbounded = format!("{base}\n[deploy]\nmax_blob_bytes = \"unbounded\"\n");
    let p = Problem::from_toml(&unbounded, "car.toml").unwrap();
    assert_eq!(p.deploy.blob_budget(), None);
    assert_eq!(Problem::from_toml(&p.to_toml(), "again.toml").unwrap(), p);
    for (bad, key) in [
        ("max_blob_byte = 65536", "max_blob_byte"),
        ("max_blob_bytes = 0", "deploy.max_blob_bytes"),
        ("max_blob_bytes = \"lots\"", "unbounded"),
        ("max_cycles = 0", "deploy.max_cycles"),
        ("part = \"z80\"", "deploy.part"),
        ("period = -1.0", "deploy.period"),
        ("clock_hz = 0", "deploy.clock_hz"),
    ] {
        let text = format!("{base}\n[deploy]\n{bad}\n");
        let e = Problem::from_toml(&text, "car.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(key) && !e.contains('\n'), "{bad}: {e}");
    }
    let pend = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/specs/pendulum.toml"))
        .unwrap();
    let pend = &pend[..pend.find("\n[deploy]").unwrap()];
    let rbf = format!("{pend}\n[deploy]\ntree_encoding = \"compact\"\n");
    let e = Problem::from_toml(&rbf, "pendulum.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("deploy.tree_encoding"), "{e}");
}

#[test]
fn a_cycle_budget_too_small_is_refused_with_both_numbers() {
    let mut cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let s = collect(plant.as_ref(), 20, &cfg.action_set().unwrap(), 1);
    // The default target holds the paper's pendulum, and says which parts it fits.
    let fits = train(&s, &cfg, &Silent).unwrap();
    assert!(fits.report.parts.contains(&"stm32f407".to_string()));
    assert!(
        fits.report.warnings().is_empty(),
        "{:?}",
        fits.report.warnings()
    );
    cfg.problem.deploy.max_cycles = Some(Limit::At(1000));
    let err = train(&s, &cfg, &Silent).unwrap_err();
    let TrainError::Cycles { needed, budget, .. } = err else {
        panic!("{err}");
    };
    assert_eq!(budget, 1000);
    let policy = Policy::new_checked(&fits.blob).unwrap();
    let model = bas_trainer::deploy::Footprint::of(&policy, fits.blob.len());
    assert_eq!(needed, model.cycles);
    let msg = err.to_string();
    assert!(
        msg.starts_with("deploy.max_cycles = 1000:")
            && msg.contains(&format!("needs {needed} cycles")),
        "{msg}"
    );
}
