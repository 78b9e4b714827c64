//! The processes of one run: a writer and N readers for each implementation.
//!
//! - `syncscan`: [`syncscan_shm::Writer`] + [`syncscan_shm::SyncReader`] (futex or spin),
//!   readers use the entry in place.
//! - `copy`: the same transport, but each reader first copies the entry into private memory
//!   (the paper's "shared-memory copy read").
//! - `iceoryx2`: publish-subscribe of `[u8]` slices; in the notified case with an event service
//!   whose notifier the writer signals after each send and whose listener readers wait on.
//!
//! Every implementation writes the same 16-byte header (cycle number, send time) and nothing
//! else; the readers' work (checksum of every byte when touching) is the same code.

use crate::ctl::{self, now_ns, Ctl};
use std::sync::atomic::Ordering::SeqCst;
use std::time::{Duration, Instant};

/// What one process of a run does.
#[derive(Debug, Clone)]
pub struct Spec {
    pub imp: String,
    pub spin: bool,
    pub bytes: usize,
    pub readers: usize,
    pub touch: bool,
    pub ctl: String,
    pub cap: usize,
    pub topic: String,
    pub cycles: u64,
    pub secs: f64,
    /// Pin each process to one CPU (see [`pin_to_cpu`]).
    pub pin: bool,
}

impl Spec {
    pub fn to_args(&self) -> Vec<String> {
        vec![
            self.imp.clone(),
            if self.spin { "spin" } else { "notify" }.into(),
            self.bytes.to_string(),
            self.readers.to_string(),
            u8::from(self.touch).to_string(),
            self.ctl.clone(),
            self.cap.to_string(),
            self.topic.clone(),
            self.cycles.to_string(),
            self.secs.to_string(),
            u8::from(self.pin).to_string(),
        ]
    }

    pub fn from_args(a: &[String]) -> Spec {
        Spec {
            imp: a[0].clone(),
            spin: a[1] == "spin",
            bytes: a[2].parse().unwrap(),
            readers: a[3].parse().unwrap(),
            touch: a[4] == "1",
            ctl: a[5].clone(),
            cap: a[6].parse().unwrap(),
            topic: a[7].clone(),
            cycles: a[8].parse().unwrap(),
            secs: a[9].parse().unwrap(),
            pin: a[10] == "1",
        }
    }
}

const WARMUP: u64 = 20;
/// Fewest cycles a phase measures before its deadline may end it.
const MIN_SAMPLES: u64 = 200;
const SLOTS: u32 = 8;

/// The 16-byte header every implementation writes: cycle number and send time.
pub(crate) fn header(c: u64) -> [u8; 16] {
    let mut h = [0u8; 16];
    h[..8].copy_from_slice(&c.to_le_bytes());
    h[8..].copy_from_slice(&now_ns().to_le_bytes());
    h
}

fn checksum(b: &[u8]) -> u64 {
    let mut s = 0u64;
    let mut it = b.chunks_exact(8);
    for c in &mut it {
        s = s.wrapping_add(u64::from_le_bytes(c.try_into().unwrap()));
    }
    for &x in it.remainder() {
        s = s.wrapping_add(u64::from(x));
    }
    s
}

/// Waits until control word `w` reaches `at_least` (peer start-up).
pub(crate) fn wait_word(ctl: &Ctl, w: usize, at_least: u64) {
    let t0 = Instant::now();
    while ctl.word(w).load(SeqCst) < at_least {
        assert!(t0.elapsed() < Duration::from_secs(60), "peer start-up timed out");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// Pause before each latency-phase cycle of notified runs, so that every reader is asleep
/// when the entry arrives (a true wake-up latency, and a publish that always has to wake).
const SETTLE: Duration = Duration::from_micros(50);
/// Longest wait, after [`SETTLE`], for every reader process to be asleep.
const ASLEEP_LIMIT: Duration = Duration::from_millis(5);

/// Whether process `pid` is in interruptible sleep (`S` in /proc/PID/stat): for a notified
/// reader, blocked in its implementation's wait for the next entry, the only place it sleeps.
fn asleep(pid: u64) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|st| st.rsplit_once(')').map(|(_, rest)| rest.trim_start().starts_with('S')))
        .unwrap_or(false)
}

