//! The surface node's work on the demo's data, offline: how the cost of integration, colour,
//! meshing and delta encoding grows with the model (issue #17).
//!
//! The simulated 3D-Modeller of `syncscan demo` (scene `object`, the rig swept by hand) is
//! rendered without its timing: the laser stripe profiler (1 x 256, 50 Hz), the stereo scanner
//! (320 x 240, 3 Hz) and the RGB camera (320 x 240, 10 Hz; integrated at 4 Hz, the node's
//! `color_interval`) at their true poses, mapped to world
//! points as the fusion stage does, and fed to a [`Reconstructor`] in stamp order as fast as it
//! goes. Every 50 ms of data the mesh is updated where the geometry changed and every changed
//! chunk encoded as the node's `MeshChunk` delta; colour-only changes are re-meshed once per
//! second and sent at most once per second per chunk, as the node does. Every `--every` seconds of data it prints one JSON line with the process CPU time
//! (`getrusage`, all threads) each phase took per second of data, and the model's size; the
//! last line has a hash of the final mesh (equal for every `--threads`).
//!
//! ```text
//! cargo run --release -p syncscan-apps --example modeller_cost -- [--seconds 120] [--every 10]
//!     [--threads N] [--voxel-mm 4]
//! ```

use std::collections::BTreeMap;
use std::hash::{Hash, Hasher};

use nalgebra::{UnitQuaternion, Vector3};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use syncscan_apps::surface::{ChunkKey, Reconstructor, ReconstructorConfig};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{
    CameraModel, ImageView, PixelFormat, PointBatchView, Pose, RangeImage, RangeModel, Stamp, SyncKind,
};
use syncscan_sensors::bridge::drivers::{sim_lsp, sim_rgb, sim_stereo};
use syncscan_sensors::sim::render::{render_light_plane, render_pinhole, render_rgb};
use syncscan_sensors::sim::{Motion, SimWorld};

/// Process CPU time (user + system, every thread), seconds.
fn cpu_s() -> f64 {
    // SAFETY: `getrusage` writes one `rusage` into the zeroed value it is given.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: RUSAGE_SELF with a valid pointer to an `rusage`.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut ru) };
    let t = |v: libc::timeval| v.tv_sec as f64 + v.tv_usec as f64 * 1e-6;
    t(ru.ru_utime) + t(ru.ru_stime)
}

#[derive(Default)]
struct Phases {
    integrate: f64,
    color: f64,
    mesh: f64,
    encode: f64,
    deltas: u64,
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (mut seconds, mut every, mut threads, mut voxel_mm) = (120.0f64, 10.0f64, None, 4.0f32);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--seconds" => seconds = val()?.parse()?,
            "--every" => every = val()?.parse()?,
            "--threads" => threads = Some(val()?.parse::<usize>()?),
            "--voxel-mm" => voxel_mm = val()?.parse()?,
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let world = SimWorld::builtin("object", Motion::Sweep, 1)?;
    let lsp = sim_lsp::Params::default();
    let (lsp_model, laser) = lsp.geometry();
    let lsp_t = Pose::new(
        Vector3::new(0.0, 0.02, 0.0),
        UnitQuaternion::from_euler_angles(-0.087, 0.0, 0.0),
    );
    let stereo = sim_stereo::Params {
        width: 320,
        height: 240,
        f: 262.5,
        ..Default::default()
    };
    let stereo_model = RangeModel::Pinhole {
        fx: stereo.f,
        fy: stereo.f,
        cx: (stereo.width as f64 - 1.0) / 2.0,
        cy: (stereo.height as f64 - 1.0) / 2.0,
        z_depth: true,
    };
    let stereo_t = Pose::new(Vector3::new(-0.05, 0.0, 0.0), UnitQuaternion::identity());
    let rgb = sim_rgb::Params::default();
    let camera = CameraModel {
        width: rgb.width,
        height: rgb.height,
        fx: rgb.f,
        fy: rgb.f,
        cx: rgb.width as f64 / 2.0,
        cy: rgb.height as f64 / 2.0,
    };
    let rgb_t = Pose::new(Vector3::new(0.03, 0.0, 0.0), UnitQuaternion::identity());

