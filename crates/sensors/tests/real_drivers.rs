//! The real-device drivers across the real protocol bridge into real Multi-Buffers: for each
//! device, the packets of the shared captures are sent over UDP loopback to a bridge hosting
//! the driver (bound to `127.0.0.1:0`), read back from the stream's Multi-Buffer with a
//! `FifoReader`, and checked against the reference decodings (NatNet: `expected_decodings.json`;
//! Ouster: ouster-sdk's digest of the scan's range field). Garbage datagrams are interleaved:
//! they are counted as rejected and the next good packet still decodes. Captures are also
//! replayed directly (fast and with their timing), and bad configurations fail clearly.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use md5::{Digest, Md5};
use serde_json::{json, Value};
use syncscan_core::wire::{decode, AlignedBuf, Message};
use syncscan_core::{RangeModel, SensorKind, SensorModel, Stamp, SyncKind};
use syncscan_sensors::bridge::drivers;
use syncscan_sensors::bridge::{
    BridgeError, DriverArgs, DriverError, ProtocolBridge, RunConfig, SinkConfig, StreamReport,
};
use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::natnet::{self, NatNetDecoder};
use syncscan_sensors::decode::ouster::{OusterMeta, ScanBatcher};
use syncscan_sensors::decode::sick;
use syncscan_sensors::decode::velodyne::{self, DataPacket, Geometry, Model};
use syncscan_sensors::sim::Pace;

const S: i64 = 1_000_000_000;

fn data_path(rel: &str) -> String {
    common::data_path(rel)
}

fn testdata_path(rel: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("testdata")
        .join(rel)
        .display()
        .to_string()
}

/// A bridge running one live driver into a shared-memory Multi-Buffer, with a fifo reader
/// attached before anything is sent.
struct Live {
    addr: SocketAddr,
    topic: String,
    stop: Arc<AtomicBool>,
    run: JoinHandle<Result<Vec<StreamReport>, BridgeError>>,
    fifo: syncscan_shm::FifoReader,
    sender: UdpSocket,
    /// Removes the stream's segments when the test ends, passed or failed (dropped last).
    _segments: syncscan_testdata::SegmentGuard,
}

impl Live {
    /// Starts `driver` with `params` plus `"bind": "127.0.0.1:0"`, running at most `seconds`.
    fn start(driver: &str, mut params: Value, test: &str, seconds: i64) -> Live {
        params["bind"] = json!("127.0.0.1:0");
        let mut b = ProtocolBridge::new();
        b.add_from_registry(driver, &params, None).unwrap();
        let (name, addr) = b.local_addrs().remove(0);
        let addr = addr.expect("a live driver reports its bound address");
        assert!(addr.port() != 0);
        let prefix = format!("test-real-{}-{test}", std::process::id());
        let segments = syncscan_testdata::SegmentGuard::new([format!("{prefix}.")]);
        let topic = format!("{prefix}.{name}");
        let stop = Arc::new(AtomicBool::new(false));
        let cfg = RunConfig {
            pace: Pace::real_time_now(),
            duration_ns: seconds * S,
            warmup_ns: 0,
            sink: SinkConfig::Shm { prefix, slots: 16 },
        };
        let flag = stop.clone();
        let run = std::thread::spawn(move || b.run_until(&cfg, flag));
        syncscan_shm::wait_for_segment(&topic, Duration::from_secs(20)).unwrap();
        let fifo = syncscan_shm::FifoReader::open(&topic, Default::default()).unwrap();
        Live {
            addr,
            topic,
            stop,
            run,
            fifo,
            sender: UdpSocket::bind("127.0.0.1:0").unwrap(),
            _segments: segments,
        }
    }

    /// Sends one datagram, then leaves the driver a moment (the loopback socket buffer is small).
    fn send(&self, payload: &[u8]) {
        self.sender.send_to(payload, self.addr).unwrap();
        std::thread::sleep(Duration::from_millis(1));
    }

    /// Reads `n` entries (copied out of their slots), failing after 30 s.
    fn read(&mut self, n: usize) -> Vec<AlignedBuf> {
        let mut out = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        while out.len() < n {
            assert!(
                Instant::now() < deadline,
                "{}: only {} of {n} entries",
                self.topic,
                out.len()
            );
            if let Some(e) = self.fifo.next_timeout(Duration::from_millis(100)).unwrap() {
                out.push(AlignedBuf::from_bytes(e.bytes()));
            }
        }
        out
    }

    /// Asserts that nothing more arrives within `ms`.
    fn assert_quiet(&mut self, ms: u64) {
        if let Ok(Some(e)) = self.fifo.next_timeout(Duration::from_millis(ms)) {
            let (h, m) = decode(e.bytes()).unwrap();
            panic!(
                "{}: unexpected entry {} ({:?})",
                self.topic,
                h.meta.sequence,
                m.msg_type()
            );
        }
    }

    /// The stream's SensorInfo from its `.info` companion buffer.
    fn info(&self) -> syncscan_core::SensorInfo {
        let info_topic = format!("{}.info", self.topic);
        syncscan_shm::wait_for_segment(&info_topic, Duration::from_secs(20)).unwrap();
        let mut r = syncscan_shm::LatestReader::open(&info_topic, Default::default()).unwrap();
        let lease = r.latest().unwrap().expect("the info entry");
        let (_, msg) = decode(lease.bytes()).unwrap();
        let Message::SensorInfo(si) = msg else {
            panic!("not a SensorInfo")
        };
        si.into_owned()
    }

    /// Stops the run (or waits for its end) and returns the stream's report.
    fn finish(self, stop: bool) -> StreamReport {
        let Live {
            stop: flag, run, fifo, ..
        } = self;
        // Detach first, so that the writer removes the segment when the run ends.
        drop(fifo);
        if stop {
            flag.store(true, Ordering::Relaxed);
        }
        run.join().unwrap().unwrap().remove(0)
    }
}

