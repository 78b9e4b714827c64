//! The seed's table-top task in simulation: sweep the stereo scanner on the pan-tilt head over
//! the built-in `tabletop` scene, fuse with the head's soft-synced poses, recognize bottles and
//! glasses, and print each detection against the ground truth (robot frame).
//!
//! ```text
//! cargo run --release -p syncscan-apps --example recognize_tabletop
//! ```

use syncscan_apps::recognize::{tabletop, Recognizer, RecognizerConfig, TabletopRig};
use syncscan_scene::Scene;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let scene = Scene::builtin("tabletop")?;
    let rig = TabletopRig::default();
    let frames = rig.acquire(&scene)?;
    let points: Vec<[f32; 3]> = frames.iter().flat_map(|f| f.points.points.iter().copied()).collect();
    let found = Recognizer::new(RecognizerConfig::default())?.recognize(&points)?;
    let truth = tabletop::ground_truth(&scene, &rig.world_t_robot);
    let score = tabletop::evaluate(&found.detections, &truth, 0.03);
    println!(
        "{} frames, {} points; table: {} points",
        frames.len(),
        points.len(),
        found.table_points
    );
    for (k, d) in found.detections.iter().enumerate() {
        let m = score.matches.iter().find(|m| m.detection == k);
        println!(
            "{:6} at ({:7.4}, {:7.4}, {:7.4}) m, r = {:5.1} mm, h = {:5.1} mm, {:6} points -> {}",
            d.class.name(),
            d.position[0],
            d.position[1],
            d.position[2],
            d.radius * 1e3,
            d.height * 1e3,
            d.points,
            m.map(|m| format!("{} ({:.2} mm off)", m.truth.instance, m.position_error * 1e3))
                .unwrap_or_else(|| "no match".into())
        );
    }
    for t in &truth {
        println!(
            "truth {:9} {:6} at ({:7.4}, {:7.4}, {:7.4}) m, r = {:5.1} mm",
            t.instance,
            t.class,
            t.position[0],
            t.position[1],
            t.position[2],
            t.radius * 1e3
        );
    }
    println!(
        "found {} of {}, worst position error {:.2} mm",
        score.found,
        score.objects,
        score.max_position_error * 1e3
    );
    Ok(())
}
