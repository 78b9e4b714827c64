//! The commanded robot (issue #17): goals through a Multi-Buffer, answers on the status topic,
//! moves on the world's trajectory, and the `sim_robot` driver publishing the flange there.

use std::sync::Arc;

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{self, AlignedBuf, Message, Meta};
use syncscan_core::{Pose, Stamp, SyncKind};
use syncscan_sensors::bridge::goals::{encode_goal, status_topic, GoalLink, GoalStatus, Workspace};
use syncscan_sensors::bridge::{drivers, DriverArgs};
use syncscan_sensors::sim::{CommandedMoves, Motion, MoveLimits, Pace, SimWorld, Trajectory};
use syncscan_shm::{LatestReader, ReaderOptions, Writer, WriterOptions};
use syncscan_testdata::SegmentGuard;

fn flange(x: f64, y: f64, z: f64) -> Pose {
    Pose::new(Vector3::new(x, y, z), UnitQuaternion::from_euler_angles(-2.0, 0.1, 0.3))
}

fn publish_goal(w: &mut Writer, id: u64, pose: &Pose, now: Stamp) {
    let mut loan = w.loan().unwrap();
    let n = encode_goal(id, pose, now, loan.buf_mut()).unwrap();
    loan.publish(n, now).unwrap();
}

fn statuses(r: &mut LatestReader) -> Option<GoalStatus> {
    r.latest().unwrap().map(|l| GoalStatus::decode(l.bytes()).unwrap())
}

#[test]
fn the_robot_reaches_each_goal_and_refuses_bad_ones() {
    let prefix = format!("test-robot-goals-{}", std::process::id());
    let _guard = SegmentGuard::new([prefix.clone()]);
    let topic = format!("{prefix}.goal");
    let home = flange(0.0, -0.6, 1.5);
    let robot = Arc::new(CommandedMoves::new(home, MoveLimits::default()));
    let mut link = GoalLink::open(&topic, Workspace::default(), robot.clone()).unwrap();
    let mut goals = WriterOptions::new(topic.as_str())
        .slots(8)
        .capacity(512)
        .create()
        .unwrap();
    let mut status = LatestReader::open(&status_topic(&topic), ReaderOptions::default()).unwrap();

    // Nothing published yet: no answer.
    let mut now = Stamp::from_secs_f64(1.0);
    assert!(link.poll(now).is_none());

    // Goals inside the workspace are accepted; at the arrival the flange is at the goal.
    let targets = [flange(0.5, 0.0, 1.2), flange(-0.4, 0.2, 0.9), flange(0.0, -0.3, 1.7)];
    for (id, goal) in targets.iter().enumerate() {
        publish_goal(&mut goals, id as u64, goal, now);
        let s = link.poll(now).expect("an answer");
        assert_eq!(s, statuses(&mut status).unwrap(), "the answer is on the status topic");
        assert_eq!(
            (s.goal, s.state.as_str(), s.error.as_deref()),
            (id as u64, "accepted", None)
        );
        let (start, arrive) = (Stamp(s.start_ns.unwrap()), Stamp(s.arrive_ns.unwrap()));
        assert!(start > now && arrive > start);
        // The stated bound: 1 mm and 0.1 degrees at the arrival (exact here, no noise).
        let (dt, da) = robot.pose_at(arrive).distance(goal);
        assert!(dt < 1e-3 && da.to_degrees() < 0.1, "{dt} m {da} rad");
        // Moving in between: the flange is neither at the start nor at the goal.
        let mid = robot.pose_at(Stamp((start.0 + arrive.0) / 2));
        assert!(mid.distance(goal).0 > 0.01);
        now = arrive + 100_000_000;
    }
    // Polling again without a new goal gives no second answer.
    assert!(link.poll(now).is_none());

    // Outside the reach: refused with the reason, the robot stays where it is.
    let before = robot.final_pose();
    publish_goal(&mut goals, 10, &flange(0.0, 1.5, 0.9), now);
    let s = link.poll(now).unwrap();
    assert_eq!(s.state, "refused");
    let msg = s.error.unwrap();
    assert!(
        msg.contains("goal 10 refused") && msg.contains("outside the reach"),
        "{msg}"
    );
    assert_eq!(robot.final_pose(), before);
    // Too low: refused naming the heights.
    publish_goal(&mut goals, 11, &flange(0.0, -0.5, 0.05), now);
    let s = link.poll(now).unwrap();
    assert!(s.error.unwrap().contains("outside the heights"));

    // A goal with NaNs: a clear error, counted, and the next goal still works.
    let nan = Pose::new(Vector3::new(f64::NAN, 0.0, 1.0), UnitQuaternion::identity());
    publish_goal(&mut goals, 12, &nan, now);
    let s = link.poll(now).unwrap();
    assert_eq!(s.state, "error");
    let msg = s.error.unwrap();
    assert!(msg.contains("does not decode") && msg.contains("finite"), "{msg}");
    assert_eq!(robot.final_pose(), before);
    // Not a pose at all.
    {
        let meta = Meta {
            sensor_id: 0,
            sequence: 13,
            stamp: now,
            sync: SyncKind::Unsynced,
        };
        let mut loan = goals.loan().unwrap();
        let n = wire::encode(&Message::Bytes(b"go left"), &meta, loan.buf_mut()).unwrap();
        loan.publish(n, now).unwrap();
    }
    let s = link.poll(now).unwrap();
    assert_eq!((s.goal, s.state.as_str()), (13, "error"));
    assert!(s.error.unwrap().contains("not a pose"));
    // Truncated garbage.
    goals.publish_bytes(&[1, 2, 3], now).unwrap();
    assert_eq!(link.poll(now).unwrap().state, "error");

    let ok = flange(0.2, 0.1, 1.0);
    publish_goal(&mut goals, 14, &ok, now);
    let s = link.poll(now).unwrap();
    assert_eq!(s.state, "accepted");
    // The goal went through the wire (matrix to quaternion): equal to rounding.
    let (dt, da) = robot.pose_at(Stamp(s.arrive_ns.unwrap())).distance(&ok);
    assert!(dt < 1e-12 && da < 1e-9, "{dt} {da}");

    // Two goals before the robot looks: the newest wins, the other is counted as skipped.
    publish_goal(&mut goals, 15, &flange(0.1, 0.1, 1.0), now);
    publish_goal(&mut goals, 16, &flange(0.1, 0.2, 1.0), now);
    assert_eq!(link.poll(now).unwrap().goal, 16);
    let c = link.counts();
    assert_eq!((c.accepted, c.refused, c.errors, c.skipped), (5, 2, 3, 1));
}

