//! `syncscan record TOPICS --out FILE.mcap`: record Multi-Buffer topics to MCAP with the
//! Foxglove well-known schemas (see `syncscan_record`), optionally serving them live over the
//! Foxglove WebSocket protocol (`--live`). Runs until SIGINT/SIGTERM or `--seconds`; the
//! `--json` document ([`RecordJson`]) is a contract: fields may be added, not renamed.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use serde::Serialize;
use syncscan_record::{CaptureOptions, Recorder};

/// Arguments of `syncscan record`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Topics to record (each `T` also records `T.info`, the stream's sensor description, when
    /// it exists). `--all` records every topic of this machine.
    #[arg(required_unless_present_any = ["all", "prefix", "recover"])]
    pub topics: Vec<String>,
    /// Record every Multi-Buffer topic on this machine.
    #[arg(long)]
    pub all: bool,
    /// Also record every topic named `PREFIX.*` that exists when recording starts (e.g. the
    /// `--prefix` of `syncscan sim sensors`).
    #[arg(long, value_name = "PREFIX")]
    pub prefix: Option<String>,
    /// The MCAP file to write (with `--recover`: where the fixed file goes; default in place).
    #[arg(long, short, required_unless_present = "recover")]
    pub out: Option<PathBuf>,
    /// A split recording: if `--out` exists already (an earlier run of this recorder that
    /// crashed), make every existing part complete (`--recover` in place) and record into the
    /// next part, `<stem>_1.mcap`, `<stem>_2.mcap`, ... (`syncscan run` restarts its recorder so).
    #[arg(long)]
    pub split: bool,
    /// Rewrite the torn MCAP FILE (no footer, torn last chunk: a recorder killed mid-write) into
    /// a valid file with summary and index, keeping every complete message; reports how many.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["topics", "all", "prefix", "split", "live"])]
    pub recover: Option<PathBuf>,
    /// Stop after S seconds (default: until SIGINT or SIGTERM).
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
    /// Also serve the topics over the Foxglove WebSocket protocol (`foxglove.sdk.v1` or the
    /// older `foxglove.websocket.v1`), at
    /// 127.0.0.1:8765 or at `--live=HOST:PORT`.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, require_equals = true, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// How long to wait for each topic's Multi-Buffer to appear, seconds.
    #[arg(long, value_name = "S", default_value_t = 5.0)]
    pub wait: f64,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
    /// Owners to trust.
    #[command(flatten)]
    pub trust: super::readers::TrustFlags,
    /// Component name of this recorder in a run (set by `syncscan run`): its fifo readers are
    /// then named `<component>/<stream>` and, restarted after a crash, continue after the last
    /// entry they delivered.
    #[arg(long, value_name = "NAME")]
    pub component: Option<String>,
    /// Unix-epoch ns of the producers' global time 0 (set by `syncscan run`): added to every
    /// stamp written for viewers and kept in the MCAP metadata `syncscan`/`wall_clock_offset_ns`.
    /// Default: the first entry's arrival minus its stamp.
    #[arg(long, value_name = "NS", allow_negative_numbers = true)]
    pub wall_clock_offset_ns: Option<i64>,
    /// MCAP chunk compression: `zstd` or `none`.
    #[arg(long, value_name = "NAME", default_value = "zstd")]
    pub compression: String,
    /// The local frame range and image sensors are mounted on in `/tf_static` (default: the
    /// pose sensor's name, `world` without one).
    #[arg(long, value_name = "FRAME")]
    pub local_frame: Option<String>,
    /// Also serve the raw `syncscan/<topic>` wire channels on the live view (the `.info`
    /// channels are always served).
    #[arg(long, requires = "live")]
    pub live_raw: bool,
}

/// One topic in [`RecordJson`].
#[derive(Debug, Serialize)]
pub struct TopicJson {
    /// The Multi-Buffer topic.
    pub topic: String,
    /// Entries recorded.
    pub entries: u64,
    /// Wire bytes recorded.
    pub bytes: u64,
    /// Entries the recorder's reader lost.
    pub dropped: u64,
    /// Entries that did not decode (recorded raw only).
    pub undecodable: u64,
}

