//! Leg kinematics to second order: velocity and acceleration of every body's centre of mass,
//! its angular velocity and angular acceleration, in closed form on the kinematics crate.
//!
//! The straight legs' barrel and piston share the leg's angular velocity; its axial part is
//! set by the base U joint (hinge 1 fixed to the base, hinge 2 ⟂ the leg): with hinge rates
//! q̇₁, q̇₂ the leg turns about its own axis at q̇₁·sin q₂ (sin q₂ = hinge 1 · leg direction).
//! The crank rod's U joint on the crank works the same way with hinge 1 = the crank axis.
//! The crank and the bell-crank cylinder turn about axes parallel to the crank axis.

use crate::{Dynamics, DynamicsError, Matrix3, Real, Vector3, BODY_COUNT};
use shaketable_kinematics::ik::{BellCrankState, LegStates, StraightState};
use shaketable_kinematics::pose::{twist, twist_derivative};
use shaketable_kinematics::{Actuator, Pose, PoseRates};

/// Motion of one rigid body, base frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMotion {
    /// Centre of mass position, m.
    pub com: Vector3,
    /// Centre of mass velocity, m/s.
    pub velocity: Vector3,
    /// Centre of mass acceleration, m/s².
    pub acceleration: Vector3,
    /// Angular velocity, rad/s.
    pub angular_velocity: Vector3,
    /// Angular acceleration, rad/s².
    pub angular_acceleration: Vector3,
}

impl BodyMotion {
    pub(crate) const ZERO: Self = Self {
        com: Vector3::new(0.0, 0.0, 0.0),
        velocity: Vector3::new(0.0, 0.0, 0.0),
        acceleration: Vector3::new(0.0, 0.0, 0.0),
        angular_velocity: Vector3::new(0.0, 0.0, 0.0),
        angular_acceleration: Vector3::new(0.0, 0.0, 0.0),
    };
}

/// The platform's twist and its derivative: P's velocity and acceleration, ω and ω̇.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformMotion {
    /// Velocity of P, m/s.
    pub v: Vector3,
    /// Angular velocity, rad/s.
    pub w: Vector3,
    /// Acceleration of P, m/s².
    pub a: Vector3,
    /// Angular acceleration, rad/s².
    pub dw: Vector3,
}

impl PlatformMotion {
    /// From pose coordinates and their first and second time derivatives.
    pub fn from_pose_rates(pose: &Pose, rates: &PoseRates, accel: &PoseRates) -> Self {
        let (v, w) = twist(pose, rates);
        let (a, dw) = twist_derivative(pose, rates, accel);
        Self { v, w, a, dw }
    }

    /// Velocity and acceleration of the platform point at `arm` (base axes) from P.
    #[inline]
    pub fn point(&self, arm: &Vector3) -> (Vector3, Vector3) {
        let vel = self.v + self.w.cross(arm);
        let acc = self.a + self.dw.cross(arm) + self.w.cross(&self.w.cross(arm));
        (vel, acc)
    }
}

/// Second-order kinematics of a straight leg.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StraightMotion {
    /// Barrel.
    pub barrel: BodyMotion,
    /// Piston with rod.
    pub rod: BodyMotion,
    /// Leg direction s (base U joint → platform joint).
    pub direction: Vector3,
    /// Length l, rate l̇, acceleration l̈.
    pub length: [Real; 3],
    /// U joint hinge 2 (leg-fixed), unit.
    pub hinge2: Vector3,
    /// Axis hinge 1 × hinge 2 about which the U joint transmits torque, unit.
    pub torque_axis: Vector3,
    /// Hinge rates [q̇₁, q̇₂], rad/s.
    pub hinge_rates: [Real; 2],
}

/// Second-order kinematics of a bell crank.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BellCrankMotion {
    /// Crank.
    pub crank: BodyMotion,
    /// Crank rod.
    pub rod: BodyMotion,
    /// Cylinder barrel.
    pub barrel: BodyMotion,
    /// Piston with rod.
    pub piston: BodyMotion,
    /// Crank angle θ, rate θ̇, acceleration θ̈.
    pub theta: [Real; 3],
    /// Cylinder length l, rate l̇, acceleration l̈.
    pub length: [Real; 3],
    /// Cylinder direction t (c₀ → c₁).
    pub cylinder_direction: Vector3,
    /// n × t: the in-plane normal of the cylinder.
    pub cylinder_normal: Vector3,
    /// Crank rod direction u (c₂ → d).
    pub rod_direction: Vector3,
    /// The rod's U joint hinge 2 (rod-fixed), unit.
    pub hinge2: Vector3,
    /// Crank axis × hinge 2, about which the rod's U joint transmits torque, unit.
    pub torque_axis: Vector3,
    /// n × (c₁ − pivot): cylinder pin velocity per unit θ̇, m.
    pub cylinder_pin_tangent: Vector3,
    /// n × (c₂ − pivot): rod pin velocity per unit θ̇, m.
    pub rod_pin_tangent: Vector3,
    /// Crank's centre of mass relative to its pivot, m.
    pub crank_arm: Vector3,
    /// Crank inertia about its centre of mass in base axes at θ.
    pub crank_inertia: Matrix3,
}

