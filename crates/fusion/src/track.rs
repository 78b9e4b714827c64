//! [`PoseTrack`]: a time-ordered, bounded buffer of one pose sensor's samples, and lookup of
//! `world_T_local` at any stamp inside it.
//!
//! A lookup is exact at a sample's stamp and interpolated between the two samples that bracket
//! the stamp otherwise: linear translation and SLERP on the shortest arc
//! ([`Interpolation::Linear`]), or a cubic Hermite curve through the bracketing samples with
//! tangents from their neighbours ([`Interpolation::CubicHermite`]), which follows fast, curved
//! motion more closely. A lookup never extrapolates silently: a stamp before the oldest sample is
//! [`LookupError::TooOld`], one after the newest is [`LookupError::NotYetAvailable`] (the caller
//! should wait, see [`Fuser`](crate::Fuser)), and bracketing samples further apart than
//! [`TrackConfig::max_gap_ns`] give [`LookupError::GapTooLarge`]. Bounded extrapolation exists,
//! but only through its own method, [`PoseTrack::lookup_extrapolated`].

use std::collections::VecDeque;

use nalgebra::Vector3;
use syncscan_core::{Pose, PoseSample, Stamp};

use crate::error::ConfigError;
use crate::so3;

/// How a track interpolates between the two samples that bracket a stamp.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Interpolation {
    /// Linear translation and SLERP on the shortest arc: exact for constant linear and angular
    /// velocity, needs only the two bracketing samples.
    #[default]
    Linear,
    /// Cubic Hermite in translation and in the rotation's tangent space at the earlier sample,
    /// with tangents from the neighbouring samples (`k-1` and `k+2`, when they exist within
    /// `max_gap_ns`). Exact at samples like `Linear`; closer to the true path under acceleration.
    CubicHermite,
}

/// Bounds and behaviour of a [`PoseTrack`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct TrackConfig {
    /// Samples older than the newest one by more than this are evicted (nanoseconds).
    pub max_age_ns: i64,
    /// At most this many samples are kept; the oldest go first.
    pub max_samples: usize,
    /// Largest distance between the two bracketing samples that may be interpolated across
    /// (nanoseconds). A longer gap (an occluded tracker, dropped packets) is an error, not a guess.
    pub max_gap_ns: i64,
    /// Interpolation between bracketing samples.
    pub interpolation: Interpolation,
    /// Samples with a quality below this, and every sample of quality `0` ("not valid"), are
    /// not stored.
    pub min_quality: f32,
}

impl Default for TrackConfig {
    /// 10 s and 8192 samples of history, 100 ms maximum gap, linear interpolation, any valid
    /// sample.
    fn default() -> Self {
        TrackConfig {
            max_age_ns: 10_000_000_000,
            max_samples: 8192,
            max_gap_ns: 100_000_000,
            interpolation: Interpolation::Linear,
            min_quality: 0.0,
        }
    }
}

impl TrackConfig {
    /// Checks that the bounds are usable (positive and finite).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.max_age_ns <= 0 {
            return Err(ConfigError::NotPositive {
                what: "track max_age_ns",
                value: self.max_age_ns as f64,
            });
        }
        if self.max_samples < 2 {
            return Err(ConfigError::NotPositive {
                what: "track max_samples - 1",
                value: self.max_samples as f64 - 1.0,
            });
        }
        if self.max_gap_ns <= 0 {
            return Err(ConfigError::NotPositive {
                what: "track max_gap_ns",
                value: self.max_gap_ns as f64,
            });
        }
        if !self.min_quality.is_finite() {
            return Err(ConfigError::NotPositive {
                what: "track min_quality (finite)",
                value: self.min_quality as f64,
            });
        }
        Ok(())
    }
}

/// What [`PoseTrack::push`] did with a sample. Bad or late data is not an error: it is reported.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum PushOutcome {
    /// The sample was stored in stamp order.
    Stored,
    /// A sample with the same stamp was replaced.
    Replaced,
    /// The quality was `0` or below [`TrackConfig::min_quality`]; not stored.
    LowQuality,
    /// The sample is older than the retained history; not stored.
    TooOld,
    /// The sample belongs to another pose sensor; not stored.
    OtherSensor,
}

/// How a [`Lookup`] was computed.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum LookupMethod {
    /// A sample has exactly the requested stamp.
    Exact,
    /// Linear translation and SLERP between the bracketing samples.
    Linear,
    /// Cubic Hermite between the bracketing samples.
    CubicHermite,
    /// Constant-velocity extrapolation beyond the newest (or before the oldest) sample, by
    /// `by_ns` nanoseconds; only from [`PoseTrack::lookup_extrapolated`].
    Extrapolated {
        /// Distance from the nearest sample, nanoseconds.
        by_ns: i64,
    },
}

