"""The package surface: construction, TOML, pickling, shapes and dtypes, errors, statuses."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import shaketable as st
from conftest import random_poses


def test_reference_table_home_is_reachable(table):
    assert table.actuators == list(st.ACTUATORS)
    lengths = table.ik(table.home)
    assert lengths.shape == (6,) and lengths.dtype == np.float64
    assert np.all(np.isfinite(lengths))


def test_toml_round_trip(table, tmp_path):
    again = st.Table.from_toml_str(table.to_toml())
    assert again == table
    p = tmp_path / "t.toml"
    p.write_text(table.to_toml())
    assert st.Table.from_toml(p) == table
    assert st.Table.from_toml(str(p)) == table


def test_geometry_error_names_the_field(toml_text):
    bad = toml_text.replace("rod_length = 1.2", "rod_length = -1.2", 1)
    with pytest.raises(st.GeometryError) as e:
        st.Table.from_toml_str(bad)
    assert e.value.field.startswith("bell_crank[0]")
    assert isinstance(e.value, st.ShakeTableError)


def test_geometry_error_for_missing_file(tmp_path):
    with pytest.raises(st.GeometryError):
        st.Table.from_toml(tmp_path / "nope.toml")


def test_table_pickles(table):
    again = pickle.loads(pickle.dumps(table))
    assert again == table
    x = random_poses(table, 50)
    np.testing.assert_array_equal(again.ik(x)[0], table.ik(x)[0])


def test_unreachable_pose_names_actuator_and_margin(table):
    x = table.home + np.array([0.0, 0.0, 0.6, 0.0, 0.0, 0.0])
    with pytest.raises(st.UnreachablePose) as e:
        table.ik(x)
    err = e.value
    assert err.actuator in st.ACTUATORS
    assert err.margin > 0
    assert err.kind in ("stroke", "crank_angle", "rod_reach")
    assert err.actuator in str(err)
    # Exceptions pickle with their attributes (multiprocessing sends them back).
    again = pickle.loads(pickle.dumps(err))
    assert (again.actuator, again.margin, again.kind) == (err.actuator, err.margin, err.kind)


def test_not_converged_carries_iterations_and_residual(table):
    lengths = table.ik(table.home + [0.1, -0.1, 0.2, 0.03, -0.03, 0.05])
    with pytest.raises(st.NotConverged) as e:
        table.fk(lengths, max_iterations=1)
    assert e.value.iterations == 1
    assert 0 < e.value.residual < 0.1
    poses, status = table.fk(np.tile(lengths, (3, 1)), max_iterations=1)
    assert np.all(status == st.Status.NOT_CONVERGED) and np.all(np.isnan(poses))
    np.testing.assert_allclose(table.fk(lengths), table.home + [0.1, -0.1, 0.2, 0.03, -0.03, 0.05], atol=1e-10)


@pytest.mark.parametrize("method", ["ik", "jacobian", "condition_number", "crank_angles"])
def test_bad_shape_is_value_error_naming_the_argument(table, method):
    for bad in (np.zeros(5), np.zeros((3, 7)), np.zeros((2, 2, 6)), np.zeros(())):
        with pytest.raises(ValueError, match=r"\bx\b"):
            getattr(table, method)(bad)


@pytest.mark.parametrize("dtype", [np.float32, np.int64, np.complex128])
def test_bad_dtype_is_type_error_naming_the_argument(table, dtype):
    with pytest.raises(TypeError, match=r"\bx\b.*float64"):
        table.ik(np.zeros(6, dtype=dtype))
    with pytest.raises(TypeError, match=r"\blengths\b"):
        table.fk(np.zeros(6, dtype=dtype))


def test_non_array_sequences_are_converted(table):
    np.testing.assert_array_equal(table.ik(list(table.home)), table.ik(table.home))
    with pytest.raises(TypeError, match=r"\bx\b"):
        table.ik("not a pose")


def test_non_finite_single_pose_is_value_error(table):
    x = table.home.copy()
    x[2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        table.ik(x)


def test_dynamics_shapes_must_match(table):
    x = random_poses(table, 4)
    with pytest.raises(ValueError, match=r"\bxd\b"):
        table.inverse_dynamics(x, np.zeros((3, 6)), np.zeros((4, 6)))
    with pytest.raises(ValueError, match=r"\bxdd\b"):
        table.inverse_dynamics(x, np.zeros((4, 6)), np.zeros(6))
    with pytest.raises(TypeError, match=r"\bforces\b"):
        table.forward_dynamics(x, np.zeros((4, 6)), np.zeros((4, 6), dtype=np.float32))


def test_fortran_and_strided_input_give_the_same_rows(table):
    x = random_poses(table, 200)
    ref, _ = table.ik(x)
    np.testing.assert_array_equal(table.ik(np.asfortranarray(x))[0], ref)
    wide = np.zeros((200, 12))
    wide[:, ::2] = x
    np.testing.assert_array_equal(table.ik(wide[:, ::2])[0], ref)
    np.testing.assert_array_equal(table.ik(x[::-1])[0], ref[::-1])


def test_batch_marks_infeasible_rows_with_nan_and_status(table):
    x = np.tile(table.home, (6, 1))
    x[1, 2] += 0.7  # far too high: a stroke or a rod gives out
    x[2, 3] = np.nan
    x[3, 0] = np.inf
    lengths, status = table.ik(x)
    assert lengths.shape == (6, 6) and status.shape == (6,) and status.dtype == np.int32
    assert status[0] == st.Status.OK and status[4] == st.Status.OK and status[5] == st.Status.OK
    assert status[1] in (st.Status.STROKE, st.Status.CRANK_ANGLE, st.Status.ROD_REACH)
    assert status[2] == st.Status.NON_FINITE and status[3] == st.Status.NON_FINITE
    assert np.all(np.isnan(lengths[1:4])) and np.all(np.isfinite(lengths[[0, 4, 5]]))


def test_empty_batch(table):
    lengths, status = table.ik(np.zeros((0, 6)))
    assert lengths.shape == (0, 6) and status.shape == (0,)
    j, status = table.jacobian(np.zeros((0, 6)))
    assert j.shape == (0, 6, 6)


def test_status_enum_mirrors_the_extension():
    assert {s.name: int(s) for s in st.Status} == st._shaketable.STATUS_CODES


def test_jacobian_frames(table):
    x = random_poses(table, 1)[0]
    j = table.jacobian(x)
    jt = table.jacobian(x, frame="twist")
    assert j.shape == jt.shape == (6, 6)
    np.testing.assert_allclose(j[:, :3], jt[:, :3], rtol=0, atol=0)
    with pytest.raises(ValueError, match="frame"):
        table.jacobian(x, frame="body")


def test_condition_number_scalar_and_batch(table):
    lam = table.condition_number(table.home)
    assert isinstance(lam, float) and lam >= 1
    lams, status = table.condition_number(random_poses(table, 10))
    assert lams.shape == (10,) and np.all(lams >= 1)


def test_payload(table):
    p = st.Payload(500.0, [0.0, 0.1, 0.3], np.diag([10.0, 20.0, 30.0]))
    assert p.mass == 500.0 and p.com.shape == (3,) and p.inertia.shape == (3, 3)
    again = pickle.loads(pickle.dumps(p))
    np.testing.assert_array_equal(again.inertia, p.inertia)
    box = st.Payload.solid_box(200.0, [1.0, 1.0, 0.5], [0.0, 0.0, 0.4])
    point = st.Payload.point_mass(200.0, [0.0, 0.0, 0.4])
    x, z = table.home, np.zeros(6)
    f0 = table.inverse_dynamics(x, z, z)
    f_box = table.inverse_dynamics(x, z, z, payload=box)
    f_point = table.inverse_dynamics(x, z, z, payload=point)
    # Statics only see the mass and its centre: box and point mass agree.
    np.testing.assert_allclose(f_box, f_point, rtol=1e-12, atol=1e-9)
    assert not np.allclose(f0, f_box)
    with pytest.raises(ValueError, match="mass"):
        st.Payload(-1.0)
    with pytest.raises(ValueError, match="com"):
        st.Payload(1.0, [0.0, 0.0])


def test_workspace_reach_and_condition_maps(table):
    reach, limited_by = table.workspace_reach()
    assert reach.shape == (6, 2) and len(limited_by) == 6
    assert np.all(reach[:, 0] < 0) and np.all(reach[:, 1] > 0)
    u, v, lam = table.condition_map("position", n=11)
    assert u.shape == v.shape == (11,) and lam.shape == (11, 11)
    np.testing.assert_allclose([u[0], u[-1]], [-0.25, 0.25])
    u, v, lam = table.condition_map("orientation", n=7, half=np.radians(3.0))
    np.testing.assert_allclose(v[-1], np.radians(3.0))
    with pytest.raises(ValueError, match="kind"):
        table.condition_map("volume")
