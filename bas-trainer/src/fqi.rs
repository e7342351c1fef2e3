//! Fitted Q-Iteration (Ernst et al. 2005): least-squares regression on the runtime's
//! linear bases, or Extra-Trees.
//!
//! Each iteration regresses `y = r + gamma' max_c Q_k(x', c)` (with the per-sample
//! discount of the binary expansion: 1 inside the search, `gamma` on the last decision,
//! 0 at a terminal state) onto the inputs, one regressor per decision block.

use bas_runtime::basis::{LeafCode, COMPACT_MAX_CODE};
use bas_runtime::trainer_support::{PolicyImage, PolicyValues};
use bas_runtime::{
    BasisSpec, CompactLeavesSpec, CompactSplitSpec, ControllerSpec, Policy, PolicySpec,
    TreeNodeSpec, MAX_INPUTS,
};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use bas_runtime::{Search, MAX_ACTION_VARS};

use crate::dataset::{input, LinearData, Template};
use crate::error::{Result, TrainError};
use crate::expand::BinarySample;
use crate::lspi::solve;
use crate::problem::{Deploy, FqiTreesConfig, TreeEncoding};
use crate::trees::{self, Coding, ExtraTreesParams, Forest, Node};

/// FQI settings (in a spec: `iterations`, `tolerance`, `ridge`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FqiConfig {
    /// Most iterations.
    pub iterations: usize,
    /// Stop when no weight (least squares) or target (trees) moves by more than
    /// `tolerance * (1 + max |.|)`.
    pub tolerance: f64,
    /// Ridge per sample on each block's normal equations (least squares).
    #[serde(rename = "ridge")]
    pub ridge_per_sample: f64,
}

impl Default for FqiConfig {
    fn default() -> Self {
        FqiConfig {
            iterations: 400,
            tolerance: 1e-6,
            ridge_per_sample: crate::lspi::DEFAULT_RIDGE,
        }
    }
}

/// What FQI did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct FqiReport {
    /// Iterations run.
    pub iterations: usize,
    /// Whether the tolerance stopped it before the cap.
    pub converged: bool,
    /// Warnings.
    pub warnings: Vec<String>,
    /// With `learner.distill`, per search level: the share of (at most 2,000) sample
    /// states at which the deployed search's choice can still reach the distilled
    /// forest's best grid action, which says how faithful the blocks are to it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub distilled_agreement: Vec<f64>,
}

/// FQI with least-squares regression; returns the weights.
pub fn fqi_least_squares(
    d: &LinearData,
    t: &Template,
    cfg: &FqiConfig,
    progress: &dyn crate::progress::Progress,
) -> Result<(Vec<f32>, FqiReport)> {
    if d.is_empty() {
        return Err(TrainError::Samples("none to learn from".into()));
    }
    let nf = d.features;
    let mut report = FqiReport::default();
    // Per-block Gram matrices do not change between iterations: factor them once.
    let ridge = cfg.ridge_per_sample * d.len() as f64;
    let mut grams = vec![DMatrix::<f64>::zeros(nf, nf); d.blocks];
    for i in 0..d.len() {
        let g = &mut grams[d.block[i] as usize];
        let phi = d.phi(i);
        for r in 0..nf {
            let pr = phi[r] as f64;
            if pr == 0.0 {
                continue;
            }
            for c in 0..nf {
                g[(r, c)] += pr * phi[c] as f64;
            }
        }
    }
    for g in &mut grams {
        for i in 0..nf {
            g[(i, i)] += ridge.max(1e-12);
        }
    }
    let chol: Vec<Option<nalgebra::Cholesky<f64, nalgebra::Dyn>>> =
        grams.iter().map(|g| g.clone().cholesky()).collect();
    if chol.iter().any(Option::is_none) {
        report
            .warnings
            .push("a block's normal equations are singular; used least squares".into());
    }
    let mut w = vec![0f32; nf * d.blocks];
    progress.start(cfg.iterations as u64);
    for it in 1..=cfg.iterations {
        let next = d.greedy_next(t, &w)?;
        let mut rhs = vec![DVector::<f64>::zeros(nf); d.blocks];
        for i in 0..d.len() {
            let y = d.reward[i] + d.discount[i] * next.value[i] as f64;
            let r = &mut rhs[d.block[i] as usize];
            for (x, &p) in r.iter_mut().zip(d.phi(i)) {
                *x += y * p as f64;
            }
        }
        let mut new = Vec::with_capacity(w.len());
        for b in 0..d.blocks {
            let x = match &chol[b] {
                Some(c) => c.solve(&rhs[b]),
                None => solve(&grams[b], &rhs[b], &mut report.warnings)?,
            };
            new.extend(x.iter().map(|&v| v as f32));
        }
        if new.iter().any(|v| !v.is_finite()) {
            return Err(TrainError::Learning("FQI weights are not finite".into()));
        }
        let settled = crate::lspi::settled(&new, &w, cfg.tolerance);
        w = new;
        report.iterations = it;
        progress.advance();
        if settled {
            report.converged = true;
            break;
        }
    }
    report.warnings.dedup();
    Ok((w, report))
}

