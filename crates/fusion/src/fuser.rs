//! [`Fuser`]: local synchronization of one range stream with one or more pose streams.
//!
//! The fuser is fed decoded messages in any order and from any coupling pattern (a sync
//! reader's callback, a fifo reader's loop, a latest reader polled now and then, a file replay)
//! through [`Fuser::push_range`], [`Fuser::push_pose`] or [`Fuser::push_message`], and is
//! polled for [`FusedFrame`]s with [`Fuser::poll`]. It owns no thread and does no I/O.
//!
//! # Waiting instead of failing
//! A range frame whose stamp is after the newest pose sample cannot be interpolated yet: the
//! sample after it is still on its way (pose sensors and range sensors have different
//! latencies). This is the "lookup would require extrapolation into the future" failure of ROS
//! tf2; here the frame *waits* in a bounded queue and is fused as soon as a pose sample after its
//! stamp arrives. The wait is bounded on the global clock: the fuser's *watermark* is the newest
//! stamp it has seen on any stream (or given to [`Fuser::advance`]), and a frame whose stamp is
//! more than [`FuserConfig::max_delay_ns`] behind the watermark is decided without waiting any
//! longer. Every frame that is not fused is counted under its [`DropReason`]. A frame older than
//! every retained sample is decided at once ([`DropReason::PoseTooOld`]): one pose stream
//! delivers in stamp order, so no earlier sample is still on its way.
//!
//! # Several pose sensors
//! [`FuserConfig::pose_sources`] lists the pose sensors in order of preference (a tracker, then
//! a robot), each with its own `local_T_sensor`. A frame is fused with the first source that can
//! give a pose at its stamp. While a preferred source is live (its newest sample is within
//! [`FuserConfig::silence_ns`] of the watermark) and merely not there yet, the frame waits for it;
//! a silent source is skipped, so the next one takes over at once, and the preferred one takes
//! back over when its samples come again.

use std::collections::VecDeque;

use syncscan_core::wire::{Header, Message, Meta};
use syncscan_core::PointBatch;
use syncscan_core::{range, Pose, PoseSample, RangeImage, RangeImageView, RangeModel, Stamp};

use crate::error::ConfigError;
use crate::track::{Lookup, LookupError, PoseTrack, PushOutcome, TrackConfig};

/// One pose sensor that can place the range sensor in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct PoseSource {
    /// The pose sensor's id (the wire header's `sensor_id` of its pose messages).
    pub sensor_id: u32,
    /// The calibrated transform from the range sensor frame to this pose sensor's local frame.
    pub local_t_sensor: Pose,
    /// Bounds and interpolation of this source's track.
    pub track: TrackConfig,
}

/// Configuration of a [`Fuser`], validated by [`Fuser::new`].
#[derive(Clone, Debug, PartialEq)]
pub struct FuserConfig {
    /// The range sensor's id; range images of other sensors are ignored by
    /// [`Fuser::push_message`].
    pub range_sensor: u32,
    /// How the range sensor's cells map to rays.
    pub model: RangeModel,
    /// Pose sensors in order of preference; at least one.
    pub pose_sources: Vec<PoseSource>,
    /// How far (ns) a frame's stamp may fall behind the watermark while it waits for poses.
    pub max_delay_ns: i64,
    /// A source whose newest sample is further (ns) behind the watermark is silent and skipped.
    pub silence_ns: i64,
    /// At most this many frames wait; a frame beyond it is dropped ([`DropReason::QueueFull`]).
    pub max_pending: usize,
}

impl FuserConfig {
    /// One pose source with default track bounds, 200 ms maximum delay and silence threshold,
    /// and up to 64 waiting frames.
    pub fn new(range_sensor: u32, model: RangeModel, pose_sensor: u32, local_t_sensor: Pose) -> Self {
        FuserConfig {
            range_sensor,
            model,
            pose_sources: vec![PoseSource {
                sensor_id: pose_sensor,
                local_t_sensor,
                track: TrackConfig::default(),
            }],
            max_delay_ns: 200_000_000,
            silence_ns: 200_000_000,
            max_pending: 64,
        }
    }
}

