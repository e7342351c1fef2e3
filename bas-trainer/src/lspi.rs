//! Least-Squares Policy Iteration (Lagoudakis & Parr 2003) over block-structured
//! linear features.
//!
//! Each sample's features are non-zero only in the block of its decision, and its next
//! features only in the block of the greedy next decision, so LSTDQ's matrix
//! `A = sum phi (phi - gamma phi')^T` is accumulated block by block: the `phi phi^T` part
//! does not depend on the policy and is computed once; each iteration adds only the
//! `gamma phi phi'^T` part, as one matrix product per (block, next block) pair. Every
//! sum is a fixed, single-threaded matrix product over samples in index order (pairs run
//! in parallel), so results are the same on any number of threads. Accumulation is in
//! `f64`; the linear system is solved with nalgebra.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::dataset::{LinearData, Template};
use crate::error::{Result, TrainError};

/// Default ridge per sample for LSPI and least-squares FQI: `1e-9`.
///
/// Big enough to keep a block that no sample visits from making the system singular,
/// small enough to leave the solution alone: the paper's pendulum RBFs are broad and
/// nearly collinear, so the LSTDQ solution lives partly in directions with tiny
/// eigenvalues, and a ridge that looks negligible shrinks exactly those. Measured over
/// 100 training sets of 1,000 pendulum episodes (BAS-LSPI, 8 bits, 100 test episodes
/// each under [-20, 20] N noise): success 94.2% at `1e-6`, 98.3% at `1e-9`, 98.3% at 0,
/// and no balancing at all from `1e-5` on.
pub const DEFAULT_RIDGE: f64 = 1e-9;

/// LSPI settings (in a spec: `iterations`, `tolerance`, `ridge`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LspiConfig {
    /// Most policy iterations (a cap, so LSPI always terminates).
    #[serde(rename = "iterations")]
    pub max_iterations: usize,
    /// Stop when no weight moves by more than `tolerance * (1 + max |w|)`.
    pub tolerance: f64,
    /// Ridge added to `A`'s diagonal, per sample; the default is [`DEFAULT_RIDGE`].
    #[serde(rename = "ridge")]
    pub ridge_per_sample: f64,
}

impl Default for LspiConfig {
    fn default() -> Self {
        LspiConfig {
            max_iterations: 20,
            tolerance: 1e-6,
            ridge_per_sample: DEFAULT_RIDGE,
        }
    }
}

/// What LSPI did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LspiReport {
    /// Policy iterations run.
    pub iterations: usize,
    /// Entry `k`: how many greedy next-state decisions (one per sample) differ between
    /// the policy learned at iteration `k + 1` and the one before it (the zero-weight
    /// policy for the first). A 0 means the policy stopped changing.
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

/// Rows `idx` of an `n x nf` f32 array, each scaled by `scale(i)`, as the columns of an
/// `nf x idx.len()` f64 matrix (column-major, so each sample is written contiguously).
fn gather_t(src: &[f32], nf: usize, idx: &[usize], scale: impl Fn(usize) -> f64) -> DMatrix<f64> {
    let mut data = Vec::with_capacity(idx.len() * nf);
    for &i in idx {
        let k = scale(i);
        data.extend(src[i * nf..(i + 1) * nf].iter().map(|&v| k * v as f64));
    }
    DMatrix::from_vec(nf, idx.len(), data)
}

/// `x^T y` for samples stored as columns, by a matrix product (nalgebra hands large
/// products to `matrixmultiply`).
fn cross(xt: &DMatrix<f64>, yt: &DMatrix<f64>) -> DMatrix<f64> {
    xt * yt.transpose()
}

fn fixed_part(d: &LinearData) -> Fixed {
    let nf = d.features;
    let dim = nf * d.blocks;
    let mut a = DMatrix::<f64>::zeros(dim, dim);
    let mut b = DVector::<f64>::zeros(dim);
    let by_block: Vec<Vec<usize>> = (0..d.blocks)
        .map(|blk| {
            (0..d.len())
                .filter(|&i| d.block[i] as usize == blk)
                .collect()
        })
        .collect();
    let parts: Vec<(DMatrix<f64>, DVector<f64>)> = by_block
        .par_iter()
        .map(|idx| {
            let xt = gather_t(&d.phi, nf, idx, |_| 1.0);
            let r = DVector::from_iterator(idx.len(), idx.iter().map(|&i| d.reward[i]));
            (cross(&xt, &xt), &xt * r)
        })
        .collect();
    for (blk, (pa, pb)) in parts.into_iter().enumerate() {
        a.view_mut((blk * nf, blk * nf), (nf, nf)).copy_from(&pa);
        b.rows_mut(blk * nf, nf).copy_from(&pb);
    }
    Fixed { a, b }
}

