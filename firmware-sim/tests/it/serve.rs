//! Tests of `firmware-sim serve`, driven as a client would drive it: one live process, one
//! line written, one answer read, while the process keeps running. An answer that does not
//! arrive within a timeout fails the test (an unflushed server would otherwise hang it).

use crate::common;

use std::io::{BufRead, BufReader, Read, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver};
use std::time::Duration;

use bas_runtime::{Controller, Policy, SimCounter, UNLIMITED};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BIN: &str = env!("CARGO_BIN_EXE_firmware-sim");
const TIMEOUT: Duration = Duration::from_secs(20);

fn repo_file(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

/// The committed trained 8-bit pendulum policy (exact kernel).
fn trained() -> PathBuf {
    repo_file("firmware/blobs/trained-pendulum-bas8-exact.bas")
}

struct Server {
    child: Child,
    stdin: Option<ChildStdin>,
    answers: Receiver<String>,
}

impl Server {
    fn start(args: &[&str]) -> Server {
        let mut child = Command::new(BIN)
            .arg("serve")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("binary starts");
        let stdout = child.stdout.take().unwrap();
        let (tx, answers) = mpsc::channel();
        // A reader thread, so that a missing answer is a timeout, not a hung test.
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                if tx.send(line.expect("stdout is UTF-8")).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Server {
            child,
            stdin,
            answers,
        }
    }

    fn send_bytes(&mut self, bytes: &[u8]) {
        let stdin = self.stdin.as_mut().unwrap();
        stdin.write_all(bytes).unwrap();
        stdin.flush().unwrap();
    }

    /// Writes one line and returns its answer, checking the server is still running.
    fn ask(&mut self, line: &str) -> String {
        self.send_bytes(format!("{line}\n").as_bytes());
        let answer = self.answers.recv_timeout(TIMEOUT).unwrap_or_else(|_| {
            panic!("no answer to {line:?} within {TIMEOUT:?}: is every answer flushed?")
        });
        assert!(
            self.child.try_wait().unwrap().is_none(),
            "the server exited after {line:?}"
        );
        answer
    }

    /// Closes stdin and returns the exit status, any answers still unread and stderr.
    fn finish(mut self) -> (ExitStatus, Vec<String>, String) {
        drop(self.stdin.take());
        let mut rest = Vec::new();
        while let Ok(line) = self.answers.recv_timeout(TIMEOUT) {
            rest.push(line);
        }
        let status = self.child.wait().unwrap();
        let mut err = String::new();
        self.child
            .stderr
            .take()
            .unwrap()
            .read_to_string(&mut err)
            .unwrap();
        (status, rest, err)
    }
}

fn controller(bytes: &[u8]) -> Controller<'_> {
    Controller::new(Policy::new_checked(bytes).unwrap())
}

fn parse_actions(answer: &str) -> Vec<f32> {
    answer
        .split(',')
        .map(|v| {
            v.parse()
                .unwrap_or_else(|_| panic!("answer {answer:?} is not numbers"))
        })
        .collect()
}

fn bits_of(xs: &[f32]) -> Vec<u32> {
    xs.iter().map(|x| x.to_bits()).collect()
}

/// Random pendulum states and edge values, each with the line that sends it, the
/// separators varied (comma, spaces, tab, mixed).
fn pendulum_lines(seed: u64, n: usize) -> Vec<([f32; 2], String)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut states: Vec<[f32; 2]> = vec![
        [0.0, 0.0],
        [-0.0, 0.0],
        [f32::MIN_POSITIVE / 4.0, -1e-30],
        [1.5707964, -3.0],
        [1e30, -1e30],
        [0.123_456_79, -2.5e-7],
    ];
    for _ in 0..n {
        states.push([
            rng.random_range(-1.6f32..1.6),
            rng.random_range(-4.0f32..4.0),
        ]);
    }
    states
        .into_iter()
        .enumerate()
        .map(|(i, [a, b])| {
            let line = match i % 4 {
                0 => format!("{a},{b}"),
                1 => format!("{a} {b}"),
                2 => format!("  {a:e}\t{b:e}  "),
                _ => format!("{a} , {b}"),
            };
            ([a, b], line)
        })
        .collect()
}

