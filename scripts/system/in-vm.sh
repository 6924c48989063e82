#!/bin/sh
# Runs inside the system stage's VM (scripts/stages/system.sh): `shaketable run` and
# `shaketable-drive-sim` against each other on vcan0/vcan1, first the nominal 6-DOF sine, then
# a heartbeat loss of T2 while running. Prints SYSTEM-* marker lines the stage checks.
cd /data
# candump (started by vcan-vm.sh's init) at the lowest priority: its 8 MB socket buffer holds
# the frames while the two real-time processes run.
for p in /proc/[0-9]*; do
  [ "$(cat "$p/comm" 2>/dev/null)" = candump ] && /bin/busybox renice -n 19 -p "${p#/proc/}" >/dev/null
done
up() { cut -d' ' -f1 /proc/uptime; }
run_scenario() {
  name=$1; shift
  echo "=== scenario $name"
  t_start=$(up)
  /bin/shaketable run --config /data/deployment-vcan.toml --profile /data/sine6.toml \
    --telemetry /tmp/tel-$name >/tmp/run-$name.log 2>/tmp/run-$name.err &
  rpid=$!
  # The drive simulator starts once the controller has opened its sockets, i.e. after its
  # profile pre-check (seconds under emulation): its fault clock then starts with
  # commissioning, a fixed few seconds before running (commissioning waits 5 s for boot-ups).
  i=0
  while ! grep -q '^bus ' /tmp/run-$name.log 2>/dev/null && kill -0 $rpid 2>/dev/null && [ $i -lt 1200 ]; do
    sleep 0.05; i=$((i + 1))
  done
  t_sim=$(up)
  /bin/taskset -c 1 /bin/chrt -f 70 /bin/shaketable-drive-sim --config /data/deployment-vcan.toml \
    --plant reduced --idle-exit 1.5 --max-time 200 "$@" >/tmp/sim-$name.log 2>&1 &
  spid=$!
  wait $rpid
  rc=$?
  t_end=$(up)
  # It exits 1.5 s after the last frame; without any traffic (the run failed before
  # commissioning) it would wait for --max-time.
  i=0
  while kill -0 $spid 2>/dev/null && [ $i -lt 100 ]; do sleep 0.1; i=$((i + 1)); done
  kill $spid 2>/dev/null
  wait $spid
  src=$?
  cat /tmp/run-$name.log
  echo "--- events ($name)"
  cat /tmp/run-$name.err
  echo "--- drive-sim ($name)"
  cat /tmp/sim-$name.log
  echo "SYSTEM-TIMES $name start=$t_start sim=$t_sim end=$t_end"
  echo "SYSTEM-RC $name run=$rc sim=$src"
}
run_scenario nominal
run_scenario heartbeat --fault 8@heartbeat-loss:T2
exit 0
