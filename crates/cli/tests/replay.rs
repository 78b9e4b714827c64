//! End-to-end tests of `syncscan replay tum` on the real TUM fr1/xyz excerpt in
//! `$SYNCSCAN_TEST_DATA/tum/`: the `--json` contract of issue #4, the PLY it writes, and bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

/// The TUM RGB-D fr1/xyz sequence: `$SYNCSCAN_TEST_DATA/tum/...` (it came to the team by a GPL
/// repository, so it is not in this one). Each test first checks [`have_tum_dir`].
fn tum_dir() -> PathBuf {
    syncscan_testdata::locate(TUM).unwrap_or_else(|e| panic!("{e}"))
}

const TUM: &str = "tum/rgbd_dataset_freiburg1_xyz";

/// True if the sequence is there; otherwise announces the skip.
fn have_tum_dir() -> bool {
    syncscan_testdata::path(TUM).is_some()
}

fn scratch(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs syncscan; returns success, stdout parsed as JSON (or Null), and stderr.
fn run(args: &[&str]) -> (bool, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_syncscan"))
        .args(args)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.success(), json, stderr)
}

/// Runs `replay tum` with `args` and checks JSON pointers against expected values.
fn check(args: &[&str], expected: &[(&str, Value)]) -> (Value, String) {
    let (ok, json, stderr) = run(args);
    assert!(ok, "{args:?} failed: {stderr}");
    for (pointer, v) in expected {
        assert_eq!(json.pointer(pointer), Some(v), "{args:?}: {pointer} in {json:#}");
    }
    (json, stderr)
}

fn read_ply_points(path: &Path) -> Vec<[f32; 3]> {
    let bytes = std::fs::read(path).unwrap();
    let end = bytes
        .windows(11)
        .position(|w| w == b"end_header\n")
        .expect("PLY header")
        + 11;
    let header = std::str::from_utf8(&bytes[..end]).unwrap();
    assert!(header.starts_with("ply\nformat binary_little_endian 1.0\n"), "{header}");
    let n: usize = header
        .lines()
        .find_map(|l| l.strip_prefix("element vertex "))
        .unwrap()
        .parse()
        .unwrap();
    let body = &bytes[end..];
    assert_eq!(body.len(), n * 12, "body of {n} float xyz vertices");
    body.chunks_exact(12)
        .map(|c| {
            let f = |k: usize| f32::from_le_bytes([c[k], c[k + 1], c[k + 2], c[k + 3]]);
            [f(0), f(4), f(8)]
        })
        .collect()
}

#[test]
fn fuses_every_present_frame_and_counts_the_missing_ones() {
    if !have_tum_dir() {
        return;
    }
    let dir = scratch("replay_full");
    let ply = dir.join("fr1_xyz.ply");
    let (json, stderr) = check(
        &[
            "replay",
            "tum",
            tum_dir().to_str().unwrap(),
            "--out",
            ply.to_str().unwrap(),
            "--json",
        ],
        &[
            ("/frames", 37.into()),
            // Every present frame has ground truth within a few ms on both sides.
            ("/fused", 25.into()),
            ("/dropped/missing_image", 12.into()),
            ("/nearest/fused", 25.into()),
        ],
    );
    assert_eq!(json["dropped"].as_object().unwrap().len(), 1, "{json:#}");
    // Each missing image is named once.
    for k in ["1305031102.994164", "1305031103.362405"] {
        assert_eq!(stderr.matches(k).count(), 1, "{k} in {stderr}");
    }
    assert_eq!(
        stderr.lines().filter(|l| l.starts_with("warning:")).count(),
        12,
        "{stderr}"
    );
    // 100 Hz ground truth: brackets of about 10 ms.
    let gap = json["max_bracket_gap_ms"].as_f64().unwrap();
    assert!(gap > 5.0 && gap < 20.0, "{gap}");
    // The frames overlap: a few mm between them (a wrong convention gives centimetres).
    let c = json["consistency_mm"].as_f64().unwrap();
    assert!(c > 0.0 && c < 8.0, "consistency {c} mm");
    // Nearest-stamp poses are up to 5 ms off: millimetres from the interpolated ones at this speed.
    let d = json["nearest"]["mean_pose_diff_mm"].as_f64().unwrap();
    assert!(d > 0.0 && d < 5.0, "{d}");

    let pts = read_ply_points(&ply);
    assert_eq!(pts.len() as u64, json["points_out"].as_u64().unwrap());
    assert!(pts.len() > 50_000, "{}", pts.len());
    // The desk scene lies within a few metres of the mocap origin, camera at about (1.3, 0.6, 1.6).
    let mean: Vec<f64> = (0..3)
        .map(|c| pts.iter().map(|p| p[c] as f64).sum::<f64>() / pts.len() as f64)
        .collect();
    assert!(mean.iter().all(|m| m.abs() < 4.0), "{mean:?}");
}

