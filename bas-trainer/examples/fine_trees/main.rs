//! BAS with Extra-Trees at fine resolutions: the paper's scheme against per-level
//! backward sweeps (`bas-levels`) and the double estimator, on the swing-up pendulum
//! (`examples/swing_up/plant.rs`, Gymnasium's observation) and the car on the hill at
//! 0.1 s, over bits and training sets, every variant learning from the same samples.
//!
//! ```sh
//! cargo run --release -p bas-trainer --example fine_trees -- PROBLEM SCHEMES BITS SETS [key=value ...]
//! ```
//!
//! - PROBLEM: `swing-up` (random episodes of 200 steps; the test: 100 episodes from
//!   random starts, mean return) or `car` (0.1 s; uniform random starts; the test: one
//!   noiseless episode from (-0.5, 0), steps to the goal).
//! - SCHEMES, comma-separated: `plain` (the paper: one block pair, FQI), `double` (plain
//!   with the double estimator), `levels-forward` (a block pair per level, every level
//!   from the last iteration), `levels` (per level, swept backward), `levels-double`,
//!   `levels-siblings` (swept backward, each level fitted as the choices' mean plus each
//!   one's deviation, from targets for every choice), `distill` and `distill-levels`
//!   (`learner.distill`: FQI on one forest over state and torque, the blocks, one pair or
//!   one per level, fitted to it; `horizon` iterations), `distill-double` (`distill`
//!   with the double estimator on the forest), `grid-q` (no search: one forest over
//!   state and torque, maximised over the grid, `grid_q.rs`; swing-up only, tested on
//!   100 episodes of its own seeded starts).
//! - BITS, comma-separated (e.g. `1,2,3,4,6,8`); SETS: training sets `1..=SETS`, each
//!   its own samples and training seed.
//! - keys: `transitions` (swing-up 30000, car 10000), `trees` (10), `n_min` (swing-up 10,
//!   car 2), `horizon` (environment steps FQI must resolve: swing-up 30, car 40; the
//!   paper's scheme gets `bits x horizon` iterations, a backward sweep `horizon`),
//!   `first` (the first training set, 1: a long sweep runs in parts),
//!   `diagnose=1` (print the greedy path's levels for set `first`; on the swing-up also
//!   against its optimal action value by value iteration, `truth.rs`, and that value's
//!   own greedy return on the grid: the best any controller of this resolution can do).
//!
//! One line per (scheme, bits, set), then the mean and 95% CI per (scheme, bits). The
//! test episodes' seeds (`1_000_000 + set`) are never training's.

mod grid_q;
#[path = "../swing_up/plant.rs"]
#[allow(dead_code)] // the mirror images are the swing_up example's
mod plant;
mod truth;

use std::collections::BTreeMap;
use std::time::Instant;

use bas_runtime::{Controller, Policy};
use bas_trainer::diagnose::{greedy_path, greedy_path_against, PathReport};
use bas_trainer::experiment::car::collect_exactly;
use bas_trainer::experiment::evaluate_full;
use bas_trainer::experiment::stats::{self, Stat};
use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::{Architecture, Learner};
use bas_trainer::progress::Silent;
use bas_trainer::samples::{collect, Samples};
use bas_trainer::{train, Problem, TrainConfig};
use firmware_sim::closed_loop::{run, LoopConfig};
use firmware_sim::plants::{build, Domain, Plant, PlantConfig};

type Error = Box<dyn std::error::Error>;

/// Test seed = this + training set: never a training stream.
const TEST_SEED_OFFSET: u64 = 1_000_000;

/// The swing-up over Gymnasium's observation, learned by Extra-Trees.
const SWING_UP: &str = r#"
name = "swing-up"
discount = 0.95
controller = "bas"
[[states]]
name = "cos_theta"
bounds = [-1.0, 1.0]
[[states]]
name = "sin_theta"
bounds = [-1.0, 1.0]
[[states]]
name = "theta_dot"
bounds = [-8.0, 8.0]
[[actions]]
name = "torque"
range = [-2.0, 2.0]
bits = 8
[architecture]
kind = "trees"
[learner]
kind = "fqi-trees"
"#;