    let mut cfg = ReconstructorConfig::new(voxel_mm * 1e-3);
    if let Some(t) = threads {
        cfg.tsdf.threads = t;
    }
    let mut rec = Reconstructor::new(cfg)?;
    let mut rng = SmallRng::seed_from_u64(7);
    let mut cells = vec![0f32; 320 * 240];
    let mut pts = vec![[0f32; 3]; 320 * 240];
    let mut pixels = vec![0u8; (rgb.width * rgb.height * 3) as usize];
    let mut recolored: BTreeMap<ChunkKey, f64> = BTreeMap::new();
    let mut ph = Phases::default();
    let mut last = Phases::default();
    let mut last_report = 0.0;
    let meta = Meta {
        sensor_id: 0,
        sequence: 0,
        stamp: Stamp::from_nanos(0),
        sync: SyncKind::Unsynced,
    };
    // Events in 10 ms ticks: lsp every 2, rgb integrated every 25, stereo every 33 or 34, publication every 5.
    let ticks = (seconds * 100.0).round() as u64;
    for tick in 1..=ticks {
        let t = tick as f64 * 0.01;
        let stamp = Stamp::from_nanos((t * 1e9) as i64);
        let rig = world.rig_pose(stamp);
        let mut integrate =
            |rec: &mut Reconstructor, model: &RangeModel, local: &Pose, nu: u32, nv: u32, stripe: bool| {
                let pose = rig.compose(local);
                let cells = &mut cells[..(nu * nv) as usize];
                if stripe {
                    render_light_plane(&world.scene, &pose, model, nv, laser, &lsp.noise, &mut rng, cells);
                } else {
                    render_pinhole(&world.scene, &pose, model, nu, nv, &stereo.noise, &mut rng, cells);
                }
                let img = RangeImage::from_vec(nu, nv, cells.to_vec()).expect("frame size");
                let n = syncscan_core::range::map_to_world(model, img.view(), &pose, &mut pts).expect("mapping");
                let tr = pose.translation();
                let c0 = cpu_s();
                rec.integrate_points(PointBatchView {
                    origin: [tr.x, tr.y, tr.z],
                    points: &pts[..n],
                    intensity: &[],
                });
                cpu_s() - c0
            };
        if tick % 2 == 0 {
            ph.integrate += integrate(&mut rec, &lsp_model, &lsp_t, 1, lsp.columns, true);
        }
        if (tick * 3) % 100 < 3 {
            ph.integrate += integrate(&mut rec, &stereo_model, &stereo_t, stereo.height, stereo.width, false);
        }
        if tick % 25 == 0 {
            let pose = rig.compose(&rgb_t);
            render_rgb(&world.scene, &pose, &camera, rgb.noise_dn, &mut rng, &mut pixels);
            let view = ImageView::new(rgb.width, rgb.height, rgb.width * 3, PixelFormat::Rgb8, &pixels)?;
            let c0 = cpu_s();
            rec.integrate_camera(view, &camera, &pose)?;
            ph.color += cpu_s() - c0;
        }
        if tick % 5 == 0 {
            let c0 = cpu_s();
            rec.update_mesh_geometry();
            if tick % 100 == 0 {
                rec.update_mesh_colors();
            }
            let mut send = rec.take_dirty_chunks();
            for c in rec.take_recolored_chunks() {
                recolored.entry(c).or_insert(t);
            }
            let c1 = cpu_s();
            ph.mesh += c1 - c0;
            let due: Vec<ChunkKey> = recolored
                .iter()
                .filter(|(_, &t0)| t - t0 >= 1.0)
                .map(|(k, _)| *k)
                .collect();
            for c in due {
                recolored.remove(&c);
                send.push(c);
            }
            for c in send {
                let chunk = rec.mesh_cache().chunk_mesh(c);
                let buf = wire::encode_to_buf(&Message::MeshChunk(chunk.view(c, false)), &meta)?;
                std::hint::black_box(buf);
                ph.deltas += 1;
            }
            ph.encode += cpu_s() - c1;
        }
        if t - last_report >= every - 1e-9 || tick == ticks {
            let span = t - last_report;
            let per = |a: f64, b: f64| ((a - b) / span * 1e3).round();
            let m = rec.mesh_cache();
            println!(
                "{}",
                serde_json::json!({
                    "t_s": t.round(),
                    "integrate_ms_per_s": per(ph.integrate, last.integrate),
                    "color_ms_per_s": per(ph.color, last.color),
                    "mesh_ms_per_s": per(ph.mesh, last.mesh),
                    "encode_ms_per_s": per(ph.encode, last.encode),
                    "total_ms_per_s": per(ph.integrate + ph.color + ph.mesh + ph.encode, last.integrate + last.color + last.mesh + last.encode),
                    "deltas_per_s": ((ph.deltas - last.deltas) as f64 / span).round(),
                    "blocks": rec.grid().block_count(),
                    "chunks": m.chunk_count(),
                    "triangles": m.triangle_count(),
                })
            );
            last = Phases { ..ph };
            last_report = t;
        }
    }
    rec.update_mesh();
    let mesh = rec.mesh();
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for p in &mesh.positions {
        p.map(f32::to_bits).hash(&mut h);
    }
    mesh.colors.hash(&mut h);
    mesh.triangles.hash(&mut h);
    println!(
        "{}",
        serde_json::json!({"final": true, "vertices": mesh.vertex_count(), "triangles": mesh.triangles.len(), "mesh_hash": format!("{:016x}", h.finish())})
    );
    Ok(())
}
