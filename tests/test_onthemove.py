"""Reconfiguration on the move (mrs_convex.onthemove, issue 16)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mrs_convex as mc
from mrs_convex.balance import support_margin
from mrs_convex.onthemove import mover_load_bound, zmp_disc_rows

OBJ = mc.ConvexPolygon([[-2.0, -1.5], [2.0, -1.5], [2.6, 0.5], [0.0, 2.0], [-2.6, 0.5]])
GOAL = np.array([20.0, 0.0])
FAULT_T = 1.5


def _mission(mode: str) -> mc.MissionResult:
    # dt = 4 ms halves the steps of the package's 2 ms (the test stays well under 10 s);
    # the same mission at 2 ms: on the move 9.29 s, pause 14.57 s (mission time)
    return mc.run_mission(
        OBJ,
        [mc.Waypoint("I", [0, 0]), mc.Waypoint("II", GOAL)],
        n_robots=5,
        faults=[mc.Fault((1,), at_time=FAULT_T)],
        obstacles=[mc.Obstacle("A", [10.0, 3.5])],
        formation=mc.FormationParams(margin=0.25),
        reconfigure=mode,
        motion=mc.MotionParams(dt=0.004),
    )


@pytest.fixture(scope="module")
def missions() -> dict[str, mc.MissionResult]:
    return {mode: _mission(mode) for mode in ("on_the_move", "pause")}


def test_on_the_move_keeps_moving_to_the_goal(missions: dict[str, mc.MissionResult]) -> None:
    res = missions["on_the_move"]
    assert res.success, res.failure
    kinds = [s.kind for s in res.stages]
    assert kinds == ["formation", "transport", "transition", "transport"]
    assert "reconfiguration" not in kinds
    tr = res.stages_of("transition")[0].result
    assert tr.success and tr.trajectory.t[0] == pytest.approx(FAULT_T)
    # every survivor that moved, one at a time, in the order of the events
    moves = tr.moves
    assert moves and all(m["t_end"] is not None for m in moves)
    assert all(a["t_end"] <= b["t_start"] + 1e-9 for a, b in itertools.pairwise(moves))
    assert 1 not in tr.robot_ids and 1 in res.failed
    kinds_ev = [e.kind for e in res.events]
    for k in ("transition_start", "reposition_start", "transition_end"):
        assert k in kinds_ev
    # the object's speed never drops to zero between the fault and the goal
    cen, spd = [], []
    cen.append(tr.trajectory.centroid[:-1])
    spd.append(tr.speed)
    for st in res.stages:
        if st.kind == "transport" and st.t0 >= FAULT_T - 1e-9:
            cen.append(st.result.centroid[:-1])
            spd.append(st.result.speed[:-1])
    c, s = np.concatenate(cen), np.concatenate(spd)
    away = np.linalg.norm(c - GOAL, axis=1) > 0.05
    assert away.sum() > 1000
    assert float(s[away].min()) > 0.05
    # every margin non-negative at every step
    for name, arr in tr.margin_arrays().items():
        assert float(np.min(arr)) >= -1e-9, name
    assert res.violations(1e-6) == []
    assert float(np.min(tr.phi)) > 0.0 and float(np.max(tr.phi)) <= 1.0
    # the survivors end on the spots of Eq. 3.2 (relative to the object)
    rel = tr.final_robots - tr.final_polygon.centroid
    assert np.max(np.linalg.norm(rel - tr.spots, axis=1)) <= 0.01 + 1e-9
    # the log is JSON-able
    import json

    json.dumps(res.to_dict())


def test_pause_for_comparison(missions: dict[str, mc.MissionResult]) -> None:
    move, pause = missions["on_the_move"], missions["pause"]
    assert pause.success, pause.failure
    assert [s.kind for s in pause.stages].count("reconfiguration") == 1
    assert not pause.stages_of("transition")
    assert move.t_end <= 0.8 * pause.t_end, (move.t_end, pause.t_end)
    assert pause.params["reconfigure"] == "pause" and move.params["reconfigure"] == "on_the_move"


def test_load_bound_lp_matches_the_hand_computation() -> None:
    # carriers at (+-1, -1), one mover in a box about (0, 1) (y in [0.9, 1.1]):
    # z_y = n_m y_m - (1 - n_m) <= rho  =>  n_m <= (1 + rho) / (1 + 0.9)
    others = np.array([[1.0, -1.0], [-1.0, -1.0]])
    box = (np.array([-0.1, 0.9]), np.array([0.1, 1.1]))
    for rho in (0.0, 0.05):
        lam = mover_load_bound(others, [box], rho)
        assert lam == pytest.approx((1.0 + rho) / 1.9, abs=1e-7)


def test_load_bound_holds_for_every_static_load_distribution() -> None:
    rng = np.random.default_rng(7)
    others = rng.uniform(-2, 2, size=(5, 2))
    p0 = np.array([0.3, -0.4])
    box = (p0 - 0.1, p0 + 0.1)
    rho = 0.06
    lam = mover_load_bound(others, [box], rho)
    assert 0.0 < lam < 1.0
    n = rng.dirichlet(np.ones(6) * 0.5, size=200_000)
    p = rng.uniform(box[0], box[1], size=(200_000, 2))
    z = n[:, :5] @ others + n[:, 5:] * p
    ok = np.linalg.norm(z, axis=1) <= rho
    assert ok.sum() > 100
    assert float(n[ok, 5].max()) <= lam + 1e-9


def test_zmp_disc_rows_keep_the_disc_supported() -> None:
    rng = np.random.default_rng(3)
    others = np.array([[-1.5, -1.0], [1.5, -1.0], [1.8, 0.2]])  # c_o outside their hull
    radius = 0.1
    normals, offsets = zmp_disc_rows(others, radius, reach=6.0)
    assert normals.shape[0] > 0
    inside = 0
    for _ in range(3000):
        p = rng.uniform(-3, 3, size=2)
        if np.all(normals @ p >= offsets):
            inside += 1
            assert support_margin(np.zeros(2), np.vstack([others, p])) >= radius - 1e-9
    assert inside > 50


def test_on_the_move_needs_dynamics_and_a_known_mode() -> None:
    args = (OBJ, [[0, 0], [5, 0]])
    with pytest.raises(mc.InvalidInputError, match="dynamic"):
        mc.run_mission(*args, n_robots=4, reconfigure="on_the_move", dynamics=None)
    with pytest.raises(mc.InvalidInputError, match="reconfigure must be one of"):
        mc.run_mission(*args, n_robots=4, reconfigure="sometimes")


def test_on_the_move_holds_in_mujoco(missions: dict[str, mc.MissionResult]) -> None:
    pytest.importorskip("mujoco")
    from mrs_convex.physics import motion_record, replay

    res = missions["on_the_move"]
    rec = motion_record(res)
    kinds = [s.kind for s in rec.stages]
    # the last leg is left out when the transition ends at the goal (a one-row leg)
    assert kinds[:2] == ["transport", "transition"] and kinds[2:] in ([], ["transport"])
    # the failed robot is lowered from the fault on, the mover slides while it moves
    from mrs_convex.physics.record import LOWERED, SLIDE

    col = rec.robot_ids.index(1)
    assert np.all(rec.state[rec.t > FAULT_T + 1e-9, col] == LOWERED)
    assert np.any(rec.state == SLIDE)
    rep = replay(rec)
    assert rep.holds, rep.summary()
    assert not np.any(rep.fell)
    assert float(np.max(rep.slip)) < 0.01
    assert float(np.max(rep.tilt)) < 0.5


def test_scenario_and_campaign_carry_the_mode(tmp_path) -> None:
    from mrs_convex import campaign as cp
    from mrs_convex.scenario import Scenario, ScenarioError, load_scenario

    sc = load_scenario("examples/on_the_move.toml")
    assert sc.reconfigure == "on_the_move"
    assert Scenario.from_dict(sc.to_dict()).reconfigure == "on_the_move"
    doc = sc.to_dict()
    doc["mission"]["reconfigure"] = "later"
    with pytest.raises(ScenarioError, match="reconfigure"):
        Scenario.from_dict(doc)
    doc["mission"]["reconfigure"] = "on_the_move"
    doc["dynamics"] = {**doc["dynamics"], "enabled": False}
    with pytest.raises(ScenarioError, match="dynamics"):
        Scenario.from_dict(doc)
    # campaign: '-move' settings run the same missions with the mode written into them
    assert cp._setting("on-move") == (True, True) and cp._moves("on-move")
    assert not cp._moves("on") and cp._setting("off-kinematic") == (False, False)
    spec = cp.generate_mid_leg_mission(2026, 3)
    assert all("at_time" in f and "at_waypoint" not in f for f in spec["scenario"]["faults"])
    assert 1.0 <= spec["campaign"]["fault_time"] <= 3.0
    res = cp.run_campaign(
        2, 1, tmp_path, safety="on", reconfigure="both", workers=0,
        generator=_mode_generator, runner=_mode_runner, progress=False, plots=False,
    )  # fmt: skip
    seen = {(r["safety"], r["failure"]) for r in res.records}
    assert seen == {("on", "pause"), ("on-move", "on_the_move")}
    with pytest.raises(mc.InvalidInputError, match="dynamic"):
        cp.run_campaign(1, 1, tmp_path / "x", reconfigure="on_the_move", dynamics="off",
                        workers=0, progress=False, plots=False)  # fmt: skip


def _mode_generator(seed: int, index: int) -> dict:
    return {"scenario": {"kind": "mission"}, "campaign": {"n_robots": 4}}


def _mode_runner(spec: dict, safety: bool) -> dict:
    mode = spec["scenario"].get("mission", {}).get("reconfigure", "pause")
    return {"success": True, "failure": mode}


def test_transition_bad_input_names_the_argument() -> None:
    """transition() refuses unknown failed robots and mis-shaped robots / goal with the
    package's InvalidInputError (not a list.index ValueError or an IndexError)."""
    from mrs_convex.exceptions import InvalidInputError
    from mrs_convex.geometry import ConvexPolygon
    from mrs_convex.onthemove import transition
    from mrs_convex.params import DynamicsParams

    poly = ConvexPolygon([[-2, -1.5], [2, -1.5], [2, 1.5], [-2, 1.5]])
    q = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [0, 0.5]], float)
    ids = [1, 2, 3, 4, 5]
    cases = [
        ((q, ids, [9], [5, 0]), r"failed robots \[9\] are not among robot_ids"),
        ((q[:4], ids, [1], [5, 0]), "robot_ids has 5 entries for 4 robots"),
        ((q, ids, [1], [1, 2, 3]), r"goal must have shape \(2,\)"),
        ((q, ids, [0], [5, 0]), "failed must be a robot number"),
    ]
    for args, match in cases:
        with pytest.raises(InvalidInputError, match=match):
            transition(poly, *args, dynamics=DynamicsParams())
    with pytest.raises(InvalidInputError, match="then must be a sequence of"):
        transition(poly, q, ids, [1], [5, 0], then=np.array([9.0, 0.0]), dynamics=DynamicsParams())
    with pytest.raises(InvalidInputError, match=r"then\[1\] must have shape"):
        transition(poly, q, ids, [1], [5, 0], then=[[9, 0], [1, 2, 3]], dynamics=DynamicsParams())


