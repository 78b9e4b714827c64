//! Stamping of s-synced devices.

use crate::bridge::SyncMessage;
use std::collections::VecDeque;
use syncscan_core::Stamp;

/// Stamps with the sync messages a device received on a deterministic bus: each message gives a
/// pair `(device time of receipt, global time of the pulse + bus latency)`, and a device time is
/// mapped by linear interpolation between the two pairs around it (or extrapolation along the
/// rate over all kept pairs, beyond them).
///
/// It runs where the device's clock is read: in the device (which then sends global stamps) or in
/// the protocol bridge, if the device reports its receive times. Pairs must come in increasing
/// device time; a device time that goes backwards by more than a second is a device reset and
/// clears the pairs.
#[derive(Clone, Debug)]
pub struct SSyncStamper {
    bus_latency_ns: i64,
    capacity: usize,
    pairs: VecDeque<(i64, Stamp)>,
}

impl SSyncStamper {
    /// A stamper for a bus with constant latency `bus_latency_ns`, keeping the last 64 pairs.
    pub fn new(bus_latency_ns: i64) -> SSyncStamper {
        SSyncStamper::with_capacity(bus_latency_ns, 64)
    }

    /// A stamper keeping the last `capacity` pairs (at least 2).
    pub fn with_capacity(bus_latency_ns: i64, capacity: usize) -> SSyncStamper {
        SSyncStamper {
            bus_latency_ns,
            capacity: capacity.max(2),
            pairs: VecDeque::new(),
        }
    }

    /// Records that the device received `msg` when its clock read `device_recv_ns`.
    pub fn on_sync(&mut self, device_recv_ns: i64, msg: &SyncMessage) {
        if let Some(&(last, _)) = self.pairs.back() {
            if device_recv_ns <= last {
                if device_recv_ns < last.saturating_sub(1_000_000_000) {
                    self.pairs.clear();
                } else {
                    return;
                }
            }
        }
        if self.pairs.len() == self.capacity {
            self.pairs.pop_front();
        }
        self.pairs.push_back((device_recv_ns, msg.global + self.bus_latency_ns));
    }

    /// Pairs kept now.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// Whether no message has been received (nothing can be stamped).
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The global time at which the device clock read `device_ns`, or `None` before any message.
    pub fn stamp(&self, device_ns: i64) -> Option<Stamp> {
        let n = self.pairs.len();
        let first = *self.pairs.front()?;
        let last = *self.pairs.back()?;
        let i = self.pairs.partition_point(|p| p.0 <= device_ns);
        let (a, b, anchor) = if 0 < i && i < n {
            (self.pairs[i - 1], self.pairs[i], self.pairs[i - 1])
        } else if n >= 2 {
            (first, last, if i == 0 { first } else { last })
        } else {
            return Some(first.1 + device_ns.saturating_sub(first.0));
        };
        let num = (device_ns as i128 - anchor.0 as i128) * (b.1 .0 as i128 - a.1 .0 as i128);
        let den = b.0 as i128 - a.0 as i128;
        let delta = if den > 0 {
            num / den
        } else {
            device_ns as i128 - anchor.0 as i128
        };
        Some(Stamp(
            anchor
                .1
                 .0
                .saturating_add(delta.clamp(i64::MIN as i128, i64::MAX as i128) as i64),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(g: i64) -> SyncMessage {
        SyncMessage {
            pulse_index: 0,
            global: Stamp(g),
            divider_mask: 0,
        }
    }

    #[test]
    fn interpolates_between_and_extrapolates_beyond() {
        let mut s = SSyncStamper::new(10);
        assert_eq!(s.stamp(0), None);
        s.on_sync(1_000, &m(100));
        assert_eq!(s.stamp(1_500), Some(Stamp(610)));
        s.on_sync(3_000, &m(2_100)); // device and global advance at the same rate
        s.on_sync(5_000, &m(4_102)); // a slightly fast global (or slow device)
        assert_eq!(s.stamp(2_000), Some(Stamp(1_110)));
        assert_eq!(s.stamp(4_000), Some(Stamp(3_111)));
        assert_eq!(s.stamp(7_000), Some(Stamp(6_113)));
        assert_eq!(s.stamp(0), Some(Stamp(-890)));
        s.on_sync(4_000, &m(0)); // out of order: ignored
        assert_eq!(s.len(), 3);
        s.on_sync(-5_000_000_000, &m(9)); // device reset
        assert_eq!(s.len(), 1);
    }
}
