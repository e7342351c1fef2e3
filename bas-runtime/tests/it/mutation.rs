//! Mutation test: valid blobs of every controller and basis kind, mutated many thousands
//! of times (bit flips, byte overwrites, truncations, splices, insertions, deletions,
//! structure-aware extremes of varints, lengths, floats and raw indices), mostly with the
//! CRC fixed up afterwards so that the mutation reaches the deeper validation.
//!
//! For every mutant: `Policy::new_checked` returns `Ok` or a typed `LoadError`, never panics
//! and does bounded work; where it loads, `decide` with random states and budgets returns
//! decisions that keep the contract ([`testkit::Oracle`]: an action inside every range or
//! a typed error, the budget kept, ...), several times in a row (AAM keeps state).
//! Figures are printed; see them with
//! `cargo test -p bas-runtime --features testkit --test it mutation:: -- --nocapture`.
//!
//! The seeds ([`testkit::seeds`]) are written with the public `PolicySpec` writer, so
//! this test needs the crate's `testkit` feature (the workspace test run has it through
//! the `tests` crate).
//!
//! `BAS_WRITE_CORPUS=dir` additionally writes the seed blobs as the fuzz corpus
//! (`fuzz/corpus/load_and_decide/`): 16 control bytes (see `fuzz/fuzz_targets/`) then
//! the blob. `BAS_MUTATIONS=n` changes the number of mutations (default 200,000).
#![cfg(feature = "testkit")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

use bas_runtime::blob::crc32;
use bas_runtime::testkit::seeds::seed_blobs;
use bas_runtime::testkit::{linear, Oracle, Rng};
use bas_runtime::*;

// ---------------------------------------------------------------------------------------
// A walker over the postcard layout of a blob body, recording where each field lies, so
// that mutations can target lengths, tags and numbers instead of random bytes only.
// It mirrors `blob::Body`; if the format changes, `walker_understands_every_seed` fails
// and this walker must follow.

#[derive(Clone, Copy, Debug, PartialEq)]
enum Field {
    /// A postcard varint (a length, an enum tag or an integer), `len` bytes.
    Varint { off: usize, len: usize },
    /// A raw byte (u8 or bool).
    Byte(usize),
    /// A little-endian f32.
    F32(usize),
    /// A little-endian u32 inside a raw array (tree roots, right children).
    U32(usize),
    /// A little-endian u16 inside a raw array (tree split features).
    U16(usize),
    /// A length-prefixed byte string: its varint at `off` (`len` bytes), then `n` bytes.
    Bytes { off: usize, len: usize, n: usize },
}

struct Walker<'a> {
    b: &'a [u8],
    pos: usize,
    fields: Vec<Field>,
}

