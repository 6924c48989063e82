//! The Jacobian (eq. 8–17): J_twist from the platform twist, the paper's J = J_twist·J_m from
//! pose rates, the crank-angle rates (eq. 14) and the second-order term J̇·ẋ.

use crate::ik::LegStates;
use crate::pose::{pose_rate_to_twist, twist, twist_derivative};
use crate::{Matrix6, PoseRates, Real, Table, Vector3, Vector6};
use nalgebra::RowVector6;

/// Actuator and crank rates at a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegRates {
    /// l̇ for S1–T3, m/s.
    pub lengths: Vector6,
    /// θ̇ for T1–T3, rad/s.
    pub crank: [Real; 3],
}

/// Actuator and crank accelerations at a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegAccelerations {
    /// l̈ for S1–T3, m/s².
    pub lengths: Vector6,
    /// θ̈ for T1–T3, rad/s².
    pub crank: [Real; 3],
    /// The rates at the same state.
    pub rates: LegRates,
}

/// Transmission factors of one bell crank: how the rod's axial motion turns the crank and how
/// the crank moves the cylinder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CrankTransmission {
    /// n × (c₂ − pivot): velocity of the rod pin per unit θ̇.
    pub rod_pin_tangent: Vector3,
    /// n × (c₁ − pivot): velocity of the cylinder pin per unit θ̇.
    pub cylinder_pin_tangent: Vector3,
    /// uᵀ·(n × r₂): rod-axis component of the rod pin's tangent (R_i of eq. 14), m.
    pub rod_lever: Real,
    /// tᵀ·(n × r₁): cylinder-axis component of the cylinder pin's tangent, m.
    pub cylinder_lever: Real,
}

impl Table {
    /// Crank transmission factors of T1–T3 at the given leg states.
    pub fn crank_transmissions(&self, legs: &LegStates) -> [CrankTransmission; 3] {
        core::array::from_fn(|i| {
            let (leg, st) = (&self.bell_crank[i], &legs.bell_crank[i]);
            let n = leg.crank_axis;
            let rod_pin_tangent = n.cross(&(st.rod_pin - leg.crank_pivot));
            let cylinder_pin_tangent = n.cross(&(st.cylinder_pin - leg.crank_pivot));
            CrankTransmission {
                rod_pin_tangent,
                cylinder_pin_tangent,
                rod_lever: st.rod_direction.dot(&rod_pin_tangent),
                cylinder_lever: st.cylinder_direction.dot(&cylinder_pin_tangent),
            }
        })
    }

    /// J_twist: actuator rates from the platform twist [v; ω] (v of P, base frame).
    /// Rows S1–S3 are eq. 10; rows T1–T3 combine eq. 14 and 15.
    ///
    /// Allocation-free.
    pub fn jacobian_twist(&self, legs: &LegStates) -> Matrix6 {
        let mut j = Matrix6::zeros();
        for (i, st) in legs.straight.iter().enumerate() {
            let m = st.arm.cross(&st.direction);
            j.set_row(i, &row(&st.direction, &m, 1.0));
        }
        let tr = self.crank_transmissions(legs);
        for (i, (st, t)) in legs.bell_crank.iter().zip(tr.iter()).enumerate() {
            let m = st.arm.cross(&st.rod_direction);
            j.set_row(
                3 + i,
                &row(&st.rod_direction, &m, t.cylinder_lever / t.rod_lever),
            );
        }
        j
    }

    /// The paper's J (eq. 17): actuator rates from pose-coordinate rates, J = J_twist · J_m.
    ///
    /// Allocation-free.
    pub fn jacobian(&self, legs: &LegStates) -> Matrix6 {
        self.jacobian_twist(legs) * pose_rate_to_twist(&legs.pose.angles)
    }

