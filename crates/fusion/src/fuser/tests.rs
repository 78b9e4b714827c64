//! Scenario tests of the [`Fuser`]: event sequences in, fused frames and drop counts out,
//! through one `check` helper.

use super::*;
use nalgebra::Vector3;
use syncscan_core::wire::{encode_to_buf, Meta};
use syncscan_core::SyncKind;

const MS: i64 = 1_000_000;
const RANGE: u32 = 10;
const TRACKER: u32 = 1;
const ROBOT: u32 = 2;

#[derive(Copy, Clone, Debug)]
enum Ev {
    /// A pose sample of a sensor at a stamp (ms) with translation x.
    Sample(u32, i64, f64),
    /// A range frame at a stamp (ms).
    Range(i64),
    /// The watermark moves to a stamp (ms).
    Advance(i64),
    /// End of the streams.
    Finish,
}

fn meta(ms: i64, seq: u64) -> Meta {
    Meta {
        sensor_id: RANGE,
        sequence: seq,
        stamp: Stamp(ms * MS),
        sync: SyncKind::HSynced,
    }
}

fn model() -> RangeModel {
    RangeModel::Pinhole {
        fx: 1.0,
        fy: 1.0,
        cx: 0.0,
        cy: 0.0,
        z_depth: true,
    }
}

fn config(sources: &[u32]) -> FuserConfig {
    let mut c = FuserConfig::new(RANGE, model(), sources[0], Pose::identity());
    c.pose_sources = sources
        .iter()
        .map(|&id| PoseSource {
            sensor_id: id,
            // The robot's local frame is 1 m above the sensor, so its fused frames are told apart.
            local_t_sensor: if id == ROBOT {
                Pose::new(Vector3::new(0.0, 0.0, 1.0), nalgebra::UnitQuaternion::identity())
            } else {
                Pose::identity()
            },
            track: TrackConfig {
                max_gap_ns: 50 * MS,
                ..TrackConfig::default()
            },
        })
        .collect();
    c.max_delay_ns = 100 * MS;
    c.silence_ns = 60 * MS;
    c.max_pending = 3;
    c
}

/// Runs `events` through a fuser with `sources` and compares the fused frames
/// (stamp ms, pose sensor, world x of the sensor) and the drop counts.
fn check(sources: &[u32], events: &[Ev], fused: &[(i64, u32, f64)], dropped: &[(DropReason, u64)]) {
    let mut f = Fuser::new(config(sources)).unwrap();
    let img = RangeImage::from_vec(1, 1, vec![2.0]).unwrap();
    let mut out = Vec::new();
    for (seq, ev) in events.iter().enumerate() {
        match *ev {
            Ev::Sample(id, ms, x) => {
                f.push_pose(PoseSample {
                    sensor_id: id,
                    stamp: Stamp(ms * MS),
                    quality: 1.0,
                    world_t_local: Pose::new(Vector3::new(x, 0.0, 0.0), nalgebra::UnitQuaternion::identity()),
                });
            }
            Ev::Range(ms) => f.push_range(&meta(ms, seq as u64), img.view()),
            Ev::Advance(ms) => f.advance(Stamp(ms * MS)),
            Ev::Finish => f.finish(),
        }
        while let Some(frame) = f.poll() {
            out.push(frame);
        }
    }
    let got: Vec<(i64, u32, f64)> = out
        .iter()
        .map(|fr| {
            (
                fr.stamp.0 / MS,
                fr.pose_sensor,
                (fr.world_t_local.translation().x * 1e6).round() / 1e6,
            )
        })
        .collect();
    assert_eq!(got, fused, "fused frames for {events:?}");
    let drops: Vec<(DropReason, u64)> = f.stats().drops().collect();
    assert_eq!(drops, dropped, "drops for {events:?}");
    let s = f.stats();
    assert_eq!(s.received, s.fused + s.dropped_total() + f.pending() as u64);
    for fr in &out {
        // The one cell at depth 2 on the optical axis: world point = sensor origin + 2 z.
        let o = fr.points.origin;
        assert_eq!(fr.points.points.len(), 1);
        let p = fr.points.points[0];
        assert!((p[0] as f64 - o[0]).abs() < 1e-6 && (p[2] as f64 - (o[2] + 2.0)).abs() < 1e-6);
        let z = if fr.pose_sensor == ROBOT { 1.0 } else { 0.0 };
        assert!((o[2] - z).abs() < 1e-12);
        assert_eq!(fr.fell_back, fr.pose_sensor != sources[0]);
    }
}

