//! `syncscan explore`: work-cell exploration in simulation. A simulated range camera on a
//! robot arm publishes to Multi-Buffers; the explorer reads the newest frame with the latest
//! pattern, updates the occupancy map and plans the next best view. The same run repeats with
//! random views as the baseline.

use std::time::Duration;

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_apps::explore::{
    look_at, Exploration, ExploreConfig, GridSpec, LiveScanner, NbvPlanner, OccupancyMap, OccupancyParams, RangeCamera,
    Reach, RigConfig, SimRig, SimScanner, Strategy, ViewModel, ViewRecord,
};
use syncscan_core::Pose;
use syncscan_scene::Scene;

/// Arguments of `syncscan explore`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Views per strategy, the home view included.
    #[arg(long, default_value_t = 10)]
    pub views: usize,
    /// Candidate poses scored per view.
    #[arg(long, default_value_t = 100)]
    pub candidates: usize,
    /// Voxel edge in millimetres (the seed's work cell is 4000 x 4000 x 2000 mm at 20 mm).
    #[arg(long, default_value_t = 20.0)]
    pub resolution_mm: f64,
    /// The built-in scene to explore.
    #[arg(long, default_value = "workcell")]
    pub scene: String,
    /// Seed of the candidate sampler, the random baseline and the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Scan in process instead of through Multi-Buffers (no shared memory).
    #[arg(long)]
    pub in_process: bool,
    /// Print one JSON document instead of text.
    #[arg(long)]
    pub json: bool,
}

/// The `--json` document (a contract: keep the names).
#[derive(Debug, Serialize)]
struct Report {
    /// Explored fraction of the cell after each next-best view.
    explored: Vec<f64>,
    /// Explored fraction after each random view.
    random_explored: Vec<f64>,
    /// Points inserted per second of map update, over both runs.
    insert_points_per_s: f64,
    scene: String,
    resolution_mm: f64,
    voxels: usize,
    candidates: usize,
    transport: &'static str,
    /// Range frames read but skipped because they predate the robot's arrival.
    skipped_frames: u64,
}

fn exploration(args: &Args, home: Pose) -> anyhow::Result<Exploration> {
    let res = args.resolution_mm / 1000.0;
    let spec = GridSpec::covering([-2.0, -2.0, 0.0], [2.0, 2.0, 2.0], res).context("work-cell grid")?;
    let map = OccupancyMap::new(spec, OccupancyParams::default())?;
    let cam = RangeCamera::tof();
    let view = ViewModel::from_range_model(&cam.model(), cam.nu, cam.nv, 4, cam.min_range, cam.max_range, 0.2)?;
    let config = ExploreConfig {
        candidates: args.candidates,
        look_height: 1.5,
        home,
        seed: args.seed,
    };
    Ok(Exploration::new(
        map,
        NbvPlanner::new(view),
        Reach::workcell_arm(),
        config,
    )?)
}

/// Runs `syncscan explore`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.views == 0 {
        bail!("--views must be at least 1");
    }
    if args.candidates == 0 {
        bail!("--candidates must be at least 1");
    }
    if !(args.resolution_mm >= 5.0 && args.resolution_mm <= 500.0) {
        bail!("--resolution-mm must lie in [5, 500]");
    }
    let scene = Scene::builtin(&args.scene)?;
    let home = look_at([0.0, -0.6, 1.5], [0.0, 0.6, 0.6]).expect("distinct points");
    let camera = RangeCamera::tof();
    let mut records: Vec<Vec<ViewRecord>> = Vec::new();
    let (mut points, mut seconds) = (0usize, 0.0f64);
    let mut skipped = 0;
    if args.in_process {
        for strategy in [Strategy::NextBestView, Strategy::Random] {
            let mut run = exploration(&args, home)?;
            let mut scanner = SimScanner::new(scene.clone(), camera.clone(), args.seed)?;
            records.push(run.run(args.views, strategy, &mut scanner)?.to_vec());
            let (p, s) = run.insert_totals();
            points += p;
            seconds += s;
        }
    } else {
        let topic = |what: &str| format!("explore-{}-{what}", std::process::id());
        let local_t_sensor = Pose::identity();
        let rig = SimRig::start(
            scene,
            camera.clone(),
            RigConfig {
                local_t_sensor,
                home,
                range_topic: topic("range"),
                pose_topic: topic("pose"),
                cycle: Duration::from_millis(33),
                seed: args.seed,
            },
        )?;
        let mut scanner = LiveScanner::open(
            rig.robot(),
            &topic("range"),
            &topic("pose"),
            camera.model(),
            local_t_sensor,
            Duration::from_secs(30),
        )?;
        for strategy in [Strategy::NextBestView, Strategy::Random] {
            let mut run = exploration(&args, home)?;
            let result = run.run(args.views, strategy, &mut scanner);
            if let Err(e) = result {
                let devices = rig.errors();
                return Err(anyhow::Error::new(e)).with_context(|| format!("simulated devices: {devices:?}"));
            }
            records.push(run.views().to_vec());
            let (p, s) = run.insert_totals();
            points += p;
            seconds += s;
        }
        skipped = scanner.skipped();
        // Readers first: the writers then unlink their segments, having no live reader.
        drop(scanner);
        drop(rig);
    }
    let map = exploration(&args, home)?;
    let report = Report {
        explored: records[0].iter().map(|r| r.explored).collect(),
        random_explored: records[1].iter().map(|r| r.explored).collect(),
        insert_points_per_s: if seconds > 0.0 { points as f64 / seconds } else { 0.0 },
        scene: args.scene.clone(),
        resolution_mm: args.resolution_mm,
        voxels: map.map().spec().voxel_count(),
        candidates: args.candidates,
        transport: if args.in_process { "in-process" } else { "shm-latest" },
        skipped_frames: skipped,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "exploring `{}`: {} voxels at {} mm, {} candidates per view, {}",
            report.scene, report.voxels, report.resolution_mm, report.candidates, report.transport
        );
        println!("view  next-best-view  random");
        for k in 0..report.explored.len().max(report.random_explored.len()) {
            let f = |v: Option<&f64>| {
                v.map(|x| format!("{:>6.2} %", 100.0 * x))
                    .unwrap_or_else(|| "     -".into())
            };
            println!(
                "{:>4}  {:>14}  {:>6}",
                k + 1,
                f(report.explored.get(k)),
                f(report.random_explored.get(k))
            );
        }
        println!("map update: {:.0} points/s", report.insert_points_per_s);
    }
    Ok(())
}
