//! The `shaketable` binary's library: the command line's offline subcommands, the reports
//! (run, control verification, vibration tests with their figures), the entry points of
//! `simulate`, `run` and `shaketable-drive-sim`, the set-up they share and the one error type.
#![doc = include_str!("../README.md")]
#![warn(unreachable_pub)]

pub mod cmd;
pub mod console;
#[cfg(target_os = "linux")]
pub mod drive_sim;
pub mod error;
pub mod report;
#[cfg(target_os = "linux")]
pub mod run;
pub mod setup;
pub mod simulate;

pub use error::Error;
