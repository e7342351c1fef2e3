//! Extra-Trees regression (Geurts, Ernst & Wehenkel 2006, "Extremely randomized trees"),
//! the function approximator of Fitted Q-Iteration (Ernst, Geurts & Wehenkel 2005).
//!
//! The forest is stored flat, in pre-order, with `f32` thresholds and leaf values, exactly as
//! the runtime evaluates it: a split sends `x` left when `x[feature] < threshold` (both `f32`),
//! and the fitter uses that very comparison on the very same `f32` values, so the runtime
//! reproduces the partition computed during fitting bit for bit.
//!
//! Algorithm, per node with sample set `S` (Geurts 2006, regression):
//! * `|S| < n_min`, or all targets in `S` equal, or every input constant in `S` → leaf holding
//!   the mean target (accumulated in `f64`, rounded once to `f32`);
//! * otherwise draw `K` inputs without replacement among those that are not constant in `S`,
//!   for each draw a cut-point uniformly in `(min_S, max_S)`, score each split by its relative
//!   variance reduction and keep the best; partition `S` and recurse on both halves.
//!
//! Each tree has its own ChaCha8 stream derived from `(seed, tree index)`, so a forest depends
//! only on its inputs and the seed, never on the number of rayon threads.

use std::fmt;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use bas_runtime::basis::{grid_threshold, LeafCode, COMPACT_MAX_CODE};

/// Marker in [`Node::feature`] for a leaf: the runtime's, since nodes export as they are.
pub use bas_runtime::basis::LEAF;
/// Deepest tree built, in nodes: the runtime's limit, so every forest exports.
pub const MAX_DEPTH: usize = bas_runtime::basis::MAX_TREE_DEPTH;

/// Largest supported number of input features (`LEAF` is reserved).
pub const MAX_FEATURES: usize = u16::MAX as usize - 1;

/// Hyper-parameters of [`fit`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExtraTreesParams {
    /// Number of trees `M`.
    pub n_trees: usize,
    /// Number of candidate splits per node `K`; `None` means the number of input features
    /// (Ernst 2005 used `K` = number of inputs). Must be in `1..=d` when given.
    pub k: Option<usize>,
    /// Minimum sample count for splitting a node (`n_min`); must be at least 2.
    pub n_min: usize,
    /// Deepest tree, in nodes (the root is 1): from 1 to [`MAX_DEPTH`], the default.
    pub max_depth: usize,
    /// Most leaves per tree (at least 1), or `None` for no bound. With a bound a tree is
    /// grown best first: the pending node with the largest sum of squared deviations
    /// of its targets from their mean is split next (ties: the earliest made), until
    /// the tree has this many leaves. Without one it is grown depth first, as always.
    pub max_leaves: Option<usize>,
}

impl Default for ExtraTreesParams {
    /// `n_trees = 50`, `k = None` (all inputs), `n_min = 2`: the FQI settings of Ernst 2005.
    fn default() -> Self {
        Self {
            n_trees: 50,
            k: None,
            n_min: 2,
            max_depth: MAX_DEPTH,
            max_leaves: None,
        }
    }
}

/// Where a forest's thresholds and leaves may lie: the compact encoding's grids
/// ([`bas_runtime::basis::CompactTrees`]). Fitting draws every cut-point among the
/// threshold codes of its input's grid (uniformly among the codes that separate the
/// node's samples) and rounds every leaf to its code, so the fitted partition and values
/// are exactly what the runtime holds; nothing is rounded after fitting.
#[derive(Clone, Debug, PartialEq)]
pub struct Coding {
    /// `(lo, step)` per input: code `c` is the threshold
    /// [`grid_threshold(lo, step, c)`](bas_runtime::basis::grid_threshold).
    pub grid: Vec<(f32, f32)>,
    /// How leaves are stored: `f32` (kept exact) or `u16` codes.
    pub leaves: LeafCode,
}

impl Coding {
    /// The grid of each of `d` columns of row-major `x`: from its smallest to its
    /// largest value in [`COMPACT_MAX_CODE`] steps (step 1 for a constant column).
    pub fn grid_of(x: &[f32], d: usize) -> Vec<(f32, f32)> {
        (0..d)
            .map(|f| {
                let (lo, hi) = x
                    .iter()
                    .skip(f)
                    .step_by(d.max(1))
                    .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                        (a.min(v), b.max(v))
                    });
                let step = ((f64::from(hi) - f64::from(lo)) / f64::from(COMPACT_MAX_CODE)) as f32;
                if lo.is_finite() && step.is_finite() && step > 0.0 {
                    (lo, step)
                } else {
                    (if lo.is_finite() { lo } else { 0.0 }, 1.0)
                }
            })
            .collect()
    }

    /// `u16` leaf codes spanning `[lo, hi]` (scale 1 when they are equal).
    pub fn leaf_code_of(lo: f64, hi: f64) -> LeafCode {
        let scale = ((hi - lo) / f64::from(COMPACT_MAX_CODE)) as f32;
        LeafCode::U16 {
            offset: lo as f32,
            scale: if scale.is_finite() && scale > 0.0 {
                scale
            } else {
                1.0
            },
        }
    }

    /// The code of the leaf nearest `mean`, and its value.
    fn leaf(&self, mean: f64) -> (f32, u16) {
        match self.leaves {
            LeafCode::F32 => (mean as f32, 0),
            LeafCode::U16 { offset, scale } => {
                let c = ((mean - f64::from(offset)) / f64::from(scale)).round();
                let code = c.clamp(0.0, f64::from(COMPACT_MAX_CODE)) as u16;
                (self.leaves.value(code), code)
            }
        }
    }

    /// The threshold of `code` on input `f`.
    fn threshold(&self, f: usize, code: u16) -> f32 {
        let (lo, step) = self.grid[f];
        grid_threshold(lo, step, code)
    }

    /// The codes whose thresholds `t` separate `lo` from `hi` (`lo < t <= hi`), or
    /// `None` when the grid has none in between.
    fn separating(&self, f: usize, lo: f32, hi: f32) -> Option<(u16, u16)> {
        // The threshold is non-decreasing in the code: binary searches.
        let first_above = |v: f32| -> u32 {
            let (mut a, mut b) = (0u32, u32::from(COMPACT_MAX_CODE) + 1);
            while a < b {
                let m = (a + b) / 2;
                if self.threshold(f, m as u16) > v {
                    b = m;
                } else {
                    a = m + 1;
                }
            }
            a
        };
        let c_lo = first_above(lo);
        let c_hi = first_above(hi).checked_sub(1)?;
        (c_lo <= c_hi).then_some((c_lo as u16, c_hi as u16))
    }
}

/// One node in pre-order layout. A split node at index i has its left child at i + 1 and its
/// right child at `right` (an absolute index into the forest's node array,
/// i + 1 < right < end of its tree). A leaf has feature == LEAF and `value` is its prediction;
/// a split has `value` = threshold and goes LEFT when `x[feature] < threshold`, else right.
/// For a leaf `right` is 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Node {
    /// Feature index compared by a split, or [`LEAF`].
    pub feature: u16,
    /// Threshold of a split, prediction of a leaf.
    pub value: f32,
    /// Absolute index of a split's right child; 0 for a leaf.
    pub right: u32,
}

impl Node {
    /// Whether this node is a leaf.
    pub fn is_leaf(&self) -> bool {
        self.feature == LEAF
    }
}

/// A fitted forest: all trees' nodes concatenated in tree order.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Forest {
    /// Nodes of all trees, each tree in pre-order, trees in order.
    pub nodes: Vec<Node>,
    /// `roots[t]` = index of tree t's first node; tree t spans `roots[t]..roots[t+1]`
    /// (or `..nodes.len()` for the last tree).
    pub roots: Vec<u32>,
    /// Each node's code (threshold or leaf) when fitted with a [`Coding`], else empty.
    pub codes: Vec<u16>,
}

impl Forest {
    /// Mean over trees of the leaf value reached by `x`, in the runtime's arithmetic
    /// (`bas_runtime`'s `Trees` and `CompactTrees`): the leaves summed in `f32` in tree
    /// order, divided by the number of trees in `f32`. The one walk of a forest, so that
    /// what the trainer evaluates is what firmware computes.
    ///
    /// # Panics
    /// If `x` is shorter than a feature index used by the forest.
    pub fn predict(&self, x: &[f32]) -> f32 {
        let mut sum = 0.0f32;
        for &r in &self.roots {
            sum += self.nodes[self.leaf_index(r, x)].value;
        }
        sum / self.roots.len().max(1) as f32
    }

    /// [`predict`](Self::predict) at `x` with its inputs from `from` on replaced by each
    /// row of `grid` in turn, into `out` (one value per row). Bit for bit the same as
    /// `predict` row by row, at a fraction of the cost: FQI over a grid of actions values
    /// every action at each sample state, and for a fixed state each tree is piecewise
    /// constant in the action. Each tree is walked once over boxes of the grid's axes (a
    /// split on a state input sends the whole box one way, one on a replaced input cuts
    /// it); the cuts of all trees divide the grid into cells on which every tree is
    /// constant, and each cell sums its trees' leaves in tree order, as `predict` does,
    /// so `out` needs one addition per tree and cell rather than per tree and row.
    ///
    /// # Panics
    /// If `x.len() - from` is not the grid's width, `out.len()` is not its number of
    /// rows, or `x` is shorter than a feature index used by the forest.
    pub fn predict_grid(
        &self,
        x: &[f32],
        from: usize,
        grid: &ActionGrid,
        scratch: &mut GridScratch,
        out: &mut [f32],
    ) {
        assert_eq!(out.len(), grid.len(), "out must hold one value per row");
        match self.cells(x, from, grid, scratch) {
            None => self.predict_rows(x, from, grid, out),
            Some(strides) => {
                let (s, width) = (scratch, grid.width);
                for (j, o) in out.iter_mut().enumerate() {
                    let at = &grid.at[j * width..(j + 1) * width];
                    let c: usize = (0..width)
                        .map(|v| {
                            s.cell_of[grid.axis_start[v] + at[v] as usize] as usize * strides[v]
                        })
                        .sum();
                    *o = s.sums[c];
                }
            }
        }
    }

