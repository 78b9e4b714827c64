//! `raycast`: closest-hit rays per second on one core against a 100,352-triangle noisy terrain
//! (target: at least 5 M rays/s), for coherent rays (a 640x480 pinhole camera, as a ToF or
//! stereo sensor casts them) and incoherent ones (random origins and directions), plus the BVH
//! build time and the built-in `object` scene.
//!
//! The `raycast_cpu` group repeats the two terrain cases timed by the thread's CPU time
//! (`CLOCK_THREAD_CPUTIME_ID`) instead of the wall clock: on a loaded machine the wall clock
//! also counts the time the bench waits for a core, the CPU time only what one core spent.

use std::hint::black_box;

use criterion::measurement::{Measurement, ValueFormatter, WallTime};
use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion, Throughput};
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

/// The calling thread's CPU time, in nanoseconds (formatted like the wall clock).
struct CpuTime(WallTime);

fn thread_cpu_ns() -> u64 {
    syncscan_core::time::thread_cpu_ns().max(0) as u64
}

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, start: u64) -> u64 {
        thread_cpu_ns() - start
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        self.0.formatter()
    }
}

/// The 100,352-triangle terrain, its BVH and the two ray sets.
struct Terrain {
    mesh: TriangleMesh,
    bvh: Bvh,
    coherent: Vec<Ray>,
    incoherent: Vec<Ray>,
}

fn terrain() -> Terrain {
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
    Terrain {
        mesh,
        bvh,
        coherent,
        incoherent,
    }
}

/// Closest-hit casts of `rays`, counting hits.
fn cast_all<M: Measurement>(g: &mut BenchmarkGroup<'_, M>, name: &str, bvh: &Bvh, rays: &[Ray]) {
    g.throughput(Throughput::Elements(rays.len() as u64));
    g.bench_function(name, |b| {
        b.iter(|| {
            let mut n = 0u32;
            for r in rays {
                n += bvh.cast(black_box(r), f32::INFINITY).is_some() as u32;
            }
            n
        })
    });
}

fn bench(c: &mut Criterion) {
    let t = terrain();
    let mut g = c.benchmark_group("raycast");
    g.sample_size(20);
    cast_all(&mut g, "terrain_100k_camera_640x480", &t.bvh, &t.coherent);
    cast_all(&mut g, "terrain_100k_random_100k", &t.bvh, &t.incoherent);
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
    g.bench_function("terrain_100k", |b| b.iter(|| Bvh::build(black_box(&t.mesh))));
    g.finish();
}

fn bench_cpu(c: &mut Criterion<CpuTime>) {
    let t = terrain();
    let mut g = c.benchmark_group("raycast_cpu");
    g.sample_size(20);
    cast_all(&mut g, "terrain_100k_camera_640x480", &t.bvh, &t.coherent);
    cast_all(&mut g, "terrain_100k_random_100k", &t.bvh, &t.incoherent);
    g.finish();
}

criterion_group!(benches, bench);
criterion_group! {
    name = benches_cpu;
    config = Criterion::default().with_measurement(CpuTime(WallTime));
    targets = bench_cpu
}
criterion_main!(benches, benches_cpu);
