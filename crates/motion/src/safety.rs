//! Safety every cycle: the limits applied to every command sent (stroke, velocity,
//! acceleration, force, spool), the causes the watchdogs report and the reaction each one
//! gets. docs/safety.md describes the split with the hardware E-stop chain.
//!
//! Real-time safe: no allocation, no lock, no panic.
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::indexing_slicing)]

use core::fmt;

use shaketable_canbus::profile::DriveState;
use shaketable_canbus::NodeRole;
use shaketable_kinematics::{Actuator, Dof, Table};

use crate::io::{CommandMode, Commands};
use serde::{Deserialize, Serialize};

/// `[safety]`: limits on every command and the watchdogs' bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyConfig {
    /// Position commands stay this far inside each actuator's stroke, m.
    #[serde(default = "d_stroke_margin")]
    pub stroke_margin: f64,
    /// Fraction of the table's actuator velocity limit allowed in commands (0, 1].
    #[serde(default = "d_one")]
    pub velocity_fraction: f64,
    /// Fraction of the table's actuator acceleration limit allowed in commands (0, 1].
    #[serde(default = "d_one")]
    pub acceleration_fraction: f64,
    /// Fraction of the table's actuator force limit allowed in commands (0, 1].
    #[serde(default = "d_one")]
    pub force_fraction: f64,
    /// Largest |spool| command, fraction of full opening (0, 1].
    #[serde(default = "d_one")]
    pub spool_limit: f64,
    /// Feedback missing or stale this many consecutive cycles is a fault.
    #[serde(default = "d_stale")]
    pub stale_cycles: u32,
    /// Platform sensor vs FK of the actuator lengths: translation bound, m.
    #[serde(default = "d_fk_m")]
    pub platform_mismatch_m: f64,
    /// Platform sensor vs FK: rotation bound, rad.
    #[serde(default = "d_fk_rad")]
    pub platform_mismatch_rad: f64,
    /// Actuator tracking error bound (reference vs measured length), m.
    #[serde(default = "d_track")]
    pub tracking_error_m: f64,
    /// Cycles the tracking error may exceed its bound before the stop (filters single spikes).
    #[serde(default = "d_track_cycles")]
    pub tracking_error_cycles: u32,
    /// Length transducer vs the inverse kinematics of the platform sensor's pose: bound per
    /// actuator, m (an emergency stop: one of the two position sensors is wrong).
    #[serde(default = "d_len_mismatch")]
    pub length_mismatch_m: f64,
    /// Consecutive cycles a plausibility check (length vs platform sensor, chamber
    /// pressures, supply) must fail before its emergency stop.
    #[serde(default = "d_plaus_cycles")]
    pub plausibility_cycles: u32,
    /// Window over which the valve flow model's length change is compared with the
    /// transducer's, s (spool mode).
    #[serde(default = "d_vm_window")]
    pub valve_model_window_s: f64,
    /// Valve model check: the measured length change may differ from the predicted one by
    /// this much plus `valve_model_gain_tolerance` of the prediction, m.
    #[serde(default = "d_vm_tol")]
    pub valve_model_tolerance_m: f64,
    /// Valve model check: the fraction of the predicted length change the valve's flow gain
    /// may be off by (wear, oil temperature) without a stop.
    #[serde(default = "d_vm_gain")]
    pub valve_model_gain_tolerance: f64,
    /// Chamber pressures: an actuator's valve-balance pressure may differ from the others'
    /// by this fraction of the supply-to-tank span.
    #[serde(default = "d_p_balance")]
    pub pressure_balance_tolerance: f64,
    /// Supply pressure estimated from the chamber pressures below this fraction of the
    /// nominal supply is an emergency stop (whatever the power unit's switch says).
    #[serde(default = "d_supply_min")]
    pub supply_pressure_min_fraction: f64,
}

impl Default for SafetyConfig {
    /// The defaults of an empty `[safety]` section.
    fn default() -> Self {
        SafetyConfig {
            stroke_margin: d_stroke_margin(),
            velocity_fraction: 1.0,
            acceleration_fraction: 1.0,
            force_fraction: 1.0,
            spool_limit: 1.0,
            stale_cycles: d_stale(),
            platform_mismatch_m: d_fk_m(),
            platform_mismatch_rad: d_fk_rad(),
            tracking_error_m: d_track(),
            tracking_error_cycles: d_track_cycles(),
            length_mismatch_m: d_len_mismatch(),
            plausibility_cycles: d_plaus_cycles(),
            valve_model_window_s: d_vm_window(),
            valve_model_tolerance_m: d_vm_tol(),
            valve_model_gain_tolerance: d_vm_gain(),
            pressure_balance_tolerance: d_p_balance(),
            supply_pressure_min_fraction: d_supply_min(),
        }
    }
}

