//! Cycle budgets: the counter a decision reads, and the cost model that tells the search
//! whether one more query fits.
//!
//! The contract is that a decision never *starts* a query it cannot finish within its
//! budget. Before each query it compares the cycles already spent plus a bound on one
//! query's cost with the budget. The bound is the larger of the [`CostModel`]'s estimate
//! for this policy and the slowest query measured so far in this decision, so a counter
//! that runs faster or slower than the model still keeps the contract as well as it can
//! be known.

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
}

/// The budget meaning "as many queries as the policy needs".
pub const UNLIMITED: u32 = u32::MAX;

/// Modelled cost of the work a decision does, in target cycles.
///
/// [`CostModel::CORTEX_M4F`] holds coefficients fitted to instruction counts of the
/// runtime on an emulated Cortex-M4F (see `BENCHMARKS.md`); the host simulator uses the
/// same numbers, so a budget given to `firmware-sim` means what it means on the MCU.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct CostModel {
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
}

impl CostModel {
    /// Coefficients for a Cortex-M4F running this crate built with `opt-level = 3`,
    /// in **executed instructions** (not cycles: multiply by a board's measured cycles
    /// per instruction, expected 1.3 to 2, before treating them as cycles).
    ///
    /// Origin: exact instruction counts of every decision of the blobs of
    /// `firmware/blobs` under QEMU 7.2 (`mps2-an386`, plugin `tools/qemu/insn_count.c`,
    /// `tools/qemu/bench.sh`), with the per-policy RBF cells of this version. Fitted by
    /// `tools/qemu/costfit/costfit.py`: non-negative weighted least squares on each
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
    pub const CORTEX_M4F: CostModel = CostModel {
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
    };
}

impl Default for CostModel {
    fn default() -> Self {
        CostModel::CORTEX_M4F
    }
}