#[test]
fn answers_are_the_runtimes_decisions_bit_for_bit() {
    for rel in [
        "firmware/blobs/trained-pendulum-bas8-exact.bas",
        "firmware/blobs/trained-pendulum-bas8-fast.bas",
        "firmware-sim/benches/data/pendulum-bas.bas",
    ] {
        let path = repo_file(rel);
        let bytes = std::fs::read(&path).unwrap();
        let mut ctl = controller(&bytes);
        let mut server = Server::start(&["--policy", path.to_str().unwrap()]);
        let mut distinct = std::collections::BTreeSet::new();
        for (state, line) in pendulum_lines(7, 200) {
            let answer = server.ask(&line);
            let d = ctl
                .decide(&state, UNLIMITED, &mut SimCounter::new())
                .unwrap();
            assert_eq!(
                bits_of(&parse_actions(&answer)),
                bits_of(&d.action),
                "{rel}: {line:?} -> {answer:?}"
            );
            // The printed form is Rust's shortest round trip, nothing longer.
            assert_eq!(answer, d.action[0].to_string());
            distinct.insert(answer);
        }
        // Not one constant answer: the states reach many actions of the grid.
        assert!(distinct.len() > 20, "{rel}: {distinct:?}");
        let (status, rest, err) = server.finish();
        assert!(status.success(), "{rel}: {status:?} {err}");
        assert!(rest.is_empty() && err.is_empty(), "{rel}: {rest:?} {err}");
    }
}

#[test]
fn budget_and_with_bits() {
    let path = trained();
    let bytes = std::fs::read(&path).unwrap();
    let mut ctl = controller(&bytes);
    let p = path.to_str().unwrap();
    let three = ctl.budget_for(3);
    for (budget, args) in [
        (UNLIMITED, vec!["--with-bits"]),
        (
            three,
            vec!["--with-bits", "--budget-cycles", &three.to_string()],
        ),
        (three, vec!["--budget", &three.to_string()]),
        (0, vec!["--with-bits", "--budget", "0"]),
    ]
    .iter()
    .map(|(b, a)| (*b, a.iter().map(|s| s.to_string()).collect::<Vec<String>>()))
    {
        let mut argv = vec!["--policy", p];
        argv.extend(args.iter().map(String::as_str));
        let with_bits = args.iter().any(|a| a == "--with-bits");
        let mut server = Server::start(&argv);
        for (state, line) in pendulum_lines(11, 40) {
            let answer = server.ask(&line);
            let d = ctl.decide(&state, budget, &mut SimCounter::new()).unwrap();
            let fields: Vec<&str> = answer.split(',').collect();
            let expected_fields = if with_bits { 3 } else { 1 };
            assert_eq!(fields.len(), expected_fields, "{args:?}: {answer}");
            assert_eq!(
                fields[0].parse::<f32>().unwrap().to_bits(),
                d.action[0].to_bits(),
                "{args:?} {line}"
            );
            if with_bits {
                assert_eq!(fields[1], d.bits.to_string(), "{args:?}");
                assert_eq!(fields[2], if d.truncated { "1" } else { "0" }, "{args:?}");
                // What each budget must give, stated independently of the runtime.
                let (bits, truncated) = match budget {
                    UNLIMITED => ("8", "0"),
                    0 => ("0", "1"),
                    _ => ("3", "1"),
                };
                assert_eq!((fields[1], fields[2]), (bits, truncated), "{args:?}");
            }
        }
        let (status, _, err) = server.finish();
        assert!(status.success(), "{args:?}: {err}");
    }
}

/// Two action variables in [-1, 1] at 4 and 6 bits whose search ends on the grid point
/// nearest the state (each variable is increased exactly while it is below its target).
fn tracking2_blob() -> Vec<u8> {
    bas_runtime::testkit::tracking_bas(&[4, 6])
        .to_blob()
        .unwrap()
}

#[test]
fn several_action_variables_are_comma_separated() {
    let dir = tempfile::tempdir().unwrap();
    let bytes = tracking2_blob();
    let path = dir.path().join("tracking2.bas");
    std::fs::write(&path, &bytes).unwrap();
    let mut ctl = controller(&bytes);
    let mut server = Server::start(&["--policy", path.to_str().unwrap(), "--with-bits"]);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..50 {
        let s = [
            rng.random_range(-1.2f32..1.2),
            rng.random_range(-1.2f32..1.2),
        ];
        let answer = server.ask(&format!("{} {}", s[0], s[1]));
        let d = ctl.decide(&s, UNLIMITED, &mut SimCounter::new()).unwrap();
        let fields: Vec<&str> = answer.split(',').collect();
        assert_eq!(fields.len(), 4, "{answer}");
        let actions = parse_actions(&fields[..2].join(","));
        assert_eq!(bits_of(&actions), bits_of(&d.action), "{s:?}: {answer}");
        // The tracking policy lands within half a grid step of the (clipped) state.
        for (j, (&a, steps)) in actions.iter().zip([15.0f32, 63.0]).enumerate() {
            let half_step = 1.0 / steps;
            assert!(
                (a - s[j].clamp(-1.0, 1.0)).abs() <= half_step + 1e-6,
                "{s:?}: {answer}"
            );
        }
        // Bits reported are the largest resolution of the variables.
        assert_eq!(fields[2], d.bits.to_string());
        assert_eq!(fields[3], "0");
    }
    assert!(server.finish().0.success());
}

