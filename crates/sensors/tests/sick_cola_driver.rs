//! The `sick_cola` driver against a fake scanner: a TCP server on 127.0.0.1 that answers the
//! session's commands (CoLa-B or CoLa-A) and streams the real LMS111 session's scans, drops the
//! connection once in the middle of a telegram and skips the scans of its outage; the driver
//! reconnects, and every scan is accounted for (published, duplicate or counted lost). Also
//! the replay of the session's bytes through the protocol bridge, stamps included.

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use serde_json::json;
use syncscan_core::wire::{decode, AlignedBuf, Message, Meta};
use syncscan_core::Clock;
use syncscan_core::{RangeModel, SensorModel, Stamp, SyncKind};
use syncscan_sensors::bridge::drivers::sick_cola::{Params, SickColaDriver};
use syncscan_sensors::bridge::{Driver, ProtocolBridge, RunConfig, SinkConfig};
use syncscan_sensors::decode::sick_cola::{decode_stream, encode_scan, frame, ColaDecoder, Encoding, Event, ScanData};
use syncscan_sensors::sim::Pace;

fn session_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/sick/20210302_lms111.pcapng.json.device_to_host.cola_b.bin")
}

fn scans() -> Vec<ScanData> {
    decode_stream(&std::fs::read(session_path()).unwrap()).scans
}

/// A fake scanner serving `scans` in `encoding` from one shared cursor (as a real scanner
/// streams whatever it scans now): each connection answers the session, then streams from the
/// cursor. The first time the cursor reaches `drop_at` it sends half of that telegram, closes
/// the connection and moves the cursor `outage` scans on.
struct FakeScanner {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    commands: Arc<Mutex<Vec<String>>>,
    connections: Arc<AtomicUsize>,
    thread: Option<JoinHandle<()>>,
}

impl FakeScanner {
    fn start(
        encoding: Encoding,
        scans: Vec<ScanData>,
        drop_at: Option<usize>,
        outage: usize,
        period: Duration,
    ) -> FakeScanner {
        let listener = TcpListener::bind("127.0.0.1:0").unwrap();
        listener.set_nonblocking(true).unwrap();
        let addr = listener.local_addr().unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let commands = Arc::new(Mutex::new(Vec::new()));
        let connections = Arc::new(AtomicUsize::new(0));
        // The scanner clock runs at the fake's pace (the real session's scans are 20 ms apart).
        let t0 = scans[0].time_since_startup_us;
        let telegrams: Vec<(Vec<u8>, u32)> = scans
            .iter()
            .map(|s| {
                let mut s = s.clone();
                let k = (s.time_since_startup_us.wrapping_sub(t0) + 10_000) / 20_000;
                let delay = s.time_of_transmission_us.wrapping_sub(s.time_since_startup_us);
                s.time_since_startup_us = t0.wrapping_add(k * period.as_micros() as u32);
                s.time_of_transmission_us = s.time_since_startup_us.wrapping_add(delay);
                (encode_scan(&s, encoding, "sSN"), k)
            })
            .collect();
        let (stop2, commands2, connections2) = (stop.clone(), commands.clone(), connections.clone());
        let thread = std::thread::spawn(move || {
            let mut cursor = 0usize;
            let mut dropped = false;
            // Scan k is sent at start + k periods (its scanner time), whatever the connections.
            let mut start = None;
            while !stop2.load(Ordering::Relaxed) {
                let conn = match listener.accept() {
                    Ok((c, _)) => c,
                    Err(_) => {
                        std::thread::sleep(Duration::from_millis(5));
                        continue;
                    }
                };
                connections2.fetch_add(1, Ordering::Relaxed);
                serve(
                    conn,
                    encoding,
                    &telegrams,
                    &mut cursor,
                    (drop_at, &mut dropped, outage),
                    (period, &mut start),
                    &stop2,
                    &commands2,
                );
            }
        });
        FakeScanner {
            addr,
            stop,
            commands,
            connections,
            thread: Some(thread),
        }
    }
}

