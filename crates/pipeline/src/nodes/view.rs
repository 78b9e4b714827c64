//! `syncscan node view`: a viewer as its own process. It reads each input with its pattern
//! (normally **latest**: the newest entry each turn, skipping the rest), measures the latency
//! from acquisition to consumption, follows the mesh deltas if there are any (fifo, into a
//! [`ChunkModel`]: the model a live viewer shows), and prints a status line about once a second
//! (rate and latency per stream, triangles and chunks of the model). With `augment` it also
//! publishes the augmented live image: each camera image with that model drawn into it
//! ([`super::augment`], the stream `augmented`).

use std::time::{Duration, Instant};

use serde_json::json;
use syncscan_apps::surface::ChunkModel;
use syncscan_shm::{FifoOptions, FifoReader, LatestReader, ReaderOptions, SyncReader};

use super::{is_closed, InputStats, NodeCtx, NodeError, NodeReport, StatsWriter};
use crate::config::Pattern;

/// Arguments of the view node.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewArgs {
    /// Inputs: stream name and pattern.
    pub inputs: Vec<(String, Pattern)>,
    /// Also follow the mesh deltas of `<prefix>.mesh` (if it appears).
    pub mesh: bool,
    /// Time between two turns.
    pub interval: Duration,
    /// Print the status line (stderr).
    pub status: bool,
    /// Publish the augmented live image (the model drawn into this camera's images).
    pub augment: Option<super::augment::AugmentArgs>,
}

enum Reader {
    Latest(LatestReader, Option<u64>),
    Fifo(FifoReader),
    Sync(SyncReader),
}

struct In {
    name: String,
    reader: Reader,
    closed: bool,
    window: u64,
}

/// Runs the viewer until stop or until every input has closed.
pub fn run(args: &ViewArgs, ctx: &NodeCtx) -> Result<NodeReport, NodeError> {
    if args.inputs.is_empty() {
        return Err(NodeError::Config("the view node needs at least one input".into()));
    }
    let mut ins = Vec::new();
    let mut report = NodeReport::new("view");
    for (name, pattern) in &args.inputs {
        let topic = ctx.topic(name);
        ctx.wait_for(&topic)?;
        let e = |e: syncscan_shm::ReaderOpenError| NodeError::Buffer {
            topic: topic.clone(),
            detail: e.to_string(),
        };
        let reader = match pattern {
            Pattern::Latest => Reader::Latest(LatestReader::open(&topic, ReaderOptions::default()).map_err(e)?, None),
            Pattern::Fifo => Reader::Fifo(FifoReader::open_as_component(&topic, FifoOptions::default()).map_err(e)?),
            Pattern::Sync => Reader::Sync(SyncReader::open(&topic, ReaderOptions::default()).map_err(e)?),
        };
        report.inputs.insert(name.clone(), InputStats::new(pattern.name()));
        ins.push(In {
            name: name.clone(),
            reader,
            closed: false,
            window: 0,
        });
    }
    let mut augment = match &args.augment {
        Some(a) => Some(super::augment::Augment::open(ctx, a)?),
        None => None,
    };
    let mesh_topic = ctx.topic("mesh");
    let mut mesh: Option<FifoReader> = None;
    let mut model = ChunkModel::new();
    let (mut deltas, mut bad_deltas) = (0u64, 0u64);
    let mut stats = StatsWriter::new(ctx.stats.clone());
    let mut last_line = Instant::now();
    loop {
        let stopping = ctx.stopped();
        for i in &mut ins {
            if i.closed {
                continue;
            }
            let st = report
                .inputs
                .get_mut(&i.name)
                .ok_or_else(|| NodeError::App("input stats missing".into()))?;
            let res = match &mut i.reader {
                Reader::Latest(r, last) => match r.latest() {
                    Ok(Some(l)) if *last != Some(l.seq()) => {
                        *last = Some(l.seq());
                        st.consumed(l.stamp(), ctx.clock.now());
                        i.window += 1;
                        Ok(())
                    }
                    Ok(_) => Ok(()),
                    Err(e) => Err(e),
                },
                Reader::Fifo(r) => loop {
                    match r.try_next() {
                        Ok(Some(e)) => {
                            st.consumed(e.stamp(), ctx.clock.now());
                            i.window += 1;
                        }
                        Ok(None) => {
                            st.drops = r.dropped();
                            break Ok(());
                        }
                        Err(e) => break Err(e),
                    }
                },
                Reader::Sync(r) => loop {
                    match r.try_next() {
                        Ok(Some(l)) => {
                            st.consumed(l.stamp(), ctx.clock.now());
                            i.window += 1;
                        }
                        Ok(None) => {
                            st.drops = r.missed();
                            break Ok(());
                        }
                        Err(e) => break Err(e),
                    }
                },
            };
            match res {
                Ok(()) => {}
                Err(e) if is_closed(&e) => i.closed = true,
                Err(syncscan_shm::RecvError::WriterDead { .. }) => {}
                Err(e) => {
                    return Err(NodeError::Buffer {
                        topic: ctx.topic(&i.name),
                        detail: e.to_string(),
                    })
                }
            }
        }
        if args.mesh {
            if mesh.is_none() && syncscan_shm::wait_for_segment(&mesh_topic, Duration::ZERO).is_ok() {
                mesh = FifoReader::open(&mesh_topic, FifoOptions::default()).ok();
            }
            if let Some(m) = &mut mesh {
                // Every delta (a late start is healed by the node's rolling refresh); a bad one
                // is counted and skipped.
                while let Ok(Some(e)) = m.try_next() {
                    deltas += 1;
                    if let Err(err) = model.apply_entry(e.bytes()) {
                        bad_deltas += 1;
                        if bad_deltas <= 3 {
                            eprintln!("view: {err}");
                        }
                    }
                }
            }
        }
        if let Some(a) = &mut augment {
            a.turn(ctx, &model)?;
        }
        let all_closed = ins.iter().all(|i| i.closed);
        let finishing = stopping || all_closed;
        if args.status && last_line.elapsed() >= Duration::from_secs(1) {
            let dt = last_line.elapsed().as_secs_f64();
            last_line = Instant::now();
            let mut line = format!("view t={:6.1}s", ctx.clock.now().0 as f64 * 1e-9);
            for i in &mut ins {
                let lat = report.inputs[&i.name]
                    .latency_series
                    .last()
                    .map_or("-".to_string(), |(_, ms)| format!("{ms:.1}ms"));
                line.push_str(&format!("  {} {:.0}/s {lat}", i.name, i.window as f64 / dt));
                i.window = 0;
            }
            if args.mesh {
                line.push_str(&format!(
                    "  mesh {} tris in {} chunks",
                    model.triangle_count(),
                    model.chunk_count()
                ));
            }
            eprintln!("{line}");
        }
        report.extra = json!({
            "deltas_seen": deltas,
            "bad_deltas": bad_deltas,
            "mesh_dropped": mesh.as_ref().map_or(0, |m| m.dropped()),
            "triangles": model.triangle_count(),
            "chunks": model.chunk_count(),
            "augmented": augment.as_ref().map(|a| a.stats()),
        });
        if finishing {
            if let Some(a) = &mut augment {
                a.write_png()?;
            }
        }
        stats.maybe_write(&mut report, finishing)?;
        if finishing {
            break;
        }
        std::thread::sleep(args.interval);
    }
    Ok(report)
}
