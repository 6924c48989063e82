"""Table design and robustness studies: the study runner (issue #19, docs/design.md).

A study file (TOML, read by the Rust ``shaketable.Study``) names the parameters of the
reference layout a designer varies, their bounds, the objectives, the constraints, the
search settings and an optional ``[robustness]`` section. This module runs it:

* **search**: pymoo's NSGA-II over the study's bounds, objectives ``study.objectives``
  (minimised), constraints ``study.constraints`` plus ``valid`` (a candidate that is not a
  valid table is infeasible); deterministic for the study's seed;
* **evaluation** in chunks (one task = one chunk of candidates = one ``Study.evaluate``
  call), serially, on N local processes, or on a Dask distributed cluster;
* **results** streamed into ``OUT/candidates/`` as one Parquet file per finished chunk,
  written to a temporary name, fsync'd and renamed, so a killed run loses no finished
  candidate and a reader never sees half a file; ``resume`` replays the seeded search and
  takes every candidate it already has from the table (none is evaluated twice);
* **robustness**: closed-loop ``shaketable simulate`` runs of the study's profile over
  Latin-hypercube samples of payload mass, bulk modulus, valve gain and friction, for the
  chosen design and the reference table, with the tracking-error distribution per DOF; the
  controller keeps the design's nominal table and the base deployment's payload as its
  model, the sample goes to the simulated plant only (``--plant-table``,
  ``--plant-payload``);
* **outputs**: ``pareto.png``, ``maps.png`` (reach and Fig. 6 λ maps beside the
  reference's), ``best-<k>.toml``, ``summary.json`` and ``summary.md``.

From a notebook::

    from shaketable import design
    result = design.run("study.toml", out="study-out", workers=2)       # local processes
    result = design.run("study.toml", out="study-out", client=client)   # a dask Client
    result.candidates                     # pyarrow.Table, one row per candidate

From the shell: ``python -m shaketable.design --study FILE --out DIR [--workers N]
[--scheduler tcp://host:8786] [--resume]`` (what ``shaketable design`` runs).
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "AXES",
    "StudyResult",
    "candidate_id",
    "load_candidates",
    "main",
    "run",
    "run_robustness",
    "tracking_errors",
]

#: Pose coordinates in array order.
AXES = ("x", "y", "z", "roll", "pitch", "yaw")
#: Metrics every evaluation returns besides ``valid`` and ``reason``.
REACH_KEYS = tuple(f"reach_{a}_{s}" for a in AXES for s in ("min", "max"))
METRIC_KEYS = (
    *REACH_KEYS,
    "box_scale",
    "box_feasible",
    "worst_lambda",
    "peak_force",
    "peak_flow",
    "footprint",
    "height",
)
#: Constraint operators of ``study.constraints`` and the pymoo form ``g <= 0`` of each.
_OPS: dict[str, Callable[[np.ndarray, float], np.ndarray]] = {
    "<=": lambda v, b: v - b,
    "<": lambda v, b: v - b,
    ">=": lambda v, b: b - v,
    ">": lambda v, b: b - v,
}
#: Constraint value of a candidate that is not a valid table (beats no valid candidate).
_INVALID_G = 1.0e9
_DEFAULT_KERNEL = "shaketable:Study"
_MANIFEST = "manifest.json"


# --------------------------------------------------------------------------------------------
# The study and its workers
# --------------------------------------------------------------------------------------------


def _toml_loads(text: str) -> dict[str, Any]:
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib
    return tomllib.loads(text)


def _kernel_class(kernel: str) -> Any:
    module, _, attr = kernel.partition(":")
    return getattr(importlib.import_module(module), attr or "Study")


@dataclass(frozen=True)
class _StudySource:
    """What a worker needs to rebuild the study: the file's text (a worker on another machine
    has no copy of the file), the kernel class that reads it, and its evaluation threads."""

    text: str
    kernel: str = _DEFAULT_KERNEL
    threads: int | None = None
    #: The study file where the runner read it: a worker that has the same file there (a
    #: local process, a cluster with a shared folder) reads it so its relative paths (a
    #: ``family.base`` table file) resolve; elsewhere the text is parsed.
    path: str | None = None

    @property
    def key(self) -> str:
        return hashlib.sha256(f"{self.kernel}\0{self.path}\0{self.text}".encode()).hexdigest()

    def build(self) -> Any:
        cls = _kernel_class(self.kernel)
        if self.path and Path(self.path).is_file() and Path(self.path).read_text() == self.text:
            return cls.from_toml(self.path)
        return cls.from_toml_str(_without_robustness(self.text))


def _without_robustness(text: str) -> str:
    """The study text less its ``[robustness]`` tables: a worker only evaluates candidates,
    and the profile file that section names (which the validator requires to exist) is on
    the submitting machine; the runner sends the profile's text with each simulation."""
    import re

    header = re.compile(r"^\s*\[\[?\s*([A-Za-z0-9_.\"-]+)\s*\]\]?")
    out, skip = [], False
    for line in text.splitlines(keepends=True):
        m = header.match(line)
        if m:
            name = m.group(1).strip('"')
            skip = name == "robustness" or name.startswith("robustness.")
        if not skip:
            out.append(line)
    return "".join(out)


_STUDIES: dict[str, Any] = {}


def _worker_study(src: _StudySource) -> Any:
    """The study of this process (built once per process and study)."""
    study = _STUDIES.get(src.key)
    if study is None:
        study = _STUDIES[src.key] = src.build()
    return study


def _evaluate_chunk(src: _StudySource, index: int, X: np.ndarray) -> tuple[int, dict[str, Any]]:
    """One task: one chunk of candidates through one ``Study.evaluate`` call."""
    study = _worker_study(src)
    res = study.evaluate(np.ascontiguousarray(X, dtype=np.float64), threads=src.threads)
    return index, {k: (list(v) if k == "reason" else np.asarray(v)) for k, v in res.items()}


def _empty_task(index: int) -> int:
    """A task that does nothing (the benchmark's scheduling overhead)."""
    return index


