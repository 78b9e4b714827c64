//! Transports for simulation and tests: a fixed floor latency, exponential jitter, occasional long
//! delays and message loss.
//!
//! The shape follows what a busy Ethernet or USB link does to small messages: most arrive a little
//! after the floor, a few percent much later (a context switch, a retransmission), some never. The
//! floor is what latency compensation subtracts; the rest is what the estimators must see
//! through.

use rand::Rng;
use rand_distr::{Distribution, Exp};
use syncscan_core::Stamp;

/// A message transport: `arrival = sent + floor + Exp(jitter_mean) [+ long_delay with
/// probability long_delay_prob]`, or lost with probability `loss_prob`.
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct Transport {
    /// The minimum latency, nanoseconds.
    pub floor_ns: i64,
    /// Mean of the exponential jitter on top of the floor, nanoseconds (0: none).
    pub jitter_mean_ns: f64,
    /// Probability that a message is delayed by `long_delay_ns` more.
    pub long_delay_prob: f64,
    /// The extra delay of a long-delayed message, nanoseconds.
    pub long_delay_ns: i64,
    /// Probability that a message is lost.
    pub loss_prob: f64,
}

impl Default for Transport {
    /// The defaults: 2 ms mean latency (0.5 ms floor plus 1.5 ms exponential jitter),
    /// 1% of messages 20 ms late, 0.1% lost.
    fn default() -> Transport {
        Transport {
            floor_ns: 500_000,
            jitter_mean_ns: 1_500_000.0,
            long_delay_prob: 0.01,
            long_delay_ns: 20_000_000,
            loss_prob: 0.001,
        }
    }
}

impl Transport {
    /// A transport with a constant latency and nothing else.
    pub fn fixed(latency_ns: i64) -> Transport {
        Transport {
            floor_ns: latency_ns,
            jitter_mean_ns: 0.0,
            long_delay_prob: 0.0,
            long_delay_ns: 0,
            loss_prob: 0.0,
        }
    }

    /// The mean latency of delivered messages, nanoseconds.
    pub fn mean_latency_ns(&self) -> f64 {
        self.floor_ns as f64 + self.jitter_mean_ns + self.long_delay_prob * self.long_delay_ns as f64
    }

    /// When a message sent at `sent` arrives, or `None` if it is lost.
    pub fn deliver<R: Rng + ?Sized>(&self, sent: Stamp, rng: &mut R) -> Option<Stamp> {
        if self.loss_prob > 0.0 && rng.random::<f64>() < self.loss_prob {
            return None;
        }
        let mut delay = self.floor_ns as f64;
        if self.jitter_mean_ns > 0.0 {
            if let Ok(exp) = Exp::new(1.0 / self.jitter_mean_ns) {
                delay += exp.sample(rng);
            }
        }
        if self.long_delay_prob > 0.0 && rng.random::<f64>() < self.long_delay_prob {
            delay += self.long_delay_ns as f64;
        }
        Some(sent + delay.round() as i64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn default_transport_has_the_stated_shape() {
        let t = Transport::default();
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        let n = 200_000;
        let mut lost = 0;
        let mut long = 0;
        let mut sum = 0.0;
        let mut delivered = 0;
        for _ in 0..n {
            match t.deliver(Stamp(0), &mut rng) {
                None => lost += 1,
                Some(a) => {
                    assert!(a.0 >= t.floor_ns);
                    if a.0 >= t.floor_ns + t.long_delay_ns {
                        long += 1;
                    }
                    sum += a.0 as f64;
                    delivered += 1;
                }
            }
        }
        let mean = sum / delivered as f64;
        assert!((mean - t.mean_latency_ns()).abs() < 30_000.0, "mean {mean}");
        assert!((100..300).contains(&lost), "lost {lost}");
        assert!((1_700..2_300).contains(&long), "long {long}");
    }

    #[test]
    fn fixed_transport_is_exact() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        assert_eq!(Transport::fixed(5).deliver(Stamp(10), &mut rng), Some(Stamp(15)));
    }
}