    /// The largest of [`predict_grid`](Self::predict_grid)'s values (`-inf` for no rows),
    /// without writing them out when the grid is a whole product of its axes (every
    /// cell then holds a row).
    ///
    /// # Panics
    /// As `predict_grid`.
    pub fn max_grid(
        &self,
        x: &[f32],
        from: usize,
        grid: &ActionGrid,
        scratch: &mut GridScratch,
    ) -> f32 {
        if grid.product && self.cells(x, from, grid, scratch).is_some() {
            return scratch
                .sums
                .iter()
                .copied()
                .fold(f32::NEG_INFINITY, f32::max);
        }
        let mut out = std::mem::take(&mut scratch.out);
        out.resize(grid.len(), 0.0);
        self.predict_grid(x, from, grid, scratch, &mut out);
        let best = out.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        scratch.out = out;
        best
    }

    /// The work of [`predict_grid`](Self::predict_grid) at `x`: the leaves the trees
    /// reach over the grid, and the cells their cuts make (`None` when they outnumber
    /// the rows and the rows are walked instead). For benchmarks.
    pub fn grid_work(
        &self,
        x: &[f32],
        from: usize,
        grid: &ActionGrid,
        scratch: &mut GridScratch,
    ) -> (usize, Option<usize>) {
        let cells = self
            .cells(x, from, grid, scratch)
            .map(|_| scratch.sums.len());
        (scratch.values.len(), cells)
    }

    /// The forest's mean over the cells that its cuts at `x` make of `grid`, into
    /// `scratch.sums` (and each axis value's cell into `scratch.cell_of`); the cells'
    /// strides, or `None` when the cells outnumber the rows.
    fn cells(
        &self,
        x: &[f32],
        from: usize,
        grid: &ActionGrid,
        s: &mut GridScratch,
    ) -> Option<[usize; MAX_GRID_WIDTH]> {
        let width = grid.width;
        assert_eq!(x.len() - from, width, "the grid replaces x[from..]");
        s.sums.clear();
        if grid.is_empty() {
            return Some([0; MAX_GRID_WIDTH]);
        }
        s.boxes.clear();
        s.values.clear();
        s.ends.clear();
        s.cut.clear();
        s.cut.resize(grid.axis_start[width], false);
        let mut whole = [(0u32, 0u32); MAX_GRID_WIDTH];
        for (v, b) in whole.iter_mut().enumerate().take(width) {
            *b = (0, grid.axis_len(v) as u32);
        }
        for &r in &self.roots {
            self.walk_box(r as usize, x, from, grid, whole, s);
            s.ends.push(s.values.len());
        }
        // Cell of each axis value: how many cuts lie at or below it.
        s.cell_of.clear();
        let mut counts = [0usize; MAX_GRID_WIDTH];
        for (v, count) in counts.iter_mut().enumerate().take(width) {
            let mut c = 0u32;
            for &cut in &s.cut[grid.axis_start[v]..grid.axis_start[v + 1]] {
                c += u32::from(cut);
                s.cell_of.push(c);
            }
            *count = c as usize + 1;
        }
        let mut strides = [0usize; MAX_GRID_WIDTH];
        let mut cells = 1usize;
        for v in (0..width).rev() {
            strides[v] = cells;
            cells = cells.saturating_mul(counts[v]);
        }
        if cells > grid.len() {
            // Cuts that fall between few rows each (rows that are no product grid): the
            // rows themselves are fewer than the cells.
            return None;
        }
        s.sums.resize(cells, 0.0);
        let mut leaf = 0;
        for &end in &s.ends {
            for l in leaf..end {
                let b = &s.boxes[l * width..(l + 1) * width];
                add_box(&mut s.sums, b, &s.cell_of, grid, &strides, s.values[l]);
            }
            leaf = end;
        }
        let n = self.roots.len().max(1) as f32;
        s.sums.iter_mut().for_each(|v| *v /= n);
        Some(strides)
    }

    /// The leaves tree node `i` reaches over the box `bx` of axis-index ranges, appended
    /// to `s` with the cuts they make.
    fn walk_box(
        &self,
        mut i: usize,
        x: &[f32],
        from: usize,
        grid: &ActionGrid,
        mut bx: [(u32, u32); MAX_GRID_WIDTH],
        s: &mut GridScratch,
    ) {
        loop {
            let node = self.nodes[i];
            if node.feature == LEAF {
                s.boxes.extend_from_slice(&bx[..grid.width]);
                s.values.push(node.value);
                return;
            }
            let f = node.feature as usize;
            if f < from {
                i = if x[f] < node.value {
                    i + 1
                } else {
                    node.right as usize
                };
                continue;
            }
            let v = f - from;
            // Axis values below the threshold go left: the first `k` of the sorted axis.
            let k = grid.axis(v).partition_point(|&u| u < node.value) as u32;
            let (lo, hi) = bx[v];
            if k <= lo {
                i = node.right as usize;
            } else if k >= hi {
                i += 1;
            } else {
                s.cut[grid.axis_start[v] + k as usize] = true;
                bx[v] = (lo, k);
                self.walk_box(i + 1, x, from, grid, bx, s);
                bx[v] = (k, hi);
                i = node.right as usize;
            }
        }
    }

    /// `predict` row by row over the grid's rows (the fallback of [`predict_grid`](Self::predict_grid)).
    fn predict_rows(&self, x: &[f32], from: usize, grid: &ActionGrid, out: &mut [f32]) {
        let mut z = x.to_vec();
        for (o, row) in out
            .iter_mut()
            .zip(grid.rows.chunks_exact(grid.width.max(1)))
        {
            z[from..].copy_from_slice(row);
            *o = self.predict(&z);
        }
    }

    /// Number of leaves of tree `t`.
    pub fn leaves(&self, t: usize) -> usize {
        self.nodes[self.tree_range(t)]
            .iter()
            .filter(|n| n.is_leaf())
            .count()
    }

    /// Predictions for `x.len() / d` row-major rows of `d` features, in parallel.
    ///
    /// # Panics
    /// If `d == 0` or `x.len()` is not a multiple of `d`.
    pub fn predict_batch(&self, x: &[f32], d: usize) -> Vec<f32> {
        assert!(
            d > 0 && x.len().is_multiple_of(d),
            "x.len() must be a multiple of d"
        );
        x.par_chunks(d).map(|row| self.predict(row)).collect()
    }

    /// Number of trees.
    pub fn n_trees(&self) -> usize {
        self.roots.len()
    }

    /// Index of the leaf reached by `x` in the tree whose first node is `root`.
    pub fn leaf_index(&self, root: u32, x: &[f32]) -> usize {
        let mut i = root as usize;
        loop {
            let node = self.nodes[i];
            if node.feature == LEAF {
                return i;
            }
            i = if x[node.feature as usize] < node.value {
                i + 1
            } else {
                node.right as usize
            };
        }
    }

    /// Node index range of tree `t`.
    pub fn tree_range(&self, t: usize) -> std::ops::Range<usize> {
        let start = self.roots[t] as usize;
        let end = self
            .roots
            .get(t + 1)
            .map_or(self.nodes.len(), |&r| r as usize);
        start..end
    }
}

/// Most replaced inputs (action variables) a [`ActionGrid`] holds.
pub const MAX_GRID_WIDTH: usize = 8;

/// Rows of replaced inputs that [`Forest::predict_grid`] values a forest at, prepared
/// once: each column's distinct values, sorted, and each row's place among them.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionGrid {
    width: usize,
    rows: Vec<f32>,
    /// Every column's distinct values, sorted, one column after the other.
    axes: Vec<f32>,
    /// Column `v`'s values are `axes[axis_start[v]..axis_start[v + 1]]`.
    axis_start: Vec<usize>,
    /// Row `j`'s index among column `v`'s values at `at[j * width + v]`.
    at: Vec<u32>,
    /// Whether every combination of the axes' values is a row.
    product: bool,
}

