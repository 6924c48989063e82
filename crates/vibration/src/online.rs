//! A vibration test on the running table: the test controller (identification, random,
//! sine or replication, exactly the code [`super::rig::SimRig`] runs) on a worker thread,
//! the control loop's side in the runtime's cycle.
//!
//! The two meet in a [`Link`]: two fixed-capacity single-producer single-consumer rings of
//! samples (drives towards the loop, responses back), lock-free and allocation-free, plus a
//! few atomics (worker phase, operator requests, stop). The worker keeps `lag`
//! drives in flight, so its per-frame work (a 4096-point 6×6 equalisation update takes about
//! a millisecond) never delays the cycle: the loop takes one drive and returns one response
//! per cycle and waits for nothing. To the test controller the pipeline is a pure delay of
//! `lag` samples inside the rig, identified with the table's own FRF, so every algorithm
//! sees one consistent linear system.
//!
//! The loop's side, [`LiveSource`], is the runtime's [`Reference`]: it turns the drive
//! (six accelerations) into the motion set-point through the drive integrator of
//! [`super::rig`], reads the control accelerations and specimen channels from the
//! measurements, ramps the drive down on an operator abort or when the worker falls
//! behind, and ends the run when the test ends. Real-time safe: no allocation, no lock, no
//! panic, no blocking (except in lock-step mode, which deterministic simulation uses).

use std::sync::atomic::{AtomicBool, AtomicU64, AtomicU8, AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Duration;

use shaketable_kinematics::Vector6;

use super::rig::{Response, Rig, RigFault, MAX_CHANNELS};
use crate::sequence::Ended;
use shaketable_kinematics::Dof;
use shaketable_motion::cycle::Reference;
use shaketable_motion::cycle::Request;
use shaketable_motion::io::{Measurements, Setpoint};
use shaketable_motion::safety::{Cause, TestControllerFault};

/// A fixed-capacity single-producer single-consumer queue of `W`-wide `f64` records.
/// Values live as bit patterns in atomics, so it needs no unsafe code; push and pop never
/// allocate, lock or wait.
pub struct Ring<const W: usize> {
    slots: Box<[[AtomicU64; W]]>,
    /// Records written (producer only).
    head: AtomicUsize,
    /// Records read (consumer only).
    tail: AtomicUsize,
}

impl<const W: usize> Ring<W> {
    /// A ring holding up to `capacity` records (at least 1).
    pub fn new(capacity: usize) -> Self {
        let slots = (0..capacity.max(1))
            .map(|_| core::array::from_fn(|_| AtomicU64::new(0)))
            .collect();
        Self {
            slots,
            head: AtomicUsize::new(0),
            tail: AtomicUsize::new(0),
        }
    }

    /// Capacity in records.
    fn capacity(&self) -> usize {
        self.slots.len()
    }

    /// Records waiting.
    fn len(&self) -> usize {
        let h = self.head.load(Ordering::Acquire);
        let t = self.tail.load(Ordering::Acquire);
        h.wrapping_sub(t)
    }

    /// True when nothing waits.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Appends `v`; false (and nothing written) when full. Producer side only.
    pub fn push(&self, v: &[f64; W]) -> bool {
        let h = self.head.load(Ordering::Relaxed);
        let t = self.tail.load(Ordering::Acquire);
        if h.wrapping_sub(t) >= self.slots.len() {
            return false;
        }
        if let Some(slot) = self.slots.get(h % self.slots.len()) {
            for (s, x) in slot.iter().zip(v) {
                s.store(x.to_bits(), Ordering::Relaxed);
            }
        }
        self.head.store(h.wrapping_add(1), Ordering::Release);
        true
    }

    /// Takes the oldest record. Consumer side only.
    pub fn pop(&self) -> Option<[f64; W]> {
        let t = self.tail.load(Ordering::Relaxed);
        let h = self.head.load(Ordering::Acquire);
        if h == t {
            return None;
        }
        let mut out = [0.0; W];
        if let Some(slot) = self.slots.get(t % self.slots.len()) {
            for (o, s) in out.iter_mut().zip(slot) {
                *o = f64::from_bits(s.load(Ordering::Relaxed));
            }
        }
        self.tail.store(t.wrapping_add(1), Ordering::Release);
        Some(out)
    }
}

/// Width of a response record: six control accelerations and the specimen channels.
pub const RESPONSE_WIDTH: usize = 6 + MAX_CHANNELS;

/// What the worker is doing.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum WorkerPhase {
    /// Building the test (no drive yet): the loop holds the table at rest.
    Starting = 0,
    /// Drives are in flight; a missing one is a fault.
    Streaming = 1,
    /// Computing between passes (an FRF, a replication iteration): the loop rests the table.
    Busy = 2,
    /// The test ran to its end.
    Done = 3,
    /// An abort limit stopped the test (its drive is already ramped down).
    Aborted = 4,
    /// The test controller failed.
    Failed = 5,
}

