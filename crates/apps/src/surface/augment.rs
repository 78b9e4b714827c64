//! The augmented live image (the seed's live view, section VIII-A): the current model drawn
//! into the live colour camera's image, with the camera's model and its pose at that image's
//! stamp, so the operator sees where the model already covers the object and where it does not.
//!
//! [`Augmenter::render`] rasterizes every triangle of a [`ChunkModel`] (the model a viewer
//! rebuilds from the mesh deltas) with a depth buffer, shades it by the angle between its
//! normal and the line of sight (Lambert, seen from the camera), and blends a fixed tint over
//! the camera image where the model is in front: the image stays visible under the model, and
//! the model stands out even where its vertex colours (taken from this camera) match the
//! image. Pixels the model does not cover are the camera's own. The projection is the pinhole
//! [`CameraModel::project`] (pixel centres at integer coordinates, as the colouring of the
//! model uses). Triangles with a vertex closer than [`NEAR_M`] to the camera, or behind it,
//! are skipped (no clipping).

use syncscan_core::geometry::Affine32;
use syncscan_core::{CameraModel, ImageView, PixelFormat, Pose};

use super::error::SurfaceError;
use super::mesh::ChunkModel;

/// Triangles with a vertex nearer than this to the camera (metres) are not drawn.
pub const NEAR_M: f32 = 0.05;
/// The tint blended over the camera image where the model is (RGB).
pub const TINT: [f32; 3] = [40.0, 210.0, 255.0];
/// The tint's weight in the blend (0: the camera image only, 1: the shaded model only).
pub const ALPHA: f32 = 0.6;

/// What one [`Augmenter::render`] drew.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct AugmentStats {
    /// Triangles of the model.
    pub triangles: usize,
    /// Triangles rasterized (in front of the camera and inside the image).
    pub drawn: usize,
    /// Pixels covered by the model.
    pub pixels: usize,
    /// Chunks skipped whole because their bounding box lies out of the camera's view.
    pub culled_chunks: usize,
}

/// Draws a model into camera images; see the [module docs](self). Keeps its buffers between
/// images.
#[derive(Clone, Debug)]
pub struct Augmenter {
    camera: CameraModel,
    depth: Vec<f32>,
    shade: Vec<f32>,
    cam_points: Vec<[f32; 3]>,
}

