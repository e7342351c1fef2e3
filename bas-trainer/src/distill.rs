//! Distilled BAS (`learner.distill`): FQI learns one Extra-Trees forest `F(s, a)` over the
//! state and the action, each target bootstrapping from the best action on the search's
//! grid (Ernst et al. 2005's FQI with the action as an input, maximised exhaustively);
//! then the search's blocks are fitted to `F`: at every search point, each choice is
//! valued by the best `F` over the grid actions it can still reach. A block is its
//! group's mean forest plus its choice's deviation forest, so that the gap between
//! choices is fitted as a function of its own; with `double`, `F` is two half forests,
//! each valuing the other's best action.
//!
//! Why: fitted level by level, BAS estimates the gap between "increase" and "decrease"
//! from values that are mostly the state's, through one regression per level, and at
//! fine resolutions the gaps drown in the trees' noise (EXPERIMENTS.md, fine
//! resolutions). Here the Bellman iterations happen once, on `F`, a whole environment
//! step each, and the blocks learn noise-free targets: what is deployed is still BAS
//! (`bits` queries of `2^n` blocks, or `n x bits` of 2 for the sequential search),
//! answering as `F`'s best grid action would.

use bas_runtime::{Policy, PolicySpec, MAX_ACTION_VARS, MAX_INPUTS};
use rayon::prelude::*;

use crate::dataset::{input, Template};
use crate::error::{Result, TrainError};
use crate::fqi::{export_compact_trees, export_trees, join, leaf_cap, FqiReport};
use crate::problem::{Deploy, FqiTreesConfig, TreeEncoding};
use crate::samples::Samples;
use crate::trees::{self, ActionGrid, Coding, ExtraTreesParams, Forest, GridScratch};
use crate::walk::Walk;

/// Most grid actions distillation enumerates: every target maximises over all of them.
pub const MAX_GRID: usize = 4096;

/// The search's grid in depth-first order of its choices (so that every search node's
/// actions are one contiguous run), and for each step the allowed choices, the first
/// value block of its decision and the number of grid actions below a node of that depth.
struct Grid {
    actions: Vec<[f32; MAX_ACTION_VARS]>,
    allowed: Vec<Vec<usize>>,
    first: Vec<usize>,
    below: Vec<usize>,
    /// Choices of one decision: `2^n` (joint search) or 2 (sequential).
    choices: usize,
}

impl Grid {
    fn of(t: &Template) -> Result<Self> {
        let p = t.policy();
        let start = search_of(&p)?;
        let mut search = start.clone();
        let (mut allowed, mut first, mut below) = (Vec::new(), Vec::new(), Vec::new());
        // Every node of one depth allows the same choices and asks the same blocks (the
        // sequential search's order of variables does not depend on the choices): walk
        // one path to read them.
        while !search.done() {
            let mask = search.allowed_mask();
            let choices: Vec<usize> = (0..search.choices())
                .filter(|&c| mask & (1 << c) != 0)
                .collect();
            first.push(search.first_block());
            search.apply(choices[0]);
            allowed.push(choices);
        }
        let mut size = 1usize;
        below.push(1);
        for choices in allowed.iter().rev() {
            size = size.saturating_mul(choices.len());
            below.push(size);
        }
        below.reverse();
        if size > MAX_GRID {
            return Err(TrainError::Config(format!(
                "learner.distill enumerates the whole grid, at most {MAX_GRID} actions; this one has {size}"
            )));
        }
        let mut actions = Vec::with_capacity(size);
        fn leaves(s: &Walk, allowed: &[Vec<usize>], out: &mut Vec<[f32; MAX_ACTION_VARS]>) {
            if s.done() {
                let mut a = [0f32; MAX_ACTION_VARS];
                s.values(&mut a);
                out.push(a);
                return;
            }
            for &c in &allowed[s.step()] {
                let mut child = s.clone();
                child.apply(c);
                leaves(&child, allowed, out);
            }
        }
        leaves(&start, &allowed, &mut actions);
        Ok(Grid {
            actions,
            allowed,
            first,
            below,
            choices: start.choices(),
        })
    }
}

/// The BAS search whose blocks distillation fits, from the centre.
fn search_of<'s, 'a>(p: &'s Policy<'a>) -> Result<Walk<'s, 'a>> {
    Walk::of(p).ok_or_else(|| {
        TrainError::Config(format!(
            "learner.distill fits the blocks of a BAS search; this controller is {:?}",
            p.controller()
        ))
    })
}

