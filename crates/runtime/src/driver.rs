//! Drives a [`Runtime`] on its [`Hardware`]: the fixed-rate loop with absolute deadlines (overruns counted, missed deadlines skipped, never queued),
//! operator/signal requests through an atomic, and a lock-free status block for the operator
//! socket and the progress bar.

use std::sync::atomic::{AtomicBool, AtomicU16, AtomicU64, AtomicU8, Ordering};
use std::sync::Arc;

use shaketable_canbus::clock::{Clock, ManualClock};

use super::engine::{Outcome, Runtime};
use super::hardware::Hardware;
use super::lifecycle::State;
use super::queue;
use shaketable_motion::cycle::{Reference, Request};
use shaketable_motion::io::MotionController;

/// What the loop publishes each cycle; read from other threads without locks.
#[derive(Debug, Default)]
pub struct Status {
    /// Lifecycle state code.
    pub(crate) state: AtomicU8,
    /// Cause code in force (0 none).
    cause: AtomicU16,
    /// Paused.
    paused: AtomicBool,
    /// Profile time, f64 bits.
    pub(crate) profile_t: AtomicU64,
    /// Profile duration, f64 bits.
    pub(crate) duration: AtomicU64,
    /// Cycles run.
    cycles: AtomicU64,
    /// Overruns.
    overruns: AtomicU64,
    /// Pending stop request (`Request` code: abort or emergency), taken by the loop ahead
    /// of the operator's queue; raised by the signal thread and the operator socket with
    /// [`Status::raise`], so the most severe one pending is the one taken.
    pub request: AtomicU8,
    /// Signals received (SIGINT/SIGTERM).
    signals: AtomicU8,
}

impl Status {
    /// A shared status block.
    pub fn shared() -> Arc<Status> {
        Arc::new(Status::default())
    }

    /// Raises a stop request (abort or emergency) for the loop's next cycle, keeping a more
    /// severe one already pending (an emergency is never replaced by an abort). Lock-free.
    pub fn raise(&self, r: Request) {
        self.request.fetch_max(r as u8, Ordering::AcqRel);
    }

    /// The lifecycle state the loop last published (`None` before its first cycle's code
    /// is one this build knows). Lock-free.
    pub fn state(&self) -> Option<State> {
        State::from_code(self.state.load(Ordering::Relaxed))
    }

    /// Publishes `s` as the loop's state (the loop does it after every cycle; a test of a
    /// status reader may too). Lock-free.
    pub fn set_state(&self, s: State) {
        self.state.store(s as u8, Ordering::Relaxed);
    }

    /// True while the loop is paused. Lock-free.
    pub fn is_paused(&self) -> bool {
        self.paused.load(Ordering::Relaxed)
    }

    /// One line, as the operator socket's `status` answers it.
    pub(crate) fn line(&self) -> String {
        let st = State::from_code(self.state.load(Ordering::Relaxed)).map_or("?", |s| s.name());
        let cause = self.cause.load(Ordering::Relaxed);
        let cname = shaketable_motion::safety::Cause::NAMES
            .iter()
            .find(|(c, _)| *c == cause)
            .map_or("none", |(_, n)| n);
        format!(
            "state={st} paused={} profile_t={:.3} duration={:.3} cycles={} overruns={} cause={cname}",
            self.paused.load(Ordering::Relaxed),
            f64::from_bits(self.profile_t.load(Ordering::Relaxed)),
            f64::from_bits(self.duration.load(Ordering::Relaxed)),
            self.cycles.load(Ordering::Relaxed),
            self.overruns.load(Ordering::Relaxed),
        )
    }
}

/// Options of one loop run.
#[derive(Debug, Clone, Copy)]
pub struct LoopOptions {
    /// Stop after this many cycles whatever the state (a safety net for tests), 0 = no cap.
    pub max_cycles: u64,
    /// Cycles to keep sending hold commands and the dump outputs after reaching fault.
    pub fault_hold_cycles: u64,
}

