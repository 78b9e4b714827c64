//! A discrete-event simulation of the sync bridge with one device of each sync kind.
//!
//! Time is simulated: events (pulses, frames, message arrivals) are taken from an
//! [`EventQueue`] in time order, so ten simulated minutes take well under a second. The pieces are
//! reusable on their own: [`SimBridge`] for pulse edges, [`DeviceClock`] for free-running device
//! clocks, [`Transport`] for links, [`SimSyncLink`] as the host's [`SyncBridge`], and the stampers
//! of [`crate::stamp`]. [`SyncScenario`] wires them into the scenario of `syncscan sim sync`:
//!
//! | device | kind | rate | what it reports |
//! | --- | --- | --- | --- |
//! | `profiler` | h-synced | 100 Hz (base 300 Hz / 3) | a 16-bit trigger counter |
//! | `tracker` | s-synced | 100 Hz, own clock | global stamps made with the sync messages it received on a bus |
//! | `tof` | unsynced, clock | 30 Hz, own clock | a 32-bit 10 MHz tick counter (it wraps within 10 minutes) |
//! | `webcam` | unsynced, no clock | 30 Hz, own crystal | nothing: arrival only |
//!
//! Every device's readings go to the host over the default [`Transport`] (2 ms mean latency,
//! 1% delayed by 20 ms, 0.1% lost); the host stamps them and the report compares each stamp with
//! the true acquisition instant, next to naive arrival stamping (the raw arrival time).

use crate::bridge::{PulseTrain, SimBridge, SyncBridge, SyncMessage};
use crate::clock::{DeviceClock, TickRate, Unwrapper};
use crate::error::{BridgeError, ConfigError};
use crate::estimate::Method;
use crate::stamp::{ArrivalStamper, ClockStamper, HSyncConfig, HSyncStamper, SSyncStamper};
use crate::stats::ErrorStats;
use crate::transport::Transport;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::cmp::Ordering;
use std::collections::BinaryHeap;
use syncscan_core::{Stamp, StampMethod};

/// A time-ordered queue of simulation events; events at the same instant come out in the order
/// they were pushed, so runs are deterministic.
#[derive(Debug)]
pub struct EventQueue<E> {
    heap: BinaryHeap<Entry<E>>,
    seq: u64,
}

#[derive(Debug)]
struct Entry<E> {
    at: Stamp,
    seq: u64,
    ev: E,
}

impl<E> PartialEq for Entry<E> {
    fn eq(&self, other: &Self) -> bool {
        (self.at, self.seq) == (other.at, other.seq)
    }
}
impl<E> Eq for Entry<E> {}
impl<E> PartialOrd for Entry<E> {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl<E> Ord for Entry<E> {
    fn cmp(&self, other: &Self) -> Ordering {
        // BinaryHeap is a max-heap: reverse for earliest first.
        (other.at, other.seq).cmp(&(self.at, self.seq))
    }
}

impl<E> Default for EventQueue<E> {
    fn default() -> Self {
        EventQueue {
            heap: BinaryHeap::new(),
            seq: 0,
        }
    }
}

impl<E> EventQueue<E> {
    /// An empty queue.
    pub fn new() -> EventQueue<E> {
        EventQueue::default()
    }

    /// Schedules `ev` at `at`.
    pub fn push(&mut self, at: Stamp, ev: E) {
        self.heap.push(Entry { at, seq: self.seq, ev });
        self.seq += 1;
    }

    /// The earliest event, if any.
    pub fn pop(&mut self) -> Option<(Stamp, E)> {
        self.heap.pop().map(|e| (e.at, e.ev))
    }

    /// When the earliest event is due.
    pub fn peek_time(&self) -> Option<Stamp> {
        self.heap.peek().map(|e| e.at)
    }

    /// Pending events.
    pub fn len(&self) -> usize {
        self.heap.len()
    }

