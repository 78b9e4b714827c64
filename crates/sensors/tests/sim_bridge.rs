//! The simulated 3D-Modeller through the protocol bridge, in virtual time: the rate and
//! stamp targets, a conformance check run for every registry driver, the data landing on the
//! true surfaces, and bad configurations failing with clear errors.

mod common;

use std::sync::Arc;

use syncscan_core::range::map_to_world_via;
use syncscan_core::wire::{decode, Message, MsgType};
use syncscan_core::{SensorKind, SensorModel};
use syncscan_scene::Vec3;
use syncscan_sensors::bridge::drivers::{self, REGISTRY};
use syncscan_sensors::bridge::{
    DriverArgs, DriverError, ProtocolBridge, RunConfig, SinkConfig, StampMethod, SIM_MODELLER,
};
use syncscan_sensors::sim::{Motion, Pace, SimWorld};

const S: i64 = 1_000_000_000;

fn world(scene: &str, motion: Motion) -> Arc<SimWorld> {
    Arc::new(SimWorld::builtin(scene, motion, 7).expect("world"))
}

fn virtual_run(seconds: i64, warmup: i64, keep: usize) -> RunConfig {
    RunConfig {
        pace: Pace::Virtual,
        duration_ns: seconds * S,
        warmup_ns: warmup * S,
        sink: SinkConfig::Memory { keep },
    }
}

/// Small images for the camera-like drivers (timing does not depend on the resolution, and
/// test builds should stay quick).
fn small_params(driver: &str) -> serde_json::Value {
    match driver {
        "sim_stereo" => serde_json::json!({"width": 64, "height": 48, "f": 52.5}),
        "sim_tof" => serde_json::json!({"width": 44, "height": 36, "f": 50.0}),
        "sim_rgb" => serde_json::json!({"width": 32, "height": 24, "f": 26.0}),
        // The real-device drivers replay the shared captures (they need no world).
        "natnet" => serde_json::json!({"capture": data("natnet/mocapframe_packet_v3.bin")}),
        "ouster" => serde_json::json!({
            "capture": data("lidar/OS-1-32-G_v2.1.1_1024x10.pcap"),
            "metadata": data("lidar/OS-1-32-G_v2.1.1_1024x10.json"),
            "replay": "fast",
        }),
        // The sample's product byte (0x1e) names no model: the model is given.
        "vlp16" => serde_json::json!({"capture": data("lidar/VLI-16-one-packet.pcap"), "model": "VLP16"}),
        "velodyne" => serde_json::json!({
            "capture": concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data/velodyne/mrpt_sample_velodyne_hdl32.pcap"),
            "replay": "fast",
        }),
        "dtrack" => serde_json::json!({"capture": data("dtrack/samples.txt")}),
        "sick_lms" => serde_json::json!({
            "capture": concat!(env!("CARGO_MANIFEST_DIR"), "/testdata/sick/measured_values_cm.bin"),
            "values": 5,
        }),
        "sick_cola" => serde_json::json!({
            "capture": concat!(
                env!("CARGO_MANIFEST_DIR"),
                "/../../tests/data/sick/20210302_lms111.pcapng.json.device_to_host.cola_b.bin"
            ),
            "replay": "fast",
        }),
        // A bag in the repository: its LaserScan topic.
        "rosbag" => serde_json::json!({
            "path": concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/data/laserscan/pushbroom.bag"),
            "topic": "/scan",
        }),
        _ => serde_json::Value::Null,
    }
}

/// A file of the data set (the repository's `tests/data`, see `common::data_path`).
fn data(rel: &str) -> String {
    common::data_path(rel)
}

/// The simulated 3D-Modeller with [`small_params`].
fn small_modeller(w: &Arc<SimWorld>) -> ProtocolBridge {
    let mut b = ProtocolBridge::new();
    for d in SIM_MODELLER {
        b.add_from_registry(d, &small_params(d), Some(w)).unwrap();
    }
    b
}

#[test]
fn every_stream_meets_its_rate_and_stamp_targets() {
    let w = world("object", Motion::Sweep);
    let reports = small_modeller(&w).run(&virtual_run(20, 10, 0)).unwrap();
    assert_eq!(reports.len(), SIM_MODELLER.len());
    for r in &reports {
        let rel = (r.rate_hz - r.nominal_hz).abs() / r.nominal_hz;
        assert!(
            rel <= 0.02,
            "{}: rate {} vs nominal {}",
            r.stream,
            r.rate_hz,
            r.nominal_hz
        );
        let expected = r.nominal_hz * 20.0;
        assert!(
            r.entries as f64 > 0.97 * expected - 2.0,
            "{}: {} entries",
            r.stream,
            r.entries
        );
        let p99 = r.stamp_err.p99_ns;
        let limit = match r.method {
            StampMethod::HSynced => 200,
            StampMethod::SSynced => 20_000,
            StampMethod::UnsyncedClock | StampMethod::DeviceClockPps => 100_000,
            // Naive arrival stamping would be off by the link's jitter (a 20 ms tail).
            StampMethod::UnsyncedArrival => 2_000_000,
        };
        assert!(
            r.stamp_err.count > 0 && p99 <= limit,
            "{}: p99 {p99} ns > {limit} ns",
            r.stream
        );
    }
}

