//! Section 5.3: the car on the hill, FQI with Extra-Trees.
//!
//! Per repetition `r` and control period, each controller learns from `S` random
//! transitions: random episodes (uniform start over the state space, uniformly random
//! actions from the controller's action set, seeded by `derive_seed(seed, "car-train",
//! r, period)`) collected until at least `S` transitions exist, then cut to exactly `S`.
//! The sets are nested in `S`. The learned policy drives the car from (-0.5, 0) (no
//! noise: one test episode is exact) and we record whether and in how many steps it
//! reaches the goal.
//!
//! FQI must run long enough for the goal's reward to reach the start: with BAS every
//! environment step is `bits` binary decisions, and each FQI iteration propagates value
//! back by one decision, so BAS gets `bits * horizon` iterations and the discrete
//! controller `horizon`, where `horizon` (per period) bounds the steps to the goal we
//! can resolve.

use std::path::Path;

use firmware_sim::plants::{build, Domain, Plant, PlantConfig};
use serde::{Deserialize, Serialize};

use super::stats::{self, Aggregate, Stat};
use super::{derive_seed, deterministic_tests, evaluate_full, Headline, Job, Record, Repetitions};
use crate::error::Result;
use crate::plot::{self, LineChart};
use crate::presets::ControllerChoice;
use crate::problem::Architecture;
use crate::progress::Silent;
use crate::samples::{collect, ActionSet, Samples};
use crate::{train, LearnerKind, TrainConfig};

/// Settings of the car-on-the-hill experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Repetitions, test episodes, seed.
    pub common: Repetitions,
    /// Control periods (s) with the horizon (environment steps) FQI's iterations cover.
    pub periods: Vec<(f64, usize)>,
    /// Numbers of training transitions.
    pub samples: Vec<usize>,
    /// Controllers (`bas`, `discrete:2`).
    pub controllers: Vec<String>,
    /// Extra-Trees: number of trees.
    pub n_trees: usize,
    /// Extra-Trees: minimum samples to split.
    pub n_min: usize,
    /// Resolution of BAS.
    pub bits: u8,
}

impl Protocol {
    /// The default protocol, or the quick preset.
    pub fn preset(quick: bool) -> Self {
        if quick {
            Protocol {
                common: Repetitions {
                    quick: true,
                    reps: 4,
                    test_episodes: 1,
                    seed: 0,
                },
                periods: vec![(0.5, 20)],
                samples: vec![100, 300, 1000],
                controllers: vec!["bas".into(), "discrete:2".into()],
                n_trees: 10,
                n_min: 2,
                bits: 8,
            }
        } else {
            Protocol {
                common: Repetitions {
                    quick: false,
                    reps: 10,
                    test_episodes: 1,
                    seed: 0,
                },
                periods: vec![(0.1, 40), (0.5, 20)],
                samples: vec![100, 300, 1000, 3000, 10000],
                controllers: vec!["bas".into(), "discrete:2".into()],
                n_trees: 50,
                n_min: 2,
                bits: 8,
            }
        }
    }

    fn dims(&self) -> (usize, usize, usize) {
        (
            self.periods.len(),
            self.controllers.len(),
            self.samples.len(),
        )
    }

    /// One job per (repetition, period, controller, samples).
    pub fn jobs(&self) -> Vec<Job> {
        let (np, nc, ns) = self.dims();
        let mut jobs = Vec::new();
        for rep in 0..self.common.reps {
            for task in 0..np * nc * ns {
                let (p, c, s) = (task / (nc * ns), (task / ns) % nc, task % ns);
                jobs.push(Job {
                    index: jobs.len(),
                    rep,
                    label: format!(
                        "rep {rep} {} s {} {} samples",
                        self.periods[p].0, self.controllers[c], self.samples[s]
                    ),
                    task,
                });
            }
        }
        jobs
    }

    /// The series name of a controller at a period.
    pub fn series(ctl: &str, period: f64) -> String {
        format!("{ctl} @ {period} s")
    }

    /// FQI iterations for `ctl` at the period with `horizon` steps.
    pub fn iterations(&self, ctl: ControllerChoice, horizon: usize) -> usize {
        match ctl {
            ControllerChoice::Bas | ControllerChoice::BasSeq => horizon * self.bits as usize,
            _ => horizon,
        }
    }

