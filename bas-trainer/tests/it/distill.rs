//! Distilled BAS (`learner.distill`) on a two-step problem whose best actions are known:
//! actions on a 3-bit grid over [-1, 1]. At x = 0, a > 0 costs 0.5 and moves to x = 1,
//! a <= 0 costs 0.2 and ends the episode; at x = 1 every action ends it with reward
//! 1 - (a - 0.4)^2. With discount 0.9, going on is worth about 0.4 against -0.2, but only
//! once the value of x = 1 has been carried back: one iteration stops at x = 0.

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use bas_trainer::progress::Silent;
use bas_trainer::samples::{Samples, Transition};
use bas_trainer::{train, Learner, Problem, TrainConfig, TrainError};

const SPEC: &str = r#"
name = "two-steps"
discount = 0.9
controller = "bas"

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
n_min = 2

[learner]
kind = "fqi-trees"
distill = true
iterations = 2
"#;

fn problem(edit: impl FnOnce(&mut Problem)) -> Problem {
    let mut p = Problem::from_toml(SPEC, "distill.rs").unwrap();
    edit(&mut p);
    p
}

fn grid() -> Vec<f64> {
    let t = TrainConfig::new(problem(|_| {})).template().unwrap();
    let space = t.policy().actions()[0];
    (0..space.levels())
        .map(|k| f64::from(space.grid_value(k)))
        .collect()
}

/// Every grid action at both states, twice over.
fn samples() -> Samples {
    let mut rows = Vec::new();
    let mut episode = 0;
    for _ in 0..2 {
        for &a in &grid() {
            let on = a > 0.0;
            rows.push(Transition {
                episode,
                step: 0,
                state: vec![0.0],
                action: vec![a],
                reward: if on { -0.5 } else { -0.2 },
                next: vec![if on { 1.0 } else { 0.0 }],
                terminal: !on,
                truncated: false,
            });
            rows.push(Transition {
                episode,
                step: 1,
                state: vec![1.0],
                action: vec![a],
                reward: 1.0 - (a - 0.4).powi(2),
                next: vec![1.0],
                terminal: true,
                truncated: false,
            });
            episode += 1;
        }
    }
    Samples {
        state_dim: 1,
        action_dim: 1,
        rows,
    }
}

fn fqi(p: &mut Problem) -> &mut bas_trainer::problem::FqiTreesConfig {
    match &mut p.learner {
        Learner::FqiTrees(c) => c,
        _ => unreachable!(),
    }
}

/// The trained policy's actions at x = 0 and x = 1.
fn decide(problem: Problem) -> [f32; 2] {
    let trained = train(&samples(), &TrainConfig::new(problem), &Silent).unwrap();
    // The blocks are fitted exactly here: every level chooses as the forest does.
    let agreement = &trained.report.fqi.as_ref().unwrap().distilled_agreement;
    assert_eq!(agreement, &vec![1.0; 3]);
    let mut ctl = Controller::new(Policy::new_checked(&trained.blob).unwrap());
    [0.0f32, 1.0].map(|x| {
        ctl.decide(&[x], UNLIMITED, &mut SimCounter::new())
            .unwrap()
            .action[0]
    })
}

#[test]
fn the_distilled_search_takes_the_forests_best_actions() {
    let near = grid()
        .into_iter()
        .min_by(|a, b| (a - 0.4).abs().total_cmp(&(b - 0.4).abs()))
        .unwrap() as f32;
    for controller in ["bas", "bas-levels", "bas-seq"] {
        let set = |p: &mut Problem| p.controller = controller.parse().unwrap();
        let [at0, at1] = decide(problem(set));
        assert!(at0 > 0.0, "{controller}: goes on at x = 0, took {at0}");
        assert_eq!(at1, near, "{controller}: at x = 1");
        // One iteration has not carried x = 1's value back yet: it stops.
        let [at0, _] = decide(problem(|p| {
            set(p);
            fqi(p).iterations = 1;
        }));
        assert!(at0 <= 0.0, "{controller}, 1 iteration: {at0}");
        // The double estimator learns the same best actions.
        let [at0, at1] = decide(problem(|p| {
            set(p);
            fqi(p).double = true;
        }));
        assert!(
            at0 > 0.0 && at1 == near,
            "{controller}, double: {at0} {at1}"
        );
    }
}

