//! `syncscan bench remote`: latency and throughput of a remote channel, `bridge out` ->
//! `bridge in` on TCP loopback, next to raw Zenoh publish/subscribe between two processes, in
//! the same run.
//!
//! # What is measured
//! - **syncscan**: this process writes wire messages (`Bytes` with `payload_bytes` of payload)
//!   into the Multi-Buffer `bench-src-<pid>-<size>`; a child process runs `bridge out` on it (a
//!   fifo topic: reliable, congestion control `Block`), another runs `bridge in` into
//!   `bench-dst-bench-src-<pid>-<size>`, and a fifo reader thread in this process reads them.
//!   Path: shared memory -> Zenoh TCP loopback -> shared memory, three processes.
//! - **zenoh**: this process puts the same encoded messages with a raw Zenoh publisher (the
//!   QoS of a fifo topic: reliable, congestion control `Block`) over the same TCP loopback
//!   configuration; a child process subscribes and reads the stamp from the message header
//!   without copying the payload.
//! - **shm hop** (extra fields of the syncscan rows): the same messages through one local
//!   Multi-Buffer to a notified fifo reader thread, the "one shared-memory hop" of the target.
//!
//! Both producers take the send stamp (`CLOCK_MONOTONIC`, shared by all processes of the
//! machine) and then write the message once: the syncscan producer into its loaned slot, the
//! Zenoh producer into a reused, pre-faulted buffer that it hands to `put` without a copy.
//! Latency is one-way, the receive instant minus that stamp, for messages sent at a fixed pace.
//! Throughput is sustained, at the receiver, over a burst in which every entry must arrive:
//! `(n - 1) * payload_bytes / (t_last - t_first)`. Raw Zenoh is paced by its own back-pressure;
//! the syncscan producer keeps at most half of its ring in flight end to end (a real
//! sensor has a rate; the bridge must not be measured losing entries) and sleeps, without
//! spinning, until half of that has arrived.
//!
//! # Bounded
//! Every wait has a deadline and fails with an error that names what did not happen, with the
//! bridges' counters. Child processes are this binary with `remote --role ...`; they exit when
//! their standard input closes (so nothing outlives the benchmark, even if it is killed), and
//! are killed if they do not exit within [`EXIT_GRACE`]. The benchmark's segments are removed
//! on every exit path.

use std::error::Error;
use std::io::{BufRead, BufReader, Write};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, AlignedBuf, Message, Meta};
use syncscan_core::{Stamp, SyncKind};
use syncscan_net::{BridgeInOptions, BridgeOutOptions, NetConfig, Qos, TopicSpec};
use syncscan_shm::{FifoOptions, FifoReader, Writer, WriterOptions};
use zenoh::qos::{CongestionControl, Priority, Reliability};
use zenoh::Wait;

type Res<T> = Result<T, Box<dyn Error + Send + Sync>>;

/// The `syncscan-ros` rows (issue 19): the same path with rmw_zenoh's protocol on the wire.
#[path = "remote_ros.rs"]
mod ros;

/// The payload sizes of the benchmark: a small message and a 640 x 528 f32 range image.
pub const SIZES: [usize; 2] = [16, 1_351_680];
/// How long a child may take to come up, and the path to carry its first message.
const START: Duration = Duration::from_secs(30);
/// Slack on top of a phase's expected duration before the phase counts as stuck.
const SLACK: Duration = Duration::from_secs(30);
/// How long a child may take to exit after its standard input closed before it is killed.
const EXIT_GRACE: Duration = Duration::from_secs(3);
/// How long a child may take to answer a request on its standard input.
const ANSWER: Duration = Duration::from_secs(3);

/// Marks a message's phase in the wire header's sensor id.
const PROBE: u32 = 0;
const LATENCY: u32 = 1;
const THROUGHPUT: u32 = 2;

/// One row of `--json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// `syncscan`, `zenoh` or `syncscan-ros`.
    #[serde(rename = "impl")]
    pub imp: String,
    /// Payload bytes per message.
    pub payload_bytes: usize,
    /// Median one-way latency, ns.
    pub p50_ns: u64,
    /// 99th percentile one-way latency, ns.
    pub p99_ns: u64,
    /// Payload bytes per second at the receiver, sustained, every entry received.
    pub throughput_bytes_s: f64,
    /// Median latency of one local shared-memory hop in the same run, ns (syncscan rows).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shm_hop_p50_ns: Option<u64>,
    /// 99th percentile latency of one local shared-memory hop in the same run, ns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shm_hop_p99_ns: Option<u64>,
}

