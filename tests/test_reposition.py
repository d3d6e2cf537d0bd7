"""The one-by-one repositioning run of ch. 3 (``reconfigure``): scenarios and bad input.

Scenario tests check the events the thesis narrates (Fig. 3.2, 3.3, 3.12) and, in every
scenario, the invariants recomputed independently from the logged paths: no robot leaves
the object, no centre distance below rho_c to an obstacle, failed or other robot, and
the object's centroid never outside the support polygon.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from mrs_convex.exceptions import InfeasibleError, InvalidInputError
from mrs_convex.geometry import ConvexPolygon, Obstacle, hull_margin
from mrs_convex.params import FormationParams, IAPFParams, MotionParams, SafetyParams
from mrs_convex.reposition import ReconfigurationResult, reconfigure

P = IAPFParams()
M = MotionParams()
SQUARE = ConvexPolygon([[0, 0], [6, 0], [6, 6], [0, 6]])  # c_o = (3, 3)
# robot 1 moves (1, 3) -> (5, 3); robots 2, 3 stay; robot 4 fails at (3, 0.8)
START = np.array([[1.0, 3.0], [1.5, 5.0], [4.5, 5.0], [3.0, 0.8]])
SPOTS = np.array([[5.0, 3.0], [1.5, 5.0], [4.5, 5.0]])
HEXAGON = ConvexPolygon(3.0 * np.c_[np.cos(np.radians(30 + 60 * np.arange(6))),
                                    np.sin(np.radians(30 + 60 * np.arange(6)))])  # fmt: skip


def kinds(r: ReconfigurationResult, robot: int | None = None) -> list[str]:
    return [e.kind for e in r.events if robot is None or e.robot == robot]


def assert_invariants(r: ReconfigurationResult, env: list[Obstacle] = ()) -> None:
    """Recompute the safety invariants from the logged paths."""
    assert r.min_boundary_margin >= 0.0
    assert r.min_clearance >= P.rho_c
    assert r.min_balance_margin >= 0.0
    ids = list(r.robot_ids)
    current = {k: r.start_positions[ids.index(k)].copy() for k in ids}
    env_pos = np.array([o.position for o in env]).reshape(-1, 2)
    c_o = r.polygon.centroid
    for k in r.executed_order:
        m = r.moves[k]
        others = np.array([current[j] for j in ids if j != k])
        avoid = np.vstack([env_pos, others])
        assert np.all(r.polygon.contains(m.path)), f"robot {k} left the object"
        d = np.linalg.norm(m.path[:, None, :] - avoid[None, :, :], axis=-1)
        assert float(d.min()) >= P.rho_c, f"robot {k} collided"
        for p in m.path[:: max(1, len(m.path) // 60)]:
            assert hull_margin(c_o, np.vstack([others, p])) >= 0.0, f"tipped while {k} moved"
        current[k] = m.path[-1].copy()
    np.testing.assert_allclose(r.final_positions, [current[k] for k in ids])


# -- Fig. 3.2: an obstacle on the segment robot -> target ------------------------------


def test_fig_3_2_obstacle_on_the_path_traps_and_the_robot_escapes():
    env = [Obstacle("C", [3.0, 3.0])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS)
    assert r.success and r.failure is None
    assert kinds(r, 1) == ["local_minimum", "temporary_target", "escaped", "reached"]
    lm = r.events_of("local_minimum", 1)[0]
    assert lm.by == ("C",)
    m = r.moves[1]
    # at the trap the resultant force is ~0 (Fig. 3.9 b) while the robot is far from its
    # target, on the segment, in front of C
    k = int(np.searchsorted(m.times, lm.t))
    assert m.force_magnitude[k] < M.force_tol
    assert np.linalg.norm(m.path[k] - SPOTS[0]) > 1.0
    assert m.path[k][1] == pytest.approx(3.0) and m.path[k][0] < 3.0
    # the temporary target is P1 or P2 of C (Eq. 3.12): C +- rho_o * (0, 1)
    tt = np.array(r.events_of("temporary_target", 1)[0].detail["point"])
    assert min(np.linalg.norm(tt - [3.0, 3.8]), np.linalg.norm(tt - [3.0, 2.2])) < 1e-9
    # Fig. 3.9: |F| ~ 0 at the trap (b), jumps on the temporary target (c), falls near it
    # (d), jumps when the real target is restored (e), decays at the target
    f = m.force_magnitude
    ke = int(np.searchsorted(m.times, r.events_of("escaped", 1)[0].t - 1e-9))
    assert f[k + 1] > 20 * f[k]  # b -> c
    assert f[ke - 1] < 0.1 * f[k + 1]  # c -> d
    assert f[ke] > 10 * f[ke - 1]  # d -> e
    assert f[-1] < 0.1 and f[-1] < f[ke]
    # the goal switches to the temporary target and back (Fig. 3.9 c, e)
    assert np.any(np.all(np.isclose(m.goal, tt), axis=1))
    np.testing.assert_allclose(m.goal[-1], SPOTS[0])
    assert np.linalg.norm(r.final_positions[0] - SPOTS[0]) <= M.goal_tol
    # robots 2 and 3 are already on their spots: they do not move
    assert r.travel[2] == 0.0 and r.travel[3] == 0.0 and r.travel[1] > 4.0
    assert_invariants(r, env)


def test_limit_cycle_at_a_coarse_step_is_caught_by_the_stall_condition():
    # dt = 0.02 s: at the trap explicit Euler jumps back and forth by v_max * dt = 0.2 m
    # and the force never drops below force_tol; the stall form of the condition fires.
    env = [Obstacle("C", [3.0, 3.0])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS, motion=M.replace(dt=0.02))
    assert r.success
    lm = r.events_of("local_minimum", 1)
    assert [e.detail["condition"] for e in lm] == ["stall"] and lm[0].by == ("C",)
    assert_invariants(r, env)


def test_fig_3_11_trap_inside_the_edge_field_escapes_inward():
    # Robot 1 runs up the left edge inside the edge field (rho_e) and meets B: trapped.
    # Of B's candidates (Eq. 3.12, u = (-1, 0)) P1 lies outside the object; P2 is taken.
    start = np.array([[0.15, 1.0], [3.0, 5.0], [5.0, 1.5], [4.5, 4.0]])
    spots = np.array([[0.15, 5.0], [3.0, 5.0], [5.0, 1.5]])
    env = [Obstacle("B", [0.4, 3.0])]
    r = reconfigure(SQUARE, start, [4], env, targets=spots)
    assert r.success
    assert kinds(r, 1) == ["local_minimum", "temporary_target", "escaped", "reached"]
    tt = r.events_of("temporary_target", 1)[0]
    assert tt.by == ("B",)
    cands = np.array(tt.detail["candidates"])
    assert tt.detail["feasible"] == [False, True]
    assert not SQUARE.contains(cands[0]) and cands[0][0] < 0.0
    np.testing.assert_allclose(tt.detail["point"], cands[1])
    assert r.moves[1].boundary.min() > 0.1  # kept inside by Eq. 3.10 all along
    assert_invariants(r, env)


# -- Fig. 3.3: overlapping fields of two obstacles -------------------------------------


def test_fig_3_3_two_overlapping_fields_trap_and_the_robot_escapes():
    env = [Obstacle("A", [3.0, 3.4]), Obstacle("B", [3.0, 2.6])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS)
    assert r.success
    assert kinds(r, 1) == ["local_minimum", "temporary_target", "escaped", "reached"]
    lm = r.events_of("local_minimum", 1)[0]
    assert set(lm.by) == {"A", "B"}
    tt = r.events_of("temporary_target", 1)[0]
    assert set(tt.by) == {"A", "B"} and tt.detail["level"] == "thesis"
    # the chosen candidate is outside both repulsive ranges and inside the object
    p = np.array(tt.detail["point"])
    assert min(np.linalg.norm(p - [3.0, 3.4]), np.linalg.norm(p - [3.0, 2.6])) >= P.rho_o - 1e-9
    assert_invariants(r, env)


def test_wide_gap_between_obstacles_is_passed_without_a_trap():
    env = [Obstacle("A", [3.0, 3.6]), Obstacle("B", [3.0, 2.4])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS)
    assert r.success and kinds(r, 1) == ["reached"]
    assert_invariants(r, env)


# -- Fig. 3.12: balance decides the order ----------------------------------------------

FIG312_START = np.array([[0.4, 2.0], [-1.5, 1.5], [-2.0, -0.5], [0.0, -2.0]])
FIG312_SPOTS = np.array([[1.7, -1.3], [-0.3, 2.2], [-1.4, -1.7]])


def test_fig_3_12_robot_1_infeasible_first_order_3_4_1():
    r = reconfigure(HEXAGON, FIG312_START, [2], targets=FIG312_SPOTS)
    assert r.success
    assert r.planned_order == (1, 3, 4)
    assert r.executed_order == (3, 4, 1)
    np.testing.assert_allclose(r.targets[1], [-0.3, 2.2])  # the Hungarian assignment
    deferred = r.events_of("deferred")
    assert [e.robot for e in deferred] == [1]
    assert "robot 4" in deferred[0].by
    assert deferred[0].detail["case"] == "triangle"
    assert "triangle of robot 4" in deferred[0].detail["reason"]
    order = [e.robot for e in r.events_of("reached")]
    assert order == [3, 4, 1]
    assert_invariants(r)


def test_stuck_queue_is_a_reported_failure():
    # Robot 1 must cross the line through robots 2 and 3 and the others cannot hold c_o
    # alone: it can never move (Sec. 3.5, "relatively unlikely, it is possible").
    start = np.array([[1.0, 0.0], [-1.0, 1.0], [-1.0, -1.0], [-2.0, 0.0]])
    spots = np.array([[-1.5, 0.8], [-1.0, 1.0], [-1.0, -1.0]])
    r = reconfigure(HEXAGON, start, [4], targets=spots)
    assert not r.success
    assert r.executed_order == (2, 3)
    assert "robot 1" in r.failure and "different sides" in r.failure
    assert kinds(r)[-1] == "failure" and r.events[-1].robot == 1
    assert r.events[-1].detail["reason"] == r.failure
    assert 1 not in r.moves


def test_occupied_target_defers_the_robot():
    # Robot 1's spot (2, 3.25) is 0.25 m (< rho_c) from robot 2, who must leave first.
    start = np.array([[1.0, 3.0], [2.0, 3.0], [4.5, 5.0], [4.0, 1.0]])
    spots = np.array([[2.0, 3.25], [3.5, 3.0], [4.5, 5.0]])
    r = reconfigure(SQUARE, start, [4], targets=spots)
    assert r.success
    d = r.events_of("deferred", 1)[0]
    assert d.by == ("robot 2",) and "occupied" in d.detail["reason"]
    assert r.executed_order == (2, 3, 1)
    assert_invariants(r)


# -- failures the run reports ----------------------------------------------------------


def test_boundary_targets_are_unreachable_and_the_reason_says_why():
    # Spots exactly on the boundary (Eq. 2.8 with margin 0): the edge field holds the
    # robot back ~0.14 m short; no obstacle is involved, no temporary target exists.
    start = np.array([[3.0, 2.0], [1.0, 4.5], [5.0, 4.5], [3.0, 4.0]])
    spots = np.array([[3.0, 0.0], [1.0, 4.5], [5.0, 4.5]])
    r = reconfigure(SQUARE, start, [4], targets=spots)
    assert not r.success
    assert "edge field" in r.failure and "FormationParams.margin" in r.failure
    assert kinds(r, 1) == ["local_minimum", "failure"]
    # 0.1 m inside the boundary the same robot arrives
    r = reconfigure(SQUARE, start, [4], targets=spots + np.array([[0.0, 0.1], [0, 0], [0, 0]]))
    assert r.success


def test_collision_is_detected_when_repulsion_is_off():
    env = [Obstacle("C", [3.0, 3.0])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS, iapf=P.replace(k_rep_o=0.0))
    assert not r.success and "collided with C" in r.failure
    assert r.events[-1].kind == "failure" and r.events[-1].robot == 1
    assert r.min_clearance < P.rho_c


def test_time_limit():
    r = reconfigure(SQUARE, START, [4], targets=SPOTS, motion=M.replace(max_time=0.05))
    assert not r.success and "max_time" in r.failure


# -- the full stage: formation solve, JSON, safety filter ------------------------------


def test_new_formation_is_solved_with_failed_robots_as_obstacles():
    quad = ConvexPolygon([[0, 0], [3, 0], [3.4, 2.6], [-0.3, 2.4]])
    start = np.array([[0.3, 0.3], [2.6, 0.4], [2.9, 2.2], [0.1, 2.1]])
    r = reconfigure(quad, start, [2], robot_ids=[1, 2, 3, 4])
    assert r.success
    assert set(r.targets) == {1, 3, 4}
    assert r.formation["objective"] > 0
    fp = FormationParams()
    # Eq. 3.1: spots at least d_r from the failed robot; Eq. 3.2: their mean is c_o;
    # the default boundary margin is the robot radius
    assert np.min(np.linalg.norm(r.spots - start[1], axis=1)) >= fp.d_r - 1e-6
    np.testing.assert_allclose(r.spots.mean(axis=0), quad.centroid, atol=1e-6)
    assert np.min(quad.boundary_distance(r.spots)) >= fp.r - 1e-6
    # Hungarian assignment of the solved spots (Eq. 3.3-3.4)
    assert r.assignment.total == pytest.approx(
        float(np.sum(np.linalg.norm(r.assignment.targets - start[[0, 2, 3]], axis=1)))
    )
    assert kinds(r)[:3] == ["fault", "formation", "assignment"]
    assert r.events[1].detail["objective"] == pytest.approx(r.formation["objective"])
    json.dumps(r.to_dict(arrays=False))
    assert_invariants(r)


def test_to_dict_is_json_and_carries_the_logs():
    env = [Obstacle("C", [3.0, 3.0])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS, t0=12.5)
    d = json.loads(json.dumps(r.to_dict()))
    assert d["executed_order"] == [1, 2, 3] and d["success"] is True
    assert d["events"][0] == {"kind": "fault", "robot": 4, "t": 12.5, "by": [],
                              "detail": {"position": [3.0, 0.8]}}  # fmt: skip
    mv = d["moves"]["1"]
    n = mv["steps"]
    for key in ("times", "path", "att", "rep_o", "rep_e", "total", "command", "goal"):
        assert len(mv[key]) == n
    assert mv["times"][0] == pytest.approx(12.5)
    assert all(e["t"] >= 12.5 for e in d["events"])
    assert d["failed_obstacles"][0]["label"] == "robot 4"
    # the components add up to the resultant (Eq. 3.11) at every logged step
    m = r.moves[1]
    np.testing.assert_allclose(m.att + m.rep_o + m.rep_e, m.total, atol=1e-9)
    assert np.all(np.linalg.norm(m.command, axis=1) <= P.v_max + 1e-9)
    assert len(json.dumps(r.to_dict(arrays=False))) < len(json.dumps(d))


def test_safety_filter_is_called_on_every_command():
    env = [Obstacle("C", [3.0, 3.0])]
    r = reconfigure(SQUARE, START, [4], env, targets=SPOTS, safety=SafetyParams())
    assert r.success
    m = r.moves[1]
    moving = np.array(m.safety_status[:-1])
    assert set(moving) <= {"ok", "relaxed", "hold"} and len(moving) > 100
    assert np.all(m.safety_qp_time[:-1] > 0)
    assert m.safety_status[-1] == "off"  # the arrival sample integrates nothing
    # disabled: the thesis's IAPF exactly
    r_off = reconfigure(SQUARE, START, [4], env, targets=SPOTS,
                        safety=SafetyParams(enabled=False))  # fmt: skip
    r_none = reconfigure(SQUARE, START, [4], env, targets=SPOTS)
    np.testing.assert_array_equal(r_off.moves[1].path, r_none.moves[1].path)
    assert set(r_off.moves[1].safety_status) == {"off"}


# -- bad input -------------------------------------------------------------------------


def test_fewer_than_three_survivors():
    with pytest.raises(InfeasibleError, match="at least 3"):
        reconfigure(SQUARE, START, [3, 4], targets=SPOTS[:2])


def test_unknown_failed_robot():
    with pytest.raises(InvalidInputError, match="failed robot 7 does not exist"):
        reconfigure(SQUARE, START, [7], targets=SPOTS)
    with pytest.raises(InvalidInputError, match="failed robot 1 does not exist"):
        reconfigure(SQUARE, START, [1], robot_ids=[2, 5, 6, 9], targets=SPOTS)


def test_obstacle_overlapping_a_start():
    with pytest.raises(InvalidInputError, match=r"obstacle 'Z'.*robot 1"):
        reconfigure(SQUARE, START, [4], [Obstacle("Z", [1.2, 3.1])], targets=SPOTS)


def test_other_bad_input():
    with pytest.raises(InvalidInputError, match="queue"):
        reconfigure(SQUARE, START, [4], targets=SPOTS, queue=[1, 2])
    with pytest.raises(InvalidInputError, match="targets has 2 spots"):
        reconfigure(SQUARE, START, [4], targets=SPOTS[:2])
    with pytest.raises(InvalidInputError, match="outside the object"):
        reconfigure(SQUARE, START, [4], targets=SPOTS + np.array([[2.0, 0], [0, 0], [0, 0]]))
    with pytest.raises(InvalidInputError, match=r"robot 2 .* not under the object"):
        reconfigure(SQUARE, START + np.array([[0, 0], [-2, 0], [0, 0], [0, 0]]), [4], targets=SPOTS)
    with pytest.raises(InvalidInputError, match="do not balance"):
        low = [[1.0, 1.0], [2.0, 1.5], [4.0, 1.0], [3.0, 0.5]]
        reconfigure(SQUARE, low, [4], targets=[[1.0, 1.5], [2.0, 2.0], [4.0, 1.5]])
    with pytest.raises(InvalidInputError, match="robot_ids"):
        reconfigure(SQUARE, START, [4], robot_ids=[1, 2, 3], targets=SPOTS)
    with pytest.raises(InfeasibleError, match="obstacle 'D'"):
        reconfigure(SQUARE, START, [4], [Obstacle("D", [5.1, 3.0])], targets=SPOTS)
    with pytest.raises(InvalidInputError, match="positions"):
        reconfigure(SQUARE, START[:, :1], [4], targets=SPOTS)
    with pytest.raises(InvalidInputError, match="failed must be a sequence"):
        reconfigure(SQUARE, START, None, targets=SPOTS)  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="failed entry"):
        reconfigure(SQUARE, START, [4.0], targets=SPOTS)  # type: ignore[list-item]
    with pytest.raises(InvalidInputError, match=r"obstacles\[0\] must be a geometry\.Obstacle"):
        reconfigure(SQUARE, START, [4], [(3.0, 3.0)], targets=SPOTS)  # type: ignore[list-item]
    with pytest.raises(InvalidInputError, match="collide"):
        reconfigure(SQUARE, START, [4], [Obstacle("robot 2", [3.0, 3.0])], targets=SPOTS)