/// The motion of all 19 bodies, indexed as [`crate::BODIES`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyMotions {
    /// Per-body motion.
    pub bodies: [BodyMotion; BODY_COUNT],
}

/// Smallest |leg × hinge 1| accepted by the U-joint solution.
const U_JOINT_MIN_SINE: Real = 1e-9;
/// Smallest crank lever accepted, m.
const MIN_LEVER: Real = 1e-9;

/// Angular velocity and acceleration of a link through a two-hinge U joint whose hinge 1 `h1`
/// is constant in the base frame (hinge 2 ⟂ link, fixed to the link), from the link's unit
/// direction `s` and its first two derivatives. Returns (ω, ω̇, hinge 2, h1 × h2, [q̇₁, q̇₂]).
#[inline]
pub(crate) fn u_joint_link(
    s: &Vector3,
    sd: &Vector3,
    sdd: &Vector3,
    h1: &Vector3,
    actuator: Actuator,
) -> Result<(Vector3, Vector3, Vector3, Vector3, [Real; 2]), DynamicsError> {
    let c = s.cross(h1);
    let sine = c.norm();
    if sine.is_nan() || sine <= U_JOINT_MIN_SINE {
        return Err(DynamicsError::UJointLocked { actuator, sine });
    }
    let h2 = c / sine;
    let k = h1.cross(&h2);
    // s·k = |s × h1| for h2 = (s × h1)/|s × h1|.
    let sk = s.dot(&k);
    // ω = ω⊥ + λ s lies in span(h1, h2): ω·k = 0.
    let w_perp = s.cross(sd);
    let w = w_perp - s * (w_perp.dot(&k) / sk);
    let q1 = w.dot(h1);
    let q2 = w.dot(&h2);
    // ω̇ = q̈₁ h1 + q̈₂ h2 + q̇₁ q̇₂ k (h2 turns with the link): ω̇·k = q̇₁ q̇₂.
    let dw_perp = s.cross(&(sdd - w.cross(sd)));
    let dw = dw_perp + s * ((q1 * q2 - dw_perp.dot(&k)) / sk);
    Ok((w, dw, h2, k, [q1, q2]))
}

