//! Timing of simulated devices: deterministic per-event randomness, the host's feed of sync
//! messages from the simulated bridge ([`SimSyncFeed`]), and the trigger schedule of an h-synced
//! device ([`HTrigger`]).
//!
//! Every random quantity of an event (a pulse's jitter, a message's transport delay, a frame's
//! noise) is drawn from a generator seeded by `(run seed, stream, event index)`, so that two
//! threads that need the same event (every driver's view of sync message 1234) agree without
//! talking, and a run is reproducible whatever the thread scheduling.

use rand::rngs::SmallRng;
use rand::SeedableRng;
use syncscan_core::Stamp;
use syncscan_sync::{Pulse, SimBridge, SyncMessage, Transport};

/// A generator for event `index` of stream `stream` in the run seeded by `seed` (a small,
/// fast generator: thousands are made per second, one per event; not for cryptography).
pub fn event_rng(seed: u64, stream: u64, index: u64) -> SmallRng {
    let mut z = seed ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03);
    // SplitMix64 finalizer: well-mixed seeds for neighbouring indices.
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    SmallRng::seed_from_u64(z ^ (z >> 31))
}

/// A stable stream id from a name (FNV-1a), for [`event_rng`].
pub fn stream_id(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The sync messages of a simulated bridge as one host-side receiver sees them: message `j` is
/// sent at pulse `j`'s edge and arrives after the link's delay (or is lost). [`poll`] returns,
/// in index order, the messages that have arrived by `now`.
///
/// [`poll`]: SimSyncFeed::poll
#[derive(Clone, Debug)]
pub struct SimSyncFeed {
    bridge: SimBridge,
    link: Transport,
    seed: u64,
    next: u64,
}

const SYNC_STREAM: u64 = 0x5359_4e43; // "SYNC"

impl SimSyncFeed {
    /// A feed of `bridge`'s messages over `link`, randomness from `seed`.
    pub fn new(bridge: SimBridge, link: Transport, seed: u64) -> SimSyncFeed {
        SimSyncFeed {
            bridge,
            link,
            seed,
            next: 0,
        }
    }

    /// When message `index` arrives at the host, or `None` if it is lost. The same for every
    /// feed of the same run.
    pub fn arrival_of(&self, index: u64) -> Option<Stamp> {
        let p = self.bridge.pulse(index);
        self.link
            .deliver(p.actual, &mut event_rng(self.seed, SYNC_STREAM, index))
    }

    /// The messages that have arrived by `now` and were not returned before. A message still in
    /// flight holds back the ones after it (the link delivers in order), at most 64 pulses.
    pub fn poll(&mut self, now: Stamp) -> Vec<SyncMessage> {
        let mut out = Vec::new();
        loop {
            let j = self.next;
            let edge = self.bridge.pulse(j).actual;
            if edge > now {
                break;
            }
            match self.arrival_of(j) {
                Some(at) if at <= now => out.push(self.bridge.train().message(j)),
                None => {}
                Some(_) => {
                    // In flight. Give up waiting for it once far later messages are due.
                    let later = self.bridge.pulse(j + 64).actual;
                    if later > now {
                        break;
                    }
                }
            }
            self.next += 1;
        }
        out
    }

    /// The simulated bridge.
    pub fn bridge(&self) -> &SimBridge {
        &self.bridge
    }
}

/// The trigger schedule of a device on one divided output of the bridge.
#[derive(Clone, Debug)]
pub struct HTrigger {
    bridge: SimBridge,
    divider: u64,
    next: u64,
}

impl HTrigger {
    /// The triggers of output `output` of `bridge`; `None` if the output does not exist.
    pub fn new(bridge: SimBridge, output: usize) -> Option<HTrigger> {
        let divider = *bridge.train().dividers().get(output)? as u64;
        Some(HTrigger {
            bridge,
            divider,
            next: 0,
        })
    }

    /// The device's rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.bridge.train().rate_hz() as f64 / self.divider as f64
    }

    /// The next trigger pulse (its true edge is the acquisition instant).
    pub fn next_pulse(&mut self) -> Pulse {
        let p = self.bridge.pulse(self.next * self.divider);
        self.next += 1;
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use syncscan_sync::PulseTrain;

    fn bridge() -> SimBridge {
        SimBridge::new(PulseTrain::new(600, &[12, 20]).unwrap(), 20.0, 3)
    }

    #[test]
    fn feeds_agree_and_deliver_each_message_once_in_order() {
        let link = Transport::default();
        let mut a = SimSyncFeed::new(bridge(), link, 9);
        let mut b = SimSyncFeed::new(bridge(), link, 9);
        let mut got_a = Vec::new();
        let mut t = 0;
        while t < 2_000_000_000 {
            t += 7_000_000;
            got_a.extend(a.poll(Stamp(t)));
        }
        let got_b = b.poll(Stamp(t));
        assert_eq!(got_a, got_b);
        let idx: Vec<u64> = got_a.iter().map(|m| m.pulse_index).collect();
        assert!(idx.windows(2).all(|w| w[0] < w[1]));
        // About 1200 pulses in 2 s, 0.1% lost, the last few in flight.
        assert!(idx.len() > 1150 && idx.len() <= 1201, "{}", idx.len());
        for m in &got_a {
            assert_eq!(m.global, bridge().train().time_of(m.pulse_index));
        }
    }

    #[test]
    fn triggers_follow_the_divider() {
        let mut h = HTrigger::new(bridge(), 1).unwrap();
        assert_eq!(h.rate_hz(), 30.0);
        let p0 = h.next_pulse();
        let p1 = h.next_pulse();
        assert_eq!((p0.index, p1.index), (0, 20));
        assert!((p1.actual - p0.actual - 33_333_333).abs() < 1000);
        assert!(HTrigger::new(bridge(), 5).is_none());
        assert_ne!(stream_id("lsp"), stream_id("tof"));
    }
}
