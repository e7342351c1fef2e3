//! Controllers: how a policy turns a state into an action, under a cycle budget.
//!
//! [`ControllerKind`] is what a blob stores; [`Controller`] is a loaded policy plus the
//! little state a controller keeps between calls (only AAM has any), and its
//! [`decide`](Controller::decide) is the one entry point firmware calls each period.
//!
//! One room per kind: `bas` (Algorithm 2, its sequential and per-level forms, and their
//! walks), always built, and `discrete`, `exhaustive` and `aam`, each built with its
//! Cargo feature (a kind compiled out keeps its variant, so a blob of it still parses,
//! and is refused as [`LoadError::Unsupported`]). `query` is how they all ask the policy
//! about an action point, and [`budget`] the cycle counter, the cost model and the
//! per-decision bookkeeping that keeps a decision within its budget.

use serde::{Deserialize, Serialize};

use crate::action::ActionSpace;
use crate::basis::{RbfRows, MAX_INPUTS};
use crate::le::F32s;
use crate::search::SequentialSearch;
use crate::{CalibrationError, DecideError, LoadError, Policy, MAX_ACTION_VARS};
use budget::{jitter_factor, Clock, CostModel, CycleCounter, QueryCosts};

#[cfg(feature = "aam")]
mod aam;
mod bas;
pub mod budget;
#[cfg(all(test, feature = "discrete", feature = "exhaustive", feature = "aam"))]
mod budget_tests;
#[cfg(feature = "discrete")]
mod discrete;
#[cfg(feature = "exhaustive")]
mod exhaustive;
mod query;
#[cfg(test)]
mod tests;

pub use budget::query_cost;

/// Most candidate actions an exhaustive controller may scan.
pub const MAX_EXHAUSTIVE: u32 = 1 << 20;

/// The kind of controller a blob holds, with its parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ControllerKind<'a> {
    /// Binary Action Search, Algorithm 2: `2^n` blocks over state and action inputs.
    Bas,
    /// `m` fixed actions (`m x n` values), one block each, over state-only inputs.
    Discrete {
        /// The actions, row after row.
        #[serde(borrow)]
        actions: F32s<'a>,
    },
    /// One combined state-action block, greedy over `per_dim^n` evenly spaced actions
    /// (through each variable's skew).
    Exhaustive {
        /// Actions per variable, at least 2 (both ends included).
        per_dim: u16,
    },
    /// Adaptive Action Modification, Algorithm 1: one query per call from the previous
    /// action; the step, in grid steps of the variable's resolution, is multiplied by
    /// `factor` when the decision repeats and divided by it when it flips, within
    /// `[min_step, max_step]`.
    Aam {
        /// The factor `K > 1`.
        factor: f32,
        /// Step of the first call after a reset.
        initial_step: f32,
        /// Smallest step.
        min_step: f32,
        /// Largest step.
        max_step: f32,
    },
    /// Binary Action Search one variable at a time (ADPRL 2011,
    /// [`SequentialSearch`]): `2n` blocks over state and action inputs, blocks `2j` and
    /// `2j + 1` deciding variable `j`; `sum_j N_j` queries of 2 blocks each. Appended
    /// last so that the variant indices of the other kinds, which postcard encodes, stay.
    BasSequential,
    /// Binary Action Search (Algorithm 2) with value blocks of their own for every search
    /// level: `N x 2^n` blocks, of which the query at step `i` evaluates blocks
    /// `i * 2^n..(i + 1) * 2^n` (`N`, the most bits of any variable). A regressor per
    /// level lets the trainer sweep the levels backward, a whole environment step per
    /// iteration. Format version 3.
    BasLevels,
}

