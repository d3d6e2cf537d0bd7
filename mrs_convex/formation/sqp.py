"""The thesis's method: SQP on the exact nonconvex problem (Eq. 2.12 / 3.2), via scipy SLSQP.

This is the baseline the SCP solver is measured against. The objective is Eq. 2.1 with
the analytic gradient of :func:`~.problem.objective_gradient`; the constraints are exact:

* half-planes ``N q_i - e - margin >= 0`` (Eq. 2.8, linear);
* ``||q_a - q_b||^2 - d_r^2 >= 0`` for every pair (Eq. 2.10, squared for smoothness);
* ``||q_i - q_sf_j||^2 - d_r^2 >= 0`` (Eq. 3.1);
* ``mean(q) - c_o = 0`` (Eq. 2.11);

and bounds: the bounding box of the object.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..exceptions import SolverError
from .problem import FormationProblem, formation_objective, objective_gradient

__all__ = ["SlsqpRun", "slsqp_from_start"]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

BACKEND = "scipy:SLSQP"


@dataclass
class SlsqpRun:
    """Outcome of SLSQP from one start (same fields as :class:`~.scp.ScpRun`)."""

    positions: FloatArray | None
    objective: float
    iterations: int
    status: str
    feasible: bool
    solve_time: float


def slsqp_from_start(
    problem: FormationProblem,
    q0: FloatArray,
    *,
    max_iter: int = 500,
    ftol: float = 1e-10,
    tol: float = 1e-6,
) -> SlsqpRun:
    """Solve Eq. 2.12 / 3.2 with scipy SLSQP from ``q0``.

    Parameters
    ----------
    problem
        The instance.
    q0
        (n, 2) start (need not be feasible).
    max_iter, ftol
        SLSQP's ``maxiter`` and ``ftol``.
    tol
        Residual tolerance (m) for the answer to count as feasible.

    Raises
    ------
    SolverError
        If scipy raises (wrapped, backend ``scipy:SLSQP``).
    """
    from scipy.optimize import minimize

    n = problem.n
    c = problem.centroid
    w = problem.params.w
    d_r2 = problem.params.d_r**2
    normals, offsets = problem.normals, problem.offsets
    k = normals.shape[0]
    ia, ib = np.triu_indices(n, 1)
    npair = ia.shape[0]
    faulty = problem.faulty
    m = faulty.shape[0]

    def fun(x: FloatArray) -> tuple[float, FloatArray]:
        val, grad = objective_gradient(x.reshape(n, 2), c, w)
        return -val, -grad.reshape(-1)

    # Eq. 2.8: constant Jacobian (block-diagonal normals)
    jac_wall = np.zeros((n * k, 2 * n))
    for i in range(n):
        jac_wall[i * k : (i + 1) * k, 2 * i : 2 * i + 2] = normals

    def wall(x: FloatArray) -> FloatArray:
        return (x.reshape(n, 2) @ normals.T - offsets).reshape(-1)

    rows = np.arange(npair)

    def pair(x: FloatArray) -> FloatArray:
        q = x.reshape(n, 2)
        d = q[ia] - q[ib]
        return np.einsum("ij,ij->i", d, d) - d_r2

    def pair_jac(x: FloatArray) -> FloatArray:
        q = x.reshape(n, 2)
        d = 2.0 * (q[ia] - q[ib])
        jac = np.zeros((npair, 2 * n))
        jac[rows, 2 * ia] = d[:, 0]
        jac[rows, 2 * ia + 1] = d[:, 1]
        jac[rows, 2 * ib] = -d[:, 0]
        jac[rows, 2 * ib + 1] = -d[:, 1]
        return jac

    fa = np.repeat(np.arange(n), m)
    fj = np.tile(np.arange(m), n)
    frows = np.arange(n * m)

    def flt(x: FloatArray) -> FloatArray:
        d = x.reshape(n, 2)[fa] - faulty[fj]
        return np.einsum("ij,ij->i", d, d) - d_r2

    def flt_jac(x: FloatArray) -> FloatArray:
        d = 2.0 * (x.reshape(n, 2)[fa] - faulty[fj])
        jac = np.zeros((n * m, 2 * n))
        jac[frows, 2 * fa] = d[:, 0]
        jac[frows, 2 * fa + 1] = d[:, 1]
        return jac

    jac_eq = np.zeros((2, 2 * n))
    jac_eq[0, 0::2] = 1.0 / n
    jac_eq[1, 1::2] = 1.0 / n

    def centroid_eq(x: FloatArray) -> FloatArray:
        return x.reshape(n, 2).mean(axis=0) - c

    cons = [
        {"type": "ineq", "fun": wall, "jac": lambda x: jac_wall},
        {"type": "eq", "fun": centroid_eq, "jac": lambda x: jac_eq},
    ]
    if npair:
        cons.append({"type": "ineq", "fun": pair, "jac": pair_jac})
    if m:
        cons.append({"type": "ineq", "fun": flt, "jac": flt_jac})
    v = problem.polygon.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    bounds = [(lo[j % 2], hi[j % 2]) for j in range(2 * n)]
    x0 = np.clip(
        np.asarray(q0, dtype=float).reshape(-1), [b[0] for b in bounds], [b[1] for b in bounds]
    )
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(
                fun,
                x0,
                jac=True,
                method="SLSQP",
                bounds=bounds,
                constraints=cons,
                options={"maxiter": max_iter, "ftol": ftol},
            )
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"SLSQP raised {type(exc).__name__}: {exc}", backend=BACKEND) from exc
    solve_time = time.perf_counter() - t0
    q = np.asarray(res.x, dtype=float).reshape(n, 2)
    if not np.all(np.isfinite(q)):
        return SlsqpRun(
            None, math.nan, int(res.nit), f"nonfinite: {res.message}", False, solve_time
        )
    shift = c - q.mean(axis=0)
    if float(np.linalg.norm(shift)) < 1e-6:
        q = q + shift
    feasible = problem.max_violation(q) <= tol
    status = "optimal" if res.success else str(res.message)
    return SlsqpRun(q, formation_objective(q, c, w), int(res.nit), status, feasible, solve_time)
