//! The CPU cost of the live `sick_cola` driver at an LMS511's 100 Hz: a fake scanner on TCP
//! loopback answers the session and streams the real LMS111 session's scans (541 values,
//! `tests/data/sick/`) again and again, one every 10 ms (each round moves the scan and
//! telegram counters and the scanner clock on, as the scanner would), to a protocol bridge
//! hosting the driver into a shared-memory Multi-Buffer. Prints one JSON line: scans sent,
//! entries published, rejected, lost and the CPU of the driver's thread.
//!
//! ```sh
//! cargo run --release -p syncscan-sensors --example sick_cola_live_load -- [SECONDS] [a|b]
//! ```

use std::io::{Read, Write};
use std::net::TcpListener;
use std::time::{Duration, Instant};

use syncscan_sensors::bridge::{ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::decode::sick_cola::{decode_stream, encode_scan, frame, ColaDecoder, Encoding, Event};
use syncscan_sensors::sim::Pace;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(10.0);
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        return Err(format!("SECONDS {seconds} must be in (0, 3600]").into());
    }
    let (cola, encoding) = match args.next().as_deref() {
        None | Some("b") => ("b", Encoding::ColaB),
        Some("a") => ("a", Encoding::ColaA),
        Some(other) => return Err(format!("CoLa dialect {other:?}: expected a or b").into()),
    };
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/data/sick/20210302_lms111.pcapng.json.device_to_host.cola_b.bin"
    );
    let mut scans = decode_stream(&std::fs::read(path)?).scans;
    scans.dedup_by_key(|s| s.scan_counter);
    let listener = TcpListener::bind("127.0.0.1:0")?;
    let addr = listener.local_addr()?;

    let mut bridge = ProtocolBridge::new();
    let params = serde_json::json!({
        "connect": addr.to_string(), "cola": cola, "name": "lms",
        "values": 541, "angle_start_deg": -45.0, "step_deg": 0.5, "rate_hz": 100.0,
    });
    bridge.add_from_registry("sick_cola", &params, None)?;
    let cfg = RunConfig {
        pace: Pace::real_time_now(),
        duration_ns: ((seconds + 0.5) * 1e9) as i64,
        warmup_ns: 0,
        sink: SinkConfig::Shm {
            prefix: format!("sick-cola-load-{}", std::process::id()),
            slots: 8,
        },
    };
    let run = std::thread::spawn(move || bridge.run(&cfg));

    let (mut conn, _) = listener.accept()?;
    conn.set_read_timeout(Some(Duration::from_secs(5)))?;
    let mut d = ColaDecoder::new();
    let mut buf = [0u8; 4096];
    let mut streaming = false;
    while !streaming {
        let n = conn.read(&mut buf)?;
        if n == 0 {
            return Err("the driver closed the connection during the session".into());
        }
        d.push(&buf[..n]);
        while let Some(Ok(Event::Telegram(t))) = d.next_event() {
            let kind = match t.kind {
                "sMN" => "sAN",
                "sWN" => "sWA",
                "sEN" => "sEA",
                _ => "sRA",
            };
            let reply = format!("{kind} {}", t.name);
            streaming |= t.kind == "sEN";
            let mut payload = reply.into_bytes();
            if encoding == Encoding::ColaB {
                payload.extend_from_slice(b" \x01");
            } else {
                payload.extend_from_slice(b" 1");
            }
            conn.write_all(&frame(encoding, &payload))?;
        }
    }
    let start = Instant::now();
    let mut sent = 0u64;
    let n = scans.len() as u64;
    while start.elapsed().as_secs_f64() + 0.1 < seconds {
        let round = sent / n;
        let mut s = scans[(sent % n) as usize].clone();
        let k = sent as u32;
        s.scan_counter = s.scan_counter.wrapping_add((round * n) as u16);
        s.telegram_counter = s.telegram_counter.wrapping_add((round * n) as u16);
        let t0 = scans[0].time_since_startup_us;
        let tx_delay = s.time_of_transmission_us.wrapping_sub(s.time_since_startup_us);
        s.time_since_startup_us = t0.wrapping_add(k.wrapping_mul(10_000));
        s.time_of_transmission_us = s.time_since_startup_us.wrapping_add(tx_delay);
        let due = start + Duration::from_millis(10 * sent);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        conn.write_all(&encode_scan(&s, encoding, "sSN"))?;
        sent += 1;
    }
    let r = run.join().map_err(|_| "bridge thread panicked")??.remove(0);
    println!(
        "{}",
        serde_json::json!({
            "cola": cola,
            "scans_sent": sent,
            "entries": r.entries,
            "rejected": r.rejected,
            "rate_hz": (r.rate_hz * 1000.0).round() / 1000.0,
            "cpu_percent": (r.cpu_percent * 100.0).round() / 100.0,
            "cpu_us_per_scan": (r.cpu_ns as f64 / 1e3 / r.entries.max(1) as f64 * 10.0).round() / 10.0,
        })
    );
    Ok(())
}
