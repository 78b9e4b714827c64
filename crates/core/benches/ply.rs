//! `ply`: reading and writing a coloured mesh the size of a reconstruction (500 x 500 vertices,
//! about 500k triangles) in the binary and ASCII layouts, and reading only its points.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use syncscan_core::ply::{self, Encoding, PlyMesh};

/// Positions, colours and triangles.
type Mesh = (Vec<[f32; 3]>, Vec<[u8; 3]>, Vec<[u32; 3]>);

/// A wavy `n x n` grid: positions, colours and two triangles per cell.
fn grid(n: u32) -> Mesh {
    let positions = (0..n * n)
        .map(|k| {
            let (x, y) = ((k % n) as f32 * 0.002, (k / n) as f32 * 0.002);
            [x, y, 0.01 * (40.0 * x).sin() * (30.0 * y).cos()]
        })
        .collect();
    let colors = (0..n * n)
        .map(|k| [(k % 251) as u8, (k % 241) as u8, (k % 239) as u8])
        .collect();
    let triangles = (0..(n - 1) * (n - 1))
        .flat_map(|c| {
            let (i, j) = (c % (n - 1), c / (n - 1));
            let v = j * n + i;
            [[v, v + 1, v + n + 1], [v, v + n + 1, v + n]]
        })
        .collect();
    (positions, colors, triangles)
}

fn bench(c: &mut Criterion) {
    let (positions, colors, triangles) = grid(500);
    let comments = ["syncscan voxel_size 0.002".to_string()];
    let mesh = PlyMesh {
        positions: &positions,
        colors: Some(&colors),
        triangles: Some(&triangles),
        comments: &comments,
    };
    let binary = ply::encode(&mesh, Encoding::BinaryLittleEndian);
    let ascii = ply::encode(&mesh, Encoding::Ascii);
    let mut g = c.benchmark_group("ply");
    g.throughput(Throughput::Elements(positions.len() as u64));
    g.bench_function("encode_binary_250k_vertices", |b| {
        b.iter(|| ply::encode(black_box(&mesh), Encoding::BinaryLittleEndian))
    });
    g.bench_function("parse_binary_250k_vertices", |b| {
        b.iter(|| ply::parse(black_box(&binary)).expect("valid"))
    });
    g.bench_function("parse_points_binary_250k_vertices", |b| {
        b.iter(|| ply::parse_points(black_box(&binary)).expect("valid"))
    });
    g.bench_function("parse_ascii_250k_vertices", |b| {
        b.iter(|| ply::parse(black_box(&ascii)).expect("valid"))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
