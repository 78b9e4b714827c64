//! Calibration of a range sensor against a pose sensor: the hand-eye transform `local_T_sensor`
//! ([`hand_eye`]) and the time offset between the two streams ([`estimate_time_offset`]).
//!
//! # Hand-eye (`AX = XB`)
//! The input is `n` simultaneous pairs: the pose sensor's `world_T_local_i`, and the range
//! sensor's pose relative to a fixed calibration target, `target_T_sensor_i` (from a checkerboard,
//! a sphere fit, or registration). With `X = local_T_sensor` and the unknown constant
//! `W = world_T_target`, every pair satisfies `world_T_local_i X = W target_T_sensor_i`, so the
//! relative motions `A = L_i^-1 L_j` and `B = S_i^-1 S_j` satisfy `A X = X B`.
//!
//! 1. Closed form after Park and Martin (1994): the rotation vectors satisfy
//!    `log R_A = R_X log R_B`, solved for all pairs `i < j` as an orthogonal Procrustes problem
//!    (SVD, determinant forced to +1); then `(R_A - I) t_X = R_X t_B - t_A` by linear least squares.
//! 2. Refinement: Levenberg-Marquardt over `X` and `W` together, minimizing the weighted
//!    residuals `log((W S_i)^-1 L_i X)` of the *absolute* pairs, where each measurement's noise
//!    enters once (relative motions would reuse it).
//!
//! At least two motions with non-parallel rotation axes are needed; otherwise the rotation about
//! the common axis and the translation along it are unobservable and [`CalibrationError::Degenerate`]
//! is returned.
//!
//! # Time offset
//! The rotation vectors of relative motions satisfy `log R_A = R_X log R_B` whatever the
//! translation of `X`, so the offset `d` can be found with only a rotation as nuisance: for each
//! candidate `d`, the pose track's relative rotations between the shifted stamps `t_i + d` and
//! `t_j + d` (pairs about a quarter second apart) are matched to the range sensor's by the best
//! rotation (orthogonal Procrustes), and the `d` with the smallest residual wins: a grid search,
//! then golden-section refinement to 1 microsecond.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3, Vector6};
use syncscan_core::{Pose, Stamp};

use crate::so3;
use crate::track::PoseTrack;

/// Why a calibration cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// Not enough input.
    #[error("{what}: need at least {needed}, got {got}")]
    TooFew {
        /// What is counted.
        what: &'static str,
        /// The minimum.
        needed: usize,
        /// What was given.
        got: usize,
    },
    /// The two input lists differ in length.
    #[error("{left} pose-sensor poses but {right} range-sensor poses")]
    LengthMismatch {
        /// Pose-sensor poses.
        left: usize,
        /// Range-sensor poses.
        right: usize,
    },
    /// The motions do not determine the unknowns.
    #[error("degenerate input: {0}")]
    Degenerate(&'static str),
}

/// Options of [`hand_eye`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct HandEyeOptions {
    /// Expected translation noise of one pose (metres); weights the residuals.
    pub sigma_translation: f64,
    /// Expected rotation noise of one pose (radians); weights the residuals.
    pub sigma_rotation: f64,
    /// Levenberg-Marquardt iterations at most.
    pub max_iterations: usize,
}

impl Default for HandEyeOptions {
    /// 1 mm and 1 mrad (0.057 degrees), 50 iterations.
    fn default() -> Self {
        HandEyeOptions {
            sigma_translation: 1e-3,
            sigma_rotation: 1e-3,
            max_iterations: 50,
        }
    }
}

/// The result of [`hand_eye`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct HandEye {
    /// The estimated `local_T_sensor` (refined).
    pub local_t_sensor: Pose,
    /// The estimated `world_T_target`.
    pub world_t_target: Pose,
    /// The closed-form (Park-Martin) estimate the refinement started from.
    pub closed_form: Pose,
    /// RMS translation residual of the pairs after refinement (metres).
    pub rms_translation: f64,
    /// RMS rotation residual of the pairs after refinement (radians).
    pub rms_rotation: f64,
    /// Refinement iterations used.
    pub iterations: usize,
}

