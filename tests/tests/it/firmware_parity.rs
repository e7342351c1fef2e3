//! The Cortex-M4F firmware (`firmware/`) against the host runtime, bit for bit.
//!
//! `firmware_matches_host_bit_for_bit` builds the firmware for `thumbv7em-none-eabihf`,
//! runs it on QEMU's `mps2-an386` (a Cortex-M4F), and replays every blob and state of
//! `firmware/blobs/manifest.txt` through the host `bas-runtime`: every action's bits,
//! every `bits` resolved, every query count and truncation flag must be equal. Without
//! `qemu-system-arm` or the Rust target the test is skipped with a note, unless
//! `BAS_REQUIRE_QEMU=1` (CI sets it after `tools/qemu/setup.sh`), when it fails.
//!
//! `firmware_instruction_counts` (ignored; run by `tools/qemu/bench.sh`) counts the
//! instructions of every decision exactly with the TCG plugin `tools/qemu/insn_count.c`,
//! measures flash, RAM and stack, and prints the tables of `BENCHMARKS.md` together with
//! the cost model's predictions and [`refit`], the one fit of its coefficients.
//!
//! `c_firmware_matches_host_bit_for_bit` does the same for the C firmware
//! (`bas-capi/firmware/`, the C API from C, built with `arm-none-eabi-gcc` against the
//! thumbv7em `libbas_capi.a`), and wants every output line but the stack peaks equal to
//! the Rust firmware's; `c_firmware_instruction_counts` (ignored; `tools/capi/bench.sh`)
//! compares the two firmwares' instruction counts and flash.
//!
//! `generated_firmware_blobs_are_current` checks that the committed blobs whose manifest
//! origin is `generated` are what [`generated`] writes; `BAS_BLESS=1` rewrites them (and
//! the state files). Blobs of any other origin (the trainer's) are only loaded.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use bas_runtime::basis::RbfKernel;
use bas_runtime::testkit::firmware::{
    bicycle_trees_sequential, car_compact_trees, car_compact_trees_of, car_trees,
    double_integrator, pendulum, random_weights,
};
use bas_runtime::testkit::Rng;
use bas_runtime::{
    BasisSpec, Controller, ControllerSpec, CostModel, Decision, MathKernel, Policy, PolicySpec,
    SimCounter, UNLIMITED,
};

const TARGET: &str = "thumbv7em-none-eabihf";
/// The emulator; `BAS_QEMU` overrides it.
fn qemu() -> String {
    std::env::var("BAS_QEMU").unwrap_or_else(|_| "qemu-system-arm".into())
}
const QEMU_TIMEOUT: Duration = Duration::from_secs(120);

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn firmware_dir() -> PathBuf {
    root().join("firmware")
}

fn blobs_dir() -> PathBuf {
    firmware_dir().join("blobs")
}

// ---------------------------------------------------------------------------------------
// The manifest and the states: what both sides read.

struct Entry {
    name: String,
    blob: Vec<u8>,
    dim: usize,
    states: Vec<Vec<f32>>,
    origin: String,
}

fn read_states(path: &Path) -> Vec<Vec<f32>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|l| l.split('#').next().unwrap_or("").trim())
        .filter(|l| !l.is_empty())
        .map(|l| {
            l.split_whitespace()
                .map(|t| t.parse::<f32>().unwrap())
                .collect()
        })
        .collect()
}

fn manifest() -> Vec<Entry> {
    let path = blobs_dir().join("manifest.txt");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut out = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        assert!(f.len() >= 3, "manifest line `{line}`");
        let blob = std::fs::read(blobs_dir().join(f[1])).unwrap();
        let states = read_states(&blobs_dir().join(f[2]));
        out.push(Entry {
            name: f[0].to_string(),
            blob,
            dim: states[0].len(),
            states,
            origin: f.get(3).unwrap_or(&"").to_string(),
        });
    }
    out
}

// ---------------------------------------------------------------------------------------
// Tools: skip or fail when QEMU or the target is missing.

fn required() -> bool {
    std::env::var("BAS_REQUIRE_QEMU").is_ok_and(|v| v == "1")
}

/// `Err(reason)` when the emulation tools are missing.
fn tools_present() -> Result<(), String> {
    let found = Command::new(qemu())
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    if !found.is_ok_and(|s| s.success()) {
        return Err(format!(
            "`{}` not found (run tools/qemu/setup.sh: apt-get install qemu-system-arm)",
            qemu()
        ));
    }
    let sysroot = Command::new("rustc")
        .args(["--print", "sysroot"])
        .output()
        .map_err(|e| format!("rustc: {e}"))?;
    let sysroot = String::from_utf8_lossy(&sysroot.stdout).trim().to_string();
    if !Path::new(&sysroot)
        .join("lib/rustlib")
        .join(TARGET)
        .exists()
    {
        return Err(format!(
            "Rust target {TARGET} not installed (rustup target add {TARGET})"
        ));
    }
    Ok(())
}

/// `true` when the test should go on; prints the note or panics otherwise.
fn ready(test: &str) -> bool {
    match tools_present() {
        Ok(()) => true,
        Err(why) if required() => panic!("{test}: BAS_REQUIRE_QEMU=1 but {why}"),
        Err(why) => {
            eprintln!("note: {test} skipped: {why}; set BAS_REQUIRE_QEMU=1 to make this a failure");
            false
        }
    }
}

/// Builds the firmware (release) and returns the ELF's path.
fn build_firmware(features: &[&str]) -> PathBuf {
    build_firmware_with(true, features)
}

