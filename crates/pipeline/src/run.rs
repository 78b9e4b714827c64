//! Running a pipeline: its components (the bridge, replays and remote channels as sources; the
//! recorder; the applications), the supervisor over them, and the summary and report at the
//! end. `syncscan run` and `syncscan demo` are this plus argument parsing and a progress bar.
//!
//! Files of a run, all in the output directory: `pipeline.toml` (what ran), `status.json` (the
//! supervisor's status), `stats/<component>.json` (each component's statistics), `logs/*.log`
//! (each component's stderr), the recording, the model, the report and `summary.json`.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

pub use crate::components::{lossless_readers, SOURCE_RESTARTS};
use crate::config::{NodeKind, Pattern, Pipeline};
pub use crate::files::{export_rosbag2, model_path, RunFiles, ROSBAG2_DIR};
use crate::summary::{self, Summary};
use crate::supervisor::{ComponentSpec, NotReady, ReadyCheck, RunOutcome, Status, Supervisor, SupervisorOptions};
use syncscan_core::time::{monotonic_ns, Clock};

/// How to run a pipeline.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory (created).
    pub out_dir: PathBuf,
    /// Components as threads of this process instead of child processes (remote channels and
    /// replays stay processes).
    pub in_process: bool,
    /// The `syncscan` executable the child processes run.
    pub exe: PathBuf,
    /// Topic prefix of this run (unique per run).
    pub prefix: String,
    /// Seconds between creating the clock and global time 0 (components attach meanwhile).
    pub lead: Duration,
}

impl RunOptions {
    /// Options for a run of `pipeline` into `out_dir` with its topic prefix (default the
    /// pipeline's name, the same in every run; see [`crate::instance`]) and this executable.
    pub fn new(pipeline: &Pipeline, out_dir: &Path) -> std::io::Result<RunOptions> {
        Ok(RunOptions {
            out_dir: out_dir.to_owned(),
            in_process: false,
            exe: std::env::current_exe()?,
            prefix: pipeline.prefix.clone().unwrap_or_else(|| pipeline.name.clone()),
            lead: Duration::from_millis(1500),
        })
    }

    /// Gives the run an instance name: topics `<prefix>-<instance>.<stream>`, so that it can
    /// run beside another run of the same pipeline.
    pub fn with_instance(mut self, instance: &str) -> Result<RunOptions, crate::instance::InstanceError> {
        self.prefix = crate::instance::prefix(&self.prefix, Some(instance))?;
        Ok(self)
    }
}

