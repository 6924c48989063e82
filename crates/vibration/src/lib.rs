//! Vibration-test control on top of motion control: what a multi-axis vibration or seismic
//! controller does to reproduce a specified test at the control point rather than only the
//! command — system identification (6×6 H1 FRF with coherence), MIMO random control with
//! frame-by-frame equalisation, sine sweeps with amplitude control through tracking filters,
//! time-waveform replication by offline iteration, response limiting (notching), test levels
//! and abort limits. Everything works in DOF space: six acceleration drives (the drive
//! integrator of [`rig`] turns them into motion set-points) and six control accelerations.
//! docs/vibration.md is the user's description.
#![doc = include_str!("../README.md")]
#![warn(unreachable_pub)]
#![deny(clippy::unwrap_used, clippy::expect_used)]
// Line-indexed spectral loops index several arrays of the same length on purpose; negated
// comparisons reject NaN on purpose.
#![allow(
    clippy::needless_range_loop,
    clippy::too_many_arguments,
    clippy::neg_cmp_op_on_partial_ord
)]

pub mod array;
pub mod drive_limits;
pub mod error;
mod frames;
pub mod frf;
pub mod levels;
pub mod online;
pub mod random;
pub mod rig;
pub mod sdm;
pub mod sequence;
pub mod sine;
pub mod spec;
pub mod spectral;
pub mod srs;
pub mod twr;

pub use error::VibError;
use shaketable_kinematics::Dof;

/// DOF names in order (the kinematics' [`Dof`] names).
pub const DOF_NAMES: [&str; 6] = Dof::NAMES;

/// Units of the DOFs' accelerations.
pub const DOF_UNITS: [&str; 6] = ["m/s²", "m/s²", "m/s²", "rad/s²", "rad/s²", "rad/s²"];

/// Tolerance and abort limits of a random test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerance {
    /// Warning band around the reference PSD, ±dB.
    pub warning_db: f64,
    /// Abort band, ±dB.
    pub abort_db: f64,
    /// Fraction of a DOF's control lines allowed beyond the abort band before aborting.
    pub abort_lines_fraction: f64,
    /// Control RMS beyond ±this many dB of the reference RMS aborts.
    pub rms_abort_db: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self {
            warning_db: 3.0,
            abort_db: 6.0,
            abort_lines_fraction: 0.1,
            rms_abort_db: 3.0,
        }
    }
}
