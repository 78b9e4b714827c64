//! [`PointBatch`]: world points of one range frame together with the sensor origin, so that
//! consumers (surface reconstruction, occupancy mapping) know each point's line of sight.

/// A borrowed batch of world points (zero-copy from the wire).
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct PointBatchView<'a> {
    /// The sensor's optical centre in the world frame when the points were measured.
    pub origin: [f64; 3],
    /// World points (metres).
    pub points: &'a [[f32; 3]],
    /// Per-point intensities in the source's units, one per point, or empty (none measured).
    pub intensity: &'a [f32],
}

impl PointBatchView<'_> {
    /// An owned copy.
    pub fn to_owned(&self) -> PointBatch {
        PointBatch {
            origin: self.origin,
            points: self.points.to_vec(),
            intensity: self.intensity.to_vec(),
        }
    }
}

/// An owned batch of world points and the sensor origin.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointBatch {
    /// The sensor's optical centre in the world frame when the points were measured.
    pub origin: [f64; 3],
    /// World points (metres).
    pub points: Vec<[f32; 3]>,
    /// Per-point intensities, one per point, or empty.
    pub intensity: Vec<f32>,
}

impl PointBatch {
    /// The borrowed view.
    pub fn view(&self) -> PointBatchView<'_> {
        PointBatchView {
            origin: self.origin,
            points: &self.points,
            intensity: &self.intensity,
        }
    }
}
