#!/usr/bin/env bash
# Runs one program inside a throwaway qemu VM with Debian's own kernel, `vcan0` and `vcan1`
# (CAN FD MTU; more buses with VCAN_VM_BUSES), and returns the program's exit status. The host kernel has no AF_CAN; this VM
# has. Usable as cargo's runner:
#   CARGO_TARGET_X86_64_UNKNOWN_LINUX_GNU_RUNNER=scripts/vcan-vm.sh cargo test --test vcan ...
# A dynamic (glibc) program brings its `ldd` libraries along at their host paths; static works too.
#
# Environment:
#   VCAN_VM_CACHE  kernel cache folder (default: target/vcan-vm-kernel)
#   VCAN_VM_OUT    folder for console.log, program.log, candump.log (default: target/vcan-vm)
#   VCAN_VM_FILES  space-separated host files copied into the VM's /data (configs, DBC)
#   VCAN_VM_ENV    space-separated NAME=VALUE pairs exported to the program
#   VCAN_VM_BINS   space-separated host executables copied into the VM's /bin with their
#                  `ldd` libraries (a PROGRAM that is a shell script starts them)
#   VCAN_VM_SMP    guest CPUs (default 2: the test and its drive emulation run side by side)
#   VCAN_VM_TIMEOUT seconds before the VM is killed (default 300)
#   VCAN_VM_BUSES  number of vcan interfaces, vcan0..vcanN-1 (default 2, at most 8): the first
#                  two with the CAN FD MTU (72), the others classic (MTU 16)
#   VCAN_VM_DIRS   space-separated host folders copied into the VM as /data/<folder name>
#   VCAN_VM_PYTHON a Python venv (python3 -m venv) whose interpreter runs in the VM: its base
#                  CPython (binary, `ldd` libraries, standard library without tests, IDLE,
#                  tkinter) at its host paths, `python3` on the PATH, and the venv's packages
#                  named in VCAN_VM_PYPKGS (default: python-canopen and python-can with their
#                  dependencies) on the guest's PYTHONPATH. can-bcm is loaded for python-can's
#                  send_periodic.
# Facts behind the choices: shared/vcan-vm.md (TCG, PVH vmlinux, plain .ko modules, reboot -f).
set -euo pipefail

die() { echo "vcan-vm: $*" >&2; exit 2; }
[ "$#" -ge 1 ] || die "usage: $0 PROGRAM [ARGS...]"
prog=$(readlink -f "$1"); shift
[ -x "$prog" ] || die "not an executable: $prog"

here=$(cd "$(dirname "$0")/.." && pwd)
cache=${VCAN_VM_CACHE:-$here/target/vcan-vm-kernel}
out=${VCAN_VM_OUT:-$here/target/vcan-vm}
smp=${VCAN_VM_SMP:-2}
vm_timeout=${VCAN_VM_TIMEOUT:-300}
buses=${VCAN_VM_BUSES:-2}
case "$buses" in [1-8]) ;; *) die "VCAN_VM_BUSES=$buses: allowed 1..8" ;; esac
mkdir -p "$cache" "$out"

for tool in qemu-system-x86_64 busybox xz dpkg-deb apt-get cpio; do
  command -v "$tool" >/dev/null || [ "$tool" = cpio ] || die "missing $tool (scripts/stages/canbus.sh installs it)"
done
busybox_bin=$(command -v busybox)

