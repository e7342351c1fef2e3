//! Our Extra-Trees against scikit-learn's on the same fits: the FQI shape of the car on
//! the hill (6,812 transitions x 8 bits = 54,496 rows of 3 inputs), 10 trees (K = 3
//! inputs, n_min = 2, no bootstrap), 16 fits, one per FQI iteration, each on its own
//! targets. Writes the inputs and targets for `tools/sklearn/compare.py` (raw
//! little-endian f32 and f64) and prints the seconds of our 16 fits.
//!
//! `cargo run --release -p bas-trainer --example extra_trees_fits -- DIR [rows] [fits] [trees]`
use std::time::Instant;

use bas_trainer::trees::{fit, ExtraTreesParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = std::path::PathBuf::from(
        args.get(1)
            .expect("usage: extra_trees_fits DIR [rows] [fits] [trees]"),
    );
    let n: usize = args.get(2).map_or(54_496, |s| s.parse().unwrap());
    let fits: usize = args.get(3).map_or(16, |s| s.parse().unwrap());
    let trees: usize = args.get(4).map_or(10, |s| s.parse().unwrap());
    let d = 3;
    let mut rng = ChaCha8Rng::seed_from_u64(2005);
    let x: Vec<f32> = (0..n * d).map(|_| rng.random_range(-1.0f32..1.0)).collect();
    // One target vector per fit, smooth in the inputs and different each time, as FQI's are.
    let ys: Vec<Vec<f64>> = (0..fits)
        .map(|k| {
            let w = 1.0 + k as f64 / fits as f64;
            x.chunks_exact(d)
                .map(|r| {
                    let (p, v, a) = (f64::from(r[0]), f64::from(r[1]), f64::from(r[2]));
                    (3.0 * w * p).sin() + 0.5 * v * v * w - 0.3 * p * a
                })
                .collect()
        })
        .collect();
    std::fs::create_dir_all(&dir).unwrap();
    let bytes_x: Vec<u8> = x.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.join("x.f32"), bytes_x).unwrap();
    let bytes_y: Vec<u8> = ys.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(dir.join("y.f64"), bytes_y).unwrap();
    let params = ExtraTreesParams {
        n_trees: trees,
        k: Some(d),
        n_min: 2,
        ..ExtraTreesParams::default()
    };
    let t0 = Instant::now();
    let mut nodes = 0;
    for (k, y) in ys.iter().enumerate() {
        nodes += fit(&x, d, y, &params, k as u64).unwrap().nodes.len();
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "bas-trainer: {fits} fits of {trees} trees on {n} rows x {d}: {secs:.2} s ({:.0} nodes a fit, {} threads)",
        nodes as f64 / fits as f64,
        rayon::current_num_threads()
    );
}