impl WorkerPhase {
    fn from_code(c: u8) -> Self {
        match c {
            1 => Self::Streaming,
            2 => Self::Busy,
            3 => Self::Done,
            4 => Self::Aborted,
            5 => Self::Failed,
            _ => Self::Starting,
        }
    }
    /// True once the test has ended (done, aborted or failed).
    pub fn finished(self) -> bool {
        matches!(self, Self::Done | Self::Aborted | Self::Failed)
    }
}

/// The loop and the worker's shared state.
pub struct Link {
    drive: Ring<6>,
    response: Ring<RESPONSE_WIDTH>,
    lag: usize,
    rate: f64,
    channels: usize,
    phase: AtomicU8,
    abort_dof: AtomicU8,
    /// Latest operator request for the worker (a [`Request`] code; 0 = taken).
    request: AtomicU8,
    /// Set by the loop's side when the run ends or the test must stop: the worker's rig
    /// fails its next step.
    stop: AtomicBool,
    /// Loop-side counters.
    underruns: AtomicU64,
    rest_cycles: AtomicU64,
    streamed: AtomicU64,
}

impl Link {
    /// A link for a loop at `rate` Hz with `channels` specimen channels, `lag_s` of drive
    /// in flight (at least 4 samples).
    pub fn new(rate: f64, channels: usize, lag_s: f64) -> Arc<Self> {
        let lag = ((lag_s * rate).round() as usize).max(4);
        Arc::new(Self {
            drive: Ring::new(lag + 1),
            response: Ring::new(2 * lag + 8),
            lag,
            rate,
            channels: channels.min(MAX_CHANNELS),
            phase: AtomicU8::new(WorkerPhase::Starting as u8),
            abort_dof: AtomicU8::new(255),
            request: AtomicU8::new(0),
            stop: AtomicBool::new(false),
            underruns: AtomicU64::new(0),
            rest_cycles: AtomicU64::new(0),
            streamed: AtomicU64::new(0),
        })
    }

    /// Samples in flight between the worker and the loop.
    #[cfg(test)]
    fn lag(&self) -> usize {
        self.lag
    }

    /// The worker's phase.
    pub fn phase(&self) -> WorkerPhase {
        WorkerPhase::from_code(self.phase.load(Ordering::Acquire))
    }

    fn set_phase(&self, p: WorkerPhase) {
        self.phase.store(p as u8, Ordering::Release);
    }

    /// Ends the worker's test: the test ran to its end (`None`) or an abort limit on `dof`
    /// (255: the overall level) stopped it.
    pub fn finish(&self, ended: Ended) {
        match ended {
            Ended::Aborted { dof } => {
                let code = dof.and_then(|d| u8::try_from(d).ok()).unwrap_or(u8::MAX);
                self.abort_dof.store(code, Ordering::Release);
                self.set_phase(WorkerPhase::Aborted);
            }
            Ended::Completed => self.set_phase(WorkerPhase::Done),
        }
    }

    /// The worker failed.
    pub fn fail(&self) {
        self.set_phase(WorkerPhase::Failed);
    }

    /// Stops the worker (its rig fails its next step).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }

    /// True once the loop side has stopped the test.
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// Takes the latest operator request (worker side).
    pub fn take_request(&self) -> Request {
        Request::from_code(self.request.swap(0, Ordering::AcqRel))
    }

