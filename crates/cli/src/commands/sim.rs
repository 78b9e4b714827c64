//! `syncscan sim ...`: simulations that run faster than real time. `sim sync` runs the simulated
//! sync bridge with one device of each sync kind ([`syncscan_sync::sim::SyncScenario`]).

use anyhow::{bail, Context};
use syncscan_sync::sim::SyncScenario;
use syncscan_sync::Method;

/// Arguments of `syncscan sim`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which simulation.
    #[command(subcommand)]
    pub command: SimCommand,
}

/// The simulations.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {
    /// Simulate the sync bridge with an h-synced, an s-synced, an unsynced-with-clock and an
    /// unsynced-without-clock device, and report each one's stamp error against the truth next
    /// to naive arrival stamping.
    Sync(SyncArgs),
    /// Run the simulated 3D-Modeller's sensors (stripe profiler, laser scanner, stereo, ToF,
    /// RGB camera, tracker, robot) through the protocol bridge into their Multi-Buffers, and
    /// report per stream its rate, entries, stamp error against the truth and CPU cost.
    Sensors(crate::commands::sim_sensors::SensorsArgs),
}

/// Arguments of `syncscan sim sync`.
#[derive(Debug, clap::Args)]
pub struct SyncArgs {
    /// Simulated seconds to run (the simulation runs much faster than real time).
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Seed of the simulation's randomness (same seed, same result).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Seconds at the start whose readings are stamped but left out of the statistics (the
    /// estimators' convergence); must be shorter than --seconds.
    #[arg(long, default_value_t = 10.0)]
    pub warmup: f64,
    /// Clock estimator of the unsynced-with-clock device: passive, hull or kalman.
    #[arg(long, default_value = "hull", value_parser = parse_method)]
    pub method: Method,
    /// Print one JSON document (a list of rows) instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub(crate) fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
        .map_err(|e: syncscan_sync::estimate::UnknownMethod| e.to_string())
}

/// One row of `sim sync --json` (a contract: keep the field names).
#[derive(Debug, serde::Serialize)]
struct Row {
    device: &'static str,
    kind: &'static str,
    count: usize,
    err_rms_ns: f64,
    err_p99_ns: i64,
    naive_err_rms_ns: f64,
    naive_err_p99_ns: i64,
}

/// Runs `syncscan sim`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        SimCommand::Sync(a) => run_sync(a),
        SimCommand::Sensors(a) => crate::commands::sim_sensors::run(a),
    }
}

fn run_sync(a: SyncArgs) -> anyhow::Result<()> {
    if !(a.seconds.is_finite() && a.seconds > 0.0 && a.seconds <= 1e6) {
        bail!(
            "--seconds {} must be a positive number of seconds (at most 1e6)",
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
    let mut scenario = SyncScenario {
        warmup_ns: (a.warmup * 1e9) as i64,
        ..SyncScenario::default()
    };
    scenario.tof.method = a.method;
    let report = scenario
        .run((a.seconds * 1e9) as i64, a.seed)
        .context("simulating the sync bridge")?;
    let round = |x: f64| (x * 10.0).round() / 10.0;
    let rows: Vec<Row> = report
        .devices
        .iter()
        .map(|d| {
            let (e, n) = (d.errors(), d.naive_errors());
            Row {
                device: d.name,
                kind: d.kind.name(),
                count: e.count,
                err_rms_ns: round(e.rms_ns),
                err_p99_ns: e.p99_ns,
                naive_err_rms_ns: round(n.rms_ns),
                naive_err_p99_ns: n.p99_ns,
            }
        })
        .collect();
    if a.json {
        println!("{}", serde_json::to_string(&rows)?);
        return Ok(());
    }
    println!(
        "sim sync: {} s simulated (first {} s left out), seed {}, {} events",
        a.seconds, a.warmup, a.seed, report.events
    );
    println!(
        "{:<9} {:<17} {:<28} {:>6} {:>12} {:>12} {:>14} {:>14}",
        "device", "kind", "stamped by", "count", "rms", "p99", "naive rms", "naive p99"
    );
    for (d, r) in report.devices.iter().zip(&rows) {
        println!(
            "{:<9} {:<17} {:<28} {:>6} {:>12} {:>12} {:>14} {:>14}",
            r.device,
            r.kind,
            d.stamper,
            r.count,
            human(r.err_rms_ns),
            human(r.err_p99_ns as f64),
            human(r.naive_err_rms_ns),
            human(r.naive_err_p99_ns as f64)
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