impl ActionGrid {
    /// The grid of `rows.len() / width` row-major rows of `width` values.
    ///
    /// # Panics
    /// If `width` exceeds [`MAX_GRID_WIDTH`], `rows.len()` is not a multiple of `width`
    /// (or `width` is 0 with rows), or a value is NaN.
    pub fn new(width: usize, rows: &[f32]) -> Self {
        assert!(
            width <= MAX_GRID_WIDTH,
            "at most {MAX_GRID_WIDTH} replaced inputs"
        );
        assert!(
            if width == 0 {
                rows.is_empty()
            } else {
                rows.len().is_multiple_of(width)
            },
            "rows must hold whole rows of width values"
        );
        assert!(rows.iter().all(|v| !v.is_nan()), "a grid value is NaN");
        let m = rows.len().checked_div(width).unwrap_or(0);
        let (mut axes, mut axis_start, mut at) = (Vec::new(), vec![0], vec![0u32; rows.len()]);
        for v in 0..width {
            let mut col: Vec<f32> = (0..m).map(|j| rows[j * width + v]).collect();
            col.sort_by(f32::total_cmp);
            col.dedup_by(|a, b| a.to_bits() == b.to_bits());
            for j in 0..m {
                let x = rows[j * width + v];
                at[j * width + v] = col.partition_point(|u| u.total_cmp(&x).is_lt()) as u32;
            }
            axes.extend_from_slice(&col);
            axis_start.push(axes.len());
        }
        let combinations = (0..width).try_fold(1usize, |c, v| {
            c.checked_mul(axis_start[v + 1] - axis_start[v])
        });
        let mut seen: Vec<&[u32]> = at.chunks_exact(width.max(1)).collect();
        seen.sort_unstable();
        seen.dedup();
        let product = width > 0 && combinations == Some(seen.len());
        ActionGrid {
            width,
            rows: rows.to_vec(),
            axes,
            axis_start,
            at,
            product,
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.rows.len().checked_div(self.width).unwrap_or(0)
    }

    /// Whether the grid has no rows.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// The rows, row-major.
    pub fn rows(&self) -> &[f32] {
        &self.rows
    }

    fn axis(&self, v: usize) -> &[f32] {
        &self.axes[self.axis_start[v]..self.axis_start[v + 1]]
    }

    fn axis_len(&self, v: usize) -> usize {
        self.axis_start[v + 1] - self.axis_start[v]
    }
}

/// Reusable buffers of [`Forest::predict_grid`]: one per thread.
#[derive(Clone, Debug, Default)]
pub struct GridScratch {
    /// Each reached leaf's box, `width` axis-index ranges after another.
    boxes: Vec<(u32, u32)>,
    values: Vec<f32>,
    /// Where each tree's leaves end in `values`.
    ends: Vec<usize>,
    /// Whether a cut lies below each axis value (indexed as `ActionGrid::axes`).
    cut: Vec<bool>,
    cell_of: Vec<u32>,
    sums: Vec<f32>,
    /// `max_grid`'s values when the grid is no product.
    out: Vec<f32>,
}

/// Adds `value` to every cell of `sums` inside the box `b` (the last axis contiguous).
fn add_box(
    sums: &mut [f32],
    b: &[(u32, u32)],
    cell_of: &[u32],
    grid: &ActionGrid,
    strides: &[usize; MAX_GRID_WIDTH],
    value: f32,
) {
    let w = b.len();
    let (mut lo, mut hi) = ([0usize; MAX_GRID_WIDTH], [0usize; MAX_GRID_WIDTH]);
    for v in 0..w {
        let start = grid.axis_start[v];
        lo[v] = cell_of[start + b[v].0 as usize] as usize;
        hi[v] = cell_of[start + b[v].1 as usize - 1] as usize;
    }
    let last = w - 1;
    let mut idx = lo;
    loop {
        let base: usize = (0..last).map(|v| idx[v] * strides[v]).sum();
        for c in &mut sums[base + lo[last]..=base + hi[last]] {
            *c += value;
        }
        // The next combination of the outer axes, odometer-wise.
        let mut v = last;
        loop {
            if v == 0 {
                return;
            }
            v -= 1;
            if idx[v] < hi[v] {
                idx[v] += 1;
                break;
            }
            idx[v] = lo[v];
        }
    }
}

/// Why [`fit`] refused its input.
#[derive(Clone, Debug, PartialEq)]
pub enum TreesError {
    /// No samples (`y` is empty).
    Empty,
    /// `d` is 0 or above [`MAX_FEATURES`].
    BadFeatureCount {
        /// The feature count given.
        d: usize,
    },
    /// `x.len()` differs from `y.len() * d`.
    ShapeMismatch {
        /// `x.len()`.
        x_len: usize,
        /// `y.len()`.
        n: usize,
        /// Features per row.
        d: usize,
    },
    /// An input is NaN or infinite.
    NonFiniteInput {
        /// Row of the first offending value.
        row: usize,
        /// Its feature.
        feature: usize,
    },
    /// A target is NaN, infinite, or too large to be stored as a finite `f32`.
    NonFiniteTarget {
        /// Row of the first offending target.
        row: usize,
    },
    /// `n_trees == 0`.
    NoTrees,
    /// `max_depth` is 0 or above [`MAX_DEPTH`].
    BadMaxDepth {
        /// The `max_depth` given.
        max_depth: usize,
    },
    /// `max_leaves` is `Some(0)`.
    BadMaxLeaves,
    /// A [`Coding`] does not have one grid per feature.
    BadCoding {
        /// Grids given.
        grids: usize,
        /// Features per row.
        d: usize,
    },
    /// `n_min < 2`.
    NMinTooSmall {
        /// The `n_min` given.
        n_min: usize,
    },
    /// `k` is `Some(0)` or larger than `d`.
    BadK {
        /// The `k` given.
        k: usize,
        /// Features per row.
        d: usize,
    },
    /// The forest could need more nodes than a `u32` index can address.
    TooLarge {
        /// The `n_trees` given.
        n_trees: usize,
        /// Number of samples.
        n: usize,
    },
}

impl fmt::Display for TreesError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Empty => write!(f, "extra-trees: no training samples"),
            Self::BadFeatureCount { d } => write!(
                f,
                "extra-trees: feature count d = {d} must be in 1..={MAX_FEATURES}"
            ),
            Self::ShapeMismatch { x_len, n, d } => write!(
                f,
                "extra-trees: x has {x_len} values but {n} targets x {d} features need {}",
                n.saturating_mul(d)
            ),
            Self::NonFiniteInput { row, feature } => write!(
                f,
                "extra-trees: input at row {row}, feature {feature} is not finite"
            ),
            Self::NonFiniteTarget { row } => write!(
                f,
                "extra-trees: target at row {row} is not finite (or overflows f32)"
            ),
            Self::NoTrees => write!(f, "extra-trees: n_trees must be at least 1"),
            Self::BadMaxDepth { max_depth } => write!(
                f,
                "extra-trees: max_depth = {max_depth} must be in 1..={MAX_DEPTH}"
            ),
            Self::BadMaxLeaves => write!(f, "extra-trees: max_leaves must be at least 1"),
            Self::BadCoding { grids, d } => {
                write!(f, "extra-trees: {grids} threshold grids for {d} features")
            }
            Self::NMinTooSmall { n_min } => {
                write!(f, "extra-trees: n_min = {n_min} must be at least 2")
            }
            Self::BadK { k, d } => write!(f, "extra-trees: k = {k} must be in 1..={d}"),
            Self::TooLarge { n_trees, n } => write!(
                f,
                "extra-trees: {n_trees} trees on {n} samples may exceed u32 node indices"
            ),
        }
    }
}

impl std::error::Error for TreesError {}

/// Fits an Extra-Trees regression forest.
///
/// `x`: row-major, `n = y.len()` rows of `d` features each (`f32`, because the runtime
/// evaluates in `f32` and must take the same branches); `y`: targets.
/// Tree `t` draws from `ChaCha8Rng::seed_from_u64(seed)` on stream `t`; trees are built in
/// parallel on the current rayon pool and the result does not depend on its size.
pub fn fit(
    x: &[f32],
    d: usize,
    y: &[f64],
    params: &ExtraTreesParams,
    seed: u64,
) -> Result<Forest, TreesError> {
    fit_coded(x, d, y, params, None, seed)
}

/// [`fit`] with thresholds and leaves on the grids of `coding` (see [`Coding`]); the
/// forest's [`codes`](Forest::codes) are then set. Without a coding it is [`fit`].
pub fn fit_coded(
    x: &[f32],
    d: usize,
    y: &[f64],
    params: &ExtraTreesParams,
    coding: Option<&Coding>,
    seed: u64,
) -> Result<Forest, TreesError> {
    let n = y.len();
    if n == 0 {
        return Err(TreesError::Empty);
    }
    if d == 0 || d > MAX_FEATURES {
        return Err(TreesError::BadFeatureCount { d });
    }
    if n.checked_mul(d) != Some(x.len()) {
        return Err(TreesError::ShapeMismatch {
            x_len: x.len(),
            n,
            d,
        });
    }
    if params.n_trees == 0 {
        return Err(TreesError::NoTrees);
    }
    if params.max_depth == 0 || params.max_depth > MAX_DEPTH {
        return Err(TreesError::BadMaxDepth {
            max_depth: params.max_depth,
        });
    }
    if params.n_min < 2 {
        return Err(TreesError::NMinTooSmall {
            n_min: params.n_min,
        });
    }
    if params.max_leaves == Some(0) {
        return Err(TreesError::BadMaxLeaves);
    }
    if let Some(c) = coding {
        if c.grid.len() != d {
            return Err(TreesError::BadCoding {
                grids: c.grid.len(),
                d,
            });
        }
    }
    let k = params.k.unwrap_or(d);
    if k == 0 || k > d {
        return Err(TreesError::BadK { k, d });
    }
    // A binary tree with at most n leaves has at most 2n - 1 nodes.
    let max_nodes = (2 * n - 1).checked_mul(params.n_trees);
    if max_nodes.is_none_or(|m| m > u32::MAX as usize) {
        return Err(TreesError::TooLarge {
            n_trees: params.n_trees,
            n,
        });
    }
    if let Some(i) = x.iter().position(|v| !v.is_finite()) {
        return Err(TreesError::NonFiniteInput {
            row: i / d,
            feature: i % d,
        });
    }
    if let Some(row) = y
        .iter()
        .position(|v| !v.is_finite() || v.abs() > f64::from(f32::MAX))
    {
        return Err(TreesError::NonFiniteTarget { row });
    }

    // Column-major copy: every per-node pass reads one contiguous slice.
    let mut cols = vec![0.0f32; n * d];
    for (i, row) in x.chunks_exact(d).enumerate() {
        for (f, &v) in row.iter().enumerate() {
            cols[f * n + i] = v;
        }
    }
    let data = Data {
        cols: &cols,
        y,
        n,
        d,
        k,
        n_min: params.n_min,
        max_depth: params.max_depth,
        max_leaves: params.max_leaves,
        coding,
    };

    let trees: Vec<(Vec<Node>, Vec<u16>)> = (0..params.n_trees)
        .into_par_iter()
        .map(|t| {
            WORKSPACE.with_borrow_mut(|ws| {
                let ws = ws.fit(n, d);
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(t as u64);
                match d {
                    1 => build_tree::<1>(&data, ws, &mut rng),
                    2 => build_tree::<2>(&data, ws, &mut rng),
                    3 => build_tree::<3>(&data, ws, &mut rng),
                    4 => build_tree::<4>(&data, ws, &mut rng),
                    5 => build_tree::<5>(&data, ws, &mut rng),
                    6 => build_tree::<6>(&data, ws, &mut rng),
                    _ => build_tree::<0>(&data, ws, &mut rng),
                }
            })
        })
        .collect();

    let total: usize = trees.iter().map(|t| t.0.len()).sum();
    let mut nodes = Vec::with_capacity(total);
    let mut roots = Vec::with_capacity(trees.len());
    let mut codes = Vec::new();
    for (tree, tree_codes) in trees {
        if coding.is_some() {
            codes.extend(tree_codes);
        }
        let off = nodes.len() as u32;
        roots.push(off);
        nodes.extend(tree.into_iter().map(|mut node| {
            if node.feature != LEAF {
                node.right += off;
            }
            node
        }));
    }
    Ok(Forest {
        nodes,
        roots,
        codes,
    })
}

