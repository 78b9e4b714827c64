//! `syncscan-bench`: comparative benchmarks of syncscan, run as `syncscan bench ...`.
//!
//! `syncscan-bench ipc [--json] [--quick]` measures, across processes on this machine, the
//! one-way latency (p50, p99), the lockstep cycle rate and the writer's publish cost of the
//! Multi-Buffer next to iceoryx2 and a shared-memory copy baseline, for 16 B and 1,351,680 B
//! (one 768x576 RGB frame) payloads, 1, 2, 4 and 8 readers, notified and spinning readers,
//! with and without the readers touching (checksumming) every byte; plus a fifo streaming run
//! of 16 B entries to one reader that must receive every entry.
//!
//! A *cycle* is: the writer publishes one entry (16-byte header: cycle number and send time
//! from `CLOCK_MONOTONIC`), every reader receives it, records `now - send time`, does its
//! work, and acknowledges through a control block; then the next cycle starts. The peers are
//! separate processes (this binary re-executed as `syncscan-bench peer ...`).

mod ctl;
mod peers;
mod remote;

use ctl::Ctl;
use peers::Spec;
use std::process::{Command, Stdio};
use std::sync::atomic::Ordering::SeqCst;
use std::time::{Duration, Instant};

const FRAME: usize = 1_351_680;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("peer") => {
            let role = &args[1];
            let idx: usize = args[2].parse().expect("index");
            peers::run_peer(role, idx, &Spec::from_args(&args[3..]));
        }
        Some("remote") => {
            if let Err(e) = remote::run(&args[1..]) {
                eprintln!("error: bench remote: {e}");
                std::process::exit(1);
            }
        }
        Some("ipc") => {
            let flag = |f: &str| args.iter().any(|a| a == f);
            if flag("--help") || flag("-h") {
                println!(
                    "usage: syncscan bench ipc [--json] [--quick] [--pin] [--impl A,B] \
                     [--pattern notify|spin] [--bytes N,M] [--readers N,M] [--touch yes|no]\n\n{}",
                    HELP
                );
                return;
            }
            match Filter::parse(&args[1..]) {
                Ok(filter) => ipc(flag("--json"), flag("--quick"), flag("--pin"), &filter),
                Err(e) => {
                    eprintln!("error: bench ipc: {e}");
                    std::process::exit(2);
                }
            }
        }
        _ => {
            eprintln!("usage: syncscan bench ipc|remote [--json] [--quick]\n\n{HELP}");
            std::process::exit(2);
        }
    }
}

const HELP: &str = "Measures the Multi-Buffer against iceoryx2 (publish-subscribe; event + \
publish-subscribe when notified) and a shared-memory copy baseline, across processes. \
--json prints a list of rows {impl, pattern, payload_bytes, readers, touch, p50_ns, p99_ns, \
rate_hz, publish_p50_ns}; --quick is a shorter run with every row. --pin pins each process to one \
CPU (the writer to the first, reader i to the (1 + i)-th modulo the CPU count), the same for every \
implementation; by default the scheduler places (and may pack) them, as it would in use. --impl, --pattern, --bytes, \
--readers and --touch (comma-separated lists) run only the rows they select, e.g. while tuning one \
case; the fifo streaming row runs only when no filter excludes syncscan notify 16 B 1 reader. \
With SYNCSCAN_BENCH_RANKS=1 in the environment, each run with several readers also prints to \
stderr the median latency of the fastest, second fastest, ... reader of a cycle (the profile of \
the wake-up order).";

/// Which rows of the grid `ipc` runs (each `None` means all).
#[derive(Default)]
struct Filter {
    imps: Option<Vec<String>>,
    patterns: Option<Vec<String>>,
    bytes: Option<Vec<usize>>,
    readers: Option<Vec<usize>>,
    touch: Option<Vec<bool>>,
}

