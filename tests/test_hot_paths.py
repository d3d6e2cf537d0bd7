"""The simulation and formation hot paths equal the general code they shortcut, bit for bit.

Each fast path (issue 11's speed work) claims "the same floating-point operations in the
same order" as a general implementation that still exists; these tests compare the two
with ``tobytes()`` (so even the sign of a zero counts) on random and degenerate inputs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrs_convex import carry
from mrs_convex.barriers import BalanceCone, KeepIn, ObstacleClearance, stack_rows
from mrs_convex.formation.problem import _next_index, _value_and_gradient
from mrs_convex.geometry import ConvexPolygon, pair_distances
from mrs_convex.iapf import StallDetector, obstacle_repulsion, robot_forces
from mrs_convex.params import IAPFParams, MotionParams, SafetyParams
from mrs_convex.safety import SafetyFilter


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _polygon(k: int = 9) -> ConvexPolygon:
    ang = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    return ConvexPolygon(np.c_[2.0 * np.cos(ang), 1.5 * np.sin(ang)])


def test_robot_forces_obstacle_terms_equal_the_many_robot_formula():
    """robot_forces' one-robot Eq. 3.9 == obstacle_repulsion (the (n, m) formula, n = 1)."""
    rng = np.random.default_rng(11)
    poly, params = _polygon(), IAPFParams()
    for t in range(400):
        q = rng.uniform(-1.2, 1.2, 2)
        goal = q.copy() if t % 17 == 0 else rng.uniform(-1.2, 1.2, 2)  # at its target
        m = int(rng.integers(0, 12))
        obs = q + rng.uniform(-1.0, 1.0, (m, 2)) * (3.0 if t % 5 == 0 else 1.0)
        if m and t % 7 == 0:
            obs[0, 0] = q[0]  # a zero difference: signed zeros must match too
        f = robot_forces(q, goal, poly, obs, params)
        o1, o2 = obstacle_repulsion(q, goal, obs, params)
        assert _same(f.rep_o1, o1) and _same(f.rep_o2, o2)
        total = f.att + o1.sum(axis=0) + o2.sum(axis=0) + f.rep_e1 + f.rep_e2
        assert _same(f.total, total)


def test_pair_distances_cache_is_keyed_by_value_and_read_only():
    rng = np.random.default_rng(3)
    q, obs = rng.normal(size=(4, 2)), rng.normal(size=(6, 2))
    diff, dist = pair_distances(q, obs)
    ref = q[:, None, :] - obs[None, :, :]
    assert _same(diff, ref)
    assert _same(dist, np.linalg.norm(ref, axis=-1))
    assert not diff.flags.writeable and not dist.flags.writeable
    q2 = q.copy()
    q2[0, 0] += 1e-9  # other values: evaluated afresh, not the cached answer
    assert _same(pair_distances(q2, obs)[0], q2[:, None, :] - obs[None, :, :])
    one = q[0].copy()  # one point: (m, 2) and (m,), not the (1, m, 2) of q[:1]
    d1, r1 = pair_distances(one, obs)
    assert d1.shape == (6, 2) and r1.shape == (6,)
    assert _same(pair_distances(q[:1], obs)[1], r1[None, :])


