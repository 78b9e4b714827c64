//! `rosbag`: one topic of a ROS bag (ROS 1 `.bag`, a ROS 2 bag directory, a bare `.mcap` or
//! `.db3`) as a sensor, played by record time on the run's clock.
//!
//! The conversion is `rosbag play`'s ([`crate::ros::Player`]: LaserScan, PointCloud2, depth and
//! colour Image with CameraInfo, VelodyneScan, PoseStamped, Odometry, `/tf` chains from `parent`
//! to `child` with `/tf_static`); a thread of the driver runs the player's conversion pass and
//! hands each converted message over a short queue. The bag's first message is global time 0
//! (plus `start_s`), and record time runs at `rate` times real time. Stamps (`stamps`):
//! - `clock` (default): `header.stamp`, mapped the same way, through a [`ClockStamper`] against
//!   the record time (a bag recorded with a skewed or offset clock is corrected);
//! - `header`: `header.stamp` mapped as is (the device clock trusted: `s_synced`);
//! - `record`: the record time (`unsynced_arrival`).
//!
//! A pipeline sensor names several topics with `topics = { "/scan" = "lms", "/tf" = "pose" }`:
//! the pipeline splits it into one driver per topic ([`split_topics`]), each stream named by
//! its value. One driver takes `topic = "/scan"` (the stream is the sensor's name) or a
//! one-entry `topics`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;

use syncscan_core::wire::Meta;
use syncscan_core::{SensorInfo, Stamp};
use syncscan_rosbag::Bag;
use syncscan_sync::{ClockStamper, HullEstimator};

use crate::bridge::driver::{
    non_negative, positive, DeviceTime, Driver, DriverArgs, DriverEntry, DriverError, Reading, StampMethod, Timing,
};
use crate::ros::{Converted, PlayOptions, PlaySink, Player, StampMode};
use syncscan_core::Clock;

/// The registry entry.
pub const ENTRY: DriverEntry = DriverEntry {
    name: "rosbag",
    summary: "a topic of a ROS 1 / ROS 2 bag played by record time (scans, clouds, depth, images, poses, tf)",
    create,
};

/// Parameters.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Stream name (set by the pipeline).
    pub name: String,
    /// The bag (a pipeline resolves it against the pipeline file's folder).
    pub path: PathBuf,
    /// The topic (or give a one-entry `topics`).
    pub topic: Option<String>,
    /// Topic -> stream name; a pipeline splits several into one driver each.
    pub topics: BTreeMap<String, String>,
    /// Record-time speed-up (1.0: real time).
    pub rate: f64,
    /// `clock`, `header` or `record`.
    pub stamps: String,
    /// `/tf` chains: the parent frame (the pose stream's world).
    pub parent: Option<String>,
    /// `/tf` chains: the child frame.
    pub child: Option<String>,
    /// Azimuth bins of a Velodyne revolution.
    pub velodyne_columns: u32,
    /// Global time of the bag's first message, seconds.
    pub start_s: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            name: "bag".into(),
            path: PathBuf::new(),
            topic: None,
            topics: BTreeMap::new(),
            rate: 1.0,
            stamps: "clock".into(),
            parent: None,
            child: None,
            velodyne_columns: 1800,
            start_s: 0.0,
        }
    }
}

fn bad(detail: impl Into<String>) -> DriverError {
    DriverError::Config {
        driver: ENTRY.name.into(),
        detail: detail.into(),
    }
}

/// Splits parameters naming several `topics` into `(stream, params)` per topic, each with a
/// one-entry `topics` (the caller sets `name` to the stream), in topic order; `None` when `params` names no
/// `topics` map (a single-topic driver). An empty map or a non-string stream name is an error.
pub fn split_topics(params: &serde_json::Value) -> Result<Option<Vec<(String, serde_json::Value)>>, DriverError> {
    let Some(obj) = params.as_object() else {
        return Ok(None);
    };
    let Some(topics) = obj.get("topics") else {
        return Ok(None);
    };
    let map = topics
        .as_object()
        .ok_or_else(|| bad("topics: a table of topic = \"stream\""))?;
    if map.is_empty() {
        return Err(bad("topics: name at least one topic"));
    }
    if obj.contains_key("topic") {
        return Err(bad("give either topic or topics, not both"));
    }
    let mut out = Vec::new();
    for (topic, stream) in map {
        let stream = stream
            .as_str()
            .ok_or_else(|| bad(format!("topics.{topic:?}: the stream name is a string")))?;
        let mut o = obj.clone();
        o.insert("topics".into(), serde_json::json!({ topic.clone(): stream }));
        out.push((stream.to_string(), serde_json::Value::Object(o)));
    }
    Ok(Some(out))
}

