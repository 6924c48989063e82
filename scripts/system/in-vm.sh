#!/bin/sh
# Runs inside the system stage's VM (scripts/stages/system.sh): `shaketable run` and
# `shaketable-drive-sim` against each other on vcan0/vcan1, first the nominal 6-DOF sine, then
# a heartbeat loss of T2 while running, then a short live random vibration test
# (configs/tests/vm-random.toml, `shaketable run --test --frf`). Prints
# SYSTEM-* marker lines the stage checks.
cd /data
# candump stamps frames with the real-time clock, the scenarios' SYSTEM-TIMES are uptimes:
# the boot time (whole seconds, real time minus uptime) relates them (verdict.py).
while read -r k v; do [ "$k" = btime ] && echo "SYSTEM-CLOCK btime=$v"; done </proc/stat
# candump (started by vcan-vm.sh's init) at the lowest priority: its 8 MB socket buffer holds
# the frames while the two real-time processes run.
for p in /proc/[0-9]*; do
  [ "$(cat "$p/comm" 2>/dev/null)" = candump ] && /bin/busybox renice -n 19 -p "${p#/proc/}" >/dev/null
done
up() { cut -d' ' -f1 /proc/uptime; }
# run_scenario NAME LIMIT_S DEPLOYMENT "RUN ARGUMENTS" [DRIVE-SIM ARGUMENTS...]
# A run still going after LIMIT_S gets SIGTERM (controlled stop), 5 s later a second one
# (emergency stop), and the scenario prints SYSTEM-LIMIT: the VM then still ends with the
# run's report instead of the VM's timeout.
run_scenario() {
  name=$1; limit=$2; dep=$3; args=$4; shift 4
  echo "=== scenario $name"
  t_start=$(up)
  # shellcheck disable=SC2086 # $args holds several arguments without spaces inside them
  /bin/shaketable run --config "$dep" $args \
    --telemetry /tmp/tel-$name >/tmp/run-$name.log 2>/tmp/run-$name.err &
  rpid=$!
  (sleep "$limit"; kill -0 $rpid 2>/dev/null && : >/tmp/limit-$name && kill -TERM $rpid &&
    sleep 5 && kill -TERM $rpid) 2>/dev/null &
  wpid=$!
  # The drive simulator starts once the controller has opened its sockets, i.e. after its
  # profile pre-check (seconds under emulation): its fault clock then starts with
  # commissioning, a fixed few seconds before running (commissioning waits 5 s for boot-ups).
  i=0
  while ! grep -q '^bus ' /tmp/run-$name.log 2>/dev/null && kill -0 $rpid 2>/dev/null && [ $i -lt 1200 ]; do
    sleep 0.05; i=$((i + 1))
  done
  t_sim=$(up)
  /bin/taskset -c 1 /bin/chrt -f 70 /bin/shaketable-drive-sim --config "$dep" \
    --plant reduced --idle-exit 1.5 --max-time 200 "$@" >/tmp/sim-$name.log 2>&1 &
  spid=$!
  wait $rpid
  rc=$?
  t_end=$(up)
  kill $wpid 2>/dev/null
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
  [ -e /tmp/limit-$name ] && echo "SYSTEM-LIMIT $name: still running after ${limit} s, stopped by SIGTERM"
  echo "SYSTEM-TIMES $name start=$t_start sim=$t_sim end=$t_end"
  echo "SYSTEM-RC $name run=$rc sim=$src"
}
run_scenario nominal 120 /data/deployment-vcan.toml "--profile /data/sine6.toml"
run_scenario heartbeat 120 /data/deployment-vcan.toml "--profile /data/sine6.toml" --fault 8@heartbeat-loss:T2
# The live random test on the FRF the host identified in memory (see scripts/stages/system.sh);
# its report files go to guest RAM.
run_scenario random 200 /data/deployment-vcan.toml \
  "--test /data/vm-random.toml --frf /data/vm-random-frf.csv --out /tmp/vib"
echo "--- report files (random)"
ls -l /tmp/vib/vm-random 2>&1
exit 0