impl Filter {
    fn parse(args: &[String]) -> Result<Filter, String> {
        fn list<T>(v: &str, f: impl Fn(&str) -> Option<T>, what: &str) -> Result<Vec<T>, String> {
            v.split(',')
                .map(|x| f(x.trim()).ok_or_else(|| format!("{what}: cannot use {x:?}")))
                .collect()
        }
        let mut out = Filter::default();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = || it.next().cloned().ok_or_else(|| format!("{a} needs a value"));
            match a.as_str() {
                "--json" | "--quick" | "--pin" => {}
                "--impl" => {
                    let v = value()?;
                    out.imps = Some(list(
                        &v,
                        |x| ["syncscan", "iceoryx2", "copy"].contains(&x).then(|| x.to_string()),
                        "--impl",
                    )?);
                }
                "--pattern" => {
                    let v = value()?;
                    out.patterns = Some(list(
                        &v,
                        |x| ["notify", "spin"].contains(&x).then(|| x.to_string()),
                        "--pattern",
                    )?);
                }
                "--bytes" => {
                    out.bytes = Some(list(
                        &value()?,
                        |x| x.parse().ok().filter(|&b: &usize| b >= 16),
                        "--bytes (at least 16)",
                    )?)
                }
                "--readers" => {
                    out.readers = Some(list(
                        &value()?,
                        |x| x.parse().ok().filter(|r: &usize| (1..=8).contains(r)),
                        "--readers (1 to 8)",
                    )?)
                }
                "--touch" => {
                    out.touch = Some(list(
                        &value()?,
                        |x| match x {
                            "yes" => Some(true),
                            "no" => Some(false),
                            _ => None,
                        },
                        "--touch (yes or no)",
                    )?)
                }
                other => return Err(format!("unknown option {other:?}")),
            }
        }
        Ok(out)
    }

    fn keeps(&self, imp: &str, spin: bool, bytes: usize, readers: usize, touch: bool) -> bool {
        let pattern = if spin { "spin" } else { "notify" };
        self.imps.as_ref().is_none_or(|v| v.iter().any(|x| x == imp))
            && self.patterns.as_ref().is_none_or(|v| v.iter().any(|x| x == pattern))
            && self.bytes.as_ref().is_none_or(|v| v.contains(&bytes))
            && self.readers.as_ref().is_none_or(|v| v.contains(&readers))
            && self.touch.as_ref().is_none_or(|v| v.contains(&touch))
    }
}

struct Row {
    imp: String,
    pattern: &'static str,
    bytes: usize,
    readers: usize,
    touch: bool,
    p50: Option<u64>,
    p99: Option<u64>,
    rate: f64,
    publish_p50: Option<u64>,
    publish_cpu_p50: Option<u64>,
    cycles: u64,
    mode: &'static str,
    dropped: Option<u64>,
    /// Latency cycles published while a reader was not asleep (notified runs only).
    awake: Option<u64>,
}

impl Row {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "impl": self.imp, "pattern": self.pattern, "payload_bytes": self.bytes,
            "readers": self.readers, "touch": self.touch, "p50_ns": self.p50,
            "p99_ns": self.p99, "rate_hz": self.rate, "publish_p50_ns": self.publish_p50,
            "publish_cpu_p50_ns": self.publish_cpu_p50,
            "cycles": self.cycles, "mode": self.mode, "dropped": self.dropped,
            "awake_cycles": self.awake,
        })
    }
}

