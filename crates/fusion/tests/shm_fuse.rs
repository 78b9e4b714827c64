//! The fuser fed from real Multi-Buffers (shared-memory segments) through `ShmSource`, with
//! each coupling pattern: range and pose streams written by two writers, fused frames checked
//! against the known motion.

use std::time::Duration;

use nalgebra::{UnitQuaternion, Vector3};
use syncscan_core::wire::{encode, Message, Meta, PoseMsg};
use syncscan_core::{Pose, RangeImage, RangeModel, Stamp, SyncKind};
use syncscan_fusion::{Fuser, FuserConfig, MessageSource, NewestOnly, ShmSource};
use syncscan_shm::{FifoOptions, FifoReader, LatestReader, ReaderOptions, SyncReader, Writer, WriterOptions};

const MS: i64 = 1_000_000;
const RANGE: u32 = 7;
const TRACKER: u32 = 3;

fn topic(name: &str) -> String {
    format!("test-fusion-{}-{name}", std::process::id())
}

fn writer(topic: &str) -> Writer {
    WriterOptions::new(topic)
        .slots(64)
        .capacity(64 * 1024)
        .create()
        .unwrap()
}

fn publish(w: &mut Writer, msg: &Message<'_>, sensor_id: u32, sequence: u64, ms: i64) {
    let meta = Meta {
        sensor_id,
        sequence,
        stamp: Stamp(ms * MS),
        sync: SyncKind::HSynced,
    };
    let mut loan = w.loan().unwrap();
    let n = encode(msg, &meta, loan.buf_mut()).unwrap();
    loan.publish(n, meta.stamp).unwrap();
}

/// The tracker moves along x at 1 m/s; its pose at `ms`.
fn pose_at(ms: i64) -> Pose {
    Pose::new(Vector3::new(ms as f64 / 1000.0, 0.0, 0.0), UnitQuaternion::identity())
}

/// Publishes the tracker's pose at `ms`.
fn publish_pose(w: &mut Writer, sequence: u64, ms: i64) {
    let p = PoseMsg {
        quality: 1.0,
        world_t_local: pose_at(ms),
    };
    publish(w, &Message::Pose(p), TRACKER, sequence, ms);
}

fn model() -> RangeModel {
    RangeModel::Pinhole {
        fx: 2.0,
        fy: 2.0,
        cx: 1.5,
        cy: 1.5,
        z_depth: true,
    }
}

fn config() -> FuserConfig {
    FuserConfig::new(RANGE, model(), TRACKER, Pose::identity())
}

/// Poses every 10 ms from 0 to 200 ms, range frames (4x4, 1 m everywhere) every 33 ms from 5 ms.
fn write_streams(poses: &mut Writer, ranges: &mut Writer) -> usize {
    let img = RangeImage::from_vec(4, 4, vec![1.0; 16]).unwrap();
    let mut frames = 0;
    for (i, ms) in (0..=200).step_by(10).enumerate() {
        publish_pose(poses, i as u64, ms);
    }
    for (i, ms) in (5..190).step_by(33).enumerate() {
        publish(ranges, &Message::RangeImage(img.view()), RANGE, i as u64, ms);
        frames += 1;
    }
    frames
}

fn check_frames(fuser: &mut Fuser) -> usize {
    let mut n = 0;
    while let Some(f) = fuser.poll() {
        let ms = f.stamp.0 / MS;
        let x = f.world_t_sensor.translation().x;
        assert!(
            (x - ms as f64 / 1000.0).abs() < 1e-9,
            "frame at {ms} ms placed at x = {x}"
        );
        assert_eq!(f.points.points.len(), 16);
        // The centre-ish cell (1.5, 1.5) looks straight ahead: z = 1 m, x shifted by the pose.
        let origin = f.points.origin;
        assert!((origin[0] - x).abs() < 1e-9);
        for p in &f.points.points {
            assert!((p[2] - 1.0).abs() < 1e-6);
        }
        n += 1;
    }
    n
}

