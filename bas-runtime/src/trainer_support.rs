//! What the trainer shares with the runtime, apart from the firmware API: the greedy rule,
//! the linear dot product, the block values of a loaded policy, the slice kernel and the
//! little-endian views of a blob's numbers.
//!
//! The trainer builds its learning data and its greedy targets through these, so that what
//! is trained is what the controller computes, bit for bit. A firmware needs none of it.

/// A checked policy without its blob, for the policy the trainer is fitting.
#[cfg(any(test, feature = "alloc"))]
pub use crate::blob::PolicyImage;
pub use crate::greedy::{argmax, LinearValues, ANY_BLOCK};
pub use crate::math::exp_exact_slice;

/// Borrowed little-endian arrays: how a blob's numbers are read in place (the type of
/// [`Policy::weights`](crate::Policy::weights) and of a skew table).
pub mod le {
    pub use crate::le::{F32s, Le, U32s, Word};
}

use crate::Policy;

/// Block values and greedy choices of a loaded policy at a normalised input `z` (see
/// [`Policy::normalise`]): the queries a controller makes, for the trainer's targets and
/// diagnostics.
pub trait PolicyValues {
    /// Each block's value at `z`, written into `out` (`blocks()` of them at most).
    fn block_values(&self, z: &[f32], out: &mut [f32]);
    /// The values of blocks `first..first + out.len()` at `z`, into `out`: the same bits
    /// as those entries of [`block_values`](Self::block_values).
    fn block_values_from(&self, z: &[f32], first: usize, out: &mut [f32]);
    /// The allowed block with the largest value at `z` (ties go to the lowest index) and
    /// that value: the greedy rule the runtime acts by and the trainer improves policies
    /// by.
    fn greedy(&self, z: &[f32], allowed: u64) -> (usize, f32);
    /// The allowed best of blocks `first..first + count` at `z` (`count` at most 16) as a
    /// choice among them (0 for `first`), and its value: a query of BAS with blocks per
    /// level.
    fn greedy_range(&self, z: &[f32], first: usize, count: usize, allowed: u64) -> (usize, f32);
    /// The better of blocks `first` and `first + 1` at `z` (ties go to `first`) and its
    /// value: the sequential search's query.
    fn greedy_pair(&self, z: &[f32], first: usize) -> (usize, f32);
    /// Each tree's leaf value at `z` for block `block` of a tree basis, in tree order, into
    /// `out`; returns how many were written (0 for a linear basis).
    fn tree_values(&self, z: &[f32], block: usize, out: &mut [f32]) -> usize;
    /// Block `block`'s value at each row of `inputs()` normalised values in `zs`, into
    /// `out` (one per row), walked tree by tree over the rows: the bits of
    /// [`block_values`](Self::block_values) row by row, with each tree's nodes in cache.
    /// `false`, with nothing written, for a linear basis.
    fn tree_block_rows(&self, zs: &[f32], block: usize, out: &mut [f32]) -> bool;
}

impl PolicyValues for Policy<'_> {
    #[inline]
    fn block_values(&self, z: &[f32], out: &mut [f32]) {
        Policy::block_values(self, z, out)
    }
    #[inline]
    fn block_values_from(&self, z: &[f32], first: usize, out: &mut [f32]) {
        Policy::block_values_from(self, z, first, out)
    }
    #[inline]
    fn greedy(&self, z: &[f32], allowed: u64) -> (usize, f32) {
        Policy::greedy(self, z, allowed)
    }
    #[inline]
    fn greedy_range(&self, z: &[f32], first: usize, count: usize, allowed: u64) -> (usize, f32) {
        Policy::greedy_range(self, z, first, count, allowed)
    }
    #[inline]
    fn greedy_pair(&self, z: &[f32], first: usize) -> (usize, f32) {
        Policy::greedy_pair(self, z, first)
    }
    #[inline]
    fn tree_values(&self, z: &[f32], block: usize, out: &mut [f32]) -> usize {
        Policy::tree_values(self, z, block, out)
    }
    #[inline]
    fn tree_block_rows(&self, zs: &[f32], block: usize, out: &mut [f32]) -> bool {
        Policy::tree_block_rows(self, zs, block, out)
    }
}
