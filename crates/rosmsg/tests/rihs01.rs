//! RIHS01 type hashes equal what the `rosbags` library computes (`tests/data/rihs01_rosbags.json`,
//! made by `tests/data/make_rihs01.py`).

use syncscan_rosmsg::defs;

#[test]
fn every_builtin_hash_equals_rosbags() {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/rihs01_rosbags.json")).unwrap();
    let want: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text).unwrap();
    assert!(want.len() >= 25);
    for (t, h) in &want {
        assert_eq!(defs::rihs01(t).unwrap(), h.as_str().unwrap(), "{t}");
        // The ROS 1 spelling names the same type.
        assert_eq!(
            defs::rihs01(&syncscan_rosmsg::ros1_type(t)).unwrap(),
            h.as_str().unwrap(),
            "{t}"
        );
    }
    // What rosbag2 itself wrote into a real bag's metadata (trajectories/bags/tf_example).
    assert_eq!(
        defs::rihs01("tf2_msgs/msg/TFMessage").unwrap(),
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087"
    );
}

#[test]
fn unknown_types_and_bad_definitions_are_errors() {
    assert!(defs::rihs01("foo_msgs/msg/Bar").is_err());
    let lookup = |t: &str| match t {
        "a/msg/A" => Some("B b\n"),
        "a/msg/B" => Some("int32[x] v\n"),
        _ => None,
    };
    let e = defs::rihs01_with("a/msg/A", &lookup).unwrap_err();
    assert_eq!(e.type_name, "a/msg/B");
    assert_eq!(e.line, 1);
    // An empty message hashes with the placeholder member, as rosidl does.
    let empty = |t: &str| (t == "a/msg/E").then_some("# nothing\nint32 C=1\n");
    let json = defs::type_description_json_with("a/msg/E", &empty).unwrap();
    assert!(json.contains("structure_needs_at_least_one_member"), "{json}");
}

#[test]
fn full_definitions_list_each_dependency_once() {
    let d = defs::full_definition("sensor_msgs/PointCloud2").unwrap();
    assert!(d.starts_with("std_msgs/Header header\n"));
    assert_eq!(d.matches("MSG: std_msgs/Header").count(), 1);
    assert_eq!(d.matches("MSG: builtin_interfaces/Time").count(), 1);
    assert_eq!(d.matches("MSG: sensor_msgs/PointField").count(), 1);
    for (t, _) in defs::DEFINITIONS {
        defs::full_definition(t).unwrap();
    }
}
