//! Camera images onto the surface: [`VoxelBlockGrid::integrate_color`] projects the voxels near
//! the zero crossing into an RGB (or grey) image taken from a known pose and keeps a running
//! mean of their colour; the mesher interpolates vertex colours from it.
//!
//! Occlusion is handled with a coarse z-buffer of the surface voxels themselves (splatted at
//! their footprint), so a voxel is coloured only if it is within 1.5 voxels of the nearest
//! surface along its pixel. Colours live in the voxels rather than in mesh vertices, so they
//! survive re-meshing and later images average into them.

use syncscan_core::{CameraModel, ImageView, PixelFormat, Pose};

use super::error::SurfaceError;
use super::grid::{Frame, VoxelBlockGrid, VoxelColor, BAND_NO, BAND_UNKNOWN, BAND_YES, BLOCK, BLOCK_VOXELS};

/// What one thread of the colour search found: candidates, its z-buffer, and the surface flags
/// it learnt.
struct Found {
    cand: Vec<(u32, u16, u32, u32, f32)>,
    zbuf: Vec<f32>,
    band: Vec<(u32, u8)>,
}

/// What one [`VoxelBlockGrid::integrate_color`] call did.
#[derive(Copy, Clone, Debug, Default, PartialEq, Eq)]
pub struct ColorStats {
    /// Surface voxels in front of the camera and inside the image.
    pub candidates: usize,
    /// Voxels that passed the occlusion test and were coloured.
    pub colored: usize,
}

/// Voxels with `|tsdf| * trunc` below this many voxel sizes count as surface voxels.
const SURFACE_BAND_VOXELS: f32 = 1.0;
/// Colour weights are capped so that new images keep changing the colour.
const MAX_COLOR_WEIGHT: f32 = 16.0;
/// Z-buffer cells are this many image pixels wide.
const ZBUF_CELL: usize = 4;

