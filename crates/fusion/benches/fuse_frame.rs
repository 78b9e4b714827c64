//! `fuse_frame`: the cost of fusing one 640 x 480 depth frame (pose lookup, mapping of every
//! valid cell to the world, the copy of the image into the fused frame) in a steady-state loop
//! that recycles the frames' buffers; `map_to_world_640x480` is the mapping alone.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;
use syncscan_core::wire::Meta;
use syncscan_core::{Pose, PoseSample, RangeImage, RangeModel, Stamp, SyncKind};
use syncscan_fusion::{Fuser, FuserConfig};

const MS: i64 = 1_000_000;

fn depth_frame() -> RangeImage {
    let (w, h) = (640u32, 480u32);
    // A desk-like scene: a slanted plane with 25 % invalid cells, as in a real Kinect frame.
    let data = (0..h)
        .flat_map(|i| (0..w).map(move |j| (i, j)))
        .map(|(i, j)| {
            if (i * 7 + j * 3) % 4 == 0 {
                f32::NAN
            } else {
                0.8 + 0.001 * i as f32
            }
        })
        .collect();
    RangeImage::from_vec(h, w, data).unwrap()
}

fn bench(c: &mut Criterion) {
    let model = RangeModel::Pinhole {
        fx: 517.3,
        fy: 516.5,
        cx: 318.6,
        cy: 255.3,
        z_depth: true,
    };
    let image = depth_frame();
    let local_t_sensor = Pose::new(
        Vector3::new(0.01, 0.02, 0.03),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    );
    let mut fuser = Fuser::new(FuserConfig::new(1, model.clone(), 2, local_t_sensor)).unwrap();
    for k in 0..1000 {
        fuser.push_pose(PoseSample {
            sensor_id: 2,
            stamp: Stamp(k * 10 * MS),
            quality: 1.0,
            world_t_local: Pose::new(
                Vector3::new(k as f64 * 1e-3, 0.0, 1.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, k as f64 * 1e-3),
            ),
        });
    }
    let mut seq = 0u64;
    c.bench_function("fuse_frame", |b| {
        b.iter(|| {
            seq += 1;
            let meta = Meta {
                sensor_id: 1,
                sequence: seq,
                stamp: Stamp(5_000 * MS + (seq % 400) as i64 * 7 * MS + 333),
                sync: SyncKind::HSynced,
            };
            fuser.push_range(&meta, black_box(image.view()));
            let frame = fuser.poll().expect("fused");
            black_box(&frame);
            // A steady-state consumer gives the buffers back.
            fuser.recycle(frame);
        })
    });
    let pose = Pose::new(
        Vector3::new(0.1, 0.2, 1.0),
        UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
    );
    let mut out = vec![[0.0f32; 3]; 640 * 480];
    c.bench_function("map_to_world_640x480", |b| {
        b.iter(|| syncscan_core::range::map_to_world(&model, black_box(image.view()), &pose, &mut out).unwrap())
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
