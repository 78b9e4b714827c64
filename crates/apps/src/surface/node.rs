//! [`SurfaceNode`]: the reconstruction as its own process on Multi-Buffers, as the seed
//! prescribes for VIII-A (its Fig. 10).
//!
//! - **Range data in, fifo pattern**: fused frames (`PointBatch` wire messages: world points
//!   plus the sensor origin, what the fusion stage publishes) are read with a
//!   [`FifoReader`], so nothing is lost while meshing is slow; losses beyond the reader's spill
//!   bound are counted ([`NodeStats::dropped`]), never silent.
//! - **Camera in, latest pattern**: camera images (`Image` messages) are read with a
//!   [`LatestReader`], skipping images when the node is busy, and at most one every
//!   [`SurfaceNodeConfig::color_interval`]. An image's pose comes from a
//!   [`CameraPoses`] lookup by stamp (local synchronization is the fusion stage's job).
//! - **Mesh out, deltas, fifo pattern**: every [`SurfaceNodeConfig::publish_interval`] (after
//!   an integration step) the node re-meshes the changed blocks and publishes each chunk whose
//!   mesh changed as one `MeshChunk` wire message (its complete triangles, or a removal) on a
//!   [`Writer`]; stamp = the newest range stamp integrated. Consumers read them with a
//!   [`FifoReader`] into a [`ChunkModel`]. The cost of a publication follows what changed, and
//!   every entry is bounded by one chunk ([`max_chunk_message`]), so no model is too large.
//! - **Late joiners**: besides the deltas, the node re-sends the chunks of the whole model in
//!   key order, [`SurfaceNodeConfig::refresh_per_second`] chunks per second (flag `refresh`):
//!   a consumer that attaches late holds the complete model after one cycle
//!   (`chunks / refresh_per_second` seconds), plus the deltas since it attached.
//! - **Colour-only changes** (a camera image recolours every visible chunk) are sent at most
//!   every [`SurfaceNodeConfig::recolor_interval`] per chunk, geometry changes at once.
//! - **Backpressure**: deltas are loaned with [`Writer::loan_lossless`]: when a fifo reader
//!   (the recorder) is half a ring behind, the node keeps the changed chunks pending (one entry
//!   per chunk however often it changes) and sends them at the next turn, instead of
//!   overwriting entries the reader has not taken.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{CameraModel, Pose, Stamp, SyncKind};
use syncscan_shm::{FifoOptions, FifoReader, LatestReader, LoanError, ReaderOptions, Writer, WriterOptions};

use super::hist::Histogram;
use super::mesh::{ChunkKey, ChunkModel, MAX_CHUNK_TRIANGLES, MAX_CHUNK_VERTICES};
use super::recon::{Reconstructor, ReconstructorConfig};

/// Frames kept waiting for a publication at most (see [`SurfaceNode::take_delivered`]).
const MAX_AWAITING: usize = 100_000;

/// The encoded length of the largest possible chunk message: the least slot capacity of the
/// mesh buffer.
pub fn max_chunk_message() -> usize {
    (wire::HEADER_LEN + wire::mesh_chunk::payload_len(MAX_CHUNK_VERTICES, MAX_CHUNK_TRIANGLES)).next_multiple_of(8)
}

/// Why the node failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NodeError {
    /// The configuration is unusable.
    #[error("configuration: {0}")]
    Config(#[from] super::error::ConfigError),
    /// A reader could not attach.
    #[error("opening reader on {topic}: {source}")]
    Reader {
        /// The topic.
        topic: String,
        /// Why.
        #[source]
        source: syncscan_shm::ReaderOpenError,
    },
    /// The mesh buffer could not be created.
    #[error("creating mesh buffer {topic}: {source}")]
    Writer {
        /// The topic.
        topic: String,
        /// Why.
        #[source]
        source: syncscan_shm::WriterOpenError,
    },
    /// Reading an input failed (the writer closed or died, or the segment is corrupt).
    #[error("reading {topic}: {source}")]
    Recv {
        /// The topic.
        topic: String,
        /// Why.
        #[source]
        source: syncscan_shm::RecvError,
    },
    /// Publishing the mesh failed.
    #[error("publishing the mesh: {0}")]
    Publish(String),
}

