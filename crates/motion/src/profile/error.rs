//! Errors of a test profile and of the time-history CSV it names: file, line, dotted field
//! and a typed problem that carries the value found, reading as docs/profiles.md shows
//! (`bad.toml:10: channel[1].frequency: must be > 0, got -3`), like the table and deployment
//! files' errors.

use std::path::PathBuf;

/// A profile that cannot be used: where and why.
#[derive(Clone, Debug, PartialEq)]
pub struct ProfileError {
    /// File name as given (the CSV's path for an error inside a time history).
    pub file: PathBuf,
    /// 1-based line, when known.
    pub line: Option<usize>,
    /// Dotted field path, e.g. `channel[2].frequency`; `column 1` inside a CSV; empty when
    /// the whole file is at fault.
    pub field: String,
    /// What is wrong.
    pub problem: ProfileProblem,
}

impl std::fmt::Display for ProfileError {
    /// `file[:line][: field][ = value]: problem` ([`crate::located::write_located`]); the
    /// value is written where the problem carries the one the file gave.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        crate::located::write_located(
            f,
            &self.file.display(),
            self.line.map(|l| l as u64),
            &self.field,
            self.problem.value().as_deref(),
            &self.problem,
        )
    }
}

impl std::error::Error for ProfileError {}

/// What is wrong with a profile field (values found are in the variant).
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum ProfileProblem {
    /// The text is not TOML or does not fit the schema (the parser's own words).
    Toml(String),
    /// A file cannot be read.
    Unreadable {
        /// The file.
        path: PathBuf,
        /// The I/O error's kind.
        kind: std::io::ErrorKind,
        /// The I/O error as the OS words it.
        message: String,
    },
    /// Not finite and above zero.
    NotPositive(f64),
    /// Not finite and at least zero.
    Negative(f64),
    /// Not in (0, 1].
    NotFraction(f64),
    /// The profile has no `[[channel]]`.
    NoChannel,
    /// Not a DOF name.
    UnknownDof(String),
    /// Not a signal type.
    UnknownType(String),
    /// A rotation's key on a translation.
    RotationOnly,
    /// A translation's key on a rotation.
    TranslationOnly,
    /// A displacement amplitude where only an acceleration will do (shock).
    NeedsAcceleration,
    /// No amplitude.
    NoAmplitude,
    /// More than one amplitude.
    SeveralAmplitudes,
    /// A required key is missing.
    Missing,
    /// `duration` is missing in the channel and at the top level.
    MissingDuration,
    /// A random channel without its seed.
    MissingSeed,
    /// The random signal's inverse transform refused its spectrum (realfft's words).
    Transform(String),
    /// A time history without its band.
    MissingBand,
    /// Neither or both of `duration` and `octaves_per_minute`.
    DurationOrRate,
    /// Fewer than two breakpoints.
    TooFewBreakpoints,
    /// A breakpoint whose frequency does not increase.
    NotIncreasing {
        /// Its frequency, Hz.
        frequency: f64,
        /// The previous one's, Hz.
        after: f64,
    },
    /// A breakpoint that is not positive.
    Breakpoint([f64; 2]),
    /// A band that is empty or reaches half the sample rate.
    Band([f64; 2]),
    /// Fades longer than the profile.
    FadesExceed {
        /// The profile's duration, s.
        duration: f64,
        /// The fade named by the error, s.
        value: f64,
    },
    /// Above the largest value the table can play (`max`, in `unit`).
    TooLarge {
        /// The value.
        value: f64,
        /// Largest accepted.
        max: f64,
        /// Unit.
        unit: &'static str,
    },
    /// A time history's column 0 (the time) as its value column.
    ColumnIsTime,
    /// Not a time-history quantity (or `acceleration_g` on a rotation).
    UnknownQuantity(String),
    /// A time history with too few samples.
    TooFewSamples {
        /// The CSV.
        path: PathBuf,
        /// Fewest.
        min: usize,
    },
    /// A CSV time that does not increase.
    TimeNotAfter {
        /// The time, s.
        time: f64,
        /// The previous time, s.
        previous: f64,
    },
    /// A CSV row whose cell is not a number.
    NotANumber(String),
    /// A CSV cell that reads as a number but is NaN or infinite.
    NotFinite(String),
    /// A value outside its stated range (`low_open`: the low end is excluded).
    Range {
        /// The value found.
        value: f64,
        /// Lowest allowed.
        low: f64,
        /// Highest allowed.
        high: f64,
        /// `(low, high]` rather than `[low, high]`.
        low_open: bool,
        /// Unit of the three, e.g. `s`, `Hz`.
        unit: &'static str,
    },
    /// A generated signal longer than the samples a channel may hold: its length ×
    /// `sample_rate`, found before anything is allocated.
    Samples {
        /// What the value found asks for.
        samples: f64,
        /// Most allowed.
        max: usize,
    },
    /// A time-history CSV with more rows than a channel may hold.
    Rows {
        /// Most allowed.
        max: usize,
    },
    /// The channels are off home at the start (or end) of the profile and no fade of at
    /// least [`super::MIN_FADE_S`] ramps them from home: the first (or the first idle)
    /// cycle would step the set-point (docs/profiles.md, "Start and end").
    OffHome {
        /// The fade at that end, s (0, or too short to ramp the offset).
        fade: f64,
        /// The end: false the start, true the end.
        at_end: bool,
        /// The DOF most off home (0…5: x, y, z, roll, pitch, yaw).
        dof: usize,
        /// Its offset, m or rad.
        offset: f64,
        /// The tolerance, m or rad.
        tolerance: f64,
    },
}

