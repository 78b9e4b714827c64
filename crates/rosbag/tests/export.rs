//! `export`: a recording made here with the record crate's `Recorder` (every entry kind,
//! sensor infos, a split into two files), exported and read back with this crate's reader:
//! every message decodes, per-topic counts equal the recording's, point clouds equal the range
//! images mapped to the sensor frame, stamps are the global stamps plus the offset, frames and
//! markers are as documented; bad inputs are errors.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use syncscan_core::wire::{self, MeshChunkView, Message, Meta, PoseMsg, SyncPulse};
use syncscan_core::{
    range, CameraModel, ImageView, PixelFormat, PointBatchView, Pose, RangeImageView, RangeModel, SensorInfo,
    SensorKind, SensorModel, Stamp, SyncKind,
};
use syncscan_rosbag::export::{self, ExportError, ExportOptions, TimeSource};
use syncscan_rosbag::msg::{AnyMessage, CameraInfo, Encoding, Image, Marker, PoseStamped, RosMessage, TfMessage};
use syncscan_rosbag::{Bag, Format};

/// Unix ns of global time 0 in these recordings, plus the smallest arrival latency.
const EPOCH_UNIX: u64 = 1_750_000_000_000_000_000;
const MIN_LATENCY: u64 = 2_000_000;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("syncscan-export-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn meta(id: u32, seq: u64, stamp_ns: i64) -> Meta {
    Meta {
        sensor_id: id,
        sequence: seq,
        stamp: Stamp(stamp_ns),
        sync: SyncKind::HSynced,
    }
}

fn info(id: u32, name: &str, kind: SensorKind, local_t_sensor: Pose, model: SensorModel) -> SensorInfo {
    SensorInfo {
        id,
        name: name.into(),
        kind,
        sync: SyncKind::HSynced,
        latency_ns: 0,
        local_t_sensor,
        model,
    }
}

fn pinhole() -> SensorModel {
    SensorModel::Range {
        nu: 4,
        nv: 5,
        model: RangeModel::Pinhole {
            fx: 100.0,
            fy: 110.0,
            cx: 2.0,
            cy: 1.5,
            z_depth: true,
        },
    }
}

fn polar() -> SensorModel {
    SensorModel::Range {
        nu: 1,
        nv: 8,
        model: RangeModel::Polar {
            angle0: -0.5,
            step: 0.125,
        },
    }
}

fn mount(x: f64) -> Pose {
    Pose::from_translation_quaternion([x, 0.25, -0.5], [0.0, 0.0, 0.3826834323650898, 0.9238795325112867]).unwrap()
}

/// What was logged: `(topic, wire bytes, log time)` in order.
type Log = Vec<(String, Vec<u8>, u64)>;

