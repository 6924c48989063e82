//! Errors of the simulated table: building a plant or the simulated rig (the errors of the
//! crates it builds from, wrapped with `From`), the simulated nodes' configuration, and the
//! simulators' switches (`--plant`, `--fault`) with the text and where in it.

use shaketable_dynamics::{DynamicsError, ModelError};
use shaketable_kinematics::config::GeometryError;
use shaketable_motion::control::ConfigError;
use shaketable_motion::profile::ProfileError;
use shaketable_runtime::deployment::DeploymentError;

use crate::run::RunError;

/// Errors of the simulated table.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum SimError {
    /// The hydraulics of the table do not build from its configuration.
    Hydraulics(GeometryError),
    /// The inertial model (table and payload) cannot be used.
    Model(ModelError),
    /// The plant cannot be put at rest at its start pose.
    Plant(DynamicsError),
    /// The controller configuration is refused.
    Controller(ConfigError),
    /// The deployment (or its controller section) is refused.
    Deployment(DeploymentError),
    /// A verification profile does not build (boxed: it names file, line and field).
    Profile(Box<ProfileError>),
    /// A closed-loop run stopped.
    Run(RunError),
    /// The simulated rig asked for more response-limit channels than the rig serves.
    TooManyChannels {
        /// Channels asked for.
        channels: usize,
        /// Most the rig serves.
        max: usize,
    },
    /// The simulated rig's rate is not finite and positive.
    Rate {
        /// Hz.
        rate_hz: f64,
    },
    /// A simulated node's configuration is refused.
    Node(NodeError),
    /// `--plant` names no plant model.
    UnknownPlant {
        /// The text given.
        name: String,
    },
    /// A `--fault` switch does not parse.
    FaultSpec(FaultSpecError),
}

impl core::fmt::Display for SimError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SimError::Hydraulics(e) => write!(f, "hydraulics: {e}"),
            SimError::Model(e) => write!(f, "{e}"),
            SimError::Plant(e) => write!(f, "plant at rest: {e}"),
            SimError::Controller(e) => write!(f, "{e}"),
            SimError::Deployment(e) => write!(f, "{e}"),
            SimError::Profile(e) => write!(f, "{e}"),
            SimError::Run(e) => write!(f, "{e}"),
            SimError::TooManyChannels { channels, max } => write!(
                f,
                "{channels} response-limit channels, the simulated rig serves at most {max}"
            ),
            SimError::Rate { rate_hz } => {
                write!(f, "rate_hz = {rate_hz}: must be finite and positive")
            }
            SimError::Node(e) => write!(f, "{e}"),
            SimError::UnknownPlant { name } => {
                write!(f, "unknown plant {name:?}; one of full, reduced")
            }
            SimError::FaultSpec(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SimError::Hydraulics(e) => Some(e),
            SimError::Model(e) => Some(e),
            SimError::Plant(e) => Some(e),
            SimError::Controller(e) => Some(e),
            SimError::Deployment(e) => Some(e),
            SimError::Profile(e) => Some(e.as_ref()),
            SimError::Run(e) => Some(e),
            SimError::Node(e) => Some(e),
            SimError::FaultSpec(e) => Some(e),
            _ => None,
        }
    }
}

impl From<GeometryError> for SimError {
    fn from(e: GeometryError) -> Self {
        SimError::Hydraulics(e)
    }
}

impl From<ModelError> for SimError {
    fn from(e: ModelError) -> Self {
        SimError::Model(e)
    }
}

impl From<DynamicsError> for SimError {
    fn from(e: DynamicsError) -> Self {
        SimError::Plant(e)
    }
}

impl From<ConfigError> for SimError {
    fn from(e: ConfigError) -> Self {
        SimError::Controller(e)
    }
}

impl From<DeploymentError> for SimError {
    fn from(e: DeploymentError) -> Self {
        SimError::Deployment(e)
    }
}

impl From<ProfileError> for SimError {
    fn from(e: ProfileError) -> Self {
        SimError::Profile(Box::new(e))
    }
}

impl From<RunError> for SimError {
    fn from(e: RunError) -> Self {
        SimError::Run(e)
    }
}

impl From<NodeError> for SimError {
    fn from(e: NodeError) -> Self {
        SimError::Node(e)
    }
}

impl From<FaultSpecError> for SimError {
    fn from(e: FaultSpecError) -> Self {
        SimError::FaultSpec(e)
    }
}

/// A simulated node's configuration that the node cannot carry: which node and why.
#[derive(Clone, Debug, PartialEq)]
pub struct NodeError {
    /// The node, as the drive simulator's switches name it (`S1`…`T3`, `IO`).
    pub node: &'static str,
    /// What is wrong.
    pub problem: NodeProblem,
}

