"""A small vectorised NumPy implementation of the paper's kinematics (eq. 3-7, 9-17).

Written from Jeon et al. and the table TOML alone, as the independent oracle the Rust IK and
Jacobian are checked against, and as the "vectorised NumPy" contender of
``benchmarks/bench_batch.py``: every function takes ``(N, 6)`` poses and loops over the six
legs only, never over poses.

Conventions: pose ``x = [x, y, z, roll a, pitch b, yaw g]`` of the platform centre of mass P
in the base frame, ``R = Rz(g) Ry(b) Rx(a)`` (eq. 3); actuators S1, S2, S3, T1, T2, T3.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

REFERENCE_TOML = Path(__file__).resolve().parents[2] / "configs" / "reference-table.toml"


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass
class Geometry:
    """The table TOML's geometry as arrays (base-frame points in A, platform points in B)."""

    home: np.ndarray  # (6,)
    a: np.ndarray  # (3, 3) straight base U joint centres
    u_axis: np.ndarray  # (3, 3) straight U hinge-1 axes
    b: np.ndarray  # (3, 3) straight platform joints, frame B
    s_min: np.ndarray
    s_max: np.ndarray
    pivot: np.ndarray  # (3, 3) crank pivots
    n: np.ndarray  # (3, 3) crank axes (unit)
    c1: np.ndarray  # (3, 3) cylinder pins at theta = 0
    c2: np.ndarray  # (3, 3) rod pins at theta = 0
    c0: np.ndarray  # (3, 3) cylinder base pivots
    d: np.ndarray  # (3, 3) crank-rod platform joints, frame B
    rod: np.ndarray  # (3,) crank rod lengths L
    branch: np.ndarray  # (3,) +1 or -1
    th_min: np.ndarray
    th_max: np.ndarray
    t_min: np.ndarray
    t_max: np.ndarray
    raw: dict

    @classmethod
    def from_toml(cls, path: str | Path = REFERENCE_TOML) -> "Geometry":
        with open(path, "rb") as f:
            raw = tomllib.load(f)
        return cls.from_dict(raw)

    @classmethod
    def from_toml_str(cls, text: str) -> "Geometry":
        return cls.from_dict(tomllib.loads(text))

    @classmethod
    def from_dict(cls, raw: dict) -> "Geometry":
        s, t = raw["straight"], raw["bell_crank"]
        arr = lambda legs, key: np.array([leg[key] for leg in legs], dtype=float)  # noqa: E731
        return cls(
            home=np.array(raw["platform"]["home"], dtype=float),
            a=arr(s, "base_joint"),
            u_axis=_unit(arr(s, "u_axis")),
            b=arr(s, "platform_joint"),
            s_min=arr(s, "length_min"),
            s_max=arr(s, "length_max"),
            pivot=arr(t, "crank_pivot"),
            n=_unit(arr(t, "crank_axis")),
            c1=arr(t, "cylinder_pin"),
            c2=arr(t, "rod_pin"),
            c0=arr(t, "cylinder_base"),
            d=arr(t, "platform_joint"),
            rod=arr(t, "rod_length"),
            branch=np.array([1.0 if leg.get("branch", "plus") == "plus" else -1.0 for leg in t]),
            th_min=arr(t, "theta_min"),
            th_max=arr(t, "theta_max"),
            t_min=arr(t, "length_min"),
            t_max=arr(t, "length_max"),
            raw=raw,
        )


def rotation(angles: np.ndarray) -> np.ndarray:
    """Eq. 3: R = Rz(g) Ry(b) Rx(a) for (N, 3) angles -> (N, 3, 3)."""
    a, b, g = angles[..., 0], angles[..., 1], angles[..., 2]
    ca, sa, cb, sb, cg, sg = np.cos(a), np.sin(a), np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    r = np.empty(angles.shape[:-1] + (3, 3))
    r[..., 0, 0] = cg * cb
    r[..., 0, 1] = cg * sb * sa - sg * ca
    r[..., 0, 2] = cg * sb * ca + sg * sa
    r[..., 1, 0] = sg * cb
    r[..., 1, 1] = sg * sb * sa + cg * ca
    r[..., 1, 2] = sg * sb * ca - cg * sa
    r[..., 2, 0] = -sb
    r[..., 2, 1] = cb * sa
    r[..., 2, 2] = cb * ca
    return r


def angular_rate_matrix(angles: np.ndarray) -> np.ndarray:
    """Lower-right block of eq. 9's J_m: w = E [a', b', g'], columns Rz Ry x, Rz y, z."""
    b, g = angles[..., 1], angles[..., 2]
    cb, sb, cg, sg = np.cos(b), np.sin(b), np.cos(g), np.sin(g)
    e = np.zeros(angles.shape[:-1] + (3, 3))
    e[..., 0, 0] = cg * cb
    e[..., 1, 0] = sg * cb
    e[..., 2, 0] = -sb
    e[..., 0, 1] = -sg
    e[..., 1, 1] = cg
    e[..., 2, 2] = 1.0
    return e


