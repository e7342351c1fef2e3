//! bas-trainer's integration tests, one binary (each test binary links the whole tree, so
//! one per crate builds much faster than one per file). Run one module with e.g.
//! `cargo test -p bas-trainer --test it distill::`. The modules that drive the program
//! or the experiments build only with the features those need.

mod budget;
#[cfg(feature = "cli")]
mod cli;
mod closed_form;
#[cfg(feature = "cli")]
mod degenerate;
mod distill;
#[cfg(feature = "experiments")]
mod experiment_quick;
#[cfg(feature = "cli")]
mod export_c;
mod levels;
mod mirror;
#[cfg(feature = "cli")]
mod paper_specs;
mod rbf_override;
mod swing_up;
