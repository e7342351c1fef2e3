//! The paper's experiments (section 5), reproducible with one command each.
//!
//! Every experiment is a fixed list of *jobs* (one unit of work: train one controller on
//! one repetition's samples and test it), each returning [`Record`]s. A run executes the
//! jobs in parallel (rayon; every job's seeds derive from `--seed`, the experiment and
//! the repetition only, so results do not depend on the thread count or order), then
//! *finishes*: aggregates the records over repetitions and writes CSV data, a
//! `summary.json` and PNG/SVG plots into `OUT/<experiment>/`, and returns the headline
//! table. `--shard K/N` runs only the repetitions `r` with `r % N == K - 1` and writes
//! their records to `OUT/<experiment>/partial-K-of-N.json`; [`shard::merge_partials`] reads the `N`
//! partials and finishes exactly as a single run does (a single run passes its records
//! through the same JSON round trip), so the outputs are byte for byte the same.
//!
//! The CLI exposes this as `bas-trainer experiment pendulum|double-integrator|
//! car-on-hill|anytime|bicycle|all --out DIR [--reps R] [--quick] [--shard K/N]` and
//! `bas-trainer merge DIR...`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use std::str::FromStr;

use bas_runtime::{Controller, Policy, UNLIMITED};
use firmware_sim::closed_loop::{run, LoopConfig, Report};
use firmware_sim::plants::Plant;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};
use crate::progress::{Progress, Silent};
use crate::Trained;

pub mod anytime;
pub mod bicycle;
pub mod car;
pub mod double_integrator;
pub mod pendulum;
pub mod shard;
pub mod stats;

pub use shard::Shard;

/// The experiments, in the paper's order, then its footnote's bicycle.
pub const NAMES: [&str; 5] = [
    "pendulum",
    "double-integrator",
    "car-on-hill",
    "anytime",
    "bicycle",
];

/// One result of one job: metrics of one controller (`series`) at one point `x` of a
/// sweep (`group`), for one repetition.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// Index of the job that produced it (records are kept in job order).
    pub job: usize,
    /// Repetition.
    pub rep: usize,
    /// Which sweep (e.g. `robustness`, `learning`).
    pub group: String,
    /// Which controller (e.g. `bas-lspi`, `discrete:3`).
    pub series: String,
    /// The swept value (noise level, training episodes, samples, bits).
    pub x: f64,
    /// Metrics; a metric that does not exist for this run (steps to a goal never
    /// reached) is absent rather than NaN.
    pub metrics: BTreeMap<String, f64>,
    /// An action histogram, where one was asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hist: Option<Vec<u64>>,
}

impl Record {
    /// A record with no metrics yet.
    pub fn new(job: &Job, group: &str, series: &str, x: f64) -> Self {
        Record {
            job: job.index,
            rep: job.rep,
            group: group.into(),
            series: series.into(),
            x,
            metrics: BTreeMap::new(),
            hist: None,
        }
    }

    /// Adds a metric (a non-finite value is left out).
    pub fn with(mut self, name: &str, v: f64) -> Self {
        if v.is_finite() {
            self.metrics.insert(name.into(), v);
        }
        self
    }

    /// The common metrics of a closed-loop report: `return` (mean total return per
    /// episode), `discounted_return`, `success` (fraction), `steps` (mean episode length),
    /// `abs_action` (mean |action| over all steps), `bits` (mean bits resolved).
    pub fn with_report(self, r: &Report) -> Self {
        self.with("return", r.mean_return)
            .with("discounted_return", r.mean_discounted_return)
            .with("success", r.success_rate)
            .with("steps", r.mean_steps)
            .with("abs_action", r.mean_abs_action[0])
            .with("bits", r.mean_bits_resolved)
    }
}

/// One unit of work.
#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// Its index in the experiment's job list.
    pub index: usize,
    /// Its repetition.
    pub rep: usize,
    /// What it does, for the progress bar and errors.
    pub label: String,
    /// Experiment-specific payload index (which controller / point).
    pub task: usize,
}

/// The settings of one experiment: what a partial result records so that `merge` can
/// check that all slices belong to the same sweep and rebuild the experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "experiment", rename_all = "kebab-case")]
pub enum Protocol {
    /// Section 5.1.
    Pendulum(pendulum::Protocol),
    /// Section 5.2.
    DoubleIntegrator(double_integrator::Protocol),
    /// Section 5.3.
    CarOnHill(car::Protocol),
    /// The anytime property (section 3.3).
    Anytime(anytime::Protocol),
    /// Footnote 1: bicycle balancing with two actions.
    Bicycle(bicycle::Protocol),
}

