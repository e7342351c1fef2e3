//! Arbitrary bytes -> `Policy::new_checked`; where a blob loads, states and budgets
//! derived from the input -> `decide`, several calls in a row (AAM keeps state).
//!
//! Input layout: 16 control bytes, then the blob. Control byte 0, bit 0: overwrite the
//! blob's last 4 bytes with the CRC-32 of the rest before loading, so mutations reach
//! the validation behind the checksum. Bytes 1..9 seed the state/budget generator;
//! byte 9 is the number of `decide` calls (1 to 8).
#![no_main]

use bas_runtime::blob::crc32;
use bas_runtime::Policy;
use libfuzzer_sys::fuzz_target;

#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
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
    let seed = u64::from_le_bytes(ctl[1..9].try_into().unwrap());
    let calls = 1 + (ctl[9] % 8) as usize;
    common::drive(policy, &mut common::Rng(seed), calls);
});
