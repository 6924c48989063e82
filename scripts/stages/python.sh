# The Python package on a fresh machine: a venv of its own, `pip install ./python[test,design]`
# (maturin builds the extension from source), the pytest suite with its independent
# cross-checks (NumPy, MuJoCo) and parity against the `shaketable` binary, the examples,
# and `maturin build --release` making a wheel that carries the stubs and py.typed.
stage_python() {
  local venv out
  venv=$(realpath -m "${PYTHON_VENV:-.venv-ci}")
  out=$(realpath -m "${PYTHON_OUT:-target/python-out}")
  # One target directory for cargo, pip and maturin, so each build reuses the last one's.
  export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
  local t0=$SECONDS
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
  # The parity tests compare against the Rust CLI; the test profile shares the test stage's
  # dependency builds.
  cargo build --locked --profile test -p shaketable-controller
  export SHAKETABLE_BIN="$CARGO_TARGET_DIR/debug/shaketable"
  "$venv/bin/python" -m pip install -q maturin
  "$venv/bin/python" -m pip install "./python[test,design]"
  echo "python: venv and package installed in $((SECONDS - t0)) s"

  # From the repository root, so `import shaketable` is the installed package, not the
  # source folder without its extension module.
  "$venv/bin/python" -m pytest python/tests -q -p no:cacheprovider
  # The stubs carry the API's docs: they must match the module's real signatures.
  "$venv/bin/python" -m mypy.stubtest shaketable._shaketable

  mkdir -p "$out"
  for example in table1 condition_maps trajectory_forces; do
    "$venv/bin/python" "python/examples/$example.py" --out "$out"
  done
  for f in table1.csv condition_maps.png trajectory_forces.png trajectory_forces.csv; do
    [ -s "$out/$f" ] || { echo "python: example output $out/$f missing" >&2; return 1; }
  done

  rm -rf "$out/wheels"
  # The same interpreter as pip's build, so cargo reuses that build.
  (cd python && "$venv/bin/maturin" build --release --locked -i "$venv/bin/python" --out "$out/wheels")
  local wheel
  wheel=$(ls "$out"/wheels/shaketable-*.whl)
  "$venv/bin/python" - "$wheel" <<'EOF'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
for need in ("shaketable/__init__.py", "shaketable/_shaketable.pyi", "shaketable/py.typed"):
    assert need in names, f"{need} missing from {sys.argv[1]}"
assert any(n.startswith("shaketable/_shaketable.") and n.endswith(".so") for n in names), names
print(f"python: wheel {sys.argv[1]} has the extension, the stubs and py.typed")
EOF
}
