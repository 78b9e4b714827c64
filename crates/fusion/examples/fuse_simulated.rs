//! A simulated ToF camera on a tracked hand-held rig: 100 Hz tracker, 30 Hz depth frames of a
//! wall 1 m away, the depth stream arriving 25 ms ahead of the tracker (so frames wait for their
//! bracketing poses). Every fused frame's points should lie on the wall `z = 1` in the world.
//!
//! Run with `cargo run -p syncscan-fusion --example fuse_simulated`.

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::Meta;
use syncscan_core::{Pose, PoseSample, RangeImage, RangeModel, Stamp, SyncKind};
use syncscan_fusion::{Fuser, FuserConfig};

const MS: i64 = 1_000_000;

/// The rig's pose (`world_T_local`) at `ns`: a slow sway in x and a small yaw.
fn rig(ns: i64) -> Pose {
    let t = ns as f64 * 1e-9;
    Pose::new(
        Vector3::new(0.2 * (1.5 * t).sin(), 0.05 * t, 0.0),
        UnitQuaternion::from_euler_angles(0.0, 0.1 * (2.0 * t).sin(), 0.0),
    )
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (w, h) = (64u32, 48u32);
    let model = RangeModel::Pinhole {
        fx: 60.0,
        fy: 60.0,
        cx: 31.5,
        cy: 23.5,
        z_depth: false,
    };
    // The camera sits 5 cm in front of the tracked body.
    let local_t_sensor = Pose::new(Vector3::new(0.0, 0.0, 0.05), UnitQuaternion::identity());
    let mut fuser = Fuser::new(FuserConfig::new(7, model.clone(), 1, local_t_sensor))?;

    let mut worst = 0.0f64;
    let mut fused = 0;
    for step in 0..300 {
        let ns = step * 10 * MS;
        // The tracker's sample at ns arrives 25 ms late: push the one of ns - 25 ms now.
        let late = ns - 25 * MS;
        if late >= 0 {
            fuser.push_pose(PoseSample {
                sensor_id: 1,
                stamp: Stamp(late),
                quality: 1.0,
                world_t_local: rig(late),
            });
        }
        if step % 3 == 0 {
            // Ray-cast the wall z = 1 from the camera's true pose.
            let cam = rig(ns) * local_t_sensor;
            let mut d = vec![f32::NAN; (w * h) as usize];
            for i in 0..h {
                for j in 0..w {
                    let (_, dir) = model.ray(i, j, w).expect("pinhole rays exist");
                    let r = cam.transform_vector(&Vector3::from(dir));
                    let o = cam.translation();
                    if r.z > 1e-6 {
                        d[(i * w + j) as usize] = ((1.0 - o.z) / r.z) as f32;
                    }
                }
            }
            let image = RangeImage::from_vec(h, w, d)?;
            let meta = Meta {
                sensor_id: 7,
                sequence: step as u64,
                stamp: Stamp(ns),
                sync: SyncKind::HSynced,
            };
            fuser.push_range(&meta, image.view());
        }
        while let Some(frame) = fuser.poll() {
            fused += 1;
            for p in &frame.points.points {
                worst = worst.max((p[2] as f64 - 1.0).abs());
            }
        }
    }
    fuser.finish();
    let s = fuser.stats();
    println!(
        "received {} frames, fused {fused} ({} waited for poses), dropped {:?}; worst distance from the wall {:.2} mm",
        s.received,
        s.waited,
        s.drops().map(|(r, n)| (r.name(), n)).collect::<Vec<_>>(),
        worst * 1e3
    );
    Ok(())
}