/// What the conversion thread hands over.
enum Msg {
    Entry(Item),
    /// The pass ended; the bag error that ended it early, if any.
    End(Option<String>),
}

struct Item {
    log_time: i64,
    device_ns: i64,
    data: Converted,
}

struct BagDriver {
    topic: String,
    info: SensorInfo,
    capacity: usize,
    timing: Timing,
    stamps: StampMode,
    rate: f64,
    /// Record time of the bag's first message, ns.
    t0: i64,
    start_ns: i64,
    opts: PlayOptions,
    /// The bag, until `open` moves it to the conversion thread.
    bag: Option<Bag>,
    rx: Option<mpsc::Receiver<Msg>>,
    recycle: Option<mpsc::Sender<Converted>>,
    thread: Option<std::thread::JoinHandle<()>>,
    pending: Option<Item>,
    stamper: ClockStamper<HullEstimator>,
    ended: bool,
}

fn create(args: &DriverArgs<'_>) -> Result<Box<dyn Driver>, DriverError> {
    let p: Params = args.params(ENTRY.name)?;
    if !positive(p.rate) || p.rate > 1000.0 {
        return Err(bad(format!("rate {}: must be in (0, 1000]", p.rate)));
    }
    if !non_negative(p.start_s) {
        return Err(bad(format!("start_s {}: must be finite and not negative", p.start_s)));
    }
    if p.velodyne_columns == 0 || p.velodyne_columns > 36_000 {
        return Err(bad("velodyne_columns must be 1..=36000"));
    }
    let stamps: StampMode = p.stamps.parse().map_err(bad)?;
    let (topic, stream) = match (&p.topic, p.topics.len()) {
        (Some(t), 0) => (t.clone(), p.name.clone()),
        (None, 1) => {
            let (t, s) = p.topics.iter().next().map(|(t, s)| (t.clone(), s.clone())).unwrap_or_default();
            (t, s)
        }
        (None, 0) => return Err(bad("name the bag's topic: topic = \"/scan\" or topics = { \"/scan\" = \"lms\" }")),
        (Some(_), _) => return Err(bad("give either topic or topics, not both")),
        (None, n) => {
            return Err(bad(format!(
                "{n} topics: one driver plays one topic (a pipeline splits topics into one stream each)"
            )))
        }
    };
    if p.path.as_os_str().is_empty() {
        return Err(bad("path: the bag to play is missing"));
    }
    if !p.path.exists() {
        return Err(bad(format!("path {}: no such bag", p.path.display())));
    }
    let bag = Bag::open(&p.path).map_err(|e| bad(e.to_string()))?;
    let opts = PlayOptions {
        topics: vec![(topic.clone(), stream.clone())],
        rate: None,
        stamps,
        parent: p.parent.clone(),
        child: p.child.clone(),
        velodyne_columns: p.velodyne_columns,
        first_id: args.id,
        sink: PlaySink::Memory,
        ..PlayOptions::default()
    };
    let (mut info, capacity, messages) = {
        let player = Player::open(&bag, opts.clone()).map_err(|e| bad(format!("{}: {e}", p.path.display())))?;
        let s = player.streams();
        let Some(r) = s.first() else {
            return Err(bad(format!("{}: topic {topic:?} cannot be played", p.path.display())));
        };
        let Some(info) = r.info.clone() else {
            return Err(bad(format!("{}: topic {topic:?} has no stream", p.path.display())));
        };
        (info, r.capacity, r.messages)
    };
    let method = match stamps {
        StampMode::Clock => StampMethod::UnsyncedClock,
        StampMode::Header => StampMethod::SSynced,
        StampMode::Record => StampMethod::UnsyncedArrival,
    };
    info.sync = method.sync_kind();
    let (t0, t1) = bag.time_range().unwrap_or((0, 0));
    let span_s = (t1 - t0) as f64 * 1e-9;
    let nominal_hz = if span_s > 0.0 && messages > 1 {
        (messages - 1) as f64 / span_s * p.rate
    } else {
        1.0
    };
    Ok(Box::new(BagDriver {
        topic,
        info,
        capacity,
        timing: Timing { nominal_hz, method },
        stamps,
        rate: p.rate,
        t0,
        start_ns: (p.start_s * 1e9) as i64,
        opts,
        bag: Some(bag),
        rx: None,
        recycle: None,
        thread: None,
        pending: None,
        stamper: ClockStamper::new(HullEstimator::default(), 0),
        ended: false,
    }))
}

