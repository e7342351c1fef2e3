//! The double integrator's `--quick` preset end to end (train, test, write CSV, JSON and
//! plots), checking the direction of every effect it shows, not exact numbers; and that
//! two shards merged give byte for byte what a single run writes.

use std::path::Path;

use bas_trainer::experiment::shard::merge_partials;
use bas_trainer::experiment::{run_one, Protocol, Shard};

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn mean(s: &serde_json::Value, group: &str, series: &str, x: f64, metric: &str) -> f64 {
    s["curves"]["points"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["group"] == group && p["series"] == series && p["x"].as_f64() == Some(x))
        .unwrap_or_else(|| panic!("no point {group} {series} {x}"))["metrics"][metric]["mean"]
        .as_f64()
        .unwrap()
}

#[test]
fn double_integrator_quick_shows_the_papers_effects() {
    let tmp = tempfile::tempdir().unwrap();
    let p = Protocol::of("double-integrator", true, None, None, 0).unwrap();
    let rows = run_one(&p, tmp.path(), None).unwrap();
    assert!(!rows.is_empty());
    let dir = tmp.path().join("double-integrator");
    for f in [
        "summary.json",
        "records.csv",
        "curves.csv",
        "learning_curves.png",
        "learning_curves.svg",
        "learning_success.png",
    ] {
        let len = std::fs::metadata(dir.join(f)).unwrap().len();
        assert!(len > 100, "{f} is {len} bytes");
    }
    let s = summary(&dir);
    let Protocol::DoubleIntegrator(di) = &p else {
        unreachable!()
    };
    let emax = *di.curve_episodes.iter().max().unwrap() as f64;
    let emin = *di.curve_episodes.iter().min().unwrap() as f64;
    let r = |c: &str, x: f64| mean(&s, "learning", c, x, "return");
    // Figure 3: BAS beats every discrete controller and the exhaustive one ...
    for c in ["discrete:3", "discrete:9", "exhaustive:256"] {
        assert!(
            r("bas", emax) > r(c, emax),
            "bas {} vs {c} {}",
            r("bas", emax),
            r(c, emax)
        );
    }
    // ... the exhaustive 256-action controller beats the discrete ones ...
    assert!(r("exhaustive:256", emax) > r("discrete:3", emax));
    assert!(r("exhaustive:256", emax) > r("discrete:9", emax));
    // ... more discrete actions do better ...
    assert!(r("discrete:9", emax) > r("discrete:3", emax));
    // ... and BAS improves with more training episodes.
    assert!(r("bas", emax) > r("bas", emin));
    // The cost of exhaustive search: 256 block evaluations against BAS's 8 x 2 = 16.
    let cost = |c: &str, m: &str| mean(&s, "cost", c, 0.0, m);
    assert_eq!(cost("bas", "queries"), 8.0);
    assert_eq!(cost("exhaustive:256", "queries"), 256.0);
    assert_eq!(
        cost("exhaustive:256", "block_evals") / cost("bas", "block_evals"),
        16.0
    );
    assert!(cost("exhaustive:256", "cycles") > 10.0 * cost("bas", "cycles"));

    // Two shards, merged, write the same bytes as a single run (of fewer repetitions,
    // to keep the test short).
    let p = Protocol::of("double-integrator", true, Some(4), None, 0).unwrap();
    let single = tempfile::tempdir().unwrap();
    run_one(&p, single.path(), None).unwrap();
    let dir = single.path().join("double-integrator");
    let shards = tempfile::tempdir().unwrap();
    for k in 1..=2 {
        let rows = run_one(&p, shards.path(), Some(Shard { k, n: 2 })).unwrap();
        assert!(rows.is_empty());
    }
    let merged = merge_partials(&[shards.path().to_path_buf()]).unwrap();
    assert_eq!(merged.len(), 1);
    let out = tempfile::tempdir().unwrap();
    merged[0]
        .0
        .finish(&merged[0].1, &out.path().join("double-integrator"))
        .unwrap();
    for f in ["summary.json", "records.csv", "curves.csv"] {
        assert_eq!(
            std::fs::read(dir.join(f)).unwrap(),
            std::fs::read(out.path().join("double-integrator").join(f)).unwrap(),
            "{f} differs between a single run and merged shards"
        );
    }
    // A missing shard is refused.
    std::fs::remove_file(shards.path().join("double-integrator/partial-2-of-2.json")).unwrap();
    let e = merge_partials(&[shards.path().to_path_buf()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("2/2 is missing"), "{e}");
}

/// The bicycle's quick preset: every controller and episode count has its point and
/// plots, and Lagoudakis & Parr's five actions move one variable at a time, so the mean
/// shares of the two ranges add up to at most one.
#[test]
fn bicycle_quick_runs_every_controller() {
    let tmp = tempfile::tempdir().unwrap();
    let p = Protocol::of("bicycle", true, None, None, 0).unwrap();
    let rows = run_one(&p, tmp.path(), None).unwrap();
    let Protocol::Bicycle(b) = &p else {
        unreachable!()
    };
    assert_eq!(rows.len(), b.controllers.len() * b.episodes.len());
    let dir = tmp.path().join("bicycle");
    for f in ["success.png", "steps.png", "torque.svg", "displacement.png"] {
        let len = std::fs::metadata(dir.join(f)).unwrap().len();
        assert!(len > 100, "{f} is {len} bytes");
    }
    let s = summary(&dir);
    for c in &b.controllers {
        for &e in &b.episodes {
            let m = |metric: &str| mean(&s, "learning", c, e as f64, metric);
            let (t, d) = (m("abs_torque") / 2.0, m("abs_displacement") / 0.02);
            assert!(t <= 1.0 + 1e-9 && d <= 1.0 + 1e-9, "{c} {e}: {t} {d}");
            if c == "axes" {
                assert!(
                    t + d <= 1.0 + 1e-6,
                    "axes {e}: |T| share {t} + |d| share {d}"
                );
            }
            assert!(m("steps") >= 1.0 && m("steps") <= b.horizon as f64);
        }
    }

    // The controllers run apart, as two sweeps, merge into what the single run wrote.
    let parts = tempfile::tempdir().unwrap();
    let (first, second) = b.controllers.split_at(3);
    for (dir, ctls) in [("a", first), ("b", second)] {
        let sub = p.clone().bicycle_subset(ctls, &[]).unwrap();
        run_one(&sub, &parts.path().join(dir), None).unwrap();
    }
    let merged = merge_partials(&[parts.path().to_path_buf()]).unwrap();
    assert_eq!(merged.len(), 1);
    assert_eq!(merged[0].0, p);
    let out = tempfile::tempdir().unwrap();
    merged[0].0.finish(&merged[0].1, out.path()).unwrap();
    for f in ["summary.json", "records.csv", "curves.csv"] {
        assert_eq!(
            std::fs::read(dir.join(f)).unwrap(),
            std::fs::read(out.path().join(f)).unwrap(),
            "{f} differs between a single run and its controllers' sweeps merged"
        );
    }
    // A controller in two sweeps is refused, as any other difference in settings is.
    let e = merge_partials(&[parts.path().join("a"), dir.clone()])
        .unwrap_err()
        .to_string();
    assert!(e.contains("different settings"), "{e}");
}
