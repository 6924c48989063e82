"""The Rust extension module behind :mod:`shaketable` (the user docstrings live here).

Conventions shared by every function:

* A pose ``x`` is ``[x, y, z, roll, pitch, yaw]`` of the platform centre of mass P in the
  base frame, m and rad, ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (paper eq. 3). ``xd``, ``xdd``
  are its first and second time derivatives, coordinate by coordinate.
* Every per-actuator array is in the order ``S1, S2, S3, T1, T2, T3`` (index 0..5).
* An argument is one row, shape ``(6,)``, or a batch, shape ``(N, 6)``, of float64, C- or
  F-ordered. NumPy arrays of another dtype raise ``TypeError``; other sequences are
  converted with ``numpy.asarray(..., dtype=float64)``; a wrong shape raises ``ValueError``.
  A batch of more than 4 194 304 rows (2**22) raises ``MemoryError`` from its shape, before
  anything is copied or allocated (split it). Each message names the argument, its value
  and the limit.
* One row returns its result or raises a :class:`ShakeTableError`. A batch returns
  ``(values, status)``: ``values`` has NaN in the rows that failed, ``status`` is an int32
  array of :class:`shaketable.Status` codes (0 = OK). Batches release the GIL and run in
  parallel (rayon, one thread per core; ``RAYON_NUM_THREADS`` sets the count).
"""

from os import PathLike
from typing import Literal, final

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "GeometryError",
    "NotConverged",
    "Payload",
    "STATUS_CODES",
    "ShakeTableError",
    "SingularPose",
    "Study",
    "Table",
    "UnreachablePose",
    "__version__",
    "frf_h1",
]
__version__: str

#: Batch status names and codes; :class:`shaketable.Status` mirrors them.
STATUS_CODES: dict[str, int]

_Array = NDArray[np.float64]
_Status = NDArray[np.int32]

class ShakeTableError(Exception):
    """Root of every error the shaketable kernels raise."""

class UnreachablePose(ShakeTableError):
    """The table cannot attain a pose.

    Attributes:
        actuator: the first actuator, ``"S1"`` .. ``"T3"``, that cannot.
        margin: how far outside its limit it is, m (stroke, rod reach) or rad (crank angle);
            NaN for a degenerate pose.
        kind: ``"stroke"``, ``"crank_angle"``, ``"rod_reach"``, ``"degenerate"`` or
            ``"non_finite"``.
    """

    actuator: str
    margin: float
    kind: str

class GeometryError(ShakeTableError):
    """A table file that cannot be used.

    Attributes:
        field: dotted path of the offending field (``bell_crank[2].rod_length``), or ``""``
            when the file did not parse.
    """

    field: str

class NotConverged(ShakeTableError):
    """Forward kinematics stopped without meeting its tolerance.

    Attributes:
        iterations: Newton steps taken.
        residual: final max |IK(x) - lengths|, m (NaN when the Jacobian became singular).
    """

    iterations: int
    residual: float

class SingularPose(ShakeTableError):
    """The mechanism is singular at the state (crank dead centre, locked U joint, dependent
    leg lines), so the quantity asked for is not determined.

    Attributes:
        actuator: the leg to blame, or ``None`` for a platform singularity.
    """

    actuator: str | None

@final
class Payload:
    """A rigid payload bolted to the platform.

    Args:
        mass: kg (>= 0).
        com: centre of mass in the platform frame, relative to P, m.
        inertia: 3x3 inertia about its own centre of mass in platform axes, kg m^2.
    """

    def __new__(
        cls, mass: float, com: ArrayLike | None = None, inertia: ArrayLike | None = None
    ) -> Payload: ...
    @staticmethod
    def point_mass(mass: float, com: ArrayLike) -> Payload:
        """A point mass at ``com`` (platform frame, relative to P)."""
    @staticmethod
    def solid_box(mass: float, size: ArrayLike, com: ArrayLike | None = None) -> Payload:
        """A solid box with edge lengths ``size`` along the platform axes, centred at ``com``."""
    @property
    def mass(self) -> float: ...
    @property
    def com(self) -> _Array: ...
    @property
    def inertia(self) -> _Array: ...

