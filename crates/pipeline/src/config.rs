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

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Deserialize;
use syncscan_sensors::bridge::drivers;
use syncscan_sensors::bridge::DriverArgs;
use syncscan_sensors::sim::{Motion, SimWorld};
use toml::Spanned;

/// An error in a pipeline file, with where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}:{column}: {field}: {message}", file.display())]
pub struct ConfigError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// The field, as a path (`apps[0].inputs[1].topic`), or `(file)` for syntax errors.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

mod ros;
pub use ros::Ros;

/// A value in the file with its byte range.
type S<T> = Spanned<T>;

/// `[pipeline]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawMeta {
    name: Option<S<String>>,
    prefix: Option<S<String>>,
    seconds: Option<S<f64>>,
    warmup: Option<S<f64>>,
    scene: Option<S<String>>,
    motion: Option<S<String>>,
    seed: Option<S<i64>>,
}

/// `[buffers]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBuffers {
    slots: Option<S<i64>>,
    mesh_capacity_mib: Option<S<i64>>,
    trust_uids: Option<S<Vec<S<i64>>>>,
}

/// One `[[sensors]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSensor {
    name: S<String>,
    driver: Option<S<String>>,
    params: Option<S<toml::Table>>,
    replay: Option<S<String>>,
    kind: Option<S<String>>,
    rate: Option<S<f64>>,
    slots: Option<S<i64>>,
}

/// One input of an app.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawInput {
    topic: S<String>,
    pattern: S<String>,
}

/// One `[[apps]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawApp {
    name: S<String>,
    node: S<String>,
    inputs: S<Vec<RawInput>>,
    voxel_mm: Option<S<f64>>,
    resolution_mm: Option<S<f64>>,
    interval_ms: Option<S<i64>>,
    restarts: Option<S<i64>>,
}

/// `[record]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRecord {
    out: S<String>,
    topics: Option<S<Vec<S<String>>>>,
    format: Option<S<String>>,
}

/// `[live]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLive {
    addr: S<String>,
}

/// `[report]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReport {
    out: S<String>,
    model: Option<S<String>>,
}

/// One `[[remote]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRemote {
    direction: S<String>,
    topics: S<Vec<S<String>>>,
    kinds: Option<S<Vec<S<String>>>>,
    listen: Option<Vec<String>>,
    connect: Option<Vec<String>>,
    config: Option<S<String>>,
}

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPipeline {
    pipeline: Option<RawMeta>,
    buffers: Option<RawBuffers>,
    #[serde(default)]
    sensors: Vec<RawSensor>,
    #[serde(default)]
    apps: Vec<RawApp>,
    record: Option<RawRecord>,
    live: Option<RawLive>,
    report: Option<RawReport>,
    #[serde(default)]
    remote: Vec<RawRemote>,
    #[serde(default)]
    ros: Vec<ros::RawRos>,
}

pub use syncscan_core::SensorKind;
pub use syncscan_shm::Pattern;

/// The former name of [`SensorKind`] in this crate (one concept, one type: use `SensorKind`).
pub type StreamKind = SensorKind;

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
    /// Map resolution (explore), mm.
    pub resolution_mm: f64,
    /// Processing interval (explore, recognize, view), ms.
    pub interval_ms: u64,
    /// Restarts allowed after a crash.
    pub restarts: u32,
}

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
    /// Fixed topic prefix (default: `<name>-<pid>`, unique per run); needed when another
    /// machine reads this pipeline's streams over a remote channel.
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
    /// ROS 2 bridges (`[[ros]]`, see `config/ros.rs`).
    pub ros: Vec<Ros>,
}

/// Line and column (1-based) of byte `offset` in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(offset, |i| offset - i - 1) + 1;
    (line, column)
}

struct Ctx<'a> {
    file: &'a Path,
    text: &'a str,
}

impl Ctx<'_> {
    fn err(&self, span: Range<usize>, field: impl Into<String>, message: impl Into<String>) -> ConfigError {
        let (line, column) = line_col(self.text, span.start);
        ConfigError {
            file: self.file.to_owned(),
            line,
            column,
            field: field.into(),
            message: message.into(),
        }
    }
}

