//! Shared proptest strategies: poses inside a table's workspace, pose rates and accelerations
//! of a vibration test, and the case count the property tests run.
// The crate allows `unsafe` for its allocator; nothing here needs it.
#![deny(unsafe_code)]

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

/// A feasible pose of `table`: home plus an [`offset`], rejecting the few combined offsets
/// outside the workspace (for the reference table).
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

/// Proptest case count: `PROPTEST_CASES` when set (CI runs more), else `default`.
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
