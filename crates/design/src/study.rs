//! The study file (`schema = 1`): its serde schema and the one validator every command that
//! reads it calls; errors name the file, the line, the dotted field, the value and the
//! allowed range.

use crate::family::{self, reason, Candidate, Knob, Reason, KNOBS};
use crate::{Column, COLUMNS};
use serde::Deserialize;
use shaketable_dynamics::hydraulics::config::HydraulicsFile;
use shaketable_dynamics::hydraulics::Hydraulics;
use shaketable_dynamics::{Matrix3, Payload, Vector3, Vector6};
use shaketable_kinematics::config::{TableConfig, TomlSite, REFERENCE_TABLE_TOML};
use shaketable_kinematics::workspace::PAPER_TABLE_1;
use std::fmt;
use std::path::{Path, PathBuf};

/// Schema version this build reads.
pub const STUDY_SCHEMA: u32 = 1;
/// Most interior samples of the required box (each costs a feasibility check per bisection
/// step of every candidate).
pub const MAX_INTERIOR: usize = 4096;
/// Most parameters of one family (each knob at most once).
pub const MAX_PARAMETERS: usize = KNOBS.len();

/// An error in a study file: where, the value found and what it must be. `Display` reads
/// `study.toml:12: family.parameter[2].bounds = [0.1, 9]: must lie within [0.1, 3] m`.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyError {
    /// The file as named by the caller (`<string>` for text).
    pub file: String,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// Dotted field path; empty when the whole file is at fault.
    pub field: String,
    /// The value found, as written or formatted; `None` when missing.
    pub value: Option<String>,
    /// What is wrong ("must be …").
    pub problem: String,
}

impl fmt::Display for StudyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if let Some(l) = self.line {
            write!(f, ":{l}")?;
        }
        if !self.field.is_empty() {
            write!(f, ": {}", self.field)?;
        }
        match &self.value {
            Some(v) => write!(f, " = {v}: {}", self.problem),
            None => write!(f, ": {}", self.problem),
        }
    }
}

