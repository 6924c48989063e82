//! Test profiles as vibration-test engineers write them (`docs/profiles.md`): the TOML
// Negated comparisons reject NaN on purpose; the small dense solvers index by row and column.
#![allow(clippy::neg_cmp_op_on_partial_ord, clippy::needless_range_loop)]
//! schema, its validation with file, line and field in every message, and the conversion
//! to a [`Trajectory`] that the runtime samples each cycle.

mod error;
pub mod signal;
mod trajectory;

pub use error::{ProfileError, ProfileProblem};
pub use trajectory::{Channel, Trajectory};

use serde::Deserialize;
use signal::{PsdTable, Sampled, Signal, G};
use std::path::{Path, PathBuf};

/// The six DOFs in profile order.
const DOFS: [&str; 6] = ["x", "y", "z", "roll", "pitch", "yaw"];

/// Longest profile, s (its `duration`, a channel's `start` + length, a sweep's length, a
/// time history's span): the pre-check's work grows with it (docs/profiles.md, "Sizes").
pub const MAX_DURATION_S: f64 = 3600.0;
/// Highest `sample_rate` of the generated signals, Hz.
pub const MAX_SAMPLE_RATE_HZ: f64 = 20_000.0;
/// Most samples one generated (random, shock, time-history) channel holds: its length ×
/// `sample_rate`, for a random one rounded up to the power of two it is synthesised at
/// (2²³: an hour at 2 kHz; 200 MB of displacement, velocity and acceleration).
pub const MAX_CHANNEL_SAMPLES: usize = 1 << 23;
/// Most samples all generated channels of a profile hold together.
pub const MAX_PROFILE_SAMPLES: usize = 16_000_000;
/// Most data rows of a time-history CSV.
pub const MAX_CSV_ROWS: usize = MAX_CHANNEL_SAMPLES;
/// How far from home the channels may be at the start and at the end of a profile without
/// a fade, m (translations) and rad (rotations): the runtime holds home before and after.
pub const HOME_TOLERANCE: f64 = 1e-4;
/// Shortest fade that may ramp an offset start or end from home, s: ten of the
/// pre-check's 1 ms steps, so it samples the ramp and bounds its rate and acceleration.
pub const MIN_FADE_S: f64 = 0.01;

/// The profile file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProfileFile {
    /// Name for reports.
    #[serde(default)]
    name: String,
    /// Free text (docs/profiles.md): accepted, read by nothing.
    #[serde(default)]
    #[allow(dead_code)]
    description: String,
    /// Length of the test, s (default: the longest channel).
    duration: Option<f64>,
    /// Raised-cosine fade-in, s.
    #[serde(default = "default_fade")]
    fade_in: f64,
    /// Raised-cosine fade-out, s.
    #[serde(default = "default_fade")]
    fade_out: f64,
    /// Rate of the generated (random, shock, time-history) signals, Hz.
    #[serde(default = "default_rate")]
    sample_rate: f64,
    /// The channels, each on one DOF; several on one DOF add.
    #[serde(default)]
    channel: Vec<ChannelFile>,
}

/// Largest sine frequency of a profile, Hz (a hydraulic table's band ends far below).
const MAX_FREQUENCY_HZ: f64 = 1000.0;
/// Largest displacement amplitude, m (rad).
const MAX_DISPLACEMENT: f64 = 10.0;
/// Largest acceleration amplitude, m/s² (rad/s²).
const MAX_ACCELERATION: f64 = 1000.0;

fn default_fade() -> f64 {
    0.5
}

fn default_rate() -> f64 {
    1000.0
}

