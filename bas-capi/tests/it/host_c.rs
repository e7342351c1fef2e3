//! The C API from C: compiles `tests/c/host_test.c` with the host C compiler against the
//! host `libbas_capi.a` (the one cargo built for this test run), runs it on committed
//! blobs and states, and compares every decision it prints with the Rust runtime's, bit
//! for bit; the C program also checks the error paths itself and must report all of
//! them passed.
//!
//! Without a C compiler the test is skipped with a loud note, unless `BAS_REQUIRE_CC=1`
//! (CI sets it), when it fails.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;

use bas_runtime::{Controller, CycleCounter, Decision, Policy, SimCounter, UNLIMITED};

/// What `host_test.c` uses for its `f` mode.
const FAKE_STEP: u32 = 1000;
const FAKE_BUDGET: u32 = 5500;
/// Checks `host_test.c` makes (`check_errors`, and `check_stress` on every blob); the
/// test fails if it made another number: 165 in `check_errors`, 57 per blob.
const C_CHECKS: u32 = 165 + 57 * 10;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn blobs() -> PathBuf {
    dir().join("../firmware/blobs")
}

fn cc() -> Option<String> {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    if Command::new(&cc)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        return Some(cc);
    }
    if std::env::var("BAS_REQUIRE_CC").is_ok_and(|v| v == "1") {
        panic!("BAS_REQUIRE_CC=1 but the C compiler `{cc}` is not there");
    }
    eprintln!(
        "\n!!!!!!!!\n!!! host_c: no C compiler `{cc}`: the C API host test is SKIPPED \
         (set BAS_REQUIRE_CC=1 to make this a failure)\n!!!!!!!!\n"
    );
    None
}

/// The host staticlib, `target/<profile>/libbas_capi.a` (this executable is
/// `target/<profile>/deps/it-<hash>`). A test build leaves it in `deps/` under a
/// hashed name, so it is built here, into the same target directory: cargo does
/// nothing when it is current.
fn staticlib() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let profile_dir = exe.parent().and_then(Path::parent).unwrap();
    let target_dir = profile_dir.parent().unwrap();
    let profile = profile_dir.file_name().unwrap().to_str().unwrap();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "-p", "bas-capi", "--lib", "--quiet"])
        .env("CARGO_TARGET_DIR", target_dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"));
    match profile {
        "debug" => {}
        "release" => {
            cmd.arg("--release");
        }
        other => {
            cmd.args(["--profile", other]);
        }
    }
    let out = cmd.output().unwrap();
    assert!(
        out.status.success(),
        "building the staticlib: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lib = profile_dir.join("libbas_capi.a");
    assert!(lib.exists(), "{} missing after the build", lib.display());
    lib
}

fn read_states(path: &Path) -> Vec<Vec<f32>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| l.split_whitespace().map(|t| t.parse().unwrap()).collect())
        .collect()
}

/// The fake counter of `host_test.c`: each read advances by `FAKE_STEP`.
struct Fake(u32);

impl CycleCounter for Fake {
    fn now(&mut self) -> u32 {
        self.0 = self.0.wrapping_add(FAKE_STEP);
        self.0
    }
}

fn line(bi: usize, si: usize, mode: &str, d: &Decision) -> String {
    let mut s = format!(
        "R {bi} {si} {mode} 0 {} {} {} {} {}",
        d.bits,
        d.queries,
        u8::from(d.truncated),
        u8::from(d.late),
        d.action.len()
    );
    for a in &d.action {
        write!(s, " {:08x}", a.to_bits()).unwrap();
    }
    s
}

