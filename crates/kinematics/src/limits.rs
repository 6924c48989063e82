//! Joint angle limits (U hinges, spherical swing–twist) and link collisions (capsules), and
//! the full feasibility check of a pose.

use crate::ik::LegStates;
use crate::{Actuator, IkError, IkErrorKind, Matrix3, Pose, Real, SphericalLimits, Table, Vector3};
use core::fmt;

/// Angles of the twelve passive joints that have limits, measured from home.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointAngles {
    /// U-joint hinge angles [q₁, q₂] of S1–T3 (S: base U; T: the rod's U on the crank, q₁
    /// relative to the crank).
    pub u: [[Real; 2]; 6],
    /// Spherical-joint swing [toward reference, toward third axis] of S1–T3.
    pub swing: [[Real; 2]; 6],
    /// Spherical-joint twist about the link axis of S1–T3.
    pub twist: [Real; 6],
}

impl JointAngles {
    pub(crate) const fn zero() -> Self {
        Self {
            u: [[0.0; 2]; 6],
            swing: [[0.0; 2]; 6],
            twist: [0.0; 6],
        }
    }
}

/// Which joint of a leg.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// The universal joint (S: at the base; T: the rod's, on the crank).
    Universal,
    /// The spherical joint on the platform.
    Spherical,
}

/// A moving link, for collision reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// A leg's cylinder barrel.
    Barrel(Actuator),
    /// A leg's piston with rod.
    Piston(Actuator),
    /// A bell crank's crank (either arm).
    Crank(Actuator),
    /// A bell crank's crank rod.
    CrankRod(Actuator),
    /// The platform plate's outline.
    Platform,
}

impl Link {
    /// The leg the link belongs to (`None` for the platform).
    pub fn actuator(&self) -> Option<Actuator> {
        match *self {
            Self::Barrel(a) | Self::Piston(a) | Self::Crank(a) | Self::CrankRod(a) => Some(a),
            Self::Platform => None,
        }
    }

    /// Short name of the link's owner for `collision:S1-T2` style labels.
    pub fn owner_name(&self) -> &'static str {
        self.actuator().map_or("platform", Actuator::name)
    }
}

/// The first limit a pose breaks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Violation {
    /// IK failed: rod reach, stroke or crank angle.
    Ik(IkError),
    /// A passive joint left its range.
    JointTilt {
        /// Leg.
        actuator: Actuator,
        /// Which joint.
        joint: JointKind,
        /// Normalised excursion (> 1 is outside).
        ratio: Real,
    },
    /// Two links came closer than the clearance.
    Collision {
        /// First link.
        a: Link,
        /// Second link.
        b: Link,
        /// Surface distance, m (negative when they overlap).
        distance: Real,
    },
}

impl Violation {
    /// The limit as Table 1 labels it: `stroke:S2`, `crank_angle:T1`, `joint_tilt:S3`,
    /// `collision:S1-T2`, `rod_reach:T3`, `degenerate:S1`.
    pub fn label(&self) -> Label {
        match *self {
            Self::Ik(e) => {
                let kind = match e.kind {
                    IkErrorKind::StrokeExceeded { .. } => "stroke",
                    IkErrorKind::CrankAngleOutOfRange { .. } => "crank_angle",
                    IkErrorKind::RodCannotReach { .. } => "rod_reach",
                    _ => "degenerate",
                };
                Label::One(kind, e.actuator.name())
            }
            Self::JointTilt { actuator, .. } => Label::One("joint_tilt", actuator.name()),
            Self::Collision { a, b, .. } => Label::Two("collision", a.owner_name(), b.owner_name()),
        }
    }
}

/// Allocation-free label of a [`Violation`]; `Display` writes `kind:S1` or `kind:S1-T2`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Label {
    /// `kind:name`.
    One(&'static str, &'static str),
    /// `kind:a-b`.
    Two(&'static str, &'static str, &'static str),
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::One(k, a) => write!(f, "{k}:{a}"),
            Self::Two(k, a, b) => write!(f, "{k}:{a}-{b}"),
        }
    }
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Ik(e) => write!(f, "{e}"),
            Self::JointTilt {
                actuator,
                joint,
                ratio,
            } => {
                let j = match joint {
                    JointKind::Universal => "universal",
                    JointKind::Spherical => "spherical",
                };
                write!(
                    f,
                    "actuator {actuator}: {j} joint at {:.1} % of its range",
                    ratio * 100.0
                )
            }
            Self::Collision { a, b, distance } => {
                write!(
                    f,
                    "collision between {a:?} and {b:?}: surface distance {distance:.4} m"
                )
            }
        }
    }
}

