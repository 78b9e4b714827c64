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
use syncscan_sensors::decode::velodyne::{self, DecoderConfig, Event, Model, PpsStatus, VelodyneDecoder};
use syncscan_sensors::decode::{dtrack, natnet, ouster, DatagramDecoder, DtrackDecoder, SickDecoder};

/// The protocols `syncscan decode` knows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// OptiTrack NatNet 3+ packets.
    Natnet,
    /// Ouster lidar packets (needs `--meta`).
    Ouster,
    /// Velodyne VLP-16 / Puck / VLP-32C / HDL-32E data and position packets.
    #[value(alias = "vlp16")]
    Velodyne,
    /// ART DTrack2/3 ASCII output.
    Dtrack,
    /// SICK LMS2xx binary telegrams (`sick_lms`, the driver's name, is the same).
    #[value(alias = "sick_lms")]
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
    /// A pcap / pcapng capture, or a file holding the raw payload (one NatNet/Velodyne packet,
    /// DTrack text, a SICK byte stream). Not used with `--listen`.
    #[arg(required_unless_present = "listen")]
    pub file: Option<PathBuf>,
    /// Ouster sensor metadata JSON (required for `ouster`).
    #[arg(long)]
    pub meta: Option<PathBuf>,
    /// Velodyne: the model (VLP16, PuckLITE, PuckHiRes, VLP32C, HDL32E), overriding the
    /// packets' product byte (early VLP-16 firmware sends the HDL-32E code 0x21).
    #[arg(long)]
    pub model: Option<String>,
    /// Velodyne: split scans at this azimuth, degrees (default: a scan per 360 degrees
    /// covered).
    #[arg(long)]
    pub cut_angle: Option<f64>,
    /// Velodyne: decode the file this many times and report packets per second on stderr (a
    /// benchmark; the output is that of one pass).
    #[arg(long, default_value_t = 0)]
    pub bench: usize,
    /// Decode live datagrams received on this address (e.g. `0.0.0.0:7502`) instead of a file.
    #[arg(long, conflicts_with = "file")]
    pub listen: Option<String>,
    /// With `--listen`: stop after this many datagrams.
    #[arg(long, default_value_t = 100)]
    pub count: usize,
    /// With `--listen`: give up after this many seconds without a datagram.
    #[arg(long, default_value_t = 10.0)]
    pub timeout_s: f64,
    /// Print one JSON document on stdout: a list, one element per message / scan, or for
    /// `velodyne` and `sick-cola` one object (`velodyne`: model, return mode, scans, position
    /// packets; `sick-cola`: `{"scans": [...]}`).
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

/// One Velodyne scan in `--json` output.
#[derive(Debug, Serialize)]
pub struct VelodyneScanJson {
    packets: usize,
    points: usize,
    range_sum_mm: u64,
    sum_xyz_mm: [i64; 3],
    count_per_ring: Vec<usize>,
    first_device_time_us: u32,
    last_device_time_us: u32,
}

/// The position packets of a Velodyne stream in `--json` output.
#[derive(Debug, Serialize)]
pub struct VelodynePositionJson {
    count: usize,
    /// Position packets reporting the PPS locked.
    pps_locked: usize,
    first_nmea: Option<String>,
    first_usec_toh: Option<u32>,
    first_fix: Option<velodyne::NmeaFix>,
}

