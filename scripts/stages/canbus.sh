# CAN drive link on a real kernel: builds the vcan integration tests (static musl), runs them in
# a qemu VM with Debian's kernel and vcan0/vcan1 (scripts/vcan-vm.sh), then decodes the VM's
# candump log with cantools and the shipped DBC in a venv of its own.
stage_canbus() {
  export DEBIAN_FRONTEND=noninteractive
  local need=()
  for c in qemu-system-x86_64:qemu-system-x86 busybox:busybox-static xz:xz-utils candump:can-utils cpio:cpio; do
    command -v "${c%%:*}" >/dev/null || need+=("${c#*:}")
  done
  if [ "${#need[@]}" -gt 0 ] || ! apt-cache depends linux-image-amd64 >/dev/null 2>&1; then
    apt-get update -qq
    [ "${#need[@]}" -gt 0 ] && apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
  fi
  apt-cache depends linux-image-amd64 2>/dev/null | grep -q 'Depends: linux-image-[0-9]' || apt-get update -qq
  rustup target add x86_64-unknown-linux-musl >/dev/null

  local out=${CANBUS_OUT:-target/canbus-vm}
  mkdir -p "$out"
  export VCAN_VM_OUT="$PWD/$out"
  export VCAN_VM_TIMEOUT=400
  export CARGO_TARGET_X86_64_UNKNOWN_LINUX_MUSL_RUNNER="$PWD/scripts/vcan-vm.sh"
  echo "canbus: building and running the vcan tests in the VM (TCG)"
  local t0=$SECONDS
  cargo test --locked -p shaketable-canbus --features vcan-tests --target x86_64-unknown-linux-musl \
    --test vcan -- --nocapture --test-threads=1
  echo "canbus: VM tests done in $((SECONDS - t0)) s"

  local venv=${CANBUS_VENV:-target/canbus-venv}
  [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
  "$venv/bin/python" -c 'import cantools' 2>/dev/null || "$venv/bin/pip" install -q cantools
  "$venv/bin/python" scripts/canbus/decode_candump.py "$out/candump.log" crates/canbus/interop/shaketable.dbc
}
