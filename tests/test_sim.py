"""The simulation kernel itself: mrs_convex.sim (loop, escape policy, monitors, trajectory)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mrs_convex.campaign import failure_class
from mrs_convex.events import Event, Failure
from mrs_convex.exceptions import InvalidInputError
from mrs_convex.geometry import ConvexPolygon, Obstacle
from mrs_convex.params import IAPFParams, MotionParams, SafetyParams
from mrs_convex.reposition import MoverController, reconfigure
from mrs_convex.safety import SafetyFilter
from mrs_convex.sim import (
    SAFETY_STATUSES,
    Balance,
    Boundary,
    Clearance,
    Command,
    EscapePolicy,
    MoverState,
    State,
    simulate,
    step_limit,
)

P = IAPFParams()
SQUARE = ConvexPolygon([[-2, -2], [2, -2], [2, 2], [-2, 2]])
A = np.array([[1.0, 0.0]])  # one obstacle, labelled "A"


class ConstantVelocity:
    """A controller in a few lines: always the same desired velocity."""

    robot = 1
    robot_ids = (1,)

    def __init__(self, v: list[float]) -> None:
        self.v = np.array(v, dtype=float)

    def point(self, state: State) -> np.ndarray:
        return state.positions[0]

    def command(self, state: State, goal: np.ndarray) -> Command:
        return Command(self.v, self.v, {"drive": self.v})

    def filter(self, safety: SafetyFilter, state: State, nominal: np.ndarray):
        return safety.filter_mover(state.positions[0], nominal, SQUARE, A)

    def reached_event(self, t: float, state: State, error: float, escapes: int) -> Event:
        return Event("reached", 1, t, detail={"error": error})

    def failure_message(self, kind, state, escapes, reason) -> str:
        return f"{kind} at {state.positions[0].tolist()}"


def run_cv(v, *, safety=None, fatal=True, t_stop=3.0, dt=0.01, goal=(1.8, 0.0)):
    motion = MotionParams(dt=dt, max_time=10.0)
    monitors = (
        Clearance(A, ["A"], [0], [1], P.rho_c, fatal=fatal),
        Boundary(SQUARE, [0], [1]),
        Balance([[-1.5, 1.5], [-1.5, -1.5], [1.5, 1.5], [1.5, -1.5]], [0], [1]),
    )
    filt = None if safety is None else SafetyFilter(safety, P, dt)
    return simulate(
        ConstantVelocity(v),
        MoverState(np.array([[-1.0, 0.0]]), 0, SQUARE.centroid),
        motion,
        np.array(goal),
        safety=filt,
        monitors=monitors,
        t_stop=t_stop,
    )


def test_constant_velocity_through_the_filter_has_every_field() -> None:
    traj = run_cv([1.0, 0.0], safety=SafetyParams())
    T = traj.steps
    assert traj.status == "stopped" and traj.failure is None and not traj.success
    assert T == 301 and traj.t[-1] == pytest.approx(3.0)
    # every per-step array, one row per step
    shapes = {
        "t": (T,),
        "positions": (T, 1, 2),
        "centroid": (T, 2),
        "heading": (T,),
        "goal": (T, 2),
        "nominal": (T, 2),
        "command": (T, 2),
        "total": (T, 2),
        "magnitude": (T,),
        "safety_changed": (T,),
        "safety_correction": (T,),
        "safety_qp_time": (T,),
        "safety_status": (T,),
        "forces.drive": (T, 2),
        "values.clearance": (T,),
        "values.boundary": (T,),
        "values.balance": (T,),
    }
    arrays = traj.arrays()
    assert {k: np.shape(v) for k, v in arrays.items()} == shapes
    # the filter stops the robot on the clearance barrier: no violation, the obstacle held
    assert traj.min_margin("clearance") >= -1e-9
    assert traj.violations(1e-9) == []
    assert np.any(traj.safety_changed) and set(traj.safety_status) <= set(SAFETY_STATUSES)
    assert traj.safety_status[-1] == "off"  # the ending row is not filtered
    np.testing.assert_array_equal(traj.command[-1], [0.0, 0.0])
    assert traj.positions[-1, 0, 0] < 1.0 - P.rho_c + 1e-6
    # the robot moved as the filter said: Euler on the filtered command
    np.testing.assert_allclose(
        traj.positions[1:, 0], traj.positions[:-1, 0] + 0.01 * traj.command[:-1], atol=1e-12
    )
    d = traj.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["status"] == "stopped" and d["filtered"] is True
    assert set(d["arrays"]) == set(shapes) and len(d["arrays"]["t"]) == T


def test_without_the_filter_the_clearance_monitor_fails_the_run_as_a_record() -> None:
    traj = run_cv([1.0, 0.0])
    f = traj.failure
    assert traj.status == "failed" and isinstance(f, Failure)
    assert (f.kind, f.robot, f.obstacles) == ("collision", 1, ("A",))
    # it fails at the first step inside rho_c: (2 - rho_c) / 1 m/s after the start
    t_hit = (2.0 - P.rho_c) / 1.0
    assert t_hit <= f.t <= t_hit + 0.011
    assert "collided with A" in f.message
    assert traj.events[-1].kind == "failure" and traj.events[-1].by == ("A",)
    assert traj.events[-1].detail["kind"] == "collision"
    np.testing.assert_array_equal(traj.command[-1], [0.0, 0.0])


def test_a_monitor_gives_a_violation_record() -> None:
    # non-fatal clearance: the robot drives through A; one episode, worst at the centre
    traj = run_cv([1.0, 0.0], fatal=False, t_stop=3.0, goal=(5.0, 0.0))
    assert traj.status == "stopped"
    (v,) = traj.violations(1e-9)
    assert (v.monitor, v.robot, v.obstacles) == ("clearance", 1, ("A",))
    assert v.worst == pytest.approx(-P.rho_c, abs=0.006)  # through the centre of A
    assert v.t_worst == pytest.approx(2.0, abs=0.011)
    width = 2 * P.rho_c / 1.0  # inside rho_c for 2 rho_c at 1 m/s
    assert v.t_end - v.t_start == pytest.approx(width, abs=0.021)
    assert v.steps == pytest.approx(width / 0.01, abs=2)
    assert traj.min_margin("clearance") == pytest.approx(v.worst)
    with pytest.raises(InvalidInputError, match="no monitor 'friction'"):
        traj.min_margin("friction")


def test_boundary_and_balance_monitors_name_their_failure() -> None:
    out = run_cv([0.0, 1.0], goal=(-1.0, 5.0))  # straight up, out through the top edge
    assert out.failure.kind == "left_object" and out.failure.robot == 1
    assert out.values["boundary"][-1] < -1e-9 <= out.values["boundary"][-2]
    # supports (1, +-1) and the mover hold c_o = (0, 0) while the mover is left of it
    bal = Balance([[1.0, 1.0], [1.0, -1.0]], [0], [1])
    traj = simulate(
        ConstantVelocity([1.0, 0.0]),
        MoverState(np.array([[-1.0, 0.0]]), 0, SQUARE.centroid),
        MotionParams(dt=0.01),
        np.array([5.0, 0.0]),
        monitors=(bal,),
    )
    assert traj.failure.kind == "tipped" and 1.0 <= traj.failure.t <= 1.011
    assert "tipped" in traj.failure.message and traj.failure.robot == 1
    assert traj.values["balance"][0] > 0 > traj.values["balance"][-1]


def test_step_limit_is_one_rule() -> None:
    m = MotionParams(dt=0.002, max_time=0.05)
    assert step_limit(m) == 25
    traj = simulate(
        ConstantVelocity([0.0, 0.0]),
        MoverState(np.array([[-1.0, 0.0]]), 0, SQUARE.centroid),
        m,
        np.array([1.0, 1.0]),
    )
    assert traj.steps == 26 and traj.failure.kind == "time_limit"
    assert traj.failure.t == pytest.approx(0.05)


# -- the escape policy on a crafted trap ------------------------------------------------------
SQ6 = ConvexPolygon([[0, 0], [6, 0], [6, 6], [0, 6]])
C = Obstacle("C", [3.0, 3.0])  # right on the line from (1, 3) to the target (5, 3)


def trap_run(max_escapes: int, escape: str = "thesis"):
    q = np.array([[1.0, 3.0], [1.5, 5.0], [4.5, 5.0], [3.0, 0.8]])
    obs = np.vstack([C.position, q[1:]])
    labels = ["C", "robot 2", "robot 3", "robot 4"]
    motion = MotionParams(max_escapes=max_escapes, escape=escape)
    target = np.array([5.0, 3.0])
    ctrl = MoverController(1, 0, (1, 2, 3, 4), target, SQ6, obs, labels, q[1:], P, motion)
    return simulate(
        ctrl,
        MoverState(q, 0, SQ6.centroid),
        motion,
        target,
        monitors=(Clearance(obs, labels, [0], (1, 2, 3, 4), P.rho_c),),
        escape=EscapePolicy(ctrl, target, motion, stall="progress"),
    )


def test_escape_policy_events_on_a_trap() -> None:
    traj = trap_run(max_escapes=10)
    assert traj.success, traj.failure
    kinds = [e.kind for e in traj.events]
    assert kinds == ["local_minimum", "temporary_target", "escaped", "reached"]
    lm, tt_ev, esc, _ = traj.events
    assert lm.by == ("C",) and tt_ev.by == ("C",) and esc.by == ("C",)
    assert lm.detail["condition"] == "force" and lm.detail["force"] < MotionParams().force_tol
    (tt,) = traj.temporary_targets
    assert tt.t == lm.t and tt.obstacle == "C" and tt.involved == ("C",)
    assert tt.rule == "thesis" and tt.reached_t == esc.t
    # P1 / P2 of Eq. 3.12: C +- rho_o (0, 1)
    assert min(np.linalg.norm(tt.target - [3.0, 3.0 + s * P.rho_o]) for s in (1, -1)) < 1e-9
    # the new goal acts from the next row; the real goal is back from the escape on
    k = int(np.searchsorted(traj.t, lm.t))
    np.testing.assert_allclose(traj.goal[k], [5.0, 3.0])
    np.testing.assert_allclose(traj.goal[k + 1], tt.target)
    k_esc = int(np.searchsorted(traj.t, esc.t))
    np.testing.assert_allclose(traj.goal[k_esc], [5.0, 3.0])
    assert traj.magnitude[k + 1] > 20 * traj.magnitude[k]


def test_escape_budget_spent_is_a_trapped_failure_naming_the_obstacle() -> None:
    traj = trap_run(max_escapes=0)
    assert traj.status == "failed"
    assert (traj.failure.kind, traj.failure.obstacles, traj.failure.robot) == ("trapped", ("C",), 1)
    assert [e.kind for e in traj.events] == ["local_minimum", "failure"]
    assert traj.temporary_targets == []


def test_planned_escape_plans_when_the_budget_is_spent() -> None:
    """max_escapes = 0: the thesis rule may take no target; "planned" calls the planner."""
    traj = trap_run(max_escapes=0, escape="planned")
    assert traj.success, traj.failure
    kinds = [e.kind for e in traj.events]
    assert kinds[:2] == ["local_minimum", "plan"] and kinds[-2:] == ["escaped", "reached"]
    plan = traj.events[1]
    assert plan.by == ("C",) and plan.detail["why"] == "escape budget spent"
    wps = np.array(plan.detail["waypoints"])
    np.testing.assert_allclose(wps[-1], [5.0, 3.0])
    # every waypoint but the goal was a temporary target, in order, each reached
    tts = traj.temporary_targets
    assert [tt.rule for tt in tts] == ["planned"] * (len(wps) - 1)
    np.testing.assert_allclose([tt.target for tt in tts], wps[:-1])
    assert all(tt.reached_t is not None for tt in tts)
    # the path keeps rho_c from C (the monitor would have failed the run otherwise)
    assert np.min(np.linalg.norm(traj.positions[:, 0] - C.position, axis=1)) > P.rho_c


# -- the stage records built on the kernel ---------------------------------------------------
def test_repositioning_log_has_every_robot_every_step_and_its_parameters() -> None:
    start = np.array([[1.0, 3.0], [1.5, 5.0], [4.5, 5.0], [3.0, 0.8]])
    spots = np.array([[5.0, 3.0], [1.5, 5.0], [4.5, 5.0]])
    r = reconfigure(SQ6, start, [4], [C], targets=spots)
    assert r.success and r.executed_order == tuple(r.moves) and r.status == "reached"
    mv = r.moves[1]
    assert mv.positions.shape == (mv.times.size, 4, 2) and mv.robot_ids == (1, 2, 3, 4)
    np.testing.assert_array_equal(mv.positions[:, 0], mv.path)
    np.testing.assert_array_equal(mv.positions[:, 1:], np.repeat(start[None, 1:], mv.times.size, 0))
    d = r.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["obstacles"] == [{"label": "C", "position": [3.0, 3.0], "radius": 0.1}]
    assert d["params"]["motion"]["dt"] == MotionParams().dt
    assert d["params"]["iapf"]["rho_c"] == P.rho_c
    assert np.shape(d["moves"]["1"]["positions"]) == (mv.times.size, 4, 2)
    esc = r.events_of("escaped", 1)[0]
    assert esc.by == ("C",)


def test_campaign_classifies_failures_by_kind() -> None:
    rec = {"failure": "transport I -> II failed: trapped: ...", "failure_kind": "trapped"}
    rec["failure_stage"] = "transport I -> II"
    assert failure_class(rec) == "transport: trapped"
    assert failure_class({"failure": "x", "failure_kind": "goal_missed"}) == "mission: goal_missed"
    # older records without a kind fall back to the text rule
    assert failure_class({"failure": "transport II -> III failed: trapped: after 3"}) == (
        "transport II -> III failed: trapped"
    )
    with pytest.raises(InvalidInputError, match="unknown failure kind"):
        Failure("oops", 0.0, None)


def test_bench_sim_rows_split_a_step_into_phases() -> None:
    from mrs_convex import bench
    from mrs_convex.sim.loop import PHASES

    report = bench.run("sim", sizes=[4], obstacles=[3], instances=1, quick=True)
    rows = report["rows"]
    assert {(r["stage"], r["filter"]) for r in rows} == {
        (s, f) for s in ("transport", "reposition") for f in (True, False)
    }
    for r in rows:
        assert (r["n"], r["m"]) == (4, 3) and r["steps"] > 1
        assert set(r["phases"]) == set(PHASES)
        # the phases account for the step (the rest is the loop's own bookkeeping)
        assert sum(r["phases"].values()) <= r["time"]["max"] * 1.05
        assert r["rtf"] == pytest.approx(MotionParams().dt / r["time"]["median"])
    table = bench.format_table(report)
    assert "transport" in table and "RTF" in table


def test_balance_monitor_equals_support_margin_exactly() -> None:
    from mrs_convex.balance import support_margin

    rng = np.random.default_rng(7)
    for _ in range(60):
        supports = rng.uniform(-2, 2, size=(int(rng.integers(2, 9)), 2))
        c = rng.uniform(-1, 1, size=2)
        mon = Balance(supports, [0], [1])
        for q in rng.uniform(-4, 4, size=(20, 2)):
            assert mon.measure(q[None], c) == support_margin(c, np.vstack([supports, q]))


class AccelerationLimited:
    """A state source with velocity state: the robot's velocity tracks the command with
    |dv/dt| <= a_max (the hook later issues fill with a physics engine)."""

    def __init__(self, q0: np.ndarray, a_max: float) -> None:
        self.q = np.array(q0, dtype=float)
        self.v = np.zeros(2)
        self.a_max = a_max

    def state(self) -> State:
        return State(self.q[None, :].copy(), SQUARE.centroid)

    def advance(self, command: np.ndarray, dt: float) -> None:
        dv = command - self.v
        n = float(np.linalg.norm(dv))
        if n > self.a_max * dt:
            dv *= self.a_max * dt / n
        self.v = self.v + dv
        self.q = self.q + self.v * dt


def test_a_state_source_with_velocity_state_plugs_into_the_loop() -> None:
    src = AccelerationLimited(np.array([-1.0, 0.0]), a_max=2.0)
    traj = simulate(
        ConstantVelocity([1.0, 0.0]),
        src,
        MotionParams(dt=0.01),
        np.array([0.0, 0.0]),
        t_stop=3.0,
    )
    assert traj.status == "reached"  # the commanded velocity is reached after 0.5 s
    x = traj.positions[:, 0, 0]
    # accelerating at 2 m/s^2 for 0.5 s covers 0.25 m, then 1 m/s: 1 m takes 1.25 s
    assert traj.t[-1] == pytest.approx(1.25, abs=0.02)
    assert np.all(np.diff(x) > 0) and np.diff(x)[0] == pytest.approx(0.02 * 0.01)


def test_stage_results_list_their_monitors_violations() -> None:
    start = np.array([[1.0, 3.0], [1.5, 5.0], [4.5, 5.0], [3.0, 0.8]])
    spots = np.array([[5.0, 3.0], [1.5, 5.0], [4.5, 5.0]])
    r = reconfigure(SQ6, start, [4], [C], targets=spots, iapf=P.replace(k_rep_o=0.0))
    assert not r.success and r.failure_record.kind == "collision"
    (v,) = r.violations()
    assert (v.monitor, v.robot, v.obstacles, v.steps) == ("clearance", 1, ("C",), 1)
    assert v.t_start == r.failure_record.t and v.worst < 0
    assert v.worst == pytest.approx(r.min_clearance - P.rho_c)
    ok = reconfigure(SQ6, start, [4], [C], targets=spots)
    assert ok.success and ok.violations() == []