/// The Velodyne `--json` document (one object, not a list).
#[derive(Debug, Serialize)]
pub struct VelodyneJson {
    model: Option<Model>,
    return_mode: Option<velodyne::ReturnMode>,
    scans: Vec<VelodyneScanJson>,
    position_packets: VelodynePositionJson,
    data_packets: usize,
    rejected: usize,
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
    let mut velodyne_decoded = None;
    let (json, lines): (serde_json::Value, Vec<String>) = match args.format {
        Format::Natnet => {
            let decoded = decode_all(&mut natnet::NatNetDecoder::default(), &datagrams, &mut report);
            let out: Vec<NatNetJson> = decoded
                .outputs
                .iter()
                .map(|(i, m)| natnet_json(m, i.and_then(|i| datagrams[i].capture_time_ns)))
                .collect();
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
            let decoded = decode_all(&mut ouster::ScanBatcher::new(meta), &datagrams, &mut report);
            let out: Vec<OusterJson> = decoded.outputs.iter().map(|(_, s)| ouster_json(s)).collect();
            let lines = out.iter().map(|s| {
                format!(
                    "scan frame_id={} {}x{} valid={} range_sum_mm={} complete={}",
                    s.frame_id, s.beams, s.columns, s.valid, s.range_sum_mm, s.complete
                )
            });
            (serde_json::to_value(&out)?, lines.collect())
        }
        Format::Velodyne => {
            let model =
                match &args.model {
                    Some(m) => Some(Model::parse(m).with_context(|| {
                        format!("--model {m:?} is none of {}", Model::ALL.map(Model::name).join(", "))
                    })?),
                    None => None,
                };
            if let Some(a) = args.cut_angle {
                if !a.is_finite() || !(0.0..360.0).contains(&a) {
                    bail!("--cut-angle must be in [0, 360) degrees, not {a}");
                }
            }
            let config = DecoderConfig {
                model,
                cut_angle_deg: args.cut_angle,
            };
            let mut dec = VelodyneDecoder::new(config.clone());
            let decoded = decode_all(&mut dec, &datagrams, &mut report);
            let rejected = decoded.rejected;
            if args.bench > 0 {
                let t = std::time::Instant::now();
                let mut n = 0u64;
                for _ in 0..args.bench {
                    let mut d = VelodyneDecoder::new(config.clone());
                    let ev = decode_all(&mut d, &datagrams, &mut |_, _| {});
                    n += d.counts().0 + d.counts().1;
                    std::hint::black_box(&ev);
                }
                let s = t.elapsed().as_secs_f64();
                eprintln!(
                    "{{\"bench_packets\": {n}, \"seconds\": {s:.6}, \"packets_per_s\": {:.1}}}",
                    n as f64 / s
                );
            }
            let mut scans = Vec::new();
            let mut positions = Vec::new();
            for (_, e) in decoded.outputs {
                match e {
                    Event::Scan(s) => scans.push(s),
                    Event::Position(p) => positions.push(p),
                }
            }
            let first = positions.first();
            let out = VelodyneJson {
                model: dec.model(),
                return_mode: scans.first().map(|s| s.return_mode),
                scans: scans
                    .iter()
                    .map(|s| VelodyneScanJson {
                        packets: s.packets,
                        points: s.points,
                        range_sum_mm: s.range_sum_mm,
                        sum_xyz_mm: s.sum_xyz_mm(),
                        count_per_ring: s.count_per_ring.clone(),
                        first_device_time_us: s.first_device_time_us,
                        last_device_time_us: s.last_device_time_us,
                    })
                    .collect(),
                position_packets: VelodynePositionJson {
                    count: positions.len(),
                    pps_locked: positions.iter().filter(|p| p.pps == PpsStatus::Locked).count(),
                    first_nmea: first.and_then(|p| p.nmea.clone()),
                    first_usec_toh: first.map(|p| p.usec_toh),
                    first_fix: first.and_then(|p| p.fix.clone()),
                },
                data_packets: dec.counts().0 as usize,
                rejected,
            };
            velodyne_decoded = Some(out.data_packets + out.position_packets.count);
            let mut lines = vec![format!(
                "velodyne model={} return_mode={} data_packets={} rejected={}",
                out.model.map_or("?", Model::name),
                out.return_mode.map_or("?", |m| m.name()),
                out.data_packets,
                rejected
            )];
            for (i, s) in out.scans.iter().enumerate() {
                lines.push(format!(
                    "scan {i} packets={} points={} range_sum_mm={} device_time_us={}..{}",
                    s.packets, s.points, s.range_sum_mm, s.first_device_time_us, s.last_device_time_us
                ));
            }
            let pp = &out.position_packets;
            lines.push(format!(
                "position packets={} pps_locked={} first_nmea={}",
                pp.count,
                pp.pps_locked,
                pp.first_nmea.as_deref().unwrap_or("-")
            ));
            (serde_json::to_value(&out)?, lines)
        }
        Format::Dtrack => {
            // A raw file is DTrack text of many frames (one per line); a capture, a frame per
            // datagram.
            let raw_text = datagrams.len() == 1 && datagrams[0].src.is_none();
            let frames = if raw_text {
                let r = std::str::from_utf8(&datagrams[0].payload)
                    .map_err(|e| dtrack::DtrackError::NotText(e.valid_up_to()))
                    .and_then(dtrack::decode_stream);
                r.unwrap_or_else(|e| {
                    report(0, &e);
                    Vec::new()
                })
            } else {
                let decoded = decode_all(&mut DtrackDecoder, &datagrams, &mut report);
                decoded.outputs.into_iter().map(|(_, f)| f).collect()
            };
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
            let decoded = decode_all(&mut SickDecoder::default(), &datagrams, &mut report);
            let out: Vec<SickJson> = decoded
                .outputs
                .iter()
                .map(|(_, t)| t)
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
    // The Velodyne output is one document per file: count its packets instead.
    let decoded = velodyne_decoded.unwrap_or_else(|| json.as_array().map_or(0, Vec::len));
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

/// What one decoder made of a list of datagrams.
struct Decoded<T> {
    /// The outputs in order, each with the index of the datagram that completed it (`None`:
    /// flushed at the end of the stream).
    outputs: Vec<(Option<usize>, T)>,
    /// Datagrams the decoder rejected.
    rejected: usize,
}

/// Runs `dec` over `datagrams` and flushes it: every protocol goes through its
/// [`DatagramDecoder`], as the bridge's drivers do. A rejected datagram is passed to `report`
/// with its index and skipped.
fn decode_all<D: DatagramDecoder>(
    dec: &mut D,
    datagrams: &[Datagram],
    report: &mut dyn FnMut(usize, &dyn std::fmt::Display),
) -> Decoded<D::Output> {
    let (mut outputs, mut buf, mut rejected) = (Vec::new(), Vec::new(), 0);
    for (i, d) in datagrams.iter().enumerate() {
        if let Err(e) = dec.decode(d, &mut buf) {
            rejected += 1;
            report(i, &e);
        }
        outputs.extend(buf.drain(..).map(|o| (Some(i), o)));
    }
    dec.finish(&mut buf);
    outputs.extend(buf.into_iter().map(|o| (None, o)));
    Decoded { outputs, rejected }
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
