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

**Dynamic rows** (optional: ``v_prev=`` and ``dynamics=DynamicsParams(...)`` on each
method). The command is then the next velocity :math:`u_k` of robots that have velocity
state, with :math:`a = (u_k - u_{k-1})/\Delta t`; rows, all linear in :math:`u_k`: the
friction polygon :math:`\|a\| \le \eta \mu g` and the drive polygon (inscribed
N-gons), the ZMP rows :math:`n_e^\top a \le (g/h)(d_e - \delta)` (transport, with the
centroid), and the braking-aware forms of keep-in, clearance, balance and pair
clearance, which replace the first-order rows above (derivation in
:class:`~mrs_convex.barriers.BrakingBarrier`). Polygon facets of several robots are
solved by constraint generation (the answer satisfies every row). When no command
satisfies them, the robots brake at :math:`a_b` along their velocity -- the first step of
the path the last accepted command certified -- with status ``"brake"`` and a reason
naming the rows (never an instant stop, never an unchecked command).

The rows come from small barrier classes (:mod:`mrs_convex.barriers`: ``KeepIn``,
``ObstacleClearance``, ``PairClearance``, ``BalanceCone``), each declaring h and its
Jacobian; each filter method composes the ones it needs and stacks their rows.

Backends come from the package's QP registry (:mod:`mrs_convex.qp`, shared with the
formation SCP), named ``"family:solver"``: ``"direct:daqp"`` (default, chosen by
measurement: the dual active-set solver DAQP called directly on preallocated dense
arrays), ``"qpsolvers:<name>"`` (``osqp``, ``proxqp``, ``quadprog``, ``piqp``,
``clarabel``, ``highs``, ``ecos``, ``scs``, ... through :func:`qpsolvers.solve_qp`; a
bare name such as ``"quadprog"`` means this family) and ``"cvxpy"`` /
``"cvxpy:<SOLVER>"`` (a cvxpy Parameter problem built once per shape, rows padded to a
power of two). The old spellings ``"daqp"`` (now ``qpsolvers:daqp``; use
``"direct:daqp"`` for the direct call) and ``"qpsolvers/<name>"`` (read with a
DeprecationWarning) still work. Measured with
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
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import qp
from .barriers import (
    MIN_DIST,
    AccelerationPolygon,
    BalanceCone,
    Barrier,
    Braking,
    BrakingBarrier,
    KeepIn,
    ObstacleClearance,
    PairClearance,
    Rows,
    ZmpLimit,
    stack_rows,
)
from .exceptions import InvalidInputError
from .geometry import (
    ConvexPolygon,
    balance_halfplanes,
    convex_hull,
    edge_slack,
    pair_distances,
)
from .iapf import as_point_fast, as_points_fast
from .params import DynamicsParams, IAPFParams, SafetyParams

__all__ = ["MoverSetup", "SafetyFilter", "SafetyResult", "available_backends"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Status = Literal["ok", "relaxed", "hold", "brake"]


def available_backends() -> dict[str, list[str]]:
    """Installed QP backends per family, :func:`mrs_convex.qp.available_backends`:
    ``{"direct": ["daqp"], "qpsolvers": [...], "cvxpy": [...]}``; a backend's name is
    ``"<family>:<solver>"`` (:func:`mrs_convex.qp.backend_names` lists them)."""
    return qp.available_backends()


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
        partly given up), ``"hold"`` (no verified command: hold still) or, with dynamic
        rows, ``"brake"`` (no verified command: brake at the limit along the certified
        path).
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
    accel
        With dynamic rows: the largest acceleration ``|u_i - v_i| / dt`` the command asks
        of a robot, m/s^2 (0 without).
    zmp
        With ZMP rows: the depth of the zero-moment point ``c_o - (h/g) a`` inside the
        support hull under the command's acceleration, m (``inf`` without).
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
    accel: float = 0.0
    zmp: float = math.inf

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
            "accel": float(self.accel),
            "zmp": fin(self.zmp),
        }


# --------------------------------------------------------------------------------------
# the filter
# --------------------------------------------------------------------------------------
_point = as_point_fast
_points = as_points_fast


