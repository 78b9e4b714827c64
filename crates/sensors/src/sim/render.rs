//! Rendering of range images and camera images from a [`Scene`]: each cell's ray (from the
//! sensor's [`RangeModel`]) is cast into the scene at the sensor's pose, and the true distance
//! goes through the sensor's [`RangeNoise`].
//!
//! These functions are the physics of the simulated devices; timing and stamping are the
//! drivers' business. They write into caller-provided buffers (a Multi-Buffer slot), allocate
//! nothing per call, and use the caller's generator.

use nalgebra::{Isometry3, Point3};
use rand::Rng;
use syncscan_core::{CameraModel, Pose, RangeModel};
use syncscan_scene::{Ray, Scene, Vec3};

use super::noise::RangeNoise;

/// The farthest any simulated ray looks, metres.
pub const MAX_RAY_M: f32 = 20.0;

fn to_world(iso: &Isometry3<f32>, o: [f64; 3], d: [f64; 3]) -> Ray {
    let o = iso.transform_point(&Point3::new(o[0] as f32, o[1] as f32, o[2] as f32));
    let d = iso.transform_vector(&Vec3::new(d[0] as f32, d[1] as f32, d[2] as f32));
    Ray::new(o.coords, d)
}

/// Renders an `nu x nv` pinhole range image (distance along the ray, or z-depth) seen from
/// `world_t_sensor` into `out` (row-major, `nu * nv` cells).
#[allow(clippy::too_many_arguments)]
pub fn render_pinhole<R: Rng + ?Sized>(
    scene: &Scene,
    world_t_sensor: &Pose,
    model: &RangeModel,
    nu: u32,
    nv: u32,
    noise: &RangeNoise,
    rng: &mut R,
    out: &mut [f32],
) {
    let iso = world_t_sensor.0.cast::<f32>();
    let z_depth = model.is_z_depth();
    for i in 0..nu {
        for j in 0..nv {
            let k = (i * nv + j) as usize;
            let Some((o, d)) = model.ray(i, j, nv) else {
                out[k] = f32::NAN;
                continue;
            };
            let ray = to_world(&iso, o, d);
            out[k] = match scene.cast(&ray, MAX_RAY_M) {
                Some(hit) => {
                    let m = noise.measure(&hit, hit.t as f64, rng);
                    if z_depth {
                        m * d[2] as f32
                    } else {
                        m
                    }
                }
                None => f32::NAN,
            };
        }
    }
}

/// Renders a stripe profile (`1 x nv`, [`RangeModel::LightPlane`]): column `j`'s ray is the line
/// where the laser plane meets the camera's column plane. The first surface along it is the
/// laser line's image in that column, valid only if the camera centre sees it and the laser
/// emitter at `laser_origin` (sensor frame, in the laser plane) lights it.
#[allow(clippy::too_many_arguments)]
pub fn render_light_plane<R: Rng + ?Sized>(
    scene: &Scene,
    world_t_sensor: &Pose,
    model: &RangeModel,
    nv: u32,
    laser_origin: [f64; 3],
    noise: &RangeNoise,
    rng: &mut R,
    out: &mut [f32],
) {
    let iso = world_t_sensor.0.cast::<f32>();
    let cam = iso.translation.vector;
    let laser = iso
        .transform_point(&Point3::new(
            laser_origin[0] as f32,
            laser_origin[1] as f32,
            laser_origin[2] as f32,
        ))
        .coords;
    for j in 0..nv {
        let Some((o, d)) = model.ray(0, j, nv) else {
            out[j as usize] = f32::NAN;
            continue;
        };
        let ray = to_world(&iso, o, d);
        out[j as usize] = match scene.cast(&ray, MAX_RAY_M) {
            Some(hit) => {
                let visible = |from: Vec3| {
                    let v = hit.point - from;
                    let len = v.norm();
                    // Stop short of the surface itself.
                    !scene.occluded(&Ray::new(from, v), len - 1e-3)
                };
                // The incidence that matters for the camera is the viewing one.
                let view = (hit.point - cam).normalize();
                let cos_view = (-view.dot(&hit.normal)).abs();
                let mut seen = hit;
                seen.cos_incidence = seen.cos_incidence.min(cos_view);
                if visible(cam) && visible(laser) {
                    noise.measure(&seen, hit.t as f64, rng)
                } else {
                    f32::NAN
                }
            }
            None => f32::NAN,
        };
    }
}

/// The light-plane model of a stripe profiler whose laser emitter sits `baseline_m` from the
/// camera along the camera's `+y` axis and fans its plane through the camera's x direction and
/// the optical-axis point at `working_distance_m`. Returns the model and the emitter position.
pub fn stripe_geometry(fx: f64, cx: f64, baseline_m: f64, working_distance_m: f64) -> (RangeModel, [f64; 3]) {
    let laser = [0.0, baseline_m, 0.0];
    // n = x × (P - L) with P = (0, 0, z0): (0, -z0, -b); offset = n · L.
    let normal = [0.0, -working_distance_m, -baseline_m];
    let offset = normal[1] * laser[1];
    (RangeModel::LightPlane { fx, cx, normal, offset }, laser)
}

/// Renders a polar scan (`nu x nv`, [`RangeModel::Polar`]): one rotating beam.
#[allow(clippy::too_many_arguments)]
pub fn render_polar<R: Rng + ?Sized>(
    scene: &Scene,
    world_t_sensor: &Pose,
    model: &RangeModel,
    nu: u32,
    nv: u32,
    noise: &RangeNoise,
    rng: &mut R,
    out: &mut [f32],
) {
    render_pinhole(scene, world_t_sensor, model, nu, nv, noise, rng, out)
}

