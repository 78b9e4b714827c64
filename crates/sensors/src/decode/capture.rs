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

/// One direction of a TCP connection, reassembled from a capture: the payload bytes in
/// sequence order, with the capture time of each segment.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TcpStream {
    /// The sender.
    pub src: Option<SocketAddr>,
    /// The receiver.
    pub dst: Option<SocketAddr>,
    /// The payload, in sequence order (retransmitted bytes once).
    pub data: Vec<u8>,
    /// `(offset into data, capture time ns)` of each segment that added bytes, in data order.
    pub segments: Vec<(usize, i64)>,
    /// Holes in the sequence space (bytes the capture missed), each skipped.
    pub gaps: usize,
    /// Bytes the holes held.
    pub missing_bytes: u64,
}

impl TcpStream {
    /// The capture time of the segment holding byte `offset` (the last segment starting at or
    /// before it), `None` without segments.
    pub fn time_at(&self, offset: usize) -> Option<i64> {
        let i = self.segments.partition_point(|&(o, _)| o <= offset);
        self.segments.get(i.checked_sub(1)?).map(|&(_, t)| t)
    }
}

/// A TCP segment of a capture, before reassembly.
struct Segment {
    seq: u32,
    syn: bool,
    time_ns: i64,
    payload: Vec<u8>,
}

/// Reads every TCP connection direction of a pcap or pcapng capture (the frames that are not
/// TCP are counted in `not_udp`, as in [`read_capture`]), each reassembled in sequence order:
/// out-of-order segments are put in place, retransmissions kept once, holes skipped and
/// counted. Streams come in the order of their first segment. A damaged record ends the
/// reading; the streams up to it are still returned.
pub fn read_tcp_streams(bytes: &[u8]) -> Result<(Vec<TcpStream>, CaptureStats), CaptureError> {
    use std::collections::HashMap;
    let mut flows: Vec<((SocketAddr, SocketAddr), Vec<Segment>)> = Vec::new();
    let mut index: HashMap<(SocketAddr, SocketAddr), usize> = HashMap::new();
    let mut stats = CaptureStats::default();
    let mut visit = |link: DataLink, ts: i64, frame: &[u8], stats: &mut CaptureStats| {
        if let Some((key, seg)) = tcp_segment(link, ts, frame, stats) {
            let i = *index.entry(key).or_insert_with(|| {
                flows.push((key, Vec::new()));
                flows.len() - 1
            });
            flows[i].1.push(seg);
        }
    };
    let result = walk_frames(bytes, &mut stats, &mut visit);
    let streams = flows.into_iter().map(|(k, s)| reassemble(k, s)).collect();
    match result {
        Ok(()) => Ok((streams, stats)),
        Err(CaptureError::Damaged { source, .. }) => {
            tracing::debug!("capture damaged while reading TCP streams: {source}");
            Ok((streams, stats))
        }
        Err(e) => Err(e),
    }
}

/// What [`walk_frames`] calls per frame: link type, capture time (ns), frame, statistics.
type FrameVisitor<'a> = dyn FnMut(DataLink, i64, &[u8], &mut CaptureStats) + 'a;