/// Validated training data shared by all trees.
struct Data<'a> {
    /// Column-major inputs: feature `f` of sample `i` at `f * n + i`.
    cols: &'a [f32],
    y: &'a [f64],
    n: usize,
    d: usize,
    k: usize,
    n_min: usize,
    max_depth: usize,
    max_leaves: Option<usize>,
    coding: Option<&'a Coding>,
}

impl Data<'_> {
    /// A cut-point of feature `f` between `lo < hi` (the node's extremes) and its code:
    /// uniform in `(lo, hi)` without a coding (code 0), else uniform among the grid's
    /// separating codes; `None`, drawing nothing, when the grid has none.
    #[inline]
    fn cut(&self, f: usize, lo: f32, hi: f32, rng: &mut ChaCha8Rng) -> Option<(f32, u16)> {
        match self.coding {
            None => Some((draw_threshold(lo, hi, rng), 0)),
            Some(c) => {
                let (a, b) = c.separating(f, lo, hi)?;
                let u: f64 = rng.random();
                let span = f64::from(b - a) + 1.0;
                let code = a + ((u * span) as u32).min(u32::from(b - a)) as u16;
                Some((c.threshold(f, code), code))
            }
        }
    }

    /// The leaf of targets with this mean, and its code.
    fn leaf(&self, mean: f64) -> (Node, u16) {
        match self.coding {
            None => (leaf_node(mean), 0),
            Some(c) => {
                let (value, code) = c.leaf(mean);
                (
                    Node {
                        feature: LEAF,
                        value,
                        right: 0,
                    },
                    code,
                )
            }
        }
    }
}

/// One copy of the samples: column-major inputs (feature `f` of slot `i` at `f * n + i`) and
/// targets, in the same slot order.
struct Buf {
    cols: Vec<f32>,
    y: Vec<f64>,
}

/// Per-thread scratch reused across trees. The samples are physically permuted so that each
/// node's samples occupy a contiguous range of slots: a node at depth `k` reads its range in
/// `bufs[k % 2]` and scatters its children into the same range of the other buffer, so every
/// per-node pass is a sequential scan.
struct Workspace {
    bufs: [Buf; 2],
    feats: Vec<usize>,
    slots: Vec<u32>,
    stack: Vec<Task>,
}

impl Workspace {
    fn new(n: usize, d: usize) -> Self {
        let buf = || Buf {
            cols: vec![0.0; n * d],
            y: vec![0.0; n],
        };
        Self {
            bufs: [buf(), buf()],
            feats: (0..d).collect(),
            slots: vec![0; n],
            stack: Vec::new(),
        }
    }
}

/// A thread's workspace, kept between fits: FQI fits a forest of the same shape every
/// iteration, and allocating (and the kernel zeroing) two copies of the data per tree
/// cost about a tenth of a distilled bicycle training. Every tree overwrites what it
/// reads (`build_tree` copies the data in; a node reads only slots its parent wrote).
#[derive(Default)]
struct Kept(Option<Workspace>);

impl Kept {
    /// The workspace for `n` samples of `d` features, made anew when the shape changes.
    fn fit(&mut self, n: usize, d: usize) -> &mut Workspace {
        let fits = self
            .0
            .as_ref()
            .is_some_and(|w| w.slots.len() == n && w.feats.len() == d);
        if !fits {
            // Drop the old one first: two of the largest alive at once is what to avoid.
            self.0 = None;
            self.0 = Some(Workspace::new(n, d));
        }
        self.0.get_or_insert_with(|| Workspace::new(n, d))
    }
}

thread_local! {
    static WORKSPACE: std::cell::RefCell<Kept> = std::cell::RefCell::new(Kept::default());
}

/// A pending node: samples `start..end` of buffer `buf`; `parent` is the split whose `right`
/// must point at it, or `NO_PARENT` for the root and for left children (which land at
/// parent + 1).
#[derive(Clone, Copy)]
struct Task {
    start: usize,
    end: usize,
    parent: u32,
    buf: u8,
    /// Depth in nodes (the root is 1).
    depth: usize,
}

const NO_PARENT: u32 = u32::MAX;

/// A leaf predicting `mean` (rounded to `f32`).
fn leaf_node(mean: f64) -> Node {
    Node {
        feature: LEAF,
        value: mean as f32,
        right: 0,
    }
}

/// Nodes with at most this many samples take the fused row-wise path ([`split_small`]):
/// a few short loops instead of several column passes each, whose loop-exit mispredictions
/// and set-up would dominate on tiny ranges.
const SMALL: usize = 48;

/// What to do with a node.
enum Decision {
    Leaf(f64),
    /// Split on `feature` at `threshold`, with `n_left` samples going left.
    Split {
        feature: usize,
        threshold: f32,
        code: u16,
        n_left: usize,
    },
}

/// Builds one tree; `right` indices are relative to the tree's first node. `D` is the number of
/// features when known at compile time (so per-feature loops unroll), or 0 for any `d`.
fn build_tree<const D: usize>(
    data: &Data<'_>,
    ws: &mut Workspace,
    rng: &mut ChaCha8Rng,
) -> (Vec<Node>, Vec<u16>) {
    if let Some(max_leaves) = data.max_leaves {
        return build_tree_capped::<D>(data, ws, rng, max_leaves);
    }
    let Data { n, d, n_min, .. } = *data;
    debug_assert!(D == 0 || D == d);
    let d = if D == 0 { d } else { D };
    ws.bufs[0].cols.copy_from_slice(data.cols);
    ws.bufs[0].y.copy_from_slice(data.y);
    for (i, f) in ws.feats.iter_mut().enumerate() {
        *f = i;
    }
    let mut nodes: Vec<Node> = Vec::with_capacity((2 * n).div_ceil(n_min - 1).min(2 * n - 1));
    let mut codes: Vec<u16> = Vec::new();
    ws.stack.clear();
    ws.stack.push(Task {
        start: 0,
        end: n,
        parent: NO_PARENT,
        buf: 0,
        depth: 1,
    });

    while let Some(Task {
        start,
        end,
        parent,
        buf,
        depth,
    }) = ws.stack.pop()
    {
        let me = nodes.len() as u32;
        if parent != NO_PARENT {
            nodes[parent as usize].right = me;
        }
        let len = end - start;
        let (first, second) = ws.bufs.split_at_mut(1);
        let (src, dst) = if buf == 0 {
            (&first[0], &mut second[0])
        } else {
            (&second[0], &mut first[0])
        };
        let decision = decide::<D>(data, src, &mut ws.feats, start, end, depth, rng);
        let (f, t, n_left) = match decision {
            Decision::Leaf(mean) => {
                let (leaf, code) = data.leaf(mean);
                nodes.push(leaf);
                codes.push(code);
                continue;
            }
            Decision::Split {
                feature,
                threshold,
                code,
                n_left,
            } => {
                codes.push(code);
                (feature, threshold, n_left)
            }
        };
        let mid = start + n_left;
        if D > 0 && len <= SMALL {
            scatter_small::<D>(src, dst, n, d, start, end, mid, f, t);
        } else {
            scatter(src, dst, &mut ws.slots, n, d, start, end, mid, f, t);
        }
        nodes.push(Node {
            feature: f as u16,
            value: t,
            right: 0,
        });
        ws.stack.push(Task {
            start: mid,
            end,
            parent: me,
            buf: 1 - buf,
            depth: depth + 1,
        });
        ws.stack.push(Task {
            start,
            end: mid,
            parent: NO_PARENT,
            buf: 1 - buf,
            depth: depth + 1,
        });
    }
    (nodes, codes)
}

/// What to do with the node of samples `start..end` of `src` at `depth`.
fn decide<const D: usize>(
    data: &Data<'_>,
    src: &Buf,
    feats: &mut [usize],
    start: usize,
    end: usize,
    depth: usize,
    rng: &mut ChaCha8Rng,
) -> Decision {
    let len = end - start;
    if len == 1 {
        Decision::Leaf(src.y[start])
    } else if depth >= data.max_depth {
        // The runtime bounds every walk (and its validation memory) by this depth.
        Decision::Leaf(src.y[start..end].iter().sum::<f64>() / len as f64)
    } else if D > 0 && len <= SMALL {
        split_small::<D>(data, src, feats, start, end, rng)
    } else {
        split_large(data, src, feats, start, end, rng)
    }
}

