//! syncscan-report: one self-contained HTML file that shows how a pipeline run went.
//!
//! # Brief overview
//! - [`Report`] is the builder: a title, summary rows ([`Report::summary`]), one
//!   [`StreamReport`] per stream ([`Report::stream`]) and optionally a [`Model`]
//!   ([`Report::model`], or [`Report::model_ply`] to read one from a PLY file).
//! - [`Report::write`] (or [`Report::to_html`]) renders a page with: a table of rate, entries,
//!   drops and latency p50/p99 per stream; a stamp error histogram per sensor; latency over time
//!   for every stream; rates and drops as bars (all inline SVG); and an interactive 3D preview
//!   of the model (a `<canvas>` drawn by a small inline script: drag to rotate, wheel to zoom);
//!   line plots ([`Report::plot`]) and still images ([`Report::picture`], embedded PNG).
//! - Nothing is loaded from the network: no CDN, no fonts, no linked images. The page works from
//!   `file://` and in an e-mail attachment.
//!
//! # Example
//! ```
//! use syncscan_report::{Model, Report, StreamReport};
//! let mut report = Report::new("syncscan demo");
//! report.summary("duration", "5.0 s");
//! report.stream(StreamReport {
//!     name: "lsp".into(),
//!     rate_hz: 100.0,
//!     entries: 500,
//!     drops: 0,
//!     latency_p50_ms: Some(1.2),
//!     latency_p99_ms: Some(3.4),
//!     stamp_errors_us: vec![-3.0, 1.0, 2.5, 0.5],
//!     latency_ms: vec![(0.0, 1.1), (0.01, 1.3)],
//! });
//! report.model(Model { vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], triangles: vec![[0, 1, 2]] });
//! let html = report.to_html();
//! assert!(html.contains("<canvas") && html.contains("lsp"));
//! # let path = std::env::temp_dir().join(format!("syncscan-report-doc-{}.html", std::process::id()));
//! report.write(&path)?;
//! # std::fs::remove_file(&path)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//! See `examples/report.rs` for a report of synthetic streams and a sphere mesh.
//!
//! # Design
//! The plots are SVG generated here, so they need no script and print well; only the 3D preview
//! is a script. It uses a 2D canvas (painter's algorithm over depth-sorted triangles, or
//! depth-shaded points) rather than WebGL, because WebGL is not available in every headless or
//! remote browser and the preview must never be blank. The model is decimated to
//! [`Report::MAX_PREVIEW_TRIANGLES`] triangles (or [`Report::MAX_PREVIEW_POINTS`] points) and
//! embedded as base64 little-endian `f32`/`u32` arrays.
#![deny(missing_docs)]

mod html;
mod ply;

use std::path::{Path, PathBuf};

pub use ply::Model;

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A PLY file does not parse.
    #[error("bad PLY: {0}")]
    BadPly(String),
}

/// What the report shows about one stream.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct StreamReport {
    /// The stream (or sensor) name.
    pub name: String,
    /// Measured entry rate, Hz.
    pub rate_hz: f64,
    /// Entries delivered.
    pub entries: u64,
    /// Entries lost (counted by the readers or the bridge).
    pub drops: u64,
    /// Median latency from acquisition to consumption, ms.
    pub latency_p50_ms: Option<f64>,
    /// 99th percentile latency, ms.
    pub latency_p99_ms: Option<f64>,
    /// Stamp error against the truth (stamp minus true acquisition time) per entry, µs. Empty
    /// when there is no truth (no histogram is drawn).
    pub stamp_errors_us: Vec<f64>,
    /// Latency over time: (seconds since the run started, latency in ms).
    pub latency_ms: Vec<(f64, f64)>,
}

/// A line plot of one quantity over another (e.g. the explored fraction over time), with
/// optional vertical marks (e.g. the instants views were executed).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Series {
    /// The section title (also the plot's label).
    pub title: String,
    /// The x axis label.
    pub x_label: String,
    /// The y axis label.
    pub y_label: String,
    /// The points, in drawing order; non-finite ones are skipped.
    pub points: Vec<(f64, f64)>,
    /// x positions marked by a dashed vertical line.
    pub marks: Vec<f64>,
    /// The caption under the plot.
    pub caption: String,
}

/// A still image shown in the report (e.g. one frame of the augmented live image), embedded in
/// the page as a PNG `data:` URI.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Picture {
    /// The section title.
    pub title: String,
    /// The PNG file's bytes (starting with the PNG signature; anything else is not shown).
    pub png: Vec<u8>,
    /// The caption under the image.
    pub caption: String,
}

/// The builder of a report (see the crate docs).
#[derive(Clone, Debug, Default)]
pub struct Report {
    title: String,
    summary: Vec<(String, String)>,
    streams: Vec<StreamReport>,
    plots: Vec<Series>,
    pictures: Vec<Picture>,
    model: Option<Model>,
}

impl Report {
    /// Most triangles embedded for the 3D preview.
    pub const MAX_PREVIEW_TRIANGLES: usize = 60_000;
    /// Most points embedded for the 3D preview of a point cloud.
    pub const MAX_PREVIEW_POINTS: usize = 80_000;

    /// An empty report.
    pub fn new(title: impl Into<String>) -> Report {
        Report {
            title: title.into(),
            ..Default::default()
        }
    }

    /// Adds a row to the summary table at the top (e.g. "duration", "5.0 s").
    pub fn summary(&mut self, key: impl Into<String>, value: impl Into<String>) -> &mut Report {
        self.summary.push((key.into(), value.into()));
        self
    }

    /// Adds a stream.
    pub fn stream(&mut self, stream: StreamReport) -> &mut Report {
        self.streams.push(stream);
        self
    }

    /// Adds a line plot (a section of its own, after the stream plots).
    pub fn plot(&mut self, series: Series) -> &mut Report {
        self.plots.push(series);
        self
    }

    /// Adds a still image (a section of its own, after the plots).
    pub fn picture(&mut self, picture: Picture) -> &mut Report {
        self.pictures.push(picture);
        self
    }

    /// Sets the model shown in the 3D preview.
    pub fn model(&mut self, model: Model) -> &mut Report {
        self.model = Some(model);
        self
    }

    /// Reads the model from a PLY file.
    pub fn model_ply(&mut self, path: impl AsRef<Path>) -> Result<&mut Report, ReportError> {
        let m = Model::from_ply_file(path)?;
        Ok(self.model(m))
    }

    /// The streams added so far.
    pub fn streams(&self) -> &[StreamReport] {
        &self.streams
    }

    /// Renders the page.
    pub fn to_html(&self) -> String {
        let preview = self
            .model
            .as_ref()
            .map(|m| m.decimate(Report::MAX_PREVIEW_POINTS, Report::MAX_PREVIEW_TRIANGLES));
        html::render(
            &self.title,
            &self.summary,
            &self.streams,
            &self.plots,
            &self.pictures,
            preview.as_ref(),
        )
    }

    /// Writes the page to `path`.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), ReportError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_html()).map_err(|source| ReportError::Io {
            path: path.to_owned(),
            source,
        })
    }
}
