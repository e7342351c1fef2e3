//! The paper's RBF grid (section 5.1), always built, and its per-decision cache
//! ([`RbfRows`]) for policies that search one action variable.

use serde::{Deserialize, Serialize};

use super::linear::Chunked;
use super::{Kind, MAX_FEATURES, MAX_INPUTS};
use crate::le::F32s;
use crate::math::{exp_exact_nonpositive, exp_fast_nonpositive, MathKernel};
use crate::LoadError;

/// The radial function of an RBF grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[serde(rename_all = "kebab-case")]
pub enum RbfKernel {
    /// `exp(-||x - c|| / (2 sigma^2))`, the distance kernel exactly as printed in the
    /// paper's section 5.1.
    Distance,
    /// The Gaussian `exp(-||x - c||^2 / (2 sigma^2))`.
    Gaussian,
}

/// An optional constant feature followed by radial functions centred on a grid: the
/// Cartesian product of per-input level lists, the last input varying fastest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rbf<'a> {
    pub(super) constant: bool,
    pub(super) kernel: RbfKernel,
    pub(super) sigma: f32,
    pub(super) counts: heapless::Vec<u8, MAX_INPUTS>,
    #[serde(borrow)]
    pub(super) levels: F32s<'a>,
}

impl<'a> Rbf<'a> {
    /// Builds an RBF grid from its parts (checked when the policy loads).
    pub fn new(
        constant: bool,
        kernel: RbfKernel,
        sigma: f32,
        counts: &[u8],
        levels: F32s<'a>,
    ) -> Result<Self, LoadError> {
        Ok(Rbf {
            constant,
            kernel,
            sigma,
            counts: heapless::Vec::from_slice(counts).map_err(|_| LoadError::Capacity)?,
            levels,
        })
    }

    /// Whether feature 0 is the constant 1.
    pub fn constant(&self) -> bool {
        self.constant
    }

    /// The radial function.
    pub fn kernel(&self) -> RbfKernel {
        self.kernel
    }

    /// The width `sigma`.
    pub fn sigma(&self) -> f32 {
        self.sigma
    }

    /// Number of grid levels per input.
    pub fn counts(&self) -> &[u8] {
        self.counts.as_slice()
    }

