//! `syncscan node surface`: online surface reconstruction as its own process (issue #8).
//!
//! Range streams and the pose stream are read with the **fifo** pattern (nothing lost to slow
//! meshing); each range stream has its own [`Fuser`] that places its frames in the world with
//! the pose interpolated at the frame's stamp. The fused point batches go through the node's
//! own Multi-Buffer `<prefix>.<app>.points` into a [`SurfaceNode`] (from `syncscan-apps`),
//! which integrates them, colours the model from the camera read with the **latest** pattern,
//! and publishes mesh deltas (one `MeshChunk` entry per changed chunk, read with the **fifo**
//! pattern) on `<prefix>.mesh`. On stop (or when every range stream has closed) the node drains
//! its inputs, publishes the last deltas and writes the whole mesh as binary PLY.
//!
//! Its `extra` figures: `mesh_lag_p50_ms` / `_p99_ms` / `_max_ms` (from a range frame's stamp
//! to the publication of the first delta of the update that integrated it), per range stream
//! in `mesh_lag_by_stream` together with the part of it the node is responsible for,
//! `node_p50_ms` / `node_p99_ms` (from the frame's arrival in this node to that publication;
//! the rest is the sensor's own delivery latency, e.g. the stereo scanner's matching, and the
//! wait for the pose after the stamp), and over all streams `mesh_node_lag_p50_ms` /
//! `_p99_ms`; `deltas`,
//! `delta_bytes_p99`, `too_large` (0: every entry is one chunk), and the node's resident memory
//! over time (`rss_mb_over_time`, every 10 s).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::json;
use syncscan_apps::surface::node::{NodeStats, SurfaceNode, SurfaceNodeConfig};
use syncscan_apps::surface::{checkpoint, ply, Histogram};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{PointBatchView, PoseSample, SensorModel, Stamp, SyncKind};
use syncscan_fusion::{Fuser, FuserConfig, PoseTrack, TrackConfig};
use syncscan_shm::{FifoOptions, FifoReader, WriterOptions};

use super::{aligned, is_closed, write_atomic, InputStats, NodeCtx, NodeError, NodeReport, StatsWriter};

/// Arguments of the surface node.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceArgs {
    /// App name (names its points buffer).
    pub name: String,
    /// Range streams (fifo).
    pub range: Vec<String>,
    /// The pose stream (fifo).
    pub pose: String,
    /// The camera stream (latest), if any.
    pub camera: Option<String>,
    /// Voxel edge, m.
    pub voxel: f32,
    /// Measurements farther than this from their sensor are not integrated, m (the TSDF's
    /// `depth_max`: 3 m suits the modeller's close-range sensors; a lidar wants more).
    pub max_range: f32,
    /// Slot capacity of the mesh buffer, bytes.
    pub mesh_capacity: usize,
    /// Where to write the final mesh.
    pub out: Option<PathBuf>,
    /// Least time between two mesh publications.
    pub publish_interval: Duration,
    /// On stop, at most this long is spent integrating what is still queued.
    pub drain: Duration,
    /// Where the model is checkpointed (every [`CHECKPOINT_INTERVAL`] while it changes) and
    /// restored from at start, so that a node restarted after a crash continues its model
    /// instead of rebuilding it (under `syncscan run`; removed at a clean stop). What was
    /// integrated after the last checkpoint is not in the restored model.
    pub checkpoint: Option<PathBuf>,
}

/// How often the surface node checkpoints a changing model ([`SurfaceArgs::checkpoint`]).
pub const CHECKPOINT_INTERVAL: Duration = Duration::from_secs(10);

struct RangeIn {
    name: String,
    reader: FifoReader,
    fuser: Fuser,
    id: u32,
    closed: bool,
}

fn buf_err(topic: &str) -> impl Fn(String) -> NodeError + '_ {
    move |detail| NodeError::Buffer {
        topic: topic.to_string(),
        detail,
    }
}

