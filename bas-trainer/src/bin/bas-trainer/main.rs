//! `bas-trainer`: collect samples, learn BAS policies with LSPI and FQI, export blobs.
//!
//! Every error is one line on stderr (`error: ...`) and a non-zero exit status; long work
//! shows a progress bar on a terminal and stays quiet in pipes.

#![deny(unsafe_code)]

#[cfg(feature = "experiments")]
mod experiment;
#[cfg(feature = "experiments")]
mod plots;
mod report;
// The default build has no plotting stack: these commands then name the feature they need.
#[cfg(not(feature = "experiments"))]
#[path = "without_experiments.rs"]
mod experiment;
#[cfg(not(feature = "experiments"))]
use experiment as plots;

use std::path::PathBuf;
use std::process::ExitCode;

use bas_runtime::{ActionSpace, MathKernel, Policy, Skew};
use bas_trainer::logged::{self, Coverage, Logged};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::{paper_spec, Architecture, SettingError};
use bas_trainer::samples::{collect_with_progress, Columns, Samples};
use bas_trainer::{atomic, inspect, LearnerKind, Problem, Result, TrainConfig, TrainError};
use bas_trainer::{expand, export};
use clap::{Args, Parser, Subcommand};
use firmware_sim::plants::{build, Domain, Plant, PlantConfig};

/// Learn Binary Action Search policies (Pazis & Lagoudakis) and export them as blobs for
/// bas-runtime.
#[derive(Debug, Parser)]
#[command(name = "bas-trainer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per run: the size of the largest variant does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Subcommand)]
enum Command {
    /// Train the paper's pendulum BAS-LSPI and 3-action policies, run both in the closed
    /// loop and compare them with the paper's figures.
    Demo(DemoArgs),
    /// Collect random training episodes into a CSV file.
    Collect(CollectArgs),
    /// Learn a policy and write its blob.
    Train(TrainArgs),
    /// Print a problem spec to start from (the paper's, for --domain).
    #[command(alias = "init")]
    Spec(SpecArgs),
    /// Tell what a batch learner needs to know about logged transitions, before training.
    Check(CheckArgs),
    /// Expand environment samples into BAS's binary samples (section 3.2), as CSV.
    Expand(ExpandArgs),
    /// Print everything a policy blob holds.
    Inspect(InspectArgs),
    /// Walk a BAS policy's greedy search from the logged states: per level, the value
    /// chosen, its gap to the runner-up and the trees' noise on that gap.
    Diagnose(DiagnoseArgs),
    /// Write a policy blob as a C header (an aligned `const uint8_t` array, with the
    /// dimensions, ranges and variables as `#define`s and comments).
    Export(ExportArgs),
    /// Reproduce an experiment of the paper's section 5 (CSV, summary.json, plots).
    Experiment(experiment::ExperimentArgs),
    /// Combine the partial results of `experiment --shard K/N` runs.
    Merge(experiment::MergeArgs),
}

#[derive(Debug, Args)]
struct SpecArgs {
    /// The paper's problem: pendulum, double-integrator, car-on-hill or bicycle.
    #[arg(long, value_name = "D")]
    domain: String,
}

