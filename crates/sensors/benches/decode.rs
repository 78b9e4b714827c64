//! Decoding throughput on the shared captures: one Ouster scan (64 packets, both profiles),
//! one NatNet frame of data, one VLP-16 packet, one DTrack frame, one SICK telegram.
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
use syncscan_sensors::decode::{dtrack, sick, vlp16};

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

fn vlp16_packet(c: &mut Criterion) {
    let (d, _) = read_capture(&data("lidar/VLI-16-one-packet.pcap")).unwrap();
    let p = d[0].payload.clone();
    c.bench_function("vlp16 packet", |b| {
        b.iter(|| {
            let mut s = vlp16::Scan::new();
            s.push(black_box(&p), None).unwrap();
            black_box(s)
        })
    });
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

criterion_group!(benches, ouster, natnet, vlp16_packet, text_and_serial);
criterion_main!(benches);
