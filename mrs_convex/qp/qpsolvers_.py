"""``qpsolvers:<name>`` -- any installed qpsolvers backend through :func:`qpsolvers.solve_qp`.

Dense-only backends (DAQP, quadprog, ProxQP, ...) get numpy matrices, the others
scipy.sparse CSC (converted here when the caller built the other kind).
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from ..exceptions import SolverError
from .problem import QPProblem, QPSolution

__all__ = ["DENSE_SOLVERS", "QpsolversBackend"]

#: qpsolvers backends that take dense matrices; the others get scipy.sparse CSC.
DENSE_SOLVERS = frozenset(
    {"daqp", "quadprog", "proxqp", "qpoases", "cvxopt", "qpalm", "hpipm", "qpswift"}
)
#: Settings tight enough for answers to pass a 1e-6 verification (loose defaults leave
#: 1e-4 violations); a consumer may pass its own.
DEFAULT_SETTINGS: dict[str, dict[str, Any]] = {
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 20000},
    "scs": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "proxqp": {"eps_abs": 1e-9},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
}


def installed() -> tuple[str, ...]:
    """Installed qpsolvers backends (empty if qpsolvers is missing)."""
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - qpsolvers is a dependency
        return ()
    return tuple(sorted(qpsolvers.available_solvers))


class QpsolversBackend:
    """One qpsolvers solver behind :meth:`solve` (``qpsolvers:<solver>``).

    Parameters
    ----------
    solver
        A name in ``qpsolvers.available_solvers``.
    settings
        Keyword arguments of ``qpsolvers.solve_qp`` (default :data:`DEFAULT_SETTINGS`).
    """

    family = "qpsolvers"

    def __init__(self, solver: str, settings: dict[str, Any] | None = None) -> None:
        import qpsolvers

        self._qp = qpsolvers
        self.solver = solver
        self.name = f"qpsolvers:{solver}"
        self.dense = solver in DENSE_SOLVERS
        self.settings = dict(DEFAULT_SETTINGS.get(solver, {}) if settings is None else settings)

    def _fmt(self, M: Any) -> Any:
        if M is None:
            return None
        is_sparse = hasattr(M, "toarray")
        if self.dense and is_sparse:
            return M.toarray()
        if not self.dense and not is_sparse:
            import scipy.sparse as sp

            return sp.csc_matrix(M)
        return M

    def solve(self, problem: QPProblem) -> QPSolution:
        """Solve ``problem``; any exception of the backend becomes :class:`SolverError`."""
        p = problem
        G = p.G if p.G is not None and p.G.shape[0] else None
        A = p.A if p.A is not None and p.A.shape[0] else None
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():  # infeasible QPs are expected: the caller decides
                warnings.simplefilter("ignore")
                x = self._qp.solve_qp(
                    self._fmt(p.P),
                    p.q,
                    self._fmt(G),
                    None if G is None else p.h,
                    self._fmt(A),
                    None if A is None else p.b,
                    p.lb,
                    p.ub,
                    solver=self.solver,
                    **self.settings,
                )
        except Exception as exc:  # backend errors vary by solver
            raise SolverError(f"{type(exc).__name__}: {exc}", backend=self.name) from exc
        t = time.perf_counter() - t0
        if x is None:
            return QPSolution(p, None, False, t, self.name, "not found")
        return QPSolution(p, np.asarray(x, dtype=float), True, t, self.name, "found")