def test_braking_rows_on_the_scaled_mover_block_are_kept() -> None:
    """A row on (v, u / kappa) has block norms up to 1 and kappa: its h can fall by (1 + kappa)
    step-and-braking paths, so the braking rows must keep it up to that (a fixed factor 2
    pruned rows that the mover then broke: campaign seed 2026 mid-leg mission 60)."""
    from mrs_convex.barriers import Braking, BrakingBarrier
    from mrs_convex.onthemove import _Linear

    kappa, a_b, dt = 3.0, 0.7, 0.004
    v_prev = np.array([[0.0, 0.0], [0.5, 0.0]])  # the object at rest, u / kappa = 0.5 m/s
    model = Braking(v_prev, a_b, dt * 1.2, dt, 14.0)
    g = np.array([[-1.0, 0.0]])  # the mover heads at the carrier
    h = np.array([2.5 * model.h_cap])  # above 2 h_cap, below kappa h_cap
    row = _Linear(h, np.hstack([np.zeros_like(g), kappa * g]), ["mover clear of carrier 0"])
    assert row.box_factor >= kappa
    rows = BrakingBarrier(row, model).qp_rows(4, 0.0, 0.0)
    assert rows.count == 1
    # the relative braking path kappa |u/kappa|^2 / (2 a_b) exceeds h: the row must bind
    # at the current command (x = v_prev) and reject it
    x = v_prev.ravel()
    assert float(rows.A[0] @ x) < float(rows.b[0])


