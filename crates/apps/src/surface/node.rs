//! [`SurfaceNode`]: the reconstruction as its own process on Multi-Buffers, as the seed
//! prescribes for VIII-A (its Fig. 10).
//!
//! - **Range data in, fifo pattern**: fused frames (`PointBatch` wire messages: world points
//!   plus the sensor origin, what the fusion stage publishes) are read with a
//!   [`FifoReader`], so nothing is lost while meshing is slow; losses beyond the reader's spill
//!   bound are counted ([`NodeStats::dropped`]), never silent.
//! - **Camera in, latest pattern**: camera images (`Image` messages) are read with a
//!   [`LatestReader`], skipping images when the node is busy. An image's pose comes from a
//!   [`CameraPoses`] lookup by stamp (local synchronization is the fusion stage's job).
//! - **Mesh out, latest pattern**: every [`SurfaceNodeConfig::publish_interval`] the node
//!   re-meshes the changed blocks and publishes the current mesh as one `Bytes` wire message
//!   holding a binary PLY (stamp = the newest range stamp it contains) on a [`Writer`];
//!   viewers read it with a `LatestReader` and always get the newest mesh.

use std::time::{Duration, Instant};

use syncscan_core::wire::{self, Message, Meta};
use syncscan_core::{CameraModel, Pose, Stamp, SyncKind};
use syncscan_shm::{FifoOptions, FifoReader, LatestReader, ReaderOptions, Writer, WriterOptions};

use super::ply;
use super::recon::{Reconstructor, ReconstructorConfig};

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
    /// Topic of the mesh output.
    pub mesh_topic: String,
    /// Slot capacity of the mesh buffer, bytes (the largest mesh it can publish).
    pub mesh_capacity: usize,
    /// Least time between two mesh publications.
    pub publish_interval: Duration,
    /// The reconstruction.
    pub recon: ReconstructorConfig,
}

