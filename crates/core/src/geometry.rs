//! Geometry: [`Pose`], a rigid transform `a_T_b` on nalgebra's `Isometry3<f64>`, and
//! [`PoseSample`], one pose sensor reading of `world_T_local`.
//!
//! Naming follows the paper: `a_T_b` maps coordinates in frame `b` into frame `a`, so
//! `world_T_sensor = world_T_local * local_T_sensor`.

use nalgebra::{Isometry3, Matrix3, Matrix4, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::time::Stamp;

/// How far a rotation may be from orthonormal (`|R^T R - I|` max entry, and `|det R - 1|`)
/// before [`Pose::from_matrix`] refuses it.
pub const ROTATION_TOLERANCE: f64 = 1e-6;

/// Why a matrix or quaternion is not a rigid transform.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum PoseError {
    /// The last row of a homogeneous matrix is not `0 0 0 1`.
    #[error("last row of the homogeneous matrix is {row:?}, expected [0, 0, 0, 1]")]
    BadLastRow {
        /// The row found.
        row: [f64; 4],
    },
    /// The rotation block is not orthonormal within [`ROTATION_TOLERANCE`].
    #[error("rotation block is not orthonormal: max |R^T R - I| = {orthogonality_error:e}, det = {det}")]
    NotOrthonormal {
        /// Largest entry of `|R^T R - I|`.
        orthogonality_error: f64,
        /// The determinant of the block (a reflection has -1).
        det: f64,
    },
    /// An entry is NaN or infinite.
    #[error("transform has a non-finite entry")]
    NonFinite,
    /// A quaternion is far from unit length (or zero).
    #[error("quaternion norm is {norm}, expected 1")]
    NotUnitQuaternion {
        /// The norm found.
        norm: f64,
    },
}

/// A rigid transform `a_T_b`: rotation then translation, `p_a = R p_b + t`.
#[derive(Copy, Clone, Debug, PartialEq)]
#[repr(transparent)]
pub struct Pose(pub Isometry3<f64>);

impl Default for Pose {
    fn default() -> Self {
        Pose::identity()
    }
}

impl Pose {
    /// The identity transform.
    pub fn identity() -> Pose {
        Pose(Isometry3::identity())
    }

    /// A transform from a translation and a rotation.
    pub fn new(translation: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Pose {
        Pose(Isometry3::from_parts(Translation3::from(translation), rotation))
    }

    /// A transform from a translation and a quaternion `(qx, qy, qz, qw)`.
    ///
    /// The quaternion must have norm 1 within 1e-3 (it is then renormalized): a zero or wildly
    /// scaled quaternion is a decoding error upstream, not a rotation.
    pub fn from_translation_quaternion(t: [f64; 3], q_xyzw: [f64; 4]) -> Result<Pose, PoseError> {
        if t.iter().chain(q_xyzw.iter()).any(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite);
        }
        let q = Quaternion::new(q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]);
        let norm = q.norm();
        if (norm - 1.0).abs() > 1e-3 {
            return Err(PoseError::NotUnitQuaternion { norm });
        }
        Ok(Pose::new(Vector3::from(t), UnitQuaternion::new_normalize(q)))
    }

    /// A transform from a 4x4 homogeneous matrix, validated: finite entries, last row
    /// `0 0 0 1`, and an orthonormal rotation block with determinant +1 within
    /// [`ROTATION_TOLERANCE`].
    pub fn from_matrix(m: &Matrix4<f64>) -> Result<Pose, PoseError> {
        if m.iter().any(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite);
        }
        let row = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
        if row[0].abs() > ROTATION_TOLERANCE
            || row[1].abs() > ROTATION_TOLERANCE
            || row[2].abs() > ROTATION_TOLERANCE
            || (row[3] - 1.0).abs() > ROTATION_TOLERANCE
        {
            return Err(PoseError::BadLastRow { row });
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (r.transpose() * r - Matrix3::identity()).abs().max();
        let det = r.determinant();
        if err > ROTATION_TOLERANCE || (det - 1.0).abs() > ROTATION_TOLERANCE {
            return Err(PoseError::NotOrthonormal {
                orthogonality_error: err,
                det,
            });
        }
        let rot = UnitQuaternion::from_matrix(&r);
        let t = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        Ok(Pose::new(t, rot))
    }

    /// A transform from a row-major 4x4 matrix (the wire and Python layout).
    pub fn from_row_major(m: &[f64; 16]) -> Result<Pose, PoseError> {
        Pose::from_matrix(&Matrix4::from_row_slice(m))
    }

    /// The 4x4 homogeneous matrix.
    pub fn to_matrix(&self) -> Matrix4<f64> {
        self.0.to_homogeneous()
    }

    /// The 4x4 homogeneous matrix, row-major.
    pub fn to_row_major(&self) -> [f64; 16] {
        let m = self.to_matrix();
        let mut out = [0.0; 16];
        for r in 0..4 {
            for c in 0..4 {
                out[r * 4 + c] = m[(r, c)];
            }
        }
        out
    }

    /// The translation part.
    pub fn translation(&self) -> Vector3<f64> {
        self.0.translation.vector
    }

    /// The rotation part.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.0.rotation
    }

    /// The inverse transform `b_T_a`.
    pub fn inverse(&self) -> Pose {
        Pose(self.0.inverse())
    }

    /// Composition: `(a_T_b).then(b_T_c) = a_T_c`, the same as `a_T_b * b_T_c`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose(self.0 * other.0)
    }

    /// Maps a point of frame `b` into frame `a`.
    pub fn transform_point(&self, p: &Point3<f64>) -> Point3<f64> {
        self.0.transform_point(p)
    }

    /// Rotates a vector of frame `b` into frame `a` (no translation).
    pub fn transform_vector(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.0.transform_vector(v)
    }

    /// Translation distance (same unit as the translation) and rotation angle (radians) between
    /// two transforms.
    pub fn distance(&self, other: &Pose) -> (f64, f64) {
        let d = self.inverse().compose(other);
        (d.translation().norm(), d.rotation().angle())
    }
}

