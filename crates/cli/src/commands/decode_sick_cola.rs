//! `syncscan decode sick-cola FILE`: SICK CoLa-A / CoLa-B scans out of a byte stream file (what
//! a TCP client of the scanner received) or a pcap / pcapng capture, whose TCP streams are
//! reassembled in sequence order.
//!
//! `--json` prints one object, a contract (issue #20; fields may be added, not renamed):
//! `{"scans": [{"scan_counter", "telegram_counter", "time_since_startup_us",
//! "scan_frequency_hz", "channels": [{"name", "bits", "scale", "offset", "start_angle_deg",
//! "step_deg", "n", "sum"}]}]}` where `sum` is the exact sum of the channel's raw values.
//! From a capture, the streams sent from port 2111 or 2112 (CoLa-A and CoLa-B) are decoded,
//! or with `--port` the streams from that port. Bad telegrams are reported on stderr and
//! skipped; the command fails only when nothing decoded.

use anyhow::{bail, Context};
use serde::Serialize;
use syncscan_sensors::decode::capture::{is_capture, read_tcp_streams};
use syncscan_sensors::decode::sick_cola::{ColaDecoder, Event, ScanData};

/// One channel in `--json` output.
#[derive(Debug, Serialize)]
pub struct ChannelJson {
    name: String,
    bits: u8,
    scale: f32,
    offset: f32,
    start_angle_deg: f64,
    step_deg: f64,
    n: usize,
    sum: u64,
}

/// One scan in `--json` output.
#[derive(Debug, Serialize)]
pub struct ScanJson {
    scan_counter: u16,
    telegram_counter: u16,
    time_since_startup_us: u32,
    scan_frequency_hz: f64,
    channels: Vec<ChannelJson>,
}

/// The `--json` document.
#[derive(Debug, Serialize)]
pub struct DocJson {
    scans: Vec<ScanJson>,
}

fn scan_json(s: &ScanData) -> ScanJson {
    ScanJson {
        scan_counter: s.scan_counter,
        telegram_counter: s.telegram_counter,
        time_since_startup_us: s.time_since_startup_us,
        scan_frequency_hz: s.scan_frequency_hz(),
        channels: s
            .channels
            .iter()
            .map(|c| ChannelJson {
                name: c.name.clone(),
                bits: c.bits,
                scale: c.scale(),
                offset: c.offset(),
                start_angle_deg: c.start_angle_deg(),
                step_deg: c.step_deg(),
                n: c.values.len(),
                sum: c.sum(),
            })
            .collect(),
    }
}

/// Runs `syncscan decode sick-cola FILE [--port P] [--json]`.
pub fn run(file: &std::path::Path, port: Option<u16>, json: bool) -> anyhow::Result<()> {
    let bytes = std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
    let streams: Vec<(String, Vec<u8>)> = if is_capture(&bytes) {
        let (streams, _) = read_tcp_streams(&bytes).with_context(|| format!("reading capture {}", file.display()))?;
        let ports: &[u16] = match &port {
            Some(p) => std::slice::from_ref(p),
            None => &[2111, 2112],
        };
        let picked: Vec<(String, Vec<u8>)> = streams
            .into_iter()
            .filter(|s| s.src.is_some_and(|a| ports.contains(&a.port())))
            .map(|s| {
                if s.gaps > 0 {
                    eprintln!(
                        "warning: TCP stream {:?} -> {:?}: {} holes ({} bytes) the capture missed",
                        s.src, s.dst, s.gaps, s.missing_bytes
                    );
                }
                (format!("{:?} -> {:?}", s.src, s.dst), s.data)
            })
            .collect();
        if picked.is_empty() {
            bail!("{}: no TCP stream from port(s) {ports:?} (give --port)", file.display());
        }
        picked
    } else {
        if port.is_some() {
            bail!("--port only applies to captures; {} is a byte stream", file.display());
        }
        vec![(file.display().to_string(), bytes)]
    };
    let mut scans = Vec::new();
    let mut lines = Vec::new();
    let mut errors = 0usize;
    for (name, data) in &streams {
        let mut d = ColaDecoder::new();
        d.push(data);
        for end in [false, true] {
            if end {
                d.end_of_stream();
            }
            while let Some(r) = d.next_event() {
                match r {
                    Ok(Event::Scan { telegram, scan }) => {
                        let j = scan_json(scan);
                        lines.push(format!(
                            "{} scan {} telegram {} t={} us {} Hz: {}",
                            telegram.command(),
                            j.scan_counter,
                            j.telegram_counter,
                            j.time_since_startup_us,
                            j.scan_frequency_hz,
                            j.channels
                                .iter()
                                .map(|c| format!(
                                    "{} {}-bit x{} from {} deg step {} deg sum {}",
                                    c.name, c.bits, c.n, c.start_angle_deg, c.step_deg, c.sum
                                ))
                                .collect::<Vec<_>>()
                                .join(", ")
                        ));
                        scans.push(j);
                    }
                    Ok(Event::Telegram(t)) => {
                        lines.push(format!("{} ({} bytes of arguments)", t.command(), t.args.len()))
                    }
                    Err(e) => {
                        errors += 1;
                        eprintln!("warning: {name}: {e}");
                    }
                }
            }
        }
    }
    let decoded = scans.len();
    if json {
        println!("{}", serde_json::to_string_pretty(&DocJson { scans })?);
    } else {
        for l in lines {
            println!("{l}");
        }
    }
    if decoded == 0 && errors > 0 {
        bail!("nothing decoded: {errors} telegrams were rejected");
    }
    Ok(())
}
