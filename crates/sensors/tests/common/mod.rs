//! Helpers shared by the decoder tests: where the captures live (see `syncscan-testdata`).
#![allow(dead_code)]

use std::path::PathBuf;

/// The directory of the larger real data set: `SYNCSCAN_TEST_DATA` when set, else `../shared/data`
/// next to the repository clone (or next to the folder holding it, for a git worktree at
/// `wt/<name>`). Prefer [`data`] / [`data_path`], which look in the repository's `tests/data` first.
pub fn data_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os(syncscan_testdata::ENV).filter(|d| !d.is_empty()) {
        return PathBuf::from(dir);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let here = root.join("../../../shared/data");
    let worktree = root.join("../../../../shared/data");
    if !here.exists() && worktree.exists() {
        worktree
    } else {
        here
    }
}

/// Where a file of the data set is: the repository's `tests/data/<rel>`, else
/// `SYNCSCAN_TEST_DATA/<rel>` (else the old `../shared/data` guess, for the tests not yet guarded).
pub fn data_path(rel: &str) -> String {
    syncscan_testdata::locate(rel)
        .unwrap_or_else(|_| data_dir().join(rel))
        .display()
        .to_string()
}

/// Reads a file of the data set (see [`data_path`]). A test on a file that is not in the
/// repository's `tests/data` starts with [`need`].
pub fn data(rel: &str) -> Vec<u8> {
    let p = data_path(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("reading {p}: {e}"))
}

/// True if every file is found (see [`data_path`]); otherwise announces the skip with the first
/// missing file (`skipped: <reason>`) and gives false: `if !common::need(&[...]) { return; }`.
pub fn need(rels: &[&str]) -> bool {
    for rel in rels {
        if let Err(reason) = syncscan_testdata::locate(rel) {
            syncscan_testdata::skip(&reason);
            return false;
        }
    }
    true
}

/// Reads a file under this crate's `testdata/`.
pub fn testdata(rel: &str) -> Vec<u8> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("testdata").join(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

/// Asserts `a` and `b` agree to `tol` (relative to max(1, |b|)).
pub fn close(what: &str, a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol * b.abs().max(1.0), "{what}: got {a}, expected {b}");
}
