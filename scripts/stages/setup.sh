# Toolchain pieces the stages need; idempotent and quick when already present.
stage_setup() {
  rustup component add rustfmt clippy >/dev/null
  rustup target add thumbv7em-none-eabihf >/dev/null
}