@final
class Table:
    """The table model: geometry, joint limits and the inertia of all 19 bodies.

    Immutable and picklable (a table pickles as its TOML text), so ``multiprocessing``,
    Dask and Ray can fan work out over copies.
    """

    @staticmethod
    def reference() -> Table:
        """The reference table shipped with the project (``configs/reference-table.toml``)."""
    @staticmethod
    def from_toml(path: str | PathLike[str]) -> Table:
        """Reads and validates a table TOML file.

        Raises:
            GeometryError: the file cannot be read, parsed or validated; ``.field`` names
                the field.
        """
    @staticmethod
    def from_toml_str(text: str) -> Table:
        """Parses and validates table TOML text (see :meth:`from_toml`)."""
    def to_toml(self) -> str:
        """The table as TOML text; ``Table.from_toml_str(t.to_toml()) == t``."""
    @property
    def name(self) -> str:
        """The table's name from its file."""
    @property
    def home(self) -> _Array:
        """Home pose, shape (6,)."""
    @property
    def actuators(self) -> list[str]:
        """Actuator names in array order: ``["S1", "S2", "S3", "T1", "T2", "T3"]``."""
    def __eq__(self, other: object, /) -> bool: ...
    def ik(self, x: ArrayLike) -> _Array | tuple[_Array, _Status]:
        """Inverse kinematics (eq. 4-7): the actuator lengths between joint centres, m.

        Straight lengths from eq. 5, the crank angle from the rod constraint (eq. 6), the
        bell-crank cylinder lengths from eq. 7; stroke and crank-angle limits applied
        (joint tilt and collisions are the workspace's business, see
        :meth:`workspace_reach`).

        Args:
            x: pose (6,) or poses (N, 6).

        Returns:
            lengths (6,); or ``(lengths (N, 6), status (N,))`` with status
            ``STROKE``, ``CRANK_ANGLE``, ``ROD_REACH``, ``DEGENERATE`` or ``NON_FINITE``
            for rows that fail.

        Raises:
            UnreachablePose: (one pose) an actuator cannot attain it.
            ValueError: (one pose) ``x`` is not finite.
        """
    def crank_angles(self, x: ArrayLike) -> _Array | tuple[_Array, _Status]:
        """Crank angles of T1..T3, rad, shape (3,) or ``((N, 3), status)``; as :meth:`ik`."""
    def jacobian(
        self, x: ArrayLike, frame: Literal["pose", "twist"] = "pose"
    ) -> _Array | tuple[_Array, _Status]:
        """The Jacobian at pose(s) ``x``, shape (6, 6) or ``((N, 6, 6), status)``.

        Args:
            x: pose (6,) or poses (N, 6).
            frame: ``"pose"`` (default) for the paper's J (eq. 17): actuator rates from pose
                coordinate rates, ``l' = J x'``. ``"twist"`` for J_twist: actuator rates from
                the platform twist ``[v_P; w]`` (both in the base frame), with
                ``J = J_twist J_m`` (eq. 9).

        Raises:
            UnreachablePose: (one pose) as :meth:`ik`.
            ValueError: ``frame`` is neither, or ``x`` has a bad shape.
        """
    def condition_number(self, x: ArrayLike) -> float | tuple[_Array, _Status]:
        """Condition number ``lambda = ||J|| ||J^-1||`` (2-norm, eq. 18) of the paper's J, SI
        units; a float, or ``((N,), status)``. Infinite at a singular pose."""
    def fk(
        self,
        lengths: ArrayLike,
        guess: ArrayLike | None = None,
        *,
        tolerance: float = 1e-12,
        max_iterations: int = 30,
    ) -> _Array | tuple[_Array, _Status]:
        """Forward kinematics: the pose whose actuator lengths are ``lengths``.

        Newton-Raphson on the analytic Jacobian with backtracking, from ``guess``.

        Args:
            lengths: (6,) or (N, 6) actuator lengths, m.
            guess: starting pose, (6,) for every row or (N, 6) one per row; home when None.
            tolerance: converged when max |IK(x) - lengths| <= tolerance, m.
            max_iterations: Newton steps allowed, 1 to 1000 (``ValueError`` otherwise).

        Returns:
            pose (6,); or ``(poses (N, 6), status (N,))`` with ``NOT_CONVERGED``,
            ``SINGULAR``, ``NON_FINITE`` or an IK code for rows that fail.

        Raises:
            NotConverged: (one row) with ``.iterations`` and ``.residual``.
            UnreachablePose: (one row) an iterate left the region where IK is defined.
        """
    def inverse_dynamics(
        self,
        x: ArrayLike,
        xd: ArrayLike,
        xdd: ArrayLike,
        payload: Payload | None = None,
    ) -> _Array | tuple[_Array, _Status]:
        """Inverse dynamics (paper §3, Newton-Euler per leg): the six actuator forces, N,
        that produce pose accelerations ``xdd`` at pose ``x`` and pose rates ``xd``, with
        gravity, all 19 bodies' inertia and ``payload``. A positive force extends the
        actuator.

        Args:
            x, xd, xdd: (6,) each, or (N, 6) each (same shape).
            payload: rigid payload on the platform, or None.

        Returns:
            forces (6,); or ``(forces (N, 6), status (N,))`` with an IK code, ``SINGULAR``
            or ``NON_FINITE`` for rows that fail.

        Raises:
            UnreachablePose: (one row) the pose is not attainable.
            SingularPose: (one row) the mechanism is singular there.
        """
    def forward_dynamics(
        self,
        x: ArrayLike,
        xd: ArrayLike,
        forces: ArrayLike,
        payload: Payload | None = None,
    ) -> _Array | tuple[_Array, _Status]:
        """Forward dynamics: the pose accelerations ``xdd`` the actuator ``forces`` (N,
        positive extends) produce at pose ``x`` and pose rates ``xd``; the inverse of
        :meth:`inverse_dynamics`. Shapes, returns and errors as there."""
    def workspace_reach(
        self,
        *,
        step_translation: float = 0.002,
        step_rotation: float = 0.0005,
        tolerance: float = 1e-7,
    ) -> tuple[_Array, list[tuple[str, str]]]:
        """Table 1: the extreme reach from home along each pose coordinate (§2.5), with full
        feasibility (strokes, crank angles, joint tilt, collisions).

        A step below 1/1 000 000 of the search extent (1 um for translations, 0.6 urad for
        rotations) or above it, and a tolerance outside (0, 0.01], raise ``ValueError``
        naming the argument, its value and the range.

        Returns:
            ``(reach, limited_by)``: ``reach`` (6, 2) is ``[min, max]`` offset from home per
            axis x, y, z, roll, pitch, yaw, m and rad; ``limited_by[i]`` names the limit
            just beyond each side, e.g. ``("stroke:S1", "stroke:S1")`` or
            ``"collision:S1-T2"``.
        """
    def condition_map(
        self,
        kind: Literal["position", "orientation"],
        n: int = 41,
        half: float | None = None,
    ) -> tuple[_Array, _Array, _Array]:
        """Fig. 6: the condition number over an n x n grid of offsets from home; ``n`` is 2
        to 1001 (``ValueError`` below, ``MemoryError`` above, before anything is allocated).

        ``"position"``: x and y in ``[-half, half]`` m (default 0.25) at heave z = +200 mm.
        ``"orientation"``: roll and pitch in ``[-half, half]`` rad (default 5 deg) at yaw
        3 deg.

        Returns:
            ``(u, v, values)``: the grid axes (n,) and ``values`` (n, n) with
            ``values[j, i]`` at ``(u[i], v[j])``; NaN where the pose is infeasible.
        """


