//! The binary's one error type: every way `shaketable` and `shaketable-drive-sim` can fail,
//! each naming the file, field, bus, node or switch at fault. The errors of the crates below
//! convert with `From` (the runtime's own [`shaketable_runtime::Error`] carries the
//! deployment's, the test file's and the live test's); `main` prints
//! `shaketable: error: {e}`, so every `Display` reads as a sentence about what is wrong.

use std::path::PathBuf;

use shaketable_canbus::config::ConfigError as CanConfigError;
use shaketable_canbus::transport::TransportError;
use shaketable_dynamics::{DynamicsError, ModelError};
use shaketable_kinematics::config::GeometryError;
use shaketable_kinematics::limits::Violation;
use shaketable_motion::control::ConfigError as ControllerConfigError;
use shaketable_motion::precheck::Rejection;
use shaketable_motion::profile::ProfileError;
use shaketable_runtime::deployment::DeploymentError;
use shaketable_runtime::link::CommissionError;
use shaketable_sim::error::{FaultSpecError, NodeError, SimError};
use shaketable_vibration::error::FrfFileError;
use shaketable_vibration::spec::SpecError;
use shaketable_vibration::VibError;

use crate::report::plot::PlotError;

/// Why a command of the binary failed.
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// The table file is unusable (the message names the file and the field).
    Table(GeometryError),
    /// The table's hydraulics do not build from it.
    Hydraulics(GeometryError),
    /// The table's home pose breaks a limit.
    HomeInfeasible(Violation),
    /// The inertial model (table and payload) cannot be used.
    Model(ModelError),
    /// The simulated plant cannot be put at rest at its start pose.
    Plant(DynamicsError),
    /// The controller does not build from the deployment's `[controller]`.
    Controller(ControllerConfigError),
    /// The deployment's `[can]` section does not plan at its loop rate.
    Can {
        /// The deployment file (`None`: the embedded default).
        file: Option<PathBuf>,
        /// What is wrong.
        error: CanConfigError,
    },
    /// Buses whose worst-case load is over the limit.
    BusLoad {
        /// The deployment file.
        file: PathBuf,
        /// The buses' names.
        buses: Vec<String>,
        /// The loop rate, Hz.
        rate_hz: f64,
    },
    /// The profile is unusable (boxed: it names file, line and field).
    Profile(Box<ProfileError>),
    /// The profile pre-check refused the profile before anything moved.
    Precheck(Box<Rejection>),
    /// The simulated table (its plant, rig, nodes or a closed-loop run) failed (boxed: it
    /// may carry a whole deployment error).
    Sim(Box<SimError>),
    /// `--plant` names no plant model.
    PlantSwitch(Box<SimError>),
    /// A `--fault` switch does not parse.
    Fault {
        /// The switch's text.
        switch: String,
        /// What is wrong.
        problem: FaultProblem,
    },
    /// A simulated bus's transport failed.
    Transport(TransportError),
    /// The simulated standard devices cannot be set up (names the file, node or switch).
    Standard(StandardSetup),
    /// A SocketCAN interface the deployment names cannot be opened.
    OpenBus {
        /// The bus's name in the deployment.
        bus: String,
        /// Its interface.
        interface: String,
        /// True for CAN FD.
        fd: bool,
        /// The OS error.
        source: std::io::Error,
    },
    /// The runtime refused the deployment, the test or its own set-up.
    Runtime(shaketable_runtime::Error),
    /// A file or directory cannot be read or written.
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A thread could not be started.
    Thread {
        /// Its name.
        name: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// JSON output could not be written.
    Json(serde_json::Error),
    /// The live console did not start (its address, its token file or a thread).
    Console(shaketable_console::Error),
    /// A figure could not be drawn or written.
    Plot(PlotError),
    /// A test run's result is not of its test file's kind.
    ResultKind {
        /// The test's name.
        test: String,
    },
    /// One of the default test files is unusable (run from elsewhere than the repository
    /// root, most likely).
    DefaultSpec(Box<SpecError>),
    /// `loop.require_realtime` is set and a real-time setting was refused.
    Realtime,
    /// A `simulate --plant-payload` file has no `[controller.payload]`.
    PlantPayload {
        /// The file.
        file: PathBuf,
    },
    /// Both `--profile` and `--test` were given to `simulate`.
    ProfileAndTest,
    /// `run` was given neither `--profile` nor `--test`, or both.
    ProfileOrTest,
    /// A vibration test on a deployment without a platform sensor (the standard profile).
    TestNeedsPlatformSensor,
    /// A command-line size outside its stated range (`--grid`): the switch and the range.
    Switch {
        /// The switch, e.g. `--grid`.
        switch: &'static str,
        /// The value and its range.
        error: shaketable_kinematics::workspace::SizeError,
    },
    /// The design study file is unusable (it names file, line, field, value and range).
    Study(Box<shaketable_design::StudyError>),
    /// `shaketable design` could not start the Python study runner.
    DesignRunner {
        /// The interpreter tried (`SHAKETABLE_PYTHON` or `python3`).
        python: String,
        /// Why.
        source: std::io::Error,
    },
    /// The interpreter lacks the `shaketable` package or its design extras.
    DesignPackage {
        /// The interpreter.
        python: String,
        /// What the interpreter said.
        detail: String,
    },
    /// `shaketable report` names no report.
    UnknownReport {
        /// The name given.
        name: String,
    },
    /// `shaketable report test --payload` names no payload.
    UnknownPayload {
        /// The value given.
        value: String,
    },
    /// `shaketable report run DIR`: a file of the directory is missing or unusable.
    RunReport {
        /// The directory.
        dir: PathBuf,
        /// The file in it.
        file: &'static str,
        /// What is wrong.
        problem: String,
    },
    /// `shaketable report run` without its directory.
    RunReportDir,
}

