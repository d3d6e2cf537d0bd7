"""Monte Carlo campaigns: executors, streaming, resume, aggregation, and real missions."""

from __future__ import annotations

import json
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from mrs_convex import InvalidInputError
from mrs_convex import campaign as cp

# -- an injectable, deterministic fake mission (module level: it pickles by reference) ----


def fake_generator(seed: int, index: int) -> dict:
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(4, 13))
    survivors = int(rng.integers(1, n))
    return {
        "campaign": {
            "n_robots": n,
            "n_failed": n - survivors,
            "n_survivors": survivors,
            "n_obstacles": int(rng.integers(0, 4)),
            "expected_failure": survivors < 3,
        },
        "x": float(rng.random()),
        "margin": float(rng.normal(0.2, 0.1)),
    }


def fake_runner(spec: dict, safety: bool) -> dict:
    x = spec["x"]
    if x < 0.15:
        raise RuntimeError(f"boom at x={x:.3f}")
    feasible = not spec["campaign"]["expected_failure"]
    shift = 0.0 if safety else -0.15
    margin = spec["margin"] + shift
    return {
        "success": feasible and x > 0.3,
        "failure": None if feasible and x > 0.3 else "trapped",
        "min_clearance": margin,
        "min_boundary": margin / 2,
        "min_balance": float("inf") if x > 0.95 else margin / 3,
        "collision_steps": 0 if margin >= 0 else 3,
        "outside_steps": 0,
        "balance_loss_steps": 0 if safety else int(x * 10),
        "steps": 100,
        "events": {"reached": 2},
    }


def interrupting_runner(spec: dict, safety: bool) -> dict:
    if spec["x"] > 0.6:
        raise KeyboardInterrupt
    return fake_runner(spec, safety)


def deterministic(records):
    return [{k: v for k, v in r.items() if k not in cp.NONDETERMINISTIC_FIELDS} for r in records]


FAKE = {"generator": fake_generator, "runner": fake_runner, "progress": False, "plots": False}


def test_pool_and_inprocess_agree_and_errors_are_recorded(tmp_path):
    a = cp.run_campaign(12, 3, tmp_path / "a", safety="both", workers=2, **FAKE)
    b = cp.run_campaign(12, 3, tmp_path / "b", safety="both", workers=0, **FAKE)
    assert a.ran == b.ran == 24
    assert deterministic(a.records) == deterministic(b.records)
    assert [(r["safety"], r["index"]) for r in a.records] == [
        (s, i) for s in ("on", "off") for i in range(12)
    ]
    errors = [r for r in a.records if r["status"] == "error"]
    expect = [i for i in range(12) if fake_generator(3, i)["x"] < 0.15]
    assert expect, "the seed must produce at least one raising mission"
    assert sorted({r["index"] for r in errors}) == expect
    for r in errors:
        assert r["error"]["type"] == "RuntimeError"
        assert r["error"]["message"].startswith("boom at x=")
        assert r["error"]["package_error"] is False
    # every line on disk is one record, and inf became null (JSON has no inf)
    lines = (tmp_path / "a" / cp.RESULTS_FILE).read_text().splitlines()
    assert len(lines) == 24
    for line in lines:
        json.loads(line)
    assert "Infinity" not in "".join(lines)
    summary = json.loads((tmp_path / "a" / cp.SUMMARY_FILE).read_text())
    assert summary["settings"]["on"]["error"] == len(expect)


