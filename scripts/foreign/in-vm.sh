#!/bin/sh
# Runs inside the foreign stage's VM (scripts/stages/foreign.sh, scripts/vcan-vm.sh with
# VCAN_VM_BUSES=4 and python-canopen): the foreign nodes of nodes.py against a master on
# vcan0..vcan3, one scenario after another, then python-canopen as a foreign master against
# `shaketable-drive-sim`. One python process per side for the whole VM (importing canopen
# takes 10-25 s under emulation): nodes.py and master.py read their commands from FIFOs.
#
# The python stand-in SYNCs at 5 Hz (FOREIGN_PY_RATE): at 10 Hz the 14 Python nodes of one
# process fell behind by several periods in a guest on a loaded host.
# Masters ($F/masters, space-separated words MASTER or MASTER=SCENARIO,...; default python): `python` (master.py commission, the stand-in
# that proves the nodes and the VM plumbing) and `shaketable` (`shaketable run`: the project's
# standard master; the stage passes it only when `shaketable check` accepts the deployment).
# `commission` (`shaketable commission`: the project's master commissions every foreign node as
# `run` does before its loop, then leaves them pre-operational; one scenario, `all`).
# Scenarios per master:
#   nominal   the profile through running to finalized (exit 0)
#   vendor    S2.valve reports vendor id 0x00000028: refused at commissioning (exit 1),
#             naming S2.valve, 0x1018 and the value
#   missing   T1.valve has no 0x6301 (spool actual; built from eds/broken-valve-408-no6301.eds):
#             refused naming T1.valve and 0x6301
#   capacity  IO1 maps 1 entry per PDO (eds/broken-io-401-cap1.eds; the deployment's EDS says
#             8): refused naming IO1 and 0x1A0x
#   local     T2.valve stays in local mode (0x6042 write accepted, reads back 2): refused
#             naming T2.valve and 0x6042
#   fault     S3.valve faults 2 s after going ACTIVE (EMCY 0x5080, FAULT_REACTION, then
#             FAULT_HOLD): the run ends in the fault state (exit 4)
# Probes ($F/probes, one "NAME|DRIVE-SIM ARGS|MASTER.PY PROBE ARGS" a line): drive-sim started
# with its arguments, master.py probe run against it.
# Prints one "FOREIGN-VERDICT ok|FAIL NAME: ..." line per scenario and probe and
# "foreign: N passed, M failed".
F=/data/foreign
DEP=$F/deployment-vm.toml
PROFILE=$F/short.toml
pass=0
fail=0
up() { cut -d' ' -f1 /proc/uptime; }
verdict() {
  if [ "$2" = ok ]; then pass=$((pass + 1)); echo "FOREIGN-VERDICT ok   $1: $3"
  else fail=$((fail + 1)); echo "FOREIGN-VERDICT FAIL $1: $3"; fi
}
# wait_for FILE PATTERN SECONDS [COUNT]: until FILE has COUNT lines matching PATTERN.
wait_for() {
  i=0; want=${4:-1}
  while [ "$(grep -c "$2" "$1" 2>/dev/null)" -lt "$want" ] && [ $i -lt $(($3 * 10)) ]; do
    sleep 0.1; i=$((i + 1))
  done
  [ "$(grep -c "$2" "$1" 2>/dev/null)" -ge "$want" ]
}

t0=$(up)
python3 $F/nodes.py --deployment $DEP --ctl /tmp/nodes.ctl >/tmp/nodes.log 2>&1 &
npid=$!
python3 $F/master.py serve --ctl /tmp/master.ctl >/tmp/master.log 2>&1 &
mpid=$!
wait_for /tmp/nodes.log 'NODES listening' 120 || echo "foreign: nodes.py did not start"
wait_for /tmp/master.log 'MASTER listening' 120 || echo "foreign: master.py did not start"
echo "FOREIGN-TIME python started in $(awk "BEGIN{print $(up) - $t0}") s"
# Writers held open for the whole run: the readers never see an end of file in between.
exec 3>/tmp/nodes.ctl
exec 4>/tmp/master.ctl

