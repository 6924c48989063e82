"""The design study runner (shaketable.design): every reported valid candidate is a table the
CLI agrees with, Dask and local processes give the serial results, a killed run resumes
without losing or repeating a candidate, the best tables pass `shaketable check`, and the
robustness reader gives the simulate report's tracking errors."""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import distributed
import numpy as np
import pyarrow as pa
import pytest

import shaketable as st
from cli import ROOT, shaketable_binary
from shaketable import design

TESTS = Path(__file__).resolve().parent
KERNEL = "shaketable:Study"
#: The real kernel with a delay per candidate (the resume test kills a run between chunks).
SLOW_KERNEL = "design_slow:Study"
CI_STUDY = ROOT / "configs" / "studies" / "ci.toml"


def _ci_study(**subs: str) -> str:
    """configs/studies/ci.toml with some lines replaced (CI-sized: 8 x 2 candidates)."""
    text = CI_STUDY.read_text()
    cut = {
        "population = 16": "population = 8",
        "generations = 3": "generations = 2",
        'profile = "../profiles/sine6.toml"': f'profile = "{ROOT / "configs" / "profiles" / "sine6.toml"}"',
    }
    for old, new in {**cut, **subs}.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module", autouse=True)
def _env() -> None:
    # Worker processes (spawned, Dask's too) import the stand-in kernel from this folder.
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(TESTS), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    os.environ["SHAKETABLE_BIN"] = str(shaketable_binary())
    os.environ.setdefault("SHAKETABLE_DEPLOYMENT", str(ROOT / "configs" / "deployment.toml"))


@pytest.fixture(scope="module")
def study_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("study") / "study.toml"
    p.write_text(_ci_study())
    return p


@pytest.fixture(scope="module")
def serial(study_file: Path, tmp_path_factory: pytest.TempPathFactory) -> design.StudyResult:
    out = tmp_path_factory.mktemp("serial")
    return design.run(study_file, out, robustness=False, plots=False, kernel=KERNEL)


def _same(a: pa.Table, b: pa.Table, key: str = "candidate") -> None:
    """Order-independent, exact (NaN equal to NaN) comparison of two result tables."""
    ra, rb = (sorted(t.to_pylist(), key=lambda r: r[key]) for t in (a, b))
    assert [r[key] for r in ra] == [r[key] for r in rb]
    for x, y in zip(ra, rb):
        assert x.keys() == y.keys()
        for k in x:
            u, v = x[k], y[k]
            if isinstance(u, float) and math.isnan(u):
                assert isinstance(v, float) and math.isnan(v), (x[key], k, u, v)
            else:
                assert u == v, (x[key], k, u, v)


def test_serial_study_is_complete_and_unique(serial: design.StudyResult, study_file: Path) -> None:
    t = serial.candidates
    s = tomllib.loads(study_file.read_text())["search"]
    ids = t.column("candidate").to_pylist()
    # NSGA-II drops duplicates, so every generation asks population-many new candidates.
    assert t.num_rows == s["population"] * s["generations"] == len(set(ids))
    assert sorted(set(t.column("generation").to_pylist())) == list(range(s["generations"]))
    names = st.Study.from_toml(study_file).names
    X = np.column_stack([t.column(n).to_numpy() for n in names])
    assert all(design.candidate_id(x, s["seed"]) == c for x, c in zip(X, ids))
    valid = np.asarray(t.column("valid").to_pylist())
    reasons = t.column("reason").to_pylist()
    assert all((r == "") == v for r, v in zip(reasons, valid))


def test_dask_local_cluster_matches_serial(serial: design.StudyResult, study_file: Path, tmp_path: Path) -> None:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
        dashboard_address=None, silence_logs=40,
    ) as cluster, distributed.Client(cluster) as client:  # fmt: skip
        r = design.run(study_file, tmp_path, client=client, chunk=2, robustness=False, plots=False, kernel=KERNEL)
    _same(r.candidates, serial.candidates)
    assert r.evaluated == serial.candidates.num_rows


def test_local_processes_match_serial(serial: design.StudyResult, study_file: Path, tmp_path: Path) -> None:
    r = design.run(study_file, tmp_path, workers=2, chunk=3, robustness=False, plots=False, kernel=KERNEL)
    _same(r.candidates, serial.candidates)


