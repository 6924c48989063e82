//! Closed-form inverse kinematics: straight lengths (eq. 4–5), crank angle from the rod
//! constraint (eq. 6) as A cos θ + B sin θ = C, cylinder length (eq. 7).

use crate::{Actuator, IkError, IkErrorKind, Matrix3, Pose, Real, Table, Vector3, Vector6};

/// Geometry of a straight actuator at a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StraightState {
    /// Length between joint centres dₛᵢ, m.
    pub length: Real,
    /// Unit vector sᵢ from the base joint aᵢ to the platform joint bᵢ.
    pub direction: Vector3,
    /// Platform joint centre bᵢ, base frame.
    pub platform_joint: Vector3,
    /// ᴬR·ᴮbᵢ: the arm from P to bᵢ, base axes.
    pub arm: Vector3,
}

/// Geometry of a bell-crank actuator at a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BellCrankState {
    /// Crank angle θᵢ, rad.
    pub theta: Real,
    /// Cylinder length dₜᵢ between pivot centres, m.
    pub length: Real,
    /// Unit vector tᵢ from the cylinder base pivot c₀ to the crank's cylinder pin c₁.
    pub cylinder_direction: Vector3,
    /// Unit vector from the rod pin c₂ to the platform joint dᵢ.
    pub rod_direction: Vector3,
    /// Cylinder pin c₁, base frame.
    pub cylinder_pin: Vector3,
    /// Rod pin c₂ (U joint centre), base frame.
    pub rod_pin: Vector3,
    /// Platform joint dᵢ, base frame.
    pub platform_joint: Vector3,
    /// ᴬR·ᴮdᵢ: the arm from P to dᵢ, base axes.
    pub arm: Vector3,
}

/// The geometry of all six legs at one pose (no limits applied).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LegStates {
    /// Pose these states belong to.
    pub pose: Pose,
    /// ᴬR of the pose.
    pub rotation: Matrix3,
    /// S1–S3.
    pub straight: [StraightState; 3],
    /// T1–T3.
    pub bell_crank: [BellCrankState; 3],
}

/// Inverse kinematics result: the six actuator lengths and the three crank angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ik {
    /// Actuator lengths S1–T3 between joint centres, m.
    pub lengths: Vector6,
    /// Crank angles of T1–T3, rad.
    pub crank_angles: [Real; 3],
    /// Full leg geometry.
    pub legs: LegStates,
}

impl LegStates {
    /// All-zero states (a placeholder to solve into).
    pub const ZERO: Self = Self {
        pose: Pose {
            position: Vector3::new(0.0, 0.0, 0.0),
            angles: Vector3::new(0.0, 0.0, 0.0),
        },
        rotation: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
        straight: [StraightState {
            length: 0.0,
            direction: Vector3::new(0.0, 0.0, 0.0),
            platform_joint: Vector3::new(0.0, 0.0, 0.0),
            arm: Vector3::new(0.0, 0.0, 0.0),
        }; 3],
        bell_crank: [BellCrankState {
            theta: 0.0,
            length: 0.0,
            cylinder_direction: Vector3::new(0.0, 0.0, 0.0),
            rod_direction: Vector3::new(0.0, 0.0, 0.0),
            cylinder_pin: Vector3::new(0.0, 0.0, 0.0),
            rod_pin: Vector3::new(0.0, 0.0, 0.0),
            platform_joint: Vector3::new(0.0, 0.0, 0.0),
            arm: Vector3::new(0.0, 0.0, 0.0),
        }; 3],
    };

    /// Actuator lengths S1–T3, m.
    pub fn lengths(&self) -> Vector6 {
        let s = &self.straight;
        let t = &self.bell_crank;
        Vector6::new(
            s[0].length,
            s[1].length,
            s[2].length,
            t[0].length,
            t[1].length,
            t[2].length,
        )
    }
}

impl Table {
    /// Leg geometry at `pose` with no stroke or angle limits applied: the solve itself.
    /// Fails only where the geometry has no solution (rod cannot reach, coincident joints).
    ///
    /// Allocation-free.
    pub fn leg_states(&self, pose: &Pose) -> Result<LegStates, IkError> {
        let mut out = LegStates::ZERO;
        self.solve_into(pose, &mut out)?;
        Ok(out)
    }

