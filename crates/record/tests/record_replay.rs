//! End to end: Multi-Buffer topics → MCAP with Foxglove schemas → replay into Multi-Buffers.

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use foxglove::messages::{FrameTransforms, PointCloud, PoseInFrame, RawImage};
use foxglove::Decode;
use syncscan_core::wire::{self, Message, Meta, PoseMsg};
use syncscan_core::{
    range, ImageView, PixelFormat, Pose, RangeImage, RangeModel, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind,
};
use syncscan_record::{CaptureOptions, Recorder, ReplayError, ReplayOptions, Replayer};
use syncscan_shm::{FifoOptions, FifoReader, Writer, WriterOptions};

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("syncscan-record-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn publish(w: &mut Writer, msg: &Message<'_>, meta: Meta) -> Vec<u8> {
    let buf = wire::encode_to_buf(msg, &meta).unwrap();
    w.publish_bytes(buf.as_slice(), meta.stamp).unwrap();
    buf.as_slice().to_vec()
}

fn range_info(name: &str) -> SensorInfo {
    SensorInfo {
        id: 7,
        name: name.into(),
        kind: SensorKind::Range,
        sync: SyncKind::HSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::Range {
            nu: 2,
            nv: 3,
            model: RangeModel::Pinhole {
                fx: 2.0,
                fy: 2.0,
                cx: 1.0,
                cy: 0.5,
                z_depth: true,
            },
        },
    }
}

/// Waits until `cond` holds; a watchdog (not a timing assertion) turns a hang into a failure.
fn wait_until(what: &str, mut cond: impl FnMut() -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !cond() {
        assert!(Instant::now() < deadline, "watchdog: {what} never happened");
        std::thread::sleep(Duration::from_millis(5));
    }
}

struct Recorded {
    path: std::path::PathBuf,
    range_topic: String,
    pose_topic: String,
    image_topic: String,
    originals: BTreeMap<String, Vec<Vec<u8>>>,
    model: RangeModel,
    images: Vec<RangeImage>,
}

