//! `syncscan replay mcap FILE [--rate X]`: publish a recording made by `syncscan record` back
//! into Multi-Buffers, entry for entry, with the recorded inter-arrival timing divided by the
//! rate (see `syncscan_record::Replayer`). The `--json` document ([`ReplayMcapJson`]) is a
//! contract: fields may be added, not renamed.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Duration;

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
    let summary = match args.epoch_ns {
        Some(epoch_ns) => {
            let start = syncscan_pipeline::nodes::GlobalClock { epoch_ns }.start_instant() + delay;
            replayer.run_from(&stop, start)?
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
