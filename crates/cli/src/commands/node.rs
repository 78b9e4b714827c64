//! `syncscan node ...`: one component of a pipeline as its own process (what `syncscan run`
//! starts, one per component). Each attaches to the run's Multi-Buffers by topic name
//! (`<prefix>.<stream>`), stops cleanly on SIGTERM/SIGINT (drains, flushes its outputs, drops
//! its readers), and rewrites its statistics as JSON to `--stats` about once a second
//! (`--json`: the final document on stdout too). See `syncscan_pipeline::nodes`.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use syncscan_core::Clock;
use syncscan_pipeline::config::Pattern;
use syncscan_pipeline::nodes::{self, NodeCtx};

/// Arguments of `syncscan node`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Which node.
    #[command(subcommand)]
    pub node: NodeCommand,
}

/// The nodes.
#[derive(Debug, clap::Subcommand)]
pub enum NodeCommand {
    /// The protocol bridge: every driver sensor of a pipeline file, in real time on the run's
    /// clock, into its Multi-Buffer; reports rate, entries and stamp errors per stream.
    Bridge(BridgeArgs),
    /// Online surface reconstruction: range and pose streams fifo, the camera latest; mesh
    /// deltas (one `mesh_chunk` entry per changed chunk) on `<prefix>.mesh`, read fifo; a
    /// binary PLY of the whole mesh on exit.
    Surface(SurfaceArgs),
    /// Exploration: the newest range frame (latest) into an occupancy map, next-best-view
    /// planning.
    Explore(ExploreArgs),
    /// Table-top recognition on the newest range frames (latest).
    Recognize(RecognizeArgs),
    /// A viewer: the newest entry of each input (latest, or fifo/sync), a status line per
    /// second, latency per stream.
    View(ViewArgs),
}

/// Flags every node takes.
#[derive(Debug, clap::Args)]
pub struct Common {
    /// Topic prefix of the run (streams are `<prefix>.<stream>`).
    #[arg(long)]
    pub prefix: String,
    /// `CLOCK_MONOTONIC` nanoseconds of the run's global time 0 (given by `syncscan run`).
    /// Default: now (standalone; latencies then count from the node's start).
    #[arg(long, value_name = "NS", allow_hyphen_values = true)]
    pub epoch_ns: Option<i64>,
    /// Rewrite this JSON file with the node's statistics about once a second and at exit.
    #[arg(long, value_name = "FILE")]
    pub stats: Option<PathBuf>,
    /// Seconds to wait for the input buffers to appear.
    #[arg(long, value_name = "S", default_value_t = 20.0)]
    pub wait: f64,
    /// Print the final statistics as one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
    /// Owners to trust.
    #[command(flatten)]
    pub trust: super::readers::TrustFlags,
    /// Component name of this node in a run (set by `syncscan run`): its fifo inputs are then
    /// named readers `<component>/<stream>` that, restarted after a crash, continue after the
    /// last entry they delivered.
    #[arg(long, value_name = "NAME")]
    pub component: Option<String>,
}

/// Arguments of `syncscan node bridge`.
#[derive(Debug, clap::Args)]
pub struct BridgeArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// The pipeline file whose driver sensors to run.
    #[arg(long)]
    pub pipeline: PathBuf,
    /// Seconds of global time to run (default: the pipeline's).
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
}

/// Arguments of `syncscan node surface`.
#[derive(Debug, clap::Args)]
pub struct SurfaceArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// The app's name (its points buffer is `<prefix>.<name>.points`).
    #[arg(long, default_value = "surface")]
    pub name: String,
    /// A range stream, read with the fifo pattern (repeatable).
    #[arg(long, required = true)]
    pub range: Vec<String>,
    /// The pose stream, read with the fifo pattern.
    #[arg(long)]
    pub pose: String,
    /// The camera stream, read with the latest pattern (vertex colours).
    #[arg(long)]
    pub camera: Option<String>,
    /// Voxel edge, mm.
    #[arg(long, default_value_t = 4.0)]
    pub voxel_mm: f64,
    /// Measurements farther than this from their sensor are not integrated, m.
    #[arg(long, default_value_t = 3.0)]
    pub max_range_m: f64,
    /// Slot capacity of the mesh buffer, MiB (raised to the largest possible chunk, about
    /// 0.42 MiB, if smaller).
    #[arg(long, default_value_t = 1)]
    pub mesh_capacity_mib: usize,
    /// Write the final mesh here (binary PLY).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Least time between two mesh publications, ms.
    #[arg(long, default_value_t = 50)]
    pub publish_ms: u64,
    /// On stop, at most this many seconds are spent integrating what is still queued.
    #[arg(long, default_value_t = 5.0)]
    pub drain: f64,
    /// Checkpoint the model to this file every 10 s while it changes, and restore it from
    /// there at start (`syncscan run` passes it: a node restarted after a crash continues its
    /// model). Removed at a clean stop.
    #[arg(long, value_name = "FILE")]
    pub checkpoint: Option<PathBuf>,
}

