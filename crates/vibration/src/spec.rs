//! The vibration test file (TOML, `schema_version = 1`): which test (random, sine or
//! replication), its reference, tolerances, levels, identification and response limits;
//! and the record loader of replication tests. Errors name the file, the line and the field.
//! docs/vibration.md documents every key; `configs/tests/` holds examples.

use super::frf::IdentConfig;
use super::levels::{LevelStep, Schedule};
use super::random::{RandomConfig, RandomLimit};
use super::rig::Specimen;
use super::sine::{SineConfig, SineLimit};
use super::twr::TwrConfig;
use super::{Tolerance, VibError, DOF_NAMES};
use serde::Deserialize;
use shaketable_motion::profile::signal::{PsdTable, G};
use std::path::{Path, PathBuf};

/// Schema version this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// An error in a test file: file, line (when known), field and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecError {
    /// File name.
    pub file: String,
    /// 1-based line.
    pub line: Option<usize>,
    /// Field path.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl core::fmt::Display for SpecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}: {}: {}", self.file, self.field, self.message),
            None => write!(f, "{}: {}: {}", self.file, self.field, self.message),
        }
    }
}

impl std::error::Error for SpecError {}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    schema_version: u32,
    #[serde(default)]
    name: String,
    #[serde(default)]
    description: String,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    identification: IdentFile,
    #[serde(default)]
    levels: LevelsFile,
    random: Option<RandomFile>,
    sine: Option<SineFile>,
    replication: Option<TwrFile>,
    #[serde(default)]
    limit: Vec<LimitFile>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct IdentFile {
    frame: usize,
    band: [f64; 2],
    translation_psd_g2: f64,
    rotation_psd: f64,
    averages: usize,
    seed: u64,
}

