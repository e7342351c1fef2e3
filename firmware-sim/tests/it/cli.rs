//! Tests of the `firmware-sim` binary: outputs parse and agree with the library; bad input
//! gives one `error:` line and a non-zero exit, never a panic.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};

const BIN: &str = env!("CARGO_BIN_EXE_firmware-sim");

fn sim(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().expect("binary runs")
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).unwrap()
}

fn ok(args: &[&str]) -> String {
    let o = sim(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    stdout(&o)
}

/// Asserts a clean one-line failure and returns the message.
fn fails(args: &[&str]) -> String {
    let o = sim(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert!(err.starts_with("error: "), "{args:?}: {err}");
    assert!(
        err.ends_with('\n') && err.lines().count() == 1,
        "{args:?}: {err:?}"
    );
    assert!(o.stdout.is_empty(), "{args:?}: stdout {}", stdout(&o));
    err
}

struct Files {
    dir: tempfile::TempDir,
}

impl Files {
    fn new() -> Self {
        Files {
            dir: tempfile::tempdir().unwrap(),
        }
    }

    fn write(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn run_json_has_the_fields() {
    let f = Files::new();
    let blob = f.write("pd.bas", &common::pd_blob(8));
    let out = ok(&[
        "run",
        "--policy",
        s(&blob),
        "--episodes",
        "3",
        "--steps",
        "500",
        "--seed",
        "4",
        "--json",
    ]);
    assert_eq!(out.lines().count(), 1, "{out}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["domain"], "pendulum");
    assert_eq!(v["controller"], "bas");
    assert_eq!(v["episodes"], 3);
    assert_eq!(v["success_rate"], 1.0);
    assert_eq!(v["mean_steps"], 500.0);
    for key in [
        "mean_return",
        "mean_discounted_return",
        "mean_bits_resolved",
    ] {
        assert!(v[key].is_number(), "{key}");
    }
    assert_eq!(v["mean_bits_resolved"], 8.0);
    assert_eq!(v["mean_abs_action"].as_array().unwrap().len(), 1);
    assert_eq!(v["histogram"][0]["counts"].as_array().unwrap().len(), 50);
    assert_eq!(v["truncated_decisions"], 0);
    assert_eq!(v["decide_errors"], 0);
    assert!(v["budget_cycles"].is_null());
    let bytes = common::pd_blob(8);
    let ctl = Controller::new(Policy::new_checked(&bytes).unwrap());
    assert_eq!(v["full_decision_cycles"], ctl.budget_for(8));
    assert_eq!(v["per_episode"].as_array().unwrap().len(), 3);

    // The same run through the library gives the same numbers.
    let plant =
        firmware_sim::plants::build(firmware_sim::plants::Domain::Pendulum, &Default::default())
            .unwrap();
    let mut ctl = ctl;
    let cfg = firmware_sim::LoopConfig {
        episodes: 3,
        steps: Some(500),
        seed: 4,
        ..Default::default()
    };
    let r = firmware_sim::run(plant.as_ref(), &mut ctl, &cfg).unwrap();
    assert_eq!(v["mean_return"].as_f64().unwrap(), r.mean_return);

    // A small budget is reported and truncates.
    let budget = ctl.budget_for(3).to_string();
    let out = ok(&[
        "run",
        "--policy",
        s(&blob),
        "--episodes",
        "1",
        "--steps",
        "50",
        "--budget-cycles",
        &budget,
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["budget_cycles"].as_u64().unwrap().to_string(), budget);
    assert_eq!(v["truncated_decisions"], 50);
    assert_eq!(v["mean_bits_resolved"], 3.0);
}

#[test]
fn run_human_summary_and_options() {
    let f = Files::new();
    let blob = f.write("pd.bas", &common::pd_blob(8));
    let out = ok(&[
        "run",
        "--policy",
        s(&blob),
        "--domain",
        "pendulum",
        "--episodes",
        "2",
        "--steps",
        "100",
        "--noise",
        "0",
        "--sensor-noise",
        "0.001",
        "--period",
        "0.1",
    ]);
    assert!(out.contains("success rate 1.000"), "{out}");
    assert!(out.contains("controller bas"), "{out}");
    assert!(
        out.starts_with("pendulum: 2 episodes of up to 100 steps"),
        "{out}"
    );
}

#[test]
fn run_writes_the_trace_atomically() {
    let f = Files::new();
    let blob = f.write("pd.bas", &common::pd_blob(8));
    let trace = f.path("trace.csv");
    let args = [
        "run",
        "--policy",
        s(&blob),
        "--episodes",
        "2",
        "--steps",
        "20",
        "--trace",
        s(&trace),
        "--json",
    ];
    ok(&args);
    let text = std::fs::read_to_string(&trace).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("episode,step,s0,s1,a0,bits,reward,terminal")
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 40);
    assert!(rows[0].starts_with("0,0,") && rows[39].starts_with("1,19,"));
    for row in &rows {
        let cols: Vec<&str> = row.split(',').collect();
        assert_eq!(cols.len(), 8);
        let a: f64 = cols[4].parse().unwrap();
        assert!((-50.0..=50.0).contains(&a));
        assert_eq!(cols[5], "8");
    }
    // Only the trace and the blob are in the directory: the temporary file was renamed.
    let names: Vec<_> = std::fs::read_dir(f.dir.path()).unwrap().collect();
    assert_eq!(names.len(), 2);
    // Same seed, same trace, byte for byte.
    ok(&args);
    assert_eq!(std::fs::read_to_string(&trace).unwrap(), text);
    // Trace into a directory that does not exist: a write error naming the file.
    let o = sim(&[
        "run",
        "--policy",
        s(&blob),
        "--episodes",
        "1",
        "--steps",
        "2",
        "--trace",
        s(&f.path("missing/trace.csv")),
    ]);
    let err = stderr(&o);
    assert_ne!(o.status.code(), Some(0));
    assert!(
        err.starts_with("error: cannot write") && err.contains("trace.csv"),
        "{err}"
    );
}

#[test]
fn decide_matches_the_runtime() {
    let f = Files::new();
    let bytes = common::pd_blob(8);
    let blob = f.write("pd.bas", &bytes);
    let states: Vec<[f32; 2]> = vec![
        [0.0, 0.0],
        [0.1, -0.25],
        [-0.3, 0.7],
        [1.0e-3, 2.5e-7],
        [0.123_456_79, -1.5],
        [3.0, 3.0],
    ];
    let mut csv = String::from("s0,s1\n");
    for st in &states {
        csv.push_str(&format!("{},{}\n", st[0], st[1]));
    }
    let path = f.write("states.csv", csv.as_bytes());
    let mut ctl = Controller::new(Policy::new_checked(&bytes).unwrap());
    for budget in [None, Some(ctl.budget_for(4))] {
        let mut args = vec!["decide", "--policy", s(&blob), "--states", s(&path)];
        let b = budget.map(|b| b.to_string());
        if let Some(b) = &b {
            args.extend(["--budget-cycles", b.as_str()]);
        }
        let out = ok(&args);
        let mut lines = out.lines();
        assert_eq!(lines.next(), Some("s0,s1,action0,bits"));
        let rows: Vec<&str> = lines.collect();
        assert_eq!(rows.len(), states.len());
        for (row, st) in rows.iter().zip(&states) {
            let d = ctl
                .decide(st, budget.unwrap_or(UNLIMITED), &mut SimCounter::new())
                .unwrap();
            let cols: Vec<&str> = row.split(',').collect();
            // Round trip: the printed values parse back to the same f32 bits.
            assert_eq!(cols[0].parse::<f32>().unwrap().to_bits(), st[0].to_bits());
            assert_eq!(cols[1].parse::<f32>().unwrap().to_bits(), st[1].to_bits());
            assert_eq!(
                cols[2].parse::<f32>().unwrap().to_bits(),
                d.action[0].to_bits()
            );
            assert_eq!(cols[3], d.bits.to_string());
        }
    }
}

#[test]
fn info_summarises_the_blob() {
    let f = Files::new();
    let bytes = common::pd_blob(8);
    let blob = f.write("pd.bas", &bytes);
    let out = ok(&["info", "--policy", s(&blob)]);
    assert!(
        out.contains("domain pendulum") && out.contains("controller bas"),
        "{out}"
    );
    assert!(
        out.contains(&format!("blob {} bytes", bytes.len())),
        "{out}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&ok(&["info", "--policy", s(&blob), "--json"])).unwrap();
    let ctl = Controller::new(Policy::new_checked(&bytes).unwrap());
    assert_eq!(v["full_decision_cycles"], ctl.budget_for(8));
    assert_eq!(v["actions"][0]["bits"], 8);
}

#[test]
fn every_command_has_help() {
    for cmd in [
        &["--help"][..],
        &["run", "--help"],
        &["decide", "--help"],
        &["info", "--help"],
    ] {
        let out = ok(cmd);
        assert!(out.contains("Usage:"), "{cmd:?}");
    }
    assert!(ok(&["run", "--help"]).contains("--budget-cycles"));
}

#[test]
fn bad_run_input_is_one_line_and_exit_2() {
    let f = Files::new();
    let blob = f.write("pd.bas", &common::pd_blob(8));
    let b = s(&blob);
    let e = fails(&["run", "--policy", b, "--domain", "cartpole"]);
    assert!(e.contains("unknown domain `cartpole`"), "{e}");
    let missing = f.path("nope.bas");
    let e = fails(&["run", "--policy", s(&missing)]);
    assert!(e.contains("cannot read") && e.contains("nope.bas"), "{e}");
    let junk = f.write("junk.bas", b"definitely not a policy");
    let e = fails(&["run", "--policy", s(&junk)]);
    assert!(e.contains("junk.bas") && e.contains("bad magic"), "{e}");
    let mut corrupt = common::pd_blob(8);
    let mid = corrupt.len() / 2;
    corrupt[mid] ^= 0x40;
    let corrupt = f.write("corrupt.bas", &corrupt);
    let e = fails(&["run", "--policy", s(&corrupt)]);
    assert!(e.contains("is not a valid policy"), "{e}");
    let e = fails(&["run", "--policy", b, "--domain", "car-on-hill"]);
    assert!(
        e.contains("does not match") && e.contains("pendulum"),
        "{e}"
    );
    let tracking = f.write("tracking.bas", &common::tracking_blob());
    let e = fails(&["run", "--policy", s(&tracking)]);
    assert!(e.contains("`tracking` is not a simulated plant"), "{e}");
    let e = fails(&["run", "--policy", b, "--episodes", "0"]);
    assert!(e.contains("episodes"), "{e}");
    let e = fails(&["run", "--policy", b, "--steps", "0"]);
    assert!(e.contains("steps"), "{e}");
    let e = fails(&["run", "--policy", b, "--noise", "-1"]);
    assert!(e.contains("noise") && e.contains("-1"), "{e}");
    let e = fails(&["run", "--policy", b, "--noise", "nan"]);
    assert!(e.contains("noise"), "{e}");
    let e = fails(&["run", "--policy", b, "--sensor-noise", "-0.5"]);
    assert!(e.contains("sensor noise"), "{e}");
    let e = fails(&["run", "--policy", b, "--period", "0.3"]);
    assert!(e.contains("control period"), "{e}");
    let e = fails(&["run", "--policy", b, "--episodes", "-3"]);
    assert!(e.contains("--episodes"), "{e}");
    let e = fails(&["run", "--policy", b, "--budget-cycles", "lots"]);
    assert!(e.contains("--budget-cycles"), "{e}");
    fails(&["run", "--policy", b, "--frobnicate"]);
    let e = fails(&["run"]);
    assert!(e.contains("--policy"), "{e}");
    fails(&[]);
    fails(&["fly"]);
}

#[test]
fn bad_states_are_one_line_and_exit_2() {
    let f = Files::new();
    let blob = f.write("pd.bas", &common::pd_blob(8));
    let b = s(&blob);
    let decide = |name: &str, text: &str| {
        let p = f.write(name, text.as_bytes());
        fails(&["decide", "--policy", b, "--states", s(&p)])
    };
    let e = decide("malformed.csv", "s0,s1\n0.1,0.2\n0.3,abc\n");
    assert!(
        e.contains("malformed.csv line 3, column 2") && e.contains("`abc`"),
        "{e}"
    );
    let e = decide("nan.csv", "s0,s1\n0.1,0.2\n0.0,0.0\nNaN,0.5\n");
    assert!(
        e.contains("nan.csv line 4, column 1") && e.contains("not finite"),
        "{e}"
    );
    let e = decide("inf.csv", "s0,s1\n0.1,inf\n");
    assert!(
        e.contains("line 2, column 2") && e.contains("not finite"),
        "{e}"
    );
    let e = decide("header.csv", "theta,theta_dot\n0.1,0.2\n");
    assert!(e.contains("expected header `s0,s1`"), "{e}");
    let e = decide("three.csv", "s0,s1,s2\n0.1,0.2,0.3\n");
    assert!(e.contains("expected header `s0,s1`"), "{e}");
    let e = decide("short.csv", "s0,s1\n0.1,0.2\n0.3\n");
    assert!(
        e.contains("short.csv line 3") && e.contains("expected 2 columns"),
        "{e}"
    );
    let e = decide("empty.csv", "");
    assert!(e.contains("expected header `s0,s1`"), "{e}");
    let e = decide("quote.csv", "s0,s1\n\"0.1,0.2\n");
    assert!(e.contains("quote.csv"), "{e}");
    let bad_utf8 = f.write("utf8.csv", b"s0,s1\n0.1,\xff\xfe\n");
    let e = fails(&["decide", "--policy", b, "--states", s(&bad_utf8)]);
    assert!(e.contains("utf8.csv"), "{e}");
    let e = fails(&["decide", "--policy", b, "--states", s(&f.path("none.csv"))]);
    assert!(e.contains("cannot read") && e.contains("none.csv"), "{e}");
    let e = fails(&[
        "decide",
        "--policy",
        s(&f.path("none.bas")),
        "--states",
        "x",
    ]);
    assert!(e.contains("none.bas"), "{e}");
    fails(&["decide", "--policy", b]);
    fails(&["info", "--policy", s(&f.path("none.bas"))]);
}
