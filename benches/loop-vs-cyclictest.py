#!/usr/bin/env python3
"""The controller's loop against the machine's own latency floor, in one run.

For each condition (idle, then with a stated background load) this runs, one after the
other on the same CPU, with the same SCHED_FIFO priority, rate and duration:

  1. cyclictest (Debian's rt-tests): one thread, clock_nanosleep(TIMER_ABSTIME) at the
     loop's interval, memory locked, histogram in µs;
  2. `shaketable simulate --realtime` with a deployment whose `[loop]` asks for the same
     priority, CPU and mlockall, running the 6-DOF sine for the same duration.

Both report the same quantity: how late the thread woke after its absolute deadline (the
controller's cycles also cover its lifecycle around the profile: pressurising, homing and the
stop, so it has more of them than cyclictest). The
script prints both distributions (p50, p99, p99.9, max; overruns = wake-ups later than one
period) and the ratio loop / cyclictest per figure. Needs root (SCHED_FIFO, mlockall) and
`cyclictest` (`apt-get install rt-tests`). Not a CI stage: it takes 4 × DURATION seconds.

Usage: benches/loop-vs-cyclictest.py [--seconds 60] [--rate 1000] [--priority 80] [--cpu 1]
           [--load N] [--bin target/release/shaketable]
"""

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def pct(hist, total, p):
    """The smallest latency (µs) at or below which a fraction p of the samples lie."""
    want = p * total
    acc = 0
    for us, n in hist:
        acc += n
        if acc >= want:
            return us
    return hist[-1][0] if hist else float("nan")


