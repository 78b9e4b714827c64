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
mod limit;
mod peers;
mod remote;
mod scale;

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
        Some("scale") => {
            if let Err(e) = scale::run(&args[1..]) {
                eprintln!("error: bench scale: {e}");
                std::process::exit(1);
            }
        }
        Some("ipc") => {
            let flag = |f: &str| args.iter().any(|a| a == f);
            if flag("--help") || flag("-h") {
                println!(
                    "usage: syncscan bench ipc [--json] [--quick] [--pin] [--rounds N] [--impl A,B] \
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
            eprintln!("usage: syncscan bench ipc|remote|scale [--json] [--quick]\n\n{HELP}");
            std::process::exit(2);
        }
    }
}

const HELP: &str = "Measures the Multi-Buffer against iceoryx2 (publish-subscribe; event + \
publish-subscribe when notified), a shared-memory copy baseline and the machine's limits \
(impl limit: a raw futex ping-pong for notified rows, a cache-line ping-pong for spinning rows, \
and a memcpy of the payload, mode memcpy), across processes. \
--json prints a list of rows {impl, pattern, payload_bytes, readers, touch, p50_ns, p99_ns, \
rate_hz, publish_p50_ns, rounds, p50_spread_ns, p50_vs_limit, ...}; --quick is a shorter run \
with every row. --rounds N (default 1) runs every row N times, the implementations of a row \
interleaved round by round; each field is then the median over the rounds, and p50_spread_ns \
the [lowest, highest] of the rounds' p50s. --pin pins each process to one \
CPU (the writer to the first, reader i to the (1 + i)-th modulo the CPU count), the same for every \
implementation; by default the scheduler places (and may pack) them, as it would in use. --impl, --pattern, --bytes, \
--readers and --touch (comma-separated lists) run only the rows they select, e.g. while tuning one \
case; the fifo streaming row runs only when no filter excludes syncscan notify 16 B 1 reader. \
With SYNCSCAN_BENCH_RANKS=1 in the environment, each run with several readers also prints to \
stderr the median latency of the fastest, second fastest, ... reader of a cycle (the profile of \
the wake-up order).";

/// The implementations of a row, in the order each round runs them.
const IMPS: [&str; 4] = ["syncscan", "iceoryx2", "copy", "limit"];

