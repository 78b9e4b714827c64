//! Ray insertion into the seed's work-cell occupancy map (200 x 200 x 100 voxels at 20 mm):
//! one synthetic 320 x 240 depth frame with 1.5 m rays (the workload of
//! `bench/peers/occupancy.py`, where OctoMap is the peer), and the information gain of one
//! next-best-view candidate.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use syncscan_apps::explore::{look_at, NbvPlanner, OccupancyMap, RangeCamera, ViewModel};

/// A 320 x 240 frame from the middle of the cell, ranges around 1.5 m.
fn frame(k: u32) -> ([f64; 3], Vec<[f32; 3]>) {
    let (w, h) = (320u32, 240u32);
    let f = (w as f64 / 2.0) / (30f64.to_radians()).tan();
    let yaw = k as f64 * std::f64::consts::FRAC_PI_2 + 0.3;
    let origin = [0.1 * (k as f64).cos(), 0.1 * (k as f64).sin(), 1.0];
    let pose = look_at(origin, [origin[0] + yaw.cos(), origin[1] + yaw.sin(), origin[2]]).expect("valid");
    let mut pts = Vec::with_capacity((w * h) as usize);
    for i in 0..h {
        for j in 0..w {
            let d = nalgebra::Vector3::new(
                (j as f64 - (w as f64 - 1.0) / 2.0) / f,
                (i as f64 - (h as f64 - 1.0) / 2.0) / f,
                1.0,
            )
            .normalize();
            let r = 1.5 + 0.15 * (7.0 * d.x + k as f64).sin() * (5.0 * d.y).cos();
            let p = pose.transform_point(&nalgebra::Point3::from(d * r));
            pts.push([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    (origin, pts)
}

fn bench(c: &mut Criterion) {
    let frames: Vec<_> = (0..4).map(frame).collect();
    let mut g = c.benchmark_group("occupancy");
    g.throughput(Throughput::Elements(frames[0].1.len() as u64));
    let mut map = OccupancyMap::work_cell();
    let mut k = 0;
    g.bench_function("insert_frame_320x240_1.5m_20mm", |b| {
        b.iter(|| {
            let (o, p) = &frames[k % frames.len()];
            k += 1;
            map.insert_points(*o, p).expect("finite origin")
        })
    });
    g.throughput(Throughput::Elements(1));
    let cam = RangeCamera::tof();
    let view = ViewModel::from_range_model(&cam.model(), cam.nu, cam.nv, 4, cam.min_range, cam.max_range, 0.2)
        .expect("valid camera");
    let mut planner = NbvPlanner::new(view);
    let fresh = OccupancyMap::work_cell();
    let pose = look_at([0.0, -0.6, 1.4], [0.0, 1.0, 0.5]).expect("valid");
    g.bench_function("gain_40x30_rays_4m", |b| b.iter(|| planner.gain(&fresh, &pose)));
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