#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
enum Scheme {
    Plain,
    Double,
    LevelsForward,
    Levels,
    LevelsDouble,
    LevelsSiblings,
    Distill,
    DistillDouble,
    DistillLevels,
    GridQ,
}

impl Scheme {
    fn parse(s: &str) -> Result<Self, Error> {
        Ok(match s {
            "plain" => Scheme::Plain,
            "double" => Scheme::Double,
            "levels-forward" => Scheme::LevelsForward,
            "levels" => Scheme::Levels,
            "levels-double" => Scheme::LevelsDouble,
            "levels-siblings" => Scheme::LevelsSiblings,
            "distill" => Scheme::Distill,
            "distill-double" => Scheme::DistillDouble,
            "distill-levels" => Scheme::DistillLevels,
            "grid-q" => Scheme::GridQ,
            _ => return Err(format!("unknown scheme {s:?}").into()),
        })
    }

    fn name(self) -> &'static str {
        match self {
            Scheme::Plain => "plain",
            Scheme::Double => "double",
            Scheme::LevelsForward => "levels-forward",
            Scheme::Levels => "levels",
            Scheme::LevelsDouble => "levels-double",
            Scheme::LevelsSiblings => "levels-siblings",
            Scheme::Distill => "distill",
            Scheme::DistillDouble => "distill-double",
            Scheme::DistillLevels => "distill-levels",
            Scheme::GridQ => "grid-q",
        }
    }

    /// The scheme's controller, learner settings and iterations for `bits`.
    fn apply(self, problem: &mut Problem, bits: u8, horizon: usize) {
        let levels = !matches!(
            self,
            Scheme::Plain | Scheme::Double | Scheme::Distill | Scheme::DistillDouble
        );
        let distill = matches!(
            self,
            Scheme::Distill | Scheme::DistillDouble | Scheme::DistillLevels
        );
        problem.controller = if levels {
            ControllerChoice::BasLevels
        } else {
            ControllerChoice::Bas
        };
        let swept = matches!(
            self,
            Scheme::Levels | Scheme::LevelsDouble | Scheme::LevelsSiblings
        );
        if let Learner::FqiTrees(c) = &mut problem.learner {
            c.iterations = if swept || distill {
                horizon
            } else {
                horizon * usize::from(bits)
            };
            c.tolerance = 0.0;
            c.backward = (levels && !distill).then_some(swept);
            c.distill = distill;
            c.double = matches!(
                self,
                Scheme::Double | Scheme::LevelsDouble | Scheme::DistillDouble
            );
            c.siblings = self == Scheme::LevelsSiblings;
        }
    }
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [problem_name, schemes, bits, sets, rest @ ..] = args.as_slice() else {
        return Err("usage: fine_trees PROBLEM SCHEMES BITS SETS [key=value ...]".into());
    };
    let car = match problem_name.as_str() {
        "swing-up" => false,
        "car" => true,
        other => return Err(format!("unknown problem {other:?}: swing-up or car").into()),
    };
    let schemes: Vec<Scheme> = schemes
        .split(',')
        .map(Scheme::parse)
        .collect::<Result<_, _>>()?;
    let bits: Vec<u8> = bits
        .split(',')
        .map(|b| b.parse().map_err(|e| format!("BITS {b:?}: {e}")))
        .collect::<Result<_, _>>()?;
    let sets: u64 = sets.parse().map_err(|e| format!("SETS {sets:?}: {e}"))?;
    let mut keys: BTreeMap<String, usize> = BTreeMap::new();
    for kv in rest {
        let (k, v) = kv
            .split_once('=')
            .ok_or_else(|| format!("{kv:?}: expected key=value"))?;
        keys.insert(k.into(), v.parse().map_err(|e| format!("{kv:?}: {e}"))?);
    }
    let key = |k: &str, swing: usize, car_v: usize| {
        keys.get(k)
            .copied()
            .unwrap_or(if car { car_v } else { swing })
    };
    let transitions = key("transitions", 30_000, 10_000);
    let trees = key("trees", 10, 10);
    let n_min = key("n_min", 10, 2);
    let horizon = key("horizon", 30, 40);
    let diagnose = key("diagnose", 0, 0) != 0;
    // A long sweep can run in parts: sets `first..=SETS`, one line per set as it ends.
    let first = key("first", 1, 1) as u64;

    let car_config = PlantConfig {
        noise: None,
        period: Some(0.1),
    };
    let car_plant = build(Domain::CarOnHill, &car_config)?;
    let plant: &dyn Plant = if car {
        car_plant.as_ref()
    } else {
        &plant::SwingUpTrig
    };
    let mut base = if car {
        TrainConfig::paper(
            Domain::CarOnHill,
            bas_trainer::LearnerKind::FqiTrees,
            ControllerChoice::Bas,
        )?
    } else {
        TrainConfig::new(Problem::from_toml(SWING_UP, "fine_trees.rs")?)
    };
    if let Architecture::Trees {
        trees: t, n_min: m, ..
    } = &mut base.problem.architecture
    {
        *t = trees;
        *m = n_min;
    }
    println!(
        "{problem_name}: {transitions} transitions, {trees} trees, n_min {n_min}, horizon {horizon}"
    );
    // The swing-up's reference, solved once, when diagnosing.
    let reference = (diagnose && !car).then(|| {
        let t0 = Instant::now();
        let t = truth::Truth::solve();
        println!(
            "reference: value iteration, {} sweeps, {:.1} s",
            t.sweeps,
            t0.elapsed().as_secs_f64()
        );
        t
    });
    println!("scheme bits set score reached iterations train_s");
    let mut results: BTreeMap<(Scheme, u8), Vec<f64>> = BTreeMap::new();
    for set in first..=sets {
        for &b in &bits {
            let mut cfg0 = base.clone();
            cfg0.problem.set_bits(b);
            cfg0.seed = set;
            // Random actions on this resolution's grid; the same samples for every scheme.
            let action_set = cfg0.action_set()?;
            let samples: Samples = if car {
                collect_exactly(plant, &action_set, transitions, set)
            } else {
                collect(
                    plant,
                    transitions.div_ceil(plant::HORIZON),
                    &action_set,
                    set,
                )
            };
            for &scheme in &schemes {
                if scheme == Scheme::GridQ {
                    if car {
                        return Err("grid-q is for the swing-up only".into());
                    }
                    let params = cfg0.problem.tree_params().ok_or("not trees")?;
                    let template = cfg0.template()?;
                    let space = template.policy().actions()[0];
                    let grid: Vec<f64> = (0..space.levels())
                        .map(|k| f64::from(space.grid_value(k)))
                        .collect();
                    let t0 = Instant::now();
                    let forest =
                        grid_q::fqi(&samples, &grid, &params, horizon, plant::DISCOUNT, set)?;
                    let secs = t0.elapsed().as_secs_f64();
                    let score = grid_q::mean_return(&forest, &grid, 100, TEST_SEED_OFFSET + set);
                    println!("grid-q {b} {set} {score:.1} true {horizon} {secs:.1}");
                    results.entry((scheme, b)).or_default().push(score);
                    continue;
                }
                let mut cfg = cfg0.clone();
                scheme.apply(&mut cfg.problem, b, horizon);
                let t0 = Instant::now();
                let trained = train(&samples, &cfg, &Silent)?;
                let secs = t0.elapsed().as_secs_f64();
                let iterations = trained.report.fqi.as_ref().map_or(0, |f| f.iterations);
                if let Some(f) = trained.report.fqi.as_ref() {
                    if !f.distilled_agreement.is_empty() {
                        let a: Vec<String> = f
                            .distilled_agreement
                            .iter()
                            .map(|x| format!("{x:.2}"))
                            .collect();
                        println!("  blocks agree with the distilled forest: {}", a.join(" "));
                    }
                }
                let (score, reached) = if car {
                    let r = evaluate_full(&trained, plant, 1, set)?;
                    let e = &r.episodes[0];
                    (e.steps as f64, e.success)
                } else {
                    let mut ctl = Controller::new(Policy::new_checked(&trained.blob)?);
                    let test = LoopConfig {
                        episodes: 100,
                        seed: TEST_SEED_OFFSET + set,
                        ..LoopConfig::default()
                    };
                    let r = run(plant, &mut ctl, &test)?;
                    let mean = r.episodes.iter().map(|e| e.total_return).sum::<f64>()
                        / r.episodes.len() as f64;
                    (mean, true)
                };
                println!(
                    "{} {b} {set} {score:.1} {reached} {iterations} {secs:.1}",
                    scheme.name()
                );
                if diagnose && set == first {
                    print_path(&trained.blob, &samples, reference.as_ref())?;
                }
                results
                    .entry((scheme, b))
                    .or_default()
                    .push(if car && !reached { f64::NAN } else { score });
            }
        }
    }
    println!(
        "\nsummary: scheme bits n mean ci95 (car: runs reaching the goal, median steps and range)"
    );
    for ((scheme, b), v) in &results {
        if car {
            let mut ok: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            ok.sort_by(f64::total_cmp);
            let median = stats::median(&ok).unwrap_or(f64::NAN);
            println!(
                "{} {b} {} of {}: {median} ({}-{})",
                scheme.name(),
                ok.len(),
                v.len(),
                ok.first().copied().unwrap_or(f64::NAN),
                ok.last().copied().unwrap_or(f64::NAN)
            );
        } else {
            // The experiments' statistics: Student's t over the sets, as EXPERIMENTS.md reports.
            // One set has no interval: print "-" rather than Stat's zero width.
            if let Some(s) = Stat::of(v) {
                let ci = if s.n > 1 {
                    format!("{:.1}", s.ci95)
                } else {
                    "-".to_string()
                };
                println!("{} {b} {} {:.1} {ci}", scheme.name(), s.n, s.mean);
            }
        }
    }
    Ok(())
}

