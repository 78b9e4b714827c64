//! A sweep of the simulated laser stripe profiler over a built-in scene, streamed in real time
//! through shared memory into a [`SurfaceNode`], with the mesh's lag behind the stream measured.
//!
//! - The profiler is `syncscan-sensors`' `sim_lsp` (320 columns, fx 300 px, 8 cm baseline,
//!   working distance 0.45 m, its default noise and mounting `local_T_sensor`), at its full
//!   rate (600 Hz sync bridge / 12 = 50 Hz by default). The rig orbits the object once while
//!   its aim point travels up and down the object (every `--bob-s` seconds), so the horizontal
//!   stripe sweeps over the whole object from every side (2 mm between profiles at 50 Hz).
//! - A producer thread publishes each profile, mapped to world points (`PointBatch` with the
//!   camera centre as origin), on the fifo topic at the profiler's rate; the node integrates,
//!   re-meshes every `--publish-ms` and publishes the mesh (latest pattern).
//! - Lag: for every published mesh, the age of the oldest profile that it is the first to
//!   contain (publication instant minus that profile's stamp). The report gives its mean and
//!   maximum: the mesh is never behind the stream by more than `lag_max_ms`.
//! - The final mesh is written as binary PLY (and the measured points as a PLY point cloud) and
//!   scored against the scene where the stripes covered it (true surface within 2 voxels of a
//!   measured point). `object_boundary_edges` counts open edges on the object itself (its
//!   bounding box above the table top): 0 means the object's mesh is closed.
//!
//! ```text
//! cargo run --release -p syncscan-apps --example stripe_sweep -- [--voxel 0.005] [--seconds 40]
//!     [--rate 50] [--speed 1] [--bob-s 4] [--out DIR] [--scene object]
//! ```
//! `--speed 4` streams four times faster than the profiler's real rate (a harder lag test).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::{Duration, Instant};

