//! TUM RGB-D benchmark sequences: the index and ground-truth text files, the 16-bit depth
//! PNGs, and [`replay`], which fuses every depth frame of a sequence with its interpolated
//! ground-truth pose through a [`Fuser`] exactly as a live pipeline would.
//!
//! Formats (<https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats>):
//! - `depth.txt`: `#` comment lines, then `timestamp filename` (seconds, path relative to the
//!   sequence folder).
//! - `groundtruth.txt`: `timestamp tx ty tz qx qy qz qw`, the pose of the camera's optical
//!   centre in the motion-capture world (`world_T_camera`), about 100 Hz.
//! - depth PNGs: 640 x 480, 16-bit grey, 5000 units per metre, 0 = no measurement; z-depth of
//!   the camera registered to the RGB image.
//!
//! Bad input is handled as the rest of syncscan does: a malformed line of a text file is a
//! [`TumError::Parse`] with file and line; a depth image that is missing or cannot be decoded is
//! counted and named in [`TumReport::skipped`], and the rest of the sequence is fused.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use syncscan_core::wire::Meta;
use syncscan_core::{Pose, PoseSample, RangeImage, RangeModel, Stamp, SyncKind};

use crate::cloud::{consistency, ConsistencyOptions, VoxelDownsampler};
use crate::fuser::{FusedFrame, Fuser, FuserConfig};
use crate::track::{Interpolation, TrackConfig};

/// Depth units per metre in TUM depth PNGs.
pub const DEPTH_SCALE: f32 = 5000.0;

/// Pinhole intrinsics of a TUM camera (pixels).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Intrinsics {
    /// Focal length along x.
    pub fx: f64,
    /// Focal length along y.
    pub fy: f64,
    /// Principal point x.
    pub cx: f64,
    /// Principal point y.
    pub cy: f64,
}

impl Intrinsics {
    /// The freiburg1 Kinect (calibrated values from the TUM site).
    pub const FR1: Intrinsics = Intrinsics {
        fx: 517.306408,
        fy: 516.469215,
        cx: 318.643040,
        cy: 255.313989,
    };
    /// The freiburg2 Kinect.
    pub const FR2: Intrinsics = Intrinsics {
        fx: 520.908620,
        fy: 521.007327,
        cx: 325.141442,
        cy: 249.701764,
    };
    /// The freiburg3 Asus Xtion (images already undistorted).
    pub const FR3: Intrinsics = Intrinsics {
        fx: 535.4,
        fy: 539.2,
        cx: 320.1,
        cy: 247.6,
    };

    /// `fr1`, `fr2`, `fr3`, or `fx,fy,cx,cy`.
    pub fn parse(s: &str) -> Option<Intrinsics> {
        match s {
            "fr1" => return Some(Intrinsics::FR1),
            "fr2" => return Some(Intrinsics::FR2),
            "fr3" => return Some(Intrinsics::FR3),
            _ => {}
        }
        let v: Vec<f64> = s
            .split(',')
            .map(|x| x.trim().parse::<f64>())
            .collect::<Result<_, _>>()
            .ok()?;
        match v.as_slice() {
            [fx, fy, cx, cy] if v.iter().all(|x| x.is_finite()) && *fx > 0.0 && *fy > 0.0 => Some(Intrinsics {
                fx: *fx,
                fy: *fy,
                cx: *cx,
                cy: *cy,
            }),
            _ => None,
        }
    }

    /// The camera of a sequence from its name (`rgbd_dataset_freiburg2_desk`, `fr3_office`).
    pub fn from_sequence_name(name: &str) -> Option<Intrinsics> {
        let n = name.to_ascii_lowercase();
        [("1", Intrinsics::FR1), ("2", Intrinsics::FR2), ("3", Intrinsics::FR3)]
            .into_iter()
            .find(|(k, _)| n.contains(&format!("freiburg{k}")) || n.contains(&format!("fr{k}")))
            .map(|(_, i)| i)
    }

    /// The z-depth pinhole model of these intrinsics.
    pub fn model(&self) -> RangeModel {
        RangeModel::Pinhole {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            z_depth: true,
        }
    }
}