impl std::ops::Mul for Pose {
    type Output = Pose;
    fn mul(self, rhs: Pose) -> Pose {
        self.compose(&rhs)
    }
}

impl std::ops::Mul<&Pose> for &Pose {
    type Output = Pose;
    fn mul(self, rhs: &Pose) -> Pose {
        self.compose(rhs)
    }
}

/// One reading of a pose sensor: `world_T_local` at the acquisition stamp.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PoseSample {
    /// The pose sensor that measured it.
    pub sensor_id: u32,
    /// Acquisition instant on the global clock.
    pub stamp: Stamp,
    /// Measurement quality in `[0, 1]` (1 = best; tracker residual or robot status mapped by the
    /// driver). `0` means "not valid" (for example an occluded rigid body).
    pub quality: f32,
    /// The measured transform from the pose sensor's local frame to the world.
    pub world_t_local: Pose,
}

/// A rigid transform prepared for f32 inner loops: the rotation's columns `c0 c1 c2` and the
/// translation `t`, so `apply(p) = c0 p.x + c1 p.y + c2 p.z + t`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Affine32 {
    /// First column of the rotation.
    pub c0: [f32; 3],
    /// Second column of the rotation.
    pub c1: [f32; 3],
    /// Third column of the rotation.
    pub c2: [f32; 3],
    /// The translation.
    pub t: [f32; 3],
}

impl Affine32 {
    /// `pose` in f32.
    pub fn new(pose: &Pose) -> Self {
        let r = pose.rotation().to_rotation_matrix();
        let m = r.matrix();
        let col = |c: usize| [m[(0, c)] as f32, m[(1, c)] as f32, m[(2, c)] as f32];
        let t = pose.translation();
        Affine32 {
            c0: col(0),
            c1: col(1),
            c2: col(2),
            t: [t.x as f32, t.y as f32, t.z as f32],
        }
    }

    /// The identity.
    pub fn identity() -> Self {
        Affine32 {
            c0: [1.0, 0.0, 0.0],
            c1: [0.0, 1.0, 0.0],
            c2: [0.0, 0.0, 1.0],
            t: [0.0; 3],
        }
    }

