//! `syncscan node explore`: work-cell exploration as its own process (issue #9). It reads the
//! newest range frame with the **latest** pattern (processing is slower than the sensor cycle,
//! so only the newest readings are used), places it in the world with the pose stream (every
//! sample, read fifo into a pose track, so the frame's pose is interpolated at its stamp between
//! neighbouring samples however slow the node's turns are),
//! inserts it into the occupancy map and plans the next best view from reachable candidates.

use std::time::{Duration, Instant};

use serde_json::json;
use syncscan_apps::explore::{
    look_at, Exploration, ExploreConfig, GridSpec, NbvPlanner, OccupancyMap, OccupancyParams, Reach, Strategy,
    ViewModel,
};
use syncscan_core::wire::{self, Message};
use syncscan_core::{range, PointBatch, Pose, PoseSample, RangeModel, SensorModel, Stamp};
use syncscan_fusion::{PoseTrack, TrackConfig};
use syncscan_shm::{FifoOptions, FifoReader, LatestReader, ReaderOptions};

use super::{is_closed, InputStats, NodeCtx, NodeError, NodeReport, StatsWriter};

/// A range stream and a pose stream read with the latest pattern; see the module docs.
pub(crate) struct LiveFrames {
    range_name: String,
    pose_name: String,
    range: LatestReader,
    /// Every pose sample (fifo), so the track around a frame's stamp is dense also when the
    /// node's turns are slow (the latest sample per turn left gaps of a turn's length, and a
    /// frame taken during a motion was interpolated across them).
    pose: FifoReader,
    track: PoseTrack,
    model: RangeModel,
    nu: u32,
    nv: u32,
    range_id: u32,
    local_t_sensor: Pose,
    last_range: Option<u64>,
    /// A frame waiting for a pose sample after its stamp.
    waiting: Option<(Stamp, Vec<f32>)>,
    points: Vec<[f32; 3]>,
    pub(crate) range_closed: bool,
    pub(crate) unposed: u64,
}

impl LiveFrames {
    pub(crate) fn open(ctx: &NodeCtx, range_name: &str, pose_name: &str) -> Result<LiveFrames, NodeError> {
        let info = ctx.sensor_info(range_name)?;
        let pose_info = ctx.sensor_info(pose_name)?;
        let SensorModel::Range { nu, nv, model } = info.model.clone() else {
            return Err(NodeError::Stream {
                topic: ctx.topic(range_name),
                detail: "is not a range stream".into(),
            });
        };
        let open = |name: &str| -> Result<LatestReader, NodeError> {
            let topic = ctx.topic(name);
            ctx.wait_for(&topic)?;
            LatestReader::open(&topic, ReaderOptions::default()).map_err(|e| NodeError::Buffer {
                topic,
                detail: e.to_string(),
            })
        };
        Ok(LiveFrames {
            range_name: range_name.into(),
            pose_name: pose_name.into(),
            range: open(range_name)?,
            pose: {
                let topic = ctx.topic(pose_name);
                ctx.wait_for(&topic)?;
                FifoReader::open(&topic, FifoOptions::default()).map_err(|e| NodeError::Buffer {
                    topic,
                    detail: e.to_string(),
                })?
            },
            track: PoseTrack::new(pose_info.id, TrackConfig::default())
                .map_err(|e| NodeError::Config(e.to_string()))?,
            model,
            nu,
            nv,
            range_id: info.id,
            local_t_sensor: info.local_t_sensor,
            last_range: None,
            waiting: None,
            points: Vec::new(),
            range_closed: false,
            unposed: 0,
        })
    }

    pub(crate) fn inputs(&self) -> [(String, InputStats); 2] {
        [
            (self.range_name.clone(), InputStats::new("latest")),
            (self.pose_name.clone(), InputStats::new("fifo")),
        ]
    }

