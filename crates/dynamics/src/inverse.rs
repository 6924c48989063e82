//! Inverse dynamics by the paper's decomposition (§3, eq. 19–28): per leg, the joint force
//! at the platform splits into a part along the leg and a part orthogonal to it; the
//! orthogonal parts come from each leg's own equations, the platform's Newton–Euler
//! equations (eq. 22) are solved once for the six axial parts, and each leg then yields its
//! actuator force (eq. 23, 28).
//!
//! Every step is a pure, allocation-free function of one leg's state; [`Dynamics::inverse_dynamics`]
//! runs them in order on the calling thread (the path the control cycle uses) and
//! [`Dynamics::inverse_dynamics_par`] runs the two per-leg steps on rayon.

use crate::motion::PlatformMotion;
use crate::{Dynamics, DynamicsError, Matrix3, Matrix6, Real, Vector3, Vector6};
use shaketable_kinematics::ik::LegStates;
use shaketable_kinematics::{Actuator, CylinderBody, Pose, PoseRates};

/// Result of the inverse dynamics at one state. Forces and moments in the base frame, N and
/// N·m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseDynamics {
    /// Actuator forces S1–T3, N, positive pushing the cylinder's ends apart.
    pub forces: Vector6,
    /// Actuator rates l̇ S1–T3, m/s.
    pub rates: Vector6,
    /// Actuator accelerations l̈ S1–T3, m/s².
    pub accelerations: Vector6,
    /// Axial parts fᵢ of the platform joint forces (along sᵢ or uᵢ, pointing from the leg
    /// into the platform): the solution of eq. 22, N.
    pub axial: Vector6,
    /// Force each leg exerts on the platform at its spherical joint, fᵢ·eᵢ + gᵢ, N.
    pub platform_joint_forces: [Vector3; 6],
    /// Torque each leg's U joint transmits about hinge 1 × hinge 2 (to the leg: from the
    /// base for S1–S3, from the crank to the crank rod for T1–T3), N·m.
    pub u_joint_torques: Vector6,
    /// Reaction force of the base U joint on each straight leg's barrel, N.
    pub base_joint_forces: [Vector3; 3],
    /// Force of each crank on its crank rod at the rod pin c₂, N.
    pub rod_pin_forces: [Vector3; 3],
    /// Force of each crank on its piston at the cylinder pin c₁ (in the crank plane), N.
    pub cylinder_pin_forces: [Vector3; 3],
    /// Reaction force of each crank pivot on its crank, N. The out-of-plane loads of the
    /// planar crank–cylinder loop are statically indeterminate; they are assigned to the
    /// crank pivot (the cylinder pins carry none).
    pub crank_pivot_forces: [Vector3; 3],
    /// Reaction moment of each crank pivot bearing on its crank about the pivot (⟂ the crank
    /// axis: the pivot is a free revolute), N·m.
    pub crank_pivot_moments: [Vector3; 3],
    /// Wrench the six legs apply to the platform: [force; moment about P], N and N·m.
    pub wrench: Vector6,
}

impl InverseDynamics {
    /// Mechanical power the actuators deliver, Σ hᵢ·l̇ᵢ, W.
    pub fn actuator_power(&self) -> Real {
        self.forces.dot(&self.rates)
    }
}

/// What one leg's first step (orthogonal parts, eq. 19–21 and 25) hands to the platform
/// step and to its own last step (eq. 23, 26–28).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LegPart {
    /// Unit direction of the leg line at the platform joint (s or u).
    pub e: Vector3,
    /// Arm from P to the platform joint, base axes.
    pub arm: Vector3,
    /// Orthogonal part of the force on the platform.
    pub g: Vector3,
    /// U joint torque about its torque axis.
    pub u_torque: Real,
    /// Actuator l̇, l̈.
    pub rate: Real,
    pub accel: Real,
    /// Straight: the piston's m(a − g). Bell crank: the crank rod's m(a − g).
    pub inertial: Vector3,
    /// Straight: m(a − g) of barrel and piston (base reaction).
    pub leg_inertial: Vector3,
    // Bell crank only.
    pub tan1: Vector3,
    pub tan2: Vector3,
    pub t: Vector3,
    pub p: Vector3,
    pub r1: Vector3,
    pub r2: Vector3,
    pub crank_term: Real,
    pub q_p: Real,
    pub p_tan1: Real,
    pub t_lever: Real,
    pub piston_term: Real,
    pub crank_inertial: Vector3,
    pub crank_moment: Vector3,
}

