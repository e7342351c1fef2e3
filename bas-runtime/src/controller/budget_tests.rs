//! The budget contract under counters that are wrong the way a core's is (issue 35):
//! k = 2, 3 and 5 times slower than the model on the queries only, on the fixed part
//! only, and on both; seeded jitter of ±20% and ±50%; a counter that wraps; budgets from
//! 10% to 100% of a full decision and below the fixed part; every controller kind;
//! controllers reused across decisions and new for each one.

#![allow(clippy::indexing_slicing, clippy::unwrap_used)]

use super::*;
use crate::budget::{SimCounter, FIRST_QUERY_FACTOR, UNLIMITED};
use crate::math::MathKernel;
use crate::testkit::{self, StressCounter};
extern crate std;
use std::vec::Vec;
use std::{format, string::String};

/// One small policy of every controller kind (and the tree basis).
fn kinds() -> Vec<(&'static str, Vec<u8>)> {
    [
        ("bas", testkit::pendulum_bas(8, MathKernel::Exact)),
        ("bas-trees", testkit::tracking_trees()),
        ("bas-sequential", testkit::tracking_sequential(&[3, 4])),
        ("bas-levels", testkit::tracking_levels(&[4, 3])),
        ("discrete", testkit::sign_discrete()),
        ("aam", testkit::sign_aam()),
        ("exhaustive", testkit::tracking_exhaustive(9)),
    ]
    .into_iter()
    .map(|(n, s)| (n, s.to_blob().unwrap()))
    .collect()
}

/// Near the top of the range, so that the decisions' readings wrap.
const WRAP_START: u32 = u32::MAX - 50_000;

fn states(ctl: &Controller<'_>, n: usize) -> Vec<Vec<f32>> {
    let sd = ctl.policy().state_dim();
    (0..n)
        .map(|i| {
            (0..sd)
                .map(|j| ((i * 7 + j * 3) % 11) as f32 * 0.17 - 0.85)
                .collect()
        })
        .collect()
}

/// What one run of decisions showed.
#[derive(Default, Debug)]
struct Tally {
    decisions: u32,
    /// Measured cycles above the budget, where the budget covered the fixed part.
    overruns: u32,
    /// Of those, by a controller that had measured a query before the decision.
    overruns_calibrated: u32,
}

/// Decides every state at budgets 10%..100% of a full decision under the model, on a
/// [`StressCounter`]; a new controller per decision when `fresh`. Checks on every
/// decision that an overrun is reported (`late`) and that `late` means one, and that a
/// truncated exhaustive scan reports the bits of what it scanned.
fn run(blob: &[u8], fixed: u32, query: u32, jitter: u32, fresh: bool, seed: u64) -> Tally {
    let model = CostModel::default().with_jitter(jitter as u8);
    let mut ctl = Controller::with_cost_model(Policy::new_checked(blob).unwrap(), model);
    let full = ctl.full_budget();
    let mut counter = StressCounter::new((fixed, 1), (query, 1), jitter, seed, WRAP_START);
    let mut t = Tally::default();
    for s in states(&ctl, 12) {
        for pct in (10..=100).step_by(10) {
            if fresh {
                ctl = Controller::with_cost_model(Policy::new_checked(blob).unwrap(), model);
            }
            let calibrated = ctl.query_costs().max > 0;
            let budget = (u64::from(full) * pct / 100) as u32;
            counter.begin();
            let d = ctl.decide(&s, budget, &mut counter).unwrap();
            let spent = counter.spent();
            let what = format!("fixed x{fixed} query x{query} ±{jitter}% budget {pct}%: {d:?}");
            assert_eq!(
                d.late,
                spent > budget || budget < ctl.decide_cycles(),
                "{what}"
            );
            if d.truncated && d.queries > 0 {
                if let ControllerKind::Exhaustive { .. } = ctl.policy().controller() {
                    assert_eq!(u32::from(d.bits), d.queries.ilog2(), "{what}");
                }
            }
            t.decisions += 1;
            if spent > budget && budget >= counter.fixed_cycles() {
                t.overruns += 1;
                t.overruns_calibrated += u32::from(calibrated);
            }
        }
    }
    t
}

