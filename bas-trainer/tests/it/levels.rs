//! BAS with blocks per level (`bas-levels`), the backward sweep, sibling targets and the
//! double estimator, on a one-step problem whose best action is known: one state, actions
//! on a 3-bit grid over [-1, 1], reward -(a - 0.4)^2, every transition terminal. The best
//! grid action is the one nearest 0.4. A backward sweep carries the reward from the last
//! search level to the first within one iteration; the paper's order needs one iteration
//! per level.

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use bas_trainer::diagnose::{greedy_path, greedy_path_against, DiagnoseError};
use bas_trainer::progress::Silent;
use bas_trainer::samples::{Samples, Transition};
use bas_trainer::{train, Learner, Problem, TrainConfig, TrainError};

const SPEC: &str = r#"
name = "bandit"
discount = 0.9
controller = "bas-levels"

[[states]]
name = "x"
bounds = [0.0, 1.0]

[[actions]]
name = "a"
range = [-1.0, 1.0]
bits = 3

[architecture]
kind = "trees"
trees = 4

[learner]
kind = "fqi-trees"
iterations = 1

# The 12-byte trees, whose leaves are the targets' f32: the tests compare values to 1e-4.
[deploy]
max_blob_bytes = "unbounded"
"#;

/// Every grid action at three states, twice over.
fn bandit() -> Samples {
    let grid: Vec<f64> = {
        let p = TrainConfig::new(problem(|_| {})).template().unwrap();
        let space = p.policy().actions()[0];
        (0..space.levels())
            .map(|k| f64::from(space.grid_value(k)))
            .collect()
    };
    let mut rows = Vec::new();
    for (e, x) in [0.2, 0.5, 0.8, 0.2, 0.5, 0.8].into_iter().enumerate() {
        for &a in &grid {
            rows.push(Transition {
                episode: e as u32,
                step: 0,
                state: vec![x],
                action: vec![a],
                reward: -(a - 0.4).powi(2),
                next: vec![x],
                terminal: true,
                truncated: false,
            });
        }
    }
    Samples {
        state_dim: 1,
        action_dim: 1,
        rows,
    }
}

fn problem(edit: impl FnOnce(&mut Problem)) -> Problem {
    let mut p = Problem::from_toml(SPEC, "levels.rs").unwrap();
    edit(&mut p);
    p
}

/// The action the trained policy takes at each state, and the grid action nearest 0.4.
fn decide(problem: Problem) -> (Vec<f32>, f32) {
    let samples = bandit();
    let trained = train(&samples, &TrainConfig::new(problem), &Silent).unwrap();
    let policy = Policy::new_checked(&trained.blob).unwrap();
    let space = policy.actions()[0];
    let best = space.grid_value(space.nearest_index(0.4));
    let mut ctl = Controller::new(policy);
    let actions = [0.2f32, 0.5, 0.8]
        .iter()
        .map(|&x| {
            ctl.decide(&[x], UNLIMITED, &mut SimCounter::new())
                .unwrap()
                .action[0]
        })
        .collect();
    (actions, best)
}

fn fqi(p: &mut Problem) -> &mut bas_trainer::problem::FqiTreesConfig {
    match &mut p.learner {
        Learner::FqiTrees(c) => c,
        _ => unreachable!(),
    }
}

#[test]
fn one_backward_sweep_resolves_every_level() {
    for (siblings, double) in [(false, false), (true, false), (false, true), (true, true)] {
        let (actions, best) = decide(problem(|p| {
            fqi(p).siblings = siblings;
            fqi(p).double = double;
        }));
        assert!(
            actions.iter().all(|&a| a == best),
            "siblings {siblings} double {double}: {actions:?}, best {best}"
        );
    }
}

#[test]
fn without_the_sweep_one_iteration_informs_only_the_last_level() {
    // Every level above the last bootstraps from nothing: the search's first decisions
    // are ties, which go to "decrease", away from 0.4.
    let (actions, best) = decide(problem(|p| fqi(p).backward = Some(false)));
    assert!(actions.iter().all(|&a| a < 0.0), "{actions:?}");
    // With one iteration per level it gets there.
    let (actions, _) = decide(problem(|p| {
        fqi(p).backward = Some(false);
        fqi(p).iterations = 3;
    }));
    assert!(actions.iter().all(|&a| a == best), "{actions:?}");
}