/// Samples for tree-based FQI: normalised inputs and next inputs.
#[derive(Clone, Debug)]
pub struct TreeData {
    /// Inputs per sample.
    pub inputs: usize,
    /// Number of blocks.
    pub blocks: usize,
    /// `n x inputs` normalised inputs.
    pub z: Vec<f32>,
    /// `n x inputs` normalised next inputs.
    pub z_next: Vec<f32>,
    /// Block of each sample.
    pub block: Vec<u16>,
    /// Allowed blocks at each next input.
    pub allowed: Vec<u64>,
    /// Rewards.
    pub reward: Vec<f64>,
    /// Discounts.
    pub discount: Vec<f64>,
    /// Joint BAS: choices per search point (`2^n`), and for every sample the inputs of
    /// each choice's next point inside the search (`n x children x inputs`; a choice not
    /// allowed repeats the point). Empty otherwise.
    pub children: usize,
    /// See [`children`](Self::children).
    pub z_children: Vec<f32>,
}

impl TreeData {
    /// From expanded binary samples (BAS).
    pub fn from_binary(binary: &[BinarySample], t: &Template) -> Self {
        let p = t.policy();
        let k = p.inputs();
        let (mut z, mut z_next) = (Vec::new(), Vec::new());
        for b in binary {
            z.extend_from_slice(&input(&p, &b.state, &b.point)[..k]);
            z_next.extend_from_slice(&input(&p, &b.next_state, &b.next_point)[..k]);
        }
        let (children, z_children) = if binary.iter().all(|b| b.variable.is_none()) {
            children_inputs(binary, &p)
        } else {
            (0, Vec::new())
        };
        TreeData {
            inputs: k,
            blocks: p.blocks(),
            z,
            z_next,
            block: binary
                .iter()
                .map(|b| crate::dataset::block_of(&p, b))
                .collect(),
            allowed: crate::dataset::next_masks(&p, binary),
            reward: binary.iter().map(|b| b.reward).collect(),
            discount: binary.iter().map(|b| b.discount).collect(),
            children,
            z_children,
        }
    }

    /// From environment samples for a discrete controller.
    pub fn from_discrete(
        samples: &crate::samples::Samples,
        t: &Template,
        gamma: f64,
    ) -> Result<Self> {
        let bas_runtime::ControllerSpec::Discrete { actions } = &t.spec.controller else {
            return Err(TrainError::Config("not a discrete controller".into()));
        };
        let p = t.policy();
        let k = p.inputs();
        let f = |v: &[f64]| v.iter().map(|&x| x as f32).collect::<Vec<_>>();
        let (mut z, mut z_next) = (Vec::new(), Vec::new());
        for r in &samples.rows {
            z.extend_from_slice(&input(&p, &f(&r.state), &[])[..k]);
            z_next.extend_from_slice(&input(&p, &f(&r.next), &[])[..k]);
        }
        Ok(TreeData {
            inputs: k,
            blocks: p.blocks(),
            z,
            z_next,
            block: samples
                .rows
                .iter()
                .map(|r| crate::dataset::nearest_listed(actions, &r.action) as u16)
                .collect(),
            allowed: vec![(1u64 << p.blocks()) - 1; samples.rows.len()],
            reward: samples.rewards(),
            discount: samples.discounts(gamma),
            children: 0,
            z_children: Vec::new(),
        })
    }

    fn len(&self) -> usize {
        self.block.len()
    }
}

/// Each joint-BAS sample's children: the inputs of the next point of every choice,
/// replaying the runtime's [`Search`] along each transition's decisions (the expansion
/// writes them in order, step 0 first).
fn children_inputs(binary: &[BinarySample], p: &Policy<'_>) -> (usize, Vec<f32>) {
    let spaces = p.actions();
    let n = spaces.len();
    let g = 1usize << n;
    let k = p.inputs();
    let mut out = Vec::with_capacity(binary.len() * g * k);
    let mut search = Search::new(spaces);
    let mut point = [0f32; MAX_ACTION_VARS];
    for b in binary {
        if b.step == 0 {
            search = Search::new(spaces);
        }
        for c in 0..g {
            let mut child = search.clone();
            child.apply(c);
            child.values(&mut point);
            out.extend_from_slice(&input(p, &b.state, &point[..n])[..k]);
        }
        search.apply(b.choice);
    }
    (g, out)
}

/// The trees of `a` then those of `b`, as one forest.
pub(crate) fn join(a: &Forest, b: &Forest) -> Forest {
    let base = a.nodes.len() as u32;
    let mut f = a.clone();
    f.roots.extend(b.roots.iter().map(|r| r + base));
    f.nodes.extend(b.nodes.iter().map(|n| Node {
        right: if n.is_leaf() { n.right } else { n.right + base },
        ..*n
    }));
    f.codes.extend_from_slice(&b.codes);
    f
}