#[derive(Debug, Args)]
struct CheckArgs {
    /// The problem spec (TOML).
    #[arg(long, value_name = "FILE")]
    spec: PathBuf,
    /// Transitions CSV.
    #[arg(long, value_name = "FILE")]
    samples: PathBuf,
    /// Also draw each variable's coverage as a PNG histogram into this directory.
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct PlantArgs {
    /// Plant: pendulum, double-integrator, car-on-hill or bicycle.
    #[arg(long, value_name = "D")]
    domain: String,
    /// Half-width of the plant's uniform actuator noise [default: the plant's].
    #[arg(long, allow_negative_numbers = true)]
    noise: Option<f64>,
    /// Control period in seconds [default: the plant's; car-on-hill: 0.1 or 0.5].
    #[arg(long, allow_negative_numbers = true)]
    period: Option<f64>,
}

impl PlantArgs {
    fn domain(&self) -> Result<Domain> {
        Ok(self.domain.parse::<Domain>()?)
    }
    fn config(&self) -> PlantConfig {
        PlantConfig {
            noise: self.noise,
            period: self.period,
        }
    }
}

#[derive(Debug, Args)]
struct CollectArgs {
    #[command(flatten)]
    plant: PlantArgs,
    /// Number of random episodes.
    #[arg(long, allow_negative_numbers = true)]
    episodes: usize,
    /// Seed of the episodes' random streams.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// Draw actions from this controller's action set: bas, discrete:M, exhaustive:K, aam.
    #[arg(long, default_value = "bas")]
    controller: String,
    /// Resolution of BAS's action grid.
    #[arg(long, default_value_t = 8, allow_negative_numbers = true)]
    bits: u8,
    /// Output CSV.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct TrainArgs {
    /// The paper's problem (its spec in bas-trainer/specs/) and plant: pendulum,
    /// double-integrator, car-on-hill or bicycle ...
    #[arg(long, value_name = "D", conflicts_with = "spec")]
    domain: Option<String>,
    /// ... or your own problem spec (TOML), learned from --samples.
    #[arg(long, value_name = "FILE")]
    spec: Option<PathBuf>,
    /// Half-width of the plant's uniform actuator noise [default: the plant's].
    #[arg(long, allow_negative_numbers = true, requires = "domain")]
    noise: Option<f64>,
    /// Control period in seconds [default: the plant's; car-on-hill: 0.1 or 0.5].
    #[arg(long, allow_negative_numbers = true, requires = "domain")]
    period: Option<f64>,
    /// Learning algorithm: lspi, fqi (least squares) or fqi-trees (Extra-Trees)
    /// [default: the spec's].
    #[arg(long)]
    algo: Option<String>,
    /// Controller: bas, discrete:M, exhaustive:K or aam [default: the spec's].
    #[arg(long)]
    controller: Option<String>,
    /// Resolution in bits of every action variable [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    bits: Option<u8>,
    /// Train on this many fresh random episodes of the --domain plant ...
    #[arg(long, allow_negative_numbers = true, conflicts_with = "samples")]
    episodes: Option<usize>,
    /// ... seeded with this (also seeds tree building).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// ... or on the transitions of this CSV (from `collect`, or logged elsewhere).
    #[arg(long, value_name = "FILE")]
    samples: Option<PathBuf>,
    /// Discount factor [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    gamma: Option<f64>,
    /// Math kernel of an RBF grid: exact (libm) or fast (approximate exp) [default: the
    /// spec's].
    #[arg(long)]
    kernel: Option<String>,
    /// LSPI: most policy iterations [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    max_iterations: Option<usize>,
    /// LSPI and least-squares FQI: ridge added to the diagonal, per sample.
    #[arg(long, allow_negative_numbers = true)]
    ridge: Option<f64>,
    /// FQI: most iterations [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    fqi_iterations: Option<usize>,
    /// Extra-Trees: trees per decision block [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    trees: Option<usize>,
    /// Extra-Trees: smallest node that is split [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    n_min: Option<usize>,
    /// Largest policy blob in bytes, the flash it may take (`[deploy] max_blob_bytes`):
    /// trees are grown within it, and training fails, saying by how much, if the policy
    /// cannot fit [default: the spec's].
    #[arg(long, allow_negative_numbers = true)]
    max_blob_bytes: Option<usize>,
    /// Also learn from every sample's mirror image (-s, -a, r, -s'): twice the data from
    /// the same episodes, for plants symmetric under negation (pendulum, double
    /// integrator).
    #[arg(long)]
    mirror: bool,
    /// Print the training report as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Output blob.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct ExpandArgs {
    /// Transitions CSV (from `collect`).
    #[arg(long, value_name = "FILE")]
    samples: PathBuf,
    /// Resolution in bits of each action variable.
    #[arg(long, allow_negative_numbers = true)]
    bits: u8,
    /// Action range LO,HI; repeat once per action variable.
    #[arg(
        long,
        value_name = "LO,HI",
        allow_hyphen_values = true,
        required = true
    )]
    range: Vec<String>,
    /// Discount on the last decision of each search.
    #[arg(long, default_value_t = 0.95, allow_negative_numbers = true)]
    gamma: f64,
    /// Output CSV.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct ExportArgs {
    /// Policy blob.
    policy: PathBuf,
    /// Write a C header (the only format so far).
    #[arg(long)]
    c: bool,
    /// The problem spec the blob was trained from: names, units and bounds for the
    /// header's comments (checked against the blob).
    #[arg(long, value_name = "FILE")]
    spec: Option<PathBuf>,
    /// Prefix of the header's symbols (`policy_blob`, `POLICY_STATE_DIM`, ...).
    #[arg(long, default_value = "policy")]
    name: String,
    /// Output header.
    #[arg(short, long, value_name = "FILE")]
    out: PathBuf,
}

