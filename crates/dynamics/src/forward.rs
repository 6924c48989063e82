//! Forward dynamics: platform accelerations from actuator forces through the task-space
//! mass matrix (assembled directly from each leg's kinetic energy, not from the inverse
//! dynamics) and the bias forces (the inverse dynamics at zero twist acceleration).
//!
//! Every leg's bodies move with its platform joint alone, so a leg's kinetic energy is
//! ½ ḃᵀ Mᵢ ḃ with a 3×3 Mᵢ; with ḃ = Gᵢ ξ, Gᵢ = [I, −[armᵢ]×], the task-space mass matrix in
//! twist coordinates ξ = [v_P; ω] is M = M_platform + Σ Gᵢᵀ Mᵢ Gᵢ. Virtual power gives
//! J_ξᵀ h = M ξ̇ + J_ξᵀ h₀(x, ξ), so ξ̇ = M⁻¹ J_ξᵀ (h − h₀).

use crate::motion::{axis_rotation, PlatformMotion};
use crate::{Dynamics, DynamicsError, Matrix3, Matrix6, Vector3, Vector6};
use nalgebra::Cholesky;
use shaketable_kinematics::ik::LegStates;
use shaketable_kinematics::pose::{angular_rate_bias, angular_rate_matrix, twist};
use shaketable_kinematics::{Actuator, Pose, PoseRates};

/// The task-space model at one state, twist coordinates ξ = [v_P; ω] (base frame):
/// J_ξᵀ h = `mass` · ξ̇ + `bias`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TaskSpace {
    /// Task-space mass matrix (symmetric positive definite), kg and kg·m.
    pub mass: Matrix6,
    /// Generalised bias force J_ξᵀ h₀ (gravity, centrifugal and Coriolis), N and N·m.
    pub bias: Vector6,
    /// Actuator forces h₀ that hold the current twist with zero twist acceleration, N.
    pub bias_forces: Vector6,
    /// J_ξ: actuator rates from the twist.
    pub jacobian: Matrix6,
}

