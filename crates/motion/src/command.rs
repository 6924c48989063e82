//! The Cartesian command generator of Fig. 11: a desired platform trajectory sample → actuator
//! length, velocity and acceleration references (IK, J·ẋ, J·ẍ + J̇·ẋ) and the feed-forward
//! actuator forces from the inverse dynamics with the configured payload (serial path).
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use crate::io::{ControlFault, Setpoint};
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::{Dynamics, DynamicsError};
use shaketable_kinematics::{IkError, Pose, Vector6};

/// Actuator-space references for one cycle, S1–T3.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointReference {
    /// Lengths l_d, m.
    pub(crate) lengths: Vector6,
    /// Rates l̇_d = J ẋ_d, m/s.
    pub(crate) rates: Vector6,
    /// Accelerations l̈_d = J ẍ_d + J̇ ẋ_d, m/s².
    pub(crate) accelerations: Vector6,
    /// Feed-forward forces from the inverse dynamics, N.
    pub(crate) forces: Vector6,
}

impl JointReference {
    /// All zero.
    pub(crate) const ZERO: Self = Self {
        lengths: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        rates: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        accelerations: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        forces: Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };
}

/// Maps a dynamics failure to the runtime's fault.
pub(crate) fn fault_of(e: DynamicsError) -> ControlFault {
    match e {
        DynamicsError::Ik(IkError { actuator, .. }) => ControlFault::Unreachable { actuator },
        DynamicsError::NonFinite => ControlFault::NonFinite { actuator: None },
        _ => ControlFault::Model,
    }
}

/// The command generator: the model it evaluates (table + payload).
#[derive(Clone, Copy, Debug)]
pub(crate) struct CommandGenerator {
    dynamics: Dynamics,
}

impl CommandGenerator {
    /// A generator on `dynamics` (the table with the configured payload).
    pub(crate) fn new(dynamics: Dynamics) -> Self {
        Self { dynamics }
    }

    /// The model.
    pub(crate) fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// The references for set-point `sp`.
    ///
    /// Real-time safe: no allocation, no lock, no panic (serial inverse dynamics).
    pub(crate) fn generate(&self, sp: &Setpoint) -> Result<JointReference, ControlFault> {
        let finite = sp
            .pose
            .iter()
            .chain(sp.rates.iter())
            .chain(sp.accel.iter())
            .all(|v| v.is_finite());
        if !finite {
            return Err(ControlFault::NonFinite { actuator: None });
        }
        let pose = Pose::from_vector(&sp.pose);
        let table = self.dynamics.table();
        let legs = table.leg_states(&pose).map_err(|e| fault_of(e.into()))?;
        let acc = table.leg_accelerations(&legs, &sp.rates, &sp.accel);
        let pm = PlatformMotion::from_pose_rates(&pose, &sp.rates, &sp.accel);
        let id = self
            .dynamics
            .inverse_dynamics_at(&legs, &pm)
            .map_err(fault_of)?;
        Ok(JointReference {
            lengths: legs.lengths(),
            rates: acc.rates.lengths,
            accelerations: acc.lengths,
            forces: id.forces,
        })
    }
}
