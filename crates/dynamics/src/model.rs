//! The inertial model: the table's 19 bodies plus a payload rigidly fixed to the platform.

use crate::{Body, Matrix3, ModelError, Real, Vector3};
use shaketable_kinematics::{Actuator, CylinderBody, Table};

/// A payload bolted to the platform.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Payload {
    /// Mass, kg.
    pub mass: Real,
    /// Centre of mass, platform frame, relative to P, m.
    pub com: Vector3,
    /// Inertia about its own centre of mass, platform axes, kg·m².
    pub inertia: Matrix3,
}

impl Payload {
    /// No payload.
    pub const NONE: Self = Self {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// A point mass at `com` (platform frame, relative to P).
    pub fn point_mass(mass: Real, com: Vector3) -> Self {
        Self {
            mass,
            com,
            inertia: Matrix3::zeros(),
        }
    }

    /// A solid box of `mass` with edge lengths `size` along the platform axes, centred at `com`.
    pub fn solid_box(mass: Real, size: Vector3, com: Vector3) -> Self {
        let (x2, y2, z2) = (size.x * size.x, size.y * size.y, size.z * size.z);
        let k = mass / 12.0;
        Self {
            mass,
            com,
            inertia: Matrix3::from_diagonal(&Vector3::new(
                k * (y2 + z2),
                k * (x2 + z2),
                k * (x2 + y2),
            )),
        }
    }
}

impl Default for Payload {
    fn default() -> Self {
        Self::NONE
    }
}

/// The dynamic model of a table: its geometry and inertia, plus a payload. Every dynamics
/// computation is a method of this type; it is `Copy`, `Send` and `Sync`, and builds no
/// heap data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Dynamics {
    pub(crate) table: Table,
    pub(crate) payload: Payload,
    /// Platform + payload mass, kg.
    pub(crate) mass: Real,
    /// Platform + payload centre of mass, platform frame, relative to P.
    pub(crate) com: Vector3,
    /// Platform + payload inertia about their joint centre of mass, platform axes.
    pub(crate) inertia: Matrix3,
}

impl Dynamics {
    /// The model of `table` with no payload. Fails on bad inertial parameters or a bell
    /// crank whose cylinder is not in its crank's plane.
    pub fn new(table: &Table) -> Result<Self, ModelError> {
        Self::with_payload(table, Payload::NONE)
    }

    /// The model of `table` carrying `payload`.
    pub fn with_payload(table: &Table, payload: Payload) -> Result<Self, ModelError> {
        validate_table(table)?;
        let mut d = Self {
            table: *table,
            payload: Payload::NONE,
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        };
        d.set_payload(payload)?;
        Ok(d)
    }

    /// Replaces the payload.
    pub fn set_payload(&mut self, payload: Payload) -> Result<(), ModelError> {
        check_mass(Body::Platform, payload.mass)?;
        check_inertia(Body::Platform, &payload.inertia)?;
        if !payload.com.iter().all(|v| v.is_finite()) {
            return Err(ModelError::BadInertia {
                body: Body::Platform,
            });
        }
        let p = &self.table.platform;
        let mass = p.mass + payload.mass;
        let com = if mass > 0.0 {
            payload.com * (payload.mass / mass)
        } else {
            Vector3::zeros()
        };
        // Parallel-axis theorem: each part's inertia moved to the joint centre of mass.
        let shift = |m: Real, r: &Vector3| -> Matrix3 {
            (Matrix3::identity() * r.norm_squared() - r * r.transpose()) * m
        };
        let inertia = p.inertia
            + shift(p.mass, &(-com))
            + payload.inertia
            + shift(payload.mass, &(payload.com - com));
        self.payload = payload;
        self.mass = mass;
        self.com = com;
        self.inertia = inertia;
        Ok(())
    }

    /// The table.
    pub fn table(&self) -> &Table {
        &self.table
    }

    /// The payload.
    pub fn payload(&self) -> &Payload {
        &self.payload
    }

