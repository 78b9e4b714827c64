//! Exploration over Multi-Buffers with the *latest* pattern (seed, section VIII-B: "as
//! processing is slower than the sensor cycle only the newest sensor readings are used").
//!
//! - [`LiveScanner`] is the explorer's side: a [`Scanner`] that commands the robot, then reads
//!   the newest range frame and the newest robot pose through two
//!   [`syncscan_shm::LatestReader`]s, skipping every frame measured before the robot arrived.
//!   The robot holds still while it scans, so the newest pose sample after the arrival is the
//!   pose of the frame; a sensor that moves while it measures would go through
//!   `syncscan_fusion::Fuser` (pose interpolation at the frame's stamp) instead.
//! - [`SimRig`] is the device side for simulation: one thread plays the range sensor (renders
//!   a [`RangeCamera`] at its cycle rate and publishes wire-encoded range images) and another
//!   the robot (publishes its s-synced pose at 100 Hz), each through its own
//!   [`syncscan_shm::Writer`]. In a deployment these are the protocol bridge's processes; the
//!   explorer code does not change.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rand::rngs::StdRng;
use rand::SeedableRng;
use syncscan_core::time::{monotonic_ns, Clock};
use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{range, PointBatch, Pose, PoseSample, RangeModel, Stamp, SyncKind};
use syncscan_scene::Scene;
use syncscan_shm::{LatestReader, ReaderOptions, WriterOptions};

use crate::explore::run::Scanner;
use crate::explore::sim::RangeCamera;
use crate::explore::ExploreError;

fn boxed<E: std::error::Error + Send + Sync + 'static>(e: E) -> ExploreError {
    ExploreError::Scanner(Box::new(e))
}

/// Commands the robot: moves the pose sensor's local frame (the flange) to `world_t_local` and
/// returns the global time at which it arrived.
pub trait Robot {
    /// Moves and returns the arrival time.
    fn move_to(&mut self, world_t_local: &Pose) -> Result<Stamp, ExploreError>;
}

/// The explorer's scanner over two latest-pattern readers; see the [module docs](self).
pub struct LiveScanner<R: Robot> {
    robot: R,
    range: LatestReader,
    pose: LatestReader,
    model: RangeModel,
    local_t_sensor: Pose,
    timeout: Duration,
    skipped: u64,
    points: Vec<[f32; 3]>,
}

impl<R: Robot> std::fmt::Debug for LiveScanner<R> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveScanner")
            .field("range", &self.range)
            .field("pose", &self.pose)
            .field("skipped", &self.skipped)
            .finish()
    }
}

impl<R: Robot> LiveScanner<R> {
    /// Attaches to the range topic and the pose topic (waiting up to `timeout` for their
    /// writers). `model` maps the range images; `local_t_sensor` is the hand-eye calibration.
    pub fn open(
        robot: R,
        range_topic: &str,
        pose_topic: &str,
        model: RangeModel,
        local_t_sensor: Pose,
        timeout: Duration,
    ) -> Result<LiveScanner<R>, ExploreError> {
        for t in [range_topic, pose_topic] {
            syncscan_shm::wait_for_segment(t, timeout).map_err(boxed)?;
        }
        Ok(LiveScanner {
            robot,
            range: LatestReader::open(range_topic, ReaderOptions::default()).map_err(boxed)?,
            pose: LatestReader::open(pose_topic, ReaderOptions::default()).map_err(boxed)?,
            model,
            local_t_sensor,
            timeout,
            skipped: 0,
            points: Vec::new(),
        })
    }

    /// Range frames read but skipped because they were measured before the robot arrived.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The newest pose sample stamped at or after `after`.
    fn pose_after(&mut self, after: Stamp, deadline: Instant) -> Result<PoseSample, ExploreError> {
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ExploreError::InvalidOption(
                    "no pose sample after the move within the timeout",
                ));
            }
            let Some(lease) = self.pose.wait_newer(left).map_err(boxed)? else {
                continue;
            };
            let (header, msg) = wire::decode(lease.bytes()).map_err(boxed)?;
            if let Message::Pose(p) = msg {
                let s = PoseSample::from_message(&header, &p);
                if s.stamp >= after && s.quality > 0.0 {
                    return Ok(s);
                }
            }
        }
    }
}