/// Poses of the camera by acquisition stamp (`world_T_camera`), e.g. a fusion pose track.
pub trait CameraPoses {
    /// The camera's pose at `stamp`, if known.
    fn pose_at(&self, stamp: Stamp) -> Option<Pose>;
}

impl<F: Fn(Stamp) -> Option<Pose>> CameraPoses for F {
    fn pose_at(&self, stamp: Stamp) -> Option<Pose> {
        self(stamp)
    }
}

/// Where the node reads and writes, and how often it publishes.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfaceNodeConfig {
    /// Topic of the fused range frames (`PointBatch` messages).
    pub points_topic: String,
    /// Topic of the camera images, if any.
    pub camera_topic: Option<String>,
    /// Topic of the mesh deltas (`MeshChunk` messages).
    pub mesh_topic: String,
    /// Slot capacity of the mesh buffer, bytes; raised to [`max_chunk_message`] if smaller.
    pub mesh_capacity: usize,
    /// Slots of the mesh buffer.
    pub mesh_slots: u32,
    /// Least time between two mesh publications.
    pub publish_interval: Duration,
    /// Unchanged chunks re-sent per second for late joiners (0: none).
    pub refresh_per_second: f64,
    /// Least time from a chunk's colour-only change to its delta (coalesces recolouring); also
    /// the least time between two re-meshings of colour-only changes.
    pub recolor_interval: Duration,
    /// Least time between two camera images integrated (images in between are skipped: a
    /// voxel's colour is the running mean of its last 16 observations, so 4 images a second
    /// colour as well as 10 at less than half the cost).
    pub color_interval: Duration,
    /// The reconstruction.
    pub recon: ReconstructorConfig,
}

impl SurfaceNodeConfig {
    /// Topics `<prefix>.points`, `<prefix>.mesh` (no camera), slots of one chunk, 16 of them,
    /// 50 ms between publications, 20 chunks re-sent per second.
    pub fn new(prefix: &str, voxel_size: f32) -> SurfaceNodeConfig {
        SurfaceNodeConfig {
            points_topic: format!("{prefix}.points"),
            camera_topic: None,
            mesh_topic: format!("{prefix}.mesh"),
            mesh_capacity: max_chunk_message(),
            mesh_slots: 16,
            publish_interval: Duration::from_millis(50),
            refresh_per_second: 20.0,
            recolor_interval: Duration::from_secs(1),
            color_interval: Duration::from_millis(250),
            recon: ReconstructorConfig::new(voxel_size),
        }
    }
}

/// Counters of a node.
#[derive(Copy, Clone, Debug, Default, PartialEq)]
pub struct NodeStats {
    /// Range frames integrated.
    pub frames: u64,
    /// Entries that were not `PointBatch` messages or failed to decode (skipped).
    pub skipped: u64,
    /// Entries the fifo reader lost beyond its spill bound.
    pub dropped: u64,
    /// Measurements farther than the reconstruction's range limit (`depth_max`), not
    /// integrated; the node warns once when most of a frame is.
    pub beyond_range: u64,
    /// Blocks not allocated because the model held
    /// [`TsdfConfig::max_blocks`](super::TsdfConfig::max_blocks) (their measurements were not
    /// integrated; the node warns once).
    pub blocks_refused: u64,
    /// Camera images integrated.
    pub images: u64,
    /// Publications (turns that sent at least one delta).
    pub published: u64,
    /// Delta entries sent (changes, removals and refreshes).
    pub deltas: u64,
    /// Of [`deltas`](Self::deltas): removals of chunks that lost their surface.
    pub removals: u64,
    /// Of [`deltas`](Self::deltas): re-sends of unchanged chunks for late joiners.
    pub refreshes: u64,
    /// Bytes of all delta entries.
    pub delta_bytes: u64,
    /// Chunks too large for a slot (not published; 0 by construction of the capacity).
    pub too_large: u64,
    /// Turns that left chunks pending because a fifo reader was behind.
    pub backpressure: u64,
    /// Changed chunks not yet published.
    pub pending: usize,
    /// Chunks with a surface.
    pub chunks: usize,
    /// Stamp of the newest range frame in the last publication.
    pub published_stamp: Option<Stamp>,
    /// Triangles of the current mesh.
    pub triangles: usize,
}

