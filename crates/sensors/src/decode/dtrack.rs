//! ART DTrack2/DTrack3 ASCII output: `fr`, `ts`, `6dcal` and `6d` records into poses.
//!
//! DTrack sends one UDP datagram per measurement frame, one record per line:
//! `fr <frame>`, `ts <seconds since midnight>`, `6dcal <calibrated bodies>`, and
//! `6d <n> [id qu][sx sy sz eta theta phi][b0 .. b8] ...` with positions in mm, angles in degrees
//! and the rotation matrix in DTrack's column-wise order (`R = [b0 b3 b6; b1 b4 b7; b2 b5 b8]`).
//! A body with quality `qu < 0` is not tracked. Other records (`6df2`, `6dmt2`, `3d`, `gl`, ...)
//! are skipped and named in [`Frame::skipped`]: partial support is normal, not an error.
//!
//! A line that starts with white space or `[` continues the previous record (DTrack's
//! documentation prints long records wrapped that way). Lines starting with `#` are comments.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;
use syncscan_core::{Pose, PoseSample, Stamp};
use thiserror::Error;

/// One 6DOF body of a `6d` record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Body {
    /// Body id (0-based).
    pub id: u32,
    /// Quality in `[0, 1]`, negative when the body is not tracked.
    pub quality: f64,
    /// Position, mm.
    pub position_mm: [f64; 3],
    /// Euler angles `eta theta phi`, degrees, as sent.
    pub angles_deg: [f64; 3],
    /// Rotation matrix, row-major (converted from DTrack's column-wise order).
    pub rotation: [[f64; 3]; 3],
}

impl Body {
    /// Whether DTrack tracked the body.
    pub fn tracked(&self) -> bool {
        self.quality >= 0.0
    }

    /// The body pose as a `PoseSample` (metres), stamped by the caller. Quality is DTrack's
    /// quality clamped to `[0, 1]`; it is 0 (with an identity pose) when the body is not
    /// tracked or its matrix is not a rotation to 1e-3. The rotation is re-orthonormalized,
    /// since DTrack prints it with six decimals.
    pub fn to_pose_sample(&self, stamp: Stamp) -> PoseSample {
        let r = &self.rotation;
        let m = Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        );
        // Bounded iterations: a degenerate matrix (all zeros, a reflection) must not spin.
        let rot = Rotation3::from_matrix_eps(&m, 1e-12, 100, Rotation3::identity());
        let rot = UnitQuaternion::from_rotation_matrix(&rot);
        let t = Vector3::new(self.position_mm[0], self.position_mm[1], self.position_mm[2]) * 1e-3;
        // A rotation far from the sent matrix (or not finite) is not a valid pose.
        let err = (rot.to_rotation_matrix().into_inner() - m).abs().max();
        let usable = self.tracked() && err.is_finite() && err < 1e-3 && t.iter().all(|x| x.is_finite());
        PoseSample {
            sensor_id: self.id,
            stamp,
            quality: if usable {
                self.quality.clamp(0.0, 1.0) as f32
            } else {
                0.0
            },
            world_t_local: if usable { Pose::new(t, rot) } else { Pose::identity() },
        }
    }
}

/// One measurement frame.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Frame {
    /// Frame counter (`fr`).
    pub frame: Option<u64>,
    /// DTrack timestamp, seconds since midnight (`ts`).
    pub timestamp_s: Option<f64>,
    /// Number of calibrated 6DOF bodies (`6dcal`).
    pub calibrated_bodies: Option<u32>,
    /// The 6DOF standard bodies (`6d`).
    pub bodies: Vec<Body>,
    /// Names of records that were present but not decoded.
    pub skipped: Vec<String>,
}

/// A DTrack record could not be decoded.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum DtrackError {
    /// The datagram is not UTF-8 text.
    #[error("DTrack output is not text (invalid UTF-8 at byte {0})")]
    NotText(usize),
    /// A number could not be parsed.
    #[error("line {line}, record `{record}`: `{token}` is not a valid {what}")]
    BadNumber {
        /// 1-based line number of the record.
        line: usize,
        /// Record name.
        record: String,
        /// The offending token.
        token: String,
        /// What was expected.
        what: &'static str,
    },
    /// A record ended early or a bracket group has the wrong number of values.
    #[error("line {line}, record `{record}`: {why}")]
    Malformed {
        /// 1-based line number of the record.
        line: usize,
        /// Record name.
        record: String,
        /// What is wrong.
        why: String,
    },
}

