//! `shaketable-drive-sim`: placeholder main, replaced below.
fn main() {}
