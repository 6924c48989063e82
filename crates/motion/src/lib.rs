//! Motion control of the shaking table and the control cycle's vocabulary: measurements,
//! set-points and commands ([`io`]), what the running state plays and what an operator asks
//! ([`cycle`]), stop causes and command limits ([`safety`]), test profiles and their
//! pre-check, the Cartesian command generator and the joint-space control laws.
#![doc = include_str!("../README.md")]
#![warn(unreachable_pub)]

mod command;
pub mod control;
pub mod cycle;
pub mod io;
pub mod located;
pub mod precheck;
pub mod profile;
pub mod safety;
