//! The `rosbag` driver of the protocol bridge on real bags (`SYNCSCAN_TEST_DATA`): the Husky's
//! Odometry (ROS 1) and evo's tf chain (ROS 2 sqlite3) played in virtual time give the entries
//! `rosbag play` gives (same conversion), stamped by record time, header stamp or the clock
//! stamper; counts and stamps equal what `rosbags` read (the reference JSON). Bad parameters are
//! errors naming the bag, the topic or the field.

mod common;

use serde_json::{json, Value};
use syncscan_core::wire::{decode, Message};
use syncscan_core::{SensorKind, SyncKind};
use syncscan_rosbag::Bag;
use syncscan_sensors::bridge::drivers::rosbag::split_topics;
use syncscan_sensors::bridge::{drivers, DriverArgs, DriverError, ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::ros::{PlayOptions, PlaySink, Player, StampMode};
use syncscan_sensors::sim::Pace;

const HUSKY: &str = "rosbags/robot_localization_test1.bag";
const TF_ROS2: &str = "trajectories/bags/tf_example";

/// Runs the driver in virtual time over the whole bag into memory.
fn drive(params: Value) -> syncscan_sensors::bridge::StreamReport {
    let mut b = ProtocolBridge::new();
    b.add_from_registry("rosbag", &params, None).unwrap();
    let cfg = RunConfig {
        pace: Pace::Virtual,
        duration_ns: 3600 * 1_000_000_000,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 100_000 },
    };
    b.run(&cfg).unwrap().remove(0)
}

fn stamps(r: &syncscan_sensors::bridge::StreamReport) -> Vec<i64> {
    r.kept
        .iter()
        .map(|b| decode(b.as_slice()).unwrap().0.meta.stamp.0)
        .collect()
}

fn poses(bufs: &[syncscan_core::wire::AlignedBuf]) -> Vec<[f64; 7]> {
    bufs.iter()
        .map(|b| {
            let Message::Pose(p) = decode(b.as_slice()).unwrap().1 else {
                panic!("not a pose")
            };
            let (t, q) = (p.world_t_local.translation(), p.world_t_local.rotation());
            [t[0], t[1], t[2], q.i, q.j, q.k, q.w]
        })
        .collect()
}

fn reference() -> Value {
    serde_json::from_slice(&common::data("rosbags/robot_localization_test1.reference.json")).unwrap()
}

#[test]
fn husky_odometry_plays_as_rosbag_play_does_with_each_stamp_mode() {
    if !common::need(&[HUSKY, "rosbags/robot_localization_test1.reference.json"]) {
        return;
    }
    let path = common::data_path(HUSKY);
    let r = reference();
    let odom = &r["topics"]["/husky_velocity_controller/odom [nav_msgs/msg/Odometry]"];
    let count = odom["count"].as_u64().unwrap() as usize;
    let t0 = r["start_time_ns"].as_i64().unwrap();
    let params = |stamps: &str| {
        json!({
            "name": "odom",
            "path": path,
            "topics": { "/husky_velocity_controller/odom": "odom" },
            "stamps": stamps,
        })
    };
    // Record time: the bag's first message is global 0.
    let rec = drive(params("record"));
    assert_eq!(rec.kind, SensorKind::Pose);
    assert_eq!(rec.info.name, "odom");
    assert_eq!(rec.info.sync, SyncKind::Unsynced);
    assert_eq!(rec.entries as usize, count);
    assert_eq!(rec.kept.len(), count);
    let s = stamps(&rec);
    assert_eq!(s[0], odom["first_bag_time_ns"].as_i64().unwrap() - t0);
    assert_eq!(*s.last().unwrap(), odom["last_bag_time_ns"].as_i64().unwrap() - t0);
    // Header stamps mapped as is.
    let hdr = drive(params("header"));
    assert_eq!(hdr.info.sync, SyncKind::SSynced);
    let h = stamps(&hdr);
    assert_eq!(h.len(), count);
    assert_eq!(h[0], odom["first_header_stamp_ns"].as_i64().unwrap() - t0);
    // The clock stamper: never after the record time, and close to the header stamps (this bag's
    // clocks agree to a few ms).
    let clk = drive(params("clock"));
    let c = stamps(&clk);
    assert_eq!(c.len(), count);
    for k in 0..count {
        assert!(
            c[k] <= s[k],
            "entry {k}: clock stamp {} after record time {}",
            c[k],
            s[k]
        );
    }
    let tail = &c[count / 2..];
    let worst = tail
        .iter()
        .zip(&h[count / 2..])
        .map(|(a, b)| (a - b).abs())
        .max()
        .unwrap();
    assert!(worst < 50_000_000, "clock stamps {worst} ns from the header stamps");
    // The same poses as `rosbag play` (one conversion).
    let bag = Bag::open(&path).unwrap();
    let opts = PlayOptions {
        topics: vec![("/husky_velocity_controller/odom".into(), "odom".into())],
        rate: None,
        stamps: StampMode::Record,
        sink: PlaySink::Memory,
        ..PlayOptions::default()
    };
    let (played, err) = Player::open(&bag, opts).unwrap().run(None);
    assert!(err.is_none());
    assert_eq!(poses(&played[0].kept), poses(&rec.kept));
    // Positions equal rosbags' (first and last message).
    let p = poses(&rec.kept);
    for (got, want) in [
        (&p[0], &odom["examples"][0]["position"]),
        (&p[count - 1], &odom["last_position"]),
    ] {
        for k in 0..3 {
            common::close("position", got[k], want[k].as_f64().unwrap(), 1e-9);
        }
    }
}