/// A pose looked up at a stamp.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Lookup {
    /// `world_T_local` at the requested stamp.
    pub pose: Pose,
    /// How it was computed.
    pub method: LookupMethod,
    /// Stamp of the sample before (or at) the requested stamp that was used.
    pub before: Stamp,
    /// Stamp of the sample after (or at) the requested stamp that was used.
    pub after: Stamp,
    /// The lower quality of the samples used.
    pub quality: f32,
}

impl Lookup {
    /// Nanoseconds between the two samples used (`0` for an exact lookup).
    pub fn gap_ns(&self) -> i64 {
        self.after - self.before
    }
}

/// Why a pose cannot be given at a stamp.
#[derive(Copy, Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum LookupError {
    /// The track holds no sample.
    #[error("pose sensor {sensor_id}: no samples yet")]
    Empty {
        /// The pose sensor.
        sensor_id: u32,
    },
    /// The stamp is before the oldest retained sample (evicted or never received).
    #[error("pose sensor {sensor_id}: stamp {stamp} is older than the oldest sample {oldest}")]
    TooOld {
        /// The pose sensor.
        sensor_id: u32,
        /// The requested stamp.
        stamp: Stamp,
        /// The oldest sample held.
        oldest: Stamp,
    },
    /// The stamp is after the newest sample: the sample after it has not arrived yet.
    #[error("pose sensor {sensor_id}: stamp {stamp} is after the newest sample {newest}")]
    NotYetAvailable {
        /// The pose sensor.
        sensor_id: u32,
        /// The requested stamp.
        stamp: Stamp,
        /// The newest sample held.
        newest: Stamp,
    },
    /// The samples that bracket the stamp are too far apart.
    #[error(
        "pose sensor {sensor_id}: stamp {stamp} falls in a gap from {before} to {after}, longer than {max_gap_ns} ns"
    )]
    GapTooLarge {
        /// The pose sensor.
        sensor_id: u32,
        /// The requested stamp.
        stamp: Stamp,
        /// The sample before.
        before: Stamp,
        /// The sample after.
        after: Stamp,
        /// The configured maximum.
        max_gap_ns: i64,
    },
    /// Extrapolation was asked for further than allowed, or with fewer than two samples.
    #[error(
        "pose sensor {sensor_id}: stamp {stamp} is {by_ns} ns from the nearest sample, beyond the extrapolation bound {max_ns} ns"
    )]
    ExtrapolationTooFar {
        /// The pose sensor.
        sensor_id: u32,
        /// The requested stamp.
        stamp: Stamp,
        /// Distance to the nearest sample.
        by_ns: i64,
        /// The allowed bound.
        max_ns: i64,
    },
}

/// A time-ordered buffer of one pose sensor's samples, bounded by age and count.
///
/// Samples may arrive slightly out of order; they are inserted in stamp order. Eviction is
/// relative to the newest sample, so a track's memory is bounded however long it runs.
///
/// ```
/// use syncscan_core::{Pose, PoseSample, Stamp};
/// use syncscan_fusion::{LookupError, PoseTrack, TrackConfig};
///
/// let mut track = PoseTrack::new(7, TrackConfig::default())?;
/// for (ns, x) in [(0, 0.0), (10_000_000, 1.0)] {
///     let pose = Pose::from_translation_quaternion([x, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0])?;
///     track.push(PoseSample { sensor_id: 7, stamp: Stamp(ns), quality: 1.0, world_t_local: pose });
/// }
/// let mid = track.lookup(Stamp(2_500_000))?;
/// assert!((mid.pose.translation().x - 0.25).abs() < 1e-12);
/// assert!(matches!(track.lookup(Stamp(20_000_000)), Err(LookupError::NotYetAvailable { .. })));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug)]
pub struct PoseTrack {
    sensor_id: u32,
    config: TrackConfig,
    samples: VecDeque<PoseSample>,
}

impl PoseTrack {
    /// An empty track for pose sensor `sensor_id`.
    pub fn new(sensor_id: u32, config: TrackConfig) -> Result<PoseTrack, ConfigError> {
        config.validate()?;
        Ok(PoseTrack {
            sensor_id,
            config,
            samples: VecDeque::new(),
        })
    }

    /// The pose sensor this track holds.
    pub fn sensor_id(&self) -> u32 {
        self.sensor_id
    }

    /// The configuration.
    pub fn config(&self) -> &TrackConfig {
        &self.config
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether the track holds no sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Stamp of the oldest sample held.
    pub fn oldest(&self) -> Option<Stamp> {
        self.samples.front().map(|s| s.stamp)
    }

    /// Stamp of the newest sample held.
    pub fn newest(&self) -> Option<Stamp> {
        self.samples.back().map(|s| s.stamp)
    }

    /// The samples held, oldest first.
    pub fn samples(&self) -> impl ExactSizeIterator<Item = &PoseSample> + '_ {
        self.samples.iter()
    }

