//! The table TOML: schema (serde, SI units, `schema_version = 1`), validation that names the
//! field and value, and the embedded reference table.

use crate::limits::JointAngles;
use crate::{
    ActuatorLimits, BellCrankLeg, Branch, CylinderBody, Matrix3, Platform, Pose, Real, RigidBody,
    SphericalLimits, StraightLeg, Table, UJointLimits, Vector3,
};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::string::{String, ToString};
use std::vec::Vec;

/// The reference table shipped with the project (`configs/reference-table.toml`).
pub const REFERENCE_TABLE_TOML: &str = include_str!("../../../configs/reference-table.toml");

/// Schema version this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// Largest rated actuator velocity a table may state, m/s.
pub const MAX_VELOCITY: Real = 5.0;
/// Largest rated actuator acceleration, m/s² (about 50 g).
pub const MAX_ACCELERATION: Real = 500.0;
/// Largest rated actuator force, N.
pub const MAX_FORCE: Real = 1.0e7;

/// A table file could not be used: the field (dotted path, `bell_crank[2].rod_length`) or the
/// line, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct GeometryError {
    /// Dotted path of the offending field, or empty when the file did not parse.
    pub field: String,
    /// What is wrong, with the value.
    pub message: String,
}

impl fmt::Display for GeometryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for GeometryError {}

fn err(field: impl Into<String>, message: impl Into<String>) -> GeometryError {
    GeometryError {
        field: field.into(),
        message: message.into(),
    }
}

/// Limits of a universal joint: largest hinge excursions from home, rad.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UJointFile {
    /// Hinge 1 (axis fixed to the base or crank), rad.
    pub hinge1: Real,
    /// Hinge 2 (axis fixed to the link), rad.
    pub hinge2: Real,
}

/// Limits of a spherical joint (swing–twist), rad.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphericalFile {
    /// Elliptical swing-cone half-angles [toward `reference`, toward the third axis], rad.
    pub swing: [Real; 2],
    /// Largest twist about the link axis, rad; omit for a freely turning joint.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub twist: Option<Real>,
    /// Housing reference direction, platform frame (projected ⟂ the home link direction).
    pub reference: [Real; 3],
}

/// An axisymmetric cylinder part.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderFile {
    /// kg.
    pub mass: Real,
    /// Centre of mass distance from the part's own joint along the leg, m.
    pub com: Real,
    /// About the part's axis through the centre of mass, kg·m².
    pub inertia_axial: Real,
    /// About a transverse axis through the centre of mass, kg·m².
    pub inertia_transverse: Real,
    /// Length from the joint along the leg (collision capsule), m.
    pub length: Real,
    /// Outer radius (collision capsule), m.
    pub radius: Real,
}

/// Rate and force limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsFile {
    /// m/s.
    pub velocity: Real,
    /// m/s².
    pub acceleration: Real,
    /// N.
    pub force: Real,
}

/// One straight actuator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StraightFile {
    /// `S1`, `S2` or `S3`, in that order.
    pub name: String,
    /// U joint centre, base frame, m.
    pub base_joint: [Real; 3],
    /// U hinge-1 axis, base frame, unit.
    pub u_axis: [Real; 3],
    /// Spherical joint centre, platform frame, m.
    pub platform_joint: [Real; 3],
    /// Shortest length between joint centres, m.
    pub length_min: Real,
    /// Longest length between joint centres, m.
    pub length_max: Real,
    /// U joint limits.
    pub u_joint: UJointFile,
    /// Spherical joint limits.
    pub spherical_joint: SphericalFile,
    /// Barrel.
    pub barrel: CylinderFile,
    /// Piston and rod.
    pub rod: CylinderFile,
    /// Rate and force limits.
    pub limits: LimitsFile,
}

/// The crank as a rigid body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrankFile {
    /// kg.
    pub mass: Real,
    /// Centre of mass at θ = 0, base frame, m.
    pub com: [Real; 3],
    /// Inertia about the centre of mass in base axes at θ = 0, rows, kg·m².
    pub inertia: [[Real; 3]; 3],
    /// Capsule radius of the crank arms, m.
    pub radius: Real,
}

