//! The paper's footnote 1: Randløv & Alstrøm's bicycle, balanced with two continuous
//! actions (handlebar torque and the rider's displacement).
//!
//! Per repetition `r` and controller, the controller learns from `E` random episodes
//! (upright starts, uniformly random actions from the controller's own action set, seeded
//! by `derive_seed(seed, "bicycle-train", r)`, so the sets are nested in `E`) and is
//! tested on `test_episodes` episodes of up to `horizon` steps with the plant's noise on
//! the displacement (the same test seeds for every controller). A test episode succeeds
//! when the bicycle is still up at the horizon.
//!
//! The controllers: BAS with joint decisions (section 3.3; 4 choices per query), BAS
//! searching one variable at a time (ADPRL 2011; 2 choices per query), the literature's 9
//! joint actions (`discrete:3`: T x d on {-2, 0, 2} x {-0.02, 0, 0.02}) and Lagoudakis &
//! Parr's 5 (`axes`: one variable at an end of its range, or neither), and `bas-distill`
//! and `bas-seq-distill`: the joint search's blocks per level, or the sequential search's
//! blocks, distilled from one forest over state and action (`learner.distill`). All learn by FQI with Extra-Trees (`specs/bicycle-trees.toml`;
//! LSPI over grids and polynomials did not balance). FQI runs `lookahead` environment
//! steps deep: that many iterations for the discrete controllers, for the distilled ones
//! (on their forest) and for `bas-levels` (one backward sweep over the search levels per
//! iteration, with sibling targets), and that many per binary decision of a step for a
//! plain search (`bas`, `bas-seq`).

use std::path::Path;

use bas_runtime::UNLIMITED;
use firmware_sim::closed_loop::{LoopConfig, Report};
use firmware_sim::plants::{build, Domain, Plant, PlantConfig};
use serde::{Deserialize, Serialize};

use super::stats::Aggregate;
use super::{derive_seed, mean_ci, Headline, Job, Record, Repetitions};
use crate::error::{Result, TrainError};
use crate::plot::{self, LineChart};
use crate::presets::ControllerChoice;
use crate::problem::{Architecture, Problem};
use crate::progress::Silent;
use crate::{train_random, Learner, TrainConfig, Trained};

/// Settings of the bicycle experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Repetitions, test episodes, seed.
    pub common: Repetitions,
    /// Numbers of random training episodes.
    pub episodes: Vec<usize>,
    /// Controllers (`bas`, `bas-levels`, `bas-seq`, `bas-distill`, `bas-seq-distill`,
    /// `discrete:3`, `axes`).
    pub controllers: Vec<String>,
    /// Bits per action variable of the BAS controllers.
    pub bits: u8,
    /// Steps a test episode must last to count as balanced (0.01 s each).
    pub horizon: usize,
    /// Environment steps of lookahead FQI covers.
    pub lookahead: usize,
    /// Extra-Trees: trees per block.
    pub n_trees: usize,
    /// Extra-Trees: smallest node that is split.
    pub n_min: usize,
}

/// The controllers of the default protocol and of the quick preset.
pub const CONTROLLERS: [&str; 6] = [
    "bas-levels",
    "bas-seq",
    "bas-distill",
    "bas-seq-distill",
    "discrete:3",
    "axes",
];

/// How one of the experiment's controllers is learned.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Variant {
    /// The controller kind of that name, learned by FQI with trees.
    Learned(ControllerChoice),
    /// `bas-distill` (`bas-levels`) and `bas-seq-distill` (`bas-seq`): the controller's
    /// blocks distilled from one forest over state and action (`learner.distill`).
    Distilled(ControllerChoice),
}

impl std::str::FromStr for Variant {
    type Err = TrainError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "bas-distill" => Ok(Variant::Distilled(ControllerChoice::BasLevels)),
            "bas-seq-distill" => Ok(Variant::Distilled(ControllerChoice::BasSeq)),
            _ => Ok(Variant::Learned(s.parse()?)),
        }
    }
}

/// The experiment's problem: the bicycle learned by FQI with Extra-Trees.
pub const SPEC: &str = include_str!("../../specs/bicycle-trees.toml");

impl Protocol {
    /// The default protocol, or the quick preset.
    pub fn preset(quick: bool) -> Self {
        let controllers = CONTROLLERS.map(String::from).to_vec();
        if quick {
            Protocol {
                common: Repetitions {
                    quick: true,
                    reps: 2,
                    test_episodes: 2,
                    seed: 0,
                },
                episodes: vec![20, 60],
                controllers,
                bits: 2,
                horizon: 500,
                lookahead: 10,
                n_trees: 3,
                n_min: 5,
            }
        } else {
            Protocol {
                common: Repetitions {
                    quick: false,
                    reps: 10,
                    test_episodes: 10,
                    seed: 0,
                },
                episodes: vec![100, 300, 1_000],
                controllers,
                bits: 4,
                horizon: firmware_sim::plants::bicycle::TEST_HORIZON,
                lookahead: 150,
                n_trees: 10,
                n_min: 5,
            }
        }
    }