def test_resume_skips_done_pairs_and_cuts_a_torn_line(tmp_path):
    out = tmp_path / "c"
    full = cp.run_campaign(8, 11, tmp_path / "ref", safety="on", workers=0, **FAKE)
    cp.run_campaign(8, 11, out, safety="on", workers=0, **FAKE)
    path = out / cp.RESULTS_FILE
    lines = path.read_text().splitlines()
    # keep three records and half of a fourth, as if killed while writing
    path.write_text("\n".join(lines[:3]) + "\n" + lines[3][: len(lines[3]) // 2])
    assert len(cp.load_records(out)) == 3
    again = cp.run_campaign(8, 11, out, safety="on", workers=0, **FAKE)
    assert (again.ran, again.skipped) == (5, 3)
    assert deterministic(again.records) == deterministic(full.records)
    assert len(path.read_text().splitlines()) == 8
    # nothing left to do: a third run runs nothing
    third = cp.run_campaign(8, 11, out, safety="on", workers=0, **FAKE)
    assert (third.ran, third.skipped) == (0, 8)
    # extending the campaign and adding the other setting only runs the new pairs
    more = cp.run_campaign(10, 11, out, safety="both", workers=0, **FAKE)
    assert (more.ran, more.skipped) == (12, 8)


def test_interrupted_campaign_keeps_finished_missions(tmp_path):
    out = tmp_path / "i"
    kw = {**FAKE, "runner": interrupting_runner}
    with pytest.raises(KeyboardInterrupt):
        cp.run_campaign(20, 5, out, safety="on", workers=0, **kw)
    kept = cp.load_records(out)
    first_stop = next(i for i in range(20) if fake_generator(5, i)["x"] > 0.6)
    assert first_stop > 0
    assert sorted(r["index"] for r in kept) == list(range(first_stop))
    done = cp.run_campaign(20, 5, out, safety="on", workers=0, **FAKE)
    assert done.skipped == first_stop and done.ran == 20 - first_stop


def test_resume_refuses_another_seed(tmp_path):
    cp.run_campaign(3, 1, tmp_path, safety="on", workers=0, **FAKE)
    with pytest.raises(InvalidInputError, match="seed"):
        cp.run_campaign(3, 2, tmp_path, safety="on", workers=0, **FAKE)
    fresh = cp.run_campaign(3, 2, tmp_path, safety="on", workers=0, resume=False, **FAKE)
    assert fresh.ran == 3


def test_corrupt_middle_line_is_an_error(tmp_path):
    cp.run_campaign(4, 1, tmp_path, safety="on", workers=0, **FAKE)
    path = tmp_path / cp.RESULTS_FILE
    lines = path.read_text().splitlines()
    lines[1] = "{not json"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InvalidInputError, match="line 2"):
        cp.load_records(path)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_missions": 0}, "n_missions"),
        ({"n_missions": 2.5}, "n_missions"),
        ({"seed": -1}, "seed"),
        ({"safety": "maybe"}, "safety"),
        ({"workers": -2}, "workers"),
        ({"workers": True}, "workers"),
        ({"scheduler": ""}, "scheduler"),
        ({"scheduler": 42}, "scheduler"),
    ],
)
def test_bad_arguments_name_themselves(tmp_path, kwargs, name):
    args = {"n_missions": 2, "seed": 0, **kwargs}
    with pytest.raises(InvalidInputError, match=name):
        cp.run_campaign(args.pop("n_missions"), args.pop("seed"), tmp_path, **args, **FAKE)


def test_out_dir_that_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(cp.CampaignError, match="directory"):
        cp.run_campaign(2, 0, f, **FAKE)


def test_missing_dask_extra_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)
    with pytest.raises(cp.CampaignError, match=r"mrs_convex\[dask\]"):
        cp.run_campaign(2, 0, tmp_path, scheduler="tcp://127.0.0.1:1", **FAKE)
    assert not (tmp_path / cp.RESULTS_FILE).exists()


def test_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(cp, "DASK_CONNECT_TIMEOUT", "1s")
    with pytest.raises(cp.CampaignError, match="cannot connect"):
        cp.run_campaign(2, 0, tmp_path, scheduler="tcp://127.0.0.1:9", **FAKE)


