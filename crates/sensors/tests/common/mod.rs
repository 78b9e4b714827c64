//! Helpers shared by the decoder tests: where the shared captures live.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/data` next to the repository clone (or next to the folder holding it, for a git
/// worktree at `wt/<name>`).
pub fn data_dir() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let here = root.join("../../../shared/data");
    let worktree = root.join("../../../../shared/data");
    if !here.exists() && worktree.exists() {
        worktree
    } else {
        here
    }
}

/// Reads a file of the shared data set.
pub fn data(rel: &str) -> Vec<u8> {
    let p = data_dir().join(rel);
    std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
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
