//! `syncscan bench scale`: how the cost of a whole pipeline grows as lidars are added.
//!
//! For each count of lidars (1, 2, 4, 8 by default) one pipeline runs under the supervisor
//! (`syncscan run`, generated configuration, every component a process):
//! - **lidars**: `n` sensors with the `ouster` driver of the protocol bridge, each bound to a
//!   UDP port on 127.0.0.1, fed by this process with legacy-profile lidar packets of an
//!   OS-1-64 geometry (64 beams, 1024 columns, 16 columns per packet, 10 Hz, 640 packets/s
//!   per lidar, sent at the sensor's pace): every scan is decoded, stamped and published as a
//!   64 x 1024 range image with its ray table;
//! - **cameras**: one `sim_rgb` camera per lidar (320 x 240 at 10 Hz, rendered by the bridge);
//! - a `sim_tracker` pose stream (200 Hz) and the `surface` node reading every lidar and the
//!   tracker with the fifo pattern (one fuser per lidar) and the cameras with the latest pattern.
//!
//! Measured over a window after start-up and warm-up:
//! - `points_per_s`: points of the range images the bridge published in the window (from the
//!   segments' write counters) per second;
//! - `cpu_percent`: CPU time of every process of the run (the supervisor, the bridge, the
//!   node, from `/proc/PID/stat`) plus the packet sender thread of this process, over the
//!   window's wall time (100 = one core);
//! - `cpu_ns_per_point`: that CPU time over the points published in the window;
//! - `fifo_drops`: entries of the lidar streams the fifo readers lost, over the whole run (the
//!   run's summary);
//! - `fuse_latency_p99_ms`: the largest, over the lidars, 99th percentile from a scan's stamp to
//!   the publication of the mesh update that integrated it (the surface node's
//!   `mesh_lag_by_stream`);
//! - `scans_sent`, `scans_published`: complete scans this process sent and the bridge published
//!   over the whole run (scans sent before the bridge bound its port count as sent);
//! - `window_scans_sent`, `window_scans_published`: the same within the window, where a
//!   difference of more than one scan per lidar is loss (UDP or an incomplete scan).

use std::error::Error;
use std::io::Write;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

type Res<T> = Result<T, Box<dyn Error + Send + Sync>>;

/// Beams of the simulated lidar (OS-1-64).
pub const BEAMS: usize = 64;
/// Columns per scan (1024 x 10 mode).
pub const COLUMNS: usize = 1024;
/// Columns per lidar packet.
const COLUMNS_PER_PACKET: usize = 16;
/// Packets per scan.
const PACKETS: usize = COLUMNS / COLUMNS_PER_PACKET;
/// Scans per second.
const RATE_HZ: u64 = 10;
/// Bytes per legacy column: 16 header + 12 per pixel + 4 status.
const COLUMN_BYTES: usize = 16 + 12 * BEAMS + 4;
/// Bytes per lidar packet.
pub const PACKET_BYTES: usize = COLUMNS_PER_PACKET * COLUMN_BYTES;

const HELP: &str = "syncscan bench scale [--json] [--quick] [--lidars 1,2,4,8] [--seconds S]

Runs a pipeline (syncscan run, generated configuration) of N simulated lidars (Ouster OS-1-64
geometry, 1024 x 64 at 10 Hz, UDP packets into the protocol bridge's ouster driver), one camera
per lidar, a tracker and the surface node (one fuser per lidar, fifo readers), for each N, and
prints rows {lidars, points_per_s, cpu_percent, cpu_ns_per_point, fifo_drops,
fuse_latency_p99_ms, scans_sent, scans_published, window_scans_sent, window_scans_published,
window_s}.
  --seconds S   the measured window per count (default 10; --quick: 4)
  --lidars L    comma-separated counts (default 1,2,4,8; at most 16)";

/// One row of the output.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// Lidars of the run.
    pub lidars: usize,
    /// Points published per second in the window.
    pub points_per_s: f64,
    /// CPU of every process of the run over the window's wall time, percent of one core.
    pub cpu_percent: f64,
    /// CPU ns per published point.
    pub cpu_ns_per_point: f64,
    /// Entries of lidar streams lost by fifo readers (whole run).
    pub fifo_drops: u64,
    /// Worst lidar's p99 from scan stamp to the mesh update that integrated it, ms.
    pub fuse_latency_p99_ms: Option<f64>,
    /// Complete scans sent (whole run).
    pub scans_sent: u64,
    /// Scans the bridge published (whole run).
    pub scans_published: u64,
    /// Complete scans sent within the window.
    pub window_scans_sent: u64,
    /// Scans the bridge published within the window.
    pub window_scans_published: u64,
    /// The measured window, s.
    pub window_s: f64,
}