/// Rotation by `theta` about the unit axis `n` (Rodrigues).
#[inline]
pub(crate) fn axis_rotation(n: &Vector3, theta: Real) -> Matrix3 {
    let (s, c) = libm::sincos(theta);
    let k = n.cross_matrix();
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

impl Dynamics {
    /// Second-order kinematics of straight leg `i` at `st` under platform motion `pm`.
    ///
    /// Allocation-free.
    pub fn straight_motion(
        &self,
        i: usize,
        st: &StraightState,
        pm: &PlatformMotion,
    ) -> Result<StraightMotion, DynamicsError> {
        let leg = &self.table.straight[i];
        let s = st.direction;
        let l = st.length;
        let (bd, bdd) = pm.point(&st.arm);
        let ld = s.dot(&bd);
        let sd = (bd - s * ld) / l;
        let ldd = s.dot(&bdd) + sd.norm_squared() * l;
        let sdd = (bdd - s * ldd - sd * (2.0 * ld)) / l;
        let (w, dw, h2, k, q) = u_joint_link(&s, &sd, &sdd, &leg.u_axis, Actuator::straight(i))?;
        let cb = leg.barrel.com;
        let cr = leg.rod.com;
        let barrel = BodyMotion {
            com: leg.base_joint + s * cb,
            velocity: sd * cb,
            acceleration: sdd * cb,
            angular_velocity: w,
            angular_acceleration: dw,
        };
        let rod = BodyMotion {
            com: st.platform_joint - s * cr,
            velocity: bd - sd * cr,
            acceleration: bdd - sdd * cr,
            angular_velocity: w,
            angular_acceleration: dw,
        };
        Ok(StraightMotion {
            barrel,
            rod,
            direction: s,
            length: [l, ld, ldd],
            hinge2: h2,
            torque_axis: k,
            hinge_rates: q,
        })
    }

    /// Second-order kinematics of bell crank `i` at `st` under platform motion `pm`.
    ///
    /// Allocation-free.
    pub fn bell_crank_motion(
        &self,
        i: usize,
        st: &BellCrankState,
        pm: &PlatformMotion,
    ) -> Result<BellCrankMotion, DynamicsError> {
        let leg = &self.table.bell_crank[i];
        let actuator = Actuator::bell_crank(i);
        let n = leg.crank_axis;
        let o = leg.crank_pivot;
        let u = st.rod_direction;
        let big_l = leg.rod_length;
        let r2 = st.rod_pin - o;
        let r1 = st.cylinder_pin - o;
        let tan2 = n.cross(&r2);
        let tan1 = n.cross(&r1);
        let (dd, ddd) = pm.point(&st.arm);
        // Rod constraint |d − c₂| = L to second order (as the kinematics crate's eq. 14).
        let lever = u.dot(&tan2);
        if lever.abs().is_nan() || lever.abs() <= MIN_LEVER {
            return Err(DynamicsError::DeadCentre { actuator, lever });
        }
        let th_d = u.dot(&dd) / lever;
        let c2d = tan2 * th_d;
        let ud = (dd - c2d) / big_l;
        let cen2 = n.cross(&tan2);
        let th_dd = (u.dot(&(ddd - cen2 * (th_d * th_d))) + ud.norm_squared() * big_l) / lever;
        let c2dd = tan2 * th_dd + cen2 * (th_d * th_d);
        let udd = (ddd - c2dd) / big_l;
        let (w_rod, dw_rod, h2, k, _) = u_joint_link(&u, &ud, &udd, &n, actuator)?;
        let crod = leg.rod.com;
        let rod = BodyMotion {
            com: st.rod_pin + u * crod,
            velocity: c2d + ud * crod,
            acceleration: c2dd + udd * crod,
            angular_velocity: w_rod,
            angular_acceleration: dw_rod,
        };
        // Crank: a rigid body turning about n through the pivot.
        let rot = axis_rotation(&n, st.theta);
        let rc = rot * (leg.crank.com - o);
        let ntc = n.cross(&rc);
        let crank = BodyMotion {
            com: o + rc,
            velocity: ntc * th_d,
            acceleration: ntc * th_dd + n.cross(&ntc) * (th_d * th_d),
            angular_velocity: n * th_d,
            angular_acceleration: n * th_dd,
        };
        let crank_inertia = rot * leg.crank.inertia * rot.transpose();
        // Cylinder c₀ → c₁, turning about an axis ∥ n through c₀.
        let t = st.cylinder_direction;
        let l = st.length;
        let p = n.cross(&t);
        let c1d = tan1 * th_d;
        let c1dd = tan1 * th_dd + n.cross(&tan1) * (th_d * th_d);
        let ld = t.dot(&c1d);
        let td = (c1d - t * ld) / l;
        let ldd = t.dot(&c1dd) + td.norm_squared() * l;
        let tdd = (c1dd - t * ldd - td * (2.0 * ld)) / l;
        let phi_d = p.dot(&td);
        let phi_dd = p.dot(&tdd);
        let cb = leg.barrel.com;
        let cp = leg.piston.com;
        let barrel = BodyMotion {
            com: leg.cylinder_base + t * cb,
            velocity: td * cb,
            acceleration: tdd * cb,
            angular_velocity: n * phi_d,
            angular_acceleration: n * phi_dd,
        };
        let piston = BodyMotion {
            com: st.cylinder_pin - t * cp,
            velocity: c1d - td * cp,
            acceleration: c1dd - tdd * cp,
            angular_velocity: n * phi_d,
            angular_acceleration: n * phi_dd,
        };
        Ok(BellCrankMotion {
            crank,
            rod,
            barrel,
            piston,
            theta: [st.theta, th_d, th_dd],
            length: [l, ld, ldd],
            cylinder_direction: t,
            cylinder_normal: p,
            rod_direction: u,
            hinge2: h2,
            torque_axis: k,
            cylinder_pin_tangent: tan1,
            rod_pin_tangent: tan2,
            crank_arm: rc,
            crank_inertia,
        })
    }

    /// Motion of all 19 bodies for pose coordinates `pose`, rates ẋ and accelerations ẍ.
    ///
    /// Allocation-free.
    pub fn body_motions(
        &self,
        pose: &Pose,
        rates: &PoseRates,
        accel: &PoseRates,
    ) -> Result<BodyMotions, DynamicsError> {
        let legs = self.table.leg_states(pose)?;
        let pm = PlatformMotion::from_pose_rates(pose, rates, accel);
        self.body_motions_at(&legs, &pm)
    }

    /// Motion of all 19 bodies at leg states `legs` under platform motion `pm`.
    pub fn body_motions_at(
        &self,
        legs: &LegStates,
        pm: &PlatformMotion,
    ) -> Result<BodyMotions, DynamicsError> {
        let mut bodies = [BodyMotion::ZERO; BODY_COUNT];
        let c = legs.rotation * self.com;
        let (v, a) = pm.point(&c);
        bodies[0] = BodyMotion {
            com: legs.pose.position + c,
            velocity: v,
            acceleration: a,
            angular_velocity: pm.w,
            angular_acceleration: pm.dw,
        };
        for (i, st) in legs.straight.iter().enumerate() {
            let m = self.straight_motion(i, st, pm)?;
            let b = crate::Body::straight_barrel_index(i);
            bodies[b] = m.barrel;
            bodies[b + 1] = m.rod;
        }
        for (i, st) in legs.bell_crank.iter().enumerate() {
            let m = self.bell_crank_motion(i, st, pm)?;
            let b = crate::Body::crank_index(i);
            bodies[b] = m.crank;
            bodies[b + 1] = m.rod;
            bodies[b + 2] = m.barrel;
            bodies[b + 3] = m.piston;
        }
        Ok(BodyMotions { bodies })
    }
}