/// The `--json` document of `syncscan record`.
#[derive(Debug, Serialize)]
pub struct RecordJson {
    /// The MCAP file.
    pub out: PathBuf,
    /// Its size.
    pub file_bytes: u64,
    /// Seconds recorded.
    pub seconds: f64,
    /// The live view's port, if served.
    pub live_port: Option<u16>,
    /// Per topic.
    pub topics: Vec<TopicJson>,
}

/// The `--json` document of `syncscan record --recover`.
#[derive(Debug, Serialize)]
pub struct RecoverJson {
    /// The torn file read.
    pub input: PathBuf,
    /// The valid file written.
    pub output: PathBuf,
    /// The input's size.
    pub input_bytes: u64,
    /// Whether the input was complete already.
    pub was_complete: bool,
    /// Messages kept (all channels).
    pub messages: u64,
    /// Entries kept per Multi-Buffer topic (raw wire channels).
    pub topics: std::collections::BTreeMap<String, u64>,
    /// Why the input ended early (null for a complete input).
    pub torn: Option<String>,
}

fn recover(input: &std::path::Path, out: Option<&std::path::Path>, json: bool) -> anyhow::Result<()> {
    let output = out.unwrap_or(input);
    let r = syncscan_record::recover(input, output)?;
    let doc = RecoverJson {
        input: r.input,
        output: r.output,
        input_bytes: r.input_bytes,
        was_complete: r.was_complete,
        messages: r.messages,
        topics: r.topics,
        torn: r.torn,
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        for (t, n) in &doc.topics {
            println!("{t:<40} {n:>9}");
        }
        println!(
            "kept {} messages of {} ({}) in {}",
            doc.messages,
            doc.input.display(),
            doc.torn
                .as_deref()
                .map_or("complete".to_string(), |t| format!("torn: {t}")),
            doc.output.display()
        );
    }
    Ok(())
}

