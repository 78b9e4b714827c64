//! `syncscan rosbag export` and `[record] format = "ros2"` end to
//! end: the simulated 3D-Modeller runs for 3 s with a ROS 2 recording, its recording is exported
//! again by the command, and both bags are read back with `syncscan-rosbag`: every message
//! decodes, per-topic counts equal the recording's entry counts (derived here from the raw wire
//! channels), and every point cloud of a range stream is its range image's valid cells mapped to
//! the sensor frame.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use std::process::Command;

use syncscan_core::wire::{self, AlignedBuf, Message};
use syncscan_core::{range, SensorInfo, SensorKind, SensorModel};
use syncscan_rosbag::msg::{AnyMessage, Encoding, Marker, RosMessage};
use syncscan_rosbag::Bag;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_syncscan")
}

/// The recording's wire entries: `(stream, decoded-from bytes)` in file order.
fn wire_entries(path: &Path) -> Vec<(String, AlignedBuf)> {
    let data = std::fs::read(path).unwrap();
    let mut out = Vec::new();
    // Images, range images and mesh deltas are stored once (the raw channel keeps their first
    // bytes, the Foxglove message the rest): the recorder's own reader puts them together.
    let mut entries = syncscan_record::Entries::new();
    for m in mcap::MessageStream::new(&data).unwrap() {
        if let Some(e) = entries.push(m.unwrap()).unwrap() {
            out.push((e.topic.to_string(), AlignedBuf::from_bytes(&e.data)));
        }
    }
    assert_eq!(entries.pending(), 0, "entries without their stored-once payload");
    out
}

/// `modeller-123.lsp` → `/lsp` (the run prefix dropped).
fn ros_topic(stream: &str) -> String {
    format!("/{}", stream.split_once('.').unwrap().1.replace('.', "/"))
}

fn counts(bag: &Bag) -> BTreeMap<String, u64> {
    bag.info().topics.into_iter().map(|t| (t.topic, t.messages)).collect()
}