    /// All levels, input after input.
    pub fn levels(&self) -> F32s<'a> {
        self.levels
    }

    pub(super) fn centres(&self) -> usize {
        // Saturating: an absurd grid must not wrap to a small count before `check`.
        self.counts()
            .iter()
            .fold(1usize, |p, &c| p.saturating_mul(c as usize))
    }

    // `contains` on bytes links a 188-byte memchr for this one cold test.
    #[allow(clippy::manual_contains)]
    fn check(&self) -> Result<(), LoadError> {
        let counts = self.counts();
        if counts.is_empty() || counts.iter().any(|&c| c == 0) {
            return Err(LoadError::RbfGrid);
        }
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(LoadError::RbfGrid);
        }
        // Saturating, so a huge grid cannot overflow before it is rejected.
        let centres = counts
            .iter()
            .fold(1usize, |p, &c| p.saturating_mul(c as usize));
        if centres.saturating_add(usize::from(self.constant)) > MAX_FEATURES {
            return Err(LoadError::RbfGrid);
        }
        let levels: usize = counts.iter().map(|&c| c as usize).sum();
        if self.levels.len() != levels {
            return Err(LoadError::RbfGrid);
        }
        F32s::new_checked(self.levels.as_bytes())?;
        let two_s2 = 2.0 * self.sigma * self.sigma;
        if !(two_s2.is_finite() && two_s2 > 0.0) {
            return Err(LoadError::RbfGrid);
        }
        Ok(())
    }

    /// The features at `z`, in order: the constant, then every centre, last input
    /// fastest.
    ///
    /// A centre's squared distance is summed over the inputs in order from `0.0`
    /// (`r2 = ((0 + d0^2) + d1^2) + ...`). The partial sums over the leading inputs are
    /// kept between centres (`partial[i]` is the sum over inputs `0..i`) and only the
    /// ones behind an odometer digit that moved are recomputed, so a centre costs one
    /// squared difference and one addition for the last input: the same operations in the
    /// same order as the plain sum, hence the same bits, with the state inputs' terms
    /// (which come first) reused across the centres that share them. The radial
    /// function is `exp(r / -(2 sigma^2))`, which is `exp(-r / (2 sigma^2))` bit for bit
    /// (IEEE-754 division is sign-symmetric).
    #[inline]
    fn for_each_feature(&self, z: &[f32], kernel: MathKernel, mut f: impl FnMut(f32)) {
        if self.constant {
            f(1.0);
        }
        let counts = self.counts();
        let Some((&last_count, outer)) = counts.split_last() else {
            return;
        };
        let n_outer = outer.len();
        let mut start = [0usize; MAX_INPUTS];
        let mut acc = 0usize;
        for (s, &c) in start.iter_mut().zip(counts) {
            *s = acc;
            acc += c as usize;
        }
        let last_start = start.get(n_outer).copied().unwrap_or(0);
        let last_levels = self.levels.sub(last_start, last_count as usize);
        let z_last = z.get(n_outer).copied();
        let neg_two_s2 = -(2.0 * self.sigma * self.sigma);
        // The squared difference of input i to its level l, or nothing when z is short.
        let sq = |i: usize, l: u8| -> Option<f32> {
            let x = *z.get(i)?;
            let d = x - self.levels.get(start.get(i)? + l as usize);
            Some(d * d)
        };
        let mut idx = [0u8; MAX_INPUTS];
        let mut partial = [0f32; MAX_INPUTS + 1];
        let mut from = 0usize;
        loop {
            // partial[i + 1] for the inputs from `from` on, whose digits changed.
            for i in from..n_outer {
                let p = partial.get(i).copied().unwrap_or(0.0);
                let l = idx.get(i).copied().unwrap_or(0);
                let next = match sq(i, l) {
                    Some(t) => p + t,
                    None => p,
                };
                if let Some(slot) = partial.get_mut(i + 1) {
                    *slot = next;
                }
            }
            let base = partial.get(n_outer).copied().unwrap_or(0.0);
            for level in last_levels.iter() {
                let r2 = match z_last {
                    Some(x) => {
                        let d = x - level;
                        base + d * d
                    }
                    None => base,
                };
                let r = match self.kernel {
                    RbfKernel::Distance => kernel.sqrt(r2),
                    RbfKernel::Gaussian => r2,
                };
                f(kernel.exp(r / neg_two_s2));
            }
            // Odometer step over the leading inputs, the last of them fastest.
            let mut i = n_outer;
            loop {
                if i == 0 {
                    return;
                }
                i -= 1;
                let (Some(d), Some(&c)) = (idx.get_mut(i), counts.get(i)) else {
                    return;
                };
                *d += 1;
                if *d < c {
                    break;
                }
                *d = 0;
            }
            from = i;
        }
    }
}

/// Most rows (combinations of the levels of all inputs but the last) that a per-decision
/// [`RbfRows`] cache holds.
pub(crate) const ROW_CAP: usize = 32;
/// Most levels of the last input that a per-decision [`RbfRows`] cache holds.
pub(crate) const LAST_CAP: usize = 16;
/// Centres evaluated per pass over the cells of [`RbfRows`]; a grid of at most this many
/// centres is laid out once per decision.
pub(crate) const PASS_CAP: usize = 32;

/// Everything a query of a one-action-variable RBF policy needs besides the action,
/// computed once per decision.
///
/// During one decision with one action variable only the last basis input (the action)
/// changes from query to query; the state inputs come first. A centre's squared distance
/// is summed in input order, `r2 = ((0 + d0^2) + d1^2) + ... + d_last^2`, so the sum over
/// the leading inputs (one per *row* of the grid) is the same for every query, and
/// `r2 = base + (x - level)^2` has the bits of the full sum.
///
/// A query then runs over *cells*, one per centre in feature order: `(base, level,
/// weight in block 0, weight in block 1)`, adjacent in memory so that a centre's four
/// operands are one load, and nothing else per centre but the squared difference, the
/// radial function and the two multiply-adds. A grid of at most [`PASS_CAP`] centres (the
/// paper's pendulum has 27) is laid out once per decision; a bigger one is laid out pass
/// by pass from the rows.
#[derive(Clone, Debug)]
pub(crate) struct RbfRows {
    rows: [f32; ROW_CAP],
    n_rows: usize,
    last: [f32; LAST_CAP],
    n_last: usize,
    cells: [[f32; 4]; PASS_CAP],
    /// Centres laid out in `cells`: the whole grid when it fits, else 0 (staged per pass).
    flat: usize,
    /// Each block's sum before the radial features: `0 + ` its constant feature's weight.
    start: [f32; 2],
    /// `-(2 sigma^2)`.
    neg_two_s2: f32,
    distance: bool,
    /// Index of the first radial weight of block 0, and the features per block.
    first: usize,
    features: usize,
    blocks: usize,
}

