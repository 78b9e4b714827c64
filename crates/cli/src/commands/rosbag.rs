//! `syncscan rosbag info|dump|play`: ROS 1 bags, ROS 2 bags (sqlite3 / MCAP, zstd) and bare
//! ROS 2 MCAP files: a summary, the decoded messages as JSON lines, or the bag played into
//! Multi-Buffer streams as sensors.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{bail, Context};
use serde_json::{json, Value};
use syncscan_rosbag::msg::{AnyMessage, Header, Pose, Quaternion, Vector3};
use syncscan_rosbag::Bag;
use syncscan_sensors::ros::{PlayOptions, PlaySink, Player, StampMode};

/// Arguments of `syncscan rosbag`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    pub command: Cmd,
}

/// The `rosbag` subcommands.
#[derive(Debug, clap::Subcommand)]
pub enum Cmd {
    /// Format, duration and per-topic type and message count.
    Info(InfoArgs),
    /// Every message decoded, one JSON object per line (topic, type, times, values).
    Dump(DumpArgs),
    /// Play mapped topics into Multi-Buffer streams `<prefix>.<stream>` with their SensorInfo.
    #[command(after_help = "Examples:
  syncscan rosbag play scans.bag --topics /scan=lms --fast --json
  syncscan rosbag play tf_bag/ --topics /tf=base --parent odom --child base_link
Mapping: LaserScan -> 1 x N polar range image; PointCloud2 -> point batch (x, y, z, and
intensity when the cloud has it);
depth Image (16UC1 mm, 32FC1 m) + CameraInfo -> pinhole z-depth range image; rgb8 / bgr8 /
mono8 / mono16 Image -> image; VelodyneScan -> 16 x columns range image; PoseStamped,
Odometry, TFMessage (--parent/--child, chains composed) -> poses; Imu -> imu entries;
NavSatFix -> gnss_fix entries. Unknown types are listed as skipped.")]
    Play(PlayArgs),
    /// A syncscan recording as a ROS 2 bag directory (metadata.yaml + MCAP, ros2msg / cdr):
    /// point clouds, images, tf, poses, the mesh as markers.
    Export(crate::commands::rosbag_export::Args),
}

/// Arguments of `rosbag info`.
#[derive(Debug, clap::Args)]
pub struct InfoArgs {
    /// A `.bag`, a ROS 2 bag directory (or its metadata.yaml), a `.mcap` or a `.db3`.
    pub file: String,
    /// Print `{"format", "duration_s", "topics": [{"topic", "type", "messages"}]}`.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `rosbag dump`.
#[derive(Debug, clap::Args)]
pub struct DumpArgs {
    /// The bag.
    pub file: String,
    /// Only these topics (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Stop after this many messages.
    #[arg(long)]
    pub limit: Option<u64>,
}

/// Arguments of `rosbag play`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// The bag.
    pub file: String,
    /// Topics to play as `TOPIC=STREAM`, comma-separated (default: every mapped topic, streams
    /// named after the topics).
    #[arg(long, value_delimiter = ',')]
    pub topics: Vec<String>,
    /// Topic prefix of the Multi-Buffers.
    #[arg(long, default_value = "bag")]
    pub prefix: String,
    /// Record-time speed-up.
    #[arg(long, default_value_t = 1.0, conflicts_with = "fast")]
    pub rate: f64,
    /// As fast as possible.
    #[arg(long)]
    pub fast: bool,
    /// Stamps: `clock` (header.stamp through a clock stamper against the record time), `header`
    /// or `record` (as is).
    #[arg(long, default_value = "clock")]
    pub stamps: String,
    /// tf: the parent frame of the pose stream.
    #[arg(long)]
    pub parent: Option<String>,
    /// tf: the child frame of the pose stream.
    #[arg(long)]
    pub child: Option<String>,
    /// Slots of each Multi-Buffer.
    #[arg(long, default_value_t = 16)]
    pub slots: u32,
    /// Velodyne: azimuth bins per revolution.
    #[arg(long, default_value_t = 1800)]
    pub columns: u32,
    /// Print `{"streams": [{"topic", "stream", "type", "kind", "messages", "published",
    /// "skipped", "points"}]}`.
    #[arg(long)]
    pub json: bool,
}

/// Runs `syncscan rosbag`.
pub fn run(a: Args) -> anyhow::Result<()> {
    match a.command {
        Cmd::Info(a) => info(a),
        Cmd::Dump(a) => dump(a),
        Cmd::Play(a) => play(a),
        Cmd::Export(a) => crate::commands::rosbag_export::run(&a),
    }
}

