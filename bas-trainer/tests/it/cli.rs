//! The real `bas-trainer` binary: a small pipeline, determinism, and every kind of bad
//! input giving one clear line and a non-zero exit.

use std::path::Path;
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bas-trainer"))
}

fn run(args: &[&str]) -> Output {
    bin().args(args).output().unwrap()
}

fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Fails with exit status 2 and a single `error:` line mentioning `want`.
fn fails(args: &[&str], want: &str) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    assert!(err.contains(want), "{args:?}: '{err}' lacks '{want}'");
    assert!(!err.contains("panicked") && !err.contains("RUST_BACKTRACE"));
}

fn as_refs(v: &[String]) -> Vec<&str> {
    v.iter().map(String::as_str).collect()
}

fn p(dir: &Path, name: &str) -> String {
    dir.join(name).to_string_lossy().into_owned()
}

#[test]
fn collect_train_inspect_expand() {
    let dir = tempfile::tempdir().unwrap();
    let samples = p(dir.path(), "s.csv");
    let out = ok(&[
        "collect",
        "--domain",
        "pendulum",
        "--episodes",
        "30",
        "--seed",
        "3",
        "--out",
        &samples,
    ]);
    // In a pipe the progress bar draws nothing: only the summary line.
    assert_eq!(String::from_utf8_lossy(&out.stderr).lines().count(), 1);
    let text = std::fs::read_to_string(&samples).unwrap();
    assert!(text.starts_with(
        "episode,step,theta,theta_dot,force,reward,next_theta,next_theta_dot,terminated,truncated\n"
    ));

    let blob = p(dir.path(), "p.bas");
    let out = ok(&[
        "train",
        "--domain",
        "pendulum",
        "--algo",
        "lspi",
        "--controller",
        "bas",
        "--bits",
        "8",
        "--samples",
        &samples,
        "--out",
        &blob,
        "--json",
    ]);
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(report["report"]["lspi"]["iterations"].as_u64().unwrap() >= 1);

    let out = ok(&["inspect", &blob, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["domain"], "pendulum");
    assert_eq!(v["controller"]["kind"], "bas");
    assert_eq!(v["gamma"].as_f64().unwrap() as f32, 0.95);
    assert_eq!(v["math_kernel"], "exact");
    assert_eq!(v["actions"][0]["bits"], 8);
    assert_eq!(v["actions"][0]["skew"]["kind"], "linear");
    assert_eq!(v["basis"]["kind"], "rbf");
    assert_eq!(v["basis"]["kernel"], "distance");
    assert_eq!(v["basis"]["constant"], true);
    assert_eq!(v["basis"]["centres"].as_array().unwrap().len(), 27);
    assert_eq!(
        v["basis"]["centres"][1],
        serde_json::json!([-1.0, -1.0, 0.0])
    );
    assert_eq!(v["normalisation"][2]["scale"], 50.0);
    let w = v["weights"].as_array().unwrap();
    assert_eq!((w.len(), w[0].as_array().unwrap().len()), (2, 28));

    let binary = p(dir.path(), "b.csv");
    ok(&[
        "expand",
        "--samples",
        &samples,
        "--bits",
        "3",
        "--range=-50,50",
        "--out",
        &binary,
    ]);
    let b = std::fs::read_to_string(&binary).unwrap();
    let mut lines = b.lines();
    assert_eq!(
        lines.next().unwrap(),
        "s0,s1,point0,decision0,reward,next_s0,next_s1,next_point0,discount"
    );
    assert_eq!(lines.count(), 3 * (text.lines().count() - 1));
}

#[test]
fn same_seed_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let mut blobs = Vec::new();
    let mut csvs = Vec::new();
    for i in 0..2 {
        let s = p(dir.path(), &format!("s{i}.csv"));
        ok(&[
            "collect",
            "--domain",
            "car-on-hill",
            "--episodes",
            "20",
            "--seed",
            "5",
            "--out",
            &s,
        ]);
        csvs.push(std::fs::read(&s).unwrap());
        let b = p(dir.path(), &format!("t{i}.bas"));
        ok(&[
            "train",
            "--domain",
            "car-on-hill",
            "--algo",
            "fqi-trees",
            "--controller",
            "bas",
            "--bits",
            "3",
            "--trees",
            "4",
            "--fqi-iterations",
            "5",
            "--episodes",
            "20",
            "--seed",
            "5",
            "--out",
            &b,
        ]);
        blobs.push(std::fs::read(&b).unwrap());
    }
    assert_eq!(csvs[0], csvs[1]);
    assert_eq!(blobs[0], blobs[1]);
}

