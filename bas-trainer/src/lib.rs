//! Host trainer for Binary Action Search policies.
//!
//! Collects transition samples from `firmware-sim`'s plants (or reads them from CSV),
//! expands them into the binary samples of section 3.2, learns with LSPI or FQI
//! (least squares or Extra-Trees) on features computed by `bas-runtime` itself, and
//! exports versioned policy blobs.
//!
//! The `experiments` feature (on by default) adds the paper's experiments
//! (`experiment`) and the plots they and `check --plots` draw (`plot`); without it the
//! library does not depend on plotters.
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod atomic;
#[cfg(test)]
mod chain;
pub mod dataset;
pub mod demo;
pub mod deploy;
pub mod diagnose;
pub mod distill;
pub mod error;
pub mod expand;
#[cfg(feature = "experiments")]
pub mod experiment;
pub mod export;
pub mod fqi;
pub mod inspect;
pub mod logged;
pub mod lspi;
#[cfg(feature = "experiments")]
pub mod plot;
pub mod presets;
pub mod problem;
pub mod progress;
pub mod samples;
pub mod train;
pub mod trees;
pub mod walk;

pub use error::{Result, TrainError};
pub use problem::{Learner, LearnerKind, Problem};
pub use progress::Progress;
pub use train::{train, train_random, TrainConfig, Trained};
