"""Global optimality for small teams: Eq. 2.12 / 3.2 by spatial branch and bound (SCIP).

The formation problem is nonconvex (Eq. 2.1 is maximised, Eq. 2.10 and 3.1 keep points
*apart*), so SCP and SLSQP only reach local optima. For a few robots SCIP (through
``pyscipopt``, the optional extra ``mrs_convex[global]``) solves it to global optimality
and returns a *certified upper bound*: no feasible formation has a larger Eq. 2.1.

Formulation (coordinates relative to c_o, ``p_i = q_i - c_o``)
------------------------------------------------------------------
Robots are interchangeable, so without loss of generality they are **labelled in
angular order**: robot 1 is the first counter-clockwise from the +x ray through c_o and
the angles ``theta_i`` in [0, 2 pi) are non-decreasing. Then the edges of Eq. 2.2-2.3
join robots i and i+1 (and n and 1), and the objective needs no sorting. The order is
written with binaries ``s_i`` ("robot i is in the upper half-plane, theta_i in [0, pi]"):

* ``s_1 >= s_2 >= ... >= s_n`` (the upper robots come first),
* ``s_i = 1 => y_i >= 0`` and ``s_i = 0 => y_i <= 0`` (big-M on the bounding box),
* ``x_i y_{i+1} - y_i x_{i+1} >= 0`` for i = 1..n-1 (consecutive robots turn
  counter-clockwise, by less than pi).

Inside one half-plane a non-negative cross product means a non-decreasing angle, and the
single switch from the upper to the lower half-plane makes the sequence go round
**exactly once** (a labelling that winds twice would have to re-enter the upper half
plane, which the monotone ``s`` forbids). Eq. 2.11 puts c_o inside the convex hull of
the robots, so no angular gap of a feasible formation exceeds pi and the labelled
constraints hold for it; the closing edge (n, 1) needs no constraint. (Robots exactly on
the x axis admit degenerate labellings too; they only enlarge the model, so the bound
stays valid.) This removes the n! relabellings (including the n cyclic rotations) of
each formation and loses none: every feasible formation, labelled by its angle in
[0, 2 pi) from the +x ray (:func:`model_order`), satisfies it.

The edge distances get **auxiliary variables**: for edge i (robots i and i+1, and n
and 1) a distance ``D_i`` and a normal ``n_i`` with

* ``n_i . p_i = D_i`` and ``n_i . p_{i+1} = D_i`` (bilinear: ``n_i`` is perpendicular
  to the edge and ``D_i`` is the offset of the edge's line from c_o along it),
* ``||n_i||^2 <= 1`` (convex), ``D_i >= 0``.

Then ``D_i = ||n_i|| d_ce_i <= d_ce_i`` (Eq. 2.2-2.3 with c_o = 0:
``d_ce = |p_i x p_{i+1}| / ||p_{i+1} - p_i||``), with equality for the unit normal
pointing from c_o to the line, so maximising drives every ``D_i`` to ``d_ce_i``; the
absolute value of Eq. 2.3 needs no case split (the normal may point either way), which
matters for the closing edge, whose cross product may have either sign. (A first
version with edge lengths ``L_i >= ||p_{i+1} - p_i||`` and ``D_i L_i <= p_i x p_{i+1}``
was 3x slower in SCIP.) The objective is the epigraph
``t <= sum_i D_i + w sum_i ||p_i||^2`` (Eq. 2.1, 2.6), maximised. The constraints are
Eq. 2.8 (half-planes of the eroded object, linear), Eq. 2.10
(``||p_a - p_b||^2 >= d_r^2``, nonconvex), Eq. 3.1 (the same to each faulty robot) and
Eq. 2.11 (``sum_i p_i = 0``); the box of the object bounds ``p``.

SCIP's dual bound is valid for this model up to its feasibility tolerance (1e-9 here,
far below the 1e-6 m residual the package accepts). The returned formation is the best
of the warm start (the SCP answer) and SCIP's incumbent, polished by SCP so that it
passes the package's own residual check; its objective is re-evaluated by
:func:`~.problem.formation_objective`, and ``gap = (bound - objective) / objective``.

Measured on the 2-core Xeon of the README (``mrs-convex bench formation --sizes 4,5,6
--instances 10 --methods global``, other jobs running, SCP warm start included): median
4.5 s at n = 4, 12.3 s at n = 5, 30.7 s at n = 6, every instance closed to a gap below
1e-9 except one at n = 6 that hit the 60 s limit (gap 1.7e-2). On an idle machine n = 3
takes about 0.5 s, n = 4 1-2 s, n = 6 about 8 s. Beyond n = 6 expect the time limit.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError, SolverError
from .problem import VERIFY_TOL, FormationProblem, formation_objective

__all__ = [
    "BACKEND",
    "FormationBound",
    "GlobalRun",
    "certify",
    "global_solve",
    "model_order",
    "relative_gap",
    "scip_available",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

BACKEND = "pyscipopt:SCIP"
#: SCIP's feasibility tolerance on the model (its default 1e-6 is the package's residual).
SCIP_FEASTOL = 1e-9


def scip_available() -> bool:
    """Whether ``pyscipopt`` (the extra ``mrs_convex[global]``) can be imported."""
    try:
        import pyscipopt  # noqa: F401
    except ImportError:
        return False
    return True


def _import_scip() -> Any:
    try:
        import pyscipopt
    except ImportError as exc:
        raise SolverError(
            "method='global' needs pyscipopt: pip install 'mrs_convex[global]'",
            backend=BACKEND,
        ) from exc
    return pyscipopt


@dataclass
class GlobalRun:
    """Outcome of one SCIP solve.

    Attributes
    ----------
    positions
        (n, 2) best formation SCIP holds (its incumbent, possibly the warm start), in
        the model's labelling, or ``None``.
    bound
        Certified upper bound on Eq. 2.1 (SCIP's dual bound), ``inf`` if none.
    status
        SCIP's status (``"optimal"``, ``"timelimit"``, ``"gaplimit"``, ...).
    nodes
        Branch-and-bound nodes.
    solve_time
        Seconds inside SCIP.
    warm_accepted
        Whether SCIP accepted the warm start as feasible.
    """

    positions: FloatArray | None
    bound: float
    status: str
    nodes: int
    solve_time: float
    warm_accepted: bool
    extra: dict[str, Any] = field(default_factory=dict)


def model_order(positions: ArrayLike, centroid: ArrayLike) -> NDArray[np.intp]:
    """The labelling of the model: by angle in [0, 2 pi) from the +x ray, nearer first."""
    q = np.asarray(positions, dtype=float)
    rel = q - np.asarray(centroid, dtype=float)
    ang = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), 2 * np.pi)
    ang = np.where(ang >= 2 * np.pi, 0.0, ang)
    r2 = np.einsum("ij,ij->i", rel, rel)
    return np.lexsort((q[:, 1], q[:, 0], r2, ang))


def _aux_values(p: FloatArray) -> dict[str, Any]:
    """Values of the auxiliary variables at relative positions ``p`` (model order):
    ``s`` (half-plane binaries), ``normal`` (unit normals of the edges, pointing from
    c_o to the edge line) and ``D`` (= n_i . p_i, the d_ce of Eq. 2.3)."""
    nxt = np.roll(p, -1, axis=0)
    e = nxt - p
    normal = np.column_stack([e[:, 1], -e[:, 0]]) / np.linalg.norm(e, axis=1)[:, None]
    side = np.einsum("ij,ij->i", normal, p)
    normal = np.where((side < 0)[:, None], -normal, normal)
    dce = np.einsum("ij,ij->i", normal, p)
    ang = np.mod(np.arctan2(p[:, 1], p[:, 0]), 2 * np.pi)
    s = (ang <= np.pi).astype(float)
    # the monotone pattern of the binaries (robots exactly on the -x ray may be either)
    for i in range(1, len(s)):
        if s[i] > s[i - 1]:
            s[i] = s[i - 1]
    return {"normal": normal, "D": dce, "s": s}


def global_solve(
    problem: FormationProblem,
    warm: ArrayLike | None = None,
    *,
    time_limit: float = 60.0,
    gap: float = 1e-7,
    fixed: ArrayLike | None = None,
) -> GlobalRun:
    """Solve the model of the module docstring with SCIP.

    Parameters
    ----------
    problem
        The instance (Eq. 2.12, or Eq. 3.2 with faulty robots).
    warm
        (n, 2) feasible formation given to SCIP as its first incumbent.
    time_limit
        Seconds; on the limit the best bound reached is returned (status
        ``"timelimit"``).
    gap
        Relative gap at which SCIP stops (``limits/gap``).
    fixed
        (n, 2) positions to fix the robots at (labelled by :func:`model_order`): SCIP
        then optimises the auxiliary variables only, and ``bound`` is the model's value
        of that formation (a check of the formulation against Eq. 2.1).

    Raises
    ------
    SolverError
        pyscipopt missing, or SCIP raising.
    """
    scip = _import_scip()
    time_limit, gap = check_limits(time_limit, gap)
    n = problem.n
    c = problem.centroid
    w = float(problem.params.w)
    d_r = float(problem.params.d_r)
    verts = problem.polygon.vertices - c
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    r_max = float(np.max(np.linalg.norm(verts, axis=1)))  # d_ce <= ||p_i|| <= r_max
    normals = problem.normals
    offsets = problem.offsets - normals @ c  # half-planes for p = q - c_o
    faulty = problem.faulty - c

    model = scip.Model("formation")
    model.hideOutput()
    model.setParam("limits/time", float(time_limit))
    model.setParam("limits/gap", float(gap))
    # with the robots fixed only the formulation of Eq. 2.1 is being checked: the
    # package's own residual tolerance is then the fair feasibility tolerance
    model.setParam("numerics/feastol", SCIP_FEASTOL if fixed is None else VERIFY_TOL)
    model.setParam("randomization/randomseedshift", 0)
    xlo, xhi = np.full(n, lo[0]), np.full(n, hi[0])
    ylo, yhi = np.full(n, lo[1]), np.full(n, hi[1])
    if fixed is not None:
        qf = np.asarray(fixed, dtype=float)
        pf = (qf - c)[model_order(qf, c)]
        xlo = xhi = pf[:, 0]
        ylo = yhi = pf[:, 1]
    x = [model.addVar(f"x{i}", lb=float(xlo[i]), ub=float(xhi[i])) for i in range(n)]
    y = [model.addVar(f"y{i}", lb=float(ylo[i]), ub=float(yhi[i])) for i in range(n)]
    s = [model.addVar(f"s{i}", vtype="B") for i in range(n)]
    dce = [model.addVar(f"D{i}", lb=0.0, ub=r_max) for i in range(n)]
    t = model.addVar("t", lb=-model.infinity(), ub=model.infinity())
    # Eq. 2.8: N (p_i + c_o) >= e (+ margin)
    for i in range(n):
        for j in range(normals.shape[0]):
            model.addCons(normals[j, 0] * x[i] + normals[j, 1] * y[i] >= float(offsets[j]))
    # Eq. 2.11
    model.addCons(scip.quicksum(x) == 0)
    model.addCons(scip.quicksum(y) == 0)
    # Eq. 2.10 and 3.1 (nonconvex)
    for a in range(n):
        for b in range(a + 1, n):
            model.addCons((x[a] - x[b]) ** 2 + (y[a] - y[b]) ** 2 >= d_r * d_r)
        for f in faulty:
            model.addCons((x[a] - float(f[0])) ** 2 + (y[a] - float(f[1])) ** 2 >= d_r * d_r)
    # angular labelling, exactly one turn
    for i in range(n):
        model.addCons(y[i] >= float(lo[1]) * (1 - s[i]))
        model.addCons(y[i] <= float(hi[1]) * s[i])
        if i + 1 < n:
            model.addCons(s[i] >= s[i + 1])
            model.addCons(x[i] * y[i + 1] - y[i] * x[i + 1] >= 0)
    # edge distances (Eq. 2.2-2.3): D_i = n_i . p_i = n_i . p_{i+1}, ||n_i|| <= 1
    nx = [model.addVar(f"nx{i}", lb=-1.0, ub=1.0) for i in range(n)]
    ny = [model.addVar(f"ny{i}", lb=-1.0, ub=1.0) for i in range(n)]
    for i in range(n):
        j = (i + 1) % n
        model.addCons(nx[i] * nx[i] + ny[i] * ny[i] <= 1.0)
        model.addCons(nx[i] * x[i] + ny[i] * y[i] == dce[i])
        model.addCons(nx[i] * x[j] + ny[i] * y[j] == dce[i])
    # Eq. 2.1 (epigraph)
    model.addCons(
        t <= scip.quicksum(dce) + w * scip.quicksum(x[i] * x[i] + y[i] * y[i] for i in range(n))
    )
    model.setObjective(t, "maximize")

    warm_ok = False
    if warm is not None:
        q = np.asarray(warm, dtype=float)
        p = (q - c)[model_order(q, c)]
        aux = _aux_values(p)
        sol = model.createSol()
        for i in range(n):
            model.setSolVal(sol, x[i], float(p[i, 0]))
            model.setSolVal(sol, y[i], float(p[i, 1]))
            model.setSolVal(sol, s[i], float(aux["s"][i]))
            model.setSolVal(sol, nx[i], float(aux["normal"][i, 0]))
            model.setSolVal(sol, ny[i], float(aux["normal"][i, 1]))
            model.setSolVal(sol, dce[i], float(aux["D"][i]))
        model.setSolVal(sol, t, float(formation_objective(q, c, w)) - 1e-9)
        try:
            warm_ok = bool(model.addSol(sol, free=True))
        except Exception as exc:  # pyscipopt raises plain Exception subclasses
            log.debug("warm start rejected by SCIP: %s", exc)
    t0 = time.perf_counter()
    try:
        model.optimize()
    except Exception as exc:  # SCIP errors surface as generic exceptions
        raise SolverError(f"SCIP raised {type(exc).__name__}: {exc}", backend=BACKEND) from exc
    solve_time = time.perf_counter() - t0
    status = str(model.getStatus())
    bound = float(model.getDualbound())
    positions = None
    if model.getNSols() > 0:
        best = model.getBestSol()
        positions = c + np.array(
            [[model.getSolVal(best, x[i]), model.getSolVal(best, y[i])] for i in range(n)]
        )
    if status == "infeasible":
        bound = -math.inf
    return GlobalRun(
        positions=positions,
        bound=bound,
        status=status,
        nodes=int(model.getNNodes()),
        solve_time=solve_time,
        warm_accepted=warm_ok,
        extra={"primal": float(model.getPrimalbound()) if model.getNSols() else None},
    )


def relative_gap(bound: float, objective: float) -> float:
    """``(bound - objective) / |objective|`` clipped at 0 (``inf`` without a bound)."""
    if not math.isfinite(bound):
        return math.inf
    return max(0.0, (bound - objective) / max(abs(objective), 1e-300))


def verified(problem: FormationProblem, q: FloatArray | None) -> bool:
    """Whether ``q`` passes the package's residual check (Eq. 2.8, 2.10, 2.11, 3.1)."""
    return q is not None and problem.max_violation(q) <= VERIFY_TOL


@dataclass
class FormationBound:
    """A certified bound on Eq. 2.12 / 3.2 and how far a given formation is from it.

    Attributes
    ----------
    bound
        Certified upper bound on Eq. 2.1 over every feasible formation.
    objective
        Eq. 2.1 at the formation being scored (the given one, or the best found).
    gap
        ``(bound - objective) / objective`` (``inf`` if ``positions`` is infeasible).
    best_objective, best_positions
        The best verified formation known after the solve (SCIP's incumbent polished by
        SCP, the SCP default, or the given formation).
    status
        SCIP's status (``"optimal"`` when it closed its gap, ``"timelimit"``, ...).
    max_violation
        Residual of the scored formation (m); above 1e-6 it is not feasible.
    nodes, time
        Branch-and-bound nodes and wall seconds.
    """

    bound: float
    objective: float
    gap: float
    best_objective: float
    best_positions: FloatArray
    status: str
    max_violation: float
    nodes: int
    time: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able view."""
        return {
            "bound": float(self.bound),
            "objective": float(self.objective),
            "gap": float(self.gap),
            "best_objective": float(self.best_objective),
            "best_positions": np.asarray(self.best_positions).tolist(),
            "status": self.status,
            "max_violation": float(self.max_violation),
            "nodes": int(self.nodes),
            "time": float(self.time),
        }


def check_limits(time_limit: Any, gap: Any) -> tuple[float, float]:
    """Validate the ``time_limit`` (s) and relative ``gap`` of the global mode."""
    if (
        isinstance(time_limit, bool)
        or not isinstance(time_limit, int | float | np.floating | np.integer)
        or not math.isfinite(time_limit)
        or time_limit <= 0
    ):
        raise InvalidInputError(
            f"time_limit must be a positive number of seconds, got {time_limit!r}"
        )
    if (
        isinstance(gap, bool)
        or not isinstance(gap, int | float | np.floating | np.integer)
        or not 0 <= gap < 1
    ):
        raise InvalidInputError(f"gap must be a relative gap in [0, 1), got {gap!r}")
    return float(time_limit), float(gap)


def certify(
    problem: FormationProblem,
    warm: FloatArray,
    *,
    backend: str | None,
    time_limit: float,
    gap: float,
) -> tuple[GlobalRun, FloatArray, float]:
    """SCIP from the verified ``warm`` formation, then SCP polish of SCIP's incumbent.

    Returns
    -------
    run, positions, objective
        SCIP's outcome, and the best verified formation among ``warm`` and the polished
        incumbent with its Eq. 2.1 value.
    """
    from .scp import make_subproblem, scp_from_start

    run = global_solve(problem, warm, time_limit=time_limit, gap=gap)
    best_q = np.asarray(warm, dtype=float)
    best_f = formation_objective(best_q, problem.centroid, problem.params.w)
    if run.positions is not None:
        sub = make_subproblem(problem, backend)
        polished = scp_from_start(problem, run.positions, sub)
        if verified(problem, polished.positions) and polished.objective > best_f:
            best_q = np.asarray(polished.positions, dtype=float)
            best_f = formation_objective(best_q, problem.centroid, problem.params.w)
    if run.status == "infeasible":  # pragma: no cover - contradicts the verified warm start
        raise SolverError(
            "SCIP reports the formation problem infeasible although a verified formation "
            f"exists (objective {best_f:.9g}); numerical trouble in the model",
            backend=BACKEND,
        )
    return run, best_q, best_f
