//! LSPI, least-squares FQI and the datasets they learn from, against answers worked out
//! by hand: a two-state chain whose Q* is known in closed form.
//!
//! States x = 0 and x = 1, actions -1 (left) and +1 (right), discount 1/2. From 0, left
//! stays at 0 and right moves to 1, both with reward 0; at 1 every action stays, with
//! reward 1. So Q*(1, any) = 1 / (1 - 1/2) = 2, Q*(0, right) = 2 / 2 = 1, and
//! Q*(0, left) = Q*(0, right) / 2 = 1/2. The basis (1, z) with z = 2x - 1 represents any
//! function of the two states exactly, so the learners must find Q* itself.

use bas_runtime::trainer_support::PolicyValues;
use bas_runtime::Policy;
use bas_trainer::progress::Silent;
use bas_trainer::samples::{Samples, Transition};
use bas_trainer::{train, Problem, TrainConfig};

const SPEC: &str = r#"
name = "chain"
discount = 0.5
controller = "discrete:2"

[[states]]
name = "x"
bounds = [0.0, 1.0]

[[actions]]
name = "a"
range = [-1.0, 1.0]
bits = 1

[architecture]
kind = "polynomial"
terms = [[0, 0], [1, 0]]

[learner]
kind = "lspi"
"#;

fn chain(copies: usize) -> Samples {
    let t = |x: f64, a: f64, r: f64, next: f64| Transition {
        episode: 0,
        step: 0,
        state: vec![x],
        action: vec![a],
        reward: r,
        next: vec![next],
        terminal: false,
        truncated: false,
    };
    let rows = (0..copies)
        .flat_map(|_| {
            [
                t(0.0, -1.0, 0.0, 0.0),
                t(0.0, 1.0, 0.0, 1.0),
                t(1.0, -1.0, 1.0, 1.0),
                t(1.0, 1.0, 1.0, 1.0),
            ]
        })
        .collect();
    Samples {
        state_dim: 1,
        action_dim: 1,
        rows,
    }
}

/// The learned Q of (x, action block), read through the runtime.
fn q(blob: &[u8], x: f32) -> [f32; 2] {
    let p = Policy::new_checked(blob).unwrap();
    let mut z = [0f32; 1];
    p.normalise(&[x], &mut z);
    let mut v = [0f32; 2];
    p.block_values(&z, &mut v);
    v
}

fn assert_q_star(blob: &[u8], tol: f32) {
    let (q0, q1) = (q(blob, 0.0), q(blob, 1.0));
    for (got, want) in [(q0[0], 0.5), (q0[1], 1.0), (q1[0], 2.0), (q1[1], 2.0)] {
        assert!((got - want).abs() <= tol, "Q {q0:?} {q1:?}");
    }
}

#[test]
fn lspi_finds_q_star_of_the_chain() {
    let problem = Problem::from_toml(SPEC, "chain.toml").unwrap();
    let trained = train(&chain(1), &TrainConfig::new(problem), &Silent).unwrap();
    assert_q_star(&trained.blob, 1e-4);
    let r = trained.report.lspi.unwrap();
    assert!(r.converged, "{r:?}");
    // The data's weight does not change the solution, only the ridge's share of it.
    let problem = Problem::from_toml(SPEC, "chain.toml").unwrap();
    let more = train(&chain(25), &TrainConfig::new(problem), &Silent).unwrap();
    assert_q_star(&more.blob, 1e-4);
}

#[test]
fn fqi_converges_to_q_star_at_the_discount_rate() {
    let text = SPEC.replace(
        "kind = \"lspi\"",
        "kind = \"fqi\"\niterations = 60\ntolerance = 0.0",
    );
    let problem = Problem::from_toml(&text, "chain.toml").unwrap();
    let trained = train(&chain(1), &TrainConfig::new(problem), &Silent).unwrap();
    // Each FQI iteration halves the distance to Q* (gamma = 1/2): 60 of them leave
    // nothing an f32 can show.
    assert_q_star(&trained.blob, 1e-5);
    // Three iterations from Q = 0 give the values of three backups, by hand:
    // Q1 = r: (0, 0 | 1, 1); Q2 = r + max Q1 / 2: (0, 1/2 | 3/2, 3/2);
    // Q3: (1/4, 3/4 | 7/4, 7/4).
    let text = SPEC.replace(
        "kind = \"lspi\"",
        "kind = \"fqi\"\niterations = 3\ntolerance = 0.0",
    );
    let problem = Problem::from_toml(&text, "chain.toml").unwrap();
    let three = train(&chain(1), &TrainConfig::new(problem), &Silent).unwrap();
    let (q0, q1) = (q(&three.blob, 0.0), q(&three.blob, 1.0));
    for (got, want) in [(q0[0], 0.25), (q0[1], 0.75), (q1[0], 1.75), (q1[1], 1.75)] {
        assert!((got - want).abs() <= 1e-5, "Q3 {q0:?} {q1:?}");
    }
}

#[test]
fn a_terminal_transition_bootstraps_nothing() {
    // Make state 1 absorbing with reward 1 once: Q*(0, right) = 1, Q*(0, left) = 1/2,
    // and Q(1, .) is whatever the data say: reward 1 and nothing after, so 1.
    let mut s = chain(1);
    for r in &mut s.rows {
        if r.state[0] == 1.0 {
            r.terminal = true;
        }
        if r.state[0] == 0.0 && r.action[0] == 1.0 {
            r.reward = 1.0;
            r.terminal = true;
        }
    }
    let problem = Problem::from_toml(SPEC, "chain.toml").unwrap();
    let trained = train(&s, &TrainConfig::new(problem), &Silent).unwrap();
    let (q0, q1) = (q(&trained.blob, 0.0), q(&trained.blob, 1.0));
    for (got, want) in [(q0[0], 0.5), (q0[1], 1.0), (q1[0], 1.0), (q1[1], 1.0)] {
        assert!((got - want).abs() <= 1e-4, "Q {q0:?} {q1:?}");
    }
}