/// The greedy path's levels over the training states (at most 2,000 of them), against
/// the reference when there is one.
fn print_path(
    blob: &[u8],
    samples: &Samples,
    reference: Option<&truth::Truth>,
) -> Result<(), Error> {
    let policy = Policy::new_checked(blob)?;
    let states = samples.spread_states(2000);
    let report: PathReport = match reference {
        Some(t) => {
            // The example's state is (cos theta, sin theta, theta_dot).
            let q = |s: &[f32], a: &[f32]| {
                let theta = f64::from(s[1]).atan2(f64::from(s[0]));
                t.q(theta, f64::from(s[2]), f64::from(a[0]))
            };
            greedy_path_against(&policy, &states, &q)?
        }
        None => greedy_path(&policy, &states)?,
    };
    println!("  level value gap noise within_noise tied agrees regret value_error");
    for l in &report.levels {
        let r = l.reference.unwrap_or_default();
        println!(
            "  {} {:.3} {:.3} {:.3} {:.2} {:.2} {:.2} {:.3} {:.3}",
            l.level,
            l.value,
            l.gap,
            l.noise.unwrap_or(f64::NAN),
            l.within_noise.unwrap_or(f64::NAN),
            l.ties,
            r.agrees,
            r.regret,
            r.value_error
        );
    }
    println!("  action spread (0.29 uniform): {:?}", report.action_spread);
    if let Some(t) = reference {
        let grid: Vec<f64> = {
            let space = policy.actions()[0];
            (0..space.levels())
                .map(|k| f64::from(space.grid_value(k)))
                .collect()
        };
        println!(
            "  the reference's greedy policy on this grid: mean return {:.1} over 100 starts",
            reference_return(t, &grid)
        );
    }
    Ok(())
}

/// Mean return of the reference's greedy policy on `grid` over 100 episodes from the
/// test distribution (its own seeded starts; the plant is deterministic).
fn reference_return(t: &truth::Truth, grid: &[f64]) -> f64 {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(TEST_SEED_OFFSET);
    let mut total = 0.0;
    for _ in 0..100 {
        let mut s = [0.0; 3];
        plant::SwingUpTrig.test_start(&mut rng, &mut s);
        let (mut theta, mut speed) = (s[1].atan2(s[0]), s[2]);
        for _ in 0..plant::HORIZON {
            let u = t.best(theta, speed, grid);
            let (th, sp, r) = plant::physics(theta, speed, u);
            total += r;
            (theta, speed) = (plant::wrap_angle(th), sp);
        }
    }
    total / 100.0
}