/// Runs `syncscan record`.
pub fn run(args: Args) -> anyhow::Result<()> {
    args.trust.apply()?;
    syncscan_shm::set_component_name(args.component.as_deref());
    if let Some(input) = &args.recover {
        return recover(input, args.out.as_deref(), args.json);
    }
    let first = args.out.clone().context("--out is required")?;
    // A restart (`--split` and the first part exists): record into the next part at once, and
    // make the parts before it valid files once the readers are attached (the repair of a large
    // torn part takes a while; entries published meanwhile are already being recorded).
    let earlier = if args.split {
        syncscan_record::split::parts(&first).len()
    } else {
        0
    };
    let out = syncscan_record::split::part_path(&first, earlier);
    let mut topics = args.topics.clone();
    if args.all || args.prefix.is_some() {
        let prefix = args.prefix.as_ref().map(|p| format!("{p}."));
        for t in syncscan_shm::admin::list_topics().context("list topics")? {
            let wanted = args.all || prefix.as_ref().is_some_and(|p| t.starts_with(p.as_str()));
            if wanted && !topics.contains(&t) {
                topics.push(t);
            }
        }
    }
    anyhow::ensure!(!topics.is_empty(), "no topics to record");
    anyhow::ensure!(
        args.wait.is_finite() && args.wait >= 0.0,
        "--wait must be a non-negative number"
    );
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    // A restart: the readers resume where the last recorder committed (its part's commit log).
    let resume = if earlier > 0 {
        syncscan_record::split::last_commit_before(&first, earlier)
            .unwrap_or_else(|e| {
                tracing::warn!(error = %e, "cannot read the commit log of the earlier part");
                None
            })
            .map(|r| r.topics)
            .unwrap_or_default()
    } else {
        Default::default()
    };
    let options = CaptureOptions {
        wait_for_segment: Duration::from_secs_f64(args.wait),
        resume,
        ..Default::default()
    };
    let compression = syncscan_record::Compression::from_name(&args.compression).with_context(|| {
        format!(
            "--compression {:?}: one of {}",
            args.compression,
            syncscan_record::Compression::NAMES.join(", ")
        )
    })?;
    let rec_options = syncscan_record::RecorderOptions {
        compression,
        logger: syncscan_record::LoggerOptions {
            wall_clock_offset_ns: args.wall_clock_offset_ns,
            local_frame: args.local_frame.clone(),
            ..Default::default()
        },
        live: syncscan_record::LiveOptions { raw: args.live_raw },
    };
    let mut rec = Recorder::create_with(&out, &rec_options).with_context(|| format!("create {}", out.display()))?;
    let live_port = match &args.live {
        Some(addr) => Some(
            rec.serve_live(addr)
                .with_context(|| format!("serve the live view on {addr}"))?,
        ),
        None => None,
    };
    rec.capture(&topics, &options).context("attach to the topics")?;
    // The parts before this one are repaired on a thread of their own: the repair of a large
    // torn part takes seconds (more in a debug build), and meanwhile the loop below must go on
    // writing the file and committing the readers' positions, or a successor would find the
    // entries of those seconds overwritten.
    let cancel_repair = Arc::new(AtomicBool::new(false));
    let repair = if earlier > 0 {
        let (first, cancel) = (first.clone(), Arc::clone(&cancel_repair));
        let h = std::thread::Builder::new()
            .name("record-repair".into())
            .spawn(move || repair_parts(&first, earlier, &cancel))
            .context("start the repair of the earlier parts")?;
        Some(h)
    } else {
        None
    };
    if let Some(p) = live_port {
        eprintln!("live view: ws://127.0.0.1:{p} (Foxglove: open connection, Foxglove WebSocket)");
    }
    eprintln!(
        "recording {} topic(s) to {} (Ctrl-C to stop)",
        topics.len(),
        out.display()
    );
    let start = Instant::now();
    let limit = args.seconds.map(Duration::from_secs_f64);
    // The chunk in memory is written out every 250 ms: a recorder killed with `kill -9` loses
    // at most the last quarter second of entries (the file is then recovered by `--recover` or `--split`).
    let mut flushed = Instant::now();
    while !stop.load(Ordering::Relaxed) && limit.is_none_or(|l| start.elapsed() < l) {
        std::thread::sleep(Duration::from_millis(20));
        if flushed.elapsed() >= Duration::from_millis(250) {
            flushed = Instant::now();
            if let Err(e) = rec.flush() {
                tracing::warn!(file = %out.display(), error = %e, "cannot flush the recording");
            }
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let summary = rec.finish().context("finish the recording");
    // A repair still running is cancelled (the stop must not wait for it; the run's summary
    // repairs what is left torn) and waited for, so that it leaves no temporary file.
    cancel_repair.store(true, Ordering::Relaxed);
    if let Some(h) = repair {
        let _ = h.join();
    }
    let summary = summary?;
    let doc = RecordJson {
        out: summary.path.clone(),
        file_bytes: summary.file_bytes,
        seconds,
        live_port,
        topics: summary
            .topics
            .iter()
            .map(|t| TopicJson {
                topic: t.topic.clone(),
                entries: t.stats.entries,
                bytes: t.stats.bytes,
                dropped: t.dropped,
                undecodable: t.stats.undecodable,
            })
            .collect(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!("{:<40} {:>9} {:>12} {:>8}", "topic", "entries", "bytes", "dropped");
        for t in &doc.topics {
            println!("{:<40} {:>9} {:>12} {:>8}", t.topic, t.entries, t.bytes, t.dropped);
        }
        println!(
            "wrote {} ({} bytes, {:.1} s)",
            doc.out.display(),
            doc.file_bytes,
            doc.seconds
        );
    }
    Ok(())
}

/// Makes the parts of the set `first` before part `earlier` valid files (see
/// [`syncscan_record::split::repair_before`]); what was recovered goes to stderr, and a part
/// that cannot be repaired is reported and left as it is: recording goes on.
fn repair_parts(first: &std::path::Path, earlier: usize, cancel: &AtomicBool) {
    match syncscan_record::split::repair_before_cancellable(first, earlier, cancel) {
        Ok(fixed) => {
            for (part, r) in fixed.into_iter().filter_map(|(p, r)| r.map(|r| (p, r))) {
                eprintln!(
                    "recovered {} after a crash: kept {} messages ({})",
                    part.display(),
                    r.messages,
                    r.torn.as_deref().unwrap_or("complete")
                );
            }
        }
        Err(syncscan_record::RecoverError::Cancelled { path }) => {
            eprintln!("stopped before {} was repaired: it is left torn", path.display());
        }
        Err(e) => tracing::warn!(error = %e, "cannot repair an earlier part of the recording"),
    }
}
