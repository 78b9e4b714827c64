//! Calibration on simulated data with known truth and noise.

use super::*;
use crate::track::TrackConfig;
use nalgebra::UnitQuaternion;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use syncscan_core::PoseSample;

fn truth_x() -> Pose {
    Pose::new(
        Vector3::new(0.05, -0.12, 0.21),
        UnitQuaternion::from_euler_angles(0.4, -1.1, 2.0),
    )
}

fn truth_w() -> Pose {
    Pose::new(
        Vector3::new(1.5, 0.3, -0.4),
        UnitQuaternion::from_euler_angles(-0.3, 0.2, 0.9),
    )
}

/// A pose disturbed by isotropic noise: `sigma_t` metres per axis, `sigma_r` radians per axis.
fn noisy(p: &Pose, rng: &mut StdRng, sigma_t: f64, sigma_r: f64) -> Pose {
    let nt = Normal::new(0.0, sigma_t).unwrap();
    let nr = Normal::new(0.0, sigma_r).unwrap();
    let dt = Vector3::new(nt.sample(rng), nt.sample(rng), nt.sample(rng));
    let dr = Vector3::new(nr.sample(rng), nr.sample(rng), nr.sample(rng));
    Pose::new(p.translation() + dt, p.rotation() * so3::exp(&dr))
}

/// `n` pairs (L_i, S_i) of a robot moving the sensor around a target, with noise on both.
fn pairs(seed: u64, n: usize, sigma_t: f64, sigma_r: f64) -> (Vec<Pose>, Vec<Pose>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let (x, w) = (truth_x(), truth_w());
    let mut ls = Vec::new();
    let mut ss = Vec::new();
    for _ in 0..n {
        let rot = Vector3::new(
            rng.random_range(-0.8..0.8),
            rng.random_range(-0.8..0.8),
            rng.random_range(-0.8..0.8),
        );
        let t = Vector3::new(
            rng.random_range(-0.5..0.5),
            rng.random_range(-0.5..0.5),
            rng.random_range(0.3..0.9),
        );
        let l = Pose::new(t, so3::exp(&rot));
        let s = w.inverse() * l * x;
        ls.push(noisy(&l, &mut rng, sigma_t, sigma_r));
        ss.push(noisy(&s, &mut rng, sigma_t, sigma_r));
    }
    (ls, ss)
}

#[test]
fn exact_data_gives_the_exact_transform() {
    let (ls, ss) = pairs(1, 6, 0.0, 0.0);
    let he = hand_eye(&ls, &ss, &HandEyeOptions::default()).unwrap();
    let (dt, dr) = he.closed_form.distance(&truth_x());
    assert!(dt < 1e-9 && dr < 1e-9, "closed form off by {dt} m, {dr} rad");
    let (dt, dr) = he.local_t_sensor.distance(&truth_x());
    assert!(dt < 1e-9 && dr < 1e-9, "refined off by {dt} m, {dr} rad");
    let (dt, _) = he.world_t_target.distance(&truth_w());
    assert!(dt < 1e-9);
}

/// Worst and mean errors (mm, degrees) of `hand_eye` over `seeds` simulations of 20 pairs with
/// per-axis noise `sigma_t` (m) and `sigma_r` (rad) on both streams; also for the closed form.
fn errors_over_seeds(seeds: u64, sigma_t: f64, sigma_r: f64) -> [(f64, f64); 3] {
    let (mut worst, mut mean, mut worst_closed) = ((0.0f64, 0.0f64), (0.0, 0.0), (0.0f64, 0.0f64));
    for seed in 0..seeds {
        let (ls, ss) = pairs(100 + seed, 20, sigma_t, sigma_r);
        let opts = HandEyeOptions {
            sigma_translation: sigma_t,
            sigma_rotation: sigma_r,
            ..HandEyeOptions::default()
        };
        let he = hand_eye(&ls, &ss, &opts).unwrap();
        let (dt, dr) = he.local_t_sensor.distance(&truth_x());
        let (dt, dr) = (dt * 1e3, dr.to_degrees());
        worst = (worst.0.max(dt), worst.1.max(dr));
        mean = (mean.0 + dt / seeds as f64, mean.1 + dr / seeds as f64);
        let (ct, cr) = he.closed_form.distance(&truth_x());
        worst_closed = (worst_closed.0.max(ct * 1e3), worst_closed.1.max(cr.to_degrees()));
        // The residuals are about the noise: sqrt(2 * 3) sigma for two noisy poses.
        assert!(
            he.rms_translation < 3.0 * sigma_t * 6f64.sqrt(),
            "rms {}",
            he.rms_translation
        );
    }
    println!(
        "sigma {:.3} mm {:.4} deg per axis: refined worst {:.3} mm {:.4} deg, mean {:.3} mm {:.4} deg; closed form worst {:.3} mm {:.4} deg",
        sigma_t * 1e3, sigma_r.to_degrees(), worst.0, worst.1, mean.0, mean.1, worst_closed.0, worst_closed.1
    );
    [worst, mean, worst_closed]
}

