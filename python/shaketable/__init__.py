"""Offline analysis of the 6-DOF bell-crank shaking table.

The same Rust kernels the controller runs (``shaketable-kinematics``,
``shaketable-dynamics``), called over NumPy arrays. Pose coordinates are
``[x, y, z, roll, pitch, yaw]`` of the platform centre of mass P in the base
frame (m, rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)``); every per-actuator array is
in the order ``S1, S2, S3, T1, T2, T3``.

Every kernel takes one row, shape ``(6,)``, and returns its result or raises a
:class:`ShakeTableError`; or a batch, shape ``(N, 6)``, and returns
``(values, status)``: rows that fail hold NaN and a non-zero :class:`Status`.
"""

from __future__ import annotations

import enum

from shaketable._shaketable import (
    STATUS_CODES as _STATUS_CODES,
    GeometryError,
    NotConverged,
    Payload,
    ShakeTableError,
    SingularPose,
    Study,
    Table,
    UnreachablePose,
    __version__,
    frf_h1,
)

__all__ = [
    "ACTUATORS",
    "GeometryError",
    "NotConverged",
    "Payload",
    "ShakeTableError",
    "SingularPose",
    "Status",
    "Study",
    "Table",
    "UnreachablePose",
    "__version__",
    "frf_h1",
]

#: Actuator names in array order.
ACTUATORS = ("S1", "S2", "S3", "T1", "T2", "T3")


class Status(enum.IntEnum):
    """Status code of one row of a batch result (``0`` is success)."""

    OK = _STATUS_CODES["OK"]
    """The row was computed."""
    STROKE = _STATUS_CODES["STROKE"]
    """An actuator length left its stroke range."""
    CRANK_ANGLE = _STATUS_CODES["CRANK_ANGLE"]
    """A bell crank's angle left its range."""
    ROD_REACH = _STATUS_CODES["ROD_REACH"]
    """A crank rod cannot reach its platform joint from any crank angle."""
    DEGENERATE = _STATUS_CODES["DEGENERATE"]
    """Two joint centres coincide, so a leg direction is undefined."""
    NON_FINITE = _STATUS_CODES["NON_FINITE"]
    """An input of the row is NaN or infinite."""
    NOT_CONVERGED = _STATUS_CODES["NOT_CONVERGED"]
    """Forward kinematics stopped without meeting its tolerance."""
    SINGULAR = _STATUS_CODES["SINGULAR"]
    """The mechanism is singular at the row's state (dead centre, locked joint)."""