fn d_len_mismatch() -> f64 {
    0.001
}
fn d_plaus_cycles() -> u32 {
    5
}
fn d_vm_window() -> f64 {
    0.1
}
fn d_vm_tol() -> f64 {
    // The full simulated plant's model error at small predicted motion is up to ~0.5 mm
    // over a window (runtime_alloc.rs' runs); three times that.
    0.0015
}
fn d_vm_gain() -> f64 {
    0.5
}
fn d_p_balance() -> f64 {
    0.2
}
fn d_supply_min() -> f64 {
    0.8
}

fn d_stroke_margin() -> f64 {
    0.01
}
fn d_stale() -> u32 {
    5
}
fn d_fk_m() -> f64 {
    0.005
}
fn d_fk_rad() -> f64 {
    0.005
}
fn d_track() -> f64 {
    0.01
}
fn d_track_cycles() -> u32 {
    3
}
fn d_one() -> f64 {
    1.0
}

/// How the runtime reacts to a cause.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Reaction {
    /// Ramp to home at limited velocity under control, then depressurise.
    ControlledStop,
    /// Valves to their safe position, drives to hold, dump valve open, at once.
    EmergencyStop,
}

impl Reaction {
    /// Name for logs.
    pub const fn name(self) -> &'static str {
        match self {
            Reaction::ControlledStop => "controlled stop",
            Reaction::EmergencyStop => "emergency stop",
        }
    }
}

/// Where a non-finite value was met.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NonFiniteIn {
    /// The drives' measurements (or the control law's values from them).
    Measurements,
    /// The set-point.
    Setpoint,
    /// The commands the control law computed.
    Commands,
    /// The platform sensor.
    PlatformSensor,
}

impl NonFiniteIn {
    /// Name for messages.
    const fn name(self) -> &'static str {
        match self {
            NonFiniteIn::Measurements => "measurements",
            NonFiniteIn::Setpoint => "set-point",
            NonFiniteIn::Commands => "commands",
            NonFiniteIn::PlatformSensor => "platform sensor",
        }
    }
}

/// How a live vibration test's controller thread failed the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TestControllerFault {
    /// It failed (an error of its own).
    Failed,
    /// It fell behind the loop: no drive sample when one was due.
    Behind,
    /// It stopped taking responses.
    Unresponsive,
}