/// `F`'s inputs: the policy's normalised state then action, as the blocks see them.
struct Inputs {
    k: usize,
    sd: usize,
    /// Each grid action's normalised action inputs (`k - sd` each).
    grid: ActionGrid,
}

impl Inputs {
    fn row(p: &Policy<'_>, state: &[f64], action: &[f64]) -> [f32; MAX_INPUTS] {
        let s: Vec<f32> = state.iter().map(|&x| x as f32).collect();
        let a: Vec<f32> = action.iter().map(|&x| x as f32).collect();
        input(p, &s, &a)
    }

    /// `F` at every grid action from the state part of `z`.
    fn all(&self, f: &Forest, z: &[f32; MAX_INPUTS], s: &mut GridScratch, out: &mut [f32]) {
        f.predict_grid(&z[..self.k], self.sd, &self.grid, s, out);
    }

    /// The best `F` over the grid actions from the state part of `z`.
    fn best(&self, f: &Forest, z: &[f32; MAX_INPUTS], s: &mut GridScratch) -> f32 {
        f.max_grid(&z[..self.k], self.sd, &self.grid, s)
    }
}

/// Learns `F` by FQI on `samples` and fits the template's BAS blocks (`bas`: one block
/// per choice over every level; `bas-levels`: one per level and choice; `bas-sequential`:
/// one per variable and choice) to it; returns the spec stored as `deploy` says.
#[allow(clippy::too_many_arguments)]
pub fn fqi_trees_distilled(
    samples: &Samples,
    t: &Template,
    cfg: &FqiTreesConfig,
    params: &ExtraTreesParams,
    deploy: &Deploy,
    gamma: f64,
    seed: u64,
    progress: &dyn crate::progress::Progress,
) -> Result<(PolicySpec, FqiReport)> {
    let n = samples.rows.len();
    if n == 0 {
        return Err(TrainError::Samples("none to learn from".into()));
    }
    let grid = Grid::of(t)?;
    let p = t.policy();
    let (k, sd) = (p.inputs(), p.state_dim());
    let nv = k - sd;
    let zero_state = vec![0f32; sd];
    let inputs = Inputs {
        k,
        sd,
        grid: ActionGrid::new(
            nv,
            &grid
                .actions
                .iter()
                .flat_map(|a| input(&p, &zero_state, &a[..nv])[sd..k].to_vec())
                .collect::<Vec<f32>>(),
        ),
    };
    let z: Vec<[f32; MAX_INPUTS]> = samples
        .rows
        .iter()
        .map(|r| Inputs::row(&p, &r.state, &r.action))
        .collect();
    let z_next: Vec<[f32; MAX_INPUTS]> = samples
        .rows
        .iter()
        .map(|r| Inputs::row(&p, &r.next, &r.action))
        .collect();
    let x: Vec<f32> = z.iter().flat_map(|r| r[..k].iter().copied()).collect();
    let discount = samples.discounts(gamma);
    let reward = samples.rewards();
    let mut report = FqiReport::default();
    progress.start(cfg.iterations as u64 + 1);

    // FQI on F, from Q_1 = r. With `double`, F is two forests of half the trees each:
    // each picks the best grid action and the other values it (double Q-learning), which
    // takes out the upward bias of a maximum over many noisy values.
    let half = ExtraTreesParams {
        n_trees: (params.n_trees / 2).max(1),
        ..*params
    };
    let fit_f = |y: &[f64], s: u64| -> Result<(Forest, Option<Forest>)> {
        Ok(if cfg.double {
            (
                trees::fit(&x, k, y, &half, s)?,
                Some(trees::fit(&x, k, y, &half, s ^ 0xdb1e)?),
            )
        } else {
            (trees::fit(&x, k, y, params, s)?, None)
        })
    };
    let mut y = reward.clone();
    let (mut f, mut g) = fit_f(&y, seed)?;
    report.iterations = 1;
    progress.advance();
    for it in 2..=cfg.iterations {
        let next: Vec<f64> = (0..n)
            .into_par_iter()
            .map_init(
                || {
                    (
                        vec![0f32; grid.actions.len()],
                        vec![0f32; grid.actions.len()],
                        GridScratch::default(),
                    )
                },
                |(qa, qb, scratch), i| {
                    if discount[i] == 0.0 {
                        return reward[i];
                    }
                    let best = match &g {
                        None => f64::from(inputs.best(&f, &z_next[i], scratch)),
                        Some(g) => {
                            inputs.all(&f, &z_next[i], scratch, qa);
                            inputs.all(g, &z_next[i], scratch, qb);
                            let (ja, jb) = (argmax(qa), argmax(qb));
                            0.5 * (f64::from(qb[ja]) + f64::from(qa[jb]))
                        }
                    };
                    reward[i] + discount[i] * best
                },
            )
            .collect();
        let scale = 1.0 + next.iter().fold(0f64, |m, v| m.max(v.abs()));
        let moved = next
            .iter()
            .zip(&y)
            .fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        y = next;
        (f, g) = fit_f(&y, seed ^ ((it as u64) << 32))?;
        report.iterations = it;
        progress.advance();
        if moved <= cfg.tolerance * scale {
            report.converged = true;
            break;
        }
    }
    // The blocks distil the mean of both halves.
    let f = match g {
        Some(g) => join(&f, &g),
        None => f,
    };

    // The blocks' rows: at each depth of two paths from every sample state (towards the
    // sample's own action, which spreads the rows over the grid as the samples do, and
    // towards F's best, where the policy will go), a target for every allowed choice.
    // A group is the blocks one decision chooses among: block `first + c` is choice `c`.
    let group = grid.choices;
    let steps = grid.allowed.len();
    let groups = p.blocks() / group;
    let start = search_of(&p)?;
    type Row = (usize, [f32; MAX_INPUTS], Vec<(usize, f64)>);
    let per_state: Vec<Vec<Row>> = (0..n)
        .into_par_iter()
        .map_init(
            || (vec![0f32; grid.actions.len()], GridScratch::default()),
            |(q, scratch), i| {
                inputs.all(&f, &z[i], scratch, q);
                let taken = nearest(&inputs, &z[i][sd..k]);
                let best = argmax(q);
                let mut out = Vec::new();
                let mut from = usize::MAX;
                for (pi, &leaf) in [taken, best].iter().enumerate() {
                    let mut search = start.clone();
                    let mut lo = 0usize;
                    for depth in 0..steps {
                        let below = grid.below[depth + 1];
                        let j = (leaf - lo) / below;
                        // Until the second path leaves the first, its nodes are the first's.
                        if pi == 0 || depth > from {
                            let mut a = [0f32; MAX_ACTION_VARS];
                            search.values(&mut a);
                            let mut row = z[i];
                            row[sd..k].copy_from_slice(&input(&p, &zero_state, &a[..nv])[sd..k]);
                            let values = grid.allowed[depth]
                                .iter()
                                .enumerate()
                                .map(|(jj, &c)| {
                                    let run = &q[lo + jj * below..lo + (jj + 1) * below];
                                    let v = run.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                                    (c, f64::from(v))
                                })
                                .collect();
                            out.push((grid.first[depth] / group, row, values));
                        }
                        lo += j * below;
                        search.apply(grid.allowed[depth][j]);
                    }
                    if pi == 0 {
                        from = diverge(taken, best, &grid.below);
                    }
                }
                out
            },
        )
        .collect();
    // Per group of blocks (a level, or all of them): the rows, and each choice's rows
    // and their targets' deviations from the row's mean over its choices.
    let mut xs: Vec<Vec<f32>> = vec![Vec::new(); groups];
    let mut means: Vec<Vec<f64>> = vec![Vec::new(); groups];
    let mut devs: Vec<Vec<(Vec<f32>, Vec<f64>)>> =
        vec![vec![(Vec::new(), Vec::new()); group]; groups];
    for (g, row, values) in per_state.into_iter().flatten() {
        let mean = values.iter().map(|v| v.1).sum::<f64>() / values.len().max(1) as f64;
        xs[g].extend_from_slice(&row[..k]);
        means[g].push(2.0 * mean);
        for (c, v) in values {
            devs[g][c].0.extend_from_slice(&row[..k]);
            devs[g][c].1.push(2.0 * (v - mean));
        }
    }

    let encoding = deploy.tree_encoding();
    let mut params = *params;
    let per_block = 2 * params.n_trees.max(1);
    if let Some(budget) = deploy.blob_budget() {
        let most = means.iter().map(Vec::len).max().unwrap_or(1).max(2);
        if let Some(cap) = leaf_cap(&t.spec, per_block, encoding, budget, most)? {
            params.max_leaves = Some(params.max_leaves.map_or(cap, |m| m.min(cap)));
        }
    }
    let coding = (encoding != TreeEncoding::Wide).then(|| {
        let all: Vec<f32> = xs.iter().flatten().copied().collect();
        let targets = means
            .iter()
            .flatten()
            .chain(devs.iter().flatten().flat_map(|d| d.1.iter()));
        let (lo, hi) = targets.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
        Coding {
            grid: Coding::grid_of(&all, k),
            leaves: if encoding == TreeEncoding::CompactF32Leaves {
                bas_runtime::basis::LeafCode::F32
            } else {
                Coding::leaf_code_of(lo, hi)
            },
        }
    });
    // Each block is a forest of its group's mean and one of its choice's deviation, both
    // fitted on twice their targets (the runtime averages over all of the block's trees):
    // the gap between choices, small against the state's part of the value, then comes
    // from one forest fitted to it rather than from the difference of two.
    let mut forests: Vec<Option<Forest>> = vec![None; groups * group];
    for g in 0..groups {
        if means[g].is_empty() {
            continue;
        }
        let seed_g = seed ^ 0xd157_1000 ^ ((g as u64) << 8);
        let mean = trees::fit_coded(&xs[g], k, &means[g], &params, coding.as_ref(), seed_g)?;
        for (c, (x, y)) in devs[g].iter().enumerate() {
            if y.is_empty() {
                continue;
            }
            // The same seed for every choice: with two choices the deviations are each
            // other's negatives, and so are their trees.
            let dev = trees::fit_coded(x, k, y, &params, coding.as_ref(), seed_g ^ 0x5eed)?;
            forests[g * group + c] = Some(join(&mean, &dev));
        }
    }
    let spec = match &coding {
        Some(c) => export_compact_trees(&t.spec, &forests, per_block, c)?,
        None => export_trees(&t.spec, &forests, per_block)?,
    };
    report.distilled_agreement = agreement(&spec, samples, &f, &inputs)?;
    progress.advance();
    Ok((spec, report))
}