def test_brake_room_is_the_straight_path_to_first_contact() -> None:
    from mrs_convex.onthemove import brake_path, brake_room

    pts = np.array([[0.0, 0.0], [0.0, 1.0]])
    obs = np.array([[2.0, 0.1], [5.0, 1.0], [-3.0, 0.0]])
    room = brake_room(pts, obs, np.array([1.0, 0.0]), 0.3)
    assert room is not None
    # point 0 meets obstacle 0 where |(x, 0) - (2, 0.1)| = 0.3
    assert room[1:] == (0, 0)
    assert room[0] == pytest.approx(2.0 - np.sqrt(0.3**2 - 0.1**2))
    assert brake_room(pts, obs, np.array([0.0, -1.0]), 0.3) is None  # nothing below
    assert brake_room(pts, np.array([[0.1, 0.0]]), np.zeros(2), 0.3)[0] == 0.0  # inside
    assert brake_path(2.0, 1.0, 0.01) == pytest.approx(0.02 + 2.0)


@pytest.mark.parametrize("index", [59, 60])
def test_campaign_collisions_on_the_move_are_gone(index: int) -> None:
    """Campaign seed 2026, mid-leg, missions 59 and 60 collided on the move on main
    (robot 9 with obstacle A at 0.2997 m: a move started at a lower braking rate than the
    fault's state allowed; robots 1 and 2 at 0.2995 m: the rates changed inside a move and
    the mover's rows were pruned): every margin of the transition is now >= 0 and no step
    is over a limit."""
    from mrs_convex import campaign as cp
    from mrs_convex.scenario import Scenario, run_scenario

    spec = cp.generate_mid_leg_mission(2026, index)
    spec["scenario"].setdefault("mission", {})["reconfigure"] = "on_the_move"
    res = run_scenario(Scenario.from_dict(spec["scenario"]), safety=True, dynamics=True).result
    m = cp.mission_metrics(res)
    assert m["collision_steps"] == 0 and m["outside_steps"] == 0
    assert m["friction_steps"] == m["drive_steps"] == m["zmp_steps"] == 0
    assert m["min_clearance"] >= -1e-9
    for st in res.stages_of("transition"):
        for name, arr in st.result.margin_arrays().items():
            assert float(np.min(arr)) >= -1e-9, name