impl Walker<'_> {
    fn varint(&mut self) -> Option<u64> {
        let start = self.pos;
        let mut v = 0u64;
        for shift in (0..70).step_by(7) {
            let byte = *self.b.get(self.pos)?;
            self.pos += 1;
            v |= u64::from(byte & 0x7f) << shift.min(63);
            if byte & 0x80 == 0 {
                self.fields.push(Field::Varint {
                    off: start,
                    len: self.pos - start,
                });
                return Some(v);
            }
        }
        None
    }
    fn byte(&mut self) -> Option<u8> {
        let v = *self.b.get(self.pos)?;
        self.fields.push(Field::Byte(self.pos));
        self.pos += 1;
        Some(v)
    }
    fn f32(&mut self) -> Option<()> {
        self.b.get(self.pos..self.pos + 4)?;
        self.fields.push(Field::F32(self.pos));
        self.pos += 4;
        Some(())
    }
    fn raw(&mut self, n: usize) -> Option<usize> {
        self.b.get(self.pos..self.pos.checked_add(n)?)?;
        let start = self.pos;
        self.pos += n;
        Some(start)
    }
    fn bytes(&mut self) -> Option<(usize, usize)> {
        let off = self.pos;
        let n = self.varint()? as usize;
        let start = self.raw(n)?;
        self.fields.push(Field::Bytes {
            off,
            len: start - off,
            n,
        });
        Some((start, n))
    }
    fn f32s(&mut self) -> Option<()> {
        let (start, n) = self.bytes()?;
        for k in 0..n / 4 {
            self.fields.push(Field::F32(start + 4 * k));
        }
        Some(())
    }
    fn body(&mut self) -> Option<()> {
        self.raw(4)?; // magic
        self.varint()?; // version
        self.bytes()?; // domain
        self.byte()?; // state_dim
        self.f32()?; // discount
        self.varint()?; // kernel
        let n = self.varint()?;
        for _ in 0..n {
            self.f32()?;
            self.f32()?;
            self.byte()?; // bits
            match self.varint()? {
                0 => {}
                1 => self.f32()?,
                2 => self.f32s()?,
                _ => return None,
            }
        }
        self.f32s()?; // normalise
        match self.varint()? {
            0 => {
                self.byte()?; // constant
                self.varint()?; // kernel
                self.f32()?; // sigma
                let c = self.varint()?;
                for _ in 0..c {
                    self.byte()?;
                }
                self.f32s()?; // levels
            }
            1 => {
                self.byte()?;
                let (start, n) = self.bytes()?;
                for k in 0..n {
                    self.fields.push(Field::Byte(start + k));
                }
            }
            2 => {
                self.byte()?;
                self.varint()?;
                let (start, n) = self.bytes()?;
                for k in 0..n / 4 {
                    self.fields.push(Field::U32(start + 4 * k));
                }
                let (start, n) = self.bytes()?;
                for k in 0..n / 12 {
                    let s = start + 12 * k;
                    self.fields.push(Field::U16(s));
                    self.fields.push(Field::U16(s + 2)); // reserved
                    self.fields.push(Field::F32(s + 4));
                    self.fields.push(Field::U32(s + 8));
                }
            }
            3 => {
                self.byte()?; // inputs
                self.varint()?; // trees per block
                let index = self.byte()? as usize;
                let leaf = match self.varint()? {
                    0 => 4,
                    1 => {
                        self.f32()?; // offset
                        self.f32()?; // scale
                        2
                    }
                    _ => return None,
                };
                self.f32s()?; // grid
                let (start, n) = self.bytes()?; // roots
                for k in 0..n / 4 {
                    self.fields.push(Field::U32(start + 4 * k));
                }
                let (start, n) = self.bytes()?; // splits: head, threshold, right
                let sb = 3 + index;
                for k in 0..n / sb {
                    let s = start + sb * k;
                    self.fields.push(Field::Byte(s));
                    self.fields.push(Field::U16(s + 1));
                    self.fields.push(if index == 4 {
                        Field::U32(s + 3)
                    } else {
                        Field::U16(s + 3)
                    });
                }
                let (start, n) = self.bytes()?; // leaves
                for k in 0..n / leaf {
                    self.fields.push(if leaf == 4 {
                        Field::F32(start + 4 * k)
                    } else {
                        Field::U16(start + 2 * k)
                    });
                }
            }
            _ => return None,
        }
        match self.varint()? {
            0 => {}
            1 => self.f32s()?,
            2 => {
                self.varint()?;
            }
            3 => {
                for _ in 0..4 {
                    self.f32()?;
                }
            }
            4 => {} // bas-sequential
            _ => return None,
        }
        self.f32s()?; // weights
        (self.pos == self.b.len()).then_some(())
    }
}

fn fields(body: &[u8]) -> Option<Vec<Field>> {
    let mut w = Walker {
        b: body,
        pos: 0,
        fields: Vec::new(),
    };
    w.body()?;
    Some(w.fields)
}

fn varint(mut v: u64) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let b = (v & 0x7f) as u8;
        v >>= 7;
        if v == 0 {
            out.push(b);
            return out;
        }
        out.push(b | 0x80);
    }
}

// ---------------------------------------------------------------------------------------
// Mutations.

const SPECIAL_F32: [f32; 16] = [
    f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::MAX,
    f32::MIN,
    0.0,
    -0.0,
    f32::MIN_POSITIVE,
    1.0e-45,
    -1.0e-45,
    1.0,
    -1.0,
    1.0e30,
    -1.0e30,
    0.5,
    16.000001,
];