/// Which rows of the grid `ipc` runs (each `None` means all), and how often.
#[derive(Default)]
struct Filter {
    rounds: Option<usize>,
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
                "--rounds" => {
                    let v = value()?;
                    out.rounds = Some(
                        v.parse()
                            .ok()
                            .filter(|&n: &usize| n >= 1)
                            .ok_or_else(|| format!("--rounds {v:?}: expected a whole number of at least 1"))?,
                    );
                }
                "--impl" => {
                    let v = value()?;
                    out.imps = Some(list(&v, |x| IMPS.contains(&x).then(|| x.to_string()), "--impl")?);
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
    /// Rounds this row is the median of.
    rounds: usize,
    /// Lowest and highest p50 of the rounds.
    p50_spread: Option<(u64, u64)>,
    /// Which limit a `limit` row measures (`futex`, `cacheline`, `memcpy`).
    limit: Option<&'static str>,
    /// This row's p50 over the p50 of the limit row of the same pattern, size, readers and
    /// touch (for `copy` rows: over that row's p50 plus the memcpy of the payload).
    vs_limit: Option<f64>,
}

impl Row {
    fn json(&self) -> serde_json::Value {
        serde_json::json!({
            "impl": self.imp, "pattern": self.pattern, "payload_bytes": self.bytes,
            "readers": self.readers, "touch": self.touch, "p50_ns": self.p50,
            "p99_ns": self.p99, "rate_hz": self.rate, "publish_p50_ns": self.publish_p50,
            "publish_cpu_p50_ns": self.publish_cpu_p50,
            "cycles": self.cycles, "mode": self.mode, "dropped": self.dropped,
            "awake_cycles": self.awake, "rounds": self.rounds,
            "p50_spread_ns": self.p50_spread.map(|(a, b)| [a, b]),
            "limit": self.limit, "p50_vs_limit": self.vs_limit,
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
    let _ = std::fs::remove_file(limit::path(&s));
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
        rounds: 1,
        p50_spread: None,
        limit: (imp == "limit").then_some(if spin { "cacheline" } else { "futex" }),
        vs_limit: None,
    }
}

/// The copy limit: one process, placed as reader 0, times copies of the payload out of shared
/// memory (see [`limit::memcpy`]).
fn run_memcpy(n: usize, bytes: usize, quick: bool, pin: bool) -> Row {
    let cycles: u64 = if quick { 400 } else { 4000 };
    let pid = std::process::id();
    let s = Spec {
        imp: "limit".into(),
        spin: false,
        bytes,
        readers: 1,
        touch: false,
        ctl: format!("/dev/shm/syncscan-bench-ctl-{pid}-{n}"),
        cap: cycles as usize,
        topic: format!("bench-{pid}-{n}"),
        cycles,
        secs: 0.0,
        pin,
    };
    let ctl = Ctl::create(&s.ctl, s.cap).expect("control file");
    let ok = wait_all(vec![spawn("memcpy", 0, &s)], Duration::from_secs(60));
    let done = (ctl.word(ctl::CYCLES).load(SeqCst) as usize).min(s.cap);
    let mut v: Vec<u64> = (0..done)
        .map(|i| ctl.sample(1, i).load(SeqCst))
        .filter(|&x| x > 0)
        .collect();
    v.sort_unstable();
    drop(ctl);
    let _ = std::fs::remove_file(&s.ctl);
    let _ = std::fs::remove_file(limit::path(&s));
    if !ok {
        eprintln!("warning: memcpy run of {bytes} B did not finish cleanly");
    }
    Row {
        imp: "limit".into(),
        pattern: "copy",
        bytes,
        readers: 1,
        touch: false,
        p50: percentile(&v, 0.5),
        p99: percentile(&v, 0.99),
        rate: 0.0,
        publish_p50: None,
        publish_cpu_p50: None,
        cycles: done as u64,
        mode: "memcpy",
        dropped: None,
        awake: None,
        rounds: 1,
        p50_spread: None,
        limit: Some("memcpy"),
        vs_limit: None,
    }
}

/// The median over rounds of the same row: every measured field the median, the counts summed,
/// the p50 spread the lowest and highest round.
fn median_row(mut rounds: Vec<Row>) -> Row {
    fn med(mut v: Vec<u64>) -> Option<u64> {
        v.sort_unstable();
        v.get(v.len() / 2).copied()
    }
    let opt = |rs: &[Row], f: fn(&Row) -> Option<u64>| med(rs.iter().filter_map(f).collect());
    let p50s: Vec<u64> = rounds.iter().filter_map(|r| r.p50).collect();
    let mut rates: Vec<f64> = rounds.iter().map(|r| r.rate).collect();
    rates.sort_by(f64::total_cmp);
    let n = rounds.len();
    let p50 = opt(&rounds, |r| r.p50);
    let p99 = opt(&rounds, |r| r.p99);
    let publish_p50 = opt(&rounds, |r| r.publish_p50);
    let publish_cpu_p50 = opt(&rounds, |r| r.publish_cpu_p50);
    let cycles = rounds.iter().map(|r| r.cycles).sum();
    let dropped = rounds.iter().map(|r| r.dropped).sum::<Option<u64>>();
    let awake = rounds.iter().map(|r| r.awake).sum::<Option<u64>>();
    let mut row = rounds.swap_remove(0);
    row.p50 = p50;
    row.p99 = p99;
    row.rate = rates[rates.len() / 2];
    row.publish_p50 = publish_p50;
    row.publish_cpu_p50 = publish_cpu_p50;
    row.cycles = cycles;
    row.dropped = dropped;
    row.awake = awake;
    row.rounds = n;
    row.p50_spread = p50s.iter().min().zip(p50s.iter().max()).map(|(a, b)| (*a, *b));
    row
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
        rounds: 1,
        p50_spread: None,
        limit: None,
        vs_limit: None,
    }
}

fn ipc(json: bool, quick: bool, pin: bool, filter: &Filter) {
    let mut rows = Vec::new();
    let mut n = 0;
    let rounds = filter.rounds.unwrap_or(1);
    let sizes: Vec<usize> = filter.bytes.clone().unwrap_or(vec![16, FRAME]);
    let emit = |row: Row, rows: &mut Vec<Row>| {
        if !json {
            print_row(&row);
        }
        rows.push(row);
    };
    for touch in [false, true] {
        for spin in [false, true] {
            for &bytes in &sizes {
                for readers in [1, 2, 4, 8] {
                    let imps: Vec<&str> = IMPS
                        .into_iter()
                        .filter(|imp| filter.keeps(imp, spin, bytes, readers, touch))
                        .collect();
                    // Round by round, every implementation once: a disturbance of the machine
                    // hits all of them alike.
                    let mut per: Vec<Vec<Row>> = imps.iter().map(|_| Vec::new()).collect();
                    for _ in 0..rounds {
                        for (k, imp) in imps.iter().enumerate() {
                            n += 1;
                            per[k].push(run_one(n, imp, spin, bytes, readers, touch, quick, pin));
                        }
                    }
                    for rs in per {
                        emit(median_row(rs), &mut rows);
                    }
                }
            }
        }
    }
    for &bytes in &sizes {
        if filter.imps.as_ref().is_none_or(|v| v.iter().any(|x| x == "limit"))
            && filter.touch.as_ref().is_none_or(|v| v.contains(&false))
        {
            let rs = (0..rounds)
                .map(|_| {
                    n += 1;
                    run_memcpy(n, bytes, quick, pin)
                })
                .collect();
            emit(median_row(rs), &mut rows);
        }
    }
    if filter.keeps("syncscan", false, 16, 1, false) {
        let rs = (0..rounds)
            .map(|_| {
                n += 1;
                run_stream(n, quick, pin)
            })
            .collect();
        emit(median_row(rs), &mut rows);
    }
    set_vs_limit(&mut rows);
    if json {
        println!("{}", serde_json::Value::Array(rows.iter().map(Row::json).collect()));
    } else {
        print_ratios(&rows);
        println!("(each field the median of {rounds} interleaved round(s); [a-b] the lowest and highest p50)");
    }
}

/// The limit a row's p50 is compared with: the limit row of the same pattern, size, readers and
/// touch; for `copy` rows that row's p50 plus one memcpy of the payload.
fn limit_p50(rows: &[Row], r: &Row) -> Option<u64> {
    let base = find(rows, "limit", r.pattern, r.bytes, r.readers, r.touch)?.p50?;
    if r.imp == "copy" {
        let m = rows
            .iter()
            .find(|m| m.mode == "memcpy" && m.bytes == r.bytes)
            .and_then(|m| m.p50)?;
        return Some(base + m);
    }
    Some(base)
}

fn set_vs_limit(rows: &mut [Row]) {
    let ratios: Vec<Option<f64>> = rows
        .iter()
        .map(|r| {
            if r.mode != "lockstep" {
                return None;
            }
            let l = limit_p50(rows, r)?;
            Some(r.p50? as f64 / l.max(1) as f64)
        })
        .collect();
    for (r, v) in rows.iter_mut().zip(ratios) {
        r.vs_limit = v.map(|x| (x * 100.0).round() / 100.0);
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
    let spread = r.p50_spread.filter(|_| r.rounds > 1).map_or(String::new(), |(a, b)| {
        format!(" [{}-{}]", fmt_ns(Some(a)), fmt_ns(Some(b)))
    });
    let imp = match r.limit {
        Some(l) => format!("limit:{l}"),
        None => r.imp.clone(),
    };
    println!(
        "{:<15} {:<6} {:>8} B  {} rd  {:<5} p50 {:>9}{spread}  p99 {:>9}  rate {:>10.0} Hz  publish p50 {:>8} (cpu {:>7})  ({} {}{})",
        imp,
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
    let limited: Vec<&Row> = rows
        .iter()
        .filter(|r| r.vs_limit.is_some() && r.imp != "limit")
        .collect();
    if !limited.is_empty() {
        println!(
            "\np50 / limit in this run (futex ping-pong for notify, cache-line ping-pong for spin; copy: + memcpy):"
        );
        for r in limited {
            println!(
                "  {:<9} {:<6} {:>8} B {} rd {:<5}: {:.2}x",
                r.imp,
                r.pattern,
                r.bytes,
                r.readers,
                if r.touch { "touch" } else { "-" },
                r.vs_limit.unwrap_or(0.0)
            );
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(imp: &str, pattern: &'static str, readers: usize, p50: u64) -> Row {
        Row {
            imp: imp.into(),
            pattern,
            bytes: FRAME,
            readers,
            touch: false,
            p50: Some(p50),
            p99: Some(p50 * 2),
            rate: p50 as f64,
            publish_p50: Some(p50 / 10),
            publish_cpu_p50: None,
            cycles: 100,
            mode: "lockstep",
            dropped: None,
            awake: Some(1),
            rounds: 1,
            p50_spread: None,
            limit: None,
            vs_limit: None,
        }
    }

    #[test]
    fn median_row_takes_the_median_and_the_spread_of_the_rounds() {
        let m = median_row(vec![
            row("syncscan", "notify", 1, 30),
            row("syncscan", "notify", 1, 10),
            row("syncscan", "notify", 1, 20),
        ]);
        assert_eq!((m.p50, m.p99, m.publish_p50), (Some(20), Some(40), Some(2)));
        assert_eq!(m.rate, 20.0);
        assert_eq!(
            (m.rounds, m.p50_spread, m.cycles, m.awake),
            (3, Some((10, 30)), 300, Some(3))
        );
        assert_eq!(m.publish_cpu_p50, None);
        let one = median_row(vec![row("copy", "spin", 2, 7)]);
        assert_eq!((one.p50, one.rounds, one.p50_spread), (Some(7), 1, Some((7, 7))));
    }

    #[test]
    fn ratios_to_the_limit_use_the_matching_limit_row() {
        let mut memcpy = row("limit", "copy", 1, 100);
        memcpy.mode = "memcpy";
        let mut rows = vec![
            row("syncscan", "notify", 1, 130),
            row("syncscan", "notify", 8, 500),
            row("copy", "notify", 1, 300),
            row("iceoryx2", "spin", 1, 90),
            row("limit", "notify", 1, 100),
            row("limit", "spin", 1, 60),
            memcpy,
        ];
        set_vs_limit(&mut rows);
        let v: Vec<Option<f64>> = rows.iter().map(|r| r.vs_limit).collect();
        // 8 readers have no limit row here; copy rows are over futex + memcpy; the memcpy row
        // itself has no ratio.
        assert_eq!(
            v,
            vec![Some(1.3), None, Some(1.5), Some(1.5), Some(1.0), Some(1.0), None]
        );
    }

    #[test]
    fn rounds_and_the_limit_impl_are_parsed() {
        let args = |a: &[&str]| a.iter().map(|s| (*s).to_owned()).collect::<Vec<_>>();
        let f = Filter::parse(&args(&["--rounds", "5", "--impl", "limit,syncscan"])).unwrap();
        assert_eq!(f.rounds, Some(5));
        assert!(f.keeps("limit", true, 16, 1, false) && !f.keeps("copy", true, 16, 1, false));
        assert!(Filter::parse(&args(&["--rounds", "0"])).is_err());
        assert!(Filter::parse(&args(&["--rounds"])).is_err());
        assert!(Filter::parse(&args(&["--impl", "other"])).is_err());
    }
}
