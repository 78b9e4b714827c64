//! The exploration loop: plan a view, move there, scan, update the map, repeat.
//!
//! [`Exploration`] owns the map, the planner and the robot's [`Reach`]; a [`Scanner`] moves the
//! sensor to a pose and returns the newest frame measured there (world points and the sensor
//! origin). The first view is a fixed home pose, so that runs with different strategies start
//! from the same map; after that, each view is the candidate of the [`Strategy`]: the largest
//! expected information gain ([`Strategy::NextBestView`]) or a uniformly random one of the same
//! candidates ([`Strategy::Random`], the baseline).
//!
//! [`SimScanner`] is the in-process scanner over a virtual scene. The Multi-Buffer version,
//! where a sensor process publishes and the explorer takes the newest entry (the seed's
//! asynchronous, unbuffered coupling), is [`crate::explore::live`].

use std::time::Instant;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use syncscan_core::{range, PointBatch, Pose};
use syncscan_scene::Scene;

use crate::explore::map::OccupancyMap;
use crate::explore::nbv::{NbvPlanner, Reach, ViewGain};
use crate::explore::sim::RangeCamera;
use crate::explore::ExploreError;

/// Moves the sensor and delivers what it measures there.
pub trait Scanner {
    /// Puts the sensor at `world_t_sensor` and returns the newest frame measured from there.
    fn scan(&mut self, world_t_sensor: &Pose) -> Result<PointBatch, ExploreError>;
}

/// How the next view is chosen.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub enum Strategy {
    /// The candidate with the largest expected information gain.
    NextBestView,
    /// A uniformly random candidate (the baseline).
    Random,
}

/// Settings of an [`Exploration`].
#[derive(Clone, Debug, PartialEq)]
pub struct ExploreConfig {
    /// Candidates drawn per view.
    pub candidates: usize,
    /// Candidates look at points up to this height (metres above the map's floor).
    pub look_height: f64,
    /// The first view, the same for every strategy.
    pub home: Pose,
    /// Seed of the candidate sampler (and of the random strategy).
    pub seed: u64,
}

/// What one view did.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct ViewRecord {
    /// Where the sensor was.
    pub world_t_sensor: Pose,
    /// The planner's expected gain of the view before it was taken (`None` for the home view
    /// and for random views, which are not scored).
    pub expected: Option<ViewGain>,
    /// Points inserted.
    pub points: usize,
    /// Fraction of the map explored after the view.
    pub explored: f64,
}

/// An exploration run in progress; see the [module docs](self).
#[derive(Debug)]
pub struct Exploration {
    map: OccupancyMap,
    planner: NbvPlanner,
    reach: Reach,
    config: ExploreConfig,
    rng: StdRng,
    views: Vec<ViewRecord>,
    inserted_points: usize,
    insert_seconds: f64,
}

impl Exploration {
    /// A run over `map` (usually all unknown).
    pub fn new(
        map: OccupancyMap,
        planner: NbvPlanner,
        reach: Reach,
        config: ExploreConfig,
    ) -> Result<Exploration, ExploreError> {
        reach.validate()?;
        if config.candidates == 0 {
            return Err(ExploreError::InvalidOption("need at least one candidate per view"));
        }
        let rng = StdRng::seed_from_u64(config.seed);
        Ok(Exploration {
            map,
            planner,
            reach,
            config,
            rng,
            views: Vec::new(),
            inserted_points: 0,
            insert_seconds: 0.0,
        })
    }

    /// The map.
    pub fn map(&self) -> &OccupancyMap {
        &self.map
    }

    /// The views taken so far.
    pub fn views(&self) -> &[ViewRecord] {
        &self.views
    }

    /// Points inserted so far and the time spent inserting them (seconds).
    pub fn insert_totals(&self) -> (usize, f64) {
        (self.inserted_points, self.insert_seconds)
    }

