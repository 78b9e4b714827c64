//! The robot's side of closed-loop motion: goals in, a status per goal out, moves on a
//! [`CommandedMoves`] trajectory.
//!
//! A planner (the explore node, another process) publishes each goal as a wire `Pose`
//! message on the goal topic (`<prefix>.<goal>`): `world_T_flange`, its header's `sequence`
//! the goal's id. The robot ([`GoalLink`], polled by the `sim_robot` driver at its sample rate)
//! takes the newest goal, checks it and answers on the status topic `<prefix>.<goal>.status`
//! ([`status_topic`]) with one wire `Bytes` message holding a JSON [`GoalStatus`]:
//! - a goal that does not decode (a non-finite pose, a matrix that is not a rotation, a
//!   truncated message) is answered `error` and counted in [`GoalCounts::errors`];
//! - a goal whose flange position lies outside the robot's [`Workspace`] is answered
//!   `refused` with the reason and counted in [`GoalCounts::refused`]; the robot stays;
//! - any other goal is `accepted`: a move on the trajectory (see [`CommandedMoves`] for the
//!   motion and speed limits), with its start and arrival times in the status, so the planner
//!   knows when the flange will rest at the goal.
//!
//! Goals superseded before the robot looked (the goal stream is read with the latest pattern)
//! are counted in [`GoalCounts::skipped`]. Nothing on the goal topic can stop the robot: every
//! bad entry is an answer and a count.

use std::sync::Arc;

use syncscan_core::wire::{self, AlignedBuf, Message, Meta};
use syncscan_core::{Pose, Stamp, SyncKind};
use syncscan_shm::{LatestReader, ReaderOptions, Writer, WriterOptions};

use crate::sim::CommandedMoves;

/// The status topic of a goal topic.
pub fn status_topic(goal_topic: &str) -> String {
    format!("{goal_topic}.status")
}

/// The reachable workspace of the flange's origin: a spherical shell around the shoulder,
/// between two heights.
#[derive(Copy, Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct Workspace {
    /// The shoulder (world), m.
    pub shoulder: [f64; 3],
    /// Least distance of the flange from the shoulder, m.
    pub min_reach: f64,
    /// Largest distance of the flange from the shoulder, m.
    pub max_reach: f64,
    /// Lowest flange height, m.
    pub min_z: f64,
    /// Highest flange height, m.
    pub max_z: f64,
}

impl Default for Workspace {
    /// The work cell's arm: the shoulder 0.9 m up at the cell's front edge, 0.2 to 1.3 m of
    /// reach, flange heights 0.2 to 2.0 m (a margin around the planner's candidate region).
    fn default() -> Self {
        Workspace {
            shoulder: [0.0, -0.9, 0.9],
            min_reach: 0.2,
            max_reach: 1.3,
            min_z: 0.2,
            max_z: 2.0,
        }
    }
}

impl Workspace {
    /// Whether the limits are usable.
    pub fn is_valid(&self) -> bool {
        let all = [self.min_reach, self.max_reach, self.min_z, self.max_z];
        all.iter().chain(self.shoulder.iter()).all(|v| v.is_finite())
            && 0.0 <= self.min_reach
            && self.min_reach < self.max_reach
            && self.min_z < self.max_z
    }

    /// `None` when `p` is reachable, else why not.
    pub fn check(&self, p: [f64; 3]) -> Option<String> {
        let d =
            ((p[0] - self.shoulder[0]).powi(2) + (p[1] - self.shoulder[1]).powi(2) + (p[2] - self.shoulder[2]).powi(2))
                .sqrt();
        let at = format!("flange position ({:.3}, {:.3}, {:.3}) m", p[0], p[1], p[2]);
        if d < self.min_reach || d > self.max_reach {
            return Some(format!(
                "{at} is {d:.3} m from the shoulder, outside the reach [{}, {}] m",
                self.min_reach, self.max_reach
            ));
        }
        if p[2] < self.min_z || p[2] > self.max_z {
            return Some(format!(
                "{at} is outside the heights [{}, {}] m",
                self.min_z, self.max_z
            ));
        }
        None
    }
}

