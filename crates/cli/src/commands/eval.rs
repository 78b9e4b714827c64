//! `syncscan eval ...`: score a result against ground truth. One subcommand per kind of result;
//! `syncscan eval surface` scores a reconstructed mesh against a built-in scene
//! (`syncscan_apps::surface::eval`).

use std::path::PathBuf;

use anyhow::{bail, Context};
use syncscan_apps::surface::eval::{evaluate, Coverage, EvalOptions, SceneTruth, View};
use syncscan_apps::surface::frames::FrameSet;
use syncscan_apps::surface::ply;
use syncscan_scene::Scene;

/// Arguments of `syncscan eval`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// What to evaluate.
    #[command(subcommand)]
    pub what: EvalCommand,
}

/// The evaluations.
#[derive(Debug, clap::Subcommand)]
pub enum EvalCommand {
    /// Accuracy (mean and p95 distance from the mesh to the true surface) and completeness
    /// (share of the true surface within 2 voxel sizes of the mesh) of a reconstructed mesh.
    Surface(SurfaceArgs),
}

/// Arguments of `syncscan eval surface`.
#[derive(Debug, clap::Args)]
pub struct SurfaceArgs {
    /// The mesh to score (PLY, ASCII or binary).
    #[arg(long)]
    pub mesh: PathBuf,
    /// The built-in scene it was reconstructed from (object, tabletop, workcell).
    #[arg(long)]
    pub scene: String,
    /// Voxel size of the reconstruction, metres (sets the completeness threshold). Default: the
    /// `comment syncscan voxel_size` line of the PLY.
    #[arg(long)]
    pub voxel: Option<f32>,
    /// Count only the true surface visible from the frames of this `frames.txt` index.
    #[arg(long, conflicts_with = "covered_by")]
    pub views: Option<PathBuf>,
    /// Count only the true surface within --covered-radius of the points of this PLY (for
    /// example the measured stripe points).
    #[arg(long)]
    pub covered_by: Option<PathBuf>,
    /// Radius for --covered-by, metres. Default: 2 voxel sizes.
    #[arg(long)]
    pub covered_radius: Option<f32>,
    /// Count only samples inside this box: xmin,ymin,zmin,xmax,ymax,zmax (metres).
    #[arg(long, value_delimiter = ',', num_args = 6)]
    pub crop: Option<Vec<f32>>,
    /// Samples drawn on the mesh for accuracy.
    #[arg(long, default_value_t = 200_000)]
    pub mesh_samples: usize,
    /// Samples drawn on the true surface before the coverage filter.
    #[arg(long, default_value_t = 1_000_000)]
    pub truth_draws: usize,
    /// Print one JSON document instead of text.
    #[arg(long)]
    pub json: bool,
}

/// Runs `syncscan eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.what {
        EvalCommand::Surface(a) => run_surface(a),
    }
}

fn run_surface(a: SurfaceArgs) -> anyhow::Result<()> {
    let scene = Scene::builtin(&a.scene).with_context(|| format!("scene {:?}", a.scene))?;
    let data = ply::read(&a.mesh).with_context(|| format!("reading mesh {}", a.mesh.display()))?;
    let voxel = match a.voxel.or(data.voxel_size()) {
        Some(v) if v.is_finite() && v > 0.0 => v,
        Some(v) => bail!("--voxel must be positive, got {v}"),
        None => bail!(
            "{} does not say its voxel size (no 'comment syncscan voxel_size'); pass --voxel",
            a.mesh.display()
        ),
    };
    let mut opts = EvalOptions::new(voxel);
    opts.mesh_samples = a.mesh_samples;
    opts.truth_draws = a.truth_draws;
    let coverage_name;
    if let Some(views) = &a.views {
        let set = FrameSet::read(views).with_context(|| format!("reading views {}", views.display()))?;
        let (lo, hi) = (set.depth_range.0 as f32, set.depth_range.1 as f32);
        opts.coverage = Coverage::Views(
            set.frames
                .iter()
                .map(|f| View {
                    world_t_camera: f.world_t_camera,
                    camera: set.camera,
                    depth_range: (lo, hi),
                })
                .collect(),
        );
        coverage_name = "views";
    } else if let Some(points) = &a.covered_by {
        let pts = ply::read(points).with_context(|| format!("reading points {}", points.display()))?;
        opts.coverage = Coverage::Points {
            points: pts.mesh.positions,
            radius: a.covered_radius.unwrap_or(2.0 * voxel),
        };
        coverage_name = "points";
    } else {
        coverage_name = "all";
    }
    if let Some(c) = &a.crop {
        let (lo, hi) = ([c[0], c[1], c[2]], [c[3], c[4], c[5]]);
        if (0..3).any(|k| lo[k].partial_cmp(&hi[k]) != Some(std::cmp::Ordering::Less)) {
            bail!("--crop needs xmin,ymin,zmin,xmax,ymax,zmax with each min < max");
        }
        opts.crop = Some((lo, hi));
    }
    let r =
        evaluate(&data.mesh, &SceneTruth(&scene), &opts).with_context(|| format!("evaluating {}", a.mesh.display()))?;
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "mesh": a.mesh.display().to_string(),
                "scene": a.scene,
                "voxel_m": voxel,
                "coverage": coverage_name,
                "accuracy_mm": r.accuracy_mm,
                "accuracy_p95_mm": r.accuracy_p95_mm,
                "completeness": r.completeness,
                "threshold_mm": r.threshold_mm,
                "mesh_samples": r.mesh_samples,
                "truth_samples": r.truth_samples,
                "vertices": r.vertices,
                "triangles": r.triangles,
                "area_m2": r.area_m2,
            })
        );
    } else {
        println!("mesh          {}", a.mesh.display());
        println!("scene         {} (coverage: {coverage_name})", a.scene);
        println!(
            "accuracy      {:.3} mm mean, {:.3} mm p95",
            r.accuracy_mm, r.accuracy_p95_mm
        );
        println!(
            "completeness  {:.2} % within {:.1} mm ({} true samples)",
            100.0 * r.completeness,
            r.threshold_mm,
            r.truth_samples
        );
        println!(
            "mesh          {} vertices, {} triangles, {:.4} m²",
            r.vertices, r.triangles, r.area_m2
        );
    }
    Ok(())
}