/// Sum of squared deviations of `ys` from their mean: how much a split of them could
/// gain, the priority of best-first growth.
fn squared_error(ys: &[f64]) -> f64 {
    let mean = ys.iter().sum::<f64>() / ys.len().max(1) as f64;
    ys.iter().map(|y| (y - mean) * (y - mean)).sum()
}

/// [`build_tree`] with at most `max_leaves` leaves, grown best first (see
/// [`ExtraTreesParams::max_leaves`]), then laid out in pre-order.
fn build_tree_capped<const D: usize>(
    data: &Data<'_>,
    ws: &mut Workspace,
    rng: &mut ChaCha8Rng,
    max_leaves: usize,
) -> (Vec<Node>, Vec<u16>) {
    use std::cmp::{Ordering, Reverse};
    use std::collections::BinaryHeap;
    let Data { n, d, .. } = *data;
    let d = if D == 0 { d } else { D };
    ws.bufs[0].cols.copy_from_slice(data.cols);
    ws.bufs[0].y.copy_from_slice(data.y);
    for (i, f) in ws.feats.iter_mut().enumerate() {
        *f = i;
    }
    /// A pending node's priority: its squared error, then the earliest made.
    #[derive(PartialEq)]
    struct Key(f64, Reverse<usize>);
    impl Eq for Key {}
    impl PartialOrd for Key {
        fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
            Some(self.cmp(other))
        }
    }
    impl Ord for Key {
        fn cmp(&self, other: &Self) -> Ordering {
            self.0.total_cmp(&other.0).then(self.1.cmp(&other.1))
        }
    }
    // Nodes in the order they are made: the node, its code, its children.
    type Made = (Node, u16, Option<(usize, usize)>);
    let mut made: Vec<Made> = Vec::new();
    let mut tasks: Vec<Task> = Vec::new();
    let mut heap = BinaryHeap::new();
    let root = Task {
        start: 0,
        end: n,
        parent: NO_PARENT,
        buf: 0,
        depth: 1,
    };
    made.push((leaf_node(0.0), 0, None));
    tasks.push(root);
    heap.push(Key(squared_error(data.y), Reverse(0)));
    let mut leaves = 1usize;
    while let Some(Key(_, Reverse(id))) = heap.pop() {
        let Task {
            start,
            end,
            buf,
            depth,
            ..
        } = tasks[id];
        let len = end - start;
        let (first, second) = ws.bufs.split_at_mut(1);
        let (src, dst) = if buf == 0 {
            (&first[0], &mut second[0])
        } else {
            (&second[0], &mut first[0])
        };
        let decision = if leaves >= max_leaves {
            Decision::Leaf(src.y[start..end].iter().sum::<f64>() / len as f64)
        } else {
            decide::<D>(data, src, &mut ws.feats, start, end, depth, rng)
        };
        match decision {
            Decision::Leaf(mean) => {
                let (leaf, code) = data.leaf(mean);
                made[id] = (leaf, code, None);
            }
            Decision::Split {
                feature,
                threshold,
                code,
                n_left,
            } => {
                let mid = start + n_left;
                if D > 0 && len <= SMALL {
                    scatter_small::<D>(src, dst, n, d, start, end, mid, feature, threshold);
                } else {
                    scatter(
                        src,
                        dst,
                        &mut ws.slots,
                        n,
                        d,
                        start,
                        end,
                        mid,
                        feature,
                        threshold,
                    );
                }
                leaves += 1;
                let kids = (made.len(), made.len() + 1);
                for (a, b) in [(start, mid), (mid, end)] {
                    heap.push(Key(squared_error(&dst.y[a..b]), Reverse(made.len())));
                    made.push((leaf_node(0.0), 0, None));
                    tasks.push(Task {
                        start: a,
                        end: b,
                        parent: NO_PARENT,
                        buf: 1 - buf,
                        depth: depth + 1,
                    });
                }
                made[id] = (
                    Node {
                        feature: feature as u16,
                        value: threshold,
                        right: 0,
                    },
                    code,
                    Some(kids),
                );
            }
        }
    }
    // Pre-order: a node, its left subtree, its right subtree.
    let mut nodes: Vec<Node> = Vec::with_capacity(made.len());
    let mut codes: Vec<u16> = Vec::with_capacity(made.len());
    let mut stack = vec![(0usize, NO_PARENT)];
    while let Some((id, parent)) = stack.pop() {
        let me = nodes.len() as u32;
        if parent != NO_PARENT {
            nodes[parent as usize].right = me;
        }
        let (node, code, kids) = made[id];
        nodes.push(node);
        codes.push(code);
        if let Some((l, r)) = kids {
            stack.push((r, me));
            stack.push((l, NO_PARENT));
        }
    }
    (nodes, codes)
}

/// Feature of the `j`-th candidate draw: in order when all features are candidates, else a
/// lazy Fisher-Yates shuffle of `feats` (uniform `K`-subset, without replacement).
#[inline(always)]
fn draw_feature(feats: &mut [usize], j: usize, k: usize, rng: &mut ChaCha8Rng) -> usize {
    let d = feats.len();
    if k == d {
        j
    } else {
        let r = rng.random_range(j..d);
        feats.swap(j, r);
        feats[j]
    }
}

/// Split score: the between-group sum of squares times `len`,
/// `(len * sum_left - n_left * sum)^2 / (n_left * n_right)`, as (numerator, denominator).
/// Divided by `len^2` times the node's total sum of squares it would be the relative variance
/// reduction, a factor common to all candidates of a node. Scores are compared by
/// cross-multiplication, without a division per candidate.
#[inline(always)]
fn score(len: usize, sum: f64, n_left: usize, sum_left: f64) -> (f64, f64) {
    let c = len as f64 * sum_left - n_left as f64 * sum;
    (c * c, n_left as f64 * (len - n_left) as f64)
}

/// Node decision for a large range: vectorised column passes, candidates drawn lazily.
fn split_large(
    data: &Data<'_>,
    src: &Buf,
    feats: &mut [usize],
    start: usize,
    end: usize,
    rng: &mut ChaCha8Rng,
) -> Decision {
    let Data { n, d, k, n_min, .. } = *data;
    let len = end - start;
    let ys = &src.y[start..end];
    let (sum, y_min, y_max) = sum_min_max_f64(ys);
    if len < n_min || y_min == y_max {
        return Decision::Leaf(sum / len as f64);
    }
    let mut best: Option<(f64, f64, usize, f32, u16, usize)> = None;
    let mut found = 0;
    for j in 0..d {
        if found == k {
            break;
        }
        let f = draw_feature(feats, j, k, rng);
        let col = &src.cols[f * n + start..f * n + end];
        let (lo, hi) = min_max_f32(col);
        if hi <= lo {
            continue;
        }
        let Some((t, code)) = data.cut(f, lo, hi, rng) else {
            continue;
        };
        found += 1;
        let (n_left, sum_left) = left_stats(col, ys, t);
        debug_assert!(n_left > 0 && n_left < len);
        let (num, den) = score(len, sum, n_left, sum_left);
        if best.is_none_or(|(bn, bd, ..)| num * bd > bn * den) {
            best = Some((num, den, f, t, code, n_left));
        }
    }
    match best {
        None => Decision::Leaf(sum / len as f64),
        Some((_, _, feature, threshold, code, n_left)) => Decision::Split {
            feature,
            threshold,
            code,
            n_left,
        },
    }
}

/// Node decision for a small range (2..=SMALL samples) when `D` (> 0) features are known at
/// compile time: one fused pass for the statistics of all features (accumulators in
/// registers), then one short vectorised pass per candidate.
fn split_small<const D: usize>(
    data: &Data<'_>,
    src: &Buf,
    feats: &mut [usize],
    start: usize,
    end: usize,
    rng: &mut ChaCha8Rng,
) -> Decision {
    let Data { n, k, n_min, .. } = *data;
    let len = end - start;
    let ys = &src.y[start..end];
    let all: [&[f32]; D] = std::array::from_fn(|g| &src.cols[g * n + start..g * n + end]);
    let mut lo: [f32; D] = std::array::from_fn(|g| all[g][0]);
    let mut hi = lo;
    let (mut sum, mut y_min, mut y_max) = (0.0f64, ys[0], ys[0]);
    for (i, &y) in ys.iter().enumerate() {
        sum += y;
        y_min = y_min.min(y);
        y_max = y_max.max(y);
        for g in 0..D {
            let v = all[g][i];
            lo[g] = lo[g].min(v);
            hi[g] = hi[g].max(v);
        }
    }
    if len < n_min || y_min == y_max {
        return Decision::Leaf(sum / len as f64);
    }
    // Unused candidate slots keep threshold -inf: nothing goes left, and they are skipped.
    let mut cand_f = [0usize; D];
    let mut cand_t = [f32::NEG_INFINITY; D];
    let mut cand_c = [0u16; D];
    let mut found = 0;
    for j in 0..D {
        if found == k {
            break;
        }
        let f = draw_feature(feats, j, k, rng);
        if hi[f] <= lo[f] {
            continue;
        }
        let Some((t, code)) = data.cut(f, lo[f], hi[f], rng) else {
            continue;
        };
        if len == 2 {
            // Every split of two samples is the same one-versus-one partition, so all
            // candidates tie: the first one wins, as it would with exact scores.
            return Decision::Split {
                feature: f,
                threshold: t,
                code,
                n_left: 1,
            };
        }
        cand_f[found] = f;
        cand_t[found] = t;
        cand_c[found] = code;
        found += 1;
    }
    if found == 0 {
        return Decision::Leaf(sum / len as f64);
    }
    let mut cnt = [0usize; D];
    let mut sums = [0.0f64; D];
    for c in 0..found {
        let col = &src.cols[cand_f[c] * n + start..cand_f[c] * n + end];
        (cnt[c], sums[c]) = left_stats(col, ys, cand_t[c]);
    }
    let mut best = 0;
    let (mut bn, mut bd) = score(len, sum, cnt[0], sums[0]);
    for c in 1..found {
        let (num, den) = score(len, sum, cnt[c], sums[c]);
        if num * bd > bn * den {
            (best, bn, bd) = (c, num, den);
        }
    }
    debug_assert!(cnt[best] > 0 && cnt[best] < len);
    Decision::Split {
        feature: cand_f[best],
        threshold: cand_t[best],
        code: cand_c[best],
        n_left: cnt[best],
    }
}