#[test]
fn ros2_tf_chain_plays_with_parent_and_child() {
    if !common::need(&[TF_ROS2]) {
        return;
    }
    let path = common::data_path(TF_ROS2);
    let params = json!({
        "name": "base",
        "path": path,
        "topic": "/tf",
        "parent": "odom",
        "child": "base_link",
        "stamps": "header",
        "rate": 2.0,
    });
    let r = drive(params);
    assert_eq!(r.kind, SensorKind::Pose);
    assert!(r.entries > 100, "{} entries", r.entries);
    // Same poses as `rosbag play` of the same chain.
    let bag = Bag::open(&path).unwrap();
    let opts = PlayOptions {
        topics: vec![("/tf".into(), "base".into())],
        rate: None,
        stamps: StampMode::Header,
        parent: Some("odom".into()),
        child: Some("base_link".into()),
        sink: PlaySink::Memory,
        ..PlayOptions::default()
    };
    let (played, _) = Player::open(&bag, opts).unwrap().run(None);
    assert_eq!(played[0].published, r.entries);
    assert_eq!(poses(&played[0].kept), poses(&r.kept));
    // Rate 2: global time runs at twice the record time.
    let (t0, _) = bag.time_range().unwrap();
    let play_stamps: Vec<i64> = played[0]
        .kept
        .iter()
        .map(|b| decode(b.as_slice()).unwrap().0.meta.stamp.0)
        .collect();
    for (a, b) in stamps(&r).iter().zip(&play_stamps) {
        assert!((a - (b - t0) / 2).abs() <= 1, "{a} vs ({b} - {t0}) / 2");
    }
}

fn create_err(params: Value) -> String {
    match drivers::create(
        "rosbag",
        &DriverArgs {
            id: 1,
            params: &params,
            world: None,
            prefix: None,
        },
    ) {
        Err(e @ DriverError::Config { .. }) => e.to_string(),
        Err(e) => panic!("not a config error: {e}"),
        Ok(_) => panic!("accepted {params}"),
    }
}

