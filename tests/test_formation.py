"""The formation problem (Eq. 2.1-2.12, 3.1-3.2): objective, residual check, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrs_convex.exceptions import InfeasibleError, InvalidInputError, SolverError
from mrs_convex.formation import (
    FormationProblem,
    constraint_residuals,
    formation_objective,
    formation_order,
    packing_bound,
    solve_formation,
)
from mrs_convex.formation.problem import objective_gradient, structured_starts
from mrs_convex.formation.scp import resolve_backend
from mrs_convex.geometry import ConvexPolygon
from mrs_convex.params import FormationParams

SQUARE = ConvexPolygon([[0, 0], [4, 0], [4, 4], [0, 4]])


def test_objective_square_by_hand() -> None:
    # 4 robots at (1,1),(3,1),(3,3),(1,3) about c_o = (2,2): each edge is 1 from c_o,
    # each robot sqrt(2) from c_o -> 4 * 1 + 0.5 * 4 * 2 = 8 (Eq. 2.1, 2.3, 2.6).
    q = np.array([[1, 1], [3, 1], [3, 3], [1, 3]], float)
    assert formation_objective(q, [2, 2], 0.5) == pytest.approx(8.0)
    # the order of the rows must not matter: the edges follow the angular order
    assert formation_objective(q[[2, 0, 3, 1]], [2, 2], 0.5) == pytest.approx(8.0)


def test_objective_ignores_row_order_at_angle_ties() -> None:
    # issue 14.8: (1, 0) and (2, 0) lie on one ray from c_o; a stable sort on the angle
    # alone let their row order pick the polygon (10.0147 against 9.9753).
    q = np.array([[1.0, 0.0], [2.0, 0.0], [-1.0, 1.5], [-2.0, -1.5]])
    swapped = q[[1, 0, 2, 3]]
    assert formation_objective(q, [0, 0], 0.5) == formation_objective(swapped, [0, 0], 0.5)
    # the documented tie rule: nearer first, so the edges are (1,0)-(2,0)-(-1,1.5)
    assert formation_order(q, [0, 0]).tolist() == [3, 0, 1, 2]
    assert formation_order(swapped, [0, 0]).tolist() == [3, 1, 0, 2]
    a, b, c3, d = q[3], q[0], q[1], q[2]

    def cross(e: np.ndarray, w: np.ndarray) -> float:  # the 2-D cross product (z of 3-D)
        return float(e[0] * w[1] - e[1] * w[0])

    expect = sum(
        abs(cross(v - u, -u)) / np.linalg.norm(v - u) for u, v in ((a, b), (b, c3), (c3, d), (d, a))
    ) + 0.5 * float(np.sum(q**2))
    assert formation_objective(q, [0, 0], 0.5) == pytest.approx(expect, rel=1e-14)
    _, g1 = objective_gradient(q, [0, 0], 0.5)
    _, g2 = objective_gradient(swapped, [0, 0], 0.5)
    np.testing.assert_array_equal(g1[[1, 0, 2, 3]], g2)


# Points on a coarse grid about a grid centroid: many robots share a ray from c_o (and
# some coincide), the cases where the order of the rows could leak into the polygon.
_grid_points = st.lists(st.tuples(st.integers(-3, 3), st.integers(-3, 3)), min_size=3, max_size=9)


@settings(max_examples=150, deadline=None)
@given(pts=_grid_points, center=st.tuples(st.integers(-1, 1), st.integers(-1, 1)),
       perm_seed=st.integers(0, 2**32 - 1), w=st.sampled_from([0.0, 0.5, 1.3]))  # fmt: skip
def test_objective_never_depends_on_row_order(pts, center, perm_seed, w) -> None:
    q = 0.5 * np.array(pts, dtype=float)
    c = 0.5 * np.array(center, dtype=float)
    perm = np.random.default_rng(perm_seed).permutation(q.shape[0])
    assert formation_objective(q[perm], c, w) == formation_objective(q, c, w)
    if np.unique(q, axis=0).shape[0] == q.shape[0]:  # the smooth piece needs distinct robots
        assert objective_gradient(q[perm], c, w)[0] == pytest.approx(
            formation_objective(q, c, w), rel=1e-12, abs=1e-12
        )


def test_gradient_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(9, 2))
    c = np.array([0.2, -0.1])
    val, grad = objective_gradient(q, c, 0.7)
    assert val == pytest.approx(formation_objective(q, c, 0.7))
    num = np.zeros_like(q)
    for i in range(9):
        for j in range(2):
            d = np.zeros_like(q)
            d[i, j] = 1e-6
            num[i, j] = (
                formation_objective(q + d, c, 0.7) - formation_objective(q - d, c, 0.7)
            ) / 2e-6
    np.testing.assert_allclose(grad, num, atol=1e-6)


def test_residuals_name_each_violation() -> None:
    prob = FormationProblem.create(SQUARE, 4, faulty=[[2.0, 1.0]])
    good = np.array([[0.5, 2.0], [2.0, 3.5], [3.5, 2.0], [2.0, 0.5]])
    res = constraint_residuals(good, prob)
    assert res["boundary"] == 0 and res["pairwise"] == 0 and res["centroid"] < 1e-12
    assert res["faulty"] == pytest.approx(0.1)  # (2, .5) is 0.5 from the faulty robot, d_r 0.6
    out = good + np.array([[-1.0, 0], [0, 0], [0, 0], [1.0, 0]])  # centroid kept, one outside
    assert constraint_residuals(out, prob)["boundary"] == pytest.approx(0.5)
    close = np.array([[1.8, 2.0], [2.2, 2.0], [1.0, 1.0], [3.0, 3.0]])
    assert constraint_residuals(close, prob)["pairwise"] == pytest.approx(0.2)
    shifted = good + 0.25
    assert constraint_residuals(shifted, prob)["centroid"] == pytest.approx(0.25 * np.sqrt(2))
    with pytest.raises(InvalidInputError, match="must have 4 rows, got 3"):
        constraint_residuals(good[:3], prob)


def test_margin_moves_the_boundary_inward() -> None:
    prob = FormationProblem.create(SQUARE, 4, params=FormationParams(margin=0.3))
    q = np.array([[0.1, 2.0], [2.0, 3.9], [3.9, 2.0], [2.0, 0.1]])
    assert constraint_residuals(q, prob)["boundary"] == pytest.approx(0.2)


def test_packing_bound_is_valid_and_useful() -> None:
    # a 4 x 4 square holds a 7 x 7 grid at d_r = 0.6 (49 points) ...
    assert packing_bound(SQUARE, 0.6) >= 49
    # ... and the bound is not absurdly loose (a hexagonal packing gives about 60)
    assert packing_bound(SQUARE, 0.6) <= 80


def test_starts_are_deterministic_and_labelled() -> None:
    prob = FormationProblem.create(SQUARE, 6)
    a = structured_starts(prob, 7, seed=4)
    b = structured_starts(prob, 7, seed=4)
    assert [s[0] for s in a] == [s[0] for s in b] and len(a) == 7
    for (_, qa), (_, qb) in zip(a, b, strict=True):
        np.testing.assert_array_equal(qa, qb)
        assert qa.shape == (6, 2)
    assert any(lbl.startswith("random") for lbl, _ in a)
    assert any(lbl.startswith("shape") for lbl, _ in a)


@pytest.mark.parametrize("n", [1, 2])
def test_fewer_than_three_robots_is_infeasible(n: int) -> None:
    with pytest.raises(InfeasibleError, match=rf"n_robots = {n}.*d_r = 0.6.*area 16"):
        solve_formation(SQUARE, n)


@pytest.mark.parametrize("n", [0, -3])
def test_no_robots_is_bad_input(n: int) -> None:
    with pytest.raises(InvalidInputError, match=rf"n_robots must be a positive integer, got {n}"):
        solve_formation(SQUARE, n)


def test_too_many_robots_names_n_dr_and_size() -> None:
    with pytest.raises(InfeasibleError, match=r"n = 200 .*d_r = 0.6 m.*area 16 m\^2"):
        solve_formation(SQUARE, 200)


def test_faulty_robots_that_leave_no_room() -> None:
    ang = np.deg2rad([90, 210, 330])
    tri = ConvexPolygon(0.45 * np.column_stack([np.cos(ang), np.sin(ang)]))
    # 3 robots fit alone (side 0.78 >= d_r = 0.5) ...
    res = solve_formation(tri, 3, params=FormationParams(d_r=0.5), starts=3)
    assert res.max_violation <= 1e-6
    # ... but every point lies within 0.45 of the centroid: a faulty robot there leaves
    # no room (found by the failure of every start, not by the a-priori bound).
    with pytest.raises(InfeasibleError, match=r"n = 3 robots at d_r = 0.5 m .*area 0.263"):
        solve_formation(tri, 3, faulty=[[0.0, 0.0]], params=FormationParams(d_r=0.5), starts=3)
    # and the a-priori check: a team that fills the square, plus faulty robots inside
    grid = [[x, y] for x in (0.5, 1.5, 2.5, 3.5) for y in (0.5, 1.5, 2.5, 3.5)]
    n_max = packing_bound(SQUARE, 0.6)
    with pytest.raises(InfeasibleError, match="faulty robots leave no room"):
        solve_formation(SQUARE, n_max - 4, faulty=grid)


def test_margin_larger_than_inradius_is_infeasible() -> None:
    with pytest.raises(InfeasibleError, match=r"margin = 2\.5"):
        solve_formation(SQUARE, 4, params=FormationParams(margin=2.5))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "newton"}, "method must be one of"),
        ({"backend": "nosuchsolver"}, "unknown backend 'nosuchsolver'"),
        ({"backend": "qpsolvers:gurobi_x"}, "not installed"),
        ({"backend": "matlab:fmincon"}, "family must be"),
        ({"method": "slsqp", "backend": "qpsolvers:daqp"}, "single backend"),
        ({"starts": 0}, "starts must be an integer from 1 to 1000"),
        ({"starts": 2.5}, "starts must be an integer from 1 to 1000"),
        ({"starts": 10**6}, r"starts must be an integer from 1 to 1000 .* got 1000000"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"initial": np.zeros((3, 2))}, r"initial must have shape \(4, 2\)"),
        ({"initial": [[0, 0], [1, 1], [2, np.nan], [3, 3]]}, "initial must be finite"),
        ({"faulty": [1.0, 2.0, 3.0]}, "faulty must have shape"),
        ({"params": {"d_r": 0.6}}, "params must be a FormationParams"),
    ],
)
def test_bad_arguments_raise_invalid_input(kwargs: dict, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        solve_formation(SQUARE, 4, **kwargs)


def test_bad_polygon_and_count() -> None:
    with pytest.raises(InvalidInputError, match="not convex"):
        solve_formation([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], 4)
    with pytest.raises(InvalidInputError, match="n_robots must be an integer"):
        solve_formation(SQUARE, 4.0)  # type: ignore[arg-type]


def test_backend_naming() -> None:
    assert resolve_backend(None, 12) == ("qpsolvers", "daqp")
    assert resolve_backend("cvxpy") == ("cvxpy", "CLARABEL")
    assert resolve_backend("cvxpy/clarabel") == ("cvxpy", "CLARABEL")
    assert resolve_backend("daqp") == ("qpsolvers", "daqp")
    assert resolve_backend("QPSOLVERS:OSQP") == ("qpsolvers", "osqp")


def test_solver_failure_is_wrapped(monkeypatch: pytest.MonkeyPatch) -> None:
    import daqp

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("backend exploded")

    # qpsolvers:daqp hands qpsolvers' arrays to daqp.solve itself (scp._solve_daqp)
    monkeypatch.setattr(daqp, "solve", broken)
    with pytest.raises(SolverError, match=r"\[qpsolvers:daqp\].*backend exploded"):
        solve_formation(SQUARE, 4, starts=2)


def test_qpsolvers_daqp_subproblem_is_qpsolvers_call() -> None:
    """The wrapper-free qpsolvers:daqp path gives qpsolvers.solve_qp's step bit for bit."""
    from mrs_convex.formation.problem import FormationProblem, _value_and_gradient
    from mrs_convex.formation.scp import QpsolversSubproblem, linearize, restore_feasibility

    rng = np.random.default_rng(7)
    problem = FormationProblem.create(SQUARE, 6, faulty=np.array([[0.4, 0.5]]))
    fast = QpsolversSubproblem(problem, "daqp")
    assert fast._daqp is not None
    ref = QpsolversSubproblem(problem, "daqp")
    ref._daqp = None  # the generic path through qpsolvers.solve_qp
    q0 = rng.uniform(0.2, 1.8, size=(6, 2))
    restored, _ = restore_feasibility(problem, q0, ref)
    assert restored is not None
    for radius, delta in ((None, None), (0.05, 0.03), (0.5, 0.4)):
        lin = linearize(problem, restored if delta else q0, radius)
        _, grad = _value_and_gradient(restored, problem.centroid, problem.params.w)
        if delta is None:
            grad = np.zeros_like(grad)
        a = fast.solve(lin, grad, 3.0, delta)
        b = ref.solve(lin, grad, 3.0, delta)
        assert a is not None and b is not None
        assert np.array_equal(a, b)
