//! Workspace (§2.5): per-axis extreme reach from home (Table 1) with the limit that ends each
//! side, and condition-number maps (Fig. 6), by discretised sweeps (rayon with `parallel`).

use crate::limits::Violation;
use crate::{Pose, Real, Table, Vector6};
use std::string::String;
use std::vec::Vec;

/// The six pose coordinates by name, in pose order.
pub const AXES: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// The paper's Table 1: [min, max] per axis, m and rad.
pub const PAPER_TABLE_1: [[Real; 2]; 6] = [
    [-0.250, 0.250],
    [-0.250, 0.250],
    [-0.500, 0.500],
    [
        -5.0 * core::f64::consts::PI / 180.0,
        5.0 * core::f64::consts::PI / 180.0,
    ],
    [
        -5.0 * core::f64::consts::PI / 180.0,
        5.0 * core::f64::consts::PI / 180.0,
    ],
    [
        -10.0 * core::f64::consts::PI / 180.0,
        10.0 * core::f64::consts::PI / 180.0,
    ],
];

/// Most grid points per side of a condition-number map (1001² ≈ 10⁶ poses).
pub const MAX_MAP_GRID: usize = 1001;
/// Most grid steps of one side of a reach sweep (extent / step).
pub const MAX_SWEEP_STEPS: usize = 1_000_000;
/// Most bisection halvings of a reach boundary (f64 runs out of digits long before).
const MAX_BISECTIONS: usize = 200;

/// A size or resolution argument outside its stated range, named as its caller names it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SizeError {
    /// The argument, e.g. `step_translation`, `grid`.
    pub field: &'static str,
    /// Its value.
    pub value: Real,
    /// Smallest allowed.
    pub min: Real,
    /// Largest allowed.
    pub max: Real,
}

impl core::fmt::Display for SizeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} = {}: must be in [{}, {}]",
            self.field, self.value, self.min, self.max
        )
    }
}

impl std::error::Error for SizeError {}

/// Checks a map's points per side against [`MAX_MAP_GRID`] (`field` names the argument).
pub fn check_map_grid(field: &'static str, n: usize) -> Result<(), SizeError> {
    if (2..=MAX_MAP_GRID).contains(&n) {
        Ok(())
    } else {
        Err(SizeError {
            field,
            value: n as Real,
            min: 2.0,
            max: MAX_MAP_GRID as Real,
        })
    }
}

/// Sweep resolution and search extent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SweepOptions {
    /// Grid step along translations, m.
    pub step_translation: Real,
    /// Grid step along rotations, rad.
    pub step_rotation: Real,
    /// Largest offset searched along translations, m.
    pub extent_translation: Real,
    /// Largest offset searched along rotations, rad.
    pub extent_rotation: Real,
    /// Bisection tolerance of the boundary, in the axis unit.
    pub tolerance: Real,
}

impl SweepOptions {
    /// Checks the steps (at most [`MAX_SWEEP_STEPS`] per side), the extents and the
    /// tolerance: finite and positive, each named as the field it is.
    pub fn check(&self) -> Result<(), SizeError> {
        for (field, v, max) in [
            ("extent_translation", self.extent_translation, 10.0),
            (
                "extent_rotation",
                self.extent_rotation,
                core::f64::consts::PI,
            ),
            ("tolerance", self.tolerance, 1e-2),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= max) {
                return Err(SizeError {
                    field,
                    value: v,
                    min: 0.0,
                    max,
                });
            }
        }
        for (field, step, extent) in [
            (
                "step_translation",
                self.step_translation,
                self.extent_translation,
            ),
            ("step_rotation", self.step_rotation, self.extent_rotation),
        ] {
            let min = extent / MAX_SWEEP_STEPS as Real;
            if !(step.is_finite() && step >= min && step <= extent) {
                return Err(SizeError {
                    field,
                    value: step,
                    min,
                    max: extent,
                });
            }
        }
        Ok(())
    }
}

impl Default for SweepOptions {
    fn default() -> Self {
        Self {
            step_translation: 0.002,
            step_rotation: 0.0005,
            extent_translation: 1.0,
            extent_rotation: 0.6,
            tolerance: 1e-7,
        }
    }
}

/// One side of one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct Reach {
    /// Offset from home at the boundary, m or rad (the last feasible point).
    pub value: Real,
    /// The limit just beyond it (`stroke:S2`, …), or `none` when the search extent ended
    /// the sweep.
    pub limited_by: String,
}

/// Extreme reach of one axis.
#[derive(Clone, Debug, PartialEq)]
pub struct AxisReach {
    /// Axis name.
    pub axis: &'static str,
    /// Negative side.
    pub min: Reach,
    /// Positive side.
    pub max: Reach,
}

