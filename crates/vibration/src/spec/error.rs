//! Errors of the test file and of the records it names: where (file, line, dotted field),
//! the value found, and what it must be, so that a message reads
//! `random.toml:4: random.band = [40, 3]: must be 0 < low < high < 500 Hz (half the loop rate)`.

use std::path::PathBuf;

/// An error in a test file: file, line (when known), field, the value found and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct SpecError {
    /// The file, as named to [`super::parse`] (the path for [`super::load`]).
    pub file: PathBuf,
    /// 1-based line.
    pub line: Option<usize>,
    /// Dotted field path, e.g. `random.reference[0].psd[1]`; `toml` for a syntax or schema
    /// error of the parser, empty when the whole file is at fault.
    pub field: String,
    /// The value found, as text (strings quoted); `None` when it is missing.
    pub value: Option<String>,
    /// What is wrong.
    pub problem: Problem,
}

impl core::fmt::Display for SpecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        shaketable_motion::located::write_located(
            f,
            &self.file.display(),
            self.line.and_then(|l| u64::try_from(l).ok()),
            &self.field,
            self.value.as_deref(),
            &self.problem,
        )
    }
}

impl std::error::Error for SpecError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.problem {
            Problem::Record(e) => Some(e.as_ref()),
            _ => None,
        }
    }
}

