//! Cycle budgets: the counter a decision reads, and the cost model that tells the search
//! whether one more query fits.
//!
//! The contract (written out in the crate's README, "Budgets"): a decision never *starts*
//! a query unless the cycles already spent plus a bound on one query fit in its budget,
//! and every decision says whether it ended late ([`Decision::late`]). The bound is
//! learned from the counter: a [`Controller`] reads it before every query and once after
//! the last, so every query is measured (single-query controllers included), and keeps
//! the slowest and fastest it has seen, across decisions ([`QueryCosts`], a `Copy` value
//! that can be saved and restored). Once a query has been measured the bound is the
//! slowest plus the spread between slowest and fastest, and at least the fastest scaled
//! by the variation the cost model declares ([`CostModel::jitter_pct`]). Before the
//! first measurement it is the model's query cost times [`FIRST_QUERY_FACTOR`], or the
//! model scaled by how much slower than modelled the decision's fixed part ran, if that
//! is larger.
//!
//! Calibrating on a board: run a decision with an unlimited budget under the DWT
//! counter, divide its cycles by [`Controller::budget_for`](crate::Controller::budget_for)
//! under [`CostModel::CORTEX_M4F_INSTRUCTIONS`] for the same queries, and build the
//! controller with `CORTEX_M4F_INSTRUCTIONS.scaled(measured_ratio)` (or keep the default,
//! 2 cycles per instruction, and let the controller learn); save
//! [`Controller::query_costs`] and give it to the next controller
//! ([`Controller::set_query_costs`]) so that it starts calibrated.
//!
//! Here too: [`query_cost`], the model's cost of one query of a policy, and the
//! per-decision bookkeeping that enforces the contract.
//!
//! [`Controller`]: crate::Controller
//! [`Controller::query_costs`]: crate::Controller::query_costs
//! [`Controller::set_query_costs`]: crate::Controller::set_query_costs
//! [`Decision::late`]: crate::Decision::late

use super::ControllerKind;
use crate::basis::{Basis, RbfKernel};
use crate::math::MathKernel;
use crate::Policy;

/// A free-running cycle counter.
///
/// On a Cortex-M this reads the DWT cycle counter; on the host,
/// [`SimCounter`] counts the cycles the cost model charges, so that a simulated budget
/// behaves deterministically and means what it would on the target.
pub trait CycleCounter {
    /// The current count. It may wrap; only differences are used.
    fn now(&mut self) -> u32;

    /// Called after each piece of work with its modelled cost in cycles. A hardware
    /// counter ignores it; a simulated one advances by it.
    #[inline]
    fn charge(&mut self, _cycles: u32) {}

    /// Whether the counter advances by exactly the modelled cycles charged to it (the
    /// model's own counter, [`SimCounter`]): then the model cannot be wrong about it, and
    /// a first query needs only its modelled cost rather than [`FIRST_QUERY_FACTOR`]
    /// times it. A hardware counter keeps the default, `false`.
    #[inline]
    fn is_model(&self) -> bool {
        false
    }
}

/// A deterministic counter that advances only by the modelled cycles charged to it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SimCounter {
    cycles: u32,
}

impl SimCounter {
    /// A counter at zero.
    pub const fn new() -> Self {
        SimCounter { cycles: 0 }
    }

    /// Cycles charged so far.
    pub fn cycles(&self) -> u32 {
        self.cycles
    }
}

impl CycleCounter for SimCounter {
    #[inline]
    fn now(&mut self) -> u32 {
        self.cycles
    }

    #[inline]
    fn charge(&mut self, cycles: u32) {
        self.cycles = self.cycles.wrapping_add(cycles);
    }

    #[inline]
    fn is_model(&self) -> bool {
        true
    }
}

/// The budget meaning "as many queries as the policy needs".
pub const UNLIMITED: u32 = u32::MAX;

/// What a [`CostModel`]'s numbers count.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum CostUnit {
    /// Executed instructions, as QEMU's plugin counts them.
    Instructions,
    /// Core clock cycles, as the DWT cycle counter and `decide`'s budget count them.
    Cycles,
}