impl Row {
    /// The latency target: at most 1.2 times raw Zenoh plus one shared-memory hop.
    fn latency_target(zenoh_ns: u64, hop_ns: u64) -> u64 {
        zenoh_ns * 6 / 5 + hop_ns
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Plan {
    lat_count: usize,
    lat_interval: Duration,
    thr_count: usize,
    /// Slots of the syncscan buffers.
    slots: u32,
    /// Most syncscan entries in flight end to end during the throughput burst.
    window: u64,
}

fn plan(size: usize, quick: bool) -> Plan {
    let div = if quick { 5 } else { 1 };
    if size <= 4096 {
        Plan {
            lat_count: 2000 / div,
            lat_interval: Duration::from_millis(1),
            thr_count: 100_000 / div,
            slots: 4096,
            window: 2048,
        }
    } else {
        Plan {
            lat_count: 300 / div,
            lat_interval: Duration::from_millis(10),
            thr_count: 1000 / div,
            slots: 32,
            window: 8,
        }
    }
}

const HELP: &str = "syncscan bench remote [--json] [--quick]

Latency p50/p99 and sustained throughput of a fifo topic through bridge out -> bridge in on
TCP loopback (shared memory -> Zenoh -> shared memory, three processes), next to raw Zenoh
publish/subscribe between two processes, for 16 B and 1,351,680 B payloads, in the same run.
Latency is one-way (CLOCK_MONOTONIC stamp in the message); throughput is measured at the
receiver over a burst in which every message must arrive. Targets: syncscan latency at most
1.2x raw Zenoh plus one shared-memory hop (measured too), throughput at least 0.8x raw Zenoh.

  --json   print a list of rows {\"impl\": \"syncscan\"|\"zenoh\"|\"syncscan-ros\", \"payload_bytes\", \"p50_ns\",
           \"p99_ns\", \"throughput_bytes_s\"}; syncscan rows add shm_hop_p50_ns, shm_hop_p99_ns
  --quick  a shorter run (fewer messages, one round)
  --rounds N             rounds, the two sides interleaved; every field is the median over
                         the rounds (default 3; 1 with --quick)
  --size BYTES           only this payload size
  --only syncscan|zenoh|syncscan-ros
                         only one side (for profiling); syncscan-ros rows: the syncscan path
                         through bridge ros out -> bridge ros in (rmw_zenoh's protocol, image
                         entries as sensor_msgs/Image), target 1.1x syncscan's latency and
                         0.9x its throughput";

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
                println!("{HELP}");
                return Ok(());
            }
            "--role" => role = Some(it.next().ok_or("--role needs a value")?.clone()),
            k if k.starts_with("--") => {
                let v = it.next().ok_or_else(|| format!("{k} needs a value"))?;
                kv.insert(k.trim_start_matches("--").to_owned(), v.clone());
            }
            other => return Err(format!("unexpected argument {other:?} (see --help)").into()),
        }
    }
    if role.is_none() {
        if let Some(k) = kv.keys().find(|k| !["size", "only", "rounds"].contains(&k.as_str())) {
            return Err(format!("unknown option --{k} (see --help)").into());
        }
    }
    let get = |k: &str| kv.get(k).cloned().ok_or_else(|| format!("--{k} is required"));
    let num = |k: &str| -> Res<usize> {
        let v = get(k)?;
        v.parse().map_err(|e| format!("--{k} {v:?}: {e}").into())
    };
    match role.as_deref() {
        None => {
            let sizes = match kv.get("size") {
                None => SIZES.to_vec(),
                Some(v) => vec![v.parse().map_err(|e| format!("--size {v:?}: {e}"))?],
            };
            let only = match kv.get("only").map(String::as_str) {
                None => None,
                Some(i @ ("syncscan" | "zenoh" | ros::IMPL)) => Some(i.to_owned()),
                Some(other) => {
                    return Err(format!("--only {other:?}: expected syncscan, zenoh or {}", ros::IMPL).into())
                }
            };
            let rounds = match kv.get("rounds") {
                None => {
                    if quick {
                        1
                    } else {
                        3
                    }
                }
                Some(v) => match v.parse::<usize>() {
                    Ok(n) if n >= 1 => n,
                    _ => return Err(format!("--rounds {v:?}: expected a whole number of at least 1").into()),
                },
            };
            coordinate(json, quick, &sizes, only.as_deref(), rounds)
        }
        Some("bridge-out") => role_bridge_out(&get("endpoint")?, &get("topic")?),
        Some("bridge-in") => role_bridge_in(&get("endpoint")?, &get("topic")?, &get("prefix")?),
        Some("zenoh-sub") => role_zenoh_sub(&get("endpoint")?, &get("key")?, num("lat")?, num("thr")?),
        Some("ros-out") => ros::role_out(&get("endpoint")?, &get("topic")?),
        Some("ros-in") => ros::role_in(&get("endpoint")?, &get("topic")?, u32::try_from(num("slots")?)?),
        Some(r) => Err(format!("unknown role {r}").into()),
    }
}

fn coordinate(json: bool, quick: bool, sizes: &[usize], only: Option<&str>, rounds: usize) -> Res<()> {
    let runs = |imp: &str| only.is_none_or(|o| o == imp);
    let steps = if runs("syncscan") { 2 } else { 0 } + u64::from(runs("zenoh")) + u64::from(runs(ros::IMPL));
    let bar = indicatif::ProgressBar::new(steps * (sizes.len() * rounds) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} {msg} ({elapsed})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    // Rounds interleave the two sides, so that a disturbance of the machine hits both alike.
    let mut all: Vec<Vec<Row>> = Vec::new();
    for round in 1..=rounds {
        let mut rows = Vec::new();
        for &size in sizes {
            let p = plan(size, quick);
            if runs("syncscan") {
                bar.set_message(format!("round {round}: shared-memory hop, {size} B"));
                let hop = bench_shm_hop(size, p).map_err(|e| format!("shm hop, {size} B: {e}"))?;
                bar.inc(1);
                bar.set_message(format!("round {round}: syncscan bridge, {size} B"));
                let mut s = bench_syncscan(size, p).map_err(|e| format!("syncscan, {size} B: {e}"))?;
                (s.shm_hop_p50_ns, s.shm_hop_p99_ns) = (Some(hop.0), Some(hop.1));
                bar.inc(1);
                rows.push(s);
            }
            if runs("zenoh") {
                bar.set_message(format!("round {round}: raw zenoh, {size} B"));
                let z = bench_zenoh(size, p).map_err(|e| format!("raw zenoh, {size} B: {e}"))?;
                bar.inc(1);
                rows.push(z);
            }
            if runs(ros::IMPL) {
                bar.set_message(format!("round {round}: syncscan ROS 2 bridges, {size} B"));
                rows.push(ros::bench(size, p).map_err(|e| format!("{}, {size} B: {e}", ros::IMPL))?);
                bar.inc(1);
            }
        }
        all.push(rows);
    }
    let rows = median_rows(&all);
    let spreads = p50_spreads(&all);
    bar.finish_and_clear();
    if json {
        let mut v = serde_json::to_value(&rows)?;
        if let Some(list) = v.as_array_mut() {
            for (row, (lo, hi)) in list.iter_mut().zip(&spreads) {
                if let Some(o) = row.as_object_mut() {
                    o.insert("p50_spread_ns".into(), serde_json::json!([lo, hi]));
                    o.insert("rounds".into(), serde_json::json!(rounds));
                }
            }
        }
        println!("{v}");
        return Ok(());
    }
    print!("{}", report(&rows));
    for (r, (lo, hi)) in rows.iter().zip(&spreads) {
        println!(
            "  {} {} B: p50 over the rounds {:.1}-{:.1} us",
            r.imp,
            r.payload_bytes,
            *lo as f64 / 1e3,
            *hi as f64 / 1e3
        );
    }
    println!("(medians of {rounds} interleaved round(s))");
    println!(
        "machine: {} cores; zenoh 1.10 over tcp/127.0.0.1; one-way latency from CLOCK_MONOTONIC stamps",
        cores()
    );
    Ok(())
}