/// Arguments of `syncscan node explore`.
#[derive(Debug, clap::Args)]
pub struct ExploreArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// The range stream (latest).
    #[arg(long)]
    pub range: String,
    /// The pose stream (latest).
    #[arg(long)]
    pub pose: String,
    /// Map resolution, mm (the work cell is 4 x 4 x 2 m).
    #[arg(long, default_value_t = 20.0)]
    pub resolution_mm: f64,
    /// Least time between two map updates, ms.
    #[arg(long, default_value_t = 500)]
    pub interval_ms: u64,
    /// At most this many points of a frame are inserted (evenly thinned above it; the default
    /// takes a whole 160 x 120 ToF frame, as `syncscan explore` does).
    #[arg(long, default_value_t = syncscan_pipeline::config::DEFAULT_EXPLORE_MAX_POINTS)]
    pub max_points: usize,
    /// Candidate views scored per plan.
    #[arg(long, default_value_t = 16)]
    pub candidates: usize,
    /// Command the robot through this goal stream (closed-loop exploration: the node sends
    /// each next-best view as a goal and reads the robot's answers on `<goal>.status`).
    #[arg(long, value_name = "STREAM")]
    pub goal: Option<String>,
}

/// Arguments of `syncscan node recognize`.
#[derive(Debug, clap::Args)]
pub struct RecognizeArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// The range stream (latest).
    #[arg(long)]
    pub range: String,
    /// The pose stream (latest).
    #[arg(long)]
    pub pose: String,
    /// Least time between two recognitions, ms.
    #[arg(long, default_value_t = 1000)]
    pub interval_ms: u64,
    /// Frames whose points one recognition uses.
    #[arg(long, default_value_t = 3)]
    pub frames: usize,
}

/// Arguments of `syncscan node view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// Shared flags.
    #[command(flatten)]
    pub common: Common,
    /// An input `STREAM[:latest|fifo|sync]` (repeatable; default pattern latest).
    #[arg(long = "input", required = true, value_parser = syncscan_pipeline::run::parse_input)]
    pub inputs: Vec<(String, Pattern)>,
    /// Also follow the mesh buffer `<prefix>.mesh`.
    #[arg(long)]
    pub mesh: bool,
    /// Time between two turns, ms.
    #[arg(long, default_value_t = 200)]
    pub interval_ms: u64,
    /// No status line.
    #[arg(long)]
    pub quiet: bool,
    /// Publish the augmented live image on `<prefix>.augmented`: this camera stream's images
    /// with the model (from `--mesh`) drawn in, at the camera's pose at each image's stamp.
    #[arg(long, value_name = "CAMERA", requires = "augment_pose")]
    pub augment: Option<String>,
    /// The pose stream the augmented camera is mounted on (read with the fifo pattern).
    #[arg(long, value_name = "POSE", requires = "augment")]
    pub augment_pose: Option<String>,
    /// Write the newest augmented frame here as PNG (every few seconds and at exit).
    #[arg(long, value_name = "FILE", requires = "augment")]
    pub augment_png: Option<PathBuf>,
}

impl SurfaceArgs {
    /// The node's arguments, checked.
    pub fn node_args(&self) -> anyhow::Result<nodes::surface::SurfaceArgs> {
        let a = self;
        // Checked as the f32 metres the node uses: a run passes those at full precision, which
        // may put 100 mm a hair above 100 in millimetres.
        let (voxel, max_range) = ((a.voxel_mm * 1e-3) as f32, a.max_range_m as f32);
        anyhow::ensure!(
            a.voxel_mm.is_finite() && (0.0005..=0.1).contains(&voxel),
            "--voxel-mm must lie in [0.5, 100]"
        );
        anyhow::ensure!(
            a.max_range_m.is_finite() && (0.2..=1000.0).contains(&max_range),
            "--max-range-m must lie in [0.2, 1000]"
        );
        anyhow::ensure!(
            a.drain.is_finite() && a.drain >= 0.0,
            "--drain must be a non-negative number of seconds"
        );
        anyhow::ensure!(
            (1..=1024).contains(&a.mesh_capacity_mib),
            "--mesh-capacity-mib must lie in [1, 1024]"
        );
        Ok(nodes::surface::SurfaceArgs {
            name: a.name.clone(),
            range: a.range.clone(),
            pose: a.pose.clone(),
            camera: a.camera.clone(),
            voxel,
            max_range,
            mesh_capacity: a.mesh_capacity_mib << 20,
            out: a.out.clone(),
            publish_interval: Duration::from_millis(a.publish_ms),
            drain: Duration::from_secs_f64(a.drain.clamp(0.0, 600.0)),
            checkpoint: a.checkpoint.clone(),
        })
    }
}