/// One bell-crank actuator.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BellCrankFile {
    /// `T1`, `T2` or `T3`, in that order.
    pub name: String,
    /// Crank pivot, base frame, m.
    pub crank_pivot: [Real; 3],
    /// Crank axis, base frame, unit.
    pub crank_axis: [Real; 3],
    /// Crank's cylinder pin c₁ at θ = 0, base frame, m.
    pub cylinder_pin: [Real; 3],
    /// Crank's rod pin c₂ at θ = 0, base frame, m.
    pub rod_pin: [Real; 3],
    /// Cylinder base pivot c₀, base frame, m.
    pub cylinder_base: [Real; 3],
    /// Platform spherical joint dᵢ, platform frame, m.
    pub platform_joint: [Real; 3],
    /// Crank rod length between joint centres, m.
    pub rod_length: Real,
    /// `"plus"` or `"minus"`.
    pub branch: String,
    /// Crank angle range, rad.
    pub theta_min: Real,
    /// Crank angle range, rad.
    pub theta_max: Real,
    /// Cylinder length range, m.
    pub length_min: Real,
    /// Cylinder length range, m.
    pub length_max: Real,
    /// Rod U joint limits (hinge 1 ∥ crank axis).
    pub u_joint: UJointFile,
    /// Rod spherical joint limits.
    pub spherical_joint: SphericalFile,
    /// The crank.
    pub crank: CrankFile,
    /// The crank rod (com measured from its U joint).
    pub crank_rod: CylinderFile,
    /// Cylinder barrel (from c₀).
    pub barrel: CylinderFile,
    /// Piston and rod (from c₁).
    pub piston: CylinderFile,
    /// Rate and force limits.
    pub limits: LimitsFile,
}

/// The platform.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlatformFile {
    /// kg.
    pub mass: Real,
    /// Inertia about P in platform axes, rows, kg·m².
    pub inertia: [[Real; 3]; 3],
    /// Home pose [x, y, z, α, β, γ] of P in the base frame, m and rad.
    pub home: [Real; 6],
    /// Plan size [x_B, y_B], m.
    pub size: [Real; 2],
    /// Plate thickness, m.
    pub thickness: Real,
}

/// Singularity thresholds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SingularityFile {
    /// |cos| of a crank transmission angle below which a pose is near dead centre.
    pub dead_centre_threshold: Real,
    /// Scaled condition number above which a pose is near a leg-alignment singularity.
    pub condition_threshold: Real,
    /// Characteristic length for the scaled condition number, m.
    pub characteristic_length: Real,
}

/// The whole table file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TableFile {
    /// Must be 1.
    pub schema_version: u32,
    /// Human-readable name.
    pub name: String,
    /// Gravity, base frame, m/s².
    pub gravity: [Real; 3],
    /// Least distance between moving links' surfaces, m.
    pub clearance: Real,
    /// Singularity thresholds.
    pub singularity: SingularityFile,
    /// The platform.
    pub platform: PlatformFile,
    /// S1–S3.
    pub straight: Vec<StraightFile>,
    /// T1–T3.
    pub bell_crank: Vec<BellCrankFile>,
    /// Hydraulic parameters, validated by `shaketable-dynamics`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hydraulics: Option<toml::Table>,
    /// `[[flexible_mode]]`: the platform's first elastic modes, validated by `shaketable-sim`
    /// (the simulated plant's sensors see them; no model of the controller uses them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flexible_mode: Option<Vec<toml::Table>>,
}

/// A parsed and validated table file: the file as written and the model built from it.
#[derive(Clone, Debug, PartialEq)]
pub struct TableConfig {
    /// The file's contents.
    pub file: TableFile,
    /// The validated model.
    pub table: Table,
}

impl TableConfig {
    /// Parses and validates table TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, GeometryError> {
        let file: TableFile = toml::from_str(text).map_err(|e| parse_error(text, &e))?;
        let table = file.validate()?;
        Ok(Self { file, table })
    }

    /// Reads, parses and validates a table file.
    pub fn from_path(path: &std::path::Path) -> Result<Self, GeometryError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| err("", std::format!("{}: cannot read: {e}", path.display())))?;
        Self::from_toml_str(&text).map_err(|mut e| {
            e.message = std::format!("{}: {}", path.display(), e.message);
            e
        })
    }

    /// The embedded reference table.
    pub fn reference() -> Self {
        match Self::from_toml_str(REFERENCE_TABLE_TOML) {
            Ok(c) => c,
            // The embedded file is checked by a unit test; failing here is a build defect.
            Err(e) => unreachable_reference(&e),
        }
    }

    /// The table as TOML text (round-trips through [`TableConfig::from_toml_str`]).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(&self.file)
            .unwrap_or_else(|e| std::format!("# cannot serialise: {e}\n"))
    }
}