/// Runs `syncscan bench scale` with its arguments.
pub fn run(args: &[String]) -> Res<()> {
    let (mut json, mut quick, mut seconds, mut lidars) = (false, false, None, vec![1, 2, 4, 8]);
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--json" => json = true,
            "--quick" => quick = true,
            "--help" | "-h" => {
                println!("{HELP}");
                return Ok(());
            }
            "--seconds" => {
                let v = it.next().ok_or("--seconds needs a value")?;
                let s: f64 = v.parse().map_err(|_| format!("--seconds {v:?}: not a number"))?;
                if !(1.0..=3600.0).contains(&s) {
                    return Err(format!("--seconds {s}: expected 1 to 3600").into());
                }
                seconds = Some(s);
            }
            "--lidars" => {
                let v = it.next().ok_or("--lidars needs a value")?;
                lidars = v
                    .split(',')
                    .map(|x| x.trim().parse().ok().filter(|n: &usize| (1..=16).contains(n)))
                    .collect::<Option<Vec<usize>>>()
                    .ok_or_else(|| format!("--lidars {v:?}: expected counts of 1 to 16, comma-separated"))?;
            }
            other => return Err(format!("unknown option {other:?}\n\n{HELP}").into()),
        }
    }
    let window = seconds.unwrap_or(if quick { 4.0 } else { 10.0 });
    let mut rows = Vec::new();
    for &n in &lidars {
        let row = run_count(n, window).map_err(|e| format!("{n} lidar(s): {e}"))?;
        if !json {
            print_row(&row);
        }
        rows.push(row);
    }
    if json {
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        print_summary(&rows);
    }
    Ok(())
}

fn print_row(r: &Row) {
    println!(
        "{:>2} lidar(s): {:>10.0} points/s  cpu {:>6.1} %  {:>6.1} ns/point  fifo drops {}  fuse p99 {}  scans {}/{} published ({}/{} in the {:.1} s window)",
        r.lidars,
        r.points_per_s,
        r.cpu_percent,
        r.cpu_ns_per_point,
        r.fifo_drops,
        r.fuse_latency_p99_ms.map_or("-".into(), |v| format!("{v:.1} ms")),
        r.scans_published,
        r.scans_sent,
        r.window_scans_published,
        r.window_scans_sent,
        r.window_s,
    );
}

/// No fifo reader lost a lidar entry, and the bridge published every scan sent within the window
/// (give or take the one per lidar that straddles each end of the window).
fn sustained(r: &Row) -> bool {
    r.fifo_drops == 0 && r.window_scans_published + r.lidars as u64 >= r.window_scans_sent
}

