"""IAPF force laws (Eq. 3.6, 3.9, 3.10, 3.11) and the Sec. 3.4 helpers (Eq. 3.12-3.13).

Expected values are worked out by hand from the equations with Table 3.1
(k_att = 6, k_rep.o = 1, rho_o = 0.8, rho_c = 0.3, k_rep.e = 0.5, rho_e = 0.2, n = 2,
v_max = 10).
"""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex.exceptions import InvalidInputError
from mrs_convex.geometry import ConvexPolygon
from mrs_convex.iapf import (
    StallDetector,
    attractive_force,
    candidate_targets,
    choose_temporary_target,
    edge_repulsion,
    involved_obstacles,
    local_minimum_condition,
    obstacle_repulsion,
    perpendicular_direction,
    reaching_target_condition,
    robot_forces,
)
from mrs_convex.params import IAPFParams, MotionParams

P = IAPFParams()
SQUARE = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
BIG = ConvexPolygon([[0, 0], [6, 0], [6, 6], [0, 6]])


# -- Eq. 3.6 ---------------------------------------------------------------------------


def test_attractive_force_eq_3_6():
    # k_att (q_d - q) = 6 * (3, 4)
    np.testing.assert_allclose(attractive_force([0, 0], [3, 4], P.k_att), [18.0, 24.0])
    np.testing.assert_allclose(attractive_force([1, 1], [1, 1], P.k_att), [0.0, 0.0])


# -- Eq. 3.9 ---------------------------------------------------------------------------


def test_obstacle_repulsion_eq_3_9_by_hand():
    # q = (0, 0), target (2, 0), obstacle (0.3, 0.4): rho = 0.5, rho_att = 2,
    # gap = 1/0.5 - 1/0.8 = 0.75.
    # o1 = k * gap * rho_att^2 / rho^2 * (q - q_obs) / rho = 0.75 * 4 / 0.25 * (-0.6, -0.8)
    #    = 12 * (-0.6, -0.8) = (-7.2, -9.6)
    # o2 = n/2 * k * gap^2 * rho_att^(n-1) * (q_d - q)/rho_att = 1 * 0.5625 * 2 * (1, 0)
    o1, o2 = obstacle_repulsion([0, 0], [2, 0], [[0.3, 0.4]], P)
    np.testing.assert_allclose(o1, [[-7.2, -9.6]])
    np.testing.assert_allclose(o2, [[1.125, 0.0]])


def test_obstacle_repulsion_range_and_exponent():
    # out of range (0.9 m > rho_o) and exactly on the range (gap = 0): no force
    o1, o2 = obstacle_repulsion([0, 0], [2, 0], [[0.9, 0.0], [0.0, 0.8]], P)
    np.testing.assert_allclose(o1, 0.0, atol=1e-12)
    np.testing.assert_allclose(o2, 0.0, atol=1e-12)
    # n = 3: o1 scales with rho_att^3, o2 with 3/2 * rho_att^2
    p3 = P.replace(n=3.0)
    o1, o2 = obstacle_repulsion([0, 0], [2, 0], [[0.3, 0.4]], p3)
    np.testing.assert_allclose(o1, [[-7.2 * 2, -9.6 * 2]])
    np.testing.assert_allclose(o2, [[1.5 * 0.5625 * 4, 0.0]])
    # at the target the repulsion vanishes (rho_att = 0), the IAPF's point
    o1, o2 = obstacle_repulsion([0, 0], [0, 0], [[0.3, 0.4]], P)
    np.testing.assert_allclose(np.r_[o1.ravel(), o2.ravel()], 0.0)


# -- Eq. 3.10 --------------------------------------------------------------------------


def test_edge_repulsion_eq_3_10_by_hand():
    # Square [0, 2]^2, c_o = (1, 1). q = (1, 0.1): rho_e' = 0.1, gap = 10 - 5 = 5,
    # target (1, 1.1): rho_att = 1.
    # e1 = 0.5 * 5 * 1 / 0.01 * (c_o - q)/|c_o - q| = 250 * (0, 1)
    # e2 = n/2 * 0.5 * 25 * 1 * (0, 1) = 12.5 * (0, 1)
    e1, e2 = edge_repulsion([1.0, 0.1], [1.0, 1.1], SQUARE, P)
    np.testing.assert_allclose(e1, [0.0, 250.0])
    np.testing.assert_allclose(e2, [0.0, 12.5])


