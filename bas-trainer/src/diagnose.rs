//! Where a BAS policy's search loses its way at fine resolutions: along the greedy path
//! of each state, level by level, the value of the choice taken, the gap between it and
//! the runner-up, and, for tree ensembles, how large that gap is against the noise of
//! the ensemble's means.
//!
//! The walk is the runtime's own: the same search ([`Walk`]: joint or sequential), the
//! same normalisation and the same block values ([`PolicyValues::block_values_from`]), so the path is the one
//! `Controller::decide` takes.
//!
//! Given a reference action value (from a model: dynamic programming, an analytic
//! solution), [`greedy_path_against`] also says, level by level, how often the policy's
//! choice leads to the reference's best action, what the wrong ones cost, and how far the
//! learned value is from the reference's: which levels lose the return, and whether the
//! values' error grows down the search.

use bas_runtime::trainer_support::PolicyValues;
use bas_runtime::{Policy, MAX_ACTION_VARS, MAX_INPUTS};

use crate::walk::Walk;

/// What went wrong when diagnosing a policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum DiagnoseError {
    /// The policy's controller is not BAS (`bas`, `bas-levels` or `bas-sequential`).
    #[error(
        "the policy is not BAS (bas, bas-levels or bas-sequential), so it has no search to follow"
    )]
    NotBas,
    /// A state has the wrong length.
    #[error("a state has {got} values, the policy {expected}")]
    StateLength {
        /// Values given.
        got: usize,
        /// Values the policy reads.
        expected: usize,
    },
    /// No states to walk from.
    #[error("no states")]
    NoStates,
}

/// One search level, over every state's greedy path.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct LevelStats {
    /// The search step (0: the first decision).
    pub level: u8,
    /// Mean value of the choice taken.
    pub value: f64,
    /// Mean gap between the choice taken and the best other allowed one.
    pub gap: f64,
    /// Mean standard error of that gap: `sqrt((s_a^2 + s_b^2) / M)`, `s` each block's
    /// spread over its `M` trees (`None` for a linear basis).
    pub noise: Option<f64>,
    /// Share of decisions whose gap is below its standard error: about a coin flip.
    pub within_noise: Option<f64>,
    /// Share of decisions whose gap is exactly 0: the blocks cannot tell the choices
    /// apart, and the runtime's tie rule (the first allowed choice) decides.
    pub ties: f64,
    /// Against a reference ([`greedy_path_against`]; `None` without one).
    pub reference: Option<ReferenceStats>,
}

/// One level's decisions against a reference action value `q`. A choice's reference
/// value is the best `q` over the grid actions the search can still reach after it.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ReferenceStats {
    /// Share of decisions whose choice can still reach a reference-best action.
    pub agrees: f64,
    /// Mean reference value lost by the choice: the best choice's less the taken one's.
    pub regret: f64,
    /// Mean of the learned value of the choice taken less its reference value.
    pub value_error: f64,
}

/// The diagnosis of a policy over a set of states.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct PathReport {
    /// States walked.
    pub states: usize,
    /// Every level, first to last.
    pub levels: Vec<LevelStats>,
    /// For each action variable, the standard deviation of the chosen actions as a share
    /// of the range: about 0.29 when they are spread uniformly, 0.5 when they are at the
    /// two ends.
    pub action_spread: Vec<f64>,
}

/// A reference action value `q(state, action)`, in the policy's units.
pub type ActionValue<'q> = &'q dyn Fn(&[f32], &[f32]) -> f64;

/// Walks the greedy search from every state of `states` and gathers [`PathReport`].
pub fn greedy_path(policy: &Policy<'_>, states: &[Vec<f32>]) -> Result<PathReport, DiagnoseError> {
    walk(policy, states, None)
}

/// [`greedy_path`], with every decision also judged by the reference action value
/// `q(state, action)` (in the policy's units: the same rewards and discount). Each
/// decision evaluates `q` at every grid action below each choice, so the cost is about
/// `2^(bits + 1)` calls per state for one action variable, and the product of the
/// variables' for several.
pub fn greedy_path_against(
    policy: &Policy<'_>,
    states: &[Vec<f32>],
    q: ActionValue<'_>,
) -> Result<PathReport, DiagnoseError> {
    walk(policy, states, Some(q))
}

