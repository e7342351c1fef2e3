//! The blob types of the optional bases (polynomials, trees, compact trees), their
//! constructors and accessors. Always built, whatever the features: the blob grammar
//! is the same for every build, so a kind compiled out still parses (and is refused as
//! [`LoadError::Unsupported`](crate::LoadError::Unsupported)), and the writer writes
//! every kind.

use serde::{Deserialize, Serialize};

use super::{LEAF, TREE_NODE_BYTES};
use crate::le::{F32s, U32s};

/// Threshold `code` of an input whose grid is `(lo, step)`: `lo + code * step`, in `f32`.
/// The one definition of a compact threshold; the trainer fits with it.
#[inline]
pub fn grid_threshold(lo: f32, step: f32, code: u16) -> f32 {
    lo + f32::from(code) * step
}

/// A polynomial basis: one feature per term, each a product of input powers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Poly<'a> {
    pub(super) inputs: u8,
    /// `terms x inputs` exponents, one row per term.
    #[serde(serialize_with = "crate::le::raw_bytes")]
    #[serde(borrow)]
    pub(super) exponents: &'a [u8],
}

/// A tree ensemble: for every block, `trees_per_block` regression trees in pre-order.
///
/// A split node at index `i` goes to `i + 1` when `x[feature] < value` and to `right`
/// otherwise; a leaf (`feature == LEAF`) returns `value`. Loading checks that every tree
/// is a complete pre-order layout inside its own node range, so a walk always ends at a
/// leaf within [`MAX_TREE_DEPTH`](super::MAX_TREE_DEPTH) steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trees<'a> {
    pub(super) inputs: u8,
    pub(super) trees_per_block: u16,
    #[serde(borrow)]
    pub(super) roots: U32s<'a>,
    #[serde(serialize_with = "crate::le::raw_bytes")]
    #[serde(borrow)]
    pub(super) nodes: &'a [u8],
}

/// How the leaves of a [`CompactTrees`] ensemble are stored.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum LeafCode {
    /// Raw little-endian `f32`, 4 bytes a leaf.
    F32,
    /// A little-endian `u16` code, 2 bytes a leaf: the value is `offset + code * scale`
    /// in `f32` ([`LeafCode::value`]).
    U16 {
        /// The value of code 0.
        offset: f32,
        /// The step between codes (positive).
        scale: f32,
    },
}

impl LeafCode {
    /// Bytes of one leaf.
    pub fn bytes(&self) -> usize {
        match self {
            LeafCode::F32 => 4,
            LeafCode::U16 { .. } => 2,
        }
    }

    /// The value of a `u16` code (for [`LeafCode::F32`], the code as a number).
    #[inline]
    pub fn value(&self, code: u16) -> f32 {
        match *self {
            LeafCode::U16 { offset, scale } => grid_threshold(offset, scale, code),
            LeafCode::F32 => f32::from(code),
        }
    }
}

/// A tree ensemble in the compact encoding (format version 2): what
/// [`Trees`] computes, in 3.5 to 4.5 bytes a node instead of 12.
///
/// Every tree is stored as its splits and its leaves, each in pre-order, in two arrays;
/// tree `t`'s splits start at `roots[t]` and its leaves at `roots[t] + t` (a tree with
/// `s` splits has `s + 1` leaves). A split is `index_bytes + 3` bytes: a head byte (the
/// input in bits 0-3, [`COMPACT_LEFT_LEAF`](super::COMPACT_LEFT_LEAF) and [`COMPACT_RIGHT_LEAF`](super::COMPACT_RIGHT_LEAF) in bits 6 and 7,
/// bits 4-5 zero), a `u16` threshold code, and the right child's index inside its tree
/// (`u16` or `u32`): a leaf index if the right child is a leaf, else a split index. The
/// left child is the next split, or the next leaf in pre-order, which the walk knows
/// without storing it: a walk at split `s` with `l` leaves before it goes right to split
/// `r` with `l + r - s` leaves before that (the left subtree has `r - s - 1` splits and
/// one leaf more).
///
/// A split sends `x` left when `x[input] < lo + code * step` (in `f32`, see
/// [`grid_threshold`]), with `(lo, step)` the input's threshold grid; the trainer fits
/// thresholds on that very grid, so nothing is rounded after training.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CompactTrees<'a> {
    pub(super) inputs: u8,
    pub(super) trees_per_block: u16,
    pub(super) index_bytes: u8,
    pub(super) leaf_code: LeafCode,
    #[serde(borrow)]
    pub(super) grid: F32s<'a>,
    #[serde(borrow)]
    pub(super) roots: U32s<'a>,
    #[serde(serialize_with = "crate::le::raw_bytes")]
    #[serde(borrow)]
    pub(super) splits: &'a [u8],
    #[serde(serialize_with = "crate::le::raw_bytes")]
    #[serde(borrow)]
    pub(super) leaves: &'a [u8],
}

/// One decoded tree node.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreeNode {
    /// Split input, or [`LEAF`].
    pub feature: u16,
    /// Threshold of a split, value of a leaf.
    pub value: f32,
    /// Absolute index of a split's right child (0 for a leaf).
    pub right: u32,
}

impl<'a> Poly<'a> {
    /// Builds a polynomial basis from a `terms x inputs` exponent table.
    pub fn new(inputs: u8, exponents: &'a [u8]) -> Self {
        Poly { inputs, exponents }
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.inputs as usize
    }

    /// The exponent table, one row of `inputs` exponents per term.
    pub fn exponents(&self) -> &'a [u8] {
        self.exponents
    }

    pub(super) fn terms(&self) -> usize {
        self.exponents.len() / self.inputs().max(1)
    }
}