# --- kernel: resolved through the meta package, downloaded (never installed), cached -------
kernel_ready() { [ -f "$cache/vmlinux" ] && [ -f "$cache/kver" ] && [ -f "$cache/modules/can-bcm.ko" ]; }
if ! kernel_ready; then
  t_kernel=$SECONDS
  pkg=$(apt-cache depends linux-image-amd64 2>/dev/null | awk '/Depends: linux-image-[0-9]/{print $2; exit}')
  [ -n "$pkg" ] || die "cannot resolve linux-image-amd64 (run apt-get update)"
  work=$(mktemp -d)
  (cd "$work" && apt-get download "$pkg" >/dev/null 2>&1) || die "apt-get download $pkg failed"
  dpkg-deb -x "$work"/*.deb "$work/x"
  kver=$(ls "$work/x/lib/modules")
  # The PVH-bootable ELF sits xz-compressed inside the bzImage; booting it directly saves ~3 s.
  vmlinuz="$work/x/boot/vmlinuz-$kver"
  off=$(LC_ALL=C grep -obUaP -m1 '\xfd7zXZ\x00' "$vmlinuz" | head -1 | cut -d: -f1 || true)
  if [ -n "$off" ] && { tail -c +"$((off + 1))" "$vmlinuz" || true; } | xz -dc --single-stream >"$cache/vmlinux.tmp" 2>/dev/null; then
    mv "$cache/vmlinux.tmp" "$cache/vmlinux"
  else
    cp "$vmlinuz" "$cache/vmlinux"
  fi
  rm -rf "$cache/modules"; mkdir -p "$cache/modules"
  mdir="$work/x/lib/modules/$kver/kernel"
  for m in net/can/can.ko net/can/can-raw.ko net/can/can-bcm.ko drivers/net/can/dev/can-dev.ko drivers/net/can/vcan.ko; do
    [ -f "$mdir/$m" ] || die "module $m not in $pkg"
    cp "$mdir/$m" "$cache/modules/"
  done
  echo "$kver" >"$cache/kver"
  rm -rf "$work"
  echo "vcan-vm: kernel $pkg ($kver) downloaded and unpacked into $cache in $((SECONDS - t_kernel)) s" >&2
fi

# --- initramfs ------------------------------------------------------------------------------
root=$(mktemp -d)
trap 'rm -rf "$root"' EXIT
mkdir -p "$root"/{bin,sbin,proc,sys,dev,tmp,data,lib/modules,usr/bin}
cp "$busybox_bin" "$root/bin/busybox"
for a in sh mount insmod ip sleep cat echo stty sync reboot ls mkdir kill grep tail wc gzip \
  head cut tr sed awk date timeout rm cp touch sort env; do ln -s busybox "$root/bin/$a"; done
cp "$cache"/modules/*.ko "$root/lib/modules/"
cp "$prog" "$root/bin/program"
# A dynamically linked program brings its libraries along at their host paths.
if ldd "$prog" >/dev/null 2>&1; then
  for lib in $(ldd "$prog" | grep -o '/[^ ]*'); do
    mkdir -p "$root$(dirname "$lib")"; cp -L "$lib" "$root$lib"
  done
fi
candump_bin=$(command -v candump || true)
if [ -n "$candump_bin" ]; then
  cp "$candump_bin" "$root/usr/bin/candump"
  for lib in $(ldd "$candump_bin" | grep -o '/[^ ]*'); do
    mkdir -p "$root$(dirname "$lib")"; cp -L "$lib" "$root$lib"
  done
fi
for f in ${VCAN_VM_FILES:-}; do cp "$f" "$root/data/"; done
for d in ${VCAN_VM_DIRS:-}; do
  [ -d "$d" ] || die "VCAN_VM_DIRS: not a folder: $d"
  cp -r "$d" "$root/data/$(basename "$d")"
done
# copy_libs FILE...: the `ldd` libraries of dynamic executables and shared objects, at their
# host paths.
copy_libs() {
  local f lib
  for f in "$@"; do
    ldd "$f" >/dev/null 2>&1 || continue
    for lib in $(ldd "$f" | grep -o '/[^ ]*'); do
      [ -e "$root$lib" ] && continue
      mkdir -p "$root$(dirname "$lib")"; cp -L "$lib" "$root$lib"
    done
  done
}
pypath=
if [ -n "${VCAN_VM_PYTHON:-}" ]; then
  venv=$(readlink -f "$VCAN_VM_PYTHON")
  [ -x "$venv/bin/python" ] || die "VCAN_VM_PYTHON=$VCAN_VM_PYTHON: no bin/python (a venv?)"
  pyexe=$(readlink -f "$venv/bin/python")
  read -r pystd pysite < <("$venv/bin/python" -c 'import sysconfig as s; print(s.get_paths(vars={"base": s.get_config_var("installed_base")})["stdlib"], s.get_paths()["purelib"])')
  [ -d "$pystd" ] && [ -d "$pysite" ] || die "VCAN_VM_PYTHON: no standard library ($pystd) or site-packages ($pysite)"
  mkdir -p "$root$(dirname "$pyexe")" "$root$pystd" "$root/opt/pysite"
  cp -L "$pyexe" "$root$pyexe"
  ln -sf "$pyexe" "$root/usr/bin/python3"
  # The standard library with its bytecode (compiling it under emulation costs seconds),
  # without what a headless test never imports.
  tar -C "$pystd" --exclude=./test --exclude=./idlelib --exclude=./tkinter --exclude=./turtledemo \
    --exclude=./ensurepip --exclude=./lib2to3 --exclude=./pydoc_data --exclude=./distutils \
    --exclude=./site-packages --exclude=./dist-packages --exclude='./config-*' -cf - . |
    tar -C "$root$pystd" -xf -
  for pkg in ${VCAN_VM_PYPKGS:-can canopen packaging wrapt typing_extensions.py}; do
    [ -e "$pysite/$pkg" ] || die "VCAN_VM_PYTHON: $pkg not in $pysite (pip install it into the venv)"
    cp -r "$pysite/$pkg" "$root/opt/pysite/"
  done
  copy_libs "$pyexe" $(find "$root$pystd/lib-dynload" "$root/opt/pysite" -name '*.so' 2>/dev/null)
  pypath=/opt/pysite
fi
for b in ${VCAN_VM_BINS:-}; do
  cp "$b" "$root/bin/"
  if ldd "$b" >/dev/null 2>&1; then
    for lib in $(ldd "$b" | grep -o '/[^ ]*'); do
      mkdir -p "$root$(dirname "$lib")"; cp -L "$lib" "$root$lib"
    done
  fi
done
{
  printf 'export PATH=/bin:/usr/bin\n'
  printf 'VCAN_VM_BUSES=%s\n' "$buses"
  [ -n "$pypath" ] && printf 'export PYTHONPATH=%s PYTHONDONTWRITEBYTECODE=1\n' "$pypath"
  for kv in ${VCAN_VM_ENV:-}; do printf 'export %q\n' "$kv"; done
  printf 'set --'; for a in "$@"; do printf ' %q' "$a"; done; printf '\n'
} >"$root/env.sh"
cat >"$root/init" <<'EOF'
#!/bin/sh
mount -t proc proc /proc; mount -t sysfs sys /sys; mount -t devtmpfs dev /dev
for m in can can-raw can-bcm can-dev vcan; do insmod /lib/modules/$m.ko || echo "VCAN-VM: insmod $m failed"; done
ip link set lo up
stty -F /dev/ttyS1 raw -echo; stty -F /dev/ttyS2 raw -echo
. /env.sh
i=0
while [ "$i" -lt "$VCAN_VM_BUSES" ]; do
  ip link add dev vcan$i type vcan
  # The first two carry CAN FD (the project's own drives); the others are classic buses.
  [ "$i" -lt 2 ] && ip link set vcan$i mtu 72
  ip link set up vcan$i
  i=$((i + 1))
done
cd /data
# candump logs into guest RAM with a large socket buffer and is copied out after the program:
# writing to an emulated serial port while the test runs costs the guest CPU it needs.
if [ -x /usr/bin/candump ]; then candump -L -r 8388608 any >/tmp/candump.log 2>/tmp/candump.err & cpid=$!; fi
sleep 0.2
/bin/program "$@" >/dev/ttyS1 2>&1
rc=$?
sleep 0.2
[ -n "$cpid" ] && kill $cpid
cat /tmp/candump.log >/dev/ttyS2 2>/dev/null
cat /tmp/candump.err 2>/dev/null
sync; sleep 1
echo "VCAN-VM-EXIT=$rc"
sleep 0.3
reboot -f
EOF
chmod +x "$root/init"
(cd "$root" && find . | busybox cpio -o -H newc 2>/dev/null) >"$out/initrd.cpio"

accel=tcg
if [ -e /sys/module/kvm_intel ] || [ -e /sys/module/kvm_amd ]; then [ -w /dev/kvm ] && accel=kvm:tcg; fi
mem=$(( 256 + $(stat -c %s "$out/initrd.cpio") / 1048576 * 2 ))
: >"$out/console.log"; : >"$out/program.log"; : >"$out/candump.log"
t0=$(date +%s.%N)
timeout "$vm_timeout" qemu-system-x86_64 -nodefaults -display none -no-reboot -machine pc \
  -accel "$accel" -cpu max -m "${mem}M" -smp "$smp" \
  -kernel "$cache/vmlinux" -initrd "$out/initrd.cpio" \
  -append 'console=ttyS0 quiet loglevel=3 panic=-1 rdinit=/init' \
  -serial "file:$out/console.log" -serial "file:$out/program.log" -serial "file:$out/candump.log" \
  </dev/null || echo "vcan-vm: qemu ended with status $? (timeout ${vm_timeout}s?)" >&2
t1=$(date +%s.%N)
cat "$out/program.log"
rc=$(tr -d '\r' <"$out/console.log" | sed -n 's/^VCAN-VM-EXIT=\([0-9]*\)$/\1/p' | tail -1)
echo "vcan-vm: VM run took $(awk "BEGIN{printf \"%.1f\", $t1 - $t0}") s; candump log: $out/candump.log ($(wc -l <"$out/candump.log") lines)" >&2
if [ -z "$rc" ]; then
  echo "vcan-vm: no exit marker; console:" >&2
  tr -d '\r' <"$out/console.log" | tail -20 >&2
  exit 3
fi
exit "$rc"
