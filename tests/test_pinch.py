"""A start pinched between two collision ranges (campaign mission 715 of seed 2026).

Two robots of the MRS stand on the barrier of obstacle B from opposite sides (B lies
midway between them, 0.6 m = d_r apart): in the configuration space of the centroid two
discs touch at the centroid. The safety filter keeps every clearance non-decreasing to
first order, so of the two tangent directions it admits only the one that the robots'
tiny asymmetry makes first-order free; a plan that leaves along the other one is held
for good. ``planning.pinch_exit`` backs the plan off along the direction that maximises
the smallest first-order clearance rate.
"""

from __future__ import annotations

import numpy as np

from mrs_convex.params import IAPFParams, SafetyParams
from mrs_convex.planning import PlannerParams, pinch_exit, plan_path, transport_free_space
from mrs_convex.safety import SafetyFilter

# the state of mission 715 at its hold: B, the unit normal u of robot 2, the tangent t
B = np.array([0.8555659652017995, 3.347384182945011])
U = np.array([0.82669609, -0.56264871])
U /= np.linalg.norm(U)
T = np.array([-U[1], U[0]])
G3 = -U - 9.6e-7 * T  # robot 3's normal: nearly -U
G3 /= np.linalg.norm(G3)
H = 0.3 + 5e-11  # both on the barrier rho_c = 0.3
ROBOTS = np.array([B + H * U, B + H * G3, B + H * U + np.array([-0.9, -1.0])])
CENTROID = ROBOTS.mean(axis=0)


def space():
    return transport_free_space(CENTROID, ROBOTS, B[None, :], ["B"], rho_c=0.3)


def test_the_filter_admits_only_one_side_of_the_pinch() -> None:
    filt = SafetyFilter(SafetyParams(), IAPFParams.transport(), 0.004)
    held = filt.filter_transport(ROBOTS, T, B[None, :])
    free = filt.filter_transport(ROBOTS, -T, B[None, :])
    assert np.linalg.norm(held.command) < 1e-3  # +t: (almost) nothing goes through
    assert free.status == "ok"
    np.testing.assert_allclose(free.command, -T, atol=1e-9)


def test_pinch_exit_backs_off_along_the_first_order_free_side() -> None:
    sp = space()
    p = pinch_exit(sp, CENTROID)
    assert p is not None
    d = (p - CENTROID) / np.linalg.norm(p - CENTROID)
    assert d @ T < -0.99  # the side the filter admits
    assert sp.disc_clearance(p).min() >= PlannerParams().clearance
    assert sp.segment_clearance(CENTROID, p) >= -1e-9
    filt = SafetyFilter(SafetyParams(), IAPFParams.transport(), 0.004)
    res = filt.filter_transport(ROBOTS, d, B[None, :])
    assert res.status == "ok"
    np.testing.assert_allclose(res.command, d, atol=1e-9)


def test_a_plan_from_the_pinch_starts_with_the_exit() -> None:
    sp = space()
    goal = CENTROID + 3.0 * T  # straight ahead would be the held side
    plan = plan_path(sp, CENTROID, goal)
    assert plan.status == "path"
    exit_point = pinch_exit(sp, CENTROID)
    np.testing.assert_allclose(plan.waypoints[0], exit_point)
    np.testing.assert_allclose(plan.stats["backoff"], exit_point)
    assert plan.pieces[0].kind == "segment"
    np.testing.assert_allclose(plan.start, CENTROID)
    np.testing.assert_allclose(plan.waypoints[-1], goal)
    assert np.isclose(plan.length, sum(pc.length for pc in plan.pieces))


def test_a_wide_wedge_is_no_pinch() -> None:
    sp = transport_free_space(CENTROID, ROBOTS[[0, 2]], B[None, :], ["B"], rho_c=0.3)
    assert pinch_exit(sp, CENTROID) is None  # on one barrier only: slide along it
