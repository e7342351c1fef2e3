//! Problem specs: the paper's three ship as spec files and train today's blobs byte for
//! byte; specs round-trip; logged CSVs are read by column names; bad specs and bad data
//! get one line naming where, and leave no file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use bas_trainer::problem::paper_spec;
use bas_trainer::Problem;
use firmware_sim::plants::Domain;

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

/// Fails with exit status 2 and one `error:` line that contains every one of `want`.
fn fails(args: &[&str], want: &[&str]) {
    let o = run(args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 1, "{args:?}: {err}");
    assert!(lines[0].starts_with("error: "), "{err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: '{err}' lacks '{w}'");
    }
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn spec_file(domain: Domain) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(paper_spec(domain).0)
}

fn s(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// The commands of tests/data/README.md: (domain, blob, extra train flags,
/// episodes, seed).
const REFERENCES: [(&str, &str, &[&str], &str, &str); 6] = [
    ("pendulum", "pendulum-lspi-bas8.bas", &[], "100", "3"),
    (
        "pendulum",
        "pendulum-lspi-discrete3.bas",
        &["--controller", "discrete:3"],
        "100",
        "3",
    ),
    (
        "pendulum",
        "pendulum-fqi-aam8.bas",
        &[
            "--controller",
            "aam",
            "--algo",
            "fqi",
            "--fqi-iterations",
            "30",
        ],
        "100",
        "3",
    ),
    (
        "double-integrator",
        "double-integrator-lspi-bas8.bas",
        &[],
        "100",
        "5",
    ),
    (
        "double-integrator",
        "double-integrator-lspi-discrete3.bas",
        &["--controller", "discrete:3"],
        "100",
        "5",
    ),
    (
        "car-on-hill",
        "car-on-hill-trees-bas4.bas",
        &[
            "--algo",
            "fqi-trees",
            "--bits",
            "4",
            "--trees",
            "4",
            "--fqi-iterations",
            "8",
        ],
        "30",
        "7",
    ),
];

#[test]
fn the_papers_specs_train_todays_blobs_byte_for_byte() {
    let dir = tempfile::tempdir().unwrap();
    for (domain, reference, extra, episodes, seed) in REFERENCES {
        let want = std::fs::read(data(reference)).unwrap();
        // Fresh episodes through --domain ...
        let out = s(&dir.path().join("a.bas"));
        let mut args = vec![
            "train",
            "--domain",
            domain,
            "--episodes",
            episodes,
            "--seed",
            seed,
            "--out",
            &out,
        ];
        args.extend_from_slice(extra);
        ok(&args);
        assert_eq!(std::fs::read(&out).unwrap(), want, "--domain: {reference}");
        // ... and the same episodes logged to CSV, learned through the spec file.
        let csv = s(&dir.path().join("s.csv"));
        let mut collect = vec![
            "collect",
            "--domain",
            domain,
            "--episodes",
            episodes,
            "--seed",
            seed,
            "--out",
            &csv,
        ];
        for pair in extra.chunks(2) {
            if matches!(pair[0], "--controller" | "--bits") {
                collect.extend_from_slice(pair);
            }
        }
        ok(&collect);
        let spec = s(&spec_file(domain.parse().unwrap()));
        let out = s(&dir.path().join("b.bas"));
        let mut args = vec![
            "train",
            "--spec",
            &spec,
            "--samples",
            &csv,
            "--seed",
            seed,
            "--out",
            &out,
        ];
        args.extend_from_slice(extra);
        ok(&args);
        assert_eq!(std::fs::read(&out).unwrap(), want, "--spec: {reference}");
    }
}

#[test]
fn specs_round_trip_and_print() {
    for d in Domain::ALL {
        let p = Problem::paper(d);
        assert_eq!(p.name, d.to_string());
        let again = Problem::from_toml(&p.to_toml(), "again.toml").unwrap();
        assert_eq!(again, p, "{d}");
        // `spec --domain` prints the shipped file, comments and all.
        let o = ok(&["spec", "--domain", &d.to_string()]);
        assert_eq!(String::from_utf8(o.stdout).unwrap(), paper_spec(d).1);
    }
}

/// The pendulum spec with `edit` applied to its text.
fn pendulum_spec(edit: impl FnOnce(String) -> String) -> String {
    edit(paper_spec(Domain::Pendulum).1.to_string())
}

#[test]
fn bad_specs_name_the_file_the_line_and_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("bad.toml");
    let name = s(&file);
    let csv = s(&dir.path().join("s.csv"));
    ok(&[
        "collect",
        "--domain",
        "pendulum",
        "--episodes",
        "3",
        "--out",
        &csv,
    ]);
    let out = s(&dir.path().join("o.bas"));
    let actions = "[[actions]]\nname = \"force\"\nunit = \"N\"\nrange = [-50.0, 50.0]\nbits = 8\n";
    let many_actions: String = (0..5)
        .map(|i| format!("[[actions]]\nname = \"f{i}\"\nrange = [-1.0, 1.0]\nbits = 4\n"))
        .collect();
    let many_states: String = (0..13)
        .map(|i| format!("[[states]]\nname = \"x{i}\"\nbounds = [-1.0, 1.0]\n"))
        .collect();
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            pendulum_spec(|t| t.replace("sigma = 1.0", "sigmaa = 1.0")),
            vec![":31:1:", "architecture.sigmaa", "unknown field `sigmaa`"],
        ),
        (
            pendulum_spec(|t| t.replace("discount = 0.95", "discount = \"high\"")),
            vec![":5:12:", "discount", "expected f64"],
        ),
        (
            pendulum_spec(|t| t.replace("bits = 8", "bits = 0")),
            vec![":25:1:", "actions[0].bits", "expected 1 to 24"],
        ),
        (
            pendulum_spec(|t| t.replace("levels = 3", "levels = 20")),
            vec![
                "architecture.levels",
                "8000 centres",
                "at most 4095 centres",
            ],
        ),
        (
            pendulum_spec(|t| t.replace("kind = \"lspi\"", "kind = \"fqi-trees\"")),
            vec!["learner.kind", "lspi or fqi for the rbf architecture"],
        ),
        (
            pendulum_spec(|t| t.replace("name = \"theta_dot\"", "name = \"theta\"")),
            vec![":15:", "states[1].name", "a name no other variable has"],
        ),
        (
            pendulum_spec(|t| t.replace(actions, &many_actions)),
            vec!["actions", "1 to 4 action variables"],
        ),
        (
            pendulum_spec(|t| t.replacen("[[states]]", &format!("{many_states}[[states]]"), 1)),
            vec!["states", "1 to 12 state variables"],
        ),
        (
            pendulum_spec(|t| t.replace("bounds = [-6.0, 6.0]", "bounds = [6.0, -6.0]")),
            vec!["states[1].bounds", "low < high"],
        ),
        (
            pendulum_spec(|t| t.replace("controller = \"bas\"", "controller = \"discrete:1\"")),
            vec![":6:", "controller", "unknown controller 'discrete:1'"],
        ),
        ("name = \n".to_string(), vec![":1:"]),
    ];
    for (text, want) in cases {
        std::fs::write(&file, &text).unwrap();
        let mut want = want;
        want.push(&name);
        fails(
            &["train", "--spec", &name, "--samples", &csv, "--out", &out],
            &want,
        );
        fails(&["check", "--spec", &name, "--samples", &csv], &want);
        assert!(!Path::new(&out).exists());
    }
}

