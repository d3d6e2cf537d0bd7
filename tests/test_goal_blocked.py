"""The blocked goal (beyond the thesis): re-form under the still object before the leg.

Campaign mission 85 of seed 2026 (``mrs-convex campaign --seed 2026 --export 85``):
robots 5, 7 and 9 fail at waypoint II, 3.3 m before III on a 5.8 m object. With the
formation of the first reconfiguration robot 6 would stand at III 0.14 m from failed
robot 9, so no path to III exists for it ("no path: the MRS's goal lies inside the
collision range of robot 9 (robot 6)"). With the planned escape the mission re-forms
at II with the failed robots that will lie under the object at III as obstacles of
Eq. 3.1, and reaches III.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from mrs_convex.geometry import ConvexPolygon
from mrs_convex.mission import _goal_blockers, _Team
from mrs_convex.reposition import reconfigure
from mrs_convex.scenario import Scenario, run_scenario

MISSION_85 = {
    "name": "campaign-2026-85",
    "kind": "mission",
    "safety": True,
    "object": {
        "vertices": [
            [-3.1988411218122157, 1.0266848706554663],
            [0.17238745516175924, -2.542384729880023],
            [2.542804541440409, 0.04121058343612907],
            [1.5846562025253852, 1.763164508143416],
        ]
    },
    "robots": {"count": 9},
    "waypoints": [
        {"label": "I", "position": [0.0, 0.0]},
        {"label": "II", "position": [-0.3514312352959991, -3.3273352358422206]},
        {"label": "III", "position": [2.5466381961827445, -6.609713043507593]},
    ],
    "faults": [{"robots": [5, 7, 9], "at_waypoint": "II"}],
    "formation": {"seed": 1513661962, "margin": 0.1326},
    "motion": {"dt": 0.004, "max_time": 10.0},
}


def run_85(escape: str):
    doc = copy.deepcopy(MISSION_85)
    doc["motion"]["escape"] = escape
    return run_scenario(Scenario.from_dict(doc), safety=True, dynamics=False).result


@pytest.fixture(scope="module")
def planned():
    return run_85("planned")


def test_blocked_goal_is_freed_by_a_second_reconfiguration(planned) -> None:
    r = planned
    assert r.success, r.failure
    assert [(s.kind, s.where) for s in r.stages] == [
        ("formation", ""),
        ("transport", ""),
        ("reconfiguration", "waypoint II"),
        ("reconfiguration", "waypoint II for waypoint III (goal blocked)"),
        ("transport", ""),
    ]
    (ev,) = [e for e in r.events if e.kind == "goal_blocked"]
    assert ev.by == ("robot 9 (robot 6)",) and ev.detail["waypoint"] == "III"
    first, second = r.stages_of("reconfiguration")
    # the first formation, carried rigidly to III, puts robot 6 inside robot 9's range
    rows = [first.result.robot_ids.index(k) for k in (1, 2, 3, 4, 6, 8)]
    team = _Team(first.result.final_positions[rows], [1, 2, 3, 4, 6, 8], first.result.polygon)
    assert _goal_blockers(team, r.waypoints[2].position, r.failed_obstacles, 0.3) == [
        "robot 9 (robot 6)"
    ]
    # the second one keeps d_r from every failed robot's place at III (Eq. 3.1) ...
    shift = r.waypoints[2].position - second.result.polygon.centroid
    ghosts = np.array([o.position for o in r.failed_obstacles]) - shift
    d = np.linalg.norm(second.result.spots[:, None] - ghosts[None], axis=-1)
    assert d.min() >= 0.6 - 1e-6
    # ... and from the failed robots under the object now; they stayed static supports
    assert set(second.result.failed) == {5, 7, 9}
    assert sorted(e.robot for e in r.events if e.kind == "fault") == [5, 7, 9]  # once each
    # at III no survivor stands within rho_c of a failed robot
    fin = np.linalg.norm(
        r.final_positions[:, None] - np.array([o.position for o in r.failed_obstacles])[None],
        axis=-1,
    )
    assert fin.min() >= 0.3 - 1e-9
    assert r.goal_error <= r.goal_tol


def test_thesis_escape_keeps_the_thesis_mission() -> None:
    r = run_85("thesis")
    assert not any(e.kind == "goal_blocked" for e in r.events)
    assert len(r.stages_of("reconfiguration")) == 1
    assert not r.success
    assert r.failure_record.stage == "transport II -> III"


def test_reconfigure_avoid_keeps_spots_d_r_from_the_points() -> None:
    poly = ConvexPolygon([[-2, -2], [2, -2], [2, 2], [-2, 2]])
    robots = [[-1, -1], [1, -1], [1, 1], [-1, 1], [0, 0]]
    free = reconfigure(poly, robots, [5], formation_kwargs={"seed": 0})
    avoid = free.spots[:1] + np.array([0.05, 0.0])  # a point on a spot of the unconstrained answer
    res = reconfigure(poly, robots, [5], avoid=avoid, formation_kwargs={"seed": 0})
    assert res.success, res.failure
    assert np.linalg.norm(res.spots - avoid, axis=1).min() >= 0.6 - 1e-6
    assert np.linalg.norm(free.spots - avoid, axis=1).min() < 0.6
