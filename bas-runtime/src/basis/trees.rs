//! What a tree ensemble (section 5.3, 12-byte nodes) computes: its load-time check and
//! its walk; built with the `trees` feature.

use super::{Trees, LEAF, MAX_INPUTS, MAX_TREE_DEPTH, TREE_NODE_BYTES};
use crate::LoadError;

/// Rows walked together by [`Trees::add_leaf_values`].
const LANES: usize = 8;

impl Trees<'_> {
    /// End (exclusive) of the tree starting at `roots[t]`.
    fn tree_end(&self, t: usize) -> usize {
        if t + 1 < self.roots.len() {
            self.roots.get(t + 1) as usize
        } else {
            self.node_count()
        }
    }

    /// Checks the layout and returns the largest sum of tree depths (the number of
    /// nodes the deepest walk of each visits) over the trees of `group` consecutive
    /// blocks: what one query that evaluates such a group walks at most.
    fn check(&self, blocks: usize, group: usize) -> Result<u32, LoadError> {
        let n = self.inputs();
        if n == 0 || n > MAX_INPUTS || self.trees_per_block == 0 {
            return Err(LoadError::TreeIndex);
        }
        if !self.nodes.len().is_multiple_of(TREE_NODE_BYTES) || self.nodes.is_empty() {
            return Err(LoadError::TreeIndex);
        }
        if self.roots.len() != blocks.saturating_mul(self.trees_per_block()) {
            return Err(LoadError::TreeIndex);
        }
        if self.roots.get(0) != 0 {
            return Err(LoadError::TreeIndex);
        }
        // Roots strictly increasing and inside the node array.
        let mut prev = None;
        for r in self.roots.iter() {
            if prev.is_some_and(|p| r <= p) || r as usize >= self.node_count() {
                return Err(LoadError::TreeIndex);
            }
            prev = Some(r);
        }
        group_depths(self.roots.len(), group * self.trees_per_block(), |t| {
            self.check_tree(self.roots.get(t) as usize, self.tree_end(t))
        })
    }

    /// Walks one tree in pre-order, checking that each split's left subtree ends exactly
    /// where its right child starts and that the last leaf is the tree's last node.
    /// Returns the tree's depth in nodes.
    fn check_tree(&self, start: usize, end: usize) -> Result<u32, LoadError> {
        // Right children still to visit, with the depth they sit at.
        let mut pending: heapless::Vec<(u32, u16), MAX_TREE_DEPTH> = heapless::Vec::new();
        let mut pos = start;
        let mut depth: u16 = 1;
        let mut max_depth: u16 = 1;
        loop {
            if pos >= end {
                return Err(LoadError::TreeIndex);
            }
            // Reserved bytes must be zero, so that every bit of a node means something.
            let reserved = pos.saturating_mul(TREE_NODE_BYTES).saturating_add(2);
            if self.nodes.get(reserved..reserved.saturating_add(2)) != Some(&[0, 0]) {
                return Err(LoadError::TreeIndex);
            }
            let node = self.node(pos);
            max_depth = max_depth.max(depth);
            if node.feature == LEAF {
                if node.right != 0 || !node.value.is_finite() {
                    return Err(if node.value.is_finite() {
                        LoadError::TreeIndex
                    } else {
                        LoadError::NonFinite
                    });
                }
                match pending.pop() {
                    None => {
                        return if pos + 1 == end {
                            Ok(max_depth as u32)
                        } else {
                            Err(LoadError::TreeIndex)
                        }
                    }
                    Some((right, d)) => {
                        if right as usize != pos + 1 {
                            return Err(LoadError::TreeIndex);
                        }
                        pos = right as usize;
                        depth = d;
                    }
                }
            } else {
                if node.feature as usize >= self.inputs() {
                    return Err(LoadError::TreeIndex);
                }
                if !node.value.is_finite() {
                    return Err(LoadError::NonFinite);
                }
                let right = node.right as usize;
                if right <= pos + 1 || right >= end {
                    return Err(LoadError::TreeIndex);
                }
                if depth as usize >= MAX_TREE_DEPTH {
                    return Err(LoadError::TreeIndex);
                }
                pending
                    .push((node.right, depth + 1))
                    .map_err(|_| LoadError::TreeIndex)?;
                pos += 1;
                depth += 1;
            }
        }
    }

    /// The mean leaf value of block `block`'s trees at `z`.
    #[inline]
    fn value(&self, z: &[f32], block: usize) -> f32 {
        let tpb = self.trees_per_block();
        let mut sum = 0.0f32;
        for t in block * tpb..(block + 1) * tpb {
            sum += self.leaf_value(z, t);
        }
        sum / tpb.max(1) as f32
    }

    /// Adds tree `t`'s leaf value at each row of `k` inputs in `zs` to that row's `out`:
    /// [`leaf_value`](Self::leaf_value) row by row, walked [`LANES`] rows at a time in
    /// lockstep, so that the independent walks overlap their cache misses.
    fn add_leaf_values(&self, zs: &[f32], k: usize, t: usize, out: &mut [f32]) {
        let root = self.roots.get(t) as usize;
        for (o, rows) in out.chunks_mut(LANES).zip(zs.chunks(LANES * k)) {
            let mut at = [root; LANES];
            let mut leaf = [None; LANES];
            for _ in 0..MAX_TREE_DEPTH {
                let mut walking = false;
                for ((i, v), z) in at.iter_mut().zip(&mut leaf).zip(rows.chunks_exact(k)) {
                    if v.is_some() {
                        continue;
                    }
                    match self.step(z, *i) {
                        Ok(value) => *v = Some(value),
                        Err(next) => {
                            walking = true;
                            *i = next;
                        }
                    }
                }
                if !walking {
                    break;
                }
            }
            for (o, v) in o.iter_mut().zip(leaf) {
                *o += v.unwrap_or(0.0);
            }
        }
    }

    /// The value of the leaf that `z` reaches in tree `t` (0 if the walk does not end).
    #[inline]
    fn leaf_value(&self, z: &[f32], t: usize) -> f32 {
        let mut i = self.roots.get(t) as usize;
        // Validation guarantees a leaf within MAX_TREE_DEPTH steps; the bound makes
        // termination independent of that guarantee.
        for _ in 0..MAX_TREE_DEPTH {
            match self.step(z, i) {
                Ok(value) => return value,
                Err(next) => i = next,
            }
        }
        0.0
    }

    /// One step of a walk at node `i`: the leaf's value, or the child `z` goes to.
    #[inline]
    fn step(&self, z: &[f32], i: usize) -> Result<f32, usize> {
        let node = self.node(i);
        if node.feature == LEAF {
            return Ok(node.value);
        }
        let x = z.get(node.feature as usize).copied().unwrap_or(0.0);
        Err(if x < node.value {
            i + 1
        } else {
            node.right as usize
        })
    }
}

