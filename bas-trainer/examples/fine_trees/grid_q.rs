//! A baseline without any search: FQI with one Extra-Trees forest over (state, action),
//! the torque an input like any other, bootstrapping from the best of every action on
//! the grid (Ernst et al. 2005's continuous-action FQI, maximised exhaustively). If this
//! learns the swing-up at 8 bits where BAS does not, the trees can represent what BAS
//! needs and the search's levels are what fail; if it does not either, the trees cannot
//! resolve the torque's effect from these samples at that resolution, whatever the search.

use bas_trainer::samples::Samples;
use bas_trainer::trees::{fit, ActionGrid, ExtraTreesParams, Forest, GridScratch};
use rayon::prelude::*;

use super::plant;

/// The swing-up's inputs: `(cos, sin, theta_dot / 8, u / 2)`, every input in [-1, 1].
fn inputs(s: &[f64], u: f64) -> [f32; 4] {
    [
        s[0] as f32,
        s[1] as f32,
        (s[2] / plant::MAX_SPEED) as f32,
        (u / plant::MAX_TORQUE) as f32,
    ]
}

/// The best of `grid` at state `s` by `forest`, and its value.
fn best(forest: &Forest, s: &[f64], grid: &[f64]) -> (f64, f32) {
    let rows: Vec<f32> = grid.iter().map(|&u| inputs(s, u)[3]).collect();
    let mut q = vec![0f32; grid.len()];
    let prepared = ActionGrid::new(1, &rows);
    forest.predict_grid(
        &inputs(s, 0.0),
        3,
        &prepared,
        &mut GridScratch::default(),
        &mut q,
    );
    grid.iter().zip(q).fold(
        (0.0, f32::NEG_INFINITY),
        |b, (&u, v)| if v > b.1 { (u, v) } else { b },
    )
}

/// FQI for `iterations` on `samples`, each iteration's targets from the last forest's best
/// action on `grid`; the last forest.
pub fn fqi(
    samples: &Samples,
    grid: &[f64],
    params: &ExtraTreesParams,
    iterations: usize,
    gamma: f64,
    seed: u64,
) -> Result<Forest, Box<dyn std::error::Error>> {
    let x: Vec<f32> = samples
        .rows
        .iter()
        .flat_map(|r| inputs(&r.state, r.action[0]))
        .collect();
    let mut y: Vec<f64> = samples.rows.iter().map(|r| r.reward).collect();
    let mut forest = fit(&x, 4, &y, params, seed)?;
    for it in 1..iterations {
        y = samples
            .rows
            .par_iter()
            .map(|r| {
                let next = if r.terminal {
                    0.0
                } else {
                    f64::from(best(&forest, &r.next, grid).1)
                };
                r.reward + gamma * next
            })
            .collect();
        forest = fit(&x, 4, &y, params, seed ^ ((it as u64) << 32))?;
    }
    Ok(forest)
}

/// Mean return of the forest's greedy policy on `grid` over `episodes` episodes from the
/// test distribution, seeded by `seed`.
pub fn mean_return(forest: &Forest, grid: &[f64], episodes: usize, seed: u64) -> f64 {
    use firmware_sim::plants::Plant;
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut total = 0.0;
    for _ in 0..episodes {
        let mut s = [0.0; 3];
        plant::SwingUpTrig.test_start(&mut rng, &mut s);
        let mut theta = s[1].atan2(s[0]);
        for _ in 0..plant::HORIZON {
            let (u, _) = best(forest, &s, grid);
            let (th, sp, r) = plant::physics(theta, s[2], u);
            total += r;
            theta = plant::wrap_angle(th);
            s = [theta.cos(), theta.sin(), sp];
        }
    }
    total / episodes as f64
}
