//! `syncscan rosbag export RECORDING.mcap [MORE.mcap...] OUT_DIR`: a syncscan recording as a
//! ROS 2 bag directory (`metadata.yaml` + `<name>_0.mcap`; see `syncscan_rosbag::export` for
//! the topics, frames and time conventions). One recording given alone brings its split parts
//! (`recording_1.mcap`, ...) beside it. The `--json` document ([`ExportJson`]) is a contract:
//! fields may be added, not renamed.

use std::path::PathBuf;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use syncscan_rosbag::export::{self, ExportOptions, ExportSummary, ExportedTopic};

/// Arguments of `syncscan rosbag export`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The recording's MCAP files in order (one file alone also brings its split parts
    /// `NAME_1.mcap`, `NAME_2.mcap`, ... beside it).
    #[arg(required = true, num_args = 1.., value_name = "RECORDING.mcap")]
    pub recordings: Vec<PathBuf>,
    /// The rosbag2 directory to write (must not exist, or be empty).
    #[arg(value_name = "OUT_DIR")]
    pub out_dir: PathBuf,
    /// The pose stream the sensors are mounted on (parent of `/tf_static`); default: the
    /// recording's only pose stream.
    #[arg(long, value_name = "STREAM")]
    pub pose_stream: Option<String>,
    /// Write uncompressed chunks (default: zstd).
    #[arg(long)]
    pub no_compression: bool,
    /// Print one JSON document on stdout (no progress bar).
    #[arg(long)]
    pub json: bool,
}

/// One topic of [`ExportJson`].
#[derive(Debug, Serialize)]
pub struct TopicJson {
    /// The ROS topic.
    pub topic: String,
    /// The ROS 2 type.
    #[serde(rename = "type")]
    pub msgtype: String,
    /// Messages written.
    pub messages: u64,
    /// The recorded stream (empty for `/tf`, `/tf_static`).
    pub stream: String,
}

/// The `--json` document of `syncscan rosbag export`.
#[derive(Debug, Serialize)]
pub struct ExportJson {
    /// The rosbag2 directory.
    pub out_dir: PathBuf,
    /// The recording files read, in order.
    pub inputs: Vec<PathBuf>,
    /// The MCAP storage file.
    pub storage_file: PathBuf,
    /// Per topic, sorted.
    pub topics: Vec<TopicJson>,
    /// Raw entries read.
    pub entries: u64,
    /// Raw entries with no ROS counterpart.
    pub skipped: u64,
    /// Skipped entries per reason.
    pub skipped_by_reason: std::collections::BTreeMap<String, u64>,
    /// Messages written.
    pub messages: u64,
    /// Seconds from the first to the last message.
    pub duration_s: f64,
    /// Added to global stamps for Unix time, ns.
    pub time_offset_ns: i64,
    /// `metadata` (the recording's wall-clock offset) or `log_time` (estimated from log times).
    pub time_source: export::TimeSource,
    /// Parent frame of the sensors on `/tf_static`.
    pub sensor_parent_frame: String,
    /// Seconds the export took.
    pub elapsed_s: f64,
}

impl ExportJson {
    fn new(inputs: Vec<PathBuf>, s: ExportSummary, elapsed_s: f64) -> ExportJson {
        ExportJson {
            out_dir: s.out_dir,
            inputs,
            storage_file: s.storage_file,
            topics: s
                .topics
                .into_iter()
                .map(|t: ExportedTopic| TopicJson {
                    topic: t.topic,
                    msgtype: t.msgtype,
                    messages: t.messages,
                    stream: t.stream,
                })
                .collect(),
            entries: s.entries,
            skipped: s.skipped,
            skipped_by_reason: s.skipped_by_reason,
            messages: s.messages,
            duration_s: s.duration_ns as f64 * 1e-9,
            time_offset_ns: s.time_offset_ns,
            time_source: s.time_source,
            sensor_parent_frame: s.sensor_parent_frame,
            elapsed_s,
        }
    }
}

/// Runs `syncscan rosbag export`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let inputs = if args.recordings.len() == 1 {
        export::recording_parts(&args.recordings[0])
    } else {
        args.recordings.clone()
    };
    let options = ExportOptions {
        pose_stream: args.pose_stream.clone(),
        compress: !args.no_compression,
        name: None,
    };
    let bar = if args.json {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(0);
        b.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} entries {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let started = std::time::Instant::now();
    let summary = export::export(&inputs, &args.out_dir, &options, &mut |done, total| {
        bar.set_length(total);
        bar.set_position(done);
    })
    .with_context(|| format!("exporting to {}", args.out_dir.display()))?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    let doc = ExportJson::new(inputs, summary, elapsed);
    if args.json {
        println!("{}", serde_json::to_string(&doc)?);
        return Ok(());
    }
    println!(
        "{}: {} messages on {} topics from {} entries ({} skipped) in {:.2} s",
        doc.out_dir.display(),
        doc.messages,
        doc.topics.len(),
        doc.entries,
        doc.skipped,
        elapsed
    );
    for t in &doc.topics {
        println!("  {:<32} {:<36} {:>8}", t.topic, t.msgtype, t.messages);
    }
    for (why, n) in &doc.skipped_by_reason {
        println!("  skipped {why}: {n}");
    }
    Ok(())
}