#[test]
fn the_diagnosis_walks_the_controllers_path() {
    let p = problem(|p| fqi(p).siblings = true);
    let samples = bandit();
    let trained = train(&samples, &TrainConfig::new(p), &Silent).unwrap();
    let policy = Policy::new_checked(&trained.blob).unwrap();
    let states: Vec<Vec<f32>> = vec![vec![0.2], vec![0.5]];
    let report = greedy_path(&policy, &states).unwrap();
    assert_eq!(report.levels.len(), 3);
    // All states reach the same action: no spread. The values chosen are the reward of
    // the best action (all levels agree, being fitted exactly).
    assert!(report.action_spread[0].abs() < 1e-9);
    let best = -(0.4f64 - f64::from(policy.actions()[0].grid_value(5))).powi(2);
    for l in &report.levels {
        assert!((l.value - best).abs() < 1e-4, "{l:?} best {best}");
        assert!(l.gap > 0.0 && l.noise.is_some() && l.ties == 0.0, "{l:?}");
    }
    // Without the sweep, one iteration leaves the levels above the last untrained: their
    // blocks tie everywhere, and the diagnosis says so.
    let p = problem(|p| fqi(p).backward = Some(false));
    let untrained = train(&samples, &TrainConfig::new(p), &Silent).unwrap();
    let report = greedy_path(&Policy::new_checked(&untrained.blob).unwrap(), &states).unwrap();
    let ties: Vec<f64> = report.levels.iter().map(|l| l.ties).collect();
    assert_eq!(ties, [1.0, 1.0, 0.0]);
    assert_eq!(
        greedy_path(&policy, &[vec![0.1, 0.2]]).unwrap_err(),
        DiagnoseError::StateLength {
            got: 2,
            expected: 1
        }
    );
    assert_eq!(
        greedy_path(&policy, &[]).unwrap_err(),
        DiagnoseError::NoStates
    );
}

#[test]
fn the_diagnosis_judges_each_level_against_a_reference() {
    let p = problem(|p| fqi(p).siblings = true);
    let trained = train(&bandit(), &TrainConfig::new(p), &Silent).unwrap();
    let policy = Policy::new_checked(&trained.blob).unwrap();
    let states: Vec<Vec<f32>> = vec![vec![0.2], vec![0.5]];
    // The problem's own action value: every decision leads to the best action, loses
    // nothing, and the learned values are the reference's.
    let truth = |_: &[f32], a: &[f32]| -(f64::from(a[0]) - 0.4).powi(2);
    let report = greedy_path_against(&policy, &states, &truth).unwrap();
    for l in &report.levels {
        let r = l.reference.unwrap();
        assert_eq!(r.agrees, 1.0, "{l:?}");
        assert!(r.regret.abs() < 1e-12, "{l:?}");
        assert!(r.value_error.abs() < 1e-4, "{l:?}");
    }
    // A reference that wants the other end: the first decision ("increase") is wrong by
    // the best value below "decrease" less the best below "increase".
    let other = |_: &[f32], a: &[f32]| -(f64::from(a[0]) + 0.4).powi(2);
    let report = greedy_path_against(&policy, &states, &other).unwrap();
    let first = report.levels[0].reference.unwrap();
    let grid: Vec<f64> = {
        let space = policy.actions()[0];
        (0..space.levels())
            .map(|k| f64::from(space.grid_value(k)))
            .collect()
    };
    let best_of = |v: &[f64]| {
        v.iter()
            .map(|&a| -(a + 0.4f64).powi(2))
            .fold(f64::MIN, f64::max)
    };
    assert_eq!(first.agrees, 0.0);
    let regret = best_of(&grid[..4]) - best_of(&grid[4..]);
    assert!(
        (first.regret - regret).abs() < 1e-9,
        "{first:?} want {regret}"
    );
    assert!(greedy_path(&policy, &states).unwrap().levels[0]
        .reference
        .is_none());
}

#[test]
fn settings_that_cannot_apply_are_refused_by_name() {
    let refused = |p: Problem| match train(&bandit(), &TrainConfig::new(p), &Silent) {
        Err(TrainError::Setting(e)) => e.setting,
        other => panic!("{:?}", other.map(|t| t.blob.len())),
    };
    let bas = |p: &mut Problem| p.controller = "bas".parse().unwrap();
    assert_eq!(
        refused(problem(|p| {
            bas(p);
            fqi(p).backward = Some(true);
        })),
        "learner.backward"
    );
    assert_eq!(
        refused(problem(|p| {
            bas(p);
            fqi(p).siblings = true;
        })),
        "learner.siblings"
    );
    assert_eq!(
        refused(problem(|p| {
            fqi(p).double = true;
            if let bas_trainer::problem::Architecture::Trees { trees, .. } = &mut p.architecture {
                *trees = 1;
            }
        })),
        "architecture.trees"
    );
}
