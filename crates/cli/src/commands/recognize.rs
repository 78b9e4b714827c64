//! `syncscan recognize`: the seed's table-top task in simulation. The stereo scanner on the
//! pan-tilt head sweeps a built-in scene; its frames are fused with the head's soft-synced
//! poses into the robot frame; bottles and glasses are recognized and scored against the
//! scene's ground truth.

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_apps::recognize::{tabletop, Recognizer, RecognizerConfig, TabletopRig};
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
    let points: Vec<[f32; 3]> = fused.iter().flat_map(|f| f.points.points.iter().copied()).collect();
    let recognizer = Recognizer::new(RecognizerConfig {
        seed: args.seed,
        ..RecognizerConfig::default()
    })?;
    let found = recognizer.recognize(&points)?;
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
        points: points.len(),
        frame: "robot",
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