/// Per search level, how often the deployed policy's choice agrees with `f`'s best over
/// the grid (`diagnose::greedy_path_against` with `f` as the reference).
fn agreement(
    spec: &PolicySpec,
    samples: &Samples,
    f: &Forest,
    inputs: &Inputs,
) -> Result<Vec<f64>> {
    let image = bas_runtime::trainer_support::PolicyImage::new_checked(spec.clone())?;
    let policy = image.policy()?;
    let states = samples.spread_states(2000);
    let q = |s: &[f32], a: &[f32]| {
        let z = input(&policy, s, a);
        f64::from(f.predict(&z[..inputs.k]))
    };
    let path = crate::diagnose::greedy_path_against(&policy, &states, &q)
        .map_err(|e| TrainError::Config(format!("distillation's check: {e}")))?;
    Ok(path
        .levels
        .iter()
        .map(|l| l.reference.map_or(0.0, |r| r.agrees))
        .collect())
}

/// The first index of the largest value.
fn argmax(q: &[f32]) -> usize {
    (0..q.len()).fold(0, |b, j| if q[j] > q[b] { j } else { b })
}

/// The grid action nearest the normalised action `a` (sum of squares).
fn nearest(inputs: &Inputs, a: &[f32]) -> usize {
    let n = inputs.k - inputs.sd;
    let d = |g: &[f32]| g.iter().zip(a).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
    inputs
        .grid
        .rows()
        .chunks_exact(n)
        .enumerate()
        .fold((0, f32::INFINITY), |(b, bd), (j, g)| {
            let dj = d(g);
            if dj < bd {
                (j, dj)
            } else {
                (b, bd)
            }
        })
        .0
}

/// The first depth at which the paths to grid actions `a` and `b` part.
fn diverge(a: usize, b: usize, below: &[usize]) -> usize {
    (0..below.len() - 1)
        .find(|&d| a / below[d + 1] != b / below[d + 1])
        .unwrap_or(below.len() - 1)
}