/// FQI with Extra-Trees; returns the template's spec with the trees of the last
/// iteration as its basis, stored as `deploy` says.
///
/// With the compact encoding every forest is fitted on the encoding's grids (see
/// [`Coding`]: the inputs' thresholds, and `u16` leaf codes spanning that iteration's
/// targets) and each iteration's targets are computed by the runtime itself from the
/// blob of the previous iteration's forests (`Policy::block_values`), so the values
/// training bootstraps from are those the deployed policy computes, bit for bit. With
/// `deploy.max_blob_bytes` every tree is grown to at most the leaves that fit (the
/// bytes of a blob whose every tree has that many), and a budget too small for trees of
/// two leaves is refused, saying by how much.
///
/// With `bas-levels` each search level has its own blocks, and `cfg.backward` refits the
/// levels from the deepest up within an iteration, each level's targets computed from
/// the level below it as just refitted: the same Bellman equations on the same samples,
/// a whole environment step per iteration. Compact leaves then span the values'
/// a-priori bounds (the rewards over `1 - gamma`), since one leaf code serves every
/// level. With `cfg.double` each target is the double estimate: each half of a block's
/// trees picks the best next choice and the other half values it.
/// Every scheme and encoding bootstraps from the runtime's own evaluation of the blob,
/// so the values FQI learns from are those the deployed policy computes.
pub fn fqi_trees(
    d: &TreeData,
    t: &Template,
    cfg: &FqiTreesConfig,
    params: &ExtraTreesParams,
    deploy: &Deploy,
    seed: u64,
    progress: &dyn crate::progress::Progress,
) -> Result<(PolicySpec, FqiReport)> {
    let n = d.len();
    if n == 0 {
        return Err(TrainError::Samples("none to learn from".into()));
    }
    let k = d.inputs;
    let encoding = deploy.tree_encoding();
    let mut params = *params;
    let mut report = FqiReport::default();
    // Rows of each block, and their inputs, gathered once.
    let rows: Vec<Vec<usize>> = (0..d.blocks)
        .map(|b| (0..n).filter(|&i| d.block[i] as usize == b).collect())
        .collect();
    if let Some(budget) = deploy.blob_budget() {
        let most_rows = rows.iter().map(Vec::len).max().unwrap_or(1).max(2);
        if let Some(cap) = leaf_cap(&t.spec, params.n_trees, encoding, budget, most_rows)? {
            params.max_leaves = Some(params.max_leaves.map_or(cap, |m| m.min(cap)));
        }
    }
    let xs: Vec<Vec<f32>> = rows
        .iter()
        .map(|r| {
            r.iter()
                .flat_map(|&i| d.z[i * k..(i + 1) * k].iter().copied())
                .collect()
        })
        .collect();
    let levels = matches!(t.spec.controller, ControllerSpec::BasLevels);
    let backward = levels && cfg.backward.unwrap_or(true);
    let siblings = backward && cfg.siblings && d.children > 0 && !d.z_children.is_empty();
    // With siblings every block holds a level's mean forest and its own deviation one.
    let fitted_trees = params.n_trees.max(1);
    if siblings {
        params.n_trees = 2 * fitted_trees;
    }
    if cfg.double && params.n_trees < 2 {
        return Err(TrainError::Config(
            "the double estimator needs at least 2 trees per block".into(),
        ));
    }
    // Blocks of one query: a level's for bas-levels, else all of them.
    let group = if levels {
        1usize << t.spec.actions.len()
    } else {
        d.blocks
    };
    let groups = d.blocks / group.max(1);
    // Refitted together, in order: the levels deepest first, or every block at once.
    let order: Vec<std::ops::Range<usize>> = if backward {
        (0..groups)
            .rev()
            .map(|l| l * group..(l + 1) * group)
            .collect()
    } else {
        std::iter::once(0..d.blocks).collect()
    };
    let grid = (encoding != TreeEncoding::Wide).then(|| Coding::grid_of(&d.z, k));
    // One leaf code for the whole sweep: the values' a-priori bounds.
    let fixed_leaves = match (&grid, encoding, backward) {
        (Some(_), TreeEncoding::Compact, true) => {
            Some(value_bounds_code(d, f64::from(t.spec.discount), siblings)?)
        }
        _ => None,
    };
    let per_block = params.n_trees.max(1);
    let mut forests: Vec<Option<Forest>> = vec![None; d.blocks];
    // Each group's policy image (`None`: not fitted, every value 0) and the coding it was
    // fitted with, for the runtime's values.
    let mut models: Vec<Option<PolicyImage>> = vec![None; groups];
    let mut coding: Option<Coding> = None;
    let mut y: Vec<f64> = vec![0.0; n];
    progress.start(cfg.iterations as u64);
    for it in 1..=cfg.iterations {
        let prev_y = y.clone();
        for range in &order {
            let level = range.start / group;
            if siblings && level + 1 < groups {
                let c = match (&grid, fixed_leaves) {
                    (Some(g), Some(leaves)) => Some(Coding {
                        grid: g.clone(),
                        leaves,
                    }),
                    (Some(g), None) => Some(Coding {
                        grid: g.clone(),
                        leaves: LeafCode::F32,
                    }),
                    (None, _) => None,
                };
                let fit = SiblingFit {
                    d,
                    rows: &rows,
                    level,
                    group,
                    params: &ExtraTreesParams {
                        n_trees: fitted_trees,
                        ..params
                    },
                    coding: c.as_ref(),
                    seed: seed ^ ((it as u64) << 32) ^ (range.start as u64),
                };
                let fitted = fit.run(&models, &t.policy(), &mut y)?;
                for (b, f) in range.clone().zip(fitted) {
                    forests[b] = f;
                }
                coding = c.or(coding);
                models[level] = Some(group_image(
                    t,
                    &forests[range.clone()],
                    levels,
                    per_block,
                    coding.as_ref(),
                )?);
                continue;
            }
            let fit_rows: Vec<usize> = range
                .clone()
                .flat_map(|b| rows[b].iter().copied())
                .collect();
            // Targets from the current forests (Q_0 = 0): the previous iteration's, or
            // this one's for the levels a backward sweep has refitted.
            let best = next_best(d, &models, group, &fit_rows, cfg.double)?;
            for (&i, b) in fit_rows.iter().zip(best) {
                y[i] = d.reward[i] + d.discount[i] * b;
            }
            if let Some(g) = &grid {
                if coding.is_none() || fixed_leaves.is_none() {
                    let leaves = match (fixed_leaves, encoding) {
                        (Some(c), _) => c,
                        (None, TreeEncoding::CompactF32Leaves) => LeafCode::F32,
                        _ => {
                            let (lo, hi) = fit_rows
                                .iter()
                                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &i| {
                                    (a.min(y[i]), b.max(y[i]))
                                });
                            Coding::leaf_code_of(lo, hi)
                        }
                    };
                    coding = Some(Coding {
                        grid: g.clone(),
                        leaves,
                    });
                }
            }
            for b in range.clone() {
                if rows[b].is_empty() {
                    forests[b] = None;
                    continue;
                }
                let yb: Vec<f64> = rows[b].iter().map(|&i| y[i]).collect();
                let seed_b = seed ^ ((it as u64) << 32) ^ (b as u64);
                forests[b] = Some(trees::fit_coded(
                    &xs[b],
                    k,
                    &yb,
                    &params,
                    coding.as_ref(),
                    seed_b,
                )?);
            }
            for gi in range.start / group..range.end / group {
                models[gi] = Some(group_image(
                    t,
                    &forests[gi * group..(gi + 1) * group],
                    levels,
                    per_block,
                    coding.as_ref(),
                )?);
            }
        }
        let scale = 1.0 + y.iter().fold(0f64, |m, v| m.max(v.abs()));
        let moved = y
            .iter()
            .zip(&prev_y)
            .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        report.iterations = it;
        progress.advance();
        if it > 1 && moved <= cfg.tolerance * scale {
            report.converged = true;
            break;
        }
    }
    let spec = match &coding {
        Some(c) => export_compact_trees(&t.spec, &forests, per_block, c)?,
        None => export_trees(&t.spec, &forests, per_block)?,
    };
    Ok((spec, report))
}