    /// Whether nothing is pending.
    pub fn is_empty(&self) -> bool {
        self.heap.is_empty()
    }
}

/// The host's end of a simulated sync link: messages sent at their pulses through a
/// [`Transport`], received by [`SyncBridge::try_recv`] once the simulated clock has passed their
/// arrival ([`SimSyncLink::advance_to`]).
#[derive(Debug)]
pub struct SimSyncLink {
    transport: Transport,
    rng: StdRng,
    in_flight: EventQueue<SyncMessage>,
    now: Stamp,
}

impl SimSyncLink {
    /// A link over `transport`, its randomness seeded by `seed`.
    pub fn new(transport: Transport, seed: u64) -> SimSyncLink {
        SimSyncLink {
            transport,
            rng: StdRng::seed_from_u64(seed),
            in_flight: EventQueue::new(),
            now: Stamp::MIN,
        }
    }

    /// Sends `msg` at `sent` (it may be lost).
    pub fn send(&mut self, msg: SyncMessage, sent: Stamp) {
        if let Some(at) = self.transport.deliver(sent, &mut self.rng) {
            self.in_flight.push(at, msg);
        }
    }

    /// Moves the simulated clock to `now`.
    pub fn advance_to(&mut self, now: Stamp) {
        self.now = self.now.max(now);
    }
}

impl SyncBridge for SimSyncLink {
    fn try_recv(&mut self) -> Result<Option<SyncMessage>, BridgeError> {
        if self.in_flight.peek_time().is_some_and(|t| t <= self.now) {
            Ok(self.in_flight.pop().map(|(_, m)| m))
        } else {
            Ok(None)
        }
    }
}

/// The h-synced device: triggered by one divided output of the bridge.
#[derive(Clone, Debug, PartialEq)]
pub struct HSyncedDevice {
    /// The bridge output it is wired to (its divider gives its rate).
    pub output: usize,
    /// Width of its trigger counter.
    pub counter_bits: u32,
    /// The counter's value before the first trigger.
    pub counter_start: u64,
    /// Probability that it misses a trigger.
    pub miss_prob: f64,
    /// The device restarts (counter back to 0) at the first trigger after this time, ns.
    pub reset_at_ns: Option<i64>,
    /// Its link to the host.
    pub transport: Transport,
}

/// The s-synced device: its own clock, the bridge's messages on a bus.
#[derive(Clone, Debug, PartialEq)]
pub struct SSyncedDevice {
    /// Its sample rate in its own clock, Hz.
    pub rate_hz: f64,
    /// Its clock.
    pub clock: DeviceClock,
    /// The bus carrying sync messages to it (its floor is the known bus latency).
    pub bus: Transport,
    /// Time from acquisition to the device stamping and sending the reading, ns.
    pub processing_ns: i64,
    /// Its link to the host.
    pub transport: Transport,
}

/// An unsynced device reporting its clock as a wrapping tick counter.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockDevice {
    /// Its frame rate in its own clock, Hz.
    pub rate_hz: f64,
    /// Its clock.
    pub clock: DeviceClock,
    /// Its tick counter's rate, Hz.
    pub tick_hz: u64,
    /// Its tick counter's width, bits.
    pub counter_bits: u32,
    /// At this global time (ns) its clock steps by the given ns (a device restart).
    pub clock_step: Option<(i64, i64)>,
    /// The estimator the host uses.
    pub method: Method,
    /// Its link to the host.
    pub transport: Transport,
}

/// An unsynced device without a clock.
#[derive(Clone, Debug, PartialEq)]
pub struct ArrivalDevice {
    /// Its frame rate in its own crystal, Hz (also the nominal rate used for smoothing).
    pub rate_hz: f64,
    /// Its crystal, as a clock (offset only sets the frame phase).
    pub clock: DeviceClock,
    /// Whether the host smooths stamps with the nominal rate.
    pub smoothing: bool,
    /// Its link to the host.
    pub transport: Transport,
}