/// Why a TUM sequence cannot be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TumError {
    /// A file cannot be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A line of a text file is malformed.
    #[error("{}:{line}: {detail}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        detail: String,
    },
    /// The replay options give an unusable fuser configuration.
    #[error("replay options: {0}")]
    Config(#[from] crate::error::ConfigError),
    /// No intrinsics were given and the sequence name does not say which camera it is.
    #[error("cannot tell the camera of `{sequence}` (no fr1/fr2/fr3 in its name); give the intrinsics")]
    UnknownCamera {
        /// The sequence folder name.
        sequence: String,
    },
}

/// Why one depth image cannot be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum DepthError {
    /// The file does not exist.
    #[error("not found")]
    Missing,
    /// The file cannot be read.
    #[error("cannot be read: {0}")]
    Io(std::io::Error),
    /// The PNG cannot be decoded.
    #[error("cannot be decoded: {0}")]
    Decode(#[from] png::DecodingError),
    /// The PNG is not a 16-bit grey image.
    #[error("is {bit_depth}-bit {color}, expected 16-bit grey")]
    Format {
        /// Bits per sample found.
        bit_depth: u8,
        /// Colour type found.
        color: &'static str,
    },
}

impl DepthError {
    /// The snake-case reason used in drop counts: `missing_image` or `unreadable_image`.
    pub fn reason(&self) -> &'static str {
        match self {
            DepthError::Missing => "missing_image",
            _ => "unreadable_image",
        }
    }
}

/// Parses a decimal seconds stamp such as `1305031102.160407` exactly (no float rounding).
pub fn parse_stamp(s: &str) -> Option<Stamp> {
    let (neg, s) = match s.strip_prefix('-') {
        Some(r) => (true, r),
        None => (false, s),
    };
    let (int, frac) = s.split_once('.').unwrap_or((s, ""));
    if int.is_empty() || !int.bytes().all(|b| b.is_ascii_digit()) || !frac.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let secs: i64 = int.parse().ok()?;
    let mut ns: i64 = 0;
    for (k, b) in frac.bytes().enumerate() {
        if k < 9 {
            ns = ns * 10 + (b - b'0') as i64;
        } else if k == 9 && b >= b'5' {
            ns += 1; // Round half up at the tenth digit.
        }
    }
    for _ in frac.len()..9 {
        ns *= 10;
    }
    let total = secs.checked_mul(1_000_000_000)?.checked_add(ns)?;
    Some(Stamp(if neg { -total } else { total }))
}

fn read_lines(path: &Path) -> Result<Vec<(usize, String)>, TumError> {
    let io = |source| TumError::Io {
        path: path.to_path_buf(),
        source,
    };
    let reader = BufReader::new(File::open(path).map_err(io)?);
    let mut out = Vec::new();
    for (k, line) in reader.lines().enumerate() {
        let line = line.map_err(io)?;
        let t = line.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        out.push((k + 1, t.to_string()));
    }
    Ok(out)
}

/// One entry of an image index (`depth.txt`, `rgb.txt`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct IndexEntry {
    /// The image's stamp.
    pub stamp: Stamp,
    /// The path as written, relative to the sequence folder.
    pub file: String,
    /// 1-based line in the index file.
    pub line: usize,
}

/// Reads an image index file (`timestamp filename` per line).
pub fn read_index(path: &Path) -> Result<Vec<IndexEntry>, TumError> {
    let mut out = Vec::new();
    for (line, text) in read_lines(path)? {
        let parse = |detail: String| TumError::Parse {
            path: path.to_path_buf(),
            line,
            detail,
        };
        let mut words = text.split_whitespace();
        let (Some(ts), Some(file), None) = (words.next(), words.next(), words.next()) else {
            return Err(parse(format!("expected `timestamp filename`, got `{text}`")));
        };
        let stamp = parse_stamp(ts).ok_or_else(|| parse(format!("`{ts}` is not a timestamp")))?;
        out.push(IndexEntry {
            stamp,
            file: file.to_string(),
            line,
        });
    }
    Ok(out)
}

