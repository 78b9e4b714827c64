//! The capture reader: classic pcap, the same packets rewritten as pcapng, truncated and
//! corrupted captures.

mod common;

use std::borrow::Cow;

use pcap_file::pcapng::blocks::enhanced_packet::EnhancedPacketBlock;
use pcap_file::pcapng::blocks::interface_description::InterfaceDescriptionBlock;
use pcap_file::pcapng::PcapNgWriter;
use pcap_file::DataLink;
use syncscan_sensors::decode::capture::{read_capture, CaptureError};

/// Rewrites the Ethernet frames of a classic pcap as a pcapng file.
fn to_pcapng(pcap: &[u8]) -> Vec<u8> {
    let mut reader = pcap_file::pcap::PcapReader::new(pcap).unwrap();
    let mut w = PcapNgWriter::new(Vec::new()).unwrap();
    w.write_pcapng_block(InterfaceDescriptionBlock {
        linktype: DataLink::ETHERNET,
        snaplen: 0,
        options: vec![],
    })
    .unwrap();
    while let Some(p) = reader.next_packet() {
        let p = p.unwrap();
        w.write_pcapng_block(EnhancedPacketBlock {
            interface_id: 0,
            timestamp: p.timestamp,
            original_len: p.orig_len,
            data: Cow::Owned(p.data.into_owned()),
            options: vec![],
        })
        .unwrap();
    }
    w.into_inner()
}

#[test]
fn pcap_and_pcapng_give_the_same_datagrams() {
    if !common::need(&["lidar/OS-0-32-U1_v2.2.0_1024x10.pcap"]) {
        return;
    }
    let pcap = common::data("lidar/OS-0-32-U1_v2.2.0_1024x10.pcap");
    let (a, stats) = read_capture(&pcap).unwrap();
    assert_eq!((a.len(), stats.frames, stats.not_udp), (74, 74, 0));
    assert_eq!(a.iter().filter(|d| d.dst_port() == Some(7502)).count(), 64);
    assert_eq!(a.iter().filter(|d| d.dst_port() == Some(7503)).count(), 10);
    assert!(a
        .iter()
        .filter(|d| d.dst_port() == Some(7502))
        .all(|d| d.payload.len() == 8448));
    let t0 = a[0].capture_time_ns.unwrap();
    assert_eq!(t0 / 1_000_000_000, 1635444808, "SOURCES.md: t0 = 1635444808.69");
    let (b, _) = read_capture(&to_pcapng(&pcap)).unwrap();
    assert_eq!(a, b);
}

#[test]
fn truncated_capture_keeps_the_packets_before_the_cut() {
    let pcap = common::data("lidar/OS-1-32-G_v2.1.1_1024x10.pcap");
    let (all, _) = read_capture(&pcap).unwrap();
    for cut in (0..pcap.len()).step_by(pcap.len() / 97) {
        let got = match read_capture(&pcap[..cut]) {
            Ok((d, _)) => d,
            Err(CaptureError::Damaged { datagrams, .. }) => datagrams,
            Err(CaptureError::UnknownFormat { .. }) => {
                assert!(cut < 4);
                continue;
            }
            Err(e) => panic!("{cut}: {e}"),
        };
        assert!(got.len() <= all.len());
        assert_eq!(got[..], all[..got.len()], "cut at {cut}");
    }
}

#[test]
fn corrupted_captures_never_panic() {
    for file in ["lidar/VLI-16-one-packet.pcap", "lidar/OS-1-32-G_v2.1.1_1024x10.pcap"] {
        let pcap = common::data(file);
        let ng = to_pcapng(&pcap);
        for bytes in [pcap, ng] {
            let step = (bytes.len() / 100).max(1);
            for i in (0..bytes.len().min(512)).chain((0..bytes.len()).step_by(step)) {
                let mut b = bytes.clone();
                b[i] ^= 0xff;
                let _ = read_capture(&b);
            }
        }
    }
    assert!(matches!(
        read_capture(b"hello"),
        Err(CaptureError::UnknownFormat { .. })
    ));
}
