//! The swing-up example (`examples/swing_up`) in small: its plant against hand-computed
//! steps (and observed as Gymnasium observes it), its spec against its plant, and a fast
//! BAS-LSPI run that must beat random torques by a clear margin through the real runtime.

#[path = "../../examples/swing_up/plant.rs"]
mod plant;

use std::f64::consts::PI;

use bas_runtime::{Controller, Policy};
use bas_trainer::problem::StateVar;
use bas_trainer::problem::{Architecture, InputLevels, Levels};
use bas_trainer::progress::Silent;
use bas_trainer::samples::collect;
use bas_trainer::{train_random, Learner, Problem, TrainConfig};
use firmware_sim::closed_loop::{hand_written, run, LoopConfig};
use firmware_sim::plants::{Plant, Termination};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SPEC: &str = include_str!("../../examples/swing_up/swing-up.toml");

/// One step of the plant from `(theta, theta_dot)` with torque `u`.
fn step(theta: f64, theta_dot: f64, u: f64) -> ([f64; 2], f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut next = [0.0; 2];
    let out = plant::SwingUp.step(&[theta, theta_dot], &[u], &mut rng, &mut next);
    assert_eq!(out.termination, Termination::Running, "nothing terminates");
    (next, out.reward)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * (1.0 + b.abs())
}

#[test]
fn one_step_matches_hand_computed_values() {
    // theta_dot' = 0.5 + (15 sin 1 + 3 * 1.5) * 0.05 = 0.5 + (12.622064772 + 4.5) * 0.05
    //            = 1.356103239; theta' = 1 + 1.356103239 * 0.05 = 1.067805162.
    // Reward of the state before the step: -(1 + 0.1 * 0.25 + 0.001 * 2.25) = -1.02725.
    let (n, r) = step(1.0, 0.5, 1.5);
    assert!(close(n[1], 1.356_103_238_605_922_6), "{n:?}");
    assert!(close(n[0], 1.067_805_161_930_296_2), "{n:?}");
    assert!(close(r, -1.02725), "{r}");

    // 7.9 + (15 sin 3.1 + 6) * 0.05 = 8.231 is clipped to 8; theta' = 3.1 + 0.4 = 3.5,
    // kept as 3.5 - 2 pi = -2.783185307. Reward -(9.61 + 6.241 + 0.004) = -15.855.
    let (n, r) = step(3.1, 7.9, 2.0);
    assert_eq!(n[1], 8.0);
    assert!(close(n[0], 3.5 - 2.0 * PI), "{n:?}");
    assert!(close(r, -15.855), "{r}");

    // The torque is clipped to [-2, 2] before the dynamics and the reward:
    // -0.5 + (15 sin(-0.2) - 6) * 0.05 = -0.5 + (-2.980039946 - 6) * 0.05 = -0.949001998;
    // theta' = -0.2 - 0.047450010 = -0.247450010; cost 0.04 + 0.025 + 0.004.
    let (n, r) = step(-0.2, -0.5, -7.0);
    assert!(close(n[1], -0.949_001_998_096_295_9), "{n:?}");
    assert!(close(n[0], -0.247_450_099_904_814_8), "{n:?}");
    assert!(close(r, -0.069), "{r}");
}

#[test]
fn the_reward_wraps_the_angle() {
    // theta = 4 is 4 - 2 pi = -2.283185307 from upright: cost 5.212935147 + 0.004.
    assert!(close(plant::reward(4.0, 0.0, -2.0), -5.216_935_146_920_741));
    // A whole turn changes nothing; hanging down costs pi^2 from either side.
    assert!(close(
        plant::reward(0.3 + 2.0 * PI, 1.0, 0.0),
        plant::reward(0.3, 1.0, 0.0)
    ));
    assert!(close(plant::reward(PI, 0.0, 0.0), -PI * PI));
    assert!(close(plant::reward(-PI, 0.0, 0.0), -PI * PI));
    // And the step charges the wrapped angle too.
    let (_, r) = step(4.0, 0.0, -2.0);
    assert!(close(r, -5.216_935_146_920_741), "{r}");
    // The wrap is onto [-pi, pi): pi itself is -pi, and just below -pi, where the modulo
    // rounds up to a whole turn, is -pi too, not pi.
    assert_eq!(plant::wrap_angle(PI), -PI);
    assert_eq!(plant::wrap_angle(-PI), -PI);
    let below = plant::wrap_angle(-PI - 4.5e-16);
    assert!((-PI..PI).contains(&below), "{below}");
    assert!(close(plant::wrap_angle(-4.0), 2.0 * PI - 4.0));
}

