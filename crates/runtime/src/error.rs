//! The runtime's one error type outside the cycle: the deployment, commissioning, a live
//! vibration test (its file, its stored FRF, its run and its report), the operator socket,
//! the signal thread and the threads the runtime starts, each naming the file, path, field
//! or node at fault. The errors of the crates below convert with `From`. The cycle's own
//! failures stay small `Copy` values ([`crate::hardware::BusFault`], the stop causes).

use std::path::PathBuf;
use std::sync::Arc;

use shaketable_vibration::error::FrfFileError;
use shaketable_vibration::spec::SpecError;
use shaketable_vibration::VibError;

use crate::deployment::DeploymentError;
use crate::link::CommissionError;

/// An error of the runtime's set-up, of a live test or of the operator interface.
///
/// `Clone` (a run report keeps a live test's outcome): the I/O errors and the report
/// writer's error it carries are shared behind an [`Arc`].
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum Error {
    /// The deployment is refused (boxed: it carries the file, the field and its value, and
    /// most other errors are small).
    Deployment(Box<DeploymentError>),
    /// Commissioning the nodes failed.
    Commission(CommissionError),
    /// Commissioning the standard-profile devices failed.
    StdCommission(crate::standard::StdCommissionError),
    /// The vibration test file is unusable (boxed: it carries the file, the field and its
    /// value).
    Spec(Box<SpecError>),
    /// The stored FRF file does not read.
    FrfFile(FrfFileError),
    /// The vibration test failed as it ran.
    Vibration(VibError),
    /// A response limit on a channel the deployment's sensor/I/O node does not carry.
    LimitChannel {
        /// The test file.
        file: PathBuf,
        /// Index of the limit in the file.
        limit: usize,
        /// Its channel.
        channel: usize,
        /// Specimen channels the node carries.
        channels: u8,
    },
    /// The stored FRF was measured at another rate than the loop runs at.
    FrfRate {
        /// The FRF file.
        file: PathBuf,
        /// Its rate, Hz.
        measured: f64,
        /// The loop's, Hz.
        rate: f64,
    },
    /// A file cannot be read.
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: Arc<std::io::Error>,
    },
    /// A thread could not be started.
    Thread {
        /// The thread's name.
        name: &'static str,
        /// Why.
        source: Arc<std::io::Error>,
    },
    /// SIGINT and SIGTERM could not be blocked for the signal thread.
    #[cfg(target_os = "linux")]
    Signals(nix::errno::Errno),
    /// The operator socket cannot be set up at `operator.socket`.
    OperatorSocket {
        /// The socket's path.
        path: PathBuf,
        /// What failed.
        problem: SocketProblem,
    },
    /// Another live instance holds the lock on an output path (the telemetry files, the
    /// operator socket).
    InUse {
        /// The path it guards.
        path: PathBuf,
        /// The lock file.
        lock: PathBuf,
        /// The holder's pid, as its lock file records it.
        pid: Option<u32>,
    },
    /// An operator command line that is none of the commands.
    UnknownCommand {
        /// The line, trimmed.
        command: String,
    },
    /// The test's report files could not be written (the binary's writer says why).
    Report(Arc<dyn std::error::Error + Send + Sync>),
    /// The test controller's thread panicked.
    TestPanicked,
}

/// What failed while setting up the operator socket.
#[derive(Debug, Clone)]
#[non_exhaustive]
pub enum SocketProblem {
    /// A file that is not a socket is in the way.
    NotASocket,
    /// A stale socket file could not be removed.
    Remove(Arc<std::io::Error>),
    /// Binding failed.
    Bind(Arc<std::io::Error>),
    /// Mode 0660 could not be set (in the private directory, before the socket is
    /// reachable).
    Chmod(Arc<std::io::Error>),
    /// The private directory the socket is bound in could not be made.
    PrivateDir(Arc<std::io::Error>),
    /// The bound socket could not be moved into place.
    Rename(Arc<std::io::Error>),
    /// Another live process answers on the socket.
    Live {
        /// Its pid (`SO_PEERCRED`), when the kernel gives it.
        pid: Option<u32>,
    },
}

impl core::fmt::Display for SocketProblem {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            SocketProblem::NotASocket => f.write_str("exists and is not a socket"),
            SocketProblem::Remove(e) => write!(f, "cannot remove the stale socket: {e}"),
            SocketProblem::Bind(e) => write!(f, "{e}"),
            SocketProblem::Chmod(e) => write!(f, "chmod 0660: {e}"),
            SocketProblem::PrivateDir(e) => write!(f, "private directory to bind in: {e}"),
            SocketProblem::Rename(e) => write!(f, "moving the bound socket into place: {e}"),
            SocketProblem::Live { pid: Some(p) } => write!(
                f,
                "another process (pid {p}) is serving it; stop that instance or choose another \
                 operator.socket"
            ),
            SocketProblem::Live { pid: None } => f.write_str(
                "another process is serving it; stop that instance or choose another \
                 operator.socket",
            ),
        }
    }
}

