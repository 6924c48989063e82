//! The deployment TOML as one strict struct: `schema_version`, `[loop]`, `[lifecycle]`,
//! `[safety]`, `[calibration]`, `[telemetry]`, `[operator]`, `[console]`, the canbus crate's `[can]` and
//! the motion controller's `[controller]`. Unknown fields are errors; every error names the
//! field.
//!
//! Not real-time: parsing allocates. The runtime reads the validated values once, before the
//! loop starts.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use shaketable_canbus::config::{CanConfig, ConfigError, LoadReport, NetworkPlan};
use shaketable_canbus::standard::plan::{SigType, StdPlan};
use shaketable_kinematics::{Actuator, Table, Vector3};
use shaketable_vibration::array::{Array, ArrayError, Channel, AXIS_TOLERANCE};

use shaketable_motion::control::config::{ConfigError as ControllerConfigError, ControllerConfig};
pub use shaketable_motion::safety::SafetyConfig;

/// The schema version this build reads.
const SCHEMA_VERSION: u32 = 1;

/// Highest loop rate a deployment may ask for, Hz (the bus-load check decides what the
/// buses allow below it).
const MAX_RATE_HZ: f64 = 10_000.0;

/// Lowest loop rate, Hz: below it the loop delay alone destabilises the oil column and
/// the watchdogs' windows (below) hold fewer than five cycles.
pub const MIN_RATE_HZ: f64 = 100.0;

/// Longest feedback may be missing (`stale_cycles` periods) or the tracking error above
/// its bound (`tracking_error_cycles` periods) before the stop, s: the longest command
/// deadline a drive can have (a quarter of the longest accepted `can.heartbeat_timeout_ms`,
/// 1 s) and the longest period watchdog. A longer window would trip after the drives have
/// gone to their fault reaction on their own, so it would mean nothing. The default (5
/// cycles, 5 ms at 1 kHz) is what a real-time host should run; the wide end is for hosts
/// that stall, such as the emulated VM of the system stage.
pub const MAX_WATCHDOG_WINDOW_S: f64 = 0.25;

/// The accepted ranges of `[lifecycle]` and `[safety]` (docs/runtime.md, docs/safety.md):
/// `(field, low, low excluded, high, unit)`. Each bound keeps a phase finite (every
/// time-out at most a minute, ramps that reach home in bounded time) or a watchdog
/// meaningful (bounds small against the stroke and the workspace).
const RANGES: [(&str, f64, bool, f64, &str); 17] = [
    ("lifecycle.low_pressure_s", 0.0, true, 30.0, "s"),
    ("lifecycle.high_pressure_timeout_s", 0.0, true, 30.0, "s"),
    ("lifecycle.ramp_velocity", 0.001, false, 0.5, "m/s (rad/s)"),
    (
        "lifecycle.ramp_acceleration",
        0.01,
        false,
        10.0,
        "m/s² (rad/s²)",
    ),
    ("lifecycle.home_tolerance", 1e-6, false, 0.01, "m (rad)"),
    ("lifecycle.drive_state_timeout_s", 0.0, true, 10.0, "s"),
    ("lifecycle.pause_ramp_s", 0.0, true, 10.0, "s"),
    ("lifecycle.depressurise_s", 0.0, true, 60.0, "s"),
    ("safety.velocity_fraction", 0.01, false, 1.0, ""),
    ("safety.acceleration_fraction", 0.01, false, 1.0, ""),
    ("safety.force_fraction", 0.01, false, 1.0, ""),
    ("safety.spool_limit", 0.01, false, 1.0, ""),
    ("safety.platform_mismatch_m", 1e-4, false, 0.05, "m"),
    ("safety.platform_mismatch_rad", 1e-4, false, 0.05, "rad"),
    ("safety.tracking_error_m", 1e-4, false, 0.05, "m"),
    ("calibration.pressure_offset", -5e6, false, 5e6, "Pa"),
    ("safety.stroke_margin", 0.001, false, 0.5, "m"),
];

/// The range of `field` in [`RANGES`].
fn range_of(field: &str) -> Problem {
    let (low, low_open, high, unit) = RANGES
        .iter()
        .find(|r| r.0 == field)
        .map_or((0.0, true, f64::MAX, ""), |r| (r.1, r.2, r.3, r.4));
    Problem::Range {
        low,
        low_open,
        high,
        unit,
    }
}

/// `v` inside `field`'s range of [`RANGES`] (NaN is outside every range).
fn in_range(field: &str, shown: &str, v: f64) -> Result<(), DeploymentError> {
    let p = range_of(field);
    let Problem::Range {
        low,
        low_open,
        high,
        ..
    } = p
    else {
        return Ok(());
    };
    let above = if low_open { v > low } else { v >= low };
    if above && v <= high {
        Ok(())
    } else {
        Err(bad(shown, v, p))
    }
}

/// The default deployment (`configs/deployment.toml`), embedded.
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../../configs/deployment.toml");

/// A deployment error: the file, the line (when known), the dotted field, the value found
/// and what is wrong, so that a message reads
/// `deployment.toml: safety.velocity_fraction = 1.5: must be in (0, 1]`, like the test
/// file's [`shaketable_vibration::spec::SpecError`].
#[derive(Debug, Clone, PartialEq)]
pub struct DeploymentError {
    /// File the error is in (`None` for embedded or in-memory text).
    pub file: Option<PathBuf>,
    /// 1-based line, when known (syntax and schema errors of the parser); `u32` keeps the
    /// error within clippy's `result_large_err` size.
    pub line: Option<u32>,
    /// Dotted field path, e.g. `safety.stale_cycles`; empty when the parser's error names
    /// no field or the whole file is at fault.
    pub field: String,
    /// The value found, as text; `None` when it is missing or not one value.
    pub value: Option<String>,
    /// What is wrong.
    pub problem: Problem,
}

impl fmt::Display for DeploymentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let file: &dyn fmt::Display = match &self.file {
            Some(p) => &p.display(),
            None => &"deployment",
        };
        shaketable_motion::located::write_located(
            f,
            file,
            self.line.map(u64::from),
            &self.field,
            self.value.as_deref(),
            &self.problem,
        )
    }
}

impl std::error::Error for DeploymentError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match &self.problem {
            Problem::Controller(e) => Some(e.as_ref()),
            _ => None,
        }
    }
}