/// A row of a headline table: a quantity, the paper's value and ours.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Headline {
    /// What is compared.
    pub quantity: String,
    /// The paper's figure ("-" where the paper gives none).
    pub paper: String,
    /// Ours.
    pub ours: String,
}

impl Headline {
    /// A row.
    pub fn new(
        quantity: impl Into<String>,
        paper: impl Into<String>,
        ours: impl Into<String>,
    ) -> Self {
        Headline {
            quantity: quantity.into(),
            paper: paper.into(),
            ours: ours.into(),
        }
    }
}

/// Prints rows as an aligned table.
pub fn format_table(title: &str, rows: &[Headline]) -> String {
    let w0 = rows
        .iter()
        .map(|r| r.quantity.len())
        .max()
        .unwrap_or(0)
        .max(8);
    let w1 = rows.iter().map(|r| r.paper.len()).max().unwrap_or(0).max(5);
    let mut s = format!("== {title} ==\n");
    s += &format!("{:<w0$}  {:<w1$}  {}\n", "quantity", "paper", "ours");
    for r in rows {
        s += &format!("{:<w0$}  {:<w1$}  {}\n", r.quantity, r.paper, r.ours);
    }
    s
}

impl Protocol {
    /// The experiment's name.
    pub fn name(&self) -> &'static str {
        match self {
            Protocol::Pendulum(_) => "pendulum",
            Protocol::DoubleIntegrator(_) => "double-integrator",
            Protocol::CarOnHill(_) => "car-on-hill",
            Protocol::Anytime(_) => "anytime",
            Protocol::Bicycle(_) => "bicycle",
        }
    }

    /// The protocol of experiment `name`: the paper's, or the quick preset; then the
    /// overrides.
    pub fn of(
        name: &str,
        quick: bool,
        reps: Option<usize>,
        test_episodes: Option<usize>,
        seed: u64,
    ) -> Result<Self> {
        let mut p = match name {
            "pendulum" => Protocol::Pendulum(pendulum::Protocol::preset(quick)),
            "double-integrator" => {
                Protocol::DoubleIntegrator(double_integrator::Protocol::preset(quick))
            }
            "car-on-hill" | "car" => Protocol::CarOnHill(car::Protocol::preset(quick)),
            "anytime" => Protocol::Anytime(anytime::Protocol::preset(quick)),
            "bicycle" => Protocol::Bicycle(bicycle::Protocol::preset(quick)),
            other => {
                return Err(TrainError::Config(format!(
                    "unknown experiment '{other}' (expected pendulum, double-integrator, car-on-hill, anytime, bicycle or all)"
                )))
            }
        };
        let c = p.common_mut();
        if let Some(r) = reps {
            if r == 0 {
                return Err(TrainError::Config("--reps must be at least 1".into()));
            }
            c.reps = r;
        }
        if let Some(t) = test_episodes {
            if t == 0 {
                return Err(TrainError::Config(
                    "--test-episodes must be at least 1".into(),
                ));
            }
            c.test_episodes = t;
        }
        c.seed = seed;
        Ok(p)
    }

    /// The same protocol with every controller learning from its samples' mirror images;
    /// only the pendulum experiment has them (the car's hill is not symmetric, and the
    /// double integrator's and the anytime experiment's protocols stay the paper's).
    pub fn mirrored(self) -> Result<Self> {
        match self {
            Protocol::Pendulum(p) => {
                Ok(Protocol::Pendulum(pendulum::Protocol { mirror: true, ..p }))
            }
            other => Err(TrainError::Config(format!(
                "--mirror: only the pendulum experiment has it, not {}",
                other.name()
            ))),
        }
    }

    /// The bicycle's protocol with only `controllers` and, if given, other numbers of
    /// training `episodes`: its controllers differ in cost by an order of magnitude, so
    /// that the costly ones can run apart (each such run is merged with its own shards).
    pub fn bicycle_subset(self, controllers: &[String], episodes: &[usize]) -> Result<Self> {
        let Protocol::Bicycle(p) = self else {
            return Err(TrainError::Config(format!(
                "controllers and episodes: only the bicycle experiment takes them, not {}",
                self.name()
            )));
        };
        Ok(Protocol::Bicycle(p.subset(controllers, episodes)?))
    }

    /// Two sweeps of one experiment as one, where they differ in their controllers
    /// alone and share none: the bicycle's, run apart by `controllers`. `None` for any
    /// other pair.
    pub fn joined(&self, other: &Self) -> Option<Self> {
        match (self, other) {
            (Protocol::Bicycle(a), Protocol::Bicycle(b)) => a.joined(b).map(Protocol::Bicycle),
            _ => None,
        }
    }

    /// The index in [`Protocol::jobs`] of the job that wrote `r`, for the protocols that
    /// [`Protocol::joined`] makes; `None` for the others.
    pub fn job_of(&self, r: &Record) -> Option<usize> {
        match self {
            Protocol::Bicycle(p) => p.job_of(r),
            _ => None,
        }
    }

    /// Settings every experiment has.
    pub fn common(&self) -> &Repetitions {
        match self {
            Protocol::Pendulum(p) => &p.common,
            Protocol::DoubleIntegrator(p) => &p.common,
            Protocol::CarOnHill(p) => &p.common,
            Protocol::Anytime(p) => &p.common,
            Protocol::Bicycle(p) => &p.common,
        }
    }

    fn common_mut(&mut self) -> &mut Repetitions {
        match self {
            Protocol::Pendulum(p) => &mut p.common,
            Protocol::DoubleIntegrator(p) => &mut p.common,
            Protocol::CarOnHill(p) => &mut p.common,
            Protocol::Anytime(p) => &mut p.common,
            Protocol::Bicycle(p) => &mut p.common,
        }
    }

    /// The job list (all repetitions).
    pub fn jobs(&self) -> Vec<Job> {
        match self {
            Protocol::Pendulum(p) => p.jobs(),
            Protocol::DoubleIntegrator(p) => p.jobs(),
            Protocol::CarOnHill(p) => p.jobs(),
            Protocol::Anytime(p) => p.jobs(),
            Protocol::Bicycle(p) => p.jobs(),
        }
    }

    /// Runs one job.
    pub fn run_job(&self, job: &Job) -> Result<Vec<Record>> {
        match self {
            Protocol::Pendulum(p) => p.run_job(job),
            Protocol::DoubleIntegrator(p) => p.run_job(job),
            Protocol::CarOnHill(p) => p.run_job(job),
            Protocol::Anytime(p) => p.run_job(job),
            Protocol::Bicycle(p) => p.run_job(job),
        }
    }

    /// Aggregates all records, writes the outputs into `dir`, returns the headline rows.
    pub fn finish(&self, records: &[Record], dir: &Path) -> Result<Vec<Headline>> {
        std::fs::create_dir_all(dir).map_err(|e| TrainError::io(dir, e))?;
        let agg = stats::aggregate(records);
        write_records_csv(records, &dir.join("records.csv"))?;
        stats::write_curves_csv(&agg, &dir.join("curves.csv"))?;
        let rows = match self {
            Protocol::Pendulum(p) => p.finish(records, &agg, dir)?,
            Protocol::DoubleIntegrator(p) => p.finish(records, &agg, dir)?,
            Protocol::CarOnHill(p) => p.finish(records, &agg, dir)?,
            Protocol::Anytime(p) => p.finish(records, &agg, dir)?,
            Protocol::Bicycle(p) => p.finish(records, &agg, dir)?,
        };
        let summary = serde_json::json!({
            "protocol": self,
            "headline": rows,
            "curves": agg,
        });
        write_json(&dir.join("summary.json"), &summary)?;
        Ok(rows)
    }
}

