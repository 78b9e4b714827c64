//! [`CommandedMoves`]: a robot flange that goes where it is told, while the run goes on.
//!
//! Unlike the fixed [`RobotMoves`](super::RobotMoves), the moves are not known in advance: the
//! robot's controller (the `sim_robot` driver reading a `goal` stream) appends one move per
//! accepted goal, and every simulated device of the world (the range sensors on the flange, the
//! robot's own pose stream) reads the same `world_T_flange(t)`.
//!
//! **Motion.** A move is a straight line of the flange's origin with a spherical interpolation
//! of its orientation (Cartesian motion), on a quintic time scaling (zero velocity and
//! acceleration at both ends). Its duration is the least that keeps the peak linear speed at
//! most [`MoveLimits::linear_m_s`] and the peak angular speed at most
//! [`MoveLimits::angular_deg_s`] (the quintic's peak is 1.875 times its mean), and at least
//! [`MoveLimits::min_move_s`].
//!
//! **Consistency.** A move appended at global time `now` starts no earlier than
//! `now + START_MARGIN_NS` and no earlier than the end of the previous move, so the trajectory
//! before `now` never changes: a device that rendered a reading at an instant before the
//! command saw the same pose that any later lookup of that instant gives.

use std::collections::VecDeque;
use std::sync::RwLock;

use syncscan_core::{Pose, Stamp};

use super::trajectory::Trajectory;

/// A new move starts at least this long after the command (global time), ns.
pub const START_MARGIN_NS: i64 = 20_000_000;
/// Moves that ended more than this long before the newest move began are forgotten, ns.
const KEEP_NS: i64 = 30_000_000_000;
/// The peak of the quintic time scaling's velocity over its mean.
const QUINTIC_PEAK: f64 = 1.875;

/// Speed limits of commanded moves.
#[derive(Copy, Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct MoveLimits {
    /// Peak Cartesian speed of the flange's origin, m/s.
    pub linear_m_s: f64,
    /// Peak angular speed of the flange, degrees/s.
    pub angular_deg_s: f64,
    /// Shortest move, s.
    pub min_move_s: f64,
}

impl Default for MoveLimits {
    fn default() -> Self {
        MoveLimits {
            linear_m_s: 0.5,
            angular_deg_s: 90.0,
            min_move_s: 0.2,
        }
    }
}

impl MoveLimits {
    /// Whether the limits are usable (all finite and positive).
    pub fn is_valid(&self) -> bool {
        [self.linear_m_s, self.angular_deg_s, self.min_move_s]
            .iter()
            .all(|v| v.is_finite() && *v > 0.0)
    }

    /// The duration of a move from `from` to `to`, seconds.
    pub fn duration_s(&self, from: &Pose, to: &Pose) -> f64 {
        let (dt, da) = from.distance(to);
        let linear = QUINTIC_PEAK * dt / self.linear_m_s;
        let angular = QUINTIC_PEAK * da.to_degrees() / self.angular_deg_s;
        linear.max(angular).max(self.min_move_s)
    }
}

/// One accepted move.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Move {
    /// Global time the flange leaves `from`.
    pub start: Stamp,
    /// Global time the flange rests at `to`.
    pub arrive: Stamp,
    /// Where it starts.
    pub from: Pose,
    /// Where it goes.
    pub to: Pose,
}

impl Move {
    fn pose_at(&self, t: Stamp) -> Pose {
        if t <= self.start {
            return self.from;
        }
        if t >= self.arrive {
            return self.to;
        }
        let x = (t.0 - self.start.0) as f64 / (self.arrive.0 - self.start.0).max(1) as f64;
        let u = x * x * x * (10.0 - 15.0 * x + 6.0 * x * x);
        let p = self.from.translation().lerp(&self.to.translation(), u);
        let q = self.from.rotation().slerp(&self.to.rotation(), u);
        Pose::new(p, q)
    }
}

#[derive(Debug)]
struct State {
    home: Pose,
    moves: VecDeque<Move>,
}

/// A flange trajectory extended at run time; see the [module docs](self).
#[derive(Debug)]
pub struct CommandedMoves {
    limits: MoveLimits,
    state: RwLock<State>,
}

impl CommandedMoves {
    /// A robot resting at `home` until the first command, moving within `limits`.
    pub fn new(home: Pose, limits: MoveLimits) -> CommandedMoves {
        CommandedMoves {
            limits,
            state: RwLock::new(State {
                home,
                moves: VecDeque::new(),
            }),
        }
    }

    /// The speed limits.
    pub fn limits(&self) -> MoveLimits {
        self.limits
    }

