//! `[buffers]`: slots of the sensor buffers, the mesh slot capacity and the trusted owners.

use serde::Deserialize;

use super::errors::{positive_int, ConfigError, Ctx, S};

/// `[buffers]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawBuffers {
    slots: Option<S<i64>>,
    mesh_capacity_mib: Option<S<i64>>,
    trust_uids: Option<S<Vec<S<i64>>>>,
}

/// `[buffers]`, validated, with its defaults.
pub(super) struct Buffers {
    /// Slots of a sensor buffer that does not give its own.
    pub(super) default_slots: u32,
    /// Slot capacity of mesh buffers, bytes.
    pub(super) mesh_capacity: usize,
    /// Trusted owners besides the run's own uid, without repeats.
    pub(super) trust_uids: Vec<u32>,
}

/// Validates `[buffers]` (absent: every default).
pub(super) fn validate(cx: &Ctx<'_>, buffers: Option<&RawBuffers>) -> Result<Buffers, ConfigError> {
    let mut default_slots = 16u32;
    let mut mesh_capacity = 1usize << 20;
    let mut trust_uids = Vec::new();
    if let Some(b) = buffers {
        if let Some(s) = &b.slots {
            default_slots = positive_int(cx, s, "buffers.slots", syncscan_shm::MAX_SLOTS as i64)?;
            if default_slots < syncscan_shm::MIN_SLOTS {
                return Err(cx.err(
                    s.span(),
                    "buffers.slots",
                    format!("must be at least {}", syncscan_shm::MIN_SLOTS),
                ));
            }
        }
        if let Some(m) = &b.mesh_capacity_mib {
            mesh_capacity = (positive_int(cx, m, "buffers.mesh_capacity_mib", 1024)? as usize) << 20;
        }
        if let Some(list) = &b.trust_uids {
            if list.get_ref().len() > syncscan_shm::TrustUids::MAX {
                return Err(cx.err(
                    list.span(),
                    "buffers.trust_uids",
                    format!("at most {} uids", syncscan_shm::TrustUids::MAX),
                ));
            }
            for u in list.get_ref() {
                let v = *u.get_ref();
                let uid = u32::try_from(v)
                    .map_err(|_| cx.err(u.span(), "buffers.trust_uids", format!("{v} is not a uid")))?;
                if !trust_uids.contains(&uid) {
                    trust_uids.push(uid);
                }
            }
        }
    }
    Ok(Buffers {
        default_slots,
        mesh_capacity,
        trust_uids,
    })
}