@final
class Study:
    """A design study file (``configs/studies/*.toml``, ``schema = 1``): the parametric
    table family and its bounds, the required workspace box, the test envelope,
    constraints, objectives, the search and the robustness settings. docs/design.md
    describes every field.

    The parameter vector ``x`` has one value per ``[[family.parameter]]`` entry, in file
    order (:attr:`names`); the knobs no parameter sets keep the base table's values.
    """

    @staticmethod
    def from_toml(path: str | PathLike[str]) -> Study:
        """Reads and validates a study file; relative paths in it resolve against its
        directory.

        Raises:
            ValueError: ``file:line: field = value: what it must be`` (the allowed range).
        """
    @staticmethod
    def from_toml_str(text: str) -> Study:
        """Parses and validates study text (file ``<string>``; relative paths resolve
        against the working directory).

        Raises:
            ValueError: ``<string>:line: field = value: what it must be``.
        """
    @property
    def name(self) -> str:
        """The study's name."""
    @property
    def names(self) -> list[str]:
        """Parameter names, in parameter-vector order."""
    @property
    def sets(self) -> list[str]:
        """The family knob each parameter sets (``crank.pivot_out``, ...)."""
    @property
    def lower(self) -> _Array:
        """Lower bounds, shape (k,)."""
    @property
    def upper(self) -> _Array:
        """Upper bounds, shape (k,)."""
    @property
    def base_vector(self) -> _Array:
        """The base table's parameter vector, shape (k,) (it may lie outside the bounds)."""
    @property
    def search(self) -> dict[str, str | int]:
        """``dict(algorithm="nsga2" | "cmaes", population, generations, seed)``."""
    @property
    def robustness(self) -> dict[str, str | int | list[float]] | None:
        """``dict(profile, samples, seed, payload_mass=[lo, hi], bulk_modulus=[lo, hi],
        valve_gain=[lo, hi], friction=[lo, hi])`` (profile resolved against the study
        file's directory), or None when the file has no ``[robustness]``."""
    @property
    def objectives(self) -> list[str]:
        """Result columns minimised."""
    @property
    def constraints(self) -> list[tuple[str, str, float]]:
        """``(column, "<=" | ">=", value)`` per ``[[constraint]]``."""
    @property
    def required(self) -> dict[str, list[float] | int | float]:
        """The required box: ``dict(half_widths, offsets, interior, max_scale,
        scale_tolerance)`` (m and rad)."""
    @staticmethod
    def columns() -> list[str]:
        """The numeric and boolean result columns of :meth:`evaluate`, in order."""
    def samples(self) -> _Array:
        """The required box's samples in unit coordinates, shape (m, 6): the 64 corners,
        the 12 face centres, then the interior Halton points; the pose of sample ``u`` at
        scale ``s`` is home offset by ``offsets + s * half_widths * u``."""
    def table_toml(self, x: ArrayLike) -> str:
        """The table TOML of parameter vector ``x`` (k,), which ``Table.from_toml_str`` and
        ``shaketable check --table`` accept.

        Raises:
            ValueError: ``"code: message"`` when ``x`` is not a valid table; codes
                ``dimension``, ``non_finite``, ``out_of_bounds``, ``invalid_table``,
                ``home_unreachable``, ``home_infeasible``, ``hydraulics``, ``inertia``.
        """
    def evaluate(self, x: ArrayLike, threads: int | None = None) -> dict[str, _Array | list[str]]:
        """Evaluates the candidates in the rows of ``x`` (n, k) float64 in Rust, on
        ``threads`` threads (None: rayon's pool, one per core), the GIL released.

        Returns a dict of arrays of length n: ``valid`` (bool), ``reason`` (list of str,
        ``""`` if valid, else ``"code: message"``), ``reach_<axis>_min`` / ``_max`` for
        x, y, z, roll, pitch, yaw (m, rad; the sweep ``shaketable workspace --json``
        runs), ``box_scale``, ``box_feasible`` (bool), ``worst_lambda``, ``peak_force``
        (N), ``peak_flow`` (m^3/s), ``footprint`` (m^2), ``height`` (m). Invalid rows
        hold NaN and False. The rules are in docs/design.md and
        ``crates/design/src/eval.rs``.
        """
    def evaluate_reference(self) -> dict[str, _Array | list[str]]:
        """The same dict for the base table itself (n = 1)."""


