//! Extra-Trees fit time at the FQI scale of car-on-the-hill: 80,000 rows of d = 3
//! (10,000 transitions expanded to 8 bits), smooth targets, default parameters
//! (K = d, n_min = 2).

use std::hint::black_box;

use bas_trainer::trees::{fit, ExtraTreesParams};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const N: usize = 80_000;
const D: usize = 3;

fn data() -> (Vec<f32>, Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(2005);
    let x: Vec<f32> = (0..N * D).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    let y = x
        .chunks_exact(D)
        .map(|r| {
            let (p, v, a) = (f64::from(r[0]), f64::from(r[1]), f64::from(r[2]));
            (3.0 * p).sin() + 0.5 * v * v - 0.3 * p * a
        })
        .collect();
    (x, y)
}

fn bench_fit(c: &mut Criterion) {
    let (x, y) = data();
    let mut group = c.benchmark_group("extra_trees_fit_80k_d3");
    for n_trees in [10, 50] {
        let params = ExtraTreesParams {
            n_trees,
            ..ExtraTreesParams::default()
        };
        group.bench_function(format!("{n_trees}_trees"), |b| {
            b.iter(|| fit(black_box(&x), D, black_box(&y), &params, 7).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_fit);
criterion_main!(benches);