def rotate_about(axis: np.ndarray, v: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rodrigues: v turned by theta about the unit axis (broadcasting over leading dims)."""
    c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
    return v * c + np.cross(axis, v) * s + axis * (np.sum(axis * v, axis=-1, keepdims=True)) * (1 - c)


@dataclass
class Legs:
    """Geometry of all legs at N poses (every array has a leading N)."""

    rotation: np.ndarray  # (N, 3, 3)
    lengths: np.ndarray  # (N, 6)
    theta: np.ndarray  # (N, 3) crank angles
    s_dir: np.ndarray  # (N, 3, 3) straight unit directions a -> b
    s_arm: np.ndarray  # (N, 3, 3) R b_B
    s_joint: np.ndarray  # (N, 3, 3) b in A
    t_dir: np.ndarray  # (N, 3, 3) cylinder unit directions c0 -> c1
    rod_dir: np.ndarray  # (N, 3, 3) crank-rod unit directions c2 -> d
    t_arm: np.ndarray  # (N, 3, 3) R d_B
    t_joint: np.ndarray  # (N, 3, 3) d in A
    c1: np.ndarray  # (N, 3, 3) cylinder pins at theta
    c2: np.ndarray  # (N, 3, 3) rod pins at theta
    feasible: np.ndarray  # (N,) bool: rods reach, strokes and crank angles in range


def legs(g: Geometry, x: np.ndarray) -> Legs:
    """Eq. 4-7 for (N, 6) poses."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    r = rotation(x[:, 3:])
    p = x[:, None, :3]
    # Eq. 4-5: straight actuators.
    s_arm = np.einsum("nij,kj->nki", r, g.b)
    s_joint = p + s_arm
    v = s_joint - g.a
    ds = np.linalg.norm(v, axis=-1)
    s_dir = v / ds[..., None]
    # Eq. 6: |c2(theta) - d| = L with c2(theta) = pivot + par + e1 cos + e2 sin.
    t_arm = np.einsum("nij,kj->nki", r, g.d)
    t_joint = p + t_arm
    r2 = g.c2 - g.pivot
    par = g.n * np.sum(g.n * r2, axis=-1, keepdims=True)
    e1 = r2 - par
    e2 = np.cross(g.n, e1)
    w = g.pivot + par - t_joint
    a_ = 2 * np.sum(w * e1, axis=-1)
    b_ = 2 * np.sum(w * e2, axis=-1)
    c_ = g.rod**2 - np.sum(w * w, axis=-1) - np.sum(e1 * e1, axis=-1)
    ratio = c_ / np.hypot(a_, b_)
    reach = np.abs(ratio) <= 1.0
    theta = np.arctan2(b_, a_) + g.branch * np.arccos(np.clip(ratio, -1.0, 1.0))
    theta = np.where(theta > np.pi, theta - 2 * np.pi, theta)
    theta = np.where(theta <= -np.pi, theta + 2 * np.pi, theta)
    c2 = g.pivot + rotate_about(g.n, r2, theta)
    c1 = g.pivot + rotate_about(g.n, g.c1 - g.pivot, theta)
    # Eq. 7: bell-crank cylinder lengths.
    vt = c1 - g.c0
    dt = np.linalg.norm(vt, axis=-1)
    lengths = np.concatenate([ds, dt], axis=1)
    feasible = (
        reach.all(axis=1)
        & ((ds >= g.s_min) & (ds <= g.s_max)).all(axis=1)
        & ((theta >= g.th_min) & (theta <= g.th_max)).all(axis=1)
        & ((dt >= g.t_min) & (dt <= g.t_max)).all(axis=1)
    )
    return Legs(
        rotation=r,
        lengths=lengths,
        theta=theta,
        s_dir=s_dir,
        s_arm=s_arm,
        s_joint=s_joint,
        t_dir=vt / dt[..., None],
        rod_dir=(t_joint - c2) / g.rod[:, None],
        t_arm=t_arm,
        t_joint=t_joint,
        c1=c1,
        c2=c2,
        feasible=feasible,
    )


def ik(g: Geometry, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Actuator lengths (N, 6), NaN where infeasible, and the feasibility mask."""
    lg = legs(g, x)
    out = np.where(lg.feasible[:, None], lg.lengths, np.nan)
    return out, lg.feasible


def jacobian_twist(g: Geometry, lg: Legs) -> np.ndarray:
    """(N, 6, 6): actuator rates from the twist [v_P; w] (eq. 10 and 14-15)."""
    n = lg.lengths.shape[0]
    j = np.empty((n, 6, 6))
    # Eq. 10: d' = s . v + (b x s) . w.
    j[:, :3, :3] = lg.s_dir
    j[:, :3, 3:] = np.cross(lg.s_arm, lg.s_dir)
    # Eq. 13-14: the rod constraint gives theta' = u . (v + w x arm) / (u . (n x r2)); eq. 12
    # and 15: the cylinder rate is t . (n x r1) theta'.
    tan2 = np.cross(g.n, lg.c2 - g.pivot)
    tan1 = np.cross(g.n, lg.c1 - g.pivot)
    scale = np.sum(lg.t_dir * tan1, axis=-1) / np.sum(lg.rod_dir * tan2, axis=-1)
    j[:, 3:, :3] = lg.rod_dir * scale[..., None]
    j[:, 3:, 3:] = np.cross(lg.t_arm, lg.rod_dir) * scale[..., None]
    return j


def jacobian(g: Geometry, x: np.ndarray, frame: str = "pose") -> np.ndarray:
    """The paper's J = J_twist J_m (eq. 9, 17) for (N, 6) poses, or J_twist."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    lg = legs(g, x)
    jt = jacobian_twist(g, lg)
    if frame == "twist":
        return jt
    out = jt.copy()
    out[:, :, 3:] = jt[:, :, 3:] @ angular_rate_matrix(x[:, 3:])
    return out


def condition_number(g: Geometry, x: np.ndarray) -> np.ndarray:
    """Eq. 18 in the 2-norm."""
    return np.linalg.cond(jacobian(g, x))