/// Waits up to [`ASLEEP_LIMIT`] until every reader sleeps; false if one never did. A spin of
/// [`SETTLE`] alone is not enough: when the kernel packs the writer and its readers onto one
/// CPU, the readers are still runnable (not asleep) after it, and the entry is then received
/// without any wake-up.
fn wait_readers_asleep(ctl: &Ctl, readers: usize) -> bool {
    let t = Instant::now();
    loop {
        if (0..readers).all(|r| asleep(ctl.reader_pid(r).load(SeqCst))) {
            return true;
        }
        if t.elapsed() > ASLEEP_LIMIT {
            return false;
        }
        std::thread::yield_now();
    }
}

/// The writer side of the lockstep: publish cycle c, wait until every reader acknowledged it.
///
/// Two phases: `cycles` latency cycles (samples of latency and publish cost; notified runs
/// settle first, see [`SETTLE`]), then up to `cycles` back-to-back cycles that give the rate.
pub(crate) fn writer_loop(ctl: &Ctl, s: &Spec, mut publish: impl FnMut(u64)) {
    ctl.word(ctl::WRITER_READY).store(1, SeqCst);
    wait_word(ctl, ctl::READERS_READY, s.readers as u64);
    let phase = Duration::from_secs_f64(s.secs / 2.0) + Duration::from_millis(100);
    let mut deadline = Instant::now() + phase;
    let (mut c, mut t_start, mut rate_from) = (0u64, 0u64, 0u64);
    loop {
        c += 1;
        if c == WARMUP + 1 {
            ctl.word(ctl::FIRST_MEASURED).store(c, SeqCst);
            // The phase starts after the warm-up, however long that took.
            deadline = Instant::now() + phase;
        }
        let latency_phase = rate_from == 0;
        if latency_phase && !s.spin {
            let t = Instant::now();
            while t.elapsed() < SETTLE {
                std::hint::spin_loop();
            }
            if !wait_readers_asleep(ctl, s.readers) {
                ctl.word(ctl::AWAKE_CYCLES).fetch_add(1, SeqCst);
            }
        }
        let (cpu0, t0) = (ctl::thread_cpu_ns(), now_ns());
        publish(c);
        let (t1, cpu1) = (now_ns(), ctl::thread_cpu_ns());
        if c > WARMUP && latency_phase {
            let i = (c - WARMUP - 1) as usize;
            ctl.sample(0, i).store(t1 - t0, SeqCst);
            ctl.sample(ctl::PUBLISH_CPU, i).store((cpu1 - cpu0).max(1), SeqCst);
        }
        let t_wait = Instant::now();
        let mut spins = 0u32;
        loop {
            let v = ctl.futex().load(SeqCst);
            if (0..s.readers).all(|r| ctl.ack(r).load(SeqCst) >= c) {
                break;
            }
            if t_wait.elapsed() > Duration::from_millis(500) {
                break; // a reader missed the entry: the next cycle goes on
            }
            if s.spin {
                spins += 1;
                if spins.is_multiple_of(64) {
                    std::thread::yield_now();
                }
            } else {
                ctl.futex_wait(v, 20);
            }
        }
        if latency_phase {
            // At least MIN_SAMPLES latency cycles unless the phase overruns five-fold.
            let measured = c.saturating_sub(WARMUP);
            let late = Instant::now() > deadline;
            if measured >= s.cycles
                || (late && measured >= MIN_SAMPLES.min(s.cycles))
                || (measured > 0 && Instant::now() > deadline + 4 * phase)
            {
                ctl.word(ctl::CYCLES).store(c - WARMUP, SeqCst);
                // Stop recording latencies: readers record only cycles below this.
                ctl.word(ctl::LAST_LATENCY).store(c, SeqCst);
                rate_from = c;
                t_start = now_ns();
                deadline = Instant::now() + phase;
            }
        } else if c - rate_from >= s.cycles
            || (Instant::now() > deadline && c - rate_from >= MIN_SAMPLES.min(s.cycles))
            || Instant::now() > deadline + 4 * phase
        {
            break;
        }
    }
    ctl.word(ctl::RATE_CYCLES).store(c - rate_from, SeqCst);
    ctl.word(ctl::ELAPSED_NS).store(now_ns() - t_start, SeqCst);
    ctl.word(ctl::STOP).store(1, SeqCst);
}