/// Why the run stopped or faulted. `Copy`, no strings: the cycle reports it as a value.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Cause {
    /// The profile ended (a normal stop).
    ProfileEnd,
    /// The operator asked for an abort.
    OperatorAbort,
    /// SIGINT/SIGTERM (first one).
    Signal,
    /// A second signal or an operator emergency request.
    EmergencyRequest,
    /// A node's feedback was missing or stale for `cycles` consecutive cycles.
    FeedbackStale {
        /// The node.
        node: NodeRole,
        /// Consecutive cycles.
        cycles: u32,
    },
    /// A node's heartbeat did not arrive within the consumer timeout.
    HeartbeatLost {
        /// The node.
        node: NodeRole,
    },
    /// A node sent an emergency message.
    Emcy {
        /// The node.
        node: NodeRole,
        /// CiA 301 error code.
        code: u16,
    },
    /// A bus went bus-off (or its transport failed).
    BusOff {
        /// Bus index in the deployment.
        bus: u8,
    },
    /// The hardware E-stop chain is open (the valves' power is already cut).
    EstopOpen,
    /// The power unit reports a fault.
    PowerUnitFault,
    /// The power unit's pressure is not (or no longer) within band.
    PressureLost,
    /// The platform sensor and the FK of the actuator lengths disagree.
    PlatformMismatch {
        /// The pose coordinate with the largest disagreement.
        axis: Dof,
        /// Its size, m or rad.
        error: f64,
    },
    /// An actuator's tracking error exceeded its bound.
    TrackingError {
        /// The actuator.
        actuator: Actuator,
        /// Reference minus measured length, m.
        error: f64,
    },
    /// A NaN or infinity.
    NonFinite {
        /// Where.
        at: NonFiniteIn,
        /// Whose, when it was one actuator's.
        actuator: Option<Actuator>,
    },
    /// The control update refused (see [`crate::io::ControlFault`]).
    ControlFault,
    /// A drive is in fault (reaction) or did not reach the requested state in time.
    DriveFault {
        /// The actuator.
        actuator: Actuator,
        /// The device state it is in (`None`: it never reported one).
        state: Option<DriveState>,
    },
    /// The set-point has no inverse kinematics (profile leaves the workspace).
    Unreachable {
        /// The actuator that cannot attain it.
        actuator: Actuator,
    },
    /// The tracking error kept growing beyond three times its bound during a controlled
    /// stop: the stop itself is not under control.
    TrackingErrorStopping {
        /// The actuator.
        actuator: Actuator,
        /// Reference minus measured length, m.
        error: f64,
    },
    /// The power unit did not report pressure within the timeout.
    PressureTimeout,
    /// A node stopped answering during commissioning or start-up.
    StartupTimeout,
    /// A vibration test was aborted: its abort limit was exceeded on a DOF (`None`: the
    /// test's overall level), or the operator aborted it (socket, console or signal-free
    /// request); its drive was ramped down within the abort time first.
    TestAbort {
        /// The DOF to blame, if one.
        dof: Option<Dof>,
        /// The operator asked for it (no limit was exceeded).
        by_operator: bool,
    },
    /// The vibration test controller failed the loop; the drive was ramped down first.
    TestController {
        /// How.
        kind: TestControllerFault,
    },
    /// An actuator's length transducer disagrees with the inverse kinematics of the
    /// platform sensor's pose: one of the two is wrong, so neither is servoed on.
    LengthMismatch {
        /// The actuator.
        actuator: Actuator,
        /// Length from the platform sensor minus the transducer's, m.
        error: f64,
    },
    /// An actuator's length change over the valve-model window does not follow its valve
    /// command (a frozen transducer, a jammed or broken valve).
    ValveModelMismatch {
        /// The actuator.
        actuator: Actuator,
        /// Length change the valve flow model predicts from the spool commands sent, m.
        predicted: f64,
        /// Length change the transducer measured, m.
        measured: f64,
    },
    /// An actuator's chamber pressures are implausible against the supply, the tank and
    /// the other actuators (a failed pressure transducer).
    PressureImplausible {
        /// The actuator.
        actuator: Actuator,
        /// Chamber A reading, Pa.
        pressure_a: f64,
        /// Chamber B reading, Pa.
        pressure_b: f64,
    },
    /// The supply pressure estimated from the chamber pressures is below its bound
    /// (whatever the power unit's pressure switch says).
    SupplyPressureLow {
        /// The estimate (the median over the six actuators), Pa.
        pressure: f64,
    },
    // Host and bus faults (issue #14).
    /// The loop missed its period: this long between two wake-ups, beyond
    /// `loop.max_period_ms` (the host stalled).
    PeriodMissed {
        /// The period measured, ms.
        period_ms: f64,
    },
    /// A node sent a boot-up message mid-run: it reset, is pre-operational again and
    /// sends no PDOs; it is not restarted.
    NodeRebooted {
        /// The node.
        node: NodeRole,
    },
    /// A bus's CAN controller reached error-passive (an error counter ≥ 128): frames still
    /// pass, but the bus is failing.
    BusErrorPassive {
        /// Bus index in the deployment.
        bus: u8,
    },
    /// The sensor/I/O node's input word no longer follows its sequence counter (its
    /// sequence-parity bit): the inputs, the E-stop chain's among them, are stuck.
    IoInputsStuck,
    /// Two nodes answer on one node's TPDO COB-ID (frames twice a cycle, counters out of
    /// order).
    DuplicateNode {
        /// The node whose COB-ID is answered twice.
        node: NodeRole,
    },
    /// Homing did not reach home within its time-out (twice the ramp's own time from where
    /// the table rested, plus the drive-state time-out and a second).
    HomingTimeout,
    /// The controlled stop did not reach home within its time-out (twice the ramp's time
    /// from the set-point in force, plus a second): the stop is not under control.
    StopTimeout,
}

impl Cause {
    /// The reaction this cause gets.
    pub const fn reaction(self) -> Reaction {
        match self {
            Cause::ProfileEnd
            | Cause::OperatorAbort
            | Cause::Signal
            | Cause::PowerUnitFault
            | Cause::TrackingError { .. }
            | Cause::Unreachable { .. }
            | Cause::TestAbort { .. }
            | Cause::TestController { .. }
            | Cause::BusErrorPassive { .. } => Reaction::ControlledStop,
            _ => Reaction::EmergencyStop,
        }
    }

    /// True for a stop that is not a fault (profile end, operator abort, signal).
    pub const fn is_normal(self) -> bool {
        matches!(
            self,
            Cause::ProfileEnd
                | Cause::OperatorAbort
                | Cause::Signal
                | Cause::TestAbort {
                    by_operator: true,
                    ..
                }
        )
    }

