//! Reports the `shaketable report` subcommand regenerates.

pub mod control;
pub mod plot;
pub mod run;
pub mod test;