def _campaign_on_move(index: int) -> mc.MissionResult:
    from mrs_convex import campaign as cp
    from mrs_convex.scenario import Scenario, run_scenario

    spec = cp.generate_mid_leg_mission(2026, index)
    spec["scenario"].setdefault("mission", {})["reconfigure"] = "on_the_move"
    return run_scenario(Scenario.from_dict(spec["scenario"]), safety=True, dynamics=True).result


def _no_violation(res: mc.MissionResult) -> None:
    from mrs_convex import campaign as cp

    m = cp.mission_metrics(res)
    assert m["collision_steps"] == m["outside_steps"] == m["balance_loss_steps"] == 0
    assert m["friction_steps"] == m["drive_steps"] == m["zmp_steps"] == 0
    for st in res.stages_of("transition"):
        for name, arr in st.result.margin_arrays().items():
            assert float(np.min(arr)) >= -1e-9, name


def test_a_stalled_transition_pauses_and_the_mission_succeeds() -> None:
    """Campaign seed 2026, mid-leg, mission 22: the object goes on past II toward III
    while robot 2 (held twice: its load box could not be renewed) never reaches its spot.
    The transition stalls (kind 'trapped'), the object brakes to rest and the survivors
    finish under the still object. (Mission 45, the IAPF local minimum of a mover that
    stalled at rest at II before, now goes on past II and finishes at rest at III.)"""
    from mrs_convex.onthemove import STALL_TIME

    res = _campaign_on_move(22)
    assert res.success, res.failure
    kinds = [s.kind for s in res.stages]
    i = kinds.index("transition")
    assert "reconfiguration" in kinds[i + 1 :]
    tr = res.stages[i].result
    assert tr.failure_record.kind == "trapped"
    assert tr.t[-1] - tr.t[0] < 25.0 and STALL_TIME <= tr.t[-1] - tr.t[0]
    ev = [e for e in res.events if e.kind == "pause_fallback"]
    assert ev and "stalled" in ev[-1].detail["reason"]
    _no_violation(res)


