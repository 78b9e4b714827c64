//! The visualization types (`visualization_msgs/Marker` and its parts) against the `rosbags`
//! library's ROS 2 Jazzy type store (`tests/data/viz_rosbags.json`, made by
//! `tests/data/make_viz.py`): RIHS01 hashes and the CDR bytes of one marker.

use std::borrow::Cow;

use syncscan_rosmsg::{defs, ColorRgba, Encoding, Header, Marker, Point, Pose, Quaternion, RosMessage, Time, Vector3};

fn reference() -> serde_json::Value {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/viz_rosbags.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The marker `make_viz.py` serializes.
fn marker() -> Marker<'static> {
    let c = ColorRgba {
        r: 1.0,
        g: 0.5,
        b: 0.25,
        a: 1.0,
    };
    Marker {
        header: Header {
            seq: 0,
            stamp: Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789,
            },
            frame_id: Cow::Borrowed("world"),
        },
        ns: Cow::Borrowed("mesh"),
        id: 1_049_601,
        marker_type: Marker::TRIANGLE_LIST,
        action: Marker::ADD,
        pose: Pose {
            position: Point::default(),
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
        scale: Vector3 { x: 1.0, y: 1.0, z: 1.0 },
        color: ColorRgba {
            r: 1.0,
            g: 1.0,
            b: 1.0,
            a: 1.0,
        },
        points: vec![
            Point {
                x: 0.5,
                y: -1.25,
                z: 2.0,
            },
            Point { x: 1.0, y: 0.0, z: 0.0 },
            Point { x: 0.0, y: 1.0, z: 0.0 },
        ],
        colors: vec![c; 3],
        ..Default::default()
    }
}

#[test]
fn hashes_equal_rosbags() {
    let want = reference();
    let hashes = want["rihs01"].as_object().unwrap();
    assert_eq!(hashes.len(), 5);
    for (t, h) in hashes {
        assert_eq!(defs::rihs01(t).unwrap(), h.as_str().unwrap(), "{t}");
    }
}

#[test]
fn marker_cdr_equals_rosbags_and_round_trips() {
    let want = unhex(reference()["marker_cdr_hex"].as_str().unwrap());
    let m = marker();
    let bytes = m.encode(Encoding::Cdr);
    assert_eq!(bytes, want);
    let back = Marker::decode(&bytes, Encoding::Cdr).unwrap();
    assert_eq!(back, m);
    // A payload cut anywhere is an error, never a panic.
    for n in 0..bytes.len() {
        assert!(Marker::decode(&bytes[..n], Encoding::Cdr).is_err(), "cut at {n}");
    }
}

#[test]
fn marker_full_definition_lists_its_dependencies() {
    let d = defs::full_definition("visualization_msgs/msg/Marker").unwrap();
    assert!(d.starts_with("int32 ARROW=0\n"));
    for dep in [
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/Vector3",
        "std_msgs/ColorRGBA",
        "builtin_interfaces/Duration",
        "sensor_msgs/CompressedImage",
        "visualization_msgs/UVCoordinate",
        "visualization_msgs/MeshFile",
    ] {
        assert_eq!(d.matches(&format!("MSG: {dep}\n")).count(), 1, "{dep}");
    }
}