    /// Plans the next view with `strategy`: the home pose first, then a candidate. `None` when
    /// no reachable candidate is known free.
    pub fn plan(&mut self, strategy: Strategy) -> Result<Option<(Pose, Option<ViewGain>)>, ExploreError> {
        if self.views.is_empty() {
            return Ok(Some((self.config.home, None)));
        }
        let candidates = self.reach.sample(
            &self.map,
            self.config.candidates,
            self.config.look_height,
            &mut self.rng,
        )?;
        if candidates.is_empty() {
            return Ok(None);
        }
        Ok(match strategy {
            Strategy::NextBestView => self
                .planner
                .best(&self.map, &candidates)
                .map(|(k, g)| (candidates[k], Some(g))),
            Strategy::Random => Some((candidates[self.rng.random_range(0..candidates.len())], None)),
        })
    }

    /// Inserts a frame measured from `world_t_sensor` and records the view.
    pub fn integrate(
        &mut self,
        world_t_sensor: Pose,
        expected: Option<ViewGain>,
        frame: &PointBatch,
    ) -> Result<ViewRecord, ExploreError> {
        let t = Instant::now();
        let stats = self.map.insert_batch(frame.view())?;
        self.insert_seconds += t.elapsed().as_secs_f64();
        self.inserted_points += stats.points;
        let record = ViewRecord {
            world_t_sensor,
            expected,
            points: stats.points,
            explored: self.map.explored_fraction(),
        };
        self.views.push(record);
        Ok(record)
    }

    /// One view: plan, scan, integrate. `None` when no candidate was left.
    pub fn step<S: Scanner + ?Sized>(
        &mut self,
        strategy: Strategy,
        scanner: &mut S,
    ) -> Result<Option<ViewRecord>, ExploreError> {
        let Some((pose, expected)) = self.plan(strategy)? else {
            return Ok(None);
        };
        let frame = scanner.scan(&pose)?;
        self.integrate(pose, expected, &frame).map(Some)
    }

    /// Runs `views` views (fewer if candidates run out) and returns the records.
    pub fn run<S: Scanner + ?Sized>(
        &mut self,
        views: usize,
        strategy: Strategy,
        scanner: &mut S,
    ) -> Result<&[ViewRecord], ExploreError> {
        while self.views.len() < views {
            if self.step(strategy, scanner)?.is_none() {
                break;
            }
        }
        Ok(&self.views)
    }
}

/// A [`Scanner`] that renders a [`RangeCamera`] over a [`Scene`] in process: the robot reaches
/// every commanded pose exactly, and the frame is mapped to world points with the unified
/// mapping.
#[derive(Debug)]
pub struct SimScanner {
    scene: Scene,
    camera: RangeCamera,
    rng: StdRng,
    points: Vec<[f32; 3]>,
}

impl SimScanner {
    /// A scanner over `scene` with `camera`, noise drawn from `seed`.
    pub fn new(scene: Scene, camera: RangeCamera, seed: u64) -> Result<SimScanner, ExploreError> {
        camera.validate()?;
        Ok(SimScanner {
            scene,
            camera,
            rng: StdRng::seed_from_u64(seed),
            points: Vec::new(),
        })
    }

    /// The camera.
    pub fn camera(&self) -> &RangeCamera {
        &self.camera
    }
}

impl Scanner for SimScanner {
    fn scan(&mut self, world_t_sensor: &Pose) -> Result<PointBatch, ExploreError> {
        let img = self.camera.render(&self.scene, world_t_sensor, &mut self.rng)?;
        self.points.resize(img.data().len(), [0.0; 3]);
        let n = range::map_to_world(&self.camera.model(), img.view(), world_t_sensor, &mut self.points)?;
        let t = world_t_sensor.translation();
        Ok(PointBatch {
            origin: [t.x, t.y, t.z],
            points: self.points[..n].to_vec(),
            intensity: Vec::new(),
        })
    }
}
