//! Section 5.1: the inverted pendulum.
//!
//! Two sweeps per repetition `r` (samples from `derive_seed(seed, "pendulum-train", r)`,
//! the same random episodes for every controller, so the sets are nested in the
//! episode count; tests from `derive_seed(seed, "pendulum-test", r)`, the same test
//! episodes for every controller and noise level):
//!
//! - `robustness`: BAS and 3-action controllers, with LSPI and with FQI (least squares),
//!   trained on `train_episodes` random episodes under the paper's [-10, 10] N noise,
//!   each tested `test_episodes` times of up to 3,000 steps at every noise level. The
//!   10 N point gives the mean force magnitudes, the 10 N and 20 N points Figure 1's
//!   histograms (repetition 0's BAS-LSPI controller), the 20 N point the success rates.
//! - `learning` (Figure 2): total reward against training episodes for BAS, discrete
//!   controllers and the combined state-action approximator with exhaustive argmax,
//!   all with LSPI, tested at 10 N.

use std::path::Path;

use firmware_sim::closed_loop::Report;
use firmware_sim::plants::{build, Domain, Plant, PlantConfig};
use serde::{Deserialize, Serialize};

use super::stats::Aggregate;
use super::{derive_seed, evaluate_full, mean_ci, Headline, Job, Record, Repetitions};
use crate::error::Result;
use crate::plot::{self, HistPanel, LineChart};
use crate::progress::Silent;
use crate::{train_random, Learner, LearnerKind, TrainConfig, Trained};

/// Settings of the pendulum experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Protocol {
    /// Repetitions, test episodes, seed.
    pub common: Repetitions,
    /// Random training episodes of the robustness controllers.
    pub train_episodes: usize,
    /// Actuator noise during training (N, half-width).
    pub train_noise: f64,
    /// Test noise levels of the robustness sweep (N, half-width).
    pub noise_levels: Vec<f64>,
    /// Controllers of the robustness sweep, `controller/algo`.
    pub robustness: Vec<String>,
    /// Training episodes of the learning curves.
    pub curve_episodes: Vec<usize>,
    /// Controllers of the learning curves (all LSPI).
    pub curve_controllers: Vec<String>,
    /// FQI iterations (least squares; stops earlier when converged).
    pub fqi_iterations: usize,
    /// Every controller learns from its samples and their mirror images
    /// (`train --mirror`); off in the paper's protocol.
    #[serde(default)]
    pub mirror: bool,
}

impl Protocol {
    /// The paper's protocol, or the quick preset.
    pub fn preset(quick: bool) -> Self {
        let robustness = ["bas/lspi", "discrete:3/lspi", "bas/fqi", "discrete:3/fqi"]
            .map(String::from)
            .to_vec();
        if quick {
            Protocol {
                common: Repetitions {
                    quick: true,
                    reps: 4,
                    test_episodes: 10,
                    seed: 0,
                },
                train_episodes: 1000,
                train_noise: 10.0,
                noise_levels: vec![0.0, 10.0, 20.0, 30.0],
                robustness,
                curve_episodes: vec![20, 100, 1000],
                curve_controllers: [
                    "bas",
                    "discrete:3",
                    "discrete:9",
                    "exhaustive:3",
                    "exhaustive:9",
                ]
                .map(String::from)
                .to_vec(),
                fqi_iterations: 400,
                mirror: false,
            }
        } else {
            Protocol {
                common: Repetitions {
                    quick: false,
                    reps: 100,
                    test_episodes: 100,
                    seed: 0,
                },
                train_episodes: 1000,
                train_noise: 10.0,
                noise_levels: vec![0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0],
                robustness,
                curve_episodes: vec![10, 20, 50, 100, 200, 500, 1000],
                curve_controllers: [
                    "bas",
                    "discrete:3",
                    "discrete:5",
                    "discrete:9",
                    "discrete:17",
                    "exhaustive:3",
                    "exhaustive:5",
                    "exhaustive:9",
                    "exhaustive:17",
                ]
                .map(String::from)
                .to_vec(),
                fqi_iterations: 400,
                mirror: false,
            }
        }
    }

    /// One job per (repetition, robustness controller) and per (repetition, curve
    /// controller, episode count).
    pub fn jobs(&self) -> Vec<Job> {
        let per_rep =
            self.robustness.len() + self.curve_controllers.len() * self.curve_episodes.len();
        let mut jobs = Vec::new();
        for rep in 0..self.common.reps {
            for task in 0..per_rep {
                let label = if task < self.robustness.len() {
                    format!("rep {rep} robustness {}", self.robustness[task])
                } else {
                    let i = task - self.robustness.len();
                    format!(
                        "rep {rep} learning {} {} episodes",
                        self.curve_controllers[i / self.curve_episodes.len()],
                        self.curve_episodes[i % self.curve_episodes.len()]
                    )
                };
                jobs.push(Job {
                    index: jobs.len(),
                    rep,
                    label,
                    task,
                });
            }
        }
        jobs
    }

