//! Shared by the fuzz targets: drive a loaded policy through `decide` and check every
//! decision against the contract.

use bas_runtime::blob::crc32;
use bas_runtime::testkit::Oracle;
pub use bas_runtime::testkit::Rng;
use bas_runtime::{Policy, UNLIMITED};

/// One input of the `load_and_decide` target, also replayed on stable by
/// `bas-runtime/tests/it/fuzz_corpus.rs`: 16 control bytes, then the blob. Control byte 0,
/// bit 0: overwrite the blob's last 4 bytes with the CRC-32 of the rest before loading,
/// so mutations reach the validation behind the checksum. Bytes 1..9 seed the
/// state/budget generator; byte 9 is the number of `decide` calls (1 to 8).
#[allow(dead_code)] // spec_roundtrip includes this file too
pub fn load_and_decide(data: &[u8]) {
    if data.len() < 16 {
        // Still the loader's input: short blobs must be typed errors.
        let _ = Policy::new_checked(data);
        return;
    }
    let (ctl, blob) = data.split_at(16);
    let mut owned;
    let blob = if ctl[0] & 1 == 1 && blob.len() >= 4 {
        owned = blob.to_vec();
        let n = owned.len() - 4;
        let crc = crc32(&owned[..n]);
        owned[n..].copy_from_slice(&crc.to_le_bytes());
        &owned[..]
    } else {
        blob
    };
    let Ok(policy) = Policy::new_checked(blob) else {
        return;
    };
    let mut seed = [0u8; 8];
    seed.copy_from_slice(&ctl[1..9]);
    let calls = 1 + (ctl[9] % 8) as usize;
    drive(policy, &mut Rng(u64::from_le_bytes(seed)), calls);
}

pub const SPECIAL: [f32; 16] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    0.0,
    -0.0,
    f32::MIN_POSITIVE,
    1.0e-45,
    -1.0e-45,
    1.0,
    -1.0,
    1.0e30,
    -1.0e30,
    0.5,
    3.0e38,
];

/// Calls `decide` `calls` times with states and budgets drawn from `r` (NaN, infinities,
/// huge values, wrong lengths; budgets 0, small, `UNLIMITED`, random), every decision
/// checked against the contract by [`Oracle`] (action inside every range, bits within
/// the controller's limit, typed errors only for bad states, the budget kept, a
/// deterministic answer for the stateless controllers).
pub fn drive(policy: Policy<'_>, r: &mut Rng, calls: usize) {
    let sd = policy.state_dim();
    let mut oracle = Oracle::new(policy);
    for _ in 0..calls {
        if r.below(8) == 0 {
            oracle.controller().reset();
        }
        let len = match r.below(16) {
            0 => 0,
            1 => sd + 1 + r.below(4) as usize,
            2 => sd.saturating_sub(1),
            _ => sd,
        };
        let state: Vec<f32> = (0..len)
            .map(|_| match r.below(4) {
                0 => SPECIAL[r.below(16) as usize],
                1 => f32::from_bits(r.next() as u32),
                _ => (r.below(8001) as f32 - 4000.0) / 1000.0,
            })
            .collect();
        let budget = match r.below(6) {
            0 => 0,
            1 => r.below(1000) as u32,
            2 => oracle.controller().budget_for(r.below(32) as u32),
            3 => r.next() as u32,
            _ => UNLIMITED,
        };
        oracle.decide(&state, budget);
    }
}
