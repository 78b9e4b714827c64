//! End-to-end tests of `syncscan bridge out|in`: real processes on TCP loopback, a producer and
//! a consumer in this test process (each on its own Multi-Buffer: `bridge in` writes with a
//! prefix, so both sides share this machine).
//!
//! - 10,000 content-verified entries of 16 B and of 1.35 MB through a fifo topic: none lost, in
//!   order (`SYNCSCAN_BRIDGE_TEST_ENTRIES` overrides the count).
//! - A latest topic whose link is congested (1.35 MB entries faster than the link carries them)
//!   and whose remote reader is slow: what it reads stays close to the newest entry.
//! - `bridge in`, then `bridge out`, killed (SIGKILL) and restarted mid-stream: the stream
//!   resumes by itself, the consumer sees increasing sequence numbers, and the reported gaps
//!   are exactly the entries that went missing.
//!
//! Waits are bounded by watchdog deadlines; no assertion is about how long something took.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{Stamp, SyncKind};
use syncscan_shm::{synthetic, FifoOptions, FifoReader, LatestReader, RecvError, Writer, WriterOptions};

const WATCHDOG: Duration = Duration::from_secs(300);
const BIG: usize = 1_351_680;

fn entries() -> u64 {
    std::env::var("SYNCSCAN_BRIDGE_TEST_ENTRIES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("syncscan-bridge-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A bridge process, killed on drop.
struct Bridge {
    child: Child,
    stats: PathBuf,
}

impl Bridge {
    fn out(port: u16, topics: &str, stats: &Path) -> Bridge {
        Bridge::spawn(
            &["out", "--listen", &format!("tcp/127.0.0.1:{port}"), "--topics", topics],
            stats,
        )
    }

    fn bridge_in(port: u16, topics: &str, stats: &Path) -> Bridge {
        Bridge::spawn(
            &[
                "in",
                "--connect",
                &format!("tcp/127.0.0.1:{port}"),
                "--topics",
                topics,
                "--local-prefix",
                "r-",
            ],
            stats,
        )
    }

    fn spawn(args: &[&str], stats: &Path) -> Bridge {
        let _ = std::fs::remove_file(stats);
        let child = Command::new(env!("CARGO_BIN_EXE_syncscan"))
            .arg("bridge")
            .args(args)
            .args(["--stats", stats.to_str().unwrap(), "--stats-interval", "0.1", "--json"])
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn syncscan bridge");
        Bridge {
            child,
            stats: stats.to_owned(),
        }
    }

    /// The latest statistics document, once one has been written.
    fn stats(&self) -> Option<serde_json::Value> {
        let text = std::fs::read_to_string(&self.stats).ok()?;
        serde_json::from_str(&text).ok()
    }

    /// The first topic's counters once `ok` holds for them (watchdog-bounded).
    fn topic_until(&self, what: &str, ok: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
        let deadline = Instant::now() + WATCHDOG;
        loop {
            if let Some(t) = self.stats().map(|s| s["topics"][0].clone()) {
                if ok(&t) {
                    return t;
                }
                assert!(Instant::now() < deadline, "watchdog: {what}: {t}");
            }
            assert!(Instant::now() < deadline, "watchdog: {what}: no statistics");
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Removes the test's segments on drop.
struct Topics(Vec<String>);

impl Drop for Topics {
    fn drop(&mut self) {
        for t in &self.0 {
            let _ = syncscan_shm::admin::remove(t);
        }
    }
}

/// Encodes entry `seq`: a `Bytes` message whose payload is verifiable. Small payloads are
/// synthetic (sequence number, checksum, filler); large ones carry the sequence number in
/// their first 8 bytes and one of 8 patterns chosen by it in the rest, so that a torn or mixed
/// entry fails a full comparison (memcmp speed, also in debug builds).
struct Payloads {
    size: usize,
    patterns: Vec<Vec<u8>>,
    scratch: Vec<u8>,
}

impl Payloads {
    fn new(size: usize) -> Payloads {
        let patterns = if size > 4096 {
            (0..8u64)
                .map(|k| {
                    (0..size)
                        .map(|i| (i as u64).wrapping_mul(2654435761).wrapping_add(k * 97) as u8)
                        .collect()
                })
                .collect()
        } else {
            Vec::new()
        };
        Payloads {
            size,
            patterns,
            scratch: vec![0; size],
        }
    }

    fn publish(&mut self, writer: &mut Writer, seq: u64) {
        if self.patterns.is_empty() {
            synthetic::fill(&mut self.scratch, seq);
        } else {
            self.scratch.copy_from_slice(&self.patterns[(seq % 8) as usize]);
            self.scratch[..8].copy_from_slice(&seq.to_le_bytes());
        }
        let meta = Meta {
            sensor_id: 9,
            sequence: seq,
            stamp: Stamp::from_nanos(seq as i64),
            sync: SyncKind::Unsynced,
        };
        let mut loan = writer.loan().expect("loan");
        let n = wire::encode(&Message::Bytes(&self.scratch), &meta, loan.buf_mut()).expect("encode");
        loan.publish(n, meta.stamp).expect("publish");
    }

    /// Checks an entry and returns its sequence number.
    fn verify(&self, bytes: &[u8]) -> u64 {
        let (h, msg) = wire::decode(bytes).expect("a valid wire message");
        let Message::Bytes(p) = msg else {
            panic!("not a Bytes message")
        };
        assert_eq!(p.len(), self.size);
        let seq = h.meta.sequence;
        if self.patterns.is_empty() {
            assert_eq!(synthetic::verify(p), Ok(seq), "checksum of entry {seq}");
        } else {
            assert_eq!(p[..8], seq.to_le_bytes(), "entry {seq}");
            assert!(
                p[8..] == self.patterns[(seq % 8) as usize][8..],
                "content of entry {seq}"
            );
        }
        seq
    }
}

fn segment_ready(topic: &str) {
    syncscan_shm::wait_for_segment(topic, WATCHDOG).expect("bridge in created the remote buffer");
}

/// Streams `n` entries of `size` B through `bridge out` -> `bridge in` on a fifo topic and
/// checks that every one arrives, verified, in order. The producer keeps at most half a ring
/// in flight, as a sensor with a rate would; the bridges must not lose anything.
fn fifo_roundtrip(name: &str, size: usize, slots: u32) {
    let n = entries();
    let topic = format!("bt-{name}-{}", std::process::id());
    let remote = format!("r-{topic}");
    let _cleanup = Topics(vec![topic.clone(), remote.clone()]);
    let dir = scratch(name);
    let cap = wire::HEADER_LEN + size.div_ceil(8) * 8;
    let mut writer = WriterOptions::new(&topic).slots(slots).capacity(cap).create().unwrap();
    let port = free_port();
    let out = Bridge::out(port, &topic, &dir.join("out.json"));
    let bin = Bridge::bridge_in(port, &topic, &dir.join("in.json"));
    segment_ready(&remote);
    let mut reader = FifoReader::open(&remote, FifoOptions::default()).unwrap();
    let consumed = Arc::new(AtomicU64::new(0));
    let check = Payloads::new(size);
    let c2 = Arc::clone(&consumed);
    let consumer = std::thread::spawn(move || {
        let deadline = Instant::now() + WATCHDOG;
        let mut expect = 1;
        while expect <= n {
            assert!(Instant::now() < deadline, "watchdog: {expect} of {n} arrived");
            match reader.next_timeout(Duration::from_millis(100)) {
                Ok(Some(e)) => {
                    assert_eq!(check.verify(e.bytes()), expect, "in order, none lost");
                    expect += 1;
                    c2.store(expect - 1, Ordering::Relaxed);
                }
                Ok(None) => {}
                Err(e) => panic!("remote reader: {e}"),
            }
        }
        reader.dropped()
    });
    let mut payloads = Payloads::new(size);
    let window = u64::from(slots / 2);
    let deadline = Instant::now() + WATCHDOG;
    for seq in 1..=n {
        while seq > consumed.load(Ordering::Relaxed) + window {
            assert!(
                Instant::now() < deadline && !consumer.is_finished(),
                "watchdog: producer at {seq}"
            );
            std::thread::sleep(Duration::from_micros(50));
        }
        payloads.publish(&mut writer, seq);
    }
    let dropped = consumer.join().expect("consumer");
    assert_eq!(dropped, 0);
    let t = bin.topic_until("bridge in counted every entry", |t| t["written"] == n);
    assert_eq!(
        (t["gaps"].as_u64(), t["rejected"].as_u64(), t["resets"].as_u64()),
        (Some(0), Some(0), Some(0)),
        "{t}"
    );
    let o = out.topic_until("bridge out counted every entry", |t| t["sent"] == n);
    assert_eq!(o["local_dropped"], 0, "{o}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fifo_small_entries_none_lost_in_order() {
    fifo_roundtrip("small", 16, 256);
}

#[test]
fn fifo_large_entries_none_lost_in_order() {
    fifo_roundtrip("large", BIG, 16);
}

#[test]
fn latest_topic_stays_fresh_under_congestion_and_a_slow_reader() {
    let topic = format!("bt-latest-{}", std::process::id());
    let remote = format!("r-{topic}");
    let _cleanup = Topics(vec![topic.clone(), remote.clone()]);
    let dir = scratch("latest");
    let cap = wire::HEADER_LEN + BIG;
    let mut writer = WriterOptions::new(&topic).slots(16).capacity(cap).create().unwrap();
    let port = free_port();
    let spec = format!("{topic}:latest");
    let _out = Bridge::out(port, &spec, &dir.join("out.json"));
    let bin = Bridge::bridge_in(port, &spec, &dir.join("in.json"));
    segment_ready(&remote);
    let produced = Arc::new(AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    // A slow remote application: it looks at the newest entry every 50 ms.
    let (p2, d2) = (Arc::clone(&produced), Arc::clone(&done));
    let reader = std::thread::spawn(move || {
        let mut r = LatestReader::open(&remote, Default::default()).unwrap();
        let check = Payloads::new(BIG);
        let mut lags = Vec::new();
        let mut last = 0;
        while !d2.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_millis(50));
            if let Some(lease) = r.latest().unwrap() {
                let seq = check.verify(lease.bytes());
                let now = p2.load(Ordering::Relaxed);
                assert!(seq >= last, "latest went backwards: {seq} after {last}");
                if seq > last {
                    lags.push(now - seq);
                }
                last = seq;
            }
        }
        (lags, last)
    });
    // Produce 1.35 MB entries faster than the link carries them (about 2.7 GB/s).
    let n = 4000;
    let mut payloads = Payloads::new(BIG);
    for seq in 1..=n {
        payloads.publish(&mut writer, seq);
        produced.store(seq, Ordering::Relaxed);
        std::thread::sleep(Duration::from_micros(500));
    }
    // Let the last entries arrive, then stop the reader.
    let t = bin.topic_until("the newest entry arrived", |t| t["received"].as_u64() > Some(0));
    std::thread::sleep(Duration::from_millis(300));
    done.store(true, Ordering::Relaxed);
    let (lags, last) = reader.join().expect("reader");
    assert!(
        lags.len() >= 5,
        "the reader saw {} distinct entries: {lags:?} ({t})",
        lags.len()
    );
    // Queueing every entry would leave the reader ever further behind (thousands of entries
    // by the end); dropping stale ones keeps it near the head.
    let worst = *lags.iter().max().unwrap();
    assert!(worst <= n / 10, "the slow reader fell {worst} entries behind: {lags:?}");
    assert!(last + n / 10 >= n, "the last entry read was {last} of {n}");
    let s = bin.stats().unwrap()["topics"][0].clone();
    assert!(
        s["received"].as_u64().unwrap() < n,
        "stale entries were dropped, not queued: {s}"
    );
    assert_eq!(s["rejected"], 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Produces at about 1 kHz while `disrupt` kills and restarts a bridge; checks that the stream
/// resumes and that the gaps reported are exactly the entries the consumer never saw.
fn kill_and_restart(name: &str, restart_out: bool) {
    let topic = format!("bt-{name}-{}", std::process::id());
    let remote = format!("r-{topic}");
    let _cleanup = Topics(vec![topic.clone(), remote.clone()]);
    let dir = scratch(name);
    let mut writer = WriterOptions::new(&topic).slots(64).capacity(1024).create().unwrap();
    let port = free_port();
    let mut out = Bridge::out(port, &topic, &dir.join("out.json"));
    let mut bin = Bridge::bridge_in(port, &topic, &dir.join("in.json"));
    segment_ready(&remote);
    let mut reader = FifoReader::open(&remote, FifoOptions::default()).unwrap();
    let n = 3000u64;
    let consumer = std::thread::spawn(move || {
        let check = Payloads::new(64);
        let deadline = Instant::now() + WATCHDOG;
        let mut seen = Vec::new();
        let mut writer_lost = 0;
        while seen.last() != Some(&n) {
            assert!(
                Instant::now() < deadline,
                "watchdog: stream did not resume; last {:?}",
                seen.last()
            );
            match reader.next_timeout(Duration::from_millis(100)) {
                Ok(Some(e)) => seen.push(check.verify(e.bytes())),
                Ok(None) => {}
                // The killed bridge in was this buffer's writer; the reader stays attached and
                // continues with the restarted one.
                Err(RecvError::WriterDead { .. } | RecvError::WriterClosed { .. }) => {
                    writer_lost += 1;
                    std::thread::sleep(Duration::from_millis(10));
                }
                Err(e) => panic!("remote reader: {e}"),
            }
        }
        (seen, writer_lost)
    });
    let mut payloads = Payloads::new(64);
    for seq in 1..=n {
        payloads.publish(&mut writer, seq);
        std::thread::sleep(Duration::from_millis(1));
        if seq == n / 3 {
            if restart_out {
                out.kill();
                std::thread::sleep(Duration::from_millis(300));
                out = Bridge::out(port, &topic, &dir.join("out.json"));
            } else {
                bin.kill();
                std::thread::sleep(Duration::from_millis(300));
                bin = Bridge::bridge_in(port, &topic, &dir.join("in.json"));
            }
        }
    }
    let (seen, writer_lost) = consumer.join().expect("consumer");
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "in order");
    let missing = n - seen.len() as u64 - (seen[0] - 1);
    assert!(
        missing > 0,
        "the restart lost nothing: the test did not disrupt the stream"
    );
    assert!(seen.len() as u64 > n / 2, "only {} entries arrived", seen.len());
    // The restarted bridge in reads where the stream stood from its buffer's newest entry, so
    // the gap it reports is exactly what the consumer missed.
    let t = bin.topic_until("bridge in wrote the last entry", |t| {
        t["written"].as_u64().unwrap_or(0) > 0 && t["gaps"].as_u64() == Some(missing)
    });
    assert_eq!(t["resets"], 0, "{t}");
    if restart_out {
        assert!(t["remote_appeared"].as_u64().unwrap() >= 2, "{t}");
    } else {
        assert!(writer_lost > 0, "the reader noticed its writer died");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bridge_in_killed_and_restarted_mid_stream_resumes_and_counts_the_gap() {
    kill_and_restart("kill-in", false);
}

#[test]
fn bridge_out_killed_and_restarted_mid_stream_resumes_and_counts_the_gap() {
    kill_and_restart("kill-out", true);
}
