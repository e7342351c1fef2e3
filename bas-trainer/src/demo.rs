//! The README's first command: the paper's headline pendulum comparison, end to end.

use std::path::Path;

use bas_runtime::{Controller, Policy};
use firmware_sim::closed_loop::{self, LoopConfig};
use firmware_sim::plants::{build, Domain, PlantConfig};

use crate::presets::ControllerChoice;
use crate::progress::Silent;
use crate::{atomic, LearnerKind, Result, TrainConfig};

/// One line of the demo's table.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoRow {
    /// Controller name.
    pub name: String,
    /// Fraction of test episodes balanced for all 3,000 steps.
    pub success_rate: f64,
    /// Mean |F| over all steps.
    pub mean_force: f64,
    /// Mean total reward per episode.
    pub mean_return: f64,
    /// The paper's mean force for this controller.
    pub paper_force: &'static str,
}

/// Trains BAS-LSPI (8 bits) and 3-action LSPI on the same random episodes, writes
/// `pendulum-bas.bas` and `pendulum-3.bas` into `out`, and tests both.
pub fn run(out: &Path, episodes: usize, test_episodes: usize, seed: u64) -> Result<Vec<DemoRow>> {
    let cases = [
        (
            "BAS-LSPI, 256 actions",
            ControllerChoice::Bas,
            "pendulum-bas.bas",
            "6.65",
        ),
        (
            "LSPI, 3 actions",
            ControllerChoice::Discrete(3),
            "pendulum-3.bas",
            "17.91",
        ),
    ];
    let mut rows = Vec::new();
    for (name, controller, file, paper) in cases {
        let cfg = TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, controller)?;
        let plant = build(Domain::Pendulum, &PlantConfig::default())?;
        let trained = crate::train_random(plant.as_ref(), &cfg, episodes, seed, &Silent)?;
        atomic::write(&out.join(file), &trained.blob)?;
        let policy = Policy::new_checked(&trained.blob)?;
        let mut ctl = Controller::new(policy);
        let report = closed_loop::run(
            plant.as_ref(),
            &mut ctl,
            &LoopConfig {
                episodes: test_episodes,
                seed: seed.wrapping_add(1_000_003),
                ..LoopConfig::default()
            },
        )?;
        rows.push(DemoRow {
            name: name.into(),
            success_rate: report.success_rate,
            mean_force: report.mean_abs_action.first().copied().unwrap_or(0.0),
            mean_return: report.mean_return,
            paper_force: paper,
        });
    }
    Ok(rows)
}
