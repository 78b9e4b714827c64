//! The robot_localization Husky bag (ROS 1, Imu / Odometry / NavSatFix) decoded exactly as the
//! `rosbags` library decodes it: `rosbags/robot_localization_test1.reference.json` of
//! `SYNCSCAN_TEST_DATA` (counts, bag times, header stamps exactly; values within float
//! rounding). Also evo's PoseStamped and tf bags (ROS 1 and the ROS 2 sqlite3 copy of the tf
//! bag): both tf bags give the same messages.

use std::collections::HashMap;
use std::path::PathBuf;

use syncscan_rosbag::msg::AnyMessage;
use syncscan_rosbag::{Bag, Format};

fn data(rel: &str) -> Option<PathBuf> {
    let Some(root) = std::env::var_os("SYNCSCAN_TEST_DATA") else {
        eprintln!("skipped: SYNCSCAN_TEST_DATA is not set");
        return None;
    };
    let p = PathBuf::from(root).join(rel);
    if !p.exists() {
        eprintln!("skipped: {} is missing", p.display());
        return None;
    }
    Some(p)
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + b.abs())
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap()
}

fn i(v: &serde_json::Value) -> i64 {
    v.as_i64().unwrap()
}

#[derive(Default)]
struct Acc {
    count: u64,
    first_bag: i64,
    last_bag: i64,
    first_stamp: i64,
    last_stamp: i64,
    frame: String,
    examples: Vec<serde_json::Value>,
    sums: Vec<f64>,
    last_position: [f64; 3],
}