def test_a_spot_pinned_at_the_waypoint_is_reached_past_it() -> None:
    """Campaign seed 2026, mid-leg, mission 4: failed robot 2 lies under the object at II,
    0.23 m (< rho = 0.3 m) from robot 3's Eq. 3.2 spot. When the object waited at II for
    the transition, the mover's clearance row pinned robot 3 7 cm short of its spot and
    the transition stalled (then paused). The object now goes on past II (the failed
    robot is left behind) and the whole reconfiguration runs on the move."""
    res = _campaign_on_move(4)
    assert res.success, res.failure
    assert not [e for e in res.events if e.kind in ("pause_fallback", "finish_at_rest")]
    tr = res.stages_of("transition")[0].result
    assert tr.success, tr.failure
    assert tr.waypoints_passed == 1
    assert 3 in [m["robot"] for m in tr.moves if m["reached"]]
    _no_violation(res)


def test_a_held_mover_stops_hands_off_and_requeues() -> None:
    """Campaign seed 2026, mid-leg, mission 3: robot 4's load box cannot be renewed at its
    move's rates (held). On main its nominal stayed the IAPF's, it slid along the box face
    above a_b dt and never handed off: the transition stalled. A held mover's nominal
    relative velocity is now zero: it stops, carries, re-queues and the transition goes
    on (on the move, or at rest at the last waypoint: never a stall)."""
    res = _campaign_on_move(3)
    assert res.success, res.failure
    assert not [e for e in res.events if e.kind == "pause_fallback"]
    tr = res.stages_of("transition")[0].result
    assert tr.success or tr.failure_record.kind == "at_goal", tr.failure
    held = [e for e in tr.events if e.kind == "deferred" and "held" in e.detail.get("reason", "")]
    assert held
    moved = [e.robot for e in tr.events if e.kind == "reposition_start"]
    assert any(moved.count(k) >= 2 for k in {e.robot for e in held})  # it started afresh
    _no_violation(res)


def test_the_object_steers_the_mover_clear_of_world_fixed_obstacles() -> None:
    """Campaign seed 2026, mid-leg, mission 68: the object's nominal (Eq. 4.1-4.3) repelled
    only the carriers, so it pressed robot 7 (the mover) against the clearance row of
    environment obstacle 0 and both stopped (on main the transition stalled, paused and
    the next leg's plan failed). The nominal now repels the mover too: the transition ends
    on the move."""
    res = _campaign_on_move(68)
    assert not [e for e in res.events if e.kind == "pause_fallback"]
    tr = res.stages_of("transition")[0].result
    assert tr.success, tr.failure
    assert 7 in [mv["robot"] for mv in tr.moves if mv["reached"]]
    assert res.success, res.failure
    _no_violation(res)


