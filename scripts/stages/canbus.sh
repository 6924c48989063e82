# CAN drive link on a real kernel. Installs what it needs (as root, on a fresh Debian machine),
# builds the vcan integration test for the host (glibc; scripts/vcan-vm.sh carries its `ldd`
# libraries into the VM), runs it in a qemu VM with Debian's kernel and vcan0/vcan1, then checks
# the interop files in a venv of its own: cantools decodes the VM's candump log with the shipped
# DBC, python-canopen loads the shipped EDS files. Everything it keeps lives under target/.
stage_canbus() {
  export DEBIAN_FRONTEND=noninteractive
  local need=()
  for c in qemu-system-x86_64:qemu-system-x86 busybox:busybox-static xz:xz-utils candump:can-utils; do
    command -v "${c%%:*}" >/dev/null || need+=("${c#*:}")
  done
  command -v python3 >/dev/null || need+=(python3)
  python3 -c 'import ensurepip' 2>/dev/null || need+=(python3-venv)
  # The kernel package is resolved through the meta package, so the lists must be current.
  if [ "${#need[@]}" -gt 0 ] || ! apt-cache depends linux-image-amd64 2>/dev/null | grep -q 'Depends: linux-image-[0-9]'; then
    apt-get update -qq
  fi
  if [ "${#need[@]}" -gt 0 ]; then
    apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  fi

  local target_dir=${CARGO_TARGET_DIR:-$PWD/target}
  local out=$target_dir/canbus-vm
  mkdir -p "$out"
  export VCAN_VM_OUT=$out
  export VCAN_VM_CACHE=${VCAN_VM_CACHE:-$target_dir/vcan-vm-kernel}
  export VCAN_VM_TIMEOUT=${VCAN_VM_TIMEOUT:-300}
  local host runner_var
  host=$(rustc -vV | sed -n 's/^host: //p')
  runner_var=CARGO_TARGET_$(echo "$host" | tr 'a-z-' 'A-Z_')_RUNNER
  echo "canbus: building the vcan test ($host) and running it in the VM (TCG)"
  local t0=$SECONDS
  # Only the vcan test binary, from its own package: it needs the library's dependencies, not
  # the canbus crate's dev-dependencies (proptest). Same profile as the test stage, so in the
  # whole pipeline those dependencies are already built.
  env "$runner_var=$PWD/scripts/vcan-vm.sh" \
    cargo test --locked -p shaketable-canbus-vcan --features vcan-tests --test vcan \
    -- --nocapture --test-threads=1
  echo "canbus: vcan test built and run in $((SECONDS - t0)) s"

  local venv=$target_dir/canbus-venv
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -c 'import cantools, canopen' 2>/dev/null ||
    "$venv/bin/pip" install -q --no-cache-dir --disable-pip-version-check -r scripts/canbus/requirements.txt
  "$venv/bin/python" scripts/canbus/decode_candump.py "$out/candump.log" crates/canbus/interop/shaketable.dbc
  "$venv/bin/python" scripts/canbus/check_eds.py crates/canbus/interop
}
