//! Reading UDP datagrams out of packet captures (classic pcap and pcapng).
//!
//! The file format is parsed by the `pcap-file` crate, the link, IP and UDP layers by
//! `etherparse`. Frames that are not UDP (ARP, TCP, IP fragments, other link types) are not
//! errors: they are counted in [`CaptureStats`] so a caller can report them, and reading goes on.
//! A damaged record ends the reading of the file with a [`CaptureError`] that keeps everything
//! read before it, so a truncated capture still yields its good packets.

use std::net::{IpAddr, SocketAddr};

use pcap_file::pcap::PcapReader;
use pcap_file::pcapng::{Block, PcapNgReader};
use pcap_file::DataLink;
use thiserror::Error;

/// One UDP datagram from a capture or from a socket.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Datagram {
    /// When the capture recorded the frame (ns since the Unix epoch; pcap clock, not a
    /// global `Stamp`), or `None` for a raw payload file.
    pub capture_time_ns: Option<i64>,
    /// Source address, when known.
    pub src: Option<SocketAddr>,
    /// Destination address, when known.
    pub dst: Option<SocketAddr>,
    /// The UDP payload.
    pub payload: Vec<u8>,
}

impl Datagram {
    /// A datagram holding a raw payload with no capture metadata.
    pub fn raw(payload: Vec<u8>) -> Datagram {
        Datagram {
            capture_time_ns: None,
            src: None,
            dst: None,
            payload,
        }
    }

    /// The destination UDP port, when known.
    pub fn dst_port(&self) -> Option<u16> {
        self.dst.map(|a| a.port())
    }
}

/// What a capture held besides the UDP datagrams that were returned.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CaptureStats {
    /// Link-layer frames seen.
    pub frames: usize,
    /// Frames that were not UDP over IP (ARP, TCP, ICMP, ...).
    pub not_udp: usize,
    /// Frames that could not be sliced (malformed or truncated headers, IP fragments).
    pub malformed: usize,
    /// Frames of a link type this reader does not handle.
    pub unsupported_link: usize,
    /// Frames cut by the capture's snap length (their payload is incomplete and skipped).
    pub snapped: usize,
}

/// The capture file could not be read.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum CaptureError {
    /// The bytes start with neither a pcap nor a pcapng magic number.
    #[error("not a pcap or pcapng file (first bytes {magic:02x?})")]
    UnknownFormat {
        /// Up to four leading bytes.
        magic: Vec<u8>,
    },
    /// The file header or a record is damaged; `datagrams` holds what was read before it.
    #[error("damaged capture after {} datagrams: {source}", datagrams.len())]
    Damaged {
        /// The parser's error.
        #[source]
        source: pcap_file::PcapError,
        /// Datagrams read before the damage.
        datagrams: Vec<Datagram>,
        /// Statistics up to the damage.
        stats: CaptureStats,
    },
}

/// Reads every UDP datagram of a pcap or pcapng capture held in memory.
pub fn read_capture(bytes: &[u8]) -> Result<(Vec<Datagram>, CaptureStats), CaptureError> {
    let magic = bytes.get(..4).unwrap_or(bytes);
    match magic {
        [0xd4, 0xc3, 0xb2, 0xa1] | [0xa1, 0xb2, 0xc3, 0xd4] | [0x4d, 0x3c, 0xb2, 0xa1] | [0xa1, 0xb2, 0x3c, 0x4d] => {
            read_pcap(bytes)
        }
        [0x0a, 0x0d, 0x0d, 0x0a] => read_pcapng(bytes),
        _ => Err(CaptureError::UnknownFormat { magic: magic.to_vec() }),
    }
}

/// Whether `bytes` starts like a pcap or pcapng file.
pub fn is_capture(bytes: &[u8]) -> bool {
    matches!(
        bytes.get(..4),
        Some(
            [0xd4, 0xc3, 0xb2, 0xa1]
                | [0xa1, 0xb2, 0xc3, 0xd4]
                | [0x4d, 0x3c, 0xb2, 0xa1]
                | [0xa1, 0xb2, 0x3c, 0x4d]
                | [0x0a, 0x0d, 0x0d, 0x0a]
        )
    )
}