/// Why a run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RunError {
    /// The output directory could not be prepared.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The supervisor failed.
    #[error(transparent)]
    Supervise(#[from] crate::supervisor::SuperviseError),
    /// The summary or report could not be made.
    #[error("summary: {0}")]
    Summary(#[from] summary::SummaryError),
    /// `trust_uids` holds more uids than a reader takes.
    #[error("buffers.trust_uids: {0}")]
    Trust(#[from] syncscan_shm::TooManyTrustedUids),
    /// Another run uses the topic prefix.
    #[error(transparent)]
    Instance(#[from] crate::instance::InstanceError),
}

/// The components of a run of `p`: the bridge, the replays, the remote channels, the recorder
/// and the applications (the supervisor starts them by stage).
pub fn components(p: &Pipeline, o: &RunOptions, clock: Clock, pipeline_file: &Path) -> Vec<ComponentSpec> {
    crate::components::all(&crate::components::Plan {
        p,
        prefix: &o.prefix,
        exe: &o.exe,
        in_process: o.in_process,
        lead: o.lead,
        files: RunFiles { dir: o.out_dir.clone() },
        clock,
        pipeline_file,
    })
}

/// Removes the Multi-Buffers that a dead run (a supervisor killed with `kill -9`: its children
/// die with it, its segments stay) or any other dead process of this uid left: those whose
/// writer and readers are all dead (`syncscan clean`, without removing unreadable segments,
/// which may be a writer's that is still initializing). Logs each one; returns their topics.
pub fn remove_stale_segments() -> Vec<String> {
    let outcomes = match syncscan_shm::admin::clean_with(syncscan_shm::admin::CleanOptions { unreadable: false }) {
        Ok(o) => o,
        Err(e) => {
            tracing::warn!(error = %e, "could not look for stale Multi-Buffers in /dev/shm");
            return Vec::new();
        }
    };
    let removed: Vec<String> = outcomes
        .into_iter()
        .filter(|(_, o)| matches!(o, syncscan_shm::admin::CleanOutcome::Removed))
        .map(|(t, _)| t)
        .collect();
    if !removed.is_empty() {
        tracing::warn!(
            count = removed.len(),
            topics = ?removed,
            "removed stale Multi-Buffers whose writer and readers are all dead (a run or process that was killed)"
        );
    }
    removed
}

/// Removes every Multi-Buffer of this run (`<prefix>.*`); returns how many.
pub fn remove_segments(prefix: &str) -> usize {
    let Ok(topics) = syncscan_shm::admin::list_topics() else {
        return 0;
    };
    let mine = format!("{prefix}.");
    let euid = syncscan_shm::effective_uid();
    topics
        .iter()
        .filter(|t| t.starts_with(&mine))
        // Only this uid's: a name of the run's prefix that another user made is not ours.
        .filter(|t| syncscan_shm::admin::owner_of(t).is_some_and(|(uid, _)| uid == euid))
        .filter(|t| syncscan_shm::admin::remove(t).is_ok())
        .count()
}

/// Runs `p` with `o` until its length or `stop`; `tick` gets the global time (s) and the
/// supervisor status about every 50 ms. Writes the summary and the report and removes the
/// run's Multi-Buffers.
pub fn run(
    p: &Pipeline,
    o: &RunOptions,
    stop: &AtomicBool,
    mut tick: impl FnMut(f64, &Status),
) -> Result<(Summary, RunOutcome), RunError> {
    // One run per prefix on this machine, held until the run returns.
    let _claim = crate::instance::claim(&p.name, &o.prefix)?;
    let files = RunFiles { dir: o.out_dir.clone() };
    for d in [files.dir.clone(), files.dir.join("stats"), files.dir.join("logs")] {
        std::fs::create_dir_all(&d).map_err(|source| RunError::Io {
            path: d.clone(),
            source,
        })?;
    }
    // Stale files of an earlier run in the same directory would be mistaken for this one's.
    for name in std::fs::read_dir(files.dir.join("stats"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let _ = std::fs::remove_file(name.path());
    }
    let mut outputs = vec![files.status(), files.dir.join("summary.json")];
    outputs.extend(p.record.as_ref().map(|r| files.dir.join(&r.out)));
    outputs.extend(p.report.as_ref().map(|r| files.dir.join(r)));
    outputs.extend(p.apps.iter().filter(|a| a.node == NodeKind::Surface).flat_map(|a| {
        let model = model_path(p, &files, &a.name);
        // An earlier run's model checkpoint would be restored by this run's node.
        [syncscan_apps::surface::checkpoint::path_for(&model), model]
    }));
    for f in outputs {
        let _ = std::fs::remove_file(f);
    }
    // Every part of an earlier run's split recording too (a restarted recorder continues into
    // the next free part).
    if let Some(r) = &p.record {
        let _ = syncscan_record::split::remove_parts(&files.dir.join(&r.out));
    }
    // An earlier run's bag would be mistaken for this one's if this run's export fails.
    let bag = files.dir.join(ROSBAG2_DIR);
    if bag.join("metadata.yaml").is_file() {
        let _ = std::fs::remove_dir_all(&bag);
    }
    // What ran, for the record; the bridge process reads the original file when there is one
    // (relative paths in it stay valid) and this copy otherwise (the built-in pipeline).
    let copy = files.pipeline();
    let text = if p.file.is_file() {
        std::fs::read_to_string(&p.file).map_err(|source| RunError::Io {
            path: p.file.clone(),
            source,
        })?
    } else {
        crate::config::builtin_text(&p.file).to_string()
    };
    std::fs::write(&copy, text).map_err(|source| RunError::Io {
        path: copy.clone(),
        source,
    })?;
    let pipeline_file = if p.file.is_file() { p.file.clone() } else { copy };
    // Readers of this process (in-process components, the readiness check) trust the same
    // owners as the components.
    syncscan_shm::set_process_trust(syncscan_shm::TrustUids::new(&p.trust_uids)?);
    remove_stale_segments();
    let clock = Clock::real_time(monotonic_ns() + o.lead.as_nanos() as i64);
    // Global time 0 on the wall clock, for the recorder and the summary.
    let (wall, from) = crate::wallclock::for_run(p, clock);
    if let Some(f) = from {
        tracing::info!(recording = %f.display(), offset_ns = wall, "every sensor is replayed: the recording's wall-clock offset is the run's");
    }
    if let Err(e) = crate::wallclock::write(&files.dir, wall) {
        tracing::warn!(error = %e, "cannot keep the wall-clock offset of global time 0");
    }
    let comps = components(p, o, clock, &pipeline_file);
    let sensor_topics: Vec<String> = p.sensors.iter().map(|s| format!("{}.{}", o.prefix, s.name)).collect();
    let ready: ReadyCheck = Arc::new(move || {
        for t in &sensor_topics {
            syncscan_shm::wait_for_segment(t, Duration::from_secs(30)).map_err(|source| NotReady {
                topic: t.clone(),
                source,
            })?;
        }
        Ok(())
    });
    let sup = Supervisor::new(
        comps,
        SupervisorOptions {
            status_file: Some(files.status()),
            prefix: o.prefix.clone(),
            backoff: Duration::from_millis(200),
            grace: Duration::from_secs(15),
            sources_ready: Some(ready),
        },
    );
    let seconds = p.seconds;
    let result = sup.run(stop, |st| tick((clock.now().0 as f64 * 1e-9).clamp(0.0, seconds), st));
    let removed = remove_segments(&o.prefix);
    tracing::info!(prefix = o.prefix, removed, "removed the run's Multi-Buffers");
    let outcome = result?;
    let summary = summary::build(p, &files, &outcome)?;
    Ok((summary, outcome))
}

/// Why an input argument `STREAM[:PATTERN]` is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum InputError {
    /// The pattern is not one of `latest`, `fifo`, `sync`.
    #[error(transparent)]
    Pattern(#[from] syncscan_shm::UnknownPattern),
    /// The stream name is empty.
    #[error("empty stream name")]
    EmptyName,
}

/// The patterns of an input list as `name:pattern` arguments (for `syncscan node view`).
pub fn parse_input(s: &str) -> Result<(String, Pattern), InputError> {
    let (name, pat) = s.split_once(':').unwrap_or((s, "latest"));
    let pattern: Pattern = pat.parse()?;
    if name.is_empty() {
        return Err(InputError::EmptyName);
    }
    Ok((name.to_string(), pattern))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::supervisor::Launch;

    #[test]
    fn every_replay_waits_for_the_lossless_readers_of_every_replayed_stream() {
        let dir = std::env::temp_dir().join(format!("syncscan-run-wait-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("rec.mcap"), b"").unwrap();
        let file = dir.join("p.toml");
        let text = r#"
[pipeline]
name = "w"
[[sensors]]
name = "lsp"
replay = "rec.mcap"
kind = "range"
[[sensors]]
name = "tracker"
replay = "rec.mcap"
kind = "pose"
[[sensors]]
name = "rgb"
replay = "rec.mcap"
kind = "image"
[record]
out = "r.mcap"
topics = ["lsp", "rgb"]
[[apps]]
name = "surface"
node = "surface"
inputs = [ { topic = "lsp", pattern = "fifo" }, { topic = "tracker", pattern = "fifo" }, { topic = "rgb", pattern = "latest" } ]
"#;
        let p = Pipeline::parse(&file, text).unwrap();
        let o = RunOptions::new(&p, &dir).unwrap();
        let comps = components(&p, &o, Clock::real_time(0), &file);
        let pre = &o.prefix;
        // The surface app and the recorder read lsp; only the app reads tracker losslessly; rgb
        // is read by the recorder (the app reads it with the latest pattern).
        let want: Vec<String> = vec![
            format!("{pre}.lsp=2"),
            format!("{pre}.tracker=1"),
            format!("{pre}.rgb=1"),
        ];
        let mut replays = 0;
        for c in &comps {
            let Launch::Process { args, .. } = &c.launch else {
                continue;
            };
            if !c.name.starts_with("replay-") {
                continue;
            }
            replays += 1;
            let args: Vec<String> = args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
            let waits: Vec<String> = args
                .windows(2)
                .filter(|w| w[0] == "--wait-readers")
                .map(|w| w[1].clone())
                .collect();
            assert_eq!(waits, want, "{}: {args:?}", c.name);
        }
        assert_eq!(replays, 3);
        assert_eq!(lossless_readers(&p, "nope"), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