#[cold]
fn unreachable_reference(e: &GeometryError) -> ! {
    #[allow(clippy::panic)]
    {
        panic!("embedded reference table is invalid: {e}")
    }
}

/// The validated reference table.
pub fn reference_table() -> Table {
    TableConfig::reference().table
}

fn parse_error(text: &str, e: &toml::de::Error) -> GeometryError {
    let msg = e.message().to_string();
    match e.span() {
        Some(span) => {
            let site = TomlSite::at(text, span.start);
            let msg = match &site.value {
                Some(v) => std::format!("line {}: {} = {v}: {msg}", site.line, site.field),
                None => std::format!("line {}: {msg}", site.line),
            };
            err(site.field, msg)
        }
        None => err("", msg),
    }
}

/// Where a TOML parser error points: its 1-based line and, when that line is a
/// `key = value` line, the dotted field (the enclosing `[table]` and the key) and the value
/// as written. The parser's own errors name neither ("invalid type: string, expected
/// f64"): every file kind's reader adds them from here, so that a type error reads like a
/// range error (file, line, field, value).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TomlSite {
    /// 1-based line.
    pub line: usize,
    /// Dotted field (`safety.stale_cycles`; array tables without an index); empty when the
    /// line is not a `key = value` line.
    pub field: String,
    /// The value as written (comment removed), when the line has one.
    pub value: Option<String>,
}

impl TomlSite {
    /// The site of byte `offset` in `text`.
    pub fn at(text: &str, offset: usize) -> TomlSite {
        let mut start = offset.min(text.len());
        while !text.is_char_boundary(start) {
            start -= 1;
        }
        let before = &text[..start];
        let line = before.matches('\n').count() + 1;
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let this = text[line_start..].lines().next().unwrap_or("");
        let section = before[..line_start]
            .lines()
            .rev()
            .map(str::trim)
            .find(|l| l.starts_with('['))
            .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
            .unwrap_or_default();
        let (field, value) = match this.split_once('=') {
            Some((k, v)) if !this.trim_start().starts_with('[') && !k.trim().is_empty() => {
                let key = k.trim().trim_matches('"');
                let v = v.split(" #").next().unwrap_or(v).trim();
                let field = if section.is_empty() {
                    key.to_string()
                } else {
                    std::format!("{section}.{key}")
                };
                (field, (!v.is_empty()).then(|| v.to_string()))
            }
            _ => (String::new(), None),
        };
        TomlSite { line, field, value }
    }
}

struct V<'a> {
    path: &'a str,
}

