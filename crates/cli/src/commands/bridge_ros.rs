//! `syncscan bridge ros out|in`: Multi-Buffer streams as live ROS 2 topics over rmw_zenoh, and
//! ROS 2 topics into Multi-Buffer streams (glue over `syncscan-roszenoh`).
//!
//! Both sides join Zenoh as a peer connected to the given endpoints (rmw_zenoh's default is a
//! router on `tcp/localhost:7447`), run until SIGINT/SIGTERM or `--seconds`, and print one JSON
//! document on exit with `--json`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use syncscan_net::{Mode, NetConfig};
use syncscan_roszenoh::zenoh::{self, Wait};
use syncscan_roszenoh::{InTopic, NodeOptions, OutStream, RosBridgeIn, RosBridgeOut, RosInOptions, RosOutOptions};

/// Arguments of `syncscan bridge ros`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which direction.
    #[command(subcommand)]
    pub side: Side,
}

/// The two directions.
#[derive(Debug, clap::Subcommand)]
pub enum Side {
    /// Publish Multi-Buffer streams as ROS 2 topics (PointCloud2, Image, CameraInfo,
    /// PoseStamped, /tf, /tf_static, Imu, NavSatFix, the mesh as Marker).
    Out(OutArgs),
    /// Write ROS 2 topics into Multi-Buffer streams with their SensorInfo (PoseStamped,
    /// PointCloud2, LaserScan, Image, Imu, NavSatFix); the type is discovered from the
    /// publishers' tokens.
    In(InArgs),
}

/// Flags of both directions.
#[derive(Debug, clap::Args)]
pub struct Common {
    /// Zenoh endpoint to connect to (repeatable; retried until it answers), e.g. the ROS 2
    /// machine's `rmw_zenohd` router.
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/localhost:7447")]
    pub connect: Vec<String>,
    /// Endpoint to listen on as well (repeatable; default none: the bridge is then a Zenoh
    /// client of the endpoints it connects to, else a peer).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Zenoh JSON5 configuration file (TLS, access control, ...).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// `ROS_DOMAIN_ID`.
    #[arg(long, default_value_t = 0)]
    pub domain: u32,
    /// The ROS 2 node name.
    #[arg(long, default_value = "syncscan")]
    pub node: String,
    /// The node's namespace.
    #[arg(long, default_value = "/")]
    pub namespace: String,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long, value_name = "SECS")]
    pub seconds: Option<f64>,
    /// Print one JSON document with the topics and counters on stdout at exit.
    #[arg(long)]
    pub json: bool,
    /// Unix ns of global time 0 (set by `syncscan run`); out: default estimated from arrivals,
    /// in: default 0 (the global clock is the Unix clock).
    #[arg(long, value_name = "NS", allow_hyphen_values = true)]
    pub epoch_ns: Option<i64>,
}

/// Arguments of `syncscan bridge ros out`.
#[derive(Debug, clap::Args)]
pub struct OutArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// Streams, each `TOPIC[:ROS_NAME]` (the Multi-Buffer topic, and its ROS topic; default the
    /// name `rosbag export` gives it).
    #[arg(required = true, value_name = "TOPIC[:ROS_NAME]")]
    pub topics: Vec<String>,
    /// Read this topic with a latest reader and publish it best effort (repeatable).
    #[arg(long, value_name = "TOPIC")]
    pub latest: Vec<String>,
    /// Owners to trust.
    #[command(flatten)]
    pub trust: super::readers::TrustFlags,
}

/// Arguments of `syncscan bridge ros in`.
#[derive(Debug, clap::Args)]
pub struct InArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// Topics, each `ROS_TOPIC=STREAM` (the ROS topic and the Multi-Buffer topic to write).
    #[arg(required = true, value_name = "ROS_TOPIC=STREAM")]
    pub topics: Vec<String>,
    /// Slots of each stream's buffer.
    #[arg(long, default_value_t = 16)]
    pub slots: u32,
    /// Points a point cloud stream's slots hold at least (default: twice the first cloud's);
    /// a larger cloud is dropped whole and counted as `too_large`.
    #[arg(long, value_name = "N", default_value_t = 0)]
    pub max_points: u32,
}

/// The JSON document of `bridge ros in --json`.
#[derive(Debug, serde::Serialize)]
struct InReportDoc {
    zid: String,
    node: String,
    malformed_tokens: u64,
    topics: Vec<syncscan_roszenoh::InReport>,
    tf_static: syncscan_roszenoh::InReport,
}

