//! The end-to-end tests, one binary (each test binary links the whole tree). Run one
//! module with e.g. `cargo test -p bas-e2e --test it firmware_parity::`.

mod e2e;
mod firmware_parity;
