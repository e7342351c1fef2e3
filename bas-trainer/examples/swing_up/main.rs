//! Your own problem, end to end: the swing-up pendulum (Gymnasium `Pendulum-v1`'s physics,
//! `plant.rs`, observed as Gymnasium observes it: cos theta, sin theta, theta_dot) learned
//! by BAS-LSPI from random transitions and their mirror images and tested through the real
//! runtime in firmware-sim's closed loop. Only public API of bas-trainer, bas-runtime and
//! firmware-sim is used, as a crate outside this workspace would.
//!
//! ```sh
//! cargo run --release -p bas-trainer --example swing_up -- [EPISODES] [SEED] [OUT]
//! ```
//!
//! EPISODES random episodes of 200 steps (default 150: 30,000 transitions, and as many
//! mirror images), training seed
//! SEED (default 1), blob written to OUT (default `swing-up.bas`). The 100 test episodes
//! use seed `1_000_000 + SEED`, whose start states no training run of small seeds draws.
//!
//! For tuning, without touching the test: `SWING_UP_VALIDATION=N` replaces the test by N
//! validation episodes with loop seed `500_000 + SEED`; `SWING_UP_SPEC=FILE` reads the
//! spec from FILE instead of the compiled-in `swing-up.toml` (a spec with the two states
//! theta, theta_dot runs the angle plant `SwingUp`); `SWING_UP_MIRROR=0|1` turns the
//! mirror images off or on.

mod plant;

use std::path::PathBuf;
use std::time::Instant;

use bas_runtime::{Controller, Policy};
use bas_trainer::problem::{Architecture, InputLevels, Levels};
use bas_trainer::progress::Silent;
use bas_trainer::samples::collect;
use bas_trainer::{train, Problem, TrainConfig};
use firmware_sim::closed_loop::{hand_written, run, LoopConfig, Report};
use firmware_sim::plants::Plant;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The problem spec, compiled in so the example runs from any directory.
const SPEC: &str = include_str!("swing-up.toml");
/// Test episodes per controller.
const TEST_EPISODES: usize = 100;
/// Test seed = this + training seed: the test's ChaCha streams are never the training's.
const TEST_SEED_OFFSET: u64 = 1_000_000;
/// Validation seed = this + training seed (`SWING_UP_VALIDATION`): neither training's nor
/// the test's.
const VALIDATION_SEED_OFFSET: u64 = 500_000;
/// Learn from every transition's mirror image too (the plant is mirror-symmetric).
const MIRROR: bool = true;

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let episodes: usize = match args.first() {
        Some(s) => s.parse().map_err(|e| format!("EPISODES {s:?}: {e}"))?,
        None => 150,
    };
    let seed: u64 = match args.get(1) {
        Some(s) => s.parse().map_err(|e| format!("SEED {s:?}: {e}"))?,
        None => 1,
    };
    let out = PathBuf::from(args.get(2).map_or("swing-up.bas", String::as_str));

    let problem = match std::env::var("SWING_UP_SPEC") {
        Ok(file) => Problem::load(file.as_ref())?,
        Err(_) => Problem::from_toml(SPEC, "examples/swing_up/swing-up.toml")?,
    };
    // A spec over (cos theta, sin theta, theta_dot) is for Gymnasium's observation.
    let trig = problem.states.len() == 3;
    let plant: &dyn Plant = if trig {
        &plant::SwingUpTrig
    } else {
        &plant::SwingUp
    };
    let mut cfg = TrainConfig::new(problem);
    cfg.seed = seed;
    let mirror = match std::env::var("SWING_UP_MIRROR").as_deref() {
        Ok("0") => false,
        Ok("1") => true,
        _ => MIRROR,
    };
    let validation: Option<usize> = match std::env::var("SWING_UP_VALIDATION") {
        Ok(s) => Some(
            s.parse()
                .map_err(|e| format!("SWING_UP_VALIDATION {s:?}: {e}"))?,
        ),
        Err(_) => None,
    };

    // Random torques uniformly on the 8-bit BAS grid, then the section 3.2 expansion
    // and the spec's learner.
    let t0 = Instant::now();
    cfg.problem.check_plant(plant)?;
    let mut samples = collect(plant, episodes, &cfg.action_set()?, seed);
    if mirror {
        samples = if trig {
            plant::mirror_images(&samples)
        } else {
            samples.with_mirror_images()
        };
    }
    let trained = train(&samples, &cfg, &Silent)?;
    let train_time = t0.elapsed().as_secs_f64();
    for w in trained.report.warnings() {
        eprintln!("warning: {w}");
    }
    std::fs::write(&out, &trained.blob).map_err(|e| format!("{}: {e}", out.display()))?;

    // The blob as the firmware would load it, decided by the runtime's own search.
    let mut controller = Controller::new(Policy::new_checked(&trained.blob)?);
    let (label, test) = match validation {
        Some(n) => (
            "validation",
            LoopConfig {
                episodes: n,
                seed: VALIDATION_SEED_OFFSET + seed,
                ..LoopConfig::default()
            },
        ),
        None => (
            "test",
            LoopConfig {
                episodes: TEST_EPISODES,
                seed: TEST_SEED_OFFSET + seed,
                ..LoopConfig::default()
            },
        ),
    };
    let learned = run(plant, &mut controller, &test)?;
    // The baseline sees the same start states (same loop seed); its torques come from
    // their own seeded generator.
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (lo, hi) = (-plant::MAX_TORQUE as f32, plant::MAX_TORQUE as f32);
    let mut random = hand_written("random", move |_: &[f32], a: &mut [f32]| {
        a[0] = rng.random_range(lo..=hi);
    });
    let baseline = run(plant, &mut random, &test)?;

    let p = &cfg.problem;
    let binary = trained.report.learning_samples;
    println!("{}: BAS, {} bits per decision", p.name, p.actions[0].bits);
    println!(
        "data:          {episodes} random episodes x {} steps = {} transitions{} ({binary} binary samples)",
        plant::HORIZON,
        trained.report.transitions,
        if mirror { " with mirror images" } else { "" }
    );
    println!(
        "architecture:  {} ({} weights), discount {}",
        describe(p),
        trained.spec.weights.len(),
        p.discount
    );
    println!(
        "training:      {train_time:.1} s with {} ({})",
        p.learner.kind(),
        learner_summary(&trained.report)
    );
    println!(
        "blob:          {} bytes -> {}",
        trained.blob.len(),
        out.display()
    );
    println!(
        "{:<14} {} episodes of {} steps, seed {}",
        format!("{label}:"),
        test.episodes,
        learned.horizon,
        test.seed
    );
    print_result("BAS policy", &learned);
    print_result("random torque", &baseline);
    println!(
        "(success rate is meaningless here: nothing terminates, every episode runs its 200 steps)"
    );
    Ok(())
}