fn record_sample(tag: &str) -> Recorded {
    let pid = std::process::id();
    let range_topic = format!("rt{pid}{tag}.lsp");
    let pose_topic = format!("rt{pid}{tag}.tracker");
    let image_topic = format!("rt{pid}{tag}.rgb");
    let info = range_info("lsp");
    let SensorModel::Range { model, .. } = info.model.clone() else {
        unreachable!()
    };

    // The bridge's layout: the stream's SensorInfo on `<topic>.info`, entries on `<topic>`.
    let mut info_w = WriterOptions::new(format!("{range_topic}.info"))
        .slots(2)
        .capacity(4096)
        .create()
        .unwrap();
    let meta0 = Meta {
        sensor_id: 7,
        sequence: 0,
        stamp: Stamp(0),
        sync: SyncKind::HSynced,
    };
    publish(&mut info_w, &Message::SensorInfo(Cow::Borrowed(&info)), meta0);
    let mut rw = WriterOptions::new(&range_topic)
        .slots(8)
        .capacity(4096)
        .create()
        .unwrap();
    let mut pw = WriterOptions::new(&pose_topic)
        .slots(8)
        .capacity(4096)
        .create()
        .unwrap();
    let mut iw = WriterOptions::new(&image_topic)
        .slots(4)
        .capacity(64 * 1024)
        .create()
        .unwrap();

    let path = tmp(&format!("{tag}.mcap"));
    let topics = vec![range_topic.clone(), pose_topic.clone(), image_topic.clone()];
    let rec = Recorder::record_topics(&path, &topics, &CaptureOptions::default()).unwrap();

    let mut originals: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    let mut images = Vec::new();
    let n = 10u64;
    for i in 0..n {
        let stamp = Stamp(1_000_000_000 + i as i64 * 10_000_000);
        let d = vec![1.0, f32::NAN, 2.0 + i as f32, 1.5, 0.0, 3.0];
        let img = RangeImage::from_vec(2, 3, d).unwrap();
        let meta = Meta {
            sensor_id: 7,
            sequence: i,
            stamp,
            sync: SyncKind::HSynced,
        };
        originals.entry(range_topic.clone()).or_default().push(publish(
            &mut rw,
            &Message::RangeImage(img.view()),
            meta,
        ));
        images.push(img);
        let pose = Pose::from_translation_quaternion([i as f64, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let pm = PoseMsg {
            quality: 1.0,
            world_t_local: pose,
        };
        let meta = Meta { sensor_id: 3, ..meta };
        originals
            .entry(pose_topic.clone())
            .or_default()
            .push(publish(&mut pw, &Message::Pose(pm), meta));
        let pixels: Vec<u8> = (0..16 * 8 * 3).map(|k| (k as u64 + i) as u8).collect();
        let view = ImageView::new(16, 8, 48, PixelFormat::Rgb8, &pixels).unwrap();
        let meta = Meta { sensor_id: 4, ..meta };
        originals
            .entry(image_topic.clone())
            .or_default()
            .push(publish(&mut iw, &Message::Image(view), meta));
        // Spread arrivals so the recording has inter-arrival times to reproduce.
        std::thread::sleep(Duration::from_millis(10));
    }
    wait_until("the recorder captured every entry", || {
        topics
            .iter()
            .all(|t| rec.logger().stats(t).is_some_and(|s| s.entries == n))
    });
    let summary = rec.finish().unwrap();
    assert!(summary.file_bytes > 0);
    let lsp = summary.topics.iter().find(|t| t.topic == range_topic).unwrap();
    assert_eq!((lsp.stats.entries, lsp.stats.without_info, lsp.dropped), (n, 0, 0));
    Recorded {
        path,
        range_topic,
        pose_topic,
        image_topic,
        originals,
        model,
        images,
    }
}

#[test]
fn recording_has_foxglove_schemas_and_round_trips_through_replay() {
    let r = record_sample("a");
    let data = std::fs::read(&r.path).unwrap();

    // Read the file back with the `mcap` crate, as Foxglove would.
    let mut by_topic: BTreeMap<String, Vec<(String, String, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().map_or(String::new(), |s| s.name.clone());
        by_topic.entry(m.channel.topic.clone()).or_default().push((
            schema,
            m.channel.message_encoding.clone(),
            m.data.to_vec(),
        ));
    }
    let lsp = &by_topic[&format!("/{}", r.range_topic)];
    assert_eq!(lsp.len(), 10);
    for ((schema, enc, bytes), img) in lsp.iter().zip(&r.images) {
        assert_eq!((schema.as_str(), enc.as_str()), ("foxglove.PointCloud", "protobuf"));
        let cloud = PointCloud::decode(bytes.as_slice()).unwrap();
        assert_eq!(cloud.frame_id, "lsp");
        let mut expect = vec![[0.0f32; 3]; 6];
        let k = range::map_to_sensor(&r.model, img.view(), &mut expect).unwrap();
        assert_eq!(cloud.point_stride, 12);
        let got: Vec<[f32; 3]> = cloud
            .data
            .chunks_exact(12)
            .map(|c| [0, 4, 8].map(|o| f32::from_le_bytes(c[o..o + 4].try_into().unwrap())))
            .collect();
        // Rounded to the quantum (the clouds are for viewers; the range image is kept exactly).
        assert_eq!(got.len(), k);
        let q = syncscan_record::CLOUD_QUANTUM_M;
        for (g, e) in got.iter().flatten().zip(expect[..k].iter().flatten()) {
            assert!((g - e).abs() <= q / 2.0, "{g} vs {e}");
            assert_eq!((g / q).fract(), 0.0, "{g} is not on the grid");
        }
    }
    let range_imgs = &by_topic[&format!("/{}/range", r.range_topic)];
    let ri = RawImage::decode(range_imgs[0].2.as_slice()).unwrap();
    assert_eq!((ri.encoding.as_str(), ri.width, ri.height), ("32FC1", 3, 2));

    let poses = &by_topic[&format!("/{}", r.pose_topic)];
    assert_eq!(poses[0].0, "foxglove.PoseInFrame");
    let p = PoseInFrame::decode(poses[3].2.as_slice()).unwrap();
    assert_eq!(p.pose.unwrap().position.unwrap().x, 3.0);
    let tf: Vec<_> = by_topic["/tf"]
        .iter()
        .flat_map(|m| FrameTransforms::decode(m.2.as_slice()).unwrap().transforms)
        .collect();
    assert_eq!(tf.len(), 10);
    assert_eq!(
        (tf[0].parent_frame_id.as_str(), tf[0].child_frame_id.as_str()),
        ("world", r.pose_topic.as_str())
    );
    let imgs = &by_topic[&format!("/{}", r.image_topic)];
    let im = RawImage::decode(imgs[2].2.as_slice()).unwrap();
    assert_eq!(
        (im.encoding.as_str(), im.width, im.height, im.step, im.data.len()),
        ("rgb8", 16, 8, 48, 384)
    );
    assert_eq!(im.data[0], 2);

    // The raw wire channels hold the published entries: poses whole, range images and images
    // stored once (their 48-byte header; the rest is in the Foxglove message).
    for (topic, orig) in &r.originals {
        let raw: Vec<Vec<u8>> = by_topic[&format!("syncscan/{topic}")]
            .iter()
            .map(|m| m.2.clone())
            .collect();
        let once = topic == &r.range_topic || topic == &r.image_topic;
        let expect: Vec<Vec<u8>> = orig
            .iter()
            .map(|o| {
                if once {
                    o[..wire::HEADER_LEN].to_vec()
                } else {
                    o.clone()
                }
            })
            .collect();
        assert_eq!(raw, expect, "{topic}");
        assert_eq!(by_topic[&format!("syncscan/{topic}")][0].1, "syncscan-wire-v1");
    }
    // `Entries` rebuilds every entry byte for byte.
    let mut rebuilt: BTreeMap<String, Vec<Vec<u8>>> = BTreeMap::new();
    let mut entries = syncscan_record::Entries::new();
    for m in mcap::MessageStream::new(&data).unwrap() {
        if let Some(e) = entries.push(m.unwrap()).unwrap() {
            rebuilt.entry(e.topic.to_string()).or_default().push(e.data.to_vec());
        }
    }
    assert_eq!(entries.pending(), 0);
    for (topic, orig) in &r.originals {
        assert_eq!(&rebuilt[topic], orig, "{topic}");
    }
    assert_eq!(by_topic[&format!("syncscan/{}.info", r.range_topic)].len(), 1);

    // Replay at 4x under a prefix, with readers attached before it starts.
    let prefix = format!("re{}.", std::process::id());
    let options = ReplayOptions {
        rate: 4.0,
        topic_prefix: prefix.clone(),
        ..Default::default()
    };
    let mut replayer = Replayer::open(&r.path, &options).unwrap();
    let mut readers: BTreeMap<String, FifoReader> = r
        .originals
        .keys()
        .map(|t| {
            (
                t.clone(),
                FifoReader::open(&format!("{prefix}{t}"), FifoOptions::default()).unwrap(),
            )
        })
        .collect();
    let span = replayer.recorded_span();
    assert!(span >= Duration::from_millis(90), "recorded span {span:?}");
    let summary = replayer.run(&AtomicBool::new(false)).unwrap();
    // Entries are published no earlier than their scaled recorded offsets: a lower bound only.
    assert!(summary.elapsed >= span.div_f64(4.0).saturating_sub(Duration::from_millis(1)));
    assert!(!summary.stopped);
    for (topic, orig) in &r.originals {
        let reader = readers.get_mut(topic).unwrap();
        let mut got = Vec::new();
        while got.len() < orig.len() {
            match reader.next_timeout(Duration::from_secs(30)).unwrap() {
                Some(e) => got.push(e.bytes().to_vec()),
                None => panic!("watchdog: replayed {topic} stalled after {}", got.len()),
            }
        }
        assert_eq!(&got, orig, "{topic}");
    }
    let info_topic = format!("{prefix}{}.info", r.range_topic);
    assert!(syncscan_shm::admin::inspect(&info_topic).unwrap().written >= 1);
}

#[test]
fn corrupt_or_foreign_files_are_clear_errors() {
    let r = record_sample("b");
    let good = std::fs::read(&r.path).unwrap();
    let p = tmp("bad.mcap");
    let options = ReplayOptions {
        topic_prefix: format!("bad{}.", std::process::id()),
        ..Default::default()
    };

    std::fs::write(&p, b"definitely not mcap").unwrap();
    assert!(matches!(Replayer::open(&p, &options), Err(ReplayError::Mcap { .. })));

    std::fs::write(&p, &good[..good.len() / 2]).unwrap();
    let err = Replayer::open(&p, &options).unwrap_err();
    assert!(
        matches!(err, ReplayError::Mcap { .. } | ReplayError::Corrupt { .. }),
        "{err}"
    );
    assert!(err.to_string().contains("not a valid MCAP"), "{err}");

    // Flipping bytes anywhere must give an error or a replayable file, never a panic.
    for k in (8..good.len() - 8).step_by(good.len() / 97 + 1) {
        let mut bad = good.clone();
        bad[k] ^= 0x5a;
        std::fs::write(&p, &bad).unwrap();
        let _ = Replayer::open(&p, &options);
    }

    assert!(matches!(
        Replayer::open(tmp("missing.mcap"), &options),
        Err(ReplayError::Io { .. })
    ));
    let bad_rate = ReplayOptions {
        rate: 0.0,
        ..options.clone()
    };
    assert!(matches!(
        Replayer::open(&r.path, &bad_rate),
        Err(ReplayError::BadRate(_))
    ));

    // A valid MCAP without syncscan channels.
    let foreign = tmp("foreign.mcap");
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&foreign).unwrap())).unwrap();
        let ch = w.add_channel(0, "/other", "json", &Default::default()).unwrap();
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: ch,
                sequence: 0,
                log_time: 1,
                publish_time: 1,
            },
            b"{}",
        )
        .unwrap();
        w.finish().unwrap();
    }
    assert!(matches!(
        Replayer::open(&foreign, &options),
        Err(ReplayError::NothingToReplay { .. })
    ));
}

