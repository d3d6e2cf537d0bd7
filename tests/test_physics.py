"""The MuJoCo physics replay, with the real engine (no mock): balance, tipping, slip, logs.

Every expected value is physics computed by hand, not read from a run: the static balance
rule (c_o inside the hull of the supports), the zero-moment-point tipping limit
a = g d / h, the slip of a velocity step Δv^2 / (2 μ g), and friction's limit μ g.
"""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from mrs_convex.exceptions import DependencyError, InvalidInputError
from mrs_convex.geometry import ConvexPolygon
from mrs_convex.mission import Fault, Waypoint, run_mission
from mrs_convex.params import DynamicsParams, FormationParams, SafetyParams
from mrs_convex.physics import (
    LOWERED,
    SLIDE,
    SUPPORT,
    MotionRecord,
    SlabScene,
    motion_record,
    replay,
    slab_inertia,
)
from mrs_convex.transport import transport

pytest.importorskip("mujoco")

G = 9.81
DT = 0.002  # the package's logging step (MotionParams.dt)
SQUARE = ConvexPolygon([[-0.6, -0.6], [0.6, -0.6], [0.6, 0.6], [-0.6, 0.6]])
FOUR = np.array([[-0.4, -0.4], [0.4, -0.4], [0.4, 0.4], [-0.4, 0.4]])


def still(q: np.ndarray, duration: float) -> MotionRecord:
    t = np.arange(0.0, duration + 1e-9, DT)
    return MotionRecord.single(t, np.repeat(q[None], t.size, axis=0), SQUARE)


def along_x(q: np.ndarray, x: np.ndarray, t: np.ndarray, **kw: object) -> MotionRecord:
    path = np.repeat(q[None], t.size, axis=0)
    path[:, :, 0] += x[:, None]
    return MotionRecord.single(t, path, SQUARE, **kw)  # type: ignore[arg-type]


# -- the model ----------------------------------------------------------------------------


def test_slab_inertia_is_the_prism_formula_and_what_mujoco_compiles() -> None:
    rect = ConvexPolygon([[0, 0], [2.0, 0], [2.0, 1.0], [0, 1.0]])  # a = 2, b = 1
    m, t = 20.0, 0.03
    inertia = slab_inertia(rect, m, t)
    assert inertia[0, 0] == pytest.approx(m * (1.0**2 + t**2) / 12)  # about x: b and t
    assert inertia[1, 1] == pytest.approx(m * (2.0**2 + t**2) / 12)
    assert inertia[2, 2] == pytest.approx(m * (2.0**2 + 1.0**2) / 12)
    assert inertia[0, 1] == pytest.approx(0.0, abs=1e-12)
    scene = SlabScene(rect, 3, 0.1)
    body = scene.object_body
    assert scene.model.body_mass[body] == pytest.approx(m)
    assert sorted(scene.model.body_inertia[body]) == pytest.approx(
        sorted(np.linalg.eigvalsh(inertia)), rel=1e-9
    )


# -- at rest: the static balance rule ------------------------------------------------------


@pytest.mark.parametrize(("depth", "holds"), [(0.005, True), (-0.005, False)])
def test_at_rest_the_centroid_5mm_inside_the_hull_holds_and_5mm_outside_tips(
    depth: float, holds: bool
) -> None:
    # three point supports; the edge through the first two passes `depth` beyond c_o = 0
    q = np.array([[-0.4, depth], [0.4, depth], [0.0, -0.45]])
    report = replay(still(q, 1.5))
    assert report.holds is holds, report.verdict
    if holds:
        assert report.max_tilt < 0.01 and report.max_slip < 1e-4
        assert not report.lost.any()
    else:  # an inverted pendulum about the edge: tilt 10 deg after about 0.8 s
        assert report.fell_at is not None and 0.3 < report.fell_at < 1.5
        k = int(np.flatnonzero(report.fell)[0])
        assert report.lost[k, 2] and not report.lost[k, :2].any()  # the far support lifted


# -- under acceleration: the zero-moment point ---------------------------------------------