use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use syncscan_apps::surface::eval::{evaluate, Coverage, EvalOptions, SceneTruth};
use syncscan_apps::surface::{ply, SurfaceNode, SurfaceNodeConfig, TriMesh};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{PointBatchView, Pose, Stamp, SyncKind};
use syncscan_scene::Scene;
use syncscan_sensors::sim::look_at;
use syncscan_sensors::sim::render::render_light_plane;
use syncscan_shm::WriterOptions;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut voxel = 0.005f32;
    let mut seconds = 40.0f64;
    let mut rate = 50.0f64;
    let mut speed = 1.0f64;
    let mut publish_ms = 100u64;
    let mut bob_s = 4.0f64;
    let mut out = None;
    let mut scene_name = "object".to_string();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--voxel" => voxel = val()?.parse()?,
            "--seconds" => seconds = val()?.parse()?,
            "--rate" => rate = val()?.parse()?,
            "--speed" => speed = val()?.parse()?,
            "--publish-ms" => publish_ms = val()?.parse()?,
            "--bob-s" => bob_s = val()?.parse()?,
            "--out" => out = Some(PathBuf::from(val()?)),
            "--scene" => scene_name = val()?,
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let scene = Arc::new(Scene::builtin(&scene_name)?);
    let params = syncscan_sensors::bridge::drivers::sim_lsp::Params::default();
    let nv = params.columns;
    let (model, laser) = params.geometry();
    // The profiler's mounting on the rig, as in the sim_lsp driver.
    let local_t_sensor = Pose::new(
        Vector3::new(0.0, 0.02, 0.0),
        UnitQuaternion::from_euler_angles(-0.087, 0.0, 0.0),
    );
    // The sweep: the profiler aims at a point that travels up and down the object (period
    // `--bob-s`) while the rig orbits it once; it looks from 10° above the horizon at the
    // bottom to 75° at the top, always from its working distance. (A laser plane crosses the
    // optical axis at the working distance, so the stripe lies on the aim point: aiming at a
    // fixed centre would scan one band only.)
    let span = scene
        .object("blob")
        .map(|o| o.bounds())
        .map(|b| (b.min[2] as f64, b.max[2] as f64))
        .unwrap_or((syncscan_scene::TABLE_HEIGHT, syncscan_scene::TABLE_HEIGHT + 0.2));
    let wd = params.working_distance_m;
    let rig = |t: f64| -> Pose {
        let az = std::f64::consts::TAU * t / seconds;
        let s = 0.5 - 0.5 * (std::f64::consts::TAU * t / bob_s).cos();
        let target = Vector3::new(0.0, 0.0, span.0 + 0.01 + s * (span.1 - span.0 - 0.01));
        let el = (10.0 + 65.0 * s).to_radians();
        let eye = target + wd * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
        // The rig pose that puts the profiler itself (mounted at `local_t_sensor`) on this view.
        look_at(eye, target, Vector3::z()) * local_t_sensor.inverse()
    };

    // Render every profile first (the simulation is not what is being timed).
    let n = (seconds * rate).round() as usize;
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let mut profile = vec![0f32; nv as usize];
    let mut batches: Vec<([f64; 3], Vec<[f32; 3]>)> = Vec::with_capacity(n);
    let mut all_points = Vec::new();
    for k in 0..n {
        let pose = rig(k as f64 / rate) * local_t_sensor;
        render_light_plane(&scene, &pose, &model, nv, laser, &params.noise, &mut rng, &mut profile);
        let img = syncscan_core::RangeImageView::new(1, nv, &profile)?;
        let mut pts = vec![[0f32; 3]; nv as usize];
        let m = syncscan_core::range::map_to_world(&model, img, &pose, &mut pts)?;
        pts.truncate(m);
        all_points.extend_from_slice(&pts);
        let t = pose.translation();
        batches.push(([t.x, t.y, t.z], pts));
    }

    let prefix = format!("stripe-sweep-{}", std::process::id());
    let mut cfg = SurfaceNodeConfig::new(&prefix, voxel);
    cfg.publish_interval = Duration::from_millis(publish_ms);
    cfg.recon.tsdf.depth_max = 1.2;
    let mut writer = WriterOptions::new(&cfg.points_topic)
        .slots(64)
        .capacity(64 << 10)
        .create()?;
    let mut node = SurfaceNode::open(cfg)?;

    let offline = batches.clone();
    // The producer: one profile every 1 / (rate * speed) seconds; stamps are nanoseconds since
    // the start of the stream on this process's monotonic clock.
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / (rate * speed));
    let producer = std::thread::spawn(move || -> Result<Vec<i64>, String> {
        let mut stamps = Vec::with_capacity(batches.len());
        for (k, (origin, pts)) in batches.iter().enumerate() {
            let due = start + period * k as u32;
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let stamp = Stamp::from_nanos(start.elapsed().as_nanos() as i64);
            let msg = Message::PointBatch(PointBatchView {
                origin: *origin,
                points: pts,
                intensity: &[],
            });
            let meta = Meta {
                sensor_id: 1,
                sequence: k as u64,
                stamp,
                sync: SyncKind::HSynced,
            };
            let mut loan = writer.loan().map_err(|e| e.to_string())?;
            let len = wire::encode(&msg, &meta, loan.buf_mut()).map_err(|e| e.to_string())?;
            loan.publish(len, stamp).map_err(|e| e.to_string())?;
            stamps.push(stamp.nanos());
        }
        // Keep the writer alive until the node has read everything.
        std::thread::sleep(Duration::from_millis(500));
        Ok(stamps)
    });

    // The node's loop, recording the newest stamp of every published mesh and when.
    let mut publications: Vec<(i64, i64)> = Vec::new();
    let deadline = start + Duration::from_secs_f64(seconds / speed + 30.0);
    while node.stats().frames < n as u64 && Instant::now() < deadline {
        if node.step(Duration::from_millis(5))? {
            let at = start.elapsed().as_nanos() as i64;
            if let Some(s) = node.stats().published_stamp {
                publications.push((at, s.nanos()));
            }
        }
    }
    node.publish()?;
    let at = start.elapsed().as_nanos() as i64;
    if let Some(s) = node.stats().published_stamp {
        publications.push((at, s.nanos()));
    }
    let stamps = producer.join().map_err(|_| "producer panicked")??;

    // Lag of each publication: its instant minus the stamp of the oldest profile it is the
    // first to contain.
    let mut lags = Vec::new();
    let mut prev_newest = i64::MIN;
    for &(at, newest) in &publications {
        if let Some(first) = stamps.iter().find(|&&s| s > prev_newest && s <= newest) {
            lags.push((at - first) as f64 * 1e-6);
        }
        prev_newest = prev_newest.max(newest);
    }
    let lag_max = lags.iter().cloned().fold(0.0, f64::max);
    let lag_mean = lags.iter().sum::<f64>() / lags.len().max(1) as f64;

    let st = node.stats();
    let rec = node.reconstructor();
    let mesh = rec.mesh();
    if let Some(dir) = &out {
        std::fs::create_dir_all(dir)?;
        ply::write_binary(dir.join("stripe_mesh.ply"), &mesh, &rec.ply_comments())?;
        let cloud = TriMesh {
            colors: vec![[255, 255, 255]; all_points.len()],
            positions: all_points.clone(),
            triangles: Vec::new(),
        };
        ply::write_binary(dir.join("stripe_points.ply"), &cloud, &[])?;
    }
    let mut opts = EvalOptions::new(voxel);
    opts.coverage = Coverage::Points {
        points: all_points.clone(),
        radius: 2.0 * voxel,
    };
    let report = evaluate(&mesh, &SceneTruth(&scene), &opts)?;
    let object_boundary = scene.object("blob").map(|o| {
        object_boundary_edges(
            &mesh,
            o.bounds(),
            syncscan_scene::TABLE_HEIGHT as f32 + 2.0 * voxel,
            voxel,
        )
    });
    // Throughput without the real-time pacing: the same profiles integrated back to back
    // (with a re-mesh every 5 profiles, i.e. 10 times a second at 50 Hz).
    let mut fresh =
        syncscan_apps::surface::Reconstructor::new(syncscan_apps::surface::ReconstructorConfig::new(voxel))?;
    let t0 = Instant::now();
    for (k, (origin, pts)) in offline.iter().enumerate() {
        fresh.integrate_points(PointBatchView {
            origin: *origin,
            points: pts,
            intensity: &[],
        });
        if k % 5 == 4 {
            fresh.update_mesh();
        }
    }
    fresh.update_mesh();
    let offline_s = t0.elapsed().as_secs_f64();
    println!(
        "{}",
        serde_json::json!({
            "scene": scene_name,
            "voxel_m": voxel,
            "profiles": n,
            "profile_rate_hz": rate * speed,
            "points": all_points.len(),
            "frames_integrated": st.frames,
            "dropped": st.dropped,
            "meshes_published": st.published,
            "lag_mean_ms": lag_mean,
            "offline_profiles_per_s": offline.len() as f64 / offline_s,
            "lag_max_ms": lag_max,
            "accuracy_mm": report.accuracy_mm,
            "accuracy_p95_mm": report.accuracy_p95_mm,
            "completeness": report.completeness,
            "truth_samples": report.truth_samples,
            "triangles": mesh.triangles.len(),
            "boundary_edges": mesh.boundary_edges(),
            "object_boundary_edges": object_boundary,
        })
    );
    Ok(())
}

/// Open edges whose midpoint lies on the object: inside its bounds grown by a voxel and above
/// `z_min` (so the seam with the table top does not count).
fn object_boundary_edges(mesh: &TriMesh, b: syncscan_scene::Aabb, z_min: f32, vs: f32) -> usize {
    mesh.boundary_edges_where(|m| m[2] > z_min && (0..3).all(|k| m[k] >= b.min[k] - vs && m[k] <= b.max[k] + vs))
}