/// The reader side: `recv` hands each received payload to the closure it is given and
/// returns whether it received one.
pub(crate) fn reader_loop(ctl: &Ctl, s: &Spec, idx: usize, mut recv: impl FnMut(&mut dyn FnMut(&[u8])) -> bool) {
    ctl.reader_pid(idx).store(u64::from(std::process::id()), SeqCst);
    ctl.word(ctl::READERS_READY).fetch_add(1, SeqCst);
    let mut private = if s.imp == "copy" {
        vec![0u8; s.bytes]
    } else {
        Vec::new()
    };
    let first = |ctl: &Ctl| ctl.word(ctl::FIRST_MEASURED).load(SeqCst);
    let mut spins = 0u32;
    let mut sink = 0u64;
    while ctl.word(ctl::STOP).load(SeqCst) == 0 {
        let mut got = None;
        let received = recv(&mut |p: &[u8]| {
            let t = now_ns();
            let c = u64::from_le_bytes(p[..8].try_into().unwrap());
            let sent = u64::from_le_bytes(p[8..16].try_into().unwrap());
            if !private.is_empty() {
                private.copy_from_slice(p);
                if s.touch {
                    sink ^= checksum(&private);
                }
            } else if s.touch {
                sink ^= checksum(p);
            }
            got = Some((c, t.saturating_sub(sent)));
        });
        if let (true, Some((c, lat))) = (received, got) {
            let f = first(ctl);
            let last = ctl.word(ctl::LAST_LATENCY).load(SeqCst);
            if f > 0 && c >= f && (last == 0 || c <= last) {
                ctl.sample(1 + idx, (c - f) as usize).store(lat, SeqCst);
            }
            ctl.ack(idx).store(c, SeqCst);
            if !s.spin {
                ctl.futex_wake();
            }
        } else if s.spin {
            spins += 1;
            if spins.is_multiple_of(64) {
                std::thread::yield_now();
            }
        }
    }
    std::hint::black_box(sink);
}

/// Pins this process to one of the CPUs it may run on: the writer to the first, reader `i` to
/// the `(1 + i)`-th modulo their number (on 2 CPUs: one reader alone on the second CPU, eight
/// readers four and four). The same placement for every implementation, so that a run does not
/// depend on where the scheduler happens to put (or pack) the processes.
fn pin_to_cpu(role: &str, idx: usize) {
    // SAFETY: an all-zero cpu_set_t is the empty set; sched_getaffinity fills it.
    let mut set: libc::cpu_set_t = unsafe { core::mem::zeroed() };
    // SAFETY: `set` is a valid out-buffer of the size passed.
    if unsafe { libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0 {
        return;
    }
    // SAFETY: CPU_ISSET reads the set we own, for indices below CPU_SETSIZE.
    let cpus: Vec<usize> = (0..libc::CPU_SETSIZE as usize)
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect();
    if cpus.is_empty() {
        return;
    }
    let k = if role.ends_with("writer") { 0 } else { 1 + idx };
    // SAFETY: as above, an empty set filled with one allowed CPU.
    let mut one: libc::cpu_set_t = unsafe { core::mem::zeroed() };
    // SAFETY: the index is one of the CPUs the kernel listed, below CPU_SETSIZE.
    unsafe { libc::CPU_SET(cpus[k % cpus.len()], &mut one) };
    // SAFETY: `one` is a valid set of the size passed; failure leaves the placement as it was.
    unsafe { libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &one) };
}

