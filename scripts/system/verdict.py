"""Pass criteria of the system stage (scripts/stages/system.sh), from the VM's output: the
nominal run ends finalized through every lifecycle state with the tracking bound below; the
heartbeat-loss run ends in the fault state with cause heartbeat_lost; the candump log decodes
with the shipped DBC; `shaketable check` passes the VM deployment. Prints one line per check,
the VM's loop timing (reported, not gated) and 'N passed, N failed'. Exit 1 on any failure."""
import re
import sys

text, decode_log, decode_rc, check_log, check_rc, vm_rc = sys.argv[1:7]
out = open(text, errors="replace").read()
# Tracking bound over the running state (a 6-DOF sine of ~13 mm / ~11.5 mrad RMS): RMS error
# at most 2 mm (mrad) and peak error at most 5 mm (mrad) per DOF. The in-memory simulation
# holds about 0.15 mm / 0.25 mrad; the margin covers TCG's irregular timing.
RMS_BOUND, PEAK_BOUND = 2.0, 5.0
STATES = ["unconfigured", "commissioning", "inactive", "pressurising", "homing", "running",
          "stopping", "depressurised", "finalized"]

results = []


def check(name, ok, detail=""):
    results.append(ok)
    print(f"system: {'PASS' if ok else 'FAIL'} {name}{': ' + detail if detail else ''}")


def section(name):
    m = re.search(rf"=== scenario {name}\n(.*?)SYSTEM-RC {name} run=(\d+) sim=(\d+)", out, re.S)
    return (m.group(1), int(m.group(2)), int(m.group(3))) if m else (None, None, None)


check("VM ran and exited", vm_rc == "0", f"vcan-vm status {vm_rc}")
check("shaketable check --config (VM deployment)", check_rc == "0",
      open(check_log).read().strip().splitlines()[-1] if check_rc != "0" else "")

body, rc, src = section("nominal")
check("nominal: scenario ran", body is not None)
if body is not None:
    check("nominal: shaketable run exit 0", rc == 0, f"run={rc}")
    check("nominal: drive-sim exit 0", src == 0, f"sim={src}")
    fin = re.search(r"final state: (\S+); cause: (.*)", body)
    check("nominal: final state finalized", bool(fin) and fin.group(1) == "finalized",
          fin.group(0) if fin else "no final report")
    vis = re.search(r"states visited: (.*)", body)
    got = [s.strip() for s in vis.group(1).split("→")] if vis else []
    check("nominal: every lifecycle state visited", got == STATES, " → ".join(got))
    rows = re.findall(r"^\s+(x|y|z|roll|pitch|yaw)\s+([\d.]+) (mm|mrad)\s+([\d.]+)", body, re.M)
    for dof, rms, unit, peak in rows:
        rms, peak = float(rms), float(peak)
        check(f"nominal: tracking {dof} RMS {rms:.3f} {unit} <= {RMS_BOUND}, peak {peak:.3f} <= {PEAK_BOUND}",
              rms <= RMS_BOUND and peak <= PEAK_BOUND)
    dofs = re.findall(r"^\s+(x|y|z|roll|pitch|yaw)\s+[\d.]+ (?:mm|mrad)", body, re.M)
    check("nominal: tracking reported for 6 DOF", len(dofs) == 6, f"{len(dofs)} DOF lines")
    loop = re.search(r"^loop: (.*)$", body, re.M)
    print(f"system: VM loop timing (TCG, reported, not gated): {loop.group(1) if loop else 'n/a'}")
    tel = re.search(r"^telemetry: (\d+) records, (\d+) dropped", body, re.M)
    check("nominal: telemetry written", bool(tel) and int(tel.group(1)) > 10000,
          tel.group(0) if tel else "no telemetry line")
    if tel:
        print(f"system: VM telemetry {tel.group(1)} records, {tel.group(2)} dropped (reported)")
    sim = re.search(r"drive-sim: .* plant steps.*", body)
    print(f"system: {sim.group(0) if sim else 'drive-sim: no summary'}")

body, rc, src = section("heartbeat")
check("heartbeat loss: scenario ran", body is not None)
if body is not None:
    check("heartbeat loss: shaketable run exit non-zero", rc not in (0, None), f"run={rc}")
    fin = re.search(r"final state: (\S+); cause: (.*)", body)
    check("heartbeat loss: final state fault, cause heartbeat_lost",
          bool(fin) and fin.group(1) == "fault" and "heartbeat_lost" in fin.group(2),
          fin.group(0) if fin else "no final report")
    vis = re.search(r"states visited: (.*)", body)
    check("heartbeat loss: it happened while running", bool(vis) and "running" in vis.group(1),
          vis.group(1) if vis else "")

dec = open(decode_log, errors="replace").read()
print("".join(f"system: {l}\n" for l in dec.strip().splitlines()), end="")
check("candump log decodes with the shipped DBC (cantools)", decode_rc == "0")

passed = sum(results)
failed = len(results) - passed
print(f"system: {passed} passed, {failed} failed")
if failed:
    print(f"system: full VM output in {text}")
sys.exit(1 if failed else 0)