/// Settings every experiment has.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Repetitions {
    /// Whether this is the quick preset.
    pub quick: bool,
    /// Repetitions (independent sample sets).
    pub reps: usize,
    /// Test episodes per controller and test condition.
    pub test_episodes: usize,
    /// Base seed.
    pub seed: u64,
}

/// A seed derived from the base seed, a tag and indices (SplitMix64 over the words), so
/// that every repetition and role gets its own independent stream.
pub fn derive_seed(base: u64, tag: &str, idx: &[u64]) -> u64 {
    fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    let mut h = mix(base);
    for b in tag.bytes() {
        h = mix(h ^ u64::from(b));
    }
    for &i in idx {
        h = mix(h ^ i);
    }
    h
}

/// Tests `trained` on `plant` in the closed loop through the runtime.
pub fn evaluate(
    trained: &Trained,
    plant: &dyn Plant,
    episodes: usize,
    budget_cycles: u32,
    seed: u64,
) -> Result<Report> {
    evaluate_with(
        trained,
        plant,
        &LoopConfig {
            episodes,
            budget_cycles,
            seed,
            ..LoopConfig::default()
        },
    )
}

/// Tests `trained` on `plant` in the closed loop through the runtime, as `config` says.
pub fn evaluate_with(trained: &Trained, plant: &dyn Plant, config: &LoopConfig) -> Result<Report> {
    let policy = Policy::new_checked(&trained.blob)?;
    let mut c = Controller::new(policy);
    run(plant, &mut c, config).map_err(TrainError::from)
}