@pytest.mark.parametrize(("factor", "tips"), [(0.97, False), (1.03, True)])
def test_tipping_threshold_under_constant_acceleration_is_g_d_over_h(
    factor: float, tips: bool
) -> None:
    """Accelerating at a along +x moves the ZMP by -(h / g) a: it leaves the support hull
    over the rear edge, d = 3 cm behind c_o, when a > g d / h (= 1.962 m/s^2 at h = 0.15 m).
    Friction (μ g = 4.9 m/s^2) is not the limit here."""
    d, h = 0.03, 0.15
    a = factor * G * d / h
    q = np.array([[-d, -0.4], [-d, 0.4], [0.45, 0.0]])
    t = np.arange(0.0, 1.0 + 1e-9, DT)
    report = replay(along_x(q, 0.5 * a * t**2, t), dynamics=DynamicsParams(com_height=h))
    assert (report.max_tilt > 0.5) is tips, report.max_tilt
    assert bool(report.lost[-1, 2]) is tips  # the front support lifts off when it tips
    assert report.max_slip < 0.01  # no slip either way: a < μ g


# -- friction ---------------------------------------------------------------------------------


def test_a_velocity_step_slips_dv2_over_2_mu_g() -> None:
    dv = 0.3
    t = np.arange(0.0, 0.3 + 1e-9, DT)
    report = replay(along_x(FOUR, dv * t, t))
    assert report.slip[-1] == pytest.approx(dv**2 / (2 * 0.5 * G), rel=0.03)


def test_a_10_m_s_step_drags_the_object_at_mu_g_without_throwing_it_up() -> None:
    """Coulomb: robots that jump to 10 m/s slide under the object, which accelerates at
    μ g and stays on them. (MuJoCo's default soft contact would separate the sliding
    contact at about μ v_t and throw the object up; PhysicsSettings avoids that.)"""
    dv, T = 10.0, 0.016  # the front robots stay under the object (0.4 + 0.16 < 0.6 m)
    t = np.arange(0.0, T + 1e-9, DT)
    report = replay(along_x(FOUR, dv * t, t))
    expected = dv * t - 0.5 * 0.5 * G * t**2  # robots' path minus the object's
    assert report.slip[-1] == pytest.approx(expected[-1], rel=0.01)
    assert not report.lost.any() and np.all(report.drop > -1e-4)


def _contact_force(scene: SlabScene, robot: int) -> np.ndarray:
    """(normal, tangential) force magnitudes of one robot's contact with the object, N."""
    import mujoco

    d = scene.data
    for i in range(d.ncon):
        c = d.contact[i]
        if scene.top_geoms[robot] in (c.geom1, c.geom2):
            f = np.zeros(6)
            mujoco.mj_contactForce(scene.model, d, i, f)
            return np.array([f[0], math.hypot(f[1], f[2])])
    return np.zeros(2)


@pytest.mark.parametrize(("state", "tangential"), [(SLIDE, 0.0), (SUPPORT, 0.5)])
def test_a_repositioning_robot_supports_without_friction(state: int, tangential: float) -> None:
    """Thesis Sec. 3.3: the mover keeps supporting while it moves under the object, without
    friction. Moving at 10 m/s (v_max of Table 3.1) under an object held by three others, a
    SLIDE top carries load and no horizontal force; a SUPPORT top drags at μ N."""
    scene = SlabScene(SQUARE, 4, 0.1)
    states = np.array([state, SUPPORT, SUPPORT, SUPPORT], dtype=np.int8)
    scene.reset(SQUARE.centroid, FOUR, states)
    q0 = FOUR.copy()
    step = np.zeros((4, 2))
    step[0, 0] = 10.0 * DT
    for _ in range(5):
        q1 = q0 + step
        scene.advance(q0, q1, states, 4)
        q0 = q1
    normal, friction = _contact_force(scene, 0)
    assert normal > 0.15 * 20.0 * G  # still carries a share of the weight
    assert friction == pytest.approx(tangential * normal, rel=1e-3, abs=1e-6)
    pos, _ = scene.object_pose()
    assert np.hypot(*(pos[:2] - SQUARE.centroid)) < 1e-4  # held by the other three


# -- real stage runs ------------------------------------------------------------------------


