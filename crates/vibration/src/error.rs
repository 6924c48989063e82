//! Errors of a vibration test once its configuration is in code: parameters the controller
//! refuses (with the field as the test file names it), an FRF that does not serve the test,
//! a stored FRF file that does not read, and the rig failing. The test file's own errors
//! are [`SpecError`]; each converts into [`VibError`] with `From`.

use crate::rig::RigFault;
use crate::spec::error::{RecordError, SpecError};
use crate::spectral::SpectralError;
use std::path::PathBuf;

/// Errors of a vibration test.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum VibError {
    /// The test file is unusable (boxed: it carries the file, the field and its value).
    Spec(Box<SpecError>),
    /// A replication record is unusable.
    Record(RecordError),
    /// A stored FRF file is unusable.
    FrfFile(FrfFileError),
    /// `field` is not finite and positive.
    NotPositive {
        /// Field (as in the test file).
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// `field` is not in (0, 1].
    NotFraction {
        /// Field (as in the test file).
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// `field` is an empty band.
    EmptyBand {
        /// Field (as in the test file).
        field: &'static str,
        /// The band, Hz.
        band: (f64, f64),
    },
    /// The band holds too few lines at the frame's resolution.
    TooFewLines {
        /// Field (as in the test file).
        field: &'static str,
        /// The band, Hz.
        band: (f64, f64),
        /// Line spacing, Hz.
        resolution: f64,
        /// Fewest lines.
        min: usize,
    },
    /// A band or sweep reaches outside the band the FRF was identified over.
    OutsideFrfBand {
        /// Field (as in the test file).
        field: &'static str,
        /// The band or sweep, Hz.
        band: (f64, f64),
        /// The identified band, Hz.
        identified: (f64, f64),
        /// True for a sweep (its ends in either order).
        sweep: bool,
    },
    /// A sweep the loop cannot run.
    Sweep {
        /// Lower end, Hz.
        low: f64,
        /// Upper end, Hz.
        high: f64,
        /// Sweep rate.
        octaves_per_minute: f64,
        /// Loop rate, Hz.
        rate: f64,
    },
    /// A schedule without level steps.
    NoLevelStep,
    /// Fewer identification averages than a 6×6 H1 needs.
    TooFewAverages {
        /// Averages asked for.
        averages: usize,
        /// Fewest.
        min: usize,
    },
    /// Records too short for the frames a 6×6 H1 needs.
    TooFewFrames {
        /// Rows given.
        rows: usize,
        /// Frames they give.
        frames: usize,
        /// Frame length.
        frame: usize,
        /// Fewest frames.
        min: usize,
        /// Rows those need.
        min_rows: usize,
    },
    /// Drive and response records of different lengths.
    RowsMismatch {
        /// Drive rows.
        drive: usize,
        /// Response rows.
        response: usize,
    },
    /// A record row with a NaN or infinite value.
    NonFiniteRow {
        /// `drive` or `response`.
        record: &'static str,
        /// 0-based row.
        row: usize,
    },
    /// A replication record without samples.
    EmptyRecord,
    /// The FRF was measured at another rate than the loop runs at.
    FrfRate {
        /// Its rate, Hz.
        measured: f64,
        /// The loop's, Hz.
        rate: f64,
    },
    /// The FRF has no line at a frequency the test needs.
    FrfNoLine {
        /// Hz.
        frequency: f64,
    },
    /// The FRF is singular at a frequency the test needs (a DOF does not respond).
    FrfSingular {
        /// Hz.
        frequency: f64,
    },
    /// A frame length has no spectral plan: `field` names the parameter that set it.
    Spectral {
        /// Field (as in the test file).
        field: &'static str,
        /// Why.
        error: SpectralError,
    },
    /// A replication drive the table cannot play (the profile pre-check refused it): the
    /// test stopped before the drive moved the table.
    DriveRefused {
        /// The iteration whose drive it was.
        iteration: usize,
        /// The pre-check's rejection (boxed: it carries every breach).
        rejection: Box<shaketable_motion::precheck::Rejection>,
    },
    /// A random or sine test's drive at the top of its level schedule is beyond the table
    /// (the drive pre-check, [`crate::drive_limits`]): refused before the schedule starts,
    /// located at the level step (boxed: it carries every breach).
    DriveBeyondTable(Box<LevelRefusal>),
    /// The rig failed.
    Rig {
        /// Which phase.
        phase: &'static str,
        /// When, s from the phase's start.
        time: f64,
        /// The replication iteration it failed in.
        iteration: Option<usize>,
        /// What happened.
        fault: RigFault,
    },
    /// The rig of a replication pass could not be made. The maker is the caller's, so is
    /// its error type: what it said is kept as text.
    RigUnavailable {
        /// The pass (0: the first).
        pass: usize,
        /// What the maker said.
        reason: String,
    },
    /// The random reference's spectral density matrix is not positive semi-definite:
    /// pair a–b (with the pairs before it) makes it indefinite at `frequency`.
    NotPositiveSemidefinite {
        /// First DOF of the pair.
        a: usize,
        /// Second DOF.
        b: usize,
        /// Line frequency, Hz.
        frequency: f64,
        /// Smallest eigenvalue of the normalised matrix (coherences and phases) there.
        eigenvalue: f64,
    },
    /// A pair of the random reference cannot be used.
    PairUnusable {
        /// First DOF.
        a: usize,
        /// Second DOF.
        b: usize,
        /// Why.
        why: &'static str,
    },
}

impl core::fmt::Display for VibError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            VibError::Spec(e) => write!(f, "{e}"),
            VibError::NotPositiveSemidefinite {
                a,
                b,
                frequency,
                eigenvalue,
            } => write!(
                f,
                "random.pair {}: the reference spectral density matrix is not positive semi-definite at {frequency:.3} Hz (smallest eigenvalue of its coherence matrix {eigenvalue:.4})",
                crate::sdm::pair_name(*a, *b)
            ),
            VibError::PairUnusable { a, b, why } => {
                write!(f, "random.pair {}: {why}", crate::sdm::pair_name(*a, *b))
            }
            VibError::Record(e) => write!(f, "{e}"),
            VibError::FrfFile(e) => write!(f, "{e}"),
            VibError::NotPositive { field, value } => {
                write!(f, "{field} = {value}: must be finite and positive")
            }
            VibError::NotFraction { field, value } => {
                write!(f, "{field} = {value}: must be in (0, 1]")
            }
            VibError::EmptyBand { field, band } => {
                write!(f, "{field} = {band:?} Hz: must not be empty")
            }
            VibError::TooFewLines {
                field,
                band,
                resolution,
                min,
            } => write!(
                f,
                "{field} = {band:?} Hz: holds fewer than {min} lines at {resolution:.3} Hz resolution"
            ),
            VibError::OutsideFrfBand {
                field,
                band,
                identified,
                sweep,
            } => {
                let what = if *sweep { "the sweep" } else { "the band" };
                write!(
                    f,
                    "{field}: {what} {}..{} Hz must lie inside the identified band {identified:?} Hz",
                    band.0, band.1
                )
            }
            VibError::Sweep {
                low,
                high,
                octaves_per_minute,
                rate,
            } => write!(
                f,
                "sine: sweep {low}..{high} Hz at {octaves_per_minute} oct/min is not usable at {rate} Hz"
            ),
            VibError::NoLevelStep => f.write_str("levels: no level step"),
            VibError::TooFewAverages { averages, min } => write!(
                f,
                "identification.averages = {averages}: must be at least {min}: a 6×6 H1 needs at least {min} frames"
            ),
            VibError::TooFewFrames {
                rows,
                frames,
                frame,
                min,
                min_rows,
            } => write!(
                f,
                "drive: {rows} rows give {frames} frames of {frame}; a 6×6 H1 needs at least {min} ({min_rows} rows)"
            ),
            VibError::RowsMismatch { drive, response } => {
                write!(f, "response: has {response} rows, the drive has {drive}")
            }
            VibError::NonFiniteRow { record, row } => {
                write!(f, "{record}: row {row} is not finite")
            }
            VibError::EmptyRecord => f.write_str("twr.file: the record is empty"),
            VibError::FrfRate { measured, rate } => write!(
                f,
                "frf: was measured at {measured} Hz, the loop runs at {rate} Hz"
            ),
            VibError::FrfNoLine { frequency } => {
                write!(f, "frf: has no line at {frequency:.3} Hz")
            }
            VibError::FrfSingular { frequency } => write!(
                f,
                "frf: is singular at {frequency:.3} Hz (a DOF does not respond): identify again"
            ),
            VibError::Spectral { field, error } => write!(f, "{field}: {error}"),
            VibError::DriveRefused {
                iteration,
                rejection,
            } => write!(
                f,
                "the replication drive of iteration {iteration} is beyond the table; stopped before it played: {rejection}"
            ),
            VibError::DriveBeyondTable(r) => write!(f, "{r}"),
            VibError::Rig {
                phase,
                time,
                iteration,
                fault,
            } => {
                write!(f, "{phase} at t = {time:.3} s: ")?;
                if let Some(it) = iteration {
                    write!(f, "iteration {it}: ")?;
                }
                write!(f, "{fault}")
            }
            VibError::RigUnavailable { pass, reason } => {
                write!(f, "rig: the rig of pass {pass} could not be made: {reason}")
            }
        }
    }
}