#[test]
fn bad_lines_get_one_error_each_and_serving_goes_on() {
    let path = trained();
    let bytes = std::fs::read(&path).unwrap();
    let mut ctl = controller(&bytes);
    let mut server = Server::start(&["--policy", path.to_str().unwrap()]);
    let good = |ctl: &mut Controller<'_>, s: [f32; 2]| {
        ctl.decide(&s, UNLIMITED, &mut SimCounter::new())
            .unwrap()
            .action[0]
            .to_string()
    };
    assert_eq!(server.ask("0.1,0.2"), good(&mut ctl, [0.1, 0.2]));
    let expected_count = "expected 2 state values or `reset`";
    for (n, (line, error)) in [
        ("", format!("empty line ({expected_count})")),
        ("   ", format!("empty line ({expected_count})")),
        ("0.1", format!("{expected_count}, found 1")),
        ("0.1 0.2 0.3", format!("{expected_count}, found 3")),
        ("0.1,abc", "value 2 `abc` is not a number".to_string()),
        ("NaN,0", "value 1 `NaN` is not finite".to_string()),
        ("0 inf", "value 2 `inf` is not finite".to_string()),
        ("0 -1e39", "value 2 `-1e39` is not finite".to_string()),
        ("0.1,,0.2", format!("value 2 is empty ({expected_count})")),
        ("0.1,0.2,", format!("value 3 is empty ({expected_count})")),
        // Commands are case-sensitive: a word is a (miscounted) state.
        ("RESET", format!("{expected_count}, found 1")),
        ("abc def", "value 1 `abc` is not a number".to_string()),
    ]
    .into_iter()
    .enumerate()
    {
        // Line 1 was the good one, and a good line follows each bad one.
        let want = format!("error: line {}: {error}", 2 * n + 2);
        assert_eq!(server.ask(line), want, "{line:?}");
        // After every bad line the server still answers a good one, in step.
        assert_eq!(server.ask("-0.3 0.7"), good(&mut ctl, [-0.3, 0.7]));
    }
    // Bytes that are not UTF-8 are one error too; the line count goes on (1 + 2 x 12 + 1).
    server.send_bytes(b"0.1,\xff\n");
    let answer = server.answers.recv_timeout(TIMEOUT).unwrap();
    assert_eq!(answer, "error: line 26: not valid UTF-8");
    assert_eq!(server.ask("0.5\t-1"), good(&mut ctl, [0.5, -1.0]));
    let (status, rest, err) = server.finish();
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(rest.is_empty(), "{rest:?}");
    assert!(err.is_empty(), "errors go to stdout, in step: {err}");
}

#[test]
fn reset_restarts_aam_and_answers_ok() {
    let path = repo_file("firmware/blobs/pendulum-aam8-exact.bas");
    let bytes = std::fs::read(&path).unwrap();
    let mut ctl = controller(&bytes);
    let mut server = Server::start(&["--policy", path.to_str().unwrap(), "--with-bits"]);
    let state = [0.3f32, 0.5];
    let line = "0.3,0.5";
    let mut first = Vec::new();
    for _ in 0..5 {
        let answer = server.ask(line);
        let d = ctl
            .decide(&state, UNLIMITED, &mut SimCounter::new())
            .unwrap();
        assert_eq!(answer, format!("{},{},0", d.action[0], d.bits));
        first.push(answer);
    }
    // AAM moves between calls, so the answers differ: a reset is observable.
    assert_ne!(first[0], first[1], "{first:?}");
    assert_eq!(server.ask("reset"), "ok");
    assert_eq!(server.ask("  reset \r"), "ok");
    ctl.reset();
    for expected in &first {
        assert_eq!(&server.ask(line), expected);
    }
    assert!(server.finish().0.success());
}