#[test]
fn the_commanded_driver_needs_a_commanded_world_and_publishes_the_flange() {
    let params = serde_json::json!({ "goal": "goal" });
    // A world whose robot follows fixed moves cannot take goals.
    let fixed = Arc::new(SimWorld::builtin("workcell", Motion::Robot, 1).unwrap());
    let err = drivers::create(
        "sim_robot",
        &DriverArgs {
            id: 1,
            params: &params,
            world: Some(&fixed),
            prefix: None,
        },
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("commanded"), "{err}");
    // Bad limits are named.
    let world = Arc::new(SimWorld::builtin("workcell", Motion::Commanded, 1).unwrap());
    let bad = serde_json::json!({ "goal": "goal", "limits": { "linear_m_s": -1.0 } });
    let err = drivers::create(
        "sim_robot",
        &DriverArgs {
            id: 1,
            params: &bad,
            world: Some(&world),
            prefix: None,
        },
    )
    .err()
    .expect("refused");
    assert!(err.to_string().contains("limits"), "{err}");

    // Outside a run (no prefix) it builds (a pipeline checks it so) but cannot open.
    let mut clock = syncscan_core::Clock::new(Pace::Virtual);
    let mut d = drivers::create(
        "sim_robot",
        &DriverArgs {
            id: 1,
            params: &params,
            world: Some(&world),
            prefix: None,
        },
    )
    .unwrap();
    assert!(d.open(&mut clock).unwrap_err().to_string().contains("prefix"));

    // In a run: a goal moves the world's robot, and the driver's samples follow it.
    let prefix = format!("test-robot-driver-{}", std::process::id());
    let _guard = SegmentGuard::new([prefix.clone()]);
    let mut d = drivers::create(
        "sim_robot",
        &DriverArgs {
            id: 1,
            params: &params,
            world: Some(&world),
            prefix: Some(&prefix),
        },
    )
    .unwrap();
    d.open(&mut clock).unwrap();
    let topic = format!("{prefix}.goal");
    let mut goals = WriterOptions::new(topic.as_str())
        .slots(8)
        .capacity(512)
        .create()
        .unwrap();
    let mut status = LatestReader::open(&status_topic(&topic), ReaderOptions::default()).unwrap();
    let goal = flange(0.3, -0.2, 1.1);
    publish_goal(&mut goals, 0, &goal, clock.now());
    let mut buf = AlignedBuf::zeroed(1024);
    let mut answer = None;
    let mut last = None;
    // Read samples (virtual time) until well after the arrival.
    for seq in 0..5000u64 {
        let r = d.read(&mut clock).unwrap().unwrap();
        if answer.is_none() {
            answer = statuses(&mut status);
        }
        let Some(stamp) = d.stamp(&r) else { continue };
        let meta = Meta {
            sensor_id: 1,
            sequence: seq,
            stamp,
            sync: SyncKind::SSynced,
        };
        let n = d.encode(&meta, buf.as_mut_slice()).unwrap();
        if let (_, Message::Pose(p)) = wire::decode(&buf.as_slice()[..n]).unwrap() {
            last = Some((stamp, p.world_t_local));
        }
        if let Some(a) = &answer {
            if stamp.0 > a.arrive_ns.unwrap() + 200_000_000 {
                break;
            }
        }
    }
    let a = answer.expect("the driver answered the goal");
    assert_eq!(a.state, "accepted");
    let (stamp, pose) = last.unwrap();
    assert!(stamp.0 > a.arrive_ns.unwrap());
    // Measured with the arm's repeatability (0.02 mm, 0.005 degrees): within the bound.
    let (dt, da) = pose.distance(&goal);
    assert!(dt < 1e-3 && da.to_degrees() < 0.1, "{dt} m, {} deg", da.to_degrees());
    assert_eq!(d.rejected(), 0);
}
