//! A two-state chain whose action values are known in closed form, for the unit tests
//! of the dataset code and the learners.
//!
//! States 0 and 1, actions -1 ("left") and +1 ("right"), deterministic: right moves to
//! (or stays in) state 1, left to state 0, and only staying in state 1 pays 1. With
//! discount `GAMMA` the optimal values are `Q(1, right) = 1 / (1 - GAMMA)`,
//! `Q(0, right) = GAMMA / (1 - GAMMA)` and `Q(., left) = GAMMA^2 / (1 - GAMMA)`.

#![allow(clippy::unwrap_used, clippy::indexing_slicing)]

use bas_runtime::trainer_support::PolicyValues;
use bas_runtime::Policy;

use crate::dataset::{discrete, input, LinearData, Template};
use crate::problem::Problem;
use crate::samples::{Samples, Transition};

/// The chain's discount.
pub const GAMMA: f64 = 0.9;

/// The chain as a problem spec with a discrete controller on {-1, +1}, the linear
/// polynomial (1, s) and the learner section `learner` (a TOML table body).
pub fn problem(architecture: &str, learner: &str) -> Problem {
    let toml = format!(
        "name = \"chain\"\ndiscount = {GAMMA}\ncontroller = \"discrete:2\"\n\
         [[states]]\nname = \"s\"\nbounds = [0.0, 1.0]\n\
         [[actions]]\nname = \"u\"\nrange = [-1.0, 1.0]\nbits = 1\n\
         [architecture]\n{architecture}\n[learner]\n{learner}\n"
    );
    Problem::from_toml(&toml, "chain.toml").unwrap()
}

/// The linear architecture of [`problem`]: (1, s).
pub const POLY: &str = "kind = \"polynomial\"\nterms = [[0, 0], [1, 0]]";

/// The chain's dynamics: `(next state, reward)`.
pub fn step(s: u8, right: bool) -> (u8, f64) {
    match (s, right) {
        (1, true) => (1, 1.0),
        (_, true) => (1, 0.0),
        (_, false) => (0, 0.0),
    }
}

/// Every (state, action) once, `copies` times over, in a fixed order.
pub fn samples(copies: usize) -> Samples {
    let mut rows = Vec::new();
    for c in 0..copies {
        for (i, (s, right)) in [(0, false), (0, true), (1, false), (1, true)]
            .into_iter()
            .enumerate()
        {
            let (next, reward) = step(s, right);
            rows.push(Transition {
                episode: c as u32,
                step: i as u32,
                state: vec![f64::from(s)],
                action: vec![if right { 1.0 } else { -1.0 }],
                reward,
                next: vec![f64::from(next)],
                terminal: false,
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

/// `Q_k(s, a)` after `k` steps of value iteration from `Q_0 = 0`.
pub fn q(k: usize, s: u8, right: bool) -> f64 {
    if k == 0 {
        return 0.0;
    }
    let (next, reward) = step(s, right);
    reward + GAMMA * q(k - 1, next, false).max(q(k - 1, next, true))
}

/// The optimal values in closed form: `[[Q(0, left), Q(0, right)], [Q(1, left), Q(1, right)]]`.
pub fn q_star() -> [[f64; 2]; 2] {
    let v1 = 1.0 / (1.0 - GAMMA);
    [[GAMMA * GAMMA * v1, GAMMA * v1], [GAMMA * GAMMA * v1, v1]]
}

/// The block values (left, right) that the policy `blob` computes at state `s`.
pub fn values(blob: &[u8], s: u8) -> [f64; 2] {
    let p = Policy::new_checked(blob).unwrap();
    let z = input(&p, &[f32::from(s)], &[]);
    let mut out = [0f32; 2];
    p.block_values(&z[..p.inputs()], &mut out);
    out.map(f64::from)
}

/// The chain's template under [`POLY`] and `learner`, and its discrete learning data from
/// every (state, action) once; with `terminal_last` the last transition is terminal.
pub fn linear_data(learner: &str, terminal_last: bool) -> (Template, LinearData) {
    let t = problem(POLY, learner).template().unwrap();
    let mut s = samples(1);
    s.rows[3].terminal = terminal_last;
    let d = discrete(&s, &t, GAMMA).unwrap();
    (t, d)
}

/// [`values`] at both states: `[[Q(0, left), Q(0, right)], [Q(1, left), Q(1, right)]]`.
pub fn table(blob: &[u8]) -> [[f64; 2]; 2] {
    [values(blob, 0), values(blob, 1)]
}