    /// Runs one job.
    pub fn run_job(&self, job: &Job) -> Result<Vec<Record>> {
        let (_, nc, ns) = self.dims();
        let (p, c, s) = (job.task / (nc * ns), (job.task / ns) % nc, job.task % ns);
        let (period, horizon) = self.periods[p];
        let ctl = &self.controllers[c];
        let n = self.samples[s];
        let (choice, _) = super::parse_series(ctl, LearnerKind::FqiTrees)?;
        let mut cfg = TrainConfig::paper(Domain::CarOnHill, LearnerKind::FqiTrees, choice)?;
        let plant_config = PlantConfig {
            noise: None,
            period: Some(period),
        };
        cfg.problem.set_bits(self.bits);
        if let Architecture::Trees { trees, n_min, .. } = &mut cfg.problem.architecture {
            *trees = self.n_trees;
            *n_min = self.n_min;
        }
        cfg.problem
            .learner
            .set_iterations(self.iterations(choice, horizon));
        cfg.problem.check()?;
        cfg.seed = derive_seed(
            self.common.seed,
            "car-trees",
            &[job.rep as u64, p as u64, c as u64, s as u64],
        );
        let plant = build(Domain::CarOnHill, &plant_config)?;
        let set = cfg.action_set()?;
        let seed = derive_seed(self.common.seed, "car-train", &[job.rep as u64, p as u64]);
        let samples = collect_exactly(plant.as_ref(), &set, n, seed);
        let trained = train(&samples, &cfg, &Silent)?;
        let test = build(Domain::CarOnHill, &plant_config)?;
        let tests = if deterministic_tests(test.as_ref()) {
            1
        } else {
            self.common.test_episodes
        };
        let r = evaluate_full(
            &trained,
            test.as_ref(),
            tests,
            derive_seed(self.common.seed, "car-test", &[job.rep as u64]),
        )?;
        let mut rec = Record::new(job, "learning", &Self::series(ctl, period), n as f64)
            .with_report(&r)
            .with(
                "fqi_iterations",
                trained.report.fqi.as_ref().map_or(0, |f| f.iterations) as f64,
            );
        let goal_steps: Vec<f64> = r
            .episodes
            .iter()
            .filter(|e| e.success)
            .map(|e| e.steps as f64)
            .collect();
        if !goal_steps.is_empty() {
            rec = rec.with(
                "steps_to_goal",
                goal_steps.iter().sum::<f64>() / goal_steps.len() as f64,
            );
        }
        Ok(vec![rec])
    }

    /// Plots and headline.
    pub fn finish(&self, records: &[Record], agg: &Aggregate, dir: &Path) -> Result<Vec<Headline>> {
        let n = self.common.reps;
        let chart = |metric: &str, title: String, y: &str, scale: f64| LineChart {
            title,
            x_label: "training transitions".into(),
            y_label: y.into(),
            log_x: true,
            y_range: None,
            series: agg.ci_series("learning", metric, scale),
        };
        plot::line_chart(
            &dir.join("steps_to_goal"),
            &chart(
                "steps_to_goal",
                format!("Car on the hill (FQI, Extra-Trees): steps from (-0.5, 0) to the goal, successful runs ({n} reps)"),
                "steps to the goal",
                1.0,
            ),
        )?;
        let mut c = chart(
            "success",
            format!("Car on the hill: goal reached from (-0.5, 0) ({n} reps)"),
            "success rate (%)",
            100.0,
        );
        c.y_range = Some((-2.0, 102.0));
        plot::line_chart(&dir.join("success"), &c)?;

        let mut rows = Vec::new();
        let smax = self.samples.iter().copied().max().unwrap_or(0) as f64;
        for &(period, _) in &self.periods {
            for ctl in &self.controllers {
                let series = Self::series(ctl, period);
                let paper = match (ctl.as_str(), period) {
                    ("bas", p) if p < 0.3 => "20-45 steps (10,000 samples)",
                    (_, p) if p < 0.3 => "18-22 steps (10,000 samples)",
                    ("bas", _) => "3-6 steps",
                    _ => "frequently fails below 1,000 samples",
                };
                for &s in &self.samples {
                    if s as f64 != smax && !(period >= 0.3 && s < 1000) {
                        continue;
                    }
                    let steps: Vec<f64> = records
                        .iter()
                        .filter(|r| r.series == series && r.x == s as f64)
                        .filter_map(|r| r.metrics.get("steps_to_goal").copied())
                        .collect();
                    let succ = agg
                        .stat("learning", &series, s as f64, "success")
                        .map_or(f64::NAN, |s| s.mean);
                    let ours = match (Stat::of(&steps), stats::median(&steps)) {
                        // `{median}`: a half step (even count) is shown, not rounded away.
                        (Some(range), Some(median)) => format!(
                            "{:.0}-{:.0} steps, median {median} (success {:.0}%)",
                            range.min,
                            range.max,
                            100.0 * succ
                        ),
                        _ => format!("never reached the goal (success {:.0}%)", 100.0 * succ),
                    };
                    rows.push(Headline::new(format!("{series}, {s} samples"), paper, ours));
                }
            }
        }
        Ok(rows)
    }
}

/// Random episodes until at least `n` transitions, cut to exactly `n` (a prefix of the
/// same episode stream for every `n`).
pub fn collect_exactly(plant: &dyn Plant, set: &ActionSet, n: usize, seed: u64) -> Samples {
    let mut episodes = (n / 20).max(1);
    loop {
        let mut s = collect(plant, episodes, set, seed);
        if s.rows.len() >= n {
            s.rows.truncate(n);
            return s;
        }
        let per = (s.rows.len() as f64 / episodes as f64).max(1.0);
        episodes = (episodes * 2).max(((n as f64 / per) * 1.2) as usize + 1);
    }
}