impl<R: Robot> Scanner for LiveScanner<R> {
    fn scan(&mut self, world_t_sensor: &Pose) -> Result<PointBatch, ExploreError> {
        let world_t_local = world_t_sensor.compose(&self.local_t_sensor.inverse());
        let arrived = self.robot.move_to(&world_t_local)?;
        let deadline = Instant::now() + self.timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(ExploreError::InvalidOption(
                    "no range frame after the move within the timeout",
                ));
            }
            let Some(lease) = self.range.wait_newer(left).map_err(boxed)? else {
                continue;
            };
            let (header, msg) = wire::decode(lease.bytes()).map_err(boxed)?;
            let Message::RangeImage(view) = msg else {
                continue;
            };
            if header.meta.stamp <= arrived {
                self.skipped += 1;
                continue;
            }
            let pose = self.pose_after(arrived, deadline)?;
            let world_t_sensor = pose.world_t_local.compose(&self.local_t_sensor);
            self.points.resize(view.data().len(), [0.0; 3]);
            // The image is read in place from the shared slot, which the lease pins.
            let n = range::map_to_world(&self.model, view, &world_t_sensor, &mut self.points)?;
            let t = world_t_sensor.translation();
            return Ok(PointBatch {
                origin: [t.x, t.y, t.z],
                points: self.points[..n].to_vec(),
                intensity: Vec::new(),
            });
        }
    }
}

/// The simulated devices of an exploration run: a range camera and a robot, each a thread
/// publishing to its Multi-Buffer; see the [module docs](self). Stops its threads on drop.
#[derive(Debug)]
pub struct SimRig {
    commanded: Arc<Mutex<Pose>>,
    clock: Clock,
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
    errors: Arc<Mutex<Vec<String>>>,
}

/// Where and how a [`SimRig`] publishes.
#[derive(Clone, Debug, PartialEq)]
pub struct RigConfig {
    /// The range sensor's mounting on the flange (hand-eye calibration).
    pub local_t_sensor: Pose,
    /// The flange's start pose, `world_T_local`.
    pub home: Pose,
    /// Topic of the range images (sensor id 1).
    pub range_topic: String,
    /// Topic of the robot's pose samples (sensor id 2, every 10 ms).
    pub pose_topic: String,
    /// The range sensor's cycle time.
    pub cycle: Duration,
    /// Seed of the range noise.
    pub seed: u64,
}

/// The robot of a [`SimRig`]: moves instantly and reports the arrival on the rig's clock.
#[derive(Clone, Debug)]
pub struct SimRobot {
    commanded: Arc<Mutex<Pose>>,
    clock: Clock,
}

impl Robot for SimRobot {
    fn move_to(&mut self, world_t_local: &Pose) -> Result<Stamp, ExploreError> {
        // The sensor thread stamps a frame and reads the commanded pose under the same lock, so
        // a frame stamped after `arrived` was rendered at the new pose.
        let mut c = self.commanded.lock().unwrap_or_else(|p| p.into_inner());
        *c = *world_t_local;
        Ok(self.clock.now())
    }
}