impl RbfRows {
    /// An empty cache, to be filled by [`Rbf::rows`].
    pub(crate) const fn new() -> Self {
        RbfRows {
            rows: [0.0; ROW_CAP],
            n_rows: 0,
            last: [0.0; LAST_CAP],
            n_last: 0,
            cells: [[0.0; 4]; PASS_CAP],
            flat: 0,
            start: [0.0; 2],
            neg_two_s2: 0.0,
            distance: false,
            first: 0,
            features: 0,
            blocks: 0,
        }
    }

    /// Unprepared: [`Rbf::rows`] declines until [`Rbf::prepare`] runs.
    pub(crate) fn clear(&mut self) {
        self.n_rows = 0;
        self.n_last = 0;
        self.flat = 0;
    }

    /// Whether the whole grid is laid out in the cells (one pass per query).
    #[cfg(test)]
    pub(crate) fn is_flat(&self) -> bool {
        self.flat > 0
    }

    /// Rows per pass: as many whole rows as [`PASS_CAP`] centres hold.
    fn rows_per_pass(&self) -> usize {
        (PASS_CAP / self.n_last.max(1)).max(1)
    }

    /// Lays out the cells of the rows from `row` on (one pass's worth), with their
    /// weights from `weights`; returns how many centres.
    #[inline(never)]
    fn stage(&mut self, row: usize, weights: F32s<'_>) -> usize {
        let end = self.n_rows.min(row.saturating_add(self.rows_per_pass()));
        let rows = self.rows.get(row..end).unwrap_or(&[]);
        let last = self.last.get(..self.n_last).unwrap_or(&[]);
        let Some(n) = rows
            .len()
            .checked_mul(last.len())
            .filter(|&n| n <= PASS_CAP)
        else {
            return 0;
        };
        // Block 0's weights of these cells, and block 1's (`features` further on; zeros
        // for a one-block policy, whose second sum is never read).
        let w = self.first.saturating_add(row.saturating_mul(last.len()));
        let w0 = weights.sub(w, n).iter().chain(core::iter::repeat(0.0));
        let w1 = if self.blocks > 1 {
            weights.sub(w.saturating_add(self.features), n)
        } else {
            F32s::default()
        };
        let mut ws = w0.zip(w1.iter().chain(core::iter::repeat(0.0)));
        let mut cells = self.cells.iter_mut();
        for &r in rows {
            for ((&v, c), (w0, w1)) in last.iter().zip(cells.by_ref()).zip(ws.by_ref()) {
                *c = [r, v, w0, w1];
            }
        }
        n
    }

    /// The values of the cached policy's blocks (`out`, one or two) at last input `x`:
    /// the same bits as [`Basis::values`]. `weights` are the policy's, as given to
    /// [`Rbf::rows`]. Returns `false`, doing nothing, for more than two blocks.
    #[inline(never)]
    pub(crate) fn values(
        &mut self,
        x: f32,
        kernel: MathKernel,
        weights: F32s<'_>,
        out: &mut [f32],
    ) -> bool {
        // One loop per kernel pair, so that no centre tests which kernel it has.
        let exact = |x: &[f32], o: &mut [f32]| MathKernel::Exact.exp_slice(x, o);
        let fast = |x: &[f32], o: &mut [f32]| MathKernel::Fast.exp_slice(x, o);
        match (kernel, self.distance) {
            // The argument `r / -(2 sigma^2)` is never positive (`-0.0` at the centre).
            (MathKernel::Exact, true) => {
                self.values_with::<true>(x, weights, out, exp_exact_nonpositive, exact)
            }
            (MathKernel::Exact, false) => {
                self.values_with::<false>(x, weights, out, exp_exact_nonpositive, exact)
            }
            (MathKernel::Fast, true) => {
                self.values_with::<true>(x, weights, out, exp_fast_nonpositive, fast)
            }
            (MathKernel::Fast, false) => {
                self.values_with::<false>(x, weights, out, exp_fast_nonpositive, fast)
            }
        }
    }

