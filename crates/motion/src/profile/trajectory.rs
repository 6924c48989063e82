//! A parsed profile as a trajectory: per-DOF sums of channels about home, under the profile's
//! raised-cosine fade-in and fade-out; sampled as a [`Setpoint`] at any time.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use super::signal::Signal;
use crate::io::Setpoint;
use core::f64::consts::PI;
use shaketable_kinematics::Vector6;

/// One signal on one DOF.
#[derive(Clone, Debug, PartialEq)]
pub struct Channel {
    /// DOF index 0–5 (x, y, z, roll, pitch, yaw).
    pub dof: usize,
    /// Delay from the start of the profile, s.
    pub(crate) start: f64,
    /// The signal.
    pub signal: Signal,
}

/// The desired platform motion of a whole test.
#[derive(Clone, Debug, PartialEq)]
pub struct Trajectory {
    name: String,
    home: Vector6,
    duration: f64,
    fade_in: f64,
    fade_out: f64,
    channels: Vec<Channel>,
}

/// Raised-cosine ramp 0 → 1 over [0, T] and its first two derivatives at `t`.
#[inline]
fn ramp(t: f64, len: f64) -> (f64, f64, f64) {
    if len <= 0.0 || t >= len {
        return (1.0, 0.0, 0.0);
    }
    if t <= 0.0 {
        return (0.0, 0.0, 0.0);
    }
    let w = PI / len;
    let (s, c) = (w * t).sin_cos();
    (0.5 - 0.5 * c, 0.5 * w * s, 0.5 * w * w * c)
}

impl Trajectory {
    /// A trajectory from its parts (the parser builds it; tests may too).
    pub(crate) fn new(
        name: String,
        home: Vector6,
        duration: f64,
        fade_in: f64,
        fade_out: f64,
        channels: Vec<Channel>,
    ) -> Self {
        Self {
            name,
            home,
            duration,
            fade_in,
            fade_out,
            channels,
        }
    }

    /// Profile name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Length of the test, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// Absolute home pose the offsets are added to.
    pub fn home(&self) -> Vector6 {
        self.home
    }

    /// The channels.
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// Offsets from home (displacement, velocity, acceleration per DOF) at `t` s, with the
    /// fades applied. Real-time safe: no allocation, no panic.
    pub fn offsets(&self, t: f64) -> (Vector6, Vector6, Vector6) {
        if !(t >= 0.0 && t <= self.duration) {
            return (Vector6::zeros(), Vector6::zeros(), Vector6::zeros());
        }
        let (x, v, a) = self.unfaded(t);
        // Envelope w = w_in(t)·w_out(T − t).
        let (wi, wid, widd) = ramp(t, self.fade_in);
        let (wo, wod, wodd) = ramp(self.duration - t, self.fade_out);
        let w = wi * wo;
        let wd = wid * wo - wi * wod;
        let wdd = widd * wo - 2.0 * wid * wod + wi * wodd;
        let xs = x * w;
        let vs = v * w + x * wd;
        let as_ = a * w + v * (2.0 * wd) + x * wdd;
        (xs, vs, as_)
    }

    /// The channels' sum at `t`, before the fades: what a fade must ramp from home.
    /// Real-time safe: no allocation, no panic.
    pub(crate) fn unfaded(&self, t: f64) -> (Vector6, Vector6, Vector6) {
        let mut x = Vector6::zeros();
        let mut v = Vector6::zeros();
        let mut a = Vector6::zeros();
        for c in &self.channels {
            let (cx, cv, ca) = c.signal.eval(t - c.start);
            if let (Some(px), Some(pv), Some(pa)) =
                (x.get_mut(c.dof), v.get_mut(c.dof), a.get_mut(c.dof))
            {
                *px += cx;
                *pv += cv;
                *pa += ca;
            }
        }
        (x, v, a)
    }

    /// The set-point at `t` s from the start: home plus the offsets; home at rest before 0
    /// and after the end. Real-time safe: no allocation, no panic.
    pub fn sample(&self, t: f64) -> Setpoint {
        let (x, v, a) = self.offsets(t);
        Setpoint {
            pose: self.home + x,
            rates: v,
            accel: a,
        }
    }
}