/// The same checks for every driver of the registry, each alone: what it describes is what it
/// writes.
#[test]
fn every_registry_driver_writes_what_it_describes() {
    let w = world("tabletop", Motion::Robot);
    for entry in REGISTRY {
        let mut b = ProtocolBridge::new();
        b.add_from_registry(entry.name, &small_params(entry.name), Some(&w))
            .unwrap();
        let r = b.run(&virtual_run(2, 0, 1000)).unwrap().remove(0);
        assert!(
            r.entries > 0 && r.kept.len() as u64 == r.entries.min(1000),
            "{}",
            entry.name
        );
        assert_eq!(r.info.sync, r.method.sync_kind());
        let mut last_seq = None;
        let mut last_stamp = None;
        for buf in &r.kept {
            let (h, msg) = decode(buf.as_slice()).unwrap_or_else(|e| panic!("{}: {e}", entry.name));
            assert_eq!(h.meta.sensor_id, r.info.id);
            assert_eq!(h.meta.sync, r.info.sync);
            if let Some(s) = last_seq {
                assert_eq!(h.meta.sequence, s + 1, "{}: sequences are consecutive", entry.name);
            }
            last_seq = Some(h.meta.sequence);
            if let Some(t) = last_stamp {
                assert!(h.meta.stamp > t, "{}: stamps increase", entry.name);
            }
            last_stamp = Some(h.meta.stamp);
            match (r.info.kind, &r.info.model, msg) {
                (SensorKind::Range, SensorModel::Range { nu, nv, model }, Message::RangeImage(v)) => {
                    assert_eq!((v.nu(), v.nv()), (*nu, *nv));
                    model.validate(*nu, *nv).unwrap();
                }
                (SensorKind::Pose, SensorModel::None, Message::Pose(p)) => {
                    assert!((0.0..=1.0).contains(&p.quality));
                }
                (SensorKind::Image, SensorModel::Camera(c), Message::Image(img)) => {
                    assert_eq!((img.width, img.height), (c.width, c.height));
                }
                (k, _, m) => panic!("{}: kind {k:?} wrote {:?}", entry.name, m.msg_type()),
            }
        }
    }
}

#[test]
fn range_data_lands_on_the_true_surfaces() {
    let w = world("object", Motion::Sweep);
    let mut b = ProtocolBridge::new();
    b.add_from_registry("sim_lsp", &serde_json::Value::Null, Some(&w))
        .unwrap();
    b.add_from_registry(
        "sim_tof",
        &serde_json::json!({"width": 88, "height": 72, "f": 100.0}),
        Some(&w),
    )
    .unwrap();
    let reports = b.run(&virtual_run(3, 0, 20)).unwrap();
    for r in &reports {
        let SensorModel::Range { model, .. } = &r.info.model else {
            panic!()
        };
        let mut near = 0usize;
        let mut total = 0usize;
        for buf in &r.kept {
            let (h, msg) = decode(buf.as_slice()).unwrap();
            let Message::RangeImage(view) = msg else { panic!() };
            // The true rig pose at the stamp (h-synced stamps are within 200 ns of the truth).
            let pose = w.rig_pose(h.meta.stamp);
            let mut pts = vec![[0f32; 3]; view.data().len()];
            let n = map_to_world_via(model, view, &pose, &r.info.local_t_sensor, &mut pts).unwrap();
            for p in &pts[..n] {
                let d = w.scene.distance(&Vec3::new(p[0], p[1], p[2])).unwrap().distance;
                total += 1;
                // Four sigma of each sensor's noise at its range.
                near += (d < if r.stream == "lsp" { 0.003 } else { 0.03 }) as usize;
            }
        }
        assert!(total > 1000, "{}: {total} points", r.stream);
        assert!(
            near as f64 >= 0.99 * total as f64,
            "{}: {near} of {total} near the surface",
            r.stream
        );
    }
}

#[test]
fn dark_surfaces_and_grazing_views_drop_out() {
    let w = world("object", Motion::Sweep);
    let mut b = ProtocolBridge::new();
    b.add_from_registry(
        "sim_stereo",
        &serde_json::json!({"width": 80, "height": 60, "f": 65.0}),
        Some(&w),
    )
    .unwrap();
    let r = b.run(&virtual_run(2, 0, 10)).unwrap().remove(0);
    let (_, msg) = decode(r.kept[0].as_slice()).unwrap();
    let Message::RangeImage(view) = msg else { panic!() };
    let valid = view.valid_count();
    // Most of the view is the table and the object, but not everything is valid.
    assert!(valid > view.data().len() / 3 && valid < view.data().len(), "{valid}");
}

