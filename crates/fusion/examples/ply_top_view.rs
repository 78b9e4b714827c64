//! Renders a top view (looking down the world z axis) of a binary PLY point cloud to a PNG,
//! shaded by height, so a fused cloud can be looked at without a 3D viewer. With `--side`, it
//! looks along the y axis instead (x right, z up).
//!
//! Run with `cargo run -p syncscan-fusion --example ply_top_view -- IN.ply OUT.png [--side]`.

use std::fs::File;
use std::io::{BufReader, BufWriter};

use syncscan_fusion::ply::read_points;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output, rest @ ..] = args.as_slice() else {
        return Err("usage: ply_top_view IN.ply OUT.png [--side]".into());
    };
    let side = rest.iter().any(|a| a == "--side");
    let points = read_points(BufReader::new(File::open(input)?))?;
    if points.is_empty() {
        return Err("the cloud is empty".into());
    }
    // Horizontal axes (u, v) and the depth axis used for shading.
    let (u, v, w) = if side { (0, 2, 1) } else { (0, 1, 2) };
    let range = |c: usize| {
        let mut vals: Vec<f32> = points.iter().map(|p| p[c]).filter(|x| x.is_finite()).collect();
        vals.sort_by(f32::total_cmp);
        // Robust bounds: 0.5 and 99.5 percentiles.
        (vals[vals.len() / 200], vals[vals.len() - 1 - vals.len() / 200])
    };
    let ((u0, u1), (v0, v1), (w0, w1)) = (range(u), range(v), range(w));
    let size = 800usize;
    let scale = (size as f32 - 1.0) / (u1 - u0).max(v1 - v0).max(1e-6);
    let mut best = vec![f32::NEG_INFINITY; size * size];
    for p in &points {
        let x = ((p[u] - u0) * scale).round();
        let y = ((v1 - p[v]) * scale).round();
        if x < 0.0 || y < 0.0 || x >= size as f32 || y >= size as f32 {
            continue;
        }
        let k = y as usize * size + x as usize;
        // Top view: the highest point wins; side view: the nearest to the viewer (smallest y).
        let key = if side { -p[w] } else { p[w] };
        best[k] = best[k].max(key);
    }
    let mut rgb = vec![255u8; size * size * 3];
    for (k, b) in best.iter().enumerate() {
        if b.is_finite() {
            let h = if side { -b } else { *b };
            let t = ((h - w0) / (w1 - w0).max(1e-6)).clamp(0.0, 1.0);
            // Blue (low / far) to red (high / near).
            rgb[3 * k] = (255.0 * t) as u8;
            rgb[3 * k + 1] = (255.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8;
            rgb[3 * k + 2] = (255.0 * (1.0 - t)) as u8;
        }
    }
    let mut enc = png::Encoder::new(BufWriter::new(File::create(output)?), size as u32, size as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&rgb)?;
    println!(
        "{} points; {} {:.2}..{:.2} m, {} {:.2}..{:.2} m, shade {:.2}..{:.2} m",
        points.len(),
        ["x", "y", "z"][u],
        u0,
        u1,
        ["x", "y", "z"][v],
        v0,
        v1,
        w0,
        w1
    );
    Ok(())
}
