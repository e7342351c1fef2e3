//! `bas-trainer`: collect samples, learn BAS policies with LSPI and FQI, export blobs.
//!
//! Every error is one line on stderr (`error: ...`) and a non-zero exit status; long work
//! shows a progress bar on a terminal and stays quiet in pipes.

#![deny(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use bas_runtime::{ActionSpace, MathKernel, Policy, Skew};
use bas_trainer::expand;
use bas_trainer::presets::ControllerChoice;
use bas_trainer::samples::{collect_with_progress, Samples};
use bas_trainer::{atomic, inspect, Algo, Result, TrainConfig, TrainError};
use clap::{Args, Parser, Subcommand};
use firmware_sim::plants::{Domain, PlantConfig};

/// Learn Binary Action Search policies (Pazis & Lagoudakis) and export them as blobs for
/// bas-runtime.
#[derive(Debug, Parser)]
#[command(name = "bas-trainer", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train the paper's pendulum BAS-LSPI and 3-action policies, run both in the closed
    /// loop and compare them with the paper's figures.
    Demo(DemoArgs),
    /// Collect random training episodes into a CSV file.
    Collect(CollectArgs),
    /// Learn a policy and write its blob.
    Train(TrainArgs),
    /// Expand environment samples into BAS's binary samples (section 3.2), as CSV.
    Expand(ExpandArgs),
    /// Print everything a policy blob holds.
    Inspect(InspectArgs),
    /// Reproduce an experiment of the paper's section 5 (CSV, summary.json, plots).
    Experiment(bas_trainer::experiment::ExperimentArgs),
    /// Combine the partial results of `experiment --shard K/N` runs.
    Merge(bas_trainer::experiment::MergeArgs),
}

