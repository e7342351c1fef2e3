//! The policy blob: a versioned, checksummed postcard encoding, read in place.
//!
//! Layout: the postcard encoding of the blob body (which starts with the 4-byte magic `BASP`
//! and the format version), followed by the CRC-32 (ISO-HDLC, as zlib) of all preceding
//! bytes, little-endian. Arrays of numbers are stored as raw little-endian bytes, so
//! [`Policy::new_checked`] borrows them: weights stay in flash.
//!
//! [`Policy::new_checked`] validates every field, so that no accessor and no decision can
//! later panic, read out of bounds or loop: a `Policy` is proof that the blob is sound.

//!
//! The rooms: `format` (the CRC trailer and the postcard reader), `check` (what
//! [`Policy::new_checked`] validates), this module (the [`Policy`] a blob loads as, and
//! what decisions read of it), and, with the `alloc` feature, `writer` (the owned
//! `PolicySpec` and its encoder, the one writer of the format).

use serde::{Deserialize, Serialize};

use crate::action::ActionSpace;
use crate::basis::Basis;
use crate::controller::ControllerKind;
use crate::le::F32s;
use crate::math::MathKernel;
use crate::{MAX_ACTION_VARS, MAX_BLOCKS};

mod check;
mod format;
#[cfg(test)]
mod tests;
#[cfg(any(test, feature = "alloc"))]
mod writer;

pub use format::crc32;
#[cfg(any(test, feature = "alloc"))]
pub use writer::*;

/// The first four bytes of every policy blob.
pub const MAGIC: [u8; 4] = *b"BASP";
/// The newest format version this runtime writes and reads. Version 2 added the compact
/// tree encoding ([`CompactTrees`](crate::basis::CompactTrees)), version 3 BAS with value
/// blocks per search level ([`ControllerKind::BasLevels`]); a blob records the version its
/// basis and controller need ([`Basis::format_version`],
/// [`ControllerKind::format_version`]), so a blob without them is written as version 1,
/// byte for byte as before, and an older runtime reading a newer blob says "unsupported
/// version" rather than "malformed".
pub const FORMAT_VERSION: u16 = 3;
/// The oldest format version this runtime reads.
pub const MIN_FORMAT_VERSION: u16 = 1;

/// The version a blob with `basis` and `controller` records: the newer of the two
/// kinds' first versions, so that every blob an older format could express keeps its
/// bytes.
fn required_version(basis: &Basis<'_>, controller: &ControllerKind<'_>) -> u16 {
    basis.format_version().max(controller.format_version())
}

/// Block counts up to this use a small values array in [`Policy::greedy`].
const SMALL_BLOCKS: usize = 16;

/// Everything a blob holds, in encoding order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(crate) struct Body<'a> {
    pub(crate) magic: [u8; 4],
    pub(crate) version: u16,
    #[serde(borrow)]
    pub(crate) domain: &'a str,
    pub(crate) state_dim: u8,
    pub(crate) discount: f32,
    pub(crate) kernel: MathKernel,
    #[serde(borrow)]
    // heapless 0.9's own serde impls: a length varint then the items, as postcard encodes
    // any sequence, and a list longer than the capacity is a decode error (`Malformed`).
    pub(crate) actions: heapless::Vec<ActionSpace<'a>, MAX_ACTION_VARS>,
    /// `(offset, scale)` per basis input: the basis sees `(x - offset) / scale`.
    #[serde(borrow)]
    pub(crate) normalise: F32s<'a>,
    #[serde(borrow)]
    pub(crate) basis: Basis<'a>,
    #[serde(borrow)]
    pub(crate) controller: ControllerKind<'a>,
    #[serde(borrow)]
    pub(crate) weights: F32s<'a>,
}

/// A validated policy, borrowing its blob.
#[derive(Clone, Debug, PartialEq)]
pub struct Policy<'a> {
    body: Body<'a>,
    inputs: usize,
    blocks: usize,
    tree_depths: u32,
}

impl<'a> Policy<'a> {
    /// The blob's format version (1, or 2 for compact trees).
    pub fn format_version(&self) -> u16 {
        self.body.version
    }

