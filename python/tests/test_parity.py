"""Parity with the Rust results: the bindings return what the Rust kernels return.

The `shaketable` binary (crates/controller) prints Table 1 as JSON and writes the Fig. 6
maps as CSV straight from `shaketable-kinematics`; the same figures through the bindings
must match: bit for bit where the binary and the extension run the same arithmetic, to
1e-13 relative for the condition numbers (an SVD, whose last bits depend on how the two
builds were optimised). The binary is ``SHAKETABLE_BIN`` (set by
``scripts/stages/python.sh``), else built with cargo.
"""

from __future__ import annotations

import csv
import json
import subprocess

import numpy as np
import pytest
from cli import shaketable_binary as _binary

import shaketable as st




@pytest.fixture(scope="module")
def cli_workspace(tmp_path_factory):
    out = tmp_path_factory.mktemp("maps")
    res = subprocess.run(
        [str(_binary()), "workspace", "--json", "--maps", str(out), "--grid", "21"],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(res.stdout[res.stdout.index("{") : res.stdout.rindex("}") + 1]), out


def test_table1_matches_the_rust_cli(table, cli_workspace):
    rust, _ = cli_workspace
    reach, limited_by = table.workspace_reach()
    for i, axis in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        assert reach[i, 0] == rust[axis]["min"]
        assert reach[i, 1] == rust[axis]["max"]
        assert limited_by[i] == (rust[axis]["min_limited_by"], rust[axis]["max_limited_by"])


@pytest.mark.parametrize("kind,file", [("position", "position_map.csv"), ("orientation", "orientation_map.csv")])
def test_condition_maps_match_the_rust_cli(table, cli_workspace, kind, file):
    _, out = cli_workspace
    with open(out / file) as f:
        rows = list(csv.reader(f))[1:]
    rust = np.array([[float(c) for c in r] for r in rows])
    u, v, lam = table.condition_map(kind, n=21)
    uu, vv = np.meshgrid(u, v)
    np.testing.assert_array_equal(rust[:, 0], uu.ravel())
    np.testing.assert_array_equal(rust[:, 1], vv.ravel())
    np.testing.assert_array_equal(np.isnan(rust[:, 2]), np.isnan(lam.ravel()))
    np.testing.assert_allclose(rust[:, 2], lam.ravel(), rtol=1e-13, atol=0)


def test_geometry_matches_the_rust_cli(table):
    res = subprocess.run([str(_binary()), "geometry"], check=True, capture_output=True, text=True)
    assert st.Table.from_toml_str(res.stdout) == table


def test_home_report_matches_the_rust_cli(table):
    res = subprocess.run([str(_binary()), "check"], check=True, capture_output=True, text=True)
    line = next(s for s in res.stdout.splitlines() if s.startswith("home lengths"))
    rust = np.array([float(v) for v in line.split(":")[1].split()])
    np.testing.assert_array_equal(rust, np.round(table.ik(table.home), 4))
    lam_line = next(s for s in res.stdout.splitlines() if "condition number" in s)
    assert float(lam_line.split("=")[1]) == round(table.condition_number(table.home), 3)
