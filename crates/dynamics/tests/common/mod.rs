//! Shared test support: proptest strategies for states inside the reference table's
//! workspace, smooth 6-DOF trajectories, and models with or without leg inertia.
#![allow(dead_code)]

use proptest::prelude::*;
use shaketable_dynamics::kinematics::{Pose, PoseRates, Table, Vector3, Vector6};
use shaketable_dynamics::{Dynamics, Payload};

/// The reference table.
pub fn table() -> Table {
    Table::reference()
}

/// The rated payload of the reference table: 1 t, a 1.2 m × 1.2 m × 0.6 m block whose centre
/// of mass sits 0.3 m off-centre and 0.45 m above P.
pub fn rated_payload() -> Payload {
    Payload::solid_box(
        1000.0,
        Vector3::new(1.2, 1.2, 0.6),
        Vector3::new(0.3, 0.0, 0.45),
    )
}

/// The reference model with the rated payload.
pub fn loaded() -> Dynamics {
    Dynamics::with_payload(&table(), rated_payload()).unwrap()
}

/// The reference table with every leg body massless and inertia-free.
pub fn massless_legs() -> Table {
    let mut t = table();
    for l in &mut t.straight {
        for c in [&mut l.barrel, &mut l.rod] {
            c.mass = 0.0;
            c.inertia_axial = 0.0;
            c.inertia_transverse = 0.0;
        }
    }
    for l in &mut t.bell_crank {
        l.crank.mass = 0.0;
        l.crank.inertia = shaketable_dynamics::Matrix3::zeros();
        for c in [&mut l.rod, &mut l.barrel, &mut l.piston] {
            c.mass = 0.0;
            c.inertia_axial = 0.0;
            c.inertia_transverse = 0.0;
        }
    }
    t
}

/// The reference table with every axisymmetric body's axial inertia at its physical limit,
/// twice the transverse one.
pub fn spinning_legs() -> Table {
    let mut t = table();
    for l in &mut t.straight {
        for c in [&mut l.barrel, &mut l.rod] {
            c.inertia_axial = 2.0 * c.inertia_transverse;
        }
    }
    for l in &mut t.bell_crank {
        for c in [&mut l.rod, &mut l.barrel, &mut l.piston] {
            c.inertia_axial = 2.0 * c.inertia_transverse;
        }
    }
    t
}

/// Offsets from home well inside Table 1 on every axis at once.
pub fn offset() -> impl Strategy<Value = Vector6> {
    (
        -0.15..0.15f64,
        -0.15..0.15f64,
        -0.3..0.3f64,
        -0.05..0.05f64,
        -0.05..0.05f64,
        -0.1..0.1f64,
    )
        .prop_map(|(a, b, c, d, e, f)| Vector6::new(a, b, c, d, e, f))
}

/// A feasible pose of the reference table.
pub fn feasible_pose() -> impl Strategy<Value = Pose> {
    let t = table();
    offset()
        .prop_map(move |d| t.home().offset(&d))
        .prop_filter("pose inside the workspace", move |p| {
            t.check_pose(p).is_ok()
        })
}

/// Pose rates of a vibration test: up to 1 m/s and 1 rad/s.
pub fn rates() -> impl Strategy<Value = Vector6> {
    proptest::array::uniform6(-1.0..1.0f64).prop_map(Vector6::from)
}

/// Pose accelerations up to 2 g and 20 rad/s².
pub fn accelerations() -> impl Strategy<Value = Vector6> {
    (
        proptest::array::uniform3(-20.0..20.0f64),
        proptest::array::uniform3(-20.0..20.0f64),
    )
        .prop_map(|(a, b)| Vector6::new(a[0], a[1], a[2], b[0], b[1], b[2]))
}

/// A smooth 6-DOF trajectory: home + Σ over three harmonics per axis of aₖ sin(ωₖ t + φₖ).
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// Per axis: (amplitude, angular frequency, phase) × 3.
    pub terms: [[(f64, f64, f64); 3]; 6],
    pub home: Vector6,
}

impl Trajectory {
    /// Pose coordinates, rates and accelerations at time `t`.
    pub fn at(&self, t: f64) -> (Pose, PoseRates, PoseRates) {
        let mut x = self.home;
        let mut xd = Vector6::zeros();
        let mut xdd = Vector6::zeros();
        for (k, axis) in self.terms.iter().enumerate() {
            for &(a, w, p) in axis {
                let (s, c) = (w * t + p).sin_cos();
                x[k] += a * s;
                xd[k] += a * w * c;
                xdd[k] -= a * w * w * s;
            }
        }
        (Pose::from_vector(&x), xd, xdd)
    }
}

/// Random smooth trajectories whose amplitudes stay inside the workspace (per axis at most
/// the `offset()` box) with frequencies 0.3–3 Hz.
pub fn trajectory() -> impl Strategy<Value = Trajectory> {
    let limits = [0.05, 0.05, 0.1, 0.016, 0.016, 0.033];
    let axis = move |lim: f64| proptest::array::uniform3((-lim..lim, 2.0..20.0f64, 0.0..6.3f64));
    (
        axis(limits[0]),
        axis(limits[1]),
        axis(limits[2]),
        axis(limits[3]),
        axis(limits[4]),
        axis(limits[5]),
    )
        .prop_map(|(a, b, c, d, e, f)| Trajectory {
            terms: [a, b, c, d, e, f],
            home: table().home().to_vector(),
        })
}

/// Proptest case count: `PROPTEST_CASES` when set (CI runs more), else `default`.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
