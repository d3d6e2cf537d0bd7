"""The QP safety filter: each barrier family alone, the infeasibility policy, answer
verification, backend agreement, and input validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrs_convex import (
    ConvexPolygon,
    IAPFParams,
    InvalidInputError,
    SafetyFilter,
    SafetyParams,
    SafetyResult,
    SolverError,
)
from mrs_convex.geometry import balance_halfplanes, hull_margin
from mrs_convex.qp import QPSolution
from mrs_convex.safety import available_backends

DT = 0.01
GAMMA = 0.5
SQUARE = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
NONE = np.zeros((0, 2))


def make(dt: float = DT, v_max: float = 10.0, **safety) -> SafetyFilter:
    return SafetyFilter(SafetyParams(gamma=GAMMA, **safety), IAPFParams(v_max=v_max), dt)


def project_halfplane(u, a, b):
    """Closed-form minimiser of ||x - u||^2 s.t. a.x >= b."""
    u = np.asarray(u, float)
    a = np.asarray(a, float)
    gap = b - a @ u
    return u if gap <= 0 else u + gap / (a @ a) * a


# -- keep-in -----------------------------------------------------------------------------
def test_keep_in_corrects_a_command_that_leaves_the_object():
    f = make()
    q = np.array([1.9, 1.0])  # 0.1 m from the right edge
    r = f.filter_mover(q, [10.0, 2.0], SQUARE, NONE, None)
    # n = (-1, 0), h = 0.1: -u_x >= -(gamma/dt) 0.1 = -5  ->  u_x <= 5, u_y free
    np.testing.assert_allclose(r.command, [5.0, 2.0], atol=1e-7)
    assert r.status == "ok" and r.changed and not r.fast_path
    assert r.correction == pytest.approx(5.0, abs=1e-7)
    q_next = q + DT * r.command
    assert SQUARE.boundary_distance(q_next) >= (1 - GAMMA) * 0.1 - 1e-9
    assert r.boundary == pytest.approx(0.1)


def test_keep_in_leaves_a_safe_command_alone():
    f = make()
    u = np.array([4.0, -3.0])
    r = f.filter_mover([1.9, 1.0], u, SQUARE, NONE, None)
    assert r.status == "ok" and not r.changed and r.fast_path
    assert r.correction == 0.0
    np.testing.assert_array_equal(r.command, u)


def test_keep_in_honours_the_boundary_margin():
    f = make(boundary_margin=0.05)
    r = f.filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, None)
    # h = 0.1 - 0.05: u_x <= 0.5 * 0.05 / 0.01 = 2.5
    np.testing.assert_allclose(r.command, [2.5, 0.0], atol=1e-7)


# -- clearance ---------------------------------------------------------------------------
def test_clearance_corrects_a_command_towards_an_obstacle():
    f = make()
    q = np.array([1.0, 1.0])
    obs = np.array([[1.4, 1.2]])
    u = np.array([8.0, 4.0])
    r = f.filter_mover(q, u, SQUARE, obs, None)
    d = np.linalg.norm(q - obs[0])
    g = (q - obs[0]) / d
    expected = project_halfplane(u, g, -(GAMMA / DT) * (d - 0.3))
    np.testing.assert_allclose(r.command, expected, atol=1e-7)
    assert r.changed and r.clearance == pytest.approx(d)
    # the true (nonlinear) barrier after the Euler step
    d_next = np.linalg.norm(q + DT * r.command - obs[0])
    assert d_next - 0.3 >= (1 - GAMMA) * (d - 0.3) - 1e-9


def test_clearance_leaves_a_command_away_from_the_obstacle_alone():
    f = make()
    u = np.array([-8.0, -4.0])
    r = f.filter_mover([1.0, 1.0], u, SQUARE, np.array([[1.4, 1.2]]), None)
    assert not r.changed and r.fast_path
    np.testing.assert_array_equal(r.command, u)


def test_clearance_uses_the_configured_distance_and_clears_supports_too():
    f = make(clearance=0.5)
    q = np.array([1.0, 1.0])
    # the support is not an obstacle argument, but is cleared all the same
    r = f.filter_mover(q, [10.0, 0.0], SQUARE, NONE, np.array([[1.6, 1.0], [0.4, 0.4], [0.4, 1.6]]))
    # h = 0.6 - 0.5 = 0.1: u_x <= 5 (the other supports are far; they hold c_o alone)
    assert r.command[0] == pytest.approx(5.0, abs=1e-7)


# -- balance -----------------------------------------------------------------------------
SUPPORTS = np.array([[0.3, 0.3], [1.7, 0.3]])  # do not hold c_o = (1, 1) alone


def test_balance_corrects_a_command_that_would_tip_the_object():
    f = make(balance_margin=0.0)
    q = np.array([1.15, 1.2])  # inside the cone above c_o, 0.035 m from its side
    u = np.array([10.0, -10.0])  # heads down-right, out of the cone
    r = f.filter_mover(q, u, SQUARE, NONE, SUPPORTS)
    assert r.changed and r.status == "ok"
    normals, offsets = balance_halfplanes(SQUARE.centroid, SUPPORTS)
    h = normals @ q - offsets
    h_next = normals @ (q + DT * r.command) - offsets
    assert np.all(h_next >= (1 - GAMMA) * h - 1e-9)
    assert hull_margin(SQUARE.centroid, np.vstack([SUPPORTS, q + DT * r.command])) >= 0
    # unfiltered, one step tips it
    assert hull_margin(SQUARE.centroid, np.vstack([SUPPORTS, q + DT * u])) < 0
    assert r.balance == pytest.approx(float(np.min(h)))


def test_balance_leaves_a_command_inside_the_cone_alone():
    f = make()
    u = np.array([0.0, 5.0])  # straight up, deeper into the cone
    r = f.filter_mover([1.0, 1.3], u, SQUARE, NONE, SUPPORTS)
    assert not r.changed and r.fast_path
    assert r.balance > 0


def test_free_mover_has_no_balance_rows():
    # three supports hold c_o alone: the mover may go anywhere (not near an edge)
    sup = np.array([[0.3, 0.3], [1.7, 0.3], [1.0, 1.8]])
    u = np.array([-10.0, 0.0])
    r = make().filter_mover([1.0, 1.0], u, SQUARE, NONE, sup)
    assert r.balance == math.inf and not r.changed


# -- speed box ---------------------------------------------------------------------------
def test_speed_box_clips_each_component():
    f = make(v_max=2.0)
    r = f.filter_mover([1.0, 1.0], [3.0, -1.0], SQUARE, NONE, None)
    np.testing.assert_allclose(r.command, [2.0, -1.0], atol=1e-7)
    r = f.filter_mover([1.0, 1.0], [-2.0, 2.0], SQUARE, NONE, None)
    assert not r.changed  # |u_x|, |u_y| <= v_max: a box, not a disc


# -- transport ---------------------------------------------------------------------------
def test_transport_keeps_every_robot_clear_with_one_velocity():
    f = make()
    robots = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    obs = np.array([[1.4, 0.1], [-0.5, 1.0]])
    v = np.array([10.0, 0.0])
    r = f.filter_transport(robots, v, obs)
    assert r.changed and r.command.shape == (2,)
    d = np.linalg.norm(robots[:, None] - obs[None], axis=-1) - 0.3
    d_next = np.linalg.norm(robots[:, None] + DT * r.command - obs[None], axis=-1) - 0.3
    assert np.all(d_next >= (1 - GAMMA) * d - 1e-9)
    assert r.boundary == math.inf
    assert r.clearance == pytest.approx(np.linalg.norm(robots[1] - obs[0]))
    # robot (1, 0) was the binding one: moving +x it would come within 0.3 m in 2 steps
    safe = f.filter_transport(robots, [-10.0, 0.0], np.array([[1.4, 0.1]]))
    assert not safe.changed


# -- several movers ----------------------------------------------------------------------
def test_movers_pairwise_rows_couple_two_robots():
    f = make()
    Q = np.array([[0.8, 1.0], [1.2, 1.0]])  # 0.4 apart: h = 0.1
    U = np.array([[5.0, 0.0], [-5.0, 0.0]])  # closing at 10 m/s
    r = f.filter_movers(Q, U, SQUARE, NONE)
    assert r.command.shape == (2, 2) and r.changed
    # g = (-1, 0): -(u1x - u2x) >= -5  ->  u1x - u2x <= 5; symmetric projection
    np.testing.assert_allclose(r.command, [[2.5, 0.0], [-2.5, 0.0]], atol=1e-7)
    gap = np.linalg.norm(np.diff(Q + DT * r.command, axis=0))
    assert gap - 0.3 >= (1 - GAMMA) * 0.1 - 1e-9
    parallel = f.filter_movers(Q, np.array([[0.0, 3.0], [0.0, 3.0]]), SQUARE, NONE)
    assert not parallel.changed


def test_movers_keep_in_and_obstacles_per_robot():
    f = make()
    Q = np.array([[1.9, 1.0], [0.5, 0.5]])
    U = np.array([[10.0, 0.0], [0.0, 10.0]])
    r = f.filter_movers(Q, U, SQUARE, np.array([[0.5, 1.0]]))
    assert r.command[0, 0] == pytest.approx(5.0, abs=1e-7)  # keep-in, robot 0
    # robot 1: obstacle 0.5 above, h = 0.2 -> u_y <= 10
    assert r.command[1, 1] == pytest.approx(10.0, abs=1e-7)
    U[1] = [0.0, 10.0]
    r2 = f.filter_movers(Q, U, SQUARE, np.array([[0.5, 0.9]]))  # h = 0.1 -> u_y <= 5
    assert r2.command[1, 1] == pytest.approx(5.0, abs=1e-7)


# -- infeasibility policy ----------------------------------------------------------------
def test_relaxed_balance_margin_when_strict_qp_is_infeasible():
    # v_max too small to restore the margin at rate gamma/dt: strict QP infeasible
    f = make(v_max=0.5, balance_margin=0.02)
    q = np.array([1.0, 1.0])  # exactly at the apex: zero-margin barrier h0 = 0
    r = f.filter_mover(q, [0.0, -1.0], SQUARE, NONE, SUPPORTS)
    assert r.status == "relaxed"
    assert r.reason is not None and "relaxed" in r.reason
    assert 0.0 < r.relaxation <= 1.0
    # zero-margin balance stays hard
    normals, offsets = balance_halfplanes(SQUARE.centroid, SUPPORTS)
    assert np.all(normals @ (q + DT * r.command) - offsets >= -1e-9)
    assert np.all(np.abs(r.command) <= 0.5 + 1e-9)


def test_hold_when_even_the_relaxed_qp_is_infeasible():
    f = make(v_max=0.5)
    r = f.filter_mover([1.0, 0.9], [0.0, -1.0], SQUARE, NONE, SUPPORTS)  # already tipping
    assert r.status == "hold"
    np.testing.assert_array_equal(r.command, [0.0, 0.0])
    assert r.changed and r.correction == pytest.approx(1.0)
    assert "balance" in r.reason and r.balance < 0


def test_hold_names_the_violated_clearance():
    f = make()
    obs = np.array([[1.05, 1.0], [0.95, 1.0]])  # robot squeezed between two obstacles
    r = f.filter_mover([1.0, 1.0], [1.0, 0.0], SQUARE, obs, None)
    assert r.status == "hold" and r.reason is not None
    assert "clearance" in r.reason and "[1.05, 1.0]" in r.reason
    np.testing.assert_array_equal(r.command, [0.0, 0.0])


def test_transport_hold_without_balance_rows():
    f = make()
    robots = np.array([[0.0, 0.0], [1.0, 0.0]])
    obs = np.array([[0.1, 0.0], [-0.1, 0.0]])
    r = f.filter_transport(robots, [1.0, 1.0], obs)
    assert r.status == "hold" and "obstacle" in r.reason


# -- verification of backend answers -----------------------------------------------------
class _LyingBackend:
    """Says it solved the QP and returns a command that violates it."""

    name = "liar"

    def __init__(self, answer):
        self.answer = answer
        self.calls = 0

    def solve(self, problem):
        self.calls += 1
        x = np.array(self.answer, dtype=float)[: problem.n]
        return QPSolution(problem, x, True, 1e-6, self.name, "optimal")


@pytest.mark.parametrize("answer", [[10.0, 0.0], [np.nan, 0.0], [50.0, 0.0]])
def test_wrong_backend_answer_is_rejected_and_resolved_by_the_fallback(answer):
    f = make(backend="quadprog")  # fallback "direct:daqp" by default
    f.backend = _LyingBackend(answer)
    r = f.filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, None)
    assert f.backend.calls == 1
    assert r.backend == "direct:daqp" and r.status == "ok"
    np.testing.assert_allclose(r.command, [5.0, 0.0], atol=1e-7)


def test_wrong_backend_answer_without_fallback_holds():
    f = make(fallback=None)
    f.backend = _LyingBackend([10.0, 0.0])
    r = f.filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, None)
    assert r.status == "hold"
    assert "liar" in r.reason and "violates" in r.reason
    np.testing.assert_array_equal(r.command, [0.0, 0.0])


def test_answer_within_verify_tol_is_accepted():
    f = make(fallback=None, verify_tol=1e-3)
    f.backend = _LyingBackend([5.0005, 0.0])  # violates u_x <= 5 by 5e-4
    r = f.filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, None)
    assert r.status == "ok" and r.backend == "liar"


def test_backend_exception_is_wrapped_in_solver_error(monkeypatch):
    f = make()

    def boom(*args, **kwargs):
        raise ValueError("bad data")

    monkeypatch.setattr(f.backend, "_daqp", type("D", (), {"solve": staticmethod(boom)}))
    with pytest.raises(SolverError, match="bad data") as info:
        f.filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, None)
    assert info.value.backend == "direct:daqp"
    assert isinstance(info.value.__cause__, ValueError)


def _random_case(rng):
    q = rng.uniform(0.4, 1.6, 2)
    obs = q + rng.normal(size=(3, 2)) * 0.35
    obs = obs[np.linalg.norm(obs - q, axis=1) > 0.32]
    u = rng.uniform(-10, 10, 2)
    return q, u, obs


@pytest.mark.parametrize(
    "backend",
    [f"qpsolvers:{s}" for s in available_backends()["qpsolvers"]] + ["cvxpy:CLARABEL"],
)
def test_every_backend_agrees_with_daqp(backend):
    rng = np.random.default_rng(3)
    daqp = SafetyFilter(SafetyParams(gamma=GAMMA), IAPFParams(), DT, fast_path=False)
    other = SafetyFilter(
        SafetyParams(gamma=GAMMA, backend=backend, fallback=None),
        IAPFParams(),
        DT,
        fast_path=False,
    )
    solved = 0
    for i in range(8):
        q, u, obs = _random_case(rng)
        sup = None
        if i % 2:  # a mover inside its balance cone (above c_o = (1, 1))
            q = np.array([1.0 + rng.uniform(-0.2, 0.2), 1.0 + rng.uniform(0.25, 0.6)])
            sup = SUPPORTS
        a = daqp.filter_mover(q, u, SQUARE, obs, sup)
        b = other.filter_mover(q, u, SQUARE, obs, sup)
        assert a.status == b.status
        if a.status == "ok":
            assert b.backend == other.backend.name  # its own answer, verified
            np.testing.assert_allclose(b.command, a.command, atol=1e-3)
            solved += 1
    assert solved >= 6


# -- QP optimality against closed forms ---------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(
    x=st.floats(0.05, 1.95),
    y=st.floats(0.05, 1.95),
    ux=st.floats(-10, 10),
    uy=st.floats(-10, 10),
)
def test_single_edge_answer_is_the_projection(x, y, ux, uy):
    # far from three edges, near at most one: the QP is one half-plane plus the box
    f = make(dt=0.001)
    q = np.array([x, y])
    r = f.filter_mover(q, [ux, uy], SQUARE, NONE, None)
    rows = [
        (n, -(GAMMA / 0.001) * (n @ q - e))
        for n, e in zip(SQUARE.inward_normals, SQUARE.offsets, strict=True)
    ]
    x_exp = np.array([ux, uy])
    for n, b in rows:
        x_exp = project_halfplane(x_exp, n, b)
    # in a square the edge rows are axis-aligned: sequential projection is exact
    np.testing.assert_allclose(r.command, np.clip(x_exp, -10, 10), atol=1e-6)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_filtered_step_keeps_every_true_barrier(seed):
    rng = np.random.default_rng(seed)
    poly = ConvexPolygon(np.array([[0, 0], [3, 0], [3.5, 2], [1, 3], [-0.5, 1.5]]))
    f = make(dt=rng.choice([0.002, 0.02, 0.1]))
    q = rng.uniform([0.0, 0.3], [3.0, 2.5])
    if not poly.contains(q):
        q = poly.centroid + 0.5 * (q - poly.centroid)
    obs = rng.uniform(-0.5, 3.5, size=(6, 2))
    obs = obs[np.linalg.norm(obs - q, axis=1) > 0.31]
    u = rng.uniform(-10, 10, 2)
    r = f.filter_mover(q, u, poly, obs, None)
    if r.status == "hold":
        return
    q1 = q + f.dt * r.command
    h_edge = poly.signed_distances(q)
    assert np.all(poly.signed_distances(q1) >= (1 - GAMMA) * h_edge - 1e-8)
    if obs.shape[0]:
        h = np.linalg.norm(q - obs, axis=1) - 0.3
        h1 = np.linalg.norm(q1 - obs, axis=1) - 0.3
        assert np.all(h1 >= (1 - GAMMA) * h - 1e-8)
    assert np.all(np.abs(r.command) <= 10 + 1e-6)


def test_fast_path_off_gives_the_same_answers():
    rng = np.random.default_rng(1)
    on = make()
    off = SafetyFilter(SafetyParams(gamma=GAMMA), IAPFParams(), DT, fast_path=False)
    hits = 0
    for _ in range(30):
        q, u, obs = _random_case(rng)
        a = on.filter_mover(q, u, SQUARE, obs, None)
        b = off.filter_mover(q, u, SQUARE, obs, None)
        assert not b.fast_path
        hits += a.fast_path
        np.testing.assert_allclose(a.command, b.command, atol=1e-7)
    assert 0 < hits < 30


# -- inputs ------------------------------------------------------------------------------
def test_bad_inputs_raise_named_errors():
    f = make()
    with pytest.raises(InvalidInputError, match="u_nom"):
        f.filter_mover([1, 1], [1, 2, 3], SQUARE, NONE, None)
    with pytest.raises(InvalidInputError, match="obstacles"):
        f.filter_mover([1, 1], [1, 2], SQUARE, np.zeros((3, 3)), None)
    with pytest.raises(InvalidInputError, match="polygon"):
        f.filter_mover([1, 1], [1, 2], [[0, 0], [1, 0], [0, 1]], NONE, None)
    with pytest.raises(InvalidInputError, match="q"):
        f.filter_mover([np.nan, 1], [1, 2], SQUARE, NONE, None)
    with pytest.raises(InvalidInputError, match="supports"):
        f.filter_mover([1, 1], [1, 2], SQUARE, NONE, np.zeros((0, 2)))
    with pytest.raises(InvalidInputError, match="U_nom"):
        f.filter_movers(np.ones((2, 2)), np.ones((3, 2)), SQUARE, NONE)
    with pytest.raises(InvalidInputError, match="robots"):
        f.filter_transport(np.zeros((0, 2)), [1, 0], NONE)
    with pytest.raises(InvalidInputError, match="dt"):
        SafetyFilter(SafetyParams(), IAPFParams(), dt=0.0)
    with pytest.raises(InvalidInputError, match="nosuch"):
        SafetyFilter(SafetyParams(backend="nosuch"), IAPFParams(), dt=0.01)
    with pytest.raises(InvalidInputError, match=r"cvxpy:NOSUCH.*installed"):
        SafetyFilter(SafetyParams(backend="cvxpy:NOSUCH"), IAPFParams(), dt=0.01)
    with pytest.raises(InvalidInputError, match="safety"):
        SafetyFilter(IAPFParams(), IAPFParams(), dt=0.01)


@pytest.mark.parametrize(
    "field, value",
    [("verify_tol", 0.0), ("slack_weight", -1.0), ("fallback", ""), ("fallback", 3)],
)
def test_new_safety_params_are_validated(field, value):
    with pytest.raises(InvalidInputError, match=field):
        SafetyParams(**{field: value})


def test_result_as_dict_is_json_able():
    import json

    r = make().filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, None)
    assert isinstance(r, SafetyResult)
    d = json.loads(json.dumps(r.as_dict()))
    assert d["status"] == "ok" and d["clearance"] is None and d["command"][0] == pytest.approx(5)


# -- the benchmark's own checks (no timing assertions) -----------------------------------
def test_bench_rows_are_complete_and_verified():
    from mrs_convex.bench.safety import bench_safety

    rows = bench_safety([4], 2, True, backends=["direct:daqp", "qpsolvers:quadprog"], repeats=1)
    assert len(rows) == 3 * 2 * 3  # methods x backends x modes (qp, filter, dynamics)
    for r in rows:
        assert r["feasible_rate"] == 1.0 and r["verified_rate"] == 1.0, r
        assert r["failures"] == []
        assert r["max_dev"] < 1e-6  # quadprog and daqp agree
        assert r["time"]["min"] <= r["time"]["median"] <= r["time"]["max"]
        assert r["mode"] != "qp" or r["fast_rate"] == 0.0
        assert r["rows"] > 0


def test_bench_independent_check_rejects_an_unsafe_command():
    from mrs_convex.bench.safety import _call, _check, safety_instance

    inst = safety_instance(4, 0, method="transport")
    f = make(dt=0.002)
    good = _call(f, "transport", inst)
    assert _check(good, "transport", inst, f)
    # head straight for the nearest obstacle at v_max
    d = inst["obstacles"][None] - inst["robots"][:, None]
    i, j = np.unravel_index(np.argmin(np.linalg.norm(d, axis=-1)), d.shape[:2])
    bad_cmd = 10.0 * d[i, j] / np.linalg.norm(d[i, j])
    bad = SafetyResult(bad_cmd, True, 1.0, 0.0, "ok")
    assert not _check(bad, "transport", inst, f)


@pytest.mark.parametrize("backend", ["daqp", "quadprog", "osqp", "cvxpy"])
def test_relaxed_policy_with_every_kind_of_backend(backend):
    f = make(v_max=0.5, balance_margin=0.02, backend=backend)
    q = np.array([1.0, 1.0])
    r = f.filter_mover(q, [0.0, -1.0], SQUARE, NONE, SUPPORTS)
    assert r.status == "relaxed" and 0.0 < r.relaxation <= 1.0
    normals, offsets = balance_halfplanes(SQUARE.centroid, SUPPORTS)
    assert np.all(normals @ (q + DT * r.command) - offsets >= -1e-6)


def test_obstacle_that_is_also_a_support_gives_one_row():
    f = SafetyFilter(SafetyParams(gamma=GAMMA), IAPFParams(), DT, fast_path=False)
    sup = np.array([[1.4, 1.0], [0.4, 0.4], [0.4, 1.6]])  # hold c_o alone: no balance rows
    one = f.filter_mover([1.0, 1.0], [10.0, 0.0], SQUARE, sup[:1], None)
    both = f.filter_mover([1.0, 1.0], [10.0, 0.0], SQUARE, sup[:1], sup)
    assert one.n_rows == both.n_rows == 1  # the far supports are implied by the box
    np.testing.assert_allclose(both.command, one.command)


def test_balance_cache_follows_the_supports():
    f = make(balance_margin=0.0)
    q, u = np.array([1.15, 1.2]), np.array([10.0, -10.0])
    tipping = f.filter_mover(q, u, SQUARE, NONE, SUPPORTS)
    assert tipping.changed and math.isfinite(tipping.balance)
    holding = np.vstack([SUPPORTS, [[1.0, 1.8]]])  # now the others hold c_o alone
    free = f.filter_mover(q, u, SQUARE, NONE, holding)
    assert free.balance == math.inf and not free.changed
    again = f.filter_mover(q, u, SQUARE, NONE, SUPPORTS)
    np.testing.assert_allclose(again.command, tipping.command)