def candidate_id(x: np.ndarray, seed: int) -> str:
    """The candidate's id: SHA-256 of the seed and the parameter vector's float64 bytes
    (little-endian), 16 hex digits; the same whatever the order of evaluation."""
    h = hashlib.sha256(np.int64(seed).astype("<i8").tobytes())
    h.update(np.ascontiguousarray(x, dtype="<f8").tobytes())
    return h.hexdigest()[:16]


# --------------------------------------------------------------------------------------------
# Backends: serial, local processes, Dask
# --------------------------------------------------------------------------------------------


class _Backend:
    """Runs tasks and yields their results in completion order."""

    name = "serial"
    workers = 1

    def map_unordered(self, fn: Callable[..., Any], args: Sequence[tuple]) -> Iterator[Any]:
        for a in args:
            yield fn(*a)

    def close(self) -> None:
        pass


class _ProcessBackend(_Backend):
    name = "processes"

    def __init__(self, workers: int) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        self.workers = workers
        # spawn, not fork: the parent may hold rayon threads or a Dask client.
        self.pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))

    def map_unordered(self, fn: Callable[..., Any], args: Sequence[tuple]) -> Iterator[Any]:
        from concurrent.futures import as_completed

        futures = [self.pool.submit(fn, *a) for a in args]
        for f in as_completed(futures):
            yield f.result()

    def close(self) -> None:
        self.pool.shutdown()


class _DaskBackend(_Backend):
    name = "dask"

    def __init__(self, client: Any, own: bool = False) -> None:
        self.client = client
        self.own = own
        self.workers = max(1, len(client.scheduler_info().get("workers", {})))

    def map_unordered(self, fn: Callable[..., Any], args: Sequence[tuple]) -> Iterator[Any]:
        from distributed import as_completed

        futures = [self.client.submit(fn, *a, pure=False) for a in args]
        for f in as_completed(futures):
            yield f.result()

    def close(self) -> None:
        if self.own:
            self.client.close()


def _backend(client: Any = None, workers: int | None = None, scheduler: str | None = None) -> _Backend:
    if client is not None:
        return _DaskBackend(client)
    if scheduler:
        from distributed import Client

        return _DaskBackend(Client(scheduler), own=True)
    if workers and workers > 1:
        return _ProcessBackend(workers)
    return _Backend()


# --------------------------------------------------------------------------------------------
# The results table (a directory of Parquet parts, one per finished chunk)
# --------------------------------------------------------------------------------------------


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_part(directory: Path, name: str, table: Any) -> Path:
    """Writes one Parquet part atomically: temporary file, fsync, rename, fsync of the folder."""
    import pyarrow.parquet as pq

    directory.mkdir(parents=True, exist_ok=True)
    final = directory / f"{name}.parquet"
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".part-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            pq.write_table(table, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, final)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(directory)
    return final


def _read_parts(directory: Path) -> Any:
    """All finished parts as one pyarrow Table (None when there are none). Temporary files of
    a killed writer are ignored (and removed)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    if not directory.is_dir():
        return None
    for tmp in directory.glob(".part-*.tmp"):
        tmp.unlink(missing_ok=True)
    parts = sorted(directory.glob("*.parquet"))
    if not parts:
        return None
    return pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default")


def load_candidates(out: str | os.PathLike[str]) -> Any:
    """The candidates table of a study's output folder (pyarrow Table), sorted by generation
    and candidate id."""
    t = _read_parts(Path(out) / "candidates")
    if t is None:
        raise FileNotFoundError(f"{out}: no candidates written")
    return t.sort_by([("generation", "ascending"), ("candidate", "ascending")])


# --------------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------------


@dataclass
class _Spec:
    names: list[str]
    lower: np.ndarray
    upper: np.ndarray
    objectives: list[str]
    constraints: list[tuple[str, str, float]]
    search: dict[str, Any]
    robustness: dict[str, Any] | None


def _spec(study: Any) -> _Spec:
    cons = [(str(n), str(op), float(v)) for n, op, v in study.constraints]
    for n, op, _ in cons:
        if op not in _OPS:
            raise ValueError(f"constraint {n}: operator {op!r} is not one of {sorted(_OPS)}")
    return _Spec(
        names=list(study.names),
        lower=np.asarray(study.lower, dtype=np.float64),
        upper=np.asarray(study.upper, dtype=np.float64),
        objectives=list(study.objectives),
        constraints=cons,
        search=dict(study.search),
        robustness=None if study.robustness is None else dict(study.robustness),
    )


def _objective_values(spec: _Spec, cols: dict[str, np.ndarray]) -> np.ndarray:
    """F (n, m), minimised; NaN (an invalid candidate) becomes +inf-like 1e30."""
    F = np.column_stack([np.asarray(cols[o], dtype=np.float64) for o in spec.objectives])
    return np.where(np.isfinite(F), F, 1.0e30)


def _constraint_values(spec: _Spec, cols: dict[str, np.ndarray]) -> np.ndarray:
    """G (n, c + 1) in pymoo's ``g <= 0`` form; the last column is ``valid``."""
    valid = np.asarray(cols["valid"], dtype=bool)
    gs = []
    for name, op, bound in spec.constraints:
        v = np.asarray(cols[name], dtype=np.float64)
        g = _OPS[op](v, bound)
        gs.append(np.where(valid & np.isfinite(g), g, _INVALID_G))
    gs.append(np.where(valid, -1.0, _INVALID_G))
    return np.column_stack(gs)


def _feasible(spec: _Spec, cols: dict[str, np.ndarray]) -> np.ndarray:
    return np.all(_constraint_values(spec, cols) <= 0.0, axis=1)


def _rows_table(spec: _Spec, gen: int, ids: list[str], X: np.ndarray, res: dict[str, Any]) -> Any:
    import pyarrow as pa

    cols: dict[str, Any] = {
        "generation": pa.array(np.full(len(ids), gen, dtype=np.int32)),
        "candidate": pa.array(ids, type=pa.string()),
    }
    for j, n in enumerate(spec.names):
        cols[n] = pa.array(X[:, j].astype(np.float64))
    for k in METRIC_KEYS:
        v = np.asarray(res[k])
        cols[k] = pa.array(v.astype(bool) if k == "box_feasible" else v.astype(np.float64))
    cols["valid"] = pa.array(np.asarray(res["valid"], dtype=bool))
    cols["reason"] = pa.array([str(r) for r in res["reason"]], type=pa.string())
    return pa.table(cols)


