"""Actuator lengths, velocities and forces along a 6-DOF sine trajectory, with a payload.
Writes ``trajectory_forces.png`` and ``trajectory_forces.csv``.

    python examples/trajectory_forces.py [--out DIR] [--payload KG] [--seconds S]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import shaketable as st  # noqa: E402

#: Amplitude (m, rad) and frequency (Hz) per pose coordinate.
AMPLITUDE = np.array([0.08, 0.06, 0.15, np.radians(2.0), np.radians(1.5), np.radians(4.0)])
FREQUENCY = np.array([0.7, 1.1, 0.9, 1.3, 0.6, 1.0])
PHASE = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out"))
    ap.add_argument("--payload", type=float, default=1000.0, help="payload mass, kg (a 1 m cube)")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rate", type=float, default=1000.0, help="samples per second")
    args = ap.parse_args()
    table = st.Table.reference()
    t = np.arange(0.0, args.seconds, 1.0 / args.rate)
    w = 2 * np.pi * FREQUENCY
    arg = np.outer(t, w) + PHASE
    x = table.home + AMPLITUDE * np.sin(arg)
    xd = AMPLITUDE * w * np.cos(arg)
    xdd = -AMPLITUDE * w * w * np.sin(arg)
    payload = st.Payload.solid_box(args.payload, [1.0, 1.0, 1.0], [0.0, 0.0, 0.65])
    lengths, s1 = table.ik(x)
    jac, s2 = table.jacobian(x)
    velocity = np.einsum("nij,nj->ni", jac, xd)  # l' = J x' (eq. 8)
    forces, s3 = table.inverse_dynamics(x, xd, xdd, payload=payload)
    bad = (s1 != 0) | (s2 != 0) | (s3 != 0)
    if bad.any():
        raise SystemExit(f"{bad.sum()} samples infeasible, e.g. status {s1[bad][0]}")
    args.out.mkdir(parents=True, exist_ok=True)
    names = table.actuators
    header = ["t"] + [f"{k}_{n}" for k in ("length", "velocity", "force") for n in names]
    np.savetxt(
        args.out / "trajectory_forces.csv",
        np.column_stack([t, lengths, velocity, forces]),
        delimiter=",",
        header=",".join(header),
        comments="",
        fmt="%.9g",
    )
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, constrained_layout=True)
    for i, n in enumerate(names):
        style = "-" if i < 3 else "--"
        axes[0].plot(t, lengths[:, i], style, label=n)
        axes[1].plot(t, velocity[:, i], style, label=n)
        axes[2].plot(t, forces[:, i] / 1000.0, style, label=n)
    axes[0].set(ylabel="length [m]", title=f"6-DOF sine, payload {args.payload:.0f} kg")
    axes[1].set(ylabel="velocity [m/s]")
    axes[2].set(ylabel="force [kN] (+ extends)", xlabel="t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(ncol=6, fontsize=8, loc="upper right")
    path = args.out / "trajectory_forces.png"
    fig.savefig(path, dpi=110)
    limits_v = np.abs(velocity).max(axis=0)
    peak = np.abs(forces).max(axis=0)
    for n, v, f in zip(names, limits_v, peak):
        print(f"{n}: peak |velocity| {v:.3f} m/s, peak |force| {f / 1000:.2f} kN")
    print(f"wrote {path} and {args.out / 'trajectory_forces.csv'}")


if __name__ == "__main__":
    main()