/// Why a range frame was not fused.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[non_exhaustive]
pub enum DropReason {
    /// Every source's retained history starts after the frame's stamp.
    PoseTooOld,
    /// The samples that bracket the frame are further apart than the track's maximum gap.
    PoseGap,
    /// The frame waited [`FuserConfig::max_delay_ns`] and no pose sample after it came.
    PoseTimeout,
    /// No source had any pose sample by the time the frame's wait ended.
    NoPose,
    /// [`FuserConfig::max_pending`] frames were already waiting.
    QueueFull,
    /// The image does not fit the range model (grid size of a ray table).
    BadImage,
    /// The frame was still waiting when [`Fuser::finish`] was called.
    EndOfStream,
}

impl DropReason {
    /// Every reason, in a fixed order.
    pub const ALL: [DropReason; 7] = [
        DropReason::PoseTooOld,
        DropReason::PoseGap,
        DropReason::PoseTimeout,
        DropReason::NoPose,
        DropReason::QueueFull,
        DropReason::BadImage,
        DropReason::EndOfStream,
    ];

    /// The snake-case name used in JSON reports.
    pub const fn name(self) -> &'static str {
        match self {
            DropReason::PoseTooOld => "pose_too_old",
            DropReason::PoseGap => "pose_gap",
            DropReason::PoseTimeout => "pose_timeout",
            DropReason::NoPose => "no_pose",
            DropReason::QueueFull => "queue_full",
            DropReason::BadImage => "bad_image",
            DropReason::EndOfStream => "end_of_stream",
        }
    }

    fn index(self) -> usize {
        DropReason::ALL.iter().position(|r| *r == self).unwrap_or(0)
    }
}

/// Counters of a [`Fuser`].
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FuserStats {
    /// Range frames received.
    pub received: u64,
    /// Frames fused.
    pub fused: u64,
    /// Frames that could not be fused on arrival and waited (fused or dropped later).
    pub waited: u64,
    /// Frames fused with a source other than the most preferred one.
    pub fell_back: u64,
    /// Pose samples stored in a track.
    pub poses_stored: u64,
    /// Pose samples not stored (low quality, too old for the track, unknown sensor).
    pub poses_ignored: u64,
    dropped: [u64; DropReason::ALL.len()],
}

impl FuserStats {
    /// Frames dropped for `reason`.
    pub fn dropped(&self, reason: DropReason) -> u64 {
        self.dropped[reason.index()]
    }

    /// Frames dropped for any reason.
    pub fn dropped_total(&self) -> u64 {
        self.dropped.iter().sum()
    }

    /// The non-zero drop counts, in [`DropReason::ALL`] order.
    pub fn drops(&self) -> impl Iterator<Item = (DropReason, u64)> + '_ {
        DropReason::ALL
            .iter()
            .map(|r| (*r, self.dropped(*r)))
            .filter(|(_, n)| *n > 0)
    }
}

/// A range frame placed in the world.
#[derive(Clone, Debug, PartialEq)]
pub struct FusedFrame {
    /// The range sensor.
    pub sensor_id: u32,
    /// The range message's sequence number.
    pub sequence: u64,
    /// The acquisition stamp of the range frame (and of the pose).
    pub stamp: Stamp,
    /// The range image.
    pub image: RangeImage,
    /// The pose sensor whose track gave the pose.
    pub pose_sensor: u32,
    /// Whether that was not the most preferred source.
    pub fell_back: bool,
    /// How the pose was looked up (method and the bracketing samples).
    pub lookup: Lookup,
    /// `world_T_local` of the pose sensor at `stamp`.
    pub world_t_local: Pose,
    /// `world_T_sensor = world_T_local * local_T_sensor` at `stamp`.
    pub world_t_sensor: Pose,
    /// The valid cells as world points, row-major, with the sensor origin in the world.
    pub points: PointBatch,
}

/// What [`Fuser::push_message`] did with a message.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum Routed {
    /// A range frame of the configured range sensor.
    Range,
    /// A pose sample of a configured pose source, with what its track did.
    Pose(PushOutcome),
    /// Not for this fuser (another sensor or another message type).
    Ignored,
}

struct Pending {
    meta: Meta,
    image: RangeImage,
}

enum Decision {
    Fuse(usize, Lookup),
    Wait,
    Drop(DropReason),
}

