//! `syncscan demo`: a simulated pipeline end to end, with no configuration.
//!
//! - `--scene object` (default): the simulated DLR 3D-Modeller, the built-in pipeline
//!   `examples/modeller.toml` (sync bridge; stripe profiler, stereo scanner, RGB camera and
//!   tracker through the protocol bridge; surface reconstruction (fifo), a viewer (latest) and
//!   exploration (latest) as separate processes; the recorder).
//! - `--scene workcell`: closed-loop exploration of the work cell, `examples/workcell.toml` (a
//!   ToF camera on a commanded robot; the explore node sends each next-best view as a goal and
//!   the robot moves there while the camera measures).
//!
//! Writes `DIR/recording.mcap`, `DIR/report.html` (and `DIR/model.ply` for the modeller) and
//! prints the per-stream summary.

use std::path::PathBuf;

use syncscan_pipeline::config::{builtin_path, builtin_text};
use syncscan_pipeline::Pipeline;

/// Arguments of `syncscan demo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Output directory.
    #[arg(long, default_value = "syncscan-demo")]
    pub out: PathBuf,
    /// Seconds to run.
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub seconds: f64,
    /// Which demo: `object` (the 3D-Modeller around an object) or `workcell` (closed-loop
    /// exploration by the robot).
    #[arg(long, default_value = "object", value_parser = ["object", "workcell"])]
    pub scene: String,
    /// Serve the Foxglove WebSocket live view (at 127.0.0.1:8765 or `--live=HOST:PORT`).
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, require_equals = true, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// Run every component as a thread of this process instead of a child process.
    #[arg(long)]
    pub in_process: bool,
    /// Print the summary as one JSON document on stdout (no progress bar).
    #[arg(long)]
    pub json: bool,
    /// Also publish the demo's streams and the mesh as ROS 2 topics over rmw_zenoh, connecting
    /// to this Zenoh endpoint (e.g. `tcp/localhost:7447`, the ROS 2 machine's router).
    #[arg(long, value_name = "ENDPOINT")]
    pub ros: Option<String>,
    /// Instance name: topics `<pipeline>-NAME.<stream>` instead of `<pipeline>.<stream>`, so
    /// that this run can run beside another run of the same pipeline on this machine (which is
    /// otherwise refused).
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
}

/// Runs `syncscan demo`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let name = if a.scene == "workcell" { "workcell" } else { "modeller" };
    let path = builtin_path(name);
    let mut p = Pipeline::parse(&path, builtin_text(&path))?;
    crate::commands::run::apply_overrides(&mut p, Some(a.seconds), a.live)?;
    if let Some(endpoint) = a.ros {
        // Every sensor stream and the surface's mesh, under their own names.
        let mut topics: Vec<(String, String)> = p.sensors.iter().map(|s| (s.name.clone(), String::new())).collect();
        topics.push(("mesh".into(), String::new()));
        p.ros.push(syncscan_pipeline::config::Ros {
            outbound: true,
            topics,
            kinds: Vec::new(),
            latest: Vec::new(),
            connect: vec![endpoint],
            domain: 0,
            node: "syncscan_demo".into(),
            max_points: 0,
        });
    }
    crate::commands::run::execute(&p, &a.out, a.in_process, a.json, a.instance.as_deref())
}
