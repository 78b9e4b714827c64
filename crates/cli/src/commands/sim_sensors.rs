//! `syncscan sim sensors`: the simulated 3D-Modeller through the protocol bridge. Every
//! simulated driver runs in real time (or, with `--virtual`, as fast as it can) into its own
//! Multi-Buffer; per stream it prints the rate, the entries, the stamp error against the
//! simulation's truth and the CPU the stream's thread cost.

use std::sync::Arc;

use anyhow::{bail, Context};
use syncscan_sensors::bridge::{ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::sim::{Motion, Pace, SimWorld};

/// Arguments of `syncscan sim sensors`.
#[derive(Debug, clap::Args)]
pub struct SensorsArgs {
    /// Seconds to run.
    #[arg(long, default_value_t = 20.0)]
    pub seconds: f64,
    /// Seconds at the start left out of the stamp error statistics (the clock estimators
    /// converge); must be shorter than --seconds.
    #[arg(long, default_value_t = 5.0)]
    pub warmup: f64,
    /// Built-in scene: object, tabletop or workcell.
    #[arg(long, default_value = "object")]
    pub scene: String,
    /// What moves the rig: sweep (by hand, tracked) or robot (on the flange).
    #[arg(long, default_value = "sweep", value_parser = parse_motion)]
    pub motion: Motion,
    /// Seed of the simulation's randomness.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Topic prefix of the Multi-Buffers (`<prefix>.<stream>`, `<prefix>.<stream>.info`).
    #[arg(long, default_value = "sim")]
    pub prefix: String,
    /// Slots per Multi-Buffer.
    #[arg(long, default_value_t = 16)]
    pub slots: u32,
    /// Run in virtual time, as fast as possible, instead of real time.
    #[arg(long = "virtual")]
    pub virtual_time: bool,
    /// Print one JSON document (a list of rows) instead of a table.
    #[arg(long)]
    pub json: bool,
}

fn parse_motion(s: &str) -> Result<Motion, String> {
    match s {
        "sweep" => Ok(Motion::Sweep),
        "robot" => Ok(Motion::Robot),
        _ => Err(format!("unknown motion {s:?} (expected sweep or robot)")),
    }
}

/// One row of `sim sensors --json` (a contract: keep the field names).
#[derive(Debug, serde::Serialize)]
struct Row {
    stream: String,
    kind: &'static str,
    sync: &'static str,
    nominal_hz: f64,
    rate_hz: f64,
    entries: u64,
    stamp_err_p99_ns: i64,
    cpu_percent: f64,
}

/// Runs `syncscan sim sensors`.
pub fn run(a: SensorsArgs) -> anyhow::Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 86_400.0) {
        bail!(
            "--seconds {} must be a positive number of seconds (at most a day)",
            a.seconds
        );
    }
    if !(a.warmup.is_finite() && a.warmup >= 0.0 && a.warmup < a.seconds) {
        bail!(
            "--warmup {} must be at least 0 and shorter than --seconds {}",
            a.warmup,
            a.seconds
        );
    }
    let world = Arc::new(
        SimWorld::builtin(&a.scene, a.motion, a.seed).with_context(|| format!("building the {:?} world", a.scene))?,
    );
    let bridge = ProtocolBridge::sim_modeller(&world).context("creating the simulated drivers")?;
    let cfg = RunConfig {
        pace: if a.virtual_time {
            Pace::Virtual
        } else {
            Pace::real_time_now()
        },
        duration_ns: (a.seconds * 1e9) as i64,
        warmup_ns: (a.warmup * 1e9) as i64,
        sink: SinkConfig::Shm {
            prefix: a.prefix.clone(),
            slots: a.slots,
        },
    };
    if !a.json {
        eprintln!(
            "sim sensors: {} streams, scene {}, {} s {}, topics {}.<stream>",
            bridge.stream_names().len(),
            a.scene,
            a.seconds,
            if a.virtual_time { "virtual" } else { "real time" },
            a.prefix
        );
    }
    // Ctrl-C or SIGTERM ends the run early: the streams stop, the report covers what ran, and
    // the Multi-Buffers are removed (their writers close) instead of being left behind.
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    let reports = bridge.run_until(&cfg, stop).context("running the protocol bridge")?;
    let round = |x: f64, k: f64| (x * k).round() / k;
    let rows: Vec<Row> = reports
        .iter()
        .map(|r| Row {
            stream: r.stream.clone(),
            kind: r.kind.name(),
            sync: r.method.name(),
            nominal_hz: round(r.nominal_hz, 1000.0),
            rate_hz: round(r.rate_hz, 1000.0),
            entries: r.entries,
            stamp_err_p99_ns: r.stamp_err.p99_ns,
            cpu_percent: round(r.cpu_percent, 100.0),
        })
        .collect();
    if a.json {
        println!("{}", serde_json::to_string(&rows)?);
        return Ok(());
    }
    println!(
        "{:<8} {:<6} {:<17} {:>8} {:>8} {:>8} {:>12} {:>7}",
        "stream", "kind", "sync", "nominal", "rate", "entries", "err p99", "cpu %"
    );
    for r in &rows {
        println!(
            "{:<8} {:<6} {:<17} {:>8.2} {:>8.2} {:>8} {:>12} {:>7.2}",
            r.stream,
            r.kind,
            r.sync,
            r.nominal_hz,
            r.rate_hz,
            r.entries,
            human(r.stamp_err_p99_ns as f64),
            r.cpu_percent
        );
    }
    Ok(())
}

/// A duration in ns, printed in a readable unit.
fn human(ns: f64) -> String {
    if ns < 1e3 {
        format!("{ns:.0} ns")
    } else if ns < 1e6 {
        format!("{:.1} us", ns / 1e3)
    } else {
        format!("{:.2} ms", ns / 1e6)
    }
}
