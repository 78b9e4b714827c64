//! `rosbag play` end to end: an MCAP bag written here (LaserScan, depth Image + CameraInfo,
//! colour Image, PointCloud2, PoseStamped, /tf + /tf_static, VelodyneScan, Imu) played into
//! memory and into Multi-Buffers read back by fifo readers: every entry decodes to the values of
//! the bag, tf chains are composed, a cloud's intensity is kept, Imu becomes typed entries,
//! stamps follow the chosen mode.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Duration;

use syncscan_core::wire::{decode, Message};
use syncscan_core::{RangeModel, SensorKind, SensorModel};
use syncscan_rosbag::msg::*;
use syncscan_rosbag::Bag;
use syncscan_sensors::ros::{PlayOptions, PlaySink, Player, StampMode};

const T0: i64 = 1_700_000_000_000_000_000;
const SKEW: i64 = 250_000_000; // header stamps are 0.25 s behind the record clock

fn hdr(k: i64, frame: &str) -> Header<'_> {
    Header {
        seq: 0,
        stamp: Time::from_nanos(T0 + k * 50_000_000 - SKEW),
        frame_id: Cow::Borrowed(frame),
    }
}

fn q_id() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

fn tf(parent: &str, child: &str, k: i64, x: f64) -> TransformStamped<'static> {
    TransformStamped {
        header: Header {
            seq: 0,
            stamp: Time::from_nanos(T0 + k * 50_000_000 - SKEW),
            frame_id: Cow::Owned(parent.into()),
        },
        child_frame_id: Cow::Owned(child.into()),
        transform: Transform {
            translation: Vector3 { x, y: 0.0, z: 0.0 },
            rotation: q_id(),
        },
    }
}

/// A VLP-16 data packet: 12 blocks at azimuths `az0 + 40 * b` (centidegrees), every channel at
/// `dist` (2 mm units).
fn vlp16_packet(az0: u16, dist: u16) -> Vec<u8> {
    let mut p = Vec::with_capacity(1206);
    for b in 0..12u16 {
        p.extend_from_slice(&[0xff, 0xee]);
        p.extend_from_slice(&((az0 + 40 * b) % 36000).to_le_bytes());
        for _ in 0..32 {
            p.extend_from_slice(&dist.to_le_bytes());
            p.push(100);
        }
    }
    p.extend_from_slice(&123_456u32.to_le_bytes());
    p.extend_from_slice(&[0x37, 0x22]);
    assert_eq!(p.len(), 1206);
    p
}

