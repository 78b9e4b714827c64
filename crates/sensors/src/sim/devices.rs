//! Timing models of simulated devices, one per way of tying a device to the global clock.
//! Each produces the [`Reading`]s a real device of that kind would deliver (arrival time and
//! what the device reports about time, plus the true acquisition instant) and stamps them with
//! the matching stamper of `syncscan-sync`:
//!
//! | model | device | reports | host stamper |
//! | --- | --- | --- | --- |
//! | [`HSyncedTiming`] | triggered by a bridge output | a wrapping trigger counter | [`HSyncStamper`] with the host's sync messages |
//! | [`SSyncedTiming`] | own clock, sync messages on a bus | a global stamp it made with [`SSyncStamper`] | none: the device's stamp |
//! | [`ClockTiming`] | own clock | a wrapping tick counter | [`ClockStamper`] with the hull estimator |
//! | [`ArrivalTiming`] | own crystal, no clock | nothing | [`ArrivalStamper`], smoothed at the nominal rate |
//!
//! Readings lost by the link are skipped (the next one is returned), as a host would never see
//! them.

use syncscan_core::Stamp;
use syncscan_sync::{
    ArrivalStamper, ClockStamper, ConfigError, DeviceClock, HSyncConfig, HSyncStamper, HullEstimator, Method,
    SSyncStamper, SimBridge, TickRate, Transport, Unwrapper,
};

use rand::rngs::SmallRng;

use super::timing::{event_rng, HTrigger, SimSyncFeed};
use super::world::SimWorld;
use crate::reading::{DeviceTime, Reading};
use syncscan_core::Clock;
use syncscan_core::StampMethod;

const NS: f64 = 1e9;

/// A timing model: the readings of a simulated device and the host's stamps for them.
pub trait SimTiming: Send {
    /// How the host stamps this model's readings.
    const METHOD: StampMethod;

    /// Waits for the next reading to arrive (on `clock`) and returns it; readings the link
    /// loses are skipped.
    fn next(&mut self, clock: &mut Clock) -> Reading;

    /// The global stamp of `r`, or `None` while the stamper cannot stamp it.
    fn stamp(&mut self, r: &Reading) -> Option<Stamp>;
}

/// The mask of a wrapping counter of `bits` bits.
fn counter_mask(bits: u32) -> u64 {
    if bits >= 64 {
        u64::MAX
    } else {
        (1u64 << bits) - 1
    }
}

/// Frames at a fixed rate of a device's own clock: frame `k` is taken at device time
/// `dev0 + round(k * period)`, `dev0` being the device's reading at global time 0.
#[derive(Debug)]
struct FrameSchedule {
    clock: DeviceClock,
    period_ns: f64,
    dev0: i64,
    next: u64,
}

impl FrameSchedule {
    fn new(clock: DeviceClock, rate_hz: f64) -> FrameSchedule {
        FrameSchedule {
            clock,
            period_ns: NS / rate_hz,
            dev0: clock.ideal_ns(Stamp(0)),
            next: 0,
        }
    }

    /// The next frame: its index, its device time and its true global instant.
    fn next(&mut self) -> (u64, i64, Stamp) {
        let k = self.next;
        self.next += 1;
        let dev = self.dev0 + (k as f64 * self.period_ns).round() as i64;
        (k, dev, self.clock.global_at(dev))
    }
}

/// A reading taken at `truth` that leaves the device at `leaves` over `link`: `None` when the
/// link loses it, else the reading once it has arrived on `clock`, with the arrival the link
/// delivered it at (what a kernel receive timestamp says), not when this thread got to it
/// ([`Clock::wait_for_arrival`]).
fn arrive(
    link: &Transport,
    leaves: Stamp,
    rng: &mut SmallRng,
    clock: &mut Clock,
    device_time: DeviceTime,
    truth: Stamp,
) -> Option<Reading> {
    let arrival = link.deliver(leaves, rng)?;
    Some(Reading {
        arrival: clock.wait_for_arrival(arrival),
        device_time,
        truth: Some(truth),
    })
}

/// An h-synced device on one output of the world's bridge.
#[derive(Debug)]
pub struct HSyncedTiming {
    trigger: HTrigger,
    stamper: HSyncStamper,
    feed: SimSyncFeed,
    link: Transport,
    readout_ns: i64,
    counter_mask: u64,
    counter: u64,
    seed: u64,
    stream: u64,
    frame: u64,
}

