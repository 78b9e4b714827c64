//! Online estimation of a device clock's offset and drift to global time, from pairs of
//! `(device time, arrival time)`.
//!
//! # The model
//! A device stamps a reading with its clock (`device_ns`) at the acquisition instant `t`; the
//! reading arrives at global time `arrival = t + latency + delay`, where `latency` is the path's
//! calibrated constant (subtracted beforehand by [`crate::LatencyCompensation`]) and `delay >= 0`
//! is the random part. So `y = arrival - device_ns` lies *above* the line `offset + skew * x` that
//! maps device time to global time, and the estimators look for that lower boundary:
//!
//! - [`PassiveEstimator`]: Olson's passive method (IROS 2010). Keeps the tightest upper bound on
//!   the offset, loosening it by the maximum drift rate as time passes. Its stamps are never later
//!   than the arrival and never earlier than the truth (if the drift bound holds), so it is never
//!   worse than arrival stamping. It does not estimate drift.
//! - [`HullEstimator`]: the one-way convex hull (Moon, Skelly, Towsley 1999): the lower convex hull
//!   of the points over a sliding window, and the supporting line at the window's middle. Tracks
//!   drift; the default.
//! - [`KalmanEstimator`]: a two-state (offset, skew) Kalman filter fed with the minimum of each
//!   block of samples, its bias corrected for exponential delays.
//!
//! All three run in amortized constant time per sample (see `benches/estimators.rs`) and are
//! checked by one conformance suite (`tests/conformance.rs`). [`AnyEstimator`] picks one at run
//! time by [`Method`].

mod hull;
mod kalman;
mod passive;

pub use hull::{HullConfig, HullEstimator};
pub use kalman::{KalmanConfig, KalmanEstimator};
pub use passive::PassiveEstimator;

use std::fmt;
use std::str::FromStr;
use syncscan_core::Stamp;

/// An online estimator of the map from a device clock to global time.
///
/// Feed observations in (roughly) increasing device time; out-of-order observations are accepted
/// and may be ignored. `arrival` must already have the path's constant latency subtracted.
pub trait ClockEstimator {
    /// Adds one observation: the device's stamp of a reading and when it arrived.
    fn observe(&mut self, device_ns: i64, arrival: Stamp);

    /// The global time at which the device clock read `device_ns`, or `None` before the first
    /// observation.
    fn estimate(&self, device_ns: i64) -> Option<Stamp>;

    /// Forgets everything (after a device clock reset).
    fn reset(&mut self);

    /// The estimated drift of the device clock against global time, in ppm (positive: the device
    /// runs fast), if this estimator tracks drift and has enough data.
    fn drift_ppm(&self) -> Option<f64> {
        None
    }

    /// A short name (`passive`, `hull`, `kalman`).
    fn name(&self) -> &'static str;
}

/// The estimation methods, as named on the command line.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, Default)]
pub enum Method {
    /// [`PassiveEstimator`].
    Passive,
    /// [`HullEstimator`].
    #[default]
    Hull,
    /// [`KalmanEstimator`].
    Kalman,
}

impl Method {
    /// Every method, in a fixed order.
    pub const ALL: [Method; 3] = [Method::Passive, Method::Hull, Method::Kalman];

    /// The name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Method::Passive => "passive",
            Method::Hull => "hull",
            Method::Kalman => "kalman",
        }
    }

    /// A new estimator of this method with default parameters.
    pub fn build(self) -> AnyEstimator {
        match self {
            Method::Passive => AnyEstimator::Passive(PassiveEstimator::default()),
            Method::Hull => AnyEstimator::Hull(HullEstimator::default()),
            Method::Kalman => AnyEstimator::Kalman(KalmanEstimator::default()),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A method name that is not `passive`, `hull` or `kalman`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown estimation method `{0}`: expected passive, hull or kalman")]
pub struct UnknownMethod(pub String);

impl FromStr for Method {
    type Err = UnknownMethod;
    fn from_str(s: &str) -> Result<Method, UnknownMethod> {
        Method::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| UnknownMethod(s.to_string()))
    }
}

/// One of the estimators, chosen at run time.
#[derive(Clone, Debug)]
pub enum AnyEstimator {
    /// Olson's passive method.
    Passive(PassiveEstimator),
    /// The one-way convex hull.
    Hull(HullEstimator),
    /// The block-minimum Kalman filter.
    Kalman(KalmanEstimator),
}

impl ClockEstimator for AnyEstimator {
    fn observe(&mut self, device_ns: i64, arrival: Stamp) {
        match self {
            AnyEstimator::Passive(e) => e.observe(device_ns, arrival),
            AnyEstimator::Hull(e) => e.observe(device_ns, arrival),
            AnyEstimator::Kalman(e) => e.observe(device_ns, arrival),
        }
    }
    fn estimate(&self, device_ns: i64) -> Option<Stamp> {
        match self {
            AnyEstimator::Passive(e) => e.estimate(device_ns),
            AnyEstimator::Hull(e) => e.estimate(device_ns),
            AnyEstimator::Kalman(e) => e.estimate(device_ns),
        }
    }
    fn reset(&mut self) {
        match self {
            AnyEstimator::Passive(e) => e.reset(),
            AnyEstimator::Hull(e) => e.reset(),
            AnyEstimator::Kalman(e) => e.reset(),
        }
    }
    fn drift_ppm(&self) -> Option<f64> {
        match self {
            AnyEstimator::Passive(e) => e.drift_ppm(),
            AnyEstimator::Hull(e) => e.drift_ppm(),
            AnyEstimator::Kalman(e) => e.drift_ppm(),
        }
    }
    fn name(&self) -> &'static str {
        match self {
            AnyEstimator::Passive(e) => e.name(),
            AnyEstimator::Hull(e) => e.name(),
            AnyEstimator::Kalman(e) => e.name(),
        }
    }
}
