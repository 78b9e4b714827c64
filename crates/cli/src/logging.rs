//! The one logging setup of the `syncscan` binary, for every command and node: `tracing` events
//! to stderr (under `syncscan run`, a child's stderr is its `logs/<component>.log`; the
//! supervisor's own events also go to the run's `logs/run.log`), at a level from `-v`/`-q` or
//! `RUST_LOG`, with warnings and errors rate-limited per call site.

use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::path::Path;
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

use indicatif::ProgressBar;
use tracing::{Level, Subscriber};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

/// How often one call site may log a warning or an error; the rest within the interval are
/// counted and the count is reported with the next one that passes.
pub const WARN_INTERVAL: Duration = Duration::from_secs(1);

/// The level for `verbosity` (`-v` count minus `-q` count) above a command's default.
pub fn level_name(default: Level, verbosity: i32) -> &'static str {
    const NAMES: [&str; 6] = ["off", "error", "warn", "info", "debug", "trace"];
    let base = match default {
        Level::ERROR => 1,
        Level::WARN => 2,
        Level::INFO => 3,
        Level::DEBUG => 4,
        Level::TRACE => 5,
    };
    NAMES[(base + verbosity).clamp(0, 5) as usize]
}

/// Where formatted lines go: stderr (above the progress bar while one is shown) and, once set,
/// a log file.
struct Sink {
    bar: Option<ProgressBar>,
    file: Option<std::fs::File>,
}

fn sink() -> &'static Mutex<Sink> {
    static SINK: OnceLock<Mutex<Sink>> = OnceLock::new();
    SINK.get_or_init(|| Mutex::new(Sink { bar: None, file: None }))
}

fn lock_sink() -> std::sync::MutexGuard<'static, Sink> {
    sink().lock().unwrap_or_else(|p| p.into_inner())
}

/// Shows log lines above `bar` (None: straight to stderr again).
pub fn set_bar(bar: Option<ProgressBar>) {
    lock_sink().bar = bar;
}

/// Also writes every log line to `path` (created or truncated, with its directory). Errors are returned, not
/// logged: the caller decides.
pub fn also_to_file(path: &Path) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let f = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .truncate(true)
        .open(path)?;
    lock_sink().file = Some(f);
    Ok(())
}

/// The writer the fmt layer formats into: one buffered event, written whole on drop.
struct LineWriter(Vec<u8>);

impl Write for LineWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.extend_from_slice(buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Drop for LineWriter {
    fn drop(&mut self) {
        if self.0.is_empty() {
            return;
        }
        let mut s = lock_sink();
        // A closed stderr or a full disk must not take the process down: the line is dropped.
        match &s.bar {
            Some(bar) => bar.suspend(|| {
                let _ = std::io::stderr().write_all(&self.0);
            }),
            None => {
                let _ = std::io::stderr().write_all(&self.0);
            }
        }
        if let Some(f) = s.file.as_mut() {
            let _ = f.write_all(&strip_ansi(&self.0));
        }
    }
}

/// `bytes` without ANSI escape sequences (the file copy of a coloured terminal line).
fn strip_ansi(bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == 0x1b && bytes.get(i + 1) == Some(&b'[') {
            i += 2;
            while i < bytes.len() && !(0x40..=0x7e).contains(&bytes[i]) {
                i += 1;
            }
            i += 1;
        } else {
            out.push(bytes[i]);
            i += 1;
        }
    }
    out
}

/// Drops warnings and errors of one call site and message that come within [`WARN_INTERVAL`] of
/// the last one it let through, and says how many it dropped when the next one passes. (The
/// message is part of the key: one call site logging different events, as the supervisor's
/// `crashed` and `restarting`, is not limited across them.)
#[derive(Default)]
pub struct RateLimit {
    sites: Mutex<HashMap<(tracing::callsite::Identifier, String), (Instant, u64)>>,
    interval: Duration,
}

/// Collects an event's `message` field.
struct Message(String);

impl tracing::field::Visit for Message {
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        }
    }
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

impl RateLimit {
    /// A limiter with the given interval per call site.
    pub fn new(interval: Duration) -> RateLimit {
        RateLimit {
            sites: Mutex::new(HashMap::new()),
            interval,
        }
    }