/// The lowest and highest p50 of each row over the rounds (rounds hold the same rows in the
/// same order).
fn p50_spreads(rounds: &[Vec<Row>]) -> Vec<(u64, u64)> {
    let Some(first) = rounds.first() else {
        return Vec::new();
    };
    (0..first.len())
        .map(|i| {
            let col = rounds.iter().filter_map(|r| r.get(i)).map(|r| r.p50_ns);
            let (lo, hi) = col.fold((u64::MAX, 0), |(lo, hi), v| (lo.min(v), hi.max(v)));
            (lo.min(hi), hi)
        })
        .collect()
}

/// Each field the median over the rounds (rounds hold the same rows in the same order).
fn median_rows(rounds: &[Vec<Row>]) -> Vec<Row> {
    let Some(first) = rounds.first() else {
        return Vec::new();
    };
    let med_u = |mut v: Vec<u64>| {
        v.sort_unstable();
        v[v.len() / 2]
    };
    (0..first.len())
        .map(|i| {
            let col: Vec<&Row> = rounds.iter().map(|r| &r[i]).collect();
            let mut thr: Vec<f64> = col.iter().map(|r| r.throughput_bytes_s).collect();
            thr.sort_by(f64::total_cmp);
            let opt = |f: fn(&Row) -> Option<u64>| {
                let v: Option<Vec<u64>> = col.iter().map(|r| f(r)).collect();
                v.map(med_u)
            };
            Row {
                imp: first[i].imp.clone(),
                payload_bytes: first[i].payload_bytes,
                p50_ns: med_u(col.iter().map(|r| r.p50_ns).collect()),
                p99_ns: med_u(col.iter().map(|r| r.p99_ns).collect()),
                throughput_bytes_s: thr[thr.len() / 2],
                shm_hop_p50_ns: opt(|r| r.shm_hop_p50_ns),
                shm_hop_p99_ns: opt(|r| r.shm_hop_p99_ns),
            }
        })
        .collect()
}

/// The human-readable table and the ratios against the targets.
fn report(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<9} {:>10} {:>10} {:>10} {:>12} {:>12} {:>16}\n",
        "impl", "payload_B", "p50_us", "p99_us", "hop_p50_us", "hop_p99_us", "throughput_MB/s"
    );
    let us = |v: Option<u64>| v.map_or("-".to_owned(), |v| format!("{:.1}", v as f64 / 1e3));
    for r in rows {
        s += &format!(
            "{:<9} {:>10} {:>10.1} {:>10.1} {:>12} {:>12} {:>16.1}\n",
            r.imp,
            r.payload_bytes,
            r.p50_ns as f64 / 1e3,
            r.p99_ns as f64 / 1e3,
            us(r.shm_hop_p50_ns),
            us(r.shm_hop_p99_ns),
            r.throughput_bytes_s / 1e6
        );
    }
    for sy in rows.iter().filter(|r| r.imp == "syncscan") {
        let Some(z) = rows
            .iter()
            .find(|z| z.imp == "zenoh" && z.payload_bytes == sy.payload_bytes)
        else {
            continue;
        };
        let hop50 = sy.shm_hop_p50_ns.unwrap_or(0);
        let hop99 = sy.shm_hop_p99_ns.unwrap_or(0);
        let (t50, t99) = (
            Row::latency_target(z.p50_ns, hop50),
            Row::latency_target(z.p99_ns, hop99),
        );
        let thr = sy.throughput_bytes_s / z.throughput_bytes_s.max(1.0);
        let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
        s += &format!(
            "{} B: p50 {:.2}x zenoh (target 1.2x + hop = {:.1} us: {}), p99 {:.2}x (target {:.1} us: {}); \
             throughput {:.2}x zenoh (target 0.8x: {})\n",
            sy.payload_bytes,
            sy.p50_ns as f64 / z.p50_ns.max(1) as f64,
            t50 as f64 / 1e3,
            verdict(sy.p50_ns <= t50),
            sy.p99_ns as f64 / z.p99_ns.max(1) as f64,
            t99 as f64 / 1e3,
            verdict(sy.p99_ns <= t99),
            thr,
            verdict(thr >= 0.8),
        );
    }
    s + &ros::report(rows)
}

fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// `CLOCK_MONOTONIC` in ns: one clock for every process of this machine.
fn now_ns() -> i64 {
    syncscan_core::time::monotonic_ns()
}

fn loopback_endpoint() -> Res<String> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    Ok(format!("tcp/127.0.0.1:{port}"))
}

fn meta(phase: u32, seq: u64) -> Meta {
    Meta {
        sensor_id: phase,
        sequence: seq,
        stamp: Stamp::from_nanos(now_ns()),
        sync: SyncKind::Unsynced,
    }
}

fn msg_len(size: usize) -> usize {
    wire::HEADER_LEN + size.div_ceil(8) * 8
}

/// Removes the benchmark's segments when dropped (on every exit path).
struct Segments(Vec<String>);

impl Segments {
    fn new(topics: &[&str]) -> Segments {
        for t in topics {
            let _ = syncscan_shm::admin::remove(t);
        }
        Segments(topics.iter().map(|t| (*t).to_owned()).collect())
    }
}

impl Drop for Segments {
    fn drop(&mut self) {
        for t in &self.0 {
            let _ = syncscan_shm::admin::remove(t);
        }
    }
}

/// A child process (this binary with `remote --role ...`) that exits when its standard input
/// closes; its standard output is read line by line on a thread, so every read has a timeout.
struct ChildProc {
    name: &'static str,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
}

