//! `tum::replay` on the real fr1/xyz excerpt: every present frame is fused, and the consistency
//! figure reacts to errors in the chain (pose convention, calibration, time offset). It does not
//! see a few percent of focal-length error on this sequence: that moves points mostly along the
//! surfaces, which a nearest-neighbour distance cannot tell from sampling.

use std::path::PathBuf;

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::Pose;
use syncscan_fusion::tum::{replay, Intrinsics, ReplayOptions, TumReport};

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

fn run(options: ReplayOptions) -> TumReport {
    replay(
        &seq(),
        &ReplayOptions {
            keep_cloud: false,
            ..options
        },
    )
    .unwrap()
}

#[test]
fn consistency_exposes_errors_in_the_chain() {
    if !have_seq() {
        return;
    }
    let good = run(ReplayOptions::default());
    assert_eq!((good.frames, good.fused), (37, 25));
    assert_eq!(good.dropped.get("missing_image"), Some(&12));
    assert_eq!(good.skipped.len(), 12);
    assert!(good.fused_frames.windows(2).all(|w| w[0].stamp < w[1].stamp));
    let c = good.consistency_mm.unwrap();
    let far = good.consistency_far_mm.unwrap();
    println!("correct chain: consistency {c:.2} mm, against frames 10+ apart {far:.2} mm");

    let cases = [
        (
            "100 ms time offset",
            1.5,
            ReplayOptions {
                time_offset_ns: 100_000_000,
                ..ReplayOptions::default()
            },
        ),
        (
            "5 degree calibration error",
            1.3,
            ReplayOptions {
                local_t_sensor: Pose::new(
                    Vector3::zeros(),
                    UnitQuaternion::from_euler_angles(5f64.to_radians(), 0.0, 0.0),
                ),
                ..ReplayOptions::default()
            },
        ),
        (
            "inverted pose convention",
            4.0,
            ReplayOptions {
                max_frames: Some(12),
                ..ReplayOptions::default()
            },
        ),
    ];
    for (what, factor, options) in cases {
        let inverted = what.starts_with("inverted");
        let r = if inverted {
            // camera_T_world instead of world_T_camera: replay the frames with the inverse of each
            // interpolated pose, by hand, and compare against the correct first 12 frames.
            inverted_consistency(&options)
        } else {
            run(options).consistency_far_mm.unwrap()
        };
        println!("{what}: against frames 10+ apart {r:.2} mm");
        assert!(r > factor * far, "{what}: {r} mm vs {far} mm for the correct chain");
    }
}

/// The far consistency of the first frames when every world_T_camera is replaced by its inverse.
fn inverted_consistency(options: &ReplayOptions) -> f64 {
    use syncscan_core::range::map_to_world;
    use syncscan_fusion::tum::read_depth_png;
    use syncscan_fusion::{consistency, ConsistencyOptions};
    let r = run(options.clone());
    let model = Intrinsics::FR1.model();
    let frames: Vec<Vec<[f32; 3]>> = r
        .fused_frames
        .iter()
        .map(|f| {
            let img = read_depth_png(&seq().join(&f.file)).unwrap();
            let mut out = vec![[0.0f32; 3]; img.data().len()];
            let n = map_to_world(&model, img.view(), &f.world_t_sensor.inverse(), &mut out).unwrap();
            out.truncate(n);
            out.into_iter().step_by(2).collect()
        })
        .collect();
    let refs: Vec<&[[f32; 3]]> = frames.iter().map(|v| v.as_slice()).collect();
    consistency(
        &refs,
        &ConsistencyOptions {
            min_apart: 10,
            ..ConsistencyOptions::default()
        },
    )
    .unwrap()
        * 1e3
}
