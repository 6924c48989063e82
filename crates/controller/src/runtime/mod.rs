//! The runtime: the fixed-rate loop and its real-time settings, the lifecycle, safety and
//! watchdogs, the simulated bus nodes, signals and the operator socket. docs/runtime.md and
//! docs/safety.md describe it.

pub mod calib;
pub mod driver;
pub mod engine;
#[cfg(target_os = "linux")]
pub mod hardware;
pub mod lifecycle;
#[cfg(unix)]
pub mod operator;
pub mod progress;
pub mod report;
pub mod rt;
pub mod safety;
pub mod simnodes;
pub mod simulate;
pub mod source;
pub mod timing;