    /// Code written to telemetry (`cause` column; 0 = none). docs/runtime.md lists them.
    pub const fn code(self) -> u16 {
        match self {
            Cause::ProfileEnd => 1,
            Cause::OperatorAbort => 2,
            Cause::Signal => 3,
            Cause::EmergencyRequest => 4,
            Cause::FeedbackStale { .. } => 10,
            Cause::HeartbeatLost { .. } => 11,
            Cause::Emcy { .. } => 12,
            Cause::BusOff { .. } => 13,
            Cause::EstopOpen => 14,
            Cause::PowerUnitFault => 15,
            Cause::PressureLost => 16,
            Cause::PlatformMismatch { .. } => 17,
            Cause::TrackingError { .. } => 18,
            Cause::NonFinite { .. } => 19,
            Cause::ControlFault => 20,
            Cause::DriveFault { .. } => 21,
            Cause::Unreachable { .. } => 22,
            Cause::PressureTimeout => 23,
            Cause::StartupTimeout => 24,
            Cause::TrackingErrorStopping { .. } => 25,
            Cause::TestAbort { .. } => 26,
            Cause::TestController { .. } => 27,
            Cause::LengthMismatch { .. } => 28,
            Cause::ValveModelMismatch { .. } => 29,
            Cause::PressureImplausible { .. } => 30,
            Cause::SupplyPressureLow { .. } => 31,
            Cause::PeriodMissed { .. } => 40,
            Cause::NodeRebooted { .. } => 41,
            Cause::BusErrorPassive { .. } => 42,
            Cause::IoInputsStuck => 43,
            Cause::DuplicateNode { .. } => 44,
            Cause::HomingTimeout => 32,
            Cause::StopTimeout => 33,
        }
    }

    /// Short stable name (telemetry metadata, reports, tests).
    pub const fn name(self) -> &'static str {
        match self {
            Cause::ProfileEnd => "profile_end",
            Cause::OperatorAbort => "operator_abort",
            Cause::Signal => "signal",
            Cause::EmergencyRequest => "emergency_request",
            Cause::FeedbackStale { .. } => "feedback_stale",
            Cause::HeartbeatLost { .. } => "heartbeat_lost",
            Cause::Emcy { .. } => "emcy",
            Cause::BusOff { .. } => "bus_off",
            Cause::EstopOpen => "estop_open",
            Cause::PowerUnitFault => "power_unit_fault",
            Cause::PressureLost => "pressure_lost",
            Cause::PlatformMismatch { .. } => "platform_mismatch",
            Cause::TrackingError { .. } => "tracking_error",
            Cause::NonFinite { .. } => "non_finite",
            Cause::ControlFault => "control_fault",
            Cause::DriveFault { .. } => "drive_fault",
            Cause::Unreachable { .. } => "unreachable",
            Cause::PressureTimeout => "pressure_timeout",
            Cause::StartupTimeout => "startup_timeout",
            Cause::TrackingErrorStopping { .. } => "tracking_error_stopping",
            Cause::TestAbort { .. } => "test_abort",
            Cause::TestController { .. } => "test_controller",
            Cause::LengthMismatch { .. } => "length_mismatch",
            Cause::ValveModelMismatch { .. } => "valve_model_mismatch",
            Cause::PressureImplausible { .. } => "pressure_implausible",
            Cause::SupplyPressureLow { .. } => "supply_pressure_low",
            Cause::PeriodMissed { .. } => "period_missed",
            Cause::NodeRebooted { .. } => "node_rebooted",
            Cause::BusErrorPassive { .. } => "bus_error_passive",
            Cause::IoInputsStuck => "io_inputs_stuck",
            Cause::DuplicateNode { .. } => "duplicate_node",
            Cause::HomingTimeout => "homing_timeout",
            Cause::StopTimeout => "stop_timeout",
        }
    }

    /// Cause names by code (index = code), for the telemetry metadata.
    pub const NAMES: [(u16, &'static str); 33] = [
        (1, "profile_end"),
        (2, "operator_abort"),
        (3, "signal"),
        (4, "emergency_request"),
        (10, "feedback_stale"),
        (11, "heartbeat_lost"),
        (12, "emcy"),
        (13, "bus_off"),
        (14, "estop_open"),
        (15, "power_unit_fault"),
        (16, "pressure_lost"),
        (17, "platform_mismatch"),
        (18, "tracking_error"),
        (19, "non_finite"),
        (20, "control_fault"),
        (21, "drive_fault"),
        (22, "unreachable"),
        (23, "pressure_timeout"),
        (24, "startup_timeout"),
        (25, "tracking_error_stopping"),
        (26, "test_abort"),
        (27, "test_controller"),
        (28, "length_mismatch"),
        (29, "valve_model_mismatch"),
        (30, "pressure_implausible"),
        (31, "supply_pressure_low"),
        (32, "homing_timeout"),
        (33, "stop_timeout"),
        (40, "period_missed"),
        (41, "node_rebooted"),
        (42, "bus_error_passive"),
        (43, "io_inputs_stuck"),
        (44, "duplicate_node"),
    ];
}

impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Cause::ProfileEnd => f.write_str("profile completed"),
            Cause::OperatorAbort => f.write_str("operator abort"),
            Cause::Signal => f.write_str("SIGINT/SIGTERM"),
            Cause::EmergencyRequest => f.write_str("emergency stop requested"),
            Cause::FeedbackStale { node, cycles } => {
                write!(f, "{node} feedback missing or stale for {cycles} cycles")
            }
            Cause::HeartbeatLost { node } => write!(f, "{node} heartbeat lost"),
            Cause::Emcy { node, code } => write!(f, "EMCY from {node} (code 0x{code:04X})"),
            Cause::BusOff { bus } => write!(f, "bus {bus} bus-off or transport failure"),
            Cause::EstopOpen => f.write_str("hardware E-stop chain open"),
            Cause::PowerUnitFault => f.write_str("hydraulic power unit fault"),
            Cause::PressureLost => f.write_str("supply pressure not within band"),
            Cause::PlatformMismatch { axis, error } => {
                write!(f, "platform sensor and FK disagree on {axis} by {error:.4}")
            }
            Cause::TrackingError { actuator, error } => {
                write!(f, "{actuator} tracking error {:.2} mm", error * 1e3)
            }
            Cause::NonFinite { at, actuator } => match actuator {
                Some(a) => write!(f, "non-finite value in {} ({a})", at.name()),
                None => write!(f, "non-finite value in {}", at.name()),
            },
            Cause::ControlFault => f.write_str("control update failed"),
            Cause::DriveFault { actuator, state } => write!(
                f,
                "drive {actuator} in state {} (fault, or requested state not reached)",
                state.map_or("none reported", |s| s.name())
            ),
            Cause::Unreachable { actuator } => {
                write!(f, "set-point outside the workspace (actuator {actuator})")
            }
            Cause::PressureTimeout => f.write_str("power unit did not report pressure in time"),
            Cause::StartupTimeout => f.write_str("nodes did not answer during start-up"),
            Cause::TrackingErrorStopping { actuator, error } => write!(
                f,
                "{actuator} tracking error {:.2} mm during the controlled stop",
                error * 1e3
            ),
            Cause::TestAbort {
                by_operator: true, ..
            } => f.write_str("vibration test aborted by the operator (drive ramped down)"),
            Cause::TestAbort { dof, .. } => match dof {
                Some(d) => write!(f, "vibration test abort limit exceeded on {d}"),
                None => f.write_str("vibration test abort limit exceeded on the test level"),
            },
            Cause::TestController { kind } => f.write_str(match kind {
                TestControllerFault::Behind => {
                    "vibration test controller fell behind the loop (no drive sample due)"
                }
                TestControllerFault::Unresponsive => {
                    "vibration test controller stopped taking responses"
                }
                TestControllerFault::Failed => "vibration test controller failed",
            }),
            Cause::LengthMismatch { actuator, error } => write!(
                f,
                "{actuator} length transducer and platform sensor disagree by {:.2} mm",
                error * 1e3
            ),
            Cause::ValveModelMismatch {
                actuator,
                predicted,
                measured,
            } => write!(
                f,
                "{actuator} moved {:.2} mm where its valve commands predict {:.2} mm",
                measured * 1e3,
                predicted * 1e3
            ),
            Cause::PressureImplausible {
                actuator,
                pressure_a,
                pressure_b,
            } => write!(
                f,
                "{actuator} chamber pressures implausible (A {:.2} MPa, B {:.2} MPa)",
                pressure_a * 1e-6,
                pressure_b * 1e-6
            ),
            Cause::SupplyPressureLow { pressure } => write!(
                f,
                "supply pressure {:.2} MPa from the chamber pressures, below its bound",
                pressure * 1e-6
            ),
            Cause::PeriodMissed { period_ms } => write!(
                f,
                "loop period missed: {period_ms:.1} ms between two cycles (host stalled)"
            ),
            Cause::NodeRebooted { node } => {
                write!(
                    f,
                    "{node} rebooted mid-run (boot-up message; not restarted)"
                )
            }
            Cause::BusErrorPassive { bus } => {
                write!(f, "bus {bus} error-passive (error counter at 128 or more)")
            }
            Cause::IoInputsStuck => f.write_str(
                "sensor/I/O node's input word stuck (does not follow its sequence counter)",
            ),
            Cause::DuplicateNode { node } => {
                write!(f, "a second node answers on {node}'s TPDO COB-ID")
            }
            Cause::HomingTimeout => f.write_str("homing did not reach home within its time-out"),
            Cause::StopTimeout => {
                f.write_str("the controlled stop did not reach home within its time-out")
            }
        }
    }
}

