//! Trajectories: where a rig (the hand-held 3D-Modeller, a robot flange) is at each instant,
//! as `world_T_local(t)`.
//!
//! - [`HandSweep`]: a hand-guided sweep around an object: an orbit at varying height and
//!   distance with hand tremor, the sensor always looking at the object.
//! - [`RobotMoves`]: commanded point-to-point robot moves with quintic (zero velocity and
//!   acceleration at both ends) time scaling and spherical interpolation of the orientation,
//!   optionally looping.
//! - [`Fixed`]: a pose that does not move.
//!
//! The local frame's z axis is the viewing direction, x to the right and y down, as a camera's;
//! sensors are mounted on it with their `local_T_sensor`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use syncscan_core::{Pose, Stamp};

/// A pose as a function of time.
pub trait Trajectory: Send + Sync + std::fmt::Debug {
    /// `world_T_local` at global time `t`.
    fn pose_at(&self, t: Stamp) -> Pose;
}

/// The pose at `eye` looking at `target`, camera convention (z forward, y down), with world `up`.
pub fn look_at(eye: Vector3<f64>, target: Vector3<f64>, up: Vector3<f64>) -> Pose {
    let z = (target - eye).try_normalize(1e-12).unwrap_or(Vector3::z());
    let x = z.cross(&up).try_normalize(1e-12).unwrap_or(Vector3::x());
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Pose::new(eye, UnitQuaternion::from_rotation_matrix(&r))
}

/// A pose that never changes.
#[derive(Clone, Debug)]
pub struct Fixed(pub Pose);

impl Trajectory for Fixed {
    fn pose_at(&self, _t: Stamp) -> Pose {
        self.0
    }
}

/// A hand-guided sweep around `center`: one orbit every `period_s`, at a distance oscillating
/// around `radius`, a height oscillating around `height`, with a few millimetres of smooth hand
/// tremor. The rig always looks at the object (with a small wander of the aim point).
#[derive(Clone, Debug, PartialEq)]
pub struct HandSweep {
    /// The object's centre (world).
    pub center: Vector3<f64>,
    /// Mean distance from the centre in the x-y plane, metres.
    pub radius: f64,
    /// Mean height above the centre, metres.
    pub height: f64,
    /// Seconds per orbit.
    pub period_s: f64,
    /// Fraction of the orbit swept back and forth (1 = full circles; 0.5 = a half-circle arc
    /// swept forwards and back, as a person does).
    pub arc: f64,
    /// Amplitude of the hand tremor, metres.
    pub tremor_m: f64,
}

impl HandSweep {
    /// A sweep around the built-in `object` scene's object.
    pub fn around(center: Vector3<f64>) -> HandSweep {
        HandSweep {
            center,
            radius: 0.45,
            height: 0.30,
            period_s: 20.0,
            arc: 0.75,
            tremor_m: 0.002,
        }
    }
}

impl Trajectory for HandSweep {
    fn pose_at(&self, t: Stamp) -> Pose {
        let s = t.as_secs_f64();
        let w = std::f64::consts::TAU / self.period_s;
        // Back-and-forth along the arc (a smooth triangle wave), or full circles.
        let phase = if self.arc >= 1.0 {
            w * s
        } else {
            std::f64::consts::PI * self.arc * (w * s).sin()
        };
        let r = self.radius * (1.0 + 0.12 * (0.37 * w * s).sin());
        let h = self.height * (1.0 + 0.25 * (0.61 * w * s + 1.0).sin());
        let tremor = |f: f64, p: f64| self.tremor_m * ((f * s + p).sin() + 0.5 * (2.7 * f * s).sin());
        let eye = self.center
            + Vector3::new(
                r * phase.cos() + tremor(7.1, 0.0),
                r * phase.sin() + tremor(8.3, 1.0),
                h + tremor(6.7, 2.0),
            );
        let aim = self.center + Vector3::new(0.0, 0.0, 0.02 * (0.9 * w * s).sin());
        look_at(eye, aim, Vector3::z())
    }
}