/// The firmware with or without its default features (every kind of the runtime), plus
/// `features`.
fn build_firmware_with(default_features: bool, features: &[&str]) -> PathBuf {
    let dir = firmware_dir();
    let target_dir = dir.join("target");
    let mut cmd = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(&dir)
        .args(["build", "--release", "--target", TARGET])
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("CARGO_BUILD_RUSTFLAGS");
    // Features build into a directory of their own, so the builds do not evict each other.
    let mut name = features.join("-").replace('/', "_");
    if !default_features {
        cmd.arg("--no-default-features");
        name = if name.is_empty() {
            "minimal".into()
        } else {
            format!("minimal-{name}")
        };
    }
    let target_dir = if name.is_empty() {
        target_dir
    } else {
        if !features.is_empty() {
            cmd.args(["--features", &features.join(",")]);
        }
        target_dir.join(name)
    };
    cmd.env("CARGO_TARGET_DIR", &target_dir);
    let out = cmd.output().expect("running cargo for the firmware");
    if !out.status.success() {
        panic!(
            "firmware build failed:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let elf = target_dir.join(TARGET).join("release/bas-firmware");
    assert!(elf.exists(), "{} missing after the build", elf.display());
    elf
}

/// Runs the firmware on QEMU; returns (exit status, stdout, stderr).
fn run_qemu(elf: &Path, extra: &[String]) -> (i32, String, String) {
    let mut child = Command::new(qemu())
        .args([
            "-M",
            "mps2-an386",
            "-nographic",
            "-monitor",
            "none",
            "-serial",
            "none",
        ])
        .args(["-semihosting-config", "enable=on,target=native"])
        .args(extra)
        .arg("-kernel")
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting qemu");
    let stdout = child.stdout.take().unwrap();
    let stderr = child.stderr.take().unwrap();
    let out_t = std::thread::spawn(move || std::io::read_to_string(stdout).unwrap_or_default());
    let err_t = std::thread::spawn(move || std::io::read_to_string(stderr).unwrap_or_default());
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > QEMU_TIMEOUT {
            let _ = child.kill();
            let _ = child.wait();
            panic!("QEMU did not exit within {QEMU_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    (
        status.code().unwrap_or(-1),
        out_t.join().unwrap(),
        err_t.join().unwrap(),
    )
}

// ---------------------------------------------------------------------------------------
// The firmware's output.

#[derive(Debug, PartialEq)]
struct Line {
    bits: u8,
    queries: u32,
    truncated: bool,
    action: Vec<u32>,
}

impl Line {
    fn of(d: &Decision) -> Line {
        Line {
            bits: d.bits,
            queries: d.queries,
            truncated: d.truncated,
            action: d.action.iter().map(|a| a.to_bits()).collect(),
        }
    }
}

#[derive(Default)]
struct Output {
    /// (blob, state, mode) -> decision.
    results: BTreeMap<(usize, usize, String), Line>,
    /// Blob index -> (name, length).
    blobs: BTreeMap<usize, (String, usize)>,
    /// Blob index -> peak stack of decide in bytes.
    stack: BTreeMap<usize, usize>,
    /// (blob, state) of each unlimited decision, in the firmware's order.
    order: Vec<(usize, usize)>,
    done: Option<u32>,
}

fn parse(stdout: &str) -> Output {
    let mut o = Output::default();
    for line in stdout.lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        match f.first().copied() {
            Some("R") => {
                let (bi, si) = (f[1].parse().unwrap(), f[2].parse().unwrap());
                let n: usize = f[7].parse().unwrap();
                let action = f[8..8 + n]
                    .iter()
                    .map(|h| u32::from_str_radix(h, 16).unwrap())
                    .collect();
                if f[3] == "u" {
                    o.order.push((bi, si));
                }
                o.results.insert(
                    (bi, si, f[3].to_string()),
                    Line {
                        bits: f[4].parse().unwrap(),
                        queries: f[5].parse().unwrap(),
                        truncated: f[6] == "1",
                        action,
                    },
                );
            }
            Some("B") => {
                o.blobs.insert(
                    f[1].parse().unwrap(),
                    (f[2].to_string(), f[3].parse().unwrap()),
                );
            }
            Some("S") => {
                o.stack.insert(f[1].parse().unwrap(), f[2].parse().unwrap());
            }
            Some("DONE") => o.done = Some(f[1].parse().unwrap()),
            _ => {}
        }
    }
    o
}

/// What the host runtime decides for every entry, in the firmware's order.
fn host_results(entries: &[Entry]) -> BTreeMap<(usize, usize, String), Line> {
    let mut out = BTreeMap::new();
    for (bi, e) in entries.iter().enumerate() {
        let policy = Policy::new_checked(&e.blob)
            .unwrap_or_else(|err| panic!("{}: host cannot load: {err}", e.name));
        let mut ctl = Controller::new(policy);
        for (si, s) in e.states.iter().enumerate() {
            let d = ctl.decide(s, UNLIMITED, &mut SimCounter::new()).unwrap();
            out.insert((bi, si, "u".to_string()), Line::of(&d));
            let budget = ctl.budget_for(3);
            let d = ctl.decide(s, budget, &mut SimCounter::new()).unwrap();
            out.insert((bi, si, "b3".to_string()), Line::of(&d));
        }
    }
    out
}

#[test]
fn firmware_matches_host_bit_for_bit() {
    if !ready("firmware_matches_host_bit_for_bit") {
        return;
    }
    let entries = manifest();
    let elf = build_firmware(&[]);
    let (code, stdout, stderr) = run_qemu(&elf, &[]);
    assert_eq!(
        code, 0,
        "firmware exited with {code}\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    let fw = parse(&stdout);
    let host = host_results(&entries);
    assert_eq!(fw.blobs.len(), entries.len(), "blobs loaded:\n{stdout}");
    for (bi, e) in entries.iter().enumerate() {
        assert_eq!(fw.blobs[&bi], (e.name.clone(), e.blob.len()));
    }
    let mut diffs = Vec::new();
    for (key, want) in &host {
        match fw.results.get(key) {
            Some(got) if got == want => {}
            got => diffs.push(format!(
                "{} state {} ({}): firmware {got:?}, host {want:?}",
                entries[key.0].name, key.1, key.2
            )),
        }
    }
    assert_eq!(fw.results.len(), host.len(), "decision count");
    assert_eq!(fw.done, Some(host.len() as u32));
    // The stack bound the runtime publishes holds for every kind of policy.
    for (bi, &peak) in &fw.stack {
        assert!(
            peak <= bas_runtime::DECIDE_STACK_BOUND_M4F,
            "{}: decide took {peak} B of stack, above DECIDE_STACK_BOUND_M4F",
            entries[*bi].name
        );
    }
    assert!(
        diffs.is_empty(),
        "{} of {} decisions differ:\n{}",
        diffs.len(),
        host.len(),
        diffs.join("\n")
    );
    eprintln!(
        "firmware parity: {} decisions over {} blobs equal bit for bit",
        host.len(),
        entries.len()
    );
    // The closed-loop episode: the firmware's action at every step is the one the host's
    // loop applied, so with the MCU deciding, the plant goes through the same states.
    let bi = entries
        .iter()
        .position(|e| e.name == "trained-pendulum-episode")
        .expect("the manifest has the pendulum episode");
    let (_, applied) = pendulum_episode();
    for (t, a) in applied.iter().enumerate() {
        let got = &fw.results[&(bi, t, "u".to_string())];
        assert_eq!(got.action, vec![a.to_bits()], "episode step {t}");
    }
    eprintln!(
        "firmware parity: the {}-step pendulum episode's actions are the host loop's",
        applied.len()
    );
}

// ---------------------------------------------------------------------------------------
// The generated blobs and states (the builders are `bas_runtime::testkit::firmware`'s).

/// The bicycle's shipped architecture (`bas-trainer/specs/bicycle.toml`) with `bits` per
/// variable, controller `controller` (`bas`, `bas-seq`, `discrete:3`) and arbitrary
/// weights.
fn bicycle(controller: &str, bits: u8, seed: u64) -> PolicySpec {
    use firmware_sim::plants::Domain;
    let mut problem = bas_trainer::Problem::paper(Domain::Bicycle);
    problem.controller = controller.parse().unwrap();
    problem.set_bits(bits);
    let mut spec = problem.template().unwrap().spec;
    let n = spec.weights.len();
    spec.weights = random_weights(seed, n);
    spec
}

/// Every generated blob, by manifest name.
fn generated() -> Vec<(String, PolicySpec)> {
    let mut out = Vec::new();
    for kernel in [MathKernel::Exact, MathKernel::Fast] {
        for bits in [4u8, 8, 12, 16] {
            out.push((
                format!("pendulum-bas{bits}-{}", kernel.name()),
                pendulum(bits, kernel, ControllerSpec::Bas, 1),
            ));
        }
        out.push((
            format!("pendulum-exhaustive256-{}", kernel.name()),
            pendulum(8, kernel, ControllerSpec::Exhaustive { per_dim: 256 }, 2),
        ));
    }
    out.push((
        "pendulum-discrete3-exact".into(),
        pendulum(
            8,
            MathKernel::Exact,
            ControllerSpec::Discrete {
                actions: vec![vec![-50.0], vec![0.0], vec![50.0]],
            },
            3,
        ),
    ));
    out.push((
        "pendulum-aam8-exact".into(),
        pendulum(
            8,
            MathKernel::Exact,
            ControllerSpec::Aam {
                factor: 2.0,
                initial_step: 4.0,
                min_step: 1.0,
                max_step: 64.0,
            },
            4,
        ),
    ));
    out.push((
        "double-integrator-poly-bas8-exact".into(),
        double_integrator(),
    ));
    out.push(("car-trees-bas8".into(), car_trees()));
    out.push(("car-compact-trees-bas8".into(), car_compact_trees()));
    // BAS with blocks per level (format 3): 8 levels of 2 blocks, 4 trees each.
    out.push((
        "car-compact-trees-levels8".into(),
        car_compact_trees_of(ControllerSpec::BasLevels, 16, 4, 13),
    ));
    // Sequential BAS (one variable at a time): one variable (the RBF cache's path), the
    // bicycle's two, and trees; with the joint search and 9 discrete actions beside them.
    out.push((
        "pendulum-seq8-exact".into(),
        pendulum(8, MathKernel::Exact, ControllerSpec::BasSequential, 1),
    ));
    for bits in [4u8, 8] {
        out.push((format!("bicycle-bas{bits}"), bicycle("bas", bits, 20)));
        out.push((format!("bicycle-seq{bits}"), bicycle("bas-seq", bits, 20)));
    }
    out.push(("bicycle-discrete9".into(), bicycle("discrete:3", 4, 21)));
    out.push(("bicycle-trees-seq6".into(), bicycle_trees_sequential()));
    // Calibration variants, so that the cost model's coefficients can be told apart:
    // Gaussian (no sqrt), coarser and finer grids, fewer monomials, more inputs.
    for kernel in [MathKernel::Exact, MathKernel::Fast] {
        let mut p = pendulum(8, kernel, ControllerSpec::Bas, 5);
        if let BasisSpec::Rbf { kernel, .. } = &mut p.basis {
            *kernel = RbfKernel::Gaussian;
        }
        out.push((format!("calib-gauss-bas8-{}", kernel.name()), p));
    }
    for levels in [2usize, 5] {
        let mut p = pendulum(8, MathKernel::Exact, ControllerSpec::Bas, 6);
        let grid: Vec<f32> = (0..levels)
            .map(|i| -1.0 + 2.0 * i as f32 / (levels - 1) as f32)
            .collect();
        p.basis = BasisSpec::Rbf {
            constant: true,
            kernel: RbfKernel::Distance,
            sigma: 1.0,
            levels: vec![grid; 3],
        };
        p.weights = random_weights(6, 2 * (1 + levels.pow(3)));
        out.push((format!("calib-grid{levels}-bas8-exact"), p));
    }
    let mut p = double_integrator();
    if let BasisSpec::Poly { terms, .. } = &mut p.basis {
        terms.truncate(4);
    }
    p.weights = random_weights(8, 8);
    out.push(("calib-poly4-bas8-exact".into(), p));
    // 4 state variables, 27 centres over 5 inputs (two inputs with a single level).
    let mut p = pendulum(8, MathKernel::Exact, ControllerSpec::Bas, 9);
    p.domain = "calibration".into();
    p.state_dim = 4;
    p.normalise = vec![(0.0, 1.0), (0.0, 1.0), (0.0, 1.0), (0.0, 1.0), (0.0, 50.0)];
    p.basis = BasisSpec::Rbf {
        constant: true,
        kernel: RbfKernel::Distance,
        sigma: 1.0,
        levels: vec![
            vec![-1.0, 0.0, 1.0],
            vec![0.0],
            vec![0.0],
            vec![-1.0, 0.0, 1.0],
            vec![-1.0, 0.0, 1.0],
        ],
    };
    out.push(("calib-5in-bas8-exact".into(), p));
    out
}

/// The generated state files: 32 states per domain, in the plants' usual ranges, and a
/// closed-loop episode's observations.
fn generated_states() -> Vec<(&'static str, Vec<Vec<f32>>)> {
    let make = |seed, lo: &[f32], hi: &[f32]| {
        let mut r = Rng(seed);
        let mut v: Vec<Vec<f32>> = vec![vec![0.0; lo.len()]];
        while v.len() < 32 {
            v.push(lo.iter().zip(hi).map(|(&l, &h)| r.uniform(l, h)).collect());
        }
        v
    };
    vec![
        ("pendulum.states", make(100, &[-1.2, -3.0], &[1.2, 3.0])),
        (
            "double-integrator.states",
            make(200, &[-1.0, -1.0], &[1.0, 1.0]),
        ),
        ("car-on-hill.states", make(300, &[-1.0, -2.0], &[1.0, 2.0])),
        ("calibration4.states", make(400, &[-1.0; 4], &[1.0; 4])),
        (
            "bicycle.states",
            make(500, &[-0.2, -2.0, -1.3, -6.0], &[0.2, 2.0, 1.3, 6.0]),
        ),
        ("pendulum-episode.states", pendulum_episode().0),
    ]
}

/// A whole closed-loop pendulum episode on the host (`firmware-sim`, the trained 8-bit
/// BAS policy, 3,000 steps at the plant's 10 N of actuator noise, seed 5): the
/// observation the controller got at every step, and the action it applied. The
/// firmware decides the same observations; when every one of its actions equals the
/// host's, the plant, which depends on nothing else, goes through the same states: the
/// emulated MCU in the loop flies the host's trajectory.
fn pendulum_episode() -> (Vec<Vec<f32>>, Vec<f32>) {
    use firmware_sim::closed_loop::{run, LoopConfig};
    use firmware_sim::plants::{build, Domain, PlantConfig};
    let blob = std::fs::read(blobs_dir().join("trained-pendulum-bas8-exact.bas")).unwrap();
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    let plant = build(Domain::Pendulum, &PlantConfig::default()).unwrap();
    let cfg = LoopConfig {
        episodes: 1,
        seed: 5,
        record_trace: true,
        ..LoopConfig::default()
    };
    let report = run(plant.as_ref(), &mut ctl, &cfg).unwrap();
    assert!(
        report.episodes[0].success,
        "the episode falls: pick another seed"
    );
    let trace = report.trace.unwrap();
    // Without sensor noise the loop observes `(s + 0.0) as f32` of the true state.
    let observed = trace
        .iter()
        .map(|r| r.state().iter().map(|&x| (x + 0.0) as f32).collect())
        .collect();
    let applied = trace.iter().map(|r| r.action()[0] as f32).collect();
    (observed, applied)
}

/// The episode's observations are what `pendulum_episode` records, and deciding them
/// again gives the actions the loop applied (so the states file is the loop's).
#[test]
fn the_pendulum_episode_replays_on_the_host() {
    let (observed, applied) = pendulum_episode();
    assert_eq!(observed.len(), 3000);
    let committed = read_states(&blobs_dir().join("pendulum-episode.states"));
    assert!(
        committed == observed,
        "pendulum-episode.states differs from its generator: rerun with BAS_BLESS=1"
    );
    let blob = std::fs::read(blobs_dir().join("trained-pendulum-bas8-exact.bas")).unwrap();
    let mut ctl = Controller::new(Policy::new_checked(&blob).unwrap());
    for (t, (s, &a)) in observed.iter().zip(&applied).enumerate() {
        let d = ctl.decide(s, UNLIMITED, &mut SimCounter::new()).unwrap();
        assert_eq!(d.action[0].to_bits(), a.to_bits(), "step {t}");
    }
}

#[test]
fn generated_firmware_blobs_are_current() {
    let bless = std::env::var_os("BAS_BLESS").is_some();
    if bless {
        for (file, states) in generated_states() {
            let mut text = format!("# {file}: generated by tests/tests/it/firmware_parity.rs\n");
            for s in states {
                let row: Vec<String> = s.iter().map(|v| format!("{v:?}")).collect();
                text.push_str(&row.join(" "));
                text.push('\n');
            }
            std::fs::write(blobs_dir().join(file), text).unwrap();
        }
    }
    let specs: BTreeMap<String, PolicySpec> = generated().into_iter().collect();
    let manifest_text = std::fs::read_to_string(blobs_dir().join("manifest.txt")).unwrap();
    let mut checked = 0;
    for line in manifest_text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 4 || f[3] != "generated" {
            continue;
        }
        let spec = specs
            .get(f[0])
            .unwrap_or_else(|| panic!("manifest says {} is generated; no generator has it", f[0]));
        let fresh = spec.to_blob().unwrap();
        let path = blobs_dir().join(f[1]);
        if bless {
            std::fs::write(&path, &fresh).unwrap();
        }
        let committed = std::fs::read(&path).unwrap();
        assert!(
            committed == fresh,
            "{} differs from its generator: rerun with BAS_BLESS=1",
            path.display()
        );
        checked += 1;
    }
    assert!(checked > 0, "no generated blobs in the manifest");
    // Every blob in the manifest, generated or not, loads on the host.
    for e in manifest() {
        let p = Policy::new_checked(&e.blob).unwrap_or_else(|err| panic!("{}: {err}", e.name));
        assert_eq!(
            p.state_dim(),
            e.dim,
            "{}: state files and policy disagree",
            e.name
        );
        assert!(!e.origin.is_empty() || !e.states.is_empty());
    }
}

// ---------------------------------------------------------------------------------------
// Instruction counts, footprint and the cost model (a benchmark, not an assertion).

/// The sections and symbols of an ELF32 little-endian file.
struct Elf {
    sections: Vec<(String, u32, u32)>, // name, addr, size
    symbols: Vec<(String, u32, u32)>,  // name, value, size
}

fn read_elf(path: &Path) -> Elf {
    let b = std::fs::read(path).unwrap();
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]) as usize;
    let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    assert_eq!(&b[..4], b"\x7fELF");
    assert_eq!(b[4], 1, "ELF32");
    let shoff = u32_at(0x20) as usize;
    let (shentsize, shnum, shstrndx) = (u16_at(0x2E), u16_at(0x30), u16_at(0x32));
    let sh = |i: usize| shoff + i * shentsize;
    let cstr = |o: usize| {
        let end = b[o..].iter().position(|&c| c == 0).unwrap() + o;
        String::from_utf8_lossy(&b[o..end]).to_string()
    };
    let shstr = u32_at(sh(shstrndx) + 16) as usize;
    let mut sections = Vec::new();
    let mut symbols = Vec::new();
    for i in 0..shnum {
        let h = sh(i);
        let name = cstr(shstr + u32_at(h) as usize);
        let (ty, addr, off, size, link) = (
            u32_at(h + 4),
            u32_at(h + 12),
            u32_at(h + 16) as usize,
            u32_at(h + 20),
            u32_at(h + 24) as usize,
        );
        sections.push((name, addr, size));
        if ty == 2 {
            let strtab = u32_at(sh(link) + 16) as usize;
            for s in (off..off + size as usize).step_by(16) {
                let name = cstr(strtab + u32_at(s) as usize);
                symbols.push((name, u32_at(s + 4), u32_at(s + 8)));
            }
        }
    }
    Elf { sections, symbols }
}