/// Runs one driver over a capture in virtual time into process memory.
fn replay(driver: &str, params: Value) -> StreamReport {
    let mut b = ProtocolBridge::new();
    b.add_from_registry(driver, &params, None).unwrap();
    let cfg = RunConfig {
        pace: Pace::Virtual,
        duration_ns: 3600 * S,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 100 },
    };
    b.run(&cfg).unwrap().remove(0)
}

fn natnet_packet(name: &str) -> Vec<u8> {
    common::data(&format!("natnet/{name}"))
}

fn expected() -> Value {
    serde_json::from_slice(&common::data("natnet/expected_decodings.json")).unwrap()
}

/// Checks a pose entry against the expected decoding of `mocapframe_packet_v3.bin`.
fn check_expected_pose(buf: &AlignedBuf) {
    let exp = &expected()["mocapframe_packet_v3.bin"]["rigid_bodies"][0];
    let (h, msg) = decode(buf.as_slice()).unwrap();
    assert_eq!(h.meta.sync, SyncKind::Unsynced);
    let Message::Pose(p) = msg else {
        panic!("not a pose: {:?}", msg.msg_type())
    };
    assert_eq!(p.quality, 1.0, "tracking_valid");
    let t = p.world_t_local.translation();
    for k in 0..3 {
        common::close("position", t[k], exp["position"][k].as_f64().unwrap(), 1e-6);
    }
    let q = p.world_t_local.rotation();
    let e: Vec<f64> = (0..4).map(|k| exp["orientation_xyzw"][k].as_f64().unwrap()).collect();
    let dot = q.i * e[0] + q.j * e[1] + q.k * e[2] + q.w * e[3];
    assert!((dot.abs() - 1.0).abs() < 1e-6, "orientation {q:?} vs {e:?}");
}

/// The exposure-to-transmit latency of a frame, ns, from the server clock's rate.
fn frame_latency_ns(frame: &[u8]) -> i64 {
    let natnet::Message::FrameOfData(f) = NatNetDecoder::default().decode(frame).unwrap() else {
        panic!()
    };
    let hz = expected()["serverinfo_packet_v3.bin"]["high_resolution_clock_frequency"]
        .as_i64()
        .unwrap();
    ((i128::from(f.timing.transmit - f.timing.camera_mid_exposure) * 1_000_000_000) / i128::from(hz)) as i64
}

#[test]
fn natnet_live_poses_match_the_expected_decodings() {
    let mut live = Live::start("natnet", json!({"rigid_body": 2}), "natnet", 60);
    let frame = natnet_packet("mocapframe_packet_v3.bin");
    let occluded = natnet_packet("mocapframe_packet_occluded_v3.bin");
    // How many frames carry body 2, by the decoder directly.
    let with_body = [&frame, &occluded]
        .iter()
        .filter(|p| match NatNetDecoder::default().decode(p).unwrap() {
            natnet::Message::FrameOfData(f) => f.rigid_bodies.iter().any(|b| b.id == 2),
            _ => false,
        })
        .count();
    assert!(with_body >= 1);
    live.send(&natnet_packet("serverinfo_packet_v3.bin"));
    live.send(&natnet_packet("modeldef_packet_v3.bin"));
    live.send(b"not natnet at all");
    live.send(&frame[..frame.len() / 2]);
    live.send(&frame);
    live.send(&natnet_packet("echoresponse_packet_v3.bin"));
    live.send(&[0xff; 3]);
    live.send(&occluded);
    let got = live.read(with_body);
    check_expected_pose(&got[0]);
    let si = live.info();
    assert_eq!((si.name.as_str(), si.kind), ("natnet", SensorKind::Pose));
    live.assert_quiet(300);
    let r = live.finish(true);
    assert_eq!(r.entries, with_body as u64);
    assert_eq!(r.rejected, 3, "garbage, a truncated frame and a 3-byte datagram");
    // Stamped at the mid-exposure: before the run's clock at the end, and the stamps increase.
    let stamps: Vec<Stamp> = got.iter().map(|b| decode(b.as_slice()).unwrap().0.meta.stamp).collect();
    assert!(stamps.windows(2).all(|w| w[1] > w[0]), "{stamps:?}");
}

/// Writes a pcap of UDP datagrams `(seconds since the first, payload, destination port)`.
fn write_pcap(path: &std::path::Path, packets: &[(f64, &[u8], u16)]) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = pcap_file::pcap::PcapWriter::new(file).unwrap();
    let t0 = Duration::from_secs(1_600_000_000);
    for (t, payload, port) in packets {
        let b = etherparse::PacketBuilder::ethernet2([2, 0, 0, 0, 0, 1], [2, 0, 0, 0, 0, 2])
            .ipv4([192, 168, 0, 106], [192, 168, 0, 100], 64)
            .udp(1510, *port);
        let mut frame = Vec::with_capacity(b.size(payload.len()));
        b.write(&mut frame, payload).unwrap();
        let pkt = pcap_file::pcap::PcapPacket::new(t0 + Duration::from_secs_f64(*t), frame.len() as u32, &frame);
        w.write_packet(&pkt).unwrap();
    }
}

fn temp_file(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("syncscan-real-drivers-{}-{name}", std::process::id()))
}