/// Modelled cost of the work a decision does, in the unit it states.
///
/// [`CostModel::CORTEX_M4F_INSTRUCTIONS`] holds coefficients fitted to instruction counts
/// of the runtime on an emulated Cortex-M4F (see `BENCHMARKS.md`);
/// [`CostModel::CORTEX_M4F`], the default, is that model in cycles at a conservative 2
/// cycles per instruction. The host simulator charges the default, so a budget given to
/// `firmware-sim` is in the cycles a board's DWT counter counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CostModel {
    /// What the numbers count: a budget is in cycles, so a model in instructions must be
    /// [`scaled`](CostModel::scaled) to cycles before it bounds one.
    pub unit: CostUnit,
    /// Fixed cost of one `decide` call (checks, bookkeeping).
    pub decide: u32,
    /// Normalising one input.
    pub per_input: u32,
    /// Fixed cost of one query (building the point, the argmax).
    pub query: u32,
    /// One input's share of one RBF centre's distance, per input a query computes: every
    /// input on the general path, none through the per-decision cache when the grid is
    /// laid out flat, one when it is staged pass by pass.
    pub per_centre_input: u32,
    /// One `exp` with the exact kernel.
    pub exp_exact: u32,
    /// One `exp` with the fast kernel.
    pub exp_fast: u32,
    /// One `sqrt` with the exact kernel.
    pub sqrt_exact: u32,
    /// One `sqrt` with the fast kernel.
    pub sqrt_fast: u32,
    /// One multiplication in a polynomial term, or one term's overhead.
    pub per_term_factor: u32,
    /// One feature-times-weight multiply-add.
    pub per_weight: u32,
    /// One tree node visited.
    pub per_tree_node: u32,
    /// Comparing one block's value in the argmax.
    pub per_block: u32,
    /// Mapping one action variable's search point to its value.
    pub per_action: u32,
    /// Declared variation of one query's cycles, in percent either side of a steady cost
    /// (interrupts, flash wait states, caches): with `j`, a controller bounds the next
    /// query by at least its fastest measured query times `(100 + j) / (100 - j)`, which
    /// covers every query of a counter that keeps within `j`% of some steady cost. 0
    /// trusts the measured extremes alone; values above [`MAX_JITTER_PCT`] count as it.
    pub jitter_pct: u8,
}

/// `(100 + j) / (100 - j)` in 16.16 fixed point for a declared jitter of `j`%: computed
/// once per decision, so that a query's bound costs a multiply, not a division.
#[inline]
pub(super) fn jitter_factor(jitter_pct: u8) -> u32 {
    let j = u32::from(jitter_pct.min(MAX_JITTER_PCT));
    // `max` lets the compiler see no division by zero (no panic path).
    ((100 + j) << 16) / (100 - j).max(10)
}

/// The largest [`CostModel::jitter_pct`] that counts: at 90% the bound is 19 times the
/// fastest query.
pub const MAX_JITTER_PCT: u8 = 90;

/// Before a controller has measured a query, it starts one only if the model's query
/// cost times this factor fits the budget: a counter up to this many times slower per
/// query than the model cannot make the first query overrun. (A fixed part measured
/// slower than modelled raises the bound further, by the same ratio; the model's own
/// counter, [`CycleCounter::is_model`], needs no factor.) A single-query controller
/// (discrete, AAM) therefore makes no query on a budget below the fixed part plus this
/// many queries until it is calibrated: by one decision with a larger budget (at
/// start-up, say), or by restoring a saved [`QueryCosts`].
pub const FIRST_QUERY_FACTOR: u32 = 2;

impl CostModel {
    /// [`CORTEX_M4F_INSTRUCTIONS`](Self::CORTEX_M4F_INSTRUCTIONS) in cycles at 2 cycles
    /// per instruction: above what a Cortex-M4F part takes with its flash wait states
    /// and cache (1.3 to 2), so that before the controller has measured a query the
    /// bound errs on the side of the deadline.
    pub const CORTEX_M4F: CostModel = CostModel::CORTEX_M4F_INSTRUCTIONS.scaled_ratio(2, 1);