    /// This protocol with only `controllers` and, if not empty, these numbers of training
    /// `episodes` (sorted, each once); empty lists keep the protocol's.
    pub fn subset(mut self, controllers: &[String], episodes: &[usize]) -> Result<Self> {
        for (i, c) in controllers.iter().enumerate() {
            if controllers[..i].contains(c) {
                return Err(TrainError::Config(format!(
                    "controllers: '{c}' is named twice"
                )));
            }
            self.config(c).map_err(|e| {
                TrainError::Config(format!(
                    "controllers: '{c}': {e}; the bicycle experiment's: {}",
                    CONTROLLERS.join(", ")
                ))
            })?;
        }
        if !controllers.is_empty() {
            self.controllers = controllers.to_vec();
        }
        if episodes.contains(&0) {
            return Err(TrainError::Config(
                "episodes: every number of training episodes must be at least 1".into(),
            ));
        }
        if !episodes.is_empty() {
            let mut e = episodes.to_vec();
            e.sort_unstable();
            e.dedup();
            self.episodes = e;
        }
        Ok(self)
    }

    /// Two sweeps that differ in their controllers alone, none in both, as one: this
    /// protocol's controllers, then `other`'s. `None` when anything else differs.
    pub fn joined(&self, other: &Self) -> Option<Self> {
        let same_settings = Protocol {
            controllers: other.controllers.clone(),
            ..self.clone()
        } == *other;
        if !same_settings
            || self
                .controllers
                .iter()
                .any(|c| other.controllers.contains(c))
        {
            return None;
        }
        let mut joined = self.clone();
        joined.controllers.extend(other.controllers.iter().cloned());
        Some(joined)
    }

    /// The index of the job that wrote `r` (its repetition, controller and episodes).
    pub fn job_of(&self, r: &Record) -> Option<usize> {
        let c = self.controllers.iter().position(|c| *c == r.series)?;
        let e = self.episodes.iter().position(|&e| e as f64 == r.x)?;
        (r.rep < self.common.reps).then(|| self.job_index(r.rep, c * self.episodes.len() + e))
    }

    /// Where [`Self::jobs`] puts repetition `rep`'s task `task`: repetition-major.
    fn job_index(&self, rep: usize, task: usize) -> usize {
        rep * self.controllers.len() * self.episodes.len() + task
    }

    /// One job per (repetition, controller, episodes).
    pub fn jobs(&self) -> Vec<Job> {
        let (nc, ne) = (self.controllers.len(), self.episodes.len());
        let mut jobs = Vec::new();
        for rep in 0..self.common.reps {
            for task in 0..nc * ne {
                let (c, e) = (task / ne, task % ne);
                jobs.push(Job {
                    index: self.job_index(rep, task),
                    rep,
                    label: format!(
                        "rep {rep} {} {} episodes",
                        self.controllers[c], self.episodes[e]
                    ),
                    task,
                });
            }
        }
        jobs
    }

    /// The problem `ctl` learns.
    pub fn config(&self, ctl: &str) -> Result<TrainConfig> {
        let mut problem = Problem::from_toml(SPEC, "specs/bicycle-trees.toml")?;
        let variant: Variant = ctl.parse()?;
        problem.controller = match variant {
            Variant::Learned(c) | Variant::Distilled(c) => c,
        };
        problem.set_bits(self.bits);
        if let Architecture::Trees { trees, n_min, .. } = &mut problem.architecture {
            *trees = self.n_trees;
            *n_min = self.n_min;
        }
        // FQI iterations per environment step of lookahead.
        let per_step = match variant {
            Variant::Learned(ControllerChoice::Bas) => usize::from(self.bits),
            Variant::Learned(ControllerChoice::BasSeq) => {
                usize::from(self.bits) * problem.actions.len()
            }
            _ => 1,
        };
        problem.learner.set_iterations(self.lookahead * per_step);
        if let Learner::FqiTrees(c) = &mut problem.learner {
            let distilled = matches!(variant, Variant::Distilled(_));
            c.distill = distilled;
            c.siblings = !distilled && problem.controller == ControllerChoice::BasLevels;
        }
        problem.check()?;
        Ok(TrainConfig::new(problem))
    }

