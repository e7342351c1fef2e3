//! Degenerate data trains to a finite, valid policy or fails with a clear error: never
//! NaN weights, never a panic.

use bas_runtime::Policy;
use bas_trainer::presets::ControllerChoice;
use bas_trainer::problem::Architecture;
use bas_trainer::progress::Silent;
use bas_trainer::samples::{Samples, Transition};
use bas_trainer::{train, Learner, LearnerKind, Problem, TrainConfig};
use firmware_sim::plants::Domain;

fn t(state: [f64; 2], action: f64, reward: f64, next: [f64; 2], terminal: bool) -> Transition {
    Transition {
        episode: 0,
        step: 0,
        state: state.to_vec(),
        action: vec![action],
        reward,
        next: next.to_vec(),
        terminal,
        truncated: false,
    }
}

fn sets() -> Vec<(&'static str, Samples)> {
    let s = |rows| Samples {
        state_dim: 2,
        action_dim: 1,
        rows,
    };
    vec![
        (
            "one sample",
            s(vec![t([0.1, 0.0], 10.0, -0.1, [0.11, 0.1], false)]),
        ),
        (
            "identical samples",
            s(vec![t([0.1, 0.0], 10.0, -0.1, [0.11, 0.1], false); 50]),
        ),
        (
            "no terminal transitions",
            s((0..40)
                .map(|i| {
                    let x = i as f64 / 100.0;
                    t(
                        [x, -x],
                        50.0 - 2.0 * i as f64,
                        -x * x,
                        [x + 0.01, -x],
                        false,
                    )
                })
                .collect()),
        ),
        (
            "only terminal transitions",
            s((0..40)
                .map(|i| {
                    let x = i as f64 / 100.0;
                    t([1.5, x], -50.0 + i as f64, -1000.0, [1.6, x], true)
                })
                .collect()),
        ),
    ]
}

#[test]
fn degenerate_data_gives_a_valid_policy_or_a_clear_error() {
    let quiet = Silent;
    for (name, samples) in sets() {
        for (algo, controller) in [
            (LearnerKind::Lspi, ControllerChoice::Bas),
            (LearnerKind::Fqi, ControllerChoice::Bas),
            (LearnerKind::Lspi, ControllerChoice::Discrete(3)),
            (LearnerKind::Lspi, ControllerChoice::Exhaustive(5)),
            (LearnerKind::Lspi, ControllerChoice::Aam),
            (LearnerKind::FqiTrees, ControllerChoice::Bas),
        ] {
            let mut problem = Problem::paper(Domain::Pendulum);
            problem.controller = controller;
            problem.learner = Learner::default_for(algo);
            problem.learner.set_iterations(20);
            if algo == LearnerKind::FqiTrees {
                problem.architecture = Architecture::Trees {
                    trees: 3,
                    n_min: 2,
                    k: None,
                    max_depth: None,
                    max_leaves: None,
                };
            }
            let cfg = TrainConfig::new(problem);
            match train(&samples, &cfg, &quiet) {
                Ok(trained) => {
                    assert!(
                        trained.spec.weights.iter().all(|w| w.is_finite()),
                        "{name} {algo} {controller}"
                    );
                    Policy::new_checked(&trained.blob).unwrap();
                }
                Err(e) => {
                    let msg = e.to_string();
                    assert!(!msg.is_empty() && !msg.contains('\n'), "{name}: {msg}");
                }
            }
        }
    }
}

#[test]
fn empty_and_mismatched_samples_are_refused() {
    let quiet = Silent;
    let cfg =
        TrainConfig::paper(Domain::Pendulum, LearnerKind::Lspi, ControllerChoice::Bas).unwrap();
    let empty = Samples {
        state_dim: 2,
        action_dim: 1,
        rows: vec![],
    };
    assert!(train(&empty, &cfg, &quiet)
        .unwrap_err()
        .to_string()
        .contains("no transitions"));
    let mut nan = sets().remove(0).1;
    nan.rows[0].reward = f64::NAN;
    assert!(train(&nan, &cfg, &quiet)
        .unwrap_err()
        .to_string()
        .contains("NaN"));
    let car = TrainConfig::paper(
        Domain::CarOnHill,
        LearnerKind::FqiTrees,
        ControllerChoice::Bas,
    )
    .unwrap();
    let mut three = sets().remove(0).1;
    three.state_dim = 3;
    for r in &mut three.rows {
        r.state.push(0.0);
        r.next.push(0.0);
    }
    assert!(train(&three, &car, &quiet)
        .unwrap_err()
        .to_string()
        .contains("state"));
}

/// Killing a run while it writes leaves either no file or the complete one, never a
/// truncated blob or CSV. Kills at growing delays until one lands mid-write (a
/// temporary file is then present), and checks every outcome on the way.
#[test]
fn an_interrupted_run_leaves_no_truncated_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("big.csv");
    let job = || {
        std::process::Command::new(env!("CARGO_BIN_EXE_bas-trainer"))
            .args([
                "collect",
                "--domain",
                "pendulum",
                "--episodes",
                "30000",
                "--out",
            ])
            .arg(&out)
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap()
    };
    // One whole run, to learn how long it takes here; writing is its last part.
    let started = std::time::Instant::now();
    assert!(job().wait().unwrap().success());
    let whole = started.elapsed();
    Samples::load(&out).unwrap();
    std::fs::remove_file(&out).unwrap();
    let mut caught_mid_write = false;
    for frac in [0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 0.5, 0.4, 0.97, 0.99] {
        let mut child = job();
        std::thread::sleep(whole.mul_f64(frac));
        let _ = child.kill();
        let _ = child.wait();
        let mut tmp = None;
        for e in std::fs::read_dir(dir.path()).unwrap() {
            let name = e.unwrap().file_name().into_string().unwrap();
            assert!(name == "big.csv" || name.starts_with(".bas-tmp-"), "{name}");
            if name.starts_with(".bas-tmp-") {
                tmp = Some(name);
            }
        }
        if let Some(name) = tmp {
            // Caught mid-write: the output must not be there, complete or not.
            assert!(!out.exists(), "a killed run left {}", out.display());
            std::fs::remove_file(dir.path().join(&name)).unwrap();
            caught_mid_write = true;
            break;
        }
        // A run that ended before its kill (the machine's load changed since the timing
        // run): only a complete file can be there, and the other fractions are still tried.
        if out.exists() {
            Samples::load(&out).unwrap();
            std::fs::remove_file(&out).unwrap();
        }
    }
    assert!(
        caught_mid_write,
        "never interrupted a write; the test needs a slower job"
    );
}