impl std::error::Error for VibError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            VibError::Spec(e) => Some(e.as_ref()),
            VibError::Record(e) => Some(e),
            VibError::FrfFile(e) => Some(e),
            VibError::Spectral { error, .. } => Some(error),
            VibError::Rig { fault, .. } => Some(fault),
            _ => None,
        }
    }
}

impl From<SpecError> for VibError {
    fn from(e: SpecError) -> Self {
        VibError::Spec(Box::new(e))
    }
}

impl From<RecordError> for VibError {
    fn from(e: RecordError) -> Self {
        VibError::Record(e)
    }
}

/// A random or sine test refused by the drive pre-check: where its top level is written,
/// what was checked (nominal or from the identified FRF, how the drive was made), the
/// pre-check's rejection (every breach with its margin, and the largest scale of the drive
/// that passes), and the largest permissible level that scale gives.
#[derive(Clone, Debug, PartialEq)]
pub struct LevelRefusal {
    /// The test file.
    pub file: String,
    /// 1-based line of the level step (`None`: not written, the default schedule).
    pub line: Option<usize>,
    /// The field, e.g. `levels.steps[3]`.
    pub field: String,
    /// Its value as the file writes it, e.g. `[0, 120]`.
    pub value: String,
    /// The top level, dB.
    pub top_db: f64,
    /// `random` or `sine`.
    pub test: &'static str,
    /// True when the drive was predicted from the identified (or stored) FRF.
    pub identified: bool,
    /// The DOF whose drive the FRF raises most against the nominal drive, and by how much
    /// (identified only).
    pub cause: Option<(usize, f64)>,
    /// The pre-check's rejection; its `file` says what drive was checked.
    pub rejection: shaketable_motion::precheck::Rejection,
}