impl ExploreArgs {
    /// The node's arguments, checked.
    pub fn node_args(&self) -> anyhow::Result<nodes::explore::ExploreArgs> {
        let a = self;
        anyhow::ensure!(
            a.resolution_mm.is_finite() && (5.0..=500.0).contains(&a.resolution_mm),
            "--resolution-mm must lie in [5, 500]"
        );
        Ok(nodes::explore::ExploreArgs {
            range: a.range.clone(),
            pose: a.pose.clone(),
            resolution_mm: a.resolution_mm,
            interval: Duration::from_millis(a.interval_ms),
            max_points: a.max_points.max(1),
            candidates: a.candidates.max(1),
            goal: a.goal.clone(),
        })
    }
}

impl RecognizeArgs {
    /// The node's arguments.
    pub fn node_args(&self) -> nodes::recognize::RecognizeArgs {
        nodes::recognize::RecognizeArgs {
            range: self.range.clone(),
            pose: self.pose.clone(),
            interval: Duration::from_millis(self.interval_ms),
            frames: self.frames.max(1),
        }
    }
}

impl ViewArgs {
    /// The node's arguments.
    pub fn node_args(&self) -> nodes::view::ViewArgs {
        nodes::view::ViewArgs {
            inputs: self.inputs.clone(),
            mesh: self.mesh,
            interval: Duration::from_millis(self.interval_ms.max(1)),
            status: !self.quiet,
            augment: match (&self.augment, &self.augment_pose) {
                (Some(camera), Some(pose)) => Some(nodes::augment::AugmentArgs {
                    camera: camera.clone(),
                    pose: pose.clone(),
                    png: self.augment_png.clone(),
                }),
                _ => None,
            },
        }
    }
}

fn ctx(c: &Common) -> anyhow::Result<NodeCtx> {
    anyhow::ensure!(
        c.wait.is_finite() && c.wait >= 0.0,
        "--wait must be a non-negative number"
    );
    anyhow::ensure!(!c.prefix.is_empty(), "--prefix must not be empty");
    c.trust.apply()?;
    syncscan_shm::set_component_name(c.component.as_deref());
    let stop = nodes::stop_on_signals().context("install signal handlers")?;
    Ok(NodeCtx {
        prefix: c.prefix.clone(),
        clock: c.epoch_ns.map_or_else(Clock::starting_now, Clock::real_time),
        stop,
        stats: c.stats.clone(),
        wait: Duration::from_secs_f64(c.wait),
    })
}

fn print<T: serde::Serialize>(json: bool, doc: &T) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(doc)?);
    }
    Ok(())
}