/// A CSV as a foreign tool writes it: columns shuffled, extra ones, no step column,
/// Python's booleans, episode numbers as floats.
fn foreign(canonical: &str) -> String {
    let mut lines = canonical.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let order = [
        "next_theta_dot",
        "reward",
        "info",
        "force",
        "truncated",
        "theta_dot",
        "episode",
        "theta",
        "next_theta",
        "terminated",
        "wall_time",
    ];
    let mut out = order.join(",") + "\n";
    for line in lines {
        let fields: Vec<&str> = line.split(',').collect();
        let get = |name: &str| header.iter().position(|h| *h == name).map(|i| fields[i]);
        let row: Vec<String> = order
            .iter()
            .map(|&c| match c {
                "info" => "\"{'x': 1}\"".to_string(),
                "wall_time" => "12.5".to_string(),
                "episode" => format!("{}.0", get(c).unwrap()),
                "terminated" | "truncated" => if get(c).unwrap() == "1" {
                    "True"
                } else {
                    "False"
                }
                .to_string(),
                _ => get(c).unwrap().to_string(),
            })
            .collect();
        out += &(row.join(",") + "\n");
    }
    out
}

#[test]
fn a_foreign_csv_trains_the_same_policy() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("s.csv");
    ok(&[
        "collect",
        "--domain",
        "pendulum",
        "--episodes",
        "40",
        "--seed",
        "9",
        "--out",
        &s(&csv),
    ]);
    let other = dir.path().join("gym.csv");
    std::fs::write(&other, foreign(&std::fs::read_to_string(&csv).unwrap())).unwrap();
    let spec = s(&spec_file(Domain::Pendulum));
    let (a, b) = (dir.path().join("a.bas"), dir.path().join("b.bas"));
    ok(&[
        "train",
        "--spec",
        &spec,
        "--samples",
        &s(&csv),
        "--out",
        &s(&a),
    ]);
    let o = ok(&[
        "train",
        "--spec",
        &spec,
        "--samples",
        &s(&other),
        "--out",
        &s(&b),
    ]);
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(!String::from_utf8_lossy(&o.stderr).contains("warning"));
    // check tells the ignored columns and the counts.
    let o = ok(&["check", "--spec", &spec, "--samples", &s(&other)]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("ignored columns: info, wall_time"), "{text}");
    assert!(
        text.contains("in 40 episodes; 40 terminated, 0 truncated"),
        "{text}"
    );
}

