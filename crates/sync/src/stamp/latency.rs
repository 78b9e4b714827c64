//! Per-sensor latency compensation.

use std::collections::HashMap;
use syncscan_core::Stamp;

/// A sensor name that has no latency entry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no calibrated latency for sensor `{0}`")]
pub struct UnknownSensor(pub String);

/// Each sensor's calibrated constant latency: the time from the acquisition instant to the
/// reading's arrival at the protocol bridge on an idle path (exposure readout, processing,
/// minimum transfer time). The protocol bridge subtracts it from arrival times before a stamper
/// sees them.
///
/// Calibrate it as the *floor* of the latency, not its mean: the clock estimators look for the
/// lower boundary of the delays, and a floor leaves the stamp of an idle path exact.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LatencyCompensation {
    table: HashMap<String, i64>,
}

impl LatencyCompensation {
    /// An empty table.
    pub fn new() -> LatencyCompensation {
        LatencyCompensation::default()
    }

    /// Sets `sensor`'s latency in nanoseconds, returning the previous value.
    pub fn set(&mut self, sensor: impl Into<String>, latency_ns: i64) -> Option<i64> {
        self.table.insert(sensor.into(), latency_ns)
    }

    /// `sensor`'s latency in nanoseconds.
    pub fn latency_ns(&self, sensor: &str) -> Option<i64> {
        self.table.get(sensor).copied()
    }

    /// `arrival` moved back by `sensor`'s latency.
    pub fn compensate(&self, sensor: &str, arrival: Stamp) -> Result<Stamp, UnknownSensor> {
        self.latency_ns(sensor)
            .map(|l| arrival - l)
            .ok_or_else(|| UnknownSensor(sensor.to_string()))
    }

    /// The sensors with an entry, in no particular order.
    pub fn sensors(&self) -> impl Iterator<Item = (&str, i64)> {
        self.table.iter().map(|(k, &v)| (k.as_str(), v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn compensates_known_sensors_only() {
        let mut l = LatencyCompensation::new();
        assert_eq!(l.set("tof", 500_000), None);
        assert_eq!(l.compensate("tof", Stamp(2_000_000)), Ok(Stamp(1_500_000)));
        assert_eq!(l.compensate("cam", Stamp(0)), Err(UnknownSensor("cam".into())));
        assert_eq!(l.set("tof", 1), Some(500_000));
        assert_eq!(l.sensors().count(), 1);
    }
}