fn write_bag(path: &Path) -> Vec<(&'static str, &'static str, i64, Vec<u8>)> {
    let mut msgs: Vec<(&str, &str, i64, Vec<u8>)> = Vec::new();
    let cdr = Encoding::Cdr;
    msgs.push((
        "/tf_static",
        TfMessage::TYPE,
        0,
        TfMessage {
            transforms: vec![tf("base", "laser", 0, 0.5)],
        }
        .encode(cdr),
    ));
    msgs.push((
        "/camera/camera_info",
        CameraInfo::TYPE,
        0,
        CameraInfo {
            header: hdr(0, "cam"),
            height: 2,
            width: 3,
            k: [100.0, 0.0, 1.0, 0.0, 100.0, 0.5, 0.0, 0.0, 1.0],
            ..Default::default()
        }
        .encode(cdr),
    ));
    for k in 1..=5i64 {
        let ranges = vec![1.0 + k as f32, 0.01, f32::INFINITY, 2.5, 50.0];
        msgs.push((
            "/scan",
            LaserScan::TYPE,
            k,
            LaserScan {
                header: hdr(k, "laser"),
                angle_min: -0.5,
                angle_max: 0.5,
                angle_increment: 0.25,
                range_min: 0.1,
                range_max: 30.0,
                ranges,
                ..Default::default()
            }
            .encode(cdr),
        ));
        msgs.push((
            "/tf",
            TfMessage::TYPE,
            k,
            TfMessage {
                transforms: vec![tf("odom", "base", k, k as f64)],
            }
            .encode(cdr),
        ));
        msgs.push((
            "/pose",
            PoseStamped::TYPE,
            k,
            PoseStamped {
                header: hdr(k, "map"),
                pose: syncscan_rosbag::msg::Pose {
                    position: Point {
                        x: k as f64,
                        y: 2.0,
                        z: 3.0,
                    },
                    orientation: q_id(),
                },
            }
            .encode(cdr),
        ));
        let depth_mm: [u16; 6] = [1000, 0, 1500, 2000, 2500, k as u16 * 100];
        msgs.push((
            "/camera/depth",
            Image::TYPE,
            k,
            Image {
                header: hdr(k, "cam"),
                height: 2,
                width: 3,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: 8, // padded rows
                data: Cow::Owned(
                    depth_mm
                        .chunks(3)
                        .flat_map(|r| r.iter().flat_map(|v| v.to_le_bytes()).chain([0, 0]))
                        .collect(),
                ),
            }
            .encode(cdr),
        ));
        let pts: Vec<u8> = (0..4)
            .flat_map(|i| [i as f32, k as f32, if i == 3 { f32::NAN } else { 1.0 }, 7.0 + i as f32])
            .flat_map(f32::to_le_bytes)
            .collect();
        msgs.push((
            "/points",
            PointCloud2::TYPE,
            k,
            PointCloud2 {
                header: hdr(k, "lidar"),
                height: 1,
                width: 4,
                fields: ["x", "y", "z", "intensity"]
                    .iter()
                    .enumerate()
                    .map(|(j, n)| PointField {
                        name: Cow::Borrowed(n),
                        offset: 4 * j as u32,
                        datatype: PointField::FLOAT32,
                        count: 1,
                    })
                    .collect(),
                is_bigendian: false,
                point_step: 16,
                row_step: 64,
                data: Cow::Owned(pts),
                is_dense: false,
            }
            .encode(cdr),
        ));
        msgs.push((
            "/imu",
            Imu::TYPE,
            k,
            Imu {
                header: hdr(k, "imu"),
                orientation: q_id(),
                angular_velocity: Vector3 {
                    x: 0.1 * k as f64,
                    y: 0.0,
                    z: -1.0,
                },
                linear_acceleration: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 9.81,
                },
                orientation_covariance: [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ..Default::default()
            }
            .encode(cdr),
        ));
    }
    for k in [2i64, 4] {
        msgs.push((
            "/velodyne_packets",
            VelodyneScan::TYPE,
            k,
            VelodyneScan {
                header: hdr(k, "velodyne"),
                packets: (0..3)
                    .map(|i| VelodynePacket {
                        stamp: Time::from_nanos(T0),
                        data: Cow::Owned(vlp16_packet(i * 480, 1000)),
                    })
                    .collect(),
            }
            .encode(cdr),
        ));
    }
    let f = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .create(f)
        .unwrap();
    let mut chans = std::collections::HashMap::new();
    for (i, (topic, ty, k, data)) in msgs.iter().enumerate() {
        let ch = *chans.entry(*topic).or_insert_with(|| {
            let def = defs::full_definition(ty).unwrap();
            let s = w.add_schema(ty, "ros2msg", def.as_bytes()).unwrap();
            w.add_channel(s, topic, "cdr", &Default::default()).unwrap()
        });
        let t = (T0 + k * 50_000_000 + i as i64) as u64;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            },
            data,
        )
        .unwrap();
    }
    w.finish().unwrap();
    msgs
}

struct Tmp(PathBuf);
impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn bag_file(name: &str) -> Tmp {
    let p = std::env::temp_dir().join(format!("test-rosbag-play-{name}-{}.mcap", std::process::id()));
    write_bag(&p);
    Tmp(p)
}

fn opts(sink: PlaySink, stamps: StampMode) -> PlayOptions {
    PlayOptions {
        rate: None,
        stamps,
        parent: Some("odom".into()),
        child: Some("laser".into()),
        velodyne_columns: 360,
        sink,
        ..Default::default()
    }
}

