//! Least-Squares Policy Iteration (Lagoudakis & Parr 2003) over block-structured
//! linear features.
//!
//! Each sample's features are non-zero only in the block of its decision, and its next
//! features only in the block of the greedy next decision, so LSTDQ's matrix
//! `A = sum phi (phi - gamma phi')^T` is accumulated block by block: the `phi phi^T` part
//! does not depend on the policy and is computed once; each iteration adds only the
//! `gamma phi phi'^T` part. Sums are taken over fixed chunks in parallel and added in
//! chunk order, so results are the same on any number of threads. Accumulation is in
//! `f64`; the linear system is solved with nalgebra.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::dataset::{LinearData, Template, CHUNK};
use crate::error::{Result, TrainError};

/// LSPI settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LspiConfig {
    /// Most policy iterations (a cap, so LSPI always terminates).
    pub max_iterations: usize,
    /// Stop when no weight moves by more than `tolerance * (1 + max |w|)`.
    pub tolerance: f64,
    /// Ridge added to `A`'s diagonal. The default, `1e-6` per sample, is negligible
    /// against `A`'s entries (order 0.1 per sample for the paper's RBFs) and keeps
    /// blocks that no sample visits from making `A` singular.
    pub ridge_per_sample: f64,
}

impl Default for LspiConfig {
    fn default() -> Self {
        LspiConfig {
            max_iterations: 20,
            tolerance: 1e-6,
            ridge_per_sample: 1e-6,
        }
    }
}

/// What LSPI did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LspiReport {
    /// Policy iterations run.
    pub iterations: usize,
    /// Next-state decisions that changed at each iteration (the first counts every
    /// decision that differs from the zero-weight initial policy).
    pub changed: Vec<usize>,
    /// Whether it stopped by convergence rather than the iteration cap.
    pub converged: bool,
    /// Warnings (e.g. a singular system solved by least squares).
    pub warnings: Vec<String>,
}

/// The policy-independent part of LSTDQ: `sum phi phi^T` (block diagonal) and `b`.
struct Fixed {
    a: DMatrix<f64>,
    b: DVector<f64>,
}

fn fixed_part(d: &LinearData) -> Fixed {
    let nf = d.features;
    let dim = nf * d.blocks;
    let n = d.len();
    let parts: Vec<(Vec<f64>, Vec<f64>)> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            // Per block: nf x nf, row-major.
            let mut a = vec![0f64; d.blocks * nf * nf];
            let mut b = vec![0f64; dim];
            let mut phi = vec![0f64; nf];
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let blk = d.block[i] as usize;
                for (p, &f) in phi.iter_mut().zip(d.phi(i)) {
                    *p = f as f64;
                }
                let ab = &mut a[blk * nf * nf..(blk + 1) * nf * nf];
                for (r, &pr) in phi.iter().enumerate() {
                    if pr == 0.0 {
                        continue;
                    }
                    let row = &mut ab[r * nf..(r + 1) * nf];
                    for (x, &pc) in row.iter_mut().zip(&phi) {
                        *x += pr * pc;
                    }
                }
                let r = d.reward[i];
                for (x, &p) in b[blk * nf..(blk + 1) * nf].iter_mut().zip(&phi) {
                    *x += r * p;
                }
            }
            (a, b)
        })
        .collect();
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    let mut b = DVector::<f64>::zeros(dim);
    for (pa, pb) in parts {
        for blk in 0..d.blocks {
            for r in 0..nf {
                for c in 0..nf {
                    a[(blk * nf + r, blk * nf + c)] += pa[blk * nf * nf + r * nf + c];
                }
            }
        }
        b += DVector::from_vec(pb);
    }
    Fixed { a, b }
}