fn valid_name(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b))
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

    /// Every stream an application may read: sensors and remote-in topics, with their kinds.
    pub fn streams(&self) -> Vec<(String, SensorKind)> {
        let mut out: Vec<(String, SensorKind)> = self.sensors.iter().map(|s| (s.name.clone(), s.kind)).collect();
        for r in self.remote.iter().filter(|r| !r.outbound) {
            out.extend(r.topics.iter().cloned().zip(r.kinds.iter().copied()));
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
    pub fn world(&self) -> Result<SimWorld, String> {
        let motion = parse_motion(&self.motion).ok_or_else(|| format!("unknown motion {:?}", self.motion))?;
        SimWorld::builtin(&self.scene, motion, self.seed).map_err(|e| e.to_string())
    }
}

/// The motion of a pipeline's `motion` field.
pub fn parse_motion(s: &str) -> Option<Motion> {
    match s {
        "sweep" => Some(Motion::Sweep),
        "robot" => Some(Motion::Robot),
        _ => None,
    }
}

/// The table a byte offset lies in, from the headers before it: `pipeline`, `sensors[1]`
/// (the second `[[sensors]]`), or empty at the top level.
fn table_path(text: &str, offset: usize) -> String {
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut path = String::new();
    let mut pos = 0usize;
    for line in text.split_inclusive('\n') {
        if pos > offset {
            break;
        }
        pos += line.len();
        let l = line.trim();
        if let Some(name) = l
            .strip_prefix("[[")
            .and_then(|r| r.split_once("]]"))
            .map(|(n, _)| n.trim())
        {
            let n = counts.entry(name.to_string()).or_insert(0);
            path = format!("{name}[{}]", *n);
            *n += 1;
        } else if let Some(name) = l
            .strip_prefix('[')
            .and_then(|r| r.split_once(']'))
            .map(|(n, _)| n.trim())
        {
            // A sub-table of the last array element (`[sensors.params]`) keeps its index.
            path = match name.split_once('.') {
                Some((head, rest)) if counts.contains_key(head) => format!("{head}[{}].{rest}", counts[head] - 1),
                _ => name.to_string(),
            };
        }
    }
    path
}

/// The field a toml error points at (`sensors[1].drivr`), from its message and span.
fn field_of_toml_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message();
    let start = e.span().map(|s| s.start);
    let qualify = |key: &str| match start.map(|o| table_path(text, o)) {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key.to_string(),
    };
    // serde's unknown/missing field messages quote the field name.
    for prefix in ["unknown field `", "missing field `"] {
        if let Some(rest) = msg.strip_prefix(prefix) {
            if let Some(end) = rest.find('`') {
                return qualify(&rest[..end]);
            }
        }
    }
    match start {
        Some(offset) => {
            // The key on the line of the error, if the line is `key = value`.
            let (line, _) = line_col(text, offset);
            let l = text.lines().nth(line - 1).unwrap_or("");
            match l.split_once('=') {
                Some((k, _)) if !k.trim().is_empty() && !k.contains('[') && !k.contains('{') => qualify(k.trim()),
                _ => "(file)".into(),
            }
        }
        None => "(file)".into(),
    }
}

fn positive_int(cx: &Ctx<'_>, v: &S<i64>, field: &str, max: i64) -> Result<u32, ConfigError> {
    let x = *v.get_ref();
    if x < 1 || x > max {
        return Err(cx.err(v.span(), field, format!("must be between 1 and {max}, got {x}")));
    }
    Ok(x as u32)
}