/// The scenario of `syncscan sim sync`: a bridge, its links and one device of each kind.
/// Fields are public so tests and other simulators can vary one thing at a time.
#[derive(Clone, Debug, PartialEq)]
pub struct SyncScenario {
    /// The bridge's base rate, Hz.
    pub base_rate_hz: u32,
    /// Divided outputs (output 0 drives the profiler).
    pub dividers: Vec<u32>,
    /// Edge jitter of the pulses (standard deviation), ns.
    pub pulse_jitter_ns: f64,
    /// The link carrying sync messages to the host.
    pub sync_link: Transport,
    /// The h-synced device.
    pub profiler: HSyncedDevice,
    /// The s-synced device.
    pub tracker: SSyncedDevice,
    /// The unsynced device with a clock.
    pub tof: ClockDevice,
    /// The unsynced device without a clock.
    pub webcam: ArrivalDevice,
    /// Readings acquired before this time (ns) are stamped but left out of the statistics, so
    /// they describe the converged state.
    pub warmup_ns: i64,
}

impl Default for SyncScenario {
    /// The realistic defaults (see the module docs), with a 10 s warm-up.
    fn default() -> SyncScenario {
        let link = Transport::default();
        SyncScenario {
            base_rate_hz: 300,
            dividers: vec![3, 10],
            pulse_jitter_ns: 20.0,
            sync_link: Transport {
                floor_ns: 100_000,
                jitter_mean_ns: 50_000.0,
                long_delay_prob: 0.0,
                long_delay_ns: 0,
                loss_prob: 0.001,
            },
            profiler: HSyncedDevice {
                output: 0,
                counter_bits: 16,
                counter_start: 65_000,
                miss_prob: 0.0,
                reset_at_ns: None,
                transport: link,
            },
            tracker: SSyncedDevice {
                rate_hz: 100.0,
                clock: DeviceClock::new(-4_200_000_000, -50.0).with_jitter(200.0),
                bus: Transport {
                    floor_ns: 20_000,
                    jitter_mean_ns: 1_000.0,
                    long_delay_prob: 0.0,
                    long_delay_ns: 0,
                    loss_prob: 0.0,
                },
                processing_ns: 1_000_000,
                transport: link,
            },
            tof: ClockDevice {
                rate_hz: 30.0,
                clock: DeviceClock::new(7_250_000_000, 50.0).with_jitter(1_000.0),
                tick_hz: 10_000_000,
                counter_bits: 32,
                clock_step: None,
                method: Method::Hull,
                transport: link,
            },
            webcam: ArrivalDevice {
                rate_hz: 30.0,
                clock: DeviceClock::new(2_500_000_000, -30.0),
                smoothing: true,
                transport: link,
            },
            warmup_ns: 10_000_000_000,
        }
    }
}

/// One stamped reading: its true acquisition time, the stamp's error and arrival stamping's.
#[derive(Copy, Clone, Debug, PartialEq, Eq)]
pub struct Record {
    /// The true acquisition instant.
    pub truth: Stamp,
    /// Stamp minus truth, ns.
    pub err_ns: i64,
    /// Arrival minus truth, ns.
    pub naive_err_ns: i64,
}

/// What one device's stamps looked like.
#[derive(Clone, Debug)]
pub struct DeviceReport {
    /// The device's name (`profiler`, `tracker`, `tof`, `webcam`).
    pub name: &'static str,
    /// How it is stamped (the JSON `kind`: [`StampMethod::name`]).
    pub kind: StampMethod,
    /// What stamped it (`pulse counter`, `sync messages`, the estimator, `arrival` ...).
    pub stamper: String,
    /// Every stamped reading acquired after the warm-up, in arrival order.
    pub records: Vec<Record>,
    /// Readings that arrived but could not be stamped (before the first sync message).
    pub unstamped: usize,
}

impl DeviceReport {
    /// Statistics of the stamps' errors.
    pub fn errors(&self) -> ErrorStats {
        ErrorStats::of(self.records.iter().map(|r| r.err_ns))
    }

    /// Statistics of arrival stamping's errors on the same readings.
    pub fn naive_errors(&self) -> ErrorStats {
        ErrorStats::of(self.records.iter().map(|r| r.naive_err_ns))
    }