    #[inline(always)]
    fn values_with<const DISTANCE: bool>(
        &mut self,
        x: f32,
        weights: F32s<'_>,
        out: &mut [f32],
        exp: impl Fn(f32) -> f32,
        exp_slice: impl Fn(&[f32], &mut [f32]),
    ) -> bool {
        if out.len() > 2 {
            return false;
        }
        // LinearValues's arithmetic: each block's sum from 0.0, in feature order.
        let mut acc = self.start;
        let neg_two_s2 = self.neg_two_s2;
        let arg = |base: f32, level: f32| {
            let d = x - level;
            let r2 = base + d * d;
            let r = if DISTANCE { crate::math::sqrt(r2) } else { r2 };
            r / neg_two_s2
        };
        let (step, passes) = if self.flat > 0 {
            (self.n_rows, 1)
        } else {
            let per = self.rows_per_pass();
            (per, self.n_rows.div_ceil(per))
        };
        // Off the microcontroller the radial functions go through an array, so that the
        // compiler evaluates several at once in SIMD lanes (the same IEEE-754 operations
        // lane by lane, hence the same bits); on it, one fused loop keeps everything in
        // registers and the stack small.
        for k in 0..passes {
            let m = if self.flat > 0 {
                self.flat
            } else {
                self.stage(k * step, weights)
            };
            let Some(cells) = self.cells.get(..m) else {
                return false;
            };
            #[cfg(not(target_arch = "arm"))]
            {
                let _ = &exp;
                let mut args = [0f32; PASS_CAP];
                let mut phis = [0f32; PASS_CAP];
                if let (Some(args), Some(phis)) = (args.get_mut(..m), phis.get_mut(..m)) {
                    for (a, &[b, l, _, _]) in args.iter_mut().zip(cells) {
                        *a = arg(b, l);
                    }
                    exp_slice(args, phis);
                    for (&p, &[_, _, w, _]) in phis.iter().zip(cells) {
                        acc[0] += w * p;
                    }
                    for (&p, &[_, _, _, w]) in phis.iter().zip(cells) {
                        acc[1] += w * p;
                    }
                }
            }
            #[cfg(target_arch = "arm")]
            {
                let _ = &exp_slice;
                let [mut a0, mut a1] = acc;
                for &[b, l, w0, w1] in cells {
                    let p = exp(arg(b, l));
                    a0 += w0 * p;
                    a1 += w1 * p;
                }
                acc = [a0, a1];
            }
        }
        for (o, a) in out.iter_mut().zip(acc) {
            *o = a;
        }
        true
    }
}

