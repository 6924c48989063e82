"""`shaketable.Study`, the design kernels: candidate tables load, reach and worst λ equal the
CLI's `workspace --study --json` exactly, bad vectors name their reason, and footprint, peak
flow, peak force and worst λ match independent NumPy checks (the file's points, finite
differences of IK, brute force over every sign pattern of the envelope)."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shaketable as st
from cli import ROOT, shaketable_binary

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

CI = ROOT / "configs" / "studies" / "ci.toml"
AXES = ("x", "y", "z", "roll", "pitch", "yaw")


@pytest.fixture(scope="module")
def study() -> st.Study:
    return st.Study.from_toml(CI)


def _vectors(study: st.Study) -> np.ndarray:
    """The base vector and three others spread over the bounds."""
    lo, hi = study.lower, study.upper
    rows = [study.base_vector]
    for f in (0.2, 0.5, 0.8):
        rows.append(lo + f * (hi - lo))
    return np.array(rows)


def test_the_api_reads_the_file(study: st.Study) -> None:
    assert study.names == [
        "pivot_out",
        "rod_length",
        "rod_arm",
        "cylinder_arm",
        "base_radius",
        "platform_radius",
    ]
    assert study.lower.shape == (6,) and study.upper.shape == (6,)
    assert study.search == {"algorithm": "nsga2", "population": 16, "generations": 3, "seed": 1}
    r = study.robustness
    assert r is not None and r["samples"] == 8 and r["bulk_modulus"] == [0.8e9, 1.6e9]
    assert Path(r["profile"]).is_file()
    assert study.objectives == ["footprint", "worst_lambda", "peak_force"]
    assert ("peak_force", "<=", 250000.0) in study.constraints


def test_candidate_tables_load_and_score_as_the_table_itself(study: st.Study) -> None:
    X = _vectors(study)
    res = study.evaluate(X)
    assert res["valid"].all(), res["reason"]
    for i, x in enumerate(X):
        table = st.Table.from_toml_str(study.table_toml(x))
        reach, _ = table.workspace_reach()
        for a, name in enumerate(AXES):
            assert res[f"reach_{name}_min"][i] == reach[a, 0]
            assert res[f"reach_{name}_max"][i] == reach[a, 1]


def test_reach_and_worst_lambda_equal_the_cli_exactly(study: st.Study, tmp_path: Path) -> None:
    X = _vectors(study)[1:3]
    res = study.evaluate(X)
    for i, x in enumerate(X):
        path = tmp_path / f"candidate{i}.toml"
        path.write_text(study.table_toml(x))
        out = subprocess.run(
            [
                str(shaketable_binary()),
                "workspace",
                "--study",
                str(CI),
                "--table",
                str(path),
                "--json",
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        cli = json.loads(out)
        for name in AXES:
            assert cli[name]["min"] == res[f"reach_{name}_min"][i]
            assert cli[name]["max"] == res[f"reach_{name}_max"][i]
        for key in ("box_scale", "worst_lambda", "peak_force", "peak_flow", "footprint", "height"):
            assert cli[key] == res[key][i], key
        assert cli["box_feasible"] == bool(res["box_feasible"][i])


def test_a_bad_vector_gives_its_reason(study: st.Study) -> None:
    x = study.base_vector.copy()
    x[0] = 9.0
    res = study.evaluate(x[None, :])
    assert not res["valid"][0]
    assert res["reason"][0].startswith("out_of_bounds: pivot_out = 9")
    assert math.isnan(res["peak_force"][0]) and not res["box_feasible"][0]
    with pytest.raises(ValueError, match="^out_of_bounds: pivot_out"):
        study.table_toml(x)
    # A stroke that does not reach home: the project's table validation says why.
    text = CI.read_text().replace(
        'sets = "straight.platform_radius"\nbounds = [0.5, 0.7]',
        'sets = "straight.length_max"\nbounds = [1.6, 2.6]',
    )
    s2 = st.Study.from_toml_str(text.replace('"../profiles/sine6.toml"', f'"{CI.parent / "../profiles/sine6.toml"}"'))
    y = s2.base_vector.copy()
    y[5] = 1.7
    with pytest.raises(ValueError, match=r"^home_infeasible: .*stroke:S1"):
        s2.table_toml(y)
    with pytest.raises(ValueError, match="columns"):
        study.evaluate(np.zeros((2, 5)))


def test_study_errors_name_line_field_value_and_range() -> None:
    text = CI.read_text().replace("bounds = [1.9, 2.3]", "bounds = [1.9, 9.0]")
    with pytest.raises(ValueError, match=r"^<string>:15: family\.parameter\[0\]\.bounds = \[1\.9, 9\.0\]: .*\[0\.5, 5\] m"):
        st.Study.from_toml_str(text)


def test_threads_do_not_change_results(study: st.Study) -> None:
    X = _vectors(study)
    a = study.evaluate(X, threads=1)
    b = study.evaluate(X)
    for k in a:
        if k == "reason":
            assert a[k] == b[k]
        else:
            np.testing.assert_array_equal(a[k], b[k])
    empty = study.evaluate(np.zeros((0, 6)))
    assert empty["box_scale"].shape == (0,) and empty["reason"] == []


def _sample_poses(study: st.Study, table: st.Table, scale: float) -> np.ndarray:
    req = study.required
    u = study.samples()
    return table.home + np.asarray(req["offsets"]) + scale * np.asarray(req["half_widths"]) * u


def _points(doc: dict) -> np.ndarray:
    pts = [s["base_joint"] for s in doc["straight"]]
    for t in doc["bell_crank"]:
        pts += [t["crank_pivot"], t["cylinder_pin"], t["rod_pin"], t["cylinder_base"]]
    p = doc["platform"]
    assert p["home"][3:] == [0.0, 0.0, 0.0]  # the corners below assume no home rotation
    sx, sy = p["size"]
    for cx, cy, cz in itertools.product((-0.5, 0.5), repeat=3):
        pts.append([p["home"][0] + cx * sx, p["home"][1] + cy * sy, p["home"][2] + cz * p["thickness"]])
    return np.array(pts)


def test_footprint_height_and_peak_flow_against_numpy(study: st.Study) -> None:
    X = _vectors(study)
    res = study.evaluate(X)
    v = np.array(tomllib.loads(CI.read_text())["envelope"]["peak_velocity"])
    for i, x in enumerate(X):
        text = study.table_toml(x)
        doc = tomllib.loads(text)
        pts = _points(doc)
        span = pts.max(axis=0) - pts.min(axis=0)
        assert res["footprint"][i] == pytest.approx(span[0] * span[1], rel=1e-12)
        assert res["height"][i] == pytest.approx(pts[:, 2].max(), rel=1e-12)

        # Peak flow: every sign pattern of the peak velocities, actuator rates by central
        # differences of IK lengths (no Jacobian), times the cylinders' annulus areas.
        h = doc["hydraulics"]
        area = []
        for cls in ("straight", "straight", "straight", "bell_crank", "bell_crank", "bell_crank"):
            c = h[cls]
            assert c["double_rod"]
            area.append(math.pi / 4 * (c["bore_diameter"] ** 2 - c["rod_diameter"] ** 2))
        table = st.Table.from_toml_str(text)
        scale = min(1.0, res["box_scale"][i])
        poses = _sample_poses(study, table, scale)
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=6)))
        step = 1e-6
        best = 0.0
        for pose in poses:
            dirs = signs * v
            lp, sp = table.ik(pose + step * dirs)
            lm, sm = table.ik(pose - step * dirs)
            assert (sp == 0).all() and (sm == 0).all()
            rates = (lp - lm) / (2 * step)
            best = max(best, float((np.abs(rates) * np.array(area)).max()))
        assert res["peak_flow"][i] == pytest.approx(best, rel=1e-6)


def test_worst_lambda_and_peak_force_against_the_table_kernels(study: st.Study) -> None:
    res = study.evaluate_reference()
    table = st.Table.reference()
    env = tomllib.loads(CI.read_text())["envelope"]
    payload = st.Payload(env["payload_mass"], env["payload_com"], env["payload_inertia"])
    poses = _sample_poses(study, table, min(1.0, res["box_scale"][0]))
    lam, status = table.condition_number(poses)
    assert (status == 0).all()
    assert res["worst_lambda"][0] == lam.max()
    # Peak force: brute force over all 64 sign patterns of the peak accelerations, at rest.
    signs = np.array(list(itertools.product((-1.0, 1.0), repeat=6)))
    acc = signs * np.array(env["peak_acceleration"])
    full = 0.0
    for pose in poses:
        x = np.repeat(pose[None, :], 64, axis=0)
        f, s = table.inverse_dynamics(x, np.zeros_like(x), acc, payload)
        assert (s == 0).all()
        full = max(full, float(np.abs(f).max()))
    assert res["peak_force"][0] == pytest.approx(full, rel=1e-9)
