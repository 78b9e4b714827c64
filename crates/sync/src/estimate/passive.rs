//! Olson's passive synchronization (E. Olson, "A passive solution to the sensor synchronization
//! problem", IROS 2010).

use super::ClockEstimator;
use syncscan_core::Stamp;

/// Olson's passive method: the offset estimate is the tightest upper bound
/// `alpha = min(y_k, alpha + eps * |x_k - x_last|)` with `y = arrival - device`, where `eps` is the
/// largest drift rate the device clock may have.
///
/// Guarantees (as long as the device's real drift stays within `eps`): a stamp is never later
/// than its (latency-compensated) arrival and never earlier than the truth, so its error is never
/// larger than arrival stamping's. It does not estimate drift: with a drifting clock its error is
/// the lag of the bound, roughly `sqrt(2 * (eps ± drift) * period * mean_delay)`.
#[derive(Clone, Debug)]
pub struct PassiveEstimator {
    max_drift: f64,
    /// `(x_last, alpha)`: the device time of the bound and the offset bound there.
    state: Option<(i64, i64)>,
}

impl Default for PassiveEstimator {
    /// A bound loosening at 100 ppm: twice the drift of a common crystal.
    fn default() -> PassiveEstimator {
        PassiveEstimator::new(100.0)
    }
}

impl PassiveEstimator {
    /// An estimator whose offset bound loosens at `max_drift_ppm` (clamped to 0..=10000).
    pub fn new(max_drift_ppm: f64) -> PassiveEstimator {
        let ppm = if max_drift_ppm.is_finite() {
            max_drift_ppm.clamp(0.0, 10_000.0)
        } else {
            100.0
        };
        PassiveEstimator {
            max_drift: ppm * 1e-6,
            state: None,
        }
    }
}

impl ClockEstimator for PassiveEstimator {
    fn observe(&mut self, device_ns: i64, arrival: Stamp) {
        let y = arrival.0.wrapping_sub(device_ns);
        self.state = Some(match self.state {
            None => (device_ns, y),
            Some((x_last, alpha)) => {
                let dx = device_ns.abs_diff(x_last) as f64;
                let loosen = (dx * self.max_drift).ceil() as i64;
                if device_ns >= x_last {
                    (device_ns, y.min(alpha.saturating_add(loosen)))
                } else {
                    // An old observation: carry its bound forward to x_last.
                    (x_last, alpha.min(y.saturating_add(loosen)))
                }
            }
        });
    }

    fn estimate(&self, device_ns: i64) -> Option<Stamp> {
        self.state.map(|(_, alpha)| Stamp(device_ns.wrapping_add(alpha)))
    }

    fn reset(&mut self) {
        self.state = None;
    }

    fn name(&self) -> &'static str {
        "passive"
    }
}
