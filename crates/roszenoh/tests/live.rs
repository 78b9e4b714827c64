//! `RosBridgeIn` and `RosNode` over real Zenoh sessions on localhost (unique ports per test):
//! poses received and written into a Multi-Buffer; bad input (a type hash that does not match
//! the definition, a truncated CDR payload, a missing attachment, a malformed foreign token)
//! rejected and counted; a Zenoh router restarted mid-stream (the stream resumes, the lost
//! messages are counted as gaps).

use std::borrow::Cow;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message};
use syncscan_rosmsg::{Header, Point, Pose, PoseStamped, Quaternion, RosMessage, Time};
use syncscan_roszenoh::map::encode;
use syncscan_roszenoh::names::{self, QosProfile};
use syncscan_roszenoh::zenoh::{self, Wait};
use syncscan_roszenoh::{Attachment, InTopic, NodeOptions, RosBridgeIn, RosInOptions, RosNode};
use syncscan_shm::{LatestReader, ReaderOptions};

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn config(mode: &str, listen: Option<u16>, connect: Option<u16>) -> zenoh::Config {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", &format!("{mode:?}")).unwrap();
    c.insert_json5("scouting/multicast/enabled", "false").unwrap();
    let l: Vec<String> = listen.map(|p| format!("tcp/127.0.0.1:{p}")).into_iter().collect();
    c.insert_json5("listen/endpoints", &serde_json::to_string(&l).unwrap())
        .unwrap();
    if let Some(p) = connect {
        c.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{p}\"]"))
            .unwrap();
        c.insert_json5("connect/timeout_ms", "-1").unwrap();
        c.insert_json5("connect/exit_on_failure", "false").unwrap();
    }
    c
}

fn open(c: zenoh::Config) -> zenoh::Session {
    zenoh::open(c).wait().unwrap()
}

fn pose_cdr(x: f64, stamp_ns: i64) -> Vec<u8> {
    let m = PoseStamped {
        header: Header {
            seq: 0,
            stamp: Time::from_nanos(stamp_ns),
            frame_id: Cow::Borrowed("tracker"),
        },
        pose: Pose {
            position: Point { x, y: 2.0, z: 3.0 },
            orientation: Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            },
        },
    };
    encode(&m, 128)
}

