//! The components of a run, by kind: the sources ([`sources`]: the bridge over the driver
//! sensors, one replay per replayed sensor), the remote channels ([`remote`]), the recorder
//! ([`recorder`]) and the applications ([`apps`]). Each kind turns its part of the pipeline into
//! [`ComponentSpec`]s for the supervisor: a child process of the `syncscan` executable or, for
//! `--in-process` runs, a thread.

mod apps;
mod recorder;
mod remote;
mod sources;

pub use sources::lossless_readers;

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

use crate::config::Pipeline;
use crate::files::RunFiles;
use crate::nodes::{GlobalClock, NodeCtx};
use crate::supervisor::{ComponentSpec, Launch};

/// Restarts of the bridge and of the recorder allowed within a minute (see
/// [`crate::supervisor::RESTART_WINDOW`]): they are what every stream depends on.
pub const SOURCE_RESTARTS: u32 = 10;

/// What every kind of component is made from: the pipeline and how this run runs it.
pub(crate) struct Plan<'a> {
    /// The pipeline.
    pub(crate) p: &'a Pipeline,
    /// Topic prefix of the run.
    pub(crate) prefix: &'a str,
    /// The `syncscan` executable the child processes run.
    pub(crate) exe: &'a Path,
    /// Components as threads of this process.
    pub(crate) in_process: bool,
    /// Time between creating the clock and global time 0.
    pub(crate) lead: Duration,
    /// The run's files.
    pub(crate) files: RunFiles,
    /// The run's clock.
    pub(crate) clock: GlobalClock,
    /// The pipeline file the bridge process reads.
    pub(crate) pipeline_file: &'a Path,
}

impl Plan<'_> {
    /// `--trust-uid` flags of the pipeline's `[buffers] trust_uids`: every component that opens
    /// readers trusts them.
    fn trust_args(&self) -> Vec<String> {
        self.p
            .trust_uids
            .iter()
            .flat_map(|u| ["--trust-uid".to_string(), u.to_string()])
            .collect()
    }

    /// The flags every `syncscan node` process of component `name` takes.
    fn common_args(&self, name: &str) -> Vec<String> {
        let mut a = vec![
            "--prefix".into(),
            self.prefix.to_string(),
            "--epoch-ns".into(),
            self.clock.epoch_ns.to_string(),
            "--stats".into(),
            self.files.stats(name).display().to_string(),
            // Named fifo readers `<component>/<stream>`: a restarted node resumes.
            "--component".into(),
            name.to_string(),
        ];
        a.extend(self.trust_args());
        a
    }

    /// The context of component `name` run as a thread (its stop flag is the supervisor's).
    fn node_ctx(&self, name: &str) -> NodeCtx {
        NodeCtx {
            prefix: self.prefix.to_string(),
            clock: self.clock,
            stop: Arc::new(AtomicBool::new(false)),
            stats: Some(self.files.stats(name)),
            wait: Duration::from_secs(20),
        }
    }

    /// A child process of the `syncscan` executable with `args`, its stdout to `stdout`.
    fn process(&self, args: Vec<String>, stdout: Option<PathBuf>) -> Launch {
        Launch::Process {
            program: self.exe.to_owned(),
            args: args.into_iter().map(OsString::from).collect(),
            stdout,
        }
    }
}

/// The components of the run `plan`: the bridge, the replays, the remote channels, the recorder
/// and the applications.
pub(crate) fn all(plan: &Plan<'_>) -> Vec<ComponentSpec> {
    let mut out = Vec::new();
    out.extend(sources::bridge(plan));
    out.extend(sources::replays(plan));
    out.extend(remote::channels(plan));
    out.extend(recorder::recorder(plan));
    out.extend(apps::apps(plan));
    out
}