fn special_u64(r: &mut Rng, near: usize) -> u64 {
    let near = near as u64;
    match r.index(12) {
        0 => 0,
        1 => 1,
        2 => 2,
        3 => 127,
        4 => 128,
        5 => u64::from(u16::MAX),
        6 => u64::from(u32::MAX),
        7 => u64::MAX,
        8 => near.saturating_sub(1),
        9 => near + 1,
        10 => near,
        _ => r.next() % 300,
    }
}

/// Applies one random mutation to a body (the blob without its CRC); returns its name.
fn mutate_once(r: &mut Rng, body: &mut Vec<u8>, other: &[u8]) -> &'static str {
    let len = body.len();
    match r.index(13) {
        0 => {
            let i = r.index(len * 8);
            body[i / 8] ^= 1 << (i % 8);
            "bit-flip"
        }
        1 => {
            let i = r.index(len);
            let x = r.byte();
            body[i] = r.pick(&[0x00, 0xff, x]);
            "byte-overwrite"
        }
        2 => {
            body.truncate(r.index(len));
            "truncate"
        }
        3 => {
            // Splice: a prefix of this blob and a suffix of another.
            let a = r.index(len + 1);
            let b = r.index(other.len() + 1);
            body.truncate(a);
            body.extend_from_slice(&other[b..]);
            "splice"
        }
        4 => {
            let i = r.index(len + 1);
            let n = 1 + r.index(8);
            let ins: Vec<u8> = (0..n).map(|_| r.byte()).collect();
            body.splice(i..i, ins);
            "insert"
        }
        5 => {
            let i = r.index(len);
            let n = (1 + r.index(8)).min(len - i);
            body.drain(i..i + n);
            "delete"
        }
        _ => {
            // Structure-aware: a field of the (possibly already mutated) body.
            let Some(fs) = fields(body) else {
                let i = r.index(len);
                body[i] = r.byte();
                return "byte-random";
            };
            let f = fs[r.index(fs.len())];
            match f {
                Field::Varint { off, len: l } => {
                    let remaining = body.len() - off - l;
                    let v = varint(special_u64(r, remaining));
                    body.splice(off..off + l, v);
                    "varint-extreme"
                }
                Field::Bytes { off, len: l, n } => {
                    // Resize a byte string consistently (length prefix and contents), so
                    // the blob still decodes and a count check must catch it.
                    let new_n = match r.index(8) {
                        0 => 0,
                        1 => n.saturating_sub(4),
                        2 => n + 4,
                        3 => n.saturating_sub(1),
                        4 => n + 1,
                        5 => 33,
                        6 => 2 * n,
                        _ => n + 12,
                    };
                    let start = off + l;
                    let mut content: Vec<u8> = body[start..start + n].to_vec();
                    if new_n <= n {
                        content.truncate(new_n);
                    } else {
                        let fill: Vec<u8> = (0..new_n - n)
                            .map(|k| content.get(k % n.max(1)).copied().unwrap_or(b'x'))
                            .collect();
                        content.extend(fill);
                    }
                    let mut repl = varint(new_n as u64);
                    repl.extend(content);
                    body.splice(off..start + n, repl);
                    "resize-bytes"
                }
                Field::Byte(off) => {
                    let x = r.byte();
                    body[off] = r.pick(&[
                        0, 1, 2, 4, 5, 12, 13, 16, 17, 24, 25, 0x30, 0x40, 127, 128, 0xc1, 255, x,
                    ]);
                    "u8-extreme"
                }
                Field::F32(off) => {
                    let v = if r.chance(80) {
                        r.pick(&SPECIAL_F32)
                    } else {
                        f32::from_bits(r.next() as u32)
                    };
                    body[off..off + 4].copy_from_slice(&v.to_le_bytes());
                    "f32-extreme"
                }
                Field::U32(off) => {
                    let old = u32::from_le_bytes(body[off..off + 4].try_into().unwrap());
                    let x = r.next() as u32 % 64;
                    let v = r.pick(&[
                        0,
                        1,
                        old.wrapping_sub(1),
                        old.wrapping_add(1),
                        old.wrapping_add(2),
                        u32::MAX,
                        x,
                    ]);
                    body[off..off + 4].copy_from_slice(&v.to_le_bytes());
                    "u32-index"
                }
                Field::U16(off) => {
                    let x = r.next() as u16;
                    let v = r.pick(&[0u16, 1, 2, 3, 16, 0xfffe, 0xffff, x]);
                    body[off..off + 2].copy_from_slice(&v.to_le_bytes());
                    "u16-feature"
                }
            }
        }
    }
}