    /// The inverse transform (`R^T`, `-R^T t`).
    pub fn inverse(&self) -> Self {
        // R^T: the rows of R become the columns.
        let c0 = [self.c0[0], self.c1[0], self.c2[0]];
        let c1 = [self.c0[1], self.c1[1], self.c2[1]];
        let c2 = [self.c0[2], self.c1[2], self.c2[2]];
        let t = self.t;
        let rt = [
            -(c0[0] * t[0] + c1[0] * t[1] + c2[0] * t[2]),
            -(c0[1] * t[0] + c1[1] * t[1] + c2[1] * t[2]),
            -(c0[2] * t[0] + c1[2] * t[1] + c2[2] * t[2]),
        ];
        Affine32 { c0, c1, c2, t: rt }
    }

    /// The rotation of `v` (a direction).
    #[inline(always)]
    pub fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        [
            self.c0[0] * v[0] + self.c1[0] * v[1] + self.c2[0] * v[2],
            self.c0[1] * v[0] + self.c1[1] * v[1] + self.c2[1] * v[2],
            self.c0[2] * v[0] + self.c1[2] * v[1] + self.c2[2] * v[2],
        ]
    }

    /// The transform of `v` (a point).
    #[inline(always)]
    pub fn apply(&self, v: [f32; 3]) -> [f32; 3] {
        let r = self.rotate(v);
        [r[0] + self.t[0], r[1] + self.t[1], r[2] + self.t[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn affine32_applies_the_pose_and_its_inverse() {
        let p = Pose::new(
            Vector3::new(1.0, -2.0, 3.0),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let a = Affine32::new(&p);
        let x = [0.5f32, -0.25, 2.0];
        let want = p.transform_point(&Point3::new(0.5, -0.25, 2.0));
        let got = a.apply(x);
        for k in 0..3 {
            assert!((got[k] as f64 - want[k]).abs() < 1e-5, "{got:?} vs {want:?}");
        }
        let back = a.inverse().apply(got);
        assert!((0..3).all(|k| (back[k] - x[k]).abs() < 1e-5), "{back:?}");
        let d = a.rotate([1.0, 0.0, 0.0]);
        assert_eq!(d, a.c0);
        assert_eq!(Affine32::identity().apply(x), x);
    }

    #[test]
    fn matrix_round_trip_and_validation() {
        let p = Pose::new(
            Vector3::new(1.0, -2.0, 3.0),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1),
        );
        let q = Pose::from_matrix(&p.to_matrix()).unwrap();
        let (dt, da) = p.distance(&q);
        assert!(dt < 1e-12 && da < 1e-9);
        let q2 = Pose::from_row_major(&p.to_row_major()).unwrap();
        assert!(p.distance(&q2).0 < 1e-12);

        let mut m = p.to_matrix();
        m[(3, 1)] = 0.5;
        assert!(matches!(Pose::from_matrix(&m), Err(PoseError::BadLastRow { .. })));
        let mut m = p.to_matrix();
        m[(0, 0)] *= 1.01;
        assert!(matches!(Pose::from_matrix(&m), Err(PoseError::NotOrthonormal { .. })));
        // A reflection is orthogonal but not a rotation.
        let mut m = Matrix4::identity();
        m[(2, 2)] = -1.0;
        assert!(matches!(Pose::from_matrix(&m), Err(PoseError::NotOrthonormal { .. })));
        let mut m = Matrix4::identity();
        m[(0, 3)] = f64::NAN;
        assert_eq!(Pose::from_matrix(&m), Err(PoseError::NonFinite));
    }

    #[test]
    fn composition_and_inverse() {
        let a = Pose::from_translation_quaternion([0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 1.0]).unwrap();
        let b = Pose::new(
            Vector3::new(0.0, 1.0, 0.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
        );
        let ab = a * b;
        let p = Point3::new(0.5, -0.5, 2.0);
        let direct = a.transform_point(&b.transform_point(&p));
        assert!((ab.transform_point(&p) - direct).norm() < 1e-12);
        let back = ab.inverse().transform_point(&ab.transform_point(&p));
        assert!((back - p).norm() < 1e-12);
        assert!(matches!(
            Pose::from_translation_quaternion([0.0; 3], [0.0; 4]),
            Err(PoseError::NotUnitQuaternion { .. })
        ));
    }
}