def cyclictest(seconds, rate, prio, cpu):
    interval = int(round(1e6 / rate))
    bins = 20000
    cmd = ["cyclictest", "-m", "-q", "-t1", f"-p{prio}", f"-a{cpu}", f"-i{interval}",
           f"-D{seconds}s", f"-h{bins}"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
    hist = []
    for line in out.splitlines():
        m = re.match(r"^(\d+)\s+(\d+)\s*$", line)
        if m:
            us, n = int(m.group(1)), int(m.group(2))
            if n:
                hist.append((us, n))
    total = sum(n for _, n in hist)
    over = re.search(r"# Histogram Overflows:\s+(\d+)", out)
    mx = re.search(r"# Max Latencies:\s+(\d+)", out)
    overflow = int(over.group(1)) if over else 0
    total += overflow
    late = sum(n for us, n in hist if us > interval) + overflow
    return {
        "cycles": total,
        "p50": pct(hist, total, 0.5),
        "p99": pct(hist, total, 0.99),
        "p99.9": pct(hist, total, 0.999),
        "max": int(mx.group(1)) if mx else float("nan"),
        "overruns": late,
        "cmd": " ".join(cmd),
    }


def controller(binary, seconds, rate, prio, cpu, tmp):
    dep = open(os.path.join(ROOT, "configs/deployment.toml")).read()
    dep = re.sub(r"^rate_hz = .*$", f"rate_hz = {rate:g}", dep, count=1, flags=re.M)
    dep = re.sub(r"^# fifo_priority = .*$", f"fifo_priority = {prio}", dep, count=1, flags=re.M)
    dep = re.sub(r"^# cpu_affinity = .*$", f"cpu_affinity = [{cpu}]", dep, count=1, flags=re.M)
    dep = re.sub(r"^mlockall = .*$", "mlockall = true", dep, count=1, flags=re.M)
    dep = re.sub(r"^require_realtime = .*$", "require_realtime = true", dep, count=1, flags=re.M)
    prof = open(os.path.join(ROOT, "configs/profiles/sine6.toml")).read()
    prof = re.sub(r"^duration = .*$", f"duration = {seconds:g}", prof, count=1, flags=re.M)
    dpath, ppath = os.path.join(tmp, "deployment.toml"), os.path.join(tmp, "profile.toml")
    open(dpath, "w").write(dep)
    open(ppath, "w").write(prof)
    cmd = [binary, "simulate", "--realtime", "--config", dpath, "--profile", ppath]
    r = subprocess.run(cmd, capture_output=True, text=True)
    # Exit 4 is a run that ended in a fault (e.g. `period_missed` when the host stalls the
    # loop): its loop figures up to the stop are still the measurement, and the cause is kept.
    if r.returncode not in (0, 4):
        sys.exit(f"controller run failed ({r.returncode}):\n{r.stdout[-2000:]}\n{r.stderr[-2000:]}")
    end = re.search(r"^final state: (.*)$", r.stdout, flags=re.M)
    m = re.search(r"loop: cycles (\d+)\s+overruns (\d+)\s+wake-up jitter p50/p99/p99\.9/max "
                  r"([\d.]+)/([\d.]+)/([\d.]+)/([\d.]+) µs", r.stdout)
    if not m:
        sys.exit(f"no loop line in the controller's report:\n{r.stdout[-2000:]}")
    rt_lines = [l for l in r.stdout.splitlines() if l.startswith(("mlockall", "cpu affinity", "scheduling"))]
    c, o, p50, p99, p999, mx = m.groups()
    return {"cycles": int(c), "overruns": int(o), "p50": float(p50), "p99": float(p99),
            "p99.9": float(p999), "max": float(mx), "cmd": " ".join(cmd), "rt": rt_lines,
            "ending": end.group(1) if end else "?"}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--priority", type=int, default=80)
    ap.add_argument("--cpu", type=int, default=1)
    ap.add_argument("--load", type=int, default=os.cpu_count() or 2,
                    help="busy-loop processes (normal priority, unpinned) for the loaded condition")
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/shaketable"))
    a = ap.parse_args()
    if shutil.which("cyclictest") is None:
        sys.exit("cyclictest not found: apt-get install rt-tests")
    if not os.path.exists(a.bin):
        print(f"building {a.bin} (cargo build --release -p shaketable-controller)", flush=True)
        subprocess.run(["cargo", "build", "--release", "--locked", "-p", "shaketable-controller",
                        "--bin", "shaketable"], cwd=ROOT, check=True)
    cpu_model = "?"
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            cpu_model = line.split(":", 1)[1].strip()
            break
    print(f"machine: {cpu_model}, {os.cpu_count()} CPUs, kernel {os.uname().release}")
    print(f"same for both: SCHED_FIFO {a.priority}, CPU {a.cpu}, mlockall, {a.rate:g} Hz, {a.seconds:g} s each")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for cond in ("idle", "load"):
            procs = []
            if cond == "load":
                for _ in range(a.load):
                    procs.append(subprocess.Popen(["sh", "-c", "while :; do :; done"]))
            label = "idle" if cond == "idle" else f"{a.load} busy loops (normal priority)"
            try:
                ct = cyclictest(a.seconds, a.rate, a.priority, a.cpu)
                lp = controller(a.bin, a.seconds, a.rate, a.priority, a.cpu, tmp)
            finally:
                for p in procs:
                    p.kill()
                    p.wait()
            rows.append((label, ct, lp))
    print()
    print("wake-up latency after the absolute deadline, µs (overruns: later than one period)")
    print(f"{'condition':<34} {'source':<12} {'cycles':>8} {'p50':>7} {'p99':>7} {'p99.9':>7} {'max':>7} {'overruns':>8}")
    for label, ct, lp in rows:
        for name, r in (("cyclictest", ct), ("controller", lp)):
            print(f"{label:<34} {name:<12} {r['cycles']:>8} {r['p50']:>7.0f} {r['p99']:>7.0f} "
                  f"{r['p99.9']:>7.0f} {r['max']:>7.0f} {r['overruns']:>8}")
        ratio = lambda k: lp[k] / ct[k] if ct[k] else float("inf")
        print(f"{label:<34} {'ratio':<12} {'':>8} {ratio('p50'):>7.2f} {ratio('p99'):>7.2f} "
              f"{ratio('p99.9'):>7.2f} {ratio('max'):>7.2f}")
    print()
    print("goal (issue: loop vs machine floor): p99.9 ratio <= 1.2 and 0 controller overruns in 60 s")
    for label, ct, lp in rows:
        r = lp["p99.9"] / ct["p99.9"] if ct["p99.9"] else float("inf")
        met = r <= 1.2 and lp["overruns"] == 0 and lp["ending"].startswith("finalized")
        print(f"  {label}: p99.9 ratio {r:.2f}, controller overruns {lp['overruns']}: {'met' if met else 'not met'}")
    print()
    for label, _, lp in rows:
        print(f"controller run ({label}): {lp['ending']}")
    print("controller real-time settings applied:", "; ".join(rows[0][2]["rt"]))
    print("cyclictest:", rows[0][1]["cmd"])
    print("controller:", rows[0][2]["cmd"].replace(tmp, "$TMP"))


if __name__ == "__main__":
    main()