#[test]
fn natnet_capture_replay_stamps_at_mid_exposure_with_the_capture_timing() {
    let info = natnet_packet("serverinfo_packet_v3.bin");
    let frame = natnet_packet("mocapframe_packet_v3.bin");
    let path = temp_file("natnet.pcap");
    write_pcap(
        &path,
        &[(0.0, &info, 1511), (0.010, &frame, 1511), (0.300, b"garbage", 1511)],
    );
    let capture = path.display().to_string();
    // Fast: the arrival is the capture time since the first datagram (10 ms); the first
    // observation of the server clock maps the transmit time to that arrival, so the stamp is
    // exactly 10 ms minus the frame's exposure-to-transmit latency.
    let r = replay("natnet", json!({"capture": capture, "replay": "fast"}));
    assert_eq!((r.entries, r.rejected), (1, 1));
    check_expected_pose(&r.kept[0]);
    let (h, _) = decode(r.kept[0].as_slice()).unwrap();
    assert_eq!(h.meta.stamp, Stamp(10_000_000 - frame_latency_ns(&frame)));
    // Timed, in real time: the replay takes the capture's 300 ms.
    let mut b = ProtocolBridge::new();
    b.add_from_registry("natnet", &json!({"capture": capture}), None)
        .unwrap();
    let t = Instant::now();
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns: 60 * S,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 10 },
    };
    let r2 = b.run(&cfg).unwrap().remove(0);
    assert!(t.elapsed() >= Duration::from_millis(300), "{:?}", t.elapsed());
    assert_eq!((r2.entries, r2.rejected), (1, 1));
    let (h2, _) = decode(r2.kept[0].as_slice()).unwrap();
    // The same stamp, up to the scheduler's wake-up delay of the 10 ms wait.
    assert!(h2.meta.stamp >= h.meta.stamp && h2.meta.stamp - h.meta.stamp < 50_000_000);
    std::fs::remove_file(&path).ok();
}

fn md5_u32(v: impl IntoIterator<Item = u32>) -> String {
    let mut h = Md5::new();
    for x in v {
        h.update(x.to_le_bytes());
    }
    format!("{:x}", h.finalize())
}

/// Checks a published Ouster scan: dimensions, the first-return range field's md5 against
/// ouster-sdk's digest, and the valid count and range sum against the decoder's direct output.
fn check_ouster_scan(stem: &str, buf: &AlignedBuf) {
    let meta_text = String::from_utf8(common::data(&format!("lidar/{stem}.json"))).unwrap();
    let meta = OusterMeta::from_json(&meta_text).unwrap();
    let digest: Value = serde_json::from_slice(&common::data(&format!("lidar/{stem}_digest.json"))).unwrap();
    let (datagrams, _) = read_capture(&common::data(&format!("lidar/{stem}.pcap"))).unwrap();
    let mut batcher = ScanBatcher::new(meta.clone());
    let mut scans = Vec::new();
    for d in datagrams.iter().filter(|d| d.dst_port() == Some(meta.udp_port_lidar)) {
        scans.extend(batcher.push(&d.payload, None).unwrap());
    }
    scans.extend(batcher.finish());
    assert_eq!(scans.len(), 1);
    let direct = &scans[0];
    let (h, msg) = decode(buf.as_slice()).unwrap();
    assert_eq!(h.meta.sync, SyncKind::Unsynced);
    let Message::RangeImage(v) = msg else {
        panic!("not a range image")
    };
    assert_eq!(
        (v.nu() as usize, v.nv() as usize),
        (meta.pixels_per_column, meta.columns_per_frame)
    );
    let mm: Vec<u32> = v
        .data()
        .iter()
        .map(|&r| {
            if r.is_nan() {
                0
            } else {
                (f64::from(r) * 1000.0).round() as u32
            }
        })
        .collect();
    assert_eq!(mm, direct.range, "{stem}: ranges as the decoder's");
    assert_eq!(
        md5_u32(mm.iter().copied()),
        digest["scans"][0]["RANGE"].as_str().unwrap(),
        "{stem}: RANGE digest"
    );
    assert_eq!(v.valid_count(), direct.valid());
    assert_eq!(mm.iter().map(|&x| u64::from(x)).sum::<u64>(), direct.range_sum_mm());
}

fn ouster_live(stem: &str, test: &str) {
    let params = json!({"metadata": data_path(&format!("lidar/{stem}.json")), "name": "lidar"});
    let mut live = Live::start("ouster", params, test, 60);
    let meta = OusterMeta::from_json(&String::from_utf8(common::data(&format!("lidar/{stem}.json"))).unwrap()).unwrap();
    let si = live.info();
    let SensorModel::Range { nu, nv, model } = &si.model else {
        panic!("not a range sensor")
    };
    assert_eq!(
        (*nu as usize, *nv as usize),
        (meta.pixels_per_column, meta.columns_per_frame)
    );
    assert_eq!(
        model,
        &RangeModel::RayTable(meta.ray_table()),
        "the beam intrinsics' ray table"
    );
    let (datagrams, _) = read_capture(&common::data(&format!("lidar/{stem}.pcap"))).unwrap();
    let lidar: Vec<_> = datagrams
        .iter()
        .filter(|d| d.dst_port() == Some(meta.udp_port_lidar))
        .collect();
    assert_eq!(lidar.len(), 64);
    for (k, d) in lidar.iter().enumerate() {
        if k == 10 {
            live.send(&[0x55; 200]);
            live.send(&d.payload[..d.payload.len() - 7]);
        }
        live.send(&d.payload);
    }
    // The scan is published on its last column, before any later packet.
    let got = live.read(1);
    check_ouster_scan(stem, &got[0]);
    live.assert_quiet(300);
    let r = live.finish(true);
    assert_eq!((r.entries, r.rejected), (1, 2));
}

#[test]
fn ouster_legacy_live_scan_matches_the_sdk_digest() {
    ouster_live("OS-1-32-G_v2.1.1_1024x10", "os1");
}

#[test]
fn ouster_dual_return_live_scan_matches_the_sdk_digest() {
    if !common::need(&["lidar/OS-0-32-U1_v2.2.0_1024x10.pcap"]) {
        return;
    }
    ouster_live("OS-0-32-U1_v2.2.0_1024x10", "os0");
}

