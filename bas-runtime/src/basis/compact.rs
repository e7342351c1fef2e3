//! What a tree ensemble in the compact encoding (format version 2) computes: its
//! load-time check and its walk; built with the `trees` feature.

use super::trees::group_depths;
use super::{
    grid_threshold, CompactTrees, LeafCode, COMPACT_FEATURE, COMPACT_LEFT_LEAF, COMPACT_MAX_CODE,
    COMPACT_RIGHT_LEAF, MAX_INPUTS, MAX_TREE_DEPTH,
};
use crate::le::F32s;
use crate::LoadError;

/// A code grid `lo + code * step` whose every code decodes to a finite number.
fn check_grid(lo: f32, step: f32) -> Result<(), LoadError> {
    let top = grid_threshold(lo, step, COMPACT_MAX_CODE);
    if lo.is_finite() && step.is_finite() && step > 0.0 && top.is_finite() {
        Ok(())
    } else {
        Err(LoadError::NonFinite)
    }
}

impl CompactTrees<'_> {
    /// End (exclusive) of tree `t`'s splits.
    fn split_end(&self, t: usize) -> usize {
        if t + 1 < self.roots.len() {
            self.roots.get(t + 1) as usize
        } else {
            self.split_count()
        }
    }

    /// Checks the arrays and every tree; returns the largest sum of tree depths in nodes
    /// (a leaf counts) over `group` consecutive blocks, as [`Trees`] does.
    fn check(&self, blocks: usize, group: usize) -> Result<u32, LoadError> {
        let n = self.inputs();
        if n == 0 || n > MAX_INPUTS || self.trees_per_block == 0 {
            return Err(LoadError::TreeIndex);
        }
        if self.index_bytes != 2 && self.index_bytes != 4 {
            return Err(LoadError::TreeIndex);
        }
        self.leaf_code.check()?;
        if self.grid.len() != 2 * n {
            return Err(LoadError::TreeIndex);
        }
        F32s::new_checked(self.grid.as_bytes())?;
        for i in 0..n {
            check_grid(self.grid.get(2 * i), self.grid.get(2 * i + 1))?;
        }
        let trees = self.roots.len();
        if trees != blocks.saturating_mul(self.trees_per_block()) || trees == 0 {
            return Err(LoadError::TreeIndex);
        }
        if !self.splits.len().is_multiple_of(self.split_bytes()) {
            return Err(LoadError::TreeIndex);
        }
        let splits = self.split_count();
        let leaf_bytes = self.leaf_code.bytes();
        if !self.leaves.len().is_multiple_of(leaf_bytes)
            || Some(self.leaf_count()) != splits.checked_add(trees)
        {
            return Err(LoadError::TreeIndex);
        }
        if self.roots.get(0) != 0 {
            return Err(LoadError::TreeIndex);
        }
        // Roots non-decreasing (a single-leaf tree has no split) and within the splits.
        let mut prev = 0;
        for r in self.roots.iter() {
            if r < prev || r as usize > splits {
                return Err(LoadError::TreeIndex);
            }
            prev = r;
        }
        if self.leaf_code == LeafCode::F32 {
            F32s::new_checked(self.leaves)?;
        }
        group_depths(trees, group * self.trees_per_block(), |t| {
            self.check_tree(self.roots.get(t) as usize, self.split_end(t))
        })
    }

    /// Walks one tree's splits `start..end` in pre-order: each split must be the next
    /// one, each leaf child the next leaf, and all splits and leaves be used. Returns
    /// the tree's depth in nodes.
    fn check_tree(&self, start: usize, end: usize) -> Result<u32, LoadError> {
        let count = end.saturating_sub(start);
        if count == 0 {
            return Ok(1);
        }
        // Right children still to visit: (index, is a leaf, depth).
        let mut pending: heapless::Vec<(u32, bool, u16), MAX_TREE_DEPTH> = heapless::Vec::new();
        let (mut next_split, mut next_leaf) = (0usize, 0usize);
        let mut max_depth: u16 = 1;
        // The split being visited and its depth; `None` after a leaf.
        let mut at: Option<(usize, u16)> = Some((0, 1));
        loop {
            match at {
                Some((s, depth)) => {
                    if s != next_split || s >= count {
                        return Err(LoadError::TreeIndex);
                    }
                    next_split += 1;
                    let split = self.split(start + s);
                    let feature = split.head & COMPACT_FEATURE;
                    let reserved =
                        split.head & !(COMPACT_FEATURE | COMPACT_LEFT_LEAF | COMPACT_RIGHT_LEAF);
                    if reserved != 0 || feature as usize >= self.inputs() {
                        return Err(LoadError::TreeIndex);
                    }
                    if depth as usize >= MAX_TREE_DEPTH {
                        return Err(LoadError::TreeIndex);
                    }
                    pending
                        .push((split.right, split.head & COMPACT_RIGHT_LEAF != 0, depth + 1))
                        .map_err(|_| LoadError::TreeIndex)?;
                    if split.head & COMPACT_LEFT_LEAF != 0 {
                        next_leaf += 1;
                        max_depth = max_depth.max(depth + 1);
                        at = None;
                    } else {
                        at = Some((s + 1, depth + 1));
                    }
                }
                None => match pending.pop() {
                    None => {
                        return if next_split == count && next_leaf == count + 1 {
                            Ok(max_depth as u32)
                        } else {
                            Err(LoadError::TreeIndex)
                        };
                    }
                    Some((right, true, depth)) => {
                        if right as usize != next_leaf || next_leaf > count {
                            return Err(LoadError::TreeIndex);
                        }
                        next_leaf += 1;
                        max_depth = max_depth.max(depth);
                    }
                    Some((right, false, depth)) => at = Some((right as usize, depth)),
                },
            }
        }
    }

    /// The mean leaf value of block `block`'s trees at `z`: leaves summed in `f32` in tree
    /// order, divided by the trees per block, as [`Trees`](super::Trees) does.
    #[inline]
    pub fn value(&self, z: &[f32], block: usize) -> f32 {
        let tpb = self.trees_per_block();
        let mut sum = 0.0f32;
        for t in block * tpb..(block + 1) * tpb {
            sum += self.leaf_value(z, t);
        }
        sum / tpb.max(1) as f32
    }

    /// Adds tree `t`'s leaf value at each row of `k` inputs in `zs` to that row's `out`.
    fn add_leaf_values(&self, zs: &[f32], k: usize, t: usize, out: &mut [f32]) {
        for (o, z) in out.iter_mut().zip(zs.chunks_exact(k)) {
            *o += self.leaf_value(z, t);
        }
    }

    /// The value of the leaf that `z` reaches in tree `t` (0 if the walk does not end).
    #[inline]
    fn leaf_value(&self, z: &[f32], t: usize) -> f32 {
        let base = self.roots.get(t) as usize;
        match self.leaf_of(z, base, self.split_end(t)) {
            Some(leaf) => self.leaf(base + t + leaf),
            None => 0.0,
        }
    }

    /// The index, inside its tree, of the leaf that `z` reaches in the tree whose splits
    /// are `base..end`.
    #[inline]
    fn leaf_of(&self, z: &[f32], base: usize, end: usize) -> Option<usize> {
        if base >= end {
            return Some(0);
        }
        // Split `s` and the leaves before it, both inside the tree.
        let (mut s, mut l) = (0usize, 0usize);
        // Validation guarantees a leaf within MAX_TREE_DEPTH steps; the bound makes
        // termination independent of that guarantee.
        for _ in 0..MAX_TREE_DEPTH {
            let split = self.split(base + s);
            let f = (split.head & COMPACT_FEATURE) as usize;
            let x = z.get(f).copied().unwrap_or(0.0);
            if x < self.threshold(f, split.threshold) {
                if split.head & COMPACT_LEFT_LEAF != 0 {
                    return Some(l);
                }
                s += 1;
            } else {
                let r = split.right as usize;
                if split.head & COMPACT_RIGHT_LEAF != 0 {
                    return Some(r);
                }
                l = l.wrapping_add(r).wrapping_sub(s);
                s = r;
            }
        }
        None
    }
}

impl LeafCode {
    fn check(&self) -> Result<(), LoadError> {
        match *self {
            LeafCode::F32 => Ok(()),
            LeafCode::U16 { offset, scale } => check_grid(offset, scale),
        }
    }
}

super::trees::tree_kind!(CompactTrees);
