//! Candidate evaluation: reach per axis (Table 1, the sweep `shaketable workspace` runs),
//! the largest feasible scale of the required box, worst λ, peak actuator force and valve
//! flow over the envelope, footprint and height; batched over candidates with rayon.
//!
//! Rules, stated once:
//! - **Required box samples**: the 64 corners, the 12 face centres and `interior` Halton
//!   points (bases 2, 3, 5, 7, 11, 13) of [-1, 1]⁶; pose = home offset by
//!   `offsets + s · half_widths ∘ u`.
//! - **box_scale**: the largest s in [0, `max_scale`] at which every sample passes
//!   `Table::check_pose` (strokes, crank angles, joint limits, collisions), by bisection to
//!   `scale_tolerance` (first s = 1, which is `box_feasible`; then up or down from it).
//!   The bisection assumes feasibility is monotone in s; it is not proven, the samples at
//!   the reported scale all pass.
//! - **worst_lambda, peak_force, peak_flow** are taken over the samples at s* = min(1,
//!   box_scale): the required box when it is feasible, else the largest feasible part of it
//!   (NaN when box_scale = 0 and the centre fails).
//! - **worst_lambda**: the largest λ of the paper's J (SI units, Fig. 6's λ,
//!   `Table::condition_number`).
//! - **peak_force**: every axis may be at its peak acceleration at once, with any signs,
//!   and velocity is zero at peak acceleration (sinusoidal motion per axis): with
//!   F(ẍ) = M(q)·ẍ + g(q) (inverse dynamics with the envelope's payload, ẋ = 0), the
//!   largest |Fᵢ| over the 64 sign patterns is |gᵢ| + Σₖ |F(aₖeₖ)ᵢ − gᵢ| exactly; the
//!   figure is the largest over actuators and samples, N.
//! - **peak_flow**: every axis at its peak velocity at once, any signs: l̇ = J·ẋ gives
//!   max |l̇ᵢ| = Σₖ |Jᵢₖ|·vₖ; flow = l̇ × the larger piston area of the cylinder
//!   (hydraulics section); the largest over actuators and samples, m³/s.
//! - **footprint**: the area of the axis-aligned xy bounding rectangle of the S1–S3 base
//!   joints, the T1–T3 crank pivots, cylinder pins, rod pins (at θ = 0) and cylinder bases,
//!   and the 8 corners of the platform box at home (link radii not included), m².
//! - **height**: the largest z of the same points, m above the pit floor.
//!
//! Not on kinematics' SoA batch (`ik_jacobian_batch_simd`): nearly every pose of an
//! evaluation goes through `check_pose` (joint limits and the 25-capsule collision test
//! after IK), which has no SIMD path, and the last pass needs the leg states the inverse
//! dynamics takes, which the SoA rows do not carry; the parallelism is across candidates
//! (`benches/benches/design.rs` gives the split of a candidate's time).

use crate::family::Reason;
use crate::Study;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::motion::PlatformMotion;
use shaketable_dynamics::{Dynamics, Vector3, Vector6};
use shaketable_kinematics::config::TableConfig;
use shaketable_kinematics::ik::LegStates;
use shaketable_kinematics::workspace::{self, Exec, SweepOptions};
use shaketable_kinematics::{Pose, PoseRates, Table};

/// Bisection halvings of the box scale at most.
const MAX_HALVINGS: usize = 64;

/// What one candidate scored. NaN (and `false`) everywhere when it is not a valid table.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluation {
    /// A valid table.
    pub valid: bool,
    /// `code: message` when not valid, else empty.
    pub reason: String,
    /// Reach [min, max] per axis from home (Table 1), m and rad.
    pub reach: [[f64; 2]; 6],
    /// Largest feasible scale of the required box.
    pub box_scale: f64,
    /// The required box (s = 1) is feasible.
    pub box_feasible: bool,
    /// Worst λ over the box samples at min(1, box_scale).
    pub worst_lambda: f64,
    /// Peak actuator force over the envelope, N.
    pub peak_force: f64,
    /// Peak valve flow over the envelope, m³/s.
    pub peak_flow: f64,
    /// Base bounding area, m².
    pub footprint: f64,
    /// Height above the pit floor, m.
    pub height: f64,
}