impl SimRig {
    /// Starts the range camera and the robot over `scene`; see [`RigConfig`].
    pub fn start(scene: Scene, camera: RangeCamera, config: RigConfig) -> Result<SimRig, ExploreError> {
        let RigConfig {
            local_t_sensor,
            home,
            range_topic,
            pose_topic,
            cycle,
            seed,
        } = config;
        camera.validate()?;
        // Global time 1 s is now, so that every stamp is positive.
        let clock = Clock::real_time(monotonic_ns() - 1_000_000_000);
        let cells = camera.nu as usize * camera.nv as usize;
        let range_len = Message::RangeImage(syncscan_core::RangeImageView::new(1, 1, &[0.0]).map_err(boxed)?)
            .encoded_len()
            + 4 * cells;
        let mut range_writer = WriterOptions::new(range_topic.as_str())
            .slots(4)
            .capacity(range_len.next_multiple_of(64))
            .create()
            .map_err(boxed)?;
        let mut pose_writer = WriterOptions::new(pose_topic.as_str())
            .slots(8)
            .capacity(512)
            .create()
            .map_err(boxed)?;
        let commanded = Arc::new(Mutex::new(home));
        let stop = Arc::new(AtomicBool::new(false));
        let errors = Arc::new(Mutex::new(Vec::new()));
        let mut threads = Vec::new();

        let (c, s, e) = (commanded.clone(), stop.clone(), errors.clone());
        threads.push(
            std::thread::Builder::new()
                .name("sim-range".into())
                .spawn(move || {
                    let mut rng = StdRng::seed_from_u64(seed);
                    let mut seq = 0u64;
                    // Relaxed: the flag carries no data; the writer and scene are owned here.
                    while !s.load(Ordering::Relaxed) {
                        let t0 = Instant::now();
                        let (stamp, world_t_local) = {
                            let g = c.lock().unwrap_or_else(|p| p.into_inner());
                            (clock.now(), *g)
                        };
                        let pose = world_t_local.compose(&local_t_sensor);
                        let result = camera
                            .render(&scene, &pose, &mut rng)
                            .map_err(|e| e.to_string())
                            .and_then(|img| {
                                let meta = Meta {
                                    sensor_id: 1,
                                    sequence: seq,
                                    stamp,
                                    sync: SyncKind::HSynced,
                                };
                                let mut loan = range_writer.loan().map_err(|e| e.to_string())?;
                                let n = wire::encode(&Message::RangeImage(img.view()), &meta, loan.buf_mut())
                                    .map_err(|e| e.to_string())?;
                                loan.publish(n, stamp).map_err(|e| e.to_string())
                            });
                        if let Err(msg) = result {
                            e.lock().unwrap_or_else(|p| p.into_inner()).push(msg);
                            return;
                        }
                        seq += 1;
                        if let Some(rest) = cycle.checked_sub(t0.elapsed()) {
                            std::thread::sleep(rest);
                        }
                    }
                })
                .map_err(boxed)?,
        );
        let (c, s, e) = (commanded.clone(), stop.clone(), errors.clone());
        threads.push(
            std::thread::Builder::new()
                .name("sim-robot".into())
                .spawn(move || {
                    let mut seq = 0u64;
                    while !s.load(Ordering::Relaxed) {
                        let (stamp, pose) = {
                            let g = c.lock().unwrap_or_else(|p| p.into_inner());
                            (clock.now(), *g)
                        };
                        let sample = PoseSample {
                            sensor_id: 2,
                            stamp,
                            quality: 1.0,
                            world_t_local: pose,
                        };
                        let (meta, msg) = sample.to_message(seq, SyncKind::SSynced);
                        let result = pose_writer.loan().map_err(|e| e.to_string()).and_then(|mut loan| {
                            let n = wire::encode(&msg, &meta, loan.buf_mut()).map_err(|e| e.to_string())?;
                            loan.publish(n, stamp).map_err(|e| e.to_string())
                        });
                        if let Err(msg) = result {
                            e.lock().unwrap_or_else(|p| p.into_inner()).push(msg);
                            return;
                        }
                        seq += 1;
                        std::thread::sleep(Duration::from_millis(10));
                    }
                })
                .map_err(boxed)?,
        );
        Ok(SimRig {
            commanded,
            clock,
            stop,
            threads,
            errors,
        })
    }

    /// The robot to hand to a [`LiveScanner`].
    pub fn robot(&self) -> SimRobot {
        SimRobot {
            commanded: self.commanded.clone(),
            clock: self.clock,
        }
    }

    /// Errors the device threads stopped on (empty while they run).
    pub fn errors(&self) -> Vec<String> {
        self.errors.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

impl Drop for SimRig {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