def test_mover_rows_equal_the_stacked_barrier_families():
    """SafetyFilter._mover_rows == stack_rows(KeepIn, ObstacleClearance, BalanceCone)."""
    rng = np.random.default_rng(5)
    poly, iapf = _polygon(), IAPFParams()
    filt = SafetyFilter(SafetyParams(), iapf, 0.002)
    rate, h_max = filt.rate, filt._h_max
    supports = np.array([[0.8, 0.4], [-0.8, 0.4]])  # c_o needs the mover below them
    seen_rows = seen_tight = 0
    for t in range(600):
        # near an edge, an obstacle or the cone now and then: every family gets rows
        q = rng.uniform(-1.9, 1.9, 2) * (0.5 if t % 2 else 1.0)
        if not poly.contains(q[None, :])[0]:
            continue
        obs = np.vstack([q + rng.uniform(-0.5, 0.5, (3, 2)), rng.uniform(-2, 2, (4, 2))])
        sup = supports if t % 3 else None
        setup = filt.mover_setup(poly, obs, sup)
        rows, margins = filt._mover_rows(q, poly, setup.clear, setup.balance)
        fams = [
            KeepIn(q[None, :], poly, filt.safety.boundary_margin, single=True),
            ObstacleClearance(q[None, :], setup.clear, filt.rho, single=True),
        ]
        bal = math.inf
        if setup.balance is not None:
            cone = BalanceCone(q, *setup.balance)
            fams.append(cone)
            bal = cone.margin
        ref = stack_rows([f.qp_rows(2, rate, h_max) for f in fams], 2)
        assert margins == (fams[1].clearance, fams[0].boundary, bal)
        assert _same(rows.A, ref.A) and _same(rows.b, ref.b) and _same(rows.h, ref.h)
        assert (rows.tight is None) == (ref.tight is None)
        if ref.tight is not None:
            assert _same(rows.tight, ref.tight)
            seen_tight += 1
        assert [rows.label(i) for i in range(rows.count)] == [
            ref.label(i) for i in range(ref.count)
        ]
        seen_rows += rows.count > 0
        u = rng.uniform(-10, 10, 2)
        a = filt.filter_mover(q, u, poly, obs, sup)
        b = filt.filter_mover_setup(setup, q, u)
        assert _same(a.command, b.command) and a.status == b.status
    assert seen_rows > 50 and seen_tight > 5  # the comparison covered real rows


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stall_detector_sliding_minimum_equals_the_window_minimum(seed):
    """The O(1) sliding minimum answers as min() over the window would."""
    rng = np.random.default_rng(seed)
    motion = MotionParams(stall_time=0.02, dt=0.002)  # a window of 10 samples
    det = StallDetector(motion)
    window, hist, best = 10, [], math.inf
    goal = np.zeros(2)
    for k in range(800):
        if k % 97 == 0:
            det.reset()
            hist, best = [], math.inf
        # plateaus and repeats (ties) as well as noise
        r = float(rng.choice([0.5, 0.25])) if k % 3 == 0 else float(rng.uniform(0.1, 1.0))
        q = np.array([r, 0.0])
        hist.append(float(np.linalg.norm(goal - q)))
        expect = False
        if len(hist) > window:
            best = min(best, hist.pop(0))
            expect = min(hist) > best - motion.stall_dist
        assert det.update(q, goal) is expect


def _gradient_term_by_term(q, c, w):
    """Eq. 2.1 and its gradient written out term by term (the code before the rewrite)."""
    n = q.shape[0]
    rel = q - c
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    r2 = np.einsum("ij,ij->i", rel, rel)
    order = np.lexsort((q[:, 1], q[:, 0], r2, ang))
    nxt = order[_next_index(n)]
    a, b = q[order], q[nxt]
    u = b - a
    length = np.maximum(np.sqrt(np.einsum("ij,ij->i", u, u)), 1e-12)
    ax, ay = a[:, 0], a[:, 1]
    s = u[:, 0] * (c[1] - ay) - u[:, 1] * (c[0] - ax)
    dce = np.abs(s) / length
    inv = 1.0 / length
    ds_da = np.empty((n, 2))
    ds_da[:, 0] = b[:, 1] - c[1]
    ds_da[:, 1] = c[0] - b[:, 0]
    ds_db = np.empty((n, 2))
    ds_db[:, 0] = c[1] - ay
    ds_db[:, 1] = ax - c[0]
    dl = (dce * inv * inv)[:, None] * u
    coef = (np.where(s < 0, -1.0, 1.0) * inv)[:, None]
    grad = np.zeros((n, 2))
    grad[order] += coef * ds_da + dl
    grad[nxt] += coef * ds_db - dl
    grad += 2.0 * w * rel
    return float(dce.sum() + w * np.einsum("ij,ij->", rel, rel)), grad


def test_formation_gradient_equals_the_term_by_term_formula():
    rng = np.random.default_rng(7)
    for t in range(2000):
        n = int(rng.integers(3, 25))
        q = rng.normal(size=(n, 2)) * rng.uniform(0.1, 4.0)
        if t % 5 == 0:
            q[1] = q[0]  # a degenerate edge
        c = q[2].copy() if t % 9 == 0 else rng.normal(size=2)  # c_o on a robot
        w = float(rng.uniform(0.0, 2.0))
        v1, g1 = _value_and_gradient(q, c, w)
        v2, g2 = _gradient_term_by_term(q, c, w)
        assert v1 == v2 and _same(g1, g2)


def test_edge_slack_is_the_boundary_distance_and_cached_by_value():
    from mrs_convex.geometry import edge_slack

    poly = _polygon()
    rng = np.random.default_rng(9)
    for _ in range(50):
        q = rng.uniform(-2.5, 2.5, 2)
        s = edge_slack(q, poly)
        assert _same(s, q[None, :] @ poly.inward_normals.T - poly.offsets)
        assert float(s.min()) == float(poly.boundary_distance(q))
        assert not s.flags.writeable
    other = _polygon(7)  # same point, another polygon: not the cached answer
    q = np.array([0.1, 0.2])
    assert _same(edge_slack(q, other), q[None, :] @ other.inward_normals.T - other.offsets)