def test_summary_counts_by_hand():
    def rec(i, safety, status, **kw):
        base = {
            "index": i,
            "safety": safety,
            "seed": 0,
            "n_robots": 4 + i % 2,
            "expected_failure": False,
            "status": status,
            "success": status == "success",
            "failure": None if status == "success" else "trapped: leg",
            "min_clearance": 0.1,
            "min_boundary": 0.05,
            "min_balance": 0.2,
            "collision_steps": 0,
            "outside_steps": 0,
            "balance_loss_steps": 0,
            "formation_failures": 0,
            "safety_interventions": 0,
            "error": None,
            "wall_time": 1.0,
        }
        base.update(kw)
        return base

    records = [
        rec(0, "on", "success"),
        rec(1, "on", "failure", collision_steps=4, min_clearance=-0.02),
        rec(
            2,
            "on",
            "error",
            error={"type": "SolverError", "package_error": True},
            formation_failures=1,
        ),
        rec(3, "on", "failure", expected_failure=True),
        rec(0, "off", "success", balance_loss_steps=7, min_balance=-0.1, outside_steps=2),
    ]
    s = cp.summarize(records)["settings"]
    on, off = s["on"], s["off"]
    assert (on["missions"], on["success"], on["failure"], on["error"]) == (4, 1, 2, 1)
    assert on["success_rate"] == pytest.approx(0.25)
    assert on["feasible_missions"] == 3
    assert on["feasible_success_rate"] == pytest.approx(1 / 3)
    assert on["expected_failures"] == {"missions": 1, "failed_cleanly": 1, "succeeded": 0}
    assert on["collisions"] == {"missions": 1, "steps": 4}
    assert on["min_clearance"]["min"] == pytest.approx(-0.02)
    assert on["formation_failures"] == {"missions": 1, "total": 1}
    assert on["error_types"] == {"SolverError": 1}
    assert on["failure_reasons"] == {"trapped: leg": 2}
    assert on["success_by_robots"] == {
        "4": {"missions": 2, "success": 1, "rate": 0.5},
        "5": {"missions": 2, "success": 0, "rate": 0.0},
    }
    assert on["wall_time"]["total"] == pytest.approx(4.0)
    assert off["balance_losses"] == {"missions": 1, "steps": 7}
    assert off["outside_object"] == {"missions": 1, "steps": 2}
    assert off["min_balance"]["min"] == pytest.approx(-0.1)
    table = cp.format_summary({"settings": s})
    assert "safety on" in table and "safety off" in table
    assert "1/4" in table  # collisions on: 1 mission, 4 steps


def test_physics_of_on_the_move_missions_split_by_what_their_faults_did():
    """The on-the-move setting's physics counts, split: transition ran / fell back."""

    def rec(i, safety, events, *, holds, slip, fell=False):
        return {
            "index": i,
            "safety": safety,
            "seed": 0,
            "n_robots": 5,
            "expected_failure": False,
            "status": "success",
            "success": True,
            "failure": None,
            "error": None,
            "events": events,
            "physics": {
                "status": "replayed",
                "holds": holds,
                "max_slip": slip,
                "max_tilt": 0.001,
                "t_slip": 3.0 if slip > 0.01 else None,
                "t_tilt": None,
                "fell": fell,
                "lost_robots": [],
            },
            "physics_wall": 1.0,
        }

    moved = {"transition_start": 1, "transition_end": 1, "fault": 2}
    both = {"transition_start": 1, "pause_fallback": 1, "fault": 2}  # a transition ran
    back = {"pause_fallback": 1, "fault": 1}
    records = [
        rec(0, "on-move", moved, holds=True, slip=0.0004),
        rec(1, "on-move", both, holds=False, slip=0.14),
        rec(2, "on-move", back, holds=True, slip=0.0003),
        rec(3, "on-move", {"fault": 1}, holds=True, slip=0.0001),  # never tried (< 3 left)
        rec(0, "on", back, holds=False, slip=0.5, fell=True),  # a pause setting: not split
    ]
    s = cp.summarize(records)["settings"]
    ph = s["on-move"]["physics"]
    assert (ph["replayed"], ph["holds"], ph["slips"]) == (4, 3, 1)
    split = ph["on_the_move"]
    assert split["transition"] == {
        "replayed": 2, "holds": 1, "slips": 1, "tilts": 0, "falls": 0, "lost_support": 0,
        "max_slip": pytest.approx(0.14),
    }  # fmt: skip
    assert split["fallback"]["replayed"] == 1 and split["fallback"]["holds"] == 1
    assert split["fallback"]["max_slip"] == pytest.approx(0.0003)
    assert "on_the_move" not in s["on"]["physics"]
    table = cp.format_summary(cp.summarize(records))
    row = next(line for line in table.splitlines() if "with a transition" in line)
    assert row.split()[-3:] == ["1/2", "1/0/0", "140.0"]
    assert row.split()[-4] == "-"  # the pause setting's column
    # a campaign without on-the-move records has no such rows
    assert "on the move" not in cp.format_summary(cp.summarize(records[-1:]))


