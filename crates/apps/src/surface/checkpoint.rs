//! Checkpoints of a [`Reconstructor`]'s model: a surface node restarted after a crash reloads
//! its TSDF instead of rebuilding it from an empty volume (what it had integrated after the
//! last checkpoint is not in it).
//!
//! The file (little-endian): the magic `SSRECON1`; the TSDF parameters that fix what a voxel
//! means (voxel size, truncation, weight cap: f32 each, then 4 zero bytes); frames, images and
//! block count (u64 each); then per block its key (3 × i32), flags (u32; bit 0: it has colours),
//! its 512 voxels (tsdf, weight: f32 each) and, with bit 0, their colours (r, g, b, weight: f32
//! each). It is written beside the target and renamed over it, so a reader sees a whole
//! checkpoint or the previous one. Loading validates everything (the file lives in a run
//! directory other processes can write): lengths against the file size, parameters against the
//! node's, every value finite and in range, no key twice.

use std::collections::HashSet;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use super::grid::{BlockKey, Voxel, VoxelColor, BLOCK_VOXELS};
use super::recon::{Reconstructor, ReconstructorConfig};

const MAGIC: &[u8; 8] = b"SSRECON1";
const HEAD_LEN: u64 = 8 + 16 + 24;
const BLOCK_HEAD: u64 = 16;
const VOXELS_LEN: usize = BLOCK_VOXELS * 8;
const COLORS_LEN: usize = BLOCK_VOXELS * 16;

/// Why a checkpoint could not be written or loaded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The file is not a checkpoint this node can use.
    #[error("{path}: not a usable model checkpoint: {detail}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        detail: String,
    },
    /// The node's configuration cannot hold a model.
    #[error("{0}")]
    Config(#[from] super::error::ConfigError),
}

/// The checkpoint of the model written to `model` (a PLY path): `.<name>.checkpoint` beside it.
pub fn path_for(model: &Path) -> PathBuf {
    let name = model.file_name().map(|s| s.to_string_lossy()).unwrap_or_default();
    model.with_file_name(format!(".{name}.checkpoint"))
}