#[derive(Debug, Args)]
struct InspectArgs {
    /// Policy blob.
    policy: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct DiagnoseArgs {
    /// Policy blob (bas, bas-levels or bas-sequential).
    policy: PathBuf,
    /// The problem spec whose state columns the samples are read by.
    #[arg(long, value_name = "FILE")]
    spec: PathBuf,
    /// Transitions CSV: the search is walked from each row's state.
    #[arg(long, value_name = "FILE")]
    samples: PathBuf,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Args)]
struct DemoArgs {
    /// Directory for the two blobs.
    #[arg(long, default_value = "demo-out")]
    out: PathBuf,
    /// Random training episodes.
    #[arg(long, default_value_t = 1000, allow_negative_numbers = true)]
    episodes: usize,
    /// Test episodes of 3,000 steps per controller.
    #[arg(long, default_value_t = 100, allow_negative_numbers = true)]
    test_episodes: usize,
    /// Seed of training and testing.
    #[arg(long, default_value_t = 1, allow_negative_numbers = true)]
    seed: u64,
}

fn main() -> ExitCode {
    let cli: Cli = match bas_cli::parse(
        "demo, collect, train, spec, check, expand, inspect, export, experiment or merge",
    ) {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let result = match cli.command {
        Command::Demo(a) => demo(a),
        Command::Collect(a) => cmd_collect(a),
        Command::Train(a) => cmd_train(a),
        Command::Spec(a) => cmd_spec(a),
        Command::Check(a) => cmd_check(a),
        Command::Expand(a) => cmd_expand(a),
        Command::Inspect(a) => cmd_inspect(a),
        Command::Diagnose(a) => cmd_diagnose(a),
        Command::Export(a) => cmd_export(a),
        Command::Experiment(a) => experiment::run_experiment(&a),
        Command::Merge(a) => experiment::run_merge(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(2)
        }
    }
}

/// A progress bar on a terminal; indicatif draws nothing when stderr is not one.
pub(crate) struct Bar(indicatif::ProgressBar);

impl Bar {
    pub(crate) fn new(msg: &'static str) -> Bar {
        let pb = indicatif::ProgressBar::new(0);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{msg:>10} [{bar:30}] {pos}/{len} {elapsed}")
        {
            pb.set_style(style.progress_chars("=> "));
        }
        pb.set_message(msg);
        Bar(pb)
    }
    pub(crate) fn finish_and_clear(&self) {
        self.0.finish_and_clear();
    }
}

impl bas_trainer::Progress for Bar {
    fn start(&self, total: u64) {
        self.0.set_length(total);
    }
    fn advance(&self) {
        self.0.inc(1);
    }
}

/// The problem of `--domain` or `--spec`, with the flags' overrides applied.
fn train_config(a: &TrainArgs) -> Result<(TrainConfig, Option<Box<dyn Plant>>)> {
    let (mut problem, plant) = match (&a.domain, &a.spec) {
        (Some(d), _) => {
            let domain: Domain = d.parse()?;
            let plant = build(
                domain,
                &PlantConfig {
                    noise: a.noise,
                    period: a.period,
                },
            )?;
            (Problem::paper(domain), Some(plant))
        }
        (None, Some(path)) => (Problem::load(path)?, None),
        (None, None) => {
            return Err(TrainError::Config(
                "give --domain D (the paper's problem) or --spec FILE (your own)".into(),
            ))
        }
    };
    let flag = |name: &str, e: SettingError| -> TrainError {
        TrainError::Config(format!("--{name}: {e}"))
    };
    if let Some(algo) = &a.algo {
        let algo: LearnerKind = algo.parse().map_err(|e| flag("algo", e))?;
        if problem.learner.kind() != algo {
            problem.learner = bas_trainer::Learner::default_for(algo);
        }
    }
    if let Some(c) = &a.controller {
        problem.controller = c.parse::<ControllerChoice>()?;
    }
    if let Some(bits) = a.bits {
        problem.set_bits(bits);
    }
    if let Some(g) = a.gamma {
        problem.discount = g;
    }
    if let Some(k) = &a.kernel {
        let kernel = match k.as_str() {
            "exact" => MathKernel::Exact,
            "fast" => MathKernel::Fast,
            k => {
                return Err(TrainError::Config(format!(
                    "--kernel {k}: unknown math kernel (expected exact or fast)"
                )))
            }
        };
        match &mut problem.architecture {
            Architecture::Rbf { math, .. } => *math = kernel,
            _ => {
                return Err(TrainError::Config(format!(
                "--kernel {k}: the math kernel is an RBF grid's, and {}'s architecture is not one",
                problem.name
            )))
            }
        }
    }
    let learner = problem.learner.kind();
    let only = |name: &str, want: LearnerKind| -> Result<()> {
        if learner == want {
            Ok(())
        } else {
            Err(TrainError::Config(format!(
                "--{name} is a setting of {want}, but the learner is {learner}"
            )))
        }
    };
    if let Some(n) = a.max_iterations {
        only("max-iterations", LearnerKind::Lspi)?;
        problem.learner.set_iterations(n);
    }
    if let Some(n) = a.fqi_iterations {
        if learner == LearnerKind::Lspi {
            only("fqi-iterations", LearnerKind::Fqi)?;
        }
        problem.learner.set_iterations(n);
    }
    if let Some(r) = a.ridge {
        if learner == LearnerKind::FqiTrees {
            only("ridge", LearnerKind::Lspi)?;
        }
        problem.learner.set_ridge(r);
    }
    if a.trees.is_some() || a.n_min.is_some() {
        match &mut problem.architecture {
            Architecture::Trees { trees, n_min, .. } => {
                *trees = a.trees.unwrap_or(*trees);
                *n_min = a.n_min.unwrap_or(*n_min);
            }
            _ => {
                return Err(TrainError::Config(format!(
                    "--trees and --n-min are settings of a trees architecture, and {}'s is not one",
                    problem.name
                )))
            }
        }
    }
    if let Some(b) = a.max_blob_bytes {
        problem.deploy.max_blob_bytes = Some(bas_trainer::problem::Limit::At(b as u64));
    }
    // Flags name themselves; settings left as the spec gave them name the spec's key.
    problem.check().map_err(|e| {
        let key = e.setting.as_str();
        let flagged = [
            ("discount", a.gamma.is_some(), "gamma"),
            ("learner.kind", a.algo.is_some(), "algo"),
            (
                "learner.iterations",
                a.max_iterations.is_some() || a.fqi_iterations.is_some(),
                "iterations",
            ),
            ("learner.ridge", a.ridge.is_some(), "ridge"),
            ("architecture.trees", a.trees.is_some(), "trees"),
            ("architecture.n_min", a.n_min.is_some(), "n-min"),
            (
                "deploy.max_blob_bytes",
                a.max_blob_bytes.is_some(),
                "max-blob-bytes",
            ),
            ("controller", a.controller.is_some(), "controller"),
        ];
        match flagged.iter().find(|(k, given, _)| *given && *k == key) {
            Some((_, _, f)) => flag(f, e),
            None if key.ends_with(".bits") && a.bits.is_some() => flag("bits", e),
            None => TrainError::Setting(e),
        }
    })?;
    let mut cfg = TrainConfig::new(problem);
    cfg.seed = a.seed;
    cfg.mirror = a.mirror;
    if let Some(p) = &plant {
        if cfg.mirror && !p.mirror_symmetric() {
            return Err(TrainError::Config(format!(
                "--mirror: {} is not symmetric under negating state and action",
                p.name()
            )));
        }
    }
    Ok((cfg, plant))
}

fn cmd_collect(a: CollectArgs) -> Result<()> {
    if a.episodes == 0 {
        return Err(TrainError::Config("--episodes must be at least 1".into()));
    }
    let domain = a.plant.domain()?;
    let mut problem = Problem::paper(domain);
    problem.controller = a.controller.parse()?;
    problem.set_bits(a.bits);
    problem
        .check()
        .map_err(|e| TrainError::Config(format!("--bits: {e}")))?;
    let cfg = TrainConfig::new(problem);
    let plant = build(domain, &a.plant.config())?;
    let set = cfg.action_set()?;
    let pb = Bar::new("episodes");
    let samples = collect_with_progress(plant.as_ref(), a.episodes, &set, a.seed, &pb);
    pb.finish_and_clear();
    samples.save(&Columns::of(&cfg.problem), &a.out)?;
    eprintln!(
        "wrote {} transitions from {} episodes to {}",
        samples.rows.len(),
        a.episodes,
        a.out.display()
    );
    Ok(())
}

/// Reads `path` against `problem`, printing the reader's warnings.
fn read_logged(path: &std::path::Path, problem: &Problem) -> Result<Logged> {
    let logged = logged::read(path, &Columns::of(problem), Some(problem))?;
    for w in logged.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(logged)
}

fn cmd_train(a: TrainArgs) -> Result<()> {
    let (cfg, plant) = train_config(&a)?;
    let samples = match (&a.samples, a.episodes, &plant) {
        (Some(path), _, _) => read_logged(path, &cfg.problem)?.samples,
        (None, Some(0), _) => {
            return Err(TrainError::Config("--episodes must be at least 1".into()))
        }
        (None, Some(n), Some(plant)) => {
            let pb = Bar::new("episodes");
            let s = collect_with_progress(plant.as_ref(), n, &cfg.action_set()?, a.seed, &pb);
            pb.finish_and_clear();
            s
        }
        (None, Some(_), None) => {
            return Err(TrainError::Config(
                "--episodes needs a plant to run (--domain); with --spec, give --samples FILE"
                    .into(),
            ))
        }
        (None, None, _) => {
            return Err(TrainError::Config(
                "give --episodes N (fresh random episodes) or --samples FILE".into(),
            ))
        }
    };
    let pb = Bar::new(match cfg.problem.learner.kind() {
        LearnerKind::Lspi => "LSPI",
        _ => "FQI",
    });
    let trained = bas_trainer::train(&samples, &cfg, &pb)?;
    pb.finish_and_clear();
    for w in trained.report.warnings() {
        eprintln!("warning: {w}");
    }
    atomic::write(&a.out, &trained.blob)?;
    if a.json {
        let v = serde_json::json!({
            "out": a.out,
            "blob_bytes": trained.blob.len(),
            "report": trained.report,
        });
        println!("{v}");
    } else {
        let r = &trained.report;
        let how = match (&r.lspi, &r.fqi) {
            (Some(l), _) => format!(
                "LSPI {} iterations ({}), decisions changed per iteration {:?}",
                l.iterations,
                if l.converged {
                    "converged"
                } else {
                    "iteration cap"
                },
                l.changed
            ),
            (_, Some(f)) => {
                let agree: Vec<String> = f
                    .distilled_agreement
                    .iter()
                    .map(|a| format!("{:.0}%", 100.0 * a))
                    .collect();
                format!(
                    "FQI {} iterations ({}){}",
                    f.iterations,
                    if f.converged {
                        "converged"
                    } else {
                        "iteration cap"
                    },
                    if agree.is_empty() {
                        String::new()
                    } else {
                        format!(
                            ", the blocks choose as the distilled forest at each level: {}",
                            agree.join(" ")
                        )
                    }
                )
            }
            _ => String::new(),
        };
        eprintln!(
            "{} transitions, {} learning samples; {how}; wrote {} ({} bytes)",
            r.transitions,
            r.learning_samples,
            a.out.display(),
            trained.blob.len()
        );
    }
    Ok(())
}

fn cmd_spec(a: SpecArgs) -> Result<()> {
    let domain: Domain = a.domain.parse()?;
    print!("{}", paper_spec(domain).1);
    Ok(())
}

fn cmd_check(a: CheckArgs) -> Result<()> {
    let problem = Problem::load(&a.spec)?;
    let logged = read_logged(&a.samples, &problem)?;
    let cov = Coverage::of(&logged, &problem);
    if let Some(dir) = &a.plots {
        plots::coverage(dir, &cov)?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::json!({"coverage": cov, "ignored_columns": logged.ignored, "warnings": cov.warnings()})
        );
    } else {
        print!("{}", report::coverage(&a.samples, &logged, &cov));
    }
    for w in cov.warnings() {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn cmd_diagnose(a: DiagnoseArgs) -> Result<()> {
    let bytes = std::fs::read(&a.policy).map_err(|e| TrainError::io(&a.policy, e))?;
    let policy =
        bas_runtime::Policy::new_checked(&bytes).map_err(|e| TrainError::blob(&a.policy, e))?;
    let problem = Problem::load(&a.spec)?;
    let logged = read_logged(&a.samples, &problem)?;
    let states: Vec<Vec<f32>> = logged
        .samples
        .rows
        .iter()
        .map(|r| r.state.iter().map(|&x| x as f32).collect())
        .collect();
    let path = bas_trainer::diagnose::greedy_path(&policy, &states)?;
    if a.json {
        println!("{}", serde_json::json!(path));
    } else {
        print!("{}", report::greedy_path(&path));
    }
    Ok(())
}

fn parse_range(s: &str) -> Result<(f32, f32)> {
    let bad = || TrainError::Config(format!("--range {s}: expected LO,HI with LO < HI"));
    let (lo, hi) = s.split_once(',').ok_or_else(bad)?;
    let lo: f32 = lo.trim().parse().map_err(|_| bad())?;
    let hi: f32 = hi.trim().parse().map_err(|_| bad())?;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(bad());
    }
    Ok((lo, hi))
}

fn cmd_expand(a: ExpandArgs) -> Result<()> {
    if !(0.0..=1.0).contains(&a.gamma) {
        return Err(TrainError::Config(format!(
            "--gamma {}: must be in [0, 1]",
            a.gamma
        )));
    }
    let samples = Samples::load(&a.samples)?;
    if a.range.len() != samples.action_dim {
        return Err(TrainError::Config(format!(
            "the samples have {} action variables: give --range once for each",
            samples.action_dim
        )));
    }
    let mut spaces = Vec::new();
    for r in &a.range {
        let (lo, hi) = parse_range(r)?;
        spaces.push(
            ActionSpace::new(lo, hi, a.bits, Skew::Linear)
                .map_err(|e| TrainError::Config(format!("--bits {} --range {r}: {e}", a.bits)))?,
        );
    }
    let binary = expand::expand(&samples, &spaces, a.gamma);
    atomic::write_with(&a.out, |w| {
        expand::write_csv(&binary, samples.state_dim, &spaces, w)
    })?;
    eprintln!(
        "expanded {} transitions into {} binary samples in {}",
        samples.rows.len(),
        binary.len(),
        a.out.display()
    );
    Ok(())
}

fn read_blob(path: &PathBuf) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|e| TrainError::io(path, e))
}