/// What is wrong with a field of a test file; `Display` reads as the end of a sentence
/// about the field and its value ("must be …").
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum Problem {
    /// The text is not TOML or does not fit the schema (the parser's own words).
    Toml(String),
    /// The file cannot be read.
    Unreadable {
        /// The I/O error's kind.
        kind: std::io::ErrorKind,
        /// The I/O error as the OS words it.
        message: String,
    },
    /// Another schema version than this build reads.
    SchemaVersion {
        /// The version this build reads.
        reads: u32,
    },
    /// Not finite and positive.
    NotPositive,
    /// Outside `low…high` (`low` excluded when `low_open`), in `unit`: the bound that keeps
    /// an abort limit, a ramp or a level meaningful (docs/vibration.md).
    Within {
        /// Lower bound.
        low: f64,
        /// True when `low` itself is refused.
        low_open: bool,
        /// Upper bound (included).
        high: f64,
        /// Unit ("" when none).
        unit: &'static str,
    },
    /// A replication's correction band that does not contain its band.
    CorrectionBand {
        /// The replication band.
        band: (f64, f64),
    },
    /// Not in (0, 1].
    NotFraction,
    /// A count outside `min…max`.
    Count {
        /// Smallest allowed.
        min: usize,
        /// Largest allowed.
        max: usize,
    },
    /// A time beyond the stated maximum (docs/vibration.md, "Sizes").
    AtMost {
        /// Longest allowed, s.
        max_s: f64,
        /// What the time is, e.g. `the level steps together`.
        what: &'static str,
    },
    /// A count below `min`.
    AtLeast {
        /// Smallest allowed.
        min: usize,
    },
    /// Fewer identification averages than a 6×6 H1 needs.
    Averages {
        /// Smallest allowed.
        min: usize,
    },
    /// A frame length the FFT does not plan.
    Frame {
        /// Shortest frame.
        min: usize,
        /// Longest frame.
        max: usize,
    },
    /// A band that is empty or reaches half the loop rate.
    Band {
        /// Half the loop rate, Hz.
        nyquist: f64,
    },
    /// A band that reaches outside the identification band.
    OutsideIdentification {
        /// `identification.band`, Hz.
        identification: (f64, f64),
    },
    /// A sweep that reaches outside the identification band.
    SweepOutsideIdentification {
        /// Lower end of the sweep, Hz.
        low: f64,
        /// Upper end of the sweep, Hz.
        high: f64,
        /// `identification.band`, Hz.
        identification: (f64, f64),
    },
    /// A level step out of range.
    LevelStep,
    /// Something required is missing; what the field needs.
    Needs(&'static str),
    /// `type` names a section the file does not have.
    NoSection(&'static str),
    /// `type` is none of the tests.
    UnknownKind,
    /// Not a DOF name.
    UnknownDof,
    /// A response-limit channel on a rotation.
    LimitDof,
    /// A second reference for one DOF.
    DuplicateDof,
    /// A channel beyond the rig's channels.
    Channel {
        /// Last channel.
        max: usize,
    },
    /// Simulated specimen channels out of order.
    ChannelOrder,
    /// Response limits in a test that has none (replication).
    LimitsNotApplicable,
    /// A simulated resonance that is not a lightly damped resonance below half the rate.
    Resonance {
        /// Half the loop rate, Hz.
        nyquist: f64,
    },
    /// The random test's tolerances do not nest.
    Tolerance,
    /// The sine test's tolerances do not nest.
    SineTolerance,
    /// Not exactly one of the sine reference's amplitude forms.
    OneAmplitude,
    /// A translation unit other than g or m/s².
    TranslationUnit,
    /// A random pair that does not name two different DOFs with a reference.
    PairDofs,
    /// A random pair given twice.
    DuplicatePair,
    /// A random pair that, with the pairs before it, makes the reference spectral density
    /// matrix indefinite at a control line.
    NotPsd {
        /// The pair, "z–pitch".
        pair: String,
        /// The pairs before it, "x–y, y–z" (empty: none).
        earlier: String,
        /// Line frequency, Hz.
        frequency: f64,
        /// Smallest eigenvalue of the normalised matrix there.
        eigenvalue: f64,
    },
    /// A measured reference record shorter than the frames its SDM needs.
    RecordFrames {
        /// Frames it gives.
        frames: usize,
        /// Fewest.
        min: usize,
        /// Frame length.
        frame: usize,
    },
    /// A random band that holds too few lines at the frame's resolution (the run would
    /// refuse it after identification moved the table).
    TooFewLines {
        /// Lines the band holds.
        lines: usize,
        /// Fewest allowed.
        min: usize,
        /// Line spacing: loop rate / `random.frame`, Hz.
        resolution: f64,
        /// `random.frame`.
        frame: usize,
    },
    /// `replication.columns` empty, or naming a DOF twice or a name that is not a DOF.
    RecordColumns,
    /// A breakpoint whose frequency or value is not finite and positive.
    Breakpoint,
    /// A breakpoint that does not increase in frequency.
    NotIncreasing {
        /// Its frequency, Hz.
        frequency: f64,
        /// The previous breakpoint's frequency, Hz.
        after: f64,
    },
    /// The replication record is unusable (boxed: it names its own file and line, and
    /// every other problem is small).
    Record(Box<RecordError>),
}

impl core::fmt::Display for Problem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Problem::Toml(m) => f.write_str(m),
            Problem::TooFewLines {
                lines,
                min,
                resolution,
                frame,
            } => write!(
                f,
                "holds {lines} line(s) at {resolution:.3} Hz resolution (random.frame = {frame} at this loop rate), at least {min}: widen the band or lengthen the frame"
            ),
            Problem::RecordColumns => f.write_str(
                "must list the record's DOF columns after time, each once, from x, y, z, roll, pitch, yaw",
            ),
            Problem::Unreadable { message, .. } => write!(f, "cannot be read: {message}"),
            Problem::SchemaVersion { reads } => {
                write!(f, "must be {reads}, the schema version this build reads")
            }
            Problem::NotPositive => f.write_str("must be finite and positive"),
            Problem::Within {
                low,
                low_open,
                high,
                unit,
            } => {
                let open = if *low_open { '(' } else { '[' };
                let sep = if unit.is_empty() { "" } else { " " };
                write!(
                    f,
                    "must be in {open}{}, {}]{sep}{unit}",
                    compact(*low),
                    compact(*high)
                )
            }
            Problem::NotFraction => f.write_str("must be in (0, 1]"),
            Problem::CorrectionBand { band } => write!(
                f,
                "must contain the replication band [{}, {}] Hz",
                band.0, band.1
            ),
            Problem::Count { min, max } => write!(f, "must be {min}…{max}"),
            Problem::AtLeast { min } => write!(f, "must be at least {min}"),
            Problem::AtMost { max_s, what } => write!(f, "{what} must be at most {max_s} s"),
            Problem::Averages { min } => write!(
                f,
                "must be at least {min}: a 6×6 H1 needs at least {min} frames"
            ),
            Problem::Frame { min, max } => {
                write!(f, "must be a power of two from {min} to {max}")
            }
            Problem::Band { nyquist } => write!(
                f,
                "must be 0 < low < high < {nyquist} Hz (half the loop rate)"
            ),
            Problem::OutsideIdentification { identification } => write!(
                f,
                "must lie inside identification.band [{}, {}] Hz",
                identification.0, identification.1
            ),
            Problem::SweepOutsideIdentification {
                low,
                high,
                identification,
            } => write!(
                f,
                "the sweep {low}–{high} Hz must lie inside identification.band [{}, {}] Hz",
                identification.0, identification.1
            ),
            Problem::LevelStep => f.write_str(
                "must be [dB, seconds] with the level in [-40, +6] dB and the time positive",
            ),
            Problem::Needs(what) => write!(f, "needs {what}"),
            Problem::NoSection(s) => write!(f, "there is no [{s}] section"),
            Problem::UnknownKind => f.write_str("must be random, sine or replication"),
            Problem::UnknownDof => f.write_str("must be one of x, y, z, roll, pitch, yaw"),
            Problem::LimitDof => {
                f.write_str("must be x, y or z: a limit channel limits a translation")
            }
            Problem::DuplicateDof => f.write_str("has a reference already"),
            Problem::Channel { max } => write!(f, "must be 0…{max}"),
            Problem::ChannelOrder => {
                f.write_str("simulated channels must be numbered 0, 1, … in order")
            }
            Problem::LimitsNotApplicable => {
                f.write_str("response limits apply to random and sine tests only")
            }
            Problem::Resonance { nyquist } => write!(
                f,
                "needs 0 < frequency < {nyquist} Hz (half the loop rate) and 0 < damping < 1"
            ),
            Problem::Tolerance => f.write_str(
                "need 0 < warning_db < abort_db, rms_abort_db > 0, 0 ≤ abort_lines_fraction < 1",
            ),
            Problem::SineTolerance => f.write_str("need 0 < warning_db < abort_db"),
            Problem::OneAmplitude => f.write_str(
                "give exactly one of amplitude_g (translations), amplitude (m/s² or rad/s²) or \
                 table = [[Hz, g or rad/s²], …]",
            ),
            Problem::TranslationUnit => f.write_str("must be \"g\" or \"m/s2\""),
            Problem::PairDofs => f.write_str(
                "must name two different DOFs, each with a [[random.reference]]",
            ),
            Problem::DuplicatePair => f.write_str("names a pair given already"),
            Problem::NotPsd {
                pair,
                earlier,
                frequency,
                eigenvalue,
            } => write!(
                f,
                "pair {pair}{} makes the reference spectral density matrix not positive semi-definite at {frequency:.3} Hz (smallest eigenvalue of its coherence matrix {eigenvalue:.4}); no set of signals has these coherences and phases",
                if earlier.is_empty() {
                    String::new()
                } else {
                    format!(" with {earlier}")
                }
            ),
            Problem::RecordFrames { frames, min, frame } => write!(
                f,
                "gives {frames} frames of {frame} samples at 50 % overlap, the reference spectral density matrix needs at least {min}"
            ),
            Problem::Breakpoint => f.write_str("frequency and value must be finite and positive"),
            Problem::NotIncreasing { frequency, after } => write!(
                f,
                "frequencies must increase ({frequency} Hz after {after} Hz)"
            ),
            Problem::Record(e) => write!(f, "{e}"),
        }
    }
}

