"""Geometry against closed forms (Eq. 2.4, 2.5, 2.7-2.9) and its input validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrs_convex import ConvexPolygon, InvalidInputError, Obstacle
from mrs_convex.geometry import (
    angular_order,
    balance_halfplanes,
    convex_hull,
    edge_distance,
    hull_margin,
)


def regular(k: int, radius: float = 1.0, center=(0.0, 0.0)) -> np.ndarray:
    a = 2 * np.pi * np.arange(k) / k
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def test_square_closed_form():
    sq = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
    assert sq.area == pytest.approx(4.0)
    np.testing.assert_allclose(sq.centroid, [1.0, 1.0])
    assert sq.inradius == pytest.approx(1.0, abs=1e-7)
    assert sq.diameter == pytest.approx(2 * math.sqrt(2))
    np.testing.assert_allclose(sq.signed_distances([0.5, 1.5]), [1.5, 1.5, 0.5, 0.5])
    assert sq.boundary_distance([0.5, 1.5]) == pytest.approx(0.5)


def test_triangle_centroid_is_vertex_mean():
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [1.0, 3.0]])
    p = ConvexPolygon(tri)
    np.testing.assert_allclose(p.centroid, tri.mean(axis=0))
    assert p.area == pytest.approx(6.0)


@pytest.mark.parametrize("k", [3, 5, 8, 15])
def test_regular_polygon(k):
    p = ConvexPolygon(regular(k, 2.0, (1.0, -3.0)))
    assert p.area == pytest.approx(0.5 * k * 4.0 * math.sin(2 * math.pi / k))
    np.testing.assert_allclose(p.centroid, [1.0, -3.0], atol=1e-12)
    assert p.inradius == pytest.approx(2.0 * math.cos(math.pi / k), rel=1e-6)


def test_clockwise_input_is_stored_ccw_with_eq_2_7_signs():
    cw = [[0, 0], [0, 2], [2, 2], [2, 0]]
    p = ConvexPolygon(cw)
    v = p.vertices
    signed = np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1])
    assert signed > 0
    # Eq. 2.7: a_j = y_{j+1} - y_j, b_j = x_j - x_{j+1}, c_j = x_{j+1} y_j - x_j y_{j+1}
    nxt = np.roll(v, -1, axis=0)
    np.testing.assert_allclose(p.halfplanes[:, 0], nxt[:, 1] - v[:, 1])
    np.testing.assert_allclose(p.halfplanes[:, 1], v[:, 0] - nxt[:, 0])
    np.testing.assert_allclose(p.halfplanes[:, 2], nxt[:, 0] * v[:, 1] - v[:, 0] * nxt[:, 1])
    # Eq. 2.8: inside iff M [x y 1]^T <= 0
    assert np.all(p.halfplanes @ [1.0, 1.0, 1.0] < 0)
    assert np.any(p.halfplanes @ [3.0, 1.0, 1.0] > 0)
    assert p.contains([1.0, 1.0]) and not p.contains([3.0, 1.0])
    assert not p.contains([1.0, 0.05], margin=0.1)


@pytest.mark.parametrize(
    ("verts", "match"),
    [
        ([[0, 0], [1, 0]], "at least 3 vertices"),
        ([[0, 0], [1, 0], [2, 0]], "zero area"),
        ([[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]], "not convex"),
        ([[0, 0], [1, 0], [1, 0], [0, 1]], "repeated"),
        ([[0, 0], [1, np.nan], [0, 1]], "finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], "shape"),
        ([[0, 0], [1, 0], [2, 0], [1, 1]], "collinear"),
        ([[0, 0], [2, 0], [0, 2], [2, 2]], "not convex"),
        ("abc", "numbers"),
    ],
)
def test_bad_polygons_raise_named_errors(verts, match):
    with pytest.raises(InvalidInputError, match=match):
        ConvexPolygon(verts)


def test_invalid_input_error_is_value_error():
    with pytest.raises(ValueError):
        ConvexPolygon([[0, 0]])


def test_angular_order_and_edge_distance():
    pts = np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0], [0.0, -1.0]])
    order = angular_order(pts, [0.0, 0.0])
    np.testing.assert_array_equal(order, [3, 1, 0, 2])
    # d_ce of Eq. 2.3: distance from (0,0) to the line through (1,0) and (0,1)
    assert edge_distance([1.0, 0.0], [0.0, 1.0], [0.0, 0.0]) == pytest.approx(1 / math.sqrt(2))


def test_hull_and_margin():
    pts = np.array([[0, 0], [2, 0], [2, 2], [0, 2], [1, 1], [1, 0]], float)
    h = convex_hull(pts)
    assert sorted(h.tolist()) == [0, 1, 2, 3]
    assert hull_margin([1.0, 1.0], pts) == pytest.approx(1.0)
    assert hull_margin([3.0, 1.0], pts) == pytest.approx(-1.0)
    assert hull_margin([0.5, 1.0], [[0, 0], [1, 0]]) == pytest.approx(-1.0)


def test_balance_halfplanes_match_hull_membership():
    rng = np.random.default_rng(3)
    c = np.array([0.0, 0.0])
    for _ in range(200):
        s = rng.uniform(-1, 1, size=(3, 2)) + np.array([0.0, -1.2])  # c mostly outside conv(S)
        hp = balance_halfplanes(c, s)
        for p in rng.uniform(-3, 3, size=(20, 2)):
            inside = hull_margin(c, np.vstack([s, p])) > 1e-9
            if hp is None:
                assert hull_margin(c, s) >= 0
                continue
            n, b = hp
            pred = bool(np.all(n @ p >= b + 1e-9))
            if abs(hull_margin(c, np.vstack([s, p]))) > 1e-6:
                assert pred == inside


def test_balance_margin_is_guaranteed():
    c = np.zeros(2)
    s = np.array([[-1.0, -1.0], [1.0, -1.0]])
    margin = 0.1
    n, b = balance_halfplanes(c, s, margin=margin, reach=5.0)
    rng = np.random.default_rng(0)
    for p in rng.uniform(-3, 3, size=(2000, 2)):
        if np.all(n @ p >= b) and np.linalg.norm(p - s, axis=1).max() <= 5.0:
            assert hull_margin(c, np.vstack([s, p])) >= margin - 1e-9


def test_obstacle_validation():
    o = Obstacle("A", [1.0, 2.0])
    assert o.position.tolist() == [1.0, 2.0]
    with pytest.raises(InvalidInputError, match="obstacle 'B' position"):
        Obstacle("B", [1.0])
    with pytest.raises(InvalidInputError, match="radius"):
        Obstacle("C", [0, 0], radius=-1)


@settings(max_examples=60, deadline=None)
@given(
    st.integers(min_value=3, max_value=20),
    st.floats(min_value=0.1, max_value=50.0),
    st.floats(min_value=-100, max_value=100),
    st.floats(min_value=-100, max_value=100),
)
def test_random_regular_polygons_contain_their_centroid(k, r, x, y):
    p = ConvexPolygon(regular(k, r, (x, y)))
    assert p.contains(p.centroid)
    assert p.boundary_distance(p.centroid) == pytest.approx(r * math.cos(math.pi / k), rel=1e-6)