impl LevelRefusal {
    /// The largest level whose drive passes, dB: the top level plus 20·log10 of the
    /// largest scale, rounded down to 0.001 dB (so that the printed level itself passes);
    /// `None` when no scale passes.
    pub fn largest_level_db(&self) -> Option<f64> {
        self.rejection
            .detail
            .largest_scale
            .filter(|s| *s > 0.0)
            .map(|s| ((self.top_db + 20.0 * s.log10()) * 1e3).floor() / 1e3)
    }
}

impl core::fmt::Display for LevelRefusal {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        struct Problem<'a>(&'a LevelRefusal);
        impl core::fmt::Display for Problem<'_> {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                let r = self.0;
                write!(f, "{}", r.rejection)?;
                if let Some((d, k)) = r.cause {
                    write!(
                        f,
                        "\n  cause: the identified FRF asks most of {}: its drive is {k:.3}× the drive of a table that tracks its reference",
                        crate::DOF_NAMES.get(d).copied().unwrap_or("?")
                    )?;
                }
                match (r.largest_level_db(), r.rejection.detail.largest_scale) {
                    (Some(l), Some(s)) => {
                        write!(
                            f,
                            "\n  largest permissible level: {l:.3} dB (this step's {:.3} dB with the reference's amplitudes × {s:.4}",
                            r.top_db
                        )?;
                        if r.test == "random" {
                            write!(f, ", its PSDs × {:.4}", s * s)?;
                        }
                        f.write_str(")")
                    }
                    _ => f.write_str("\n  no level of this drive passes"),
                }
            }
        }
        shaketable_motion::located::write_located(
            f,
            &self.file,
            self.line.and_then(|l| u64::try_from(l).ok()),
            &self.field,
            Some(&self.value),
            &Problem(self),
        )
    }
}

