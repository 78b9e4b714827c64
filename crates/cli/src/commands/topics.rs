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
                            "name": r.name, "last_seq": r.last_seq,
                        })
                    })
                    .collect();
                serde_json::json!({
                    "topic": t, "segment": i.segment,
                    "owner_uid": i.owner_uid, "owner": i.owner_name, "mode": format!("{:04o}", i.mode),
                    "writer_pid": i.writer_pid,
                    "writer_alive": alive, "writer_state": state, "epoch": i.epoch,
                    "slots": i.slots, "capacity": i.capacity, "entries": i.written,
                    "rate_hz": rate, "steals": i.steals, "readers": readers,
                })
            }
            Err(e) => {
                let owner = admin::owner_of(t);
                serde_json::json!({
                    "topic": t, "error": e.to_string(),
                    "owner_uid": owner.map(|o| o.0),
                    "owner": owner.and_then(|o| syncscan_shm::user_name(o.0)),
                    "mode": owner.map(|o| format!("{:04o}", o.1)),
                })
            }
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
        let owner = r["owner"]
            .as_str()
            .map_or_else(|| r["owner_uid"].to_string(), str::to_owned);
        writeln!(
            std::io::stdout(),
            "{}  owner {} mode {}  writer {} ({})  {} slots x {} B  {} entries  {:.1} Hz  {} readers",
            r["topic"].as_str().unwrap_or("?"),
            owner,
            r["mode"].as_str().unwrap_or("?"),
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
                "    reader pid {}{} {} {} consumed {} dropped {}",
                rd["pid"],
                rd["name"].as_str().map_or(String::new(), |n| format!(" {n:?}")),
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

/// Runs `syncscan clean`: removes this user's buffers whose writer and readers are all dead
/// (other users' segments are kept, also when root runs it).
pub fn run_clean(a: CleanArgs) -> anyhow::Result<()> {
    let outcomes = admin::clean()?;
    let mut rows = Vec::new();
    for (topic, o) in &outcomes {
        let (action, detail) = match o {
            admin::CleanOutcome::Removed => ("removed", String::new()),
            admin::CleanOutcome::RemovedUnreadable { error } => ("removed", error.to_string()),
            admin::CleanOutcome::InUse { reason } => ("kept", reason.clone()),
            admin::CleanOutcome::Unreadable { error } => ("kept", format!("{error}; still mapped by a process")),
            admin::CleanOutcome::Foreign { owner_uid, owner_name } => (
                "kept",
                format!(
                    "owned by uid {owner_uid}{}: only its owner removes it",
                    owner_name.as_ref().map_or(String::new(), |n| format!(" ({n})"))
                ),
            ),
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
