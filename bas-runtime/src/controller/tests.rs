#![allow(clippy::indexing_slicing, clippy::unwrap_used)]

use super::*;
use crate::budget::{SimCounter, UNLIMITED};
use crate::math::MathKernel;
use crate::search::Search;
use crate::testkit;
extern crate std;
use std::vec::Vec;

fn controller(blob: &[u8]) -> Controller<'_> {
    Controller::new(Policy::new_checked(blob).unwrap())
}

/// A counter whose every charge costs `num / den` times the model (rounded up), and
/// whose queries after the first `calm` alternate with ones `jitter`% slower: a board
/// slower than the cost model, by a factor the controller has to learn.
struct Slow {
    cycles: u32,
    num: u32,
    den: u32,
    jitter: u32,
    charges: u32,
}

impl Slow {
    fn new(num: u32, den: u32, jitter: u32) -> Slow {
        Slow {
            cycles: 0,
            num,
            den,
            jitter,
            charges: 0,
        }
    }
}

impl CycleCounter for Slow {
    fn now(&mut self) -> u32 {
        self.cycles
    }
    fn charge(&mut self, c: u32) {
        // The first charge is the fixed part: charged at the slowest rate, so that
        // the first query's bound (the model scaled by it) covers every query.
        let slow = self.charges == 0 || self.charges.is_multiple_of(2);
        let pct = if slow { 100 + self.jitter } else { 100 };
        let v = (c as u64 * self.num as u64 * pct as u64).div_ceil(self.den as u64 * 100);
        self.cycles += v as u32;
        self.charges += 1;
    }
}

#[test]
fn no_decision_overruns_a_counter_slower_than_the_model() {
    for spec in [
        testkit::pendulum_bas(8, MathKernel::Exact),
        testkit::tracking_trees(),
        testkit::tracking_bas(&[4, 6]),
    ] {
        let blob = spec.to_blob().unwrap();
        for (num, den, jitter) in [
            (1, 1, 0),
            (13, 10, 0),
            (2, 1, 0),
            (3, 1, 0),
            (2, 1, 20),
            (3, 1, 10),
        ] {
            // The jitter declared, as a board's variation would be.
            let model = CostModel::default().with_jitter(jitter as u8);
            let mut ctl = Controller::with_cost_model(Policy::new_checked(&blob).unwrap(), model);
            let full = ctl.budget_for(8);
            let state: Vec<f32> = (0..ctl.policy().state_dim())
                .map(|i| 0.1 * i as f32)
                .collect();
            let mut budget = 0u32;
            while budget < 4 * full {
                let mut clock = Slow::new(num, den, jitter);
                let d = ctl.decide(&state, budget, &mut clock).unwrap();
                assert!(
                    clock.cycles <= budget.max(clock_fixed(&ctl, num, den, jitter)),
                    "{num}/{den} +{jitter}%: budget {budget}, spent {}",
                    clock.cycles
                );
                if jitter == 0 && d.truncated && ctl.query_costs().max > 0 {
                    // As many queries as the budget pays for at this speed, up to the
                    // rounding of the scaled bound (a cycle or two).
                    let q = ceil_scaled(ctl.query_cycles(), num, den);
                    let bound = ctl.query_costs().bound(ctl.query_cycles(), 0);
                    assert!(bound - q <= 2, "{num}/{den}: bound {bound}, query {q}");
                    assert!(
                        budget < clock.cycles + bound,
                        "{num}/{den}: budget {budget} left room after {} cycles",
                        clock.cycles
                    );
                }
                budget += full / 37 + 1;
            }
            if num != den || jitter != 0 {
                let c = ctl.query_costs();
                assert!(c.max > ctl.query_cycles(), "{num}/{den}: {c:?}");
            }
        }
    }
}

/// The fixed part alone on the slow counter: a budget below it overruns by
/// definition (no query starts, but the state still has to be checked).
fn clock_fixed(ctl: &Controller<'_>, num: u32, den: u32, jitter: u32) -> u32 {
    ceil_scaled(
        ceil_scaled(ctl.decide_cycles(), num, den),
        100 + jitter,
        100,
    )
}