def test_failure_classes_drop_numbers_and_lists():
    a = "transport II -> III failed: trapped: local minimum after 10 temporary targets"
    b = "transport II -> III failed: trapped: local minimum after 3 temporary targets"
    assert cp.failure_class(a) == cp.failure_class(b) == "transport II -> III failed: trapped"
    c = "fewer than 3 survivors after robots [1, 2, 5] failed at waypoint II: 2 left"
    d = "fewer than 3 survivors after robots [4] failed at waypoint II: 1 left"
    assert cp.failure_class(c) == cp.failure_class(d)
    assert cp.failure_class(None) == "(none)"


def test_plots_are_written(tmp_path):
    res = cp.run_campaign(
        10,
        2,
        tmp_path,
        safety="both",
        workers=0,
        progress=False,
        generator=fake_generator,
        runner=fake_runner,
        plots=True,
    )
    assert sorted(p.name for p in res.plots) == ["margins.png", "success_by_robots.png"]
    for p in [*res.plots, tmp_path / cp.SUMMARY_FILE]:
        assert p.stat().st_size > 1000
        assert p.stat().st_mode & 0o044  # readable by others (mkstemp alone gives 0600)
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


# -- the real missions ----------------------------------------------------------------------

REAL = {"progress": False, "plots": False}


def test_generated_missions_are_reproducible_and_valid():
    from mrs_convex.geometry import ConvexPolygon
    from mrs_convex.scenario import Scenario

    assert cp.generate_mission(9, 4) == cp.generate_mission(9, 4)
    assert cp.generate_mission(9, 4) != cp.generate_mission(9, 5)
    assert cp.generate_mission(9, 4) != cp.generate_mission(10, 4)
    specs = [cp.generate_mission(9, i) for i in range(150)]
    counts = {s["campaign"]["n_robots"] for s in specs}
    assert counts == set(range(4, 13))
    few = 0
    for s in specs:
        meta, sc = s["campaign"], s["scenario"]
        parsed = Scenario.from_dict(sc)  # a valid scenario document
        n = meta["n_robots"]
        assert parsed.n_robots == n and parsed.kind == "mission"
        failed = sc["faults"][0]["robots"]
        assert len(set(failed)) == len(failed) == meta["n_failed"] >= 1
        assert all(1 <= k <= n for k in failed)
        assert meta["n_survivors"] == n - len(failed)
        assert meta["expected_failure"] == (meta["n_survivors"] < 3)
        few += meta["expected_failure"]
        poly = ConvexPolygon(sc["object"]["vertices"])
        np.testing.assert_allclose(poly.centroid, [0.0, 0.0], atol=1e-9)
        circum = float(np.max(np.linalg.norm(poly.vertices, axis=1)))
        for o in sc["obstacles"]:
            for w in sc["waypoints"]:
                gap = np.linalg.norm(np.subtract(o["position"], w["position"]))
                assert gap >= circum + 0.35 - 1e-9
    assert 5 <= few <= 30  # p_few_survivors = 0.1 of 150