use DropReason::*;
use Ev::*;

#[test]
fn a_frame_before_its_poses_waits_instead_of_failing() {
    // The range frame at 15 ms arrives before the pose at 20 ms: it waits and is fused then.
    check(
        &[TRACKER],
        &[
            Sample(TRACKER, 0, 0.0),
            Sample(TRACKER, 10, 1.0),
            Range(15),
            Sample(TRACKER, 20, 2.0),
        ],
        &[(15, TRACKER, 1.5)],
        &[],
    );
    // A frame with its poses already there is fused at once; exact stamps need no neighbour.
    check(
        &[TRACKER],
        &[Sample(TRACKER, 0, 0.0), Sample(TRACKER, 10, 1.0), Range(5), Range(10)],
        &[(5, TRACKER, 0.5), (10, TRACKER, 1.0)],
        &[],
    );
    // Range frames first (out of order), poses later.
    check(
        &[TRACKER],
        &[
            Range(12),
            Range(4),
            Sample(TRACKER, 0, 0.0),
            Sample(TRACKER, 10, 1.0),
            Sample(TRACKER, 20, 2.0),
        ],
        &[(4, TRACKER, 0.4), (12, TRACKER, 1.2)],
        &[],
    );
}

#[test]
fn the_wait_is_bounded_and_every_drop_is_counted() {
    // The tracker stops at 10 ms; range frames keep the clock going and time the frame out.
    check(
        &[TRACKER],
        &[
            Sample(TRACKER, 0, 0.0),
            Sample(TRACKER, 10, 1.0),
            Range(30),
            Range(100),
            Range(131),
        ],
        &[],
        &[(PoseTimeout, 1)],
    );
    // A timer moves the watermark too.
    check(
        &[TRACKER],
        &[Sample(TRACKER, 10, 1.0), Range(30), Advance(131)],
        &[],
        &[(PoseTimeout, 1)],
    );
    // Too old, a gap, nothing at all, a full queue, and frames left at the end.
    check(
        &[TRACKER],
        &[
            Sample(TRACKER, 100, 1.0),
            Range(50),
            Sample(TRACKER, 200, 2.0),
            Range(150),
            Range(210),
            Range(211),
            Range(212),
            Range(213),
            Finish,
        ],
        &[],
        &[(PoseTooOld, 1), (PoseGap, 1), (QueueFull, 1), (EndOfStream, 3)],
    );
    check(&[TRACKER], &[Range(0), Advance(101)], &[], &[(NoPose, 1)]);
    // A frame still waiting at the end is counted, not lost silently.
    check(
        &[TRACKER],
        &[Range(5), Sample(TRACKER, 0, 0.0), Finish],
        &[],
        &[(EndOfStream, 1)],
    );
}

