"""Barrier classes: h and Jacobian against finite differences and hand values; the rows
the base class makes; stacking keeps labels and slack columns."""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex import ConvexPolygon
from mrs_convex.barriers import (
    BalanceCone,
    KeepIn,
    ObstacleClearance,
    PairClearance,
    stack_rows,
)
from mrs_convex.geometry import balance_halfplanes

SQUARE = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
RNG = np.random.default_rng(7)


def _fd_jacobian(make, x, nv, eps=1e-7):
    """Finite-difference Jacobian of make(x).compute_barrier() w.r.t. the (nv,) velocities
    moving the robots by x * 1 s (positions = base + x laid out like the barrier's)."""
    h0 = make(np.zeros(nv)).compute_barrier()
    J = np.empty((h0.size, nv))
    for c in range(nv):
        d = np.zeros(nv)
        d[c] = eps
        J[:, c] = (make(d).compute_barrier() - h0) / eps
    return J


def test_keep_in_hand_values_and_jacobian():
    P = np.array([[1.9, 1.0], [0.5, 0.2]])
    b = KeepIn(P, SQUARE, 0.05)
    h = b.compute_barrier().reshape(2, 4)
    # robot 0: 1.9 from the left edge x = 0, 0.1 from the right one, minus the margin
    assert sorted(h[0]) == pytest.approx(sorted([1.0 - 0.05, 0.1 - 0.05, 1.0 - 0.05, 1.9 - 0.05]))
    rows = np.arange(8)
    J = b.compute_jacobian(rows, 4)
    fd = _fd_jacobian(lambda d: KeepIn(P + d.reshape(2, 2), SQUARE, 0.05), P, 4)
    np.testing.assert_allclose(J, fd, atol=1e-6)
    assert b.boundary == pytest.approx(0.1)


def test_clearance_and_pair_jacobians_match_finite_differences():
    P = RNG.uniform(0, 2, (3, 2))
    obs = RNG.uniform(0, 2, (4, 2))
    c = ObstacleClearance(P, obs, 0.3)
    J = c.compute_jacobian(np.arange(12), 6)
    fd = _fd_jacobian(lambda d: ObstacleClearance(P + d.reshape(3, 2), obs, 0.3), P, 6)
    np.testing.assert_allclose(J, fd, atol=1e-5)
    common = ObstacleClearance(P, obs, 0.3, common=True).compute_jacobian(np.arange(12), 2)
    np.testing.assert_allclose(common, fd.reshape(12, 3, 2).sum(axis=1), atol=1e-5)
    pairs = np.triu_indices(3, 1)
    p = PairClearance(P, 0.3, pairs)
    fd = _fd_jacobian(lambda d: PairClearance(P + d.reshape(3, 2), 0.3, pairs), P, 6)
    np.testing.assert_allclose(p.compute_jacobian(np.arange(3), 6), fd, atol=1e-5)
    d01 = np.linalg.norm(P[0] - P[1])
    assert p.compute_barrier()[0] == pytest.approx(d01 - 0.3)


def test_base_class_rows_prune_what_the_box_implies():
    q = np.array([[1.0, 1.0]])
    obs = np.array([[1.35, 1.0], [1.0, 1.9]])  # h = 0.05 and 0.6
    rows = ObstacleClearance(q, obs, 0.3, single=True).qp_rows(2, rate=50.0, h_max=0.3)
    assert rows.count == 1  # 0.6 >= h_max: implied by the box
    np.testing.assert_allclose(rows.A, [[-1.0, 0.0]])
    assert rows.b[0] == pytest.approx(-50.0 * 0.05)
    assert "1.35" in rows.label(0)


def test_stack_keeps_order_labels_and_the_balance_slack():
    sup = np.array([[0.3, 0.3], [1.7, 0.3]])
    n, off = balance_halfplanes(SQUARE.centroid, sup, margin=0.02, reach=SQUARE.diameter)
    tight = off - n @ SQUARE.centroid
    q = np.array([1.0, 1.4])
    fams = [
        KeepIn(q[None], SQUARE, 0.0, single=True),
        ObstacleClearance(q[None], np.array([[1.0, 1.75]]), 0.3, single=True),
        BalanceCone(q, n, off, tight),
    ]
    blocks = [f.qp_rows(2, 10.0, 1e9) for f in fams]
    rows = stack_rows(blocks, 2)
    assert rows.count == 4 + 1 + 2
    assert rows.label(0) == "edge 0" and rows.label(4).startswith("clearance of point")
    assert rows.label(6) == "balance half-plane 1"
    np.testing.assert_allclose(rows.tight, np.r_[np.zeros(5), 10.0 * tight])
    np.testing.assert_allclose(rows.A[5:], n)
