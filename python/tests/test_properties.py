"""Hypothesis properties: FK after IK is the identity, a batch is the loop of its rows,
forward after inverse dynamics is the identity, pickling round-trips."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hs
from hypothesis.extra import numpy as hnp

import shaketable as st
from conftest import WORKSPACE_HALF

TABLE = st.Table.reference()
HOME = TABLE.home

unit = hs.floats(-1.0, 1.0, allow_nan=False)
# Offsets inside the workspace box, and a few rows outside it so batches contain failures.
pose = hnp.arrays(np.float64, 6, elements=unit).map(lambda u: HOME + u * WORKSPACE_HALF)
wide_pose = hnp.arrays(np.float64, 6, elements=hs.floats(-2.0, 2.0, allow_nan=False)).map(
    lambda u: HOME + u * WORKSPACE_HALF
)
rates = hnp.arrays(np.float64, 6, elements=hs.floats(-1.0, 1.0, allow_nan=False)).map(
    lambda u: u * np.array([0.3, 0.3, 0.5, 0.3, 0.3, 0.5])
)
batch = hs.lists(wide_pose, min_size=0, max_size=40).map(
    lambda rows: np.array(rows).reshape(-1, 6)
)
# No example database: runs are reproducible from the seed and leave no files behind.
SETTINGS = settings(
    max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow]
)


@SETTINGS
@given(pose)
def test_fk_inverts_ik(x):
    lengths = TABLE.ik(x)
    back = TABLE.fk(lengths)
    np.testing.assert_allclose(back, x, rtol=0, atol=1e-9)
    np.testing.assert_allclose(TABLE.ik(back), lengths, rtol=0, atol=1e-11)


def _each(f, rows):
    out, codes = [], []
    for r in rows:
        try:
            out.append(f(r))
            codes.append(0)
        except st.ShakeTableError:
            out.append(None)
            codes.append(1)
    return out, codes


@SETTINGS
@given(batch)
@pytest.mark.parametrize("method", ["ik", "crank_angles", "jacobian", "condition_number", "fk"])
def test_batch_is_the_loop_of_scalars(method, xs):
    f = getattr(TABLE, method)
    rows = TABLE.ik(xs)[0] if method == "fk" else xs
    rows = np.nan_to_num(rows, nan=1.0)
    values, status = f(rows)
    scalars, failed = _each(f, rows)
    assert values.shape[0] == status.shape[0] == len(rows)
    for v, s, sc, fl in zip(values, status, scalars, failed):
        assert (s != 0) == bool(fl)
        if s == 0:
            np.testing.assert_array_equal(v, sc)
        else:
            assert np.all(np.isnan(v))


@SETTINGS
@given(hs.lists(hs.tuples(wide_pose, rates, rates), min_size=0, max_size=20))
def test_dynamics_batch_is_the_loop_of_scalars(states):
    x = np.array([s[0] for s in states]).reshape(-1, 6)
    xd = np.array([s[1] for s in states]).reshape(-1, 6)
    xdd = np.array([s[2] for s in states]).reshape(-1, 6) * 10
    forces, status = TABLE.inverse_dynamics(x, xd, xdd)
    for i in range(len(x)):
        try:
            f = TABLE.inverse_dynamics(x[i], xd[i], xdd[i])
        except st.ShakeTableError:
            assert status[i] != 0 and np.all(np.isnan(forces[i]))
            continue
        assert status[i] == 0
        np.testing.assert_array_equal(forces[i], f)
    ok = status == 0
    acc, s2 = TABLE.forward_dynamics(x[ok], xd[ok], forces[ok])
    for i, k in enumerate(np.flatnonzero(ok)):
        np.testing.assert_array_equal(acc[i], TABLE.forward_dynamics(x[k], xd[k], forces[k]))


@SETTINGS
@given(pose, rates, rates)
def test_forward_dynamics_inverts_inverse_dynamics(x, xd, xdd):
    xdd = xdd * 10
    forces = TABLE.inverse_dynamics(x, xd, xdd)
    back = TABLE.forward_dynamics(x, xd, forces)
    np.testing.assert_allclose(back, xdd, rtol=1e-8, atol=1e-8)


@settings(max_examples=25, deadline=None, database=None)
@given(
    hs.floats(0.5, 2.0),
    hs.floats(0.5, 2.0),
    hs.floats(0.0, 3000.0),
)
def test_pickling_round_trips(mass_scale, inertia_scale, payload_mass):
    text = TABLE.to_toml()
    text = text.replace("mass = 1500.0", f"mass = {1500.0 * mass_scale!r}", 1)
    for moment in ("416.25", "810.0"):
        text = text.replace(moment, repr(float(moment) * inertia_scale))
    t = st.Table.from_toml_str(text)
    again = pickle.loads(pickle.dumps(t))
    assert again == t and again.to_toml() == t.to_toml()
    p = st.Payload(payload_mass, [0.0, 0.0, 0.2], np.eye(3) * payload_mass * 0.1)
    p2 = pickle.loads(pickle.dumps(p))
    z = np.zeros(6)
    np.testing.assert_array_equal(
        again.inverse_dynamics(again.home, z, z, payload=p2),
        t.inverse_dynamics(t.home, z, z, payload=p),
    )