    fn test(&self, trained: &Trained, plant: &dyn Plant, seed: u64) -> Result<Report> {
        super::evaluate_with(
            trained,
            plant,
            &LoopConfig {
                episodes: self.common.test_episodes,
                steps: Some(self.horizon),
                budget_cycles: UNLIMITED,
                seed,
                ..LoopConfig::default()
            },
        )
    }

    /// Runs one job.
    pub fn run_job(&self, job: &Job) -> Result<Vec<Record>> {
        let ne = self.episodes.len();
        let (ctl, episodes) = (
            &self.controllers[job.task / ne],
            self.episodes[job.task % ne],
        );
        let mut cfg = self.config(ctl)?;
        cfg.seed = derive_seed(self.common.seed, "bicycle-learn", &[job.rep as u64]);
        let plant = build(Domain::Bicycle, &PlantConfig::default())?;
        let train_seed = derive_seed(self.common.seed, "bicycle-train", &[job.rep as u64]);
        let trained = train_random(plant.as_ref(), &cfg, episodes, train_seed, &Silent)?;
        let test_seed = derive_seed(self.common.seed, "bicycle-test", &[job.rep as u64]);
        let r = self.test(&trained, plant.as_ref(), test_seed)?;
        Ok(vec![Record::new(job, "learning", ctl, episodes as f64)
            .with_report(&r)
            .with("abs_torque", r.mean_abs_action[0])
            .with("abs_displacement", r.mean_abs_action[1])
            .with("transitions", trained.report.transitions as f64)
            .with("blob_bytes", trained.blob.len() as f64)])
    }

    /// Plots and headline.
    pub fn finish(&self, records: &[Record], agg: &Aggregate, dir: &Path) -> Result<Vec<Headline>> {
        let n = self.common.reps;
        let secs = self.horizon as f64 / 100.0;
        let chart = |metric: &str, title: String, y: &str, scale: f64| LineChart {
            title,
            x_label: "random training episodes".into(),
            y_label: y.into(),
            log_x: true,
            y_range: None,
            series: agg.ci_series("learning", metric, scale),
        };
        let mut c = chart(
            "success",
            format!("Bicycle: test episodes balanced for {secs:.0} s ({n} training sets, 95% CI)"),
            "balanced (%)",
            100.0,
        );
        c.y_range = Some((-2.0, 102.0));
        plot::line_chart(&dir.join("success"), &c)?;
        plot::line_chart(
            &dir.join("steps"),
            &chart(
                "steps",
                format!(
                    "Bicycle: steps before falling or the {secs:.0} s horizon ({n} training sets)"
                ),
                "steps (0.01 s)",
                1.0,
            ),
        )?;
        plot::line_chart(
            &dir.join("torque"),
            &chart(
                "abs_torque",
                format!("Bicycle: mean |T| ({n} training sets)"),
                "mean |T| (N m)",
                1.0,
            ),
        )?;
        plot::line_chart(
            &dir.join("displacement"),
            &chart(
                "abs_displacement",
                format!("Bicycle: mean |d| ({n} training sets)"),
                "mean |d| (cm)",
                100.0,
            ),
        )?;

        let mut rows = Vec::new();
        for ctl in &self.controllers {
            for &e in &self.episodes {
                let stat = |m: &str| agg.stat("learning", ctl, e as f64, m);
                let sets_90 = records
                    .iter()
                    .filter(|r| r.series == *ctl && r.x == e as f64)
                    .filter(|r| r.metrics.get("success").is_some_and(|&s| s >= 0.9))
                    .count();
                let paper = if ctl.starts_with("bas") && e <= 1_000 {
                    "balances (footnote 1: from as few as 1,000 episodes)"
                } else {
                    "-"
                };
                rows.push(Headline::new(
                    format!("{ctl}, {e} episodes"),
                    paper,
                    format!(
                        "balanced {}% ({sets_90} of {n} sets >= 90%), steps {}, |T| {} N m, |d| {} cm",
                        mean_ci(stat("success").map(|s| scaled(s, 100.0)).as_ref(), 1),
                        mean_ci(stat("steps"), 0),
                        mean_ci(stat("abs_torque"), 3),
                        mean_ci(stat("abs_displacement").map(|s| scaled(s, 100.0)).as_ref(), 3),
                    ),
                ));
            }
        }
        Ok(rows)
    }
}

fn scaled(s: &super::stats::Stat, k: f64) -> super::stats::Stat {
    super::stats::Stat {
        mean: s.mean * k,
        sd: s.sd * k,
        ci95: s.ci95 * k,
        min: s.min * k,
        max: s.max * k,
        n: s.n,
    }
}
