//! Stamping of h-synced devices.

use crate::bridge::{PulseTrain, SyncMessage};
use crate::clock::{CounterEvent, Unwrapper};
use crate::error::ConfigError;
use std::collections::BTreeMap;
use syncscan_core::Stamp;

/// Parameters of [`HSyncStamper`].
#[derive(Copy, Clone, Debug, PartialEq)]
pub struct HSyncConfig {
    /// The device is triggered by the pulses whose index `j` has `j % divider == phase`.
    pub divider: u32,
    /// See `divider`.
    pub phase: u32,
    /// Width of the device's trigger counter (1..=63 bits).
    pub counter_bits: u32,
    /// The bridge's base period, used until two sync messages give the measured one.
    pub base_period_ns: f64,
    /// The floor of the latency from the pulse to the reading's arrival: a reading cannot arrive
    /// earlier than this after its pulse.
    pub min_latency_ns: i64,
    /// How many consecutive readings must point to a later pulse before the match is moved there
    /// (a missed pulse); fewer are taken as late messages.
    pub confirm: u32,
    /// How many sync messages are kept.
    pub history: usize,
    /// The longest delay a reading can have: a "late" (reordered) reading older than this is a
    /// counter reset instead.
    pub max_delay_ns: i64,
}

impl HSyncConfig {
    /// The configuration for a device on divided output `output` of `train`, with a 32-bit
    /// counter and a latency floor of `min_latency_ns`.
    pub fn for_output(train: &PulseTrain, output: usize, min_latency_ns: i64) -> Result<HSyncConfig, ConfigError> {
        let divider = *train.dividers().get(output).ok_or(ConfigError::OutOfRange {
            name: "output",
            value: output.to_string(),
            expected: "an output of the pulse train",
        })?;
        Ok(HSyncConfig {
            divider,
            phase: 0,
            counter_bits: 32,
            base_period_ns: train.period_ns(),
            min_latency_ns,
            confirm: 3,
            history: 4096,
            max_delay_ns: 100_000_000,
        })
    }

    /// The same configuration with a counter of `bits` bits.
    pub fn with_counter_bits(mut self, bits: u32) -> HSyncConfig {
        self.counter_bits = bits;
        self
    }
}

/// One h-synced stamp.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct HSyncStamp {
    /// The global time of the matched pulse: the acquisition instant.
    pub stamp: Stamp,
    /// The matched pulse's index.
    pub pulse_index: u64,
    /// Whether the pulse's sync message was received (else its time is extrapolated from the
    /// nearest received one along the measured period).
    pub from_message: bool,
    /// Whether the counter-to-pulse match changed with this reading (a missed pulse, a reset).
    pub realigned: bool,
}

/// The counts seen among the latest ones of an epoch (a bitmap indexed by the count modulo the
/// window), to tell a late reading, which fills a gap, from a reading after a counter reset,
/// which repeats a count already seen (or goes below the epoch's first).
#[derive(Clone, Debug)]
struct SeenCounts {
    bits: Vec<u64>,
    /// The highest count seen, and the first one of the epoch: counts below it are not gaps.
    top: Option<i64>,
    bottom: i64,
}

impl SeenCounts {
    /// Room for `counts` counts (rounded up to 64, at least 64, at most 2^16).
    fn new(counts: f64) -> SeenCounts {
        let words = if counts.is_finite() {
            (counts / 64.0).ceil().clamp(1.0, 1024.0) as usize
        } else {
            1024
        };
        SeenCounts {
            bits: vec![0; words],
            top: None,
            bottom: 0,
        }
    }

    fn window(&self) -> i64 {
        self.bits.len() as i64 * 64
    }

    fn slot(&self, c: i64) -> (usize, u64) {
        let i = c.rem_euclid(self.window());
        ((i / 64) as usize, 1u64 << (i % 64))
    }

    /// Forgets every count.
    fn clear(&mut self) {
        self.bits.iter_mut().for_each(|w| *w = 0);
        self.top = None;
    }

    /// Whether `c` fills a gap: it is below the highest count, not below the epoch's first,
    /// within the window, and was not seen. A count too old for the window is not known to be a
    /// gap.
    fn is_gap(&self, c: i64) -> bool {
        let Some(top) = self.top else { return false };
        if c > top || c < self.bottom || top.saturating_sub(c) >= self.window() {
            return false;
        }
        let (w, b) = self.slot(c);
        self.bits[w] & b == 0
    }

