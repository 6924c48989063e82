//! The shaketable controller: the real-time interface, motion control and the runtime.
#![doc = include_str!("../README.md")]

pub mod cmd;
pub mod io;