/// Smallest `f32` strictly greater than finite `v`.
fn next_up(v: f32) -> f32 {
    if v == 0.0 {
        f32::from_bits(1)
    } else if v > 0.0 {
        f32::from_bits(v.to_bits() + 1)
    } else {
        f32::from_bits(v.to_bits() - 1)
    }
}

/// Uniform cut-point in `(lo, hi)`, rounded to an `f32` `t` with `lo < t <= hi`, so that
/// `x < t` puts the minimum left and the maximum right: both children are non-empty.
fn draw_threshold(lo: f32, hi: f32, rng: &mut ChaCha8Rng) -> f32 {
    let u: f64 = rng.random();
    let (lo64, hi64) = (f64::from(lo), f64::from(hi));
    let t = (lo64 + u * (hi64 - lo64)) as f32;
    if t <= lo {
        next_up(lo)
    } else if t > hi {
        hi
    } else {
        t
    }
}

const LANES: usize = 8;

// `f32::min`/`max` vectorise well (minps + a NaN fix-up); the `if a < b` form does not.
fn min_max_f32(v: &[f32]) -> (f32, f32) {
    let mut lo = [v[0]; LANES];
    let mut hi = [v[0]; LANES];
    let chunks = v.chunks_exact(LANES);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..LANES {
            lo[l] = lo[l].min(c[l]);
            hi[l] = hi[l].max(c[l]);
        }
    }
    let mn = rest.iter().chain(&lo).fold(lo[0], |a, &b| a.min(b));
    let mx = rest.iter().chain(&hi).fold(hi[0], |a, &b| a.max(b));
    (mn, mx)
}

fn sum_min_max_f64(v: &[f64]) -> (f64, f64, f64) {
    const L: usize = 4;
    let mut s = [0.0f64; L];
    let mut lo = [v[0]; L];
    let mut hi = [v[0]; L];
    let chunks = v.chunks_exact(L);
    let rest = chunks.remainder();
    for c in chunks {
        for l in 0..L {
            s[l] += c[l];
            lo[l] = lo[l].min(c[l]);
            hi[l] = hi[l].max(c[l]);
        }
    }
    let sum = rest
        .iter()
        .fold((s[0] + s[1]) + (s[2] + s[3]), |a, &b| a + b);
    let mn = rest.iter().chain(&lo).fold(lo[0], |a, &b| a.min(b));
    let mx = rest.iter().chain(&hi).fold(hi[0], |a, &b| a.max(b));
    (sum, mn, mx)
}

/// [`scatter`] for small ranges: one pass moving whole samples, no slot array.
#[allow(clippy::too_many_arguments)]
fn scatter_small<const D: usize>(
    src: &Buf,
    dst: &mut Buf,
    n: usize,
    d: usize,
    start: usize,
    end: usize,
    mid: usize,
    f: usize,
    t: f32,
) {
    let d = if D == 0 { d } else { D };
    let (mut l, mut r) = (start, mid);
    for i in start..end {
        let m = src.cols[f * n + i] < t;
        let to = if m { l } else { r };
        l += usize::from(m);
        r += usize::from(!m);
        dst.y[to] = src.y[i];
        for g in 0..d {
            dst.cols[g * n + to] = src.cols[g * n + i];
        }
    }
    debug_assert!(l == mid && r == end);
}

/// All-ones when `m`, else zero.
#[inline(always)]
fn mask(m: bool) -> u64 {
    0u64.wrapping_sub(u64::from(m))
}

/// Count and target sum of the samples with `x < t`, four lanes at a time so that the masked
/// sums vectorise: a scalar select here compiles to an unpredictable branch. The last partial
/// group is padded with samples that go right (x = +inf) and add nothing (y = 0).
fn left_stats(col: &[f32], ys: &[f64], t: f32) -> (usize, f64) {
    const L: usize = 4;
    #[inline(always)]
    fn lanes(xs: &[f32], ys: &[f64], t: f32, cnt: &mut [usize; L], s: &mut [f64; L]) {
        for l in 0..L {
            let m = xs[l] < t;
            cnt[l] += usize::from(m);
            s[l] += f64::from_bits(ys[l].to_bits() & mask(m));
        }
    }
    let mut cnt = [0usize; L];
    let mut s = [0.0f64; L];
    let xc = col.chunks_exact(L);
    let yc = ys.chunks_exact(L);
    let (xr, yr) = (xc.remainder(), yc.remainder());
    for (xs, ys) in xc.zip(yc) {
        lanes(xs, ys, t, &mut cnt, &mut s);
    }
    if !xr.is_empty() {
        let mut xs = [f32::INFINITY; L];
        let mut yt = [0.0f64; L];
        xs[..xr.len()].copy_from_slice(xr);
        yt[..yr.len()].copy_from_slice(yr);
        lanes(&xs, &yt, t, &mut cnt, &mut s);
    }
    (cnt.iter().sum(), (s[0] + s[1]) + (s[2] + s[3]))
}

/// Copies samples `start..end` (all columns and targets together) from `src` to the same
/// range of `dst`, those with `src.cols[f][i] < t` to `start..mid` and the others to
/// `mid..end`, keeping their order. `mid - start` must be the number of samples going left.
/// `slots` is scratch of at least `end - start` entries.
#[allow(clippy::too_many_arguments)]
fn scatter(
    src: &Buf,
    dst: &mut Buf,
    slots: &mut [u32],
    n: usize,
    d: usize,
    start: usize,
    end: usize,
    mid: usize,
    f: usize,
    t: f32,
) {
    let len = end - start;
    let slots = &mut slots[..len];
    let key = &src.cols[f * n + start..f * n + end];
    // Destination of each sample, relative to `start`, chosen without branches.
    let (mut l, mut r) = (0u32, (mid - start) as u32);
    for (slot, &x) in slots.iter_mut().zip(key) {
        let m = x < t;
        *slot = if m { l } else { r };
        l += u32::from(m);
        r += u32::from(!m);
    }
    debug_assert!(l as usize == mid - start && r as usize == len);
    let move_range = |from: &[f64], to: &mut [f64]| {
        for (&v, &s) in from.iter().zip(slots.iter()) {
            to[s as usize] = v;
        }
    };
    move_range(&src.y[start..end], &mut dst.y[start..end]);
    for g in 0..d {
        let from = &src.cols[g * n + start..g * n + end];
        let to = &mut dst.cols[g * n + start..g * n + end];
        for (&v, &s) in from.iter().zip(slots.iter()) {
            to[s as usize] = v;
        }
    }
}

#[cfg(test)]
mod test {
    use super::*;
    use proptest::prelude::*;
    use rand::Rng;