/// [`evaluate`] with an unlimited budget.
pub fn evaluate_full(
    trained: &Trained,
    plant: &dyn Plant,
    episodes: usize,
    seed: u64,
) -> Result<Report> {
    evaluate(trained, plant, episodes, UNLIMITED, seed)
}

/// Runs `jobs` of `protocol` in parallel; records in job order.
pub fn run_jobs(protocol: &Protocol, jobs: &[Job], progress: &dyn Progress) -> Result<Vec<Record>> {
    progress.start(jobs.len() as u64);
    let out: Vec<Result<Vec<Record>>> = jobs
        .par_iter()
        .map(|j| {
            let r = protocol.run_job(j).map_err(|e| {
                TrainError::Job(format!(
                    "{} job {} ({}): {e}",
                    protocol.name(),
                    j.index,
                    j.label
                ))
            });
            progress.advance();
            r
        })
        .collect();
    let mut records = Vec::new();
    for r in out {
        records.extend(r?);
    }
    Ok(records)
}

/// Runs one experiment (all of it, or one shard) and returns its headline rows (empty
/// for a shard, which only writes its partial).
pub fn run_one(protocol: &Protocol, out: &Path, shard: Option<Shard>) -> Result<Vec<Headline>> {
    run_one_with(protocol, out, shard, &Silent)
}

/// [`run_one`], telling `progress` of every job done.
pub fn run_one_with(
    protocol: &Protocol,
    out: &Path,
    shard: Option<Shard>,
    progress: &dyn Progress,
) -> Result<Vec<Headline>> {
    let dir = out.join(protocol.name());
    std::fs::create_dir_all(&dir).map_err(|e| TrainError::io(&dir, e))?;
    let all = protocol.jobs();
    let jobs: Vec<Job> = match shard {
        Some(s) => all.into_iter().filter(|j| s.contains(j.rep)).collect(),
        None => all,
    };
    let records = run_jobs(protocol, &jobs, progress)?;
    match shard {
        Some(s) => {
            shard::write_partial(&dir, protocol, s, &records)?;
            Ok(vec![])
        }
        None => {
            // Kept as the one slice of one, so `merge` can redraw the outputs later.
            shard::write_partial(&dir, protocol, Shard { k: 1, n: 1 }, &records)?;
            // The same JSON round trip a merge goes through, so both give the same bytes.
            let text = serde_json::to_string(&records)
                .map_err(|e| TrainError::Config(format!("serialising records: {e}")))?;
            let records: Vec<Record> = serde_json::from_str(&text)
                .map_err(|e| TrainError::Config(format!("reading records back: {e}")))?;
            protocol.finish(&records, &dir)
        }
    }
}

/// Writes every record, one row per metric: `group,series,x,rep,metric,value`.
pub fn write_records_csv(records: &[Record], path: &Path) -> Result<()> {
    crate::atomic::write_with(path, |w| {
        let mut out = csv::Writer::from_writer(w);
        out.write_record(["group", "series", "x", "rep", "metric", "value"])?;
        for r in records {
            for (m, v) in &r.metrics {
                out.write_record([
                    r.group.as_str(),
                    r.series.as_str(),
                    &r.x.to_string(),
                    &r.rep.to_string(),
                    m,
                    &v.to_string(),
                ])?;
            }
        }
        out.flush()
    })
}

