//! Closed-loop tests: hand-written and runtime controllers against the plants.

use crate::common;

use bas_runtime::{Controller, Policy, UNLIMITED};
use firmware_sim::closed_loop::{
    hand_written, run, Decider, Ending, LoopConfig, Report, SensorNoise,
};
use firmware_sim::cycles;
use firmware_sim::plants::{build, Domain, Plant, PlantConfig};
use firmware_sim::SimError;

fn plant(d: Domain) -> Box<dyn Plant> {
    build(d, &PlantConfig::default()).unwrap()
}

fn trace_csv(r: &Report) -> Vec<u8> {
    let mut out = Vec::new();
    r.write_trace_csv(&mut out).unwrap();
    out
}

#[test]
fn hand_written_pd_balances_the_pendulum_for_3000_steps_under_noise() {
    let p = plant(Domain::Pendulum);
    let mut pd = hand_written("pd", |s: &[f32], a: &mut [f32]| a[0] = common::pd(s));
    let cfg = LoopConfig {
        episodes: 4,
        seed: 7,
        ..LoopConfig::default()
    };
    let r = run(p.as_ref(), &mut pd, &cfg).unwrap();
    assert_eq!(r.horizon, 3000);
    assert_eq!(r.success_rate, 1.0, "{:?}", r.episodes);
    assert_eq!(r.mean_steps, 3000.0);
    assert_eq!(r.decisions, 4 * 3000);
    assert!(r.episodes.iter().all(|e| e.ending == Ending::Horizon));
    // Balancing against +-10 N noise takes a few newtons on average, well inside the range.
    assert!(r.mean_abs_action[0] > 0.5 && r.mean_abs_action[0] < 20.0);
    // Every step's reward lies in [-(1 + theta_dot^2 + 1), 0]: no failure penalty.
    assert!(r.mean_return < 0.0 && r.mean_return > -3000.0);
    assert_eq!((r.mean_bits_resolved, r.truncated_decisions), (0.0, 0));
    assert_eq!(r.controller, "pd");
    assert_eq!(r.full_decision_cycles, None);
}

#[test]
fn runtime_bas_policy_balances_with_full_resolution() {
    let blob = common::pd_blob(8);
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    let p = plant(Domain::Pendulum);
    let cfg = LoopConfig {
        episodes: 3,
        seed: 1,
        ..LoopConfig::default()
    };
    let r = run(p.as_ref(), &mut ctl, &cfg).unwrap();
    assert_eq!(r.success_rate, 1.0);
    assert_eq!(r.mean_bits_resolved, 8.0);
    assert_eq!((r.truncated_decisions, r.decide_errors), (0, 0));
    assert_eq!(r.controller, "bas");
    assert_eq!(r.domain, "pendulum");
    assert_eq!(r.full_decision_cycles, Some(ctl.budget_for(8)));
    assert_eq!(r.budget_cycles, None);
    let h = &r.histogram[0];
    assert_eq!((h.edges.len(), h.counts.len()), (51, 50));
    assert_eq!(h.counts.iter().sum::<u64>(), r.decisions);
}

#[test]
fn the_bas_decision_is_the_pd_law_on_the_grid() {
    let blob = common::pd_blob(8);
    let policy = Policy::new_checked(&blob).unwrap();
    let mut ctl = Controller::new(policy);
    let space = ctl.policy().actions()[0];
    for s in [[0.01f32, -0.02], [0.1, 0.3], [-0.2, 0.05], [1.0, 1.0]] {
        let decided = Decider::decide(&mut ctl, &s, UNLIMITED).unwrap();
        let want = space.grid_value(space.nearest_index(common::pd(&s)));
        assert!(
            (decided.action[0] - want).abs() <= 1e-4,
            "{s:?}: {decided:?}"
        );
        assert_eq!((decided.bits, decided.truncated), (8, false));
    }
}

#[test]
fn a_budget_short_of_all_bits_gives_valid_coarser_actions() {
    let blob = common::pd_blob(8);
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    let p = plant(Domain::Pendulum);
    let full = cycles::full_decision_cycles(&ctl);
    for k in [1u32, 3, 5] {
        let budget = ctl.budget_for(k);
        assert!(budget < full);
        let cfg = LoopConfig {
            episodes: 2,
            steps: Some(200),
            budget_cycles: budget,
            record_trace: true,
            ..LoopConfig::default()
        };
        let r = run(p.as_ref(), &mut ctl, &cfg).unwrap();
        assert_eq!(r.budget_cycles, Some(budget));
        assert_eq!(r.truncated_decisions, r.decisions, "k = {k}");
        assert_eq!(r.mean_bits_resolved, k as f64);
        // After k halvings the search point is one of 2^k values, centred in the range:
        // the grid of 2^8 actions coarsened to every 2^(8-k)-th.
        let delta = 100.0 * 128.0 / 255.0;
        let mut reachable = vec![0.0f64];
        let mut step = delta;
        for _ in 0..k {
            step /= 2.0;
            reachable = reachable
                .iter()
                .flat_map(|&a| [a - step, a + step])
                .collect();
        }
        for row in r.trace.as_ref().unwrap() {
            let a = row.action()[0];
            assert!((-50.0..=50.0).contains(&a));
            assert_eq!(row.bits as u32, k);
            assert!(
                reachable.iter().any(|&g| (g - a).abs() < 1e-3),
                "{a} (k={k})"
            );
        }
    }
    // With 5 of 8 bits (about 3 N resolution) the PD law still balances.
    let cfg = LoopConfig {
        episodes: 2,
        budget_cycles: ctl.budget_for(5),
        ..LoopConfig::default()
    };
    assert_eq!(run(p.as_ref(), &mut ctl, &cfg).unwrap().success_rate, 1.0);
}

