//! Counters that are wrong the way a core's cycle counter is wrong: slower than the cost
//! model per query, on the fixed part, or both, with seeded jitter, and near the wrap.
//! The budget tests (`controller/budget_tests.rs`) and the `overruns` example share it.

use crate::budget::CycleCounter;

/// A counter that advances by the modelled cycles charged to it, scaled: the first charge
/// of a decision (the fixed part) by `fixed`, every later one (a query) by `query` and a
/// seeded factor uniform in `100 ± jitter_pct` percent. [`begin`](Self::begin) marks a
/// decision's start.
#[derive(Clone, Debug)]
pub struct StressCounter {
    now: u32,
    start: u32,
    fixed: (u32, u32),
    query: (u32, u32),
    jitter_pct: u32,
    rng: u64,
    charges: u32,
    fixed_cycles: u32,
}

impl StressCounter {
    /// A counter at `start` whose fixed part costs `fixed.0 / fixed.1` times the model and
    /// each query `query.0 / query.1` times, jittered by ±`jitter_pct`% from `seed`.
    pub fn new(
        fixed: (u32, u32),
        query: (u32, u32),
        jitter_pct: u32,
        seed: u64,
        start: u32,
    ) -> Self {
        StressCounter {
            now: start,
            start,
            fixed,
            query,
            jitter_pct: jitter_pct.min(99),
            rng: seed ^ 0x9E37_79B9_7F4A_7C15,
            charges: 0,
            fixed_cycles: 0,
        }
    }

    /// Starts a decision.
    pub fn begin(&mut self) {
        self.start = self.now;
        self.charges = 0;
        self.fixed_cycles = 0;
    }

    /// Cycles since [`begin`](Self::begin).
    pub fn spent(&self) -> u32 {
        self.now.wrapping_sub(self.start)
    }

    /// Cycles the decision's fixed part took (0 before it is charged).
    pub fn fixed_cycles(&self) -> u32 {
        self.fixed_cycles
    }

    /// SplitMix64: deterministic, seeded.
    fn next(&mut self) -> u64 {
        self.rng = self.rng.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.rng;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

fn scale(c: u32, (num, den): (u32, u32)) -> u64 {
    (u64::from(c) * u64::from(num)).div_ceil(u64::from(den.max(1)))
}

impl CycleCounter for StressCounter {
    fn now(&mut self) -> u32 {
        self.now
    }

    fn charge(&mut self, cycles: u32) {
        let v = if self.charges == 0 {
            let v = scale(cycles, self.fixed);
            self.fixed_cycles = v.min(u64::from(u32::MAX)) as u32;
            v
        } else {
            let j = u64::from(self.jitter_pct);
            let pct = 100 - j + self.next() % (2 * j + 1);
            (scale(cycles, self.query) * pct).div_ceil(100)
        };
        self.charges += 1;
        self.now = self.now.wrapping_add(v.min(u64::from(u32::MAX)) as u32);
    }
}
