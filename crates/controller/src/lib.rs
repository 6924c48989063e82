//! The shaketable controller: the real-time interface, motion control and the runtime.
#![doc = include_str!("../README.md")]

pub mod cmd;
pub mod command;
pub mod control;
pub mod deployment;
pub mod io;
pub mod precheck;
pub mod profile;
pub mod report;
pub mod runtime;
pub mod sim;
pub mod telemetry;
pub mod vibration;