    /// Platform + payload mass, kg.
    pub fn moving_platform_mass(&self) -> Real {
        self.mass
    }

    /// Platform + payload centre of mass, platform frame, relative to P, m.
    pub fn moving_platform_com(&self) -> Vector3 {
        self.com
    }

    /// Platform + payload inertia about their centre of mass, platform axes, kg·m².
    pub fn moving_platform_inertia(&self) -> Matrix3 {
        self.inertia
    }

    /// Total mass of all 19 bodies and the payload, kg.
    pub fn total_mass(&self) -> Real {
        let t = &self.table;
        self.mass
            + t.straight
                .iter()
                .map(|l| l.barrel.mass + l.rod.mass)
                .sum::<Real>()
            + t.bell_crank
                .iter()
                .map(|l| l.crank.mass + l.rod.mass + l.barrel.mass + l.piston.mass)
                .sum::<Real>()
    }
}

/// The planarity tolerance of a bell crank's cylinder, m.
const PLANAR_TOLERANCE: Real = 1e-9;

fn validate_table(t: &Table) -> Result<(), ModelError> {
    check_mass(Body::Platform, t.platform.mass)?;
    check_inertia(Body::Platform, &t.platform.inertia)?;
    for (i, leg) in t.straight.iter().enumerate() {
        let b = Body::straight_barrel_index(i);
        check_cylinder(crate::BODIES[b], &leg.barrel)?;
        check_cylinder(crate::BODIES[b + 1], &leg.rod)?;
    }
    for (i, leg) in t.bell_crank.iter().enumerate() {
        let b = Body::crank_index(i);
        check_mass(crate::BODIES[b], leg.crank.mass)?;
        check_inertia(crate::BODIES[b], &leg.crank.inertia)?;
        check_cylinder(crate::BODIES[b + 1], &leg.rod)?;
        check_cylinder(crate::BODIES[b + 2], &leg.barrel)?;
        check_cylinder(crate::BODIES[b + 3], &leg.piston)?;
        let offset = (leg.cylinder_pin - leg.cylinder_base).dot(&leg.crank_axis);
        if offset.is_nan() || offset.abs() > PLANAR_TOLERANCE {
            return Err(ModelError::NonPlanarCylinder {
                actuator: Actuator::bell_crank(i),
                offset,
            });
        }
    }
    Ok(())
}

fn check_mass(body: Body, mass: Real) -> Result<(), ModelError> {
    if mass.is_finite() && mass >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::BadMass { body, mass })
    }
}

fn check_cylinder(body: Body, c: &CylinderBody) -> Result<(), ModelError> {
    check_mass(body, c.mass)?;
    let ok = [c.com, c.inertia_axial, c.inertia_transverse]
        .iter()
        .all(|v| v.is_finite())
        && c.inertia_axial >= 0.0
        && c.inertia_transverse >= 0.0
        // Triangle inequality of the principal moments (I_a ≤ 2 I_t).
        && c.inertia_axial <= 2.0 * c.inertia_transverse * (1.0 + 1e-12) + 1e-15;
    if ok {
        Ok(())
    } else {
        Err(ModelError::BadInertia { body })
    }
}

fn check_inertia(body: Body, m: &Matrix3) -> Result<(), ModelError> {
    let finite = m.iter().all(|v| v.is_finite());
    let scale = m.diagonal().abs().max().max(Real::MIN_POSITIVE);
    let symmetric = (m - m.transpose()).abs().max() <= 1e-12 * scale;
    if !(finite && symmetric) {
        return Err(ModelError::BadInertia { body });
    }
    // Positive semi-definite via the leading principal minors of a slightly shifted matrix.
    let s = m + Matrix3::identity() * (1e-12 * scale);
    let m1 = s[(0, 0)];
    let m2 = s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)];
    let m3 = s.determinant();
    if m1 >= 0.0 && m2 >= 0.0 && m3 >= 0.0 {
        Ok(())
    } else {
        Err(ModelError::BadInertia { body })
    }
}