/// Logs entries of every kind; stamps are global ns, log times `EPOCH_UNIX + stamp + latency`.
fn entries() -> Log {
    let mut log: Log = Vec::new();
    let mut push = |topic: &str, msg: &Message<'_>, m: Meta, latency: u64| {
        let b = wire::encode_to_buf(msg, &m).unwrap();
        let t = EPOCH_UNIX + m.stamp.nanos().max(0) as u64 + latency;
        log.push((topic.to_string(), b.as_slice().to_vec(), t));
    };
    let p = "rig-42.";
    let tracker = info(4, "tracker", SensorKind::Pose, Pose::identity(), SensorModel::None);
    push(
        &format!("{p}tracker.info"),
        &Message::SensorInfo(Cow::Owned(tracker)),
        meta(4, 0, 0),
        1_000,
    );
    push(
        &format!("{p}tof.info"),
        &Message::SensorInfo(Cow::Owned(info(1, "tof", SensorKind::Range, mount(0.1), pinhole()))),
        meta(1, 0, 0),
        1_000,
    );
    push(
        &format!("{p}cam.info"),
        &Message::SensorInfo(Cow::Owned(info(
            3,
            "cam",
            SensorKind::Image,
            mount(0.3),
            SensorModel::Camera(CameraModel {
                width: 4,
                height: 2,
                fx: 50.0,
                fy: 51.0,
                cx: 2.0,
                cy: 1.0,
            }),
        ))),
        meta(3, 0, 0),
        1_000,
    );
    // The stripe profiler's info comes after its first profile (recorded late).
    for k in 0..10i64 {
        let t = 10_000_000 * k + 5_000_000;
        // Poses: every third not valid.
        let q = if k % 3 == 2 { 0.0 } else { 1.0 };
        let pose = Pose::from_translation_quaternion([k as f64 * 0.01, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
        push(
            &format!("{p}tracker"),
            &Message::Pose(PoseMsg {
                quality: q,
                world_t_local: pose,
            }),
            meta(4, k as u64, t),
            MIN_LATENCY + 500_000 * (k as u64 % 4),
        );
        let cells: Vec<f32> = (0..20)
            .map(|c| {
                if (c + k) % 7 == 0 {
                    f32::NAN
                } else {
                    0.5 + 0.01 * c as f32 + 0.1 * k as f32
                }
            })
            .collect();
        push(
            &format!("{p}tof"),
            &Message::RangeImage(RangeImageView::new(4, 5, &cells).unwrap()),
            meta(1, k as u64, t),
            MIN_LATENCY + 3_000_000,
        );
        let prof: Vec<f32> = (0..8)
            .map(|c| if c == 3 { 0.0 } else { 1.0 + 0.05 * c as f32 })
            .collect();
        push(
            &format!("{p}lsp"),
            &Message::RangeImage(RangeImageView::new(1, 8, &prof).unwrap()),
            meta(2, k as u64, t),
            MIN_LATENCY + 1_000_000,
        );
        if k == 0 {
            push(
                &format!("{p}lsp.info"),
                &Message::SensorInfo(Cow::Owned(info(2, "lsp", SensorKind::Range, mount(0.2), polar()))),
                meta(2, 0, 0),
                1_000,
            );
        }
        if k % 2 == 0 {
            let px: Vec<u8> = (0..24).map(|i| (i * 10 + k) as u8).collect();
            push(
                &format!("{p}cam"),
                &Message::Image(ImageView::new(4, 2, 12, PixelFormat::Rgb8, &px).unwrap()),
                meta(3, k as u64, t),
                MIN_LATENCY + 4_000_000,
            );
        }
        push(
            &format!("{p}sync"),
            &Message::SyncPulse(SyncPulse {
                index: k as u64,
                global_time: Stamp(t),
            }),
            meta(9, k as u64, t),
            MIN_LATENCY,
        );
    }
    let pts = [[1.0f32, 2.0, 3.0], [4.0, 5.0, 6.5]];
    push(
        &format!("{p}surface.points"),
        &Message::PointBatch(PointBatchView {
            origin: [0.0; 3],
            points: &pts,
            intensity: &[],
        }),
        meta(7, 0, 50_000_000),
        MIN_LATENCY + 9_000_000,
    );
    let pos = [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.5]];
    let chunk = MeshChunkView {
        key: [1, -2, 3],
        refresh: false,
        weld_keys: &[10, 11, 12, 13],
        positions: &pos,
        colors: &[[255, 0, 0], [0, 255, 0], [0, 0, 255], [255, 255, 255]],
        triangles: &[[0, 1, 2], [1, 3, 2]],
    };
    push(
        &format!("{p}surface.mesh"),
        &Message::MeshChunk(chunk),
        meta(8, 0, 60_000_000),
        MIN_LATENCY + 20_000_000,
    );
    let far = MeshChunkView {
        key: [900, 0, 0],
        ..chunk
    };
    push(
        &format!("{p}surface.mesh"),
        &Message::MeshChunk(far),
        meta(8, 1, 61_000_000),
        MIN_LATENCY + 20_000_000,
    );
    push(
        &format!("{p}surface.mesh"),
        &Message::MeshChunk(MeshChunkView::removal([1, -2, 3])),
        meta(8, 2, 70_000_000),
        MIN_LATENCY + 20_000_000,
    );
    push(
        &format!("{p}notes"),
        &Message::Bytes(b"hello"),
        meta(5, 0, 80_000_000),
        MIN_LATENCY,
    );
    log
}

/// Records `log` into `files` MCAP files (split by entry index).
fn record(dir: &Path, log: &Log, files: usize) -> Vec<PathBuf> {
    record_with_offset(dir, log, files, None)
}

/// [`record`] with the run's wall-clock offset given to the recorder (else it takes the first
/// entry's).
fn record_with_offset(dir: &Path, log: &Log, files: usize, offset: Option<i64>) -> Vec<PathBuf> {
    let per = log.len().div_ceil(files);
    let mut out = Vec::new();
    for (i, part) in log.chunks(per).enumerate() {
        let path = if i == 0 {
            dir.join("recording.mcap")
        } else {
            dir.join(format!("recording_{i}.mcap"))
        };
        let mut options = syncscan_record::RecorderOptions::default();
        options.logger.wall_clock_offset_ns = offset;
        let rec = syncscan_record::Recorder::create_with(&path, &options).unwrap();
        for (topic, bytes, t) in part {
            rec.log(topic, bytes, *t).unwrap();
        }
        rec.finish().unwrap();
        out.push(path);
    }
    out
}

