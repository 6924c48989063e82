"""Scaling of the design study's candidate evaluation (not a timed test; docs/design.md).

    python benchmarks/design_scaling.py --study STUDY.toml [--n 64] [--chunk 8] [--repeat 3]

Measures, on the runner's own task path (``shaketable.design._evaluate_chunk``: one chunk
of candidates = one ``Study.evaluate`` call, rebuilt from the study text in each worker):

* candidates/s serially in this process, one evaluation thread (``threads=1``), also per
  CPU-second of the process (the per-core rate, which other load disturbs far less), and
  with all cores (``threads=None``, rayon);
* candidates/s on 2 local worker processes (``ProcessPoolExecutor``, spawn, 1 thread each);
* candidates/s on a 2-worker Dask ``LocalCluster`` (processes, 1 thread each, loopback);
* the parallel efficiency of each, E = rate_N / (N x rate_1);
* Dask's scheduling overhead per task: ``--empty`` tasks that do nothing, submitted and
  gathered, wall time / tasks;

and from those the expected time of a ``--target``-candidate study (``--population`` per
generation) on N workers with the model of :func:`projection` (r1 the one-thread rate, E the
2-worker Dask efficiency taken as held, or 1; o_task the per-task overhead, paid serially by
the scheduler).
The candidates are seeded uniform draws over the study's bounds (``--seed``), the same set
for every row; each figure is the best of ``--repeat`` runs, after a warm-up run that
starts the workers and builds the study in each.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from shaketable import design


def _rate(run, n: int, repeat: int) -> float:
    run()  # warm-up: workers started, the study built in each
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return n / best


def projection(c: int, p: int, n: int, r1: float, e: float, o_task: float) -> float:
    """Expected wall time, s, of a c-candidate NSGA-II study of population p on n workers:
    g = c / p generations, each split into chunks of ceil(p / 2n) (the runner's default),
    run ceil(tasks / n) rounds of one chunk per worker at r1 * e candidates/s, plus the
    scheduler's o_task per task (serial at the scheduler), generation after generation
    (NSGA-II's barrier)."""
    g = math.ceil(c / p)
    chunk = math.ceil(p / (2 * n))
    tasks = math.ceil(p / chunk)
    return g * (math.ceil(tasks / n) * chunk / (r1 * e) + tasks * o_task)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--study", required=True)
    p.add_argument("--kernel", default="shaketable:Study")
    p.add_argument("--n", type=int, default=64, help="candidates per measurement")
    p.add_argument("--chunk", type=int, default=8, help="candidates per task")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--empty", type=int, default=2000, help="empty Dask tasks")
    p.add_argument("--target", type=int, default=100_000, help="study size of the projection")
    p.add_argument("--population", type=int, default=1000, help="population of the projected study")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--json", type=Path, help="write the figures here too")
    a = p.parse_args()

    path = Path(a.study).resolve()
    text = path.read_text()
    study = design._kernel_class(a.kernel).from_toml(path)
    lo, hi = np.asarray(study.lower), np.asarray(study.upper)
    X = lo + np.random.default_rng(a.seed).random((a.n, len(lo))) * (hi - lo)
    chunks = [X[i : i + a.chunk] for i in range(0, a.n, a.chunk)]
    one = design._StudySource(text, a.kernel, threads=1, path=str(path))
    alln = design._StudySource(text, a.kernel, threads=None, path=str(path))
    res = study.evaluate(X)
    valid = int(np.sum(res["valid"]))
    fig: dict[str, object] = {
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} logical CPUs (shared)",
        "candidates": a.n, "valid": valid, "chunk": a.chunk, "repeat": a.repeat,
    }  # fmt: skip

    def serial(src):
        return lambda: [design._evaluate_chunk(src, i, c) for i, c in enumerate(chunks)]

    r1 = _rate(serial(one), a.n, a.repeat)
    # The per-core rate: candidates per CPU-second of this process (one evaluation thread),
    # which the other load on a shared machine disturbs far less than the wall clock.
    c0 = time.process_time()
    serial(one)()
    r1_cpu = a.n / (time.process_time() - c0)
    rall = _rate(serial(alln), a.n, a.repeat)
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as pool:
        rp = _rate(
            lambda: list(pool.map(design._evaluate_chunk, [one] * len(chunks), range(len(chunks)), chunks)),
            a.n, a.repeat,
        )  # fmt: skip
    import distributed

    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=40,
    ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        def dask_run():
            fs = [client.submit(design._evaluate_chunk, one, i, c, pure=False) for i, c in enumerate(chunks)]
            client.gather(fs)

        rd = _rate(dask_run, a.n, a.repeat)

        def empty():
            fs = client.map(design._empty_task, range(a.empty), pure=False)
            client.gather(fs)

        o_task = 1.0 / _rate(empty, a.empty, a.repeat)
    e_p, e_d = rp / (2 * r1), rd / (2 * r1)
    fig.update(
        serial_1_thread=r1, serial_1_thread_per_cpu_s=r1_cpu, serial_all_threads=rall, processes_2=rp, dask_2=rd,
        efficiency_processes_2=e_p, efficiency_dask_2=e_d, dask_overhead_per_task_s=o_task,
    )  # fmt: skip
    # One worker is the one-thread rate (E = 1 by definition); more run at the measured E.
    proj = {
        n: projection(a.target, a.population, n, r1, 1.0 if n == 1 else min(1.0, e_d), o_task)
        for n in (1, 2, 8, 32, 128)
    }
    ideal = {n: projection(a.target, a.population, n, r1, 1.0, o_task) for n in (1, 2, 8, 32, 128)}
    fig["projection_population"] = a.population
    fig["projection_s"] = proj
    fig["projection_ideal_s"] = ideal

    print(f"machine: {fig['machine']}")
    print(f"{a.n} candidates ({valid} valid tables), chunks of {a.chunk}, best of {a.repeat}")
    print(f"  serial, 1 thread        {r1:9.2f} candidates/s")
    print(f"  serial, 1 thread, per CPU-second {r1_cpu:9.2f} candidates/CPU-s")
    print(f"  serial, all threads     {rall:9.2f} candidates/s")
    print(f"  2 local processes       {rp:9.2f} candidates/s   efficiency {e_p:.2f}")
    print(f"  2-worker LocalCluster   {rd:9.2f} candidates/s   efficiency {e_d:.2f}")
    print(f"  Dask overhead per empty task: {o_task * 1e3:.3f} ms ({a.empty} tasks)")
    print(f"projection: {a.target} candidates as {a.target // a.population} generations of {a.population}, "
          "the runner's chunk ceil(P / 2N):")
    print("  T(N) = G [ceil(tasks / N) chunk / (r1 E) + tasks o_task], tasks = ceil(P / chunk)")
    for n in proj:
        print(f"  N = {n:4d}: {proj[n]:9.0f} s ({proj[n] / 3600:6.2f} h) at E = {min(1.0, e_d):.2f};"
              f" {ideal[n]:9.0f} s ({ideal[n] / 3600:6.2f} h) at E = 1")
    if a.json:
        a.json.write_text(json.dumps(fig, indent=1) + "\n")


if __name__ == "__main__":
    main()
