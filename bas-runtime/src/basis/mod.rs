//! Basis functions: the paper's RBF grid, polynomials, and tree ensembles.
//!
//! This is the only implementation of the features: the trainer builds its feature
//! matrices by calling [`Basis::for_each_feature`] on a loaded policy, so what was trained
//! is what is deployed.
//!
//! Inputs reach a basis already normalised (see [`Policy::normalise`](crate::Policy)).
//! A basis computes one value per *block* (one block per decision choice): a linear basis
//! as the dot product of its features with that block's weights, a tree ensemble as the
//! mean leaf of that block's trees.
//!
//! One room per kind: `rbf` (the grid and its per-decision cache, always built) and
//! the dot kernels of the linear bases in `linear`; the blob types of the optional kinds
//! in `wire` (always built, so that the blob grammar does not depend on the Cargo
//! features: a kind compiled out still parses, and is refused as
//! [`LoadError::Unsupported`]); and what the optional kinds compute, each in a module
//! built with its feature: `poly` (feature `poly`), `trees` and `compact` (feature
//! `trees`). [`Basis`] dispatches to them through the `Kind` trait, whose default
//! methods are a kind compiled out.

use serde::{Deserialize, Serialize};

use crate::le::F32s;
use crate::math::MathKernel;
use crate::LoadError;

#[cfg(feature = "trees")]
mod compact;
mod linear;
#[cfg(feature = "poly")]
mod poly;
mod rbf;
#[cfg(test)]
mod tests;
#[cfg(feature = "trees")]
mod trees;
mod wire;

pub(crate) use rbf::RbfRows;
pub use rbf::{Rbf, RbfKernel};
pub use wire::{grid_threshold, CompactSplit, CompactTrees, LeafCode, Poly, TreeNode, Trees};

/// Most inputs a basis takes (state plus action variables).
pub const MAX_INPUTS: usize = 16;
/// Most features of a linear basis.
pub const MAX_FEATURES: usize = 4096;
/// Largest exponent in a polynomial term.
pub const MAX_EXPONENT: u8 = 8;
/// Deepest tree a tree ensemble may hold; bounds both validation memory and query time.
pub const MAX_TREE_DEPTH: usize = 128;
/// Bytes of one tree node: `feature: u16`, `reserved: u16 = 0`, `value: f32`, `right: u32`.
pub const TREE_NODE_BYTES: usize = 12;
/// The `feature` of a leaf node.
pub const LEAF: u16 = u16::MAX;
/// Bits of a compact split's head byte that hold its input.
pub const COMPACT_FEATURE: u8 = 0x0f;
/// Head bit of a compact split whose left child is a leaf.
pub const COMPACT_LEFT_LEAF: u8 = 0x40;
/// Head bit of a compact split whose right child is a leaf.
pub const COMPACT_RIGHT_LEAF: u8 = 0x80;
/// Largest threshold or leaf code of a compact tree ensemble.
pub const COMPACT_MAX_CODE: u16 = u16::MAX;

/// What a loaded basis computes, kind by kind. Each kind implements it in its own
/// module; a kind whose Cargo feature is off implements it with these defaults: it does
/// not load ([`check`](Kind::check) says [`LoadError::Unsupported`]), so the other
/// methods, which compute nothing, are never reached.
trait Kind {
    /// Checks the kind for a controller with `blocks` value blocks, of which one query
    /// evaluates `group` consecutive ones; returns the largest sum of tree depths over
    /// such a group (0 for linear bases).
    fn check(&self, blocks: usize, group: usize) -> Result<u32, LoadError> {
        let _ = (blocks, group);
        Err(LoadError::Unsupported)
    }

    /// Calls `f` with each feature of a linear basis at `z`, in order.
    fn for_each_feature(&self, z: &[f32], kernel: MathKernel, f: impl FnMut(f32)) {
        let _ = (z, kernel, f);
    }

    /// Writes the values of blocks `0..out.len()` at `z` into `out`.
    fn values(&self, z: &[f32], kernel: MathKernel, weights: F32s<'_>, out: &mut [f32]) {
        let _ = (z, kernel, weights);
        out.iter_mut().for_each(|o| *o = 0.0);
    }

    /// Writes the values of blocks `first..first + out.len()` at `z` into `out` (tree
    /// kinds; [`Basis::values_from`] serves a linear basis through `values`).
    fn values_from(
        &self,
        z: &[f32],
        kernel: MathKernel,
        weights: F32s<'_>,
        first: usize,
        out: &mut [f32],
    ) {
        let _ = (z, kernel, weights, first);
        out.iter_mut().for_each(|o| *o = 0.0);
    }

    /// Each tree's leaf value at `z` for the trees of block `block` into `out`; how many
    /// were written (0 for a linear basis).
    fn tree_values(&self, z: &[f32], block: usize, out: &mut [f32]) -> usize {
        let _ = (z, block, out);
        0
    }

    /// Block `block`'s value at each of the rows of `k` inputs in `zs`, into `out` (one
    /// per row), tree by tree over the rows: the bits of the block's value row by row.
    /// `false` (and nothing written) for a linear basis.
    fn tree_block_rows(&self, zs: &[f32], k: usize, block: usize, out: &mut [f32]) -> bool {
        let _ = (zs, k, block, out);
        false
    }
}

#[cfg(not(feature = "poly"))]
impl Kind for Poly<'_> {}
#[cfg(not(feature = "trees"))]
impl Kind for Trees<'_> {}
#[cfg(not(feature = "trees"))]
impl Kind for CompactTrees<'_> {}