impl LegPart {
    pub(crate) const ZERO: Self = Self {
        e: Vector3::new(0.0, 0.0, 0.0),
        arm: Vector3::new(0.0, 0.0, 0.0),
        g: Vector3::new(0.0, 0.0, 0.0),
        u_torque: 0.0,
        rate: 0.0,
        accel: 0.0,
        inertial: Vector3::new(0.0, 0.0, 0.0),
        leg_inertial: Vector3::new(0.0, 0.0, 0.0),
        tan1: Vector3::new(0.0, 0.0, 0.0),
        tan2: Vector3::new(0.0, 0.0, 0.0),
        t: Vector3::new(0.0, 0.0, 0.0),
        p: Vector3::new(0.0, 0.0, 0.0),
        r1: Vector3::new(0.0, 0.0, 0.0),
        r2: Vector3::new(0.0, 0.0, 0.0),
        crank_term: 0.0,
        q_p: 0.0,
        p_tan1: 0.0,
        t_lever: 0.0,
        piston_term: 0.0,
        crank_inertial: Vector3::new(0.0, 0.0, 0.0),
        crank_moment: Vector3::new(0.0, 0.0, 0.0),
    };
}

/// One leg's final result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct LegResult {
    pub h: Real,
    pub force: Vector3,
    /// Straight: base U joint force. Bell crank: crank pivot force.
    pub reaction: Vector3,
    pub pivot_moment: Vector3,
    pub rod_pin: Vector3,
    pub cylinder_pin: Vector3,
}

impl LegResult {
    pub(crate) const ZERO: Self = Self {
        h: 0.0,
        force: Vector3::new(0.0, 0.0, 0.0),
        reaction: Vector3::new(0.0, 0.0, 0.0),
        pivot_moment: Vector3::new(0.0, 0.0, 0.0),
        rod_pin: Vector3::new(0.0, 0.0, 0.0),
        cylinder_pin: Vector3::new(0.0, 0.0, 0.0),
    };
}

/// I ω̇ + ω × I ω of an axisymmetric body with axis `s`, transverse and axial moments `it`, `ia`.
#[inline]
fn axisymmetric_euler(it: Real, ia: Real, s: &Vector3, w: &Vector3, dw: &Vector3) -> Vector3 {
    let d = ia - it;
    dw * it + s * (d * s.dot(dw)) + w.cross(s) * (d * s.dot(w))
}

#[inline]
fn sum_inertia(a: &CylinderBody, b: &CylinderBody) -> (Real, Real) {
    (
        a.inertia_transverse + b.inertia_transverse,
        a.inertia_axial + b.inertia_axial,
    )
}

impl Dynamics {
    /// Step 1 of leg `i` (0–5): its motion and the orthogonal part of its platform joint force.
    #[inline]
    pub(crate) fn leg_part(
        &self,
        i: usize,
        legs: &LegStates,
        pm: &PlatformMotion,
        out: &mut LegPart,
    ) -> Result<(), DynamicsError> {
        if i < 3 {
            self.straight_part(i, legs, pm, out)
        } else {
            self.bell_crank_part(i - 3, legs, pm, out)
        }
    }

    /// Straight leg, eq. 19–20 combined: moments of barrel and piston about the base U joint
    /// eliminate the internal prismatic force and moment; the U joint's torque about
    /// hinge 1 × hinge 2 takes the axial part.
    fn straight_part(
        &self,
        i: usize,
        legs: &LegStates,
        pm: &PlatformMotion,
        out: &mut LegPart,
    ) -> Result<(), DynamicsError> {
        let leg = &self.table.straight[i];
        let st = &legs.straight[i];
        let m = self.straight_motion(i, st, pm)?;
        let g = self.table.gravity;
        let s = m.direction;
        let l = m.length[0];
        let (it, ia) = sum_inertia(&leg.barrel, &leg.rod);
        let wb = (m.barrel.acceleration - g) * leg.barrel.mass;
        let wr = (m.rod.acceleration - g) * leg.rod.mass;
        let big_w = axisymmetric_euler(
            it,
            ia,
            &s,
            &m.barrel.angular_velocity,
            &m.barrel.angular_acceleration,
        ) + s.cross(&(wb * leg.barrel.com + wr * (l - leg.rod.com)));
        let k = m.torque_axis;
        let tau = big_w.dot(&s) / k.dot(&s);
        let gf = ((k * tau - big_w) / l).cross(&s);
        out.e = s;
        out.arm = st.arm;
        out.g = gf;
        out.u_torque = tau;
        out.rate = m.length[1];
        out.accel = m.length[2];
        out.inertial = wr;
        out.leg_inertial = wb + wr;
        Ok(())
    }