/// Two action variables on 2-bit grids, one terminal step from x = 0 with reward
/// `-(a - 0.4)^2 - (b + 0.6)^2`: every BAS search, joint or sequential, distilled from the
/// forest, takes the grid point nearest (0.4, -0.6).
#[test]
fn distillation_serves_the_joint_and_the_sequential_search_over_two_variables() {
    let spec = SPEC
        .replace("bits = 3", "bits = 2")
        .replace("iterations = 2", "iterations = 1")
        + r#"
[[actions]]
name = "b"
range = [-1.0, 1.0]
bits = 2
"#;
    let base = Problem::from_toml(&spec, "distill.rs").unwrap();
    let t = TrainConfig::new(base.clone()).template().unwrap();
    let values = |j: usize| -> Vec<f64> {
        let space = t.policy().actions()[j];
        (0..space.levels())
            .map(|k| f64::from(space.grid_value(k)))
            .collect()
    };
    let nearest = |grid: &[f64], x: f64| {
        grid.iter()
            .copied()
            .min_by(|p, q| (p - x).abs().total_cmp(&(q - x).abs()))
            .unwrap() as f32
    };
    let (ga, gb) = (values(0), values(1));
    let mut rows = Vec::new();
    for _ in 0..2 {
        for &a in &ga {
            for &b in &gb {
                rows.push(Transition {
                    episode: rows.len() as u32,
                    step: 0,
                    state: vec![0.0],
                    action: vec![a, b],
                    reward: -(a - 0.4).powi(2) - (b + 0.6).powi(2),
                    next: vec![0.0],
                    terminal: true,
                    truncated: false,
                });
            }
        }
    }
    let samples = Samples {
        state_dim: 1,
        action_dim: 2,
        rows,
    };
    for controller in ["bas", "bas-levels", "bas-seq"] {
        let mut p = base.clone();
        p.controller = controller.parse().unwrap();
        let trained = train(&samples, &TrainConfig::new(p), &Silent).unwrap();
        let agreement = &trained.report.fqi.as_ref().unwrap().distilled_agreement;
        assert!(
            agreement.iter().all(|&a| a == 1.0),
            "{controller}: {agreement:?}"
        );
        let policy = Policy::new_checked(&trained.blob).unwrap();
        // One per decision: 2 bits of joint decisions, or 2 bits of each variable in turn.
        let decisions = if controller == "bas-seq" { 4 } else { 2 };
        assert_eq!(agreement.len(), decisions, "{controller}");
        let mut ctl = Controller::new(policy);
        let d = ctl
            .decide(&[0.0], UNLIMITED, &mut SimCounter::new())
            .unwrap();
        assert_eq!(
            [d.action[0], d.action[1]],
            [nearest(&ga, 0.4), nearest(&gb, -0.6)],
            "{controller}"
        );
    }
}

#[test]
fn distill_is_refused_where_it_cannot_apply() {
    let refused = |p: Problem| match train(&samples(), &TrainConfig::new(p), &Silent) {
        Err(TrainError::Setting(e)) => e.setting,
        other => panic!("{:?}", other.map(|t| t.blob.len())),
    };
    assert_eq!(
        refused(problem(|p| p.controller = "discrete:3".parse().unwrap())),
        "learner.distill"
    );
    assert_eq!(
        refused(problem(|p| {
            p.controller = "bas-levels".parse().unwrap();
            fqi(p).siblings = true;
        })),
        "learner.siblings"
    );
    assert_eq!(
        refused(problem(|p| {
            p.controller = "bas-levels".parse().unwrap();
            fqi(p).backward = Some(true);
        })),
        "learner.backward"
    );
}
