//! `syncscan replay mcap FILE [--rate X] [--live[=HOST:PORT]] [--shift-time]`: publish a
//! recording made by `syncscan record` back into Multi-Buffers, entry for entry, with the
//! recorded inter-arrival timing divided by the rate (see `syncscan_record::Replayer`). The
//! `--json` document ([`ReplayMcapJson`]) is a contract: fields may be added, not renamed.
//!
//! Times: the entries keep their stamps, and a viewer of the replay (`--live`) shows the
//! recording's original times (its `wall_clock_offset_ns`, log times as recorded) unless
//! `--shift-time` moves them so that the first entry is at the replay's start.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use syncscan_record::{LiveOptions, LiveView, Logger, LoggerOptions, ReplayOptions, Replayer};

/// Arguments of `syncscan replay mcap`.
#[derive(Debug, clap::Args)]
pub struct McapArgs {
    /// The MCAP recording.
    pub file: PathBuf,
    /// Speed factor (2 = twice as fast); `inf` publishes without pauses.
    #[arg(long, value_name = "X", default_value_t = 1.0)]
    pub rate: f64,
    /// Replay only these topics (repeatable; default all).
    #[arg(long = "topic", value_name = "TOPIC")]
    pub only: Vec<String>,
    /// Publish topic T as PREFIX + T (to replay beside live buffers).
    #[arg(long, value_name = "PREFIX", default_value = "")]
    pub prefix: String,
    /// Seconds to wait after creating the Multi-Buffers before the first entry, so that
    /// readers can attach.
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub start_delay: f64,
    /// `CLOCK_MONOTONIC` nanoseconds of the time origin (a run's global time 0, as `syncscan
    /// node --epoch-ns`): the recording's first entry plays at this instant plus
    /// `--start-delay`, however late the process started, so that replays of one recording in
    /// separate processes play one timeline.
    #[arg(long, value_name = "NS", allow_hyphen_values = true)]
    pub epoch_ns: Option<i64>,
    /// `TOPIC=N`: before the first entry, wait until topic TOPIC (a Multi-Buffer name as
    /// published, prefix included, of this replay or of another one) has N live lossless
    /// readers (fifo or sync), at most `--wait-timeout`. A fifo reader delivers only what is
    /// published after it attached, so a replay that starts before its consumers have attached
    /// loses its first entries for them, uncounted. The first entry then plays at the later of
    /// the time origin and the moment every reader was there (repeatable; `syncscan run`
    /// passes every replayed stream of the run to each replay, so they start together).
    #[arg(long = "wait-readers", value_name = "TOPIC=N", value_parser = parse_wait_readers)]
    pub wait_readers: Vec<(String, usize)>,
    /// Seconds `--wait-readers` waits at most (then the replay starts with a warning).
    #[arg(long, value_name = "S", default_value_t = 30.0)]
    pub wait_timeout: f64,
    /// Seconds to keep the Multi-Buffers open after the last entry (readers drain them).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub linger: f64,
    /// Also serve the replay over the Foxglove WebSocket protocol (the channels of a
    /// recording: clouds, images, `/tf`, latched `/tf_static` and descriptions), at
    /// 127.0.0.1:8765 or at `--live=HOST:PORT`.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, require_equals = true, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// Show the replay as if it were recorded now: the times a viewer sees (message stamps, log
    /// times) are shifted so that the first entry is at the replay's start. Default: the
    /// recording's original times. The Multi-Buffer entries keep their stamps either way.
    #[arg(long)]
    pub shift_time: bool,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}

/// One topic in [`ReplayMcapJson`].
#[derive(Debug, Serialize)]
pub struct TopicJson {
    /// The Multi-Buffer topic written.
    pub topic: String,
    /// Entries published.
    pub entries: u64,
    /// Wire bytes published.
    pub bytes: u64,
}

