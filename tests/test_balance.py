"""Balance while repositioning (Sec. 3.5, Eq. 3.14) and the queue of Sec. 3.6."""

from __future__ import annotations

import numpy as np
import pytest

from mrs_convex.balance import (
    RepositionQueue,
    plan_order,
    reposition_feasible,
    split_line_sign,
    support_margin,
)
from mrs_convex.exceptions import InvalidInputError
from mrs_convex.geometry import hull_margin

C0 = np.zeros(2)

# Fig. 3.12-like configuration: c_o = origin; robot 2 failed at (-1.5, 1.5); robots 1, 3,
# 4 move to A, B, C. Robot 1 first would leave c_o outside the support polygon.
FIG312_POS = {1: (0.4, 2.0), 2: (-1.5, 1.5), 3: (-2.0, -0.5), 4: (0.0, -2.0)}
FIG312_TGT = {1: (-0.3, 2.2), 3: (-1.4, -1.7), 4: (1.7, -1.3)}


def test_split_line_sign_eq_3_14_by_hand():
    # neighbours q_{i-1} = (0, -1), q_{i+1} = (0, 1):
    # sign = (1 - (-1)) x + (0 - 0) y + (0 * (-1) - 0 * 1) = 2 x
    assert split_line_sign([3.0, 5.0], [0, -1], [0, 1]) == pytest.approx(6.0)
    assert split_line_sign([-0.5, 2.0], [0, -1], [0, 1]) == pytest.approx(-1.0)
    assert split_line_sign([0.0, 7.0], [0, -1], [0, 1]) == pytest.approx(0.0)
    # general line through (1, 0) and (0, 1): (1 - 0) x + (1 - 0) y + (0 * 0 - 1 * 1)
    assert split_line_sign([2.0, 3.0], [1, 0], [0, 1]) == pytest.approx(4.0)


def test_no_move():
    d = reposition_feasible(C0, [1, 0], [1, 0], [[-1, 1], [-1, -1]])
    assert d.feasible and d.case == "no_move"


def test_interior_mover_is_free():
    others = [[-1, -1], [1, -1], [0, 1.5]]
    d = reposition_feasible(C0, [0, -0.5], [3, 3], others)
    assert d.feasible and d.case == "interior"
    # ... unless the others do not hold c_o at all (the object is already tipping)
    d = reposition_feasible(C0, [1.5, 1.3], [1.2, 1.2], [[1, 1], [2, 1], [1.5, 2]])
    assert not d.feasible and d.case == "interior"


def test_same_side_outside_triangles_is_feasible_fig_3_5():
    # Neighbours (-0.5, +-1.2) (split line x = -0.5); c_o is on the mover's side, so the
    # others cannot balance alone, but the move stays clear of c_o.
    others = [[-0.5, 1.2], [-0.5, -1.2], [-1.5, 0.0]]
    d = reposition_feasible(C0, [1.5, 0.0], [1.2, 0.4], others)
    assert d.feasible and d.case == "same_side"
    assert d.in_triangle == (False, False)
    assert np.sign(d.sign_rob) == np.sign(d.sign_tar) != 0
    assert d.others_margin < 0 < d.margin_after
    assert set(d.neighbours) == {0, 1}


def test_triangle_case_is_infeasible_fig_3_12():
    others = [FIG312_POS[2], FIG312_POS[3], FIG312_POS[4]]
    labels = ["robot 2", "robot 3", "robot 4"]
    d = reposition_feasible(C0, FIG312_POS[1], FIG312_TGT[1], others, labels=labels)
    assert not d.feasible and d.case == "triangle"
    # c_o is inside the triangle of robot 4 with robot 1's current and target positions
    nb = [labels[j] for j in d.neighbours]
    assert set(nb) == {"robot 2", "robot 4"}
    assert d.in_triangle[nb.index("robot 4")] and not d.in_triangle[nb.index("robot 2")]
    assert "robot 4" in d.reason
    assert np.sign(d.sign_rob) == np.sign(d.sign_tar)  # same region, as the thesis says
    # and the exact check agrees: after the move c_o would be outside the support polygon
    assert d.margin_before > 0 > d.margin_after


def test_both_on_split_line_is_feasible():
    # The mover sits (within tolerance) on the line x = 0 through its neighbours and stays
    # on it: its motion does not change the formation (Sec. 3.5).
    others = [[0, -1], [0, 1], [-1, 0]]
    d = reposition_feasible([-0.3, 0.0], [1e-10, 0.2], [0.0, 0.5], others)
    assert d.case == "on_line" and d.feasible


def test_different_sides_others_balance_alone_fig_3_6():
    others = [[-1, -1], [1, -1], [0, 1.2]]
    d = reposition_feasible(C0, [1.5, 0.8], [-1.2, 0.5], others)
    assert d.feasible and d.case == "others_alone"
    assert np.sign(d.sign_rob) != np.sign(d.sign_tar)
    assert d.others_margin > 0


def test_different_sides_others_cannot_balance_is_infeasible():
    others = [[-1, 1], [-1, -1], [-2, 0]]
    d = reposition_feasible(C0, [1, 0], [-1.5, 0.8], others, labels=["a", "b", "c"])
    assert not d.feasible and d.case == "different_sides"
    assert d.others_margin < 0
    assert "different sides" in d.reason and "a" in d.reason and "b" in d.reason
    assert d.to_dict(["a", "b", "c"])["neighbours"] in (["a", "b"], ["b", "a"])