impl Elf {
    fn section(&self, name: &str) -> u32 {
        self.sections
            .iter()
            .filter(|s| s.0 == name)
            .map(|s| s.2)
            .sum()
    }
    fn symbol(&self, name: &str) -> u32 {
        self.symbols
            .iter()
            .find(|s| s.0 == name)
            .unwrap_or_else(|| panic!("symbol {name} not in the ELF"))
            .1
    }
    fn flash(&self) -> u32 {
        self.section(".vector_table") + self.section(".text") + self.section(".rodata")
    }
}

fn build_plugin() -> PathBuf {
    let src = root().join("tools/qemu/insn_count.c");
    let out = firmware_dir().join("target/insn_count.so");
    std::fs::create_dir_all(out.parent().unwrap()).unwrap();
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let st = Command::new(cc)
        .args(["-shared", "-fPIC", "-O2", "-Wall", "-o"])
        .arg(&out)
        .arg(&src)
        .status()
        .expect("running the C compiler for the QEMU plugin");
    assert!(st.success(), "building {} failed", src.display());
    out
}

/// Coefficient names in `CostModel` order, and its values.
const COEF: [&str; 13] = [
    "decide",
    "per_input",
    "query",
    "per_centre_input",
    "exp_exact",
    "exp_fast",
    "sqrt_exact",
    "sqrt_fast",
    "per_term_factor",
    "per_weight",
    "per_tree_node",
    "per_block",
    "per_action",
];