def test_a_transport_with_the_thesis_timing_slips_in_its_first_steps() -> None:
    """Table 4.1 (k_att = 15, v_max = 10 m/s): the MRS goes from rest to 10 m/s in one
    2 ms step, 5,000 m/s^2, a thousand times μ g."""
    poly = ConvexPolygon([[-1.0, -0.8], [1.2, -0.8], [1.0, 1.0], [-1.0, 0.9]])
    q = np.array([[-0.6, -0.5], [0.7, -0.5], [0.6, 0.6], [-0.6, 0.6]])
    leg = transport(poly, q, poly.centroid + np.array([1.5, 0.0]))
    assert leg.success and leg.speed[0] == pytest.approx(10.0)
    report = replay(leg)
    assert not report.holds
    assert report.slip[1] > 0.01  # more than 1 cm after the first step already
    assert report.stages[0].t_slip == pytest.approx(leg.t[1])


def test_a_dynamic_transport_leg_holds_in_mujoco() -> None:
    """The same leg as above with the package's dynamic motion model (issue 12: velocity
    state, |a| <= eta mu g, ZMP rows, rest to rest): slip < 1 cm, tilt < 0.5 deg, no fall."""
    from mrs_convex.params import DynamicsParams

    poly = ConvexPolygon([[-1.0, -0.8], [1.2, -0.8], [1.0, 1.0], [-1.0, 0.9]])
    q = np.array([[-0.6, -0.5], [0.7, -0.5], [0.6, 0.6], [-0.6, 0.6]])
    leg = transport(
        poly,
        q,
        poly.centroid + np.array([1.5, 0.0]),
        safety=SafetyParams(),
        dynamics=DynamicsParams(),
    )
    assert leg.success
    assert leg.speed[0] < 0.01  # from rest: one step of acceleration
    report = replay(leg)
    assert report.holds, report.verdict
    assert report.max_slip < 0.01 and report.max_tilt < 0.5 and report.fell_at is None


def test_a_smooth_leg_with_bounded_acceleration_holds() -> None:
    """The same kind of leg, rest to rest, with a cycloidal profile
    x(t) = D (s - sin(2 π s) / (2 π)), s = t / T: peak acceleration 2 π D / T^2 = 2.5 m/s^2."""
    D, amax = 2.0, 2.5
    T = math.sqrt(2 * math.pi * D / amax)
    t = np.arange(0.0, T + 1e-9, DT)
    t[-1] = T
    s = t / T
    x = D * (s - np.sin(2 * math.pi * s) / (2 * math.pi))
    assert np.max(np.abs(np.diff(x, 2))) / DT**2 <= amax * 1.001
    report = replay(along_x(FOUR, x, t))
    assert report.holds, report.verdict
    assert report.max_slip < 0.01 and report.max_tilt < 0.5 and report.fell_at is None


# -- a whole mission: adapters and robot states ---------------------------------------------


@pytest.fixture(scope="module")
def mission():
    """5 robots, robot 2 fails at t = 0.4 s mid-leg: transport, reconfiguration, transport."""
    pentagon = ConvexPolygon([[-3.0, -2.0], [3.0, -2.4], [3.6, 1.2], [0.0, 3.0], [-3.4, 1.6]])
    return run_mission(
        pentagon,
        [Waypoint("I", [0.0, 0.0]), Waypoint("II", [10.0, 0.0])],
        n_robots=5,
        faults=[Fault((2,), at_time=0.4)],
        formation=FormationParams(margin=0.2),
        safety=SafetyParams(enabled=False),
        dynamics=None,  # the thesis's kinematic timing
    )


def test_mission_record_states_follow_the_package_model(mission) -> None:
    rec = motion_record(mission.to_dict())
    assert [s.kind for s in rec.stages] == ["transport", "reconfiguration", "transport"]
    tr1, rc, tr2 = rec.stages
    col = rec.robot_ids.index(2)
    assert rec.t[tr1.end] == pytest.approx(0.4)
    # transport: everybody grips; reconfiguration: robot 2 (failed) still supports
    assert np.all(rec.state[tr1.start : tr1.end, :] == SUPPORT)
    assert np.all(rec.state[rc.start : rc.end, col] == SUPPORT)
    # each survivor slides exactly while it moves, one at a time
    recon = mission.stages_of("reconfiguration")[0].result
    sliding = rec.state[rc.start : rc.end] == SLIDE
    assert sliding.sum(axis=1).max() == 1
    for k, move in recon.moves.items():
        if move.times.shape[0] > 1:
            c = rec.robot_ids.index(k)
            ts = rec.t[rc.start : rc.end][sliding[:, c]]
            assert ts[0] == pytest.approx(move.t_start) and ts[-1] < move.t_end
    # after the reconfiguration the failed robot is lowered where it stopped
    assert np.all(rec.state[tr2.start : tr2.end, col] == LOWERED)
    assert np.allclose(rec.robots[tr2.start :, col], mission.failed_obstacles[0].position)
    # the carried object follows the logged centroid
    leg2 = mission.stages[-1].result
    assert np.allclose(rec.carried[tr2.start : tr2.end + 1], leg2.centroid)