impl ChildProc {
    fn spawn(name: &'static str, args: &[&str]) -> Res<ChildProc> {
        let exe = std::env::current_exe()?;
        let mut child = Command::new(exe)
            .arg("remote")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("cannot start the {name} process: {e}"))?;
        let stdin = child.stdin.take();
        let stdout = child.stdout.take().ok_or("child without stdout")?;
        let (tx, lines) = mpsc::channel();
        std::thread::Builder::new()
            .name(format!("bench-{name}-stdout"))
            .spawn(move || {
                for line in BufReader::new(stdout).lines() {
                    let Ok(line) = line else { break };
                    if tx.send(line).is_err() {
                        break;
                    }
                }
            })?;
        Ok(ChildProc {
            name,
            child,
            stdin,
            lines,
        })
    }

    /// The next line the child prints, within `timeout`.
    fn line(&mut self, timeout: Duration) -> Res<String> {
        match self.lines.recv_timeout(timeout) {
            Ok(l) => Ok(l),
            Err(RecvTimeoutError::Timeout) => {
                Err(format!("the {} process said nothing within {timeout:?}", self.name).into())
            }
            Err(RecvTimeoutError::Disconnected) => Err(self.exited()),
        }
    }

    /// The next line, if there is one already.
    fn try_line(&mut self) -> Res<Option<String>> {
        match self.lines.try_recv() {
            Ok(l) => Ok(Some(l)),
            Err(TryRecvError::Empty) => Ok(None),
            Err(TryRecvError::Disconnected) => Err(self.exited()),
        }
    }

    /// Expects the line `ready` (the child's start-up is done).
    fn expect_ready(&mut self) -> Res<()> {
        let l = self.line(START)?;
        if l.trim() == "ready" {
            Ok(())
        } else {
            Err(format!("the {} process said {l:?} instead of ready", self.name).into())
        }
    }

    fn exited(&mut self) -> Box<dyn Error + Send + Sync> {
        let deadline = Instant::now() + Duration::from_secs(1);
        loop {
            match self.child.try_wait() {
                Ok(Some(st)) => return format!("the {} process exited early ({st})", self.name).into(),
                Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(10)),
                Ok(None) => return format!("the {} process closed its output", self.name).into(),
                Err(e) => return format!("the {} process: {e}", self.name).into(),
            }
        }
    }

    /// Fails if the child has exited.
    fn alive(&mut self) -> Res<()> {
        match self.child.try_wait()? {
            None => Ok(()),
            Some(st) => Err(format!("the {} process exited early ({st})", self.name).into()),
        }
    }

    fn send(&mut self, line: &str) -> Res<()> {
        let stdin = self.stdin.as_mut().ok_or("child stdin closed")?;
        writeln!(stdin, "{line}")?;
        stdin.flush()?;
        Ok(())
    }

    /// The child's counters (its answer to `stats`), for error messages.
    fn stats(&mut self) -> String {
        let answer = self.send("stats").and_then(|()| self.line(ANSWER));
        match answer {
            Ok(l) => format!("{}: {l}", self.name),
            Err(e) => format!("{}: no counters ({e})", self.name),
        }
    }
}

impl Drop for ChildProc {
    fn drop(&mut self) {
        drop(self.stdin.take());
        let deadline = Instant::now() + EXIT_GRACE + Duration::from_secs(2);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        eprintln!("warning: bench remote: the {} process did not exit; killed", self.name);
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Polls `done` until it holds; fails at `deadline` or when a child exits.
fn wait_until(what: &str, deadline: Instant, kids: &mut [&mut ChildProc], mut done: impl FnMut() -> bool) -> Res<()> {
    loop {
        if done() {
            return Ok(());
        }
        if Instant::now() > deadline {
            return Err(format!("timed out waiting for {what}").into());
        }
        for k in kids.iter_mut() {
            k.alive()?;
        }
        std::thread::sleep(Duration::from_micros(500));
    }
}

// ---------------------------------------------------------------------------------------------
// Child roles.

/// Lines of this process's standard input, read on a thread; disconnected at end of input.
fn stdin_lines() -> Receiver<String> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let Ok(line) = line else { break };
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    rx
}

fn say(line: &str) -> Res<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")?;
    out.flush()?;
    Ok(())
}

/// Answers `stats` with `stats()` as JSON until standard input closes; then leaves at most
/// [`EXIT_GRACE`] for the shutdown that follows.
fn serve_until_eof(stdin: &Receiver<String>, stats: impl Fn() -> Res<String>) -> Res<()> {
    while let Ok(line) = stdin.recv() {
        if line.trim() == "stats" {
            say(&stats()?)?;
        }
    }
    exit_watchdog();
    Ok(())
}

/// Exits the process if the shutdown after end of input hangs.
fn exit_watchdog() {
    std::thread::spawn(|| {
        std::thread::sleep(EXIT_GRACE);
        eprintln!("bench remote child: shutdown took longer than {EXIT_GRACE:?}; exiting");
        std::process::exit(3);
    });
}

fn role_bridge_out(endpoint: &str, topic: &str) -> Res<()> {
    let stdin = stdin_lines();
    let out = BridgeOutOptions::new(
        NetConfig::new().listen(endpoint),
        vec![TopicSpec::new(topic, Qos::Fifo)?],
    )
    .start()?;
    say("ready")?;
    serve_until_eof(&stdin, || Ok(serde_json::to_string(&out.stats())?))?;
    out.shutdown();
    Ok(())
}

fn role_bridge_in(endpoint: &str, topic: &str, prefix: &str) -> Res<()> {
    let stdin = stdin_lines();
    let b = BridgeInOptions::new(
        NetConfig::new().connect(endpoint),
        vec![TopicSpec::new(topic, Qos::Fifo)?],
    )
    .local_prefix(prefix)
    .start()?;
    if !b.wait_ready(START) {
        return Err(format!("bridge in got no stream description within {START:?}: {:?}", b.stats()).into());
    }
    say("ready")?;
    serve_until_eof(&stdin, || Ok(serde_json::to_string(&b.stats())?))?;
    b.shutdown();
    Ok(())
}

