//! The sync bridge: a pulse train at a base rate with per-device dividers and, at the same
//! instants, sync messages carrying the pulse index and its global time.
//!
//! [`PulseTrain`] is the schedule (pure arithmetic, shared by the bridge, the simulation and the
//! stampers). [`SyncBridge`] is the host-side interface through which stampers receive
//! [`SyncMessage`]s; it is implemented by the simulation ([`crate::sim::SimSyncLink`]) and by the
//! hardware receivers in [`crate::wire`] ([`crate::wire::UdpSyncBridge`],
//! [`crate::wire::FrameDecoder`]). [`SimBridge`] models the electrical side with pulse jitter.

use crate::error::{BridgeError, ConfigError};
use syncscan_core::Stamp;

/// Nanoseconds per second.
pub(crate) const NS_PER_S: i64 = 1_000_000_000;

/// One sync message: the pulse's index, the global time of the pulse and which divided outputs
/// fired with it. The hardware layout is in [`crate::wire`].
#[derive(Copy, Clone, Debug, PartialEq, Eq, Hash)]
pub struct SyncMessage {
    /// Index of the pulse since the bridge started (pulse 0 is at the train's epoch).
    pub pulse_index: u64,
    /// Global time of the pulse, as the bridge states it.
    pub global: Stamp,
    /// Bit `k` is set when divided output `k` fired at this pulse.
    pub divider_mask: u32,
}

/// The bridge's schedule: pulse `j` is at `epoch + floor(j * 1e9 / rate_hz)` ns, and divided
/// output `k` fires at every pulse whose index is a multiple of `dividers[k]`.
///
/// The rate is an integer number of hertz so that pulse times are exact integers of nanoseconds
/// that every party (bridge, simulation, stampers) computes identically.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PulseTrain {
    epoch: Stamp,
    rate_hz: u32,
    dividers: Vec<u32>,
}

impl PulseTrain {
    /// A train at `rate_hz` with one divided output per entry of `dividers` (at most 32, each
    /// at least 1), starting at global time 0.
    pub fn new(rate_hz: u32, dividers: &[u32]) -> Result<PulseTrain, ConfigError> {
        if rate_hz == 0 || rate_hz > 1_000_000 {
            return Err(ConfigError::BaseRate { rate_hz });
        }
        if dividers.len() > 32 {
            return Err(ConfigError::TooManyOutputs { count: dividers.len() });
        }
        if let Some(k) = dividers.iter().position(|&d| d == 0) {
            return Err(ConfigError::ZeroDivider { output: k });
        }
        Ok(PulseTrain {
            epoch: Stamp(0),
            rate_hz,
            dividers: dividers.to_vec(),
        })
    }

    /// The same train with pulse 0 at `epoch`.
    pub fn with_epoch(mut self, epoch: Stamp) -> PulseTrain {
        self.epoch = epoch;
        self
    }

    /// Global time of pulse 0.
    pub fn epoch(&self) -> Stamp {
        self.epoch
    }

    /// The base rate in hertz.
    pub fn rate_hz(&self) -> u32 {
        self.rate_hz
    }

    /// The divider of each output.
    pub fn dividers(&self) -> &[u32] {
        &self.dividers
    }

    /// The base period in nanoseconds (not necessarily an integer).
    pub fn period_ns(&self) -> f64 {
        1e9 / self.rate_hz as f64
    }

    /// The nominal global time of pulse `index`.
    pub fn time_of(&self, index: u64) -> Stamp {
        let ns = (index as i128 * NS_PER_S as i128) / self.rate_hz as i128;
        Stamp(self.epoch.0.saturating_add(ns.min(i64::MAX as i128) as i64))
    }

    /// The last pulse at or before `t`, or `None` before the epoch.
    pub fn index_at_or_before(&self, t: Stamp) -> Option<u64> {
        let dt = t.since(self.epoch);
        if dt < 0 {
            return None;
        }
        // ceil-safe inverse of time_of: the largest j with floor(j*1e9/r) <= dt.
        let j = ((dt as i128 + 1) * self.rate_hz as i128 - 1) / NS_PER_S as i128;
        Some(j as u64)
    }

    /// Which outputs fire at pulse `index` (bit `k` for output `k`).
    pub fn mask(&self, index: u64) -> u32 {
        self.dividers
            .iter()
            .enumerate()
            .filter(|(_, &d)| index % d as u64 == 0)
            .fold(0, |m, (k, _)| m | (1 << k))
    }

    /// The sync message the bridge sends for pulse `index`.
    pub fn message(&self, index: u64) -> SyncMessage {
        SyncMessage {
            pulse_index: index,
            global: self.time_of(index),
            divider_mask: self.mask(index),
        }
    }
}

