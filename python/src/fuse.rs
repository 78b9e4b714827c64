//! `Fuser` and `FusedFrame` (`syncscan_fusion::Fuser`: range frames placed in the world by
//! interpolated poses) and `replay_tum` (`syncscan_fusion::tum::replay`, the pipeline of
//! `syncscan replay tum`).

use crate::error::{closed, ConfigError, DecodeError, ToPyErr, TumError};
use crate::model::{RangeModel, SensorInfo};
use crate::np;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::time::Duration;
use syncscan_core::wire::{self, Meta};
use syncscan_core::{PoseSample, RangeImageView, SensorModel, Stamp};
use syncscan_fusion::tum::{Intrinsics, ReplayOptions};
use syncscan_fusion::{FuserConfig, Interpolation, PoseSource, PushOutcome, Routed, TrackConfig};

/// A range frame placed in the world: its world points (with the sensor origin, for each
/// point's line of sight), the poses used and how they were looked up. Arrays are numpy copies
/// owned by the frame.
#[pyclass(module = "syncscan._syncscan", frozen)]
pub struct FusedFrame {
    sensor_id: u32,
    sequence: u64,
    stamp_ns: i64,
    pose_sensor: u32,
    fell_back: bool,
    method: String,
    before_ns: i64,
    after_ns: i64,
    quality: f32,
    origin: [f64; 3],
    points: Py<PyAny>,
    image: Py<PyAny>,
    world_t_local: Py<PyAny>,
    world_t_sensor: Py<PyAny>,
}

#[pymethods]
impl FusedFrame {
    /// The range sensor's id.
    #[getter]
    fn sensor_id(&self) -> u32 {
        self.sensor_id
    }
    /// The range message's sequence number.
    #[getter]
    fn sequence(&self) -> u64 {
        self.sequence
    }
    /// Acquisition stamp of the frame (and of the pose), ns.
    #[getter]
    fn stamp_ns(&self) -> i64 {
        self.stamp_ns
    }
    /// The pose sensor whose track gave the pose.
    #[getter]
    fn pose_sensor(&self) -> u32 {
        self.pose_sensor
    }
    /// Whether that was not the most preferred pose source.
    #[getter]
    fn fell_back(&self) -> bool {
        self.fell_back
    }
    /// How the pose was looked up: `"exact"`, `"linear"` or `"cubic"`.
    #[getter]
    fn method(&self) -> String {
        self.method.clone()
    }
    /// Stamp of the pose sample before (or at) the frame, ns.
    #[getter]
    fn before_ns(&self) -> i64 {
        self.before_ns
    }
    /// Stamp of the pose sample after (or at) the frame, ns.
    #[getter]
    fn after_ns(&self) -> i64 {
        self.after_ns
    }
    /// The lower quality of the pose samples used.
    #[getter]
    fn quality(&self) -> f32 {
        self.quality
    }
    /// The sensor origin in the world, `(3,)` float64.
    #[getter]
    fn origin<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        np::from_slice(py, "float64", &[3], &self.origin)
    }
    /// The valid cells as `(n, 3)` float32 world points, row-major.
    #[getter]
    fn points(&self, py: Python<'_>) -> Py<PyAny> {
        self.points.clone_ref(py)
    }
    /// The range image, `(nu, nv)` float32.
    #[getter]
    fn image(&self, py: Python<'_>) -> Py<PyAny> {
        self.image.clone_ref(py)
    }
    /// `world_T_local` of the pose sensor at the stamp, 4x4 float64.
    #[getter]
    fn world_t_local(&self, py: Python<'_>) -> Py<PyAny> {
        self.world_t_local.clone_ref(py)
    }
    /// `world_T_sensor = world_T_local * local_T_sensor` at the stamp, 4x4 float64.
    #[getter]
    fn world_t_sensor(&self, py: Python<'_>) -> Py<PyAny> {
        self.world_t_sensor.clone_ref(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "FusedFrame(sensor_id={}, sequence={}, stamp_ns={}, pose_sensor={}, method={})",
            self.sensor_id,
            self.sequence,
            self.stamp_ns,
            self.pose_sensor,
            crate::model::py_str(&self.method)
        )
    }
}