/// One level above the last of a backward sweep with siblings: every sample of the
/// level gets a target for each choice (the best value at that choice's next point by
/// the level below, just refitted: inside the search that point needs no plant), the
/// level is fitted as one forest of the choices' mean and one of each choice's deviation
/// from it, on the same samples, and block `c` is the two forests together (each fitted
/// on twice its target, so that the mean over both is the choice's value). The
/// difference between two choices then comes from one forest fitted to it, not from two
/// forests fitted to values that are mostly the state's.
struct SiblingFit<'a> {
    d: &'a TreeData,
    rows: &'a [Vec<usize>],
    level: usize,
    group: usize,
    params: &'a ExtraTreesParams,
    coding: Option<&'a Coding>,
    seed: u64,
}

impl SiblingFit<'_> {
    /// The level's forests, block by block; writes the taken choice's target into `y`.
    fn run(
        &self,
        models: &[Option<PolicyImage>],
        p: &Policy<'_>,
        y: &mut [f64],
    ) -> Result<Vec<Option<Forest>>> {
        let (d, g, k) = (self.d, self.group, self.d.inputs);
        let first = self.level * g;
        let rows: Vec<usize> = (first..first + g)
            .flat_map(|b| self.rows[b].iter().copied())
            .collect();
        if rows.is_empty() {
            return Ok(vec![None; g]);
        }
        let allowed = crate::dataset::allowed_mask(p, self.level as u8) >> first;
        let choices: Vec<usize> = (0..g).filter(|&c| allowed & (1 << c) != 0).collect();
        // Targets per (row, choice), from the next level's blob.
        let next = match models.get(self.level + 1) {
            Some(Some(image)) => Some(image.policy()?),
            _ => None,
        };
        let targets: Vec<Vec<f64>> = rows
            .par_iter()
            .map(|&i| {
                let mask = d.allowed[i] >> ((self.level + 1) * g);
                (0..g)
                    .map(|c| match &next {
                        Some(np) if mask != 0 => {
                            let at = (i * g + c) * k;
                            f64::from(np.greedy(&d.z_children[at..at + k], mask).1)
                        }
                        _ => 0.0,
                    })
                    .collect()
            })
            .collect();
        let means: Vec<f64> = targets
            .iter()
            .map(|t| choices.iter().map(|&c| t[c]).sum::<f64>() / choices.len().max(1) as f64)
            .collect();
        for (r, &i) in rows.iter().enumerate() {
            y[i] = targets[r][d.block[i] as usize - first];
        }
        let xs: Vec<f32> = rows
            .iter()
            .flat_map(|&i| d.z[i * k..(i + 1) * k].iter().copied())
            .collect();
        let twice = |v: Vec<f64>| v.into_iter().map(|x| 2.0 * x).collect::<Vec<_>>();
        let mean_forest = trees::fit_coded(
            &xs,
            k,
            &twice(means.clone()),
            self.params,
            self.coding,
            self.seed,
        )?;
        let mut out = vec![None; g];
        for &c in &choices {
            let dev: Vec<f64> = targets.iter().zip(&means).map(|(t, m)| t[c] - m).collect();
            // The same seed for every choice: with two choices the deviations are each
            // other's negatives, and so are their trees.
            let dev_forest = trees::fit_coded(
                &xs,
                k,
                &twice(dev),
                self.params,
                self.coding,
                self.seed ^ 0x5eed,
            )?;
            out[c] = Some(join(&mean_forest, &dev_forest));
        }
        Ok(out)
    }
}