    /// Bell crank: crank rod (eq. 21, with the U joint's torque), cylinder (eq. 25) and the
    /// crank's data for eq. 26–28.
    fn bell_crank_part(
        &self,
        i: usize,
        legs: &LegStates,
        pm: &PlatformMotion,
        out: &mut LegPart,
    ) -> Result<(), DynamicsError> {
        let leg = &self.table.bell_crank[i];
        let st = &legs.bell_crank[i];
        let m = self.bell_crank_motion(i, st, pm)?;
        let g = self.table.gravity;
        let n = leg.crank_axis;
        // Crank rod about its U joint at c₂ (a moving point: Σ M = İ_c + (c − c₂) × m a_c).
        let u = m.rod_direction;
        let rod = &leg.rod;
        let w_rod = (m.rod.acceleration - g) * rod.mass;
        let big_w = axisymmetric_euler(
            rod.inertia_transverse,
            rod.inertia_axial,
            &u,
            &m.rod.angular_velocity,
            &m.rod.angular_acceleration,
        ) + u.cross(&w_rod) * rod.com;
        let k = m.torque_axis;
        let tau = big_w.dot(&u) / k.dot(&u);
        let gf = ((k * tau - big_w) / leg.rod_length).cross(&u);
        // Cylinder about its base pivot, component along n: fixes Q·p (eq. 25).
        let t = m.cylinder_direction;
        let p = m.cylinder_normal;
        let l = m.length[0];
        let wb = (m.barrel.acceleration - g) * leg.barrel.mass;
        let wp = (m.piston.acceleration - g) * leg.piston.mass;
        let it = leg.barrel.inertia_transverse + leg.piston.inertia_transverse;
        let w_cyl = it * m.barrel.angular_acceleration.dot(&n)
            + p.dot(&wb) * leg.barrel.com
            + p.dot(&wp) * (l - leg.piston.com);
        let q_p = w_cyl / l;
        let tan1 = m.cylinder_pin_tangent;
        let t_lever = t.dot(&tan1);
        if t_lever.abs().is_nan() || t_lever.abs() <= 1e-9 {
            return Err(DynamicsError::DeadCentre {
                actuator: Actuator::bell_crank(i),
                lever: t_lever,
            });
        }
        // Crank (eq. 27): everything but the pin forces.
        let ic = &m.crank_inertia;
        let wc = m.crank.angular_velocity;
        let euler_c = ic * m.crank.angular_acceleration + wc.cross(&(ic * wc));
        let wcr = (m.crank.acceleration - g) * leg.crank.mass;
        let crank_term = -wcr.dot(&n.cross(&m.crank_arm)) - n.dot(&euler_c);
        let crank_moment = euler_c + m.crank_arm.cross(&wcr);
        *out = LegPart {
            e: u,
            arm: st.arm,
            g: gf,
            u_torque: tau,
            rate: m.length[1],
            accel: m.length[2],
            inertial: w_rod,
            leg_inertial: Vector3::zeros(),
            tan1,
            tan2: m.rod_pin_tangent,
            t,
            p,
            r1: st.cylinder_pin - leg.crank_pivot,
            r2: st.rod_pin - leg.crank_pivot,
            crank_term,
            q_p,
            p_tan1: p.dot(&tan1),
            t_lever,
            piston_term: wp.dot(&t),
            crank_inertial: wcr,
            crank_moment,
        };
        Ok(())
    }