fn percentile(sorted: &[u64], p: f64) -> Option<u64> {
    if sorted.is_empty() {
        return None;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    Some(sorted[i])
}

fn spawn(role: &str, idx: usize, s: &Spec) -> std::process::Child {
    Command::new(std::env::current_exe().expect("exe"))
        .arg("peer")
        .arg(role)
        .arg(idx.to_string())
        .args(s.to_args())
        .stdin(Stdio::null())
        .spawn()
        .expect("spawn peer")
}

fn wait_all(children: Vec<std::process::Child>, limit: Duration) -> bool {
    let t0 = Instant::now();
    let mut ok = true;
    for mut c in children {
        loop {
            match c.try_wait() {
                Ok(Some(st)) => {
                    ok &= st.success();
                    break;
                }
                Ok(None) if t0.elapsed() < limit => std::thread::sleep(Duration::from_millis(5)),
                _ => {
                    let _ = c.kill();
                    let _ = c.wait();
                    ok = false;
                    break;
                }
            }
        }
    }
    ok
}

#[allow(clippy::too_many_arguments)]
fn run_one(n: usize, imp: &str, spin: bool, bytes: usize, readers: usize, touch: bool, quick: bool, pin: bool) -> Row {
    let cycles: u64 = match (quick, bytes > 4096) {
        (true, false) => 3000,
        (true, true) => 400,
        (false, false) => 30_000,
        (false, true) => 4000,
    };
    let secs = if quick { 0.4 } else { 2.5 };
    let cap = cycles as usize + 64;
    let pid = std::process::id();
    let s = Spec {
        imp: imp.into(),
        spin,
        bytes,
        readers,
        touch,
        ctl: format!("/dev/shm/syncscan-bench-ctl-{pid}-{n}"),
        cap,
        topic: format!("bench-{pid}-{n}"),
        cycles,
        secs,
        pin,
    };
    let ctl = Ctl::create(&s.ctl, cap).expect("control file");
    let mut kids = vec![spawn("writer", 0, &s)];
    kids.extend((0..readers).map(|r| spawn("reader", r, &s)));
    let ok = wait_all(kids, Duration::from_secs_f64(secs + 60.0));
    let done = ctl.word(ctl::CYCLES).load(SeqCst);
    let rate_cycles = ctl.word(ctl::RATE_CYCLES).load(SeqCst);
    let awake = ctl.word(ctl::AWAKE_CYCLES).load(SeqCst);
    let elapsed = ctl.word(ctl::ELAPSED_NS).load(SeqCst);
    let n_samples = (done as usize).min(cap);
    let mut pubs: Vec<u64> = (0..n_samples)
        .map(|i| ctl.sample(0, i).load(SeqCst))
        .filter(|&v| v > 0)
        .collect();
    pubs.sort_unstable();
    let mut cpu: Vec<u64> = (0..n_samples)
        .map(|i| ctl.sample(ctl::PUBLISH_CPU, i).load(SeqCst))
        .filter(|&v| v > 0)
        .collect();
    cpu.sort_unstable();
    let mut lats: Vec<u64> = (0..readers)
        .flat_map(|r| (0..n_samples).map(move |i| (r, i)))
        .map(|(r, i)| ctl.sample(1 + r, i).load(SeqCst))
        .filter(|&v| v > 0)
        .collect();
    lats.sort_unstable();
    if std::env::var_os("SYNCSCAN_BENCH_RANKS").is_some() && readers > 1 {
        // Diagnostic: the median over cycles of the k-th fastest reader's latency (the wake-up
        // order's profile), printed to stderr.
        let mut by_rank: Vec<Vec<u64>> = vec![Vec::new(); readers];
        for i in 0..n_samples {
            let mut c: Vec<u64> = (0..readers).map(|r| ctl.sample(1 + r, i).load(SeqCst)).collect();
            if c.iter().all(|&v| v > 0) {
                c.sort_unstable();
                for (k, v) in c.into_iter().enumerate() {
                    by_rank[k].push(v);
                }
            }
        }
        let med: Vec<String> = by_rank
            .iter_mut()
            .map(|v| {
                v.sort_unstable();
                percentile(v, 0.5).map_or("-".into(), |x| format!("{:.1}", x as f64 / 1e3))
            })
            .collect();
        eprintln!(
            "ranks {imp} {} {bytes} B {readers} rd: median us by rank [{}]",
            if spin { "spin" } else { "notify" },
            med.join(", ")
        );
    }
    drop(ctl);
    let _ = std::fs::remove_file(&s.ctl);
    let _ = syncscan_shm::admin::remove(&s.topic);
    if !ok {
        eprintln!(
            "warning: run {imp}/{}/{bytes}/{readers} did not finish cleanly",
            if spin { "spin" } else { "notify" }
        );
    }
    Row {
        imp: imp.into(),
        pattern: if spin { "spin" } else { "notify" },
        bytes,
        readers,
        touch,
        p50: percentile(&lats, 0.5),
        p99: percentile(&lats, 0.99),
        rate: if elapsed > 0 {
            rate_cycles as f64 * 1e9 / elapsed as f64
        } else {
            0.0
        },
        publish_p50: percentile(&pubs, 0.5),
        publish_cpu_p50: percentile(&cpu, 0.5),
        cycles: done,
        mode: "lockstep",
        dropped: None,
        awake: (!spin).then_some(awake),
    }
}

fn run_stream(n: usize, quick: bool, pin: bool) -> Row {
    let pid = std::process::id();
    let s = Spec {
        imp: "syncscan".into(),
        spin: false,
        bytes: 16,
        readers: 1,
        touch: false,
        ctl: format!("/dev/shm/syncscan-bench-ctl-{pid}-{n}"),
        cap: 1,
        topic: format!("bench-{pid}-{n}"),
        cycles: 0,
        secs: if quick { 1.0 } else { 3.0 },
        pin,
    };
    let ctl = Ctl::create(&s.ctl, 1).expect("control file");
    let kids = vec![spawn("stream-writer", 0, &s), spawn("stream-reader", 0, &s)];
    wait_all(kids, Duration::from_secs(60));
    let sent = ctl.word(ctl::CYCLES).load(SeqCst);
    let got = ctl.word(ctl::RECEIVED).load(SeqCst);
    let dropped = ctl.word(ctl::DROPPED).load(SeqCst) + sent.saturating_sub(got);
    let elapsed = ctl.word(ctl::READER_ELAPSED_NS).load(SeqCst);
    drop(ctl);
    let _ = std::fs::remove_file(&s.ctl);
    let _ = syncscan_shm::admin::remove(&s.topic);
    Row {
        imp: "syncscan".into(),
        pattern: "notify",
        bytes: 16,
        readers: 1,
        touch: false,
        p50: None,
        p99: None,
        rate: if elapsed > 0 {
            got as f64 * 1e9 / elapsed as f64
        } else {
            0.0
        },
        publish_p50: None,
        publish_cpu_p50: None,
        cycles: got,
        mode: "fifo_stream",
        dropped: Some(dropped),
        awake: None,
    }
}

fn ipc(json: bool, quick: bool, pin: bool, filter: &Filter) {
    let mut rows = Vec::new();
    let mut n = 0;
    let sizes: Vec<usize> = filter.bytes.clone().unwrap_or(vec![16, FRAME]);
    for touch in [false, true] {
        for spin in [false, true] {
            for &bytes in &sizes {
                for readers in [1, 2, 4, 8] {
                    for imp in ["syncscan", "iceoryx2", "copy"] {
                        if !filter.keeps(imp, spin, bytes, readers, touch) {
                            continue;
                        }
                        n += 1;
                        let row = run_one(n, imp, spin, bytes, readers, touch, quick, pin);
                        if !json {
                            print_row(&row);
                        }
                        rows.push(row);
                    }
                }
            }
        }
    }
    if filter.keeps("syncscan", false, 16, 1, false) {
        n += 1;
        let stream = run_stream(n, quick, pin);
        if !json {
            print_row(&stream);
        }
        rows.push(stream);
    }
    if json {
        println!("{}", serde_json::Value::Array(rows.iter().map(Row::json).collect()));
    } else {
        print_ratios(&rows);
    }
}

fn fmt_ns(v: Option<u64>) -> String {
    v.map_or("-".into(), |v| {
        if v >= 10_000 {
            format!("{:.1}us", v as f64 / 1000.0)
        } else {
            format!("{v}ns")
        }
    })
}

fn print_row(r: &Row) {
    println!(
        "{:<9} {:<6} {:>8} B  {} rd  {:<5} p50 {:>9}  p99 {:>9}  rate {:>10.0} Hz  publish p50 {:>8} (cpu {:>7})  ({} {}{})",
        r.imp,
        r.pattern,
        r.bytes,
        r.readers,
        if r.touch { "touch" } else { "-" },
        fmt_ns(r.p50),
        fmt_ns(r.p99),
        r.rate,
        fmt_ns(r.publish_p50),
        fmt_ns(r.publish_cpu_p50),
        r.cycles,
        r.mode,
        r.dropped.map_or(String::new(), |d| format!(", dropped {d}")),
    );
    if let Some(a) = r.awake.filter(|&a| a > 0) {
        println!("          ({a} latency cycles published before every reader was asleep)");
    }
}

fn find<'a>(rows: &'a [Row], imp: &str, pattern: &str, bytes: usize, readers: usize, touch: bool) -> Option<&'a Row> {
    rows.iter().find(|r| {
        r.mode == "lockstep"
            && r.imp == imp
            && r.pattern == pattern
            && r.bytes == bytes
            && r.readers == readers
            && r.touch == touch
    })
}