/// The `--json` document of `syncscan replay mcap`.
#[derive(Debug, Serialize)]
pub struct ReplayMcapJson {
    /// The recording.
    pub file: PathBuf,
    /// The rate.
    pub rate: f64,
    /// Seconds between the first and last recorded entry.
    pub recorded_seconds: f64,
    /// Seconds the replay took.
    pub elapsed_seconds: f64,
    /// Whether SIGINT/SIGTERM stopped it early.
    pub stopped: bool,
    /// Per topic.
    pub topics: Vec<TopicJson>,
    /// The recording's wall-clock offset (Unix-epoch ns of its global time 0), if known.
    pub wall_clock_offset_ns: Option<i64>,
    /// Where it came from: `metadata` (the MCAP metadata `syncscan`) or `entries` (the
    /// earliest arrival minus stamp, for recordings without the metadata).
    pub wall_clock_source: Option<&'static str>,
    /// Nanoseconds added to the times a viewer sees (0 unless `--shift-time`).
    pub time_shift_ns: i64,
    /// The live view's port, if served.
    pub live_port: Option<u16>,
}

/// `TOPIC=N` of `--wait-readers`.
fn parse_wait_readers(s: &str) -> Result<(String, usize), String> {
    let (topic, n) = s.rsplit_once('=').ok_or_else(|| format!("{s:?}: expected TOPIC=N"))?;
    let n: usize = n
        .parse()
        .map_err(|_| format!("{s:?}: N must be a number of readers, not {n:?}"))?;
    if topic.is_empty() {
        return Err(format!("{s:?}: empty topic"));
    }
    Ok((topic.to_string(), n))
}

/// Live fifo and sync readers of `topic` (0 while its segment does not exist).
fn lossless_readers(topic: &str) -> usize {
    use syncscan_shm::Pattern;
    syncscan_shm::admin::inspect(topic).map_or(0, |info| {
        info.readers
            .iter()
            .filter(|r| r.alive && matches!(r.pattern, Some(Pattern::Fifo | Pattern::Sync)))
            .count()
    })
}