def test_margin_required_of_others():
    others = [[-1, -1], [1, -1], [0, 1.2]]  # depth of c_o ~ 0.55
    depth = hull_margin(C0, others)
    d = reposition_feasible(C0, [1.5, 0.8], [-1.2, 0.5], others, margin=depth + 0.1)
    assert not d.feasible


def test_thesis_feasible_moves_keep_the_object_balanced_along_the_segment():
    """The Sec. 3.5 test is sufficient: a feasible straight move never tips the object."""
    rng = np.random.default_rng(7)
    checked = {"same_side": 0, "others_alone": 0, "interior": 0}
    for _ in range(400):
        others = rng.uniform(-2, 2, size=(int(rng.integers(2, 6)), 2))
        q = rng.uniform(-2, 2, size=2)
        qd = rng.uniform(-2, 2, size=2)
        if hull_margin(C0, np.vstack([others, q])) <= 0.0:
            continue  # not balanced at the start: outside the test's premise
        d = reposition_feasible(C0, q, qd, others)
        if not d.feasible:
            continue
        checked[d.case] = checked.get(d.case, 0) + 1
        for s in np.linspace(0.0, 1.0, 21):
            p = (1 - s) * q + s * qd
            assert support_margin(C0, np.vstack([others, p])) >= -1e-9, (others, q, qd, d)
    assert all(v > 5 for v in checked.values()), checked


def test_support_margin_matches_geometry_hull_margin():
    rng = np.random.default_rng(11)
    for _ in range(300):
        pts = rng.normal(size=(int(rng.integers(3, 9)), 2))
        c = rng.normal(size=2)
        assert support_margin(c, pts) == pytest.approx(hull_margin(c, pts), abs=1e-12)
    # degenerate (collinear, repeated) supports fall back to the exact routine
    line = [[0, 0], [1, 0], [2, 0], [2, 0]]
    assert support_margin([1, 1], line) == pytest.approx(hull_margin([1, 1], line))


def test_bad_input():
    with pytest.raises(InvalidInputError, match="at least 2"):
        reposition_feasible(C0, [1, 0], [2, 0], [[0, 1]])
    with pytest.raises(InvalidInputError, match="labels"):
        reposition_feasible(C0, [1, 0], [2, 0], [[0, 1], [0, -1]], labels=["a"])
    with pytest.raises(InvalidInputError, match="mover_target"):
        reposition_feasible(C0, [1, 0], [np.nan, 0], [[0, 1], [0, -1]])


# -- the queue of Sec. 3.6 -------------------------------------------------------------


def test_queue_round_robin_retries_deferred_robots():
    q = RepositionQueue([1, 3, 4])
    assert q.current() == 1
    q.defer(1, "triangle")
    assert q.current() == 3
    q.moved(3)
    assert q.current() == 4
    q.moved(4)
    assert q.current() == 1  # robot 1 retries after the formation changed
    q.moved(1)
    assert q.finished and q.current() is None
    assert q.executed == [3, 4, 1] and q.planned == (1, 3, 4)
    assert q.deferrals == [(1, "triangle")]


def test_queue_stuck_when_everyone_deferred_since_last_move():
    q = RepositionQueue([2, 5, 7])
    q.defer(2, "a")
    q.defer(5, "b")
    assert not q.stuck and q.current() == 7
    q.moved(7)  # a move resets: 2 and 5 may try again
    assert not q.stuck and q.current() == 2
    q.defer(2, "a")
    q.defer(5, "b")
    assert q.stuck and q.current() is None
    assert q.blocked() == {2: "a", 5: "b"}


def test_queue_bad_input():
    with pytest.raises(InvalidInputError, match="repeated"):
        RepositionQueue([1, 1, 2])
    with pytest.raises(InvalidInputError, match="robot numbers"):
        RepositionQueue([1, "2"])  # type: ignore[list-item]
    q = RepositionQueue([1, 2])
    with pytest.raises(InvalidInputError, match="not waiting"):
        q.moved(9)


def test_plan_order_fig_3_12_executes_3_4_1():
    ids = [1, 3, 4]
    cur = np.array([FIG312_POS[k] for k in ids])
    tgt = np.array([FIG312_TGT[k] for k in ids])
    plan = plan_order(C0, cur, tgt, [FIG312_POS[2]], robot_ids=ids)
    assert plan.success and plan.failure is None
    assert plan.planned == (1, 3, 4)
    assert plan.executed == (3, 4, 1)
    assert [r for r, _ in plan.deferrals] == [1]
    assert plan.decisions[0][1].case == "triangle"
    # a queue that starts with 3 needs no deferral at all
    plan = plan_order(C0, cur, tgt, [FIG312_POS[2]], robot_ids=ids, order=[3, 4, 1])
    assert plan.executed == (3, 4, 1) and not plan.deferrals


def test_plan_order_reports_a_stuck_queue():
    cur = np.array([[1.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]])
    tgt = np.array([[-1.5, 0.8], [-1.0, 1.0], [-1.0, -1.0]])
    plan = plan_order(C0, cur, tgt, [[-2.0, 0.0]])
    assert not plan.success
    assert plan.executed == (2, 3)
    assert "robot 1" in plan.failure and "different sides" in plan.failure
