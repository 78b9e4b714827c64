//! Small rotation helpers on unit quaternions: the logarithm on the shortest arc, the
//! exponential, and SLERP written with them. Kept private; the public API speaks [`Pose`].
//!
//! [`Pose`]: syncscan_core::Pose

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// The rotation vector (axis times angle, radians) of `q`, with the angle in `[0, pi]`: `q` and
/// `-q` are the same rotation, and the one with `w >= 0` is the shortest arc.
pub(crate) fn log(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = q.quaternion();
    let (w, v) = if q.w < 0.0 { (-q.w, -q.imag()) } else { (q.w, q.imag()) };
    let s = v.norm();
    if s < 1e-12 {
        // sin(theta/2) ~ theta/2, so v ~ (theta/2) axis.
        return v * 2.0;
    }
    let theta = 2.0 * s.atan2(w);
    v * (theta / s)
}

/// The rotation of rotation vector `v` (axis times angle, radians).
pub(crate) fn exp(v: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta = v.norm();
    if theta < 1e-12 {
        return UnitQuaternion::new_normalize(Quaternion::new(1.0, v.x / 2.0, v.y / 2.0, v.z / 2.0));
    }
    let half = theta / 2.0;
    let a = v * (half.sin() / theta);
    UnitQuaternion::new_normalize(Quaternion::new(half.cos(), a.x, a.y, a.z))
}

/// Spherical linear interpolation from `q0` (`alpha = 0`) to `q1` (`alpha = 1`) on the shortest
/// arc; `alpha` outside `[0, 1]` continues the same constant-rate rotation (extrapolation).
pub(crate) fn slerp(q0: &UnitQuaternion<f64>, q1: &UnitQuaternion<f64>, alpha: f64) -> UnitQuaternion<f64> {
    let rel = log(&(q0.inverse() * q1));
    q0 * exp(&(rel * alpha))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_exp_round_trip_and_shortest_arc() {
        let v = Vector3::new(0.3, -1.2, 0.7);
        assert!((log(&exp(&v)) - v).norm() < 1e-12);
        let q = exp(&v);
        // The negated quaternion is the same rotation and has the same logarithm.
        let neg = UnitQuaternion::new_unchecked(-q.into_inner());
        assert!((log(&neg) - v).norm() < 1e-12);
        assert!(log(&UnitQuaternion::identity()).norm() == 0.0);
        let tiny = Vector3::new(1e-14, 0.0, 0.0);
        assert!((log(&exp(&tiny)) - tiny).norm() < 1e-20);
    }

    #[test]
    fn slerp_halfway_is_half_the_angle() {
        let q0 = exp(&Vector3::new(0.0, 0.0, 0.2));
        let q1 = exp(&Vector3::new(0.0, 0.0, 1.0));
        let mid = slerp(&q0, &q1, 0.5);
        assert!((log(&mid) - Vector3::new(0.0, 0.0, 0.6)).norm() < 1e-12);
    }
}