fn cmd_export(a: ExportArgs) -> Result<()> {
    if !a.c {
        return Err(TrainError::Config(
            "give --c: a C header is the one export format".into(),
        ));
    }
    if !export::valid_name(&a.name) {
        return Err(TrainError::Config(format!(
            "--name {}: a C identifier (letters, digits, '_', not starting with a digit)",
            a.name
        )));
    }
    let blob = read_blob(&a.policy)?;
    let policy = Policy::new_checked(&blob).map_err(|e| TrainError::blob(&a.policy, e))?;
    let problem = match &a.spec {
        Some(path) => {
            let p = Problem::load(path)?;
            let names_fit = p.states.len() == policy.state_dim()
                && p.actions.len() == policy.actions().len()
                && p.name == policy.domain();
            if !names_fit {
                return Err(TrainError::Config(format!(
                    "--spec {}: problem {} with {} states and {} actions, but the blob is {} with {} and {}",
                    path.display(),
                    p.name,
                    p.states.len(),
                    p.actions.len(),
                    policy.domain(),
                    policy.state_dim(),
                    policy.actions().len()
                )));
            }
            Some(p)
        }
        None => None,
    };
    let source = a.policy.file_name().map_or_else(
        || a.policy.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    );
    let text = export::c_header(&blob, &policy, problem.as_ref(), &a.name, &source);
    atomic::write(&a.out, text.as_bytes())?;
    eprintln!(
        "wrote {} ({} bytes of blob as {}_blob)",
        a.out.display(),
        blob.len(),
        a.name
    );
    Ok(())
}

