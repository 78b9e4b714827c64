//! VLP-16 decoder on the shared Velodyne-format packet, plus damaged packets.

mod common;

use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::vlp16::{Packet, Scan, Vlp16Error, PACKET_SIZE};

fn packet() -> Vec<u8> {
    let (d, stats) = read_capture(&common::data("lidar/VLI-16-one-packet.pcap")).unwrap();
    assert_eq!((d.len(), stats.frames), (1, 1));
    assert_eq!(d[0].dst_port(), Some(2368));
    d.into_iter().next().unwrap().payload
}

#[test]
fn sample_packet_decodes_into_a_16_by_24_image() {
    let p = packet();
    assert_eq!(p.len(), 1212);
    let mut s = Scan::new();
    s.push(&p, None).unwrap();
    assert_eq!(
        (s.packets, s.firings(), s.points(), s.packets_with_trailer),
        (1, 24, 384, 1)
    );
    // Cross-check the image against the raw channel fields.
    let pk = Packet::parse(&p).unwrap();
    let mut nonzero = 0;
    for b in 0..12 {
        for ch in 0..32 {
            let (d, _) = pk.channel(b, ch);
            let cell = s.distances_m[(2 * b + ch / 16) * 16 + ch % 16];
            let img = s.range_image();
            assert_eq!(img.data()[(ch % 16) * 24 + 2 * b + ch / 16].to_bits(), cell.to_bits());
            if d == 0 {
                assert!(cell.is_nan());
            } else {
                nonzero += 1;
                assert!((f64::from(cell) - f64::from(d) * 0.002).abs() < 1e-6);
            }
        }
    }
    assert_eq!(s.valid(), nonzero);
    let az = pk.firing_azimuths_deg();
    for b in 0..12 {
        assert_eq!(az[2 * b], f64::from(pk.azimuth(b)) / 100.0);
    }
    let img = s.range_image();
    assert_eq!((img.nu(), img.nv()), (16, 24));
    s.range_model().validate(16, 24).unwrap();
}

#[test]
fn truncated_and_corrupted_packets_give_errors_and_the_next_packet_still_decodes() {
    let p = packet();
    let mut s = Scan::new();
    for len in 0..PACKET_SIZE {
        assert_eq!(s.push(&p[..len], None), Err(Vlp16Error::TooShort { got: len }));
    }
    let mut bad = p.clone();
    bad[500] = 0x00; // block 5 flag
    assert_eq!(
        s.push(&bad, None),
        Err(Vlp16Error::BadBlockFlag { block: 5, flag: 0x00ee })
    );
    let mut bad = p.clone();
    bad[102..104].copy_from_slice(&36000u16.to_le_bytes());
    assert_eq!(
        s.push(&bad, None),
        Err(Vlp16Error::BadAzimuth {
            block: 1,
            azimuth: 36000
        })
    );
    assert_eq!(s.packets, 0);
    for i in 0..p.len() {
        let mut b = p.clone();
        b[i] ^= 0xff;
        let _ = Scan::new().push(&b, None);
    }
    s.push(&p, None).unwrap();
    assert_eq!(s.packets, 1);
}
