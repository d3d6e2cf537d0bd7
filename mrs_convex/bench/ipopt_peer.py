"""The benchmark's independent peer: multi-start IPOPT (CasADi) on the exact Eq. 2.12 / 3.2.

Optional (extra ``mrs_convex[ipopt]``): used by ``mrs-convex bench formation`` when
CasADi is installed, never by the package itself.

Starts: 30 uniform random formations in the object (its own seeded stream, not the
package's start set). The NLP: robots are relabelled in the start's angular order
(:func:`formation_order`; they are interchangeable), so that the edges of Eq. 2.2-2.3
join variables i and i+1 (and n and 1). With ``p_i = q_i - c_o`` the objective is
Eq. 2.1 on that labelling,

.. math::  f(p) = \\sum_i \\frac{\\sqrt{(p_i \\times p_{i+1})^2 + \\epsilon^2}}
           {\\|p_{i+1} - p_i\\|} + \\omega \\sum_i \\|p_i\\|^2

(``eps = 1e-9`` m^2 smooths the absolute value of Eq. 2.3), subject to the exact
constraints: half-planes (Eq. 2.8, with the margin), ``||p_a - p_b||^2 >= d_r^2`` for
every pair (Eq. 2.10), ``||p_i - p_sf_j||^2 >= d_r^2`` (Eq. 3.1), ``sum_i p_i = 0``
(Eq. 2.11). The NLP is built once per instance and re-solved from each start. When the
solution's angular order differs from its labelling, it is relabelled and solved again
(at most 4 rounds), so the answer is a KKT point of Eq. 2.1 in its true order. Every
answer is scored by :func:`~mrs_convex.formation.formation_objective` and checked by the
package's residual.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..formation.problem import (
    VERIFY_TOL,
    FormationProblem,
    formation_objective,
    formation_order,
    random_start,
)

__all__ = ["IpoptPeer", "casadi_available", "ipopt_multistart"]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
_EPS2 = 1e-18  # eps^2 of the smoothed |cross| (eps = 1e-9 m^2)
_ROUNDS = 4


def casadi_available() -> bool:
    """Whether CasADi with its IPOPT plugin can be used."""
    try:
        import casadi
    except ImportError:
        return False
    return bool(casadi.has_nlpsol("ipopt"))


@dataclass
class IpoptPeer:
    """Best verified answer of the multi-start IPOPT peer."""

    positions: FloatArray | None
    objective: float
    start: str
    solve_time: float
    iterations: int
    verified_starts: int


def _build(problem: FormationProblem) -> tuple[Any, dict[str, Any]]:
    import casadi as ca

    n = problem.n
    c = problem.centroid
    w = float(problem.params.w)
    d_r2 = float(problem.params.d_r) ** 2
    x = ca.SX.sym("p", 2 * n)
    px, py = x[0::2], x[1::2]
    f = 0
    for i in range(n):
        j = (i + 1) % n
        cross = px[i] * py[j] - py[i] * px[j]
        length = ca.sqrt((px[j] - px[i]) ** 2 + (py[j] - py[i]) ** 2)
        f += ca.sqrt(cross * cross + _EPS2) / length
        f += w * (px[i] ** 2 + py[i] ** 2)
    g = []
    lbg: list[float] = []
    ubg: list[float] = []
    offsets = problem.offsets - problem.normals @ c
    for i in range(n):  # Eq. 2.8
        for k, nv in enumerate(problem.normals):
            g.append(nv[0] * px[i] + nv[1] * py[i])
            lbg.append(float(offsets[k]))
            ubg.append(np.inf)
    ia, ib = np.triu_indices(n, 1)
    for a, b in zip(ia.tolist(), ib.tolist(), strict=True):  # Eq. 2.10
        g.append((px[a] - px[b]) ** 2 + (py[a] - py[b]) ** 2)
        lbg.append(d_r2)
        ubg.append(np.inf)
    for fpt in problem.faulty - c:  # Eq. 3.1
        for i in range(n):
            g.append((px[i] - fpt[0]) ** 2 + (py[i] - fpt[1]) ** 2)
            lbg.append(d_r2)
            ubg.append(np.inf)
    g += [ca.sum1(px), ca.sum1(py)]  # Eq. 2.11
    lbg += [0.0, 0.0]
    ubg += [0.0, 0.0]
    nlp = {"x": x, "f": -f, "g": ca.vertcat(*g)}
    opts = {
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "ipopt.max_iter": 3000,
        "ipopt.tol": 1e-9,
        "ipopt.constr_viol_tol": 1e-9,
    }
    solver = ca.nlpsol("formation", "ipopt", nlp, opts)
    verts = problem.polygon.vertices - c
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    lbx = np.tile(lo, n)
    ubx = np.tile(hi, n)
    return solver, {"lbg": lbg, "ubg": ubg, "lbx": lbx, "ubx": ubx}


def ipopt_multistart(problem: FormationProblem, starts: int = 30, seed: int = 0) -> IpoptPeer:
    """Best of ``starts`` IPOPT solves from uniform random formations.

    The starts are :func:`~mrs_convex.formation.problem.random_start` draws from
    ``numpy.random.default_rng([seed, 17])``: independent of the package's own start set,
    so that the peer does not move when that set is changed.

    Parameters
    ----------
    problem
        The instance.
    starts
        Number of starts.
    seed
        Seed of the random starts.
    """
    solver, bounds = _build(problem)
    c = problem.centroid
    w = problem.params.w
    best = IpoptPeer(None, -np.inf, "", 0.0, 0, 0)
    t_solve = 0.0
    rng = np.random.default_rng([seed, 17])
    for k in range(starts):
        label = f"random({k})"
        q = random_start(problem, rng)
        iters = 0
        for _ in range(_ROUNDS):
            order = formation_order(q, c)
            x0 = (q[order] - c).reshape(-1)
            t0 = time.perf_counter()
            sol = solver(x0=x0, **bounds)
            t_solve += time.perf_counter() - t0
            iters += int(solver.stats().get("iter_count", 0))
            q_new = c + np.asarray(sol["x"], dtype=float).reshape(-1, 2)
            same = np.array_equal(formation_order(q_new, c), np.arange(problem.n))
            q = q_new
            if same:
                break
        if problem.max_violation(q) > VERIFY_TOL:
            continue
        best.verified_starts += 1
        val = formation_objective(q, c, w)
        if val > best.objective:
            best.positions, best.objective, best.start, best.iterations = q, val, label, iters
    best.solve_time = t_solve
    return best
