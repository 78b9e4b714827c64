//! `syncscan bench remote`: latency and throughput of a remote channel, `bridge out` ->
//! `bridge in` on TCP loopback, next to raw Zenoh publish/subscribe between two processes, in
//! the same run.
//!
//! # What is measured
//! - **syncscan**: this process writes wire messages (`Bytes` with `payload_bytes` of payload)
//!   into the Multi-Buffer `bench-src-<pid>`; a child process runs `bridge out` on it, another
//!   runs `bridge in` into `bench-dst-<pid>`, and a fifo reader thread in this process reads
//!   them. Path: shared memory -> Zenoh TCP -> shared memory, three processes.
//! - **zenoh**: this process puts the same encoded messages with a raw Zenoh publisher (same
//!   QoS as a fifo topic: reliable, congestion control `Block`); a child process subscribes
//!   and reads the stamp from the first bytes it receives, without copying the payload.
//!
//! Latency is one-way, the receive instant minus the stamp written at send time (both
//! `CLOCK_REALTIME` on the same machine), for messages sent at a fixed pace. Throughput is
//! measured at the receiver over a burst: `(n - 1) * payload_bytes / (t_last - t_first)`; the
//! syncscan producer keeps at most half a ring in flight (a real sensor has a rate; the bridge
//! must not be measured losing entries), raw Zenoh is paced by its own back-pressure.
//!
//! Child processes are this binary with `remote --role ...`; each exits when its standard input
//! closes, so nothing outlives the benchmark.

use std::error::Error;
use std::io::{BufRead, BufReader, Read, Write};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use syncscan_core::wire::{self, AlignedBuf, Message, Meta};
use syncscan_core::{Stamp, SyncKind};
use syncscan_net::{BridgeInOptions, BridgeOutOptions, NetConfig, Qos, TopicSpec};
use syncscan_shm::{FifoOptions, FifoReader, WriterOptions};
use zenoh::qos::{CongestionControl, Priority, Reliability};
use zenoh::Wait;

type Res<T> = Result<T, Box<dyn Error + Send + Sync>>;

/// The payload sizes of the benchmark: a small message and a 640 x 528 f32 range image.
pub const SIZES: [usize; 2] = [16, 1_351_680];
const WATCHDOG: Duration = Duration::from_secs(120);

/// Marks a message's phase in the wire header's sensor id.
const PROBE: u32 = 0;
const LATENCY: u32 = 1;
const THROUGHPUT: u32 = 2;

/// One row of `--json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// `syncscan` or `zenoh`.
    #[serde(rename = "impl")]
    pub imp: String,
    /// Payload bytes per message.
    pub payload_bytes: usize,
    /// Median one-way latency, ns.
    pub p50_ns: u64,
    /// 99th percentile one-way latency, ns.
    pub p99_ns: u64,
    /// Payload bytes per second at the receiver.
    pub throughput_bytes_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct Plan {
    lat_count: usize,
    lat_interval: Duration,
    thr_count: usize,
}

fn plan(size: usize, quick: bool) -> Plan {
    let div = if quick { 5 } else { 1 };
    if size <= 4096 {
        Plan {
            lat_count: 2000 / div,
            lat_interval: Duration::from_millis(1),
            thr_count: 100_000 / div,
        }
    } else {
        Plan {
            lat_count: 300 / div,
            lat_interval: Duration::from_millis(10),
            thr_count: 1000 / div,
        }
    }
}

/// Runs `remote` with the arguments after it.
pub fn run(args: &[String]) -> Res<()> {
    let mut json = false;
    let mut quick = false;
    let mut role: Option<String> = None;
    let mut kv = std::collections::HashMap::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--json" => json = true,
            "--quick" => quick = true,
            "--help" | "-h" => {
                println!(
                    "syncscan bench remote [--json] [--quick]\n\n\
                     Latency p50/p99 and throughput of bridge out -> bridge in on TCP loopback,\n\
                     next to raw Zenoh pub/sub between two processes, for 16 B and 1,351,680 B.\n\
                     --json prints [{{\"impl\", \"payload_bytes\", \"p50_ns\", \"p99_ns\", \"throughput_bytes_s\"}}]."
                );
                return Ok(());
            }
            "--role" => role = it.next().cloned(),
            k if k.starts_with("--") => {
                let v = it.next().ok_or_else(|| format!("{k} needs a value"))?;
                kv.insert(k.trim_start_matches("--").to_owned(), v.clone());
            }
            other => return Err(format!("unexpected argument {other:?}").into()),
        }
    }
    let get = |k: &str| kv.get(k).cloned().ok_or_else(|| format!("--{k} is required"));
    match role.as_deref() {
        None => coordinate(json, quick),
        Some("bridge-out") => role_bridge_out(&get("endpoint")?, &get("topic")?),
        Some("bridge-in") => role_bridge_in(&get("endpoint")?, &get("topic")?, &get("prefix")?),
        Some("zenoh-sub") => role_zenoh_sub(
            &get("endpoint")?,
            &get("key")?,
            get("lat")?.parse()?,
            get("thr")?.parse()?,
        ),
        Some(r) => Err(format!("unknown role {r}").into()),
    }
}