enum Sent {
    Ok,
    Behind,
}

/// The surface reconstruction process; see the [module docs](self).
pub struct SurfaceNode {
    cfg: SurfaceNodeConfig,
    rec: Reconstructor,
    points: FifoReader,
    camera: Option<(LatestReader, CameraModel, Box<dyn CameraPoses + Send>)>,
    last_image_seq: Option<u64>,
    mesh: Writer,
    last_publish: Option<Instant>,
    /// When colour-only changes were last re-meshed.
    last_recolor: Option<Instant>,
    /// When the last camera image was integrated.
    last_color: Option<Instant>,
    newest_stamp: Option<Stamp>,
    dirty: bool,
    stats: NodeStats,
    seq: u64,
    pending: BTreeSet<ChunkKey>,
    /// Chunks whose colours changed, with the time of the first change not yet sent.
    recolored: std::collections::BTreeMap<ChunkKey, Instant>,
    refresh_cursor: Option<ChunkKey>,
    refresh_budget: f64,
    /// Sensor ids and stamps of range frames integrated since the last mesh update.
    integrated: Vec<(u32, Stamp)>,
    /// Frames integrated and re-meshed, waiting for the next delta.
    awaiting: Vec<(u32, Stamp)>,
    /// Frames whose first delta has been published (drained by the caller).
    delivered: Vec<(u32, Stamp)>,
    delta_sizes: Histogram,
    /// Whether the node warned that most of a frame was beyond the range limit.
    warned_range: bool,
}

impl std::fmt::Debug for SurfaceNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SurfaceNode")
            .field("cfg", &self.cfg)
            .field("stats", &self.stats)
            .finish_non_exhaustive()
    }
}

impl SurfaceNode {
    /// Creates the mesh buffer and attaches to the range topic (its writer must exist, see
    /// [`syncscan_shm::wait_for_segment`]).
    pub fn open(cfg: SurfaceNodeConfig) -> Result<SurfaceNode, NodeError> {
        let rec = Reconstructor::new(cfg.recon.clone())?;
        if !(cfg.refresh_per_second.is_finite() && cfg.refresh_per_second >= 0.0) {
            return Err(NodeError::Publish(format!(
                "refresh_per_second {} must be finite and not negative",
                cfg.refresh_per_second
            )));
        }
        let mesh = WriterOptions::new(&cfg.mesh_topic)
            .slots(cfg.mesh_slots.max(2))
            .capacity(cfg.mesh_capacity.max(max_chunk_message()))
            .create()
            .map_err(|source| NodeError::Writer {
                topic: cfg.mesh_topic.clone(),
                source,
            })?;
        let points =
            FifoReader::open(&cfg.points_topic, FifoOptions::default()).map_err(|source| NodeError::Reader {
                topic: cfg.points_topic.clone(),
                source,
            })?;
        Ok(SurfaceNode {
            cfg,
            rec,
            points,
            camera: None,
            last_image_seq: None,
            mesh,
            last_publish: None,
            last_recolor: None,
            last_color: None,
            newest_stamp: None,
            dirty: false,
            warned_range: false,
            stats: NodeStats::default(),
            seq: 0,
            pending: BTreeSet::new(),
            recolored: std::collections::BTreeMap::new(),
            refresh_cursor: None,
            refresh_budget: 0.0,
            integrated: Vec::new(),
            awaiting: Vec::new(),
            delivered: Vec::new(),
            delta_sizes: Histogram::new(),
        })
    }

    /// Attaches to the camera topic of the configuration, with the camera's intrinsics and a
    /// pose lookup.
    pub fn with_camera(
        mut self,
        camera: CameraModel,
        poses: Box<dyn CameraPoses + Send>,
    ) -> Result<SurfaceNode, NodeError> {
        let Some(topic) = self.cfg.camera_topic.clone() else {
            return Ok(self);
        };
        let reader = LatestReader::open(&topic, ReaderOptions::default())
            .map_err(|source| NodeError::Reader { topic, source })?;
        self.camera = Some((reader, camera, poses));
        Ok(self)
    }