fn offset_pose(table: &Table, axis: usize, value: Real) -> Pose {
    let mut d = Vector6::zeros();
    d[axis] = value;
    table.home().offset(&d)
}

/// How a sweep runs its independent points.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exec {
    /// One thread.
    Serial,
    /// Rayon's pool (serial when the `parallel` feature is off).
    Parallel,
}

impl Exec {
    /// Parallel when the crate was built with `parallel`, else serial.
    pub const fn default_for_build() -> Self {
        if cfg!(feature = "parallel") {
            Self::Parallel
        } else {
            Self::Serial
        }
    }
}

/// Maps `f` over `items`, in parallel when asked and available; order is kept, so results do
/// not depend on the execution.
fn map_points<T: Sync, R: Send>(
    exec: Exec,
    items: &[T],
    f: impl Fn(&T) -> R + Sync + Send,
) -> Vec<R> {
    match exec {
        #[cfg(feature = "parallel")]
        Exec::Parallel => {
            use rayon::prelude::*;
            items.par_iter().map(f).collect()
        }
        _ => items.iter().map(f).collect(),
    }
}

/// Feasibility along one axis at a set of offsets.
pub fn feasibility_along(
    table: &Table,
    axis: usize,
    offsets: &[Real],
    exec: Exec,
) -> Vec<Result<(), Violation>> {
    map_points(exec, offsets, |v: &Real| {
        table.check_pose(&offset_pose(table, axis, *v)).map(|_| ())
    })
}

/// Reach of one side: march a grid outward from home, then bisect the last step. Options
/// that fail [`SweepOptions::check`] are held to its bounds (at most [`MAX_SWEEP_STEPS`]
/// steps, at most 200 halvings), so nothing grows without bound; check them first for an
/// error instead.
pub fn reach_side(table: &Table, axis: usize, sign: Real, opts: &SweepOptions) -> Reach {
    reach_side_with(table, axis, sign, opts, Exec::default_for_build())
}

/// [`reach_side`] with an explicit execution.
pub fn reach_side_with(
    table: &Table,
    axis: usize,
    sign: Real,
    opts: &SweepOptions,
    exec: Exec,
) -> Reach {
    let (step, extent) = if axis < 3 {
        (opts.step_translation, opts.extent_translation)
    } else {
        (opts.step_rotation, opts.extent_rotation)
    };
    let steps = (extent / step).ceil();
    let n = if steps.is_finite() && steps >= 1.0 {
        (steps as usize).min(MAX_SWEEP_STEPS)
    } else {
        1
    };
    let offset = |k: usize| sign * step * (k + 1) as Real;
    // The first infeasible grid point: a serial march stops there (the design search calls
    // this once per candidate and side); the parallel one checks every point. Both find the
    // same index, so the reach is the same.
    let first_bad = match exec {
        Exec::Serial => (0..n).find_map(|k| {
            table
                .check_pose(&offset_pose(table, axis, offset(k)))
                .err()
                .map(|v| (k, v))
        }),
        Exec::Parallel => {
            let offsets: Vec<Real> = (0..n).map(offset).collect();
            let feas = feasibility_along(table, axis, &offsets, exec);
            feas.iter()
                .position(Result::is_err)
                .and_then(|k| feas[k].err().map(|v| (k, v)))
        }
    };
    let Some((k, first)) = first_bad else {
        return Reach {
            value: sign * step * n as Real,
            limited_by: String::from("none"),
        };
    };
    let (mut good, mut bad) = (if k == 0 { 0.0 } else { offset(k - 1) }, offset(k));
    let mut violation = Some(first);
    for _ in 0..MAX_BISECTIONS {
        let mid = 0.5 * (good + bad);
        if (bad - good).abs() <= opts.tolerance || mid == good || mid == bad {
            break;
        }
        match table.check_pose(&offset_pose(table, axis, mid)) {
            Ok(_) => good = mid,
            Err(v) => {
                bad = mid;
                violation = Some(v);
            }
        }
    }
    Reach {
        value: good,
        limited_by: violation
            .map_or_else(|| String::from("none"), |v| std::format!("{}", v.label())),
    }
}

/// Table 1: the twelve reaches.
pub fn table1(table: &Table, opts: &SweepOptions) -> [AxisReach; 6] {
    table1_with(table, opts, Exec::default_for_build())
}

/// [`table1`] with an explicit execution.
pub fn table1_with(table: &Table, opts: &SweepOptions, exec: Exec) -> [AxisReach; 6] {
    core::array::from_fn(|axis| AxisReach {
        axis: AXES[axis],
        min: reach_side_with(table, axis, -1.0, opts, exec),
        max: reach_side_with(table, axis, 1.0, opts, exec),
    })
}