impl Augmenter {
    /// An augmenter for images of `camera`.
    pub fn new(camera: CameraModel) -> Result<Augmenter, SurfaceError> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if camera.width == 0 || camera.height == 0 || !ok(camera.fx) || !ok(camera.fy) {
            return Err(SurfaceError::Image(format!(
                "camera model {}x{} with focal lengths {} / {}: need a positive size and focal lengths",
                camera.width, camera.height, camera.fx, camera.fy
            )));
        }
        if !(camera.cx.is_finite() && camera.cy.is_finite()) {
            return Err(SurfaceError::Image("camera principal point is not finite".into()));
        }
        let n = camera.width as usize * camera.height as usize;
        Ok(Augmenter {
            camera,
            depth: vec![f32::INFINITY; n],
            shade: vec![0.0; n],
            cam_points: Vec::new(),
        })
    }

    /// The camera model.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// Draws `model` into `image` seen from `world_t_camera` (the camera's pose at the image's
    /// stamp) and writes the result to `out` as tightly packed RGB8 (`width * height * 3`
    /// bytes). Fails when the image does not match the camera model or the pose is not finite.
    pub fn render(
        &mut self,
        image: &ImageView<'_>,
        world_t_camera: &Pose,
        model: &ChunkModel,
        out: &mut Vec<u8>,
    ) -> Result<AugmentStats, SurfaceError> {
        let (w, h) = (self.camera.width as usize, self.camera.height as usize);
        if image.width as usize != w || image.height as usize != h {
            return Err(SurfaceError::Image(format!(
                "image is {}x{}, camera model says {w}x{h}",
                image.width, image.height
            )));
        }
        let t = world_t_camera.translation();
        let q = world_t_camera.rotation();
        if ![t.x, t.y, t.z, q.i, q.j, q.k, q.w].iter().all(|v| v.is_finite()) {
            return Err(SurfaceError::Image("camera pose is not finite".into()));
        }
        self.depth.fill(f32::INFINITY);
        let inv = Affine32::new(world_t_camera).inverse();
        let (fx, fy, cx, cy) = (
            self.camera.fx as f32,
            self.camera.fy as f32,
            self.camera.cx as f32,
            self.camera.cy as f32,
        );
        let mut stats = AugmentStats::default();
        for (key, chunk) in model.chunks() {
            stats.triangles += chunk.triangles.len();
            if let Some(b) = model.chunk_bounds(key) {
                if !self.box_in_view(&inv, b) {
                    stats.culled_chunks += 1;
                    continue;
                }
            }
            self.cam_points.clear();
            self.cam_points.extend(chunk.positions.iter().map(|p| inv.apply(*p)));
            for tri in &chunk.triangles {
                // A delta is validated on decode; indices out of range are skipped all the same.
                let (Some(a), Some(b), Some(c)) = (
                    self.cam_points.get(tri[0] as usize),
                    self.cam_points.get(tri[1] as usize),
                    self.cam_points.get(tri[2] as usize),
                ) else {
                    continue;
                };
                let v = [*a, *b, *c];
                if v.iter().any(|p| p[2].is_nan() || p[2] < NEAR_M) {
                    continue;
                }
                let s: [[f32; 2]; 3] = [0, 1, 2].map(|k| [fx * v[k][0] / v[k][2] + cx, fy * v[k][1] / v[k][2] + cy]);
                // Bounding box in pixel centres, clamped to the image.
                let lo_x = s.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min).ceil().max(0.0);
                let hi_x = s.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max).floor();
                let lo_y = s.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min).ceil().max(0.0);
                let hi_y = s.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max).floor();
                let hi_x = hi_x.min(w as f32 - 1.0);
                let hi_y = hi_y.min(h as f32 - 1.0);
                if !(lo_x <= hi_x && lo_y <= hi_y) {
                    continue;
                }
                let area = edge(s[0], s[1], s[2]);
                if area.is_nan() || area.abs() <= 1e-12 {
                    continue;
                }
                // Shade: |cos| between the face normal and the ray to the face's centre.
                let e1 = sub(v[1], v[0]);
                let e2 = sub(v[2], v[0]);
                let n = cross(e1, e2);
                let c = [
                    (v[0][0] + v[1][0] + v[2][0]) / 3.0,
                    (v[0][1] + v[1][1] + v[2][1]) / 3.0,
                    (v[0][2] + v[1][2] + v[2][2]) / 3.0,
                ];
                let nn = dot(n, n).sqrt() * dot(c, c).sqrt();
                let lambert = if nn > 0.0 { (dot(n, c) / nn).abs() } else { 0.0 };
                let shade = 0.25 + 0.75 * lambert;
                let inv_z = [1.0 / v[0][2], 1.0 / v[1][2], 1.0 / v[2][2]];
                stats.drawn += 1;
                let (x0, x1, y0, y1) = (lo_x as usize, hi_x as usize, lo_y as usize, hi_y as usize);
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        let p = [x as f32, y as f32];
                        let b0 = edge(s[1], s[2], p) / area;
                        let b1 = edge(s[2], s[0], p) / area;
                        let b2 = 1.0 - b0 - b1;
                        if b0 < 0.0 || b1 < 0.0 || b2 < 0.0 {
                            continue;
                        }
                        // 1/z is linear in screen space.
                        let z = 1.0 / (b0 * inv_z[0] + b1 * inv_z[1] + b2 * inv_z[2]);
                        let k = y * w + x;
                        if z < self.depth[k] {
                            self.depth[k] = z;
                            self.shade[k] = shade;
                        }
                    }
                }
            }
        }
        out.clear();
        out.reserve(w * h * 3);
        for y in 0..h {
            let row = image
                .row(y as u32)
                .ok_or_else(|| SurfaceError::Image(format!("image row {y} is missing")))?;
            for x in 0..w {
                let px = pixel(row, image.format, x)
                    .ok_or_else(|| SurfaceError::Image(format!("image row {y} is too short")))?;
                let k = y * w + x;
                if self.depth[k].is_finite() {
                    stats.pixels += 1;
                    let s = self.shade[k];
                    for (c, tint) in px.iter().zip(TINT) {
                        out.push(((1.0 - ALPHA) * *c as f32 + ALPHA * tint * s).round().clamp(0.0, 255.0) as u8);
                    }
                } else {
                    out.extend_from_slice(&px);
                }
            }
        }
        Ok(stats)
    }
}