/// Reads a TUM trajectory (`timestamp tx ty tz qx qy qz qw` per line) as samples of pose
/// sensor `sensor_id` with quality 1.
pub fn read_trajectory(path: &Path, sensor_id: u32) -> Result<Vec<PoseSample>, TumError> {
    let mut out = Vec::new();
    for (line, text) in read_lines(path)? {
        let parse = |detail: String| TumError::Parse {
            path: path.to_path_buf(),
            line,
            detail,
        };
        let words: Vec<&str> = text.split_whitespace().collect();
        if words.len() != 8 {
            return Err(parse(format!(
                "expected 8 fields `timestamp tx ty tz qx qy qz qw`, got {}",
                words.len()
            )));
        }
        let stamp = parse_stamp(words[0]).ok_or_else(|| parse(format!("`{}` is not a timestamp", words[0])))?;
        let mut v = [0.0f64; 7];
        for (slot, w) in v.iter_mut().zip(&words[1..]) {
            *slot = w.parse().map_err(|_| parse(format!("`{w}` is not a number")))?;
        }
        let pose = Pose::from_translation_quaternion([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]])
            .map_err(|e| parse(e.to_string()))?;
        out.push(PoseSample {
            sensor_id,
            stamp,
            quality: 1.0,
            world_t_local: pose,
        });
    }
    Ok(out)
}

/// Reads a TUM depth PNG into metres (`value / 5000`; 0 becomes NaN, "no measurement").
pub fn read_depth_png(path: &Path) -> Result<RangeImage, DepthError> {
    let file = File::open(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => DepthError::Missing,
        _ => DepthError::Io(e),
    })?;
    let mut decoder = png::Decoder::new(BufReader::new(file));
    decoder.set_transformations(png::Transformations::IDENTITY);
    let mut reader = decoder.read_info()?;
    let (color, depth) = reader.output_color_type();
    if color != png::ColorType::Grayscale || depth != png::BitDepth::Sixteen {
        return Err(DepthError::Format {
            bit_depth: depth as u8,
            color: match color {
                png::ColorType::Grayscale => "grey",
                png::ColorType::Rgb => "RGB",
                png::ColorType::Indexed => "indexed",
                png::ColorType::GrayscaleAlpha => "grey+alpha",
                png::ColorType::Rgba => "RGBA",
            },
        });
    }
    let size = reader.output_buffer_size().ok_or(DepthError::Format {
        bit_depth: 16,
        color: "oversized grey",
    })?;
    let mut buf = vec![0u8; size];
    let info = reader.next_frame(&mut buf)?;
    let (w, h) = (info.width, info.height);
    let data: Vec<f32> = buf[..info.buffer_size()]
        .chunks_exact(2)
        .map(|b| match u16::from_be_bytes([b[0], b[1]]) {
            0 => f32::NAN,
            v => v as f32 / DEPTH_SCALE,
        })
        .collect();
    RangeImage::from_vec(h, w, data).map_err(|_| DepthError::Format {
        bit_depth: 16,
        color: "grey of an unusable size",
    })
}

/// Options of [`replay`].
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayOptions {
    /// Use every `every`-th listed depth frame (1 = all).
    pub every: usize,
    /// Stop after this many frames (after `every`), if set.
    pub max_frames: Option<usize>,
    /// The camera; inferred from the sequence name when `None`.
    pub intrinsics: Option<Intrinsics>,
    /// Voxel size of the output cloud (metres).
    pub voxel: f32,
    /// Largest ground-truth gap interpolated across (ns). 100 ms fuses every frame that has
    /// ground truth within 50 ms on both sides.
    pub max_gap_ns: i64,
    /// Interpolation of the ground truth.
    pub interpolation: Interpolation,
    /// Keep the voxel-downsampled cloud in the report (for writing a PLY).
    pub keep_cloud: bool,
    /// Added to every depth stamp before fusion (ns): a calibrated offset between the depth
    /// stream and the ground truth, e.g. from [`estimate_time_offset`](crate::estimate_time_offset).
    pub time_offset_ns: i64,
    /// The camera in the ground truth's local frame (identity: TUM's ground truth is the
    /// camera's optical centre).
    pub local_t_sensor: Pose,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            every: 1,
            max_frames: None,
            intrinsics: None,
            voxel: 0.01,
            max_gap_ns: 100_000_000,
            interpolation: Interpolation::Linear,
            keep_cloud: true,
            time_offset_ns: 0,
            local_t_sensor: Pose::identity(),
        }
    }
}

/// What TUM's own nearest-stamp association (`associate.py`, 20 ms) would have fused.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NearestReport {
    /// Readable frames that `associate.py` matches to a ground-truth pose.
    pub fused: usize,
    /// Mean translation between the matched (nearest) pose and the interpolated pose, mm, over
    /// the frames both fused.
    pub mean_pose_diff_mm: Option<f64>,
    /// Mean rotation between them, degrees.
    pub mean_rot_diff_deg: Option<f64>,
}