impl SurfaceNodeConfig {
    /// Topics `<prefix>.points`, `<prefix>.mesh` (no camera), 64 MiB mesh slots, 100 ms
    /// between publications.
    pub fn new(prefix: &str, voxel_size: f32) -> SurfaceNodeConfig {
        SurfaceNodeConfig {
            points_topic: format!("{prefix}.points"),
            camera_topic: None,
            mesh_topic: format!("{prefix}.mesh"),
            mesh_capacity: 64 << 20,
            publish_interval: Duration::from_millis(100),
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
    /// Camera images integrated.
    pub images: u64,
    /// Meshes published.
    pub published: u64,
    /// Meshes too large for a slot (not published).
    pub too_large: u64,
    /// Stamp of the newest range frame in the last published mesh.
    pub published_stamp: Option<Stamp>,
    /// Triangles of the last published mesh.
    pub triangles: usize,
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
    newest_stamp: Option<Stamp>,
    dirty: bool,
    stats: NodeStats,
    seq: u64,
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
        let mesh = WriterOptions::new(&cfg.mesh_topic)
            .slots(4)
            .capacity(cfg.mesh_capacity)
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
            newest_stamp: None,
            dirty: false,
            stats: NodeStats::default(),
            seq: 0,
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

    /// The counters.
    pub fn stats(&self) -> NodeStats {
        NodeStats {
            dropped: self.points.dropped(),
            ..self.stats
        }
    }

    /// One turn of the loop: waits up to `timeout` for range data, integrates every range frame
    /// available, the newest camera image if it is new, and publishes the mesh if the interval
    /// has passed and the model changed. Returns whether a mesh was published.
    pub fn step(&mut self, timeout: Duration) -> Result<bool, NodeError> {
        let recv = |topic: &str, source| NodeError::Recv {
            topic: topic.to_string(),
            source,
        };
        let mut entry = self
            .points
            .next_timeout(timeout)
            .map_err(|e| recv(&self.cfg.points_topic, e))?;
        while let Some(e) = entry {
            self.integrate_entry(e.bytes());
            entry = self.points.try_next().map_err(|e| recv(&self.cfg.points_topic, e))?;
        }
        if let Some((reader, cam, poses)) = &mut self.camera {
            let topic = self.cfg.camera_topic.as_deref().unwrap_or("");
            if let Some(lease) = reader.latest().map_err(|e| recv(topic, e))? {
                if self.last_image_seq != Some(lease.seq()) {
                    self.last_image_seq = Some(lease.seq());
                    let aligned = wire::AlignedBuf::from_bytes(lease.bytes());
                    if let Ok((h, Message::Image(img))) = wire::decode(aligned.as_slice()) {
                        if let Some(pose) = poses.pose_at(h.meta.stamp) {
                            if self.rec.integrate_camera(img, cam, &pose).is_ok() {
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
        if due && self.dirty {
            self.publish()?;
            return Ok(true);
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
                self.rec.integrate_points(batch);
                self.stats.frames += 1;
                self.newest_stamp = Some(self.newest_stamp.map_or(h.meta.stamp, |s| s.max(h.meta.stamp)));
                self.dirty = true;
            }
            _ => self.stats.skipped += 1,
        }
    }

    /// Re-meshes and publishes the current mesh now.
    pub fn publish(&mut self) -> Result<(), NodeError> {
        self.rec.update_mesh();
        let mesh = self.rec.mesh();
        let bytes = ply::to_binary(&mesh, &self.rec.ply_comments());
        let stamp = self.newest_stamp.unwrap_or(Stamp::from_nanos(0));
        let msg = Message::Bytes(&bytes);
        let meta = Meta {
            sensor_id: 0,
            sequence: self.seq,
            stamp,
            sync: SyncKind::Unsynced,
        };
        self.last_publish = Some(Instant::now());
        self.dirty = false;
        if msg.encoded_len() > self.mesh.capacity() {
            self.stats.too_large += 1;
            return Ok(());
        }
        let mut loan = self.mesh.loan().map_err(|e| NodeError::Publish(e.to_string()))?;
        let n = wire::encode(&msg, &meta, loan.buf_mut()).map_err(|e| NodeError::Publish(e.to_string()))?;
        loan.publish(n, stamp).map_err(|e| NodeError::Publish(e.to_string()))?;
        self.seq += 1;
        self.stats.published += 1;
        self.stats.published_stamp = Some(stamp);
        self.stats.triangles = mesh.triangles.len();
        Ok(())
    }
}

/// Decodes a mesh entry published by a [`SurfaceNode`] (a `Bytes` message holding a PLY).
pub fn decode_mesh(entry: &[u8]) -> Result<(Stamp, ply::PlyData), String> {
    let aligned = wire::AlignedBuf::from_bytes(entry);
    match wire::decode(aligned.as_slice()) {
        Ok((h, Message::Bytes(b))) => ply::parse(b).map(|d| (h.meta.stamp, d)).map_err(|e| e.to_string()),
        Ok((h, _)) => Err(format!("expected a bytes message, got {}", h.msg_type.name())),
        Err(e) => Err(e.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_core::PointBatchView;

    /// A writer of point batches, the node between, and a latest reader of meshes: the mesh
    /// arrives and holds the wall.
    #[test]
    fn points_in_mesh_out_over_shared_memory() {
        let prefix = format!("surface-test-{}", std::process::id());
        let mut cfg = SurfaceNodeConfig::new(&prefix, 0.01);
        cfg.mesh_capacity = 8 << 20;
        cfg.publish_interval = Duration::ZERO;
        let mut writer = WriterOptions::new(&cfg.points_topic)
            .slots(32)
            .capacity(1 << 20)
            .create()
            .unwrap();
        let mut node = SurfaceNode::open(cfg.clone()).unwrap();
        let mut viewer = LatestReader::open(&cfg.mesh_topic, ReaderOptions::default()).unwrap();
        // A wall at x = 1 seen from the origin, as 20 stripes of 100 points.
        for k in 0..20 {
            let pts: Vec<[f32; 3]> = (0..100)
                .map(|j| [1.0, -0.25 + j as f32 * 0.005, -0.1 + k as f32 * 0.01])
                .collect();
            let msg = Message::PointBatch(PointBatchView {
                origin: [0.0; 3],
                points: &pts,
            });
            let meta = Meta {
                sensor_id: 1,
                sequence: k,
                stamp: Stamp::from_nanos(k as i64 * 1000),
                sync: SyncKind::HSynced,
            };
            let mut loan = writer.loan().unwrap();
            let n = wire::encode(&msg, &meta, loan.buf_mut()).unwrap();
            loan.publish(n, meta.stamp).unwrap();
        }
        let mut published = false;
        for _ in 0..50 {
            published |= node.step(Duration::from_millis(20)).unwrap();
            if node.stats().frames == 20 && published {
                break;
            }
        }
        let st = node.stats();
        assert_eq!((st.frames, st.skipped, st.dropped), (20, 0, 0), "{st:?}");
        assert!(published && st.triangles > 0);
        let lease = viewer.latest().unwrap().expect("a mesh was published");
        let (stamp, data) = decode_mesh(lease.bytes()).unwrap();
        assert_eq!(stamp, Stamp::from_nanos(19_000));
        assert_eq!(data.mesh.triangles.len(), st.triangles);
        assert_eq!(data.voxel_size(), Some(0.01));
        assert!(data.mesh.positions.iter().all(|p| (p[0] - 1.0).abs() < 0.01));
        assert!(decode_mesh(b"garbage").is_err());
    }
}