/// `[[channel]]`: one signal on one DOF.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ChannelFile {
    /// `x`, `y`, `z`, `roll`, `pitch` or `yaw`.
    dof: String,
    /// `sine`, `sweep`, `random`, `shock` or `time_history`.
    #[serde(rename = "type")]
    kind: String,
    /// Delay from the start of the profile, s.
    #[serde(default)]
    start: f64,
    /// Length of this channel, s (sine, random; default: the profile's duration).
    duration: Option<f64>,
    /// Displacement amplitude, m (translations) or rad (rotations).
    displacement: Option<f64>,
    /// Rotation amplitude, degrees.
    displacement_deg: Option<f64>,
    /// Acceleration amplitude, m/s² or rad/s².
    acceleration: Option<f64>,
    /// Acceleration amplitude, g (translations).
    acceleration_g: Option<f64>,
    /// Sine frequency, Hz.
    frequency: Option<f64>,
    /// Sine phase, degrees.
    #[serde(default)]
    phase_deg: f64,
    /// Sweep start frequency, Hz.
    f_start: Option<f64>,
    /// Sweep end frequency, Hz.
    f_end: Option<f64>,
    /// Sweep rate, octaves per minute (alternative to `duration`).
    octaves_per_minute: Option<f64>,
    /// Random: PSD breakpoints [[Hz, g²/Hz]] (translations) or [[Hz, (rad/s²)²/Hz]].
    psd: Option<Vec<[f64; 2]>>,
    /// Random and time history: frequency band [low, high], Hz.
    band: Option<[f64; 2]>,
    /// Random: seed of the phases ([`signal::Noise`]: the same seed gives the same signal).
    seed: Option<u64>,
    /// Shock: pulse width, s.
    pulse_width: Option<f64>,
    /// Shock: compensation pulse amplitude as a fraction of the peak.
    compensation: Option<f64>,
    /// Time history: CSV file, relative to the profile.
    file: Option<String>,
    /// Time history: 0-based column of the values (time is column 0).
    column: Option<usize>,
    /// Time history: `acceleration_g`, `acceleration` or `displacement`.
    quantity: Option<String>,
    /// Time history: scale applied to the values.
    scale: Option<f64>,
}

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    /// Line of `key =` inside the `index`-th `[[channel]]` (or the top level).
    fn line_of(&self, index: Option<usize>, key: &str) -> Option<usize> {
        let lines: Vec<&str> = self.text.lines().collect();
        let (from, to);
        let headers: Vec<usize> = lines
            .iter()
            .enumerate()
            .filter(|(_, l)| l.trim_start().starts_with("[[channel]]"))
            .map(|(i, _)| i)
            .collect();
        match index {
            Some(k) => {
                from = *headers.get(k)?;
                to = headers.get(k + 1).copied().unwrap_or(lines.len());
            }
            None => {
                from = 0;
                to = headers.first().copied().unwrap_or(lines.len());
            }
        }
        let hit = lines.get(from..to)?.iter().position(|l| {
            let t = l.trim_start();
            t.strip_prefix(key)
                .is_some_and(|r| r.trim_start().starts_with('='))
        });
        match hit {
            Some(i) => Some(from + i + 1),
            None => index.map(|_| from + 1),
        }
    }

    fn err(&self, index: Option<usize>, key: &str, problem: ProfileProblem) -> ProfileError {
        ProfileError {
            file: PathBuf::from(self.file),
            line: self.line_of(index, key),
            field: match index {
                Some(k) => format!("channel[{k}].{key}"),
                None => key.to_string(),
            },
            problem,
        }
    }

    /// The error at element `item` of the array `key`.
    fn err_at(
        &self,
        index: Option<usize>,
        key: &str,
        item: usize,
        problem: ProfileProblem,
    ) -> ProfileError {
        let mut e = self.err(index, key, problem);
        e.field.push_str(&format!("[{item}]"));
        e
    }
}