#[test]
fn a_second_pose_sensor_takes_over_when_the_first_goes_silent() {
    check(
        &[TRACKER, ROBOT],
        &[
            Sample(TRACKER, 0, 0.0),
            Sample(ROBOT, 0, 10.0),
            Sample(TRACKER, 10, 1.0),
            Sample(ROBOT, 10, 11.0),
            // Both can: the tracker is preferred.
            Range(5),
            // The robot is ahead but the tracker is live: the frame waits for the tracker.
            Sample(ROBOT, 20, 12.0),
            Range(15),
            Sample(TRACKER, 20, 2.0),
            // The tracker goes silent after 20 ms; the robot goes on.
            Sample(ROBOT, 30, 13.0),
            Sample(ROBOT, 60, 16.0),
            Sample(ROBOT, 90, 19.0),
            // 85 ms: the tracker's newest (20 ms) is 70 ms behind the watermark (silent).
            Range(85),
            // The tracker comes back and is preferred again.
            Sample(TRACKER, 95, 9.5),
            Sample(TRACKER, 100, 10.0),
            Sample(ROBOT, 100, 20.0),
            Range(97),
        ],
        &[
            (5, TRACKER, 0.5),
            (15, TRACKER, 1.5),
            (85, ROBOT, 18.5),
            (97, TRACKER, 9.7),
        ],
        &[],
    );
    // With the tracker empty from the start, the robot fuses at once.
    check(
        &[TRACKER, ROBOT],
        &[Sample(ROBOT, 0, 0.0), Sample(ROBOT, 10, 1.0), Range(5)],
        &[(5, ROBOT, 0.5)],
        &[],
    );
}

#[test]
fn messages_are_routed_from_a_source() {
    let mut f = Fuser::new(config(&[TRACKER])).unwrap();
    let mut src = LocalSource::new();
    let img = RangeImage::from_vec(1, 2, vec![1.0, f32::NAN]).unwrap();
    for (ms, x) in [(0, 0.0), (10, 1.0)] {
        let s = PoseSample {
            sensor_id: TRACKER,
            stamp: Stamp(ms * MS),
            quality: 1.0,
            world_t_local: Pose::new(Vector3::new(x, 0.0, 0.0), nalgebra::UnitQuaternion::identity()),
        };
        let (m, msg) = s.to_message(ms as u64, SyncKind::SSynced);
        src.push(encode_to_buf(&msg, &m).unwrap());
    }
    src.push(encode_to_buf(&Message::RangeImage(img.view()), &meta(5, 0)).unwrap());
    let mut other = meta(5, 1);
    other.sensor_id = 99;
    src.push(encode_to_buf(&Message::RangeImage(img.view()), &other).unwrap());
    src.push(syncscan_core::wire::AlignedBuf::from_bytes(
        b"not a message at all, 48 bytes long at least..",
    ));
    assert_eq!(f.pump(&mut src), Ok(4));
    assert_eq!(src.undecodable(), 1);
    let frame = f.poll().unwrap();
    assert_eq!((frame.stamp, frame.points.points.len()), (Stamp(5 * MS), 1));
    assert!(f.poll().is_none());
    // Recycled buffers are reused and give the same result.
    let first = frame.clone();
    f.recycle(frame);
    src.push(encode_to_buf(&Message::RangeImage(img.view()), &meta(5, 2)).unwrap());
    f.pump(&mut src).unwrap();
    let again = f.poll().unwrap();
    assert_eq!(again.points, first.points);
    let bits = |i: &RangeImage| i.data().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&again.image), bits(&first.image));
    assert_eq!(f.stats().received, 2);
}

#[test]
fn bad_configurations_are_refused() {
    let mut c = config(&[TRACKER]);
    c.pose_sources.clear();
    assert_eq!(Fuser::new(c).unwrap_err(), ConfigError::NoPoseSource);
    assert!(matches!(
        Fuser::new(config(&[TRACKER, TRACKER])),
        Err(ConfigError::DuplicatePoseSource { .. })
    ));
    let mut c = config(&[TRACKER]);
    c.max_delay_ns = 0;
    assert!(Fuser::new(c).is_err());
    let mut c = config(&[TRACKER]);
    c.model = RangeModel::Pinhole {
        fx: 0.0,
        fy: 1.0,
        cx: 0.0,
        cy: 0.0,
        z_depth: true,
    };
    assert!(matches!(Fuser::new(c), Err(ConfigError::Model(_))));
}