/// The `u16` leaf code spanning every value the samples' rewards allow:
/// `[min(0, r_min), max(0, r_max)] / (1 - gamma)`, `gamma` the problem's discount
/// (inside the search the discount is 1 and the reward 0, which keeps a value in range).
fn value_bounds_code(d: &TreeData, gamma: f64, siblings: bool) -> Result<LeafCode> {
    let ends = d
        .reward
        .iter()
        .fold((0f64, 0f64), |(lo, hi), &r| (lo.min(r), hi.max(r)));
    if gamma >= 1.0 || gamma.is_nan() || !ends.0.is_finite() || !ends.1.is_finite() {
        return Err(TrainError::Config(
            "compact u16 leaves need a discount below 1 for the backward sweep's value bounds; use tree_encoding = \"compact-f32-leaves\"".into(),
        ));
    }
    let (lo, hi) = (ends.0 / (1.0 - gamma), ends.1 / (1.0 - gamma));
    // Sibling fits store twice the mean and twice each deviation from it.
    Ok(if siblings {
        let w = 2.0 * (hi - lo);
        Coding::leaf_code_of((2.0 * lo).min(-w), (2.0 * hi).max(w))
    } else {
        Coding::leaf_code_of(lo, hi)
    })
}

/// The policy image of one group's forests, for the runtime's values: the template
/// itself when the group is every block, else a BAS policy whose blocks are that level's
/// (the same trees, grids and leaf code, so the same values bit for bit).
fn group_image(
    t: &Template,
    forests: &[Option<Forest>],
    levels: bool,
    per_block: usize,
    coding: Option<&Coding>,
) -> Result<PolicyImage> {
    let spec = if levels {
        PolicySpec {
            controller: ControllerSpec::Bas,
            ..t.spec.clone()
        }
    } else {
        t.spec.clone()
    };
    let spec = match coding {
        Some(c) => export_compact_trees(&spec, forests, per_block, c)?,
        None => export_trees(&spec, forests, per_block)?,
    };
    Ok(PolicyImage::new_checked(spec)?)
}

/// The group of `group` blocks that the allowed mask `allowed` lies in.
fn group_of(allowed: u64, group: usize) -> usize {
    allowed.trailing_zeros() as usize / group.max(1)
}

/// For each of `rows`, the value its target bootstraps from: 0 at a terminal sample or
/// with nothing allowed, else the largest allowed value at its next input, as the
/// runtime computes it from `models` (the image of each group of `group` blocks; `None`
/// gives 0). With `double`, the double estimate instead: each half of a block's trees
/// picks the best choice by its own mean, the other half's mean values it, and the two
/// estimates are averaged.
pub(crate) fn next_best(
    d: &TreeData,
    models: &[Option<PolicyImage>],
    group: usize,
    rows: &[usize],
    double: bool,
) -> Result<Vec<f64>> {
    let live = |i: usize| d.discount[i] != 0.0 && d.allowed[i] != 0;
    let mut needed = vec![false; models.len()];
    for &i in rows.iter().filter(|&&i| live(i)) {
        if let Some(n) = needed.get_mut(group_of(d.allowed[i], group)) {
            *n = true;
        }
    }
    let policies = models
        .iter()
        .zip(&needed)
        .map(|(m, &need)| match (m, need) {
            (Some(image), true) => image.policy().map(Some),
            _ => Ok(None),
        })
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let k = d.inputs;
    if !double {
        return Ok(batched_best(d, &policies, group, rows, live));
    }
    Ok(rows
        .par_iter()
        .map(|&i| {
            if !live(i) {
                return 0.0;
            }
            let g = group_of(d.allowed[i], group);
            let Some(Some(p)) = policies.get(g) else {
                return 0.0;
            };
            let mask = d.allowed[i] >> (g * group);
            double_estimate(p, &d.z_next[i * k..(i + 1) * k], mask)
        })
        .collect())
}