    /// Records `c`, sliding the window up when it is a new highest count.
    fn insert(&mut self, c: i64) {
        match self.top {
            Some(top) if c > top => {
                if c.saturating_sub(top) >= self.window() {
                    self.bits.iter_mut().for_each(|w| *w = 0);
                } else {
                    // Forget the counts the window slides past (they share slots with the new ones).
                    for x in top + 1..=c {
                        let (w, b) = self.slot(x);
                        self.bits[w] &= !b;
                    }
                }
                self.top = Some(c);
            }
            Some(top) if top.saturating_sub(c) >= self.window() => return,
            Some(_) => {}
            None => {
                self.top = Some(c);
                self.bottom = c;
            }
        }
        let (w, b) = self.slot(c);
        self.bits[w] |= b;
    }
}

/// Matches an h-synced device's trigger counter to the bridge's pulses.
///
/// The device counts the triggers it received; reading `c` was triggered by channel pulse
/// `c + k` for an alignment `k` that is unknown at start and changes when the device misses a
/// pulse or restarts. Each reading proposes an alignment from its arrival time: the last channel
/// pulse at least `min_latency_ns` before the arrival. The match is:
/// - acquired from the first reading (and again after a counter reset);
/// - moved at once to an earlier pulse when a reading proves the current one impossible (it
///   would have arrived before its pulse plus the latency floor);
/// - moved to a later pulse only when `confirm` consecutive readings agree (a missed pulse),
///   since one late message (a long delay) proposes a later pulse too.
///
/// A reading that arrives after a later one (its counter is not above the highest seen) is a
/// late one. A late reading fills a gap (its count was not seen before) and is stamped with the
/// current match; it neither moves the match later nor confirms a move. `confirm` readings in a
/// row that repeat counts already seen (or go below the first one), or one older than
/// `max_delay_ns`, are a counter reset to a value a little below the last one, and the match is
/// acquired again. Counter wrap-around is unwrapped ([`Unwrapper`]). With no pulse missed, every
/// stamp is exactly the global time the bridge stated for the pulse.
#[derive(Clone, Debug)]
pub struct HSyncStamper {
    cfg: HSyncConfig,
    pulses: BTreeMap<u64, Stamp>,
    unwrap: Unwrapper,
    align: Option<i64>,
    pending: Option<(i64, u32)>,
    late_streak: u32,
    /// The highest count seen in this epoch: a reading not above it is late (or a reset).
    max_count: Option<i64>,
    /// The counts seen recently in this epoch, to tell a late reading from a reset.
    seen: SeenCounts,
    realignments: u64,
}

impl HSyncStamper {
    /// A stamper with the given configuration.
    pub fn new(cfg: HSyncConfig) -> Result<HSyncStamper, ConfigError> {
        if cfg.divider == 0 {
            return Err(ConfigError::ZeroDivider { output: 0 });
        }
        if !(cfg.base_period_ns.is_finite() && cfg.base_period_ns > 0.0) {
            return Err(ConfigError::OutOfRange {
                name: "base period",
                value: cfg.base_period_ns.to_string(),
                expected: "> 0 ns",
            });
        }
        let unwrap = Unwrapper::new(cfg.counter_bits)?;
        Ok(HSyncStamper {
            cfg: HSyncConfig {
                confirm: cfg.confirm.max(1),
                history: cfg.history.max(2),
                ..cfg
            },
            pulses: BTreeMap::new(),
            unwrap,
            align: None,
            pending: None,
            late_streak: 0,
            max_count: None,
            // Twice the counts of the longest delay: a reading older than that is reset anyway.
            seen: SeenCounts::new(2.0 * cfg.max_delay_ns as f64 / (cfg.base_period_ns * cfg.divider as f64)),
            realignments: 0,
        })
    }

    /// Records a sync message from the bridge.
    pub fn on_sync(&mut self, msg: &SyncMessage) {
        self.pulses.insert(msg.pulse_index, msg.global);
        while self.pulses.len() > self.cfg.history {
            self.pulses.pop_first();
        }
    }

    /// How often the match moved (missed pulses, resets, a wrong first guess).
    pub fn realignments(&self) -> u64 {
        self.realignments
    }

