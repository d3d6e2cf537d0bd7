"""Co-simulation (issue 13, item 3): the controllers read the object's pose from MuJoCo.

Real MuJoCo, short legs. The numbers: a velocity step Δv slips Δv^2 / (2 μ g)
(PHYSICS.md; 0.2 m/s -> 4.1 mm with μ = 0.5), the thesis's 0 -> 10 m/s step slips
metres and the object falls off the robots.
"""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest

from mrs_convex.exceptions import DependencyError, InvalidInputError
from mrs_convex.geometry import ConvexPolygon
from mrs_convex.params import IAPFParams, MotionParams
from mrs_convex.reposition import reconfigure
from mrs_convex.transport import transport

pytest.importorskip("mujoco")

from mrs_convex.physics.cosim import CoSimulation, co_simulation

RECT = ConvexPolygon(np.array([[0, 0], [2, 0], [2, 1.5], [0, 1.5]], dtype=float))
FOUR = np.array([[0.4, 0.3], [1.6, 0.3], [1.6, 1.2], [0.4, 1.2]])
MU_G = 0.5 * 9.81


def _leg(v_max: float, length: float = 0.5):
    world = CoSimulation()
    iapf = dataclasses.replace(IAPFParams.transport(), v_max=v_max)
    goal = RECT.centroid + np.array([length, 0.0])
    tr = transport(RECT, FOUR, goal, iapf=iapf, physics=world)
    return tr, world.report(), goal


def test_a_smooth_leg_reaches_the_goal_with_the_measured_pose() -> None:
    tr, rep, goal = _leg(0.2)
    assert tr.success and rep.verdict == "holds"
    # the controller saw the engine's c_o, row by row
    assert np.array_equal(tr.centroid, rep.measured)
    # ... and stopped when the *measured* c_o was within goal_tol of the goal
    tol = MotionParams().goal_tol
    assert np.linalg.norm(tr.centroid[-1] - goal) <= tol
    # the start 0 -> 0.2 m/s slips dv^2 / (2 mu g) = 4.1 mm, then the object rides along
    assert rep.max_slip == pytest.approx(0.2**2 / (2 * MU_G), rel=0.1)
    assert rep.max_tilt < 0.05 and rep.fell_at is None
    # the robots were driven by the commanded velocity: rows differ by command * dt
    dt = MotionParams().dt
    step = np.diff(tr.robots, axis=0)
    assert np.allclose(step, tr.command[:-1, None, :] * dt, atol=1e-9)


def test_the_thesis_timing_slips_and_the_loop_sees_the_slipped_pose() -> None:
    tr, rep, _ = _leg(10.0, length=1.0)
    # 0 -> 10 m/s in one step: the robots run from under the lagging object; it falls
    assert not tr.success
    assert tr.failure_record is not None and tr.failure_record.kind == "object_fell"
    assert rep.verdict == "fell" and rep.fell_at is not None
    # after the first step the object lags the formation by more than 1 cm
    assert rep.slip[1] > 0.01
    # what the rigid model assumes and what the controller measured part ways
    assert np.linalg.norm(rep.assumed[-1] - rep.measured[-1]) > 0.5
    assert np.array_equal(tr.centroid, rep.measured)
    # the object accelerated at most at mu g (Coulomb), so it covered <= mu g t^2 / 2
    t = tr.t[-1] - tr.t[0]
    moved = np.linalg.norm(rep.measured[-1] - rep.measured[0])
    assert moved <= 0.5 * MU_G * t**2 * 1.05