    /// The reconstruction.
    pub fn reconstructor(&self) -> &Reconstructor {
        &self.rec
    }

    /// Replaces the model before the first step (a checkpoint restored after a restart, see
    /// [`super::checkpoint`]): its first publication sends every chunk of it.
    pub fn restore(&mut self, rec: Reconstructor) {
        self.rec = rec;
    }

    /// The counters.
    pub fn stats(&self) -> NodeStats {
        NodeStats {
            dropped: self.points.dropped(),
            pending: self.pending.len(),
            chunks: self.rec.mesh_cache().chunk_count(),
            triangles: self.rec.mesh_cache().triangle_count(),
            ..self.stats
        }
    }

    /// The sizes of the delta entries sent, bytes.
    pub fn delta_sizes(&self) -> &Histogram {
        &self.delta_sizes
    }

    /// The sensor ids and acquisition stamps of the range frames for which a delta was
    /// published since the last call, the first after their integration (for the mesh lag:
    /// publication time minus stamp). A frame whose changes the grid held back below
    /// [`TsdfConfig::remesh_drift_voxels`](super::TsdfConfig::remesh_drift_voxels) (or that
    /// changed nothing) counts at that publication too: the mesh holds it within the bound.
    pub fn take_delivered(&mut self) -> Vec<(u32, Stamp)> {
        std::mem::take(&mut self.delivered)
    }

    /// One turn of the loop: waits up to `timeout` for range data, integrates the range frames
    /// available (for at most the publication interval, at least one frame: a node that is
    /// behind still publishes its mesh and sees a stop, and the rest stays queued in its fifo
    /// reader), the newest camera image if it is new, and publishes the changed chunks if the
    /// interval has passed and the model changed (and re-sends some unchanged ones). Returns
    /// whether a delta was published.
    pub fn step(&mut self, timeout: Duration) -> Result<bool, NodeError> {
        let recv = |topic: &str, source| NodeError::Recv {
            topic: topic.to_string(),
            source,
        };
        let mut entry = self
            .points
            .next_timeout(timeout)
            .map_err(|e| recv(&self.cfg.points_topic, e))?;
        let started = Instant::now();
        let budget = self.cfg.publish_interval.max(Duration::from_millis(20));
        while let Some(e) = entry {
            self.integrate_entry(e.bytes());
            if started.elapsed() >= budget {
                break;
            }
            entry = self.points.try_next().map_err(|e| recv(&self.cfg.points_topic, e))?;
        }
        let color_due = self.last_color.is_none_or(|t| t.elapsed() >= self.cfg.color_interval);
        if let (true, Some((reader, cam, poses))) = (color_due, &mut self.camera) {
            let topic = self.cfg.camera_topic.as_deref().unwrap_or("");
            if let Some(lease) = reader.latest().map_err(|e| recv(topic, e))? {
                if self.last_image_seq != Some(lease.seq()) {
                    self.last_image_seq = Some(lease.seq());
                    let aligned = wire::AlignedBuf::from_bytes(lease.bytes());
                    if let Ok((h, Message::Image(img))) = wire::decode(aligned.as_slice()) {
                        if let Some(pose) = poses.pose_at(h.meta.stamp) {
                            if self.rec.integrate_camera(img, cam, &pose).is_ok() {
                                self.last_color = Some(Instant::now());
                                self.stats.images += 1;
                                self.dirty = true;
                            }
                        }
                    }
                }
            }
        }
        let due = self
            .last_publish
            .is_none_or(|t| t.elapsed() >= self.cfg.publish_interval);
        if due
            && (self.dirty
                || !self.pending.is_empty()
                || self.rec.colors_pending()
                || self.cfg.refresh_per_second > 0.0)
        {
            return self.publish();
        }
        Ok(false)
    }

