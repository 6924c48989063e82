"""IK and Jacobian against the independent NumPy implementation of eq. 3-17
(reference_numpy, written from the paper and the table TOML alone)."""

from __future__ import annotations

import numpy as np

import reference_numpy as rn
from conftest import random_poses


def test_ik_matches_numpy(table, geometry):
    x = random_poses(table, 5000, scale=1.8, seed=1)
    lengths, status = table.ik(x)
    ref, feasible = rn.ik(geometry, x)
    # Rows exactly on a limit could tip either way; the random poses avoid that measure-zero set.
    np.testing.assert_array_equal(status == 0, feasible)
    assert 0.5 < feasible.mean() < 1.0  # both feasible and infeasible rows are exercised
    np.testing.assert_allclose(lengths[feasible], ref[feasible], rtol=0, atol=1e-12)
    theta, _ = table.crank_angles(x)
    np.testing.assert_allclose(
        theta[feasible], rn.legs(geometry, x).theta[feasible], rtol=0, atol=1e-12
    )


def test_jacobians_match_numpy(table, geometry):
    x = random_poses(table, 2000, seed=2)
    for frame in ("pose", "twist"):
        j, status = table.jacobian(x, frame=frame)
        ok = status == 0
        assert ok.all()
        np.testing.assert_allclose(j, rn.jacobian(geometry, x, frame), rtol=0, atol=1e-12)
    lam, _ = table.condition_number(x)
    np.testing.assert_allclose(lam, rn.condition_number(geometry, x), rtol=1e-10)


def test_numpy_jacobian_is_the_derivative_of_numpy_ik(geometry, table):
    # Keeps the oracle honest: its J is the derivative of its own IK (central differences).
    x = random_poses(table, 50, seed=3)
    h = 1e-6
    fd = np.empty((50, 6, 6))
    for k in range(6):
        e = np.zeros(6)
        e[k] = h
        fd[:, :, k] = (rn.legs(geometry, x + e).lengths - rn.legs(geometry, x - e).lengths) / (2 * h)
    np.testing.assert_allclose(rn.jacobian(geometry, x), fd, rtol=0, atol=1e-8)
