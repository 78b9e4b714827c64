//! `syncscan replay mcap FILE [--rate X]`: publish a recording made by `syncscan record` back
//! into Multi-Buffers, entry for entry, with the recorded inter-arrival timing divided by the
//! rate (see `syncscan_record::Replayer`). The `--json` document ([`ReplayMcapJson`]) is a
//! contract: fields may be added, not renamed.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use syncscan_record::{ReplayOptions, Replayer};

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
    if !args.json {
        for t in replayer.topics() {
            eprintln!("replaying {} ({} entries)", t.topic, t.entries);
        }
    }
    wait_for_readers(&args.wait_readers, wait_timeout, &stop);
    let summary = match args.epoch_ns {
        Some(epoch_ns) => {
            // Not before every reader is there: a start in the past would publish the entries
            // due meanwhile at once.
            let start = syncscan_pipeline::nodes::GlobalClock { epoch_ns }.start_instant() + delay;
            replayer.run_from(&stop, start.max(Instant::now()))?
        }
        None => {
            std::thread::sleep(delay);
            replayer.run(&stop)?
        }
    };
    std::thread::sleep(linger);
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
