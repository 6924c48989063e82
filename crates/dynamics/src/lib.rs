//! Dynamics of the bell-crank shaking table: second-order leg kinematics, per-leg Newton–Euler inverse dynamics, forward dynamics, energy and the hydraulic actuator model.
#![doc = include_str!("../README.md")]
#![cfg_attr(not(feature = "std"), no_std)]
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

#[cfg(feature = "std")]
extern crate std;

pub mod batch;
mod body;
pub mod energy;
mod error;
#[cfg(feature = "std")]
pub mod flex;
pub mod forward;
pub mod hydraulics;
pub mod inverse;
mod model;
pub mod motion;

pub use body::{Body, BODIES, BODY_COUNT};
pub use energy::Energy;
pub use error::{DynamicsError, LengthMismatch, ModelError};
pub use forward::TaskSpace;
pub use inverse::InverseDynamics;
pub use model::{Dynamics, Payload};
pub use motion::{BellCrankMotion, BodyMotion, BodyMotions, StraightMotion};
pub use shaketable_kinematics as kinematics;

/// Scalar type (SI units).
pub type Real = f64;
pub use shaketable_kinematics::{Matrix3, Matrix6, Vector3, Vector6};