/// The rotation `R` minimizing `sum |a - R b|^2` over pairs `(a, b)` (Kabsch, determinant +1);
/// `None` when the pairs do not determine it (all parallel, or no rotation at all).
fn procrustes(pairs: &[(Vector3<f64>, Vector3<f64>)]) -> Option<nalgebra::UnitQuaternion<f64>> {
    let mut h = Matrix3::zeros();
    for (a, b) in pairs {
        h += b * a.transpose();
    }
    let svd = h.try_svd(true, true, f64::EPSILON, 10_000)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    // try_svd sorts the singular values in decreasing order.
    let s = svd.singular_values;
    // Also refuses NaN.
    if s[1].is_nan() || s[1] <= 1e-9 * s[0].max(1e-300) {
        return None;
    }
    let v = v_t.transpose();
    let mut d = Matrix3::identity();
    if (v * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    Some(nalgebra::UnitQuaternion::from_matrix(&(v * d * u.transpose())))
}

/// Closed-form `X` of `A_k X = X B_k` (Park-Martin) for relative motions `(A_k, B_k)`.
pub fn park_martin(motions: &[(Pose, Pose)]) -> Result<Pose, CalibrationError> {
    if motions.len() < 2 {
        return Err(CalibrationError::TooFew {
            what: "motions",
            needed: 2,
            got: motions.len(),
        });
    }
    let logs: Vec<(Vector3<f64>, Vector3<f64>)> = motions
        .iter()
        .map(|(a, b)| (so3::log(&a.rotation()), so3::log(&b.rotation())))
        .collect();
    let rx = procrustes(&logs).ok_or(CalibrationError::Degenerate(
        "the rotation axes of the motions are parallel (or the motions do not rotate)",
    ))?;

    let mut m = Matrix3::zeros();
    let mut rhs = Vector3::zeros();
    for (a, b) in motions {
        let ra = a.rotation().to_rotation_matrix().into_inner();
        let c = ra - Matrix3::identity();
        let e = rx * b.translation() - a.translation();
        m += c.transpose() * c;
        rhs += c.transpose() * e;
    }
    let t = m
        .try_inverse()
        .ok_or(CalibrationError::Degenerate("the translation is not observable"))?
        * rhs;
    Ok(Pose::new(t, rx))
}

/// Hand-eye calibration from simultaneous pairs `world_T_local_i` and `target_T_sensor_i`: the
/// Park-Martin closed form over all pairs of pairs, refined by Levenberg-Marquardt. See the
/// [module docs](self).
pub fn hand_eye(
    world_t_local: &[Pose],
    target_t_sensor: &[Pose],
    options: &HandEyeOptions,
) -> Result<HandEye, CalibrationError> {
    let n = world_t_local.len();
    if n != target_t_sensor.len() {
        return Err(CalibrationError::LengthMismatch {
            left: n,
            right: target_t_sensor.len(),
        });
    }
    if n < 3 {
        return Err(CalibrationError::TooFew {
            what: "pose pairs",
            needed: 3,
            got: n,
        });
    }
    if !(options.sigma_translation > 0.0 && options.sigma_rotation > 0.0) {
        return Err(CalibrationError::Degenerate("noise sigmas must be positive"));
    }
    let mut motions = Vec::with_capacity(n * (n - 1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            motions.push((
                world_t_local[i].inverse() * world_t_local[j],
                target_t_sensor[i].inverse() * target_t_sensor[j],
            ));
        }
    }
    let closed = park_martin(&motions)?;
    // W from the first pair, W = L_0 X S_0^-1; the refinement does the rest.
    let w0 = world_t_local[0] * closed * target_t_sensor[0].inverse();
    let mut params = [closed, w0];
    let residuals = |p: &[Pose; 2]| -> DVector<f64> {
        let mut r = DVector::zeros(6 * n);
        for i in 0..n {
            let e = (p[1] * target_t_sensor[i]).inverse() * world_t_local[i] * p[0];
            let w = so3::log(&e.rotation()) / options.sigma_rotation;
            let t = e.translation() / options.sigma_translation;
            r.fixed_rows_mut::<3>(6 * i).copy_from(&w);
            r.fixed_rows_mut::<3>(6 * i + 3).copy_from(&t);
        }
        r
    };
    let perturb = |p: &[Pose; 2], delta: &DVector<f64>| -> [Pose; 2] {
        let mut out = *p;
        for (k, pose) in out.iter_mut().enumerate() {
            let d = Vector6::from_iterator(delta.rows(6 * k, 6).iter().copied());
            let w = Vector3::new(d[0], d[1], d[2]);
            let v = Vector3::new(d[3], d[4], d[5]);
            *pose = Pose::new(pose.translation() + v, pose.rotation() * so3::exp(&w));
        }
        out
    };
    let mut r = residuals(&params);
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut iterations = 0;
    for _ in 0..options.max_iterations {
        iterations += 1;
        // Numerical Jacobian, central differences.
        let mut jac = DMatrix::zeros(6 * n, 12);
        for c in 0..12 {
            let h = 1e-7;
            let mut d = DVector::zeros(12);
            d[c] = h;
            let plus = residuals(&perturb(&params, &d));
            d[c] = -h;
            let minus = residuals(&perturb(&params, &d));
            jac.set_column(c, &((plus - minus) / (2.0 * h)));
        }
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * &r;
        let mut improved = false;
        for _ in 0..10 {
            let mut a = jtj.clone();
            for k in 0..12 {
                a[(k, k)] += lambda * jtj[(k, k)].max(1e-12);
            }
            let Some(step) = a.cholesky().map(|ch| ch.solve(&(-&g))) else {
                lambda *= 10.0;
                continue;
            };
            let cand = perturb(&params, &step);
            let rc = residuals(&cand);
            let cc = rc.norm_squared();
            if cc < cost {
                let rel = (cost - cc) / cost.max(1e-300);
                params = cand;
                r = rc;
                cost = cc;
                lambda = (lambda / 10.0).max(1e-12);
                improved = rel > 1e-12;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    let (mut st, mut sr) = (0.0, 0.0);
    for i in 0..n {
        let e = (params[1] * target_t_sensor[i]).inverse() * world_t_local[i] * params[0];
        st += e.translation().norm_squared();
        sr += so3::log(&e.rotation()).norm_squared();
    }
    Ok(HandEye {
        local_t_sensor: params[0],
        world_t_target: params[1],
        closed_form: closed,
        rms_translation: (st / n as f64).sqrt(),
        rms_rotation: (sr / n as f64).sqrt(),
        iterations,
    })
}

/// The result of [`estimate_time_offset`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct TimeOffset {
    /// Add this to the range stream's stamps to put them on the pose stream's time
    /// (nanoseconds): the range frame stamped `t` was taken when the pose track says `t + offset`.
    pub offset_ns: i64,
    /// RMS residual of the relative rotation vectors at the offset (radians).
    pub rms_rad: f64,
    /// Frame pairs that were compared at the offset.
    pub pairs: usize,
}

/// Estimates the time offset between a pose track and a range sensor's own motion estimates
/// `(stamp, target_T_sensor)` (in stamp order), searching `[-max_offset_ns, max_offset_ns]`.
/// See the [module docs](self). Needs motion whose angular speed varies over the window.
pub fn estimate_time_offset(
    track: &PoseTrack,
    sensor: &[(Stamp, Pose)],
    max_offset_ns: i64,
) -> Result<TimeOffset, CalibrationError> {
    const MIN_PAIRS: usize = 8;
    if sensor.len() < MIN_PAIRS + 1 {
        return Err(CalibrationError::TooFew {
            what: "range-sensor poses",
            needed: MIN_PAIRS + 1,
            got: sensor.len(),
        });
    }
    if max_offset_ns <= 0 {
        return Err(CalibrationError::Degenerate("max_offset_ns must be positive"));
    }
    // Pairs about a quarter second apart: a time shift d changes the pose track's relative
    // rotation over a span T by about d (w(t + T) - w(t)), which grows with T while the noise
    // of a relative rotation does not.
    let total = sensor[sensor.len() - 1].0 - sensor[0].0;
    let interval = (total / (sensor.len() as i64 - 1)).max(1);
    let span = ((250_000_000 / interval) as usize).clamp(1, (sensor.len() - 1) / MIN_PAIRS);
    let pairs: Vec<(Stamp, Stamp, Vector3<f64>)> = sensor
        .iter()
        .zip(sensor.iter().skip(span))
        .map(|(a, b)| (a.0, b.0, so3::log(&(a.1.inverse() * b.1).rotation())))
        .collect();
    // Mean squared residual of log(R_A(d)) = R_X log(R_B), with the best rotation R_X for this
    // d (orthogonal Procrustes), or None with too few comparable pairs.
    let cost = |d: f64| -> Option<(f64, usize)> {
        let off = d.round() as i64;
        let mut ab = Vec::with_capacity(pairs.len());
        for &(a, b, beta) in &pairs {
            let (Ok(la), Ok(lb)) = (track.lookup(a + off), track.lookup(b + off)) else {
                continue;
            };
            ab.push((so3::log(&(la.pose.inverse() * lb.pose).rotation()), beta));
        }
        if ab.len() < MIN_PAIRS {
            return None;
        }
        let r = procrustes(&ab)?;
        let sum: f64 = ab.iter().map(|(a, b)| (a - r * b).norm_squared()).sum();
        Some((sum / ab.len() as f64, ab.len()))
    };
    let max = max_offset_ns as f64;
    let steps = 400;
    let step = 2.0 * max / steps as f64;
    let mut best: Option<(f64, f64)> = None;
    for k in 0..=steps {
        let d = -max + k as f64 * step;
        if let Some((c, _)) = cost(d) {
            if best.is_none_or(|(_, bc)| c < bc) {
                best = Some((d, c));
            }
        }
    }
    let Some((d0, _)) = best else {
        return Err(CalibrationError::TooFew {
            what: "frame pairs inside the pose track at any offset",
            needed: MIN_PAIRS,
            got: 0,
        });
    };
    // Golden-section search in the bracket around the best grid point.
    let f = |d: f64| cost(d).map_or(f64::INFINITY, |c| c.0);
    let (mut lo, mut hi) = ((d0 - step).max(-max), (d0 + step).min(max));
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    while hi - lo > 1_000.0 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    let d = (lo + hi) / 2.0;
    let (c, pairs) = cost(d).or_else(|| cost(d0)).unwrap_or((f64::NAN, 0));
    Ok(TimeOffset {
        offset_ns: d.round() as i64,
        rms_rad: c.sqrt(),
        pairs,
    })
}

#[cfg(test)]
mod tests;
