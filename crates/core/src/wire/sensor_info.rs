//! The `SensorInfo` payload.
//!
//! ```text
//! offset size  field
//!   0    1     sensor kind (1 range, 2 pose, 3 image, 4 imu, 5 gnss)
//!   1    1     model tag (0 none, 1 pinhole, 2 polar, 3 light plane, 4 ray table, 5 camera)
//!   2    1     z-depth flag (0 or 1)
//!   3    1     reserved (0)
//!   4    4     name length in bytes (at most 255)
//!   8    8     latency, i64 ns
//!  16  128     local_T_sensor, 16 f64 row-major
//! 144   64     8 f64 model parameters:
//!                pinhole, camera: fx fy cx cy;  polar: angle0 step;
//!                light plane: fx cx nx ny nz offset
//! 208    4     nu (rows) or camera width
//! 212    4     nv (columns) or camera height
//! 216    4     ray table cells (nu * nv for ray tables, else 0)
//! 220    4     reserved (0)
//! 224          name (UTF-8), padded to 8
//!              ray tables: origins [f32; 3] x cells, padded to 8; directions [f32; 3] x cells
//! ```
//! The sensor id and sync kind are those of the message header.

use super::cursor::{pad8, Reader, Writer};
use super::{DecodeError, EncodeError};
use crate::geometry::Pose;
use crate::range::{RangeModel, RayTable, MAX_CELLS};
use crate::sensor::{CameraModel, SensorInfo, SensorKind, SensorModel};
use crate::time::SyncKind;

const FIXED: usize = 224;
/// Longest sensor name, in bytes.
pub const MAX_NAME: usize = 255;

fn table_cells(info: &SensorInfo) -> usize {
    match &info.model {
        SensorModel::Range {
            model: RangeModel::RayTable(t),
            ..
        } => t.origins.len(),
        _ => 0,
    }
}

pub(super) fn payload_len(info: &SensorInfo) -> usize {
    let cells = table_cells(info);
    let mut n = FIXED + pad8(info.name.len());
    if cells > 0 {
        n += pad8(12 * cells) + 12 * cells;
    }
    n
}

pub(super) fn write(info: &SensorInfo, w: &mut Writer<'_>) -> Result<(), EncodeError> {
    if info.name.len() > MAX_NAME {
        return Err(EncodeError::Unrepresentable {
            what: "sensor name",
            detail: format!("{} bytes (max {MAX_NAME})", info.name.len()),
        });
    }
    let mut params = [0.0f64; 8];
    let (tag, z, nu, nv) = match &info.model {
        SensorModel::None => (0u8, false, 0, 0),
        SensorModel::Camera(c) => {
            params[..4].copy_from_slice(&[c.fx, c.fy, c.cx, c.cy]);
            (5, false, c.width, c.height)
        }
        SensorModel::Range { nu, nv, model } => {
            model.validate(*nu, *nv).map_err(|e| EncodeError::Unrepresentable {
                what: "range model",
                detail: e.to_string(),
            })?;
            match model {
                RangeModel::Pinhole {
                    fx,
                    fy,
                    cx,
                    cy,
                    z_depth,
                } => {
                    params[..4].copy_from_slice(&[*fx, *fy, *cx, *cy]);
                    (1, *z_depth, *nu, *nv)
                }
                RangeModel::Polar { angle0, step } => {
                    params[..2].copy_from_slice(&[*angle0, *step]);
                    (2, false, *nu, *nv)
                }
                RangeModel::LightPlane { fx, cx, normal, offset } => {
                    params[..6].copy_from_slice(&[*fx, *cx, normal[0], normal[1], normal[2], *offset]);
                    (3, false, *nu, *nv)
                }
                RangeModel::RayTable(t) => (4, t.z_depth, *nu, *nv),
            }
        }
    };
    let cells = table_cells(info);
    w.u8(info.kind.code());
    w.u8(tag);
    w.u8(z as u8);
    w.u8(0);
    w.u32(info.name.len() as u32);
    w.i64(info.latency_ns);
    for v in info.local_t_sensor.to_row_major() {
        w.f64(v);
    }
    for v in params {
        w.f64(v);
    }
    w.u32(nu);
    w.u32(nv);
    w.u32(cells as u32);
    w.u32(0);
    w.bytes(info.name.as_bytes());
    w.pad8();
    if let SensorModel::Range {
        model: RangeModel::RayTable(t),
        ..
    } = &info.model
    {
        w.bytes(bytemuck::cast_slice(&t.origins));
        w.pad8();
        w.bytes(bytemuck::cast_slice(&t.dirs));
    }
    Ok(())
}