#[test]
fn every_overrun_is_reported_and_none_follows_calibration() {
    for (name, blob) in kinds() {
        for k in [2, 3, 5] {
            for (fixed, query) in [(1, k), (k, 1), (k, k)] {
                for fresh in [false, true] {
                    let t = run(&blob, fixed, query, 0, fresh, u64::from(k));
                    let what = format!("{name} fixed x{fixed} query x{query} fresh {fresh}: {t:?}");
                    // Once a controller has measured its queries, none overruns.
                    assert_eq!(t.overruns_calibrated, 0, "{what}");
                    // The first query is covered by the first-query factor, or by the
                    // fixed part's measured slowness when it is as slow as the queries.
                    if query <= FIRST_QUERY_FACTOR || fixed >= query {
                        assert_eq!(t.overruns, 0, "{what}");
                    }
                }
            }
        }
    }
}

#[test]
fn declared_jitter_covers_a_jittery_counter_from_the_first_decision() {
    for (name, blob) in kinds() {
        for jitter in [20, 50] {
            for fresh in [false, true] {
                let t = run(&blob, 1, 1, jitter, fresh, 35);
                // 1.5 x the model is within the first-query factor, and every later query
                // within the declared band around the fastest measured.
                assert_eq!(t.overruns, 0, "{name} ±{jitter}% fresh {fresh}: {t:?}");
            }
        }
    }
}

#[test]
fn undeclared_jitter_is_reported_when_it_overruns() {
    // The same counter, its jitter not declared: the bound trusts the extremes seen so
    // far, so an early query can overrun; `run` checks that every one is reported.
    let mut overruns = 0;
    for (_, blob) in kinds() {
        overruns += run(&blob, 1, 1, 0, true, 7).overruns;
        let model = CostModel::default();
        let mut ctl = Controller::with_cost_model(Policy::new_checked(&blob).unwrap(), model);
        let full = ctl.full_budget();
        let mut counter = StressCounter::new((1, 1), (1, 1), 50, 9, WRAP_START);
        for s in states(&ctl, 40) {
            counter.begin();
            let d = ctl.decide(&s, full / 2, &mut counter).unwrap();
            assert_eq!(d.late, counter.spent() > full / 2, "{d:?}");
            overruns += u32::from(d.late);
        }
    }
    assert!(
        overruns > 0,
        "±50% undeclared never overran: the test shows nothing"
    );
}

#[test]
fn a_budget_below_the_fixed_part_is_reported_late() {
    for (name, blob) in kinds() {
        let mut ctl = controller(&blob);
        let below = ctl.decide_cycles() - 1;
        let d = ctl
            .decide(&states(&ctl, 1)[0], below, &mut SimCounter::new())
            .unwrap();
        assert!(d.late && d.queries == 0, "{name}: {d:?}");
        // The fixed part 3x slower than modelled: a budget the model's fixed part fits,
        // the counter's does not.
        let mut slow = StressCounter::new((3, 1), (1, 1), 0, 1, 0);
        let budget = ctl.decide_cycles() * 2;
        let d = ctl.decide(&states(&ctl, 1)[0], budget, &mut slow).unwrap();
        assert!(d.late && d.queries == 0, "{name}: {d:?}");
        let d = ctl
            .decide(&states(&ctl, 1)[0], UNLIMITED, &mut slow)
            .unwrap();
        assert!(!d.late, "{name}: {d:?}");
    }
}

fn controller(blob: &[u8]) -> Controller<'_> {
    Controller::new(Policy::new_checked(blob).unwrap())
}

#[test]
fn a_counter_matching_the_model_resolves_every_bit_of_a_full_budget() {
    for (name, blob) in kinds() {
        let mut ctl = controller(&blob);
        let s = &states(&ctl, 1)[0];
        let full = ctl.decide(s, UNLIMITED, &mut SimCounter::new()).unwrap();
        // Calibrated by the decision above, single-query controllers included.
        assert_eq!(ctl.query_costs().max, ctl.query_cycles(), "{name}");
        let d = ctl
            .decide(s, ctl.full_budget(), &mut SimCounter::new())
            .unwrap();
        assert_eq!(
            (d.bits, d.queries, d.truncated, d.late),
            (full.bits, full.queries, false, false),
            "{name}"
        );
        // The fixed part slower than modelled does not stay a floor on the query bound.
        ctl.forget_query_costs();
        let mut slow = StressCounter::new((3, 1), (1, 1), 0, 1, 0);
        ctl.decide(s, UNLIMITED, &mut slow).unwrap();
        assert_eq!(
            ctl.query_costs().bound(ctl.query_cycles(), 0),
            ctl.query_cycles(),
            "{name}"
        );
    }
}