/// Waits until every `(topic, n)` has `n` lossless readers, `stop` or `timeout`; warns (naming
/// the topics still short of readers) if the time ran out.
fn wait_for_readers(wanted: &[(String, usize)], timeout: Duration, stop: &AtomicBool) {
    let deadline = Instant::now() + timeout;
    loop {
        let short: Vec<String> = wanted
            .iter()
            .filter_map(|(t, n)| {
                let have = lossless_readers(t);
                (have < *n).then(|| format!("{t} ({have} of {n})"))
            })
            .collect();
        // Relaxed: the flag carries no data.
        if short.is_empty() || stop.load(Ordering::Relaxed) {
            return;
        }
        if Instant::now() >= deadline {
            tracing::warn!(
                topics = ?short,
                "replay starts before every reader attached: entries published before a fifo reader attaches are not delivered to it"
            );
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn secs(s: f64, what: &str) -> anyhow::Result<Duration> {
    anyhow::ensure!(
        s.is_finite() && s >= 0.0,
        "{what} must be a non-negative number of seconds"
    );
    Ok(Duration::from_secs_f64(s))
}

/// Runs `syncscan replay mcap`.
pub fn run(args: McapArgs) -> anyhow::Result<()> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    let (delay, linger) = (secs(args.start_delay, "--start-delay")?, secs(args.linger, "--linger")?);
    let wait_timeout = secs(args.wait_timeout, "--wait-timeout")?;
    let options = ReplayOptions {
        rate: args.rate,
        only: args.only.clone(),
        topic_prefix: args.prefix.clone(),
        ..Default::default()
    };
    let mut replayer = Replayer::open(&args.file, &options)?;
    wait_for_readers(&args.wait_readers, wait_timeout, &stop);
    // When the recording's first entry plays: on the run's clock (not before every reader is
    // there: a start in the past would publish the entries due meanwhile at once), or after
    // the delay.
    let start = match args.epoch_ns {
        Some(epoch_ns) => {
            let zero = syncscan_core::Clock::real_time(epoch_ns).instant_of(syncscan_core::Stamp(0));
            (zero.unwrap_or_else(Instant::now) + delay).max(Instant::now())
        }
        None => Instant::now() + delay,
    };
    let offset = replayer.wall_clock_offset_ns();
    // The shift is fixed at the first entry's due time.
    let shift = if args.shift_time {
        let until = start.saturating_duration_since(Instant::now());
        replayer.time_shift_ns(syncscan_record::unix_nanos_now() + until.as_nanos() as u64)
    } else {
        0
    };
    let live = match &args.live {
        Some(addr) => Some(serve_live(&replayer, addr, offset.map(|(o, _)| o), shift)?),
        None => None,
    };
    if !args.json {
        for t in replayer.topics() {
            eprintln!("replaying {} ({} entries)", t.topic, t.entries);
        }
        match offset {
            Some((o, src)) => eprintln!(
                "times: {} (the recording's wall_clock_offset_ns {o}, from its {})",
                if args.shift_time {
                    format!("shifted by {:.3} s to now", shift as f64 * 1e-9)
                } else {
                    "original".to_string()
                },
                src.name()
            ),
            None => eprintln!("times: the recording has no wall-clock offset; stamps shown as recorded"),
        }
        if let Some(v) = &live {
            eprintln!(
                "live view: ws://127.0.0.1:{} (Foxglove: open connection, Foxglove WebSocket)",
                v.port()
            );
        }
    }
    let summary = match &live {
        Some(v) => {
            let mut failed = None;
            let s = replayer.run_from_with(&stop, start, |topic, bytes, log_time| {
                let t = (log_time as i64).saturating_add(shift).max(0) as u64;
                if let Err(e) = v.log(topic, bytes, t) {
                    failed.get_or_insert(e);
                }
            })?;
            if let Some(e) = failed {
                return Err(anyhow::Error::new(e).context("live view"));
            }
            s
        }
        None => replayer.run_from(&stop, start)?,
    };
    std::thread::sleep(linger);
    let live_port = live.as_ref().map(|v| v.port());
    drop(live);
    drop(replayer);
    let doc = ReplayMcapJson {
        file: args.file.clone(),
        rate: args.rate,
        recorded_seconds: summary.recorded_span.as_secs_f64(),
        elapsed_seconds: summary.elapsed.as_secs_f64(),
        stopped: summary.stopped,
        topics: summary
            .topics
            .iter()
            .map(|t| TopicJson {
                topic: t.topic.clone(),
                entries: t.entries,
                bytes: t.bytes,
            })
            .collect(),
        wall_clock_offset_ns: offset.map(|(o, _)| o),
        wall_clock_source: offset.map(|(_, s)| s.name()),
        time_shift_ns: shift,
        live_port,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        for t in &doc.topics {
            println!("{:<40} {:>9} {:>12}", t.topic, t.entries, t.bytes);
        }
        println!(
            "replayed {:.2} s of recording in {:.2} s",
            doc.recorded_seconds, doc.elapsed_seconds
        );
    }
    Ok(())
}

/// A live view of the replay: a logger whose viewer times are the recording's (plus `shift`),
/// with every sensor description logged and every channel advertised before the first entry.
fn serve_live(replayer: &Replayer, addr: &str, offset: Option<i64>, shift: i64) -> anyhow::Result<LiveView> {
    let logger = Arc::new(Logger::configured(LoggerOptions {
        // Without a known offset the stamps are shown as recorded (global clock from 0).
        wall_clock_offset_ns: Some(offset.unwrap_or(0).saturating_add(shift)),
        local_frame: None,
        // A live view: whole entries on the raw channels (served only when asked for).
        whole_raw: true,
        ..Default::default()
    }));
    let view = LiveView::bind_with(addr, logger.clone(), &LiveOptions::default())
        .with_context(|| format!("serve the live view on {addr}"))?;
    logger.hold_statics();
    for (topic, bytes, log_time) in replayer.sensor_infos() {
        let t = (*log_time as i64).saturating_add(shift).max(0) as u64;
        logger.log(topic, bytes, t)?;
    }
    for t in replayer.source_topics() {
        logger.advertise(&t)?;
    }
    logger.release_statics()?;
    Ok(view)
}
