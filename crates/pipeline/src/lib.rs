//! syncscan-pipeline: what `syncscan run PIPELINE.toml` and `syncscan demo` are made of.
//!
//! - [`config`]: the pipeline file (TOML): sensors (registry drivers, replayed MCAP), buffers,
//!   applications with the coupling pattern of each input, recording, live view, report and
//!   remote channels; parsed with source spans so that every error names the file, line and
//!   field, and validated (unknown fields, cross-references, patterns each node accepts).
//! - [`nodes`]: the application processes (`syncscan node surface|explore|recognize|view`) and
//!   the bridge process (`syncscan node bridge`), each attaching to the Multi-Buffers by topic
//!   name, stopping cleanly on SIGTERM/SIGINT and writing its stats (entries, drops, latency
//!   from acquisition to consumption) as JSON for the supervisor.
//! - [`supervisor`]: child processes (or threads), restarts with backoff, ordered shutdown,
//!   a status file.
//! - [`tabletop`]: the table-top recognition task across processes (`syncscan recognize`).
//! - [`run`]: a pipeline's components, a whole run and its clean-up (no stale segments);
//!   [`files`]: the paths of a run's files (stats, logs, model) and the rosbag2 export;
//!   [`summary`]: the per-stream table, `summary.json` and the HTML report.
//!
//! Every process of a run shares one global clock: global time 0 is a `CLOCK_MONOTONIC`
//! instant chosen by the supervisor ([`syncscan_core::Clock`]), passed to each component as
//! `--epoch-ns`, so latencies measured in one process against stamps made in another are exact.
#![warn(missing_docs)]

mod components;
pub mod config;
pub mod files;
pub mod instance;
pub mod nodes;
pub mod run;
pub mod summary;
pub mod supervisor;
pub mod tabletop;
pub mod wallclock;

pub use config::{ConfigError, Pipeline};
pub use run::{RunError, RunOptions};
pub use summary::Summary;