    fn period(&self) -> f64 {
        match (self.pulses.first_key_value(), self.pulses.last_key_value()) {
            (Some((&j0, &t0)), Some((&j1, &t1))) if j1 > j0 => (t1 - t0) as f64 / (j1 - j0) as f64,
            _ => self.cfg.base_period_ns,
        }
    }

    /// The global time of pulse `j`: from its message, or extrapolated from the nearest one.
    fn pulse_time(&self, j: u64) -> Option<(Stamp, bool)> {
        if let Some(&t) = self.pulses.get(&j) {
            return Some((t, true));
        }
        let below = self.pulses.range(..j).next_back();
        let above = self.pulses.range(j..).next();
        let (&jr, &tr) = match (below, above) {
            (Some(b), Some(a)) => {
                if j - b.0 <= a.0 - j {
                    b
                } else {
                    a
                }
            }
            (Some(b), None) => b,
            (None, Some(a)) => a,
            (None, None) => return None,
        };
        let dj = j as i128 - jr as i128;
        Some((tr + (dj as f64 * self.period()).round() as i64, false))
    }

    /// The last pulse with global time at or before `t`.
    fn pulse_at_or_before(&self, t: Stamp) -> Option<i64> {
        let (&jr, &tr) = self.pulses.range(..).next_back()?;
        let p = self.period();
        let mut j = i64::try_from(jr)
            .ok()?
            .saturating_add(((t - tr) as f64 / p).floor() as i64);
        // Rounding of the period: settle on the exact boundary.
        for _ in 0..4 {
            if j < 0 {
                return None;
            }
            if self.pulse_time(j as u64)?.0 > t {
                j -= 1;
            } else if self.pulse_time((j as u64).saturating_add(1))?.0 <= t {
                j = j.saturating_add(1);
            } else {
                break;
            }
        }
        (j >= 0).then_some(j)
    }

