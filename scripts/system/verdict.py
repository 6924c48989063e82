"""Pass criteria of the system stage (scripts/stages/system.sh), from the VM's output: the
nominal run ends finalized through every lifecycle state with the tracking bound below; the
heartbeat-loss run ends in the fault state with cause heartbeat_lost, coming from running;
the candump log decodes with the shipped DBC; `shaketable check` passes the VM deployment;
the same deployment in memory on the host (both plants) finalizes within the host bound.
Prints one line per check, the VM's loop timing (reported, not gated) and
'N passed, N failed'. Exit 1 on any failure."""
import re
import sys

text, decode_log, decode_rc, check_log, check_rc, vm_rc, native_full, native_reduced = sys.argv[1:9]
out = open(text, errors="replace").read()
# Tracking bound over the running state, per DOF, for the 6-DOF sine (10-13 mm / 11.5 mrad
# RMS reference) at the VM's 100 Hz:
# - in the VM: RMS error at most 4 mm (mrad), a third of the reference RMS (a loop that
#   does not track reads 10 mm and more), peak at most 20 mm (mrad). Seen over eight runs on
#   the shared 2-core host: RMS 0.5-2.3, peaks 2.7-10.7 mm (mrad), yaw (1.9 Hz, the fastest)
#   the largest, the more so the busier the host: the peaks come from the host stalling the
#   guest for 10-40 ms while the valves hold the last command. The VM's timing is reported,
#   not gated: the bound is functional.
# - on the host, same deployment in memory (simulated clock, deterministic): RMS at most
#   1.0 mm (mrad) and peak at most 2.0 mm (mrad); seen 0.16-0.73 / 0.31-1.20 on either plant.
VM_RMS, VM_PEAK = 4.0, 20.0
HOST_RMS, HOST_PEAK = 1.0, 2.0
RATE_HZ, PROFILE_S = 100, 10.0
STATES = ["unconfigured", "commissioning", "inactive", "pressurising", "homing", "running",
          "stopping", "depressurised", "finalized"]
FAULT_FROM_RUNNING = STATES[:6] + ["fault"]

results = []


def check(name, ok, detail=""):
    results.append(bool(ok))
    print(f"system: {'PASS' if ok else 'FAIL'} {name}{': ' + detail if detail else ''}")


def section(name):
    m = re.search(rf"=== scenario {name}\n(.*?)SYSTEM-RC {name} run=(\d+) sim=(\d+)", out, re.S)
    return (m.group(1), int(m.group(2)), int(m.group(3))) if m else (None, None, None)


def tracking(body):
    """(dof, rms, unit, peak) per DOF line of a final report."""
    return [(d, float(r), u, float(p)) for d, r, u, p in
            re.findall(r"^\s+(x|y|z|roll|pitch|yaw)\s+([\d.]+) (mm|mrad)\s+([\d.]+)", body, re.M)]


def states(body):
    vis = re.search(r"states visited: (.*)", body)
    return [s.strip() for s in vis.group(1).split("→")] if vis else []


def final(body):
    return re.search(r"final state: (\S+); cause: (.*)", body)


check("VM ran and exited", vm_rc == "0", f"vcan-vm status {vm_rc}")
check("shaketable check --config (VM deployment)", check_rc == "0",
      open(check_log).read().strip().splitlines()[-1] if check_rc != "0" else "")

for plant, path in (("full", native_full), ("reduced", native_reduced)):
    body = open(path, errors="replace").read()
    fin = final(body)
    rows = tracking(body)
    worst = max(rows, key=lambda r: r[1] / HOST_RMS + r[3] / HOST_PEAK) if rows else None
    check(f"host, in memory, {plant} plant: finalized through every state, tracking RMS <= "
          f"{HOST_RMS}, peak <= {HOST_PEAK} mm (mrad) per DOF",
          bool(fin) and fin.group(1) == "finalized" and states(body) == STATES and len(rows) == 6
          and all(r <= HOST_RMS and p <= HOST_PEAK for _, r, _, p in rows),
          (f"{fin.group(0) if fin else 'no final report'}; worst {worst[0]} {worst[1]:.3f}/{worst[3]:.3f} {worst[2]}"
           if worst else (fin.group(0) if fin else "no final report")))

body, rc, src = section("nominal")
check("nominal: scenario ran", body is not None)
if body is not None:
    check("nominal: shaketable run exit 0", rc == 0, f"run={rc}")
    check("nominal: drive-sim exit 0", src == 0, f"sim={src}")
    check("nominal: drive-sim ran the reduced plant", "(reduced plant)" in body)
    fin = final(body)
    check("nominal: final state finalized, cause profile_end",
          bool(fin) and fin.group(1) == "finalized" and "profile_end" in fin.group(2),
          fin.group(0) if fin else "no final report")
    got = states(body)
    check("nominal: every lifecycle state visited", got == STATES, " → ".join(got))
    rows = tracking(body)
    check("nominal: tracking reported for 6 DOF", len(rows) == 6, f"{len(rows)} DOF lines")
    for dof, rms, unit, peak in rows:
        check(f"nominal: tracking {dof} RMS {rms:.3f} {unit} <= {VM_RMS}, peak {peak:.3f} <= {VM_PEAK}",
              rms <= VM_RMS and peak <= VM_PEAK)
    tel = re.search(r"^telemetry: (\d+) records, (\d+) dropped", body, re.M)
    need = int(RATE_HZ * PROFILE_S)
    check(f"nominal: telemetry written (>= {need} records: the profile at {RATE_HZ} Hz)",
          bool(tel) and int(tel.group(1)) >= need, tel.group(0) if tel else "no telemetry line")
    loop = re.search(r"^loop: (.*)$", body, re.M)
    print(f"system: VM loop timing at {RATE_HZ} Hz (TCG, reported, not gated): {loop.group(1) if loop else 'n/a'}")
    if tel:
        print(f"system: VM telemetry {tel.group(1)} records, {tel.group(2)} dropped (reported)")
    for line in re.findall(r"^drive-sim: .*(?:plant steps|SYNC service).*$", body, re.M):
        print(f"system: VM {line}")
    times = re.search(r"SYSTEM-TIMES nominal start=([\d.]+) sim=([\d.]+) end=([\d.]+)", out)
    if times:
        s0, s1, s2 = map(float, times.groups())
        print(f"system: VM nominal run {s2 - s0:.1f} s (set-up and pre-check {s1 - s0:.1f} s)")

body, rc, src = section("heartbeat")
check("heartbeat loss: scenario ran", body is not None)
if body is not None:
    check("heartbeat loss: shaketable run exit non-zero", rc not in (0, None), f"run={rc}")
    fin = final(body)
    check("heartbeat loss: final state fault, cause heartbeat_lost",
          bool(fin) and fin.group(1) == "fault" and "heartbeat_lost" in fin.group(2),
          fin.group(0) if fin else "no final report")
    got = states(body)
    check("heartbeat loss: it happened while running (running → fault)", got == FAULT_FROM_RUNNING,
          " → ".join(got))

dec = open(decode_log, errors="replace").read()
print("".join(f"system: {l}\n" for l in dec.strip().splitlines()), end="")
check("candump log decodes with the shipped DBC (cantools)", decode_rc == "0")

passed = sum(results)
failed = len(results) - passed
print(f"system: {passed} passed, {failed} failed")
if failed:
    print(f"system: full VM output in {text}")
sys.exit(1 if failed else 0)
