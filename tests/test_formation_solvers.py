"""Solvers of the optimal formation: every answer verified, SCP vs the SLSQP baseline."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mrs_convex.bench.formation import random_instance
from mrs_convex.exceptions import InfeasibleError
from mrs_convex.formation import FormationProblem, solve_formation
from mrs_convex.formation.problem import VERIFY_TOL
from mrs_convex.formation.scp import CvxpySubproblem
from mrs_convex.geometry import ConvexPolygon, convex_hull
from mrs_convex.params import FormationParams


def _independent_check(poly: ConvexPolygon, q: np.ndarray, d_r: float, faulty=None) -> float:
    """Re-derive every constraint from the vertices only (Eq. 2.7-2.8, 2.10, 2.11, 3.1)."""
    v = poly.vertices
    nxt = np.roll(v, -1, axis=0)
    a, b = nxt[:, 1] - v[:, 1], v[:, 0] - nxt[:, 0]
    c = nxt[:, 0] * v[:, 1] - v[:, 0] * nxt[:, 1]
    m_val = (np.outer(q[:, 0], a) + np.outer(q[:, 1], b) + c) / np.hypot(a, b)
    worst = max(0.0, float(m_val.max()))  # Eq. 2.8: M v <= 0
    for i in range(len(q)):
        for j in range(i + 1, len(q)):
            worst = max(worst, d_r - math.dist(q[i], q[j]))
        for f in faulty if faulty is not None else []:
            worst = max(worst, d_r - math.dist(q[i], f))
    return max(worst, float(np.linalg.norm(q.mean(axis=0) - poly.centroid)))


@st.composite
def polygons(draw: st.DrawFn) -> ConvexPolygon:
    k = draw(st.integers(3, 12))
    ang = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=k, max_size=k))))
    rad = np.array(draw(st.lists(st.floats(0.7, 1.0), min_size=k, max_size=k)))
    pts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
    hull = pts[convex_hull(pts)]
    try:
        poly = ConvexPolygon(hull)
    except ValueError:
        poly = ConvexPolygon([[1, 0], [0, 1], [-1, 0], [0, -1]])
    if poly.inradius < 0.2:
        poly = ConvexPolygon([[1, 0], [0, 1], [-1, 0], [0, -1]])
    return poly


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    poly=polygons(),
    n=st.integers(3, 9),
    scale=st.floats(1.5, 4.0),
    method=st.sampled_from(["scp", "slsqp"]),
    seed=st.integers(0, 5),
)
def test_every_returned_formation_is_feasible(
    poly: ConvexPolygon, n: int, scale: float, method: str, seed: int
) -> None:
    poly = ConvexPolygon(poly.vertices * scale)
    params = FormationParams(d_r=0.6, margin=0.05 * (seed % 2))
    try:
        res = solve_formation(poly, n, params=params, method=method, starts=2, seed=seed)
    except InfeasibleError as exc:
        # allowed only where the packing is plausibly too tight
        assert "n = " in str(exc) and "d_r = 0.6" in str(exc)
        assert n * 0.6**2 > 0.25 * poly.area
        return
    assert res.positions.shape == (n, 2)
    assert res.max_violation <= VERIFY_TOL
    prob = FormationProblem.create(poly, n, params=params)
    assert prob.max_violation(res.positions) <= VERIFY_TOL
    assert _independent_check(poly, res.positions, 0.6) <= VERIFY_TOL + params.margin * 0
    assert res.objective > 0 and np.isfinite(res.objective)


@pytest.mark.parametrize("n", [4, 6])
def test_scp_quality_matches_or_beats_30_start_slsqp(n: int) -> None:
    """Default SCP (30 starts) vs 30-start SLSQP on fixed instances: ratio >= 1 - 1e-6.

    Measured: from one and the same start the two methods may stop at different local
    optima (single-start ratios range 0.995-1.002 at n = 12), so the comparison is
    between the multi-start modes, where SCP ties SLSQP to ~1e-9 or beats it.
    """
    ratios = []
    for i in range(3):
        poly = random_instance(n, 100 + i)
        scp = solve_formation(poly, n)
        sqp = solve_formation(poly, n, method="slsqp", starts=30)
        assert scp.max_violation <= VERIFY_TOL and sqp.max_violation <= VERIFY_TOL
        ratios.append(scp.objective / sqp.objective)
    assert min(ratios) >= 1 - 1e-6, ratios


def test_cvxpy_and_qpsolvers_paths_agree() -> None:
    poly = random_instance(6, 7)
    a = solve_formation(poly, 6, starts=2, backend="qpsolvers:daqp")
    b = solve_formation(poly, 6, starts=2, backend="cvxpy:CLARABEL")
    assert a.backend == "qpsolvers:daqp" and b.backend == "cvxpy:CLARABEL"
    assert b.max_violation <= VERIFY_TOL
    assert b.objective == pytest.approx(a.objective, rel=1e-6)
    assert b.times["build"] > 0 and b.times["solve"] > 0
    assert b.times["total"] >= b.times["build"] + b.times["solve"] - 1e-9


def test_cvxpy_subproblem_is_dpp() -> None:
    prob = FormationProblem.create(random_instance(5, 1), 5, faulty=[[0.0, 0.0]])
    sub = CvxpySubproblem(prob, "CLARABEL")
    assert sub.prob.is_dcp(dpp=True)
    assert sub.prob.parameters()  # re-solved through Parameters, not rebuilt


def test_reconfiguration_from_survivors_restores_the_centroid() -> None:
    """Eq. 3.2: survivors' mean is off c_o; faulty robots become obstacles (Eq. 3.1)."""
    poly = random_instance(8, 3)
    full = solve_formation(poly, 8, starts=3)
    failed = [0, 3]
    survivors = np.delete(full.positions, failed, axis=0)
    faulty = full.positions[failed]
    assert np.linalg.norm(survivors.mean(axis=0) - poly.centroid) > 1e-3
    res = solve_formation(poly, 6, faulty=faulty, initial=survivors, starts=1)
    assert res.start == "initial"
    assert res.max_violation <= VERIFY_TOL
    assert _independent_check(poly, res.positions, 0.6, faulty) <= VERIFY_TOL
    assert res.residuals["faulty"] == 0.0
    multi = solve_formation(poly, 6, faulty=faulty, initial=survivors, starts=4)
    assert multi.objective >= res.objective - 1e-9
    assert multi.starts[0]["start"] == "initial"