/// What is wrong with a field of a deployment; `Display` reads as the end of a sentence
/// about the field and its value ("must be …"), with the range that would be accepted.
#[derive(Debug, Clone, PartialEq)]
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
    /// A loop rate outside [`min`, `max`] Hz.
    Rate {
        /// Lowest rate, Hz.
        min: f64,
        /// Highest rate, Hz.
        max: f64,
    },
    /// Outside the open interval (`low`, `high`).
    Open {
        /// Lower bound (excluded).
        low: f64,
        /// Upper bound (excluded).
        high: f64,
    },
    /// Not in (0, 1].
    Fraction,
    /// A SCHED_FIFO priority outside `min…max`.
    Priority {
        /// Lowest priority.
        min: u8,
        /// Highest priority.
        max: u8,
    },
    /// Not finite and positive.
    NotPositive,
    /// A count below `min`.
    AtLeast {
        /// Smallest allowed.
        min: usize,
    },
    /// A count of cycles outside `1…max`: more than the watchdog window at the loop rate.
    Cycles {
        /// Largest count at this rate.
        max: usize,
        /// The window, ms.
        window_ms: f64,
        /// The loop rate, Hz.
        rate_hz: f64,
    },
    /// A count outside `min…max`.
    Between {
        /// Smallest allowed.
        min: usize,
        /// Largest allowed.
        max: usize,
    },
    /// Not finite.
    NotFinite,
    /// Outside the closed physical range [`min`, `max`] a plausibility check keeps its
    /// meaning in.
    Within {
        /// Smallest allowed.
        min: f64,
        /// Largest allowed.
        max: f64,
    },
    /// A period watchdog bound not above one loop period or above its maximum.
    PeriodBound {
        /// One loop period, ms (excluded).
        period_ms: f64,
        /// Largest allowed, ms.
        max_ms: f64,
    },
    /// Outside `low…high` (`low` excluded when `low_open`), in `unit`.
    Range {
        /// Lower bound.
        low: f64,
        /// True when `low` itself is refused.
        low_open: bool,
        /// Upper bound (included).
        high: f64,
        /// Unit, for the message ("" when none).
        unit: &'static str,
    },
    /// Not exactly one calibration entry for an actuator.
    Calibrations {
        /// The actuator.
        actuator: Actuator,
        /// Entries found.
        found: usize,
    },
    /// A calibration entry that names no actuator.
    NotAnActuator,
    /// A transducer zero whose range (±[`transducer_reach_m`] · span) does not cover the
    /// actuator's stroke.
    Stroke {
        /// The entry's span.
        span: f64,
        /// The transducer's reach at span 1, m.
        reach: f64,
        /// The actuator's stroke, m.
        stroke: (f64, f64),
    },
    /// The `[controller]` section is refused (the motion controller's own words, which are
    /// about the field's value; the field is the error's). Boxed: every other problem is
    /// small.
    Controller(Box<ControllerConfigError>),
    /// A standard position signal whose range does not cover the stroke.
    StrokeCover {
        /// What the signal can read, m.
        range: (f64, f64),
        /// The actuator's stroke, m.
        stroke: (f64, f64),
    },
    /// Refused with one profile's deployment (standard or own), and why.
    Standard(&'static str),
    /// The control accelerometer array is refused (`vibration::array`'s words: a count, a
    /// non-unit axis, a rank-deficient or ill-conditioned geometry with its singular value).
    Array(ArrayError),
    /// Not a socket address `IP:PORT` (an IPv4 or bracketed IPv6 literal; no host names).
    SocketAddress,
    /// The sensor node's `array_channels` is not the `[[accelerometer]]` count.
    ArrayChannels {
        /// `[[accelerometer]]` entries.
        accelerometers: usize,
    },
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::Toml(m) => f.write_str(m),
            Problem::Unreadable { message, .. } => write!(f, "cannot be read: {message}"),
            Problem::SchemaVersion { reads } => {
                write!(f, "must be {reads}, the schema version this build reads")
            }
            Problem::Rate { min, max } => write!(f, "must be in [{min}, {max}] Hz"),
            Problem::Open { low, high } => write!(f, "must be in ({low}, {high})"),
            Problem::Fraction => f.write_str("must be in (0, 1]"),
            Problem::Priority { min, max } => write!(f, "must be {min}…{max}"),
            Problem::NotPositive => f.write_str("must be a positive number"),
            Problem::AtLeast { min } => write!(f, "must be at least {min}"),
            Problem::Between { min, max } => write!(f, "must be between {min} and {max}"),
            Problem::PeriodBound { period_ms, max_ms } => write!(
                f,
                "must be more than one loop period ({period_ms} ms) and at most {max_ms} ms"
            ),
            Problem::Within { min, max } => write!(f, "must be within {min} and {max}"),
            Problem::Cycles {
                max,
                window_ms,
                rate_hz,
            } => write!(
                f,
                "must be between 1 and {max} (at most {window_ms} ms at {rate_hz} Hz)"
            ),
            Problem::NotFinite => f.write_str("must be finite"),
            Problem::Range {
                low,
                low_open,
                high,
                unit,
            } => {
                let open = if *low_open { '(' } else { '[' };
                let sep = if unit.is_empty() { "" } else { " " };
                write!(f, "must be in {open}{low}, {high}]{sep}{unit}")
            }
            Problem::Calibrations { actuator, found } => {
                write!(f, "needs exactly one entry for {actuator} (found {found})")
            }
            Problem::NotAnActuator => f.write_str("is not an actuator (S1 … T3)"),
            Problem::Stroke {
                span,
                reach,
                stroke,
            } => write!(
                f,
                "with span {span} the transducer's ±{reach} m range does not cover the stroke \
                 {}…{} m",
                stroke.0, stroke.1
            ),
            Problem::Controller(e) => f.write_str(&e.message),
            Problem::Standard(m) => f.write_str(m),
            Problem::Array(e) => write!(f, "{e}"),
            Problem::SocketAddress => f.write_str(
                "must be a socket address IP:PORT such as \"127.0.0.1:8080\" (an IP literal, \
                 not a host name; port 0 picks a free port)",
            ),
            Problem::ArrayChannels { accelerometers } => write!(
                f,
                "must equal the [[accelerometer]] count, {accelerometers}: the sensor node \
                 sends the array's raw channels in its TPDO3 and the controller reconstructs \
                 the control point from them (0 = no array)"
            ),
            Problem::StrokeCover { range, stroke } => write!(
                f,
                "the position signal reads {:.4}…{:.4} m (offset + scale · count over its \
                 type), which does not cover the stroke {}…{} m",
                range.0, range.1, stroke.0, stroke.1
            ),
        }
    }
}

/// An error about `field` with its `value`.
fn bad(field: impl Into<String>, value: impl fmt::Display, problem: Problem) -> DeploymentError {
    DeploymentError {
        file: None,
        line: None,
        field: field.into(),
        value: Some(value.to_string()),
        problem,
    }
}

/// An error about `field` as a whole (no one value to show).
fn whole(field: impl Into<String>, problem: Problem) -> DeploymentError {
    DeploymentError {
        file: None,
        line: None,
        field: field.into(),
        value: None,
        problem,
    }
}

/// The parser's error, at its line in `text`.
fn toml_error(text: &str, e: &toml::de::Error) -> DeploymentError {
    // The parser names neither the field nor the value of a type error: both from the line.
    let site = e
        .span()
        .map(|s| shaketable_kinematics::config::TomlSite::at(text, s.start));
    DeploymentError {
        file: None,
        line: site
            .as_ref()
            .map(|s| u32::try_from(s.line).unwrap_or(u32::MAX)),
        field: site.as_ref().map(|s| s.field.clone()).unwrap_or_default(),
        value: site.and_then(|s| s.value),
        problem: Problem::Toml(e.message().to_string()),
    }
}

/// The 1-based line of the dotted `field` (`safety.stale_cycles`,
/// `calibration.actuator[2].span`) in `text`, when the file sets it: validation errors come
/// from the parsed values, which have forgotten their lines.
fn line_of(text: &str, field: &str) -> Option<u32> {
    let (section, key) = field.rsplit_once('.')?;
    let (section, nth) = match section.split_once('[') {
        Some((s, rest)) => (s, rest.trim_end_matches(']').parse::<usize>().ok()?),
        None => (section, 0),
    };
    let mut seen = 0;
    let mut inside = false;
    for (i, l) in text.lines().enumerate() {
        let t = l.trim();
        if t.starts_with('[') {
            let name = t.trim_matches(|c| c == '[' || c == ']').trim();
            inside = name == section && {
                seen += 1;
                seen == nth + 1
            };
            continue;
        }
        let is_key = t
            .strip_prefix(key)
            .is_some_and(|r| r.trim_start().starts_with('='));
        if inside && is_key {
            return u32::try_from(i + 1).ok();
        }
    }
    None
}

/// `path` cannot be read.
fn unreadable(path: &Path, e: &std::io::Error) -> DeploymentError {
    DeploymentError {
        file: Some(path.to_path_buf()),
        line: None,
        field: String::new(),
        value: None,
        problem: Problem::Unreadable {
            kind: e.kind(),
            message: e.to_string(),
        },
    }
}

/// Reach of the position transducer at span 1 on either side of its zero, m (the drive
/// profile's count range).
fn transducer_reach_m() -> f64 {
    shaketable_canbus::profile::POSITION_LIMIT as f64
        * shaketable_canbus::profile::POSITION_M_PER_COUNT
}

/// `[loop]`: the fixed-rate loop and its real-time settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Control rate, Hz (default 1000; the bus-load check decides what the buses allow).
    pub rate_hz: f64,
    /// Part of the period the cycle waits for feedback after SYNC, 0 < f < 1 (default 0.5).
    #[serde(default = "d_feedback_fraction")]
    pub(crate) feedback_fraction: f64,
    /// SCHED_FIFO priority 1–99 for the loop thread; absent = normal scheduling.
    #[serde(default)]
    pub fifo_priority: Option<u8>,
    /// CPUs the loop thread is pinned to; empty = no pinning.
    #[serde(default)]
    pub cpu_affinity: Vec<usize>,
    /// Lock all pages in RAM (mlockall) before the loop starts (default true).
    #[serde(default = "d_true")]
    pub mlockall: bool,
    /// Refuse to start when a requested real-time setting is not permitted (default false:
    /// warn and go on; set true on the rack PC).
    #[serde(default)]
    pub require_realtime: bool,
    /// Period watchdog: a period (wake-up to wake-up) longer than this is an emergency stop,
    /// ms; more than one period, at most [`MAX_PERIOD_MS`] and a quarter of
    /// `can.heartbeat_timeout_ms`. Absent: three periods, within that range where the rate
    /// allows ([`Deployment::max_period_s`]).
    #[serde(default)]
    pub(crate) max_period_ms: Option<f64>,
}