    /// Takes every new pose sample into the track (call often; samples the fifo lost while
    /// the node was slow are counted as the input's drops).
    pub(crate) fn poll_pose(&mut self, ctx: &NodeCtx, report: &mut NodeReport) -> Result<(), NodeError> {
        loop {
            match self.pose.try_next() {
                Ok(Some(e)) => {
                    let b = wire::AlignedBuf::from_bytes(e.bytes());
                    if let Ok((h, Message::Pose(p))) = wire::decode(b.as_slice()) {
                        if let Some(st) = report.inputs.get_mut(&self.pose_name) {
                            st.consumed(h.meta.stamp, ctx.clock.now());
                        }
                        self.track.push(PoseSample::from_message(&h, &p));
                    }
                }
                Ok(None) | Err(syncscan_shm::RecvError::WriterDead { .. }) => break,
                Err(e) if is_closed(&e) => break,
                Err(e) => {
                    return Err(NodeError::Buffer {
                        topic: ctx.topic(&self.pose_name),
                        detail: e.to_string(),
                    })
                }
            }
        }
        if let Some(st) = report.inputs.get_mut(&self.pose_name) {
            st.drops = self.pose.dropped();
        }
        Ok(())
    }

    /// The newest range frame in world coordinates, once its pose is known.
    pub(crate) fn newest(
        &mut self,
        ctx: &NodeCtx,
        report: &mut NodeReport,
    ) -> Result<Option<(Stamp, Pose, PointBatch)>, NodeError> {
        match self.range.latest() {
            Ok(Some(l)) if self.last_range != Some(l.seq()) => {
                self.last_range = Some(l.seq());
                let b = wire::AlignedBuf::from_bytes(l.bytes());
                if let Ok((h, Message::RangeImage(view))) = wire::decode(b.as_slice()) {
                    if h.meta.sensor_id == self.range_id && view.nu() == self.nu && view.nv() == self.nv {
                        if let Some(st) = report.inputs.get_mut(&self.range_name) {
                            st.consumed(h.meta.stamp, ctx.clock.now());
                        }
                        if self.waiting.is_some() {
                            self.unposed += 1;
                        }
                        self.waiting = Some((h.meta.stamp, view.data().to_vec()));
                    }
                }
            }
            Ok(_) | Err(syncscan_shm::RecvError::WriterDead { .. }) => {}
            Err(e) if is_closed(&e) => self.range_closed = true,
            Err(e) => {
                return Err(NodeError::Buffer {
                    topic: ctx.topic(&self.range_name),
                    detail: e.to_string(),
                })
            }
        }
        let Some((stamp, _)) = &self.waiting else {
            return Ok(None);
        };
        let stamp = *stamp;
        let lookup = match self.track.lookup(stamp) {
            Ok(l) => l,
            Err(_) => {
                // Not yet bracketed: wait for a newer pose unless the frame is a second stale.
                if self.track.newest().is_some_and(|n| n.0 - stamp.0 > 1_000_000_000) {
                    self.waiting = None;
                    self.unposed += 1;
                }
                return Ok(None);
            }
        };
        let Some((_, data)) = self.waiting.take() else {
            return Ok(None);
        };
        let view =
            syncscan_core::RangeImageView::new(self.nu, self.nv, &data).map_err(|e| NodeError::App(e.to_string()))?;
        let world_t_sensor = lookup.pose.compose(&self.local_t_sensor);
        self.points.resize(data.len(), [0.0; 3]);
        let n = range::map_to_world(&self.model, view, &world_t_sensor, &mut self.points)
            .map_err(|e| NodeError::App(e.to_string()))?;
        let t = world_t_sensor.translation();
        Ok(Some((
            stamp,
            world_t_sensor,
            PointBatch {
                origin: [t.x, t.y, t.z],
                points: self.points[..n].to_vec(),
                intensity: Vec::new(),
            },
        )))
    }

    pub(crate) fn model(&self) -> (&RangeModel, u32, u32) {
        (&self.model, self.nu, self.nv)
    }

    /// The range sensor's mounting on the pose stream's local frame.
    pub(crate) fn local_t_sensor(&self) -> Pose {
        self.local_t_sensor
    }

    /// The first pose sample of the track stamped at or after `t`, if it has one yet.
    pub(crate) fn pose_at_or_after(&self, t: Stamp) -> Option<Pose> {
        self.track.samples().find(|s| s.stamp >= t).map(|s| s.world_t_local)
    }
}

