"""Shared fixtures: the reference table, its TOML, seeded poses inside the workspace."""

from __future__ import annotations

import numpy as np
import pytest

import reference_numpy as rn
import shaketable as st

#: Half-widths of a box around home inside the reference table's IK limits (all 64 corners
#: and 10^5 random poses in it are reachable).
WORKSPACE_HALF = np.array([0.12, 0.12, 0.25, np.radians(2.5), np.radians(2.5), np.radians(5.0)])


@pytest.fixture(scope="session")
def table() -> st.Table:
    return st.Table.reference()


@pytest.fixture(scope="session")
def toml_text() -> str:
    return rn.REFERENCE_TOML.read_text()


@pytest.fixture(scope="session")
def geometry() -> rn.Geometry:
    return rn.Geometry.from_toml()


def random_poses(table: st.Table, n: int, scale: float = 1.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return table.home + rng.uniform(-1.0, 1.0, (n, 6)) * WORKSPACE_HALF * scale
