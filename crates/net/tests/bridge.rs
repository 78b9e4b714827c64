//! Both bridges in one process over unix sockets: late-joiner sensor info, and rejection of
//! malformed and foreign samples. Multi-process tests (TCP loopback, kills and restarts, 10,000
//! entries of 16 B and 1.35 MB) are the CLI's, in `crates/cli/tests/bridge.rs`.
//!
//! Every wait is bounded by a watchdog deadline; no test asserts how long something took.

use std::borrow::Cow;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta, MsgType};
use syncscan_core::{Pose, SensorInfo, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_net::{BridgeIn, BridgeInOptions, BridgeOut, BridgeOutOptions, InCounters, NetConfig, Qos, TopicSpec};
use syncscan_shm::{synthetic, FifoOptions, FifoReader, Writer, WriterOptions};
use zenoh::Wait;

const WATCHDOG: Duration = Duration::from_secs(30);

struct Fixture {
    topic: String,
    socket: PathBuf,
}

impl Fixture {
    fn new(name: &str) -> Fixture {
        let pid = std::process::id();
        let topic = format!("nettest-{name}-{pid}");
        let socket = std::env::temp_dir().join(format!("syncscan-nettest-{name}-{pid}.sock"));
        let _ = std::fs::remove_file(&socket);
        Fixture { topic, socket }
    }
    fn endpoint(&self) -> String {
        format!("unixsock-stream/{}", self.socket.display())
    }
    fn spec(&self) -> TopicSpec {
        TopicSpec::new(&self.topic, Qos::Fifo).unwrap()
    }
    fn remote(&self) -> String {
        format!("r-{}", self.topic)
    }
    fn out(&self) -> BridgeOut {
        BridgeOutOptions::new(NetConfig::new().listen(self.endpoint()), vec![self.spec()])
            .start()
            .expect("bridge out")
    }
    /// Starts a bridge out with `options` and waits until it is attached to the local buffer.
    fn out_with(&self, options: BridgeOutOptions) -> BridgeOut {
        let out = options.start().expect("bridge out");
        let deadline = Instant::now() + WATCHDOG;
        while !out.stats()[0].attached {
            assert!(Instant::now() < deadline, "bridge out never attached");
            std::thread::sleep(Duration::from_millis(10));
        }
        out
    }
    fn bridge_in(&self, extra_connect: Option<String>) -> BridgeIn {
        let mut net = NetConfig::new().connect(self.endpoint());
        if let Some(e) = extra_connect {
            net = net.connect(e);
        }
        let b = BridgeInOptions::new(net, vec![self.spec()])
            .local_prefix("r-")
            .start()
            .expect("bridge in");
        assert!(b.wait_ready(WATCHDOG), "bridge in not ready: {:?}", b.stats());
        b
    }
}

impl Drop for Fixture {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.socket);
        let _ = syncscan_shm::admin::remove(&self.topic);
        let _ = syncscan_shm::admin::remove(&self.remote());
    }
}

fn sensor_info() -> SensorInfo {
    SensorInfo {
        id: 3,
        name: "lsp".into(),
        kind: SensorKind::Pose,
        sync: SyncKind::SSynced,
        latency_ns: 1500,
        local_t_sensor: Pose::identity(),
        model: SensorModel::None,
    }
}

fn publish(writer: &mut Writer, msg: &Message<'_>, seq: u64) {
    let meta = Meta {
        sensor_id: 3,
        sequence: seq,
        stamp: Stamp::from_nanos(1000 + seq as i64),
        sync: SyncKind::SSynced,
    };
    let mut loan = writer.loan().expect("loan");
    let n = wire::encode(msg, &meta, loan.buf_mut()).expect("encode");
    loan.publish(n, meta.stamp).expect("publish");
}

/// A producer with a rate: a burst larger than the ring can outrun a fifo reader's spill
/// thread (the writer never waits), which the Multi-Buffer counts as a loss.
fn pace() {
    std::thread::sleep(Duration::from_millis(1));
}

fn synthetic_msg(seq: u64, payload: &mut [u8]) -> Message<'_> {
    synthetic::fill(payload, seq);
    Message::Bytes(payload)
}

/// Reads until `n` entries arrived or the watchdog fires; returns their decoded sequence
/// numbers and types.
fn read_n(reader: &mut FifoReader, n: usize) -> Vec<(u64, MsgType)> {
    let deadline = Instant::now() + WATCHDOG;
    let mut out = Vec::new();
    while out.len() < n && Instant::now() < deadline {
        match reader.next_timeout(Duration::from_millis(100)) {
            Ok(Some(e)) => {
                let (h, msg) = wire::decode(e.bytes()).expect("remote entries are valid messages");
                if let Message::Bytes(p) = msg {
                    assert_eq!(synthetic::verify(p), Ok(h.meta.sequence), "checksum");
                }
                out.push((h.meta.sequence, h.msg_type));
            }
            Ok(None) => {}
            Err(e) => panic!("remote reader: {e}"),
        }
    }
    out
}