/// Runs the surface node until stop or until every range stream has closed.
pub fn run(args: &SurfaceArgs, ctx: &NodeCtx) -> Result<NodeReport, NodeError> {
    if args.range.is_empty() {
        return Err(NodeError::Config(
            "the surface node needs at least one range stream".into(),
        ));
    }
    if !(args.voxel.is_finite() && args.voxel > 0.0) {
        return Err(NodeError::Config(format!("voxel size {} must be positive", args.voxel)));
    }
    if !(args.max_range.is_finite() && args.max_range > 0.1) {
        return Err(NodeError::Config(format!(
            "maximum range {} m must be more than the minimum depth, 0.1 m",
            args.max_range
        )));
    }
    let pose_info = ctx.sensor_info(&args.pose)?;
    let pose_topic = ctx.topic(&args.pose);
    ctx.wait_for(&pose_topic)?;
    let mut pose_reader = FifoReader::open_as_component(&pose_topic, FifoOptions::default())
        .map_err(|e| buf_err(&pose_topic)(e.to_string()))?;
    let mut ranges = Vec::new();
    let mut max_cells = 1usize;
    for name in &args.range {
        let info = ctx.sensor_info(name)?;
        let SensorModel::Range { nu, nv, model } = &info.model else {
            return Err(NodeError::Stream {
                topic: ctx.topic(name),
                detail: "is not a range stream".into(),
            });
        };
        max_cells = max_cells.max(*nu as usize * *nv as usize);
        let cfg = FuserConfig::new(info.id, model.clone(), pose_info.id, info.local_t_sensor);
        let fuser = Fuser::new(cfg).map_err(|e| NodeError::Config(format!("fusing {name}: {e}")))?;
        let topic = ctx.topic(name);
        ctx.wait_for(&topic)?;
        let reader = FifoReader::open_as_component(&topic, FifoOptions::default())
            .map_err(|e| buf_err(&topic)(e.to_string()))?;
        ranges.push(RangeIn {
            name: name.clone(),
            reader,
            fuser,
            id: info.id,
            closed: false,
        });
    }

    // The fused frames' buffer, read by the SurfaceNode with the fifo pattern.
    let points_topic = ctx.topic(&format!("{}.points", args.name));
    let pts = vec![[0f32; 3]; max_cells];
    let points_len = Message::PointBatch(PointBatchView {
        origin: [0.0; 3],
        points: &pts,
        intensity: &[],
    })
    .encoded_len();
    let mut points_writer = WriterOptions::new(&points_topic)
        .slots(32)
        .capacity(points_len.next_multiple_of(64))
        .create()
        .map_err(|e| buf_err(&points_topic)(e.to_string()))?;
    drop(pts);

    let mut cfg = SurfaceNodeConfig::new(&ctx.prefix, args.voxel);
    cfg.recon.tsdf.depth_max = args.max_range;
    cfg.points_topic = points_topic.clone();
    cfg.mesh_topic = ctx.topic("mesh");
    cfg.mesh_capacity = args.mesh_capacity;
    cfg.publish_interval = args.publish_interval;
    cfg.camera_topic = args.camera.as_ref().map(|c| ctx.topic(c));
    let recon_cfg = cfg.recon.clone();
    let mut node = SurfaceNode::open(cfg).map_err(|e| NodeError::App(e.to_string()))?;
    let mut restored = None;
    if let Some(path) = &args.checkpoint {
        // A restart: the model of the crashed node. A checkpoint that cannot be used is
        // reported, and the model starts empty.
        match checkpoint::load(&recon_cfg, path) {
            Ok(Some(rec)) => {
                tracing::info!(
                    checkpoint = %path.display(),
                    blocks = rec.grid().block_count(),
                    frames = rec.frames(),
                    "restored the model of the previous surface node"
                );
                restored = Some(Restored {
                    frames: rec.frames(),
                    blocks: rec.grid().block_count(),
                });
                node.restore(rec);
            }
            Ok(None) => {}
            Err(e) => tracing::warn!(error = %e, "cannot restore the model; starting from an empty one"),
        }
    }
    // Camera poses come from the same pose stream (kept in a track shared with the node).
    let track = Arc::new(Mutex::new(
        PoseTrack::new(pose_info.id, TrackConfig::default()).map_err(|e| NodeError::Config(e.to_string()))?,
    ));
    if let Some(cam) = &args.camera {
        let info = ctx.sensor_info(cam)?;
        let SensorModel::Camera(model) = info.model else {
            return Err(NodeError::Stream {
                topic: ctx.topic(cam),
                detail: "is not a camera stream".into(),
            });
        };
        ctx.wait_for(&ctx.topic(cam))?;
        let t = track.clone();
        let local_t_camera = info.local_t_sensor;
        let poses = move |stamp: Stamp| {
            let t = t.lock().unwrap_or_else(|p| p.into_inner());
            t.lookup(stamp).ok().map(|l| l.pose.compose(&local_t_camera))
        };
        node = node
            .with_camera(model, Box::new(poses))
            .map_err(|e| NodeError::App(e.to_string()))?;
    }

    let mut report = NodeReport::new("surface");
    for r in &ranges {
        report.inputs.insert(r.name.clone(), InputStats::new("fifo"));
    }
    report.inputs.insert(args.pose.clone(), InputStats::new("fifo"));

    // Reconstruction in its own thread, so that the fusion loop below consumes the fifo inputs
    // as they arrive while a frame is integrated or a mesh is published.
    let published = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let shared = Arc::new(Mutex::new(RecState {
        restored,
        ..RecState::default()
    }));
    // When each range frame arrived here (global ns), for the node's part of the mesh lag.
    let arrivals: Arc<Mutex<Arrivals>> = Arc::default();
    let recon = {
        let (published, done, shared) = (published.clone(), done.clone(), shared.clone());
        let (clock, drain, out, arrivals) = (ctx.clock, args.drain, args.out.clone(), arrivals.clone());
        let ckpt = args.checkpoint.clone();
        std::thread::Builder::new()
            .name("surface-recon".into())
            .spawn(move || {
                let sh = Shared {
                    published: &published,
                    done: &done,
                    state: &shared,
                    arrivals: &arrivals,
                };
                reconstruct(node, &clock, &sh, drain, out.as_deref(), ckpt.as_deref())
            })
            .map_err(|e| NodeError::App(format!("cannot start the reconstruction thread: {e}")))?
    };

    let mut stats = StatsWriter::new(ctx.stats.clone());
    let mut rss = RssSeries::default();
    let mut seq = 0u64;
    let mut pose_closed = false;
    loop {
        let stopping = ctx.stopped() || recon.is_finished();
        let mut got = 0usize;
        // Poses first, so that the range frames of this turn find their bracketing samples.
        if !pose_closed {
            loop {
                match pose_reader.try_next() {
                    Ok(Some(e)) => {
                        got += 1;
                        let now = ctx.clock.now();
                        let b = aligned(e.bytes());
                        if let Ok((h, Message::Pose(p))) = wire::decode(b.bytes()) {
                            let s = PoseSample::from_message(&h, &p);
                            if let Some(st) = report.inputs.get_mut(&args.pose) {
                                st.consumed(h.meta.stamp, now);
                            }
                            track.lock().unwrap_or_else(|p| p.into_inner()).push(s);
                            for r in &mut ranges {
                                r.fuser.push_pose(s);
                            }
                        }
                    }
                    Ok(None) => break,
                    Err(e) if is_closed(&e) => {
                        pose_closed = true;
                        break;
                    }
                    Err(syncscan_shm::RecvError::WriterDead { .. }) => break,
                    Err(e) => return Err(buf_err(&pose_topic)(e.to_string())),
                }
            }
        }
        for r in &mut ranges {
            if r.closed {
                continue;
            }
            loop {
                match r.reader.try_next() {
                    Ok(Some(e)) => {
                        got += 1;
                        let now = ctx.clock.now();
                        let b = aligned(e.bytes());
                        if let Ok((h, Message::RangeImage(view))) = wire::decode(b.bytes()) {
                            if h.meta.sensor_id == r.id {
                                r.fuser.push_range(&h.meta, view);
                                arrivals
                                    .lock()
                                    .unwrap_or_else(|p| p.into_inner())
                                    .insert(r.id, h.meta.stamp, now);
                                if let Some(st) = report.inputs.get_mut(&r.name) {
                                    st.consumed(h.meta.stamp, now);
                                }
                            }
                        }
                    }
                    Ok(None) => break,
                    Err(e) if is_closed(&e) => {
                        r.closed = true;
                        break;
                    }
                    Err(syncscan_shm::RecvError::WriterDead { .. }) => break,
                    Err(e) => return Err(buf_err(&ctx.topic(&r.name))(e.to_string())),
                }
            }
            if r.closed || stopping {
                r.fuser.finish();
            }
            while let Some(frame) = r.fuser.poll() {
                let meta = Meta {
                    sensor_id: frame.sensor_id,
                    sequence: seq,
                    stamp: frame.stamp,
                    sync: SyncKind::HSynced,
                };
                let msg = Message::PointBatch(frame.points.view());
                let mut loan = points_writer
                    .loan()
                    .map_err(|e| buf_err(&points_topic)(e.to_string()))?;
                let n = wire::encode(&msg, &meta, loan.buf_mut()).map_err(|e| buf_err(&points_topic)(e.to_string()))?;
                loan.publish(n, frame.stamp)
                    .map_err(|e| buf_err(&points_topic)(e.to_string()))?;
                seq += 1;
                published.store(seq, Ordering::Release);
                r.fuser.recycle(frame);
            }
        }
        let finishing = stopping || ranges.iter().all(|r| r.closed);
        for r in &ranges {
            if let Some(st) = report.inputs.get_mut(&r.name) {
                st.drops = r.reader.dropped();
            }
        }
        if let Some(st) = report.inputs.get_mut(&args.pose) {
            st.drops = pose_reader.dropped();
        }
        if finishing {
            done.store(true, Ordering::Release);
            break;
        }
        if stats.due() {
            rss.sample(ctx.clock.now());
            report.extra = extra(&shared.lock().unwrap_or_else(|p| p.into_inner()), &ranges, &rss);
            stats.maybe_write(&mut report, false)?;
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let result = recon
        .join()
        .unwrap_or_else(|_| Err(NodeError::App("the reconstruction thread panicked".into())));
    rss.sample(ctx.clock.now());
    report.extra = extra(&shared.lock().unwrap_or_else(|p| p.into_inner()), &ranges, &rss);
    stats.maybe_write(&mut report, true)?;
    result?;
    Ok(report)
}

/// Arrival times (global ns) of range frames in this node, by stamp and sensor, until their
/// first delta is published. Frames that changed nothing never get one: entries more than
/// [`Arrivals::KEEP_NS`] older than the newest are forgotten, so the map stays bounded.
#[derive(Debug, Default)]
struct Arrivals {
    map: BTreeMap<(i64, u32), i64>,
    newest: i64,
}

impl Arrivals {
    const KEEP_NS: i64 = 30_000_000_000;

    fn insert(&mut self, sensor: u32, stamp: Stamp, now: Stamp) {
        self.map.insert((stamp.0, sensor), now.0);
        if stamp.0 > self.newest {
            self.newest = stamp.0;
            let cutoff = self.newest - Self::KEEP_NS;
            if self.map.first_key_value().is_some_and(|(k, _)| k.0 < cutoff) {
                self.map = self.map.split_off(&(cutoff, 0));
            }
        }
    }

    fn take(&mut self, sensor: u32, stamp: Stamp) -> Option<i64> {
        self.map.remove(&(stamp.0, sensor))
    }
}

/// What the fusion loop and the reconstruction thread share.
struct Shared<'a> {
    published: &'a AtomicU64,
    done: &'a AtomicBool,
    state: &'a Mutex<RecState>,
    arrivals: &'a Mutex<Arrivals>,
}

/// What the reconstruction thread reports.
#[derive(Clone, Debug, Default)]
struct RecState {
    stats: NodeStats,
    /// Mesh lag, ns (constant memory however long the run).
    mesh_lag: Histogram,
    /// Mesh lag by range sensor id.
    mesh_lag_by_sensor: BTreeMap<u32, Histogram>,
    /// The node's part of the mesh lag (arrival here to the first delta), ns.
    node_lag: Histogram,
    /// The same by range sensor id.
    node_lag_by_sensor: BTreeMap<u32, Histogram>,
    delta_bytes_p99: Option<u64>,
    delta_bytes_max: Option<u64>,
    /// The model's TSDF blocks (restored ones included).
    blocks: usize,
    /// Range frames in the model (restored ones included).
    model_frames: u64,
    /// What this node restored from the checkpoint of a crashed predecessor.
    restored: Option<Restored>,
}

/// The model a restarted node took over from its predecessor's checkpoint.
#[derive(Clone, Copy, Debug)]
struct Restored {
    frames: u64,
    blocks: usize,
}

/// The process's resident memory every 10 s (at most [`RssSeries::MAX`] points: the spacing
/// doubles when it fills up).
#[derive(Clone, Debug, Default)]
struct RssSeries {
    points: Vec<(f64, f64)>,
    last: Option<i64>,
    step_ns: i64,
}

impl RssSeries {
    const MAX: usize = 720;

    fn sample(&mut self, now: Stamp) {
        let step = self.step_ns.max(10_000_000_000);
        if self.last.is_some_and(|t| now.0 - t < step) {
            return;
        }
        let Some(mb) = rss_mb() else { return };
        self.last = Some(now.0);
        self.points.push((now.0 as f64 * 1e-9, mb));
        if self.points.len() >= Self::MAX {
            let mut k = 0;
            self.points.retain(|_| {
                k += 1;
                k % 2 == 1
            });
            self.step_ns = 2 * step;
        }
    }
}

/// `VmRSS` of this process, MB (Linux; `None` elsewhere).
fn rss_mb() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let kb: f64 = s
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()?;
    Some(kb / 1024.0)
}

