//! The `MeshChunk` payload: the complete triangles of one chunk of a surface model (an
//! incremental mesh delta), or the removal of a chunk that lost its surface.
//!
//! ```text
//! offset    size  field
//!   0       12    chunk key: [i32; 3] (chunk coordinates, each within ±MAX_CHUNK_COORD)
//!  12        4    flags: bit 0 = refresh (a re-send of an unchanged chunk); other bits 0
//!  16        4    vertex count V
//!  20        4    triangle count T
//!  24       8 V   weld keys: u64 per vertex; equal keys in different chunks name the same
//!                 vertex (the surface node uses packed global cube coordinates)
//!  24+8V   12 V   positions: [f32; 3] per vertex, world frame, metres, finite
//!  24+20V  12 T   triangles: [u32; 3] vertex indices into this chunk, each < V
//!  24+20V+12T 3 V colours: [u8; 3] RGB per vertex
//! ```
//! The payload is exactly `24 + 23 V + 12 T` bytes. `V = T = 0` is a removal: the chunk has
//! no surface any more. A chunk with vertices but no triangles is invalid.

use super::cursor::{Reader, Writer};
use super::{DecodeError, EncodeError};

/// Largest absolute chunk coordinate (a chunk of 32 voxels of 1 mm spans ±1 km).
pub const MAX_CHUNK_COORD: i32 = 1 << 15;
/// Most vertices of one chunk (bounds allocations of a reader before it trusts the data).
pub const MAX_CHUNK_VERTICES: u32 = 1 << 22;
/// Most triangles of one chunk.
pub const MAX_CHUNK_TRIANGLES: u32 = 1 << 23;
/// Flag bit: the chunk is re-sent unchanged (a keyframe refresh), not because it changed.
pub const FLAG_REFRESH: u32 = 1;

const FIXED: usize = 24;

/// One chunk's triangles, borrowing its arrays (see the [module docs](self)).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct MeshChunkView<'a> {
    /// Chunk coordinates.
    pub key: [i32; 3],
    /// Whether this is a re-send of an unchanged chunk ([`FLAG_REFRESH`]).
    pub refresh: bool,
    /// Weld key of each vertex (equal keys across chunks: the same vertex).
    pub weld_keys: &'a [u64],
    /// Vertex positions, world frame, metres.
    pub positions: &'a [[f32; 3]],
    /// Vertex colours (RGB).
    pub colors: &'a [[u8; 3]],
    /// Triangles as indices into this chunk's vertices.
    pub triangles: &'a [[u32; 3]],
}

impl MeshChunkView<'_> {
    /// A removal of chunk `key` (no vertices, no triangles).
    pub fn removal(key: [i32; 3]) -> MeshChunkView<'static> {
        MeshChunkView {
            key,
            refresh: false,
            weld_keys: &[],
            positions: &[],
            colors: &[],
            triangles: &[],
        }
    }

    /// Whether this removes the chunk (no triangles).
    pub fn is_removal(&self) -> bool {
        self.triangles.is_empty()
    }

    /// The payload length of this chunk.
    pub fn payload_len(&self) -> usize {
        FIXED + 23 * self.positions.len() + 12 * self.triangles.len()
    }
}

/// The payload length of a chunk with `vertices` and `triangles` (for sizing buffers).
pub const fn payload_len(vertices: usize, triangles: usize) -> usize {
    FIXED + 23 * vertices + 12 * triangles
}

fn check_key(key: [i32; 3]) -> Result<(), u64> {
    match key.iter().find(|c| c.unsigned_abs() > MAX_CHUNK_COORD as u32) {
        Some(c) => Err(*c as i64 as u64),
        None => Ok(()),
    }
}