fn with_crc(body: &[u8]) -> Vec<u8> {
    let mut b = body.to_vec();
    b.extend_from_slice(&crc32(body).to_le_bytes());
    b
}

fn crc_ok(blob: &[u8]) -> bool {
    blob.len() >= 4 && {
        let (c, t) = blob.split_at(blob.len() - 4);
        crc32(c).to_le_bytes() == t
    }
}

// ---------------------------------------------------------------------------------------
// Checking a mutant.

/// Loads `blob` and, if it loads, drives `decide` with random states and budgets,
/// checking every decision. Returns the load result.
fn exercise(blob: &[u8], r: &mut Rng) -> Result<(), LoadError> {
    let policy = Policy::new_checked(blob)?;
    check_policy(policy, r);
    Ok(())
}

/// Drives [`Oracle`] with random states (wrong lengths, NaN, extremes) and budgets, six
/// calls, with a reset halfway half the time (AAM keeps state).
fn check_policy(policy: Policy<'_>, r: &mut Rng) {
    let sd = policy.state_dim();
    let mut oracle = Oracle::new(policy);
    for call in 0..6 {
        if call == 3 && r.chance(50) {
            oracle.controller().reset();
        }
        let state: Vec<f32> = match r.index(10) {
            0 => (0..sd + 1 + r.index(3)).map(|_| 0.0).collect(),
            1 if sd > 0 => (0..sd - 1).map(|_| 0.0).collect(),
            2 => {
                let mut s: Vec<f32> = (0..sd).map(|_| 0.1).collect();
                s[r.index(sd)] = r.pick(&[f32::NAN, f32::INFINITY, f32::NEG_INFINITY]);
                s
            }
            3 | 4 => (0..sd)
                .map(|_| r.pick(&SPECIAL_F32))
                .map(|v| if v.is_finite() { v } else { 1.0e38 })
                .collect(),
            _ => (0..sd)
                .map(|_| (r.next() % 4001) as f32 / 1000.0 - 2.0)
                .collect(),
        };
        let budget = match r.index(6) {
            0 => 0,
            1 => r.index(500) as u32,
            2 => oracle.controller().budget_for(r.index(30) as u32),
            3 => r.next() as u32,
            _ => UNLIMITED,
        };
        oracle.decide(&state, budget);
    }
}

// ---------------------------------------------------------------------------------------
// Panic capture: which mutation panicked, with what message, at which line.

/// Installs (once) a panic hook that, on threads inside [`capturing`], records the
/// message and location instead of printing; other threads get the default hook.
fn install_quiet_hook() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !CAPTURE.with(|c| c.get()) {
                return default(info);
            }
            let msg = info
                .payload()
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| info.payload().downcast_ref::<String>().cloned())
                .unwrap_or_default();
            let loc = info
                .location()
                .map(|l| format!("{}:{}", l.file(), l.line()))
                .unwrap_or_default();
            LAST_PANIC.with(|p| *p.borrow_mut() = format!("{msg} at {loc}"));
        }));
    });
}

/// Runs `f`, catching a panic and returning its message and location.
fn capturing<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    install_quiet_hook();
    CAPTURE.with(|c| c.set(true));
    let r = catch_unwind(AssertUnwindSafe(f));
    CAPTURE.with(|c| c.set(false));
    r.map_err(|_| LAST_PANIC.with(|p| p.borrow().clone()))
}