fn ceil_scaled(x: u32, num: u32, den: u32) -> u32 {
    (x as u64 * num as u64).div_ceil(den as u64) as u32
}

#[test]
fn a_faster_counter_buys_more_queries_once_measured() {
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let mut ctl = controller(&blob);
    let budget = ctl.budget_for(4);
    // At half the model's cost, the first decision (bounded by the model) and the
    // next ones (bounded by what was measured) differ.
    let first = ctl
        .decide(&[0.1, 0.0], budget, &mut Slow::new(1, 2, 0))
        .unwrap();
    let next = ctl
        .decide(&[0.1, 0.0], budget, &mut Slow::new(1, 2, 0))
        .unwrap();
    assert!(first.queries >= 4, "{first:?}");
    assert_eq!(next.queries, 8, "{next:?}");
    // The simulated counter costs exactly the model: nothing changes.
    ctl.forget_query_costs();
    let sim = ctl
        .decide(&[0.1, 0.0], budget, &mut SimCounter::new())
        .unwrap();
    assert_eq!((sim.queries, sim.bits), (4, 4));
    assert_eq!(ctl.query_costs().max, ctl.query_cycles());
    // A counter that never advances (an emulator's DWT) teaches nothing.
    struct Frozen;
    impl CycleCounter for Frozen {
        fn now(&mut self) -> u32 {
            7
        }
    }
    ctl.forget_query_costs();
    ctl.decide(&[0.1, 0.0], UNLIMITED, &mut Frozen).unwrap();
    assert_eq!(ctl.query_costs(), crate::budget::QueryCosts::default());
}

#[test]
fn scaled_models_state_their_unit_and_round_up() {
    use crate::budget::CostUnit;
    let i = CostModel::CORTEX_M4F_INSTRUCTIONS;
    assert_eq!(i.unit, CostUnit::Instructions);
    assert_eq!(CostModel::CORTEX_M4F.unit, CostUnit::Cycles);
    assert_eq!(CostModel::CORTEX_M4F.decide, 2 * i.decide);
    let s = i.scaled(1.3);
    assert_eq!(s.unit, CostUnit::Cycles);
    assert!(s.per_action as f32 >= 1.3 * i.per_action as f32);
    assert!((s.per_action as f32) < 1.31 * i.per_action as f32 + 1.0);
    assert_eq!(i.scaled(f32::NAN).decide, i.decide);
}

#[test]
fn bas_replays_algorithm_2() {
    // decide() equals a hand-run of Search with the greedy choice at each point.
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let mut ctl = controller(&blob);
    let p = ctl.policy().clone();
    for state in [[0.1f32, -0.3], [-0.5, 0.2], [0.0, 0.0], [1.2, 1.9]] {
        let d = ctl
            .decide(&state, UNLIMITED, &mut SimCounter::new())
            .unwrap();
        let mut s = Search::new(p.actions());
        while !s.done() {
            let mut a = [0f32; 1];
            s.values(&mut a);
            let mut z = [0f32; 3];
            p.normalise(&[state[0], state[1], a[0]], &mut z);
            let (c, _) = p.greedy(&z, crate::greedy::ANY_BLOCK);
            s.apply(c);
        }
        let mut a = [0f32; 1];
        s.values(&mut a);
        assert_eq!(&d.action[..], &a[..]);
        assert_eq!((d.bits, d.queries, d.truncated), (8, 8, false));
    }
}

#[test]
fn tracking_reaches_the_nearest_grid_action() {
    for bits in [&[6u8][..], &[5, 3], &[4, 4, 2, 1]] {
        let blob = testkit::tracking_bas(bits).to_blob().unwrap();
        let mut ctl = controller(&blob);
        let target: Vec<f32> = (0..bits.len()).map(|j| 0.37 - 0.3 * j as f32).collect();
        let d = ctl
            .decide(&target, UNLIMITED, &mut SimCounter::new())
            .unwrap();
        for (j, space) in ctl.policy().actions().iter().enumerate() {
            let want = space.grid_value(space.nearest_index(target[j]));
            assert_eq!(d.action[j], want, "bits {bits:?} var {j}");
        }
        assert_eq!(d.bits, *bits.iter().max().unwrap());
    }
}