/// Runs the loop until the runtime is finalized or faulted (then holds for
/// `fault_hold_cycles`). `on_cycle` runs after every cycle (non-real-time side must keep it
/// cheap: the progress bar only reads). Real-time safe per cycle given a real-time clock and
/// transport.
pub fn run_loop<C: MotionController, R: Reference, H: Hardware, K: Clock>(
    rt: &mut Runtime<C, R>,
    hw: &mut H,
    clock: &K,
    status: &Status,
    opts: LoopOptions,
    on_cycle: &mut dyn FnMut(&Runtime<C, R>),
) -> Outcome {
    run_loop_with(rt, hw, clock, status, None, opts, on_cycle)
}

/// [`run_loop`] that also takes operator requests from a fixed-capacity lock-free queue (the
/// operator socket's thread fills it): one `try_recv` per cycle, never a wait. Signal
/// requests (the status atomic) come first; an operator request waits one more cycle.
#[allow(clippy::too_many_arguments)]
pub fn run_loop_with<C: MotionController, R: Reference, H: Hardware, K: Clock>(
    rt: &mut Runtime<C, R>,
    hw: &mut H,
    clock: &K,
    status: &Status,
    requests: Option<&mut queue::Rx<Request>>,
    opts: LoopOptions,
    on_cycle: &mut dyn FnMut(&Runtime<C, R>),
) -> Outcome {
    let mut qs: Vec<&mut queue::Rx<Request>> = requests.into_iter().collect();
    drive(rt, hw, clock, status, &mut qs, opts, on_cycle, &mut |_| {})
}

/// [`run_loop_with`] over several request queues (the operator socket's and the console's):
/// one `try_recv` per queue per cycle, in order, until one gives a request (the others wait
/// a cycle). Never waits.
#[allow(clippy::too_many_arguments)]
pub fn run_loop_queues<C: MotionController, R: Reference, H: Hardware, K: Clock>(
    rt: &mut Runtime<C, R>,
    hw: &mut H,
    clock: &K,
    status: &Status,
    requests: &mut [&mut queue::Rx<Request>],
    opts: LoopOptions,
    on_cycle: &mut dyn FnMut(&Runtime<C, R>),
) -> Outcome {
    drive(rt, hw, clock, status, requests, opts, on_cycle, &mut |_| {})
}

/// How long the lock-step loop waits for the non-real-time side before running the cycle
/// anyway (which then reports what is missing, e.g. a late vibration-test drive).
pub const LOCKSTEP_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

/// The lock-step simulation's loop, on a simulated clock only (hence the [`ManualClock`]):
/// before each cycle it waits, outside the cycle, until the runtime is ready
/// ([`Runtime::ready`]: room for the telemetry record, the live test's next drive sample),
/// so a run faster than real time is deterministic and loses nothing. The cycle itself
/// never waits, here as on hardware, where [`run_loop`] runs it.
pub fn run_lockstep<C: MotionController, R: Reference, H: Hardware>(
    rt: &mut Runtime<C, R>,
    hw: &mut H,
    clock: &ManualClock,
    status: &Status,
    opts: LoopOptions,
    on_cycle: &mut dyn FnMut(&Runtime<C, R>),
) -> Outcome {
    run_lockstep_with(rt, hw, clock, status, &mut [], false, opts, on_cycle)
}