pub(super) fn read(r: &mut Reader<'_>, id: u32, sync: SyncKind) -> Result<SensorInfo, DecodeError> {
    let kind_code = r.u8("sensor kind")?;
    let kind = SensorKind::from_code(kind_code).ok_or(DecodeError::BadField {
        what: "sensor kind",
        value: kind_code as u64,
    })?;
    let tag = r.u8("model tag")?;
    let z = r.u8("z-depth flag")?;
    if z > 1 {
        return Err(DecodeError::BadField {
            what: "z-depth flag",
            value: z as u64,
        });
    }
    let _reserved = r.u8("reserved")?;
    let name_len = r.u32("name length")? as usize;
    if name_len > MAX_NAME {
        return Err(DecodeError::BadField {
            what: "name length",
            value: name_len as u64,
        });
    }
    let latency_ns = r.i64("latency")?;
    let mut m = [0.0; 16];
    for v in &mut m {
        *v = r.f64("local_T_sensor")?;
    }
    let local_t_sensor = Pose::from_row_major(&m)?;
    let mut p = [0.0; 8];
    for v in &mut p {
        *v = r.f64("model parameters")?;
    }
    let nu = r.u32("nu")?;
    let nv = r.u32("nv")?;
    let cells = r.u32("ray table cells")? as usize;
    let _reserved = r.u32("reserved")?;
    let name = std::str::from_utf8(r.bytes(name_len, "sensor name")?)
        .map_err(|_| DecodeError::BadName)?
        .to_owned();
    r.skip_pad8("name padding")?;
    let z_depth = z == 1;
    let range = |model: RangeModel| -> Result<SensorModel, DecodeError> {
        model.validate(nu, nv)?;
        Ok(SensorModel::Range { nu, nv, model })
    };
    if tag != 4 && cells != 0 {
        return Err(DecodeError::BadField {
            what: "ray table cells of a compact model",
            value: cells as u64,
        });
    }
    let model = match tag {
        0 => SensorModel::None,
        1 => range(RangeModel::Pinhole {
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
            z_depth,
        })?,
        2 => range(RangeModel::Polar {
            angle0: p[0],
            step: p[1],
        })?,
        3 => range(RangeModel::LightPlane {
            fx: p[0],
            cx: p[1],
            normal: [p[2], p[3], p[4]],
            offset: p[5],
        })?,
        4 => {
            let grid = (nu as usize).checked_mul(nv as usize).filter(|&c| c <= MAX_CELLS);
            if grid != Some(cells) {
                return Err(DecodeError::BadField {
                    what: "ray table cells",
                    value: cells as u64,
                });
            }
            let origins: &[[f32; 3]] = cast3(r.cast_slice::<f32>(3 * cells, "ray origins")?)?;
            r.skip_pad8("ray origins padding")?;
            let dirs: &[[f32; 3]] = cast3(r.cast_slice::<f32>(3 * cells, "ray directions")?)?;
            range(RangeModel::RayTable(RayTable {
                origins: origins.to_vec(),
                dirs: dirs.to_vec(),
                z_depth,
            }))?
        }
        5 => SensorModel::Camera(CameraModel {
            width: nu,
            height: nv,
            fx: p[0],
            fy: p[1],
            cx: p[2],
            cy: p[3],
        }),
        _ => {
            return Err(DecodeError::BadField {
                what: "model tag",
                value: tag as u64,
            })
        }
    };
    Ok(SensorInfo {
        id,
        name,
        kind,
        sync,
        latency_ns,
        local_t_sensor,
        model,
    })
}

fn cast3(flat: &[f32]) -> Result<&[[f32; 3]], DecodeError> {
    bytemuck::try_cast_slice(flat).map_err(|_| DecodeError::Misaligned { what: "ray table" })
}
