r"""QP safety filter on the IAPF velocity commands (beyond the thesis).

The IAPF of Eq. 3.11 / 4.3 gives a velocity command :math:`u_{nom}`; nothing in the
thesis guarantees that a finite explicit-Euler step :math:`q^+ = q + u\,\Delta t` keeps a
robot under the object, clear of obstacles and failed robots, or the object balanced.
The filter returns the command closest to the IAPF's that does:

.. math::

    u^\star = \arg\min_u \ \|u - u_{nom}\|^2 \quad \text{s.t.} \quad
    a_r^\top u \ge b_r \ (\text{every barrier row } r), \qquad
    -v_{max} \le u_x, u_y \le v_{max}.

Every row is a discrete-time control-barrier condition

.. math:: h(q + u\,\Delta t) \ge (1 - \gamma)\, h(q), \qquad 0 < \gamma \le 1,

so a barrier that is non-negative now stays non-negative after the step, whatever the
step size. The rows are linear in :math:`u`:

* **keep-in** (one row per edge :math:`j`, every moving robot; ``ConvexPolygon``
  inward normals :math:`n_j` and offsets :math:`e_j`): :math:`h_j = n_j^\top q - e_j - m_b`
  is linear, so the condition is exactly

  .. math:: n_j^\top u \ge -\tfrac{\gamma}{\Delta t}\, h_j(q).

* **clearance** from an obstacle, failed robot or other robot :math:`o`:
  :math:`h = \|q - o\| - \rho` is convex in :math:`q`, hence
  :math:`h(q + u\Delta t) \ge h(q) + \Delta t\, g^\top u` with
  :math:`g = (q - o)/\|q - o\|`, and

  .. math:: g^\top u \ge -\tfrac{\gamma}{\Delta t}\, h(q)

  is sufficient. Between two moving robots :math:`i, j`, the same argument on
  :math:`\|q_i - q_j\|` gives :math:`g^\top (u_i - u_j) \ge -\tfrac{\gamma}{\Delta t} h`.
* **balance** of one mover (Sec. 3.5 made exact, ``geometry.balance_halfplanes``): the
  object stays balanced iff the mover lies in a cone :math:`N p \ge c`, two half-planes,
  so two linear barriers as for keep-in. The offsets :math:`c = N c_o + t` include the
  margin tightening :math:`t \ge 0`.

Obstacles and failed robots are constants, never decision variables. During transport
one common velocity :math:`v \in \mathbb{R}^2` serves all robots (Eq. 4.3): only the
clearance rows of every robot remain (keep-in is automatic for a rigid translation).

The guarantee holds at the integration steps. Keep-in and balance regions are convex, so
the straight segment between two accepted steps stays inside them too; the clearance
discs are not, so between two steps a robot may cut into a disc by at most the sagitta
:math:`\rho - \sqrt{\rho^2 - (\|u\| \Delta t / 2)^2} \approx \|u\|^2 \Delta t^2 / (8 \rho)`
(1.7e-4 m at 10 m/s, dt = 2 ms, rho = 0.3 m).

Rows implied by the speed box are dropped before the solve (exactly: a row
:math:`a^\top u \ge -\frac{\gamma}{\Delta t} h` with unit :math:`a` holds for every
:math:`u` in the box when :math:`h \ge \sqrt{2}\, v_{max} \Delta t / \gamma`, twice
that for a pairwise row), and when :math:`u_{nom}` already satisfies every row it is
returned as is without a solve (the *fast path*; ``SafetyResult.fast_path`` says so).

**Verification.** Every backend answer is checked against the rows and the box before it
is used: it is accepted when it is finite and no row or bound is violated by more than
``SafetyParams.verify_tol`` (m/s; rows have unit-norm normals so this is a speed, and the
barrier error it allows after one step is ``verify_tol * dt`` metres). An answer that
fails is re-solved with ``SafetyParams.fallback`` (DAQP by default); if that fails too the
QP counts as unsolved.

**Infeasibility policy.** The strict QP can only be infeasible when some barrier is
already negative (``u = 0`` satisfies every row otherwise), e.g. the balance margin is not
met at the start of a move. Then:

1. if the mover has balance rows, the balance *margin* is relaxed by a penalised slack
   :math:`\sigma \in [0, 1]` (the fraction of the margin tightening given up; cost
   ``slack_weight * sigma**2``):

   .. math:: n_i^\top u + \tfrac{\gamma}{\Delta t}\, t_i\, \sigma
             \ge -\tfrac{\gamma}{\Delta t}\,(n_i^\top q - c_i),

   so balance with zero margin stays hard; a verified answer returns status
   ``"relaxed"`` with ``relaxation = sigma``;
2. otherwise (or if that is infeasible too) the robot(s) hold still: command zero,
   status ``"hold"`` and a ``reason`` naming the violated barriers. The caller records a
   ``safety_hold`` (or ``safety_relaxed``) event. A command is never returned unverified.

Backends: ``"daqp"`` (default, chosen by measurement: the dual active-set solver DAQP
called directly on preallocated dense arrays), ``"qpsolvers/<name>"`` or any bare
qpsolvers name (``"osqp"``, ``"proxqp"``, ``"quadprog"``, ``"piqp"``, ``"clarabel"``,
``"highs"``, ``"ecos"``, ``"scs"``, ...) through :func:`qpsolvers.solve_problem`, and
``"cvxpy"`` / ``"cvxpy/<SOLVER>"``: a cvxpy Parameter (DPP) problem built once per shape
(rows padded to a power of two) and re-solved. Dense matrices go to the dense solvers,
CSC matrices to the sparse-only ones (OSQP, SCS, Clarabel, HiGHS). Measured with
:func:`mrs_convex.bench.safety.bench_safety` (n = 12 robots, 10 obstacles, every step
solving, median wall time per step on a loaded 2-core machine): DAQP direct 45-110 us
(mover / transport / 12 movers), quadprog 75-140 us, PIQP 90-190 us, DAQP through
qpsolvers 65-120 us, OSQP 0.65-0.85 ms, Clarabel 1.0-1.6 ms, cvxpy 1.3-2.7 ms; every
backend's answers verified in every step.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError, SolverError
from .geometry import ConvexPolygon, as_point, as_points, balance_halfplanes
from .params import IAPFParams, SafetyParams

__all__ = ["SafetyFilter", "SafetyResult", "available_backends"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Status = Literal["ok", "relaxed", "hold"]

#: "Infinity" passed to DAQP for one-sided rows.
_BIG = 1e30
#: Centre distances below this have no direction (robot on top of an obstacle), m.
_MIN_DIST = 1e-12

#: Backend settings passed through qpsolvers (tight enough to pass verification).
_QPSOLVERS_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "proxqp": {"eps_abs": 1e-9},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
}
_SPARSE_ONLY = {"osqp", "scs", "clarabel", "highs"}


def available_backends() -> list[str]:
    """Backend names :class:`SafetyFilter` accepts on this machine.

    ``"daqp"`` (direct), ``"qpsolvers/<name>"`` for every installed qpsolvers backend, and
    ``"cvxpy"`` (CLARABEL through a cvxpy parameter problem) if cvxpy is installed.
    """
    import qpsolvers

    names = ["daqp"] + [f"qpsolvers/{s}" for s in sorted(qpsolvers.available_solvers)]
    try:
        import cvxpy  # noqa: F401
    except ImportError:  # pragma: no cover - cvxpy is a dependency
        pass
    else:
        names.append("cvxpy")
    return names


# --------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SafetyResult:
    """What the safety filter did to one command.

    Attributes
    ----------
    command
        The velocity command to integrate: (2,) for one mover or the transport velocity,
        (n, 2) for :meth:`SafetyFilter.filter_movers`, m/s. Zero when ``status`` is
        ``"hold"``.
    changed
        Whether ``command`` differs from the IAPF command.
    correction
        Euclidean norm of ``command - u_nom`` (all robots stacked), m/s.
    qp_time
        Wall time of the whole filter step (building, solving, verifying), s.
    status
        ``"ok"`` (strict QP, or the fast path), ``"relaxed"`` (the balance margin was
        partly given up) or ``"hold"`` (no verified command: hold still).
    reason
        Why the command was relaxed or held (``None`` when ``"ok"``).
    clearance
        Smallest centre distance from a moving robot to anything it must clear (obstacles,
        failed and other robots) at the current state, m (``inf`` if none).
    boundary
        Smallest inward distance from a moving robot to an object edge at the current
        state, m (``inf`` in transport, where keep-in is automatic).
    balance
        Signed distance of the mover to the boundary of its balance cone (zero margin) at
        the current state, m: negative means the object is tipping; ``inf`` when the
        mover is free or no supports were given.
    fast_path
        ``True`` when ``u_nom`` satisfied every row and was returned without a solve.
    solve_time
        Raw time of the backend call(s) alone, s (0 on the fast path).
    backend
        The backend whose answer was used (``""`` on the fast path or when holding).
    n_rows
        Barrier rows passed to the solver (after dropping rows the box implies).
    relaxation
        Fraction sigma of the balance-margin tightening given up (0 unless relaxed).
    """

    command: FloatArray
    changed: bool
    correction: float
    qp_time: float
    status: Status
    reason: str | None = None
    clearance: float = math.inf
    boundary: float = math.inf
    balance: float = math.inf
    fast_path: bool = False
    solve_time: float = 0.0
    backend: str = ""
    n_rows: int = 0
    relaxation: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (infinite margins become ``None``)."""

        def fin(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "command": np.asarray(self.command).tolist(),
            "changed": self.changed,
            "correction": float(self.correction),
            "qp_time": float(self.qp_time),
            "status": self.status,
            "reason": self.reason,
            "clearance": fin(self.clearance),
            "boundary": fin(self.boundary),
            "balance": fin(self.balance),
            "fast_path": self.fast_path,
            "solve_time": float(self.solve_time),
            "backend": self.backend,
            "n_rows": self.n_rows,
            "relaxation": float(self.relaxation),
        }