#[test]
fn robot_localization_bag_equals_rosbags() {
    let Some(bag_path) = data("rosbags/robot_localization_test1.bag") else {
        return;
    };
    let reference: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(bag_path.with_file_name("robot_localization_test1.reference.json")).unwrap(),
    )
    .unwrap();
    let bag = Bag::open(&bag_path).unwrap();
    assert_eq!(bag.format(), Format::Ros1);
    let info = bag.info();
    assert_eq!(info.messages, reference["message_count"].as_u64().unwrap());
    assert_eq!(info.start_ns, i(&reference["start_time_ns"]));
    // rosbags' end time is one past the last message.
    assert_eq!(info.end_ns + 1, i(&reference["end_time_ns"]));

    let mut acc: HashMap<String, Acc> = HashMap::new();
    let mut last_t = i64::MIN;
    for m in bag.messages() {
        let m = m.unwrap();
        assert!(m.log_time >= last_t, "messages out of record-time order");
        last_t = m.log_time;
        let c = &bag.connections()[m.conn];
        let key = format!("{} [{}]", c.topic, syncscan_rosbag::msg::normalize_type(&c.msgtype));
        let a = acc.entry(key).or_default();
        if a.count == 0 {
            a.first_bag = m.log_time;
        }
        a.count += 1;
        a.last_bag = m.log_time;
        let msg = bag.decode(&m).unwrap().unwrap();
        let h = msg.header().unwrap();
        if a.count == 1 {
            a.first_stamp = h.stamp.as_nanos();
        }
        a.last_stamp = h.stamp.as_nanos();
        a.frame = h.frame_id.to_string();
        match &msg {
            AnyMessage::Imu(x) => {
                let v = [
                    x.angular_velocity.x,
                    x.angular_velocity.y,
                    x.angular_velocity.z,
                    x.linear_acceleration.x,
                    x.linear_acceleration.y,
                    x.linear_acceleration.z,
                    x.orientation.x,
                    x.orientation.y,
                    x.orientation.z,
                    x.orientation.w,
                ];
                a.sums.resize(10, 0.0);
                for (s, v) in a.sums.iter_mut().zip(v) {
                    *s += v;
                }
                if a.examples.len() < 3 {
                    a.examples.push(serde_json::json!({
                        "stamp_ns": h.stamp.as_nanos(),
                        "orientation_xyzw": [x.orientation.x, x.orientation.y, x.orientation.z, x.orientation.w],
                        "angular_velocity": [x.angular_velocity.x, x.angular_velocity.y, x.angular_velocity.z],
                        "linear_acceleration": [x.linear_acceleration.x, x.linear_acceleration.y, x.linear_acceleration.z],
                    }));
                }
            }
            AnyMessage::NavSatFix(x) => {
                a.sums.resize(3, 0.0);
                a.sums[0] += x.latitude;
                a.sums[1] += x.longitude;
                a.sums[2] += x.altitude;
                if a.examples.len() < 3 {
                    a.examples.push(serde_json::json!({
                        "stamp_ns": h.stamp.as_nanos(), "lat": x.latitude, "lon": x.longitude,
                        "alt": x.altitude, "status": x.status.status,
                    }));
                }
            }
            AnyMessage::Odometry(x) => {
                let p = x.pose.pose.position;
                a.last_position = [p.x, p.y, p.z];
                if a.examples.len() < 3 {
                    a.examples.push(serde_json::json!({
                        "stamp_ns": h.stamp.as_nanos(), "child_frame_id": x.child_frame_id,
                        "position": [p.x, p.y, p.z], "twist_linear_x": x.twist.twist.linear.x,
                        "twist_angular_z": x.twist.twist.angular.z,
                    }));
                }
            }
            other => panic!("unexpected {}", other.type_name()),
        }
    }
    let topics = reference["topics"].as_object().unwrap();
    assert_eq!(acc.len(), topics.len());
    for (key, want) in topics {
        let a = &acc[key];
        assert_eq!(a.count, want["count"].as_u64().unwrap(), "{key}");
        assert_eq!(a.first_bag, i(&want["first_bag_time_ns"]), "{key}");
        assert_eq!(a.last_bag, i(&want["last_bag_time_ns"]), "{key}");
        assert_eq!(a.first_stamp, i(&want["first_header_stamp_ns"]), "{key}");
        assert_eq!(a.last_stamp, i(&want["last_header_stamp_ns"]), "{key}");
        assert_eq!(a.frame, want["frame_id"].as_str().unwrap(), "{key}");
        let ex = want["examples"].as_array().unwrap();
        assert_eq!(a.examples.len(), ex.len());
        for (got, want) in a.examples.iter().zip(ex) {
            for (k, w) in want.as_object().unwrap() {
                let g = &got[k];
                match w {
                    serde_json::Value::Array(ws) => {
                        for (g, w) in g.as_array().unwrap().iter().zip(ws) {
                            assert!(close(f(g), f(w), 1e-12), "{key} {k}: {g} vs {w}");
                        }
                    }
                    serde_json::Value::Number(n) if n.is_i64() || n.is_u64() => assert_eq!(g, w, "{key} {k}"),
                    serde_json::Value::Number(_) => assert!(close(f(g), f(w), 1e-12), "{key} {k}: {g} vs {w}"),
                    _ => assert_eq!(g, w, "{key} {k}"),
                }
            }
        }
        if let Some(sums) = want.get("sums") {
            let flat: Vec<f64> = if key.contains("Imu") {
                ["angular_velocity", "linear_acceleration", "orientation_xyzw"]
                    .iter()
                    .flat_map(|k| sums[*k].as_array().unwrap().iter().map(f))
                    .collect()
            } else {
                ["latitude", "longitude", "altitude"]
                    .iter()
                    .map(|k| f(&sums[*k]))
                    .collect()
            };
            assert_eq!(flat.len(), a.sums.len());
            for (g, w) in a.sums.iter().zip(flat) {
                // The reference rounds sums to 6 decimals.
                assert!((g - w).abs() <= 1e-6 + 1e-12 * w.abs(), "{key} sum {g} vs {w}");
            }
        }
        if let Some(lp) = want.get("last_position") {
            for (g, w) in a.last_position.iter().zip(lp.as_array().unwrap()) {
                assert!(close(*g, f(w), 1e-12));
            }
        }
    }
}

