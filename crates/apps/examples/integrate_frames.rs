//! Integrates a recorded depth-frame sequence (`frames.txt`, see
//! `syncscan_apps::surface::frames`) into a TSDF, times it in-process, meshes, writes a binary
//! PLY and prints one JSON line: the syncscan side of `bench/peers/surface.py`.
//!
//! All PNGs are decoded before the clock starts, so `ms_per_frame` is integration only (what the
//! peer measures for Open3D: block allocation plus voxel update). `ms_mesh_per_frame` is the
//! incremental re-mesh after each frame, measured separately, and `ms_final_mesh` the welding of
//! the current mesh at the end. `cpu_ms_per_frame` is the process CPU time of integration (all
//! threads), the per-core cost to compare when the two sides use different thread counts.
//!
//! ```text
//! cargo run --release -p syncscan-apps --example integrate_frames -- --frames DIR/frames.txt \
//!     --voxel 0.01 --out mesh.ply [--trunc-voxels 4] [--min-weight 1] [--threads N] [--color] [--no-mesh-per-frame]
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use syncscan_apps::surface::frames::FrameSet;
use syncscan_apps::surface::{ply, Reconstructor, ReconstructorConfig};
use syncscan_core::{RangeImage, RangeModel};

mod common;
use common::read_rgb;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut frames_path = None;
    let mut voxel = 0.01f32;
    let mut out = None;
    let mut trunc = 4.0f32;
    let mut min_weight = 1.0f32;
    let mut threads = None;
    let mut color = false;
    let mut mesh_per_frame = true;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--frames" => frames_path = Some(PathBuf::from(val()?)),
            "--voxel" => voxel = val()?.parse()?,
            "--out" => out = Some(PathBuf::from(val()?)),
            "--trunc-voxels" => trunc = val()?.parse()?,
            "--min-weight" => min_weight = val()?.parse()?,
            "--threads" => threads = Some(val()?.parse()?),
            "--color" => color = true,
            "--no-mesh-per-frame" => mesh_per_frame = false,
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let frames_path = frames_path.ok_or("--frames FILE is required")?;
    let dir = frames_path.parent().unwrap_or(Path::new(".")).to_path_buf();
    let set = FrameSet::read(&frames_path)?;
    let mut cfg = ReconstructorConfig::new(voxel);
    cfg.tsdf.trunc_voxels = trunc;
    cfg.tsdf.depth_min = set.depth_range.0 as f32;
    cfg.tsdf.depth_max = set.depth_range.1 as f32;
    cfg.min_weight = min_weight;
    if let Some(t) = threads {
        cfg.tsdf.threads = t;
    }
    let threads = cfg.tsdf.threads;
    let mut rec = Reconstructor::new(cfg)?;
    let cam = set.camera;
    let model = RangeModel::Pinhole {
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
        z_depth: true,
    };
    let mut depths = Vec::new();
    let mut images = Vec::new();
    for k in 0..set.frames.len() {
        depths.push(read_depth(&set.depth_path(&dir, k), set.depth_scale)?);
        if color {
            let rgb = dir.join(set.frames[k].depth.replacen("depth", "rgb", 1));
            images.push(read_rgb(&rgb).ok());
        }
    }
    let mut integrate_s = Vec::new();
    let mut cpu_s = 0.0;
    let mut totals = [0usize; 4];
    let mut mesh_s = 0.0;
    let mut mesh_cpu_s = 0.0;
    let mut color_s = 0.0;
    for (k, d) in depths.iter().enumerate() {
        let pose = set.frames[k].world_t_camera;
        let c0 = process_cpu_s();
        let t0 = Instant::now();
        let st = rec.integrate_range(d.view(), &model, &pose)?;
        integrate_s.push(t0.elapsed().as_secs_f64());
        cpu_s += process_cpu_s() - c0;
        totals[0] += st.blocks_touched;
        totals[1] += st.blocks_allocated;
        totals[2] += st.voxel_updates;
        totals[3] += st.points_used;
        if let Some(Some(img)) = images.get(k) {
            let t = Instant::now();
            rec.integrate_camera(img.view()?, &cam, &pose)?;
            color_s += t.elapsed().as_secs_f64();
        }
        if mesh_per_frame {
            let c = process_cpu_s();
            let t = Instant::now();
            rec.update_mesh();
            mesh_s += t.elapsed().as_secs_f64();
            mesh_cpu_s += process_cpu_s() - c;
        }
    }
    let t = Instant::now();
    let up = rec.update_mesh();
    let mesh = rec.mesh();
    let final_mesh_s = t.elapsed().as_secs_f64();
    if let Some(out) = &out {
        ply::write_binary(out, &mesh, &rec.ply_comments())?;
    }
    let n = integrate_s.len().max(1) as f64;
    let mut sorted = integrate_s.clone();
    sorted.sort_by(f64::total_cmp);
    let json = serde_json::json!({
        "frames": integrate_s.len(),
        "voxel_m": voxel,
        "threads": threads,
        "ms_per_frame": integrate_s.iter().sum::<f64>() / n * 1e3,
        "cpu_ms_per_frame": cpu_s / n * 1e3,
        "blocks_touched_per_frame": totals[0] as f64 / n,
        "blocks_allocated_per_frame": totals[1] as f64 / n,
        "voxel_updates_per_frame": totals[2] as f64 / n,
        "pixels_used_per_frame": totals[3] as f64 / n,
        "ms_per_frame_median": sorted.get(sorted.len() / 2).copied().unwrap_or(0.0) * 1e3,
        "ms_mesh_per_frame": mesh_s / n * 1e3,
        "cpu_ms_mesh_per_frame": mesh_cpu_s / n * 1e3,
        "ms_color_per_frame": color_s / n * 1e3,
        "ms_final_mesh": final_mesh_s * 1e3,
        "blocks": rec.grid().block_count(),
        "vertices": mesh.vertex_count(),
        "triangles": mesh.triangles.len(),
        "boundary_edges": mesh.boundary_edges(),
        "area_m2": mesh.area(),
        "mesh_blocks": up.blocks_with_surface,
    });
    println!("{json}");
    Ok(())
}

/// CPU time of this process (all threads, including finished ones), seconds.
fn process_cpu_s() -> f64 {
    syncscan_core::time::process_cpu_ns() as f64 * 1e-9
}

/// A 16-bit depth PNG as a z-depth range image in metres (0 = invalid).
fn read_depth(path: &Path, scale: f64) -> Result<RangeImage, Box<dyn std::error::Error>> {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path)?));
    let mut reader = dec.read_info()?;
    let mut buf = vec![0; reader.output_buffer_size().ok_or("PNG too large")?];
    let info = reader.next_frame(&mut buf)?;
    if info.bit_depth != png::BitDepth::Sixteen || info.color_type != png::ColorType::Grayscale {
        return Err(format!("{}: expected a 16-bit grey PNG", path.display()).into());
    }
    let data: Vec<f32> = buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|b| {
            let v = u16::from_be_bytes([b[0], b[1]]);
            if v == 0 {
                f32::NAN
            } else {
                (v as f64 / scale) as f32
            }
        })
        .collect();
    Ok(RangeImage::from_vec(info.height, info.width, data)?)
}
