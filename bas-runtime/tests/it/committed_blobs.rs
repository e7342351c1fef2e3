//! Every committed blob (the firmware parity set and the example) loads and re-serialises byte for byte: the wire format is the layout's contract, whatever the
//! crate's internals (`Bounded` gave way to heapless's own serde impls).

// The writer needs `alloc` (`cargo test --workspace` turns it on through the trainer).
#![cfg(feature = "alloc")]
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;

use bas_runtime::Policy;

fn blobs(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "bas"))
        .collect();
    out.sort();
    out
}

#[test]
fn committed_blobs_reserialise_byte_for_byte() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut checked = 0;
    for dir in ["../firmware/blobs", "tests/data"] {
        for path in blobs(&root.join(dir)) {
            let bytes = std::fs::read(&path).unwrap();
            let policy =
                Policy::new_checked(&bytes).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let again = policy.to_spec().to_blob().unwrap();
            assert!(
                again == bytes,
                "{} re-serialises differently",
                path.display()
            );
            checked += 1;
        }
    }
    assert!(checked >= 30, "only {checked} blobs checked");
}