impl V<'_> {
    fn f(&self, name: &str) -> String {
        if self.path.is_empty() {
            name.to_string()
        } else {
            std::format!("{}.{name}", self.path)
        }
    }
    fn finite(&self, name: &str, v: Real) -> Result<Real, GeometryError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(err(self.f(name), std::format!("must be finite, got {v}")))
        }
    }
    fn positive(&self, name: &str, v: Real) -> Result<Real, GeometryError> {
        self.finite(name, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(err(self.f(name), std::format!("must be > 0, got {v}")))
        }
    }
    fn non_negative(&self, name: &str, v: Real) -> Result<Real, GeometryError> {
        self.finite(name, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(err(self.f(name), std::format!("must be >= 0, got {v}")))
        }
    }
    fn vec3(&self, name: &str, v: &[Real; 3]) -> Result<Vector3, GeometryError> {
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(err(
                    std::format!("{}[{i}]", self.f(name)),
                    std::format!("must be finite, got {x}"),
                ));
            }
        }
        Ok(Vector3::new(v[0], v[1], v[2]))
    }
    fn unit(&self, name: &str, v: &[Real; 3]) -> Result<Vector3, GeometryError> {
        let u = self.vec3(name, v)?;
        let n = u.norm();
        if (n - 1.0).abs() > 1e-9 {
            return Err(err(
                self.f(name),
                std::format!("must be a unit vector, got {v:?} with norm {n}"),
            ));
        }
        Ok(u)
    }
    fn range(&self, lo: &str, hi: &str, a: Real, b: Real) -> Result<(), GeometryError> {
        self.finite(lo, a)?;
        self.finite(hi, b)?;
        if a < b {
            Ok(())
        } else {
            Err(err(
                self.f(hi),
                std::format!("must be > {} = {a}, got {b}", self.f(lo)),
            ))
        }
    }
    fn inertia(&self, name: &str, m: &[[Real; 3]; 3]) -> Result<Matrix3, GeometryError> {
        for (r, row) in m.iter().enumerate() {
            for (c, x) in row.iter().enumerate() {
                if !x.is_finite() {
                    return Err(err(
                        std::format!("{}[{r}][{c}]", self.f(name)),
                        std::format!("must be finite, got {x}"),
                    ));
                }
            }
        }
        let i = Matrix3::from_fn(|r, c| m[r][c]);
        if (i - i.transpose()).amax() > 1e-9 * i.amax().max(1.0) {
            return Err(err(
                self.f(name),
                std::format!("must be symmetric, got {m:?}"),
            ));
        }
        let eig = i.symmetric_eigenvalues();
        let (e0, e1, e2) = (eig[0], eig[1], eig[2]);
        let min = e0.min(e1).min(e2);
        if !crate::ik::is_positive(min) {
            return Err(err(
                self.f(name),
                std::format!("must be positive definite, got eigenvalues {e0}, {e1}, {e2}"),
            ));
        }
        // Principal moments of a real body obey the triangle inequality.
        let tol = 1e-9 * (e0 + e1 + e2);
        if e0 > e1 + e2 + tol || e1 > e0 + e2 + tol || e2 > e0 + e1 + tol {
            return Err(err(
                self.f(name),
                std::format!("principal moments {e0}, {e1}, {e2} violate the triangle inequality"),
            ));
        }
        Ok(i)
    }
    fn cylinder(&self, name: &str, c: &CylinderFile) -> Result<CylinderBody, GeometryError> {
        let path = self.f(name);
        let v = V { path: &path };
        let body = CylinderBody {
            mass: v.positive("mass", c.mass)?,
            com: v.non_negative("com", c.com)?,
            inertia_axial: v.positive("inertia_axial", c.inertia_axial)?,
            inertia_transverse: v.positive("inertia_transverse", c.inertia_transverse)?,
            length: v.positive("length", c.length)?,
            radius: v.positive("radius", c.radius)?,
        };
        if body.inertia_axial > 2.0 * body.inertia_transverse * (1.0 + 1e-9) {
            return Err(err(
                v.f("inertia_axial"),
                std::format!(
                    "must be <= 2 × inertia_transverse = {} for a real axisymmetric body, got {}",
                    2.0 * body.inertia_transverse,
                    body.inertia_axial
                ),
            ));
        }
        Ok(body)
    }
    /// `v` in (0, `max`] `unit`.
    fn at_most(&self, name: &str, v: Real, max: Real, unit: &str) -> Result<Real, GeometryError> {
        if v.is_finite() && v > 0.0 && v <= max {
            Ok(v)
        } else {
            Err(err(
                self.f(name),
                std::format!("must be in (0, {max}] {unit}, got {v}"),
            ))
        }
    }
    fn limits(&self, l: &LimitsFile) -> Result<ActuatorLimits, GeometryError> {
        let path = self.f("limits");
        let v = V { path: &path };
        // Rated values of a hydraulic actuator, not of a model: every command limit and the
        // pre-check derive from them, so no value may be so large that it limits nothing.
        Ok(ActuatorLimits {
            velocity: v.at_most("velocity", l.velocity, MAX_VELOCITY, "m/s")?,
            acceleration: v.at_most("acceleration", l.acceleration, MAX_ACCELERATION, "m/s²")?,
            force: v.at_most("force", l.force, MAX_FORCE, "N")?,
        })
    }
    fn ujoint(&self, u: &UJointFile) -> Result<UJointLimits, GeometryError> {
        let path = self.f("u_joint");
        let v = V { path: &path };
        Ok(UJointLimits {
            hinge1: v.positive("hinge1", u.hinge1)?,
            hinge2: v.positive("hinge2", u.hinge2)?,
        })
    }
    fn spherical(&self, s: &SphericalFile) -> Result<SphericalLimits, GeometryError> {
        let path = self.f("spherical_joint");
        let v = V { path: &path };
        let swing = [
            V {
                path: &v.f("swing"),
            }
            .positive("[0]", s.swing[0])?,
            V {
                path: &v.f("swing"),
            }
            .positive("[1]", s.swing[1])?,
        ];
        for (i, w) in swing.iter().enumerate() {
            if *w >= core::f64::consts::FRAC_PI_2 {
                return Err(err(
                    std::format!("{}[{i}]", v.f("swing")),
                    std::format!("must be < π/2, got {w}"),
                ));
            }
        }
        let twist = match s.twist {
            Some(t) => v.positive("twist", t)?,
            None => Real::INFINITY,
        };
        Ok(SphericalLimits {
            swing,
            twist,
            reference: v.unit("reference", &s.reference)?,
            axis: Vector3::zeros(),
        })
    }
}