/// One fused frame of a replay, without its points.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayFrame {
    /// The depth frame's stamp.
    pub stamp: Stamp,
    /// Its file, relative to the sequence folder.
    pub file: String,
    /// `world_T_camera` at the stamp.
    pub world_t_sensor: Pose,
    /// Gap between the bracketing ground-truth samples (ns).
    pub gap_ns: i64,
    /// World points of the frame.
    pub points: usize,
}

/// The result of [`replay`].
#[derive(Clone, Debug, PartialEq)]
pub struct TumReport {
    /// The sequence folder's name.
    pub sequence: String,
    /// The intrinsics used.
    pub intrinsics: Intrinsics,
    /// Depth frames considered (after `every` and `max_frames`).
    pub frames: usize,
    /// Frames fused.
    pub fused: usize,
    /// Frames not fused, by reason (`missing_image`, `unreadable_image`, and the fuser's
    /// [`DropReason`](crate::DropReason) names).
    pub dropped: BTreeMap<String, u64>,
    /// Images that could not be used: file, line in `depth.txt`, and why.
    pub skipped: Vec<(String, usize, String)>,
    /// The fused frames, in stamp order.
    pub fused_frames: Vec<ReplayFrame>,
    /// Points in the voxel-downsampled cloud.
    pub points_out: usize,
    /// The voxel-downsampled cloud, if kept.
    pub cloud: Vec<[f32; 3]>,
    /// Largest gap between bracketing ground-truth samples of a fused frame (ms).
    pub max_bracket_gap_ms: f64,
    /// Median distance from each fused frame's points to the other fused frames' points (mm).
    pub consistency_mm: Option<f64>,
    /// The same, against fused frames at least [`FAR_APART`] frames away only (mm): neighbouring
    /// frames hide errors that grow with the camera's motion (intrinsics, calibration, offset).
    pub consistency_far_mm: Option<f64>,
    /// TUM's nearest-stamp association, for comparison.
    pub nearest: NearestReport,
}

/// How many frames apart [`TumReport::consistency_far_mm`] compares (10 frames, 1/3 s at 30 Hz).
pub const FAR_APART: u32 = 10;

const DEPTH_SENSOR: u32 = 1;
const GT_SENSOR: u32 = 2;