def test_a_co_simulated_reconfiguration_slides_the_mover_and_keeps_the_object() -> None:
    five = np.vstack([FOUR, [[1.1, 0.8]]])  # not on c_o itself
    world = CoSimulation()
    res = reconfigure(
        RECT,
        five,
        [1],
        targets=[[1.6, 0.3], [1.6, 1.2], [0.4, 1.2], [0.9, 0.45]],
        motion=MotionParams(),
        physics=world,
    )
    rep = world.report()
    assert res.success
    labels = [s["stage"] for s in rep.stage_rows()]
    assert labels and all(lab.startswith("reposition robot") for lab in labels)
    # the object rests on the supports while a robot slides under it without friction
    assert rep.max_slip < 1e-3 and rep.max_tilt < 0.1 and rep.verdict == "holds"
    # the last move's mover slid (a frictionless, normal-only contact); supports kept mu
    last = max(res.moves, key=lambda k: res.moves[k].t_end)
    condim = world.scene.model.geom_condim[world.scene.top_geoms]
    assert condim[world.robot_ids.index(last)] == 1
    assert condim[world.robot_ids.index(2)] == 3
    # the world's robots are where the kinematic record has them
    for k, move in res.moves.items():
        assert np.allclose(world.q[world.robot_ids.index(k)], move.path[-1], atol=1e-9)


def test_bad_input_is_named() -> None:
    with pytest.raises(InvalidInputError, match="physics must be 'none', 'mujoco'"):
        co_simulation("bullet")
    world = CoSimulation()
    world.start(RECT, FOUR)
    with pytest.raises(InvalidInputError, match="from where the co-simulated world has them"):
        transport(RECT, FOUR + 0.01, RECT.centroid + np.array([0.5, 0.0]), physics=world)
    with pytest.raises(InvalidInputError, match=r"robots \[9\] are not in the co-simulated"):
        transport(
            RECT, FOUR, RECT.centroid + np.array([0.5, 0.0]), robot_ids=[1, 2, 3, 9], physics=world
        )


def test_without_mujoco_nothing_runs(monkeypatch, tmp_path) -> None:
    from mrs_convex.cli import main
    from mrs_convex.scenario import load_scenario, run_scenario

    monkeypatch.setitem(sys.modules, "mujoco", None)  # `import mujoco` raises ImportError
    sc = load_scenario("examples/transport.toml")
    with pytest.raises(DependencyError, match=r'pip install "mrs_convex\[physics\]"'):
        run_scenario(sc, physics="mujoco")
    out = tmp_path / "run"
    code = main(["simulate", "examples/transport.toml", "--out", str(out), "--physics", "mujoco"])
    assert code == 2 and not out.exists()


def test_cli_simulate_physics_mujoco_logs_the_verdict(tmp_path, capsys) -> None:
    from mrs_convex.cli import main

    out = tmp_path / "run"
    args = ["simulate", "examples/transport.toml", "--out", str(out), "--no-progress"]
    code = main([*args, "--physics", "mujoco", "--safety", "off"])
    log = json.loads((out / "log.json").read_text())
    text = (out / "summary.txt").read_text()
    # the thesis's timing (instant 0 -> v_max) drops the slab: the run fails, says why
    assert code == 1
    assert log["physics"]["mode"] == "mujoco" and log["physics"]["verdict"] == "fell"
    assert log["result"]["failure_record"]["kind"] == "object_fell"
    assert len(log["physics"]["slip"]) == len(log["result"]["t"])
    assert "co-simulated in MuJoCo" in text and "fell" in text
    # the default is the kinematic model
    code = main([*args, "--safety", "off", "--force"])
    assert json.loads((out / "log.json").read_text())["physics"] is None


PENTAGON = ConvexPolygon(
    np.array([[-3.0, -2.0], [3.0, -2.4], [3.6, 1.2], [0.0, 3.0], [-3.4, 1.6]], dtype=float)
)


def _mission(margin: float, physics: object = "mujoco", **kwargs: object):
    from mrs_convex.mission import Fault, run_mission
    from mrs_convex.params import FormationParams

    return run_mission(
        PENTAGON,
        [[0.0, 0.0], [0.4, 0.0]],
        n_robots=5,
        faults=[Fault(robots=(2,), at_time=0.4)],
        formation=FormationParams(margin=margin),
        transport_params=dataclasses.replace(IAPFParams.transport(), v_max=0.2),
        physics=physics,
        **kwargs,
    )


