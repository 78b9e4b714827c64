//! Surface reconstruction of the real TUM RGB-D data (`$SYNCSCAN_TEST_DATA/tum/...`, the
//! directory the tests read larger real data from; not in the repository): the frames and
//! interpolated ground-truth poses come from `syncscan-fusion`'s TUM replay (depth and motion
//! capture fused by stamp), the depth images go into the TSDF, the RGB images (paired with the
//! fused frame nearest in time, within 20 ms) colour it, and the mesh is written as binary PLY.
//!
//! There is no ground-truth surface, so the report gives the mesh's *consistency* with the
//! measurements: for every fused frame, the distance from its points (every 4th pixel) to the
//! mesh; median, p95 and the share within 2 voxels, over all frames.
//!
//! ```text
//! SYNCSCAN_TEST_DATA=/path/to/data cargo run --release -p syncscan-apps --example tum_mesh -- [--voxel 0.01] [--out tum.ply]
//! cargo run --release -p syncscan-apps --example tum_mesh -- --dir DATASET_DIR [--voxel 0.01] [--out tum.ply]
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use syncscan_apps::surface::{ply, Reconstructor, ReconstructorConfig};
use syncscan_core::CameraModel;
use syncscan_fusion::tum;
use syncscan_scene::{Bvh, TriangleMesh, Vec3};

mod common;
use common::read_rgb;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // `--dir` wins; else the data set under tests/data or $SYNCSCAN_TEST_DATA.
    let mut dir: Option<PathBuf> = None;
    let mut voxel = 0.01f32;
    let mut out: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--dir" => dir = Some(PathBuf::from(val()?)),
            "--voxel" => voxel = val()?.parse()?,
            "--out" => out = Some(PathBuf::from(val()?)),
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let dir = match dir {
        Some(d) => d,
        None => syncscan_testdata::locate("tum/rgbd_dataset_freiburg1_xyz")
            .map_err(|why| format!("no TUM data set ({why}): pass --dir DATASET_DIR"))?,
    };
    let opts = tum::ReplayOptions {
        keep_cloud: false,
        ..Default::default()
    };
    let report = tum::replay(&dir, &opts)?;
    let intr = report.intrinsics;
    let model = intr.model();
    let camera = CameraModel {
        width: 640,
        height: 480,
        fx: intr.fx,
        fy: intr.fy,
        cx: intr.cx,
        cy: intr.cy,
    };
    let mut cfg = ReconstructorConfig::new(voxel);
    cfg.tsdf.depth_max = 4.0;
    let mut rec = Reconstructor::new(cfg)?;
    let mut depths = Vec::new();
    for f in &report.fused_frames {
        depths.push(tum::read_depth_png(&dir.join(&f.file))?);
    }
    let t0 = Instant::now();
    for (f, d) in report.fused_frames.iter().zip(&depths) {
        rec.integrate_range(d.view(), &model, &f.world_t_sensor)?;
        rec.update_mesh();
    }
    let integrate_s = t0.elapsed().as_secs_f64();

    // Colour from the RGB images, each with the pose of the nearest fused frame.
    let mut colored = 0;
    if let Ok(index) = tum::read_index(&dir.join("rgb.txt")) {
        for e in index {
            let Some(f) = report
                .fused_frames
                .iter()
                .min_by_key(|f| (f.stamp.nanos() - e.stamp.nanos()).abs())
                .filter(|f| (f.stamp.nanos() - e.stamp.nanos()).abs() < 20_000_000)
            else {
                continue;
            };
            let Ok(img) = read_rgb(&dir.join(&e.file)) else {
                continue;
            };
            rec.integrate_camera(img.view()?, &camera, &f.world_t_sensor)?;
            colored += 1;
        }
    }
    rec.update_mesh();
    let mesh = rec.mesh();
    if let Some(out) = &out {
        ply::write_binary(out, &mesh, &rec.ply_comments())?;
    }

    // Consistency: measured points to the mesh.
    let tm = TriangleMesh::new(
        mesh.positions.iter().map(|p| Vec3::from(*p)).collect(),
        mesh.triangles.clone(),
    )?;
    let bvh = Bvh::build(&tm);
    let mut dists = Vec::new();
    let mut missing = 0usize;
    let mut pts = vec![[0f32; 3]; 640 * 480];
    for (f, d) in report.fused_frames.iter().zip(&depths) {
        let n = syncscan_core::range::map_to_world(&model, d.view(), &f.world_t_sensor, &mut pts)?;
        for p in pts[..n].iter().step_by(16) {
            match bvh.nearest(&Vec3::from(*p), 0.1) {
                Some((dist, _, _)) => dists.push(dist as f64),
                None => missing += 1,
            }
        }
    }
    dists.sort_by(f64::total_cmp);
    let q = |f: f64| {
        dists
            .get(((dists.len() as f64 * f) as usize).min(dists.len().saturating_sub(1)))
            .copied()
            .unwrap_or(f64::NAN)
    };
    let within =
        dists.iter().filter(|&&d| d <= 2.0 * voxel as f64).count() as f64 / (dists.len() + missing).max(1) as f64;
    println!(
        "{}",
        serde_json::json!({
            "sequence": report.sequence,
            "frames_fused": report.fused,
            "frames": report.frames,
            "rgb_images_used": colored,
            "voxel_m": voxel,
            "ms_per_frame_with_mesh": integrate_s / report.fused.max(1) as f64 * 1e3,
            "vertices": mesh.vertex_count(),
            "triangles": mesh.triangles.len(),
            "area_m2": mesh.area(),
            "consistency_median_mm": q(0.5) * 1e3,
            "consistency_p95_mm": q(0.95) * 1e3,
            "points_within_2_voxels": within,
            "points_beyond_100mm": missing,
            "fusion_consistency_mm": report.consistency_mm,
        })
    );
    Ok(())
}