#[test]
fn twenty_noisy_pairs_are_within_1_mm_and_0_1_degree() {
    // 0.5 mm and 0.05 degrees RMS noise on every pose of both streams (isotropic: per axis
    // sigma / sqrt(3)), over 20 simulations.
    let k = 3f64.sqrt();
    let [worst, _, _] = errors_over_seeds(20, 0.5e-3 / k, 0.05f64.to_radians() / k);
    assert!(worst.0 < 1.0, "translation error {} mm", worst.0);
    assert!(worst.1 < 0.1, "rotation error {} deg", worst.1);
    // The same noise per axis (sqrt(3) times more): still within on average.
    let [_, mean, _] = errors_over_seeds(20, 0.5e-3, 0.05f64.to_radians());
    assert!(mean.0 < 1.0 && mean.1 < 0.1, "mean error {mean:?}");
}

#[test]
fn degenerate_and_short_input_is_refused() {
    // Every motion rotates about z: the translation along z is unobservable.
    let x = truth_x();
    let ls: Vec<Pose> = (0..5)
        .map(|k| {
            Pose::new(
                Vector3::new(k as f64 * 0.1, 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), k as f64 * 0.3),
            )
        })
        .collect();
    let ss: Vec<Pose> = ls.iter().map(|l| l * &x).collect();
    assert!(matches!(
        hand_eye(&ls, &ss, &HandEyeOptions::default()),
        Err(CalibrationError::Degenerate(_))
    ));
    assert!(matches!(
        hand_eye(&ls[..2], &ss[..2], &HandEyeOptions::default()),
        Err(CalibrationError::TooFew { .. })
    ));
    assert!(matches!(
        hand_eye(&ls, &ss[..4], &HandEyeOptions::default()),
        Err(CalibrationError::LengthMismatch { .. })
    ));
}

/// A smooth motion whose angular speed varies: world_T_local at t seconds.
fn motion(t: f64) -> Pose {
    let w = Vector3::new(
        0.6 * (1.3 * t).sin(),
        0.5 * (0.7 * t + 1.0).sin(),
        0.4 * (2.1 * t).sin() + 0.2 * t,
    );
    Pose::new(
        Vector3::new(0.3 * t.sin(), 0.2 * (0.5 * t).cos(), 0.1 * t),
        so3::exp(&w),
    )
}

#[test]
fn time_offset_is_recovered() {
    let sigma_r = 0.05f64.to_radians();
    for (seed, offset_ms) in [(1u64, 12.5f64), (2, -30.0), (3, 0.0)] {
        let mut rng = StdRng::seed_from_u64(seed);
        let mut track = PoseTrack::new(1, TrackConfig::default()).unwrap();
        // 100 Hz pose sensor for 8 s.
        for k in 0..800 {
            let t = k as f64 * 0.01;
            track.push(PoseSample {
                sensor_id: 1,
                stamp: Stamp::from_secs_f64(t),
                quality: 1.0,
                world_t_local: noisy(&motion(t), &mut rng, 0.5e-3, sigma_r),
            });
        }
        // 30 Hz range sensor whose stamps are `offset` early: frame stamped t was taken at t + offset.
        let (x, w) = (truth_x(), truth_w());
        let sensor: Vec<(Stamp, Pose)> = (0..200)
            .map(|k| {
                let t = 0.5 + k as f64 / 30.0;
                let s = w.inverse() * motion(t + offset_ms * 1e-3) * x;
                (Stamp::from_secs_f64(t), noisy(&s, &mut rng, 0.5e-3, sigma_r))
            })
            .collect();
        let est = estimate_time_offset(&track, &sensor, 100_000_000).unwrap();
        let err_ms = est.offset_ns as f64 * 1e-6 - offset_ms;
        println!(
            "offset {offset_ms} ms: estimated {:.3} ms from {} pairs",
            est.offset_ns as f64 * 1e-6,
            est.pairs
        );
        // A sixteenth of the 33 ms frame interval.
        assert!(
            err_ms.abs() < 2.0,
            "offset {offset_ms} ms estimated {} ms",
            est.offset_ns as f64 * 1e-6
        );
        assert!(est.pairs > 150, "{}", est.pairs);
    }
    let track = PoseTrack::new(1, TrackConfig::default()).unwrap();
    assert!(estimate_time_offset(&track, &[], 1).is_err());
}
