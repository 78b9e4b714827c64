//! Times `range::map_to_world` on one depth PNG (16-bit, TUM's 5000 units per metre), for the
//! Open3D comparison in `bench/peers/range_to_world.py`. Prints one JSON line
//! `{"syncscan_ms": best-of-N, "median_ms", "points"}`.
//!
//! `cargo run --release -p syncscan-core --example range_to_world_timing -- DEPTH.png [ITERS]`

use std::time::Instant;

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::range::{map_to_world, RangeImage, RangeModel};
use syncscan_core::Pose;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = args.next().ok_or("usage: range_to_world_timing DEPTH.png [ITERS]")?;
    let iters: usize = args.next().map(|s| s.parse()).transpose()?.unwrap_or(200);
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&path)?));
    let mut reader = decoder.read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("image too large")?];
    let info = reader.next_frame(&mut buf)?;
    if info.bit_depth != png::BitDepth::Sixteen || info.color_type != png::ColorType::Grayscale {
        return Err(format!("{path}: expected a 16-bit grey PNG").into());
    }
    let depth: Vec<f32> = buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|b| u16::from_be_bytes([b[0], b[1]]) as f32 / 5000.0)
        .collect();
    let image = RangeImage::from_vec(info.height, info.width, depth)?;
    let model = RangeModel::Pinhole {
        fx: 517.306408,
        fy: 516.469215,
        cx: 318.643040,
        cy: 255.313989,
        z_depth: true,
    };
    let pose = Pose::new(
        Vector3::new(1.3, 0.6, 1.6),
        UnitQuaternion::from_euler_angles(0.4, -0.3, 2.0),
    );
    let mut out = vec![[0.0f32; 3]; image.data().len()];
    let mut times = Vec::with_capacity(iters);
    let mut n = 0;
    for _ in 0..iters {
        let t = Instant::now();
        n = map_to_world(&model, image.view(), &pose, &mut out)?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        std::hint::black_box(&out);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "{{\"syncscan_ms\": {:.4}, \"median_ms\": {:.4}, \"points\": {n}}}",
        times[0],
        times[times.len() / 2]
    );
    Ok(())
}