/// Runs one peer process.
pub fn run_peer(role: &str, idx: usize, s: &Spec) {
    if s.pin {
        pin_to_cpu(role, idx);
    }
    let ctl = Ctl::open(&s.ctl, s.cap).expect("control file");
    match (role, s.imp.as_str()) {
        ("writer", "syncscan" | "copy") => syncscan_writer(&ctl, s),
        ("reader", "syncscan" | "copy") => syncscan_reader(&ctl, s, idx),
        ("writer", "iceoryx2") => iox_writer(&ctl, s),
        ("reader", "iceoryx2") => iox_reader(&ctl, s, idx),
        ("writer", "limit") => crate::limit::writer(&ctl, s),
        ("reader", "limit") => crate::limit::reader(&ctl, s, idx),
        ("memcpy", "limit") => crate::limit::memcpy(&ctl, s),
        ("stream-writer", _) => stream_writer(&ctl, s),
        ("stream-reader", _) => stream_reader(&ctl, s),
        other => panic!("unknown peer {other:?}"),
    }
}

fn syncscan_writer(ctl: &Ctl, s: &Spec) {
    let mut w = syncscan_shm::WriterOptions::new(&s.topic)
        .slots(SLOTS)
        .capacity(s.bytes)
        .create()
        .expect("writer");
    writer_loop(ctl, s, |c| {
        let mut loan = w.loan().expect("loan");
        loan.buf_mut()[..16].copy_from_slice(&header(c));
        loan.publish(s.bytes, syncscan_core::Stamp::from_nanos(0))
            .expect("publish");
    });
}

fn syncscan_reader(ctl: &Ctl, s: &Spec, idx: usize) {
    wait_word(ctl, ctl::WRITER_READY, 1);
    let wait = if s.spin {
        syncscan_shm::WaitMode::Spin
    } else {
        syncscan_shm::WaitMode::Futex
    };
    let mut r = syncscan_shm::SyncReader::open(
        &s.topic,
        syncscan_shm::ReaderOptions {
            wait,
            ..Default::default()
        },
    )
    .expect("reader");
    reader_loop(ctl, s, idx, |f| {
        let got = if s.spin {
            r.try_next()
        } else {
            r.next_timeout(Duration::from_millis(50))
        };
        match got {
            Ok(Some(lease)) => {
                f(lease.bytes());
                true
            }
            _ => false,
        }
    });
}

fn iox_names(s: &Spec) -> (String, String) {
    (
        format!("syncscan-bench/{}/data", s.topic),
        format!("syncscan-bench/{}/event", s.topic),
    )
}

fn iox_writer(ctl: &Ctl, s: &Spec) {
    use iceoryx2::prelude::*;
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new().create::<ipc::Service>().expect("node");
    let (data, event) = iox_names(s);
    let svc = node
        .service_builder(&data.as_str().try_into().expect("name"))
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(8)
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("service");
    let publisher = svc
        .publisher_builder()
        .initial_max_slice_len(s.bytes)
        .create()
        .expect("publisher");
    let ev = node
        .service_builder(&event.as_str().try_into().expect("name"))
        .event()
        .max_listeners(8)
        .max_notifiers(1)
        .open_or_create()
        .expect("event service");
    let notifier = ev.notifier_builder().create().expect("notifier");
    writer_loop(ctl, s, |c| {
        let mut sample = publisher.loan_slice_uninit(s.bytes).expect("loan");
        for (dst, b) in sample.payload_mut().iter_mut().zip(header(c)) {
            dst.write(b);
        }
        // SAFETY: bench-only shortcut so that iceoryx2, like syncscan, writes only the 16-byte
        // header: the rest of the slice is shared memory that the kernel zero-filled when
        // the segment was created, or that holds an earlier payload; it is never
        // uninitialized memory at the hardware level, and it is only read as plain bytes.
        let sample = unsafe { sample.assume_init() };
        sample.send().expect("send");
        if !s.spin {
            notifier.notify().expect("notify");
        }
    });
    // Wake notified readers so that they see STOP.
    let _ = notifier.notify();
}