impl BagDriver {
    /// A bag time (ns since the epoch) on the run's global clock.
    fn global(&self, t: i64) -> Stamp {
        Stamp(self.start_ns + ((t - self.t0) as f64 / self.rate) as i64)
    }
}

impl Driver for BagDriver {
    fn describe(&self) -> SensorInfo {
        self.info.clone()
    }

    fn timing(&self) -> Timing {
        self.timing
    }

    fn max_entry_bytes(&self) -> usize {
        self.capacity
    }

    fn open(&mut self, _clock: &mut Clock) -> Result<(), DriverError> {
        let Some(bag) = self.bag.take() else {
            return Ok(());
        };
        let (tx, rx) = mpsc::sync_channel::<Msg>(4);
        let (back_tx, back_rx) = mpsc::channel::<Converted>();
        let opts = self.opts.clone();
        let thread = std::thread::Builder::new()
            .name(format!("rosbag {}", self.topic))
            .spawn(move || {
                let player = match Player::open(&bag, opts) {
                    Ok(p) => p,
                    Err(e) => {
                        let _ = tx.send(Msg::End(Some(e.to_string())));
                        return;
                    }
                };
                let (_, error) = player.convert_all(None, |e| {
                    let mut data = back_rx.try_recv().unwrap_or_default();
                    data.clone_from(e.data);
                    tx.send(Msg::Entry(Item {
                        log_time: e.log_time,
                        device_ns: e.device_ns,
                        data,
                    }))
                    .is_ok()
                });
                let _ = tx.send(Msg::End(error.map(|e| e.to_string())));
            })
            .map_err(|source| DriverError::Io {
                driver: ENTRY.name.into(),
                source,
            })?;
        self.rx = Some(rx);
        self.recycle = Some(back_tx);
        self.thread = Some(thread);
        Ok(())
    }

    fn read(&mut self, clock: &mut Clock) -> Result<Option<Reading>, DriverError> {
        if let (Some(old), Some(back)) = (self.pending.take(), &self.recycle) {
            let _ = back.send(old.data);
        }
        if self.ended {
            return Ok(None);
        }
        let Some(rx) = &self.rx else {
            return Err(DriverError::NoReading(ENTRY.name.into()));
        };
        let item = match rx.recv() {
            Ok(Msg::Entry(item)) => item,
            Ok(Msg::End(error)) => {
                if let Some(e) = error {
                    tracing::warn!("rosbag driver {:?}: playing ended early: {e}", self.topic);
                }
                self.ended = true;
                return Ok(None);
            }
            Err(_) => {
                self.ended = true;
                return Ok(None);
            }
        };
        // The record time is the arrival, exactly (the host's wake-up latency is not the bag's).
        let arrival = self.global(item.log_time);
        clock.wait_until(arrival);
        let reading = Reading {
            arrival,
            device_time: DeviceTime::Ticks(item.device_ns.max(0) as u64),
            truth: None,
        };
        self.pending = Some(item);
        Ok(Some(reading))
    }

    fn stamp(&mut self, reading: &Reading) -> Option<Stamp> {
        let device_ns = self.pending.as_ref()?.device_ns;
        let device = self.global(device_ns);
        Some(match self.stamps {
            StampMode::Record => reading.arrival,
            StampMode::Header => device,
            StampMode::Clock => self.stamper.stamp_ns(device.0, reading.arrival),
        })
    }

    fn encode(&mut self, meta: &Meta, out: &mut [u8]) -> Result<usize, DriverError> {
        let item = self.pending.as_ref().ok_or_else(|| DriverError::NoReading(ENTRY.name.into()))?;
        Ok(item.data.encode(meta, out)?)
    }
}

impl Drop for BagDriver {
    fn drop(&mut self) {
        // Closing the queue ends the conversion thread at its next message.
        self.rx = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
