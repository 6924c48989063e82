//! The validated table model: geometry, joint limits and inertial parameters of all 19 bodies.
//!
//! Built from the table TOML by [`crate::config`] (with `std`) or directly in code; every
//! vector is in SI units, base-frame points in the base frame A, platform points in the
//! platform frame B.

use crate::{Matrix3, Pose, Real, Vector3};

/// Limits of a two-hinge universal joint, as largest excursions of each hinge from its
/// angle at home, rad.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UJointLimits {
    /// Hinge 1 (the axis fixed to the body the joint is mounted on).
    pub hinge1: Real,
    /// Hinge 2 (the axis fixed to the link).
    pub hinge2: Real,
}

/// Limits of a spherical joint in the swing–twist form: the link's direction, seen from the
/// platform, may leave its direction at home by an elliptical cone with half-angles
/// `swing[0]` (toward the housing's reference direction) and `swing[1]` (toward the third
/// axis); the platform may turn about the link axis by at most `twist` from home.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphericalLimits {
    /// Elliptical cone half-angles, rad.
    pub swing: [Real; 2],
    /// Largest twist about the link axis, rad (`Real::INFINITY` when the joint turns freely).
    pub twist: Real,
    /// Reference direction of the housing, platform frame (unit, ⟂ `axis` after
    /// [`Table::finish`]).
    pub reference: Vector3,
    /// The housing axis, platform frame: the link's direction at home, pointing from the
    /// joint into the link. Set by [`Table::finish`].
    pub axis: Vector3,
}

/// A rigid body with a general inertia tensor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidBody {
    /// Mass, kg.
    pub mass: Real,
    /// Centre of mass (frame documented where used).
    pub com: Vector3,
    /// Inertia tensor about the centre of mass (axes documented where used), kg·m².
    pub inertia: Matrix3,
}

/// An axisymmetric cylinder part (barrel or piston with rod), described along its own axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CylinderBody {
    /// Mass, kg.
    pub mass: Real,
    /// Distance of the centre of mass from the joint the part is pinned to, along the leg, m.
    pub com: Real,
    /// Moment of inertia about the part's own axis through the centre of mass, kg·m².
    pub inertia_axial: Real,
    /// Moment of inertia about any transverse axis through the centre of mass, kg·m².
    pub inertia_transverse: Real,
    /// Length from the joint along the leg, for collision checks, m.
    pub length: Real,
    /// Outer radius, for collision checks, m.
    pub radius: Real,
}

/// The crank rod of a bell crank: an axisymmetric link from the crank's U joint to the
/// platform's spherical joint.
pub type RodBody = CylinderBody;

/// Straight actuator: base universal joint — prismatic cylinder — platform spherical joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StraightLeg {
    /// U joint centre aᵢ, base frame.
    pub base_joint: Vector3,
    /// U joint hinge-1 axis (fixed to the base), base frame, unit.
    pub u_axis: Vector3,
    /// Spherical joint centre bᵢ, platform frame.
    pub platform_joint: Vector3,
    /// Shortest and longest length between joint centres, m.
    pub length_min: Real,
    /// Longest length between joint centres, m.
    pub length_max: Real,
    /// Universal-joint limits.
    pub u_limits: UJointLimits,
    /// Spherical-joint limits.
    pub s_limits: SphericalLimits,
    /// Barrel (pinned to the U joint).
    pub barrel: CylinderBody,
    /// Piston with rod (pinned to the spherical joint).
    pub rod: CylinderBody,
    /// Performance limits.
    pub rates: ActuatorLimits,
}

/// Assembly branch of a bell crank: which of the two crank angles that satisfy the rod
/// constraint (eq. 6) the mechanism is assembled on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Branch {
    /// θ = atan2(B, A) + acos(C/ρ).
    Plus,
    /// θ = atan2(B, A) − acos(C/ρ).
    Minus,
}

impl Branch {
    /// +1 or −1.
    pub fn sign(self) -> Real {
        match self {
            Self::Plus => 1.0,
            Self::Minus => -1.0,
        }
    }
}