/// Parses and validates profile text; `file` names it in errors and `dir` resolves
/// time-history CSV paths. Builds the trajectory about `home` (absolute pose vector).
pub fn parse(
    text: &str,
    file: &str,
    dir: &Path,
    home: shaketable_kinematics::Vector6,
) -> Result<Trajectory, ProfileError> {
    let ctx = Ctx { file, text };
    let pf: ProfileFile = toml::from_str(text).map_err(|e| {
        // The parser names neither the field nor the value of a type error: both from the
        // line.
        let site = e
            .span()
            .map(|s| shaketable_kinematics::config::TomlSite::at(text, s.start));
        // The field the message names (an unknown one), else the line's.
        let named = e.message().contains(" field `");
        let field = match &site {
            Some(s) if !named && !s.field.is_empty() => s.field.clone(),
            _ => field_of_message(e.message()),
        };
        let message = match site.as_ref().and_then(|s| s.value.as_ref()) {
            Some(v) => format!("value {v}: {}", e.message()),
            None => e.message().to_string(),
        };
        ProfileError {
            file: PathBuf::from(file),
            line: site.map(|s| s.line),
            field,
            problem: ProfileProblem::Toml(message),
        }
    })?;
    let pos = |k: &str, v: f64, idx: Option<usize>| -> Result<f64, ProfileError> {
        if v.is_finite() && v > 0.0 {
            Ok(v)
        } else {
            Err(ctx.err(idx, k, ProfileProblem::NotPositive(v)))
        }
    };
    // Every length and rate from the file, bounded before anything is sized from it.
    let upto = |k: &str, v: f64, high: f64, unit: &'static str, idx: Option<usize>, low_open| {
        let low_ok = if low_open { v > 0.0 } else { v >= 0.0 };
        if v.is_finite() && low_ok && v <= high {
            Ok(v)
        } else {
            Err(ctx.err(
                idx,
                k,
                ProfileProblem::Range {
                    value: v,
                    low: 0.0,
                    high,
                    low_open,
                    unit,
                },
            ))
        }
    };
    let length = |k: &str, v: f64, idx: Option<usize>| upto(k, v, MAX_DURATION_S, "s", idx, true);
    // A generated signal of `len` s at the sample rate, before it is synthesised.
    let mut generated = 0usize;
    let mut samples = |k: &str, n: f64, idx: Option<usize>| {
        let total = generated as f64 + n;
        if !(n <= MAX_CHANNEL_SAMPLES as f64) {
            return Err(ctx.err(
                idx,
                k,
                ProfileProblem::Samples {
                    samples: n,
                    max: MAX_CHANNEL_SAMPLES,
                },
            ));
        }
        if !(total <= MAX_PROFILE_SAMPLES as f64) {
            return Err(ctx.err(
                idx,
                k,
                ProfileProblem::Samples {
                    samples: total,
                    max: MAX_PROFILE_SAMPLES,
                },
            ));
        }
        generated += n as usize;
        Ok(())
    };
    for (k, v) in [("fade_in", pf.fade_in), ("fade_out", pf.fade_out)] {
        upto(k, v, MAX_DURATION_S, "s", None, false)?;
    }
    let fs = upto(
        "sample_rate",
        pf.sample_rate,
        MAX_SAMPLE_RATE_HZ,
        "Hz",
        None,
        true,
    )?;
    if let Some(d) = pf.duration {
        length("duration", d, None)?;
    }
    if pf.channel.is_empty() {
        return Err(ctx.err(None, "channel", ProfileProblem::NoChannel));
    }
    let mut channels = Vec::new();
    for (k, c) in pf.channel.iter().enumerate() {
        let i = Some(k);
        let dof = DOFS
            .iter()
            .position(|d| *d == c.dof)
            .ok_or_else(|| ctx.err(i, "dof", ProfileProblem::UnknownDof(c.dof.clone())))?;
        let rot = dof >= 3;
        upto("start", c.start, MAX_DURATION_S, "s", i, false)?;
        let amplitude = |allow_disp: bool| -> Result<(f64, bool), ProfileError> {
            let mut given: Vec<(&str, f64, bool)> = Vec::new();
            if let Some(v) = c.displacement {
                given.push(("displacement", v, false));
            }
            if let Some(v) = c.displacement_deg {
                if !rot {
                    return Err(ctx.err(i, "displacement_deg", ProfileProblem::RotationOnly));
                }
                given.push(("displacement_deg", v.to_radians(), false));
            }
            if let Some(v) = c.acceleration {
                given.push(("acceleration", v, true));
            }
            if let Some(v) = c.acceleration_g {
                if rot {
                    return Err(ctx.err(i, "acceleration_g", ProfileProblem::TranslationOnly));
                }
                given.push(("acceleration_g", v * G, true));
            }
            match given.as_slice() {
                [(name, v, is_acc)] => {
                    if !allow_disp && !is_acc {
                        return Err(ctx.err(i, name, ProfileProblem::NeedsAcceleration));
                    }
                    if !(v.is_finite() && *v >= 0.0) {
                        return Err(ctx.err(i, name, ProfileProblem::Negative(*v)));
                    }
                    // Far beyond any table's reach: refused here, naming the field, rather
                    // than by the pre-check as a pose that leaves the workspace.
                    let (max, unit) = if *is_acc {
                        (MAX_ACCELERATION, "m/s² (rad/s²)")
                    } else {
                        (MAX_DISPLACEMENT, "m (rad)")
                    };
                    if *v > max {
                        return Err(ctx.err(
                            i,
                            name,
                            ProfileProblem::TooLarge {
                                value: *v,
                                max,
                                unit,
                            },
                        ));
                    }
                    Ok((*v, *is_acc))
                }
                [] => Err(ctx.err(i, "type", ProfileProblem::NoAmplitude)),
                [_, (name, _, _), ..] => Err(ctx.err(i, name, ProfileProblem::SeveralAmplitudes)),
            }
        };
        let signal = match c.kind.as_str() {
            "sine" => {
                let f = pos(
                    "frequency",
                    c.frequency
                        .ok_or_else(|| ctx.err(i, "frequency", ProfileProblem::Missing))?,
                    i,
                )?;
                if f > MAX_FREQUENCY_HZ {
                    return Err(ctx.err(
                        i,
                        "frequency",
                        ProfileProblem::TooLarge {
                            value: f,
                            max: MAX_FREQUENCY_HZ,
                            unit: "Hz",
                        },
                    ));
                }
                let (amp, is_acc) = amplitude(true)?;
                let w = 2.0 * core::f64::consts::PI * f;
                let duration = c
                    .duration
                    .or(pf.duration)
                    .ok_or_else(|| ctx.err(i, "duration", ProfileProblem::MissingDuration))?;
                Signal::Sine {
                    amplitude: if is_acc { amp / (w * w) } else { amp },
                    frequency: f,
                    phase: c.phase_deg.to_radians(),
                    duration: length("duration", duration, i)?,
                }
            }
            "sweep" => {
                let f0 = pos(
                    "f_start",
                    c.f_start
                        .ok_or_else(|| ctx.err(i, "f_start", ProfileProblem::Missing))?,
                    i,
                )?;
                let f1 = pos(
                    "f_end",
                    c.f_end
                        .ok_or_else(|| ctx.err(i, "f_end", ProfileProblem::Missing))?,
                    i,
                )?;
                let duration = match (c.duration, c.octaves_per_minute) {
                    (Some(d), None) => length("duration", d, i)?,
                    (None, Some(r)) => {
                        let d = (f1 / f0).log2().abs() / pos("octaves_per_minute", r, i)? * 60.0;
                        // The rate sets the length: refused by the rate it came from.
                        let slowest = (f1 / f0).log2().abs() / MAX_DURATION_S * 60.0;
                        if !(d <= MAX_DURATION_S) {
                            return Err(ctx.err(
                                i,
                                "octaves_per_minute",
                                ProfileProblem::Range {
                                    value: r,
                                    low: slowest,
                                    high: f64::INFINITY,
                                    low_open: false,
                                    unit: "octaves/min",
                                },
                            ));
                        }
                        d
                    }
                    _ => {
                        return Err(ctx.err(
                            i,
                            "octaves_per_minute",
                            ProfileProblem::DurationOrRate,
                        ))
                    }
                };
                let (amp, is_acc) = amplitude(true)?;
                Signal::Sweep {
                    amplitude: amp,
                    f0,
                    f1,
                    duration,
                    constant_acceleration: is_acc,
                }
            }
            "random" => {
                let pts = c
                    .psd
                    .as_ref()
                    .ok_or_else(|| ctx.err(i, "psd", ProfileProblem::Missing))?;
                if pts.len() < 2 {
                    return Err(ctx.err(i, "psd", ProfileProblem::TooFewBreakpoints));
                }
                for (j, w) in pts.windows(2).enumerate() {
                    if let [a, b] = w {
                        if !(b[0] > a[0]) {
                            return Err(ctx.err_at(
                                i,
                                "psd",
                                j + 1,
                                ProfileProblem::NotIncreasing {
                                    frequency: b[0],
                                    after: a[0],
                                },
                            ));
                        }
                    }
                }
                if let Some((k, p)) = pts
                    .iter()
                    .enumerate()
                    .find(|(_, p)| !(p[0] > 0.0 && p[1] > 0.0 && p[1].is_finite()))
                {
                    return Err(ctx.err_at(i, "psd", k, ProfileProblem::Breakpoint(*p)));
                }
                let unit = if rot { 1.0 } else { G * G };
                let table = PsdTable {
                    points: pts.iter().map(|p| (p[0], p[1] * unit)).collect(),
                };
                let first = pts.first().map_or(0.0, |p| p[0]);
                let last = pts.last().map_or(0.0, |p| p[0]);
                let band = c.band.unwrap_or([first, last]);
                if !(band[0] > 0.0 && band[1] > band[0] && band[1] < 0.5 * fs) {
                    return Err(ctx.err(i, "band", ProfileProblem::Band(band)));
                }
                let duration = c
                    .duration
                    .or(pf.duration)
                    .ok_or_else(|| ctx.err(i, "duration", ProfileProblem::MissingDuration))?;
                let seed = c
                    .seed
                    .ok_or_else(|| ctx.err(i, "seed", ProfileProblem::MissingSeed))?;
                let duration = length("duration", duration, i)?;
                // The synthesis rounds the record up to a power of two.
                samples("duration", (duration * fs + 1.0).log2().ceil().exp2(), i)?;
                Signal::Sampled(
                    signal::random(&table, (band[0], band[1]), duration, fs, seed)
                        .map_err(|e| ctx.err(i, "psd", ProfileProblem::Transform(e.to_string())))?,
                )
            }
            "shock" => {
                let (peak, _) = amplitude(false)?;
                let width = pos(
                    "pulse_width",
                    c.pulse_width
                        .ok_or_else(|| ctx.err(i, "pulse_width", ProfileProblem::Missing))?,
                    i,
                )?;
                let ratio = c.compensation.unwrap_or(0.2);
                if !(ratio > 0.0 && ratio <= 1.0) {
                    return Err(ctx.err(i, "compensation", ProfileProblem::NotFraction(ratio)));
                }
                // Pre-pulse, pulse and post-pulse: width·(1 + 1/ratio).
                let total = width * (1.0 + 1.0 / ratio);
                length("pulse_width", total, i).map_err(|_| {
                    ctx.err(
                        i,
                        "pulse_width",
                        ProfileProblem::Range {
                            value: width,
                            low: 0.0,
                            high: MAX_DURATION_S / (1.0 + 1.0 / ratio),
                            low_open: true,
                            unit: "s",
                        },
                    )
                })?;
                samples("pulse_width", total * fs, i)?;
                Signal::Sampled(signal::half_sine_shock(peak, width, ratio, fs))
            }
            "time_history" => {
                let th = time_history(&ctx, k, c, dir, fs, rot)?;
                samples("file", th.duration() * fs, i)?;
                Signal::Sampled(th)
            }
            other => return Err(ctx.err(i, "type", ProfileProblem::UnknownType(other.into()))),
        };
        channels.push(Channel {
            dof,
            start: c.start,
            signal,
        });
    }
    let duration = pf.duration.unwrap_or_else(|| {
        channels
            .iter()
            .map(|c| c.start + c.signal.duration())
            .fold(0.0, f64::max)
    });
    if pf.duration.is_none() {
        // The channels set the length: refused by the channel that makes it too long.
        if let Some((k, _)) = channels
            .iter()
            .enumerate()
            .find(|(_, c)| !(c.start + c.signal.duration() <= MAX_DURATION_S))
        {
            let c = &pf.channel[k];
            return Err(ctx.err(
                Some(k),
                "start",
                ProfileProblem::Range {
                    value: c.start,
                    low: 0.0,
                    high: MAX_DURATION_S - channels[k].signal.duration(),
                    low_open: false,
                    unit: "s (start + the channel's length is the profile's)",
                },
            ));
        }
    }
    if pf.fade_in + pf.fade_out > duration {
        let (name, value) = if pf.fade_in > duration {
            ("fade_in", pf.fade_in)
        } else {
            ("fade_out", pf.fade_out)
        };
        return Err(ctx.err(None, name, ProfileProblem::FadesExceed { duration, value }));
    }
    let traj = Trajectory::new(
        if pf.name.is_empty() {
            file.to_string()
        } else {
            pf.name
        },
        home,
        duration,
        pf.fade_in,
        pf.fade_out,
        channels,
    );
    at_home(&ctx, &traj, pf.fade_in, pf.fade_out)?;
    Ok(traj)
}