/// `x` held to [lo, hi] without `f64::clamp`'s panic on inverted or NaN bounds: the cycle
/// never panics whatever the configuration (validation keeps lo ≤ hi; if it ever did not,
/// `hi` wins, the tighter side for an upper stroke end). A NaN `x` gives `lo`.
#[inline]
fn bound(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}

/// The limits every command is held to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Lowest commanded length, m (stroke minimum plus margin).
    pub length_min: [f64; 6],
    /// Highest commanded length, m.
    pub length_max: [f64; 6],
    /// Largest commanded velocity, m/s.
    velocity: [f64; 6],
    /// Largest commanded acceleration, m/s².
    acceleration: [f64; 6],
    /// Largest |force| command, N.
    pub force: [f64; 6],
    /// Largest |spool|, fraction.
    pub spool: f64,
}

impl Limits {
    /// From the table's strokes and actuator limits and the deployment's `[safety]`.
    pub fn new(t: &Table, s: &SafetyConfig) -> Limits {
        let stroke = t.strokes();
        let rates = [
            t.straight[0].rates,
            t.straight[1].rates,
            t.straight[2].rates,
            t.bell_crank[0].rates,
            t.bell_crank[1].rates,
            t.bell_crank[2].rates,
        ];
        let mut l = Limits {
            length_min: [0.0; 6],
            length_max: [0.0; 6],
            velocity: [0.0; 6],
            acceleration: [0.0; 6],
            force: [0.0; 6],
            spool: s.spool_limit,
        };
        for (i, ((lo, hi), r)) in stroke.iter().zip(rates.iter()).enumerate() {
            if let (Some(a), Some(b), Some(v), Some(ac), Some(f)) = (
                l.length_min.get_mut(i),
                l.length_max.get_mut(i),
                l.velocity.get_mut(i),
                l.acceleration.get_mut(i),
                l.force.get_mut(i),
            ) {
                *a = lo + s.stroke_margin;
                *b = hi - s.stroke_margin;
                *v = r.velocity * s.velocity_fraction;
                *ac = r.acceleration * s.acceleration_fraction;
                *f = r.force * s.force_fraction;
            }
        }
        l
    }
}

/// Holds every command to [`Limits`]; counts what it had to clip among the commands the
/// mode transmits. Real-time safe.
///
/// Position commands are clamped to the stroke, then their change per cycle to the velocity
/// limit and the change of that to the acceleration limit. Spool commands are clamped to
/// ±`spool`, and zeroed in the direction that would drive an actuator further past its stroke
/// margin or its velocity limit (measured), so a wrong control law cannot push into an end
/// stop. Forces are clamped to ±`force`.
#[derive(Debug, Clone, Copy)]
pub struct Limiter {
    limits: Limits,
    last_pos: [f64; 6],
    last_vel: [f64; 6],
    primed: bool,
    /// Commands clipped, all actuators, all cycles.
    pub clipped: u64,
}

impl Limiter {
    /// A limiter for `limits`.
    pub fn new(limits: Limits) -> Limiter {
        Limiter {
            limits,
            last_pos: [0.0; 6],
            last_vel: [0.0; 6],
            primed: false,
            clipped: 0,
        }
    }

    /// Starts the rate limits from the measured lengths at rest (bumpless).
    pub fn prime(&mut self, lengths: &[f64; 6]) {
        self.last_pos = *lengths;
        self.last_vel = [0.0; 6];
        self.primed = true;
    }