/// (parent, child, stamp, translation + rotation) of one transform.
type Tf = (String, String, i64, [f64; 7]);

fn tf_messages(bag: &Bag) -> Vec<(String, i64, Vec<Tf>)> {
    bag.messages()
        .map(|m| {
            let m = m.unwrap();
            let topic = bag.connections()[m.conn].topic.clone();
            let Some(AnyMessage::TfMessage(tf)) = bag.decode(&m).unwrap() else {
                panic!("not tf")
            };
            let ts = tf
                .transforms
                .iter()
                .map(|t| {
                    let (p, q) = (t.transform.translation, t.transform.rotation);
                    (
                        t.header.frame_id.to_string(),
                        t.child_frame_id.to_string(),
                        t.header.stamp.as_nanos(),
                        [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
                    )
                })
                .collect();
            (topic, m.log_time, ts)
        })
        .collect()
}

#[test]
fn evo_tf_bag_reads_the_same_from_ros1_and_ros2_sqlite() {
    let (Some(b1), Some(b2)) = (
        data("trajectories/bags/tf_example.bag"),
        data("trajectories/bags/tf_example"),
    ) else {
        return;
    };
    let ros1 = Bag::open(&b1).unwrap();
    let ros2 = Bag::open(&b2).unwrap();
    assert_eq!(ros2.format(), Format::Ros2Sqlite);
    let (i1, i2) = (ros1.info(), ros2.info());
    assert_eq!(i1.messages, 518);
    assert_eq!(i2.messages, 518);
    let counts = |i: &syncscan_rosbag::BagInfo| {
        i.topics
            .iter()
            .map(|t| (t.topic.clone(), t.messages))
            .collect::<Vec<_>>()
    };
    assert_eq!(counts(&i1), counts(&i2));
    assert_eq!(
        ros2.connections()[0].type_hash,
        syncscan_rosbag::msg::defs::rihs01("tf2_msgs/TFMessage").unwrap()
    );
    let (m1, m2) = (tf_messages(&ros1), tf_messages(&ros2));
    assert_eq!(m1.len(), 518);
    // The ROS 2 copy was converted by rosbags: same order, stamps and values (frame names may
    // lose ROS 1's leading slash).
    assert_eq!(m1.len(), m2.len());
    for (a, b) in m1.iter().zip(&m2) {
        assert_eq!(a.0, b.0);
        assert_eq!(a.2.len(), b.2.len());
        for (x, y) in a.2.iter().zip(&b.2) {
            assert_eq!(x.0.trim_start_matches('/'), y.0.trim_start_matches('/'));
            assert_eq!(x.1.trim_start_matches('/'), y.1.trim_start_matches('/'));
            assert_eq!(x.2, y.2);
            assert_eq!(x.3, y.3);
        }
    }
}

#[test]
fn evo_pose_bag_counts_and_order() {
    let Some(p) = data("trajectories/bags/ROS_example.bag") else {
        return;
    };
    let bag = Bag::open(&p).unwrap();
    let info = bag.info();
    let counts: HashMap<_, _> = info.topics.iter().map(|t| (t.topic.as_str(), t.messages)).collect();
    assert_eq!(counts["groundtruth"], 12765);
    assert_eq!(counts["ORB-SLAM"], 8362);
    assert_eq!(counts["S-PTAM"], 5439);
    let mut n = 0;
    let mut last = i64::MIN;
    for m in bag.messages() {
        let m = m.unwrap();
        assert!(m.log_time >= last);
        last = m.log_time;
        let Some(AnyMessage::PoseStamped(ps)) = bag.decode(&m).unwrap() else {
            panic!()
        };
        let q = ps.pose.orientation;
        let norm = (q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w).sqrt();
        assert!((norm - 1.0).abs() < 1e-3, "{norm}");
        n += 1;
    }
    assert_eq!(n, 12765 + 8362 + 5439);
}
