//! `[controller]` of the deployment TOML: the control law and its gains, the payload model,
//! the state estimator and the FK cross-check, with the documented tuned defaults.

use serde::{Deserialize, Serialize};

/// Which joint-space law runs (paper §4, Fig. 11).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Law {
    /// Three-variable control per actuator with ΔP stabilisation (no rigid-body model).
    ThreeVariable,
    /// Computed torque: inverse dynamics on the measured state plus PD on the actuator errors.
    ComputedTorque,
    /// Sliding mode on s = ė + λe with a boundary layer, equivalent control from the model.
    SlidingMode,
}

impl Law {
    /// All laws, in the order the reports list them.
    pub const ALL: [Law; 3] = [Law::ThreeVariable, Law::ComputedTorque, Law::SlidingMode];

    /// The TOML spelling.
    pub const fn name(self) -> &'static str {
        match self {
            Law::ThreeVariable => "three_variable",
            Law::ComputedTorque => "computed_torque",
            Law::SlidingMode => "sliding_mode",
        }
    }
}

/// `[controller.three_variable]`: displacement, velocity and acceleration feedback and
/// feed-forward per actuator, ΔP (dynamic pressure) stabilisation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ThreeVariableGains {
    /// Displacement feedback: velocity command per metre of length error, 1/s.
    pub(crate) kp: f64,
    /// Velocity feedback on the velocity error, dimensionless.
    pub(crate) kv: f64,
    /// Acceleration feedback on the acceleration error, s.
    pub(crate) ka: f64,
    /// Velocity feed-forward gain on l̇_d, dimensionless (1 = ideal flow matching).
    pub(crate) ff_velocity: f64,
    /// Acceleration feed-forward on l̈_d, s (compensates the valve lag and the cycle delay).
    pub(crate) ff_acceleration: f64,
    /// ΔP stabilisation: force-loop bandwidth on the high-passed load force, rad/s.
    pub(crate) dp_gain: f64,
    /// Corner of the ΔP high-pass, Hz (below it the static load is not fed back).
    pub(crate) dp_corner_hz: f64,
}

impl Default for ThreeVariableGains {
    fn default() -> Self {
        Self {
            kp: 40.0,
            kv: 0.2,
            ka: 0.0,
            ff_velocity: 1.0,
            ff_acceleration: 0.0025,
            dp_gain: 120.0,
            dp_corner_hz: 1.0,
        }
    }
}

/// `[controller.computed_torque]`: PD on the actuator errors in acceleration units.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ComputedTorqueGains {
    /// Stiffness ω_n², 1/s².
    pub kp: f64,
    /// Damping 2ζω_n, 1/s.
    pub(crate) kd: f64,
    /// Position correction added to the flow (velocity) feed-forward, 1/s.
    pub(crate) kp_flow: f64,
}

impl Default for ComputedTorqueGains {
    fn default() -> Self {
        Self {
            kp: 1600.0,
            kd: 56.0,
            kp_flow: 40.0,
        }
    }
}

/// `[controller.sliding_mode]`: s = ė + λe, switching gain with a boundary layer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SlidingModeGains {
    /// Sliding-surface slope λ, 1/s.
    pub(crate) lambda: f64,
    /// Switching gain (acceleration), m/s².
    pub(crate) k: f64,
    /// Boundary-layer half-width φ on s, m/s.
    pub(crate) boundary: f64,
    /// Position correction added to the flow (velocity) feed-forward, 1/s.
    pub(crate) kp_flow: f64,
}

impl Default for SlidingModeGains {
    fn default() -> Self {
        Self {
            lambda: 40.0,
            k: 2.0,
            boundary: 0.002,
            kp_flow: 40.0,
        }
    }
}

