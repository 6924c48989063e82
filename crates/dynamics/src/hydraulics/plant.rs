//! The table's mechanics coupled with its six hydraulic actuators: a partitioned integrator
//! (symplectic Euler for the platform state at a mechanical sub-step, RK4 sub-steps for
//! the stiff valve and chamber states inside it) that stays stable at the controller's rate.

use super::{CylinderState, Hydraulics};
use crate::{Dynamics, DynamicsError, Real, Vector6};
use shaketable_kinematics::{Pose, PoseRates};

/// A plant step failed (the state left the mechanism's reachable set, or went non-finite).
pub type PlantError = DynamicsError;

/// State of the simulated table: platform pose and pose rates, and the six actuators'
/// hydraulic states. The actuator lengths and rates follow from IK.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantState {
    /// Platform pose.
    pub pose: Pose,
    /// Pose rates ẋ.
    pub rates: PoseRates,
    /// Hydraulics of S1–T3.
    pub cylinders: [CylinderState; 6],
}

/// Mechanics plus hydraulics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plant {
    /// Rigid-body model (with payload).
    pub dynamics: Dynamics,
    /// Actuator hydraulics.
    pub hydraulics: Hydraulics,
    /// Largest mechanical sub-step, s.
    pub max_mechanical_substep: Real,
}

impl Plant {
    /// A plant with the default 0.25 ms mechanical sub-step.
    pub fn new(dynamics: Dynamics, hydraulics: Hydraulics) -> Self {
        Self {
            dynamics,
            hydraulics,
            max_mechanical_substep: 2.5e-4,
        }
    }

    /// The state at rest at `pose` with the pressures that hold it there and spools centred.
    pub fn rest_state(&self, pose: &Pose) -> Result<PlantState, PlantError> {
        let zero = PoseRates::zeros();
        let id = self.dynamics.inverse_dynamics(pose, &zero, &zero)?;
        // The pressure force must also overcome nothing at rest (friction is zero at l̇ = 0).
        Ok(PlantState {
            pose: *pose,
            rates: zero,
            cylinders: self.hydraulics.equilibrium(&id.forces),
        })
    }

    /// Actuator lengths and rates at a state.
    pub fn actuator_motion(&self, state: &PlantState) -> Result<(Vector6, Vector6), PlantError> {
        let t = &self.dynamics.table;
        let legs = t.leg_states(&state.pose)?;
        Ok((legs.lengths(), t.leg_rates(&legs, &state.rates).lengths))
    }

    /// Advances `state` by `dt` with spool commands `commands` (normalised, saturated to ±1)
    /// held over the step. Returns the actuator forces of the last sub-step, N.
    ///
    /// Allocation-free, no panics.
    pub fn step(
        &self,
        state: &mut PlantState,
        commands: &Vector6,
        dt: Real,
    ) -> Result<Vector6, PlantError> {
        let n = libm::ceil(dt / self.max_mechanical_substep);
        let n = if n.is_finite() && n >= 1.0 {
            n as u32
        } else {
            1
        };
        let h = dt / n as Real;
        let mut forces = Vector6::zeros();
        for _ in 0..n {
            let (l, ld) = self.actuator_motion(state)?;
            forces = self
                .hydraulics
                .step(&mut state.cylinders, commands, &l, &ld, h);
            let xdd = self
                .dynamics
                .forward_dynamics(&state.pose, &state.rates, &forces)?;
            state.rates += xdd * h;
            state.pose = state.pose.offset(&(state.rates * h));
        }
        Ok(forces)
    }
}