impl Rbf<'_> {
    /// `(rows, levels of the last input)` of the grid if it fits a per-decision
    /// [`RbfRows`] cache: at most [`ROW_CAP`] rows and [`LAST_CAP`] levels.
    fn cache_shape(&self) -> Option<(usize, usize)> {
        let (&last, outer) = self.counts().split_last()?;
        let rows = outer
            .iter()
            .try_fold(1usize, |p, &c| p.checked_mul(usize::from(c)))?;
        let last = usize::from(last);
        (rows <= ROW_CAP && last <= LAST_CAP).then_some((rows, last))
    }

    /// Whether the grid fits a per-decision [`RbfRows`] cache.
    pub(crate) fn cacheable(&self) -> bool {
        self.cache_shape().is_some()
    }

    /// Whether the cache lays the whole grid out once per decision (at most [`PASS_CAP`]
    /// centres) rather than pass by pass.
    pub(crate) fn flat_cache(&self) -> bool {
        self.cache_shape()
            .is_some_and(|(rows, last)| lays_flat(rows, last))
    }

    /// Lays out in `cache` what every decision of a policy with this grid, `weights` and
    /// `blocks` blocks (one or two) shares: the grid's shape, the constants, and for a
    /// grid laid out once per decision each cell's level and weights. `false` (and
    /// `cache` unusable) unless the grid is [`cacheable`](Self::cacheable).
    pub(crate) fn prepare(&self, weights: F32s<'_>, blocks: usize, cache: &mut RbfRows) -> bool {
        cache.clear();
        let Some((n_rows, n_last)) = self.cache_shape() else {
            return false;
        };
        if !(1..=2).contains(&blocks) {
            return false;
        }
        let from = self.centres_levels_before_last();
        let last = self.levels.sub(from, n_last);
        for (o, v) in cache.last.iter_mut().zip(last.iter()) {
            *o = v;
        }
        let constant = usize::from(self.constant);
        let features = n_rows * n_last + constant;
        cache.n_last = n_last;
        cache.first = constant;
        cache.features = features;
        cache.blocks = blocks;
        cache.start = if self.constant {
            let c1 = if blocks > 1 {
                weights.get(features)
            } else {
                0.0
            };
            [0.0 + weights.get(0), 0.0 + c1]
        } else {
            [0.0; 2]
        };
        cache.neg_two_s2 = -(2.0 * self.sigma * self.sigma);
        cache.distance = self.kernel == RbfKernel::Distance;
        cache.n_rows = n_rows;
        if lays_flat(n_rows, n_last) {
            // Every base is written per decision by `rows`.
            cache.flat = cache.stage(0, weights);
        }
        true
    }

    /// How many levels the inputs before the last have, together.
    fn centres_levels_before_last(&self) -> usize {
        let outer = self.counts().split_last().map_or(&[][..], |(_, o)| o);
        outer.iter().map(|&c| usize::from(c)).sum()
    }

    /// Writes into `cache`, [`prepare`](Self::prepare)d for this grid, the share of
    /// leading inputs `lead` (all inputs but the last) in every centre's distance;
    /// `false` (and `cache` unusable) if it was not prepared.
    pub(crate) fn rows(&self, lead: &[f32], cache: &mut RbfRows) -> bool {
        let (n_rows, n_last) = (cache.n_rows, cache.n_last);
        if n_rows == 0 {
            return false;
        }
        let outer = self.counts().split_last().map_or(&[][..], |(_, o)| o);
        let Some(lead) = lead.get(..outer.len()) else {
            return false;
        };
        // The rows in odometer order (last leading input fastest), each summed from 0.0
        // in input order: built input by input, every row so far expanding in place
        // (from the back) into one row per level of the next input.
        if let Some(r) = cache.rows.first_mut() {
            *r = 0.0;
        }
        let mut n = 1usize;
        let mut from = 0usize;
        for (&x, &c) in lead.iter().zip(outer) {
            let c = usize::from(c);
            let input = self.levels.sub(from, c);
            from += c;
            for i in (0..n).rev() {
                let r = cache.rows.get(i).copied().unwrap_or(0.0);
                // Row i becomes rows i c .. i c + c (row 0 is read before it is written).
                let out = cache.rows.iter_mut().skip(i * c).take(c);
                for (o, l) in out.zip(input.iter()) {
                    let d = x - l;
                    *o = r + d * d;
                }
            }
            n *= c;
        }
        if cache.flat > 0 {
            let rows = cache.rows.get(..n_rows).unwrap_or(&[]);
            // `max(1)`: a laid-out grid has levels; chunks of 0 would panic.
            for (&r, cells) in rows.iter().zip(cache.cells.chunks_exact_mut(n_last.max(1))) {
                for c in cells {
                    c[0] = r;
                }
            }
        }
        true
    }
}

/// Whether a cached grid of `rows` x `last` centres is laid out whole (when the controller
/// is built; a decision writes only the bases) rather than pass by pass.
fn lays_flat(rows: usize, last: usize) -> bool {
    last > 0 && rows.saturating_mul(last) <= PASS_CAP
}

impl Kind for Rbf<'_> {
    fn check(&self, _blocks: usize, _group: usize) -> Result<u32, LoadError> {
        Rbf::check(self).map(|_| 0)
    }

    #[inline]
    fn for_each_feature(&self, z: &[f32], kernel: MathKernel, f: impl FnMut(f32)) {
        Rbf::for_each_feature(self, z, kernel, f)
    }

    #[inline]
    fn values(&self, z: &[f32], kernel: MathKernel, weights: F32s<'_>, out: &mut [f32]) {
        rbf_values(self, z, kernel, weights.as_bytes(), out)
    }
}

// One function per basis kind, not inlined, so that each one's locals take stack only
// while it runs.
#[inline(never)]
fn rbf_values(r: &Rbf<'_>, z: &[f32], kernel: MathKernel, weights: &[u8], out: &mut [f32]) {
    let features = r.centres() + usize::from(r.constant);
    let mut acc = Chunked::new(out, weights, features);
    r.for_each_feature(z, kernel, |phi| acc.push(phi));
    acc.finish();
}
