#!/bin/sh
# Runs inside the system stage's VM (scripts/stages/system.sh): `shaketable-drive-sim` and
# `shaketable run` against each other on vcan0/vcan1, first the nominal 6-DOF sine, then a
# heartbeat loss of T2 while running. Prints SYSTEM-* marker lines the stage checks.
cd /data
run_scenario() {
  name=$1; shift
  echo "=== scenario $name"
  /bin/shaketable-drive-sim --config /data/deployment-vcan.toml --idle-exit 1.5 --max-time 200 "$@" \
    >/tmp/sim-$name.log 2>&1 &
  spid=$!
  sleep 0.5
  /bin/shaketable run --config /data/deployment-vcan.toml --profile /data/sine6.toml \
    --telemetry /tmp/tel-$name >/tmp/run-$name.log 2>/tmp/run-$name.err
  rc=$?
  wait $spid
  src=$?
  cat /tmp/run-$name.log
  echo "--- events ($name)"
  cat /tmp/run-$name.err
  echo "--- drive-sim ($name)"
  cat /tmp/sim-$name.log
  echo "SYSTEM-RC $name run=$rc sim=$src"
}
run_scenario nominal
run_scenario heartbeat --fault 12@heartbeat-loss:T2
exit 0