#[test]
fn ouster_capture_replay_skips_imu_packets_and_matches_the_digest() {
    for stem in ["OS-1-32-G_v2.1.1_1024x10", "OS-0-32-U1_v2.2.0_1024x10"] {
        if !common::need(&[&format!("lidar/{stem}.pcap")]) {
            continue;
        }
        let r = replay(
            "ouster",
            json!({
                "capture": data_path(&format!("lidar/{stem}.pcap")),
                "metadata": data_path(&format!("lidar/{stem}.json")),
                "replay": "fast",
            }),
        );
        assert_eq!((r.entries, r.rejected), (1, 0), "{stem}: one scan, IMU packets ignored");
        check_ouster_scan(stem, &r.kept[0]);
        // Stamped at the middle of the scan (about 50 ms into its 98 ms of packets).
        let (h, _) = decode(r.kept[0].as_slice()).unwrap();
        assert!(
            h.meta.stamp > Stamp(0) && h.meta.stamp < Stamp(100_000_000),
            "{stem}: {:?}",
            h.meta.stamp
        );
    }
}

/// The shared VLP-16 packet with its block azimuths turned by `turn` hundredths of a degree and
/// its timestamp moved by `dt_us`.
fn vlp16_variant(packet: &[u8], turn: u16, dt_us: u32) -> Vec<u8> {
    let mut p = packet.to_vec();
    for b in 0..velodyne::BLOCKS {
        let o = b * 100 + 2;
        let az = u16::from_le_bytes([p[o], p[o + 1]]);
        p[o..o + 2].copy_from_slice(&((az + turn) % 36_000).to_le_bytes());
    }
    let ts = u32::from_le_bytes(p[1200..1204].try_into().unwrap());
    p[1200..1204].copy_from_slice(&(ts + dt_us).to_le_bytes());
    p
}

/// The binned `16 x columns` image of VLP-16 packets, by the driver's documented rule: row =
/// 15 - ring (the highest laser on top), column = the return's azimuth bin.
fn vlp16_expected(packets: &[Vec<u8>], columns: usize) -> Vec<f32> {
    let g = Geometry::new(Model::Vlp16);
    let mut cells = vec![f32::NAN; 16 * columns];
    for p in packets {
        DataPacket::parse(p).unwrap().for_each_return(&g, |r| {
            let az = f64::from(r.azimuth) / 100.0;
            let j = ((az / 360.0 * columns as f64) as usize).min(columns - 1);
            cells[(15 - usize::from(r.ring)) * columns + j] = f32::from(r.distance) * 0.002;
        });
    }
    cells
}

fn same_cells(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x.is_nan() && y.is_nan()) || x == y)
}

#[test]
fn vlp16_live_revolutions_are_binned_and_flushed_at_the_end() {
    let (d, _) = read_capture(&common::data("lidar/VLI-16-one-packet.pcap")).unwrap();
    let real = d[0].payload.clone();
    // A revolution: the real packet, then the same firings half a turn later, then three
    // quarters, then a full turn: the scan ends there (360 degrees covered); the next packet
    // starts the next scan, flushed at the end.
    let p1 = real.clone();
    let p2 = vlp16_variant(&real, 18_000, 1_327);
    let p3 = vlp16_variant(&real, 27_000, 2_000);
    let p4 = vlp16_variant(&real, 100, 3_000);
    let p5 = vlp16_variant(&real, 9_000, 100_000);
    let columns = 3600;
    // The sample's product byte (0x1e) is no known model: the model is given.
    let mut live = Live::start("vlp16", json!({"columns": columns, "model": "VLP16"}), "vlp16", 3);
    live.send(&p1);
    live.send(b"\x00\x01 short");
    live.send(&p2);
    live.send(&p3);
    live.send(&p4);
    live.send(&p5);
    let got = live.read(2);
    let r = live.finish(false);
    assert_eq!((r.entries, r.rejected), (2, 1));
    let images: Vec<Vec<f32>> = got
        .iter()
        .map(|b| {
            let (_, m) = decode(b.as_slice()).unwrap();
            let Message::RangeImage(v) = m else { panic!() };
            assert_eq!((v.nu(), v.nv()), (16, columns as u32));
            v.data().to_vec()
        })
        .collect();
    assert!(same_cells(&images[0], &vlp16_expected(&[p1, p2, p3, p4], columns)));
    assert!(same_cells(&images[1], &vlp16_expected(&[p5], columns)));
    let stamps: Vec<Stamp> = got.iter().map(|b| decode(b.as_slice()).unwrap().0.meta.stamp).collect();
    assert!(stamps[1] > stamps[0]);
}