    /// Coefficients for a Cortex-M4F running this crate built with `opt-level = 3`,
    /// in **executed instructions** (not cycles: [`scale`](Self::scaled) them by a board's
    /// measured cycles per instruction, expected 1.3 to 2, before they bound a budget).
    ///
    /// Origin: exact instruction counts of every decision of the blobs of
    /// `firmware/blobs` under QEMU 7.2 (`mps2-an386`, plugin `tools/qemu/insn_count.c`,
    /// `tools/qemu/bench.sh`), with the per-policy RBF cells of this version. Fitted by
    /// `refit` in `tests/tests/it/firmware_parity.rs`: non-negative weighted least squares on each
    /// blob's *slowest* decision (relative error, the `pendulum-bas*` blobs weighted 3x),
    /// with the weight of any under-predicted blob raised until none is, then scaled so
    /// that every `budget_for(full)` is at least the slowest decision measured. Result:
    /// the pendulum BAS blobs are predicted 4% to 5% above their measured mean, every blob
    /// at or above its maximum (up to 49% above for the AAM policy, whose one query the
    /// model's terms fit least). Only the combinations the blobs vary are
    /// determined: the fixed per-decision part (`decide`, `per_input`: the state checks,
    /// normalisation and the RBF cache) and the fixed per-query part (`query`,
    /// `per_action`, `per_block`; every BAS blob has one action and two blocks) are each
    /// split arbitrarily among their terms, and `exp_*` carries each centre's share of
    /// the loop besides the radial function. Refit after any change to the decision path
    /// (BENCHMARKS.md, "Cost model").
    pub const CORTEX_M4F_INSTRUCTIONS: CostModel = CostModel {
        unit: CostUnit::Instructions,
        decide: 678,
        per_input: 159,
        query: 0,
        per_centre_input: 43,
        exp_exact: 32,
        exp_fast: 15,
        sqrt_exact: 4,
        sqrt_fast: 7,
        per_term_factor: 22,
        per_weight: 3,
        per_tree_node: 19,
        per_block: 0,
        per_action: 364,
        jitter_pct: 0,
    };

    /// Every coefficient times `num / den`, rounded up, in cycles: an instruction model
    /// scaled by cycles per instruction.
    pub const fn scaled_ratio(self, num: u32, den: u32) -> CostModel {
        let den = if den == 0 { 1 } else { den };
        CostModel {
            unit: CostUnit::Cycles,
            decide: scale_up(self.decide, num, den),
            per_input: scale_up(self.per_input, num, den),
            query: scale_up(self.query, num, den),
            per_centre_input: scale_up(self.per_centre_input, num, den),
            exp_exact: scale_up(self.exp_exact, num, den),
            exp_fast: scale_up(self.exp_fast, num, den),
            sqrt_exact: scale_up(self.sqrt_exact, num, den),
            sqrt_fast: scale_up(self.sqrt_fast, num, den),
            per_term_factor: scale_up(self.per_term_factor, num, den),
            per_weight: scale_up(self.per_weight, num, den),
            per_tree_node: scale_up(self.per_tree_node, num, den),
            per_block: scale_up(self.per_block, num, den),
            per_action: scale_up(self.per_action, num, den),
            jitter_pct: self.jitter_pct,
        }
    }

    /// The same model declaring `jitter_pct` (see [`CostModel::jitter_pct`]).
    pub const fn with_jitter(self, jitter_pct: u8) -> CostModel {
        CostModel { jitter_pct, ..self }
    }

    /// The model in cycles at `cycles_per_instruction` (to 1/1000, rounded up), as
    /// measured on a board: its decision's DWT cycles over this model's instructions.
    pub fn scaled(self, cycles_per_instruction: f32) -> CostModel {
        let milli = if cycles_per_instruction.is_finite() && cycles_per_instruction > 0.0 {
            (cycles_per_instruction * 1000.0) as u32 + 1
        } else {
            1000
        };
        self.scaled_ratio(milli, 1000)
    }
}

/// `x * num / den`, rounded up and saturated.
const fn scale_up(x: u32, num: u32, den: u32) -> u32 {
    let v = (x as u64 * num as u64).div_ceil(den as u64);
    if v > u32::MAX as u64 {
        u32::MAX
    } else {
        v as u32
    }
}