impl Drop for FakeScanner {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn answer(encoding: Encoding, ascii: &str, binary: &[u8]) -> Vec<u8> {
    match encoding {
        Encoding::ColaA => frame(encoding, ascii.as_bytes()),
        Encoding::ColaB => frame(encoding, binary),
    }
}

#[allow(clippy::too_many_arguments)]
fn serve(
    mut conn: TcpStream,
    encoding: Encoding,
    telegrams: &[(Vec<u8>, u32)],
    cursor: &mut usize,
    (drop_at, dropped, outage): (Option<usize>, &mut bool, usize),
    (period, start): (Duration, &mut Option<Instant>),
    stop: &AtomicBool,
    commands: &Mutex<Vec<String>>,
) {
    conn.set_nonblocking(false).unwrap();
    conn.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
    let mut d = ColaDecoder::new();
    let mut buf = [0u8; 4096];
    // The session: answer each command until the scan data subscription.
    let mut streaming = false;
    while !streaming {
        if stop.load(Ordering::Relaxed) {
            return;
        }
        match conn.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => d.push(&buf[..n]),
            Err(_) => continue,
        }
        while let Some(Ok(Event::Telegram(t))) = d.next_event() {
            commands
                .lock()
                .unwrap()
                .push(format!("{} {} {:?}", t.command(), t.encoding, t.args));
            let reply = match (t.kind, t.name) {
                ("sMN", "SetAccessMode") => answer(encoding, "sAN SetAccessMode 1", b"sAN SetAccessMode \x01"),
                ("sWN", "LMDscandatacfg") => answer(encoding, "sWA LMDscandatacfg", b"sWA LMDscandatacfg "),
                ("sMN", "LMCstartmeas") => answer(encoding, "sAN LMCstartmeas 0", b"sAN LMCstartmeas \x00"),
                ("sMN", "Run") => answer(encoding, "sAN Run 1", b"sAN Run \x01"),
                ("sEN", "LMDscandata") => {
                    streaming = true;
                    answer(encoding, "sEA LMDscandata 1", b"sEA LMDscandata \x01")
                }
                _ => answer(encoding, "sFA 5", b"sFA \x00\x05"),
            };
            if conn.write_all(&reply).is_err() {
                return;
            }
        }
    }
    while *cursor < telegrams.len() {
        if stop.load(Ordering::Relaxed) {
            return;
        }
        let (t, k) = &telegrams[*cursor];
        let start = *start.get_or_insert_with(Instant::now);
        if let Some(wait) = (start + period * *k).checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        if drop_at == Some(*cursor) && !*dropped {
            *dropped = true;
            let _ = conn.write_all(&t[..t.len() / 2]);
            *cursor += 1 + outage;
            return; // closes the connection
        }
        if conn.write_all(t).is_err() {
            return;
        }
        *cursor += 1;
    }
    // Everything sent: stay connected (a scanner does) until the test ends.
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn live_params(addr: SocketAddr, cola: &str, layout: bool) -> Params {
    let mut v = json!({
        "connect": addr.to_string(),
        "cola": cola,
        "reconnect_min_ms": 20,
        "reconnect_max_ms": 200,
        "stall_timeout_ms": 1500,
    });
    if layout {
        v["values"] = json!(541);
        v["angle_start_deg"] = json!(-45.0);
        v["step_deg"] = json!(0.5);
    }
    serde_json::from_value(v).unwrap()
}

/// Reads the driver until `done` says every scan is accounted for; returns the published
/// (meta, ranges).
fn drive(d: &mut SickColaDriver, total: u64) -> Vec<(Meta, Vec<f32>)> {
    let stop = Arc::new(AtomicBool::new(false));
    let mut clock = Clock::new(Pace::real_time_now());
    d.bound_run(Stamp(60_000_000_000), &stop);
    d.open(&mut clock).unwrap();
    let mut out = Vec::new();
    let mut buf = AlignedBuf::zeroed(d.max_entry_bytes());
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = d.stats();
        if out.len() as u64 + s.duplicates + s.lost >= total {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "{:?} after {} published",
            d.stats(),
            out.len()
        );
        let Some(r) = d.read(&mut clock).unwrap() else {
            panic!("the driver ended: {:?}, {} published", d.stats(), out.len());
        };
        let stamp = d.stamp(&r).expect("a clock stamper always stamps");
        assert!(stamp <= r.arrival, "a stamp is never after the arrival");
        let meta = Meta {
            sensor_id: 1,
            sequence: out.len() as u64,
            stamp,
            sync: SyncKind::Unsynced,
        };
        let bytes = buf.as_mut_slice();
        let n = d.encode(&meta, bytes).unwrap();
        let (h, m) = decode(&bytes[..n]).unwrap();
        let Message::RangeImage(v) = m else { panic!() };
        assert_eq!((v.nu(), v.nv()), (1, 541));
        out.push((h.meta, v.data().to_vec()));
    }
    out
}

