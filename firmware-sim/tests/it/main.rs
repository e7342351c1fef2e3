//! firmware-sim's integration tests, one binary (each test binary links the whole tree, so
//! one per crate builds much faster than one per file). Run one module with e.g.
//! `cargo test -p firmware-sim --test it closed_loop::`. The two that drive the program
//! build only with its `cli` feature.

#[cfg(feature = "cli")]
mod cli;
mod closed_loop;
mod common;
#[cfg(feature = "cli")]
mod serve;