/// Renders an RGB8 image (tight stride) from a camera at `world_t_sensor`: Lambertian shading of
/// each surface's colour under a light at the camera plus ambient light, sensor noise of
/// `noise_dn` digital numbers, and a dark background.
pub fn render_rgb<R: Rng + ?Sized>(
    scene: &Scene,
    world_t_sensor: &Pose,
    cam: &CameraModel,
    noise_dn: f32,
    rng: &mut R,
    out: &mut [u8],
) {
    let iso = world_t_sensor.0.cast::<f32>();
    let (w, h) = (cam.width as usize, cam.height as usize);
    for i in 0..h {
        for j in 0..w {
            let d = [
                (j as f64 + 0.5 - cam.cx) / cam.fx,
                (i as f64 + 0.5 - cam.cy) / cam.fy,
                1.0,
            ];
            let ray = to_world(&iso, [0.0; 3], d);
            let px = &mut out[(i * w + j) * 3..(i * w + j) * 3 + 3];
            match scene.cast(&ray, MAX_RAY_M) {
                Some(hit) => {
                    let shade = 0.25 + 0.75 * hit.cos_incidence;
                    for (c, v) in px.iter_mut().zip(hit.material.color) {
                        let n: f32 = if noise_dn > 0.0 {
                            rng.random_range(-noise_dn..noise_dn)
                        } else {
                            0.0
                        };
                        *c = (v as f32 * shade + n).clamp(0.0, 255.0) as u8;
                    }
                }
                None => px.copy_from_slice(&[12, 12, 16]),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use rand::SeedableRng;
    use syncscan_core::range::map_to_world;
    use syncscan_core::RangeImage;
    use syncscan_scene::Scene;

    fn looking_down(height: f64) -> Pose {
        // Sensor z (view) pointing down the world z axis, x along world x.
        Pose::new(
            Vector3::new(0.2, 0.1, height),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        )
    }

    /// The points of an exact rendering lie on the scene's surfaces: the rendering and the
    /// core crate's mapping agree on every model.
    fn check_on_surface(
        scene: &Scene,
        model: &RangeModel,
        nu: u32,
        nv: u32,
        pose: &Pose,
        img: &[f32],
        min_valid: usize,
    ) {
        let image = RangeImage::from_vec(nu, nv, img.to_vec()).unwrap();
        let mut pts = vec![[0f32; 3]; (nu * nv) as usize];
        let n = map_to_world(model, image.view(), pose, &mut pts).unwrap();
        assert!(n >= min_valid, "only {n} valid cells");
        for p in &pts[..n] {
            let d = scene.distance(&Vec3::new(p[0], p[1], p[2])).unwrap().distance;
            assert!(d < 2e-4, "point {p:?} is {d} m off the surface");
        }
    }

    #[test]
    fn exact_renders_map_back_onto_the_surfaces() {
        let scene = Scene::builtin("tabletop").unwrap();
        let pose = looking_down(1.4);
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let exact = RangeNoise::exact();
        for z_depth in [true, false] {
            let model = RangeModel::Pinhole {
                fx: 60.0,
                fy: 60.0,
                cx: 39.5,
                cy: 29.5,
                z_depth,
            };
            let mut img = vec![0f32; 80 * 60];
            render_pinhole(&scene, &pose, &model, 60, 80, &exact, &mut rng, &mut img);
            check_on_surface(&scene, &model, 60, 80, &pose, &img, 4000);
        }
        let polar = RangeModel::Polar {
            angle0: -1.2,
            step: 0.01,
        };
        // A scanner lying on its side: its x-y plane sweeps the table and the bottles.
        let side = Pose::new(
            Vector3::new(0.0, -0.6, 0.85),
            UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        );
        let mut img = vec![0f32; 240];
        render_polar(&scene, &side, &polar, 1, 240, &exact, &mut rng, &mut img);
        // Most beams pass between the bottles into the void; those that hit are on them.
        check_on_surface(&scene, &polar, 1, 240, &side, &img, 20);
        let (lp, laser) = stripe_geometry(300.0, 159.5, 0.1, 0.66);
        let mut img = vec![0f32; 320];
        render_light_plane(&scene, &pose, &lp, 320, laser, &exact, &mut rng, &mut img);
        check_on_surface(&scene, &lp, 1, 320, &pose, &img, 200);
    }

    #[test]
    fn dark_objects_drop_out_and_rgb_shows_colours() {
        let scene = Scene::builtin("object").unwrap();
        let dark = scene.object("dark_box").unwrap().pose.translation();
        // Straight above the dark box, a narrow view onto it.
        let pose = Pose::new(
            Vector3::new(dark.x, dark.y, dark.z + 0.4),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        );
        let model = RangeModel::Pinhole {
            fx: 400.0,
            fy: 400.0,
            cx: 9.5,
            cy: 9.5,
            z_depth: false,
        };
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        let mut img = vec![0f32; 400];
        render_pinhole(
            &scene,
            &pose,
            &model,
            20,
            20,
            &RangeNoise::default(),
            &mut rng,
            &mut img,
        );
        assert!(img.iter().all(|d| d.is_nan()), "the dark box must drop out");
        let cam = CameraModel {
            width: 20,
            height: 20,
            fx: 400.0,
            fy: 400.0,
            cx: 10.0,
            cy: 10.0,
        };
        let mut rgb = vec![0u8; 1200];
        render_rgb(&scene, &pose, &cam, 0.0, &mut rng, &mut rgb);
        // The dark box's colour, shaded: every channel below 30.
        assert!(rgb.iter().all(|c| *c < 30), "{:?}", &rgb[..6]);
    }
}