/// The best `q(state, a)` over the grid actions `search` can still reach.
fn best_below(search: &Walk, state: &[f32], q: ActionValue<'_>) -> f64 {
    if search.done() {
        let mut a = [0f32; MAX_ACTION_VARS];
        search.values(&mut a);
        return q(state, &a[..search.variables()]);
    }
    let allowed = search.allowed_mask();
    (0..search.choices())
        .filter(|&c| allowed & (1 << c) != 0)
        .map(|c| {
            let mut child = search.clone();
            child.apply(c);
            best_below(&child, state, q)
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

fn walk(
    policy: &Policy<'_>,
    states: &[Vec<f32>],
    q: Option<ActionValue<'_>>,
) -> Result<PathReport, DiagnoseError> {
    let start = Walk::of(policy).ok_or(DiagnoseError::NotBas)?;
    if states.is_empty() {
        return Err(DiagnoseError::NoStates);
    }
    let sd = policy.state_dim();
    let spaces = policy.actions();
    let n = spaces.len();
    let group = start.choices();
    let steps = start.steps();
    let per_block = match policy.basis() {
        bas_runtime::Basis::Trees(t) => t.trees_per_block(),
        bas_runtime::Basis::CompactTrees(t) => t.trees_per_block(),
        _ => 0,
    };
    let mut sums = vec![[0f64; 6]; steps];
    // Per level: agreements, regret, value error (against the reference).
    let mut judged = vec![[0f64; 3]; steps];
    let mut chosen: Vec<Vec<f64>> = vec![Vec::with_capacity(states.len()); n];
    let mut leaves = vec![0f32; per_block];
    for s in states {
        if s.len() != sd {
            return Err(DiagnoseError::StateLength {
                got: s.len(),
                expected: sd,
            });
        }
        let mut z = [0f32; MAX_INPUTS];
        policy.normalise(s, &mut z);
        let mut search = start.clone();
        let mut a = [0f32; MAX_ACTION_VARS];
        while !search.done() {
            let step = search.step();
            search.values(&mut a);
            policy.normalise_from(sd, &a[..n], &mut z[sd..sd + n]);
            let first = search.first_block();
            let mut values = vec![0f32; group];
            policy.block_values_from(&z[..policy.inputs()], first, &mut values);
            let allowed = search.allowed_mask();
            let (best, v) = bas_runtime::trainer_support::argmax(&values, allowed);
            // The runner-up among the other allowed choices.
            let other = (0..group)
                .filter(|&c| c != best && allowed & (1 << c) != 0)
                .max_by(|&x, &y| values[x].total_cmp(&values[y]));
            let acc = &mut sums[step];
            acc[0] += f64::from(v);
            if let Some(o) = other {
                let gap = f64::from(v) - f64::from(values[o]);
                acc[1] += gap;
                acc[5] += f64::from(u8::from(gap == 0.0));
                if per_block > 0 {
                    let var = |c: usize, leaves: &mut [f32]| {
                        let m = policy.tree_values(&z[..policy.inputs()], first + c, leaves);
                        let l = &leaves[..m];
                        let mean = l.iter().map(|&x| f64::from(x)).sum::<f64>() / m.max(1) as f64;
                        l.iter()
                            .map(|&x| (f64::from(x) - mean).powi(2))
                            .sum::<f64>()
                            / (m.max(2) - 1) as f64
                    };
                    let se =
                        ((var(best, &mut leaves) + var(o, &mut leaves)) / per_block as f64).sqrt();
                    acc[2] += se;
                    acc[3] += f64::from(u8::from(gap < se));
                }
                acc[4] += 1.0;
            }
            if let Some(q) = q {
                let mut best_ref = f64::NEG_INFINITY;
                let mut taken_ref = f64::NEG_INFINITY;
                for c in (0..group).filter(|&c| allowed & (1 << c) != 0) {
                    let mut child = search.clone();
                    child.apply(c);
                    let r = best_below(&child, s, q);
                    best_ref = best_ref.max(r);
                    if c == best {
                        taken_ref = r;
                    }
                }
                let j = &mut judged[step];
                // Equal to the best: either way the best action is still reachable.
                j[0] += f64::from(u8::from(taken_ref >= best_ref));
                j[1] += best_ref - taken_ref;
                j[2] += f64::from(v) - taken_ref;
            }
            search.apply(best);
        }
        search.values(&mut a);
        for (j, c) in chosen.iter_mut().enumerate() {
            let (lo, hi) = (spaces[j].lo(), spaces[j].hi());
            c.push(f64::from((a[j] - lo) / (hi - lo)));
        }
    }
    let m = states.len() as f64;
    Ok(PathReport {
        states: states.len(),
        levels: sums
            .iter()
            .zip(&judged)
            .enumerate()
            .map(|(l, (acc, j))| {
                let compared = acc[4].max(1.0);
                LevelStats {
                    level: l as u8,
                    value: acc[0] / m,
                    gap: acc[1] / compared,
                    noise: (per_block > 0).then(|| acc[2] / compared),
                    within_noise: (per_block > 0).then(|| acc[3] / compared),
                    ties: acc[5] / compared,
                    reference: q.map(|_| ReferenceStats {
                        agrees: j[0] / m,
                        regret: j[1] / m,
                        value_error: j[2] / m,
                    }),
                }
            })
            .collect(),
        action_spread: chosen
            .iter()
            .map(|c| {
                let mean = c.iter().sum::<f64>() / m;
                (c.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / m).sqrt()
            })
            .collect(),
    })
}