/// The Python name of a pose push outcome (lower case, as `PushOutcome` in the stub).
pub(crate) fn outcome_name(o: PushOutcome) -> &'static str {
    match o {
        PushOutcome::Stored => "stored",
        PushOutcome::Replaced => "replaced",
        PushOutcome::LowQuality => "low_quality",
        PushOutcome::TooOld => "too_old",
        _ => "other_sensor",
    }
}

/// The Python name of a lookup method: `"exact"`, `"linear"`, `"cubic"` (the spelling
/// `interpolation=` takes) or `"extrapolated"`.
pub(crate) fn method_name(m: syncscan_fusion::LookupMethod) -> &'static str {
    match m {
        syncscan_fusion::LookupMethod::Exact => "exact",
        syncscan_fusion::LookupMethod::Linear => "linear",
        syncscan_fusion::LookupMethod::CubicHermite => "cubic",
        _ => "extrapolated",
    }
}

fn routed_name(r: Routed) -> String {
    match r {
        Routed::Range => "range".to_owned(),
        Routed::Pose(o) => format!("pose:{}", outcome_name(o)),
        _ => "ignored".to_owned(),
    }
}

fn interpolation(name: &str) -> PyResult<Interpolation> {
    match name {
        "linear" => Ok(Interpolation::Linear),
        "cubic" => Ok(Interpolation::CubicHermite),
        other => Err(PyValueError::new_err(format!(
            "interpolation must be linear or cubic, got {other:?}"
        ))),
    }
}

/// Fuses one range stream with one or more pose streams (`syncscan_fusion::Fuser`).
///
/// Feed it decoded wire messages (`push_message(entry_or_bytes)`), Multi-Buffer readers
/// (`pump(reader, ...)`), or arrays (`push_range`, `push_pose`), in any order; `poll()` returns
/// the next `FusedFrame`. A range frame whose stamp is not yet bracketed by pose samples waits
/// (bounded by `max_delay_ns` on the global clock) instead of failing; pose sources are tried
/// in order of preference, falling back when one goes silent; every frame not fused is counted
/// in `stats["dropped"]` by reason.
///
/// Args:
///     config: a `FuserConfig` (or use `Fuser.from_info(info, pose_sensor, ...)`).
///
/// Raises:
///     ConfigError: the configuration is invalid.
#[pyclass(module = "syncscan._syncscan")]
pub struct Fuser {
    inner: syncscan_fusion::Fuser,
    /// Every reader `pump` was last given had a closed (or dead) writer and was drained.
    ended: bool,
}

/// The configuration of a `Fuser`: the range sensor and its model, the pose sources, and the
/// bounds of waiting and of the pose tracks. Immutable; `Fuser(config)` runs it.
///
/// Args:
///     range_sensor: the range sensor's id.
///     model: its `RangeModel`.
///     pose_sensor: the pose sensor placing it (or give `pose_sources`).
///     local_t_sensor: the calibrated 4x4 float64 `local_T_sensor` (default identity).
///     pose_sources: several pose sources, `[(sensor_id, local_t_sensor or None), ...]` in
///         order of preference (instead of `pose_sensor`).
///     max_delay_ns: how far a frame may fall behind the watermark while it waits for poses.
///     silence_ns: a source whose newest sample is further behind is skipped (fallback).
///     max_pending: at most this many frames wait.
///     max_age_ns: pose samples older than this (behind the newest) are dropped.
///     max_samples: at most this many samples per pose track.
///     max_gap_ns: no interpolation across a longer gap between samples.
///     interpolation: `"linear"` (linear + SLERP) or `"cubic"` (cubic Hermite).
///     min_quality: pose samples of a lower quality are ignored.
///
/// Raises:
///     ConfigError: an invalid configuration (checked here, not only by `Fuser`).
///     ValueError: neither or both of `pose_sensor` and `pose_sources`; a non-rigid pose.
#[pyclass(module = "syncscan._syncscan", frozen, name = "FuserConfig")]
pub struct PyFuserConfig {
    inner: FuserConfig,
}