fn coordinate(json: bool, quick: bool) -> Res<()> {
    let mut rows = Vec::new();
    for size in SIZES {
        let p = plan(size, quick);
        rows.push(bench_syncscan(size, p)?);
        rows.push(bench_zenoh(size, p)?);
    }
    if json {
        println!("{}", serde_json::to_string(&rows)?);
        return Ok(());
    }
    println!(
        "{:<9} {:>10} {:>12} {:>12} {:>16}",
        "impl", "payload_B", "p50_us", "p99_us", "throughput_MB/s"
    );
    for r in &rows {
        println!(
            "{:<9} {:>10} {:>12.1} {:>12.1} {:>16.1}",
            r.imp,
            r.payload_bytes,
            r.p50_ns as f64 / 1e3,
            r.p99_ns as f64 / 1e3,
            r.throughput_bytes_s / 1e6
        );
    }
    for pair in rows.chunks(2) {
        let (s, z) = (&pair[0], &pair[1]);
        println!(
            "{} B: latency p50 {:.2}x, p99 {:.2}x raw zenoh; throughput {:.2}x raw zenoh",
            s.payload_bytes,
            s.p50_ns as f64 / z.p50_ns.max(1) as f64,
            s.p99_ns as f64 / z.p99_ns.max(1) as f64,
            s.throughput_bytes_s / z.throughput_bytes_s.max(1.0)
        );
    }
    println!(
        "machine: {} cores; zenoh 1.10 over tcp/127.0.0.1; payloads in syncscan wire `Bytes` messages",
        cores()
    );
    Ok(())
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

fn now_ns() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64)
}

fn free_port() -> Res<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn meta(phase: u32, seq: u64) -> Meta {
    Meta {
        sensor_id: phase,
        sequence: seq,
        stamp: Stamp::from_nanos(now_ns()),
        sync: SyncKind::Unsynced,
    }
}

/// A child process that exits when its standard input closes.
struct ChildProc(Child);

impl ChildProc {
    fn spawn(args: &[&str]) -> Res<ChildProc> {
        let exe = std::env::current_exe()?;
        let child = Command::new(exe)
            .arg("remote")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()?;
        Ok(ChildProc(child))
    }

    /// Reads one line of the child's standard output.
    fn line(&mut self) -> Res<String> {
        let out = self.0.stdout.as_mut().ok_or("child stdout")?;
        let mut r = BufReader::new(out);
        let mut s = String::new();
        r.read_line(&mut s)?;
        Ok(s)
    }
}