impl Error {
    /// `path` could not be read.
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Error {
        Error::Io {
            path: path.into(),
            source: Arc::new(source),
        }
    }

    /// The thread `name` could not be started.
    pub(crate) fn thread(name: &'static str, source: std::io::Error) -> Error {
        Error::Thread {
            name,
            source: Arc::new(source),
        }
    }
}

impl core::fmt::Display for Error {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Error::Deployment(e) => write!(f, "{e}"),
            Error::Commission(e) => write!(f, "{e}"),
            Error::StdCommission(e) => write!(f, "{e}"),
            Error::Spec(e) => write!(f, "{e}"),
            Error::FrfFile(e) => write!(f, "{e}"),
            Error::Vibration(e) => write!(f, "{e}"),
            Error::LimitChannel {
                file,
                limit,
                channel,
                channels,
            } => write!(
                f,
                "{}: limit[{limit}].channel = {channel}, but the deployment's sensor/I/O node \
                 carries {channels} specimen channel(s) (`specimen_channels` of its \
                 [[can.node]])",
                file.display()
            ),
            Error::FrfRate {
                file,
                measured,
                rate,
            } => write!(
                f,
                "{}: measured at {measured} Hz, the loop runs at {rate} Hz",
                file.display()
            ),
            Error::Io { path, source } => write!(f, "{}: {source}", path.display()),
            Error::Thread { name, source } => {
                write!(f, "cannot start the {name} thread: {source}")
            }
            #[cfg(target_os = "linux")]
            Error::Signals(e) => write!(f, "blocking signals: {e}"),
            Error::OperatorSocket { path, problem } => {
                write!(f, "operator.socket {}: {problem}", path.display())
            }
            Error::InUse { path, lock, pid } => {
                write!(
                    f,
                    "{}: in use by another shaketable instance",
                    path.display()
                )?;
                match pid {
                    Some(p) => write!(f, " (pid {p}")?,
                    None => f.write_str(" (pid unknown")?,
                }
                write!(
                    f,
                    ", lock {}); stop it or choose another path",
                    lock.display()
                )
            }
            Error::UnknownCommand { command } => write!(
                f,
                "unknown command {command:?}; one of status, pause, resume, abort, stop, \
                 emergency"
            ),
            Error::Report(e) => write!(f, "report: {e}"),
            Error::TestPanicked => f.write_str("the test controller's thread panicked"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Deployment(e) => Some(e.as_ref()),
            Error::Commission(e) => Some(e),
            Error::StdCommission(e) => Some(e),
            Error::Spec(e) => Some(e.as_ref()),
            Error::FrfFile(e) => Some(e),
            Error::Vibration(e) => Some(e),
            Error::Io { source, .. } | Error::Thread { source, .. } => Some(source.as_ref()),
            #[cfg(target_os = "linux")]
            Error::Signals(e) => Some(e),
            Error::OperatorSocket {
                problem:
                    SocketProblem::Remove(e)
                    | SocketProblem::Bind(e)
                    | SocketProblem::Chmod(e)
                    | SocketProblem::PrivateDir(e)
                    | SocketProblem::Rename(e),
                ..
            } => Some(e.as_ref()),
            Error::Report(e) => Some(e.as_ref()),
            _ => None,
        }
    }
}

impl From<DeploymentError> for Error {
    fn from(e: DeploymentError) -> Self {
        Error::Deployment(Box::new(e))
    }
}

impl From<CommissionError> for Error {
    fn from(e: CommissionError) -> Self {
        Error::Commission(e)
    }
}

impl From<crate::standard::StdCommissionError> for Error {
    fn from(e: crate::standard::StdCommissionError) -> Self {
        Error::StdCommission(e)
    }
}

impl From<SpecError> for Error {
    fn from(e: SpecError) -> Self {
        Error::Spec(Box::new(e))
    }
}

impl From<FrfFileError> for Error {
    fn from(e: FrfFileError) -> Self {
        Error::FrfFile(e)
    }
}

impl From<VibError> for Error {
    fn from(e: VibError) -> Self {
        Error::Vibration(e)
    }
}

impl From<shaketable_vibration::sequence::ReportError> for Error {
    fn from(e: shaketable_vibration::sequence::ReportError) -> Self {
        Error::Report(Arc::from(e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_read_as_sentences_naming_what_is_at_fault() {
        let e = Error::LimitChannel {
            file: "random.toml".into(),
            limit: 0,
            channel: 5,
            channels: 4,
        };
        let m = e.to_string();
        assert!(m.starts_with("random.toml: limit[0].channel = 5"), "{m}");
        let e = Error::UnknownCommand {
            command: "bogus".into(),
        };
        assert_eq!(
            e.to_string(),
            "unknown command \"bogus\"; one of status, pause, resume, abort, stop, emergency"
        );
        let e = Error::io(
            "x.csv",
            std::io::Error::new(std::io::ErrorKind::NotFound, "gone"),
        );
        assert_eq!(e.to_string(), "x.csv: gone");
        assert!(std::error::Error::source(&e).is_some());
    }
}