fn expected_ranges(s: &ScanData) -> Vec<f32> {
    let c = s.channel("DIST1").unwrap();
    c.values
        .iter()
        .map(|&v| if v < 16 { f32::NAN } else { f32::from(v) * 1e-3 })
        .collect()
}

fn same(a: &[f32], b: &[f32]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x == y || (x.is_nan() && y.is_nan()))
}

fn reconnects_and_accounts_for_every_scan(cola: &str, encoding: Encoding) {
    let all = scans();
    assert_eq!(all.len(), 175);
    let scanner = FakeScanner::start(encoding, all.clone(), Some(100), 5, Duration::from_millis(2));
    let mut d = SickColaDriver::new(1, live_params(scanner.addr, cola, true)).unwrap();
    let got = drive(&mut d, 175);
    let s = d.stats().clone();
    assert_eq!(s.sessions, 2, "{s:?}");
    assert_eq!(s.disconnects, 1, "{s:?}");
    assert_eq!(scanner.connections.load(Ordering::Relaxed), 2);
    // The real session repeats three telegrams; the cut one and the five of the outage are lost.
    assert_eq!(s.duplicates, 3, "{s:?}");
    assert_eq!(s.lost, 6, "{s:?}");
    assert_eq!(got.len(), 175 - 3 - 6);
    assert_eq!(got.len() as u64 + s.duplicates + s.lost, 175);
    assert_eq!(d.rejected(), 0);
    // Each published image is its scan, in order, with the distances of the telegram.
    let mut k = 0;
    let mut last = None;
    let mut device_ms = Vec::new();
    for (meta, ranges) in &got {
        while !same(ranges, &expected_ranges(&all[k])) || last == Some(all[k].scan_counter) {
            k += 1;
            assert!(k < all.len(), "an image that is no scan of the session");
        }
        last = Some(all[k].scan_counter);
        // The fake's scanner clock: 2 ms per scan of the session's 20 ms.
        device_ms.push(
            f64::from((all[k].time_since_startup_us.wrapping_sub(all[0].time_since_startup_us) + 10_000) / 20_000)
                * 2.0,
        );
        assert!(meta.stamp.0 > 0);
    }
    // Once the clock estimator has data, stamps follow the scanner's clock (the outage and the
    // reconnection included), not the arrivals.
    // (The first tens of scans, a start-up backlog on a loaded machine, settle the estimator.)
    let (a, b) = (60, got.len() - 1);
    let stamped_ms = (got[b].0.stamp.0 - got[a].0.stamp.0) as f64 / 1e6;
    let device = device_ms[b] - device_ms[a];
    assert!(
        (stamped_ms - device).abs() < 5.0,
        "stamps span {stamped_ms} ms, the scanner clock {device} ms"
    );
    // The session the scanner saw, twice.
    let cmds = scanner.commands.lock().unwrap().clone();
    let names: Vec<&str> = cmds.iter().map(|c| c.split(" CoLa").next().unwrap()).collect();
    let one = [
        "sMN SetAccessMode",
        "sWN LMDscandatacfg",
        "sMN LMCstartmeas",
        "sMN Run",
        "sEN LMDscandata",
    ];
    assert_eq!(names, [one, one].concat(), "{cmds:?}");
}

#[test]
fn cola_b_driver_reconnects_and_accounts_for_every_scan() {
    reconnects_and_accounts_for_every_scan("b", Encoding::ColaB);
}

#[test]
fn cola_a_driver_reconnects_and_accounts_for_every_scan() {
    reconnects_and_accounts_for_every_scan("a", Encoding::ColaA);
}

#[test]
fn the_image_layout_comes_from_the_first_scan() {
    let all = scans();
    let scanner = FakeScanner::start(Encoding::ColaB, all, None, 0, Duration::from_millis(5));
    let mut d = SickColaDriver::new(3, live_params(scanner.addr, "b", false)).unwrap();
    let info = d.describe();
    let SensorModel::Range { nu, nv, model } = &info.model else {
        panic!()
    };
    assert_eq!((*nu, *nv), (1, 541));
    assert_eq!(
        model,
        &RangeModel::Polar {
            angle0: (-45f64).to_radians(),
            step: 0.5f64.to_radians()
        }
    );
    // The probe was one connection; the run is another and publishes.
    let stop = Arc::new(AtomicBool::new(false));
    let mut clock = Clock::new(Pace::real_time_now());
    d.bound_run(Stamp(30_000_000_000), &stop);
    assert!(d.read(&mut clock).unwrap().is_some());
    assert_eq!(scanner.connections.load(Ordering::Relaxed), 2);
    assert_eq!(d.stats().sessions, 1);
}