fn print_summary(rows: &[Row]) {
    if let (Some(one), Some(most)) = (
        rows.iter().find(|r| r.lidars == 1),
        rows.iter().max_by_key(|r| r.lidars),
    ) {
        if most.lidars > 1 && one.cpu_ns_per_point > 0.0 {
            println!(
                "cpu ns/point, {} lidars / 1 lidar: {:.2}",
                most.lidars,
                most.cpu_ns_per_point / one.cpu_ns_per_point
            );
        }
    }
    let sustained = rows.iter().filter(|r| sustained(r)).max_by_key(|r| r.lidars);
    match sustained {
        Some(r) => println!(
            "largest count sustained without loss: {} lidar(s), {:.0} points/s",
            r.lidars, r.points_per_s
        ),
        None => println!("no count ran without loss"),
    }
    println!(
        "machine: {} cores; the CPU of every process of the run, including this process's packet sender",
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
}

/// The metadata JSON of the simulated sensor (flat firmware-2 layout, legacy profile).
pub fn metadata_json() -> String {
    // OS-1-64 (gen 1): 33.2 degrees of vertical field of view, beams evenly spaced; the four
    // azimuth offsets repeat down the column, and the stagger follows them.
    let alt: Vec<f64> = (0..BEAMS)
        .map(|u| 16.6 - 33.2 * u as f64 / (BEAMS - 1) as f64)
        .collect();
    let az: Vec<f64> = (0..BEAMS).map(|u| [3.164, 1.055, -1.055, -3.164][u % 4]).collect();
    let shift: Vec<i32> = (0..BEAMS).map(|u| [9, 3, -3, -9][u % 4]).collect();
    serde_json::json!({
        "prod_line": "OS-1-64",
        "lidar_mode": "1024x10",
        "beam_altitude_angles": alt,
        "beam_azimuth_angles": az,
        "lidar_origin_to_beam_origin_mm": 12.163,
        "lidar_to_sensor_transform": [-1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 36.18, 0.0, 0.0, 0.0, 1.0],
        "data_format": {
            "columns_per_frame": COLUMNS,
            "columns_per_packet": COLUMNS_PER_PACKET,
            "pixels_per_column": BEAMS,
            "pixel_shift_by_row": shift,
            "udp_profile_lidar": "LEGACY",
        },
    })
    .to_string()
}

/// The packets of one scan of lidar `lidar`: ranges of a room (a 4 to 6 m wall that varies with
/// azimuth and lidar, floor and ceiling cut at +-1.5 m), every column valid. Timestamps and
/// frame ids are set per send by [`stamp_packet`].
pub fn scan_template(lidar: usize) -> Vec<Vec<u8>> {
    (0..PACKETS)
        .map(|p| {
            let mut b = vec![0u8; PACKET_BYTES];
            for c in 0..COLUMNS_PER_PACKET {
                let m = p * COLUMNS_PER_PACKET + c;
                let o = c * COLUMN_BYTES;
                b[o + 8..o + 10].copy_from_slice(&(m as u16).to_le_bytes());
                b[o + 12..o + 16].copy_from_slice(&((m * 88) as u32).to_le_bytes());
                let az = m as f64 / COLUMNS as f64 * std::f64::consts::TAU;
                let wall = 5.0 + 0.8 * (az * (2 + lidar % 3) as f64).sin();
                for u in 0..BEAMS {
                    let alt = (16.6 - 33.2 * u as f64 / (BEAMS - 1) as f64).to_radians();
                    let along = wall / alt.cos().max(1e-3);
                    let range = if (along * alt.sin()).abs() > 1.5 {
                        1.5 / alt.sin().abs()
                    } else {
                        along
                    };
                    let px = o + 16 + 12 * u;
                    let mm = (range * 1000.0) as u32 & 0x000f_ffff;
                    b[px..px + 4].copy_from_slice(&mm.to_le_bytes());
                    b[px + 4] = 40; // reflectivity
                    b[px + 6..px + 8].copy_from_slice(&200u16.to_le_bytes()); // signal
                }
                b[o + COLUMN_BYTES - 4..o + COLUMN_BYTES].copy_from_slice(&u32::MAX.to_le_bytes());
            }
            b
        })
        .collect()
}

/// Sets the frame id and the column timestamps (sensor clock, ns) of packet `p` of scan `frame`.
pub fn stamp_packet(b: &mut [u8], frame: u64, p: usize, sensor_t0_ns: u64) {
    // Exact scan period per frame (a truncated column period would drift 256 ns a scan).
    let period_ns = 1_000_000_000 / RATE_HZ;
    for c in 0..COLUMNS_PER_PACKET {
        let o = c * COLUMN_BYTES;
        let m = (p * COLUMNS_PER_PACKET + c) as u64;
        let t = sensor_t0_ns + frame * period_ns + m * period_ns / COLUMNS as u64;
        b[o..o + 8].copy_from_slice(&t.to_le_bytes());
        b[o + 10..o + 12].copy_from_slice(&(frame as u16).to_le_bytes());
    }
}

/// The pipeline file for `n` lidars on `ports`.
pub fn pipeline_toml(n: usize, prefix: &str, ports: &[u16], metadata: &Path, seconds: f64, warmup: f64) -> String {
    let mut s = format!(
        "[pipeline]\nname = \"bench-scale-{n}\"\nprefix = \"{prefix}\"\nseconds = {seconds:.1}\nwarmup = {warmup:.1}\n\
         scene = \"object\"\nmotion = \"sweep\"\n\n[buffers]\nslots = 16\n\n"
    );
    let meta = metadata
        .display()
        .to_string()
        .replace('\\', "\\\\")
        .replace('"', "\\\"");
    for (i, port) in ports.iter().enumerate() {
        s += &format!(
            "[[sensors]]\nname = \"lidar{i}\"\ndriver = \"ouster\"\nparams = {{ bind = \"127.0.0.1:{port}\", metadata = \"{meta}\" }}\n\n\
             [[sensors]]\nname = \"cam{i}\"\ndriver = \"sim_rgb\"\n\n"
        );
    }
    s += "[[sensors]]\nname = \"tracker\"\ndriver = \"sim_tracker\"\nslots = 256\n\n";
    // The room's walls are 4 to 6 m away: beyond the surface node's default range of 3 m.
    s += "[[apps]]\nname = \"surface\"\nnode = \"surface\"\nvoxel_mm = 50.0\nmax_range_m = 10.0\ninputs = [\n";
    for i in 0..n {
        s += &format!("  {{ topic = \"lidar{i}\", pattern = \"fifo\" }},\n");
    }
    s += "  { topic = \"tracker\", pattern = \"fifo\" },\n";
    // The surface node takes at most one camera; the other cameras still run through the bridge.
    s += "  { topic = \"cam0\", pattern = \"latest\" },\n";
    s += "]\n";
    s
}

/// CPU time (user + system) of `root` and every process descending from it, ns.
fn tree_cpu_ns(root: u32) -> u64 {
    // SAFETY: sysconf has no preconditions.
    let tick = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as u64;
    let mut procs: Vec<(u32, u32, u64)> = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return 0;
    };
    for e in dir.flatten() {
        let Some(pid) = e.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        // Fields after the command (which may hold spaces): state ppid ... utime(14) stime(15).
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        let num = |i: usize| f.get(i).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
        procs.push((pid, num(1) as u32, num(11) + num(12)));
    }
    let mut inside = vec![root];
    let mut grew = true;
    while grew {
        grew = false;
        for &(pid, ppid, _) in &procs {
            if inside.contains(&ppid) && !inside.contains(&pid) {
                inside.push(pid);
                grew = true;
            }
        }
    }
    procs
        .iter()
        .filter(|(pid, _, _)| inside.contains(pid))
        .map(|(_, _, t)| t * 1_000_000_000 / tick)
        .sum()
}