impl core::fmt::Display for NodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "node {}: {}", self.node, self.problem)
    }
}

impl std::error::Error for NodeError {}

/// What a simulated node cannot carry.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum NodeProblem {
    /// More specimen channels than the sensor/I/O node carries.
    TooManySpecimens {
        /// Channels simulated.
        count: usize,
        /// Most the node carries.
        max: usize,
    },
    /// A specimen channel that is not a resonator on x, y or z.
    Specimen {
        /// The channel.
        channel: usize,
        /// Its DOF (0–2 allowed).
        dof: usize,
        /// Natural frequency, Hz.
        frequency: f64,
        /// Damping ratio.
        damping: f64,
    },
}

impl core::fmt::Display for NodeProblem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            NodeProblem::TooManySpecimens { count, max } => write!(
                f,
                "{count} specimen channels simulated, the sensor/I/O node carries at most {max}"
            ),
            NodeProblem::Specimen {
                channel,
                dof,
                frequency,
                damping,
            } => write!(
                f,
                "specimen channel {channel}: dof {dof} (0–2), frequency {frequency} Hz and damping {damping} must be positive"
            ),
        }
    }
}

/// A `--fault` switch (`name[:node[:value]]`) that does not parse: the text, the 1-based
/// column of the part at fault, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct FaultSpecError {
    /// The switch's text.
    pub text: String,
    /// 1-based column of the part at fault (past the end when a part is missing).
    pub column: usize,
    /// What is wrong.
    pub problem: FaultSpecProblem,
}

impl core::fmt::Display for FaultSpecError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "fault {:?}, column {}: {}",
            self.text, self.column, self.problem
        )
    }
}

impl std::error::Error for FaultSpecError {}

/// Longest host stall the `stall` fault takes, s.
pub const MAX_STALL_S: f64 = 60.0;

/// What is wrong with a `--fault` switch.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum FaultSpecProblem {
    /// No such fault.
    UnknownFault,
    /// The fault needs a node and none is given.
    NeedsNode,
    /// Not a node name.
    UnknownNode,
    /// The fault needs a value and none is given.
    NeedsValue,
    /// The value is not a number.
    Number(core::num::ParseFloatError),
    /// A valve-gain factor that is not finite and positive.
    Factor(f64),
    /// A drift rate that is not finite.
    Rate(f64),
    /// A valve opening outside ±1.
    Opening(f64),
    /// Not a chamber (a or b).
    UnknownChamber,
    /// The fault is a drive's (S1…T3), not the sensor/I/O node's.
    NeedsDrive,
    /// A host stall that is not finite and positive, s, or longer than [`MAX_STALL_S`].
    Stall(f64),
    /// Not a bus index of the deployment's (0, 1, …).
    UnknownBus,
}

impl core::fmt::Display for FaultSpecProblem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            FaultSpecProblem::UnknownFault => f.write_str(
                "unknown fault; one of drop, delay, stale, emcy, heartbeat-loss, stuck, estop, \
                 hpu-fault, sensor-nan, sensor-offset, valve-gain, frozen, drift, \
                 pressure-sensor, supply-lost, pressure-ok-drop, stuck-open, stall, reboot, \
                 error-passive, buses-off, stuck-inputs, duplicate",
            ),
            FaultSpecProblem::NeedsNode => f.write_str("needs a node (S1…T3 or IO)"),
            FaultSpecProblem::UnknownNode => f.write_str("unknown node (S1…T3 or IO)"),
            FaultSpecProblem::NeedsValue => f.write_str("needs a value"),
            FaultSpecProblem::Number(e) => write!(f, "not a number: {e}"),
            FaultSpecProblem::Factor(k) => write!(f, "factor {k} must be positive"),
            FaultSpecProblem::Rate(r) => write!(f, "drift rate {r} m/s must be finite"),
            FaultSpecProblem::Opening(x) => {
                write!(f, "spool opening {x} must be within -1 and 1")
            }
            FaultSpecProblem::UnknownChamber => f.write_str("unknown chamber (a or b)"),
            FaultSpecProblem::NeedsDrive => f.write_str("needs a drive (S1…T3), not IO"),
            FaultSpecProblem::Stall(s) => write!(
                f,
                "stall of {s} s must be positive and at most {} s",
                MAX_STALL_S
            ),
            FaultSpecProblem::UnknownBus => f.write_str("not a bus index (0, 1, …)"),
        }
    }
}
