//! `PoseTrack` against real motion: the TUM fr1/xyz motion-capture ground truth (100 Hz) and
//! the Kinect depth stamps (30 Hz) in `$SYNCSCAN_TEST_DATA/tum/`.

use std::path::PathBuf;

use syncscan_core::{PoseSample, Stamp};
use syncscan_fusion::tum::{read_index, read_trajectory};
use syncscan_fusion::{Interpolation, LookupError, LookupMethod, PoseTrack, TrackConfig};

/// The TUM RGB-D fr1/xyz sequence: `$SYNCSCAN_TEST_DATA/tum/...` (it came to the team by a GPL
/// repository, so it is not in this one). Each test first checks [`have_seq`].
fn seq() -> PathBuf {
    syncscan_testdata::locate(TUM).unwrap_or_else(|e| panic!("{e}"))
}

const TUM: &str = "tum/rgbd_dataset_freiburg1_xyz";

/// True if the sequence is there; otherwise announces the skip.
fn have_seq() -> bool {
    syncscan_testdata::path(TUM).is_some()
}

fn track(samples: impl IntoIterator<Item = PoseSample>, interpolation: Interpolation, max_gap_ms: i64) -> PoseTrack {
    let mut t = PoseTrack::new(
        2,
        TrackConfig {
            max_age_ns: 60_000_000_000,
            max_samples: 10_000,
            max_gap_ns: max_gap_ms * 1_000_000,
            interpolation,
            ..TrackConfig::default()
        },
    )
    .unwrap();
    for s in samples {
        t.push(s);
    }
    t
}

#[test]
fn every_depth_stamp_is_bracketed_by_ground_truth_within_a_few_ms() {
    if !have_seq() {
        return;
    }
    let truth = read_trajectory(&seq().join("groundtruth.txt"), 2).unwrap();
    assert_eq!(truth.len(), 3000);
    let depth = read_index(&seq().join("depth.txt")).unwrap();
    assert_eq!(depth.len(), 37);
    let t = track(truth, Interpolation::Linear, 50);
    for e in &depth {
        let l = t.lookup(e.stamp).unwrap();
        assert_eq!(l.method, LookupMethod::Linear);
        assert!(l.before < e.stamp && e.stamp < l.after);
        // The nearest ground truth is at most 4.84 ms away (SOURCES.md rounds the 25 present
        // frames to 4.6 ms); the bracket is about 10 ms.
        assert!((e.stamp - l.before).min(l.after - e.stamp) <= 4_850_000);
        assert!(l.gap_ns() < 20_000_000, "{}", l.gap_ns());
    }
    // Outside the recording: too old before, not yet available after.
    let first = t.oldest().unwrap();
    let last = t.newest().unwrap();
    assert!(matches!(t.lookup(first - 1), Err(LookupError::TooOld { .. })));
    assert!(matches!(t.lookup(last + 1), Err(LookupError::NotYetAvailable { .. })));
}

/// Leave-one-out on real motion: every other ground-truth sample is removed and predicted from
/// the rest (a 20 ms spacing, 50 Hz). Both methods stay well under a millimetre; the cubic one
/// is no worse than linear (within 5 %): at this rate the mocap jitter and the file's 0.1 mm
/// rounding, not the curvature of the hand-held motion, dominate the error.
#[test]
fn held_out_ground_truth_is_predicted_to_a_fraction_of_a_millimetre() {
    if !have_seq() {
        return;
    }
    let truth = read_trajectory(&seq().join("groundtruth.txt"), 2).unwrap();
    let kept = truth.iter().step_by(2).copied();
    let lin = track(kept.clone(), Interpolation::Linear, 50);
    let cub = track(kept, Interpolation::CubicHermite, 50);
    let (mut el, mut ec, mut rl, mut rc, mut n) = (0.0, 0.0, 0.0, 0.0, 0);
    let mut worst_lin = 0.0f64;
    for s in truth.iter().skip(1).step_by(2) {
        let (Ok(a), Ok(b)) = (lin.lookup(s.stamp), cub.lookup(s.stamp)) else {
            continue;
        };
        // Skip the few mocap dropouts where the neighbours are far apart.
        if a.gap_ns() > 25_000_000 {
            continue;
        }
        let (dl, al) = a.pose.distance(&s.world_t_local);
        let (dc, ac) = b.pose.distance(&s.world_t_local);
        el += dl;
        ec += dc;
        rl += al;
        rc += ac;
        worst_lin = worst_lin.max(dl);
        n += 1;
    }
    let n_f = n as f64;
    let (el, ec) = (el / n_f * 1e3, ec / n_f * 1e3);
    let (rl, rc) = ((rl / n_f).to_degrees(), (rc / n_f).to_degrees());
    println!(
        "{n} held-out samples: linear {el:.3} mm {rl:.4} deg, cubic {ec:.3} mm {rc:.4} deg, worst linear {:.3} mm",
        worst_lin * 1e3
    );
    assert!(n > 1400, "{n}");
    assert!(el < 0.5 && ec < 0.5, "mean errors {el} / {ec} mm");
    assert!(ec <= el * 1.05, "cubic {ec} vs linear {el}");
    assert!(rl < 0.1 && rc < 0.1);
}

#[test]
fn a_mocap_gap_wider_than_the_maximum_is_refused() {
    if !have_seq() {
        return;
    }
    let truth = read_trajectory(&seq().join("groundtruth.txt"), 2).unwrap();
    // Remove 60 ms of samples around a depth stamp.
    let centre = Stamp(1_305_031_102_494_271_000);
    let holed = truth.into_iter().filter(|s| (s.stamp - centre).abs() > 30_000_000);
    let t = track(holed, Interpolation::Linear, 50);
    assert!(matches!(t.lookup(centre), Err(LookupError::GapTooLarge { .. })));
    let t2 = PoseTrack::new(
        2,
        TrackConfig {
            max_gap_ns: 100_000_000,
            ..*t.config()
        },
    )
    .unwrap();
    let mut t2 = t2;
    for s in t.samples() {
        t2.push(*s);
    }
    assert!(t2.lookup(centre).is_ok());
}