    /// Step 2, eq. 22: the platform (with payload) Newton–Euler equations about P solved for
    /// the six axial forces.
    pub(crate) fn platform_axial(
        &self,
        parts: &[LegPart; 6],
        legs: &LegStates,
        pm: &PlatformMotion,
    ) -> Result<Vector6, DynamicsError> {
        let r = &legs.rotation;
        let c = r * self.com;
        let iw: Matrix3 = r * self.inertia * r.transpose();
        let (_, ac) = pm.point(&c);
        let newton = (ac - self.table.gravity) * self.mass;
        let mut force = newton;
        let mut moment = iw * pm.dw + pm.w.cross(&(iw * pm.w)) + c.cross(&newton);
        let mut a = Matrix6::zeros();
        for (j, part) in parts.iter().enumerate() {
            force -= part.g;
            moment -= part.arm.cross(&part.g);
            let m = part.arm.cross(&part.e);
            a[(0, j)] = part.e.x;
            a[(1, j)] = part.e.y;
            a[(2, j)] = part.e.z;
            a[(3, j)] = m.x;
            a[(4, j)] = m.y;
            a[(5, j)] = m.z;
        }
        let rhs = Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z);
        solve6(a, rhs).ok_or(DynamicsError::PlatformSingular)
    }

    /// Step 3 of leg `i`: its actuator force and joint reactions from its axial force `f`.
    #[inline]
    pub(crate) fn leg_result(i: usize, part: &LegPart, f: Real) -> LegResult {
        let force = part.e * f + part.g;
        if i < 3 {
            // Eq. 23: Newton along the leg for the piston.
            LegResult {
                h: (part.inertial + force).dot(&part.e),
                force,
                reaction: part.leg_inertial + force,
                ..LegResult::ZERO
            }
        } else {
            // Eq. 24: the crank's force on the rod; eq. 26–27: the crank about its axis
            // gives the pin force along the cylinder; eq. 28: Newton along it for the piston.
            let rod_pin = part.inertial + force;
            let q_tan1 = -rod_pin.dot(&part.tan2) + part.crank_term;
            let q_t = (q_tan1 - part.q_p * part.p_tan1) / part.t_lever;
            let cylinder_pin = part.t * q_t + part.p * part.q_p;
            LegResult {
                h: part.piston_term - q_t,
                force,
                reaction: part.crank_inertial + rod_pin + cylinder_pin,
                pivot_moment: part.crank_moment
                    + part.r2.cross(&rod_pin)
                    + part.r1.cross(&cylinder_pin),
                rod_pin,
                cylinder_pin,
            }
        }
    }

    pub(crate) fn assemble(
        parts: &[LegPart; 6],
        f: &Vector6,
        res: &[LegResult; 6],
    ) -> InverseDynamics {
        let mut out = InverseDynamics {
            forces: Vector6::zeros(),
            rates: Vector6::zeros(),
            accelerations: Vector6::zeros(),
            axial: *f,
            platform_joint_forces: [Vector3::zeros(); 6],
            u_joint_torques: Vector6::zeros(),
            base_joint_forces: [Vector3::zeros(); 3],
            rod_pin_forces: [Vector3::zeros(); 3],
            cylinder_pin_forces: [Vector3::zeros(); 3],
            crank_pivot_forces: [Vector3::zeros(); 3],
            crank_pivot_moments: [Vector3::zeros(); 3],
            wrench: Vector6::zeros(),
        };
        let mut force = Vector3::zeros();
        let mut moment = Vector3::zeros();
        for (j, (part, r)) in parts.iter().zip(res.iter()).enumerate() {
            out.forces[j] = r.h;
            out.rates[j] = part.rate;
            out.accelerations[j] = part.accel;
            out.platform_joint_forces[j] = r.force;
            out.u_joint_torques[j] = part.u_torque;
            force += r.force;
            moment += part.arm.cross(&r.force);
            if j < 3 {
                out.base_joint_forces[j] = r.reaction;
            } else {
                out.rod_pin_forces[j - 3] = r.rod_pin;
                out.cylinder_pin_forces[j - 3] = r.cylinder_pin;
                out.crank_pivot_forces[j - 3] = r.reaction;
                out.crank_pivot_moments[j - 3] = r.pivot_moment;
            }
        }
        out.wrench = Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z);
        out
    }

    /// Inverse dynamics at leg states `legs` under platform motion `pm` (twist and its
    /// derivative), serial.
    ///
    /// Allocation-free, no panics.
    pub fn inverse_dynamics_at(
        &self,
        legs: &LegStates,
        pm: &PlatformMotion,
    ) -> Result<InverseDynamics, DynamicsError> {
        let mut parts = [LegPart::ZERO; 6];
        for (i, p) in parts.iter_mut().enumerate() {
            self.leg_part(i, legs, pm, p)?;
        }
        let f = self.platform_axial(&parts, legs, pm)?;
        let mut res = [LegResult::ZERO; 6];
        for (i, r) in res.iter_mut().enumerate() {
            *r = Self::leg_result(i, &parts[i], f[i]);
        }
        Ok(Self::assemble(&parts, &f, &res))
    }

    /// Inverse dynamics: the six actuator forces (and joint reactions) that move the
    /// platform with pose coordinates `pose`, rates ẋ and accelerations ẍ. The serial path:
    /// the one the control cycle calls.
    ///
    /// Allocation-free, no panics; failures name the actuator.
    pub fn inverse_dynamics(
        &self,
        pose: &Pose,
        rates: &PoseRates,
        accel: &PoseRates,
    ) -> Result<InverseDynamics, DynamicsError> {
        check_finite(rates, accel)?;
        let legs = self.table.leg_states(pose)?;
        let pm = PlatformMotion::from_pose_rates(pose, rates, accel);
        self.inverse_dynamics_at(&legs, &pm)
    }

    /// The same as [`Dynamics::inverse_dynamics`] with both per-leg steps run on rayon, six
    /// tasks each. Bit-identical results. Slower than the serial path on this mechanism:
    /// rayon's fork/join costs more than a leg's arithmetic (see `docs/dynamics.md`); not
    /// real-time safe (rayon parks threads on locks).
    #[cfg(feature = "parallel")]
    pub fn inverse_dynamics_par(
        &self,
        pose: &Pose,
        rates: &PoseRates,
        accel: &PoseRates,
    ) -> Result<InverseDynamics, DynamicsError> {
        use rayon::prelude::*;
        check_finite(rates, accel)?;
        let legs = self.table.leg_states(pose)?;
        let pm = PlatformMotion::from_pose_rates(pose, rates, accel);
        let mut parts = [LegPart::ZERO; 6];
        let mut status: [Result<(), DynamicsError>; 6] = [Ok(()); 6];
        parts
            .par_iter_mut()
            .zip(status.par_iter_mut())
            .enumerate()
            .for_each(|(i, (p, s))| *s = self.leg_part(i, &legs, &pm, p));
        for s in status {
            s?;
        }
        let f = self.platform_axial(&parts, &legs, &pm)?;
        let mut res = [LegResult::ZERO; 6];
        res.par_iter_mut()
            .enumerate()
            .for_each(|(i, r)| *r = Self::leg_result(i, &parts[i], f[i]));
        Ok(Self::assemble(&parts, &f, &res))
    }
}