/// Largest `loop.max_period_ms` in any deployment, ms. Within it the bound is also at most
/// the drives' own command deadline, a quarter of `can.heartbeat_timeout_ms`
/// (`shaketable_canbus::device::COMMAND_DEADLINE_MIN_NS`): a longer silence has faulted the
/// drives first, so a larger bound would mean nothing.
pub const MAX_PERIOD_MS: f64 = 250.0;

impl Deployment {
    /// The period watchdog's largest allowed bound here, ms: [`MAX_PERIOD_MS`], and no more
    /// than a quarter of the heartbeat consumer time.
    fn max_period_limit_ms(&self) -> f64 {
        MAX_PERIOD_MS.min(f64::from(self.can.heartbeat_timeout_ms) / 4.0)
    }

    /// The period watchdog's bound, s: `loop.max_period_ms`, or by default three periods but
    /// no more than [`Self::max_period_limit_ms`] (and never less than 1.5 periods).
    pub fn max_period_s(&self) -> f64 {
        let period = 1.0 / self.loop_.rate_hz;
        match self.loop_.max_period_ms {
            Some(ms) => ms * 1e-3,
            None => (3.0 * period)
                .min(self.max_period_limit_ms() * 1e-3)
                .max(1.5 * period),
        }
    }
}

/// `[lifecycle]`: timings of the start-up and shut-down sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LifecycleConfig {
    /// Time in the low-pressure stage before the high stage is switched on, s.
    #[serde(default = "d_low_s")]
    pub(crate) low_pressure_s: f64,
    /// Longest wait for the power unit's "pressure ok" after the high stage, s.
    #[serde(default = "d_high_s")]
    pub(crate) high_pressure_timeout_s: f64,
    /// Platform speed limit while homing and stopping, per coordinate, m/s (rad/s for angles).
    #[serde(default = "d_ramp_v")]
    pub(crate) ramp_velocity: f64,
    /// Acceleration limit while homing and stopping, m/s² (rad/s²).
    #[serde(default = "d_ramp_a")]
    pub(crate) ramp_acceleration: f64,
    /// Home reached when every coordinate is within this of home, m (rad).
    #[serde(default = "d_home_tol")]
    pub(crate) home_tolerance: f64,
    /// Longest a drive may take to reach a requested state, s.
    #[serde(default = "d_state_timeout")]
    pub(crate) drive_state_timeout_s: f64,
    /// Time to ramp the profile clock to zero on pause (and back on resume), s.
    #[serde(default = "d_pause_ramp")]
    pub(crate) pause_ramp_s: f64,
    /// Time with the drives holding and the dump valve open before finalizing, s.
    #[serde(default = "d_depress_s")]
    pub depressurise_s: f64,
}

/// One actuator's position transducer and pressure calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuatorCalibration {
    /// Actuator name, S1 … T3.
    name: String,
    /// Actuator length at transducer reading zero, m.
    zero: f64,
    /// Metres of length per metre of transducer reading (nominally 1).
    #[serde(default = "d_one")]
    span: f64,
    /// Added to the chamber A reading, Pa.
    #[serde(default)]
    pressure_a_offset: f64,
    /// Added to the chamber B reading, Pa.
    #[serde(default)]
    pressure_b_offset: f64,
}

/// Pose of the platform sensor's frame in the platform frame (translation m, roll/pitch/yaw
/// rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct SensorFrame {
    /// Sensor origin in platform axes, m.
    #[serde(default)]
    pub(crate) translation: [f64; 3],
    /// Sensor axes relative to platform axes, roll/pitch/yaw, rad.
    #[serde(default)]
    pub(crate) rotation: [f64; 3],
}

/// `[calibration]`: applied when frames are decoded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub(crate) struct CalibrationConfig {
    /// One entry per actuator, S1 … T3 (all six); none with the standard profile (each
    /// signal of `[[can.actuator]]` has its own scale and offset).
    #[serde(default)]
    actuator: Vec<ActuatorCalibration>,
    /// The platform sensor's frame relative to the platform frame.
    #[serde(default)]
    pub(crate) platform_sensor: SensorFrame,
}

/// `[telemetry]`: the per-cycle record file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TelemetryConfig {
    /// Directory the `.npy` file, its `.json` metadata and the event log go to.
    #[serde(default = "d_tel_dir")]
    pub directory: String,
    /// Records the queue between the loop and the writer thread holds.
    #[serde(default = "d_tel_cap")]
    pub queue_capacity: usize,
}

/// `[operator]`: the local operator socket.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorConfig {
    /// Unix-domain socket path (mode 0660: owner and group only). Empty = no socket.
    #[serde(default = "d_sock")]
    pub socket: String,
}

/// `[console]`: the live web console (docs/console.md). Off unless `listen` is set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsoleConfig {
    /// Socket address `IP:PORT` the console listens on, e.g. `"127.0.0.1:8080"` (the
    /// documented value; port 0 picks a free one). Absent or empty: no console. A
    /// non-loopback address is taken only as written, with a warning at start.
    #[serde(default)]
    pub listen: String,
    /// Frames per second the page gets, Hz ([`CONSOLE_UPDATE_HZ`]); at most the loop rate.
    #[serde(default = "d_console_hz")]
    pub update_hz: f64,
    /// Where the operator token is written (mode 0600). Empty: `console.token` in the run's
    /// telemetry directory, or `shaketable-console-<pid>.token` in the temporary directory
    /// when the run writes no telemetry.
    #[serde(default)]
    pub token_file: String,
    /// Viewers streaming at once ([`CONSOLE_MAX_VIEWERS`]); one more is refused with 503.
    #[serde(default = "d_console_viewers")]
    pub max_viewers: usize,
}

impl Default for ConsoleConfig {
    fn default() -> Self {
        ConsoleConfig {
            listen: String::new(),
            update_hz: d_console_hz(),
            token_file: String::new(),
            max_viewers: d_console_viewers(),
        }
    }
}

/// The range of `[console] update_hz`, Hz: the page needs 20 updates/s for a live view;
/// above 100 a browser redraws no faster.
pub const CONSOLE_UPDATE_HZ: (f64, f64) = (20.0, 100.0);

/// The range of `[console] max_viewers`.
pub const CONSOLE_MAX_VIEWERS: (usize, usize) = (1, 64);

/// The documented `[console] listen` value: loopback only.
pub const CONSOLE_DEFAULT_LISTEN: &str = "127.0.0.1:8080";

impl ConsoleConfig {
    /// The validated listen address (`None`: no console).
    pub fn address(&self) -> Result<Option<std::net::SocketAddr>, DeploymentError> {
        if self.listen.trim().is_empty() {
            return Ok(None);
        }
        self.listen
            .trim()
            .parse::<std::net::SocketAddr>()
            .map(Some)
            .map_err(|_| bad("console.listen", &self.listen, Problem::SocketAddress))
    }

    /// Checks every field against its range; `rate_hz` is the loop rate.
    pub fn validate(&self, rate_hz: f64) -> Result<(), DeploymentError> {
        self.address()?;
        let (lo, hi) = CONSOLE_UPDATE_HZ;
        let hi = hi.min(rate_hz.max(lo));
        if !(lo..=hi).contains(&self.update_hz) {
            return Err(bad(
                "console.update_hz",
                self.update_hz,
                Problem::Within { min: lo, max: hi },
            ));
        }
        let (lo, hi) = CONSOLE_MAX_VIEWERS;
        if !(lo..=hi).contains(&self.max_viewers) {
            return Err(bad(
                "console.max_viewers",
                self.max_viewers,
                Problem::Between { min: lo, max: hi },
            ));
        }
        if self.token_file.contains('\0') {
            return Err(bad(
                "console.token_file",
                &self.token_file,
                Problem::Standard("must be a path without NUL bytes"),
            ));
        }
        Ok(())
    }
}

/// One `[[accelerometer]]`: a single-axis channel of the control accelerometer array.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelerometerConfig {
    /// Position from P in the platform frame, m (each component within ±[`MAX_ARRAY_REACH_M`]).
    pub position: [f64; 3],
    /// Sensitive axis in the platform frame: a unit vector within
    /// [`shaketable_vibration::array::AXIS_TOLERANCE`] (normalised).
    pub axis: [f64; 3],
}