fn cmd_inspect(a: InspectArgs) -> Result<()> {
    let blob = read_blob(&a.policy)?;
    let policy = Policy::new_checked(&blob).map_err(|e| TrainError::blob(&a.policy, e))?;
    if a.json {
        println!("{}", inspect::to_json(&policy, blob.len()));
    } else {
        println!("{}", inspect::summary(&policy, blob.len()));
    }
    Ok(())
}

fn demo(a: DemoArgs) -> Result<()> {
    if a.episodes == 0 || a.test_episodes == 0 {
        return Err(TrainError::Config(
            "--episodes and --test-episodes must be at least 1".into(),
        ));
    }
    std::fs::create_dir_all(&a.out).map_err(|e| TrainError::io(&a.out, e))?;
    let started = std::time::Instant::now();
    let rows = bas_trainer::demo::run(&a.out, a.episodes, a.test_episodes, a.seed)?;
    println!(
        "Inverted pendulum, {} random training episodes, {} test episodes of 3,000 steps, [-10, 10] N noise",
        a.episodes, a.test_episodes
    );
    println!(
        "{:<22} {:>9} {:>12} {:>13} {:>14}",
        "controller", "balanced", "mean |F| N", "mean return", "paper |F| N"
    );
    for r in &rows {
        println!(
            "{:<22} {:>8.0}% {:>12.2} {:>13.1} {:>14}",
            r.name,
            100.0 * r.success_rate,
            r.mean_force,
            r.mean_return,
            r.paper_force
        );
    }
    println!(
        "blobs in {}; done in {:.1} s",
        a.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
