"""Batch throughput of the Rust kernels against the vectorised NumPy implementation of the
test suite's cross-check and a plain Python loop over the scalar API, side by side.

    python benchmarks/bench_batch.py [--n 2000000] [--repeat 3]

Inverse kinematics: ``Table.ik`` on an (N, 6) batch (rayon, GIL released) vs
``tests/reference_numpy.ik`` (eq. 3-7 vectorised over poses, no Python loop) vs
``[table.ik(x) for x in X]``. Inverse dynamics: ``Table.inverse_dynamics`` on a batch vs
the MuJoCo oracle of ``tests/reference_mujoco`` (its per-pose solve: mj_inverse plus the
loop-Jacobian least squares) vs the Python loop. The figures are poses per second, best of
``--repeat`` runs; set ``RAYON_NUM_THREADS`` to pin the thread count. Goals on the 2-core
project machine: batch IK >= 5 M poses/s and >= 10x the NumPy version.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import reference_numpy as rn  # noqa: E402
import shaketable as st  # noqa: E402

HALF = np.array([0.12, 0.12, 0.25, np.radians(2.5), np.radians(2.5), np.radians(5.0)])


def best(f, repeat: int) -> tuple[float, float]:
    """Best wall-clock and best process CPU time (all threads) of ``repeat`` runs."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def row(name: str, n: int, times: tuple[float, float], ref: float | None = None) -> float:
    """Prints wall-clock poses/s and poses per CPU-second (the per-core rate, which other
    load on a shared machine disturbs far less than the wall clock)."""
    rate, per_core = n / times[0], n / times[1]
    ratio = f"{ref / rate:7.1f}x slower" if ref else " " * 14
    print(f"  {name:<44}{n:>9d} poses {rate / 1e6:>8.3f} M/s  {ratio}   {per_core / 1e6:>7.3f} M/CPU-s")
    return rate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=2_000_000, help="batch size for the Rust kernels")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    table = st.Table.reference()
    geometry = rn.Geometry.from_toml_str(table.to_toml())
    rng = np.random.default_rng(7)
    n = args.n
    x = table.home + rng.uniform(-1, 1, (n, 6)) * HALF
    xd = rng.uniform(-1, 1, (n, 6)) * [0.3, 0.3, 0.5, 0.3, 0.3, 0.5]
    xdd = rng.uniform(-1, 1, (n, 6)) * [3.0, 3.0, 5.0, 3.0, 3.0, 5.0]
    threads = os.environ.get("RAYON_NUM_THREADS", str(os.cpu_count()))
    print(f"shaketable {st.__version__}, {os.cpu_count()} cores, rayon threads {threads}, numpy {np.__version__}")

    # Agreement first: a benchmark of wrong answers is worthless.
    k = min(n, 100_000)
    lengths, status = table.ik(x[:k])
    ref, feasible = rn.ik(geometry, x[:k])
    assert (status == 0).all() and feasible.all()
    assert np.abs(lengths - ref).max() < 1e-12

    print(f"  {'':<44}{'':>15} {'wall clock':>12}  {'':>14}   {'per core':>13}")
    print("inverse kinematics")
    rust = row("Table.ik, batch (Rust, rayon)", n, best(lambda: table.ik(x), args.repeat))
    n_np = min(n, 1_000_000)
    numpy_rate = row(
        "reference_numpy.ik (vectorised NumPy)",
        n_np,
        best(lambda: rn.ik(geometry, x[:n_np]), args.repeat),
        rust,
    )
    n_loop = min(n, 50_000)
    xs = list(x[:n_loop])
    row("[Table.ik(x) for x in X] (Python loop)", n_loop, best(lambda: [table.ik(r) for r in xs], 1), rust)

    print("inverse dynamics")
    n_id = min(n, 1_000_000)
    rust_id = row(
        "Table.inverse_dynamics, batch (Rust, rayon)",
        n_id,
        best(lambda: table.inverse_dynamics(x[:n_id], xd[:n_id], xdd[:n_id]), args.repeat),
    )
    try:
        import reference_mujoco as rm

        model = rm.MujocoTable(table.to_toml())
        traj = rm.sine_trajectory(table.home, rm.SINE_AMPLITUDE, rm.SINE_FREQUENCY, rm.SINE_PHASE)
        t = np.linspace(0.0, 3.0, 300)
        row(
            "MuJoCo oracle (tests/reference_mujoco)",
            len(t),
            best(lambda: model.actuator_forces(traj, t, check=False), 1),
            rust_id,
        )
    except ImportError:
        print("  MuJoCo oracle: mujoco not installed, skipped")
    rows = [(x[i], xd[i], xdd[i]) for i in range(n_loop)]
    row(
        "[Table.inverse_dynamics(...) for ...] (loop)",
        n_loop,
        best(lambda: [table.inverse_dynamics(a, b, c) for a, b, c in rows], 1),
        rust_id,
    )
    ok = rust >= 5e6 and rust >= 10 * numpy_rate
    print(
        f"goal batch IK >= 5 M poses/s and >= 10x NumPy: {rust / 1e6:.2f} M poses/s, "
        f"{rust / numpy_rate:.1f}x -> {'met' if ok else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