#[test]
fn a_zero_budget_actuates_the_centre() {
    let blob = common::pd_blob(8);
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    let p = plant(Domain::Pendulum);
    let cfg = LoopConfig {
        episodes: 2,
        budget_cycles: 0,
        record_trace: true,
        ..LoopConfig::default()
    };
    let r = run(p.as_ref(), &mut ctl, &cfg).unwrap();
    let trace = r.trace.as_ref().unwrap();
    assert!(!trace.is_empty());
    assert!(trace
        .iter()
        .all(|row| row.action() == [0.0] && row.bits == 0));
    assert_eq!(r.truncated_decisions, r.decisions);
    assert_eq!(r.mean_abs_action, vec![0.0]);
    // Unactuated, the pendulum falls.
    assert_eq!(r.success_rate, 0.0);
    assert!(r.episodes.iter().all(|e| e.ending == Ending::Failed));
}

#[test]
fn a_refused_decision_actuates_the_safe_action_and_is_counted() {
    let blob = common::pd_blob(8);
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    let decided = Decider::decide(&mut ctl, &[f32::NAN, 0.0], UNLIMITED).unwrap();
    assert!(decided.decide_error);
    assert_eq!((decided.action[0], decided.bits), (0.0, 0));
}

#[test]
fn same_seed_same_report_and_trace_bit_for_bit() {
    let blob = common::pd_blob(8);
    let p = plant(Domain::Pendulum);
    let go = |seed: u64, noise: SensorNoise| {
        let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
        let cfg = LoopConfig {
            episodes: 3,
            steps: Some(400),
            seed,
            sensor_noise: noise,
            record_trace: true,
            ..LoopConfig::default()
        };
        run(p.as_ref(), &mut ctl, &cfg).unwrap()
    };
    for noise in [SensorNoise::None, SensorNoise::Gaussian(0.01)] {
        let (a, b) = (go(11, noise), go(11, noise));
        assert_eq!(a, b);
        assert_eq!(trace_csv(&a), trace_csv(&b));
        let bits = |r: &Report| -> Vec<u64> {
            r.trace
                .iter()
                .flatten()
                .flat_map(|row| row.state().iter().map(|v| v.to_bits()).collect::<Vec<_>>())
                .collect()
        };
        assert_eq!(bits(&a), bits(&b));
        let c = go(12, noise);
        assert_ne!(trace_csv(&a), trace_csv(&c));
        assert_ne!(a.mean_return.to_bits(), c.mean_return.to_bits());
    }
    // Sensor noise changes what the controller sees, hence the trajectory.
    assert_ne!(
        trace_csv(&go(11, SensorNoise::None)),
        trace_csv(&go(11, SensorNoise::Uniform(0.01)))
    );
}

#[test]
fn episodes_are_independent_of_how_many_are_run() {
    let p = plant(Domain::Pendulum);
    let mut pd = hand_written("pd", |s: &[f32], a: &mut [f32]| a[0] = common::pd(s));
    let cfg = |episodes| LoopConfig {
        episodes,
        steps: Some(100),
        seed: 5,
        ..LoopConfig::default()
    };
    let three = run(p.as_ref(), &mut pd, &cfg(3)).unwrap();
    let five = run(p.as_ref(), &mut pd, &cfg(5)).unwrap();
    assert_eq!(three.episodes[..], five.episodes[..3]);
    assert_ne!(five.episodes[3], five.episodes[4]);
}

