//! What `Forest::predict_grid` saves on the bicycle's grid (BENCHMARKS.md, "A forest at
//! every action of the grid"): a forest of the distilled bicycle's shape (10 trees, n_min
//! 5, inputs the 4 normalised states and 2 actions) fitted to a quantity that depends on
//! state and action (the next angular velocity of the handlebar-tilt dynamics, `next_omega_dot`),
//! then, from 2,000 logged states, the leaves the trees reach over the 16 x 16 grid and
//! the cells their cuts make, against the 256 rows a walk per row would add up.
//!
//! `cargo run --release -p bas-trainer --example grid_cells -- bike.csv` with
//! `bike.csv` from `bas-trainer collect --domain bicycle --episodes 1000 --bits 4`.
use std::io::BufRead;

use bas_trainer::trees::{fit, ActionGrid, ExtraTreesParams, GridScratch};

fn main() {
    let path = std::env::args().nth(1).expect("usage: grid_cells bike.csv");
    let file = std::fs::File::open(&path).expect("the collected bicycle CSV");
    // omega, omega_dot, theta, theta_dot, then torque and displacement, by their bounds.
    let scale = [0.209_439_5f32, 2.0, 1.3963, 8.0, 2.0, 0.02];
    let (mut x, mut y) = (Vec::new(), Vec::new());
    for line in std::io::BufReader::new(file).lines().skip(1) {
        let c: Vec<f32> = line
            .unwrap()
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        x.extend((0..6).map(|j| c[2 + j] / scale[j]));
        y.push(f64::from(c[10]));
    }
    let n = y.len();
    let params = ExtraTreesParams {
        n_trees: 10,
        n_min: 5,
        ..ExtraTreesParams::default()
    };
    let forest = fit(&x, 6, &y, &params, 1).unwrap();
    let levels: Vec<f32> = (0..16).map(|i| -1.0 + 2.0 * i as f32 / 15.0).collect();
    let rows: Vec<f32> = levels
        .iter()
        .flat_map(|&t| levels.iter().flat_map(move |&d| [t, d]))
        .collect();
    let grid = ActionGrid::new(2, &rows);
    let mut scratch = GridScratch::default();
    let m = 2000;
    let (mut leaves, mut cells) = (0, 0);
    for s in 0..m {
        let z = &x[s * (n / m) * 6..][..6];
        let (l, c) = forest.grid_work(z, 4, &grid, &mut scratch);
        leaves += l;
        cells += c.unwrap_or(grid.len());
    }
    println!(
        "{n} rows, {} nodes; per state over {} trees: {:.1} leaves reached, {:.1} cells of {} rows",
        forest.nodes.len(),
        forest.n_trees(),
        leaves as f64 / m as f64,
        cells as f64 / m as f64,
        grid.len()
    );
}