def _inf_norm(x: FloatArray) -> float:
    """max |x_i| (plain floats for a 2-vector)."""
    if x.shape[0] == 2:
        return max(abs(float(x[0])), abs(float(x[1])))
    return float(np.abs(x).max())


@dataclass
class _Dynamics:
    """What the brake policy and the result need from the dynamic rows of one step."""

    v: FloatArray  # (nv,) previous velocities, stacked like the decision vector
    a_brake: float  # a_b, m/s^2
    n_limit: int  # the first n_limit rows are acceleration limits (friction, drive, ZMP)
    zmp: ZmpLimit | None = None
    lazy: NDArray[np.bool_] | None = None  # polygon facets left out of the first solve


@dataclass(frozen=True)
class MoverSetup:
    """The fixed part of one robot's filter (:meth:`SafetyFilter.mover_setup`).

    Attributes
    ----------
    polygon
        The object.
    clear
        (m, 2) everything the mover keeps the clearance from (obstacles, then supports
        not among them), m.
    balance
        The balance half-planes (normals, offsets with margin, tightening), or ``None``
        (no supports, or supports that hold c_o alone).
    """

    polygon: ConvexPolygon
    clear: FloatArray
    balance: tuple[FloatArray, FloatArray, FloatArray] | None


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
        self.backend: qp.QPBackend = qp.make_backend(safety.backend)
        self._fallback: qp.QPBackend | None = None
        if safety.fallback is not None:
            fallback = qp.make_backend(safety.fallback)
            if fallback.name != self.backend.name:
                self._fallback = fallback
        self._P: dict[tuple[int, int], FloatArray] = {}
        # caches of what does not change while one robot moves
        self._bal_key: tuple[bytes, bytes] | None = None
        self._bal_val: tuple[FloatArray, FloatArray, FloatArray] | None = None
        self._clr_key: tuple[bytes, bytes] | None = None
        self._clr_val: FloatArray = np.zeros((0, 2))
        self._box: dict[int, tuple[FloatArray, FloatArray]] = {}
        self._pairs: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}
        self._last_qp: qp.QPProblem | None = None  # for benchmarks: the QP just solved
        self._zmp_key: FloatArray | None = None
        self._zmp_val: tuple[FloatArray, FloatArray] | None = None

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
        *,
        v_prev: ArrayLike | None = None,
        dynamics: DynamicsParams | None = None,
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
        v_prev
            The mover's previous velocity (2,), m/s; needed with ``dynamics``.
        dynamics
            With enabled :class:`~mrs_convex.params.DynamicsParams` the command is the
            next velocity: the drive limit (a polygon of radius ``drive_accel``) and the
            braking-aware forms of keep-in, clearance and balance replace the
            first-order rows (:class:`~mrs_convex.barriers.BrakingBarrier`). The mover
            carries load but no horizontal force (it slides under the object), so no
            friction or ZMP rows. ``None`` (default): the kinematic rows above.

        Returns
        -------
        SafetyResult
            ``command`` (2,).
        """
        t0 = time.perf_counter()
        qv = _point(q, "q")
        un = _point(u_nom, "u_nom")
        setup = self.mover_setup(polygon, obstacles, supports)
        return self._filter_mover(setup, qv, un, t0, v_prev, dynamics)

    def mover_setup(
        self, polygon: ConvexPolygon, obstacles: ArrayLike, supports: ArrayLike | None = None
    ) -> MoverSetup:
        """What :meth:`filter_mover` derives from the arguments that stay fixed while one
        robot moves: the validated object, the clearance set (obstacles and supports,
        duplicates removed) and the balance half-planes of the supports.

        A controller that filters every step of one move calls this once and then
        :meth:`filter_mover_setup` (``MoverController`` does); the rows and the answer
        are those of :meth:`filter_mover` with the same arguments.

        Raises
        ------
        InvalidInputError
            A bad polygon, obstacle or support array.
        """
        poly = self._check_polygon(polygon)
        obs = _points(obstacles, "obstacles")
        sup = None if supports is None else _points(supports, "supports", allow_empty=False)
        clear = self._clearance_set(obs, sup)
        bal = self._balance(poly.centroid, sup, poly.diameter) if sup is not None else None
        return MoverSetup(poly, clear, bal)

    def filter_mover_setup(
        self,
        setup: MoverSetup,
        q: ArrayLike,
        u_nom: ArrayLike,
        *,
        v_prev: ArrayLike | None = None,
        dynamics: DynamicsParams | None = None,
    ) -> SafetyResult:
        """:meth:`filter_mover` with the fixed arguments prepared by :meth:`mover_setup`
        (of this filter: the clearance and the balance margin are the filter's)."""
        t0 = time.perf_counter()
        return self._filter_mover(
            setup, _point(q, "q"), _point(u_nom, "u_nom"), t0, v_prev, dynamics
        )

    def _filter_mover(
        self,
        setup: MoverSetup,
        qv: FloatArray,
        un: FloatArray,
        t0: float,
        v_prev: ArrayLike | None,
        dynamics: DynamicsParams | None,
    ) -> SafetyResult:
        poly, clear, bal = setup.polygon, setup.clear, setup.balance
        dyn = self._dynamics(dynamics)
        if dyn is None:  # the kinematic rows, one pass (the repositioning step's hot path)
            rows, margins = self._mover_rows(qv, poly, clear, bal)
            return self._run(un, rows, margins, t0, shape=(2,))
        keep_in = KeepIn(qv[None, :], poly, self.safety.boundary_margin, single=True)
        clearance = ObstacleClearance(qv[None, :], clear, self.rho, single=True)
        families: list[Any] = [keep_in, clearance]
        bal_margin = math.inf
        if bal is not None:
            cone = BalanceCone(qv, *bal)
            bal_margin = cone.margin
            families.append(cone)
        margins = (clearance.clearance, keep_in.boundary, bal_margin)
        v = self._velocities(v_prev, (2,), "v_prev")
        drive = AccelerationPolygon(
            v[None, :], dyn.drive_accel, dyn.polygon_sides, self.dt, "drive"
        )
        return self._run_dynamic(
            un, v, [drive], families, drive.limit, drive.inradius, None, margins, t0, (2,)
        )

    def filter_transport(
        self,
        robots: ArrayLike,
        v_nom: ArrayLike,
        obstacles: ArrayLike,
        *,
        v_prev: ArrayLike | None = None,
        dynamics: DynamicsParams | None = None,
        centroid: ArrayLike | None = None,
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
        v_prev
            The previous common velocity (2,), m/s; needed with ``dynamics``.
        dynamics
            With enabled :class:`~mrs_convex.params.DynamicsParams`: no slip (the
            friction polygon ``|a| <= eta mu g``), the drive limit (the smaller of the
            two polygons is kept: same facets, so it implies the other), no tipping
            (:class:`~mrs_convex.barriers.ZmpLimit`, when ``centroid`` is given) and the
            braking-aware clearance rows, all linear in the next velocity.
        centroid
            The object's centroid c_o (2,), m: the ZMP rows use the hull of ``robots``
            as the support polygon (fewer than three non-collinear robots: no ZMP rows).

        Returns
        -------
        SafetyResult
            ``command`` (2,); ``boundary`` is ``inf``.
        """
        t0 = time.perf_counter()
        Q = _points(robots, "robots", allow_empty=False)
        vn = _point(v_nom, "v_nom")
        obs = _points(obstacles, "obstacles")
        clearance = ObstacleClearance(Q, obs, self.rho, common=True)
        margins = (clearance.clearance, math.inf, math.inf)
        dyn = self._dynamics(dynamics)
        if dyn is not None:
            v = self._velocities(v_prev, (2,), "v_prev")
            r_f, r_d = dyn.friction_accel, dyn.drive_accel
            name = "friction" if r_f <= r_d else "drive"
            poly = AccelerationPolygon(v[None, :], min(r_f, r_d), dyn.polygon_sides, self.dt, name)
            limits: list[Any] = [poly]
            a_b = poly.inradius
            zmp = None
            if centroid is not None:
                zmp = self._zmp(Q, _point(centroid, "centroid"), v, dyn)
                if zmp is not None:
                    limits.append(zmp)
                    if zmp.braking_limit > 0:
                        a_b = min(a_b, zmp.braking_limit)
            return self._run_dynamic(
                vn, v, limits, [clearance], poly.limit, a_b, zmp, margins, t0, (2,)
            )
        if clearance.clearance - self.rho >= self._h_max:
            # every row implied by the box (min h = min dist - rho: rounding is monotone),
            # as qp_rows would find row by row: no rows
            rows = Rows(np.zeros((0, 2)), np.zeros(0), np.zeros(0))
        else:
            rows = clearance.qp_rows(2, self.rate, self._h_max)
        return self._run(vn, rows, margins, t0, shape=(2,))

    def filter_movers(
        self,
        Q: ArrayLike,
        U_nom: ArrayLike,
        polygon: ConvexPolygon,
        obstacles: ArrayLike,
        *,
        V_prev: ArrayLike | None = None,
        dynamics: DynamicsParams | None = None,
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
        V_prev
            (n, 2) previous velocities, m/s; needed with ``dynamics``.
        dynamics
            With enabled :class:`~mrs_convex.params.DynamicsParams`: every robot's drive
            polygon and the braking-aware keep-in, clearance and pair rows.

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
        n = P.shape[0]
        pairs = self._pairs.get(n)
        if pairs is None:
            pairs = self._pairs[n] = np.triu_indices(n, 1)
        keep_in = KeepIn(P, poly, self.safety.boundary_margin)
        clearance = ObstacleClearance(P, obs, self.rho)
        apart = PairClearance(P, self.rho, pairs)
        nv = 2 * n
        margins = (min(clearance.clearance, apart.clearance), keep_in.boundary, math.inf)
        dyn = self._dynamics(dynamics)
        if dyn is not None:
            V = self._velocities(V_prev, (n, 2), "V_prev")
            drive = AccelerationPolygon(V, dyn.drive_accel, dyn.polygon_sides, self.dt, "drive")
            return self._run_dynamic(
                U.ravel(), V.ravel(), [drive], [keep_in, clearance, apart], drive.limit,
                drive.inradius, None, margins, t0, (n, 2),
            )  # fmt: skip
        rows = stack_rows(
            [f.qp_rows(nv, self.rate, self._h_max) for f in (keep_in, clearance, apart)], nv
        )
        return self._run(U.ravel(), rows, margins, t0, shape=(n, 2))

    # -- internals ----------------------------------------------------------------------
    @staticmethod
    def _dynamics(dynamics: Any) -> DynamicsParams | None:
        if dynamics is None:
            return None
        if not isinstance(dynamics, DynamicsParams):
            raise InvalidInputError(
                f"dynamics must be DynamicsParams or None, got {type(dynamics).__name__}"
            )
        return dynamics if dynamics.enabled else None

    @staticmethod
    def _velocities(value: ArrayLike | None, shape: tuple[int, ...], name: str) -> FloatArray:
        if value is None:
            raise InvalidInputError(
                f"{name} (the previous velocity) is needed when dynamics are enabled"
            )
        v = _point(value, name) if shape == (2,) else _points(value, name, allow_empty=False)
        if v.shape != shape:
            raise InvalidInputError(f"{name} must have shape {shape}, got {v.shape}")
        return v

    def _zmp(
        self, Q: FloatArray, c_o: FloatArray, v: FloatArray, dyn: DynamicsParams
    ) -> ZmpLimit | None:
        """ZMP rows for the support hull of ``Q`` (cached: a rigid translation keeps it).

        A layout within ``1e-9`` m of the cached one (Euler rounding of the robots and
        c_o) reuses it, as :meth:`mrs_convex.sim.dynamics.MotionModel.zmp_rows` does.
        """
        rel = Q - c_o
        key = self._zmp_key
        if key is None or key.shape != rel.shape or float(np.abs(rel - key).max()) > 1e-9:
            idx = convex_hull(rel)
            val = None
            if idx.size >= 3:
                try:
                    hull = ConvexPolygon(rel[idx])
                except InvalidInputError:  # a sliver the polygon class rejects: no ZMP rows
                    hull = None
                if hull is not None:
                    val = (hull.inward_normals, -hull.offsets)  # depth of c_o (origin of rel)
            self._zmp_key, self._zmp_val = rel, val
        if self._zmp_val is None:
            return None
        normals, depth = self._zmp_val
        return ZmpLimit(v, normals, depth, dyn.com_height, dyn.gravity, dyn.zmp_margin, self.dt)

    def _run_dynamic(
        self,
        u_nom: FloatArray,
        v: FloatArray,
        limits: list[Any],
        barriers: list[Barrier],
        a_lim: float,
        a_brake: float,
        zmp: ZmpLimit | None,
        margins: tuple[float, float, float],
        t0: float,
        shape: tuple[int, ...],
    ) -> SafetyResult:
        """Stack the acceleration limits and the braking-aware barriers, then solve."""
        nv = u_nom.shape[0]
        vb = v.reshape(-1, 2)
        cap = math.sqrt(2.0) * self.v_max
        lim_rows = [f.qp_rows(nv, self.rate, self._h_max) for f in limits]
        model = Braking(vb, a_brake, self.dt * a_lim, self.dt, cap)
        brk = [BrakingBarrier(b, model).qp_rows(nv, self.rate, self._h_max) for b in barriers]
        rows = stack_rows(lim_rows + brk, nv)
        # Constraint generation on the polygon facets: the first solve keeps, per robot,
        # the three facets around the direction of u_nom - v (a projection onto a regular
        # polygon lands on one facet or a vertex); violated facets are added and the QP
        # re-solved. The subset is a relaxation, so an answer that satisfies every row
        # is the optimum of the full QP.
        # (Only for several robots: with one, the 16 rows cost DAQP less than the mask.)
        lazy = None
        n_rob = vb.shape[0]
        if n_rob > 1:
            sides = limits[0].sides
            d = (u_nom - v.ravel()).reshape(-1, 2)
            j0 = np.rint(np.arctan2(d[:, 1], d[:, 0]) * (sides / (2.0 * np.pi))).astype(np.intp)
            lazy = np.zeros(rows.count, dtype=bool)
            lazy[: n_rob * sides] = True
            base = np.arange(n_rob) * sides
            lazy[base + (j0 - 1) % sides] = False
            lazy[base + j0 % sides] = False
            lazy[base + (j0 + 1) % sides] = False
        info = _Dynamics(v.ravel(), a_brake, sum(r.count for r in lim_rows), zmp, lazy)
        return self._run(u_nom, rows, margins, t0, shape=shape, dyn=info)

    def _mover_rows(
        self,
        q: FloatArray,
        polygon: ConvexPolygon,
        clear: FloatArray,
        bal: tuple[FloatArray, FloatArray, FloatArray] | None,
    ) -> tuple[Rows, tuple[float, float, float]]:
        """The kinematic rows of :meth:`filter_mover` and its margins, in one pass.

        The rows, in this order, are those of ``stack_rows`` over ``KeepIn(q, polygon,
        boundary_margin, single=True)``, ``ObstacleClearance(q, clear, rho, single=True)``
        and ``BalanceCone(q, *bal)`` (:mod:`mrs_convex.barriers`), with the same
        floating-point operations; the barrier values are screened against the box
        (``h >= h_max``: implied) as plain floats, and the rows are built only when some
        barrier is near (``tests/test_safety.py`` checks the equality; the dynamic rows
        still build the families, which :class:`~mrs_convex.barriers.BrakingBarrier`
        wraps).
        """
        normals = polygon.inward_normals
        edge = edge_slack(q, polygon)  # = KeepIn.edge: q @ N.T - e, (1, k)
        diff, dist = pair_distances(q, clear)  # = ObstacleClearance.diff, .dist
        margin, rho, h_max = self.safety.boundary_margin, self.rho, self._h_max
        el, dl = edge.ravel().tolist(), dist.tolist()
        k, m = len(el), len(dl)
        # h of KeepIn, ObstacleClearance, BalanceCone, in stacking order
        h = [e - margin for e in el] + [d - rho for d in dl]
        bal_margin = math.inf
        if bal is not None:
            hb = (bal[0] @ q - bal[1]).tolist()  # = BalanceCone._h
            tb = bal[2].tolist()
            bal_margin = min(a + b for a, b in zip(hb, tb, strict=True))
            h += hb
        margins = (min(dl) if m else math.inf, min(el), bal_margin)
        keep = [i for i, v in enumerate(h) if v < h_max]
        if not keep:
            return Rows(np.zeros((0, 2)), np.zeros(0), np.zeros(0)), margins
        blocks = [normals, diff / np.maximum(dist, MIN_DIST)[:, None]]  # = compute_jacobian
        if bal is not None:
            blocks.append(bal[0])
        idx = np.array(keep, dtype=np.intp)
        hk = np.array(h)[idx]
        tight = None
        if bal is not None and keep[-1] >= k + m:  # balance rows come last
            sel = idx[idx >= k + m] - (k + m)
            t = np.zeros(idx.size)
            t[idx.size - sel.size :] = self.rate * bal[2][sel]  # = BalanceCone.slack
            tight = t if t.any() else None

        def label(i: int) -> str:
            r = keep[i]
            if r < k:
                return f"edge {r}"
            if r < k + m:
                return f"clearance of point {clear[r - k].tolist()}"
            return f"balance half-plane {r - k - m}"

        A = np.concatenate(blocks)[idx]
        return Rows(A, -self.rate * hk, hk, label, tight), margins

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

    def _cost(self, nv: int, n_slack: int) -> FloatArray:
        """The cost matrix diag(1, ..., 1, slack_weight) (cached per shape)."""
        key = (nv, n_slack)
        P = self._P.get(key)
        if P is None:
            P = np.eye(nv)
            if n_slack:
                P[nv - n_slack :, nv - n_slack :] *= self.safety.slack_weight
            self._P[key] = P
        return P

    def _solve_verified(
        self,
        f: FloatArray,
        A: FloatArray,
        b: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        n_slack: int,
    ) -> tuple[FloatArray | None, float, str, str]:
        """Solve ``min 1/2 x'Px + f'x s.t. Ax >= b, lb <= x <= ub`` with the backend,
        verify the answer against every row and bound, fall back once.

        Returns x (or ``None``), raw backend time, who answered, note.
        """
        tol = self.safety.verify_tol
        problem = qp.QPProblem(
            self._cost(f.shape[0], n_slack), f, -A if A.shape[0] else None,
            -b if A.shape[0] else None, lb=lb, ub=ub,
        )  # fmt: skip
        self._last_qp = problem
        raw = 0.0
        notes = []
        for backend in (self.backend, self._fallback):
            if backend is None:
                continue
            sol = backend.solve(problem)
            raw += sol.solve_time
            viol = problem.residual(sol.x)
            if viol <= tol:
                return sol.x, raw, backend.name, sol.status
            if sol.x is not None:
                logger.debug("%s answer fails verification by %.3g", backend.name, viol)
                notes.append(f"{backend.name}: answer violates constraints by {viol:.3g}")
            else:
                notes.append(f"{backend.name}: {sol.status}")
        return None, raw, "", "; ".join(notes)

    def _solve_generated(
        self,
        f: FloatArray,
        A: FloatArray,
        b: FloatArray,
        lb: FloatArray,
        ub: FloatArray,
        lazy: NDArray[np.bool_],
    ) -> tuple[FloatArray | None, float, str, str]:
        """:meth:`_solve_verified` on a working set of rows, adding the rows the answer
        violates until it satisfies all of them (each answer verified on its subset,
        the last one on every row)."""
        tol = self.safety.verify_tol
        active = ~lazy
        raw = 0.0
        for _ in range(8):
            x, t, who, note = self._solve_verified(f, A[active], b[active], lb, ub, 0)
            raw += t
            if x is None:  # a relaxation without an answer: the full QP has none either
                return None, raw, who, note
            gap = b - A @ x
            add = ~active & (gap > tol)
            if not add.any():
                if float(gap.max(initial=-math.inf)) <= tol:
                    return x, raw, who, note
                break  # pragma: no cover - active rows hold by verification
            active |= add
        x, t, who, note = self._solve_verified(f, A, b, lb, ub, 0)
        return x, raw + t, who, note

    def _run(
        self,
        u_nom: FloatArray,
        rows: Rows,
        margins: tuple[float, float, float],
        t0: float,
        shape: tuple[int, ...],
        dyn: _Dynamics | None = None,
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
            if dyn is not None:
                common.update(self._accel_and_zmp(u_nom, dyn))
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
        if dyn is not None and dyn.lazy is not None and dyn.lazy.any():
            x, raw, who, note = self._solve_generated(-u_nom, A, b, lb, ub, dyn.lazy)
        else:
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
        if x is None and dyn is not None:
            return self._brake(u_nom, rows, lb, ub, dyn, note, raw, common, t0, shape)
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
        if dyn is not None:
            common.update(self._accel_and_zmp(x, dyn))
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

    def _accel_and_zmp(self, u: FloatArray, dyn: _Dynamics) -> dict[str, float]:
        """The result's ``accel`` (largest |a_i|) and ``zmp`` (ZMP depth) at command ``u``."""
        if u.shape[0] == 2:  # one velocity: plain floats
            ax = (float(u[0]) - float(dyn.v[0])) / self.dt
            ay = (float(u[1]) - float(dyn.v[1])) / self.dt
            out = {"accel": math.hypot(ax, ay)}
            if dyn.zmp is not None:
                out["zmp"] = dyn.zmp.zmp_margin(np.array([ax, ay]))
            return out
        a = (u - dyn.v).reshape(-1, 2) / self.dt
        return {"accel": float(np.sqrt(np.vecdot(a, a)).max())}

    def _brake(
        self,
        u_nom: FloatArray,
        rows: Rows,
        lb: FloatArray,
        ub: FloatArray,
        dyn: _Dynamics,
        note: str,
        raw: float,
        common: dict[str, Any],
        t0: float,
        shape: tuple[int, ...],
    ) -> SafetyResult:
        """No command satisfies every row: brake at a_b along the previous velocity.

        This is the first step of the braking path the last accepted command certified
        (:class:`~mrs_convex.barriers.BrakingBarrier`): every robot's velocity shrinks by
        ``a_b dt`` along itself (to zero when slower). The command is checked against
        the acceleration rows and the speed box; the reason names the rows it cannot
        meet (and any barrier already negative).
        """
        v = dyn.v.reshape(-1, 2)
        speed = np.sqrt(np.vecdot(v, v))
        keep = np.clip(1.0 - dyn.a_brake * self.dt / np.maximum(speed, 1e-300), 0.0, 1.0)
        cmd = (v * keep[:, None]).ravel()
        gap = rows.b - rows.A @ cmd
        tol = self.safety.verify_tol
        limit_viol = float(gap[: dyn.n_limit].max()) if dyn.n_limit else 0.0
        box_viol = max(float((lb - cmd).max()), float((cmd - ub).max()))
        conflict = [rows.label(int(i)) for i in np.flatnonzero(gap > tol)]
        negative = [
            f"{rows.label(int(i))} (h = {rows.h[i]:.3g})" for i in np.flatnonzero(rows.h < 0)
        ]
        reason = (
            f"no verified command ({note}); braking at {dyn.a_brake:.3g} m/s^2; "
            f"rows braking cannot meet: {', '.join(conflict[:5]) or 'none'}"
        )
        if len(conflict) > 5:
            reason += f" and {len(conflict) - 5} more"
        if negative:
            reason += "; barriers negative now: " + ", ".join(negative[:5])
        if limit_viol > tol or box_viol > tol:
            reason += (
                f"; the braking command itself violates the acceleration limits by "
                f"{max(limit_viol, box_viol):.3g} (the state is already outside them)"
            )
        logger.debug("safety brake: %s", reason)
        delta = cmd - u_nom
        common.update(self._accel_and_zmp(cmd, dyn))
        return SafetyResult(
            cmd.reshape(shape),
            bool(np.any(delta != 0)),
            float(np.sqrt(delta @ delta)),
            time.perf_counter() - t0,
            "brake",
            reason,
            solve_time=raw,
            **common,
        )