/// Largest |component| of an accelerometer position, m: beyond it the sensor is not on a
/// platform of this class.
pub const MAX_ARRAY_REACH_M: f64 = 5.0;

/// The whole deployment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// File schema version; this build reads [`SCHEMA_VERSION`].
    schema_version: u32,
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
    /// `[lifecycle]`.
    #[serde(default = "d_lifecycle")]
    pub lifecycle: LifecycleConfig,
    /// `[safety]`.
    #[serde(default = "SafetyConfig::default")]
    pub safety: SafetyConfig,
    /// `[calibration]` (own profile; absent with the standard profile).
    #[serde(default)]
    pub(crate) calibration: CalibrationConfig,
    /// `[telemetry]`.
    #[serde(default = "d_telemetry")]
    pub telemetry: TelemetryConfig,
    /// `[operator]`.
    #[serde(default = "d_operator")]
    pub operator: OperatorConfig,
    /// `[console]`, the live web console (off when absent).
    #[serde(default)]
    pub console: ConsoleConfig,
    /// `[can]`, read by the canbus crate.
    pub can: CanConfig,
    /// `[controller]`, the motion controller's section (its defaults when absent).
    #[serde(default)]
    pub controller: ControllerConfig,
    /// `[[accelerometer]]`: the control accelerometer array (docs/vibration.md, "Control
    /// sensor and plant"). None: the platform sensor's six pose accelerations are the
    /// control point's (the 6-channel case).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub accelerometer: Vec<AccelerometerConfig>,
    /// The directory of the deployment file: a standard deployment's EDS paths are relative
    /// to it (the working directory for in-memory text).
    #[serde(skip)]
    base_dir: Option<PathBuf>,
}

/// The validated network of a deployment: the project's own drive profile or the standard
/// CiA 408 / 406 / 401 profile.
#[derive(Debug, Clone, PartialEq)]
pub enum Plan {
    /// The project's own drives and sensor/I/O node.
    Own(NetworkPlan),
    /// Standard devices, validated against their EDS files.
    Standard(Box<StdPlan>),
}

impl Plan {
    /// Worst-case load of every bus.
    pub fn load_report(&self) -> LoadReport {
        match self {
            Plan::Own(p) => p.load_report(),
            Plan::Standard(p) => p.load_report(),
        }
    }
    /// Per runtime node (S1…T3, then the sensor/I/O node: `hardware::node_index` order) the
    /// `(name, interface)` of the buses its devices sit on, in deployment order without
    /// repeats (one on the own profile; a standard actuator's valve and position sensor, or
    /// its I/O modules, may sit on two).
    pub fn node_buses(&self) -> [Vec<(String, String)>; crate::tap::NODES] {
        let mut out: [Vec<(String, String)>; crate::tap::NODES] = Default::default();
        let mut add = |k: usize, b: (String, String)| {
            if let Some(v) = out.get_mut(k) {
                if !v.contains(&b) {
                    v.push(b);
                }
            }
        };
        match self {
            Plan::Own(p) => {
                for b in &p.buses {
                    for n in &b.nodes {
                        add(
                            crate::hardware::node_index(n.role),
                            (b.config.name.clone(), b.config.interface.clone()),
                        );
                    }
                }
            }
            Plan::Standard(p) => {
                for (i, n) in p.nodes.iter().enumerate() {
                    if let Some(b) = p.buses.get(n.bus) {
                        add(
                            crate::hardware::node_index(crate::standard::role_of(p, i)),
                            (b.name.clone(), b.interface.clone()),
                        );
                    }
                }
            }
        }
        out
    }

    /// `(name, interface)` of every bus, in deployment order.
    pub fn bus_names(&self) -> Vec<(String, String)> {
        match self {
            Plan::Own(p) => p
                .buses
                .iter()
                .map(|b| (b.config.name.clone(), b.config.interface.clone()))
                .collect(),
            Plan::Standard(p) => p
                .buses
                .iter()
                .map(|b| (b.name.clone(), b.interface.clone()))
                .collect(),
        }
    }
}

fn d_true() -> bool {
    true
}
fn d_one() -> f64 {
    1.0
}
fn d_feedback_fraction() -> f64 {
    0.5
}
fn d_low_s() -> f64 {
    0.5
}
fn d_high_s() -> f64 {
    2.0
}
fn d_ramp_v() -> f64 {
    0.05
}
fn d_ramp_a() -> f64 {
    0.2
}
fn d_home_tol() -> f64 {
    5e-4
}
fn d_state_timeout() -> f64 {
    0.5
}
fn d_pause_ramp() -> f64 {
    1.0
}
fn d_depress_s() -> f64 {
    0.2
}
fn d_tel_dir() -> String {
    "telemetry".into()
}
fn d_tel_cap() -> usize {
    8192
}
fn d_sock() -> String {
    String::new()
}
fn d_console_hz() -> f64 {
    50.0
}
fn d_console_viewers() -> usize {
    32
}
fn d_lifecycle() -> LifecycleConfig {
    LifecycleConfig {
        low_pressure_s: d_low_s(),
        high_pressure_timeout_s: d_high_s(),
        ramp_velocity: d_ramp_v(),
        ramp_acceleration: d_ramp_a(),
        home_tolerance: d_home_tol(),
        drive_state_timeout_s: d_state_timeout(),
        pause_ramp_s: d_pause_ramp(),
        depressurise_s: d_depress_s(),
    }
}
fn d_telemetry() -> TelemetryConfig {
    TelemetryConfig {
        directory: d_tel_dir(),
        queue_capacity: d_tel_cap(),
    }
}
fn d_operator() -> OperatorConfig {
    OperatorConfig { socket: d_sock() }
}

/// Largest `[telemetry] queue_capacity`, records.
pub const MAX_TELEMETRY_QUEUE: usize = 1 << 17;

/// Actuator names in order (the one [`Actuator`] type's).
const NAMES: [&str; 6] = Actuator::NAMES;

/// Calibration of one actuator in a form the cycle uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calib {
    /// Length at reading zero, m.
    pub zero: f64,
    /// Span.
    pub span: f64,
    /// Pressure offsets A, B, Pa.
    pub pressure_offset: [f64; 2],
}

impl Deployment {
    /// Parses deployment TOML text (strict: unknown fields are errors) and validates it.
    pub fn from_toml(text: &str) -> Result<Deployment, DeploymentError> {
        let d: Deployment = toml::from_str(text).map_err(|e| toml_error(text, &e))?;
        d.validate().map_err(|e| DeploymentError {
            line: e.line.or_else(|| line_of(text, &e.field)),
            ..e
        })?;
        Ok(d)
    }

    /// Reads and validates a deployment file; errors name the file and the field.
    pub fn from_path(path: &Path) -> Result<Deployment, DeploymentError> {
        let text = std::fs::read_to_string(path).map_err(|e| unreadable(path, &e))?;
        let mut d = Deployment::from_toml(&text).map_err(|e| DeploymentError {
            file: Some(path.to_path_buf()),
            ..e
        })?;
        d.base_dir = Some(
            path.parent()
                .map_or_else(|| PathBuf::from("."), Path::to_path_buf),
        );
        Ok(d)
    }

    /// True for a standard-profile deployment (its nodes name `profile = "cia408"` …).
    pub fn is_standard(&self) -> bool {
        self.can.is_standard()
    }

    /// Validates `[can]` against the loop rate (bus-load budget included) into the plan of
    /// its profile: the own profile's network, or the standard plan validated against the
    /// EDS files (relative to the deployment file's directory).
    pub fn plan(&self) -> Result<Plan, ConfigError> {
        if self.is_standard() {
            let dir = self.base_dir.clone().unwrap_or_else(|| PathBuf::from("."));
            StdPlan::build(&self.can, self.loop_.rate_hz, &dir).map(|p| Plan::Standard(Box::new(p)))
        } else {
            self.network().map(Plan::Own)
        }
    }

    /// The embedded default deployment.
    pub fn default_deployment() -> Result<Deployment, DeploymentError> {
        Deployment::from_toml(DEFAULT_DEPLOYMENT)
    }