impl Drop for ChildProc {
    fn drop(&mut self) {
        drop(self.0.stdin.take());
        let deadline = Instant::now() + Duration::from_secs(5);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.0.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wait_stdin_eof() {
    let mut sink = [0u8; 64];
    let mut stdin = std::io::stdin();
    while matches!(stdin.read(&mut sink), Ok(n) if n > 0) {}
}

fn role_bridge_out(endpoint: &str, topic: &str) -> Res<()> {
    let out = BridgeOutOptions::new(
        NetConfig::new().listen(endpoint),
        vec![TopicSpec::new(topic, Qos::Fifo)?],
    )
    .start()?;
    wait_stdin_eof();
    out.shutdown();
    Ok(())
}

fn role_bridge_in(endpoint: &str, topic: &str, prefix: &str) -> Res<()> {
    let b = BridgeInOptions::new(
        NetConfig::new().connect(endpoint),
        vec![TopicSpec::new(topic, Qos::Fifo)?],
    )
    .local_prefix(prefix)
    .start()?;
    wait_stdin_eof();
    b.shutdown();
    Ok(())
}

/// Per received message: phase, receive instant minus stamp, receive instant.
#[derive(Default)]
struct Records {
    lat: Vec<u64>,
    thr_first: Option<i64>,
    thr_last: i64,
    thr_n: usize,
    probes: usize,
}

impl Records {
    fn add(&mut self, phase: u32, stamp: i64) {
        let now = now_ns();
        match phase {
            LATENCY => self.lat.push((now - stamp).max(0) as u64),
            THROUGHPUT => {
                self.thr_first.get_or_insert(now);
                self.thr_last = now;
                self.thr_n += 1;
            }
            _ => self.probes += 1,
        }
    }

    fn done(&self, p: &Plan) -> bool {
        self.lat.len() >= p.lat_count && self.thr_n >= p.thr_count
    }

    fn row(mut self, imp: &str, size: usize) -> Row {
        self.lat.sort_unstable();
        let pct = |q: usize| self.lat.get(self.lat.len() * q / 100).copied().unwrap_or(0);
        let span = (self.thr_last - self.thr_first.unwrap_or(self.thr_last)).max(1) as f64 / 1e9;
        Row {
            imp: imp.into(),
            payload_bytes: size,
            p50_ns: pct(50),
            p99_ns: pct(99),
            throughput_bytes_s: self.thr_n.saturating_sub(1) as f64 * size as f64 / span,
        }
    }
}

fn bench_syncscan(size: usize, p: Plan) -> Res<Row> {
    let pid = std::process::id();
    let src = format!("bench-src-{pid}-{size}");
    let msg_len = wire::HEADER_LEN + size.div_ceil(8) * 8;
    let slots: u32 = if size <= 4096 { 1024 } else { 32 };
    let window = u64::from(slots / 2);
    let mut writer = WriterOptions::new(&src).slots(slots).capacity(msg_len).create()?;
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let _out = ChildProc::spawn(&["--role", "bridge-out", "--endpoint", &endpoint, "--topic", &src])?;
    let _in = ChildProc::spawn(&[
        "--role",
        "bridge-in",
        "--endpoint",
        &endpoint,
        "--topic",
        &src,
        "--prefix",
        "bench-dst-",
    ])?;
    let dst_topic = format!("bench-dst-{src}");
    syncscan_shm::wait_for_segment(&dst_topic, WATCHDOG)?;
    let mut reader = FifoReader::open(&dst_topic, FifoOptions::default())?;
    let records = Arc::new(Mutex::new(Records::default()));
    let received = Arc::new(AtomicU64::new(0));
    let stop = Arc::new(AtomicBool::new(false));
    let consumer = {
        let (records, received, stop) = (Arc::clone(&records), Arc::clone(&received), Arc::clone(&stop));
        std::thread::spawn(move || -> Res<()> {
            let deadline = Instant::now() + WATCHDOG;
            while !stop.load(Ordering::Relaxed) && Instant::now() < deadline {
                let Some(e) = reader.next_timeout(Duration::from_millis(50))? else {
                    continue;
                };
                let h = wire::decode_header(e.bytes())?;
                let mut r = records.lock().map_err(|_| "poisoned")?;
                r.add(h.meta.sensor_id, h.meta.stamp.nanos());
                received.fetch_add(u64::from(h.meta.sensor_id != PROBE), Ordering::Relaxed);
                if r.done(&p) {
                    break;
                }
            }
            Ok(())
        })
    };
    let payload = vec![0x5au8; size];
    let mut publish = |phase: u32, seq: u64| -> Res<()> {
        let mut loan = writer.loan()?;
        let n = wire::encode(&Message::Bytes(&payload), &meta(phase, seq), loan.buf_mut())?;
        loan.publish(n, Stamp::from_nanos(0))?;
        Ok(())
    };
    // Probe until the whole path is up.
    let deadline = Instant::now() + WATCHDOG;
    while records.lock().map_err(|_| "poisoned")?.probes == 0 {
        if Instant::now() > deadline {
            return Err("syncscan path never came up".into());
        }
        publish(PROBE, 0)?;
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(200));
    let mut seq = 1;
    for _ in 0..p.lat_count {
        publish(LATENCY, seq)?;
        seq += 1;
        std::thread::sleep(p.lat_interval);
    }
    let base = p.lat_count as u64;
    for i in 0..p.thr_count as u64 {
        while i >= received.load(Ordering::Relaxed).saturating_sub(base) + window {
            if consumer.is_finished() {
                return Err("consumer stopped early".into());
            }
            std::hint::spin_loop();
            std::thread::yield_now();
        }
        publish(THROUGHPUT, seq)?;
        seq += 1;
    }
    let r = consumer.join().map_err(|_| "consumer panicked")?;
    stop.store(true, Ordering::Relaxed);
    r?;
    let recs = std::mem::take(&mut *records.lock().map_err(|_| "poisoned")?);
    if !recs.done(&p) {
        return Err(format!("syncscan: only {} + {} messages arrived", recs.lat.len(), recs.thr_n).into());
    }
    drop(writer);
    Ok(recs.row("syncscan", size))
}

struct Owned(AlignedBuf);

impl AsRef<[u8]> for Owned {
    fn as_ref(&self) -> &[u8] {
        self.0.as_slice()
    }
}

fn bench_zenoh(size: usize, p: Plan) -> Res<Row> {
    let key = format!("bench/raw/{}/{size}", std::process::id());
    let endpoint = format!("tcp/127.0.0.1:{}", free_port()?);
    let session = zenoh::open(NetConfig::new().listen(&endpoint).to_zenoh()?).wait()?;
    let mut sub = ChildProc::spawn(&[
        "--role",
        "zenoh-sub",
        "--endpoint",
        &endpoint,
        "--key",
        &key,
        "--lat",
        &p.lat_count.to_string(),
        "--thr",
        &p.thr_count.to_string(),
    ])?;
    let publisher = session
        .declare_publisher(key.clone())
        .congestion_control(CongestionControl::Block)
        .reliability(Reliability::Reliable)
        .priority(Priority::Data)
        .express(false)
        .wait()?;
    let deadline = Instant::now() + WATCHDOG;
    while !publisher.matching_status().wait()?.matching() {
        if Instant::now() > deadline {
            return Err("raw zenoh subscriber never matched".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    let payload = vec![0x5au8; size];
    let put = |phase: u32, seq: u64| -> Res<()> {
        let buf = wire::encode_to_buf(&Message::Bytes(&payload), &meta(phase, seq))?;
        publisher
            .put(zenoh::bytes::ZBytes::from(bytes::Bytes::from_owner(Owned(buf))))
            .wait()?;
        Ok(())
    };
    let mut seq = 1;
    for _ in 0..p.lat_count {
        put(LATENCY, seq)?;
        seq += 1;
        std::thread::sleep(p.lat_interval);
    }
    for _ in 0..p.thr_count {
        put(THROUGHPUT, seq)?;
        seq += 1;
    }
    let line = sub.line()?;
    let row: Row = serde_json::from_str(line.trim()).map_err(|e| format!("raw zenoh subscriber said {line:?}: {e}"))?;
    drop(publisher);
    let _ = session.close().wait();
    Ok(row)
}

fn role_zenoh_sub(endpoint: &str, key: &str, lat: usize, thr: usize) -> Res<()> {
    let p = Plan {
        lat_count: lat,
        lat_interval: Duration::ZERO,
        thr_count: thr,
    };
    let session = zenoh::open(NetConfig::new().connect(endpoint).to_zenoh()?).wait()?;
    let records = Arc::new(Mutex::new(Records::default()));
    let done = Arc::new(AtomicBool::new(false));
    let (r2, d2) = (Arc::clone(&records), Arc::clone(&done));
    let size = Arc::new(AtomicU64::new(0));
    let s2 = Arc::clone(&size);
    let _sub = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let payload = sample.payload();
            let first = payload.slices().next().unwrap_or(&[]);
            let header = if first.len() >= wire::HEADER_LEN {
                wire::decode_header(&first[..wire::HEADER_LEN]).ok()
            } else {
                let all = payload.to_bytes();
                wire::decode_header(&all[..wire::HEADER_LEN.min(all.len())]).ok()
            };
            let Some(h) = header else { return };
            s2.store(h.payload_len as u64, Ordering::Relaxed);
            let mut r = r2.lock().unwrap_or_else(|e| e.into_inner());
            r.add(h.meta.sensor_id, h.meta.stamp.nanos());
            if r.done(&p) {
                d2.store(true, Ordering::Relaxed);
            }
        })
        .wait()?;
    let deadline = Instant::now() + WATCHDOG;
    while !done.load(Ordering::Relaxed) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(10));
    }
    let recs = std::mem::take(&mut *records.lock().unwrap_or_else(|e| e.into_inner()));
    let row = recs.row("zenoh", size.load(Ordering::Relaxed) as usize);
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", serde_json::to_string(&row)?)?;
    out.flush()?;
    drop(out);
    wait_stdin_eof();
    Ok(())
}
