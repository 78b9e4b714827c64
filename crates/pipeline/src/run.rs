//! Running a pipeline: its components (the bridge, replays and remote channels as sources; the
//! recorder; the applications), the supervisor over them, and the summary and report at the
//! end. `syncscan run` and `syncscan demo` are this plus argument parsing and a progress bar.
//!
//! Files of a run, all in the output directory: `pipeline.toml` (what ran), `status.json` (the
//! supervisor's status), `stats/<component>.json` (each component's statistics), `logs/*.log`
//! (each component's stderr), the recording, the model, the report and `summary.json`.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::config::{NodeKind, Pattern, Pipeline, SensorKind, Source};
use crate::nodes::{self, GlobalClock, NodeCtx};
use crate::summary::{self, Summary};
use crate::supervisor::{ComponentSpec, Launch, RunOutcome, Stage, Status, Supervisor, SupervisorOptions, ThreadBody};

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
    /// Options for a run of `pipeline` into `out_dir` with its topic prefix (default a fresh
    /// `<name>-<pid>`) and this executable.
    pub fn new(pipeline: &Pipeline, out_dir: &Path) -> std::io::Result<RunOptions> {
        Ok(RunOptions {
            out_dir: out_dir.to_owned(),
            in_process: false,
            exe: std::env::current_exe()?,
            prefix: pipeline
                .prefix
                .clone()
                .unwrap_or_else(|| format!("{}-{}", pipeline.name, std::process::id())),
            lead: Duration::from_millis(1500),
        })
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
    Summary(String),
    /// `trust_uids` holds more uids than a reader takes.
    #[error("buffers.trust_uids: {0}")]
    Trust(#[from] syncscan_shm::TooManyTrustedUids),
}

/// Restarts of the bridge and of the recorder allowed within a minute (see
/// [`crate::supervisor::RESTART_WINDOW`]): they are what every stream depends on.
pub const SOURCE_RESTARTS: u32 = 10;

/// Paths of a run's files.
#[derive(Clone, Debug)]
pub struct RunFiles {
    /// The output directory.
    pub dir: PathBuf,
}

impl RunFiles {
    /// The stats file of component `name`.
    pub fn stats(&self, name: &str) -> PathBuf {
        self.dir.join("stats").join(format!("{name}.json"))
    }
    /// The log file of component `name`.
    pub fn log(&self, name: &str) -> PathBuf {
        self.dir.join("logs").join(format!("{name}.log"))
    }
    /// The supervisor's status file.
    pub fn status(&self) -> PathBuf {
        self.dir.join("status.json")
    }
    /// The pipeline file that ran.
    pub fn pipeline(&self) -> PathBuf {
        self.dir.join("pipeline.toml")
    }
}

/// The model file of surface app `name` (the first one writes the pipeline's model).
pub fn model_path(p: &Pipeline, files: &RunFiles, name: &str) -> PathBuf {
    let first = p
        .apps
        .iter()
        .find(|a| a.node == NodeKind::Surface)
        .map(|a| a.name.as_str());
    if first == Some(name) {
        files
            .dir
            .join(p.report_model.clone().unwrap_or_else(|| PathBuf::from("model.ply")))
    } else {
        files.dir.join(format!("{name}.ply"))
    }
}

fn os(v: &[String]) -> Vec<OsString> {
    v.iter().map(OsString::from).collect()
}

/// The components of a run of `p`.
pub fn components(p: &Pipeline, o: &RunOptions, clock: GlobalClock, pipeline_file: &Path) -> Vec<ComponentSpec> {
    let files = RunFiles { dir: o.out_dir.clone() };
    let epoch = clock.epoch_ns.to_string();
    // Every component that opens readers trusts the pipeline's `[buffers] trust_uids`.
    let trust: Vec<String> = p
        .trust_uids
        .iter()
        .flat_map(|u| ["--trust-uid".to_string(), u.to_string()])
        .collect();
    let common = |name: &str| -> Vec<String> {
        let mut a = vec![
            "--prefix".into(),
            o.prefix.clone(),
            "--epoch-ns".into(),
            epoch.clone(),
            "--stats".into(),
            files.stats(name).display().to_string(),
            // Named fifo readers `<component>/<stream>`: a restarted node resumes.
            "--component".into(),
            name.to_string(),
        ];
        a.extend(trust.iter().cloned());
        a
    };
    let ctx = |name: &str, stop: Arc<AtomicBool>| NodeCtx {
        prefix: o.prefix.clone(),
        clock,
        stop,
        stats: Some(files.stats(name)),
        wait: Duration::from_secs(20),
    };
    let process = |args: Vec<String>, stdout: Option<PathBuf>| Launch::Process {
        program: o.exe.clone(),
        args: os(&args),
        stdout,
    };
    let mut out = Vec::new();
    // Sources.
    if p.driver_sensors().next().is_some() {
        let launch = if o.in_process {
            let (pp, c) = (p.clone(), ctx("bridge", Arc::new(AtomicBool::new(false))));
            let body: ThreadBody = Arc::new(move |stop| {
                let c = NodeCtx { stop, ..c.clone() };
                nodes::bridge::run(&pp, &c).map(|_| ()).map_err(|e| e.to_string())
            });
            Launch::Thread(body)
        } else {
            let mut a = vec![
                "node".into(),
                "bridge".into(),
                "--pipeline".into(),
                pipeline_file.display().to_string(),
            ];
            a.extend(common("bridge"));
            a.extend(["--seconds".into(), p.seconds.to_string()]);
            process(a, None)
        };
        out.push(ComponentSpec {
            name: "bridge".into(),
            launch,
            stage: Stage::Source,
            max_restarts: SOURCE_RESTARTS,
            log: Some(files.log("bridge")),
        });
    }
    for s in &p.sensors {
        if let Source::Replay { file, rate } = &s.source {
            let name = format!("replay-{}", s.name);
            let a = vec![
                "replay".into(),
                "mcap".into(),
                file.display().to_string(),
                "--rate".into(),
                rate.to_string(),
                "--topic".into(),
                s.name.clone(),
                "--topic".into(),
                syncscan_core::info_topic(&s.name),
                "--prefix".into(),
                format!("{}.", o.prefix),
                "--start-delay".into(),
                o.lead.as_secs_f64().to_string(),
                "--json".into(),
            ];
            out.push(ComponentSpec {
                name: name.clone(),
                launch: process(a, Some(files.stats(&name))),
                stage: Stage::Source,
                max_restarts: 0,
                log: Some(files.log(&name)),
            });
        }
    }
    for (k, r) in p.remote.iter().enumerate() {
        let name = format!("remote-{k}");
        let mut a: Vec<String> = vec!["bridge".into(), if r.outbound { "out" } else { "in" }.into()];
        // Each stream travels with its sensor description (`<topic>.info`, newest only).
        let topics: Vec<String> = r
            .topics
            .iter()
            .map(|t| {
                if r.outbound {
                    format!("{}.{t}", o.prefix)
                } else {
                    t.clone()
                }
            })
            .flat_map(|t| [format!("{t}:fifo"), format!("{t}.info:latest")])
            .collect();
        a.extend(["--topics".into(), topics.join(",")]);
        a.extend(["--seconds".into(), (p.seconds + o.lead.as_secs_f64() + 5.0).to_string()]);
        for l in &r.listen {
            a.extend(["--listen".into(), l.clone()]);
        }
        for c in &r.connect {
            a.extend(["--connect".into(), c.clone()]);
        }
        if let Some(c) = &r.config {
            a.extend(["--config".into(), c.display().to_string()]);
        }
        if !r.outbound {
            a.extend(["--local-prefix".into(), format!("{}.", o.prefix)]);
        }
        a.extend(["--stats".into(), files.stats(&name).display().to_string()]);
        if r.outbound {
            a.extend(trust.iter().cloned());
        }
        // An outbound channel follows the run; an inbound one is a source of its own.
        out.push(ComponentSpec {
            name: name.clone(),
            launch: process(a, None),
            stage: if r.outbound { Stage::Recorder } else { Stage::Source },
            max_restarts: 3,
            log: Some(files.log(&name)),
        });
    }
    // ROS 2 bridges (`[[ros]]`, crate `roszenoh`): an outbound one follows the run.
    for (k, r) in p.ros.iter().enumerate() {
        let name = format!("ros-{k}");
        let mut a = r.bridge_args(&o.prefix, &epoch, p.seconds + o.lead.as_secs_f64() + 5.0);
        if r.outbound {
            a.extend(trust.iter().cloned());
        }
        out.push(ComponentSpec {
            name: name.clone(),
            launch: process(a, None),
            stage: if r.outbound { Stage::Recorder } else { Stage::Source },
            max_restarts: 3,
            log: Some(files.log(&name)),
        });
    }
    // The recorder.
    if let Some(rec) = &p.record {
        let mut topics: Vec<String> = rec.topics.iter().map(|t| format!("{}.{t}", o.prefix)).collect();
        // The mesh deltas of a surface app (a `foxglove.SceneUpdate` channel), last: the
        // capture waits for the app to create the buffer once the sensor readers are attached.
        if p.apps.iter().any(|a| a.node == NodeKind::Surface) {
            topics.push(format!("{}.mesh", o.prefix));
        }
        let mcap = files.dir.join(&rec.out);
        let launch = if o.in_process {
            let (topics, mcap, live, stats) = (topics.clone(), mcap.clone(), p.live.clone(), files.stats("record"));
            let body: ThreadBody = Arc::new(move |stop| record_thread(&topics, &mcap, live.as_deref(), &stats, &stop));
            Launch::Thread(body)
        } else {
            let mut a: Vec<String> = vec!["record".into()];
            a.extend(topics.iter().cloned());
            a.extend([
                "--out".into(),
                mcap.display().to_string(),
                "--wait".into(),
                "20".into(),
                "--split".into(),
                "--json".into(),
                "--component".into(),
                "record".into(),
            ]);
            a.extend(trust.iter().cloned());
            if let Some(l) = &p.live {
                a.push(format!("--live={l}"));
            }
            process(a, Some(files.stats("record")))
        };
        out.push(ComponentSpec {
            name: "record".into(),
            launch,
            stage: Stage::Recorder,
            // Restarted like every other component: it continues into the next part of a split
            // recording (`recording_1.mcap`, ...; `syncscan record --split`). The limit counts
            // crashes within a minute (a crash loop gives up; the chaos run kills it often).
            max_restarts: SOURCE_RESTARTS,
            log: Some(files.log("record")),
        });
    }
    // Applications.
    for app in &p.apps {
        let of = |k: SensorKind| -> Vec<&str> {
            app.inputs
                .iter()
                .filter(|i| i.kind == k)
                .map(|i| i.topic.as_str())
                .collect()
        };
        let launch = if o.in_process {
            let c = ctx(&app.name, Arc::new(AtomicBool::new(false)));
            let app2 = app.clone();
            let model = model_path(p, &files, &app.name);
            let mesh_capacity = p.mesh_capacity;
            let body: ThreadBody = Arc::new(move |stop| {
                let c = NodeCtx { stop, ..c.clone() };
                run_app_in_process(&app2, &c, &model, mesh_capacity).map_err(|e| e.to_string())
            });
            Launch::Thread(body)
        } else {
            let mut a: Vec<String> = vec!["node".into(), app.node.name().into()];
            a.extend(common(&app.name));
            match app.node {
                NodeKind::Surface => {
                    a.extend(["--name".into(), app.name.clone()]);
                    for r in of(SensorKind::Range) {
                        a.extend(["--range".into(), r.into()]);
                    }
                    a.extend(["--pose".into(), of(SensorKind::Pose)[0].into()]);
                    if let Some(c) = of(SensorKind::Image).first() {
                        a.extend(["--camera".into(), (*c).into()]);
                    }
                    a.extend([
                        "--voxel-mm".into(),
                        app.voxel_mm.to_string(),
                        "--mesh-capacity-mib".into(),
                        (p.mesh_capacity >> 20).to_string(),
                        "--out".into(),
                        model_path(p, &files, &app.name).display().to_string(),
                        "--publish-ms".into(),
                        app.interval_ms.to_string(),
                    ]);
                }
                NodeKind::Explore | NodeKind::Recognize => {
                    a.extend([
                        "--range".into(),
                        of(SensorKind::Range)[0].into(),
                        "--pose".into(),
                        of(SensorKind::Pose)[0].into(),
                    ]);
                    a.extend(["--interval-ms".into(), app.interval_ms.to_string()]);
                    if app.node == NodeKind::Explore {
                        a.extend(["--resolution-mm".into(), app.resolution_mm.to_string()]);
                    }
                }
                NodeKind::View => {
                    for i in &app.inputs {
                        a.extend(["--input".into(), format!("{}:{}", i.topic, i.pattern.name())]);
                    }
                    a.extend(["--interval-ms".into(), app.interval_ms.to_string()]);
                    if p.apps.iter().any(|x| x.node == NodeKind::Surface) {
                        a.push("--mesh".into());
                    }
                }
            }
            process(a, None)
        };
        out.push(ComponentSpec {
            name: app.name.clone(),
            launch,
            stage: Stage::App,
            max_restarts: app.restarts,
            log: Some(files.log(&app.name)),
        });
    }
    out
}

/// Runs one app in this process (for `--in-process`).
fn run_app_in_process(
    app: &crate::config::App,
    c: &NodeCtx,
    model: &Path,
    mesh_capacity: usize,
) -> Result<(), nodes::NodeError> {
    let of = |k: SensorKind| -> Vec<String> {
        app.inputs
            .iter()
            .filter(|i| i.kind == k)
            .map(|i| i.topic.clone())
            .collect()
    };
    let first = |k: SensorKind| {
        of(k)
            .into_iter()
            .next()
            .ok_or_else(|| nodes::NodeError::Config(format!("{}: no {} input", app.name, k.name())))
    };
    let interval = Duration::from_millis(app.interval_ms);
    match app.node {
        NodeKind::Surface => nodes::surface::run(
            &nodes::surface::SurfaceArgs {
                name: app.name.clone(),
                range: of(SensorKind::Range),
                pose: first(SensorKind::Pose)?,
                camera: of(SensorKind::Image).into_iter().next(),
                voxel: (app.voxel_mm * 1e-3) as f32,
                mesh_capacity,
                out: Some(model.to_owned()),
                publish_interval: Duration::from_millis(app.interval_ms),
                drain: Duration::from_secs(5),
            },
            c,
        )
        .map(|_| ()),
        NodeKind::Explore => nodes::explore::run(
            &nodes::explore::ExploreArgs {
                range: first(SensorKind::Range)?,
                pose: first(SensorKind::Pose)?,
                resolution: app.resolution_mm * 1e-3,
                interval,
                max_points: 5000,
                candidates: 16,
            },
            c,
        )
        .map(|_| ()),
        NodeKind::Recognize => nodes::recognize::run(
            &nodes::recognize::RecognizeArgs {
                range: first(SensorKind::Range)?,
                pose: first(SensorKind::Pose)?,
                interval,
                frames: 3,
            },
            c,
        )
        .map(|_| ()),
        NodeKind::View => nodes::view::run(
            &nodes::view::ViewArgs {
                inputs: app.inputs.iter().map(|i| (i.topic.clone(), i.pattern)).collect(),
                mesh: true,
                interval,
                status: false,
            },
            c,
        )
        .map(|_| ()),
    }
}

/// The recorder as a thread: the same document as `syncscan record --json`.
fn record_thread(
    topics: &[String],
    mcap: &Path,
    live: Option<&str>,
    stats: &Path,
    stop: &AtomicBool,
) -> Result<(), String> {
    // A restart within the run (the run removed the parts of earlier runs at its start): the
    // parts so far are made complete and kept, and this one records into the next part.
    let earlier = syncscan_record::split::parts(mcap).len();
    let part = syncscan_record::split::part_path(mcap, earlier);
    let mut rec = syncscan_record::Recorder::create(&part).map_err(|e| e.to_string())?;
    if let Some(addr) = live {
        rec.serve_live(addr).map_err(|e| e.to_string())?;
    }
    let options = syncscan_record::CaptureOptions {
        wait_for_segment: Duration::from_secs(20),
        ..Default::default()
    };
    rec.capture(topics, &options).map_err(|e| e.to_string())?;
    syncscan_record::split::repair_before(mcap, earlier).map_err(|e| e.to_string())?;
    let mut flushed = std::time::Instant::now();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
        // At most a quarter second of entries is lost if the process dies (see `syncscan record`).
        if flushed.elapsed() >= Duration::from_millis(250) {
            flushed = std::time::Instant::now();
            rec.flush().map_err(|e| e.to_string())?;
        }
    }
    let s = rec.finish().map_err(|e| e.to_string())?;
    let doc = serde_json::json!({
        "out": s.path,
        "file_bytes": s.file_bytes,
        "topics": s.topics.iter().map(|t| serde_json::json!({
            "topic": t.topic, "entries": t.stats.entries, "bytes": t.stats.bytes,
            "dropped": t.dropped, "undecodable": t.stats.undecodable,
        })).collect::<Vec<_>>(),
    });
    nodes::write_json_atomic(stats, &doc).map_err(|e| e.to_string())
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

/// The rosbag2 directory a `[record] format = "ros2"` run leaves in its output directory.
pub const ROSBAG2_DIR: &str = "rosbag2";

/// Whether `dir` is a directory an export may replace: absent, empty, or a rosbag2 directory
/// (it has a `metadata.yaml`).
fn replaceable_bag_dir(dir: &Path) -> bool {
    match std::fs::read_dir(dir) {
        Err(_) => true,
        Ok(mut d) => d.next().is_none() || dir.join("metadata.yaml").is_file(),
    }
}

/// Exports the recording `recording` (and its split parts `NAME_1.mcap`, ... beside it) as the
/// rosbag2 directory `out`, replacing an earlier bag there. Returns `out`, or why it failed.
pub fn export_rosbag2(recording: &Path, out: &Path) -> Result<PathBuf, String> {
    if !recording.is_file() {
        return Err(format!("{}: the recording was not written", recording.display()));
    }
    if out.exists() {
        if !replaceable_bag_dir(out) {
            return Err(format!(
                "{}: exists and is not a rosbag2 directory (no metadata.yaml); not replaced",
                out.display()
            ));
        }
        std::fs::remove_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    }
    let parts = syncscan_rosbag::export::recording_parts(recording);
    let options = syncscan_rosbag::export::ExportOptions::default();
    let s = syncscan_rosbag::export::export(&parts, out, &options, &mut |_, _| {}).map_err(|e| e.to_string())?;
    tracing::info!(
        out = %out.display(),
        messages = s.messages,
        skipped = s.skipped,
        "exported the recording as a ROS 2 bag"
    );
    Ok(out.to_path_buf())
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
    outputs.extend(
        p.apps
            .iter()
            .filter(|a| a.node == NodeKind::Surface)
            .map(|a| model_path(p, &files, &a.name)),
    );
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
        crate::config::MODELLER_TOML.to_string()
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
    let clock = GlobalClock {
        epoch_ns: nodes::mono_ns() + o.lead.as_nanos() as i64,
    };
    let comps = components(p, o, clock, &pipeline_file);
    let sensor_topics: Vec<String> = p.sensors.iter().map(|s| format!("{}.{}", o.prefix, s.name)).collect();
    let ready: Arc<dyn Fn() -> Result<(), String> + Send + Sync> = Arc::new(move || {
        for t in &sensor_topics {
            syncscan_shm::wait_for_segment(t, Duration::from_secs(30)).map_err(|e| format!("{t}: {e}"))?;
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
    let summary = summary::build(p, &files, &outcome).map_err(RunError::Summary)?;
    Ok((summary, outcome))
}

/// The patterns of an input list as `name:pattern` arguments (for `syncscan node view`).
pub fn parse_input(s: &str) -> Result<(String, Pattern), String> {
    let (name, pat) = s.split_once(':').unwrap_or((s, "latest"));
    let pattern: Pattern = pat.parse()?;
    if name.is_empty() {
        return Err("empty stream name".into());
    }
    Ok((name.to_string(), pattern))
}