    /// Statistics of the stamps' errors for readings acquired in `[from, to)`.
    pub fn errors_between(&self, from: Stamp, to: Stamp) -> ErrorStats {
        ErrorStats::of(
            self.records
                .iter()
                .filter(|r| r.truth >= from && r.truth < to)
                .map(|r| r.err_ns),
        )
    }
}

/// The result of a run: one report per device, in the order profiler, tracker, tof, webcam.
#[derive(Clone, Debug)]
pub struct SimReport {
    /// Simulated duration, ns.
    pub duration_ns: i64,
    /// Events processed.
    pub events: u64,
    /// The devices.
    pub devices: Vec<DeviceReport>,
}

impl SimReport {
    /// The report of the device of `kind`.
    pub fn device(&self, kind: StampMethod) -> Option<&DeviceReport> {
        self.devices.iter().find(|d| d.kind == kind)
    }
}

#[derive(Debug)]
enum Payload {
    Counter(u64),
    Stamped(Stamp),
    Ticks(u64),
    Nothing,
}

#[derive(Debug)]
enum Ev {
    Pulse(u64),
    HostSync(SyncMessage),
    BusSync(SyncMessage),
    TrackerFrame(u64),
    TrackerSend { truth: Stamp, device_ns: i64 },
    TofFrame(u64),
    WebcamFrame(u64),
    Arrive { dev: usize, truth: Stamp, payload: Payload },
}

const PROFILER: usize = 0;
const TRACKER: usize = 1;
const TOF: usize = 2;
const WEBCAM: usize = 3;

impl SyncScenario {
    /// Checks the scenario without running it.
    pub fn validate(&self) -> Result<PulseTrain, ConfigError> {
        let train = PulseTrain::new(self.base_rate_hz, &self.dividers)?;
        HSyncConfig::for_output(&train, self.profiler.output, 0)?;
        for (name, hz) in [
            ("tracker rate", self.tracker.rate_hz),
            ("tof rate", self.tof.rate_hz),
            ("webcam rate", self.webcam.rate_hz),
        ] {
            if !(hz.is_finite() && hz > 0.0 && hz <= 100_000.0) {
                return Err(ConfigError::OutOfRange {
                    name,
                    value: hz.to_string(),
                    expected: "0 < Hz <= 100000",
                });
            }
        }
        TickRate::hz(self.tof.tick_hz)?;
        Unwrapper::new(self.tof.counter_bits)?;
        Unwrapper::new(self.profiler.counter_bits)?;
        Ok(train)
    }