impl TableFile {
    /// Validates every field and builds the model; home must be feasible.
    pub fn validate(&self) -> Result<Table, GeometryError> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(err(
                "schema_version",
                std::format!(
                    "this build reads version {SCHEMA_VERSION}, got {}",
                    self.schema_version
                ),
            ));
        }
        let top = V { path: "" };
        let gravity = top.vec3("gravity", &self.gravity)?;
        let clearance = top.non_negative("clearance", self.clearance)?;
        if clearance > 0.2 {
            return Err(err(
                "clearance",
                std::format!("must be in [0, 0.2] m, got {clearance}"),
            ));
        }
        let sv = V {
            path: "singularity",
        };
        let dead_centre_threshold = sv.positive(
            "dead_centre_threshold",
            self.singularity.dead_centre_threshold,
        )?;
        if dead_centre_threshold >= 1.0 {
            return Err(err(
                "singularity.dead_centre_threshold",
                std::format!("must be < 1, got {dead_centre_threshold}"),
            ));
        }
        let condition_threshold =
            sv.positive("condition_threshold", self.singularity.condition_threshold)?;
        if !(1.0..=1e6).contains(&condition_threshold) {
            return Err(err(
                "singularity.condition_threshold",
                std::format!("must be in [1, 1e6], got {condition_threshold}"),
            ));
        }
        let characteristic_length = sv.at_most(
            "characteristic_length",
            self.singularity.characteristic_length,
            10.0,
            "m",
        )?;

        let pv = V { path: "platform" };
        let p = &self.platform;
        let home = p.home;
        for (i, h) in home.iter().enumerate() {
            if !h.is_finite() {
                return Err(err(
                    std::format!("platform.home[{i}]"),
                    std::format!("must be finite, got {h}"),
                ));
            }
        }
        let platform = Platform {
            mass: pv.at_most("mass", p.mass, 1e5, "kg")?,
            inertia: pv.inertia("inertia", &p.inertia)?,
            home: Pose::from_array(home),
            size: [
                V {
                    path: "platform.size",
                }
                .positive("[0]", p.size[0])?,
                V {
                    path: "platform.size",
                }
                .positive("[1]", p.size[1])?,
            ],
            thickness: pv.positive("thickness", p.thickness)?,
        };

        if self.straight.len() != 3 {
            return Err(err(
                "straight",
                std::format!(
                    "must list exactly 3 actuators (S1, S2, S3), got {}",
                    self.straight.len()
                ),
            ));
        }
        if self.bell_crank.len() != 3 {
            return Err(err(
                "bell_crank",
                std::format!(
                    "must list exactly 3 actuators (T1, T2, T3), got {}",
                    self.bell_crank.len()
                ),
            ));
        }
        let mut straight = Vec::with_capacity(3);
        for (i, s) in self.straight.iter().enumerate() {
            let path = std::format!("straight[{i}]");
            let v = V { path: &path };
            let want = crate::Actuator::straight(i).name();
            if s.name != want {
                return Err(err(
                    v.f("name"),
                    std::format!(
                        "must be \"{want}\" (actuators are listed S1, S2, S3), got \"{}\"",
                        s.name
                    ),
                ));
            }
            v.range("length_min", "length_max", s.length_min, s.length_max)?;
            v.positive("length_min", s.length_min)?;
            straight.push(StraightLeg {
                base_joint: v.vec3("base_joint", &s.base_joint)?,
                u_axis: v.unit("u_axis", &s.u_axis)?,
                platform_joint: v.vec3("platform_joint", &s.platform_joint)?,
                length_min: s.length_min,
                length_max: s.length_max,
                u_limits: v.ujoint(&s.u_joint)?,
                s_limits: v.spherical(&s.spherical_joint)?,
                barrel: v.cylinder("barrel", &s.barrel)?,
                rod: v.cylinder("rod", &s.rod)?,
                rates: v.limits(&s.limits)?,
            });
        }
        let mut bell = Vec::with_capacity(3);
        for (i, t) in self.bell_crank.iter().enumerate() {
            let path = std::format!("bell_crank[{i}]");
            let v = V { path: &path };
            let want = crate::Actuator::bell_crank(i).name();
            if t.name != want {
                return Err(err(
                    v.f("name"),
                    std::format!(
                        "must be \"{want}\" (actuators are listed T1, T2, T3), got \"{}\"",
                        t.name
                    ),
                ));
            }
            let branch = match t.branch.as_str() {
                "plus" => Branch::Plus,
                "minus" => Branch::Minus,
                other => {
                    return Err(err(
                        v.f("branch"),
                        std::format!("must be \"plus\" or \"minus\", got \"{other}\""),
                    ))
                }
            };
            let pivot = v.vec3("crank_pivot", &t.crank_pivot)?;
            let axis = v.unit("crank_axis", &t.crank_axis)?;
            let c1 = v.vec3("cylinder_pin", &t.cylinder_pin)?;
            let c2 = v.vec3("rod_pin", &t.rod_pin)?;
            let c0 = v.vec3("cylinder_base", &t.cylinder_base)?;
            for (name, pt) in [("cylinder_pin", &c1), ("rod_pin", &c2)] {
                let r = pt - pivot;
                let radial = (r - axis * axis.dot(&r)).norm();
                if radial < 1e-6 {
                    return Err(err(
                        v.f(name),
                        std::format!("must lie off the crank axis, got {radial} m from it"),
                    ));
                }
            }
            let off_plane = axis.dot(&(c0 - c1));
            if off_plane.abs() > 1e-9 {
                return Err(err(
                    v.f("cylinder_base"),
                    std::format!("must lie in the crank plane of cylinder_pin (the cylinder moves in the crank's plane), off by {off_plane} m along crank_axis"),
                ));
            }
            v.range("theta_min", "theta_max", t.theta_min, t.theta_max)?;
            if t.theta_min < -core::f64::consts::PI || t.theta_max > core::f64::consts::PI {
                return Err(err(
                    v.f("theta_max"),
                    std::format!(
                        "crank range must lie within [-π, π], got [{}, {}]",
                        t.theta_min,
                        t.theta_max
                    ),
                ));
            }
            v.range("length_min", "length_max", t.length_min, t.length_max)?;
            v.positive("length_min", t.length_min)?;
            let crank_v = V {
                path: &v.f("crank"),
            };
            let crank = RigidBody {
                mass: crank_v.positive("mass", t.crank.mass)?,
                com: crank_v.vec3("com", &t.crank.com)?,
                inertia: crank_v.inertia("inertia", &t.crank.inertia)?,
            };
            let mut leg = BellCrankLeg {
                crank_pivot: pivot,
                crank_axis: axis,
                cylinder_pin: c1,
                rod_pin: c2,
                cylinder_base: c0,
                platform_joint: v.vec3("platform_joint", &t.platform_joint)?,
                rod_length: v.positive("rod_length", t.rod_length)?,
                branch,
                theta_min: t.theta_min,
                theta_max: t.theta_max,
                length_min: t.length_min,
                length_max: t.length_max,
                u_limits: v.ujoint(&t.u_joint)?,
                s_limits: v.spherical(&t.spherical_joint)?,
                crank,
                crank_radius: crank_v.positive("radius", t.crank.radius)?,
                rod: v.cylinder("crank_rod", &t.crank_rod)?,
                barrel: v.cylinder("barrel", &t.barrel)?,
                piston: v.cylinder("piston", &t.piston)?,
                rates: v.limits(&t.limits)?,
                c1: crate::table::CrankPoint::new(&pivot, &axis, &c1),
                c2: crate::table::CrankPoint::new(&pivot, &axis, &c2),
            };
            leg.refresh();
            bell.push(leg);
        }
        let (Ok(straight), Ok(bell_crank)) = (
            <[StraightLeg; 3]>::try_from(straight),
            <[BellCrankLeg; 3]>::try_from(bell),
        ) else {
            return Err(err("", "internal: leg count"));
        };
        let table = Table {
            platform,
            straight,
            bell_crank,
            gravity,
            clearance,
            dead_centre_threshold,
            condition_threshold,
            characteristic_length,
            home_joints: JointAngles::zero(),
        }
        .finish()
        .map_err(|e| {
            err(
                "platform.home",
                std::format!("home pose is not reachable: {e}"),
            )
        })?;
        if let Err(v) = table.check_pose(&table.home()) {
            return Err(err(
                "platform.home",
                std::format!("home pose is not feasible: {v} ({})", v.label()),
            ));
        }
        Ok(table)
    }
}

impl Table {
    /// The embedded reference table (`configs/reference-table.toml`). Lives with the TOML
    /// schema, not in `table.rs`, so the model does not depend on its file format.
    pub fn reference() -> Self {
        reference_table()
    }
}
