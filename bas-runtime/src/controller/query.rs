//! How a controller asks the policy about action points during one decision: through
//! the per-decision RBF cache when the policy has one, else by normalising the action
//! after the state and evaluating the basis.

use crate::basis::{RbfRows, MAX_INPUTS};
use crate::{Policy, MAX_ACTION_VARS};

/// How a controller asks the policy about action points during one decision, with the
/// state already normalised into `z`.
pub(super) enum Query<'c> {
    /// Through the per-decision RBF cache (one action variable, one or two blocks): the
    /// action's normalisation `(offset, scale)`.
    Cached {
        rows: &'c mut RbfRows,
        offset: f32,
        scale: f32,
    },
    /// The action variables normalised into `z` after the state, then the basis.
    General { z: &'c mut [f32; MAX_INPUTS] },
}

impl<'c> Query<'c> {
    pub(super) fn new(p: &Policy<'_>, rows: &'c mut RbfRows, z: &'c mut [f32; MAX_INPUTS]) -> Self {
        if p.rbf_rows(z, rows) {
            let (offset, scale) = p.norm(p.state_dim());
            Query::Cached {
                rows,
                offset,
                scale,
            }
        } else {
            Query::General { z }
        }
    }

    /// [`Policy::greedy`] at action point `a` (padded to [`MAX_ACTION_VARS`]): the same
    /// result, bit for bit, through the cache when there is one.
    #[inline(always)]
    pub(super) fn greedy(
        &mut self,
        p: &Policy<'_>,
        a: &[f32; MAX_ACTION_VARS],
        allowed: u64,
    ) -> (usize, f32) {
        match self {
            Query::Cached {
                rows,
                offset,
                scale,
            } => {
                let x = (a[0] - *offset) / *scale;
                let mut v = [0f32; 2];
                let v = v.get_mut(..p.blocks().min(2)).unwrap_or(&mut []);
                rows.values(x, p.kernel(), p.weights(), v);
                crate::greedy::argmax(v, allowed)
            }
            Query::General { z } => {
                let sd = p.state_dim();
                let na = p.actions().len();
                p.normalise_from(
                    sd,
                    a.get(..na).unwrap_or(&[]),
                    z.get_mut(sd..).unwrap_or(&mut []),
                );
                p.greedy(&z[..], allowed)
            }
        }
    }

    /// [`Policy::greedy_range`] at action point `a`: the allowed best of blocks
    /// `first..first + count`, as a choice among them.
    #[inline(always)]
    pub(super) fn greedy_range(
        &mut self,
        p: &Policy<'_>,
        a: &[f32; MAX_ACTION_VARS],
        first: usize,
        count: usize,
        allowed: u64,
    ) -> (usize, f32) {
        match self {
            // The cache serves at most two blocks, the first group.
            Query::Cached { .. } => self.greedy(p, a, allowed),
            Query::General { z } => {
                let sd = p.state_dim();
                let na = p.actions().len();
                p.normalise_from(
                    sd,
                    a.get(..na).unwrap_or(&[]),
                    z.get_mut(sd..).unwrap_or(&mut []),
                );
                p.greedy_range(&z[..], first, count, allowed)
            }
        }
    }

    /// [`Policy::greedy_pair`] at action point `a`: the better of blocks `first` and
    /// `first + 1`. The cache serves one action variable only, whose pair is blocks 0
    /// and 1.
    #[inline(always)]
    pub(super) fn greedy_pair(
        &mut self,
        p: &Policy<'_>,
        a: &[f32; MAX_ACTION_VARS],
        first: usize,
    ) -> (usize, f32) {
        match self {
            Query::Cached { .. } => self.greedy(p, a, crate::greedy::ANY_BLOCK),
            Query::General { z } => {
                let sd = p.state_dim();
                let na = p.actions().len();
                p.normalise_from(
                    sd,
                    a.get(..na).unwrap_or(&[]),
                    z.get_mut(sd..).unwrap_or(&mut []),
                );
                p.greedy_pair(&z[..], first)
            }
        }
    }
}
