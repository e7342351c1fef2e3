//! `include/bas.h` is what cbindgen generates from `src/lib.rs` now: the test regenerates
//! it in memory and fails when the committed file differs (`BAS_BLESS=1` rewrites it).
//! It also compiles the header as C99 with every warning an error, when a C compiler is
//! there (required with `BAS_REQUIRE_CC=1`).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::path::PathBuf;
use std::process::Command;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn generate() -> String {
    let config = cbindgen::Config::from_file(dir().join("cbindgen.toml")).unwrap();
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir().join("src/lib.rs"))
        .generate()
        .expect("cbindgen failed on src/lib.rs");
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).unwrap()
}

#[test]
fn header_is_current() {
    let fresh = generate();
    let path = dir().join("include/bas.h");
    if std::env::var_os("BAS_BLESS").is_some() {
        std::fs::write(&path, &fresh).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "{} is stale: regenerate it with BAS_BLESS=1 cargo test -p bas-capi --test it header::",
        path.display()
    );
    // The parts a C user relies on are there.
    for name in [
        "bas_controller_init",
        "bas_policy_check",
        "bas_decide(",
        "bas_decide_modelled",
        "bas_decide_dwt",
        "bas_strerror",
        "BAS_CONTROLLER_SIZE",
        "BAS_CONTROLLER_ALIGN",
        "BAS_ERR_CHECKSUM = 4",
        "typedef int32_t bas_status;",
    ] {
        assert!(fresh.contains(name), "bas.h lacks {name}");
    }
}

/// `cc`, or `None` (a loud note) when there is none and `BAS_REQUIRE_CC` is not 1.
pub fn cc() -> Option<String> {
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
    eprintln!("\n!!! note: no C compiler `{cc}`: the C header test is SKIPPED (set BAS_REQUIRE_CC=1 to fail instead)\n");
    None
}

fn compile_header(cc: &str, std: &str, extra: &[&str]) {
    let out = std::env::temp_dir().join(format!("bas-h-{}-{std}.o", std::process::id()));
    let src = dir().join("tests/c/header_only.c");
    let o = Command::new(cc)
        .args([
            &format!("-std={std}"),
            "-Wall",
            "-Wextra",
            "-Werror",
            "-pedantic",
            "-c",
        ])
        .args(extra)
        .arg("-I")
        .arg(dir().join("include"))
        .arg(&src)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let _ = std::fs::remove_file(&out);
    assert!(
        o.status.success(),
        "{cc} -std={std} {extra:?} rejects bas.h:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn header_compiles_as_strict_c() {
    let Some(cc) = cc() else { return };
    compile_header(&cc, "c99", &[]);
    compile_header(&cc, "c11", &[]);
}

/// The Cortex-M4F side of the header (32-bit constants, the DWT functions), with
/// `arm-none-eabi-gcc` when it is installed (`tools/capi/ci.sh` requires it and runs
/// this test with `BAS_REQUIRE_ARM_GCC=1`).
#[test]
fn header_compiles_for_cortex_m4f() {
    let gcc = "arm-none-eabi-gcc";
    if !Command::new(gcc)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
    {
        if std::env::var("BAS_REQUIRE_ARM_GCC").is_ok_and(|v| v == "1") {
            panic!(
                "BAS_REQUIRE_ARM_GCC=1 but {gcc} is not there (tools/qemu/setup.sh installs it)"
            );
        }
        eprintln!("\n!!! note: no {gcc}: the Cortex-M header check is SKIPPED\n");
        return;
    }
    let m4f = [
        "-mcpu=cortex-m4",
        "-mthumb",
        "-mfloat-abi=hard",
        "-mfpu=fpv4-sp-d16",
    ];
    let mut args = m4f.to_vec();
    args.push("-DBAS_EXPECT_CORTEX_M");
    compile_header(gcc, "c99", &args);
}

/// The README's "minimal controller" compiles as strict C99 against the header.
#[test]
fn readme_example_compiles() {
    let readme = std::fs::read_to_string(dir().join("README.md")).unwrap();
    let example = readme
        .split("```c\n")
        .nth(1)
        .and_then(|s| s.split("```").next())
        .expect("README.md has a ```c block");
    assert!(example.contains("bas_controller_init") && example.contains("bas_decide"));
    let Some(cc) = cc() else { return };
    let src = std::env::temp_dir().join(format!("bas-readme-{}.c", std::process::id()));
    std::fs::write(&src, example).unwrap();
    let out = src.with_extension("o");
    let o = Command::new(&cc)
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c"])
        .arg("-I")
        .arg(dir().join("include"))
        .arg(&src)
        .arg("-o")
        .arg(&out)
        .output()
        .unwrap();
    let _ = (std::fs::remove_file(&src), std::fs::remove_file(&out));
    assert!(
        o.status.success(),
        "the README example does not compile:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
}