/// The `syncscan` metadata record's `wall_clock_offset_ns` of a recording.
fn recorded_offset(path: &Path) -> Option<i64> {
    let data = std::fs::read(path).unwrap();
    let mut offset = None;
    for rec in mcap::read::LinearReader::new(&data).unwrap() {
        if let mcap::records::Record::Metadata(m) = rec.unwrap() {
            if m.name == "syncscan" {
                offset = m.metadata.get("wall_clock_offset_ns").and_then(|v| v.parse().ok());
            }
        }
    }
    offset
}

fn counts(bag: &Bag) -> BTreeMap<String, u64> {
    bag.info().topics.into_iter().map(|t| (t.topic, t.messages)).collect()
}

fn expected_counts() -> BTreeMap<String, u64> {
    [
        ("/tracker", 7),
        ("/tf", 7),
        ("/tof", 10),
        ("/lsp", 10),
        ("/cam/image", 5),
        ("/cam/camera_info", 5),
        ("/tf_static", 3),
        ("/surface/points", 1),
        ("/surface/mesh", 3),
    ]
    .into_iter()
    .map(|(t, n)| (t.to_string(), n))
    .collect()
}

#[test]
fn the_constants_are_the_recorders() {
    assert_eq!(export::WIRE_ENCODING, syncscan_record::WIRE_ENCODING);
    assert_eq!(export::WIRE_CHANNEL_PREFIX, syncscan_record::WIRE_CHANNEL_PREFIX);
    assert_eq!(export::WORLD_FRAME, syncscan_record::WORLD_FRAME);
}