fn wait_until(what: &str, secs: u64, mut f: impl FnMut() -> bool) {
    let end = Instant::now() + Duration::from_secs(secs);
    while Instant::now() < end {
        if f() {
            return;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    panic!("timed out waiting for {what}");
}

fn remove_segments(topic: &str) {
    for t in [topic.to_string(), syncscan_core::info_topic(topic)] {
        let _ = std::fs::remove_file(syncscan_shm::segment_path(&t));
    }
}

#[test]
fn bridge_in_writes_poses_and_rejects_bad_samples() {
    let port = free_port();
    let stream = format!("test-rosin-{}", std::process::id());
    let router = open(config("router", Some(port), None));
    // Peers listening on an ephemeral port, as rmw_zenoh's default session configuration has
    // them (`tcp/localhost:0`), so that they connect to each other.
    let bridge = RosBridgeIn::start(
        open(config("peer", Some(0), Some(port))),
        RosInOptions {
            node: NodeOptions {
                name: "syncscan_in".into(),
                ..NodeOptions::default()
            },
            topics: vec![InTopic::parse(&format!("/tracker={stream}")).unwrap()],
            ..RosInOptions::default()
        },
    )
    .unwrap();
    let talker_session = open(config("peer", Some(0), Some(port)));
    let talker = RosNode::new(
        talker_session.clone(),
        &NodeOptions {
            name: "talker".into(),
            ..NodeOptions::default()
        },
    )
    .unwrap();
    let publisher = talker
        .publisher("/tracker", PoseStamped::TYPE, QosProfile::reliable(10))
        .unwrap();
    // A foreign token with a malformed name.
    let _bad_token = talker_session
        .liveliness()
        .declare_token("@ros2_lv/0/abc/0/7/MP/%/%/talker/%broken")
        .wait()
        .unwrap();
    wait_until("the subscription", 20, || !bridge.topics()[0].key.is_empty());
    std::thread::sleep(Duration::from_millis(500));
    let t0 = syncscan_roszenoh::unix_now_ns();
    for i in 0..5 {
        publisher.put(pose_cdr(i as f64, t0 + i * 10_000_000)).unwrap();
    }
    wait_until("five poses", 20, || bridge.topics()[0].published == 5);

    // A publisher announcing another type hash, a truncated payload, no attachment.
    let att = Attachment {
        sequence_number: 6,
        source_timestamp: t0,
        source_gid: publisher.gid(),
    }
    .encode()
    .to_vec();
    let dds = names::dds_type_name(PoseStamped::TYPE).unwrap();
    let wrong = names::topic_key(0, "/tracker", &dds, &format!("RIHS01_{}", "0".repeat(64)));
    talker_session
        .put(wrong, pose_cdr(9.0, t0))
        .attachment(att.clone())
        .wait()
        .unwrap();
    talker_session
        .put(publisher.key(), pose_cdr(9.0, t0)[..30].to_vec())
        .attachment(att.clone())
        .wait()
        .unwrap();
    talker_session.put(publisher.key(), pose_cdr(9.0, t0)).wait().unwrap();
    // A jump in the sequence numbers: 7..=9 missing.
    let att10 = Attachment {
        sequence_number: 10,
        ..Attachment::decode(&att).unwrap()
    }
    .encode()
    .to_vec();
    talker_session
        .put(publisher.key(), pose_cdr(10.0, t0 + 100_000_000))
        .attachment(att10)
        .wait()
        .unwrap();
    wait_until("the rejections", 20, || {
        let t = &bridge.topics()[0];
        t.received == 9 && t.published == 6
    });
    let r = bridge.topics().remove(0);
    assert_eq!(r.msg_type, PoseStamped::TYPE);
    assert!(r.key.ends_with("/*"), "{}", r.key);
    assert_eq!(r.rejected.get("type_hash_mismatch"), Some(&1), "{r:?}");
    assert_eq!(r.rejected.get("undecodable"), Some(&1), "{r:?}");
    assert_eq!(r.rejected.get("no_attachment"), Some(&1), "{r:?}");
    assert_eq!(r.gaps, 3, "{r:?}");
    assert!(bridge.malformed_tokens() >= 1);

    // The newest entry is the last pose, stamped from its header.
    let mut reader = LatestReader::open(&stream, ReaderOptions::default()).unwrap();
    let lease = reader.wait_newer(Duration::from_secs(2)).unwrap().expect("an entry");
    let (h, msg) = wire::decode(lease.bytes()).unwrap();
    let Message::Pose(p) = msg else {
        panic!("not a pose: {msg:?}");
    };
    assert_eq!(p.world_t_local.translation().x, 10.0);
    assert!((h.meta.stamp.nanos() - (t0 + 100_000_000)).abs() < 5_000_000_000);
    let mut info = LatestReader::open(&syncscan_core::info_topic(&stream), ReaderOptions::default()).unwrap();
    let lease = info
        .wait_newer(Duration::from_secs(2))
        .unwrap()
        .expect("the sensor info");
    let Ok((_, Message::SensorInfo(i))) = wire::decode(lease.bytes()) else {
        panic!("no sensor info");
    };
    assert_eq!(i.kind, syncscan_core::SensorKind::Pose);
    assert_eq!(i.name, "tracker");
    drop((reader, info));
    bridge.shutdown();
    drop(publisher);
    drop(talker);
    let _ = talker_session.close().wait();
    let _ = router.close().wait();
    remove_segments(&stream);
}

#[test]
fn router_restart_resumes_and_counts_gaps() {
    let port = free_port();
    let stream = format!("test-rosrestart-{}", std::process::id());
    let router = open(config("router", Some(port), None));
    // Clients: everything goes through the router.
    let bridge = RosBridgeIn::start(
        open(config("client", None, Some(port))),
        RosInOptions {
            topics: vec![InTopic::parse(&format!("/tracker={stream}")).unwrap()],
            ..RosInOptions::default()
        },
    )
    .unwrap();
    let talker = RosNode::new(
        open(config("client", None, Some(port))),
        &NodeOptions {
            name: "talker".into(),
            ..NodeOptions::default()
        },
    )
    .unwrap();
    let publisher = talker
        .publisher("/tracker", PoseStamped::TYPE, QosProfile::reliable(10))
        .unwrap();
    wait_until("the subscription", 20, || !bridge.topics()[0].key.is_empty());
    let mut sent = 0u64;
    let received = || bridge.topics()[0].published;
    // Before the restart: until one arrives, then ten more.
    wait_until("the first pose", 20, || {
        publisher.put(pose_cdr(0.0, syncscan_roszenoh::unix_now_ns())).unwrap();
        sent += 1;
        std::thread::sleep(Duration::from_millis(30));
        received() > 0
    });
    // Messages sent before the subscription matched are not gaps; those in flight arrive.
    std::thread::sleep(Duration::from_millis(300));
    let first_gaps_base = sent - received();
    for _ in 0..10 {
        publisher.put(pose_cdr(1.0, syncscan_roszenoh::unix_now_ns())).unwrap();
        sent += 1;
    }
    wait_until("ten more", 20, || received() + first_gaps_base == sent);
    let before = received();

    router.close().wait().unwrap();
    drop(router);
    for _ in 0..5 {
        publisher.put(pose_cdr(2.0, syncscan_roszenoh::unix_now_ns())).unwrap();
        sent += 1;
    }
    std::thread::sleep(Duration::from_millis(300));
    let router = open(config("router", Some(port), None));
    wait_until("the stream to resume", 60, || {
        publisher.put(pose_cdr(3.0, syncscan_roszenoh::unix_now_ns())).unwrap();
        sent += 1;
        std::thread::sleep(Duration::from_millis(50));
        received() > before
    });
    let r = bridge.topics().remove(0);
    // Every message sent after the first one received either arrived or is a counted gap.
    assert!(r.gaps >= 5, "{r:?}");
    assert_eq!(r.published + r.gaps + first_gaps_base, sent, "{r:?}");
    assert!(r.rejected.is_empty(), "{r:?}");
    bridge.shutdown();
    drop(publisher);
    drop(talker);
    let _ = router.close().wait();
    remove_segments(&stream);
}