/// What is wrong with a `--fault` switch (`<seconds>@<fault>`).
#[derive(Debug)]
#[non_exhaustive]
pub enum FaultProblem {
    /// No `@` between time and fault.
    NoAt,
    /// The time is not a number.
    Time(std::num::ParseFloatError),
    /// The time is not in [0, 1e6] s.
    TimeRange(f64),
    /// The fault does not parse (it names its text and the column).
    Kind(FaultSpecError),
    /// A fault of the host or its CAN controllers given to the drive simulator, which only
    /// serves the nodes (`shaketable simulate` applies it).
    HostFault,
}

impl Error {
    /// `path` cannot be read or written.
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io {
            path: path.into(),
            source,
        }
    }
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Table(e) => write!(f, "{e}"),
            Error::Hydraulics(e) => write!(f, "hydraulics: {e}"),
            Error::HomeInfeasible(v) => write!(f, "home pose infeasible: {v}"),
            Error::Model(e) => write!(f, "{e}"),
            Error::Plant(e) => write!(f, "plant at rest: {e}"),
            Error::Controller(e) => write!(f, "{e}"),
            Error::Can { file, error } => match file {
                Some(p) => write!(f, "{}: can: {error}", p.display()),
                None => write!(f, "deployment: can: {error}"),
            },
            Error::BusLoad {
                file,
                buses,
                rate_hz,
            } => write!(
                f,
                "{}: can.bus {}: worst-case load over the limit at {rate_hz} Hz",
                file.display(),
                buses.join(", ")
            ),
            Error::Profile(e) => write!(f, "{e}"),
            Error::Precheck(e) => write!(f, "{e}"),
            Error::Sim(e) => write!(f, "{e}"),
            Error::PlantSwitch(e) => write!(f, "--plant: {e}"),
            Error::Fault { switch, problem } => match problem {
                FaultProblem::NoAt => {
                    write!(f, "--fault {switch}: expected <seconds>@<fault>")
                }
                FaultProblem::Time(e) => write!(f, "--fault {switch}: {e}"),
                FaultProblem::TimeRange(t) => {
                    write!(f, "--fault {switch}: time {t} must be in [0, 1e6] s")
                }
                // The fault's own error quotes the fault's text and the column.
                FaultProblem::Kind(e) => write!(f, "--fault {switch}: {e}"),
                FaultProblem::HostFault => write!(
                    f,
                    "--fault {switch}: a fault of the host or its CAN controllers; the drive \
                     simulator serves only the nodes (use `shaketable simulate --fault`)"
                ),
            },
            Error::Transport(e) => write!(f, "simulated bus: {e}"),
            Error::Standard(e) => e.fmt(f),
            Error::OpenBus {
                bus,
                interface,
                fd,
                source,
            } => write!(
                f,
                "can.bus \"{bus}\": cannot open SocketCAN interface \"{interface}\" ({}): \
                 {source}; the interface must exist and be up (`ip link show {interface}`)",
                if *fd { "CAN FD" } else { "classic CAN" },
            ),
            Error::Runtime(e) => write!(f, "{e}"),
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Thread { name, source } => {
                write!(f, "cannot start the {name} thread: {source}")
            }
            Error::Json(e) => write!(f, "JSON output: {e}"),
            Error::Console(e) => write!(f, "{e}"),
            Error::Plot(e) => write!(f, "{e}"),
            Error::ResultKind { test } => {
                write!(f, "{test}: the run's result is not of the test file's kind")
            }
            Error::DefaultSpec(e) => write!(
                f,
                "{e} (run from the repository root, or name test files with --spec)"
            ),
            Error::Realtime => f.write_str(
                "loop.require_realtime = true and a real-time setting was refused (see above)",
            ),
            Error::PlantPayload { file } => write!(
                f,
                "{}: --plant-payload: no [controller.payload] section (mass, com, size: the \
                 simulated table's payload)",
                file.display()
            ),
            Error::ProfileAndTest => {
                f.write_str("--profile and --test exclude each other: run a profile or a test")
            }
            Error::ProfileOrTest => f.write_str("run needs exactly one of --profile and --test"),
            Error::TestNeedsPlatformSensor => f.write_str(
                "a vibration test controls the platform's accelerations and needs the platform \
                 sensor of the project's own sensor/I/O node (configs/deployment.toml); this \
                 deployment's standard devices (CiA 408 valves, CiA 406 position sensors, \
                 CiA 401/404 modules) measure no platform acceleration: run profiles on it \
                 (--profile), or add the platform sensor node",
            ),
            Error::UnknownReport { name } => {
                write!(f, "unknown report \"{name}\" (control, test, run)")
            }
            Error::RunReport { dir, file, problem } => {
                write!(f, "report run {}: {file}: {problem}", dir.display())
            }
            Error::RunReportDir => write!(
                f,
                "report run: name the telemetry (or test report) directory: shaketable report run DIR"
            ),
            Error::UnknownPayload { value } => {
                write!(f, "--payload \"{value}\": must be rated, none or both")
            }
            Error::Switch { switch, error } => write!(
                f,
                "{switch} {}: must be in [{}, {}]",
                error.value, error.min, error.max
            ),
            Error::Study(e) => write!(f, "{e}"),
            Error::DesignRunner { python, source } => write!(
                f,
                "cannot start the study runner `{python} -m shaketable.design` ({source}); set \
                 SHAKETABLE_PYTHON to an interpreter with the package: pip install ./python[design]"
            ),
            Error::DesignPackage { python, detail } => write!(
                f,
                "{python} cannot import the study runner shaketable.design ({detail}): install \
                 the package with its design extras, pip install ./python[design] (or set \
                 SHAKETABLE_PYTHON to an interpreter that has it)"
            ),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Table(e) | Error::Hydraulics(e) => Some(e),
            Error::Model(e) => Some(e),
            Error::Plant(e) => Some(e),
            Error::Controller(e) => Some(e),
            Error::Can { error, .. } => Some(error),
            Error::Profile(e) => Some(e.as_ref()),
            Error::Sim(e) | Error::PlantSwitch(e) => Some(e.as_ref()),
            Error::Fault {
                problem: FaultProblem::Time(e),
                ..
            } => Some(e),
            Error::Fault {
                problem: FaultProblem::Kind(e),
                ..
            } => Some(e),
            Error::Transport(e) => Some(e),
            Error::OpenBus { source, .. }
            | Error::Io { source, .. }
            | Error::Thread { source, .. } => Some(source),
            Error::Runtime(e) => Some(e),
            Error::Json(e) => Some(e),
            Error::Console(e) => Some(e),
            Error::Study(e) => Some(e.as_ref()),
            Error::DesignRunner { source, .. } => Some(source),
            Error::Plot(e) => Some(e),
            Error::DefaultSpec(e) => Some(e.as_ref()),
            _ => None,
        }
    }
}

