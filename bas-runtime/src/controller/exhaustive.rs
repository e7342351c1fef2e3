//! The exhaustive controller: greedy over `per_dim^n` evenly spaced actions; built with
//! the `exhaustive` feature.

use super::budget::{Clock, CycleCounter};
use super::query::Query;
use super::{
    action_of, ceil_log2, floor_log2, safe_decision, Controller, Decision, MAX_EXHAUSTIVE,
};
use crate::basis::MAX_INPUTS;
use crate::{LoadError, MAX_ACTION_VARS};

/// Checks an exhaustive controller over `n` action variables.
pub(super) fn check(per_dim: u16, n: usize) -> Result<(), LoadError> {
    if per_dim < 2 || candidates(per_dim, n) > MAX_EXHAUSTIVE {
        Err(LoadError::Controller)
    } else {
        Ok(())
    }
}

/// Candidate actions an exhaustive controller scans.
pub(super) fn candidates(per_dim: u16, n: usize) -> u32 {
    (0..n).fold(1u32, |p, _| p.saturating_mul(per_dim as u32))
}

impl Controller<'_> {
    // Not inlined: each controller's locals take stack only while it runs.
    #[inline(never)]
    pub(super) fn exhaustive<C: CycleCounter + ?Sized>(
        &mut self,
        per_dim: u16,
        z: &mut [f32; MAX_INPUTS],
        clock: &mut Clock,
        counter: &mut C,
    ) -> Decision {
        let Controller {
            policy: p, rows, ..
        } = self;
        let mut query = Query::new(p, rows, z);
        let spaces = p.actions();
        let total = candidates(per_dim, spaces.len());
        // Loading guarantees per_dim >= 2; `max` lets the compiler see no division by zero.
        let pd = u32::from(per_dim.max(2));
        let mut best: Option<([f32; MAX_ACTION_VARS], f32)> = None;
        let mut a = [0f32; MAX_ACTION_VARS];
        let mut queries = 0;
        for idx in 0..total {
            if !clock.query(counter) {
                break;
            }
            let mut rest = idx;
            for (v, s) in a.iter_mut().zip(spaces) {
                let k = rest % pd;
                rest /= pd;
                *v = s.value_of(k, pd - 1);
            }
            let (_, v) = query.greedy(p, &a, crate::greedy::ANY_BLOCK);
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((a, v));
            }
            queries += 1;
            clock.done(counter);
        }
        match best {
            None => safe_decision(p),
            Some((a, _)) => Decision {
                action: action_of(&a, spaces.len()),
                bits: if queries == total {
                    ceil_log2(total)
                } else {
                    floor_log2(queries)
                },
                queries,
                truncated: queries < total,
                late: false,
            },
        }
    }
}