#[test]
fn starts_and_mirror_images_are_gymnasiums() {
    let p = plant::SwingUp;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut s = [0.0; 2];
    for _ in 0..1000 {
        p.test_start(&mut rng, &mut s);
        assert!(
            (-PI..PI).contains(&s[0]) && (-1.0..=1.0).contains(&s[1]),
            "{s:?}"
        );
        p.training_start(&mut rng, &mut s);
        assert!(
            (-PI..PI).contains(&s[0]) && (-1.0..=1.0).contains(&s[1]),
            "{s:?}"
        );
    }
    // Negating state and torque negates the next state with the same reward.
    for _ in 0..1000 {
        let (th, dot, u) = (
            rng.random_range(-3.0..3.0),
            rng.random_range(-8.0..8.0),
            rng.random_range(-2.0..2.0),
        );
        let (a, ra) = step(th, dot, u);
        let (b, rb) = step(-th, -dot, -u);
        assert!(close(ra, rb), "{ra} {rb}");
        // Away from the wrap (where pi and -pi are the same angle).
        if a[0].abs() < 3.1 {
            assert!(close(a[0], -b[0]) && close(a[1], -b[1]), "{a:?} {b:?}");
        }
    }
}

#[test]
fn the_trig_plant_is_the_same_pendulum_observed_as_gymnasium() {
    let p = plant::SwingUpTrig;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut s = [0.0; 3];
    for _ in 0..1000 {
        p.test_start(&mut rng, &mut s);
        assert!(close(s[0].hypot(s[1]), 1.0) && s[2].abs() <= 1.0, "{s:?}");
        p.training_start(&mut rng, &mut s);
        assert!(close(s[0].hypot(s[1]), 1.0) && s[2].abs() <= 1.0, "{s:?}");
    }
    for _ in 0..1000 {
        let (th, dot, u) = (
            rng.random_range(-PI..PI),
            rng.random_range(-8.0..8.0),
            rng.random_range(-2.0..2.0),
        );
        let (a, ra) = step(th, dot, u);
        let mut next = [0.0; 3];
        let out = p.step(&[th.cos(), th.sin(), dot], &[u], &mut rng, &mut next);
        assert_eq!(out.termination, Termination::Running);
        assert!(close(out.reward, ra), "{} {ra}", out.reward);
        let want = [a[0].cos(), a[0].sin(), a[1]];
        assert!(
            next.iter().zip(&want).all(|(x, y)| (x - y).abs() < 1e-12),
            "{next:?} {want:?}"
        );
        // The mirror image keeps cos theta and negates the rest, the torque too.
        let mut image = [0.0; 3];
        let out = p.step(&[th.cos(), -th.sin(), -dot], &[-u], &mut rng, &mut image);
        assert!(close(out.reward, ra));
        let want = [next[0], -next[1], -next[2]];
        assert!(
            image.iter().zip(&want).all(|(x, y)| (x - y).abs() < 1e-12),
            "{image:?} {want:?}"
        );
    }
}

#[test]
fn mirror_images_are_transitions_of_the_trig_plant() {
    let p = plant::SwingUpTrig;
    let set = TrainConfig::new(Problem::from_toml(SPEC, "swing-up.toml").unwrap())
        .action_set()
        .unwrap();
    let samples = collect(&p, 3, &set, 11);
    let both = plant::mirror_images(&samples);
    assert_eq!(both.rows.len(), 2 * samples.rows.len());
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for r in &both.rows[samples.rows.len()..] {
        let mut next = [0.0; 3];
        let out = p.step(&r.state, &r.action, &mut rng, &mut next);
        assert!(close(out.reward, r.reward), "{} {}", out.reward, r.reward);
        assert!(
            next.iter().zip(&r.next).all(|(x, y)| (x - y).abs() < 1e-9),
            "{next:?} {:?}",
            r.next
        );
    }
}