impl From<GeometryError> for Error {
    /// A [`GeometryError`] met without other context is the table file's (the hydraulics'
    /// is mapped to [`Error::Hydraulics`] where they are built).
    fn from(e: GeometryError) -> Self {
        Error::Table(e)
    }
}

impl From<ModelError> for Error {
    fn from(e: ModelError) -> Self {
        Error::Model(e)
    }
}

impl From<DynamicsError> for Error {
    fn from(e: DynamicsError) -> Self {
        Error::Plant(e)
    }
}

impl From<ControllerConfigError> for Error {
    fn from(e: ControllerConfigError) -> Self {
        Error::Controller(e)
    }
}

impl From<ProfileError> for Error {
    fn from(e: ProfileError) -> Self {
        Error::Profile(Box::new(e))
    }
}

impl From<Rejection> for Error {
    fn from(e: Rejection) -> Self {
        Error::Precheck(Box::new(e))
    }
}

impl From<SimError> for Error {
    fn from(e: SimError) -> Self {
        Error::Sim(Box::new(e))
    }
}

impl From<NodeError> for Error {
    fn from(e: NodeError) -> Self {
        Error::Sim(Box::new(SimError::Node(e)))
    }
}

impl From<TransportError> for Error {
    fn from(e: TransportError) -> Self {
        Error::Transport(e)
    }
}

