//! The deployment TOML as one strict struct: `schema_version`, `[loop]`, `[lifecycle]`,
//! `[safety]`, `[calibration]`, `[telemetry]`, `[operator]`, the canbus crate's `[can]` and
//! the motion controller's `[controller]`. Unknown fields are errors; every error names the
//! field.
//!
//! Not real-time: parsing allocates. The runtime reads the validated values once, before the
//! loop starts.

use std::fmt;
use std::path::Path;

use serde::{Deserialize, Serialize};
use shaketable_canbus::config::{CanConfig, ConfigError, NetworkPlan};
use shaketable_kinematics::{Actuator, Table};

use shaketable_motion::control::config::ControllerConfig;
pub use shaketable_motion::safety::SafetyConfig;

/// The schema version this build reads.
pub const SCHEMA_VERSION: u32 = 1;

/// The default deployment (`configs/deployment.toml`), embedded.
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../../configs/deployment.toml");

/// A deployment error: which field, and what is wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct DeploymentError {
    /// File the error is in (empty for embedded text).
    pub file: String,
    /// Dotted field path, e.g. `safety.stale_cycles`.
    pub field: String,
    /// What is wrong and what would be accepted.
    pub message: String,
}

impl fmt::Display for DeploymentError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.file.is_empty() {
            write!(f, "deployment: {}: {}", self.field, self.message)
        } else {
            write!(f, "{}: {}: {}", self.file, self.field, self.message)
        }
    }
}

impl std::error::Error for DeploymentError {}

fn derr(field: impl Into<String>, message: impl Into<String>) -> DeploymentError {
    DeploymentError {
        file: String::new(),
        field: field.into(),
        message: message.into(),
    }
}

/// `[loop]`: the fixed-rate loop and its real-time settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    /// Control rate, Hz (default 1000; the bus-load check decides what the buses allow).
    pub rate_hz: f64,
    /// Part of the period the cycle waits for feedback after SYNC, 0 < f < 1 (default 0.5).
    #[serde(default = "d_feedback_fraction")]
    pub feedback_fraction: f64,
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
}

/// `[lifecycle]`: timings of the start-up and shut-down sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LifecycleConfig {
    /// Time in the low-pressure stage before the high stage is switched on, s.
    #[serde(default = "d_low_s")]
    pub low_pressure_s: f64,
    /// Longest wait for the power unit's "pressure ok" after the high stage, s.
    #[serde(default = "d_high_s")]
    pub high_pressure_timeout_s: f64,
    /// Platform speed limit while homing and stopping, per coordinate, m/s (rad/s for angles).
    #[serde(default = "d_ramp_v")]
    pub ramp_velocity: f64,
    /// Acceleration limit while homing and stopping, m/s² (rad/s²).
    #[serde(default = "d_ramp_a")]
    pub ramp_acceleration: f64,
    /// Home reached when every coordinate is within this of home, m (rad).
    #[serde(default = "d_home_tol")]
    pub home_tolerance: f64,
    /// Longest a drive may take to reach a requested state, s.
    #[serde(default = "d_state_timeout")]
    pub drive_state_timeout_s: f64,
    /// Time to ramp the profile clock to zero on pause (and back on resume), s.
    #[serde(default = "d_pause_ramp")]
    pub pause_ramp_s: f64,
    /// Time with the drives holding and the dump valve open before finalizing, s.
    #[serde(default = "d_depress_s")]
    pub depressurise_s: f64,
}

/// One actuator's position transducer and pressure calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorCalibration {
    /// Actuator name, S1 … T3.
    pub name: String,
    /// Actuator length at transducer reading zero, m.
    pub zero: f64,
    /// Metres of length per metre of transducer reading (nominally 1).
    #[serde(default = "d_one")]
    pub span: f64,
    /// Added to the chamber A reading, Pa.
    #[serde(default)]
    pub pressure_a_offset: f64,
    /// Added to the chamber B reading, Pa.
    #[serde(default)]
    pub pressure_b_offset: f64,
}

/// Pose of the platform sensor's frame in the platform frame (translation m, roll/pitch/yaw
/// rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SensorFrame {
    /// Sensor origin in platform axes, m.
    #[serde(default)]
    pub translation: [f64; 3],
    /// Sensor axes relative to platform axes, roll/pitch/yaw, rad.
    #[serde(default)]
    pub rotation: [f64; 3],
}