/// Checks trees `0..trees` with `depth` and returns the largest sum of their depths over
/// runs of `per_group` consecutive trees (all of them in one run when `per_group` is 0).
pub(super) fn group_depths(
    trees: usize,
    per_group: usize,
    mut depth: impl FnMut(usize) -> Result<u32, LoadError>,
) -> Result<u32, LoadError> {
    let per_group = if per_group == 0 { trees } else { per_group };
    let (mut worst, mut sum) = (0u32, 0u32);
    for t in 0..trees {
        sum = sum.saturating_add(depth(t)?);
        if (t + 1) % per_group == 0 || t + 1 == trees {
            worst = worst.max(sum);
            sum = 0;
        }
    }
    Ok(worst)
}

/// [`Kind`] for a tree ensemble type (`Trees`, `CompactTrees`) with inherent `check`,
/// `add_leaf_values`, `value`, `leaf_value` and `trees_per_block`, and its roots in `roots`.
macro_rules! tree_kind {
    ($t:ident) => {
        impl $crate::basis::Kind for $t<'_> {
            fn check(&self, blocks: usize, group: usize) -> Result<u32, $crate::LoadError> {
                $t::check(self, blocks, group)
            }

            #[inline]
            fn values(
                &self,
                z: &[f32],
                kernel: $crate::math::MathKernel,
                weights: $crate::le::F32s<'_>,
                out: &mut [f32],
            ) {
                self.values_from(z, kernel, weights, 0, out)
            }

            #[inline]
            fn values_from(
                &self,
                z: &[f32],
                _kernel: $crate::math::MathKernel,
                _weights: $crate::le::F32s<'_>,
                first: usize,
                out: &mut [f32],
            ) {
                for (b, o) in out.iter_mut().enumerate() {
                    *o = self.value(z, first.saturating_add(b));
                }
            }

            fn tree_values(&self, z: &[f32], block: usize, out: &mut [f32]) -> usize {
                $crate::basis::trees::each_tree(
                    self.trees_per_block(),
                    self.roots.len(),
                    block,
                    out,
                    |i| self.leaf_value(z, i),
                )
            }

            fn tree_block_rows(&self, zs: &[f32], k: usize, block: usize, out: &mut [f32]) -> bool {
                // `value`'s sum, in its order, for every row at once.
                let tpb = self.trees_per_block();
                out.iter_mut().for_each(|o| *o = 0.0);
                for t in block * tpb..(block + 1) * tpb {
                    self.add_leaf_values(zs, k.max(1), t, out);
                }
                out.iter_mut().for_each(|o| *o /= tpb.max(1) as f32);
                true
            }
        }
    };
}
pub(super) use tree_kind;

tree_kind!(Trees);

/// Trees `block * tpb..` of `count` in all, each through `leaf`, into `out`; how many
/// were written.
pub(super) fn each_tree(
    tpb: usize,
    count: usize,
    block: usize,
    out: &mut [f32],
    leaf: impl Fn(usize) -> f32,
) -> usize {
    let first = block.saturating_mul(tpb);
    let trees = first..first.saturating_add(tpb).min(count);
    let mut n = 0;
    for (o, tree) in out.iter_mut().zip(trees) {
        *o = leaf(tree);
        n += 1;
    }
    n
}
