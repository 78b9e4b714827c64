//! `syncscan decode FORMAT FILE`: run a real device decoder over a capture (pcap / pcapng),
//! a raw packet file or, with `--listen`, a live UDP socket.
//!
//! The `--json` element types below are a contract (issue #6); fields may be added, not
//! renamed or removed. Rejected packets are reported on stderr and skipped; the command fails
//! only when nothing at all decoded.

use std::path::PathBuf;

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_sensors::decode::capture::{is_capture, read_capture, Datagram};
use syncscan_sensors::decode::udp::{DriveError, UdpSource};
use syncscan_sensors::decode::{dtrack, natnet, ouster, vlp16, DatagramDecoder, DtrackDecoder, SickDecoder};

/// The protocols `syncscan decode` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// OptiTrack NatNet 3+ packets.
    Natnet,
    /// Ouster lidar packets (needs `--meta`).
    Ouster,
    /// Velodyne VLP-16 data packets.
    Vlp16,
    /// ART DTrack2/3 ASCII output.
    Dtrack,
    /// SICK LMS2xx binary telegrams.
    SickLms,
    /// SICK CoLa-A / CoLa-B telegrams (LMS1xx, LMS5xx, TiM, ...): a TCP byte stream or a capture.
    SickCola,
}

/// Arguments of `syncscan decode`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Protocol of the data.
    #[arg(value_enum)]
    pub format: Format,
    /// A pcap / pcapng capture, or a file holding the raw payload (one NatNet/VLP-16 packet,
    /// DTrack text, a SICK byte stream). Not used with `--listen`.
    #[arg(required_unless_present = "listen")]
    pub file: Option<PathBuf>,
    /// Ouster sensor metadata JSON (required for `ouster`).
    #[arg(long)]
    pub meta: Option<PathBuf>,
    /// Decode live datagrams received on this address (e.g. `0.0.0.0:7502`) instead of a file.
    #[arg(long, conflicts_with = "file")]
    pub listen: Option<String>,
    /// With `--listen`: stop after this many datagrams.
    #[arg(long, default_value_t = 100)]
    pub count: usize,
    /// With `--listen`: give up after this many seconds without a datagram.
    #[arg(long, default_value_t = 10.0)]
    pub timeout_s: f64,
    /// Print one JSON document (a list, one element per message / scan / file; for
    /// `sick-cola` an object `{"scans": [...]}`) on stdout.
    #[arg(long)]
    pub json: bool,
    /// `sick-cola` from a capture: decode the TCP streams sent from this port (default: 2111
    /// and 2112).
    #[arg(long)]
    pub port: Option<u16>,
}

/// A NatNet rigid body in `--json` output.
#[derive(Debug, Serialize)]
pub struct NatNetBody {
    id: i32,
    position: [f32; 3],
    orientation: [f32; 4],
    valid: bool,
    mean_error: f32,
}

/// One NatNet message in `--json` output.
#[derive(Debug, Serialize)]
pub struct NatNetJson {
    #[serde(rename = "type")]
    ty: &'static str,
    frame: Option<u32>,
    timestamp_s: Option<f64>,
    rigid_bodies: Vec<NatNetBody>,
    capture_time_ns: Option<i64>,
    camera_mid_exposure: Option<u64>,
    camera_data_received: Option<u64>,
    transmit: Option<u64>,
    labelled_markers: Option<usize>,
    message: serde_json::Value,
}

/// One Ouster scan in `--json` output.
#[derive(Debug, Serialize)]
pub struct OusterJson {
    frame_id: u16,
    beams: usize,
    columns: usize,
    valid: usize,
    range_sum_mm: u64,
    range2_valid: Option<usize>,
    complete: bool,
    columns_received: usize,
    packets: usize,
    first_timestamp_ns: Option<u64>,
    capture_time_ns: Option<i64>,
}

/// The VLP-16 summary of one file in `--json` output.
#[derive(Debug, Serialize)]
pub struct Vlp16Json {
    packets: usize,
    points: usize,
    valid: usize,
    firings: usize,
    rejected: usize,
    packets_with_trailer: usize,
}

/// A DTrack body in `--json` output.
#[derive(Debug, Serialize)]
pub struct DtrackBody {
    id: u32,
    quality: f64,
    position_mm: [f64; 3],
    rotation: [[f64; 3]; 3],
}

/// One DTrack frame in `--json` output.
#[derive(Debug, Serialize)]
pub struct DtrackJson {
    frame: Option<u64>,
    timestamp_s: Option<f64>,
    bodies: Vec<DtrackBody>,
    skipped_records: Vec<String>,
}

/// One SICK telegram in `--json` output.
#[derive(Debug, Serialize)]
pub struct SickJson {
    telegram: usize,
    address: u8,
    command: u8,
    ranges_mm: Option<Vec<u32>>,
    unit_mm: Option<u32>,
    status: Option<u8>,
}

