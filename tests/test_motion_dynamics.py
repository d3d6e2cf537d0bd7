"""The dynamic motion model of the kernel (issue 12): velocity state, limits, rest to rest.

Every check is against the physical limits computed by hand from DynamicsParams
(mu g = 4.905 m/s^2, eta mu g = 3.679 m/s^2, drive 3 m/s^2, the ZMP c_o - (h/g) a inside
the support hull), not against values read from a run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrs_convex.geometry import ConvexPolygon
from mrs_convex.params import DynamicsParams, MotionParams, SafetyParams
from mrs_convex.scenario import load_scenario, run_scenario
from mrs_convex.sim.dynamics import MotionModel, limit_steps
from mrs_convex.transport import transport

DYN = DynamicsParams()
DT = MotionParams().dt
MU_G = DYN.mu * DYN.gravity
POLY = ConvexPolygon([[-1.0, -0.8], [1.2, -0.8], [1.0, 1.0], [-1.0, 0.9]])
Q = np.array([[-0.6, -0.5], [0.7, -0.5], [0.6, 0.6], [-0.6, 0.6]])
TOL = 1e-6


def accelerations(traj) -> np.ndarray:
    """|a_k| = |command[k] - command[k-1]| / dt with command[-1] = 0 (rest)."""
    cmd = np.asarray(traj.command, dtype=float)
    prev = np.vstack([np.zeros((1, cmd.shape[1])), cmd[:-1]])
    return np.linalg.norm(cmd - prev, axis=1) / DT


def zmp_margins(traj) -> np.ndarray:
    """min over hull edges of the ZMP's depth, computed from scratch per step."""
    from mrs_convex.geometry import hull_margin

    cmd = np.asarray(traj.command, dtype=float)
    prev = np.vstack([np.zeros((1, 2)), cmd[:-1]])
    a = (cmd - prev) / DT
    zmp = traj.centroid - (DYN.com_height / DYN.gravity) * a
    return np.array([hull_margin(z, q) for z, q in zip(zmp, traj.positions, strict=True)])


def assert_within_limits(traj, *, carries: bool) -> None:
    a = accelerations(traj)
    assert a.max() <= DYN.drive_accel * (1 + TOL)
    if carries:
        assert a.max() <= DYN.friction_accel * (1 + TOL)  # eta mu g < mu g
        assert zmp_margins(traj).min() >= DYN.zmp_margin - TOL
    assert limit_steps(traj, DYN, DT, carries=carries) == {
        "friction_steps": 0,
        "zmp_steps": 0,
        "drive_steps": 0,
    }
    assert not [
        v
        for v in traj.violations()
        if v.monitor in {"friction_reserve", "zmp_margin", "drive_reserve"}
    ]


@pytest.mark.parametrize("safety", [None, SafetyParams()], ids=["filter-off", "filter-on"])
def test_kinematic_exceeds_mu_g_on_its_first_step_dynamic_never_and_both_arrive(safety) -> None:
    goal = POLY.centroid + np.array([1.5, 0.3])
    kin = transport(POLY, Q, goal, safety=safety)
    dyn = transport(POLY, Q, goal, safety=safety, dynamics=DYN)
    assert kin.success and dyn.success
    a_kin = accelerations(kin.trajectory)
    assert a_kin[0] > MU_G  # rest -> 10 m/s in one 2 ms step: 5,000 m/s^2
    assert limit_steps(kin.trajectory, DYN, DT, carries=True)["friction_steps"] >= 1
    assert_within_limits(dyn.trajectory, carries=True)
    for leg in (kin, dyn):
        assert np.linalg.norm(leg.trajectory.centroid[-1] - goal) <= MotionParams().goal_tol
    # rest to rest: the first command is one step of acceleration, the last speed is at rest
    model = MotionModel(DYN, DT, carries=True)
    r_lim = min(DYN.friction_accel, DYN.drive_accel)  # the polygon's circumradius
    assert np.linalg.norm(dyn.trajectory.command[0]) <= r_lim * DT * (1 + TOL)
    assert np.linalg.norm(dyn.trajectory.command[-2]) <= model.rest_speed * (1 + TOL)
    # the log: per-step friction use and drive use agree with the accelerations
    log = dyn.trajectory.dynamics
    np.testing.assert_allclose(log["friction_use"][:-1], accelerations(dyn.trajectory)[:-1] / MU_G)
    assert dyn.duration > kin.duration  # slower, as expected


