//! `syncscan run PIPELINE.toml`: run a declarative pipeline (see `syncscan_pipeline::config`
//! and `examples/*.toml`) under the supervisor: every component a child process (`--in-process`:
//! a thread), crashed components restarted with backoff, Ctrl-C/SIGTERM stopping applications,
//! then the recorder, then the sources, and no Multi-Buffer of the run left behind. Prints the
//! per-stream summary (`--json`: the `summary.json` document, a contract: fields may be added,
//! not renamed).

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use syncscan_pipeline::{Pipeline, RunOptions};

/// Arguments of `syncscan run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The pipeline file (TOML).
    pub pipeline: PathBuf,
    /// Output directory (recording, model, report, summary, logs, stats).
    #[arg(long, default_value = "syncscan-run")]
    pub out: PathBuf,
    /// Seconds to run (default: the pipeline's `seconds`).
    #[arg(long, value_name = "S")]
    pub seconds: Option<f64>,
    /// Run every component as a thread of this process instead of a child process (remote
    /// channels and replays stay processes).
    #[arg(long)]
    pub in_process: bool,
    /// Serve the Foxglove WebSocket live view (at 127.0.0.1:8765 or `--live=HOST:PORT`);
    /// needs a `[record]` section.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1, require_equals = true, default_missing_value = "127.0.0.1:8765")]
    pub live: Option<String>,
    /// Only validate the file and print what would run.
    #[arg(long)]
    pub check: bool,
    /// Print the summary as one JSON document on stdout (no progress bar).
    #[arg(long)]
    pub json: bool,
    /// Instance name: topics `<pipeline>-NAME.<stream>` instead of `<pipeline>.<stream>`, so
    /// that this run can run beside another run of the same pipeline on this machine (which is
    /// otherwise refused).
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
}

/// Applies the command-line overrides to a validated pipeline.
pub fn apply_overrides(p: &mut Pipeline, seconds: Option<f64>, live: Option<String>) -> anyhow::Result<()> {
    if let Some(s) = seconds {
        anyhow::ensure!(
            s.is_finite() && s > 0.0 && s <= 86_400.0,
            "--seconds {s} must be a positive number of seconds (at most a day)"
        );
        p.seconds = s;
        p.warmup = p.warmup.min(s / 2.0);
    }
    if let Some(l) = live {
        anyhow::ensure!(l.parse::<std::net::SocketAddr>().is_ok(), "--live={l} is not HOST:PORT");
        anyhow::ensure!(p.record.is_some(), "--live needs a [record] section in the pipeline");
        p.live = Some(l);
    }
    Ok(())
}

/// Runs a validated pipeline with a progress bar and prints the summary.
pub fn execute(
    p: &Pipeline,
    out: &std::path::Path,
    in_process: bool,
    json: bool,
    instance: Option<&str>,
) -> anyhow::Result<()> {
    let mut opts = RunOptions::new(p, out).context("find the syncscan executable")?;
    if let Some(i) = instance {
        opts = opts.with_instance(i)?;
    }
    opts.in_process = in_process;
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).context("install signal handler")?;
    }
    eprintln!(
        "syncscan run: pipeline {}, {} sensors, {} apps, {:.1} s, topics {}.*, output {}",
        p.name,
        p.sensors.len(),
        p.apps.len(),
        p.seconds,
        opts.prefix,
        out.display()
    );
    let bar = if json {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new((p.seconds * 10.0).round() as u64);
        b.set_style(ProgressStyle::with_template("{bar:40} {msg}").unwrap_or_else(|_| ProgressStyle::default_bar()));
        b
    };
    // Supervisor events (starts, crashes, restarts, stops) are logged above the bar, and into
    // the run's logs/run.log next to each component's own log (its stderr).
    crate::logging::set_bar(Some(bar.clone()));
    crate::logging::also_to_file(&out.join("logs").join("run.log"))
        .with_context(|| format!("creating {}/logs/run.log", out.display()))?;
    let (summary, _) = syncscan_pipeline::run::run(p, &opts, &stop, |t, st| {
        bar.set_position((t * 10.0) as u64);
        let running = st
            .components
            .iter()
            .filter(|c| c.state == syncscan_pipeline::supervisor::State::Running)
            .count();
        let restarts: u32 = st.components.iter().map(|c| c.restarts).sum();
        bar.set_message(format!(
            "{t:5.1}/{:.0} s, {running}/{} running, {restarts} restarts",
            p.seconds,
            st.components.len()
        ));
    })?;
    bar.finish_and_clear();
    crate::logging::set_bar(None);
    if json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", syncscan_pipeline::summary::table(&summary));
    }
    let failed: Vec<&String> = summary
        .exits
        .iter()
        .filter(|(_, e)| e.as_str() != "ok")
        .map(|(c, _)| c)
        .collect();
    anyhow::ensure!(
        !summary.interrupted,
        "interrupted (the outputs of the part that ran are written)"
    );
    anyhow::ensure!(
        failed.is_empty(),
        "components did not end cleanly: {failed:?} (see {}/logs)",
        out.display()
    );
    Ok(())
}

/// Runs `syncscan run`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let mut p = Pipeline::load(&a.pipeline)?;
    apply_overrides(&mut p, a.seconds, a.live)?;
    if a.check {
        let doc = serde_json::json!({
            "pipeline": p.name,
            "seconds": p.seconds,
            "sensors": p.sensors.iter().map(|s| serde_json::json!({"name": s.name, "kind": s.kind, "slots": s.slots})).collect::<Vec<_>>(),
            "apps": p.apps.iter().map(|x| serde_json::json!({
                "name": x.name, "node": x.node,
                "inputs": x.inputs.iter().map(|i| format!("{}:{}", i.topic, i.pattern.name())).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        });
        if a.json {
            println!("{}", serde_json::to_string_pretty(&doc)?);
        } else {
            println!("{}: valid", a.pipeline.display());
        }
        return Ok(());
    }
    execute(&p, &a.out, a.in_process, a.json, a.instance.as_deref())
}