impl std::error::Error for LevelRefusal {}

impl From<FrfFileError> for VibError {
    fn from(e: FrfFileError) -> Self {
        VibError::FrfFile(e)
    }
}

/// An FRF file ([`crate::frf::Frf::to_csv`]'s format) that does not read back: file, line
/// and what is wrong.
#[derive(Clone, Debug, PartialEq)]
pub struct FrfFileError {
    /// The file, as named.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// What is wrong.
    pub problem: FrfFileProblem,
}

impl core::fmt::Display for FrfFileError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}:{}: {}", self.file.display(), self.line, self.problem)
    }
}

impl std::error::Error for FrfFileError {}

/// What is wrong with an FRF file.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum FrfFileProblem {
    /// No text.
    Empty,
    /// The header comment lacks a key.
    NoKey {
        /// The key, e.g. `fs =`.
        key: &'static str,
    },
    /// A header key's value is not a number.
    NotANumber {
        /// The key.
        key: &'static str,
    },
    /// The header's band is not `LOW..HIGH Hz`.
    Band,
    /// Rate or frame length unusable.
    Unusable {
        /// Rate, Hz.
        fs: f64,
        /// Frame length.
        frame: usize,
    },
    /// The header's frame is not a power of two from 8 to `max`.
    Frame {
        /// The frame found.
        frame: f64,
        /// Longest allowed.
        max: usize,
    },
    /// No column header.
    NoColumnHeader,
    /// The column header has the wrong count.
    Columns {
        /// Columns found.
        found: usize,
    },
    /// A cell is not a number.
    NotNumeric,
    /// A row with the wrong count or non-finite values.
    Values {
        /// Values found.
        found: usize,
    },
    /// A frequency above the frame's Nyquist line.
    AboveNyquist {
        /// Hz.
        frequency: f64,
    },
    /// A frequency that is not a line of the frame.
    NotALine {
        /// Hz.
        frequency: f64,
        /// Frame length.
        frame: usize,
        /// Rate, Hz.
        fs: f64,
    },
    /// No lines.
    NoLines,
}

/// Columns of an FRF file: frequency, six coherences, 72 re/im.
pub(crate) const FRF_COLUMNS: usize = 1 + 6 + 72;

impl core::fmt::Display for FrfFileProblem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FrfFileProblem::Empty => f.write_str("empty"),
            FrfFileProblem::NoKey { key } => write!(f, "no `{key}` in the header comment"),
            FrfFileProblem::NotANumber { key } => write!(f, "`{key}` is not a number"),
            FrfFileProblem::Band => f.write_str("`band = LOW..HIGH Hz` expected"),
            FrfFileProblem::Unusable { fs, frame } => {
                write!(f, "fs = {fs} Hz and frame = {frame} are not usable")
            }
            FrfFileProblem::Frame { frame, max } => {
                write!(f, "frame = {frame}: must be a power of two from 8 to {max}")
            }
            FrfFileProblem::NoColumnHeader => f.write_str("no column header"),
            FrfFileProblem::Columns { found } => write!(
                f,
                "{found} columns, expected {FRF_COLUMNS} (frequency, 6 coherences, 72 re/im)"
            ),
            FrfFileProblem::NotNumeric => f.write_str("a value is not a number"),
            FrfFileProblem::Values { found } => {
                write!(f, "{found} values, expected {FRF_COLUMNS} finite")
            }
            FrfFileProblem::AboveNyquist { frequency } => {
                write!(f, "{frequency} Hz is above the frame's Nyquist line")
            }
            FrfFileProblem::NotALine {
                frequency,
                frame,
                fs,
            } => write!(
                f,
                "{frequency} Hz is not a line of a {frame}-point frame at {fs} Hz"
            ),
            FrfFileProblem::NoLines => f.write_str("no lines"),
        }
    }
}