impl std::error::Error for StudyError {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StudyFile {
    schema: u32,
    #[serde(default)]
    name: String,
    family: FamilyFile,
    #[serde(default)]
    required: RequiredFile,
    envelope: EnvelopeFile,
    #[serde(default)]
    constraint: Vec<ConstraintFile>,
    objectives: ObjectivesFile,
    search: SearchFile,
    robustness: Option<RobustnessFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FamilyFile {
    #[serde(default = "reference_name")]
    base: String,
    #[serde(default)]
    parameter: Vec<ParameterFile>,
}

fn reference_name() -> String {
    "reference".into()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ParameterFile {
    name: String,
    sets: String,
    bounds: [f64; 2],
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct RequiredFile {
    half_widths: Option<[f64; 6]>,
    offsets: Option<[f64; 6]>,
    interior: Option<i64>,
    max_scale: Option<f64>,
    scale_tolerance: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EnvelopeFile {
    payload_mass: f64,
    #[serde(default)]
    payload_com: [f64; 3],
    #[serde(default)]
    payload_inertia: [[f64; 3]; 3],
    peak_acceleration: [f64; 6],
    peak_velocity: [f64; 6],
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ConstraintFile {
    column: String,
    op: String,
    value: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectivesFile {
    minimise: Vec<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SearchFile {
    algorithm: String,
    population: i64,
    generations: i64,
    seed: i64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RobustnessFile {
    profile: String,
    samples: i64,
    seed: i64,
    payload_mass: [f64; 2],
    bulk_modulus: [f64; 2],
    valve_gain: [f64; 2],
    friction: [f64; 2],
}

/// One varied parameter: what it sets and its bounds.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameter {
    /// The study's own name (a column of the results).
    pub name: String,
    /// The family knob it sets.
    pub knob: Knob,
    /// Lower bound.
    pub lower: f64,
    /// Upper bound.
    pub upper: f64,
}

/// The required workspace box: offsets from home ± half-widths, and its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct Required {
    /// Half-widths per axis [x, y, z, roll, pitch, yaw], m and rad.
    pub half_widths: Vector6,
    /// Centre of the box as an offset from home, m and rad.
    pub offsets: Vector6,
    /// Interior (Halton) samples besides the 64 corners and 12 face centres.
    pub interior: usize,
    /// Largest scale the bisection tries.
    pub max_scale: f64,
    /// Bisection tolerance on the scale.
    pub scale_tolerance: f64,
}

/// The test envelope of the force and flow figures.
#[derive(Clone, Debug, PartialEq)]
pub struct Envelope {
    /// The payload bolted to the platform.
    pub payload: Payload,
    /// Peak acceleration per axis, m/s² and rad/s².
    pub peak_acceleration: Vector6,
    /// Peak velocity per axis, m/s and rad/s.
    pub peak_velocity: Vector6,
}

/// `≤` or `≥`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// column ≤ value.
    AtMost,
    /// column ≥ value.
    AtLeast,
}

impl Op {
    /// `"<="` or `">="`.
    pub fn as_str(self) -> &'static str {
        match self {
            Op::AtMost => "<=",
            Op::AtLeast => ">=",
        }
    }
}

/// A constraint on a result column.
#[derive(Clone, Debug, PartialEq)]
pub struct Constraint {
    /// The column.
    pub column: Column,
    /// ≤ or ≥.
    pub op: Op,
    /// The bound.
    pub value: f64,
}

/// The search settings (run by the Python study runner).
#[derive(Clone, Debug, PartialEq)]
pub struct Search {
    /// `nsga2` or `cmaes`.
    pub algorithm: String,
    /// Candidates per generation.
    pub population: usize,
    /// Generations.
    pub generations: usize,
    /// Seed.
    pub seed: u64,
}

/// The robustness study's settings (run by the Python study runner).
#[derive(Clone, Debug, PartialEq)]
pub struct Robustness {
    /// The profile, resolved against the study file's directory.
    pub profile: PathBuf,
    /// Number of sampled plants.
    pub samples: usize,
    /// Seed.
    pub seed: u64,
    /// Payload mass range, kg.
    pub payload_mass: [f64; 2],
    /// Effective bulk modulus range, Pa.
    pub bulk_modulus: [f64; 2],
    /// Servo-valve flow gain scale range.
    pub valve_gain: [f64; 2],
    /// Friction scale range.
    pub friction: [f64; 2],
}

/// A validated study.
#[derive(Clone, Debug)]
pub struct Study {
    /// The study's name.
    pub name: String,
    /// The file as named in errors.
    pub file: String,
    /// The base table (every field no parameter sets comes from it).
    pub base: TableConfig,
    /// The varied parameters, in file order (the columns of a parameter vector).
    pub parameters: Vec<Parameter>,
    /// Every knob's value in the base table (what an unlisted knob keeps).
    pub defaults: [f64; KNOBS.len()],
    /// The required box.
    pub required: Required,
    /// The test envelope.
    pub envelope: Envelope,
    /// Constraints.
    pub constraints: Vec<Constraint>,
    /// Columns minimised.
    pub objectives: Vec<Column>,
    /// The search.
    pub search: Search,
    /// The robustness study, when the file has one.
    pub robustness: Option<Robustness>,
    /// The required box's samples in unit coordinates ([-1, 1]⁶): corners, face centres,
    /// interior.
    pub samples: Vec<Vector6>,
}

/// Locates fields of a study text for error messages.
struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    /// Line of `key =` in `[section]` (`[[section]]` number `index`), else the section's
    /// header line.
    fn line(&self, section: &str, index: Option<usize>, key: &str) -> Option<usize> {
        let mut in_section = section.is_empty();
        let mut seen = 0usize;
        let mut header = None;
        for (i, l) in self.text.lines().enumerate() {
            let t = l.trim();
            if t.starts_with('[') {
                let name = t
                    .split('#')
                    .next()
                    .unwrap_or(t)
                    .trim()
                    .trim_matches(|c| c == '[' || c == ']')
                    .trim();
                in_section = false;
                if name == section {
                    if t.starts_with("[[") {
                        in_section = index.is_some_and(|k| k == seen);
                        seen += 1;
                    } else {
                        in_section = true;
                    }
                    if in_section {
                        header = Some(i + 1);
                    }
                }
                continue;
            }
            if in_section {
                if let Some(r) = t.strip_prefix(key) {
                    if r.trim_start().starts_with('=') {
                        return Some(i + 1);
                    }
                }
            }
        }
        header
    }

    fn err(
        &self,
        section: &str,
        index: Option<usize>,
        key: &str,
        value: Option<String>,
        problem: impl Into<String>,
    ) -> StudyError {
        let field = match (section.is_empty(), index) {
            (true, _) => key.to_string(),
            (false, Some(i)) => format!("{section}[{i}].{key}"),
            (false, None) => format!("{section}.{key}"),
        };
        StudyError {
            file: self.file.to_string(),
            line: self.line(section, index, key),
            field,
            value,
            problem: problem.into(),
        }
    }
}

/// A value as the error shows it: strings quoted, arrays as lists.
fn show<T: fmt::Debug>(v: &T) -> Option<String> {
    Some(format!("{v:?}"))
}

/// A number as the error shows it (`Display`, as every other file kind's errors).
fn num(v: f64) -> Option<String> {
    Some(format!("{v}"))
}

/// `v` finite and in [lo, hi].
fn within(v: f64, lo: f64, hi: f64) -> bool {
    v.is_finite() && v >= lo && v <= hi
}

const DEG: f64 = core::f64::consts::PI / 180.0;

impl Study {
    /// Reads and validates a study file; a relative `family.base` or `robustness.profile`
    /// is resolved against the file's directory.
    pub fn from_path(path: &Path) -> Result<Self, StudyError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| StudyError {
            file: name.clone(),
            line: None,
            field: String::new(),
            value: None,
            problem: format!("cannot read: {e}"),
        })?;
        let dir = path.parent().unwrap_or_else(|| Path::new("."));
        Self::from_toml_str(&text, &name, dir)
    }

    /// Parses and validates study text; `file` names it in errors, `dir` resolves relative
    /// paths.
    pub fn from_toml_str(text: &str, file: &str, dir: &Path) -> Result<Self, StudyError> {
        let ctx = Ctx { file, text };
        let f: StudyFile = toml::from_str(text).map_err(|e| {
            let site = e.span().map(|s| TomlSite::at(text, s.start));
            StudyError {
                file: file.to_string(),
                line: site.as_ref().map(|s| s.line),
                field: match &site {
                    Some(s) if !s.field.is_empty() => s.field.clone(),
                    _ => "toml".into(),
                },
                value: site.and_then(|s| s.value),
                problem: e.message().to_string(),
            }
        })?;
        if f.schema != STUDY_SCHEMA {
            return Err(ctx.err(
                "",
                None,
                "schema",
                show(&f.schema),
                format!("this build reads schema {STUDY_SCHEMA}"),
            ));
        }
        let base = load_base(&ctx, &f.family.base, dir)?;
        let defaults = crate::family::defaults(&base.file);
        let parameters = parameters(&ctx, &f.family.parameter)?;
        let required = required(&ctx, &f.required)?;
        let envelope = envelope(&ctx, &f.envelope)?;
        let constraints = f
            .constraint
            .iter()
            .enumerate()
            .map(|(i, c)| constraint(&ctx, i, c))
            .collect::<Result<Vec<_>, _>>()?;
        let objectives = objectives(&ctx, &f.objectives)?;
        let search = search(&ctx, &f.search)?;
        let robustness = f
            .robustness
            .as_ref()
            .map(|r| robustness(&ctx, r, dir))
            .transpose()?;
        let samples = unit_samples(required.interior);
        Ok(Study {
            name: if f.name.is_empty() {
                file.to_string()
            } else {
                f.name
            },
            file: file.to_string(),
            base,
            parameters,
            defaults,
            required,
            envelope,
            constraints,
            objectives,
            search,
            robustness,
            samples,
        })
    }

    /// Lower bounds of the parameter vector.
    pub fn lower(&self) -> Vec<f64> {
        self.parameters.iter().map(|p| p.lower).collect()
    }

    /// Upper bounds of the parameter vector.
    pub fn upper(&self) -> Vec<f64> {
        self.parameters.iter().map(|p| p.upper).collect()
    }

    /// Parameter names in vector order.
    pub fn names(&self) -> Vec<String> {
        self.parameters.iter().map(|p| p.name.clone()).collect()
    }
}

/// The base table: `reference` (embedded) or a path; validated as `shaketable check --table`
/// validates a table (kinematics, hydraulics, flexible modes).
fn load_base(ctx: &Ctx<'_>, base: &str, dir: &Path) -> Result<TableConfig, StudyError> {
    let (text, name) = if base == "reference" {
        (REFERENCE_TABLE_TOML.to_string(), "reference".to_string())
    } else {
        let p = dir.join(base);
        let t = std::fs::read_to_string(&p).map_err(|e| {
            ctx.err(
                "family",
                None,
                "base",
                show(&base),
                format!("cannot read {}: {e}", p.display()),
            )
        })?;
        (t, p.display().to_string())
    };
    let bad = |e: shaketable_kinematics::config::GeometryError| {
        ctx.err(
            "family",
            None,
            "base",
            show(&base),
            format!("not a valid table ({name}): {e}"),
        )
    };
    let cfg = TableConfig::from_toml_str(&text).map_err(bad)?;
    HydraulicsFile::from_table_text(&text).map_err(bad)?;
    Hydraulics::from_config(&cfg).map_err(bad)?;
    shaketable_dynamics::flex::FlexModes::check_table_text(&text, &cfg).map_err(bad)?;
    Ok(cfg)
}

fn parameters(ctx: &Ctx<'_>, ps: &[ParameterFile]) -> Result<Vec<Parameter>, StudyError> {
    const S: &str = "family.parameter";
    if ps.is_empty() || ps.len() > MAX_PARAMETERS {
        return Err(ctx.err(
            "family",
            None,
            "parameter",
            Some(format!("{} entries", ps.len())),
            format!("must list 1 to {MAX_PARAMETERS} [[family.parameter]] entries"),
        ));
    }
    let mut out: Vec<Parameter> = Vec::with_capacity(ps.len());
    for (i, p) in ps.iter().enumerate() {
        let ok_name = !p.name.is_empty()
            && p.name.len() <= 64
            && p.name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
            && !COLUMNS.iter().any(|c| c.name() == p.name)
            && p.name != "valid"
            && p.name != "reason";
        if !ok_name {
            return Err(ctx.err(
                S,
                Some(i),
                "name",
                show(&p.name),
                "must be 1–64 characters of a–z, 0–9, _ and not a result column's name",
            ));
        }
        if out.iter().any(|q| q.name == p.name) {
            return Err(ctx.err(S, Some(i), "name", show(&p.name), "is given twice"));
        }
        let Some(knob) = Knob::parse(&p.sets) else {
            let all: Vec<&str> = KNOBS.iter().map(|k| k.name()).collect();
            return Err(ctx.err(
                S,
                Some(i),
                "sets",
                show(&p.sets),
                format!("must be one of {}", all.join(", ")),
            ));
        };
        if let Some(q) = out.iter().find(|q| q.knob == knob) {
            return Err(ctx.err(
                S,
                Some(i),
                "sets",
                show(&p.sets),
                format!("is already set by parameter \"{}\"", q.name),
            ));
        }
        let (lo, hi, unit) = knob.range();
        let [a, b] = p.bounds;
        if !(within(a, lo, hi) && within(b, lo, hi) && a < b) {
            return Err(ctx.err(
                S,
                Some(i),
                "bounds",
                show(&p.bounds),
                format!(
                    "must be [lower, upper] with lower < upper, both within [{lo}, {hi}] {unit}"
                ),
            ));
        }
        out.push(Parameter {
            name: p.name.clone(),
            knob,
            lower: a,
            upper: b,
        });
    }
    Ok(out)
}

/// Table 1's required half-widths (symmetric about home).
pub fn table1_half_widths() -> Vector6 {
    Vector6::from_fn(|i, _| PAPER_TABLE_1[i][1])
}

fn required(ctx: &Ctx<'_>, r: &RequiredFile) -> Result<Required, StudyError> {
    const S: &str = "required";
    let half = r
        .half_widths
        .map_or_else(table1_half_widths, |h| Vector6::from_fn(|i, _| h[i]));
    let max_half = [1.0, 1.0, 1.0, 30.0 * DEG, 30.0 * DEG, 45.0 * DEG];
    for i in 0..6 {
        if !(half[i].is_finite() && half[i] > 0.0 && half[i] <= max_half[i]) {
            return Err(ctx.err(
                S,
                None,
                "half_widths",
                show(&r.half_widths),
                format!(
                    "element {i} ({}) must be in (0, {}] {}",
                    crate::AXES[i],
                    max_half[i],
                    if i < 3 { "m" } else { "rad" }
                ),
            ));
        }
    }
    let offsets = r
        .offsets
        .map_or_else(Vector6::zeros, |h| Vector6::from_fn(|i, _| h[i]));
    let max_off = [1.0, 1.0, 1.0, 0.5, 0.5, 0.5];
    for i in 0..6 {
        if !within(offsets[i], -max_off[i], max_off[i]) {
            return Err(ctx.err(
                S,
                None,
                "offsets",
                show(&r.offsets),
                format!(
                    "element {i} ({}) must be in [-{m}, {m}] {}",
                    crate::AXES[i],
                    if i < 3 { "m" } else { "rad" },
                    m = max_off[i]
                ),
            ));
        }
    }
    let interior = r.interior.unwrap_or(256);
    if !(0..=MAX_INTERIOR as i64).contains(&interior) {
        return Err(ctx.err(
            S,
            None,
            "interior",
            show(&interior),
            format!("must be an integer in [0, {MAX_INTERIOR}] samples"),
        ));
    }
    let max_scale = r.max_scale.unwrap_or(2.0);
    if !within(max_scale, 1.0, 4.0) {
        return Err(ctx.err(S, None, "max_scale", num(max_scale), "must be in [1, 4]"));
    }
    let tol = r.scale_tolerance.unwrap_or(1e-3);
    if !within(tol, 1e-6, 0.1) {
        return Err(ctx.err(
            S,
            None,
            "scale_tolerance",
            num(tol),
            "must be in [1e-6, 0.1]",
        ));
    }
    Ok(Required {
        half_widths: half,
        offsets,
        interior: interior as usize,
        max_scale,
        scale_tolerance: tol,
    })
}

fn envelope(ctx: &Ctx<'_>, e: &EnvelopeFile) -> Result<Envelope, StudyError> {
    const S: &str = "envelope";
    if !within(e.payload_mass, 0.0, 1e5) {
        return Err(ctx.err(
            S,
            None,
            "payload_mass",
            num(e.payload_mass),
            "must be in [0, 100000] kg",
        ));
    }
    if !e.payload_com.iter().all(|c| within(*c, -5.0, 5.0)) {
        return Err(ctx.err(
            S,
            None,
            "payload_com",
            show(&e.payload_com),
            "each element must be in [-5, 5] m (platform frame, from P)",
        ));
    }
    let m = Matrix3::from_fn(|r, c| e.payload_inertia[r][c]);
    let symmetric = m.iter().all(|v| within(*v, -1e6, 1e6))
        && (m - m.transpose()).amax() <= 1e-9 * m.amax().max(1.0);
    let psd = symmetric && m.symmetric_eigenvalues().iter().all(|l| *l >= -1e-9);
    if !psd {
        return Err(ctx.err(
            S,
            None,
            "payload_inertia",
            show(&e.payload_inertia),
            "must be symmetric, positive semi-definite, elements in [-1e6, 1e6] kg·m²",
        ));
    }
    let lim = |k: &str, v: &[f64; 6], t: f64, r: f64, units: [&str; 2]| {
        for (i, x) in v.iter().enumerate() {
            let hi = if i < 3 { t } else { r };
            if !within(*x, 0.0, hi) {
                return Err(ctx.err(
                    S,
                    None,
                    k,
                    show(v),
                    format!(
                        "element {i} ({}) must be in [0, {hi}] {}",
                        crate::AXES[i],
                        units[usize::from(i >= 3)]
                    ),
                ));
            }
        }
        Ok(Vector6::from_fn(|i, _| v[i]))
    };
    let peak_acceleration = lim(
        "peak_acceleration",
        &e.peak_acceleration,
        200.0,
        500.0,
        ["m/s²", "rad/s²"],
    )?;
    let peak_velocity = lim(
        "peak_velocity",
        &e.peak_velocity,
        5.0,
        10.0,
        ["m/s", "rad/s"],
    )?;
    Ok(Envelope {
        payload: Payload {
            mass: e.payload_mass,
            com: Vector3::new(e.payload_com[0], e.payload_com[1], e.payload_com[2]),
            inertia: m,
        },
        peak_acceleration,
        peak_velocity,
    })
}

fn column(
    ctx: &Ctx<'_>,
    s: &str,
    i: Option<usize>,
    k: &str,
    v: &str,
) -> Result<Column, StudyError> {
    Column::parse(v).ok_or_else(|| {
        let all: Vec<&str> = COLUMNS.iter().map(|c| c.name()).collect();
        ctx.err(
            s,
            i,
            k,
            show(&v),
            format!("must be one of {}", all.join(", ")),
        )
    })
}

fn constraint(ctx: &Ctx<'_>, i: usize, c: &ConstraintFile) -> Result<Constraint, StudyError> {
    const S: &str = "constraint";
    let column = column(ctx, S, Some(i), "column", &c.column)?;
    let op = match c.op.as_str() {
        "<=" | "≤" => Op::AtMost,
        ">=" | "≥" => Op::AtLeast,
        _ => return Err(ctx.err(S, Some(i), "op", show(&c.op), "must be \"<=\" or \">=\"")),
    };
    if !c.value.is_finite() || c.value.abs() > 1e9 {
        return Err(ctx.err(
            S,
            Some(i),
            "value",
            num(c.value),
            "must be finite, in [-1e9, 1e9] (the column's SI unit)",
        ));
    }
    Ok(Constraint {
        column,
        op,
        value: c.value,
    })
}

fn objectives(ctx: &Ctx<'_>, o: &ObjectivesFile) -> Result<Vec<Column>, StudyError> {
    if o.minimise.is_empty() || o.minimise.len() > 8 {
        return Err(ctx.err(
            "objectives",
            None,
            "minimise",
            show(&o.minimise),
            "must list 1 to 8 result columns",
        ));
    }
    let mut out: Vec<Column> = Vec::new();
    for v in &o.minimise {
        let c = column(ctx, "objectives", None, "minimise", v)?;
        if out.contains(&c) {
            return Err(ctx.err(
                "objectives",
                None,
                "minimise",
                show(&o.minimise),
                format!("lists \"{v}\" twice"),
            ));
        }
        out.push(c);
    }
    Ok(out)
}

fn count(ctx: &Ctx<'_>, s: &str, k: &str, v: i64, lo: i64, hi: i64) -> Result<usize, StudyError> {
    if (lo..=hi).contains(&v) {
        Ok(v as usize)
    } else {
        Err(ctx.err(
            s,
            None,
            k,
            show(&v),
            format!("must be an integer in [{lo}, {hi}]"),
        ))
    }
}

fn search(ctx: &Ctx<'_>, s: &SearchFile) -> Result<Search, StudyError> {
    if !matches!(s.algorithm.as_str(), "nsga2" | "cmaes") {
        return Err(ctx.err(
            "search",
            None,
            "algorithm",
            show(&s.algorithm),
            "must be \"nsga2\" or \"cmaes\"",
        ));
    }
    Ok(Search {
        algorithm: s.algorithm.clone(),
        population: count(ctx, "search", "population", s.population, 2, 10_000)?,
        generations: count(ctx, "search", "generations", s.generations, 1, 100_000)?,
        seed: count(ctx, "search", "seed", s.seed, 0, i64::MAX)? as u64,
    })
}

fn robustness(ctx: &Ctx<'_>, r: &RobustnessFile, dir: &Path) -> Result<Robustness, StudyError> {
    const S: &str = "robustness";
    let profile = dir.join(&r.profile);
    if r.profile.is_empty() || !profile.is_file() {
        return Err(ctx.err(
            S,
            None,
            "profile",
            show(&r.profile),
            format!(
                "must name a profile file (relative to the study file), {} is none",
                profile.display()
            ),
        ));
    }
    let range = |k: &str, v: [f64; 2], lo: f64, hi: f64, unit: &str| {
        if within(v[0], lo, hi) && within(v[1], lo, hi) && v[0] <= v[1] {
            Ok(v)
        } else {
            Err(ctx.err(
                S,
                None,
                k,
                show(&v),
                format!("must be [low, high] with low <= high, both within [{lo}, {hi}]{unit}"),
            ))
        }
    };
    Ok(Robustness {
        profile: std::fs::canonicalize(&profile).unwrap_or(profile),
        samples: count(ctx, S, "samples", r.samples, 1, 100_000)?,
        seed: count(ctx, S, "seed", r.seed, 0, i64::MAX)? as u64,
        payload_mass: range("payload_mass", r.payload_mass, 0.0, 1e5, " kg")?,
        bulk_modulus: range("bulk_modulus", r.bulk_modulus, 1e8, 3e9, " Pa")?,
        valve_gain: range(
            "valve_gain",
            r.valve_gain,
            0.1,
            2.0,
            " (scale of the rated gain)",
        )?,
        friction: range(
            "friction",
            r.friction,
            0.0,
            10.0,
            " (scale of the table's friction)",
        )?,
    })
}

impl Study {
    /// Knob values of parameter vector `x` on `study`'s base: checks the length, finiteness
    /// and bounds.
    pub fn knobs(&self, x: &[f64]) -> Result<[f64; KNOBS.len()], Reason> {
        let study = self;
        if x.len() != study.parameters.len() {
            return Err(reason(
                "dimension",
                format!(
                    "the parameter vector has {} values, the study {} parameters",
                    x.len(),
                    study.parameters.len()
                ),
            ));
        }
        let mut k = study.defaults;
        for (p, v) in study.parameters.iter().zip(x) {
            if !v.is_finite() {
                return Err(reason(
                    "non_finite",
                    format!("{} = {v}: must be finite", p.name),
                ));
            }
            if *v < p.lower || *v > p.upper {
                return Err(reason(
                    "out_of_bounds",
                    format!(
                        "{} = {v}: must be within its bounds [{}, {}]",
                        p.name, p.lower, p.upper
                    ),
                ));
            }
            k[p.knob.index()] = *v;
        }
        Ok(k)
    }

