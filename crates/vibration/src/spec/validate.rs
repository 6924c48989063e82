//! One validator per section of the test file (identification, levels, limits and their
//! specimens, random with its tolerance, sine with its abort limits, replication), each
//! turning its part of the schema into the controller's configuration or a [`SpecError`]
//! that names the field, its line and its value.

use super::error::{Problem, SpecError};
use super::file::{File, PairFile, RandomFile};
use super::file::{
    IdentFile, LevelsFile, LimitFile, RefFile, ResonanceFile, SineFile, ToleranceFile, TwrFile,
};
use super::record::{load_record, load_record_columns, ALL_DOFS};
use super::TestKind;
use crate::frf::IdentConfig;
use crate::levels::{LevelStep, Schedule};
use crate::random::{DriveShaping, RandomConfig, RandomLimit};
use crate::rig::{Specimen, MAX_CHANNELS};
use crate::sdm::{self, Breakpoints, PairReference, PairTolerance, ReferenceMatrix};
use crate::sine::{SineConfig, SineLimit};
use crate::twr::TwrConfig;
use crate::{Tolerance, DOF_NAMES};
use shaketable_motion::profile::signal::{PsdTable, G};
use std::path::{Path, PathBuf};

/// The schema version this build reads.
const SCHEMA_VERSION: u32 = 1;

/// Fewest identification averages: the frames a 6×6 H1 needs.
const MIN_AVERAGES: usize = crate::frf::MIN_FRAMES;
/// Most identification averages (the pre-test's length grows with them).
const MAX_AVERAGES: usize = 10_000;
/// Longest test at its levels (the level steps together, a sweep), s.
pub(crate) const MAX_TEST_S: f64 = 3600.0;
/// Most frames a random test averages or lets settle.
const MAX_FRAMES: usize = 1000;
/// Longest quiet lead-in and run-out of a replication, s.
const MAX_PRE_POST_S: f64 = 60.0;

/// Where a field is: `section` (`""`: top level; `a.b`: a table; `[[x]]`: the `index`-th),
/// its `key`, and `item` for an element of an array value (`psd[2]`).
#[derive(Clone, Copy)]
pub(super) struct At<'a> {
    section: &'a str,
    index: Option<usize>,
    key: &'a str,
    item: Option<usize>,
}

/// A field of a table (or the top level, `section` = `""`).
pub(super) fn at<'a>(section: &'a str, key: &'a str) -> At<'a> {
    At {
        section,
        index: None,
        key,
        item: None,
    }
}

/// A field of the `index`-th `[[section]]`.
pub(super) fn at_nth<'a>(section: &'a str, index: usize, key: &'a str) -> At<'a> {
    At {
        section,
        index: Some(index),
        key,
        item: None,
    }
}

impl At<'_> {
    /// Element `i` of the field's array.
    fn item(self, i: usize) -> Self {
        Self {
            item: Some(i),
            ..self
        }
    }

    fn path(&self) -> String {
        let mut p = match (self.section, self.index) {
            ("", _) => self.key.to_string(),
            (s, Some(k)) => format!("{s}[{k}].{}", self.key),
            (s, None) => format!("{s}.{}", self.key),
        };
        if let Some(i) = self.item {
            p.push_str(&format!("[{i}]"));
        }
        p
    }
}

/// The text being validated, to find the line of a field.
pub(super) struct Ctx<'a> {
    pub(super) file: &'a str,
    pub(super) text: &'a str,
}

