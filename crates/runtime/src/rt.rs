//! Real-time settings of the loop thread and its clock: absolute-deadline sleeps on
//! CLOCK_MONOTONIC, SCHED_FIFO, mlockall, CPU affinity. Each setting reports clearly when the
//! process is not permitted to use it.
//!
//! The one `unsafe` call of the crate lives here: `sched_setscheduler(2)` has no safe
//! wrapper in `nix`. It passes a pointer to a stack `sched_param` that outlives the call and
//! is only read by the kernel.
#![allow(unsafe_code)]

use shaketable_canbus::clock::{Clock, MonotonicClock, Nanos};

/// The loop's clock: the transports' [`MonotonicClock`] (std `Instant`, i.e. CLOCK_MONOTONIC)
/// plus absolute sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`, so a late
/// wake-up never shifts later deadlines.
#[derive(Debug, Clone, Copy)]
pub struct RtClock {
    mc: MonotonicClock,
    /// CLOCK_MONOTONIC ns at the origin of `mc`.
    origin: u64,
}

#[cfg(target_os = "linux")]
fn mono_ns() -> u64 {
    use nix::time::{clock_gettime, ClockId};
    match clock_gettime(ClockId::CLOCK_MONOTONIC) {
        Ok(ts) => ts.tv_sec() as u64 * 1_000_000_000 + ts.tv_nsec() as u64,
        Err(_) => 0,
    }
}

impl RtClock {
    /// Starts at zero now; shares its origin with [`RtClock::transport_clock`].
    pub fn new() -> RtClock {
        let a = mono_ns();
        let mc = MonotonicClock::new();
        let b = mono_ns();
        RtClock {
            mc,
            origin: a / 2 + b / 2,
        }
    }

    /// The clock to hand to SocketCAN transports so their timestamps are on this clock.
    pub fn transport_clock(&self) -> MonotonicClock {
        self.mc
    }
}

impl Default for RtClock {
    fn default() -> Self {
        RtClock::new()
    }
}

impl Clock for RtClock {
    fn now(&self) -> Nanos {
        self.mc.now()
    }

    /// Real-time safe: one `clock_nanosleep`, retried on EINTR.
    fn sleep_until(&self, t: Nanos) {
        use nix::sys::time::TimeSpec;
        use nix::time::{clock_nanosleep, ClockId, ClockNanosleepFlags};
        let abs = self.origin + t;
        let ts = TimeSpec::new(
            (abs / 1_000_000_000) as libc::time_t,
            (abs % 1_000_000_000) as libc::c_long,
        );
        for _ in 0..16 {
            match clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &ts,
            ) {
                Err(nix::errno::Errno::EINTR) => continue,
                _ => break,
            }
        }
    }
}

/// What the real-time setup achieved; each line is printed before the run.
#[derive(Debug, Clone, Default)]
pub struct RtReport {
    /// One message per setting: applied, or why not.
    pub lines: Vec<String>,
    /// A requested setting could not be applied.
    pub degraded: bool,
}

/// Applies the requested settings to the calling thread. Not real-time safe (run it once
/// before the loop).
pub fn setup(fifo_priority: Option<u8>, cpus: &[usize], lock_memory: bool) -> RtReport {
    let mut r = RtReport::default();
    if lock_memory {
        use nix::sys::mman::{mlockall, MlockAllFlags};
        match mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            Ok(()) => r.lines.push("mlockall: all pages locked".into()),
            Err(e) => {
                r.degraded = true;
                r.lines.push(format!(
                    "mlockall: not permitted ({e}); raise RLIMIT_MEMLOCK (LimitMEMLOCK=infinity \
                     in the systemd unit) or run with CAP_IPC_LOCK; page faults may delay cycles"
                ));
            }
        }
    }
    if !cpus.is_empty() {
        use nix::sched::{sched_setaffinity, CpuSet};
        use nix::unistd::Pid;
        let mut set = CpuSet::new();
        let mut bad = None;
        for &c in cpus {
            if set.set(c).is_err() {
                bad = Some(c);
            }
        }
        match (bad, sched_setaffinity(Pid::from_raw(0), &set)) {
            (Some(c), _) => {
                r.degraded = true;
                r.lines
                    .push(format!("cpu affinity: CPU {c} does not exist"));
            }
            (None, Ok(())) => r.lines.push(format!("cpu affinity: pinned to {cpus:?}")),
            (None, Err(e)) => {
                r.degraded = true;
                r.lines.push(format!(
                    "cpu affinity {cpus:?}: not permitted ({e}); check the cpuset/CPUAffinity \
                     of the service"
                ));
            }
        }
    }
    if let Some(p) = fifo_priority {
        let param = libc::sched_param {
            sched_priority: i32::from(p),
        };
        // SAFETY: pid 0 is the calling thread; `param` is a valid, initialised sched_param
        // on the stack that lives for the whole call and is only read.
        let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
        if rc == 0 {
            r.lines.push(format!("scheduling: SCHED_FIFO priority {p}"));
        } else {
            r.degraded = true;
            let e = std::io::Error::last_os_error();
            r.lines.push(format!(
                "scheduling: SCHED_FIFO priority {p} not permitted ({e}); grant CAP_SYS_NICE or \
                 LimitRTPRIO=99 (systemd), or an rtprio entry in limits.conf; running with \
                 normal scheduling"
            ));
        }
    }
    if r.lines.is_empty() {
        r.lines
            .push("real-time: none requested (normal scheduling, no pinning, no mlockall)".into());
    }
    r
}

/// Returns the calling thread to normal scheduling (SCHED_OTHER, nice 0) once its loop has
/// ended, so that what it does after the loop (the reports, their figures) never runs at the
/// loop's real-time priority. Lowering one's own priority is always permitted; false if the
/// kernel refused all the same.
pub fn leave_realtime() -> bool {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; `param` is a valid, initialised sched_param on
    // the stack that lives for the whole call and is only read.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) == 0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leaving_realtime_is_normal_scheduling() {
        // Whether or not this host grants SCHED_FIFO, the thread ends on SCHED_OTHER.
        std::thread::spawn(|| {
            let _ = setup(Some(1), &[], false);
            assert!(leave_realtime());
            // SAFETY: pid 0 is the calling thread; no pointer is passed.
            assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_OTHER);
        })
        .join()
        .unwrap();
    }

    #[test]
    fn absolute_sleep_wakes_after_the_deadline() {
        let c = RtClock::new();
        let t = c.now() + 2_000_000;
        c.sleep_until(t);
        assert!(c.now() >= t);
    }

    #[test]
    fn unpermitted_or_impossible_settings_are_reported_not_fatal() {
        let r = setup(None, &[100_000], false);
        assert!(r.degraded);
        assert!(r.lines.iter().any(|l| l.contains("does not exist")));
    }
}