/// The reconstruction thread: integrates the fused frames, publishes meshes, and when `done`
/// drains the frames published so far (bounded by `drain`) and writes the PLY.
fn reconstruct(
    mut node: SurfaceNode,
    clock: &syncscan_core::Clock,
    sh: &Shared<'_>,
    drain: Duration,
    out: Option<&std::path::Path>,
    ckpt: Option<&std::path::Path>,
) -> Result<(), NodeError> {
    let (published, done, shared) = (sh.published, sh.done, sh.state);
    let app = |e: syncscan_apps::surface::node::NodeError| NodeError::App(e.to_string());
    let report = |node: &mut SurfaceNode| {
        let delivered = node.take_delivered();
        let now = clock.now();
        let arrived: Vec<Option<i64>> = {
            let mut a = sh.arrivals.lock().unwrap_or_else(|p| p.into_inner());
            delivered.iter().map(|(id, s)| a.take(*id, *s)).collect()
        };
        let mut st = shared.lock().unwrap_or_else(|p| p.into_inner());
        for ((id, s), at) in delivered.into_iter().zip(arrived) {
            let lag = (now.0 - s.0).max(0) as u64;
            st.mesh_lag.record(lag);
            st.mesh_lag_by_sensor.entry(id).or_default().record(lag);
            if let Some(at) = at {
                let lag = (now.0 - at).max(0) as u64;
                st.node_lag.record(lag);
                st.node_lag_by_sensor.entry(id).or_default().record(lag);
            }
        }
        st.stats = node.stats();
        st.delta_bytes_p99 = node.delta_sizes().quantile(0.99);
        st.delta_bytes_max = node.delta_sizes().max();
        st.blocks = node.reconstructor().grid().block_count();
        st.model_frames = node.reconstructor().frames();
    };
    let mut saved = (Instant::now(), node.reconstructor().frames());
    loop {
        let finishing = done.load(Ordering::Acquire);
        node.step(Duration::from_millis(20)).map_err(app)?;
        report(&mut node);
        if finishing {
            break;
        }
        if let Some(path) = ckpt {
            let frames = node.reconstructor().frames();
            if saved.0.elapsed() >= CHECKPOINT_INTERVAL && frames != saved.1 {
                if let Err(e) = checkpoint::save(node.reconstructor(), path) {
                    tracing::warn!(error = %e, "cannot checkpoint the model");
                }
                saved = (Instant::now(), frames);
            }
        }
    }
    let until = Instant::now() + drain;
    let target = published.load(Ordering::Acquire);
    while node.stats().frames + node.stats().skipped < target && Instant::now() < until {
        node.step(Duration::from_millis(50)).map_err(app)?;
        report(&mut node);
    }
    node.flush(
        until
            .saturating_duration_since(Instant::now())
            .max(Duration::from_secs(1)),
    )
    .map_err(app)?;
    report(&mut node);
    if let Some(out) = out {
        let rec = node.reconstructor();
        write_atomic(out, &ply::to_binary(&rec.mesh(), &rec.ply_comments()))?;
    }
    // A clean stop: no successor will need the model.
    if let Some(path) = ckpt {
        let _ = std::fs::remove_file(path);
    }
    Ok(())
}