    /// Adds a sample in stamp order and evicts what falls out of the bounds.
    pub fn push(&mut self, sample: PoseSample) -> PushOutcome {
        if sample.sensor_id != self.sensor_id {
            return PushOutcome::OtherSensor;
        }
        if !(sample.quality > 0.0 && sample.quality >= self.config.min_quality) {
            return PushOutcome::LowQuality;
        }
        let outcome = match self.samples.back() {
            None => {
                self.samples.push_back(sample);
                PushOutcome::Stored
            }
            Some(last) if last.stamp < sample.stamp => {
                self.samples.push_back(sample);
                PushOutcome::Stored
            }
            Some(last) => {
                if sample.stamp < last.stamp - self.config.max_age_ns {
                    return PushOutcome::TooOld;
                }
                let k = self.samples.partition_point(|s| s.stamp < sample.stamp);
                if self.samples.get(k).is_some_and(|s| s.stamp == sample.stamp) {
                    self.samples[k] = sample;
                    PushOutcome::Replaced
                } else {
                    self.samples.insert(k, sample);
                    PushOutcome::Stored
                }
            }
        };
        self.evict();
        outcome
    }

    fn evict(&mut self) {
        let Some(newest) = self.newest() else { return };
        let horizon = newest - self.config.max_age_ns;
        while self.samples.front().is_some_and(|s| s.stamp < horizon) {
            self.samples.pop_front();
        }
        while self.samples.len() > self.config.max_samples {
            self.samples.pop_front();
        }
    }

    /// Drops every sample older than `stamp` except the last one before it, so that lookups at
    /// `stamp` and later still work (for callers that know no earlier lookup will come).
    pub fn forget_before(&mut self, stamp: Stamp) {
        let k = self.samples.partition_point(|s| s.stamp < stamp);
        for _ in 0..k.saturating_sub(1) {
            self.samples.pop_front();
        }
    }

    /// `world_T_local` at `stamp`: exact at a sample, interpolated between the bracketing samples
    /// otherwise. Never extrapolates.
    pub fn lookup(&self, stamp: Stamp) -> Result<Lookup, LookupError> {
        let sensor_id = self.sensor_id;
        let (Some(first), Some(last)) = (self.samples.front(), self.samples.back()) else {
            return Err(LookupError::Empty { sensor_id });
        };
        if stamp < first.stamp {
            return Err(LookupError::TooOld {
                sensor_id,
                stamp,
                oldest: first.stamp,
            });
        }
        if stamp > last.stamp {
            return Err(LookupError::NotYetAvailable {
                sensor_id,
                stamp,
                newest: last.stamp,
            });
        }
        let k = self.samples.partition_point(|s| s.stamp < stamp);
        let b = &self.samples[k];
        if b.stamp == stamp {
            return Ok(Lookup {
                pose: b.world_t_local,
                method: LookupMethod::Exact,
                before: stamp,
                after: stamp,
                quality: b.quality,
            });
        }
        // stamp > first.stamp, so k >= 1.
        let a = &self.samples[k - 1];
        let gap = b.stamp - a.stamp;
        if gap > self.config.max_gap_ns {
            return Err(LookupError::GapTooLarge {
                sensor_id,
                stamp,
                before: a.stamp,
                after: b.stamp,
                max_gap_ns: self.config.max_gap_ns,
            });
        }
        let alpha = (stamp - a.stamp) as f64 / gap as f64;
        let (pose, method) = match self.config.interpolation {
            Interpolation::Linear => (
                lerp_pose(&a.world_t_local, &b.world_t_local, alpha),
                LookupMethod::Linear,
            ),
            Interpolation::CubicHermite => (self.hermite(k - 1, alpha), LookupMethod::CubicHermite),
        };
        Ok(Lookup {
            pose,
            method,
            before: a.stamp,
            after: b.stamp,
            quality: a.quality.min(b.quality),
        })
    }

