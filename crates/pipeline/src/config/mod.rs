//! Pipeline files: the TOML schema, parsing with source positions, and validation.
//!
//! A pipeline file declares what runs: `[pipeline]` (run length, simulated world), `[buffers]`
//! (slots of the sensor buffers, `trust_uids`: other owners of segments the run's readers
//! accept), `[[sensors]]` (a driver of the protocol bridge's registry, or a
//! replayed MCAP file), `[[apps]]` (an application node with the coupling pattern of each input),
//! `[record]`, `[live]`, `[report]`, `[[remote]]` (Zenoh `bridge out` / `bridge in`) and `[[ros]]`
//! (live ROS 2 topics, `bridge ros out` / `bridge ros in`). Every
//! table rejects unknown fields, and every error names the file, the line and column, and the
//! field (`sensors[2].driver`). See `examples/*.toml` for complete files.

//!
//! One private module per table: `meta` (`[pipeline]`), `buffers`, `sensors`, `remote`,
//! `apps`, `record` (`[record]` and `[live]`), `report` and `ros`, each with its raw
//! (deserialized, spanned) form and its validator; `errors` places errors in the file.

mod apps;
mod buffers;
mod errors;
mod meta;
mod record;
mod remote;
mod report;
mod ros;
mod rosbag_sensor;
mod sensors;

pub use ros::Ros;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use syncscan_sensors::sim::{Motion, SimWorld};

pub use errors::ConfigError;
use errors::{field_of_toml_error, Ctx};
#[cfg(test)]
use errors::{line_col, table_path};

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPipeline {
    pipeline: Option<meta::RawMeta>,
    buffers: Option<buffers::RawBuffers>,
    #[serde(default)]
    sensors: Vec<sensors::RawSensor>,
    #[serde(default)]
    apps: Vec<apps::RawApp>,
    record: Option<record::RawRecord>,
    live: Option<record::RawLive>,
    report: Option<report::RawReport>,
    #[serde(default)]
    remote: Vec<remote::RawRemote>,
    #[serde(default)]
    ros: Vec<ros::RawRos>,
}

pub use syncscan_core::SensorKind;
pub use syncscan_shm::Pattern;

/// Where a sensor stream comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    /// A driver of the protocol bridge's registry, with its parameters (JSON object or null).
    Driver {
        /// The registry name.
        driver: String,
        /// Its parameters.
        params: serde_json::Value,
    },
    /// Entries of an MCAP recording (`syncscan record`), republished with their timing.
    Replay {
        /// The recording.
        file: PathBuf,
        /// Speed factor.
        rate: f64,
    },
}

/// One sensor stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Sensor {
    /// Stream name; its buffer is `<prefix>.<name>`.
    pub name: String,
    /// Where it comes from.
    pub source: Source,
    /// What it carries.
    pub kind: SensorKind,
    /// Slots of its buffer.
    pub slots: u32,
}

/// The application nodes.
#[derive(Copy, Clone, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeKind {
    /// Online surface reconstruction (`syncscan node surface`).
    Surface,
    /// Occupancy mapping and next-best-view planning (`syncscan node explore`).
    Explore,
    /// Table-top object recognition (`syncscan node recognize`).
    Recognize,
    /// A latest-pattern viewer printing a status line (`syncscan node view`).
    View,
}

impl NodeKind {
    fn parse(s: &str) -> Option<NodeKind> {
        match s {
            "surface" => Some(NodeKind::Surface),
            "explore" => Some(NodeKind::Explore),
            "recognize" => Some(NodeKind::Recognize),
            "view" => Some(NodeKind::View),
            _ => None,
        }
    }