/// U hinge angles (absolute, about a fixed reference) for a link direction `u` on a joint
/// whose first hinge axis is `h1`.
fn u_hinges(u: &Vector3, h1: &Vector3) -> [Real; 2] {
    let s = u.dot(h1).clamp(-1.0, 1.0);
    let q2 = crate::math::asin(s);
    let p = u - h1 * s;
    let r = perpendicular_reference(h1);
    let q1 = crate::math::atan2(h1.cross(&r).dot(&p), r.dot(&p));
    [q1, q2]
}

/// A fixed unit vector ⟂ `h` (deterministic).
fn perpendicular_reference(h: &Vector3) -> Vector3 {
    let aux = if h.z.abs() < 0.9 {
        Vector3::z()
    } else {
        Vector3::x()
    };
    let p = aux - h * h.dot(&aux);
    p / p.norm()
}

/// Swing [toward reference, toward third] and raw twist of a spherical joint.
fn spherical(
    rot: &Matrix3,
    u_link: &Vector3,
    h1: &Vector3,
    lim: &SphericalLimits,
) -> ([Real; 2], Real) {
    // Link direction from the joint into the link, platform frame.
    let w = rot.transpose() * (-u_link);
    let third = lim.axis.cross(&lim.reference);
    let wa = w.dot(&lim.axis);
    let swing = [
        crate::math::atan2(w.dot(&lim.reference), wa),
        crate::math::atan2(w.dot(&third), wa),
    ];
    // Twist: the platform's reference about the link axis, against the U's second hinge,
    // which is fixed to the link.
    let h2 = u_link.cross(h1);
    let h2 = h2 / h2.norm();
    let rw = rot * lim.reference;
    let rp = rw - u_link * u_link.dot(&rw);
    let twist = crate::math::atan2(h2.cross(&rp).dot(u_link), h2.dot(&rp));
    (swing, twist)
}

/// Joint angles before subtracting home (the swing is already relative to home).
pub(crate) fn joint_angles_raw(table: &Table, _pose: &Pose, legs: &LegStates) -> JointAngles {
    let mut out = JointAngles::zero();
    let rot = &legs.rotation;
    for (i, (leg, st)) in table.straight.iter().zip(legs.straight.iter()).enumerate() {
        out.u[i] = u_hinges(&st.direction, &leg.u_axis);
        let (sw, tw) = spherical(rot, &st.direction, &leg.u_axis, &leg.s_limits);
        out.swing[i] = sw;
        out.twist[i] = tw;
    }
    for (i, (leg, st)) in table
        .bell_crank
        .iter()
        .zip(legs.bell_crank.iter())
        .enumerate()
    {
        let mut q = u_hinges(&st.rod_direction, &leg.crank_axis);
        q[0] -= st.theta;
        out.u[3 + i] = q;
        let (sw, tw) = spherical(rot, &st.rod_direction, &leg.crank_axis, &leg.s_limits);
        out.swing[3 + i] = sw;
        out.twist[3 + i] = tw;
    }
    out
}

impl Table {
    /// Passive joint angles at `legs`, measured from home.
    ///
    /// Allocation-free.
    pub fn joint_angles(&self, legs: &LegStates) -> JointAngles {
        let mut a = joint_angles_raw(self, &legs.pose, legs);
        let h = &self.home_joints;
        for i in 0..6 {
            for k in 0..2 {
                a.u[i][k] = crate::ik::wrap_angle(a.u[i][k] - h.u[i][k]);
            }
            a.twist[i] = crate::ik::wrap_angle(a.twist[i] - h.twist[i]);
        }
        a
    }

