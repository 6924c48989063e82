# The whole system over real SocketCAN: `shaketable run` against `shaketable-drive-sim` on
# vcan0/vcan1 (CAN FD MTU) inside the qemu VM of the canbus stage (Debian's kernel, -smp 2).
# Three scenarios: the 6-DOF sine (configs/profiles/sine6.toml, 10 s) through every lifecycle
# state with a tracking bound; a heartbeat loss of T2 while running that must end in the
# fault state with cause heartbeat_lost; a short live random vibration test
# (configs/tests/vm-random.toml: 2-10 Hz on all six DOFs, `shaketable run --test` on the FRF
# the in-memory run identified) that must complete with its summary, no late drive sample and the sensor node's
# TPDO2 on the bus. candump logs all three; cantools decodes the log with
# the shipped DBC.
# Functional criteria only: the VM's loop timing (TCG) is printed, not gated, and the random
# test's spectral figures are gated only against the test's own 6 dB abort band.
# Installs what it needs as root on a fresh Debian machine (the canbus stage's packages).
#
# The VM is software-emulated (TCG): floating point runs ~100x slower than on the host, so
#  - the drive simulator runs the reduced-fidelity plant (`--plant reduced`, sim::reduced:
#    the same valve and cylinder model on the rigid-body dynamics linearised at home, ~10x
#    cheaper than the full plant, which needs ~3 ms of guest CPU per simulated ms);
#  - the loop runs at 100 Hz instead of 1 kHz, with SCHED_FIFO in the guest (controller on
#    CPU 0 at priority 80, drive simulator on CPU 1 at 70, candump niced), and the three-
#    variable law with gains for 100 Hz (see the [controller] section written below);
#  - the watchdog windows are widened to what an emulated guest on a shared host meets.
# The deployment's own rate, gains and windows are covered by the in-memory tests.
stage_system() {
  export DEBIAN_FRONTEND=noninteractive
  local need=()
  for c in qemu-system-x86_64:qemu-system-x86 busybox:busybox-static xz:xz-utils candump:can-utils \
    chrt:util-linux taskset:util-linux; do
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

  local t_stage=$SECONDS
  local target_dir=${CARGO_TARGET_DIR:-$PWD/target}
  local out=$target_dir/system-vm
  rm -rf "$out"; mkdir -p "$out/files"
  # The test profile (optimised, as the test stage built it): a dev build of the controller
  # and plant is far too slow under emulation.
  local t0=$SECONDS
  cargo build --locked --profile test -p shaketable-controller --bins
  echo "system: binaries built in $((SECONDS - t0)) s"
  for b in shaketable shaketable-drive-sim; do
    # Stripped copies keep the initramfs (guest RAM) small.
    strip -o "$out/files/$b" "$target_dir/debug/$b" 2>/dev/null || cp "$target_dir/debug/$b" "$out/files/$b"
  done
  # The VM deployment: the default one on vcan0/vcan1 with the operator socket on, and
  #  - [loop] 100 Hz, SCHED_FIFO 80 pinned to CPU 0. Under TCG the controller's cycle and the
  #    drive simulator's answer to a SYNC take 1-2.5 ms of guest time each, plus the
  #    kernel's CAN traffic and candump: 500 Hz overran every cycle, 250 Hz overran 1-55 % of
  #    its cycles depending on the host's other load; 100 Hz leaves the guest idle most of
  #    each period (3-8 % overruns seen), so the run stays functional on a shared host;
  #  - watchdog windows widened: high-pressure and drive-state timeouts, 25 stale cycles
  #    (250 ms), 1 s heartbeat timeout, tracking error 50 mm for 25 cycles, platform sensor
  #    vs FK 20 mm / 20 mrad (when the host stalls the guest for tens of ms, one bus's
  #    feedback can arrive a cycle after the other's: FK of lengths from two different plant
  #    steps then disagrees with the sensor by the motion in between);
  #  - [controller] three_variable with gains for 100 Hz. The loop delay (about two periods)
  #    puts the 1 kHz defaults' velocity feedback (kv 0.2) and ΔP gain (120 rad/s) past 90°
  #    of phase at the oil-column resonance (~22 Hz): already at 250 Hz they sustain a 24 Hz
  #    limit cycle, and computed torque or sliding mode with their 1 kHz gains track only to
  #    3-4 mm there. Without velocity feedback, with ΔP 20 rad/s, kp 15 /s and 30 ms of
  #    acceleration feed-forward (valve lag plus the loop delay) the in-memory run at 100 Hz
  #    tracks within 0.8 mm on either plant; it stays stable from kp 5 to 30 /s with ΔP 0 to
  #    40 rad/s (kp 40 needs ΔP 40; ΔP 60 oscillates).
  #  - the valve-model check (docs/safety.md) at its widest accepted bounds (5 mm + 90 % of
  #    the prediction): the drive simulator in the guest steps its plant under the last
  #    command it latched when it catches up after a stall, while the host predicted each
  #    command for its own period, so under TCG prediction and plant part by 2-7 mm; the
  #    length cross-check at its widest (5 mm), for the same reason as the platform sensor's
  #    (1.7 mm seen with the 1 mm default).
  sed -e 's/^interface = "can0"/interface = "vcan0"/' -e 's/^interface = "can1"/interface = "vcan1"/' \
    -e 's|^socket = ""|socket = "/tmp/shaketable.sock"|' \
    -e 's/^rate_hz = 1000/rate_hz = 100/' \
    -e 's/^# fifo_priority = 80 .*/fifo_priority = 80/' \
    -e 's/^# cpu_affinity = \[1\] .*/cpu_affinity = [0]/' \
    -e 's/^high_pressure_timeout_s = 2.0 /high_pressure_timeout_s = 10.0 /' \
    -e 's/^drive_state_timeout_s = 0.5 /drive_state_timeout_s = 5.0 /' \
    -e 's/^stale_cycles = 5 /stale_cycles = 25 /' \
    -e 's/^platform_mismatch_m = 0.005 /platform_mismatch_m = 0.02 /' \
    -e 's/^platform_mismatch_rad = 0.005/platform_mismatch_rad = 0.02/' \
    -e 's/^tracking_error_m = 0.01 /tracking_error_m = 0.05 /' \
    -e 's/^tracking_error_cycles = 3/tracking_error_cycles = 25/' \
    -e 's/^heartbeat_timeout_ms = 250/heartbeat_timeout_ms = 1000/' \
    -e 's/^# max_period_ms = 3.0 .*/max_period_ms = 250.0/' \
    -e 's/^tracking_error_cycles = 25.*/&\nvalve_model_tolerance_m = 0.005\nvalve_model_gain_tolerance = 0.9\nlength_mismatch_m = 0.005/' \
    configs/deployment.toml >"$out/files/deployment-vcan.toml"
  cat >>"$out/files/deployment-vcan.toml" <<'EOF'

# The system stage's VM: gains for 100 Hz (scripts/stages/system.sh).
[controller]
law = "three_variable"

[controller.three_variable]
kp = 15.0
kv = 0.0
dp_gain = 20.0
ff_acceleration = 0.03
EOF
  for k in 'rate_hz = 100' 'fifo_priority = 80' 'cpu_affinity = \[0\]' 'stale_cycles = 25' \
    'platform_mismatch_m = 0.02' 'platform_mismatch_rad = 0.02' 'heartbeat_timeout_ms = 1000' \
    'max_period_ms = 250.0' 'valve_model_tolerance_m = 0.005'; do
    grep -q "^$k" "$out/files/deployment-vcan.toml" || { echo "system: VM deployment: '$k' not set (configs/deployment.toml changed?)"; return 1; }
  done
  cp configs/profiles/sine6.toml "$out/files/sine6.toml"
  cp configs/tests/vm-random.toml "$out/files/vm-random.toml"
  local checkrc=0 checktestrc=0
  "$out/files/shaketable" check --config "$out/files/deployment-vcan.toml" \
    --profile "$out/files/sine6.toml" >"$out/check.log" 2>&1 || checkrc=$?
  "$out/files/shaketable" check --deployment "$out/files/deployment-vcan.toml" \
    --test "$out/files/vm-random.toml" >"$out/check-test.log" 2>&1 || checktestrc=$?
  # The same deployment in memory on the host (simulated clock, deterministic): the gains are
  # stable at 100 Hz on both plants, and the reference for the VM's figures.
  local p
  for p in full reduced; do
    "$out/files/shaketable" simulate --config "$out/files/deployment-vcan.toml" \
      --profile "$out/files/sine6.toml" --plant $p >"$out/native-$p.txt" 2>&1 || true
  done
  # The live random test in memory (reduced plant, as the drive simulator runs it; lock-step,
  # deterministic): identification and test, whose frf.csv the VM's run takes; then the test
  # on that stored FRF, as the VM runs it: the reference for the VM's figures. The VM does not
  # identify: under TCG the guest's stalls warp the drive simulator's plant time against the
  # drive's sample sequence, and the identification's worst multiple coherence read 0.21-0.95
  # over five VM runs; at 0.21-0.42 the FRF was too poor and the test aborted on its RMS limit.
  # Identification on the live path is covered in memory (tests/live_test.rs and here).
  rm -rf "$out/native-vib" "$out/native-vib-frf"
  "$out/files/shaketable" simulate --config "$out/files/deployment-vcan.toml" --plant reduced \
    --test "$out/files/vm-random.toml" --out "$out/native-vib" >"$out/native-random.txt" 2>&1 || true
  cp "$out/native-vib/vm-random/frf.csv" "$out/files/vm-random-frf.csv" 2>/dev/null ||
    echo "# no FRF: the in-memory identification failed (native-random.txt)" >"$out/files/vm-random-frf.csv"
  "$out/files/shaketable" simulate --config "$out/files/deployment-vcan.toml" --plant reduced \
    --test "$out/files/vm-random.toml" --frf "$out/files/vm-random-frf.csv" --out "$out/native-vib-frf" \
    >"$out/native-random-frf.txt" 2>&1 || true

  export VCAN_VM_OUT=$out
  export VCAN_VM_CACHE=${VCAN_VM_CACHE:-$target_dir/vcan-vm-kernel}
  export VCAN_VM_TIMEOUT=${VCAN_VM_TIMEOUT:-600}
  export VCAN_VM_SMP=2
  export VCAN_VM_BINS="$out/files/shaketable $out/files/shaketable-drive-sim $(command -v chrt) $(command -v taskset)"
  export VCAN_VM_FILES="$out/files/deployment-vcan.toml $out/files/sine6.toml $out/files/vm-random.toml $out/files/vm-random-frf.csv"
  t0=$SECONDS
  local vmrc=0
  scripts/vcan-vm.sh scripts/system/in-vm.sh >"$out/system.log" 2>&1 || vmrc=$?
  echo "system: VM run in $((SECONDS - t0)) s (status $vmrc)"
  tr -d '\r' <"$out/system.log" >"$out/system.txt"

  local venv=$target_dir/canbus-venv
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -c 'import cantools' 2>/dev/null ||
    "$venv/bin/pip" install -q --no-cache-dir --disable-pip-version-check -r scripts/canbus/requirements.txt
  local decrc=0
  "$venv/bin/python" scripts/canbus/decode_candump.py "$out/candump.log" crates/canbus/interop/shaketable.dbc \
    >"$out/decode.log" 2>&1 || decrc=$?

  local verdict=0
  "$venv/bin/python" scripts/system/verdict.py "$out/system.txt" "$out/decode.log" "$decrc" \
    "$out/check.log" "$checkrc" "$vmrc" "$out/native-full.txt" "$out/native-reduced.txt" \
    "$out/check-test.log" "$checktestrc" "$out/native-random.txt" "$out/native-random-frf.txt" \
    "$out/candump.log" crates/canbus/interop/shaketable.dbc || verdict=$?
  echo "system: stage took $((SECONDS - t_stage)) s"
  return "$verdict"
}