fn stats_until(b: &BridgeIn, what: &str, ok: impl Fn(&InCounters) -> bool) -> InCounters {
    let deadline = Instant::now() + WATCHDOG;
    loop {
        let s = b.stats().remove(0);
        if ok(&s) {
            return s;
        }
        assert!(Instant::now() < deadline, "watchdog: {what}: {s:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn late_joiner_gets_sensor_info_first_then_every_entry_in_order() {
    let f = Fixture::new("late");
    let mut writer = WriterOptions::new(&f.topic).slots(64).capacity(4096).create().unwrap();
    let out = f.out();
    let deadline = Instant::now() + WATCHDOG;
    while !out.stats()[0].attached {
        assert!(Instant::now() < deadline, "bridge out never attached");
        std::thread::sleep(Duration::from_millis(10));
    }
    // The producer announces its sensor, then streams; bridge out sees the SensorInfo go by.
    let info = sensor_info();
    publish(&mut writer, &Message::SensorInfo(Cow::Borrowed(&info)), 0);
    let deadline = Instant::now() + WATCHDOG;
    while !out.stats()[0].has_sensor_info {
        assert!(Instant::now() < deadline, "bridge out never saw the sensor info");
        std::thread::sleep(Duration::from_millis(10));
    }
    // A bridge in that joins later still gets the SensorInfo, as the first entry.
    let bridge = f.bridge_in(None);
    let mut reader = FifoReader::open(&f.remote(), FifoOptions::default()).unwrap();
    let mut latest = syncscan_shm::LatestReader::open(&f.remote(), Default::default()).unwrap();
    let first = latest
        .latest()
        .unwrap()
        .expect("the sensor info was written on creation");
    let (h, msg) = wire::decode(first.bytes()).unwrap();
    assert_eq!(h.msg_type, MsgType::SensorInfo);
    assert_eq!(msg, Message::SensorInfo(Cow::Owned(info)));
    drop(first);
    let mut payload = vec![0u8; 200];
    for seq in 1..=300 {
        publish(&mut writer, &synthetic_msg(seq, &mut payload), seq);
        pace();
    }
    let got = read_n(&mut reader, 300);
    assert_eq!(got, (1..=300).map(|s| (s, MsgType::Bytes)).collect::<Vec<_>>());
    let s = bridge.stats().remove(0);
    assert_eq!((s.info_written, s.gaps, s.rejected), (1, 0, 0), "{s:?}");
    assert_eq!(out.stats()[0].sent, 301);
}

#[test]
fn malformed_and_foreign_samples_are_counted_and_rejected() {
    let f = Fixture::new("foreign");
    let mut writer = WriterOptions::new(&f.topic).slots(64).capacity(4096).create().unwrap();
    let _out = f.out();
    // A foreign peer that bridge in also connects to, publishing on the topic's key.
    let rogue_socket = f.socket.with_extension("rogue");
    let _ = std::fs::remove_file(&rogue_socket);
    let rogue_ep = format!("unixsock-stream/{}", rogue_socket.display());
    let rogue = zenoh::open(NetConfig::new().listen(&rogue_ep).to_zenoh().unwrap())
        .wait()
        .unwrap();
    let bridge = f.bridge_in(Some(rogue_ep));
    let mut reader = FifoReader::open(&f.remote(), FifoOptions::default()).unwrap();
    let key = format!("syncscan/{}", f.topic);
    let publisher = rogue.declare_publisher(key).wait().unwrap();
    let deadline = Instant::now() + WATCHDOG;
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(
            Instant::now() < deadline,
            "bridge in never subscribed on the rogue peer"
        );
        std::thread::sleep(Duration::from_millis(10));
    }

    let mut valid = vec![0u8; 64];
    let good = wire::encode_to_buf(
        &synthetic_msg(1, &mut valid),
        &Meta {
            sensor_id: 3,
            sequence: 1,
            stamp: Stamp::from_nanos(1),
            sync: SyncKind::SSynced,
        },
    )
    .unwrap();
    let mut bad_crc = good.as_slice().to_vec();
    bad_crc[20] ^= 0xff;
    let mut trailing = good.as_slice().to_vec();
    trailing.extend_from_slice(&[0; 8]);
    let mut bad_len = good.as_slice().to_vec();
    bad_len.truncate(60);
    let huge = vec![0xabu8; 8192]; // larger than the local capacity
    let samples: Vec<Vec<u8>> = vec![
        Vec::new(),
        b"hello, not syncscan".to_vec(),
        bad_crc,
        trailing,
        bad_len,
        vec![0; 48],
        huge,
    ];
    for s in &samples {
        publisher.put(s.clone()).wait().unwrap();
    }
    let s = stats_until(&bridge, "rejections", |s| {
        s.rejected + s.too_large >= samples.len() as u64
    });
    assert_eq!((s.rejected, s.too_large, s.written), (6, 1, 0), "{s:?}");
    assert!(s.last_error.is_some());
    // The stream itself is unharmed.
    let mut payload = vec![0u8; 100];
    for seq in 1..=50 {
        publish(&mut writer, &synthetic_msg(seq, &mut payload), seq);
        pace();
    }
    let got = read_n(&mut reader, 50);
    assert_eq!(got.len(), 50);
    assert!(got.iter().map(|g| g.0).eq(1..=50));
    let s = bridge.stats().remove(0);
    assert_eq!((s.written, s.rejected, s.gaps), (50, 6, 0), "{s:?}");
    drop(publisher);
    let _ = rogue.close().wait();
    let _ = std::fs::remove_file(&rogue_socket);
}

#[test]
fn a_burst_of_small_entries_is_batched_and_arrives_whole_and_in_order() {
    let f = Fixture::new("burst");
    let mut writer = WriterOptions::new(&f.topic).slots(4096).capacity(256).create().unwrap();
    let out = f.out();
    let deadline = Instant::now() + WATCHDOG;
    while !out.stats()[0].attached {
        assert!(Instant::now() < deadline, "bridge out never attached");
        std::thread::sleep(Duration::from_millis(10));
    }
    let bridge = f.bridge_in(None);
    let mut reader = FifoReader::open(&f.remote(), FifoOptions::default()).unwrap();
    // 2000 entries published at once (well inside the ring): bridge out finds them waiting
    // and sends several per sample; every one arrives, validated, in order.
    let mut payload = vec![0u8; 40];
    for seq in 1..=2000 {
        publish(&mut writer, &synthetic_msg(seq, &mut payload), seq);
    }
    let got = read_n(&mut reader, 2000);
    assert_eq!(got, (1..=2000).map(|s| (s, MsgType::Bytes)).collect::<Vec<_>>());
    let o = out.stats().remove(0);
    assert_eq!((o.sent, o.local_dropped, o.invalid), (2000, 0, 0), "{o:?}");
    assert!(o.samples < o.sent, "no batch was formed: {o:?}");
    let s = bridge.stats().remove(0);
    assert_eq!((s.written, s.rejected, s.gaps), (2000, 0, 0), "{s:?}");
    assert_eq!(s.received, o.samples, "{s:?}");
}

#[test]
fn batched_samples_are_split_and_a_bad_batch_is_rejected_whole() {
    let f = Fixture::new("split");
    let _writer = WriterOptions::new(&f.topic).slots(64).capacity(4096).create().unwrap();
    let _out = f.out();
    let rogue_socket = f.socket.with_extension("rogue");
    let _ = std::fs::remove_file(&rogue_socket);
    let rogue_ep = format!("unixsock-stream/{}", rogue_socket.display());
    let rogue = zenoh::open(NetConfig::new().listen(&rogue_ep).to_zenoh().unwrap())
        .wait()
        .unwrap();
    let bridge = f.bridge_in(Some(rogue_ep));
    let mut reader = FifoReader::open(&f.remote(), FifoOptions::default()).unwrap();
    let publisher = rogue.declare_publisher(format!("syncscan/{}", f.topic)).wait().unwrap();
    let deadline = Instant::now() + WATCHDOG;
    while !publisher.matching_status().wait().unwrap().matching() {
        assert!(
            Instant::now() < deadline,
            "bridge in never subscribed on the rogue peer"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let encode = |seq: u64, len: usize| {
        let mut p = vec![0u8; len];
        let meta = Meta {
            sensor_id: 3,
            sequence: seq,
            stamp: Stamp::from_nanos(seq as i64),
            sync: SyncKind::SSynced,
        };
        wire::encode_to_buf(&synthetic_msg(seq, &mut p), &meta)
            .unwrap()
            .as_slice()
            .to_vec()
    };
    // Two whole messages, then a truncated third: nothing of this sample is written.
    let mut bad = [encode(1, 24), encode(2, 100)].concat();
    bad.extend_from_slice(&encode(3, 24)[..40]);
    publisher.put(bad).wait().unwrap();
    // Three whole messages of different sizes: split, each written in order.
    let good = [encode(1, 24), encode(2, 100), encode(3, 17)].concat();
    publisher.put(good).wait().unwrap();
    let got = read_n(&mut reader, 3);
    assert_eq!(got, (1..=3).map(|s| (s, MsgType::Bytes)).collect::<Vec<_>>());
    let s = stats_until(&bridge, "two samples", |s| s.received >= 2);
    assert_eq!((s.received, s.rejected, s.written, s.gaps), (2, 1, 3, 0), "{s:?}");
    assert!(reader.next_timeout(Duration::from_millis(200)).unwrap().is_none());
    drop(publisher);
    let _ = rogue.close().wait();
    let _ = std::fs::remove_file(&rogue_socket);
}

#[test]
fn access_control_from_the_config_file_is_applied() {
    // bridge in with a config whose ACL denies incoming puts: nothing is written.
    let f = Fixture::new("acl");
    let mut writer = WriterOptions::new(&f.topic).slots(64).capacity(4096).create().unwrap();
    let _out = f.out();
    let cfg = f.socket.with_extension("json5");
    std::fs::write(
        &cfg,
        r#"{ access_control: { enabled: true, default_permission: "allow",
              rules: [{ id: "no-data", permission: "deny", flows: ["ingress"], messages: ["put"],
                        key_exprs: ["syncscan/**"] }],
              subjects: [{ id: "local", link_protocols: ["unixsock-stream"] }],
              policies: [{ rules: ["no-data"], subjects: ["local"] }] } }"#,
    )
    .unwrap();
    let bridge = BridgeInOptions::new(NetConfig::new().config_file(&cfg).connect(f.endpoint()), vec![f.spec()])
        .local_prefix("r-")
        .start()
        .expect("bridge in");
    // Queries (the stream description) are allowed, so the writer is created...
    assert!(bridge.wait_ready(WATCHDOG), "{:?}", bridge.stats());
    let mut payload = vec![0u8; 100];
    for seq in 1..=20 {
        publish(&mut writer, &synthetic_msg(seq, &mut payload), seq);
    }
    // ...but no sample passes the ACL. Wait until bridge out has sent them all, then a while.
    let deadline = Instant::now() + WATCHDOG;
    while _out.stats()[0].sent < 20 {
        assert!(Instant::now() < deadline, "bridge out did not send");
        std::thread::sleep(Duration::from_millis(10));
    }
    let mut reader = FifoReader::open(&f.remote(), FifoOptions::default()).unwrap();
    assert!(reader.next_timeout(Duration::from_millis(500)).unwrap().is_none());
    assert_eq!(bridge.stats()[0].received, 0);
    let _ = std::fs::remove_file(&cfg);
}

#[test]
fn the_documented_tls_and_acl_example_config_parses() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/tls-acl.json5");
    let cfg = NetConfig::new()
        .config_file(path)
        .listen("tls/127.0.0.1:0")
        .to_zenoh()
        .expect("the example file is a valid Zenoh configuration");
    assert_eq!(cfg.get_json("access_control/default_permission").unwrap(), "\"deny\"");
    assert_eq!(cfg.get_json("transport/link/tls/enable_mtls").unwrap(), "true");
    assert_eq!(cfg.get_json("scouting/multicast/enabled").unwrap(), "false");
}