#[test]
fn a_ros2_run_and_the_export_command_give_the_recordings_entries() {
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("syncscan-cli-rosexport-{pid}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let modeller =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/modeller.toml")).unwrap();
    let text = modeller.replace(
        "out = \"recording.mcap\"",
        "out = \"recording.mcap\"\nformat = \"ros2\"",
    );
    assert_ne!(text, modeller);
    let pipeline = dir.join("ros2.toml");
    std::fs::write(&pipeline, text).unwrap();
    let run_dir = dir.join("run");
    let out = Command::new(bin())
        .args([
            "run",
            pipeline.to_str().unwrap(),
            "--out",
            run_dir.to_str().unwrap(),
            "--seconds",
            "3",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(summary.get("rosbag2_error").is_none(), "{summary}");
    let run_bag = run_dir.join("rosbag2");
    assert_eq!(summary["files"]["rosbag2"].as_str(), Some(run_bag.to_str().unwrap()));
    assert!(run_bag.join("metadata.yaml").is_file());

    // The command on the same recording.
    let recording = run_dir.join("recording.mcap");
    let bag_dir = dir.join("bag");
    let out = Command::new(bin())
        .args([
            "rosbag",
            "export",
            recording.to_str().unwrap(),
            bag_dir.to_str().unwrap(),
            "--json",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let doc: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["out_dir"].as_str(), Some(bag_dir.to_str().unwrap()));
    let doc_counts: BTreeMap<String, u64> = doc["topics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            assert!(t["type"].as_str().unwrap().contains("/msg/"), "{t}");
            (
                t["topic"].as_str().unwrap().to_string(),
                t["messages"].as_u64().unwrap(),
            )
        })
        .collect();
    let skipped = doc["skipped"].as_u64().unwrap();

    // What the recording holds, per ROS topic, from its raw wire entries.
    let entries = wire_entries(&recording);
    let mut want: BTreeMap<String, u64> = BTreeMap::new();
    let mut infos: HashMap<String, SensorInfo> = HashMap::new();
    let mut images: HashMap<String, Vec<Vec<f32>>> = HashMap::new();
    let mut skipped_here = 0;
    let mut image_count: HashMap<String, u64> = HashMap::new();
    for (topic, buf) in &entries {
        let stream = topic.strip_suffix(".info").unwrap_or(topic).to_string();
        let (_, msg) = wire::decode(buf.as_slice()).unwrap();
        let mut add = |t: String| *want.entry(t).or_insert(0) += 1;
        match msg {
            Message::SensorInfo(i) => {
                if i.kind == SensorKind::Pose {
                    skipped_here += 1;
                } else {
                    add("/tf_static".into());
                }
                infos.entry(stream).or_insert_with(|| i.into_owned());
            }
            Message::RangeImage(r) => {
                add(ros_topic(&stream));
                images.entry(ros_topic(&stream)).or_default().push(r.data().to_vec());
            }
            Message::Pose(p) if p.quality > 0.0 => {
                add(ros_topic(&stream));
                add("/tf".into());
            }
            Message::Image(_) => {
                add(format!("{}/image", ros_topic(&stream)));
                *image_count.entry(stream).or_insert(0) += 1;
            }
            Message::PointBatch(_) | Message::MeshChunk(_) => add(ros_topic(&stream)),
            _ => skipped_here += 1,
        }
    }
    // Camera infos come with the images of streams with a camera model.
    for (stream, n) in &image_count {
        if matches!(infos.get(stream).map(|i| &i.model), Some(SensorModel::Camera(_))) {
            want.insert(format!("{}/camera_info", ros_topic(stream)), *n);
        }
    }
    for t in [
        "/lsp",
        "/stereo",
        "/rgb/image",
        "/rgb/camera_info",
        "/tracker",
        "/tf",
        "/tf_static",
    ] {
        assert!(want.get(t).copied().unwrap_or(0) > 0, "{t} in {want:?}");
    }
    assert_eq!(doc_counts, want);
    assert_eq!(skipped, skipped_here);
    assert_eq!(doc["entries"].as_u64(), Some(entries.len() as u64));

    // Both bags read back: every message decodes; clouds are the mapped valid cells.
    for path in [&bag_dir, &run_bag] {
        let bag = Bag::open(path).unwrap();
        assert_eq!(counts(&bag), want, "{}", path.display());
        let mut nth: HashMap<String, usize> = HashMap::new();
        let mut clouds = 0;
        for m in bag.messages() {
            let m = m.unwrap();
            let conn = &bag.connections()[m.conn];
            if conn.msgtype == Marker::TYPE {
                Marker::decode(m.data.bytes(), Encoding::Cdr).unwrap();
                continue;
            }
            let decoded = bag
                .decode(&m)
                .unwrap()
                .unwrap_or_else(|| panic!("{} ({}) does not decode", conn.topic, conn.msgtype));
            let AnyMessage::PointCloud2(pc) = decoded else { continue };
            let Some(cells) = images.get(&conn.topic) else { continue };
            let k = nth.entry(conn.topic.clone()).or_insert(0);
            let data = &cells[*k];
            *k += 1;
            let stream = entries
                .iter()
                .map(|(t, _)| t.strip_suffix(".info").unwrap_or(t))
                .find(|s| ros_topic(s) == conn.topic)
                .unwrap();
            let info = &infos[stream];
            assert_eq!(pc.header.frame_id, info.name.as_str());
            let SensorModel::Range { nu, nv, model } = &info.model else {
                panic!("{stream}: no range model")
            };
            let view = syncscan_core::RangeImageView::new(*nu, *nv, data).unwrap();
            let mut want_pts = vec![[0.0f32; 3]; data.len()];
            let n = range::map_to_sensor(model, view, &mut want_pts).unwrap();
            assert_eq!(n, view.valid_count());
            assert_eq!(pc.width as usize, n, "{} #{k}", conn.topic);
            for (i, c) in pc.data.chunks_exact(12).enumerate() {
                for (j, w) in want_pts[i].iter().enumerate() {
                    let g = f32::from_le_bytes([c[4 * j], c[4 * j + 1], c[4 * j + 2], c[4 * j + 3]]);
                    assert!(
                        (g - w).abs() <= 1e-6 * (1.0 + w.abs()),
                        "{} point {i}: {g} vs {w}",
                        conn.topic
                    );
                }
            }
            clouds += 1;
        }
        assert_eq!(clouds as u64, want["/lsp"] + want["/stereo"]);
    }

    // A second export into the same directory is refused, naming it.
    let out = Command::new(bin())
        .args([
            "rosbag",
            "export",
            recording.to_str().unwrap(),
            bag_dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not empty") && err.contains(bag_dir.to_str().unwrap()),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