/// [`run_lockstep`] that also takes requests from `requests` (the console's queue), and with
/// `pace` holds each cycle until the wall clock has caught up with the simulated one (so a
/// viewer of the console sees the run in real time; the run stays the same deterministic
/// run, only slower). Waits only between cycles, never inside one.
#[allow(clippy::too_many_arguments)]
pub fn run_lockstep_with<C: MotionController, R: Reference, H: Hardware>(
    rt: &mut Runtime<C, R>,
    hw: &mut H,
    clock: &ManualClock,
    status: &Status,
    requests: &mut [&mut queue::Rx<Request>],
    pace: bool,
    opts: LoopOptions,
    on_cycle: &mut dyn FnMut(&Runtime<C, R>),
) -> Outcome {
    let wall0 = std::time::Instant::now();
    let sim0 = clock.now();
    drive(rt, hw, clock, status, requests, opts, on_cycle, &mut |rt| {
        let t0 = std::time::Instant::now();
        let mut nap = std::time::Duration::from_micros(20);
        while !rt.ready() && t0.elapsed() < LOCKSTEP_TIMEOUT {
            std::thread::sleep(nap);
            nap = (nap * 2).min(std::time::Duration::from_millis(1));
        }
        if pace {
            let due = wall0 + std::time::Duration::from_nanos(clock.now().saturating_sub(sim0));
            let now = std::time::Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
    })
}

#[allow(clippy::too_many_arguments)]
fn drive<C: MotionController, R: Reference, H: Hardware, K: Clock>(
    rt: &mut Runtime<C, R>,
    hw: &mut H,
    clock: &K,
    status: &Status,
    requests: &mut [&mut queue::Rx<Request>],
    opts: LoopOptions,
    on_cycle: &mut dyn FnMut(&Runtime<C, R>),
    before_cycle: &mut dyn FnMut(&Runtime<C, R>),
) -> Outcome {
    let period = rt.config().period_ns;
    let mut next = clock.now() + period;
    let mut fault_cycles = 0u64;
    let mut n = 0u64;
    status
        .duration
        .store(rt.profile_duration().to_bits(), Ordering::Relaxed);
    loop {
        clock.sleep_until(next);
        let wake = clock.now();
        let req = Request::from_code(status.request.swap(0, Ordering::AcqRel));
        let req = if req == Request::None {
            requests
                .iter_mut()
                .find_map(|q| q.try_recv())
                .unwrap_or(Request::None)
        } else {
            req
        };
        rt.request(req);
        before_cycle(rt);
        rt.cycle(hw, next, wake);
        n += 1;
        status.state.store(rt.state() as u8, Ordering::Relaxed);
        status
            .cause
            .store(rt.cause().map_or(0, |c| c.code()), Ordering::Relaxed);
        status.paused.store(rt.paused(), Ordering::Relaxed);
        status
            .profile_t
            .store(rt.profile_time().to_bits(), Ordering::Relaxed);
        status.cycles.store(n, Ordering::Relaxed);
        status.overruns.store(rt.timing.overruns, Ordering::Relaxed);
        on_cycle(rt);
        match rt.state() {
            State::Finalized => break,
            State::Fault => {
                fault_cycles += 1;
                if fault_cycles > opts.fault_hold_cycles {
                    break;
                }
            }
            _ => {}
        }
        if opts.max_cycles > 0 && n >= opts.max_cycles {
            break;
        }
        next += period;
        let now = clock.now();
        if now > next {
            // Missed deadlines are skipped, not caught up: the next cycle starts on the grid.
            next += (now - next) / period * period + period;
        }
    }
    rt.outcome()
}

/// SIGINT/SIGTERM handling without an async-signal handler: the signals are blocked in every
/// thread and one thread waits for them (`sigwait`). First signal → abort (controlled stop),
/// second → emergency stop. Call before spawning other threads (a thread started earlier
/// keeps the default action, which ends the process without a report): `shaketable`'s
/// `main` calls it first thing for `run` and `simulate`.
#[cfg(target_os = "linux")]
pub fn install_signals(status: Arc<Status>) -> Result<(), crate::error::Error> {
    use crate::error::Error;
    use nix::sys::signal::{SigSet, Signal};
    let mut set = SigSet::empty();
    set.add(Signal::SIGINT);
    set.add(Signal::SIGTERM);
    set.thread_block().map_err(Error::Signals)?;
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || loop {
            if set.wait().is_ok() {
                let n = status.signals.fetch_add(1, Ordering::AcqRel) + 1;
                let r = if n == 1 {
                    Request::Abort
                } else {
                    Request::Emergency
                };
                status.raise(r);
                tracing::warn!(
                    signal = n,
                    "signal received: {}",
                    if n == 1 {
                        "controlled stop (send again for an emergency stop)"
                    } else {
                        "emergency stop"
                    }
                );
            }
        })
        .map_err(|e| Error::thread("signals", e))?;
    Ok(())
}
