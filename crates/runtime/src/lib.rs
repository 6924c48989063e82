//! The runtime: the fixed-rate loop and its real-time settings, the lifecycle and its
//! watchdogs, calibration, the deployment file, telemetry, the operator socket, and what the
//! running state plays (a profile or a live vibration test), with one error type for all of
//! it outside the cycle ([`Error`]). docs/runtime.md and docs/safety.md describe it.
#![doc = include_str!("../README.md")]
#![warn(unreachable_pub)]

pub mod calib;
pub mod deployment;
pub mod driver;
pub mod engine;
pub mod error;
pub mod hardware;
pub mod lifecycle;
pub mod link;
pub mod lock;
#[cfg(target_os = "linux")]
pub mod operator;
pub mod progress;
pub mod queue;
pub mod report;
pub mod rt;
pub mod source;
pub mod standard;
pub mod tap;
pub mod telemetry;
pub mod timing;
pub mod vibwatch;

pub use error::Error;