def test_resume_after_sigkill_loses_and_repeats_nothing(
    serial: design.StudyResult, study_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    cmd = [
        sys.executable, "-m", "shaketable.design", "--study", str(study_file), "--out", str(out),
        "--chunk", "1", "--no-robustness", "--no-plots", "--kernel", SLOW_KERNEL,
    ]  # fmt: skip
    env = {**os.environ, "SHAKETABLE_DESIGN_DELAY": "0.05"}
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    parts = out / "candidates"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and len(list(parts.glob("*.parquet"))) < 5:
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert p.returncode == -signal.SIGKILL, "the run ended before it was killed"
    before = {f.name: f.read_bytes() for f in parts.glob("*.parquet")}
    kept = design.load_candidates(out)
    assert 5 <= kept.num_rows < serial.candidates.num_rows
    # Without --resume a folder with results is refused.
    refused = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert refused.returncode == 1 and "--resume" in refused.stderr
    r = design.run(study_file, out, resume=True, robustness=False, plots=False, kernel=KERNEL)
    # Every finished chunk survives byte for byte, none was evaluated again ...
    assert all((parts / n).read_bytes() == b for n, b in before.items())
    assert r.evaluated == serial.candidates.num_rows - kept.num_rows
    ids = r.candidates.column("candidate").to_pylist()
    assert len(ids) == len(set(ids))
    # ... and the resumed search is the uninterrupted one.
    _same(r.candidates, serial.candidates)
    again = design.run(study_file, out, resume=True, robustness=False, plots=False, kernel=KERNEL)
    assert again.evaluated == 0


def test_other_study_in_out_is_refused(serial: design.StudyResult, tmp_path: Path) -> None:
    other = tmp_path / "other.toml"
    other.write_text(_ci_study(**{"seed = 1": "seed = 5"}))
    with pytest.raises(ValueError, match="another study"):
        design.run(other, serial.out, robustness=False, plots=False, kernel=KERNEL)


def test_latin_hypercube_fills_every_stratum_once() -> None:
    bounds = [[500.0, 1500.0], [0.8e9, 1.4e9], [0.8, 1.2], [0.5, 2.0]]
    S = design.latin_hypercube(16, bounds, seed=3)
    assert S.shape == (16, 4)
    for j, (lo, hi) in enumerate(bounds):
        strata = np.floor((S[:, j] - lo) / (hi - lo) * 16).astype(int)
        assert sorted(strata) == list(range(16))
    np.testing.assert_array_equal(S, design.latin_hypercube(16, bounds, seed=3))


def test_sample_table_changes_only_the_hydraulics(toml_text: str) -> None:
    base = tomllib.loads(toml_text)
    sample = {"payload_mass": 900.0, "bulk_modulus": 0.9e9, "valve_gain": 1.1, "friction": 1.5}
    edited = design._sample_table(toml_text, sample)
    got = tomllib.loads(edited)
    h, hb = got["hydraulics"], base["hydraulics"]
    assert h["bulk_modulus"] == 0.9e9
    for g in ("straight", "bell_crank"):
        assert h[g]["rated_flow"] == hb[g]["rated_flow"] * 1.1
        assert h[g]["coulomb_friction"] == hb[g]["coulomb_friction"] * 1.5
        assert h[g]["viscous_friction"] == hb[g]["viscous_friction"] * 1.5
        for k in hb[g]:
            if k not in ("rated_flow", "coulomb_friction", "viscous_friction"):
                assert h[g][k] == hb[g][k]
    got["hydraulics"], base["hydraulics"] = {}, {}
    assert got == base
    st.Table.from_toml_str(edited)  # the project's validation accepts it
    # The plant's payload of the sample: a `[controller.payload]` file of its mass.
    pay = tomllib.loads(design._plant_payload(900.0, [0.3, 0.0, 0.4], [0.8, 0.8, 0.8]))
    assert pay == {"controller": {"payload": {"mass": 900.0, "com": [0.3, 0.0, 0.4], "size": [0.8, 0.8, 0.8]}}}


def test_tracking_errors_reproduce_the_simulate_report(tmp_path: Path) -> None:
    """The robustness reader against the controller's own report (independent code: the
    report is computed in Rust from the same run), to its printed 3 decimals."""
    r = subprocess.run(
        [str(shaketable_binary()), "simulate", "--profile", str(_short_profile(tmp_path)),
         "--telemetry", str(tmp_path / "tel")],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    e = design.tracking_errors(tmp_path / "tel" / "simulate.npy")
    for i, a in enumerate(design.AXES):
        m = re.search(rf"^\s+{a}\s+([\d.]+) m(?:m|rad)\s+([\d.]+) m(?:m|rad)", r.stdout, re.M)
        assert m, r.stdout
        assert f"{e['rms'][i] * 1e3:.3f}" == m.group(1), a
        assert f"{e['peak'][i] * 1e3:.3f}" == m.group(2), a


def _short_profile(d: Path) -> Path:
    p = d / "short.toml"
    p.write_text(
        'name = "short"\ndescription = "2 s 3-DOF sine"\nduration = 2.0\nfade_in = 0.5\nfade_out = 0.5\n'
        '[[channel]]\ndof = "x"\ntype = "sine"\nfrequency = 2.0\ndisplacement = 0.010\n'
        '[[channel]]\ndof = "z"\ntype = "sine"\nfrequency = 2.5\ndisplacement = 0.010\n'
        '[[channel]]\ndof = "roll"\ntype = "sine"\nfrequency = 2.2\ndisplacement_deg = 0.5\n'
    )
    return p


def test_robustness_study_runs_each_sample(tmp_path: Path) -> None:
    prof = _short_profile(tmp_path)
    f = tmp_path / "rob.toml"
    f.write_text(_ci_study(**{'profile = "../profiles/sine6.toml"': f'profile = "{prof}"', "samples = 8": "samples = 2"}))
    r = design.run(f, tmp_path / "out", plots=False, kernel=KERNEL)
    t = r.robustness
    assert r.best, "the CI study has a feasible design"
    designs = sorted(set(t.column("design").to_pylist()))
    assert designs == sorted(["reference", f"best-1:{r.best[0]['candidate']}"])
    assert t.num_rows == 2 * 2
    assert all(t.column("ok").to_pylist()), t.column("error").to_pylist()
    rms = np.array([t.column(f"rms_{a}").to_pylist() for a in design.AXES])
    # Closed loop on a 10 mm / 0.5 deg sine: errors finite, non-zero and under 3 mm, 3 mrad
    # (less than half the reference's RMS, 7.07 mm and 6.17 mrad: the fixed controller still
    # tracks a plant it does not know).
    assert np.all(np.isfinite(rms)) and np.all(rms > 0) and np.all(rms < 3e-3)
    # The controller's model has the base deployment's payload (none): the sample with more
    # payload and less valve gain tracks z worse, by more than 20 %, in each design.
    for d in designs:
        sel = sorted((row for row in t.to_pylist() if row["design"] == d), key=lambda row: row["payload_mass"])
        light, heavy = sel[0], sel[-1]
        assert heavy["valve_gain"] < light["valve_gain"], (light, heavy)
        assert heavy["rms_z"] > 1.2 * light["rms_z"], (d, light["rms_z"], heavy["rms_z"])
    # The controller is fixed per design: its model is the design's nominal table and the
    # base deployment (their hashes in every run's telemetry), the sample is the plant's.
    def sha(text: str) -> str:
        return hashlib.sha256(text.encode()).hexdigest()

    nominal = {
        "reference": sha(st.Table.reference().to_toml()),
        f"best-1:{r.best[0]['candidate']}": sha((tmp_path / "out" / r.best[0]["file"]).read_text()),
    }
    deployment = sha(Path(os.environ["SHAKETABLE_DEPLOYMENT"]).read_text())
    rows = t.to_pylist()
    for d in designs:
        sel = [row for row in rows if row["design"] == d]
        assert {row["table_sha256"] for row in sel} == {nominal[d]}, d
        assert {row["deployment_sha256"] for row in sel} == {deployment}, d
        for k in ("plant_table_sha256", "plant_payload_sha256"):
            assert len({row[k] for row in sel}) == len(sel) and "" not in {row[k] for row in sel}, (d, k)
            assert nominal[d] not in {row[k] for row in sel}
    s = json.loads((tmp_path / "out" / "summary.json").read_text())["robustness"]
    assert set(s) == set(designs)
    again = design.run(f, tmp_path / "out", plots=False, kernel=KERNEL)
    _same(again.robustness, t, key="id")


def _workspace_json(study: Path, table: Path) -> dict:
    r = subprocess.run(
        [str(shaketable_binary()), "workspace", "--study", str(study), "--table", str(table), "--json"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_valid_candidates_reproduce_the_cli_exactly(
    serial: design.StudyResult, study_file: Path, tmp_path: Path
) -> None:
    """Every valid candidate loads with Table.from_toml, and `workspace --study F --table T
    --json` gives its reported reach, box scale and worst λ exactly (float64 ==)."""
    study = st.Study.from_toml(study_file)
    rows = [r for r in serial.candidates.to_pylist() if r["valid"]]
    assert rows
    for r in rows:
        x = np.array([r[n] for n in study.names])
        path = tmp_path / f"{r['candidate']}.toml"
        path.write_text(study.table_toml(x))
        st.Table.from_toml(path)
        cli = _workspace_json(study_file, path)
        assert cli["valid"] is True and cli["reason"] == ""
        for a in design.AXES:
            assert cli[a]["min"] == r[f"reach_{a}_min"], (r["candidate"], a)
            assert cli[a]["max"] == r[f"reach_{a}_max"], (r["candidate"], a)
        for k in ("box_scale", "worst_lambda", "peak_force", "peak_flow", "footprint", "height"):
            assert cli[k] == r[k], (r["candidate"], k)
        assert cli["box_feasible"] == r["box_feasible"]
    # An invalid candidate (the study's and one outside the bounds) has a reason and no table.
    bad = [np.array([r[n] for n in study.names]) for r in serial.candidates.to_pylist() if not r["valid"]]
    for x in [*bad[:2], np.asarray(study.upper) + 0.1]:
        res = study.evaluate(x[None, :])
        assert not res["valid"][0] and re.match(r"^[a-z_]+: ", res["reason"][0]), res["reason"]
        with pytest.raises(ValueError, match=re.escape(res["reason"][0].split(":")[0])):
            study.table_toml(x)


def test_best_tables_pass_check_and_the_summary_compares_them(
    serial: design.StudyResult, tmp_path: Path
) -> None:
    """The full outputs of the CI study through `shaketable design` (the Rust entry, two local
    workers, robustness cut to 2 samples of a 2 s profile): the best tables pass `shaketable
    check --table`, the plots and summary exist, and the candidates are the serial run's."""
    prof = _short_profile(tmp_path)
    study_file = tmp_path / "study.toml"
    study_file.write_text(
        _ci_study(**{'profile = "../profiles/sine6.toml"': f'profile = "{prof}"', "samples = 8": "samples = 2"})
    )
    out = tmp_path / "out"
    env = {**os.environ, "SHAKETABLE_PYTHON": sys.executable}
    r = subprocess.run(
        [str(shaketable_binary()), "design", "--study", str(study_file), "--workers", "2", "--out", str(out)],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    best = sorted(out.glob("best-*.toml"))
    assert best
    for b in best:
        c = subprocess.run([str(shaketable_binary()), "check", "--table", str(b)], capture_output=True, text=True)
        assert c.returncode == 0, (b, c.stdout, c.stderr)
    for f in ("pareto.png", "maps.png", "summary.md"):
        assert (out / f).stat().st_size > 0, f
    s = json.loads((out / "summary.json").read_text())
    ref = st.Study.from_toml(study_file).evaluate_reference()
    assert s["reference"]["footprint"] == float(ref["footprint"][0])
    assert [b["file"] for b in s["best"]] == [b.name for b in best]
    for b in s["best"]:
        assert b["valid"] and b["trades"].keys() == {"better", "worse"}
    assert {d: v["completed"] for d, v in s["robustness"].items()} == {d: 2 for d in s["robustness"]}
    _same(design.load_candidates(out), serial.candidates)


def test_design_runner_refuses_bad_arguments(study_file: Path, tmp_path: Path) -> None:
    for args, msg in [
        (["--workers", "0"], "--workers 0"),
        (["--chunk", "0"], "--chunk 0"),
    ]:
        r = subprocess.run(
            [sys.executable, "-m", "shaketable.design", "--study", str(study_file), "--out", str(tmp_path), *args],
            capture_output=True, text=True,
        )  # fmt: skip
        assert r.returncode == 2 and msg in r.stderr, r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "shaketable.design", "--study", str(tmp_path / "none.toml"), "--out", str(tmp_path)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2 and "no such file" in r.stderr


def test_worker_builds_the_study_from_its_text_alone(
    serial: design.StudyResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker on another machine has neither the study file nor its robustness profile:
    from the text alone it evaluates every candidate exactly as the file's study does."""
    monkeypatch.chdir(tmp_path)  # the study's relative profile path resolves to nothing here
    text = CI_STUDY.read_text()
    with pytest.raises(ValueError, match="robustness.profile"):
        st.Study.from_toml_str(text)
    src = design._StudySource(text=text, kernel=KERNEL, threads=1)
    study = src.build()
    assert study.robustness is None
    rows = serial.candidates.to_pylist()[:4]
    X = np.array([[r[n] for n in study.names] for r in rows])
    _, res = design._evaluate_chunk(src, 0, X)
    for i, r in enumerate(rows):
        for k in design.METRIC_KEYS:
            a, b = float(res[k][i]), float(r[k])
            assert a == b or (math.isnan(a) and math.isnan(b)), (k, a, b)