fn extra(rec: &RecState, ranges: &[RangeIn], rss: &RssSeries) -> serde_json::Value {
    let st = rec.stats;
    let mut fusion = BTreeMap::new();
    for r in ranges {
        let s = r.fuser.stats();
        let drops: BTreeMap<&str, u64> = s.drops().map(|(k, n)| (k.name(), n)).collect();
        fusion.insert(
            r.name.clone(),
            json!({"received": s.received, "fused": s.fused, "waited": s.waited, "dropped": drops}),
        );
    }
    let ms = |x: Option<u64>| x.map(|x| x as f64 * 1e-6);
    let mut by_stream = BTreeMap::new();
    for r in ranges {
        if let Some(h) = rec.mesh_lag_by_sensor.get(&r.id) {
            let node = rec.node_lag_by_sensor.get(&r.id);
            by_stream.insert(
                r.name.clone(),
                json!({
                    "p50_ms": ms(h.quantile(0.5)),
                    "p99_ms": ms(h.quantile(0.99)),
                    "max_ms": ms(h.max()),
                    "frames": h.count(),
                    "node_p50_ms": ms(node.and_then(|n| n.quantile(0.5))),
                    "node_p99_ms": ms(node.and_then(|n| n.quantile(0.99))),
                }),
            );
        }
    }
    json!({
        "frames": st.frames,
        "images": st.images,
        "published": st.published,
        "triangles": st.triangles,
        "chunks": st.chunks,
        "points_dropped": st.dropped,
        "points_beyond_range": st.beyond_range,
        "blocks_refused": st.blocks_refused,
        "deltas": st.deltas,
        "delta_removals": st.removals,
        "delta_refreshes": st.refreshes,
        "delta_bytes": st.delta_bytes,
        "delta_bytes_p99": rec.delta_bytes_p99,
        "delta_bytes_max": rec.delta_bytes_max,
        "deltas_pending": st.pending,
        "backpressure": st.backpressure,
        "too_large": st.too_large,
        "fusion": fusion,
        "mesh_lag_p50_ms": ms(rec.mesh_lag.quantile(0.5)),
        "mesh_lag_p99_ms": ms(rec.mesh_lag.quantile(0.99)),
        "mesh_lag_max_ms": ms(rec.mesh_lag.max()),
        "mesh_lag_by_stream": by_stream,
        "mesh_node_lag_p50_ms": ms(rec.node_lag.quantile(0.5)),
        "mesh_node_lag_p99_ms": ms(rec.node_lag.quantile(0.99)),
        "blocks": rec.blocks,
        "model_frames": rec.model_frames,
        "restored_from_checkpoint": rec.restored.map(|r| json!({"frames": r.frames, "blocks": r.blocks})),
        "rss_mb": rss.points.last().map(|p| p.1),
        "rss_mb_over_time": rss.points,
    })
}