/// Fuses a TUM sequence: ground truth and depth frames are pushed into a [`Fuser`] in stamp
/// order (so a depth frame arrives before the ground-truth sample after it and waits for it, as
/// in a live system), every fused frame goes into a voxel grid, and the report carries the
/// counts, the consistency figure and the comparison with nearest-stamp association.
pub fn replay(dir: &Path, options: &ReplayOptions) -> Result<TumReport, TumError> {
    let sequence = dir
        .canonicalize()
        .ok()
        .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| dir.display().to_string());
    let intrinsics = match options.intrinsics {
        Some(i) => i,
        None => Intrinsics::from_sequence_name(&sequence).ok_or_else(|| TumError::UnknownCamera {
            sequence: sequence.clone(),
        })?,
    };
    let index = read_index(&dir.join("depth.txt"))?;
    let truth = read_trajectory(&dir.join("groundtruth.txt"), GT_SENSOR)?;
    let mut entries: Vec<IndexEntry> = index.into_iter().step_by(options.every.max(1)).collect();
    if let Some(n) = options.max_frames {
        entries.truncate(n);
    }
    for e in &mut entries {
        e.stamp = e.stamp + options.time_offset_ns;
    }
    let mut config = FuserConfig::new(DEPTH_SENSOR, intrinsics.model(), GT_SENSOR, options.local_t_sensor);
    config.pose_sources[0].track = TrackConfig {
        max_gap_ns: options.max_gap_ns,
        interpolation: options.interpolation,
        // The whole replay window; a live system bounds this by its own latency.
        max_age_ns: 60_000_000_000,
        max_samples: 1 << 16,
        ..TrackConfig::default()
    };
    config.max_delay_ns = options.max_gap_ns.max(1);
    config.max_pending = 256;
    // Ground-truth gaps of up to max_gap still count as live, so frames wait across them.
    config.silence_ns = options.max_gap_ns.max(1);
    let mut fuser = Fuser::new(config)?;

    // Merge the two streams in stamp order (ground truth first at equal stamps).
    let mut order: Vec<(Stamp, bool, usize)> = truth.iter().enumerate().map(|(k, s)| (s.stamp, false, k)).collect();
    order.extend(entries.iter().enumerate().map(|(k, e)| (e.stamp, true, k)));
    order.sort_by_key(|&(s, is_depth, k)| (s, is_depth, k));

    let mut report = TumReport {
        sequence,
        intrinsics,
        frames: entries.len(),
        fused: 0,
        dropped: BTreeMap::new(),
        skipped: Vec::new(),
        fused_frames: Vec::new(),
        points_out: 0,
        cloud: Vec::new(),
        max_bracket_gap_ms: 0.0,
        consistency_mm: None,
        consistency_far_mm: None,
        nearest: NearestReport::default(),
    };
    let by_stamp: HashMap<Stamp, usize> = entries.iter().enumerate().map(|(k, e)| (e.stamp, k)).collect();
    let mut readable = vec![false; entries.len()];
    let mut voxels = VoxelDownsampler::new(options.voxel);
    let mut samples_for_consistency: Vec<(Stamp, Vec<[f32; 3]>)> = Vec::new();
    let mut take = |frame: FusedFrame, report: &mut TumReport| {
        voxels.add(&frame.points.points);
        samples_for_consistency.push((frame.stamp, frame.points.points.iter().step_by(2).copied().collect()));
        let file = by_stamp
            .get(&frame.stamp)
            .map(|&k| entries[k].file.clone())
            .unwrap_or_default();
        report.fused_frames.push(ReplayFrame {
            stamp: frame.stamp,
            file,
            world_t_sensor: frame.world_t_sensor,
            gap_ns: frame.lookup.gap_ns(),
            points: frame.points.points.len(),
        });
    };
    for (seq, &(_, is_depth, k)) in order.iter().enumerate() {
        if is_depth {
            let e = &entries[k];
            match read_depth_png(&dir.join(&e.file)) {
                Ok(image) => {
                    readable[k] = true;
                    let meta = Meta {
                        sensor_id: DEPTH_SENSOR,
                        sequence: seq as u64,
                        stamp: e.stamp,
                        sync: SyncKind::Unsynced,
                    };
                    fuser.push_range(&meta, image.view());
                }
                Err(err) => {
                    *report.dropped.entry(err.reason().to_string()).or_default() += 1;
                    report.skipped.push((e.file.clone(), e.line, err.to_string()));
                }
            }
        } else {
            fuser.push_pose(truth[k]);
        }
        while let Some(frame) = fuser.poll() {
            take(frame, &mut report);
        }
    }
    fuser.finish();
    while let Some(frame) = fuser.poll() {
        take(frame, &mut report);
    }
    for (reason, n) in fuser.stats().drops() {
        *report.dropped.entry(reason.name().to_string()).or_default() += n;
    }
    report.fused_frames.sort_by_key(|f| f.stamp);
    report.fused = report.fused_frames.len();
    report.max_bracket_gap_ms = report
        .fused_frames
        .iter()
        .map(|f| f.gap_ns as f64 * 1e-6)
        .fold(0.0, f64::max);
    // In stamp order, so that frame numbers mean time for `consistency_far_mm`.
    samples_for_consistency.sort_by_key(|(s, _)| *s);
    let refs: Vec<&[[f32; 3]]> = samples_for_consistency.iter().map(|(_, v)| v.as_slice()).collect();
    report.consistency_mm = consistency(&refs, &ConsistencyOptions::default()).map(|m| m * 1e3);
    let far = ConsistencyOptions {
        min_apart: FAR_APART,
        ..ConsistencyOptions::default()
    };
    report.consistency_far_mm = consistency(&refs, &far).map(|m| m * 1e3);
    report.points_out = voxels.len();
    if options.keep_cloud {
        report.cloud = voxels.centroids();
    }

    // associate.py: every (depth, truth) pair closer than 20 ms, greedily by difference, each
    // stamp used once.
    let truth_stamps: Vec<Stamp> = truth.iter().map(|s| s.stamp).collect();
    let matches = associate(
        &entries
            .iter()
            .zip(&readable)
            .filter(|(_, r)| **r)
            .map(|(e, _)| e.stamp)
            .collect::<Vec<_>>(),
        &truth_stamps,
        20_000_000,
    );
    report.nearest.fused = matches.len();
    let (mut sum_t, mut sum_r, mut n) = (0.0, 0.0, 0usize);
    for (depth_stamp, gt_index) in matches {
        if let Some(f) = report.fused_frames.iter().find(|f| f.stamp == depth_stamp) {
            let (dt, dr) = truth[gt_index].world_t_local.distance(&f.world_t_sensor);
            sum_t += dt;
            sum_r += dr;
            n += 1;
        }
    }
    if n > 0 {
        report.nearest.mean_pose_diff_mm = Some(sum_t / n as f64 * 1e3);
        report.nearest.mean_rot_diff_deg = Some((sum_r / n as f64).to_degrees());
    }
    Ok(report)
}