fn repo_velodyne(name: &str) -> String {
    format!("{}/../../tests/data/velodyne/{name}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn velodyne_replay_is_stamped_by_gps_time_once_the_pps_is_locked() {
    let path = repo_velodyne("mrpt_sample_velodyne_vlp16_gps.pcap");
    let r = replay("velodyne", json!({"capture": path, "replay": "fast"}));
    // The reference decoder's 4 scans (tests/data/velodyne), 16 rings.
    assert_eq!((r.entries, r.rejected), (4, 0));
    assert_eq!(r.method.name(), "device_clock_pps");
    let SensorModel::Range { nu, nv, model } = &r.info.model else {
        panic!()
    };
    assert_eq!((*nu, *nv), (16, 1800));
    model.validate(16, 1800).unwrap();
    // The first scan starts before the first position packet (PPS unknown: clock estimator);
    // the others are UTC: 08:00:00 of 2016-01-21 (the hour from the capture's clock) plus the
    // packets' microseconds, on the replay's global clock (0 = the first datagram).
    let (d, _) = read_capture(&std::fs::read(&path).unwrap()).unwrap();
    let t0 = d[0].capture_time_ns.unwrap();
    let hour_ns: i64 = 1_453_363_200 * 1_000_000_000;
    let reference: Value =
        serde_json::from_slice(&std::fs::read(repo_velodyne("mrpt_sample_velodyne_vlp16_gps.reference.json")).unwrap())
            .unwrap();
    for (k, buf) in r.kept.iter().enumerate().skip(1) {
        let s = &reference["scans"][k];
        let first = s["first_packet_device_usec_toh"].as_i64().unwrap() * 1_000;
        let last = s["last_packet_device_usec_toh"].as_i64().unwrap() * 1_000;
        let mid = first + (last - first) / 2;
        let (h, m) = decode(buf.as_slice()).unwrap();
        assert_eq!(h.meta.stamp, Stamp(hour_ns + mid - t0), "scan {k}");
        let Message::RangeImage(v) = m else { panic!() };
        let cells = v.data().iter().filter(|x| !x.is_nan()).count() as u64;
        // Binning keeps at most one return per cell.
        assert!(cells > 0 && cells <= s["num_points"].as_u64().unwrap());
    }
    // The GPS clock of this recording was 0.37 s behind the recorder's: the first scan, stamped
    // by the recorder's clock, is later than GPS would have put it.
    let (h0, _) = decode(r.kept[0].as_slice()).unwrap();
    assert!(h0.meta.stamp > Stamp(0));
    // Stamped by the device clock only, the same scans are on the recorder's clock.
    let r = replay(
        "velodyne",
        json!({"capture": path, "replay": "fast", "stamping": "unsynced_clock"}),
    );
    assert_eq!(r.entries, 4);
    let (h1, _) = decode(r.kept[1].as_slice()).unwrap();
    assert!(h1.meta.stamp > Stamp(100_000_000), "{:?}", h1.meta.stamp);
}

#[test]
fn velodyne_hdl32e_replay_has_32_rings_and_bad_models_are_refused() {
    let path = repo_velodyne("mrpt_sample_velodyne_hdl32.pcap");
    let r = replay("velodyne", json!({"capture": path, "replay": "fast", "columns": 900}));
    assert_eq!((r.entries, r.rejected), (3, 0));
    let SensorModel::Range { nu, nv, .. } = &r.info.model else {
        panic!()
    };
    assert_eq!((*nu, *nv), (32, 900));
    // Forced to the VLP-16 geometry, the same packets make 16-ring images.
    let r = replay("velodyne", json!({"capture": path, "replay": "fast", "model": "VLP16"}));
    let SensorModel::Range { nu, .. } = &r.info.model else {
        panic!()
    };
    assert_eq!((*nu, r.rejected), (16, 0));
    let mut b = ProtocolBridge::new();
    let e = b
        .add_from_registry("velodyne", &json!({"capture": path, "model": "VLP-99"}), None)
        .unwrap_err();
    assert!(e.to_string().contains("VLP-99"), "{e}");
    let e = b
        .add_from_registry("velodyne", &json!({"capture": path, "stamping": "h_synced"}), None)
        .unwrap_err();
    assert!(e.to_string().contains("stamping"), "{e}");
}

/// The DTrack frame of the shared sample in its one-record-per-line wire layout.
fn dtrack_wire() -> String {
    let text = String::from_utf8(common::data("dtrack/samples.txt")).unwrap();
    let start = text.find("#BEGIN-WIRE\n").unwrap() + "#BEGIN-WIRE\n".len();
    let end = text.find("#END-WIRE").unwrap();
    text[start..end].to_string()
}

#[test]
fn dtrack_live_poses_match_the_sample() {
    let mut live = Live::start("dtrack", json!({"body": 0}), "dtrack", 60);
    let wire = dtrack_wire();
    let later = wire
        .replace("fr 46565", "fr 46566")
        .replace("ts 9800.056909", "ts 9800.073576");
    live.send(wire.as_bytes());
    live.send(b"hello world");
    live.send(&[0xc3, 0x28, 0xa0]);
    live.send(later.as_bytes());
    let got = live.read(2);
    let r = live.finish(true);
    assert_eq!((r.entries, r.rejected), (2, 2));
    let (h, m) = decode(got[0].as_slice()).unwrap();
    let Message::Pose(p) = m else { panic!() };
    assert_eq!(p.quality, 1.0);
    let t = p.world_t_local.translation();
    for (k, mm) in [2588.621, -280.866, 886.056].iter().enumerate() {
        common::close("position", t[k], mm * 1e-3, 1e-9);
    }
    // DTrack's column-wise matrix: R = [b0 b3 b6; b1 b4 b7; b2 b5 b8].
    let b = [
        0.518842, -0.849428, 0.096310, 0.651151, 0.465681, 0.599286, -0.553900, -0.248222, 0.794720,
    ];
    let r = p.world_t_local.rotation().to_rotation_matrix();
    for i in 0..3 {
        for j in 0..3 {
            assert!((r[(i, j)] - b[j * 3 + i]).abs() < 1e-5, "R[{i}][{j}]");
        }
    }
    let (h2, _) = decode(got[1].as_slice()).unwrap();
    assert!(h2.meta.stamp > h.meta.stamp);
}

#[test]
fn sick_live_telegrams_span_datagrams_and_become_polar_images() {
    let mut live = Live::start(
        "sick_lms",
        json!({"values": 5, "angle_start_deg": -45.0, "resolution_deg": 1.0}),
        "sick",
        60,
    );
    let si = live.info();
    let SensorModel::Range { nu, nv, model } = &si.model else {
        panic!()
    };
    assert_eq!((*nu, *nv), (1, 5));
    assert_eq!(
        model,
        &RangeModel::Polar {
            angle0: (-45f64).to_radians(),
            step: 1f64.to_radians()
        }
    );
    let telegram = common::testdata("sick/measured_values_cm.bin");
    // A reply with 3 values does not fit the configured 5.
    let mut three = vec![3u8, 0];
    for v in [100u16, 200, 300] {
        three.extend_from_slice(&v.to_le_bytes());
    }
    three.push(0x10);
    let wrong = sick::encode(0x80, sick::CMD_MEASURED_VALUES, &three);
    live.send(&telegram[..7]);
    live.send(&telegram[7..]);
    live.send(b"garbage without a start byte");
    live.send(&wrong);
    let mut corrupt = telegram.clone();
    corrupt[8] ^= 0x40;
    live.send(&corrupt);
    live.send(&telegram);
    let got = live.read(2);
    live.assert_quiet(300);
    let r = live.finish(true);
    assert_eq!(r.entries, 2);
    assert!(r.rejected >= 3, "garbage, a wrong count and a bad CRC: {}", r.rejected);
    for g in &got {
        let (_, m) = decode(g.as_slice()).unwrap();
        let Message::RangeImage(v) = m else { panic!() };
        // 100 cm, 250 cm, then 0x1fff (error code), 0 (no echo), 8183 (error code).
        let d = v.data();
        assert_eq!((d[0], d[1]), (1.0, 2.5));
        assert!(d[2..].iter().all(|x| x.is_nan()), "{d:?}");
    }
}

#[test]
fn a_live_run_without_data_ends_at_its_duration() {
    let mut b = ProtocolBridge::new();
    b.add_from_registry("dtrack", &json!({"bind": "127.0.0.1:0"}), None)
        .unwrap();
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns: S / 2,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 1 },
    };
    let r = b.run(&cfg).unwrap().remove(0);
    assert_eq!((r.entries, r.rejected), (0, 0));
}

