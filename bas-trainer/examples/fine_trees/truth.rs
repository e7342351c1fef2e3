//! The swing-up's optimal action value, by value iteration on a grid: the reference the
//! diagnosis judges a learned policy's decisions against.
//!
//! The state grid is periodic in theta (`THETA_CELLS` cells over [-pi, pi)) and spans
//! theta_dot in [-8, 8] (`SPEED_POINTS` points); values between grid points are bilinear.
//! The backup maximises over `BACKUP_ACTIONS` torques evenly over [-2, 2] (the optimum is
//! mostly at the ends, and the value barely depends on the backup's resolution), until no
//! value moves by more than `TOLERANCE`. `Q*(s, a) = r(s, a) + gamma V*(f(s, a))` then
//! gives any torque's value, in the learned policies' units.

use std::f64::consts::{PI, TAU};

use rayon::prelude::*;

use super::plant::{physics, reward, DISCOUNT, MAX_SPEED, MAX_TORQUE};

const THETA_CELLS: usize = 256;
const SPEED_POINTS: usize = 257;
const BACKUP_ACTIONS: usize = 33;
const TOLERANCE: f64 = 1e-6;
const MAX_SWEEPS: usize = 2_000;

/// `V*` on the grid, and the sweeps value iteration took.
pub struct Truth {
    values: Vec<f64>,
    /// Value-iteration sweeps to `TOLERANCE`.
    pub sweeps: usize,
}

impl Truth {
    /// Value iteration from `V = 0`.
    pub fn solve() -> Self {
        let torques: Vec<f64> = (0..BACKUP_ACTIONS)
            .map(|k| -MAX_TORQUE + 2.0 * MAX_TORQUE * k as f64 / (BACKUP_ACTIONS - 1) as f64)
            .collect();
        let mut truth = Truth {
            values: vec![0.0; THETA_CELLS * SPEED_POINTS],
            sweeps: 0,
        };
        while truth.sweeps < MAX_SWEEPS {
            let next: Vec<f64> = (0..THETA_CELLS * SPEED_POINTS)
                .into_par_iter()
                .map(|i| {
                    let (theta, speed) = grid_point(i);
                    torques
                        .iter()
                        .map(|&u| truth.q(theta, speed, u))
                        .fold(f64::NEG_INFINITY, f64::max)
                })
                .collect();
            let moved = next
                .iter()
                .zip(&truth.values)
                .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
            truth.values = next;
            truth.sweeps += 1;
            if moved <= TOLERANCE {
                break;
            }
        }
        truth
    }

    /// `Q*(theta, theta_dot, u)`.
    pub fn q(&self, theta: f64, speed: f64, u: f64) -> f64 {
        let (t, s, _) = physics(theta, speed, u);
        reward(theta, speed, u) + DISCOUNT * self.value(t, s)
    }

    /// `V*` at any state, bilinear between grid points.
    pub fn value(&self, theta: f64, speed: f64) -> f64 {
        let x = (theta + PI).rem_euclid(TAU) / TAU * THETA_CELLS as f64;
        let y = (speed.clamp(-MAX_SPEED, MAX_SPEED) + MAX_SPEED) / (2.0 * MAX_SPEED)
            * (SPEED_POINTS - 1) as f64;
        let (i, j) = (
            x.floor() as usize % THETA_CELLS,
            (y.floor() as usize).min(SPEED_POINTS - 2),
        );
        let (fx, fy) = (x - x.floor(), y - j as f64);
        let i1 = (i + 1) % THETA_CELLS;
        let v = |i: usize, j: usize| self.values[i * SPEED_POINTS + j];
        (1.0 - fx) * ((1.0 - fy) * v(i, j) + fy * v(i, j + 1))
            + fx * ((1.0 - fy) * v(i1, j) + fy * v(i1, j + 1))
    }

    /// The best torque on `grid` at a state, by `Q*`.
    pub fn best(&self, theta: f64, speed: f64, grid: &[f64]) -> f64 {
        grid.iter()
            .copied()
            .max_by(|&a, &b| self.q(theta, speed, a).total_cmp(&self.q(theta, speed, b)))
            .unwrap_or(0.0)
    }
}

/// The `(theta, theta_dot)` of grid point `i`.
fn grid_point(i: usize) -> (f64, f64) {
    let (it, is) = (i / SPEED_POINTS, i % SPEED_POINTS);
    (
        -PI + TAU * it as f64 / THETA_CELLS as f64,
        -MAX_SPEED + 2.0 * MAX_SPEED * is as f64 / (SPEED_POINTS - 1) as f64,
    )
}
