//! The cycle's vocabulary that every layer above motion control shares: what the running
//! state plays ([`Reference`]) and what an operator or a signal asks of it ([`Request`]).
//! Stop causes and their reactions are in [`crate::safety`].

use crate::io::{Measurements, Setpoint};
use crate::profile::Trajectory;
use crate::safety::Cause;

/// The desired motion the runtime plays in the running state (the motion-control issue's
/// profile trajectories implement it).
pub trait Reference {
    /// Length of the profile, s (a live source: its estimate, for progress only).
    fn duration(&self) -> f64;
    /// Set-point at profile time `t` (absolute pose). Real-time safe.
    fn sample(&self, t: f64) -> Setpoint;
    /// True for a source that reads the measurements every cycle (a vibration test). The
    /// runtime then calls [`Reference::advance`] each running cycle instead of warping the
    /// profile clock, never ends the run at [`Reference::duration`], and forwards pause,
    /// resume and abort to [`Reference::request`].
    fn live(&self) -> bool {
        false
    }
    /// A live source's cycle: profile time `t`, period `dt` and this cycle's measurements
    /// in; afterwards [`Reference::sample`]`(t)` is the set-point. `Some(cause)` ends the run
    /// (the source has brought its own drive to rest first). Real-time safe.
    fn advance(&mut self, _t: f64, _dt: f64, _m: &Measurements) -> Option<Cause> {
        None
    }
    /// For a lock-step simulation only, asked between cycles: true when the next cycle can
    /// run without this source missing data that a simulated clock should wait for (a live
    /// test's next drive sample). The cycle itself never waits. Real-time safe.
    fn ready(&self) -> bool {
        true
    }
    /// An operator request forwarded to a live source while running. Real-time safe.
    fn request(&mut self, _r: Request) {}
}

/// What the operator or a signal asks for; read by the cycle from an atomic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Request {
    /// Nothing.
    None = 0,
    /// Slow the profile clock to zero and hold.
    Pause = 1,
    /// Back to full speed.
    Resume = 2,
    /// Controlled stop (ramp home, depressurise).
    Abort = 3,
    /// Emergency stop (second signal).
    Emergency = 4,
}

impl Request {
    /// From the atomic's value.
    pub const fn from_code(c: u8) -> Request {
        match c {
            1 => Request::Pause,
            2 => Request::Resume,
            3 => Request::Abort,
            4 => Request::Emergency,
            _ => Request::None,
        }
    }
}

/// A profile plays its trajectory on the profile clock.
impl Reference for Trajectory {
    fn duration(&self) -> f64 {
        Trajectory::duration(self)
    }
    fn sample(&self, t: f64) -> Setpoint {
        Trajectory::sample(self, t)
    }
}