/// Calls `visit` with every complete frame of a pcap or pcapng capture.
fn walk_frames(bytes: &[u8], stats: &mut CaptureStats, visit: &mut FrameVisitor<'_>) -> Result<(), CaptureError> {
    let damaged = |source, stats: &CaptureStats| CaptureError::Damaged {
        source,
        datagrams: Vec::new(),
        stats: stats.clone(),
    };
    let magic = bytes.get(..4).unwrap_or(bytes);
    if !is_capture(bytes) {
        return Err(CaptureError::UnknownFormat { magic: magic.to_vec() });
    }
    if magic == [0x0a, 0x0d, 0x0d, 0x0a] {
        let mut reader = PcapNgReader::new(bytes).map_err(|e| damaged(e, stats))?;
        while let Some(block) = reader.next_block() {
            let (iface, ts, orig_len, data) = match block.map_err(|e| damaged(e, stats))? {
                Block::EnhancedPacket(p) => (
                    p.interface_id,
                    duration_ns(p.timestamp),
                    p.original_len,
                    p.data.into_owned(),
                ),
                Block::SimplePacket(p) => (0, 0, p.original_len, p.data.into_owned()),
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
            visit(link, ts, &data, stats);
        }
    } else {
        let mut reader = PcapReader::new(bytes).map_err(|e| damaged(e, stats))?;
        let link = reader.header().datalink;
        while let Some(packet) = reader.next_packet() {
            let p = packet.map_err(|e| damaged(e, stats))?;
            stats.frames += 1;
            if (p.data.len() as u64) < u64::from(p.orig_len) {
                stats.snapped += 1;
                continue;
            }
            visit(link, duration_ns(p.timestamp), &p.data, stats);
        }
    }
    Ok(())
}

fn tcp_segment(
    link: DataLink,
    ts: i64,
    frame: &[u8],
    stats: &mut CaptureStats,
) -> Option<((SocketAddr, SocketAddr), Segment)> {
    use etherparse::{NetSlice, SlicedPacket, TransportSlice};
    let sliced = match link {
        DataLink::ETHERNET => SlicedPacket::from_ethernet(frame),
        DataLink::RAW | DataLink::IPV4 | DataLink::IPV6 => SlicedPacket::from_ip(frame),
        DataLink::LINUX_SLL => SlicedPacket::from_linux_sll(frame),
        DataLink::NULL | DataLink::LOOP if frame.len() >= 4 => SlicedPacket::from_ip(&frame[4..]),
        _ => {
            stats.unsupported_link += 1;
            return None;
        }
    };
    let Ok(sliced) = sliced else {
        stats.malformed += 1;
        return None;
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
            return None;
        }
    };
    if fragmented {
        stats.malformed += 1;
        return None;
    }
    match &sliced.transport {
        Some(TransportSlice::Tcp(tcp)) => Some((
            (
                SocketAddr::new(src_ip, tcp.source_port()),
                SocketAddr::new(dst_ip, tcp.destination_port()),
            ),
            Segment {
                seq: tcp.sequence_number(),
                syn: tcp.syn(),
                time_ns: ts,
                payload: tcp.payload().to_vec(),
            },
        )),
        _ => {
            stats.not_udp += 1;
            None
        }
    }
}

fn reassemble((src, dst): (SocketAddr, SocketAddr), segments: Vec<Segment>) -> TcpStream {
    let mut s = TcpStream {
        src: Some(src),
        dst: Some(dst),
        ..TcpStream::default()
    };
    // Sequence numbers relative to the first byte: after the SYN if there is one, else the
    // earliest sequence number (wrapping arithmetic, relative to the first segment captured).
    let base = match (segments.iter().find(|g| g.syn), segments.first()) {
        (Some(g), _) => g.seq.wrapping_add(1),
        (None, Some(first)) => {
            let earliest = segments
                .iter()
                .map(|g| g.seq.wrapping_sub(first.seq) as i32)
                .min()
                .unwrap_or(0)
                .min(0);
            first.seq.wrapping_add(earliest as u32)
        }
        (None, None) => return s,
    };
    let mut parts: Vec<(u64, i64, &[u8])> = segments
        .iter()
        .filter(|g| !g.payload.is_empty())
        .map(|g| {
            let start = if g.syn { g.seq.wrapping_add(1) } else { g.seq };
            (u64::from(start.wrapping_sub(base)), g.time_ns, g.payload.as_slice())
        })
        .collect();
    // Stable: of two copies of the same bytes the first captured is kept.
    parts.sort_by_key(|&(rel, _, _)| rel);
    let mut next = 0u64;
    for (rel, t, p) in parts {
        let end = rel + p.len() as u64;
        if end <= next {
            continue;
        }
        if rel > next {
            s.gaps += 1;
            s.missing_bytes += rel - next;
            next = rel;
        }
        let skip = (next - rel) as usize;
        s.segments.push((s.data.len(), t));
        s.data.extend_from_slice(&p[skip..]);
        next = end;
    }
    s
}