def test_edge_repulsion_points_to_centroid_not_normal():
    # q = (0.1, 0.5): nearest edge x = 0 (rho_e' = 0.1); e1 points to c_o = (1, 1),
    # i.e. along (0.9, 0.5)/|.|, as the thesis writes it. Target (0.1, 1.5): rho_att = 1.
    e1, e2 = edge_repulsion([0.1, 0.5], [0.1, 1.5], SQUARE, P)
    u = np.array([0.9, 0.5]) / np.hypot(0.9, 0.5)
    np.testing.assert_allclose(e1, 250.0 * u)
    np.testing.assert_allclose(e2, [0.0, 12.5])
    e1, e2 = edge_repulsion([1.0, 0.5], [1.0, 1.5], SQUARE, P)  # 0.5 m > rho_e
    np.testing.assert_allclose(np.r_[e1, e2], 0.0)


# -- Eq. 3.11 --------------------------------------------------------------------------


def test_resultant_eq_3_11_and_speed_cap():
    q, goal, obs = [1.0, 0.1], [1.6, 0.1], [[1.3, 0.5]]
    f = robot_forces(q, goal, SQUARE, obs, P)
    # att = 6 * (0.6, 0) = (3.6, 0); obstacle rho = 0.5, rho_att = 0.6, gap = 0.75:
    # o1 = 0.75 * 0.36 / 0.25 * (-0.6, -0.8) = 1.08 * (-0.6, -0.8); o2 = 0.5625 * 0.6 (1, 0)
    # e1 = 0.5 * 5 * 0.36 / 0.01 * (0, 1) = (0, 90); e2 = 0.5 * 25 * 0.6 * (1, 0) = (7.5, 0)
    np.testing.assert_allclose(f.att, [3.6, 0.0])
    np.testing.assert_allclose(f.rep_o1, [[-0.648, -0.864]])
    np.testing.assert_allclose(f.rep_o2, [[0.3375, 0.0]])
    np.testing.assert_allclose(f.rep_e1, [0.0, 90.0])
    np.testing.assert_allclose(f.rep_e2, [7.5, 0.0])
    expected = np.array([3.6 - 0.648 + 0.3375 + 7.5, -0.864 + 90.0])
    np.testing.assert_allclose(f.total, expected)
    np.testing.assert_allclose(f.rep_o, [-0.648 + 0.3375, -0.864])
    np.testing.assert_allclose(f.rep_e, [7.5, 90.0])
    assert f.magnitude == pytest.approx(float(np.linalg.norm(expected)))
    # command = resultant capped at v_max = 10 m/s, same direction
    assert np.linalg.norm(f.command) == pytest.approx(P.v_max)
    np.testing.assert_allclose(f.command / P.v_max, expected / np.linalg.norm(expected))


# -- Sec. 3.6 local-minimum condition --------------------------------------------------


def test_local_minimum_condition():
    m = MotionParams()
    # small force far from the target: trapped
    assert local_minimum_condition([0.01, 0.0], [0, 0], [1, 0], m)
    # large force: not trapped
    assert not local_minimum_condition([1.0, 0.0], [0, 0], [1, 0], m)
    # small force at the target: arrived, not trapped
    assert not local_minimum_condition([0.01, 0.0], [0, 0], [0.005, 0], m)
    # tol overrides goal_tol (heading to a temporary target)
    assert not local_minimum_condition([0.01, 0.0], [0, 0], [0.04, 0], m, tol=m.temp_tol)
    # a free robot arriving is never "trapped": force k_att * d < force_tol only if d < goal_tol
    assert m.force_tol / P.k_att < m.goal_tol


def test_reaching_target_conditions():
    m = MotionParams()
    assert reaching_target_condition([0, 0], [0.009, 0], m.goal_tol)
    assert not reaching_target_condition([0, 0], [0.011, 0], m.goal_tol)
    assert reaching_target_condition([0, 0], [0.03, 0.03], m.temp_tol)
    assert not reaching_target_condition([0, 0], [0.04, 0.04], m.temp_tol)