/// Writes the model of `rec` to `path` (beside it, then renamed over it). Returns the bytes
/// written.
pub fn save(rec: &Reconstructor, path: &Path) -> Result<u64, CheckpointError> {
    let io = |source| CheckpointError::Io {
        path: path.to_owned(),
        source,
    };
    let name = path.file_name().map(|s| s.to_string_lossy()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    let write = || -> std::io::Result<u64> {
        let mut w = BufWriter::with_capacity(1 << 20, std::fs::File::create(&tmp)?);
        let grid = rec.grid();
        let cfg = grid.config();
        w.write_all(MAGIC)?;
        for x in [cfg.voxel_size, cfg.trunc_voxels, cfg.max_weight] {
            w.write_all(&x.to_le_bytes())?;
        }
        w.write_all(&[0; 4])?;
        let keys = grid.block_keys();
        for n in [rec.frames(), rec.images(), keys.len() as u64] {
            w.write_all(&n.to_le_bytes())?;
        }
        let mut bytes = HEAD_LEN;
        for (id, key) in keys.iter().enumerate() {
            let block = &grid.blocks[id];
            for k in key {
                w.write_all(&k.to_le_bytes())?;
            }
            w.write_all(&u32::from(block.color.is_some()).to_le_bytes())?;
            for v in block.voxels.iter() {
                w.write_all(&v.tsdf.to_le_bytes())?;
                w.write_all(&v.weight.to_le_bytes())?;
            }
            bytes += BLOCK_HEAD + VOXELS_LEN as u64;
            if let Some(c) = &block.color {
                for v in c.iter() {
                    for x in [v.rgb[0], v.rgb[1], v.rgb[2], v.weight] {
                        w.write_all(&x.to_le_bytes())?;
                    }
                }
                bytes += COLORS_LEN as u64;
            }
        }
        // No fsync: the checkpoint is for a process that crashed, not a machine (and a sync of
        // a large model would stall the reconstruction on a busy disk).
        w.into_inner().map_err(|e| e.into_error())?;
        Ok(bytes)
    };
    match write() {
        Ok(n) => {
            std::fs::rename(&tmp, path).map_err(io)?;
            Ok(n)
        }
        Err(e) => {
            let _ = std::fs::remove_file(&tmp);
            Err(io(e))
        }
    }
}

/// Loads the checkpoint at `path` into a new [`Reconstructor`] with `cfg`; `Ok(None)` if there
/// is none. Every block is marked changed: the next mesh update meshes the whole model (and a
/// node publishes it).
pub fn load(cfg: &ReconstructorConfig, path: &Path) -> Result<Option<Reconstructor>, CheckpointError> {
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(source) => {
            return Err(CheckpointError::Io {
                path: path.to_owned(),
                source,
            })
        }
    };
    let bad = |detail: String| CheckpointError::Invalid {
        path: path.to_owned(),
        detail,
    };
    let io = |source| CheckpointError::Io {
        path: path.to_owned(),
        source,
    };
    let size = file.metadata().map_err(io)?.len();
    if size < HEAD_LEN {
        return Err(bad(format!("{size} bytes, shorter than its header ({HEAD_LEN})")));
    }
    let mut r = BufReader::with_capacity(1 << 20, file);
    let mut head = [0u8; HEAD_LEN as usize];
    r.read_exact(&mut head).map_err(io)?;
    if &head[..8] != MAGIC {
        return Err(bad("no SSRECON1 magic".into()));
    }
    let f32_at = |b: &[u8], i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    let u64_at = |i: usize| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&head[i..i + 8]);
        u64::from_le_bytes(a)
    };
    let t = &cfg.tsdf;
    let theirs = [f32_at(&head, 8), f32_at(&head, 12), f32_at(&head, 16)];
    let ours = [t.voxel_size, t.trunc_voxels, t.max_weight];
    if theirs.map(f32::to_bits) != ours.map(f32::to_bits) {
        return Err(bad(format!(
            "made with voxel size, truncation and weight cap {theirs:?}, the node has {ours:?}"
        )));
    }
    let (frames, images, count) = (u64_at(24), u64_at(32), u64_at(40));
    // Each block needs at least its header and voxels: the count is bounded by the file.
    let least = BLOCK_HEAD + VOXELS_LEN as u64;
    if count > (size - HEAD_LEN) / least {
        return Err(bad(format!("{count} blocks do not fit in {size} bytes")));
    }
    let mut rec = Reconstructor::new(cfg.clone())?;
    let mut seen: HashSet<BlockKey> = HashSet::with_capacity(count as usize);
    let mut bh = [0u8; BLOCK_HEAD as usize];
    let mut vox = vec![0u8; VOXELS_LEN];
    let mut col = vec![0u8; COLORS_LEN];
    let max_weight = t.max_weight;
    for b in 0..count {
        r.read_exact(&mut bh)
            .map_err(|e| bad(format!("block {b} of {count}: {e}")))?;
        let i32_at = |i: usize| i32::from_le_bytes([bh[i], bh[i + 1], bh[i + 2], bh[i + 3]]);
        let key = [i32_at(0), i32_at(4), i32_at(8)];
        let flags = u32::from_le_bytes([bh[12], bh[13], bh[14], bh[15]]);
        if flags > 1 {
            return Err(bad(format!("block {key:?}: unknown flags {flags:#x}")));
        }
        if !seen.insert(key) {
            return Err(bad(format!("block {key:?} twice")));
        }
        r.read_exact(&mut vox)
            .map_err(|e| bad(format!("voxels of block {key:?}: {e}")))?;
        let mut voxels = Box::new([Voxel::default(); BLOCK_VOXELS]);
        for (i, v) in voxels.iter_mut().enumerate() {
            let (tsdf, weight) = (f32_at(&vox, 8 * i), f32_at(&vox, 8 * i + 4));
            // A weight may exceed the cap by the last observation's share, never by more (a NaN
            // or an infinity is in no range).
            if !((-1.0..=1.0).contains(&tsdf) && (0.0..=max_weight + 1.0).contains(&weight)) {
                return Err(bad(format!(
                    "block {key:?} voxel {i}: tsdf {tsdf}, weight {weight} out of range"
                )));
            }
            *v = Voxel { tsdf, weight };
        }
        let color = if flags & 1 == 1 {
            r.read_exact(&mut col)
                .map_err(|e| bad(format!("colours of block {key:?}: {e}")))?;
            let mut c = Box::new([VoxelColor::default(); BLOCK_VOXELS]);
            for (i, v) in c.iter_mut().enumerate() {
                let x = [0, 1, 2, 3].map(|k| f32_at(&col, 16 * i + 4 * k));
                if x.iter().any(|x| !x.is_finite() || *x < 0.0) || x[..3].iter().any(|x| *x > 255.0) {
                    return Err(bad(format!("block {key:?} voxel {i}: colour {x:?} out of range")));
                }
                *v = VoxelColor {
                    rgb: [x[0], x[1], x[2]],
                    weight: x[3],
                };
            }
            Some(c)
        } else {
            None
        };
        rec.restore_block(key, voxels, color);
    }
    let mut rest = [0u8; 1];
    if r.read(&mut rest).map_err(io)? != 0 {
        return Err(bad("bytes after the last block".into()));
    }
    rec.restore_counts(frames, images);
    Ok(Some(rec))
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_core::PointBatchView;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("syncscan-ckpt-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d.join("model.ply")
    }

    fn model() -> Reconstructor {
        let mut rec = Reconstructor::new(ReconstructorConfig::new(0.01)).unwrap();
        // A wall 0.5 m in front of the origin, seen twice.
        let pts: Vec<[f32; 3]> = (0..40)
            .flat_map(|i| (0..40).map(move |j| [i as f32 * 0.005 - 0.1, j as f32 * 0.005 - 0.1, 0.5]))
            .collect();
        for _ in 0..2 {
            rec.integrate_points(PointBatchView {
                origin: [0.0; 3],
                points: &pts,
                intensity: &[],
            });
        }
        rec.update_mesh();
        rec
    }

    #[test]
    fn a_checkpoint_restores_the_same_model_and_mesh() {
        let mut rec = model();
        let ply = scratch("same");
        let path = path_for(&ply);
        let bytes = save(&rec, &path).unwrap();
        assert_eq!(bytes, std::fs::metadata(&path).unwrap().len());
        let mut back = load(&ReconstructorConfig::new(0.01), &path).unwrap().unwrap();
        assert_eq!((back.frames(), back.images()), (2, 0));
        assert_eq!(back.grid().block_count(), rec.grid().block_count());
        for key in rec.grid().block_keys() {
            for i in 0..BLOCK_VOXELS {
                let g = [
                    key[0] * 8 + (i % 8) as i32,
                    key[1] * 8 + (i / 8 % 8) as i32,
                    key[2] * 8 + (i / 64) as i32,
                ];
                assert_eq!(back.grid().voxel(g), rec.grid().voxel(g));
            }
        }
        back.update_mesh();
        let (a, b) = (rec.mesh(), back.mesh());
        assert!(!a.triangles.is_empty());
        assert_eq!(
            (a.positions.len(), a.triangles.len()),
            (b.positions.len(), b.triangles.len())
        );
        let _ = rec.update_mesh();
        std::fs::remove_dir_all(ply.parent().unwrap()).unwrap();
    }

    #[test]
    fn a_damaged_or_foreign_checkpoint_is_refused_with_the_reason() {
        let rec = model();
        let ply = scratch("bad");
        let path = path_for(&ply);
        assert!(load(&ReconstructorConfig::new(0.01), &path).unwrap().is_none());
        save(&rec, &path).unwrap();
        let good = std::fs::read(&path).unwrap();
        let err = |bytes: &[u8], cfg: ReconstructorConfig| {
            std::fs::write(&path, bytes).unwrap();
            load(&cfg, &path).unwrap_err().to_string()
        };
        let cfg = || ReconstructorConfig::new(0.01);
        assert!(err(&good[..good.len() - 3], cfg()).contains("block"));
        assert!(err(&good[..20], cfg()).contains("shorter than its header"));
        assert!(err(b"NOTACKPTxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxxx", cfg()).contains("magic"));
        assert!(err(&good, ReconstructorConfig::new(0.02)).contains("voxel size"));
        let mut count = good.clone();
        count[40..48].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(err(&count, cfg()).contains("do not fit"));
        let mut nan = good.clone();
        let v = HEAD_LEN as usize + BLOCK_HEAD as usize;
        nan[v..v + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        assert!(err(&nan, cfg()).contains("out of range"));
        let mut extra = good.clone();
        extra.push(0);
        assert!(err(&extra, cfg()).contains("after the last block"));
        std::fs::remove_dir_all(ply.parent().unwrap()).unwrap();
    }
}