#[test]
fn levels_decide_each_step_by_its_own_blocks() {
    // tracking_levels: level 0 always decreases, the later levels track the state.
    for bits in [&[5u8][..], &[5, 3], &[2, 4, 1]] {
        let blob = testkit::tracking_levels(bits).to_blob().unwrap();
        let mut ctl = controller(&blob);
        let steps = *bits.iter().max().unwrap();
        assert_eq!(ctl.policy().blocks(), usize::from(steps) << bits.len());
        assert_eq!(ctl.policy().format_version(), 3);
        let plain_blob = testkit::tracking_bas(bits).to_blob().unwrap();
        let mut plain = controller(&plain_blob);
        for t in [0.6f32, -0.6, 0.05] {
            let target = vec![t; bits.len()];
            let d = ctl
                .decide(&target, UNLIMITED, &mut SimCounter::new())
                .unwrap();
            let p = plain
                .decide(&target, UNLIMITED, &mut SimCounter::new())
                .unwrap();
            assert_eq!(
                (d.queries, d.bits, d.truncated),
                (u32::from(steps), steps, false)
            );
            assert_eq!(ctl.bits_per_variable(&d), plain.bits_per_variable(&p));
            for (j, space) in ctl.policy().actions().iter().enumerate() {
                // The lower half's grid action nearest the target.
                let want = (0..space.levels() / 2)
                    .map(|k| space.grid_value(k))
                    .min_by(|a, b| (a - t).abs().total_cmp(&(b - t).abs()))
                    .unwrap();
                assert_eq!(d.action[j], want, "bits {bits:?} var {j} target {t}");
                if t < 0.0 {
                    assert_eq!(d.action[j], p.action[j]);
                } else {
                    assert!(p.action[j] > d.action[j]);
                }
            }
        }
        // Anytime: a budget for 2 queries resolves 2 bits, both by their own levels.
        let budget = ctl.budget_for(2);
        let d = ctl
            .decide(&[0.6; 3][..bits.len()], budget, &mut SimCounter::new())
            .unwrap();
        assert_eq!((d.queries, d.truncated), (2, true));
    }
}

#[test]
fn sequential_tracking_reaches_the_nearest_grid_action() {
    for bits in [&[6u8][..], &[5, 3], &[4, 4, 2, 1], &[8, 8]] {
        let blob = testkit::tracking_sequential(bits).to_blob().unwrap();
        let mut ctl = controller(&blob);
        assert_eq!(ctl.policy().blocks(), 2 * bits.len());
        for t in [0.37f32, -0.81, 0.999, -1.0] {
            let target: Vec<f32> = (0..bits.len()).map(|j| t - 0.3 * j as f32).collect();
            let target: Vec<f32> = target.iter().map(|x| x.clamp(-1.0, 1.0)).collect();
            let d = ctl
                .decide(&target, UNLIMITED, &mut SimCounter::new())
                .unwrap();
            for (j, space) in ctl.policy().actions().iter().enumerate() {
                let want = space.grid_value(space.nearest_index(target[j]));
                assert_eq!(d.action[j], want, "bits {bits:?} var {j} target {t}");
            }
            let total: u32 = bits.iter().map(|&b| u32::from(b)).sum();
            assert_eq!((d.queries, d.truncated), (total, false));
            assert_eq!(d.bits, *bits.iter().max().unwrap());
            assert_eq!(&ctl.bits_per_variable(&d)[..], bits);
        }
    }
}