#[test]
fn fifo_range_and_fifo_pose_fuse_every_frame() {
    let (tp, tr) = (topic("fifo-pose"), topic("fifo-range"));
    let (mut wp, mut wr) = (writer(&tp), writer(&tr));
    let mut poses = ShmSource::new(FifoReader::open(&tp, FifoOptions::default()).unwrap());
    let mut ranges = ShmSource::new(FifoReader::open(&tr, FifoOptions::default()).unwrap());
    let frames = write_streams(&mut wp, &mut wr);
    let mut fuser = Fuser::new(config()).unwrap();
    // Range first: the frames wait for their bracketing poses instead of failing.
    assert_eq!(fuser.pump(&mut ranges).unwrap(), frames);
    assert_eq!(fuser.poll().map(|f| f.stamp), None);
    assert_eq!(fuser.pump(&mut poses).unwrap(), 21);
    fuser.finish();
    assert_eq!(check_frames(&mut fuser), frames);
    assert_eq!(fuser.stats().dropped_total(), 0);
    assert_eq!(poses.undecodable() + ranges.undecodable(), 0);
}

#[test]
fn sync_range_reader_and_bounded_drains() {
    let (tp, tr) = (topic("sync-pose"), topic("sync-range"));
    let (mut wp, mut wr) = (writer(&tp), writer(&tr));
    let mut poses = ShmSource::new(FifoReader::open(&tp, FifoOptions::default()).unwrap()).max_per_drain(5);
    let mut ranges = ShmSource::new(SyncReader::open(&tr, ReaderOptions::default()).unwrap());
    let mut fuser = Fuser::new(config()).unwrap();
    let img = RangeImage::from_vec(4, 4, vec![1.0; 16]).unwrap();
    // A sync reader processes each frame as it arrives: publish, wait, pump, one by one.
    let mut frames = 0;
    for (i, ms) in (0..=200).step_by(10).enumerate() {
        publish_pose(&mut wp, i as u64, ms);
        if ms % 40 == 20 {
            publish(&mut wr, &Message::RangeImage(img.view()), RANGE, frames, ms - 5);
            assert!(ranges.wait(Duration::from_secs(1)).unwrap());
            assert_eq!(fuser.pump(&mut ranges).unwrap(), 1);
            frames += 1;
        }
    }
    // Bounded drains: 21 poses arrive in chunks of at most 5.
    let mut total = 0;
    loop {
        let n = fuser.pump(&mut poses).unwrap();
        assert!(n <= 5);
        if n == 0 {
            break;
        }
        total += n;
    }
    assert_eq!(total, 21);
    fuser.finish();
    assert_eq!(frames, 5);
    assert_eq!(check_frames(&mut fuser), frames as usize);
}

#[test]
fn latest_reader_yields_each_newest_entry_once_and_garbage_is_counted() {
    let t = topic("latest");
    let mut w = writer(&t);
    let mut src = ShmSource::new(NewestOnly::new(
        LatestReader::open(&t, ReaderOptions::default()).unwrap(),
    ));
    let mut seen = Vec::new();
    let mut sink = |h: &syncscan_core::wire::Header, _: &Message<'_>| seen.push(h.meta.sequence);
    assert_eq!(src.drain(&mut sink).unwrap(), 0);
    for i in 0..3 {
        publish_pose(&mut w, i as u64, i);
    }
    // Only the newest of the three, and only once.
    assert_eq!(src.drain(&mut sink).unwrap(), 1);
    assert_eq!(src.drain(&mut sink).unwrap(), 0);
    // Foreign bytes on the topic: counted, skipped, nothing delivered.
    w.publish_bytes(b"not a syncscan wire message", Stamp(0)).unwrap();
    assert_eq!(src.drain(&mut sink).unwrap(), 0);
    assert_eq!(src.undecodable(), 1);
    assert!(!src.wait(Duration::from_millis(20)).unwrap());
    assert_eq!(seen, vec![2]);
}