#[test]
fn bad_parameters_name_the_bag_topic_or_field() {
    let e = create_err(json!({ "path": "/nonexistent/x.bag", "topic": "/scan" }));
    assert!(e.contains("/nonexistent/x.bag") && e.contains("no such bag"), "{e}");
    let e = create_err(json!({ "path": "/tmp", "topics": { "/a": "a", "/b": "b" } }));
    assert!(e.contains("2 topics"), "{e}");
    let e = create_err(json!({ "path": "/tmp", "topic": "/a", "rate": 0.0 }));
    assert!(e.contains("rate"), "{e}");
    let e = create_err(json!({ "path": "/tmp", "topic": "/a", "stamps": "gps" }));
    assert!(e.contains("clock, header or record"), "{e}");
    let e = create_err(json!({ "path": "/tmp" }));
    assert!(e.contains("topic"), "{e}");
    // A file that is no bag.
    let junk = std::env::temp_dir().join(format!("test-rosbag-junk-{}.bag", std::process::id()));
    std::fs::write(&junk, b"not a bag at all").unwrap();
    let e = create_err(json!({ "path": junk, "topic": "/a" }));
    std::fs::remove_file(&junk).unwrap();
    assert!(e.contains(&junk.display().to_string()), "{e}");
    if !common::need(&[HUSKY]) {
        return;
    }
    let path = common::data_path(HUSKY);
    let e = create_err(json!({ "path": path, "topic": "/scan" }));
    assert!(e.contains("\"/scan\"") && e.contains("/imu/data"), "{e}");
}

#[test]
fn topics_split_into_one_driver_each() {
    let p = json!({ "path": "x.bag", "topics": { "/scan": "lms", "/tf": "pose" }, "rate": 2.0 });
    let parts = split_topics(&p).unwrap().unwrap();
    let names: Vec<&str> = parts.iter().map(|(s, _)| s.as_str()).collect();
    assert_eq!(names, ["lms", "pose"]);
    assert_eq!(parts[1].1["topics"], json!({ "/tf": "pose" }));
    assert_eq!(parts[1].1["rate"], json!(2.0));
    assert!(split_topics(&json!({ "path": "x", "topic": "/a" })).unwrap().is_none());
    assert!(split_topics(&json!({ "topics": {} })).is_err());
    assert!(split_topics(&json!({ "topics": { "/a": 3 } })).is_err());
    assert!(split_topics(&json!({ "topic": "/a", "topics": { "/a": "a" } })).is_err());
}

/// Sums of `key`'s components over typed entries, as the reference sums them.
fn sum3(v: &[[f64; 3]]) -> [f64; 3] {
    v.iter().fold([0.0; 3], |a, x| [a[0] + x[0], a[1] + x[1], a[2] + x[2]])
}

fn assert_close_all(what: &str, got: &[f64], want: &Value) {
    let want: Vec<f64> = want.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(got.len(), want.len(), "{what}");
    for (i, (a, b)) in got.iter().zip(&want).enumerate() {
        // The reference rounds sums to 6 decimals; single values are exact.
        common::close(&format!("{what}[{i}]"), *a, *b, 1e-9);
    }
}

