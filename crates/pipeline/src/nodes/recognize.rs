//! `syncscan node recognize`: table-top object recognition as its own process (issue #9). It
//! reads the newest range frame and the pose stream with the **latest** pattern (as the
//! explorer does), keeps the world points of the last few frames (in the simulation the robot
//! base is the world frame, so these are robot-frame points), and about once per interval
//! segments the table, clusters and fits upright cylinders, reporting every object's position
//! and radius.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use serde_json::json;
use syncscan_apps::recognize::{Recognizer, RecognizerConfig};

use super::explore::LiveFrames;
use super::{NodeCtx, NodeError, NodeReport, StatsWriter};

/// Arguments of the recognize node.
#[derive(Clone, Debug, PartialEq)]
pub struct RecognizeArgs {
    /// The range stream.
    pub range: String,
    /// The pose stream.
    pub pose: String,
    /// Time between two recognitions.
    pub interval: Duration,
    /// Frames whose points are kept for one recognition.
    pub frames: usize,
}

/// Runs recognition until stop or until the range stream closes.
pub fn run(args: &RecognizeArgs, ctx: &NodeCtx) -> Result<NodeReport, NodeError> {
    let mut live = LiveFrames::open(ctx, &args.range, &args.pose)?;
    let recognizer = Recognizer::new(RecognizerConfig::default()).map_err(|e| NodeError::Config(e.to_string()))?;
    let mut report = NodeReport::new("recognize");
    report.inputs.extend(live.inputs());
    let mut stats = StatsWriter::new(ctx.stats.clone());
    let mut frames: VecDeque<Vec<[f32; 3]>> = VecDeque::new();
    let mut last_run: Option<Instant> = None;
    let (mut runs, mut failures) = (0u64, 0u64);
    let mut last = serde_json::Value::Null;
    loop {
        let finishing = ctx.stopped() || live.range_closed;
        live.poll_pose(ctx, &mut report)?;
        if let Some((_, _, batch)) = live.newest(ctx, &mut report)? {
            frames.push_back(batch.points);
            while frames.len() > args.frames.max(1) {
                frames.pop_front();
            }
        }
        if !frames.is_empty() && (finishing || last_run.is_none_or(|t| t.elapsed() >= args.interval)) {
            last_run = Some(Instant::now());
            let points: Vec<[f32; 3]> = frames.iter().flatten().copied().collect();
            runs += 1;
            match recognizer.recognize(&points) {
                Ok(r) => {
                    let objects: Vec<_> = r
                        .detections
                        .iter()
                        .map(|d| {
                            json!({
                                "class": d.class.name(),
                                "position_m": d.position,
                                "radius_mm": d.radius * 1e3,
                                "height_mm": d.height * 1e3,
                                "points": d.points,
                            })
                        })
                        .collect();
                    last = json!({"points": points.len(), "table_points": r.table_points, "clusters": r.clusters, "objects": objects});
                }
                Err(e) => {
                    failures += 1;
                    last = json!({"points": points.len(), "error": e.to_string()});
                }
            }
        }
        report.extra = json!({"runs": runs, "failures": failures, "last": last, "frames_without_pose": live.unposed});
        stats.maybe_write(&mut report, finishing)?;
        if finishing {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(report)
}