/// What the robot answers to one goal (the JSON of a status entry).
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct GoalStatus {
    /// The goal's id (its header's `sequence`).
    pub goal: u64,
    /// `accepted`, `refused` (outside the workspace) or `error` (the goal did not decode).
    pub state: String,
    /// Why it was refused or what was wrong; `None` when accepted.
    pub error: Option<String>,
    /// Global time the move starts, ns (accepted only).
    pub start_ns: Option<i64>,
    /// Global time the flange rests at the goal, ns (accepted only).
    pub arrive_ns: Option<i64>,
}

impl GoalStatus {
    /// Parses a status entry (a wire `Bytes` message).
    pub fn decode(entry: &[u8]) -> Result<GoalStatus, String> {
        let buf = AlignedBuf::from_bytes(entry);
        match wire::decode(buf.as_slice()) {
            Ok((_, Message::Bytes(b))) => serde_json::from_slice(b).map_err(|e| format!("goal status: {e}")),
            Ok((h, _)) => Err(format!("goal status: a {} message, not bytes", h.msg_type.name())),
            Err(e) => Err(format!("goal status: {e}")),
        }
    }
}

/// Counts of a [`GoalLink`].
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct GoalCounts {
    /// Goals accepted (moves made).
    pub accepted: u64,
    /// Goals outside the workspace.
    pub refused: u64,
    /// Goal entries that did not decode.
    pub errors: u64,
    /// Goals superseded before the robot read them.
    pub skipped: u64,
}

/// How often to retry attaching to a goal topic that does not exist yet, ns.
const ATTACH_RETRY_NS: i64 = 100_000_000;

/// The robot's goal reader and status writer; see the [module docs](self).
pub struct GoalLink {
    goal_topic: String,
    reader: Option<LatestReader>,
    next_attach: Stamp,
    status: Writer,
    status_seq: u64,
    last_goal: Option<u64>,
    workspace: Workspace,
    robot: Arc<CommandedMoves>,
    counts: GoalCounts,
}

impl std::fmt::Debug for GoalLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GoalLink")
            .field("goal_topic", &self.goal_topic)
            .field("counts", &self.counts)
            .finish()
    }
}

/// Bytes of a status slot.
const STATUS_CAPACITY: usize = 1024;

impl GoalLink {
    /// Creates the status topic of `goal_topic` and drives `robot` from the goals (the goal
    /// topic may appear later: it is looked for on every [`GoalLink::poll`]).
    pub fn open(goal_topic: &str, workspace: Workspace, robot: Arc<CommandedMoves>) -> Result<GoalLink, String> {
        let topic = status_topic(goal_topic);
        let status = WriterOptions::new(topic.as_str())
            .slots(16)
            .capacity(STATUS_CAPACITY)
            .create()
            .map_err(|e| format!("goal status topic {topic:?}: {e}"))?;
        Ok(GoalLink {
            goal_topic: goal_topic.to_string(),
            reader: None,
            next_attach: Stamp(i64::MIN),
            status,
            status_seq: 0,
            last_goal: None,
            workspace,
            robot,
            counts: GoalCounts::default(),
        })
    }

    /// The counts so far.
    pub fn counts(&self) -> GoalCounts {
        self.counts
    }

