"""Sec. 3.5's second condition applied first (campaign mission 677 of seed 2026).

At waypoint II robots 4 and 5 fail; robots 1 and 2 reach their spots; robot 3's
current and new positions lie in one region of the split line and c_o lies inside the
triangle of its neighbour robot 1 with them, so the thesis's test defers it -- for good,
the queue is stuck -- although robots 1, 2 and the failed 4, 5 hold c_o 0.39 m deep
without it. With ``escape = "planned"`` the test asks first whether the other supports
balance the object alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex.balance import reposition_feasible
from mrs_convex.geometry import ConvexPolygon, Obstacle, hull_margin
from mrs_convex.params import MotionParams, SafetyParams
from mrs_convex.reposition import reconfigure

POLY = ConvexPolygon(
    [
        [-5.364715093490297, -4.346839063035438],
        [-3.432772567704212, -5.043731813640671],
        [-2.1000321098012393, -2.7753738038504907],
        [-3.8115298350992712, -1.4064836536127687],
    ]
)
# robots 1..5 at waypoint II, before the reconfiguration
START = np.array(
    [
        [-3.760659843977724, -1.6510280692031998],
        [-5.138395023623746, -4.25923663050556],
        [-4.549093630841146, -4.471810174009219],
        [-2.307130049076651, -2.8135903033835903],
        [-2.7696476213452126, -3.600806924221316],
    ]
)
SPOTS = np.array(
    [
        [-3.760659843977724, -1.6510280692031991],
        [-4.28070522206187, -4.308729560573505],
        [-3.073590635279095, -4.118125631017028],
    ]
)
OBSTACLES = [
    Obstacle("A", [-0.47310342254116033, -2.4900847996724234]),
    Obstacle("B", [-3.1982711256647347, -0.3125129130516695]),
    Obstacle("C", [-5.919400341780656, -0.7591980376246212]),
]
# robot 3's turn: robots 1, 2 on their spots, 4 and 5 failed
OTHERS = np.array([SPOTS[0], [-4.2843468961343145, -4.29953454712158], START[3], START[4]])


def test_thesis_order_defers_a_robot_the_others_balance_without() -> None:
    c = POLY.centroid
    assert hull_margin(c, OTHERS) > 0.38  # they hold c_o alone
    thesis = reposition_feasible(c, START[2], SPOTS[2], OTHERS)
    assert not thesis.feasible and thesis.case == "triangle"
    first = reposition_feasible(c, START[2], SPOTS[2], OTHERS, others_first=True)
    assert first.feasible and first.case == "others_alone"
    # and only when they do: with robot 1 away the others no longer hold c_o
    weak = OTHERS[1:]
    assert hull_margin(c, weak) < 0
    d = reposition_feasible(c, START[2], SPOTS[2], weak, others_first=True)
    assert d.case != "others_alone"


@pytest.mark.parametrize("escape", ["thesis", "planned"])
def test_the_queue_of_mission_677(escape: str) -> None:
    res = reconfigure(
        POLY,
        START,
        [4, 5],
        OBSTACLES,
        targets=SPOTS,
        safety=SafetyParams(),
        motion=MotionParams(dt=0.004, max_time=10.0, escape=escape),
    )
    if escape == "thesis":
        assert not res.success and res.failure_record.kind == "queue_stuck"
        assert res.failure_record.robot == 3
    else:
        assert res.success, res.failure
        assert res.min_balance_margin > 0
        np.testing.assert_allclose(res.final_positions[2], SPOTS[2], atol=0.05)