    fn config(&self, series: &str) -> Result<TrainConfig> {
        let (ctl, algo) = super::parse_series(series, LearnerKind::Lspi)?;
        let mut cfg = TrainConfig::paper(Domain::Pendulum, algo, ctl)?;
        if let Learner::Fqi(f) = &mut cfg.problem.learner {
            f.iterations = self.fqi_iterations;
        }
        cfg.mirror = self.mirror;
        Ok(cfg)
    }

    /// The plant the training episodes come from.
    fn training_plant(&self) -> Result<Box<dyn Plant>> {
        let config = PlantConfig {
            noise: Some(self.train_noise),
            period: None,
        };
        Ok(build(Domain::Pendulum, &config)?)
    }

    /// The protocol's test of `trained`: its test episodes on the pendulum under `noise` N.
    fn test(&self, trained: &Trained, noise: f64, seed: u64) -> Result<Report> {
        let config = PlantConfig {
            noise: Some(noise),
            period: None,
        };
        let plant = build(Domain::Pendulum, &config)?;
        evaluate_full(trained, plant.as_ref(), self.common.test_episodes, seed)
    }

    /// Runs one job.
    pub fn run_job(&self, job: &Job) -> Result<Vec<Record>> {
        let seed = self.common.seed;
        let train_seed = derive_seed(seed, "pendulum-train", &[job.rep as u64]);
        let test_seed = derive_seed(seed, "pendulum-test", &[job.rep as u64]);
        let plant = self.training_plant()?;
        let mut out = Vec::new();
        if job.task < self.robustness.len() {
            let series = &self.robustness[job.task];
            let cfg = self.config(series)?;
            let trained = train_random(
                plant.as_ref(),
                &cfg,
                self.train_episodes,
                train_seed,
                &Silent,
            )?;
            for &noise in &self.noise_levels {
                let r = self.test(&trained, noise, test_seed)?;
                let mut rec = Record::new(job, "robustness", series, noise).with_report(&r);
                if noise == 10.0 || noise == 20.0 {
                    rec.hist = Some(r.histogram[0].counts.clone());
                }
                out.push(rec);
            }
        } else {
            let i = job.task - self.robustness.len();
            let ctl = &self.curve_controllers[i / self.curve_episodes.len()];
            let episodes = self.curve_episodes[i % self.curve_episodes.len()];
            let cfg = self.config(ctl)?;
            let trained = train_random(plant.as_ref(), &cfg, episodes, train_seed, &Silent)?;
            let r = self.test(&trained, self.train_noise, test_seed)?;
            out.push(
                Record::new(job, "learning", ctl, episodes as f64)
                    .with_report(&r)
                    .with("transitions", trained.report.transitions as f64),
            );
        }
        Ok(out)
    }