/// Rate and force limits of one actuator, used by profile pre-checks and the runtime.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatorLimits {
    /// Largest |l̇|, m/s.
    pub velocity: Real,
    /// Largest |l̈|, m/s².
    pub acceleration: Real,
    /// Largest |force|, N.
    pub force: Real,
}

/// A point of a crank written about the crank axis: p(θ) = pivot + par + cos θ·e1 + sin θ·e2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct CrankPoint {
    pub par: Vector3,
    pub e1: Vector3,
    pub e2: Vector3,
}

impl CrankPoint {
    pub(crate) fn new(pivot: &Vector3, axis: &Vector3, point: &Vector3) -> Self {
        let r = point - pivot;
        let par = axis * axis.dot(&r);
        let e1 = r - par;
        let e2 = axis.cross(&e1);
        Self { par, e1, e2 }
    }

    /// Position relative to the pivot at crank angle with (sin θ, cos θ).
    #[inline]
    pub(crate) fn at(&self, s: Real, c: Real) -> Vector3 {
        self.par + self.e1 * c + self.e2 * s
    }

    /// Radius of the point's circle about the axis.
    pub(crate) fn radius(&self) -> Real {
        self.e1.norm()
    }
}

/// Bell-crank actuator: 1 S + 1 P + 1 U + 3 R (the crank on a base revolute joint, the
/// cylinder between a base revolute pivot and a revolute joint on the crank, the crank rod
/// with a U joint on the crank and a spherical joint on the platform).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BellCrankLeg {
    /// Crank pivot, base frame.
    pub crank_pivot: Vector3,
    /// Crank axis, base frame, unit; θ turns right-handed about it.
    pub crank_axis: Vector3,
    /// Crank's cylinder pin c₁ at θ = 0, base frame.
    pub cylinder_pin: Vector3,
    /// Crank's rod pin (U joint centre) c₂ at θ = 0, base frame.
    pub rod_pin: Vector3,
    /// Cylinder base pivot c₀, base frame (its axis is parallel to the crank axis).
    pub cylinder_base: Vector3,
    /// Platform spherical joint centre dᵢ, platform frame.
    pub platform_joint: Vector3,
    /// Crank rod length L between joint centres, m.
    pub rod_length: Real,
    /// Assembly branch.
    pub branch: Branch,
    /// Crank angle range, rad.
    pub theta_min: Real,
    /// Crank angle range, rad.
    pub theta_max: Real,
    /// Cylinder length range between pivot centres, m.
    pub length_min: Real,
    /// Cylinder length range between pivot centres, m.
    pub length_max: Real,
    /// Limits of the rod's U joint on the crank (hinge 1 ∥ crank axis).
    pub u_limits: UJointLimits,
    /// Limits of the rod's spherical joint on the platform.
    pub s_limits: SphericalLimits,
    /// The crank: centre of mass at θ = 0 and inertia about it in base axes at θ = 0.
    pub crank: RigidBody,
    /// Crank radius for collision checks (capsules pivot–c₁ and pivot–c₂), m.
    pub crank_radius: Real,
    /// Crank rod, measured from its U joint.
    pub rod: RodBody,
    /// Cylinder barrel, pinned at c₀.
    pub barrel: CylinderBody,
    /// Piston with rod, pinned at c₁.
    pub piston: CylinderBody,
    /// Performance limits.
    pub rates: ActuatorLimits,
    pub(crate) c1: CrankPoint,
    pub(crate) c2: CrankPoint,
}

impl BellCrankLeg {
    /// Recomputes the crank-point decompositions after editing the public fields.
    pub fn refresh(&mut self) {
        self.c1 = CrankPoint::new(&self.crank_pivot, &self.crank_axis, &self.cylinder_pin);
        self.c2 = CrankPoint::new(&self.crank_pivot, &self.crank_axis, &self.rod_pin);
    }

    /// Crank-arm radius to the cylinder pin, m.
    pub fn cylinder_arm(&self) -> Real {
        self.c1.radius()
    }

    /// Crank-arm radius to the rod pin, m.
    pub fn rod_arm(&self) -> Real {
        self.c2.radius()
    }

