//! The seed's table-top task in simulation: a stereo scanner on a pan-tilt head looks at the
//! built-in `tabletop` scene; the head's soft-synced pose stream and the scanner's frames are
//! fused by stamp (`syncscan_fusion::Fuser`, pose interpolation at each frame's stamp) into
//! points in the robot frame; the recognizer's detections are scored against the scene's
//! ground truth.
//!
//! Frames: the world is the scene's (z up, floor at 0); the robot frame is `world_T_robot`
//! ([`TabletopRig::world_t_robot`]); the pan-tilt unit reports `robot_T_head` (pan about the
//! robot's z, then tilt about the head's y, positive looking down); the scanner is mounted at
//! `head_T_sensor` looking along the head's x.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::rngs::StdRng;
use rand::SeedableRng;
use syncscan_core::wire::Meta;
use syncscan_core::{Pose, PoseSample, Stamp, SyncKind};
use syncscan_fusion::{FusedFrame, Fuser, FuserConfig};
use syncscan_scene::{Scene, Shape};

use crate::explore::RangeCamera;
use crate::recognize::{Detection, RecognizeError};

/// The simulated robot head and its scanner; see the [module docs](self).
#[derive(Clone, Debug, PartialEq)]
pub struct TabletopRig {
    /// The robot's base frame in the world.
    pub world_t_robot: Pose,
    /// The pan-tilt unit's centre in the robot frame (metres).
    pub head_position: [f64; 3],
    /// Tilt during the sweep (radians, positive looks down).
    pub tilt: f64,
    /// Pan at the start and the end of the sweep (radians).
    pub pan: (f64, f64),
    /// The scanner: cells, range and noise.
    pub camera: RangeCamera,
    /// Range frames taken during the sweep (evenly spaced, the first at the start).
    pub frames: usize,
    /// Time between range frames (nanoseconds).
    pub frame_period_ns: i64,
    /// Time between pose samples of the pan-tilt unit (nanoseconds).
    pub pose_period_ns: i64,
    /// Seed of the range noise.
    pub seed: u64,
}

impl Default for TabletopRig {
    /// The robot stands 0.8 m from the table's centre, its head 1.35 m high: the objects are
    /// about 1 m from the scanner. Three frames of the stereo scanner
    /// ([`RangeCamera::stereo_scanner`]) while the head pans from -4 to +4 degrees at 0.2 s per
    /// frame; the head reports its pose every 10 ms.
    fn default() -> Self {
        TabletopRig {
            world_t_robot: Pose::new(
                Vector3::new(-0.8, 0.05, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, -0.06),
            ),
            head_position: [0.0, 0.0, 1.35],
            tilt: 0.6,
            pan: (-4f64.to_radians(), 4f64.to_radians()),
            camera: RangeCamera::stereo_scanner(),
            frames: 3,
            frame_period_ns: 200_000_000,
            pose_period_ns: 10_000_000,
            seed: 1,
        }
    }
}

impl TabletopRig {
    /// `head_T_sensor`: the scanner looks along the head's x, image rows towards the head's -z.
    pub fn head_t_sensor() -> Pose {
        let m = Matrix3::from_columns(&[-Vector3::y(), -Vector3::z(), Vector3::x()]);
        Pose::new(
            Vector3::new(0.05, 0.0, 0.0),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m)),
        )
    }

    /// The sweep's duration (nanoseconds).
    pub fn duration_ns(&self) -> i64 {
        self.frame_period_ns * (self.frames.max(1) as i64 - 1)
    }

    /// `robot_T_head` at `t_ns` after the start of the sweep (the pan moves at constant rate).
    pub fn robot_t_head(&self, t_ns: i64) -> Pose {
        let d = self.duration_ns();
        let s = if d > 0 {
            (t_ns as f64 / d as f64).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let pan = self.pan.0 + s * (self.pan.1 - self.pan.0);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), pan)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), self.tilt);
        Pose::new(Vector3::from(self.head_position), rot)
    }

    fn validate(&self) -> Result<(), RecognizeError> {
        self.camera.validate().map_err(RecognizeError::Simulation)?;
        if self.frames == 0 || self.frame_period_ns <= 0 || self.pose_period_ns <= 0 {
            return Err(RecognizeError::InvalidConfig("need frames >= 1 and positive periods"));
        }
        Ok(())
    }

    /// Runs the sweep over `scene`: renders each range frame at the head's true pose at its
    /// stamp, streams the pose samples (s-synced, every `pose_period_ns`) and the frames
    /// (h-synced) in time order through a [`Fuser`], and returns the fused frames, whose
    /// points are in the robot frame.
    pub fn acquire(&self, scene: &Scene) -> Result<Vec<FusedFrame>, RecognizeError> {
        self.validate()?;
        let mut rng = StdRng::seed_from_u64(self.seed);
        let head_t_sensor = TabletopRig::head_t_sensor();
        let config = FuserConfig::new(1, self.camera.model(), 2, head_t_sensor);
        let mut fuser = Fuser::new(config).map_err(|e| RecognizeError::Fusion(e.to_string()))?;
        let t0: i64 = 1_000_000_000;
        // Pose samples bracket the whole sweep.
        let last = self.duration_ns() + 2 * self.pose_period_ns;
        let mut out = Vec::new();
        let mut next_frame = 0usize;
        let mut t = -self.pose_period_ns;
        while t <= last {
            // Frames due before this pose sample go first (time order of arrival).
            while next_frame < self.frames && (next_frame as i64) * self.frame_period_ns <= t {
                // Mid-exposure stamp between pose samples: interpolation is exercised.
                let tf = next_frame as i64 * self.frame_period_ns + self.pose_period_ns / 3;
                let world_t_sensor = self.world_t_robot * self.robot_t_head(tf) * head_t_sensor;
                let img = self
                    .camera
                    .render(scene, &world_t_sensor, &mut rng)
                    .map_err(RecognizeError::Simulation)?;
                let meta = Meta {
                    sensor_id: 1,
                    sequence: next_frame as u64,
                    stamp: Stamp::from_nanos(t0 + tf),
                    sync: SyncKind::HSynced,
                };
                fuser.push_range(&meta, img.view());
                next_frame += 1;
            }
            fuser.push_pose(PoseSample {
                sensor_id: 2,
                stamp: Stamp::from_nanos(t0 + t),
                quality: 1.0,
                world_t_local: self.robot_t_head(t),
            });
            while let Some(f) = fuser.poll() {
                out.push(f);
            }
            t += self.pose_period_ns;
        }
        fuser.finish();
        while let Some(f) = fuser.poll() {
            out.push(f);
        }
        if out.len() != self.frames {
            return Err(RecognizeError::Fusion(format!(
                "fused {} of {} frames ({:?})",
                out.len(),
                self.frames,
                fuser.stats().drops().collect::<Vec<_>>()
            )));
        }
        Ok(out)
    }
}

