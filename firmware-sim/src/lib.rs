//! Fixed-step plant simulators for the domains of the Binary Action Search paper, and the
//! closed loop that runs `bas-runtime` against them.
//!
//! Everything here is deterministic: the only source of randomness is the generator the caller
//! passes in, so a seeded run is reproducible bit for bit.

#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod atomic;
pub mod cli;
pub mod closed_loop;
pub mod cycles;
pub mod error;
pub mod plants;

pub use closed_loop::{hand_written, run, Actuator, LoopConfig, Report, SensorNoise, Step};
pub use error::SimError;
