"""Inverse dynamics against an independent rigid-body engine (MuJoCo).

The mechanism is built in MuJoCo as an open tree closed by loop constraints from the table
TOML alone (reference_mujoco); its joint states along a 6-DOF sine come from the NumPy IK
of every body, and the actuator forces from MuJoCo's M qdd + c and the loop Jacobian in
least squares. The Rust inverse dynamics must agree within 1e-6 of the peak actuator force.
"""

from __future__ import annotations

import numpy as np
import pytest

import reference_mujoco as rm
import reference_numpy as rn
import shaketable as st

TOLERANCE = 1e-6  # of the peak actuator force along the trajectory


@pytest.fixture(scope="module")
def sine(table):
    traj = rm.sine_trajectory(table.home, rm.SINE_AMPLITUDE, rm.SINE_FREQUENCY, rm.SINE_PHASE)
    return traj, np.linspace(0.0, 3.0, 121)


def _agreement(table, model, traj, t, payload=None):
    forces_mj, resid = model.actuator_forces(traj, t)
    # The tree state is consistent: MuJoCo's own kinematics closes every loop.
    assert resid[0] < 1e-12, "loop position"
    assert resid[1] < 1e-8, "loop velocity"
    assert resid[2] < 1e-6, "loop acceleration"
    x, xd, xdd = traj(t)
    forces, status = table.inverse_dynamics(x, xd, xdd, payload=payload)
    assert (status == 0).all()
    peak = np.abs(forces_mj).max()
    err = np.abs(forces - forces_mj).max()
    return err / peak, forces, forces_mj


def test_inverse_dynamics_matches_mujoco_along_a_6dof_sine(table, toml_text, sine):
    traj, t = sine
    assert rn.legs(rn.Geometry.from_toml(), traj(t)[0]).feasible.all()
    model = rm.MujocoTable(toml_text)
    rel, forces, forces_mj = _agreement(table, model, traj, t)
    print(f"inverse dynamics vs MuJoCo: max error {rel:.2e} of the peak force")
    assert rel <= TOLERANCE
    # The forward dynamics of MuJoCo's forces gives back the trajectory's accelerations.
    x, xd, xdd = traj(t)
    acc, status = table.forward_dynamics(x, xd, forces_mj)
    assert (status == 0).all()
    np.testing.assert_allclose(acc, xdd, rtol=0, atol=1e-5 * np.abs(xdd).max())


def test_inverse_dynamics_with_payload_matches_mujoco(table, toml_text, sine):
    traj, t = sine
    mass, com = 800.0, np.array([0.1, -0.05, 0.35])
    inertia = np.array([[60.0, 2.0, -1.0], [2.0, 80.0, 0.5], [-1.0, 0.5, 100.0]])
    model = rm.MujocoTable(toml_text, payload=(mass, com, inertia))
    rel, *_ = _agreement(table, model, traj, t[::4], payload=st.Payload(mass, com, inertia))
    print(f"inverse dynamics with payload vs MuJoCo: max error {rel:.2e} of the peak force")
    assert rel <= TOLERANCE


def test_mujoco_model_balances_power(table, toml_text, sine):
    # Sanity of the oracle itself: actuator power equals the rate of change of MuJoCo's
    # kinetic plus potential energy of the tree.
    import mujoco

    traj, t = sine
    t = t[::10]
    model = rm.MujocoTable(toml_text)
    forces, _ = model.actuator_forces(traj, t, check=False)
    m, d = model.model, model.data

    def energy(tt):
        qpos, qvel, _ = model.tree_state(traj, tt)
        e = np.empty(len(tt))
        for k in range(len(tt)):
            d.qpos[:], d.qvel[:] = qpos[k], qvel[k]
            mujoco.mj_forward(m, d)
            mujoco.mj_energyPos(m, d)
            mujoco.mj_energyVel(m, d)
            e[k] = d.energy.sum()
        return e

    h = 1e-4
    de = (energy(t + h) - energy(t - h)) / (2 * h)
    x, xd, _ = traj(t)
    power = np.einsum("ni,nij,nj->n", forces, rn.jacobian(model.g, x), xd)
    np.testing.assert_allclose(power, de, rtol=0, atol=1e-5 * np.abs(power).max())