    fn random_data(n: usize, d: usize, seed: u64) -> Vec<f32> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n * d).map(|_| rng.random_range(-1.0f32..1.0)).collect()
    }

    /// Checks the pre-order layout of every tree.
    fn check_layout(forest: &Forest, d: usize) {
        assert!(!forest.roots.is_empty());
        assert_eq!(forest.roots[0], 0);
        assert!(forest.roots.windows(2).all(|w| w[0] < w[1]));
        for t in 0..forest.n_trees() {
            let range = forest.tree_range(t);
            assert!(!range.is_empty());
            // Walk the tree from its root: each node must be visited exactly once, and the
            // subtree rooted at i must span exactly i..end_of_subtree (pre-order).
            fn walk(forest: &Forest, i: usize, end: usize, d: usize) -> usize {
                assert!(i < end, "node index {i} out of tree (end {end})");
                let node = forest.nodes[i];
                if node.is_leaf() {
                    assert!(node.value.is_finite());
                    return i + 1;
                }
                assert!((node.feature as usize) < d);
                assert!(node.value.is_finite());
                let r = node.right as usize;
                assert!(i + 1 < r && r < end, "split {i}: right {r}, end {end}");
                let after_left = walk(forest, i + 1, end, d);
                assert_eq!(after_left, r, "left subtree of {i} must end at right child");
                walk(forest, r, end, d)
            }
            assert_eq!(walk(forest, range.start, range.end, d), range.end);
        }
    }

    fn params(n_trees: usize, n_min: usize) -> ExtraTreesParams {
        ExtraTreesParams {
            n_trees,
            k: None,
            n_min,
            max_depth: MAX_DEPTH,
            max_leaves: None,
        }
    }

    #[test]
    fn default_params() {
        let p = ExtraTreesParams::default();
        assert_eq!((p.n_trees, p.k, p.n_min), (50, None, 2));
    }

    #[test]
    fn step_function_is_fit_exactly() {
        let n = 300;
        let d = 2;
        let x = random_data(n, d, 1);
        let y: Vec<f64> = x
            .chunks(d)
            .map(|r| if r[1] < 0.25 { -3.0 } else { 5.0 })
            .collect();
        let forest = fit(&x, d, &y, &params(10, 2), 7).unwrap();
        check_layout(&forest, d);
        for (row, &target) in x.chunks(d).zip(&y) {
            every_tree_gives(&forest, row, target);
        }
    }

    #[test]
    fn layout_invariants_with_k_and_n_min() {
        let n = 500;
        let d = 4;
        let x = random_data(n, d, 2);
        let y: Vec<f64> = x.chunks(d).map(|r| f64::from(r[0] * r[3])).collect();
        for (k, n_min) in [(None, 2), (Some(1), 2), (Some(2), 5), (Some(4), 50)] {
            let p = ExtraTreesParams {
                n_trees: 5,
                k,
                n_min,
                max_depth: MAX_DEPTH,
                max_leaves: None,
            };
            let forest = fit(&x, d, &y, &p, 3).unwrap();
            check_layout(&forest, d);
            assert_eq!(forest.n_trees(), 5);
        }
    }

    /// `predict_grid` and `max_grid` give `predict`'s bits at every row of `rows` (width
    /// `d - from`) from each of `states` (rows of `d`).
    fn grid_is_predict(forest: &Forest, d: usize, from: usize, rows: &[f32], states: &[f32]) {
        let grid = ActionGrid::new(d - from, rows);
        let mut out = vec![f32::NAN; grid.len()];
        let mut scratch = GridScratch::default();
        for z in states.chunks(d) {
            forest.predict_grid(z, from, &grid, &mut scratch, &mut out);
            let mut best = f32::NEG_INFINITY;
            for (j, row) in rows.chunks(d - from).enumerate() {
                let mut whole = z.to_vec();
                whole[from..].copy_from_slice(row);
                assert_eq!(
                    out[j].to_bits(),
                    forest.predict(&whole).to_bits(),
                    "row {j}"
                );
                best = best.max(out[j]);
            }
            let max = forest.max_grid(z, from, &grid, &mut scratch);
            assert_eq!(max.to_bits(), best.to_bits());
        }
    }

    #[test]
    fn predict_grid_is_predict_row_by_row() {
        // Inputs 2 and 3 are the replaced ones; the target depends on them and on the
        // others, so the trees split on both kinds. Rows at random (no product grid: the
        // rows are walked) and on the fitted thresholds, where `<` decides.
        let (n, d) = (600, 4);
        let x = random_data(n, d, 21);
        let y: Vec<f64> = x
            .chunks(d)
            .map(|r| f64::from(r[0] + r[1] * r[2] - (r[3] * 3.0).sin()))
            .collect();
        let forest = fit(&x, d, &y, &params(7, 2), 5).unwrap();
        let mut rows = random_data(65, 2, 22);
        for node in forest
            .nodes
            .iter()
            .filter(|n| n.feature >= 2 && !n.is_leaf())
        {
            rows.extend([node.value, node.value]);
        }
        grid_is_predict(&forest, d, 2, &rows, &x[..40 * d]);
        // No rows, and every input replaced.
        let mut scratch = GridScratch::default();
        forest.predict_grid(&x[..d], 2, &ActionGrid::new(2, &[]), &mut scratch, &mut []);
        grid_is_predict(&forest, d, 0, &x[d..2 * d], &x[..d]);
    }

    #[test]
    fn predict_grid_on_a_product_grid_is_predict_row_by_row() {
        // A product grid over the two replaced inputs, with axis values on the fitted
        // thresholds and its rows in a scrambled order: the cells, not the rows, are
        // summed; the same grid less a row is no product, and `max_grid` takes the rows.
        let (n, d) = (2000, 4);
        let x = random_data(n, d, 31);
        let y: Vec<f64> = x
            .chunks(d)
            .map(|r| f64::from(r[0] * r[2] + (4.0 * r[3]).sin() * r[1] + r[2] * r[3]))
            .collect();
        let forest = fit(&x, d, &y, &params(9, 2), 6).unwrap();
        let mut axis: Vec<Vec<f32>> = (0..2)
            .map(|v| {
                (0..12)
                    .map(|i| -1.0 + i as f32 / 5.5 + 0.01 * v as f32)
                    .collect()
            })
            .collect();
        for node in forest
            .nodes
            .iter()
            .filter(|n| !n.is_leaf() && n.feature >= 2)
        {
            if axis[node.feature as usize - 2].len() < 20 {
                axis[node.feature as usize - 2].push(node.value);
            }
        }
        let mut rows = Vec::new();
        for (i, &a) in axis[0].iter().enumerate() {
            for j in 0..axis[1].len() {
                let j = if i % 2 == 1 { axis[1].len() - 1 - j } else { j };
                rows.extend([a, axis[1][j]]);
            }
        }
        assert!(ActionGrid::new(2, &rows).product && !ActionGrid::new(2, &rows[2..]).product);
        let mut scratch = GridScratch::default();
        let (_, cells) = forest.grid_work(&x[..d], 2, &ActionGrid::new(2, &rows), &mut scratch);
        assert!(cells.is_some_and(|c| c < rows.len() / 2), "{cells:?}");
        grid_is_predict(&forest, d, 2, &rows, &x[..60 * d]);
        grid_is_predict(&forest, d, 2, &rows[2..], &x[..60 * d]);
        // One replaced input, as the car's and the swing-up's grids.
        let x3: Vec<f32> = x.chunks(d).flat_map(|r| r[..3].to_vec()).collect();
        let forest = fit(&x3, 3, &y, &params(9, 2), 7).unwrap();
        let mut rows: Vec<f32> = (0..40).map(|i| 1.0 - i as f32 / 20.0).collect();
        rows.extend(
            forest
                .nodes
                .iter()
                .filter(|n| !n.is_leaf() && n.feature == 2)
                .map(|n| n.value)
                .take(30),
        );
        grid_is_predict(&forest, 3, 2, &rows, &x3[..60 * 3]);
    }

    /// Every tree of `forest` leads `row` to a leaf of value `t` (the mean over trees
    /// may then round by an ulp in f32).
    fn every_tree_gives(forest: &Forest, row: &[f32], t: f64) {
        for &r in &forest.roots {
            assert_eq!(forest.nodes[forest.leaf_index(r, row)].value, t as f32);
        }
    }

    #[test]
    fn many_features_use_the_generic_path() {
        // d > 6 is built without compile-time feature count (no small-node fast path).
        let (n, d) = (400, 9);
        let x = random_data(n, d, 12);
        let y: Vec<f64> = (0..n).map(|i| (i as f64 * 0.7).sin()).collect();
        for k in [None, Some(3)] {
            let p = ExtraTreesParams {
                n_trees: 3,
                k,
                n_min: 2,
                max_depth: MAX_DEPTH,
                max_leaves: None,
            };
            let forest = fit(&x, d, &y, &p, 4).unwrap();
            check_layout(&forest, d);
            check_partition_reproduced(&forest, &x, d, &y);
            for (row, &t) in x.chunks(d).zip(&y) {
                every_tree_gives(&forest, row, t);
            }
        }
    }

    #[test]
    fn constant_inputs_and_targets_give_leaves() {
        // All inputs constant: each tree is a single leaf with the mean.
        let x = vec![1.0f32; 10 * 3];
        let y: Vec<f64> = (0..10).map(f64::from).collect();
        let forest = fit(&x, 3, &y, &params(3, 2), 0).unwrap();
        assert_eq!(forest.nodes.len(), 3);
        assert!(forest.nodes.iter().all(|n| n.is_leaf() && n.value == 4.5));
        // Constant targets.
        let x = random_data(10, 2, 4);
        let forest = fit(&x, 2, &[2.5; 10], &params(2, 2), 0).unwrap();
        assert_eq!(forest.nodes.len(), 2);
        assert_eq!(forest.predict(&[0.0, 0.0]), 2.5);
        // Only feature 1 varies: every split uses it.
        let x: Vec<f32> = (0..40).flat_map(|i| [3.0, i as f32, -1.0]).collect();
        let y: Vec<f64> = (0..40).map(|i| f64::from(i * i)).collect();
        for k in [Some(1), Some(2), None] {
            let p = ExtraTreesParams {
                n_trees: 4,
                k,
                n_min: 2,
                max_depth: MAX_DEPTH,
                max_leaves: None,
            };
            let forest = fit(&x, 3, &y, &p, 9).unwrap();
            check_layout(&forest, 3);
            assert!(forest.nodes.iter().all(|n| n.is_leaf() || n.feature == 1));
            for (row, &t) in x.chunks(3).zip(&y) {
                every_tree_gives(&forest, row, t);
            }
        }
    }

    #[test]
    fn close_values_are_still_separated() {
        // Adjacent f32 values: the threshold must land exactly on the larger one.
        let a = 1.0f32;
        let b = next_up(a);
        let c = next_up(b);
        let x = vec![a, b, c, a, c, b];
        let y = vec![0.0, 1.0, 2.0, 0.0, 2.0, 1.0];
        let forest = fit(&x, 1, &y, &params(20, 2), 11).unwrap();
        check_layout(&forest, 1);
        for (row, &t) in x.chunks(1).zip(&y) {
            every_tree_gives(&forest, row, t);
        }
        // Signed zeros compare equal: a constant feature.
        let forest = fit(&[-0.0, 0.0], 1, &[1.0, 2.0], &params(1, 2), 0).unwrap();
        assert_eq!(forest.nodes.len(), 1);
        // Around zero and negatives.
        let x = vec![-f32::MIN_POSITIVE, 0.0, f32::from_bits(1), -1.0];
        let y = vec![1.0, 2.0, 3.0, 4.0];
        let forest = fit(&x, 1, &y, &params(20, 2), 5).unwrap();
        for (row, &t) in x.chunks(1).zip(&y) {
            every_tree_gives(&forest, row, t);
        }
    }

    #[test]
    fn next_up_is_next_f32() {
        assert_eq!(next_up(1.0), f32::from_bits(1.0f32.to_bits() + 1));
        assert_eq!(next_up(-1.0), f32::from_bits((-1.0f32).to_bits() - 1));
        assert!(next_up(-f32::from_bits(1)) == 0.0);
        assert_eq!(next_up(0.0), f32::from_bits(1));
        assert_eq!(next_up(-0.0), f32::from_bits(1));
        assert_eq!(
            next_up(f32::MAX - 1.0e30),
            f32::from_bits((f32::MAX - 1.0e30).to_bits() + 1)
        );
    }

    /// Mean of the rows that reach each leaf (via `predict`'s comparisons) equals its value.
    fn check_partition_reproduced(forest: &Forest, x: &[f32], d: usize, y: &[f64]) {
        for &root in &forest.roots {
            let mut groups: std::collections::BTreeMap<usize, (f64, usize)> = Default::default();
            for (row, &t) in x.chunks(d).zip(y) {
                let e = groups.entry(forest.leaf_index(root, row)).or_default();
                e.0 += t;
                e.1 += 1;
            }
            for (&leaf, &(s, c)) in &groups {
                let mean = (s / c as f64) as f32;
                let v = forest.nodes[leaf].value;
                assert!(
                    (mean - v).abs() <= 1e-6 * mean.abs().max(1.0),
                    "leaf {leaf}: value {v}, mean of its rows {mean}"
                );
            }
        }
    }

    #[test]
    fn predict_reproduces_fitting_partition() {
        // Distinct targets with n_min = 2: every leaf holds one row (or duplicates of one
        // input row), so each training row must come back with its own target exactly.
        let n = 2000;
        let d = 3;
        // Coarse grid values make many ties and adjacent f32 thresholds likely.
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let x: Vec<f32> = (0..n * d)
            .map(|_| rng.random_range(0..64) as f32 * 0.1 + 1e-3)
            .collect();
        let y: Vec<f64> = (0..n).map(|i| i as f64 * 0.37 - 100.0).collect();
        let forest = fit(&x, d, &y, &params(8, 2), 99).unwrap();
        check_layout(&forest, d);
        check_partition_reproduced(&forest, &x, d, &y);
        // Rows with unique inputs end in a leaf of their own.
        let mut seen = std::collections::HashMap::new();
        for row in x.chunks(d) {
            *seen
                .entry(row.iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                .or_insert(0) += 1;
        }
        for &root in &forest.roots {
            for (row, &t) in x.chunks(d).zip(&y) {
                let key: Vec<u32> = row.iter().map(|v| v.to_bits()).collect();
                if seen[&key] == 1 {
                    assert_eq!(forest.nodes[forest.leaf_index(root, row)].value, t as f32);
                }
            }
        }
        // Larger n_min: groups of rows, still reproduced.
        let y2: Vec<f64> = x.chunks(d).map(|r| f64::from(r[0] - r[1] * r[2])).collect();
        let forest = fit(&x, d, &y2, &params(4, 10), 5).unwrap();
        check_partition_reproduced(&forest, &x, d, &y2);
    }

    #[test]
    fn deterministic_by_seed_and_thread_count() {
        let n = 3000;
        let d = 3;
        let x = random_data(n, d, 5);
        let y: Vec<f64> = x.chunks(d).map(|r| f64::from(r[0].sin() + r[1])).collect();
        let p = params(6, 2);
        let a = fit(&x, d, &y, &p, 42).unwrap();
        let b = fit(&x, d, &y, &p, 42).unwrap();
        assert_eq!(a, b);
        let c = fit(&x, d, &y, &p, 43).unwrap();
        assert_ne!(a, c);
        // Trees of one forest differ from each other.
        assert_ne!(
            &a.nodes[a.tree_range(0)][..10],
            &a.nodes[a.tree_range(1)][..10]
        );
        for threads in [1, 2] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            let f = pool.install(|| fit(&x, d, &y, &p, 42).unwrap());
            assert_eq!(f, a, "{threads} threads");
        }
    }

    #[test]
    fn errors() {
        let p = params(2, 2);
        let x = [0.0f32, 1.0, 2.0, 3.0];
        let y = [0.0, 1.0];
        let cases: Vec<(Result<Forest, TreesError>, TreesError)> = vec![
            (fit(&[], 2, &[], &p, 0), TreesError::Empty),
            (fit(&x, 0, &y, &p, 0), TreesError::BadFeatureCount { d: 0 }),
            (
                fit(&vec![0.0; 65535 * 2], 65535, &y, &p, 0),
                TreesError::BadFeatureCount { d: 65535 },
            ),
            (
                fit(&x[..3], 2, &y, &p, 0),
                TreesError::ShapeMismatch {
                    x_len: 3,
                    n: 2,
                    d: 2,
                },
            ),
            (
                fit(&[0.0, 1.0, f32::NAN, 3.0], 2, &y, &p, 0),
                TreesError::NonFiniteInput { row: 1, feature: 0 },
            ),
            (
                fit(&[0.0, f32::INFINITY, 1.0, 3.0], 2, &y, &p, 0),
                TreesError::NonFiniteInput { row: 0, feature: 1 },
            ),
            (
                fit(&x, 2, &[0.0, f64::NAN], &p, 0),
                TreesError::NonFiniteTarget { row: 1 },
            ),
            (
                fit(&x, 2, &[1e39, 0.0], &p, 0),
                TreesError::NonFiniteTarget { row: 0 },
            ),
            (fit(&x, 2, &y, &params(0, 2), 0), TreesError::NoTrees),
            (
                fit(&x, 2, &y, &params(2, 1), 0),
                TreesError::NMinTooSmall { n_min: 1 },
            ),
            (
                fit(&x, 2, &y, &ExtraTreesParams { k: Some(0), ..p }, 0),
                TreesError::BadK { k: 0, d: 2 },
            ),
            (
                fit(&x, 2, &y, &ExtraTreesParams { k: Some(3), ..p }, 0),
                TreesError::BadK { k: 3, d: 2 },
            ),
            (
                fit(&x, 2, &y, &params(1 << 31, 2), 0),
                TreesError::TooLarge {
                    n_trees: 1 << 31,
                    n: 2,
                },
            ),
        ];
        for (got, want) in cases {
            let err = got.unwrap_err();
            assert_eq!(err, want);
            let msg = err.to_string();
            assert!(
                msg.starts_with("extra-trees: ") && !msg.contains('\n'),
                "{msg}"
            );
        }
    }

    #[test]
    fn generalises_on_smooth_function() {
        let f = |r: &[f32]| f64::from(r[0]).sin() + f64::from(r[1]).powi(2);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let mut sample = |n: usize| -> (Vec<f32>, Vec<f64>) {
            let x: Vec<f32> = (0..n * 2).map(|_| rng.random_range(-2.0f32..2.0)).collect();
            let y = x.chunks(2).map(f).collect();
            (x, y)
        };
        let (x, y) = sample(2000);
        let (xt, yt) = sample(1000);
        let forest = fit(&x, 2, &y, &ExtraTreesParams::default(), 1).unwrap();
        let pred = forest.predict_batch(&xt, 2);
        let mse = pred
            .iter()
            .zip(&yt)
            .map(|(&p, &t)| (f64::from(p) - t).powi(2))
            .sum::<f64>()
            / yt.len() as f64;
        assert!(mse < 0.05, "test MSE {mse}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn predictions_within_target_range(
            d in 1usize..4,
            rows in prop::collection::vec(
                (prop::collection::vec(-10i8..10, 3), -1.0e3f64..1.0e3), 1..40),
            n_min in 2usize..5,
            seed in any::<u64>(),
            probe in prop::collection::vec(-12.0f32..12.0, 3),
        ) {
            let x: Vec<f32> = rows.iter().flat_map(|(r, _)| r[..d].iter().map(|&v| f32::from(v) * 0.5)).collect();
            let y: Vec<f64> = rows.iter().map(|(_, t)| *t).collect();
            let forest = fit(&x, d, &y, &params(5, n_min), seed).unwrap();
            check_layout(&forest, d);
            let lo = y.iter().cloned().fold(f64::INFINITY, f64::min) as f32;
            let hi = y.iter().cloned().fold(f64::NEG_INFINITY, f64::max) as f32;
            // The f32 sum over 5 trees may round past the ends by a few ulps.
            let slack = 1e-6 * lo.abs().max(hi.abs());
            for row in x.chunks(d).chain(std::iter::once(&probe[..d])) {
                let p = forest.predict(row);
                prop_assert!(lo - slack <= p && p <= hi + slack, "{p} not in [{lo}, {hi}]");
            }
            check_partition_reproduced(&forest, &x, d, &y);
        }
    }

    #[test]
    fn depth_is_capped_at_the_runtimes_limit() {
        // Geometric inputs make uniform cut-points peel off one row at a time, a chain
        // far deeper than the runtime accepts unless the fitter stops at MAX_DEPTH.
        let x: Vec<f32> = (0..127)
            .flat_map(|k| [2f32.powi(k), -(2f32.powi(k))])
            .collect();
        let y: Vec<f64> = (0..x.len()).map(|i| i as f64).collect();
        let forest = fit(&x, 1, &y, &params(3, 2), 7).unwrap();
        let mut deepest = 0;
        for t in 0..forest.n_trees() {
            // Depth of every node by a walk of the pre-order layout.
            let r = forest.tree_range(t);
            let mut depth = vec![0usize; forest.nodes.len()];
            depth[r.start] = 1;
            for i in r.clone() {
                let node = forest.nodes[i];
                if node.feature != LEAF {
                    depth[i + 1] = depth[i] + 1;
                    depth[node.right as usize] = depth[i] + 1;
                }
                deepest = deepest.max(depth[i]);
            }
        }
        assert!(deepest <= MAX_DEPTH, "{deepest}");
        assert!(
            deepest == MAX_DEPTH,
            "the data should want a deeper tree: {deepest}"
        );
    }
}