/// TUM's `associate.py`: every pair of a first stamp and a second stamp closer than
/// `max_difference_ns`, taken greedily by increasing difference, each stamp at most once.
/// Returns `(first stamp, index into second)`, ordered by the first stamp.
pub fn associate(first: &[Stamp], second: &[Stamp], max_difference_ns: i64) -> Vec<(Stamp, usize)> {
    let mut candidates: Vec<(i64, usize, usize)> = Vec::new();
    for (a, &s) in first.iter().enumerate() {
        let lo = second.partition_point(|t| *t <= s - max_difference_ns);
        for (b, t) in second.iter().enumerate().skip(lo) {
            let d = (*t - s).abs();
            if *t >= s + max_difference_ns {
                break;
            }
            candidates.push((d, a, b));
        }
    }
    candidates.sort_unstable();
    let mut used_a = vec![false; first.len()];
    let mut used_b = vec![false; second.len()];
    let mut out = Vec::new();
    for (_, a, b) in candidates {
        if !used_a[a] && !used_b[b] {
            used_a[a] = true;
            used_b[b] = true;
            out.push((first[a], b));
        }
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stamps_parse_exactly() {
        let cases = [
            ("1305031102.160407", Some(1_305_031_102_160_407_000)),
            ("1305031098.6659", Some(1_305_031_098_665_900_000)),
            ("12", Some(12_000_000_000)),
            ("0.0000000015", Some(2)),
            ("-1.5", Some(-1_500_000_000)),
            ("1.2.3", None),
            ("", None),
            (".5", None),
            ("1e9", None),
            ("99999999999999999999", None),
        ];
        for (s, want) in cases {
            assert_eq!(parse_stamp(s).map(|s| s.0), want, "{s:?}");
        }
    }

    #[test]
    fn intrinsics_from_names_and_flags() {
        assert_eq!(
            Intrinsics::from_sequence_name("rgbd_dataset_freiburg1_xyz"),
            Some(Intrinsics::FR1)
        );
        assert_eq!(Intrinsics::from_sequence_name("fr3_office"), Some(Intrinsics::FR3));
        assert_eq!(Intrinsics::from_sequence_name("kitchen"), None);
        assert_eq!(Intrinsics::parse("fr2"), Some(Intrinsics::FR2));
        assert_eq!(
            Intrinsics::parse("525,525,319.5,239.5"),
            Some(Intrinsics {
                fx: 525.0,
                fy: 525.0,
                cx: 319.5,
                cy: 239.5
            })
        );
        for bad in ["fr4", "1,2,3", "0,1,2,3", "a,b,c,d", "1,2,3,nan"] {
            assert_eq!(Intrinsics::parse(bad), None, "{bad}");
        }
    }

    #[test]
    fn association_is_greedy_and_one_to_one() {
        let ms = |v: &[i64]| v.iter().map(|m| Stamp(m * 1_000_000)).collect::<Vec<_>>();
        // 13 takes 12 (1 ms) first; 10 cannot take 12 again and takes 25 (15 ms); 100 has no
        // partner within 20 ms.
        let got = associate(&ms(&[10, 13, 100]), &ms(&[12, 25, 50]), 20_000_000);
        assert_eq!(got, vec![(Stamp(10_000_000), 1), (Stamp(13_000_000), 0)]);
        assert!(associate(&ms(&[0]), &ms(&[20]), 20_000_000).is_empty());
    }
}
