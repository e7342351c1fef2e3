//! Puts `memory.x` on the linker path and turns `blobs/manifest.txt` into Rust: every
//! blob is embedded with `include_bytes!`, every state as exact `f32` bits. Swapping a
//! blob or the states is replacing files; nothing in `src/` names them.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::{env, fs};

fn main() {
    let dir = PathBuf::from(env::var("CARGO_MANIFEST_DIR").unwrap());
    let out = PathBuf::from(env::var("OUT_DIR").unwrap());
    fs::copy(dir.join("memory.x"), out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");

    let blobs = dir.join("blobs");
    let manifest = blobs.join("manifest.txt");
    println!("cargo:rerun-if-changed={}", manifest.display());
    let text =
        fs::read_to_string(&manifest).unwrap_or_else(|e| panic!("{}: {e}", manifest.display()));
    let mut src = String::from("pub static ENTRIES: &[Entry] = &[\n");
    for (lineno, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        assert!(
            f.len() >= 3,
            "{}:{}: want `name blob-file states-file [origin]`",
            manifest.display(),
            lineno + 1
        );
        let (name, blob, states) = (f[0], blobs.join(f[1]), blobs.join(f[2]));
        println!("cargo:rerun-if-changed={}", blob.display());
        println!("cargo:rerun-if-changed={}", states.display());
        let (dim, values) = read_states(&states);
        let mut st = String::new();
        for v in &values {
            write!(st, "f32::from_bits(0x{:08x}),", v.to_bits()).unwrap();
        }
        writeln!(
            src,
            "    Entry {{ name: {name:?}, blob: include_bytes!({:?}), dim: {dim}, states: &[{st}] }},",
            blob.display().to_string()
        )
        .unwrap();
    }
    src.push_str("];\n");
    fs::write(out.join("blobs.rs"), src).unwrap();
}

/// One state per line, whitespace-separated decimals (Rust's parser rounds correctly, so
/// the host reading the same file gets the same bits).
fn read_states(path: &Path) -> (usize, Vec<f32>) {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut dim = 0;
    let mut values = Vec::new();
    for line in text.lines() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let row: Vec<f32> = line
            .split_whitespace()
            .map(|t| {
                t.parse()
                    .unwrap_or_else(|e| panic!("{}: {t}: {e}", path.display()))
            })
            .collect();
        if dim == 0 {
            dim = row.len();
        }
        assert_eq!(row.len(), dim, "{}: ragged states", path.display());
        values.extend(row);
    }
    assert!(dim > 0, "{}: no states", path.display());
    (dim, values)
}