impl From<shaketable_runtime::Error> for Error {
    fn from(e: shaketable_runtime::Error) -> Self {
        Error::Runtime(e)
    }
}

impl From<DeploymentError> for Error {
    fn from(e: DeploymentError) -> Self {
        Error::Runtime(e.into())
    }
}

impl From<CommissionError> for Error {
    fn from(e: CommissionError) -> Self {
        Error::Runtime(e.into())
    }
}

impl From<shaketable_runtime::standard::StdCommissionError> for Error {
    fn from(e: shaketable_runtime::standard::StdCommissionError) -> Self {
        Error::Runtime(e.into())
    }
}

impl From<SpecError> for Error {
    fn from(e: SpecError) -> Self {
        Error::Runtime(e.into())
    }
}

impl From<FrfFileError> for Error {
    fn from(e: FrfFileError) -> Self {
        Error::Runtime(e.into())
    }
}

impl From<VibError> for Error {
    fn from(e: VibError) -> Self {
        Error::Runtime(e.into())
    }
}

impl From<PlotError> for Error {
    fn from(e: PlotError) -> Self {
        Error::Plot(e)
    }
}

impl From<serde_json::Error> for Error {
    fn from(e: serde_json::Error) -> Self {
        Error::Json(e)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_keep_what_the_scripts_and_docs_quote() {
        let e = Error::OpenBus {
            bus: "can0".into(),
            interface: "can0".into(),
            fd: true,
            source: std::io::Error::from_raw_os_error(19),
        };
        let m = e.to_string();
        assert!(
            m.starts_with("can.bus \"can0\": cannot open SocketCAN interface \"can0\" (CAN FD): "),
            "{m}"
        );
        let e = Error::Fault {
            switch: "x@drop:S1".into(),
            problem: FaultProblem::Time("x".parse::<f64>().unwrap_err()),
        };
        assert!(e.to_string().starts_with("--fault x@drop:S1: "), "{e}");
    }
}

/// Why the simulated standard devices cannot be set up (`simulate` and
/// `shaketable-drive-sim --profile cia408` on a standard deployment).
#[derive(Debug)]
pub enum StandardSetup {
    /// `simulate --fault` takes the own drives' faults; a standard deployment's devices take
    /// theirs in `shaketable-drive-sim --profile cia408`.
    OwnFaultsOnStandard,
    /// `--profile cia408` without `--config`: the embedded default is the own drives'.
    NeedsDeployment,
    /// The deployment given has no standard node.
    NotStandard {
        /// The deployment file.
        file: PathBuf,
    },
    /// A node's EDS cannot be served as a slave.
    Devices(shaketable_canbus::standard::slave::SlaveError),
    /// A `--fault` switch of the standard devices is malformed.
    Fault {
        /// The switch as given.
        switch: String,
        /// What is wrong.
        error: shaketable_sim::std_nodes::StdFaultError,
    },
}

impl std::fmt::Display for StandardSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StandardSetup::OwnFaultsOnStandard => f.write_str(
                "simulate: the --fault switches are the project's own drives'; a standard \
                 deployment's devices take theirs in shaketable-drive-sim --profile cia408",
            ),
            StandardSetup::NeedsDeployment => f.write_str(
                "the standard devices need a standard deployment: --config \
                 configs/deployment-cia408.toml (the embedded default is the project's own drives)",
            ),
            StandardSetup::NotStandard { file } => write!(
                f,
                "{}: not a standard deployment (no [[can.node]] has `profile = ...`); \
                 the project's own drives are served with --profile own",
                file.display()
            ),
            StandardSetup::Devices(e) => write!(f, "simulated standard devices: {e}"),
            StandardSetup::Fault { switch, error } => write!(f, "--fault {switch}: {error}"),
        }
    }
}