    fn integrate_entry(&mut self, bytes: &[u8]) {
        // Spilled entries live in private memory that need not be 8-byte aligned.
        let owned;
        let bytes = if bytes.as_ptr().align_offset(wire::ALIGN) == 0 {
            bytes
        } else {
            owned = wire::AlignedBuf::from_bytes(bytes);
            owned.as_slice()
        };
        match wire::decode(bytes) {
            Ok((h, Message::PointBatch(batch))) => {
                let s = self.rec.integrate_points(batch);
                self.stats.beyond_range += s.beyond_range as u64;
                if s.blocks_refused > 0 && self.stats.blocks_refused == 0 {
                    tracing::warn!(
                        max_blocks = self.cfg.recon.tsdf.max_blocks,
                        "the model reached its block limit: measurements needing new blocks are not integrated"
                    );
                }
                self.stats.blocks_refused += s.blocks_refused as u64;
                if s.beyond_range > s.points_used && !self.warned_range {
                    self.warned_range = true;
                    tracing::warn!(
                        beyond = s.beyond_range,
                        used = s.points_used,
                        max_range_m = self.cfg.recon.tsdf.depth_max,
                        "most measurements of a frame are beyond the surface node's range limit and not integrated (raise [[apps]] max_range_m)"
                    );
                }
                self.stats.frames += 1;
                self.newest_stamp = Some(self.newest_stamp.map_or(h.meta.stamp, |s| s.max(h.meta.stamp)));
                self.integrated.push((h.meta.sensor_id, h.meta.stamp));
                self.dirty = true;
            }
            _ => self.stats.skipped += 1,
        }
    }

    /// Re-meshes the changed blocks and publishes the changed chunks now (those a lagging fifo
    /// reader has no room for stay pending), then re-sends unchanged chunks as the refresh rate
    /// allows. Returns whether a delta was published.
    pub fn publish(&mut self) -> Result<bool, NodeError> {
        let now = Instant::now();
        let dt = self.last_publish.map_or(0.0, |t| now.duration_since(t).as_secs_f64());
        self.last_publish = Some(now);
        let mut remeshed = false;
        if self.dirty {
            self.dirty = false;
            self.rec.update_mesh_geometry();
            remeshed = true;
        }
        // Colour-only changes are re-meshed at most once per recolour interval: a camera image
        // recolours every block it sees, and re-meshing all of them at the camera's rate would
        // cost more than the geometry.
        let colors_due = self
            .last_recolor
            .is_none_or(|t| now.duration_since(t) >= self.cfg.recolor_interval);
        if colors_due && self.rec.colors_pending() {
            self.last_recolor = Some(now);
            self.rec.update_mesh_colors();
            remeshed = true;
        }
        if remeshed {
            let changed = self.rec.take_dirty_chunks();
            // Each frame waits for the next delta published after its integration, whether or
            // not its changes made one: a change held back below the drift bound (see
            // `TsdfConfig::remesh_drift_voxels`) is in the mesh only within that bound.
            self.awaiting.append(&mut self.integrated);
            if self.awaiting.len() > MAX_AWAITING {
                // Nothing published for that long (no change, no refresh): the oldest frames'
                // lag is not measured.
                let extra = self.awaiting.len() - MAX_AWAITING;
                self.awaiting.drain(..extra);
            }
            self.pending.extend(changed);
            for c in self.rec.take_recolored_chunks() {
                self.recolored.entry(c).or_insert(now);
            }
        }
        // Colour-only changes that waited long enough join the geometry changes.
        let interval = self.cfg.recolor_interval;
        let due: Vec<ChunkKey> = self
            .recolored
            .iter()
            .filter(|(_, t)| now.duration_since(**t) >= interval)
            .map(|(k, _)| *k)
            .collect();
        for c in due {
            self.recolored.remove(&c);
            self.pending.insert(c);
        }
        let mut sent_any = false;
        let mut behind = false;
        while let Some(c) = self.pending.pop_first() {
            match self.send(c, false)? {
                Sent::Ok => {
                    // The delta carries the current colours too.
                    self.recolored.remove(&c);
                    if !sent_any {
                        sent_any = true;
                        self.delivered.append(&mut self.awaiting);
                    }
                }
                Sent::Behind => {
                    self.pending.insert(c);
                    self.stats.backpressure += 1;
                    behind = true;
                    break;
                }
            }
        }
        // The rolling refresh, at a bounded rate (a budget that does not pile up while the
        // node is busy or a reader is behind).
        let rate = self.cfg.refresh_per_second;
        self.refresh_budget = (self.refresh_budget + dt * rate).min(rate.max(1.0));
        if !behind && self.refresh_budget >= 1.0 {
            let n = self.refresh_budget as usize;
            let keys = self.rec.mesh_cache().chunks_after(self.refresh_cursor, n);
            for c in keys {
                match self.send(c, true)? {
                    Sent::Ok => {
                        if !sent_any {
                            sent_any = true;
                            self.delivered.append(&mut self.awaiting);
                        }
                        self.refresh_budget -= 1.0;
                        self.refresh_cursor = Some(c);
                    }
                    Sent::Behind => break,
                }
            }
        }
        if sent_any {
            self.stats.published += 1;
            self.stats.published_stamp = self.newest_stamp;
        }
        Ok(sent_any)
    }