/// [`next_best`]'s greedy values, in chunks of rows whose next inputs walk each block's
/// trees tree by tree (`tree_block_rows`: the runtime's bits, with a tree's nodes in
/// cache while a chunk walks it); a linear basis goes row by row through `greedy`.
fn batched_best(
    d: &TreeData,
    policies: &[Option<Policy<'_>>],
    group: usize,
    rows: &[usize],
    live: impl Fn(usize) -> bool + Sync,
) -> Vec<f64> {
    const ROWS: usize = 4096;
    let k = d.inputs;
    rows.par_chunks(ROWS)
        .flat_map_iter(|chunk| {
            let mut best = vec![0f64; chunk.len()];
            for (g, p) in policies.iter().enumerate() {
                let Some(p) = p else { continue };
                let mine: Vec<usize> = (0..chunk.len())
                    .filter(|&r| live(chunk[r]) && group_of(d.allowed[chunk[r]], group) == g)
                    .collect();
                if mine.is_empty() {
                    continue;
                }
                let zs: Vec<f32> = mine
                    .iter()
                    .flat_map(|&r| d.z_next[chunk[r] * k..(chunk[r] + 1) * k].iter().copied())
                    .collect();
                let mut values = vec![0f32; mine.len() * p.blocks()];
                let walked = (0..p.blocks()).all(|b| {
                    p.tree_block_rows(&zs, b, &mut values[b * mine.len()..(b + 1) * mine.len()])
                });
                let mut row = vec![0f32; p.blocks()];
                for (j, &r) in mine.iter().enumerate() {
                    let mask = d.allowed[chunk[r]] >> (g * group);
                    let z = &zs[j * k..(j + 1) * k];
                    best[r] = f64::from(if walked {
                        for (b, v) in row.iter_mut().enumerate() {
                            *v = values[b * mine.len() + j];
                        }
                        bas_runtime::trainer_support::argmax(&row, mask).1
                    } else {
                        p.greedy(z, mask).1
                    });
                }
            }
            best
        })
        .collect()
}

/// The mean of each half of every block's trees at `z`: `(first half, second half)`.
pub(crate) fn half_means(p: &Policy<'_>, z: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let per_block = match p.basis() {
        bas_runtime::Basis::Trees(t) => t.trees_per_block(),
        bas_runtime::Basis::CompactTrees(t) => t.trees_per_block(),
        _ => 0,
    };
    let mut leaves = vec![0f32; per_block];
    let (mut a, mut b) = (vec![0f64; p.blocks()], vec![0f64; p.blocks()]);
    for c in 0..p.blocks() {
        let n = p.tree_values(z, c, &mut leaves);
        let h = n / 2;
        let mean = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len().max(1) as f64;
        a[c] = mean(&leaves[..h]);
        b[c] = mean(&leaves[h..n]);
    }
    (a, b)
}

/// The double estimate of the best allowed value at `z` (see [`next_best`]).
fn double_estimate(p: &Policy<'_>, z: &[f32], mask: u64) -> f64 {
    let (a, b) = half_means(p, z);
    let pick = |v: &[f64]| {
        (0..v.len())
            .filter(|&c| mask & (1 << c) != 0)
            .fold(None, |best: Option<usize>, c| match best {
                Some(j) if v[j] >= v[c] => Some(j),
                _ => Some(c),
            })
    };
    match (pick(&a), pick(&b)) {
        (Some(ca), Some(cb)) => 0.5 * (b[ca] + a[cb]),
        _ => 0.0,
    }
}

/// A tree of `leaves` leaves (at least 1), as balanced as it gets, in pre-order from
/// index `base`: the shape whose bytes bound those of any tree with as many leaves.
fn balanced(leaves: usize, base: u32, out: &mut Vec<Node>) {
    if leaves <= 1 {
        out.push(Node {
            feature: trees::LEAF,
            value: 0.0,
            right: 0,
        });
        return;
    }
    let at = out.len();
    out.push(Node {
        feature: 0,
        value: 0.0,
        right: 0,
    });
    balanced(leaves / 2, base, out);
    out[at].right = base + out.len() as u32;
    balanced(leaves - leaves / 2, base, out);
}

/// Bytes of the blob of `template` whose every one of `n_trees` trees per block has
/// `leaves` leaves, stored as `encoding`.
pub fn tree_blob_bytes(
    template: &PolicySpec,
    blocks: usize,
    n_trees: usize,
    encoding: TreeEncoding,
    leaves: usize,
) -> Result<usize> {
    let mut forest = Forest::default();
    for _ in 0..n_trees {
        let base = forest.nodes.len() as u32;
        forest.roots.push(base);
        let mut tree = Vec::new();
        balanced(leaves, 0, &mut tree);
        for mut node in tree {
            if node.feature != trees::LEAF {
                node.right += base;
            }
            forest.nodes.push(node);
        }
    }
    forest.codes = vec![0; forest.nodes.len()];
    let forests = vec![Some(forest); blocks];
    let inputs = match &template.basis {
        BasisSpec::Trees { inputs, .. } => *inputs as usize,
        _ => return Err(TrainError::Config("template has no tree basis".into())),
    };
    let spec = match encoding {
        TreeEncoding::Wide => export_trees(template, &forests, n_trees)?,
        _ => {
            let c = Coding {
                grid: vec![(0.0, 1.0); inputs],
                leaves: if encoding == TreeEncoding::CompactF32Leaves {
                    LeafCode::F32
                } else {
                    LeafCode::U16 {
                        offset: 0.0,
                        scale: 1.0,
                    }
                },
            };
            export_compact_trees(template, &forests, n_trees, &c)?
        }
    };
    Ok(spec.to_blob()?.len())
}

