//! One run per topic prefix on a machine: topics are `<pipeline>.<stream>` by default (the same
//! in every run, so a saved Foxglove layout or Rerun blueprint keeps working), and a second
//! run of the same pipeline is refused with [`InstanceError::AlreadyRunning`] unless it is
//! given an instance name (`syncscan run --instance NAME`: topics `<pipeline>-<NAME>.<stream>`).
//!
//! The claim is a Unix socket bound in Linux's abstract namespace, `syncscan-run.<prefix>`:
//! binding is atomic, and the kernel releases the name when the process exits however it
//! exits (a supervisor killed with `kill -9` leaves no stale claim and no file).

use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixListener};

/// Why a run cannot take its prefix.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum InstanceError {
    /// Another live run uses the prefix.
    #[error(
        "pipeline {pipeline:?} is already running on this machine (topics {prefix}.*{holder}); \
         give this run an instance name: `syncscan run --instance NAME` (topics {prefix}-NAME.*)"
    )]
    AlreadyRunning {
        /// The pipeline's name.
        pipeline: String,
        /// The prefix in use.
        prefix: String,
        /// `, writer pid N` when a segment of the prefix names its writer, else empty.
        holder: String,
    },
    /// The instance name cannot be part of a topic.
    #[error("instance name {0:?}: use 1 to 64 of A-Z a-z 0-9 _ -")]
    BadName(String),
    /// The claim could not be made for another reason.
    #[error("cannot claim the topic prefix {prefix}: {source}")]
    Io {
        /// The prefix.
        prefix: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
}

/// The prefix of a run of `pipeline_prefix` (the pipeline's name or its `[pipeline] prefix`)
/// with an optional instance name.
pub fn prefix(pipeline_prefix: &str, instance: Option<&str>) -> Result<String, InstanceError> {
    match instance {
        None => Ok(pipeline_prefix.to_owned()),
        Some(i) => {
            let ok = !i.is_empty()
                && i.len() <= 64
                && i.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
            if !ok {
                return Err(InstanceError::BadName(i.to_owned()));
            }
            Ok(format!("{pipeline_prefix}-{i}"))
        }
    }
}

/// This process's claim on a prefix; released on drop (or when the process ends).
#[derive(Debug)]
pub struct Claim {
    _socket: UnixListener,
}

/// Claims `prefix` for a run of `pipeline`.
pub fn claim(pipeline: &str, prefix: &str) -> Result<Claim, InstanceError> {
    let name = format!("syncscan-run.{prefix}");
    let io = |source| InstanceError::Io {
        prefix: prefix.to_owned(),
        source,
    };
    let addr = SocketAddr::from_abstract_name(name.as_bytes()).map_err(io)?;
    match UnixListener::bind_addr(&addr) {
        Ok(s) => Ok(Claim { _socket: s }),
        Err(e) if e.kind() == std::io::ErrorKind::AddrInUse => Err(InstanceError::AlreadyRunning {
            pipeline: pipeline.to_owned(),
            prefix: prefix.to_owned(),
            holder: holder(prefix).map_or_else(String::new, |pid| format!(", writer pid {pid}")),
        }),
        Err(e) => Err(io(e)),
    }
}

/// The writer pid of a live segment of `prefix`, if one is found.
fn holder(prefix: &str) -> Option<u64> {
    let mine = format!("{prefix}.");
    syncscan_shm::admin::list_topics()
        .ok()?
        .into_iter()
        .filter(|t| t.starts_with(&mine))
        .find_map(|t| {
            let info = syncscan_shm::admin::inspect(&t).ok()?;
            (info.writer_pid != 0).then_some(info.writer_pid)
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_prefix_is_claimed_once_until_released() {
        let p = format!("test-claim-{}", std::process::id());
        let a = claim("demo", &p).unwrap();
        let err = claim("demo", &p).unwrap_err().to_string();
        assert!(err.contains("already running") && err.contains("--instance"), "{err}");
        let b = claim("demo", &prefix(&p, Some("two")).unwrap()).unwrap();
        drop(a);
        let _again = claim("demo", &p).unwrap();
        drop(b);
    }

    #[test]
    fn instance_names_are_checked() {
        assert_eq!(prefix("modeller", None).unwrap(), "modeller");
        assert_eq!(prefix("modeller", Some("lab-2")).unwrap(), "modeller-lab-2");
        for bad in ["", "a.b", "x/y", &"n".repeat(65)] {
            assert!(prefix("modeller", Some(bad)).is_err(), "{bad:?}");
        }
    }
}