impl ProfileProblem {
    /// The value the file gave, for the `field = value` part of the message, where the
    /// problem carries it and its text does not already say it.
    pub fn value(&self) -> Option<String> {
        match self {
            ProfileProblem::Range { value, .. } | ProfileProblem::OffHome { fade: value, .. } => {
                Some(format!("{value}"))
            }
            _ => None,
        }
    }
}

impl std::fmt::Display for ProfileProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ProfileProblem::Toml(m) => f.write_str(m),
            ProfileProblem::Unreadable { path, message, .. } => {
                write!(f, "{}: {message}", path.display())
            }
            ProfileProblem::NotPositive(v) => write!(f, "must be > 0, got {v}"),
            ProfileProblem::Negative(v) => write!(f, "must be >= 0, got {v}"),
            ProfileProblem::NotFraction(v) => write!(f, "must be in (0, 1], got {v}"),
            ProfileProblem::NoChannel => f.write_str("no [[channel]] given"),
            ProfileProblem::UnknownDof(d) => {
                write!(f, "unknown DOF {d:?} (x, y, z, roll, pitch, yaw)")
            }
            ProfileProblem::UnknownType(t) => write!(
                f,
                "unknown type {t:?} (sine, sweep, random, shock, time_history)"
            ),
            ProfileProblem::RotationOnly => f.write_str("only for roll, pitch, yaw"),
            ProfileProblem::TranslationOnly => {
                f.write_str("only for x, y, z (use acceleration, rad/s²)")
            }
            ProfileProblem::NeedsAcceleration => f.write_str("give an acceleration amplitude"),
            ProfileProblem::NoAmplitude => f.write_str(
                "needs one amplitude: displacement, displacement_deg, acceleration or acceleration_g",
            ),
            ProfileProblem::SeveralAmplitudes => f.write_str("more than one amplitude given"),
            ProfileProblem::Missing => f.write_str("missing"),
            ProfileProblem::MissingDuration => f.write_str("missing (here or at the top level)"),
            ProfileProblem::MissingSeed => {
                f.write_str("missing (random profiles are reproducible)")
            }
            ProfileProblem::Transform(e) => write!(f, "cannot be synthesised: {e}"),
            ProfileProblem::MissingBand => f.write_str("missing (band-pass [low, high] Hz)"),
            ProfileProblem::DurationOrRate => {
                f.write_str("give exactly one of duration and octaves_per_minute")
            }
            ProfileProblem::TooFewBreakpoints => f.write_str("needs at least two breakpoints"),
            ProfileProblem::NotIncreasing { frequency, after } => {
                write!(f, "frequency {frequency} not above {after}")
            }
            ProfileProblem::Breakpoint([a, b]) => {
                write!(f, "breakpoint [{a}, {b}] must be positive")
            }
            ProfileProblem::Band([a, b]) => write!(
                f,
                "must be 0 < low < high < sample_rate/2, got [{a}, {b}]"
            ),
            ProfileProblem::FadesExceed { duration, value } => write!(
                f,
                "= {value}: fade_in + fade_out exceed the duration {duration} s"
            ),
            ProfileProblem::TooLarge { value, max, unit } => {
                write!(f, "must be at most {max} {unit}, got {value}")
            }
            ProfileProblem::ColumnIsTime => f.write_str("column 0 is the time"),
            ProfileProblem::UnknownQuantity(q) => write!(
                f,
                "{q:?}: use acceleration_g (x, y, z), acceleration or displacement"
            ),
            ProfileProblem::TooFewSamples { path, min } => {
                write!(f, "{}: fewer than {min} samples", path.display())
            }
            ProfileProblem::TimeNotAfter { time, previous } => {
                write!(f, "time {time} not after {previous}")
            }
            ProfileProblem::NotANumber(row) => write!(f, "not a number: {row:?}"),
            ProfileProblem::NotFinite(row) => {
                write!(f, "not a finite number (NaN or infinite): {row:?}")
            }
            ProfileProblem::Range {
                low,
                high,
                low_open,
                unit,
                ..
            } => {
                let open = if *low_open { "(" } else { "[" };
                write!(f, "out of range, allowed {open}{low}, {high}] {unit}")
            }
            ProfileProblem::Samples { samples, max } => write!(
                f,
                "needs {samples:.0} samples (length × sample_rate), at most {max}: \
                 shorten the signal or lower sample_rate"
            ),
            ProfileProblem::Rows { max } => write!(f, "more than {max} rows"),
            ProfileProblem::OffHome {
                fade,
                at_end,
                dof,
                offset,
                tolerance,
            } => {
                let u = if *dof < 3 { "mm" } else { "mrad" };
                let end = if *at_end { "ends" } else { "starts" };
                let dof = super::DOFS.get(*dof).copied().unwrap_or("?");
                write!(
                    f,
                    "the profile {end} {:.1} {u} from home in {dof} (at most {} {u}): ",
                    offset.abs() * 1e3,
                    tolerance * 1e3
                )?;
                if *fade > 0.0 {
                    write!(f, "a {fade} s fade would ramp it there")?;
                } else {
                    f.write_str("the set-point would step there in one cycle")?;
                }
                write!(
                    f,
                    "; give a fade of at least {} s or a signal that {end} at home",
                    super::MIN_FADE_S
                )
            }
        }
    }
}