/// Solves a x = b by Gaussian elimination with partial pivoting, unrolled for 6×6 (faster
/// than the generic LU for this one size). `None` when a pivot falls below 1e-12 of the
/// largest entry (the six leg lines are dependent) or the result is not finite.
#[inline]
pub(crate) fn solve6(mut a: Matrix6, mut b: Vector6) -> Option<Vector6> {
    let scale = a.amax();
    let tiny = scale * 1e-12;
    for c in 0..6 {
        let mut p = c;
        let mut best = a[(c, c)].abs();
        for r in (c + 1)..6 {
            let v = a[(r, c)].abs();
            if v > best {
                best = v;
                p = r;
            }
        }
        if best.is_nan() || best <= tiny {
            return None;
        }
        if p != c {
            a.swap_rows(p, c);
            b.swap_rows(p, c);
        }
        let inv = 1.0 / a[(c, c)];
        for r in (c + 1)..6 {
            let f = a[(r, c)] * inv;
            if f != 0.0 {
                for k in (c + 1)..6 {
                    a[(r, k)] -= f * a[(c, k)];
                }
                b[r] -= f * b[c];
            }
        }
    }
    let mut x = Vector6::zeros();
    for c in (0..6).rev() {
        let mut s = b[c];
        for k in (c + 1)..6 {
            s -= a[(c, k)] * x[k];
        }
        x[c] = s / a[(c, c)];
    }
    if x.iter().all(|v| v.is_finite()) {
        Some(x)
    } else {
        None
    }
}

pub(crate) fn check_finite(a: &Vector6, b: &Vector6) -> Result<(), DynamicsError> {
    if a.iter().chain(b.iter()).all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(DynamicsError::NonFinite)
    }
}