    /// Position of the cylinder pin c₁(θ), base frame.
    pub fn cylinder_pin_at(&self, theta: Real) -> Vector3 {
        let (s, c) = crate::math::sincos(theta);
        self.crank_pivot + self.c1.at(s, c)
    }

    /// Position of the rod pin c₂(θ), base frame.
    pub fn rod_pin_at(&self, theta: Real) -> Vector3 {
        let (s, c) = crate::math::sincos(theta);
        self.crank_pivot + self.c2.at(s, c)
    }
}

/// The moving platform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Platform {
    /// Mass, kg.
    pub mass: Real,
    /// Inertia about P (its centre of mass) in platform axes, kg·m².
    pub inertia: Matrix3,
    /// Home pose of P in the base frame.
    pub home: Pose,
    /// Plan size [length along x_B, width along y_B], m (collision outline).
    pub size: [Real; 2],
    /// Thickness, m; the plate spans z_B ∈ [−t/2, t/2].
    pub thickness: Real,
}

/// The whole table: platform, S1–S3, T1–T3, gravity, clearance and thresholds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// The platform.
    pub platform: Platform,
    /// S1–S3.
    pub straight: [StraightLeg; 3],
    /// T1–T3.
    pub bell_crank: [BellCrankLeg; 3],
    /// Gravity, base frame, m/s².
    pub gravity: Vector3,
    /// Least allowed distance between the surfaces of any two moving links, m.
    pub clearance: Real,
    /// Dead-centre threshold: a crank/rod or cylinder/crank transmission whose |cos| falls
    /// below it is reported as near-singular.
    pub dead_centre_threshold: Real,
    /// Condition-number threshold above which a pose is reported as near-singular.
    pub condition_threshold: Real,
    /// Characteristic length for the scaled condition number, m.
    pub characteristic_length: Real,
    /// Joint-angle values at home, from which the joint limits are measured.
    pub(crate) home_joints: crate::limits::JointAngles,
}

impl Table {
    /// Each actuator's stroke (length_min, length_max), m, S1…T3.
    pub fn strokes(&self) -> [(Real, Real); 6] {
        let [s1, s2, s3] = &self.straight;
        let [t1, t2, t3] = &self.bell_crank;
        [
            (s1.length_min, s1.length_max),
            (s2.length_min, s2.length_max),
            (s3.length_min, s3.length_max),
            (t1.length_min, t1.length_max),
            (t2.length_min, t2.length_max),
            (t3.length_min, t3.length_max),
        ]
    }

    /// Home pose.
    pub fn home(&self) -> Pose {
        self.platform.home
    }

    /// Fixes up derived data (crank decompositions, joint angles at home) after the public
    /// fields were set; fails when home is not reachable.
    pub fn finish(mut self) -> Result<Self, crate::IkError> {
        for leg in &mut self.bell_crank {
            leg.refresh();
        }
        let home = self.platform.home;
        let legs = self.leg_states(&home)?;
        // Spherical-joint housing references must be ⟂ the home link direction.
        let r = home.rotation();
        for (i, leg) in self.straight.iter_mut().enumerate() {
            let axis_b = r.transpose() * (-legs.straight[i].direction);
            leg.s_limits.reference = orthonormalise(&leg.s_limits.reference, &axis_b);
            leg.s_limits.axis = axis_b;
        }
        for (i, leg) in self.bell_crank.iter_mut().enumerate() {
            let axis_b = r.transpose() * (-legs.bell_crank[i].rod_direction);
            leg.s_limits.reference = orthonormalise(&leg.s_limits.reference, &axis_b);
            leg.s_limits.axis = axis_b;
        }
        self.home_joints = crate::limits::JointAngles::zero();
        self.home_joints = crate::limits::joint_angles_raw(&self, &home, &legs);
        Ok(self)
    }
}

fn orthonormalise(v: &Vector3, axis: &Vector3) -> Vector3 {
    let p = v - axis * axis.dot(v);
    let n = p.norm();
    if n > 0.0 {
        p / n
    } else {
        *v
    }
}
