//! `PoseTrack`: one pose sensor's samples with lookup at any stamp (`syncscan_fusion::PoseTrack`),
//! and reading a TUM trajectory file into one.

use crate::error::{ConfigError, PoseLookupError, TumError};
use pyo3::buffer::PyBuffer;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use syncscan_core::{Pose, PoseSample, Stamp};
use syncscan_fusion::{Interpolation, TrackConfig};

/// One pose sensor's `world_T_local` samples, bounded by age and count; `lookup(stamp_ns)`
/// interpolates between the bracketing samples (linear + SLERP, or cubic Hermite) and never
/// extrapolates: a stamp outside the samples or across a gap longer than `max_gap_ns` raises
/// `PoseLookupError`.
///
/// Args:
///     sensor_id: the pose sensor whose samples it holds.
///     max_age_ns: samples older than this behind the newest are dropped.
///     max_samples: at most this many samples.
///     max_gap_ns: no interpolation across a longer gap.
///     interpolation: `"linear"` or `"cubic"`.
///     min_quality: samples of a lower quality are not stored.
///
/// Raises:
///     ConfigError: invalid bounds; `ValueError` for an unknown interpolation.
#[pyclass(module = "syncscan._syncscan")]
pub struct PoseTrack {
    inner: syncscan_fusion::PoseTrack,
}

fn pose_from(py: Python<'_>, matrix: &Bound<'_, PyAny>) -> PyResult<Pose> {
    let buffer = PyBuffer::<f64>::get(matrix)
        .map_err(|e| PyTypeError::new_err(format!("pose must be a float64 4x4 array ({e})")))?;
    if buffer.shape() != [4, 4] || !buffer.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "pose must be C-contiguous 4x4, got shape {:?}",
            buffer.shape()
        )));
    }
    let m: [f64; 16] = buffer.to_vec(py)?.try_into().expect("16 elements");
    Pose::from_row_major(&m).map_err(|e| PyValueError::new_err(e.to_string()))
}

fn matrix_of<'py>(py: Python<'py>, pose: &Pose) -> PyResult<Bound<'py, PyAny>> {
    let numpy = py.import("numpy")?;
    numpy
        .getattr("array")?
        .call1((pose.to_row_major().to_vec(),))?
        .call_method1("reshape", ((4, 4),))
}

#[pymethods]
impl PoseTrack {
    /// A track for pose sensor `sensor_id`; `interpolation` is `"linear"` or `"cubic"`.
    #[new]
    #[pyo3(signature = (sensor_id = 0, max_age_ns = 10_000_000_000, max_samples = 8192, max_gap_ns = 100_000_000, interpolation = "linear", min_quality = 0.0))]
    fn new(
        sensor_id: u32,
        max_age_ns: i64,
        max_samples: usize,
        max_gap_ns: i64,
        interpolation: &str,
        min_quality: f32,
    ) -> PyResult<PoseTrack> {
        let interpolation = match interpolation {
            "linear" => Interpolation::Linear,
            "cubic" => Interpolation::CubicHermite,
            other => {
                return Err(PyValueError::new_err(format!(
                    "interpolation must be linear or cubic, got {other:?}"
                )))
            }
        };
        let config = TrackConfig {
            max_age_ns,
            max_samples,
            max_gap_ns,
            interpolation,
            min_quality,
        };
        let inner =
            syncscan_fusion::PoseTrack::new(sensor_id, config).map_err(|e| ConfigError::new_err(e.to_string()))?;
        Ok(PoseTrack { inner })
    }

    /// Adds a sample at `stamp_ns` (`matrix`: 4x4 float64 rigid transform, `quality` in
    /// [0, 1]); returns how it was stored: `"stored"`, `"replaced"`, `"low_quality"`,
    /// `"too_old"` or `"other_sensor"`. `ValueError` for a matrix that is not 4x4 or not rigid.
    #[pyo3(signature = (stamp_ns, matrix, quality = 1.0))]
    fn push(&mut self, py: Python<'_>, stamp_ns: i64, matrix: &Bound<'_, PyAny>, quality: f32) -> PyResult<String> {
        let sample = PoseSample {
            sensor_id: self.inner.sensor_id(),
            stamp: Stamp::from_nanos(stamp_ns),
            quality,
            world_t_local: pose_from(py, matrix)?,
        };
        Ok(crate::fuse::outcome_name(self.inner.push(sample)).to_owned())
    }

    /// `world_T_local` at `stamp_ns` as a dict: `pose` (4x4 float64), `method`, `before_ns`,
    /// `after_ns`, `quality`. Raises `PoseLookupError` (too old, not yet available, gap too large).
    fn lookup<'py>(&self, py: Python<'py>, stamp_ns: i64) -> PyResult<Bound<'py, PyDict>> {
        let l = self
            .inner
            .lookup(Stamp::from_nanos(stamp_ns))
            .map_err(|e| PoseLookupError::new_err(e.to_string()))?;
        let d = PyDict::new(py);
        d.set_item("pose", matrix_of(py, &l.pose)?)?;
        d.set_item("method", crate::fuse::method_name(l.method))?;
        d.set_item("before_ns", l.before.nanos())?;
        d.set_item("after_ns", l.after.nanos())?;
        d.set_item("quality", l.quality)?;
        Ok(d)
    }

    /// Number of samples held.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Stamp of the oldest sample, or `None`.
    #[getter]
    fn oldest_ns(&self) -> Option<i64> {
        self.inner.oldest().map(Stamp::nanos)
    }

    /// Stamp of the newest sample, or `None`.
    #[getter]
    fn newest_ns(&self) -> Option<i64> {
        self.inner.newest().map(Stamp::nanos)
    }

    /// Reads the TUM trajectory file `path` (`timestamp tx ty tz qx qy qz qw` lines) into a
    /// track of pose sensor `sensor_id` that holds all of it (no age or count bound; gaps up to
    /// `max_gap_ns` interpolated). Raises `TumError`.
    #[staticmethod]
    #[pyo3(signature = (path, sensor_id = 0, max_gap_ns = 100_000_000))]
    fn from_tum(path: std::path::PathBuf, sensor_id: u32, max_gap_ns: i64) -> PyResult<PoseTrack> {
        let samples =
            syncscan_fusion::tum::read_trajectory(&path, sensor_id).map_err(|e| TumError::new_err(e.to_string()))?;
        let config = TrackConfig {
            max_age_ns: i64::MAX / 4,
            max_samples: samples.len().max(1),
            max_gap_ns,
            ..TrackConfig::default()
        };
        let mut inner =
            syncscan_fusion::PoseTrack::new(sensor_id, config).map_err(|e| ConfigError::new_err(e.to_string()))?;
        for s in samples {
            inner.push(s);
        }
        Ok(PoseTrack { inner })
    }
}