/// Arguments of the explore node.
#[derive(Clone, Debug, PartialEq)]
pub struct ExploreArgs {
    /// The range stream.
    pub range: String,
    /// The pose stream.
    pub pose: String,
    /// Map resolution, mm.
    pub resolution_mm: f64,
    /// Least time between two map updates.
    pub interval: Duration,
    /// At most this many points of a frame are inserted (evenly thinned above it;
    /// [`crate::config::DEFAULT_EXPLORE_MAX_POINTS`] by default).
    pub max_points: usize,
    /// Candidate views scored per plan.
    pub candidates: usize,
    /// The goal stream to command the robot through (closed loop, [`super::explore_loop`]);
    /// `None`: the node only suggests the next-best view.
    pub goal: Option<String>,
}

/// Thins a frame to at most `max_points` points by taking every k-th (k the smallest step that
/// fits); a frame within the cap is left whole.
pub(crate) fn thin(batch: &mut PointBatch, max_points: usize) {
    let k = batch.points.len().div_ceil(max_points.max(1)).max(1);
    if k > 1 {
        batch.points = batch.points.iter().step_by(k).copied().collect();
    }
}

/// Runs exploration until stop or until the range stream closes.
pub fn run(args: &ExploreArgs, ctx: &NodeCtx) -> Result<NodeReport, NodeError> {
    if let Some(goal) = &args.goal {
        return super::explore_loop::run(args, goal, ctx);
    }
    let mut live = LiveFrames::open(ctx, &args.range, &args.pose)?;
    let spec = GridSpec::covering([-2.0, -2.0, 0.0], [2.0, 2.0, 2.0], args.resolution_mm * 1e-3)
        .map_err(|e| NodeError::Config(e.to_string()))?;
    let map = OccupancyMap::new(spec, OccupancyParams::default()).map_err(|e| NodeError::Config(e.to_string()))?;
    let (model, nu, nv) = live.model();
    let stride = (nu.max(nv) / 16).max(1);
    let view = ViewModel::from_range_model(model, nu, nv, stride, 0.2, 3.0, 0.2)
        .map_err(|e| NodeError::Config(e.to_string()))?;
    let home = look_at([0.0, -0.6, 1.5], [0.0, 0.6, 0.6]).ok_or_else(|| NodeError::Config("home view".into()))?;
    let mut exploration = Exploration::new(
        map,
        NbvPlanner::new(view),
        Reach::workcell_arm(),
        ExploreConfig {
            candidates: args.candidates.max(1),
            look_height: 1.5,
            home,
            seed: 1,
        },
    )
    .map_err(|e| NodeError::Config(e.to_string()))?;
    let mut report = NodeReport::new("explore");
    report.inputs.extend(live.inputs());
    let mut stats = StatsWriter::new(ctx.stats.clone());
    let mut last_update: Option<Instant> = None;
    let mut explored = Vec::new();
    let mut suggestion: Option<[f64; 3]> = None;
    loop {
        let finishing = ctx.stopped() || live.range_closed;
        live.poll_pose(ctx, &mut report)?;
        if last_update.is_none_or(|t| t.elapsed() >= args.interval) {
            if let Some((stamp, pose, mut batch)) = live.newest(ctx, &mut report)? {
                last_update = Some(Instant::now());
                thin(&mut batch, args.max_points);
                let rec = exploration
                    .integrate(pose, None, &batch)
                    .map_err(|e| NodeError::App(e.to_string()))?;
                explored.push((stamp.0 as f64 * 1e-9, rec.explored));
                if let Some((next, _)) = exploration
                    .plan(Strategy::NextBestView)
                    .map_err(|e| NodeError::App(e.to_string()))?
                {
                    let t = next.translation();
                    suggestion = Some([t.x, t.y, t.z]);
                }
            }
        }
        let (points, secs) = exploration.insert_totals();
        report.extra = json!({
            "views": explored.len(),
            "explored": explored.last().map(|x| x.1).unwrap_or(0.0),
            "explored_over_time": explored,
            "insert_points_per_s": if secs > 0.0 { points as f64 / secs } else { 0.0 },
            "max_points": args.max_points,
            "next_best_view": suggestion,
            "frames_without_pose": live.unposed,
        });
        stats.maybe_write(&mut report, finishing)?;
        if finishing {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(report)
}