fn free_ports(n: usize) -> Res<Vec<u16>> {
    let socks: Vec<UdpSocket> = (0..n)
        .map(|_| UdpSocket::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()?;
    Ok(socks
        .iter()
        .map(|s| s.local_addr().map(|a| a.port()))
        .collect::<Result<_, _>>()?)
}

fn syncscan_exe() -> PathBuf {
    std::env::current_exe()
        .ok()
        .and_then(|p| Some(p.parent()?.join("syncscan")))
        .filter(|p| p.exists())
        .unwrap_or_else(|| "syncscan".into())
}

/// Sends every lidar's packets at the sensor's pace until `stop`; counts complete scans sent and
/// keeps its own thread CPU time in `cpu_ns`.
fn sender(ports: Vec<u16>, stop: Arc<AtomicBool>, scans: Arc<AtomicU64>, cpu_ns: Arc<AtomicU64>) -> Res<()> {
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    let mut templates: Vec<Vec<Vec<u8>>> = (0..ports.len()).map(scan_template).collect();
    let packet_ns = 1_000_000_000 / RATE_HZ / PACKETS as u64;
    let t0 = Instant::now();
    let mut k = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let due = t0 + Duration::from_nanos(k * packet_ns);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        let (frame, p) = (k / PACKETS as u64, (k % PACKETS as u64) as usize);
        for (i, port) in ports.iter().enumerate() {
            let b = &mut templates[i][p];
            stamp_packet(b, frame, p, 1_000_000_000 * (1 + i as u64));
            // Nothing listens before the bridge is up: those sends fail or vanish, like a
            // sensor's packets before its host is ready.
            let _ = sock.send_to(b, ("127.0.0.1", *port));
        }
        if p == PACKETS - 1 {
            scans.fetch_add(ports.len() as u64, Ordering::Relaxed);
        }
        cpu_ns.store(crate::ctl::thread_cpu_ns(), Ordering::Relaxed);
        k += 1;
    }
    Ok(())
}