#[test]
fn a_refused_command_and_a_dead_address_are_retried_and_counted() {
    // A server that answers everything with an error.
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    listener.set_nonblocking(true).unwrap();
    let t = std::thread::spawn(move || {
        while !stop2.load(Ordering::Relaxed) {
            if let Ok((mut c, _)) = listener.accept() {
                c.set_nonblocking(false).unwrap();
                let mut b = [0u8; 256];
                if c.read(&mut b).is_ok() {
                    let _ = c.write_all(&frame(Encoding::ColaB, b"sFA \x00\x0a"));
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    });
    let mut d = SickColaDriver::new(1, live_params(addr, "b", true)).unwrap();
    let run_stop = Arc::new(AtomicBool::new(false));
    let mut clock = Clock::new(Pace::real_time_now());
    d.bound_run(Stamp(1_500_000_000), &run_stop);
    assert!(d.read(&mut clock).unwrap().is_none(), "the run ends at its end time");
    assert!(d.stats().failed_attempts >= 2, "{:?}", d.stats());
    assert_eq!(d.stats().sessions, 0);
    stop.store(true, Ordering::Relaxed);
    t.join().unwrap();
    // Nothing listening at all: creation without a layout fails naming the address.
    let dead = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap();
    let e = SickColaDriver::new(1, live_params(dead, "b", false)).err().unwrap();
    assert!(e.to_string().contains(&dead.to_string()), "{e}");
}

#[test]
fn replay_of_the_session_bytes_publishes_every_distinct_scan_stamped_by_the_scanner_clock() {
    let all = scans();
    let mut b = ProtocolBridge::new();
    b.add_from_registry(
        "sick_cola",
        &json!({"capture": session_path().to_str().unwrap(), "replay": "fast"}),
        None,
    )
    .unwrap();
    let cfg = RunConfig {
        pace: Pace::Virtual,
        duration_ns: 3_600_000_000_000,
        warmup_ns: 0,
        sink: SinkConfig::Memory { keep: 200 },
    };
    let r = b.run(&cfg).unwrap().remove(0);
    assert_eq!(r.entries, 172, "175 scans, three of them repeated");
    assert_eq!(r.rejected, 0);
    let mut distinct: Vec<&ScanData> = Vec::new();
    for s in &all {
        if distinct.last().is_none_or(|p| p.scan_counter != s.scan_counter) {
            distinct.push(s);
        }
    }
    assert_eq!(distinct.len(), 172);
    let first = &r.kept[0];
    let (h0, _) = decode(first.as_slice()).unwrap();
    for (k, (e, s)) in r.kept.iter().zip(&distinct).enumerate() {
        let (h, m) = decode(e.as_slice()).unwrap();
        let Message::RangeImage(v) = m else { panic!() };
        assert!(same(v.data(), &expected_ranges(s)), "entry {k}");
        // Replayed by the scanner's transmission times, the estimator is exact: stamps are the
        // scans' starts on the scanner clock (µs), relative to the first.
        let want_us = i64::from(s.time_since_startup_us.wrapping_sub(distinct[0].time_since_startup_us));
        let got_ns = h.meta.stamp.0 - h0.meta.stamp.0;
        assert!(
            (got_ns - want_us * 1000).abs() <= 1000,
            "entry {k}: {got_ns} ns vs {want_us} us"
        );
    }
}

#[test]
fn bad_configurations_name_what_is_wrong() {
    let err = |v: serde_json::Value| match syncscan_sensors::bridge::drivers::create(
        "sick_cola",
        &syncscan_sensors::bridge::DriverArgs {
            id: 1,
            params: &v,
            world: None,
            prefix: None,
        },
    ) {
        Ok(_) => panic!("{v} accepted"),
        Err(e) => e.to_string(),
    };
    assert!(err(json!({})).contains("connect"));
    assert!(err(json!({"connect": "x", "capture": "y"})).contains("not both"));
    assert!(err(json!({"capture": "/nonexistent/sick.bin"})).contains("/nonexistent/sick.bin"));
    assert!(err(json!({"connect": "127.0.0.1", "values": 5})).contains("or none"));
    assert!(err(json!({"connect": "127.0.0.1", "cola": "c"})).contains("unknown variant"));
    assert!(err(json!({"connect": "127.0.0.1", "colour": 1})).contains("colour"));
}
