# The canbus decoders under libFuzzer for a bounded time each: the `decode` target
# (crates/canbus/fuzz) runs every frame decoder of the default deployment's buses on
# arbitrary frames, the `standard` target the standard profile's decoders (CiA 408 status
# word and state machine, signal types, the CiA 306 EDS parser, the CiA 301 slave's frame
# handler on the project's valve EDS), each starting from its committed corpus; any panic,
# overflow or abort fails the stage. Needs a nightly toolchain and cargo-fuzz (installed
# here when missing); the fuzz crate is outside the workspace, so stable builds never touch
# it.
stage_fuzz() {
  local secs=${FUZZ_SECONDS:-30}
  rustup toolchain list | grep -q '^nightly' || rustup toolchain install nightly --profile minimal >/dev/null
  command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked --quiet
  local rc=0 target
  for target in decode standard; do
    local t0=$SECONDS
    # -s none: no sanitizer (the decoders are safe Rust; libFuzzer still catches panics and
    # aborts); a copy of the corpus so the committed one only changes by hand.
    local work=${CARGO_TARGET_DIR:-$PWD/target}/fuzz-corpus-$target
    rm -rf "$work"; mkdir -p "$work"; cp -r "crates/canbus/fuzz/corpus/$target/." "$work/"
    local log=${CARGO_TARGET_DIR:-$PWD/target}/fuzz-$target.log one=0
    (cd crates/canbus && cargo +nightly fuzz run -s none "$target" "$work" -- \
      -max_total_time="$secs" -seed=1 -print_final_stats=1) >"$log" 2>&1 || one=$?
    tail -n 25 "$log"
    echo "fuzz: $target ran ${secs} s in $((SECONDS - t0)) s in all (status $one)"
    [ "$one" = 0 ] || rc=$one
  done
  return "$rc"
}