    /// The subcommand name.
    pub fn name(self) -> &'static str {
        match self {
            NodeKind::Surface => "surface",
            NodeKind::Explore => "explore",
            NodeKind::Recognize => "recognize",
            NodeKind::View => "view",
        }
    }

    /// The patterns this node accepts for an input of `kind` (empty: it does not read that
    /// kind), as the seed prescribes: surface reads range and pose lossless and the camera on
    /// demand; exploration and recognition read the newest data; the viewer reads anything.
    pub fn accepts(self, kind: SensorKind) -> &'static [Pattern] {
        use Pattern::*;
        match (self, kind) {
            (NodeKind::Surface, SensorKind::Range | SensorKind::Pose) => &[Fifo],
            (NodeKind::Surface, SensorKind::Image) => &[Latest],
            (NodeKind::Explore | NodeKind::Recognize, SensorKind::Range | SensorKind::Pose) => &[Latest],
            (NodeKind::Explore | NodeKind::Recognize, SensorKind::Image) => &[],
            // Inertial and satellite fixes are for applications of their own (and the viewer).
            (NodeKind::Surface | NodeKind::Explore | NodeKind::Recognize, SensorKind::Imu | SensorKind::Gnss) => &[],
            (NodeKind::View, _) => &[Latest, Fifo, Sync],
        }
    }
}

/// One input of an application.
#[derive(Clone, Debug, PartialEq)]
pub struct Input {
    /// The stream name (a sensor or a remote-in topic).
    pub topic: String,
    /// The coupling pattern.
    pub pattern: Pattern,
    /// What the stream carries.
    pub kind: SensorKind,
}

/// One application.
#[derive(Clone, Debug, PartialEq)]
pub struct App {
    /// Its name (unique; names its log and stats files).
    pub name: String,
    /// Which node.
    pub node: NodeKind,
    /// Its inputs.
    pub inputs: Vec<Input>,
    /// Voxel edge (surface), mm.
    pub voxel_mm: f64,
    /// Measurements farther than this from their sensor are not integrated (surface), m.
    pub max_range_m: f64,
    /// Map resolution (explore), mm.
    pub resolution_mm: f64,
    /// At most this many points of a range frame go into the explore node's map (evenly
    /// thinned above it); default [`DEFAULT_EXPLORE_MAX_POINTS`], a whole 160 x 120 ToF frame.
    pub max_points: usize,
    /// Processing interval (explore, recognize, view), ms.
    pub interval_ms: u64,
    /// Restarts allowed after a crash.
    pub restarts: u32,
    /// The goal stream an explore node commands the robot through (closed-loop
    /// exploration, `nodes::explore_loop`); `None`: the node only suggests views.
    pub goal: Option<String>,
    /// The camera input a view app draws the model into (the augmented live image, stream
    /// `augmented`, `nodes::augment`); `None`: no augmented image.
    pub augment: Option<String>,
}

/// The explore node's default cap on the points of a frame it inserts (`[[apps]] max_points`,
/// `syncscan node explore --max-points`): above a whole ToF frame (19,200 cells), so the live
/// map sees every ray, as `syncscan explore` does; larger frames are thinned evenly.
pub const DEFAULT_EXPLORE_MAX_POINTS: usize = 50_000;

/// What a run leaves of its recording (`[record] format`).
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub enum RecordFormat {
    /// `"mcap"` (default): the syncscan MCAP recording (Foxglove schemas and wire channels).
    #[default]
    Mcap,
    /// `"ros2"`: the MCAP recording and, exported from it at the end of the run, a rosbag2
    /// directory `rosbag2/` in the output directory.
    Ros2,
}

impl RecordFormat {
    /// The names `[record] format` accepts.
    pub const NAMES: &'static [&'static str] = &["mcap", "ros2"];

    /// The format of a name.
    pub fn from_name(s: &str) -> Option<RecordFormat> {
        match s {
            "mcap" => Some(RecordFormat::Mcap),
            "ros2" => Some(RecordFormat::Ros2),
            _ => None,
        }
    }
}

/// Recording.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordSpec {
    /// The MCAP file (relative to the output directory).
    pub out: PathBuf,
    /// Streams recorded (default: every sensor).
    pub topics: Vec<String>,
    /// What the run leaves of the recording.
    pub format: RecordFormat,
    /// Chunk compression (`compression = "zstd"` (default) or `"none"`).
    pub compression: syncscan_record::Compression,
    /// Also record each surface app's fused points `<app>.points` (`foxglove.PointCloud` in
    /// `world`; `fused = true`, default false: they roughly double the range data).
    pub fused: bool,
    /// Serve the raw `syncscan/<topic>` channels on the live view too (`[live] raw = true`).
    pub live_raw: bool,
}

