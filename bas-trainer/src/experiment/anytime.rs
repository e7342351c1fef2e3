//! The anytime property (section 3.3): return and success against the cycle budget.
//!
//! Per repetition one BAS-LSPI pendulum controller (the pendulum experiment's training
//! seed and episodes) is tested under the budget `controller.budget_for(k)` for
//! `k = 0..=bits`: the runtime then stops after `k` binary decisions and actuates the
//! current search point, an action on the coarser `2^k`-grid (k = 0: the range's
//! centre, 0 N).

use std::path::Path;

use bas_runtime::{Controller, Policy};
use firmware_sim::plants::{build, Domain, PlantConfig};
use serde::{Deserialize, Serialize};

use super::stats::Aggregate;
use super::{derive_seed, evaluate, mean_ci, Headline, Job, Record, Repetitions};
use crate::error::Result;
use crate::plot::{self, LineChart};
use crate::presets::ControllerChoice;
use crate::progress::Silent;
use crate::{train_random, LearnerKind, TrainConfig};

/// Settings of the anytime experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Repetitions, test episodes, seed.
    pub common: Repetitions,
    /// Random training episodes.
    pub train_episodes: usize,
    /// Test noise levels (N).
    pub noise_levels: Vec<f64>,
}

impl Protocol {
    /// The default protocol, or the quick preset.
    pub fn preset(quick: bool) -> Self {
        Protocol {
            common: Repetitions {
                quick,
                reps: if quick { 4 } else { 100 },
                test_episodes: if quick { 10 } else { 100 },
                seed: 0,
            },
            train_episodes: 1000,
            noise_levels: vec![10.0],
        }
    }

    /// One job per repetition.
    pub fn jobs(&self) -> Vec<Job> {
        (0..self.common.reps)
            .map(|rep| Job {
                index: rep,
                rep,
                label: format!("rep {rep}"),
                task: 0,
            })
            .collect()
    }

    /// Runs one job.
    pub fn run_job(&self, job: &Job) -> Result<Vec<Record>> {
        let cfg = TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas)?;
        let train_plant = build(Domain::Pendulum, &PlantConfig::default())?;
        // The same controller as the pendulum experiment's `bas/lspi` of this repetition.
        let train_seed = derive_seed(self.common.seed, "pendulum-train", &[job.rep as u64]);
        let test_seed = derive_seed(self.common.seed, "pendulum-test", &[job.rep as u64]);
        let trained = train_random(
            train_plant.as_ref(),
            &cfg,
            self.train_episodes,
            train_seed,
            &Silent,
        )?;
        let bits = cfg.problem.actions[0].bits as u32;
        let ctl = Controller::new(Policy::new_checked(&trained.blob)?);
        let mut out = Vec::new();
        for &noise in &self.noise_levels {
            let plant = build(
                Domain::Pendulum,
                &PlantConfig {
                    noise: Some(noise),
                    period: None,
                },
            )?;
            for k in 0..=bits {
                let budget = ctl.budget_for(k);
                let r = evaluate(
                    &trained,
                    plant.as_ref(),
                    self.common.test_episodes,
                    budget,
                    test_seed,
                )?;
                out.push(
                    Record::new(job, "anytime", &format!("bas/lspi @ {noise} N"), k as f64)
                        .with_report(&r)
                        .with("budget_cycles", budget as f64),
                );
            }
        }
        Ok(out)
    }

    /// Plots and headline.
    pub fn finish(
        &self,
        _records: &[Record],
        agg: &Aggregate,
        dir: &Path,
    ) -> Result<Vec<Headline>> {
        let n = self.common.reps;
        let chart = |metric: &str, title: String, y: &str, scale: f64| LineChart {
            title,
            x_label: "budget: binary decisions the search may make (bits resolved)".into(),
            y_label: y.into(),
            log_x: false,
            y_range: None,
            series: agg.ci_series("anytime", metric, scale),
        };
        plot::line_chart(
            &dir.join("return_vs_budget"),
            &chart(
                "return",
                format!("Anytime BAS (pendulum, LSPI): total reward vs budget ({n} reps, 95% CI)"),
                "total reward per test episode",
                1.0,
            ),
        )?;
        let mut c = chart(
            "success",
            format!("Anytime BAS (pendulum): success vs budget ({n} reps)"),
            "success rate (%)",
            100.0,
        );
        c.y_range = Some((-2.0, 102.0));
        plot::line_chart(&dir.join("success_vs_budget"), &c)?;
        plot::line_chart(
            &dir.join("force_vs_budget"),
            &chart(
                "abs_action",
                format!("Anytime BAS (pendulum): mean |F| vs budget ({n} reps)"),
                "mean |F| (N)",
                1.0,
            ),
        )?;
        let mut rows = Vec::new();
        for s in agg.series("anytime") {
            for (k, st) in agg.curve("anytime", &s, "success") {
                let ret = agg.stat("anytime", &s, k, "return");
                let cyc = agg
                    .stat("anytime", &s, k, "budget_cycles")
                    .map_or(0.0, |c| c.mean);
                rows.push(Headline::new(
                    format!("{s}: {k:.0} bits ({cyc:.0} cycles)"),
                    "not plotted",
                    format!(
                        "success {:.1}%, reward {}",
                        100.0 * st.mean,
                        mean_ci(ret, 1)
                    ),
                ));
            }
        }
        Ok(rows)
    }
}
