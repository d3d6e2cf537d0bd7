"""The mission of ch. 5: faults, reconfiguration, transport legs, success and failures.

The safety checks here are independent of the stages' own bookkeeping: they recompute
clearances, boundary distances and balance from the logged per-step positions.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mrs_convex.exceptions import InvalidInputError
from mrs_convex.geometry import ConvexPolygon, Obstacle, hull_margin
from mrs_convex.mission import Fault, MissionResult, Waypoint, run_mission
from mrs_convex.params import FormationParams, MotionParams, SafetyParams
from mrs_convex.scenario import load_scenario, run_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

PENTAGON = ConvexPolygon([[-3.0, -2.0], [3.0, -2.4], [3.6, 1.2], [0.0, 3.0], [-3.4, 1.6]])
WAYPOINTS = [Waypoint("I", [0.0, 0.0]), Waypoint("II", [10.0, 0.0])]
OBSTACLES = [Obstacle("A", [5.0, 2.6])]
FORMATION = FormationParams(margin=0.2)


def small(**kw: object) -> MissionResult:
    args: dict[str, object] = {
        "n_robots": 5,
        "obstacles": OBSTACLES,
        "formation": FORMATION,
        "safety": SafetyParams(enabled=False),
        "dynamics": None,  # the thesis's kinematic model (the package default is dynamic)
    }
    args.update(kw)
    return run_mission(PENTAGON, WAYPOINTS, **args)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def timed() -> MissionResult:
    """Robot 2 fails mid-leg at t = 0.4 s (the leg pauses, reconfigures, resumes)."""
    return small(faults=[Fault((2,), at_time=0.4)])


@pytest.fixture(scope="module")
def chapter5():
    """The example mission: 8 robots, I -> II -> III, robots 3 and 6 fail at II, safety on."""
    return run_scenario(load_scenario(EXAMPLES / "mission.toml"))


def check_safe(m: MissionResult, rho_c: float = 0.3) -> None:
    """No robot collides, leaves the object or lets it tip, at any logged step."""
    failed_so_far: list[Obstacle] = []
    fail_pos = {o.failed_robot: o for o in m.failed_obstacles}
    for stage in m.stages:
        res = stage.result
        if stage.kind == "transport":
            obs = list(m.obstacles) + failed_so_far
            centres = np.array([o.position for o in obs]).reshape(-1, 2)
            q = np.asarray(res.robots)  # (T, n, 2)
            if centres.shape[0]:
                d = np.linalg.norm(q[:, :, None, :] - centres[None, None, :, :], axis=-1)
                assert d.min() >= rho_c - 1e-9, f"collision in transport leg {stage.leg}"
            for k in range(0, q.shape[0], 25):
                poly = res.polygon_at(k)
                assert np.all(poly.boundary_distance(q[k]) >= -1e-9)
                assert hull_margin(poly.centroid, q[k]) > 0.0
            # rigid body: the formation does not change during transport
            rel = q - np.asarray(res.centroid)[:, None, :]
            assert np.allclose(rel, rel[0], atol=1e-9)
        elif stage.kind == "reconfiguration":
            poly = res.polygon
            q = np.array(res.start_positions, dtype=float)
            ids = list(res.robot_ids)
            env = np.array([o.position for o in list(m.obstacles) + failed_so_far]).reshape(-1, 2)
            for mover, mv in res.moves.items():
                i = ids.index(mover)
                path = np.asarray(mv.path)
                assert np.all(poly.boundary_distance(path) >= -1e-9), f"robot {mover} left"
                others = np.delete(q, i, axis=0)
                blockers = np.vstack([env, others])
                d = np.linalg.norm(path[:, None, :] - blockers[None, :, :], axis=-1)
                assert d.min() >= rho_c - 1e-9, f"robot {mover} collided"
                for p in path[::10]:
                    supports = np.vstack([others, p])
                    assert hull_margin(poly.centroid, supports) > 0.0, "object tipped"
                q[i] = path[-1]
            failed_so_far += [fail_pos[k] for k in res.failed]


def test_timed_fault_pauses_the_leg_reconfigures_and_reaches_the_goal(
    timed: MissionResult,
) -> None:
    m = timed
    assert m.success and m.failure is None
    assert m.goal_error <= m.goal_tol
    np.testing.assert_allclose(m.final_polygon.centroid, WAYPOINTS[-1].position, atol=m.goal_tol)
    assert [s.kind for s in m.stages] == ["formation", "transport", "reconfiguration", "transport"]
    first_leg = m.stages[1].result
    assert first_leg.stopped and math.isclose(float(first_leg.t[-1]), 0.4, abs_tol=1e-9)
    # mission time is continuous across stages
    for a, b in zip(m.stages[1:], m.stages[2:], strict=False):
        assert math.isclose(a.t1, b.t0, abs_tol=1e-12)
    faults = [e for e in m.events if e.kind == "fault"]
    assert [(e.robot, e.t) for e in faults] == [(2, 0.4)]
    assert m.failed == (2,) and m.survivors == (1, 3, 4, 5)
    (ob,) = m.failed_obstacles
    assert ob.label == "robot 2" and ob.failed_robot == 2
    # robot 2 stays where it failed: under the object at the pause
    row = m.stages[1].result.robot_ids.index(2)
    np.testing.assert_allclose(ob.position, first_leg.robots[-1][row])
    assert m.stages[3].robot_ids == (1, 3, 4, 5)
    assert [e.t for e in m.events] == sorted(e.t for e in m.events)
    assert m.events[-1].kind == "goal_reached"
    check_safe(m)


def test_chapter5_example_with_faults_at_a_waypoint(chapter5) -> None:
    m = chapter5.result
    assert m.success, m.failure
    assert m.goal_error <= m.goal_tol
    assert m.failed == (3, 6)
    assert [s.kind for s in m.stages] == ["formation", "transport", "reconfiguration", "transport"]
    reached = [e for e in m.events if e.kind == "goal_reached"]
    assert len(reached) == 2  # at II, then at III
    assert reached[0].t == pytest.approx(m.stages[1].t1) and reached[1].t == pytest.approx(m.t_end)
    # the reconfiguration happens where the first leg ended, at II
    rec = m.stages[2].result
    np.testing.assert_allclose(rec.polygon.centroid, [14.0, 0.0], atol=2 * m.goal_tol)
    assert rec.success and set(rec.survivors) == {1, 2, 4, 5, 7, 8}
    # the second leg avoids the failed robots: they are among its obstacles
    assert m.min_clearance >= 0.3
    assert m.min_boundary_margin >= 0.0 and m.min_balance_margin > 0.0
    check_safe(m)
    json.dumps(chapter5.to_dict())  # the log is JSON-able


def test_fewer_than_three_survivors_fails_with_the_reason() -> None:
    m = small(n_robots=4, faults=[Fault((1, 3), at_waypoint=1)])
    assert not m.success
    assert "fewer than 3 survivors" in m.failure
    assert m.failed == (1, 3) and len(m.survivors) == 2
    assert not m.stages_of("reconfiguration")
    assert m.events[-1].kind == "failure" and m.events[-1].detail["reason"] == m.failure


def test_leg_time_limit_is_a_trapped_failure() -> None:
    m = small(motion=MotionParams(max_time=0.3))
    assert not m.success
    assert m.failure.startswith("transport I -> II failed: time limit")


def test_mission_time_limit() -> None:
    m = small(max_time=0.5)
    assert not m.success and "mission time limit 0.5 s" in m.failure
    assert m.t_end == pytest.approx(0.5)


def test_fault_at_the_start_reconfigures_before_departure() -> None:
    m = small(faults=[Fault((4,), at_waypoint=0)])
    assert m.success, m.failure
    assert [s.kind for s in m.stages] == ["formation", "reconfiguration", "transport"]
    assert m.stages[1].t0 == 0.0 and m.stages[1].where == "waypoint I"


def test_explicit_positions_move_with_the_object_to_the_first_waypoint() -> None:
    square = ConvexPolygon([[10, 10], [14, 10], [14, 13], [10, 13]])  # centroid (12, 11.5)
    q = [[10.6, 10.5], [13.4, 10.5], [13.4, 12.5], [10.6, 12.5]]
    m = run_mission(square, [[0, 0], [6, 0]], robots=q, safety=None, dynamics=None)
    np.testing.assert_allclose(m.polygon.centroid, [0, 0], atol=1e-12)
    np.testing.assert_allclose(m.initial_positions, np.array(q) - [12, 11.5])
    assert m.success and [w.label for w in m.waypoints] == ["I", "II"]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"faults": [Fault((7,), at_waypoint=1)]}, "robot 7"),
        ({"faults": [Fault((1,), at_waypoint=1), Fault((1,), at_time=1.0)]}, "fails twice"),
        ({"faults": [Fault((1,), at_waypoint=2)]}, "at_waypoint = 2"),
        ({"robots": [[0, 0], [1, 0], [0, 1]]}, "exactly one of n_robots"),
        ({"n_robots": 2}, "n_robots"),
        ({"goal_tol": -1.0}, "goal_tol"),
        ({"obstacles": [Obstacle("A", [5, 3]), Obstacle("A", [6, 3])]}, "unique"),
    ],
)
def test_bad_input_is_named(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        small(**kwargs)


def test_fault_records_validate() -> None:
    with pytest.raises(InvalidInputError, match="exactly one"):
        Fault((1,))
    with pytest.raises(InvalidInputError, match="exactly one"):
        Fault((1,), at_waypoint=1, at_time=2.0)
    with pytest.raises(InvalidInputError, match=">= 1"):
        Fault((0,), at_time=1.0)
    with pytest.raises(InvalidInputError, match="twice"):
        Fault((2, 2), at_time=1.0)
    with pytest.raises(InvalidInputError, match="at_time"):
        Fault((2,), at_time=-1.0)
    assert Fault((3, 1), at_time=2).as_dict() == {"robots": [3, 1], "at_time": 2.0}


def test_eq_2_8_margin_zero_still_reconfigures_to_reachable_spots() -> None:
    """Margin 0 (Eq. 2.8 exact) for the initial formation; the new spots keep r inside."""
    m = small(formation=FormationParams(margin=0.0), faults=[Fault((2,), at_time=0.4)])
    assert m.success, m.failure
    initial = m.stages[0].result.positions
    assert PENTAGON.boundary_distance(initial).min() < 0.05  # the optimum touches the edges
    rec = m.stages[2].result
    spots = np.array(list(rec.targets.values()))
    assert rec.polygon.boundary_distance(spots).min() >= FormationParams().r - 1e-6
    check_safe(m)
