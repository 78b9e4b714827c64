//! The recorder of a run: `syncscan record` (or, in-process, a thread doing the same) over the
//! recorded streams and the mesh deltas of a surface app, serving the live view if asked.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use super::{Plan, SOURCE_RESTARTS};
use crate::config::NodeKind;
use crate::nodes;
use crate::supervisor::{ComponentError, ComponentSpec, Launch, Stage, ThreadBody};

/// The recorder, if the pipeline has a `[record]`.
pub(super) fn recorder(plan: &Plan<'_>) -> Option<ComponentSpec> {
    let (p, files) = (plan.p, &plan.files);
    let rec = p.record.as_ref()?;
    let mut topics: Vec<String> = rec.topics.iter().map(|t| format!("{}.{t}", plan.prefix)).collect();
    // The mesh deltas of a surface app (a `foxglove.SceneUpdate` channel), last: the
    // capture waits for the app to create the buffer once the sensor readers are attached.
    if p.apps.iter().any(|a| a.node == NodeKind::Surface) {
        topics.push(format!("{}.mesh", plan.prefix));
    }
    // The fused points of every surface app (`[record] fused = true`).
    if rec.fused {
        for a in p.apps.iter().filter(|a| a.node == NodeKind::Surface) {
            topics.push(format!("{}.{}.points", plan.prefix, a.name));
        }
    }
    // The augmented live image of a view app (a `foxglove.RawImage` channel), created once
    // the app has attached to its camera.
    if p.apps.iter().any(|a| a.augment.is_some()) {
        topics.push(format!("{}.{}", plan.prefix, nodes::augment::AUGMENTED_STREAM));
    }
    let mcap = files.dir.join(&rec.out);
    // Global time 0 on the wall clock (`crate::wallclock`): every stamp for viewers is on it.
    let wall = crate::wallclock::offset_of(&files.dir, plan.clock);
    let launch = if plan.in_process {
        let (topics, mcap, live, stats) = (topics.clone(), mcap.clone(), p.live.clone(), files.stats("record"));
        let options = syncscan_record::RecorderOptions {
            compression: rec.compression,
            logger: syncscan_record::LoggerOptions {
                wall_clock_offset_ns: Some(wall),
                local_frame: None,
                ..Default::default()
            },
            live: syncscan_record::LiveOptions { raw: rec.live_raw },
        };
        let body: ThreadBody = Arc::new(move |stop| {
            record_thread(&topics, &mcap, live.as_deref(), &options, &stats, &stop).map_err(ComponentError::failed)
        });
        Launch::Thread(body)
    } else {
        let mut a: Vec<String> = vec!["record".into()];
        a.extend(topics.iter().cloned());
        a.extend([
            "--out".into(),
            mcap.display().to_string(),
            "--wait".into(),
            "20".into(),
            "--split".into(),
            "--json".into(),
            "--component".into(),
            "record".into(),
            "--wall-clock-offset-ns".into(),
            wall.to_string(),
            "--compression".into(),
            rec.compression.name().into(),
        ]);
        a.extend(plan.trust_args());
        if let Some(l) = &p.live {
            a.push(format!("--live={l}"));
            if rec.live_raw {
                a.push("--live-raw".into());
            }
        }
        plan.process(a, Some(files.stats("record")))
    };
    Some(ComponentSpec {
        name: "record".into(),
        launch,
        stage: Stage::Recorder,
        // Restarted like every other component: it continues into the next part of a split
        // recording (`recording_1.mcap`, ...; `syncscan record --split`). The limit counts
        // crashes within a minute (a crash loop gives up; the chaos run kills it often).
        max_restarts: SOURCE_RESTARTS,
        log: Some(files.log("record")),
    })
}

/// Why the recorder thread failed.
#[derive(Debug, thiserror::Error)]
enum RecorderError {
    /// Recording failed.
    #[error(transparent)]
    Record(#[from] syncscan_record::RecordError),
    /// The thread repairing the parts of an earlier recorder of the run could not start.
    #[error("cannot start the repair of the earlier parts: {0}")]
    Thread(std::io::Error),
    /// The stats file could not be written.
    #[error(transparent)]
    Stats(#[from] nodes::NodeError),
}

/// The recorder as a thread: the same document as `syncscan record --json`.
fn record_thread(
    topics: &[String],
    mcap: &Path,
    live: Option<&str>,
    options: &syncscan_record::RecorderOptions,
    stats: &Path,
    stop: &AtomicBool,
) -> Result<(), RecorderError> {
    // A restart within the run (the run removed the parts of earlier runs at its start): the
    // parts so far are made complete and kept, and this one records into the next part.
    let earlier = syncscan_record::split::parts(mcap).len();
    let part = syncscan_record::split::part_path(mcap, earlier);
    let mut rec = syncscan_record::Recorder::create_with(&part, options)?;
    if let Some(addr) = live {
        rec.serve_live(addr)?;
    }
    // The readers resume where the last recorder committed (its part's commit log).
    let resume = syncscan_record::split::last_commit_before(mcap, earlier)
        .unwrap_or_else(|e| {
            tracing::warn!(error = %e, "cannot read the commit log of the earlier part");
            None
        })
        .map(|r| r.topics)
        .unwrap_or_default();
    let options = syncscan_record::CaptureOptions {
        wait_for_segment: Duration::from_secs(20),
        resume,
        ..Default::default()
    };
    rec.capture(topics, &options)?;
    // On a thread of its own (as `syncscan record` does): the flushes below, which commit the
    // readers' positions, must not wait for the repair of a large torn part. A part that
    // cannot be repaired is reported and left as it is: recording goes on.
    let first = mcap.to_owned();
    let cancel = Arc::new(AtomicBool::new(false));
    let cancel2 = Arc::clone(&cancel);
    let repair = std::thread::Builder::new()
        .name("record-repair".into())
        .spawn(
            move || match syncscan_record::split::repair_before_cancellable(&first, earlier, &cancel2) {
                Ok(_) | Err(syncscan_record::RecoverError::Cancelled { .. }) => {}
                Err(e) => tracing::warn!(error = %e, "cannot repair an earlier part of the recording"),
            },
        )
        .map_err(RecorderError::Thread)?;
    let mut flushed = std::time::Instant::now();
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(20));
        // At most a quarter second of entries is lost if the process dies (see `syncscan record`).
        if flushed.elapsed() >= Duration::from_millis(250) {
            flushed = std::time::Instant::now();
            rec.flush()?;
        }
    }
    let s = rec.finish();
    // Cancelled if still running: the stop does not wait for it (the summary repairs the rest).
    cancel.store(true, Ordering::Relaxed);
    let _ = repair.join();
    let s = s?;
    let doc = serde_json::json!({
        "out": s.path,
        "file_bytes": s.file_bytes,
        "topics": s.topics.iter().map(|t| serde_json::json!({
            "topic": t.topic, "entries": t.stats.entries, "bytes": t.stats.bytes,
            "dropped": t.dropped, "undecodable": t.stats.undecodable,
        })).collect::<Vec<_>>(),
    });
    Ok(nodes::write_json_atomic(stats, &doc)?)
}