@pytest.mark.parametrize("k", [1, 2, 3, 5, 7])
def test_column_sums_equal_numpys_short_row_reduction(k):
    """The fast _radial's sum over k < 8 columns, in index order, == ``sum(axis=1)``
    (numpy's pairwise summation is sequential below 8 terms), signed zeros included."""
    rng = np.random.default_rng(k)
    for e in (1, 2, 7, 256, 2048):
        q = rng.normal(size=(e, k)) * 10.0 ** rng.integers(-9, 9, size=(e, k))
        q[rng.random((e, k)) < 0.2] = 0.0
        q[rng.random((e, k)) < 0.1] = -0.0
        q[::3] = -0.0  # rows of -0.0 only: numpy's sum is +0.0
        q[1::3, 0] = -0.0
        s = 0.0 + q[:, 0]
        for j in range(1, k):
            s += q[:, j]
        assert _same(s, q.sum(axis=1))


def test_radial_fast_layout_equals_the_general_bisection():
    """carry._radial (columns, masks dropped where they cannot act) == _radial_general,
    bit for bit, on random rows, unloaded carriers, carriers at c and a = 0 exactly."""
    rng = np.random.default_rng(16)
    for trial in range(40):
        e, k = int(rng.integers(1, 200)), int(rng.integers(1, 9))
        p = rng.normal(size=(e, k, 2)) * (0.3 if trial % 2 else 1.0)
        n = rng.random((e, k))
        n[rng.random((e, k)) < 0.25] = 0.0  # unloaded (padded) carriers
        ang = rng.uniform(0.0, 2.0 * np.pi, e)
        u = np.column_stack([np.cos(ang), np.sin(ang)])
        if trial % 3 == 0:
            p[:, 0, :] = 0.0  # a carrier at the centre of mass: x = y = 0
        if trial % 5 == 0:  # x = 1 for every row's first carrier: a = 0 where tau = 1
            u = np.tile([1.0, 0.0], (e, 1))
            p[:, 0, :] = [0.0, -1.0]
        assert _same(carry._radial(p, n, u), carry._radial_general(p, n, u)), trial


def _carry_case(rng: np.random.Generator) -> tuple[np.ndarray, list, float]:
    s = int(rng.integers(2, 6))
    ang = np.sort(rng.uniform(0.0, 2.0 * np.pi, s))
    car = np.column_stack([np.cos(ang), np.sin(ang)]) * rng.uniform(0.2, 0.8, (s, 1))
    centre = rng.uniform(-0.3, 0.3, 2)
    half = rng.uniform(0.05, 0.3)
    return car, [(centre - half, centre + half)], float(rng.uniform(0.01, 0.25))


def test_certified_capacity_never_overstates_the_bisection():
    """carry._holds(rows, level) (no bisection) implies the bisection's value >= level,
    for levels just below, at and above the computed value."""
    rng = np.random.default_rng(161)
    claimed = 0
    for _ in range(60):
        car, boxes, rho = _carry_case(rng)
        for loads in ("compliant", "worst"):
            rows = carry._bound_rows(car, boxes, rho, loads)
            f = carry._rows_bound(rows, 16, 1.0)
            for level in (f - 1e-3, f - 2e-10, f - 1e-11, f, f + 1e-12, 0.5 * f, 0.0):
                if carry._holds(rows, 16, level):
                    claimed += 1
                    assert f >= level
    assert claimed > 20  # the certificate does act


def test_acceleration_bound_certificate_equals_the_general_path(monkeypatch):
    """acceleration_bound with the certificate == without it (always the bisection)."""
    rng = np.random.default_rng(162)
    cases = [(*_carry_case(rng), float(rng.uniform(0.02, 1.0))) for _ in range(60)]
    holds, used = carry._holds, []

    def counted(rows, sides, level):
        used.append(holds(rows, sides, level))
        return used[-1]

    monkeypatch.setattr(carry, "_holds", counted)
    fast = [carry.acceleration_bound(c, b, r, cap=cap) for c, b, r, cap in cases]
    assert 5 <= sum(used) <= len(used) - 5  # both paths are taken
    monkeypatch.setattr(carry, "_holds", lambda rows, sides, level: False)
    slow = [carry.acceleration_bound(c, b, r, cap=cap) for c, b, r, cap in cases]
    assert _same(np.array(fast), np.array(slow))
    assert len(set(fast)) > 5
