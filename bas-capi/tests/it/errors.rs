//! The status codes mirror the runtime's two error types, `LoadError` and `DecideError`:
//! one code per variant, named after it, with the runtime's own text, at a stable number;
//! and no variant of the runtime's source is missing.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::collections::BTreeSet;
use std::ffi::CStr;
use std::fmt::{Debug, Display};

use bas_capi::{
    bas_strerror, calibration_status, decide_status, load_status, BasStatus, CALIBRATION_ERRORS,
    DECIDE_ERRORS, LOAD_ERRORS,
};

fn text(code: i32) -> String {
    // SAFETY: bas_strerror returns a static NUL-terminated string for every code.
    unsafe { CStr::from_ptr(bas_strerror(code)) }
        .to_str()
        .unwrap()
        .to_string()
}

/// `BadMagic` -> `BAD_MAGIC`.
fn screaming(name: &str) -> String {
    let mut s = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            s.push('_');
        }
        s.push(c.to_ascii_uppercase());
    }
    s
}

fn check<E: Debug + Display>(
    e: &E,
    status: BasStatus,
    mapped: BasStatus,
    codes: &mut BTreeSet<i32>,
) {
    assert_eq!(mapped, status, "{e:?}");
    assert_eq!(
        format!("{status:?}"),
        format!("BAS_ERR_{}", screaming(&format!("{e:?}"))),
        "the code is named after the variant"
    );
    assert_eq!(
        text(status as i32),
        e.to_string(),
        "{e:?}: the runtime's text"
    );
    assert!(codes.insert(status as i32), "{e:?}: code used twice");
}

#[test]
fn every_runtime_error_has_its_own_code_and_text() {
    let mut codes = BTreeSet::new();
    for (e, status) in LOAD_ERRORS {
        check(&e, status, load_status(e), &mut codes);
    }
    for (e, status) in DECIDE_ERRORS {
        check(&e, status, decide_status(e), &mut codes);
    }
    for (e, status) in CALIBRATION_ERRORS {
        check(&e, status, calibration_status(e), &mut codes);
    }
    // Stable numbers: 1 to 24 as before the split into two types, 25 retired.
    let expected: Vec<i32> = (1..=24).chain([26, 27]).collect();
    assert_eq!(codes.iter().copied().collect::<Vec<_>>(), expected);
    assert_eq!(text(BasStatus::BAS_OK as i32), "ok");
    for s in [
        BasStatus::BAS_ERR_NULL_POINTER,
        BasStatus::BAS_ERR_MEMORY_TOO_SMALL,
        BasStatus::BAS_ERR_MISALIGNED,
        BasStatus::BAS_ERR_RUNTIME_OTHER,
    ] {
        let t = text(s as i32);
        assert!(!t.is_empty() && t != text(-1), "{s:?}");
        assert!(codes.insert(s as i32), "{s:?}");
    }
    assert_eq!(text(-1), "unknown BAS status code");
    assert_eq!(text(25), "unknown BAS status code");
}

/// The variants `enum_name` declares in the runtime's source, in order.
fn declared(enum_name: &str) -> Vec<String> {
    let src = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../bas-runtime/src/error.rs"
    ))
    .unwrap();
    let body = src
        .split(&format!("pub enum {enum_name} {{"))
        .nth(1)
        .and_then(|s| s.split("\n}").next())
        .expect("the enum in error.rs");
    body.lines()
        .map(str::trim)
        .filter(|l| !l.starts_with("//") && !l.starts_with('#') && !l.is_empty())
        .map(|l| l.trim_end_matches(',').to_string())
        .collect()
}

/// The variants declared in `bas-runtime/src/error.rs` are exactly the tables', so a new
/// runtime error cannot fall through to `BAS_ERR_RUNTIME_OTHER` unnoticed.
#[test]
fn the_tables_cover_the_runtime_source() {
    let load: Vec<String> = LOAD_ERRORS.iter().map(|(e, _)| format!("{e:?}")).collect();
    assert_eq!(
        declared("LoadError"),
        load,
        "LoadError and LOAD_ERRORS differ"
    );
    let decide: Vec<String> = DECIDE_ERRORS
        .iter()
        .map(|(e, _)| format!("{e:?}"))
        .collect();
    assert_eq!(
        declared("DecideError"),
        decide,
        "DecideError and DECIDE_ERRORS differ"
    );
    let calibration: Vec<String> = CALIBRATION_ERRORS
        .iter()
        .map(|(e, _)| format!("{e:?}"))
        .collect();
    assert_eq!(
        declared("CalibrationError"),
        calibration,
        "CalibrationError and CALIBRATION_ERRORS differ"
    );
}