# --------------------------------------------------------------------------------------
# backends: minimise 1/2 x^T diag(w) x + f^T x  s.t.  A x >= b,  lb <= x <= ub
# --------------------------------------------------------------------------------------
class _Backend:
    name: str = ""

    def solve(
        self,
        f: FloatArray,
        A: FloatArray,
        b: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        n_slack: int,
        slack_weight: float,
    ) -> tuple[FloatArray | None, float, str]:  # pragma: no cover - interface
        raise NotImplementedError


class _DaqpBackend(_Backend):
    """DAQP called directly with preallocated dense arrays (no qpsolvers wrapper)."""

    name = "daqp"

    def __init__(self) -> None:
        import daqp

        self._daqp = daqp
        self._H: dict[tuple[int, int, float], FloatArray] = {}
        self._buf: dict[int, tuple[FloatArray, FloatArray, NDArray[np.intc]]] = {}

    def solve(self, f, A, b, lb, ub, n_slack, slack_weight):  # type: ignore[override]
        nv = f.shape[0]
        key = (nv, n_slack, slack_weight)
        H = self._H.get(key)
        if H is None:
            H = np.eye(nv)
            if n_slack:
                H[nv - n_slack :, nv - n_slack :] *= slack_weight
            self._H[key] = H
        m = nv + A.shape[0]
        buf = self._buf.get(m)
        if buf is None:
            buf = (np.empty(m), np.empty(m), np.zeros(m, dtype=np.intc))
            self._buf[m] = buf
        bu, bl, sense = buf
        bu[:nv] = ub
        bu[nv:] = _BIG
        bl[:nv] = lb
        bl[nv:] = b
        sense[:] = 0
        t0 = time.perf_counter()
        try:
            x, _, flag, _ = self._daqp.solve(H, f, A, bu, bl, sense, primal_tol=1e-9)
        except Exception as exc:  # daqp raises plain errors on malformed data
            raise SolverError(f"DAQP failed: {exc}", backend=self.name) from exc
        t = time.perf_counter() - t0
        return (np.asarray(x, dtype=float) if flag > 0 else None), t, f"exitflag {flag}"