/// What the raw Zenoh subscriber reports.
#[derive(Debug, serde::Serialize, serde::Deserialize)]
struct SubReport {
    complete: bool,
    latency_received: usize,
    throughput_received: usize,
    /// Samples that were not syncscan wire messages of this benchmark.
    foreign: usize,
    row: Row,
}

fn role_zenoh_sub(endpoint: &str, key: &str, lat: usize, thr: usize) -> Res<()> {
    let stdin = stdin_lines();
    let session = zenoh::open(NetConfig::new().connect(endpoint).to_zenoh()?).wait()?;
    let records = Arc::new(Mutex::new(Records::default()));
    let size = Arc::new(AtomicU64::new(0));
    let (r2, s2) = (Arc::clone(&records), Arc::clone(&size));
    // Only the header is read; a fragmented sample has its header copied into a scratch
    // buffer of the message's length (the payload bytes are never touched).
    let scratch = Mutex::new(Vec::<u8>::new());
    let _sub = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let payload = sample.payload();
            let now = now_ns();
            let header = match payload.slices().next() {
                Some(first) if first.len() >= payload.len() => wire::decode_header(first),
                _ => {
                    let mut buf = scratch.lock().unwrap_or_else(|e| e.into_inner());
                    buf.resize(payload.len(), 0);
                    let mut at = 0;
                    for s in payload.slices() {
                        let n = s.len().min(wire::HEADER_LEN.saturating_sub(at));
                        buf[at..at + n].copy_from_slice(&s[..n]);
                        at += n;
                        if at == wire::HEADER_LEN {
                            break;
                        }
                    }
                    wire::decode_header(&buf)
                }
            };
            let mut r = r2.lock().unwrap_or_else(|e| e.into_inner());
            match header {
                Ok(h) => {
                    s2.store(h.payload_len as u64, Ordering::Relaxed);
                    r.add(h.meta.sensor_id, h.meta.stamp.nanos(), now);
                }
                Err(_) => r.foreign += 1,
            }
        })
        .wait()?;
    say("ready")?;
    let mut announced = false;
    let report = loop {
        {
            let r = records.lock().unwrap_or_else(|e| e.into_inner());
            if r.probes > 0 && !announced {
                announced = true;
                say("up")?;
            }
            if r.lat.len() >= lat && r.thr_n >= thr {
                break r.report(size.load(Ordering::Relaxed) as usize, lat, thr);
            }
        }
        match stdin.try_recv() {
            Ok(l) if l.trim() == "report" => {
                let r = records.lock().unwrap_or_else(|e| e.into_inner());
                break r.report(size.load(Ordering::Relaxed) as usize, lat, thr);
            }
            Ok(_) | Err(TryRecvError::Empty) => std::thread::sleep(Duration::from_millis(1)),
            Err(TryRecvError::Disconnected) => return Ok(()),
        }
    };
    say(&serde_json::to_string(&report)?)?;
    while stdin.recv().is_ok() {}
    exit_watchdog();
    drop(_sub);
    let _ = session.close().wait();
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Records.

/// What a receiver saw: latencies of the paced phase, the span of the throughput burst.
#[derive(Debug, Default, Clone)]
struct Records {
    lat: Vec<u64>,
    thr_first: Option<i64>,
    thr_last: i64,
    thr_n: usize,
    probes: usize,
    foreign: usize,
}

impl Records {
    fn add(&mut self, phase: u32, stamp: i64, now: i64) {
        match phase {
            LATENCY => self.lat.push((now - stamp).max(0) as u64),
            THROUGHPUT => {
                self.thr_first.get_or_insert(now);
                self.thr_last = now;
                self.thr_n += 1;
            }
            PROBE => self.probes += 1,
            _ => self.foreign += 1,
        }
    }

    fn row(&self, imp: &str, size: usize) -> Row {
        let mut lat = self.lat.clone();
        lat.sort_unstable();
        let span_ns = self.thr_last - self.thr_first.unwrap_or(self.thr_last);
        let throughput = if span_ns > 0 {
            self.thr_n.saturating_sub(1) as f64 * size as f64 / (span_ns as f64 / 1e9)
        } else {
            0.0
        };
        Row {
            imp: imp.into(),
            payload_bytes: size,
            p50_ns: percentile(&lat, 0.5),
            p99_ns: percentile(&lat, 0.99),
            throughput_bytes_s: throughput,
            shm_hop_p50_ns: None,
            shm_hop_p99_ns: None,
        }
    }

    fn report(&self, size: usize, lat: usize, thr: usize) -> SubReport {
        SubReport {
            complete: self.lat.len() >= lat && self.thr_n >= thr,
            latency_received: self.lat.len(),
            throughput_received: self.thr_n,
            foreign: self.foreign,
            row: self.row("zenoh", size),
        }
    }
}

/// Nearest-rank percentile of sorted values (0 when empty).
fn percentile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

// ---------------------------------------------------------------------------------------------
// The syncscan side.

/// Counters a consumer thread shares with the producer.
#[derive(Default)]
struct Progress {
    /// Latency and throughput messages received.
    received: AtomicU64,
    probes: AtomicU64,
    /// Messages of the throughput burst published.
    sent: AtomicU64,
    /// The producer sleeps until half its window arrived.
    waiting: AtomicBool,
    stop: AtomicBool,
}

/// Reads `reader` on a thread until stopped, recording every message (phase and send stamp
/// from the wire header); wakes the producer `producer` when half its `window` arrived.
fn consume(reader: FifoReader, progress: Arc<Progress>, window: u64) -> Res<JoinHandle<Res<Records>>> {
    consume_with(reader, progress, window, |bytes| {
        let h = wire::decode_header(bytes)?;
        Ok((h.meta.sensor_id, h.meta.stamp.nanos()))
    })
}