impl VoxelBlockGrid {
    /// Colours the surface voxels seen in `image`, taken by `camera` at `world_t_camera`.
    pub fn integrate_color(
        &mut self,
        image: ImageView<'_>,
        camera: &CameraModel,
        world_t_camera: &Pose,
    ) -> Result<ColorStats, SurfaceError> {
        if image.width != camera.width || image.height != camera.height {
            return Err(SurfaceError::Image(format!(
                "image is {}x{}, camera model says {}x{}",
                image.width, image.height, camera.width, camera.height
            )));
        }
        let (iw, ih) = (image.width as usize, image.height as usize);
        let inv = Frame::new(world_t_camera).inverse();
        let vs = self.voxel_size();
        let band = SURFACE_BAND_VOXELS * vs / self.config().trunc();
        let min_w = 1.0;
        let (fx, fy, cx, cy) = (camera.fx as f32, camera.fy as f32, camera.cx as f32, camera.cy as f32);
        let (zw, zh) = (iw.div_ceil(ZBUF_CELL), ih.div_ceil(ZBUF_CELL));
        let mut zbuf: Vec<f32> = Vec::new();
        let mut stats = ColorStats::default();

        // Surface voxels in view: (block id, voxel index, pixel, depth), found in parallel over
        // ranges of block ids, each with its own z-buffer (merged by minimum: the same as one).
        let threads = self.config().threads.clamp(1, 64);
        let n = self.blocks.len();
        let per = n.div_ceil(threads).max(1);
        let (keys, blocks, band_of) = (&self.keys, &self.blocks, &self.band);
        let find = |ids: std::ops::Range<usize>| -> Found {
            let mut f = Found {
                cand: Vec::new(),
                zbuf: vec![f32::INFINITY; zw * zh],
                band: Vec::new(),
            };
            let block_len = vs * BLOCK as f32;
            for id in ids {
                if band_of[id] == BAND_NO {
                    continue;
                }
                let key = keys[id];
                // A block wholly outside the image is skipped: its voxel centres lie in the box
                // of these 8 corners, whose projection (all in front) bounds theirs.
                let o = [
                    (key[0] * BLOCK as i32) as f32 * vs + 0.5 * vs,
                    (key[1] * BLOCK as i32) as f32 * vs + 0.5 * vs,
                    (key[2] * BLOCK as i32) as f32 * vs + 0.5 * vs,
                ];
                let span = block_len - vs;
                let (mut u0, mut u1, mut v0, mut v1) =
                    (f32::INFINITY, f32::NEG_INFINITY, f32::INFINITY, f32::NEG_INFINITY);
                let mut bounded = true;
                for c in 0..8 {
                    let q = inv.apply([
                        o[0] + (c & 1) as f32 * span,
                        o[1] + ((c >> 1) & 1) as f32 * span,
                        o[2] + ((c >> 2) & 1) as f32 * span,
                    ]);
                    if q[2] <= 1e-3 {
                        bounded = false;
                        break;
                    }
                    let (u, v) = (fx * q[0] / q[2] + cx, fy * q[1] / q[2] + cy);
                    u0 = u0.min(u);
                    u1 = u1.max(u);
                    v0 = v0.min(v);
                    v1 = v1.max(v);
                }
                if bounded && (u1 < -0.5 || u0 >= iw as f32 - 0.5 || v1 < -0.5 || v0 >= ih as f32 - 0.5) {
                    continue;
                }
                let block = &blocks[id];
                let mut has_band = false;
                for (k, v) in block.voxels.iter().enumerate() {
                    if v.weight < min_w || v.tsdf.abs() > band {
                        continue;
                    }
                    has_band = true;
                    let (x, y, z) = (k % BLOCK, (k / BLOCK) % BLOCK, k / (BLOCK * BLOCK));
                    let w = [
                        ((key[0] * BLOCK as i32 + x as i32) as f32 + 0.5) * vs,
                        ((key[1] * BLOCK as i32 + y as i32) as f32 + 0.5) * vs,
                        ((key[2] * BLOCK as i32 + z as i32) as f32 + 0.5) * vs,
                    ];
                    let c = inv.apply(w);
                    if c[2] <= 1e-3 {
                        continue;
                    }
                    let u = fx * c[0] / c[2] + cx;
                    let vv = fy * c[1] / c[2] + cy;
                    if !(u >= -0.5 && u < iw as f32 - 0.5 && vv >= -0.5 && vv < ih as f32 - 0.5) {
                        continue;
                    }
                    let (ui, vi) = ((u + 0.5) as usize, (vv + 0.5) as usize);
                    // Splat over the voxel's footprint in z-buffer cells.
                    let r = ((0.5 * fx * vs / c[2]) / ZBUF_CELL as f32).ceil() as isize;
                    let (zx, zy) = ((ui / ZBUF_CELL) as isize, (vi / ZBUF_CELL) as isize);
                    for yy in (zy - r).max(0)..=(zy + r).min(zh as isize - 1) {
                        for xx in (zx - r).max(0)..=(zx + r).min(zw as isize - 1) {
                            let cell = &mut f.zbuf[yy as usize * zw + xx as usize];
                            *cell = cell.min(c[2]);
                        }
                    }
                    f.cand.push((id as u32, k as u16, ui as u32, vi as u32, c[2]));
                }
                if band_of[id] == BAND_UNKNOWN {
                    f.band.push((id as u32, if has_band { BAND_YES } else { BAND_NO }));
                }
            }
            f
        };
        let found: Vec<Found> = if threads == 1 || n < 64 {
            vec![find(0..n)]
        } else {
            std::thread::scope(|s| {
                let handles: Vec<_> = (0..threads)
                    .map(|t| {
                        let find = &find;
                        let ids = (t * per).min(n)..((t + 1) * per).min(n);
                        s.spawn(move || find(ids))
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| h.join().expect("colour search thread panicked"))
                    .collect()
            })
        };
        let mut cand = Vec::new();
        for f in found {
            if zbuf.is_empty() {
                zbuf = f.zbuf;
            } else {
                for (a, b) in zbuf.iter_mut().zip(&f.zbuf) {
                    *a = a.min(*b);
                }
            }
            cand.extend(f.cand);
            for (id, b) in f.band {
                self.band[id as usize] = b;
            }
        }
        stats.candidates = cand.len();
        let tol = 1.5 * vs;
        for (id, k, ui, vi, z) in cand {
            let (ui, vi) = (ui as usize, vi as usize);
            if z > zbuf[(vi / ZBUF_CELL) * zw + ui / ZBUF_CELL] + tol {
                continue;
            }
            let Some(rgb) = pixel_rgb(&image, ui, vi) else {
                continue;
            };
            let block = &mut self.blocks[id as usize];
            let colors = block
                .color
                .get_or_insert_with(|| Box::new([VoxelColor::default(); BLOCK_VOXELS]));
            let c = &mut colors[k as usize];
            let nw = c.weight + 1.0;
            for (ch, &val) in c.rgb.iter_mut().zip(rgb.iter()) {
                *ch = (*ch * c.weight + val) / nw;
            }
            c.weight = nw.min(MAX_COLOR_WEIGHT);
            stats.colored += 1;
            self.mark_recolored(id as usize);
        }
        Ok(stats)
    }
}

/// The RGB value (0..255) of pixel `(x, y)`.
fn pixel_rgb(image: &ImageView<'_>, x: usize, y: usize) -> Option<[f32; 3]> {
    let row = image.row(y as u32)?;
    let bpp = image.format.bytes_per_pixel();
    let px = row.get(x * bpp..(x + 1) * bpp)?;
    Some(match image.format {
        PixelFormat::Mono8 => [px[0] as f32; 3],
        PixelFormat::Mono16 => [(u16::from_le_bytes([px[0], px[1]]) >> 8) as f32; 3],
        PixelFormat::Rgb8 => [px[0] as f32, px[1] as f32, px[2] as f32],
        PixelFormat::Bgr8 => [px[2] as f32, px[1] as f32, px[0] as f32],
    })
}

#[cfg(test)]
mod tests {
    use super::super::grid::TsdfConfig;
    use super::super::mesh::MeshCache;
    use super::*;
    use syncscan_core::{ImageFrame, RangeImage, RangeModel};