#[test]
fn double_integrator_rewards_and_success() {
    let p = plant(Domain::DoubleIntegrator);
    // Holding still at the test start (1, 0) costs p^2 = 1 per step for 200 steps.
    let mut zero = hand_written("zero", |_: &[f32], a: &mut [f32]| a[0] = 0.0);
    let r = run(p.as_ref(), &mut zero, &LoopConfig::default()).unwrap();
    assert_eq!(r.horizon, 200);
    assert_eq!(r.success_rate, 1.0);
    let e = &r.episodes[0];
    assert_eq!((e.steps, e.ending), (200, Ending::Horizon));
    assert_eq!(e.total_return, -200.0);
    let geometric = -(1.0 - 0.98f64.powi(200)) / (1.0 - 0.98);
    assert!((e.discounted_return - geometric).abs() < 1e-9);
    // No noise, fixed start: every episode is the same.
    assert!(r.episodes.iter().all(|x| x == e));
    assert_eq!(r.mean_return, -200.0);

    // Pushing outward leaves |p| <= 1 in the first step: penalty -100, failure.
    let mut out = hand_written("out", |_: &[f32], a: &mut [f32]| a[0] = 1.0);
    let r = run(p.as_ref(), &mut out, &LoopConfig::default()).unwrap();
    assert_eq!(r.success_rate, 0.0);
    assert_eq!(r.mean_steps, 1.0);
    assert_eq!((r.mean_return, r.mean_discounted_return), (-100.0, -100.0));
    assert_eq!(r.mean_abs_action, vec![1.0]);

    // Actuator saturation: a request of -7 is applied (and charged) as -1.
    let mut hard = hand_written("hard", |_: &[f32], a: &mut [f32]| a[0] = -7.0);
    let cfg = LoopConfig {
        episodes: 1,
        steps: Some(1),
        record_trace: true,
        ..LoopConfig::default()
    };
    let r = run(p.as_ref(), &mut hard, &cfg).unwrap();
    let row = r.trace.as_ref().unwrap()[0];
    assert_eq!(row.action(), [-1.0]);
    // p' = 1 - 0.125 = 0.875: reward -(0.875^2 + 1).
    assert_eq!(row.reward, -(0.875f64 * 0.875 + 1.0));
    assert_eq!(r.histogram[0].counts[0], 1);
}

#[test]
fn bang_bang_car_reaches_the_goal() {
    let p = plant(Domain::CarOnHill);
    // Pump energy: thrust along the velocity (backwards first, from rest).
    let mut bang = hand_written("bang-bang", |s: &[f32], a: &mut [f32]| {
        a[0] = if s[1] > 0.0 { 4.0 } else { -4.0 }
    });
    let cfg = LoopConfig {
        episodes: 2,
        ..LoopConfig::default()
    };
    let r = run(p.as_ref(), &mut bang, &cfg).unwrap();
    assert_eq!(r.horizon, 300);
    assert_eq!(r.success_rate, 1.0, "{:?}", r.episodes);
    let e = &r.episodes[0];
    assert_eq!(e.ending, Ending::Goal);
    assert!(e.steps < 300);
    // The only non-zero reward is the +1 of the final step.
    assert_eq!(e.total_return, 1.0);
    assert!((e.discounted_return - 0.95f64.powi(e.steps as i32 - 1)).abs() < 1e-12);
    assert_eq!(r.mean_abs_action, vec![4.0]);

    // Full thrust right from the valley is too weak for the hill: no goal in 30 s, and a
    // goal task that only survives does not succeed.
    let mut right = hand_written("right", |_: &[f32], a: &mut [f32]| a[0] = 4.0);
    let r = run(p.as_ref(), &mut right, &cfg).unwrap();
    assert_eq!(r.success_rate, 0.0);
    assert_eq!(r.episodes[0].ending, Ending::Horizon);
    assert_eq!(r.mean_return, 0.0);

    // Pumping energy but never climbing the right hill ends past the left edge (or too
    // fast): -1 and failure.
    let mut left = hand_written("left", |s: &[f32], a: &mut [f32]| {
        a[0] = if s[1] > 0.0 && s[0] < -0.4 { 4.0 } else { -4.0 }
    });
    let r = run(p.as_ref(), &mut left, &cfg).unwrap();
    assert_eq!(r.success_rate, 0.0);
    assert_eq!(r.episodes[0].ending, Ending::Failed, "{:?}", r.episodes[0]);
    assert_eq!(r.episodes[0].total_return, -1.0);
}

#[test]
fn mismatched_policy_dimensions_are_an_error() {
    let mut spec = common::pd_bas(8);
    spec.state_dim = 1;
    spec.normalise = vec![(0.0, 1.0); 2];
    spec.basis = bas_runtime::BasisSpec::Poly {
        inputs: 2,
        terms: vec![vec![1, 0], vec![0, 1]],
    };
    spec.weights = vec![1.0, -1.0, -1.0, 1.0];
    let blob = spec.to_blob().unwrap();
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    let err = run(
        plant(Domain::Pendulum).as_ref(),
        &mut ctl,
        &LoopConfig::default(),
    )
    .unwrap_err();
    assert!(matches!(err, SimError::Shape { .. }), "{err}");
    assert_eq!(
        err.to_string(),
        "policy has 1 state and 1 action variables but pendulum has 2 and 1"
    );
}

#[test]
fn full_decision_cycles_match_the_runtime_budget() {
    let blob = common::pd_blob(8);
    let ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    assert_eq!(cycles::full_decision_queries(ctl.policy()), 8);
    assert_eq!(cycles::full_decision_cycles(&ctl), ctl.budget_for(8));
    assert_eq!(Decider::full_decision_cycles(&ctl), Some(ctl.budget_for(8)));
}
