//! The files of a run in its output directory, shared by the run ([`crate::run`]) and its
//! summary ([`crate::summary`]): the stats, logs and status files, the model of each surface app,
//! and the rosbag2 export of the recording.

use std::path::{Path, PathBuf};

use crate::config::{NodeKind, Pipeline};

/// Paths of a run's files.
#[derive(Clone, Debug)]
pub struct RunFiles {
    /// The output directory.
    pub dir: PathBuf,
}

impl RunFiles {
    /// The stats file of component `name`.
    pub fn stats(&self, name: &str) -> PathBuf {
        self.dir.join("stats").join(format!("{name}.json"))
    }
    /// The log file of component `name`.
    pub fn log(&self, name: &str) -> PathBuf {
        self.dir.join("logs").join(format!("{name}.log"))
    }
    /// The supervisor's status file.
    pub fn status(&self) -> PathBuf {
        self.dir.join("status.json")
    }
    /// The pipeline file that ran.
    pub fn pipeline(&self) -> PathBuf {
        self.dir.join("pipeline.toml")
    }
}

/// The model file of surface app `name` (the first one writes the pipeline's model).
pub fn model_path(p: &Pipeline, files: &RunFiles, name: &str) -> PathBuf {
    let first = p
        .apps
        .iter()
        .find(|a| a.node == NodeKind::Surface)
        .map(|a| a.name.as_str());
    if first == Some(name) {
        files
            .dir
            .join(p.report_model.clone().unwrap_or_else(|| PathBuf::from("model.ply")))
    } else {
        files.dir.join(format!("{name}.ply"))
    }
}

/// The rosbag2 directory a `[record] format = "ros2"` run leaves in its output directory.
pub const ROSBAG2_DIR: &str = "rosbag2";

/// Whether `dir` is a directory an export may replace: absent, empty, or a rosbag2 directory
/// (it has a `metadata.yaml`).
fn replaceable_bag_dir(dir: &Path) -> bool {
    match std::fs::read_dir(dir) {
        Err(_) => true,
        Ok(mut d) => d.next().is_none() || dir.join("metadata.yaml").is_file(),
    }
}

/// Why the rosbag2 export of a run failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagExportError {
    /// The recording is not there.
    #[error("{}: the recording was not written", .0.display())]
    NoRecording(PathBuf),
    /// The output directory holds something else than a bag.
    #[error("{}: exists and is not a rosbag2 directory (no metadata.yaml); not replaced", .0.display())]
    NotABag(PathBuf),
    /// The earlier bag could not be removed.
    #[error("{}: {source}", path.display())]
    Remove {
        /// The bag directory.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The export failed.
    #[error(transparent)]
    Export(#[from] syncscan_rosbag::export::ExportError),
}

/// Exports the recording `recording` (and its split parts `NAME_1.mcap`, ... beside it) as the
/// rosbag2 directory `out`, replacing an earlier bag there. Returns `out`, or why it failed.
pub fn export_rosbag2(recording: &Path, out: &Path) -> Result<PathBuf, BagExportError> {
    if !recording.is_file() {
        return Err(BagExportError::NoRecording(recording.to_owned()));
    }
    if out.exists() {
        if !replaceable_bag_dir(out) {
            return Err(BagExportError::NotABag(out.to_owned()));
        }
        std::fs::remove_dir_all(out).map_err(|source| BagExportError::Remove {
            path: out.to_owned(),
            source,
        })?;
    }
    let parts = syncscan_rosbag::export::recording_parts(recording);
    let options = syncscan_rosbag::export::ExportOptions::default();
    let s = syncscan_rosbag::export::export(&parts, out, &options, &mut |_, _| {})?;
    tracing::info!(
        out = %out.display(),
        messages = s.messages,
        skipped = s.skipped,
        "exported the recording as a ROS 2 bag"
    );
    Ok(out.to_path_buf())
}