def test_mission_replay_thesis_legs_fail_reconfiguration_holds(mission) -> None:
    report = replay(mission, each_stage=True)
    tr1, rc, _ = report.stages
    assert not tr1.holds and tr1.t_slip is not None and tr1.t_slip <= 0.004
    assert rc.holds and rc.max_slip < 1e-3 and rc.max_tilt < 0.05  # PHYSICS.md: fine
    assert not report.holds
    assert all(s.ran and s.restarted for s in report.stages)
    d = report.to_dict()
    assert json.loads(json.dumps(d))["verdict"].startswith("fails")
    assert len(d["slip"]) == report.record.t.shape[0]


# -- bad input and the command line ----------------------------------------------------------


def test_a_stage_without_per_step_arrays_is_named(mission) -> None:
    log = mission.to_dict()
    del log["stages"][1]["result"]["robots"]
    with pytest.raises(InvalidInputError, match=r"stage 1 .*missing 'robots'"):
        motion_record(log)
    recon = mission.stages_of("reconfiguration")[0].result.to_dict(arrays=False)
    with pytest.raises(InvalidInputError, match=r"missing 'times'.*another version"):
        motion_record(recon)
    with pytest.raises(InvalidInputError, match="formation log has no motion"):
        motion_record({"scenario": {}, "kind": "formation", "result": {}})
    with pytest.raises(InvalidInputError, match="not a log of mrs_convex"):
        motion_record({"answer": 42})
    with pytest.raises(InvalidInputError, match=r"--seed 7 --export 3 --out DIR"):
        motion_record({"index": 3, "seed": 7, "safety": True, "status": "success"})


def test_without_mujoco_the_error_says_how_to_install(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError
    with pytest.raises(DependencyError, match=r'pip install "mrs_convex\[physics\]"'):
        replay(still(FOUR, 0.01))


def test_cli_physics_writes_the_report_and_exits_1_when_it_fails(tmp_path, mission) -> None:
    from mrs_convex.cli import _json_clean, main

    log = tmp_path / "log.json"
    log.write_text(json.dumps(_json_clean(mission.to_dict())))
    out = tmp_path / "phys"
    assert main(["physics", str(log), "--out", str(out), "--no-plots"]) == 1
    data = json.loads((out / "physics.json").read_text())
    assert data["holds"] is False and data["stages"][0]["fell"] is True
    assert "FAILS" in (out / "physics.txt").read_text()
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["physics", str(bad), "--out", str(tmp_path / "none")]) == 2
    assert not (tmp_path / "none").exists()


def test_a_fast_smooth_leg_measures_no_lag_slip_and_the_slab_pose_is_recorded() -> None:
    # a 10 m cycloid peaking at 4 m/s with |a| <= 2.5 m/s^2: the slab rides along. The pose
    # is read after each step (qpos); the start-of-step data.xpos would lag 0.5 ms and
    # show v * 0.5 ms = 2 mm of "slip" at the peak speed.
    from mrs_convex.bench.physics import physics_case

    rec = physics_case(4, 10.0)
    v = np.diff(rec.robots[:, 0, 0]) / np.diff(rec.t)
    assert v.max() == pytest.approx(4.0, rel=0.01)
    rep = replay(rec)
    assert rep.holds and rep.max_slip < 0.5e-3
    # the recorded pose: c_o where the formation carries it, the footprint on the polygon
    k = len(rep.t) - 1
    assert np.allclose(rep.position[k, :2], rec.carried[k], atol=0.5e-3)
    assert np.allclose(rep.slab_polygon(k), rec.polygon_at(k).vertices, atol=1e-3)
    assert rep.contact[k].all() and not rep.lost.any()