impl<'a> Trees<'a> {
    /// Builds a tree ensemble from its raw arrays (checked when the policy loads).
    pub fn new(inputs: u8, trees_per_block: u16, roots: U32s<'a>, nodes: &'a [u8]) -> Self {
        Trees {
            inputs,
            trees_per_block,
            roots,
            nodes,
        }
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.inputs as usize
    }

    /// Trees averaged for each block.
    pub fn trees_per_block(&self) -> usize {
        self.trees_per_block as usize
    }

    /// Index of each tree's first node, block after block.
    pub fn roots(&self) -> U32s<'a> {
        self.roots
    }

    /// Number of nodes in all trees.
    pub fn node_count(&self) -> usize {
        self.nodes.len() / TREE_NODE_BYTES
    }

    /// Node `i`, or a zero leaf past the end.
    #[inline]
    pub fn node(&self, i: usize) -> TreeNode {
        let raw = i
            .checked_mul(TREE_NODE_BYTES)
            .and_then(|s| self.nodes.get(s..s.checked_add(TREE_NODE_BYTES)?));
        match raw {
            Some(&[f0, f1, _, _, v0, v1, v2, v3, r0, r1, r2, r3]) => TreeNode {
                feature: u16::from_le_bytes([f0, f1]),
                value: f32::from_le_bytes([v0, v1, v2, v3]),
                right: u32::from_le_bytes([r0, r1, r2, r3]),
            },
            _ => TreeNode {
                feature: LEAF,
                value: 0.0,
                right: 0,
            },
        }
    }
}

/// One decoded compact split.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CompactSplit {
    /// The head byte: input, leaf flags.
    pub head: u8,
    /// The threshold code.
    pub threshold: u16,
    /// The right child's index inside its tree (a leaf's if the right child is a leaf).
    pub right: u32,
}

impl<'a> CompactTrees<'a> {
    /// Builds a compact tree ensemble from its raw arrays (checked when the policy loads).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        inputs: u8,
        trees_per_block: u16,
        index_bytes: u8,
        leaf_code: LeafCode,
        grid: F32s<'a>,
        roots: U32s<'a>,
        splits: &'a [u8],
        leaves: &'a [u8],
    ) -> Self {
        CompactTrees {
            inputs,
            trees_per_block,
            index_bytes,
            leaf_code,
            grid,
            roots,
            splits,
            leaves,
        }
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.inputs as usize
    }

    /// Trees averaged for each block.
    pub fn trees_per_block(&self) -> usize {
        self.trees_per_block as usize
    }

    /// Bytes of a right-child index: 2 or 4.
    pub fn index_bytes(&self) -> usize {
        self.index_bytes as usize
    }

    /// How leaves are stored.
    pub fn leaf_code(&self) -> LeafCode {
        self.leaf_code
    }

    /// `(lo, step)` of each input's threshold grid, input after input.
    pub fn grid(&self) -> F32s<'a> {
        self.grid
    }

    /// Index of each tree's first split, block after block.
    pub fn roots(&self) -> U32s<'a> {
        self.roots
    }

    /// Bytes of one split.
    pub fn split_bytes(&self) -> usize {
        3 + self.index_bytes()
    }

    /// Number of splits in all trees.
    pub fn split_count(&self) -> usize {
        self.splits.len() / self.split_bytes().max(1)
    }

    /// Number of leaves in all trees.
    pub fn leaf_count(&self) -> usize {
        self.leaves.len() / self.leaf_code.bytes()
    }

    /// Split `i` (absolute), or a zero split past the end.
    #[inline]
    pub fn split(&self, i: usize) -> CompactSplit {
        let sb = self.split_bytes();
        let raw = i
            .checked_mul(sb)
            .and_then(|s| self.splits.get(s..s.checked_add(sb)?));
        match raw {
            Some(&[h, t0, t1, r0, r1]) => CompactSplit {
                head: h,
                threshold: u16::from_le_bytes([t0, t1]),
                right: u32::from(u16::from_le_bytes([r0, r1])),
            },
            Some(&[h, t0, t1, r0, r1, r2, r3]) => CompactSplit {
                head: h,
                threshold: u16::from_le_bytes([t0, t1]),
                right: u32::from_le_bytes([r0, r1, r2, r3]),
            },
            _ => CompactSplit {
                head: 0,
                threshold: 0,
                right: 0,
            },
        }
    }

    /// The value of leaf `i` (absolute), or 0 past the end.
    #[inline]
    pub fn leaf(&self, i: usize) -> f32 {
        match self.leaf_code {
            LeafCode::F32 => match i
                .checked_mul(4)
                .and_then(|s| self.leaves.get(s..s.checked_add(4)?))
            {
                Some(&[a, b, c, d]) => f32::from_le_bytes([a, b, c, d]),
                _ => 0.0,
            },
            code => match i
                .checked_mul(2)
                .and_then(|s| self.leaves.get(s..s.checked_add(2)?))
            {
                Some(&[a, b]) => code.value(u16::from_le_bytes([a, b])),
                _ => 0.0,
            },
        }
    }

    /// The raw code of leaf `i`: a `u16` code, or an `f32`'s bits.
    pub fn leaf_bits(&self, i: usize) -> u32 {
        let lb = self.leaf_code.bytes();
        match i
            .checked_mul(lb)
            .and_then(|s| self.leaves.get(s..s.checked_add(lb)?))
        {
            Some(&[a, b]) => u32::from(u16::from_le_bytes([a, b])),
            Some(&[a, b, c, d]) => u32::from_le_bytes([a, b, c, d]),
            _ => 0,
        }
    }

    /// The threshold of `code` on input `feature`.
    #[inline]
    pub fn threshold(&self, feature: usize, code: u16) -> f32 {
        grid_threshold(
            self.grid.get(2 * feature),
            self.grid.get(2 * feature + 1),
            code,
        )
    }
}
