//! The decision contract, as an oracle: what every decision of every loaded policy must
//! satisfy, whatever the state and the budget. The mutation test and the fuzz targets
//! drive it with their own states and budgets.

use std::vec::Vec;

use crate::action::ActionSpace;
use crate::budget::{SimCounter, UNLIMITED};
use crate::{Controller, ControllerKind, DecideError, Decision, Policy, MAX_BITS};

/// Queries an exhaustive scan may make under [`Oracle::decide`]: a policy with up to 2^20
/// candidates under an unlimited budget would be slow enough to pass for a hang.
pub const EXHAUSTIVE_QUERIES: u32 = 4096;

/// A [`Controller`] whose every decision is checked against the contract:
///
/// - a state of the wrong length or with a non-finite value is a typed error
///   ([`DecideError::StateLength`], [`DecideError::NonFiniteState`]), and nothing else is;
/// - the action has one value per variable, each inside its variable's range;
/// - `bits` is at most [`MAX_BITS`] and what the controller can resolve: BAS makes one
///   query per bit, sequential BAS at most the sum of the variables' bits (and
///   [`Controller::bits_per_variable`] adds up to its queries), AAM at most one step,
///   discrete at most `1 + log2(blocks)`, exhaustive at most 20;
/// - a zero budget makes no query, and a limited one is kept on the model's counter
///   (the decision's fixed part aside);
/// - the stateless controllers (all but AAM) give the same decision again.
pub struct Oracle<'a> {
    ctl: Controller<'a>,
    spaces: Vec<ActionSpace<'a>>,
    kind: ControllerKind<'a>,
    cap: u32,
}

impl<'a> Oracle<'a> {
    /// An oracle over `policy` (checking its safe action's length).
    pub fn new(policy: Policy<'a>) -> Self {
        let spaces = policy.actions().to_vec();
        assert_eq!(
            policy.safe_action().len(),
            spaces.len(),
            "safe action length"
        );
        let kind = *policy.controller();
        let ctl = Controller::new(policy);
        let cap = ctl.budget_for(EXHAUSTIVE_QUERIES);
        Oracle {
            ctl,
            spaces,
            kind,
            cap,
        }
    }

    /// The controller, for its budgets and its reset.
    pub fn controller(&mut self) -> &mut Controller<'a> {
        &mut self.ctl
    }

    /// Decides `state` within `budget` (for an exhaustive controller at most
    /// [`EXHAUSTIVE_QUERIES`] queries' worth) on a fresh [`SimCounter`] and checks the
    /// decision; `None` for a bad state (after checking that it is one).
    pub fn decide(&mut self, state: &[f32], budget: u32) -> Option<Decision> {
        let mut budget = budget;
        if matches!(self.kind, ControllerKind::Exhaustive { .. }) {
            budget = budget.min(self.cap);
        }
        let sd = self.ctl.policy().state_dim();
        let mut clock = SimCounter::new();
        let d = match self.ctl.decide(state, budget, &mut clock) {
            Ok(d) => d,
            Err(e) => {
                assert!(
                    matches!(e, DecideError::StateLength | DecideError::NonFiniteState),
                    "decide failed with {e:?} on {state:?}"
                );
                let bad = state.len() != sd || state.iter().any(|x| !x.is_finite());
                assert!(bad, "decide: {e:?} for a good state {state:?}");
                return None;
            }
        };
        self.check(&d, state, budget, clock.cycles());
        if !matches!(self.kind, ControllerKind::Aam { .. }) {
            let again = self.ctl.decide(state, budget, &mut SimCounter::new());
            // Bit-identical (NaN-free: actions are clamped into finite ranges).
            assert_eq!(again.as_ref().ok(), Some(&d), "not deterministic");
        }
        Some(d)
    }

    fn check(&self, d: &Decision, state: &[f32], budget: u32, spent: u32) {
        let kind = &self.kind;
        assert_eq!(d.action.len(), self.spaces.len(), "action length");
        for (a, s) in d.action.iter().zip(&self.spaces) {
            assert!(
                *a >= s.lo() && *a <= s.hi(),
                "action {a} outside [{}, {}] ({kind:?}, state {state:?}, budget {budget})",
                s.lo(),
                s.hi()
            );
        }
        assert!(d.bits <= MAX_BITS, "bits {}", d.bits);
        let max_bits = self.spaces.iter().map(|s| s.bits()).max().unwrap_or(0);
        match kind {
            ControllerKind::Bas | ControllerKind::BasLevels => {
                assert!(
                    d.bits <= max_bits && d.queries == u32::from(d.bits),
                    "{d:?}"
                )
            }
            ControllerKind::BasSequential => {
                let total: u32 = self.spaces.iter().map(|a| u32::from(a.bits())).sum();
                assert!(d.bits <= max_bits && d.queries <= total, "{d:?}");
                let per = self.ctl.bits_per_variable(d);
                assert_eq!(per.iter().map(|&b| u32::from(b)).sum::<u32>(), d.queries);
            }
            ControllerKind::Aam { .. } => assert!(d.bits <= 1 && d.queries <= 1, "{d:?}"),
            ControllerKind::Discrete { .. } => {
                let blocks = self.ctl.policy().blocks();
                assert!(u32::from(d.bits) <= 1 + blocks.ilog2(), "{d:?}")
            }
            ControllerKind::Exhaustive { .. } => assert!(d.bits <= 20, "{d:?}"),
        }
        if budget == 0 {
            assert_eq!(d.queries, 0, "queries under a zero budget");
        }
        // The budget contract, with the model's own counter, and its report.
        if budget != UNLIMITED {
            assert!(
                spent <= budget.max(self.ctl.decide_cycles()),
                "spent {spent} of {budget}"
            );
        }
        assert_eq!(
            d.late,
            spent > budget || budget < self.ctl.decide_cycles(),
            "late flag: spent {spent} of {budget}"
        );
    }
}