#[test]
fn every_entry_kind_exports_and_reads_back() {
    let dir = tmp("kinds");
    let log = entries();
    let files = record_with_offset(&dir, &log, 1, Some((EPOCH_UNIX + MIN_LATENCY) as i64));
    let out = dir.join("bag");
    let mut calls = 0;
    let s = export::export(&files, &out, &ExportOptions::default(), &mut |done, total| {
        calls += 1;
        assert!(done <= total);
    })
    .unwrap();
    assert!(calls >= 1);
    assert_eq!(s.entries, log.len() as u64);
    // The run's wall-clock offset, given to the recorder, is in the MCAP metadata (read here
    // with the mcap crate's own reader) and is what the export uses.
    assert_eq!(s.time_source, TimeSource::Metadata);
    assert_eq!(recorded_offset(&files[0]), Some((EPOCH_UNIX + MIN_LATENCY) as i64));
    assert_eq!(s.time_offset_ns, (EPOCH_UNIX + MIN_LATENCY) as i64);
    assert_eq!(s.sensor_parent_frame, "tracker");
    let reasons: BTreeMap<&str, u64> = s.skipped_by_reason.iter().map(|(k, v)| (k.as_str(), *v)).collect();
    assert_eq!(
        reasons,
        BTreeMap::from([
            ("bytes", 1),
            ("pose_not_valid", 3),
            ("pose_sensor_info", 1),
            ("sync_pulse", 10)
        ])
    );
    // Every entry is one message on its main topic or skipped.
    let main: u64 = s
        .topics
        .iter()
        .filter(|t| t.topic != "/tf" && !t.topic.ends_with("/camera_info"))
        .map(|t| t.messages)
        .sum();
    assert_eq!(main + s.skipped, s.entries);

    let bag = Bag::open(&out).unwrap();
    assert_eq!(bag.format(), Format::Ros2Mcap);
    assert_eq!(counts(&bag), expected_counts());
    let summary_counts: BTreeMap<String, u64> = s.topics.iter().map(|t| (t.topic.clone(), t.messages)).collect();
    assert_eq!(summary_counts, expected_counts());
    for c in bag.connections() {
        assert_eq!(c.encoding, Some(Encoding::Cdr), "{}", c.topic);
        assert!(c.definition.contains("MSG: std_msgs/Header") || c.topic == "/tf" || c.topic == "/tf_static");
        assert_eq!(
            c.type_hash,
            syncscan_rosbag::msg::defs::rihs01(&c.msgtype).unwrap(),
            "{}",
            c.topic
        );
    }

    // The originals, by topic, for the value checks. The recorder makes log times
    // non-decreasing (an entry that arrives late is logged at the newest time written so far),
    // so an entry's expected log time is the running maximum up to it.
    let logged: Vec<u64> = log
        .iter()
        .scan(0u64, |newest, (_, _, l)| {
            *newest = (*newest).max(*l);
            Some(*newest)
        })
        .collect();
    let by_topic = |t: &str| -> Vec<(Vec<u8>, u64)> {
        log.iter()
            .zip(&logged)
            .filter(|((topic, _, _), _)| topic == t)
            .map(|((_, b, _), l)| (b.clone(), *l))
            .collect()
    };
    let offset = s.time_offset_ns;
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    for m in bag.messages() {
        let m = m.unwrap();
        let conn = &bag.connections()[m.conn];
        let k = seen.entry(conn.topic.clone()).or_insert(0);
        let idx = *k;
        *k += 1;
        if conn.msgtype == Marker::TYPE {
            let mk = Marker::decode(m.data.bytes(), Encoding::Cdr).unwrap();
            assert_eq!(
                (mk.ns.as_ref(), mk.marker_type, mk.header.frame_id.as_ref()),
                ("mesh", Marker::TRIANGLE_LIST, "world")
            );
            match idx {
                0 => {
                    assert_eq!(mk.action, Marker::ADD);
                    assert_eq!(mk.id, export::mesh_marker_id([1, -2, 3]).unwrap());
                    assert_eq!(mk.points.len(), 6);
                    assert_eq!(mk.colors.len(), 6);
                    assert_eq!((mk.points[4].x, mk.points[4].y, mk.points[4].z), (1.0, 1.0, 0.5));
                    assert_eq!((mk.colors[0].r, mk.colors[0].g, mk.colors[1].g), (1.0, 0.0, 1.0));
                    assert_eq!(mk.header.stamp.as_nanos(), 60_000_000 + offset);
                }
                1 => {
                    assert_eq!(mk.action, Marker::ADD);
                    assert!(mk.id >= 1 << 30, "{}", mk.id);
                    assert_ne!(Some(mk.id), export::mesh_marker_id([1, -2, 3]));
                }
                _ => {
                    assert_eq!(mk.action, Marker::DELETE);
                    assert_eq!(mk.id, export::mesh_marker_id([1, -2, 3]).unwrap());
                    assert!(mk.points.is_empty());
                }
            }
            continue;
        }
        let decoded = bag
            .decode(&m)
            .unwrap()
            .unwrap_or_else(|| panic!("{} does not decode", conn.topic));
        match (conn.topic.as_str(), decoded) {
            (t @ ("/tof" | "/lsp"), AnyMessage::PointCloud2(pc)) => {
                let name = &t[1..];
                let (bytes, log_time) = &by_topic(&format!("rig-42.{name}"))[idx];
                assert_eq!(m.log_time as u64, *log_time);
                let buf = wire::AlignedBuf::from_bytes(bytes);
                let (h, msg) = wire::decode(buf.as_slice()).unwrap();
                let Message::RangeImage(view) = msg else { panic!() };
                assert_eq!(pc.header.frame_id, name);
                assert_eq!(pc.header.stamp.as_nanos(), h.meta.stamp.nanos() + offset);
                assert_eq!((pc.height, pc.point_step, pc.fields.len()), (1, 12, 3));
                let got: Vec<[f32; 3]> = pc
                    .data
                    .chunks_exact(12)
                    .map(|c| {
                        let f = |o: usize| f32::from_le_bytes([c[o], c[o + 1], c[o + 2], c[o + 3]]);
                        [f(0), f(4), f(8)]
                    })
                    .collect();
                let want: Vec<[f32; 3]> = if name == "lsp" {
                    // Polar, by hand: cell k at angle -0.5 + 0.125 k, valid cells only.
                    view.data()
                        .iter()
                        .enumerate()
                        .filter(|(_, d)| range::is_valid(**d))
                        .map(|(k, d)| {
                            let a = -0.5 + 0.125 * k as f64;
                            [(*d as f64 * a.cos()) as f32, (*d as f64 * a.sin()) as f32, 0.0]
                        })
                        .collect()
                } else {
                    let SensorModel::Range { model, .. } = pinhole() else {
                        panic!()
                    };
                    let mut out = vec![[0.0f32; 3]; view.data().len()];
                    let n = range::map_to_sensor(&model, view, &mut out).unwrap();
                    out.truncate(n);
                    out
                };
                assert_eq!(got.len(), want.len(), "{t} {idx}");
                assert_eq!(got.len(), view.valid_count());
                for (g, w) in got.iter().zip(&want) {
                    for c in 0..3 {
                        assert!((g[c] - w[c]).abs() < 1e-5, "{t} {idx}: {g:?} vs {w:?}");
                    }
                }
            }
            ("/surface/points", AnyMessage::PointCloud2(pc)) => {
                assert_eq!(pc.header.frame_id, "world");
                assert_eq!(pc.width, 2);
                assert_eq!(&pc.data[12..16], &4.0f32.to_le_bytes());
            }
            ("/tracker", AnyMessage::PoseStamped(ps)) => {
                assert_eq!(ps.header.frame_id, "world");
                let _: &PoseStamped = &ps;
            }
            ("/tf", AnyMessage::TfMessage(tf)) => {
                assert_eq!(tf.transforms.len(), 1);
                let t = &tf.transforms[0];
                assert_eq!(
                    (t.header.frame_id.as_ref(), t.child_frame_id.as_ref()),
                    ("world", "tracker")
                );
                // Valid poses are k = 0, 1, 3, 4, 6, 7, 9: x = 0.01 k.
                let k = [0, 1, 3, 4, 6, 7, 9][idx];
                assert!((t.transform.translation.x - 0.01 * k as f64).abs() < 1e-12);
                assert_eq!(t.header.stamp.as_nanos(), 10_000_000 * k + 5_000_000 + offset);
            }
            ("/tf_static", AnyMessage::TfMessage(tf)) => {
                let _: &TfMessage = &tf;
                // Cumulative: tof and cam first, then lsp as well.
                let children: Vec<&str> = tf.transforms.iter().map(|t| t.child_frame_id.as_ref()).collect();
                let want: &[&str] = match idx {
                    0 => &["tof"],
                    1 => &["cam", "tof"],
                    _ => &["cam", "lsp", "tof"],
                };
                assert_eq!(children, want);
                for t in &tf.transforms {
                    assert_eq!(t.header.frame_id, "tracker");
                    let x = match t.child_frame_id.as_ref() {
                        "tof" => 0.1,
                        "lsp" => 0.2,
                        _ => 0.3,
                    };
                    assert!((t.transform.translation.x - x).abs() < 1e-12);
                    assert!((t.transform.rotation.z - 0.3826834323650898).abs() < 1e-12);
                }
            }
            ("/cam/image", AnyMessage::Image(img)) => {
                let _: &Image = &img;
                assert_eq!(
                    (img.width, img.height, img.step, img.encoding.as_ref()),
                    (4, 2, 12, "rgb8")
                );
                assert_eq!(img.data[1], 10 + 2 * idx as u8);
                assert_eq!(img.header.frame_id, "cam");
            }
            ("/cam/camera_info", AnyMessage::CameraInfo(ci)) => {
                let _: &CameraInfo = &ci;
                assert_eq!(ci.k, [50.0, 0.0, 2.0, 0.0, 51.0, 1.0, 0.0, 0.0, 1.0]);
                assert_eq!((ci.width, ci.height), (4, 2));
            }
            (t, other) => panic!("{t}: unexpected {}", other.type_name()),
        }
    }
    assert_eq!(
        seen.into_iter().map(|(t, n)| (t, n as u64)).collect::<BTreeMap<_, _>>(),
        expected_counts()
    );

    // metadata.yaml parses and agrees.
    let text = std::fs::read_to_string(out.join("metadata.yaml")).unwrap();
    let y: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    let info = &y["rosbag2_bagfile_information"];
    assert_eq!(info["version"].as_u64(), Some(9));
    assert_eq!(info["storage_identifier"].as_str(), Some("mcap"));
    assert_eq!(info["relative_file_paths"][0].as_str(), Some("bag_0.mcap"));
    assert_eq!(info["message_count"].as_u64(), Some(s.messages));
    for t in info["topics_with_message_count"].as_sequence().unwrap() {
        let name = t["topic_metadata"]["name"].as_str().unwrap();
        let qos = &t["topic_metadata"]["offered_qos_profiles"][0];
        let durability = qos["durability"].as_str().unwrap();
        assert_eq!(durability == "transient_local", name == "/tf_static", "{name}");
        assert_eq!(
            t["message_count"].as_u64(),
            expected_counts().get(name).copied(),
            "{name}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_split_recording_exports_as_one() {
    let dir = tmp("split");
    let log = entries();
    let files = record(&dir, &log, 3);
    assert_eq!(files.len(), 3);
    assert_eq!(export::recording_parts(&files[0]), files);
    let out = dir.join("bag");
    let s = export::export(&files, &out, &ExportOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(s.entries, log.len() as u64);
    assert_eq!(counts(&Bag::open(&out).unwrap()), expected_counts());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn offsets_options_and_bad_inputs() {
    let dir = tmp("bad");
    let files = record(&dir, &entries(), 1);
    // An explicit pose stream; an unknown one is an error naming the ones there are.
    let s = export::export(
        &files,
        &dir.join("a"),
        &ExportOptions {
            pose_stream: Some("tracker".into()),
            compress: false,
            name: Some("my bag".into()),
        },
        &mut |_, _| {},
    )
    .unwrap();
    assert!(s.storage_file.ends_with("my_bag_0.mcap"));
    assert_eq!(counts(&Bag::open(dir.join("a")).unwrap()), expected_counts());
    let e = export::export(
        &files,
        &dir.join("b"),
        &ExportOptions {
            pose_stream: Some("robot".into()),
            ..Default::default()
        },
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(matches!(e, ExportError::UnknownPoseStream { .. }), "{e}");
    assert!(e.to_string().contains("tracker"), "{e}");
    // A non-empty output directory.
    let e = export::export(&files, &dir.join("a"), &ExportOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, ExportError::OutDirNotEmpty { .. }), "{e}");
    // No input, a missing file, a file that is not MCAP, a truncated one.
    let e = export::export(&[], &dir.join("c"), &ExportOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, ExportError::NoInput), "{e}");
    let missing = dir.join("nope.mcap");
    let e = export::export(
        std::slice::from_ref(&missing),
        &dir.join("c"),
        &ExportOptions::default(),
        &mut |_, _| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("nope.mcap"), "{e}");
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"this is not an MCAP file at all").unwrap();
    let e = export::export(&[junk], &dir.join("c"), &ExportOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, ExportError::Mcap { .. }), "{e}");
    let bytes = std::fs::read(&files[0]).unwrap();
    for cut in [bytes.len() / 3, bytes.len() / 2, bytes.len() - 9] {
        let t = dir.join(format!("cut{cut}.mcap"));
        std::fs::write(&t, &bytes[..cut]).unwrap();
        let r = export::export(
            &[t],
            &dir.join(format!("cut{cut}")),
            &ExportOptions::default(),
            &mut |_, _| {},
        );
        let e = r.unwrap_err();
        assert!(e.to_string().contains(&format!("cut{cut}.mcap")), "{e}");
    }
    // An MCAP file without wire channels.
    let empty = dir.join("empty.mcap");
    syncscan_record::Recorder::create(&empty).unwrap().finish().unwrap();
    let e = export::export(&[empty], &dir.join("d"), &ExportOptions::default(), &mut |_, _| {}).unwrap_err();
    assert!(matches!(e, ExportError::NotARecording { .. }), "{e}");
    // After all that, a good export still works.
    export::export(&files, &dir.join("e"), &ExportOptions::default(), &mut |_, _| {}).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_wall_clock_offset_in_the_metadata_is_used() {
    let dir = tmp("offset");
    let path = dir.join("r.mcap");
    {
        // A recording with the `syncscan` metadata record, written with the mcap crate.
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
        let ch = w
            .add_channel(0, "syncscan/x.tracker", export::WIRE_ENCODING, &BTreeMap::new())
            .unwrap();
        let b = wire::encode_to_buf(
            &Message::Pose(PoseMsg {
                quality: 1.0,
                world_t_local: Pose::identity(),
            }),
            &meta(1, 0, 1_000),
        )
        .unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: 5_000_000_000,
                publish_time: 5_000_000_000,
            },
            b.as_slice(),
        )
        .unwrap();
        w.write_metadata(&mcap::records::Metadata {
            name: export::OFFSET_METADATA.into(),
            metadata: BTreeMap::from([(export::OFFSET_KEY.to_string(), "1700000000000000000".to_string())]),
        })
        .unwrap();
        w.finish().unwrap();
    }
    let out = dir.join("bag");
    let s = export::export(&[path], &out, &ExportOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(
        (s.time_source, s.time_offset_ns),
        (TimeSource::Metadata, 1_700_000_000_000_000_000)
    );
    // No sensor infos: the pose stream's frame is its ROS name, sensors hang off it.
    assert_eq!(s.sensor_parent_frame, "tracker");
    let bag = Bag::open(&out).unwrap();
    let m = bag
        .messages()
        .find(|m| bag.connections()[m.as_ref().unwrap().conn].topic == "/tracker")
        .unwrap()
        .unwrap();
    let Some(AnyMessage::PoseStamped(ps)) = bag.decode(&m).unwrap() else {
        panic!()
    };
    assert_eq!(ps.header.stamp.as_nanos(), 1_700_000_000_000_001_000);
    assert_eq!(m.log_time, 5_000_000_000);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn imu_gnss_fix_and_point_intensities_export_as_their_ros_messages() {
    use syncscan_core::wire::{GnssFixMsg, ImuMsg};
    use syncscan_rosbag::msg::{Imu, NavSatFix, PointCloud2, PointField};
    let dir = tmp("typed");
    let mut log: Log = Vec::new();
    let mut push = |topic: &str, msg: &Message<'_>, m: Meta| {
        let b = wire::encode_to_buf(msg, &m).unwrap();
        log.push((
            topic.to_string(),
            b.as_slice().to_vec(),
            EPOCH_UNIX + m.stamp.nanos() as u64 + MIN_LATENCY,
        ));
    };
    let imu_info = info(1, "imu_link", SensorKind::Imu, mount(0.1), SensorModel::None);
    push("r.imu.info", &Message::SensorInfo(Cow::Owned(imu_info)), meta(1, 0, 0));
    let imu = |k: usize| ImuMsg {
        orientation_xyzw: [0.0, 0.0, 0.6, 0.8],
        orientation_covariance: [0.01 * k as f64; 9],
        angular_velocity: [0.1, -0.2, k as f64],
        angular_velocity_covariance: [0.02; 9],
        linear_acceleration: [0.0, 0.5, 9.81],
        linear_acceleration_covariance: [0.03; 9],
    };
    let fix = |k: usize| GnssFixMsg {
        status: if k == 0 { -1 } else { 0 },
        service: 1,
        latitude_deg: 41.0 + 1e-6 * k as f64,
        longitude_deg: -71.5,
        altitude_m: 12.25,
        position_covariance: [1.5; 9],
        covariance_type: 2,
    };
    for k in 0..3 {
        push("r.imu", &Message::Imu(imu(k)), meta(1, k as u64, 1_000_000 * k as i64));
        push(
            "r.gps",
            &Message::GnssFix(fix(k)),
            meta(2, k as u64, 1_000_000 * k as i64 + 500),
        );
    }
    let pts = [[1.0f32, 2.0, 3.0], [4.0, 5.0, 6.5]];
    push(
        "r.cloud",
        &Message::PointBatch(PointBatchView {
            origin: [0.0; 3],
            points: &pts,
            intensity: &[17.0, 250.5],
        }),
        meta(3, 0, 5_000_000),
    );
    let files = record(&dir, &log, 1);
    let out = dir.join("bag");
    let s = export::export(&files, &out, &ExportOptions::default(), &mut |_, _| {}).unwrap();
    assert_eq!(s.skipped, 0, "{:?}", s.skipped_by_reason);
    let bag = Bag::open(&out).unwrap();
    let c = counts(&bag);
    let n = |t: &str| c.get(t).copied().unwrap_or(0);
    assert_eq!((n("/imu"), n("/gps"), n("/cloud")), (3, 3, 1), "{c:?}");
    let (mut k_imu, mut k_fix) = (0, 0);
    for m in bag.messages() {
        let m = m.unwrap();
        let conn = &bag.connections()[m.conn];
        match conn.topic.as_str() {
            "/imu" => {
                assert_eq!(conn.msgtype, Imu::TYPE);
                let x = Imu::decode(m.data.bytes(), Encoding::Cdr).unwrap();
                let want = imu(k_imu);
                assert_eq!(x.header.frame_id, "imu_link");
                assert_eq!(x.header.stamp.as_nanos(), 1_000_000 * k_imu as i64 + s.time_offset_ns);
                let q = &x.orientation;
                assert_eq!([q.x, q.y, q.z, q.w], want.orientation_xyzw);
                assert_eq!(x.orientation_covariance, want.orientation_covariance);
                let v = &x.angular_velocity;
                assert_eq!([v.x, v.y, v.z], want.angular_velocity);
                let a = &x.linear_acceleration;
                assert_eq!([a.x, a.y, a.z], want.linear_acceleration);
                assert_eq!(x.linear_acceleration_covariance, want.linear_acceleration_covariance);
                k_imu += 1;
            }
            "/gps" => {
                assert_eq!(conn.msgtype, NavSatFix::TYPE);
                let x = NavSatFix::decode(m.data.bytes(), Encoding::Cdr).unwrap();
                let want = fix(k_fix);
                assert_eq!((x.status.status, x.status.service), (want.status, want.service));
                assert_eq!((x.latitude, x.longitude, x.altitude), (want.latitude_deg, -71.5, 12.25));
                assert_eq!(x.position_covariance, want.position_covariance);
                assert_eq!(x.position_covariance_type, 2);
                k_fix += 1;
            }
            "/cloud" => {
                let x = PointCloud2::decode(m.data.bytes(), Encoding::Cdr).unwrap();
                let names: Vec<&str> = x.fields.iter().map(|f| f.name.as_ref()).collect();
                assert_eq!(names, ["x", "y", "z", "intensity"]);
                assert_eq!((x.fields[3].offset, x.fields[3].datatype), (12, PointField::FLOAT32));
                assert_eq!((x.point_step, x.width), (16, 2));
                let f: Vec<f32> = x
                    .data
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
                    .collect();
                assert_eq!(f, [1.0, 2.0, 3.0, 17.0, 4.0, 5.0, 6.5, 250.5]);
            }
            "/tf_static" => {}
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!((k_imu, k_fix), (3, 3));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every message of an exported bag: (topic, log time, CDR bytes), in the bag's order.
fn bag_messages(dir: &Path) -> Vec<(String, i64, Vec<u8>)> {
    let bag = Bag::open(dir).unwrap();
    let topics: Vec<String> = bag.connections().iter().map(|c| c.topic.clone()).collect();
    bag.messages()
        .map(|m| {
            let m = m.unwrap();
            (topics[m.conn].clone(), m.log_time, m.data.bytes().to_vec())
        })
        .collect()
}

/// Export plans from the chunks holding each channel's first messages. Here a stream's
/// later chunk brings poses its first chunk had not (which makes it the pose stream the
/// sensors are mounted on, and its sensor info a pose stream's): export sees that while
/// converting and converts again, so the bag equals the export of the same entries in one
/// chunk, whose plan saw every entry.
#[test]
fn a_decision_changed_by_a_later_chunk_converts_again() {
    let dir = tmp("later");
    let mut log: Log = Vec::new();
    let mut push = |topic: &str, msg: &Message<'_>, m: Meta| {
        let b = wire::encode_to_buf(msg, &m).unwrap();
        let t = EPOCH_UNIX + MIN_LATENCY + m.stamp.nanos().max(0) as u64;
        log.push((topic.to_string(), b.as_slice().to_vec(), t));
    };
    let rig = info(7, "rig", SensorKind::Range, mount(0.2), polar());
    push("run.rig.info", &Message::SensorInfo(Cow::Owned(rig)), meta(7, 0, 0));
    push(
        "run.lsp.info",
        &Message::SensorInfo(Cow::Owned(info(8, "lsp", SensorKind::Range, mount(0.4), polar()))),
        meta(8, 0, 0),
    );
    let ranges = [1.0f32, 1.5, 2.0, 0.0, 2.5, 3.0, 3.5, 4.0];
    for k in 0..3i64 {
        let view = RangeImageView::new(1, 8, &ranges).unwrap();
        push(
            "run.rig",
            &Message::RangeImage(view),
            meta(7, k as u64, 1_000_000 * (k + 1)),
        );
        push(
            "run.lsp",
            &Message::RangeImage(view),
            meta(8, k as u64, 1_000_000 * (k + 1)),
        );
    }
    // The first chunk ends after the 2 infos and 6 range images.
    let first_chunk = 8;
    for k in 0..4i64 {
        let pose = Pose::from_translation_quaternion([k as f64, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let p = PoseMsg {
            world_t_local: pose,
            quality: 1.0,
        };
        push(
            "run.rig",
            &Message::Pose(p),
            meta(7, 3 + k as u64, 10_000_000 * (k + 1)),
        );
    }
    let write = |name: &str, flush_after: Option<usize>| -> PathBuf {
        let path = dir.join(name);
        let mut options = syncscan_record::RecorderOptions::default();
        options.logger.wall_clock_offset_ns = Some(EPOCH_UNIX as i64);
        let rec = syncscan_record::Recorder::create_with(&path, &options).unwrap();
        for (i, (topic, bytes, t)) in log.iter().enumerate() {
            rec.log(topic, bytes, *t).unwrap();
            if Some(i + 1) == flush_after {
                rec.flush().unwrap();
            }
        }
        rec.finish().unwrap();
        path
    };
    let one = write("one.mcap", None);
    let two = write("two.mcap", Some(first_chunk));
    let a = export::export(&[one], &dir.join("a"), &ExportOptions::default(), &mut |_, _| {}).unwrap();
    let b = export::export(&[two], &dir.join("b"), &ExportOptions::default(), &mut |_, _| {}).unwrap();
    // The rig is the only pose stream: the sensors' parent, its sensor info skipped.
    assert_eq!(a.sensor_parent_frame, "rig");
    assert_eq!(b.sensor_parent_frame, "rig");
    assert_eq!(b.skipped_by_reason, a.skipped_by_reason);
    assert_eq!(a.skipped_by_reason.get("pose_sensor_info"), Some(&1));
    assert_eq!(b.topics, a.topics);
    assert_eq!(b.entries, log.len() as u64);
    let (ma, mb) = (bag_messages(&dir.join("a")), bag_messages(&dir.join("b")));
    assert_eq!(ma.len() as u64, a.messages);
    assert_eq!(mb, ma);
    std::fs::remove_dir_all(&dir).unwrap();
}