impl Default for IdentFile {
    fn default() -> Self {
        Self {
            frame: 1024,
            band: [1.5, 80.0],
            translation_psd_g2: 1.25e-4,
            rotation_psd: 3.1e-3,
            averages: 40,
            seed: 11,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct LevelsFile {
    steps: Vec<[f64; 2]>,
    ramp_s: f64,
    abort_ramp_s: f64,
}

impl Default for LevelsFile {
    fn default() -> Self {
        Self {
            steps: vec![[-12.0, 4.0], [-6.0, 4.0], [-3.0, 4.0], [0.0, 60.0]],
            ramp_s: 0.5,
            abort_ramp_s: 1.0,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ToleranceFile {
    #[serde(default = "d3")]
    warning_db: f64,
    #[serde(default = "d6")]
    abort_db: f64,
    #[serde(default = "d01")]
    abort_lines_fraction: f64,
    #[serde(default = "d3")]
    rms_abort_db: f64,
}

fn d3() -> f64 {
    3.0
}
fn d6() -> f64 {
    6.0
}
fn d01() -> f64 {
    0.1
}

impl Default for ToleranceFile {
    fn default() -> Self {
        let t = Tolerance::default();
        Self {
            warning_db: t.warning_db,
            abort_db: t.abort_db,
            abort_lines_fraction: t.abort_lines_fraction,
            rms_abort_db: t.rms_abort_db,
        }
    }
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RandomFile {
    #[serde(default = "d_frame")]
    frame: usize,
    band: [f64; 2],
    #[serde(default = "d_avg")]
    averaging_frames: usize,
    #[serde(default = "d_gain")]
    equalisation_gain: f64,
    #[serde(default = "d_smooth")]
    smoothing_lines: usize,
    #[serde(default = "d_settle")]
    settle_frames: usize,
    #[serde(default = "d_seed")]
    seed: u64,
    #[serde(default)]
    tolerance: ToleranceFile,
    reference: Vec<RefFile>,
}

fn d_frame() -> usize {
    1024
}
fn d_avg() -> usize {
    8
}
fn d_gain() -> f64 {
    0.5
}
fn d_smooth() -> usize {
    2
}
fn d_settle() -> usize {
    10
}
fn d_seed() -> u64 {
    5
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RefFile {
    dof: String,
    /// Random: PSD breakpoints [[Hz, g²/Hz or (rad/s²)²/Hz]].
    psd: Option<Vec<[f64; 2]>>,
    /// Sine: constant amplitude, g (translations).
    amplitude_g: Option<f64>,
    /// Sine: constant amplitude, m/s² or rad/s².
    amplitude: Option<f64>,
    /// Sine: amplitude breakpoints [[Hz, g or rad/s²]].
    table: Option<Vec<[f64; 2]>>,
    #[serde(default)]
    phase_deg: f64,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SineFile {
    f_start: f64,
    f_end: f64,
    octaves_per_minute: f64,
    #[serde(default = "d1")]
    warning_db: f64,
    #[serde(default = "d3")]
    abort_db: f64,
    #[serde(default = "d05")]
    abort_after_s: f64,
    #[serde(default = "d01")]
    tracking_bandwidth: f64,
    #[serde(default = "d03")]
    compression: f64,
    #[serde(default = "d001")]
    update_s: f64,
    reference: Vec<RefFile>,
}

fn d1() -> f64 {
    1.0
}
fn d05() -> f64 {
    0.5
}
fn d03() -> f64 {
    0.3
}
fn d001() -> f64 {
    0.01
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TwrFile {
    file: String,
    #[serde(default = "d_g")]
    translation_unit: String,
    band: [f64; 2],
    #[serde(default = "d05")]
    taper_hz: f64,
    #[serde(default = "d08")]
    alpha: f64,
    #[serde(default = "d_it")]
    iterations: usize,
    #[serde(default = "d01")]
    target: f64,
    #[serde(default = "d1")]
    pre_s: f64,
    #[serde(default = "d2")]
    post_s: f64,
}

fn d_g() -> String {
    "g".into()
}
fn d08() -> f64 {
    0.8
}
fn d_it() -> usize {
    6
}
fn d2() -> f64 {
    2.0
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LimitFile {
    channel: usize,
    #[serde(default)]
    name: String,
    dof: String,
    /// Random: limit PSD [[Hz, g²/Hz]].
    psd: Option<Vec<[f64; 2]>>,
    /// Sine: limit amplitude [[Hz, g]].
    amplitude_g: Option<Vec<[f64; 2]>>,
    /// Simulation only: the specimen behind the channel, a resonator on `dof`.
    simulated_resonance: Option<ResonanceFile>,
}

#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ResonanceFile {
    frequency: f64,
    damping: f64,
}

/// What to run.
#[derive(Clone, Debug)]
pub enum TestKind {
    /// MIMO random.
    Random(RandomConfig),
    /// Sine sweep.
    Sine(SineConfig),
    /// Time-waveform replication of a record (already resampled to the loop rate).
    Replication {
        /// The iteration.
        config: TwrConfig,
        /// The reference record, m/s² and rad/s², at the loop rate.
        reference: Vec<[f64; 6]>,
        /// Where it came from.
        file: PathBuf,
    },
}

/// A parsed, validated test.
#[derive(Clone, Debug)]
pub struct TestSpec {
    /// Name for reports.
    pub name: String,
    /// Free text.
    pub description: String,
    /// The pre-test.
    pub identification: IdentConfig,
    /// The test.
    pub kind: TestKind,
    /// Specimens behind the limit channels (simulation).
    pub specimens: Vec<Specimen>,
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    /// Line of `key =` in section `section` (`""`: top level; `a.b`: a table; `[[x]]` #k).
    fn line(&self, section: &str, index: Option<usize>, key: &str) -> Option<usize> {
        let lines: Vec<&str> = self.text.lines().collect();
        let mut in_section = section.is_empty();
        let mut seen = 0usize;
        let mut header_line = None;
        for (i, l) in lines.iter().enumerate() {
            let t = l.trim();
            if t.starts_with('[') {
                let name = t.trim_matches(|c| c == '[' || c == ']').trim();
                let is_array = t.starts_with("[[");
                if name == section {
                    if is_array {
                        let hit = index.is_some_and(|k| k == seen);
                        seen += 1;
                        in_section = hit;
                    } else {
                        in_section = true;
                    }
                    if in_section {
                        header_line = Some(i + 1);
                    }
                } else {
                    in_section = false;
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
        header_line
    }

    fn err(
        &self,
        section: &str,
        index: Option<usize>,
        key: &str,
        message: impl Into<String>,
    ) -> SpecError {
        let field = match (section, index) {
            ("", _) => key.to_string(),
            (s, Some(k)) => format!("{s}[{k}].{key}"),
            (s, None) => format!("{s}.{key}"),
        };
        SpecError {
            file: self.file.to_string(),
            line: self.line(section, index, key),
            field,
            message: message.into(),
        }
    }
}

fn dof_index(name: &str) -> Option<usize> {
    DOF_NAMES.iter().position(|d| *d == name)
}

fn table(
    ctx: &Ctx,
    sec: &str,
    idx: Option<usize>,
    key: &str,
    pts: &[[f64; 2]],
    scale: f64,
) -> Result<PsdTable, SpecError> {
    if pts.len() < 2 {
        return Err(ctx.err(sec, idx, key, "needs at least two breakpoints [Hz, value]"));
    }
    let mut out = Vec::with_capacity(pts.len());
    let mut last = 0.0;
    for (i, p) in pts.iter().enumerate() {
        let [f, v] = *p;
        if !(f.is_finite() && v.is_finite() && f > 0.0 && v > 0.0) {
            return Err(ctx.err(
                sec,
                idx,
                key,
                format!(
                    "breakpoint {i} [{f}, {v}]: frequency and value must be finite and positive"
                ),
            ));
        }
        if f <= last {
            return Err(ctx.err(
                sec,
                idx,
                key,
                format!("breakpoint {i}: frequencies must increase ({f} Hz after {last} Hz)"),
            ));
        }
        last = f;
        out.push((f, v * scale));
    }
    Ok(PsdTable { points: out })
}

fn pos(ctx: &Ctx, sec: &str, key: &str, v: f64) -> Result<(), SpecError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ctx.err(
            sec,
            None,
            key,
            format!("is {v}, must be finite and positive"),
        ))
    }
}

fn band(ctx: &Ctx, sec: &str, b: [f64; 2], fs: f64) -> Result<(f64, f64), SpecError> {
    if !(b[0].is_finite() && b[1].is_finite() && b[0] > 0.0 && b[1] > b[0] && b[1] < 0.5 * fs) {
        return Err(ctx.err(
            sec,
            None,
            "band",
            format!(
                "[{}, {}] Hz: need 0 < low < high < {} Hz (half the loop rate)",
                b[0],
                b[1],
                0.5 * fs
            ),
        ));
    }
    Ok((b[0], b[1]))
}

/// A test's band: valid at `fs` ([`band`]) and inside the identified band `ident`.
fn test_band(
    ctx: &Ctx,
    sec: &str,
    b: [f64; 2],
    fs: f64,
    ident: (f64, f64),
) -> Result<(f64, f64), SpecError> {
    let b = band(ctx, sec, b, fs)?;
    if b.0 < ident.0 || b.1 > ident.1 {
        return Err(ctx.err(
            sec,
            None,
            "band",
            format!("{b:?} Hz reaches outside identification.band {ident:?} Hz"),
        ));
    }
    Ok(b)
}

fn frame(ctx: &Ctx, sec: &str, n: usize) -> Result<usize, SpecError> {
    if !(64..=65536).contains(&n) || !n.is_power_of_two() {
        return Err(ctx.err(
            sec,
            None,
            "frame",
            format!("is {n}, must be a power of two from 64 to 65536"),
        ));
    }
    Ok(n)
}

/// Parses and validates a test file's text; `file` names it in errors, `dir` resolves the
/// replication record, `fs` is the loop rate.
pub fn parse(text: &str, file: &str, dir: &Path, fs: f64) -> Result<TestSpec, SpecError> {
    let ctx = Ctx { file, text };
    let f: File = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| {
            text.get(..s.start)
                .map_or(1, |t| t.matches('\n').count() + 1)
        });
        SpecError {
            file: file.to_string(),
            line,
            field: "toml".into(),
            message: e.message().to_string(),
        }
    })?;
    if f.schema_version != SCHEMA_VERSION {
        return Err(ctx.err(
            "",
            None,
            "schema_version",
            format!(
                "is {}, this build reads schema_version = {SCHEMA_VERSION}",
                f.schema_version
            ),
        ));
    }
    let id = &f.identification;
    let ident = IdentConfig {
        frame: frame(&ctx, "identification", id.frame)?,
        band: band(&ctx, "identification", id.band, fs)?,
        level: {
            pos(
                &ctx,
                "identification",
                "translation_psd_g2",
                id.translation_psd_g2,
            )?;
            pos(&ctx, "identification", "rotation_psd", id.rotation_psd)?;
            let t = id.translation_psd_g2 * G * G;
            [t, t, t, id.rotation_psd, id.rotation_psd, id.rotation_psd]
        },
        averages: if id.averages >= 12 {
            id.averages
        } else {
            return Err(ctx.err(
                "identification",
                None,
                "averages",
                format!(
                    "is {}, at least 12 frames are needed for a 6×6 H1",
                    id.averages
                ),
            ));
        },
        seed: id.seed,
    };
    let lv = &f.levels;
    if lv.steps.is_empty() {
        return Err(ctx.err(
            "levels",
            None,
            "steps",
            "needs at least one [dB, seconds] step",
        ));
    }
    for (i, [db, s]) in lv.steps.iter().enumerate() {
        if !(db.is_finite() && *db <= 6.0 && *db >= -40.0 && s.is_finite() && *s > 0.0) {
            return Err(ctx.err(
                "levels",
                None,
                "steps",
                format!(
                    "step {i} [{db}, {s}]: level must be in [-40, +6] dB and the time positive"
                ),
            ));
        }
    }
    pos(&ctx, "levels", "ramp_s", lv.ramp_s)?;
    pos(&ctx, "levels", "abort_ramp_s", lv.abort_ramp_s)?;
    let schedule = Schedule {
        steps: lv
            .steps
            .iter()
            .map(|[db, s]| LevelStep {
                db: *db,
                duration: *s,
            })
            .collect(),
        ramp_s: lv.ramp_s,
        abort_ramp_s: lv.abort_ramp_s,
    };
    // Limits and specimens.
    let mut specimens = Vec::new();
    let mut rlimits = Vec::new();
    let mut slimits = Vec::new();
    for (i, l) in f.limit.iter().enumerate() {
        let dof = dof_index(&l.dof).filter(|d| *d < 3).ok_or_else(|| {
            ctx.err(
                "limit",
                Some(i),
                "dof",
                format!("\"{}\": a limit channel limits x, y or z", l.dof),
            )
        })?;
        if l.channel >= super::rig::MAX_CHANNELS {
            return Err(ctx.err(
                "limit",
                Some(i),
                "channel",
                format!(
                    "is {}, channels are 0…{}",
                    l.channel,
                    super::rig::MAX_CHANNELS - 1
                ),
            ));
        }
        let name = if l.name.is_empty() {
            format!("channel {}", l.channel)
        } else {
            l.name.clone()
        };
        match f.kind.as_str() {
            "random" => {
                let p = l.psd.as_ref().ok_or_else(|| {
                    ctx.err(
                        "limit",
                        Some(i),
                        "psd",
                        "a random test's limit needs psd = [[Hz, g²/Hz], …]",
                    )
                })?;
                rlimits.push(RandomLimit {
                    channel: l.channel,
                    name,
                    dof,
                    limit: table(&ctx, "limit", Some(i), "psd", p, G * G)?,
                });
            }
            "sine" => {
                let p = l.amplitude_g.as_ref().ok_or_else(|| {
                    ctx.err(
                        "limit",
                        Some(i),
                        "amplitude_g",
                        "a sine test's limit needs amplitude_g = [[Hz, g], …]",
                    )
                })?;
                slimits.push(SineLimit {
                    channel: l.channel,
                    name,
                    dof,
                    limit: table(&ctx, "limit", Some(i), "amplitude_g", p, G)?,
                });
            }
            _ => {
                return Err(ctx.err(
                    "limit",
                    Some(i),
                    "channel",
                    "response limits apply to random and sine tests",
                ))
            }
        }
        if let Some(r) = &l.simulated_resonance {
            if !(r.frequency > 0.0 && r.frequency < 0.5 * fs && r.damping > 0.0 && r.damping < 1.0)
            {
                return Err(ctx.err(
                    "limit",
                    Some(i),
                    "simulated_resonance",
                    "needs 0 < frequency < fs/2 and 0 < damping < 1",
                ));
            }
            if specimens.len() != l.channel {
                return Err(ctx.err(
                    "limit",
                    Some(i),
                    "channel",
                    "simulated channels must be numbered 0, 1, … in order",
                ));
            }
            specimens.push(Specimen {
                dof,
                frequency: r.frequency,
                damping: r.damping,
            });
        }
    }
    let kind = match f.kind.as_str() {
        "random" => {
            let r = f.random.as_ref().ok_or_else(|| {
                ctx.err(
                    "",
                    None,
                    "type",
                    "is \"random\" but there is no [random] section",
                )
            })?;
            let sec = "random";
            let mut reference: [Option<PsdTable>; 6] = Default::default();
            for (i, rf) in r.reference.iter().enumerate() {
                let d = dof_index(&rf.dof).ok_or_else(|| {
                    ctx.err(
                        "random.reference",
                        Some(i),
                        "dof",
                        format!("\"{}\" is not one of x, y, z, roll, pitch, yaw", rf.dof),
                    )
                })?;
                if reference[d].is_some() {
                    return Err(ctx.err(
                        "random.reference",
                        Some(i),
                        "dof",
                        format!("{} has a reference already", rf.dof),
                    ));
                }
                let p = rf.psd.as_ref().ok_or_else(|| {
                    ctx.err(
                        "random.reference",
                        Some(i),
                        "psd",
                        "needs psd = [[Hz, g²/Hz], …] ((rad/s²)²/Hz for rotations)",
                    )
                })?;
                reference[d] = Some(table(
                    &ctx,
                    "random.reference",
                    Some(i),
                    "psd",
                    p,
                    if d < 3 { G * G } else { 1.0 },
                )?);
            }
            if reference.iter().all(Option::is_none) {
                return Err(ctx.err(
                    sec,
                    None,
                    "reference",
                    "needs at least one [[random.reference]]",
                ));
            }
            let t = &r.tolerance;
            let tol = Tolerance {
                warning_db: t.warning_db,
                abort_db: t.abort_db,
                abort_lines_fraction: t.abort_lines_fraction,
                rms_abort_db: t.rms_abort_db,
            };
            if !(tol.warning_db > 0.0
                && tol.abort_db > tol.warning_db
                && tol.rms_abort_db > 0.0
                && (0.0..1.0).contains(&tol.abort_lines_fraction))
            {
                return Err(ctx.err("random.tolerance", None, "abort_db", "need 0 < warning_db < abort_db, rms_abort_db > 0, 0 ≤ abort_lines_fraction < 1"));
            }
            if !(r.equalisation_gain > 0.0 && r.equalisation_gain <= 1.0) {
                return Err(ctx.err(
                    sec,
                    None,
                    "equalisation_gain",
                    format!("is {}, must be in (0, 1]", r.equalisation_gain),
                ));
            }
            if r.averaging_frames == 0 {
                return Err(ctx.err(sec, None, "averaging_frames", "must be at least 1"));
            }
            let b = test_band(&ctx, sec, r.band, fs, ident.band)?;
            TestKind::Random(RandomConfig {
                frame: frame(&ctx, sec, r.frame)?,
                band: b,
                reference,
                tolerance: tol,
                averaging_frames: r.averaging_frames,
                gain: r.equalisation_gain,
                smoothing: r.smoothing_lines,
                settle_frames: r.settle_frames,
                limits: rlimits,
                schedule,
                seed: r.seed,
            })
        }
        "sine" => {
            let s = f.sine.as_ref().ok_or_else(|| {
                ctx.err(
                    "",
                    None,
                    "type",
                    "is \"sine\" but there is no [sine] section",
                )
            })?;
            let sec = "sine";
            pos(&ctx, sec, "f_start", s.f_start)?;
            pos(&ctx, sec, "f_end", s.f_end)?;
            pos(&ctx, sec, "octaves_per_minute", s.octaves_per_minute)?;
            let (lo, hi) = (s.f_start.min(s.f_end), s.f_start.max(s.f_end));
            if lo < ident.band.0 || hi > ident.band.1 {
                return Err(ctx.err(
                    sec,
                    None,
                    "f_end",
                    format!(
                        "the sweep {lo}–{hi} Hz reaches outside identification.band {:?} Hz",
                        ident.band
                    ),
                ));
            }
            let mut amplitude: [Option<PsdTable>; 6] = Default::default();
            let mut phase_deg = [0.0; 6];
            for (i, rf) in s.reference.iter().enumerate() {
                let sr = "sine.reference";
                let d = dof_index(&rf.dof).ok_or_else(|| {
                    ctx.err(
                        sr,
                        Some(i),
                        "dof",
                        format!("\"{}\" is not one of x, y, z, roll, pitch, yaw", rf.dof),
                    )
                })?;
                if amplitude[d].is_some() {
                    return Err(ctx.err(
                        sr,
                        Some(i),
                        "dof",
                        format!("{} has a reference already", rf.dof),
                    ));
                }
                let unit = if d < 3 { G } else { 1.0 };
                let t = match (rf.amplitude_g, rf.amplitude, &rf.table) {
                    (Some(a), None, None) if d < 3 => table(&ctx, sr, Some(i), "amplitude_g", &[[lo * 0.5, a], [hi * 2.0, a]], G)?,
                    (None, Some(a), None) => table(&ctx, sr, Some(i), "amplitude", &[[lo * 0.5, a], [hi * 2.0, a]], 1.0)?,
                    (None, None, Some(p)) => table(&ctx, sr, Some(i), "table", p, unit)?,
                    _ => return Err(ctx.err(sr, Some(i), "amplitude", "give exactly one of amplitude_g (translations), amplitude (m/s² or rad/s²) or table = [[Hz, g or rad/s²], …]")),
                };
                amplitude[d] = Some(t);
                phase_deg[d] = rf.phase_deg;
            }
            if amplitude.iter().all(Option::is_none) {
                return Err(ctx.err(
                    sec,
                    None,
                    "reference",
                    "needs at least one [[sine.reference]]",
                ));
            }
            if !(s.abort_db > s.warning_db && s.warning_db > 0.0) {
                return Err(ctx.err(sec, None, "abort_db", "need 0 < warning_db < abort_db"));
            }
            pos(&ctx, sec, "update_s", s.update_s)?;
            pos(&ctx, sec, "tracking_bandwidth", s.tracking_bandwidth)?;
            if !(s.compression > 0.0 && s.compression <= 1.0) {
                return Err(ctx.err(
                    sec,
                    None,
                    "compression",
                    format!("is {}, must be in (0, 1]", s.compression),
                ));
            }
            TestKind::Sine(SineConfig {
                f_start: s.f_start,
                f_end: s.f_end,
                octaves_per_minute: s.octaves_per_minute,
                amplitude,
                phase_deg,
                warning_db: s.warning_db,
                abort_db: s.abort_db,
                abort_after_s: s.abort_after_s.max(0.0),
                tracking_bandwidth: s.tracking_bandwidth,
                compression: s.compression,
                update_s: s.update_s,
                limits: slimits,
                schedule,
            })
        }
        "replication" => {
            let r = f.replication.as_ref().ok_or_else(|| {
                ctx.err(
                    "",
                    None,
                    "type",
                    "is \"replication\" but there is no [replication] section",
                )
            })?;
            let sec = "replication";
            let g = match r.translation_unit.as_str() {
                "g" => true,
                "m/s2" | "m/s²" => false,
                other => {
                    return Err(ctx.err(
                        sec,
                        None,
                        "translation_unit",
                        format!("\"{other}\": \"g\" or \"m/s2\""),
                    ))
                }
            };
            let b = test_band(&ctx, sec, r.band, fs, ident.band)?;
            if !(r.alpha > 0.0 && r.alpha <= 1.0) {
                return Err(ctx.err(
                    sec,
                    None,
                    "alpha",
                    format!("is {}, must be in (0, 1]", r.alpha),
                ));
            }
            if r.iterations == 0 || r.iterations > 50 {
                return Err(ctx.err(
                    sec,
                    None,
                    "iterations",
                    format!("is {}, must be 1…50", r.iterations),
                ));
            }
            pos(&ctx, sec, "target", r.target)?;
            let path = dir.join(&r.file);
            let reference =
                load_record(&path, g, fs).map_err(|e| ctx.err(sec, None, "file", e.to_string()))?;
            TestKind::Replication {
                config: TwrConfig {
                    band: b,
                    taper_hz: r.taper_hz.max(0.0),
                    alpha: r.alpha,
                    iterations: r.iterations,
                    target: r.target,
                    pre_s: r.pre_s.max(0.0),
                    post_s: r.post_s.max(0.0),
                },
                reference,
                file: path,
            }
        }
        other => {
            return Err(ctx.err(
                "",
                None,
                "type",
                format!("\"{other}\": random, sine or replication"),
            ))
        }
    };
    Ok(TestSpec {
        name: if f.name.is_empty() {
            file.to_string()
        } else {
            f.name
        },
        description: f.description,
        identification: ident,
        kind,
        specimens,
    })
}

/// Reads and parses a test file.
pub fn load(path: &Path, fs: f64) -> Result<TestSpec, SpecError> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| SpecError {
        file: name.clone(),
        line: None,
        field: "file".into(),
        message: e.to_string(),
    })?;
    parse(&text, &name, path.parent().unwrap_or(Path::new(".")), fs)
}

/// A recorded 6-DOF acceleration history resampled to `fs` (linear interpolation; the
/// replication band-limits it afterwards). Columns: time, then x y z (unit `translation`)
/// and roll pitch yaw (rad/s²). `#` lines are comments; the first other line is a header.
pub fn load_record(
    path: &Path,
    translation_in_g: bool,
    fs: f64,
) -> Result<Vec<[f64; 6]>, VibError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| VibError::config("twr.file", format!("{}: {e}", path.display())))?;
    parse_record(&text, &path.display().to_string(), translation_in_g, fs)
}

/// [`load_record`] on text; `name` names it in errors.
pub fn parse_record(
    text: &str,
    name: &str,
    translation_in_g: bool,
    fs: f64,
) -> Result<Vec<[f64; 6]>, VibError> {
    let mut t = Vec::new();
    let mut v: Vec<[f64; 6]> = Vec::new();
    let mut header = false;
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        if !header {
            header = true;
            if l.split(',')
                .next()
                .is_some_and(|c| c.trim().parse::<f64>().is_err())
            {
                continue;
            }
        }
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        if cols.len() != 7 {
            return Err(VibError::config(
                "twr.file",
                format!(
                    "{name}:{}: {} columns, expected 7 (time and six DOFs)",
                    i + 1,
                    cols.len()
                ),
            ));
        }
        let mut row = [0.0; 7];
        for (j, (c, r)) in cols.iter().zip(row.iter_mut()).enumerate() {
            *r = c
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    VibError::config(
                        "twr.file",
                        format!(
                            "{name}:{}: column {} is not a finite number: {c:?}",
                            i + 1,
                            j + 1
                        ),
                    )
                })?;
        }
        if let Some(&last) = t.last() {
            if row[0] <= last {
                return Err(VibError::config(
                    "twr.file",
                    format!("{name}:{}: time {} does not increase", i + 1, row[0]),
                ));
            }
        }
        t.push(row[0]);
        let k = if translation_in_g { G } else { 1.0 };
        v.push([row[1] * k, row[2] * k, row[3] * k, row[4], row[5], row[6]]);
    }
    if t.len() < 2 {
        return Err(VibError::config(
            "twr.file",
            format!("{name}: fewer than two samples"),
        ));
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let m = ((t1 - t0) * fs).floor() as usize + 1;
    let mut out = Vec::with_capacity(m);
    let mut j = 0;
    for i in 0..m {
        let ti = t0 + i as f64 / fs;
        while j + 2 < t.len() && t[j + 1] < ti {
            j += 1;
        }
        let (ta, tb) = (t[j], t[j + 1]);
        let a = ((ti - ta) / (tb - ta)).clamp(0.0, 1.0);
        out.push(core::array::from_fn(|d| {
            v[j][d] + a * (v[j + 1][d] - v[j][d])
        }));
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    const FS: f64 = 1000.0;

    fn dir() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/tests")
    }

    #[test]
    fn the_shipped_test_files_parse() {
        for f in ["random-6dof", "random-notch", "sine-6dof", "replicate-6dof"] {
            let p = dir().join(format!("{f}.toml"));
            let s = load(&p, FS).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(s.name, f);
        }
        let s = load(&dir().join("random-notch.toml"), FS).unwrap();
        assert_eq!(s.specimens.len(), 1);
        let TestKind::Random(r) = s.kind else {
            panic!("random")
        };
        assert_eq!(r.limits.len(), 1);
        // g²/Hz converted to (m/s²)²/Hz.
        let x = r.reference[0].as_ref().unwrap().at(10.0);
        assert!((x - 0.002 * G * G).abs() < 1e-12);
        let s = load(&dir().join("replicate-6dof.toml"), FS).unwrap();
        let TestKind::Replication { reference, .. } = s.kind else {
            panic!("replication")
        };
        assert_eq!(reference.len(), 9999);
    }

    fn parse_err(text: &str) -> SpecError {
        parse(text, "t.toml", Path::new("."), FS).unwrap_err()
    }

    const RANDOM: &str = "schema_version = 1\ntype = \"random\"\n[random]\nband = [3.0, 40.0]\n[[random.reference]]\ndof = \"x\"\npsd = [[3.0, 0.002], [40.0, 0.002]]\n";

    #[test]
    fn a_minimal_random_test_takes_the_defaults() {
        let s = parse(RANDOM, "t.toml", Path::new("."), FS).unwrap();
        let TestKind::Random(r) = s.kind else {
            panic!()
        };
        assert_eq!(r.frame, 1024);
        assert_eq!(r.tolerance, Tolerance::default());
        assert_eq!(r.schedule.steps.len(), 4);
        assert!(r.reference[1].is_none());
    }

    #[test]
    fn errors_name_the_field_and_line() {
        let e = parse_err(&RANDOM.replace("band = [3.0, 40.0]", "band = [40.0, 3.0]"));
        assert_eq!((e.field.as_str(), e.line), ("random.band", Some(4)), "{e}");
        let e = parse_err(&RANDOM.replace("dof = \"x\"", "dof = \"q\""));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("random.reference[0].dof", Some(6)),
            "{e}"
        );
        assert!(e.message.contains("\"q\""), "{e}");
        let e = parse_err(&RANDOM.replace("[3.0, 0.002], [40.0", "[30.0, 0.002], [4.0"));
        assert_eq!(e.field, "random.reference[0].psd", "{e}");
        assert!(e.message.contains("increase"), "{e}");
        let e = parse_err(&RANDOM.replace("schema_version = 1", "schema_version = 7"));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("schema_version", Some(1)),
            "{e}"
        );
        let e = parse_err(&format!("{RANDOM}bogus = 1\n"));
        assert!(e.message.contains("bogus"), "{e}");
        assert_eq!(e.line, Some(8), "{e}");
        let e = parse_err(&RANDOM.replace("type = \"random\"", "type = \"shock\""));
        assert_eq!(e.field, "type", "{e}");
        let e = parse_err(&RANDOM.replace("band = [3.0, 40.0]", "band = [3.0, 400.0]"));
        assert!(
            e.message.contains("half the loop rate") || e.message.contains("identification"),
            "{e}"
        );
        let e = parse_err(&format!("{RANDOM}[identification]\naverages = 3\n"));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("identification.averages", Some(9)),
            "{e}"
        );
        let e = parse_err(&format!("{RANDOM}[levels]\nsteps = [[-12.0, 0.0]]\n"));
        assert_eq!(e.field, "levels.steps", "{e}");
        let e = parse_err(&format!(
            "{RANDOM}[[limit]]\nchannel = 0\ndof = \"roll\"\npsd = [[1.0, 1.0], [2.0, 1.0]]\n"
        ));
        assert_eq!(
            (e.field.as_str(), e.line),
            ("limit[0].dof", Some(10)),
            "{e}"
        );
        let e = parse_err("schema_version = 1\ntype = \"sine\"\n");
        assert!(e.message.contains("[sine]"), "{e}");
        let e = parse_err("schema_version = 1\ntype = \"replication\"\n[replication]\nfile = \"missing.csv\"\nband = [2.0, 20.0]\n");
        assert_eq!(
            (e.field.as_str(), e.line),
            ("replication.file", Some(4)),
            "{e}"
        );
        assert!(
            e.to_string().starts_with("t.toml:4: replication.file: "),
            "{e}"
        );
    }

    #[test]
    fn records_are_checked_row_by_row() {
        let ok = "time,a,b,c,d,e,f\n0,1,0,0,0,0,0\n0.002,0,0,0,0,0,0\n";
        let r = parse_record(ok, "r.csv", true, 1000.0).unwrap();
        assert_eq!(r.len(), 3);
        assert!((r[0][0] - G).abs() < 1e-12 && (r[1][0] - 0.5 * G).abs() < 1e-12);
        let e = parse_record("time,a\n0,1\n", "r.csv", true, 1000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.csv:2") && e.contains("7"), "{e}");
        let e = parse_record(
            "0,1,0,0,0,0,0\n0.001,nan,0,0,0,0,0\n",
            "r.csv",
            true,
            1000.0,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("r.csv:2") && e.contains("column 2"), "{e}");
        let e = parse_record("0,1,0,0,0,0,0\n0,1,0,0,0,0,0\n", "r.csv", true, 1000.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not increase"), "{e}");
    }
}
