//! `syncscan recognize`: the seed's table-top task in simulation. The stereo scanner on the
//! pan-tilt head sweeps a built-in scene; its frames and the head's soft-synced poses are
//! published in real time into Multi-Buffers, where a separate `syncscan node recognize`
//! process reads the newest frame and pose (latest pattern), fuses them into the robot frame and
//! recognizes bottles and glasses; this process scores its detections against the scene's
//! ground truth (the processes and buffers: [`syncscan_pipeline::tabletop`]). `--in-process`
//! recognizes on the fused frames directly instead.

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_apps::recognize::{tabletop, Detection, Recognizer, RecognizerConfig, TabletopRig};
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
        let exe = std::env::current_exe().context("locating the syncscan binary")?;
        let r = syncscan_pipeline::tabletop::recognize_in_node(&exe, &rig, &fused)
            .context("recognition in a separate process")?;
        (r.detections, r.points, r.table_points)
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
