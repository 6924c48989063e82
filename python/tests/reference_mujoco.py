"""An independent inverse-dynamics oracle: the table as a MuJoCo open tree closed by loops.

Built only from the table TOML and the NumPy kinematics of ``reference_numpy`` (never from
the Rust code):

* the platform on a free joint;
* each straight leg: barrel on a two-hinge U joint at its base joint (hinge 1 = ``u_axis``,
  base-fixed; hinge 2 = normalize(s x u_axis), leg-fixed), rod on a slide joint in it;
* each bell crank: crank on a hinge about its axis; crank rod on a two-hinge U joint at the
  rod pin (hinge 1 = crank axis, crank-fixed; hinge 2 = normalize(u x crank axis),
  rod-fixed); cylinder barrel on a hinge at its base pivot (axis parallel to the crank
  axis), piston on a slide joint in it;
* loops closed at the straight legs' and crank rods' platform joints and at the crank
  cylinder pins: three point-coincidence rows each, Jacobians from ``mj_jac`` (the planar
  crank-cylinder loops make one row each identically zero).

Every body is modelled at a reference configuration (cranks at theta = 0, everything else
at home, base-aligned body axes) so the joint coordinates are zero there. At a state, the
tree's joint positions come from the NumPy IK of every body, their rates and accelerations
from 5-point finite differences in time; MuJoCo gives ``M qdd + c`` (``mj_inverse``), and
the actuator forces solve ``M qdd + c = Jc^T lambda + B f`` in least squares. A positive
force pushes the slide's two bodies apart, i.e. extends the actuator.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

import reference_numpy as rn


def _fmt(v) -> str:
    return " ".join(f"{float(c):.17g}" for c in np.ravel(v))


def _axisymmetric(axis: np.ndarray, axial: float, transverse: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    return transverse * (np.eye(3) - np.outer(a, a)) + axial * np.outer(a, a)


def _full(i: np.ndarray) -> str:
    # MuJoCo's fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz.
    return _fmt([i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def u_joint_angles(s0: np.ndarray, h1: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hinge angles (q1 about h1, then q2 about h2 = normalize(s0 x h1)) that turn the link
    direction s0 into s (all in the frame hinge 1 is fixed in); s has a leading N."""
    w = _unit(s0 - h1 * (s0 @ h1))
    v = np.cross(h1, w)
    phi0 = np.arctan2(s0 @ h1, s0 @ w)
    sp = s - (s @ h1)[..., None] * h1
    q1 = np.arctan2(sp @ v, sp @ w)
    phi = np.arctan2(s @ h1, np.linalg.norm(sp, axis=-1))
    return q1, phi - phi0