#[test]
fn the_spec_is_the_plants() {
    let problem = Problem::from_toml(SPEC, "swing-up.toml").unwrap();
    problem.check_plant(&plant::SwingUpTrig).unwrap();
    assert_eq!(problem.discount, plant::SwingUpTrig.discount());
    assert_eq!(problem.actions[0].bits, 8);
    assert_eq!(
        problem.states.iter().map(|s| s.bounds).collect::<Vec<_>>(),
        vec![[-1.0, 1.0], [-1.0, 1.0], [-8.0, 8.0]]
    );
}

/// A small version over the plant's own state `(theta, theta_dot)`: the example's spec,
/// but theta wrapped to [-pi, pi) on 9 levels (dense near upright) instead of cos and sin,
/// theta_dot on 7, and half the LSPI iterations, so it trains in seconds. (The example's
/// own grid over `(cos theta, sin theta, theta_dot)` did worse than random torques from
/// this little data.)
fn small_problem() -> Problem {
    let mut p = Problem::from_toml(SPEC, "swing-up.toml").unwrap();
    p.states = vec![
        StateVar {
            name: "theta".into(),
            unit: Some("rad".into()),
            bounds: [-PI, PI],
            // In units of pi/5: -5 to 5 spans the bounds.
            scale: Some(PI / 5.0),
        },
        StateVar {
            name: "theta_dot".into(),
            unit: Some("rad/s".into()),
            bounds: [-8.0, 8.0],
            scale: Some(1.6),
        },
    ];
    let theta = vec![-5.0, -3.0, -1.5, -0.5, 0.0, 0.5, 1.5, 3.0, 5.0];
    let theta_dot = vec![-5.0, -3.0, -1.0, 0.0, 1.0, 3.0, 5.0];
    let mut map = std::collections::BTreeMap::new();
    map.insert("theta".into(), InputLevels::At(theta));
    map.insert("theta_dot".into(), InputLevels::At(theta_dot));
    map.insert("torque".into(), InputLevels::Count(3));
    let Architecture::Rbf { levels, .. } = &mut p.architecture else {
        panic!("the spec's architecture is an RBF grid");
    };
    *levels = Levels::PerInput(map);
    let Learner::Lspi(c) = &mut p.learner else {
        panic!("the spec's learner is LSPI");
    };
    c.max_iterations = 10;
    p.check().unwrap();
    p
}

/// Random episodes of 200 steps the small version learns from (the example: 150, with
/// their mirror images; with this grid and data, mirror images made the small version
/// worse: -669 at 50 episodes, -1407 at 25).
const SMALL_EPISODES: usize = 50;

#[test]
fn a_small_bas_lspi_run_beats_random_torques() {
    let plant = plant::SwingUp;
    let cfg = TrainConfig::new(small_problem());
    let trained = train_random(&plant, &cfg, SMALL_EPISODES, 7, &Silent).unwrap();
    let mut controller = Controller::new(Policy::new_checked(&trained.blob).unwrap());
    let test = LoopConfig {
        episodes: 30,
        seed: 2_000_007,
        ..LoopConfig::default()
    };
    let learned = run(&plant, &mut controller, &test).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut random = hand_written("random", move |_: &[f32], a: &mut [f32]| {
        a[0] = rng.random_range(-2.0..=2.0);
    });
    let baseline = run(&plant, &mut random, &test).unwrap();
    // What this measures: from 10,000 random transitions the runtime's 8-bit decisions
    // swing the rod up and hold it from many of the 30 starts the random torques also
    // get. Seed 7 gives -814 (standard error 108) against random's -1,140 (51); a
    // broken search or learner scores about random, so MARGIN is 5 of random's
    // standard errors.
    let se = |r: &firmware_sim::Report| {
        let n = r.episodes.len() as f64;
        let sq =
            |e: &firmware_sim::closed_loop::EpisodeReport| (e.total_return - r.mean_return).powi(2);
        (r.episodes.iter().map(sq).sum::<f64>() / (n - 1.0) / n).sqrt()
    };
    assert!(
        learned.mean_return > baseline.mean_return + MARGIN,
        "learned {:.1} (standard error {:.1}), random {:.1} ({:.1})",
        learned.mean_return,
        se(&learned),
        baseline.mean_return,
        se(&baseline)
    );
}

/// How much better than random torques the small version must be (total return).
const MARGIN: f64 = 250.0;