#[test]
fn last_line_without_newline_and_crlf_are_answered() {
    let path = trained();
    let bytes = std::fs::read(&path).unwrap();
    let mut ctl = controller(&bytes);
    let mut server = Server::start(&["--policy", path.to_str().unwrap()]);
    server.send_bytes(b"0.1,0.2\r\n0.3 0.4");
    let (status, rest, err) = server.finish();
    assert!(status.success(), "{err}");
    let want: Vec<String> = [[0.1f32, 0.2], [0.3, 0.4]]
        .iter()
        .map(|s| {
            ctl.decide(s, UNLIMITED, &mut SimCounter::new())
                .unwrap()
                .action[0]
                .to_string()
        })
        .collect();
    assert_eq!(rest, want);
}

#[test]
fn a_client_that_leaves_is_not_an_error() {
    let path = trained();
    let mut child = Command::new(BIN)
        .args(["serve", "--policy", path.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let mut stdin = child.stdin.take().unwrap();
    // The first answer hits the closed pipe; later writes may fail once it has gone.
    for _ in 0..100 {
        if stdin.write_all(b"0.1,0.2\n").is_err() {
            break;
        }
    }
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{:?}", out.status);
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A bad blob or bad usage: one `error:` line on stderr, status 2, nothing on stdout, and
/// no line of stdin read (stdin is left open: the server must not wait on it).
#[test]
fn bad_blob_or_usage_fails_at_start() {
    let dir = tempfile::tempdir().unwrap();
    let junk = dir.path().join("junk.bas");
    std::fs::write(&junk, b"definitely not a policy").unwrap();
    let mut corrupt = std::fs::read(trained()).unwrap();
    let mid = corrupt.len() / 2;
    corrupt[mid] ^= 0x40;
    let corrupt_path = dir.path().join("corrupt.bas");
    std::fs::write(&corrupt_path, &corrupt).unwrap();
    let missing = dir.path().join("missing.bas");
    let trained = trained();
    for (args, needle) in [
        (
            vec!["--policy", junk.to_str().unwrap()],
            "junk.bas` is not a valid policy: ",
        ),
        (
            vec!["--policy", corrupt_path.to_str().unwrap()],
            "corrupt.bas` is not a valid policy: ",
        ),
        (vec!["--policy", missing.to_str().unwrap()], "cannot read"),
        (vec![], "--policy"),
        (
            vec!["--policy", trained.to_str().unwrap(), "--budget", "-1"],
            "--budget-cycles",
        ),
        (
            vec!["--policy", trained.to_str().unwrap(), "--bits"],
            "--bits",
        ),
    ] {
        let mut server = Server::start(&args);
        let status = wait_timeout(&mut server.child);
        let (_, rest, err) = server.finish();
        assert_eq!(status.code(), Some(2), "{args:?}: {err}");
        assert!(rest.is_empty(), "{args:?}: {rest:?}");
        assert!(
            err.starts_with("error: ") && err.lines().count() == 1 && err.contains(needle),
            "{args:?}: {err:?}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
}

fn wait_timeout(child: &mut Child) -> ExitStatus {
    let start = std::time::Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        assert!(start.elapsed() < TIMEOUT, "the process did not exit");
        std::thread::sleep(Duration::from_millis(10));
    }
}

#[test]
fn help_documents_the_protocol_options() {
    let out = Command::new(BIN)
        .args(["serve", "--help"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    for opt in [
        "--policy",
        "--budget-cycles",
        "--with-bits",
        "Protocol:",
        "reset",
    ] {
        assert!(text.contains(opt), "{opt}: {text}");
    }
    let out = Command::new(BIN).arg("--help").output().unwrap();
    assert!(String::from_utf8(out.stdout).unwrap().contains("serve"));
    // The shared pd policy from common/ is a valid blob for serve too.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("pd.bas");
    std::fs::write(&p, common::pd_blob(8)).unwrap();
    let mut server = Server::start(&["--policy", p.to_str().unwrap()]);
    // PD law F = 150 * 0.1 + 30 * 0.1 = 18 N, quantised to the 8-bit grid's nearest point.
    let a: f32 = server.ask("0.1 0.1").parse().unwrap();
    assert!((a - 18.0).abs() <= 100.0 / 255.0 / 2.0 + 1e-4, "{a}");
    assert!(server.finish().0.success());
}
