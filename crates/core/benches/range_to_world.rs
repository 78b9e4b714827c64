//! `range_to_world`: a 640x480 pinhole range image with a pose to world points (target: at most
//! 1 ms per image on one core), plus the other models for comparison.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::range::{map_to_world, RangeImage, RangeModel};
use syncscan_core::Pose;

/// A synthetic depth image: a tilted plane with a few holes, like a real depth camera's.
fn depth_image(nu: u32, nv: u32) -> RangeImage {
    let data = (0..nu)
        .flat_map(|i| (0..nv).map(move |j| (i, j)))
        .map(|(i, j)| {
            if (i * 31 + j * 17) % 97 == 0 {
                0.0
            } else {
                1.0 + 0.001 * i as f32 + 0.0005 * j as f32
            }
        })
        .collect();
    RangeImage::from_vec(nu, nv, data).expect("valid image")
}

fn bench(c: &mut Criterion) {
    let (nu, nv) = (480, 640);
    let image = depth_image(nu, nv);
    let pose = Pose::new(
        Vector3::new(0.3, -0.2, 1.5),
        UnitQuaternion::from_euler_angles(0.1, 0.7, -0.3),
    );
    let mut out = vec![[0.0f32; 3]; (nu * nv) as usize];
    let mut g = c.benchmark_group("range_to_world");
    g.throughput(Throughput::Elements((nu * nv) as u64));
    for (name, z_depth) in [("pinhole_640x480_zdepth", true), ("pinhole_640x480_along_ray", false)] {
        let model = RangeModel::Pinhole {
            fx: 517.306408,
            fy: 516.469215,
            cx: 318.643040,
            cy: 255.313989,
            z_depth,
        };
        g.bench_function(name, |b| {
            b.iter(|| map_to_world(&model, black_box(image.view()), &pose, &mut out).expect("maps"))
        });
    }
    let model = RangeModel::Pinhole {
        fx: 517.3,
        fy: 516.5,
        cx: 318.6,
        cy: 255.3,
        z_depth: true,
    };
    let table = RangeModel::RayTable(model.to_ray_table(nu, nv).expect("expands"));
    g.bench_function("raytable_640x480", |b| {
        b.iter(|| map_to_world(&table, black_box(image.view()), &pose, &mut out).expect("maps"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