/// The start and end rule (docs/profiles.md, "Start and end"): the runtime holds home
/// before and after a profile, so where the channels (before the fades) are more than
/// [`HOME_TOLERANCE`] off home at t = 0 or at the end, that end needs a fade of at least
/// [`MIN_FADE_S`] to ramp them from home (the pre-check then bounds the ramp's rate and
/// acceleration); refused naming the fade that is missing or too short.
fn at_home(
    ctx: &Ctx<'_>,
    traj: &Trajectory,
    fade_in: f64,
    fade_out: f64,
) -> Result<(), ProfileError> {
    for (at_end, t, key, fade) in [
        (false, 0.0, "fade_in", fade_in),
        (true, traj.duration(), "fade_out", fade_out),
    ] {
        let (x, _, _) = traj.unfaded(t);
        let worst = (0..6).max_by(|a, b| x[*a].abs().total_cmp(&x[*b].abs()));
        if let Some(d) = worst {
            if !(x[d].abs() <= HOME_TOLERANCE) && !(fade >= MIN_FADE_S) {
                return Err(ctx.err(
                    None,
                    key,
                    ProfileProblem::OffHome {
                        fade,
                        at_end,
                        dof: d,
                        offset: x[d],
                        tolerance: HOME_TOLERANCE,
                    },
                ));
            }
        }
    }
    Ok(())
}

