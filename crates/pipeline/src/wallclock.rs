//! The run's global time 0 on the wall clock: `wall_clock_offset_ns`, the Unix-epoch
//! nanoseconds of global time 0 (a `CLOCK_MONOTONIC` instant, [`Clock::epoch_ns`]).
//!
//! The run measures it once, when it creates the clock, and keeps it in
//! `stats/clock.json`; the recorder writes it into the MCAP metadata record
//! `syncscan`/`wall_clock_offset_ns` and adds it to every stamp it writes for viewers, and
//! `summary.json` carries it as `wall_clock_offset_ns`. Global stamps themselves (the wire
//! bytes, Multi-Buffers, statistics) stay on the global clock.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use syncscan_core::Clock;

/// The file (in the run's output directory) that keeps the offset for the run's components.
pub fn clock_file(out_dir: &Path) -> PathBuf {
    out_dir.join("stats").join("clock.json")
}

/// The Unix-epoch ns of `clock`'s global time 0, measured now (wall clock minus the monotonic
/// time since global 0).
pub fn measure(clock: Clock) -> i64 {
    let wall = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as i64);
    wall - clock.now().0
}

/// The offset a run of `p` takes: when every sensor is replayed and the recordings agree on
/// their wall-clock offset (parts of one session), that offset, so that the run's recording,
/// live view and ROS export show the session's original times (the replayed entries keep their
/// stamps); else `clock` measured now. The second value names the recording it came from.
pub fn for_run(p: &crate::config::Pipeline, clock: Clock) -> (i64, Option<PathBuf>) {
    use crate::config::Source;
    let files: Vec<&Path> = p
        .sensors
        .iter()
        .map(|s| match &s.source {
            Source::Replay { file, .. } => Some(file.as_path()),
            Source::Driver { .. } => None,
        })
        .collect::<Option<Vec<_>>>()
        .unwrap_or_default();
    let Some(first) = files.first() else {
        return (measure(clock), None);
    };
    let mut offsets = Vec::new();
    for f in &files {
        match syncscan_record::recorded_wall_clock_offset(f) {
            Ok(Some(o)) => offsets.push(o),
            Ok(None) => {
                tracing::info!(recording = %f.display(), "no wall-clock offset recorded: the run's own is used");
                return (measure(clock), None);
            }
            Err(e) => {
                tracing::warn!(error = %e, "cannot read the recording's wall-clock offset: the run's own is used");
                return (measure(clock), None);
            }
        }
    }
    if offsets.windows(2).any(|w| w[0] != w[1]) {
        tracing::warn!(
            ?offsets,
            "the replayed recordings come from runs with different wall-clock offsets: the run's own is used"
        );
        return (measure(clock), None);
    }
    (offsets[0], Some(first.to_path_buf()))
}

/// Writes `offset_ns` for the components of the run in `out_dir`.
pub fn write(out_dir: &Path, offset_ns: i64) -> std::io::Result<()> {
    let doc = serde_json::json!({ "wall_clock_offset_ns": offset_ns });
    crate::nodes::write_json_atomic(&clock_file(out_dir), &doc).map_err(|e| std::io::Error::other(e.to_string()))
}

/// The offset of the run in `out_dir`, if it wrote one.
pub fn read(out_dir: &Path) -> Option<i64> {
    let text = std::fs::read(clock_file(out_dir)).ok()?;
    let doc: serde_json::Value = serde_json::from_slice(&text).ok()?;
    doc.get("wall_clock_offset_ns")?.as_i64()
}

/// The offset of the run in `out_dir`, or a fresh measurement of `clock` when it wrote none.
pub fn offset_of(out_dir: &Path, clock: Clock) -> i64 {
    read(out_dir).unwrap_or_else(|| measure(clock))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_offset_is_the_wall_clock_at_global_zero_and_round_trips() {
        let clock = Clock::starting_now();
        let wall = SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos() as i64;
        let offset = measure(clock);
        // Global 0 is now: the offset is the wall clock now, give or take the calls between.
        assert!((offset - wall).abs() < 1_000_000_000, "{offset} vs {wall}");
        let dir = std::env::temp_dir().join(format!("syncscan-wallclock-{}", std::process::id()));
        std::fs::create_dir_all(dir.join("stats")).unwrap();
        assert_eq!(read(&dir), None);
        write(&dir, offset).unwrap();
        assert_eq!(read(&dir), Some(offset));
        assert_eq!(offset_of(&dir, clock), offset);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
