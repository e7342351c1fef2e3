//! Binary Action Search: Algorithm 2, its sequential form (one variable at a time) and
//! its form with value blocks per level, and the walks they share. Always built.

use super::budget::{Clock, CycleCounter};
use super::query::Query;
use super::{action_of, Controller, Decision};
use crate::action::ActionSpace;
use crate::basis::MAX_INPUTS;
use crate::search::{Search, SequentialSearch};
use crate::MAX_ACTION_VARS;

impl Controller<'_> {
    // Not inlined: each controller's locals take stack only while it runs.
    #[inline(never)]
    pub(super) fn bas<C: CycleCounter + ?Sized>(
        &mut self,
        z: &mut [f32; MAX_INPUTS],
        clock: &mut Clock,
        counter: &mut C,
    ) -> Decision {
        let Controller {
            policy: p, rows, ..
        } = self;
        let mut query = Query::new(p, rows, z);
        walk(p.actions(), clock, counter, |a, allowed, _| {
            query.greedy(p, a, allowed).0
        })
    }

    // Not inlined: each controller's locals take stack only while it runs.
    #[inline(never)]
    pub(super) fn bas_levels<C: CycleCounter + ?Sized>(
        &mut self,
        z: &mut [f32; MAX_INPUTS],
        clock: &mut Clock,
        counter: &mut C,
    ) -> Decision {
        let Controller {
            policy: p, rows, ..
        } = self;
        let group = 1usize << p.actions().len().min(MAX_ACTION_VARS);
        let mut query = Query::new(p, rows, z);
        walk(p.actions(), clock, counter, |a, allowed, step| {
            let first = usize::from(step).saturating_mul(group);
            query.greedy_range(p, a, first, group, allowed).0
        })
    }

    // Not inlined: each controller's locals take stack only while it runs.
    #[inline(never)]
    pub(super) fn bas_sequential<C: CycleCounter + ?Sized>(
        &mut self,
        z: &mut [f32; MAX_INPUTS],
        clock: &mut Clock,
        counter: &mut C,
    ) -> Decision {
        let Controller {
            policy: p, rows, ..
        } = self;
        let mut query = Query::new(p, rows, z);
        walk_sequential(p.actions(), clock, counter, |a, first| {
            query.greedy_pair(p, a, first).0
        })
    }
}

/// Algorithm 2's walk over `spaces`, one query per step while the budget allows:
/// `choose(point, allowed, step)` is the decision at the current search point (the
/// action values, padded to [`MAX_ACTION_VARS`]) and step among the allowed choices.
#[inline(always)]
pub(super) fn walk<C: CycleCounter + ?Sized>(
    spaces: &[ActionSpace<'_>],
    clock: &mut Clock,
    counter: &mut C,
    mut choose: impl FnMut(&[f32; MAX_ACTION_VARS], u64, u8) -> usize,
) -> Decision {
    let mut search = Search::new(spaces);
    let mut a = [0f32; MAX_ACTION_VARS];
    let mut queries = 0;
    let mut truncated = false;
    while !search.done() {
        if !clock.query(counter) {
            truncated = true;
            break;
        }
        search.values(&mut a);
        search.apply(choose(&a, search.allowed_mask(), search.step()));
        queries += 1;
        clock.done(counter);
    }
    search.values(&mut a);
    Decision {
        action: action_of(&a, spaces.len()),
        bits: search.step(),
        queries,
        truncated,
        late: false,
    }
}

/// [`SequentialSearch`]'s walk over `spaces`, one query per decision while the budget
/// allows: `choose(point, first)` is the better of blocks `first` ("decrease variable
/// `first / 2`") and `first + 1` ("increase it") at the current search point.
#[inline(always)]
pub(super) fn walk_sequential<C: CycleCounter + ?Sized>(
    spaces: &[ActionSpace<'_>],
    clock: &mut Clock,
    counter: &mut C,
    mut choose: impl FnMut(&[f32; MAX_ACTION_VARS], usize) -> usize,
) -> Decision {
    let mut search = SequentialSearch::new(spaces);
    let mut a = [0f32; MAX_ACTION_VARS];
    let mut queries = 0;
    let mut truncated = false;
    while !search.done() {
        if !clock.query(counter) {
            truncated = true;
            break;
        }
        search.values(&mut a);
        search.apply_block(choose(&a, search.first_block()));
        queries += 1;
        clock.done(counter);
    }
    search.values(&mut a);
    Decision {
        action: action_of(&a, spaces.len()),
        bits: search.bits(),
        queries,
        truncated,
        late: false,
    }
}