#[test]
fn a_saved_calibration_makes_a_new_controller_safe_at_once() {
    for (name, blob) in kinds() {
        let mut taught = controller(&blob);
        let s = states(&taught, 3);
        let mut counter = StressCounter::new((1, 1), (5, 1), 0, 3, WRAP_START);
        counter.begin();
        taught.decide(&s[0], UNLIMITED, &mut counter).unwrap();
        let saved = taught.query_costs();
        let budget = taught.budget_for(taught.full_queries().min(8)) * 2;
        // A new controller, restored: the first decision on the 5x counter keeps it.
        let mut ctl = controller(&blob);
        ctl.set_query_costs(saved).unwrap();
        counter.begin();
        let d = ctl.decide(&s[1], budget, &mut counter).unwrap();
        assert!(!d.late && counter.spent() <= budget, "{name}: {d:?}");
        // Without it, a budget that affords the first query at the factor overruns.
        let mut cold = controller(&blob);
        let tight = cold.decide_cycles() + FIRST_QUERY_FACTOR * cold.query_cycles();
        counter.begin();
        let d = cold.decide(&s[1], tight, &mut counter).unwrap();
        assert!(d.late && d.queries == 1, "{name}: {d:?}");
    }
}

#[test]
fn an_inconsistent_calibration_is_refused_and_nothing_changes() {
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let mut ctl = controller(&blob);
    ctl.decide(&[0.1, 0.0], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    let had = ctl.query_costs();
    for bad in [
        QueryCosts {
            max: 10,
            min: 20,
            scaled: 0,
        },
        QueryCosts {
            max: 0,
            min: 5,
            scaled: 0,
        },
        QueryCosts {
            max: 5,
            min: 0,
            scaled: 0,
        },
    ] {
        assert_eq!(
            ctl.set_query_costs(bad),
            Err(CalibrationError::Inconsistent)
        );
        assert_eq!(ctl.query_costs(), had);
    }
    let s: String = CalibrationError::Inconsistent.to_string();
    assert!(!s.contains('\n'));
    assert_eq!(ctl.set_query_costs(QueryCosts::default()), Ok(()));
}

#[test]
fn an_exhaustive_scan_cut_short_reports_what_it_scanned() {
    let blob = testkit::tracking_exhaustive(256).to_blob().unwrap();
    let mut ctl = controller(&blob);
    ctl.decide(&[0.3], UNLIMITED, &mut SimCounter::new())
        .unwrap();
    let d = ctl
        .decide(&[0.3], ctl.budget_for(255), &mut SimCounter::new())
        .unwrap();
    assert_eq!((d.queries, d.bits, d.truncated), (255, 7, true));
    let d = ctl
        .decide(&[0.3], ctl.budget_for(256), &mut SimCounter::new())
        .unwrap();
    assert_eq!((d.queries, d.bits, d.truncated), (256, 8, false));
}

#[test]
fn the_bound_is_what_the_contract_says() {
    let mut c = QueryCosts::default();
    // Before a measurement: the first-query factor times the model.
    assert_eq!(c.bound(1000, 0), FIRST_QUERY_FACTOR * 1000);
    c.observe_fixed(1000, 500, 1500);
    assert_eq!(
        c.bound(1000, 0),
        3000,
        "the fixed part 3x slower scales the first bound"
    );
    c.observe(100);
    // One query measured: the fixed part's scaling no longer floors it.
    assert_eq!(c.bound(1000, 0), 100);
    // Declared ±50%: three times the fastest; ±20%: 1.5 times.
    assert_eq!(c.bound(1000, 50), 300);
    assert_eq!(c.bound(1000, 20), 150);
    // Beyond 90% counts as 90%: 19 times.
    assert_eq!(c.bound(1000, 200), c.bound(1000, 90));
    assert!((1899..=1900).contains(&c.bound(1000, 90)));
    // Slowest plus spread.
    c.observe(160);
    assert_eq!(c.bound(1000, 0), 220);
}

#[test]
fn only_the_models_own_counter_skips_the_first_query_factor() {
    let blob = testkit::pendulum_bas(8, MathKernel::Exact)
        .to_blob()
        .unwrap();
    let one = controller(&blob).budget_for(1);
    let d = controller(&blob)
        .decide(&[0.1, 0.0], one, &mut SimCounter::new())
        .unwrap();
    assert_eq!((d.queries, d.late), (1, false));
    // A counter that charges exactly the model but is not the model's: the factor holds.
    let mut exact = StressCounter::new((1, 1), (1, 1), 0, 1, 0);
    let d = controller(&blob)
        .decide(&[0.1, 0.0], one, &mut exact)
        .unwrap();
    assert_eq!((d.queries, d.late), (0, false));
}
