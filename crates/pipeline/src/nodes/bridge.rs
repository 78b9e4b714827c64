//! `syncscan node bridge`: the protocol bridge of a pipeline. Every driver sensor of the pipeline
//! file runs in real time on the run's global clock into its Multi-Buffer `<prefix>.<name>`;
//! at the end (the run's length, or stop) the node writes per stream the rate, entries and the
//! stamp errors against the simulation's truth.
//!
//! Each driver is wrapped in a `Tap` that ends its stream when the node is stopped (so the
//! bridge's threads finish and drop their writers), records every stamp error (for the report's
//! histograms), and after a restart runs the device in virtual time through the span the crashed
//! bridge already published (stamping but not publishing), then on in real time.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use serde::{Deserialize, Serialize};
use syncscan_core::wire::Meta;
use syncscan_core::Clock;
use syncscan_core::{SensorInfo, Stamp};
use syncscan_sensors::bridge::{
    drivers, Driver, DriverArgs, DriverError, ProtocolBridge, Reading, RunConfig, SinkConfig, Timing,
};
use syncscan_sensors::sim::Pace;

use super::{write_json_atomic, NodeCtx, NodeError};
use crate::config::Pipeline;

/// Most stamp errors kept per stream.
const MAX_ERRORS: usize = 100_000;

/// One stream in the bridge's stats file (after a restart, counts include the crashed
/// process's, as far as its last write).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct BridgeStream {
    /// Stream name.
    pub stream: String,
    /// Multi-Buffer topic.
    pub topic: String,
    /// `range`, `pose` or `image`.
    pub kind: String,
    /// Stamping method (`h_synced`, ...).
    pub sync: String,
    /// Nominal rate, Hz.
    pub nominal_hz: f64,
    /// Measured rate, Hz.
    pub rate_hz: f64,
    /// Entries published.
    pub entries: u64,
    /// Readings that could not be stamped.
    pub unstamped: u64,
    /// Median absolute stamp error after the warm-up, ns.
    pub stamp_err_p50_ns: i64,
    /// 99th percentile absolute stamp error, ns.
    pub stamp_err_p99_ns: i64,
    /// Largest absolute stamp error, ns.
    pub stamp_err_max_ns: i64,
    /// Signed stamp errors (stamp minus truth) after the warm-up, ns (at most 100 000).
    pub stamp_errors_ns: Vec<i64>,
    /// CPU of the stream's thread, percent of one core.
    pub cpu_percent: f64,
}

/// The bridge's stats file.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct BridgeReport {
    /// Its process id.
    pub pid: u32,
    /// Whether the run completed (written at the end only).
    pub finished: bool,
    /// Global time the bridge started at, ns (0 for the first start, later after a restart).
    pub started_at_ns: i64,
    /// Per stream, in pipeline order.
    pub streams: Vec<BridgeStream>,
}

/// A driver with a stop switch, a stamp error log and a skip horizon; see the module docs.
struct Tap {
    inner: Box<dyn Driver>,
    stop: Arc<AtomicBool>,
    skip_before: Stamp,
    fast_forward: Option<Clock>,
    horizon_set: bool,
    warmup_ns: i64,
    errors: Arc<Mutex<Vec<i64>>>,
    stamped: Arc<AtomicU64>,
}

