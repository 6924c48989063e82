stage_fmt() { cargo fmt --all -- --check; }
