"""The certified global mode (``method="global"``, SCIP) and :func:`formation.bound`.

Hand-derived optimum for a regular polygon (used for the square and the hexagon): with
``p_i = q_i - c_o`` inside the disc of radius R and the robots in angular order with
gaps ``Delta_i`` (sum 2 pi, each <= pi because Eq. 2.11 puts c_o in their hull), the
line through ``p_i`` and ``p_{i+1}`` with unit normal at angle nu satisfies
``||p_i|| = d_ce / cos(theta_i - nu) <= R``, so ``d_ce_i <= R cos(Delta_i / 2)``; by
Jensen (cos(x / 2) is concave on [0, pi]) ``sum_i d_ce_i <= n R cos(pi / n)``, and
``w sum_i ||p_i||^2 <= n w R^2``. Hence ``f <= n R cos(pi / n) + n w R^2``, attained
exactly by the n vertices of the regular n-gon of circumradius R (when its side is at
least d_r). The square (n = 4) gives ``2 s + 2 w s^2`` for side s; the regular hexagon
(n = 6) ``3 sqrt(3) R + 6 w R^2``; three alternate hexagon vertices (n = 3)
``1.5 R + 3 w R^2``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrs_convex.bench.formation import random_instance
from mrs_convex.exceptions import InvalidInputError
from mrs_convex.formation import FormationProblem, bound, formation_objective, solve_formation
from mrs_convex.formation.global_opt import global_solve
from mrs_convex.formation.scp import make_subproblem, restore_feasibility
from mrs_convex.geometry import ConvexPolygon
from mrs_convex.params import FormationParams

W = FormationParams().w


def _regular(k: int, radius: float, center=(1.0, -0.5), phase: float = 0.3) -> ConvexPolygon:
    ang = phase + 2 * np.pi * np.arange(k) / k
    return ConvexPolygon(np.asarray(center) + radius * np.column_stack([np.cos(ang), np.sin(ang)]))


def test_global_square_hand_optimum() -> None:
    side = 1.5
    square = ConvexPolygon([[0, 0], [side, 0], [side, side], [0, side]])
    res = solve_formation(square, 4, method="global", time_limit=30)
    optimum = 2 * side + 2 * W * side**2
    assert res.method == "global" and res.backend == "pyscipopt:SCIP"
    assert res.status == "optimal" and res.gap <= 1e-6
    assert res.objective == pytest.approx(optimum, rel=1e-7)
    assert res.bound == pytest.approx(optimum, rel=1e-6) and res.bound >= optimum * (1 - 1e-8)
    corners = {(0.0, 0.0), (side, 0.0), (side, side), (0.0, side)}
    assert {tuple(np.round(p, 5)) for p in res.positions} == corners
    assert res.max_violation <= 1e-6
    d = res.to_dict()
    assert d["bound"] == res.bound and d["gap"] == res.gap


@pytest.mark.parametrize(
    ("n", "expect"),
    [(3, lambda r: 1.5 * r + 3 * W * r * r), (6, lambda r: 3 * math.sqrt(3) * r + 6 * W * r * r)],
)
def test_global_regular_hexagon_hand_optimum(n, expect) -> None:
    radius = 1.0
    hexagon = _regular(6, radius)
    res = solve_formation(hexagon, n, method="global", time_limit=30)
    assert res.status == "optimal" and res.gap <= 1e-6
    assert res.objective == pytest.approx(expect(radius), rel=1e-7)
    assert res.bound >= expect(radius) * (1 - 1e-8)
    # every robot on a vertex
    dist = np.linalg.norm(res.positions[:, None] - hexagon.vertices[None], axis=-1).min(axis=1)
    assert np.all(dist < 1e-4)


@pytest.mark.parametrize(("n", "seed"), [(3, 0), (3, 1), (4, 2), (4, 5)])
def test_global_certifies_the_scp_default_on_random_instances(n, seed) -> None:
    poly = random_instance(n, seed)
    res = solve_formation(poly, n, method="global", time_limit=30)
    assert res.status == "optimal" and 0 <= res.gap <= 1e-6
    default = solve_formation(poly, n)
    assert default.objective >= res.bound * (1 - 1e-6)  # SCP default within 1e-6 of it
    # a worse formation is scored as such by bound()
    single = solve_formation(poly, n, starts=1, seed=seed + 7)
    b = bound(poly, n, single.positions[::-1], time_limit=30)
    assert b.objective == pytest.approx(single.objective, rel=1e-12)
    assert b.gap == pytest.approx((b.bound - single.objective) / single.objective)
    assert b.bound == pytest.approx(res.bound, rel=1e-6)
    assert b.best_objective >= res.objective * (1 - 1e-7)


def test_global_faulty_robots_eq_3_2() -> None:
    # Eq. 3.2: a faulty robot at c_o + (0.3, 0) and a margin; the certificate still closes
    poly = random_instance(5, 3)
    params = FormationParams(margin=0.1)
    faulty = [poly.centroid + np.array([0.3, 0.0])]
    res = solve_formation(poly, 3, faulty=faulty, params=params, method="global", time_limit=30)
    assert res.status == "optimal" and res.gap <= 1e-6
    assert res.residuals["faulty"] <= 1e-6 and res.max_violation <= 1e-6
    default = solve_formation(poly, 3, faulty=faulty, params=params)
    assert res.objective >= default.objective - 1e-9  # warm-started with it
    scored = bound(poly, 3, default.positions, faulty=faulty, params=params, time_limit=30)
    assert scored.bound == pytest.approx(res.bound, rel=1e-6)
    assert scored.gap == pytest.approx((scored.bound - default.objective) / default.objective)
    # the faulty robot matters: without it the optimum is higher or equal
    free = solve_formation(poly, 3, params=params, method="global", time_limit=30)
    assert free.bound >= res.objective * (1 - 1e-9)


def test_time_limit_returns_the_best_bound_and_its_gap() -> None:
    poly = random_instance(6, 0)
    res = solve_formation(poly, 6, method="global", time_limit=0.2)
    assert res.status == "time_limit"
    assert res.gap > 1e-6 and math.isfinite(res.bound) and res.bound > res.objective
    assert res.gap == pytest.approx((res.bound - res.objective) / res.objective)
    assert res.max_violation <= 1e-6


def test_formulation_matches_eq_2_1_on_random_feasible_points() -> None:
    # The SCIP model with the robots fixed must value a formation exactly as Eq. 2.1
    # (the auxiliary normals / distances and the angular labelling lose nothing).
    rng = np.random.default_rng(11)
    checked = 0
    for n, seed in ((3, 4), (4, 6), (5, 8)):
        poly = random_instance(n, seed)
        prob = FormationProblem.create(poly, n)
        sub = make_subproblem(prob, None)
        for _ in range(3):
            start = prob.centroid + rng.uniform(-1, 1, size=(n, 2)) * poly.diameter / 3
            q, _ = restore_feasibility(prob, start, sub)
            if q is None:
                continue
            q = q[rng.permutation(n)]  # any row order
            run = global_solve(prob, fixed=q, time_limit=20, gap=0.0)
            assert run.status == "optimal"
            assert run.bound == pytest.approx(formation_objective(q, prob.centroid, W), rel=1e-7)
            checked += 1
    assert checked >= 6


def test_global_and_bound_reject_bad_input() -> None:
    poly = random_instance(3, 0)
    with pytest.raises(InvalidInputError, match="time_limit"):
        solve_formation(poly, 3, method="global", time_limit=-1)
    with pytest.raises(InvalidInputError, match="gap"):
        solve_formation(poly, 3, method="global", gap=2.0)
    with pytest.raises(InvalidInputError, match="global"):
        solve_formation(poly, 3, time_limit=5)
    with pytest.raises(InvalidInputError, match="shape"):
        bound(poly, 3, np.zeros((4, 2)))
    far = bound(poly, 3, poly.centroid + np.array([[9.0, 9.0], [0, 0], [-9.0, -9.0]]))
    assert far.gap == math.inf and far.max_violation > 1e-6 and math.isfinite(far.bound)
