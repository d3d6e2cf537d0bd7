"""Optimal formation of the robots under the object (thesis Sec. 2.2 and 3.1).

:func:`solve_formation` maximises Eq. 2.1 subject to Eq. 2.8, 2.10, 2.11 (and Eq. 3.1
for faulty robots): Eq. 2.12, or Eq. 3.2 in reconfiguration.

Methods and backends
--------------------
``method="scp"`` (default)
    Sequential convex programming (:mod:`.scp`). ``backend`` picks the subproblem
    solver: ``"qpsolvers:<name>"`` (numpy matrices through qpsolvers; default
    ``"qpsolvers:daqp"`` up to 40 robots and ``"qpsolvers:piqp"`` above, the fastest
    measured) or ``"cvxpy:<SOLVER>"`` (one DPP cvxpy
    Problem re-solved; ``"cvxpy"`` alone means ``"cvxpy:CLARABEL"``). A bare solver name
    resolves to qpsolvers first, then cvxpy.
``method="slsqp"``
    scipy SLSQP on the exact nonconvex problem, the thesis's SQP (:mod:`.sqp`);
    backend ``"scipy:SLSQP"`` (the only one).
``method="global"``
    A certificate for small teams (:mod:`.global_opt`): the SCP default's answer
    warm-starts SCIP (``pyscipopt``, extra ``mrs_convex[global]``), which solves Eq. 2.12
    / 3.2 by spatial branch and bound; the result carries ``bound`` (certified upper
    bound on Eq. 2.1) and ``gap``. ``time_limit`` (s, default 60) stops it with the best
    bound reached. Closes within a minute up to about n = 6 on a 2-core machine (9 of
    10 benchmark instances at n = 6, every one at n = 4 and 5).

:func:`bound` scores a formation found elsewhere: the certified bound and its gap.

Starts
------
``starts=None`` is the *quality* default, :func:`default_starts` (n): 30 starts up to
20 robots, 12 from 21 to 40, 16 from 41 to 60, fewer above (1 at n = 100) so that n = 100 solves in
about a second. ``starts=k`` runs exactly ``k`` starts. The start set is deterministic
(:func:`~.problem.structured_starts`: up to 20 robots scaled/rotated copies of the
object's shape and of a circle about c_o, nested rings, then random formations from
``seed``; above 20 robots nested rings, hexagonal packings clipped to the object
boundary first, and random formations); with ``initial=``, the given positions are
start 0 (labelled ``"initial"``). From 21 to 60 robots the quality default then polishes
the three best distinct results by iterated local search (:mod:`.polish`:
:func:`default_kicks` SCP runs from four kinds of perturbation, labelled ``"kick(k)"``,
then one full-tolerance run from the best, ``"refine(<label>)"``). The result's
``start`` names the winner.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InfeasibleError, InvalidInputError, SolverError
from ..geometry import ConvexPolygon, as_points
from ..params import FormationParams
from .global_opt import FormationBound
from .polish import SEARCH_FTOL, perturbation_polish, refine_best
from .problem import (
    LARGE_TEAM_N,
    VERIFY_TOL,
    FormationProblem,
    FormationResult,
    constraint_residuals,
    formation_objective,
    formation_order,
    packing_bound,
    structured_starts,
)

__all__ = [
    "FormationBound",
    "FormationProblem",
    "FormationResult",
    "bound",
    "constraint_residuals",
    "default_starts",
    "formation_objective",
    "formation_order",
    "packing_bound",
    "solve_formation",
]

log = logging.getLogger(__name__)

METHODS = ("scp", "slsqp", "global")
#: Defaults of the global mode: seconds, and the relative gap at which SCIP stops.
GLOBAL_TIME_LIMIT = 60.0
GLOBAL_GAP = 1e-7


#: Upper bound on ``starts``: beyond it a call would run for minutes to hours (a typo,
#: not a request); the quality default uses at most 30.
MAX_STARTS = 1000


def default_starts(n_robots: int) -> int:
    """The quality default number of starts for ``n_robots`` robots.

    30 starts for n <= 20 (measured at n = 12 on 20 benchmark instances: 10 starts reach
    >= 0.999 of the 30-start SLSQP optimum on 85 %, 20 on 95 %, 30 on 100 %; with 30,
    ``mrs-convex bench formation --sizes 12 --instances 20`` gave a median 97 ms against
    11.5 s for 30-start SLSQP); from 21 to 60 robots the large-team start set
    (:func:`~.problem.large_team_starts`), 12 starts up to 40 robots and 16 from 41 to
    60, each followed by :func:`default_kicks` perturbation-polish runs (at n = 50 on
    20 benchmark instances, 16 starts reached >= 0.999 of 30-start IPOPT on 19 against
    18 with 12, for 15 % more time; at n = 30 12 starts already reach 19 of 20 and the
    time budget is tighter); then ``max(1, ceil(100 / n))`` (1 at n = 100, the nested
    rings, so that n = 100 stays within 2 s; each further start costs about 0.6 s there).
    """
    if n_robots <= LARGE_TEAM_N:
        return 30
    if n_robots <= 40:
        return 12
    if n_robots <= 60:
        return 16
    return max(1, math.ceil(100 / n_robots))


def default_kicks(n_robots: int) -> int:
    """Perturbation-polish runs of the quality default: 0 up to 20 robots (the
    formations of small teams are unchanged), 48 from 21 to 60, 0 above (time budget
    of n = 100).

    Measured against the best of 30-start IPOPT (CasADi) on the benchmark's random
    objects (20 instances per size, 2-core Xeon): 48 kicks of the four moves of
    :mod:`.polish` reached >= 0.999 of it on 19 of 20 at n = 30 (24 Gaussian kicks: 16)
    and, after 16 starts, 19 of 20 at n = 50 (12 starts and 24 kicks: 15), in 1.4x
    (n = 30) and 1.7x (n = 50) the former CPU time. More kicks did not help the worst
    n = 50 instance (0.99808 with 48, 64 or 80).
    """
    if n_robots <= LARGE_TEAM_N or n_robots > 60:
        return 0
    return 48


def solve_formation(
    polygon: ConvexPolygon | ArrayLike,
    n_robots: int,
    *,
    faulty: ArrayLike | None = None,
    params: FormationParams | None = None,
    method: str = "scp",
    backend: str | None = None,
    starts: int | None = None,
    seed: int = 0,
    initial: ArrayLike | None = None,
    time_limit: float | None = None,
    gap: float | None = None,
) -> FormationResult:
    """Optimal formation of ``n_robots`` robots under ``polygon`` (Eq. 2.12 / 3.2).

    Parameters
    ----------
    polygon
        The object: a :class:`~mrs_convex.geometry.ConvexPolygon` or (k, 2) vertices, m.
    n_robots
        Number of robots to place (the healthy ones, in reconfiguration), >= 3.
    faulty
        (m, 2) positions of faulty robots, fixed obstacles at distance >= d_r (Eq. 3.1).
    params
        :class:`~mrs_convex.params.FormationParams` (Table 2.1 by default): d_r, w,
        margin (inward distance from the boundary, 0 = Eq. 2.8).
    method
        ``"scp"`` (sequential convex programming, default), ``"slsqp"`` (the
        thesis's SQP, the baseline) or ``"global"`` (SCIP, certified; small teams).
    backend
        For ``"scp"`` (and the SCP stages of ``"global"``): ``"qpsolvers:<name>"``
        (default ``"qpsolvers:daqp"``, or ``"qpsolvers:piqp"`` above 40 robots) or
        ``"cvxpy:<SOLVER>"`` (e.g. ``"cvxpy:CLARABEL"``). For ``"slsqp"``: ``None`` or
        ``"scipy:SLSQP"``.
    starts
        Number of starts; ``None`` = :func:`default_starts` (quality mode).
    seed
        Seed of the random starts (the result is deterministic given it).
    initial
        (n, 2) starting positions (reconfiguration: the survivors' current positions),
        used as start 0. They need not satisfy Eq. 2.11: feasibility is restored first.
    time_limit
        ``method="global"`` only: seconds for SCIP (default 60); on the limit the best
        formation and the best bound reached are returned (``status="time_limit"``).
    gap
        ``method="global"`` only: relative gap at which SCIP stops (default 1e-7).

    Returns
    -------
    FormationResult
        The best verified formation over all starts; ``objective`` is Eq. 2.1 (being
        maximised), ``max_violation`` the independent residual (<= 1e-6 m). With
        ``method="global"`` also ``bound`` and ``gap`` (``status`` ``"optimal"`` when
        the gap is closed).

    Raises
    ------
    InvalidInputError
        Bad polygon, count, array shape, method, backend, starts or seed.
    InfeasibleError
        Fewer than 3 robots; more robots than fit at d_r (packing bound); faulty robots
        or the margin leave no room; or no start reached a feasible formation. The
        message names n, d_r and the object's size.
    SolverError
        The backend failed on every start (the message names the backend), or
        ``method="global"`` without pyscipopt installed.
    """
    t_start = time.perf_counter()
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise InvalidInputError(f"method must be one of {METHODS}, got {method!r}")
    method = method.lower()
    if method == "global":
        return _solve_global(
            polygon, n_robots, faulty=faulty, params=params, backend=backend,
            starts=starts, seed=seed, initial=initial, time_limit=time_limit, gap=gap,
        )  # fmt: skip
    if time_limit is not None or gap is not None:
        raise InvalidInputError(f"time_limit and gap apply to method='global' only, not {method!r}")
    if starts is not None and (
        isinstance(starts, bool)
        or not isinstance(starts, int | np.integer)
        or not 1 <= starts <= MAX_STARTS
    ):
        raise InvalidInputError(
            f"starts must be an integer from 1 to {MAX_STARTS} or None (quality default),"
            f" got {starts!r}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidInputError(f"seed must be a non-negative integer, got {seed!r}")
    problem = FormationProblem.create(polygon, n_robots, faulty=faulty, params=params)
    n = problem.n
    q_init = None
    if initial is not None:
        q_init = as_points(initial, "initial")
        if q_init.shape[0] != n:
            raise InvalidInputError(
                f"initial must have shape ({n}, 2) for n_robots = {n}, got {q_init.shape}"
            )
    count = default_starts(n) if starts is None else int(starts)
    start_list = structured_starts(problem, count - (q_init is not None), seed=int(seed))
    if q_init is not None:
        start_list.insert(0, ("initial", q_init))
    start_list = start_list[:count]

    if method == "scp":
        from .scp import make_subproblem, scp_from_start

        t0 = time.perf_counter()
        sub = make_subproblem(problem, backend)
        backend_name = sub.name
        build0 = time.perf_counter() - t0 - sub.times.build  # construction outside times
        kicks = default_kicks(n) if starts is None else 0
        scp_opts = {"ftol": SEARCH_FTOL} if kicks else {}
        runs = []
        for label, q0 in start_list:
            run = scp_from_start(problem, q0, sub, **scp_opts)
            runs.append((label, run))
        if kicks:
            # large-team quality path (polish module docstring): the multi-start above
            # ran at the search tolerance, then kicks, then one full-tolerance refine
            runs += perturbation_polish(problem, runs, sub, kicks, int(seed))
            runs += refine_best(problem, runs, sub)
        times = {
            "build": sub.times.build + max(build0, 0.0),
            "solve": sub.times.solve,
        }
    else:
        from .sqp import BACKEND, slsqp_from_start

        if backend is not None and (
            not isinstance(backend, str) or backend not in (BACKEND, "scipy", "SLSQP", "slsqp")
        ):
            raise InvalidInputError(
                f"method 'slsqp' has the single backend {BACKEND!r}, got {backend!r}"
            )
        backend_name = BACKEND
        runs = []
        solve_t = 0.0
        for label, q0 in start_list:
            run = slsqp_from_start(problem, q0)
            solve_t += run.solve_time
            runs.append((label, run))
        times = {"build": 0.0, "solve": solve_t}

    summary: list[dict[str, Any]] = []
    best: tuple[float, str, Any] | None = None
    for label, run in runs:
        viol = None if run.positions is None else problem.max_violation(run.positions)
        ok = viol is not None and viol <= VERIFY_TOL
        summary.append(
            {
                "start": label,
                "objective": float(run.objective) if ok else None,
                "iterations": int(run.iterations),
                "status": run.status,
                "verified": bool(ok),
            }
        )
        if ok and (best is None or run.objective > best[0] + 1e-12):
            best = (run.objective, label, run)
    if best is None:
        reasons = sorted({s["status"] for s in summary})
        backend_failed = [r for r in reasons if "failed" in r and "restoration" not in r]
        msg = (
            f"no feasible formation found from {len(runs)} start(s) for n = {n} robots at "
            f"d_r = {problem.params.d_r} m (object {problem.size_text}; "
            f"{len(problem.faulty)} faulty robot(s)); start outcomes: {reasons}"
        )
        if method == "scp" and sub.times.errors and sub.times.errors == sub.times.calls:
            raise SolverError(
                f"every call to the backend raised ({sub.last_error}); {msg}", backend=backend_name
            ) from sub.last_exception
        if backend_failed and all("backend_failed" in s["status"] for s in summary):
            raise SolverError(msg, backend=backend_name)
        raise InfeasibleError(msg)
    _, label, run = best
    q = np.asarray(run.positions, dtype=float)
    residuals = constraint_residuals(q, problem)
    total = time.perf_counter() - t_start
    times["total"] = total
    log.info(
        "formation n=%d %s/%s: objective %.6g from start %s in %.3f s",
        n,
        method,
        backend_name,
        run.objective,
        label,
        total,
    )
    return FormationResult(
        positions=q,
        objective=formation_objective(q, problem.centroid, problem.params.w),
        max_violation=max(residuals.values()),
        iterations=int(run.iterations),
        status=run.status,
        method=method,
        backend=backend_name,
        start=label,
        times=times,
        residuals=residuals,
        starts=summary,
    )


def _solve_global(
    polygon: ConvexPolygon | ArrayLike,
    n_robots: int,
    *,
    faulty: ArrayLike | None,
    params: FormationParams | None,
    backend: str | None,
    starts: int | None,
    seed: int,
    initial: ArrayLike | None,
    time_limit: float | None,
    gap: float | None,
) -> FormationResult:
    """``method="global"``: the SCP default, then SCIP warm-started with it."""
    from .global_opt import BACKEND, certify, check_limits, relative_gap

    t_start = time.perf_counter()
    limit, gap_tol = check_limits(
        GLOBAL_TIME_LIMIT if time_limit is None else time_limit,
        GLOBAL_GAP if gap is None else gap,
    )
    from .global_opt import _import_scip

    _import_scip()  # fail before the SCP stage when pyscipopt is missing
    local = solve_formation(
        polygon, n_robots, faulty=faulty, params=params, method="scp", backend=backend,
        starts=starts, seed=seed, initial=initial,
    )  # fmt: skip
    problem = FormationProblem.create(polygon, n_robots, faulty=faulty, params=params)
    run, q, f = certify(problem, local.positions, backend=backend, time_limit=limit, gap=gap_tol)
    rel = relative_gap(run.bound, f)
    closed = run.status in ("optimal", "gaplimit") or rel <= gap_tol
    residuals = constraint_residuals(q, problem)
    improved = f > local.objective + 1e-12
    times = dict(local.times)
    times["scp"] = local.times["total"]
    times["global"] = run.solve_time
    times["total"] = time.perf_counter() - t_start
    log.info(
        "formation n=%d global: objective %.9g, bound %.9g, gap %.2e (%s, %d nodes, %.2f s)",
        problem.n, f, run.bound, rel, run.status, run.nodes, run.solve_time,
    )  # fmt: skip
    return FormationResult(
        positions=q,
        objective=f,
        max_violation=max(residuals.values()),
        iterations=run.nodes,
        status="optimal" if closed else ("time_limit" if run.status == "timelimit" else run.status),
        method="global",
        backend=BACKEND,
        start="scip" if improved else local.start,
        times=times,
        residuals=residuals,
        starts=[
            *local.starts,
            {
                "start": "scip",
                "objective": f if improved else None,
                "iterations": run.nodes,
                "status": run.status,
                "verified": bool(improved),
            },
        ],
        bound=run.bound,
        gap=rel,
    )


def bound(
    polygon: ConvexPolygon | ArrayLike,
    n_robots: int,
    positions: ArrayLike | None = None,
    *,
    faulty: ArrayLike | None = None,
    params: FormationParams | None = None,
    time_limit: float = GLOBAL_TIME_LIMIT,
    gap: float = GLOBAL_GAP,
    backend: str | None = None,
) -> FormationBound:
    """Certified upper bound on Eq. 2.12 / 3.2, and the gap of a formation found elsewhere.

    SCIP (:mod:`.global_opt`) bounds Eq. 2.1 over every feasible formation; the gap of
    ``positions`` says how far it is from the optimum at most:
    ``objective >= (1 - gap) * optimum``.

    Parameters
    ----------
    polygon, n_robots, faulty, params
        The instance, as for :func:`solve_formation`.
    positions
        (n, 2) formation to score (any row order). ``None`` scores the default
        :func:`solve_formation` answer. An infeasible formation (residual above 1e-6 m)
        gets ``gap = inf``; the bound is still computed (warm-started by SCP).
    time_limit, gap
        SCIP's limits (seconds, relative gap); on the time limit the best bound reached
        is returned.
    backend
        SCP backend of the warm start and the polish.

    Returns
    -------
    FormationBound

    Raises
    ------
    InvalidInputError
        Bad instance, positions of the wrong shape, or bad limits.
    SolverError
        pyscipopt missing (extra ``mrs_convex[global]``), or SCIP failing.
    """
    from .global_opt import _import_scip, certify, check_limits, relative_gap

    t_start = time.perf_counter()
    limit, gap_tol = check_limits(time_limit, gap)
    _import_scip()
    problem = FormationProblem.create(polygon, n_robots, faulty=faulty, params=params)
    given = None
    if positions is not None:
        given = as_points(positions, "positions")
        if given.shape[0] != problem.n:
            raise InvalidInputError(
                f"positions must have shape ({problem.n}, 2) for n_robots = {problem.n}, "
                f"got {given.shape}"
            )
    viol = problem.max_violation(given) if given is not None else 0.0
    if given is not None and viol <= VERIFY_TOL:
        warm = given
    else:
        warm = solve_formation(
            problem.polygon, problem.n, faulty=faulty, params=params, backend=backend
        ).positions
    run, q, f = certify(problem, warm, backend=backend, time_limit=limit, gap=gap_tol)
    if given is None:
        scored, scored_f = q, f
    else:
        scored = given
        scored_f = formation_objective(given, problem.centroid, problem.params.w)
    return FormationBound(
        bound=run.bound,
        objective=scored_f,
        gap=relative_gap(run.bound, scored_f) if viol <= VERIFY_TOL else math.inf,
        best_objective=f,
        best_positions=q,
        status=run.status,
        max_violation=viol if given is not None else problem.max_violation(scored),
        nodes=run.nodes,
        time=time.perf_counter() - t_start,
    )
