//! The summary of a run: one row per stream (rate, entries, drops, latency from acquisition to
//! consumption, stamp error against the simulation's truth), the applications' figures and the
//! supervisor's restarts, gathered from the components' stats files; written as
//! `summary.json` and rendered into the HTML report.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::config::{NodeKind, Pattern, Pipeline, RecordFormat};
use crate::files::{export_rosbag2, model_path, RunFiles, ROSBAG2_DIR};
use crate::nodes::bridge::BridgeReport;
use crate::nodes::{write_json_atomic, NodeReport};
use crate::supervisor::RunOutcome;

/// One stream of the summary (a contract of `--json`: fields may be added, not renamed).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct StreamRow {
    /// Stream name.
    pub stream: String,
    /// `range`, `pose` or `image`.
    pub kind: String,
    /// Stamping method (`h_synced`, `s_synced`, `unsynced_clock`, `unsynced_arrival`; empty
    /// for replayed and remote streams).
    pub sync: String,
    /// Nominal rate, Hz.
    pub nominal_hz: f64,
    /// Measured rate, Hz (0 when unknown: replayed and remote streams).
    pub rate_hz: f64,
    /// Entries published.
    pub entries: u64,
    /// Entries in the recording.
    pub recorded: Option<u64>,
    /// Entries lost by fifo readers (the applications' and the recorder's) and unstamped
    /// readings; latest readers skip by design and are not counted.
    pub drops: u64,
    /// Entries lost by the fifo readers alone.
    pub fifo_drops: u64,
    /// The consumer whose latency is reported (`surface (fifo)`), preferring fifo consumers.
    pub latency_from: Option<String>,
    /// Median latency from acquisition to consumption, ms.
    pub latency_p50_ms: Option<f64>,
    /// 99th percentile, ms.
    pub latency_p99_ms: Option<f64>,
    /// Median absolute stamp error against the truth, µs (after the warm-up).
    pub stamp_err_p50_us: Option<f64>,
    /// 99th percentile, µs.
    pub stamp_err_p99_us: Option<f64>,
    /// Largest, µs.
    pub stamp_err_max_us: Option<f64>,
}

/// The summary (`summary.json`, and `--json` of `run` and `demo`).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    /// The pipeline's name.
    pub pipeline: String,
    /// Seconds the run was to last.
    pub seconds: f64,
    /// Whether it was interrupted (SIGINT/SIGTERM).
    pub interrupted: bool,
    /// Topic prefix of the run.
    pub prefix: String,
    /// Per stream.
    pub streams: Vec<StreamRow>,
    /// Per component: restarts.
    pub restarts: BTreeMap<String, u32>,
    /// Per component: how it ended.
    pub exits: BTreeMap<String, String>,
    /// Per application: its node-specific figures.
    pub apps: BTreeMap<String, serde_json::Value>,
    /// Files written (model, recording, rosbag2, report, summary).
    pub files: BTreeMap<String, PathBuf>,
    /// Why the `[record] format = "ros2"` export of the recording failed (the run's other
    /// outputs are still written).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rosbag2_error: Option<String>,
    /// Unix-epoch nanoseconds of the run's global time 0 (see [`crate::wallclock`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_clock_offset_ns: Option<i64>,
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Option<T> {
    let text = std::fs::read(path).ok()?;
    serde_json::from_slice(&text).ok()
}

#[cfg(test)]
mod tests {
    #[test]
    fn preview_of_a_large_grid_is_small_and_keeps_the_extent() {
        // A 200 x 200 grid of squares: 80 000 triangles on the unit square.
        let n = 200u32;
        let pos: Vec<[f32; 3]> = (0..=n)
            .flat_map(|i| (0..=n).map(move |j| [i as f32 / n as f32, j as f32 / n as f32, 0.0]))
            .collect();
        let mut tri = Vec::new();
        for i in 0..n {
            for j in 0..n {
                let a = i * (n + 1) + j;
                tri.push([a, a + 1, a + n + 1]);
                tri.push([a + 1, a + n + 2, a + n + 1]);
            }
        }
        let (v, t) = super::preview(&pos, &tri, 10_000);
        assert!(t.len() <= 10_000 && t.len() > 2_000, "{}", t.len());
        assert!(t.iter().all(|x| x.iter().all(|&i| (i as usize) < v.len())));
        let max_x = v.iter().map(|p| p[0]).fold(0.0f32, f32::max);
        assert!(max_x > 0.95, "{max_x}");
        let (v2, t2) = super::preview(&pos, &tri, 100_000);
        assert_eq!((v2.len(), t2.len()), (pos.len(), tri.len()));
    }
}