#[test]
fn bad_input_is_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = p(dir.path(), "o.bas");
    let good = p(dir.path(), "good.csv");
    ok(&[
        "collect",
        "--domain",
        "pendulum",
        "--episodes",
        "3",
        "--out",
        &good,
    ]);
    let t = |extra: &[&str]| {
        let mut v = vec!["train", "--domain", "pendulum", "--out", &out];
        v.extend_from_slice(extra);
        v.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };

    fails(
        &[
            "collect",
            "--domain",
            "moon",
            "--episodes",
            "3",
            "--out",
            &out,
        ],
        "moon",
    );
    fails(
        &[
            "collect",
            "--domain",
            "pendulum",
            "--episodes",
            "-3",
            "--out",
            &out,
        ],
        "-3",
    );
    fails(
        &[
            "collect",
            "--domain",
            "pendulum",
            "--episodes",
            "0",
            "--out",
            &out,
        ],
        "at least 1",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--controller", "bass"])),
        "unknown controller",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--controller", "discrete:1"])),
        "discrete:1",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--algo", "sarsa"])),
        "expected lspi, fqi or fqi-trees",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--bits", "0"])),
        "expected 1 to 24",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--bits", "25"])),
        "expected 1 to 24",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--kernel", "approx"])),
        "math kernel",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--gamma", "1.5"])),
        "gamma",
    );
    fails(&as_refs(&t(&["--episodes", "5", "--noise", "-1"])), "noise");
    fails(
        &as_refs(&t(&["--episodes", "5", "--ridge", "-0.001"])),
        "--ridge",
    );
    fails(
        &as_refs(&t(&["--episodes", "5", "--ridge", "inf"])),
        "--ridge",
    );
    fails(&as_refs(&t(&[])), "--episodes N");
    fails(
        &[
            "experiment",
            "car-on-hill",
            "--quick",
            "--mirror",
            "--out",
            &out,
        ],
        "--mirror: only the pendulum experiment",
    );
    fails(
        &[
            "train",
            "--domain",
            "car-on-hill",
            "--algo",
            "fqi-trees",
            "--episodes",
            "5",
            "--mirror",
            "--out",
            &out,
        ],
        "--mirror: car-on-hill is not symmetric",
    );
    fails(
        &as_refs(&t(&["--samples", "/nonexistent/s.csv"])),
        "/nonexistent/s.csv",
    );
    // Samples of the wrong shape for the domain.
    fails(
        &[
            "train",
            "--domain",
            "pendulum",
            "--samples",
            &good,
            "--out",
            &out,
            "--controller",
            "exhaustive:1",
        ],
        "exhaustive:1",
    );

    let bad = p(dir.path(), "bad.csv");
    std::fs::write(
        &bad,
        "episode,step,s0,s1,a0,reward,next_s0,next_s1,terminal\n0,0,0.1,0.2,3,-1,0.1,oops,0\n",
    )
    .unwrap();
    fails(
        &as_refs(&t(&["--samples", &bad])),
        "line 2, column 8 (next_s1)",
    );
    std::fs::write(
        &bad,
        "episode,step,s0,s1,a0,reward,next_s0,next_s1,terminal\n0,0,0.1,inf,3,-1,0.1,0.2,0\n",
    )
    .unwrap();
    fails(&as_refs(&t(&["--samples", &bad])), "not finite");

    fails(
        &[
            "expand",
            "--samples",
            &good,
            "--bits",
            "8",
            "--range",
            "1,1",
            "--out",
            &out,
        ],
        "LO < HI",
    );
    fails(
        &[
            "expand",
            "--samples",
            &good,
            "--bits",
            "0",
            "--range=-50,50",
            "--out",
            &out,
        ],
        "bits",
    );

    let junk = p(dir.path(), "junk.bas");
    std::fs::write(&junk, b"BASP\x01garbage").unwrap();
    // The file, then the runtime's reason, once.
    fails(
        &["inspect", &junk],
        "junk.bas: policy blob checksum mismatch",
    );
    fails(&["inspect", "/nonexistent.bas"], "/nonexistent.bas");
    fails(&["frobnicate"], "frobnicate");
    // Nothing was written by any failed run.
    assert!(!Path::new(&out).exists());
}
