//! A two-state Kalman filter on block minima.

use super::ClockEstimator;
use syncscan_core::Stamp;

/// Parameters of [`KalmanEstimator`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct KalmanConfig {
    /// Length of a block in device nanoseconds: one measurement (the block's lowest point) per
    /// block.
    pub block_ns: i64,
    /// Random walk of the offset, ns² per second.
    pub offset_walk: f64,
    /// Random walk of the skew, (ns/ns)² per second.
    pub skew_walk: f64,
    /// Standard deviation of the prior on the skew (ppm).
    pub skew_prior_ppm: f64,
    /// Standard deviation of the device's stamp noise, ns (added to the measurement noise).
    pub read_noise_ns: f64,
}

impl Default for KalmanConfig {
    /// 1 s blocks, 1 µs²/s offset walk, 0.01 ppm/√s skew walk, 100 ppm skew prior, 1 µs stamps.
    fn default() -> KalmanConfig {
        KalmanConfig {
            block_ns: 1_000_000_000,
            offset_walk: 1e6,
            skew_walk: 1e-16,
            skew_prior_ppm: 100.0,
            read_noise_ns: 1_000.0,
        }
    }
}

#[derive(Clone, Debug)]
struct Block {
    start: f64,
    min: f64,
    /// The block's detrended points (kept for the median; the allocation is reused).
    ys: Vec<f64>,
}

#[derive(Clone, Debug)]
struct State {
    x: f64,
    theta: f64,
    skew: f64,
    p: [[f64; 2]; 2],
}

/// A Kalman filter over `(offset, skew)`, measured once per block by the block's lowest
/// `arrival - device` point (detrended by the current skew).
///
/// Delays are one-sided, so a plain Kalman filter on every sample would be biased by the mean
/// delay and disturbed by every late message. The block minimum is close to the lower boundary;
/// its remaining bias is estimated as `scale / n`, the expected minimum of `n` exponential delays
/// (the scale from the block's median excess), and subtracted, and its variance (the square of that bias, for exponential delays, plus
/// the stamp noise) is the measurement noise. Before the first block ends it answers with the
/// lowest point seen, like [`super::PassiveEstimator`] without loosening.
#[derive(Clone, Debug)]
pub struct KalmanEstimator {
    cfg: KalmanConfig,
    origin: Option<(i64, i64)>,
    block: Option<Block>,
    state: Option<State>,
    floor: f64,
    excess: Option<f64>,
}

impl Default for KalmanEstimator {
    fn default() -> KalmanEstimator {
        KalmanEstimator::new(KalmanConfig::default())
    }
}

impl KalmanEstimator {
    /// An estimator with the given parameters (blocks are at least 1 ms).
    pub fn new(mut cfg: KalmanConfig) -> KalmanEstimator {
        cfg.block_ns = cfg.block_ns.max(1_000_000);
        KalmanEstimator {
            cfg,
            origin: None,
            block: None,
            state: None,
            floor: f64::INFINITY,
            excess: None,
        }
    }

    fn skew(&self) -> f64 {
        self.state.as_ref().map_or(0.0, |s| s.skew)
    }

    fn finish_block(&mut self, b: &mut Block) {
        let n = b.ys.len() as f64;
        // Scale of the delays: the median excess over the minimum, over ln 2 (exponential
        // delays); the median ignores the few very late messages that a mean would not.
        let mid = b.ys.len() / 2;
        let (_, median, _) = b.ys.select_nth_unstable_by(mid, f64::total_cmp);
        let block_excess = (*median - b.min) / std::f64::consts::LN_2;
        let excess = match self.excess {
            None => block_excess,
            Some(e) => 0.8 * e + 0.2 * block_excess,
        };
        self.excess = Some(excess);
        let bias = excess / n;
        let r = bias * bias + self.cfg.read_noise_ns * self.cfg.read_noise_ns;
        let z = b.min - bias;
        match &mut self.state {
            None => {
                let s0 = self.cfg.skew_prior_ppm * 1e-6;
                self.state = Some(State {
                    x: b.start,
                    theta: z,
                    skew: 0.0,
                    p: [[r, 0.0], [0.0, s0 * s0]],
                });
            }
            Some(s) => {
                let dt = b.start - s.x;
                let dts = dt.abs() * 1e-9;
                // Predict: theta += skew * dt; P = F P F' + Q.
                s.theta += s.skew * dt;
                let [[p00, p01], [p10, p11]] = s.p;
                let q00 = p00 + dt * (p10 + p01) + dt * dt * p11 + self.cfg.offset_walk * dts;
                let q01 = p01 + dt * p11;
                let q10 = p10 + dt * p11;
                let q11 = p11 + self.cfg.skew_walk * dts;
                // Update with z = theta + v.
                let innov = z - s.theta;
                let sv = q00 + r;
                let (k0, k1) = (q00 / sv, q10 / sv);
                s.theta += k0 * innov;
                s.skew += k1 * innov;
                s.p = [[(1.0 - k0) * q00, (1.0 - k0) * q01], [q10 - k1 * q00, q11 - k1 * q01]];
                s.x = b.start;
            }
        }
    }
}

impl ClockEstimator for KalmanEstimator {
    fn observe(&mut self, device_ns: i64, arrival: Stamp) {
        let y = arrival.0.wrapping_sub(device_ns);
        let (x0, y0) = *self.origin.get_or_insert((device_ns, y));
        let x = device_ns.wrapping_sub(x0) as f64;
        let y = y.wrapping_sub(y0) as f64;
        self.floor = self.floor.min(y);
        let block_ns = self.cfg.block_ns as f64;
        if let Some(mut b) = self.block.take() {
            if x >= b.start + block_ns || x < b.start - block_ns {
                self.finish_block(&mut b);
                b.ys.clear();
                b.start = x;
                b.min = f64::INFINITY;
            }
            self.block = Some(b);
        }
        let skew = self.skew();
        let b = self.block.get_or_insert(Block {
            start: x,
            min: f64::INFINITY,
            ys: Vec::new(),
        });
        let detrended = y - skew * (x - b.start);
        b.ys.push(detrended);
        b.min = b.min.min(detrended);
    }

    fn estimate(&self, device_ns: i64) -> Option<Stamp> {
        let (x0, y0) = self.origin?;
        let x = device_ns.wrapping_sub(x0) as f64;
        let y = match &self.state {
            Some(s) => s.theta + s.skew * (x - s.x),
            None => self.floor,
        };
        Some(Stamp(device_ns.wrapping_add(y0).wrapping_add(y.round() as i64)))
    }

    fn reset(&mut self) {
        *self = KalmanEstimator::new(self.cfg);
    }

    fn drift_ppm(&self) -> Option<f64> {
        self.state.as_ref().map(|s| -s.skew * 1e6)
    }

    fn name(&self) -> &'static str {
        "kalman"
    }
}