/// Runs `syncscan decode`.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.format == Format::SickCola {
        let file = args
            .file
            .as_ref()
            .context("`decode sick-cola` needs a FILE (it reads TCP streams, not --listen)")?;
        return super::decode_sick_cola::run(file, args.port, args.json);
    }
    let datagrams = match (&args.listen, &args.file) {
        (Some(addr), _) => listen(addr, args.count, args.timeout_s)?,
        (None, Some(file)) => {
            let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
            datagrams_of(bytes, file)?
        }
        (None, None) => bail!("give a FILE or --listen ADDR"),
    };
    let mut errors = 0usize;
    let mut report = |i: usize, e: &dyn std::fmt::Display| {
        errors += 1;
        eprintln!("warning: datagram {i}: {e}");
    };
    let mut vlp16_packets = None;
    let (json, lines): (serde_json::Value, Vec<String>) = match args.format {
        Format::Natnet => {
            let mut dec = natnet::NatNetDecoder::default();
            let mut out = Vec::new();
            for (i, d) in datagrams.iter().enumerate() {
                match dec.decode(&d.payload) {
                    Ok(m) => out.push(natnet_json(&m, d.capture_time_ns)),
                    Err(e) => report(i, &e),
                }
            }
            let lines = out.iter().map(|m| {
                format!(
                    "{} frame={:?} t={:?} rigid_bodies={}",
                    m.ty,
                    m.frame,
                    m.timestamp_s,
                    m.rigid_bodies.len()
                )
            });
            (serde_json::to_value(&out)?, lines.collect())
        }
        Format::Ouster => {
            let meta_path = args.meta.as_ref().context("`decode ouster` needs --meta FILE.json")?;
            let text =
                std::fs::read_to_string(meta_path).with_context(|| format!("reading {}", meta_path.display()))?;
            let meta =
                ouster::OusterMeta::from_json(&text).with_context(|| format!("parsing {}", meta_path.display()))?;
            let mut b = ouster::ScanBatcher::new(meta);
            let mut scans = Vec::new();
            for (i, d) in datagrams.iter().enumerate() {
                if let Err(e) = b.decode(d, &mut scans) {
                    report(i, &e);
                }
            }
            DatagramDecoder::finish(&mut b, &mut scans);
            let out: Vec<OusterJson> = scans.iter().map(ouster_json).collect();
            let lines = out.iter().map(|s| {
                format!(
                    "scan frame_id={} {}x{} valid={} range_sum_mm={} complete={}",
                    s.frame_id, s.beams, s.columns, s.valid, s.range_sum_mm, s.complete
                )
            });
            (serde_json::to_value(&out)?, lines.collect())
        }
        Format::Vlp16 => {
            let mut scan = vlp16::Scan::new();
            let mut rejected = 0;
            for (i, d) in datagrams.iter().enumerate() {
                if let Err(e) = scan.push(&d.payload, d.capture_time_ns) {
                    rejected += 1;
                    report(i, &e);
                }
            }
            vlp16_packets = Some(scan.packets);
            let out = vec![Vlp16Json {
                packets: scan.packets,
                points: scan.points(),
                valid: scan.valid(),
                firings: scan.firings(),
                rejected,
                packets_with_trailer: scan.packets_with_trailer,
            }];
            let lines = out
                .iter()
                .map(|s| format!("vlp16 packets={} points={} valid={}", s.packets, s.points, s.valid));
            (serde_json::to_value(&out)?, lines.collect())
        }
        Format::Dtrack => {
            let mut frames = Vec::new();
            let raw_text = datagrams.len() == 1 && datagrams[0].src.is_none();
            for (i, d) in datagrams.iter().enumerate() {
                let r = if raw_text {
                    std::str::from_utf8(&d.payload)
                        .map_err(|e| dtrack::DtrackError::NotText(e.valid_up_to()))
                        .and_then(dtrack::decode_stream)
                } else {
                    let mut v = Vec::new();
                    DtrackDecoder.decode(d, &mut v).map(|_| v)
                };
                match r {
                    Ok(v) => frames.extend(v),
                    Err(e) => report(i, &e),
                }
            }
            let out: Vec<DtrackJson> = frames.iter().map(dtrack_json).collect();
            let lines = out.iter().map(|f| {
                format!(
                    "dtrack frame={:?} ts={:?} bodies={}",
                    f.frame,
                    f.timestamp_s,
                    f.bodies.len()
                )
            });
            (serde_json::to_value(&out)?, lines.collect())
        }
        // Decoded from its byte stream above, never as datagrams.
        Format::SickCola => bail!("sick-cola reads a byte stream or TCP streams, not datagrams"),
        Format::SickLms => {
            let mut dec = SickDecoder::default();
            let mut telegrams = Vec::new();
            for (i, d) in datagrams.iter().enumerate() {
                if let Err(e) = dec.decode(d, &mut telegrams) {
                    report(i, &e);
                }
            }
            let out: Vec<SickJson> = telegrams
                .iter()
                .enumerate()
                .map(|(i, t)| {
                    let scan = t.measured_values().ok();
                    SickJson {
                        telegram: i,
                        address: t.address,
                        command: t.command,
                        ranges_mm: scan.as_ref().map(|s| s.ranges_mm.clone()),
                        unit_mm: scan.as_ref().map(|s| s.unit_mm),
                        status: scan.as_ref().and_then(|s| s.status),
                    }
                })
                .collect();
            let lines = out.iter().map(|t| {
                format!(
                    "telegram {} cmd={:#04x} ranges={}",
                    t.telegram,
                    t.command,
                    t.ranges_mm.as_ref().map_or(0, Vec::len)
                )
            });
            (serde_json::to_value(&out)?, lines.collect())
        }
    };
    // The VLP-16 output is one summary per file: count its packets instead.
    let decoded = vlp16_packets.unwrap_or_else(|| json.as_array().map_or(0, Vec::len));
    if args.json {
        println!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        for l in lines {
            println!("{l}");
        }
    }
    if decoded == 0 && errors > 0 {
        bail!("nothing decoded: all {errors} datagrams were rejected");
    }
    Ok(())
}