#[derive(Debug, Args)]
struct PlantArgs {
    /// Plant: pendulum, double-integrator or car-on-hill.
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
    #[command(flatten)]
    plant: PlantArgs,
    /// Learning algorithm: lspi, fqi (least squares) or fqi-trees (Extra-Trees).
    #[arg(long, default_value = "lspi")]
    algo: String,
    /// Controller: bas, discrete:M, exhaustive:K or aam.
    #[arg(long, default_value = "bas")]
    controller: String,
    /// Resolution in bits of each action variable.
    #[arg(long, default_value_t = 8, allow_negative_numbers = true)]
    bits: u8,
    /// Train on this many fresh random episodes ...
    #[arg(long, allow_negative_numbers = true, conflicts_with = "samples")]
    episodes: Option<usize>,
    /// ... seeded with this (also seeds tree building).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    seed: u64,
    /// ... or on the transitions of this CSV (from `collect`).
    #[arg(long, value_name = "FILE")]
    samples: Option<PathBuf>,
    /// Discount factor [default: the plant's].
    #[arg(long, allow_negative_numbers = true)]
    gamma: Option<f64>,
    /// Math kernel of the basis functions: exact (libm) or fast (approximate exp).
    #[arg(long, default_value = "exact")]
    kernel: String,
    /// LSPI: most policy iterations.
    #[arg(long, default_value_t = 20, allow_negative_numbers = true)]
    max_iterations: usize,
    /// LSPI and least-squares FQI: ridge added to the diagonal, per sample.
    #[arg(long, default_value_t = bas_trainer::lspi::DEFAULT_RIDGE, allow_negative_numbers = true)]
    ridge: f64,
    /// FQI: most iterations.
    #[arg(long, allow_negative_numbers = true)]
    fqi_iterations: Option<usize>,
    /// Extra-Trees: trees per decision block.
    #[arg(long, default_value_t = 50, allow_negative_numbers = true)]
    trees: usize,
    /// Extra-Trees: smallest node that is split.
    #[arg(long, default_value_t = 2, allow_negative_numbers = true)]
    n_min: usize,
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
struct InspectArgs {
    /// Policy blob.
    policy: PathBuf,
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
    let cli: Cli = match firmware_sim::cli::parse(
        "demo, collect, train, expand, inspect, experiment or merge",
    ) {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let result = match cli.command {
        Command::Demo(a) => demo(a),
        Command::Collect(a) => cmd_collect(a),
        Command::Train(a) => cmd_train(a),
        Command::Expand(a) => cmd_expand(a),
        Command::Inspect(a) => cmd_inspect(a),
        Command::Experiment(a) => bas_trainer::experiment::run_experiment(&a),
        Command::Merge(a) => bas_trainer::experiment::run_merge(&a),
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
fn progress(msg: &'static str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(0);
    if let Ok(style) =
        indicatif::ProgressStyle::with_template("{msg:>10} [{bar:30}] {pos}/{len} {elapsed}")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(msg);
    pb
}

fn train_config(a: &TrainArgs) -> Result<TrainConfig> {
    let domain = a.plant.domain()?;
    let algo: Algo = a.algo.parse()?;
    let controller: ControllerChoice = a.controller.parse()?;
    let mut cfg = TrainConfig::new(domain, algo, controller);
    cfg.plant = a.plant.config();
    cfg.bits = a.bits;
    cfg.kernel = match a.kernel.as_str() {
        "exact" => MathKernel::Exact,
        "fast" => MathKernel::Fast,
        k => {
            return Err(TrainError::Config(format!(
                "unknown math kernel '{k}' (expected exact or fast)"
            )))
        }
    };
    cfg.gamma = a.gamma;
    if a.max_iterations == 0 {
        return Err(TrainError::Config(
            "--max-iterations must be at least 1".into(),
        ));
    }
    cfg.lspi.max_iterations = a.max_iterations;
    if !(a.ridge >= 0.0 && a.ridge.is_finite()) {
        return Err(TrainError::Config(format!(
            "--ridge {}: must be a finite number >= 0",
            a.ridge
        )));
    }
    cfg.lspi.ridge_per_sample = a.ridge;
    cfg.fqi.ridge_per_sample = a.ridge;
    if let Some(n) = a.fqi_iterations {
        if n == 0 {
            return Err(TrainError::Config(
                "--fqi-iterations must be at least 1".into(),
            ));
        }
        cfg.fqi.iterations = n;
    }
    if a.trees == 0 {
        return Err(TrainError::Config("--trees must be at least 1".into()));
    }
    if a.n_min < 2 {
        return Err(TrainError::Config("--n-min must be at least 2".into()));
    }
    cfg.trees.n_trees = a.trees;
    cfg.trees.n_min = a.n_min;
    cfg.seed = a.seed;
    cfg.mirror = a.mirror;
    // Check what can be checked before any work is done.
    let plant = cfg.build_plant()?;
    cfg.template(plant.as_ref())?;
    cfg.check_mirror(plant.as_ref())?;
    Ok(cfg)
}

fn cmd_collect(a: CollectArgs) -> Result<()> {
    if a.episodes == 0 {
        return Err(TrainError::Config("--episodes must be at least 1".into()));
    }
    let controller: ControllerChoice = a.controller.parse()?;
    let mut cfg = TrainConfig::new(a.plant.domain()?, Algo::Lspi, controller);
    cfg.plant = a.plant.config();
    cfg.bits = a.bits;
    let plant = cfg.build_plant()?;
    let set = cfg.action_set(plant.as_ref())?;
    let pb = progress("episodes");
    let samples = collect_with_progress(plant.as_ref(), a.episodes, &set, a.seed, &pb);
    pb.finish_and_clear();
    samples.save(&a.out)?;
    eprintln!(
        "wrote {} transitions from {} episodes to {}",
        samples.rows.len(),
        a.episodes,
        a.out.display()
    );
    Ok(())
}

fn cmd_train(a: TrainArgs) -> Result<()> {
    let cfg = train_config(&a)?;
    let samples = match (&a.samples, a.episodes) {
        (Some(path), _) => Samples::load(path)?,
        (None, Some(0)) => return Err(TrainError::Config("--episodes must be at least 1".into())),
        (None, Some(n)) => {
            let plant = cfg.build_plant()?;
            let pb = progress("episodes");
            let s = collect_with_progress(
                plant.as_ref(),
                n,
                &cfg.action_set(plant.as_ref())?,
                a.seed,
                &pb,
            );
            pb.finish_and_clear();
            s
        }
        (None, None) => {
            return Err(TrainError::Config(
                "give --episodes N (fresh random episodes) or --samples FILE".into(),
            ))
        }
    };
    let pb = progress(match cfg.algo {
        Algo::Lspi => "LSPI",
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
            (_, Some(f)) => format!(
                "FQI {} iterations ({})",
                f.iterations,
                if f.converged {
                    "converged"
                } else {
                    "iteration cap"
                }
            ),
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

fn cmd_inspect(a: InspectArgs) -> Result<()> {
    let blob = read_blob(&a.policy)?;
    let policy = Policy::new_checked(&blob)?;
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
