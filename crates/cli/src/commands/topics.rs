//! `syncscan topics` and `syncscan clean`: list and tend the Multi-Buffers of this machine.

use std::io::Write as _;
use std::time::{Duration, Instant};
use syncscan_shm::{admin, WriterStatus};

/// Arguments of `syncscan topics`.
#[derive(Debug, clap::Args)]
pub struct TopicsArgs {
    /// Print one JSON document (a list of buffers).
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `syncscan clean`.
#[derive(Debug, clap::Args)]
pub struct CleanArgs {
    /// Print one JSON document.
    #[arg(long)]
    pub json: bool,
}

/// Runs `syncscan topics`: one row per buffer, with a rate measured over half a second.
pub fn run_topics(a: TopicsArgs) -> anyhow::Result<()> {
    let topics = admin::list_topics()?;
    let before: Vec<_> = topics.iter().map(|t| admin::inspect(t).ok()).collect();
    let t0 = Instant::now();
    if !topics.is_empty() {
        std::thread::sleep(Duration::from_millis(500));
    }
    let dt = t0.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    for (t, b) in topics.iter().zip(before) {
        let row = match admin::inspect(t) {
            Ok(i) => {
                let rate = b.map_or(0.0, |b| i.written.saturating_sub(b.written) as f64 / dt);
                let (state, alive) = match i.writer {
                    WriterStatus::Alive { .. } => ("alive", true),
                    WriterStatus::Closed => ("closed", false),
                    WriterStatus::Dead { .. } => ("dead", false),
                };
                let readers: Vec<_> = i
                    .readers
                    .iter()
                    .map(|r| {
                        serde_json::json!({
                            "pid": r.pid, "alive": r.alive,
                            "pattern": r.pattern.map(|p| p.name()),
                            "consumed": r.consumed, "dropped": r.dropped,
                        })
                    })
                    .collect();
                serde_json::json!({
                    "topic": t, "segment": i.segment, "writer_pid": i.writer_pid,
                    "writer_alive": alive, "writer_state": state, "epoch": i.epoch,
                    "slots": i.slots, "capacity": i.capacity, "entries": i.written,
                    "rate_hz": rate, "steals": i.steals, "readers": readers,
                })
            }
            Err(e) => serde_json::json!({ "topic": t, "error": e.to_string() }),
        };
        rows.push(row);
    }
    if a.json {
        writeln!(std::io::stdout(), "{}", serde_json::Value::Array(rows))?;
        return Ok(());
    }
    if rows.is_empty() {
        writeln!(std::io::stdout(), "no Multi-Buffers in /dev/shm")?;
    }
    for r in rows {
        if let Some(e) = r.get("error") {
            writeln!(
                std::io::stdout(),
                "{}  UNREADABLE: {}",
                r["topic"].as_str().unwrap_or("?"),
                e.as_str().unwrap_or("?")
            )?;
            continue;
        }
        let readers = r["readers"].as_array().map_or(0, Vec::len);
        writeln!(
            std::io::stdout(),
            "{}  writer {} ({})  {} slots x {} B  {} entries  {:.1} Hz  {} readers",
            r["topic"].as_str().unwrap_or("?"),
            r["writer_pid"],
            r["writer_state"].as_str().unwrap_or("?"),
            r["slots"],
            r["capacity"],
            r["entries"],
            r["rate_hz"].as_f64().unwrap_or(0.0),
            readers
        )?;
        for rd in r["readers"].as_array().into_iter().flatten() {
            writeln!(
                std::io::stdout(),
                "    reader pid {} {} {} consumed {} dropped {}",
                rd["pid"],
                if rd["alive"].as_bool() == Some(true) {
                    "alive"
                } else {
                    "dead"
                },
                rd["pattern"].as_str().unwrap_or("?"),
                rd["consumed"],
                rd["dropped"]
            )?;
        }
    }
    Ok(())
}

/// Runs `syncscan clean`: removes buffers whose writer and readers are all dead.
pub fn run_clean(a: CleanArgs) -> anyhow::Result<()> {
    let outcomes = admin::clean()?;
    let mut rows = Vec::new();
    for (topic, o) in &outcomes {
        let (action, detail) = match o {
            admin::CleanOutcome::Removed => ("removed", String::new()),
            admin::CleanOutcome::RemovedUnreadable { error } => ("removed", error.to_string()),
            admin::CleanOutcome::InUse { reason } => ("kept", reason.clone()),
            admin::CleanOutcome::Unreadable { error } => ("kept", format!("{error}; still mapped by a process")),
            _ => ("kept", "unknown".into()),
        };
        if !a.json {
            writeln!(
                std::io::stdout(),
                "{action} {topic}{}",
                if detail.is_empty() {
                    String::new()
                } else {
                    format!(" ({detail})")
                }
            )?;
        }
        rows.push(serde_json::json!({ "topic": topic, "action": action, "detail": detail }));
    }
    if a.json {
        writeln!(std::io::stdout(), "{}", serde_json::Value::Array(rows))?;
    } else if outcomes.is_empty() {
        writeln!(std::io::stdout(), "no Multi-Buffers in /dev/shm")?;
    }
    Ok(())
}
