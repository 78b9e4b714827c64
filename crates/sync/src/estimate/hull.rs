//! The one-way convex hull estimator (S. Moon, P. Skelly, D. Towsley, "Estimation and removal of
//! clock skew from network delay measurements", INFOCOM 1999), made online with two overlapping
//! windows.

use super::ClockEstimator;
use syncscan_core::Stamp;

/// Parameters of [`HullEstimator`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct HullConfig {
    /// Length of the sliding window in device nanoseconds: older points are forgotten, so a
    /// slowly changing drift (temperature) is followed. The hull in use spans between half of it
    /// and all of it.
    pub window_ns: i64,
    /// The largest drift a fitted line may show, in ppm; steeper fits (from a very short span of
    /// data) are clamped.
    pub max_drift_ppm: f64,
}

impl Default for HullConfig {
    /// A 120 s window and a 500 ppm clamp.
    fn default() -> HullConfig {
        HullConfig {
            window_ns: 120_000_000_000,
            max_drift_ppm: 500.0,
        }
    }
}

/// The lower convex hull of points added in increasing `x` (Andrew's monotone chain: amortized
/// O(1) per point, since points are only appended and popped at the back).
#[derive(Clone, Debug, Default)]
struct LowerHull {
    pts: Vec<(i64, i64)>,
}

/// `> 0` when `o -> a -> b` turns counter-clockwise. Exact in i128 for any i64 inputs of the
/// magnitudes used here (relative coordinates).
fn cross(o: (i64, i64), a: (i64, i64), b: (i64, i64)) -> i128 {
    (a.0 as i128 - o.0 as i128) * (b.1 as i128 - o.1 as i128)
        - (a.1 as i128 - o.1 as i128) * (b.0 as i128 - o.0 as i128)
}

impl LowerHull {
    fn push(&mut self, p: (i64, i64)) {
        if let Some(&last) = self.pts.last() {
            if p.0 < last.0 || (p.0 == last.0 && p.1 >= last.1) {
                // Out of order (a late message) or not lower: cannot tighten the hull's right end.
                return;
            }
            if p.0 == last.0 {
                self.pts.pop();
            }
        }
        while self.pts.len() >= 2 && cross(self.pts[self.pts.len() - 2], self.pts[self.pts.len() - 1], p) <= 0 {
            self.pts.pop();
        }
        self.pts.push(p);
    }

    fn span(&self) -> i64 {
        match (self.pts.first(), self.pts.last()) {
            (Some(a), Some(b)) => b.0.saturating_sub(a.0),
            _ => 0,
        }
    }

    /// The supporting line at the middle of the span: `(anchor, slope)`.
    fn line(&self, max_slope: f64) -> Option<((i64, i64), f64)> {
        let n = self.pts.len();
        match n {
            0 => None,
            1 => Some((self.pts[0], 0.0)),
            _ => {
                let mid = self.pts[0].0.saturating_add(self.span() / 2);
                let i = self.pts.partition_point(|p| p.0 <= mid).clamp(1, n - 1) - 1;
                let (a, b) = (self.pts[i], self.pts[i + 1]);
                let slope = (b.1 as f64 - a.1 as f64) / (b.0 as f64 - a.0 as f64);
                Some((a, slope.clamp(-max_slope, max_slope)))
            }
        }
    }
}

/// The one-way convex hull estimator: the line below every `(device, arrival - device)` point of
/// the window that touches the hull at the window's middle (Moon et al.'s linear-programming
/// solution, which minimizes the summed distance to the points).
///
/// Tracks drift, so its error does not grow with time. Every stamp of a point inside the window is
/// at or before that point's arrival. Two hulls overlap by half a window: the older one is used,
/// the younger one takes over when the older spans a whole window.
#[derive(Clone, Debug)]
pub struct HullEstimator {
    cfg: HullConfig,
    origin: Option<(i64, i64)>,
    cur: LowerHull,
    next: Option<LowerHull>,
    line: Option<((i64, i64), f64)>,
}

impl Default for HullEstimator {
    fn default() -> HullEstimator {
        HullEstimator::new(HullConfig::default())
    }
}

impl HullEstimator {
    /// An estimator with the given parameters (the window is at least 1 ms).
    pub fn new(mut cfg: HullConfig) -> HullEstimator {
        cfg.window_ns = cfg.window_ns.max(1_000_000);
        if !cfg.max_drift_ppm.is_finite() || cfg.max_drift_ppm < 0.0 {
            cfg.max_drift_ppm = HullConfig::default().max_drift_ppm;
        }
        HullEstimator {
            cfg,
            origin: None,
            cur: LowerHull::default(),
            next: None,
            line: None,
        }
    }

    /// Vertices of the hull in use (for diagnostics and tests).
    pub fn hull_len(&self) -> usize {
        self.cur.pts.len()
    }
}

impl ClockEstimator for HullEstimator {
    fn observe(&mut self, device_ns: i64, arrival: Stamp) {
        let y = arrival.0.wrapping_sub(device_ns);
        let (x0, y0) = *self.origin.get_or_insert((device_ns, y));
        let p = (device_ns.wrapping_sub(x0), y.wrapping_sub(y0));
        self.cur.push(p);
        if let Some(next) = &mut self.next {
            next.push(p);
        }
        if self.next.is_none() && self.cur.span() >= self.cfg.window_ns / 2 {
            let mut next = LowerHull::default();
            next.push(p);
            self.next = Some(next);
        }
        if self.cur.span() >= self.cfg.window_ns {
            if let Some(next) = self.next.take() {
                self.cur = next;
            }
        }
        self.line = self.cur.line(self.cfg.max_drift_ppm * 1e-6);
    }

    fn estimate(&self, device_ns: i64) -> Option<Stamp> {
        let ((ax, ay), slope) = self.line?;
        let (x0, y0) = self.origin?;
        let x = device_ns.wrapping_sub(x0);
        let y = ay as f64 + slope * (x.wrapping_sub(ax)) as f64;
        Some(Stamp(device_ns.wrapping_add(y0).wrapping_add(y.round() as i64)))
    }

    fn reset(&mut self) {
        *self = HullEstimator::new(self.cfg);
    }

    fn drift_ppm(&self) -> Option<f64> {
        match self.line {
            Some((_, slope)) if self.cur.pts.len() >= 2 => Some(-slope * 1e6),
            _ => None,
        }
    }

    fn name(&self) -> &'static str {
        "hull"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lower_hull_keeps_only_the_lower_boundary() {
        let mut h = LowerHull::default();
        for p in [(0, 5), (1, 1), (2, 3), (3, 0), (4, 4), (5, 2)] {
            h.push(p);
        }
        assert_eq!(h.pts, vec![(0, 5), (1, 1), (3, 0), (5, 2)]);
        h.push((4, -10)); // out of order: ignored
        assert_eq!(h.pts.len(), 4);
        let ((ax, _), slope) = h.line(1.0).unwrap();
        assert_eq!(ax, 1); // the edge (1,1)-(3,0) straddles the middle x = 2.5
        assert!((slope + 0.5).abs() < 1e-12);
    }
}
