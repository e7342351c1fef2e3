//! Fixed-step plant simulators for the domains of the Binary Action Search paper, and the
//! closed loop that runs `bas-runtime` against them.
//!
//! Everything here is deterministic: the only source of randomness is the generator the caller
//! passes in, so a seeded run is reproducible bit for bit.
//!
//! Features: `serde` derives `Serialize` for the closed loop's report types; `cli` (on by
//! default) builds the `firmware-sim` program, whose argument parsing and output formats
//! live with it in `src/bin/firmware-sim/`. The library alone needs neither.

#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod closed_loop;
pub mod cycles;
pub mod episode;
pub mod error;
pub mod plants;

pub use closed_loop::{
    hand_written, run, Decider, LoopConfig, PeriodDecision, Report, SensorNoise,
};
pub use error::SimError;
