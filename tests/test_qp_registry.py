"""The QP backend registry shared by the formation SCP and the safety filter."""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex import InvalidInputError, SolverError, qp
from mrs_convex.formation import solve_formation
from mrs_convex.formation.scp import resolve_backend as scp_resolve


def _eq_problem() -> qp.QPProblem:
    # min 1/2 |x|^2 - (3, 1).x  s.t.  x0 + x1 = 1, x0 - x1 <= 0.5, -2 <= x <= 2
    # KKT by hand: on the equality line x = (t, 1 - t); cost 1/2(t^2 + (1-t)^2) - 3t - (1-t)
    # -> t = 1.5, which violates x0 - x1 = 2t - 1 <= 0.5 (t <= 0.75): x = (0.75, 0.25).
    return qp.QPProblem(
        np.eye(2), np.array([-3.0, -1.0]), np.array([[1.0, -1.0]]), np.array([0.5]),
        np.array([[1.0, 1.0]]), np.array([1.0]), np.full(2, -2.0), np.full(2, 2.0),
    )  # fmt: skip


@pytest.mark.parametrize("name", [*qp.backend_names(("direct", "qpsolvers")), "cvxpy:CLARABEL"])
def test_every_backend_solves_the_hand_computed_qp(name):
    sol = qp.make_backend(name).solve(_eq_problem())
    assert sol.found and sol.backend == name
    np.testing.assert_allclose(sol.x, [0.75, 0.25], atol=1e-5)
    assert sol.primal_residual() < 1e-5


def test_names_resolve_to_one_scheme():
    assert qp.resolve_backend("direct:daqp") == ("direct", "daqp")
    assert qp.resolve_backend("daqp") == ("qpsolvers", "daqp")  # bare = qpsolvers first
    assert qp.resolve_backend("direct") == ("direct", "daqp")
    assert qp.resolve_backend("cvxpy") == ("cvxpy", "CLARABEL")
    assert qp.resolve_backend("cvxpy:clarabel") == ("cvxpy", "CLARABEL")
    avail = qp.available_backends()
    assert set(avail) == {"direct", "qpsolvers", "cvxpy"} and avail["direct"] == ["daqp"]
    assert "qpsolvers:daqp" in qp.backend_names()


def test_old_slash_spelling_is_read_with_a_deprecation_warning():
    with pytest.warns(DeprecationWarning, match="write 'qpsolvers:quadprog'"):
        assert qp.resolve_backend("qpsolvers/quadprog") == ("qpsolvers", "quadprog")


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("nosuch", r"unknown backend 'nosuch'; installed: direct:daqp, qpsolvers:"),
        ("qpsolvers:nosuch", r"not installed for qpsolvers; installed: \["),
        ("matlab:quadprog", "family must be one of 'direct', 'qpsolvers', 'cvxpy'"),
        ("direct:osqp", r"not installed for direct; installed: \['daqp'\]"),
        ("", "must be a string"),
    ],
)
def test_unknown_names_list_what_is_installed(name, match):
    with pytest.raises(InvalidInputError, match=match):
        qp.make_backend(name)


def test_backend_failure_is_a_solver_error_with_the_cause(monkeypatch):
    import qpsolvers

    bad = qp.QPProblem(np.eye(2), np.zeros(2), np.ones((1, 3)), np.ones(1))  # G is (1, 3)
    with pytest.raises(InvalidInputError, match=r"QPProblem\.G"):
        qp.solve_qp(bad)
    with pytest.raises(InvalidInputError, match=r"QPProblem\.G"):  # checked before DAQP reads
        qp.make_backend("direct:daqp").solve(bad)

    def broken(*args, **kwargs):
        raise RuntimeError("exploded")

    monkeypatch.setattr(qpsolvers, "solve_qp", broken)
    with pytest.raises(SolverError, match=r"\[qpsolvers:quadprog\] RuntimeError: exploded") as e:
        qp.make_backend("qpsolvers:quadprog").solve(_eq_problem())
    assert isinstance(e.value.__cause__, RuntimeError)


def test_residual_rejects_nan_and_wrong_shapes():
    p = _eq_problem()
    assert p.residual(np.array([np.nan, 0.0])) == np.inf
    assert p.residual(np.zeros(3)) == np.inf
    assert p.residual(None) == np.inf
    assert p.residual(np.array([0.75, 0.25])) == pytest.approx(0.0, abs=1e-15)
    assert p.residual(np.array([1.0, 1.0])) == pytest.approx(1.0)  # the equality is off by 1


def test_formation_runs_on_the_direct_backend_like_qpsolvers_daqp():
    assert scp_resolve("direct:daqp") == ("direct", "daqp")
    square = [[0, 0], [4, 0], [4, 4], [0, 4]]
    a = solve_formation(square, 6, starts=2, backend="qpsolvers:daqp")
    b = solve_formation(square, 6, starts=2, backend="direct:daqp")
    assert b.backend == "direct:daqp" and a.backend == "qpsolvers:daqp"
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-6)
