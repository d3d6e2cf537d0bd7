"""The quadratic program every backend solves, and its solution (qpsolvers' shapes).

.. math::

    \\min_x \\ \\tfrac12 x^\\top P x + q^\\top x \\quad \\text{s.t.} \\quad
    G x \\le h, \\qquad A x = b, \\qquad lb \\le x \\le ub.

A :class:`QPSolution` keeps its problem, and its residual is a method
(:meth:`QPSolution.primal_residual`), as in qpsolvers' ``Solution``: a consumer verifies an
answer against the rows it asked for, whichever backend produced it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidInputError

__all__ = ["QPProblem", "QPSolution"]

FloatArray = NDArray[np.float64]


def _dense(M: Any) -> FloatArray:
    return M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float)


@dataclass(slots=True)
class QPProblem:
    """``min 1/2 x'Px + q'x  s.t.  Gx <= h, Ax = b, lb <= x <= ub`` (qpsolvers' form).

    Attributes
    ----------
    P
        (n, n) symmetric positive (semi)definite cost matrix, dense or scipy.sparse.
    q
        (n,) linear cost.
    G, h
        (m, n) inequality matrix (dense or sparse) and (m,) right-hand side, or ``None``.
    A, b
        (p, n) equality matrix and (p,) right-hand side, or ``None``.
    lb, ub
        (n,) bounds, or ``None``.
    """

    P: Any
    q: FloatArray
    G: Any = None
    h: FloatArray | None = None
    A: Any = None
    b: FloatArray | None = None
    lb: FloatArray | None = None
    ub: FloatArray | None = None

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.q.shape[0])

    def check(self) -> None:
        """Raise :class:`InvalidInputError` naming the first inconsistent shape."""
        n = self.n
        if self.q.ndim != 1:
            raise InvalidInputError(f"QPProblem.q must be a vector, got shape {self.q.shape}")
        if tuple(self.P.shape) != (n, n):
            raise InvalidInputError(f"QPProblem.P must have shape {(n, n)}, got {self.P.shape}")
        for mat, vec, name in ((self.G, self.h, "G"), (self.A, self.b, "A")):
            if (mat is None) != (vec is None):
                raise InvalidInputError(f"QPProblem.{name} and its right-hand side go together")
            if mat is not None and (mat.shape[1] != n or vec.shape != (mat.shape[0],)):
                raise InvalidInputError(
                    f"QPProblem.{name} has shape {mat.shape} and rhs {vec.shape}; n = {n}"
                )
        for vec, name in ((self.lb, "lb"), (self.ub, "ub")):
            if vec is not None and vec.shape != (n,):
                raise InvalidInputError(f"QPProblem.{name} must have shape {(n,)}, got {vec.shape}")

    def residual(self, x: FloatArray | None) -> float:
        """Largest violation of any row or bound at ``x`` (``inf`` for a missing,
        mis-shaped or non-finite ``x``); 0 when every constraint holds."""
        if x is None or x.shape != self.q.shape:
            return math.inf
        terms = []
        if x.shape[0] == 2:  # plain floats are cheaper than two reductions
            x0, x1 = x.tolist()
            if self.lb is not None:
                lo = self.lb.tolist()
                terms += [lo[0] - x0, lo[1] - x1]
            if self.ub is not None:
                hi = self.ub.tolist()
                terms += [x0 - hi[0], x1 - hi[1]]
        else:
            if self.lb is not None:
                terms.append(float((self.lb - x).max()))
            if self.ub is not None:
                terms.append(float((x - self.ub).max()))
        if self.G is not None and self.G.shape[0]:
            terms.append(float((self.G @ x - self.h).max()))
        if self.A is not None and self.A.shape[0]:
            terms.append(float(np.abs(self.A @ x - self.b).max()))
        viol = 0.0
        for t in terms:
            if not t <= viol:  # NaN propagates (max() would drop it)
                viol = t
        return viol if viol == viol else math.inf  # NaN anywhere -> rejected

    def objective(self, x: FloatArray) -> float:
        """``1/2 x'Px + q'x``."""
        return float(0.5 * x @ (self.P @ x) + self.q @ x)

    def dense(self) -> QPProblem:
        """The same problem with every matrix dense."""
        return QPProblem(
            _dense(self.P),
            self.q,
            None if self.G is None else _dense(self.G),
            self.h,
            None if self.A is None else _dense(self.A),
            self.b,
            self.lb,
            self.ub,
        )


@dataclass(slots=True)
class QPSolution:
    """What a backend returned for one :class:`QPProblem`.

    Attributes
    ----------
    problem
        The problem that was solved.
    x
        The primal answer, or ``None`` when the backend found none.
    found
        The backend's own success flag.
    solve_time
        Wall time of the backend call alone, s.
    backend
        Canonical name of the backend (``"direct:daqp"``, ``"qpsolvers:osqp"``, ...).
    status
        The backend's status text (``"exitflag 1"``, ``"found"``, ``"optimal"``, ...).
    """

    problem: QPProblem
    x: FloatArray | None
    found: bool
    solve_time: float
    backend: str
    status: str = ""

    def primal_residual(self) -> float:
        """Largest constraint violation of ``x`` (``inf`` if there is no finite ``x``)."""
        return self.problem.residual(self.x)

    def is_feasible(self, tol: float) -> bool:
        """Whether ``x`` exists and violates no constraint by more than ``tol``."""
        return self.primal_residual() <= tol
