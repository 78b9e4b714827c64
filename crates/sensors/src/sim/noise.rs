//! [`RangeNoise`]: how a simulated range sensor turns a true distance into a measurement:
//! Gaussian noise whose standard deviation grows with distance, dropouts at grazing angles and
//! on dark surfaces, and a working range.

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use syncscan_core::Pose;
use syncscan_scene::Hit;

/// The noise and dropout model of a range sensor.
///
/// `sigma(d) = sigma0_m + sigma_k * d^exponent`: a triangulating sensor (stripe profiler,
/// stereo) has `exponent = 2`, a time-of-flight sensor `exponent = 1` or 0. The returned signal
/// is `albedo * cos(incidence)`; a cell drops out (NaN) when the signal is below `min_signal`
/// (dark surfaces, steep surfaces), when the incidence is beyond `max_incidence_deg` (grazing),
/// outside `[min_range_m, max_range_m]`, or at random with probability `dropout_prob`. Near the
/// thresholds the noise grows, up to `sqrt(3)` times at the threshold, by
/// `sqrt(3 min_signal / signal)` (a weak return is noisier).
#[derive(Copy, Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RangeNoise {
    /// Constant noise term, metres.
    pub sigma0_m: f64,
    /// Distance-dependent noise factor (metres per metre^exponent).
    pub sigma_k: f64,
    /// Exponent of the distance term.
    pub exponent: f64,
    /// Incidence angle beyond which cells drop out, degrees.
    pub max_incidence_deg: f64,
    /// Minimum `albedo * cos(incidence)` for a valid cell.
    pub min_signal: f64,
    /// Closest measurable distance, metres.
    pub min_range_m: f64,
    /// Farthest measurable distance, metres.
    pub max_range_m: f64,
    /// Probability of a random dropout per cell.
    pub dropout_prob: f64,
}

impl Default for RangeNoise {
    fn default() -> Self {
        RangeNoise {
            sigma0_m: 0.0002,
            sigma_k: 0.001,
            exponent: 2.0,
            max_incidence_deg: 75.0,
            min_signal: 0.06,
            min_range_m: 0.05,
            max_range_m: 5.0,
            dropout_prob: 0.002,
        }
    }
}

impl RangeNoise {
    /// No noise and no dropouts other than the working range (for tests of geometry).
    pub fn exact() -> RangeNoise {
        RangeNoise {
            sigma0_m: 0.0,
            sigma_k: 0.0,
            exponent: 0.0,
            max_incidence_deg: 90.0,
            min_signal: 0.0,
            min_range_m: 0.0,
            max_range_m: f64::INFINITY,
            dropout_prob: 0.0,
        }
    }

    /// Checks that the parameters are usable.
    pub fn validate(&self) -> Result<(), &'static str> {
        let ok = self.sigma0_m >= 0.0
            && self.sigma_k >= 0.0
            && self.exponent.is_finite()
            && (0.0..=90.0).contains(&self.max_incidence_deg)
            && self.min_signal >= 0.0
            && self.min_range_m >= 0.0
            && self.max_range_m > self.min_range_m
            && (0.0..=1.0).contains(&self.dropout_prob);
        if ok {
            Ok(())
        } else {
            Err("noise parameters out of range (negative sigma, incidence beyond 90 degrees, empty working range or a probability outside [0, 1])")
        }
    }

    /// The standard deviation at distance `d`, metres.
    pub fn sigma(&self, d: f64) -> f64 {
        self.sigma0_m + self.sigma_k * d.abs().powf(self.exponent)
    }

    /// The measured distance along the ray for a true hit `hit` at distance `d_true` (which
    /// may differ from `hit.t` for z-depth models), or NaN for a dropout.
    pub fn measure<R: Rng + ?Sized>(&self, hit: &Hit, d_true: f64, rng: &mut R) -> f32 {
        let range = hit.t as f64;
        if range < self.min_range_m || range > self.max_range_m {
            return f32::NAN;
        }
        let cos = hit.cos_incidence as f64;
        if cos < self.max_incidence_deg.to_radians().cos() {
            return f32::NAN;
        }
        let signal = hit.material.albedo as f64 * cos;
        if signal < self.min_signal {
            return f32::NAN;
        }
        if self.dropout_prob > 0.0 && rng.random::<f64>() < self.dropout_prob {
            return f32::NAN;
        }
        let weak = if self.min_signal > 0.0 {
            (3.0 * self.min_signal / signal).sqrt().clamp(1.0, 3f64.sqrt())
        } else {
            1.0
        };
        let sigma = self.sigma(range) * weak;
        let n: f64 = StandardNormal.sample(rng);
        (d_true + sigma * n) as f32
    }
}

/// A pose perturbed by Gaussian translation noise (`sigma_t` metres per axis) and small-angle
/// rotation noise (`sigma_r` radians per axis), as a tracker or robot measures it.
pub fn noisy_pose<R: Rng + ?Sized>(p: &Pose, sigma_t: f64, sigma_r: f64, rng: &mut R) -> Pose {
    let mut g = || -> f64 { rng.sample(StandardNormal) };
    let dt = Vector3::new(g(), g(), g()) * sigma_t;
    let dr = Vector3::new(g(), g(), g()) * sigma_r;
    Pose::new(
        p.translation() + dt,
        UnitQuaternion::from_scaled_axis(dr) * p.rotation(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use syncscan_scene::{Material, Vec3};

    fn hit(t: f32, cos: f32, albedo: f32) -> Hit {
        Hit {
            t,
            point: Vec3::zeros(),
            normal: Vec3::z(),
            cos_incidence: cos,
            object: 0,
            material: Material::grey(albedo),
        }
    }

    #[test]
    fn noise_grows_with_distance() {
        let n = RangeNoise::default();
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let spread = |d: f32, rng: &mut rand::rngs::StdRng| {
            let xs: Vec<f64> = (0..4000)
                .map(|_| n.measure(&hit(d, 1.0, 0.8), d as f64, rng) as f64)
                .filter(|x| x.is_finite())
                .collect();
            let m = xs.iter().sum::<f64>() / xs.len() as f64;
            (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt()
        };
        let near = spread(0.3, &mut rng);
        let far = spread(1.5, &mut rng);
        assert!((near - n.sigma(0.3)).abs() < 0.1 * n.sigma(0.3), "{near}");
        assert!(far > 5.0 * near, "{near} {far}");
    }

    #[test]
    fn grazing_and_dark_surfaces_drop_out() {
        let n = RangeNoise {
            dropout_prob: 0.0,
            ..RangeNoise::default()
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        assert!(n.measure(&hit(0.5, 1.0, 0.7), 0.5, &mut rng).is_finite());
        assert!(n.measure(&hit(0.5, 0.1, 0.9), 0.5, &mut rng).is_nan(), "grazing");
        assert!(n.measure(&hit(0.5, 1.0, 0.03), 0.5, &mut rng).is_nan(), "dark");
        assert!(n.measure(&hit(9.0, 1.0, 0.9), 9.0, &mut rng).is_nan(), "range");
        let exact = RangeNoise::exact();
        assert_eq!(exact.measure(&hit(0.5, 0.01, 0.0), 0.5, &mut rng), 0.5);
        assert!(RangeNoise {
            max_range_m: 0.0,
            ..RangeNoise::default()
        }
        .validate()
        .is_err());
    }
}