#[test]
fn bad_configurations_name_what_is_wrong() {
    let err = |driver: &str, p: Value| -> DriverError {
        drivers::create(
            driver,
            &DriverArgs {
                id: 1,
                params: &p,
                world: None,
                prefix: None,
            },
        )
        .err()
        .unwrap_or_else(|| panic!("{driver} {p} should fail"))
    };
    let e = err("ouster", json!({"bind": "127.0.0.1:0"}));
    assert!(e.to_string().contains("metadata"), "{e}");
    let e = err(
        "ouster",
        json!({"bind": "127.0.0.1:0", "metadata": "/nonexistent/m.json"}),
    );
    assert!(e.to_string().contains("/nonexistent/m.json"), "{e}");
    let e = err(
        "ouster",
        json!({"bind": "127.0.0.1:0", "metadata": data_path("natnet/expected_decodings.json")}),
    );
    assert!(matches!(e, DriverError::Config { .. }), "{e}");
    let e = err("natnet", Value::Null);
    assert!(e.to_string().contains("bind"), "{e}");
    let e = err("natnet", json!({"bind": "127.0.0.1:0", "capture": "x.pcap"}));
    assert!(e.to_string().contains("not both"), "{e}");
    let e = err("dtrack", json!({"bind": "127.0.0.1:0", "bodyy": 1}));
    assert!(e.to_string().contains("bodyy"), "{e}");
    let e = err("vlp16", json!({"bind": "127.0.0.1:0", "columns": 0}));
    assert!(matches!(e, DriverError::Config { .. }), "{e}");
    let e = err("sick_lms", json!({"bind": "no-such-host-name.invalid:1"}));
    assert!(matches!(e, DriverError::Io { .. }), "{e}");
    // A port in use is an I/O error naming the address.
    let taken = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let e = err("natnet", json!({ "bind": addr }));
    assert!(e.to_string().contains(&addr), "{e}");
    // A capture that is not there.
    let e = err("sick_lms", json!({"capture": testdata_path("sick/nope.bin")}));
    assert!(e.to_string().contains("nope.bin"), "{e}");
}

/// NatNet's usual set-up: the server multicasts every frame; one driver per rigid body, all
/// bound to the same port (the drivers set `SO_REUSEADDR` when joining a group).
#[test]
fn natnet_drivers_share_a_multicast_port_one_body_each() {
    let group = "239.255.42.99";
    let mut b = ProtocolBridge::new();
    b.add_from_registry(
        "natnet",
        &json!({"bind": "0.0.0.0:0", "multicast": group, "name": "body2", "rigid_body": 2}),
        None,
    )
    .unwrap();
    let port = b.local_addrs()[0].1.unwrap().port();
    b.add_from_registry(
        "natnet",
        &json!({"bind": format!("0.0.0.0:{port}"), "multicast": group, "name": "first"}),
        None,
    )
    .unwrap();
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns: 3 * S / 2,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 10 },
    };
    let run = std::thread::spawn(move || b.run(&cfg));
    std::thread::sleep(Duration::from_millis(200));
    let tx = UdpSocket::bind("0.0.0.0:0").unwrap();
    let sent = [
        natnet_packet("serverinfo_packet_v3.bin"),
        natnet_packet("mocapframe_packet_v3.bin"),
    ]
    .iter()
    .map(|p| {
        std::thread::sleep(Duration::from_millis(5));
        tx.send_to(p, (group, port))
    })
    .collect::<Result<Vec<_>, _>>();
    let reports = run.join().unwrap().unwrap();
    if let Err(e) = sent {
        // A host without a multicast route (no network at all) cannot run this check.
        eprintln!("multicast send failed ({e}): no multicast route, nothing checked");
        return;
    }
    assert_eq!(reports.len(), 2);
    for r in &reports {
        assert_eq!((r.entries, r.rejected), (1, 0), "{}", r.stream);
        check_expected_pose(&r.kept[0]);
    }
}

/// The real NatNet frame with its frame number and server times replaced (the timing block
/// ends the frame: timestamp f64, mid-exposure, data received and transmit u64, params i16 and
/// a 4-byte end marker). The decoder checks the offsets.
fn natnet_frame_at(template: &[u8], frame: u32, timestamp_s: f64, mid: u64, transmit: u64) -> Vec<u8> {
    let mut p = template.to_vec();
    let n = p.len();
    p[4..8].copy_from_slice(&frame.to_le_bytes());
    p[n - 38..n - 30].copy_from_slice(&timestamp_s.to_le_bytes());
    p[n - 30..n - 22].copy_from_slice(&mid.to_le_bytes());
    p[n - 22..n - 14].copy_from_slice(&(mid + (transmit - mid) / 2).to_le_bytes());
    p[n - 14..n - 6].copy_from_slice(&transmit.to_le_bytes());
    let natnet::Message::FrameOfData(f) = NatNetDecoder::default().decode(&p).unwrap() else {
        panic!()
    };
    assert_eq!(
        (f.frame, f.timing.camera_mid_exposure, f.timing.transmit),
        (frame, mid, transmit)
    );
    p
}