    /// Field-level validation beyond the types.
    /// The plausibility checks' bounds (docs/safety.md, "Plausibility"): each within the
    /// physical range it keeps its meaning in. Below a range's minimum a check trips on the
    /// healthy rig's noise, latency and calibration; above its maximum it no longer sees the
    /// fault it is there for before the excursion it is meant to prevent.
    fn validate_plausibility(&self) -> Result<(), DeploymentError> {
        let s = &self.safety;
        for (field, v, min, max) in [
            // A transducer reads to 0.1 µm and the platform sensor to ~10 µm; the pose check
            // already takes 5 mm.
            ("safety.length_mismatch_m", s.length_mismatch_m, 2e-4, 5e-3),
            // At least a few cycles of 1 kHz; longer windows let a wrong gain add up.
            (
                "safety.valve_model_window_s",
                s.valve_model_window_s,
                0.01,
                0.5,
            ),
            (
                "safety.valve_model_tolerance_m",
                s.valve_model_tolerance_m,
                2e-4,
                5e-3,
            ),
            (
                "safety.valve_model_gain_tolerance",
                s.valve_model_gain_tolerance,
                0.1,
                0.9,
            ),
            // The valve balance is within ~2 % on the healthy rig; a failed chamber
            // transducer puts it half the span out.
            (
                "safety.pressure_balance_tolerance",
                s.pressure_balance_tolerance,
                0.05,
                0.4,
            ),
            (
                "safety.supply_pressure_min_fraction",
                s.supply_pressure_min_fraction,
                0.5,
                0.95,
            ),
        ] {
            if !(v >= min && v <= max) {
                return Err(bad(field, v, Problem::Within { min, max }));
            }
        }
        // At most 50 ms of persistence at the loop rate (validated before this).
        let max = ((0.05 * self.loop_.rate_hz) as usize).max(1);
        let n = s.plausibility_cycles as usize;
        if !(1..=max).contains(&n) {
            return Err(bad(
                "safety.plausibility_cycles",
                n,
                Problem::Between { min: 1, max },
            ));
        }
        let period = 1.0 / self.loop_.rate_hz;
        if s.valve_model_window_s < 2.0 * period {
            return Err(bad(
                "safety.valve_model_window_s",
                s.valve_model_window_s,
                Problem::Within {
                    min: 2.0 * period,
                    max: 0.5,
                },
            ));
        }
        Ok(())
    }