    /// Publishes until no changed chunk is pending (every integrated frame re-meshed), for at
    /// most `timeout`. Returns whether nothing is left pending.
    pub fn flush(&mut self, timeout: Duration) -> Result<bool, NodeError> {
        let until = Instant::now() + timeout;
        // The exit mesh is exact: changes held back below the drift bound are re-meshed now.
        let settled = self.rec.settle();
        self.dirty |= !self.integrated.is_empty() || settled > 0;
        self.cfg.recolor_interval = Duration::ZERO;
        loop {
            self.publish()?;
            if self.pending.is_empty() || Instant::now() >= until {
                return Ok(self.pending.is_empty());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn send(&mut self, c: ChunkKey, refresh: bool) -> Result<Sent, NodeError> {
        let chunk = self.rec.mesh_cache().chunk_mesh(c);
        let msg = Message::MeshChunk(chunk.view(c, refresh));
        let len = msg.encoded_len();
        if len > self.mesh.capacity() {
            self.stats.too_large += 1;
            return Ok(Sent::Ok);
        }
        let stamp = self.newest_stamp.unwrap_or(Stamp::from_nanos(0));
        let meta = Meta {
            sensor_id: 0,
            sequence: self.seq,
            stamp,
            sync: SyncKind::Unsynced,
        };
        let mut loan = match self.mesh.loan_lossless() {
            Ok(l) => l,
            Err(LoanError::FifoReaderBehind { .. } | LoanError::AllSlotsLeased { .. }) => return Ok(Sent::Behind),
            Err(e) => return Err(NodeError::Publish(e.to_string())),
        };
        let n = wire::encode(&msg, &meta, loan.buf_mut()).map_err(|e| NodeError::Publish(e.to_string()))?;
        loan.publish(n, stamp).map_err(|e| NodeError::Publish(e.to_string()))?;
        self.seq += 1;
        self.stats.deltas += 1;
        self.stats.delta_bytes += n as u64;
        self.stats.removals += chunk.triangles.is_empty() as u64;
        self.stats.refreshes += refresh as u64;
        self.delta_sizes.record(n as u64);
        Ok(Sent::Ok)
    }
}

/// Why a mesh delta entry could not be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DeltaError {
    /// The entry is not a valid wire message (truncated, absurd chunk key, index out of range).
    #[error("mesh delta: {0}")]
    Decode(#[from] wire::DecodeError),
    /// The entry is a valid message of another type.
    #[error("mesh delta: expected a mesh_chunk message, got {0}")]
    NotAChunk(&'static str),
}

impl ChunkModel {
    /// Decodes one entry of a mesh delta stream and applies it; returns its stamp and chunk
    /// key. A bad entry changes nothing.
    pub fn apply_entry(&mut self, entry: &[u8]) -> Result<(Stamp, ChunkKey), DeltaError> {
        let owned;
        let bytes = if entry.as_ptr().align_offset(wire::ALIGN) == 0 {
            entry
        } else {
            owned = wire::AlignedBuf::from_bytes(entry);
            owned.as_slice()
        };
        match wire::decode(bytes)? {
            (h, Message::MeshChunk(c)) => {
                self.apply(&c);
                Ok((h.meta.stamp, c.key))
            }
            (h, _) => Err(DeltaError::NotAChunk(h.msg_type.name())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_core::PointBatchView;

    struct Rig {
        writer: Writer,
        node: SurfaceNode,
        cfg: SurfaceNodeConfig,
        seq: u64,
    }

    impl Rig {
        fn new(what: &str, refresh_per_second: f64) -> Rig {
            let prefix = format!("test-{what}-{}", std::process::id());
            let mut cfg = SurfaceNodeConfig::new(&prefix, 0.01);
            cfg.publish_interval = Duration::ZERO;
            cfg.refresh_per_second = refresh_per_second;
            cfg.mesh_slots = 8;
            let writer = WriterOptions::new(&cfg.points_topic)
                .slots(32)
                .capacity(1 << 20)
                .create()
                .unwrap();
            let node = SurfaceNode::open(cfg.clone()).unwrap();
            Rig {
                writer,
                node,
                cfg,
                seq: 0,
            }
        }

        /// A stripe of 100 points on a wavy surface near x = 1 + 0.2 k / 20, seen from the
        /// origin: each stripe changes a few chunks, and the model spans many.
        fn stripe(&mut self, k: u64) {
            let pts: Vec<[f32; 3]> = (0..100)
                .map(|j| {
                    let y = -0.3 + j as f32 * 0.006;
                    let z = -0.4 + (k % 40) as f32 * 0.02;
                    [1.0 + 0.05 * (y * 9.0).sin() + 0.001 * (k / 40) as f32, y, z]
                })
                .collect();
            let msg = Message::PointBatch(PointBatchView {
                origin: [0.0; 3],
                points: &pts,
                intensity: &[],
            });
            let meta = Meta {
                sensor_id: 1,
                sequence: self.seq,
                stamp: Stamp::from_nanos(self.seq as i64 * 1000),
                sync: SyncKind::HSynced,
            };
            self.seq += 1;
            let mut loan = self.writer.loan().unwrap();
            let n = wire::encode(&msg, &meta, loan.buf_mut()).unwrap();
            loan.publish(n, meta.stamp).unwrap();
        }

        /// Feeds `n` stripes, one node step after each, handing every delta to `viewers`.
        fn run(&mut self, from: u64, n: u64, viewers: &mut [(&mut FifoReader, &mut ChunkModel)]) {
            for k in from..from + n {
                self.stripe(k);
                self.node.step(Duration::from_millis(50)).unwrap();
                drain(viewers);
            }
        }
    }

    fn drain(viewers: &mut [(&mut FifoReader, &mut ChunkModel)]) {
        for (r, m) in viewers.iter_mut() {
            while let Some(e) = r.try_next().unwrap() {
                m.apply_entry(e.bytes()).unwrap();
            }
        }
    }

    impl Drop for Rig {
        fn drop(&mut self) {
            let _ = syncscan_shm::admin::remove(&self.cfg.points_topic);
            let _ = syncscan_shm::admin::remove(&self.cfg.mesh_topic);
        }
    }

    /// The delta stream replayed into an empty model gives exactly the node's mesh, the one
    /// written as PLY at exit (same vertices, same triangles, same order).
    #[test]
    fn deltas_replayed_into_an_empty_model_give_the_exit_mesh() {
        let mut rig = Rig::new("delta-replay", 0.0);
        let mut r = FifoReader::open(&rig.cfg.mesh_topic, FifoOptions::default()).unwrap();
        let mut model = ChunkModel::new();
        rig.run(0, 120, &mut [(&mut r, &mut model)]);
        assert!(rig.node.flush(Duration::from_secs(5)).unwrap());
        drain(&mut [(&mut r, &mut model)]);
        let st = rig.node.stats();
        assert_eq!(
            (st.frames, st.skipped, st.dropped, st.too_large),
            (120, 0, 0, 0),
            "{st:?}"
        );
        let exit = rig.node.reconstructor().mesh();
        assert!(exit.triangles.len() > 1000 && st.chunks > 4, "{st:?}");
        assert_eq!(model.assemble(), exit);
        // Through the PLY file format as well.
        let ply = super::super::ply::parse(&super::super::ply::to_binary(&exit, &[])).unwrap();
        assert_eq!(model.assemble().triangles, ply.mesh.triangles);
        assert_eq!(model.assemble().positions, ply.mesh.positions);
        // Deltas were sent for changes only, each bounded by a chunk, and every frame's lag is
        // known.
        assert!(st.deltas > st.chunks as u64 && st.refreshes == 0, "{st:?}");
        assert_eq!(rig.node.take_delivered().len(), 120);
        assert!(rig.node.delta_sizes().max().unwrap() < max_chunk_message() as u64);
    }

    /// A viewer that attaches after K steps holds, one refresh cycle later, the same model as
    /// one that watched from the start.
    #[test]
    fn a_late_viewer_reconstructs_the_same_model() {
        let mut rig = Rig::new("delta-late", 1000.0);
        let mut early_r = FifoReader::open(&rig.cfg.mesh_topic, FifoOptions::default()).unwrap();
        let mut early = ChunkModel::new();
        rig.run(0, 80, &mut [(&mut early_r, &mut early)]);
        let chunks = rig.node.stats().chunks;
        assert!(chunks > 4);
        let mut late_r = FifoReader::open(&rig.cfg.mesh_topic, FifoOptions::default()).unwrap();
        let mut late = ChunkModel::new();
        // The refresh budget caps at one second's worth per turn: steps of at least 1 ms
        // re-send every chunk within a few turns; more stripes change some chunks meanwhile.
        rig.run(80, 40, &mut [(&mut early_r, &mut early), (&mut late_r, &mut late)]);
        for _ in 0..5 {
            std::thread::sleep(Duration::from_millis(5));
            rig.node.step(Duration::ZERO).unwrap();
            drain(&mut [(&mut early_r, &mut early), (&mut late_r, &mut late)]);
        }
        let st = rig.node.stats();
        assert!(st.refreshes >= chunks as u64, "{st:?}");
        assert_eq!(late.chunk_count(), st.chunks);
        assert_eq!(late.assemble(), early.assemble());
        assert_eq!(early.assemble(), rig.node.reconstructor().mesh());
    }

    /// A chunk at absurd coordinates, a truncated delta, another message type: clear errors,
    /// the model unchanged, and the next good delta applies.
    #[test]
    fn bad_deltas_are_errors_and_lose_nothing_else() {
        let mut model = ChunkModel::new();
        let meta = Meta {
            sensor_id: 0,
            sequence: 0,
            stamp: Stamp::from_nanos(5),
            sync: SyncKind::Unsynced,
        };
        let keys = [1u64, 2, 3];
        let pos = [[0.0f32; 3], [0.01, 0.0, 0.0], [0.0, 0.01, 0.0]];
        let col = [[9u8; 3]; 3];
        let tri = [[0u32, 1, 2]];
        let chunk = wire::MeshChunkView {
            key: [1, 2, 3],
            refresh: false,
            weld_keys: &keys,
            positions: &pos,
            colors: &col,
            triangles: &tri,
        };
        let good = wire::encode_to_buf(&Message::MeshChunk(chunk), &meta).unwrap();
        let mut far = good.clone();
        far.as_mut_slice()[wire::HEADER_LEN..wire::HEADER_LEN + 4].copy_from_slice(&(1i32 << 28).to_le_bytes());
        let e = model.apply_entry(far.as_slice()).unwrap_err();
        assert!(e.to_string().contains("mesh chunk key"), "{e}");
        let cut = &good.as_slice()[..good.as_slice().len() - 16];
        let e = model.apply_entry(cut).unwrap_err();
        assert!(e.to_string().contains("truncated"), "{e}");
        let other = wire::encode_to_buf(&Message::Bytes(b"x"), &meta).unwrap();
        assert_eq!(model.apply_entry(other.as_slice()), Err(DeltaError::NotAChunk("bytes")));
        assert_eq!(model.chunk_count(), 0);
        assert_eq!(
            model.apply_entry(good.as_slice()),
            Ok((Stamp::from_nanos(5), [1, 2, 3]))
        );
        assert_eq!((model.chunk_count(), model.triangle_count()), (1, 1));
        let gone = wire::encode_to_buf(&Message::MeshChunk(wire::MeshChunkView::removal([1, 2, 3])), &meta).unwrap();
        model.apply_entry(gone.as_slice()).unwrap();
        assert_eq!((model.chunk_count(), model.triangle_count()), (0, 0));
    }
}