#[test]
fn husky_imu_and_navsatfix_play_as_typed_entries_equal_to_rosbags() {
    if !common::need(&[HUSKY, "rosbags/robot_localization_test1.reference.json"]) {
        return;
    }
    let path = common::data_path(HUSKY);
    let r = reference();
    let bag = Bag::open(&path).unwrap();
    let opts = PlayOptions {
        topics: vec![("/imu/data".into(), "imu".into()), ("/fix".into(), "gps".into())],
        rate: None,
        stamps: StampMode::Header,
        sink: PlaySink::Memory,
        ..PlayOptions::default()
    };
    let (reports, err) = Player::open(&bag, opts).unwrap().run(None);
    assert!(err.is_none(), "{err:?}");
    let rep = |t: &str| reports.iter().find(|s| s.topic == t).unwrap();

    // Imu: every message an `imu` entry, header stamps exact, values equal rosbags'.
    let want = &r["topics"]["/imu/data [sensor_msgs/msg/Imu]"];
    let imu = rep("/imu/data");
    assert_eq!((imu.kind, imu.skipped), ("imu", 0), "{:?}", imu.note);
    assert_eq!(imu.info.as_ref().unwrap().kind, SensorKind::Imu);
    assert_eq!(imu.published, want["count"].as_u64().unwrap());
    let entries: Vec<(i64, syncscan_core::wire::ImuMsg)> = imu
        .kept
        .iter()
        .map(|b| match decode(b.as_slice()).unwrap() {
            (h, Message::Imu(m)) => (h.meta.stamp.0, m),
            (_, other) => panic!("not an imu entry: {other:?}"),
        })
        .collect();
    assert_eq!(entries[0].0, want["first_header_stamp_ns"].as_i64().unwrap());
    assert_eq!(
        entries.last().unwrap().0,
        want["last_header_stamp_ns"].as_i64().unwrap()
    );
    for (k, ex) in want["examples"].as_array().unwrap().iter().enumerate() {
        let (stamp, m) = &entries[k];
        assert_eq!(*stamp, ex["stamp_ns"].as_i64().unwrap(), "imu example {k}");
        assert_close_all("orientation_xyzw", &m.orientation_xyzw, &ex["orientation_xyzw"]);
        assert_close_all("angular_velocity", &m.angular_velocity, &ex["angular_velocity"]);
        assert_close_all(
            "linear_acceleration",
            &m.linear_acceleration,
            &ex["linear_acceleration"],
        );
    }
    let sums = &want["sums"];
    let av: Vec<[f64; 3]> = entries.iter().map(|e| e.1.angular_velocity).collect();
    let la: Vec<[f64; 3]> = entries.iter().map(|e| e.1.linear_acceleration).collect();
    let q = entries.iter().fold([0.0; 4], |a, e| {
        let o = e.1.orientation_xyzw;
        [a[0] + o[0], a[1] + o[1], a[2] + o[2], a[3] + o[3]]
    });
    let round6 = |v: &[f64]| v.iter().map(|x| (x * 1e6).round() / 1e6).collect::<Vec<_>>();
    assert_close_all("sum angular_velocity", &round6(&sum3(&av)), &sums["angular_velocity"]);
    assert_close_all(
        "sum linear_acceleration",
        &round6(&sum3(&la)),
        &sums["linear_acceleration"],
    );
    assert_close_all("sum orientation_xyzw", &round6(&q), &sums["orientation_xyzw"]);

    // NavSatFix: every message a `gnss_fix` entry with rosbags' latitude, longitude, altitude
    // and status.
    let want = &r["topics"]["/fix [sensor_msgs/msg/NavSatFix]"];
    let fix = rep("/fix");
    assert_eq!((fix.kind, fix.skipped), ("gnss", 0), "{:?}", fix.note);
    assert_eq!(fix.published, want["count"].as_u64().unwrap());
    let fixes: Vec<(i64, syncscan_core::wire::GnssFixMsg)> = fix
        .kept
        .iter()
        .map(|b| match decode(b.as_slice()).unwrap() {
            (h, Message::GnssFix(g)) => (h.meta.stamp.0, g),
            (_, other) => panic!("not a gnss fix: {other:?}"),
        })
        .collect();
    assert_eq!(fixes[0].0, want["first_header_stamp_ns"].as_i64().unwrap());
    assert_eq!(fixes.last().unwrap().0, want["last_header_stamp_ns"].as_i64().unwrap());
    for (k, ex) in want["examples"].as_array().unwrap().iter().enumerate() {
        let (stamp, g) = &fixes[k];
        assert_eq!(*stamp, ex["stamp_ns"].as_i64().unwrap(), "fix example {k}");
        assert_eq!(g.latitude_deg, ex["lat"].as_f64().unwrap());
        assert_eq!(g.longitude_deg, ex["lon"].as_f64().unwrap());
        assert_eq!(g.altitude_m, ex["alt"].as_f64().unwrap());
        assert_eq!(i64::from(g.status), ex["status"].as_i64().unwrap());
    }
    let s = fixes.iter().fold([0.0; 3], |a, (_, g)| {
        [a[0] + g.latitude_deg, a[1] + g.longitude_deg, a[2] + g.altitude_m]
    });
    let sums = &want["sums"];
    assert_close_all(
        "sum lat lon alt",
        &round6(&s),
        &json!([sums["latitude"], sums["longitude"], sums["altitude"]]),
    );
}
