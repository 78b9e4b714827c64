//! Ouster decoder against ouster-sdk's `_digest.json` of each capture: the md5 of every field
//! of every packet and of the assembled scan, plus truncated and corrupted packets.

mod common;

use md5::{Digest, Md5};
use serde_json::Value;
use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::ouster::{OusterError, OusterMeta, Packet, Scan, ScanBatcher};

struct Capture {
    meta: OusterMeta,
    packets: Vec<Vec<u8>>,
    digest: Value,
}

fn load(stem: &str) -> Capture {
    let meta = OusterMeta::from_json(&String::from_utf8(common::data(&format!("lidar/{stem}.json"))).unwrap()).unwrap();
    let (datagrams, _) = read_capture(&common::data(&format!("lidar/{stem}.pcap"))).unwrap();
    let packets = datagrams
        .into_iter()
        .filter(|d| d.dst_port() == Some(meta.udp_port_lidar))
        .map(|d| d.payload)
        .collect();
    let digest = serde_json::from_slice(&common::data(&format!("lidar/{stem}_digest.json"))).unwrap();
    Capture { meta, packets, digest }
}

fn md5_of<T: Copy>(values: impl IntoIterator<Item = T>, to_bytes: impl Fn(T) -> Vec<u8>) -> String {
    let mut h = Md5::new();
    for v in values {
        h.update(to_bytes(v));
    }
    format!("{:x}", h.finalize())
}

fn u8s(v: &[u8]) -> String {
    md5_of(v.iter().copied(), |x| vec![x])
}
fn u16s(v: &[u16]) -> String {
    md5_of(v.iter().copied(), |x| x.to_le_bytes().to_vec())
}
fn u32s(v: &[u32]) -> String {
    md5_of(v.iter().copied(), |x| x.to_le_bytes().to_vec())
}
fn u64s(v: impl IntoIterator<Item = u64>) -> String {
    md5_of(v, |x| x.to_le_bytes().to_vec())
}

/// The hashes ouster-sdk's `FieldDigest.from_scan` computes, by field name.
fn scan_hashes(s: &Scan) -> Vec<(&'static str, String)> {
    let mut h = vec![
        ("FRAME_ID", s.frame_id.to_string()),
        ("TIMESTAMP", u64s(s.timestamp.iter().copied())),
        ("STATUS", u64s(s.status.iter().map(|&x| u64::from(x)))),
        ("MEASUREMENT_ID", u16s(&s.measurement_id)),
        ("ENCODER_COUNT", u64s(s.encoder_count.iter().map(|&x| u64::from(x)))),
        ("RANGE", u32s(&s.range)),
        ("SIGNAL", u16s(&s.signal)),
        ("REFLECTIVITY", u8s(&s.reflectivity)),
        ("NEAR_IR", u16s(&s.near_ir)),
    ];
    if let Some(r) = &s.range2 {
        h.push(("RANGE2", u32s(r)));
    }
    if let Some(r) = &s.signal2 {
        h.push(("SIGNAL2", u16s(r)));
    }
    if let Some(r) = &s.reflectivity2 {
        h.push(("REFLECTIVITY2", u8s(r)));
    }
    h
}

