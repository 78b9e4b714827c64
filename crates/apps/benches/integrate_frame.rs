//! Criterion bench `integrate_frame`: one 640x480 depth frame of a sphere in front of a wall,
//! integrated into a grid that already holds the previous frames (the steady state of a
//! sequence), at 10 mm and 5 mm voxels; plus the incremental re-mesh after it.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};
use syncscan_apps::surface::{MeshCache, TsdfConfig, VoxelBlockGrid};
use syncscan_core::{Pose, RangeImage, RangeModel};

const W: u32 = 640;
const H: u32 = 480;

fn model() -> RangeModel {
    RangeModel::Pinhole {
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
        z_depth: true,
    }
}

/// z-depth of a sphere (radius 0.25 m, 1 m ahead) in front of a wall at 1.6 m.
fn frame() -> RangeImage {
    let mut d = Vec::with_capacity((W * H) as usize);
    for i in 0..H {
        for j in 0..W {
            let r = [(j as f32 - 319.5) / 525.0, (i as f32 - 239.5) / 525.0, 1.0];
            let (c, rad) = (1.0f32, 0.25f32);
            let a = r[0] * r[0] + r[1] * r[1] + 1.0;
            let b = -2.0 * c;
            let disc = b * b - 4.0 * a * (c * c - rad * rad);
            let z = if disc >= 0.0 {
                (-b - disc.sqrt()) / (2.0 * a)
            } else {
                1.6
            };
            d.push(z);
        }
    }
    RangeImage::from_vec(H, W, d).unwrap()
}

fn bench(c: &mut Criterion) {
    let depth = frame();
    let mut g = c.benchmark_group("integrate_frame");
    g.sample_size(20);
    for vs in [0.01f32, 0.005] {
        let poses: Vec<Pose> = (0..8)
            .map(|k| {
                Pose::new(
                    Vector3::new(0.01 * k as f64, 0.0, 0.0),
                    UnitQuaternion::from_euler_angles(0.0, 0.01 * k as f64, 0.0),
                )
            })
            .collect();
        let mut grid = VoxelBlockGrid::new(TsdfConfig::new(vs)).unwrap();
        for p in &poses {
            grid.integrate_depth(depth.view(), &model(), p).unwrap();
        }
        let mut k = 0;
        g.bench_function(format!("640x480 voxel {} mm", vs * 1e3), |b| {
            b.iter(|| {
                k = (k + 1) % poses.len();
                grid.integrate_depth(depth.view(), &model(), &poses[k]).unwrap()
            })
        });
        let mut cache = MeshCache::new(1.0);
        cache.rebuild(&mut grid);
        g.bench_function(format!("640x480 voxel {} mm + remesh", vs * 1e3), |b| {
            b.iter(|| {
                k = (k + 1) % poses.len();
                grid.integrate_depth(depth.view(), &model(), &poses[k]).unwrap();
                cache.update(&mut grid)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
