"""Prints the peer table of benches/peers/run.sh and writes it as CSV and JSON.

    python3 report.py <dir>

Reads <dir>/project.json (the `peers` binary), peers.json (peers.cpp), numpy.json
(numpy_ik.py); writes <dir>/peers.csv and <dir>/peers-table.json. Ratios are the peer's time
over the project's (above 1: the project is faster); the goals are issue #17's and are
stated as met or not met, never adjusted.
"""

from __future__ import annotations

import csv
import json
import os
import sys
from pathlib import Path

GOALS = {"inverse dynamics": 5.0, "forward dynamics": 3.0}


def machine() -> dict:
    info = {"cpu": "unknown", "cores": os.cpu_count(), "mhz": None, "max_mhz": None}
    try:
        text = Path("/proc/cpuinfo").read_text()
        for line in text.splitlines():
            k, _, v = line.partition(":")
            if k.strip() == "model name" and info["cpu"] == "unknown":
                info["cpu"] = v.strip()
            if k.strip() == "cpu MHz" and info["mhz"] is None:
                info["mhz"] = float(v)
    except OSError:
        pass
    p = Path("/sys/devices/system/cpu/cpu0/cpufreq/cpuinfo_max_freq")
    if p.exists():
        info["max_mhz"] = int(p.read_text()) / 1000
    return info


def main() -> None:
    out = Path(sys.argv[1])
    pr = json.loads((out / "project.json").read_text())
    pe = json.loads((out / "peers.json").read_text())
    npj = json.loads((out / "numpy.json").read_text()) if (out / "numpy.json").exists() else {}
    rows = [
        # kernel, project ns, (peer name, ns, max |Δ|/peak) ...
        ("inverse dynamics", pr["inverse_dynamics_ns"],
         [("Pinocchio", pe["pinocchio_id_ns"], pe["pinocchio_id_rel"]),
          ("MuJoCo", pe["mujoco_id_ns"], pe["mujoco_id_rel"])]),
        ("forward dynamics", pr["forward_dynamics_ns"],
         [("Pinocchio", pe["pinocchio_fd_ns"], pe["pinocchio_fd_rel"]),
          ("MuJoCo", pe["mujoco_fd_ns"], pe["mujoco_fd_rel"])]),
        ("IK", pr["ik_ns"],
         [("NumPy batch", npj.get("numpy_ik_ns"), npj.get("numpy_ik_rel")),
          ("plain C++", pe["plain_ik_ns"], pe["plain_ik_rel"])]),
        ("IK + Jacobian", pr["ik_jacobian_ns"],
         [("NumPy batch", npj.get("numpy_ik_jacobian_ns"), npj.get("numpy_jacobian_rel")),
          ("plain C++", pe["plain_ik_jacobian_ns"], pe["plain_jacobian_rel"])]),
    ]
    m = machine()
    clock = f"{m['mhz']:.0f} MHz now" + (f", {m['max_mhz']:.0f} MHz max" if m["max_mhz"] else "")
    print(f"machine: {m['cpu']}, {m['cores']} cores, {clock}; one core (taskset), "
          f"least mean thread CPU time per pose over {pr['repeats']} repeats of {pr['states']} states (a loaded "
          "machine: minimum over repeats)")
    print(f"Pinocchio {pe['pinocchio_version']} (header-only, g++ -O3), MuJoCo {pe['mujoco_version']}, "
          f"NumPy {npj.get('numpy_version', '-')} (batch of {npj.get('batch', '-')}); tree nv = {pe['nv']}")
    head = f"{'kernel':<18}{'project ns':>11}  {'peer A':<12}{'ns':>9} {'max|Δ|/pk':>10}  {'peer B':<12}{'ns':>9} {'max|Δ|/pk':>10}  {'× faster peer':>13}  goal"
    print(head)
    print("-" * len(head))
    records = []
    for kernel, ns, peers in rows:
        times = [p[1] for p in peers if p[1]]
        fastest = min(times) if times else None
        ratio = fastest / ns if fastest else None
        goal = GOALS.get(kernel)
        verdict = "-" if goal is None or ratio is None else (f"≥{goal:g}× {'met' if ratio >= goal else 'NOT met'}")
        cells = []
        for name, t, rel in peers:
            cells.append(f"{name:<12}{(f'{t:.0f}' if t else '-'):>9} {(f'{rel:.1e}' if rel is not None else '-'):>10}")
        print(f"{kernel:<18}{ns:>11.0f}  {'  '.join(cells)}  {(f'{ratio:.1f}' if ratio else '-'):>13}  {verdict}")
        records.append({
            "kernel": kernel, "project_ns": ns,
            **{f"{p[0]}_ns": p[1] for p in peers}, **{f"{p[0]}_rel": p[2] for p in peers},
            "ratio_vs_faster_peer": ratio, "goal": goal, "goal_met": (ratio >= goal) if goal and ratio else None,
        })
    print(f"MuJoCo FD: {pe['mujoco_fd_rel']:.1e} of peak against the project with rates, "
          f"{pe['mujoco_fd_rest_rel']:.1e} against Pinocchio at rest (rates zero): its soft constraints "
          "at their hardest (impedance 0.9999 = mjMAXIMP) leave a 1e-4 share of the constraint "
          "acceleration unenforced, so 1e-6 is out of its reach; not gated.")
    print(f"project FD self-check (FD of the ID forces against the input accelerations): {pr['fd_self_check_rel']:.1e}")
    with open(out / "peers.csv", "w", newline="") as f:
        keys = sorted({k for r in records for k in r})
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(records)
    (out / "peers-table.json").write_text(json.dumps({"machine": m, "project": pr, "peers": pe, "numpy": npj,
                                                      "rows": records}, indent=1) + "\n")
    print(f"written: {out / 'peers.csv'}, {out / 'peers-table.json'}")


if __name__ == "__main__":
    main()
