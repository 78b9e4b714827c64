//! `raycast`: closest-hit rays per second on one core against a 100,352-triangle noisy terrain
//! (target: at least 5 M rays/s), for coherent rays (a 640x480 pinhole camera, as a ToF or
//! stereo sensor casts them) and incoherent ones (random origins and directions), plus the BVH
//! build time and the built-in `object` scene.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use rand::{Rng, SeedableRng};
use syncscan_scene::{Bvh, Ray, Scene, TriangleMesh, Vec3};

fn camera_rays(eye: Vec3, target: Vec3, w: usize, h: usize, f: f32) -> Vec<Ray> {
    let fwd = (target - eye).normalize();
    let right = fwd.cross(&Vec3::z()).normalize();
    let up = right.cross(&fwd);
    let mut rays = Vec::with_capacity(w * h);
    for i in 0..h {
        for j in 0..w {
            let x = (j as f32 - w as f32 / 2.0) / f;
            let y = (i as f32 - h as f32 / 2.0) / f;
            rays.push(Ray::new(eye, fwd + right * x - up * y));
        }
    }
    rays
}

fn bench(c: &mut Criterion) {
    let mesh = TriangleMesh::terrain(225, 2.0, 0.3, 7);
    assert_eq!(mesh.triangles().len(), 100_352);
    let bvh = Bvh::build(&mesh);
    let coherent = camera_rays(Vec3::new(0.0, -1.5, 1.2), Vec3::zeros(), 640, 480, 500.0);
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let incoherent: Vec<Ray> = (0..100_000)
        .map(|_| {
            let o = Vec3::new(
                rng.random_range(-1.5..1.5),
                rng.random_range(-1.5..1.5),
                rng.random_range(0.5..1.5),
            );
            let t = Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.0);
            Ray::new(o, t - o)
        })
        .collect();
    let hits = coherent.iter().filter(|r| bvh.cast(r, f32::INFINITY).is_some()).count();
    assert!(hits > coherent.len() / 2, "camera must mostly see the mesh");

    let mut g = c.benchmark_group("raycast");
    g.sample_size(20);
    g.throughput(Throughput::Elements(coherent.len() as u64));
    g.bench_function("terrain_100k_camera_640x480", |b| {
        b.iter(|| {
            let mut n = 0u32;
            for r in &coherent {
                n += bvh.cast(black_box(r), f32::INFINITY).is_some() as u32;
            }
            n
        })
    });
    g.throughput(Throughput::Elements(incoherent.len() as u64));
    g.bench_function("terrain_100k_random_100k", |b| {
        b.iter(|| {
            let mut n = 0u32;
            for r in &incoherent {
                n += bvh.cast(black_box(r), f32::INFINITY).is_some() as u32;
            }
            n
        })
    });
    let scene = Scene::builtin("object").expect("built-in scene");
    let object_rays = camera_rays(Vec3::new(0.0, -0.6, 1.2), Vec3::new(0.0, 0.0, 0.8), 640, 480, 500.0);
    g.throughput(Throughput::Elements(object_rays.len() as u64));
    g.bench_function("scene_object_camera_640x480", |b| {
        b.iter(|| {
            let mut n = 0u32;
            for r in &object_rays {
                n += scene.cast(black_box(r), 10.0).is_some() as u32;
            }
            n
        })
    });
    g.finish();
    let mut g = c.benchmark_group("bvh_build");
    g.sample_size(10);
    g.bench_function("terrain_100k", |b| b.iter(|| Bvh::build(black_box(&mesh))));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