def test_dynamic_transport_past_obstacles_keeps_every_limit_at_every_step() -> None:
    sc = load_scenario("examples/transport.toml")
    run = run_scenario(sc, safety=True, dynamics=True)
    assert run.success
    legs = getattr(run.result, "legs", (run.result,))
    for leg in legs:
        assert_within_limits(leg.trajectory, carries=True)
        assert leg.min_clearance >= 0.0


def test_dynamic_reconfiguration_keeps_the_drive_limit_and_balance() -> None:
    sc = load_scenario("examples/reconfiguration.toml")
    run = run_scenario(sc, safety=True, dynamics=True)
    assert run.success, run.failure
    moved = 0
    for move in run.result.moves.values():
        tr = move.trajectory
        assert_within_limits(tr, carries=False)
        assert min(tr.values["balance"]) >= 0.0
        assert min(tr.values["boundary"]) >= 0.0
        moved += tr.steps > 1
    assert moved >= 1


def test_a_mission_with_a_fault_keeps_every_limit_at_every_step() -> None:
    sc = load_scenario("examples/small_mission.toml")  # robot 2 fails at t = 0.4 s mid-leg
    run = run_scenario(sc, safety=True, dynamics=True)
    res = run.result
    assert res.success, res.failure
    model = MotionModel(DYN, DT, carries=True)
    kinds = [s.kind for s in res.stages]
    assert "reconfiguration" in kinds and kinds.count("transport") >= 2
    for stage in res.stages:
        if stage.kind == "transport":
            tr = stage.result.trajectory
            assert_within_limits(tr, carries=True)
            assert np.linalg.norm(tr.command[-2]) <= model.rest_speed * (1 + TOL)  # at rest
        elif stage.kind == "reconfiguration":
            for move in stage.result.moves.values():
                assert_within_limits(move.trajectory, carries=False)
    assert not res.violations()
    paused = next(s.result for s in res.stages if s.kind == "transport")
    assert paused.status == "stopped" and paused.trajectory.t[-1] > 0.4  # braked to rest
    fault = next(e for e in res.events if e.kind == "fault")
    assert fault.t == pytest.approx(paused.trajectory.t[-1])  # it acts once the team is at rest


def test_a_leg_paused_by_a_fault_brakes_to_rest_within_the_limits() -> None:
    goal = POLY.centroid + np.array([3.0, 0.0])
    leg = transport(POLY, Q, goal, safety=SafetyParams(), dynamics=DYN, t_stop=1.0)
    assert leg.status == "stopped"
    tr = leg.trajectory
    model = MotionModel(DYN, DT, carries=True)
    speed = np.linalg.norm(tr.command, axis=1)
    k_stop = int(np.searchsorted(tr.t, 1.0 - 1e-12))
    assert speed[k_stop] > 10 * model.rest_speed  # moving when the fault happens
    assert tr.t[-1] > 1.0 + 0.5 * speed[k_stop] / model.a_b  # it takes time to brake
    assert speed[-2] <= model.rest_speed * (1 + TOL)
    assert_within_limits(tr, carries=True)
    # braking after the fault: the desired velocity is zero, the speed never grows
    assert np.all(np.diff(speed[k_stop:-1]) <= 1e-12)


def test_limiter_without_the_filter_scales_into_the_zmp_rows() -> None:
    """Filter off: a = (u - v)/dt is scaled into the disc of a_b and the ZMP rows."""
    model = MotionModel(DYN.replace(com_height=2.0, drive_accel=100.0), DT, carries=True)
    q = np.array([[-0.1, -1.0], [0.1, -1.0], [0.1, 1.0], [-0.1, 1.0]])  # narrow in x
    c = np.zeros(2)
    v = np.zeros(2)
    u = model.limit(v, np.array([10.0, 0.0]), q, c)
    a = (u - v) / DT
    # ZMP row of the edge x = 0.1 (inward normal -x, depth 0.1): -(-a_x) <= (g/h)(0.1 - delta)
    bound = DYN.gravity / 2.0 * (0.1 - DYN.zmp_margin)
    assert a[0] == pytest.approx(bound, rel=1e-9)
    assert bound < model.a_b
    assert model.measure(v, u, q, c)[2] == pytest.approx(DYN.zmp_margin, abs=1e-12)


