"""Pass criteria of the system stage (scripts/stages/system.sh), from the VM's output: the
nominal run ends finalized through every lifecycle state with the tracking bound below; the
heartbeat-loss run ends in the fault state with cause heartbeat_lost, coming from running;
the live random test (configs/tests/vm-random.toml) ends finalized with cause profile_end,
its summary for all six DOFs within the test's abort band, no late drive sample, and the
sensor node's TPDO2 (IO_AccelFeedback) on the bus while it ran; the candump log decodes with
the shipped DBC; `shaketable check` passes the VM deployments, the profile and the test; the
same deployments in memory on the host finalize within the host bounds.
Prints one line per check, the VM's loop timing and vibration figures (reported, not gated
beyond the bounds below) and 'N passed, N failed'. Exit 1 on any failure."""
import math
import re
import sys

(text, decode_log, decode_rc, check_log, check_rc, vm_rc, native_full, native_reduced,
 check_test_log, check_test_rc, native_random, native_random_frf, candump_log, dbc) = sys.argv[1:15]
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
# Random test (configs/tests/vm-random.toml): the largest line deviation of the verification
# average per DOF below the test's abort band (6 dB), in the VM and in memory. TCG timing
# (the host stalling the guest) adds noise to the response, so this is the only spectral
# gate; the figures are printed. In memory (seeds 5-8) 1.7-4.4 dB.
VIB_DEV_DB = 6.0
VIB_DOFS = ["x", "y", "z", "roll", "pitch", "yaw"]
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


def first(pattern, body):
    """The first match of `pattern` in `body` (multi-line), or ''."""
    m = re.search(pattern, body, re.M)
    return m.group(0) if m else ""


def vib_rows(body):
    """{dof: (reference RMS, control RMS, unit, largest line deviation dB)} of a random test's
    summary table."""
    return {d: (float(r), float(c), u, float(dev)) for d, r, u, c, dev in re.findall(
        r"^\| (x|y|z|roll|pitch|yaw) \| ([\d.]+) (\S+) \| ([\d.]+) \S+ \| ([\d.]+) dB \|", body, re.M)}


def vib_stream(body):
    """(played, rest cycles, late) of the `test stream:` line."""
    m = re.search(r"^test stream: (\d+) drive samples played, (\d+) cycles at rest between passes, "
                  r"(\d+) late$", body, re.M)
    return tuple(map(int, m.groups())) if m else None


def vib_checks(where, body):
    """The random test's own criteria, shared by the VM and the in-memory run."""
    rows = vib_rows(body)
    check(f"{where}: summary table for all six DOFs", sorted(rows) == sorted(VIB_DOFS),
          ", ".join(rows) or "no summary table")
    check(f"{where}: test completed its schedule, no abort",
          "Completed the schedule" in body and "test aborted" not in body,
          first(r"^(Aborted at .*|test aborted: .*|vibration test: .*)$", body))
    ver = re.search(r"verification average of (\d+) frames", body)
    check(f"{where}: verification average over at least one frame at full level",
          bool(ver) and int(ver.group(1)) >= 1, f"{ver.group(1)} frames" if ver else "no verification line")
    for d in VIB_DOFS:
        if d in rows:
            r, c, u, dev = rows[d]
            check(f"{where}: {d} largest line deviation {dev:.2f} dB < {VIB_DEV_DB} dB "
                  f"(control RMS {c:.3f} {u}, reference {r:.3f})", dev < VIB_DEV_DB)
    st = vib_stream(body)
    check(f"{where}: test stream line, 0 late drive samples", bool(st) and st[2] == 0,
          (f"{st[0]} played, {st[1]} at rest, {st[2]} late" if st else "no test stream line"))
    return rows, st, ver


check("VM ran and exited", vm_rc == "0", f"vcan-vm status {vm_rc}")
check("shaketable check --config (VM deployment)", check_rc == "0",
      open(check_log).read().strip().splitlines()[-1] if check_rc != "0" else "")
check("shaketable check --test vm-random.toml (VM deployment)", check_test_rc == "0",
      open(check_test_log).read().strip().splitlines()[-1])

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

for where, path in (("identification and test", native_random), ("on the stored FRF, as in the VM", native_random_frf)):
    body = open(path, errors="replace").read()
    fin = final(body)
    check(f"host, in memory, reduced plant, random test {where}: finalized through every state, cause profile_end",
          bool(fin) and fin.group(1) == "finalized" and "profile_end" in fin.group(2) and states(body) == STATES,
          fin.group(0) if fin else "no final report")
    host_vib = vib_checks(f"host, in memory, random {where.split(',')[0]}", body)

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