#[pymethods]
impl PyFuserConfig {
    /// The configuration of a fuser for range sensor `range_sensor` with `model`, placed by
    /// pose sensor `pose_sensor` through the calibrated `local_t_sensor` (4x4, default
    /// identity), or by several `pose_sources` (a list of `(sensor_id, local_t_sensor)` in order
    /// of preference). The track bounds (`max_age_ns`, `max_samples`, `max_gap_ns`,
    /// `interpolation` `"linear"` or `"cubic"`, `min_quality`) apply to every source.
    ///
    /// Raises:
    ///     ConfigError: an invalid configuration (checked here, not only by `Fuser`).
    ///     ValueError: neither or both of `pose_sensor` and `pose_sources`; a non-rigid pose.
    #[new]
    #[pyo3(signature = (range_sensor, model, pose_sensor = None, local_t_sensor = None, *, pose_sources = None,
        max_delay_ns = 200_000_000, silence_ns = 200_000_000, max_pending = 64, max_age_ns = 10_000_000_000,
        max_samples = 8192, max_gap_ns = 100_000_000, interpolation = "linear", min_quality = 0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        range_sensor: u32,
        model: &Bound<'_, RangeModel>,
        pose_sensor: Option<u32>,
        local_t_sensor: Option<&Bound<'_, PyAny>>,
        pose_sources: Option<Vec<(u32, Option<Bound<'_, PyAny>>)>>,
        max_delay_ns: i64,
        silence_ns: i64,
        max_pending: usize,
        max_age_ns: i64,
        max_samples: usize,
        max_gap_ns: i64,
        interpolation: &str,
        min_quality: f32,
    ) -> PyResult<PyFuserConfig> {
        let track = TrackConfig {
            max_age_ns,
            max_samples,
            max_gap_ns,
            interpolation: self::interpolation(interpolation)?,
            min_quality,
        };
        let sources = match (pose_sensor, pose_sources) {
            (Some(id), None) => vec![PoseSource {
                sensor_id: id,
                local_t_sensor: np::to_pose_or_identity(py, local_t_sensor, "local_t_sensor")?,
                track,
            }],
            (None, Some(list)) => {
                if local_t_sensor.is_some() {
                    return Err(PyValueError::new_err(
                        "give local_t_sensor inside pose_sources, not beside it",
                    ));
                }
                list.iter()
                    .map(|(id, m)| {
                        Ok(PoseSource {
                            sensor_id: *id,
                            local_t_sensor: np::to_pose_or_identity(py, m.as_ref(), "local_t_sensor")?,
                            track,
                        })
                    })
                    .collect::<PyResult<Vec<_>>>()?
            }
            _ => {
                return Err(PyValueError::new_err(
                    "give either pose_sensor (with local_t_sensor) or pose_sources",
                ))
            }
        };
        let config = FuserConfig {
            range_sensor,
            model: model.get().inner.clone(),
            pose_sources: sources,
            max_delay_ns,
            silence_ns,
            max_pending,
        };
        // Checked now, so that a bad configuration fails where it is written.
        syncscan_fusion::Fuser::new(config.clone()).map_err(|e| ConfigError::new_err(e.to_string()))?;
        Ok(PyFuserConfig { inner: config })
    }

    /// The range sensor's id.
    #[getter]
    fn range_sensor(&self) -> u32 {
        self.inner.range_sensor
    }

    /// The range sensor's model.
    #[getter]
    fn model(&self) -> RangeModel {
        RangeModel {
            inner: self.inner.model.clone(),
        }
    }