    fn validate(&self) -> Result<(), DeploymentError> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(bad(
                "schema_version",
                self.schema_version,
                Problem::SchemaVersion {
                    reads: SCHEMA_VERSION,
                },
            ));
        }
        let l = &self.loop_;
        if !(l.rate_hz >= MIN_RATE_HZ && l.rate_hz <= MAX_RATE_HZ) {
            return Err(bad(
                "loop.rate_hz",
                l.rate_hz,
                Problem::Rate {
                    min: MIN_RATE_HZ,
                    max: MAX_RATE_HZ,
                },
            ));
        }
        if !(l.feedback_fraction > 0.0 && l.feedback_fraction < 1.0) {
            return Err(bad(
                "loop.feedback_fraction",
                l.feedback_fraction,
                Problem::Open {
                    low: 0.0,
                    high: 1.0,
                },
            ));
        }
        if let Some(p) = l.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(bad(
                    "loop.fifo_priority",
                    p,
                    Problem::Priority { min: 1, max: 99 },
                ));
            }
        }
        // The period watchdog's bound (#14 link faults): above one period, at most
        // MAX_PERIOD_MS and the drives' own command deadline.
        if let Some(ms) = l.max_period_ms {
            let period_ms = 1e3 / l.rate_hz;
            let max_ms = self.max_period_limit_ms();
            if !(ms.is_finite() && ms > period_ms && ms <= max_ms) {
                return Err(bad(
                    "loop.max_period_ms",
                    ms,
                    Problem::PeriodBound { period_ms, max_ms },
                ));
            }
        }
        let lc = &self.lifecycle;
        let s = &self.safety;
        for (f, v) in [
            ("lifecycle.low_pressure_s", lc.low_pressure_s),
            (
                "lifecycle.high_pressure_timeout_s",
                lc.high_pressure_timeout_s,
            ),
            ("lifecycle.ramp_velocity", lc.ramp_velocity),
            ("lifecycle.ramp_acceleration", lc.ramp_acceleration),
            ("lifecycle.home_tolerance", lc.home_tolerance),
            ("lifecycle.drive_state_timeout_s", lc.drive_state_timeout_s),
            ("lifecycle.pause_ramp_s", lc.pause_ramp_s),
            ("lifecycle.depressurise_s", lc.depressurise_s),
        ] {
            in_range(f, f, v)?;
        }
        // The margin's upper bound is the table's (half the shortest stroke,
        // `check_against_table`); here only that it is a margin at all.
        in_range(
            "safety.stroke_margin",
            "safety.stroke_margin",
            s.stroke_margin,
        )?;
        for (f, v) in [
            ("safety.velocity_fraction", s.velocity_fraction),
            ("safety.acceleration_fraction", s.acceleration_fraction),
            ("safety.force_fraction", s.force_fraction),
            ("safety.spool_limit", s.spool_limit),
            ("safety.platform_mismatch_m", s.platform_mismatch_m),
            ("safety.platform_mismatch_rad", s.platform_mismatch_rad),
            ("safety.tracking_error_m", s.tracking_error_m),
        ] {
            in_range(f, f, v)?;
        }
        // Counts of cycles: at least one, and no longer than the watchdog window at this
        // rate (5 cycles at 100 Hz, 50 at 1 kHz).
        let max_cycles = (MAX_WATCHDOG_WINDOW_S * l.rate_hz + 1e-9).floor() as usize;
        for (f, v) in [
            ("safety.stale_cycles", s.stale_cycles),
            ("safety.tracking_error_cycles", s.tracking_error_cycles),
        ] {
            let n = usize::try_from(v).unwrap_or(usize::MAX);
            if !(1..=max_cycles).contains(&n) {
                return Err(bad(
                    f,
                    v,
                    Problem::Cycles {
                        max: max_cycles,
                        window_ms: MAX_WATCHDOG_WINDOW_S * 1e3,
                        rate_hz: l.rate_hz,
                    },
                ));
            }
        }
        self.validate_plausibility()?;
        self.accelerometer_array()?;
        if self.is_standard() {
            return self.validate_standard();
        }
        self.validate_array_channels()?;
        self.validate_calibration()?;
        self.validate_tail()
    }

    /// The own profile's sensor node carries the array's raw channels (TPDO3): its
    /// `array_channels` must be the `[[accelerometer]]` count, so that the controller
    /// reconstructs the control point from every channel of the array and from nothing else.
    fn validate_array_channels(&self) -> Result<(), DeploymentError> {
        let n = self.accelerometer.len();
        let sensor = self
            .can
            .nodes
            .iter()
            .enumerate()
            .find(|(_, c)| c.kind == shaketable_canbus::config::NodeKind::SensorIo);
        let Some((i, c)) = sensor else {
            return Ok(());
        };
        let configured = c.array_channels.unwrap_or(0);
        if usize::try_from(configured).ok() != Some(n) {
            let value = c
                .array_channels
                .map_or_else(|| "absent (0)".to_string(), |v| v.to_string());
            return Err(bad(
                format!("can.node[{i}].array_channels"),
                value,
                Problem::ArrayChannels { accelerometers: n },
            ));
        }
        Ok(())
    }

    /// The control accelerometer array of `[[accelerometer]]`, validated and factored
    /// (`None` without one: the 6-channel case). Errors name the channel's field.
    pub fn accelerometer_array(&self) -> Result<Option<Array>, DeploymentError> {
        if self.accelerometer.is_empty() {
            return Ok(None);
        }
        let mut channels = Vec::with_capacity(self.accelerometer.len());
        for (i, a) in self.accelerometer.iter().enumerate() {
            let show = |v: &[f64; 3]| format!("[{}, {}, {}]", v[0], v[1], v[2]);
            if !a
                .position
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_ARRAY_REACH_M)
            {
                return Err(bad(
                    format!("accelerometer[{i}].position"),
                    show(&a.position),
                    Problem::Within {
                        min: -MAX_ARRAY_REACH_M,
                        max: MAX_ARRAY_REACH_M,
                    },
                ));
            }
            let c = Channel {
                position: Vector3::from(a.position),
                axis: Vector3::from(a.axis),
            };
            let norm = c.axis.norm();
            if !(norm.is_finite() && (norm - 1.0).abs() <= AXIS_TOLERANCE) {
                return Err(bad(
                    format!("accelerometer[{i}].axis"),
                    show(&a.axis),
                    Problem::Array(ArrayError::Axis { channel: i, norm }),
                ));
            }
            channels.push(c);
        }
        Array::new(&channels).map(Some).map_err(|e| {
            bad(
                "accelerometer",
                format_args!("{} channels", channels.len()),
                Problem::Array(e),
            )
        })
    }

    /// What a standard deployment needs beyond the common checks: no `[[calibration.actuator]]`
    /// (each signal has its scale and offset) and no platform sensor for the estimator.
    fn validate_standard(&self) -> Result<(), DeploymentError> {
        if let Some(a) = self.calibration.actuator.first() {
            return Err(bad(
                "calibration.actuator[0].name",
                format_args!("{:?}", a.name),
                Problem::Standard(
                    "a standard deployment scales each signal of [[can.actuator]] itself \
                     (SI = offset + scale · count): remove [[calibration.actuator]]",
                ),
            ));
        }
        let uses_sensor = toml::Value::try_from(self.controller)
            .ok()
            .and_then(|v| {
                v.get("estimator")
                    .and_then(|e| e.get("use_platform_sensor"))
                    .and_then(toml::Value::as_bool)
            })
            .unwrap_or(true);
        if uses_sensor {
            return Err(bad(
                "controller.estimator.use_platform_sensor",
                true,
                Problem::Standard(
                    "must be false with standard devices: CiA has no 6-DOF pose sensor, the \
                     platform estimate is the FK of the measured lengths",
                ),
            ));
        }
        self.validate_tail()
    }

    fn validate_calibration(&self) -> Result<(), DeploymentError> {
        let c = &self.calibration;
        if c.actuator.is_empty() {
            return Err(whole(
                "calibration",
                Problem::Standard(
                    "missing section `calibration`: the project's own drives need one \
                     [[calibration.actuator]] per actuator S1 … T3 (zero, span, pressure \
                     offsets)",
                ),
            ));
        }
        for actuator in Actuator::ALL {
            let found = c
                .actuator
                .iter()
                .filter(|a| a.name == actuator.name())
                .count();
            if found != 1 {
                return Err(whole(
                    "calibration.actuator",
                    Problem::Calibrations { actuator, found },
                ));
            }
        }
        for (i, a) in c.actuator.iter().enumerate() {
            if !NAMES.contains(&a.name.as_str()) {
                return Err(bad(
                    format!("calibration.actuator[{i}].name"),
                    format_args!("{:?}", a.name),
                    Problem::NotAnActuator,
                ));
            }
            if !a.zero.is_finite() {
                return Err(bad(
                    format!("calibration.actuator[{i}].zero"),
                    a.zero,
                    Problem::NotFinite,
                ));
            }
            if !(a.span.is_finite() && a.span > 0.5 && a.span < 2.0) {
                return Err(bad(
                    format!("calibration.actuator[{i}].span"),
                    a.span,
                    Problem::Open {
                        low: 0.5,
                        high: 2.0,
                    },
                ));
            }
            for (name, v) in [
                ("pressure_a_offset", a.pressure_a_offset),
                ("pressure_b_offset", a.pressure_b_offset),
            ] {
                in_range(
                    "calibration.pressure_offset",
                    &format!("calibration.actuator[{i}].{name}"),
                    v,
                )?;
            }
        }
        let ps = &c.platform_sensor;
        for (name, v) in [("translation", ps.translation), ("rotation", ps.rotation)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(bad(
                    format!("calibration.platform_sensor.{name}"),
                    format_args!("{v:?}"),
                    Problem::NotFinite,
                ));
            }
        }
        Ok(())
    }

    fn validate_tail(&self) -> Result<(), DeploymentError> {
        self.controller_config()?;
        self.console.validate(self.loop_.rate_hz)?;
        // The queue is allocated at start: bounded so that no value can exhaust memory
        // (2^17 records of ~1 KiB, 131 s of loop at 1 kHz).
        if !(64..=MAX_TELEMETRY_QUEUE).contains(&self.telemetry.queue_capacity) {
            return Err(bad(
                "telemetry.queue_capacity",
                self.telemetry.queue_capacity,
                Problem::Between {
                    min: 64,
                    max: MAX_TELEMETRY_QUEUE,
                },
            ));
        }
        Ok(())
    }

    /// The validated `[controller]` section.
    pub fn controller_config(&self) -> Result<ControllerConfig, DeploymentError> {
        self.controller.validate().map_err(controller_error)?;
        Ok(self.controller)
    }

    /// Validates `[can]` against the loop rate (bus-load budget included).
    pub fn network(&self) -> Result<NetworkPlan, ConfigError> {
        self.can.validate(self.loop_.rate_hz)
    }

    /// Calibration of S1 … T3 in actuator order.
    pub fn calibration(&self) -> [Calib; 6] {
        let mut out = [Calib {
            zero: 0.0,
            span: 1.0,
            pressure_offset: [0.0; 2],
        }; 6];
        for (slot, name) in out.iter_mut().zip(NAMES) {
            if let Some(a) = self.calibration.actuator.iter().find(|a| a.name == name) {
                *slot = Calib {
                    zero: a.zero,
                    span: a.span,
                    pressure_offset: [a.pressure_a_offset, a.pressure_b_offset],
                };
            }
        }
        out
    }

    /// Checks that the calibrated transducer range covers each actuator's stroke.
    pub fn check_against_table(&self, table: &Table) -> Result<(), DeploymentError> {
        let cal = self.calibration();
        let limits = table.strokes();
        // The limiter holds positions to [min + margin, max − margin]: a margin of half the
        // shortest stroke or more would leave no room (and once inverted the bounds).
        let half = limits
            .iter()
            .map(|(lo, hi)| 0.5 * (hi - lo))
            .fold(f64::INFINITY, f64::min);
        // Down to whole micrometres, so the message states the bound that is applied.
        let half = (half * 1e6).floor() / 1e6;
        let m = self.safety.stroke_margin;
        if !(m > 0.0 && m < half) {
            return Err(bad(
                "safety.stroke_margin",
                format_args!("{m} m"),
                Problem::Open {
                    low: 0.0,
                    high: half,
                },
            ));
        }
        // The tracking bound small against the stroke: a tenth of the shortest one.
        let tenth = (2.0 * half * 1e5).floor() / 1e6;
        let e = self.safety.tracking_error_m;
        if e > tenth {
            return Err(bad(
                "safety.tracking_error_m",
                format_args!("{e} m"),
                Problem::Range {
                    low: 1e-4,
                    low_open: false,
                    high: tenth,
                    unit: "m (a tenth of the shortest stroke)",
                },
            ));
        }
        if self.is_standard() {
            return self.check_positions_cover(&limits);
        }
        let reach = transducer_reach_m();
        for ((c, (lo, hi)), name) in cal.iter().zip(limits).zip(NAMES) {
            let r = reach * c.span;
            if lo < c.zero - r || hi > c.zero + r {
                return Err(bad(
                    format!("calibration.actuator[{name}].zero"),
                    format_args!("{} m", c.zero),
                    Problem::Stroke {
                        span: c.span,
                        reach,
                        stroke: (lo, hi),
                    },
                ));
            }
        }
        Ok(())
    }
}

impl Deployment {
    /// Standard profile: each actuator's position signal (offset + scale · count over its
    /// type's count range) covers the actuator's stroke.
    fn check_positions_cover(&self, limits: &[(f64, f64)]) -> Result<(), DeploymentError> {
        for (i, a) in self.can.actuators.iter().enumerate() {
            let Some(idx) = NAMES.iter().position(|n| *n == a.name) else {
                continue;
            };
            let (Some(p), Some(&(lo, hi))) = (&a.position, limits.get(idx)) else {
                continue;
            };
            let (Some(ty), Some(scale)) = (p.ty.as_deref().and_then(SigType::from_name), p.scale)
            else {
                continue;
            };
            let (cmin, cmax) = match ty {
                SigType::I8 => (f64::from(i8::MIN), f64::from(i8::MAX)),
                SigType::U8 => (0.0, f64::from(u8::MAX)),
                SigType::I16 => (f64::from(i16::MIN), f64::from(i16::MAX)),
                SigType::U16 => (0.0, f64::from(u16::MAX)),
                SigType::I32 => (f64::from(i32::MIN), f64::from(i32::MAX)),
                SigType::U32 => (0.0, f64::from(u32::MAX)),
                SigType::F32 => (f64::from(f32::MIN), f64::from(f32::MAX)),
            };
            let off = p.offset.unwrap_or(0.0);
            let (a0, a1) = (off + scale * cmin, off + scale * cmax);
            let (rlo, rhi) = (a0.min(a1), a0.max(a1));
            if lo < rlo || hi > rhi {
                return Err(bad(
                    format!("can.actuator[{i}].position.offset"),
                    format_args!("{off} m"),
                    Problem::StrokeCover {
                        range: (rlo, rhi),
                        stroke: (lo, hi),
                    },
                ));
            }
        }
        Ok(())
    }
}