/// The approximation architecture of a policy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Basis<'a> {
    /// Radial basis functions on a grid (section 5.1).
    #[serde(borrow)]
    Rbf(Rbf<'a>),
    /// Polynomial terms (section 5.2).
    #[serde(borrow)]
    Poly(Poly<'a>),
    /// Extra-Trees regression trees (section 5.3).
    #[serde(borrow)]
    Trees(Trees<'a>),
    /// Extra-Trees regression trees in the compact encoding (format version 2).
    #[serde(borrow)]
    CompactTrees(CompactTrees<'a>),
}

impl Basis<'_> {
    /// Number of (normalised) inputs the basis reads.
    pub fn inputs(&self) -> usize {
        match self {
            Basis::Rbf(r) => r.counts().len(),
            Basis::Poly(p) => p.inputs(),
            Basis::Trees(t) => t.inputs(),
            Basis::CompactTrees(t) => t.inputs(),
        }
    }

    /// Number of features of a linear basis; 0 for trees, which have no weights.
    pub fn features(&self) -> usize {
        match self {
            Basis::Rbf(r) => r.centres() + usize::from(r.constant),
            Basis::Poly(p) => p.terms(),
            Basis::Trees(_) | Basis::CompactTrees(_) => 0,
        }
    }

    /// The short name used in `inspect` and error messages.
    pub fn name(&self) -> &'static str {
        match self {
            Basis::Rbf(_) => "rbf",
            Basis::Poly(_) => "poly",
            Basis::Trees(_) => "trees",
            Basis::CompactTrees(_) => "compact-trees",
        }
    }

    /// The blob format version that first had this basis: 2 for compact trees, 1 for
    /// every other kind. A blob records exactly this version, so that every blob format
    /// 1 could express keeps its bytes.
    pub fn format_version(&self) -> u16 {
        match self {
            Basis::CompactTrees(_) => 2,
            _ => 1,
        }
    }

    /// Checks the basis for a controller with `blocks` value blocks, of which one query
    /// evaluates `group` consecutive ones; returns the largest sum of tree depths over
    /// such a group (0 for linear bases), which bounds a query's cost. Kinds compiled
    /// out by their Cargo feature do not load.
    pub(crate) fn check(&self, blocks: usize, group: usize) -> Result<u32, LoadError> {
        match self {
            Basis::Rbf(r) => Kind::check(r, blocks, group),
            Basis::Poly(p) => Kind::check(p, blocks, group),
            Basis::Trees(t) => Kind::check(t, blocks, group),
            Basis::CompactTrees(t) => Kind::check(t, blocks, group),
        }
    }

    /// Calls `f` with each feature of a linear basis at normalised input `z`, in order.
    /// Does nothing for trees.
    #[inline]
    pub fn for_each_feature(&self, z: &[f32], kernel: MathKernel, f: impl FnMut(f32)) {
        match self {
            Basis::Rbf(r) => Kind::for_each_feature(r, z, kernel, f),
            Basis::Poly(p) => Kind::for_each_feature(p, z, kernel, f),
            Basis::Trees(_) | Basis::CompactTrees(_) => {}
        }
    }

    /// Writes each block's value at `z` into `out` (one entry per block; `out.len()`
    /// blocks are computed). Linear bases take weights block after block.
    #[inline]
    pub fn values(&self, z: &[f32], kernel: MathKernel, weights: F32s<'_>, out: &mut [f32]) {
        match self {
            Basis::Trees(t) => t.values(z, kernel, weights, out),
            Basis::CompactTrees(t) => t.values(z, kernel, weights, out),
            Basis::Rbf(r) => r.values(z, kernel, weights, out),
            Basis::Poly(p) => p.values(z, kernel, weights, out),
        }
    }

    /// Like [`values`](Self::values) for blocks `first..first + out.len()` only: the same
    /// bits for each of them (blocks do not interact), at the cost of `out.len()` blocks.
    /// What the sequential search evaluates: the two blocks of one variable.
    #[inline]
    pub fn values_from(
        &self,
        z: &[f32],
        kernel: MathKernel,
        weights: F32s<'_>,
        first: usize,
        out: &mut [f32],
    ) {
        match self {
            Basis::Trees(t) => t.values_from(z, kernel, weights, first, out),
            Basis::CompactTrees(t) => t.values_from(z, kernel, weights, first, out),
            // A linear basis's blocks from `first` are its values under their weights.
            Basis::Rbf(_) | Basis::Poly(_) => {
                let f = self.features();
                let w = weights.sub(first.saturating_mul(f), out.len().saturating_mul(f));
                self.values(z, kernel, w, out)
            }
        }
    }

    /// Each tree's leaf value at `z` for the trees of block `block`, in tree order, into
    /// `out` (as many as fit); returns how many were written, 0 for a linear basis. What
    /// a tree ensemble's mean is made of: for the trainer's estimators and diagnostics.
    pub fn tree_values(&self, z: &[f32], block: usize, out: &mut [f32]) -> usize {
        match self {
            Basis::Trees(t) => t.tree_values(z, block, out),
            Basis::CompactTrees(t) => t.tree_values(z, block, out),
            Basis::Rbf(_) | Basis::Poly(_) => 0,
        }
    }

    /// Block `block`'s value at each row of `k` inputs in `zs` (`out.len()` rows), tree
    /// by tree over the rows, so that a tree's nodes stay in cache while the rows walk
    /// it; the same bits as [`values`](Self::values) row by row. `false`, with nothing
    /// written, for a linear basis: for the trainer's targets over many samples.
    pub fn tree_block_rows(&self, zs: &[f32], k: usize, block: usize, out: &mut [f32]) -> bool {
        match self {
            Basis::Trees(t) => t.tree_block_rows(zs, k, block, out),
            Basis::CompactTrees(t) => t.tree_block_rows(zs, k, block, out),
            Basis::Rbf(_) | Basis::Poly(_) => false,
        }
    }
}
