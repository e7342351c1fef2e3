//! Test support, with the `testkit` feature (needs `std`; never in a firmware): the
//! spec builders of every controller and basis kind that the unit tests, the mutation
//! test, the fuzz targets and the firmware parity test share, and [`Oracle`], the
//! contract every decision must keep, checked on each one.
//!
//! - [`kinds`]: small policies whose decisions are known in closed form (the unit tests);
//! - [`seeds`]: one named policy of every kind (the mutation test, the fuzz corpus);
//! - [`firmware`]: the parity test's generated policies, whose bytes are committed;
//! - [`contract`]: [`Oracle`], a controller that checks every decision it makes;
//! - [`counters`]: [`StressCounter`], a counter wrong the ways a core's counter is.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

extern crate std;

use std::vec::Vec;

use crate::blob::{ActionSpec, SkewSpec};

pub mod contract;
pub mod counters;
pub mod firmware;
pub mod kinds;
pub mod seeds;

pub use contract::Oracle;
pub use counters::StressCounter;
pub use kinds::*;

/// A deterministic generator (SplitMix64): the same sequence everywhere, no dependency.
#[derive(Clone, Debug)]
pub struct Rng(pub u64);

impl Rng {
    /// The next 64 random bits.
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform-ish in `0..n` (`next() % n`); 0, drawing nothing, when `n` is 0.
    pub fn below(&mut self, n: u64) -> u64 {
        if n == 0 {
            0
        } else {
            self.next() % n
        }
    }

    /// [`below`](Self::below) for an index.
    pub fn index(&mut self, n: usize) -> usize {
        self.below(n as u64) as usize
    }

    /// A random byte.
    pub fn byte(&mut self) -> u8 {
        self.next() as u8
    }

    /// True with probability `percent` / 100.
    pub fn chance(&mut self, percent: u64) -> bool {
        self.next() % 100 < percent
    }

    /// One of `items` (not empty).
    pub fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[self.index(items.len())]
    }

    /// Uniform in `[lo, hi)`, rounded to 3 decimals so that files of them read well.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next() >> 40) as f32 / (1u64 << 24) as f32;
        ((lo + (hi - lo) * u) * 1000.0).round() / 1000.0
    }
}

/// An evenly spaced action variable over `[lo, hi]` with `bits` bits.
pub fn linear(lo: f32, hi: f32, bits: u8) -> ActionSpec {
    ActionSpec {
        lo,
        hi,
        bits,
        skew: SkewSpec::Linear,
    }
}

/// `n` arbitrary but fixed weights, `(i * 7 % 11 - 5) / 10`.
pub fn pattern_weights(n: usize) -> Vec<f32> {
    (0..n).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.1).collect()
}