/// What a controller has measured on the counters it was given, across decisions: the
/// slowest and the fastest query, and the model's query cost scaled by how much slower
/// or faster than modelled each decision's fixed part ran. A counter that does not
/// advance (an emulator's DWT) teaches nothing.
///
/// This is a controller's calibration: a small `Copy` value to save
/// ([`Controller::query_costs`](crate::Controller::query_costs)) and restore into a new
/// controller of the same policy on the same core
/// ([`Controller::set_query_costs`](crate::Controller::set_query_costs)), which then
/// starts with the learned bound instead of [`FIRST_QUERY_FACTOR`] times the model.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct QueryCosts {
    /// The slowest query measured; 0 before the first.
    pub max: u32,
    /// The fastest query measured; 0 before the first.
    pub min: u32,
    /// The largest model query cost scaled by a fixed part's measured / modelled cost;
    /// 0 before the first.
    pub scaled: u32,
}

impl QueryCosts {
    /// Whether the values can be a controller's measurements: none measured (`max` 0,
    /// then `min` 0 too), or `0 < min <= max`.
    pub fn is_consistent(&self) -> bool {
        if self.max == 0 {
            self.min == 0
        } else {
            self.min > 0 && self.min <= self.max
        }
    }

    /// Records one query that took `cycles`.
    #[inline]
    pub fn observe(&mut self, cycles: u32) {
        if cycles == 0 {
            return;
        }
        if self.max == 0 {
            self.min = cycles;
        }
        self.max = self.max.max(cycles);
        self.min = self.min.min(cycles);
    }

    /// Records a decision's fixed part, modelled at `model` and measured at `measured`,
    /// for a policy whose modelled query costs `query`.
    #[inline]
    pub fn observe_fixed(&mut self, query: u32, model: u32, measured: u32) {
        if measured == 0 || model == 0 {
            return;
        }
        let q = (query as u64 * measured as u64).div_ceil(model as u64);
        self.scaled = self.scaled.max(q.min(u32::MAX as u64) as u32);
    }

    /// The bound on the next query, for a policy whose modelled query costs `query` under
    /// a model declaring `jitter_pct`: until a query has been measured, the larger of
    /// [`FIRST_QUERY_FACTOR`] times the model and the model scaled by the fixed part;
    /// then the slowest query plus the spread between slowest and fastest, and at least
    /// the fastest times `(100 + jitter_pct) / (100 - jitter_pct)`.
    #[inline]
    pub fn bound(&self, query: u32, jitter_pct: u8) -> u32 {
        self.bound_with(query, jitter_factor(jitter_pct), FIRST_QUERY_FACTOR)
    }

    /// [`bound`](Self::bound) with the jitter as its 16.16 factor, and `first` for the
    /// first-query factor.
    #[inline]
    pub(super) fn bound_with(&self, query: u32, jitter_factor: u32, first: u32) -> u32 {
        if self.max == 0 {
            query.saturating_mul(first).max(self.scaled)
        } else {
            let spread = self.max.saturating_add(self.max.saturating_sub(self.min));
            let jitter = (self.min as u64 * jitter_factor as u64) >> 16;
            spread.max(jitter.min(u32::MAX as u64) as u32)
        }
    }
}

impl Default for CostModel {
    fn default() -> Self {
        CostModel::CORTEX_M4F
    }
}

/// Budget bookkeeping for one decision.
pub(super) struct Clock {
    pub(super) start: u32,
    pub(super) budget: u32,
    /// The model's cost of one query, charged to a simulated counter.
    pub(super) cost: u32,
    /// The model's cost of the decision's fixed part.
    pub(super) fixed: u32,
    /// The declared jitter as a 16.16 factor ([`CostModel::jitter_pct`]).
    pub(super) jitter: u32,
    /// The first-query factor: [`FIRST_QUERY_FACTOR`], or 1 on the model's own counter.
    pub(super) first: u32,
    /// The controller's measurements, updated by this decision's queries.
    pub(super) costs: QueryCosts,
    /// When the last query started, if one did and has not been measured yet.
    pub(super) start_query: Option<u32>,
}