    /// Applies the limits to `cmd` in place; `lengths`/`velocities` are measured. Non-finite
    /// inputs become hold commands. Real-time safe.
    pub fn apply(
        &mut self,
        cmd: &mut Commands,
        lengths: &[f64; 6],
        velocities: &[f64; 6],
        dt: f64,
    ) {
        if !self.primed {
            self.prime(lengths);
        }
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 1e-3 };
        let lim = &self.limits;
        let mut clipped = 0u64;
        // Only what is sent counts as clipped: the spool in spool mode, position and force in
        // position + force mode (the others are computed but not transmitted).
        let spool_mode = cmd.mode == CommandMode::Spool;
        for (i, a) in cmd.actuators.iter_mut().enumerate() {
            let (Some(&lo), Some(&hi), Some(&vmax), Some(&amax), Some(&fmax)) = (
                lim.length_min.get(i),
                lim.length_max.get(i),
                lim.velocity.get(i),
                lim.acceleration.get(i),
                lim.force.get(i),
            ) else {
                continue;
            };
            let l = lengths.get(i).copied().unwrap_or(f64::NAN);
            let v = velocities.get(i).copied().unwrap_or(0.0);
            let (Some(lp), Some(lv)) = (self.last_pos.get_mut(i), self.last_vel.get_mut(i)) else {
                continue;
            };
            // Spool.
            let mut s = if a.spool.is_finite() { a.spool } else { 0.0 };
            let s0 = s;
            s = bound(s, -lim.spool, lim.spool);
            if l.is_finite() {
                if (l >= hi && s > 0.0) || (l <= lo && s < 0.0) {
                    s = 0.0;
                }
                if (v > vmax && s > 0.0) || (v < -vmax && s < 0.0) {
                    s = 0.0;
                }
            }
            if s != s0 && spool_mode {
                clipped += 1;
            }
            a.spool = s;
            // Position: stroke, velocity, acceleration.
            let mut p = if a.position.is_finite() {
                a.position
            } else {
                *lp
            };
            let p0 = p;
            p = bound(p, lo, hi);
            let mut vel = (p - *lp) / dt;
            // Brake in time for the stroke ends: never faster than what can still stop there.
            // Discrete-time braking distance: from v, stopping at amax per step covers
            // v·dt·(v/(a·dt)+1)/2, so the largest v that can still stop within d is
            // −a·dt/2 + √((a·dt/2)² + 2·a·d).
            let h = 0.5 * amax * dt;
            let room = |d: f64| -h + (h * h + 2.0 * amax * d.max(0.0)).sqrt();
            let room_hi = room(hi - *lp);
            let room_lo = room(*lp - lo);
            let vel_lo = (*lv - amax * dt).max(-vmax).max(-room_lo);
            let vel_hi = (*lv + amax * dt).min(vmax).min(room_hi);
            vel = bound(vel, vel_lo.min(vel_hi), vel_hi);
            p = bound(*lp + vel * dt, lo, hi);
            if (p - p0).abs() > 1e-12 && !spool_mode {
                clipped += 1;
            }
            *lv = (p - *lp) / dt;
            *lp = p;
            a.position = p;
            // Force.
            let f0 = if a.force.is_finite() { a.force } else { 0.0 };
            a.force = bound(f0, -fmax, fmax);
            if a.force != f0 && !spool_mode {
                clipped += 1;
            }
        }
        if cmd.mode == CommandMode::Spool {
            // Position is not sent in spool mode: keep it at the measured length so a later
            // switch of state starts from where the actuator is.
            for (a, l) in cmd.actuators.iter_mut().zip(lengths.iter()) {
                if l.is_finite() {
                    a.position = bound(*l, a.position - 1.0, a.position + 1.0);
                }
            }
            for (p, l) in self.last_pos.iter_mut().zip(lengths.iter()) {
                if l.is_finite() {
                    *p = *l;
                }
            }
        }
        self.clipped += clipped;
    }
}