    /// The pose sources in order of preference: `(sensor_id, local_t_sensor 4x4 float64)`.
    #[getter]
    fn pose_sources<'py>(&self, py: Python<'py>) -> PyResult<Vec<(u32, Bound<'py, PyAny>)>> {
        self.inner
            .pose_sources
            .iter()
            .map(|s| Ok((s.sensor_id, np::pose(py, &s.local_t_sensor)?)))
            .collect()
    }

    /// How far (ns) a frame may fall behind the watermark while it waits for poses.
    #[getter]
    fn max_delay_ns(&self) -> i64 {
        self.inner.max_delay_ns
    }

    /// A source whose newest sample is further (ns) behind the watermark is skipped.
    #[getter]
    fn silence_ns(&self) -> i64 {
        self.inner.silence_ns
    }

    /// At most this many frames wait.
    #[getter]
    fn max_pending(&self) -> usize {
        self.inner.max_pending
    }

    /// The pose-track interpolation: `"linear"` or `"cubic"`.
    #[getter]
    fn interpolation(&self) -> &'static str {
        match self.inner.pose_sources.first().map(|s| s.track.interpolation) {
            Some(Interpolation::CubicHermite) => "cubic",
            _ => "linear",
        }
    }

    fn __repr__(&self) -> String {
        let c = &self.inner;
        let sources: Vec<String> = c.pose_sources.iter().map(|s| s.sensor_id.to_string()).collect();
        format!(
            "FuserConfig(range_sensor={}, model={}, pose_sources=[{}], max_delay_ns={}, silence_ns={}, max_pending={}, interpolation={})",
            c.range_sensor,
            RangeModel { inner: c.model.clone() }.__repr__(),
            sources.join(", "),
            c.max_delay_ns,
            c.silence_ns,
            c.max_pending,
            crate::model::py_str(self.interpolation())
        )
    }
}

impl Fuser {
    fn frame(&mut self, py: Python<'_>, f: syncscan_fusion::FusedFrame) -> PyResult<FusedFrame> {
        let image = np::from_slice(
            py,
            "float32",
            &[f.image.nu() as usize, f.image.nv() as usize],
            f.image.data(),
        )?;
        let frame = FusedFrame {
            sensor_id: f.sensor_id,
            sequence: f.sequence,
            stamp_ns: f.stamp.nanos(),
            pose_sensor: f.pose_sensor,
            fell_back: f.fell_back,
            method: method_name(f.lookup.method).to_owned(),
            before_ns: f.lookup.before.nanos(),
            after_ns: f.lookup.after.nanos(),
            quality: f.lookup.quality,
            origin: f.points.origin,
            points: np::points(py, &f.points.points)?.unbind(),
            image: image.unbind(),
            world_t_local: np::pose(py, &f.world_t_local)?.unbind(),
            world_t_sensor: np::pose(py, &f.world_t_sensor)?.unbind(),
        };
        // The arrays are copies: give the buffers back for the next frames.
        self.inner.recycle(f);
        Ok(frame)
    }

    fn push_bytes(&mut self, bytes: &[u8]) -> PyResult<String> {
        let (header, msg) = wire::decode(bytes).map_err(|e| DecodeError::new_err(e.to_string()))?;
        Ok(routed_name(self.inner.push_message(&header, &msg)))
    }
}

#[pymethods]
impl Fuser {
    /// A fuser for `config` (a `FuserConfig`).
    ///
    /// Raises:
    ///     ConfigError: the configuration is invalid.
    #[new]
    fn new(config: &Bound<'_, PyFuserConfig>) -> PyResult<Fuser> {
        let inner =
            syncscan_fusion::Fuser::new(config.get().inner.clone()).map_err(|e| ConfigError::new_err(e.to_string()))?;
        Ok(Fuser { inner, ended: false })
    }

    /// The configuration this fuser runs with.
    #[getter]
    fn config(&self) -> PyFuserConfig {
        PyFuserConfig {
            inner: self.inner.config().clone(),
        }
    }