    /// Stamps a reading with trigger counter `counter` that arrived at `arrival`, or `None` while
    /// no sync message has been received.
    pub fn stamp(&mut self, counter: u64, arrival: Stamp) -> Option<HSyncStamp> {
        let (mut c, mut ev) = self.unwrap.unwrap(counter);
        if ev != CounterEvent::Reset && self.max_count.is_some_and(|m| c <= m) {
            ev = CounterEvent::Late;
        }
        let d = self.cfg.divider as i64;
        let ph = self.cfg.phase as i64;
        // A reordered reading is rare; several in a row that repeat counts already seen, or one
        // implausibly old, are a reset to a value a little below the last one.
        //
        // Root cause of a former bug (a CI counterexample, `h_synced_counterexample_from_ci`):
        // this streak used to count every reading below the highest count. At the end of a
        // stream no on-time reading follows the reordered ones to break the streak, so `confirm`
        // late readings in a row (two consecutive ones 20 ms late plus an earlier one) were taken
        // for a reset and the last was re-matched to the pulse before its arrival: 20 pulses off.
        // A late reading fills a gap, its count was never seen; the readings after a reset
        // repeat counts that were. Only those are evidence of a reset now; a gap-filling reading
        // neither extends nor breaks the streak.
        let gap_filling = ev == CounterEvent::Late && self.seen.is_gap(c);
        match ev {
            CounterEvent::Late if gap_filling => {}
            CounterEvent::Late => self.late_streak = self.late_streak.saturating_add(1),
            _ => self.late_streak = 0,
        }
        if ev == CounterEvent::Late {
            let implied = self
                .align
                .and_then(|k| c.checked_add(k)?.checked_mul(d)?.checked_add(ph))
                .and_then(|j| u64::try_from(j).ok())
                .and_then(|j| self.pulse_time(j));
            let too_old = implied.is_some_and(|(t, _)| arrival - t > self.cfg.max_delay_ns);
            if too_old || self.late_streak >= self.cfg.confirm {
                c = self.unwrap.restart(counter);
                ev = CounterEvent::Reset;
                self.late_streak = 0;
            }
        }
        if ev == CounterEvent::Reset {
            self.align = None;
            self.pending = None;
            self.max_count = None;
            self.seen.clear();
        }
        self.max_count = Some(self.max_count.map_or(c, |m| m.max(c)));
        self.seen.insert(c);
        let j_latest = self.pulse_at_or_before(arrival - self.cfg.min_latency_ns)?;
        let proposal = (j_latest - ph).div_euclid(d).saturating_sub(c);
        let mut realigned = false;
        match self.align {
            // The same bug had a second half: the reordered readings at the end of a stream all
            // proposed the same later pulse (they were all 20 ms late), and `confirm` of them
            // moved the match there as if a pulse had been missed. A missed pulse shows in the
            // newest counts; a gap-filling reading was delayed by an unknown amount, so a later
            // pulse is what it proposes anyway: it neither confirms nor cancels a pending move.
            // (An earlier proposal is still a proof, whatever the delay.)
            Some(k) if gap_filling && proposal >= k => {}
            None => {
                realigned = self.realignments > 0 || ev == CounterEvent::Reset;
                self.align = Some(proposal);
            }
            Some(k) if proposal == k => self.pending = None,
            Some(k) if proposal < k => {
                self.align = Some(proposal);
                self.pending = None;
                realigned = true;
            }
            Some(_) => {
                let count = match self.pending {
                    Some((p, n)) if p == proposal => n + 1,
                    _ => 1,
                };
                if count >= self.cfg.confirm {
                    self.align = Some(proposal);
                    self.pending = None;
                    realigned = true;
                } else {
                    self.pending = Some((proposal, count));
                }
            }
        }
        if realigned {
            self.realignments += 1;
        }
        let m = c.checked_add(self.align.expect("set above"))?;
        let j = m.checked_mul(d)?.checked_add(ph)?;
        let j = u64::try_from(j).ok()?;
        let (stamp, from_message) = self.pulse_time(j)?;
        Some(HSyncStamp {
            stamp,
            pulse_index: j,
            from_message,
            realigned,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One step of a scenario: a reading with this counter arriving this long after pulse `j`.
    struct Step {
        pulse: u64,
        counter: u64,
        delay_ns: i64,
    }

    /// Runs readings against a 1 kHz train with divider 2 and checks the matched pulse indices.
    fn check(steps: &[Step], expected: &[u64]) {
        let train = PulseTrain::new(1000, &[2]).unwrap();
        let cfg = HSyncConfig::for_output(&train, 0, 100_000)
            .unwrap()
            .with_counter_bits(8);
        let mut s = HSyncStamper::new(cfg).unwrap();
        let mut got = Vec::new();
        for st in steps {
            for j in 0..=st.pulse + 40 {
                s.on_sync(&train.message(j));
            }
            let arrival = train.time_of(st.pulse) + st.delay_ns;
            let r = s.stamp(st.counter, arrival).unwrap();
            assert_eq!(r.stamp, train.time_of(r.pulse_index));
            got.push(r.pulse_index);
        }
        assert_eq!(got, expected);
    }

    fn steps(v: &[(u64, u64, i64)]) -> Vec<Step> {
        v.iter()
            .map(|&(pulse, counter, delay_ns)| Step {
                pulse,
                counter,
                delay_ns,
            })
            .collect()
    }

    #[test]
    fn plain_matching() {
        check(
            &steps(&[(10, 7, 300_000), (12, 8, 900_000), (14, 9, 150_000)]),
            &[10, 12, 14],
        );
    }

    #[test]
    fn long_delay_does_not_move_the_match() {
        // The second reading arrives 5 ms late (after pulses 14..=16): still pulse 12.
        check(
            &steps(&[(10, 7, 300_000), (12, 8, 5_000_000), (14, 9, 150_000)]),
            &[10, 12, 14],
        );
    }

    #[test]
    fn missed_pulse_is_confirmed_then_followed() {
        // The device misses pulse 14: pulse 16 is its count 9.
        let s = steps(&[
            (10, 7, 300_000),
            (12, 8, 300_000),
            (16, 9, 300_000),
            (18, 10, 300_000),
            (20, 11, 300_000),
            (22, 12, 300_000),
        ]);
        check(&s, &[10, 12, 14, 16, 20, 22]);
    }

    #[test]
    fn counter_wrap_is_seamless() {
        check(
            &steps(&[
                (10, 254, 300_000),
                (12, 255, 300_000),
                (14, 0, 300_000),
                (16, 1, 300_000),
            ]),
            &[10, 12, 14, 16],
        );
    }

    #[test]
    fn reset_reacquires_at_once() {
        check(
            &steps(&[
                (10, 100, 300_000),
                (12, 101, 300_000),
                (40, 0, 300_000),
                (42, 1, 300_000),
            ]),
            &[10, 12, 40, 42],
        );
    }

    #[test]
    fn late_readings_after_the_last_on_time_one_are_not_a_reset() {
        // Counts 15, 18 and 19 arrive 12..21 ms late, after count 20: three late readings in a
        // row with no on-time one between them, but each fills a gap, so none is a reset.
        let mut v: Vec<(u64, u64, i64)> = (7..=20)
            .filter(|c| ![15, 18, 19].contains(c))
            .map(|c| (2 * c - 4, c, 300_000))
            .collect();
        v.extend([(26, 15, 12_000_000), (32, 18, 21_000_000), (34, 19, 20_500_000)]);
        let expected: Vec<u64> = v.iter().map(|s| s.0).collect();
        check(&steps(&v), &expected);
    }

    #[test]
    fn reset_to_a_little_below_is_confirmed_by_repeated_counts() {
        // Counts 100..=110, then the device restarts at 103: counts already seen. The first two
        // look like late readings; the third repeated count in a row confirms the reset.
        let mut v: Vec<(u64, u64, i64)> = (100..=110).map(|c| (2 * c - 190, c, 300_000)).collect();
        v.extend((0..4).map(|i| (32 + 2 * i, 103 + i, 300_000)));
        let mut expected: Vec<u64> = (10..=30).step_by(2).collect();
        expected.extend([16, 18, 36, 38]);
        check(&steps(&v), &expected);
    }

    #[test]
    fn reset_below_the_first_count_is_confirmed() {
        // Counts 100..=105, then a restart at 95: below every count seen, so not gaps either.
        let mut v: Vec<(u64, u64, i64)> = (100..=105).map(|c| (2 * c - 190, c, 300_000)).collect();
        v.extend((0..4).map(|i| (22 + 2 * i, 95 + i, 300_000)));
        check(&steps(&v), &[10, 12, 14, 16, 18, 20, 0, 2, 26, 28]);
    }

    #[test]
    fn seen_counts_slide_with_the_highest() {
        let mut s = SeenCounts::new(100.0); // two words: 128 counts
        assert_eq!(s.window(), 128);
        assert!(!s.is_gap(5));
        s.insert(5);
        s.insert(8);
        assert!(s.is_gap(6) && s.is_gap(7));
        assert!(!s.is_gap(5) && !s.is_gap(8) && !s.is_gap(4) && !s.is_gap(9));
        s.insert(7);
        assert!(s.is_gap(6) && !s.is_gap(7));
        s.insert(5 + 127);
        assert!(s.is_gap(6) && !s.is_gap(5) && !s.is_gap(5 + 126 - 128));
        s.insert(5 + 128);
        assert!(!s.is_gap(5) && s.is_gap(6) && s.is_gap(9) && !s.is_gap(8));
        s.insert(i64::MAX);
        s.insert(i64::MIN);
        assert!(!s.is_gap(i64::MIN) && s.is_gap(i64::MAX - 1) && !s.is_gap(5 + 128));
        s.clear();
        assert!(!s.is_gap(i64::MAX - 1));
        assert_eq!(SeenCounts::new(f64::NAN).window(), 65_536);
        assert_eq!(SeenCounts::new(-3.0).window(), 64);
    }

    #[test]
    fn late_first_reading_is_corrected_by_the_next() {
        check(
            &steps(&[(10, 7, 2_500_000), (12, 8, 300_000), (14, 9, 300_000)]),
            &[12, 12, 14],
        );
    }

    #[test]
    fn missing_messages_are_extrapolated() {
        let train = PulseTrain::new(300, &[3]).unwrap();
        let mut s = HSyncStamper::new(HSyncConfig::for_output(&train, 0, 0).unwrap()).unwrap();
        assert_eq!(s.stamp(0, Stamp(0)), None);
        s.on_sync(&train.message(0));
        s.on_sync(&train.message(300));
        let r = s.stamp(50, train.time_of(150) + 10).unwrap();
        assert_eq!(
            (r.pulse_index, r.from_message, r.stamp),
            (150, false, train.time_of(150))
        );
    }
}