impl Evaluation {
    /// The record of an invalid candidate.
    pub fn invalid(r: &Reason) -> Self {
        Self {
            valid: false,
            reason: r.to_string(),
            reach: [[f64::NAN; 2]; 6],
            box_scale: f64::NAN,
            box_feasible: false,
            worst_lambda: f64::NAN,
            peak_force: f64::NAN,
            peak_flow: f64::NAN,
            footprint: f64::NAN,
            height: f64::NAN,
        }
    }

    /// A column's value (booleans as 0/1).
    pub fn column(&self, c: crate::Column) -> f64 {
        use crate::Column as C;
        match c {
            C::ReachMin(a) => self.reach[a][0],
            C::ReachMax(a) => self.reach[a][1],
            C::BoxScale => self.box_scale,
            C::BoxFeasible => f64::from(u8::from(self.box_feasible)),
            C::WorstLambda => self.worst_lambda,
            C::PeakForce => self.peak_force,
            C::PeakFlow => self.peak_flow,
            C::Footprint => self.footprint,
            C::Height => self.height,
        }
    }
}

fn sample_pose(table: &Table, study: &Study, u: &Vector6, s: f64) -> Pose {
    let r = &study.required;
    let d = r.offsets + (r.half_widths * s).component_mul(u);
    table.home().offset(&d)
}

fn box_feasible_at(table: &Table, study: &Study, s: f64) -> bool {
    study
        .samples
        .iter()
        .all(|u| table.check_pose(&sample_pose(table, study, u, s)).is_ok())
}

