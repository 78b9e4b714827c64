//! `syncscan drive DRIVER`: one real device driver of the protocol bridge (natnet, ouster,
//! velodyne (alias vlp16), dtrack, sick_lms) live on a UDP socket or replaying a capture, into the Multi-Buffer
//! `<prefix>.<name>` (with its SensorInfo in `<prefix>.<name>.info`). Runs until Ctrl-C,
//! `--seconds`, or the end of the capture; then prints the stream's counts.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::{bail, Context};
use serde_json::{Map, Value};
use syncscan_sensors::bridge::drivers;
use syncscan_sensors::bridge::{ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::sim::Pace;

/// The registry drivers this command runs (the simulated ones need `sim sensors`).
const REAL: &[&str] = &[
    "natnet",
    "ouster",
    "velodyne",
    "vlp16",
    "dtrack",
    "sick_lms",
    "sick_cola",
];

/// Arguments of `syncscan drive`.
#[derive(Debug, clap::Args)]
#[command(after_help = "Examples:
  syncscan drive ouster --bind 0.0.0.0:7502 --metadata os1.json --name lidar
  syncscan drive natnet --bind 0.0.0.0:1511 --multicast 239.255.42.99 --set rigid_body=2
  syncscan drive velodyne --capture drive.pcap --fast --json
  syncscan drive velodyne --bind 0.0.0.0:2368 --set position_bind=0.0.0.0:8308 --set model=VLP32C
Device parameters (--set KEY=VALUE): natnet: rigid_body, clock_hz, rate_hz, latency_ns;
ouster: metadata, partial_scans, rate_hz, latency_ns; velodyne (alias vlp16): model, position_bind, columns,
cut_angle_deg, stamping (device_clock_pps | unsynced_clock), rate_hz, latency_ns;
dtrack: body, rate_hz, latency_ns; sick_lms: values, angle_start_deg, resolution_deg,
rate_hz, latency_ns; sick_cola (TCP: --connect HOST[:PORT]): cola (a or b), rssi, login,
values, angle_start_deg, step_deg, port, rate_hz, latency_ns, reconnect_min_ms,
reconnect_max_ms, stall_timeout_ms.")]
pub struct Args {
    /// The driver: natnet, ouster, velodyne (alias vlp16), dtrack, sick_lms or sick_cola.
    pub driver: String,
    /// Listen on this UDP address (e.g. 0.0.0.0:7502).
    #[arg(long, conflicts_with_all = ["capture", "connect"], required_unless_present_any = ["capture", "connect"])]
    pub bind: Option<String>,
    /// TCP drivers (sick_cola): connect to this device, HOST or HOST:PORT.
    #[arg(long, conflicts_with = "capture")]
    pub connect: Option<String>,
    /// Join this IPv4 multicast group after binding (NatNet: 239.255.42.99).
    #[arg(long, requires = "bind")]
    pub multicast: Option<String>,
    /// Replay this pcap / pcapng capture (any other file is one raw datagram).
    #[arg(long)]
    pub capture: Option<String>,
    /// Replay the capture as fast as possible instead of with its original timing.
    #[arg(long, requires = "capture")]
    pub fast: bool,
    /// Ouster: the sensor's metadata JSON (same as --set metadata=FILE).
    #[arg(long)]
    pub metadata: Option<String>,
    /// Stream name (default: the driver's); the topic is `<prefix>.<name>`.
    #[arg(long)]
    pub name: Option<String>,
    /// A device parameter KEY=VALUE (VALUE is JSON if it parses, else a string); repeatable.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Topic prefix of the Multi-Buffer.
    #[arg(long, default_value = "dev")]
    pub prefix: String,
    /// Slots of the Multi-Buffer.
    #[arg(long, default_value_t = 16)]
    pub slots: u32,
    /// Stop after this many seconds (default: at Ctrl-C or the end of the capture).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Print one JSON object with the stream's counts instead of a line of text.
    #[arg(long)]
    pub json: bool,
}

/// What `drive --json` prints.
#[derive(Debug, serde::Serialize)]
struct Row {
    driver: String,
    stream: String,
    topic: String,
    listening: Option<String>,
    kind: &'static str,
    sync: &'static str,
    nominal_hz: f64,
    rate_hz: f64,
    entries: u64,
    rejected: u64,
    unstamped: u64,
    cpu_percent: f64,
}

/// The driver's parameters from the flags.
fn params(a: &Args) -> anyhow::Result<Value> {
    let mut p = Map::new();
    for kv in &a.set {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("--set {kv:?}: expected KEY=VALUE");
        };
        let v = serde_json::from_str(v).unwrap_or_else(|_| Value::String(v.to_string()));
        p.insert(k.to_string(), v);
    }
    let mut put = |k: &str, v: Value| p.insert(k.to_string(), v);
    if let Some(b) = &a.bind {
        put("bind", b.clone().into());
    }
    if let Some(c) = &a.connect {
        put("connect", c.clone().into());
    }
    if let Some(m) = &a.multicast {
        put("multicast", m.clone().into());
    }
    if let Some(c) = &a.capture {
        put("capture", c.clone().into());
        put("replay", if a.fast { "fast" } else { "timed" }.into());
    }
    if let Some(m) = &a.metadata {
        put("metadata", m.clone().into());
    }
    if let Some(n) = &a.name {
        put("name", n.clone().into());
    }
    Ok(Value::Object(p))
}