#[test]
fn every_mapped_type_plays_into_memory_with_the_bags_values() {
    let f = bag_file("mem");
    let bag = Bag::open(&f.0).unwrap();
    let player = Player::open(&bag, opts(PlaySink::Memory, StampMode::Header)).unwrap();
    let (reports, err) = player.run(None);
    assert!(err.is_none(), "{err:?}");
    let r = |t: &str| {
        reports
            .iter()
            .find(|r| r.topic == t)
            .unwrap_or_else(|| panic!("{t}: {reports:?}"))
    };

    let scan = r("/scan");
    assert_eq!(
        (scan.kind, scan.messages, scan.published, scan.skipped),
        ("range", 5, 5, 0)
    );
    assert_eq!(scan.points, 5 * 2, "1+k and 2.5 are valid; 0.01, inf and 50 are not");
    let info = scan.info.as_ref().unwrap();
    assert_eq!(info.kind, SensorKind::Range);
    assert_eq!(
        info.model,
        SensorModel::Range {
            nu: 1,
            nv: 5,
            model: RangeModel::Polar {
                angle0: -0.5,
                step: 0.25
            }
        }
    );
    for (k, e) in scan.kept.iter().enumerate() {
        let (h, m) = decode(e.as_slice()).unwrap();
        assert_eq!(
            h.meta.stamp.0,
            T0 + (k as i64 + 1) * 50_000_000 - SKEW,
            "header stamps as is"
        );
        let Message::RangeImage(img) = m else { panic!() };
        let d = img.data();
        assert_eq!(d[0], 2.0 + k as f32);
        assert!(d[1].is_nan() && d[2].is_nan() && d[4].is_nan());
        assert_eq!(d[3], 2.5);
    }

    let depth = r("/camera/depth");
    assert_eq!((depth.kind, depth.published), ("range", 5));
    let SensorModel::Range {
        nu: 2,
        nv: 3,
        model:
            RangeModel::Pinhole {
                fx,
                cx,
                cy,
                z_depth: true,
                ..
            },
    } = depth.info.as_ref().unwrap().model
    else {
        panic!("{:?}", depth.info)
    };
    assert_eq!((fx, cx, cy), (100.0, 1.0, 0.5));
    let (_, Message::RangeImage(img)) = decode(depth.kept[0].as_slice()).unwrap() else {
        panic!()
    };
    let d = img.data();
    assert_eq!((d[0], d[2], d[3], d[5]), (1.0, 1.5, 2.0, 0.1));
    assert!(d[1].is_nan());

    let pts = r("/points");
    assert_eq!((pts.published, pts.points), (5, 5 * 3));
    let (_, Message::PointBatch(b)) = decode(pts.kept[1].as_slice()).unwrap() else {
        panic!()
    };
    assert_eq!(b.points, &[[0.0, 2.0, 1.0], [1.0, 2.0, 1.0], [2.0, 2.0, 1.0]]);
    assert_eq!(b.intensity, &[7.0, 8.0, 9.0], "the finite points' intensities");

    let pose = r("/pose");
    assert_eq!((pose.kind, pose.published), ("pose", 5));
    let (_, Message::Pose(p)) = decode(pose.kept[2].as_slice()).unwrap() else {
        panic!()
    };
    assert_eq!(p.world_t_local.0.translation.vector.as_slice(), &[3.0, 2.0, 3.0]);

    // odom -> base (x = k) composed with the static base -> laser (x = 0.5).
    let tfs = r("/tf");
    assert_eq!((tfs.kind, tfs.published), ("pose", 5));
    for (k, e) in tfs.kept.iter().enumerate() {
        let (_, Message::Pose(p)) = decode(e.as_slice()).unwrap() else {
            panic!()
        };
        assert_eq!(
            p.world_t_local.0.translation.vector.as_slice(),
            &[k as f64 + 1.5, 0.0, 0.0]
        );
    }

    let vel = r("/velodyne_packets");
    assert_eq!((vel.kind, vel.published), ("range", 2));
    // 3 packets x 24 firings at distinct 0.2-degree steps, 16 lasers each, land in 1-degree bins.
    let (_, Message::RangeImage(img)) = decode(vel.kept[0].as_slice()).unwrap() else {
        panic!()
    };
    assert_eq!((img.nu(), img.nv()), (16, 360));
    assert!(img
        .data()
        .iter()
        .filter(|d| !d.is_nan())
        .all(|&d| (d - 2.0).abs() < 1e-6));
    assert_eq!(vel.points, 2 * 16 * 15, "azimuths 0 .. 14.2 degrees fill bins 0..=14");

    let imu = r("/imu");
    assert_eq!((imu.kind, imu.published, imu.skipped), ("imu", 5, 0));
    assert_eq!(imu.info.as_ref().unwrap().kind, SensorKind::Imu);
    for (i, e) in imu.kept.iter().enumerate() {
        let k = i as i64 + 1;
        let (h, Message::Imu(m)) = decode(e.as_slice()).unwrap() else {
            panic!()
        };
        assert_eq!(h.meta.stamp.0, T0 + k * 50_000_000 - SKEW);
        assert_eq!(m.orientation_xyzw, [0.0, 0.0, 0.0, 1.0]);
        assert_eq!(m.angular_velocity, [0.1 * k as f64, 0.0, -1.0]);
        assert_eq!(m.linear_acceleration, [0.0, 0.0, 9.81]);
        assert_eq!(m.orientation_covariance[0], -1.0);
    }
    assert_eq!(r("/camera/camera_info").kind, "skipped");
}

#[test]
fn clock_stamps_correct_a_skewed_header_clock_and_record_stamps_are_the_record_times() {
    let f = bag_file("stamps");
    let bag = Bag::open(&f.0).unwrap();
    for (mode, expect_skew) in [(StampMode::Record, 0), (StampMode::Clock, 0)] {
        let mut o = opts(PlaySink::Memory, mode);
        o.topics = vec![("/pose".into(), "pose".into())];
        let (reports, _) = Player::open(&bag, o).unwrap().run(None);
        let pose = &reports[0];
        assert_eq!(pose.published, 5);
        for (k, e) in pose.kept.iter().enumerate() {
            let (h, _) = decode(e.as_slice()).unwrap();
            let record = T0 + (k as i64 + 1) * 50_000_000;
            // Record: exactly the record time (plus the writer's per-message offset, < 100 ns);
            // clock: the header clock mapped onto the record clock, so the 0.25 s skew is gone.
            assert!(
                (h.meta.stamp.0 - (record - expect_skew)).abs() < 1_000,
                "{mode:?} {k}: {} vs {record}",
                h.meta.stamp.0
            );
        }
    }
}