    /// A fuser for the range sensor `info` describes (its id, model and `local_t_sensor`).
    ///
    /// Args:
    ///     info: a range sensor's `SensorInfo`.
    ///     pose_sensor: the pose sensor placing it.
    ///     kwargs: the bounds, as for `FuserConfig(...)` (`max_delay_ns=...`).
    ///
    /// Returns:
    ///     Fuser: the fuser.
    ///
    /// Raises:
    ///     ValueError: `info` has no range model.
    ///     ConfigError: the configuration is invalid.
    #[staticmethod]
    #[pyo3(signature = (info, pose_sensor, **kwargs))]
    fn from_info(
        py: Python<'_>,
        info: &Bound<'_, SensorInfo>,
        pose_sensor: u32,
        kwargs: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Fuser> {
        let i = &info.get().inner;
        let SensorModel::Range { model, .. } = &i.model else {
            return Err(PyValueError::new_err(format!("sensor {:?} has no range model", i.name)));
        };
        let model = Bound::new(py, RangeModel { inner: model.clone() })?;
        let local = np::pose(py, &i.local_t_sensor)?;
        let kwargs = match kwargs {
            Some(k) => k.copy()?,
            None => PyDict::new(py),
        };
        let config = py
            .get_type::<PyFuserConfig>()
            .call((i.id, model, pose_sensor, local), Some(&kwargs))?
            .downcast_into::<PyFuserConfig>()?;
        Fuser::new(&config)
    }

    /// Routes one wire message: range images of the range sensor and poses of a pose source.
    ///
    /// Args:
    ///     data: an `Entry` (decoded in place) or any bytes-like object.
    ///
    /// Returns:
    ///     str: `"range"`, `"pose:<outcome>"` (`stored`, `replaced`, `low_quality`, `too_old`)
    ///     or `"ignored"`.
    ///
    /// Raises:
    ///     DecodeError: a bad message.
    ///     ClosedError: a released entry.
    fn push_message(&mut self, py: Python<'_>, data: &Bound<'_, PyAny>) -> PyResult<String> {
        if let Ok(entry) = data.downcast::<crate::reader::Entry>() {
            return entry.try_borrow()?.with_bytes(py, |b| self.push_bytes(b));
        }
        let (buffer, _) = np::input::<u8>(data, "message (bytes)")?;
        let aligned = wire::AlignedBuf::from_bytes(&buffer.to_vec(py)?);
        self.push_bytes(aligned.as_slice())
    }

    /// Takes every entry that is ready on each reader and pushes it, decoded in shared memory;
    /// never blocks. When every reader's writer has closed (or died) and all was taken, the
    /// streams ended: the fuser is finished once and `ended` becomes true.
    ///
    /// Args:
    ///     readers: `SyncReader`s, `FifoReader`s (the next entries) or `LatestReader`s (the
    ///         newest, if unseen).
    ///
    /// Returns:
    ///     int: how many entries were taken.
    ///
    /// Raises:
    ///     DecodeError: a bad entry.
    ///     TypeError: an argument that is not a reader.
    ///     ClosedError: a closed reader.
    #[pyo3(signature = (*readers))]
    fn pump(&mut self, readers: &Bound<'_, pyo3::types::PyTuple>) -> PyResult<usize> {
        fn gone(s: syncscan_shm::WriterStatus) -> bool {
            !matches!(s, syncscan_shm::WriterStatus::Alive { .. })
        }
        let mut taken = 0;
        let mut all_ended = !readers.is_empty();
        for r in readers.iter() {
            // The writer's state is read before draining: a writer seen closed published
            // everything before, so the drain below takes all of it.
            let ended = if let Ok(r) = r.downcast::<crate::reader::FifoReader>() {
                let mut r = r.try_borrow_mut()?;
                let reader = r.inner.as_mut().ok_or_else(|| closed("reader"))?;
                let ended = gone(reader.writer_status());
                while let Some(e) = reader.try_next().map_err(ToPyErr::to_py)? {
                    self.push_bytes(e.bytes())?;
                    taken += 1;
                }
                ended
            } else if let Ok(r) = r.downcast::<crate::reader::SyncReader>() {
                let mut r = r.try_borrow_mut()?;
                let reader = r.inner.as_mut().ok_or_else(|| closed("reader"))?;
                let ended = gone(reader.writer_status());
                while let Some(e) = reader.try_next().map_err(ToPyErr::to_py)? {
                    self.push_bytes(e.bytes())?;
                    taken += 1;
                }
                ended
            } else if let Ok(r) = r.downcast::<crate::reader::LatestReader>() {
                let mut r = r.try_borrow_mut()?;
                let reader = r.inner.as_mut().ok_or_else(|| closed("reader"))?;
                let ended = gone(reader.writer_status());
                if let Some(e) = reader.wait_newer(Duration::ZERO).map_err(ToPyErr::to_py)? {
                    self.push_bytes(e.bytes())?;
                    taken += 1;
                }
                ended
            } else {
                return Err(PyTypeError::new_err(format!(
                    "pump takes SyncReader, FifoReader or LatestReader objects, got {}",
                    r.get_type()
                )));
            };
            all_ended &= ended;
        }
        if all_ended && !self.ended {
            // End of stream: frames still waiting are fused if their poses are there, else
            // dropped as `end_of_stream`; `frames()` returns what is left.
            self.inner.finish();
        }
        self.ended = all_ended;
        Ok(taken)
    }

    /// Whether the streams ended: the last `pump` found every reader's writer closed (or dead)
    /// and drained, and finished the fuser (see `finish()`); `frames()` gives the rest.
    #[getter]
    fn ended(&self) -> bool {
        self.ended
    }

    /// Adds a range frame of the range sensor.
    ///
    /// Args:
    ///     ranges: `(nu, nv)` float32 (copied only if the frame has to wait).
    ///     stamp_ns: its acquisition stamp, ns of the global clock.
    ///     sequence: its sequence number.
    ///     sync: its sync kind (`"h_synced"`, `"s_synced"`, `"unsynced"`).
    ///
    /// Raises:
    ///     TypeError: a wrong dtype.
    ///     ValueError: a wrong shape or sync kind.
    #[pyo3(signature = (ranges, stamp_ns, sequence = 0, sync = "h_synced"))]
    fn push_range(
        &mut self,
        py: Python<'_>,
        ranges: &Bound<'_, PyAny>,
        stamp_ns: i64,
        sequence: u64,
        sync: &str,
    ) -> PyResult<()> {
        let (buffer, shape) = np::input::<f32>(ranges, "ranges (float32)")?;
        let [nu, nv] = shape[..] else {
            return Err(PyValueError::new_err(format!(
                "ranges must be 2-D (nu, nv), got shape {shape:?}"
            )));
        };
        let data = buffer.to_vec(py)?;
        let view =
            RangeImageView::new(nu as u32, nv as u32, &data).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let meta = Meta {
            sensor_id: self.inner.config().range_sensor,
            sequence,
            stamp: Stamp::from_nanos(stamp_ns),
            sync: crate::wire::sync_kind(sync)?,
        };
        self.inner.push_range(&meta, view);
        Ok(())
    }

    /// Adds a pose sample.
    ///
    /// Args:
    ///     stamp_ns: the sample's stamp, ns of the global clock.
    ///     matrix: its `world_T_local`, 4x4 float64 rigid transform.
    ///     sensor_id: the pose sensor (default: the most preferred source).
    ///     quality: in [0, 1].
    ///
    /// Returns:
    ///     str: `"stored"`, `"replaced"`, `"low_quality"`, `"too_old"` or `"other_sensor"`.
    ///
    /// Raises:
    ///     TypeError: a wrong dtype.
    ///     ValueError: not 4x4 or not rigid.
    #[pyo3(signature = (stamp_ns, matrix, sensor_id = None, quality = 1.0))]
    fn push_pose(
        &mut self,
        py: Python<'_>,
        stamp_ns: i64,
        matrix: &Bound<'_, PyAny>,
        sensor_id: Option<u32>,
        quality: f32,
    ) -> PyResult<String> {
        let sample = PoseSample {
            sensor_id: sensor_id.unwrap_or(self.inner.config().pose_sources[0].sensor_id),
            stamp: Stamp::from_nanos(stamp_ns),
            quality,
            world_t_local: np::to_pose(py, matrix, "pose")?,
        };
        Ok(outcome_name(self.inner.push_pose(sample)).to_owned())
    }

    /// Moves the global-clock watermark to `stamp_ns` without data (frames stop waiting for a
    /// silent stream).
    fn advance(&mut self, stamp_ns: i64) {
        self.inner.advance(Stamp::from_nanos(stamp_ns));
    }

    /// The next fused frame, or `None`.
    fn poll(&mut self, py: Python<'_>) -> PyResult<Option<FusedFrame>> {
        match self.inner.poll() {
            Some(f) => Ok(Some(self.frame(py, f)?)),
            None => Ok(None),
        }
    }

    /// Every fused frame ready now, oldest first.
    fn frames(&mut self, py: Python<'_>) -> PyResult<Vec<FusedFrame>> {
        let mut out = Vec::new();
        while let Some(f) = self.inner.poll() {
            out.push(self.frame(py, f)?);
        }
        Ok(out)
    }

    /// Ends the streams: waiting frames are fused if their poses are there, else dropped as
    /// `end_of_stream`.
    fn finish(&mut self) {
        self.inner.finish();
        self.ended = true;
    }

    /// Frames waiting for poses.
    #[getter]
    fn pending(&self) -> usize {
        self.inner.pending()
    }

    /// The newest stamp seen or given to `advance`, ns.
    #[getter]
    fn watermark_ns(&self) -> i64 {
        self.inner.watermark().nanos()
    }

    /// Counters: `received`, `fused`, `waited`, `fell_back`, `poses_stored`, `poses_ignored`,
    /// and `dropped` (a dict of every drop reason to its count).
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let s = self.inner.stats();
        let d = PyDict::new(py);
        d.set_item("received", s.received)?;
        d.set_item("fused", s.fused)?;
        d.set_item("waited", s.waited)?;
        d.set_item("fell_back", s.fell_back)?;
        d.set_item("poses_stored", s.poses_stored)?;
        d.set_item("poses_ignored", s.poses_ignored)?;
        let dropped = PyDict::new(py);
        for r in syncscan_fusion::DropReason::ALL {
            dropped.set_item(r.name(), s.dropped(r))?;
        }
        d.set_item("dropped", dropped)?;
        Ok(d)
    }
}