#[derive(Deserialize)]
struct RecordTopic {
    topic: String,
    entries: u64,
    dropped: u64,
}

#[derive(Deserialize)]
struct RecordDoc {
    topics: Vec<RecordTopic>,
}

/// Why the summary or the report of a run could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SummaryError {
    /// The model could not be read for the report's preview.
    #[error("{}: {source}", path.display())]
    ReadModel {
        /// The model file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The model is not a PLY file the preview reads.
    #[error("{}: {source}", path.display())]
    Model {
        /// The model file.
        path: PathBuf,
        /// What is wrong with it.
        #[source]
        source: syncscan_apps::surface::PlyError,
    },
    /// The augmented image frame could not be read for the report.
    #[error("{}: {source}", path.display())]
    ReadImage {
        /// The PNG file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The report could not be written.
    #[error(transparent)]
    Report(#[from] syncscan_report::ReportError),
    /// `summary.json` could not be written.
    #[error(transparent)]
    Write(#[from] crate::nodes::NodeError),
}

/// Gathers the summary of a finished run, writes `summary.json` and the report.
pub fn build(p: &Pipeline, files: &RunFiles, outcome: &RunOutcome) -> Result<Summary, SummaryError> {
    let bridge: Option<BridgeReport> = read_json(&files.stats("bridge"));
    let record: Option<RecordDoc> = read_json(&files.stats("record"));
    // The recording may be split (a restarted recorder continues into `<stem>_1.mcap`, ...) and
    // its last part torn (a recorder that was killed and not restarted): every part is made a
    // complete MCAP, and each stream's recorded entries are counted across all of them.
    let recorded: Option<BTreeMap<String, u64>> = p.record.as_ref().and_then(|r| {
        let first = files.dir.join(&r.out);
        match syncscan_record::split::repair_set(&first) {
            // Every part complete, no recorder left: the commit logs have done their work.
            Ok(_) => {
                if let Err(e) = syncscan_record::split::remove_commit_logs(&first) {
                    tracing::warn!(recording = %first.display(), error = %e, "cannot remove the commit logs");
                }
            }
            Err(e) => tracing::warn!(recording = %first.display(), error = %e, "cannot repair the recording"),
        }
        match syncscan_record::split::set_counts(&first) {
            Ok(c) => Some(c),
            Err(e) => {
                tracing::warn!(recording = %first.display(), error = %e, "cannot count the recording");
                None
            }
        }
    });
    let apps: Vec<(String, NodeKind, Option<NodeReport>)> = p
        .apps
        .iter()
        .map(|a| (a.name.clone(), a.node, read_json(&files.stats(&a.name))))
        .collect();
    let mut rows = Vec::new();
    let mut series: BTreeMap<String, Vec<(f64, f64)>> = BTreeMap::new();
    let mut errors: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    for (name, kind) in p.streams() {
        let mut row = StreamRow {
            stream: name.clone(),
            kind: kind.name().into(),
            ..Default::default()
        };
        if let Some(b) = bridge
            .as_ref()
            .and_then(|b| b.streams.iter().find(|s| s.stream == name))
        {
            row.sync = b.sync.clone();
            row.nominal_hz = b.nominal_hz;
            row.rate_hz = b.rate_hz;
            row.entries = b.entries;
            row.drops += b.unstamped;
            if !b.stamp_errors_ns.is_empty() {
                row.stamp_err_p50_us = Some(b.stamp_err_p50_ns as f64 * 1e-3);
                row.stamp_err_p99_us = Some(b.stamp_err_p99_ns as f64 * 1e-3);
                row.stamp_err_max_us = Some(b.stamp_err_max_ns as f64 * 1e-3);
                errors.insert(
                    name.clone(),
                    b.stamp_errors_ns.iter().map(|e| *e as f64 * 1e-3).collect(),
                );
            }
        }
        let topic = format!("{}.{name}", outcome.status.prefix);
        let replayed = p
            .sensors
            .iter()
            .any(|s| s.name == name && matches!(s.source, crate::config::Source::Replay { .. }));
        if replayed {
            if let Some(doc) = read_json::<serde_json::Value>(&files.stats(&format!("replay-{name}"))) {
                let entries = doc["topics"]
                    .as_array()
                    .and_then(|ts| ts.iter().find(|t| t["topic"] == topic.as_str()))
                    .and_then(|t| t["entries"].as_u64())
                    .unwrap_or(0);
                // The replay reports the span of the whole recording, not of this stream: the
                // stream's rate stays unknown (0).
                row.entries = entries;
            }
        }
        if let Some(r) = record.as_ref().and_then(|r| r.topics.iter().find(|t| t.topic == topic)) {
            row.recorded = Some(r.entries);
            // What the last recorder process lost (a killed one's count dies with it).
            row.fifo_drops += r.dropped;
        }
        if let Some(n) = recorded.as_ref().and_then(|c| c.get(&topic)) {
            row.recorded = Some(*n);
        }
        // Latency: a fifo consumer first (it sees every entry), else any.
        let mut best: Option<(bool, String, &crate::nodes::InputStats)> = None;
        for (app, _, rep) in &apps {
            let Some(st) = rep.as_ref().and_then(|r| r.inputs.get(&name)) else {
                continue;
            };
            if st.pattern == Pattern::Fifo.name() {
                row.fifo_drops += st.drops;
            }
            let fifo = st.pattern == Pattern::Fifo.name();
            if st.entries > 0 && best.as_ref().is_none_or(|(f, _, _)| fifo && !f) {
                best = Some((fifo, format!("{app} ({})", st.pattern), st));
            }
        }
        // A remote stream: what the `bridge in` wrote, and what it lost on the way.
        let remote_in = p
            .remote
            .iter()
            .enumerate()
            .find(|(_, r)| !r.outbound && r.topics.contains(&name));
        if let Some((k, _)) = remote_in {
            if let Some(doc) = read_json::<serde_json::Value>(&files.stats(&format!("remote-{k}"))) {
                if let Some(t) = doc["topics"]
                    .as_array()
                    .and_then(|ts| ts.iter().find(|t| t["topic"] == name.as_str()))
                {
                    let n = |f: &str| t[f].as_u64().unwrap_or(0);
                    row.entries = n("written");
                    row.drops += n("gaps") + n("rejected") + n("too_large");
                    row.fifo_drops += n("local_fifo_dropped");
                }
            }
        }
        // Replayed and remote entries carry stamps of another run's clock: no latency on these.
        if let Some((_, from, st)) = best.filter(|_| !replayed && remote_in.is_none()) {
            row.latency_from = Some(from);
            row.latency_p50_ms = st.latency_p50_ns.map(|x| x as f64 * 1e-6);
            row.latency_p99_ms = st.latency_p99_ns.map(|x| x as f64 * 1e-6);
            series.insert(name.clone(), st.latency_series.clone());
        }
        row.drops += row.fifo_drops;
        rows.push(row);
    }
    let mut summary = Summary {
        pipeline: p.name.clone(),
        seconds: p.seconds,
        interrupted: outcome.interrupted,
        prefix: outcome.status.prefix.clone(),
        streams: rows,
        wall_clock_offset_ns: crate::wallclock::read(&files.dir),
        ..Default::default()
    };
    for c in &outcome.status.components {
        summary.restarts.insert(c.name.clone(), c.restarts);
        summary.exits.insert(
            c.name.clone(),
            c.last_exit
                .clone()
                .unwrap_or_else(|| format!("{:?}", c.state).to_lowercase()),
        );
    }
    for (name, _, rep) in &apps {
        if let Some(r) = rep {
            summary.apps.insert(name.clone(), r.extra.clone());
        }
    }
    if let Some(rec) = &p.record {
        let first = files.dir.join(&rec.out);
        for (n, part) in syncscan_record::split::parts(&first).into_iter().enumerate().skip(1) {
            summary.files.insert(format!("recording_{n}"), part);
        }
        summary.files.insert("recording".into(), first.clone());
        if rec.format == RecordFormat::Ros2 {
            match export_rosbag2(&first, &files.dir.join(ROSBAG2_DIR)) {
                Ok(dir) => {
                    summary.files.insert("rosbag2".into(), dir);
                }
                Err(e) => summary.rosbag2_error = Some(e.to_string()),
            }
        }
    }
    if let Some(a) = p.apps.iter().find(|a| a.node == NodeKind::Surface) {
        summary.files.insert("model".into(), model_path(p, files, &a.name));
    }
    if p.apps.iter().any(|a| a.augment.is_some()) && files.augmented_png().is_file() {
        summary.files.insert("augmented".into(), files.augmented_png());
    }
    let summary_path = files.dir.join("summary.json");
    summary.files.insert("summary".into(), summary_path.clone());
    if let Some(out) = &p.report {
        let path = files.dir.join(out);
        write_report(p, &summary, &series, &errors, &path)?;
        summary.files.insert("report".into(), path);
    }
    write_json_atomic(&summary_path, &summary)?;
    Ok(summary)
}

fn write_report(
    p: &Pipeline,
    s: &Summary,
    series: &BTreeMap<String, Vec<(f64, f64)>>,
    errors: &BTreeMap<String, Vec<f64>>,
    path: &Path,
) -> Result<(), SummaryError> {
    let mut r = syncscan_report::Report::new(format!("syncscan {}", p.name));
    r.summary(
        "duration",
        format!(
            "{:.1} s{}",
            s.seconds,
            if s.interrupted { " (interrupted)" } else { "" }
        ),
    );
    r.summary("scene", format!("{} ({})", p.scene, p.motion));
    let restarts: u32 = s.restarts.values().sum();
    r.summary("restarts", restarts.to_string());
    for (app, extra) in &s.apps {
        let surface = p.apps.iter().any(|a| &a.name == app && a.node == NodeKind::Surface);
        if let Some(t) = extra.get("triangles").and_then(|v| v.as_u64()).filter(|_| surface) {
            r.summary(format!("{app}: triangles"), t.to_string());
        }
        if let Some(x) = extra.get("explored").and_then(|v| v.as_f64()) {
            r.summary(format!("{app}: explored"), format!("{:.2} %", 100.0 * x));
        }
        if let Some(x) = extra.get("mesh_lag_max_ms").and_then(|v| v.as_f64()) {
            r.summary(format!("{app}: mesh lag (max)"), format!("{x:.0} ms"));
        }
        if let Some(series) = crate::nodes::explore_loop::explored_plot(app, extra) {
            r.summary(format!("{app}: views executed"), series.marks.len().to_string());
            r.plot(series);
        }
    }
    for row in &s.streams {
        r.stream(syncscan_report::StreamReport {
            name: row.stream.clone(),
            rate_hz: row.rate_hz,
            entries: row.entries,
            drops: row.drops,
            latency_p50_ms: row.latency_p50_ms,
            latency_p99_ms: row.latency_p99_ms,
            stamp_errors_us: errors.get(&row.stream).cloned().unwrap_or_default(),
            latency_ms: series.get(&row.stream).cloned().unwrap_or_default(),
        });
    }
    if let Some(png) = s.files.get("augmented") {
        let bytes = std::fs::read(png).map_err(|source| SummaryError::ReadImage {
            path: png.clone(),
            source,
        })?;
        let view = s
            .apps
            .values()
            .find_map(|e| e.get("augmented").filter(|a| a.is_object()));
        let n = |k: &str| view.and_then(|a| a.get(k)).and_then(|v| v.as_u64()).unwrap_or(0);
        let camera = view
            .and_then(|a| a.get("camera"))
            .and_then(|v| v.as_str())
            .unwrap_or("camera");
        let at = view.and_then(|a| a.get("newest_stamp_s")).and_then(|v| v.as_f64());
        r.picture(syncscan_report::Picture {
            title: "Augmented live image".into(),
            png: bytes,
            caption: format!(
                "The model drawn into the {camera} image (tinted, shaded by the surface's angle to the line of sight) at the camera's pose at the image's stamp{}; {} of {} camera images augmented, {} without a pose, {} skipped while drawing was behind.",
                at.map_or(String::new(), |t| format!(" ({t:.2} s)")),
                n("published"),
                n("images"),
                n("without_pose"),
                n("skipped_busy"),
            ),
        });
    }
    if let Some(model) = s.files.get("model") {
        if model.is_file() {
            let bytes = std::fs::read(model).map_err(|source| SummaryError::ReadModel {
                path: model.clone(),
                source,
            })?;
            let ply = syncscan_apps::surface::ply::parse(&bytes).map_err(|source| SummaryError::Model {
                path: model.clone(),
                source,
            })?;
            let (vertices, triangles) = preview(
                &ply.mesh.positions,
                &ply.mesh.triangles,
                syncscan_report::Report::MAX_PREVIEW_TRIANGLES,
            );
            r.model(syncscan_report::Model { vertices, triangles });
        }
    }
    Ok(r.write(path)?)
}

/// A mesh with at most `max` triangles for the report's preview, by vertex clustering: vertices
/// are merged per cube of a grid (their mean), and a triangle is kept if its corners fall in
/// three different cubes; the cube edge doubles until the mesh is small enough. Unlike keeping
/// every k-th triangle, the surface stays closed, only coarser.
pub fn preview(positions: &[[f32; 3]], triangles: &[[u32; 3]], max: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    if triangles.len() <= max || positions.is_empty() {
        return (positions.to_vec(), triangles.to_vec());
    }
    let (mut lo, mut hi) = ([f32::INFINITY; 3], [f32::NEG_INFINITY; 3]);
    for p in positions {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max).max(1e-6);
    let mut cell = extent / 512.0;
    loop {
        let mut ids: std::collections::HashMap<[i32; 3], u32> = std::collections::HashMap::new();
        let mut sums: Vec<([f64; 3], u32)> = Vec::new();
        let map: Vec<u32> = positions
            .iter()
            .map(|p| {
                let key = [0, 1, 2].map(|k| ((p[k] - lo[k]) / cell).floor() as i32);
                let id = *ids.entry(key).or_insert_with(|| {
                    sums.push(([0.0; 3], 0));
                    sums.len() as u32 - 1
                });
                let e = &mut sums[id as usize];
                for (acc, x) in e.0.iter_mut().zip(p) {
                    *acc += *x as f64;
                }
                e.1 += 1;
                id
            })
            .collect();
        let mut seen = std::collections::HashSet::new();
        let mut tris = Vec::new();
        for t in triangles {
            let c = t.map(|i| map.get(i as usize).copied().unwrap_or(0));
            if c[0] != c[1] && c[1] != c[2] && c[0] != c[2] {
                let mut key = c;
                key.sort_unstable();
                if seen.insert(key) {
                    tris.push(c);
                }
            }
        }
        if tris.len() <= max {
            let verts = sums
                .iter()
                .map(|(s, n)| [0, 1, 2].map(|k| (s[k] / *n as f64) as f32))
                .collect();
            return (verts, tris);
        }
        cell *= 1.5;
    }
}

/// The summary as a table (one line per stream).
pub fn table(s: &Summary) -> String {
    let mut out = format!(
        "{:<10} {:<6} {:<16} {:>8} {:>8} {:>8} {:>6} {:>10} {:>10} {:>12} {:>12}\n",
        "stream",
        "kind",
        "sync",
        "rate Hz",
        "entries",
        "recorded",
        "drops",
        "lat p50",
        "lat p99",
        "stamp p50",
        "stamp p99"
    );
    let ms = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2} ms"));
    let us = |x: Option<f64>| {
        x.map_or("-".to_string(), |v| {
            if v < 1.0 {
                format!("{:.0} ns", v * 1e3)
            } else {
                format!("{v:.1} us")
            }
        })
    };
    for r in &s.streams {
        out.push_str(&format!(
            "{:<10} {:<6} {:<16} {:>8.2} {:>8} {:>8} {:>6} {:>10} {:>10} {:>12} {:>12}\n",
            r.stream,
            r.kind,
            r.sync,
            r.rate_hz,
            r.entries,
            r.recorded.map_or("-".into(), |x| x.to_string()),
            r.drops,
            ms(r.latency_p50_ms),
            ms(r.latency_p99_ms),
            us(r.stamp_err_p50_us),
            us(r.stamp_err_p99_us),
        ));
    }
    let restarts: Vec<String> = s
        .restarts
        .iter()
        .filter(|(_, n)| **n > 0)
        .map(|(c, n)| format!("{c} {n}"))
        .collect();
    if !restarts.is_empty() {
        out.push_str(&format!("restarts: {}\n", restarts.join(", ")));
    }
    for (k, f) in &s.files {
        out.push_str(&format!("{k}: {}\n", f.display()));
    }
    if let Some(e) = &s.rosbag2_error {
        out.push_str(&format!("rosbag2 export failed: {e}\n"));
    }
    out
}
