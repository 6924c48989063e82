//! Small `Copy` errors of the dynamics: which actuator or body, and by how much.

use crate::{Body, Real};
use core::fmt;
use shaketable_kinematics::{Actuator, IkError};

/// The dynamics could not be evaluated at a state.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum DynamicsError {
    /// The pose is not attainable (the leg geometry has no solution).
    Ik(IkError),
    /// A leg's direction is parallel to its U joint's first hinge, so the joint is locked
    /// and the leg's axial spin is undefined.
    UJointLocked {
        /// The leg.
        actuator: Actuator,
        /// |leg direction × hinge 1| (0 at the singularity).
        sine: Real,
    },
    /// A crank transmission is at dead centre: the crank rod or the cylinder is
    /// perpendicular to its crank pin's path, so the crank angle (or the cylinder force) is
    /// not determined.
    DeadCentre {
        /// The bell crank.
        actuator: Actuator,
        /// The vanishing lever, m.
        lever: Real,
    },
    /// The six leg lines at the platform are linearly dependent (a platform singularity):
    /// eq. 22 has no unique solution for the axial forces.
    PlatformSingular,
    /// The task-space mass matrix is not positive definite (bad inertial parameters).
    MassMatrixNotPositive,
    /// A state coordinate or actuator force is NaN or infinite.
    NonFinite,
}

impl From<IkError> for DynamicsError {
    fn from(e: IkError) -> Self {
        Self::Ik(e)
    }
}

impl fmt::Display for DynamicsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Ik(e) => write!(f, "{e}"),
            Self::UJointLocked { actuator, sine } => write!(
                f,
                "actuator {actuator}: U joint locked, leg parallel to hinge 1 (sine {sine:.3e})"
            ),
            Self::DeadCentre { actuator, lever } => {
                write!(
                    f,
                    "actuator {actuator}: crank at dead centre (lever {lever:.3e} m)"
                )
            }
            Self::PlatformSingular => {
                write!(f, "platform singular: the six leg lines are dependent")
            }
            Self::MassMatrixNotPositive => {
                write!(f, "task-space mass matrix is not positive definite")
            }
            Self::NonFinite => write!(f, "state or force is not finite"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for DynamicsError {}

/// The inertial model cannot be used.
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ModelError {
    /// A body's mass is negative or not finite.
    BadMass {
        /// The body.
        body: Body,
        /// The mass, kg.
        mass: Real,
    },
    /// A body's inertia tensor is not symmetric, not finite, or has a negative principal
    /// moment (or violates the triangle inequality).
    BadInertia {
        /// The body.
        body: Body,
    },
    /// A bell crank's cylinder does not move in the crank's plane: its base pivot and crank
    /// pin are offset along the crank axis by `offset` m (the model assumes 0).
    NonPlanarCylinder {
        /// The bell crank.
        actuator: Actuator,
        /// Offset along the crank axis, m.
        offset: Real,
    },
    /// The table's home pose cannot be evaluated.
    Home(DynamicsError),
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::BadMass { body, mass } => write!(f, "{body}: mass must be finite and >= 0, got {mass}"),
            Self::BadInertia { body } => write!(
                f,
                "{body}: inertia must be finite, symmetric and positive semi-definite"
            ),
            Self::NonPlanarCylinder { actuator, offset } => write!(
                f,
                "actuator {actuator}: cylinder is offset {offset:.6} m along the crank axis (must be planar)"
            ),
            Self::Home(e) => write!(f, "home pose: {e}"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for ModelError {}

/// Batch inputs and outputs differ in length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LengthMismatch {
    /// Number of poses.
    pub poses: usize,
    /// Length of the other input or output slice that differs.
    pub other: usize,
}

impl fmt::Display for LengthMismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "batch of {} poses but a slice of length {}",
            self.poses, self.other
        )
    }
}

#[cfg(feature = "std")]
impl std::error::Error for LengthMismatch {}