/// Runs `syncscan drive`.
pub fn run(a: Args) -> anyhow::Result<()> {
    if !REAL.contains(&a.driver.as_str()) {
        let known = drivers::find(&a.driver).is_some();
        bail!(
            "{:?} is not a real device driver{} (expected one of: {})",
            a.driver,
            if known {
                " (simulated drivers run with `syncscan sim sensors`)"
            } else {
                ""
            },
            REAL.join(", ")
        );
    }
    let duration_ns = match a.seconds {
        Some(s) if s.is_finite() && s > 0.0 && s <= 1e6 => (s * 1e9) as i64,
        Some(s) => bail!("--seconds {s} must be a positive number of seconds (at most 1e6)"),
        // Until Ctrl-C (or the end of the capture).
        None => i64::MAX / 2,
    };
    // Rejected datagrams and socket trouble are logged as warnings (rate-limited) on stderr by
    // the binary's one logging setup (`main`).
    let p = params(&a)?;
    let mut bridge = ProtocolBridge::new();
    bridge
        .add_from_registry(&a.driver, &p, None)
        .with_context(|| format!("starting the {} driver", a.driver))?;
    let (stream, addr) = bridge.local_addrs().pop().context("the bridge has no stream")?;
    let topic = format!("{}.{stream}", a.prefix);
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    if !a.json {
        match addr {
            Some(addr) => eprintln!(
                "drive {}: listening on {addr}, publishing {topic} (Ctrl-C stops)",
                a.driver
            ),
            None if a.connect.is_some() => eprintln!(
                "drive {}: connected to {}, publishing {topic} (Ctrl-C stops)",
                a.driver,
                a.connect.as_deref().unwrap_or("")
            ),
            None => eprintln!(
                "drive {}: replaying {}, publishing {topic}",
                a.driver,
                a.capture.as_deref().unwrap_or("")
            ),
        }
    }
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns,
        warmup_ns: 0,
        sink: SinkConfig::Shm {
            prefix: a.prefix.clone(),
            slots: a.slots,
        },
    };
    let r = bridge
        .run_until(&cfg, stop)
        .context("running the protocol bridge")?
        .remove(0);
    let round = |x: f64, k: f64| (x * k).round() / k;
    let row = Row {
        driver: a.driver.clone(),
        stream: r.stream.clone(),
        topic: r.topic.clone(),
        listening: addr.map(|a| a.to_string()),
        kind: r.kind.name(),
        sync: r.method.name(),
        nominal_hz: round(r.nominal_hz, 1000.0),
        rate_hz: round(r.rate_hz, 1000.0),
        entries: r.entries,
        rejected: r.rejected,
        unstamped: r.unstamped,
        cpu_percent: round(r.cpu_percent, 100.0),
    };
    if a.json {
        println!("{}", serde_json::to_string(&row)?);
    } else {
        println!(
            "{}: {} entries on {} ({} Hz, nominal {}), {} datagrams rejected, {} unstamped, {:.2} % CPU",
            row.stream,
            row.entries,
            row.topic,
            row.rate_hz,
            row.nominal_hz,
            row.rejected,
            row.unstamped,
            row.cpu_percent
        );
    }
    Ok(())
}
