"""The planned escape (issue 15): MotionParams.escape = "thesis" | "planned".

The thesis's local rules (Sec. 3.4 for a robot, Sec. 4.2 for the MRS) give up or cycle
where a way around is open; "planned" calls the complete planner of mrs_convex.planning
then, and fails with kind "no_path" (naming the obstacles) only when none exists.
"""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex.campaign import run_campaign
from mrs_convex.events import FAILURE_KINDS
from mrs_convex.exceptions import InvalidInputError, ScenarioError
from mrs_convex.geometry import ConvexPolygon, Obstacle
from mrs_convex.params import MotionParams, SafetyParams
from mrs_convex.reposition import reconfigure
from mrs_convex.scenario import load_scenario
from mrs_convex.transport import transport

# -- the case of issue 15: both Sec. 3.4 candidates blocked ------------------------------
POLY = ConvexPolygon([[5.2, 0.3], [2.4, 4.5], [-2.6, 4.2], [-5, -0.2], [-2.3, -4.4], [2.7, -4.1]])
ROBOTS = np.array([[3, 2], [0, 3.2], [-3, 0.5], [-3, -2], [0, -3.2], [3, -2]], dtype=float)
TARGETS = [[0, 3.2], [0.5, 0.5], [-3, -2], [0, -3.2], [3, -2]]
CBE = [Obstacle("C", [-1.25, 0.5]), Obstacle("B", [-1.25, -0.45]), Obstacle("E", [-1.25, 1.45])]


def issue_case(escape: str, safety: SafetyParams | None):
    return reconfigure(
        POLY, ROBOTS, [1], CBE, targets=TARGETS, safety=safety, motion=MotionParams(escape=escape)
    )


@pytest.mark.parametrize("safety", [None, SafetyParams()], ids=["iapf", "filter"])
def test_issue_case_fails_with_the_thesis_rule(safety) -> None:
    res = issue_case("thesis", safety)
    assert not res.success
    fr = res.failure_record
    assert fr.kind == "no_escape" and fr.robot == 3
    assert "robot 3 trapped at [-1.7539, 0.5]: no feasible temporary target" in fr.message
    assert not res.events_of("plan")


@pytest.mark.parametrize("safety", [None, SafetyParams()], ids=["iapf", "filter"])
def test_issue_case_succeeds_with_the_planned_escape(safety) -> None:
    res = issue_case("planned", safety)
    assert res.success, res.failure
    np.testing.assert_allclose(res.final_positions[2], [0.5, 0.5], atol=MotionParams().goal_tol)
    (plan,) = res.events_of("plan", 3)
    assert plan.detail["why"].startswith("thesis rule: no feasible temporary target")
    assert set(plan.by) <= {"B", "C", "E"} and plan.by
    wps = np.array(plan.detail["waypoints"])
    np.testing.assert_allclose(wps[-1], [0.5, 0.5])
    assert plan.detail["length"] > np.linalg.norm(wps[-1] - [-1.7539, 0.5])  # it goes around
    mv = res.moves[3]
    assert [tt.rule for tt in mv.temporary_targets] == ["planned"] * (len(wps) - 1)
    assert all(tt.reached_t is not None for tt in mv.temporary_targets)
    # no collision: the clearance monitor (rho_c) is part of success, and it was kept
    assert res.min_clearance > 0.3
    if safety is not None:  # the filter stayed on every command
        assert mv.safety_status is not None and len(mv.safety_status) == len(mv.times)


# -- a disconnected free space: "no path", naming the obstacles --------------------------
RING = [
    Obstacle(f"R{k}", [0.5 + 0.5 * np.cos(a), 0.5 + 0.5 * np.sin(a)])
    for k, a in enumerate(np.linspace(0, 2 * np.pi, 7)[:-1] + 0.3)
]


def test_enclosed_target_fails_with_no_path_naming_the_ring() -> None:
    # robot 3's target (0.5, 0.5) is 0.5 m from six obstacles 0.5 m apart: the discs of
    # rho_c = 0.3 overlap, so the target is enclosed although no obstacle is on it
    res = reconfigure(POLY, ROBOTS, [1], RING, targets=TARGETS, motion=MotionParams())
    assert not res.success
    fr = res.failure_record
    assert fr.kind == "no_path" and fr.robot == 3
    assert set(fr.obstacles) == {o.label for o in RING}
    assert fr.message == "no path: robot 3's target is enclosed by R0, R1, R2, R3, R4, R5"
    assert res.failure == fr.message
    assert "no_path" in FAILURE_KINDS and fr.kind not in ("trapped", "time_limit")
    # the thesis rule spends its budget on the same case instead
    th = reconfigure(POLY, ROBOTS, [1], RING, targets=TARGETS, motion=MotionParams(escape="thesis"))
    assert th.failure_record.kind == "trapped"


# -- transport: a trap the thesis rule cycles in ------------------------------------------
WALL = [
    Obstacle(f"W{j}", [6.0, y])
    for j, y in enumerate(np.arange(-6, 7, 0.5))
    if not 2.0 < y < 5.2  # one opening, off the straight line
]


def wall_leg(escape: str):
    robots = np.array(TARGETS, dtype=float)
    goal = POLY.centroid + np.array([12.0, 0.0])
    return transport(
        POLY, robots, goal, WALL, motion=MotionParams(escape=escape), safety=SafetyParams()
    ), goal


def test_transport_trap_cycles_under_the_thesis_rule() -> None:
    res, _ = wall_leg("thesis")
    assert res.status == "failed" and res.failure_record.kind == "trapped"
    traps = np.array([e.detail["centroid"] for e in res.events_of("local_minimum")])
    # the MRS comes back to the same traps again and again (a cycle of temporary targets)
    again = np.linalg.norm(traps[:, None] - traps[None], axis=-1) < 0.05
    assert again.sum(axis=1).max() >= 4