impl Augmenter {
    /// Whether any part of the box `(lo, hi)` (world) may be in the camera's view: false only
    /// when all eight corners are behind the near plane, or all project beyond the same side
    /// of the image (a conservative test: a box that straddles the near plane counts as in
    /// view). An empty or non-finite box is out of view.
    fn box_in_view(&self, camera_t_world: &Affine32, (lo, hi): ([f32; 3], [f32; 3])) -> bool {
        if !(0..3).all(|k| lo[k].is_finite() && hi[k].is_finite() && lo[k] <= hi[k]) {
            return false;
        }
        let (w, h) = (self.camera.width as f32, self.camera.height as f32);
        let (fx, fy, cx, cy) = (
            self.camera.fx as f32,
            self.camera.fy as f32,
            self.camera.cx as f32,
            self.camera.cy as f32,
        );
        // Bits: behind, left, right, above, below; a side is out if every corner has its bit.
        let mut all = 0b11111u8;
        for c in 0..8 {
            let p = [0, 1, 2].map(|k| if c >> k & 1 == 0 { lo[k] } else { hi[k] });
            let q = camera_t_world.apply(p);
            let mut bits = 0u8;
            if q[2] < NEAR_M {
                bits |= 1;
            } else {
                let (x, y) = (fx * q[0] / q[2] + cx, fy * q[1] / q[2] + cy);
                bits |= u8::from(x < -0.5) << 1 | u8::from(x > w - 0.5) << 2;
                bits |= u8::from(y < -0.5) << 3 | u8::from(y > h - 0.5) << 4;
            }
            all &= bits;
            if all == 0 {
                return true;
            }
        }
        // Corners behind the camera have no side bits: only the behind bit can be common then.
        all == 0
    }
}

/// The RGB value of pixel `x` of a row.
fn pixel(row: &[u8], format: PixelFormat, x: usize) -> Option<[u8; 3]> {
    let bpp = format.bytes_per_pixel();
    let px = row.get(x * bpp..(x + 1) * bpp)?;
    Some(match format {
        PixelFormat::Mono8 => [px[0]; 3],
        PixelFormat::Mono16 => [(u16::from_le_bytes([px[0], px[1]]) >> 8) as u8; 3],
        PixelFormat::Rgb8 => [px[0], px[1], px[2]],
        PixelFormat::Bgr8 => [px[2], px[1], px[0]],
    })
}