def test_result_fields_and_determinism() -> None:
    poly = random_instance(5, 2)
    a = solve_formation(poly, 5, starts=3, seed=1)
    b = solve_formation(poly, 5, starts=3, seed=1)
    np.testing.assert_array_equal(a.positions, b.positions)
    d = a.to_dict()
    for key in ("positions", "objective", "max_violation", "iterations", "status", "method",
                "backend", "start", "times"):  # fmt: skip
        assert key in d
    assert set(d["times"]) >= {"build", "solve", "total"}
    assert d["start"] in [s["start"] for s in d["starts"]]
    assert d["objective"] == pytest.approx(
        max(s["objective"] for s in d["starts"] if s["verified"])
    )


def test_large_team_is_feasible() -> None:
    poly = random_instance(60, 0)
    res = solve_formation(poly, 60, starts=1)
    assert res.max_violation <= VERIFY_TOL
    assert res.backend == "qpsolvers:piqp"


def test_large_team_starts_and_polish() -> None:
    # issue 17: above 20 robots the start set is rings + hexagonal packings + random,
    # and the quality default polishes the best results by perturbation (kicks)
    from mrs_convex.bench.formation import random_instance
    from mrs_convex.formation import default_kicks, default_starts
    from mrs_convex.formation.problem import FormationProblem, hex_start, structured_starts

    n = 24
    poly = random_instance(n, 0)
    prob = FormationProblem.create(poly, n)
    q = hex_start(prob, 0.3, (0.5, 1 / 3))
    assert q is not None and q.shape == (n, 2)
    assert prob.residuals(q)["boundary"] == 0.0 and prob.residuals(q)["pairwise"] == 0.0
    labels = [label for label, _ in structured_starts(prob, 12)]
    assert labels[0] == "rings" and sum(lab.startswith("hex") for lab in labels) == 5
    assert not any(lab.startswith(("shape", "circle")) for lab in labels)
    assert default_starts(n) == 12 and default_kicks(n) == 48 and default_kicks(20) == 0
    assert default_starts(50) == 16 and default_kicks(61) == 0
    plain = solve_formation(poly, n, starts=12)  # the same starts, no polish
    res = solve_formation(poly, n)
    assert sum(s["start"].startswith("kick") for s in res.starts) == 48
    assert res.starts[-1]["start"].startswith("refine(")
    assert res.max_violation <= 1e-6
    assert res.objective >= plain.objective - 1e-9
    assert res.objective > plain.objective * (1 + 1e-4)  # measured +0.12 % on this instance