def test_transport_trap_is_escaped_with_the_planned_escape() -> None:
    res, goal = wall_leg("planned")
    assert res.success, res.failure
    assert np.linalg.norm(res.final_centroid - goal) <= MotionParams().goal_tol
    plans = res.events_of("plan")
    assert plans and plans[0].detail["why"] == "trap repeats"
    assert res.min_clearance >= 0.3 - 1e-9
    # the plan's waypoints lead through the opening (2 < y < 5.2 at x = 6 - offsets)
    wps = np.array(plans[0].detail["waypoints"])
    assert wps[:, 1].max() > 1.5


# -- the switch ----------------------------------------------------------------------------
def test_escape_switch_is_validated_and_read_from_scenario_files(tmp_path) -> None:
    assert MotionParams().escape == "planned"
    with pytest.raises(InvalidInputError, match="escape"):
        MotionParams(escape="global")
    body = """
kind = "transport"
[object]
vertices = [[-1, -1], [1, -1], [1, 1], [-1, 1]]
[robots]
positions = [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.6]]
[[waypoints]]
position = [0.0, 0.0]
[[waypoints]]
position = [3.0, 0.0]
[motion]
escape = "%s"
"""
    f = tmp_path / "s.toml"
    f.write_text(body % "thesis")
    assert load_scenario(f).motion.escape == "thesis"
    f.write_text(body % "global")
    with pytest.raises(ScenarioError, match="escape"):
        load_scenario(f)


def _escape_of(spec, safety_enabled):  # a campaign runner: which escape did it get?
    return {"success": spec["scenario"]["motion"]["escape"] == "thesis"}


def _one_mission(seed, index):
    return {"scenario": {"name": "m", "motion": {"dt": 0.004}}, "campaign": {}}


def test_campaign_escape_reaches_every_mission(tmp_path) -> None:
    res = run_campaign(
        1,
        0,
        tmp_path,
        safety="on",
        workers=0,
        generator=_one_mission,
        runner=_escape_of,
        progress=False,
        plots=False,
        escape="thesis",
    )
    assert res.summary["campaign"]["escape"] == "thesis"
    assert res.summary["settings"]["on"]["success"] == 1
    with pytest.raises(InvalidInputError, match="escape"):
        run_campaign(1, 0, tmp_path / "x", workers=0, escape="global")


# -- reconfiguration: a robot walled in by a survivor still to move waits for it ----------
def test_walled_in_robot_is_deferred_until_the_waiting_robot_moves() -> None:
    t = np.array([0.5, 0.5])
    ang = np.linspace(0, 2 * np.pi, 7)[:-1] + 0.3
    ring = t + 0.5 * np.c_[np.cos(ang), np.sin(ang)]
    obs = [Obstacle(f"R{k}", ring[k]) for k in range(5)]  # robot 7 closes the ring
    robots = np.vstack([ROBOTS, ring[5]])
    spots = [*TARGETS, (ring[5] + 0.9 * (ring[5] - t)).tolist()]
    th = reconfigure(POLY, robots, [1], obs, targets=spots, motion=MotionParams(escape="thesis"))
    assert th.failure_record.kind == "trapped" and th.failure_record.robot == 3
    res = reconfigure(POLY, robots, [1], obs, targets=spots, motion=MotionParams())
    assert res.success, res.failure
    (d,) = [e for e in res.events_of("deferred", 3)]
    assert d.by == ("robot 7",)
    assert d.detail["reason"] == (
        "no path: robot 3's target is enclosed by R0, R1, R2, R3, R4, robot 7; "
        "robot 7 still to move"
    )
    assert res.executed_order.index(7) < res.executed_order.index(3)
    np.testing.assert_allclose(res.final_positions[2], t, atol=MotionParams().goal_tol)


def test_planned_leg_halves_and_stops_at_twice_temp_tol() -> None:
    from mrs_convex.sim.escape import planned_leg

    assert planned_leg(0.8, 0.05) == 0.8
    assert planned_leg(0.8, 0.05, 1) == 0.4 and planned_leg(0.8, 0.05, 2) == 0.2
    assert planned_leg(0.8, 0.05, 5) == pytest.approx(0.1)


def test_spent_budget_on_a_free_straight_way_follows_the_split_legs() -> None:
    # the straight way to the goal is free, yet the field traps the MRS (two overlapping
    # repulsive ranges on one robot); with no thesis target allowed the planner's legs,
    # no longer than rho_o, get it through
    poly = ConvexPolygon([[-1, -1], [3, -1], [3, 1], [-1, 1]])
    robots = np.array([[-0.5, 0.6], [-0.5, -0.6], [2.0, 0.0]])
    obs = [Obstacle("D", [5.0, 0.45]), Obstacle("E", [5.0, -0.45])]
    goal = poly.centroid + np.array([8.0, 0.0])
    th = transport(poly, robots, goal, obs, motion=MotionParams(max_escapes=0, escape="thesis"))
    assert th.failure_record.kind == "trapped"
    res = transport(poly, robots, goal, obs, motion=MotionParams(max_escapes=0))
    assert res.success, res.failure
    (plan,) = res.events_of("plan")
    assert plan.detail["why"] == "escape budget spent"
    legs = np.diff(np.vstack([plan.detail["waypoints"]]), axis=0)
    assert np.all(np.linalg.norm(legs, axis=1) <= 0.8 + 1e-9)