/// Twice the signed area of the triangle `a b p` (the edge function).
fn edge(a: [f32; 2], b: [f32; 2], p: [f32; 2]) -> f32 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::mesh::ChunkMesh;
    use syncscan_core::ImageFrame;

    fn camera() -> CameraModel {
        CameraModel {
            width: 64,
            height: 48,
            fx: 50.0,
            fy: 50.0,
            cx: 31.5,
            cy: 23.5,
        }
    }

    /// A square of side `2 * half` metres in the plane `z = z` of the world, centred on
    /// `(x, y)`, as one chunk.
    fn square(x: f32, y: f32, z: f32, half: f32) -> ChunkModel {
        let mesh = ChunkMesh {
            weld_keys: vec![1, 2, 3, 4],
            positions: vec![
                [x - half, y - half, z],
                [x + half, y - half, z],
                [x + half, y + half, z],
                [x - half, y + half, z],
            ],
            colors: vec![[9, 9, 9]; 4],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
        };
        let mut m = ChunkModel::new();
        m.apply(&mesh.view([0, 0, 0], false));
        m
    }

    fn grey() -> ImageFrame {
        let mut img = ImageFrame::new(64, 48, PixelFormat::Rgb8);
        img.data.fill(100);
        img
    }

    #[test]
    fn chunks_out_of_view_are_skipped_whole_and_the_image_is_the_same() {
        // One chunk in view, one behind the camera, one far to the right, one straddling the
        // image's left edge (partly visible: must be drawn).
        let mut model = ChunkModel::new();
        let parts = [
            ([0, 0, 0], square(0.0, 0.0, 1.0, 0.1)),
            ([1, 0, 0], square(0.0, 0.0, -1.0, 0.1)),
            ([2, 0, 0], square(5.0, 0.0, 1.0, 0.1)),
            ([3, 0, 0], square(-0.65, 0.0, 1.0, 0.1)),
        ];
        for (key, m) in &parts {
            let (_, mesh) = m.chunks().next().unwrap();
            model.apply(&mesh.view(*key, false));
        }
        assert_eq!(
            model.chunk_bounds(&[2, 0, 0]),
            Some(([4.9, -0.1, 1.0], [5.1, 0.1, 1.0]))
        );
        let mut a = Augmenter::new(camera()).unwrap();
        let img = grey();
        let mut out = Vec::new();
        let st = a
            .render(&img.view().unwrap(), &Pose::identity(), &model, &mut out)
            .unwrap();
        assert_eq!((st.triangles, st.culled_chunks), (8, 2), "{st:?}");
        // The left square spans u = 50 x + 31.5 for x in [-0.75, -0.55]: columns 0..=4 are in.
        assert_eq!(st.pixels, 100 + 5 * 10, "{st:?}");
        // The same pixels as drawing the two visible chunks alone.
        let mut visible = ChunkModel::new();
        for (key, m) in [&parts[0], &parts[3]] {
            let (_, mesh) = m.chunks().next().unwrap();
            visible.apply(&mesh.view(*key, false));
        }
        let mut alone = Vec::new();
        a.render(&img.view().unwrap(), &Pose::identity(), &visible, &mut alone)
            .unwrap();
        assert_eq!(out, alone);
        // A removal forgets the bounds.
        let removal = ChunkMesh::default();
        model.apply(&removal.view([2, 0, 0], false));
        assert_eq!(model.chunk_bounds(&[2, 0, 0]), None);
    }

    #[test]
    fn the_model_covers_where_it_projects_and_nothing_else() {
        let mut a = Augmenter::new(camera()).unwrap();
        let img = grey();
        // A 0.2 m square 1 m in front of the camera (identity pose: z forward), centred on
        // the optical axis: it covers 10 pixels either side of the principal point.
        let model = square(0.0, 0.0, 1.0, 0.1);
        let mut out = Vec::new();
        let st = a
            .render(&img.view().unwrap(), &Pose::identity(), &model, &mut out)
            .unwrap();
        assert_eq!(out.len(), 64 * 48 * 3);
        assert_eq!((st.triangles, st.drawn), (2, 2));
        // Pixel centres 26.5 - 5 .. : u = 50 x + 31.5 for x in [-0.1, 0.1] gives [26.5, 36.5],
        // so columns 27..=36 (and the rows 19..=28) are inside: 10 x 10 pixels.
        assert_eq!(st.pixels, 100, "{st:?}");
        let at = |x: usize, y: usize| &out[(y * 64 + x) * 3..(y * 64 + x) * 3 + 3];
        // Facing the camera: full shade, blended over the grey.
        let want = [0, 1, 2].map(|c| ((1.0 - ALPHA) * 100.0 + ALPHA * TINT[c]).round() as u8);
        assert_eq!(at(31, 23), want);
        assert_eq!(at(27, 19), want);
        // Outside: the camera's own pixels.
        assert_eq!(at(26, 23), [100, 100, 100]);
        assert_eq!(at(37, 23), [100, 100, 100]);
        assert_eq!(at(0, 0), [100, 100, 100]);
    }

    #[test]
    fn the_pose_moves_the_model_and_depth_keeps_the_nearest() {
        let mut a = Augmenter::new(camera()).unwrap();
        let img = grey();
        let mut out = Vec::new();
        // The camera 0.5 m to the right: the square moves left in the image by 25 pixels.
        let right = Pose::new(
            nalgebra::Vector3::new(0.5, 0.0, 0.0),
            nalgebra::UnitQuaternion::identity(),
        );
        let model = square(0.0, 0.0, 1.0, 0.1);
        a.render(&img.view().unwrap(), &right, &model, &mut out).unwrap();
        let at = |out: &[u8], x: usize, y: usize| out[(y * 64 + x) * 3];
        assert_ne!(at(&out, 6, 23), 100, "the square is at columns 2..=11 now");
        assert_eq!(at(&out, 31, 23), 100);
        // Behind the camera: nothing is drawn.
        let behind = square(0.0, 0.0, -1.0, 0.1);
        let st = a
            .render(&img.view().unwrap(), &Pose::identity(), &behind, &mut out)
            .unwrap();
        assert_eq!((st.drawn, st.pixels), (0, 0));
        assert!(out.iter().all(|&b| b == 100));
        // Two chunks overlapping: the nearer, tilted one wins where both are (its shade is
        // darker than a square facing the camera).
        let mut m = square(0.0, 0.0, 1.0, 0.1);
        let tilted = ChunkMesh {
            weld_keys: vec![5, 6, 7],
            positions: vec![[-0.05, -0.05, 0.5], [0.05, -0.05, 0.6], [-0.05, 0.05, 0.5]],
            colors: vec![[0; 3]; 3],
            triangles: vec![[0, 1, 2]],
        };
        m.apply(&tilted.view([1, 0, 0], false));
        a.render(&img.view().unwrap(), &Pose::identity(), &m, &mut out).unwrap();
        let facing = ((1.0 - ALPHA) * 100.0 + ALPHA * TINT[1]).round() as u8;
        let g = out[(23 * 64 + 27) * 3 + 1];
        assert!(g < facing && g > 100, "{g} vs {facing}");
    }

    #[test]
    fn mismatched_images_and_bad_poses_are_errors() {
        let mut a = Augmenter::new(camera()).unwrap();
        let small = ImageFrame::new(32, 24, PixelFormat::Rgb8);
        let mut out = Vec::new();
        let e = a
            .render(&small.view().unwrap(), &Pose::identity(), &ChunkModel::new(), &mut out)
            .unwrap_err();
        assert!(
            e.to_string().contains("32x24") && e.to_string().contains("64x48"),
            "{e}"
        );
        let nan = Pose::new(
            nalgebra::Vector3::new(f64::NAN, 0.0, 0.0),
            nalgebra::UnitQuaternion::identity(),
        );
        let img = grey();
        assert!(a
            .render(&img.view().unwrap(), &nan, &ChunkModel::new(), &mut out)
            .is_err());
        assert!(Augmenter::new(CameraModel { fx: 0.0, ..camera() }).is_err());
        // Mono images come out as grey RGB.
        let mut mono = ImageFrame::new(64, 48, PixelFormat::Mono8);
        mono.data.fill(7);
        a.render(&mono.view().unwrap(), &Pose::identity(), &ChunkModel::new(), &mut out)
            .unwrap();
        assert!(out.len() == 64 * 48 * 3 && out.iter().all(|&b| b == 7));
    }
}
