//! The CPU cost of the live `ouster` driver at the sensor's real rate: the OS-1-32-G capture's
//! 64 lidar packets are sent over UDP loopback again and again with their original spacing
//! (one 32 x 1024 scan per 100 ms, 10 Hz; each round moves the column timestamps on by 100 ms
//! and the frame id by one, as the sensor would), to a protocol bridge hosting the driver into a
//! shared-memory Multi-Buffer. Prints one JSON line: scans sent, entries published, rejected
//! datagrams, the published rate and the CPU of the driver's thread.
//!
//! ```sh
//! cargo run --release -p syncscan-sensors --example ouster_live_load -- [SECONDS] [DATA_DIR]
//! ```
//! Without `DATA_DIR` the capture comes from the repository's `tests/data`, else from
//! `$SYNCSCAN_TEST_DATA` (with `DATA_DIR`: `DATA_DIR/lidar/...`).

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use syncscan_sensors::bridge::{ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::decode::capture::read_capture;
use syncscan_sensors::decode::ouster::{OusterMeta, Profile};
use syncscan_sensors::sim::Pace;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        return Err(format!("SECONDS {seconds} must be in (0, 3600]").into());
    }
    let rel = "lidar/OS-1-32-G_v2.1.1_1024x10";
    let (meta_path, pcap_path) = match args.next() {
        Some(dir) => (format!("{dir}/{rel}.json").into(), format!("{dir}/{rel}.pcap").into()),
        None => (
            syncscan_testdata::locate(&format!("{rel}.json"))?,
            syncscan_testdata::locate(&format!("{rel}.pcap"))?,
        ),
    };
    let (meta_path, pcap_path): (std::path::PathBuf, std::path::PathBuf) = (meta_path, pcap_path);
    let meta = OusterMeta::from_json(&std::fs::read_to_string(&meta_path)?)?;
    if meta.profile != Profile::Legacy {
        return Err("this load test rewrites legacy-profile packets only".into());
    }
    let (datagrams, _) = read_capture(&std::fs::read(&pcap_path)?)?;
    let packets: Vec<(i64, Vec<u8>)> = datagrams
        .into_iter()
        .filter(|d| d.dst_port() == Some(meta.udp_port_lidar))
        .map(|d| (d.capture_time_ns.unwrap_or(0), d.payload))
        .collect();
    let t0 = packets.first().ok_or("no lidar packets")?.0;
    let column = meta.packet_size() / meta.columns_per_packet;

    let mut bridge = ProtocolBridge::new();
    let params = serde_json::json!({"bind": "127.0.0.1:0", "metadata": meta_path, "name": "lidar"});
    bridge.add_from_registry("ouster", &params, None)?;
    let addr = bridge.local_addrs()[0].1.ok_or("no bound address")?;
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns: ((seconds + 0.5) * 1e9) as i64,
        warmup_ns: 0,
        sink: SinkConfig::Shm {
            prefix: format!("ouster-load-{}", std::process::id()),
            slots: 8,
        },
    };
    let run = std::thread::spawn(move || bridge.run(&cfg));
    std::thread::sleep(Duration::from_millis(200));

    let tx = UdpSocket::bind("127.0.0.1:0")?;
    let start = Instant::now();
    let mut scans = 0u64;
    while start.elapsed().as_secs_f64() + 0.1 < seconds {
        let round = start + Duration::from_millis(100 * scans);
        for (t, p) in &packets {
            let mut p = p.clone();
            for c in 0..meta.columns_per_packet {
                let o = c * column;
                let ts = u64::from_le_bytes(p[o..o + 8].try_into()?) + scans * 100_000_000;
                p[o..o + 8].copy_from_slice(&ts.to_le_bytes());
                let fid = u16::from_le_bytes([p[o + 10], p[o + 11]]).wrapping_add(scans as u16);
                p[o + 10..o + 12].copy_from_slice(&fid.to_le_bytes());
            }
            let due = round + Duration::from_nanos((t - t0).max(0) as u64);
            if let Some(wait) = due.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            tx.send_to(&p, addr)?;
        }
        scans += 1;
    }
    let r = run.join().map_err(|_| "bridge thread panicked")??.remove(0);
    println!(
        "{}",
        serde_json::json!({
            "scans_sent": scans,
            "entries": r.entries,
            "rejected": r.rejected,
            "rate_hz": (r.rate_hz * 1000.0).round() / 1000.0,
            "cpu_percent": (r.cpu_percent * 100.0).round() / 100.0,
            "cpu_ms_per_scan": (r.cpu_ns as f64 / 1e6 / r.entries.max(1) as f64 * 1000.0).round() / 1000.0,
        })
    );
    Ok(())
}