    /// The worst joint-limit ratio of each leg's U and spherical joints (> 1 is outside).
    pub fn joint_limit_ratios(&self, legs: &LegStates) -> [[Real; 2]; 6] {
        let a = self.joint_angles(legs);
        core::array::from_fn(|i| {
            let (ul, sl) = if i < 3 {
                (self.straight[i].u_limits, self.straight[i].s_limits)
            } else {
                (
                    self.bell_crank[i - 3].u_limits,
                    self.bell_crank[i - 3].s_limits,
                )
            };
            let u = (a.u[i][0].abs() / ul.hinge1).max(a.u[i][1].abs() / ul.hinge2);
            let e = crate::math::hypot(a.swing[i][0] / sl.swing[0], a.swing[i][1] / sl.swing[1]);
            let s = e.max(a.twist[i].abs() / sl.twist);
            [u, s]
        })
    }

    /// Every link as a capsule (segment and radius) at `legs`.
    pub fn capsules(&self, legs: &LegStates) -> [(Link, Capsule); CAPSULES] {
        let mut out = [(
            Link::Platform,
            Capsule {
                a: Vector3::zeros(),
                b: Vector3::zeros(),
                radius: 0.0,
            },
        ); CAPSULES];
        let mut k = 0;
        let mut push = |link: Link, a: Vector3, b: Vector3, radius: Real| {
            if let Some(slot) = out.get_mut(k) {
                *slot = (link, Capsule { a, b, radius });
            }
            k += 1;
        };
        for (i, (leg, st)) in self.straight.iter().zip(legs.straight.iter()).enumerate() {
            let act = Actuator::straight(i);
            let s = st.direction;
            push(
                Link::Barrel(act),
                leg.base_joint,
                leg.base_joint + s * leg.barrel.length,
                leg.barrel.radius,
            );
            push(
                Link::Piston(act),
                st.platform_joint,
                st.platform_joint - s * leg.rod.length,
                leg.rod.radius,
            );
        }
        for (i, (leg, st)) in self
            .bell_crank
            .iter()
            .zip(legs.bell_crank.iter())
            .enumerate()
        {
            let act = Actuator::bell_crank(i);
            let t = st.cylinder_direction;
            push(
                Link::Barrel(act),
                leg.cylinder_base,
                leg.cylinder_base + t * leg.barrel.length,
                leg.barrel.radius,
            );
            push(
                Link::Piston(act),
                st.cylinder_pin,
                st.cylinder_pin - t * leg.piston.length,
                leg.piston.radius,
            );
            push(
                Link::Crank(act),
                leg.crank_pivot,
                st.cylinder_pin,
                leg.crank_radius,
            );
            push(
                Link::Crank(act),
                leg.crank_pivot,
                st.rod_pin,
                leg.crank_radius,
            );
            push(
                Link::CrankRod(act),
                st.rod_pin,
                st.platform_joint,
                leg.rod.radius,
            );
        }
        let [lx, ly] = self.platform.size;
        let (hx, hy) = (lx / 2.0, ly / 2.0);
        let corners = [
            Vector3::new(hx, hy, 0.0),
            Vector3::new(-hx, hy, 0.0),
            Vector3::new(-hx, -hy, 0.0),
            Vector3::new(hx, -hy, 0.0),
        ];
        let p = legs.pose.position;
        let r = &legs.rotation;
        for c in 0..4 {
            let a = p + r * corners[c];
            let b = p + r * corners[(c + 1) % 4];
            push(Link::Platform, a, b, self.platform.thickness / 2.0);
        }
        out
    }

    /// The closest pair of links that may collide, with their surface distance minus the
    /// clearance (negative means a collision).
    ///
    /// Allocation-free.
    pub fn closest_links(&self, legs: &LegStates) -> (Link, Link, Real) {
        let caps = self.capsules(legs);
        let mut best = (Link::Platform, Link::Platform, Real::INFINITY);
        for (i, (la, ca)) in caps.iter().enumerate() {
            for (lb, cb) in caps.iter().skip(i + 1) {
                if !may_collide(la, lb) {
                    continue;
                }
                let d = segment_distance(&ca.a, &ca.b, &cb.a, &cb.b) - ca.radius - cb.radius;
                if d < best.2 {
                    best = (*la, *lb, d);
                }
            }
        }
        (best.0, best.1, best.2 - self.clearance)
    }