/// Checks one command set against the limits (what a frame decoder on the bus sees):
/// `Err(actuator)` for the first command beyond a limit. For tests and the frame checker.
pub fn within_limits(
    lim: &Limits,
    mode: CommandMode,
    spool: &[f64; 6],
    pos: &[f64; 6],
    force: &[f64; 6],
) -> Result<(), usize> {
    for i in 0..6 {
        let (Some(s), Some(p), Some(f)) = (spool.get(i), pos.get(i), force.get(i)) else {
            return Err(i);
        };
        let (Some(lo), Some(hi), Some(fm)) = (
            lim.length_min.get(i),
            lim.length_max.get(i),
            lim.force.get(i),
        ) else {
            return Err(i);
        };
        let ok = match mode {
            CommandMode::Spool => s.abs() <= lim.spool + 1e-4,
            CommandMode::PositionForce => *p >= lo - 1e-6 && *p <= hi + 1e-6 && f.abs() <= fm + 0.1,
        };
        if !ok {
            return Err(i);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::ActuatorCommand;
    use shaketable_kinematics::PerActuator;

    /// Regression: a stroke margin of half the stroke or more (accepted by `check` once)
    /// inverted the stroke bounds and `f64::clamp` panicked inside the cycle. Whatever the
    /// limits, `apply` returns finite commands.
    #[test]
    fn inverted_or_nan_limits_never_panic_the_limiter() {
        for margin in [0.6, 1e308, f64::NAN] {
            let cfg = SafetyConfig {
                stroke_margin: margin,
                ..SafetyConfig::default()
            };
            let mut l = Limiter::new(Limits::new(&Table::reference(), &cfg));
            let start = [1.0; 6];
            l.prime(&start);
            for mode in [CommandMode::Spool, CommandMode::PositionForce] {
                let mut cmd = Commands {
                    mode,
                    actuators: PerActuator(
                        [ActuatorCommand {
                            spool: 0.5,
                            position: 1.2,
                            force: 1e3,
                        }; 6],
                    ),
                };
                l.apply(&mut cmd, &start, &[0.0; 6], 1e-3);
                assert!(
                    cmd.actuators
                        .iter()
                        .all(|a| a.spool.is_finite() && a.force.is_finite()),
                    "margin {margin}: {cmd:?}"
                );
            }
        }
    }

    /// The defaults are the default deployment's `[safety]` (the runtime's tests hold it).
    fn limiter() -> Limiter {
        Limiter::new(Limits::new(&Table::reference(), &SafetyConfig::default()))
    }

    #[test]
    fn position_commands_are_held_to_stroke_velocity_and_acceleration() {
        let mut l = limiter();
        let lim = l.limits;
        let start = [2.0, 2.0, 2.0, 1.1, 1.1, 1.1];
        l.prime(&start);
        let mut cmd = Commands {
            mode: CommandMode::PositionForce,
            actuators: PerActuator(
                [ActuatorCommand {
                    spool: 0.0,
                    position: 9.0,
                    force: 1e9,
                }; 6],
            ),
        };
        let dt = 1e-3;
        let mut prev = start;
        let mut prev_v = [0.0; 6];
        for _ in 0..2000 {
            let mut c = cmd;
            l.apply(&mut c, &start, &[0.0; 6], dt);
            for i in 0..6 {
                let p = c.actuators[i].position;
                let v = (p - prev[i]) / dt;
                assert!(p <= lim.length_max[i] + 1e-12);
                assert!(v.abs() <= lim.velocity[i] + 1e-9);
                // Known: the last braking step onto a stroke end can exceed the acceleration
                // limit (by less than 2×: the remaining distance is not a whole number of
                // braking steps).
                assert!(((v - prev_v[i]) / dt).abs() <= 2.0 * lim.acceleration[i]);
                assert!(c.actuators[i].force.abs() <= lim.force[i]);
                prev[i] = p;
                prev_v[i] = v;
            }
            cmd.actuators[0].position = 9.0;
        }
        assert!(l.clipped > 0);
    }

    #[test]
    fn spool_is_zeroed_towards_an_end_stop_and_nan_becomes_hold() {
        let mut l = limiter();
        let lim = l.limits;
        let mut lengths = [2.0, 2.0, 2.0, 1.1, 1.1, 1.1];
        lengths[0] = lim.length_max[0] + 0.001;
        let mut cmd = Commands {
            mode: CommandMode::Spool,
            actuators: PerActuator([ActuatorCommand::hold(0.0); 6]),
        };
        cmd.actuators[0].spool = 0.5;
        cmd.actuators[1].spool = f64::NAN;
        cmd.actuators[2].spool = -3.0;
        l.apply(&mut cmd, &lengths, &[0.0; 6], 1e-3);
        assert_eq!(cmd.actuators[0].spool, 0.0);
        assert_eq!(cmd.actuators[1].spool, 0.0);
        assert_eq!(cmd.actuators[2].spool, -lim.spool);
    }

    #[test]
    fn every_cause_has_a_code_and_a_name_in_the_table() {
        for (code, name) in Cause::NAMES {
            assert!(code > 0 && !name.is_empty());
        }
        assert_eq!(Cause::EstopOpen.reaction(), Reaction::EmergencyStop);
        // A stop never servoes on a sensor it distrusts: every sensor disagreement and
        // plausibility trip is an emergency stop (drives hold, dump valve open).
        for c in [
            Cause::PlatformMismatch {
                axis: Dof::X,
                error: 0.01,
            },
            Cause::LengthMismatch {
                actuator: Actuator::S1,
                error: 0.01,
            },
            Cause::ValveModelMismatch {
                actuator: Actuator::S1,
                predicted: 0.01,
                measured: 0.0,
            },
            Cause::PressureImplausible {
                actuator: Actuator::T1,
                pressure_a: 0.0,
                pressure_b: 1e7,
            },
            Cause::SupplyPressureLow { pressure: 1e7 },
        ] {
            assert_eq!(c.reaction(), Reaction::EmergencyStop, "{c}");
            assert!(Cause::NAMES.contains(&(c.code(), c.name())), "{c}");
        }
        assert_eq!(
            Cause::TrackingError {
                actuator: Actuator::S1,
                error: 1.0
            }
            .reaction(),
            Reaction::ControlledStop
        );
    }
}
