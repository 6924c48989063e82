//! Shared by the kinematics tests; the pose, rate and acceleration strategies are
//! `shaketable_testkit::strategies`.
#![allow(dead_code)]

use shaketable_kinematics::{Pose, Table, Vector6};

/// Lengths at a pose (geometric solve), panicking in tests only.
pub fn lengths(table: &Table, x: &Vector6) -> Vector6 {
    table.leg_states(&Pose::from_vector(x)).unwrap().lengths()
}
