//! bas-runtime's integration tests, one binary (each test binary links the whole tree, so
//! one per crate builds much faster than one per file). Run one module with e.g.
//! `cargo test -p bas-runtime --features testkit --test it mutation::`.

mod committed_blobs;
mod fuzz_corpus;
mod mutation;