#[test]
fn a_replay_knows_the_recordings_wall_clock_and_shifts_only_when_asked() {
    let r = record_sample("w");
    let options = ReplayOptions {
        topic_prefix: format!("wc{}.", std::process::id()),
        ..Default::default()
    };
    let mut rp = Replayer::open(&r.path, &options).unwrap();
    // No offset was given to the recorder: it took the first entry's arrival minus its stamp
    // and kept it in the metadata, which the replay reads back.
    let meta_offset = {
        let data = std::fs::read(&r.path).unwrap();
        let mut found = None;
        for rec in mcap::read::LinearReader::new(&data).unwrap() {
            if let mcap::records::Record::Metadata(m) = rec.unwrap() {
                if m.name == syncscan_record::METADATA_NAME {
                    found = m
                        .metadata
                        .get(syncscan_record::OFFSET_KEY)
                        .map(|v| v.parse::<i64>().unwrap());
                }
            }
        }
        found.expect("the recording has the syncscan metadata")
    };
    assert_eq!(
        rp.wall_clock_offset_ns(),
        Some((meta_offset, syncscan_record::OffsetSource::Metadata))
    );
    let first = rp.first_log_time_ns().unwrap();
    assert_eq!(rp.time_shift_ns(first + 5_000_000_000), 5_000_000_000);
    assert_eq!(rp.time_shift_ns(first), 0);
    // The descriptions are there before the run, for a viewer to advertise every channel.
    let infos: Vec<&str> = rp.sensor_infos().iter().map(|(t, _, _)| t.as_str()).collect();
    assert_eq!(infos, vec![format!("{}.info", r.range_topic).as_str()]);
    // The entries go out unchanged (original stamps), and the hook sees each with its
    // recorded log time, in order.
    let mut seen: Vec<(String, Vec<u8>, u64)> = Vec::new();
    let s = rp
        .run_with(&AtomicBool::new(false), |t, b, l| {
            seen.push((t.to_owned(), b.to_vec(), l))
        })
        .unwrap();
    assert!(!s.stopped);
    assert!(seen.windows(2).all(|w| w[0].2 <= w[1].2));
    assert_eq!(seen.first().map(|e| e.2), Some(first));
    // The first data stamp is 1 s of the global clock: the offset is its arrival minus 1 s
    // (its written log time is that arrival or, made non-decreasing, a little later).
    let first_data = seen.iter().find(|e| !e.0.ends_with(".info")).unwrap().2 as i64;
    assert!(first_data - 1_000_000_000 >= meta_offset, "{first_data} {meta_offset}");
    assert!(meta_offset > first as i64 - 61_000_000_000, "{first} {meta_offset}");
    for (topic, originals) in &r.originals {
        let got: Vec<&Vec<u8>> = seen.iter().filter(|e| &e.0 == topic).map(|e| &e.1).collect();
        assert_eq!(got, originals.iter().collect::<Vec<_>>(), "{topic}");
    }
}

