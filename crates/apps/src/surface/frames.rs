//! [`FrameSet`]: a recorded sequence of depth frames on disk (16-bit depth PNGs plus one text
//! index), the input that syncscan and its peers read identically in comparative runs.
//!
//! The index `frames.txt` is line-based; `#` starts a comment:
//!
//! ```text
//! camera <width> <height> <fx> <fy> <cx> <cy>
//! depth_scale <units per metre>          # depth PNG value / scale = z-depth in metres
//! depth_range <min> <max>                # metres, what integrators should use
//! frame <relative png path> <tx> <ty> <tz> <qx> <qy> <qz> <qw>    # world_T_camera
//! ```
//!
//! The camera looks along +z with x right and y down (the pinhole convention of
//! [`RangeModel::Pinhole`](syncscan_core::RangeModel::Pinhole) and of Open3D).

use std::path::{Path, PathBuf};

use syncscan_core::{CameraModel, Pose};

use super::error::FramesError;

/// One frame: the depth image file (relative to the index) and `world_T_camera`.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameEntry {
    /// Path of the depth PNG, relative to the directory of `frames.txt`.
    pub depth: String,
    /// The camera's pose.
    pub world_t_camera: Pose,
}

/// A depth-frame sequence: intrinsics, depth scale and range, frames.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameSet {
    /// The depth camera's intrinsics.
    pub camera: CameraModel,
    /// PNG units per metre.
    pub depth_scale: f64,
    /// Depths integrators should use, metres.
    pub depth_range: (f64, f64),
    /// The frames, in order.
    pub frames: Vec<FrameEntry>,
}

impl FrameSet {
    /// The index text.
    pub fn to_text(&self) -> String {
        let c = &self.camera;
        let mut s = format!(
            "# syncscan depth frames v1\ncamera {} {} {} {} {} {}\ndepth_scale {}\ndepth_range {} {}\n",
            c.width, c.height, c.fx, c.fy, c.cx, c.cy, self.depth_scale, self.depth_range.0, self.depth_range.1
        );
        for f in &self.frames {
            let t = f.world_t_camera.translation();
            let q = f.world_t_camera.rotation();
            s.push_str(&format!(
                "frame {} {:.9} {:.9} {:.9} {:.12} {:.12} {:.12} {:.12}\n",
                f.depth, t.x, t.y, t.z, q.i, q.j, q.k, q.w
            ));
        }
        s
    }

    /// Writes the index to `path`.
    pub fn write(&self, path: impl AsRef<Path>) -> Result<(), FramesError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_text()).map_err(|source| FramesError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads an index from `path`.
    pub fn read(path: impl AsRef<Path>) -> Result<FrameSet, FramesError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| FramesError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses index text; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<FrameSet, FramesError> {
        let err = |line: usize, detail: String| FramesError::Parse {
            path: path.to_path_buf(),
            line,
            detail,
        };
        let mut camera = None;
        let mut depth_scale = None;
        let mut depth_range = (0.1, 3.0);
        let mut frames = Vec::new();
        for (n, raw) in text.lines().enumerate() {
            let ln = n + 1;
            let line = raw.split('#').next().unwrap_or("").trim();
            let mut w = line.split_whitespace();
            let Some(kw) = w.next() else { continue };
            let rest: Vec<&str> = w.collect();
            let nums = |k: usize| -> Result<Vec<f64>, FramesError> {
                if rest.len() != k {
                    return Err(err(ln, format!("{kw} needs {k} values, found {}", rest.len())));
                }
                rest.iter()
                    .map(|v| {
                        v.parse::<f64>()
                            .ok()
                            .filter(|x| x.is_finite())
                            .ok_or_else(|| err(ln, format!("{v:?} is not a finite number")))
                    })
                    .collect()
            };
            match kw {
                "camera" => {
                    let v = nums(6)?;
                    if v[0] < 1.0
                        || v[1] < 1.0
                        || v[0].fract() != 0.0
                        || v[1].fract() != 0.0
                        || v[2] <= 0.0
                        || v[3] <= 0.0
                    {
                        return Err(err(ln, "camera needs a positive integer size and focal lengths".into()));
                    }
                    camera = Some(CameraModel {
                        width: v[0] as u32,
                        height: v[1] as u32,
                        fx: v[2],
                        fy: v[3],
                        cx: v[4],
                        cy: v[5],
                    });
                }
                "depth_scale" => {
                    let v = nums(1)?;
                    if v[0] <= 0.0 {
                        return Err(err(ln, "depth_scale must be positive".into()));
                    }
                    depth_scale = Some(v[0]);
                }
                "depth_range" => {
                    let v = nums(2)?;
                    if !(v[0] >= 0.0 && v[0] < v[1]) {
                        return Err(err(ln, "depth_range needs 0 <= min < max".into()));
                    }
                    depth_range = (v[0], v[1]);
                }
                "frame" => {
                    let Some((file, vals)) = rest.split_first() else {
                        return Err(err(ln, "frame needs a file and a pose".into()));
                    };
                    if vals.len() != 7 {
                        return Err(err(ln, format!("frame needs 7 pose values, found {}", vals.len())));
                    }
                    let mut v = [0.0; 7];
                    for (d, s) in v.iter_mut().zip(vals) {
                        *d = s
                            .parse::<f64>()
                            .map_err(|_| err(ln, format!("{s:?} is not a number")))?;
                    }
                    let pose = Pose::from_translation_quaternion([v[0], v[1], v[2]], [v[3], v[4], v[5], v[6]])
                        .map_err(|e| err(ln, e.to_string()))?;
                    frames.push(FrameEntry {
                        depth: file.to_string(),
                        world_t_camera: pose,
                    });
                }
                other => return Err(err(ln, format!("unknown keyword {other:?}"))),
            }
        }
        Ok(FrameSet {
            camera: camera.ok_or_else(|| err(1, "no camera line".into()))?,
            depth_scale: depth_scale.ok_or_else(|| err(1, "no depth_scale line".into()))?,
            depth_range,
            frames,
        })
    }

    /// The path of frame `k`'s depth PNG, given the directory of the index.
    pub fn depth_path(&self, dir: &Path, k: usize) -> PathBuf {
        dir.join(&self.frames[k].depth)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn round_trip_and_errors() {
        let set = FrameSet {
            camera: CameraModel {
                width: 640,
                height: 480,
                fx: 525.0,
                fy: 525.0,
                cx: 319.5,
                cy: 239.5,
            },
            depth_scale: 5000.0,
            depth_range: (0.2, 2.5),
            frames: vec![FrameEntry {
                depth: "depth/000000.png".into(),
                world_t_camera: Pose::new(
                    Vector3::new(0.5, -0.25, 1.0),
                    UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
                ),
            }],
        };
        let back = FrameSet::parse(&set.to_text(), Path::new("x")).unwrap();
        assert_eq!(back.camera, set.camera);
        assert_eq!(back.depth_range, set.depth_range);
        assert!(back.frames[0].world_t_camera.distance(&set.frames[0].world_t_camera).0 < 1e-8);
        for bad in [
            "camera 640 480 525 525 319.5\ndepth_scale 5000\n",
            "camera 640 480 525 525 319.5 239.5\n",
            "camera 640 480 525 525 319.5 239.5\ndepth_scale 5000\nframe a.png 0 0 0 0 0 0 0\n",
            "camera 640 480 525 525 319.5 239.5\ndepth_scale 5000\nbogus 1\n",
        ] {
            assert!(
                matches!(FrameSet::parse(bad, Path::new("x")), Err(FramesError::Parse { .. })),
                "{bad}"
            );
        }
    }
}
