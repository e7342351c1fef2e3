//! A whole `--quick` experiment: the double integrator's preset (10 repetitions, 5 training
//! set sizes, 5 controllers, training, closed-loop tests, CSV, JSON and plots), as
//! `bas-trainer experiment double-integrator --quick` runs it, on all cores.
//!
//! `cargo bench -p bas-trainer --bench experiment`

use bas_trainer::experiment::{run_one, Protocol};
use criterion::{criterion_group, criterion_main, Criterion};

fn benches(c: &mut Criterion) {
    let mut g = c.benchmark_group("experiment-quick");
    g.sample_size(10);
    let p = Protocol::of("double-integrator", true, None, None, 0).unwrap();
    g.bench_function("double-integrator", |b| {
        b.iter(|| {
            let tmp = tempfile::tempdir().unwrap();
            let rows = run_one(&p, tmp.path(), None).unwrap();
            assert!(!rows.is_empty());
            rows
        })
    });
    g.finish();
}

criterion_group!(experiment, benches);
criterion_main!(experiment);
