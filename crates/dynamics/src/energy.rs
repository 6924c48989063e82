//! Kinetic and potential energy of every body, computed from positions and first-order
//! velocities only — independently of the Newton–Euler code — for the power-balance check.
//!
//! The U-joint links' angular velocities come from the hinge rates here (ω = q̇₁ h₁ + q̇₂ h₂
//! with q̇₁, q̇₂ read off ṡ), not from the ω⊥ + λ s form the dynamics uses; the crank's
//! rotation is built with nalgebra's axis–angle rotation, not the dynamics' Rodrigues helper.

use crate::{Body, Dynamics, DynamicsError, Matrix3, Real, Vector3, BODY_COUNT};
use nalgebra::{Rotation3, Unit};
use shaketable_kinematics::pose::twist;
use shaketable_kinematics::{Actuator, CylinderBody, Pose, PoseRates};

/// Kinetic and potential energy of each of the 19 bodies, J (potential relative to the base
/// origin: −m g·c).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Energy {
    /// Kinetic energy per body, indexed as [`crate::BODIES`].
    pub kinetic: [Real; BODY_COUNT],
    /// Potential energy per body.
    pub potential: [Real; BODY_COUNT],
}

impl Energy {
    /// Total kinetic energy, J.
    pub fn kinetic_total(&self) -> Real {
        self.kinetic.iter().sum()
    }

    /// Total potential energy, J.
    pub fn potential_total(&self) -> Real {
        self.potential.iter().sum()
    }

    /// Total mechanical energy, J.
    pub fn total(&self) -> Real {
        self.kinetic_total() + self.potential_total()
    }

    /// Kinetic + potential energy of one body, J.
    pub fn of(&self, body: Body) -> Real {
        self.kinetic[body.index()] + self.potential[body.index()]
    }
}

fn cylinder_ke(c: &CylinderBody, axis: &Vector3, v: &Vector3, w: &Vector3) -> Real {
    let wa = w.dot(axis);
    let wt2 = w.norm_squared() - wa * wa;
    0.5 * (c.mass * v.norm_squared() + c.inertia_axial * wa * wa + c.inertia_transverse * wt2)
}

/// Angular velocity of a U-joint link from its hinge rates: ṡ = ω × s with
/// ω = q̇₁ h₁ + q̇₂ h₂ gives q̇₁ = −ṡ·h₂ / |s × h₁| and q̇₂ = ṡ·(h₂ × s).
fn hinge_angular_velocity(
    s: &Vector3,
    sd: &Vector3,
    h1: &Vector3,
    actuator: Actuator,
) -> Result<Vector3, DynamicsError> {
    let c = s.cross(h1);
    let sine = c.norm();
    if sine.is_nan() || sine <= 1e-9 {
        return Err(DynamicsError::UJointLocked { actuator, sine });
    }
    let h2 = c / sine;
    let q1 = -sd.dot(&h2) / sine;
    let q2 = sd.dot(&h2.cross(s));
    Ok(h1 * q1 + h2 * q2)
}

impl Dynamics {
    /// Kinetic and potential energy of every body at pose coordinates `pose` and rates ẋ.
    ///
    /// Allocation-free.
    pub fn energy(&self, pose: &Pose, rates: &PoseRates) -> Result<Energy, DynamicsError> {
        let t = &self.table;
        let g = t.gravity;
        let legs = t.leg_states(pose)?;
        let (v, w) = twist(pose, rates);
        let mut kinetic = [0.0; BODY_COUNT];
        let mut potential = [0.0; BODY_COUNT];
        // Platform with payload.
        let r = pose.rotation();
        let c = r * self.com;
        let vc = v + w.cross(&c);
        let iw: Matrix3 = r * self.inertia * r.transpose();
        kinetic[0] = 0.5 * (self.mass * vc.norm_squared() + w.dot(&(iw * w)));
        potential[0] = -self.mass * g.dot(&(pose.position + c));
        for (i, (leg, st)) in t.straight.iter().zip(legs.straight.iter()).enumerate() {
            let s = st.direction;
            let bd = v + w.cross(&st.arm);
            let sd = (bd - s * s.dot(&bd)) / st.length;
            let om = hinge_angular_velocity(&s, &sd, &leg.u_axis, Actuator::straight(i))?;
            let b = Body::straight_barrel_index(i);
            kinetic[b] = cylinder_ke(&leg.barrel, &s, &(sd * leg.barrel.com), &om);
            potential[b] = -leg.barrel.mass * g.dot(&(leg.base_joint + s * leg.barrel.com));
            kinetic[b + 1] = cylinder_ke(&leg.rod, &s, &(bd - sd * leg.rod.com), &om);
            potential[b + 1] = -leg.rod.mass * g.dot(&(st.platform_joint - s * leg.rod.com));
        }
        let crank_rates = t.leg_rates(&legs, rates).crank;
        for (i, (leg, st)) in t.bell_crank.iter().zip(legs.bell_crank.iter()).enumerate() {
            let b = Body::crank_index(i);
            let n = leg.crank_axis;
            let th_d = crank_rates[i];
            // Crank.
            let rot = Rotation3::from_axis_angle(&Unit::new_unchecked(n), st.theta);
            let rc = rot * (leg.crank.com - leg.crank_pivot);
            let ic = rot.matrix() * leg.crank.inertia * rot.matrix().transpose();
            let wc = n * th_d;
            let vcr = wc.cross(&rc);
            kinetic[b] = 0.5 * (leg.crank.mass * vcr.norm_squared() + wc.dot(&(ic * wc)));
            potential[b] = -leg.crank.mass * g.dot(&(leg.crank_pivot + rc));
            // Crank rod.
            let u = st.rod_direction;
            let c2d = wc.cross(&(st.rod_pin - leg.crank_pivot));
            let dd = v + w.cross(&st.arm);
            let ud = (dd - c2d) / leg.rod_length;
            let wr = hinge_angular_velocity(&u, &ud, &n, Actuator::bell_crank(i))?;
            kinetic[b + 1] = cylinder_ke(&leg.rod, &u, &(c2d + ud * leg.rod.com), &wr);
            potential[b + 1] = -leg.rod.mass * g.dot(&(st.rod_pin + u * leg.rod.com));
            // Cylinder: barrel and piston turn together about an axis ∥ n through c₀.
            let tdir = st.cylinder_direction;
            let c1d = wc.cross(&(st.cylinder_pin - leg.crank_pivot));
            let td = (c1d - tdir * tdir.dot(&c1d)) / st.length;
            let wcyl = n * n.dot(&tdir.cross(&td));
            kinetic[b + 2] = cylinder_ke(&leg.barrel, &tdir, &(td * leg.barrel.com), &wcyl);
            potential[b + 2] =
                -leg.barrel.mass * g.dot(&(leg.cylinder_base + tdir * leg.barrel.com));
            kinetic[b + 3] = cylinder_ke(&leg.piston, &tdir, &(c1d - td * leg.piston.com), &wcyl);
            potential[b + 3] = -leg.piston.mass * g.dot(&(st.cylinder_pin - tdir * leg.piston.com));
        }
        Ok(Energy { kinetic, potential })
    }
}