/// Writes pretty JSON atomically.
pub fn write_json(path: &Path, v: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(v)
        .map_err(|e| TrainError::Config(format!("serialising {}: {e}", path.display())))?;
    crate::atomic::write_with(path, |w| {
        w.write_all(text.as_bytes())?;
        w.write_all(b"\n")
    })
}

/// Formats `mean ± ci` with `prec` decimals.
pub fn mean_ci(s: Option<&stats::Stat>, prec: usize) -> String {
    match s {
        Some(s) if s.n > 1 => format!("{:.prec$} ± {:.prec$}", s.mean, s.ci95),
        Some(s) => format!("{:.prec$}", s.mean),
        None => "-".into(),
    }
}

impl fmt::Display for Protocol {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Protocol {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self> {
        Protocol::of(s, false, None, None, 0)
    }
}

/// Parses a series name `controller[/algo]` (e.g. `bas/fqi`, `discrete:3`).
pub fn parse_series(
    s: &str,
    default: crate::LearnerKind,
) -> Result<(crate::presets::ControllerChoice, crate::LearnerKind)> {
    match s.split_once('/') {
        Some((c, a)) => Ok((c.parse()?, a.parse()?)),
        None => Ok((s.parse()?, default)),
    }
}

/// Whether every test episode of `plant` is the same (no noise, fixed start): one
/// episode then measures exactly what a hundred would.
pub fn deterministic_tests(plant: &dyn Plant) -> bool {
    use rand::SeedableRng;
    let sd = plant.state_dim();
    let mut a = [0f64; firmware_sim::plants::MAX_PLANT_STATE];
    let mut b = [0f64; firmware_sim::plants::MAX_PLANT_STATE];
    plant.test_start(&mut rand_chacha::ChaCha8Rng::seed_from_u64(1), &mut a[..sd]);
    plant.test_start(&mut rand_chacha::ChaCha8Rng::seed_from_u64(2), &mut b[..sd]);
    if a != b {
        return false;
    }
    let act: Vec<f64> = (0..plant.action_dim())
        .map(|i| plant.action_range(i).1 * 0.3)
        .collect();
    let mut n1 = [0f64; firmware_sim::plants::MAX_PLANT_STATE];
    let mut n2 = [0f64; firmware_sim::plants::MAX_PLANT_STATE];
    plant.step(
        &a[..sd],
        &act,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(1),
        &mut n1[..sd],
    );
    plant.step(
        &a[..sd],
        &act,
        &mut rand_chacha::ChaCha8Rng::seed_from_u64(2),
        &mut n2[..sd],
    );
    n1 == n2
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bicycle() -> Protocol {
        Protocol::of("bicycle", false, None, None, 0).unwrap()
    }

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn bicycle_subset_keeps_the_named_controllers_and_sorted_episodes() {
        let p = bicycle()
            .bicycle_subset(&names(&["bas-distill", "axes"]), &[1_000, 100, 1_000])
            .unwrap();
        let Protocol::Bicycle(b) = &p else {
            panic!("not the bicycle")
        };
        assert_eq!(b.controllers, names(&["bas-distill", "axes"]));
        assert_eq!(b.episodes, vec![100, 1_000]);
        assert_eq!(b.jobs().len(), b.common.reps * 2 * 2);
        // Empty lists keep the defaults.
        let Protocol::Bicycle(d) = bicycle().bicycle_subset(&[], &[]).unwrap() else {
            panic!("not the bicycle")
        };
        assert_eq!(d.controllers, names(&bicycle::CONTROLLERS));
        assert_eq!(d.episodes, vec![100, 300, 1_000]);
    }

    #[test]
    fn bicycle_subset_refuses_what_it_cannot_run() {
        let err = |p: Protocol, c: &[&str], e: &[usize]| {
            p.bicycle_subset(&names(c), e).unwrap_err().to_string()
        };
        let unknown = err(bicycle(), &["axes", "nope"], &[]);
        assert!(unknown.starts_with("controllers: 'nope': "), "{unknown}");
        assert!(unknown.contains("bas-distill"), "{unknown}");
        assert!(err(bicycle(), &["axes", "axes"], &[]).contains("named twice"));
        assert!(err(bicycle(), &[], &[100, 0]).starts_with("episodes: "));
        let pendulum = Protocol::of("pendulum", true, None, None, 0).unwrap();
        assert!(err(pendulum, &["axes"], &[]).contains("not pendulum"));
    }
}
