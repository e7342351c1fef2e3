//! The budget overrun table of BENCHMARKS.md ("Budget overruns", issue 35): the committed
//! blobs of every controller kind decide their committed states at budgets from 10% to
//! 100% of a full decision under the model, on counters that run k = 2, 3, 5 times the
//! model on the queries only, the fixed part only, or both, and with seeded ±20% and ±50%
//! jitter per query; controllers reused across decisions and new for each one. Counts
//! overruns (measured cycles above a budget that covered the fixed part), those not
//! reported by `Decision::late`, and the worst overrun as a multiple of its budget.
//!
//!   cargo run --release -p bas-runtime --features testkit --example overruns

use bas_runtime::testkit::StressCounter;
use bas_runtime::{Controller, CostModel, Decision, Policy};

/// The decision's late flag. (The "before" column of BENCHMARKS.md ran this program on
/// the older runtime with this body `false` and `model` returning the default: it had
/// neither.)
fn late(d: &Decision) -> bool {
    d.late
}

/// The default model declaring `jitter` percent.
fn model(jitter: u8) -> CostModel {
    CostModel::default().with_jitter(jitter)
}

const BLOBS: [(&str, &str, &str); 7] = [
    ("bas", "pendulum-bas8-exact.bas", "pendulum.states"),
    ("seq", "pendulum-seq8-exact.bas", "pendulum.states"),
    (
        "levels",
        "car-compact-trees-levels8.bas",
        "car-on-hill.states",
    ),
    ("trees", "car-trees-bas8.bas", "car-on-hill.states"),
    (
        "discrete",
        "pendulum-discrete3-exact.bas",
        "pendulum.states",
    ),
    ("aam", "pendulum-aam8-exact.bas", "pendulum.states"),
    (
        "exhaustive",
        "pendulum-exhaustive256-exact.bas",
        "pendulum.states",
    ),
];

fn dir() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware/blobs")
}

fn states(file: &str) -> Vec<Vec<f32>> {
    std::fs::read_to_string(dir().join(file))
        .expect("states file")
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            l.split_whitespace()
                .map(|t| t.parse().expect("f32"))
                .collect()
        })
        .collect()
}

#[derive(Default)]
struct Row {
    decisions: u32,
    overruns: u32,
    unreported: u32,
    below_fixed: u32,
    below_fixed_unreported: u32,
    worst: f64,
    per_kind: Vec<u32>,
}

/// One scenario over every blob: fixed part and queries at `fixed` and `query` times the
/// model, `jitter`% per query (declared to the controller when `declared`).
fn scenario(fixed: u32, query: u32, jitter: u32, declared: bool, fresh: bool) -> Row {
    let mut row = Row::default();
    for (i, (_, blob, states_file)) in BLOBS.iter().enumerate() {
        let bytes = std::fs::read(dir().join(blob)).expect("blob");
        let m = model(if declared { jitter as u8 } else { 0 });
        let new =
            || Controller::with_cost_model(Policy::new_checked(&bytes).expect("blob loads"), m);
        let mut ctl = new();
        let full = ctl.full_budget();
        let mut counter = StressCounter::new(
            (fixed, 1),
            (query, 1),
            jitter,
            35 + i as u64,
            u32::MAX - 50_000,
        );
        let mut kind_overruns = 0;
        for s in states(states_file) {
            for pct in (10..=100).step_by(10) {
                if fresh {
                    ctl = new();
                }
                let budget = (u64::from(full) * pct / 100) as u32;
                counter.begin();
                let d = ctl.decide(&s, budget, &mut counter).expect("good state");
                let spent = counter.spent();
                row.decisions += 1;
                if budget < counter.fixed_cycles() {
                    row.below_fixed += 1;
                    row.below_fixed_unreported += u32::from(!late(&d));
                } else if spent > budget {
                    row.overruns += 1;
                    kind_overruns += 1;
                    row.unreported += u32::from(!late(&d));
                    row.worst = row.worst.max(f64::from(spent) / f64::from(budget));
                }
            }
        }
        row.per_kind.push(kind_overruns);
    }
    row
}

fn main() {
    let kinds: Vec<&str> = BLOBS.iter().map(|b| b.0).collect();
    println!(
        "| counter | controller | decisions | overruns | unreported | worst (x budget) | below fixed part (unreported) | overruns by kind ({}) |",
        kinds.join(" / ")
    );
    println!("|---|---|---:|---:|---:|---:|---:|---|");
    let mut scenarios = Vec::new();
    for k in [2, 3, 5] {
        scenarios.push((format!("queries x{k}"), 1, k, 0, false));
        scenarios.push((format!("fixed part x{k}"), k, 1, 0, false));
        scenarios.push((format!("both x{k}"), k, k, 0, false));
    }
    for j in [20, 50] {
        scenarios.push((format!("±{j}% jitter, undeclared"), 1, 1, j, false));
        scenarios.push((format!("±{j}% jitter, declared"), 1, 1, j, true));
    }
    for (name, fixed, query, jitter, declared) in scenarios {
        for fresh in [false, true] {
            let r = scenario(fixed, query, jitter, declared, fresh);
            let per: Vec<String> = r.per_kind.iter().map(u32::to_string).collect();
            println!(
                "| {name} | {} | {} | {} | {} | {:.2} | {} ({}) | {} |",
                if fresh { "new" } else { "reused" },
                r.decisions,
                r.overruns,
                r.unreported,
                r.worst,
                r.below_fixed,
                r.below_fixed_unreported,
                per.join(" / ")
            );
        }
    }
}
