"""``cvxpy:<SOLVER>`` -- a cvxpy Parameter (DPP) problem per shape, built once, re-solved.

The inequality rows are padded to a power of two (padded rows read ``0 <= 1``) so that a
varying row count reuses a few compiled problems. The cost matrix is a constant of the
compiled problem (keyed by its bytes: the consumers use a handful of diagonal costs).
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from ..exceptions import SolverError
from .problem import QPProblem, QPSolution

__all__ = ["QP_CAPABLE", "CvxpyBackend"]

#: cvxpy solvers that accept a QP.
QP_CAPABLE = frozenset(
    "CLARABEL OSQP SCS ECOS PIQP PROXQP DAQP MOSEK GUROBI CPLEX XPRESS CVXOPT QOCO".split()
)


def installed() -> tuple[str, ...]:
    """Installed cvxpy QP solvers (importing cvxpy costs about a second: done lazily)."""
    try:
        import cvxpy as cp
    except ImportError:  # pragma: no cover - cvxpy is a dependency
        return ()
    return tuple(sorted(s for s in cp.installed_solvers() if s in QP_CAPABLE))


def _dense(M: Any) -> np.ndarray:
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


class CvxpyBackend:
    """A cached cvxpy parameter problem per shape (``cvxpy:<SOLVER>``).

    Parameters
    ----------
    solver
        A cvxpy solver name (``cvxpy.installed_solvers()``).
    settings
        Keyword arguments of ``Problem.solve``.
    """

    family = "cvxpy"
    dense = True

    def __init__(self, solver: str, settings: dict[str, Any] | None = None) -> None:
        import cvxpy as cp

        self._cp = cp
        self.solver = solver
        self.name = f"cvxpy:{solver}"
        self.settings = dict(settings or {})
        self._problems: dict[tuple[Any, ...], tuple[Any, ...]] = {}

    def _problem(self, P: np.ndarray, n: int, mi: int, me: int, lb: bool, ub: bool) -> tuple:
        key = (n, mi, me, lb, ub, P.tobytes())
        entry = self._problems.get(key)
        if entry is None:
            cp = self._cp
            x = cp.Variable(n)
            q = cp.Parameter(n)
            cons = []
            G = h = A = b = lo = hi = None
            if mi:
                G, h = cp.Parameter((mi, n)), cp.Parameter(mi)
                cons.append(G @ x <= h)
            if me:
                A, b = cp.Parameter((me, n)), cp.Parameter(me)
                cons.append(A @ x == b)
            if lb:
                lo = cp.Parameter(n)
                cons.append(x >= lo)
            if ub:
                hi = cp.Parameter(n)
                cons.append(x <= hi)
            objective = 0.5 * cp.quad_form(x, cp.psd_wrap(P)) + q @ x
            entry = (cp.Problem(cp.Minimize(objective), cons), x, q, G, h, A, b, lo, hi)
            self._problems[key] = entry
        return entry

    def solve(self, problem: QPProblem) -> QPSolution:
        """Solve ``problem``; cvxpy's solver errors become :class:`SolverError`."""
        p = problem
        n = p.n
        r = 0 if p.G is None else p.G.shape[0]
        me = 0 if p.A is None else p.A.shape[0]
        rows = 0
        if r:
            rows = 8
            while rows < r:
                rows *= 2
        prob, x, q, G, h, A, b, lo, hi = self._problem(
            _dense(p.P), n, rows, me, p.lb is not None, p.ub is not None
        )
        q.value = p.q
        if rows:
            Gpad = np.zeros((rows, n))
            Gpad[:r] = _dense(p.G)
            hpad = np.ones(rows)  # padded rows read 0 <= 1
            hpad[:r] = p.h
            G.value, h.value = Gpad, hpad
        if me:
            A.value, b.value = _dense(p.A), p.b
        if lo is not None:
            lo.value = p.lb
        if hi is not None:
            hi.value = p.ub
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=self.solver, **self.settings)
        except Exception as exc:  # solver interfaces raise anything (cp.error.SolverError...)
            raise SolverError(f"{type(exc).__name__}: {exc}", backend=self.name) from exc
        wall = time.perf_counter() - t0
        stats = prob.solver_stats
        # the solver's own time, never more than the whole call (clocks differ)
        raw = min(stats.solve_time, wall) if stats is not None and stats.solve_time else wall
        status = str(prob.status)
        if status not in ("optimal", "optimal_inaccurate") or x.value is None:
            return QPSolution(p, None, False, raw, self.name, status)
        return QPSolution(p, np.asarray(x.value, dtype=float), True, raw, self.name, status)