def test_stall_detector():
    m = MotionParams(dt=0.01, stall_time=0.1, stall_dist=0.005)
    goal = [1.0, 0.0]
    s = StallDetector(m)
    hits = [s.update([0.0, 0.0], goal) for _ in range(11)]
    assert hits[:10] == [False] * 10 and hits[10]  # standing still; needs a 0.1 s window
    s.reset()
    moving = [s.update([0.01 * k, 0.0], goal) for k in range(60)]
    assert not any(moving)  # 1 cm per step toward the goal
    # a period-2 limit cycle (explicit Euler at a trap) makes no progress: a stall, even
    # though it moves 0.2 m every step
    s.reset()
    osc = [s.update([0.2 * (k % 2), 0.0], goal) for k in range(30)]
    assert not any(osc[:11]) and osc[-1]
    # creeping slower than stall_dist per stall_time is a stall too
    s.reset()
    creep = [s.update([0.0004 * k, 0.0], goal) for k in range(30)]
    assert creep[-1]


# -- Sec. 3.4: the four steps ----------------------------------------------------------


def test_perpendicular_direction_eq_3_13():
    # (dx, dy) [[0, 1], [-1, 0]] = (-dy, dx)
    np.testing.assert_allclose(perpendicular_direction([0, 0], [2, 0]), [0.0, 1.0])
    np.testing.assert_allclose(perpendicular_direction([0, 0], [0, 3]), [-1.0, 0.0])
    h = 1 / np.sqrt(2)
    np.testing.assert_allclose(perpendicular_direction([1, 1], [2, 2]), [-h, h])
    with pytest.raises(InvalidInputError, match="undefined"):
        perpendicular_direction([1, 1], [1, 1])


def test_candidates_eq_3_12():
    p1, p2 = candidate_targets([0, 0], [2, 0], [1, 0], P.rho_o)
    np.testing.assert_allclose(p1, [1.0, 0.8])
    np.testing.assert_allclose(p2, [1.0, -0.8])
    p1, p2 = candidate_targets([0, 0], [3, 3], [1, 1], 0.5)
    s = 0.5 / np.sqrt(2)
    np.testing.assert_allclose(p1, [1 - s, 1 + s])
    np.testing.assert_allclose(p2, [1 + s, 1 - s])


def test_involved_obstacles_step_1_sorted_by_distance():
    obs = [[2.0, 0.0], [0.5, 0.0], [0.0, 0.7], [0.0, 0.81]]
    assert involved_obstacles([0, 0], obs, P.rho_o).tolist() == [1, 2]
    assert involved_obstacles([0, 0], np.zeros((0, 2)), P.rho_o).size == 0


def test_choose_best_candidate_closest_to_centroid_step_4():
    # Robot (1.9, 2.5) -> target (5, 2.5) in the 6 x 6 square (c_o = (3, 3)); obstacle at
    # (2.5, 2.5): candidates (2.5, 3.3) and (2.5, 1.7); both feasible, (2.5, 3.3) is closer
    # to c_o.
    ch = choose_temporary_target([1.9, 2.5], [5, 2.5], BIG, [[2.5, 2.5]], P)
    assert ch.level == "thesis"
    np.testing.assert_allclose(ch.candidates, [[2.5, 3.3], [2.5, 1.7]])
    assert ch.feasible.tolist() == [True, True]
    np.testing.assert_allclose(ch.target, [2.5, 3.3])
    assert ch.chosen == 0 and ch.reason is None


def test_used_temporary_targets_can_be_excluded():
    ch = choose_temporary_target(
        [1.9, 2.5], [5, 2.5], BIG, [[2.5, 2.5]], P, exclude=[[2.5, 3.31]], exclude_radius=0.05
    )
    np.testing.assert_allclose(ch.target, [2.5, 1.7])
    ch = choose_temporary_target(
        [1.9, 2.5], [5, 2.5], BIG, [[2.5, 2.5]], P, exclude=[[2.5, 3.3], [2.5, 1.7]]
    )
    assert ch.target is None