    /// Plots and headline.
    pub fn finish(&self, records: &[Record], agg: &Aggregate, dir: &Path) -> Result<Vec<Headline>> {
        // Figure 1: repetition 0's BAS-LSPI force histograms at 10 N and 20 N.
        let edges: Vec<f64> = (0..=firmware_sim::closed_loop::HISTOGRAM_BINS)
            .map(|i| -50.0 + 100.0 * i as f64 / firmware_sim::closed_loop::HISTOGRAM_BINS as f64)
            .collect();
        let first = self.robustness.first().cloned().unwrap_or_default();
        let rep0 = records.iter().map(|r| r.rep).min().unwrap_or(0);
        let panels: Vec<HistPanel> = [10.0, 20.0]
            .iter()
            .filter_map(|&noise| {
                records
                    .iter()
                    .find(|r| r.group == "robustness" && r.series == first && r.x == noise && r.rep == rep0)
                    .and_then(|r| {
                        r.hist.as_ref().map(|h| HistPanel {
                            title: format!(
                                "{first}, rep {rep0}, [-{noise:.0}, {noise:.0}] N noise (mean |F| {:.2} N)",
                                r.metrics.get("abs_action").copied().unwrap_or(f64::NAN)
                            ),
                            edges: edges.clone(),
                            counts: h.clone(),
                        })
                    })
            })
            .collect();
        if !panels.is_empty() {
            plot::histograms(
                &dir.join("force_histograms"),
                &panels,
                "applied force F (N)",
            )?;
            let mut w = String::from("noise,bin_lo,bin_hi,count\n");
            for (p, noise) in panels.iter().zip([10, 20]) {
                for (b, c) in p.counts.iter().enumerate() {
                    w += &format!("{noise},{},{},{c}\n", p.edges[b], p.edges[b + 1]);
                }
            }
            crate::atomic::write(&dir.join("force_histograms.csv"), w.as_bytes())?;
        }
        let chart =
            |group: &str, metric: &str, title: &str, x: &str, y: &str, log_x: bool, scale: f64| {
                LineChart {
                    title: title.into(),
                    x_label: x.into(),
                    y_label: y.into(),
                    log_x,
                    y_range: None,
                    series: agg.ci_series(group, metric, scale),
                }
            };
        let n = self.common.reps;
        let mut c = chart(
            "robustness",
            "success",
            &format!(
                "Pendulum: success vs test noise (trained at 10 N; {n} reps, mean and 95% CI)"
            ),
            "actuator noise half-width (N)",
            "success rate (%)",
            false,
            100.0,
        );
        c.y_range = Some((-2.0, 102.0));
        plot::line_chart(&dir.join("robustness"), &c)?;
        plot::line_chart(
            &dir.join("force_vs_noise"),
            &chart(
                "robustness",
                "abs_action",
                &format!("Pendulum: mean |F| vs test noise ({n} reps)"),
                "actuator noise half-width (N)",
                "mean |F| (N)",
                false,
                1.0,
            ),
        )?;
        plot::line_chart(
            &dir.join("learning_curves"),
            &chart(
                "learning",
                "return",
                &format!("Pendulum (LSPI): total reward vs training episodes ({n} reps, 95% CI)"),
                "training episodes",
                "total reward per test episode",
                true,
                1.0,
            ),
        )?;
        let mut c = chart(
            "learning",
            "success",
            &format!("Pendulum (LSPI): balanced 3,000 steps vs training episodes ({n} reps)"),
            "training episodes",
            "success rate (%)",
            true,
            100.0,
        );
        c.y_range = Some((-2.0, 102.0));
        plot::line_chart(&dir.join("learning_success"), &c)?;

        // Headline.
        let pct = |s: Option<&super::stats::Stat>| match s {
            Some(s) => format!("{:.2}% ± {:.2}", 100.0 * s.mean, 100.0 * s.ci95),
            None => "-".into(),
        };
        let mut rows = Vec::new();
        let paper_force = [
            ("bas/lspi", "6.65 N"),
            ("bas/fqi", "6.53 N"),
            ("discrete:3/lspi", "17.91 N"),
            ("discrete:3/fqi", "20.09 N"),
        ];
        for (s, paper) in paper_force {
            if self.robustness.iter().any(|r| r == s) {
                rows.push(Headline::new(
                    format!("mean |F| at 10 N noise, {s}"),
                    paper,
                    format!(
                        "{} N",
                        mean_ci(agg.stat("robustness", s, 10.0, "abs_action"), 2)
                    ),
                ));
            }
        }
        for (s, paper) in [
            ("bas/lspi", "99.64%"),
            ("discrete:3/lspi", "39.49%"),
            ("bas/fqi", "-"),
            ("discrete:3/fqi", "-"),
        ] {
            if self.robustness.iter().any(|r| r == s) {
                rows.push(Headline::new(
                    format!("success at 20 N noise, {s}"),
                    paper,
                    pct(agg.stat("robustness", s, 20.0, "success")),
                ));
            }
        }
        for s in &self.robustness {
            rows.push(Headline::new(
                format!("success at 10 N noise, {s}"),
                if s.starts_with("bas") {
                    "~100% (balanced)"
                } else {
                    "-"
                },
                pct(agg.stat("robustness", s, 10.0, "success")),
            ));
        }
        let emax = self.curve_episodes.iter().copied().max().unwrap_or(0) as f64;
        let emin = self.curve_episodes.iter().copied().min().unwrap_or(0) as f64;
        for ctl in &self.curve_controllers {
            let paper = match ctl.as_str() {
                "bas" => "best of all; learns fastest",
                c if c.starts_with("exhaustive:") => {
                    let k: u32 = c[11..].parse().unwrap_or(0);
                    if k > 5 {
                        "cannot balance (> 5 actions)"
                    } else {
                        "-"
                    }
                }
                "discrete:3" => "worst of the discrete",
                _ => "more actions: better",
            };
            rows.push(Headline::new(
                format!("reward / success, {ctl}, {emax:.0} episodes"),
                paper,
                format!(
                    "{} / {}",
                    mean_ci(agg.stat("learning", ctl, emax, "return"), 1),
                    pct(agg.stat("learning", ctl, emax, "success"))
                ),
            ));
        }
        if let Some(s) = agg.stat("learning", "bas", emin, "success") {
            rows.push(Headline::new(
                format!("success, bas, {emin:.0} episodes"),
                "-",
                format!("{:.1}%", 100.0 * s.mean),
            ));
        }
        Ok(rows)
    }
}