#[test]
fn c_program_decides_as_the_rust_runtime() {
    let Some(cc) = cc() else { return };
    let tmp = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("host_c");
    std::fs::create_dir_all(&tmp).unwrap();
    let exe = tmp.join("host_test");
    let out = Command::new(&cc)
        .args([
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-O2",
        ])
        .arg("-I")
        .arg(dir().join("include"))
        .arg(dir().join("tests/c/host_test.c"))
        .arg(staticlib())
        // What a std staticlib needs on Linux (`rustc --print native-static-libs`).
        .args([
            "-lgcc_s",
            "-lutil",
            "-lrt",
            "-lpthread",
            "-lm",
            "-ldl",
            "-lc",
        ])
        .arg("-o")
        .arg(&exe)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "compiling host_test.c failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // The first blob is the one the C error checks use (an 8-bit pendulum BAS policy);
    // AAM keeps state between calls, so it also checks that the four calls per state
    // are made in the same order on both sides.
    let cases = [
        ("pendulum-bas8-exact.bas", "pendulum.states"),
        ("pendulum-bas8-fast.bas", "pendulum.states"),
        ("pendulum-aam8-exact.bas", "pendulum.states"),
        ("pendulum-discrete3-exact.bas", "pendulum.states"),
        (
            "double-integrator-poly-bas8-exact.bas",
            "double-integrator.states",
        ),
        ("car-trees-bas8.bas", "car-on-hill.states"),
        ("trained-pendulum-bas8-exact.bas", "pendulum.states"),
        // Every controller kind: the budget stress runs on each blob too.
        ("pendulum-exhaustive256-exact.bas", "pendulum.states"),
        ("pendulum-seq8-exact.bas", "pendulum.states"),
        ("car-compact-trees-levels8.bas", "car-on-hill.states"),
    ];
    let mut input = String::new();
    let mut want = Vec::new();
    let mut fake_truncated = 0;
    for (bi, (blob_file, states_file)) in cases.iter().enumerate() {
        let path = blobs().join(blob_file);
        let blob = std::fs::read(&path).unwrap();
        let mut states = read_states(&blobs().join(states_file));
        // Extremes the committed states do not have.
        let dim = states[0].len();
        states.push(vec![3.0e38; dim]);
        states.push(vec![-1.0e-40; dim]);
        writeln!(input, "blob {} {} {dim}", path.display(), states.len()).unwrap();
        want.push(format!("B {bi} {}", blob.len()));
        let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
        for (si, s) in states.iter().enumerate() {
            let row: Vec<String> = s.iter().map(|v| format!("{:08x}", v.to_bits())).collect();
            writeln!(input, "{}", row.join(" ")).unwrap();
            let d = ctl.decide(s, UNLIMITED, &mut SimCounter::new()).unwrap();
            want.push(line(bi, si, "u", &d));
            let budget = ctl.budget_for(3);
            let d = ctl.decide(s, budget, &mut SimCounter::new()).unwrap();
            want.push(line(bi, si, "b3", &d));
            let d = ctl.decide(s, 0, &mut SimCounter::new()).unwrap();
            want.push(line(bi, si, "z", &d));
            let d = ctl.decide(s, FAKE_BUDGET, &mut Fake(0)).unwrap();
            fake_truncated += usize::from(d.truncated);
            want.push(line(bi, si, "f", &d));
        }
    }
    assert!(
        fake_truncated > 0,
        "the fake counter's budget truncates nothing: the test would not show truncation"
    );
    let input_path = tmp.join("input.txt");
    std::fs::write(&input_path, input).unwrap();

    let run = Command::new(&exe).arg(&input_path).output().unwrap();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "host_test failed ({}):\n{stdout}\n{}",
        run.status,
        String::from_utf8_lossy(&run.stderr)
    );
    let got: Vec<&str> = stdout
        .lines()
        .filter(|l| l.starts_with("R ") || l.starts_with("B "))
        .collect();
    assert_eq!(got.len(), want.len(), "decision lines:\n{stdout}");
    let diffs: Vec<String> = got
        .iter()
        .zip(&want)
        .filter(|(g, w)| *g != *w)
        .map(|(g, w)| format!("C:    {g}\nRust: {w}"))
        .collect();
    assert!(
        diffs.is_empty(),
        "{} of {} lines differ:\n{}",
        diffs.len(),
        want.len(),
        diffs.join("\n")
    );
    let checks = stdout
        .lines()
        .find_map(|l| l.strip_prefix("CHECKS "))
        .expect("host_test printed no CHECKS line");
    let (pass, fail): (u32, u32) = {
        let mut f = checks.split_whitespace().map(|t| t.parse().unwrap());
        (f.next().unwrap(), f.next().unwrap())
    };
    assert_eq!(fail, 0, "{stdout}");
    assert_eq!(
        pass, C_CHECKS,
        "host_test made {pass} checks, expected {C_CHECKS}"
    );
    eprintln!(
        "host_c: {} decisions of {} blobs equal bit for bit ({fake_truncated} truncated by the fake counter); {pass} C checks passed",
        want.len() - cases.len(),
        cases.len()
    );
}