#[test]
fn sequential_replays_its_search_two_blocks_at_a_time() {
    // decide() equals a hand-run of SequentialSearch with the greedy choice among the
    // current variable's two blocks of *all* the blocks' values (what the trainer
    // computes), and with Policy::greedy_pair.
    for spec in [
        testkit::tracking_sequential(&[4, 6]),
        testkit::tracking_trees_sequential([0.25, -0.5], 5),
    ] {
        let blob = spec.to_blob().unwrap();
        let mut ctl = controller(&blob);
        let p = ctl.policy().clone();
        let sd = p.state_dim();
        for st in [0.1f32, -0.6, 0.0, 0.93] {
            let state = std::vec![st; sd];
            let d = ctl
                .decide(&state, UNLIMITED, &mut SimCounter::new())
                .unwrap();
            let mut s = SequentialSearch::new(p.actions());
            let mut queries = 0;
            while !s.done() {
                let mut a = [0f32; MAX_ACTION_VARS];
                s.values(&mut a);
                let mut x = state.clone();
                x.extend_from_slice(&a[..p.actions().len()]);
                let mut z = [0f32; MAX_INPUTS];
                p.normalise(&x, &mut z[..x.len()]);
                let (c, v) = p.greedy(&z[..x.len()], s.allowed_mask());
                let (c2, v2) = p.greedy_pair(&z[..x.len()], s.first_block());
                assert_eq!((c, v.to_bits()), (c2, v2.to_bits()));
                s.apply_block(c);
                queries += 1;
            }
            let mut a = [0f32; MAX_ACTION_VARS];
            s.values(&mut a);
            assert_eq!(&d.action[..], &a[..p.actions().len()]);
            assert_eq!((d.queries, d.truncated), (queries, false));
        }
    }
    // The trees' targets are reached to within a grid step.
    let blob = testkit::tracking_trees_sequential([0.25, -0.5], 5)
        .to_blob()
        .unwrap();
    let d = controller(&blob)
        .decide(&[0.0], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    assert!((d.action[0] - 0.25).abs() <= 2.0 / 31.0, "{:?}", d.action);
    assert!((d.action[1] + 0.5).abs() <= 2.0 / 31.0, "{:?}", d.action);
}

#[test]
fn sequential_is_anytime_under_a_budget() {
    let bits = [4u8, 4];
    let blob = testkit::tracking_sequential(&bits).to_blob().unwrap();
    let mut ctl = controller(&blob);
    let state = [0.41f32, -0.77];
    let full = ctl
        .decide(&state, UNLIMITED, &mut SimCounter::new())
        .unwrap();
    for k in 0..=8u32 {
        let budget = ctl.budget_for(k);
        let mut clock = SimCounter::new();
        let d = ctl.decide(&state, budget, &mut clock).unwrap();
        assert!(clock.cycles() <= budget);
        assert_eq!((d.queries, d.truncated), (k, k < 8));
        // Interleaved: after k queries variable 0 has ceil(k/2) bits, variable 1
        // floor(k/2).
        let per = ctl.bits_per_variable(&d);
        assert_eq!(&per[..], &[k.div_ceil(2) as u8, (k / 2) as u8], "k {k}");
        assert_eq!(d.bits, per[0]);
        // Each coarse value is the centre of the interval that holds the full one.
        for (j, space) in ctl.policy().actions().iter().enumerate() {
            let half = (space.hi() - space.lo()) / (1u32 << per[j]) as f32 / 2.0;
            assert!(d.action[j] >= space.lo() && d.action[j] <= space.hi());
            assert!(
                (d.action[j] - full.action[j]).abs() <= half + 1e-6,
                "k {k} var {j}: {:?} vs {:?}",
                d.action,
                full.action
            );
        }
        if k > 0 {
            let d2 = ctl
                .decide(&state, budget - 1, &mut SimCounter::new())
                .unwrap();
            assert_eq!(d2.queries, k - 1);
        }
    }
    // A sequential query costs two blocks whatever n is; the joint one 2^n.
    let joint = testkit::tracking_bas(&[4, 4, 4]).to_blob().unwrap();
    let seq = testkit::tracking_sequential(&[4, 4, 4]).to_blob().unwrap();
    let (cj, cs) = (controller(&joint), controller(&seq));
    assert!(cs.query_cycles() < cj.query_cycles());
    let per_weight = cj.cost_model().per_weight + cj.cost_model().per_block;
    assert!(cj.query_cycles() - cs.query_cycles() >= 6 * per_weight);
}

#[test]
fn bits_per_variable_of_the_joint_search() {
    let blob = testkit::tracking_bas(&[5, 3]).to_blob().unwrap();
    let mut ctl = controller(&blob);
    for k in 0..=5u32 {
        let d = ctl
            .decide(&[0.2, 0.1], ctl.budget_for(k), &mut SimCounter::new())
            .unwrap();
        assert_eq!(&ctl.bits_per_variable(&d)[..], &[k as u8, k.min(3) as u8]);
    }
}

#[test]
fn a_budget_for_k_queries_resolves_k_bits() {
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let mut ctl = controller(&blob);
    let full = ctl
        .decide(&[0.2, 0.1], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    for k in 0..=8u32 {
        let budget = ctl.budget_for(k);
        let mut clock = SimCounter::new();
        let d = ctl.decide(&[0.2, 0.1], budget, &mut clock).unwrap();
        assert_eq!(d.bits as u32, k);
        assert_eq!(d.queries, k);
        assert_eq!(d.truncated, k < 8);
        assert!(clock.cycles() <= budget);
        // One cycle less cannot afford the k-th query.
        if k > 0 {
            let d2 = ctl
                .decide(&[0.2, 0.1], budget - 1, &mut SimCounter::new())
                .unwrap();
            assert_eq!(d2.bits as u32, k - 1);
        }
        let space = ctl.policy().actions()[0];
        assert!(d.action[0] >= space.lo() && d.action[0] <= space.hi());
        // The coarse action is the centre of the interval that holds the full one.
        let half = (space.hi() - space.lo()) / (1u32 << k) as f32 / 2.0;
        assert!((d.action[0] - full.action[0]).abs() <= half + 1e-3);
    }
}

#[test]
fn zero_budget_returns_the_centre() {
    for spec in testkit::all() {
        let blob = spec.to_blob().unwrap();
        let mut ctl = controller(&blob);
        let state = std::vec![0.1f32; ctl.policy().state_dim()];
        let d = ctl.decide(&state, 0, &mut SimCounter::new()).unwrap();
        assert_eq!(
            d.action,
            ctl.policy().safe_action(),
            "{:?}",
            spec.controller
        );
        assert_eq!((d.bits, d.queries), (0, 0));
        assert!(d.truncated);
    }
}

/// Every kind's decisions keep the contract ([`testkit::Oracle`]) over states inside,
/// at and beyond the plants' ranges, bad states included, under budgets from zero to
/// unlimited.
#[test]
fn every_kind_keeps_the_decision_contract() {
    for spec in testkit::all() {
        let blob = spec.to_blob().unwrap();
        let policy = Policy::new_checked(&blob).unwrap();
        let sd = policy.state_dim();
        let mut oracle = testkit::Oracle::new(policy);
        let budgets = [0, 1, oracle.controller().budget_for(1), 5_000, UNLIMITED];
        for (i, x) in [-2.0f32, -0.3, 0.0, 0.7, 1.0e6, f32::NAN]
            .into_iter()
            .enumerate()
        {
            let state: Vec<f32> = (0..sd).map(|j| x * (1.0 + j as f32)).collect();
            for budget in budgets {
                let d = oracle.decide(&state, budget);
                assert_eq!(d.is_some(), !x.is_nan(), "{} {state:?}", spec.domain);
            }
            assert!(oracle.decide(&state[1..], UNLIMITED).is_none());
            if i == 3 {
                oracle.controller().reset();
            }
        }
    }
}

#[test]
fn bad_states_are_typed_errors() {
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let mut ctl = controller(&blob);
    let mut c = SimCounter::new();
    assert_eq!(
        ctl.decide(&[0.1], UNLIMITED, &mut c),
        Err(DecideError::StateLength)
    );
    assert_eq!(
        ctl.decide(&[0.1, 0.2, 0.3], UNLIMITED, &mut c),
        Err(DecideError::StateLength)
    );
    assert_eq!(
        ctl.decide(&[f32::NAN, 0.2], UNLIMITED, &mut c),
        Err(DecideError::NonFiniteState)
    );
    assert_eq!(
        ctl.decide(&[0.0, f32::NEG_INFINITY], UNLIMITED, &mut c),
        Err(DecideError::NonFiniteState)
    );
    assert_eq!(&ctl.policy().safe_action()[..], &[0.0]);
}

#[test]
fn aam_follows_its_step_rule() {
    let blob = testkit::sign_aam().to_blob().unwrap();
    let mut ctl = controller(&blob);
    let grid = 255.0f32;
    let mut pos = 0.5f32;
    // (state sign, expected step): first step unchanged, then x2 while repeating,
    // /2 on a flip.
    let plan = [
        (1.0, 4.0),
        (1.0, 8.0),
        (1.0, 16.0),
        (-1.0, 8.0),
        (-1.0, 16.0),
        (1.0, 8.0),
    ];
    for (s, step) in plan {
        let d = ctl.decide(&[s], UNLIMITED, &mut SimCounter::new()).unwrap();
        pos += s * step / grid;
        let want = ctl.policy().actions()[0].value_at_fraction(pos);
        assert_eq!(d.action[0], want);
        assert_eq!((d.bits, d.queries), (1, 1));
    }
    // The step saturates at max_step and the position at the range.
    for _ in 0..20 {
        ctl.decide(&[1.0], UNLIMITED, &mut SimCounter::new())
            .unwrap();
    }
    let d = ctl
        .decide(&[1.0], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    assert_eq!(d.action[0], 1.0);
    ctl.reset();
    let d = ctl
        .decide(&[-1.0], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    assert_eq!(
        d.action[0],
        ctl.policy().actions()[0].value_at_fraction(0.5 - 4.0 / grid)
    );
}

#[test]
fn exhaustive_is_greedy_and_anytime() {
    let blob = testkit::tracking_exhaustive(21).to_blob().unwrap();
    let mut ctl = controller(&blob);
    let d = ctl
        .decide(&[0.33], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    // Candidates are -1, -0.9, ..., 1: the nearest to 0.33 is 0.3.
    assert!((d.action[0] - 0.3).abs() < 1e-6, "{:?}", d.action);
    assert_eq!((d.queries, d.bits, d.truncated), (21, 5, false));
    // With budget for 5 candidates only (-1 .. -0.6), the best of those is -0.6.
    let d = ctl
        .decide(&[0.33], ctl.budget_for(5), &mut SimCounter::new())
        .unwrap();
    assert!((d.action[0] + 0.6).abs() < 1e-6, "{:?}", d.action);
    assert_eq!((d.queries, d.truncated), (5, true));
}

#[test]
fn discrete_picks_the_best_block() {
    let blob = testkit::sign_discrete().to_blob().unwrap();
    let mut ctl = controller(&blob);
    let mut act = |s: f32| ctl.decide(&[s], UNLIMITED, &mut SimCounter::new()).unwrap();
    assert_eq!(&act(-0.5).action[..], &[-1.0]);
    assert_eq!(&act(0.05).action[..], &[0.0]);
    assert_eq!(&act(0.5).action[..], &[1.0]);
    assert_eq!(act(0.5).bits, 2);
}

#[test]
fn trees_drive_the_search() {
    let blob = testkit::tracking_trees().to_blob().unwrap();
    let mut ctl = controller(&blob);
    let d = ctl
        .decide(&[0.9], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    let space = ctl.policy().actions()[0];
    // Ends on a grid action next to 0.25.
    assert!((d.action[0] - 0.25).abs() <= 2.0 / 63.0, "{:?}", d.action);
    assert_eq!(d.bits, space.bits());
}

#[test]
fn a_slow_counter_widens_the_bound() {
    // A counter that runs 3x the model: the first query reveals it, and the search
    // stops before a query that the measured bound says would overrun.
    struct Slow(u32);
    impl CycleCounter for Slow {
        fn now(&mut self) -> u32 {
            self.0
        }
        fn charge(&mut self, c: u32) {
            self.0 += 3 * c;
        }
    }
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let mut ctl = controller(&blob);
    let budget = ctl.budget_for(8);
    let mut slow = Slow(0);
    let d = ctl.decide(&[0.1, 0.1], budget, &mut slow).unwrap();
    assert!(slow.0 <= budget, "spent {} of {budget}", slow.0);
    assert!(d.truncated && d.bits < 8);
}
