//! Where the tests find real sensor data, for a clone anywhere.
//!
//! Small samples live in the repository under `tests/data/<folder>/` (each folder has a
//! `SOURCES.md` with origin and licence). Larger or GPL data stay outside: a test reads them from
//! the directory named by `SYNCSCAN_TEST_DATA` (CI sets it to `../shared/data`) with the same
//! relative paths. A test whose file is in neither place announces `skipped: <reason>` on stderr
//! (and appends `<test>: <reason>` to the file `SYNCSCAN_SKIP_LOG` names, which `scripts/test.sh`
//! lists at its end) and returns, so it counts as passed without hiding that it did not run:
//!
//! ```no_run
//! let Some(pcap) = syncscan_testdata::path("lidar/OS-1-32-G_v2.1.1_1024x10.pcap") else { return };
//! ```
#![warn(missing_docs)]

use std::io::Write;
use std::path::{Path, PathBuf};

/// The environment variable naming the directory of the larger real data set.
pub const ENV: &str = "SYNCSCAN_TEST_DATA";

/// The environment variable naming a file where every skip is appended as `test: reason`.
pub const SKIP_LOG: &str = "SYNCSCAN_SKIP_LOG";

/// The repository's own samples: `tests/data` at the workspace root.
pub fn repo_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data")
}

/// Where `rel` (a path relative to the data set, e.g. `natnet/mocapframe_packet_v3.bin`) is
/// found, without announcing anything: the repository's `tests/data/<rel>`, else
/// `$SYNCSCAN_TEST_DATA/<rel>`; `Err` says why it is in neither.
pub fn locate(rel: &str) -> Result<PathBuf, String> {
    let here = repo_dir().join(rel);
    if here.exists() {
        return Ok(here);
    }
    match std::env::var_os(ENV) {
        Some(dir) if !dir.is_empty() => {
            let p = Path::new(&dir).join(rel);
            if p.exists() {
                Ok(p)
            } else {
                Err(format!("{} is missing", p.display()))
            }
        }
        _ => Err(format!("{ENV} is unset and tests/data has no {rel}")),
    }
}

/// Like [`locate`], but a missing file is announced as a skip (see [`skip`]) and gives `None`.
pub fn path(rel: &str) -> Option<PathBuf> {
    match locate(rel) {
        Ok(p) => Some(p),
        Err(reason) => {
            skip(&reason);
            None
        }
    }
}

/// The bytes of `rel` (see [`path`]); `None` after announcing the skip. A file that exists but
/// cannot be read panics with its path: that is a broken checkout, not missing data.
pub fn read(rel: &str) -> Option<Vec<u8>> {
    let p = path(rel)?;
    Some(std::fs::read(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display())))
}

/// Announces that the current test is skipped: `skipped: <reason>` on stderr, and
/// `<test>: <reason>` appended to `$SYNCSCAN_SKIP_LOG` when set. The test name is the current
/// thread's (libtest names each test's thread after the test).
pub fn skip(reason: &str) {
    let test = std::thread::current().name().unwrap_or("?").to_string();
    eprintln!("skipped: {reason}");
    if let Some(log) = std::env::var_os(SKIP_LOG) {
        // `cargo test` runs each test binary with its package's CARGO_PKG_NAME; the binary is
        // `<target>-<hash>`.
        let pkg = std::env::var("CARGO_PKG_NAME").unwrap_or_default();
        let bin = std::env::current_exe()
            .ok()
            .and_then(|p| p.file_stem().map(|s| s.to_string_lossy().into_owned()))
            .map(|s| s.rsplit_once('-').map_or(s.clone(), |(a, _)| a.to_string()))
            .unwrap_or_default();
        let line = format!("{pkg} {bin}::{test}: {reason}\n");
        if let Ok(mut f) = std::fs::OpenOptions::new().create(true).append(true).open(log) {
            let _ = f.write_all(line.as_bytes());
        }
    }
}

/// Removes a test's Multi-Buffer segments when dropped, on success and on panic alike: every
/// `/dev/shm/syncscan.<prefix>*` for the prefixes given (each unique to the test, e.g.
/// `test-<what>-<pid>`). Declare it before the readers and writers, so that it drops after them.
#[derive(Debug)]
pub struct SegmentGuard {
    prefixes: Vec<String>,
}

impl SegmentGuard {
    /// A guard for every segment whose topic starts with one of `prefixes`.
    pub fn new<I: IntoIterator<Item = S>, S: Into<String>>(prefixes: I) -> SegmentGuard {
        SegmentGuard {
            prefixes: prefixes.into_iter().map(Into::into).collect(),
        }
    }

    /// The topics (segment names without `syncscan.`) this guard would remove now.
    pub fn present(&self) -> Vec<String> {
        let Ok(dir) = std::fs::read_dir("/dev/shm") else {
            return Vec::new();
        };
        let mut out: Vec<String> = dir
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .filter_map(|n| n.strip_prefix("syncscan.").map(str::to_string))
            .filter(|t| self.prefixes.iter().any(|p| t.starts_with(p.as_str())))
            .collect();
        out.sort();
        out
    }
}

impl Drop for SegmentGuard {
    fn drop(&mut self) {
        for topic in self.present() {
            // A segment's name is its file under /dev/shm (what shm_unlink removes).
            let _ = std::fs::remove_file(Path::new("/dev/shm").join(format!("syncscan.{topic}")));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repository_samples_are_found_without_the_environment() {
        let p = locate("natnet/mocapframe_packet_v3.bin").unwrap();
        assert!(p.starts_with(repo_dir()), "{}", p.display());
    }

    #[test]
    fn a_missing_file_names_what_is_missing() {
        let e = locate("no/such/file.bin").unwrap_err();
        assert!(e.contains("no/such/file.bin") || e.contains("is missing"), "{e}");
    }

    #[test]
    fn the_guard_removes_its_segments_even_on_panic() {
        let prefix = format!("test-guard-{}", std::process::id());
        let file = Path::new("/dev/shm").join(format!("syncscan.{prefix}.a"));
        let other = Path::new("/dev/shm").join(format!("syncscan.other-{prefix}"));
        std::fs::write(&file, b"x").unwrap();
        std::fs::write(&other, b"x").unwrap();
        let p = prefix.clone();
        let r = std::panic::catch_unwind(move || {
            let g = SegmentGuard::new([p]);
            assert_eq!(g.present().len(), 1);
            panic!("a failing test");
        });
        assert!(r.is_err());
        assert!(!file.exists(), "removed on panic");
        assert!(other.exists(), "another prefix is left alone");
        std::fs::remove_file(other).unwrap();
    }
}
