//! Section 5.2: the double integrator (Figure 3) and the cost of exhaustive search.
//!
//! Per repetition `r`, each controller learns with LSPI from the same random episodes
//! (`derive_seed(seed, "di-train", r)`; up to 200 steps from a uniform start in the
//! operating range) and is tested from (1, 0) for 200 steps. The plant has no noise and
//! the test start is fixed, so one test episode measures exactly what a hundred would;
//! the experiment runs one.
//!
//! Cost: for repetition 0 at the largest episode count, the BAS and exhaustive
//! controllers each make one decision at (1, 0) through the runtime with a cycle
//! counter; we record its policy queries, block (Q-value) evaluations and modelled
//! Cortex-M4F cycles.

use std::path::Path;

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use firmware_sim::plants::{build, Domain, PlantConfig};
use serde::{Deserialize, Serialize};

use super::stats::Aggregate;
use super::{
    derive_seed, deterministic_tests, evaluate_full, mean_ci, Headline, Job, Record, Repetitions,
};
use crate::error::Result;
use crate::plot::{self, LineChart};
use crate::progress::Silent;
use crate::{train_random, LearnerKind, TrainConfig};

/// Settings of the double-integrator experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Repetitions, test episodes, seed.
    pub common: Repetitions,
    /// Training episodes of the learning curves.
    pub curve_episodes: Vec<usize>,
    /// Controllers (LSPI).
    pub controllers: Vec<String>,
}

impl Protocol {
    /// The paper's protocol, or the quick preset.
    pub fn preset(quick: bool) -> Self {
        if quick {
            Protocol {
                common: Repetitions {
                    quick: true,
                    reps: 10,
                    test_episodes: 1,
                    seed: 0,
                },
                curve_episodes: vec![10, 30, 100, 300, 1000],
                controllers: ["bas", "discrete:3", "discrete:9", "exhaustive:256"]
                    .map(String::from)
                    .to_vec(),
            }
        } else {
            Protocol {
                common: Repetitions {
                    quick: false,
                    reps: 100,
                    test_episodes: 100,
                    seed: 0,
                },
                curve_episodes: vec![10, 20, 50, 100, 200, 500, 1000, 2000],
                controllers: [
                    "bas",
                    "discrete:3",
                    "discrete:5",
                    "discrete:9",
                    "exhaustive:256",
                ]
                .map(String::from)
                .to_vec(),
            }
        }
    }

    /// One job per (repetition, controller, episode count).
    pub fn jobs(&self) -> Vec<Job> {
        let per = self.controllers.len() * self.curve_episodes.len();
        let mut jobs = Vec::new();
        for rep in 0..self.common.reps {
            for task in 0..per {
                jobs.push(Job {
                    index: jobs.len(),
                    rep,
                    label: format!(
                        "rep {rep} {} {} episodes",
                        self.controllers[task / self.curve_episodes.len()],
                        self.curve_episodes[task % self.curve_episodes.len()]
                    ),
                    task,
                });
            }
        }
        jobs
    }