/// Mean episode return and the half-width of its normal 95% confidence interval.
fn mean_ci(r: &Report) -> (f64, f64) {
    let n = r.episodes.len() as f64;
    let mean = r.episodes.iter().map(|e| e.total_return).sum::<f64>() / n;
    let var = r
        .episodes
        .iter()
        .map(|e| (e.total_return - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0).max(1.0);
    (mean, 1.96 * (var / n).sqrt())
}

fn print_result(label: &str, r: &Report) {
    let (mean, ci) = mean_ci(r);
    let mut returns: Vec<f64> = r.episodes.iter().map(|e| e.total_return).collect();
    returns.sort_by(f64::total_cmp);
    let q = |p: f64| returns[((returns.len() - 1) as f64 * p).round() as usize];
    println!(
        "  {label:<14} mean return {mean:8.1} +- {ci:5.1} (95% CI), mean |u| {:.2} N m; \
         quartiles {:.0} / {:.0} / {:.0}, worst {:.0}",
        r.mean_abs_action[0],
        q(0.25),
        q(0.5),
        q(0.75),
        q(0.0)
    );
}

/// The architecture in one line: kernel, width and the grid per input.
fn describe(p: &Problem) -> String {
    match &p.architecture {
        Architecture::Rbf {
            kernel,
            sigma,
            constant,
            levels,
            ..
        } => {
            let grid: Vec<String> = p
                .input_names()
                .iter()
                .map(|name| {
                    let n = match levels {
                        Levels::Count(n) => InputLevels::Count(*n).positions().len(),
                        Levels::PerInput(m) => m.get(*name).map_or(3, |l| l.positions().len()),
                    };
                    format!("{name} {n}")
                })
                .collect();
            format!(
                "rbf {kernel:?} sigma {sigma}, levels {}{}",
                grid.join(" x "),
                if *constant { " + constant" } else { "" }
            )
        }
        other => format!("{other:?}"),
    }
}

fn learner_summary(r: &bas_trainer::train::TrainReport) -> String {
    if let Some(l) = &r.lspi {
        format!("{} iterations, converged: {}", l.iterations, l.converged)
    } else if let Some(f) = &r.fqi {
        format!("{} iterations, converged: {}", f.iterations, f.converged)
    } else {
        String::new()
    }
}