/// Largest feasible scale of the required box and whether s = 1 is feasible.
pub fn box_scale(table: &Table, study: &Study) -> (f64, bool) {
    let r = &study.required;
    let at_one = box_feasible_at(table, study, 1.0);
    let (mut lo, mut hi) = if at_one {
        if box_feasible_at(table, study, r.max_scale) {
            return (r.max_scale, true);
        }
        (1.0, r.max_scale)
    } else {
        if !box_feasible_at(table, study, 0.0) {
            return (0.0, false);
        }
        (0.0, 1.0)
    };
    for _ in 0..MAX_HALVINGS {
        if hi - lo <= r.scale_tolerance {
            break;
        }
        let mid = 0.5 * (lo + hi);
        if box_feasible_at(table, study, mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, at_one)
}

/// Largest piston area of each cylinder S1–T3, m².
fn areas(h: &Hydraulics) -> [f64; 6] {
    core::array::from_fn(|i| h.cylinders[i].area_a.max(h.cylinders[i].area_b))
}

/// The force rule at one feasible sample (see the module doc): largest |Fᵢ| over the sign
/// patterns of the peak accelerations, N; `None` when the inverse dynamics fails.
pub fn peak_force_at(
    dynamics: &Dynamics,
    pose: &Pose,
    legs: &LegStates,
    acc: &Vector6,
) -> Option<f64> {
    let zero = PoseRates::zeros();
    let at = |a: &PoseRates| {
        let pm = PlatformMotion::from_pose_rates(pose, &zero, a);
        dynamics
            .inverse_dynamics_at(legs, &pm)
            .ok()
            .map(|r| r.forces)
    };
    let g = at(&zero)?;
    let mut peak = g.abs();
    for k in 0..6 {
        if acc[k] == 0.0 {
            continue;
        }
        let mut a = PoseRates::zeros();
        a[k] = acc[k];
        let f = at(&a)?;
        peak += (f - g).abs();
    }
    Some(peak.max())
}

/// The flow rule at one feasible sample: largest Σₖ |Jᵢₖ|·vₖ × areaᵢ, m³/s.
pub fn peak_flow_at(table: &Table, legs: &LegStates, vel: &Vector6, area: &[f64; 6]) -> f64 {
    let j = table.jacobian(legs);
    let speed = j.abs() * vel;
    (0..6).map(|i| speed[i] * area[i]).fold(0.0, f64::max)
}

/// Footprint (m²) and height (m) of a table (see the module doc for the points).
pub fn footprint_height(table: &Table) -> (f64, f64) {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    let mut add = |p: &Vector3| {
        lo = lo.inf(p);
        hi = hi.sup(p);
    };
    for s in &table.straight {
        add(&s.base_joint);
    }
    for t in &table.bell_crank {
        add(&t.crank_pivot);
        add(&t.cylinder_pin);
        add(&t.rod_pin);
        add(&t.cylinder_base);
    }
    let home = table.home();
    let r = home.rotation();
    let p = home.position;
    let [sx, sy] = table.platform.size;
    let tz = table.platform.thickness;
    for c in 0..8u32 {
        let sg = |b: u32| if c & (1 << b) != 0 { 0.5 } else { -0.5 };
        add(&(p + r * Vector3::new(sg(0) * sx, sg(1) * sy, sg(2) * tz)));
    }
    ((hi.x - lo.x) * (hi.y - lo.y), hi.z)
}

/// Every figure of a valid table under `study`'s required box and envelope: the function
/// behind `Study.evaluate`, `Study.evaluate_reference` and `shaketable workspace --study`.
pub fn evaluate_table(study: &Study, cfg: &TableConfig) -> Evaluation {
    let table = &cfg.table;
    let (dynamics, hydraulics) = match (
        Dynamics::with_payload(table, study.envelope.payload),
        Hydraulics::from_config(cfg),
    ) {
        (Ok(d), Ok(h)) => (d, h),
        (Err(e), _) => {
            return Evaluation::invalid(&Reason {
                code: "inertia",
                message: e.to_string(),
            })
        }
        (_, Err(e)) => {
            return Evaluation::invalid(&Reason {
                code: "hydraulics",
                message: e.to_string(),
            })
        }
    };
    let opts = SweepOptions::default();
    let reach: [[f64; 2]; 6] = core::array::from_fn(|axis| {
        [-1.0, 1.0]
            .map(|sign| workspace::reach_side_with(table, axis, sign, &opts, Exec::Serial).value)
    });
    let (scale, feasible) = box_scale(table, study);
    let s = scale.min(1.0);
    let area = areas(&hydraulics);
    let env = &study.envelope;
    let mut worst_lambda = f64::NAN;
    let mut peak_force = f64::NAN;
    let mut peak_flow = f64::NAN;
    let mut any = false;
    for u in &study.samples {
        let pose = sample_pose(table, study, u, s);
        let Ok(legs) = table.check_pose(&pose) else {
            continue;
        };
        if !any {
            (worst_lambda, peak_force, peak_flow) = (0.0, 0.0, 0.0);
            any = true;
        }
        worst_lambda = worst_lambda.max(table.condition_number(&legs));
        peak_force = match peak_force_at(&dynamics, &pose, &legs, &env.peak_acceleration) {
            Some(f) => peak_force.max(f),
            None => f64::INFINITY,
        };
        peak_flow = peak_flow.max(peak_flow_at(table, &legs, &env.peak_velocity, &area));
    }
    let (footprint, height) = footprint_height(table);
    Evaluation {
        valid: true,
        reason: String::new(),
        reach,
        box_scale: scale,
        box_feasible: feasible,
        worst_lambda,
        peak_force,
        peak_flow,
        footprint,
        height,
    }
}

/// One candidate: its table, then [`evaluate_table`]; or its reason.
pub fn evaluate(study: &Study, x: &[f64]) -> Evaluation {
    match study.candidate(x) {
        Ok(c) => evaluate_table(study, &c.config),
        Err(r) => Evaluation::invalid(&r),
    }
}

/// Candidates as rows of `xs` (row-major, `k` = number of parameters per row), one task
/// per candidate on rayon's current pool (`Exec::Parallel`) or in order on the caller's
/// thread. Results are in row order and do not depend on the execution.
pub fn evaluate_batch(study: &Study, xs: &[f64], exec: Exec) -> Vec<Evaluation> {
    let k = study.parameters.len().max(1);
    let rows: Vec<&[f64]> = xs.chunks(k).collect();
    match exec {
        Exec::Parallel => {
            use rayon::prelude::*;
            rows.par_iter()
                .with_max_len(1)
                .map(|x| evaluate(study, x))
                .collect()
        }
        Exec::Serial => rows.iter().map(|x| evaluate(study, x)).collect(),
    }
}