#[test]
fn a_recording_without_the_metadata_gets_its_offset_from_the_entries() {
    let path = tmp("no-metadata.mcap");
    let stamps = [
        (5_000_000_000i64, 1_700_000_006_000_000_000u64),
        (6_000_000_000, 1_700_000_006_900_000_000),
    ];
    {
        let mut w = mcap::Writer::new(std::io::BufWriter::new(std::fs::File::create(&path).unwrap())).unwrap();
        let ch = w
            .add_channel(
                0,
                "syncscan/old.tracker",
                syncscan_record::WIRE_ENCODING,
                &Default::default(),
            )
            .unwrap();
        for (i, (stamp, log_time)) in stamps.iter().enumerate() {
            let pm = PoseMsg {
                quality: 1.0,
                world_t_local: Pose::identity(),
            };
            let meta = Meta {
                sensor_id: 3,
                sequence: i as u64,
                stamp: Stamp(*stamp),
                sync: SyncKind::SSynced,
            };
            let buf = wire::encode_to_buf(&Message::Pose(pm), &meta).unwrap();
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: i as u32,
                    log_time: *log_time,
                    publish_time: *log_time,
                },
                buf.as_slice(),
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    let options = ReplayOptions {
        topic_prefix: format!("nm{}.", std::process::id()),
        ..Default::default()
    };
    let rp = Replayer::open(&path, &options).unwrap();
    // The smallest arrival minus stamp: 1_700_000_000.9 s (the second entry came sooner).
    assert_eq!(
        rp.wall_clock_offset_ns(),
        Some((1_700_000_000_900_000_000, syncscan_record::OffsetSource::Entries))
    );
    assert_eq!(rp.source_topics(), vec!["old.tracker".to_string()]);
}