class _QpsolversBackend(_Backend):
    """Any installed qpsolvers backend through :func:`qpsolvers.solve_problem`."""

    def __init__(self, solver: str) -> None:
        import qpsolvers

        if solver not in qpsolvers.available_solvers:
            raise InvalidInputError(
                f"SafetyParams.backend {solver!r}: qpsolvers backend not installed; "
                f"available: {sorted(qpsolvers.available_solvers)}"
            )
        self._qp = qpsolvers
        self.solver = solver
        self.name = f"qpsolvers/{solver}"
        self._sparse = solver in _SPARSE_ONLY
        self._settings = _QPSOLVERS_SETTINGS.get(solver, {})
        self._P: dict[tuple[int, int, float], Any] = {}

    def solve(self, f, A, b, lb, ub, n_slack, slack_weight):  # type: ignore[override]
        nv = f.shape[0]
        key = (nv, n_slack, slack_weight)
        P = self._P.get(key)
        if P is None:
            d = np.ones(nv)
            if n_slack:
                d[nv - n_slack :] = slack_weight
            if self._sparse:
                import scipy.sparse as sp

                P = sp.diags(d, format="csc")
            else:
                P = np.diag(d)
            self._P[key] = P
        if A.shape[0]:
            G: Any = -A
            if self._sparse:
                import scipy.sparse as sp

                G = sp.csc_matrix(G)
            h: Any = -b
        else:
            G = h = None
        problem = self._qp.Problem(P, f, G, h, lb=lb, ub=ub)
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():  # infeasible QPs are expected: the caller decides
                warnings.simplefilter("ignore")
                sol = self._qp.solve_problem(problem, solver=self.solver, **self._settings)
        except Exception as exc:
            raise SolverError(f"{self.solver} failed: {exc}", backend=self.name) from exc
        wall = time.perf_counter() - t0
        raw = sol.solve_time if sol.solve_time is not None else wall
        if not sol.found or sol.x is None:
            return None, raw, "not found"
        return np.asarray(sol.x, dtype=float), raw, "found"


