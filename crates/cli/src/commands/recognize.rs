//! `syncscan recognize`: the seed's table-top task in simulation. The stereo scanner on the
//! pan-tilt head sweeps a built-in scene; its frames and the head's soft-synced poses are
//! published in real time into Multi-Buffers, where a separate `syncscan node recognize`
//! process reads the newest frame and pose (latest pattern), fuses them into the robot frame and
//! recognizes bottles and glasses; this process scores its detections against the scene's
//! ground truth. `--in-process` recognizes on the fused frames directly instead.

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_apps::recognize::{tabletop, Detection, ObjectClass, Recognizer, RecognizerConfig, TabletopRig};
use syncscan_fusion::FusedFrame;
use syncscan_scene::Scene;

/// Arguments of `syncscan recognize`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The built-in scene (`tabletop` has three bottles and two glasses).
    #[arg(long, default_value = "tabletop")]
    pub scene: String,
    /// Range frames taken during the head's pan sweep.
    #[arg(long, default_value_t = 3)]
    pub frames: usize,
    /// Range noise of the stereo scanner at 1 m (millimetres; grows with the distance squared).
    #[arg(long, default_value_t = 1.0)]
    pub noise_mm: f64,
    /// Seed of the range noise and of the RANSAC sampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A detection matches a ground-truth object within this distance (millimetres).
    #[arg(long, default_value_t = 30.0)]
    pub match_mm: f64,
    /// Recognize in this process, on the fused frames directly, instead of in a separate
    /// `syncscan node recognize` process that reads the newest frame and pose from
    /// Multi-Buffers with the latest pattern (the default, as the seed prescribes).
    #[arg(long)]
    pub in_process: bool,
    /// Print one JSON document instead of text.
    #[arg(long)]
    pub json: bool,
}

/// One detection in the `--json` document (robot frame).
#[derive(Debug, Serialize)]
struct DetectionOut {
    class: &'static str,
    /// Where the axis meets the table, metres.
    position: [f64; 3],
    radius_mm: f64,
    height_mm: f64,
    points: usize,
    /// The ground-truth instance it matched, if any.
    matched: Option<String>,
    position_error_mm: Option<f64>,
    radius_error_mm: Option<f64>,
}

/// The `--json` document (a contract: keep the names).
#[derive(Debug, Serialize)]
struct Report {
    /// Ground-truth bottles and glasses.
    objects: usize,
    /// How many of them have a matching detection.
    found: usize,
    /// The largest position error over the found objects.
    max_position_error_mm: f64,
    detections: Vec<DetectionOut>,
    false_positives: usize,
    scene: String,
    frames: usize,
    points: usize,
    frame: &'static str,
    /// `separate process, latest pattern` or `in process`.
    transport: &'static str,
}

/// Runs `syncscan recognize`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.frames == 0 || args.frames > 50 {
        bail!("--frames must lie in [1, 50]");
    }
    if !(args.noise_mm >= 0.0 && args.noise_mm <= 50.0) {
        bail!("--noise-mm must lie in [0, 50]");
    }
    if args.match_mm.is_nan() || args.match_mm <= 0.0 {
        bail!("--match-mm must be positive");
    }
    let scene = Scene::builtin(&args.scene)?;
    let mut rig = TabletopRig {
        frames: args.frames,
        seed: args.seed,
        ..TabletopRig::default()
    };
    rig.camera.noise_at_1m = args.noise_mm / 1000.0;
    let fused = rig.acquire(&scene).context("simulated acquisition")?;
    let (detections_found, n_points, table_points) = if args.in_process {
        let points: Vec<[f32; 3]> = fused.iter().flat_map(|f| f.points.points.iter().copied()).collect();
        let recognizer = Recognizer::new(RecognizerConfig {
            seed: args.seed,
            ..RecognizerConfig::default()
        })?;
        let found = recognizer.recognize(&points)?;
        (found.detections, points.len(), found.table_points)
    } else {
        recognize_in_node(&rig, &fused).context("recognition in a separate process")?
    };
    let found = Found {
        detections: detections_found,
        table_points,
    };
    let n_points: usize = n_points;
    let truth = tabletop::ground_truth(&scene, &rig.world_t_robot);
    let score = tabletop::evaluate(&found.detections, &truth, args.match_mm / 1000.0);
    let detections = found
        .detections
        .iter()
        .enumerate()
        .map(|(k, d)| {
            let m = score.matches.iter().find(|m| m.detection == k);
            DetectionOut {
                class: d.class.name(),
                position: d.position,
                radius_mm: d.radius * 1e3,
                height_mm: d.height * 1e3,
                points: d.points,
                matched: m.map(|m| m.truth.instance.clone()),
                position_error_mm: m.map(|m| m.position_error * 1e3),
                radius_error_mm: m.map(|m| m.radius_error * 1e3),
            }
        })
        .collect();
    let report = Report {
        objects: score.objects,
        found: score.found,
        max_position_error_mm: score.max_position_error * 1e3,
        detections,
        false_positives: score.false_positives,
        scene: args.scene.clone(),
        frames: fused.len(),
        points: n_points,
        frame: "robot",
        transport: if args.in_process {
            "in process"
        } else {
            "separate process, latest pattern"
        },
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "`{}`: {} frames, {} points in the robot frame; table plane from {} points",
            report.scene, report.frames, report.points, found.table_points
        );
        for d in &report.detections {
            let m = match (&d.matched, d.position_error_mm) {
                (Some(name), Some(e)) => format!("{name}, {e:.2} mm off"),
                _ => "no match".into(),
            };
            println!(
                "  {:6} at ({:.4}, {:.4}, {:.4}) m  r = {:.1} mm  h = {:.0} mm  {:>6} points  -> {m}",
                d.class, d.position[0], d.position[1], d.position[2], d.radius_mm, d.height_mm, d.points
            );
        }
        println!(
            "found {} of {} objects, max position error {:.2} mm, {} false positives",
            report.found, report.objects, report.max_position_error_mm, report.false_positives
        );
    }
    Ok(())
}

