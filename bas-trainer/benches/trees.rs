//! Extra-Trees fit time at the FQI scale of car-on-the-hill: 80,000 rows of d = 3
//! (10,000 transitions expanded to 8 bits), smooth targets, default parameters
//! (K = d, n_min = 2); and a forest over (state, action) evaluated at all 256 actions of
//! an 8-bit grid from one state, as FQI with the action as an input (`learner.distill`)
//! does for every sample: one walk per action against one walk per tree (`predict_grid`).

use std::hint::black_box;

use bas_trainer::trees::{fit, ActionGrid, ExtraTreesParams, GridScratch};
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

fn bench_grid(c: &mut Criterion) {
    // The car's 10,000 transitions with the action an input, 10 trees.
    let (x, y) = data();
    let (x, y) = (&x[..10_000 * D], &y[..10_000]);
    let params = ExtraTreesParams {
        n_trees: 10,
        ..ExtraTreesParams::default()
    };
    let forest = fit(x, D, y, &params, 7).unwrap();
    let grid: Vec<f32> = (0..256).map(|i| -1.0 + 2.0 * i as f32 / 255.0).collect();
    let states: Vec<[f32; D]> = x
        .chunks_exact(D)
        .take(100)
        .map(|r| [r[0], r[1], 0.0])
        .collect();
    let mut out = vec![0f32; grid.len()];
    let mut group = c.benchmark_group("forest_at_256_actions_10k_10_trees_100_states");
    group.bench_function("predict_each_action", |b| {
        b.iter(|| {
            for s in &states {
                for (o, &a) in out.iter_mut().zip(&grid) {
                    *o = forest.predict(&[s[0], s[1], a]);
                }
                black_box(&out);
            }
        })
    });
    let prepared = ActionGrid::new(1, &grid);
    let mut scratch = GridScratch::default();
    group.bench_function("predict_grid", |b| {
        b.iter(|| {
            for s in &states {
                forest.predict_grid(s, 2, &prepared, &mut scratch, &mut out);
                black_box(&out);
            }
        })
    });
    group.finish();
}

criterion_group!(benches, bench_fit, bench_grid);
criterion_main!(benches);