/// The hashes of `FieldDigest.from_packets`: each field as an `(h, columns)` array per packet.
fn packet_hashes(meta: &OusterMeta, packets: &[Vec<u8>]) -> Vec<(&'static str, String)> {
    let parsed: Vec<Packet<'_>> = packets.iter().map(|p| Packet::parse(p, meta).unwrap()).collect();
    let cols = || parsed.iter().flat_map(|p| (0..p.columns()).map(|c| p.column(c)));
    let px = || {
        parsed
            .iter()
            .flat_map(|p| (0..meta.pixels_per_column).flat_map(move |u| (0..p.columns()).map(move |c| (p, c, u))))
    };
    let raw = |k: usize| md5_of(px(), |(p, c, u)| p.pixel_bytes(c, u)[4 * k..4 * k + 4].to_vec());
    let mut h = vec![
        ("TIMESTAMP", u64s(cols().map(|c| c.timestamp))),
        (
            "ENCODER_COUNT",
            md5_of(cols(), |c| c.encoder_count.to_le_bytes().to_vec()),
        ),
        (
            "MEASUREMENT_ID",
            md5_of(cols(), |c| c.measurement_id.to_le_bytes().to_vec()),
        ),
        ("STATUS", md5_of(cols(), |c| c.status.to_le_bytes().to_vec())),
        (
            "RANGE",
            md5_of(px(), |(p, c, u)| p.pixel(c, u).range.to_le_bytes().to_vec()),
        ),
        (
            "SIGNAL",
            md5_of(px(), |(p, c, u)| p.pixel(c, u).signal.to_le_bytes().to_vec()),
        ),
        (
            "REFLECTIVITY",
            md5_of(px(), |(p, c, u)| vec![p.pixel(c, u).reflectivity]),
        ),
        (
            "NEAR_IR",
            md5_of(px(), |(p, c, u)| p.pixel(c, u).near_ir.to_le_bytes().to_vec()),
        ),
        ("FLAGS", md5_of(px(), |(p, c, u)| vec![p.pixel(c, u).flags])),
    ];
    if meta.profile == syncscan_sensors::decode::ouster::Profile::Legacy {
        // Legacy packets carry a per-column frame id.
        h.push(("FRAME_ID", md5_of(cols(), |c| c.frame_id.to_le_bytes().to_vec())));
    } else {
        h.push((
            "RANGE2",
            md5_of(px(), |(p, c, u)| p.pixel(c, u).range2.to_le_bytes().to_vec()),
        ));
        h.push((
            "SIGNAL2",
            md5_of(px(), |(p, c, u)| p.pixel(c, u).signal2.to_le_bytes().to_vec()),
        ));
        h.push((
            "REFLECTIVITY2",
            md5_of(px(), |(p, c, u)| vec![p.pixel(c, u).reflectivity2]),
        ));
        h.push(("FLAGS2", md5_of(px(), |(p, c, u)| vec![p.pixel(c, u).flags2])));
        for (k, name) in ["RAW32_WORD1", "RAW32_WORD2", "RAW32_WORD3", "RAW32_WORD4"]
            .iter()
            .enumerate()
        {
            h.push((name, raw(k)));
        }
        // ouster-sdk of that version reports a zero per-column FRAME_ID for these profiles
        // (the frame id lives in the packet header): 1024 zero u16s.
        h.push(("FRAME_ID", md5_of(cols(), |_| vec![0u8, 0])));
    }
    h
}

fn decode_scans(c: &Capture) -> Vec<Scan> {
    let mut b = ScanBatcher::new(c.meta.clone());
    let mut scans: Vec<Scan> = c.packets.iter().filter_map(|p| b.push(p, None).unwrap()).collect();
    scans.extend(b.finish());
    scans
}

/// Compares every hash of the digest with ours; returns the number of fields compared.
fn check(stem: &str) -> usize {
    let c = load(stem);
    assert_eq!(c.packets.len(), 64, "{stem}: lidar packets");
    let scans = decode_scans(&c);
    let exp_scans = c.digest["scans"].as_array().unwrap();
    assert_eq!(scans.len(), exp_scans.len(), "{stem}: scans");
    let mut n = 0;
    for (s, e) in scans.iter().zip(exp_scans) {
        assert!(s.complete(), "{stem}: scan incomplete");
        let ours = scan_hashes(s);
        let e = e.as_object().unwrap();
        for (k, v) in e {
            let got = ours
                .iter()
                .find(|(name, _)| name == k)
                .unwrap_or_else(|| panic!("{stem}: no {k}"));
            assert_eq!(Some(got.1.as_str()), v.as_str(), "{stem}: scan field {k}");
            n += 1;
        }
    }
    let ours = packet_hashes(&c.meta, &c.packets);
    for (k, v) in c.digest["packet_hash"].as_object().unwrap() {
        let got = ours
            .iter()
            .find(|(name, _)| name == k)
            .unwrap_or_else(|| panic!("{stem}: no packet {k}"));
        assert_eq!(Some(got.1.as_str()), v.as_str(), "{stem}: packet field {k}");
        n += 1;
    }
    n
}

#[test]
fn legacy_capture_matches_the_sdk_digest() {
    let n = check("OS-1-32-G_v2.1.1_1024x10");
    eprintln!("OS-1-32-G: {n} digest fields match");
    assert_eq!(n, 9 + 10);
}

#[test]
fn dual_return_capture_matches_the_sdk_digest() {
    if !common::need(&["lidar/OS-0-32-U1_v2.2.0_1024x10.pcap"]) {
        return;
    }
    let n = check("OS-0-32-U1_v2.2.0_1024x10");
    eprintln!("OS-0-32-U1: {n} digest fields match");
    assert_eq!(n, 12 + 18);
}