def test_a_stuck_queue_pauses_and_the_mission_succeeds() -> None:
    """Campaign seed 2026, mid-leg, mission 63: with the yaw bound (mrs_convex.carry) every
    waiting survivor would carry almost all the load (phi < PHI_MIN), so the transition's
    queue is stuck (it failed the mission with kind 'queue_stuck'). The object now brakes
    to rest and the survivors finish under the still object, as for a stall."""
    from mrs_convex import campaign as cp
    from mrs_convex.scenario import Scenario, run_scenario

    spec = cp.generate_mid_leg_mission(2026, 63)
    spec["scenario"].setdefault("mission", {})["reconfigure"] = "on_the_move"
    res = run_scenario(Scenario.from_dict(spec["scenario"]), safety=True, dynamics=True).result
    assert res.success, res.failure
    kinds = [s.kind for s in res.stages]
    i = kinds.index("transition")
    assert res.stages[i].result.failure_record.kind == "queue_stuck"
    assert "reconfiguration" in kinds[i + 1 :]
    ev = [e for e in res.events if e.kind == "pause_fallback"]
    assert ev and "could not go on" in ev[-1].detail["reason"]
    # the braking leg reaches II: the leg is not run once more (II reported once)
    assert [e.kind for e in res.events].count("goal_reached") == len(res.waypoints) - 1
    m = cp.mission_metrics(res)
    assert m["collision_steps"] == m["outside_steps"] == m["balance_loss_steps"] == 0
    assert m["friction_steps"] == m["drive_steps"] == m["zmp_steps"] == 0


def test_the_transition_goes_on_past_a_waypoint_and_finishes_at_rest_at_the_last() -> None:
    """The fault 1.5 s before waypoint II: the object stops at II (as a leg does), heads
    on to III while the survivors keep repositioning (no leg to II after the fault), and
    at rest at III with a survivor still to move, the rest is done under the still
    object (event ``finish_at_rest``). Mission time 9.01 s against the pause's 10.36 s."""

    def run(mode: str) -> mc.MissionResult:
        return mc.run_mission(
            OBJ,
            [mc.Waypoint("I", [0, 0]), mc.Waypoint("II", [4, 0]), mc.Waypoint("III", [4, -1])],
            n_robots=5,
            faults=[mc.Fault((1,), at_time=FAULT_T)],
            formation=mc.FormationParams(margin=0.25),
            reconfigure=mode,
            motion=mc.MotionParams(dt=0.004),
        )

    move, pause = run("on_the_move"), run("pause")
    assert move.success and pause.success, (move.failure, pause.failure)
    st = move.stages_of("transition")[0]
    tr = st.result
    assert tr.waypoints_passed == 1
    at_ii = [e for e in tr.events if e.kind == "goal_reached"]
    assert len(at_ii) == 1 and np.allclose(at_ii[0].detail["goal"], [4, 0])
    k = int(np.searchsorted(tr.t, at_ii[0].t))
    assert np.linalg.norm(tr.centroid[k] - [4, 0]) <= 0.01 and tr.speed[k] <= 0.05
    assert np.allclose(tr.goal[k + 2], [4, -1]) and np.allclose(tr.goal[0], [4, 0])
    labelled = [e for e in move.events if e.kind == "goal_reached" and st.t0 <= e.t < st.t1]
    assert [e.detail["waypoint"] for e in labelled] == ["II"]
    assert tr.failure_record.kind == "at_goal"
    assert np.linalg.norm(tr.final_polygon.centroid - [4, -1]) <= 0.01
    after = [s for s in move.stages if s.t0 >= st.t1 - 1e-9 and s is not st]
    still = [s for s in after if s.kind == "reconfiguration"]
    assert len(still) == 1 and still[0].leg == 2  # at rest at III: on leg II -> III
    # the animation marks no temporary target at II (a waypoint on the way, not one)
    from mrs_convex.plotting import _frame_state

    assert _frame_state(tr, ("transport", 0), 0.1)[3] is None
    assert [e.kind for e in move.events].count("finish_at_rest") == 1
    assert "pause_fallback" not in [e.kind for e in move.events]
    # no transport leg to II after the fault: the transition's object went there
    assert not [s for s in move.stages if s.kind == "transport" and s.t0 >= FAULT_T and s.leg == 1]
    assert move.violations(1e-6) == []
    assert move.t_end <= 0.9 * pause.t_end, (move.t_end, pause.t_end)