fn info(a: InfoArgs) -> anyhow::Result<()> {
    let bag = Bag::open(&a.file)?;
    let info = bag.info();
    if a.json {
        println!("{}", serde_json::to_string(&info)?);
        return Ok(());
    }
    println!(
        "{}: {} bag, {:.3} s, {} messages",
        a.file, info.format, info.duration_s, info.messages
    );
    let w = info.topics.iter().map(|t| t.topic.len()).max().unwrap_or(5).max(5);
    let tw = info.topics.iter().map(|t| t.msgtype.len()).max().unwrap_or(4).max(4);
    println!("{:<w$}  {:<tw$}  {:>9}", "topic", "type", "messages");
    for t in &info.topics {
        println!("{:<w$}  {:<tw$}  {:>9}", t.topic, t.msgtype, t.messages);
    }
    Ok(())
}

fn v3(v: &Vector3) -> Value {
    json!([v.x, v.y, v.z])
}

fn q(v: &Quaternion) -> Value {
    json!([v.x, v.y, v.z, v.w])
}

fn pose(p: &Pose) -> Value {
    json!({"position": [p.position.x, p.position.y, p.position.z], "orientation": q(&p.orientation)})
}

fn header(h: &Header<'_>) -> Value {
    json!({"stamp_ns": h.stamp.as_nanos(), "frame_id": h.frame_id})
}

fn byte_sum(b: &[u8]) -> u64 {
    b.iter().map(|&x| u64::from(x)).sum()
}

/// The JSON form of a decoded message (`rosbag dump`): every field, except that big byte arrays
/// are given by length and byte sum.
pub fn message_json(m: &AnyMessage<'_>) -> Value {
    match m {
        AnyMessage::Header(h) => header(h),
        AnyMessage::LaserScan(s) => json!({
            "header": header(&s.header), "angle_min": s.angle_min, "angle_max": s.angle_max,
            "angle_increment": s.angle_increment, "time_increment": s.time_increment,
            "scan_time": s.scan_time, "range_min": s.range_min, "range_max": s.range_max,
            "ranges": s.ranges.iter().map(|&r| if r.is_finite() { json!(r) } else { json!(r.to_string()) }).collect::<Vec<_>>(),
            "intensities": s.intensities,
        }),
        AnyMessage::PointCloud2(c) => json!({
            "header": header(&c.header), "height": c.height, "width": c.width,
            "fields": c.fields.iter().map(|f| json!({"name": f.name, "offset": f.offset, "datatype": f.datatype, "count": f.count})).collect::<Vec<_>>(),
            "is_bigendian": c.is_bigendian, "point_step": c.point_step, "row_step": c.row_step,
            "data_len": c.data.len(), "data_sum": byte_sum(&c.data), "is_dense": c.is_dense,
        }),
        AnyMessage::Image(i) => json!({
            "header": header(&i.header), "height": i.height, "width": i.width, "encoding": i.encoding,
            "is_bigendian": i.is_bigendian, "step": i.step, "data_len": i.data.len(), "data_sum": byte_sum(&i.data),
        }),
        AnyMessage::CameraInfo(c) => json!({
            "header": header(&c.header), "height": c.height, "width": c.width,
            "distortion_model": c.distortion_model, "d": c.d, "k": c.k, "r": c.r, "p": c.p.to_vec(),
            "binning_x": c.binning_x, "binning_y": c.binning_y,
        }),
        AnyMessage::Imu(i) => json!({
            "header": header(&i.header), "orientation": q(&i.orientation),
            "angular_velocity": v3(&i.angular_velocity), "linear_acceleration": v3(&i.linear_acceleration),
        }),
        AnyMessage::NavSatFix(f) => json!({
            "header": header(&f.header), "status": f.status.status, "service": f.status.service,
            "latitude": f.latitude, "longitude": f.longitude, "altitude": f.altitude,
            "position_covariance": f.position_covariance, "position_covariance_type": f.position_covariance_type,
        }),
        AnyMessage::PoseStamped(p) => json!({"header": header(&p.header), "pose": pose(&p.pose)}),
        AnyMessage::TransformStamped(t) => json!({
            "header": header(&t.header), "child_frame_id": t.child_frame_id,
            "translation": v3(&t.transform.translation), "rotation": q(&t.transform.rotation),
        }),
        AnyMessage::Odometry(o) => json!({
            "header": header(&o.header), "child_frame_id": o.child_frame_id, "pose": pose(&o.pose.pose),
            "twist_linear": v3(&o.twist.twist.linear), "twist_angular": v3(&o.twist.twist.angular),
        }),
        AnyMessage::TfMessage(tf) => json!({"transforms": tf.transforms.iter().map(|t| json!({
            "header": header(&t.header), "child_frame_id": t.child_frame_id,
            "translation": v3(&t.transform.translation), "rotation": q(&t.transform.rotation),
        })).collect::<Vec<_>>()}),
        AnyMessage::VelodyneScan(v) => json!({
            "header": header(&v.header), "packets": v.packets.len(),
            "data_sum": v.packets.iter().map(|p| byte_sum(&p.data)).sum::<u64>(),
        }),
        other => json!({"type": other.type_name()}),
    }
}

