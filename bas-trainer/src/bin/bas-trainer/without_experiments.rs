//! `experiment`, `merge` and `check --plots` in a build without the `experiments` feature
//! (the default build, which leaves the plotting stack out so that `demo` builds fast):
//! each says which feature it needs instead of an unknown-command error.

use std::path::{Path, PathBuf};

use bas_trainer::logged::Coverage;
use bas_trainer::{Result, TrainError};

/// `bas-trainer experiment ...`, whatever follows.
#[derive(Clone, Debug, clap::Args)]
pub struct ExperimentArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<String>,
}

/// `bas-trainer merge ...`, whatever follows.
#[derive(Clone, Debug, clap::Args)]
pub struct MergeArgs {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    rest: Vec<PathBuf>,
}

fn needs_feature(command: &str) -> TrainError {
    TrainError::Config(format!(
        "`{command}` needs the `experiments` feature (plotters): build with \
         `cargo build --release -p bas-trainer --features experiments`, or run with \
         `cargo run --release -p bas-trainer --features experiments -- {command} ...`"
    ))
}

pub fn run_experiment(_: &ExperimentArgs) -> Result<()> {
    Err(needs_feature("experiment"))
}

pub fn run_merge(_: &MergeArgs) -> Result<()> {
    Err(needs_feature("merge"))
}

/// `check --plots`.
pub fn coverage(_: &Path, _: &Coverage) -> Result<()> {
    Err(needs_feature("check --plots"))
}
