# The whole system over real SocketCAN: `shaketable run` against `shaketable-drive-sim` on
# vcan0/vcan1 (CAN FD MTU) inside the qemu VM of the canbus stage (Debian's kernel, -smp 2).
# Two scenarios: the 6-DOF sine (configs/profiles/sine6.toml, 10 s) through every lifecycle
# state with a tracking bound, and a heartbeat loss of T2 while running that must end in the
# fault state with cause heartbeat_lost. candump logs both; cantools decodes the log with the
# shipped DBC. Functional criteria only: the VM's loop timing (TCG) is printed, not gated.
# Installs what it needs as root on a fresh Debian machine (the canbus stage's packages).
stage_system() {
  export DEBIAN_FRONTEND=noninteractive
  local need=()
  for c in qemu-system-x86_64:qemu-system-x86 busybox:busybox-static xz:xz-utils candump:can-utils; do
    command -v "${c%%:*}" >/dev/null || need+=("${c#*:}")
  done
  command -v python3 >/dev/null || need+=(python3)
  python3 -c 'import ensurepip' 2>/dev/null || need+=(python3-venv)
  if [ "${#need[@]}" -gt 0 ] || ! apt-cache depends linux-image-amd64 2>/dev/null | grep -q 'Depends: linux-image-[0-9]'; then
    apt-get update -qq
  fi
  if [ "${#need[@]}" -gt 0 ]; then
    apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  fi

  local target_dir=${CARGO_TARGET_DIR:-$PWD/target}
  local out=$target_dir/system-vm
  rm -rf "$out"; mkdir -p "$out/files"
  # The test profile (optimised, as the test stage built it): a dev build of the controller
  # and plant is too slow to hold 1 kHz under emulation.
  local t0=$SECONDS
  cargo build --locked --profile test -p shaketable-controller --bins
  echo "system: binaries built in $((SECONDS - t0)) s"
  for b in shaketable shaketable-drive-sim; do
    # Stripped copies keep the initramfs (guest RAM) small.
    strip -o "$out/files/$b" "$target_dir/debug/$b" 2>/dev/null || cp "$target_dir/debug/$b" "$out/files/$b"
  done
  # The VM deployment: the default one on vcan0/vcan1 with the operator socket on, at 500 Hz
  # and with watchdog windows an emulated guest on a busy 2-core host can meet (it stalls for
  # tens of ms; the deployment values are covered by the in-memory tests in simulated time).
  sed -e 's/^interface = "can0"/interface = "vcan0"/' -e 's/^interface = "can1"/interface = "vcan1"/' \
    -e 's|^socket = ""|socket = "/tmp/shaketable.sock"|' \
    -e 's/^rate_hz = 1000/rate_hz = 500/' \
    -e 's/^high_pressure_timeout_s = 2.0 /high_pressure_timeout_s = 10.0 /' \
    -e 's/^drive_state_timeout_s = 0.5 /drive_state_timeout_s = 5.0 /' \
    -e 's/^stale_cycles = 5 /stale_cycles = 50 /' \
    -e 's/^tracking_error_m = 0.01 /tracking_error_m = 0.05 /' \
    -e 's/^tracking_error_cycles = 3/tracking_error_cycles = 50/' \
    -e 's/^heartbeat_timeout_ms = 250/heartbeat_timeout_ms = 1000/' \
    configs/deployment.toml >"$out/files/deployment-vcan.toml"
  cp configs/profiles/sine6.toml "$out/files/sine6.toml"
  local checkrc=0
  "$out/files/shaketable" check --config "$out/files/deployment-vcan.toml" \
    --profile "$out/files/sine6.toml" >"$out/check.log" 2>&1 || checkrc=$?

  export VCAN_VM_OUT=$out
  export VCAN_VM_CACHE=${VCAN_VM_CACHE:-$target_dir/vcan-vm-kernel}
  export VCAN_VM_TIMEOUT=${VCAN_VM_TIMEOUT:-400}
  export VCAN_VM_SMP=2
  export VCAN_VM_BINS="$out/files/shaketable $out/files/shaketable-drive-sim"
  export VCAN_VM_FILES="$out/files/deployment-vcan.toml $out/files/sine6.toml"
  t0=$SECONDS
  local vmrc=0
  scripts/vcan-vm.sh scripts/system/in-vm.sh >"$out/system.log" 2>&1 || vmrc=$?
  echo "system: VM run in $((SECONDS - t0)) s (status $vmrc)"
  cat "$out/system.log" | tr -d '\r' >"$out/system.txt"

  local venv=$target_dir/canbus-venv
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -c 'import cantools' 2>/dev/null ||
    "$venv/bin/pip" install -q --no-cache-dir --disable-pip-version-check -r scripts/canbus/requirements.txt
  local decrc=0
  "$venv/bin/python" scripts/canbus/decode_candump.py "$out/candump.log" crates/canbus/interop/shaketable.dbc \
    >"$out/decode.log" 2>&1 || decrc=$?

  "$venv/bin/python" scripts/system/verdict.py "$out/system.txt" "$out/decode.log" "$decrc" \
    "$out/check.log" "$checkrc" "$vmrc"
}
