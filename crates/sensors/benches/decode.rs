//! Decoding throughput on the shared captures: one Ouster scan (64 packets, both profiles),
//! one NatNet frame of data, one VLP-16 packet, one DTrack frame, one SICK LMS2xx telegram, one
//! SICK CoLa-B and CoLa-A scan telegram.
//!
//! Sensor data rates for comparison: an Ouster 1024x10 produces a scan every 100 ms,
//! Motive a NatNet frame every 8.3 ms (120 Hz in this capture), a VLP-16 a packet every
//! 1.33 ms (754 packets/s), DTrack a frame every 3.3-16.7 ms (60-300 Hz), an LMS2xx a scan
//! every 13.3 ms (75 Hz).

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion};
use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::natnet::{decode_packet, Version};
use syncscan_sensors::decode::ouster::{OusterMeta, ScanBatcher};
use syncscan_sensors::decode::velodyne::{DecoderConfig, VelodyneDecoder};
use syncscan_sensors::decode::{dtrack, sick};

/// A capture from the repository's `tests/data`, else `$SYNCSCAN_TEST_DATA` (see
/// `syncscan-testdata`); the benchmark needs every one.
fn data(rel: &str) -> Vec<u8> {
    let p: PathBuf = syncscan_testdata::locate(rel).unwrap_or_else(|e| panic!("{e} (set SYNCSCAN_TEST_DATA)"));
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn ouster(c: &mut Criterion) {
    for stem in ["OS-1-32-G_v2.1.1_1024x10", "OS-0-32-U1_v2.2.0_1024x10"] {
        let meta = OusterMeta::from_json(&String::from_utf8(data(&format!("lidar/{stem}.json"))).unwrap()).unwrap();
        let (d, _) = read_capture(&data(&format!("lidar/{stem}.pcap"))).unwrap();
        let packets: Vec<Vec<u8>> = d
            .into_iter()
            .filter(|d| d.dst_port() == Some(meta.udp_port_lidar))
            .map(|d| d.payload)
            .collect();
        c.bench_function(&format!("ouster scan 32x1024 {stem}"), |b| {
            b.iter(|| {
                let mut batcher = ScanBatcher::new(meta.clone());
                for p in &packets {
                    black_box(batcher.push(p, None).unwrap());
                }
                black_box(batcher.finish().unwrap().range_image())
            })
        });
    }
}

fn natnet(c: &mut Criterion) {
    let frame = data("natnet/mocapframe_packet_v3.bin");
    c.bench_function("natnet frame of data", |b| {
        b.iter(|| black_box(decode_packet(black_box(&frame), Version::V3).unwrap()))
    });
}

/// Per-packet decode cost of the Velodyne decoder (summary with every point's xyz): the
/// real VLP-16 and HDL-32E captures of the repository's test data, whole.
fn velodyne(c: &mut Criterion) {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/velodyne");
    for name in ["mrpt_sample_velodyne_vlp16_gps.pcap", "mrpt_sample_velodyne_hdl32.pcap"] {
        let Ok(bytes) = std::fs::read(dir.join(name)) else {
            eprintln!("skipped: {name} not found");
            continue;
        };
        let (d, _) = read_capture(&bytes).unwrap();
        let mut g = c.benchmark_group("velodyne");
        g.throughput(criterion::Throughput::Elements(d.len() as u64));
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut dec = VelodyneDecoder::new(DecoderConfig::default());
                let mut out = Vec::new();
                for p in &d {
                    let _ = dec.push(black_box(&p.payload), p.capture_time_ns, &mut out);
                }
                dec.finish(&mut out);
                black_box(out)
            })
        });
        g.finish();
    }
}

fn text_and_serial(c: &mut Criterion) {
    let text = String::from_utf8(data("dtrack/samples.txt")).unwrap();
    let a = text.find("#BEGIN-WIRE").unwrap() + "#BEGIN-WIRE".len();
    let wire = text[a..text.find("#END-WIRE").unwrap()].to_string();
    c.bench_function("dtrack frame", |b| {
        b.iter(|| black_box(dtrack::decode_frame(black_box(wire.as_bytes())).unwrap()))
    });
    // A 361-value measured-values reply (LMS 0.5 degree mode).
    let mut payload = (361u16).to_le_bytes().to_vec();
    for i in 0..361u16 {
        payload.extend_from_slice(&(1000 + i).to_le_bytes());
    }
    payload.push(0x10);
    let t = sick::encode(0x80, 0xB0, &payload);
    c.bench_function("sick lms telegram 361 values", |b| {
        b.iter(|| black_box(sick::Telegram::parse(black_box(&t)).unwrap().measured_values().unwrap()))
    });
}

/// One `sSN LMDscandata` telegram of the real LMS111 session (541 values, in the repository:
/// `tests/data/sick/`) through the framer and the scan decoder, as CoLa-B and re-encoded as
/// CoLa-A; the decoder's scan is reused, as the driver's is. An LMS511 at 100 Hz sends a
/// telegram every 10 ms.
fn sick_cola(c: &mut Criterion) {
    use syncscan_sensors::decode::sick_cola::{decode_stream, encode_scan, ColaDecoder, Encoding, Event};
    let bytes = std::fs::read(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../tests/data/sick/20210302_lms111.pcapng.json.device_to_host.cola_b.bin"),
    )
    .expect("tests/data/sick");
    let scan = decode_stream(&bytes).scans.remove(0);
    for encoding in [Encoding::ColaB, Encoding::ColaA] {
        let t = encode_scan(&scan, encoding, "sSN");
        let mut d = ColaDecoder::new();
        c.bench_function(&format!("sick cola telegram 541 values {encoding}"), |b| {
            b.iter(|| {
                d.push(black_box(&t));
                match d.next_event() {
                    Some(Ok(Event::Scan { scan, .. })) => black_box(scan.channels[0].values.len()),
                    _ => panic!("the telegram decodes"),
                }
            })
        });
    }
}

// `sick_cola` first: its telegram is in the repository, the others need `../shared/data`.
criterion_group!(benches, sick_cola, ouster, natnet, velodyne, text_and_serial);
criterion_main!(benches);