#[test]
fn bad_configurations_are_clear_errors() {
    let w = world("object", Motion::Sweep);
    let args = |p: &serde_json::Value| {
        drivers::create(
            "sim_lsp",
            &DriverArgs {
                id: 1,
                params: p,
                world: Some(&w),
                prefix: None,
            },
        )
        .err()
    };
    let e = args(&serde_json::json!({"columns": 0})).expect("zero columns fail");
    assert!(matches!(e, DriverError::Config { .. }), "{e}");
    let e = args(&serde_json::json!({"colums": 100})).expect("a typo fails");
    assert!(e.to_string().contains("colums"), "{e}");
    let e = args(&serde_json::json!({"noise": {"max_range_m": -1.0}})).expect("bad noise fails");
    assert!(e.to_string().contains("noise"), "{e}");
    let mut b = ProtocolBridge::new();
    b.add_from_registry("sim_lsp", &serde_json::Value::Null, Some(&w))
        .unwrap();
    assert!(
        b.add_from_registry("sim_lsp", &serde_json::Value::Null, Some(&w))
            .is_err(),
        "duplicate stream"
    );
    assert_eq!(MsgType::RangeImage.name(), "range_image");
}

#[test]
fn runs_are_reproducible() {
    let run = || {
        let w = world("tabletop", Motion::Sweep);
        let mut b = ProtocolBridge::new();
        b.add_from_registry("sim_lsp", &serde_json::Value::Null, Some(&w))
            .unwrap();
        b.run(&virtual_run(1, 0, 100)).unwrap().remove(0)
    };
    let (a, b) = (run(), run());
    assert_eq!(a.entries, b.entries);
    for (x, y) in a.kept.iter().zip(&b.kept) {
        assert_eq!(x.as_slice(), y.as_slice());
    }
}

/// Into real Multi-Buffers: readers of the stream and of its `.info` companion, attached while
/// the bridge runs in real time, see the stamped entries and the stream's SensorInfo.
#[test]
fn streams_go_to_their_own_multi_buffers_with_their_sensor_info() {
    use std::time::Duration;
    let w = world("object", Motion::Sweep);
    let prefix = format!("test-simbridge-{}", std::process::id());
    // The readers below outlive the writer, which then leaves the segments: removed at the end.
    let _segments = syncscan_testdata::SegmentGuard::new([format!("{prefix}.")]);
    let topic = format!("{prefix}.tracker");
    let mut b = ProtocolBridge::new();
    b.add_from_registry("sim_tracker", &serde_json::Value::Null, Some(&w))
        .unwrap();
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns: 2 * S,
        warmup_ns: 0,
        sink: SinkConfig::Shm {
            prefix: prefix.clone(),
            slots: 8,
        },
    };
    let run = std::thread::spawn(move || b.run(&cfg));
    syncscan_shm::wait_for_segment(&topic, Duration::from_secs(20)).unwrap();
    let mut fifo = syncscan_shm::FifoReader::open(&topic, Default::default()).unwrap();
    syncscan_shm::wait_for_segment(&format!("{topic}.info"), Duration::from_secs(20)).unwrap();
    let mut info = syncscan_shm::LatestReader::open(&format!("{topic}.info"), Default::default()).unwrap();
    let lease = info.latest().unwrap().expect("the info entry");
    let (_, msg) = decode(lease.bytes()).unwrap();
    let Message::SensorInfo(si) = msg else {
        panic!("not a SensorInfo")
    };
    assert_eq!((si.name.as_str(), si.kind), ("tracker", SensorKind::Pose));
    drop(lease);
    let mut seen = 0u64;
    let mut gaps = 0u64;
    let mut last_seq = None;
    // Read until the writer closes (the run ends); a watchdog bounds the loop.
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while std::time::Instant::now() < deadline {
        match fifo.next_timeout(Duration::from_millis(200)) {
            Ok(Some(e)) => {
                let (h, msg) = decode(e.bytes()).unwrap();
                assert!(matches!(msg, Message::Pose(_)));
                if let Some(s) = last_seq {
                    assert!(h.meta.sequence > s, "fifo delivers entries in order");
                    gaps += h.meta.sequence - s - 1;
                }
                last_seq = Some(h.meta.sequence);
                seen += 1;
            }
            Ok(None) => {}
            Err(_) => break,
        }
    }
    let r = run.join().unwrap().unwrap().remove(0);
    assert_eq!(r.topic, topic);
    assert!(seen > 0 && seen <= r.entries, "{seen} of {}", r.entries);
    // Every entry after the reader attached was delivered, or counted as lost (never silent;
    // the count may also include entries lost before the first one this reader saw).
    assert!(
        gaps <= fifo.dropped(),
        "{gaps} gaps in the sequence, {} counted losses",
        fifo.dropped()
    );
}
