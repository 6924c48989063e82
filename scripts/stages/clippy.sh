stage_clippy() { cargo clippy --workspace --all-targets --locked -- -D warnings; }