#[test]
fn every_and_max_frames_select_frames() {
    if !have_tum_dir() {
        return;
    }
    let d = tum_dir();
    let (json, _) = check(
        &[
            "replay",
            "tum",
            d.to_str().unwrap(),
            "--every",
            "2",
            "--max-frames",
            "5",
            "--json",
            "--intrinsics",
            "fr1",
        ],
        &[("/frames", 5.into()), ("/fused", 5.into())],
    );
    assert!(json["dropped"].as_object().unwrap().is_empty());
    // Explicit intrinsics and linear vs cubic both work; a single frame has no consistency.
    let (json, _) = check(
        &[
            "replay",
            "tum",
            d.to_str().unwrap(),
            "--max-frames",
            "1",
            "--json",
            "--intrinsics",
            "525,525,319.5,239.5",
            "--cubic",
        ],
        &[
            ("/frames", 1.into()),
            ("/fused", 1.into()),
            ("/consistency_mm", Value::Null),
            ("/intrinsics/0", 525.0.into()),
        ],
    );
    assert!(json["points_out"].as_u64().unwrap() > 10_000);
}

#[test]
fn bad_input_is_reported_with_file_and_line() {
    if !have_tum_dir() {
        return;
    }
    let dir = scratch("replay_bad");
    let src = tum_dir();
    std::fs::create_dir_all(dir.join("depth")).unwrap();
    std::fs::copy(
        src.join("depth/1305031102.160407.png"),
        dir.join("depth/1305031102.160407.png"),
    )
    .unwrap();
    std::fs::copy(
        src.join("depth/1305031102.194330.png"),
        dir.join("depth/1305031102.194330.png"),
    )
    .unwrap();
    std::fs::write(dir.join("depth/1305031102.226738.png"), b"not a png").unwrap();
    std::fs::write(
        dir.join("depth.txt"),
        "# depth maps\n1305031102.160407 depth/1305031102.160407.png\n1305031102.194330 depth/1305031102.194330.png\n1305031102.226738 depth/1305031102.226738.png\n",
    )
    .unwrap();
    let gt = std::fs::read_to_string(src.join("groundtruth.txt")).unwrap();
    std::fs::write(dir.join("groundtruth.txt"), &gt).unwrap();
    // The folder name holds no camera: intrinsics must be given.
    let (ok, _, stderr) = run(&["replay", "tum", dir.to_str().unwrap(), "--json"]);
    assert!(!ok && stderr.contains("fr1/fr2/fr3"), "{stderr}");
    let (json, stderr) = check(
        &["replay", "tum", dir.to_str().unwrap(), "--json", "--intrinsics", "fr1"],
        &[
            ("/frames", 3.into()),
            ("/fused", 2.into()),
            ("/dropped/unreadable_image", 1.into()),
        ],
    );
    assert!(
        stderr.contains("1305031102.226738.png") && stderr.contains("line 4"),
        "{stderr}"
    );
    assert!(json["consistency_mm"].as_f64().is_some());

    // A malformed ground-truth line: an error naming the file and line.
    let mut lines: Vec<&str> = gt.lines().collect();
    lines[10] = "1305031098.7659 1.35 0.63 oops 0.61 0.59 -0.33 -0.39";
    std::fs::write(dir.join("groundtruth.txt"), lines.join("\n")).unwrap();
    let (ok, _, stderr) = run(&["replay", "tum", dir.to_str().unwrap(), "--intrinsics", "fr1"]);
    assert!(
        !ok && stderr.contains("groundtruth.txt:11") && stderr.contains("oops"),
        "{stderr}"
    );
    std::fs::write(dir.join("groundtruth.txt"), &gt).unwrap();
    std::fs::write(dir.join("depth.txt"), "1305031102.160407\n").unwrap();
    let (ok, _, stderr) = run(&["replay", "tum", dir.to_str().unwrap(), "--intrinsics", "fr1"]);
    assert!(!ok && stderr.contains("depth.txt:1"), "{stderr}");
    let (ok, _, stderr) = run(&["replay", "tum", dir.to_str().unwrap(), "--intrinsics", "fr9"]);
    assert!(!ok && stderr.contains("--intrinsics"), "{stderr}");
}