fn intrinsics(arg: Option<&Bound<'_, PyAny>>) -> PyResult<Option<Intrinsics>> {
    let Some(arg) = arg.filter(|a| !a.is_none()) else {
        return Ok(None);
    };
    let text = if let Ok(s) = arg.extract::<String>() {
        s
    } else if let Ok(v) = arg.extract::<Vec<f64>>() {
        v.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(",")
    } else {
        return Err(PyTypeError::new_err(
            "intrinsics must be fr1, fr2, fr3, \"fx,fy,cx,cy\" or a sequence of 4 floats",
        ));
    };
    Intrinsics::parse(&text).map(Some).ok_or_else(|| {
        PyValueError::new_err(format!(
            "intrinsics {text:?}: expected fr1, fr2, fr3 or fx,fy,cx,cy with positive focal lengths"
        ))
    })
}

/// Fuses a TUM RGB-D sequence folder like `syncscan replay tum DIR --json` and returns the same
/// document as a dict (`sequence`, `intrinsics`, `frames`, `fused`, `dropped`, `points_out`,
/// `max_bracket_gap_ms`, `consistency_mm`, `consistency_far_mm`, `nearest`, `out`), plus
/// `skipped` (unusable images: `(file, line, why)`) and, with `cloud=True`, `cloud`: the
/// voxel-downsampled `(n, 3)` float32 points. Runs with the GIL released.
///
/// Args:
///     dir: the sequence folder (`rgb.txt`, `depth.txt`, `groundtruth.txt`, ...).
///     every: fuse every `every`-th depth frame.
///     max_frames: stop after this many frames (`None`: all).
///     intrinsics: `"fr1"`/`"fr2"`/`"fr3"`, or `[fx, fy, cx, cy]` (default: from the name).
///     voxel: the voxel size of the downsampled cloud, metres.
///     max_gap_ms: no pose interpolation across a longer gap of the ground truth.
///     cubic: cubic Hermite instead of linear pose interpolation.
///     out: write the cloud there as a binary PLY.
///     cloud: add the cloud to the result.
///
/// Returns:
///     dict: the document (see above).
///
/// Raises:
///     TumError: an unreadable sequence.
///     ValueError: bad options.
#[pyfunction]
#[pyo3(signature = (dir, every = 1, max_frames = None, intrinsics = None, voxel = 0.01, max_gap_ms = 100.0, cubic = false, out = None, cloud = false))]
#[allow(clippy::too_many_arguments)]
pub fn replay_tum<'py>(
    py: Python<'py>,
    dir: std::path::PathBuf,
    every: usize,
    max_frames: Option<usize>,
    intrinsics: Option<&Bound<'py, PyAny>>,
    voxel: f32,
    max_gap_ms: f64,
    cubic: bool,
    out: Option<std::path::PathBuf>,
    cloud: bool,
) -> PyResult<Bound<'py, PyDict>> {
    if every == 0 {
        return Err(PyValueError::new_err("every must be at least 1"));
    }
    if !(voxel.is_finite() && voxel > 0.0) {
        return Err(PyValueError::new_err("voxel must be a positive number of metres"));
    }
    if !(max_gap_ms.is_finite() && max_gap_ms > 0.0) {
        return Err(PyValueError::new_err("max_gap_ms must be positive"));
    }
    let options = ReplayOptions {
        every,
        max_frames,
        intrinsics: self::intrinsics(intrinsics)?,
        voxel,
        max_gap_ns: (max_gap_ms * 1e6).round() as i64,
        interpolation: if cubic {
            Interpolation::CubicHermite
        } else {
            Interpolation::Linear
        },
        keep_cloud: out.is_some() || cloud,
        ..ReplayOptions::default()
    };
    let report = py
        .allow_threads(|| syncscan_fusion::tum::replay(&dir, &options))
        .map_err(|e| TumError::new_err(format!("replaying {}: {e}", dir.display())))?;
    if let Some(path) = &out {
        let written = std::fs::File::create(path).and_then(|f| {
            syncscan_fusion::ply::write_points(std::io::BufWriter::new(f), &report.cloud)
                .map_err(|e| std::io::Error::other(e.to_string()))
        });
        written.map_err(|e| pyo3::exceptions::PyOSError::new_err(format!("writing {}: {e}", path.display())))?;
    }
    let d = PyDict::new(py);
    let i = report.intrinsics;
    d.set_item("sequence", &report.sequence)?;
    d.set_item("intrinsics", vec![i.fx, i.fy, i.cx, i.cy])?;
    d.set_item("frames", report.frames)?;
    d.set_item("fused", report.fused)?;
    let dropped = PyDict::new(py);
    for (k, v) in &report.dropped {
        dropped.set_item(k, v)?;
    }
    d.set_item("dropped", dropped)?;
    d.set_item("points_out", report.points_out)?;
    d.set_item("max_bracket_gap_ms", report.max_bracket_gap_ms)?;
    d.set_item("consistency_mm", report.consistency_mm)?;
    d.set_item("consistency_far_mm", report.consistency_far_mm)?;
    let nearest = PyDict::new(py);
    nearest.set_item("fused", report.nearest.fused)?;
    nearest.set_item("mean_pose_diff_mm", report.nearest.mean_pose_diff_mm)?;
    nearest.set_item("mean_rot_diff_deg", report.nearest.mean_rot_diff_deg)?;
    d.set_item("nearest", nearest)?;
    d.set_item("out", out.map(|p| p.display().to_string()))?;
    d.set_item("skipped", report.skipped.clone())?;
    if cloud {
        d.set_item("cloud", np::points(py, &report.cloud)?)?;
    }
    Ok(d)
}