impl Ctx<'_> {
    /// Line of `key =` in section `section` (`""`: top level; `a.b`: a table; `[[x]]` #k);
    /// the section's header when the key is not written (a default or a missing key).
    pub(super) fn line(&self, section: &str, index: Option<usize>, key: &str) -> Option<usize> {
        let mut in_section = section.is_empty();
        let mut seen = 0usize;
        let mut header_line = None;
        for (i, l) in self.text.lines().enumerate() {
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

    /// The error at `at` with the value found (`None`: missing).
    pub(super) fn err(&self, at: At<'_>, value: Option<String>, problem: Problem) -> SpecError {
        SpecError {
            file: PathBuf::from(self.file),
            line: self.line(at.section, at.index, at.key),
            field: at.path(),
            value,
            problem,
        }
    }

    /// The error at `at` with the value `v` found.
    fn bad(&self, at: At<'_>, v: impl core::fmt::Display, problem: Problem) -> SpecError {
        self.err(at, Some(v.to_string()), problem)
    }
}

/// `[a, b]` as the file writes a pair.
fn pair(p: [f64; 2]) -> String {
    format!("[{}, {}]", p[0], p[1])
}

/// A string value as the file writes it.
fn quoted(s: &str) -> String {
    format!("{s:?}")
}

fn dof_index(name: &str) -> Option<usize> {
    DOF_NAMES.iter().position(|d| *d == name)
}

/// Breakpoints [[Hz, value]] → a table in SI (`scale` converts the value's unit).
fn table(ctx: &Ctx, at: At, pts: &[[f64; 2]], scale: f64) -> Result<PsdTable, SpecError> {
    table_max(ctx, at, pts, scale, (f64::MAX, ""))
}

/// [`table`] with every value at most `max.0` (in the file's unit `max.1`).
fn table_max(
    ctx: &Ctx,
    at: At,
    pts: &[[f64; 2]],
    scale: f64,
    max: (f64, &'static str),
) -> Result<PsdTable, SpecError> {
    if pts.len() < 2 {
        return Err(ctx.err(
            at,
            None,
            Problem::Needs("at least two breakpoints [Hz, value]"),
        ));
    }
    let mut out = Vec::with_capacity(pts.len());
    let mut last = 0.0;
    for (i, p) in pts.iter().enumerate() {
        let [f, v] = *p;
        if !(f.is_finite() && v.is_finite() && f > 0.0 && v > 0.0) {
            return Err(ctx.bad(at.item(i), pair(*p), Problem::Breakpoint));
        }
        if v > max.0 {
            return Err(ctx.bad(
                at.item(i),
                pair(*p),
                Problem::Within {
                    low: 0.0,
                    low_open: true,
                    high: max.0,
                    unit: max.1,
                },
            ));
        }
        if f <= last {
            return Err(ctx.bad(
                at.item(i),
                pair(*p),
                Problem::NotIncreasing {
                    frequency: f,
                    after: last,
                },
            ));
        }
        last = f;
        out.push((f, v * scale));
    }
    Ok(PsdTable { points: out })
}

/// In `low…high` (`low` excluded when `low_open`).
fn within(
    ctx: &Ctx,
    at: At,
    v: f64,
    (low, low_open, high, unit): (f64, bool, f64, &'static str),
) -> Result<f64, SpecError> {
    let above = if low_open { v > low } else { v >= low };
    if above && v <= high {
        Ok(v)
    } else {
        Err(ctx.bad(
            at,
            v,
            Problem::Within {
                low,
                low_open,
                high,
                unit,
            },
        ))
    }
}

/// Largest abort limit of a test's spectrum or sine amplitude, dB: past it the abort no
/// longer protects the specimen (a factor 4 in amplitude).
pub(super) const MAX_ABORT_DB: f64 = 12.0;
/// Largest RMS abort limit of a random test, dB.
pub(super) const MAX_RMS_ABORT_DB: f64 = 6.0;
/// Longest abort ramp, s: the drive is down within it once a limit is exceeded.
pub(super) const MAX_ABORT_RAMP_S: f64 = 10.0;
/// Longest level ramp between schedule steps, s.
pub(super) const MAX_RAMP_S: f64 = 60.0;
/// Longest a sine test's abort limit may be exceeded before the abort, s.
pub(super) const MAX_ABORT_AFTER_S: f64 = 10.0;
/// Largest translational reference PSD, g²/Hz (and identification level).
pub(super) const MAX_PSD_G2: f64 = 1.0;
/// Largest rotational reference PSD, (rad/s²)²/Hz.
pub(super) const MAX_PSD_ROT: f64 = 100.0;
/// Largest translational sine amplitude, g.
pub(super) const MAX_SINE_G: f64 = 5.0;
/// Largest rotational sine amplitude, rad/s².
pub(super) const MAX_SINE_ROT: f64 = 50.0;

fn positive(ctx: &Ctx, at: At, v: f64) -> Result<f64, SpecError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(ctx.bad(at, v, Problem::NotPositive))
    }
}

/// In (0, 1].
fn fraction(ctx: &Ctx, at: At, v: f64) -> Result<f64, SpecError> {
    if v > 0.0 && v <= 1.0 {
        Ok(v)
    } else {
        Err(ctx.bad(at, v, Problem::NotFraction))
    }
}

/// A band `[low, high]` usable at the loop rate `fs`.
fn band(ctx: &Ctx, at: At, b: [f64; 2], fs: f64) -> Result<(f64, f64), SpecError> {
    if !(b[0].is_finite() && b[1].is_finite() && b[0] > 0.0 && b[1] > b[0] && b[1] < 0.5 * fs) {
        return Err(ctx.bad(at, pair(b), Problem::Band { nyquist: 0.5 * fs }));
    }
    Ok((b[0], b[1]))
}

/// A test's band: valid at `fs` ([`band`]) and inside the identified band `ident`.
fn test_band(
    ctx: &Ctx,
    at: At,
    b: [f64; 2],
    fs: f64,
    ident: (f64, f64),
) -> Result<(f64, f64), SpecError> {
    let r = band(ctx, at, b, fs)?;
    if r.0 < ident.0 || r.1 > ident.1 {
        return Err(ctx.bad(
            at,
            pair(b),
            Problem::OutsideIdentification {
                identification: ident,
            },
        ));
    }
    Ok(r)
}

fn frame(ctx: &Ctx, at: At, n: usize) -> Result<usize, SpecError> {
    const MIN: usize = 64;
    const MAX: usize = 65536;
    if !(MIN..=MAX).contains(&n) || !n.is_power_of_two() {
        return Err(ctx.bad(at, n, Problem::Frame { min: MIN, max: MAX }));
    }
    Ok(n)
}

/// The top level: the schema version.
pub(super) fn schema(ctx: &Ctx, f: &File) -> Result<(), SpecError> {
    if f.schema_version != SCHEMA_VERSION {
        return Err(ctx.bad(
            at("", "schema_version"),
            f.schema_version,
            Problem::SchemaVersion {
                reads: SCHEMA_VERSION,
            },
        ));
    }
    Ok(())
}

/// `[identification]`: the pre-test.
pub(super) fn identification(ctx: &Ctx, id: &IdentFile, fs: f64) -> Result<IdentConfig, SpecError> {
    const S: &str = "identification";
    let frame = frame(ctx, at(S, "frame"), id.frame)?;
    let band = band(ctx, at(S, "band"), id.band, fs)?;
    let t = within(
        ctx,
        at(S, "translation_psd_g2"),
        id.translation_psd_g2,
        (0.0, true, MAX_PSD_G2, "g²/Hz"),
    )? * G
        * G;
    let r = within(
        ctx,
        at(S, "rotation_psd"),
        id.rotation_psd,
        (0.0, true, MAX_PSD_ROT, "(rad/s²)²/Hz"),
    )?;
    if id.averages < MIN_AVERAGES {
        return Err(ctx.bad(
            at(S, "averages"),
            id.averages,
            Problem::Averages { min: MIN_AVERAGES },
        ));
    }
    if id.averages > MAX_AVERAGES {
        return Err(ctx.bad(
            at(S, "averages"),
            id.averages,
            Problem::Count {
                min: MIN_AVERAGES,
                max: MAX_AVERAGES,
            },
        ));
    }
    Ok(IdentConfig {
        frame,
        band,
        level: [t, t, t, r, r, r],
        averages: id.averages,
        seed: id.seed,
    })
}

/// `[levels]`: the schedule of level steps and ramps.
pub(super) fn schedule(ctx: &Ctx, lv: &LevelsFile) -> Result<Schedule, SpecError> {
    const S: &str = "levels";
    if lv.steps.is_empty() {
        return Err(ctx.err(
            at(S, "steps"),
            None,
            Problem::Needs("at least one [dB, seconds] step"),
        ));
    }
    let mut total = 0.0;
    for (i, p @ [db, s]) in lv.steps.iter().enumerate() {
        if !(db.is_finite() && *db <= 6.0 && *db >= -40.0 && s.is_finite() && *s > 0.0) {
            return Err(ctx.bad(at(S, "steps").item(i), pair(*p), Problem::LevelStep));
        }
        total += s;
        if !(total <= MAX_TEST_S) {
            return Err(ctx.bad(
                at(S, "steps").item(i),
                pair(*p),
                Problem::AtMost {
                    max_s: MAX_TEST_S,
                    what: "the level steps together",
                },
            ));
        }
    }
    Ok(Schedule {
        steps: lv
            .steps
            .iter()
            .map(|[db, s]| LevelStep {
                db: *db,
                duration: *s,
            })
            .collect(),
        ramp_s: within(
            ctx,
            at(S, "ramp_s"),
            lv.ramp_s,
            (0.0, true, MAX_RAMP_S, "s"),
        )?,
        abort_ramp_s: within(
            ctx,
            at(S, "abort_ramp_s"),
            lv.abort_ramp_s,
            (0.0, true, MAX_ABORT_RAMP_S, "s"),
        )?,
    })
}

/// The response limits of the test and the specimens simulated behind them.
#[derive(Default)]
pub(super) struct Limits {
    pub(super) random: Vec<RandomLimit>,
    pub(super) sine: Vec<SineLimit>,
    pub(super) specimens: Vec<Specimen>,
}

/// `[[limit]]`: response-limit channels of a `kind` test (random or sine), and their
/// simulated specimens.
pub(super) fn limits(
    ctx: &Ctx,
    limits: &[LimitFile],
    kind: &str,
    fs: f64,
) -> Result<Limits, SpecError> {
    const S: &str = "limit";
    let mut out = Limits::default();
    for (i, l) in limits.iter().enumerate() {
        let dof = dof_index(&l.dof)
            .filter(|d| *d < 3)
            .ok_or_else(|| ctx.bad(at_nth(S, i, "dof"), quoted(&l.dof), Problem::LimitDof))?;
        if l.channel >= MAX_CHANNELS {
            return Err(ctx.bad(
                at_nth(S, i, "channel"),
                l.channel,
                Problem::Channel {
                    max: MAX_CHANNELS - 1,
                },
            ));
        }
        let name = if l.name.is_empty() {
            format!("channel {}", l.channel)
        } else {
            l.name.clone()
        };
        match kind {
            "random" => {
                let p = l.psd.as_ref().ok_or_else(|| {
                    ctx.err(
                        at_nth(S, i, "psd"),
                        None,
                        Problem::Needs("psd = [[Hz, g²/Hz], …] in a random test's limit"),
                    )
                })?;
                out.random.push(RandomLimit {
                    channel: l.channel,
                    name,
                    dof,
                    limit: table(ctx, at_nth(S, i, "psd"), p, G * G)?,
                });
            }
            "sine" => {
                let p = l.amplitude_g.as_ref().ok_or_else(|| {
                    ctx.err(
                        at_nth(S, i, "amplitude_g"),
                        None,
                        Problem::Needs("amplitude_g = [[Hz, g], …] in a sine test's limit"),
                    )
                })?;
                out.sine.push(SineLimit {
                    channel: l.channel,
                    name,
                    dof,
                    limit: table(ctx, at_nth(S, i, "amplitude_g"), p, G)?,
                });
            }
            _ => {
                return Err(ctx.bad(
                    at_nth(S, i, "channel"),
                    l.channel,
                    Problem::LimitsNotApplicable,
                ))
            }
        }
        if let Some(r) = &l.simulated_resonance {
            let s = specimen(ctx, i, l.channel, dof, r, out.specimens.len(), fs)?;
            out.specimens.push(s);
        }
    }
    Ok(out)
}

/// `simulated_resonance` of the `i`-th limit: the specimen simulated behind `channel`, the
/// `next`-th one (simulated channels are numbered in order).
fn specimen(
    ctx: &Ctx,
    i: usize,
    channel: usize,
    dof: usize,
    r: &ResonanceFile,
    next: usize,
    fs: f64,
) -> Result<Specimen, SpecError> {
    const S: &str = "limit";
    if !(r.frequency > 0.0 && r.frequency < 0.5 * fs && r.damping > 0.0 && r.damping < 1.0) {
        return Err(ctx.bad(
            at_nth(S, i, "simulated_resonance"),
            format!("{{ frequency = {}, damping = {} }}", r.frequency, r.damping),
            Problem::Resonance { nyquist: 0.5 * fs },
        ));
    }
    if channel != next {
        return Err(ctx.bad(at_nth(S, i, "channel"), channel, Problem::ChannelOrder));
    }
    Ok(Specimen {
        dof,
        frequency: r.frequency,
        damping: r.damping,
    })
}

/// The DOF of the `i`-th `[[section]]` reference, once per DOF.
fn reference_dof<T>(
    ctx: &Ctx,
    section: &str,
    i: usize,
    rf: &RefFile,
    taken: &[Option<T>; 6],
) -> Result<usize, SpecError> {
    let at = at_nth(section, i, "dof");
    let d = dof_index(&rf.dof).ok_or_else(|| ctx.bad(at, quoted(&rf.dof), Problem::UnknownDof))?;
    if taken.get(d).is_some_and(Option::is_some) {
        return Err(ctx.bad(at, quoted(&rf.dof), Problem::DuplicateDof));
    }
    Ok(d)
}

/// The section `type` names, or the error that it is missing.
fn section<'f, T>(ctx: &Ctx, s: Option<&'f T>, kind: &'static str) -> Result<&'f T, SpecError> {
    s.ok_or_else(|| ctx.bad(at("", "type"), quoted(kind), Problem::NoSection(kind)))
}

/// `type`: the test, from its section.
pub(super) fn kind(
    ctx: &Ctx,
    f: &File,
    ident: &IdentConfig,
    schedule: Schedule,
    limits: Limits,
    dir: &Path,
    fs: f64,
) -> Result<TestKind, SpecError> {
    match f.kind.as_str() {
        "random" => Ok(TestKind::Random(random(
            ctx,
            section(ctx, f.random.as_ref(), "random")?,
            ident,
            schedule,
            limits.random,
            dir,
            fs,
        )?)),
        "sine" => Ok(TestKind::Sine(sine(
            ctx,
            section(ctx, f.sine.as_ref(), "sine")?,
            ident,
            schedule,
            limits.sine,
        )?)),
        "replication" => replication(
            ctx,
            section(ctx, f.replication.as_ref(), "replication")?,
            ident,
            dir,
            fs,
        ),
        other => Err(ctx.bad(at("", "type"), quoted(other), Problem::UnknownKind)),
    }
}

/// `[random]` with its `[[random.reference]]` and `[random.tolerance]`.
fn random(
    ctx: &Ctx,
    r: &RandomFile,
    ident: &IdentConfig,
    schedule: Schedule,
    limits: Vec<RandomLimit>,
    dir: &Path,
    fs: f64,
) -> Result<RandomConfig, SpecError> {
    const S: &str = "random";
    const SR: &str = "random.reference";
    let mut reference: [Option<PsdTable>; 6] = Default::default();
    let n = frame(ctx, at(S, "frame"), r.frame)?;
    let band = test_band(ctx, at(S, "band"), r.band, fs, ident.band)?;
    // The control lines, as the controller takes them.
    let df = fs / n as f64;
    let (k0, k1) = (
        (band.0 / df).ceil() as usize,
        ((band.1 / df).floor() as usize).min(n / 2 - 1),
    );
    // The same count the random controller makes (`random.rs`), here where the file can
    // still be refused before identification moves the table.
    const MIN_LINES: usize = 5;
    let lines = (k1 + 1).saturating_sub(k0);
    if lines < MIN_LINES {
        return Err(ctx.bad(
            at(S, "band"),
            pair(r.band),
            Problem::TooFewLines {
                lines,
                min: MIN_LINES,
                resolution: df,
                frame: n,
            },
        ));
    }
    let mut measured = None;
    if let Some(file) = &r.reference_record {
        measured = Some(measured_reference(ctx, r, file, n, (k0, k1), dir, fs)?);
    }
    for (i, rf) in r.reference.iter().enumerate() {
        let d = reference_dof(ctx, SR, i, rf, &reference)?;
        let p = rf.psd.as_ref().ok_or_else(|| {
            ctx.err(
                at_nth(SR, i, "psd"),
                None,
                Problem::Needs("psd = [[Hz, g²/Hz], …] ((rad/s²)²/Hz for rotations)"),
            )
        })?;
        let unit = if d < 3 { G * G } else { 1.0 };
        let max = if d < 3 {
            (MAX_PSD_G2, "g²/Hz")
        } else {
            (MAX_PSD_ROT, "(rad/s²)²/Hz")
        };
        reference[d] = Some(table_max(ctx, at_nth(SR, i, "psd"), p, unit, max)?);
    }
    let mut pairs = pairs(ctx, &r.pair, &reference)?;
    if let Some(m) = measured {
        reference = m.psd;
        pairs = m.pairs;
    }
    if reference.iter().all(Option::is_none) {
        return Err(ctx.err(
            at(S, "reference"),
            None,
            Problem::Needs("at least one [[random.reference]]"),
        ));
    }
    let tolerance = tolerance(ctx, &r.tolerance)?;
    let gain = fraction(ctx, at(S, "equalisation_gain"), r.equalisation_gain)?;
    if r.averaging_frames == 0 || r.averaging_frames > MAX_FRAMES {
        return Err(ctx.bad(
            at(S, "averaging_frames"),
            r.averaging_frames,
            Problem::Count {
                min: 1,
                max: MAX_FRAMES,
            },
        ));
    }
    if r.settle_frames > MAX_FRAMES {
        return Err(ctx.bad(
            at(S, "settle_frames"),
            r.settle_frames,
            Problem::Count {
                min: 0,
                max: MAX_FRAMES,
            },
        ));
    }
    let active: [bool; 6] = core::array::from_fn(|d| reference[d].is_some());
    if k1 >= k0 {
        sdm::check_psd(&pairs, &active, (k0..=k1).map(|k| k as f64 * df)).map_err(|e| {
            let p = pairs.get(e.pair);
            let earlier = pairs
                .iter()
                .take(e.pair)
                .map(PairReference::name)
                .collect::<Vec<_>>()
                .join(", ");
            let value = p.map(|p| {
                let (g2, ph) = p.at(e.frequency);
                format!(
                    "{:.4} at {:.3} Hz (phase {:.1}°)",
                    g2,
                    e.frequency,
                    ph.to_degrees()
                )
            });
            ctx.err(
                at_nth("random.pair", e.pair, "coherence"),
                value,
                Problem::NotPsd {
                    pair: sdm::pair_name(e.a, e.b),
                    earlier,
                    frequency: e.frequency,
                    eigenvalue: e.eigenvalue,
                },
            )
        })?;
    }
    let matrix = ReferenceMatrix {
        pairs,
        tolerance: pair_tolerance(ctx, &r.tolerance)?,
        gain: fraction(
            ctx,
            at(S, "cross_equalisation_gain"),
            r.cross_equalisation_gain,
        )?,
    };
    let shaping = DriveShaping {
        clip_sigma: match r.clip_sigma {
            Some(v) => Some(within(
                ctx,
                at(S, "clip_sigma"),
                v,
                (MIN_CLIP_SIGMA, false, MAX_CLIP_SIGMA, "standard deviations"),
            )?),
            None => None,
        },
        kurtosis: match r.kurtosis {
            Some(v) => Some(within(
                ctx,
                at(S, "kurtosis"),
                v,
                (3.0, false, MAX_KURTOSIS, ""),
            )?),
            None => None,
        },
    };
    Ok(RandomConfig {
        frame: n,
        band,
        reference,
        tolerance,
        averaging_frames: r.averaging_frames,
        gain,
        smoothing: r.smoothing_lines,
        settle_frames: r.settle_frames,
        limits,
        schedule,
        seed: r.seed,
        matrix,
        shaping,
    })
}

/// Smallest drive clip, standard deviations: below it the clipped drive no longer has the
/// PSD the equaliser asks for (clipping at 2.5σ removes 1.2 % of the samples' tails).
pub(super) const MIN_CLIP_SIGMA: f64 = 2.5;
/// Largest drive clip, standard deviations.
pub(super) const MAX_CLIP_SIGMA: f64 = 10.0;
/// Largest target kurtosis (3: Gaussian).
pub(super) const MAX_KURTOSIS: f64 = 8.0;
/// Fewest frames of a measured reference record (ν ≈ 23 per PSD line).
pub(super) const MIN_RECORD_FRAMES: usize = 12;

/// `[[random.pair]]`: coherence and phase per DOF pair.
fn pairs(
    ctx: &Ctx,
    pf: &[PairFile],
    reference: &[Option<PsdTable>; 6],
) -> Result<Vec<PairReference>, SpecError> {
    const SP: &str = "random.pair";
    let mut out: Vec<PairReference> = Vec::new();
    for (i, p) in pf.iter().enumerate() {
        let at_d = at_nth(SP, i, "dofs");
        let shown = format!("{:?}", p.dofs);
        let (a, b) = match p.dofs.as_slice() {
            [x, y] => match (dof_index(x), dof_index(y)) {
                (Some(a), Some(b))
                    if a != b
                        && reference.get(a).is_some_and(Option::is_some)
                        && reference.get(b).is_some_and(Option::is_some) =>
                {
                    (a, b)
                }
                _ => return Err(ctx.bad(at_d, shown, Problem::PairDofs)),
            },
            _ => return Err(ctx.bad(at_d, shown, Problem::PairDofs)),
        };
        if out
            .iter()
            .any(|q| (q.a.min(q.b), q.a.max(q.b)) == (a.min(b), a.max(b)))
        {
            return Err(ctx.bad(at_d, shown, Problem::DuplicatePair));
        }
        let coherence = linear_table(
            ctx,
            at_nth(SP, i, "coherence"),
            &p.coherence,
            (0.0, 1.0, ""),
        )?;
        let phase_deg = match (&p.phase_deg, &p.phase) {
            (Some(v), None) => {
                within(
                    ctx,
                    at_nth(SP, i, "phase_deg"),
                    *v,
                    (-180.0, false, 180.0, "°"),
                )?;
                Breakpoints {
                    points: vec![(1.0, *v)],
                }
            }
            (None, Some(t)) => linear_table(ctx, at_nth(SP, i, "phase"), t, (-180.0, 180.0, "°"))?,
            (None, None) => Breakpoints {
                points: vec![(1.0, 0.0)],
            },
            (Some(_), Some(_)) => {
                return Err(ctx.err(
                    at_nth(SP, i, "phase"),
                    None,
                    Problem::Needs("one of phase_deg or phase, not both"),
                ))
            }
        };
        out.push(PairReference {
            a,
            b,
            coherence,
            phase_deg,
        });
    }
    Ok(out)
}

/// Breakpoints [[Hz, value]] with increasing positive frequencies and values in
/// `low…high` (both included), interpolated linearly.
fn linear_table(
    ctx: &Ctx,
    at: At,
    pts: &[[f64; 2]],
    (low, high, unit): (f64, f64, &'static str),
) -> Result<Breakpoints, SpecError> {
    if pts.is_empty() {
        return Err(ctx.err(
            at,
            None,
            Problem::Needs("at least one breakpoint [Hz, value]"),
        ));
    }
    let mut last = 0.0;
    let mut out = Vec::with_capacity(pts.len());
    for (i, p) in pts.iter().enumerate() {
        let [f, v] = *p;
        if !(f.is_finite() && f > 0.0 && v.is_finite()) {
            return Err(ctx.bad(at.item(i), pair(*p), Problem::Breakpoint));
        }
        if !(low..=high).contains(&v) {
            return Err(ctx.bad(
                at.item(i),
                pair(*p),
                Problem::Within {
                    low,
                    low_open: false,
                    high,
                    unit,
                },
            ));
        }
        if f <= last {
            return Err(ctx.bad(
                at.item(i),
                pair(*p),
                Problem::NotIncreasing {
                    frequency: f,
                    after: last,
                },
            ));
        }
        last = f;
        out.push((f, v));
    }
    Ok(Breakpoints { points: out })
}

/// The coherence and phase tolerances of `[random.tolerance]`.
fn pair_tolerance(ctx: &Ctx, t: &ToleranceFile) -> Result<PairTolerance, SpecError> {
    const T: &str = "random.tolerance";
    let cw = within(
        ctx,
        at(T, "coherence_warning"),
        t.coherence_warning,
        (0.0, true, 1.0, ""),
    )?;
    let ca = within(
        ctx,
        at(T, "coherence_abort"),
        t.coherence_abort,
        (cw, true, 1.0, "(above coherence_warning)"),
    )?;
    let pw = within(
        ctx,
        at(T, "phase_warning_deg"),
        t.phase_warning_deg,
        (0.0, true, 180.0, "°"),
    )?;
    let pa = within(
        ctx,
        at(T, "phase_abort_deg"),
        t.phase_abort_deg,
        (pw, true, 180.0, "° (above phase_warning_deg)"),
    )?;
    Ok(PairTolerance {
        coherence_warning: cw,
        coherence_abort: ca,
        phase_warning_deg: pw,
        phase_abort_deg: pa,
    })
}

/// `reference_record`: the reference SDM measured from a six-channel record by Welch's
/// method at the test's frame (Hann, 50 % overlap) on the control lines k0…k1.
fn measured_reference(
    ctx: &Ctx,
    r: &RandomFile,
    file: &str,
    n: usize,
    lines: (usize, usize),
    dir: &Path,
    fs: f64,
) -> Result<sdm::MeasuredSdm, SpecError> {
    const S: &str = "random";
    if !r.reference.is_empty() || !r.pair.is_empty() {
        return Err(ctx.bad(
            at(S, "reference_record"),
            quoted(file),
            Problem::Needs("no [[random.reference]] or [[random.pair]] beside it (the record gives every PSD and pair)"),
        ));
    }
    let g = match r.record_translation_unit.as_str() {
        "g" => true,
        "m/s2" | "m/s²" => false,
        other => {
            return Err(ctx.bad(
                at(S, "record_translation_unit"),
                quoted(other),
                Problem::TranslationUnit,
            ))
        }
    };
    let path = dir.join(file);
    let rec = load_record(&path, g, fs)
        .map_err(|e| ctx.bad(at(S, "reference_record"), quoted(file), e.into()))?;
    let frames = if rec.len() >= n {
        (rec.len() - n) / (n / 2) + 1
    } else {
        0
    };
    let m = sdm::measured_sdm(&rec, n, fs, lines, MIN_RECORD_FRAMES).ok_or_else(|| {
        ctx.bad(
            at(S, "reference_record"),
            quoted(file),
            Problem::RecordFrames {
                frames,
                min: MIN_RECORD_FRAMES,
                frame: n,
            },
        )
    })?;
    // A measured PSD above the test file's bounds is refused as a written one would be.
    for (d, p) in m.psd.iter().enumerate() {
        let (max, unit, scale) = if d < 3 {
            (MAX_PSD_G2, "g²/Hz", G * G)
        } else {
            (MAX_PSD_ROT, "(rad/s²)²/Hz", 1.0)
        };
        if let Some(t) = p {
            if let Some((f, v)) = t.points.iter().find(|(_, v)| *v / scale > max) {
                return Err(ctx.bad(
                    at(S, "reference_record"),
                    format!("{} at {f:.3} Hz in {}", v / scale, DOF_NAMES[d]),
                    Problem::Within {
                        low: 0.0,
                        low_open: true,
                        high: max,
                        unit,
                    },
                ));
            }
        }
    }
    Ok(m)
}

/// `[random.tolerance]`: the warning and abort limits of a random test.
fn tolerance(ctx: &Ctx, t: &ToleranceFile) -> Result<Tolerance, SpecError> {
    let tol = Tolerance {
        warning_db: t.warning_db,
        abort_db: t.abort_db,
        abort_lines_fraction: t.abort_lines_fraction,
        rms_abort_db: t.rms_abort_db,
    };
    // Each limit named on its own; the abort limits no looser than a factor 4 (12 dB) on
    // a line and 2 (6 dB) on the RMS.
    const T: &str = "random.tolerance";
    within(
        ctx,
        at(T, "warning_db"),
        tol.warning_db,
        (0.0, true, MAX_ABORT_DB, "dB"),
    )?;
    within(
        ctx,
        at(T, "abort_db"),
        tol.abort_db,
        (tol.warning_db, true, MAX_ABORT_DB, "dB (above warning_db)"),
    )?;
    within(
        ctx,
        at(T, "rms_abort_db"),
        tol.rms_abort_db,
        (0.0, true, MAX_RMS_ABORT_DB, "dB"),
    )?;
    if !(0.0..1.0).contains(&tol.abort_lines_fraction) {
        return Err(ctx.bad(
            at(T, "abort_lines_fraction"),
            tol.abort_lines_fraction,
            Problem::Tolerance,
        ));
    }
    Ok(tol)
}

/// `[sine]` with its `[[sine.reference]]`.
fn sine(
    ctx: &Ctx,
    s: &SineFile,
    ident: &IdentConfig,
    schedule: Schedule,
    limits: Vec<SineLimit>,
) -> Result<SineConfig, SpecError> {
    const S: &str = "sine";
    positive(ctx, at(S, "f_start"), s.f_start)?;
    positive(ctx, at(S, "f_end"), s.f_end)?;
    positive(ctx, at(S, "octaves_per_minute"), s.octaves_per_minute)?;
    let (lo, hi) = (s.f_start.min(s.f_end), s.f_start.max(s.f_end));
    if !((hi / lo).log2() / s.octaves_per_minute * 60.0 <= MAX_TEST_S) {
        return Err(ctx.bad(
            at(S, "octaves_per_minute"),
            s.octaves_per_minute,
            Problem::AtMost {
                max_s: MAX_TEST_S,
                what: "the sweep from f_start to f_end at this rate",
            },
        ));
    }
    if lo < ident.band.0 || hi > ident.band.1 {
        return Err(ctx.bad(
            at(S, "f_end"),
            s.f_end,
            Problem::SweepOutsideIdentification {
                low: lo,
                high: hi,
                identification: ident.band,
            },
        ));
    }
    let (amplitude, phase_deg) = sine_reference(ctx, &s.reference, lo, hi)?;
    sine_abort(ctx, s)?;
    positive(ctx, at(S, "update_s"), s.update_s)?;
    positive(ctx, at(S, "tracking_bandwidth"), s.tracking_bandwidth)?;
    fraction(ctx, at(S, "compression"), s.compression)?;
    let converge_db = sine_convergence(ctx, s)?;
    Ok(SineConfig {
        f_start: s.f_start,
        f_end: s.f_end,
        octaves_per_minute: s.octaves_per_minute,
        amplitude,
        phase_deg,
        warning_db: s.warning_db,
        abort_db: s.abort_db,
        abort_after_s: s.abort_after_s,
        tracking_bandwidth: s.tracking_bandwidth,
        compression: s.compression,
        update_s: s.update_s,
        converge_db,
        converge_time_constants: s.converge_time_constants,
        converge_timeout_s: s.converge_timeout_s,
        limits,
        schedule,
    })
}

/// Most tracking-filter time constants a sine test may ask its convergence to hold for.
pub(super) const MAX_CONVERGE_TIME_CONSTANTS: f64 = 100.0;
/// Longest convergence time-out of a sine test, s.
pub(super) const MAX_CONVERGE_TIMEOUT_S: f64 = 600.0;

/// Default convergence band before the sweep, dB (a test with a tighter warning band
/// converges to half of it).
pub(super) const DEFAULT_CONVERGE_DB: f64 = 0.5;

/// The sine test's convergence criterion before the sweep and its time-out; returns the
/// convergence band (given, or half the warning band and at most [`DEFAULT_CONVERGE_DB`]).
fn sine_convergence(ctx: &Ctx, s: &SineFile) -> Result<f64, SpecError> {
    let converge_db = match s.converge_db {
        Some(v) => within(
            ctx,
            at("sine", "converge_db"),
            v,
            (0.0, true, s.warning_db, "dB (at most warning_db)"),
        )?,
        None => DEFAULT_CONVERGE_DB.min(s.warning_db / 2.0),
    };
    within(
        ctx,
        at("sine", "converge_time_constants"),
        s.converge_time_constants,
        (
            1.0,
            false,
            MAX_CONVERGE_TIME_CONSTANTS,
            "tracking-filter time constants",
        ),
    )?;
    within(
        ctx,
        at("sine", "converge_timeout_s"),
        s.converge_timeout_s,
        (0.0, true, MAX_CONVERGE_TIMEOUT_S, "s"),
    )?;
    Ok(converge_db)
}

/// Amplitude tables of the sweep from `lo` to `hi` Hz (a constant amplitude becomes a flat
/// table an octave beyond either end) and the phases, per DOF.
type SineReference = ([Option<PsdTable>; 6], [f64; 6]);

/// `[[sine.reference]]`: amplitude and phase per DOF.
fn sine_reference(
    ctx: &Ctx,
    refs: &[RefFile],
    lo: f64,
    hi: f64,
) -> Result<SineReference, SpecError> {
    const SR: &str = "sine.reference";
    let mut amplitude: [Option<PsdTable>; 6] = Default::default();
    let mut phase_deg = [0.0; 6];
    for (i, rf) in refs.iter().enumerate() {
        let d = reference_dof(ctx, SR, i, rf, &amplitude)?;
        let flat = |a: f64| [[lo * 0.5, a], [hi * 2.0, a]];
        let t = match (rf.amplitude_g, rf.amplitude, &rf.table) {
            (Some(a), None, None) if d < 3 => table_max(
                ctx,
                at_nth(SR, i, "amplitude_g"),
                &flat(a),
                G,
                (MAX_SINE_G, "g"),
            )?,
            (None, Some(a), None) => {
                let max = if d < 3 {
                    (MAX_SINE_G * G, "m/s²")
                } else {
                    (MAX_SINE_ROT, "rad/s²")
                };
                table_max(ctx, at_nth(SR, i, "amplitude"), &flat(a), 1.0, max)?
            }
            (None, None, Some(p)) => {
                let (unit, max) = if d < 3 {
                    (G, (MAX_SINE_G, "g"))
                } else {
                    (1.0, (MAX_SINE_ROT, "rad/s²"))
                };
                table_max(ctx, at_nth(SR, i, "table"), p, unit, max)?
            }
            _ => return Err(ctx.err(at_nth(SR, i, "amplitude"), None, Problem::OneAmplitude)),
        };
        if let (Some(a), Some(p)) = (amplitude.get_mut(d), phase_deg.get_mut(d)) {
            *a = Some(t);
            *p = rf.phase_deg;
        }
    }
    if amplitude.iter().all(Option::is_none) {
        return Err(ctx.err(
            at("sine", "reference"),
            None,
            Problem::Needs("at least one [[sine.reference]]"),
        ));
    }
    Ok((amplitude, phase_deg))
}

/// The sine test's tolerance and abort band.
fn sine_abort(ctx: &Ctx, s: &SineFile) -> Result<(), SpecError> {
    within(
        ctx,
        at("sine", "warning_db"),
        s.warning_db,
        (0.0, true, MAX_ABORT_DB, "dB"),
    )?;
    within(
        ctx,
        at("sine", "abort_db"),
        s.abort_db,
        (s.warning_db, true, MAX_ABORT_DB, "dB (above warning_db)"),
    )?;
    within(
        ctx,
        at("sine", "abort_after_s"),
        s.abort_after_s,
        (0.0, false, MAX_ABORT_AFTER_S, "s"),
    )?;
    Ok(())
}

/// `[replication]`: the iteration and its record (`dir` resolves the record's path).
fn replication(
    ctx: &Ctx,
    r: &TwrFile,
    ident: &IdentConfig,
    dir: &Path,
    fs: f64,
) -> Result<TestKind, SpecError> {
    const S: &str = "replication";
    let g = match r.translation_unit.as_str() {
        "g" => true,
        "m/s2" | "m/s²" => false,
        other => {
            return Err(ctx.bad(
                at(S, "translation_unit"),
                quoted(other),
                Problem::TranslationUnit,
            ))
        }
    };
    let band = test_band(ctx, at(S, "band"), r.band, fs, ident.band)?;
    let correction = match r.correction_band {
        None => band,
        Some(c) => {
            let cb = test_band(ctx, at(S, "correction_band"), c, fs, ident.band)?;
            if cb.0 > band.0 || cb.1 < band.1 {
                return Err(ctx.bad(
                    at(S, "correction_band"),
                    pair(c),
                    Problem::CorrectionBand { band },
                ));
            }
            cb
        }
    };
    // At most half the band: the two edge tapers never overlap.
    let half = 0.5 * (band.1 - band.0);
    if !(r.taper_hz >= 0.0 && r.taper_hz <= half) {
        return Err(ctx.bad(
            at(S, "taper_hz"),
            r.taper_hz,
            Problem::Within {
                low: 0.0,
                low_open: false,
                high: half,
                unit: "Hz",
            },
        ));
    }
    let alpha = fraction(ctx, at(S, "alpha"), r.alpha)?;
    if r.iterations == 0 || r.iterations > 50 {
        return Err(ctx.bad(
            at(S, "iterations"),
            r.iterations,
            Problem::Count { min: 1, max: 50 },
        ));
    }
    let target = positive(ctx, at(S, "target"), r.target)?;
    for (key, v) in [("pre_s", r.pre_s), ("post_s", r.post_s)] {
        if !(v <= MAX_PRE_POST_S) {
            return Err(ctx.bad(
                at(S, key),
                v,
                Problem::AtMost {
                    max_s: MAX_PRE_POST_S,
                    what: "a replication's lead-in or run-out",
                },
            ));
        }
    }
    let dofs: Vec<usize> = match &r.columns {
        None => ALL_DOFS.to_vec(),
        Some(c) => {
            let mut v = Vec::new();
            for name in c {
                match dof_index(name) {
                    Some(d) if !v.contains(&d) => v.push(d),
                    _ => {
                        return Err(ctx.bad(
                            at(S, "columns"),
                            format!("{c:?}"),
                            Problem::RecordColumns,
                        ))
                    }
                }
            }
            if v.is_empty() {
                return Err(ctx.bad(at(S, "columns"), "[]", Problem::RecordColumns));
            }
            v
        }
    };
    let path = dir.join(&r.file);
    let reference = load_record_columns(&path, g, fs, &dofs)
        .map_err(|e| ctx.bad(at(S, "file"), quoted(&r.file), e.into()))?;
    Ok(TestKind::Replication {
        config: TwrConfig {
            band,
            correction,
            taper_hz: r.taper_hz,
            alpha,
            iterations: r.iterations,
            target,
            pre_s: r.pre_s.max(0.0),
            post_s: r.post_s.max(0.0),
            limits: None,
        },
        reference,
        file: path,
    })
}