/// The most leaves per tree with which `n_trees` trees per block fit in `budget` bytes,
/// or `None` when trees of `most` leaves (as many as a block has samples) fit; an
/// error, saying by how much, when not even two leaves a tree fit.
pub(crate) fn leaf_cap(
    template: &PolicySpec,
    n_trees: usize,
    encoding: TreeEncoding,
    budget: usize,
    most: usize,
) -> Result<Option<usize>> {
    let blocks = Template::new(template.clone())?.policy().blocks();
    let bytes = |leaves| tree_blob_bytes(template, blocks, n_trees, encoding, leaves);
    let least = bytes(2)?;
    if least > budget {
        return Err(TrainError::Budget {
            needed: least,
            budget,
            what: format!(
                "{} trees of 2 leaves, {encoding:?}",
                blocks * n_trees.max(1)
            )
            .to_lowercase(),
        });
    }
    if bytes(most)? <= budget {
        return Ok(None);
    }
    // bytes(lo) <= budget < bytes(hi).
    let (mut lo, mut hi) = (2usize, most);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if bytes(mid)? <= budget {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(Some(lo))
}

/// Writes per-block forests fitted with `coding` into the runtime's compact tree
/// basis: each tree's splits and leaves in pre-order, child indices inside the tree
/// (`u16` when every tree's fit, else `u32`). A block that had no samples gets single
/// leaves of the code nearest 0.
pub fn export_compact_trees(
    spec: &PolicySpec,
    forests: &[Option<Forest>],
    per_block: usize,
    coding: &Coding,
) -> Result<PolicySpec> {
    let inputs = match &spec.basis {
        BasisSpec::Trees { inputs, .. } | BasisSpec::CompactTrees { inputs, .. } => *inputs,
        _ => return Err(TrainError::Config("template has no tree basis".into())),
    };
    if inputs as usize > MAX_INPUTS || coding.grid.len() != inputs as usize {
        return Err(TrainError::Config("tree inputs and grids disagree".into()));
    }
    let (mut roots, mut splits, mut codes, mut values) = (vec![], vec![], vec![], vec![]);
    // Largest index inside one tree.
    let mut widest = 0usize;
    let zero_code = match coding.leaves {
        LeafCode::U16 { offset, scale } => (-f64::from(offset) / f64::from(scale))
            .round()
            .clamp(0.0, f64::from(COMPACT_MAX_CODE))
            as u16,
        LeafCode::F32 => 0,
    };
    for f in forests {
        match f {
            Some(f) if f.n_trees() == per_block && f.codes.len() == f.nodes.len() => {
                for t in 0..f.n_trees() {
                    let range = f.tree_range(t);
                    roots.push(splits.len() as u32);
                    let base = (splits.len(), codes.len().max(values.len()));
                    rewrite(f, range.start, &mut splits, &mut codes, &mut values, base)?;
                    let leaves = codes.len().max(values.len()) - base.1;
                    widest = widest.max(leaves);
                }
            }
            Some(_) => return Err(TrainError::Config("forest without codes".into())),
            None => {
                for _ in 0..per_block {
                    roots.push(splits.len() as u32);
                    codes.push(zero_code);
                    values.push(0.0);
                }
            }
        }
    }
    let leaves = match coding.leaves {
        LeafCode::F32 => CompactLeavesSpec::F32 { values },
        LeafCode::U16 { offset, scale } => CompactLeavesSpec::U16 {
            offset,
            scale,
            codes,
        },
    };
    Ok(PolicySpec {
        basis: BasisSpec::CompactTrees {
            inputs,
            trees_per_block: u16::try_from(per_block)
                .map_err(|_| TrainError::Config("too many trees".into()))?,
            index_bytes: if widest <= usize::from(u16::MAX) + 1 {
                2
            } else {
                4
            },
            grid: coding.grid.clone(),
            roots,
            splits,
            leaves,
        },
        weights: vec![],
        ..spec.clone()
    })
}

/// Appends the subtree at node `i` of `f` in the compact layout; returns whether it is
/// a leaf and its index inside its tree (`base`: the tree's first split and leaf).
fn rewrite(
    f: &Forest,
    i: usize,
    splits: &mut Vec<CompactSplitSpec>,
    codes: &mut Vec<u16>,
    values: &mut Vec<f32>,
    base: (usize, usize),
) -> Result<(bool, u32)> {
    let node = f.nodes[i];
    if node.is_leaf() {
        codes.push(f.codes[i]);
        values.push(node.value);
        return Ok((true, (codes.len() - 1 - base.1) as u32));
    }
    let s = splits.len();
    splits.push(CompactSplitSpec {
        feature: u8::try_from(node.feature)
            .map_err(|_| TrainError::Config("tree input out of range".into()))?,
        threshold: f.codes[i],
        left_leaf: false,
        right_leaf: false,
        right: 0,
    });
    let (left_leaf, _) = rewrite(f, i + 1, splits, codes, values, base)?;
    let (right_leaf, right) = rewrite(f, node.right as usize, splits, codes, values, base)?;
    let sp = &mut splits[s];
    sp.left_leaf = left_leaf;
    sp.right_leaf = right_leaf;
    sp.right = right;
    Ok((false, (s - base.0) as u32))
}

/// Writes per-block forests into the runtime's tree-ensemble basis. A block that had no
/// samples gets constant zero trees.
pub fn export_trees(
    spec: &PolicySpec,
    forests: &[Option<Forest>],
    per_block: usize,
) -> Result<PolicySpec> {
    let inputs = match &spec.basis {
        BasisSpec::Trees { inputs, .. } => *inputs,
        _ => return Err(TrainError::Config("template has no tree basis".into())),
    };
    if inputs as usize > MAX_INPUTS {
        return Err(TrainError::Config("too many tree inputs".into()));
    }
    let mut roots = Vec::new();
    let mut nodes: Vec<TreeNodeSpec> = Vec::new();
    for f in forests {
        match f {
            Some(f) if f.n_trees() == per_block => {
                for t in 0..f.n_trees() {
                    let start = f.roots[t] as usize;
                    let end = f.roots.get(t + 1).map_or(f.nodes.len(), |&r| r as usize);
                    let base = nodes.len() as u32;
                    roots.push(base);
                    for node in &f.nodes[start..end] {
                        let leaf = node.feature == trees::LEAF;
                        nodes.push(TreeNodeSpec {
                            feature: (!leaf).then_some(node.feature),
                            value: node.value,
                            right: if leaf {
                                0
                            } else {
                                node.right - start as u32 + base
                            },
                        });
                    }
                }
            }
            _ => {
                for _ in 0..per_block {
                    roots.push(nodes.len() as u32);
                    nodes.push(TreeNodeSpec {
                        feature: None,
                        value: 0.0,
                        right: 0,
                    });
                }
            }
        }
    }
    Ok(PolicySpec {
        basis: BasisSpec::Trees {
            inputs,
            trees_per_block: u16::try_from(per_block)
                .map_err(|_| TrainError::Config("too many trees".into()))?,
            roots,
            nodes,
        },
        weights: vec![],
        ..spec.clone()
    })
}

#[cfg(test)]
mod test {
    use super::*;
    use crate::chain::{self, GAMMA};
    use crate::progress::Silent;

    fn close(got: [[f64; 2]; 2], want: impl Fn(u8, bool) -> f64, tol: f64) {
        for s in 0..2u8 {
            for (a, right) in [false, true].into_iter().enumerate() {
                let w = want(s, right);
                let g = got[usize::from(s)][a];
                assert!(
                    (g - w).abs() <= tol * (1.0 + w.abs()),
                    "Q({s}, {a}) = {g} against {w}"
                );
            }
        }
    }

    fn least_squares(iterations: usize) -> [[f64; 2]; 2] {
        let (t, d) = chain::linear_data("kind = \"fqi\"", false);
        let cfg = FqiConfig {
            iterations,
            ..FqiConfig::default()
        };
        let (w, _) = fqi_least_squares(&d, &t, &cfg, &Silent).unwrap();
        chain::table(&t.blob_with(&w).unwrap())
    }

    #[test]
    fn least_squares_fqi_is_value_iteration_on_the_chain() {
        for k in 1..=4 {
            close(least_squares(k), |s, r| chain::q(k, s, r), 1e-6);
        }
        let q = chain::q_star();
        close(
            least_squares(400),
            |s, r| q[usize::from(s)][usize::from(r)],
            1e-4,
        );
    }

    #[test]
    fn tree_fqi_is_value_iteration_on_the_chain() {
        let problem = chain::problem(
            "kind = \"trees\"\ntrees = 3\nn_min = 2",
            "kind = \"fqi-trees\"\niterations = 1",
        );
        let t = problem.template().unwrap();
        let d = TreeData::from_discrete(&chain::samples(1), &t, GAMMA).unwrap();
        let params = problem.tree_params().unwrap();
        // The 12-byte trees, whose leaves are the targets' f32 (no budget, no codes).
        let wide = Deploy {
            max_blob_bytes: Some(crate::problem::Limit::Unbounded),
            ..Deploy::default()
        };
        for k in 1..=4 {
            let cfg = FqiTreesConfig {
                iterations: k,
                ..FqiTreesConfig::default()
            };
            let (spec, report) = fqi_trees(&d, &t, &cfg, &params, &wide, 7, &Silent).unwrap();
            assert_eq!(report.iterations, k);
            let blob = spec.to_blob().unwrap();
            // Every leaf holds one sample: the regression is exact, up to f32.
            close(chain::table(&blob), |s, r| chain::q(k, s, r), 1e-6);
        }
    }
}
