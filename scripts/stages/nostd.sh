# The numeric crates build for a bare-metal Cortex-M target: proof that they are no_std.
stage_nostd() {
  cargo build --locked -p shaketable-kinematics --no-default-features --target thumbv7em-none-eabihf
  cargo build --locked -p shaketable-dynamics --no-default-features --target thumbv7em-none-eabihf
}
