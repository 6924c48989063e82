"""NumPy peer of the IK and Jacobian kernels (benches/peers/run.sh): the vectorised reference
of the test suite (python/tests/reference_numpy.py, eq. 3-7 and 9-17 over a batch of poses)
on the states the `peers` binary wrote, agreement with the project's lengths and Jacobians
checked first, then timed on a batch of the same poses repeated: least thread CPU time
over the repeats (NumPy's kernels run on this thread; set OPENBLAS_NUM_THREADS=1 anyway).

    python3 numpy_ik.py <dir> <table.toml> <repeats> [--batch 100000]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "python" / "tests"))

import reference_numpy as rn  # noqa: E402


def best_ns(f, n: int, repeats: int) -> float:
    """Least thread CPU time per pose over ``repeats`` calls of ``f`` after a warm one, ns."""
    f()
    best = float("inf")
    for _ in range(repeats):
        t0 = time.thread_time_ns()
        f()
        best = min(best, (time.thread_time_ns() - t0) / n)
    return best


def main() -> None:
    out, toml, repeats = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    batch = int(sys.argv[sys.argv.index("--batch") + 1]) if "--batch" in sys.argv else 100_000
    s = np.loadtxt(out / "states.txt", ndmin=2)
    lengths, jac, poses = s[:, 30:36], s[:, 36:72].reshape(-1, 6, 6), s[:, 72:78]
    g = rn.Geometry.from_toml(toml)
    ik, feasible = rn.ik(g, poses)
    j = rn.jacobian(g, poses)
    ik_rel = float(np.abs(ik - lengths).max() / np.abs(lengths).max())
    j_rel = float(np.abs(j - jac).max() / np.abs(jac).max())
    ok = bool(feasible.all()) and ik_rel < 1e-12 and j_rel < 1e-12
    x = np.tile(poses, (max(1, batch // len(poses)), 1))
    n = len(x)
    res = {"numpy_version": np.__version__, "batch": n, "numpy_ik_rel": ik_rel, "numpy_jacobian_rel": j_rel}
    if ok:
        res["numpy_ik_ns"] = best_ns(lambda: rn.ik(g, x), n, repeats)
        # IK + J: reference_numpy.jacobian solves the legs itself (one pass of eq. 4-7).
        res["numpy_ik_jacobian_ns"] = best_ns(lambda: rn.jacobian(g, x), n, repeats)
    (out / "numpy.json").write_text(json.dumps(res) + "\n")
    print(f"numpy agreement: IK {ik_rel:.2e}, J {j_rel:.2e} of peak")
    if not ok:
        sys.exit("numpy_ik: the NumPy reference does not agree with the project (1e-12 of peak)")


if __name__ == "__main__":
    main()