    /// Takes the newest goal if it is new, answers it and commands the move; `now` is the
    /// global time. Returns the status it published, if any.
    pub fn poll(&mut self, now: Stamp) -> Option<GoalStatus> {
        if self.reader.is_none() {
            if now < self.next_attach {
                return None;
            }
            self.next_attach = Stamp(now.0.saturating_add(ATTACH_RETRY_NS));
            match LatestReader::open(&self.goal_topic, ReaderOptions::default()) {
                Ok(r) => self.reader = Some(r),
                Err(e) => {
                    tracing::debug!("goal topic {:?} not attached yet: {e}", self.goal_topic);
                    return None;
                }
            }
        }
        let reader = self.reader.as_mut()?;
        let (seq, bytes) = match reader.latest() {
            Ok(Some(l)) if self.last_goal != Some(l.seq()) => (l.seq(), AlignedBuf::from_bytes(l.bytes())),
            Ok(_) => return None,
            Err(e) => {
                tracing::warn!("goal topic {:?}: {e}; reattaching", self.goal_topic);
                self.reader = None;
                return None;
            }
        };
        if let Some(prev) = self.last_goal {
            self.counts.skipped += seq.saturating_sub(prev + 1);
        }
        self.last_goal = Some(seq);
        let status = self.answer(seq, bytes.as_slice(), now);
        if let Err(e) = self.publish(&status, now) {
            tracing::warn!("goal status of {:?}: {e}", self.goal_topic);
        }
        Some(status)
    }

    fn answer(&mut self, entry_seq: u64, bytes: &[u8], now: Stamp) -> GoalStatus {
        let mut status = GoalStatus {
            goal: entry_seq,
            state: "error".into(),
            error: None,
            start_ns: None,
            arrive_ns: None,
        };
        let goal: Pose = match wire::decode(bytes) {
            Ok((h, Message::Pose(p))) => {
                status.goal = h.meta.sequence;
                p.world_t_local
            }
            Ok((h, _)) => {
                self.counts.errors += 1;
                status.goal = h.meta.sequence;
                status.error = Some(format!("goal is a {} message, not a pose", h.msg_type.name()));
                tracing::warn!(
                    "goal topic {:?}: {}",
                    self.goal_topic,
                    status.error.as_deref().unwrap_or("")
                );
                return status;
            }
            Err(e) => {
                self.counts.errors += 1;
                status.error = Some(format!("goal entry {entry_seq} does not decode: {e}"));
                tracing::warn!(
                    "goal topic {:?}: {}",
                    self.goal_topic,
                    status.error.as_deref().unwrap_or("")
                );
                return status;
            }
        };
        let t = goal.translation();
        if let Some(why) = self.workspace.check([t.x, t.y, t.z]) {
            self.counts.refused += 1;
            status.state = "refused".into();
            status.error = Some(format!("goal {} refused: {why}", status.goal));
            tracing::warn!("{}", status.error.as_deref().unwrap_or(""));
            return status;
        }
        let m = self.robot.command(now, goal);
        self.counts.accepted += 1;
        status.state = "accepted".into();
        status.start_ns = Some(m.start.0);
        status.arrive_ns = Some(m.arrive.0);
        status
    }

    fn publish(&mut self, status: &GoalStatus, now: Stamp) -> Result<(), String> {
        let json = serde_json::to_vec(status).map_err(|e| e.to_string())?;
        let meta = Meta {
            sensor_id: 0,
            sequence: self.status_seq,
            stamp: now,
            sync: SyncKind::Unsynced,
        };
        let mut loan = self.status.loan().map_err(|e| e.to_string())?;
        let n = wire::encode(&Message::Bytes(&json), &meta, loan.buf_mut()).map_err(|e| e.to_string())?;
        loan.publish(n, now).map_err(|e| e.to_string())?;
        self.status_seq += 1;
        Ok(())
    }
}

/// Encodes a goal (`world_T_flange`, id `goal`, commanded at `now`) for the goal topic.
pub fn encode_goal(goal: u64, world_t_flange: &Pose, now: Stamp, out: &mut [u8]) -> Result<usize, wire::EncodeError> {
    let meta = Meta {
        sensor_id: 0,
        sequence: goal,
        stamp: now,
        sync: SyncKind::Unsynced,
    };
    wire::encode(
        &Message::Pose(wire::PoseMsg {
            quality: 1.0,
            world_t_local: *world_t_flange,
        }),
        &meta,
        out,
    )
}