    /// Loop-side counters: drives taken, cycles the table rested waiting for the worker
    /// (between passes), drives that were due and missing.
    pub fn counters(&self) -> (u64, u64, u64) {
        (
            self.streamed.load(Ordering::Relaxed),
            self.rest_cycles.load(Ordering::Relaxed),
            self.underruns.load(Ordering::Relaxed),
        )
    }
}

/// Waits until `ready()` or `give_up()`: spins, then yields, then sleeps from 100 µs up to
/// 1 ms (a worker blocked through homing wakes 1000 times a second, not 10 000; the 32 ms
/// of drive in flight cover the longest sleep many times over).
fn wait_until(ready: &mut dyn FnMut() -> bool, give_up: &dyn Fn() -> bool) -> bool {
    let mut n = 0u32;
    let mut nap = Duration::from_micros(100);
    loop {
        if ready() {
            return true;
        }
        if give_up() {
            return false;
        }
        n = n.saturating_add(1);
        if n < 64 {
            core::hint::spin_loop();
        } else if n < 256 {
            std::thread::yield_now();
        } else {
            std::thread::sleep(nap);
            nap = (nap * 2).min(Duration::from_millis(1));
        }
    }
}

/// The worker's side of the link: the table as the test controller's [`Rig`].
pub struct StreamRig {
    link: Arc<Link>,
    /// Drives pushed and responses taken (the difference is in flight).
    pushed: u64,
    taken: u64,
    primed: bool,
}

impl StreamRig {
    /// A rig on `link`, at rest (the first step primes the pipeline).
    pub fn new(link: Arc<Link>) -> Self {
        Self {
            link,
            pushed: 0,
            taken: 0,
            primed: false,
        }
    }

    fn push(&mut self, x: &[f64; 6]) -> Result<(), RigFault> {
        let link = self.link.clone();
        if !wait_until(&mut || link.drive.push(x), &|| link.stopped()) {
            return Err(RigFault::RunEnded);
        }
        self.pushed += 1;
        Ok(())
    }

    fn take(&mut self) -> Result<[f64; RESPONSE_WIDTH], RigFault> {
        let link = self.link.clone();
        let mut got = None;
        if !wait_until(
            &mut || {
                got = link.response.pop();
                got.is_some()
            },
            &|| link.stopped(),
        ) {
            return Err(RigFault::RunEnded);
        }
        self.taken += 1;
        got.ok_or(RigFault::NoResponse)
    }

    /// Rests the table for `seconds` (zero drive, responses discarded), then idles: a
    /// replication pass starts from rest.
    pub fn settle(&mut self, seconds: f64) -> Result<(), RigFault> {
        let n = (seconds * self.link.rate).round() as usize;
        for _ in 0..n {
            self.step(&[0.0; 6])?;
        }
        self.idle();
        Ok(())
    }
}

impl Rig for StreamRig {
    fn rate(&self) -> f64 {
        self.link.rate
    }

    fn channels(&self) -> usize {
        self.link.channels
    }

    fn step(&mut self, drive: &[f64; 6]) -> Result<Response, RigFault> {
        if !self.primed {
            self.link.set_phase(WorkerPhase::Streaming);
            for _ in 0..self.link.lag {
                self.push(&[0.0; 6])?;
            }
            self.primed = true;
        }
        self.push(drive)?;
        let r = self.take()?;
        let mut out = Response::ZERO;
        for (o, v) in out.control.iter_mut().zip(&r) {
            *o = *v;
        }
        for (o, v) in out.channels.iter_mut().zip(r.iter().skip(6)) {
            *o = *v;
        }
        Ok(out)
    }

    fn latency(&self) -> usize {
        self.link.lag
    }

    fn idle(&mut self) {
        // The stream ends here: say so first, so the loop takes the drives still in flight
        // and then rests the table instead of counting the empty ring as late; then take
        // their responses.
        self.link.set_phase(WorkerPhase::Busy);
        while self.taken < self.pushed {
            if self.take().is_err() {
                break;
            }
        }
        self.primed = false;
    }
}