fn field_of_message(m: &str) -> String {
    // serde's messages name the field in backticks: "unknown field `frequncy`, expected …".
    m.split('`').nth(1).unwrap_or("").to_string()
}

fn time_history(
    ctx: &Ctx<'_>,
    k: usize,
    c: &ChannelFile,
    dir: &Path,
    fs: f64,
    rot: bool,
) -> Result<Sampled, ProfileError> {
    let i = Some(k);
    let name = c
        .file
        .as_ref()
        .ok_or_else(|| ctx.err(i, "file", ProfileProblem::Missing))?;
    let path: PathBuf = dir.join(name);
    let text = std::fs::read_to_string(&path).map_err(|e| {
        ctx.err(
            i,
            "file",
            ProfileProblem::Unreadable {
                path: path.clone(),
                kind: e.kind(),
                message: e.to_string(),
            },
        )
    })?;
    let col = c.column.unwrap_or(1);
    if col == 0 {
        return Err(ctx.err(i, "column", ProfileProblem::ColumnIsTime));
    }
    let mut t = Vec::new();
    let mut y = Vec::new();
    let at_line = |n: usize, field: String, problem: ProfileProblem| ProfileError {
        file: path.clone(),
        line: Some(n + 1),
        field,
        problem,
    };
    let mut last_line = 0;
    for (n, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = l.split([',', ';', '\t']).map(str::trim).collect();
        let parse = |j: usize| cells.get(j).and_then(|s| s.parse::<f64>().ok());
        match (parse(0), parse(col)) {
            (Some(a), Some(b)) => {
                // "nan" and "inf" parse as floats: refused here, at their line, not
                // later as a pose outside the workspace.
                for (v, field) in [(a, "time".to_string()), (b, format!("column {col}"))] {
                    if !v.is_finite() {
                        return Err(at_line(n, field, ProfileProblem::NotFinite(l.to_string())));
                    }
                }
                if t.len() >= MAX_CSV_ROWS {
                    return Err(at_line(
                        n,
                        String::new(),
                        ProfileProblem::Rows { max: MAX_CSV_ROWS },
                    ));
                }
                last_line = n;
                if let Some(prev) = t.last() {
                    if !(a > *prev) {
                        return Err(ProfileError {
                            file: path.clone(),
                            line: Some(n + 1),
                            field: "time".into(),
                            problem: ProfileProblem::TimeNotAfter {
                                time: a,
                                previous: *prev,
                            },
                        });
                    }
                }
                t.push(a);
                y.push(b);
            }
            _ if t.is_empty() => continue, // header
            _ => {
                return Err(ProfileError {
                    file: path.clone(),
                    line: Some(n + 1),
                    field: format!("column {col}"),
                    problem: ProfileProblem::NotANumber(l.to_string()),
                })
            }
        }
    }
    const MIN_SAMPLES: usize = 4;
    if t.len() < MIN_SAMPLES {
        return Err(ctx.err(
            i,
            "file",
            ProfileProblem::TooFewSamples {
                path: path.clone(),
                min: MIN_SAMPLES,
            },
        ));
    }
    let scale = c.scale.unwrap_or(1.0);
    let quantity = c.quantity.as_deref().unwrap_or("acceleration_g");
    let unit = match (quantity, rot) {
        ("acceleration_g", false) => G,
        ("acceleration", _) | ("displacement", _) => 1.0,
        _ => {
            return Err(ctx.err(
                i,
                "quantity",
                ProfileProblem::UnknownQuantity(quantity.into()),
            ))
        }
    };
    // Resample to the profile rate by linear interpolation, its length bounded first (at
    // the last row, whose time sets it).
    let t0 = t.first().copied().unwrap_or(0.0);
    let t1 = t.last().copied().unwrap_or(0.0);
    let span = t1 - t0;
    if !(span <= MAX_DURATION_S) {
        return Err(at_line(
            last_line,
            "time".into(),
            ProfileProblem::Range {
                value: t1,
                low: t0,
                high: t0 + MAX_DURATION_S,
                low_open: false,
                unit: "s (the record's span is the channel's length)",
            },
        ));
    }
    if !(span * fs <= MAX_CHANNEL_SAMPLES as f64) {
        return Err(at_line(
            last_line,
            "time".into(),
            ProfileProblem::Samples {
                samples: span * fs,
                max: MAX_CHANNEL_SAMPLES,
            },
        ));
    }
    let n = (span * fs).floor() as usize + 1;
    let mut j = 0;
    let mut r: Vec<f64> = (0..n)
        .map(|s| {
            let ts = t0 + s as f64 / fs;
            while j + 2 < t.len() && t[j + 1] < ts {
                j += 1;
            }
            let f = ((ts - t[j]) / (t[j + 1] - t[j])).clamp(0.0, 1.0);
            (y[j] + (y[j + 1] - y[j]) * f) * scale * unit
        })
        .collect();
    let band = c
        .band
        .ok_or_else(|| ctx.err(i, "band", ProfileProblem::MissingBand))?;
    if !(band[0] > 0.0 && band[1] > band[0] && band[1] < 0.5 * fs) {
        return Err(ctx.err(i, "band", ProfileProblem::Band(band)));
    }
    signal::band_pass(&mut r, fs, band[0], band[1]);
    Ok(if quantity == "displacement" {
        Sampled::from_displacement(r, 1.0 / fs)
    } else {
        signal::double_integrate(&r, 1.0 / fs)
    })
}

