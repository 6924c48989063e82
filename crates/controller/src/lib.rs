//! The shaketable controller: the real-time interface, motion control and the runtime.
#![doc = include_str!("../README.md")]

pub mod cmd;
pub mod io;
pub mod command;
pub mod control;
pub mod profile;
pub mod deployment;
pub mod runtime;
pub mod telemetry;
pub mod sim;
pub mod precheck;
pub mod report;