setups=0
mends=0
# scenario MASTER NAME EXPECT(ok|refuse|fault) "NODE OPTIONS" "WORDS THE MESSAGE MUST NAME"
scenario() {
  m=$1; name=$2; expect=$3; opts=$4; words=$5
  tag="$m/$name"
  echo "=== scenario $tag (nodes: ${opts:-standard})"
  setups=$((setups + 1))
  echo "setup $name $opts" >&3
  if ! wait_for /tmp/nodes.log 'NODES ready' 60 $setups; then
    verdict "$tag" FAIL "nodes not set up"; tail -5 /tmp/nodes.log; return
  fi
  nl0=$(wc -l </tmp/nodes.log)
  ts=$(up)
  log=/tmp/$m-$name.log
  if [ "$m" = python ]; then
    mends=$((mends + 1))
    ml0=$(wc -l </tmp/master.log)
    echo "$name commission --deployment $DEP --rate ${FOREIGN_PY_RATE:-5} --seconds 3" >&4
    wait_for /tmp/master.log 'MASTER waiting for boot-ups' 60 $mends
    echo boot >&3
    wait_for /tmp/master.log "MASTER-END $name " 150
    tail -n +$((ml0 + 1)) /tmp/master.log >"$log"
    rc=$(sed -n "s/^MASTER-END $name rc=\([0-9]*\)$/\1/p" "$log" | tail -1)
  else
    if [ "$m" = commission ]; then
      /bin/shaketable commission --config $DEP >"$log" 2>&1 &
    else
      /bin/shaketable run --config $DEP --profile $PROFILE --telemetry /tmp/tel-$name >"$log" 2>&1 &
    fi
    rpid=$!
    (sleep 150; kill -TERM $rpid 2>/dev/null) &
    wpid=$!
    # The nodes boot once the controller has opened its sockets (it waits for boot-ups).
    wait_for "$log" '^bus ' 60 4 || wait_for "$log" '^bus ' 1
    echo boot >&3
    wait $rpid
    rc=$?
    kill $wpid 2>/dev/null
  fi
  te=$(up)
  cat "$log"
  echo "--- nodes ($tag)"
  tail -n +$((nl0 + 1)) /tmp/nodes.log | head -40
  echo "FOREIGN-TIME $tag $(awk "BEGIN{print $te - $ts}") s"
  case $expect in
    ok) [ "$rc" = 0 ] && verdict "$tag" ok "finalized (exit 0)" || verdict "$tag" FAIL "exit ${rc:-none}, expected 0" ;;
    commissioned)
      nodes=$(grep -c '^\[\[can.node\]\]' $DEP)
      got=$(grep -c "^node .*vendor 0x000A11CE product .*commissioned in" "$log")
      if [ "$rc" = 0 ] && [ "$got" = "$nodes" ]; then
        verdict "$tag" ok "all $got foreign nodes commissioned (identity compared, modes and PDO maps read back): $(tail -1 "$log" | cut -c1-120)"
      else
        verdict "$tag" FAIL "exit ${rc:-none} (expected 0), $got of $nodes nodes commissioned"
      fi ;;
    fault) [ "$rc" = 4 ] && verdict "$tag" ok "ended in the fault state (exit 4)" || verdict "$tag" FAIL "exit ${rc:-none}, expected 4 (fault)" ;;
    refuse)
      missing=
      for w in $words; do grep -qi -- "$w" "$log" || missing="$missing $w"; done
      if [ "$rc" = 1 ] && [ -z "$missing" ]; then
        verdict "$tag" ok "refused at commissioning: $(grep -m1 -i 'refus\|error' "$log" | cut -c1-160)"
      else
        verdict "$tag" FAIL "exit ${rc:-none} (expected 1), message lacks:${missing:- nothing}"
      fi ;;
  esac
  echo "down" >&3
}

masters=python
[ -f $F/masters ] && masters=$(cat $F/masters)
# Each word: MASTER (every scenario) or MASTER=SCENARIO,SCENARIO.
want() { case ",$only," in ,,|*",$1,"*) return 0 ;; *) return 1 ;; esac; }
for spec in $masters; do
  m=${spec%%=*}; only=; [ "$m" = "$spec" ] || only=${spec#*=}
  if [ "$m" = commission ]; then scenario $m all commissioned ""; continue; fi
  want nominal && scenario $m nominal ok ""
  want vendor && scenario $m vendor refuse "--vendor-id S2.valve=0x00000028" "S2.valve 1018 28"
  want missing && scenario $m missing refuse "--eds T1.valve=$F/eds/broken-valve-408-no6301.eds" "T1.valve 6301"
  want capacity && scenario $m capacity refuse "--eds IO1=$F/eds/broken-io-401-cap1.eds" "IO1 1A0"
  want local && scenario $m local refuse "--local-mode T2.valve=ignore" "T2.valve 6042"
  want fault && scenario $m fault fault "--fault S3.valve=2:0x5080:hold" ""
done
echo quit >&3

# python-canopen as the foreign master against the project's drive simulator.
probes=0
: >/tmp/probes
[ -f $F/probes ] && cat $F/probes >/tmp/probes
while IFS='|' read -r name simargs probeargs; do
  [ -n "$name" ] || continue
  echo "=== probe $name"
  # shellcheck disable=SC2086 # the arguments are words without spaces
  /bin/shaketable-drive-sim $simargs --plant reduced --idle-exit 20 --max-time 150 >/tmp/sim-$name.log 2>&1 &
  spid=$!
  sleep 2
  probes=$((probes + 1))
  mends=$((mends + 1))
  ml0=$(wc -l </tmp/master.log)
  echo "$name $probeargs" >&4
  wait_for /tmp/master.log "MASTER-END $name " 150
  tail -n +$((ml0 + 1)) /tmp/master.log >/tmp/probe-$name.log
  kill $spid 2>/dev/null
  wait $spid 2>/dev/null
  cat /tmp/probe-$name.log
  echo "--- drive-sim ($name)"
  tail -20 /tmp/sim-$name.log
  rc=$(sed -n "s/^MASTER-END $name rc=\([0-9]*\)$/\1/p" /tmp/probe-$name.log | tail -1)
  counts=$(grep '^probe:' /tmp/probe-$name.log | tail -1)
  [ "$rc" = 0 ] && verdict "probe/$name" ok "$counts" || verdict "probe/$name" FAIL "exit ${rc:-none}: ${counts:-no result}"
done </tmp/probes
echo quit >&4
sleep 0.5
kill $npid $mpid 2>/dev/null
echo "FOREIGN-TIME total $(awk "BEGIN{print $(up) - $t0}") s"
echo "foreign: $pass passed, $fail failed"
exit 0