fn validate(cx: &Ctx<'_>, raw: RawPipeline) -> Result<Pipeline, ConfigError> {
    let base = cx.file.parent().unwrap_or(Path::new(".")).to_owned();
    let meta = raw.pipeline;
    let pick = |o: Option<&S<String>>, d: &str| o.map_or(d.to_string(), |s| s.get_ref().clone());
    let name = pick(meta.as_ref().and_then(|m| m.name.as_ref()), "pipeline");
    let mut seconds = 20.0;
    let mut warmup = 2.0;
    let mut seed = 1u64;
    let mut scene = "object".to_string();
    let mut motion = "sweep".to_string();
    if let Some(m) = &meta {
        if let Some(n) = &m.name {
            if !valid_name(n.get_ref()) {
                return Err(cx.err(n.span(), "pipeline.name", "use 1-64 of [A-Za-z0-9_.-]"));
            }
        }
        if let Some(p) = &m.prefix {
            if !valid_name(p.get_ref()) {
                return Err(cx.err(p.span(), "pipeline.prefix", "use 1-64 of [A-Za-z0-9_.-]"));
            }
        }
        if let Some(s) = &m.seconds {
            seconds = *s.get_ref();
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 86_400.0) {
                return Err(cx.err(
                    s.span(),
                    "pipeline.seconds",
                    "must be a positive number of seconds, at most a day",
                ));
            }
        }
        if let Some(w) = &m.warmup {
            warmup = *w.get_ref();
            if !(warmup.is_finite() && warmup >= 0.0 && warmup < seconds) {
                return Err(cx.err(
                    w.span(),
                    "pipeline.warmup",
                    "must be at least 0 and shorter than pipeline.seconds",
                ));
            }
        }
        if let Some(s) = &m.seed {
            if *s.get_ref() < 0 {
                return Err(cx.err(s.span(), "pipeline.seed", "must not be negative"));
            }
            seed = *s.get_ref() as u64;
        }
        if let Some(s) = &m.scene {
            if syncscan_scene::Scene::builtin(s.get_ref()).is_err() {
                return Err(cx.err(
                    s.span(),
                    "pipeline.scene",
                    format!("no built-in scene {:?} (object, tabletop, workcell)", s.get_ref()),
                ));
            }
            scene = s.get_ref().clone();
        }
        if let Some(s) = &m.motion {
            if parse_motion(s.get_ref()).is_none() {
                return Err(cx.err(
                    s.span(),
                    "pipeline.motion",
                    format!("unknown motion {:?} (sweep or robot)", s.get_ref()),
                ));
            }
            motion = s.get_ref().clone();
        }
    }
    let mut default_slots = 16u32;
    let mut mesh_capacity = 1usize << 20;
    let mut trust_uids = Vec::new();
    if let Some(b) = &raw.buffers {
        if let Some(s) = &b.slots {
            default_slots = positive_int(cx, s, "buffers.slots", syncscan_shm::MAX_SLOTS as i64)?;
            if default_slots < syncscan_shm::MIN_SLOTS {
                return Err(cx.err(
                    s.span(),
                    "buffers.slots",
                    format!("must be at least {}", syncscan_shm::MIN_SLOTS),
                ));
            }
        }
        if let Some(m) = &b.mesh_capacity_mib {
            mesh_capacity = (positive_int(cx, m, "buffers.mesh_capacity_mib", 1024)? as usize) << 20;
        }
        if let Some(list) = &b.trust_uids {
            if list.get_ref().len() > syncscan_shm::TrustUids::MAX {
                return Err(cx.err(
                    list.span(),
                    "buffers.trust_uids",
                    format!("at most {} uids", syncscan_shm::TrustUids::MAX),
                ));
            }
            for u in list.get_ref() {
                let v = *u.get_ref();
                let uid = u32::try_from(v)
                    .map_err(|_| cx.err(u.span(), "buffers.trust_uids", format!("{v} is not a uid")))?;
                if !trust_uids.contains(&uid) {
                    trust_uids.push(uid);
                }
            }
        }
    }

    // Sensors: a world is built only if a driver needs one.
    let world: Option<Arc<SimWorld>> = if raw.sensors.iter().any(|s| s.driver.is_some()) {
        let motion_v = parse_motion(&motion).unwrap_or(Motion::Sweep);
        Some(Arc::new(SimWorld::builtin(&scene, motion_v, seed).map_err(|e| {
            cx.err(0..0, "pipeline.scene", format!("cannot build the simulated world: {e}"))
        })?))
    } else {
        None
    };
    let mut sensors = Vec::new();
    for (i, s) in raw.sensors.iter().enumerate() {
        let f = |k: &str| format!("sensors[{i}].{k}");
        let name = s.name.get_ref();
        if !valid_name(name) {
            return Err(cx.err(s.name.span(), f("name"), "use 1-64 of [A-Za-z0-9_.-]"));
        }
        if sensors.iter().any(|o: &Sensor| &o.name == name) {
            return Err(cx.err(s.name.span(), f("name"), format!("a second sensor named {name:?}")));
        }
        let slots = match &s.slots {
            Some(v) => {
                let n = positive_int(cx, v, &f("slots"), syncscan_shm::MAX_SLOTS as i64)?;
                if n < syncscan_shm::MIN_SLOTS {
                    return Err(cx.err(
                        v.span(),
                        f("slots"),
                        format!("must be at least {}", syncscan_shm::MIN_SLOTS),
                    ));
                }
                n
            }
            None => default_slots,
        };
        let (source, kind) = match (&s.driver, &s.replay) {
            (Some(_), Some(r)) => {
                return Err(cx.err(
                    r.span(),
                    f("replay"),
                    "a sensor has either a driver or a replay file, not both",
                ))
            }
            (None, None) => return Err(cx.err(s.name.span(), f("driver"), "missing: give a driver or a replay file")),
            (Some(d), None) => {
                if let Some(k) = &s.kind {
                    return Err(cx.err(
                        k.span(),
                        f("kind"),
                        "only replayed sensors declare a kind (a driver knows its own)",
                    ));
                }
                if let Some(r) = &s.rate {
                    return Err(cx.err(r.span(), f("rate"), "only replayed sensors have a rate"));
                }
                let driver = d.get_ref();
                if drivers::find(driver).is_none() {
                    let known: Vec<&str> = drivers::REGISTRY.iter().map(|e| e.name).collect();
                    return Err(cx.err(
                        d.span(),
                        f("driver"),
                        format!("no driver {driver:?} in the registry (known: {})", known.join(", ")),
                    ));
                }
                let mut params = match &s.params {
                    Some(p) => {
                        serde_json::to_value(p.get_ref()).map_err(|e| cx.err(p.span(), f("params"), e.to_string()))?
                    }
                    None => serde_json::Value::Null,
                };
                // The stream's name is the pipeline's sensor name.
                if let serde_json::Value::Object(m) = &mut params {
                    if m.contains_key("name") {
                        let span = s.params.as_ref().map_or(s.name.span(), |p| p.span());
                        return Err(cx.err(
                            span,
                            f("params.name"),
                            "the stream is named by sensors.name, not params.name",
                        ));
                    }
                    m.insert("name".into(), serde_json::Value::String(name.clone()));
                } else {
                    params = serde_json::json!({ "name": name });
                }
                let d_built = drivers::create(
                    driver,
                    &DriverArgs {
                        id: 1,
                        params: &params,
                        world: world.as_ref(),
                    },
                )
                .map_err(|e| {
                    let span = s.params.as_ref().map_or(d.span(), |p| p.span());
                    cx.err(span, f("params"), e.to_string())
                })?;
                let kind = d_built.describe().kind;
                (
                    Source::Driver {
                        driver: driver.clone(),
                        params,
                    },
                    kind,
                )
            }
            (None, Some(r)) => {
                if let Some(p) = &s.params {
                    return Err(cx.err(p.span(), f("params"), "a replayed sensor has no driver parameters"));
                }
                let Some(k) = &s.kind else {
                    return Err(cx.err(
                        r.span(),
                        f("kind"),
                        "missing: a replayed sensor declares its kind (range, pose or image)",
                    ));
                };
                let kind = SensorKind::from_name(k.get_ref()).ok_or_else(|| {
                    cx.err(
                        k.span(),
                        f("kind"),
                        format!("unknown kind {:?} (range, pose or image)", k.get_ref()),
                    )
                })?;
                let rate = s.rate.as_ref().map_or(Ok(1.0), |v| {
                    let x = *v.get_ref();
                    if x.is_finite() && x > 0.0 {
                        Ok(x)
                    } else {
                        Err(cx.err(v.span(), f("rate"), "must be a positive number"))
                    }
                })?;
                let file = base.join(r.get_ref());
                if !file.is_file() {
                    return Err(cx.err(r.span(), f("replay"), format!("no such file {}", file.display())));
                }
                (Source::Replay { file, rate }, kind)
            }
        };
        sensors.push(Sensor {
            name: name.clone(),
            source,
            kind,
            slots,
        });
    }

    // Remote channels: `in` topics become streams.
    let mut remote = Vec::new();
    for (i, r) in raw.remote.iter().enumerate() {
        let f = |k: &str| format!("remote[{i}].{k}");
        let outbound = match r.direction.get_ref().as_str() {
            "out" => true,
            "in" => false,
            other => {
                return Err(cx.err(
                    r.direction.span(),
                    f("direction"),
                    format!("{other:?}: use \"out\" or \"in\""),
                ))
            }
        };
        if r.topics.get_ref().is_empty() {
            return Err(cx.err(r.topics.span(), f("topics"), "list at least one topic"));
        }
        let mut kinds = Vec::new();
        if outbound {
            if let Some(k) = &r.kinds {
                return Err(cx.err(k.span(), f("kinds"), "only `in` channels declare kinds"));
            }
            for (j, t) in r.topics.get_ref().iter().enumerate() {
                if !sensors.iter().any(|s| &s.name == t.get_ref()) {
                    return Err(cx.err(
                        t.span(),
                        format!("remote[{i}].topics[{j}]"),
                        format!("no sensor produces {:?}", t.get_ref()),
                    ));
                }
            }
        } else {
            let Some(k) = &r.kinds else {
                return Err(cx.err(
                    r.topics.span(),
                    f("kinds"),
                    "missing: an `in` channel declares the kind of each topic",
                ));
            };
            if k.get_ref().len() != r.topics.get_ref().len() {
                return Err(cx.err(k.span(), f("kinds"), "give one kind per topic"));
            }
            for (j, kk) in k.get_ref().iter().enumerate() {
                kinds.push(SensorKind::from_name(kk.get_ref()).ok_or_else(|| {
                    cx.err(
                        kk.span(),
                        format!("remote[{i}].kinds[{j}]"),
                        format!("unknown kind {:?} (range, pose or image)", kk.get_ref()),
                    )
                })?);
            }
            for (j, t) in r.topics.get_ref().iter().enumerate() {
                if !valid_name(t.get_ref()) {
                    return Err(cx.err(
                        t.span(),
                        format!("remote[{i}].topics[{j}]"),
                        "use 1-64 of [A-Za-z0-9_.-]",
                    ));
                }
                if sensors.iter().any(|s| &s.name == t.get_ref()) {
                    return Err(cx.err(
                        t.span(),
                        format!("remote[{i}].topics[{j}]"),
                        format!("{:?} is also a local sensor", t.get_ref()),
                    ));
                }
            }
        }
        if !outbound && r.connect.as_ref().is_none_or(|c| c.is_empty()) {
            return Err(cx.err(
                r.direction.span(),
                f("connect"),
                "missing: an `in` channel connects to a `bridge out`",
            ));
        }
        let config = match &r.config {
            Some(c) => {
                let p = base.join(c.get_ref());
                if !p.is_file() {
                    return Err(cx.err(c.span(), f("config"), format!("no such file {}", p.display())));
                }
                Some(p)
            }
            None => None,
        };
        remote.push(Remote {
            outbound,
            topics: r.topics.get_ref().iter().map(|t| t.get_ref().clone()).collect(),
            kinds,
            listen: r.listen.clone().unwrap_or_default(),
            connect: r.connect.clone().unwrap_or_default(),
            config,
        });
    }
    let mut streams: BTreeMap<String, SensorKind> = sensors.iter().map(|s| (s.name.clone(), s.kind)).collect();
    for r in remote.iter().filter(|r| !r.outbound) {
        streams.extend(r.topics.iter().cloned().zip(r.kinds.iter().copied()));
    }
    // ROS 2 bridges: `in` topics become streams; `out` may also publish a surface's mesh.
    let surface = raw.apps.iter().any(|a| a.node.get_ref() == "surface");
    let ros = ros::validate(cx, &raw.ros, &|s| streams.contains_key(s) || (s == "mesh" && surface))?;
    for r in ros.iter().filter(|r| !r.outbound) {
        streams.extend(r.topics.iter().map(|(s, _)| s.clone()).zip(r.kinds.iter().copied()));
    }

    // Applications.
    let mut apps: Vec<App> = Vec::new();
    for (i, a) in raw.apps.iter().enumerate() {
        let f = |k: &str| format!("apps[{i}].{k}");
        let name = a.name.get_ref();
        if !valid_name(name) {
            return Err(cx.err(a.name.span(), f("name"), "use 1-64 of [A-Za-z0-9_.-]"));
        }
        if apps.iter().any(|o| &o.name == name) || name == "bridge" || name == "record" {
            return Err(cx.err(
                a.name.span(),
                f("name"),
                format!("{name:?} is taken (app names are unique; bridge and record are reserved)"),
            ));
        }
        let node = NodeKind::parse(a.node.get_ref()).ok_or_else(|| {
            cx.err(
                a.node.span(),
                f("node"),
                format!(
                    "unknown node {:?} (surface, explore, recognize or view)",
                    a.node.get_ref()
                ),
            )
        })?;
        let mut inputs = Vec::new();
        for (j, inp) in a.inputs.get_ref().iter().enumerate() {
            let fi = |k: &str| format!("apps[{i}].inputs[{j}].{k}");
            let topic = inp.topic.get_ref();
            let Some(kind) = streams.get(topic).copied() else {
                let known: Vec<&str> = streams.keys().map(String::as_str).collect();
                return Err(cx.err(
                    inp.topic.span(),
                    fi("topic"),
                    format!("no sensor produces {topic:?} (streams: {})", known.join(", ")),
                ));
            };
            let pattern: Pattern = inp
                .pattern
                .get_ref()
                .parse()
                .map_err(|e: String| cx.err(inp.pattern.span(), fi("pattern"), e))?;
            let ok = node.accepts(kind);
            if !ok.contains(&pattern) {
                let msg = if ok.is_empty() {
                    format!("the {} node does not read {} streams", node.name(), kind.name())
                } else {
                    let names: Vec<&str> = ok.iter().map(|p| p.name()).collect();
                    format!(
                        "the {} node reads {} streams with {} (not {})",
                        node.name(),
                        kind.name(),
                        names.join(" or "),
                        pattern.name()
                    )
                };
                return Err(cx.err(inp.pattern.span(), fi("pattern"), msg));
            }
            if inputs.iter().any(|x: &Input| &x.topic == topic) {
                return Err(cx.err(inp.topic.span(), fi("topic"), format!("{topic:?} is an input twice")));
            }
            inputs.push(Input {
                topic: topic.clone(),
                pattern,
                kind,
            });
        }
        let count = |k: SensorKind| inputs.iter().filter(|x| x.kind == k).count();
        let need = |cond: bool, what: &str| {
            if cond {
                Ok(())
            } else {
                Err(cx.err(
                    a.inputs.span(),
                    f("inputs"),
                    format!("the {} node needs {what}", node.name()),
                ))
            }
        };
        match node {
            NodeKind::Surface => {
                need(count(SensorKind::Range) >= 1, "at least one range input")?;
                need(count(SensorKind::Pose) == 1, "exactly one pose input")?;
                need(count(SensorKind::Image) <= 1, "at most one camera input")?;
            }
            NodeKind::Explore | NodeKind::Recognize => {
                need(count(SensorKind::Range) == 1, "exactly one range input")?;
                need(count(SensorKind::Pose) == 1, "exactly one pose input")?;
            }
            NodeKind::View => need(!inputs.is_empty(), "at least one input")?,
        }
        let float = |v: &Option<S<f64>>, k: &str, d: f64, lo: f64, hi: f64| -> Result<f64, ConfigError> {
            match v {
                None => Ok(d),
                Some(v) => {
                    let x = *v.get_ref();
                    if x.is_finite() && x >= lo && x <= hi {
                        Ok(x)
                    } else {
                        Err(cx.err(v.span(), f(k), format!("must lie in [{lo}, {hi}], got {x}")))
                    }
                }
            }
        };
        let only = |v: bool, span: Option<Range<usize>>, k: &str, nodes: &str| match (v, span) {
            (false, Some(s)) => Err(cx.err(s, f(k), format!("applies to {nodes} nodes only"))),
            _ => Ok(()),
        };
        only(
            node == NodeKind::Surface,
            a.voxel_mm.as_ref().map(|v| v.span()),
            "voxel_mm",
            "surface",
        )?;
        only(
            node == NodeKind::Explore,
            a.resolution_mm.as_ref().map(|v| v.span()),
            "resolution_mm",
            "explore",
        )?;
        let voxel_mm = float(&a.voxel_mm, "voxel_mm", 4.0, 0.5, 100.0)?;
        let resolution_mm = float(&a.resolution_mm, "resolution_mm", 20.0, 5.0, 500.0)?;
        let interval_ms = match &a.interval_ms {
            Some(v) => positive_int(cx, v, &f("interval_ms"), 60_000)? as u64,
            None => match node {
                NodeKind::View => 200,
                NodeKind::Explore | NodeKind::Recognize => 500,
                NodeKind::Surface => 50,
            },
        };
        let restarts = match &a.restarts {
            Some(v) if *v.get_ref() == 0 => 0,
            Some(v) => positive_int(cx, v, &f("restarts"), 100)?,
            None => 3,
        };
        apps.push(App {
            name: name.clone(),
            node,
            inputs,
            voxel_mm,
            resolution_mm,
            interval_ms,
            restarts,
        });
    }

    let record = match &raw.record {
        Some(r) => {
            let topics = match &r.topics {
                Some(ts) => {
                    let mut out = Vec::new();
                    for (j, t) in ts.get_ref().iter().enumerate() {
                        if !streams.contains_key(t.get_ref()) {
                            return Err(cx.err(
                                t.span(),
                                format!("record.topics[{j}]"),
                                format!("no sensor produces {:?}", t.get_ref()),
                            ));
                        }
                        out.push(t.get_ref().clone());
                    }
                    if out.is_empty() {
                        return Err(cx.err(
                            ts.span(),
                            "record.topics",
                            "list at least one topic (or leave it out to record every sensor)",
                        ));
                    }
                    out
                }
                None => streams.keys().cloned().collect(),
            };
            if !r.out.get_ref().ends_with(".mcap") {
                return Err(cx.err(r.out.span(), "record.out", "the recording is an .mcap file"));
            }
            let format = match &r.format {
                None => RecordFormat::Mcap,
                Some(f) => RecordFormat::from_name(f.get_ref()).ok_or_else(|| {
                    cx.err(
                        f.span(),
                        "record.format",
                        format!(
                            "unknown format {:?} (one of {})",
                            f.get_ref(),
                            RecordFormat::NAMES.join(", ")
                        ),
                    )
                })?,
            };
            Some(RecordSpec {
                out: PathBuf::from(r.out.get_ref()),
                topics,
                format,
            })
        }
        None => None,
    };
    let live = match &raw.live {
        Some(l) => {
            if l.addr.get_ref().parse::<std::net::SocketAddr>().is_err() {
                return Err(cx.err(
                    l.addr.span(),
                    "live.addr",
                    format!("{:?} is not HOST:PORT (e.g. 127.0.0.1:8765)", l.addr.get_ref()),
                ));
            }
            if record.is_none() {
                return Err(cx.err(
                    l.addr.span(),
                    "live",
                    "the live view is served by the recorder: add a [record] section",
                ));
            }
            Some(l.addr.get_ref().clone())
        }
        None => None,
    };
    let (report, report_model) = match &raw.report {
        Some(r) => {
            if !r.out.get_ref().ends_with(".html") {
                return Err(cx.err(r.out.span(), "report.out", "the report is an .html file"));
            }
            let model = match &r.model {
                Some(m) => {
                    if !apps.iter().any(|a| a.node == NodeKind::Surface) {
                        return Err(cx.err(m.span(), "report.model", "no surface app makes a model"));
                    }
                    Some(PathBuf::from(m.get_ref()))
                }
                None => apps
                    .iter()
                    .any(|a| a.node == NodeKind::Surface)
                    .then(|| PathBuf::from("model.ply")),
            };
            (Some(PathBuf::from(r.out.get_ref())), model)
        }
        None => (None, None),
    };
    if sensors.is_empty() && remote.iter().all(|r| r.outbound) && ros.iter().all(|r| r.outbound) {
        return Err(cx.err(
            0..0,
            "sensors",
            "the pipeline has no sensor and no `in` channel: nothing would run",
        ));
    }
    Ok(Pipeline {
        file: cx.file.to_owned(),
        name,
        prefix: meta
            .as_ref()
            .and_then(|m| m.prefix.as_ref())
            .map(|p| p.get_ref().clone()),
        seconds,
        warmup,
        scene,
        motion,
        seed,
        mesh_capacity,
        trust_uids,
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
pub const MODELLER_TOML: &str = include_str!("../../../examples/modeller.toml");

#[cfg(test)]
mod tests;
