//! Runs the simulated 3D-Modeller (every simulated driver) through the protocol bridge for a
//! few seconds of virtual time into process memory, prints each stream's statistics, and
//! decodes the last stripe profile into world points.
//!
//! `cargo run --release -p syncscan-sensors --example sim_modeller -- [SECONDS [WARMUP_SECONDS]] [--real-time]`

use std::sync::Arc;

use syncscan_core::range::map_to_world_via;
use syncscan_core::wire::{decode, Message};
use syncscan_core::SensorModel;
use syncscan_sensors::bridge::{ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::sim::{Motion, Pace, SimWorld};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seconds: f64 = std::env::args()
        .nth(1)
        .filter(|a| a != "--real-time")
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(10.0);
    let warmup: f64 = std::env::args()
        .nth(2)
        .filter(|a| a != "--real-time")
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(2.0);
    let world = Arc::new(SimWorld::builtin("object", Motion::Sweep, 1)?);
    let bridge = ProtocolBridge::sim_modeller(&world)?;
    // `--real-time` anywhere on the line runs at the wall clock's pace instead.
    let real_time = std::env::args().any(|a| a == "--real-time");
    let cfg = RunConfig {
        pace: if real_time {
            Pace::real_time_now()
        } else {
            Pace::Virtual
        },
        duration_ns: (seconds * 1e9) as i64,
        warmup_ns: (warmup * 1e9) as i64,
        sink: SinkConfig::Memory { keep: 1 },
    };
    let reports = bridge.run(&cfg)?;
    println!(
        "{:<8} {:<6} {:<17} {:>8} {:>8} {:>7} {:>12} {:>6}",
        "stream", "kind", "sync", "nominal", "rate", "entries", "err_p99_ns", "cpu%"
    );
    for r in &reports {
        println!(
            "{:<8} {:<6} {:<17} {:>8.2} {:>8.2} {:>7} {:>12} {:>6.2}",
            r.stream,
            r.kind.name(),
            r.method.name(),
            r.nominal_hz,
            r.rate_hz,
            r.entries,
            r.stamp_err.p99_ns,
            r.cpu_percent
        );
    }
    // The last stripe profile, mapped to the world with the rig's true pose at its stamp.
    let lsp = reports.iter().find(|r| r.stream == "lsp").ok_or("no lsp stream")?;
    let (header, msg) = decode(lsp.kept[0].as_slice())?;
    let (Message::RangeImage(view), SensorModel::Range { model, .. }) = (msg, &lsp.info.model) else {
        return Err("lsp entry is not a range image".into());
    };
    let mut pts = vec![[0f32; 3]; view.data().len()];
    let pose = world.rig_pose(header.meta.stamp);
    let n = map_to_world_via(model, view, &pose, &lsp.info.local_t_sensor, &mut pts)?;
    let worst = pts[..n]
        .iter()
        .map(|p| {
            world
                .scene
                .distance(&syncscan_scene::Vec3::new(p[0], p[1], p[2]))
                .map_or(f32::NAN, |d| d.distance)
        })
        .fold(0f32, f32::max);
    println!(
        "last lsp profile at {}: {n} points, farthest {:.2} mm from the true surface",
        header.meta.stamp,
        worst * 1e3
    );
    Ok(())
}