    /// The plant this policy was trained for (`"pendulum"`, ...).
    pub fn domain(&self) -> &'a str {
        self.body.domain
    }

    /// Number of state variables `decide` expects.
    pub fn state_dim(&self) -> usize {
        self.body.state_dim as usize
    }

    /// The discount factor the policy was trained with.
    pub fn discount(&self) -> f32 {
        self.body.discount
    }

    /// The math kernel of the basis functions.
    pub fn kernel(&self) -> MathKernel {
        self.body.kernel
    }

    /// The action variables.
    pub fn actions(&self) -> &[ActionSpace<'a>] {
        self.body.actions.as_slice()
    }

    /// `(offset, scale)` of basis input `i`, `None` past the last input
    /// ([`inputs`](Self::inputs)).
    pub fn normalisation(&self, i: usize) -> Option<(f32, f32)> {
        (i < self.inputs()).then(|| self.norm(i))
    }

    /// `(offset, scale)` of input `i` without the range check, for the decision path,
    /// whose indices are in range by construction (`(0, 0)` past the end).
    #[inline]
    pub(crate) fn norm(&self, i: usize) -> (f32, f32) {
        (
            self.body.normalise.get(2 * i),
            self.body.normalise.get(2 * i + 1),
        )
    }

    /// The approximation architecture.
    pub fn basis(&self) -> &Basis<'a> {
        &self.body.basis
    }

    /// The controller kind and its parameters.
    pub fn controller(&self) -> &ControllerKind<'a> {
        &self.body.controller
    }

    /// All weights, block after block (empty for tree ensembles).
    pub fn weights(&self) -> F32s<'a> {
        self.body.weights
    }

    /// Number of basis inputs: the state, plus the actions for controllers that search
    /// over them.
    pub fn inputs(&self) -> usize {
        self.inputs
    }

    /// Number of value blocks (decision choices).
    pub fn blocks(&self) -> usize {
        self.blocks
    }

    /// Sum over all trees of their depth in nodes (0 for linear bases).
    pub fn tree_depths(&self) -> u32 {
        self.tree_depths
    }

    /// The action a caller should apply when it cannot get a decision (bad state, zero
    /// budget): the centre of every range, where the binary search starts.
    pub fn safe_action(&self) -> crate::Action {
        let mut a = crate::Action::default();
        for s in self.actions() {
            let _ = a.push(s.value_at(s.centre()));
        }
        a
    }

    /// Writes the normalised values of raw inputs `x` (state first, then actions if the
    /// controller uses them) into `z`, for as many inputs as both hold.
    #[inline]
    pub fn normalise(&self, x: &[f32], z: &mut [f32]) {
        self.normalise_from(0, x, z);
    }

    /// Like [`normalise`](Self::normalise) for inputs starting at index `first`.
    #[inline]
    pub fn normalise_from(&self, first: usize, x: &[f32], z: &mut [f32]) {
        for (i, (zi, &xi)) in z.iter_mut().zip(x).enumerate() {
            let (o, s) = self.norm(first + i);
            *zi = (xi - o) / s;
        }
    }

    /// Each block's value at normalised input `z`, written into `out` (`blocks()` of
    /// them at most).
    #[inline]
    pub(crate) fn block_values(&self, z: &[f32], out: &mut [f32]) {
        let n = out.len().min(self.blocks);
        let out = out.get_mut(..n).unwrap_or(&mut []);
        self.body
            .basis
            .values(z, self.body.kernel, self.body.weights, out);
    }

    /// The allowed block with the largest value at `z` (ties go to the lowest index) and
    /// that value. This is the greedy rule the runtime acts by and the trainer improves
    /// policies by.
    #[inline]
    pub(crate) fn greedy(&self, z: &[f32], allowed: u64) -> (usize, f32) {
        // Most policies have few blocks (BAS with one action variable: 2); a small array
        // spares zeroing all MAX_BLOCKS entries on every query.
        // Each array lives in its own (not inlined) frame, so that the large one costs
        // stack only while it is used.
        if self.blocks <= SMALL_BLOCKS {
            self.greedy_in::<SMALL_BLOCKS>(z, allowed)
        } else {
            self.greedy_in::<MAX_BLOCKS>(z, allowed)
        }
    }

    /// Prepares `cache` for the per-decision cache of [`rbf_rows`](Self::rbf_rows): what
    /// all decisions share. `false` unless this policy's decisions go through it
    /// ([`rbf_cached`](Self::rbf_cached)).
    pub(crate) fn rbf_prepare(&self, cache: &mut crate::basis::RbfRows) -> bool {
        match &self.body.basis {
            Basis::Rbf(r) if self.rbf_cached() => r.prepare(self.body.weights, self.blocks, cache),
            _ => {
                // Unprepared, so that `rbf_rows` declines.
                cache.clear();
                false
            }
        }
    }

    /// The per-decision cache of an RBF policy whose basis inputs, all but the last,
    /// are the state (a search over one action variable), with at most two blocks, into
    /// `cache`, which [`rbf_prepare`](Self::rbf_prepare) prepared for this policy;
    /// `false` otherwise. `z` holds the normalised state first.
    #[inline(never)]
    pub(crate) fn rbf_rows(&self, z: &[f32], cache: &mut crate::basis::RbfRows) -> bool {
        match &self.body.basis {
            Basis::Rbf(r) => z
                .get(..self.inputs.wrapping_sub(1))
                .is_some_and(|lead| r.rows(lead, cache)),
            _ => false,
        }
    }

    /// Whether this policy's decisions go through the per-decision RBF cache
    /// ([`rbf_rows`](Self::rbf_rows)): an RBF grid small enough for it, at most two
    /// blocks, only the last input (one action variable) varying between the queries of
    /// a decision, and a controller that queries through it (BAS, exhaustive). The cost
    /// model charges such a query for one input per centre instead of all of them.
    pub(crate) fn rbf_cached(&self) -> bool {
        let searched = matches!(
            self.body.controller,
            ControllerKind::Bas | ControllerKind::Exhaustive { .. } | ControllerKind::BasSequential
        );
        match &self.body.basis {
            Basis::Rbf(r) => {
                searched && self.blocks <= 2 && self.inputs <= self.state_dim() + 1 && r.cacheable()
            }
            _ => false,
        }
    }

    /// The allowed best of blocks `first..first + count` at `z` (`count` at most 16; ties
    /// go to the lowest) as a choice among them (0 for `first`), and its value: a query
    /// of BAS with blocks per level, with the same bits as [`greedy`](Self::greedy) over
    /// those blocks.
    #[inline(never)]
    pub(crate) fn greedy_range(
        &self,
        z: &[f32],
        first: usize,
        count: usize,
        allowed: u64,
    ) -> (usize, f32) {
        let mut values = [0f32; SMALL_BLOCKS];
        let values = values.get_mut(..count.min(SMALL_BLOCKS)).unwrap_or(&mut []);
        self.block_values_from(z, first, values);
        crate::greedy::argmax(values, allowed)
    }

    /// The values of blocks `first..first + out.len()` at normalised input `z`, into
    /// `out`: the same bits as those entries of [`block_values`](Self::block_values).
    #[inline]
    pub(crate) fn block_values_from(&self, z: &[f32], first: usize, out: &mut [f32]) {
        let n = out.len().min(self.blocks.saturating_sub(first));
        let out = out.get_mut(..n).unwrap_or(&mut []);
        self.body
            .basis
            .values_from(z, self.body.kernel, self.body.weights, first, out);
    }

    /// Each tree's leaf value at `z` for block `block` of a tree basis, in tree order, into
    /// `out`; returns how many were written (0 for a linear basis). The block's value is
    /// their mean.
    pub(crate) fn tree_values(&self, z: &[f32], block: usize, out: &mut [f32]) -> usize {
        if block >= self.blocks {
            return 0;
        }
        self.body.basis.tree_values(z, block, out)
    }

    /// Block `block`'s value at each row of `inputs()` values in `zs`, into `out` (one
    /// per row), for a tree basis; `false` for a linear one or a block past the end.
    pub(crate) fn tree_block_rows(&self, zs: &[f32], block: usize, out: &mut [f32]) -> bool {
        block < self.blocks
            && self
                .body
                .basis
                .tree_block_rows(zs, self.inputs(), block, out)
    }

    /// The better of blocks `first` and `first + 1` at `z` (ties go to `first`) and its
    /// value: the sequential search's query, which evaluates those two blocks only, with
    /// the same bits as [`greedy`](Self::greedy) over all blocks restricted to the pair.
    #[inline(never)]
    pub(crate) fn greedy_pair(&self, z: &[f32], first: usize) -> (usize, f32) {
        let mut values = [0f32; 2];
        self.body
            .basis
            .values_from(z, self.body.kernel, self.body.weights, first, &mut values);
        let (b, v) = crate::greedy::argmax(&values, crate::greedy::ANY_BLOCK);
        (first.saturating_add(b), v)
    }

    #[inline(never)]
    fn greedy_in<const N: usize>(&self, z: &[f32], allowed: u64) -> (usize, f32) {
        let mut values = [0f32; N];
        let n = self.blocks.min(N);
        self.greedy_into(z, allowed, values.get_mut(..n).unwrap_or(&mut []))
    }

    /// The body of [`greedy_in`](Self::greedy_in), shared by both array sizes.
    #[inline(never)]
    fn greedy_into(&self, z: &[f32], allowed: u64, values: &mut [f32]) -> (usize, f32) {
        self.block_values(z, values);
        crate::greedy::argmax(values, allowed)
    }
}
