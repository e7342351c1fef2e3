//! `export --c`: the header holds the blob's bytes unchanged, its dimensions and ranges,
//! and compiles as strict C99.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_bas-trainer"))
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// The bytes of the `{name}_blob` array in `header`.
fn array_bytes(header: &str, name: &str) -> Vec<u8> {
    let start = header
        .find(&format!("{name}_blob["))
        .and_then(|i| header[i..].find('{').map(|j| i + j + 1))
        .unwrap();
    let end = start + header[start..].find("};").unwrap();
    header[start..end]
        .split(',')
        .map(str::trim)
        .filter(|t| !t.is_empty())
        .map(|t| u8::from_str_radix(t.trim_start_matches("0x"), 16).unwrap())
        .collect()
}

#[test]
fn the_header_is_a_view_of_the_blob() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("pendulum_policy.h");
    let blob = data("pendulum-lspi-bas8.bas");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/pendulum.toml");
    let o = bin()
        .args(["export", "--c"])
        .arg(&blob)
        .args(["--name", "pendulum_policy", "--spec"])
        .arg(&spec)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let h = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        array_bytes(&h, "pendulum_policy"),
        std::fs::read(&blob).unwrap()
    );
    for want in [
        "#define PENDULUM_POLICY_STATE_DIM 2",
        "#define PENDULUM_POLICY_ACTION_DIM 1",
        "#define PENDULUM_POLICY_BLOB_LEN 335",
        "#define PENDULUM_POLICY_ACTION0_MIN -50.0f",
        "#define PENDULUM_POLICY_ACTION0_MAX 50.0f",
        "[0] theta        rad",
        "[1] theta_dot    rad/s",
        "[0] force        N        range [-50, 50], 8 bits (256 values)",
        "__attribute__((aligned(4)))",
    ] {
        assert!(h.contains(want), "{want}:\n{h}");
    }

    // It compiles as strict C and the array has the blob's length.
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let c = dir.path().join("use.c");
    std::fs::write(
        &c,
        "#include \"pendulum_policy.h\"\n\
         typedef char len_ok[sizeof pendulum_policy_blob == PENDULUM_POLICY_BLOB_LEN ? 1 : -1];\n\
         int main(void) { return pendulum_policy_blob[0] == 'B' ? 0 : 1; }\n",
    )
    .unwrap();
    let exe = dir.path().join("use");
    match Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o"])
        .arg(&exe)
        .arg(&c)
        .current_dir(dir.path())
        .output()
    {
        Ok(r) => {
            assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
            assert!(Command::new(&exe).status().unwrap().success());
        }
        Err(e) if std::env::var_os("BAS_REQUIRE_CC").is_none() => {
            eprintln!("SKIPPED: no C compiler ({cc}: {e}); set BAS_REQUIRE_CC=1 to fail");
        }
        Err(e) => panic!("{cc}: {e}"),
    }
}

#[test]
fn export_refuses_a_spec_of_another_problem_and_a_bad_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.h");
    let blob = data("pendulum-lspi-bas8.bas");
    let spec = Path::new(env!("CARGO_MANIFEST_DIR")).join("specs/car-on-hill.toml");
    for (args, want) in [
        (
            vec!["--spec", spec.to_str().unwrap()],
            "but the blob is pendulum",
        ),
        (vec!["--name", "9lives"], "--name 9lives: a C identifier"),
    ] {
        let o = bin()
            .args(["export", "--c"])
            .arg(&blob)
            .args(&args)
            .arg("-o")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(want) && err.lines().count() == 1, "{err}");
        assert!(!out.exists());
    }
}

#[test]
fn inspect_tells_a_firmware_engineer_the_budget() {
    let blob = data("pendulum-lspi-bas8.bas");
    let o = bin()
        .arg("inspect")
        .arg(&blob)
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success());
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let fw = &v["firmware"];
    assert_eq!(fw["controller_ram_bytes"], bas_runtime::CONTROLLER_BYTES_32);
    assert_eq!(
        fw["decide_stack_bound_bytes"],
        bas_runtime::DECIDE_STACK_BOUND_M4F
    );
    assert_eq!(fw["full_decision_queries"], 8);
    let (i, c) = (
        fw["worst_case_instructions"].as_u64().unwrap(),
        fw["worst_case_cycles"].as_u64().unwrap(),
    );
    // The default model is the instruction fit at 2 cycles per instruction, rounded up
    // coefficient by coefficient.
    assert!(c >= 2 * i && c <= 2 * i + 16, "{i} {c}");
    let text = bin().arg("inspect").arg(&blob).output().unwrap();
    let text = String::from_utf8(text.stdout).unwrap();
    assert!(
        text.contains(&format!("at most {i} instructions and {c} cycles")),
        "{text}"
    );
}