/// A source of sync messages on the host: the stampers' view of the sync bridge.
///
/// Implemented by the simulation ([`crate::sim::SimSyncLink`]) and by hardware receivers
/// ([`crate::wire::UdpSyncBridge`]); a serial port is read through [`crate::wire::FrameDecoder`].
/// The call never blocks: it returns what has arrived.
pub trait SyncBridge {
    /// The next received sync message, or `None` if none is waiting.
    fn try_recv(&mut self) -> Result<Option<SyncMessage>, BridgeError>;

    /// Every message waiting now, in arrival order.
    fn drain(&mut self) -> Result<Vec<SyncMessage>, BridgeError> {
        let mut out = Vec::new();
        while let Some(m) = self.try_recv()? {
            out.push(m);
        }
        Ok(out)
    }
}

/// One electrical pulse of the simulated bridge.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Pulse {
    /// The pulse index.
    pub index: u64,
    /// The nominal time, which the sync message states.
    pub nominal: Stamp,
    /// When the edge really happened (nominal plus jitter): the acquisition instant of a device
    /// triggered by it.
    pub actual: Stamp,
    /// Which outputs fired.
    pub mask: u32,
}

/// Model of the bridge's electrical side: the pulse train with Gaussian edge jitter.
///
/// The jitter of pulse `j` is a pure function of `(seed, j)`, so any party of a simulation can ask
/// for any pulse in any order and gets the same answer.
#[derive(Clone, Debug)]
pub struct SimBridge {
    train: PulseTrain,
    jitter_ns: f64,
    seed: u64,
}

impl SimBridge {
    /// A simulated bridge driving `train` with edge jitter of `jitter_ns` (standard deviation).
    pub fn new(train: PulseTrain, jitter_ns: f64, seed: u64) -> SimBridge {
        SimBridge {
            train,
            jitter_ns: jitter_ns.max(0.0),
            seed,
        }
    }

    /// The schedule.
    pub fn train(&self) -> &PulseTrain {
        &self.train
    }

    /// Pulse `index`, with its jittered edge time.
    pub fn pulse(&self, index: u64) -> Pulse {
        let nominal = self.train.time_of(index);
        let jitter = if self.jitter_ns > 0.0 {
            (gaussian_hash(self.seed, index) * self.jitter_ns).round() as i64
        } else {
            0
        };
        Pulse {
            index,
            nominal,
            actual: nominal + jitter,
            mask: self.train.mask(index),
        }
    }
}

/// SplitMix64 step: a well-mixed 64-bit hash.
pub(crate) fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal deviate from `(seed, index)` (Box-Muller on two hashed uniforms).
fn gaussian_hash(seed: u64, index: u64) -> f64 {
    let a = splitmix64(seed ^ splitmix64(index));
    let b = splitmix64(a);
    let u1 = ((a >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    let u2 = (b >> 11) as f64 / (1u64 << 53) as f64;
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn pulse_times_and_masks() {
        let t = PulseTrain::new(300, &[3, 10]).unwrap().with_epoch(Stamp(1_000));
        assert_eq!(t.time_of(0), Stamp(1_000));
        assert_eq!(t.time_of(3), Stamp(1_000 + 10_000_000));
        assert_eq!(t.time_of(1), Stamp(1_000 + 3_333_333));
        assert_eq!(t.mask(0), 0b11);
        assert_eq!(t.mask(3), 0b01);
        assert_eq!(t.mask(10), 0b10);
        assert_eq!(t.mask(7), 0);
        assert_eq!(t.index_at_or_before(Stamp(999)), None);
    }

    #[test]
    fn config_is_validated() {
        assert!(matches!(PulseTrain::new(0, &[]), Err(ConfigError::BaseRate { .. })));
        assert!(matches!(
            PulseTrain::new(100, &[1, 0]),
            Err(ConfigError::ZeroDivider { output: 1 })
        ));
        assert!(matches!(
            PulseTrain::new(100, &[1; 33]),
            Err(ConfigError::TooManyOutputs { .. })
        ));
    }

    #[test]
    fn jitter_is_reproducible_and_bounded() {
        let b = SimBridge::new(PulseTrain::new(1000, &[1]).unwrap(), 20.0, 7);
        let mut sum2 = 0.0;
        for j in 0..10_000 {
            let p = b.pulse(j);
            assert_eq!(p, b.pulse(j));
            let e = (p.actual - p.nominal) as f64;
            sum2 += e * e;
        }
        let rms = (sum2 / 10_000.0).sqrt();
        assert!((15.0..25.0).contains(&rms), "rms {rms}");
    }

    proptest! {
        #[test]
        fn index_at_or_before_inverts_time_of(rate in 1u32..100_000, j in 0u64..1_000_000_000, d in 0i64..1_000) {
            let t = PulseTrain::new(rate, &[]).unwrap().with_epoch(Stamp(-5_000));
            let tj = t.time_of(j);
            prop_assert_eq!(t.index_at_or_before(tj), Some(j));
            let next = t.time_of(j + 1);
            let probe = (tj + d).min(next - 1);
            prop_assert_eq!(t.index_at_or_before(probe), Some(j));
        }
    }
}
