//! Criterion bench `integrate_frame`: one 640x480 depth frame of a sphere in front of a wall
//! (the wall fills the image, more surface than the peer's `object` frames), integrated on
//! one thread into a grid that already holds the previous frames (the steady state of a
//! sequence), at 10 mm and 5 mm voxels; plus the incremental re-mesh after it. And one profile
//! of the simulated laser stripe profiler (`sim_lsp`: 256 columns, its noise) on the `object`
//! scene, integrated along its lines of sight into a grid that holds the sweep so far, at 5 mm
//! and 10 mm.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use syncscan_apps::surface::{MeshCache, TsdfConfig, VoxelBlockGrid};
use syncscan_core::{Pose, RangeImage, RangeImageView, RangeModel};
use syncscan_scene::Scene;
use syncscan_sensors::bridge::drivers::sim_lsp::Params;
use syncscan_sensors::sim::look_at;
use syncscan_sensors::sim::render::render_light_plane;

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
        // One thread: the per-core cost (the default uses every core).
        let mut cfg = TsdfConfig::new(vs);
        cfg.threads = 1;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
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

/// 100 profiles (2 s at 50 Hz) of a stripe sweeping up the object from one side.
fn stripe_profiles() -> (RangeModel, Vec<(Pose, Vec<f32>)>) {
    let scene = Scene::builtin("object").unwrap();
    let params = Params::default();
    let nv = params.columns;
    let (model, laser) = params.geometry();
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let b = scene.object("blob").unwrap().bounds();
    let profiles = (0..100)
        .map(|k| {
            let s = k as f64 / 99.0;
            let target = Vector3::new(0.0, 0.0, b.min[2] as f64 + 0.01 + s * (b.max[2] - b.min[2]) as f64);
            let el = (10.0f64 + 65.0 * s).to_radians();
            let az = 0.3 * s;
            let eye =
                target + params.working_distance_m * Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let pose = look_at(eye, target, Vector3::z());
            let mut r = vec![0f32; nv as usize];
            render_light_plane(&scene, &pose, &model, nv, laser, &params.noise, &mut rng, &mut r);
            (pose, r)
        })
        .collect();
    (model, profiles)
}

fn bench_stripe(c: &mut Criterion) {
    let (model, profiles) = stripe_profiles();
    let mut g = c.benchmark_group("integrate_profile");
    for vs in [0.005f32, 0.01] {
        let mut cfg = TsdfConfig::new(vs);
        cfg.depth_max = 1.2;
        let mut grid = VoxelBlockGrid::new(cfg).unwrap();
        for (pose, r) in &profiles {
            let img = RangeImageView::new(1, r.len() as u32, r).unwrap();
            grid.integrate_depth(img, &model, pose).unwrap();
        }
        let mut k = 0;
        g.bench_function(format!("1x256 stripe voxel {} mm", vs * 1e3), |b| {
            b.iter(|| {
                k = (k + 1) % profiles.len();
                let (pose, r) = &profiles[k];
                let img = RangeImageView::new(1, r.len() as u32, r).unwrap();
                grid.integrate_depth(img, &model, pose).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_stripe);
criterion_main!(benches);
