//! Kinematics of the bell-crank shaking table: table model, IK, Jacobian, FK, limits, workspace.
#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
extern crate std;

mod actuator;
pub mod batch;
pub mod condition;
#[cfg(feature = "std")]
pub mod config;
mod dof;
mod error;
pub mod fk;
pub mod ik;
pub mod jacobian;
pub mod limits;
pub mod math;
pub mod mobility;
pub mod pose;
mod table;
#[cfg(feature = "std")]
pub mod workspace;

pub use actuator::{Actuator, PerActuator, ACTUATORS};
pub use batch::{BatchLengthMismatch, IkJacobianRow, IkRow, PoseRow};
pub use dof::Dof;
pub use error::{FkError, IkError, IkErrorKind};
pub use fk::FkOptions;
pub use ik::{BellCrankState, Ik, LegStates, StraightState};
pub use nalgebra;
pub use pose::{Pose, PoseRates};
pub use table::{
    ActuatorLimits, BellCrankLeg, Branch, CylinderBody, Platform, RigidBody, RodBody,
    SphericalLimits, StraightLeg, Table, UJointLimits,
};

/// Scalar type of every kinematic quantity (SI units: m, rad, kg, s).
pub type Real = f64;
/// Six values, one per actuator, in the order S1, S2, S3, T1, T2, T3.
pub type Vector6 = nalgebra::Vector6<Real>;
/// 3-vector in SI units.
pub type Vector3 = nalgebra::Vector3<Real>;
/// 3×3 matrix.
pub type Matrix3 = nalgebra::Matrix3<Real>;
/// 6×6 matrix.
pub type Matrix6 = nalgebra::Matrix6<Real>;
