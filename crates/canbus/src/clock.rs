//! Time: a monotonic nanosecond clock, and a manual one the tests advance by hand.
// The control cycle runs this module's code: no panicking indexing, unwrap or expect.
#![deny(clippy::indexing_slicing, clippy::unwrap_used, clippy::expect_used)]

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

/// Nanoseconds on some monotonic clock.
pub type Nanos = u64;

/// A source of monotonic time. Real-time safe: `now` never allocates or blocks.
pub trait Clock: Send + Sync {
    /// Current time.
    fn now(&self) -> Nanos;
    /// Waits until `t` (the manual clock jumps there instead).
    fn sleep_until(&self, t: Nanos);
}

/// `std::time::Instant`-based clock, zero at construction.
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    origin: Instant,
}

impl MonotonicClock {
    /// Starts at zero now.
    pub fn new() -> MonotonicClock {
        MonotonicClock {
            origin: Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        MonotonicClock::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&self) -> Nanos {
        self.origin.elapsed().as_nanos() as u64
    }
    fn sleep_until(&self, t: Nanos) {
        let now = self.now();
        if t > now {
            std::thread::sleep(std::time::Duration::from_nanos(t - now));
        }
    }
}

/// A clock that only moves when told; clones share the time.
#[derive(Debug, Clone, Default)]
pub struct ManualClock(Arc<AtomicU64>);

impl ManualClock {
    /// Starts at zero.
    pub fn new() -> ManualClock {
        ManualClock::default()
    }
    /// Moves forward by `dt` ns.
    pub fn advance(&self, dt: Nanos) {
        self.0.fetch_add(dt, Ordering::SeqCst);
    }
    /// Moves to `t` if that is later.
    pub fn advance_to(&self, t: Nanos) {
        self.0.fetch_max(t, Ordering::SeqCst);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Nanos {
        self.0.load(Ordering::SeqCst)
    }
    fn sleep_until(&self, t: Nanos) {
        self.advance_to(t);
    }
}
