//! Renders a sequence of simulated depth frames around a built-in scene, the shared input of
//! comparative runs (`bench/peers/surface.py`): 16-bit depth PNGs (z-depth, 5000 units per
//! metre, 0 = no reading), RGB PNGs and a `frames.txt` index (see
//! `syncscan_apps::surface::frames`).
//!
//! The depth camera is the simulated ToF of `syncscan-sensors` at 640x480 (f = 525 px) with its
//! default noise model (`sim_tof::Params::default().noise`: 4 mm + 0.2 % of the distance, grazing
//! and dark-surface dropouts); the rig follows the simulated hand-guided sweep
//! (`HandSweep::around`) over the scene's object.
//!
//! ```text
//! cargo run --release -p syncscan-apps --example render_frames -- --out /tmp/frames [--scene object] [--frames 60] [--seconds 20] [--seed 1]
//! ```

use std::path::PathBuf;

use nalgebra::Vector3;
use rand::SeedableRng;
use syncscan_apps::surface::frames::{FrameEntry, FrameSet};
use syncscan_core::{CameraModel, RangeModel, Stamp};
use syncscan_scene::Scene;
use syncscan_sensors::sim::render::{render_pinhole, render_rgb};
use syncscan_sensors::sim::{HandSweep, Trajectory};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut out = None;
    let mut scene_name = "object".to_string();
    let mut frames = 60usize;
    let mut seconds = 20.0f64;
    let mut seed = 1u64;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut val = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--out" => out = Some(PathBuf::from(val()?)),
            "--scene" => scene_name = val()?,
            "--frames" => frames = val()?.parse()?,
            "--seconds" => seconds = val()?.parse()?,
            "--seed" => seed = val()?.parse()?,
            _ => return Err(format!("unknown argument {a}").into()),
        }
    }
    let out = out.ok_or("--out DIR is required")?;
    std::fs::create_dir_all(out.join("depth"))?;
    std::fs::create_dir_all(out.join("rgb"))?;
    let scene = Scene::builtin(&scene_name)?;
    let camera = CameraModel {
        width: 640,
        height: 480,
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
    };
    let model = RangeModel::Pinhole {
        fx: camera.fx,
        fy: camera.fy,
        cx: camera.cx,
        cy: camera.cy,
        z_depth: true,
    };
    let noise = syncscan_sensors::bridge::drivers::sim_tof::Params::default().noise;
    let center = Vector3::new(0.0, 0.0, syncscan_scene::TABLE_HEIGHT + 0.1);
    let sweep = HandSweep::around(center);
    let mut set = FrameSet {
        camera,
        depth_scale: 5000.0,
        depth_range: (0.1, 1.5),
        frames: Vec::new(),
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let mut depth = vec![0f32; 640 * 480];
    let mut rgb = vec![0u8; 640 * 480 * 3];
    for k in 0..frames {
        let t = Stamp::from_secs_f64(seconds * k as f64 / frames.max(1) as f64);
        let pose = sweep.pose_at(t);
        render_pinhole(&scene, &pose, &model, 480, 640, &noise, &mut rng, &mut depth);
        let png16: Vec<u8> = depth
            .iter()
            .flat_map(|&d| {
                let v = if d.is_finite() && d > 0.0 {
                    (d * 5000.0).round().min(65535.0) as u16
                } else {
                    0
                };
                v.to_be_bytes()
            })
            .collect();
        let name = format!("depth/{k:06}.png");
        write_png(
            &out.join(&name),
            &png16,
            png::ColorType::Grayscale,
            png::BitDepth::Sixteen,
        )?;
        render_rgb(&scene, &pose, &camera, 2.0, &mut rng, &mut rgb);
        write_png(
            &out.join(format!("rgb/{k:06}.png")),
            &rgb,
            png::ColorType::Rgb,
            png::BitDepth::Eight,
        )?;
        set.frames.push(FrameEntry {
            depth: name,
            world_t_camera: pose,
        });
    }
    set.write(out.join("frames.txt"))?;
    eprintln!("wrote {frames} frames of scene {scene_name:?} to {}", out.display());
    Ok(())
}

fn write_png(
    path: &std::path::Path,
    data: &[u8],
    color: png::ColorType,
    depth: png::BitDepth,
) -> Result<(), Box<dyn std::error::Error>> {
    let f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(f, 640, 480);
    enc.set_color(color);
    enc.set_depth(depth);
    enc.set_compression(png::Compression::Fast);
    enc.write_header()?.write_image_data(data)?;
    Ok(())
}
