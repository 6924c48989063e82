//! The parametric table family: the knobs a designer varies, their physical ranges, their
//! values in a base table, and candidate → table file (validated by the project's own table,
//! hydraulics, flexible-mode and inertia rules) or a named reason.
//!
//! The family's rule keeps the reference layout's symmetry:
//! - the straight actuators S1–S3 keep the 120° symmetry: base and platform joints on
//!   circles at 90°, 210°, 330° (one radius and one height each for base and platform);
//! - the bell cranks T1–T3 share one crank geometry, written in each crank's own frame
//!   (`out`: the horizontal direction from the table centre to the crank, `axis`: the crank
//!   axis, z up): T1 and T2 point out along −x at ±`crank.lateral` along y, T3 out along −y
//!   on the centreline (the reference's arrangement);
//! - the crank rods are horizontal and the crank at θ = 0 at home, so the platform joint
//!   of each crank rod lies `crank.rod_length` inward of the rod pin;
//! - the pit floor is z = 0; `pit_depth` is P's home height above it: the straights' base
//!   joints stay on the pit floor, everything else (platform, cranks on their pedestals)
//!   moves with it; crank heights are written relative to P at home.
//!
//! Masses, inertias, link radii, joint limits, actuator ratings and the hydraulics come
//! from the base table; each crank's centre of mass keeps its place relative to the two
//! crank arms (the same combination of the arm vectors as in the base table).

use shaketable_dynamics::Dynamics;
use shaketable_kinematics::config::{TableConfig, TableFile};
use shaketable_kinematics::{nalgebra, Vector3};

/// One knob of the family: a quantity of the table a parameter sets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Knob {
    /// Radius of the straights' base-joint circle, m.
    StraightBaseRadius,
    /// Height of the straights' base joints above the pit floor, m.
    StraightBaseHeight,
    /// Radius of the straights' platform-joint circle, m.
    StraightPlatformRadius,
    /// Height of the straights' platform joints in the platform frame (from P), m.
    StraightPlatformHeight,
    /// Shortest straight-actuator length between joint centres, m.
    StraightLengthMin,
    /// Longest straight-actuator length, m.
    StraightLengthMax,
    /// Distance of the crank pivots from the table centre along `out`, m.
    CrankPivotOut,
    /// Crank pivot height relative to P at home, m.
    CrankPivotHeight,
    /// T1/T2 offset along the crank axis (±), m.
    CrankLateral,
    /// Length of the crank arm pivot → cylinder pin c₁, m.
    CrankCylinderArm,
    /// Angle of that arm from the inward horizontal, up positive, rad.
    CrankCylinderArmAngle,
    /// Length of the crank arm pivot → rod pin c₂, m.
    CrankRodArm,
    /// Angle of that arm from the vertical, inward positive, rad.
    CrankRodArmAngle,
    /// Crank rod length, m.
    CrankRodLength,
    /// Cylinder base pivot c₀ height relative to P at home, m.
    CrankCylinderBaseHeight,
    /// Cylinder base pivot offset inward from below c₁, m.
    CrankCylinderBaseOffset,
    /// Shortest bell-crank cylinder length, m.
    CrankLengthMin,
    /// Longest bell-crank cylinder length, m.
    CrankLengthMax,
    /// Crank angle range ±, rad.
    CrankThetaRange,
    /// P's home height above the pit floor, m.
    PitDepth,
}

/// Every knob, in the order of [`crate::study::Study::defaults`].
pub const KNOBS: [Knob; 20] = [
    Knob::StraightBaseRadius,
    Knob::StraightBaseHeight,
    Knob::StraightPlatformRadius,
    Knob::StraightPlatformHeight,
    Knob::StraightLengthMin,
    Knob::StraightLengthMax,
    Knob::CrankPivotOut,
    Knob::CrankPivotHeight,
    Knob::CrankLateral,
    Knob::CrankCylinderArm,
    Knob::CrankCylinderArmAngle,
    Knob::CrankRodArm,
    Knob::CrankRodArmAngle,
    Knob::CrankRodLength,
    Knob::CrankCylinderBaseHeight,
    Knob::CrankCylinderBaseOffset,
    Knob::CrankLengthMin,
    Knob::CrankLengthMax,
    Knob::CrankThetaRange,
    Knob::PitDepth,
];