def test_the_braking_envelope_and_rest_speed() -> None:
    model = MotionModel(DYN, DT, carries=False)
    a_b = DYN.drive_accel * math.cos(math.pi / DYN.polygon_sides)
    assert model.a_b == pytest.approx(a_b)
    assert model.rest_speed == pytest.approx(a_b * DT)
    out = model.envelope(np.array([6.0, 8.0]), 0.5)  # cap sqrt(2 (a_b / 2) 0.5)
    assert np.linalg.norm(out) == pytest.approx(math.sqrt(a_b * 0.5))
    assert np.allclose(out / np.linalg.norm(out), [0.6, 0.8])
    slow = np.array([0.1, 0.0])
    assert model.envelope(slow, 0.5) is slow


def test_scenario_dynamics_table_and_errors(tmp_path) -> None:
    from mrs_convex.exceptions import ScenarioError

    lines = open("examples/transport.toml").read().splitlines()
    base = "\n".join(ln for ln in lines if not ln.startswith(("dynamics", " "))) + "\n"
    p = tmp_path / "d.toml"
    p.write_text("dynamics = false\n" + base)
    assert not load_scenario(p).dynamics.enabled
    p.write_text(base + "\n[dynamics]\nmu = 0.8\ncom_height = 0.3\n")
    sc = load_scenario(p)
    assert sc.dynamics.enabled and sc.dynamics.mu == 0.8 and sc.dynamics.com_height == 0.3
    p.write_text(base + "\n[dynamics]\nmu = -1\n")
    with pytest.raises(ScenarioError, match="mu"):
        load_scenario(p)
    p.write_text('dynamics = "yes"\n' + base)
    with pytest.raises(ScenarioError, match="dynamics"):
        load_scenario(p)


def test_object_mass_com_height_and_mu_in_the_object_table_and_on_the_cli(tmp_path) -> None:
    """Issue 12 item 1: the object's mass, h and mu as [object] keys (or [dynamics]
    fields, or simulate's --mass / --com-height / --mu), with clear errors."""
    from mrs_convex.cli import CliError, _object_overrides, build_parser
    from mrs_convex.exceptions import ScenarioError

    lines = open("examples/transport.toml").read().splitlines()
    base = "\n".join(ln for ln in lines if not ln.startswith(("dynamics", " "))) + "\n"
    obj = "[object]\nvertices = [[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]]\n"
    assert obj in base
    p = tmp_path / "o.toml"

    def write(extra_object: str, tail: str = "", head: str = "") -> None:
        p.write_text(head + base.replace(obj, obj + extra_object) + tail)

    write("mass = 35.0\ncom_height = 0.3\nmu = 0.8\n")
    d = load_scenario(p).dynamics
    assert (d.enabled, d.object_mass, d.com_height, d.mu) == (True, 35.0, 0.3, 0.8)
    assert d.friction_accel == pytest.approx(0.75 * 0.8 * 9.81)
    # the same value in both places is fine; different values name both keys
    write("mu = 0.8\n", "\n[dynamics]\nmu = 0.8\n")
    assert load_scenario(p).dynamics.mu == 0.8
    write("mu = 0.8\n", "\n[dynamics]\nmu = 0.6\n")
    with pytest.raises(ScenarioError, match=r"object\.mu = 0\.8 conflicts with dynamics\.mu"):
        load_scenario(p)
    for bad in ("mass = 0", "com_height = -0.1", 'mu = "high"', "mu = nan"):
        write(bad + "\n")
        key = bad.split(" ")[0]
        with pytest.raises(ScenarioError, match=f"object.{key}"):
            load_scenario(p)
    write("mass = 35.0\n", head="dynamics = false\n")  # kept for --dynamics on
    d = load_scenario(p).dynamics
    assert not d.enabled and d.object_mass == 35.0
    # the CLI overrides the file
    write("mu = 0.8\n")
    sc = load_scenario(p)
    args = build_parser().parse_args(
        ["simulate", str(p), "--out", str(tmp_path / "o"), "--mu", "0.4", "--com-height", "0.2"]
    )
    d = _object_overrides(sc, args).dynamics
    assert (d.mu, d.com_height, d.object_mass) == (0.4, 0.2, 20.0)
    args = build_parser().parse_args(["simulate", str(p), "--out", "x", "--mass", "-3"])
    with pytest.raises(CliError, match="object_mass"):
        _object_overrides(sc, args)
    # the drive limit and the friction safety factor too
    argv = ["simulate", str(p), "--out", "x", "--drive-accel", "2.0", "--eta", "0.5"]
    d = _object_overrides(sc, build_parser().parse_args(argv)).dynamics
    assert (d.drive_accel, d.eta, d.mu) == (2.0, 0.5, 0.8)
    assert d.friction_accel == pytest.approx(0.5 * 0.8 * 9.81)
    args = build_parser().parse_args(["simulate", str(p), "--out", "x", "--eta", "1.5"])
    with pytest.raises(CliError, match=r"--eta.*eta must be in \(0, 1\]"):
        _object_overrides(sc, args)


