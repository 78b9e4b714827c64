//! `syncscan bridge out|in`: remote channels over Zenoh (glue over `syncscan-net`).
//!
//! Both sides run until SIGINT/SIGTERM or `--seconds`, then close cleanly (local readers of
//! `bridge in` see their buffers closed, not a dead writer). `--stats` is rewritten
//! atomically every `--stats-interval` with the same JSON document that `--json` prints at the
//! end.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use syncscan_net::{BridgeInOptions, BridgeOutOptions, InCounters, KeySpace, NetConfig, OutCounters};

/// Arguments of `syncscan bridge`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which side.
    #[command(subcommand)]
    pub side: Side,
}

/// The two sides of a remote channel.
#[derive(Debug, clap::Subcommand)]
pub enum Side {
    /// Publish local Multi-Buffers on Zenoh (key `syncscan/<topic>`).
    Out(OutArgs),
    /// Write remote topics into local Multi-Buffers of the same names.
    In(InArgs),
    /// Live ROS 2 topics over rmw_zenoh (`bridge ros out`: streams as ROS 2 topics; `bridge ros
    /// in`: ROS 2 topics as streams).
    Ros(super::bridge_ros::Args),
}

/// Flags shared by both sides.
#[derive(Debug, clap::Args)]
pub struct Common {
    /// Topics, comma-separated, each `NAME`, `NAME:fifo` (every entry, reliable; the default)
    /// or `NAME:latest` (newest entry, best-effort, dropped rather than queued).
    #[arg(long, required = true)]
    pub topics: String,
    /// Zenoh JSON5 configuration file (TLS, access control, ...); mode, endpoints and
    /// scouting given here override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Key prefix on Zenoh.
    #[arg(long, default_value = syncscan_net::keys::DEFAULT_PREFIX)]
    pub key_prefix: String,
    /// Join as a Zenoh client instead of a peer.
    #[arg(long)]
    pub client: bool,
    /// Enable multicast scouting (off by default: explicit endpoints only).
    #[arg(long)]
    pub multicast_scouting: bool,
    /// Stop after this many seconds (default: run until SIGINT/SIGTERM).
    #[arg(long, value_name = "SECS", alias = "duration")]
    pub seconds: Option<f64>,
    /// Rewrite this file with the JSON statistics every `--stats-interval`.
    #[arg(long, value_name = "PATH", alias = "stats-file")]
    pub stats: Option<PathBuf>,
    /// Seconds between statistics updates (file and, without --json, stderr).
    #[arg(long, default_value_t = 1.0, value_name = "SECS")]
    pub stats_interval: f64,
    /// Print one JSON document with the final statistics on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `syncscan bridge out`.
#[derive(Debug, clap::Args)]
pub struct OutArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// Endpoint to listen on (repeatable): tcp/HOST:PORT, tls/HOST:PORT, udp/HOST:PORT,
    /// unixsock-stream/PATH. Default tcp/0.0.0.0:7447 unless the config file has one.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Endpoint to connect to as well (repeatable), e.g. a router.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Busy-poll the local buffers instead of sleeping (lower latency, one core per topic).
    #[arg(long)]
    pub spin: bool,
    /// Spill bound of the local fifo readers in MiB: how far the link may lag before entries
    /// are lost (and counted).
    #[arg(long, default_value_t = 256, value_name = "MIB")]
    pub spill_limit_mib: usize,
    /// Owners to trust.
    #[command(flatten)]
    pub trust: super::readers::TrustFlags,
    /// This process's component name in a run: its fifo readers are then named
    /// `<component>/<stream>` and, restarted after a crash, continue after the last entry
    /// forwarded (what was overwritten meanwhile is counted lost), like the recorder's.
    #[arg(long, value_name = "NAME")]
    pub component: Option<String>,
}

/// Arguments of `syncscan bridge in`.
#[derive(Debug, clap::Args)]
pub struct InArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// Endpoint of the `bridge out` to connect to (repeatable; retried until it answers).
    #[arg(long, value_name = "ENDPOINT", required = true)]
    pub connect: Vec<String>,
    /// Endpoint to listen on as well (repeatable; default none).
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Prefix of the local buffer names (`remote-` writes topic `scan` into `remote-scan`).
    #[arg(long, default_value = "")]
    pub local_prefix: String,
    /// Slot count of the local buffers (default: the source buffer's).
    #[arg(long)]
    pub slots: Option<u32>,
    /// Slot capacity of the local buffers in bytes (default: the source buffer's).
    #[arg(long)]
    pub capacity: Option<usize>,
    /// The largest local buffer a remote stream description may ask for, in bytes (slots x
    /// slot capacity); a larger one is rejected, naming the stream and the size.
    #[arg(long, value_name = "BYTES", default_value_t = syncscan_net::DEFAULT_MAX_SEGMENT_BYTES)]
    pub max_segment_bytes: u64,
}