/// A remote channel over Zenoh.
#[derive(Clone, Debug, PartialEq)]
pub struct Remote {
    /// `out` (publish local streams) or `in` (write remote streams into local buffers).
    pub outbound: bool,
    /// Stream names.
    pub topics: Vec<String>,
    /// For `in`: what each topic carries.
    pub kinds: Vec<SensorKind>,
    /// Endpoints to listen on.
    pub listen: Vec<String>,
    /// Endpoints to connect to.
    pub connect: Vec<String>,
    /// A Zenoh JSON5 configuration file.
    pub config: Option<PathBuf>,
}

/// A validated pipeline.
#[derive(Clone, Debug, PartialEq)]
pub struct Pipeline {
    /// Where it was read from.
    pub file: PathBuf,
    /// Its name.
    pub name: String,
    /// Topic prefix (default: the name; one run per prefix on a machine, see
    /// [`crate::instance`]); a remote channel of another run names its streams with it.
    pub prefix: Option<String>,
    /// Run length, s.
    pub seconds: f64,
    /// Stamp statistics skip this many seconds at the start.
    pub warmup: f64,
    /// The simulated world's built-in scene.
    pub scene: String,
    /// What moves the rig (`sweep` or `robot`).
    pub motion: String,
    /// Seed of the simulation.
    pub seed: u64,
    /// Slot capacity of mesh buffers, bytes.
    pub mesh_capacity: usize,
    /// Owners of segments every reader of the run accepts besides the run's own effective uid
    /// (`[buffers] trust_uids`; passed to every component as `--trust-uid`).
    pub trust_uids: Vec<u32>,
    /// Sensor streams.
    pub sensors: Vec<Sensor>,
    /// Applications, in start order.
    pub apps: Vec<App>,
    /// Recording.
    pub record: Option<RecordSpec>,
    /// Foxglove live view address.
    pub live: Option<String>,
    /// Report file (relative to the output directory).
    pub report: Option<PathBuf>,
    /// Model file of the report (relative to the output directory).
    pub report_model: Option<PathBuf>,
    /// Remote channels.
    pub remote: Vec<Remote>,
    /// ROS 2 bridges (`[[ros]]`).
    pub ros: Vec<Ros>,
}

impl Pipeline {
    /// Reads and validates a pipeline file.
    pub fn load(path: &Path) -> Result<Pipeline, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
            file: path.to_owned(),
            line: 0,
            column: 0,
            field: "(file)".into(),
            message: format!("cannot read: {e}"),
        })?;
        Pipeline::parse(path, &text)
    }

    /// Parses and validates `text`, read from `file` (named in errors; relative paths in the
    /// file are relative to its directory).
    pub fn parse(file: &Path, text: &str) -> Result<Pipeline, ConfigError> {
        let cx = Ctx { file, text };
        let raw: RawPipeline = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            cx.err(span, field_of_toml_error(text, &e), e.message().to_string())
        })?;
        validate(&cx, raw)
    }

    /// Every stream an application may read: sensors, remote-in and ROS-in topics, with their
    /// kinds.
    pub fn streams(&self) -> Vec<(String, SensorKind)> {
        let mut out: Vec<(String, SensorKind)> = self.sensors.iter().map(|s| (s.name.clone(), s.kind)).collect();
        for r in self.remote.iter().filter(|r| !r.outbound) {
            out.extend(r.topics.iter().cloned().zip(r.kinds.iter().copied()));
        }
        for r in self.ros.iter().filter(|r| !r.outbound) {
            out.extend(r.topics.iter().map(|(s, _)| s.clone()).zip(r.kinds.iter().copied()));
        }
        out
    }

    /// The sensors fed by the protocol bridge (drivers), as (name, driver, params).
    pub fn driver_sensors(&self) -> impl Iterator<Item = (&Sensor, &str, &serde_json::Value)> {
        self.sensors.iter().filter_map(|s| match &s.source {
            Source::Driver { driver, params } => Some((s, driver.as_str(), params)),
            Source::Replay { .. } => None,
        })
    }

    /// The simulated world of this pipeline.
    pub fn world(&self) -> Result<SimWorld, SimWorldError> {
        let motion = parse_motion(&self.motion).ok_or_else(|| SimWorldError::UnknownMotion(self.motion.clone()))?;
        Ok(SimWorld::builtin(&self.scene, motion, self.seed)?)
    }
}

