//! The real-time interface of one control cycle: what the runtime reads (measurements), what
//! the motion controller is asked (set-point) and what it writes (commands), and the traits
//! that connect the runtime, the controller and a plant (real drives or the simulation).
//!
//! Everything here is `Copy` and fixed-size: a cycle moves these values by value and never
//! allocates. Arrays of six are in actuator order S1, S2, S3, T1, T2, T3.

use shaketable_kinematics::{Actuator, PerActuator, Vector3, Vector6};

pub use shaketable_canbus::profile::CommandMode;

/// Feedback of one valve drive for one cycle, decoded and calibrated, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriveFeedback {
    /// Actuator length between joint centres (position transducer after zero and span), m.
    pub length: f64,
    /// Chamber A (cap side, pushing the ends apart) pressure, Pa.
    pub pressure_a: f64,
    /// Chamber B (rod side) pressure, Pa.
    pub pressure_b: f64,
    /// True when a new feedback frame arrived this cycle (false: the values are last cycle's).
    pub fresh: bool,
}

impl DriveFeedback {
    /// All-zero feedback, not fresh.
    pub const ZERO: Self = Self {
        length: 0.0,
        pressure_a: 0.0,
        pressure_b: 0.0,
        fresh: false,
    };
}

/// Platform sensor reading for one cycle, already transformed to the platform frame origin P.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlatformFeedback {
    /// Absolute pose of P in the base frame [x, y, z, α, β, γ], m and rad.
    pub pose: Vector6,
    /// Linear acceleration of P in the base frame, m/s² (gravity not included).
    pub acceleration: Vector3,
    /// Roll, pitch and yaw accelerations (α̈, β̈, γ̈ of the pose coordinates), rad/s², from
    /// the sensor node's accelerometer array (its second TPDO; zero where none is fitted).
    pub angular_acceleration: Vector3,
    /// True when a new sensor frame arrived this cycle.
    pub fresh: bool,
}

/// Most specimen channels the sensor/I/O node carries (the wire format's, the one constant).
pub use shaketable_canbus::profile::MAX_SPECIMEN_CHANNELS;

/// Specimen accelerometers (response-limit channels of a vibration test) for one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SpecimenFeedback {
    /// Channel accelerations, m/s²; the first `channels` are fitted, the rest read 0.
    pub values: [f64; MAX_SPECIMEN_CHANNELS],
    /// Channels fitted (the deployment's `specimen_channels`).
    pub channels: u8,
    /// True when a new frame arrived this cycle.
    pub fresh: bool,
}

impl SpecimenFeedback {
    /// No channels, nothing fresh.
    pub const NONE: Self = Self {
        values: [0.0; MAX_SPECIMEN_CHANNELS],
        channels: 0,
        fresh: false,
    };
}

/// Most raw control-array channels the sensor/I/O node carries (its TPDO3, the wire
/// format's constant).
pub use shaketable_canbus::profile::MAX_ARRAY_LINK_CHANNELS;

/// The raw channels of the control accelerometer array for one cycle (specific force along
/// each channel's sensitive axis, in the deployment's `[[accelerometer]]` order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArrayFeedback {
    /// Channel readings, m/s²; the first `channels` are fitted, the rest read 0.
    pub values: [f64; MAX_ARRAY_LINK_CHANNELS],
    /// Channels fitted (the deployment's `array_channels`).
    pub channels: u8,
    /// True when a new frame arrived this cycle.
    pub fresh: bool,
}

impl ArrayFeedback {
    /// No channels, nothing fresh.
    pub const NONE: Self = Self {
        values: [0.0; MAX_ARRAY_LINK_CHANNELS],
        channels: 0,
        fresh: false,
    };
}

/// Everything a cycle measured.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurements {
    /// Time of the sample on the loop's monotonic clock, s from the start of the run.
    pub time: f64,
    /// S1–T3 drive feedback.
    pub drives: PerActuator<DriveFeedback>,
    /// Platform sensor.
    pub platform: PlatformFeedback,
    /// Specimen accelerometers.
    pub specimen: SpecimenFeedback,
    /// Raw channels of the control accelerometer array (none without one).
    pub array: ArrayFeedback,
}

impl Measurements {
    /// Zero measurements at time 0 (nothing fresh).
    pub fn zero() -> Self {
        Self {
            time: 0.0,
            drives: PerActuator([DriveFeedback::ZERO; 6]),
            platform: PlatformFeedback {
                pose: Vector6::zeros(),
                acceleration: Vector3::zeros(),
                angular_acceleration: Vector3::zeros(),
                fresh: false,
            },
            specimen: SpecimenFeedback::NONE,
            array: ArrayFeedback::NONE,
        }
    }

