//! Surface reconstruction from laser stripes: a sweep of the simulated stripe profiler
//! (`syncscan-sensors`' `sim_lsp` geometry and noise) over the built-in `object` scene, every
//! profile integrated along its lines of sight, gives a mesh that is closed wherever the stripes
//! covered the object, and accurate there.
//!
//! "Closed where covered" is checked by counting the open (boundary) edges of the mesh on the
//! object: inside its bounding box, above the seam with the table top. The sweep covers the
//! whole object, so any open edge there is a hole inside the covered region. The same count on a
//! deliberately sparse sweep (stripes 3 cm apart, wider than the voxel tube around each ray)
//! must find the holes between the stripes, so the check is able to fail.

use nalgebra::Vector3;
use rand::SeedableRng;
use syncscan_apps::surface::eval::{evaluate, Coverage, EvalOptions, SceneTruth};
use syncscan_apps::surface::{Reconstructor, ReconstructorConfig, TriMesh};
use syncscan_core::range::map_to_world;
use syncscan_core::{Pose, RangeImageView, RangeModel};
use syncscan_scene::{Aabb, Scene, TABLE_HEIGHT};
use syncscan_sensors::bridge::drivers::sim_lsp::Params;
use syncscan_sensors::sim::look_at;
use syncscan_sensors::sim::render::render_light_plane;

const VOXEL: f32 = 0.01;

/// One profile: the sensor pose and its 1 x N ranges.
struct Profile {
    pose: Pose,
    ranges: Vec<f32>,
}

/// The sweep of the `stripe_sweep` example, shortened: one orbit in `seconds` at 50 Hz while the
/// aim point travels up and down the object every `bob_s` seconds, looking from 10° (bottom) to
/// 75° (top) above the horizon from the profiler's working distance.
fn sweep(scene: &Scene, seconds: f64, bob_s: f64) -> (RangeModel, Vec<Profile>) {
    let params = Params::default();
    let nv = params.columns;
    let (model, laser) = params.geometry();
    let b = scene.object("blob").expect("the object scene has a blob").bounds();
    let (z0, z1) = (b.min[2] as f64, b.max[2] as f64);
    let rate = 50.0;
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut out = Vec::new();
    for k in 0..(seconds * rate) as usize {
        let t = k as f64 / rate;
        let az = std::f64::consts::TAU * t / seconds;
        let s = 0.5 - 0.5 * (std::f64::consts::TAU * t / bob_s).cos();
        let target = Vector3::new(0.0, 0.0, z0 + 0.01 + s * (z1 - z0 - 0.01));
        let el = (10.0 + 65.0 * s).to_radians();
        let eye = target + params.working_distance_m * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        let pose = look_at(eye, target, Vector3::z());
        let mut ranges = vec![0f32; nv as usize];
        render_light_plane(scene, &pose, &model, nv, laser, &params.noise, &mut rng, &mut ranges);
        out.push(Profile { pose, ranges });
    }
    (model, out)
}

/// Open edges whose midpoint lies on the object: inside its bounds grown by a voxel, above
/// `z_min` (the seam with the table top does not count).
fn object_open_edges(mesh: &TriMesh, b: Aabb, z_min: f32, vs: f32) -> usize {
    mesh.boundary_edges_where(|m| m[2] > z_min && (0..3).all(|k| m[k] >= b.min[k] - vs && m[k] <= b.max[k] + vs))
}

/// Integrates every `step`-th profile; returns the mesh and the measured world points.
fn reconstruct(model: &RangeModel, profiles: &[Profile], step: usize) -> (TriMesh, Vec<[f32; 3]>) {
    let mut cfg = ReconstructorConfig::new(VOXEL);
    cfg.tsdf.depth_max = 1.2;
    let mut rec = Reconstructor::new(cfg).unwrap();
    let mut points = Vec::new();
    let mut buf = vec![[0f32; 3]; profiles[0].ranges.len()];
    for (k, p) in profiles.iter().enumerate().filter(|(k, _)| k % step == 0) {
        let img = RangeImageView::new(1, p.ranges.len() as u32, &p.ranges).unwrap();
        let stats = rec.integrate_range(img, model, &p.pose).unwrap();
        assert!(stats.points_used > 0 || k > 0, "the first profile hits the object");
        let n = map_to_world(model, img, &p.pose, &mut buf).unwrap();
        points.extend_from_slice(&buf[..n]);
        // Re-mesh as the node does (incrementally, several times a second of stream).
        if k % 25 == 0 {
            rec.update_mesh();
        }
    }
    rec.update_mesh();
    (rec.mesh(), points)
}

#[test]
fn stripe_sweep_mesh_is_closed_and_accurate_where_covered() {
    let scene = Scene::builtin("object").unwrap();
    let blob = scene.object("blob").unwrap().bounds();
    let z_min = TABLE_HEIGHT as f32 + 2.0 * VOXEL;
    let (model, profiles) = sweep(&scene, 16.0, 3.2);

    let (mesh, points) = reconstruct(&model, &profiles, 1);
    // The stripes reached the whole object: measured points from its bottom to its top.
    let on_blob: Vec<&[f32; 3]> = points
        .iter()
        .filter(|p| (0..2).all(|k| p[k] >= blob.min[k] && p[k] <= blob.max[k]))
        .collect();
    let top = on_blob.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
    assert!(
        top > blob.max[2] - VOXEL,
        "the sweep reaches the top: {top} vs {:?}",
        blob.max
    );
    let open = object_open_edges(&mesh, blob, z_min, VOXEL);
    assert_eq!(open, 0, "open edges on the covered object");

    let mut opts = EvalOptions::new(VOXEL);
    opts.coverage = Coverage::Points {
        points: points.clone(),
        radius: 2.0 * VOXEL,
    };
    opts.mesh_samples = 50_000;
    opts.truth_draws = 200_000;
    let report = evaluate(&mesh, &SceneTruth(&scene), &opts).unwrap();
    // At 10 mm voxels (the test's size, for a quick debug build) the mean error is about 2 mm
    // (0.6 mm at 5 mm voxels: `stripe_sweep` example); a third of a voxel is the bound.
    assert!(report.accuracy_mm < 3.3, "{report:?}");
    assert!(report.completeness > 0.95, "{report:?}");

    // Every 15th profile only: stripes about 3 cm apart on the object, more than the tube of
    // one voxel that each ray updates, so the mesh has holes between them, and the count sees
    // them.
    let (sparse, _) = reconstruct(&model, &profiles, 15);
    let open_sparse = object_open_edges(&sparse, blob, z_min, VOXEL);
    assert!(
        open_sparse > 50,
        "holes between sparse stripes: {open_sparse} open edges"
    );
}
