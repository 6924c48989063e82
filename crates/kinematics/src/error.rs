//! Typed, allocation-free errors of the kinematic solvers.

use crate::{Actuator, Real};
use core::fmt;

/// Why inverse kinematics failed for one actuator.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum IkErrorKind {
    /// The crank rod cannot reach the platform joint from any crank angle: the distance from
    /// the rod pin's circle to the platform joint misses the rod length by `by` m.
    RodCannotReach {
        /// How far the nearest reachable distance is from the rod length, m (> 0).
        by: Real,
        /// True when the rod is too short (the platform joint is too far away), false when it
        /// is too long.
        too_short: bool,
    },
    /// The actuator length left its stroke range.
    StrokeExceeded {
        /// Required length between joint centres, m.
        length: Real,
        /// Shortest allowed, m.
        min: Real,
        /// Longest allowed, m.
        max: Real,
    },
    /// The crank angle left its range.
    CrankAngleOutOfRange {
        /// Required crank angle, rad.
        theta: Real,
        /// Smallest allowed, rad.
        min: Real,
        /// Largest allowed, rad.
        max: Real,
    },
    /// Two joint centres coincide, so the leg direction is undefined.
    Degenerate,
    /// A pose coordinate is NaN or infinite.
    NonFinitePose,
}

/// Inverse kinematics failed: which actuator and why.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkError {
    /// The actuator that cannot attain the pose.
    pub actuator: Actuator,
    /// What went wrong.
    pub kind: IkErrorKind,
}

impl IkError {
    /// How far outside its limit the actuator is, in the limit's unit (m or rad); always ≥ 0.
    pub fn margin(&self) -> Real {
        match self.kind {
            IkErrorKind::RodCannotReach { by, .. } => by,
            IkErrorKind::StrokeExceeded { length, min, max } => (min - length).max(length - max),
            IkErrorKind::CrankAngleOutOfRange { theta, min, max } => (min - theta).max(theta - max),
            IkErrorKind::Degenerate | IkErrorKind::NonFinitePose => Real::NAN,
        }
    }
}

impl fmt::Display for IkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.actuator;
        match self.kind {
            IkErrorKind::RodCannotReach { by, too_short } => {
                let which = if too_short { "too short" } else { "too long" };
                write!(f, "actuator {a}: crank rod cannot reach the platform joint, {which} by {by:.6} m")
            }
            IkErrorKind::StrokeExceeded { length, min, max } => write!(
                f,
                "actuator {a}: stroke exceeded, needs length {length:.6} m, allowed {min:.6}..{max:.6} m"
            ),
            IkErrorKind::CrankAngleOutOfRange { theta, min, max } => write!(
                f,
                "actuator {a}: crank angle out of range, needs {:.4}°, allowed {:.4}°..{:.4}°",
                theta.to_degrees(),
                min.to_degrees(),
                max.to_degrees()
            ),
            IkErrorKind::Degenerate => write!(f, "actuator {a}: joint centres coincide"),
            IkErrorKind::NonFinitePose => write!(f, "pose is not finite (while solving {a})"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for IkError {}

/// Forward kinematics did not converge.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum FkError {
    /// Newton–Raphson stopped without meeting the tolerance.
    NotConverged {
        /// Iterations taken.
        iterations: u32,
        /// Final residual ‖IK(x) − l‖∞, m.
        residual: Real,
    },
    /// An iterate left the region where IK is defined.
    Ik(IkError),
    /// The Jacobian became singular at an iterate.
    Singular {
        /// Iterations taken.
        iterations: u32,
    },
    /// A target length is NaN or infinite.
    NonFiniteLengths,
}

impl fmt::Display for FkError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NotConverged {
                iterations,
                residual,
            } => write!(
                f,
                "forward kinematics did not converge after {iterations} iterations (residual {residual:.3e} m)"
            ),
            Self::Ik(e) => write!(f, "forward kinematics left the reachable set: {e}"),
            Self::Singular { iterations } => {
                write!(f, "forward kinematics hit a singular Jacobian at iteration {iterations}")
            }
            Self::NonFiniteLengths => write!(f, "forward kinematics: actuator lengths are not finite"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for FkError {}