def frf_h1(
    drive: ArrayLike,
    response: ArrayLike,
    fs: float,
    frame: int = 1024,
    band: tuple[float, float] | None = None,
) -> tuple[_Array, NDArray[np.complex128], _Array]:
    """The 6×6 frequency response matrix from ``drive`` to ``response`` by the H1
    estimator, the controller's system identification (``vibration::frf``).

    ``drive`` and ``response`` are records of shape ``(N, 6)`` at ``fs`` Hz (DOF order
    x, y, z, roll, pitch, yaw; e.g. the drive accelerations and the measured control
    accelerations). Welch frames of ``frame`` points (a power of two): Hann window, 50 %
    overlap, the mean removed per frame — the defaults of ``scipy.signal.csd``. H1 =
    G_yx G_xx⁻¹ per line; the multiple coherence of output i is
    (G_yx G_xx⁻¹ G_xy)_ii / G_yy,ii.

    Returns ``(frequency, h, coherence)``: ``frequency`` (K,) in Hz over the lines in
    ``band`` (default: every line above DC), ``h`` (K, 6, 6) complex with ``h[k, out, in]``,
    ``coherence`` (K, 6). Raises ``ValueError`` naming the argument for records of unequal
    length, too short for 12 frames, or holding NaN/inf.
    """
