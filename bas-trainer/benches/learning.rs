//! The trainer's hot paths on the paper's 1,000-episode pendulum data set (about 9,200
//! transitions, 74,000 binary samples): expansion, features, one LSTDQ iteration, a whole
//! LSPI run, FQI with least squares, and a dense-accumulation bound to compare against.
//!
//! `cargo bench -p bas-trainer --bench learning`

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use nalgebra::DMatrix;

use bas_trainer::presets::ControllerChoice;
use bas_trainer::progress::Silent;
use bas_trainer::{dataset, expand, fqi, lspi, samples, Learner, LearnerKind, TrainConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

fn setup(episodes: usize) -> (TrainConfig, samples::Samples, dataset::Template) {
    let cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let set = cfg.action_set().unwrap();
    let s = samples::collect(plant.as_ref(), episodes, &set, 1);
    let t = cfg.template().unwrap();
    (cfg, s, t)
}

fn benches(c: &mut Criterion) {
    let quiet = Silent;
    let Learner::Lspi(lspi_cfg) = Learner::default_for(LearnerKind::Lspi) else {
        unreachable!()
    };
    let (cfg, s, t) = setup(1000);
    let p = t.policy();
    let binary = expand::expand(&s, p.actions(), 0.95);
    let data = dataset::bas(&binary, &t);
    eprintln!(
        "pendulum, 1000 episodes: {} transitions, {} binary samples",
        s.rows.len(),
        binary.len()
    );

    let mut g = c.benchmark_group("pendulum-1000");
    g.sample_size(10);
    g.bench_function("collect", |b| {
        let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
        let set = cfg.action_set().unwrap();
        b.iter(|| samples::collect(plant.as_ref(), 1000, &set, 1))
    });
    g.bench_function("expand", |b| {
        b.iter(|| expand::expand(&s, p.actions(), 0.95))
    });
    g.bench_function("features", |b| b.iter(|| dataset::bas(&binary, &t)));
    g.bench_function("lspi-one-iteration", |b| {
        let one = lspi::LspiConfig {
            max_iterations: 1,
            ..lspi_cfg
        };
        b.iter(|| lspi::lspi(&data, &t, &one, &quiet).unwrap())
    });
    g.bench_function("lspi-whole-run", |b| {
        b.iter(|| lspi::lspi(&data, &t, &lspi_cfg, &quiet).unwrap())
    });
    g.bench_function("train-end-to-end", |b| {
        // Expansion, features, all LSPI iterations and export, from the samples.
        b.iter(|| bas_trainer::train(&s, &cfg, &quiet).unwrap())
    });
    g.bench_function("fqi-least-squares-100-iterations", |b| {
        let f = fqi::FqiConfig {
            iterations: 100,
            tolerance: 0.0,
            ..fqi::FqiConfig::default()
        };
        b.iter(|| fqi::fqi_least_squares(&data, &t, &f, &quiet).unwrap())
    });
    // The bound LSTDQ's block-sparse accumulation is compared with: the same sum taken
    // densely over all 56 columns, as one matrix product of n x 56 matrices.
    g.bench_function("dense-lstdq-bound", |b| {
        let n = data.len();
        let dim = data.features * data.blocks;
        b.iter_batched(
            || DMatrix::<f64>::from_fn(dim, n, |r, c| ((r * 31 + c) % 7) as f64 * 0.1),
            |x| &x * x.transpose(),
            BatchSize::LargeInput,
        )
    });
    g.finish();

    // Linear scaling in the number of samples.
    let mut g = c.benchmark_group("train-scaling");
    g.sample_size(10);
    for episodes in [250usize, 500, 1000, 2000] {
        let (cfg, s, _) = setup(episodes);
        g.bench_function(
            format!("episodes-{episodes}-transitions-{}", s.rows.len()),
            |b| b.iter(|| bas_trainer::train(&s, &cfg, &quiet).unwrap()),
        );
    }
    g.finish();
}

criterion_group!(learning, benches);
criterion_main!(learning);