    /// Candidate `x` of `study` → its table (TOML text and validated configuration) or why not.
    pub fn candidate(&self, x: &[f64]) -> Result<Candidate, Reason> {
        let study = self;
        let k = self.knobs(x)?;
        let mut f = family::table_file(&study.base.file, &k);
        f.name = format!("{} candidate", study.name);
        let toml =
            toml::to_string_pretty(&f).map_err(|e| reason("invalid_table", e.to_string()))?;
        family::validate_text(toml)
    }
}

fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let inv = 1.0 / base as f64;
    let mut f = inv;
    let mut r = 0.0;
    while i > 0 {
        r += f * (i % base) as f64;
        i /= base;
        f *= inv;
    }
    r
}

/// The required box's samples in unit coordinates: 64 corners, 12 face centres, then
/// `interior` Halton points (index 1…).
pub fn unit_samples(interior: usize) -> Vec<Vector6> {
    let mut s = Vec::with_capacity(64 + 12 + interior);
    for c in 0..64u32 {
        s.push(Vector6::from_fn(
            |i, _| {
                if c & (1 << i) != 0 {
                    1.0
                } else {
                    -1.0
                }
            },
        ));
    }
    for i in 0..6 {
        for sign in [-1.0, 1.0] {
            let mut v = Vector6::zeros();
            v[i] = sign;
            s.push(v);
        }
    }
    const BASES: [u64; 6] = [2, 3, 5, 7, 11, 13];
    for k in 1..=interior as u64 {
        s.push(Vector6::from_fn(|i, _| {
            2.0 * radical_inverse(k, BASES[i]) - 1.0
        }));
    }
    s
}