/// What recognition returned, from either path.
struct Found {
    detections: Vec<Detection>,
    table_points: usize,
}

/// Publishes the sweep in real time into Multi-Buffers (the stereo frames with their
/// `SensorInfo`, the head's poses every 10 ms) while a child `syncscan node recognize` reads the
/// newest frame and pose with the latest pattern, fuses them itself and recognizes; returns the
/// child's final detections (robot frame), the points it used and the table's inlier count.
fn recognize_in_node(rig: &TabletopRig, fused: &[FusedFrame]) -> anyhow::Result<(Vec<Detection>, usize, usize)> {
    use std::time::{Duration, Instant};
    use syncscan_core::wire::{encode, Message, Meta, PoseMsg};
    use syncscan_core::{Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};

    let first = fused.first().context("no fused frames")?;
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
            .with_context(|| format!("creating {topic}"))
    };
    let publish = |w: &mut syncscan_shm::Writer, msg: &Message<'_>, meta: &Meta| -> anyhow::Result<()> {
        let mut loan = w.loan()?;
        let n = encode(msg, meta, loan.buf_mut())?;
        loan.publish(n, meta.stamp)?;
        Ok(())
    };
    let meta = |sensor_id, sequence, stamp: Stamp| Meta {
        sensor_id,
        sequence,
        stamp,
        sync: SyncKind::HSynced,
    };
    let mut infos = Vec::new();
    for info in [&range_info, &pose_info] {
        let msg = Message::SensorInfo(std::borrow::Cow::Borrowed(info));
        let mut w = writer(
            syncscan_core::info_topic(&format!("{prefix}.{}", info.name)),
            msg.encoded_len(),
        )?;
        publish(&mut w, &msg, &meta(info.id, 0, Stamp::from_nanos(0)))?;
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

    let exe = std::env::current_exe().context("locating the syncscan binary")?;
    let child = std::process::Command::new(exe)
        .args([
            "node",
            "recognize",
            "--prefix",
            &prefix,
            "--range",
            "stereo",
            "--pose",
            "head",
        ])
        .args([
            "--frames",
            &fused.len().to_string(),
            "--interval-ms",
            "3600000",
            "--json",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .context("starting `syncscan node recognize`")?;
    let kill = |child: &std::process::Child, sig| {
        // SAFETY: kill(2) on our own child's pid with a valid signal number.
        unsafe { libc::kill(child.id() as libc::pid_t, sig) };
    };
    // Let the child attach (it waits for the buffers and reads the SensorInfos first).
    let attach = Instant::now() + Duration::from_secs(20);
    let attached = |topic: &str| syncscan_shm::admin::inspect(topic).is_ok_and(|i| !i.readers.is_empty());
    while !attached(&format!("{prefix}.stereo")) || !attached(&format!("{prefix}.head")) {
        if Instant::now() > attach {
            kill(&child, libc::SIGKILL);
            anyhow::bail!("`syncscan node recognize` did not attach to {prefix}.stereo within 20 s");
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
                &Message::RangeImage(f.image.view()),
                &meta(1, next as u64, f.stamp),
            )?;
            next += 1;
        }
        // `TabletopRig::robot_t_head` takes time from the start of the sweep.
        let head = rig.robot_t_head(t - (first.stamp.nanos() - rig.pose_period_ns / 3));
        publish(&mut pose_w, &pose_msg(head), &meta(2, seq, Stamp::from_nanos(t)))?;
        seq += 1;
        t += rig.pose_period_ns;
    }
    // Give the reader a moment to take the last pose, then ask it to finish.
    std::thread::sleep(Duration::from_millis(300));
    kill(&child, libc::SIGTERM);
    let out = child
        .wait_with_output()
        .context("waiting for `syncscan node recognize`")?;
    drop((range_w, pose_w, infos));
    if !out.status.success() {
        anyhow::bail!(
            "`syncscan node recognize` failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let doc: serde_json::Value =
        serde_json::from_slice(&out.stdout).context("reading the recognize node's JSON report")?;
    let last = find_key(&doc, "last").context("the recognize node reported no recognition")?;
    if let Some(e) = last.get("error") {
        anyhow::bail!("the recognize node failed: {e}");
    }
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let mut detections = Vec::new();
    for o in last["objects"].as_array().cloned().unwrap_or_default() {
        let class = match o["class"].as_str() {
            Some("bottle") => ObjectClass::Bottle,
            Some("glass") => ObjectClass::Glass,
            other => anyhow::bail!("unknown object class {other:?} from the recognize node"),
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
    Ok((detections, points, table))
}

/// The first value under `key` anywhere in `v` (depth first).
fn find_key<'a>(v: &'a serde_json::Value, key: &str) -> Option<&'a serde_json::Value> {
    match v {
        serde_json::Value::Object(m) => m.get(key).or_else(|| m.values().find_map(|x| find_key(x, key))),
        serde_json::Value::Array(a) => a.iter().find_map(|x| find_key(x, key)),
        _ => None,
    }
}