/// The motion controller's refusal of a `[controller]` field, as a deployment error.
fn controller_error(e: ControllerConfigError) -> DeploymentError {
    DeploymentError {
        file: None,
        line: None,
        field: e.field.clone(),
        value: None,
        problem: Problem::Controller(Box::new(e)),
    }
}

/// Reads only the `[controller]` section of the deployment file at `path` (its defaults when
/// absent) and validates it, leaving the other sections unchecked: what the profile
/// pre-check of `shaketable check` needs (the payload), even for a deployment that does not
/// validate as a whole.
pub fn controller_section(path: &Path) -> Result<ControllerConfig, DeploymentError> {
    let at_file = |e: DeploymentError| DeploymentError {
        file: Some(path.to_path_buf()),
        ..e
    };
    let text = std::fs::read_to_string(path).map_err(|e| unreadable(path, &e))?;
    let doc: toml::Table = toml::from_str(&text).map_err(|e| at_file(toml_error(&text, &e)))?;
    let Some(v) = doc.get("controller") else {
        return Ok(ControllerConfig::default());
    };
    let c: ControllerConfig = v.clone().try_into().map_err(|e: toml::de::Error| {
        at_file(whole("controller", Problem::Toml(e.message().to_string())))
    })?;
    c.validate().map_err(|e| at_file(controller_error(e)))?;
    Ok(c)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The plausibility checks' bounds are refused outside their physical ranges, naming
    /// field, value and range; the defaults are inside.
    #[test]
    fn plausibility_bounds_outside_their_physical_range_are_refused() {
        for (key, value, range) in [
            (
                "length_mismatch_m",
                "1e308",
                "must be within 0.0002 and 0.005",
            ),
            ("length_mismatch_m", "0", "must be within 0.0002 and 0.005"),
            (
                "plausibility_cycles",
                "4294967295",
                "must be between 1 and 50",
            ),
            ("valve_model_window_s", "nan", "must be within 0.01 and 0.5"),
            (
                "valve_model_tolerance_m",
                "1.0",
                "must be within 0.0002 and 0.005",
            ),
            (
                "valve_model_gain_tolerance",
                "0.99",
                "must be within 0.1 and 0.9",
            ),
            (
                "pressure_balance_tolerance",
                "1e308",
                "must be within 0.05 and 0.4",
            ),
            (
                "supply_pressure_min_fraction",
                "0.1",
                "must be within 0.5 and 0.95",
            ),
        ] {
            let text =
                DEFAULT_DEPLOYMENT.replace("[safety]", &format!("[safety]\n{key} = {value}"));
            let e = Deployment::from_toml(&text).unwrap_err();
            assert_eq!(e.field, format!("safety.{key}"), "{e}");
            assert!(e.to_string().ends_with(range), "{e}");
        }
        let d = Deployment::from_toml(DEFAULT_DEPLOYMENT).unwrap();
        assert_eq!(d.safety, SafetyConfig::default());
    }

    /// The default array is four triaxial corner accelerometers of full rank; an array
    /// the geometry check refuses names its field, line, value and the singular value.
    #[test]
    fn the_accelerometer_array_is_validated_with_field_line_and_singular_value() {
        let d = Deployment::default_deployment().unwrap();
        let a = d.accelerometer_array().unwrap().unwrap();
        assert_eq!(a.count(), 12);
        assert!(a.condition() < 5.0, "{}", a.condition());
        // Only vertical axes: x, y and yaw unobservable.
        let vertical = DEFAULT_DEPLOYMENT
            .replace("axis = [1.0, 0.0, 0.0]", "axis = [0.0, 0.0, 1.0]")
            .replace("axis = [0.0, 1.0, 0.0]", "axis = [0.0, 0.0, 1.0]");
        let e = Deployment::from_toml(&vertical).unwrap_err();
        assert_eq!(e.field, "accelerometer");
        assert!(
            matches!(
                e.problem,
                Problem::Array(ArrayError::RankDeficient { rank: 3, .. })
            ),
            "{e}"
        );
        let text = e.to_string();
        assert!(
            text.contains("rank 3 of 6, smallest singular value"),
            "{text}"
        );
        // A non-unit axis, with its line.
        let bad =
            DEFAULT_DEPLOYMENT.replacen("axis = [0.0, 1.0, 0.0]", "axis = [0.0, 1.2, 0.0]", 1);
        let e = Deployment::from_toml(&bad).unwrap_err();
        assert_eq!(e.field, "accelerometer[1].axis");
        assert_eq!(e.value.as_deref(), Some("[0, 1.2, 0]"));
        let line = e.line.unwrap() as usize;
        assert_eq!(bad.lines().nth(line - 1), Some("axis = [0.0, 1.2, 0.0]"));
        assert!(e.to_string().contains("its norm is 1.2"), "{e}");
        // A position beyond the reach.
        let far = DEFAULT_DEPLOYMENT.replacen(
            "position = [0.85, 0.85, 0.15]",
            "position = [0.85, 0.85, 50.0]",
            1,
        );
        let e = Deployment::from_toml(&far).unwrap_err();
        assert_eq!(e.field, "accelerometer[0].position");
        assert!(e.to_string().ends_with("must be within -5 and 5"), "{e}");
        // Without [[accelerometer]] (and no raw channels on the link): the 6-channel case.
        let cut = DEFAULT_DEPLOYMENT.find("\n[[accelerometer]]").unwrap();
        let none = DEFAULT_DEPLOYMENT[..cut].replace("array_channels = 12\n", "");
        let none = Deployment::from_toml(&none).unwrap();
        assert!(none.accelerometer_array().unwrap().is_none());
    }

    /// The sensor node's `array_channels` must be the `[[accelerometer]]` count: another
    /// number, or none with an array, or one without, is refused by field, line and value.
    #[test]
    fn array_channels_other_than_the_accelerometer_count_are_refused_by_field_and_line() {
        let d = Deployment::default_deployment().unwrap();
        assert_eq!(d.accelerometer.len(), 12);
        let eleven = DEFAULT_DEPLOYMENT.replacen("array_channels = 12", "array_channels = 11", 1);
        let e = Deployment::from_toml(&eleven).unwrap_err();
        assert_eq!(e.field, "can.node[6].array_channels");
        assert_eq!(e.value.as_deref(), Some("11"));
        assert!(
            matches!(e.problem, Problem::ArrayChannels { accelerometers: 12 }),
            "{e}"
        );
        let line = e.line.unwrap() as usize;
        assert_eq!(eleven.lines().nth(line - 1), Some("array_channels = 11"));
        assert!(
            e.to_string()
                .contains("must equal the [[accelerometer]] count, 12"),
            "{e}"
        );
        // Absent with an array: refused (the array would not be applied).
        let absent = DEFAULT_DEPLOYMENT.replacen("array_channels = 12\n", "", 1);
        let e = Deployment::from_toml(&absent).unwrap_err();
        assert_eq!(e.field, "can.node[6].array_channels");
        assert_eq!(e.value.as_deref(), Some("absent (0)"));
        // Channels on the link but no [[accelerometer]]: refused.
        let cut = DEFAULT_DEPLOYMENT.find("\n[[accelerometer]]").unwrap();
        let e = Deployment::from_toml(&DEFAULT_DEPLOYMENT[..cut]).unwrap_err();
        assert_eq!(e.field, "can.node[6].array_channels");
        assert!(
            matches!(e.problem, Problem::ArrayChannels { accelerometers: 0 }),
            "{e}"
        );
    }

    #[test]
    fn default_deployment_parses_and_validates() {
        let d = Deployment::default_deployment().unwrap();
        assert_eq!(d.loop_.rate_hz, 1000.0);
        d.network().unwrap();
        d.check_against_table(&Table::reference()).unwrap();
    }

    #[test]
    fn unknown_field_is_an_error_with_its_line() {
        let text = DEFAULT_DEPLOYMENT.replace("[safety]", "[safety]\nbogus = 1");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert!(
            matches!(&e.problem, Problem::Toml(m) if m.contains("bogus")),
            "{e}"
        );
        assert!(e.line.is_some(), "{e}");
    }

    #[test]
    fn bad_value_names_the_field() {
        let text = DEFAULT_DEPLOYMENT.replace("stale_cycles = 5", "stale_cycles = 0");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(e.field, "safety.stale_cycles");
        assert_eq!(
            e.to_string(),
            "deployment:33: safety.stale_cycles = 0: must be between 1 and 250 (at most 250 ms at \
             1000 Hz)"
        );
    }

    #[test]
    fn the_period_watchdog_bound_is_above_one_period_and_at_most_its_maximum() {
        let d = Deployment::default_deployment().unwrap();
        assert!((d.max_period_s() - 0.003).abs() < 1e-12, "three periods");
        let with = |v: &str| {
            DEFAULT_DEPLOYMENT.replace("# max_period_ms = 3.0", &format!("max_period_ms = {v} #"))
        };
        let d = Deployment::from_toml(&with("5.0")).unwrap();
        assert!((d.max_period_s() - 0.005).abs() < 1e-12);
        // At most a quarter of the 250 ms heartbeat consumer time (the drives' deadline).
        Deployment::from_toml(&with("62.5")).unwrap();
        for bad in ["1.0", "0.5", "62.6", "1e308", "nan", "-3.0"] {
            let e = Deployment::from_toml(&with(bad)).unwrap_err();
            assert_eq!(e.field, "loop.max_period_ms", "{bad}: {e}");
            assert!(
                matches!(e.problem, Problem::PeriodBound { .. }),
                "{bad}: {e}"
            );
        }
        let e = Deployment::from_toml(&with("100")).unwrap_err();
        assert_eq!(
            e.to_string(),
            "deployment:13: loop.max_period_ms = 100: must be more than one loop period (1 ms) \
             and at most 62.5 ms"
        );
        // A VM's deployment with a 1 s consumer time may allow 250 ms, no more.
        let vm = with("250").replace("heartbeat_timeout_ms = 250", "heartbeat_timeout_ms = 1000");
        Deployment::from_toml(&vm).unwrap();
        let e = Deployment::from_toml(&vm.replace("max_period_ms = 250", "max_period_ms = 251"))
            .unwrap_err();
        assert_eq!(e.field, "loop.max_period_ms", "{e}");
    }

    #[test]
    fn missing_actuator_calibration_is_an_error() {
        let text = DEFAULT_DEPLOYMENT.replace("name = \"T3\"\nzero", "name = \"T2\"\nzero");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(e.field, "calibration.actuator", "{e}");
    }

    #[test]
    fn a_zero_whose_range_misses_the_stroke_names_the_actuator_and_the_stroke() {
        let text = DEFAULT_DEPLOYMENT.replacen(
            "name = \"S1\"\nzero = 2.0",
            "name = \"S1\"\nzero = 5.0",
            1,
        );
        let d = Deployment::from_toml(&text).unwrap();
        let e = d.check_against_table(&Table::reference()).unwrap_err();
        assert_eq!(e.field, "calibration.actuator[S1].zero");
        assert!(matches!(e.problem, Problem::Stroke { .. }), "{e}");
        let m = e.to_string();
        assert!(
            m.starts_with(
                "deployment: calibration.actuator[S1].zero = 5 m: with span 1 the transducer's"
            ),
            "{m}"
        );
    }

    #[test]
    fn an_unknown_actuator_and_a_bad_controller_field_read_as_sentences() {
        let text = DEFAULT_DEPLOYMENT.replacen("name = \"T3\"\nzero", "name = \"X9\"\nzero", 1);
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(
            e.to_string(),
            "deployment: calibration.actuator: needs exactly one entry for T3 (found 0)"
        );
        let mut d = Deployment::default_deployment().unwrap();
        d.controller.computed_torque.kp = -1.0;
        let e = d.validate().unwrap_err();
        assert!(e.field.starts_with("controller."), "{e}");
        assert!(std::error::Error::source(&e).is_some());
    }

    /// Regression (both accepted by `check` once): a stroke margin of half the stroke or
    /// more panicked the cycle's limiter, and a huge telemetry queue aborted the process
    /// allocating it. Both are refused naming the field, the value and the allowed range.
    #[test]
    fn a_stroke_margin_past_half_the_stroke_and_a_huge_queue_are_refused_with_the_range() {
        let text = DEFAULT_DEPLOYMENT.replace("stroke_margin = 0.01 ", "stroke_margin = 0.3 ");
        let d = Deployment::from_toml(&text).unwrap();
        let e = d.check_against_table(&Table::reference()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("safety.stroke_margin") && msg.contains("must be in (0, 0.25)"),
            "{msg}"
        );
        let text = DEFAULT_DEPLOYMENT.replace("stroke_margin = 0.01 ", "stroke_margin = 1e308 ");
        let msg = Deployment::from_toml(&text).unwrap_err().to_string();
        assert!(
            msg.contains("safety.stroke_margin") && msg.contains("must be in [0.001, 0.5] m"),
            "{msg}"
        );
        let nan = DEFAULT_DEPLOYMENT.replace("stroke_margin = 0.01 ", "stroke_margin = nan ");
        let msg = Deployment::from_toml(&nan).unwrap_err().to_string();
        assert!(msg.contains("safety.stroke_margin"), "{msg}");
        let text = DEFAULT_DEPLOYMENT.replace(
            "queue_capacity = 8192",
            "queue_capacity = 4611686018427387904",
        );
        assert_ne!(text, DEFAULT_DEPLOYMENT, "the default sets queue_capacity");
        let msg = Deployment::from_toml(&text).unwrap_err().to_string();
        assert!(
            msg.contains("telemetry.queue_capacity") && msg.contains("between 64 and 131072"),
            "{msg}"
        );
    }

    /// Regression (all accepted by `check` once, and each switched a watchdog off or kept a
    /// phase going for ever): every `[lifecycle]` and `[safety]` value just past its range,
    /// and the hostile ones, is refused naming the field, the value and the range.
    #[test]
    fn every_lifecycle_and_safety_value_past_its_range_is_refused_with_the_range() {
        for (field, low, low_open, high, _) in RANGES {
            let Some((section, key)) = field.split_once('.') else {
                continue;
            };
            if section == "calibration" {
                continue;
            }
            let below = if low_open { low } else { low * 0.5 };
            for v in [below, high * 1.5, f64::NAN, 1e308, -1e308, 1e-300] {
                let inside = if low_open { v > low } else { v >= low } && v <= high;
                if inside {
                    continue;
                }
                let text = DEFAULT_DEPLOYMENT.replace(
                    &format!("[{section}]\n"),
                    &format!("[{section}]\n{key} = {v:e}\n"),
                );
                // The default sets the key too: drop its own line.
                let text: String = {
                    let mut seen = false;
                    text.lines()
                        .filter(|l| {
                            let hit = l.starts_with(&format!("{key} ="));
                            let keep = !hit || !seen;
                            seen |= hit;
                            keep
                        })
                        .map(|l| format!("{l}\n"))
                        .collect()
                };
                let v_text = if v.is_nan() {
                    "nan".into()
                } else {
                    format!("{v:e}")
                };
                let text = text.replace(&format!("{key} = NaN"), &format!("{key} = {v_text}"));
                let msg = match Deployment::from_toml(&text) {
                    Ok(_) => panic!("{field} = {v} accepted"),
                    Err(e) => e.to_string(),
                };
                assert!(
                    msg.contains(&format!("{field} = {v}")) && msg.contains(&format!("{high}]")),
                    "{field} = {v}: {msg}"
                );
            }
        }
        // Counts of cycles are bounded by the watchdog window at the rate.
        let text = DEFAULT_DEPLOYMENT
            .replace("rate_hz = 1000", "rate_hz = 100")
            .replace("stale_cycles = 5 ", "stale_cycles = 26 ");
        let msg = Deployment::from_toml(&text).unwrap_err().to_string();
        assert!(
            msg.contains(
                "safety.stale_cycles = 26: must be between 1 and 25 (at most 250 ms at 100 Hz)"
            ),
            "{msg}"
        );
    }

    #[test]
    fn wrong_schema_version_is_an_error() {
        let text = DEFAULT_DEPLOYMENT.replace("schema_version = 1", "schema_version = 2");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(e.field, "schema_version");
    }
}