/// An error in a replication record (CSV): file, line (when known) and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordError {
    /// The record, as named.
    pub file: PathBuf,
    /// 1-based line.
    pub line: Option<usize>,
    /// What is wrong.
    pub problem: RecordProblem,
}

impl core::fmt::Display for RecordError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}: {}", self.file.display(), self.problem),
            None => write!(f, "{}: {}", self.file.display(), self.problem),
        }
    }
}

impl std::error::Error for RecordError {}

/// What is wrong with a replication record.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum RecordProblem {
    /// The file cannot be read.
    Unreadable {
        /// The I/O error's kind.
        kind: std::io::ErrorKind,
        /// The I/O error as the OS words it.
        message: String,
    },
    /// A row without time and the record's DOFs (six, or `replication.columns`).
    Columns {
        /// Columns found.
        found: usize,
        /// Columns expected: time and one per DOF.
        expected: usize,
    },
    /// A cell that is not a finite number.
    NotFinite {
        /// 1-based column.
        column: usize,
        /// The cell.
        text: String,
    },
    /// A time that does not increase.
    TimeNotIncreasing {
        /// The time, s.
        time: f64,
    },
    /// Fewer than two samples.
    TooShort,
    /// A record longer than a replication plays: its last time, found before the record
    /// is resampled (and so before anything is sized from it).
    TooLong {
        /// The last time, s.
        time: f64,
        /// The first time, s.
        first: f64,
        /// Longest record, s.
        max_s: f64,
    },
    /// More rows than a record may hold.
    TooManyRows {
        /// Most allowed.
        max: usize,
    },
}

impl core::fmt::Display for RecordProblem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            RecordProblem::Unreadable { message, .. } => write!(f, "cannot be read: {message}"),
            RecordProblem::Columns { found, expected } => write!(
                f,
                "{found} columns, expected {expected} (time and {} DOF(s))",
                expected - 1
            ),
            RecordProblem::NotFinite { column, text } => {
                write!(f, "column {column} is not a finite number: {text:?}")
            }
            RecordProblem::TimeNotIncreasing { time } => write!(f, "time {time} does not increase"),
            RecordProblem::TooShort => f.write_str("fewer than two samples"),
            RecordProblem::TooLong { time, first, max_s } => write!(
                f,
                "time = {time}: the record spans {:.0} s from {first} s, at most {max_s} s",
                time - first
            ),
            RecordProblem::TooManyRows { max } => write!(f, "more than {max} rows"),
        }
    }
}

impl From<RecordError> for Problem {
    fn from(e: RecordError) -> Self {
        Problem::Record(Box::new(e))
    }
}

/// A bound as a reader takes it in: plain for ordinary magnitudes, in scientific notation
/// for the extremes (a bound of 1e-300 is not written as 300 zeros).
fn compact(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e9).contains(&x.abs()) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}