/// A ground-truth object of the scene in the robot frame.
#[derive(Clone, Debug, PartialEq)]
pub struct TruthObject {
    /// Instance name (`bottle_1`).
    pub instance: String,
    /// Class (`bottle`, `glass`).
    pub class: String,
    /// Where its axis meets the surface it stands on (robot frame, metres).
    pub position: [f64; 3],
    /// Radius of its main cylinder (metres).
    pub radius: f64,
}

/// The upright cylinders (bottles and glasses) of `scene`'s ground truth in the robot frame.
pub fn ground_truth(scene: &Scene, world_t_robot: &Pose) -> Vec<TruthObject> {
    let robot_t_world = world_t_robot.inverse();
    scene
        .ground_truth()
        .into_iter()
        .filter(|g| g.class == "bottle" || g.class == "glass")
        .filter_map(|g| {
            let body = scene.objects().get(*g.parts.first()?)?;
            let Shape::Cylinder {
                radius, half_height, ..
            } = body.shape
            else {
                return None;
            };
            // The body's bottom centre: its frame's origin minus half its height along its z.
            let foot = body
                .pose
                .transform_point(&nalgebra::Point3::new(0.0, 0.0, -(half_height as f64)));
            let p = robot_t_world.transform_point(&foot);
            Some(TruthObject {
                instance: g.instance,
                class: g.class,
                position: [p.x, p.y, p.z],
                radius: radius as f64,
            })
        })
        .collect()
}

/// A detection matched to a ground-truth object.
#[derive(Clone, Debug, PartialEq)]
pub struct Match {
    /// Index into the detections.
    pub detection: usize,
    /// The ground-truth object.
    pub truth: TruthObject,
    /// Distance between detected and true position (metres).
    pub position_error: f64,
    /// Detected minus true radius (metres).
    pub radius_error: f64,
    /// Whether the detected class is the true one.
    pub class_correct: bool,
}

/// How detections compare with the ground truth.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// Ground-truth objects.
    pub objects: usize,
    /// Objects with a detection within the matching distance.
    pub found: usize,
    /// The largest position error over the found objects (metres; 0 when none).
    pub max_position_error: f64,
    /// One entry per found object.
    pub matches: Vec<Match>,
    /// Detections matched to no object.
    pub false_positives: usize,
}

/// Matches each ground-truth object to the nearest unused detection whose position is within
/// `max_distance` metres (greedy, closest pairs first).
pub fn evaluate(detections: &[Detection], truth: &[TruthObject], max_distance: f64) -> Evaluation {
    let dist = |d: &Detection, t: &TruthObject| {
        ((d.position[0] - t.position[0]).powi(2)
            + (d.position[1] - t.position[1]).powi(2)
            + (d.position[2] - t.position[2]).powi(2))
        .sqrt()
    };
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (i, d) in detections.iter().enumerate() {
        for (j, t) in truth.iter().enumerate() {
            let e = dist(d, t);
            if e <= max_distance {
                pairs.push((e, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut used_d, mut used_t) = (vec![false; detections.len()], vec![false; truth.len()]);
    let mut matches = Vec::new();
    for (e, i, j) in pairs {
        if used_d[i] || used_t[j] {
            continue;
        }
        used_d[i] = true;
        used_t[j] = true;
        matches.push(Match {
            detection: i,
            truth: truth[j].clone(),
            position_error: e,
            radius_error: detections[i].radius - truth[j].radius,
            class_correct: detections[i].class.name() == truth[j].class,
        });
    }
    matches.sort_by(|a, b| a.truth.instance.cmp(&b.truth.instance));
    Evaluation {
        objects: truth.len(),
        found: matches.len(),
        max_position_error: matches.iter().map(|m| m.position_error).fold(0.0, f64::max),
        false_positives: used_d.iter().filter(|u| !**u).count(),
        matches,
    }
}