def test_follow_caps_the_speed_at_the_turn_rate_of_the_field() -> None:
    """MotionModel.follow: |u| <= sqrt(a_env / kappa), kappa the change of the desired
    direction per metre travelled; the cap rises by a_env dt per step; a goal change is
    not a turn of the field."""
    model = MotionModel(DYN, DT, carries=True)
    a_env = model.envelope_accel
    goal = np.array([5.0, 0.0])
    # a straight field: never capped
    for k in range(5):
        w = np.array([2.0, 0.0])
        out = model.follow(w, np.array([0.004 * k, 0.0]), goal)
        np.testing.assert_array_equal(out, w)
    # the field turns by 90 degrees over 1 cm: |du| = sqrt 2, kappa = sqrt 2 / 0.01
    q = np.array([0.026, 0.0])
    out = model.follow(np.array([0.0, 2.0]), q, goal)
    cap = math.sqrt(a_env * 0.01 / math.sqrt(2.0))
    assert float(np.linalg.norm(out)) == pytest.approx(cap, rel=1e-12)
    np.testing.assert_allclose(out / np.linalg.norm(out), [0.0, 1.0])
    # no further turn: the cap rises by a_env dt per step
    out = model.follow(np.array([0.0, 2.0]), q + np.array([0.0, 0.001]), goal)
    assert float(np.linalg.norm(out)) == pytest.approx(cap + a_env * DT, rel=1e-12)
    # a new active goal flips the desired velocity without lowering the cap
    out = model.follow(np.array([0.0, -2.0]), q + np.array([0.0, 0.002]), np.array([0.0, -5.0]))
    assert float(np.linalg.norm(out)) == pytest.approx(cap + 2 * a_env * DT, rel=1e-12)


def test_settling_stall_needs_no_progress_and_no_net_displacement() -> None:
    from mrs_convex.sim.escape import ProgressStall, SettlingStall

    motion = MotionParams()
    n = 2 * round(motion.stall_time / motion.dt)
    goal = np.zeros(2)
    # circling the goal at 0.2 m, 0.5 m/s: no progress, but moving (a turning robot)
    settle, progress = SettlingStall(motion), ProgressStall(motion)
    hits_s = hits_p = 0
    for k in range(n):
        ang = 0.5 * motion.dt * k / 0.2
        p = 0.2 * np.array([math.cos(ang), math.sin(ang)])
        hits_s += settle.update(p, goal)
        hits_p += progress.update(p, goal)
    assert hits_p > 0 and hits_s == 0
    # chattering across a trap (period 2) or standing still: stalled
    for path in (lambda k: [0.3 + 0.01 * (k % 2), 0.0], lambda k: [0.3, 0.0]):
        rule = SettlingStall(motion)
        assert any(rule.update(np.array(path(k), dtype=float), goal) for k in range(n))