/// Fuses one range stream with one or more pose streams; see the [module docs](self).
pub struct Fuser {
    config: FuserConfig,
    tracks: Vec<PoseTrack>,
    pending: VecDeque<Pending>,
    ready: VecDeque<FusedFrame>,
    watermark: Stamp,
    stats: FuserStats,
    /// Buffers of frames given back by [`Fuser::recycle`], reused by the next fused frames.
    spare_points: Vec<Vec<[f32; 3]>>,
    spare_images: Vec<RangeImage>,
}

impl std::fmt::Debug for Fuser {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fuser")
            .field("config", &self.config)
            .field("pending", &self.pending.len())
            .field("ready", &self.ready.len())
            .field("watermark", &self.watermark)
            .field("stats", &self.stats)
            .finish()
    }
}

impl Fuser {
    /// A fuser for `config`, validated here so that the hot path fails only for runtime reasons.
    pub fn new(config: FuserConfig) -> Result<Fuser, ConfigError> {
        if config.pose_sources.is_empty() {
            return Err(ConfigError::NoPoseSource);
        }
        for (k, s) in config.pose_sources.iter().enumerate() {
            if config.pose_sources[..k].iter().any(|o| o.sensor_id == s.sensor_id) {
                return Err(ConfigError::DuplicatePoseSource { sensor_id: s.sensor_id });
            }
        }
        for (what, v) in [
            ("fuser max_delay_ns", config.max_delay_ns),
            ("fuser silence_ns", config.silence_ns),
            ("fuser max_pending", config.max_pending as i64),
        ] {
            if v <= 0 {
                return Err(ConfigError::NotPositive { what, value: v as f64 });
            }
        }
        // A 1 x 1 grid checks the parameters of compact models; a ray table's size is checked
        // per frame (a mismatch is DropReason::BadImage).
        if !matches!(config.model, RangeModel::RayTable(_)) {
            config.model.validate(1, 1)?;
        }
        let tracks = config
            .pose_sources
            .iter()
            .map(|s| PoseTrack::new(s.sensor_id, s.track))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Fuser {
            config,
            tracks,
            pending: VecDeque::new(),
            ready: VecDeque::new(),
            watermark: Stamp::MIN,
            stats: FuserStats::default(),
            spare_points: Vec::new(),
            spare_images: Vec::new(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FuserConfig {
        &self.config
    }

    /// The counters so far.
    pub fn stats(&self) -> &FuserStats {
        &self.stats
    }

    /// The track of pose sensor `sensor_id`, if it is a source.
    pub fn track(&self, sensor_id: u32) -> Option<&PoseTrack> {
        self.tracks.iter().find(|t| t.sensor_id() == sensor_id)
    }

    /// The newest stamp seen on any stream or given to [`advance`](Self::advance).
    pub fn watermark(&self) -> Stamp {
        self.watermark
    }

    /// Frames waiting for poses.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Adds a pose sample to its source's track and fuses the frames it unblocks.
    pub fn push_pose(&mut self, sample: PoseSample) -> PushOutcome {
        let outcome = match self.tracks.iter_mut().find(|t| t.sensor_id() == sample.sensor_id) {
            Some(track) => track.push(sample),
            None => PushOutcome::OtherSensor,
        };
        if matches!(outcome, PushOutcome::Stored | PushOutcome::Replaced) {
            self.stats.poses_stored += 1;
        } else {
            self.stats.poses_ignored += 1;
        }
        self.watermark = self.watermark.max(sample.stamp);
        self.resolve();
        outcome
    }

    /// Adds a range frame. It is fused at once if the poses around its stamp are there, and
    /// otherwise waits (bounded) for them. The image is copied only when it is kept.
    pub fn push_range(&mut self, meta: &Meta, image: RangeImageView<'_>) {
        self.stats.received += 1;
        self.watermark = self.watermark.max(meta.stamp);
        // Frames that waited long enough are decided first, so the queue has room.
        self.resolve();
        match self.decide(meta.stamp) {
            Decision::Fuse(k, lookup) => self.fuse(meta, image, k, lookup),
            Decision::Drop(reason) => self.drop_frame(reason),
            Decision::Wait => {
                if self.pending.len() >= self.config.max_pending {
                    self.drop_frame(DropReason::QueueFull);
                } else {
                    self.stats.waited += 1;
                    let at = self.pending.partition_point(|p| p.meta.stamp <= meta.stamp);
                    self.pending.insert(
                        at,
                        Pending {
                            meta: *meta,
                            image: image.to_owned(),
                        },
                    );
                }
            }
        }
    }

    /// Routes a decoded wire message: range images of the range sensor to
    /// [`push_range`](Self::push_range), poses of a pose source to [`push_pose`](Self::push_pose).
    pub fn push_message(&mut self, header: &Header, msg: &Message<'_>) -> Routed {
        match msg {
            Message::RangeImage(view) if header.meta.sensor_id == self.config.range_sensor => {
                self.push_range(&header.meta, *view);
                Routed::Range
            }
            Message::Pose(p) if self.track(header.meta.sensor_id).is_some() => {
                Routed::Pose(self.push_pose(PoseSample::from_message(header, p)))
            }
            _ => Routed::Ignored,
        }
    }

    /// Moves the watermark to `now` (global clock) without data, e.g. from a timer, so that
    /// frames stop waiting for a stream that went silent.
    pub fn advance(&mut self, now: Stamp) {
        self.watermark = self.watermark.max(now);
        self.resolve();
    }

    /// The next fused frame, oldest decision first.
    pub fn poll(&mut self) -> Option<FusedFrame> {
        self.ready.pop_front()
    }

    /// Gives a consumed frame's buffers back, so that the next frames are fused without
    /// allocating (a steady-state consumer loop: `poll`, use, `recycle`).
    pub fn recycle(&mut self, frame: FusedFrame) {
        if self.spare_points.len() < 4 {
            self.spare_points.push(frame.points.points);
        }
        if self.spare_images.len() < 4 {
            self.spare_images.push(frame.image);
        }
    }

    /// Ends the streams: every waiting frame is decided now, fused if its poses are there and
    /// counted as [`DropReason::EndOfStream`] if it would still have to wait.
    pub fn finish(&mut self) {
        while let Some(p) = self.pending.pop_front() {
            match self.decide_final(p.meta.stamp) {
                Decision::Fuse(k, lookup) => self.fuse(&p.meta, p.image.view(), k, lookup),
                Decision::Drop(DropReason::PoseTimeout) => self.drop_frame(DropReason::EndOfStream),
                Decision::Drop(r) => self.drop_frame(r),
                Decision::Wait => self.drop_frame(DropReason::EndOfStream),
            }
        }
    }

    fn drop_frame(&mut self, reason: DropReason) {
        self.stats.dropped[reason.index()] += 1;
    }

    /// Decides the waiting frames that can be decided now.
    fn resolve(&mut self) {
        let mut k = 0;
        while k < self.pending.len() {
            let stamp = self.pending[k].meta.stamp;
            match self.decide(stamp) {
                Decision::Wait => k += 1,
                decision => {
                    let Some(p) = self.pending.remove(k) else { break };
                    match decision {
                        Decision::Fuse(s, lookup) => self.fuse(&p.meta, p.image.view(), s, lookup),
                        Decision::Drop(r) => self.drop_frame(r),
                        Decision::Wait => {}
                    }
                }
            }
        }
    }

    fn expired(&self, stamp: Stamp) -> bool {
        self.watermark.since(stamp) > self.config.max_delay_ns
    }

    /// The decision for a frame at `stamp` now: fuse with the first source that can, wait while
    /// a preferred live source has not reached the stamp yet, else drop.
    fn decide(&self, stamp: Stamp) -> Decision {
        if self.expired(stamp) {
            return self.decide_final(stamp);
        }
        for (k, track) in self.tracks.iter().enumerate() {
            match track.lookup(stamp) {
                Ok(l) => return Decision::Fuse(k, l),
                Err(LookupError::NotYetAvailable { newest, .. }) => {
                    if self.watermark.since(newest) <= self.config.silence_ns {
                        return Decision::Wait;
                    }
                }
                Err(_) => {}
            }
        }
        // No live source can reach the stamp now; a silent one may still come back within the
        // delay.
        if self.tracks.iter().any(|t| {
            matches!(
                t.lookup(stamp),
                Err(LookupError::NotYetAvailable { .. } | LookupError::Empty { .. })
            )
        }) {
            return Decision::Wait;
        }
        self.decide_final(stamp)
    }

    /// The decision for a frame that may not wait any longer.
    fn decide_final(&self, stamp: Stamp) -> Decision {
        let mut reason = None;
        for (k, track) in self.tracks.iter().enumerate() {
            match track.lookup(stamp) {
                Ok(l) => return Decision::Fuse(k, l),
                Err(e) => {
                    let r = match e {
                        LookupError::Empty { .. } => DropReason::NoPose,
                        LookupError::TooOld { .. } => DropReason::PoseTooOld,
                        LookupError::GapTooLarge { .. } => DropReason::PoseGap,
                        _ => DropReason::PoseTimeout,
                    };
                    // The most preferred source's reason is the one reported.
                    reason.get_or_insert(r);
                }
            }
        }
        Decision::Drop(reason.unwrap_or(DropReason::NoPose))
    }

    fn fuse(&mut self, meta: &Meta, image: RangeImageView<'_>, source: usize, lookup: Lookup) {
        let cells = image.data().len();
        let world_t_sensor = lookup.pose.compose(&self.config.pose_sources[source].local_t_sensor);
        let mut points = self.spare_points.pop().unwrap_or_default();
        points.resize(cells, [0.0; 3]);
        let n = match range::map_to_world(&self.config.model, image, &world_t_sensor, &mut points) {
            Ok(n) => n,
            Err(_) => return self.drop_frame(DropReason::BadImage),
        };
        points.truncate(n);
        let owned = match self.spare_images.pop() {
            Some(mut img) if img.nu() == image.nu() && img.nv() == image.nv() => {
                img.data_mut().copy_from_slice(image.data());
                img
            }
            _ => image.to_owned(),
        };
        let t = world_t_sensor.translation();
        self.stats.fused += 1;
        if source > 0 {
            self.stats.fell_back += 1;
        }
        self.ready.push_back(FusedFrame {
            sensor_id: meta.sensor_id,
            sequence: meta.sequence,
            stamp: meta.stamp,
            image: owned,
            pose_sensor: self.tracks[source].sensor_id(),
            fell_back: source > 0,
            lookup,
            world_t_local: lookup.pose,
            world_t_sensor,
            points: PointBatch {
                origin: [t.x, t.y, t.z],
                points,
                intensity: Vec::new(),
            },
        });
    }
}

/// A source of decoded messages: anything a [`Fuser`] can be pumped from (a Multi-Buffer
/// reader, a recording, a network channel). It calls `sink` for each message available now
/// and returns how many it delivered; the message may borrow from a lease that ends when
/// `sink` returns, which is why this is a callback and not an iterator.
pub trait MessageSource {
    /// Why the source cannot deliver.
    type Error;
    /// Delivers every message available now, without blocking.
    fn drain(&mut self, sink: &mut dyn FnMut(&Header, &Message<'_>)) -> Result<usize, Self::Error>;
}

impl Fuser {
    /// Feeds every message `source` has now into the fuser; returns how many were delivered.
    pub fn pump<S: MessageSource>(&mut self, source: &mut S) -> Result<usize, S::Error> {
        source.drain(&mut |h, m| {
            self.push_message(h, m);
        })
    }
}

/// A process-local [`MessageSource`]: encoded messages in a queue (tests, replay, a channel
/// from another thread). Messages that fail to decode are counted and skipped.
#[derive(Debug, Default)]
pub struct LocalSource {
    queue: VecDeque<syncscan_core::wire::AlignedBuf>,
    undecodable: u64,
}

impl LocalSource {
    /// An empty source.
    pub fn new() -> Self {
        LocalSource::default()
    }

    /// Queues one encoded message.
    pub fn push(&mut self, buf: syncscan_core::wire::AlignedBuf) {
        self.queue.push_back(buf);
    }

    /// Messages skipped because they did not decode.
    pub fn undecodable(&self) -> u64 {
        self.undecodable
    }
}

impl MessageSource for LocalSource {
    type Error = std::convert::Infallible;
    fn drain(&mut self, sink: &mut dyn FnMut(&Header, &Message<'_>)) -> Result<usize, Self::Error> {
        let mut n = 0;
        while let Some(buf) = self.queue.pop_front() {
            match syncscan_core::wire::decode(buf.as_slice()) {
                Ok((h, m)) => {
                    sink(&h, &m);
                    n += 1;
                }
                Err(_) => self.undecodable += 1,
            }
        }
        Ok(n)
    }
}

#[cfg(test)]
mod tests;