/// `sum gamma phi phi'^T`, placed at (block, next block): one matrix product per pair
/// of blocks, since each sample's features live in one block and its next features in
/// one other. A dense accumulation over all `blocks x features` columns would cost
/// `blocks^2` times as much.
fn discounted_part(d: &LinearData, next: &crate::dataset::NextEval) -> DMatrix<f64> {
    let nf = d.features;
    let dim = nf * d.blocks;
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); d.blocks * d.blocks];
    for i in 0..d.len() {
        if d.discount[i] != 0.0 {
            groups[d.block[i] as usize * d.blocks + next.block[i] as usize].push(i);
        }
    }
    let next_phi: &[f32] = match (&next.phi, &d.next) {
        (Some(p), _) => p,
        (None, crate::dataset::Next::Cached { phi, .. }) => phi,
        (None, crate::dataset::Next::Scan { .. }) => &[],
    };
    let parts: Vec<Option<DMatrix<f64>>> = groups
        .par_iter()
        .map(|idx| {
            (!idx.is_empty()).then(|| {
                let xt = gather_t(&d.phi, nf, idx, |i| d.discount[i]);
                let yt = gather_t(next_phi, nf, idx, |_| 1.0);
                cross(&xt, &yt)
            })
        })
        .collect();
    let mut m = DMatrix::<f64>::zeros(dim, dim);
    for (g, p) in parts.into_iter().enumerate() {
        if let Some(p) = p {
            let (blk, nblk) = (g / d.blocks, g % d.blocks);
            m.view_mut((blk * nf, nblk * nf), (nf, nf)).copy_from(&p);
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
        .map_err(|e| TrainError::Learning(format!("least-squares solve: {e}")))?;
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

/// Whether no weight moved from `old` to `new` by more than `tolerance * (1 + max |new|)`:
/// the stopping rule of LSPI and least-squares FQI.
pub fn settled(new: &[f32], old: &[f32], tolerance: f64) -> bool {
    let scale = 1.0 + new.iter().fold(0f64, |m, &v| m.max((v as f64).abs()));
    let moved = new
        .iter()
        .zip(old)
        .fold(0f64, |m, (&a, &b)| m.max((a as f64 - b as f64).abs()));
    moved <= tolerance * scale
}

/// Runs LSPI from the zero-weight policy; returns the weights (`blocks x features`).
pub fn lspi(
    d: &LinearData,
    t: &Template,
    cfg: &LspiConfig,
    progress: &dyn crate::progress::Progress,
) -> Result<(Vec<f32>, LspiReport)> {
    if d.is_empty() {
        return Err(TrainError::Samples("none to learn from".into()));
    }
    let dim = d.features * d.blocks;
    let fixed = fixed_part(d);
    let ridge = cfg.ridge_per_sample * d.len() as f64;
    let mut report = LspiReport::default();
    let mut w = vec![0f32; dim];
    let mut prev: Option<Vec<u64>> = None;
    progress.start(cfg.max_iterations as u64);
    for it in 1..=cfg.max_iterations {
        let next = d.greedy_next(t, &w)?;
        if let Some(p) = &prev {
            let changed = p.iter().zip(&next.decision).filter(|(a, b)| a != b).count();
            report.changed.push(changed);
            if changed == 0 {
                // The policy did not change, so LSTDQ would return the same weights.
                report.converged = true;
                break;
            }
        }
        let mut a = &fixed.a - discounted_part(d, &next);
        for i in 0..dim {
            a[(i, i)] += ridge;
        }
        let x = solve(&a, &fixed.b, &mut report.warnings)?;
        let new: Vec<f32> = x.iter().map(|&v| v as f32).collect();
        if new.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::Learning("weights overflow f32".into()));
        }
        let settled = settled(&new, &w, cfg.tolerance);
        w = new;
        report.iterations = it;
        prev = Some(next.decision);
        progress.advance();
        if settled {
            report.converged = true;
            break;
        }
    }
    report.warnings.dedup();
    Ok((w, report))
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::chain;
    use crate::progress::Silent;

    fn learn(iterations: usize) -> [[f64; 2]; 2] {
        let (t, d) = chain::linear_data("kind = \"lspi\"", false);
        let cfg = LspiConfig {
            max_iterations: iterations,
            ..LspiConfig::default()
        };
        let (w, _) = lspi(&d, &t, &cfg, &Silent).unwrap();
        chain::table(&t.blob_with(&w).unwrap())
    }

    fn close(got: [[f64; 2]; 2], want: [[f64; 2]; 2]) {
        for s in 0..2 {
            for a in 0..2 {
                assert!(
                    (got[s][a] - want[s][a]).abs() < 1e-5,
                    "Q({s}, {a}) = {} against {}",
                    got[s][a],
                    want[s][a]
                );
            }
        }
    }

    #[test]
    fn lstdq_evaluates_the_first_policy_exactly() {
        // The zero weights' greedy policy goes left everywhere (ties go to block 0):
        // left stays at 0 for ever, and right from state 1 pays 1 once.
        close(learn(1), [[0.0, 0.0], [0.0, 1.0]]);
    }

    #[test]
    fn lspi_reaches_the_chains_optimal_values() {
        // Policy iteration settles in three improvements on a two-state chain.
        close(learn(20), chain::q_star());
    }
}
