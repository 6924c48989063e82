stage_test() { cargo test --workspace --locked; }
