//! Live UDP drivers on 127.0.0.1: the captures' packets are sent to a bound [`UdpSource`] and
//! must decode exactly as they do from the capture, with a bad datagram in between.

mod common;

use std::net::UdpSocket;
use std::time::Duration;

use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::natnet::{Message, NatNetDecoder};
use syncscan_sensors::decode::ouster::{OusterMeta, ScanBatcher};
use syncscan_sensors::decode::udp::{DriveError, UdpSource};
use syncscan_sensors::decode::DatagramDecoder;

fn source() -> (UdpSource, UdpSocket) {
    let src = UdpSource::bind("127.0.0.1:0").unwrap();
    // A watchdog against a lost datagram hanging the test, not a timing assertion.
    src.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    tx.connect(src.local_addr().unwrap()).unwrap();
    (src, tx)
}

#[test]
fn ouster_packets_over_udp_decode_like_the_capture() {
    if !common::need(&["lidar/OS-0-32-U1_v2.2.0_1024x10.pcap"]) {
        return;
    }
    let stem = "lidar/OS-0-32-U1_v2.2.0_1024x10";
    let meta = OusterMeta::from_json(&String::from_utf8(common::data(&format!("{stem}.json"))).unwrap()).unwrap();
    let (datagrams, _) = read_capture(&common::data(&format!("{stem}.pcap"))).unwrap();

    let mut from_capture = Vec::new();
    let mut b = ScanBatcher::new(meta.clone());
    for d in &datagrams {
        b.decode(d, &mut from_capture).unwrap();
    }
    DatagramDecoder::finish(&mut b, &mut from_capture);

    let (mut src, tx) = source();
    let mut live = ScanBatcher::new(meta.clone());
    let mut scans = Vec::new();
    let mut rejected = 0;
    for (k, d) in datagrams
        .iter()
        .filter(|d| d.dst_port() == Some(meta.udp_port_lidar))
        .enumerate()
    {
        if k == 10 {
            tx.send(&d.payload[..100]).unwrap();
            match src.drive(&mut live, &mut scans) {
                Err(DriveError::Decode { .. }) => rejected += 1,
                other => panic!("truncated packet: {other:?}"),
            }
        }
        tx.send(&d.payload).unwrap();
        src.drive(&mut live, &mut scans).unwrap();
    }
    DatagramDecoder::finish(&mut live, &mut scans);
    assert_eq!(rejected, 1);
    assert_eq!(scans.len(), 1);
    assert!(scans[0].complete());
    assert_eq!(scans[0].range, from_capture[0].range);
    assert_eq!(scans[0].range2, from_capture[0].range2);
    assert_eq!(scans[0].timestamp, from_capture[0].timestamp);
}

#[test]
fn natnet_packets_over_udp() {
    let (mut src, tx) = source();
    let mut dec = NatNetDecoder::default();
    let mut out = Vec::new();
    for f in ["serverinfo_packet_v3.bin", "mocapframe_packet_v3.bin"] {
        tx.send(&common::data(&format!("natnet/{f}"))).unwrap();
        src.drive(&mut dec, &mut out).unwrap();
    }
    tx.send(&[7, 0, 100, 0, 1]).unwrap();
    assert!(matches!(src.drive(&mut dec, &mut out), Err(DriveError::Decode { .. })));
    tx.send(&common::data("natnet/mocapframe_packet_v3.bin")).unwrap();
    src.drive(&mut dec, &mut out).unwrap();
    assert_eq!(out.len(), 3);
    assert!(matches!(&out[1], Message::FrameOfData(f) if f.frame == 162734));
    assert_eq!(out[1], out[2]);
    assert!(out.iter().all(|m| !matches!(m, Message::Other { .. })));
}