/// The JSON document of `bridge ros out --json`.
#[derive(Debug, serde::Serialize)]
struct OutReport {
    zid: String,
    node: String,
    topics: Vec<syncscan_roszenoh::TopicReport>,
    streams: Vec<syncscan_roszenoh::StreamReport>,
}

/// Runs `syncscan bridge ros`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.side {
        Side::Out(a) => run_out(a),
        Side::In(a) => run_in(a),
    }
}

/// The Zenoh session of either side.
fn open_session(c: &Common) -> anyhow::Result<zenoh::Session> {
    // Without a listen endpoint the bridge is a client of what it connects to (rmw_zenoh's
    // router): all its traffic goes through it. With one, it is a peer that ROS 2 nodes (peers
    // listening on `tcp/localhost:0`, rmw_zenoh's default) can connect to directly.
    let mode = if c.listen.is_empty() { Mode::Client } else { Mode::Peer };
    let mut net = NetConfig::new().mode(mode);
    if let Some(f) = &c.config {
        net = net.config_file(f);
    }
    for e in &c.connect {
        net = net.connect(e);
    }
    for e in &c.listen {
        net = net.listen(e);
    }
    let cfg = net.to_zenoh()?;
    zenoh::open(cfg)
        .wait()
        .map_err(|e| anyhow::anyhow!("open the Zenoh session: {e}"))
}

fn node_options(c: &Common) -> NodeOptions {
    NodeOptions {
        domain: c.domain,
        namespace: c.namespace.clone(),
        name: c.node.clone(),
    }
}

fn run_out(a: OutArgs) -> anyhow::Result<()> {
    let trust = a.trust.apply()?;
    let streams: Vec<OutStream> = a
        .topics
        .iter()
        .map(|t| {
            let s = OutStream::parse(t, false);
            let latest = a.latest.contains(&s.topic);
            OutStream { latest, ..s }
        })
        .collect();
    for l in &a.latest {
        anyhow::ensure!(
            streams.iter().any(|s| &s.topic == l),
            "--latest {l}: not one of the topics given"
        );
    }
    let session = open_session(&a.common)?;
    let zid = session.zid().to_string();
    let bridge = RosBridgeOut::start(
        session.clone(),
        RosOutOptions {
            node: node_options(&a.common),
            streams,
            trust,
            epoch_ns: a.common.epoch_ns,
        },
    )
    .context("start bridge ros out")?;
    eprintln!(
        "bridge ros out {zid}: node {} on domain {}, connecting to {:?}",
        bridge.node().qualify(&a.common.node),
        a.common.domain,
        a.common.connect
    );
    wait(a.common.seconds)?;
    let report = OutReport {
        zid,
        node: bridge.node().qualify(&a.common.node),
        topics: bridge.topics(),
        streams: bridge.streams(),
    };
    bridge.shutdown();
    let _ = session.close().wait();
    if a.common.json {
        println!("{}", serde_json::to_string(&report)?);
    }
    Ok(())
}

fn run_in(a: InArgs) -> anyhow::Result<()> {
    let topics = a
        .topics
        .iter()
        .map(|t| InTopic::parse(t).map_err(anyhow::Error::msg))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let session = open_session(&a.common)?;
    let zid = session.zid().to_string();
    let bridge = RosBridgeIn::start(
        session.clone(),
        RosInOptions {
            node: node_options(&a.common),
            topics,
            slots: a.slots,
            epoch_ns: a.common.epoch_ns.unwrap_or(0),
            max_points: a.max_points,
            ..RosInOptions::default()
        },
    )
    .context("start bridge ros in")?;
    eprintln!(
        "bridge ros in {zid}: node {} on domain {}, connecting to {:?}",
        bridge.node().qualify(&a.common.node),
        a.common.domain,
        a.common.connect
    );
    wait(a.common.seconds)?;
    let report = InReportDoc {
        zid,
        node: bridge.node().qualify(&a.common.node),
        malformed_tokens: bridge.malformed_tokens(),
        topics: bridge.topics(),
        tf_static: bridge.tf_static(),
    };
    bridge.shutdown();
    let _ = session.close().wait();
    if a.common.json {
        println!("{}", serde_json::to_string(&report)?);
    }
    Ok(())
}

/// Waits for SIGINT/SIGTERM or `seconds`.
fn wait(seconds: Option<f64>) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    let end = seconds.map(|s| Instant::now() + Duration::from_secs_f64(s.max(0.0)));
    while !stop.load(Ordering::Relaxed) && end.is_none_or(|e| Instant::now() < e) {
        std::thread::sleep(Duration::from_millis(20));
    }
    Ok(())
}
