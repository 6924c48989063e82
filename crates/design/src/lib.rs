//! Parametric design studies of the bell-crank shaking table: the study file, candidate →
//! table, and the batch evaluation kernels behind `shaketable design`, `shaketable workspace
//! --study` and Python's `shaketable.Study`.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod eval;
pub mod family;
pub mod study;

pub use eval::{evaluate, evaluate_batch, evaluate_table, Evaluation};
pub use family::{Candidate, Knob, Reason, KNOBS};
pub use shaketable_kinematics::workspace::{Exec, AXES};
pub use study::{
    Constraint, Envelope, Op, Parameter, Required, Robustness, Search, Study, StudyError,
};

/// A result column a constraint or an objective names.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Column {
    /// `reach_<axis>_min`: the negative-side reach (m or rad, negative).
    ReachMin(usize),
    /// `reach_<axis>_max`.
    ReachMax(usize),
    /// `box_scale`.
    BoxScale,
    /// `box_feasible` (0 or 1).
    BoxFeasible,
    /// `worst_lambda`.
    WorstLambda,
    /// `peak_force`, N.
    PeakForce,
    /// `peak_flow`, m³/s.
    PeakFlow,
    /// `footprint`, m².
    Footprint,
    /// `height`, m.
    Height,
}

/// Every result column, in the order of the Python dict.
pub const COLUMNS: [Column; 19] = [
    Column::ReachMin(0),
    Column::ReachMax(0),
    Column::ReachMin(1),
    Column::ReachMax(1),
    Column::ReachMin(2),
    Column::ReachMax(2),
    Column::ReachMin(3),
    Column::ReachMax(3),
    Column::ReachMin(4),
    Column::ReachMax(4),
    Column::ReachMin(5),
    Column::ReachMax(5),
    Column::BoxScale,
    Column::BoxFeasible,
    Column::WorstLambda,
    Column::PeakForce,
    Column::PeakFlow,
    Column::Footprint,
    Column::Height,
];

const REACH_NAMES: [[&str; 2]; 6] = [
    ["reach_x_min", "reach_x_max"],
    ["reach_y_min", "reach_y_max"],
    ["reach_z_min", "reach_z_max"],
    ["reach_roll_min", "reach_roll_max"],
    ["reach_pitch_min", "reach_pitch_max"],
    ["reach_yaw_min", "reach_yaw_max"],
];

impl Column {
    /// The column's name.
    pub fn name(self) -> &'static str {
        match self {
            Column::ReachMin(a) => REACH_NAMES[a.min(5)][0],
            Column::ReachMax(a) => REACH_NAMES[a.min(5)][1],
            Column::BoxScale => "box_scale",
            Column::BoxFeasible => "box_feasible",
            Column::WorstLambda => "worst_lambda",
            Column::PeakForce => "peak_force",
            Column::PeakFlow => "peak_flow",
            Column::Footprint => "footprint",
            Column::Height => "height",
        }
    }

    /// The column of a name.
    pub fn parse(s: &str) -> Option<Column> {
        COLUMNS.iter().copied().find(|c| c.name() == s)
    }
}