    /// Whether an event of `level` at `site` passes now; `Some(n)`: it passes and `n` of its kind
    /// were suppressed since the last one.
    pub fn admit(&self, site: tracing::callsite::Identifier, message: &str, level: Level, now: Instant) -> Option<u64> {
        if level > Level::WARN {
            return Some(0);
        }
        let key = (site, message.to_string());
        let mut sites = self.sites.lock().unwrap_or_else(|p| p.into_inner());
        match sites.get_mut(&key) {
            Some((last, suppressed)) if now.duration_since(*last) < self.interval => {
                *suppressed += 1;
                None
            }
            Some((last, suppressed)) => {
                *last = now;
                Some(std::mem::take(suppressed))
            }
            None => {
                sites.insert(key, (now, 0));
                Some(0)
            }
        }
    }
}

impl<S: Subscriber> Layer<S> for RateLimit {
    fn event_enabled(&self, event: &tracing::Event<'_>, _ctx: Context<'_, S>) -> bool {
        let m = event.metadata();
        if *m.level() > Level::WARN {
            return true;
        }
        let mut msg = Message(String::new());
        event.record(&mut msg);
        match self.admit(m.callsite(), &msg.0, *m.level(), Instant::now()) {
            None => false,
            Some(0) => true,
            Some(n) => {
                let line = format!(
                    "{} similar {} from {} suppressed in the last interval (rate limit: one per {:?})\n",
                    n,
                    m.level().as_str().to_lowercase(),
                    m.target(),
                    self.interval
                );
                drop(LineWriter(line.into_bytes()));
                true
            }
        }
    }
}

/// Installs the subscriber: `RUST_LOG` when set, else `default` moved by `verbosity`. Called once,
/// by `main`, before the command runs.
pub fn init(default: Level, verbosity: i32) {
    let filter = match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => EnvFilter::try_new(v).unwrap_or_else(|e| {
            eprintln!("warning: RUST_LOG is not a valid filter ({e}); using the default");
            EnvFilter::new(level_name(default, verbosity))
        }),
        _ => EnvFilter::new(level_name(default, verbosity)),
    };
    let fmt = tracing_subscriber::fmt::layer()
        .with_writer(|| LineWriter(Vec::new()))
        .with_ansi(std::io::stderr().is_terminal());
    let _ = tracing_subscriber::registry()
        .with(RateLimit::new(WARN_INTERVAL))
        .with(filter)
        .with(fmt)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verbosity_moves_the_default_level_and_saturates() {
        assert_eq!(level_name(Level::WARN, 0), "warn");
        assert_eq!(level_name(Level::WARN, 1), "info");
        assert_eq!(level_name(Level::WARN, 9), "trace");
        assert_eq!(level_name(Level::INFO, -1), "warn");
        assert_eq!(level_name(Level::WARN, -9), "off");
    }

    #[test]
    fn ansi_sequences_are_stripped_for_the_file() {
        assert_eq!(strip_ansi(b"\x1b[33mWARN\x1b[0m x"), b"WARN x");
    }

    struct Site(#[allow(dead_code)] u8);
    impl tracing::callsite::Callsite for Site {
        fn set_interest(&self, _: tracing::subscriber::Interest) {}
        fn metadata(&self) -> &tracing::Metadata<'_> {
            unreachable!("not called by the limiter")
        }
    }
    static SITE_A: Site = Site(1);
    static SITE_B: Site = Site(2);

    #[test]
    fn warnings_of_one_site_are_limited_and_counted() {
        let r = RateLimit::new(Duration::from_secs(1));
        let a = tracing::callsite::Identifier(&SITE_A);
        let b = tracing::callsite::Identifier(&SITE_B);
        let t0 = Instant::now();
        assert_eq!(r.admit(a.clone(), "lost", Level::WARN, t0), Some(0));
        for k in 1..=5 {
            let t = t0 + Duration::from_millis(k * 100);
            assert_eq!(r.admit(a.clone(), "lost", Level::WARN, t), None);
        }
        // Another site, another message of the same site and lower levels are not affected.
        assert_eq!(r.admit(b, "lost", Level::ERROR, t0), Some(0));
        assert_eq!(r.admit(a.clone(), "restarting", Level::WARN, t0), Some(0));
        assert_eq!(r.admit(a.clone(), "lost", Level::INFO, t0), Some(0));
        let t = t0 + Duration::from_millis(1100);
        assert_eq!(r.admit(a, "lost", Level::WARN, t), Some(5));
    }
}