/// `sum gamma phi phi'^T`, placed at (block, next block).
fn discounted_part(d: &LinearData, next: &crate::dataset::NextEval) -> DMatrix<f64> {
    let nf = d.features;
    let dim = nf * d.blocks;
    let n = d.len();
    let parts: Vec<Vec<f64>> = (0..n.div_ceil(CHUNK))
        .into_par_iter()
        .map(|c| {
            let mut m = vec![0f64; dim * dim];
            let mut phi = vec![0f64; nf];
            let mut nphi = vec![0f64; nf];
            for i in c * CHUNK..((c + 1) * CHUNK).min(n) {
                let g = d.discount[i];
                if g == 0.0 {
                    continue;
                }
                let (blk, nblk) = (d.block[i] as usize, next.block[i] as usize);
                for (p, &f) in phi.iter_mut().zip(d.phi(i)) {
                    *p = g * f as f64;
                }
                for (p, &f) in nphi.iter_mut().zip(d.next_phi(next, i)) {
                    *p = f as f64;
                }
                for (r, &pr) in phi.iter().enumerate() {
                    if pr == 0.0 {
                        continue;
                    }
                    let start = (blk * nf + r) * dim + nblk * nf;
                    for (x, &pc) in m[start..start + nf].iter_mut().zip(&nphi) {
                        *x += pr * pc;
                    }
                }
            }
            m
        })
        .collect();
    let mut m = DMatrix::<f64>::zeros(dim, dim);
    for p in parts {
        // Row-major partials into the column-major matrix.
        for r in 0..dim {
            for c in 0..dim {
                m[(r, c)] += p[r * dim + c];
            }
        }
    }
    m
}

/// Solves `a x = b`, falling back to a least-squares (SVD) solution with a warning
/// when `a` is singular or ill-conditioned. Never returns NaN.
pub fn solve(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    warnings: &mut Vec<String>,
) -> Result<DVector<f64>> {
    let good = |x: &DVector<f64>| {
        x.iter().all(|v| v.is_finite()) && {
            let r = a * x - b;
            r.norm() <= 1e-8 * (b.norm() + a.norm() * x.norm()).max(1e-300)
        }
    };
    if let Some(x) = a.clone().lu().solve(b) {
        if good(&x) {
            return Ok(x);
        }
    }
    let svd = a.clone().svd(true, true);
    let eps = svd.singular_values.max() * 1e-12;
    let x = svd
        .solve(b, eps)
        .map_err(|e| TrainError::Learning(format!("least-squares solve failed: {e}")))?;
    if !x.iter().all(|v| v.is_finite()) {
        return Err(TrainError::Learning(
            "least-squares solution is not finite".into(),
        ));
    }
    warnings.push(
        "the linear system is singular or ill-conditioned; used a least-squares (SVD) solution"
            .into(),
    );
    Ok(x)
}

/// Runs LSPI from the zero-weight policy; returns the weights (`blocks x features`).
pub fn lspi(
    d: &LinearData,
    t: &Template,
    cfg: &LspiConfig,
    progress: &indicatif::ProgressBar,
) -> Result<(Vec<f32>, LspiReport)> {
    if d.is_empty() {
        return Err(TrainError::Samples("no samples to learn from".into()));
    }
    let dim = d.features * d.blocks;
    let fixed = fixed_part(d);
    let ridge = cfg.ridge_per_sample * d.len() as f64;
    let mut report = LspiReport::default();
    let mut w = vec![0f32; dim];
    let mut prev_blocks: Option<Vec<u16>> = None;
    progress.set_length(cfg.max_iterations as u64);
    for it in 1..=cfg.max_iterations {
        let next = d.greedy_next(t, &w)?;
        let changed = match &prev_blocks {
            None => next.block.iter().filter(|&&b| b != 0).count(),
            Some(p) => p.iter().zip(&next.block).filter(|(a, b)| a != b).count(),
        };
        if prev_blocks.is_some() && changed == 0 && next.phi.is_none() {
            // The policy did not change, so LSTDQ would return the same weights.
            report.converged = true;
            break;
        }
        report.changed.push(changed);
        let mut a = &fixed.a - discounted_part(d, &next);
        for i in 0..dim {
            a[(i, i)] += ridge;
        }
        let x = solve(&a, &fixed.b, &mut report.warnings)?;
        let new: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        if new.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::Learning("weights overflow f32".into()));
        }
        let scale = 1.0 + new.iter().fold(0f64, |m, &v| m.max((v as f64).abs()));
        let moved = new
            .iter()
            .zip(&w)
            .fold(0f64, |m, (&a, &b)| m.max((a as f64 - b as f64).abs()));
        w = new;
        report.iterations = it;
        prev_blocks = Some(next.block);
        progress.inc(1);
        if moved <= cfg.tolerance * scale {
            report.converged = true;
            break;
        }
    }
    report.warnings.dedup();
    Ok((w, report))
}