/// The loop's side: the runtime's [`Reference`] for a vibration test.
pub struct LiveSource {
    link: Arc<Link>,
    home: Vector6,
    wc: f64,
    d: [f64; 6],
    v: [f64; 6],
    setpoint: Setpoint,
    /// Envelope on the drive (1 until a ramp-down).
    gain: f64,
    ramp_per_s: f64,
    /// Why the drive is being ramped down (ends the run at zero).
    ending: Option<Cause>,
    /// A response is owed for the drive taken last cycle.
    owed: bool,
    estimate_s: f64,
}

impl LiveSource {
    /// The loop's side of `link` around `home`, drive integrator corner `corner_hz`, an
    /// abort ramp of `abort_ramp_s`, `estimate_s` for progress.
    pub fn new(
        link: Arc<Link>,
        home: Vector6,
        corner_hz: f64,
        abort_ramp_s: f64,
        estimate_s: f64,
    ) -> Self {
        Self {
            link,
            home,
            wc: 2.0 * core::f64::consts::PI * corner_hz,
            d: [0.0; 6],
            v: [0.0; 6],
            setpoint: Setpoint::hold(home),
            gain: 1.0,
            ramp_per_s: 1.0 / abort_ramp_s.max(1e-3),
            ending: None,
            owed: false,
            estimate_s,
        }
    }

    /// Ramps the drive down for `c`; a broken stream (`stop_worker`) also stops the worker
    /// at once, an operator abort lets it ramp its own drive down alongside.
    fn begin_ramp(&mut self, c: Cause, stop_worker: bool) {
        if self.ending.is_none() {
            self.ending = Some(c);
        }
        if stop_worker {
            self.link.stop();
        }
    }

    /// Next drive sample, or `None` when the table rests this cycle.
    fn next_drive(&mut self) -> Option<[f64; 6]> {
        let link = &self.link;
        if let Some(x) = link.drive.pop() {
            return Some(x);
        }
        let phase = link.phase();
        if phase.finished() || self.ending.is_some() {
            return None;
        }
        if phase == WorkerPhase::Streaming {
            link.underruns.fetch_add(1, Ordering::Relaxed);
            self.begin_ramp(
                Cause::TestController {
                    kind: TestControllerFault::Behind,
                },
                true,
            );
        }
        None
    }
}

impl Drop for LiveSource {
    fn drop(&mut self) {
        self.link.stop();
    }
}

impl Reference for LiveSource {
    fn duration(&self) -> f64 {
        self.estimate_s
    }

    fn sample(&self, _t: f64) -> Setpoint {
        self.setpoint
    }

    fn live(&self) -> bool {
        true
    }

    /// Lock-step simulation: the next cycle has its drive sample (or the test has ended),
    /// or it owes a response that a worker no longer streaming waits for (the end of a pass:
    /// that cycle rests the table, exactly once per pass, so the run stays deterministic);
    /// and there is room for the response.
    fn ready(&self) -> bool {
        let link = &self.link;
        let phase = link.phase();
        let drive = !link.drive.is_empty() || phase.finished() || self.ending.is_some();
        let deliver = self.owed && phase != WorkerPhase::Streaming;
        let room = !self.owed || link.response.len() < link.response.capacity() || link.stopped();
        (drive || deliver) && room
    }

    fn request(&mut self, r: Request) {
        match r {
            Request::Abort => {
                self.link.request.store(r as u8, Ordering::Release);
                // The test's own abort: its drive ramps down over the abort ramp and the run
                // ends with the test's cause, marked as the operator's (a normal stop).
                self.begin_ramp(
                    Cause::TestAbort {
                        dof: None,
                        by_operator: true,
                    },
                    false,
                );
            }
            Request::Pause | Request::Resume => {
                self.link.request.store(r as u8, Ordering::Release);
            }
            _ => {}
        }
    }