def test_candidates_inside_a_repulsive_range_are_not_feasible_step_3():
    # A second obstacle 0.5 m from P1 = (2.5, 3.3) makes it infeasible: P2 is chosen,
    # even though it is farther from c_o.
    obs = [[2.5, 2.5], [2.5, 3.8]]
    ch = choose_temporary_target([1.9, 2.5], [5, 2.5], BIG, obs, P)
    assert ch.involved.tolist() == [0]  # the robot is only in range of the first
    assert ch.feasible.tolist() == [False, True]
    np.testing.assert_allclose(ch.target, [2.5, 1.7])
    assert ch.level == "thesis"


def test_candidates_outside_the_object_are_not_feasible_step_3():
    # Obstacle 0.5 m from the bottom edge: P2 = (2.5, -0.3) lies outside the object.
    ch = choose_temporary_target([1.9, 0.5], [5, 0.5], BIG, [[2.5, 0.5]], P)
    np.testing.assert_allclose(ch.candidates, [[2.5, 1.3], [2.5, -0.3]])
    assert ch.feasible.tolist() == [True, False]
    np.testing.assert_allclose(ch.target, [2.5, 1.3])


def test_relaxation_when_no_thesis_candidate_then_failure_reason():
    # P1 (2.5, 3.3) has an obstacle 0.5 m away (inside rho_o, outside rho_c) and P2
    # (2.5, 1.7) one 0.4 m away: no thesis-feasible candidate, both relaxed-feasible;
    # the relaxed choice is the one closest to c_o.
    obs = [[2.5, 2.5], [2.5, 3.8], [2.5, 1.3]]
    ch = choose_temporary_target([1.9, 2.5], [5, 2.5], BIG, obs, P)
    assert not ch.feasible.any()
    assert ch.relaxed[:2].tolist() == [True, True]
    assert ch.level == "relaxed"
    np.testing.assert_allclose(ch.target, [2.5, 3.3])
    # obstacles right on both candidates: nothing usable, the reason says so
    obs = [[2.5, 2.5], [2.5, 3.3], [2.5, 1.7]]
    ch = choose_temporary_target([1.9, 2.5], [5, 2.5], BIG, obs, P)
    assert ch.target is None and ch.level is None
    assert "no feasible temporary target" in ch.reason
    # no obstacle in range at all: no candidate
    ch = choose_temporary_target([1, 2.5], [5, 2.5], BIG, [[4.5, 5.5]], P)
    assert ch.target is None and "no obstacle within rho_o" in ch.reason
    d = ch.to_dict(["A"])
    assert d["target"] is None and d["involved"] == []


def test_transport_forces_on_arrays_equal_the_per_robot_formula():
    """The robots x obstacles evaluation equals Eq. 4.2 robot by robot (one robot's
    obstacle_repulsion with target q_i + c_d - c_o), to the last bit."""
    from mrs_convex.iapf import obstacle_repulsion, transport_forces

    rng = np.random.default_rng(11)
    par = IAPFParams.transport()
    for _ in range(50):
        n, m = int(rng.integers(1, 10)), int(rng.integers(0, 8))
        q = rng.uniform(-2, 2, (n, 2))
        obs = q[rng.integers(0, n, m)] + rng.normal(size=(m, 2)) * 0.6
        c = q.mean(axis=0)
        goal = c + rng.normal(size=2) * rng.choice([1e-8, 1.0, 4.0])
        f = transport_forces(c, goal, q, obs, par)
        for i in range(n):
            o1, o2 = obstacle_repulsion(q[i], q[i] + (goal - c), obs, par)
            np.testing.assert_array_equal(f.rep_o1[i], o1)
            np.testing.assert_array_equal(f.rep_o2[i], o2)
            if m:
                inside = np.linalg.norm(q[i] - obs, axis=1) <= par.rho_o
                assert np.all(o1[~inside] == 0) and np.all(o2[~inside] == 0)
        np.testing.assert_allclose(
            f.total,
            par.k_att * (goal - c) + f.rep_o1.sum((0, 1)) + f.rep_o2.sum((0, 1)),
            rtol=1e-12,
            atol=1e-12,
        )