def test_a_co_simulated_mission_carries_the_world_through_its_stages() -> None:
    world = CoSimulation()
    res = _mission(0.2, world)
    rep = res.physics
    assert res.success and rep.verdict == "holds"
    kinds = [s.kind for s in res.stages]
    assert kinds == ["formation", "transport", "reconfiguration", "transport"]
    labels = [row["stage"] for row in rep.stage_rows()]
    assert labels[0] == "transport" and labels[-1] == "transport"
    assert any(lab.startswith("reposition robot") for lab in labels[1:-1])
    # the package's default (dynamic) leg brakes to rest before it pauses at the fault:
    # the object does not slide on into the first repositioning move
    first_move = rep.stage_rows()[1]
    assert first_move["max_slip"] < 5e-4
    # the failed robot 2 is lowered once the transport resumes (out of contact)
    assert res.stages[-1].result.robot_ids == (1, 3, 4, 5)
    z = world.scene.robot_positions()[:, 2]
    assert z[1] == pytest.approx(-rep.settings.lower_depth, abs=1e-6)
    assert np.allclose(z[[0, 2, 3, 4]], 0.0, atol=1e-6)
    # the mission's final c_o is the measured one
    last = res.stages[-1].result
    assert np.allclose(res.final_polygon.centroid, last.centroid[-1])
    assert np.allclose(rep.measured[-1], last.centroid[-1])


def test_a_formation_on_the_boundary_loses_a_robot_to_the_slip() -> None:
    # Eq. 2.8 spots (margin 0) lie on the boundary: 4 mm of slip leaves one outside the
    # measured object, and the reconfiguration cannot start -- reported, not raised
    res = _mission(0.0)
    assert not res.success
    assert res.failure_record is not None and res.failure_record.kind == "left_object"
    assert "outside the measured object" in res.failure_record.message
    assert res.failure_record.stage.startswith("reconfiguration at t = 0.400 s")


def test_the_kinematic_pause_lets_the_object_slide_on() -> None:
    # thesis mode: the robots stop at the fault (t = 0.4 s) at once, the engine's object
    # decelerates at mu g and slides on ~dv^2 / (2 mu g) (v = 0.2 m/s: 4 mm)
    res = _mission(0.2, CoSimulation(), safety=None, dynamics=None)
    first_move = res.physics.stage_rows()[1]
    assert 0.002 < first_move["max_slip"] < 0.01


def test_the_measured_yaw_turns_the_polygon_of_a_co_simulated_leg() -> None:
    # the slab spins about the vertical when the leg starts (a push the controller does
    # not know of); friction stops it within the leg, a few degrees on. The leg's polygon
    # must be the slab where MuJoCo has it: turned by the measured yaw, not only moved.
    world = CoSimulation()
    world.start(RECT, FOUR)
    world.scene.data.qvel[5] = 1.0  # rad/s about the slab's (vertical) z axis
    iapf = dataclasses.replace(IAPFParams.transport(), v_max=0.2)
    tr = transport(RECT, FOUR, RECT.centroid + np.array([0.3, 0.0]), iapf=iapf, physics=world)
    heading = tr.trajectory.heading
    assert heading[0] == 0.0 and abs(heading[-1]) > np.radians(1.0)
    # the slab's footprint in the engine now: its vertices rotated and placed by MuJoCo
    pos, rot = world.scene.object_pose()
    rel = RECT.vertices - RECT.centroid
    engine = (np.c_[rel, np.zeros(len(rel))] @ rot.T + pos)[:, :2]
    final = tr.final_polygon.vertices
    assert np.allclose(final, engine, atol=1e-6)
    # a translated polygon (the rigid model's) would be off by centimetres at the corners
    assert (
        np.max(
            np.linalg.norm(
                RECT.translated(tr.centroid[-1] - RECT.centroid).vertices - engine, axis=1
            )
        )
        > 0.01
    )
    # the kinematic leg's polygon is only translated (heading 0 throughout)
    kin = transport(RECT, FOUR, RECT.centroid + np.array([0.3, 0.0]), iapf=iapf)
    assert np.all(kin.trajectory.heading == 0.0)
    assert np.allclose(
        kin.final_polygon.vertices, RECT.vertices + (kin.centroid[-1] - RECT.centroid)
    )