def test_bad_generate_arguments():
    with pytest.raises(InvalidInputError, match="index"):
        cp.generate_mission(0, -1)
    with pytest.raises(InvalidInputError, match="seed"):
        cp.generate_mission("0", 1)
    with pytest.raises(InvalidInputError, match="distribution"):
        cp.generate_mission(0, 1, distribution={"robots": (4, 5)})
    with pytest.raises(InvalidInputError, match="robots"):
        cp.MissionDistribution(robots=(2, 5))


def test_metrics_count_every_violating_step():
    from mrs_convex.geometry import ConvexPolygon

    square = ConvexPolygon([[-2, -2], [2, -2], [2, 2], [-2, 2]])
    move = SimpleNamespace(
        clearance=np.array([0.5, 0.31, 0.2999999, 0.25, 0.29]),  # rho_c = 0.3
        boundary=np.array([0.3, 0.1, -0.01, 0.0, -0.2]),
        balance=np.array([0.5, -0.1, 0.2, -1e-9, 0.3]),
        safety_changed=np.array([False, True, True, False, False]),
    )
    recon = SimpleNamespace(moves={2: move}, min_boundary_margin=-0.2, min_balance_margin=-0.1)
    robots = np.array([[1.0, 0.0], [-1.0, 1.0], [-1.0, -1.0]])
    T = 4
    tr = SimpleNamespace(
        clearance=np.array([np.inf, 0.6, 0.28, 0.4]),
        safety_changed=None,
        robots=np.repeat(robots[None], T, axis=0),
        polygon0=square,
    )
    result = SimpleNamespace(
        params={"reposition": {"rho_c": 0.3}, "transport": {"rho_c": 0.3}},
        stages=[
            SimpleNamespace(kind="formation", result=None),
            SimpleNamespace(kind="reconfiguration", result=recon),
            SimpleNamespace(kind="transport", result=tr),
        ],
        min_boundary_margin=0.5,
        min_balance_margin=0.4,
        events=[SimpleNamespace(kind="reached"), SimpleNamespace(kind="reached")],
        success=False,
        failure="collision",
        t_end=1.5,
    )
    m = cp.mission_metrics(result)
    assert m["steps"] == 5 + T
    assert m["collision_steps"] == 2 + 1  # 0.25 and 0.29 in the move, 0.28 in transport
    assert m["outside_steps"] == 2  # -0.01 and -0.2 (0.0 is on the edge)
    assert m["balance_loss_steps"] == 1  # -0.1 (-1e-9 is within MARGIN_TOL)
    assert m["safety_interventions"] == 2
    assert m["min_clearance"] == pytest.approx(-0.05)
    assert m["min_boundary"] == pytest.approx(-0.2)
    assert m["min_balance"] == pytest.approx(-0.1)
    assert m["events"] == {"reached": 2}
    # a rigid transport with a robot off the object / c_o outside the hull counts every step
    tr.robots = np.repeat(np.array([[2.5, 0.0], [1.0, 1.0], [1.0, -1.0]])[None], T, axis=0)
    m = cp.mission_metrics(result)
    assert m["outside_steps"] == 2 + T and m["balance_loss_steps"] == 1 + T


@pytest.fixture(scope="module")
def real_pool(tmp_path_factory):
    out = tmp_path_factory.mktemp("real")
    return cp.run_campaign(5, 42, out, safety="both", workers=2, **REAL)


def test_real_campaign_is_safe_with_the_filter(real_pool):
    on = [r for r in real_pool.records if r["safety"] == "on"]
    assert len(on) == 5 and real_pool.ran == 10
    for r in on:
        assert r["status"] in ("success", "failure"), r["error"]
        assert r["collision_steps"] == r["outside_steps"] == r["balance_loss_steps"] == 0
        assert r["steps"] > 0 and r["sim_time"] > 0
        assert r["min_clearance"] >= -cp.MARGIN_TOL
        assert r["min_boundary"] >= -cp.MARGIN_TOL
        assert r["min_balance"] >= -cp.MARGIN_TOL
        if r["status"] == "success":
            assert r["events"].get("goal_reached", 0) >= 1