def _store_from_table(t: Any, key: str = "candidate") -> dict[str, dict[str, Any]]:
    if t is None:
        return {}
    d = t.to_pydict()
    return {cid: {k: d[k][i] for k in d} for i, cid in enumerate(d[key])}


def _columns(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    keys = rows[0].keys()
    return {k: np.array([r[k] for r in rows]) for k in keys}


@dataclass
class StudyResult:
    """What :func:`run` leaves in ``out`` and returns."""

    out: Path
    candidates: Any  # pyarrow.Table
    evaluated: int  # candidates this call evaluated (the rest came from the table)
    reused: int  # candidates taken from the existing table (resume)
    best: list[dict[str, Any]] = field(default_factory=list)
    reference: dict[str, Any] = field(default_factory=dict)
    robustness: Any = None  # pyarrow.Table or None
    required_half: list[float] | None = None  # the study's required half-widths per axis
    base_x: dict[str, float] = field(default_factory=dict)  # the base table's parameters
    seconds: float = 0.0


def _read_study(study: Any) -> tuple[str, Path | None]:
    """(text, the study file: its folder is where relative paths start)."""
    if isinstance(study, (str, os.PathLike)) and "\n" not in str(study) and Path(study).is_file():
        p = Path(study).resolve()
        return p.read_text(), p
    if isinstance(study, str):
        return study, None
    text = getattr(study, "toml_text", None) or getattr(study, "text", None)
    if isinstance(text, str):
        return text, None
    raise TypeError("study: a study file path or its TOML text")


def run(
    study: str | os.PathLike[str],
    out: str | os.PathLike[str],
    client: Any = None,
    workers: int | None = None,
    resume: bool = True,
    *,
    scheduler: str | None = None,
    chunk: int | None = None,
    threads: int | None = None,
    robustness: bool = True,
    best: int = 3,
    plots: bool = True,
    kernel: str = _DEFAULT_KERNEL,
    max_chunks: int | None = None,
    log: Callable[[str], None] | None = None,
) -> StudyResult:
    """Runs the study file ``study`` (a path, or the TOML text) into the folder ``out``.

    ``client``: a ``distributed.Client`` (or ``scheduler``: its address) fans the chunks out
    on that cluster; else ``workers`` > 1 local processes; else serially in this process.
    ``resume``: take the candidates already in ``out`` (a folder holding another study's
    results is refused); with ``resume=False`` a folder with results is refused.
    ``chunk``: candidates per task (default: the population split over twice the workers).
    ``threads``: evaluation threads per task (default: all cores serially, 1 per worker).
    ``max_chunks``: stop after writing this many chunks (a test of resume stops a run so).
    """
    t0 = time.perf_counter()
    say = log or (lambda s: None)
    text, path = _read_study(study)
    base = None if path is None else path.parent
    out = Path(out)
    src = _StudySource(text=text, kernel=kernel, path=None if path is None else str(path))
    local = src.build()
    spec = _spec(local)
    seed = int(spec.search.get("seed", 0))
    pop_size = int(spec.search["population"])
    n_gen = int(spec.search["generations"])
    algorithm = str(spec.search.get("algorithm", "nsga2")).lower().replace("-", "")
    if algorithm != "nsga2":
        raise ValueError(f"search.algorithm = {algorithm!r}: this runner has nsga2")

    out.mkdir(parents=True, exist_ok=True)
    manifest = {
        "study_sha256": hashlib.sha256(text.encode()).hexdigest(),
        "seed": seed,
        "names": spec.names,
        "objectives": spec.objectives,
    }
    mpath = out / _MANIFEST
    existing = _read_parts(out / "candidates")
    if mpath.exists():
        old = json.loads(mpath.read_text())
        if old.get("study_sha256") != manifest["study_sha256"] and existing is not None:
            raise ValueError(
                f"{out}: holds the results of another study (sha256 {old.get('study_sha256')}); "
                "choose another --out"
            )
    if existing is not None and not resume:
        raise FileExistsError(f"{out}: holds {existing.num_rows} candidates; pass resume (--resume)")
    mpath.write_text(json.dumps(manifest, indent=1) + "\n")
    store = _store_from_table(existing)
    reused_ids: set[str] = set()

    backend = _backend(client, workers, scheduler)
    if threads is None and backend.name != "serial":
        threads = 1
    src = _StudySource(text=text, kernel=kernel, threads=threads, path=src.path)
    if chunk is None:
        chunk = max(1, math.ceil(pop_size / (2 * backend.workers)))
    say(f"design: {backend.name} x{backend.workers}, population {pop_size}, {n_gen} generations, "
        f"chunks of {chunk}, {len(store)} candidates in {out}")

    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.evaluator import Evaluator
    from pymoo.core.problem import Problem
    from pymoo.problems.static import StaticProblem

    problem = Problem(
        n_var=len(spec.names),
        n_obj=len(spec.objectives),
        n_ieq_constr=len(spec.constraints) + 1,
        xl=spec.lower,
        xu=spec.upper,
    )
    alg = NSGA2(pop_size=pop_size, eliminate_duplicates=True)
    alg.setup(problem, termination=("n_gen", n_gen), seed=seed, verbose=False)

    evaluated = 0
    written = 0
    try:
        gen = 0
        while alg.has_next():
            pop = alg.ask()
            X = np.asarray(pop.get("X"), dtype=np.float64)
            ids = [candidate_id(x, seed) for x in X]
            missing = [i for i, cid in enumerate(ids) if cid not in store]
            reused_ids.update(cid for cid in ids if cid in store)
            order = list(dict.fromkeys(ids[i] for i in missing))
            first = {cid: i for i, cid in reversed(list(enumerate(ids)))}
            todo = [first[c] for c in order]
            tasks = [
                (src, c, X[todo[c * chunk : (c + 1) * chunk]])
                for c in range(math.ceil(len(todo) / chunk))
            ]
            for index, res in backend.map_unordered(_evaluate_chunk, tasks):
                rows = todo[index * chunk : (index + 1) * chunk]
                cids = [ids[i] for i in rows]
                t = _rows_table(spec, gen, cids, X[rows], res)
                _write_part(out / "candidates", f"g{gen:04d}-{cids[0]}", t)
                store.update(_store_from_table(t))
                evaluated += len(rows)
                written += 1
                if max_chunks is not None and written >= max_chunks:
                    say(f"design: stopped after {written} chunks (max_chunks)")
                    return StudyResult(out, load_candidates(out), evaluated, len(reused_ids))
            cols = _columns([store[c] for c in ids])
            static = StaticProblem(problem, F=_objective_values(spec, cols), G=_constraint_values(spec, cols))
            Evaluator().eval(static, pop)
            alg.tell(infills=pop)
            nf = int(_feasible(spec, cols).sum())
            say(f"design: generation {gen}: {len(todo)} evaluated, {len(ids) - len(todo)} from the "
                f"table, {nf}/{len(ids)} feasible")
            gen += 1
    finally:
        backend.close()

    candidates = load_candidates(out)
    result = StudyResult(out, candidates, evaluated, len(reused_ids))
    result.reference = _reference_row(local)
    if getattr(local, "base_vector", None) is not None:
        result.base_x = {n: float(v) for n, v in zip(spec.names, local.base_vector)}
    req = getattr(local, "required", None)
    if isinstance(req, dict) and "half_widths" in req:
        result.required_half = [float(h) for h in req["half_widths"]]
    result.best = _choose_best(spec, candidates, best)
    _write_best(local, spec, result, out)
    if robustness and spec.robustness is not None:
        rb = _backend(client, workers, scheduler)
        try:
            env = _toml_loads(text).get("envelope", {})
            if "payload_com" in env:
                spec.robustness = {"payload_com": env["payload_com"], **(spec.robustness or {})}
            result.robustness = run_robustness(local, spec, result, out, base, rb, say, _base_table(text, base))
        finally:
            rb.close()
    if plots:
        _plot_pareto(spec, candidates, result, out / "pareto.png")
        _plot_maps(local, result, out / "maps.png", _base_table(text, base))
    result.seconds = time.perf_counter() - t0
    _write_summary(spec, result, out)
    say(f"design: {candidates.num_rows} candidates ({evaluated} evaluated now) in {result.seconds:.1f} s")
    return result


def _base_table(text: str, base: Path | None) -> str:
    """The TOML of the study's base table (``family.base``: ``"reference"`` or a file)."""
    import shaketable as st

    name = _toml_loads(text).get("family", {}).get("base", "reference")
    if name == "reference":
        return st.Table.reference().to_toml()
    p = Path(name)
    return (p if p.is_absolute() or base is None else base / p).read_text()


def _reference_row(study: Any) -> dict[str, Any]:
    res = study.evaluate_reference()
    row = {}
    for k, v in res.items():
        v = v[0] if isinstance(v, (list, np.ndarray)) and np.ndim(v) else v
        row[k] = v.item() if isinstance(v, np.generic) else v
    return row


def _pareto_mask(F: np.ndarray) -> np.ndarray:
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    mask = np.zeros(len(F), dtype=bool)
    if len(F):
        mask[NonDominatedSorting().do(F, only_non_dominated_front=True)] = True
    return mask


def _choose_best(spec: _Spec, candidates: Any, k: int) -> list[dict[str, Any]]:
    """The feasible Pareto designs to keep: the knee (least normalised distance to the ideal
    point), then the best of each objective; ties broken by candidate id."""
    rows = candidates.to_pylist()
    if not rows:
        return []
    cols = _columns(rows)
    feas = _feasible(spec, cols)
    idx = np.flatnonzero(feas)
    if not len(idx):
        return []
    F = _objective_values(spec, cols)[idx]
    front = idx[_pareto_mask(F)]
    Ff = _objective_values(spec, cols)[front]
    lo, hi = Ff.min(0), Ff.max(0)
    norm = (Ff - lo) / np.where(hi > lo, hi - lo, 1.0)
    ids = np.array([rows[i]["candidate"] for i in front])
    picks: list[tuple[str, int]] = []
    knee = np.lexsort((ids, np.linalg.norm(norm, axis=1)))[0]
    picks.append(("knee", int(front[knee])))
    for j, o in enumerate(spec.objectives):
        b = np.lexsort((ids, Ff[:, j]))[0]
        picks.append((f"least {o}", int(front[b])))
    out: list[dict[str, Any]] = []
    seen: set[int] = set()
    for why, i in picks:
        if i in seen:
            continue
        seen.add(i)
        out.append({"why": why, **rows[i]})
        if len(out) >= k:
            break
    return out


def _write_best(study: Any, spec: _Spec, result: StudyResult, out: Path) -> None:
    for f in out.glob("best-*.toml"):
        f.unlink()
    for k, row in enumerate(result.best, 1):
        x = np.array([row[n] for n in spec.names], dtype=np.float64)
        path = out / f"best-{k}.toml"
        path.write_text(study.table_toml(x))
        row["file"] = path.name


# --------------------------------------------------------------------------------------------
# Robustness: closed-loop simulations over sampled plant parameters
# --------------------------------------------------------------------------------------------

#: Sampled plant parameters: payload mass (kg, absolute), bulk modulus (Pa, absolute), valve
#: gain and friction (factors on the table's rated_flow and coulomb/viscous friction).
ROBUST_KEYS = ("payload_mass", "bulk_modulus", "valve_gain", "friction")


def latin_hypercube(n: int, bounds: Sequence[Sequence[float]], seed: int) -> np.ndarray:
    """n seeded Latin-hypercube samples in the boxes ``bounds`` (d x [lo, hi]): each
    dimension's n strata hold one sample each."""
    rng = np.random.default_rng(seed)
    d = len(bounds)
    u = (rng.permuted(np.tile(np.arange(n), (d, 1)), axis=1).T + rng.random((n, d))) / n
    lo = np.array([b[0] for b in bounds], dtype=np.float64)
    hi = np.array([b[1] for b in bounds], dtype=np.float64)
    return lo + u * (hi - lo)


def _edit_toml(text: str, edits: dict[tuple[str, str], float]) -> str:
    """Sets ``key = value`` lines in named sections of a TOML text (the table's own format is
    kept line for line); every edit must find its line."""
    import re

    header = re.compile(r"^\s*\[([^\[\]]+)\]\s*(#.*)?$")
    keyline = re.compile(r"^(\s*)([A-Za-z0-9_]+)(\s*=\s*)([^#\n]*?)(\s*#.*)?$")
    section = ""
    done: set[tuple[str, str]] = set()
    lines = text.splitlines(keepends=True)
    for i, line in enumerate(lines):
        m = header.match(line)
        if m:
            section = m.group(1).strip()
            continue
        m = keyline.match(line.rstrip("\n"))
        if m and (section, m.group(2)) in edits:
            key = (section, m.group(2))
            lines[i] = f"{m.group(1)}{m.group(2)}{m.group(3)}{edits[key]!r}{m.group(5) or ''}\n"
            done.add(key)
    missing = set(edits) - done
    if missing:
        raise ValueError(f"table TOML: no line for {sorted(missing)}")
    return "".join(lines)


def _sample_table(table_toml: str, sample: dict[str, float]) -> str:
    """The plant's table of one sample (``simulate --plant-table``): ``table_toml`` with its
    bulk modulus set, both valve groups' rated flow times the valve gain and their Coulomb
    and viscous friction times the friction factor; every other line as it was (the joint
    geometry must stay the controller's)."""
    t = _toml_loads(table_toml)
    h = t["hydraulics"]
    edits: dict[tuple[str, str], float] = {("hydraulics", "bulk_modulus"): float(sample["bulk_modulus"])}
    for group in ("straight", "bell_crank"):
        g = h[group]
        edits[(f"hydraulics.{group}", "rated_flow")] = float(g["rated_flow"]) * sample["valve_gain"]
        edits[(f"hydraulics.{group}", "coulomb_friction")] = float(g["coulomb_friction"]) * sample["friction"]
        edits[(f"hydraulics.{group}", "viscous_friction")] = float(g["viscous_friction"]) * sample["friction"]
    edited = _edit_toml(table_toml, edits)
    back = _toml_loads(edited)
    for (sec, key), v in edits.items():
        node = back
        for s in sec.split("."):
            node = node[s]
        if node[key] != v:
            raise AssertionError(f"table TOML edit {sec}.{key}: wrote {v!r}, reads {node[key]!r}")
    return edited


def _plant_payload(mass: float, com: Sequence[float], size: Sequence[float]) -> str:
    """The plant's payload of one sample (``simulate --plant-payload``): a
    ``[controller.payload]`` section, read by the deployment's own validator."""
    return "\n".join([
        "# the simulated table's payload of one robustness sample",
        "[controller.payload]",
        f"mass = {float(mass)!r}",
        f"com = [{', '.join(repr(float(c)) for c in com)}]",
        f"size = [{', '.join(repr(float(c)) for c in size)}]",
        "",
    ])  # fmt: skip


def shaketable_bin() -> str:
    """``$SHAKETABLE_BIN``, else ``shaketable`` on PATH."""
    b = os.environ.get("SHAKETABLE_BIN") or shutil.which("shaketable")
    if not b:
        raise FileNotFoundError("no shaketable binary: set SHAKETABLE_BIN or put shaketable on PATH")
    return b


def tracking_errors(telemetry_npy: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Tracking error per DOF of one run over its whole running state: the pose from the
    forward kinematics of the measured lengths minus the set point (what the simulate report
    prints). Returns ``rms`` and ``peak`` (6,), m and rad, and ``n`` (records)."""
    from shaketable import telemetry

    tel = telemetry.load(telemetry_npy)
    running = np.array(tel.state_names()) == "running"
    if not running.any():
        raise ValueError(f"{telemetry_npy}: no record in the running state (cause {tel.meta.get('cause')})")
    e = tel.records["fk_pose"][running] - tel.records["sp_pose"][running]
    return {
        "rms": np.sqrt(np.mean(e**2, axis=0)),
        "peak": np.max(np.abs(e), axis=0),
        "n": np.array(int(running.sum())),
        "cause": tel.meta.get("cause", ""),
    }


#: The files one robustness simulation records by hash (the telemetry metadata's keys).
HASH_KEYS = ("table_sha256", "deployment_sha256", "plant_table_sha256", "plant_payload_sha256")


def _simulate_sample(job: dict[str, Any]) -> dict[str, Any]:
    """One robustness task: write the design's nominal table and the base deployment (the
    controller's model) and the sample's plant table and payload, run simulate with the plant
    switches, read the tracking errors and the files' hashes back."""
    with tempfile.TemporaryDirectory(prefix="shaketable-robust-") as d:
        dp = Path(d)
        (dp / "table.toml").write_text(job["table"])
        (dp / "deployment.toml").write_text(job["deployment"])
        (dp / "plant-table.toml").write_text(job["plant_table"])
        (dp / "plant-payload.toml").write_text(job["plant_payload"])
        (dp / "profile.toml").write_text(job["profile"])
        # The submitting machine's binary where this worker has it, else this worker's own.
        binary = job.get("bin")
        if not binary or not Path(binary).is_file():
            binary = shaketable_bin()
        cmd = [
            binary, "simulate",
            "--table", str(dp / "table.toml"),
            "--config", str(dp / "deployment.toml"),
            "--plant-table", str(dp / "plant-table.toml"),
            "--plant-payload", str(dp / "plant-payload.toml"),
            "--profile", str(dp / "profile.toml"),
            "--telemetry", str(dp / "tel"),
        ]  # fmt: skip
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=job.get("timeout", 600))
        row: dict[str, Any] = {k: job[k] for k in ("id", "design", "sample", *ROBUST_KEYS)}
        row.update({k: "" for k in HASH_KEYS})
        if p.returncode != 0 or not (dp / "tel" / "simulate.npy").exists():
            row.update(ok=False, error=(p.stderr or p.stdout).strip()[-500:])
            for a in AXES:
                row[f"rms_{a}"] = row[f"peak_{a}"] = float("nan")
            return row
        e = tracking_errors(dp / "tel" / "simulate.npy")
        meta = json.loads((dp / "tel" / "simulate.json").read_text())
        row.update({k: str(meta.get(k, "")) for k in HASH_KEYS})
        row.update(ok=True, error="")
        for i, a in enumerate(AXES):
            row[f"rms_{a}"] = float(e["rms"][i])
            row[f"peak_{a}"] = float(e["peak"][i])
        return row


def _base_deployment(rob: dict[str, Any], base: Path | None) -> str:
    cand = rob.get("deployment")
    paths = []
    if cand:
        paths.append(Path(cand) if base is None else base / cand)
    if os.environ.get("SHAKETABLE_DEPLOYMENT"):
        paths.append(Path(os.environ["SHAKETABLE_DEPLOYMENT"]))
    d = base or Path.cwd()
    for parent in (d, *d.parents):
        paths.append(parent / "configs" / "deployment.toml")
    for p in paths:
        if p.is_file():
            return p.read_text()
    raise FileNotFoundError(
        "robustness: no base deployment (set SHAKETABLE_DEPLOYMENT, or keep the study beside configs/deployment.toml)"
    )


def run_robustness(
    study: Any, spec: _Spec, result: StudyResult, out: Path, base: Path | None,
    backend: _Backend, say: Callable[[str], None] = lambda s: None, reference: str | None = None,
) -> Any:
    """The ``[robustness]`` study for the first best design and the reference table; rows
    stream into ``OUT/robustness/`` like the candidates (resume skips finished samples).

    The controller is the same in every sample of a design: its model is the design's
    nominal table and the base deployment's ``[controller.payload]``; each sample's payload
    mass, bulk modulus, valve gain and friction go to the simulated plant only."""
    import pyarrow as pa
    import shaketable as st

    rob = dict(spec.robustness or {})
    n = int(rob["samples"])
    seed = int(rob.get("seed", 0))
    bounds = [rob[k] for k in ROBUST_KEYS]
    S = latin_hypercube(n, bounds, seed)
    prof = Path(rob["profile"])
    if not prof.is_absolute() and base is not None:
        prof = base / prof
    profile = prof.read_text()
    deployment = _base_deployment(rob, base)
    # The plant's payload: the study envelope's centre of mass, a 0.8 m solid cube (the
    # rated payload's shape, docs/dynamics.md) of the sampled mass.
    com = rob.get("payload_com", [0.3, 0.0, 0.4])
    size = rob.get("payload_size", [0.8, 0.8, 0.8])
    designs: list[tuple[str, str]] = [("reference", reference or st.Table.reference().to_toml())]
    if result.best:
        b = result.best[0]
        x = np.array([b[nm] for nm in spec.names], dtype=np.float64)
        designs.insert(0, (f"best-1:{b['candidate']}", study.table_toml(x)))
    rdir = out / "robustness"
    done = _store_from_table(_read_parts(rdir), key="id")
    jobs, planned = [], set()
    binary = shaketable_bin()
    for design, table in designs:
        for i in range(n):
            sample = dict(zip(ROBUST_KEYS, (float(v) for v in S[i])))
            # "plant-apart": rows of the runner that gave the controller the sample's own
            # table and payload (before the plant switches) are not resumed.
            key = f"{design}\0{i}\0{seed}\0{S[i].tobytes().hex()}\0plant-apart"
            rid = hashlib.sha256(key.encode()).hexdigest()[:16]
            planned.add(rid)
            if rid in done:
                continue
            jobs.append({
                "id": rid, "design": design, "sample": i, **sample, "bin": binary,
                "table": table, "deployment": deployment,
                "plant_table": _sample_table(table, sample),
                "plant_payload": _plant_payload(sample["payload_mass"], com, size),
                "profile": profile,
            })  # fmt: skip
    say(f"robustness: {len(designs)} designs x {n} samples, {len(jobs)} to simulate")
    for row in backend.map_unordered(_simulate_sample, [(j,) for j in jobs]):
        _write_part(rdir, f"r-{row['id']}", pa.Table.from_pylist([row]))
    t = _read_parts(rdir)
    if t is None:
        return None
    import pyarrow.compute as pc

    t = t.filter(pc.is_in(t.column("id"), value_set=pa.array(sorted(planned))))
    return t.sort_by([("design", "ascending"), ("sample", "ascending")])


def _robust_summary(t: Any) -> dict[str, Any]:
    if t is None:
        return {}
    d = t.to_pydict()
    out: dict[str, Any] = {}
    for design in sorted(set(d["design"])):
        sel = [i for i, v in enumerate(d["design"]) if v == design]
        ok = [i for i in sel if d["ok"][i]]
        per: dict[str, Any] = {"samples": len(sel), "completed": len(ok)}
        for a in AXES:
            v = np.array([d[f"rms_{a}"][i] for i in ok])
            per[a] = (
                {f"p{q}": float(np.percentile(v, q)) for q in (0, 50, 90, 100)} if len(v) else {}
            )
        out[design] = per
    return out


# --------------------------------------------------------------------------------------------
# Plots and the summary
# --------------------------------------------------------------------------------------------


def _plot_pareto(spec: _Spec, candidates: Any, result: StudyResult, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = candidates.to_pylist()
    cols = _columns(rows) if rows else {}
    axes3 = [("footprint", "footprint, m²"), ("worst_lambda", "worst λ"), ("peak_force", "peak force, kN")]
    scale = {"footprint": 1.0, "worst_lambda": 1.0, "peak_force": 1e-3}
    fig, axs = plt.subplots(1, 3, figsize=(15, 4.6))
    if rows:
        feas = _feasible(spec, cols)
        valid = np.asarray(cols["valid"], dtype=bool)
        front = np.zeros(len(rows), dtype=bool)
        if feas.any():
            fi = np.flatnonzero(feas)
            front[fi[_pareto_mask(_objective_values(spec, cols)[fi])]] = True
    for ax, (a, b) in zip(axs, [(0, 1), (0, 2), (1, 2)]):
        ka, la = axes3[a]
        kb, lb = axes3[b]
        if rows:
            va = np.asarray(cols[ka], float) * scale[ka]
            vb = np.asarray(cols[kb], float) * scale[kb]
            ax.scatter(va[valid & ~feas], vb[valid & ~feas], s=6, c="0.75", label="valid, infeasible")
            ax.scatter(va[feas & ~front], vb[feas & ~front], s=10, c="tab:blue", label="feasible")
            ax.scatter(va[front], vb[front], s=22, c="tab:orange", label="Pareto front")
        ref = result.reference
        if ref:
            ax.scatter([ref[ka] * scale[ka]], [ref[kb] * scale[kb]], marker="*", s=220, c="k", label="reference table")
        for k, bst in enumerate(result.best, 1):
            ax.annotate(f"best-{k}", (bst[ka] * scale[ka], bst[kb] * scale[kb]), fontsize=8)
        ax.set_xlabel(la)
        ax.set_ylabel(lb)
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    n_valid = int(np.sum(cols["valid"])) if rows else 0
    fig.suptitle(f"{len(rows)} candidates, {n_valid} valid tables; objectives {', '.join(spec.objectives)}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_maps(study: Any, result: StudyResult, path: Path, reference: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import shaketable as st

    tables = [("reference", st.Table.from_toml_str(reference))]
    for k, b in enumerate(result.best[:2], 1):
        tables.append((f"best-{k}", st.Table.from_toml(result.out / b["file"])))
    fig, axs = plt.subplots(len(tables), 3, figsize=(15, 4.2 * len(tables)), squeeze=False)
    maps = {
        name: {kind: t.condition_map(kind, n=31) for kind in ("position", "orientation")}
        for name, t in tables
    }
    # One colour scale per map kind over every design, so the maps compare.
    lims = {}
    for kind in ("position", "orientation"):
        vals = np.concatenate([maps[n][kind][2].ravel() for n, _ in tables])
        vals = vals[np.isfinite(vals)]
        lims[kind] = (float(vals.min()), float(vals.max())) if len(vals) else (None, None)
    for r, (name, t) in enumerate(tables):
        reach, _ = t.workspace_reach()
        ax = axs[r, 0]
        ax2 = ax.twinx()
        i3 = np.arange(3)
        ax.bar(i3 - 0.2, reach[:3, 0] * 1e3, 0.4, color="tab:blue", label="min")
        ax.bar(i3 + 0.2, reach[:3, 1] * 1e3, 0.4, color="tab:orange", label="max")
        ax2.bar(i3 + 3 - 0.2, np.degrees(reach[3:, 0]), 0.4, color="tab:blue")
        ax2.bar(i3 + 3 + 0.2, np.degrees(reach[3:, 1]), 0.4, color="tab:orange")
        ax.set_ylabel("translation reach, mm")
        ax2.set_ylabel("rotation reach, deg")
        ax.set_xticks(range(6), list(AXES))
        ax.set_title(f"{name}: reach from home (Table 1)")
        ax.axhline(0, c="k", lw=0.5)
        ax.axvline(2.5, c="0.5", lw=0.5)
        ax.legend(fontsize=8, loc="lower left")
        for c, kind in enumerate(("position", "orientation"), 1):
            u, v, lam = maps[name][kind]
            sc = 1e3 if kind == "position" else 180 / np.pi
            im = axs[r, c].pcolormesh(
                u * sc, v * sc, lam, shading="nearest", cmap="viridis", vmin=lims[kind][0], vmax=lims[kind][1]
            )
            fig.colorbar(im, ax=axs[r, c], label="λ")
            unit = "mm" if kind == "position" else "deg"
            where = "x–y at z +200 mm" if kind == "position" else "roll–pitch at yaw 3°"
            axs[r, c].set_title(f"{name}: λ over {where} (blank: infeasible)")
            axs[r, c].set_xlabel(f"{'x' if kind == 'position' else 'roll'}, {unit}")
            axs[r, c].set_ylabel(f"{'y' if kind == 'position' else 'pitch'}, {unit}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _reaches_required(row: dict[str, Any], half: Sequence[float] | None) -> bool | None:
    """Whether the per-axis reach covers the required half-widths both ways (Table 1)."""
    if half is None or row.get("reach_x_min") is None:
        return None
    vals = [(row[f"reach_{a}_min"], row[f"reach_{a}_max"]) for a in AXES]
    if not all(np.isfinite(v) for pair in vals for v in pair):
        return False
    return all(lo <= -h and hi >= h for (lo, hi), h in zip(vals, half))


def _trades(spec: _Spec, row: dict[str, Any], ref: dict[str, Any]) -> dict[str, list[str]]:
    keys = [*spec.objectives, "box_scale", "peak_flow", "height"]
    keys = list(dict.fromkeys(keys))
    better, worse = [], []
    for k in keys:
        a, b = row.get(k), ref.get(k)
        if a is None or b is None or not np.isfinite(a) or not np.isfinite(b):
            continue
        lower_is_better = k != "box_scale"
        d = (a - b) / abs(b) if b else float("inf")
        txt = f"{k} {a:.4g} vs {b:.4g} ({d:+.1%})"
        if a == b:
            continue
        (better if (a < b) == lower_is_better else worse).append(txt)
    for ax in AXES:
        lo, hi = row.get(f"reach_{ax}_min"), row.get(f"reach_{ax}_max")
        rlo, rhi = ref.get(f"reach_{ax}_min"), ref.get(f"reach_{ax}_max")
        if None in (lo, hi, rlo, rhi):
            continue
        d = (hi - lo) - (rhi - rlo)
        unit = "mm" if ax in ("x", "y", "z") else "mrad"
        if d < 0:
            worse.append(f"reach {ax} span {d * 1e3:+.3f} {unit}")
        elif d > 0:
            better.append(f"reach {ax} span {d * 1e3:+.3f} {unit}")
    return {"better": better, "worse": worse}


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _write_summary(spec: _Spec, result: StudyResult, out: Path) -> None:
    rows = result.candidates.to_pylist()
    cols = _columns(rows) if rows else {}
    half = result.required_half
    summary = {
        "required_half_widths": half,
        "candidates": len(rows),
        "valid": int(np.sum(cols["valid"])) if rows else 0,
        "feasible": int(_feasible(spec, cols).sum()) if rows else 0,
        "evaluated_this_run": result.evaluated,
        "reused_from_table": result.reused,
        "seconds": result.seconds,
        "objectives": spec.objectives,
        "constraints": [list(c) for c in spec.constraints],
        "base_parameters": result.base_x,
        "reference": {**result.reference, "reaches_required": _reaches_required(result.reference, half)},
        "best": [
            {**b, "reaches_required": _reaches_required(b, half), "trades": _trades(spec, b, result.reference)}
            for b in result.best
        ],
        "robustness": _robust_summary(result.robustness),
    }
    (out / "summary.json").write_text(json.dumps(_jsonable(summary), indent=1) + "\n")
    md = [f"# Design study ({len(rows)} candidates)", ""]
    md.append(f"{summary['valid']} valid tables, {summary['feasible']} feasible; objectives (minimised): "
              f"{', '.join(spec.objectives)}; constraints: "
              + (", ".join(f"{n} {op} {v:g}" for n, op, v in spec.constraints) or "none") + ".")
    md.append("")
    keys = list(dict.fromkeys([*spec.objectives, "box_scale", "worst_lambda", "peak_force", "peak_flow", "footprint", "height"]))
    md.append("| design | " + " | ".join(keys) + " | reaches the required half-widths per axis |")
    md.append("|---" * (len(keys) + 2) + "|")
    ref = result.reference
    yes = {True: "yes", False: "no", None: "n/a"}
    md.append("| reference | " + " | ".join(f"{ref.get(k, float('nan')):.4g}" for k in keys)
              + f" | {yes[_reaches_required(ref, half)]} |")
    for k, b in enumerate(result.best, 1):
        md.append(f"| best-{k} ({b['why']}) | " + " | ".join(f"{b[kk]:.4g}" for kk in keys)
                  + f" | {yes[_reaches_required(b, half)]} |")
    md.append("")
    for k, b in enumerate(summary["best"], 1):
        md.append(f"- best-{k} (`{b['file']}`, candidate {b['candidate']}): better: "
                  f"{'; '.join(b['trades']['better']) or 'nothing'}; trades: {'; '.join(b['trades']['worse']) or 'nothing'}")
    if result.base_x:
        md += ["", "Parameters against the base table:", ""]
        md.append("| parameter | base | " + " | ".join(f"best-{k}" for k in range(1, len(result.best) + 1)) + " |")
        md.append("|---" * (len(result.best) + 2) + "|")
        for n in spec.names:
            md.append(f"| {n} | {result.base_x[n]:.4g} | " + " | ".join(f"{b[n]:.4g}" for b in result.best) + " |")
    if summary["robustness"]:
        md += ["", "Robustness: RMS tracking error per DOF over the samples (p0/p50/p90/p100; mm, mrad)", ""]
        md.append("| design | " + " | ".join(AXES) + " |")
        md.append("|---" * 7 + "|")
        for design, per in summary["robustness"].items():
            cells = []
            for a in AXES:
                p = per[a]
                cells.append("/".join(f"{p[q] * 1e3:.3f}" for q in ("p0", "p50", "p90", "p100")) if p else "n/a")
            md.append(f"| {design} ({per['completed']}/{per['samples']}) | " + " | ".join(cells) + " |")
    (out / "summary.md").write_text("\n".join(md) + "\n")


# --------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------


def main(argv: Iterable[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="shaketable design",
        description="Run a table design study: NSGA-II search, robustness simulations, plots and best tables.",
    )
    p.add_argument("--study", required=True, help="study TOML file")
    p.add_argument("--out", required=True, help="output folder (candidates/, best-<k>.toml, pareto.png, summary)")
    p.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://host:8786")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: serial)")
    p.add_argument("--resume", action="store_true", help="continue the study already in --out")
    p.add_argument("--chunk", type=int, default=None, help="candidates per task")
    p.add_argument("--threads", type=int, default=None, help="evaluation threads per task")
    p.add_argument("--no-robustness", action="store_true", help="skip the [robustness] simulations")
    p.add_argument("--no-plots", action="store_true", help="skip pareto.png and maps.png")
    p.add_argument("--kernel", default=_DEFAULT_KERNEL, help=argparse.SUPPRESS)
    p.add_argument("--max-chunks", type=int, default=None, help=argparse.SUPPRESS)
    a = p.parse_args(None if argv is None else list(argv))
    if a.workers is not None and a.workers < 1:
        p.error(f"--workers {a.workers}: at least 1")
    if a.chunk is not None and a.chunk < 1:
        p.error(f"--chunk {a.chunk}: at least 1")
    if not Path(a.study).is_file():
        p.error(f"--study {a.study}: no such file")
    try:
        r = run(
            a.study, a.out, workers=a.workers, resume=a.resume, scheduler=a.scheduler,
            chunk=a.chunk, threads=a.threads, robustness=not a.no_robustness,
            plots=not a.no_plots, kernel=a.kernel, max_chunks=a.max_chunks,
            log=lambda s: print(s, file=sys.stderr, flush=True),
        )  # fmt: skip
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"shaketable design: error: {e}", file=sys.stderr)
        return 1
    print(f"{r.candidates.num_rows} candidates in {r.out} ({r.evaluated} evaluated, {r.reused} from the table)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