    /// Like [`lookup`](Self::lookup), but a stamp up to `max_ns` beyond the newest (or before
    /// the oldest) sample is extrapolated at the constant velocity of the two outermost samples.
    /// Use it only where a late answer is worse than a guessed one; the [`Fuser`](crate::Fuser)
    /// never does.
    pub fn lookup_extrapolated(&self, stamp: Stamp, max_ns: i64) -> Result<Lookup, LookupError> {
        let err = match self.lookup(stamp) {
            Ok(l) => return Ok(l),
            Err(e) => e,
        };
        let n = self.samples.len();
        let (a, b, by_ns) = match err {
            LookupError::NotYetAvailable { newest, .. } if n >= 2 => {
                (&self.samples[n - 2], &self.samples[n - 1], stamp - newest)
            }
            LookupError::TooOld { oldest, .. } if n >= 2 => (&self.samples[0], &self.samples[1], oldest - stamp),
            LookupError::NotYetAvailable { newest: near, .. } | LookupError::TooOld { oldest: near, .. } => {
                return Err(LookupError::ExtrapolationTooFar {
                    sensor_id: self.sensor_id,
                    stamp,
                    by_ns: (stamp - near).saturating_abs(),
                    max_ns: 0,
                })
            }
            other => return Err(other),
        };
        if by_ns > max_ns {
            return Err(LookupError::ExtrapolationTooFar {
                sensor_id: self.sensor_id,
                stamp,
                by_ns,
                max_ns,
            });
        }
        let gap = b.stamp - a.stamp;
        if gap > self.config.max_gap_ns {
            return Err(LookupError::GapTooLarge {
                sensor_id: self.sensor_id,
                stamp,
                before: a.stamp,
                after: b.stamp,
                max_gap_ns: self.config.max_gap_ns,
            });
        }
        let alpha = (stamp - a.stamp) as f64 / gap as f64;
        Ok(Lookup {
            pose: lerp_pose(&a.world_t_local, &b.world_t_local, alpha),
            method: LookupMethod::Extrapolated { by_ns },
            before: a.stamp,
            after: b.stamp,
            quality: a.quality.min(b.quality),
        })
    }

    /// Cubic Hermite on the interval from sample `k` to `k + 1` at fraction `alpha`.
    fn hermite(&self, k: usize, alpha: f64) -> Pose {
        let s = &self.samples;
        let (p0, p1) = (&s[k], &s[k + 1]);
        let max_gap = self.config.max_gap_ns;
        let prev = k
            .checked_sub(1)
            .map(|i| &s[i])
            .filter(|p| p0.stamp - p.stamp <= max_gap);
        let next = s.get(k + 2).filter(|n| n.stamp - p1.stamp <= max_gap);
        let h = (p1.stamp - p0.stamp) as f64 * 1e-9;
        let secs = |x: &PoseSample| (x.stamp - p0.stamp) as f64 * 1e-9;

        // Translation: tangents (per second) by central differences, the secant at an end.
        let t0 = p0.world_t_local.translation();
        let t1 = p1.world_t_local.translation();
        let secant = (t1 - t0) / h;
        let m0 = prev.map_or(secant, |p| (t1 - p.world_t_local.translation()) / (h - secs(p)));
        let m1 = next.map_or(secant, |n| (n.world_t_local.translation() - t0) / secs(n));
        let t = hermite_vec(&Vector3::zeros(), &(t1 - t0), &(m0 * h), &(m1 * h), alpha) + t0;

        // Rotation: the same curve in the tangent space at p0's rotation, where p0 is 0 and p1
        // is log(q0^-1 q1); exp brings it back, so the ends are exactly q0 and q1.
        let q0 = p0.world_t_local.rotation();
        let q0_inv = q0.inverse();
        let tangent = |x: &PoseSample| so3::log(&(q0_inv * x.world_t_local.rotation()));
        let v1 = tangent(p1);
        let w_secant = v1 / h;
        let w0 = prev.map_or(w_secant, |p| (v1 - tangent(p)) / (h - secs(p)));
        let w1 = next.map_or(w_secant, |n| tangent(n) / secs(n));
        let v = hermite_vec(&Vector3::zeros(), &v1, &(w0 * h), &(w1 * h), alpha);
        Pose::new(t, q0 * so3::exp(&v))
    }
}

/// Linear translation and SLERP (shortest arc) from `a` (`alpha = 0`) to `b` (`alpha = 1`).
pub fn lerp_pose(a: &Pose, b: &Pose, alpha: f64) -> Pose {
    let t = a.translation() + (b.translation() - a.translation()) * alpha;
    Pose::new(t, so3::slerp(&a.rotation(), &b.rotation(), alpha))
}

/// The cubic Hermite curve from `p0` to `p1` with end tangents `m0`, `m1` (per unit of `s`).
fn hermite_vec(p0: &Vector3<f64>, p1: &Vector3<f64>, m0: &Vector3<f64>, m1: &Vector3<f64>, s: f64) -> Vector3<f64> {
    let s2 = s * s;
    let s3 = s2 * s;
    let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
    let h10 = s3 - 2.0 * s2 + s;
    let h01 = -2.0 * s3 + 3.0 * s2;
    let h11 = s3 - s2;
    p0 * h00 + m0 * h10 + p1 * h01 + m1 * h11
}

#[cfg(test)]
mod tests;
