//! The seed's table-top task across processes: the stereo scanner's sweep published in real
//! time into Multi-Buffers, a `syncscan node recognize` child reading the newest frame and pose
//! with the latest pattern (as the seed prescribes), and its detections read back. What
//! `syncscan recognize` runs by default; scoring against the ground truth stays with the caller.

use std::borrow::Cow;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use syncscan_apps::recognize::{Detection, ObjectClass, TabletopRig};
use syncscan_core::wire::{encode, Message, Meta, PoseMsg};
use syncscan_core::{Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_fusion::FusedFrame;

use crate::nodes::invocation::NodeInvocation;
use crate::nodes::recognize::RecognizeArgs;

/// What the recognize node found in the sweep (robot frame).
#[derive(Clone, Debug)]
pub struct Recognized {
    /// The detections of its last recognition.
    pub detections: Vec<Detection>,
    /// The points that recognition used.
    pub points: usize,
    /// Inliers of the table plane.
    pub table_points: usize,
}

/// Why the table-top run across processes failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TabletopError {
    /// The rig gave no frames.
    #[error("no fused frames to publish")]
    NoFrames,
    /// A Multi-Buffer could not be created or written.
    #[error("{topic}: {detail}")]
    Buffer {
        /// The topic.
        topic: String,
        /// What failed.
        detail: String,
    },
    /// The child could not be started or waited for.
    #[error("`syncscan node recognize`: {0}")]
    Spawn(#[source] std::io::Error),
    /// The child did not attach to the buffers in time.
    #[error("`syncscan node recognize` did not attach to {0} within 20 s")]
    NotAttached(String),
    /// The child failed.
    #[error("`syncscan node recognize` failed ({status}): {stderr}")]
    Failed {
        /// Its exit status.
        status: std::process::ExitStatus,
        /// What it wrote to stderr.
        stderr: String,
    },
    /// The child's report is not what it should be.
    #[error("the recognize node's report: {0}")]
    Report(String),
}

/// Publishes the sweep `fused` of `rig` in real time into Multi-Buffers (the stereo frames with
/// their `SensorInfo`, the head's poses every `rig.pose_period_ns`) while a child `exe node
/// recognize` (`exe` is the `syncscan` executable) reads the newest frame and pose with the
/// latest pattern, fuses them itself and recognizes; returns the child's final detections.
pub fn recognize_in_node(exe: &Path, rig: &TabletopRig, fused: &[FusedFrame]) -> Result<Recognized, TabletopError> {
    let first = fused.first().ok_or(TabletopError::NoFrames)?;
    let (nu, nv) = (first.image.nu(), first.image.nv());
    let prefix = format!("recognize-{}", std::process::id());
    let range_info = SensorInfo {
        id: 1,
        name: "stereo".into(),
        kind: SensorKind::Range,
        sync: SyncKind::HSynced,
        latency_ns: 0,
        local_t_sensor: TabletopRig::head_t_sensor(),
        model: SensorModel::Range {
            nu,
            nv,
            model: rig.camera.model(),
        },
    };
    let pose_info = SensorInfo {
        id: 2,
        name: "head".into(),
        kind: SensorKind::Pose,
        sync: SyncKind::SSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::None,
    };
    let writer = |topic: String, bytes: usize| {
        syncscan_shm::WriterOptions::new(&topic)
            .slots(8)
            .capacity(bytes)
            .create()
            .map_err(|e| TabletopError::Buffer {
                detail: format!("cannot create: {e}"),
                topic,
            })
    };
    // The writers are ours and sized for their messages, so a failure here is a broken
    // segment: named by the stream it was for.
    let publish = |w: &mut syncscan_shm::Writer, stream: &str, msg: &Message<'_>, meta: &Meta| {
        let err = |detail: String| TabletopError::Buffer {
            topic: format!("{prefix}.{stream}"),
            detail,
        };
        let mut loan = w.loan().map_err(|e| err(e.to_string()))?;
        let n = encode(msg, meta, loan.buf_mut()).map_err(|e| err(e.to_string()))?;
        loan.publish(n, meta.stamp).map_err(|e| err(e.to_string()))?;
        Ok::<(), TabletopError>(())
    };
    let meta = |sensor_id, sequence, stamp: Stamp| Meta {
        sensor_id,
        sequence,
        stamp,
        sync: SyncKind::HSynced,
    };
    let mut infos = Vec::new();
    for info in [&range_info, &pose_info] {
        let msg = Message::SensorInfo(Cow::Borrowed(info));
        let mut w = writer(
            syncscan_core::info_topic(&format!("{prefix}.{}", info.name)),
            msg.encoded_len(),
        )?;
        publish(
            &mut w,
            &format!("{}.info", info.name),
            &msg,
            &meta(info.id, 0, Stamp::from_nanos(0)),
        )?;
        infos.push(w);
    }
    let frame_bytes = Message::RangeImage(first.image.view()).encoded_len();
    let mut range_w = writer(format!("{prefix}.stereo"), frame_bytes)?;
    let pose_msg = |p: Pose| {
        Message::Pose(PoseMsg {
            quality: 1.0,
            world_t_local: p,
        })
    };
    let mut pose_w = writer(format!("{prefix}.head"), pose_msg(Pose::identity()).encoded_len())?;

    // One recognition, on the whole sweep, when the node is stopped.
    let node = NodeInvocation::Recognize(RecognizeArgs {
        range: "stereo".into(),
        pose: "head".into(),
        interval: Duration::from_secs(3600),
        frames: fused.len(),
    });
    let child = Command::new(exe)
        .args(["node", node.name(), "--prefix", &prefix, "--json"])
        .args(node.to_args())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(TabletopError::Spawn)?;
    let kill = |child: &Child, sig| {
        // SAFETY: kill(2) on our own child's pid with a valid signal number.
        unsafe { libc::kill(child.id() as libc::pid_t, sig) };
    };
    // Let the child attach (it waits for the buffers and reads the SensorInfos first).
    let attach = Instant::now() + Duration::from_secs(20);
    let attached = |topic: &str| syncscan_shm::admin::inspect(topic).is_ok_and(|i| !i.readers.is_empty());
    while !attached(&format!("{prefix}.stereo")) || !attached(&format!("{prefix}.head")) {
        if Instant::now() > attach {
            kill(&child, libc::SIGKILL);
            // Reap it; the error that matters is the missing attachment.
            let _ = child.wait_with_output();
            return Err(TabletopError::NotAttached(format!("{prefix}.stereo")));
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    // The sweep in real time, in the order the sensors would deliver it; the stamps are the
    // acquisition's (global clock), the poses come every `pose_period_ns`.
    let t0 = first.stamp.nanos() - rig.pose_period_ns;
    let last = fused.last().map_or(t0, |f| f.stamp.nanos()) + 3 * rig.pose_period_ns;
    let start = Instant::now();
    let (mut next, mut t, mut seq) = (0usize, t0, 0u64);
    while t <= last {
        let due = start + Duration::from_nanos((t - t0) as u64);
        if let Some(d) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(d);
        }
        while next < fused.len() && fused[next].stamp.nanos() <= t {
            let f = &fused[next];
            publish(
                &mut range_w,
                "stereo",
                &Message::RangeImage(f.image.view()),
                &meta(1, next as u64, f.stamp),
            )?;
            next += 1;
        }
        // `TabletopRig::robot_t_head` takes time from the start of the sweep.
        let head = rig.robot_t_head(t - (first.stamp.nanos() - rig.pose_period_ns / 3));
        publish(
            &mut pose_w,
            "head",
            &pose_msg(head),
            &meta(2, seq, Stamp::from_nanos(t)),
        )?;
        seq += 1;
        t += rig.pose_period_ns;
    }
    // Give the reader a moment to take the last pose, then ask it to finish.
    std::thread::sleep(Duration::from_millis(300));
    kill(&child, libc::SIGTERM);
    let out = child.wait_with_output().map_err(TabletopError::Spawn)?;
    drop((range_w, pose_w, infos));
    if !out.status.success() {
        return Err(TabletopError::Failed {
            status: out.status,
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        });
    }
    let report = |m: &str| TabletopError::Report(m.to_string());
    let doc: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| TabletopError::Report(format!("not JSON: {e}")))?;
    let last = find_key(&doc, "last").ok_or_else(|| report("no recognition"))?;
    if let Some(e) = last.get("error") {
        return Err(TabletopError::Report(format!("the recognition failed: {e}")));
    }
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let mut detections = Vec::new();
    for o in last["objects"].as_array().cloned().unwrap_or_default() {
        let class = match o["class"].as_str() {
            Some("bottle") => ObjectClass::Bottle,
            Some("glass") => ObjectClass::Glass,
            other => return Err(TabletopError::Report(format!("unknown object class {other:?}"))),
        };
        let p = &o["position_m"];
        detections.push(Detection {
            class,
            position: [num(&p[0]), num(&p[1]), num(&p[2])],
            axis: [0.0, 0.0, 1.0],
            radius: num(&o["radius_mm"]) / 1e3,
            height: num(&o["height_mm"]) / 1e3,
            points: o["points"].as_u64().unwrap_or(0) as usize,
            circle_points: 0,
            rms: 0.0,
        });
    }
    let points = last["points"].as_u64().unwrap_or(0) as usize;
    let table = last["table_points"].as_u64().unwrap_or(0) as usize;
    Ok(Recognized {
        detections,
        points,
        table_points: table,
    })
}

/// The first value under `key` anywhere in `v` (depth first).
fn find_key<'a>(v: &'a serde_json::Value, key: &str) -> Option<&'a serde_json::Value> {
    match v {
        serde_json::Value::Object(m) => m.get(key).or_else(|| m.values().find_map(|x| find_key(x, key))),
        serde_json::Value::Array(a) => a.iter().find_map(|x| find_key(x, key)),
        _ => None,
    }
}
