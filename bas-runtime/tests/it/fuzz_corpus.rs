//! The committed fuzz corpus of `load_and_decide`, replayed on stable through the fuzz
//! target's own code (`fuzz/fuzz_targets/common.rs`): every input loads or is refused
//! with a typed error, and every decision keeps the contract. What `cargo fuzz` found
//! once stays fixed without nightly. Needs the `testkit` feature (the contract oracle).

#![cfg(feature = "testkit")]
#![allow(
    dead_code,
    clippy::indexing_slicing,
    clippy::unwrap_used,
    clippy::panic
)]

#[path = "../../../fuzz/fuzz_targets/common.rs"]
mod common;

#[test]
fn the_fuzz_corpus_replays_without_a_failure() {
    let dir = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../fuzz/corpus/load_and_decide"
    );
    let mut n = 0;
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        let r = std::panic::catch_unwind(|| common::load_and_decide(&data));
        assert!(r.is_ok(), "{} fails", path.display());
        n += 1;
    }
    // The corpus is committed: an empty directory means the test lost its input.
    assert!(n >= 500, "only {n} corpus inputs in {dir}");
}