impl HSyncedTiming {
    /// A device on `output`, whose reading leaves the device `readout_ns` after its trigger and
    /// then crosses `link`; its trigger counter has `counter_bits` bits and starts at
    /// `counter_start` (so it wraps early in a run).
    pub fn new(
        world: &SimWorld,
        output: usize,
        readout_ns: i64,
        link: Transport,
        counter_bits: u32,
        counter_start: u64,
        stream: u64,
    ) -> Result<HSyncedTiming, ConfigError> {
        let train = world.bridge.train();
        let mut cfg =
            HSyncConfig::for_output(train, output, readout_ns + link.floor_ns)?.with_counter_bits(counter_bits);
        // A slow device (stereo processing) may deliver long after its trigger.
        cfg.max_delay_ns = cfg
            .max_delay_ns
            .max(4 * (readout_ns + link.floor_ns + link.long_delay_ns));
        let trigger = HTrigger::new(world.bridge.clone(), output).ok_or(ConfigError::OutOfRange {
            name: "output",
            value: output.to_string(),
            expected: "an output of the bridge",
        })?;
        Ok(HSyncedTiming {
            trigger,
            stamper: HSyncStamper::new(cfg)?,
            feed: world.sync_feed(),
            link,
            readout_ns,
            counter_mask: counter_mask(counter_bits),
            counter: counter_start,
            seed: world.seed,
            stream,
            frame: 0,
        })
    }

    /// The trigger rate, Hz.
    pub fn rate_hz(&self) -> f64 {
        self.trigger.rate_hz()
    }
}

/// Truth is the trigger's true edge; the stamp is the global time of the matched pulse.
impl SimTiming for HSyncedTiming {
    const METHOD: StampMethod = StampMethod::HSynced;

    fn next(&mut self, clock: &mut Clock) -> Reading {
        loop {
            let pulse = self.trigger.next_pulse();
            let counter = self.counter & self.counter_mask;
            self.counter = self.counter.wrapping_add(1);
            let mut rng = event_rng(self.seed, self.stream, self.frame);
            self.frame += 1;
            let leaves = pulse.actual + self.readout_ns;
            let device_time = DeviceTime::Counter(counter);
            if let Some(r) = arrive(&self.link, leaves, &mut rng, clock, device_time, pulse.actual) {
                for m in self.feed.poll(r.arrival) {
                    self.stamper.on_sync(&m);
                }
                return r;
            }
        }
    }

    fn stamp(&mut self, r: &Reading) -> Option<Stamp> {
        let DeviceTime::Counter(c) = r.device_time else {
            return None;
        };
        self.stamper.stamp(c, r.arrival).map(|s| s.stamp)
    }
}

/// An s-synced device: samples on its own clock, receives the bridge's sync messages on a bus,
/// stamps each sample itself and sends it after `processing_ns` over a link.
#[derive(Debug)]
pub struct SSyncedTiming {
    samples: FrameSchedule,
    bus: Transport,
    link: Transport,
    bridge: SimBridge,
    stamper: SSyncStamper,
    processing_ns: i64,
    next_msg: u64,
    seed: u64,
    stream: u64,
}

impl SSyncedTiming {
    /// A device sampling at `rate_hz` of its own `clock`.
    pub fn new(
        world: &SimWorld,
        rate_hz: f64,
        clock: DeviceClock,
        bus: Transport,
        processing_ns: i64,
        link: Transport,
        stream: u64,
    ) -> SSyncedTiming {
        SSyncedTiming {
            samples: FrameSchedule::new(clock, rate_hz),
            bus,
            link,
            bridge: world.bridge.clone(),
            stamper: SSyncStamper::new(bus.floor_ns),
            processing_ns,
            next_msg: 0,
            seed: world.seed,
            stream,
        }
    }
}

/// The device has stamped each sample itself (`DeviceTime::Global`); the host keeps that stamp.
impl SimTiming for SSyncedTiming {
    const METHOD: StampMethod = StampMethod::SSynced;

    fn next(&mut self, clock: &mut Clock) -> Reading {
        loop {
            let (k, dev, truth) = self.samples.next();
            let device = self.samples.clock;
            // Messages the device received up to its sample instant (none is lost on the bus).
            loop {
                let p = self.bridge.pulse(self.next_msg);
                let mut rng = event_rng(self.seed, self.stream ^ 0xB05, self.next_msg);
                let at = self.bus.deliver(p.actual, &mut rng).unwrap_or(p.actual);
                let recv = device.read_ns(at, &mut rng);
                if recv > dev {
                    break;
                }
                self.stamper.on_sync(recv, &self.bridge.train().message(self.next_msg));
                self.next_msg += 1;
            }
            let mut rng = event_rng(self.seed, self.stream, k);
            let read = device.read_ns(truth, &mut rng);
            let Some(stamp) = self.stamper.stamp(read) else {
                continue;
            };
            let leaves = truth + self.processing_ns;
            if let Some(r) = arrive(&self.link, leaves, &mut rng, clock, DeviceTime::Global(stamp), truth) {
                return r;
            }
        }
    }