    /// A wall at z = 1 m, half red, half blue in the camera image: the mesh's vertices take
    /// the colour of the half they lie in.
    #[test]
    fn wall_takes_the_colours_of_the_image() {
        let mut grid = VoxelBlockGrid::new(TsdfConfig::new(0.01)).unwrap();
        let (w, h) = (64u32, 48u32);
        let model = RangeModel::Pinhole {
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
            z_depth: true,
        };
        let depth = RangeImage::from_vec(h, w, vec![1.0; (w * h) as usize]).unwrap();
        grid.integrate_depth(depth.view(), &model, &Pose::identity()).unwrap();
        let mut img = ImageFrame::new(w, h, PixelFormat::Rgb8);
        for y in 0..h as usize {
            for x in 0..w as usize {
                let px = &mut img.data[(y * w as usize + x) * 3..][..3];
                px.copy_from_slice(if x < 32 { &[255, 0, 0] } else { &[0, 0, 255] });
            }
        }
        let cam = CameraModel {
            width: w,
            height: h,
            fx: 60.0,
            fy: 60.0,
            cx: 31.5,
            cy: 23.5,
        };
        let stats = grid
            .integrate_color(img.view().unwrap(), &cam, &Pose::identity())
            .unwrap();
        assert!(stats.colored > 100, "{stats:?}");
        let mut cache = MeshCache::new(1.0);
        cache.update(&mut grid);
        let mesh = cache.assemble();
        let (mut red, mut blue) = (0, 0);
        for (p, c) in mesh.positions.iter().zip(&mesh.colors) {
            if p[0] < -0.05 && c == &[255, 0, 0] {
                red += 1;
            }
            if p[0] > 0.05 && c == &[0, 0, 255] {
                blue += 1;
            }
        }
        assert!(red > 50 && blue > 50, "red {red} blue {blue}");
        let wrong = CameraModel { width: 10, ..cam };
        assert!(grid
            .integrate_color(img.view().unwrap(), &wrong, &Pose::identity())
            .is_err());
    }
}
