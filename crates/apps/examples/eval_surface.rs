//! The evaluator of `syncscan eval surface` as a standalone program, for peer scripts when the
//! CLI is not built: the same library call (`syncscan_apps::surface::eval::evaluate`) and the
//! same JSON fields.
//!
//! ```text
//! cargo run --release -p syncscan-apps --example eval_surface -- --mesh M.ply --scene object [--views frames.txt] [--voxel 0.01]
//! ```

use std::path::PathBuf;

use syncscan_apps::surface::eval::{evaluate, Coverage, EvalOptions, SceneTruth, View};
use syncscan_apps::surface::frames::FrameSet;
use syncscan_apps::surface::ply;
use syncscan_scene::Scene;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut mesh, mut scene, mut views, mut voxel) = (None, None, None, None);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--mesh" => mesh = Some(PathBuf::from(val()?)),
            "--scene" => scene = Some(val()?),
            "--views" => views = Some(PathBuf::from(val()?)),
            "--voxel" => voxel = Some(val()?.parse::<f32>()?),
            "--json" => {}
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let mesh = mesh.ok_or("--mesh is required")?;
    let scene_name = scene.ok_or("--scene is required")?;
    let scene = Scene::builtin(&scene_name)?;
    let data = ply::read(&mesh)?;
    let voxel = voxel.or(data.voxel_size()).ok_or("no voxel size: pass --voxel")?;
    let mut opts = EvalOptions::new(voxel);
    if let Some(v) = &views {
        let set = FrameSet::read(v)?;
        let range = (set.depth_range.0 as f32, set.depth_range.1 as f32);
        opts.coverage = Coverage::Views(
            set.frames
                .iter()
                .map(|f| View {
                    world_t_camera: f.world_t_camera,
                    camera: set.camera,
                    depth_range: range,
                })
                .collect(),
        );
    }
    let r = evaluate(&data.mesh, &SceneTruth(&scene), &opts)?;
    println!(
        "{}",
        serde_json::json!({
            "mesh": mesh.display().to_string(),
            "scene": scene_name,
            "voxel_m": voxel,
            "coverage": if views.is_some() { "views" } else { "all" },
            "accuracy_mm": r.accuracy_mm,
            "accuracy_p95_mm": r.accuracy_p95_mm,
            "completeness": r.completeness,
            "threshold_mm": r.threshold_mm,
            "mesh_samples": r.mesh_samples,
            "truth_samples": r.truth_samples,
            "vertices": r.vertices,
            "triangles": r.triangles,
            "area_m2": r.area_m2,
        })
    );
    Ok(())
}