    /// Runs one job.
    pub fn run_job(&self, job: &Job) -> Result<Vec<Record>> {
        let ctl = &self.controllers[job.task / self.curve_episodes.len()];
        let episodes = self.curve_episodes[job.task % self.curve_episodes.len()];
        let (choice, algo) = super::parse_series(ctl, LearnerKind::Lspi)?;
        let cfg = TrainConfig::paper(Domain::DoubleIntegrator, algo, choice)?;
        let seed = derive_seed(self.common.seed, "di-train", &[job.rep as u64]);
        let plant = build(Domain::DoubleIntegrator, &PlantConfig::default())?;
        let trained = train_random(plant.as_ref(), &cfg, episodes, seed, &Silent)?;
        let tests = if deterministic_tests(plant.as_ref()) {
            1
        } else {
            self.common.test_episodes
        };
        let test_seed = derive_seed(self.common.seed, "di-test", &[job.rep as u64]);
        let r = evaluate_full(&trained, plant.as_ref(), tests, test_seed)?;
        let mut out = vec![Record::new(job, "learning", ctl, episodes as f64)
            .with_report(&r)
            .with("transitions", trained.report.transitions as f64)];
        let emax = self.curve_episodes.iter().copied().max().unwrap_or(0);
        if job.rep == 0 && episodes == emax {
            let policy = Policy::new_checked(&trained.blob)?;
            let blocks = policy.blocks() as f64;
            let features = policy.basis().features() as f64;
            let mut c = Controller::new(policy);
            let mut clock = SimCounter::new();
            let d = c.decide(&[1.0, 0.0], UNLIMITED, &mut clock)?;
            // BAS evaluates both blocks at each query; an exhaustive (or discrete)
            // controller evaluates its one block per candidate.
            let block_evals = match choice {
                crate::presets::ControllerChoice::Bas | crate::presets::ControllerChoice::Aam => {
                    d.queries as f64 * blocks
                }
                crate::presets::ControllerChoice::BasSeq => d.queries as f64 * 2.0,
                _ => d.queries as f64,
            };
            out.push(
                Record::new(job, "cost", ctl, 0.0)
                    .with("queries", d.queries as f64)
                    .with("block_evals", block_evals)
                    .with("weights", block_evals * features)
                    .with("cycles", clock.cycles() as f64)
                    .with("features", features)
                    .with("blocks", blocks),
            );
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
            x_label: "training episodes".into(),
            y_label: y.into(),
            log_x: true,
            y_range: None,
            series: agg.ci_series("learning", metric, scale),
        };
        plot::line_chart(
            &dir.join("learning_curves"),
            &chart(
                "return",
                format!("Double integrator (LSPI): total reward from (1, 0), 200 steps ({n} reps, 95% CI)"),
                "total reward",
                1.0,
            ),
        )?;
        let mut c = chart(
            "success",
            format!("Double integrator (LSPI): stayed in bounds 200 steps ({n} reps)"),
            "success rate (%)",
            100.0,
        );
        c.y_range = Some((-2.0, 102.0));
        plot::line_chart(&dir.join("learning_success"), &c)?;

        let emax = self.curve_episodes.iter().copied().max().unwrap_or(0) as f64;
        let mut rows = Vec::new();
        for ctl in &self.controllers {
            let paper = match ctl.as_str() {
                "bas" => "best; learns fastest",
                c if c.starts_with("exhaustive") => "works; below BAS, above discrete",
                _ => "below BAS",
            };
            rows.push(Headline::new(
                format!("total reward, {ctl}, {emax:.0} episodes"),
                paper,
                format!(
                    "{} (success {:.0}%)",
                    mean_ci(agg.stat("learning", ctl, emax, "return"), 2),
                    100.0
                        * agg
                            .stat("learning", ctl, emax, "success")
                            .map_or(f64::NAN, |s| s.mean)
                ),
            ));
        }
        for &e in &self.curve_episodes {
            if e == 100 {
                let cells: Vec<String> = self
                    .controllers
                    .iter()
                    .map(|c| {
                        format!(
                            "{c} {}",
                            mean_ci(agg.stat("learning", c, e as f64, "return"), 1)
                        )
                    })
                    .collect();
                rows.push(Headline::new(
                    "total reward at 100 episodes",
                    "BAS best",
                    cells.join("; "),
                ));
            }
        }
        let ex = self
            .controllers
            .iter()
            .find(|c| c.starts_with("exhaustive"));
        if let (Some(ex), true) = (ex, self.controllers.iter().any(|c| c == "bas")) {
            let get = |s: &str, m: &str| agg.stat("cost", s, 0.0, m).map(|s| s.mean);
            if let (Some(qb), Some(qe), Some(bb), Some(be), Some(cb), Some(ce)) = (
                get("bas", "queries"),
                get(ex, "queries"),
                get("bas", "block_evals"),
                get(ex, "block_evals"),
                get("bas", "cycles"),
                get(ex, "cycles"),
            ) {
                rows.push(Headline::new(
                    format!("cost {ex} / bas: Q-value (block) evaluations"),
                    "16-fold",
                    format!("{be:.0} / {bb:.0} = {:.1}x", be / bb),
                ));
                rows.push(Headline::new(
                    format!("cost {ex} / bas: policy queries (basis evaluations)"),
                    "-",
                    format!("{qe:.0} / {qb:.0} = {:.1}x", qe / qb),
                ));
                rows.push(Headline::new(
                    format!("cost {ex} / bas: modelled Cortex-M4F cycles"),
                    "-",
                    format!("{ce:.0} / {cb:.0} = {:.1}x", ce / cb),
                ));
            }
        }
        Ok(rows)
    }
}