    /// The six pose-coordinate accelerations [ẍ, ÿ, z̈, α̈, β̈, γ̈] the platform sensor
    /// measured, m/s² and rad/s² (a vibration test's control channels).
    pub fn control_accelerations(&self) -> [f64; 6] {
        let (a, w) = (
            &self.platform.acceleration,
            &self.platform.angular_acceleration,
        );
        [a.x, a.y, a.z, w.x, w.y, w.z]
    }

    /// Measured actuator lengths S1–T3, m.
    pub fn lengths(&self) -> Vector6 {
        Vector6::from_fn(|i, _| self.drives.get(i).map_or(f64::NAN, |d| d.length))
    }
}

/// One sample of the desired platform motion: absolute pose of P in the base frame and its
/// pose-coordinate rates and accelerations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Setpoint {
    /// Desired pose [x, y, z, α, β, γ], m and rad (absolute, not an offset).
    pub pose: Vector6,
    /// Its time derivative.
    pub rates: Vector6,
    /// Its second time derivative.
    pub accel: Vector6,
}

impl Setpoint {
    /// Standing still at `pose`.
    pub fn hold(pose: Vector6) -> Self {
        Self {
            pose,
            rates: Vector6::zeros(),
            accel: Vector6::zeros(),
        }
    }
}

/// The command to one valve drive. In [`CommandMode::Spool`] only `spool` is sent; in
/// [`CommandMode::PositionForce`] `position` and `force` are.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ActuatorCommand {
    /// Spool set-point as a fraction of full opening, −1…1 (positive extends the actuator).
    pub spool: f64,
    /// Actuator length set-point between joint centres, m.
    pub position: f64,
    /// Force feed-forward, N (positive pushes the cylinder's ends apart).
    pub force: f64,
}

impl ActuatorCommand {
    /// Spool closed, zero force, at `position`.
    pub const fn hold(position: f64) -> Self {
        Self {
            spool: 0.0,
            position,
            force: 0.0,
        }
    }
}

/// The commands of one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Commands {
    /// How the drives interpret the commands (from the deployment).
    pub mode: CommandMode,
    /// S1–T3.
    pub actuators: PerActuator<ActuatorCommand>,
}

/// Why a control update refused to produce commands (the runtime reacts with a stop).
#[derive(Clone, Copy, Debug, PartialEq)]
#[non_exhaustive]
pub enum ControlFault {
    /// A measurement or intermediate value was NaN or infinite; `actuator` when it was one
    /// actuator's.
    NonFinite {
        /// The actuator, or `None` for the platform or the set-point.
        actuator: Option<Actuator>,
    },
    /// The set-point pose has no inverse kinematics.
    Unreachable {
        /// The actuator that cannot attain it.
        actuator: Actuator,
    },
    /// The model could not be evaluated at the measured state (e.g. singular).
    Model,
}

/// A joint-space motion controller as the runtime calls it every cycle.
pub trait MotionController {
    /// One control update: from the set-point and this cycle's measurements to the commands.
    /// `dt` is the measured period since the previous update, s.
    ///
    /// Real-time safe: no allocation, no lock, no panic, no I/O.
    fn update(
        &mut self,
        setpoint: &Setpoint,
        measurements: &Measurements,
        dt: f64,
        out: &mut Commands,
    ) -> Result<(), ControlFault>;

    /// Forgets integrator and filter state and aligns it with `measurements` (bumpless
    /// start). Real-time safe.
    fn reset(&mut self, measurements: &Measurements);
}

/// Something that responds to commands with measurements: the simulated table, or (through
/// the CAN link) the real one.
pub trait Plant {
    /// Advances the plant by `dt` seconds under `commands`.
    fn step(&mut self, commands: &Commands, dt: f64);

    /// Writes the sensors' view of the current state (noise, quantisation and latency as
    /// modelled) into `out`.
    fn measure(&mut self, out: &mut Measurements);

    /// A plant change for fault injection: every servo valve's flow gain times `k` (a
    /// simulated plant; real drives cannot). Returns whether the plant supports it.
    fn scale_valve_gain(&mut self, _k: f64) -> bool {
        false
    }

    /// The power unit's outputs this step, as the sensor/I/O node drives them: `pump` (a
    /// pressure stage energised) and `dump_closed` (the dump valve energised shut; open, its
    /// fail-safe position, it vents the supply to tank). A plant without a power-unit model
    /// ignores them.
    fn power_unit(&mut self, _pump: bool, _dump_closed: bool) {}

    /// A plant change for fault injection: the valve of actuator `index` (0–5, S1…T3) jams
    /// with its spool at `spool` (±1) whatever it is commanded. Returns whether the plant
    /// supports it.
    fn stick_valve(&mut self, _index: usize, _spool: f64) -> bool {
        false
    }

    /// A plant change for fault injection: the pump stops delivering (motor trip, broken
    /// coupling) while the power unit's own pressure switch is not told; the supply decays
    /// as the accumulator drains. Returns whether the plant supports it.
    fn lose_supply(&mut self) -> bool {
        false
    }
}
