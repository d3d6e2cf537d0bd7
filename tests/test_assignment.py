"""Hungarian reassignment, Eq. 3.3-3.4 (thesis Sec. 3.2)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrs_convex.assignment import assign_targets, cost_matrix
from mrs_convex.exceptions import InvalidInputError


def test_cost_matrix_is_euclidean_distance_eq_3_3():
    current = [[0.0, 0.0], [1.0, 1.0]]
    spots = [[3.0, 4.0], [1.0, 1.0], [1.0, 0.0]]
    c = cost_matrix(current, spots)
    assert c.shape == (2, 3)  # rows: robots, columns: spots (Eq. 3.4)
    np.testing.assert_allclose(c[0], [5.0, np.sqrt(2.0), 1.0])
    np.testing.assert_allclose(c[1], [np.hypot(2.0, 3.0), 0.0, 1.0])


def test_assignment_beats_greedy():
    # Greedy takes the cheapest pair first (robot 0 -> spot 0, 0.45 m) and is then forced
    # to pay 3 m for robot 1: 3.45 m. The optimum is 2 + 0.55 = 2.55 m.
    current = [[0.0, 0.0], [0.0, 1.0]]
    spots = [[0.0, 0.45], [0.0, -2.0]]
    a = assign_targets(current, spots)
    assert a.spot_of.tolist() == [1, 0]
    assert a.total == pytest.approx(2.55)
    np.testing.assert_allclose(a.targets, [[0.0, -2.0], [0.0, 0.45]])


def test_targets_rows_follow_spot_of():
    rng = np.random.default_rng(3)
    current = rng.uniform(-2, 2, size=(6, 2))
    spots = rng.uniform(-2, 2, size=(6, 2))
    a = assign_targets(current, spots)
    assert sorted(a.spot_of.tolist()) == list(range(6))
    np.testing.assert_allclose(a.targets, spots[a.spot_of])
    assert a.total == pytest.approx(float(np.sum(a.cost[np.arange(6), a.spot_of])))
    d = a.to_dict()
    assert d["spot_of"] == a.spot_of.tolist() and d["total"] == pytest.approx(a.total)


@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=1, max_value=6), st.integers(min_value=0, max_value=10_000))
def test_assignment_is_optimal_against_brute_force(n, seed):
    rng = np.random.default_rng(seed)
    current = rng.uniform(-3, 3, size=(n, 2))
    spots = rng.uniform(-3, 3, size=(n, 2))
    a = assign_targets(current, spots)
    c = cost_matrix(current, spots)
    best = min(sum(c[i, p[i]] for i in range(n)) for p in itertools.permutations(range(n)))
    assert a.total == pytest.approx(best, abs=1e-9)


def test_identity_when_robots_already_on_spots():
    spots = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    a = assign_targets(spots[[2, 0, 1]], spots)
    assert a.spot_of.tolist() == [2, 0, 1]
    assert a.total == pytest.approx(0.0)


def test_bad_input():
    with pytest.raises(InvalidInputError, match=r"3 robots .* 2 spots"):
        assign_targets(np.zeros((3, 2)), np.ones((2, 2)))
    with pytest.raises(InvalidInputError, match="current"):
        assign_targets([[0.0, np.nan]], [[0.0, 0.0]])
    with pytest.raises(InvalidInputError, match="spots"):
        assign_targets([[0.0, 0.0]], [[0.0, 0.0, 0.0]])