body, rc, src = section("random")
check("random test: scenario ran", body is not None)
if body is not None:
    check("random test: shaketable run exit 0", rc == 0, f"run={rc}")
    check("random test: drive-sim exit 0", src == 0, f"sim={src}")
    check("random test: ended by itself (no SIGTERM at the scenario's time limit)",
          "SYSTEM-LIMIT random" not in out, first(r"^SYSTEM-LIMIT random.*$", out))
    fin = final(body)
    check("random test: final state finalized, cause profile_end",
          bool(fin) and fin.group(1) == "finalized" and "profile_end" in fin.group(2),
          fin.group(0) if fin else "no final report")
    got = states(body)
    check("random test: every lifecycle state visited", got == STATES, " → ".join(got))
    rows, st, ver = vib_checks("random test", body)
    if st and host_vib[1]:
        check(f"random test: as many drive samples played as in memory ({host_vib[1][0]})",
              st[0] == host_vib[1][0], f"{st[0]} played")
    files = re.search(r"--- report files \(random\)\n(.*?)(?:\n---|\Z)", out, re.S)
    listing = files.group(1) if files else ""
    check("random test: report files frf.csv and random-psd.csv written",
          all(re.search(rf"\s{f}$", listing, re.M) for f in ("frf.csv", "random-psd.csv")),
          "" if files else "no listing")
    ident = re.search(r"^(Identification|Stored FRF): .*$", body, re.M)
    if ident:
        print(f"system: VM random {ident.group(0)}")
    if host_vib[0] and rows:
        print("system: VM random largest line deviation per DOF, dB (in memory on the same FRF): " + ", ".join(
            f"{d} {rows[d][3]:.2f} ({host_vib[0][d][3]:.2f})" for d in VIB_DOFS if d in rows and d in host_vib[0]))
    loop = re.search(r"^loop: (.*)$", body, re.M)
    print(f"system: VM random loop timing at {RATE_HZ} Hz (TCG, reported, not gated): {loop.group(1) if loop else 'n/a'}")
    if st:
        print(f"system: VM random test stream: {st[0]} drive samples played, {st[1]} cycles at rest "
              f"between passes, {st[2]} late")
    for line in re.findall(r"^drive-sim: .*(?:plant steps|SYNC service).*$", body, re.M):
        print(f"system: VM random {line}")
    times = re.search(r"SYSTEM-TIMES random start=([\d.]+) sim=([\d.]+) end=([\d.]+)", out)
    clock = re.search(r"SYSTEM-CLOCK btime=(\d+)", out)
    if times:
        s0, s1, s2 = map(float, times.groups())
        print(f"system: VM random run {s2 - s0:.1f} s (set-up {s1 - s0:.1f} s)")
    # The sensor node's TPDO2 while the test ran: candump's real-time stamps against the
    # scenario's uptimes (boot time in whole seconds: the window opens 0.25 s early, which
    # the 1.5 s idle exit of the previous scenario's drive simulator leaves free).
    if times and clock:
        import cantools
        msg = cantools.database.load_file(dbc).get_message_by_name("IO_AccelFeedback")
        lo, hi = int(clock.group(1)) + s0 - 0.25, int(clock.group(1)) + s2 + 1.0
        n, sq, chans = 0, [0.0, 0.0, 0.0], set()
        # As decode_candump.py: `##` is CAN FD, its first nibble the flags.
        line_re = re.compile(r"^\((\d+\.\d+)\)\s+\S+\s+([0-9A-Fa-f]{3,8})(##?)([0-9A-Fa-f]*)\s*$")
        for raw in open(candump_log, errors="replace"):
            m = line_re.match(raw.strip())
            if not m or int(m.group(2), 16) != msg.frame_id or not lo <= float(m.group(1)) <= hi:
                continue
            data = m.group(4)[1:] if m.group(3) == "##" else m.group(4)
            try:
                v = msg.decode(bytes.fromhex(data), decode_choices=False)
            except Exception:  # noqa: BLE001 - counted by decode_candump.py
                continue
            n += 1
            chans.add(int(v["Channels"]))
            for i, k in enumerate(("AngularRoll", "AngularPitch", "AngularYaw")):
                sq[i] += v[k] ** 2
        rms = [math.sqrt(x / n) if n else 0.0 for x in sq]
        need = st[0] if st else 1
        check(f"random test: IO_AccelFeedback (TPDO2) frames while it ran >= drive samples played ({need})",
              n >= need, f"{n} frames")
        check("random test: IO_AccelFeedback carries the angular accelerations (RMS > 0.05 rad/s² each)",
              n > 0 and all(r > 0.05 for r in rms),
              "RMS over the scenario roll/pitch/yaw " + "/".join(f"{r:.3f}" for r in rms)
              + f" rad/s², specimen channels {sorted(chans)}")
    else:
        check("random test: IO_AccelFeedback window (SYSTEM-TIMES, SYSTEM-CLOCK)", False, "markers missing")

dec = open(decode_log, errors="replace").read()
print("".join(f"system: {l}\n" for l in dec.strip().splitlines()), end="")
check("candump log decodes with the shipped DBC (cantools)", decode_rc == "0")
acc = re.search(r"^cantools:\s+IO_AccelFeedback\s+(\d+)$", dec, re.M)
check("candump log holds IO_AccelFeedback frames (sensor node TPDO2)", bool(acc) and int(acc.group(1)) > 0,
      f"{acc.group(1)} decoded" if acc else "none decoded")

passed = sum(results)
failed = len(results) - passed
print(f"system: {passed} passed, {failed} failed")
if failed:
    print(f"system: full VM output in {text}")
sys.exit(1 if failed else 0)