    /// Appends a move to `goal`, commanded at global time `now`, and returns it. The move
    /// starts after the previous one ends (moves queue up).
    pub fn command(&self, now: Stamp, goal: Pose) -> Move {
        let mut s = self.state.write().unwrap_or_else(|p| p.into_inner());
        let (from, free_at) = match s.moves.back() {
            Some(m) => (m.to, m.arrive),
            None => (s.home, Stamp(i64::MIN)),
        };
        let start = Stamp((now.0.saturating_add(START_MARGIN_NS)).max(free_at.0));
        let secs = self.limits.duration_s(&from, &goal);
        let arrive = Stamp(start.0.saturating_add((secs * 1e9) as i64));
        let m = Move {
            start,
            arrive,
            from,
            to: goal,
        };
        s.moves.push_back(m);
        while s.moves.len() > 1 && s.moves[0].arrive.0 < start.0.saturating_sub(KEEP_NS) {
            if let Some(old) = s.moves.pop_front() {
                s.home = old.to;
            }
        }
        m
    }

    /// Where the flange rests once every accepted move is done.
    pub fn final_pose(&self) -> Pose {
        let s = self.state.read().unwrap_or_else(|p| p.into_inner());
        s.moves.back().map_or(s.home, |m| m.to)
    }
}

impl Trajectory for CommandedMoves {
    fn pose_at(&self, t: Stamp) -> Pose {
        let s = self.state.read().unwrap_or_else(|p| p.into_inner());
        // The last move that has started by `t` (moves are in time order).
        match s.moves.iter().rev().find(|m| m.start <= t) {
            Some(m) => m.pose_at(t),
            None => s.moves.front().map_or(s.home, |m| m.from),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    fn pose(x: f64, y: f64, z: f64, yaw_deg: f64) -> Pose {
        Pose::new(
            Vector3::new(x, y, z),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()),
        )
    }

    #[test]
    fn moves_respect_the_speed_limits_and_rest_at_the_goal() {
        let limits = MoveLimits::default();
        let r = CommandedMoves::new(pose(0.0, 0.0, 1.0, 0.0), limits);
        let now = Stamp::from_secs_f64(1.0);
        let m = r.command(now, pose(1.0, 0.0, 1.0, 0.0));
        assert_eq!(m.start.0, now.0 + START_MARGIN_NS);
        // 1 m at 0.5 m/s peak: 3.75 s.
        assert!(((m.arrive.0 - m.start.0) as f64 * 1e-9 - 3.75).abs() < 1e-6);
        // Before the start nothing changed; after the arrival it rests at the goal.
        assert_eq!(r.pose_at(now), pose(0.0, 0.0, 1.0, 0.0));
        let (dt, da) = r.pose_at(m.arrive + 1).distance(&m.to);
        assert!(dt < 1e-12 && da < 1e-12);
        // Peak speed within the limit (sampled every 10 ms).
        let mut peak: f64 = 0.0;
        let mut t = m.start;
        while t < m.arrive {
            let a = r.pose_at(t).translation();
            let b = r.pose_at(t + 10_000_000).translation();
            peak = peak.max((b - a).norm() / 0.01);
            t = t + 10_000_000;
        }
        assert!(peak <= limits.linear_m_s * 1.0001 && peak > 0.45, "{peak}");
        // A turn in place is limited by the angular speed: 90 degrees at 90 deg/s peak.
        let turn = r.command(m.arrive, pose(1.0, 0.0, 1.0, 90.0));
        assert!(((turn.arrive.0 - turn.start.0) as f64 * 1e-9 - 1.875).abs() < 1e-6);
    }

    #[test]
    fn moves_queue_and_the_past_never_changes() {
        let r = CommandedMoves::new(pose(0.0, 0.0, 1.0, 0.0), MoveLimits::default());
        let a = r.command(Stamp::from_secs_f64(1.0), pose(0.5, 0.0, 1.0, 0.0));
        let mid = Stamp((a.start.0 + a.arrive.0) / 2);
        let before = r.pose_at(mid);
        // Commanded while the first is still running: it starts when the first ends.
        let b = r.command(mid, pose(0.5, 0.5, 1.0, 0.0));
        assert_eq!(b.start, a.arrive);
        assert_eq!(b.from, a.to);
        assert_eq!(r.pose_at(mid), before);
        assert_eq!(r.final_pose(), pose(0.5, 0.5, 1.0, 0.0));
        // Old moves are forgotten, and lookups of their time give where they ended.
        let mut now = b.arrive;
        for k in 0..100 {
            let m = r.command(now, pose(0.1 * (k % 3) as f64, 0.0, 1.0, 0.0));
            now = m.arrive;
        }
        let len = r.state.read().unwrap().moves.len();
        assert!(len < 100, "{len}");
    }
}