    fn stamp(&mut self, r: &Reading) -> Option<Stamp> {
        match r.device_time {
            DeviceTime::Global(s) => Some(s),
            _ => None,
        }
    }
}

/// An unsynced device with a clock: frames at `rate_hz` of its own clock, stamped mid-exposure
/// with a wrapping tick counter, delivered `readout_ns` later over a link.
#[derive(Debug)]
pub struct ClockTiming {
    frames: FrameSchedule,
    link: Transport,
    ticks: TickRate,
    stamper: ClockStamper<HullEstimator>,
    readout_ns: i64,
    tick_mask: u64,
    seed: u64,
    stream: u64,
}

impl ClockTiming {
    /// A device with `clock`, a `tick_hz` counter of `counter_bits` bits.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        world: &SimWorld,
        rate_hz: f64,
        clock: DeviceClock,
        tick_hz: u64,
        counter_bits: u32,
        readout_ns: i64,
        link: Transport,
        stream: u64,
    ) -> Result<ClockTiming, ConfigError> {
        let ticks = TickRate::hz(tick_hz)?;
        let stamper = ClockStamper::new(HullEstimator::default(), readout_ns + link.floor_ns)
            .with_ticks(ticks, Some(Unwrapper::new(counter_bits)?));
        Ok(ClockTiming {
            frames: FrameSchedule::new(clock, rate_hz),
            link,
            ticks,
            stamper,
            readout_ns,
            tick_mask: counter_mask(counter_bits),
            seed: world.seed,
            stream,
        })
    }
}

/// The stamp is the estimated global time of the frame's device tick count.
impl SimTiming for ClockTiming {
    const METHOD: StampMethod = StampMethod::UnsyncedClock;

    fn next(&mut self, clock: &mut Clock) -> Reading {
        loop {
            let (k, _, truth) = self.frames.next();
            let mut rng = event_rng(self.seed, self.stream, k);
            let read = self.frames.clock.read_ns(truth, &mut rng);
            let ticks = (self.ticks.ns_to_ticks(read) as u64) & self.tick_mask;
            let leaves = truth + self.readout_ns;
            if let Some(r) = arrive(&self.link, leaves, &mut rng, clock, DeviceTime::Ticks(ticks), truth) {
                return r;
            }
        }
    }

    fn stamp(&mut self, r: &Reading) -> Option<Stamp> {
        let DeviceTime::Ticks(t) = r.device_time else {
            return None;
        };
        Some(self.stamper.stamp_ticks(t, r.arrival))
    }
}

/// An unsynced device without a clock: frames at `rate_hz` of its own crystal, delivered
/// `latency_ns` after acquisition over a link; stamped by arrival.
#[derive(Debug)]
pub struct ArrivalTiming {
    frames: FrameSchedule,
    link: Transport,
    stamper: ArrivalStamper,
    latency_ns: i64,
    seed: u64,
    stream: u64,
}

impl ArrivalTiming {
    /// A device whose crystal runs as `crystal` (its offset sets the frame phase).
    pub fn new(
        world: &SimWorld,
        rate_hz: f64,
        crystal: DeviceClock,
        latency_ns: i64,
        link: Transport,
        stream: u64,
    ) -> ArrivalTiming {
        ArrivalTiming {
            frames: FrameSchedule::new(crystal, rate_hz),
            link,
            stamper: ArrivalStamper::new(latency_ns + link.floor_ns).with_nominal_rate(rate_hz, Method::Hull),
            latency_ns,
            seed: world.seed,
            stream,
        }
    }
}

/// The stamp is arrival minus latency, smoothed at the nominal rate.
impl SimTiming for ArrivalTiming {
    const METHOD: StampMethod = StampMethod::UnsyncedArrival;

    fn next(&mut self, clock: &mut Clock) -> Reading {
        loop {
            let (k, _, truth) = self.frames.next();
            let mut rng = event_rng(self.seed, self.stream, k);
            let leaves = truth + self.latency_ns;
            if let Some(r) = arrive(&self.link, leaves, &mut rng, clock, DeviceTime::None, truth) {
                return r;
            }
        }
    }