/// Commanded robot moves: from waypoint to waypoint, each move taking `move_s` seconds with a
/// quintic time scaling, then `dwell_s` at rest; after the last waypoint it returns to the first
/// (a loop).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotMoves {
    /// The commanded flange poses `world_T_flange`.
    pub waypoints: Vec<Pose>,
    /// Duration of each move, seconds.
    pub move_s: f64,
    /// Rest at each waypoint, seconds.
    pub dwell_s: f64,
}

impl RobotMoves {
    /// Views of `center` from `n` stations on a circle (radius, height), looking at it.
    pub fn stations(center: Vector3<f64>, n: usize, radius: f64, height: f64) -> RobotMoves {
        let waypoints = (0..n.max(1))
            .map(|k| {
                let a = std::f64::consts::TAU * k as f64 / n.max(1) as f64;
                let eye = center + Vector3::new(radius * a.cos(), radius * a.sin(), height);
                look_at(eye, center, Vector3::z())
            })
            .collect();
        RobotMoves {
            waypoints,
            move_s: 3.0,
            dwell_s: 1.0,
        }
    }
}

impl Trajectory for RobotMoves {
    fn pose_at(&self, t: Stamp) -> Pose {
        let n = self.waypoints.len();
        if n == 0 {
            return Pose::identity();
        }
        if n == 1 {
            return self.waypoints[0];
        }
        let seg = (self.move_s + self.dwell_s).max(1e-9);
        let s = t.as_secs_f64().max(0.0);
        let k = (s / seg).floor() as usize;
        let local = s - k as f64 * seg;
        let from = self.waypoints[k % n];
        let to = self.waypoints[(k + 1) % n];
        let u = if local >= self.move_s || self.move_s <= 0.0 {
            1.0
        } else {
            let x = local / self.move_s;
            x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)
        };
        let p = from.translation().lerp(&to.translation(), u);
        let q = from.rotation().slerp(&to.rotation(), u);
        Pose::new(p, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_points_z_at_the_target() {
        let p = look_at(Vector3::new(1.0, 0.0, 1.0), Vector3::zeros(), Vector3::z());
        let z = p.transform_vector(&Vector3::z());
        assert!((z - Vector3::new(-1.0, 0.0, -1.0).normalize()).norm() < 1e-12);
        // y (image down) has a negative world z component.
        assert!(p.transform_vector(&Vector3::y()).z < 0.0);
    }

    #[test]
    fn robot_moves_rest_at_waypoints_and_move_smoothly() {
        let m = RobotMoves::stations(Vector3::new(0.0, 0.0, 0.8), 4, 0.5, 0.3);
        let at = |s: f64| m.pose_at(Stamp::from_secs_f64(s));
        // During the dwell after move 0 the flange is at waypoint 1.
        let (dt, da) = at(3.5).distance(&m.waypoints[1]);
        assert!(dt < 1e-9 && da < 1e-9);
        // Speed is zero at the ends of a move and largest in the middle.
        let speed = |s: f64| (at(s + 1e-3).translation() - at(s).translation()).norm() / 1e-3;
        assert!(speed(0.0) < 1e-3 && speed(1.5) > 0.1);
        // It loops back to the first waypoint.
        let (dt, _) = at(4.0 * 4.0 - 0.5).distance(&m.waypoints[0]);
        assert!(dt < 1e-9);
    }

    #[test]
    fn the_sweep_keeps_looking_at_the_object() {
        let c = Vector3::new(0.0, 0.0, 0.8);
        let s = HandSweep::around(c);
        for k in 0..50 {
            let p = s.pose_at(Stamp::from_secs_f64(k as f64 * 0.7));
            let to_c = (c - p.translation()).normalize();
            let z = p.transform_vector(&Vector3::z());
            assert!(z.dot(&to_c) > 0.99, "at {k}");
            let d = (c - p.translation()).norm();
            assert!(d > 0.3 && d < 0.8, "{d}");
        }
    }
}
