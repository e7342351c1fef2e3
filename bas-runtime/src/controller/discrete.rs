//! The discrete controller: `m` fixed actions, one block each, over state-only inputs;
//! built with the `discrete` feature.

use super::budget::{Clock, CycleCounter};
use super::{ceil_log2, Action, Controller, Decision};
use crate::action::ActionSpace;
use crate::le::F32s;
use crate::LoadError;

/// Checks the actions of a discrete controller over `spaces`: whole rows, each value
/// inside its variable's range.
pub(super) fn check(actions: F32s<'_>, spaces: &[ActionSpace<'_>]) -> Result<(), LoadError> {
    let n = spaces.len();
    let actions = F32s::new_checked(actions.as_bytes())?;
    if actions.is_empty() || actions.len() % n != 0 {
        return Err(LoadError::Controller);
    }
    for (i, a) in actions.iter().enumerate() {
        let s = spaces.get(i % n).ok_or(LoadError::Controller)?;
        if !(a >= s.lo() && a <= s.hi()) {
            return Err(LoadError::Controller);
        }
    }
    Ok(())
}

impl Controller<'_> {
    // Not inlined: each controller's locals take stack only while it runs.
    #[inline(never)]
    pub(super) fn discrete<C: CycleCounter + ?Sized>(
        &self,
        actions: F32s<'_>,
        z: &[f32],
        clock: &mut Clock,
        counter: &mut C,
    ) -> Decision {
        let p = &self.policy;
        let n = p.actions().len();
        if !clock.query(counter) {
            return self.safe_decision();
        }
        let (best, _) = p.greedy(z, crate::greedy::ANY_BLOCK);
        clock.done(counter);
        let mut action = Action::new();
        for j in 0..n {
            let _ = action.push(actions.get(best * n + j));
        }
        Decision {
            action,
            bits: ceil_log2(p.blocks() as u32),
            queries: 1,
            truncated: false,
            late: false,
        }
    }
}