fn written(topics: &[String]) -> u64 {
    topics
        .iter()
        .filter_map(|t| syncscan_shm::admin::inspect(t).ok())
        .map(|i| i.written)
        .sum()
}

fn run_count(n: usize, window: f64) -> Res<Row> {
    let pid = std::process::id();
    let prefix = format!("bench-scale-{pid}-{n}");
    let dir = std::env::temp_dir().join(format!("syncscan-bench-scale-{pid}-{n}"));
    std::fs::create_dir_all(&dir)?;
    let result = run_in(n, window, &prefix, &dir);
    // SYNCSCAN_BENCH_KEEP=1 keeps the run's directory (configuration, logs, summary) to look at.
    if std::env::var_os("SYNCSCAN_BENCH_KEEP").is_some() {
        eprintln!("kept {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
    // The supervisor removes the run's segments; a crashed run may leave some.
    if let Ok(topics) = syncscan_shm::admin::list_topics() {
        for t in topics.iter().filter(|t| t.starts_with(&format!("{prefix}."))) {
            let _ = syncscan_shm::admin::remove(t);
        }
    }
    result
}

fn run_in(n: usize, window: f64, prefix: &str, dir: &Path) -> Res<Row> {
    const WARMUP: f64 = 3.0;
    let metadata = dir.join("os-1-64.json");
    std::fs::write(&metadata, metadata_json())?;
    let ports = free_ports(n)?;
    // Start-up of the run, warm-up, the window, and slack for the end of the run.
    let seconds = WARMUP + window + 4.0;
    let cfg = dir.join("pipeline.toml");
    std::fs::File::create(&cfg)?.write_all(pipeline_toml(n, prefix, &ports, &metadata, seconds, WARMUP).as_bytes())?;
    let log = std::fs::File::create(dir.join("run.log"))?;
    let mut child = Command::new(syncscan_exe())
        .arg("run")
        .arg(&cfg)
        .arg("--out")
        .arg(dir.join("out"))
        .arg("--json")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(log)
        .spawn()
        .map_err(|e| format!("starting `syncscan run` ({}): {e}", syncscan_exe().display()))?;
    let (stop, scans, sender_cpu) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
        Arc::new(AtomicU64::new(0)),
    );
    let send = {
        let (ports, stop, scans, cpu) = (ports.clone(), stop.clone(), scans.clone(), sender_cpu.clone());
        std::thread::spawn(move || sender(ports, stop, scans, cpu))
    };
    let measured = measure(n, window, WARMUP, prefix, child.id(), (&sender_cpu, &scans), &mut child);
    let out = child.wait_with_output();
    stop.store(true, Ordering::Relaxed);
    let send_result = send.join().map_err(|_| "the packet sender panicked")?;
    let m = measured?;
    send_result?;
    let out = out?;
    if !out.status.success() {
        let log = std::fs::read_to_string(dir.join("run.log")).unwrap_or_default();
        let lines: Vec<&str> = log.lines().collect();
        let tail = lines[lines.len().saturating_sub(15)..].join("\n");
        return Err(format!("`syncscan run` failed ({}):\n{tail}", out.status).into());
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&out.stdout).map_err(|e| format!("the run's summary is not JSON: {e}"))?;
    let lidar = |name: &str| name.starts_with("lidar");
    let streams = summary["streams"].as_array().cloned().unwrap_or_default();
    let mut fifo_drops = 0;
    let mut published = 0;
    for s in streams.iter().filter(|s| s["stream"].as_str().is_some_and(lidar)) {
        fifo_drops += s["fifo_drops"].as_u64().unwrap_or(0);
        published += s["entries"].as_u64().unwrap_or(0);
    }
    let fuse = fuse_p99(&summary);
    let points = m.scans_published * (BEAMS * COLUMNS) as u64;
    Ok(Row {
        lidars: n,
        points_per_s: points as f64 / m.wall_s,
        cpu_percent: m.cpu_ns as f64 / (m.wall_s * 1e9) * 100.0,
        cpu_ns_per_point: if points > 0 {
            m.cpu_ns as f64 / points as f64
        } else {
            0.0
        },
        fifo_drops,
        fuse_latency_p99_ms: fuse,
        scans_sent: scans.load(Ordering::Relaxed),
        scans_published: published,
        window_scans_sent: m.scans_sent,
        window_scans_published: m.scans_published,
        window_s: m.wall_s,
    })
}

/// The worst lidar's p99 scan-to-mesh lag from a run summary: `apps.surface.mesh_lag_by_stream`
/// is keyed by the range stream's name, which is the sensor name (`lidar0`) or the run's topic
/// (`<pipeline>.lidar0`), so the last dot-separated part is matched.
fn fuse_p99(summary: &serde_json::Value) -> Option<f64> {
    summary["apps"]["surface"]["mesh_lag_by_stream"]
        .as_object()
        .and_then(|m| {
            m.iter()
                .filter(|(k, _)| k.rsplit('.').next().is_some_and(|s| s.starts_with("lidar")))
                .filter_map(|(_, v)| v["p99_ms"].as_f64())
                .reduce(f64::max)
        })
}

/// What [`measure`] saw in the window.
struct Window {
    /// CPU ns of the run's processes and the packet sender.
    cpu_ns: u64,
    /// Scans the bridge published (the lidar segments' write counters).
    scans_published: u64,
    /// Complete scans the sender sent.
    scans_sent: u64,
    /// Wall seconds.
    wall_s: f64,
}

/// Waits for the run's lidar segments, then the warm-up, and measures the window.
fn measure(
    n: usize,
    window: f64,
    warmup: f64,
    prefix: &str,
    run_pid: u32,
    (sender_cpu, scans): (&AtomicU64, &AtomicU64),
    child: &mut std::process::Child,
) -> Res<Window> {
    let topics: Vec<String> = (0..n).map(|i| format!("{prefix}.lidar{i}")).collect();
    let t = Instant::now();
    while topics.iter().any(|t| syncscan_shm::admin::inspect(t).is_err()) {
        if let Some(st) = child.try_wait()? {
            return Err(format!("`syncscan run` exited during start-up ({st})").into());
        }
        if t.elapsed() > Duration::from_secs(60) {
            return Err("the lidar topics did not appear within 60 s".into());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_secs_f64(warmup));
    let (c0, s0, w0, n0, t0) = (
        tree_cpu_ns(run_pid),
        sender_cpu.load(Ordering::Relaxed),
        written(&topics),
        scans.load(Ordering::Relaxed),
        Instant::now(),
    );
    std::thread::sleep(Duration::from_secs_f64(window));
    let (c1, s1, w1, n1, wall) = (
        tree_cpu_ns(run_pid),
        sender_cpu.load(Ordering::Relaxed),
        written(&topics),
        scans.load(Ordering::Relaxed),
        t0.elapsed(),
    );
    Ok(Window {
        cpu_ns: c1.saturating_sub(c0) + s1.saturating_sub(s0),
        scans_published: w1.saturating_sub(w0),
        scans_sent: n1.saturating_sub(n0),
        wall_s: wall.as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_sensors::decode::ouster::{OusterMeta, Packet, ScanBatcher};

    #[test]
    fn the_simulated_packets_decode_into_full_scans_of_the_os1_64_geometry() {
        let meta = OusterMeta::from_json(&metadata_json()).unwrap();
        assert_eq!((meta.pixels_per_column, meta.columns_per_frame), (BEAMS, COLUMNS));
        assert_eq!(meta.packet_size(), PACKET_BYTES);
        let mut batcher = ScanBatcher::new(meta.clone());
        let mut scans = Vec::new();
        let mut tpl = scan_template(0);
        for frame in 0..3u64 {
            for (p, b) in tpl.iter_mut().enumerate() {
                stamp_packet(b, frame, p, 1_000_000_000);
                assert!(Packet::parse(b, &meta).is_ok());
                if let Some(s) = batcher.push(b, None).unwrap() {
                    scans.push(s);
                }
            }
        }
        scans.extend(batcher.finish());
        assert_eq!(scans.len(), 3);
        for (f, s) in scans.iter().enumerate() {
            assert_eq!((s.frame_id as usize, s.beams, s.columns), (f, BEAMS, COLUMNS));
            assert!(s.complete());
            assert_eq!(s.valid(), BEAMS * COLUMNS);
            assert!(
                s.range.iter().all(|&r| (1_400..=6_000_000).contains(&r)),
                "ranges in mm"
            );
        }
        // Column timestamps advance by 100 ms per scan.
        assert_eq!(scans[1].timestamp[0] - scans[0].timestamp[0], 100_000_000);
    }

    #[test]
    fn the_pipeline_file_names_every_lidar_camera_and_input() {
        let toml = pipeline_toml(2, "p", &[7000, 7001], Path::new("/tmp/m.json"), 10.0, 3.0);
        for want in [
            "name = \"lidar0\"",
            "name = \"lidar1\"",
            "bind = \"127.0.0.1:7001\"",
            "name = \"cam1\"",
            "{ topic = \"lidar1\", pattern = \"fifo\" }",
            "{ topic = \"cam0\", pattern = \"latest\" }",
            "prefix = \"p\"",
        ] {
            assert!(toml.contains(want), "{want} missing from\n{toml}");
        }
    }

    #[test]
    fn the_cpu_of_this_process_tree_is_counted() {
        // Burn 300 ms of this thread's CPU time (not wall time: the machine may be loaded); the
        // process's figure, in clock ticks, includes it.
        let t0 = crate::ctl::thread_cpu_ns();
        let mut x = 0u64;
        while crate::ctl::thread_cpu_ns() - t0 < 300_000_000 {
            x = std::hint::black_box(x.wrapping_add(1));
        }
        assert!(tree_cpu_ns(std::process::id()) >= 250_000_000);
        assert_eq!(tree_cpu_ns(u32::MAX), 0);
    }

    #[test]
    fn the_fuse_latency_is_read_from_the_summary_by_sensor_or_topic_name() {
        let summary = |keys: [&str; 3]| {
            serde_json::json!({"apps": {"surface": {"mesh_lag_by_stream": {
                keys[0]: {"p99_ms": 12.5}, keys[1]: {"p99_ms": 40.0}, keys[2]: {"p99_ms": 99.0},
            }}}})
        };
        assert_eq!(fuse_p99(&summary(["lidar0", "lidar1", "tracker"])), Some(40.0));
        assert_eq!(
            fuse_p99(&summary([
                "bench-scale-2.lidar0",
                "bench-scale-2.lidar1",
                "bench-scale-2.cam0"
            ])),
            Some(40.0)
        );
        assert_eq!(fuse_p99(&serde_json::json!({"apps": {}})), None);
    }

    #[test]
    fn a_count_is_sustained_when_the_window_lost_nothing() {
        let row = |drops, sent, published| Row {
            lidars: 2,
            points_per_s: 0.0,
            cpu_percent: 0.0,
            cpu_ns_per_point: 0.0,
            fifo_drops: drops,
            fuse_latency_p99_ms: None,
            // Scans sent before the bridge listened make the whole-run counts differ.
            scans_sent: 500,
            scans_published: 420,
            window_scans_sent: sent,
            window_scans_published: published,
            window_s: 10.0,
        };
        assert!(sustained(&row(0, 200, 200)));
        assert!(sustained(&row(0, 200, 198)));
        assert!(!sustained(&row(0, 200, 197)));
        assert!(!sustained(&row(1, 200, 200)));
    }

    #[test]
    fn arguments_are_checked() {
        let args = |a: &[&str]| a.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
        assert!(run(&args(&["--lidars", "0"])).is_err());
        assert!(run(&args(&["--lidars", "1,x"])).is_err());
        assert!(run(&args(&["--seconds", "0.1"])).is_err());
        assert!(run(&args(&["--bogus"])).is_err());
    }
}
