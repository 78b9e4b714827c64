//! `syncscan pub`, `syncscan echo` and `syncscan hz`: a synthetic writer, a checking reader and
//! a rate meter for one Multi-Buffer topic.

use anyhow::{bail, Context};
use std::io::Write as _;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use syncscan_shm::{
    admin, synthetic, FifoOptions, FifoReader, LatestReader, Pattern, ReaderOptions, RecvError, SyncReader, WaitMode,
    WriterOptions,
};

/// Arguments of `syncscan pub`.
#[derive(Debug, clap::Args)]
pub struct PubArgs {
    /// Topic (segment `/dev/shm/syncscan.TOPIC`).
    pub topic: String,
    /// Bytes per entry (at least 16: sequence number + checksum, then filler).
    #[arg(long, default_value_t = 1024)]
    pub bytes: usize,
    /// Entries per second; 0 publishes as fast as possible.
    #[arg(long, default_value_t = 10.0)]
    pub rate: f64,
    /// Slots in the buffer.
    #[arg(long, default_value_t = 16)]
    pub slots: u32,
    /// Stop after this many entries (default: until interrupted).
    #[arg(long)]
    pub count: Option<u64>,
    /// Let the owner's group open the segment (mode 0660 instead of 0600).
    #[arg(long)]
    pub group: bool,
}

/// Arguments of `syncscan echo`.
#[derive(Debug, clap::Args)]
pub struct EchoArgs {
    /// Topic to read.
    pub topic: String,
    /// Reader pattern: sync, fifo or latest.
    #[arg(long, default_value = "fifo")]
    pub pattern: Pattern,
    /// Stop after this many entries.
    #[arg(long)]
    pub count: Option<u64>,
    /// Spin instead of sleeping on the futex.
    #[arg(long)]
    pub spin: bool,
    /// Fifo pattern: most bytes of entries the reader's spill thread may hold while it falls
    /// behind (default 256 MiB); 0 runs no spill thread (a reader a whole ring behind loses
    /// entries, counted and warned about).
    #[arg(long, value_name = "BYTES")]
    pub spill_limit: Option<usize>,
    /// Print only the summary.
    #[arg(long)]
    pub quiet: bool,
    /// Print the summary as one JSON document.
    #[arg(long)]
    pub json: bool,
    /// Seconds to wait for the topic to appear.
    #[arg(long, default_value_t = 10.0)]
    pub wait: f64,
    /// Owners to trust.
    #[command(flatten)]
    pub trust: super::readers::TrustFlags,
}

/// Arguments of `syncscan hz`.
#[derive(Debug, clap::Args)]
pub struct HzArgs {
    /// Topic to measure.
    pub topic: String,
    /// Seconds to measure.
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
    /// Print `{"topic", "rate_hz", "entries"}`.
    #[arg(long)]
    pub json: bool,
    /// Owners to trust.
    #[command(flatten)]
    pub trust: super::readers::TrustFlags,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Makes SIGINT and SIGTERM set [`STOP`], so writers close cleanly (readers then see "closed",
/// not "dead").
fn stop_on_signals() {
    let handler: extern "C" fn(libc::c_int) = on_signal;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler as libc::sighandler_t);
        libc::signal(libc::SIGTERM, handler as libc::sighandler_t);
    }
}

/// Runs `syncscan pub`.
pub fn run_pub(a: PubArgs) -> anyhow::Result<()> {
    if a.bytes < synthetic::MIN_LEN {
        bail!("--bytes must be at least {}", synthetic::MIN_LEN);
    }
    stop_on_signals();
    let mut w = WriterOptions::new(&a.topic)
        .slots(a.slots)
        .capacity(a.bytes)
        .group_access(a.group)
        .create()
        .with_context(|| format!("creating writer for {}", a.topic))?;
    eprintln!(
        "publishing {} B entries on {} ({} slots, epoch {}) at {}",
        a.bytes,
        w.segment(),
        w.slots(),
        w.epoch(),
        if a.rate > 0.0 {
            format!("{} Hz", a.rate)
        } else {
            "full speed".into()
        }
    );
    let period = (a.rate > 0.0).then(|| Duration::from_secs_f64(1.0 / a.rate));
    let t0 = Instant::now();
    let (mut sent, mut refused) = (0u64, 0u64);
    let mut report = t0 + Duration::from_secs(1);
    let mut last_report = (t0, 0u64);
    while !STOP.load(Ordering::Relaxed) && a.count.is_none_or(|c| sent < c) {
        if let Some(p) = period {
            let due = t0 + p.mul_f64(sent as f64);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        match w.loan() {
            Ok(mut loan) => {
                let seq = loan.seq();
                synthetic::fill(&mut loan.buf_mut()[..a.bytes], seq);
                loan.publish(a.bytes, now_stamp())?;
                sent += 1;
            }
            Err(e) => {
                refused += 1;
                if refused.is_power_of_two() {
                    eprintln!("warning: {e}");
                }
                std::thread::yield_now();
            }
        }
        let now = Instant::now();
        if now >= report {
            let hz = (sent - last_report.1) as f64 / (now - last_report.0).as_secs_f64();
            eprintln!("published {sent} entries ({hz:.1} Hz)");
            last_report = (now, sent);
            report = now + Duration::from_secs(1);
        }
    }
    eprintln!("published {sent} entries; closing {}", w.segment());
    Ok(())
}

fn now_stamp() -> syncscan_core::Stamp {
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64);
    syncscan_core::Stamp::from_nanos(ns)
}