def test_under_the_still_object_spots_keep_off_an_obstacle_beside_it() -> None:
    """After a transition (stalled, or at rest at its last waypoint) the survivors
    reposition under the still object. Obstacle A lies outside the object, 0.15 m from its
    edge and 0.25 m (< rho_c = 0.3 m) from the corner spot Eq. 3.2 gives: keeping d_r only
    from the points under the object leaves that spot infeasible (the failure of campaign
    seed 2026 mid-leg missions 20, 64, 99 on an earlier main); the stage now solves Eq. 3.2
    once more keeping d_r from A too."""
    from functools import partial

    from mrs_convex.exceptions import InfeasibleError
    from mrs_convex.mission import _MissionRun, _Team
    from mrs_convex.reposition import reconfigure

    poly = mc.ConvexPolygon([[-2, -1.5], [2, -1.5], [2, 1.5], [-2, 1.5]])
    q = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    obstacle = mc.Obstacle("A", [2.15, 1.4])
    stage = partial(reconfigure, iapf=mc.IAPFParams())
    with pytest.raises(InfeasibleError, match="from obstacle 'A'"):
        stage(poly, q, [], [obstacle], robot_ids=[1, 2, 3, 4])  # the thesis's keep-off
    run = _MissionRun(
        team=_Team(q=q.copy(), ids=[1, 2, 3, 4], polygon=poly),
        waypoints=(),
        obstacles=(obstacle,),
        faults=(),
        stages=[],
        events=[],
        notify=lambda _msg: None,
        reconfigure=stage,
        transport=None,  # type: ignore[arg-type]
        robot_radius=0.1,
        max_time=None,
    )
    assert run._reposition_still([1, 2, 3, 4], 1, "t = 0 s") is None
    res = run.stages[-1].result
    assert res.success
    spots = np.array(list(res.targets.values()))
    assert float(np.linalg.norm(spots - obstacle.position, axis=1).min()) >= 0.3
    assert np.allclose(run.team.q, spots, atol=mc.MotionParams().goal_tol + 1e-9)


def test_the_transition_does_not_head_to_a_blocked_waypoint() -> None:
    """Obstacle A 0.1 m from robot 2's new spot at III: at II the object does not go on
    to III on the move (a spot there lies within the clearance); the robots left finish
    under the still object at II and the mission's blocked-goal rule re-forms for III."""
    spots = np.array([[2.06055402, -0.40522697]])  # robot 2's spot (the run without A)
    obstacle = mc.Obstacle("A", np.array([4.0, -4.0]) + spots[0] + [0.0, 0.1])
    res = mc.run_mission(
        OBJ,
        [mc.Waypoint("I", [0, 0]), mc.Waypoint("II", [4, 0]), mc.Waypoint("III", [4, -4])],
        n_robots=5,
        faults=[mc.Fault((1,), at_time=FAULT_T)],
        formation=mc.FormationParams(margin=0.25),
        obstacles=[obstacle],
        reconfigure="on_the_move",
        motion=mc.MotionParams(dt=0.004),
    )
    assert res.success, res.failure
    tr = res.stages_of("transition")[0].result
    assert np.allclose(tr.spots[0], spots[0], atol=1e-6)
    assert tr.waypoints_passed == 0 and tr.failure_record.kind == "at_goal"
    assert np.linalg.norm(tr.final_polygon.centroid - [4, 0]) <= 0.01
    kinds = [e.kind for e in res.events]
    assert kinds.index("finish_at_rest") < kinds.index("goal_blocked")
    assert res.violations(1e-6) == []