/// A λ map over two pose coordinates with the others fixed.
#[derive(Clone, Debug, PartialEq)]
pub struct ConditionMap {
    /// Names of the swept coordinates.
    pub axes: [&'static str; 2],
    /// Grid values of the first coordinate (offsets from home).
    pub u: Vec<Real>,
    /// Grid values of the second coordinate.
    pub v: Vec<Real>,
    /// λ at (u[i], v[j]) stored row-major [j][i]... as `values[j * u.len() + i]`; NaN where
    /// the pose is infeasible.
    pub values: Vec<Real>,
    /// The fixed offsets of the other coordinates.
    pub fixed: Vector6,
}

impl ConditionMap {
    /// Largest λ over the feasible points.
    pub fn max_feasible(&self) -> Real {
        self.values
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(Real::NAN, Real::max)
    }

    /// Number of feasible points.
    pub fn feasible_count(&self) -> usize {
        self.values.iter().filter(|v| v.is_finite()).count()
    }

    /// CSV with header `<u>,<v>,lambda` (units m or rad), one row per grid point.
    pub fn to_csv(&self) -> String {
        use std::fmt::Write;
        let mut s = std::format!("{},{},lambda\n", self.axes[0], self.axes[1]);
        for (j, v) in self.v.iter().enumerate() {
            for (i, u) in self.u.iter().enumerate() {
                let l = self.values[j * self.u.len() + i];
                let _ = writeln!(s, "{u},{v},{l}");
            }
        }
        s
    }
}

/// λ of the paper's J over a grid of (axis_u, axis_v) offsets, other coordinates at `fixed`;
/// `n` points per side, held to 2…[`MAX_MAP_GRID`] ([`check_map_grid`] gives the error).
pub fn condition_map(
    table: &Table,
    axes: [usize; 2],
    range_u: [Real; 2],
    range_v: [Real; 2],
    n: usize,
    fixed: Vector6,
    exec: Exec,
) -> ConditionMap {
    let n = n.clamp(2, MAX_MAP_GRID);
    let grid = |r: [Real; 2]| -> Vec<Real> {
        (0..n)
            .map(|k| r[0] + (r[1] - r[0]) * k as Real / (n - 1) as Real)
            .collect()
    };
    let u = grid(range_u);
    let v = grid(range_v);
    let points: Vec<(Real, Real)> = v
        .iter()
        .flat_map(|vv| u.iter().map(move |uu| (*uu, *vv)))
        .collect();
    let f = |&(a, b): &(Real, Real)| {
        let mut d = fixed;
        d[axes[0]] = a;
        d[axes[1]] = b;
        match table.check_pose(&table.home().offset(&d)) {
            Ok(legs) => table.condition_number(&legs),
            Err(_) => Real::NAN,
        }
    };
    let values = map_points(exec, &points, f);
    ConditionMap {
        axes: [AXES[axes[0]], AXES[axes[1]]],
        u,
        v,
        values,
        fixed,
    }
}

/// Fig. 6 (left): λ over x, y at heave z = +200 mm from home, ±`half` m.
pub fn position_map(table: &Table, half: Real, n: usize) -> ConditionMap {
    let mut fixed = Vector6::zeros();
    fixed[2] = 0.2;
    condition_map(
        table,
        [0, 1],
        [-half, half],
        [-half, half],
        n,
        fixed,
        Exec::default_for_build(),
    )
}

/// Fig. 6 (right): λ over roll, pitch at yaw γ = 3°, ±`half` rad.
pub fn orientation_map(table: &Table, half: Real, n: usize) -> ConditionMap {
    let mut fixed = Vector6::zeros();
    fixed[5] = 3.0_f64.to_radians();
    condition_map(
        table,
        [3, 4],
        [-half, half],
        [-half, half],
        n,
        fixed,
        Exec::default_for_build(),
    )
}

/// Checks every pose of a grid and counts the feasible ones: the per-pose cost of the sweep
/// (benchmarked) and the discretised workspace volume of §2.5.
pub fn sweep_box(
    table: &Table,
    lo: &Vector6,
    hi: &Vector6,
    n: usize,
    exec: Exec,
) -> (usize, usize) {
    let n = n.max(2);
    let total = n.pow(6);
    let point = |idx: usize| -> bool {
        let mut d = Vector6::zeros();
        let mut k = idx;
        for a in 0..6 {
            let i = k % n;
            k /= n;
            d[a] = lo[a] + (hi[a] - lo[a]) * i as Real / (n - 1) as Real;
        }
        table.check_pose(&table.home().offset(&d)).is_ok()
    };
    let feasible = match exec {
        #[cfg(feature = "parallel")]
        Exec::Parallel => {
            use rayon::prelude::*;
            (0..total)
                .into_par_iter()
                .with_min_len(512)
                .filter(|i| point(*i))
                .count()
        }
        _ => (0..total).filter(|i| point(*i)).count(),
    };
    (feasible, total)
}