fn dump(a: DumpArgs) -> anyhow::Result<()> {
    use std::io::Write;
    let bag = Bag::open(&a.file)?;
    let out = std::io::stdout();
    let mut out = std::io::BufWriter::new(out.lock());
    let mut n = 0u64;
    for m in bag.messages() {
        if a.limit.is_some_and(|l| n >= l) {
            break;
        }
        let m = m?;
        let c = &bag.connections()[m.conn];
        if !a.topics.is_empty() && !a.topics.contains(&c.topic) {
            continue;
        }
        let msg = match bag.decode(&m) {
            Ok(Some(msg)) => message_json(&msg),
            Ok(None) => Value::Null,
            Err(e) => json!({"error": e.to_string()}),
        };
        let line =
            json!({"index": m.index, "topic": c.topic, "type": c.msgtype, "log_time_ns": m.log_time, "msg": msg});
        writeln!(out, "{line}")?;
        n += 1;
    }
    out.flush()?;
    Ok(())
}

fn play(a: PlayArgs) -> anyhow::Result<()> {
    let bag = Bag::open(&a.file)?;
    let mut topics = Vec::new();
    for t in &a.topics {
        let Some((topic, stream)) = t.split_once('=') else {
            bail!("--topics {t:?}: TOPIC=STREAM expected");
        };
        if stream.is_empty() || !stream.chars().all(|c| c.is_ascii_alphanumeric() || "_.-".contains(c)) {
            bail!("--topics {t:?}: the stream name must be [A-Za-z0-9_.-]+");
        }
        topics.push((topic.to_string(), stream.to_string()));
    }
    if !(a.rate.is_finite() && a.rate > 0.0) {
        bail!("--rate must be positive");
    }
    let opts = PlayOptions {
        topics,
        rate: (!a.fast).then_some(a.rate),
        stamps: a.stamps.parse::<StampMode>().map_err(anyhow::Error::msg)?,
        parent: a.parent,
        child: a.child,
        velodyne_columns: a.columns,
        first_id: 1,
        sink: PlaySink::Shm {
            prefix: a.prefix.clone(),
            slots: a.slots,
        },
        ..PlayOptions::default()
    };
    let player = Player::open(&bag, opts).context("rosbag play")?;
    let stop = Arc::new(AtomicBool::new(false));
    let _ = signal_hook::flag::register(signal_hook::consts::SIGINT, stop.clone());
    let _ = signal_hook::flag::register(signal_hook::consts::SIGTERM, stop.clone());
    let t0 = std::time::Instant::now();
    let (reports, error) = player.run(Some(&stop));
    let secs = t0.elapsed().as_secs_f64();
    if a.json {
        println!(
            "{}",
            json!({"streams": reports, "seconds": secs, "error": error.as_ref().map(|e| e.to_string())})
        );
    } else {
        for r in &reports {
            let note = r.note.as_deref().map(|n| format!("  ({n})")).unwrap_or_default();
            println!(
                "{:<24} {:<32} -> {:<20} {:<7} {:>7} msgs {:>7} published {:>6} skipped {:>10} points{note}",
                r.topic,
                r.msgtype,
                if r.stream.is_empty() {
                    "-".to_string()
                } else {
                    format!("{}.{}", a.prefix, r.stream)
                },
                r.kind,
                r.messages,
                r.published,
                r.skipped,
                r.points
            );
        }
    }
    if let Some(e) = error {
        bail!("the bag ended early: {e}");
    }
    Ok(())
}
