//! bas-capi's integration tests, one binary (each test binary links the whole tree, so
//! one per crate builds much faster than one per file). Run one module with e.g.
//! `cargo test -p bas-capi --test it header::`.

mod errors;
mod header;
mod host_c;