#[test]
fn every_entry_arrives_in_order_whether_bridge_out_sleeps_at_once_or_spins_long() {
    for (name, spin) in [("nospin", Duration::ZERO), ("longspin", Duration::from_millis(20))] {
        let f = Fixture::new(name);
        let mut writer = WriterOptions::new(&f.topic).slots(1024).capacity(256).create().unwrap();
        let out = f.out_with(BridgeOutOptions::new(NetConfig::new().listen(f.endpoint()), vec![f.spec()]).spin(spin));
        let bridge = f.bridge_in(None);
        let mut reader = FifoReader::open(&f.remote(), FifoOptions::default()).unwrap();
        let mut payload = vec![0u8; 40];
        // Paced entries (each may find the thread asleep or still spinning), then a burst.
        for seq in 1..=100 {
            publish(&mut writer, &synthetic_msg(seq, &mut payload), seq);
            if seq % 10 == 0 {
                pace();
            }
        }
        for seq in 101..=400 {
            publish(&mut writer, &synthetic_msg(seq, &mut payload), seq);
        }
        let got = read_n(&mut reader, 400);
        assert_eq!(
            got,
            (1..=400).map(|s| (s, MsgType::Bytes)).collect::<Vec<_>>(),
            "spin {spin:?}"
        );
        // The counters follow the put, which may return after the remote side has written.
        let deadline = Instant::now() + WATCHDOG;
        let mut o = out.stats().remove(0);
        while o.sent < 400 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
            o = out.stats().remove(0);
        }
        assert_eq!(
            (o.sent, o.local_dropped, o.invalid),
            (400, 0, 0),
            "spin {spin:?}: {o:?}"
        );
        let s = bridge.stats().remove(0);
        assert_eq!((s.written, s.rejected, s.gaps), (400, 0, 0), "spin {spin:?}: {s:?}");
    }
}