class _CvxpyBackend(_Backend):
    """A cvxpy Parameter (DPP) problem per shape, built once and re-solved."""

    def __init__(self, solver: str) -> None:
        import cvxpy as cp

        if solver not in cp.installed_solvers():
            raise InvalidInputError(
                f"SafetyParams.backend 'cvxpy/{solver}': solver not installed; "
                f"available: {cp.installed_solvers()}"
            )
        self._cp = cp
        self.solver = solver
        self.name = f"cvxpy/{solver}"
        self._problems: dict[tuple[int, int, int, float], tuple[Any, ...]] = {}

    def _problem(self, nv: int, rows: int, n_slack: int, w: float) -> tuple[Any, ...]:
        key = (nv, rows, n_slack, w)
        entry = self._problems.get(key)
        if entry is None:
            cp = self._cp
            x = cp.Variable(nv)
            f = cp.Parameter(nv)
            A = cp.Parameter((rows, nv))
            b = cp.Parameter(rows)
            lb = cp.Parameter(nv)
            ub = cp.Parameter(nv)
            weights = np.ones(nv)
            if n_slack:
                weights[nv - n_slack :] = w
            objective = 0.5 * cp.sum(cp.multiply(weights, cp.square(x))) + f @ x
            problem = cp.Problem(cp.Minimize(objective), [A @ x >= b, x >= lb, x <= ub])
            entry = (problem, x, f, A, b, lb, ub)
            self._problems[key] = entry
        return entry

    def solve(self, f, A, b, lb, ub, n_slack, slack_weight):  # type: ignore[override]
        nv, r = f.shape[0], A.shape[0]
        rows = 8
        while rows < r:
            rows *= 2
        problem, x, fp, Ap, bp, lbp, ubp = self._problem(nv, rows, n_slack, slack_weight)
        Apad = np.zeros((rows, nv))
        Apad[:r] = A
        bpad = np.full(rows, -1.0)  # padded rows read 0 >= -1
        bpad[:r] = b
        fp.value, Ap.value, bp.value, lbp.value, ubp.value = f, Apad, bpad, lb, ub
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                problem.solve(solver=self.solver)
        except self._cp.error.SolverError as exc:
            raise SolverError(f"cvxpy/{self.solver} failed: {exc}", backend=self.name) from exc
        wall = time.perf_counter() - t0
        stats = problem.solver_stats
        # the solver's own time, never more than the whole call (clocks differ)
        raw = min(stats.solve_time, wall) if stats is not None and stats.solve_time else wall
        if problem.status not in ("optimal", "optimal_inaccurate") or x.value is None:
            return None, raw, str(problem.status)
        return np.asarray(x.value, dtype=float), raw, str(problem.status)


def _make_backend(name: str) -> _Backend:
    if name == "daqp":
        return _DaqpBackend()
    if name == "cvxpy":
        return _CvxpyBackend("CLARABEL")
    if name.startswith("cvxpy/"):
        return _CvxpyBackend(name.split("/", 1)[1])
    if name.startswith("qpsolvers/"):
        return _QpsolversBackend(name.split("/", 1)[1])
    return _QpsolversBackend(name)


# --------------------------------------------------------------------------------------
# the filter
# --------------------------------------------------------------------------------------
def _point(value: ArrayLike, name: str) -> FloatArray:
    """``geometry.as_point`` with a fast path for a finite float64 (2,) array."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == (2,)
        and math.isfinite(value[0])
        and math.isfinite(value[1])
    ):
        return value
    return as_point(value, name)


def _points(value: ArrayLike, name: str, *, allow_empty: bool = True) -> FloatArray:
    """``geometry.as_points`` with a fast path for a finite float64 (m, 2) array."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.ndim == 2
        and value.shape[1] == 2
        and (value.shape[0] > 0 or allow_empty)
        and np.isfinite(value).all()
    ):
        return value
    return as_points(value, name, allow_empty=allow_empty)


def _inf_norm(x: FloatArray) -> float:
    """max |x_i| (plain floats for a 2-vector)."""
    if x.shape[0] == 2:
        return max(abs(float(x[0])), abs(float(x[1])))
    return float(np.abs(x).max())


@dataclass
class _Rows:
    """Barrier rows ``A u >= b`` of one step, with what each row is (for reasons)."""

    A: FloatArray
    b: FloatArray
    h: FloatArray  # barrier value of each row at the current state (m)
    label: Callable[[int], str] = field(default=lambda r: f"row {r}")  # row -> name
    tight: FloatArray | None = None  # slack column (balance rows), or None