/// Runs `syncscan node`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.node {
        NodeCommand::Bridge(a) => {
            let c = ctx(&a.common)?;
            let mut p = syncscan_pipeline::Pipeline::load(&a.pipeline)?;
            if let Some(s) = a.seconds {
                anyhow::ensure!(
                    s.is_finite() && s > 0.0 && s <= 86_400.0,
                    "--seconds must be a positive number of seconds (at most a day)"
                );
                p.seconds = s;
                p.warmup = p.warmup.min(s / 2.0);
            }
            let r = nodes::bridge::run(&p, &c).context("bridge")?;
            print(a.common.json, &r)
        }
        NodeCommand::Surface(a) => {
            let c = ctx(&a.common)?;
            let r = nodes::surface::run(&a.node_args()?, &c).context("surface")?;
            print(a.common.json, &r)
        }
        NodeCommand::Explore(a) => {
            let c = ctx(&a.common)?;
            let r = nodes::explore::run(&a.node_args()?, &c).context("explore")?;
            print(a.common.json, &r)
        }
        NodeCommand::Recognize(a) => {
            let c = ctx(&a.common)?;
            let r = nodes::recognize::run(&a.node_args(), &c).context("recognize")?;
            print(a.common.json, &r)
        }
        NodeCommand::View(a) => {
            let c = ctx(&a.common)?;
            let r = nodes::view::run(&a.node_args(), &c).context("view")?;
            print(a.common.json, &r)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use std::path::PathBuf;
    use syncscan_pipeline::config::Pattern;
    use syncscan_pipeline::nodes::invocation::NodeInvocation;

    impl NodeCommand {
        /// The application node these arguments start, as a run builds it
        /// ([`NodeInvocation::to_args`] gives them back); `None` for the bridge, which a run starts
        /// from the pipeline file. (The tests round-trip a run's invocations through it.)
        fn invocation(&self) -> anyhow::Result<Option<NodeInvocation>> {
            Ok(Some(match self {
                Self::Bridge(_) => return Ok(None),
                Self::Surface(a) => NodeInvocation::Surface(a.node_args()?),
                Self::Explore(a) => NodeInvocation::Explore(a.node_args()?),
                Self::Recognize(a) => NodeInvocation::Recognize(a.node_args()),
                Self::View(a) => NodeInvocation::View(a.node_args()),
            }))
        }
    }

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(subcommand)]
        node: NodeCommand,
    }

    /// What `syncscan run` passes a child, parsed by this command's clap parser.
    fn parse(inv: &NodeInvocation) -> NodeInvocation {
        let mut argv = vec!["node".to_string(), inv.name().into(), "--prefix".into(), "run-1".into()];
        argv.extend(inv.to_args());
        let cli = Cli::try_parse_from(&argv).unwrap_or_else(|e| panic!("{argv:?}: {e}"));
        cli.node.invocation().unwrap().unwrap()
    }

    fn surface(voxel_mm: f64, max_range_m: f64) -> nodes::surface::SurfaceArgs {
        nodes::surface::SurfaceArgs {
            name: "model".into(),
            range: vec!["lsp".into(), "stereo".into()],
            pose: "tracker".into(),
            camera: Some("rgb".into()),
            voxel: (voxel_mm * 1e-3) as f32,
            max_range: max_range_m as f32,
            mesh_capacity: 64 << 20,
            out: Some(PathBuf::from("/tmp/a run/model.ply")),
            publish_interval: Duration::from_millis(50),
            drain: Duration::from_millis(2500),
            checkpoint: Some(PathBuf::from("/tmp/a run/.model.ply.checkpoint")),
        }
    }

    #[test]
    fn every_node_invocation_round_trips_through_the_command_line() {
        let mut cases = Vec::new();
        // Every voxel a config can give (0.5 mm steps) and odd ranges: the f32 metres survive
        // the millimetre flag exactly.
        for k in 1..=200 {
            cases.push(NodeInvocation::Surface(surface(k as f64 * 0.5, 0.2 + k as f64 * 0.37)));
        }
        let mut bare = surface(4.0, 3.0);
        (bare.camera, bare.out, bare.checkpoint, bare.range) = (None, None, None, vec!["lidar".into()]);
        cases.push(NodeInvocation::Surface(bare));
        for (resolution_mm, goal) in [(20.0, Some("robot.goal".to_string())), (7.3, None), (499.9, None)] {
            cases.push(NodeInvocation::Explore(nodes::explore::ExploreArgs {
                range: "tof".into(),
                pose: "robot".into(),
                resolution_mm,
                interval: Duration::from_millis(500),
                max_points: 50_000,
                candidates: 16,
                goal,
            }));
        }
        cases.push(NodeInvocation::Recognize(nodes::recognize::RecognizeArgs {
            range: "stereo".into(),
            pose: "head".into(),
            interval: Duration::from_millis(1000),
            frames: 3,
        }));
        for (augment, status, mesh) in [(true, true, true), (false, false, false)] {
            cases.push(NodeInvocation::View(nodes::view::ViewArgs {
                inputs: vec![
                    ("lsp".into(), Pattern::Latest),
                    ("tracker".into(), Pattern::Fifo),
                    ("rgb".into(), Pattern::Sync),
                ],
                mesh,
                interval: Duration::from_millis(50),
                status,
                augment: augment.then(|| nodes::augment::AugmentArgs {
                    camera: "rgb".into(),
                    pose: "tracker".into(),
                    png: Some(PathBuf::from("/tmp/run/augmented.png")),
                }),
            }));
        }
        for inv in &cases {
            assert_eq!(&parse(inv), inv, "{:?}", inv.to_args());
        }
    }

    #[test]
    fn the_bridge_is_not_an_application_invocation() {
        let cli = Cli::try_parse_from(["node", "bridge", "--prefix", "p", "--pipeline", "x.toml"]).unwrap();
        assert!(cli.node.invocation().unwrap().is_none());
    }
}