def test_large_team_default_reaches_ipopt_reference() -> None:
    # issue 17: seeded n = 30 instance 3 of the benchmark (random_instance(30, 3)). The
    # best of 30-start IPOPT (CasADi, exact Eq. 2.12; docs/bench/formation_i17.json)
    # reached 110.73863; the former default (12 starts + 24 Gaussian kicks) 110.32024
    # (0.99622 of it); 12 starts alone 110.32024. Measured with the four-move polish:
    # 110.79997 (1.00055 of IPOPT's best), from a kick.
    n = 30
    poly = random_instance(n, 3)
    res = solve_formation(poly, n)
    assert res.max_violation <= VERIFY_TOL
    assert res.objective >= 110.7999
    assert res.objective >= 110.73863  # the IPOPT peer's best
    assert res.start.startswith(("kick", "refine"))


def test_small_team_default_unchanged() -> None:
    # n <= 20 takes none of the large-team path (no kicks, no refine, SCP at ftol 1e-9):
    # the default's objectives are those measured before it (docs/bench/formation_i17.json,
    # n = 12 instances 0 and 2 of the benchmark).
    for i, ref in ((0, 29.51888133121139), (2, 34.02534222678659)):
        res = solve_formation(random_instance(12, i), 12)
        assert res.objective == pytest.approx(ref, rel=1e-12, abs=0.0)
        assert not any(s["start"].startswith(("kick", "refine")) for s in res.starts)
        assert len(res.starts) == 30


def test_polish_moves() -> None:
    # the four kicks of the large-team polish keep the shape; reinsert moves one of the
    # robots nearest c_o into the object's largest sampled hole
    from mrs_convex.formation.polish import KICK_MOVES, REINSERT_INNER
    from mrs_convex.formation.problem import FormationProblem

    n = 24
    prob = FormationProblem.create(random_instance(n, 0), n)
    q = solve_formation(prob.polygon, n, starts=1).positions
    rng = np.random.default_rng(5)
    names = [name for name, _ in KICK_MOVES]
    assert names == ["gauss(0.15)", "local(0.6, 3)", "gauss(0.25)", "reinsert"]
    for _, move in KICK_MOVES:
        out = move(rng, q, prob)
        assert out.shape == q.shape and not np.array_equal(out, q)
    out = dict(KICK_MOVES)["reinsert"](rng, q, prob)
    shift = np.linalg.norm(out - q, axis=1)
    moved = int(np.argmax(shift))
    inner = np.argsort(np.linalg.norm(q - prob.centroid, axis=1))[:REINSERT_INNER]
    assert moved in inner and shift[moved] > prob.params.d_r
    others = np.delete(q, moved, axis=0)
    gap_new = np.min(np.linalg.norm(others - out[moved], axis=1))
    assert gap_new > 0.5 * prob.params.d_r
    local = dict(KICK_MOVES)["local(0.6, 3)"](rng, q, prob)
    assert np.sum(np.any(local != q, axis=1)) < n  # only the cluster moved