/// `[calibration]`: applied when frames are decoded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CalibrationConfig {
    /// One entry per actuator, S1 … T3 (all six).
    pub actuator: Vec<ActuatorCalibration>,
    /// The platform sensor's frame relative to the platform frame.
    #[serde(default)]
    pub platform_sensor: SensorFrame,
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

/// The whole deployment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Deployment {
    /// File schema version; this build reads [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// `[loop]`.
    #[serde(rename = "loop")]
    pub loop_: LoopConfig,
    /// `[lifecycle]`.
    #[serde(default = "d_lifecycle")]
    pub lifecycle: LifecycleConfig,
    /// `[safety]`.
    #[serde(default = "SafetyConfig::default")]
    pub safety: SafetyConfig,
    /// `[calibration]`.
    pub calibration: CalibrationConfig,
    /// `[telemetry]`.
    #[serde(default = "d_telemetry")]
    pub telemetry: TelemetryConfig,
    /// `[operator]`.
    #[serde(default = "d_operator")]
    pub operator: OperatorConfig,
    /// `[can]`, read by the canbus crate.
    pub can: CanConfig,
    /// `[controller]`, the motion controller's section (its defaults when absent).
    #[serde(default)]
    pub controller: ControllerConfig,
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

/// Actuator names in order (the one [`Actuator`] type's).
pub const NAMES: [&str; 6] = Actuator::NAMES;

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
        let d: Deployment = toml::from_str(text).map_err(|e| {
            let field = e
                .span()
                .and_then(|s| text.get(..s.start))
                .map(|before| format!("line {}", before.lines().count().max(1)))
                .unwrap_or_else(|| "(file)".into());
            derr(field, e.message().to_string())
        })?;
        d.validate()?;
        Ok(d)
    }

    /// Reads and validates a deployment file; errors name the file and the field.
    pub fn from_path(path: &Path) -> Result<Deployment, DeploymentError> {
        let text = std::fs::read_to_string(path).map_err(|e| DeploymentError {
            file: path.display().to_string(),
            field: "(file)".into(),
            message: e.to_string(),
        })?;
        Deployment::from_toml(&text).map_err(|mut e| {
            e.file = path.display().to_string();
            e
        })
    }

    /// The embedded default deployment.
    pub fn default_deployment() -> Result<Deployment, DeploymentError> {
        Deployment::from_toml(DEFAULT_DEPLOYMENT)
    }

    /// Field-level validation beyond the types.
    pub fn validate(&self) -> Result<(), DeploymentError> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(derr(
                "schema_version",
                format!(
                    "is {}, this build reads schema_version = {SCHEMA_VERSION}",
                    self.schema_version
                ),
            ));
        }
        let l = &self.loop_;
        if !(l.rate_hz.is_finite() && l.rate_hz > 0.0 && l.rate_hz <= 10_000.0) {
            return Err(derr("loop.rate_hz", "must be in (0, 10000] Hz"));
        }
        if !(l.feedback_fraction > 0.0 && l.feedback_fraction < 1.0) {
            return Err(derr("loop.feedback_fraction", "must be in (0, 1)"));
        }
        if let Some(p) = l.fifo_priority {
            if !(1..=99).contains(&p) {
                return Err(derr("loop.fifo_priority", "must be 1…99"));
            }
        }
        let pos = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(derr(field, format!("is {v}, must be a positive number")))
            }
        };
        let lc = &self.lifecycle;
        pos("lifecycle.low_pressure_s", lc.low_pressure_s)?;
        pos(
            "lifecycle.high_pressure_timeout_s",
            lc.high_pressure_timeout_s,
        )?;
        pos("lifecycle.ramp_velocity", lc.ramp_velocity)?;
        pos("lifecycle.ramp_acceleration", lc.ramp_acceleration)?;
        pos("lifecycle.home_tolerance", lc.home_tolerance)?;
        pos("lifecycle.drive_state_timeout_s", lc.drive_state_timeout_s)?;
        pos("lifecycle.pause_ramp_s", lc.pause_ramp_s)?;
        pos("lifecycle.depressurise_s", lc.depressurise_s)?;
        let s = &self.safety;
        pos("safety.stroke_margin", s.stroke_margin)?;
        for (f, v) in [
            ("safety.velocity_fraction", s.velocity_fraction),
            ("safety.acceleration_fraction", s.acceleration_fraction),
            ("safety.force_fraction", s.force_fraction),
            ("safety.spool_limit", s.spool_limit),
        ] {
            if !(v > 0.0 && v <= 1.0) {
                return Err(derr(f, format!("is {v}, must be in (0, 1]")));
            }
        }
        if s.stale_cycles == 0 {
            return Err(derr("safety.stale_cycles", "must be at least 1"));
        }
        pos("safety.platform_mismatch_m", s.platform_mismatch_m)?;
        pos("safety.platform_mismatch_rad", s.platform_mismatch_rad)?;
        pos("safety.tracking_error_m", s.tracking_error_m)?;
        let c = &self.calibration;
        for (i, name) in NAMES.iter().enumerate() {
            let n = c.actuator.iter().filter(|a| a.name == *name).count();
            if n != 1 {
                return Err(derr(
                    "calibration.actuator",
                    format!("needs exactly one entry for {name} (found {n})"),
                ));
            }
            let _ = i;
        }
        for (i, a) in c.actuator.iter().enumerate() {
            if !NAMES.contains(&a.name.as_str()) {
                return Err(derr(
                    format!("calibration.actuator[{i}].name"),
                    format!("\"{}\" is not an actuator (S1 … T3)", a.name),
                ));
            }
            if !a.zero.is_finite() {
                return Err(derr(
                    format!("calibration.actuator[{i}].zero"),
                    "must be finite",
                ));
            }
            if !(a.span.is_finite() && a.span > 0.5 && a.span < 2.0) {
                return Err(derr(
                    format!("calibration.actuator[{i}].span"),
                    format!("is {}, must be in (0.5, 2)", a.span),
                ));
            }
            if !(a.pressure_a_offset.is_finite() && a.pressure_b_offset.is_finite()) {
                return Err(derr(
                    format!("calibration.actuator[{i}].pressure_a_offset"),
                    "offsets must be finite",
                ));
            }
        }
        let ps = &c.platform_sensor;
        if !ps
            .translation
            .iter()
            .chain(ps.rotation.iter())
            .all(|v| v.is_finite())
        {
            return Err(derr("calibration.platform_sensor", "must be finite"));
        }
        self.controller_config()?;
        if self.telemetry.queue_capacity < 64 {
            return Err(derr("telemetry.queue_capacity", "must be at least 64"));
        }
        Ok(())
    }

    /// The validated `[controller]` section.
    pub fn controller_config(&self) -> Result<ControllerConfig, DeploymentError> {
        self.controller
            .validate()
            .map_err(|e| derr(e.field, e.message))?;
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
        for (i, (c, (lo, hi))) in cal.iter().zip(limits).enumerate() {
            let reach = shaketable_canbus::profile::POSITION_LIMIT as f64
                * shaketable_canbus::profile::POSITION_M_PER_COUNT
                * c.span;
            if lo < c.zero - reach || hi > c.zero + reach {
                return Err(derr(
                    format!("calibration.actuator[{}].zero", NAMES[i]),
                    format!(
                        "{} m with span {}: the transducer's ±1 m range does not cover the \
                         stroke {lo}…{hi} m",
                        c.zero, c.span
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert!(e.message.contains("bogus"), "{e}");
        assert!(e.field.starts_with("line "), "{e}");
    }

    #[test]
    fn bad_value_names_the_field() {
        let text = DEFAULT_DEPLOYMENT.replace("stale_cycles = 5", "stale_cycles = 0");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(e.field, "safety.stale_cycles");
    }

    #[test]
    fn missing_actuator_calibration_is_an_error() {
        let text = DEFAULT_DEPLOYMENT.replace("name = \"T3\"\nzero", "name = \"T2\"\nzero");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(e.field, "calibration.actuator", "{e}");
    }

    #[test]
    fn wrong_schema_version_is_an_error() {
        let text = DEFAULT_DEPLOYMENT.replace("schema_version = 1", "schema_version = 2");
        let e = Deployment::from_toml(&text).unwrap_err();
        assert_eq!(e.field, "schema_version");
    }
}