fn iox_reader(ctl: &Ctl, s: &Spec, idx: usize) {
    use iceoryx2::prelude::*;
    set_log_level(LogLevel::Error);
    wait_word(ctl, ctl::WRITER_READY, 1);
    let node = NodeBuilder::new().create::<ipc::Service>().expect("node");
    let (data, event) = iox_names(s);
    let svc = node
        .service_builder(&data.as_str().try_into().expect("name"))
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(8)
        .subscriber_max_buffer_size(2)
        .subscriber_max_borrowed_samples(2)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .expect("service");
    let subscriber = svc.subscriber_builder().create().expect("subscriber");
    let ev = node
        .service_builder(&event.as_str().try_into().expect("name"))
        .event()
        .max_listeners(8)
        .max_notifiers(1)
        .open_or_create()
        .expect("event service");
    let listener = ev.listener_builder().create().expect("listener");
    reader_loop(ctl, s, idx, |f| {
        if let Ok(Some(sample)) = subscriber.receive() {
            f(sample.payload());
            return true;
        }
        if !s.spin {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(50));
            if let Ok(Some(sample)) = subscriber.receive() {
                f(sample.payload());
                return true;
            }
        }
        false
    });
}

/// Fifo streaming: the writer publishes as fast as it can without ever taking a slot the fifo
/// reader still needs (`loan_lossless`, retrying); the reader must receive every entry.
fn stream_writer(ctl: &Ctl, s: &Spec) {
    let mut w = syncscan_shm::WriterOptions::new(&s.topic)
        .slots(1024)
        .capacity(s.bytes)
        .create()
        .expect("writer");
    ctl.word(ctl::WRITER_READY).store(1, SeqCst);
    wait_word(ctl, ctl::READERS_READY, 1);
    let t0 = Instant::now();
    let end = t0 + Duration::from_secs_f64(s.secs);
    let mut sent = 0u64;
    while !sent.is_multiple_of(1024) || Instant::now() < end {
        match w.loan_lossless() {
            Ok(mut loan) => {
                let seq = loan.seq();
                loan.buf_mut()[..8].copy_from_slice(&seq.to_le_bytes());
                loan.publish(s.bytes, syncscan_core::Stamp::from_nanos(0))
                    .expect("publish");
                sent += 1;
            }
            Err(_) => std::thread::yield_now(),
        }
    }
    ctl.word(ctl::CYCLES).store(sent, SeqCst);
    ctl.word(ctl::ELAPSED_NS).store(t0.elapsed().as_nanos() as u64, SeqCst);
    drop(w);
}

fn stream_reader(ctl: &Ctl, s: &Spec) {
    wait_word(ctl, ctl::WRITER_READY, 1);
    let mut r = syncscan_shm::FifoReader::open(&s.topic, syncscan_shm::FifoOptions::default()).expect("fifo reader");
    ctl.word(ctl::READERS_READY).fetch_add(1, SeqCst);
    let (mut got, mut gaps, mut expect) = (0u64, 0u64, 0u64);
    let (mut t_first, mut t_last) = (0u64, 0u64);
    loop {
        match r.next_timeout(Duration::from_millis(200)) {
            Ok(Some(e)) => {
                let now = now_ns();
                if got == 0 {
                    t_first = now;
                }
                t_last = now;
                let seq = u64::from_le_bytes(e.bytes()[..8].try_into().unwrap());
                if expect != 0 && seq != expect {
                    gaps += 1;
                }
                expect = seq + 1;
                got += 1;
            }
            Ok(None) => {}
            Err(_) => break,
        }
    }
    ctl.word(ctl::RECEIVED).store(got, SeqCst);
    ctl.word(ctl::DROPPED).store(gaps + r.dropped(), SeqCst);
    ctl.word(ctl::READER_ELAPSED_NS)
        .store(t_last.saturating_sub(t_first), SeqCst);
}