fn coef_values(m: &CostModel) -> [f64; 13] {
    [
        m.decide,
        m.per_input,
        m.query,
        m.per_centre_input,
        m.exp_exact,
        m.exp_fast,
        m.sqrt_exact,
        m.sqrt_fast,
        m.per_term_factor,
        m.per_weight,
        m.per_tree_node,
        m.per_block,
        m.per_action,
    ]
    .map(f64::from)
}

/// The cost model's prediction for a full decision is linear in the coefficients: the
/// multiplier of each, found by charging a model with that coefficient alone at 1.
fn design_row(blob: &[u8], queries: u32) -> [f64; 13] {
    let mut row = [0.0; 13];
    for (i, r) in row.iter_mut().enumerate() {
        let mut v = [0u32; 13];
        v[i] = 1;
        let m = CostModel {
            unit: bas_runtime::CostUnit::Instructions,
            decide: v[0],
            per_input: v[1],
            query: v[2],
            per_centre_input: v[3],
            exp_exact: v[4],
            exp_fast: v[5],
            sqrt_exact: v[6],
            sqrt_fast: v[7],
            per_term_factor: v[8],
            per_weight: v[9],
            per_tree_node: v[10],
            per_block: v[11],
            per_action: v[12],
            jitter_pct: 0,
        };
        let ctl = Controller::with_cost_model(Policy::new_checked(blob).unwrap(), m);
        *r = f64::from(ctl.budget_for(queries));
    }
    row
}

