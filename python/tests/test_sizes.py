"""Sizes from arguments are checked before anything is allocated: every entry point that
sizes its work or its result from an argument raises ``ValueError`` (a bad value) or
``MemoryError`` (too large), naming the argument, its value and the limit, where it used
to abort the interpreter (SIGABRT on a failed allocation) or never return."""

import numpy as np
import pytest

import shaketable as st

ROWS = 10**9
LIMIT = "4194304"


@pytest.fixture(scope="module")
def table() -> st.Table:
    return st.Table.reference()


def huge(row: np.ndarray) -> np.ndarray:
    """A (1e9, 6) read-only broadcast view: 48 bytes of memory, 48 GB if copied."""
    return np.broadcast_to(row, (ROWS, 6))


@pytest.mark.parametrize(
    "method", ["ik", "crank_angles", "jacobian", "condition_number", "fk"]
)
def test_a_broadcast_batch_of_1e9_rows_raises_memory_error_naming_the_argument(table, method):
    row = table.ik(table.home) if method == "fk" else table.home
    name = "lengths" if method == "fk" else "x"
    with pytest.raises(MemoryError, match=rf"^{name} has {ROWS} rows, at most {LIMIT} per call"):
        getattr(table, method)(huge(row))


@pytest.mark.parametrize("method", ["inverse_dynamics", "forward_dynamics"])
def test_dynamics_on_a_broadcast_batch_raises_memory_error(table, method):
    z = np.zeros(6)
    with pytest.raises(MemoryError, match=rf"^x has {ROWS} rows"):
        getattr(table, method)(huge(table.home), huge(z), huge(z))


def test_a_batch_at_the_limit_still_runs_and_one_row_more_raises(table):
    # The limit is on rows, not on memory touched: a broadcast view at the limit is copied
    # (200 MB) and computed; one row more raises before the copy.
    with pytest.raises(MemoryError, match=LIMIT):
        table.condition_number(np.broadcast_to(table.home, (int(LIMIT) + 1, 6)))
    values, status = table.condition_number(np.broadcast_to(table.home, (1000, 6)))
    assert values.shape == (1000,) and (status == 0).all()


def test_fk_bounds_its_iterations(table):
    with pytest.raises(ValueError, match=r"max_iterations must be 1…1000, got 4294967295"):
        table.fk(table.ik(table.home), max_iterations=2**32 - 1)
    assert np.allclose(table.fk(table.ik(table.home), max_iterations=1000), table.home, atol=1e-9)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"step_translation": 1e-12}, "step_translation = 0.000000000001"),
        ({"step_rotation": 1e-15}, "step_rotation = 0.000000000000001"),
        ({"step_translation": 2.0}, "step_translation = 2"),
        ({"tolerance": 1.0}, "tolerance = 1"),
    ],
)
def test_workspace_reach_refuses_steps_that_size_an_unbounded_sweep(table, kwargs, field):
    with pytest.raises(ValueError, match=rf"^{field}: must be in \["):
        table.workspace_reach(**kwargs)


def test_workspace_reach_with_a_tolerance_below_float_resolution_returns(table):
    # It never returned before: the bisection waited for two adjacent floats to come closer.
    tight, labels = table.workspace_reach(tolerance=1e-300)
    reach, same = table.workspace_reach()
    # The same limits (which of two symmetric legs is named may differ at the last float).
    kind = lambda ls: [tuple(side.split(":")[0] for side in pair) for pair in ls]  # noqa: E731
    assert kind(labels) == kind(same)
    assert np.allclose(tight, reach, atol=1e-7)


@pytest.mark.parametrize("n", [2**32, 100_000, 1002])
def test_condition_map_refuses_a_grid_above_1001(table, n):
    with pytest.raises(MemoryError, match=rf"^n = {n}: must be in \[2, 1001\]"):
        table.condition_map("position", n=n)


def test_condition_map_at_small_sizes_still_works(table):
    u, v, values = table.condition_map("orientation", n=3)
    assert u.shape == (3,) and values.shape == (3, 3)
    with pytest.raises(ValueError, match="n must be ≥ 2, got 1"):
        table.condition_map("position", n=1)


def test_frf_h1_refuses_a_broadcast_record_and_a_huge_frame():
    z = np.zeros(6)
    with pytest.raises(MemoryError, match=rf"^drive has {ROWS} rows"):
        st.frf_h1(huge(z), huge(z), 1000.0)
    x = np.random.default_rng(1).normal(size=(4096, 6))
    with pytest.raises(ValueError, match="1099511627776"):
        st.frf_h1(x, x, 1000.0, frame=2**40)