impl Clock {
    /// Whether one more query fits; records when it starts. A query's time is measured
    /// from its start to the next one's (or to [`finish`](Self::finish) for the last),
    /// bookkeeping in between included, so that one counter read per query serves both
    /// the check and the bound.
    #[inline]
    pub(super) fn query<C: CycleCounter + ?Sized>(&mut self, counter: &mut C) -> bool {
        let now = counter.now();
        let elapsed = now.wrapping_sub(self.start);
        match self.start_query {
            Some(t) => self.costs.observe(now.wrapping_sub(t)),
            None => self.costs.observe_fixed(self.cost, self.fixed, elapsed),
        }
        let bound = self.costs.bound_with(self.cost, self.jitter, self.first);
        let fits = elapsed.saturating_add(bound) <= self.budget;
        // A refused query is not measured: the decision's tail is not a query's cost.
        self.start_query = if fits { Some(now) } else { None };
        fits
    }

    /// Charges a finished query.
    #[inline]
    pub(super) fn done<C: CycleCounter + ?Sized>(&mut self, counter: &mut C) {
        counter.charge(self.cost);
    }

    /// Reads the counter once more at the end of the decision: measures the last query
    /// (so that a decision of one query teaches its controller too) and returns the
    /// cycles the whole decision took.
    #[inline]
    pub(super) fn finish<C: CycleCounter + ?Sized>(&mut self, counter: &mut C) -> u32 {
        let now = counter.now();
        if let Some(t) = self.start_query.take() {
            self.costs.observe(now.wrapping_sub(t));
        }
        now.wrapping_sub(self.start)
    }
}

/// Modelled cycles of one query of `policy`.
pub fn query_cost(policy: &Policy<'_>, m: &CostModel) -> u32 {
    let n = policy.actions().len() as u32;
    // A query evaluates its group of blocks only (a sequential query the two of one
    // variable, a per-level BAS query its level's); trees are charged for the deepest
    // group's walks (`Policy::tree_depths`).
    let blocks = policy
        .controller()
        .query_blocks(policy.actions())
        .min(policy.blocks()) as u32;
    let (exp, sqrt) = match policy.kernel() {
        MathKernel::Exact => (m.exp_exact, m.sqrt_exact),
        MathKernel::Fast => (m.exp_fast, m.sqrt_fast),
    };
    let searched = match policy.controller() {
        ControllerKind::Discrete { .. } => 0,
        _ => n,
    };
    let inputs = policy.inputs() as u32;
    let features = policy.basis().features() as u32;
    let basis = match policy.basis() {
        Basis::Rbf(r) => {
            let centres = features - u32::from(r.constant());
            let radial = match r.kernel() {
                RbfKernel::Distance => exp.saturating_add(sqrt),
                RbfKernel::Gaussian => exp,
            };
            // Inputs whose distance a query computes per centre: every one on the general
            // path; through the per-decision cache none when the grid is laid out flat
            // once per decision, otherwise the staging of each pass (about one input's
            // worth).
            let evaluated = if !policy.rbf_cached() {
                inputs
            } else if r.flat_cache() {
                0
            } else {
                1
            };
            centres
                .saturating_mul(radial.saturating_add(m.per_centre_input.saturating_mul(evaluated)))
        }
        Basis::Poly(p) => {
            let factors: u32 = p.exponents().iter().map(|&e| e as u32).sum();
            factors
                .saturating_add(features)
                .saturating_mul(m.per_term_factor)
        }
        Basis::Trees(_) => policy.tree_depths().saturating_mul(m.per_tree_node),
        // A compact node also decodes its threshold code and counts leaves: measured at
        // about twice a 12-byte node's cost (car-compact-trees-bas8 on QEMU); 5/2 keeps
        // the bound above it.
        Basis::CompactTrees(_) => {
            policy
                .tree_depths()
                .saturating_mul(m.per_tree_node)
                .saturating_mul(5)
                / 2
        }
    };
    m.query
        .saturating_add(searched.saturating_mul(m.per_action.saturating_add(m.per_input)))
        .saturating_add(basis)
        .saturating_add(features.saturating_mul(blocks).saturating_mul(m.per_weight))
        .saturating_add(blocks.saturating_mul(m.per_block))
}