impl Driver for Tap {
    fn describe(&self) -> SensorInfo {
        self.inner.describe()
    }
    fn timing(&self) -> Timing {
        self.inner.timing()
    }
    fn max_entry_bytes(&self) -> usize {
        self.inner.max_entry_bytes()
    }
    fn open(&mut self, clock: &mut Clock) -> Result<(), DriverError> {
        self.inner.open(clock)
    }
    fn read(&mut self, clock: &mut Clock) -> Result<Option<Reading>, DriverError> {
        // Relaxed: the flag carries no data, it only ends the stream.
        if self.stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        if let Some(virtual_clock) = &mut self.fast_forward {
            // The horizon is when this device resumes, not when the process started: readings
            // due while the process was starting would be read late and stamped wrongly.
            // (50 ms leave time for the fast-forward itself.)
            if !self.horizon_set {
                self.horizon_set = true;
                self.skip_before = self.skip_before.max(Stamp(clock.now().0 + 50_000_000));
            }
            // After a restart: run the device through the time the crashed bridge already
            // covered in virtual time (stamping, so the stampers' state is what it would be),
            // publishing nothing, then continue in real time.
            loop {
                if self.stop.load(Ordering::Relaxed) {
                    return Ok(None);
                }
                let Some(r) = self.inner.read(virtual_clock)? else {
                    return Ok(None);
                };
                if r.arrival >= self.skip_before {
                    self.fast_forward = None;
                    clock.wait_until(r.arrival);
                    return Ok(Some(r));
                }
                let _ = self.inner.stamp(&r);
            }
        }
        self.inner.read(clock)
    }
    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        let s = self.inner.stamp(reading)?;
        self.stamped.fetch_add(1, Ordering::Relaxed);
        if let Some(truth) = reading.truth {
            if truth.0 >= self.warmup_ns {
                let mut e = self.errors.lock().unwrap_or_else(|p| p.into_inner());
                if e.len() < MAX_ERRORS {
                    e.push(s - truth);
                }
            }
        }
        Some(s)
    }
    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        self.inner.encode(meta, out)
    }
}

/// A stream's name with its tap's stamp errors and count of stamped readings.
type TapCounters = (String, Arc<Mutex<Vec<i64>>>, Arc<AtomicU64>);

fn abs_quantile(errors: &[i64], q: f64) -> i64 {
    if errors.is_empty() {
        return 0;
    }
    let mut a: Vec<i64> = errors.iter().map(|e| e.saturating_abs()).collect();
    a.sort_unstable();
    a[((a.len() as f64 * q).ceil() as usize).clamp(1, a.len()) - 1]
}