/// [`consume`] with the phase and send stamp of an entry read by `mark`.
fn consume_with(
    reader: FifoReader,
    progress: Arc<Progress>,
    window: u64,
    mark: fn(&[u8]) -> Res<(u32, i64)>,
) -> Res<JoinHandle<Res<Records>>> {
    let producer = std::thread::current();
    let mut reader = reader;
    Ok(std::thread::Builder::new()
        .name("bench-consumer".into())
        .spawn(move || -> Res<Records> {
            let mut records = Records::default();
            let mut base = 0u64;
            while !progress.stop.load(Ordering::Relaxed) {
                let Some(e) = reader.next_timeout(Duration::from_millis(20))? else {
                    continue;
                };
                let now = now_ns();
                let (phase, stamp) = mark(e.bytes())?;
                drop(e);
                records.add(phase, stamp, now);
                match phase {
                    PROBE => {
                        progress.probes.fetch_add(1, Ordering::SeqCst);
                    }
                    LATENCY => {
                        progress.received.fetch_add(1, Ordering::SeqCst);
                        base += 1;
                    }
                    _ => {
                        let got = progress.received.fetch_add(1, Ordering::SeqCst) + 1 - base;
                        if progress.waiting.load(Ordering::SeqCst)
                            && progress.sent.load(Ordering::SeqCst).saturating_sub(got) <= window / 2
                        {
                            producer.unpark();
                        }
                    }
                }
            }
            if reader.dropped() > 0 {
                return Err(format!("the reader of the bridged buffer lost {} entries", reader.dropped()).into());
            }
            Ok(records)
        })?)
}

fn publish(writer: &mut Writer, payload: &[u8], phase: u32, seq: u64) -> Res<()> {
    let mut loan = writer.loan()?;
    let n = wire::encode(&Message::Bytes(payload), &meta(phase, seq), loan.buf_mut())?;
    loan.publish(n, Stamp::from_nanos(0))?;
    Ok(())
}

/// Latency of one local hop: writer -> notified fifo reader thread, paced like the others.
fn bench_shm_hop(size: usize, p: Plan) -> Res<(u64, u64)> {
    let topic = format!("bench-hop-{}-{size}", std::process::id());
    let _segments = Segments::new(&[&topic]);
    let mut writer = WriterOptions::new(&topic)
        .slots(p.slots.min(64))
        .capacity(msg_len(size))
        .create()?;
    let reader = FifoReader::open(&topic, FifoOptions::default())?;
    let progress = Arc::new(Progress::default());
    let consumer = consume(reader, Arc::clone(&progress), p.window)?;
    let payload = vec![0x5au8; size];
    let result = (|| -> Res<()> {
        for seq in 1..=p.lat_count as u64 {
            publish(&mut writer, &payload, LATENCY, seq)?;
            std::thread::sleep(p.lat_interval);
        }
        let deadline = Instant::now() + SLACK;
        wait_until("the local reader", deadline, &mut [], || {
            progress.received.load(Ordering::SeqCst) >= p.lat_count as u64 || consumer.is_finished()
        })
    })();
    progress.stop.store(true, Ordering::Relaxed);
    let records = consumer.join().map_err(|_| "the reader thread panicked")??;
    result?;
    if records.lat.len() < p.lat_count {
        return Err(format!("only {} of {} entries arrived", records.lat.len(), p.lat_count).into());
    }
    let row = records.row("shm", size);
    Ok((row.p50_ns, row.p99_ns))
}

fn bench_syncscan(size: usize, p: Plan) -> Res<Row> {
    let pid = std::process::id();
    let src = format!("bench-src-{pid}-{size}");
    let prefix = "bench-dst-";
    let dst = format!("{prefix}{src}");
    let _segments = Segments::new(&[&src, &dst]);
    let mut writer = WriterOptions::new(&src)
        .slots(p.slots)
        .capacity(msg_len(size))
        .create()?;
    let endpoint = loopback_endpoint()?;
    let mut out = ChildProc::spawn(
        "bridge out",
        &["--role", "bridge-out", "--endpoint", &endpoint, "--topic", &src],
    )?;
    out.expect_ready()?;
    let mut inn = ChildProc::spawn(
        "bridge in",
        &[
            "--role",
            "bridge-in",
            "--endpoint",
            &endpoint,
            "--topic",
            &src,
            "--prefix",
            prefix,
        ],
    )?;
    inn.expect_ready()?;
    let reader = FifoReader::open(&dst, FifoOptions::default())?;
    let progress = Arc::new(Progress::default());
    let consumer = consume(reader, Arc::clone(&progress), p.window)?;
    let payload = vec![0x5au8; size];
    let mut send = |w: &mut Writer, phase, seq| publish(w, &payload, phase, seq);
    let result = drive_with(
        &mut writer,
        size,
        p,
        &progress,
        &consumer,
        &mut out,
        &mut inn,
        &mut send,
    );
    finish(result, consumer, &progress, &mut out, &mut inn, p, "syncscan", size)
}

/// Stops the reader thread of a bridged row and makes the row `imp` of its records, or the
/// error with both bridges' statistics.
#[allow(clippy::too_many_arguments)]
fn finish(
    result: Res<()>,
    consumer: JoinHandle<Res<Records>>,
    progress: &Progress,
    out: &mut ChildProc,
    inn: &mut ChildProc,
    p: Plan,
    imp: &str,
    size: usize,
) -> Res<Row> {
    progress.stop.store(true, Ordering::Relaxed);
    let joined = consumer.join().map_err(|_| "the reader thread panicked");
    let failed = |e: &dyn std::fmt::Display,
                  out: &mut ChildProc,
                  inn: &mut ChildProc|
     -> Box<dyn Error + Send + Sync> { format!("{e}\n  {}\n  {}", out.stats(), inn.stats()).into() };
    if let Err(e) = result {
        return Err(failed(&e, out, inn));
    }
    let records = match joined? {
        Ok(r) => r,
        Err(e) => return Err(failed(&e, out, inn)),
    };
    if records.lat.len() < p.lat_count || records.thr_n < p.thr_count {
        let e = format!(
            "only {} of {} latency and {} of {} throughput messages arrived",
            records.lat.len(),
            p.lat_count,
            records.thr_n,
            p.thr_count
        );
        return Err(failed(&e, out, inn));
    }
    Ok(records.row(imp, size))
}