impl ControllerKind<'_> {
    /// Name as used on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Bas => "bas",
            ControllerKind::Discrete { .. } => "discrete",
            ControllerKind::Exhaustive { .. } => "exhaustive",
            ControllerKind::Aam { .. } => "aam",
            ControllerKind::BasSequential => "bas-sequential",
            ControllerKind::BasLevels => "bas-levels",
        }
    }

    /// The blob format version that first had this kind: 3 for BAS with blocks per
    /// level, 1 for every other one.
    pub fn format_version(&self) -> u16 {
        match self {
            ControllerKind::BasLevels => 3,
            _ => 1,
        }
    }

    /// Blocks that one query evaluates, consecutive: `2^n` for a search step of BAS and
    /// AAM, 2 for sequential BAS, 1 for exhaustive, every one for discrete.
    pub fn query_blocks(&self, spaces: &[ActionSpace<'_>]) -> usize {
        let n = spaces.len().min(MAX_ACTION_VARS);
        match self {
            ControllerKind::BasSequential => 2,
            ControllerKind::BasLevels => 1usize << n,
            _ => self.blocks(spaces),
        }
    }

    /// Number of value blocks for the action variables `spaces`.
    pub fn blocks(&self, spaces: &[ActionSpace<'_>]) -> usize {
        let n = spaces.len();
        match self {
            ControllerKind::Bas | ControllerKind::Aam { .. } => 1usize << n.min(MAX_ACTION_VARS),
            ControllerKind::Discrete { actions } => actions.len() / n.max(1),
            ControllerKind::Exhaustive { .. } => 1,
            ControllerKind::BasSequential => 2 * n.min(MAX_ACTION_VARS),
            ControllerKind::BasLevels => {
                let steps = spaces.iter().map(|s| usize::from(s.bits())).max();
                steps.unwrap_or(0) << n.min(MAX_ACTION_VARS)
            }
        }
    }

    /// Number of basis inputs for a state of `state_dim` and `n` action variables.
    pub fn inputs(&self, state_dim: usize, n: usize) -> usize {
        match self {
            ControllerKind::Discrete { .. } => state_dim,
            _ => state_dim + n,
        }
    }

    pub(crate) fn check(&self, spaces: &[ActionSpace<'_>]) -> Result<(), LoadError> {
        match *self {
            ControllerKind::Bas | ControllerKind::BasSequential | ControllerKind::BasLevels => {
                Ok(())
            }
            #[cfg(feature = "discrete")]
            ControllerKind::Discrete { actions } => discrete::check(actions, spaces),
            #[cfg(feature = "exhaustive")]
            ControllerKind::Exhaustive { per_dim } => exhaustive::check(per_dim, spaces.len()),
            #[cfg(feature = "aam")]
            ControllerKind::Aam {
                factor,
                initial_step,
                min_step,
                max_step,
            } => aam::check(factor, initial_step, min_step, max_step),
            // Kinds compiled out by their Cargo feature do not load.
            #[allow(unreachable_patterns)]
            _ => {
                let _ = spaces;
                Err(LoadError::Unsupported)
            }
        }
    }
}

/// An action: one value per action variable.
pub type Action = heapless::Vec<f32, MAX_ACTION_VARS>;

/// The result of one decision.
#[derive(Clone, Debug, PartialEq)]
pub struct Decision {
    /// The action, inside every variable's range.
    pub action: Action,
    /// Resolution reached, in bits per action variable: binary decisions made by BAS (the
    /// largest number made for any one variable; per variable:
    /// [`Controller::bits_per_variable`]); 1 for an AAM step; `ceil(log2(candidates))`
    /// for a complete discrete or exhaustive scan, and `floor(log2(queries))` for an
    /// exhaustive scan cut short (the best of the candidates it scanned; the fraction
    /// scanned is `queries / Controller::full_queries()`); 0 when nothing was decided.
    pub bits: u8,
    /// Policy queries made (feature evaluations).
    pub queries: u32,
    /// Whether the budget stopped the decision before it was complete.
    pub truncated: bool,
    /// Whether the decision ended late: the budget was below the modelled fixed part
    /// ([`Controller::decide_cycles`]), or the counter measured more cycles, from the
    /// call's first read to its last, than the budget. Never set under
    /// [`UNLIMITED`](budget::UNLIMITED). Firmware counts these: each is a broken
    /// deadline, or one the budget could not have kept.
    pub late: bool,
}

/// The state AAM keeps between calls.
#[derive(Clone, Copy, Debug, PartialEq)]
struct AamState {
    /// Grid position in `[0, 1]` per variable.
    pos: [f32; MAX_ACTION_VARS],
    /// Step in grid steps per variable.
    step: [f32; MAX_ACTION_VARS],
    /// Previous decision per variable: +1, -1, or 0 before the first.
    prev: [i8; MAX_ACTION_VARS],
}

impl AamState {
    fn reset(initial_step: f32) -> Self {
        AamState {
            pos: [0.5; MAX_ACTION_VARS],
            step: [initial_step; MAX_ACTION_VARS],
            prev: [0; MAX_ACTION_VARS],
        }
    }
}

/// A loaded policy ready to decide, with its cost model and between-call state.
#[derive(Clone, Debug)]
pub struct Controller<'a> {
    policy: Policy<'a>,
    model: CostModel,
    query_cost: u32,
    decide_cost: u32,
    /// What the queries have cost on the counters given to `decide` so far.
    costs: QueryCosts,
    aam: AamState,
    /// The RBF cache: laid out for the policy by `new`, its bases written per decision.
    /// In the controller rather than on the stack, so that `decide`'s peak stack does
    /// not pay for it, and so that what does not change is laid out once.
    rows: RbfRows,
}

impl<'a> Controller<'a> {
    /// A controller with the default ([Cortex-M4F](CostModel::CORTEX_M4F)) cost model.
    pub fn new(policy: Policy<'a>) -> Self {
        Self::with_cost_model(policy, CostModel::default())
    }

    /// A controller whose budget checks use `model`.
    pub fn with_cost_model(policy: Policy<'a>, model: CostModel) -> Self {
        let (query_cost, decide_cost) = model_costs(&policy, &model);
        let initial = match policy.controller() {
            ControllerKind::Aam { initial_step, .. } => *initial_step,
            _ => 1.0,
        };
        let mut rows = RbfRows::new();
        policy.rbf_prepare(&mut rows);
        Controller {
            policy,
            model,
            query_cost,
            decide_cost,
            costs: QueryCosts::default(),
            aam: AamState::reset(initial),
            rows,
        }
    }

    /// The policy.
    pub fn policy(&self) -> &Policy<'a> {
        &self.policy
    }

    /// The cost model.
    pub fn cost_model(&self) -> &CostModel {
        &self.model
    }

    /// Uses `model` from the next decision on (a model calibrated on the board, say). The
    /// measured query costs stay (they are the counter's, not the model's), except the
    /// fixed part's scaling of the old model's query cost, which is dropped.
    pub fn set_cost_model(&mut self, model: CostModel) {
        (self.query_cost, self.decide_cost) = model_costs(&self.policy, &model);
        self.model = model;
        self.costs.scaled = 0;
    }

    /// Modelled cycles of one query.
    pub fn query_cycles(&self) -> u32 {
        self.query_cost
    }

    /// Modelled cycles of a decision's fixed part (state checks and normalisation).
    pub fn decide_cycles(&self) -> u32 {
        self.decide_cost
    }

    /// What this controller has measured of its queries (see [`crate::budget`]): its
    /// calibration, to save and give to a later controller of the same policy on the
    /// same core ([`set_query_costs`](Self::set_query_costs)).
    pub fn query_costs(&self) -> QueryCosts {
        self.costs
    }

    /// Restores a calibration saved from [`query_costs`](Self::query_costs), so that the
    /// first query is bounded by what was measured rather than by
    /// [`FIRST_QUERY_FACTOR`](budget::FIRST_QUERY_FACTOR) times the model. Refuses
    /// values that cannot be measurements ([`QueryCosts::is_consistent`]), keeping the
    /// present ones.
    pub fn set_query_costs(&mut self, costs: QueryCosts) -> Result<(), CalibrationError> {
        if !costs.is_consistent() {
            return Err(CalibrationError::Inconsistent);
        }
        self.costs = costs;
        Ok(())
    }

    /// Forgets the measured query costs, so that the next decision bounds its first
    /// query by the cost model again (after moving to another clock, say).
    pub fn forget_query_costs(&mut self) {
        self.costs = QueryCosts::default();
    }

    /// Queries a complete (untruncated) decision makes: the largest resolution in bits
    /// for BAS, their sum for sequential BAS, one for discrete and AAM, every candidate
    /// for exhaustive.
    pub fn full_queries(&self) -> u32 {
        let spaces = self.policy.actions();
        match self.policy.controller() {
            ControllerKind::Bas | ControllerKind::BasLevels => spaces
                .iter()
                .map(|a| u32::from(a.bits()))
                .max()
                .unwrap_or(0),
            ControllerKind::BasSequential => spaces.iter().map(|a| u32::from(a.bits())).sum(),
            ControllerKind::Exhaustive { per_dim } => spaces
                .iter()
                .fold(1u32, |p, _| p.saturating_mul(u32::from(*per_dim))),
            _ => 1,
        }
    }

    /// The smallest budget under which no decision is truncated, under the cost model.
    pub fn full_budget(&self) -> u32 {
        self.budget_for(self.full_queries())
    }

    /// The budget that allows exactly `queries` queries under the cost model.
    pub fn budget_for(&self, queries: u32) -> u32 {
        self.decide_cost
            .saturating_add(self.query_cost.saturating_mul(queries))
    }

    /// Forgets between-call state (AAM's previous action and step), as at the start of
    /// an episode.
    pub fn reset(&mut self) {
        if let ControllerKind::Aam { initial_step, .. } = *self.policy.controller() {
            self.aam = AamState::reset(initial_step);
        }
    }

    /// Decides the action for `state` within `budget` cycles read from `counter`.
    ///
    /// Never starts a query that the cost bound says would overrun the budget (the
    /// contract, and its assumptions on the counter, are in [`crate::budget`] and the
    /// crate's README); a decision that ended late anyway says so
    /// ([`Decision::late`]). With too small a budget for all of them it returns the best action found so far (for BAS,
    /// the current search point: a valid action at a coarser resolution), and a zero
    /// budget gives [`Policy::safe_action`]. A state of the wrong length or with a
    /// non-finite value is an error; the caller can then actuate `safe_action()`.
    ///
    /// ```
    /// # use bas_runtime::*;
    /// # let blob = include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/example.bas"));
    /// let policy = Policy::new_checked(blob)?;
    /// let mut ctl = Controller::new(policy);
    /// let mut clock = SimCounter::new();
    /// let d = ctl.decide(&[0.1, 0.0], UNLIMITED, &mut clock)?;
    /// assert_eq!(d.bits, 8);
    /// let coarse = ctl.decide(&[0.1, 0.0], ctl.budget_for(3), &mut clock)?;
    /// assert_eq!((coarse.bits, coarse.truncated), (3, true));
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn decide<C: CycleCounter + ?Sized>(
        &mut self,
        state: &[f32],
        budget: u32,
        counter: &mut C,
    ) -> Result<Decision, DecideError> {
        let start = counter.now();
        let sd = self.policy.state_dim();
        if state.len() != sd {
            return Err(DecideError::StateLength);
        }
        if !state.iter().all(|x| x.is_finite()) {
            return Err(DecideError::NonFiniteState);
        }
        let mut z = [0f32; MAX_INPUTS];
        self.policy.normalise(state, &mut z);
        counter.charge(self.decide_cost);
        let mut clock = Clock {
            start,
            budget,
            cost: self.query_cost,
            fixed: self.decide_cost,
            jitter: jitter_factor(self.model.jitter_pct),
            first: if counter.is_model() {
                1
            } else {
                budget::FIRST_QUERY_FACTOR
            },
            costs: self.costs,
            start_query: None,
        };
        // A decision whose fixed part already overran gets no queries.
        if budget < self.decide_cost {
            clock.budget = 0;
        }
        let mut d = match *self.policy.controller() {
            ControllerKind::Bas => self.bas(&mut z, &mut clock, counter),
            ControllerKind::BasSequential => self.bas_sequential(&mut z, &mut clock, counter),
            ControllerKind::BasLevels => self.bas_levels(&mut z, &mut clock, counter),
            #[cfg(feature = "discrete")]
            ControllerKind::Discrete { actions } => self.discrete(actions, &z, &mut clock, counter),
            #[cfg(feature = "exhaustive")]
            ControllerKind::Exhaustive { per_dim } => {
                self.exhaustive(per_dim, &mut z, &mut clock, counter)
            }
            #[cfg(feature = "aam")]
            ControllerKind::Aam {
                factor,
                min_step,
                max_step,
                ..
            } => self.aam(factor, min_step, max_step, &mut z, &mut clock, counter),
            // A kind whose feature is off does not load; this arm is never reached.
            #[allow(unreachable_patterns)]
            _ => self.safe_decision(),
        };
        let spent = clock.finish(counter);
        self.costs = clock.costs;
        d.late = budget < self.decide_cost || spent > budget;
        Ok(d)
    }

    /// Bits resolved per action variable by decision `d` of this controller: for BAS,
    /// `min(d.bits, N_j)` (the joint search decides every unfinished variable at each
    /// step); for sequential BAS, what [`SequentialSearch`] resolved in `d.queries`
    /// decisions (its interleaved order makes that a function of the count alone); for
    /// the other controllers `d.bits` for every variable.
    pub fn bits_per_variable(&self, d: &Decision) -> heapless::Vec<u8, MAX_ACTION_VARS> {
        let spaces = self.policy.actions();
        let mut out = heapless::Vec::new();
        match self.policy.controller() {
            ControllerKind::Bas | ControllerKind::BasLevels => {
                for s in spaces {
                    let _ = out.push(d.bits.min(s.bits()));
                }
            }
            ControllerKind::BasSequential => {
                let mut search = SequentialSearch::new(spaces);
                for _ in 0..d.queries.min(u32::from(search.steps())) {
                    search.apply(false);
                }
                for &r in search.resolved() {
                    let _ = out.push(r);
                }
            }
            _ => {
                for _ in spaces {
                    let _ = out.push(d.bits);
                }
            }
        }
        out
    }

    fn safe_decision(&self) -> Decision {
        safe_decision(&self.policy)
    }
}

/// No decision: the policy's safe action, nothing resolved.
fn safe_decision(p: &Policy<'_>) -> Decision {
    Decision {
        action: p.safe_action(),
        bits: 0,
        queries: 0,
        truncated: true,
        late: false,
    }
}

/// The model's cycles of one query of `policy` and of a decision's fixed part.
fn model_costs(policy: &Policy<'_>, model: &CostModel) -> (u32, u32) {
    let decide = model
        .decide
        .saturating_add(model.per_input.saturating_mul(policy.state_dim() as u32));
    (query_cost(policy, model), decide)
}

fn action_of(a: &[f32; MAX_ACTION_VARS], n: usize) -> Action {
    let mut out = Action::new();
    for &v in a.iter().take(n) {
        let _ = out.push(v);
    }
    out
}

#[cfg_attr(
    not(any(feature = "discrete", feature = "exhaustive")),
    allow(dead_code)
)]
fn ceil_log2(n: u32) -> u8 {
    (32 - n.saturating_sub(1).leading_zeros()) as u8
}

/// `floor(log2(n))`, 0 for 0.
#[cfg(feature = "exhaustive")]
fn floor_log2(n: u32) -> u8 {
    n.checked_ilog2().unwrap_or(0) as u8
}