/// Runs the pipeline's driver sensors until the pipeline's length (global time) or stop.
pub fn run(pipeline: &Pipeline, ctx: &NodeCtx) -> Result<BridgeReport, NodeError> {
    let world = Arc::new(pipeline.world()?);
    let started_at = ctx.clock.now().0.max(0);
    // One bridge per slot count (a bridge's buffers share it); sensor ids are pipeline-wide.
    let mut groups: BTreeMap<u32, ProtocolBridge> = BTreeMap::new();
    let mut taps: Vec<TapCounters> = Vec::new();
    // After a restart (global time has begun), carry on the counts of the crashed process.
    let mut previous: Vec<BridgeStream> = match (&ctx.stats, started_at > 0) {
        (Some(p), true) => std::fs::read(p)
            .ok()
            .and_then(|b| serde_json::from_slice::<BridgeReport>(&b).ok())
            .map(|r| r.streams)
            .unwrap_or_default(),
        _ => Vec::new(),
    };
    // The crashed process wrote its counts at most a second before it died; the Multi-Buffer,
    // which this process's writers take over, knows exactly how many entries were published.
    if started_at > 0 {
        for (sensor, _, _) in pipeline.driver_sensors() {
            let Ok(info) = syncscan_shm::admin::inspect(&ctx.topic(&sensor.name)) else {
                continue;
            };
            match previous.iter_mut().find(|s| s.stream == sensor.name) {
                Some(s) => s.entries = info.written,
                // Died before its first write of the stats file.
                None => previous.push(BridgeStream {
                    stream: sensor.name.clone(),
                    entries: info.written,
                    ..Default::default()
                }),
            }
        }
    }
    for (i, (sensor, driver, params)) in pipeline.driver_sensors().enumerate() {
        let inner = drivers::create(
            driver,
            &DriverArgs {
                id: i as u32 + 1,
                params,
                world: Some(&world),
                prefix: Some(&ctx.prefix),
            },
        )
        .map_err(|e| NodeError::Config(format!("sensor {:?}: {e}", sensor.name)))?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let stamped = Arc::new(AtomicU64::new(0));
        taps.push((sensor.name.clone(), errors.clone(), stamped.clone()));
        let tap = Tap {
            inner,
            stop: ctx.stop.clone(),
            skip_before: Stamp(started_at),
            fast_forward: (started_at > 0).then(|| Clock::new(Pace::Virtual)),
            horizon_set: false,
            warmup_ns: (pipeline.warmup * 1e9) as i64,
            errors,
            stamped,
        };
        groups
            .entry(sensor.slots)
            .or_default()
            .add(Box::new(tap))
            .map_err(|e| NodeError::Config(e.to_string()))?;
    }
    if taps.is_empty() {
        return Err(NodeError::Config("the pipeline has no driver sensors".into()));
    }
    let pace = ctx.clock.pace();
    let duration_ns = (pipeline.seconds * 1e9) as i64;
    let handles: Vec<_> = groups
        .into_iter()
        .map(|(slots, bridge)| {
            let cfg = RunConfig {
                pace,
                duration_ns,
                warmup_ns: (pipeline.warmup * 1e9) as i64,
                sink: SinkConfig::Shm {
                    prefix: ctx.prefix.clone(),
                    slots,
                },
            };
            std::thread::spawn(move || bridge.run(&cfg))
        })
        .collect();
    // While the streams run: their counts so far, once a second (a crash keeps them).
    let mut last_write = std::time::Instant::now();
    while !handles.iter().all(|h| h.is_finished()) {
        std::thread::sleep(std::time::Duration::from_millis(50));
        if let (Some(p), true) = (&ctx.stats, last_write.elapsed() >= std::time::Duration::from_secs(1)) {
            last_write = std::time::Instant::now();
            let streams = taps
                .iter()
                .map(|(name, errors, stamped)| {
                    let prev = previous.iter().find(|s| &s.stream == name);
                    let mut e = prev.map(|s| s.stamp_errors_ns.clone()).unwrap_or_default();
                    e.extend(errors.lock().unwrap_or_else(|p| p.into_inner()).iter());
                    BridgeStream {
                        stream: name.clone(),
                        topic: ctx.topic(name),
                        entries: prev.map_or(0, |s| s.entries) + stamped.load(Ordering::Relaxed),
                        stamp_errors_ns: e,
                        ..Default::default()
                    }
                })
                .collect();
            let partial = BridgeReport {
                pid: std::process::id(),
                finished: false,
                started_at_ns: started_at,
                streams,
            };
            write_json_atomic(p, &partial)?;
        }
    }
    let mut reports = Vec::new();
    let mut first_err = None;
    for h in handles {
        match h.join() {
            Ok(Ok(r)) => reports.extend(r),
            Ok(Err(e)) => {
                ctx.stop.store(true, Ordering::Relaxed);
                first_err.get_or_insert(e.to_string());
            }
            Err(_) => {
                ctx.stop.store(true, Ordering::Relaxed);
                first_err.get_or_insert("a bridge thread panicked".into());
            }
        }
    }
    if let Some(e) = first_err {
        return Err(NodeError::App(e));
    }
    let mut streams = Vec::new();
    for (name, errors, _) in &taps {
        let Some(r) = reports.iter().find(|r| &r.stream == name) else {
            continue;
        };
        let prev = previous.iter().find(|s| &s.stream == name);
        let mut all = prev.map(|s| s.stamp_errors_ns.clone()).unwrap_or_default();
        all.extend(errors.lock().unwrap_or_else(|p| p.into_inner()).iter());
        all.truncate(MAX_ERRORS);
        let errors = all;
        streams.push(BridgeStream {
            stream: r.stream.clone(),
            topic: r.topic.clone(),
            kind: format!("{:?}", r.kind).to_lowercase(),
            sync: r.method.name().into(),
            nominal_hz: r.nominal_hz,
            rate_hz: r.rate_hz,
            entries: prev.map_or(0, |s| s.entries) + r.entries,
            unstamped: prev.map_or(0, |s| s.unstamped) + r.unstamped,
            stamp_err_p50_ns: abs_quantile(&errors, 0.5),
            stamp_err_p99_ns: abs_quantile(&errors, 0.99),
            stamp_err_max_ns: errors.iter().map(|e| e.saturating_abs()).max().unwrap_or(0),
            stamp_errors_ns: errors,
            cpu_percent: r.cpu_percent,
        });
    }
    let report = BridgeReport {
        pid: std::process::id(),
        finished: true,
        started_at_ns: started_at,
        streams,
    };
    if let Some(p) = &ctx.stats {
        write_json_atomic(p, &report)?;
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_of_absolute_errors() {
        assert_eq!(abs_quantile(&[], 0.5), 0);
        let e = [-5, 1, 2, -3, 4];
        assert_eq!(abs_quantile(&e, 0.5), 3);
        assert_eq!(abs_quantile(&e, 0.99), 5);
    }
}
