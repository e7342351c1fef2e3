//! The trainer's error type: one enum for everything the library and CLI can refuse.

use std::path::PathBuf;

/// Everything the trainer can refuse, each shown as one line.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrainError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        source: std::io::Error,
    },
    /// A CSV file is malformed.
    #[error("{path}: line {line}, column {column}: {message}")]
    Csv {
        /// The file.
        path: PathBuf,
        /// 1-based line number (the header is line 1).
        line: u64,
        /// 1-based column number, or the column's name.
        column: String,
        /// What is wrong.
        message: String,
    },
    /// A sample set is empty or inconsistent.
    #[error("samples: {0}")]
    Samples(String),
    /// A flag value is impossible.
    #[error("{0}")]
    Config(String),
    /// A setting has an impossible value.
    #[error(transparent)]
    Setting(#[from] crate::problem::SettingError),
    /// A problem spec does not load.
    #[error(transparent)]
    Spec(#[from] crate::problem::SpecError),
    /// The plant refused its configuration.
    #[error(transparent)]
    Plant(#[from] firmware_sim::plants::PlantError),
    /// The runtime refused a policy at export. Shown as the runtime says it: its
    /// messages already name the policy (`policy blob is truncated`).
    #[error(transparent)]
    Policy(#[from] bas_runtime::LoadError),
    /// A policy file does not load.
    #[error("{path}: {source}")]
    Blob {
        /// The file.
        path: PathBuf,
        /// The runtime's reason.
        source: bas_runtime::LoadError,
    },
    /// The runtime refused a state it was asked to decide.
    #[error("decision: {0}")]
    Decide(#[from] bas_runtime::DecideError),
    /// Extra-Trees refused its data (the message names extra-trees).
    #[error(transparent)]
    Trees(#[from] crate::trees::TreesError),
    /// The policy does not fit `[deploy] max_blob_bytes`.
    #[error(
        "deploy.max_blob_bytes = {budget}: the policy needs {needed} bytes ({what}), {} more than the budget",
        .needed.saturating_sub(*.budget)
    )]
    Budget {
        /// Bytes the blob needs.
        needed: usize,
        /// The budget.
        budget: usize,
        /// What needs them.
        what: String,
    },
    /// A complete decision of the policy takes more cycles than `[deploy]` allows.
    #[error(
        "deploy.max_cycles = {budget}: a complete decision ({queries} queries) needs {needed} cycles on the Cortex-M4F cost model, {} more than the budget (set deploy.period, deploy.clock_hz or deploy.max_cycles)",
        u64::from(*.needed).saturating_sub(*.budget)
    )]
    Cycles {
        /// Cycles of a complete decision.
        needed: u32,
        /// The budget.
        budget: u64,
        /// Queries of a complete decision.
        queries: u32,
    },
    /// The search diagnosis refused its policy or states.
    #[error("diagnose: {0}")]
    Diagnose(#[from] crate::diagnose::DiagnoseError),
    /// The closed loop refused to run or its controller failed.
    #[error("closed loop: {0}")]
    ClosedLoop(#[from] firmware_sim::SimError),
    /// A job of an experiment failed: which job, then its error.
    #[error("{0}")]
    Job(String),
    /// Learning produced something unusable (NaN weights, ...).
    #[error("learning failed: {0}")]
    Learning(String),
}

impl TrainError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        TrainError::Io {
            path: path.into(),
            source,
        }
    }

    /// The policy file `path` does not load.
    pub fn blob(path: impl Into<PathBuf>, source: bas_runtime::LoadError) -> Self {
        TrainError::Blob {
            path: path.into(),
            source,
        }
    }
}

/// The trainer's result type.
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

#[cfg(test)]
mod test {
    use super::*;
    use crate::diagnose::DiagnoseError;
    use crate::trees::TreesError;

    /// A wrapping variant adds a prefix only where its source does not already carry one,
    /// so each message names its origin once.
    #[test]
    fn wrapped_errors_name_their_origin_once() {
        let cases = [
            (
                TrainError::from(TreesError::Empty),
                "extra-trees: no training samples",
            ),
            (
                TrainError::from(TreesError::NoTrees),
                "extra-trees: n_trees must be at least 1",
            ),
            (
                TrainError::from(bas_runtime::LoadError::Truncated),
                "policy blob is truncated",
            ),
            (
                TrainError::blob("p.bas", bas_runtime::LoadError::Checksum),
                "p.bas: policy blob checksum mismatch (corrupted bytes)",
            ),
            (
                TrainError::from(DiagnoseError::NoStates),
                "diagnose: no states",
            ),
            (
                TrainError::from(firmware_sim::SimError::ZeroEpisodes),
                "closed loop: the number of episodes must be at least 1",
            ),
            (
                TrainError::Samples("none to learn from".into()),
                "samples: none to learn from",
            ),
        ];
        for (e, want) in cases {
            assert_eq!(e.to_string(), want);
        }
    }
}