/// The JSON document of `syncscan bridge out --json`.
#[derive(Debug, serde::Serialize)]
struct OutReport<'a> {
    side: &'static str,
    zid: &'a str,
    topics: Vec<OutCounters>,
}

/// The JSON document of `syncscan bridge in --json`.
#[derive(Debug, serde::Serialize)]
struct InReport<'a> {
    side: &'static str,
    zid: &'a str,
    ready: bool,
    topics: Vec<InCounters>,
}

/// Runs `syncscan bridge`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.side {
        Side::Out(a) => run_out(a),
        Side::In(a) => run_in(a),
        Side::Ros(a) => super::bridge_ros::run(a),
    }
}

fn net_config(common: &Common, listen: &[String], connect: &[String]) -> NetConfig {
    let mut net = NetConfig::new().multicast_scouting(common.multicast_scouting);
    if common.client {
        net = net.mode(syncscan_net::Mode::Client);
    }
    if let Some(f) = &common.config {
        net = net.config_file(f);
    }
    for e in listen {
        net = net.listen(e);
    }
    for e in connect {
        net = net.connect(e);
    }
    net
}

fn run_out(a: OutArgs) -> anyhow::Result<()> {
    a.trust.apply()?;
    syncscan_shm::set_component_name(a.component.as_deref());
    let topics = syncscan_net::parse_topics(&a.common.topics)?;
    let mut listen = a.listen.clone();
    if listen.is_empty() && a.common.config.is_none() {
        listen.push("tcp/0.0.0.0:7447".into());
    }
    let net = net_config(&a.common, &listen, &a.connect);
    let mut opts = BridgeOutOptions::new(net, topics)
        .keys(KeySpace::new(&a.common.key_prefix)?)
        .spill_limit(a.spill_limit_mib << 20);
    if a.spin {
        opts = opts.wait_mode(syncscan_shm::WaitMode::Spin);
    }
    let bridge = opts.start().context("start bridge out")?;
    let zid = bridge.zid();
    eprintln!("bridge out {zid}: listening on {listen:?}, topics {}", a.common.topics);
    let report = || -> anyhow::Result<String> {
        Ok(serde_json::to_string(&OutReport {
            side: "out",
            zid: &zid,
            topics: bridge.stats(),
        })?)
    };
    supervise(&a.common, report)?;
    bridge.shutdown();
    Ok(())
}

fn run_in(a: InArgs) -> anyhow::Result<()> {
    let topics = syncscan_net::parse_topics(&a.common.topics)?;
    let net = net_config(&a.common, &a.listen, &a.connect);
    let mut opts = BridgeInOptions::new(net, topics)
        .keys(KeySpace::new(&a.common.key_prefix)?)
        .local_prefix(a.local_prefix.clone())
        .max_segment_bytes(a.max_segment_bytes);
    if let Some(s) = a.slots {
        opts = opts.slots(s);
    }
    if let Some(c) = a.capacity {
        opts = opts.capacity(c);
    }
    let bridge = opts.start().context("start bridge in")?;
    let zid = bridge.zid();
    eprintln!(
        "bridge in {zid}: connecting to {:?}, topics {}",
        a.connect, a.common.topics
    );
    let report = || -> anyhow::Result<String> {
        Ok(serde_json::to_string(&InReport {
            side: "in",
            zid: &zid,
            ready: bridge.ready(),
            topics: bridge.stats(),
        })?)
    };
    supervise(&a.common, report)?;
    bridge.shutdown();
    Ok(())
}

/// Waits for a signal or the duration, updating the statistics; prints the final report.
fn supervise(common: &Common, report: impl Fn() -> anyhow::Result<String>) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    let started = Instant::now();
    let end = common.seconds.map(|s| started + Duration::from_secs_f64(s.max(0.0)));
    let interval = Duration::from_secs_f64(common.stats_interval.max(0.01));
    let mut next_stats = started + interval;
    while !stop.load(Ordering::Relaxed) && end.is_none_or(|e| Instant::now() < e) {
        std::thread::sleep(Duration::from_millis(20));
        if Instant::now() >= next_stats {
            next_stats += interval;
            let doc = report()?;
            if let Some(path) = &common.stats {
                write_atomic(path, &doc)?;
            }
            if !common.json {
                eprintln!("{doc}");
            }
        }
    }
    let doc = report()?;
    if let Some(path) = &common.stats {
        write_atomic(path, &doc)?;
    }
    if common.json {
        println!("{doc}");
    }
    Ok(())
}

fn write_atomic(path: &Path, doc: &str) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, doc).with_context(|| format!("write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("rename to {}", path.display()))?;
    Ok(())
}