/// Probes until the whole path is up, then sends the latency messages at their pace and the
/// throughput burst within its window, each with `send(writer, phase, seq)`.
#[allow(clippy::too_many_arguments)]
fn drive_with(
    writer: &mut Writer,
    size: usize,
    p: Plan,
    progress: &Progress,
    consumer: &JoinHandle<Res<Records>>,
    out: &mut ChildProc,
    inn: &mut ChildProc,
    send: &mut dyn FnMut(&mut Writer, u32, u64) -> Res<()>,
) -> Res<()> {
    let consumer_alive = || !consumer.is_finished();
    // Probe until the whole path is up.
    let deadline = Instant::now() + START;
    while progress.probes.load(Ordering::SeqCst) == 0 {
        if Instant::now() > deadline {
            return Err(format!("no probe came through the bridges within {START:?}").into());
        }
        if !consumer_alive() {
            return Err("the reader thread stopped".into());
        }
        out.alive()?;
        inn.alive()?;
        send(writer, PROBE, 0)?;
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let mut seq = 1;
    for _ in 0..p.lat_count {
        send(writer, LATENCY, seq)?;
        seq += 1;
        std::thread::sleep(p.lat_interval);
    }
    let lat = p.lat_count as u64;
    wait_until("the latency messages", Instant::now() + SLACK, &mut [out, inn], || {
        progress.received.load(Ordering::SeqCst) >= lat || !consumer_alive()
    })?;
    if !consumer_alive() {
        return Err("the reader thread stopped".into());
    }
    let deadline = Instant::now() + SLACK + Duration::from_secs(p.thr_count as u64 * size as u64 / 50_000_000);
    for i in 0..p.thr_count as u64 {
        // At most `window` in flight; sleep until half of them arrived.
        while i >= progress.received.load(Ordering::SeqCst) - lat + p.window {
            progress.waiting.store(true, Ordering::SeqCst);
            let in_flight = i - (progress.received.load(Ordering::SeqCst) - lat);
            if in_flight > p.window / 2 {
                std::thread::park_timeout(Duration::from_millis(2));
            }
            progress.waiting.store(false, Ordering::SeqCst);
            if Instant::now() > deadline {
                return Err(format!("the throughput burst is stuck after {i} of {} messages", p.thr_count).into());
            }
            if !consumer_alive() {
                return Err("the reader thread stopped".into());
            }
        }
        send(writer, THROUGHPUT, seq)?;
        progress.sent.store(i + 1, Ordering::SeqCst);
        seq += 1;
    }
    let all = lat + p.thr_count as u64;
    wait_until("the throughput messages", deadline, &mut [out, inn], || {
        progress.received.load(Ordering::SeqCst) >= all || !consumer_alive()
    })
}

// ---------------------------------------------------------------------------------------------
// The raw Zenoh side.

/// A message buffer lent to Zenoh and reused once Zenoh dropped it.
struct Pooled(Arc<AlignedBuf>);

impl AsRef<[u8]> for Pooled {
    fn as_ref(&self) -> &[u8] {
        self.0.as_slice()
    }
}

/// Buffers for the raw Zenoh producer: written once per message like a slot, never copied.
struct Pool {
    bufs: Vec<Arc<AlignedBuf>>,
    len: usize,
}

impl Pool {
    fn new(len: usize) -> Pool {
        Pool {
            bufs: (0..4).map(|_| Arc::new(AlignedBuf::zeroed(len))).collect(),
            len,
        }
    }

    /// Encodes a message into a buffer Zenoh no longer holds, with the stamp taken now.
    fn message(&mut self, payload: &[u8], phase: u32, seq: u64) -> Res<zenoh::bytes::ZBytes> {
        let i = match self.bufs.iter_mut().position(|b| Arc::get_mut(b).is_some()) {
            Some(i) => i,
            None => {
                self.bufs.push(Arc::new(AlignedBuf::zeroed(self.len)));
                self.bufs.len() - 1
            }
        };
        let buf = Arc::get_mut(&mut self.bufs[i]).ok_or("pool buffer in use")?;
        let n = wire::encode(&Message::Bytes(payload), &meta(phase, seq), buf.as_mut_slice())?;
        if n != self.len {
            return Err(format!("encoded {n} bytes, expected {}", self.len).into());
        }
        let owner = Pooled(Arc::clone(&self.bufs[i]));
        Ok(zenoh::bytes::ZBytes::from(bytes::Bytes::from_owner(owner)))
    }
}

fn bench_zenoh(size: usize, p: Plan) -> Res<Row> {
    let key = format!("bench/raw/{}/{size}", std::process::id());
    let endpoint = loopback_endpoint()?;
    let session = zenoh::open(NetConfig::new().listen(&endpoint).to_zenoh()?).wait()?;
    let mut sub = ChildProc::spawn(
        "zenoh subscriber",
        &[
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
        ],
    )?;
    sub.expect_ready()?;
    // Declared, as `bridge out` and `bridge ros out` declare theirs (samples carry its id).
    let ke = session.declare_keyexpr(key.clone()).wait()?;
    let publisher = session
        .declare_publisher(ke)
        .congestion_control(CongestionControl::Block)
        .reliability(Reliability::Reliable)
        .priority(Priority::Data)
        .express(false)
        .wait()?;
    let result = drive_zenoh(&publisher, &mut sub, size, p);
    drop(publisher);
    let _ = session.close().wait();
    result
}

fn drive_zenoh(publisher: &zenoh::pubsub::Publisher<'_>, sub: &mut ChildProc, size: usize, p: Plan) -> Res<Row> {
    let deadline = Instant::now() + START;
    while !publisher.matching_status().wait()?.matching() {
        if Instant::now() > deadline {
            return Err(format!("the subscriber did not match within {START:?}").into());
        }
        sub.alive()?;
        std::thread::sleep(Duration::from_millis(10));
    }
    let payload = vec![0x5au8; size];
    let mut pool = Pool::new(msg_len(size));
    let mut put = |phase: u32, seq: u64| -> Res<()> {
        publisher.put(pool.message(&payload, phase, seq)?).wait()?;
        Ok(())
    };
    // Probe until the subscriber has received one.
    let deadline = Instant::now() + START;
    loop {
        put(PROBE, 0)?;
        match sub.try_line()? {
            Some(l) if l.trim() == "up" => break,
            Some(l) => return Err(format!("the subscriber said {l:?} instead of up").into()),
            None if Instant::now() > deadline => {
                return Err(format!("no probe reached the subscriber within {START:?}").into())
            }
            None => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    std::thread::sleep(Duration::from_millis(200));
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
    let wait = SLACK + Duration::from_secs(p.thr_count as u64 * size as u64 / 50_000_000);
    let line = match sub.line(wait) {
        Ok(l) => l,
        Err(e) => {
            sub.send("report")?;
            let partial = sub.line(ANSWER).unwrap_or_else(|e2| format!("(no report: {e2})"));
            return Err(format!("{e}; the subscriber reports {partial}").into());
        }
    };
    let report: SubReport =
        serde_json::from_str(line.trim()).map_err(|e| format!("the subscriber said {line:?}: {e}"))?;
    if !report.complete {
        return Err(format!("the subscriber did not receive everything: {line}").into());
    }
    Ok(report.row)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_has_the_issue_fields_and_statistics() {
        let mut r = Records::default();
        for v in 1..=100 {
            r.add(LATENCY, 0, v);
        }
        // 11 messages over one second: 10 intervals of 100 B each.
        for i in 0..11 {
            r.add(THROUGHPUT, 0, i * 100_000_000);
        }
        r.add(PROBE, 0, 5);
        r.add(77, 0, 5);
        assert_eq!((r.probes, r.foreign, r.thr_n), (1, 1, 11));
        let row = r.row("zenoh", 100);
        assert_eq!((row.p50_ns, row.p99_ns), (51, 99));
        assert!(
            (row.throughput_bytes_s - 1000.0).abs() < 1e-6,
            "{}",
            row.throughput_bytes_s
        );
        let v = serde_json::to_value(&row).unwrap();
        let mut keys: Vec<_> = v.as_object().unwrap().keys().cloned().collect();
        keys.sort();
        assert_eq!(
            keys,
            ["impl", "p50_ns", "p99_ns", "payload_bytes", "throughput_bytes_s"]
        );
        assert_eq!(v["impl"], "zenoh");
        let mut s = row.clone();
        (s.imp, s.shm_hop_p50_ns, s.shm_hop_p99_ns) = ("syncscan".into(), Some(7), Some(9));
        let v = serde_json::to_value(&s).unwrap();
        assert_eq!(
            (v["impl"].as_str(), v["shm_hop_p50_ns"].as_u64()),
            (Some("syncscan"), Some(7))
        );
        let back: Row = serde_json::from_value(v).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn empty_and_single_records_give_zero_not_a_panic() {
        let r = Records::default();
        let row = r.row("syncscan", 16);
        assert_eq!((row.p50_ns, row.p99_ns, row.throughput_bytes_s), (0, 0, 0.0));
        let mut one = Records::default();
        one.add(THROUGHPUT, 0, 10);
        assert_eq!(one.row("syncscan", 16).throughput_bytes_s, 0.0);
        assert!(!one.report(16, 1, 1).complete);
    }

    #[test]
    fn report_checks_the_targets() {
        let row = |imp: &str, p50: u64, thr: f64, hop: Option<u64>| Row {
            imp: imp.into(),
            payload_bytes: 16,
            p50_ns: p50,
            p99_ns: p50 * 2,
            throughput_bytes_s: thr,
            shm_hop_p50_ns: hop,
            shm_hop_p99_ns: hop,
        };
        // 1.2 * 100 us + 10 us = 130 us; 125 us meets it, 0.9x throughput meets 0.8x.
        let text = report(&[
            row("syncscan", 125_000, 9e6, Some(10_000)),
            row("zenoh", 100_000, 10e6, None),
        ]);
        assert!(
            text.contains("p50 1.25x zenoh (target 1.2x + hop = 130.0 us: met)"),
            "{text}"
        );
        assert!(text.contains("throughput 0.90x zenoh (target 0.8x: met)"), "{text}");
        let text = report(&[
            row("syncscan", 131_000, 7e6, Some(10_000)),
            row("zenoh", 100_000, 10e6, None),
        ]);
        assert!(text.contains("130.0 us: MISSED"), "{text}");
        assert!(text.contains("(target 0.8x: MISSED)"), "{text}");
    }

    #[test]
    fn rounds_give_the_median_of_every_field() {
        let row = |p50: u64, thr: f64, hop: u64| Row {
            imp: "syncscan".into(),
            payload_bytes: 16,
            p50_ns: p50,
            p99_ns: p50 + 1,
            throughput_bytes_s: thr,
            shm_hop_p50_ns: Some(hop),
            shm_hop_p99_ns: None,
        };
        let m = median_rows(&[vec![row(30, 1.0, 7)], vec![row(10, 3.0, 9)], vec![row(20, 2.0, 8)]]);
        assert_eq!(
            m,
            vec![Row {
                p99_ns: 21,
                shm_hop_p99_ns: None,
                ..row(20, 2.0, 8)
            }]
        );
        assert!(median_rows(&[]).is_empty());
        let rounds = [vec![row(30, 1.0, 7)], vec![row(10, 3.0, 9)], vec![row(20, 2.0, 8)]];
        assert_eq!(p50_spreads(&rounds), vec![(10, 30)]);
        assert!(p50_spreads(&[]).is_empty());
    }

    #[test]
    fn arguments_are_checked() {
        let args = |a: &[&str]| a.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
        assert!(run(&args(&["--bogus", "1"])).is_err());
        assert!(run(&args(&["stray"])).is_err());
        assert!(run(&args(&["--role", "nonsense"])).is_err());
        assert!(run(&args(&["--role", "zenoh-sub", "--endpoint", "tcp/127.0.0.1:1"])).is_err());
        assert!(run(&args(&["--role"])).is_err());
        assert!(run(&args(&["--rounds", "0"])).is_err());
        assert!(run(&args(&["--only", "iceoryx2"])).is_err());
        assert!(run(&args(&["--size", "big"])).is_err());
        assert!(run(&args(&["--help"])).is_ok());
    }
}