/// The stamping requirement for NatNet: 120 Hz frames from a server whose clock is
/// offset and 40 ppm fast, with 4 to 6 ms of processing between mid-exposure and transmit and a
/// jittery network (200 us floor, exponential tail, some 15 ms stalls), replayed from a capture:
/// after two seconds every stamp is within 30 us of the true mid-exposure, where arrival
/// stamping is off by milliseconds.
#[test]
fn natnet_stamps_recover_mid_exposure_through_network_jitter() {
    use rand::{Rng, SeedableRng};
    let hz: u64 = 3_312_787;
    let info = natnet_packet("serverinfo_packet_v3.bin");
    let template = natnet_packet("mocapframe_packet_v3.bin");
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let server_ticks = |t_ns: i64| ((t_ns as f64 * 1.000_040 + 5e12) * hz as f64 / 1e9) as u64;
    let mut packets: Vec<(f64, Vec<u8>, u16)> = vec![(0.0, info, 1511)];
    let mut truth = Vec::new();
    let mut naive_err = Vec::new();
    let t_first = 50_000_000i64;
    for k in 0..1200i64 {
        let mid_ns = t_first + k * 1_000_000_000 / 120;
        let processing = rng.random_range(4_000_000..6_000_000);
        let network = 200_000
            + (-(1.0 - rng.random::<f64>()).ln() * 1_000_000.0) as i64
            + if rng.random::<f64>() < 0.02 { 15_000_000 } else { 0 };
        let arrival = mid_ns + processing + network;
        let p = natnet_frame_at(
            &template,
            k as u32,
            mid_ns as f64 * 1e-9,
            server_ticks(mid_ns),
            server_ticks(mid_ns + processing),
        );
        packets.push((arrival as f64 * 1e-9, p, 1511));
        truth.push(Stamp(mid_ns));
        naive_err.push((arrival - 200_000 - 5_000_000 - mid_ns).abs());
    }
    // A pcap's records are in arrival order.
    packets.sort_by(|a, b| a.0.total_cmp(&b.0));
    let path = temp_file("natnet-jitter.pcap");
    let refs: Vec<(f64, &[u8], u16)> = packets.iter().map(|(t, p, port)| (*t, p.as_slice(), *port)).collect();
    write_pcap(&path, &refs);
    let mut b = ProtocolBridge::new();
    b.add_from_registry(
        "natnet",
        &json!({"capture": path.display().to_string(), "replay": "fast", "latency_ns": 200_000}),
        None,
    )
    .unwrap();
    let cfg = RunConfig {
        pace: Pace::Virtual,
        duration_ns: 3600 * S,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 2000 },
    };
    let r = b.run(&cfg).unwrap().remove(0);
    std::fs::remove_file(&path).ok();
    assert_eq!(r.entries, 1200);
    let mut worst = 0i64;
    let mut seen = 0;
    // Entries are published in arrival order: entry i is the frame of packets[i + 1] (the
    // server info arrives first), whose frame number indexes its true mid-exposure.
    for (buf, (_, packet, _)) in r.kept.iter().zip(&packets[1..]) {
        let (h, msg) = decode(buf.as_slice()).unwrap();
        assert!(matches!(msg, Message::Pose(_)));
        let natnet::Message::FrameOfData(f) = NatNetDecoder::default().decode(packet).unwrap() else {
            panic!("not a frame")
        };
        let t = truth[f.frame as usize];
        if t.0 > t_first + 2 * S {
            worst = worst.max((h.meta.stamp - t).abs());
            seen += 1;
        }
    }
    assert!(seen > 900, "{seen} frames checked");
    naive_err.sort_unstable();
    let naive_p99 = naive_err[naive_err.len() * 99 / 100];
    eprintln!("natnet stamps: worst error {worst} ns over {seen} frames; arrival stamping p99 {naive_p99} ns");
    assert!(
        worst < 30_000,
        "worst stamp error {worst} ns (arrival stamping p99 {naive_p99} ns)"
    );
    assert!(naive_p99 > 1_000_000, "the network jitter is real: {naive_p99} ns");
}