    /// Full feasibility of a pose: stroke and crank limits (IK), passive joint limits, link
    /// clearances. Returns the leg geometry when feasible, otherwise the first limit broken.
    ///
    /// Allocation-free.
    pub fn check_pose(&self, pose: &Pose) -> Result<LegStates, Violation> {
        let ik = self.ik(pose).map_err(Violation::Ik)?;
        let legs = ik.legs;
        let ratios = self.joint_limit_ratios(&legs);
        for (i, r) in ratios.iter().enumerate() {
            let act = Actuator::from_index(i).unwrap_or(Actuator::S1);
            if r[0] > 1.0 {
                return Err(Violation::JointTilt {
                    actuator: act,
                    joint: JointKind::Universal,
                    ratio: r[0],
                });
            }
            if r[1] > 1.0 {
                return Err(Violation::JointTilt {
                    actuator: act,
                    joint: JointKind::Spherical,
                    ratio: r[1],
                });
            }
        }
        let (a, b, d) = self.closest_links(&legs);
        if d < 0.0 {
            return Err(Violation::Collision {
                a,
                b,
                distance: d + self.clearance,
            });
        }
        Ok(legs)
    }
}

/// Number of capsules: 2 per straight leg, 5 per bell crank, 4 platform edges.
pub const CAPSULES: usize = 3 * 2 + 3 * 5 + 4;

/// A segment with a radius.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Capsule {
    /// One end.
    pub a: Vector3,
    /// Other end.
    pub b: Vector3,
    /// Radius, m.
    pub radius: Real,
}

/// Links of one leg are jointed or nested by design, and the legs' upper links are attached
/// to the platform: those pairs are not checked.
fn may_collide(a: &Link, b: &Link) -> bool {
    match (a.actuator(), b.actuator()) {
        (Some(x), Some(y)) => x != y,
        (None, None) => false,
        (None, Some(_)) => {
            !matches!(b, Link::Piston(s) if !s.is_bell_crank()) && !matches!(b, Link::CrankRod(_))
        }
        (Some(_), None) => {
            !matches!(a, Link::Piston(s) if !s.is_bell_crank()) && !matches!(a, Link::CrankRod(_))
        }
    }
}

/// Least distance between segments [p1, q1] and [p2, q2] (closest points, clamped).
pub fn segment_distance(p1: &Vector3, q1: &Vector3, p2: &Vector3, q2: &Vector3) -> Real {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let eps = 1e-18;
    let (s, t);
    if a <= eps && e <= eps {
        return r.norm();
    }
    if a <= eps {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= eps {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > eps * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    (c1 - c2).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segment_distance_cases() {
        let v = Vector3::new;
        // Crossing skew lines 1 apart.
        let d = segment_distance(
            &v(-1.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            &v(0.0, -1.0, 1.0),
            &v(0.0, 1.0, 1.0),
        );
        assert!((d - 1.0).abs() < 1e-15);
        // Parallel, overlapping.
        let d = segment_distance(
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            &v(0.5, 2.0, 0.0),
            &v(2.0, 2.0, 0.0),
        );
        assert!((d - 2.0).abs() < 1e-15);
        // End to end.
        let d = segment_distance(
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
            &v(2.0, 0.0, 0.0),
            &v(3.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-15);
        // Point to segment.
        let d = segment_distance(
            &v(0.5, 1.0, 0.0),
            &v(0.5, 1.0, 0.0),
            &v(0.0, 0.0, 0.0),
            &v(1.0, 0.0, 0.0),
        );
        assert!((d - 1.0).abs() < 1e-15);
    }

    #[test]
    fn segment_distance_matches_brute_force() {
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..200 {
            let p1 = Vector3::new(rnd(), rnd(), rnd());
            let q1 = Vector3::new(rnd(), rnd(), rnd());
            let p2 = Vector3::new(rnd(), rnd(), rnd());
            let q2 = Vector3::new(rnd(), rnd(), rnd());
            let d = segment_distance(&p1, &q1, &p2, &q2);
            let mut best = f64::INFINITY;
            let n = 400;
            for i in 0..=n {
                let a = p1 + (q1 - p1) * (i as f64 / n as f64);
                // Closest point on segment 2 to a, exactly.
                let dd = q2 - p2;
                let t = ((a - p2).dot(&dd) / dd.norm_squared()).clamp(0.0, 1.0);
                best = best.min((a - (p2 + dd * t)).norm());
            }
            assert!(d <= best + 1e-12, "{d} > {best}");
            assert!(best - d < 2e-2, "{d} far below {best}");
        }
    }
}