/// Decodes the records of one DTrack datagram (or any text holding one frame).
pub fn decode_frame(data: &[u8]) -> Result<Frame, DtrackError> {
    let text = std::str::from_utf8(data).map_err(|e| DtrackError::NotText(e.valid_up_to()))?;
    let mut frames = decode_stream(text)?;
    Ok(if frames.is_empty() {
        Frame::default()
    } else {
        frames.swap_remove(0)
    })
}

/// Decodes text holding any number of frames; each `fr` record starts a new frame.
pub fn decode_stream(text: &str) -> Result<Vec<Frame>, DtrackError> {
    let mut frames: Vec<Frame> = Vec::new();
    for (line, record) in records(text) {
        let mut tokens = record.split_whitespace();
        let Some(name) = tokens.next() else { continue };
        if name == "fr" || frames.is_empty() {
            frames.push(Frame::default());
        }
        let frame = frames.last_mut().expect("pushed above");
        let rest = record[name.len()..].trim();
        let bad = |token: &str, what: &'static str| DtrackError::BadNumber {
            line,
            record: name.to_string(),
            token: token.to_string(),
            what,
        };
        match name {
            "fr" => frame.frame = Some(rest.parse().map_err(|_| bad(rest, "frame counter"))?),
            "ts" => {
                let ts: f64 = rest.parse().map_err(|_| bad(rest, "timestamp"))?;
                if !ts.is_finite() {
                    return Err(bad(rest, "timestamp"));
                }
                frame.timestamp_s = Some(ts);
            }
            "6dcal" => frame.calibrated_bodies = Some(rest.parse().map_err(|_| bad(rest, "body count"))?),
            "6d" => frame.bodies = six_d(line, rest)?,
            other => frame.skipped.push(other.to_string()),
        }
    }
    Ok(frames)
}

/// Joins continuation lines; yields `(1-based line of the record, record text)`.
fn records(text: &str) -> Vec<(usize, String)> {
    let mut out: Vec<(usize, String)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim_end();
        if line.trim_start().starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let continuation = line.starts_with(char::is_whitespace) || line.starts_with('[');
        match out.last_mut() {
            Some((_, rec)) if continuation => rec.push_str(line.trim_start()),
            _ => out.push((i + 1, line.trim_start().to_string())),
        }
    }
    out
}

fn six_d(line: usize, rest: &str) -> Result<Vec<Body>, DtrackError> {
    let malformed = |why: String| DtrackError::Malformed {
        line,
        record: "6d".into(),
        why,
    };
    let (count, mut groups) = match rest.find('[') {
        Some(i) => (rest[..i].trim(), &rest[i..]),
        None => (rest.trim(), ""),
    };
    let n: usize = count.parse().map_err(|_| DtrackError::BadNumber {
        line,
        record: "6d".into(),
        token: count.into(),
        what: "body count",
    })?;
    let mut groups_parsed: Vec<Vec<f64>> = Vec::new();
    loop {
        groups = groups.trim_start();
        if groups.is_empty() {
            break;
        }
        if !groups.starts_with('[') {
            return Err(malformed(format!("expected `[` at `{}`", head(groups))));
        }
        let end = groups.find(']').ok_or_else(|| malformed("unclosed `[`".into()))?;
        let vals = groups[1..end]
            .split_whitespace()
            .map(|t| {
                t.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| DtrackError::BadNumber {
                        line,
                        record: "6d".into(),
                        token: t.into(),
                        what: "number",
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        groups_parsed.push(vals);
        groups = &groups[end + 1..];
    }
    if groups_parsed.len() != 3 * n {
        return Err(malformed(format!(
            "{n} bodies need {} bracket groups, found {}",
            3 * n,
            groups_parsed.len()
        )));
    }
    let mut bodies = Vec::with_capacity(n);
    for (k, g) in groups_parsed.chunks(3).enumerate() {
        let sizes = [g[0].len(), g[1].len(), g[2].len()];
        if sizes != [2, 6, 9] {
            return Err(malformed(format!(
                "body {k}: groups of {sizes:?} values, need [2, 6, 9]"
            )));
        }
        let id = g[0][0];
        if id < 0.0 || id.fract() != 0.0 || id > f64::from(u32::MAX) {
            return Err(malformed(format!("body {k}: id {id} is not a non-negative integer")));
        }
        let b = &g[2];
        bodies.push(Body {
            id: id as u32,
            quality: g[0][1],
            position_mm: [g[1][0], g[1][1], g[1][2]],
            angles_deg: [g[1][3], g[1][4], g[1][5]],
            rotation: [[b[0], b[3], b[6]], [b[1], b[4], b[7]], [b[2], b[5], b[8]]],
        });
    }
    Ok(bodies)
}

fn head(s: &str) -> &str {
    let end = s.char_indices().nth(12).map_or(s.len(), |(i, _)| i);
    &s[..end]
}