fn datagrams_of(bytes: Vec<u8>, file: &std::path::Path) -> anyhow::Result<Vec<Datagram>> {
    if !is_capture(&bytes) {
        return Ok(vec![Datagram::raw(bytes)]);
    }
    match read_capture(&bytes) {
        Ok((d, _)) => Ok(d),
        Err(syncscan_sensors::decode::capture::CaptureError::Damaged { source, datagrams, .. }) => {
            eprintln!(
                "warning: {}: damaged capture after {} datagrams: {source}",
                file.display(),
                datagrams.len()
            );
            Ok(datagrams)
        }
        Err(e) => Err(e).with_context(|| format!("reading capture {}", file.display())),
    }
}

fn listen(addr: &str, count: usize, timeout_s: f64) -> anyhow::Result<Vec<Datagram>> {
    let mut src = UdpSource::bind(addr).with_context(|| format!("binding {addr}"))?;
    let timeout = std::time::Duration::try_from_secs_f64(timeout_s)
        .ok()
        .filter(|t| !t.is_zero())
        .context("--timeout-s must be a positive number of seconds")?;
    src.set_read_timeout(Some(timeout))?;
    let mut out = Vec::with_capacity(count);
    while out.len() < count {
        match src.recv() {
            Ok(d) => out.push(Datagram { dst: None, ..d }),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {
                eprintln!("warning: no datagram for {timeout_s} s; stopping after {}", out.len());
                break;
            }
            Err(e) => return Err(DriveError::<std::io::Error>::Io(e).into()),
        }
    }
    Ok(out)
}

fn natnet_json(m: &natnet::Message, capture_time_ns: Option<i64>) -> NatNetJson {
    let mut j = NatNetJson {
        ty: m.type_name(),
        frame: None,
        timestamp_s: None,
        rigid_bodies: Vec::new(),
        capture_time_ns,
        camera_mid_exposure: None,
        camera_data_received: None,
        transmit: None,
        labelled_markers: None,
        message: serde_json::Value::Null,
    };
    match m {
        natnet::Message::FrameOfData(f) => {
            j.frame = Some(f.frame);
            j.timestamp_s = Some(f.timing.timestamp_s);
            j.camera_mid_exposure = Some(f.timing.camera_mid_exposure);
            j.camera_data_received = Some(f.timing.camera_data_received);
            j.transmit = Some(f.timing.transmit);
            j.labelled_markers = Some(f.labelled_markers.len());
            j.rigid_bodies = f
                .rigid_bodies
                .iter()
                .map(|b| NatNetBody {
                    id: b.id,
                    position: b.position,
                    orientation: b.orientation,
                    valid: b.valid,
                    mean_error: b.mean_error,
                })
                .collect();
        }
        other => j.message = serde_json::to_value(other).unwrap_or_default(),
    }
    j
}

fn ouster_json(s: &ouster::Scan) -> OusterJson {
    OusterJson {
        frame_id: s.frame_id,
        beams: s.beams,
        columns: s.columns,
        valid: s.valid(),
        range_sum_mm: s.range_sum_mm(),
        range2_valid: s.range2.as_ref().map(|r| r.iter().filter(|&&x| x != 0).count()),
        complete: s.complete(),
        columns_received: s.columns_received,
        packets: s.packets,
        first_timestamp_ns: s.timestamp.iter().copied().find(|&t| t != 0),
        capture_time_ns: s.capture_time_ns,
    }
}

fn dtrack_json(f: &dtrack::Frame) -> DtrackJson {
    DtrackJson {
        frame: f.frame,
        timestamp_s: f.timestamp_s,
        bodies: f
            .bodies
            .iter()
            .map(|b| DtrackBody {
                id: b.id,
                quality: b.quality,
                position_mm: b.position_mm,
                rotation: b.rotation,
            })
            .collect(),
        skipped_records: f.skipped.clone(),
    }
}