/// Runs `read` over fresh outputs; a parser error becomes [`CaptureError::Damaged`] with what was
/// read before it.
fn collect(
    read: impl FnOnce(&mut Vec<Datagram>, &mut CaptureStats) -> Result<(), pcap_file::PcapError>,
) -> Result<(Vec<Datagram>, CaptureStats), CaptureError> {
    let mut out = Vec::new();
    let mut stats = CaptureStats::default();
    match read(&mut out, &mut stats) {
        Ok(()) => Ok((out, stats)),
        Err(source) => Err(CaptureError::Damaged {
            source,
            datagrams: out,
            stats,
        }),
    }
}

fn read_pcap(bytes: &[u8]) -> Result<(Vec<Datagram>, CaptureStats), CaptureError> {
    collect(|out, stats| {
        let mut reader = PcapReader::new(bytes)?;
        let link = reader.header().datalink;
        while let Some(packet) = reader.next_packet() {
            let p = packet?;
            stats.frames += 1;
            if (p.data.len() as u64) < u64::from(p.orig_len) {
                stats.snapped += 1;
                continue;
            }
            push_frame(link, duration_ns(p.timestamp), &p.data, out, stats);
        }
        Ok(())
    })
}

fn read_pcapng(bytes: &[u8]) -> Result<(Vec<Datagram>, CaptureStats), CaptureError> {
    collect(|out, stats| {
        let mut reader = PcapNgReader::new(bytes)?;
        while let Some(block) = reader.next_block() {
            let (iface, ts, orig_len, data): (u32, Option<i64>, u32, Vec<u8>) = match block? {
                Block::EnhancedPacket(p) => (
                    p.interface_id,
                    Some(duration_ns(p.timestamp)),
                    p.original_len,
                    p.data.into_owned(),
                ),
                Block::SimplePacket(p) => (0, None, p.original_len, p.data.into_owned()),
                _ => continue,
            };
            stats.frames += 1;
            if (data.len() as u64) < u64::from(orig_len) {
                stats.snapped += 1;
                continue;
            }
            let Some(link) = reader.interfaces().get(iface as usize).map(|i| i.linktype) else {
                stats.unsupported_link += 1;
                continue;
            };
            match ts {
                Some(ts) => push_frame(link, ts, &data, out, stats),
                None => {
                    let before = out.len();
                    push_frame(link, 0, &data, out, stats);
                    if let Some(d) = out.get_mut(before) {
                        d.capture_time_ns = None;
                    }
                }
            }
        }
        Ok(())
    })
}

fn duration_ns(d: std::time::Duration) -> i64 {
    i64::try_from(d.as_nanos()).unwrap_or(i64::MAX)
}

fn push_frame(link: DataLink, ts: i64, frame: &[u8], out: &mut Vec<Datagram>, stats: &mut CaptureStats) {
    use etherparse::{NetSlice, SlicedPacket, TransportSlice};
    let sliced = match link {
        DataLink::ETHERNET => SlicedPacket::from_ethernet(frame),
        DataLink::RAW | DataLink::IPV4 | DataLink::IPV6 => SlicedPacket::from_ip(frame),
        DataLink::LINUX_SLL => SlicedPacket::from_linux_sll(frame),
        DataLink::NULL | DataLink::LOOP if frame.len() >= 4 => SlicedPacket::from_ip(&frame[4..]),
        _ => {
            stats.unsupported_link += 1;
            return;
        }
    };
    let Ok(sliced) = sliced else {
        stats.malformed += 1;
        return;
    };
    let (src_ip, dst_ip, fragmented): (IpAddr, IpAddr, bool) = match &sliced.net {
        Some(NetSlice::Ipv4(ip)) => (
            ip.header().source_addr().into(),
            ip.header().destination_addr().into(),
            ip.header().is_fragmenting_payload(),
        ),
        Some(NetSlice::Ipv6(ip)) => (
            ip.header().source_addr().into(),
            ip.header().destination_addr().into(),
            ip.is_payload_fragmented(),
        ),
        _ => {
            stats.not_udp += 1;
            return;
        }
    };
    if fragmented {
        stats.malformed += 1;
        return;
    }
    match &sliced.transport {
        Some(TransportSlice::Udp(udp)) => out.push(Datagram {
            capture_time_ns: Some(ts),
            src: Some(SocketAddr::new(src_ip, udp.source_port())),
            dst: Some(SocketAddr::new(dst_ip, udp.destination_port())),
            payload: udp.payload().to_vec(),
        }),
        _ => stats.not_udp += 1,
    }
}