fn ratio(a: Option<u64>, b: Option<u64>) -> String {
    match (a, b) {
        (Some(a), Some(b)) if b > 0 => format!("{:.2}", a as f64 / b as f64),
        _ => "-".into(),
    }
}

fn print_ratios(rows: &[Row]) {
    println!("\nratios in this run (syncscan / peer):");
    for touch in [false, true] {
        for bytes in [16, FRAME] {
            for readers in [1, 8] {
                let s_n = find(rows, "syncscan", "notify", bytes, readers, touch);
                let i_n = find(rows, "iceoryx2", "notify", bytes, readers, touch);
                let s_s = find(rows, "syncscan", "spin", bytes, readers, touch);
                let i_s = find(rows, "iceoryx2", "spin", bytes, readers, touch);
                let c_n = find(rows, "copy", "notify", bytes, readers, touch);
                println!(
                    "  {bytes:>8} B {readers} rd {:<5}: notify p50 vs iceoryx2 {}  spin p50 vs iceoryx2 {}  notify rate vs copy {}  vs iceoryx2 {}",
                    if touch { "touch" } else { "-" },
                    ratio(s_n.and_then(|r| r.p50), i_n.and_then(|r| r.p50)),
                    ratio(s_s.and_then(|r| r.p50), i_s.and_then(|r| r.p50)),
                    ratio(s_n.map(|r| r.rate as u64), c_n.map(|r| r.rate as u64)),
                    ratio(s_n.map(|r| r.rate as u64), i_n.map(|r| r.rate as u64)),
                );
            }
        }
    }
    for pattern in ["notify", "spin"] {
        for bytes in [16, FRAME] {
            let one = find(rows, "syncscan", pattern, bytes, 1, false);
            let eight = find(rows, "syncscan", pattern, bytes, 8, false);
            println!(
                "  publish cost 8 rd / 1 rd ({pattern}, {bytes} B): wall {}  cpu {}",
                ratio(eight.and_then(|r| r.publish_p50), one.and_then(|r| r.publish_p50)),
                ratio(
                    eight.and_then(|r| r.publish_cpu_p50),
                    one.and_then(|r| r.publish_cpu_p50)
                ),
            );
        }
    }
}