/// Why the simulated world of a pipeline cannot be built ([`Pipeline::world`]).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimWorldError {
    /// The motion is not `sweep` or `robot`.
    #[error("unknown motion {0:?}")]
    UnknownMotion(String),
    /// The world could not be built.
    #[error(transparent)]
    World(#[from] syncscan_sensors::sim::WorldError),
}

/// The motion of a pipeline's `motion` field.
pub fn parse_motion(s: &str) -> Option<Motion> {
    match s {
        "sweep" => Some(Motion::Sweep),
        "robot" => Some(Motion::Robot),
        "commanded" => Some(Motion::Commanded),
        _ => None,
    }
}

/// Validates `raw`, table by table, in the order their cross-references need: sensors before
/// the remote channels (an `out` channel publishes sensors), both before the apps and the
/// recording (which read their streams), the apps before the report (which shows their model).
fn validate(cx: &Ctx<'_>, raw: RawPipeline) -> Result<Pipeline, ConfigError> {
    let base = cx.file.parent().unwrap_or(Path::new(".")).to_owned();
    let meta = meta::validate(cx, raw.pipeline.as_ref())?;
    let buffers = buffers::validate(cx, raw.buffers.as_ref())?;
    let sensors = sensors::validate(cx, &raw.sensors, &meta, buffers.default_slots, &base)?;
    let remote = remote::validate(cx, &raw.remote, &sensors, &base)?;
    let mut streams: BTreeMap<String, SensorKind> = sensors.iter().map(|s| (s.name.clone(), s.kind)).collect();
    for r in remote.iter().filter(|r| !r.outbound) {
        streams.extend(r.topics.iter().cloned().zip(r.kinds.iter().copied()));
    }
    // ROS 2 bridges: `in` topics become streams; `out` may also publish a surface's mesh.
    let surface = apps::declares_surface(&raw.apps);
    let ros = ros::validate(cx, &raw.ros, &|s| streams.contains_key(s) || (s == "mesh" && surface))?;
    for r in ros.iter().filter(|r| !r.outbound) {
        streams.extend(r.topics.iter().map(|(s, _)| s.clone()).zip(r.kinds.iter().copied()));
    }
    let apps = apps::validate(cx, &raw.apps, &streams)?;
    let mut record = record::validate(cx, raw.record.as_ref(), &streams)?;
    let live = record::validate_live(cx, raw.live.as_ref(), record.as_ref())?;
    if let Some(r) = record.as_mut() {
        r.live_raw = record::live_raw(raw.live.as_ref());
    }
    let (report, report_model) = report::validate(cx, raw.report.as_ref(), &apps)?;
    if sensors.is_empty() && remote.iter().all(|r| r.outbound) && ros.iter().all(|r| r.outbound) {
        return Err(cx.err(
            0..0,
            "sensors",
            "the pipeline has no sensor and no `in` channel: nothing would run",
        ));
    }
    Ok(Pipeline {
        file: cx.file.to_owned(),
        name: meta.name,
        prefix: meta.prefix,
        seconds: meta.seconds,
        warmup: meta.warmup,
        scene: meta.scene,
        motion: meta.motion,
        seed: meta.seed,
        mesh_capacity: buffers.mesh_capacity,
        trust_uids: buffers.trust_uids,
        sensors,
        apps,
        record,
        live,
        report,
        report_model,
        remote,
        ros,
    })
}

/// The built-in pipeline of `syncscan demo` (`examples/modeller.toml`).
pub const MODELLER_TOML: &str = include_str!("../../../../examples/modeller.toml");

/// The built-in pipeline of `syncscan demo --scene workcell` (`examples/workcell.toml`):
/// closed-loop exploration of the work cell.
pub const WORKCELL_TOML: &str = include_str!("../../../../examples/workcell.toml");

/// The name a built-in pipeline is parsed under (`<built-in examples/NAME.toml>`).
pub fn builtin_path(name: &str) -> PathBuf {
    PathBuf::from(format!("<built-in examples/{name}.toml>"))
}

/// The text of the built-in pipeline parsed under `file` ([`builtin_path`]; the modeller for
/// any other name).
pub fn builtin_text(file: &Path) -> &'static str {
    if file == builtin_path("workcell") {
        WORKCELL_TOML
    } else {
        MODELLER_TOML
    }
}

#[cfg(test)]
mod tests;