    fn stamp(&mut self, r: &Reading) -> Option<Stamp> {
        Some(self.stamper.stamp(r.arrival))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Motion, Pace};

    fn world() -> SimWorld {
        SimWorld::builtin("object", Motion::Sweep, 4).unwrap()
    }

    fn errors(mut next: impl FnMut(&mut Clock) -> (Reading, Option<Stamp>), n: usize, skip: usize) -> Vec<i64> {
        let mut clock = Clock::new(Pace::Virtual);
        let mut out = Vec::new();
        for k in 0..n {
            let (r, s) = next(&mut clock);
            if k >= skip {
                if let Some(s) = s {
                    out.push((s - r.truth.unwrap()).abs());
                }
            }
        }
        out.sort_unstable();
        out
    }

    fn p99(v: &[i64]) -> i64 {
        v[(v.len() * 99 / 100).min(v.len() - 1)]
    }

    /// A bridge thread that falls behind in real time (a loaded machine: it was not scheduled
    /// for 400 ms, then each reading costs it a period, so it stays 400 ms late) still stamps
    /// every h-synced reading with its own pulse. When the arrival was the moment the thread got
    /// to a reading, the stamper took the steady lag for missed pulses and moved the match 20
    /// pulses later (the demo's 0.5-3.6 s rgb and lsp stamp errors under load).
    #[test]
    fn a_bridge_running_late_in_real_time_still_matches_each_reading_to_its_pulse() {
        let w = world();
        let mut h = HSyncedTiming::new(&w, 0, 2_000_000, Transport::default(), 16, 65_000, 1).unwrap();
        let period = std::time::Duration::from_secs_f64(1.0 / h.rate_hz());
        let mut clock = Clock::new(Pace::real_time_now());
        let mut worst = 0i64;
        let mut stamped = 0;
        for k in 0..60 {
            if k == 10 {
                std::thread::sleep(std::time::Duration::from_millis(400));
            }
            let r = h.next(&mut clock);
            if let Some(s) = h.stamp(&r) {
                worst = worst.max((s - r.truth.unwrap()).abs());
                stamped += 1;
            }
            if k >= 10 {
                // The reading's work takes the thread a period: the lag does not shrink.
                std::thread::sleep(period);
            }
        }
        assert!(stamped >= 55, "{stamped} of 60 stamped");
        assert!(worst <= 200, "a reading matched to another pulse: {worst} ns off");
    }

    #[test]
    fn each_timing_model_meets_the_sync_targets() {
        let w = world();
        let link = Transport::default();
        let mut h = HSyncedTiming::new(&w, 0, 2_000_000, link, 16, 65_000, 1).unwrap();
        let e = errors(
            |c| {
                let r = h.next(c);
                let s = h.stamp(&r);
                (r, s)
            },
            2000,
            0,
        );
        assert!(e.len() >= 1995 && *e.last().unwrap() <= 200, "h-synced: {:?}", e.last());

        let bus = Transport {
            floor_ns: 20_000,
            jitter_mean_ns: 1_000.0,
            long_delay_prob: 0.0,
            long_delay_ns: 0,
            loss_prob: 0.0,
        };
        let clk = DeviceClock::new(-4_200_000_000, -50.0).with_jitter(200.0);
        let mut s = SSyncedTiming::new(&w, 200.0, clk, bus, 4_000_000, link, 2);
        let e = errors(
            |c| {
                let r = s.next(c);
                let st = s.stamp(&r);
                (r, st)
            },
            4000,
            10,
        );
        assert!(p99(&e) <= 20_000, "s-synced p99 {}", p99(&e));

        let clk = DeviceClock::new(7_250_000_000, 50.0).with_jitter(1_000.0);
        let mut t = ClockTiming::new(&w, 20.0, clk, 10_000_000, 32, 5_000_000, link, 3).unwrap();
        let e = errors(
            |c| {
                let r = t.next(c);
                let st = t.stamp(&r);
                (r, st)
            },
            600,
            200,
        );
        assert!(p99(&e) <= 100_000, "clock p99 {}", p99(&e));

        let clk = DeviceClock::new(1_234_567, 30.0);
        let mut a = ArrivalTiming::new(&w, 20.0, clk, 26_000_000, link, 4);
        let e = errors(
            |c| {
                let r = a.next(c);
                let st = a.stamp(&r);
                (r, st)
            },
            600,
            200,
        );
        // Naive arrival stamping is off by the link's jitter: about 1.5 ms mean, 20 ms at p99.
        assert!(p99(&e) <= 500_000, "arrival p99 {}", p99(&e));
    }
}
