//! `syncscan sync ...`: global synchronization tools. `sync estimate` corrects a real device's
//! log of `device_time,arrival_time` pairs with a clock estimator ([`syncscan_sync::log`]).

use anyhow::Context;
use std::io::Write;
use std::path::PathBuf;
use syncscan_sync::log::{estimate_log, read_log, read_log_file, write_stamped, LogOptions, TimeUnit};
use syncscan_sync::Method;

/// Arguments of `syncscan sync`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which tool.
    #[command(subcommand)]
    pub command: SyncCommand,
}

/// The tools.
#[derive(Debug, clap::Subcommand)]
pub enum SyncCommand {
    /// Estimate a device clock's offset and drift from a log of `device_time,arrival_time`
    /// pairs and write `device_time,arrival_time,global_stamp_ns` (each stamp online: it uses
    /// the rows up to it).
    Estimate(EstimateArgs),
}

/// Arguments of `syncscan sync estimate`.
#[derive(Debug, clap::Args)]
pub struct EstimateArgs {
    /// The log: CSV `device_time,arrival_time`, one reading per line (`-` for standard input;
    /// `#` comments, blank lines and a header line are skipped).
    #[arg(long)]
    pub input: PathBuf,
    /// Estimation method: passive (Olson: never worse than arrival), hull (tracks drift) or
    /// kalman.
    #[arg(long, default_value = "hull", value_parser = crate::commands::sim::parse_method)]
    pub method: Method,
    /// Unit of device_time: s, ms, us, ns or ticks:HZ (a counter at HZ hertz, e.g. ticks:3312787).
    #[arg(long, default_value = "s", value_parser = parse_unit)]
    pub device_unit: TimeUnit,
    /// Unit of arrival_time: s, ms, us, ns or ticks:HZ.
    #[arg(long, default_value = "s", value_parser = parse_unit)]
    pub arrival_unit: TimeUnit,
    /// The path's constant latency in nanoseconds, subtracted from arrival times.
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub latency_ns: i64,
    /// Width in bits of the device's tick counter, if it wraps (with --device-unit ticks:HZ).
    #[arg(long)]
    pub device_wrap_bits: Option<u32>,
    /// Write the CSV here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn parse_unit(s: &str) -> Result<TimeUnit, String> {
    s.parse().map_err(|e: syncscan_sync::UnitError| e.to_string())
}

/// Runs `syncscan sync`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        SyncCommand::Estimate(a) => estimate(a),
    }
}

fn estimate(a: EstimateArgs) -> anyhow::Result<()> {
    let opts = LogOptions {
        device_unit: a.device_unit,
        arrival_unit: a.arrival_unit,
        method: a.method,
        latency_ns: a.latency_ns,
        device_wrap_bits: a.device_wrap_bits,
    };
    opts.validate()?;
    let rows = if a.input.as_os_str() == "-" {
        read_log(std::io::stdin().lock(), &a.input, &opts)?
    } else {
        read_log_file(&a.input, &opts)?
    };
    let est = estimate_log(&rows, &opts)?;
    match &a.out {
        Some(path) => {
            let file = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
            write_stamped(std::io::BufWriter::new(file), &rows, &est.stamps)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        None => match write_stamped(std::io::stdout().lock(), &rows, &est.stamps) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
            r => r.context("writing standard output")?,
        },
    }
    // A one-line summary on standard error: how far the stamps moved, the drift, resets.
    let mean_shift = rows
        .iter()
        .zip(&est.stamps)
        .map(|(r, s)| (r.arrival - *s) as f64)
        .sum::<f64>()
        / rows.len() as f64;
    let drift = est
        .drift_ppm
        .map(|d| format!(", device clock drift {d:+.2} ppm"))
        .unwrap_or_default();
    let resets = if est.resets > 0 {
        format!(", {} device clock resets", est.resets)
    } else {
        String::new()
    };
    let _ = writeln!(
        std::io::stderr(),
        "stamped {} rows with {}: stamps on average {:.3} ms before arrival{drift}{resets}",
        rows.len(),
        a.method,
        mean_shift / 1e6
    );
    Ok(())
}