    /// Rows of eq. 14: θ̇ of T1–T3 from pose-coordinate rates (3×6).
    pub fn crank_rate_jacobian(&self, legs: &LegStates) -> nalgebra::Matrix3x6<Real> {
        let jm = pose_rate_to_twist(&legs.pose.angles);
        let tr = self.crank_transmissions(legs);
        let mut j = nalgebra::Matrix3x6::<Real>::zeros();
        for (i, (st, t)) in legs.bell_crank.iter().zip(tr.iter()).enumerate() {
            let m = st.arm.cross(&st.rod_direction);
            j.set_row(i, &(row(&st.rod_direction, &m, 1.0 / t.rod_lever) * jm));
        }
        j
    }

    /// Actuator and crank rates at `legs` for pose-coordinate rates `rates`.
    pub fn leg_rates(&self, legs: &LegStates, rates: &PoseRates) -> LegRates {
        self.leg_accelerations(legs, rates, &PoseRates::zeros())
            .rates
    }

    /// Actuator and crank accelerations, closed form, for pose rates ẋ and accelerations ẍ:
    /// l̈ = J ẍ + J̇ ẋ.
    ///
    /// Allocation-free.
    pub fn leg_accelerations(
        &self,
        legs: &LegStates,
        rates: &PoseRates,
        accel: &PoseRates,
    ) -> LegAccelerations {
        let (v, w) = twist(&legs.pose, rates);
        let (a, dw) = twist_derivative(&legs.pose, rates, accel);
        let mut ld = Vector6::zeros();
        let mut ldd = Vector6::zeros();
        for (i, st) in legs.straight.iter().enumerate() {
            let pd = v + w.cross(&st.arm);
            let pdd = a + dw.cross(&st.arm) + w.cross(&w.cross(&st.arm));
            let l1 = st.direction.dot(&pd);
            ld[i] = l1;
            ldd[i] = st.direction.dot(&pdd) + (pd.norm_squared() - l1 * l1) / st.length;
        }
        let mut th_d = [0.0; 3];
        let mut th_dd = [0.0; 3];
        for (i, (leg, st)) in self
            .bell_crank
            .iter()
            .zip(legs.bell_crank.iter())
            .enumerate()
        {
            let n = leg.crank_axis;
            let r2 = st.rod_pin - leg.crank_pivot;
            let r1 = st.cylinder_pin - leg.crank_pivot;
            let tan2 = n.cross(&r2);
            let tan1 = n.cross(&r1);
            let q = st.rod_direction * leg.rod_length;
            let dd = v + w.cross(&st.arm);
            let ddd = a + dw.cross(&st.arm) + w.cross(&w.cross(&st.arm));
            let lever = q.dot(&tan2);
            let t1 = q.dot(&dd) / lever;
            let qd = dd - tan2 * t1;
            let cen2 = n.cross(&tan2);
            let t2 = (q.dot(&(ddd - cen2 * (t1 * t1))) + qd.norm_squared()) / lever;
            let pd = tan1 * t1;
            let pdd = tan1 * t2 + n.cross(&tan1) * (t1 * t1);
            let l1 = st.cylinder_direction.dot(&pd);
            ld[3 + i] = l1;
            ldd[3 + i] =
                st.cylinder_direction.dot(&pdd) + (pd.norm_squared() - l1 * l1) / st.length;
            th_d[i] = t1;
            th_dd[i] = t2;
        }
        LegAccelerations {
            lengths: ldd,
            crank: th_dd,
            rates: LegRates {
                lengths: ld,
                crank: th_d,
            },
        }
    }

    /// J̇·ẋ: the actuator accelerations at zero pose acceleration.
    pub fn jacobian_dot_times_rates(&self, legs: &LegStates, rates: &PoseRates) -> Vector6 {
        self.leg_accelerations(legs, rates, &PoseRates::zeros())
            .lengths
    }
}

fn row(dir: &Vector3, moment: &Vector3, scale: Real) -> RowVector6<Real> {
    RowVector6::new(
        dir.x * scale,
        dir.y * scale,
        dir.z * scale,
        moment.x * scale,
        moment.y * scale,
        moment.z * scale,
    )
}