def _rot_about(axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices about a fixed unit axis."""
    k = np.array(
        [[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]], dtype=float
    )
    c, s = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (w, x, y, z) of (N, 3, 3) rotation matrices."""
    out = np.empty((r.shape[0], 4))
    for i, m in enumerate(r):
        mujoco.mju_mat2Quat(out[i], m.ravel())
    return out


@dataclass
class _Loop:
    body_a: int
    body_b: int
    point: str  # which world point of the NumPy IK closes it


class MujocoTable:
    """The MuJoCo model of one table TOML and the least-squares actuator-force solve."""

    def __init__(self, toml_text: str, payload=None):
        """``payload``: None or (mass, com (3,), inertia (3, 3)) in the platform frame,
        welded to the platform as a child body without a joint."""
        g = rn.Geometry.from_toml_str(toml_text)
        self.g = g
        raw = g.raw
        home = g.home
        home_legs = rn.legs(g, home[None, :])
        self.home_legs = home_legs
        plat = raw["platform"]
        grav = raw.get("gravity", [0.0, 0.0, -9.80665])
        q_home = _quat(home_legs.rotation)[0]
        parts = [
            '<mujoco model="shaketable">',
            '<compiler angle="radian" autolimits="true" inertiafromgeom="false"/>',
            f'<option gravity="{_fmt(grav)}" timestep="0.001" jacobian="dense">',
            '<flag contact="disable" constraint="disable"/></option>',
            "<worldbody>",
        ]
        # Platform: free, body frame = platform frame B at home.
        ip = np.array(plat["inertia"], dtype=float)
        parts.append(
            f'<body name="platform" pos="{_fmt(home[:3])}" quat="{_fmt(q_home)}"><freejoint name="platform"/>'
            f'<inertial pos="0 0 0" mass="{plat["mass"]}" fullinertia="{_full(ip)}"/>'
        )
        if payload is not None:
            pm, pc, pi = payload
            parts.append(
                f'<body name="payload" pos="{_fmt(pc)}"><inertial pos="0 0 0" mass="{pm}" '
                f'fullinertia="{_full(np.asarray(pi, dtype=float))}"/></body>'
            )
        parts.append("</body>")
        self.s0, self.d0 = [], []
        for i, leg in enumerate(raw["straight"]):
            s0 = home_legs.s_dir[0, i]
            d0 = home_legs.lengths[0, i]
            u = g.u_axis[i]
            h2 = _unit(np.cross(s0, u))
            br, rd = leg["barrel"], leg["rod"]
            parts.append(
                f'<body name="S{i}_barrel" pos="{_fmt(g.a[i])}">'
                f'<joint name="S{i}_u1" type="hinge" axis="{_fmt(u)}"/>'
                f'<joint name="S{i}_u2" type="hinge" axis="{_fmt(h2)}"/>'
                f'<inertial pos="{_fmt(br["com"] * s0)}" mass="{br["mass"]}" '
                f'fullinertia="{_full(_axisymmetric(s0, br["inertia_axial"], br["inertia_transverse"]))}"/>'
                f'<body name="S{i}_rod"><joint name="S{i}_slide" type="slide" axis="{_fmt(s0)}"/>'
                f'<inertial pos="{_fmt((d0 - rd["com"]) * s0)}" mass="{rd["mass"]}" '
                f'fullinertia="{_full(_axisymmetric(s0, rd["inertia_axial"], rd["inertia_transverse"]))}"/>'
                "</body></body>"
            )
            self.s0.append(s0)
            self.d0.append(d0)
        self.r0, self.t0, self.l0 = [], [], []
        for j, leg in enumerate(raw["bell_crank"]):
            n = g.n[j]
            th_h = home_legs.theta[0, j]
            # Crank rod direction at home, seen in the crank frame at theta = 0.
            r0 = _rot_about(n, np.array([-th_h]))[0] @ home_legs.rod_dir[0, j]
            h2 = _unit(np.cross(r0, n))
            t0 = _unit(g.c1[j] - g.c0[j])
            l0 = float(np.linalg.norm(g.c1[j] - g.c0[j]))
            cr, rod, ba, pi = leg["crank"], leg["crank_rod"], leg["barrel"], leg["piston"]
            parts.append(
                f'<body name="T{j}_crank" pos="{_fmt(g.pivot[j])}">'
                f'<joint name="T{j}_crank" type="hinge" axis="{_fmt(n)}"/>'
                f'<inertial pos="{_fmt(np.array(cr["com"]) - g.pivot[j])}" mass="{cr["mass"]}" '
                f'fullinertia="{_full(np.array(cr["inertia"], dtype=float))}"/>'
                f'<body name="T{j}_rod" pos="{_fmt(g.c2[j] - g.pivot[j])}">'
                f'<joint name="T{j}_u1" type="hinge" axis="{_fmt(n)}"/>'
                f'<joint name="T{j}_u2" type="hinge" axis="{_fmt(h2)}"/>'
                f'<inertial pos="{_fmt(rod["com"] * r0)}" mass="{rod["mass"]}" '
                f'fullinertia="{_full(_axisymmetric(r0, rod["inertia_axial"], rod["inertia_transverse"]))}"/>'
                "</body></body>"
                f'<body name="T{j}_barrel" pos="{_fmt(g.c0[j])}">'
                f'<joint name="T{j}_cyl" type="hinge" axis="{_fmt(n)}"/>'
                f'<inertial pos="{_fmt(ba["com"] * t0)}" mass="{ba["mass"]}" '
                f'fullinertia="{_full(_axisymmetric(t0, ba["inertia_axial"], ba["inertia_transverse"]))}"/>'
                f'<body name="T{j}_piston"><joint name="T{j}_slide" type="slide" axis="{_fmt(t0)}"/>'
                f'<inertial pos="{_fmt((l0 - pi["com"]) * t0)}" mass="{pi["mass"]}" '
                f'fullinertia="{_full(_axisymmetric(t0, pi["inertia_axial"], pi["inertia_transverse"]))}"/>'
                "</body></body>"
            )
            self.r0.append(r0)
            self.t0.append(t0)
            self.l0.append(l0)
        parts.append("</worldbody></mujoco>")
        self.xml = "".join(parts)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.nv = m.nv
        self.body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        self.qadr = {m.joint(k).name: int(m.jnt_qposadr[k]) for k in range(m.njnt)}
        self.vadr = {m.joint(k).name: int(m.jnt_dofadr[k]) for k in range(m.njnt)}
        self.slides = [self.vadr[f"S{i}_slide"] for i in range(3)] + [
            self.vadr[f"T{j}_slide"] for j in range(3)
        ]
        self.loops = (
            [_Loop(self.body(f"S{i}_rod"), self.body("platform"), f"s{i}") for i in range(3)]
            + [_Loop(self.body(f"T{j}_rod"), self.body("platform"), f"t{j}") for j in range(3)]
            + [_Loop(self.body(f"T{j}_piston"), self.body(f"T{j}_crank"), f"c{j}") for j in range(3)]
        )

    # -- joint coordinates of the tree from the NumPy IK -------------------------------

    def joint_coordinates(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every hinge and slide coordinate of the tree at (N, 6) poses."""
        g = self.g
        lg = rn.legs(g, x)
        q: dict[str, np.ndarray] = {}
        for i in range(3):
            q1, q2 = u_joint_angles(self.s0[i], g.u_axis[i], lg.s_dir[:, i])
            q[f"S{i}_u1"], q[f"S{i}_u2"] = q1, q2
            q[f"S{i}_slide"] = lg.lengths[:, i] - self.d0[i]
        for j in range(3):
            n = g.n[j]
            th = lg.theta[:, j]
            q[f"T{j}_crank"] = th
            # Rod direction in the crank frame: turn back by theta.
            local = np.einsum("nij,nj->ni", _rot_about(n, -th), lg.rod_dir[:, j])
            q1, q2 = u_joint_angles(self.r0[j], n, local)
            q[f"T{j}_u1"], q[f"T{j}_u2"] = q1, q2
            t = lg.t_dir[:, j]
            t0 = self.t0[j]
            q[f"T{j}_cyl"] = np.arctan2(np.cross(t0, t) @ n, t @ t0)
            q[f"T{j}_slide"] = lg.lengths[:, 3 + j] - self.l0[j]
        return q

    def loop_points(self, x: np.ndarray) -> dict[str, np.ndarray]:
        lg = rn.legs(self.g, x)
        pts = {}
        for i in range(3):
            pts[f"s{i}"] = lg.s_joint[:, i]
            pts[f"t{i}"] = lg.t_joint[:, i]
            pts[f"c{i}"] = lg.c1[:, i]
        return pts

    # -- a trajectory's tree state -----------------------------------------------------

    def tree_state(self, traj, t: np.ndarray, h: float = 1e-3):
        """qpos, qvel, qacc (N, nq / nv) along ``traj(t) -> (x, xd, xdd)`` (arrays (N, 6)):
        hinge and slide rates by 5-point central differences of the IK in time; the
        platform's twist from the pose rates (eq. 9) with its angular acceleration also by
        differences."""
        m = self.model
        n = len(t)
        offsets = np.array([-2, -1, 0, 1, 2]) * h
        w1 = np.array([1, -8, 0, 8, -1]) / (12 * h)
        w2 = np.array([-1, 16, -30, 16, -1]) / (12 * h * h)
        stencil = [self.joint_coordinates(traj(t + o)[0]) for o in offsets]
        x, xd, xdd = traj(t)
        qpos = np.zeros((n, m.nq))
        qvel = np.zeros((n, m.nv))
        qacc = np.zeros((n, m.nv))
        centre = stencil[2]
        for name, val in centre.items():
            qpos[:, self.qadr[name]] = val
            vals = np.stack([s[name] for s in stencil])
            qvel[:, self.vadr[name]] = w1 @ vals
            qacc[:, self.vadr[name]] = w2 @ vals
        # Platform: free joint, qpos = [p, quat], qvel = [v (world), w (body)].
        r = rn.rotation(x[:, 3:])
        qa, va = self.qadr["platform"], self.vadr["platform"]
        qpos[:, qa : qa + 3] = x[:, :3]
        qpos[:, qa + 3 : qa + 7] = _quat(r)

        def omega_body(tt):
            xx, xxd, _ = traj(tt)
            w = np.einsum("nij,nj->ni", rn.angular_rate_matrix(xx[:, 3:]), xxd[:, 3:])
            return np.einsum("nji,nj->ni", rn.rotation(xx[:, 3:]), w)

        qvel[:, va : va + 3] = xd[:, :3]
        qvel[:, va + 3 : va + 6] = omega_body(t)
        qacc[:, va : va + 3] = xdd[:, :3]
        qacc[:, va + 3 : va + 6] = np.tensordot(w1, np.stack([omega_body(t + o) for o in offsets]), 1)
        return qpos, qvel, qacc

    # -- the solve -----------------------------------------------------------------------

    def constraint_jacobian(self, points: dict[str, np.ndarray], k: int) -> np.ndarray:
        """(27, nv) rows of the nine point loops at state k (after mj_inverse)."""
        m, d = self.model, self.data
        rows = []
        ja, jb = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        for lp in self.loops:
            p = points[lp.point][k]
            mujoco.mj_jac(m, d, ja, None, p, lp.body_a)
            mujoco.mj_jac(m, d, jb, None, p, lp.body_b)
            rows.append(ja - jb)
        return np.vstack(rows)

    def actuator_forces(self, traj, t: np.ndarray, check: bool = True):
        """Actuator forces (N, 6) along ``traj`` at times ``t``, and the loop residuals
        (position, velocity, acceleration) as a consistency check of the tree state."""
        m, d = self.model, self.data
        x = traj(t)[0]
        qpos, qvel, qacc = self.tree_state(traj, t)
        points = self.loop_points(x)
        forces = np.zeros((len(t), 6))
        resid = np.zeros(3)
        b = np.zeros((m.nv, 6))
        for c, dof in enumerate(self.slides):
            b[dof, c] = 1.0
        jdot = np.zeros((3, m.nv))
        for k in range(len(t)):
            d.qpos[:] = qpos[k]
            d.qvel[:] = qvel[k]
            d.qacc[:] = qacc[k]
            mujoco.mj_inverse(m, d)
            tau = d.qfrc_inverse.copy()
            jc = self.constraint_jacobian(points, k)
            a = np.hstack([jc.T, b])
            sol, *_ = np.linalg.lstsq(a, tau, rcond=1e-10)
            forces[k] = sol[-6:]
            if check:
                # Loop closure of MuJoCo's own forward kinematics of the tree state.
                perr = 0.0
                for lp in self.loops:
                    pa = self._point_on(lp.body_a, lp.point, points, k)
                    pb = self._point_on(lp.body_b, lp.point, points, k)
                    perr = max(perr, float(np.abs(pa - pb).max()))
                acc = jc @ qacc[k]
                for li, lp in enumerate(self.loops):
                    p = points[lp.point][k]
                    ja = np.zeros((3, m.nv))
                    jb = np.zeros((3, m.nv))
                    mujoco.mj_jacDot(m, d, ja, None, p, lp.body_a)
                    mujoco.mj_jacDot(m, d, jb, None, p, lp.body_b)
                    jdot[:] = ja - jb
                    acc[3 * li : 3 * li + 3] += jdot @ qvel[k]
                resid = np.maximum(
                    resid,
                    [perr, float(np.abs(jc @ qvel[k]).max()), float(np.abs(acc).max())],
                )
        return forces, resid

    def _point_on(self, body: int, key: str, points, k) -> np.ndarray:
        """Where MuJoCo's kinematics puts the body-fixed point that coincides with the loop
        point at the reference configuration."""
        d = self.data
        local = self._local_points()[(body, key)]
        return d.xpos[body] + d.xmat[body].reshape(3, 3) @ local

    def _local_points(self):
        if hasattr(self, "_lp"):
            return self._lp
        g = self.g
        lp = {}
        for i in range(3):
            lp[(self.body(f"S{i}_rod"), f"s{i}")] = self.d0[i] * self.s0[i]
            lp[(self.body("platform"), f"s{i}")] = g.b[i]
            lp[(self.body(f"T{i}_rod"), f"t{i}")] = g.rod[i] * self.r0[i]
            lp[(self.body("platform"), f"t{i}")] = g.d[i]
            lp[(self.body(f"T{i}_piston"), f"c{i}")] = self.l0[i] * self.t0[i]
            lp[(self.body(f"T{i}_crank"), f"c{i}")] = g.c1[i] - g.pivot[i]
        self._lp = lp
        return lp


def sine_trajectory(home: np.ndarray, amplitude, frequency, phase):
    """x(t) = home + A sin(2 pi f t + phi) per coordinate, with exact rates and accelerations."""
    a = np.asarray(amplitude, dtype=float)
    w = 2 * np.pi * np.asarray(frequency, dtype=float)
    ph = np.asarray(phase, dtype=float)

    def traj(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
        arg = w * t + ph
        return home + a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)

    return traj


#: The 6-DOF sine of the cross-check: every coordinate moves, at different frequencies.
SINE_AMPLITUDE = [0.08, 0.06, 0.15, np.radians(2.0), np.radians(1.5), np.radians(4.0)]
SINE_FREQUENCY = [0.7, 1.1, 0.9, 1.3, 0.6, 1.0]
SINE_PHASE = [0.0, 0.5, 1.0, 1.5, 2.0, 2.5]