/// The one cost fit: how `CostModel::CORTEX_M4F_INSTRUCTIONS` is refitted to measured
/// decisions. Non-negative least squares on each blob's slowest decision (`max`), rows
/// weighted by relative error and the pendulum BAS blobs 3x (the budgets firmware uses
/// most), by coordinate descent; the weight of every blob predicted below its max is
/// raised until none is; then the coefficients are scaled so that every prediction is at
/// least the max, and rounded up. A budget must not be under the slowest decision, hence
/// the max and the one-sided weights.
fn refit(names: &[String], rows: &[[f64; 13]], max: &[f64]) -> [u32; 13] {
    let pred =
        |x: &[f64; 13], row: &[f64; 13]| -> f64 { row.iter().zip(x).map(|(a, b)| a * b).sum() };
    let mut x = [1.0f64; 13];
    let mut boost = vec![1.0f64; rows.len()];
    for _ in 0..40 {
        let w: Vec<f64> = names
            .iter()
            .zip(max)
            .zip(&boost)
            .map(|((n, y), b)| if n.starts_with("pendulum-bas") { 3.0 } else { 1.0 } * b / y)
            .collect();
        for _ in 0..300 {
            for j in 0..13 {
                let (mut num, mut den) = (0.0, 0.0);
                for ((row, &y), &wi) in rows.iter().zip(max).zip(&w) {
                    let r = y - pred(&x, row) + row[j] * x[j];
                    num += wi * wi * row[j] * r;
                    den += wi * wi * row[j] * row[j];
                }
                if den > 0.0 {
                    x[j] = (num / den).max(0.0);
                }
            }
        }
        for (b, (row, &y)) in boost.iter_mut().zip(rows.iter().zip(max)) {
            if pred(&x, row) / y < 1.005 {
                *b *= 1.6;
            }
        }
    }
    let scale = rows
        .iter()
        .zip(max)
        .map(|(row, &y)| y / pred(&x, row))
        .fold(f64::NEG_INFINITY, f64::max);
    x.map(|v| (v * scale * 1.005).ceil() as u32)
}

/// The refit on the committed blobs' own design rows, against counts that a known model
/// gives exactly (plus a blob-dependent excess, as measured decisions vary): it must
/// cover every blob's slowest decision and stay close above it.
#[test]
fn refit_covers_every_blob_and_stays_close() {
    let entries = manifest();
    let truth = CostModel::CORTEX_M4F_INSTRUCTIONS;
    let x = coef_values(&truth);
    let (mut names, mut rows, mut max) = (Vec::new(), Vec::new(), Vec::new());
    for (i, e) in entries.iter().enumerate() {
        let policy = Policy::new_checked(&e.blob).unwrap();
        let q = Controller::new(policy).full_queries();
        let row = design_row(&e.blob, q);
        let exact: f64 = row.iter().zip(&x).map(|(a, b)| a * b).sum();
        names.push(e.name.clone());
        rows.push(row);
        max.push((exact * (1.0 + 0.01 * (i % 3) as f64)).round());
    }
    let fit = refit(&names, &rows, &max).map(f64::from);
    for ((n, row), &y) in names.iter().zip(&rows).zip(&max) {
        let p: f64 = row.iter().zip(&fit).map(|(a, b)| a * b).sum();
        assert!(p >= y, "{n}: refit predicts {p}, below the slowest {y}");
        assert!(p <= 1.25 * y, "{n}: refit predicts {p}, far above {y}");
    }
}