/// `[controller.inner]`: the force/pressure loop that turns a desired actuator force and
/// the flow feed-forward into the spool command.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InnerLoopGains {
    /// Force-loop bandwidth ω_f, rad/s (damps the oil column: ζ ≈ ω_f / 2ω_h).
    pub(crate) force_bandwidth: f64,
    /// Feed the desired force's rate through the chamber compliance (1 = on, 0 = off).
    pub(crate) force_rate_ff: f64,
    /// Acceleration feed-forward on l̈_d in the flow, s (valve lag and cycle delay).
    pub(crate) ff_acceleration: f64,
    /// Least valve pressure drop used in the orifice inversion, fraction of p_s − p_t.
    pub(crate) min_drop_fraction: f64,
}

impl Default for InnerLoopGains {
    fn default() -> Self {
        Self {
            force_bandwidth: 150.0,
            force_rate_ff: 1.0,
            ff_acceleration: 0.0025,
            min_drop_fraction: 0.05,
        }
    }
}

/// `[controller.payload]`: the payload the model assumes (also used by the pre-check).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PayloadConfig {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the platform frame relative to P, m.
    pub com: [f64; 3],
    /// Edge lengths of the solid box the inertia is computed from, m (zero: point mass).
    pub size: [f64; 3],
}

impl Default for PayloadConfig {
    fn default() -> Self {
        Self {
            mass: 0.0,
            com: [0.0; 3],
            size: [0.0; 3],
        }
    }
}

impl PayloadConfig {
    /// The dynamics crate's payload.
    pub fn payload(&self) -> shaketable_dynamics::Payload {
        use shaketable_kinematics::Vector3;
        shaketable_dynamics::Payload::solid_box(
            self.mass,
            Vector3::from(self.size),
            Vector3::from(self.com),
        )
    }

    /// The rated test payload: 1 t, a 0.8 m cube whose centre of mass is 0.3 m off-centre
    /// in x and 0.4 m above P.
    pub fn rated() -> Self {
        Self {
            mass: 1000.0,
            com: [0.3, 0.0, 0.4],
            size: [0.8, 0.8, 0.8],
        }
    }
}

/// `[controller.estimator]`: velocity/acceleration estimation and the FK cross-check.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimatorConfig {
    /// Low-pass corner of the actuator velocity estimate (difference of lengths), Hz.
    pub(crate) velocity_cutoff_hz: f64,
    /// Low-pass corner of the actuator acceleration estimate, Hz.
    pub(crate) acceleration_cutoff_hz: f64,
    /// Newton steps of the per-cycle FK cross-check (warm-started from the last cycle).
    pub(crate) fk_iterations: u32,
    /// Use the platform sensor's pose for the model state (false: FK of the lengths).
    pub(crate) use_platform_sensor: bool,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            velocity_cutoff_hz: 120.0,
            acceleration_cutoff_hz: 40.0,
            fk_iterations: 3,
            use_platform_sensor: true,
        }
    }
}

/// `[controller]`: everything the motion controller needs besides the table, the hydraulics
/// and the command mode (that one comes from `[can]`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// The law that runs.
    pub law: Law,
    /// Gains of the three-variable controller.
    pub three_variable: ThreeVariableGains,
    /// Gains of the computed-torque controller.
    pub computed_torque: ComputedTorqueGains,
    /// Gains of the sliding-mode controller.
    pub sliding_mode: SlidingModeGains,
    /// The inner force/pressure loop.
    pub inner: InnerLoopGains,
    /// The payload of the model.
    pub payload: PayloadConfig,
    /// Estimation and FK cross-check.
    pub estimator: EstimatorConfig,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            law: Law::ComputedTorque,
            three_variable: ThreeVariableGains::default(),
            computed_torque: ComputedTorqueGains::default(),
            sliding_mode: SlidingModeGains::default(),
            inner: InnerLoopGains::default(),
            payload: PayloadConfig::default(),
            estimator: EstimatorConfig::default(),
        }
    }
}