def test_dask_cluster_gives_the_pool_results(real_pool, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        res = cp.run_campaign(
            5, 42, tmp_path, safety="both", scheduler=cluster.scheduler_address, **REAL
        )
        workers = set(client.scheduler_info()["workers"])
    assert len(workers) == 2
    assert res.ran == 10
    assert res.summary["campaign"]["backend"] == "dask"
    assert deterministic(res.records) == deterministic(real_pool.records)


def test_exported_mission_reruns_identically(real_pool, tmp_path, capsys):
    from mrs_convex.cli import main
    from mrs_convex.scenario import load_scenario, run_scenario

    assert (
        main(
            ["campaign", "--missions", "1", "--seed", "42", "--export", "3", "--out", str(tmp_path)]
        )
        == 0
    )
    path = tmp_path / "mission-42-3.toml"
    assert str(path) in capsys.readouterr().out
    run = run_scenario(load_scenario(path), safety=True)
    again = cp.mission_metrics(run.result)
    rec = next(r for r in real_pool.records if r["index"] == 3 and r["safety"] == "on")
    cleaned = cp._clean(again)
    for key, value in cleaned.items():
        assert rec[key] == value, key


def test_few_survivors_fail_cleanly(tmp_path):
    seed = 9
    idx = [i for i in range(60) if cp.generate_mission(seed, i)["campaign"]["expected_failure"]]
    assert idx
    task = cp.MissionTask(seed, idx[0], "on", cp.generate_mission, cp.run_mission_spec)
    rec = cp.evaluate_mission(task)
    assert rec["status"] == "failure" and rec["error"] is None
    assert "fewer than 3 survivors" in rec["failure"]


def test_cli_campaign_small_run(tmp_path, capsys):
    from mrs_convex.cli import main

    argv = [
        "campaign",
        "--missions",
        "2",
        "--seed",
        "5",
        "--workers",
        "0",
        "--safety",
        "on",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "safety on" in out and "success rate" in out
    assert len(cp.load_records(tmp_path)) == 2
    assert (tmp_path / "margins.png").exists() and (tmp_path / "summary.json").exists()
    # resumed: nothing runs again
    assert main(argv) == 0
    assert "ran 0, resumed 2" in capsys.readouterr().out
    # bad arguments: exit code 2, one line on stderr, no traceback
    assert main(["campaign", "--missions", "0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "n_missions" in err and "Traceback" not in err


def dying_runner(spec: dict, safety: bool) -> dict:
    import os

    if spec["x"] > 0.5:
        os._exit(3)  # the worker process dies: BrokenProcessPool in the parent
    return fake_runner(spec, safety)


def test_dead_worker_is_recorded_then_rerun_on_resume(tmp_path):
    kw = {**FAKE, "runner": dying_runner}
    first = cp.run_campaign(6, 4, tmp_path, safety="on", workers=1, **kw)
    assert len(first.records) == 6  # nothing lost: every pair has a record
    dead = [r for r in first.records if (r["error"] or {}).get("infrastructure")]
    assert dead and all(r["status"] == "error" for r in dead)
    assert {r["error"]["type"] for r in dead} == {"BrokenProcessPool"}
    again = cp.run_campaign(6, 4, tmp_path, safety="on", workers=0, **FAKE)
    assert again.ran == len(dead)
    assert not any((r["error"] or {}).get("infrastructure") for r in again.records)


def _without_trajectories(result):
    """A stand-in of a mission result whose stages carry per-step arrays only."""
    stages = []
    for st in result.stages:
        res = st.result
        if st.kind == "reconfiguration":
            moves = {
                k: SimpleNamespace(
                    clearance=m.clearance,
                    boundary=m.boundary,
                    balance=m.balance,
                    safety_changed=m.safety_changed,
                )
                for k, m in res.moves.items()
            }
            res = SimpleNamespace(
                moves=moves,
                min_boundary_margin=res.min_boundary_margin,
                min_balance_margin=res.min_balance_margin,
            )
        elif st.kind == "transport":
            res = SimpleNamespace(
                clearance=res.clearance,
                safety_changed=res.safety_changed,
                robots=res.robots,
                polygon0=res.polygon0,
            )
        stages.append(SimpleNamespace(kind=st.kind, result=res))
    return SimpleNamespace(
        params=result.params,
        stages=stages,
        min_boundary_margin=result.min_boundary_margin,
        min_balance_margin=result.min_balance_margin,
        events=result.events,
        success=result.success,
        failure=result.failure,
        failure_record=result.failure_record,
        t_end=result.t_end,
    )


def test_metrics_read_the_kernel_record_like_the_arrays():
    """mission_metrics reads Trajectory.violations / min_margin: the numbers of the arrays."""
    from mrs_convex.scenario import Scenario, run_scenario

    keys = (
        "steps", "collision_steps", "outside_steps", "balance_loss_steps",
        "min_clearance", "min_boundary", "min_balance", "safety_interventions",
    )  # fmt: skip
    seen_collision = seen_move = False
    for index in (1, 2):  # seed 3: 1 collides in transport (filter off), 2 reconfigures
        scenario = Scenario.from_dict(cp.generate_mission(3, index)["scenario"])
        result = run_scenario(scenario, safety=False, dynamics=False).result
        m = cp.mission_metrics(result)
        ref = cp.mission_metrics(_without_trajectories(result))
        assert {k: m[k] for k in keys} == {k: ref[k] for k in keys}
        seen_collision |= m["collision_steps"] > 0 and m["min_clearance"] < -cp.MARGIN_TOL
        seen_move |= any(st.kind == "reconfiguration" for st in result.stages)
    assert seen_collision and seen_move


def test_summary_pairs_the_modes_time_ratio_by_hand():
    """issue 16's measure: mission time on the move / pause per mission both finished
    with >= 3 survivors, over the transitions and over all; and what each fault did."""

    def rec(i, safety, t, events, success=True, survivors=4):
        return {
            "index": i, "safety": safety, "seed": 0, "n_robots": 5, "expected_failure": False,
            "status": "success" if success else "failure", "success": success,
            "failure": None if success else "trapped: leg", "sim_time": t,
            "n_survivors": survivors, "events": events, "error": None, "wall_time": 1.0,
        }  # fmt: skip

    tr = {"transition_start": 1}
    records = [
        rec(0, "on", 10.0, {}), rec(0, "on-move", 7.0, dict(tr)),  # 0.7, on the move
        rec(1, "on", 10.0, {}), rec(1, "on-move", 9.0, {**tr, "finish_at_rest": 1}),  # 0.9
        rec(2, "on", 10.0, {}), rec(2, "on-move", 12.0, {**tr, "pause_fallback": 1}),  # 1.2
        rec(3, "on", 10.0, {}), rec(3, "on-move", 10.0, {"pause_fallback": 1}),  # refused
        rec(4, "on", 10.0, {}), rec(4, "on-move", 5.0, dict(tr), success=False),  # unpaired
        rec(5, "on", 8.0, {}, survivors=2), rec(5, "on-move", 8.0, {}, survivors=2),
    ]  # fmt: skip
    s = cp.summarize(records)
    assert s["settings"]["on-move"]["transitions"] == {
        "on_the_move": 2, "at_rest": 1, "fell_back": 1, "refused": 1, "none": 1,
    }  # fmt: skip
    assert "transitions" not in s["settings"]["on"]
    r = s["time_ratio"]["on-move / on"]
    assert r["transition"]["n"] == 3 and r["transition"]["median"] == pytest.approx(0.9)
    assert r["transition"]["at_most_0_8"] == 1
    assert r["all"]["n"] == 4 and r["all"]["median"] == pytest.approx(0.95)
    text = cp.format_summary(s)
    assert "median 0.900 where a transition started (n = 3" in text
    assert "2/1/1/1" in text
    assert "time_ratio" not in cp.summarize([rec(0, "on", 10.0, {})])