#[test]
#[ignore = "benchmark: run by tools/qemu/bench.sh"]
fn firmware_instruction_counts() {
    if !ready("firmware_instruction_counts") {
        return;
    }
    let entries = manifest();
    let elf_path = build_firmware(&[]);
    let bare_path = build_firmware(&["no-decide"]);
    let plugin = build_plugin();
    let elf = read_elf(&elf_path);
    let bare = read_elf(&bare_path);
    let mark = elf.symbol("bas_mark") & !1;
    let counts_path = firmware_dir().join("target/insn_counts.txt");
    let arg = format!(
        "{},addr={mark:#x},out={}",
        plugin.display(),
        counts_path.display()
    );
    let (code, stdout, stderr) = run_qemu(&elf_path, &["-plugin".into(), arg]);
    assert_eq!(code, 0, "firmware failed:\n{stdout}\n{stderr}");
    let fw = parse(&stdout);
    let counts_text = std::fs::read_to_string(&counts_path).unwrap();
    let mut intervals = Vec::new();
    let mut total = 0u64;
    for l in counts_text.lines() {
        let f: Vec<&str> = l.split_whitespace().collect();
        match f[0] {
            "I" => intervals.push(f[2].parse::<u64>().unwrap()),
            "T" => total = f[1].parse().unwrap(),
            _ => {}
        }
    }
    // Interval 0 is the calibration pair: the cost of the markers themselves.
    let overhead = intervals[0];
    assert_eq!(
        intervals.len() - 1,
        fw.order.len(),
        "one interval per decision"
    );
    let mut per_blob: BTreeMap<usize, Vec<u64>> = BTreeMap::new();
    for (&(bi, _), &c) in fw.order.iter().zip(&intervals[1..]) {
        per_blob.entry(bi).or_default().push(c - overhead);
    }

    println!("\nQEMU {} mps2-an386, plugin tools/qemu/insn_count.c; marker overhead {overhead} instructions subtracted; whole run {total} instructions\n",
        String::from_utf8_lossy(&Command::new(qemu()).arg("--version").output().unwrap().stdout).lines().next().unwrap_or(""));
    println!("| blob | bytes | queries | mean | min | max | per query | peak stack (B) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    let mut means = BTreeMap::new();
    let (mut rows, mut mean_counts, mut maxes, mut names) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for (bi, e) in entries.iter().enumerate() {
        let c = &per_blob[&bi];
        let mean = c.iter().sum::<u64>() as f64 / c.len() as f64;
        let q = fw.results[&(bi, 0, "u".to_string())].queries;
        means.insert(e.name.clone(), mean);
        println!(
            "| {} | {} | {q} | {mean:.0} | {} | {} | {:.0} | {} |",
            e.name,
            e.blob.len(),
            c.iter().min().unwrap(),
            c.iter().max().unwrap(),
            mean / f64::from(q),
            fw.stack[&bi]
        );
        rows.push(design_row(&e.blob, q));
        mean_counts.push(mean);
        maxes.push(*c.iter().max().unwrap() as f64);
        names.push((e.name.clone(), q));
    }
    let get = |n: &str| means.get(n).copied().unwrap_or(f64::NAN);
    println!("\nRatios:");
    for k in ["exact", "fast"] {
        let b8 = get(&format!("pendulum-bas8-{k}"));
        println!(
            "- {k}: 16 bits / 8 bits = {:.2}; exhaustive-256 / 8-bit BAS = {:.1}",
            get(&format!("pendulum-bas16-{k}")) / b8,
            get(&format!("pendulum-exhaustive256-{k}")) / b8
        );
    }

    // Footprint.
    println!("\nFootprint (bytes):");
    let show = |name: &str, e: &Elf| {
        println!(
            "- {name}: .text {} .rodata {} .vector_table {} (flash {}); .data {} .bss {} .uninit {}",
            e.section(".text"),
            e.section(".rodata"),
            e.section(".vector_table"),
            e.flash(),
            e.section(".data"),
            e.section(".bss"),
            e.section(".uninit")
        )
    };
    show("firmware", &elf);
    show("firmware without the runtime (feature no-decide)", &bare);
    println!(
        "- the runtime's share: .text {} .rodata {} (flash {})",
        elf.section(".text") as i64 - bare.section(".text") as i64,
        elf.section(".rodata") as i64 - bare.section(".rodata") as i64,
        elf.flash() as i64 - bare.flash() as i64
    );
    let blobs: usize = entries.iter().map(|e| e.blob.len()).sum();
    println!("- blobs embedded: {blobs} bytes in {} files", entries.len());
    let mut rt: Vec<_> = elf
        .symbols
        .iter()
        .filter(|s| s.2 > 0 && s.0.contains("bas_runtime"))
        .collect();
    rt.sort_by_key(|s| std::cmp::Reverse(s.2));
    println!(
        "- symbols of bas_runtime that survived inlining: {} bytes; largest: {}",
        rt.iter().map(|s| s.2).sum::<u32>(),
        rt.iter()
            .take(6)
            .map(|s| format!("{} {}", s.2, short(&s.0)))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let mut libs = BTreeMap::<&str, u32>::new();
    for s in &elf.symbols {
        for lib in [
            "libm",
            "micromath",
            "postcard",
            "crc",
            "compiler_builtins",
            "core",
        ] {
            if s.0.contains(&format!("{}{lib}", lib.len())) {
                *libs.entry(lib).or_default() += s.2;
            }
        }
    }
    println!("- other crates' surviving symbols: {libs:?}");

    // What an application links: the runtime with only the kinds its policy needs.
    println!("\nThe runtime's share of flash by the kinds built in (runtime features):");
    println!("| build | runtime flash (B) |\n|---|---:|");
    let share = |e: &Elf| e.flash() as i64 - bare.flash() as i64;
    for (label, features) in [
        ("BAS, RBF grid, linear skew (no optional feature)", &[][..]),
        ("+ poly", &["bas-runtime/poly"][..]),
        ("+ trees", &["bas-runtime/trees"][..]),
        ("+ exhaustive", &["bas-runtime/exhaustive"][..]),
        ("+ discrete", &["bas-runtime/discrete"][..]),
        ("+ aam", &["bas-runtime/aam"][..]),
        ("+ power-skew", &["bas-runtime/power-skew"][..]),
        ("+ table-skew", &["bas-runtime/table-skew"][..]),
    ] {
        let e = read_elf(&build_firmware_with(false, features));
        println!("| {label} | {} |", share(&e));
    }
    println!("| every kind (the default) | {} |", share(&elf));

    // Cost model: the shipped model against the measurements, and the refit.
    let model = CostModel::CORTEX_M4F_INSTRUCTIONS;
    let x0 = coef_values(&model);
    let blob_names: Vec<String> = names.iter().map(|(n, _)| n.clone()).collect();
    let fit = refit(&blob_names, &rows, &maxes).map(f64::from);
    println!("\n| blob | queries | CORTEX_M4F budget_for(full) | measured mean | measured max | model / mean | model / max | refit | refit / max |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (((row, &mean), &max), (name, q)) in rows.iter().zip(&mean_counts).zip(&maxes).zip(&names) {
        let pred: f64 = row.iter().zip(&x0).map(|(a, b)| a * b).sum();
        let fitted: f64 = row.iter().zip(&fit).map(|(a, b)| a * b).sum();
        println!(
            "| {name} | {q} | {pred:.0} | {mean:.0} | {max:.0} | {:.3} | {:.3} | {fitted:.0} | {:.3} |",
            pred / mean,
            pred / max,
            fitted / max
        );
    }
    println!("\nRefitted coefficients (instructions; `refit`: every prediction at or above the slowest decision):");
    println!("| coefficient | CORTEX_M4F | refit |");
    println!("|---|---:|---:|");
    for ((n, a), b) in COEF.iter().zip(&x0).zip(&fit) {
        println!("| {n} | {a:.0} | {b:.0} |");
    }
    println!("\nEND-OF-BENCH");
}

fn short(sym: &str) -> String {
    // _ZN11bas_runtime5basis3Rbf...E -> bas_runtime::basis::Rbf...
    let mut out = Vec::new();
    let mut s = sym.trim_start_matches("_ZN");
    while let Some(n) = s
        .find(|c: char| !c.is_ascii_digit())
        .filter(|&i| i > 0)
        .and_then(|i| s[..i].parse::<usize>().ok().map(|n| (i, n)))
    {
        let (i, n) = n;
        if s.len() < i + n {
            break;
        }
        out.push(&s[i..i + n]);
        s = &s[i + n..];
    }
    out.retain(|p| !(p.starts_with('h') && p.len() == 17));
    out.join("::")
}

// ---------------------------------------------------------------------------------------
// The C firmware (bas-capi/firmware/): the C API from C, linked with the thumbv7em
// staticlib, on the same board, with the same blobs, states and output lines.

/// The ARM C compiler; `BAS_ARM_GCC` overrides it.
fn arm_gcc() -> String {
    std::env::var("BAS_ARM_GCC").unwrap_or_else(|_| "arm-none-eabi-gcc".into())
}

/// `ready`, and the ARM C compiler (and its newlib) present. With `BAS_REQUIRE_QEMU=1`
/// (which `tools/qemu/setup.sh` makes possible by installing both) a missing one fails.
fn c_ready(test: &str) -> bool {
    if !ready(test) {
        return false;
    }
    let found = Command::new(arm_gcc())
        .args([
            "-mcpu=cortex-m4",
            "-mthumb",
            "-mfloat-abi=hard",
            "-mfpu=fpv4-sp-d16",
        ])
        .arg("-print-file-name=libc_nano.a")
        .output();
    let why = match found {
        Ok(o)
            if o.status.success()
                && Path::new(String::from_utf8_lossy(&o.stdout).trim()).is_absolute() =>
        {
            return true
        }
        Ok(_) => format!(
            "`{}` has no newlib (apt-get install libnewlib-arm-none-eabi)",
            arm_gcc()
        ),
        Err(_) => format!(
            "`{}` not found (tools/qemu/setup.sh installs gcc-arm-none-eabi)",
            arm_gcc()
        ),
    };
    if required() {
        panic!("{test}: BAS_REQUIRE_QEMU=1 but {why}");
    }
    eprintln!("note: {test} skipped: {why}; set BAS_REQUIRE_QEMU=1 to make this a failure");
    false
}

fn capi_dir() -> PathBuf {
    root().join("bas-capi")
}

/// `cargo rustc -p bas-capi --lib --crate-type staticlib --target thumbv7em-none-eabihf
/// --profile capi-release` (target directory `target/capi-firmware`); returns
/// `libbas_capi.a`. `--crate-type staticlib` alone, because cargo drops the profile's LTO
/// for a crate that is also an `rlib` (as `bas-capi` is, for its Rust tests): without it
/// the runtime is not inlined into the entry points (8-bit pendulum: +2.8% instructions).
fn build_capi_staticlib() -> PathBuf {
    let target_dir = root().join("target/capi-firmware");
    let out = Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .current_dir(root())
        .args([
            "rustc",
            "-p",
            "bas-capi",
            "--lib",
            "--crate-type",
            "staticlib",
        ])
        .args(["--target", TARGET, "--profile", "capi-release"])
        .env("CARGO_TARGET_DIR", &target_dir)
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .env_remove("CARGO_BUILD_RUSTFLAGS")
        .output()
        .expect("running cargo for bas-capi");
    assert!(
        out.status.success(),
        "bas-capi staticlib build failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lib = target_dir.join(TARGET).join("capi-release/libbas_capi.a");
    assert!(lib.exists(), "{} missing after the build", lib.display());
    lib
}

/// The manifest as C: every blob's bytes and every state's exact f32 bits.
fn entries_c(entries: &[Entry]) -> String {
    use std::fmt::Write as _;
    let mut c = String::from(
        "/* Generated by tests/tests/it/firmware_parity.rs from firmware/blobs/manifest.txt. */\n\
         #include \"entries.h\"\n\n",
    );
    for (i, e) in entries.iter().enumerate() {
        write!(c, "static const uint8_t blob{i}[{}] = {{", e.blob.len()).unwrap();
        for (k, b) in e.blob.iter().enumerate() {
            if k % 16 == 0 {
                c.push_str("\n   ");
            }
            write!(c, " 0x{b:02x},").unwrap();
        }
        let n = e.states.len() * e.dim;
        write!(
            c,
            "\n}};\nstatic const union {{ uint32_t u[{n}]; float f[{n}]; }} states{i} = {{{{"
        )
        .unwrap();
        for (k, v) in e.states.iter().flatten().enumerate() {
            if k % 8 == 0 {
                c.push_str("\n   ");
            }
            write!(c, " 0x{:08x}u,", v.to_bits()).unwrap();
        }
        c.push_str("\n}};\n\n");
    }
    c.push_str("const struct entry ENTRIES[] = {\n");
    for (i, e) in entries.iter().enumerate() {
        writeln!(
            c,
            "    {{{:?}, blob{i}, sizeof blob{i}, {}, states{i}.f, {}}},",
            e.name,
            e.dim,
            e.states.len()
        )
        .unwrap();
    }
    writeln!(c, "}};\nconst size_t N_ENTRIES = {};", entries.len()).unwrap();
    c
}

/// The C compiler's flags for the firmware: the M4F with its FPU, strict C99.
const C_FLAGS: &[&str] = &[
    "-mcpu=cortex-m4",
    "-mthumb",
    "-mfloat-abi=hard",
    "-mfpu=fpv4-sp-d16",
    "-std=c99",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-pedantic",
    "-O2",
    "-g",
    "-ffunction-sections",
    "-fdata-sections",
];

/// Builds the C firmware (with `-DBAS_NO_DECIDE` when `no_decide`: the same blobs and
/// states, no library call) and returns the ELF's path.
fn build_c_firmware(entries: &[Entry], no_decide: bool) -> PathBuf {
    let lib = build_capi_staticlib();
    let fw = capi_dir().join("firmware");
    let out_dir = root().join("target/capi-firmware/c");
    std::fs::create_dir_all(&out_dir).unwrap();
    let entries_path = out_dir.join("entries.c");
    let text = entries_c(entries);
    if std::fs::read_to_string(&entries_path).ok().as_deref() != Some(&text) {
        std::fs::write(&entries_path, text).unwrap();
    }
    let elf = out_dir.join(if no_decide {
        "bas-c-firmware-no-decide"
    } else {
        "bas-c-firmware"
    });
    let mut cmd = Command::new(arm_gcc());
    cmd.args(C_FLAGS)
        .arg("-I")
        .arg(capi_dir().join("include"))
        .arg("-I")
        .arg(&fw);
    if no_decide {
        cmd.arg("-DBAS_NO_DECIDE");
    }
    cmd.arg(fw.join("main.c"))
        .arg(fw.join("startup.c"))
        .arg(fw.join("semihost.c"))
        .arg(&entries_path)
        .args(["-nostartfiles", "--specs=nano.specs", "-Wl,--gc-sections"])
        .arg(format!("-Wl,-T,{}", fw.join("link.ld").display()))
        .arg(&lib)
        .arg("-o")
        .arg(&elf);
    let out = cmd.output().expect("running arm-none-eabi-gcc");
    assert!(
        out.status.success(),
        "C firmware build failed ({cmd:?}):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    elf
}

/// The lines both firmwares print the same: all but `S` (stack peaks: the C path's
/// frames are its own).
fn comparable(stdout: &str) -> Vec<&str> {
    stdout.lines().filter(|l| !l.starts_with("S ")).collect()
}

#[test]
fn c_firmware_matches_host_bit_for_bit() {
    if !c_ready("c_firmware_matches_host_bit_for_bit") {
        return;
    }
    let entries = manifest();
    let elf = build_c_firmware(&entries, false);
    let (code, stdout, stderr) = run_qemu(&elf, &[]);
    assert_eq!(
        code, 0,
        "C firmware exited with {code}\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    let fw = parse(&stdout);
    let host = host_results(&entries);
    assert_eq!(fw.blobs.len(), entries.len(), "blobs loaded:\n{stdout}");
    for (bi, e) in entries.iter().enumerate() {
        assert_eq!(fw.blobs[&bi], (e.name.clone(), e.blob.len()));
    }
    let mut diffs = Vec::new();
    for (key, want) in &host {
        match fw.results.get(key) {
            Some(got) if got == want => {}
            got => diffs.push(format!(
                "{} state {} ({}): C firmware {got:?}, host {want:?}",
                entries[key.0].name, key.1, key.2
            )),
        }
    }
    assert_eq!(fw.results.len(), host.len(), "decision count");
    assert_eq!(fw.done, Some(host.len() as u32));
    assert!(
        diffs.is_empty(),
        "{} of {} decisions differ:\n{}",
        diffs.len(),
        host.len(),
        diffs.join("\n")
    );
    assert_eq!(fw.stack.len(), entries.len(), "one stack line per blob");
    // And line for line what the Rust firmware prints.
    let (rcode, rust_out, rust_err) = run_qemu(&build_firmware(&[]), &[]);
    assert_eq!(rcode, 0, "Rust firmware failed:\n{rust_out}\n{rust_err}");
    let (c_lines, r_lines) = (comparable(&stdout), comparable(&rust_out));
    assert_eq!(
        c_lines.len(),
        r_lines.len(),
        "line count, C firmware against Rust firmware"
    );
    for (i, (c, r)) in c_lines.iter().zip(&r_lines).enumerate() {
        assert_eq!(c, r, "line {i}: C firmware against Rust firmware");
    }
    eprintln!(
        "C firmware parity: {} decisions over {} blobs equal the host's bit for bit, and its {} lines the Rust firmware's",
        host.len(),
        entries.len(),
        c_lines.len()
    );
}

/// Runs a firmware under the counting plugin: its parsed output and the instructions of
/// each marked (unlimited) decision, the markers' own cost subtracted, per blob.
fn counted(elf_path: &Path, tag: &str) -> (Output, BTreeMap<usize, Vec<u64>>) {
    let plugin = build_plugin();
    let elf = read_elf(elf_path);
    let mark = elf.symbol("bas_mark") & !1;
    let counts_path = root().join(format!("target/capi-firmware/insn_counts-{tag}.txt"));
    std::fs::create_dir_all(counts_path.parent().unwrap()).unwrap();
    let arg = format!(
        "{},addr={mark:#x},out={}",
        plugin.display(),
        counts_path.display()
    );
    let (code, stdout, stderr) = run_qemu(elf_path, &["-plugin".into(), arg]);
    assert_eq!(code, 0, "{tag} firmware failed:\n{stdout}\n{stderr}");
    let fw = parse(&stdout);
    let intervals: Vec<u64> = std::fs::read_to_string(&counts_path)
        .unwrap()
        .lines()
        .filter_map(|l| l.strip_prefix("I "))
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect();
    let overhead = intervals[0];
    assert_eq!(
        intervals.len() - 1,
        fw.order.len(),
        "{tag}: one interval per decision"
    );
    let mut per_blob: BTreeMap<usize, Vec<u64>> = BTreeMap::new();
    for (&(bi, _), &c) in fw.order.iter().zip(&intervals[1..]) {
        per_blob.entry(bi).or_default().push(c - overhead);
    }
    (fw, per_blob)
}

/// Flash of the C firmware: everything the linker script puts in FLASH.
fn c_flash(e: &Elf) -> u32 {
    [".isr_vector", ".text", ".rodata", ".ARM.exidx", ".data"]
        .iter()
        .map(|s| e.section(s))
        .sum()
}

#[test]
#[ignore = "benchmark: run by tools/capi/bench.sh"]
fn c_firmware_instruction_counts() {
    if !c_ready("c_firmware_instruction_counts") {
        return;
    }
    let entries = manifest();
    let rust_elf = build_firmware(&[]);
    let rust_bare = build_firmware(&["no-decide"]);
    let c_elf = build_c_firmware(&entries, false);
    let c_bare = build_c_firmware(&entries, true);
    let (rust_fw, rust_counts) = counted(&rust_elf, "rust");
    let (c_fw, c_counts) = counted(&c_elf, "c");
    assert_eq!(
        rust_fw.results, c_fw.results,
        "the two firmwares decide differently"
    );
    println!("\nInstructions per unlimited decision (QEMU mps2-an386, plugin tools/qemu/insn_count.c, markers' cost subtracted): the Rust firmware (decide through run_decide) against the C firmware (bas_decide_dwt)\n");
    println!("| blob | decisions | Rust mean | C mean | C - Rust | C / Rust | Rust max | C max | stack Rust / C (B) |");
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut worst: f64 = 0.0;
    for (bi, e) in entries.iter().enumerate() {
        let (r, c) = (&rust_counts[&bi], &c_counts[&bi]);
        let mean = |v: &Vec<u64>| v.iter().sum::<u64>() as f64 / v.len() as f64;
        let (rm, cm) = (mean(r), mean(c));
        worst = worst.max((cm / rm - 1.0).abs());
        println!(
            "| {} | {} | {rm:.0} | {cm:.0} | {:+.0} | {:.4} | {} | {} | {} / {} |",
            e.name,
            r.len(),
            cm - rm,
            cm / rm,
            r.iter().max().unwrap(),
            c.iter().max().unwrap(),
            rust_fw.stack[&bi],
            c_fw.stack[&bi]
        );
    }
    println!(
        "\nLargest |C / Rust - 1| over the blobs: {:.2}%",
        100.0 * worst
    );
    let (re, rb, ce, cb) = (
        read_elf(&rust_elf),
        read_elf(&rust_bare),
        read_elf(&c_elf),
        read_elf(&c_bare),
    );
    println!("\nFlash (bytes; every blob and state embedded in both):");
    println!(
        "- Rust firmware {} (without decide {}: the runtime's share {})",
        re.flash(),
        rb.flash(),
        re.flash() as i64 - rb.flash() as i64
    );
    println!(
        "- C firmware {} (-DBAS_NO_DECIDE {}: the library's share {})",
        c_flash(&ce),
        c_flash(&cb),
        c_flash(&ce) as i64 - c_flash(&cb) as i64
    );
    println!(
        "- C firmware .text {} .rodata {} .data {} .bss {}",
        ce.section(".text"),
        ce.section(".rodata"),
        ce.section(".data"),
        ce.section(".bss")
    );
    println!("\nEND-OF-BENCH");
}