impl Dynamics {
    /// Task-space mass matrix in twist coordinates about P at leg states `legs`.
    ///
    /// Allocation-free.
    pub fn mass_matrix(&self, legs: &LegStates) -> Result<Matrix6, DynamicsError> {
        let r = &legs.rotation;
        let c = r * self.com;
        let cx = c.cross_matrix();
        let iw: Matrix3 = r * self.inertia * r.transpose();
        let m = self.mass;
        let mut out = Matrix6::zeros();
        out.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * m));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(cx * (-m)));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&(cx * m));
        out.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(iw - cx * cx * m));
        for i in 0..3 {
            let ml = self.straight_leg_mass(i, legs)?;
            add_leg(&mut out, &ml, &legs.straight[i].arm);
        }
        for i in 0..3 {
            let ml = self.bell_crank_leg_mass(i, legs)?;
            add_leg(&mut out, &ml, &legs.bell_crank[i].arm);
        }
        Ok(out)
    }

    /// 3×3 kinetic-energy matrix of straight leg `i` in its platform joint's velocity.
    fn straight_leg_mass(&self, i: usize, legs: &LegStates) -> Result<Matrix3, DynamicsError> {
        let leg = &self.table.straight[i];
        let st = &legs.straight[i];
        let s = st.direction;
        let l = st.length;
        let c = s.cross(&leg.u_axis);
        let sine = c.norm();
        if sine.is_nan() || sine <= 1e-9 {
            return Err(DynamicsError::UJointLocked {
                actuator: Actuator::straight(i),
                sine,
            });
        }
        let h2 = c / sine;
        let k = leg.u_axis.cross(&h2);
        let ss = s * s.transpose();
        let p = Matrix3::identity() - ss;
        // ω = (I − s kᵀ/(s·k)) [s]× ḃ / l: the U joint fixes the axial spin.
        let kw = (Matrix3::identity() - s * (k.transpose() / s.dot(&k))) * s.cross_matrix() / l;
        let it = leg.barrel.inertia_transverse + leg.rod.inertia_transverse;
        let ia = leg.barrel.inertia_axial + leg.rod.inertia_axial;
        let inertia = p * it + ss * ia;
        let (cb, cr) = (leg.barrel.com / l, leg.rod.com / l);
        Ok(p * (leg.barrel.mass * cb * cb)
            + (Matrix3::identity() + p * (cr * cr - 2.0 * cr)) * leg.rod.mass
            + kw.transpose() * inertia * kw)
    }

    /// 3×3 kinetic-energy matrix of bell crank `i` (crank, rod, barrel, piston) in its
    /// platform joint's velocity.
    fn bell_crank_leg_mass(&self, i: usize, legs: &LegStates) -> Result<Matrix3, DynamicsError> {
        let leg = &self.table.bell_crank[i];
        let st = &legs.bell_crank[i];
        let actuator = Actuator::bell_crank(i);
        let n = leg.crank_axis;
        let u = st.rod_direction;
        let tan2 = n.cross(&(st.rod_pin - leg.crank_pivot));
        let tan1 = n.cross(&(st.cylinder_pin - leg.crank_pivot));
        let lever = u.dot(&tan2);
        if lever.abs().is_nan() || lever.abs() <= 1e-9 {
            return Err(DynamicsError::DeadCentre { actuator, lever });
        }
        // θ̇ = κᵀ ḋ.
        let kappa = u / lever;
        // Crank and cylinder turn with θ̇: ½ J θ̇².
        let rc = axis_rotation(&n, st.theta) * (leg.crank.com - leg.crank_pivot);
        let t = st.cylinder_direction;
        let l = st.length;
        let td = (tan1 - t * t.dot(&tan1)) / l;
        let pn = n.cross(&t);
        let piston_v = tan1 - td * leg.piston.com;
        let spin = pn.dot(&td);
        let j = (n.transpose() * leg.crank.inertia * n)[0]
            + leg.crank.mass * n.cross(&rc).norm_squared()
            + leg.barrel.mass * leg.barrel.com * leg.barrel.com * td.norm_squared()
            + leg.piston.mass * piston_v.norm_squared()
            + (leg.barrel.inertia_transverse + leg.piston.inertia_transverse) * spin * spin;
        // Crank rod: v = K_v ḋ, ω = K_ω ḋ.
        let b = (Matrix3::identity() - tan2 * kappa.transpose()) / leg.rod_length;
        let kv = tan2 * kappa.transpose() + b * leg.rod.com;
        let c = u.cross(&n);
        let sine = c.norm();
        if sine.is_nan() || sine <= 1e-9 {
            return Err(DynamicsError::UJointLocked { actuator, sine });
        }
        let h2 = c / sine;
        let k = n.cross(&h2);
        let kw = (Matrix3::identity() - u * (k.transpose() / u.dot(&k))) * u.cross_matrix() * b;
        let uu = u * u.transpose();
        let inertia =
            (Matrix3::identity() - uu) * leg.rod.inertia_transverse + uu * leg.rod.inertia_axial;
        Ok(kappa * kappa.transpose() * j
            + kv.transpose() * kv * leg.rod.mass
            + kw.transpose() * inertia * kw)
    }

    /// The task-space model at leg states `legs` and platform twist (v_P, ω).
    ///
    /// Allocation-free.
    pub fn task_space_at(
        &self,
        legs: &LegStates,
        v: &Vector3,
        w: &Vector3,
    ) -> Result<TaskSpace, DynamicsError> {
        let pm = PlatformMotion {
            v: *v,
            w: *w,
            a: Vector3::zeros(),
            dw: Vector3::zeros(),
        };
        let h0 = self.inverse_dynamics_at(legs, &pm)?.forces;
        let jacobian = self.table.jacobian_twist(legs);
        Ok(TaskSpace {
            mass: self.mass_matrix(legs)?,
            bias: jacobian.transpose() * h0,
            bias_forces: h0,
            jacobian,
        })
    }

    /// The task-space model at pose coordinates `pose` and rates ẋ.
    ///
    /// Allocation-free.
    pub fn task_space(&self, pose: &Pose, rates: &PoseRates) -> Result<TaskSpace, DynamicsError> {
        if !rates.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite);
        }
        let legs = self.table.leg_states(pose)?;
        let (v, w) = twist(pose, rates);
        self.task_space_at(&legs, &v, &w)
    }

    /// Twist acceleration ξ̇ = [a_P; ω̇] from actuator forces `forces` at leg states `legs`
    /// and twist (v_P, ω).
    ///
    /// Allocation-free.
    pub fn forward_dynamics_twist(
        &self,
        legs: &LegStates,
        v: &Vector3,
        w: &Vector3,
        forces: &Vector6,
    ) -> Result<Vector6, DynamicsError> {
        if !forces.iter().all(|f| f.is_finite()) {
            return Err(DynamicsError::NonFinite);
        }
        let ts = self.task_space_at(legs, v, w)?;
        let rhs = ts.jacobian.transpose() * (forces - ts.bias_forces);
        let chol = Cholesky::new(ts.mass).ok_or(DynamicsError::MassMatrixNotPositive)?;
        Ok(chol.solve(&rhs))
    }

    /// Forward dynamics: pose accelerations ẍ from pose `pose`, rates ẋ and actuator forces
    /// `forces` (N, positive pushing the cylinder ends apart). Actuator states follow from IK
    /// of the platform state, so the closed loops hold by construction.
    ///
    /// Allocation-free, no panics.
    pub fn forward_dynamics(
        &self,
        pose: &Pose,
        rates: &PoseRates,
        forces: &Vector6,
    ) -> Result<PoseRates, DynamicsError> {
        if !rates.iter().all(|v| v.is_finite()) {
            return Err(DynamicsError::NonFinite);
        }
        let legs = self.table.leg_states(pose)?;
        let (v, w) = twist(pose, rates);
        let xi_d = self.forward_dynamics_twist(&legs, &v, &w, forces)?;
        let ang_rates = Vector3::new(rates[3], rates[4], rates[5]);
        let dw =
            Vector3::new(xi_d[3], xi_d[4], xi_d[5]) - angular_rate_bias(&pose.angles, &ang_rates);
        let e = angular_rate_matrix(&pose.angles);
        let ang_acc = e.lu().solve(&dw).ok_or(DynamicsError::NonFinite)?;
        Ok(PoseRates::new(
            xi_d[0], xi_d[1], xi_d[2], ang_acc.x, ang_acc.y, ang_acc.z,
        ))
    }
}

/// out += Gᵀ M G with G = [I, −A], A = [arm]×.
fn add_leg(out: &mut Matrix6, m: &Matrix3, arm: &Vector3) {
    let a = arm.cross_matrix();
    let ma = m * a;
    let am = a * m;
    let mut b = out.fixed_view_mut::<3, 3>(0, 0);
    b += m;
    let mut b = out.fixed_view_mut::<3, 3>(0, 3);
    b -= ma;
    let mut b = out.fixed_view_mut::<3, 3>(3, 0);
    b += am;
    let mut b = out.fixed_view_mut::<3, 3>(3, 3);
    b -= am * a;
}