class SafetyFilter:
    r"""Minimum-change QP filter on IAPF velocity commands (discrete-time barriers).

    Parameters
    ----------
    safety
        ``gamma``, ``boundary_margin``, ``clearance`` (``None`` -> ``iapf.rho_c``),
        ``balance_margin``, ``backend``, ``fallback``, ``verify_tol``, ``slack_weight``.
        ``enabled`` is for the stage loops (whether to call the filter); the filter
        itself always filters.
    iapf
        ``rho_c`` (default clearance) and ``v_max`` (speed box :math:`|u_x|, |u_y| \le
        v_{max}`).
    dt
        Explicit-Euler time step the command will be integrated with, s.
    fast_path
        Return ``u_nom`` without a solve when it already satisfies every row (default).

    Raises
    ------
    InvalidInputError
        Bad ``dt`` or an unknown / uninstalled backend.

    Notes
    -----
    A filter keeps per-shape buffers and caches (the balance half-planes of the current
    supports, the cvxpy problems): use one filter per thread or process.

    Examples
    --------
    >>> import numpy as np
    >>> from mrs_convex import ConvexPolygon, IAPFParams, SafetyParams
    >>> f = SafetyFilter(SafetyParams(), IAPFParams(), dt=0.01)
    >>> square = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
    >>> r = f.filter_mover([1.9, 1.0], [10.0, 0.0], square, np.zeros((0, 2)), None)
    >>> r.status, round(float(r.command[0]), 6)   # 0.1 m from the edge: 0.5 * 0.1 / 0.01
    ('ok', 5.0)
    """

    def __init__(
        self, safety: SafetyParams, iapf: IAPFParams, dt: float, *, fast_path: bool = True
    ) -> None:
        if not isinstance(safety, SafetyParams):
            raise InvalidInputError(f"safety must be SafetyParams, got {type(safety).__name__}")
        if not isinstance(iapf, IAPFParams):
            raise InvalidInputError(f"iapf must be IAPFParams, got {type(iapf).__name__}")
        if (
            isinstance(dt, bool)
            or not isinstance(dt, int | float)
            or not (math.isfinite(dt) and dt > 0)
        ):
            raise InvalidInputError(f"dt must be a finite number > 0, got {dt!r}")
        self.safety = safety
        self.iapf = iapf
        self.dt = float(dt)
        self.fast_path = bool(fast_path)
        self.rate = safety.gamma / self.dt  # gamma / dt, 1/s
        self.rho = float(safety.clearance if safety.clearance is not None else iapf.rho_c)
        self.v_max = float(iapf.v_max)
        #: rows with h >= _h_max hold for every u in the box (||a||_1 <= sqrt 2), m
        self._h_max = math.sqrt(2.0) * self.v_max / self.rate * (1.0 + 1e-12)
        self.backend = _make_backend(safety.backend)
        self._fallback: _Backend | None = None
        if safety.fallback is not None and safety.fallback != safety.backend:
            self._fallback = _make_backend(safety.fallback)
        # caches of what does not change while one robot moves
        self._bal_key: tuple[bytes, bytes] | None = None
        self._bal_val: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._clr_key: tuple[bytes, bytes] | None = None
        self._clr_val: FloatArray = np.zeros((0, 2))
        self._box: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._pairs: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}
        self._last_qp: tuple[FloatArray, ...] | None = None

    def __repr__(self) -> str:
        return (
            f"SafetyFilter(backend={self.backend.name!r}, gamma={self.safety.gamma}, "
            f"dt={self.dt}, clearance={self.rho}, v_max={self.v_max})"
        )

    # -- public API ---------------------------------------------------------------------
    def filter_mover(
        self,
        q: ArrayLike,
        u_nom: ArrayLike,
        polygon: ConvexPolygon,
        obstacles: ArrayLike,
        supports: ArrayLike | None = None,
    ) -> SafetyResult:
        r"""Filter the command of one repositioning robot (Sec. 3.3-3.6).

        Rows: keep-in (one per edge, margin ``boundary_margin``), clearance ``rho`` from
        every obstacle and every support, and -- when the other supports do not hold the
        centroid alone -- the two balance half-planes of
        ``geometry.balance_halfplanes(c_o, supports, margin=balance_margin,
        reach=polygon.diameter)``; speed box.

        Parameters
        ----------
        q
            The mover's position (2,), m.
        u_nom
            Its IAPF command (2,) (Eq. 3.11 capped at v_max), m/s.
        polygon
            The object, in the same frame (its centroid is c_o).
        obstacles
            (m, 2) centres to keep ``clearance`` from: environment obstacles, failed
            robots, other robots, m.
        supports
            (s, 2) the other robots holding the object (failed ones included), or
            ``None`` for no balance rows. Supports are cleared like obstacles too.

        Returns
        -------
        SafetyResult
            ``command`` (2,).
        """
        t0 = time.perf_counter()
        qv = _point(q, "q")
        un = _point(u_nom, "u_nom")
        poly = self._check_polygon(polygon)
        obs = _points(obstacles, "obstacles")
        sup = None if supports is None else _points(supports, "supports", allow_empty=False)
        clear = self._clearance_set(obs, sup)
        k = self.rate
        # keep-in
        nrm = poly.inward_normals
        s_edge = nrm @ qv - poly.offsets
        h_in = s_edge - self.safety.boundary_margin
        # clearance
        diff = qv - clear
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        h_c = dist - self.rho
        g = diff / np.maximum(dist, _MIN_DIST)[:, None]
        # balance
        bal = self._balance(poly.centroid, sup, poly.diameter) if sup is not None else None
        if bal is not None:
            bn, bo, bt = bal
            h_b = bn @ qv - bo
            bal_margin = float(np.min(h_b + bt))
            A = np.concatenate([nrm, g, bn])
            h = np.concatenate([h_in, h_c, h_b])
            tight = np.zeros(h.shape[0])
            tight[-2:] = k * bt
        else:
            bal_margin = math.inf
            A = np.concatenate([nrm, g])
            h = np.concatenate([h_in, h_c])
            tight = None
        b = -k * h
        nk = nrm.shape[0]
        nc = clear.shape[0]
        idx = np.flatnonzero(h < self._h_max)

        def label(i: int) -> str:
            r = int(idx[i])
            if r < nk:
                return f"edge {r}"
            if r < nk + nc:
                return f"clearance of point {clear[r - nk].tolist()}"
            return f"balance half-plane {r - nk - nc}"

        rows = _Rows(A[idx], b[idx], h[idx], label, None if tight is None else tight[idx])
        if rows.tight is not None and not rows.tight.any():
            rows.tight = None
        margins = (float(dist.min()) if nc else math.inf, float(s_edge.min()), bal_margin)
        return self._run(un, rows, margins, t0, shape=(2,))

    def filter_transport(
        self, robots: ArrayLike, v_nom: ArrayLike, obstacles: ArrayLike
    ) -> SafetyResult:
        r"""Filter the common velocity of the MRS carrying the object (Eq. 4.3).

        One velocity :math:`v` moves every robot. Rows: for every robot :math:`i` and
        obstacle :math:`o`, :math:`g_{io}^\top v \ge -\frac{\gamma}{\Delta t}
        (\|q_i - o\| - \rho)`; speed box. Pairwise robot distances and keep-in are
        invariant under a rigid translation.

        Parameters
        ----------
        robots
            (n, 2) positions of the healthy robots, m.
        v_nom
            The IAPF velocity of the MRS (2,), m/s.
        obstacles
            (m, 2) environment obstacles and failed robots, m.

        Returns
        -------
        SafetyResult
            ``command`` (2,); ``boundary`` is ``inf``.
        """
        t0 = time.perf_counter()
        Q = _points(robots, "robots", allow_empty=False)
        vn = _point(v_nom, "v_nom")
        obs = _points(obstacles, "obstacles")
        n, m = Q.shape[0], obs.shape[0]
        diff = (Q[:, None, :] - obs[None, :, :]).reshape(-1, 2)
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        h = dist - self.rho
        idx = np.flatnonzero(h < self._h_max)
        A = diff[idx] / np.maximum(dist[idx], _MIN_DIST)[:, None]

        def label(i: int) -> str:
            r = int(idx[i])
            return f"robot row {r // m} clear of obstacle {r % m}"

        hk = h[idx]
        rows = _Rows(A, -self.rate * hk, hk, label)
        margins = (float(dist.min()) if n * m else math.inf, math.inf, math.inf)
        return self._run(vn, rows, margins, t0, shape=(2,))

    def filter_movers(
        self, Q: ArrayLike, U_nom: ArrayLike, polygon: ConvexPolygon, obstacles: ArrayLike
    ) -> SafetyResult:
        r"""Filter the commands of n robots moving at once (:math:`u \in \mathbb{R}^{2n}`).

        Rows: keep-in for every robot and edge, clearance of every robot from every
        obstacle, and for every pair :math:`i < j`
        :math:`g_{ij}^\top (u_i - u_j) \ge -\frac{\gamma}{\Delta t} (\|q_i - q_j\| - \rho)`
        with :math:`g_{ij} = (q_i - q_j)/\|q_i - q_j\|`; speed box on every component.
        No balance rows: with several movers the balance region is not convex in the
        stacked commands (move robots one by one, :meth:`filter_mover`, to keep it).

        Parameters
        ----------
        Q
            (n, 2) positions of the moving robots, m.
        U_nom
            (n, 2) their IAPF commands, m/s.
        polygon
            The object.
        obstacles
            (m, 2) obstacles and failed robots (constants), m.

        Returns
        -------
        SafetyResult
            ``command`` (n, 2).
        """
        t0 = time.perf_counter()
        P = _points(Q, "Q", allow_empty=False)
        U = _points(U_nom, "U_nom", allow_empty=False)
        if U.shape != P.shape:
            raise InvalidInputError(f"U_nom must have shape {P.shape} like Q, got {U.shape}")
        poly = self._check_polygon(polygon)
        obs = _points(obstacles, "obstacles")
        n, m, kk = P.shape[0], obs.shape[0], poly.k
        rate = self.rate
        # keep-in: (n, k)
        nrm = poly.inward_normals
        s_edge = P @ nrm.T - poly.offsets
        h_in = (s_edge - self.safety.boundary_margin).ravel()
        # clearance from obstacles: (n, m)
        d_o = (P[:, None, :] - obs[None, :, :]).reshape(-1, 2)
        dist_o = np.sqrt(np.einsum("ij,ij->i", d_o, d_o))
        h_o = dist_o - self.rho
        # pairs
        pairs = self._pairs.get(n)
        if pairs is None:
            pairs = self._pairs[n] = np.triu_indices(n, 1)
        ii, jj = pairs
        d_p = P[ii] - P[jj]
        dist_p = np.sqrt(np.einsum("ij,ij->i", d_p, d_p))
        h_p = dist_p - self.rho
        # drop rows implied by the box: single-robot rows have ||a||_1 <= sqrt(2),
        # pairwise rows ||a||_1 <= 2 sqrt(2)
        keep_in = np.flatnonzero(h_in < self._h_max)
        keep_o = np.flatnonzero(h_o < self._h_max)
        keep_p = np.flatnonzero(h_p < 2.0 * self._h_max)
        n_in, n_o, n_p = keep_in.size, keep_o.size, keep_p.size
        R = n_in + n_o + n_p
        # fill A (R, 2n) through its flat view: entry (r, c) is r * 2n + c
        A = np.zeros((R, 2 * n))
        flat = A.reshape(-1)
        width = 2 * n
        if n_in:
            col = 2 * (keep_in // kk) + np.arange(n_in) * width
            nk = nrm[keep_in % kk]
            flat[col] = nk[:, 0]
            flat[col + 1] = nk[:, 1]
        if n_o:
            col = 2 * (keep_o // m) + np.arange(n_in, n_in + n_o) * width
            g_o = d_o[keep_o] / np.maximum(dist_o[keep_o], _MIN_DIST)[:, None]
            flat[col] = g_o[:, 0]
            flat[col + 1] = g_o[:, 1]
        pi, pj = ii[keep_p], jj[keep_p]
        if n_p:
            base = np.arange(n_in + n_o, R) * width
            g_p = d_p[keep_p] / np.maximum(dist_p[keep_p], _MIN_DIST)[:, None]
            flat[base + 2 * pi] = g_p[:, 0]
            flat[base + 2 * pi + 1] = g_p[:, 1]
            flat[base + 2 * pj] = -g_p[:, 0]
            flat[base + 2 * pj + 1] = -g_p[:, 1]
        h = np.concatenate([h_in[keep_in], h_o[keep_o], h_p[keep_p]])

        def label(i: int) -> str:
            if i < n_in:
                r = int(keep_in[i])
                return f"robot row {r // kk} edge {r % kk}"
            if i < n_in + n_o:
                r = int(keep_o[i - n_in])
                return f"robot row {r // m} clear of obstacle {r % m}"
            return f"robot rows {int(pi[i - n_in - n_o])} and {int(pj[i - n_in - n_o])} apart"

        rows = _Rows(A, -rate * h, h, label)
        clr = [float(dist_o.min())] if m else []
        if n > 1:
            clr.append(float(dist_p.min()))
        margins = (min(clr) if clr else math.inf, float(s_edge.min()), math.inf)
        return self._run(U.ravel(), rows, margins, t0, shape=(n, 2))

    # -- internals ----------------------------------------------------------------------
    @staticmethod
    def _check_polygon(polygon: Any) -> ConvexPolygon:
        if not isinstance(polygon, ConvexPolygon):
            raise InvalidInputError(
                f"polygon must be a ConvexPolygon, got {type(polygon).__name__}"
            )
        return polygon

    def _clearance_set(self, obs: FloatArray, sup: FloatArray | None) -> FloatArray:
        """Obstacles plus supports, exact duplicates removed (cached)."""
        if sup is None or sup.shape[0] == 0:
            return obs
        key = (obs.tobytes(), sup.tobytes())
        if key != self._clr_key:
            both = np.concatenate([obs, sup])
            _, first = np.unique(both, axis=0, return_index=True)
            self._clr_val = both[np.sort(first)]
            self._clr_key = key
        return self._clr_val

    def _balance(
        self, center: FloatArray, sup: FloatArray, reach: float
    ) -> tuple[FloatArray, FloatArray, FloatArray] | None:
        """Balance half-planes (normals, offsets with margin, tightening), cached."""
        key = (center.tobytes() + np.float64(reach).tobytes(), sup.tobytes())
        if key != self._bal_key:
            hp = balance_halfplanes(center, sup, margin=self.safety.balance_margin, reach=reach)
            if hp is None:
                self._bal_val = None
            else:
                normals, offsets = hp
                tight = offsets - normals @ center  # margin * reach / |c - s_t| >= 0
                self._bal_val = (normals, offsets, tight)
            self._bal_key = key
        return self._bal_val

    def _verify(
        self, x: FloatArray | None, A: FloatArray, b: FloatArray, lb: FloatArray, ub: FloatArray
    ) -> float:
        """Largest violation of the rows and the box (inf for a missing/non-finite x)."""
        if x is None or x.shape != lb.shape:
            return math.inf
        if x.shape[0] == 2:  # two plain floats are cheaper than two reductions
            x0, x1 = float(x[0]), float(x[1])
            viol = max(lb[0] - x0, lb[1] - x1, x0 - ub[0], x1 - ub[1])
        else:
            viol = max(float((lb - x).max()), float((x - ub).max()))
        if A.shape[0]:
            viol = max(viol, float((b - A @ x).max()))
        return viol if viol == viol else math.inf  # NaN anywhere -> rejected

    def _solve_verified(
        self,
        f: FloatArray,
        A: FloatArray,
        b: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        n_slack: int,
    ) -> tuple[FloatArray | None, float, str, str]:
        """Solve with the backend, verify, fall back once. Returns x, raw time, who, note."""
        tol = self.safety.verify_tol
        w = self.safety.slack_weight
        raw = 0.0
        notes = []
        for backend in (self.backend, self._fallback):
            if backend is None:
                continue
            x, t, note = backend.solve(f, A, b, lb, ub, n_slack, w)
            raw += t
            viol = self._verify(x, A, b, lb, ub)
            if viol <= tol:
                return x, raw, backend.name, note
            if x is not None:
                logger.debug("%s answer fails verification by %.3g", backend.name, viol)
                notes.append(f"{backend.name}: answer violates constraints by {viol:.3g}")
            else:
                notes.append(f"{backend.name}: {note}")
        return None, raw, "", "; ".join(notes)

    def _run(
        self,
        u_nom: FloatArray,
        rows: _Rows,
        margins: tuple[float, float, float],
        t0: float,
        shape: tuple[int, ...],
    ) -> SafetyResult:
        A, b = rows.A, rows.b
        nv = u_nom.shape[0]
        vm = self.v_max
        common = {
            "clearance": margins[0],
            "boundary": margins[1],
            "balance": margins[2],
            "n_rows": int(A.shape[0]),
        }
        # fast path: the IAPF command already satisfies every row and the box
        if (
            self.fast_path
            and _inf_norm(u_nom) <= vm
            and (A.shape[0] == 0 or bool((A @ u_nom >= b).all()))
        ):
            return SafetyResult(
                u_nom.reshape(shape).copy(),
                False,
                0.0,
                time.perf_counter() - t0,
                "ok",
                fast_path=True,
                **common,
            )
        box = self._box.get(nv)
        if box is None:
            box = self._box[nv] = (np.full(nv, -vm), np.full(nv, vm))
        lb, ub = box
        self._last_qp = (-u_nom, A, b, lb, ub)  # for benchmarks: the QP just solved
        x, raw, who, note = self._solve_verified(-u_nom, A, b, lb, ub, 0)
        status: Status = "ok"
        reason: str | None = None
        sigma = 0.0
        if x is None and rows.tight is not None:
            # relax the balance margin by a penalised slack sigma in [0, 1]
            A2 = np.column_stack([A, rows.tight])
            f2 = np.append(-u_nom, 0.0)
            lb2 = np.append(lb, 0.0)
            ub2 = np.append(ub, 1.0)
            x2, raw2, who, note2 = self._solve_verified(f2, A2, b, lb2, ub2, 1)
            raw += raw2
            if x2 is not None:
                x, sigma = x2[:nv], float(x2[nv])
                status = "relaxed"
                reason = (
                    f"strict QP unsolved ({note}); balance margin relaxed by {100 * sigma:.1f}%"
                )
            else:
                note = f"{note}; relaxed: {note2}"
        if x is None:
            violated = [
                f"{rows.label(int(i))} (h = {rows.h[i]:.3g} m)" for i in np.flatnonzero(rows.h < 0)
            ]
            reason = f"no verified command ({note})"
            if violated:
                reason += "; barriers negative now: " + ", ".join(violated[:5])
                if len(violated) > 5:
                    reason += f" and {len(violated) - 5} more"
            logger.debug("safety hold: %s", reason)
            cmd = np.zeros(shape)
            return SafetyResult(
                cmd,
                bool(np.any(u_nom != 0)),
                float(np.linalg.norm(u_nom)),
                time.perf_counter() - t0,
                "hold",
                reason,
                solve_time=raw,
                **common,
            )
        delta = x - u_nom
        corr = float(np.sqrt(delta @ delta))
        changed = corr > 1e-9 * (1.0 + float(np.sqrt(u_nom @ u_nom)))
        return SafetyResult(
            x.reshape(shape),
            changed,
            corr,
            time.perf_counter() - t0,
            status,
            reason,
            solve_time=raw,
            backend=who,
            relaxation=sigma,
            **common,
        )
