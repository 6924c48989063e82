//! Shared proptest strategies: poses inside the reference table's workspace.
#![allow(dead_code)]

use proptest::prelude::*;
use shaketable_kinematics::{Pose, Table, Vector6};

/// Offsets from home well inside Table 1 on every axis at once (combined motions).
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

/// A feasible pose of the reference table (rejects the few combined offsets outside).
pub fn feasible_pose(table: Table) -> impl Strategy<Value = Pose> {
    offset()
        .prop_map(move |d| table.home().offset(&d))
        .prop_filter("pose inside the workspace", move |p| {
            table.check_pose(p).is_ok()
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

/// Lengths at a pose (geometric solve), panicking in tests only.
pub fn lengths(table: &Table, x: &Vector6) -> Vector6 {
    table.leg_states(&Pose::from_vector(x)).unwrap().lengths()
}
