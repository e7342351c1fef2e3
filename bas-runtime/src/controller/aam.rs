//! Adaptive Action Modification (Algorithm 1): one query per call from the previous
//! action, with a step that grows while the decision repeats; built with the `aam`
//! feature.

use super::budget::{Clock, CycleCounter};
use super::{action_of, Controller, Decision};
use crate::basis::MAX_INPUTS;
use crate::{LoadError, MAX_ACTION_VARS};

/// Checks an AAM controller's parameters.
pub(super) fn check(
    factor: f32,
    initial_step: f32,
    min_step: f32,
    max_step: f32,
) -> Result<(), LoadError> {
    let finite = [factor, initial_step, min_step, max_step]
        .iter()
        .all(|v| v.is_finite());
    if finite
        && factor > 1.0
        && min_step > 0.0
        && min_step <= initial_step
        && initial_step <= max_step
    {
        Ok(())
    } else {
        Err(LoadError::Controller)
    }
}

impl Controller<'_> {
    // Not inlined: each controller's locals take stack only while it runs.
    #[inline(never)]
    pub(super) fn aam<C: CycleCounter + ?Sized>(
        &mut self,
        factor: f32,
        min_step: f32,
        max_step: f32,
        z: &mut [f32; MAX_INPUTS],
        clock: &mut Clock,
        counter: &mut C,
    ) -> Decision {
        let p = &self.policy;
        let sd = p.state_dim();
        let na = p.actions().len();
        let spaces = p.actions();
        let mut a = [0f32; MAX_ACTION_VARS];
        for ((v, s), &u) in a.iter_mut().zip(spaces).zip(&self.aam.pos) {
            *v = s.value_at_fraction(u);
        }
        if !clock.query(counter) {
            return Decision {
                action: action_of(&a, spaces.len()),
                bits: 0,
                queries: 0,
                truncated: true,
                late: false,
            };
        }
        p.normalise_from(
            sd,
            a.get(..na).unwrap_or(&[]),
            z.get_mut(sd..).unwrap_or(&mut []),
        );
        let (choice, _) = p.greedy(z, crate::greedy::ANY_BLOCK);
        clock.done(counter);
        let st = &mut self.aam;
        for (j, s) in spaces.iter().enumerate() {
            let e: i8 = if choice & (1 << j) != 0 { 1 } else { -1 };
            let (Some(pos), Some(step), Some(prev)) =
                (st.pos.get_mut(j), st.step.get_mut(j), st.prev.get_mut(j))
            else {
                continue;
            };
            // Delta_t = Delta_{t-1} K^(e_t e_{t-1}); no change on the first call.
            match e * *prev {
                1 => *step *= factor,
                -1 => *step /= factor,
                _ => {}
            }
            *step = step.max(min_step).min(max_step);
            *prev = e;
            let grid = (s.levels() - 1) as f32;
            *pos = (*pos + f32::from(e) * *step / grid).clamp(0.0, 1.0);
            if let Some(v) = a.get_mut(j) {
                *v = s.value_at_fraction(*pos);
            }
        }
        Decision {
            action: action_of(&a, spaces.len()),
            bits: 1,
            queries: 1,
            truncated: false,
            late: false,
        }
    }
}
