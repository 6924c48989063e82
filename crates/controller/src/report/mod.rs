//! Reports the `shaketable report` subcommand regenerates.

pub mod control;
pub mod plot;
pub mod test;