pub(super) fn write(c: &MeshChunkView<'_>, w: &mut Writer<'_>) -> Result<(), EncodeError> {
    let bad = |what: &'static str, detail: String| EncodeError::Unrepresentable { what, detail };
    if check_key(c.key).is_err() {
        return Err(bad("mesh chunk key", format!("{:?} (max ±{MAX_CHUNK_COORD})", c.key)));
    }
    let v = c.positions.len();
    if c.weld_keys.len() != v || c.colors.len() != v {
        return Err(bad(
            "mesh chunk vertices",
            format!(
                "{v} positions, {} weld keys, {} colours",
                c.weld_keys.len(),
                c.colors.len()
            ),
        ));
    }
    if v > MAX_CHUNK_VERTICES as usize || c.triangles.len() > MAX_CHUNK_TRIANGLES as usize {
        return Err(bad(
            "mesh chunk size",
            format!("{v} vertices, {} triangles", c.triangles.len()),
        ));
    }
    if c.triangles.is_empty() != (v == 0) {
        return Err(bad(
            "mesh chunk",
            format!("{v} vertices with {} triangles", c.triangles.len()),
        ));
    }
    if let Some(t) = c.triangles.iter().find(|t| t.iter().any(|&i| i as usize >= v)) {
        return Err(bad("mesh chunk triangle", format!("{t:?} with {v} vertices")));
    }
    for k in c.key {
        w.bytes(&k.to_le_bytes());
    }
    w.u32(if c.refresh { FLAG_REFRESH } else { 0 });
    w.u32(v as u32);
    w.u32(c.triangles.len() as u32);
    w.bytes(bytemuck::cast_slice(c.weld_keys));
    w.bytes(bytemuck::cast_slice(c.positions));
    w.bytes(bytemuck::cast_slice(c.triangles));
    w.bytes(bytemuck::cast_slice(c.colors));
    Ok(())
}

pub(super) fn read<'a>(r: &mut Reader<'a>, payload_len: usize) -> Result<MeshChunkView<'a>, DecodeError> {
    let mut key = [0i32; 3];
    for k in &mut key {
        *k = r.u32("mesh chunk key")? as i32;
    }
    check_key(key).map_err(|value| DecodeError::BadField {
        what: "mesh chunk key (coordinate beyond ±32768)",
        value,
    })?;
    let flags = r.u32("mesh chunk flags")?;
    if flags & !FLAG_REFRESH != 0 {
        return Err(DecodeError::BadField {
            what: "mesh chunk flags",
            value: flags as u64,
        });
    }
    let v = r.u32("mesh chunk vertex count")?;
    let t = r.u32("mesh chunk triangle count")?;
    if v > MAX_CHUNK_VERTICES {
        return Err(DecodeError::BadField {
            what: "mesh chunk vertex count",
            value: v as u64,
        });
    }
    if t > MAX_CHUNK_TRIANGLES {
        return Err(DecodeError::BadField {
            what: "mesh chunk triangle count",
            value: t as u64,
        });
    }
    if (t == 0) != (v == 0) {
        return Err(DecodeError::BadField {
            what: "mesh chunk vertex count (vertices without triangles, or triangles without vertices)",
            value: v as u64,
        });
    }
    let expected = payload_len_checked(v as usize, t as usize);
    if expected != payload_len {
        return Err(DecodeError::PayloadLength {
            msg: "mesh_chunk",
            declared: payload_len,
            expected,
        });
    }
    let weld_keys: &[u64] = r.cast_slice(v as usize, "mesh chunk weld keys")?;
    let flat: &[f32] = r.cast_slice(3 * v as usize, "mesh chunk positions")?;
    let positions: &[[f32; 3]] = bytemuck::try_cast_slice(flat).map_err(|_| DecodeError::Misaligned {
        what: "mesh chunk positions",
    })?;
    let flat: &[u32] = r.cast_slice(3 * t as usize, "mesh chunk triangles")?;
    let triangles: &[[u32; 3]] = bytemuck::try_cast_slice(flat).map_err(|_| DecodeError::Misaligned {
        what: "mesh chunk triangles",
    })?;
    let flat = r.bytes(3 * v as usize, "mesh chunk colours")?;
    let colors: &[[u8; 3]] = bytemuck::try_cast_slice(flat).map_err(|_| DecodeError::Misaligned {
        what: "mesh chunk colours",
    })?;
    if let Some(i) = triangles.iter().flatten().find(|&&i| i >= v) {
        return Err(DecodeError::BadField {
            what: "mesh chunk vertex index (past the vertex count)",
            value: *i as u64,
        });
    }
    if positions.iter().flatten().any(|c| !c.is_finite()) {
        return Err(DecodeError::BadField {
            what: "mesh chunk position (not finite)",
            value: 0,
        });
    }
    Ok(MeshChunkView {
        key,
        refresh: flags & FLAG_REFRESH != 0,
        weld_keys,
        positions,
        colors,
        triangles,
    })
}

/// [`payload_len`] on counts already bounded by the maxima (no overflow on 64-bit targets;
/// saturates elsewhere).
fn payload_len_checked(v: usize, t: usize) -> usize {
    23usize
        .checked_mul(v)
        .and_then(|a| 12usize.checked_mul(t).and_then(|b| a.checked_add(b)))
        .and_then(|n| n.checked_add(FIXED))
        .unwrap_or(usize::MAX)
}