const HALF_PI: f64 = core::f64::consts::FRAC_PI_2;

impl Knob {
    /// The name a study's `sets` uses.
    pub fn name(self) -> &'static str {
        match self {
            Knob::StraightBaseRadius => "straight.base_radius",
            Knob::StraightBaseHeight => "straight.base_height",
            Knob::StraightPlatformRadius => "straight.platform_radius",
            Knob::StraightPlatformHeight => "straight.platform_height",
            Knob::StraightLengthMin => "straight.length_min",
            Knob::StraightLengthMax => "straight.length_max",
            Knob::CrankPivotOut => "crank.pivot_out",
            Knob::CrankPivotHeight => "crank.pivot_height",
            Knob::CrankLateral => "crank.lateral",
            Knob::CrankCylinderArm => "crank.cylinder_arm",
            Knob::CrankCylinderArmAngle => "crank.cylinder_arm_angle",
            Knob::CrankRodArm => "crank.rod_arm",
            Knob::CrankRodArmAngle => "crank.rod_arm_angle",
            Knob::CrankRodLength => "crank.rod_length",
            Knob::CrankCylinderBaseHeight => "crank.cylinder_base_height",
            Knob::CrankCylinderBaseOffset => "crank.cylinder_base_offset",
            Knob::CrankLengthMin => "crank.length_min",
            Knob::CrankLengthMax => "crank.length_max",
            Knob::CrankThetaRange => "crank.theta_range",
            Knob::PitDepth => "pit_depth",
        }
    }

    /// The knob a name sets.
    pub fn parse(s: &str) -> Option<Knob> {
        KNOBS.iter().copied().find(|k| k.name() == s)
    }

    /// Physical range a parameter's bounds must lie within, and its unit.
    pub fn range(self) -> (f64, f64, &'static str) {
        match self {
            Knob::StraightBaseRadius | Knob::StraightPlatformRadius => (0.1, 3.0, "m"),
            Knob::StraightBaseHeight => (0.0, 3.0, "m"),
            Knob::StraightPlatformHeight => (-1.5, 0.5, "m"),
            Knob::StraightLengthMin | Knob::StraightLengthMax => (0.2, 6.0, "m"),
            Knob::CrankPivotOut => (0.5, 5.0, "m"),
            Knob::CrankPivotHeight => (-3.0, 1.5, "m"),
            Knob::CrankLateral => (0.0, 2.0, "m"),
            Knob::CrankCylinderArm | Knob::CrankRodArm => (0.05, 2.0, "m"),
            Knob::CrankCylinderArmAngle | Knob::CrankRodArmAngle => (-HALF_PI, HALF_PI, "rad"),
            Knob::CrankRodLength => (0.1, 5.0, "m"),
            Knob::CrankCylinderBaseHeight => (-6.0, 1.5, "m"),
            Knob::CrankCylinderBaseOffset => (-2.0, 2.0, "m"),
            Knob::CrankLengthMin | Knob::CrankLengthMax => (0.1, 5.0, "m"),
            Knob::CrankThetaRange => (0.01, HALF_PI, "rad"),
            Knob::PitDepth => (0.5, 8.0, "m"),
        }
    }

    pub(crate) fn index(self) -> usize {
        KNOBS.iter().position(|k| *k == self).unwrap_or(0)
    }
}

/// Why a parameter vector is not a valid table: a short stable code and a message.
#[derive(Clone, Debug, PartialEq)]
pub struct Reason {
    /// `non_finite`, `out_of_bounds`, `invalid_table`, `home_unreachable`,
    /// `home_infeasible`, `hydraulics`, `inertia`, `dimension`.
    pub code: &'static str,
    /// What, with the field and value.
    pub message: String,
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}: {}", self.code, self.message)
    }
}

pub(crate) fn reason(code: &'static str, message: impl Into<String>) -> Reason {
    Reason {
        code,
        message: message.into(),
    }
}

/// The crank frames of T1–T3: (out, axis, lateral sign).
fn crank_frames() -> [(Vector3, Vector3, f64); 3] {
    [
        (
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            1.0,
        ),
        (
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            -1.0,
        ),
        (
            Vector3::new(0.0, -1.0, 0.0),
            Vector3::new(-1.0, 0.0, 0.0),
            0.0,
        ),
    ]
}