#[test]
fn plays_into_multi_buffers_read_by_fifo_readers() {
    let f = bag_file("shm");
    let bag = Bag::open(&f.0).unwrap();
    let prefix = format!("test-rosbag-play-{}", std::process::id());
    let mut o = opts(
        PlaySink::Shm {
            prefix: prefix.clone(),
            slots: 16,
        },
        StampMode::Record,
    );
    o.topics = vec![("/scan".into(), "lms".into()), ("/tf".into(), "base".into())];
    o.rate = Some(20.0);
    let player = Player::open(&bag, o).unwrap();
    let cleanup = || {
        for e in std::fs::read_dir("/dev/shm").unwrap().flatten() {
            if e.file_name()
                .to_string_lossy()
                .starts_with(&format!("syncscan.{prefix}."))
            {
                let _ = std::fs::remove_file(e.path());
            }
        }
    };
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let mut scan = syncscan_shm::FifoReader::open(&format!("{prefix}.lms"), Default::default()).unwrap();
        let mut base = syncscan_shm::FifoReader::open(&format!("{prefix}.base"), Default::default()).unwrap();
        let mut info = syncscan_shm::FifoReader::open(&format!("{prefix}.lms.info"), Default::default());
        // Readers drain concurrently: once the player ends, its writers close.
        let (reports, got, n) = std::thread::scope(|sc| {
            let a = sc.spawn(move || {
                let mut got = Vec::new();
                while got.len() < 5 {
                    match scan.next_timeout(Duration::from_secs(5)) {
                        Ok(Some(e)) => {
                            let (_, Message::RangeImage(img)) = decode(e.bytes()).unwrap() else {
                                panic!()
                            };
                            got.push(img.data()[0]);
                        }
                        _ => break,
                    }
                }
                got
            });
            let b = sc.spawn(move || {
                let mut n = 0;
                while n < 5 && matches!(base.next_timeout(Duration::from_secs(5)), Ok(Some(_))) {
                    n += 1;
                }
                n
            });
            let (reports, err) = player.run(None);
            assert!(err.is_none());
            (reports, a.join().unwrap(), b.join().unwrap())
        });
        assert_eq!(reports.iter().map(|r| r.published).collect::<Vec<_>>(), vec![5, 5]);
        assert_eq!(got, vec![2.0, 3.0, 4.0, 5.0, 6.0]);
        assert_eq!(n, 5);
        // The SensorInfo companion exists (its one entry was published before we opened).
        assert!(info.is_ok());
        let _ = info.as_mut().map(|r| r.try_next());
    }));
    cleanup();
    if let Err(p) = result {
        std::panic::resume_unwind(p);
    }
}

/// A stream's report: topic, published, skipped, points, the entries.
type Played = (String, u64, u64, u64, Vec<Vec<u8>>);

/// The read-ahead keeps what it read for the streams' first messages up to
/// `read_ahead_bytes` (256 MiB by default); past that it drops it and playing reads the bag
/// again from the start. Small limits take that path here (0: at the first message; the others
/// part way, after the camera info and some scans): every stream plays the same entries as
/// with everything kept, none lost or played twice.
#[test]
fn a_read_ahead_past_its_limit_plays_the_bag_from_the_start() {
    let f = bag_file("ahead");
    let bag = Bag::open(&f.0).unwrap();
    let play = |keep: usize| {
        let mut o = opts(PlaySink::Memory, StampMode::Header);
        o.read_ahead_bytes = keep;
        let (reports, err) = Player::open(&bag, o).unwrap().run(None);
        assert!(err.is_none(), "{err:?}");
        reports
            .into_iter()
            .map(|r| {
                let kept: Vec<Vec<u8>> = r.kept.iter().map(|b| b.as_slice().to_vec()).collect();
                (r.topic, r.published, r.skipped, r.points, kept)
            })
            .collect::<Vec<_>>()
    };
    let all = play(syncscan_sensors::ros::READ_AHEAD_KEEP);
    assert!(all.iter().map(|r| r.1).sum::<u64>() > 20, "{all:?}");
    let counts = |r: &[Played]| {
        r.iter()
            .map(|(t, p, s, n, _)| (t.clone(), *p, *s, *n))
            .collect::<Vec<_>>()
    };
    for keep in [0, 200, 1000, 3000] {
        let got = play(keep);
        assert_eq!(counts(&got), counts(&all), "read_ahead_bytes {keep}");
        assert!(got == all, "read_ahead_bytes {keep}: the entries differ");
    }
}