    /// Runs the scenario for `duration_ns` of simulated time with randomness from `seed`.
    pub fn run(&self, duration_ns: i64, seed: u64) -> Result<SimReport, ConfigError> {
        if duration_ns <= 0 {
            return Err(ConfigError::OutOfRange {
                name: "duration",
                value: duration_ns.to_string(),
                expected: "> 0 ns",
            });
        }
        let train = self.validate()?;
        let end = Stamp(duration_ns);
        let warm = Stamp(self.warmup_ns);
        let bridge = SimBridge::new(train.clone(), self.pulse_jitter_ns, seed ^ 0x5EED_B41D);
        let mut rng = StdRng::seed_from_u64(seed);
        let mut q = EventQueue::new();

        // Host-side stampers.
        let p = &self.profiler;
        let hcfg = HSyncConfig::for_output(&train, p.output, p.transport.floor_ns)?.with_counter_bits(p.counter_bits);
        let mut hsync = HSyncStamper::new(hcfg)?;
        let mut tracker_stamper = SSyncStamper::new(self.tracker.bus.floor_ns);
        let tof_rate = TickRate::hz(self.tof.tick_hz)?;
        let mut tof_stamper = ClockStamper::new(self.tof.method.build(), self.tof.transport.floor_ns)
            .with_ticks(tof_rate, Some(Unwrapper::new(self.tof.counter_bits)?));
        let mut webcam_stamper = ArrivalStamper::new(self.webcam.transport.floor_ns);
        if self.webcam.smoothing {
            webcam_stamper = webcam_stamper.with_nominal_rate(self.webcam.rate_hz, Method::Hull);
        }

        let mut reports: Vec<DeviceReport> = [
            ("profiler", StampMethod::HSynced, "pulse counter".to_string()),
            ("tracker", StampMethod::SSynced, "sync messages".to_string()),
            (
                "tof",
                StampMethod::UnsyncedClock,
                format!("clock estimator ({})", self.tof.method),
            ),
            (
                "webcam",
                StampMethod::UnsyncedArrival,
                if self.webcam.smoothing {
                    "arrival, smoothed (hull)"
                } else {
                    "arrival"
                }
                .to_string(),
            ),
        ]
        .into_iter()
        .map(|(name, kind, stamper)| DeviceReport {
            name,
            kind,
            stamper,
            records: Vec::new(),
            unstamped: 0,
        })
        .collect();

        // Free-running devices: frame k at device time first + k * period.
        let frames = |clock: DeviceClock, rate: f64, phase_ns: i64| {
            let period = 1e9 / rate;
            let first = clock.ideal_ns(Stamp(0)) + phase_ns;
            move |k: u64| {
                let d = first + (k as f64 * period).round() as i64;
                (d, clock.global_at(d))
            }
        };
        let tracker_frame = frames(self.tracker.clock, self.tracker.rate_hz, 1_234_567);
        let tof_frame = frames(self.tof.clock, self.tof.rate_hz, 7_654_321);
        let webcam_frame = frames(self.webcam.clock, self.webcam.rate_hz, 3_333_333);

        q.push(bridge.pulse(0).actual.max(Stamp(0)), Ev::Pulse(0));
        q.push(tracker_frame(0).1, Ev::TrackerFrame(0));
        q.push(tof_frame(0).1, Ev::TofFrame(0));
        q.push(webcam_frame(0).1, Ev::WebcamFrame(0));

        let mut counter = p.counter_start;
        let counter_mask = (1u64 << p.counter_bits) - 1;
        let mut profiler_reset_done = false;
        let mut events = 0u64;
        let out_bit = 1u32 << p.output;

        while let Some((now, ev)) = q.pop() {
            if now > end {
                break;
            }
            events += 1;
            match ev {
                Ev::Pulse(j) => {
                    let pulse = bridge.pulse(j);
                    let msg = train.message(j);
                    if let Some(at) = self.sync_link.deliver(pulse.actual, &mut rng) {
                        q.push(at, Ev::HostSync(msg));
                    }
                    if let Some(at) = self.tracker.bus.deliver(pulse.actual, &mut rng) {
                        q.push(at, Ev::BusSync(msg));
                    }
                    if pulse.mask & out_bit != 0 && !(p.miss_prob > 0.0 && rng.random::<f64>() < p.miss_prob) {
                        if !profiler_reset_done && p.reset_at_ns.is_some_and(|r| now.0 >= r) {
                            profiler_reset_done = true;
                            counter = 0;
                        } else {
                            counter = (counter + 1) & counter_mask;
                        }
                        if let Some(at) = p.transport.deliver(pulse.actual, &mut rng) {
                            q.push(
                                at,
                                Ev::Arrive {
                                    dev: PROFILER,
                                    truth: pulse.actual,
                                    payload: Payload::Counter(counter),
                                },
                            );
                        }
                    }
                    q.push(bridge.pulse(j + 1).actual, Ev::Pulse(j + 1));
                }
                Ev::HostSync(msg) => hsync.on_sync(&msg),
                Ev::BusSync(msg) => {
                    let local = self.tracker.clock.read_ns(now, &mut rng);
                    tracker_stamper.on_sync(local, &msg);
                }
                Ev::TrackerFrame(k) => {
                    let (_, truth) = tracker_frame(k);
                    let device_ns = self.tracker.clock.read_ns(truth, &mut rng);
                    q.push(truth + self.tracker.processing_ns, Ev::TrackerSend { truth, device_ns });
                    q.push(tracker_frame(k + 1).1, Ev::TrackerFrame(k + 1));
                }
                Ev::TrackerSend { truth, device_ns } => {
                    if let Some(stamp) = tracker_stamper.stamp(device_ns) {
                        if let Some(at) = self.tracker.transport.deliver(now, &mut rng) {
                            q.push(
                                at,
                                Ev::Arrive {
                                    dev: TRACKER,
                                    truth,
                                    payload: Payload::Stamped(stamp),
                                },
                            );
                        }
                    } else {
                        reports[TRACKER].unstamped += 1;
                    }
                }
                Ev::TofFrame(k) => {
                    let (_, truth) = tof_frame(k);
                    let mut device_ns = self.tof.clock.read_ns(truth, &mut rng);
                    if let Some((at, step)) = self.tof.clock_step {
                        if truth.0 >= at {
                            device_ns += step;
                        }
                    }
                    let ticks = tof_rate.ns_to_ticks(device_ns) as u64 & ((1u64 << self.tof.counter_bits) - 1);
                    if let Some(at) = self.tof.transport.deliver(truth, &mut rng) {
                        q.push(
                            at,
                            Ev::Arrive {
                                dev: TOF,
                                truth,
                                payload: Payload::Ticks(ticks),
                            },
                        );
                    }
                    q.push(tof_frame(k + 1).1, Ev::TofFrame(k + 1));
                }
                Ev::WebcamFrame(k) => {
                    let (_, truth) = webcam_frame(k);
                    if let Some(at) = self.webcam.transport.deliver(truth, &mut rng) {
                        q.push(
                            at,
                            Ev::Arrive {
                                dev: WEBCAM,
                                truth,
                                payload: Payload::Nothing,
                            },
                        );
                    }
                    q.push(webcam_frame(k + 1).1, Ev::WebcamFrame(k + 1));
                }
                Ev::Arrive { dev, truth, payload } => {
                    let stamp = match payload {
                        Payload::Counter(c) => hsync.stamp(c, now).map(|s| s.stamp),
                        Payload::Stamped(s) => Some(s),
                        Payload::Ticks(t) => Some(tof_stamper.stamp_ticks(t, now)),
                        Payload::Nothing => Some(webcam_stamper.stamp(now)),
                    };
                    let r = &mut reports[dev];
                    match stamp {
                        None => r.unstamped += 1,
                        Some(_) if truth < warm => {}
                        Some(s) => r.records.push(Record {
                            truth,
                            err_ns: s - truth,
                            naive_err_ns: now - truth,
                        }),
                    }
                }
            }
        }
        Ok(SimReport {
            duration_ns,
            events,
            devices: reports,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn queue_orders_by_time_then_insertion() {
        let mut q = EventQueue::new();
        q.push(Stamp(5), 'a');
        q.push(Stamp(1), 'b');
        q.push(Stamp(5), 'c');
        let order: Vec<char> = std::iter::from_fn(|| q.pop().map(|(_, e)| e)).collect();
        assert_eq!(order, vec!['b', 'a', 'c']);
    }

    #[test]
    fn sim_link_delivers_after_arrival_only() {
        let mut l = SimSyncLink::new(Transport::fixed(100), 1);
        let m = SyncMessage {
            pulse_index: 1,
            global: Stamp(0),
            divider_mask: 1,
        };
        l.send(m, Stamp(0));
        l.advance_to(Stamp(99));
        assert_eq!(l.try_recv().unwrap(), None);
        l.advance_to(Stamp(100));
        assert_eq!(l.drain().unwrap(), vec![m]);
    }

    #[test]
    fn rejects_bad_scenarios() {
        let mut s = SyncScenario::default();
        s.profiler.output = 5;
        assert!(s.run(1_000_000_000, 1).is_err());
        assert!(SyncScenario::default().run(0, 1).is_err());
    }
}