enum AnyReader {
    Sync(SyncReader),
    Fifo(FifoReader),
    Latest(LatestReader),
}

/// Runs `syncscan echo`.
pub fn run_echo(a: EchoArgs) -> anyhow::Result<()> {
    a.trust.apply()?;
    stop_on_signals();
    syncscan_shm::wait_for_segment(&a.topic, Duration::from_secs_f64(a.wait))
        .with_context(|| format!("waiting for topic {}", a.topic))?;
    let wait = if a.spin { WaitMode::Spin } else { WaitMode::Futex };
    let mut r = match a.pattern {
        Pattern::Sync => AnyReader::Sync(SyncReader::open(
            &a.topic,
            ReaderOptions {
                wait,
                ..Default::default()
            },
        )?),
        Pattern::Fifo => AnyReader::Fifo(FifoReader::open(
            &a.topic,
            FifoOptions {
                wait,
                spill_limit: a.spill_limit.unwrap_or(FifoOptions::default().spill_limit),
                spill: a.spill_limit != Some(0),
                ..Default::default()
            },
        )?),
        Pattern::Latest => AnyReader::Latest(LatestReader::open(
            &a.topic,
            ReaderOptions {
                wait,
                ..Default::default()
            },
        )?),
    };
    let (mut entries, mut bad, mut gaps, mut last) = (0u64, 0u64, 0u64, None::<u64>);
    let mut writer_note = None;
    let tick = Duration::from_millis(200);
    while !STOP.load(Ordering::Relaxed) && a.count.is_none_or(|c| entries < c) {
        let got = match &mut r {
            AnyReader::Sync(r) => r.next_timeout(tick).map(|o| o.map(|l| check(l.seq(), l.bytes()))),
            AnyReader::Fifo(r) => r.next_timeout(tick).map(|o| o.map(|e| check(e.seq(), e.bytes()))),
            AnyReader::Latest(r) => r.wait_newer(tick).map(|o| o.map(|l| check(l.seq(), l.bytes()))),
        };
        match got {
            Ok(Some((seq, ok))) => {
                entries += 1;
                if let Some(l) = last {
                    gaps += seq.saturating_sub(l + 1);
                }
                last = Some(seq);
                if !ok {
                    bad += 1;
                }
                if !a.quiet && !a.json {
                    writeln!(std::io::stdout(), "{seq} {}", if ok { "ok" } else { "BAD CHECKSUM" })?;
                }
                writer_note = None;
            }
            Ok(None) => {}
            Err(RecvError::WriterClosed { .. }) => {
                writer_note = Some("closed");
                break;
            }
            Err(e @ RecvError::WriterDead { .. }) => {
                if writer_note.is_none() {
                    eprintln!("{e}; waiting for a restarted writer");
                }
                writer_note = Some("dead");
                std::thread::sleep(tick);
            }
            Err(e) => return Err(e.into()),
        }
    }
    let dropped = match &r {
        AnyReader::Fifo(f) => f.dropped(),
        AnyReader::Sync(s) => s.missed(),
        AnyReader::Latest(_) => 0,
    };
    if a.json {
        writeln!(
            std::io::stdout(),
            "{}",
            serde_json::json!({
                "topic": a.topic, "pattern": a.pattern.name(), "entries": entries,
                "bad": bad, "gaps": gaps, "dropped": dropped, "writer": writer_note,
            })
        )?;
    } else {
        eprintln!(
            "{entries} entries, {bad} bad checksums, {gaps} gaps, {dropped} dropped ({})",
            a.pattern.name()
        );
    }
    if bad > 0 {
        bail!("{bad} entries failed their checksum");
    }
    Ok(())
}

fn check(seq: u64, bytes: &[u8]) -> (u64, bool) {
    (seq, synthetic::verify(bytes) == Ok(seq))
}

/// Runs `syncscan hz`: reads the write sequence at the start and end of the window (no reader
/// entry is taken).
pub fn run_hz(a: HzArgs) -> anyhow::Result<()> {
    let trust = a.trust.apply()?;
    let first = admin::inspect(&a.topic)?;
    // hz reads only counters, but like every reader it believes only trusted owners.
    if !syncscan_shm::trusts_owner(first.owner_uid, &trust) {
        bail!(
            "segment {} is owned by uid {}{}, mode {:04o}, not by this process's uid {}: refusing to \
             read it (trust that owner with --trust-uid {})",
            first.segment,
            first.owner_uid,
            first.owner_name.as_ref().map_or(String::new(), |n| format!(" ({n})")),
            first.mode,
            syncscan_shm::effective_uid(),
            first.owner_uid
        );
    }
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(a.seconds.max(0.1)));
    let second = admin::inspect(&a.topic)?;
    let dt = t0.elapsed().as_secs_f64();
    // A restarted writer continues the sequence, so the difference still counts entries.
    let entries = second.written.saturating_sub(first.written);
    let rate = entries as f64 / dt;
    if a.json {
        writeln!(
            std::io::stdout(),
            "{}",
            serde_json::json!({ "topic": a.topic, "rate_hz": rate, "entries": entries })
        )?;
    } else {
        writeln!(
            std::io::stdout(),
            "{}: {rate:.1} Hz ({entries} entries in {dt:.2} s)",
            a.topic
        )?;
    }
    Ok(())
}
