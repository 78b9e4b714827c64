//! Renders a depth image of a built-in scene from a pinhole camera, writes it as a PGM and
//! prints the hit count and the cast rate.
//!
//! `cargo run --release -p syncscan-scene --example cast -- [SCENE] [OUT.pgm]`

use std::time::Instant;

use syncscan_scene::{Ray, Scene, Vec3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "tabletop".into());
    let out = args.next().unwrap_or_else(|| "depth.pgm".into());
    let scene = Scene::builtin(&name)?;
    for g in scene.ground_truth() {
        println!(
            "{:<10} {:<8} parts {:?} bounds {:?} .. {:?}",
            g.instance,
            g.class,
            g.parts,
            g.bounds.min.as_slice(),
            g.bounds.max.as_slice()
        );
    }
    let (w, h, f) = (640usize, 480usize, 520.0f32);
    let eye = Vec3::new(0.0, -0.8, 1.3);
    let fwd = (Vec3::new(0.0, 0.0, 0.8) - eye).normalize();
    let right = fwd.cross(&Vec3::z()).normalize();
    let up = right.cross(&fwd);
    let start = Instant::now();
    let mut depth = vec![0f32; w * h];
    for i in 0..h {
        for j in 0..w {
            let x = (j as f32 - w as f32 / 2.0) / f;
            let y = (i as f32 - h as f32 / 2.0) / f;
            let ray = Ray::new(eye, fwd + right * x - up * y);
            depth[i * w + j] = scene.cast(&ray, 10.0).map_or(0.0, |hit| hit.t);
        }
    }
    let dt = start.elapsed().as_secs_f64();
    let hits = depth.iter().filter(|d| **d > 0.0).count();
    println!(
        "{name}: {hits} of {} rays hit, {:.1} M rays/s",
        w * h,
        (w * h) as f64 / dt / 1e6
    );
    let max = depth.iter().cloned().fold(0.0, f32::max).max(1e-6);
    let mut pgm = format!("P5\n{w} {h}\n255\n").into_bytes();
    pgm.extend(
        depth
            .iter()
            .map(|d| if *d > 0.0 { (255.0 * (1.0 - d / max)) as u8 } else { 0 }),
    );
    std::fs::write(&out, pgm)?;
    println!("wrote {out}");
    Ok(())
}