/// A `[controller]` value that cannot be used: `field` is the dotted TOML path.
#[derive(Clone, Debug, PartialEq)]
pub struct ConfigError {
    /// e.g. `controller.computed_torque.kp`.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for ConfigError {}

/// Largest gain, cut-off or size any `[controller]` field may take: past it the value only
/// saturates the commands (the limiter holds them) or overflows the law's arithmetic.
const MAX_VALUE: f64 = 1e7;
/// Largest payload mass, kg (over three times the reference platform).
const MAX_PAYLOAD_KG: f64 = 5000.0;

fn check(field: &str, v: f64, positive: bool) -> Result<(), ConfigError> {
    check_max(field, v, positive, MAX_VALUE)
}

fn check_max(field: &str, v: f64, positive: bool, max: f64) -> Result<(), ConfigError> {
    let ok = v <= max && if positive { v > 0.0 } else { v >= 0.0 };
    if ok {
        Ok(())
    } else {
        Err(ConfigError {
            field: format!("controller.{field}"),
            message: format!(
                "must be in {}0, {max:e}], got {v}",
                if positive { "(" } else { "[" }
            ),
        })
    }
}

impl ControllerConfig {
    /// Parses a `[controller]` table given as TOML text (the section's body).
    #[cfg(test)]
    fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let c: Self = toml::from_str(text).map_err(|e| ConfigError {
            field: "controller".into(),
            message: e.to_string(),
        })?;
        c.validate()?;
        Ok(c)
    }

    /// Checks every gain: finite, and positive where zero makes no sense.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let t = &self.three_variable;
        check("three_variable.kp", t.kp, false)?;
        check("three_variable.kv", t.kv, false)?;
        check("three_variable.ka", t.ka, false)?;
        check("three_variable.ff_velocity", t.ff_velocity, false)?;
        check("three_variable.ff_acceleration", t.ff_acceleration, false)?;
        check("three_variable.dp_gain", t.dp_gain, false)?;
        check("three_variable.dp_corner_hz", t.dp_corner_hz, true)?;
        let c = &self.computed_torque;
        check("computed_torque.kp", c.kp, false)?;
        check("computed_torque.kd", c.kd, false)?;
        check("computed_torque.kp_flow", c.kp_flow, false)?;
        let s = &self.sliding_mode;
        check("sliding_mode.lambda", s.lambda, true)?;
        check("sliding_mode.k", s.k, false)?;
        check("sliding_mode.boundary", s.boundary, true)?;
        check("sliding_mode.kp_flow", s.kp_flow, false)?;
        let i = &self.inner;
        check("inner.force_bandwidth", i.force_bandwidth, false)?;
        check("inner.force_rate_ff", i.force_rate_ff, false)?;
        check("inner.ff_acceleration", i.ff_acceleration, false)?;
        check("inner.min_drop_fraction", i.min_drop_fraction, true)?;
        check_max("payload.mass", self.payload.mass, false, MAX_PAYLOAD_KG)?;
        for (k, v) in self.payload.com.iter().enumerate() {
            if v.is_nan() || v.abs() > 10.0 {
                return Err(ConfigError {
                    field: format!("controller.payload.com[{k}]"),
                    message: format!("must be in [-10, 10] m, got {v}"),
                });
            }
        }
        for (k, v) in self.payload.size.iter().enumerate() {
            check_max(&format!("payload.size[{k}]"), *v, false, 10.0)?;
        }
        let e = &self.estimator;
        check("estimator.velocity_cutoff_hz", e.velocity_cutoff_hz, true)?;
        check(
            "estimator.acceleration_cutoff_hz",
            e.acceleration_cutoff_hz,
            true,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_and_validate() {
        let c = ControllerConfig::default();
        c.validate().ok();
        let text = toml::to_string(&c).unwrap_or_default();
        assert_eq!(ControllerConfig::from_toml_str(&text), Ok(c));
    }

    #[test]
    fn unknown_field_is_rejected() {
        let e = ControllerConfig::from_toml_str("law = \"sliding_mode\"\nbogus = 1\n");
        assert!(e.is_err_and(|e| e.message.contains("bogus")));
    }

    #[test]
    fn negative_gain_names_the_field() {
        let e = ControllerConfig::from_toml_str("[computed_torque]\nkp = -1.0\n");
        assert!(e.is_err_and(|e| e.field == "controller.computed_torque.kp"));
    }
}
