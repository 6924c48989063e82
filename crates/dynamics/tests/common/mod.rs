//! Shared test support: the reference table and payload, models with or without leg inertia,
//! and smooth 6-DOF trajectories (the pose, rate and acceleration strategies are
//! `shaketable_testkit::strategies`).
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
/// the `shaketable_testkit::strategies::offset()` box) with frequencies 0.3–3 Hz.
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
