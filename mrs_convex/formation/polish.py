"""Perturbation polish of the quality default for large teams (21-60 robots, issue 17).

For more than :data:`~.problem.LARGE_TEAM_N` robots, Eq. 2.12 has a great many local
optima: the w * sum d_cq^2 term of Eq. 2.1 pushes the robots outwards against the
half-planes (Eq. 2.8) and against each other (Eq. 2.10), and SCP (:mod:`.scp`), whose
linearised distance constraints keep every pair on its side of a fixed separating
line within one step, stops at a *jammed packing*: no robot can move outwards without
another moving inwards first. Small perturbations (0.005-0.05 d_r) return to the same
packing; better packings lie about 0.15 d_r or more away (robots moved between layers,
a hole filled).

The polish is an iterated local search (basin hopping with strict descent acceptance)
on :data:`KICK_CHAINS` chains, started at the best distinct verified results of the
multi-start. Kick ``k`` perturbs the best formation of chain ``k mod KICK_CHAINS`` by
the move ``KICK_MOVES[k mod 4]`` and runs SCP from it (feasibility is restored first,
:func:`~.scp.restore_feasibility`); a verified improvement becomes the chain's best.
The four moves:

``gauss(0.15)``
    every coordinate + N(0, (0.15 d_r)^2): a global shake that lets a jammed packing
    re-settle;
``local(0.6, 3)``
    the robots within 3 d_r of one random robot + N(0, (0.6 d_r)^2): a local
    rearrangement (a cluster re-packed, others held);
``gauss(0.25)``
    a stronger global shake;
``reinsert``
    one of the 5 robots nearest c_o (the smallest d_cq, the least contribution to the
    w * sum d_cq^2 term) moved to the largest hole: of 400 uniform samples inside the
    eroded object, the one farthest from every other robot (and faulty robot, Eq. 3.1);
    then + N(0, (0.05 d_r)^2) to break contacts.

Measured on the benchmark's random objects against the best of 30-start IPOPT
(``mrs-convex bench formation``, CPU seconds, 2-core Xeon, other jobs running): at
n = 30 (20 instances) the former polish (24 gauss(0.15) kicks) reached >= 0.999 on 16,
minimum 0.9962, in 0.78 s median; 48 kicks of the four moves on 19, minimum 0.9985, in
1.41 s; with the loose tolerance below 1.09 s. At n = 50: 15 of 20 (minimum 0.9968,
2.5 s) against 18 of 20 (minimum 0.9981, 3.7 s), and 19 of 20 (4.2 s) with 16 starts
instead of 12.

Tolerance: the multi-start and the kicks of this path run SCP with
``ftol =`` :data:`SEARCH_FTOL` (1e-5 instead of 1e-9; the search compares basins, and
the objective gained after that point is below 1e-5 relative), and the best formation
found is finally re-run to the full tolerance (``"refine(<label>)"``). On the 20 n = 30
instances the search reached exactly the same basins as at 1e-9 in 15 % less time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .problem import VERIFY_TOL, FormationProblem

__all__ = ["KICK_CHAINS", "KICK_MOVES", "SEARCH_FTOL", "perturbation_polish", "refine_best"]

FloatArray = NDArray[np.float64]
#: A kick: ``(rng, formation, problem) -> perturbed formation``.
Move = Callable[[np.random.Generator, FloatArray, FormationProblem], FloatArray]

#: Number of iterated-local-search chains (the best distinct start results).
KICK_CHAINS = 3
#: SCP tolerance of the large-team search (multi-start and kicks), see the module docstring.
SEARCH_FTOL = 1e-5
#: Robots nearest c_o among which ``reinsert`` picks the one to move.
REINSERT_INNER = 5
#: Uniform samples in the object among which ``reinsert`` picks the largest hole.
REINSERT_SAMPLES = 400


def _gauss(scale: float) -> Move:
    def move(rng: np.random.Generator, q: FloatArray, problem: FormationProblem) -> FloatArray:
        return q + rng.normal(scale=scale * problem.params.d_r, size=q.shape)

    return move


def _local(scale: float, radius: float) -> Move:
    def move(rng: np.random.Generator, q: FloatArray, problem: FormationProblem) -> FloatArray:
        d_r = problem.params.d_r
        i = rng.integers(q.shape[0])
        near = np.linalg.norm(q - q[i], axis=1) < radius * d_r
        out = q.copy()
        out[near] += rng.normal(scale=scale * d_r, size=(int(near.sum()), 2))
        return out

    return move


def _reinsert(rng: np.random.Generator, q: FloatArray, problem: FormationProblem) -> FloatArray:
    """Move one of the robots nearest c_o to the largest sampled hole (module docstring)."""
    c = problem.centroid
    inner = np.argsort(np.linalg.norm(q - c, axis=1))[:REINSERT_INNER]
    i = rng.choice(inner)
    others = np.vstack([np.delete(q, i, axis=0), problem.faulty])
    v = problem.polygon.vertices
    cand = rng.uniform(v.min(axis=0), v.max(axis=0), size=(REINSERT_SAMPLES, 2))
    cand = cand[np.all(cand @ problem.normals.T - problem.offsets >= 0, axis=1)]
    out = q.copy()
    if cand.shape[0]:
        gap = np.min(np.linalg.norm(cand[:, None, :] - others[None, :, :], axis=2), axis=1)
        out[i] = cand[np.argmax(gap)]
    return out + rng.normal(scale=0.05 * problem.params.d_r, size=q.shape)


#: The kick moves, cycled in this order (module docstring).
KICK_MOVES: tuple[tuple[str, Move], ...] = (
    ("gauss(0.15)", _gauss(0.15)),
    ("local(0.6, 3)", _local(0.6, 3.0)),
    ("gauss(0.25)", _gauss(0.25)),
    ("reinsert", _reinsert),
)


def perturbation_polish(
    problem: FormationProblem,
    runs: list[tuple[str, Any]],
    sub: Any,
    kicks: int,
    seed: int,
    *,
    ftol: float = SEARCH_FTOL,
) -> list[tuple[str, Any]]:
    """Iterated local search from the best verified results in ``runs`` (module docstring).

    Parameters
    ----------
    problem
        The instance (Eq. 2.12 / 3.2).
    runs
        ``(label, ScpRun)`` of the multi-start.
    sub
        The SCP subproblem backend (:func:`~.scp.make_subproblem`).
    kicks
        Number of kicks (SCP runs).
    seed
        Seed of the kicks (``numpy.random.default_rng([seed, 2])``).
    ftol
        SCP tolerance of the kick runs.

    Returns
    -------
    list of (label, ScpRun)
        One run per kick, labelled ``"kick(k)"``.
    """
    from .scp import scp_from_start

    ok = [
        (run.objective, run.positions)
        for _, run in runs
        if run.positions is not None and problem.max_violation(run.positions) <= VERIFY_TOL
    ]
    ok.sort(key=lambda t: -t[0])
    chains: list[list[Any]] = []
    for f, q in ok:
        if all(abs(f - g) > 1e-6 * abs(f) for g, _ in chains):
            chains.append([f, q])
        if len(chains) == KICK_CHAINS:
            break
    if not chains:
        return []
    rng = np.random.default_rng([seed, 2])
    out = []
    for k in range(kicks):
        chain = chains[k % len(chains)]
        _, move = KICK_MOVES[k % len(KICK_MOVES)]
        run = scp_from_start(problem, move(rng, chain[1], problem), sub, ftol=ftol)
        out.append((f"kick({k})", run))
        if (
            run.positions is not None
            and run.objective > chain[0] + 1e-12
            and problem.max_violation(run.positions) <= VERIFY_TOL
        ):
            chain[0], chain[1] = run.objective, run.positions
    return out


def refine_best(
    problem: FormationProblem, runs: list[tuple[str, Any]], sub: Any
) -> list[tuple[str, Any]]:
    """Re-run SCP at its full tolerance from the best verified result of the search.

    Returns
    -------
    list of (label, ScpRun)
        ``[("refine(<label>)", run)]``, or ``[]`` when no result is verified.
    """
    from .scp import scp_from_start

    best: tuple[float, str, Any] | None = None
    for label, run in runs:
        if run.positions is None or not math.isfinite(run.objective):
            continue
        if problem.max_violation(run.positions) > VERIFY_TOL:
            continue
        if best is None or run.objective > best[0] + 1e-12:
            best = (run.objective, label, run)
    if best is None:
        return []
    return [(f"refine({best[1]})", scp_from_start(problem, best[2].positions, sub))]