#[test]
fn check_reports_coverage_and_draws_it() {
    let dir = tempfile::tempdir().unwrap();
    let csv = s(&dir.path().join("s.csv"));
    ok(&[
        "collect",
        "--domain",
        "pendulum",
        "--episodes",
        "50",
        "--seed",
        "2",
        "--out",
        &csv,
    ]);
    // The pendulum's spec with narrower velocity bounds than a random policy reaches.
    let narrow = dir.path().join("narrow.toml");
    std::fs::write(
        &narrow,
        pendulum_spec(|t| t.replace("bounds = [-6.0, 6.0]", "bounds = [-2.0, 2.0]")),
    )
    .unwrap();
    let spec = s(&narrow);
    let plots = dir.path().join("plots");
    let o = ok(&[
        "check",
        "--spec",
        &spec,
        "--samples",
        &csv,
        "--plots",
        &s(&plots),
    ]);
    let text = String::from_utf8(o.stdout).unwrap();
    for want in [
        "theta",
        "theta_dot",
        "force",
        "50 episodes",
        "visits",
        "outside",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
    for v in ["theta", "theta_dot", "force"] {
        let png = plots.join(format!("coverage-{v}.png"));
        assert!(std::fs::metadata(&png).unwrap().len() > 1000, "{png:?}");
    }
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        err.contains("warning: theta_dot:") && err.contains("outside the spec's bounds [-2, 2]"),
        "{err}"
    );
    assert!(!err.contains("warning: theta:"), "{err}");
    let o = ok(&["check", "--spec", &spec, "--samples", &csv, "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["coverage"]["episodes"], 50);
    assert_eq!(v["coverage"]["actions"][0]["name"], "force");
}

#[test]
fn bad_data_gets_one_line_naming_row_and_column_and_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let spec = s(&spec_file(Domain::Pendulum));
    let out = dir.path().join("o.bas");
    let csv = dir.path().join("bad.csv");
    let head =
        "episode,theta,theta_dot,force,reward,next_theta,next_theta_dot,terminated,truncated\n";
    let row = "0,0.1,0.2,3,-1,0.1,0.2,0,0\n";
    let cases: Vec<(String, Vec<&str>)> = vec![
        (
            head.replace("force,", ""),
            vec!["line 1, column force", "no column 'force'"],
        ),
        (
            format!("{head}{row}0,0.1,oops,3,-1,0.1,0.2,0,0\n"),
            vec!["line 3, column 3 (theta_dot)", "'oops' is not a number"],
        ),
        (
            format!("{head}0,0.1,0.2,3,NaN,0.1,0.2,0,0\n"),
            vec!["line 2, column 5 (reward)", "not finite"],
        ),
        (
            format!("{head}0,0.1,0.2,3,-1,inf,0.2,0,0\n"),
            vec!["line 2, column 6 (next_theta)", "not finite"],
        ),
        (
            format!("{head}0,0.1,0.2,51,-1,0.1,0.2,0,0\n"),
            vec![
                "line 2, column 4 (force)",
                "outside the spec's range [-50, 50]",
            ],
        ),
        (
            format!("{head}0,0.1,0.2,3,-1,0.1,0.2,1,1\n"),
            vec![
                "line 2, column 8 (terminated)",
                "both terminated and truncated",
            ],
        ),
        (
            format!("{head}0,0.1,0.2,3,-1,0.1,0.2,2,0\n"),
            vec!["line 2, column 8 (terminated)", "'2' is not 0 or 1"],
        ),
        (
            format!("{head}-1,0.1,0.2,3,-1,0.1,0.2,0,0\n"),
            vec!["line 2, column 1 (episode)", "not a non-negative integer"],
        ),
        (String::new(), vec!["line 1", "the file is empty"]),
        (head.to_string(), vec!["no transitions"]),
        (
            format!("{head}0,0.1,0.2,3\n"),
            vec!["line 2", "expected 9 fields, found 4"],
        ),
    ];
    for (text, want) in cases {
        std::fs::write(&csv, &text).unwrap();
        let mut want = want;
        let name = s(&csv);
        want.push(&name);
        fails(
            &[
                "train",
                "--spec",
                &spec,
                "--samples",
                &name,
                "--out",
                &s(&out),
            ],
            &want,
        );
        fails(&["check", "--spec", &spec, "--samples", &name], &want);
        assert!(!out.exists(), "{text}");
    }
    // Out-of-order rows are a warning with a count, not an error.
    std::fs::write(
        &csv,
        format!("{head}0,0.1,0.2,3,-1,0.15,0.2,0,0\n0,0.9,0.2,3,-1,0.1,0.2,0,0\n0,0.1,0.2,3,-1,0.1,0.2,1,0\n"),
    )
    .unwrap();
    let o = ok(&[
        "train",
        "--spec",
        &spec,
        "--samples",
        &s(&csv),
        "--out",
        &s(&out),
    ]);
    let err = String::from_utf8(o.stderr).unwrap();
    assert!(
        err.contains("warning: 1 of 3 transitions have a next_ state that is not the next row's state in the same episode (first at line 2)"),
        "{err}"
    );
    // Fresh episodes need a plant.
    fails(
        &[
            "train",
            "--spec",
            &spec,
            "--episodes",
            "3",
            "--out",
            &s(&out),
        ],
        &["--episodes needs a plant"],
    );
}