thread_local! {
    static LAST_PANIC: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
    static CAPTURE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

// ---------------------------------------------------------------------------------------
// The tests.

#[test]
fn walker_understands_every_seed() {
    for (name, blob) in seed_blobs() {
        let body = &blob[..blob.len() - 4];
        assert!(fields(body).is_some(), "walker does not parse seed {name}");
    }
}

#[test]
fn seeds_decide_within_range() {
    let mut r = Rng(1);
    for (name, blob) in seed_blobs() {
        let p = Policy::new_checked(&blob).unwrap();
        assert_eq!(p.domain(), name);
        for _ in 0..20 {
            check_policy(p.clone(), &mut r);
        }
    }
}

#[test]
fn write_fuzz_corpus() {
    let Some(dir) = std::env::var_os("BAS_WRITE_CORPUS") else {
        return;
    };
    let dir = std::path::PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (name, blob) in seed_blobs() {
        // Control bytes: [0] bit 0 = fix the CRC up before loading; the rest seed the
        // states and budgets (see fuzz/fuzz_targets/load_and_decide.rs).
        for (suffix, c0) in [("", 0u8), (".crcfix", 1u8)] {
            let mut input = vec![c0, 0x5a, 0x13, 0x37, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
            input.extend_from_slice(&blob);
            std::fs::write(dir.join(format!("{name}{suffix}.bas")), input).unwrap();
        }
    }
}

/// An RBF grid whose centre count saturates to `usize::MAX` passes the feature limit once
/// the constant feature is added (`usize::MAX + 1` overflows: a panic with overflow
/// checks, a wrap to 0 without them, and then the wrapping product of `centres()` makes
/// the policy load with 1 feature). Must be a typed error (`RbfGrid`). 16 inputs of 16
/// levels is 2^64 centres (the 64-bit host); 8 inputs of 16 levels is 2^32, the same bug
/// on the 32-bit target.
#[test]
fn rbf_centre_count_overflow_is_rejected() {
    for (state_dim, n_actions, inputs) in [(12u8, 4usize, 16usize), (7, 1, 8)] {
        let spec = PolicySpec {
            domain: "overflow".into(),
            state_dim,
            discount: 0.9,
            kernel: MathKernel::Exact,
            actions: (0..n_actions).map(|_| linear(-1.0, 1.0, 2)).collect(),
            normalise: vec![(0.0, 1.0); inputs],
            basis: BasisSpec::Rbf {
                constant: true,
                kernel: RbfKernel::Gaussian,
                sigma: 1.0,
                levels: (0..inputs)
                    .map(|_| (0..16).map(|k| k as f32).collect())
                    .collect(),
            },
            controller: ControllerSpec::Bas,
            // What the wrapped arithmetic would expect: one feature per block.
            weights: vec![0.5; 1 << n_actions],
        };
        match capturing(|| spec.to_blob()) {
            Ok(r) => assert_eq!(
                r.err(),
                Some(LoadError::RbfGrid),
                "{inputs} x 16 levels accepted"
            ),
            Err(msg) => panic!("writer/loader panicked on {inputs} x 16 RBF levels: {msg}"),
        }
    }
}

#[test]
fn mutated_blobs_never_panic_and_decide_in_range() {
    let seeds = seed_blobs();
    let bodies: Vec<Vec<u8>> = seeds
        .iter()
        .map(|(_, b)| b[..b.len() - 4].to_vec())
        .collect();
    let total: usize = std::env::var("BAS_MUTATIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200_000);
    let mut r = Rng(0x0BA5_2024);
    let mut per_mutation: BTreeMap<&'static str, usize> = BTreeMap::new();
    let mut errors: BTreeMap<String, usize> = BTreeMap::new();
    let mut deep_errors: BTreeMap<String, usize> = BTreeMap::new();
    let (mut past_crc, mut loaded, mut crc_fixed) = (0usize, 0usize, 0usize);
    let mut panics: Vec<String> = Vec::new();
    let mut slowest = (Duration::ZERO, String::new());
    let start = Instant::now();
    for i in 0..total {
        let k = i % bodies.len();
        let other = &bodies[r.index(bodies.len())];
        let mut body = bodies[k].clone();
        let mut names = Vec::new();
        for _ in 0..1 + usize::from(r.chance(30)) + usize::from(r.chance(10)) {
            if body.is_empty() {
                break;
            }
            names.push(mutate_once(&mut r, &mut body, other));
        }
        let blob = if r.chance(90) {
            crc_fixed += 1;
            with_crc(&body)
        } else if r.chance(50) {
            // Keep the seed's original CRC.
            let orig = &seeds[k].1;
            let mut b = body.clone();
            b.extend_from_slice(&orig[orig.len() - 4..]);
            b
        } else {
            // Raw mutation of the whole blob, trailer included.
            let mut b = seeds[k].1.clone();
            let j = r.index(b.len());
            b[j] ^= 1 << r.index(8);
            names = vec!["raw-bit-flip"];
            b
        };
        for n in &names {
            *per_mutation.entry(n).or_default() += 1;
        }
        let passes_crc = crc_ok(&blob);
        past_crc += usize::from(passes_crc);
        let mut dr = Rng(r.next());
        let t0 = Instant::now();
        let res = capturing(|| exercise(&blob, &mut dr));
        let took = t0.elapsed();
        if took > slowest.0 {
            slowest = (took, format!("{} {:?}", seeds[k].0, names));
        }
        match res {
            Ok(Ok(())) => loaded += 1,
            Ok(Err(e)) => {
                *errors.entry(format!("{e:?}")).or_default() += 1;
                if passes_crc {
                    *deep_errors.entry(format!("{e:?}")).or_default() += 1;
                }
            }
            Err(msg) => {
                if panics.len() < 20 {
                    panics.push(format!(
                        "mutation #{i} of seed {} ({names:?}) panicked: {msg}\n  blob hex: {}",
                        seeds[k].0,
                        hex(&blob)
                    ));
                }
            }
        }
    }
    let elapsed = start.elapsed();
    println!(
        "mutation test: {total} mutants of {} seed blobs in {elapsed:.2?}",
        seeds.len()
    );
    println!(
        "  CRC fixed up: {crc_fixed}; past the checksum: {past_crc}; loaded: {loaded}; panics: {}",
        panics.len()
    );
    println!("  mutations applied: {per_mutation:?}");
    println!("  errors (all): {errors:?}");
    println!("  errors past the checksum: {deep_errors:?}");
    let load_variants = [
        "BadMagic",
        "UnsupportedVersion",
        "Truncated",
        "Checksum",
        "Malformed",
        "TrailingBytes",
        "DomainName",
        "StateDim",
        "Discount",
        "ActionCount",
        "ActionRange",
        "Bits",
        "Skew",
        "Normalisation",
        "BasisShape",
        "RbfGrid",
        "Monomial",
        "TreeIndex",
        "Controller",
        "WeightCount",
        "NonFinite",
        "Capacity",
    ];
    let missing: Vec<&str> = load_variants
        .iter()
        .copied()
        .filter(|v| !errors.contains_key(*v))
        .collect();
    println!("  load errors never produced: {missing:?}");
    println!("  slowest mutant: {:.2?} ({})", slowest.0, slowest.1);
    assert!(
        panics.is_empty(),
        "{} panics:\n{}",
        panics.len(),
        panics.join("\n")
    );
    assert!(
        slowest.0 < Duration::from_secs(2),
        "a mutant took {:.2?}: {}",
        slowest.0,
        slowest.1
    );
    assert!(
        past_crc * 2 > total,
        "too few mutants got past the checksum: {past_crc}"
    );
    assert!(loaded > 0, "no mutant loaded: decide was never exercised");
    assert!(
        deep_errors.len() >= 12,
        "CRC-fixed mutations produced only {} error variants ({deep_errors:?}): is validation bypassed?",
        deep_errors.len()
    );
    assert!(
        errors.contains_key("Checksum"),
        "unfixed CRCs must be caught"
    );
}
