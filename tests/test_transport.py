"""Rigid-body transport (thesis ch. 4): the leg of Eq. 4.1-4.3 and the escape of Sec. 4.2."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrs_convex import ConvexPolygon, InvalidInputError, Obstacle
from mrs_convex.iapf import transport_forces
from mrs_convex.params import IAPFParams, MotionParams, SafetyParams
from mrs_convex.transport import mrs_temporary_target, transport

P = IAPFParams.transport()


def ring(k: int, radius: float, phase: float = 0.0) -> np.ndarray:
    a = phase + 2 * np.pi * np.arange(k) / k
    return np.column_stack([radius * np.cos(a), radius * np.sin(a)])


# -- scenarios ---------------------------------------------------------------------------
def leg_scene():
    """Five robots, three environment obstacles beside their tracks, a failed robot under
    the object at the start: obstacles deflect robots but never trap the MRS."""
    poly = ConvexPolygon(ring(7, 1.8, 0.2))
    robots = ring(5, 1.2, 0.3)
    obs = [
        Obstacle("A", [3.0, 1.75]),
        Obstacle("B", [6.0, -1.6]),
        Obstacle("robot 6", [0.0, 0.0], failed_robot=6),
        Obstacle("C", [8.5, 0.9]),
    ]
    return poly, robots, np.array([11.0, 1.0]), obs


def opposite_scene():
    """Fig. 4.4: robots 1 (top) and 5 (bottom) meet B and A at the same time; B pushes
    robot 1 up, A pushes robot 5 down, both push the MRS back: a symmetric trap."""
    poly = ConvexPolygon([[-1.2, -1.5], [1.2, -1.5], [1.5, 0], [1.2, 1.5], [-1.2, 1.5], [-1.5, 0]])
    robots = np.array([[0.0, 1.2], [-0.8, 0.0], [0.0, -1.2], [0.8, 0.0]])
    obs = [Obstacle("B", [3.0, 0.85]), Obstacle("A", [3.0, -0.85])]
    return poly, robots, np.array([10.0, 0.0]), obs, (1, 2, 5, 6)


def overlap_scene():
    """Fig. 4.2's trap: robot 4, at the front, runs into the overlap of D's and E's
    fields; the gap between them is too narrow to pass."""
    poly = ConvexPolygon(ring(8, 2.6))
    robots = ring(6, 2.0)
    obs = [Obstacle("D", [5.0, 0.45]), Obstacle("E", [5.0, -0.45])]
    return poly, robots, np.array([10.0, 0.0]), obs, (4, 7, 9, 2, 11, 12)


def kinds(res) -> list[str]:
    return [e.kind for e in res.events]


# -- the leg ------------------------------------------------------------------------------
def test_leg_reaches_goal_around_obstacles_without_collision():
    poly, robots, goal, obs = leg_scene()
    res = transport(poly, robots, goal, obs)
    assert res.success and res.status == "reached" and res.failure is None
    assert kinds(res) == ["goal_reached"]
    assert np.linalg.norm(res.final_centroid - goal) < MotionParams().goal_tol
    # no robot ever within the collision range of an obstacle (centre distances)
    assert res.min_clearance >= P.rho_c
    for k in range(0, len(res.t), 25):
        d = np.linalg.norm(res.robots[k][:, None] - np.array([o.position for o in obs]), axis=-1)
        assert d.min() >= P.rho_c
        assert res.clearance[k] == pytest.approx(d.min())
    # the obstacles really acted: robots entered their repulsive ranges on the way
    assert "A" in res.entered[2] and "B" in res.entered[5] and "C" in res.entered[1]
    assert res.entered[3]["robot 6"] == pytest.approx(res.t[0] + 0.048, abs=0.01)
    assert np.abs(res.rep).max() > 1.0
    # rigid body: every robot keeps its offset from the centroid; one common velocity
    offsets = res.robots - res.centroid[:, None, :]
    np.testing.assert_allclose(offsets, np.broadcast_to(offsets[0], offsets.shape), atol=1e-9)
    np.testing.assert_allclose(np.diff(res.centroid, axis=0), res.command[:-1] * 0.002, atol=1e-12)
    assert res.speed.max() <= P.v_max + 1e-9
    assert res.speed[0] == pytest.approx(P.v_max)  # far from the goal: at the cap
    # the object translated with the robots
    np.testing.assert_allclose(res.final_polygon.centroid, res.final_centroid, atol=1e-9)
    np.testing.assert_allclose(
        res.final_polygon.vertices - poly.vertices,
        np.tile(res.final_centroid - poly.centroid, (7, 1)),
    )
    assert np.all(res.final_polygon.contains(res.final_robots))
    # the path is curved by the obstacles (not the straight segment start -> goal)
    d = goal - poly.centroid
    nrm = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    assert np.max(np.abs((res.centroid - poly.centroid) @ nrm)) > 0.05


def test_recorded_forces_are_eq_4_1_to_4_3():
    poly, robots, goal, obs = leg_scene()
    res = transport(poly, robots, goal, obs)
    xy = np.array([o.position for o in obs])
    for k in (0, 100, 300, len(res.t) - 2):
        f = transport_forces(res.centroid[k], res.goal[k], res.robots[k], xy, P)
        np.testing.assert_allclose(res.att[k], 15.0 * (goal - res.centroid[k]))
        np.testing.assert_allclose(res.rep[k], f.rep)
        np.testing.assert_allclose(res.total[k], res.att[k] + res.rep[k].sum(axis=0))
        np.testing.assert_allclose(res.command[k], f.command)
        assert res.magnitude[k] == pytest.approx(np.linalg.norm(res.total[k]))


def test_no_obstacles_straight_line_and_exponential_approach():
    poly = ConvexPolygon(ring(5, 1.0))
    res = transport(poly, ring(3, 0.5, 0.1), [4.0, 3.0])
    assert res.success
    dirn = np.array([4.0, 3.0]) / 5.0
    dev = res.centroid - res.centroid[0]
    np.testing.assert_allclose(dev[:, 0] * dirn[1] - dev[:, 1] * dirn[0], 0.0, atol=1e-9)
    # at the cap while k_att * distance > v_max, then |F| = k_att * distance
    far = np.linalg.norm(res.real_goal - res.centroid, axis=1)
    assert np.all(res.speed[far > 1.0] == pytest.approx(10.0))
    np.testing.assert_allclose(res.magnitude, 15.0 * far, rtol=1e-9)
    # 5 m at 10 m/s, then the approach from 0.667 m: about 0.43 + ln(66.7)/15 = 0.71 s
    assert 0.6 < res.duration < 0.85
    assert res.min_clearance == math.inf and res.entered == {1: {}, 2: {}, 3: {}}


# -- Sec. 4.2: temporary target of the whole MRS ------------------------------------------
def test_opposite_repulsions_on_two_robots_truly_trap_the_raw_iapf():
    poly, robots, goal, obs, ids = opposite_scene()
    # local-minimum condition switched off (a force threshold below round-off, no stall
    # window): the raw IAPF sits at the trap until the time limit
    blind = MotionParams(force_tol=1e-100, stall_time=100.0, max_time=1.5)
    res = transport(poly, robots, goal, obs, robot_ids=ids, motion=blind)
    assert res.status == "failed" and "time limit" in res.failure
    assert res.events_of("local_minimum") == []
    assert res.magnitude[-1] < 1e-9
    settled = res.centroid[res.t >= 0.3]
    assert len(settled) > 500
    np.testing.assert_allclose(settled, np.broadcast_to(res.centroid[-1], settled.shape), atol=1e-9)
    assert res.final_centroid[0] < 3.0 - 0.3  # never got past the obstacles
    assert abs(res.final_centroid[1]) < 1e-9
    rep = res.rep[-1]
    assert rep[0, 1] > 1.0 and rep[2, 1] < -1.0  # B pushes 1 up, A pushes 5 down
    assert rep[0, 1] == pytest.approx(-rep[2, 1])
    assert rep[0, 0] < 0 and rep[2, 0] < 0  # both against the attraction


def test_opposite_repulsions_trap_is_escaped_by_a_temporary_target():
    poly, robots, goal, obs, ids = opposite_scene()
    res = transport(poly, robots, goal, obs, robot_ids=ids)
    assert res.success, res.failure
    assert kinds(res) == ["local_minimum", "temporary_target", "escaped", "goal_reached"]
    lm, tt, esc, _ = res.events
    assert set(lm.by) == {"A", "B"} and lm.robot == "mrs"
    assert lm.detail["robots_in_fields"] == {"1": ["B"], "5": ["A"]}
    assert lm.detail["condition"] == "force" and lm.detail["force"] < MotionParams().force_tol
    assert tt.detail["rule"] == "acute" and tt.detail["robot"] in (1, 5)
    assert 0 < tt.detail["angle_deg"] < 90
    assert res.escapes == 1 and len(res.temporary_targets) == 1
    temp = res.temporary_targets[0]
    assert temp.reached_t == pytest.approx(esc.t)
    # at the temporary target every robot is outside both repulsive ranges (step 3)
    moved = robots + (temp.centroid - poly.centroid)
    xy = np.array([o.position for o in obs])
    assert np.linalg.norm(moved[:, None] - xy, axis=-1).min() >= P.rho_o - 1e-9
    # active goal switched to the temporary target (from the step after the trap) and back
    k_tt = int(np.searchsorted(res.t, tt.t))
    k_esc = int(np.searchsorted(res.t, esc.t))
    np.testing.assert_allclose(res.goal[k_tt], goal)
    np.testing.assert_allclose(res.goal[k_tt + 1], temp.centroid)
    np.testing.assert_allclose(res.goal[k_esc], goal)
    assert res.magnitude[k_tt] == pytest.approx(lm.detail["force"])  # b of Fig. 4.3
    assert res.magnitude[k_tt + 1] > 10 * res.magnitude[k_tt]  # the jump b -> c
    assert res.min_clearance >= P.rho_c


def test_overlap_of_two_fields_on_one_robot_traps_then_escapes():
    poly, robots, goal, obs, ids = overlap_scene()
    raw = transport(
        poly, robots, goal, obs, robot_ids=ids, motion=MotionParams(max_escapes=0, escape="thesis")
    )
    assert raw.status == "failed" and "max_escapes = 0" in raw.failure
    assert raw.final_centroid[0] < 3.0  # robot 4 (at x + 2) is stopped before D and E
    res = transport(poly, robots, goal, obs, robot_ids=ids)
    assert res.success, res.failure
    lm = res.events_of("local_minimum")
    assert len(lm) == 1 and set(lm[0].by) == {"D", "E"}
    assert lm[0].detail["robots_in_fields"] == {"4": ["D", "E"]}
    tt = res.events_of("temporary_target")[0]
    assert tt.detail["robot"] == 4 and tt.detail["obstacle"] in ("D", "E")
    # P = Q_o +- rho_o u with u perpendicular to the direction to the goal (here +-y)
    q_o = {"D": np.array([5.0, 0.45]), "E": np.array([5.0, -0.45])}[tt.detail["obstacle"]]
    np.testing.assert_allclose(
        np.abs(np.array(tt.detail["point"]) - q_o), [0.0, P.rho_o], atol=1e-9
    )
    assert res.entered[4].keys() == {"D", "E"}
    assert res.min_clearance >= P.rho_c
    assert kinds(res)[-1] == "goal_reached"


def test_collision_ends_the_leg_as_a_failure():
    # an obstacle on robot 1's own spot at the goal: Eq. 4.2 fades as rho_att -> 0, so
    # the raw IAPF drives the robot into it
    poly = ConvexPolygon([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    robots = np.array([[0.5, 0.0], [-0.4, 0.5], [-0.4, -0.5]])
    goal = np.array([3.0, 0.0])
    res = transport(poly, robots, goal, [Obstacle("G", goal + robots[0])])
    assert res.status == "failed" and res.failure.startswith("collision: robot 1")
    assert res.events[-1].kind == "failure" and res.events[-1].by == ("G",)
    assert res.min_clearance < P.rho_c <= res.clearance[-2]


def test_max_escapes_and_time_limit_fail_with_a_reason():
    poly, robots, goal, obs, ids = opposite_scene()
    res = transport(poly, robots, goal, obs, robot_ids=ids, motion=MotionParams(max_time=0.1))
    assert res.status == "failed" and not res.success
    assert "time limit" in res.failure and res.events[-1].kind == "failure"
    assert res.duration == pytest.approx(0.1, abs=0.003)


def test_t_stop_pauses_the_leg_and_it_resumes():
    poly, robots, goal, obs = leg_scene()
    part = transport(poly, robots, goal, obs, t0=5.0, t_stop=5.4)
    assert part.status == "stopped" and part.stopped
    assert not part.success and part.failure is None
    assert "failure" not in kinds(part)
    assert part.t[0] == 5.0 and part.t[-1] == pytest.approx(5.4)
    rest = transport(part.final_polygon, part.final_robots, goal, obs, t0=float(part.t[-1]))
    whole = transport(poly, robots, goal, obs, t0=5.0)
    assert rest.success
    np.testing.assert_allclose(rest.final_centroid, whole.final_centroid, atol=1e-9)
    assert rest.t[-1] == pytest.approx(whole.t[-1])


def test_to_dict_is_json_and_complete():
    poly, robots, goal, obs, ids = opposite_scene()
    res = transport(poly, robots, goal, obs, robot_ids=ids)
    d = json.loads(json.dumps(res.to_dict()))
    assert len(d["t"]) == len(res.t) == len(d["robots"]) == len(d["rep"]) == len(d["goal"])
    assert np.array(d["robots"]).shape == (len(res.t), 4, 2)
    assert d["status"] == "reached" and d["success"] is True
    assert [e["kind"] for e in d["events"]] == kinds(res)
    assert d["temporary_targets"][0]["centroid"] == res.temporary_targets[0].centroid.tolist()
    assert d["entered"]["1"] == {"B": res.entered[1]["B"]}
    assert d["params"]["iapf"]["k_att"] == 15.0


# -- safety hook ------------------------------------------------------------------------------
def test_safety_filter_keeps_a_larger_clearance():
    poly, robots, goal, obs, ids = opposite_scene()
    bare = transport(poly, robots, goal, obs, robot_ids=ids)
    assert bare.min_clearance < 0.6 and bare.safety_changed is None
    safe = transport(poly, robots, goal, obs, robot_ids=ids, safety=SafetyParams(clearance=0.62))
    assert safe.success, safe.failure
    assert safe.min_clearance >= 0.62 - 1e-6
    assert safe.clearance_margin.min() >= -1e-6
    n = len(safe.t)
    assert safe.safety_changed.shape == safe.safety_correction.shape == (n,)
    assert 0 < safe.safety_changed.sum() < n
    assert safe.safety_correction[safe.safety_changed].min() > 0
    assert np.all(safe.safety_qp_time >= 0) and safe.safety_status[0] == "ok"
    # the filtered command is what was integrated
    np.testing.assert_allclose(
        np.diff(safe.centroid, axis=0), safe.command[:-1] * 0.002, atol=1e-12
    )
    off = transport(poly, robots, goal, obs, robot_ids=ids, safety=SafetyParams(enabled=False))
    np.testing.assert_array_equal(off.centroid, bare.centroid)


def test_safety_hold_is_an_event():
    poly = ConvexPolygon([[-1.2, -1.5], [1.2, -1.5], [1.5, 0], [1.2, 1.5], [-1.2, 1.5], [-1.5, 0]])
    robots = np.array([[0.0, 1.2], [-0.8, 0.0], [0.0, -1.2], [0.8, 0.0]])
    obs = [Obstacle("robot 3", [1.3, 0.0], failed_robot=3)]  # 0.5 m from robot 4
    res = transport(
        poly,
        robots,
        [-10.0, 0.0],
        obs,
        safety=SafetyParams(clearance=0.7),
        motion=MotionParams(max_time=0.2),
    )
    holds = res.events_of("safety_hold")
    assert holds and holds[0].t == 0.0 and "robot row 3" in holds[0].detail["reason"]
    assert res.safety_status[0] == "hold"
    np.testing.assert_allclose(res.command[0], 0.0)
    assert res.status == "failed"


# -- mrs_temporary_target (the four steps) -------------------------------------------------
def test_four_steps_by_hand():
    robots = np.array([[0.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    c = robots.mean(axis=0)
    obs = [Obstacle("X", [0.5, 1.0]), Obstacle("Z", [1.0, -1.6]), Obstacle("far", [9.0, 9.0])]
    ch = mrs_temporary_target(c, [10.0, c[1]], robots, obs, P, robot_ids=[3, 7, 8])
    # step 1: X holds robot 3 (0.5 m), Z holds robot 8 (0.6 m); "far" is not involved
    assert ch.involved == ("X", "Z") and ch.in_fields == {3: ("X",), 8: ("Z",)}
    # step 2: u = (0, 1) for a target along +x, P = Q_o +- 0.8 u (Eq. 3.12-3.13)
    pts = [cand.point.tolist() for cand in ch.candidates]
    np.testing.assert_allclose(pts, [[0.5, 1.8], [0.5, 0.2], [1.0, -0.8], [1.0, -2.4]])
    assert [(cand.robot, cand.obstacle) for cand in ch.candidates] == [
        (3, "X"),
        (3, "X"),
        (8, "Z"),
        (8, "Z"),
    ]
    np.testing.assert_allclose(ch.candidates[0].centroid, c + np.array([0.5, 0.8]))
    np.testing.assert_allclose(ch.candidates[3].centroid, c + np.array([0.0, -1.4]))
    # step 3: X-P2 drops robot 8 0.54 m from Z; Z-P1 lifts robot 3 0.54 m from X
    assert [cand.feasible for cand in ch.candidates] == [True, False, False, True]
    assert ch.candidates[1].margin == pytest.approx(math.hypot(0.5, 0.2) - 0.8)
    # step 4: X-P1 (58 deg) is acute; Z-P2 (straight down, 90 deg) is not
    assert ch.candidates[3].angle == pytest.approx(math.pi / 2)
    assert ch.best is ch.candidates[0] and ch.rule == "acute"
    assert ch.best.angle == pytest.approx(math.atan2(0.8, 0.5))
    # without X, both points of Z are feasible and at 90 degrees: the "obtuse" fallback
    # takes the first (ties keep the candidate order)
    ch2 = mrs_temporary_target(c, [10.0, c[1]], robots, obs[1:], P, robot_ids=[3, 7, 8])
    assert ch2.rule == "obtuse" and ch2.n_feasible == 2
    assert ch2.best is ch2.candidates[0]
    np.testing.assert_allclose(ch2.best.point, [1.0, -0.8])


def test_fallbacks_and_no_involved_obstacle():
    robots = np.array([[0.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    c = robots.mean(axis=0)
    none = mrs_temporary_target(c, [10.0, 0.0], robots, [Obstacle("far", [9.0, 9.0])], P)
    assert none.best is None and none.rule is None and none.involved == ()
    # a wall of obstacles: every candidate lands some robot in an involved range
    wall = [Obstacle(f"W{k}", [0.6, y]) for k, y in enumerate(np.arange(-3.0, 3.01, 0.5))]
    ch = mrs_temporary_target(c, [10.0, c[1]], robots, wall, P)
    assert ch.n_feasible == 0 and ch.rule == "infeasible"
    assert ch.best.margin == max(cand.margin for cand in ch.candidates)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-2.5, 2.5), st.floats(-2.5, 2.5)), min_size=1, max_size=5),
    st.floats(0.0, 2 * math.pi),
)
def test_step_3_and_4_properties(points, heading):
    robots = ring(4, 1.0, 0.4)
    obs = [Obstacle(f"O{k}", p) for k, p in enumerate(points)]
    xy = np.array(points)
    goal = 10.0 * np.array([math.cos(heading), math.sin(heading)])
    ch = mrs_temporary_target([0.0, 0.0], goal, robots, obs, P, min_move=0.05)
    d0 = np.linalg.norm(robots[:, None] - xy, axis=-1)
    assert set(ch.involved) == {f"O{j}" for j in range(len(obs)) if np.any(d0[:, j] <= P.rho_o)}
    inv = np.array([obs[int(lab[1:])].position for lab in ch.involved]).reshape(-1, 2)
    for cand in ch.candidates:
        i = cand.robot - 1
        assert np.linalg.norm(cand.point - obs[int(cand.obstacle[1:])].position) == pytest.approx(
            P.rho_o
        )
        # P - Q_o is perpendicular to the direction to the goal (Eq. 3.13)
        assert abs((cand.point - obs[int(cand.obstacle[1:])].position) @ goal) < 1e-6 * 10
        np.testing.assert_allclose(cand.centroid, cand.point - robots[i])
        moved = robots + cand.centroid
        d_inv = np.linalg.norm(moved[:, None] - inv, axis=-1).min()
        d_all = np.linalg.norm(moved[:, None] - xy, axis=-1).min()
        expect = (
            d_inv >= P.rho_o * (1 - 1e-9)
            and d_all > P.rho_c
            and np.linalg.norm(cand.centroid) > 0.05
        )
        assert cand.feasible == expect
    if ch.rule == "acute":
        acute = [c for c in ch.candidates if c.feasible and c.angle < math.pi / 2]
        assert ch.best.angle == max(c.angle for c in acute)
    elif ch.rule == "obtuse":
        assert not any(c.feasible and c.angle < math.pi / 2 for c in ch.candidates)
        assert ch.best.angle == min(c.angle for c in ch.candidates if c.feasible)


# -- bad input ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"robots": [[0.0, 0.5], [-0.5, -0.3], [3.0, 0.0]]}, "robot 3 .* outside the object"),
        ({"goal": [float("nan"), 1.0]}, "goal must be finite"),
        ({"goal": [1.0]}, r"goal must have shape \(2,\)"),
        ({"robots": [[0.0, 0.5], [0.0, -0.5]]}, "at least 3 healthy robots"),
        ({"robots": [[0.4, 0.5], [0.5, -0.5], [0.6, 0.0]]}, "do not hold the object's centroid"),
        ({"robots": [[0.0, 0.5], [0.0, 0.5], [0.5, -0.5], [-0.5, -0.5]]}, "coincide"),
        ({"obstacles": [Obstacle("robot 9", [0.0, 0.5])]}, "robot 1 starts 0.2 m from obstacle"),
        ({"obstacles": [Obstacle("A", [5, 5]), Obstacle("A", [6, 6])]}, "unique"),
        ({"obstacles": [[5.0, 5.0]]}, r"obstacles\[0\] must be a geometry.Obstacle"),
        ({"robot_ids": [1, 2]}, "robot_ids has 2 entries"),
        ({"robot_ids": [1, 1, 2]}, "distinct"),
        ({"robot_ids": [0, 1, 2]}, "thesis numbers"),
        ({"polygon": [[0, 0], [1, 0], [0, 1]]}, "ConvexPolygon"),
        ({"t_stop": -1.0}, "t_stop"),
        ({"t0": float("inf")}, "t0"),
        ({"iapf": MotionParams()}, "iapf must be a IAPFParams"),
        ({"robots": [[0.0, 0.5], [-0.5, np.inf], [0.5, -0.5]]}, "robots must be finite"),
    ],
)
def test_bad_input_is_reported_clearly(change, match):
    args = {
        "polygon": ConvexPolygon(ring(6, 1.5)),
        "robots": [[0.0, 0.7], [-0.6, -0.4], [0.6, -0.4]],
        "goal": [5.0, 0.0],
        "obstacles": [],
    }
    change = dict(change)
    kw = {k: change.pop(k) for k in list(change) if k not in args}
    args.update(change)
    with pytest.raises(InvalidInputError, match=match):
        transport(args["polygon"], args["robots"], args["goal"], args["obstacles"], **kw)
