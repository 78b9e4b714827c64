//! A simulated range camera over a [`syncscan_scene::Scene`], for the exploration and
//! recognition simulations, tests and benches.
//!
//! [`RangeCamera`] renders a range image by casting one ray per cell (`syncscan_scene`'s exact
//! primitive intersection and BVH), then applies the sensor model: no return outside the
//! working range or where the returned signal (albedo times the cosine of incidence) is below
//! the threshold, and Gaussian range noise with a standard deviation that grows with the square
//! of the distance (as for triangulating sensors such as a stereo scanner; constant when
//! `noise_quadratic` is 0). Distances are along the ray ([`RangeModel::Pinhole`] with
//! `z_depth: false`), so the image goes through the unified mapping like any real sensor's.
//!
//! These are stand-ins kept deliberately small; the protocol bridge's simulated devices
//! (`syncscan-sensors`) are the full models with timing and latency.

use nalgebra::Vector3;
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use syncscan_core::{Pose, RangeImage, RangeModel};
use syncscan_scene::{Ray, Scene, Vec3};

use crate::explore::ExploreError;

/// A pinhole range camera with a working range, a signal threshold and range noise.
#[derive(Clone, Debug, PartialEq)]
pub struct RangeCamera {
    /// Rows.
    pub nu: u32,
    /// Columns.
    pub nv: u32,
    /// Focal length along x (columns), pixels.
    pub fx: f64,
    /// Focal length along y (rows), pixels.
    pub fy: f64,
    /// Principal point column.
    pub cx: f64,
    /// Principal point row.
    pub cy: f64,
    /// Nearest measurable distance (metres).
    pub min_range: f64,
    /// Farthest measurable distance (metres).
    pub max_range: f64,
    /// Range noise standard deviation at 1 m (metres), scaled by `d²` (triangulation) when
    /// `noise_quadratic`, else constant.
    pub noise_at_1m: f64,
    /// Whether the noise grows with the square of the distance.
    pub noise_quadratic: bool,
    /// Cells whose returned signal `albedo * cos(incidence)` is below this give no return.
    pub min_signal: f32,
}

impl RangeCamera {
    /// A time-of-flight camera for exploration: 160 x 120 cells, 60 x 47 degrees, 0.2 to
    /// 4.0 m, 5 mm constant noise.
    pub fn tof() -> RangeCamera {
        RangeCamera {
            nu: 120,
            nv: 160,
            fx: 138.6,
            fy: 138.6,
            cx: 79.5,
            cy: 59.5,
            min_range: 0.2,
            max_range: 4.0,
            noise_at_1m: 0.005,
            noise_quadratic: false,
            min_signal: 0.02,
        }
    }

    /// A stereo scanner (the 3D-Modeller's SCS) for the table-top task: 640 x 480 cells,
    /// 56 x 43 degrees, 0.3 to 2.0 m, 1 mm noise at 1 m growing with the square of the
    /// distance, and a signal threshold that lets very dark surfaces drop out.
    pub fn stereo_scanner() -> RangeCamera {
        RangeCamera {
            nu: 480,
            nv: 640,
            fx: 600.0,
            fy: 600.0,
            cx: 319.5,
            cy: 239.5,
            min_range: 0.3,
            max_range: 2.0,
            noise_at_1m: 0.001,
            noise_quadratic: true,
            min_signal: 0.05,
        }
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<(), ExploreError> {
        self.model().validate(self.nu, self.nv)?;
        if self.nu == 0 || self.nv == 0 {
            return Err(ExploreError::InvalidOption("camera needs at least one cell"));
        }
        if !(self.min_range >= 0.0 && self.max_range > self.min_range && self.max_range.is_finite()) {
            return Err(ExploreError::InvalidOption("need 0 <= min_range < max_range < inf"));
        }
        if !(self.noise_at_1m >= 0.0 && self.noise_at_1m.is_finite()) {
            return Err(ExploreError::InvalidOption("noise must be finite and not negative"));
        }
        Ok(())
    }

    /// The range model of the images this camera renders.
    pub fn model(&self) -> RangeModel {
        RangeModel::Pinhole {
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            z_depth: false,
        }
    }

    /// Renders the range image seen from `world_t_sensor` (z forward, rows down).
    pub fn render<R: Rng + ?Sized>(
        &self,
        scene: &Scene,
        world_t_sensor: &Pose,
        rng: &mut R,
    ) -> Result<RangeImage, ExploreError> {
        self.validate()?;
        let model = self.model();
        let t = world_t_sensor.translation();
        let origin = Vec3::new(t.x as f32, t.y as f32, t.z as f32);
        let mut img = RangeImage::new_invalid(self.nu, self.nv)?;
        let nv = self.nv;
        for (k, cell) in img.data_mut().iter_mut().enumerate() {
            let (i, j) = ((k / nv as usize) as u32, (k % nv as usize) as u32);
            let Some((_, d)) = model.ray(i, j, nv) else {
                continue;
            };
            let w = world_t_sensor.transform_vector(&Vector3::new(d[0], d[1], d[2]));
            let ray = Ray::new(origin, Vec3::new(w.x as f32, w.y as f32, w.z as f32));
            let Some(hit) = scene.cast(&ray, self.max_range as f32) else {
                continue;
            };
            if (hit.t as f64) < self.min_range || hit.material.albedo * hit.cos_incidence < self.min_signal {
                continue;
            }
            let dist = hit.t as f64;
            let sigma = if self.noise_quadratic {
                self.noise_at_1m * dist * dist
            } else {
                self.noise_at_1m
            };
            let n: f64 = StandardNormal.sample(rng);
            let measured = dist + sigma * n;
            if measured > 0.0 {
                *cell = measured as f32;
            }
        }
        Ok(img)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn renders_the_table_from_above() {
        let scene = Scene::builtin("tabletop").unwrap();
        let cam = RangeCamera {
            noise_at_1m: 0.0,
            ..RangeCamera::tof()
        };
        // 1 m above the table top, looking down at a bare part of the table.
        let pose = crate::explore::look_at([-0.45, -0.25, 1.74], [-0.45, -0.25, 0.0]).unwrap();
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let img = cam.render(&scene, &pose, &mut rng).unwrap();
        let centre = img.view().get(60, 80).unwrap();
        assert!((centre - 1.0).abs() < 2e-3, "{centre}");
        assert!(img.view().valid_count() > 10_000);
        let bad = RangeCamera {
            max_range: 0.1,
            ..RangeCamera::tof()
        };
        assert!(bad.render(&scene, &pose, &mut rng).is_err());
    }
}