#[test]
fn legacy_scan_statistics() {
    let c = load("OS-1-32-G_v2.1.1_1024x10");
    let s = &decode_scans(&c)[0];
    assert_eq!((s.frame_id, s.beams, s.columns, s.packets), (638, 32, 1024, 64));
    // SOURCES.md: 83 % of pixels have a non-zero range, the maximum is 204 m.
    let frac = s.valid() as f64 / (32.0 * 1024.0);
    assert!((0.82..0.84).contains(&frac), "{frac}");
    let max = *s.range.iter().max().unwrap();
    assert!((204_000..205_000).contains(&max), "{max}");
    let img = s.range_image();
    assert_eq!(img.view().valid_count(), s.valid());
}

#[test]
fn ray_table_reproduces_ranges_and_beam_origin_offset() {
    let c = load("OS-1-32-G_v2.1.1_1024x10");
    let t = c.meta.ray_table();
    assert_eq!(t.dirs.len(), 32 * 1024);
    let m = &c.meta;
    for (i, (o, d)) in t.origins.iter().zip(&t.dirs).enumerate() {
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "cell {i}: |dir| = {norm}");
        // The origin lies on the circle of radius lidar_origin_to_beam_origin around the lidar
        // axis, minus the beam offset along the ray, shifted by the lidar-to-sensor z.
        let oz = o[2] as f64 * 1e3 - m.lidar_to_sensor_transform[11];
        let beam = i / 1024;
        let expect_z = -m.beam_altitude_angles[beam].to_radians().sin() * m.lidar_origin_to_beam_origin_mm;
        assert!((oz - expect_z).abs() < 1e-3, "cell {i}: origin z {oz} vs {expect_z}");
    }
    // Column 0 looks along -x of the sensor frame (encoder at 2*pi; the transform flips x, y).
    let d = t.dirs[15 * 1024];
    assert!(d[0] < -0.99, "{d:?}");
}

#[test]
fn truncated_and_corrupted_packets_give_errors_and_the_next_packet_still_decodes() {
    for stem in ["OS-1-32-G_v2.1.1_1024x10", "OS-0-32-U1_v2.2.0_1024x10"] {
        if !common::need(&[&format!("lidar/{stem}.pcap")]) {
            continue;
        }
        let c = load(stem);
        let good = decode_scans(&c);
        let mut b = ScanBatcher::new(c.meta.clone());
        let mut scans = Vec::new();
        for (k, p) in c.packets.iter().enumerate() {
            // A truncated copy of every packet (several lengths) is rejected with its size ...
            for len in [0, 1, 31, p.len() / 2, p.len() - 1] {
                let err = b.push(&p[..len], None).unwrap_err();
                assert_eq!(
                    err,
                    OusterError::WrongSize {
                        expected: p.len(),
                        got: len,
                        profile: c.meta.profile
                    }
                );
            }
            // ... a corrupted copy (flipped bytes in headers and pixels) never panics ...
            let mut bad = p.clone();
            for i in (0..bad.len()).step_by(97 + k) {
                bad[i] ^= 0xff;
            }
            let mut scratch = ScanBatcher::new(c.meta.clone());
            let _ = scratch.push(&bad, None);
            let _ = scratch.finish();
            // ... and the good packet after them still decodes into the same scan.
            scans.extend(b.push(p, None).unwrap());
        }
        scans.extend(b.finish());
        assert_eq!(scans, good, "{stem}");
    }
}

#[test]
fn corrupted_measurement_ids_are_dropped_and_counted() {
    let c = load("OS-1-32-G_v2.1.1_1024x10");
    let mut bad = c.packets[0].clone();
    bad[8..10].copy_from_slice(&5000u16.to_le_bytes()); // column 0: measurement id 5000
    bad[16 + 32 * 12..16 + 32 * 12 + 4].copy_from_slice(&0u32.to_le_bytes()); // column 0 invalid
    let col1 = 16 + 32 * 12 + 4;
    bad[col1 + 8..col1 + 10].copy_from_slice(&5000u16.to_le_bytes()); // column 1 out of range
    let mut b = ScanBatcher::new(c.meta.clone());
    assert!(b.push(&bad, None).unwrap().is_none());
    let s = b.finish().unwrap();
    assert_eq!(
        (s.invalid_columns, s.out_of_range_columns, s.columns_received),
        (1, 1, 14)
    );
}
