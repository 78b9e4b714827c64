//! `syncscan replay SOURCE ...`: replay a recorded data set through the fusion pipeline.
//!
//! `replay tum DIR` fuses a TUM RGB-D sequence (depth PNGs with interpolated motion-capture
//! ground truth) with `syncscan_fusion::tum::replay` and writes a voxel-downsampled binary PLY.
//! The `--json` document ([`TumJson`]) is a contract (issue #4): fields may be added, not renamed
//! or removed. Missing or unreadable depth images are named once each on stderr, counted under
//! `dropped`, and the rest is fused.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_fusion::tum::{self, Intrinsics, ReplayOptions};
use syncscan_fusion::Interpolation;

/// Arguments of `syncscan replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The kind of recording.
    #[command(subcommand)]
    pub source: Source,
}

/// What `syncscan replay` can replay.
#[derive(Debug, clap::Subcommand)]
pub enum Source {
    /// A TUM RGB-D sequence folder (`depth.txt`, `depth/*.png`, `groundtruth.txt`).
    Tum(TumArgs),
    /// An MCAP recording made by `syncscan record`, published back into Multi-Buffers with
    /// the original timing.
    Mcap(crate::commands::replay_mcap::McapArgs),
}

/// Arguments of `syncscan replay tum`.
#[derive(Debug, clap::Args)]
pub struct TumArgs {
    /// The sequence folder.
    pub dir: PathBuf,
    /// Write the fused, voxel-downsampled cloud to this binary PLY.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Use every K-th depth frame listed in `depth.txt`.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub every: u32,
    /// Use at most N depth frames (counted after `--every`).
    #[arg(long, value_name = "N")]
    pub max_frames: Option<usize>,
    /// Camera intrinsics: `fr1`, `fr2`, `fr3` or `fx,fy,cx,cy` (pixels). Default: from the
    /// sequence name (`freiburg1` / `fr1`, ...).
    #[arg(long, value_name = "fr1|fr2|fr3|fx,fy,cx,cy")]
    pub intrinsics: Option<String>,
    /// Voxel size of the output cloud, metres.
    #[arg(long, value_name = "M", default_value_t = 0.01)]
    pub voxel: f32,
    /// Largest ground-truth gap to interpolate across, milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 100.0)]
    pub max_gap_ms: f64,
    /// Interpolate the ground truth with cubic Hermite instead of linear + SLERP.
    #[arg(long)]
    pub cubic: bool,
    /// Print one JSON document on stdout.
    #[arg(long)]
    pub json: bool,
}

/// `nearest` in [`TumJson`]: what TUM's `associate.py` (nearest stamp, 20 ms) would fuse.
#[derive(Debug, Serialize)]
pub struct NearestJson {
    /// Readable frames matched to a ground-truth pose.
    pub fused: usize,
    /// Mean translation between the nearest and the interpolated pose, mm.
    pub mean_pose_diff_mm: Option<f64>,
    /// Mean rotation between them, degrees.
    pub mean_rot_diff_deg: Option<f64>,
}

/// The `--json` document of `syncscan replay tum`.
#[derive(Debug, Serialize)]
pub struct TumJson {
    /// The sequence folder's name.
    pub sequence: String,
    /// Intrinsics used, `[fx, fy, cx, cy]`.
    pub intrinsics: [f64; 4],
    /// Depth frames considered.
    pub frames: usize,
    /// Frames fused.
    pub fused: usize,
    /// Frames not fused, by reason.
    pub dropped: BTreeMap<String, u64>,
    /// Points in the voxel-downsampled cloud.
    pub points_out: usize,
    /// Largest gap between the ground-truth samples bracketing a fused frame, ms.
    pub max_bracket_gap_ms: f64,
    /// Median distance from each fused frame's points to the other fused frames' points, mm.
    pub consistency_mm: Option<f64>,
    /// The same against frames at least 10 frames away only, mm (exposes errors that grow with
    /// the motion, which neighbouring frames hide).
    pub consistency_far_mm: Option<f64>,
    /// TUM's nearest-stamp association for comparison.
    pub nearest: NearestJson,
    /// The PLY written, if any.
    pub out: Option<PathBuf>,
}

/// Runs `syncscan replay`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.source {
        Source::Tum(a) => run_tum(a),
        Source::Mcap(a) => crate::commands::replay_mcap::run(a),
    }
}

fn run_tum(args: TumArgs) -> anyhow::Result<()> {
    let intrinsics = match &args.intrinsics {
        None => None,
        Some(s) => match Intrinsics::parse(s) {
            Some(i) => Some(i),
            None => bail!("--intrinsics `{s}`: expected fr1, fr2, fr3 or fx,fy,cx,cy"),
        },
    };
    if !(args.voxel.is_finite() && args.voxel > 0.0) {
        bail!("--voxel must be a positive number of metres");
    }
    if !(args.max_gap_ms.is_finite() && args.max_gap_ms > 0.0) {
        bail!("--max-gap-ms must be positive");
    }
    let options = ReplayOptions {
        every: args.every as usize,
        max_frames: args.max_frames,
        intrinsics,
        voxel: args.voxel,
        max_gap_ns: (args.max_gap_ms * 1e6).round() as i64,
        interpolation: if args.cubic {
            Interpolation::CubicHermite
        } else {
            Interpolation::Linear
        },
        keep_cloud: args.out.is_some(),
        ..ReplayOptions::default()
    };
    let report = tum::replay(&args.dir, &options).with_context(|| format!("replaying {}", args.dir.display()))?;
    for (file, line, why) in &report.skipped {
        eprintln!("warning: depth image {file} (depth.txt line {line}) {why}; skipped");
    }
    if let Some(path) = &args.out {
        let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        syncscan_fusion::ply::write_points(BufWriter::new(f), &report.cloud)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    let i = report.intrinsics;
    let json = TumJson {
        sequence: report.sequence.clone(),
        intrinsics: [i.fx, i.fy, i.cx, i.cy],
        frames: report.frames,
        fused: report.fused,
        dropped: report.dropped.clone(),
        points_out: report.points_out,
        max_bracket_gap_ms: report.max_bracket_gap_ms,
        consistency_mm: report.consistency_mm,
        consistency_far_mm: report.consistency_far_mm,
        nearest: NearestJson {
            fused: report.nearest.fused,
            mean_pose_diff_mm: report.nearest.mean_pose_diff_mm,
            mean_rot_diff_deg: report.nearest.mean_rot_diff_deg,
        },
        out: args.out.clone(),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        println!(
            "{}: {} of {} depth frames fused, dropped {:?}; {} points out{}",
            json.sequence,
            json.fused,
            json.frames,
            json.dropped,
            json.points_out,
            json.out
                .as_ref()
                .map(|p| format!(" ({})", p.display()))
                .unwrap_or_default()
        );
        if let Some(c) = json.consistency_mm {
            println!("consistency (median distance to the other frames): {c:.2} mm");
        }
        if let Some(c) = json.consistency_far_mm {
            println!("consistency against frames at least 10 apart: {c:.2} mm");
        }
        println!(
            "max bracketing ground-truth gap {:.1} ms; nearest-stamp association would fuse {} frames, its poses {:.2} mm from the interpolated ones",
            json.max_bracket_gap_ms,
            json.nearest.fused,
            json.nearest.mean_pose_diff_mm.unwrap_or(f64::NAN)
        );
    }
    Ok(())
}