    fn advance(&mut self, _t: f64, _dt: f64, m: &Measurements) -> Option<Cause> {
        // The drive is a sequence of samples at the loop rate: integrate it on that time base,
        // not on the measured period. After an overrun (a cycle late, deadlines skipped) the
        // test just plays one sample later; integrating one random sample over the long
        // period instead would leave a velocity step in the set-point that the drive's later
        // samples never cancel (seen: 10 mm of tracking error after a 10 ms host stall).
        let dt = 1.0 / self.link.rate;
        // The response to last cycle's drive.
        if self.owed {
            self.owed = false;
            let mut r = [0.0; RESPONSE_WIDTH];
            for (o, v) in r.iter_mut().zip(m.control_accelerations()) {
                *o = v;
            }
            for (o, v) in r.iter_mut().skip(6).zip(m.specimen.values) {
                *o = v;
            }
            let pushed = self.link.response.push(&r);
            if !pushed && self.ending.is_none() {
                self.begin_ramp(
                    Cause::TestController {
                        kind: TestControllerFault::Unresponsive,
                    },
                    true,
                );
            }
        }
        let drive = self.next_drive();
        let phase = self.link.phase();
        let x = match drive {
            Some(x) => {
                // Responses keep flowing during a ramp-down so the worker never waits.
                self.owed = true;
                self.link.streamed.fetch_add(1, Ordering::Relaxed);
                x
            }
            None => {
                self.link.rest_cycles.fetch_add(1, Ordering::Relaxed);
                [0.0; 6]
            }
        };
        if self.ending.is_some() {
            self.gain = (self.gain - self.ramp_per_s * dt).max(0.0);
        }
        // Drive integrator (as the simulated rig's): d̈ = a − √2 ω_c ḋ − ω_c² d.
        let (wc, z2) = (self.wc, core::f64::consts::SQRT_2);
        let mut acc = [0.0; 6];
        for (((a, d), v), u) in acc.iter_mut().zip(&self.d).zip(&self.v).zip(&x) {
            let u = if u.is_finite() { *u * self.gain } else { 0.0 };
            *a = u - z2 * wc * v - wc * wc * d;
        }
        self.setpoint = Setpoint {
            pose: self.home + Vector6::from(self.d),
            rates: Vector6::from(self.v),
            accel: Vector6::from(acc),
        };
        for ((d, v), a) in self.d.iter_mut().zip(self.v.iter_mut()).zip(&acc) {
            *v += a * dt;
            *d += *v * dt;
        }
        // Ends: the operator's or a fault's ramp reached zero; the worker finished and its
        // last drive has been played.
        if let Some(c) = self.ending {
            if self.gain <= 0.0 {
                self.link.stop();
                return Some(c);
            }
            return None;
        }
        if phase.finished() && self.link.drive.is_empty() {
            self.link.stop();
            return Some(match phase {
                WorkerPhase::Aborted => Cause::TestAbort {
                    dof: Dof::from_index(usize::from(self.link.abort_dof.load(Ordering::Acquire))),
                    by_operator: false,
                },
                WorkerPhase::Failed => Cause::TestController {
                    kind: TestControllerFault::Failed,
                },
                _ => Cause::ProfileEnd,
            });
        }
        None
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::time::Instant;

    /// The runtime's lag (`runtime::source::TEST_LAG_S`).
    const TEST_LAG: f64 = 0.032;

    #[test]
    fn ring_keeps_order_and_capacity() {
        let r: Ring<2> = Ring::new(3);
        assert!(r.push(&[1.0, 2.0]));
        assert!(r.push(&[3.0, 4.0]));
        assert!(r.push(&[5.0, 6.0]));
        assert!(!r.push(&[7.0, 8.0]), "a full ring refuses");
        assert_eq!(r.len(), 3);
        assert_eq!(r.pop(), Some([1.0, 2.0]));
        assert!(r.push(&[7.0, 8.0]));
        assert_eq!(r.pop(), Some([3.0, 4.0]));
        assert_eq!(r.pop(), Some([5.0, 6.0]));
        assert_eq!(r.pop(), Some([7.0, 8.0]));
        assert_eq!(r.pop(), None);
    }

    #[test]
    fn ring_across_threads_loses_nothing() {
        let r: Arc<Ring<1>> = Arc::new(Ring::new(7));
        let p = r.clone();
        let n = 200_000u32;
        let h = std::thread::spawn(move || {
            for i in 0..n {
                while !p.push(&[f64::from(i)]) {
                    std::hint::spin_loop();
                }
            }
        });
        let mut next = 0u32;
        while next < n {
            if let Some([v]) = r.pop() {
                assert_eq!(v, f64::from(next));
                next += 1;
            }
        }
        h.join().unwrap();
        assert!(r.is_empty());
    }

    /// The worker sees the loop's measurements `lag` samples after the drives it sent,
    /// and the loop's set-point integrates the drive it took.
    #[test]
    fn the_pipeline_is_a_pure_delay_of_lag_samples() {
        let link = Link::new(1000.0, 0, 0.004);
        let lag = link.lag();
        assert_eq!(lag, 4);
        // A corner far below the test's 50 ms: the set-point acceleration is the drive.
        let mut src = LiveSource::new(link.clone(), Vector6::zeros(), 1e-6, 0.5, 1.0);
        let w = link.clone();
        let worker = std::thread::spawn(move || {
            let mut rig = StreamRig::new(w.clone());
            let mut seen = Vec::new();
            for k in 0..50 {
                let r = rig.step(&[f64::from(k), 0.0, 0.0, 0.0, 0.0, 0.0]).unwrap();
                seen.push(r.control[0]);
            }
            rig.idle();
            w.finish(Ended::Completed);
            seen
        });
        // The "table": measures last cycle's drive as its acceleration x.
        let mut m = Measurements::zero();
        let mut end = None;
        let mut k = 0;
        while end.is_none() && k < 10_000 {
            // In lock-step, as the simulation's loop runs it: each cycle once ready.
            let t0 = Instant::now();
            while !src.ready() && t0.elapsed() < Duration::from_secs(10) {
                std::thread::yield_now();
            }
            end = src.advance(k as f64 * 1e-3, 1e-3, &m);
            m.platform.acceleration.x = src.sample(0.0).accel[0];
            k += 1;
        }
        assert_eq!(end, Some(Cause::ProfileEnd));
        let seen = worker.join().unwrap();
        // Response k answers the drive taken in cycle k, and the first `lag` drives were
        // the priming zeros: the worker sees its drive j back at step j + lag.
        for (k, v) in seen.iter().enumerate() {
            let expect = k.saturating_sub(lag) as f64;
            assert!((v - expect).abs() < 1e-4, "step {k}: {v} vs {expect}");
        }
    }

    /// The loop's side alone: the worker primes the pipeline and then keeps it full with
    /// a constant drive.
    fn streaming() -> (Arc<Link>, LiveSource, std::thread::JoinHandle<()>) {
        let link = Link::new(1000.0, 0, 0.004);
        let src = LiveSource::new(link.clone(), Vector6::zeros(), 0.25, 0.5, 10.0);
        let w = link.clone();
        let h = std::thread::spawn(move || {
            let mut rig = StreamRig::new(w.clone());
            while rig.step(&[1.0; 6]).is_ok() {}
        });
        (link, src, h)
    }

    #[test]
    fn an_operator_abort_ramps_the_drive_to_zero_within_the_abort_ramp() {
        let (link, mut src, h) = streaming();
        let m = Measurements::zero();
        // As the lock-step driver runs it: each cycle once the source is ready.
        let lockstep = |src: &mut LiveSource, t: f64| {
            let t0 = Instant::now();
            while !src.ready() && t0.elapsed() < Duration::from_secs(10) {
                std::thread::yield_now();
            }
            src.advance(t, 1e-3, &m)
        };
        for k in 0..200 {
            assert_eq!(lockstep(&mut src, k as f64 * 1e-3), None);
        }
        src.request(Request::Abort);
        assert_eq!(
            link.take_request(),
            Request::Abort,
            "forwarded to the worker"
        );
        assert!(
            !link.stopped(),
            "the worker ramps its own drive down alongside"
        );
        let mut end = None;
        let mut cycles = 0;
        while end.is_none() && cycles < 2000 {
            end = lockstep(&mut src, 0.0);
            cycles += 1;
        }
        assert_eq!(
            end,
            Some(Cause::TestAbort {
                dof: None,
                by_operator: true
            })
        );
        assert!(
            (499..=501).contains(&cycles),
            "{cycles} cycles to zero drive"
        );
        assert!(link.stopped());
        h.join().unwrap();
    }

    #[test]
    fn a_late_worker_on_the_real_clock_ramps_down_with_its_own_cause() {
        let link = Link::new(1000.0, 0, 0.004);
        let mut src = LiveSource::new(link.clone(), Vector6::zeros(), 0.25, 0.5, 10.0);
        // The worker streams four drives and then stops feeding the loop.
        link.set_phase(WorkerPhase::Streaming);
        for _ in 0..4 {
            assert!(link.drive.push(&[1.0; 6]));
        }
        let m = Measurements::zero();
        let mut end = None;
        let mut cycles = 0;
        while end.is_none() && cycles < 2000 {
            end = src.advance(0.0, 1e-3, &m);
            cycles += 1;
        }
        assert_eq!(
            end,
            Some(Cause::TestController {
                kind: TestControllerFault::Behind,
            })
        );
        assert_eq!(link.counters().2, 1, "one late sample, then the ramp");
        assert!(cycles < 510, "{cycles}");
    }

    #[test]
    fn while_the_worker_computes_the_loop_rests_the_table() {
        let link = Link::new(1000.0, 0, 0.004);
        let mut src = LiveSource::new(link.clone(), Vector6::zeros(), 0.25, 0.5, 10.0);
        link.set_phase(WorkerPhase::Busy);
        let m = Measurements::zero();
        for _ in 0..100 {
            assert_eq!(src.advance(0.0, 1e-3, &m), None);
            assert_eq!(src.sample(0.0).accel, Vector6::zeros());
        }
        assert_eq!(link.counters(), (0, 100, 0));
        link.finish(Ended::Aborted { dof: Some(3) });
        assert_eq!(
            src.advance(0.0, 1e-3, &m),
            Some(Cause::TestAbort {
                dof: Some(Dof::Roll),
                by_operator: false,
            })
        );
    }

    /// Regression: the end of a pass (the worker drains what is in flight) on the real
    /// clock once read as a late drive and aborted the test.
    #[test]
    fn the_end_of_a_pass_rests_the_table_instead_of_faulting() {
        let link = Link::new(1000.0, 0, TEST_LAG);
        let mut src = LiveSource::new(link.clone(), Vector6::zeros(), 0.25, 0.5, 10.0);
        let w = link.clone();
        let worker = std::thread::spawn(move || {
            let mut rig = StreamRig::new(w.clone());
            for _ in 0..200 {
                rig.step(&[1.0; 6]).unwrap();
            }
            rig.idle();
            // "Computing" between passes.
            std::thread::sleep(Duration::from_millis(50));
            for _ in 0..200 {
                rig.step(&[1.0; 6]).unwrap();
            }
            rig.idle();
            w.finish(Ended::Completed);
        });
        let m = Measurements::zero();
        let mut end = None;
        let t0 = Instant::now();
        while end.is_none() && t0.elapsed() < Duration::from_secs(20) {
            end = src.advance(0.0, 1e-3, &m);
            // Paced like the 1 kHz loop, waiting on nothing.
            std::thread::sleep(Duration::from_millis(1));
        }
        worker.join().unwrap();
        assert_eq!(end, Some(Cause::ProfileEnd));
        let (streamed, rest, late) = link.counters();
        assert_eq!(late, 0, "{streamed} streamed, {rest} at rest");
        assert!(rest > 0, "the table rested while the worker computed");
        assert_eq!(streamed, 2 * (200 + link.lag() as u64));
    }

    /// The drive is integrated per sample: a late cycle (the measured period 10× the
    /// nominal one) plays the same set-point sequence, one sample later in wall time.
    #[test]
    fn an_overrun_does_not_change_the_set_point_sequence() {
        let run = |late_at: Option<usize>| {
            let link = Link::new(1000.0, 0, 0.004);
            let mut src = LiveSource::new(link.clone(), Vector6::zeros(), 0.25, 0.5, 10.0);
            link.set_phase(WorkerPhase::Streaming);
            let m = Measurements::zero();
            let mut out = Vec::new();
            for k in 0..5 {
                assert!(link.drive.push(&[f64::from(k as u8) - 2.0; 6]));
                let dt = if Some(k) == late_at { 0.01 } else { 0.001 };
                src.advance(0.0, dt, &m);
                // Keep the response ring from filling.
                let _ = link.response.pop();
                out.push(src.sample(0.0));
            }
            out
        };
        assert_eq!(run(None), run(Some(2)));
    }
}
