"""Dynamic rows of the safety filter (issue 12): friction and drive polygons, the ZMP,
braking-aware barriers and the brake policy -- against hand-computed values, and
adversarial states with nominal commands far beyond every limit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrs_convex import ConvexPolygon, DynamicsParams, IAPFParams, InvalidInputError, SafetyParams
from mrs_convex.barriers import AccelerationPolygon, Braking, BrakingBarrier, KeepIn
from mrs_convex.safety import SafetyFilter

DT = 0.002
N = 16
COS = math.cos(math.pi / N)
SQUARE = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
NONE = np.zeros((0, 2))
SUPPORT = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


def make(**iapf) -> SafetyFilter:
    return SafetyFilter(SafetyParams(), IAPFParams(**iapf), DT)


# -- parameters --------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "value"),
    [("eta", 1.5), ("mu", 0.0), ("polygon_sides", 3), ("polygon_sides", 8.0),
     ("com_height", -1.0), ("enabled", 1), ("zmp_margin", -0.1), ("drive_accel", math.inf)],
)  # fmt: skip
def test_dynamics_params_are_validated(field, value):
    with pytest.raises(InvalidInputError, match=field):
        DynamicsParams(**{field: value})


def test_dynamics_params_defaults():
    d = DynamicsParams()
    assert (d.object_mass, d.com_height, d.mu, d.eta) == (20.0, 0.15, 0.5, 0.75)
    assert d.friction_accel == pytest.approx(0.75 * 0.5 * 9.81)


# -- friction polygon facet ----------------------------------------------------------------
def test_friction_polygon_facet_by_hand():
    v = np.array([[1.0, -0.5]])
    rows = AccelerationPolygon(v, 3.0, N, DT, "friction").qp_rows(2, 1.0, 1.0)
    assert rows.count == N
    # facet 0: normal (1, 0): a_x <= 3 cos(pi/16)  <=>  -u_x >= -(1.0 + dt * 3 cos)
    np.testing.assert_allclose(rows.A[0], [-1.0, 0.0], atol=1e-15)
    assert rows.b[0] == pytest.approx(-(1.0 + DT * 3.0 * COS))
    # facet 4: normal (0, 1): a_y <= 3 cos  <=>  -u_y >= -(-0.5 + dt * 3 cos)
    np.testing.assert_allclose(rows.A[4], [0.0, -1.0], atol=1e-15)
    assert rows.b[4] == pytest.approx(-(-0.5 + DT * 3.0 * COS))
    assert rows.label(4) == "friction limit facet 4"


def test_transport_from_rest_accelerates_at_the_friction_facet():
    d = DynamicsParams(drive_accel=10.0)  # friction binds (eta mu g = 3.68 < 10)
    r = make().filter_transport(
        SUPPORT, [10.0, 0.0], NONE, v_prev=np.zeros(2), dynamics=d, centroid=np.zeros(2)
    )
    assert r.status == "ok"
    np.testing.assert_allclose(r.command, [DT * d.friction_accel * COS, 0.0], atol=1e-9)
    assert r.accel == pytest.approx(d.friction_accel * COS)
    # the kinematic filter lets the same command through at once (5,000 m/s^2)
    k = make().filter_transport(SUPPORT, [10.0, 0.0], NONE)
    assert k.command[0] == 10.0


def test_the_smaller_polygon_is_kept_and_named():
    d = DynamicsParams(drive_accel=1.0)
    r = make().filter_transport(SUPPORT, [10.0, 0.0], NONE, v_prev=np.zeros(2), dynamics=d)
    np.testing.assert_allclose(r.command, [DT * 1.0 * COS, 0.0], atol=1e-9)
    assert r.n_rows == N  # one polygon (the drive's) and no ZMP rows without a centroid


# -- ZMP edge row ------------------------------------------------------------------------
def test_zmp_edge_row_by_hand():
    # c_o = (0.45, 0) in the unit square of supports: depth 0.05 to the edge x = 0.5,
    # h = 1 m: braking (a_x < 0) moves the ZMP c_o - (h/g) a toward that edge;
    # n_e = (-1, 0): -a_x <= (g/h)(0.05 - 0.02) = 0.2943 m/s^2.
    d = DynamicsParams(com_height=1.0, zmp_margin=0.02, drive_accel=10.0)
    lim = 9.81 * 0.03
    f = make()
    r = f.filter_transport(
        SUPPORT, [0.0, 0.0], NONE, v_prev=np.array([1.0, 0.0]), dynamics=d,
        centroid=np.array([0.45, 0.0]),
    )  # fmt: skip
    assert r.status == "ok"
    np.testing.assert_allclose(r.command, [1.0 - DT * lim, 0.0], atol=1e-9)
    assert r.zmp == pytest.approx(0.02, abs=1e-7)  # the ZMP sits on its margin
    # the row itself: -n.u >= -n.v - dt (g/h)(d - delta), i.e. u_x >= 1 - dt * lim
    zmp = f._zmp(SUPPORT, np.array([0.45, 0.0]), np.array([1.0, 0.0]), d)
    rows = zmp.qp_rows(2, 1.0, 1.0)
    i = int(np.argmin(np.abs(zmp.depth - 0.05)))
    np.testing.assert_allclose(rows.A[i], [1.0, 0.0], atol=1e-12)
    assert rows.b[i] == pytest.approx(1.0 - DT * lim)
    assert "ZMP" in rows.label(i)


# -- braking condition -------------------------------------------------------------------
def _brake_bound(h, v, a_b, r):
    """Largest u_x from the braking row of the edge x = 2 for v = (v, 0), by hand:
    h + dt(-u_x) - (2 v u_x - v^2 + r^2) / (2 a_b) >= 0."""
    return (h + (v * v - r * r) / (2 * a_b)) / (DT + v / a_b)


def test_braking_row_by_hand():
    d = DynamicsParams(drive_accel=3.0)
    a_b, r = 3.0 * COS, DT * 3.0
    q, v = np.array([1.4, 1.0]), np.array([[2.0, 0.0]])  # h = 0.6 to the edge x = 2
    b = BrakingBarrier(KeepIn(q[None], SQUARE, 0.0, single=True), Braking(v, a_b, r, DT, 20.0))
    rows = b.qp_rows(2, 1.0, 1.0)
    edges = SQUARE.inward_normals
    i = int(np.argmin(np.linalg.norm(edges - [-1.0, 0.0], axis=1)))  # the edge x = 2
    rows_i = 0
    np.testing.assert_allclose(rows.A[rows_i], [-1.0 - 2.0 / (a_b * DT), 0.0], rtol=1e-12)
    assert rows.b[rows_i] == pytest.approx(-0.6 / DT + (r * r - 4.0) / (2 * a_b * DT), rel=1e-12)
    # the other edges are >= 0.6 + 0.4 away: more than any braking path (pruned)
    assert rows.count == 1
    assert rows.label(rows_i) == f"braking edge {i}"
    # in the filter: close enough to the edge that braking, not the drive, binds
    h = 0.684
    bound = _brake_bound(h, 2.0, a_b, r)
    assert bound < 2.0 + DT * 3.0 * COS
    res = make().filter_mover(
        [2.0 - h, 1.0], [10.0, 0.0], SQUARE, NONE, v_prev=[2.0, 0.0], dynamics=d
    )
    assert res.status == "ok"
    assert res.command[0] == pytest.approx(bound, abs=1e-7)
    # certificate: braking from the next state at a_b stays inside (discrete sum)
    x, u = 2.0 - h + DT * res.command[0], res.command[0]
    while u > 0:
        u = max(u - a_b * DT, 0.0)
        x += DT * u
    assert x <= 2.0 + 1e-9


def test_direction_aware_braking_row_by_hand():
    """Along or away from a barrier only the approaching part of the braking path costs:
    the row is J u >= -h / dt + (|v| + r) max(0, r - J v) / (2 a_b dt) (BrakingBarrier)."""
    a_b, r = 3.0 * COS, DT * 3.0
    q = np.array([1.99, 1.0])  # h = 0.01 m to the edge x = 2, J = (-1, 0)
    for v, cost in (([0.0, 2.0], (2.0 + r) * r), ([-1.0, 0.0], 0.0)):
        vb = np.array([v])
        b = BrakingBarrier(KeepIn(q[None], SQUARE, 0.0, single=True), Braking(vb, a_b, r, DT, 20.0))
        rows = b.qp_rows(2, 1.0, 1.0)
        assert rows.count == 1
        np.testing.assert_allclose(rows.A[0], [-1.0, 0.0], atol=1e-12)
        assert rows.b[0] == pytest.approx(-0.01 / DT + cost / (2 * a_b * DT), rel=1e-12)
    # head-on (v = (2, 0)) the linear bound of the stopping distance is the smaller one
    vb = np.array([[2.0, 0.0]])
    b = BrakingBarrier(KeepIn(q[None], SQUARE, 0.0, single=True), Braking(vb, a_b, r, DT, 20.0))
    rows = b.qp_rows(2, 1.0, 1.0)
    np.testing.assert_allclose(rows.A[0], [-1.0 - 2.0 / (a_b * DT), 0.0], rtol=1e-12)
    # the filter lets a robot 1 cm from the edge slide along it at 2 m/s (the
    # direction-blind bound allowed sqrt(2 a_b h) = 0.24 m/s)
    res = make().filter_mover(
        q, [0.0, 2.0], SQUARE, NONE, v_prev=[0.0, 2.0], dynamics=DynamicsParams()
    )
    assert res.status == "ok" and not res.changed


def test_brake_policy_when_stopping_in_time_is_impossible():
    d = DynamicsParams(drive_accel=3.0)
    a_b = 3.0 * COS
    res = make().filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE, v_prev=[3.0, 0.0], dynamics=d)
    assert res.status == "brake"
    np.testing.assert_allclose(res.command, [3.0 - a_b * DT, 0.0], atol=1e-12)
    assert "braking at" in res.reason and "braking edge" in res.reason
    assert res.accel == pytest.approx(a_b)  # within the drive limit: never an instant stop


def test_dynamics_need_the_previous_velocity_and_disabled_means_kinematic():
    f = make()
    with pytest.raises(InvalidInputError, match="v_prev"):
        f.filter_mover([1.0, 1.0], [1.0, 0.0], SQUARE, NONE, dynamics=DynamicsParams())
    with pytest.raises(InvalidInputError, match="V_prev must have shape"):
        f.filter_movers(
            np.ones((2, 2)), np.ones((2, 2)), SQUARE, NONE, V_prev=np.zeros((3, 2)),
            dynamics=DynamicsParams(),
        )  # fmt: skip
    with pytest.raises(InvalidInputError, match="dynamics must be"):
        f.filter_transport(SUPPORT, [1, 0], NONE, v_prev=[0, 0], dynamics={"mu": 0.5})
    off = f.filter_mover(
        [1.9, 1.0], [10.0, 0.0], SQUARE, NONE, v_prev=[0.0, 0.0],
        dynamics=DynamicsParams(enabled=False),
    )  # fmt: skip
    kin = f.filter_mover([1.9, 1.0], [10.0, 0.0], SQUARE, NONE)
    np.testing.assert_array_equal(off.command, kin.command)
    assert off.accel == 0.0 and off.n_rows == kin.n_rows


# -- adversarial states ------------------------------------------------------------------
def _brake_path(q1, u, a_b):
    """Positions of the discrete braking path from (q1, u) at a_b along -u."""
    s = float(np.linalg.norm(u))
    pts = [q1]
    p = q1.copy()
    while s > 0:
        s = max(s - a_b * DT, 0.0)
        p = p + DT * s * u / np.linalg.norm(u)
        pts.append(p)
    return np.array(pts)


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 100_000), kind=st.sampled_from(["transport", "mover", "movers"]))
def test_far_beyond_the_limits_every_limit_and_barrier_holds(seed, kind):
    rng = np.random.default_rng(seed)
    d = DynamicsParams(drive_accel=float(rng.uniform(1.0, 6.0)))
    f = make()
    R = min(d.friction_accel, d.drive_accel) if kind == "transport" else d.drive_accel
    a_b, r, rho = R * COS, DT * R, f.rho
    poly = ConvexPolygon([[-2, -2], [2, -2], [2.5, 1.5], [0, 2.5], [-2.2, 1.5]])
    n = {"transport": 5, "mover": 1, "movers": 3}[kind]
    ang = 2 * np.pi * np.arange(n) / n + rng.uniform(0, 1)
    Q = 0.6 * np.column_stack([np.cos(ang), np.sin(ang)]) + rng.normal(size=(n, 2)) * 0.05
    V = rng.normal(size=(n, 2)) * rng.uniform(0, 1.5)
    if kind == "transport":
        V[:] = V[0]
    speed2 = np.einsum("ij,ij->i", V, V)
    need = (speed2.max() + r * r) / (2 * a_b) + 1e-6  # brakable: h >= (s^2 + r^2) / (2 a_b)
    if kind != "transport" and rng.uniform() < 0.7:  # a robot just far enough from an edge
        i, e = int(rng.integers(n)), int(rng.integers(poly.k))
        Q[i] += (
            need + rng.uniform(0, 0.05) - poly.signed_distances(Q[i])[e]
        ) * -poly.inward_normals[e]
    # obstacles just outside the braking distance, roughly ahead of the robots
    heading = np.arctan2(V[:, 1], V[:, 0])[rng.integers(0, n, 8)] + rng.uniform(-1.0, 1.0, 8)
    ahead = Q[rng.integers(0, n, 8)] + (rho + need + rng.uniform(0, 0.05, 8))[
        :, None
    ] * np.column_stack([np.cos(heading), np.sin(heading)])
    obs = np.vstack([ahead, rng.uniform(-2.5, 2.5, size=(4, 2))])
    dist = np.linalg.norm(Q[:, None] - obs[None], axis=-1)
    obs = obs[np.all(dist - rho >= need, axis=0)]
    if kind != "transport":
        inside = poly.signed_distances(Q).min(axis=1)
        assume_ok = np.all(inside >= need)
        if kind == "movers":
            iu = np.triu_indices(n, 1)
            pair = np.linalg.norm(Q[iu[0]] - Q[iu[1]], axis=1) - rho
            assume_ok &= bool(np.all(pair >= 2 * need))
        if not assume_ok:
            return
    U = rng.normal(size=(n, 2)) * 40.0  # far beyond every limit (and the speed box)
    if kind == "transport":
        res = f.filter_transport(Q, U[0], obs, v_prev=V[0], dynamics=d, centroid=Q.mean(0))
        cmd = np.broadcast_to(res.command, (n, 2))
    elif kind == "mover":
        res = f.filter_mover(Q[0], U[0], poly, obs, v_prev=V[0], dynamics=d)
        cmd = res.command[None]
    else:
        res = f.filter_movers(Q, U, poly, obs, V_prev=V, dynamics=d)
        cmd = res.command
    assert res.status == "ok", res.reason  # a brakable state always has an answer
    A = (cmd - V) / DT
    assert np.all(np.linalg.norm(A, axis=1) <= R * (1 + 1e-9))  # friction / drive disc
    assert np.all(np.abs(cmd) <= 10.0 + 1e-6)
    if kind == "transport":
        assert res.zmp >= d.zmp_margin - 1e-7  # no tipping
    Q1 = Q + DT * cmd
    for i in range(n):
        path = _brake_path(Q1[i], cmd[i], a_b)
        if obs.shape[0]:
            clr = np.linalg.norm(path[:, None] - obs[None], axis=-1).min()
            assert clr >= rho - 1e-9
        if kind != "transport":
            assert poly.signed_distances(path).min() >= -1e-9
    if kind == "movers":
        paths = [_brake_path(Q1[i], cmd[i], a_b) for i in range(n)]
        for i in range(n):
            for j in range(i + 1, n):
                m = min(len(paths[i]), len(paths[j]))
                pi = np.vstack([paths[i], np.repeat(paths[i][-1:], len(paths[j]) - m, 0)])
                pj = np.vstack([paths[j], np.repeat(paths[j][-1:], len(paths[i]) - m, 0)])
                assert np.linalg.norm(pi - pj, axis=1).min() >= rho - 1e-9


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 100_000), kind=st.sampled_from(["transport", "mover", "movers"]))
def test_a_command_within_every_limit_comes_back_unchanged(seed, kind):
    rng = np.random.default_rng(seed)
    d = DynamicsParams()
    f = make()
    R = min(d.friction_accel, d.drive_accel) if kind == "transport" else d.drive_accel
    poly = ConvexPolygon([[-3, -3], [3, -3], [3, 3], [-3, 3]])
    n = {"transport": 4, "mover": 1, "movers": 3}[kind]
    Q = np.array([[-0.6, -0.6], [0.6, -0.6], [0.6, 0.6], [-0.6, 0.6]])[:n]
    V = np.broadcast_to(rng.normal(size=2) * 0.5, (n, 2)).copy()
    if kind == "movers":
        V = rng.normal(size=(n, 2)) * 0.3
    step = rng.normal(size=(n, 2))
    step *= (rng.uniform(0, 0.9) * R * COS * DT / np.linalg.norm(step, axis=1))[:, None]
    U = V + step  # inside the inscribed polygon
    obs = np.array([[2.5, 0.0], [-2.5, 1.0]])  # far: every braking row holds with room
    if kind == "transport":
        res = f.filter_transport(Q, U[0], obs, v_prev=V[0], dynamics=d, centroid=np.zeros(2))
    elif kind == "mover":
        res = f.filter_mover(Q[0], U[0], poly, obs, v_prev=V[0], dynamics=d)
    else:
        res = f.filter_movers(Q, U, poly, obs, V_prev=V, dynamics=d)
    assert res.status == "ok" and res.fast_path and not res.changed
    np.testing.assert_array_equal(
        res.command.reshape(-1), U[: 1 if kind != "movers" else n].ravel()
    )


def test_dynamic_qp_agrees_across_backends():
    d = DynamicsParams()
    args = ([0.3, 1.0], [10.0, 5.0], SQUARE, np.array([[0.3, 1.5]]))
    kw = {"v_prev": [0.5, 0.5], "dynamics": d}
    a = make().filter_mover(*args, **kw)
    other = SafetyFilter(SafetyParams(backend="quadprog", fallback=None), IAPFParams(), DT)
    b = other.filter_mover(*args, **kw)
    assert a.status == b.status == "ok" and b.backend == "qpsolvers:quadprog"
    np.testing.assert_allclose(a.command, b.command, atol=1e-6)


def test_an_answer_that_breaks_only_the_friction_polygon_is_rejected():
    from mrs_convex.qp import QPSolution

    class Liar:
        name = "liar"

        def solve(self, problem):  # 10 m/s at once: inside every barrier, far past mu g
            return QPSolution(problem, np.array([1.0, 0.0]), True, 0.0, self.name, "optimal")

    d = DynamicsParams(drive_accel=10.0)
    f = SafetyFilter(SafetyParams(backend="quadprog"), IAPFParams(), DT)  # fallback direct:daqp
    f.backend = Liar()
    r = f.filter_transport(SUPPORT, [1.0, 0.0], NONE, v_prev=np.zeros(2), dynamics=d)
    assert r.backend == "direct:daqp"  # the fallback's verified answer
    assert r.command[0] == pytest.approx(DT * d.friction_accel * COS)

    f._fallback = None  # without a fallback: brake (here from rest: stay), never the lie
    r = f.filter_transport(SUPPORT, [1.0, 0.0], NONE, v_prev=np.zeros(2), dynamics=d)
    assert r.status == "brake" and "liar: answer violates" in r.reason
    np.testing.assert_array_equal(r.command, [0.0, 0.0])


def test_braking_aware_balance_keeps_the_cone_along_the_braking_path():
    from mrs_convex.geometry import balance_halfplanes

    sup = np.array([[0.3, 0.3], [1.7, 0.3]])  # do not hold c_o = (1, 1) alone
    d = DynamicsParams()
    a_b = d.drive_accel * COS
    v = np.array([1.2, -0.4])
    n_t, off_t = balance_halfplanes(SQUARE.centroid, sup, margin=0.02, reach=SQUARE.diameter)
    side = int(np.argmin(n_t @ v))  # the half-plane v heads out of
    # the direction-aware braking cost (BrakingBarrier): (|v| + r)(r - n^T v) / (2 a_b)
    r = DT * d.drive_accel
    need = (np.linalg.norm(v) + r) * (r - n_t[side] @ v) / (2 * a_b)
    assert need < np.linalg.norm(v) ** 2 / (2 * a_b)  # below the direction-blind bound
    # q on the vertical through c_o with h = need + one step's approach to that
    # (tightened) half-plane: the row is J u >= (P / (2 a_b) - h) / dt, so the command
    # may approach it no faster than v does
    h = need + DT * abs(n_t[side] @ v) + 1e-6
    t = (h + off_t[side] - n_t[side] @ [1.0, 1.0]) / n_t[side][1]
    q = np.array([1.0, 1.0 + t])
    res = make().filter_mover(q, [10.0, -10.0], SQUARE, NONE, sup, v_prev=v, dynamics=d)
    free = make().filter_mover(q, [10.0, -10.0], SQUARE, NONE, None, v_prev=v, dynamics=d)
    assert res.status == "ok" and res.changed
    assert res.n_rows > free.n_rows  # the braking balance row is in the QP ...
    assert np.linalg.norm(res.command - free.command) > 1e-3  # ... and binds
    assert res.accel <= d.drive_accel * (1 + 1e-9)
    normals, offsets = balance_halfplanes(SQUARE.centroid, sup)  # zero margin
    path = _brake_path(q + DT * res.command, res.command, a_b)
    assert np.min(path @ normals.T - offsets) >= -1e-9
    assert SQUARE.signed_distances(path).min() >= -1e-9


def test_tipping_state_brakes_and_says_the_acceleration_rows_fail():
    # c_o outside the support hull: no acceleration keeps the ZMP inside
    d = DynamicsParams()
    r = make().filter_transport(
        SUPPORT, [1.0, 0.0], NONE, v_prev=np.array([0.5, 0.0]), dynamics=d,
        centroid=np.array([0.7, 0.0]),
    )  # fmt: skip
    assert r.status == "brake"
    assert "tipping (ZMP)" in r.reason and "violates the acceleration limits" in r.reason
    assert r.accel == pytest.approx(min(d.friction_accel, d.drive_accel) * COS)
    assert r.zmp < 0
    out = r.as_dict()
    assert out["status"] == "brake" and out["accel"] == pytest.approx(r.accel)
    assert out["zmp"] == pytest.approx(r.zmp)