    /// [`Table::leg_states`] writing into `out` (no copy of the result).
    ///
    /// Allocation-free.
    pub fn solve_into(&self, pose: &Pose, out: &mut LegStates) -> Result<(), IkError> {
        if !pose.is_finite() {
            return Err(IkError {
                actuator: Actuator::S1,
                kind: IkErrorKind::NonFinitePose,
            });
        }
        let r = pose.rotation();
        let p = pose.position;
        out.pose = *pose;
        out.rotation = r;
        for (i, (leg, out)) in self
            .straight
            .iter()
            .zip(out.straight.iter_mut())
            .enumerate()
        {
            let arm = r * leg.platform_joint;
            let b = p + arm;
            let v = b - leg.base_joint;
            let length = v.norm();
            if !is_positive(length) {
                return Err(IkError {
                    actuator: Actuator::straight(i),
                    kind: IkErrorKind::Degenerate,
                });
            }
            *out = StraightState {
                length,
                direction: v / length,
                platform_joint: b,
                arm,
            };
        }
        for (i, (leg, out)) in self
            .bell_crank
            .iter()
            .zip(out.bell_crank.iter_mut())
            .enumerate()
        {
            let actuator = Actuator::bell_crank(i);
            let arm = r * leg.platform_joint;
            let d = p + arm;
            // |w + e1 cos θ + e2 sin θ|² = L²  ⇔  A cos θ + B sin θ = C  (eq. 6).
            let w = leg.crank_pivot + leg.c2.par - d;
            let e1 = &leg.c2.e1;
            let e2 = &leg.c2.e2;
            let a = 2.0 * w.dot(e1);
            let b = 2.0 * w.dot(e2);
            let base = w.norm_squared() + e1.norm_squared();
            let c = leg.rod_length * leg.rod_length - base;
            let rho = crate::math::sqrt(a * a + b * b);
            if !is_positive(rho) {
                return Err(IkError {
                    actuator,
                    kind: IkErrorKind::Degenerate,
                });
            }
            let ratio = c / rho;
            if ratio > 1.0 {
                let dmax = crate::math::sqrt(base + rho);
                return Err(IkError {
                    actuator,
                    kind: IkErrorKind::RodCannotReach {
                        by: leg.rod_length - dmax,
                        too_short: false,
                    },
                });
            }
            if ratio < -1.0 {
                let dmin = crate::math::sqrt((base - rho).max(0.0));
                return Err(IkError {
                    actuator,
                    kind: IkErrorKind::RodCannotReach {
                        by: dmin - leg.rod_length,
                        too_short: true,
                    },
                });
            }
            // θ = atan2(B, A) ± acos(C/ρ), evaluated through its sine and cosine: one sqrt
            // and one atan2 instead of atan2, acos and sincos.
            let sigma = leg.branch.sign();
            let root = crate::math::sqrt((rho * rho - c * c).max(0.0));
            let inv = 1.0 / (rho * rho);
            let ct = (a * c - sigma * b * root) * inv;
            let st = (b * c + sigma * a * root) * inv;
            let theta = crate::math::atan2(st, ct);
            let c2 = leg.crank_pivot + leg.c2.at(st, ct);
            let c1 = leg.crank_pivot + leg.c1.at(st, ct);
            let cyl = c1 - leg.cylinder_base;
            let length = cyl.norm();
            if !is_positive(length) {
                return Err(IkError {
                    actuator,
                    kind: IkErrorKind::Degenerate,
                });
            }
            *out = BellCrankState {
                theta,
                length,
                cylinder_direction: cyl / length,
                rod_direction: (d - c2) / leg.rod_length,
                cylinder_pin: c1,
                rod_pin: c2,
                platform_joint: d,
                arm,
            };
        }
        Ok(())
    }

    /// Inverse kinematics with the stroke and crank-angle limits applied: the six actuator
    /// lengths, or the first actuator (in S1–T3 order) that cannot attain `pose` and why.
    /// Joint tilt and collision limits are checked by [`Table::check_pose`].
    ///
    /// Allocation-free, no panics.
    pub fn ik(&self, pose: &Pose) -> Result<Ik, IkError> {
        let mut out = Ik {
            lengths: Vector6::zeros(),
            crank_angles: [0.0; 3],
            legs: LegStates::ZERO,
        };
        self.solve_into(pose, &mut out.legs)?;
        let legs = &out.legs;
        for (i, (leg, st)) in self.straight.iter().zip(legs.straight.iter()).enumerate() {
            check_stroke(
                Actuator::straight(i),
                st.length,
                leg.length_min,
                leg.length_max,
            )?;
        }
        for (i, (leg, st)) in self
            .bell_crank
            .iter()
            .zip(legs.bell_crank.iter())
            .enumerate()
        {
            let actuator = Actuator::bell_crank(i);
            if st.theta < leg.theta_min || st.theta > leg.theta_max {
                return Err(IkError {
                    actuator,
                    kind: IkErrorKind::CrankAngleOutOfRange {
                        theta: st.theta,
                        min: leg.theta_min,
                        max: leg.theta_max,
                    },
                });
            }
            check_stroke(actuator, st.length, leg.length_min, leg.length_max)?;
        }
        let t = &legs.bell_crank;
        out.crank_angles = [t[0].theta, t[1].theta, t[2].theta];
        out.lengths = legs.lengths();
        Ok(out)
    }

    /// Actuator lengths only (see [`Table::ik`]).
    pub fn actuator_lengths(&self, pose: &Pose) -> Result<Vector6, IkError> {
        self.ik(pose).map(|ik| ik.lengths)
    }
}

fn check_stroke(actuator: Actuator, length: Real, min: Real, max: Real) -> Result<(), IkError> {
    if length < min || length > max {
        Err(IkError {
            actuator,
            kind: IkErrorKind::StrokeExceeded { length, min, max },
        })
    } else {
        Ok(())
    }
}

/// Wraps an angle in [−3π, 3π] (atan2 + acos lies in [−π, 2π]) to (−π, π].
pub(crate) fn wrap_angle(a: Real) -> Real {
    use core::f64::consts::PI;
    if a > PI {
        a - 2.0 * PI
    } else if a <= -PI {
        a + 2.0 * PI
    } else {
        a
    }
}

/// `x > 0`, false for NaN: the guard against degenerate geometry.
#[inline]
pub(crate) fn is_positive(x: Real) -> bool {
    x > 0.0
}
