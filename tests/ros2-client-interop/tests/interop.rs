//! `syncscan bridge ros out|in` against ros2-client 0.12.1's `zenoh` backend (Atostek's ROS 2
//! client library, an rmw_zenoh-compatible implementation written by others).
//!
//! - out: streams written here into Multi-Buffers (a point batch, a pose, an IMU and a GNSS
//!   stream, with known values per entry) are published by `bridge ros out`; a ros2-client node
//!   sees syncscan's node and publishers in its graph with the right types, subscribes to
//!   `/cloud`, `/tracker`, `/tf`, `/tf_static`, `/imu` and `/gps`, and its CDR decoder (serde +
//!   cdr-encoding) gives back exactly the values written, with rmw_zenoh's attachment
//!   (sequence numbers 1, 2, ...).
//! - in: a ros2-client publisher of `sensor_msgs/PointCloud2`. ros2-client 0.12.1 computes no
//!   RIHS01 hash for that type: it publishes under its documented all-zero placeholder hash
//!   (`type_hash.rs`, ADR-0007), so a subscriber that follows rmw_zenoh's design (the hash is
//!   part of the key; C++ rmw_zenoh subscribes to the exact key) does not take its messages.
//!   `bridge ros in` sees them (its key has a wildcard hash), rejects each one as
//!   `type_hash_mismatch` and counts them: this is asserted.
//!
//! The syncscan binary is `$SYNCSCAN_BIN`, else the workspace's `target/debug/syncscan`; the test
//! is skipped (with its reason in `$SYNCSCAN_SKIP_LOG`) when neither exists.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use ros2_client::qos::{Durability, History, QosProfile};
use ros2_client::zenoh::{Context, ContextOptions, Node, Subscription};
use ros2_client::{EntityKind, GraphEvent, MessageTypeName, Name, NodeName, NodeOptions};
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use syncscan_core::wire::{self, GnssFixMsg, ImuMsg, Message, Meta, PoseMsg};
use syncscan_core::{PointBatchView, Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_shm::{Writer, WriterOptions};

// ROS 2 Jazzy message layouts (field order is the CDR order), decoded by ros2-client's CDR.
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct Time {
    sec: i32,
    nanosec: u32,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct Header {
    stamp: Time,
    frame_id: String,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct PointField {
    name: String,
    offset: u32,
    datatype: u8,
    count: u32,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct PointCloud2 {
    header: Header,
    height: u32,
    width: u32,
    fields: Vec<PointField>,
    is_bigendian: bool,
    point_step: u32,
    row_step: u32,
    data: Vec<u8>,
    is_dense: bool,
}
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct Vector3 {
    x: f64,
    y: f64,
    z: f64,
}
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct RosPose {
    position: Vector3,
    orientation: Quaternion,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct PoseStamped {
    header: Header,
    pose: RosPose,
}
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct Transform {
    translation: Vector3,
    rotation: Quaternion,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct TransformStamped {
    header: Header,
    child_frame_id: String,
    transform: Transform,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct TfMessage {
    transforms: Vec<TransformStamped>,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct Imu {
    header: Header,
    orientation: Quaternion,
    orientation_covariance: [f64; 9],
    angular_velocity: Vector3,
    angular_velocity_covariance: [f64; 9],
    linear_acceleration: Vector3,
    linear_acceleration_covariance: [f64; 9],
}
#[derive(Serialize, Deserialize, Debug, Clone, Copy, PartialEq)]
struct NavSatStatus {
    status: i8,
    service: u16,
}
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct NavSatFix {
    header: Header,
    status: NavSatStatus,
    latitude: f64,
    longitude: f64,
    altitude: f64,
    position_covariance: [f64; 9],
    position_covariance_type: u8,
}

fn syncscan_bin() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("SYNCSCAN_BIN") {
        return Some(PathBuf::from(p));
    }
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/debug/syncscan");
    p.exists().then_some(p)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .expect("bind a local port")
        .local_addr()
        .expect("its address")
        .port()
}

/// ros2-client's context: a Zenoh peer listening on `endpoint` (the bridges connect to it, as
/// to rmw_zenoh's router), no multicast scouting.
fn context(endpoint: &str) -> Context {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"").expect("mode");
    c.insert_json5("scouting/multicast/enabled", "false").expect("scouting");
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))
        .expect("listen");
    Context::with_options(ContextOptions::new().domain_id(0).zenoh_config(c)).expect("ros2-client context")
}

fn reliable(depth: usize) -> QosProfile {
    QosProfile::publisher_default().history(History::KeepLast { depth })
}

fn subscribe<M: DeserializeOwned>(node: &Node, topic: &str, pkg: &str, ty: &str, qos: QosProfile) -> Subscription<M> {
    let t = node.create_topic(
        &Name::parse(topic).expect("topic name"),
        MessageTypeName::new(pkg, ty),
        &qos,
    );
    node.create_subscription(&t, None).expect("subscription")
}

/// Every message the subscription holds now, with its sequence number.
fn drain<M: DeserializeOwned>(s: &Subscription<M>, into: &mut Vec<(M, i64)>) {
    loop {
        match s.try_take() {
            Ok(Some((m, info))) => into.push((m, info.sequence_number())),
            Ok(None) => return,
            Err(e) => panic!("ros2-client could not take a message: {e:?}"),
        }
    }
}

struct Bridge {
    child: Child,
}

impl Bridge {
    fn start(bin: &PathBuf, args: &[String]) -> Bridge {
        let child = Command::new(bin)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start syncscan");
        Bridge { child }
    }

    /// SIGINTs the bridge and returns its `--json` document.
    fn stop(mut self) -> serde_json::Value {
        // SAFETY: kill(2) on the pid of a child this test started and has not reaped.
        let r = unsafe { libc_kill(self.child.id() as i32, 2) };
        assert_eq!(r, 0, "SIGINT the bridge");
        let status = self.child.wait().expect("wait for the bridge");
        let mut out = String::new();
        let mut err = String::new();
        self.child.stdout.take().expect("stdout").read_to_string(&mut out).expect("stdout");
        self.child.stderr.take().expect("stderr").read_to_string(&mut err).expect("stderr");
        assert!(status.success(), "bridge exited with {status}: {err}");
        serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("bridge JSON {out:?}: {e}; stderr {err}"))
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

extern "C" {
    #[link_name = "kill"]
    fn libc_kill(pid: i32, sig: i32) -> i32;
}

/// Removes the test's segments however it ends.
struct Segments(String);

impl Drop for Segments {
    fn drop(&mut self) {
        if let Ok(d) = std::fs::read_dir("/dev/shm") {
            for e in d.flatten() {
                if e.file_name().to_string_lossy().starts_with(&format!("syncscan.{}", self.0)) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }
}

fn info(id: u32, name: &str, kind: SensorKind) -> SensorInfo {
    SensorInfo {
        id,
        name: name.into(),
        kind,
        sync: SyncKind::SSynced,
        latency_ns: 0,
        local_t_sensor: Pose::identity(),
        model: SensorModel::None,
    }
}

fn write(w: &mut Writer, m: &Message<'_>, id: u32, seq: u64, stamp: i64) {
    let meta = Meta {
        sensor_id: id,
        sequence: seq,
        stamp: Stamp::from_nanos(stamp),
        sync: SyncKind::SSynced,
    };
    let mut loan = w.loan().expect("loan");
    let n = wire::encode(m, &meta, loan.buf_mut()).expect("encode");
    loan.publish(n, Stamp::from_nanos(stamp)).expect("publish");
}

/// A stream and its `.info` companion.
fn stream(topic: &str, info: Option<&SensorInfo>) -> (Writer, Option<Writer>) {
    let w = WriterOptions::new(topic).slots(16).capacity(4096).create().expect("writer");
    let iw = info.map(|i| {
        let mut iw = WriterOptions::new(syncscan_core::info_topic(topic))
            .slots(2)
            .capacity(1024)
            .create()
            .expect("info writer");
        write(&mut iw, &Message::SensorInfo(std::borrow::Cow::Borrowed(i)), i.id, 0, 0);
        iw
    });
    (w, iw)
}

const EPOCH_NS: i64 = 1_750_000_000_000_000_000;

fn points(k: usize) -> Vec<[f32; 3]> {
    vec![[k as f32, 1.0, 2.0], [3.0, 4.0, 5.0 + k as f32]]
}

fn imu(k: usize) -> ImuMsg {
    ImuMsg {
        orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
        orientation_covariance: [0.01; 9],
        angular_velocity: [k as f64, 0.5, 0.25],
        angular_velocity_covariance: [0.02; 9],
        linear_acceleration: [0.0, 0.0, 9.81],
        linear_acceleration_covariance: [0.03; 9],
    }
}

fn gnss(k: usize) -> GnssFixMsg {
    GnssFixMsg {
        status: 0,
        service: 1,
        latitude_deg: 48.1 + k as f64 * 1e-6,
        longitude_deg: 11.5,
        altitude_m: 520.25,
        position_covariance: [0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 2.0],
        covariance_type: 2,
    }
}

fn stamp_of(k: usize) -> i64 {
    1_000_000_000 + k as i64 * 50_000_000
}

fn ros_time(k: usize) -> Time {
    let ns = EPOCH_NS + stamp_of(k);
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

#[test]
fn ros2_client_reads_bridge_ros_out() {
    let Some(bin) = syncscan_bin() else {
        return syncscan_testdata::skip("no syncscan binary: set SYNCSCAN_BIN or build target/debug/syncscan");
    };
    let prefix = format!("test-r2c-out-{}", std::process::id());
    let _segments = Segments(prefix.clone());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let ctx = context(&endpoint);
    let events = ctx.graph_event_stream();
    let node = ctx
        .new_node(
            NodeName::new("/", "r2c_listener").expect("node name"),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("ros2-client node");
    let cloud_sub: Subscription<PointCloud2> = subscribe(&node, "/cloud", "sensor_msgs", "PointCloud2", reliable(50));
    let pose_sub: Subscription<PoseStamped> = subscribe(&node, "/tracker", "geometry_msgs", "PoseStamped", reliable(50));
    let tf_sub: Subscription<TfMessage> = subscribe(&node, "/tf", "tf2_msgs", "TFMessage", reliable(100));
    let static_sub: Subscription<TfMessage> = subscribe(
        &node,
        "/tf_static",
        "tf2_msgs",
        "TFMessage",
        reliable(1).durability(Durability::TransientLocal),
    );
    let imu_sub: Subscription<Imu> = subscribe(&node, "/imu", "sensor_msgs", "Imu", reliable(50));
    let gps_sub: Subscription<NavSatFix> = subscribe(&node, "/gps", "sensor_msgs", "NavSatFix", reliable(50));

    // The streams exist before the bridge starts.
    let (pose_info, imu_info, gps_info) = (
        info(2, "base", SensorKind::Pose),
        info(3, "imu0", SensorKind::Imu),
        info(4, "gps0", SensorKind::Gnss),
    );
    let t = |s: &str| format!("{prefix}.{s}");
    let (mut cloud_w, _) = stream(&t("cloud"), None);
    let (mut pose_w, _pi) = stream(&t("tracker"), Some(&pose_info));
    let (mut imu_w, _ii) = stream(&t("imu"), Some(&imu_info));
    let (mut gps_w, _gi) = stream(&t("gps"), Some(&gps_info));
    let args: Vec<String> = [
        "bridge",
        "ros",
        "out",
        "--connect",
        &endpoint,
        "--node",
        "scanner",
        "--epoch-ns",
        &EPOCH_NS.to_string(),
        "--json",
    ]
    .iter()
    .map(|s| s.to_string())
    .chain(["cloud:/cloud", "tracker:/tracker", "imu:/imu", "gps:/gps"].iter().map(|s| t(s)))
    .collect();
    let bridge = Bridge::start(&bin, &args);

    // Entry k every 50 ms until ros2-client has at least 5 messages of each stream.
    let (mut clouds, mut poses, mut tfs, mut statics, mut imus, mut fixes) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut k = 0usize;
    while [clouds.len(), poses.len(), imus.len(), fixes.len()].iter().any(|n| *n < 5) {
        assert!(
            Instant::now() < deadline,
            "ros2-client got {} clouds, {} poses, {} imu, {} fixes after 60 s",
            clouds.len(),
            poses.len(),
            imus.len(),
            fixes.len()
        );
        let p = points(k);
        let batch = PointBatchView {
            origin: [0.0; 3],
            points: &p,
            intensity: &[],
        };
        let s = stamp_of(k);
        write(&mut cloud_w, &Message::PointBatch(batch), 1, k as u64, s);
        let pose = Pose::from_translation_quaternion([k as f64, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0]).expect("pose");
        write(
            &mut pose_w,
            &Message::Pose(PoseMsg {
                quality: 1.0,
                world_t_local: pose,
            }),
            2,
            k as u64,
            s,
        );
        write(&mut imu_w, &Message::Imu(imu(k)), 3, k as u64, s);
        write(&mut gps_w, &Message::GnssFix(gnss(k)), 4, k as u64, s);
        k += 1;
        std::thread::sleep(Duration::from_millis(50));
        drain(&cloud_sub, &mut clouds);
        drain(&pose_sub, &mut poses);
        drain(&tf_sub, &mut tfs);
        drain(&static_sub, &mut statics);
        drain(&imu_sub, &mut imus);
        drain(&gps_sub, &mut fixes);
    }

    // The graph as ros2-client built it from syncscan's liveliness tokens.
    let mut declared = BTreeSet::new();
    while let Ok(GraphEvent::EntityDeclared(e)) | Ok(GraphEvent::EntityUndeclared(e)) = events.try_recv() {
        if e.node_name == "/scanner" {
            declared.insert((format!("{:?}", e.kind), e.name.clone(), e.type_name.clone()));
        }
    }
    let report = bridge.stop();
    let want = |topic: &str, ty: &str| {
        (
            format!("{:?}", EntityKind::Publisher),
            Some(topic.to_string()),
            Some(ty.to_string()),
        )
    };
    assert!(
        declared.contains(&(format!("{:?}", EntityKind::Node), None, None)),
        "{declared:?}"
    );
    for (topic, ty) in [
        ("/cloud", "sensor_msgs::msg::dds_::PointCloud2_"),
        ("/tracker", "geometry_msgs::msg::dds_::PoseStamped_"),
        ("/tf", "tf2_msgs::msg::dds_::TFMessage_"),
        ("/tf_static", "tf2_msgs::msg::dds_::TFMessage_"),
        ("/imu", "sensor_msgs::msg::dds_::Imu_"),
        ("/gps", "sensor_msgs::msg::dds_::NavSatFix_"),
    ] {
        assert!(declared.contains(&want(topic, ty)), "{topic} {ty} not in {declared:?}");
    }

    // Each message is the entry it came from, in order, numbered 1, 2, ... by the publisher.
    // The first entries may precede the bridge's attachment: match by content.
    let first = |x: f64| x.round() as usize;
    let k0 = first(f64::from(f32::from_le_bytes(clouds[0].0.data[..4].try_into().expect("4 bytes"))));
    for (i, (c, seq)) in clouds.iter().enumerate() {
        let k = k0 + i;
        assert_eq!(*seq, i as i64 + 1, "cloud sequence numbers");
        assert_eq!((c.height, c.width, c.point_step, c.row_step), (1, 2, 12, 24));
        let names: Vec<&str> = c.fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y", "z"]);
        assert!(c.fields.iter().all(|f| f.datatype == 7 && f.count == 1));
        assert_eq!(c.header, Header { stamp: ros_time(k), frame_id: "world".into() });
        let got: Vec<f32> = c
            .data
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        assert_eq!(got, points(k).concat());
    }
    let k0 = first(poses[0].0.pose.position.x);
    for (i, (p, seq)) in poses.iter().enumerate() {
        let k = k0 + i;
        assert_eq!(*seq, i as i64 + 1);
        assert_eq!(p.header, Header { stamp: ros_time(k), frame_id: "world".into() });
        assert_eq!(p.pose.position, Vector3 { x: k as f64, y: 2.0, z: 3.0 });
        assert_eq!(p.pose.orientation, Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 });
    }
    assert!(!tfs.is_empty());
    for (tf, _) in &tfs {
        let [t] = &tf.transforms[..] else { panic!("one transform per /tf message: {tf:?}") };
        assert_eq!((t.header.frame_id.as_str(), t.child_frame_id.as_str()), ("world", "base"));
    }
    // /tf_static: the IMU and GNSS mountings under the pose stream's frame.
    let (last_static, _) = statics.last().expect("a /tf_static message");
    let children: BTreeSet<&str> = last_static.transforms.iter().map(|t| t.child_frame_id.as_str()).collect();
    assert_eq!(children, BTreeSet::from(["gps0", "imu0"]));
    assert!(last_static.transforms.iter().all(|t| t.header.frame_id == "base"));
    let k0 = first(imus[0].0.angular_velocity.x);
    for (i, (m, seq)) in imus.iter().enumerate() {
        let (k, w) = (k0 + i, imu(k0 + i));
        assert_eq!(*seq, i as i64 + 1);
        assert_eq!(m.header, Header { stamp: ros_time(k), frame_id: "imu0".into() });
        assert_eq!(m.orientation, Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 });
        assert_eq!(m.orientation_covariance, w.orientation_covariance);
        assert_eq!(m.angular_velocity, Vector3 { x: k as f64, y: 0.5, z: 0.25 });
        assert_eq!(m.angular_velocity_covariance, w.angular_velocity_covariance);
        assert_eq!(m.linear_acceleration, Vector3 { x: 0.0, y: 0.0, z: 9.81 });
        assert_eq!(m.linear_acceleration_covariance, w.linear_acceleration_covariance);
    }
    let k0 = ((fixes[0].0.latitude - 48.1) / 1e-6).round() as usize;
    for (i, (f, seq)) in fixes.iter().enumerate() {
        let (k, g) = (k0 + i, gnss(k0 + i));
        assert_eq!(*seq, i as i64 + 1);
        assert_eq!(f.header, Header { stamp: ros_time(k), frame_id: "gps0".into() });
        assert_eq!(f.status, NavSatStatus { status: 0, service: 1 });
        assert_eq!((f.latitude, f.longitude, f.altitude), (g.latitude_deg, 11.5, 520.25));
        assert_eq!(f.position_covariance, g.position_covariance);
        assert_eq!(f.position_covariance_type, 2);
    }

    // The bridge's own count of what it published covers what ros2-client received.
    let published: BTreeMap<String, u64> = report["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .map(|t| (t["ros_name"].as_str().unwrap_or("").to_string(), t["published"].as_u64().unwrap_or(0)))
        .collect();
    for (topic, got) in [("/cloud", clouds.len()), ("/imu", imus.len()), ("/gps", fixes.len())] {
        assert!(published[topic] >= got as u64, "{topic}: {published:?} vs {got}");
    }
}

#[test]
fn bridge_ros_in_rejects_ros2_client_placeholder_hash() {
    let Some(bin) = syncscan_bin() else {
        return syncscan_testdata::skip("no syncscan binary: set SYNCSCAN_BIN or build target/debug/syncscan");
    };
    let prefix = format!("test-r2c-in-{}", std::process::id());
    let _segments = Segments(prefix.clone());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let ctx = context(&endpoint);
    let node = ctx
        .new_node(
            NodeName::new("/", "r2c_talker").expect("node name"),
            NodeOptions::new().enable_rosout(false),
        )
        .expect("ros2-client node");
    let topic = node.create_topic(
        &Name::parse("/r2c_cloud").expect("name"),
        MessageTypeName::new("sensor_msgs", "PointCloud2"),
        &reliable(10),
    );
    let publisher = node.create_publisher::<PointCloud2>(&topic, None).expect("publisher");
    let bridge = Bridge::start(
        &bin,
        &[
            "bridge".into(),
            "ros".into(),
            "in".into(),
            "--connect".into(),
            endpoint.clone(),
            "--json".into(),
            format!("/r2c_cloud={prefix}.cloud"),
        ],
    );
    let field = |name: &str, offset| PointField {
        name: name.into(),
        offset,
        datatype: 7,
        count: 1,
    };
    let data: Vec<u8> = [1.0f32, 2.0, 3.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let msg = PointCloud2 {
        header: Header {
            stamp: Time { sec: 1_750_000_000, nanosec: 0 },
            frame_id: "r2c".into(),
        },
        height: 1,
        width: 1,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        is_bigendian: false,
        point_step: 12,
        row_step: 12,
        data,
        is_dense: true,
    };
    // Until the bridge has subscribed (its `MS` token in ros2-client's graph), then 10 more.
    let deadline = Instant::now() + Duration::from_secs(60);
    while ctx.subscription_count("/r2c_cloud") == 0 {
        assert!(Instant::now() < deadline, "bridge ros in never subscribed to /r2c_cloud");
        std::thread::sleep(Duration::from_millis(50));
    }
    for _ in 0..10 {
        publisher.publish(msg.clone()).expect("publish");
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let report = bridge.stop();
    let t = &report["topics"][0];
    assert_eq!(t["type"], "sensor_msgs/msg/PointCloud2", "{report}");
    assert_eq!(t["key"], "0/r2c_cloud/sensor_msgs::msg::dds_::PointCloud2_/*", "{report}");
    let received = t["received"].as_u64().expect("received");
    assert!(received >= 10, "{report}");
    assert_eq!(t["published"], 0, "{report}");
    assert_eq!(t["rejected"]["type_hash_mismatch"].as_u64(), Some(received), "{report}");
    let err = t["last_error"].as_str().expect("last_error");
    assert!(
        err.contains("RIHS01_0000000000000000000000000000000000000000000000000000000000000000"),
        "{err}"
    );
    // The right hash, as rmw_zenoh (and `rosbags`) compute it for Jazzy.
    assert!(
        err.contains("RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5"),
        "{err}"
    );
}