/// Straight-leg angles about z: 90°, 210°, 330°.
fn straight_angles() -> [f64; 3] {
    [90.0f64, 210.0, 330.0].map(f64::to_radians)
}

fn v3(a: &[f64; 3]) -> Vector3 {
    Vector3::new(a[0], a[1], a[2])
}

fn arr(v: &Vector3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Every knob's value in a table file: the straights' from S1, the cranks' from T1 (with
/// T1's frame), the pit depth from home.
pub fn defaults(f: &TableFile) -> [f64; KNOBS.len()] {
    let mut d = [0.0; KNOBS.len()];
    let home_z = f.platform.home[2];
    let s = &f.straight[0];
    let set = |d: &mut [f64; KNOBS.len()], k: Knob, v: f64| d[k.index()] = v;
    set(
        &mut d,
        Knob::StraightBaseRadius,
        s.base_joint[0].hypot(s.base_joint[1]),
    );
    set(&mut d, Knob::StraightBaseHeight, s.base_joint[2]);
    set(
        &mut d,
        Knob::StraightPlatformRadius,
        s.platform_joint[0].hypot(s.platform_joint[1]),
    );
    set(&mut d, Knob::StraightPlatformHeight, s.platform_joint[2]);
    set(&mut d, Knob::StraightLengthMin, s.length_min);
    set(&mut d, Knob::StraightLengthMax, s.length_max);
    let t = &f.bell_crank[0];
    let (out, axis, _) = crank_frames()[0];
    let inward = -out;
    let p = v3(&t.crank_pivot);
    let c1 = v3(&t.cylinder_pin) - p;
    let c2 = v3(&t.rod_pin) - p;
    set(&mut d, Knob::CrankPivotOut, p.dot(&out));
    set(&mut d, Knob::CrankPivotHeight, p.z - home_z);
    set(&mut d, Knob::CrankLateral, p.dot(&axis));
    set(&mut d, Knob::CrankCylinderArm, c1.dot(&inward).hypot(c1.z));
    set(
        &mut d,
        Knob::CrankCylinderArmAngle,
        c1.z.atan2(c1.dot(&inward)),
    );
    set(&mut d, Knob::CrankRodArm, c2.dot(&inward).hypot(c2.z));
    set(&mut d, Knob::CrankRodArmAngle, c2.dot(&inward).atan2(c2.z));
    set(&mut d, Knob::CrankRodLength, t.rod_length);
    set(
        &mut d,
        Knob::CrankCylinderBaseHeight,
        t.cylinder_base[2] - home_z,
    );
    set(
        &mut d,
        Knob::CrankCylinderBaseOffset,
        (v3(&t.cylinder_base) - v3(&t.cylinder_pin)).dot(&inward),
    );
    set(&mut d, Knob::CrankLengthMin, t.length_min);
    set(&mut d, Knob::CrankLengthMax, t.length_max);
    set(&mut d, Knob::CrankThetaRange, t.theta_max);
    set(&mut d, Knob::PitDepth, home_z);
    d
}

/// The table file of knob values `k` on the base file `base`.
pub fn table_file(base: &TableFile, k: &[f64; KNOBS.len()]) -> TableFile {
    let g = |knob: Knob| k[knob.index()];
    let mut f = base.clone();
    let home_z = g(Knob::PitDepth);
    f.platform.home[2] = home_z;
    let home = f.platform.home;
    let rot = shaketable_kinematics::Pose::from_array(home).rotation();
    let p_home = Vector3::new(home[0], home[1], home[2]);
    for (s, a) in f.straight.iter_mut().zip(straight_angles()) {
        let (sn, cs) = a.sin_cos();
        let rb = g(Knob::StraightBaseRadius);
        let rp = g(Knob::StraightPlatformRadius);
        s.base_joint = [rb * cs, rb * sn, g(Knob::StraightBaseHeight)];
        s.platform_joint = [rp * cs, rp * sn, g(Knob::StraightPlatformHeight)];
        s.length_min = g(Knob::StraightLengthMin);
        s.length_max = g(Knob::StraightLengthMax);
    }
    for (t, (out, axis, side)) in f.bell_crank.iter_mut().zip(crank_frames()) {
        let inward = -out;
        let z = Vector3::z();
        // The crank's centre of mass as a combination of its arm vectors in the base file.
        let (a, b) = com_weights(t);
        let pivot = out * g(Knob::CrankPivotOut)
            + axis * (side * g(Knob::CrankLateral))
            + z * (home_z + g(Knob::CrankPivotHeight));
        let (s1, c1a) = g(Knob::CrankCylinderArmAngle).sin_cos();
        let c1 = pivot + (inward * c1a + z * s1) * g(Knob::CrankCylinderArm);
        let (s2, c2a) = g(Knob::CrankRodArmAngle).sin_cos();
        let c2 = pivot + (inward * s2 + z * c2a) * g(Knob::CrankRodArm);
        let mut c0 = c1 + inward * g(Knob::CrankCylinderBaseOffset);
        c0.z = home_z + g(Knob::CrankCylinderBaseHeight);
        let d_base = c2 + inward * g(Knob::CrankRodLength);
        let d = rot.transpose() * (d_base - p_home);
        t.crank_pivot = arr(&pivot);
        t.crank_axis = arr(&axis);
        t.cylinder_pin = arr(&c1);
        t.rod_pin = arr(&c2);
        t.cylinder_base = arr(&c0);
        t.platform_joint = arr(&d);
        t.rod_length = g(Knob::CrankRodLength);
        t.theta_min = -g(Knob::CrankThetaRange);
        t.theta_max = g(Knob::CrankThetaRange);
        t.length_min = g(Knob::CrankLengthMin);
        t.length_max = g(Knob::CrankLengthMax);
        t.crank.com = arr(&(pivot + (c1 - pivot) * a + (c2 - pivot) * b));
    }
    f
}

/// The crank's centre of mass in the base file as `pivot + a·(c₁ − pivot) + b·(c₂ −
/// pivot)` (least squares; the arms' midpoint when the arms are parallel).
fn com_weights(t: &shaketable_kinematics::config::BellCrankFile) -> (f64, f64) {
    let p = v3(&t.crank_pivot);
    let r1 = v3(&t.cylinder_pin) - p;
    let r2 = v3(&t.rod_pin) - p;
    let c = v3(&t.crank.com) - p;
    let m = nalgebra::Matrix2::new(r1.dot(&r1), r1.dot(&r2), r1.dot(&r2), r2.dot(&r2));
    let rhs = nalgebra::Vector2::new(r1.dot(&c), r2.dot(&c));
    match m.try_inverse() {
        Some(inv) if m.determinant().abs() > 1e-12 * m.amax().powi(2) => {
            let w = inv * rhs;
            (w[0], w[1])
        }
        _ => (0.25, 0.25),
    }
}

/// A candidate table as its file text and its validated configuration.
#[derive(Clone, Debug)]
pub struct Candidate {
    /// The table TOML (what `shaketable check --table` reads).
    pub toml: String,
    /// The table parsed back from that text (so every figure is the file's).
    pub config: TableConfig,
}

/// Validates a table file text as `shaketable check --table` does: kinematics (geometry,
/// limits, home feasible, collisions), hydraulics, flexible modes, and the dynamic model's
/// inertia rules.
pub fn validate_text(toml: String) -> Result<Candidate, Reason> {
    let config = TableConfig::from_toml_str(&toml).map_err(|e| {
        let code = if e.field == "platform.home" {
            if e.message.contains("not reachable") {
                "home_unreachable"
            } else {
                "home_infeasible"
            }
        } else if e.field.starts_with("hydraulics") {
            "hydraulics"
        } else {
            "invalid_table"
        };
        reason(code, e.to_string())
    })?;
    shaketable_dynamics::hydraulics::config::HydraulicsFile::from_table_text(&toml)
        .map_err(|e| reason("hydraulics", e.to_string()))?;
    shaketable_dynamics::hydraulics::Hydraulics::from_config(&config)
        .map_err(|e| reason("hydraulics", e.to_string()))?;
    shaketable_dynamics::flex::FlexModes::check_table_text(&toml, &config)
        .map_err(|e| reason("invalid_table", e.to_string()))?;
    Dynamics::new(&config.table).map_err(|e| reason("inertia", e.to_string()))?;
    Ok(Candidate { toml, config })
}