/// Reads and parses a profile file about `home`.
pub fn load(path: &Path, home: shaketable_kinematics::Vector6) -> Result<Trajectory, ProfileError> {
    let file = path.file_name().map_or_else(
        || path.display().to_string(),
        |f| f.to_string_lossy().into_owned(),
    );
    let text = std::fs::read_to_string(path).map_err(|e| ProfileError {
        file: PathBuf::from(&file),
        line: None,
        field: String::new(),
        problem: ProfileProblem::Unreadable {
            path: path.to_path_buf(),
            kind: e.kind(),
            message: e.to_string(),
        },
    })?;
    let dir = path.parent().unwrap_or(Path::new("."));
    parse(&text, &file, dir, home)
}

/// The default 6-DOF sine profile (`configs/profiles/sine6.toml`), embedded.
pub const SINE6: &str = include_str!("../../../../configs/profiles/sine6.toml");

/// The default profile about `home` (what `shaketable simulate` runs with no arguments).
pub fn default_profile(home: shaketable_kinematics::Vector6) -> Result<Trajectory, ProfileError> {
    parse(SINE6, "sine6.toml", Path::new("."), home)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shaketable_kinematics::Table;

    fn home() -> shaketable_kinematics::Vector6 {
        Table::reference().home().to_vector()
    }

    #[test]
    fn default_sine6_parses_and_fades() {
        let t = default_profile(home());
        let t = t.map_err(|e| e.to_string());
        assert!(t.is_ok(), "{t:?}");
        let t =
            t.unwrap_or_else(|_| Trajectory::new(String::new(), home(), 0.0, 0.0, 0.0, Vec::new()));
        assert_eq!(t.channels().len(), 6);
        let s0 = t.sample(0.0);
        assert!((s0.pose - home()).amax() < 1e-15 && s0.rates.amax() < 1e-15);
        let s = t.sample(5.1);
        assert!((s.pose - home()).amax() > 1e-3);
    }

    #[test]
    fn misspelled_field_names_file_line_and_field() {
        let text = "duration = 2.0\n[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequncy = 1.0\n";
        let e = parse(text, "bad.toml", Path::new("."), home()).err();
        let e = e.map(|e| (e.file, e.line, e.field));
        assert_eq!(e, Some(("bad.toml".into(), Some(5), "frequncy".into())));
    }

    #[test]
    fn bad_value_names_channel_field_and_line() {
        let text = "duration = 2.0\n[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 1.0\ndisplacement = 0.01\n[[channel]]\ndof = \"y\"\ntype = \"sine\"\nfrequency = -3.0\ndisplacement = 0.01\n";
        let e = parse(text, "bad.toml", Path::new("."), home()).err();
        assert_eq!(
            e.as_ref().map(|e| e.to_string()).as_deref(),
            Some("bad.toml:10: channel[1].frequency: must be > 0, got -3")
        );
        let e = e.map(|e| (e.line, e.field, e.problem));
        assert_eq!(
            e,
            Some((
                Some(10),
                "channel[1].frequency".into(),
                ProfileProblem::NotPositive(-3.0)
            ))
        );
    }

    #[test]
    fn a_breakpoint_error_names_the_breakpoint() {
        let text = "duration = 2.0\n[[channel]]\ndof = \"x\"\ntype = \"random\"\nseed = 1\npsd = [[5.0, 0.01], [3.0, 0.01]]\n";
        let e = parse(text, "bad.toml", Path::new("."), home()).err();
        let e = e.map(|e| (e.line, e.field, e.problem));
        assert_eq!(
            e,
            Some((
                Some(6),
                "channel[0].psd[1]".into(),
                ProfileProblem::NotIncreasing {
                    frequency: 3.0,
                    after: 5.0
                }
            ))
        );
    }

    fn message(text: &str) -> String {
        parse(text, "p.toml", Path::new("."), home())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    const RANDOM: &str = "[[channel]]\ndof = \"x\"\ntype = \"random\"\nseed = 1\npsd = [[5.0, 0.001], [50.0, 0.001]]\n";

    #[test]
    fn a_sample_rate_of_1e9_is_refused_before_synthesis_naming_line_value_and_range() {
        let m = message(&format!("sample_rate = 1e9\nduration = 2.0\n{RANDOM}"));
        assert_eq!(
            m,
            "p.toml:1: sample_rate = 1000000000: out of range, allowed (0, 20000] Hz"
        );
    }

    #[test]
    fn a_duration_of_1e7_is_refused_at_its_line() {
        let m = message(&format!("duration = 1e7\n{RANDOM}"));
        assert_eq!(
            m,
            "p.toml:1: duration = 10000000: out of range, allowed (0, 3600] s"
        );
        // Within the duration but past the samples a channel holds: 3000 s at 20 kHz.
        let m = message(&format!(
            "duration = 3000.0\nsample_rate = 20000.0\n{RANDOM}"
        ));
        assert!(
            m.starts_with("p.toml:") && m.contains("channel[0].duration: needs 67108864 samples"),
            "{m}"
        );
    }

    #[test]
    fn a_long_shock_pulse_and_a_late_start_are_refused() {
        let shock =
            "[[channel]]\ndof = \"z\"\ntype = \"shock\"\nacceleration_g = 0.5\npulse_width = 1e9\n";
        let m = message(shock);
        assert!(
            m.starts_with(
                "p.toml:5: channel[0].pulse_width = 1000000000: out of range, allowed (0, 600]"
            ),
            "{m}"
        );
        let late = "[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 1.0\ndisplacement = 0.01\nduration = 2.0\nstart = 1e12\n";
        let m = message(late);
        assert!(
            m.starts_with(
                "p.toml:7: channel[0].start = 1000000000000: out of range, allowed [0, 3600] s"
            ),
            "{m}"
        );
        let slow = "[[channel]]\ndof = \"x\"\ntype = \"sweep\"\nf_start = 1.0\nf_end = 10.0\ndisplacement = 0.001\noctaves_per_minute = 1e-9\n";
        let m = message(slow);
        assert!(
            m.contains("channel[0].octaves_per_minute = 0.000000001: out of range"),
            "{m}"
        );
    }

    fn csv_profile(dir: &Path, csv: &str) -> String {
        std::fs::create_dir_all(dir).unwrap_or_else(|e| panic!("{e}"));
        std::fs::write(dir.join("rec.csv"), csv).unwrap_or_else(|e| panic!("{e}"));
        let text = "[[channel]]\ndof = \"x\"\ntype = \"time_history\"\nfile = \"rec.csv\"\nband = [1.0, 20.0]\n";
        parse(text, "p.toml", dir, home())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    }

    #[test]
    fn a_csv_whose_last_time_is_1e12_is_refused_at_that_line_and_a_nan_at_its_line() {
        let dir = std::env::temp_dir().join(format!("sizes-csv-{}", std::process::id()));
        let m = csv_profile(&dir, "t,a\n0,0\n0.001,0.1\n0.002,0\n0.003,0\n1e12,0\n");
        assert!(
            m.ends_with("rec.csv:6: time = 1000000000000: out of range, allowed [0, 3600] s (the record's span is the channel's length)"),
            "{m}"
        );
        let m = csv_profile(&dir, "t,a\n0,0\n0.001,0.1\n0.002,NaN\n0.003,0\n0.004,0\n");
        assert!(
            m.ends_with(
                "rec.csv:4: column 1: not a finite number (NaN or infinite): \"0.002,NaN\""
            ),
            "{m}"
        );
        let m = csv_profile(&dir, "t,a\n0,0\ninf,0.1\n");
        assert!(
            m.ends_with("rec.csv:3: time: not a finite number (NaN or infinite): \"inf,0.1\""),
            "{m}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_start_50_mm_off_home_without_a_fade_is_refused_and_with_one_accepted() {
        let off = "duration = 2.0\nfade_in = 0.0\nfade_out = 0.0\n[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 0.5\nphase_deg = 90\ndisplacement = 0.05\n";
        let m = message(off);
        assert!(
            m.starts_with(
                "p.toml:2: fade_in = 0: the profile starts 50.0 mm from home in x (at most 0.1 mm)"
            ),
            "{m}"
        );
        // The same signal ending off home (cos(2π·0.5·2.0) = 1 at the end too): refused at
        // the start first; with a fade-in, at the end.
        let m = message(&off.replace("fade_in = 0.0", "fade_in = 0.5"));
        assert!(
            m.starts_with("p.toml:3: fade_out = 0: the profile ends 50.0 mm"),
            "{m}"
        );
        let ok = off
            .replace("fade_in = 0.0", "fade_in = 0.5")
            .replace("fade_out = 0.0", "fade_out = 0.5");
        let t = parse(&ok, "p.toml", Path::new("."), home()).map(|t| t.sample(0.0).pose);
        assert_eq!(t.ok(), Some(home()));
        // A sine from phase 0 starts at home by itself: no fade needed.
        assert!(message(&off.replace("phase_deg = 90", "phase_deg = 0")).is_empty());
    }

    #[test]
    fn a_fade_too_short_to_ramp_an_offset_start_is_refused_and_any_fade_at_home_accepted() {
        let text = "duration = 2.0\nfade_in = 0.001\n[[channel]]\ndof = \"x\"\ntype = \"sine\"\nfrequency = 0.5\nphase_deg = 90\ndisplacement = 0.05\n";
        let m = message(text);
        assert!(
            m.starts_with("p.toml:2: fade_in = 0.001: the profile starts 50.0 mm from home in x (at most 0.1 mm): a 0.001 s fade would ramp it there"),
            "{m}"
        );
        // Starting at home (phase 0, cos at the end of a whole period: sin = 0), a fade of
        // any length is harmless.
        let home_start = text
            .replace("phase_deg = 90", "phase_deg = 0")
            .replace("0.001", "1e-300");
        assert!(message(&home_start).is_empty(), "{}", message(&home_start));
    }
}