/// Ouster stamps by the sensor clock: 20 scans at 10 Hz made from the real OS-1 capture (each
/// round moves the column timestamps on by 100 ms and the frame id by one), from a sensor whose
/// clock is 3 s behind and 30 ppm slow, over a jittery link (100 us floor, exponential tail of
/// 0.5 ms mean, in order), replayed from a capture. Every scan's stamp after the first second is within
/// 50 us of the true instant of its middle column.
#[test]
fn ouster_stamps_follow_the_sensor_clock_through_network_jitter() {
    use rand::{Rng, SeedableRng};
    let stem = "OS-1-32-G_v2.1.1_1024x10";
    let meta = OusterMeta::from_json(&String::from_utf8(common::data(&format!("lidar/{stem}.json"))).unwrap()).unwrap();
    let (datagrams, _) = read_capture(&common::data(&format!("lidar/{stem}.pcap"))).unwrap();
    let lidar: Vec<Vec<u8>> = datagrams
        .into_iter()
        .filter(|d| d.dst_port() == Some(meta.udp_port_lidar))
        .map(|d| d.payload)
        .collect();
    let column = meta.packet_size() / meta.columns_per_packet;
    let col_ts = |p: &[u8], c: usize| u64::from_le_bytes(p[c * column..c * column + 8].try_into().unwrap());
    let ts0 = col_ts(&lidar[0], 0) as i64;
    // Global time of a device time: the device clock runs 30 ppm slow, 3 s behind.
    let global = |dev: i64| ((dev - ts0) as f64 / (1.0 - 30e-6)) as i64 + 3 * S;
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut packets: Vec<(f64, Vec<u8>, u16)> = Vec::new();
    let mut truth = Vec::new();
    let mut prev_arrival = 0i64;
    for k in 0..20u64 {
        let (mut lo, mut hi) = (u64::MAX, 0);
        for p in &lidar {
            let mut p = p.clone();
            for c in 0..meta.columns_per_packet {
                let o = c * column;
                let ts = col_ts(&p, c) + k * 100_000_000;
                p[o..o + 8].copy_from_slice(&ts.to_le_bytes());
                let fid = u16::from_le_bytes([p[o + 10], p[o + 11]]).wrapping_add(k as u16);
                p[o + 10..o + 12].copy_from_slice(&fid.to_le_bytes());
                (lo, hi) = (lo.min(ts), hi.max(ts));
            }
            let last = col_ts(&p, meta.columns_per_packet - 1) as i64;
            let delay = 100_000 + (-(1.0 - rng.random::<f64>()).ln() * 500_000.0) as i64;
            // A link is a queue: it delays packets but does not reorder them.
            let arrival = (global(last) + delay).max(prev_arrival + 1_000);
            prev_arrival = arrival;
            packets.push((arrival as f64 * 1e-9, p, meta.udp_port_lidar));
        }
        truth.push(Stamp(global((lo + (hi - lo) / 2) as i64)));
    }
    let path = temp_file("ouster-jitter.pcap");
    let refs: Vec<(f64, &[u8], u16)> = packets.iter().map(|(t, p, port)| (*t, p.as_slice(), *port)).collect();
    write_pcap(&path, &refs);
    let r = replay(
        "ouster",
        json!({
            "capture": path.display().to_string(),
            "metadata": data_path(&format!("lidar/{stem}.json")),
            "replay": "fast",
            "latency_ns": 100_000,
        }),
    );
    std::fs::remove_file(&path).ok();
    assert_eq!((r.entries, r.rejected), (20, 0));
    // The replay's global time 0 is the first datagram's arrival.
    let origin = Stamp((packets[0].0 * 1e9).round() as i64);
    let mut worst = 0;
    for (k, buf) in r.kept.iter().enumerate().skip(10) {
        let (h, _) = decode(buf.as_slice()).unwrap();
        let err = (h.meta.stamp - (truth[k] - origin.0)).abs();
        worst = worst.max(err);
    }
    eprintln!("ouster stamps: worst error {worst} ns over scans 10..20");
    assert!(worst < 50_000, "worst stamp error {worst} ns");
}

/// Bad input never stops a driver: for every device, a capture of real packets mixed with
/// random, truncated and bit-flipped ones replays to the end without a panic or an error, and
/// the real packets after the damage still decode.
#[test]
fn damaged_and_random_datagrams_never_stop_a_driver() {
    use rand::{Rng, SeedableRng};
    let (vlp, _) = read_capture(&common::data("lidar/VLI-16-one-packet.pcap")).unwrap();
    let (os1, _) = read_capture(&common::data("lidar/OS-1-32-G_v2.1.1_1024x10.pcap")).unwrap();
    let os1: Vec<Vec<u8>> = os1.into_iter().map(|d| d.payload).collect();
    let cases: Vec<(&str, Value, Vec<Vec<u8>>)> = vec![
        (
            "natnet",
            json!({}),
            vec![
                natnet_packet("serverinfo_packet_v3.bin"),
                natnet_packet("mocapframe_packet_v3.bin"),
            ],
        ),
        (
            "ouster",
            json!({"metadata": data_path("lidar/OS-1-32-G_v2.1.1_1024x10.json"), "partial_scans": true}),
            os1,
        ),
        ("vlp16", json!({"model": "VLP16"}), vec![vlp[0].payload.clone()]),
        ("dtrack", json!({}), vec![dtrack_wire().into_bytes()]),
        (
            "sick_lms",
            json!({"values": 5}),
            vec![common::testdata("sick/measured_values_cm.bin")],
        ),
    ];
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    for (driver, mut params, good) in cases {
        let mut packets: Vec<Vec<u8>> = Vec::new();
        for round in 0..200 {
            let g = &good[round % good.len()];
            let bad = match rng.random_range(0..4) {
                0 => (0..rng.random_range(0..2000)).map(|_| rng.random()).collect(),
                1 => g[..rng.random_range(0..g.len())].to_vec(),
                2 => {
                    let mut b = g.clone();
                    for _ in 0..rng.random_range(1..8) {
                        let i = rng.random_range(0..b.len());
                        b[i] ^= 1 << rng.random_range(0..8);
                    }
                    b
                }
                _ => (0..g.len()).map(|_| rng.random()).collect(),
            };
            packets.push(bad);
            packets.push(g.clone());
        }
        let path = temp_file(&format!("damaged-{driver}.pcap"));
        let port = if driver == "ouster" { 7502 } else { 5000 };
        let refs: Vec<(f64, &[u8], u16)> = packets
            .iter()
            .enumerate()
            .map(|(k, p)| (k as f64 * 1e-3, p.as_slice(), port))
            .collect();
        write_pcap(&path, &refs);
        params["capture"] = json!(path.display().to_string());
        params["replay"] = json!("fast");
        let r = replay(driver, params);
        std::fs::remove_file(&path).ok();
        assert!(r.rejected > 0, "{driver}: nothing rejected");
        // Every good frame, pose or scan after a bad datagram is still published (an Ouster scan
        // or a VLP-16 revolution gathers many of them).
        let least = match driver {
            "natnet" => 100,
            "dtrack" | "sick_lms" => 200,
            _ => 1,
        };
        assert!(r.entries >= least, "{driver}: {} entries", r.entries);
        eprintln!(
            "{driver}: {} entries, {} rejected of 400 datagrams",
            r.entries, r.rejected
        );
    }
}
