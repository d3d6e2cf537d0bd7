"""``campaign --physics mujoco``: every mission replayed in real MuJoCo inside its worker.

One small campaign (2 missions of seed 2026, safety on, 2 pool workers) is run through the
command line once per module; the tests check its records against direct replays of the
exported missions, its summary against its records, resume, Dask, and the missing-MuJoCo
error. With the thesis's kinematic timing these missions slip and fall in MuJoCo (the
instant velocity steps), which the counts must show.
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")  # the physics extra is part of .[test]: runs in CI

from mrs_convex import campaign as cp
from mrs_convex.cli import main
from mrs_convex.exceptions import DependencyError, InvalidInputError
from mrs_convex.physics import ReplayThresholds, replay

SEED, N = 2026, 2
PHYS_KEYS = {
    "engine",
    "status",
    "holds",
    "verdict",
    "max_slip",
    "max_tilt",
    "fell",
    "fell_at",
    "t_slip",
    "t_tilt",
    "lost_robots",
    "max_lost",
    "stages",
    "stages_replayed",
    "samples",
    "physics_steps",
    "error",
}


def _argv(out, n=N, *extra):
    return [
        "campaign",
        "--missions",
        str(n),
        "--seed",
        str(SEED),
        "--safety",
        "on",
        "--dynamics",
        "off",
        "--out",
        str(out),
        "--no-progress",
        *extra,
    ]


@pytest.fixture(scope="module")
def phys_campaign(tmp_path_factory):
    """The CLI end to end: 3 missions, 2 pool workers, --physics mujoco."""
    import io
    from contextlib import redirect_stdout

    out = tmp_path_factory.mktemp("phys") / "camp"
    buf = io.StringIO()
    with redirect_stdout(buf):
        code = main(_argv(out, N, "--workers", "2", "--physics", "mujoco"))
    assert code == 0, buf.getvalue()
    records = sorted(cp.load_records(out), key=lambda r: r["index"])
    summary = json.loads((out / cp.SUMMARY_FILE).read_text())
    return {"out": out, "stdout": buf.getvalue(), "records": records, "summary": summary}


def test_cli_physics_campaign_end_to_end(phys_campaign):
    out, text, records = phys_campaign["out"], phys_campaign["stdout"], phys_campaign["records"]
    assert f"ran {N}, resumed 0" in text
    for row in ("physics: slip > 1 cm", "physics: tilt > 0.5 deg", "physics: fell"):
        assert row in text
    assert (out / "physics.png").stat().st_size > 10_000
    assert [r["index"] for r in records] == list(range(N))
    for r in records:
        assert r["status"] in ("success", "failure"), r["error"]
        p = r["physics"]
        assert set(p) == PHYS_KEYS
        assert p["engine"] == "mujoco" and p["status"] == "replayed" and p["error"] is None
        assert r["physics_wall"] > 0 and r["wall_time"] > r["physics_wall"]
        # the numbers agree with each other and with the thresholds
        th = ReplayThresholds()
        assert (p["t_slip"] is not None) == (p["max_slip"] > th.slip)
        assert (p["t_tilt"] is not None) == (p["max_tilt"] > th.tilt)
        assert p["fell"] == (p["fell_at"] is not None)
        assert p["holds"] == (p["verdict"] == "holds")
        assert p["holds"] == (p["t_slip"] is None and p["t_tilt"] is None and not p["fell"])
        assert 1 <= p["stages_replayed"] <= p["stages"] and p["samples"] > 1
        assert p["max_lost"] == 0 or p["lost_robots"]
    # the thesis's instant velocity steps: the object slips and falls off in MuJoCo
    assert all(r["physics"]["fell"] for r in records)
    info = phys_campaign["summary"]["campaign"]["physics"]
    assert info["engine"] == "mujoco" and info["thresholds"]["slip"] == 0.01


def test_physics_fields_match_a_direct_replay_of_the_exported_mission(
    phys_campaign, tmp_path, capsys
):
    from mrs_convex.scenario import load_scenario, run_scenario

    for rec in phys_campaign["records"]:
        i = rec["index"]
        export = ["campaign", "--seed", str(SEED), "--export", str(i), "--out", str(tmp_path)]
        assert main(export) == 0
        toml = tmp_path / f"mission-{SEED}-{i}.toml"
        if i == 0:  # the user's path: simulate writes log.json, the replay reads it
            run0 = ["simulate", str(toml), "--out", str(tmp_path / "run0"), "--dynamics", "off"]
            assert main(run0) in (0, 1)
            rep = replay(tmp_path / "run0" / "log.json")
        else:
            rep = replay(run_scenario(load_scenario(toml), safety=True, dynamics=False))
        capsys.readouterr()
        p = rec["physics"]
        assert p["verdict"] == rep.verdict
        assert p["holds"] == rep.holds
        assert p["max_slip"] == pytest.approx(rep.max_slip, rel=1e-9, abs=1e-9)
        assert p["max_tilt"] == pytest.approx(rep.max_tilt, rel=1e-9, abs=1e-9)
        assert p["fell_at"] == pytest.approx(rep.fell_at)
        ran = [s for s in rep.stages if s.ran]
        assert p["t_slip"] == pytest.approx(min(s.t_slip for s in ran if s.t_slip is not None))
        assert p["lost_robots"] == sorted({k for s in ran for k in s.lost_robots})
        assert p["max_lost"] == max(s.max_lost for s in ran)
        assert p["samples"] == rep.t.shape[0] and p["physics_steps"] == rep.physics_steps


def test_summary_counts_equal_the_records(phys_campaign):
    records = phys_campaign["records"]
    s = phys_campaign["summary"]["settings"]["on-kinematic"]["physics"]
    ps = [r["physics"] for r in records]
    assert s["checked"] == s["replayed"] == len(records)
    assert s["no_motion"] == s["not_run"] == s["errors"] == 0
    assert s["holds"] == sum(p["holds"] for p in ps)
    assert s["slips"] == sum(p["max_slip"] > 0.01 for p in ps) > 0
    assert s["tilts"] == sum(p["max_tilt"] > 0.5 for p in ps) > 0
    assert s["falls"] == sum(p["fell"] for p in ps) > 0
    assert s["lost_support"] == sum(bool(p["lost_robots"]) for p in ps)
    assert s["max_slip"]["max"] == pytest.approx(max(p["max_slip"] for p in ps))
    assert s["max_tilt"]["median"] == pytest.approx(float(np.median([p["max_tilt"] for p in ps])))
    assert s["wall_time"]["total"] == pytest.approx(sum(r["physics_wall"] for r in records))
    # summarize() of the records gives the same block as the campaign's streamed summary
    assert cp.summarize(records)["settings"]["on-kinematic"]["physics"] == s


def test_resume_reruns_records_without_physics(phys_campaign, tmp_path, capsys):
    out = tmp_path / "camp"
    out.mkdir()
    lines = (phys_campaign["out"] / cp.RESULTS_FILE).read_text().splitlines()
    recs = [json.loads(x) for x in lines]
    stripped = next(r for r in recs if r["index"] == 1)
    stripped.update(physics=None, physics_wall=None)  # as a campaign without --physics
    (out / cp.RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in recs))
    # without the check asked for, the records are complete: nothing runs
    assert main(_argv(out, N, "--workers", "0", "--no-plots")) == 0
    assert f"ran 0, resumed {N}" in capsys.readouterr().out
    # with it, the record without physics is rerun (only that one) and replaces the old one
    assert main(_argv(out, N, "--workers", "0", "--no-plots", "--physics", "mujoco")) == 0
    assert f"ran 1, resumed {N - 1}" in capsys.readouterr().out
    got = sorted(cp.load_records(out), key=lambda r: r["index"])
    det = [{k: v for k, v in r.items() if k not in cp.NONDETERMINISTIC_FIELDS} for r in got]
    want = [
        {k: v for k, v in r.items() if k not in cp.NONDETERMINISTIC_FIELDS}
        for r in phys_campaign["records"]
    ]
    assert det == want
    summary = json.loads((out / cp.SUMMARY_FILE).read_text())["settings"]["on-kinematic"]["physics"]
    assert summary["replayed"] == N


def test_dask_cluster_gives_the_pool_physics_records(phys_campaign, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        res = cp.run_campaign(
            N,
            SEED,
            tmp_path,
            safety="on",
            dynamics="off",
            scheduler=cluster.scheduler_address,
            progress=False,
            plots=False,
            physics="mujoco",
        )
    assert res.ran == N and res.summary["campaign"]["backend"] == "dask"

    def det(rs):
        return [{k: v for k, v in r.items() if k not in cp.NONDETERMINISTIC_FIELDS} for r in rs]

    assert det(res.records) == det(phys_campaign["records"])
    assert res.summary["settings"]["on-kinematic"]["physics"]["falls"] == N


def test_missing_mujoco_is_a_package_error_before_any_mission(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # what an install without the extra sees
    out = tmp_path / "camp"
    with pytest.raises(DependencyError, match=r'pip install "mrs_convex\[physics\]"'):
        cp.run_campaign(
            2, SEED, out, safety="on", dynamics="off", workers=0, physics="mujoco", progress=False
        )
    assert not out.exists()  # nothing ran, nothing was written
    assert main(_argv(out, 2, "--workers", "0", "--physics", "mujoco")) == 2
    err = capsys.readouterr().err
    assert 'pip install "mrs_convex[physics]"' in err and "Traceback" not in err
    assert not out.exists()


def _raising_runner(spec, safety, *, physics="none", **kw):
    raise RuntimeError("boom")


def _plain_runner(spec, safety):
    return {"success": True}


def test_missions_without_motion_and_raising_missions(tmp_path):
    from mrs_convex.scenario import Scenario, run_scenario

    # seed 2026, mission 10: one survivor at waypoint I, the mission stops before moving
    spec = cp.generate_mission(SEED, 10)
    assert spec["campaign"]["expected_failure"]
    run = run_scenario(Scenario.from_dict(spec["scenario"]), safety=True, dynamics=False)
    got = cp.physics_metrics(run)
    assert got["physics"]["status"] == "no motion" and got["physics"]["holds"] is None
    with pytest.raises(InvalidInputError, match="mujoco"):
        cp.physics_metrics(run, "bullet")
    # a mission that raises: recorded as an error, its physics entry "not run"
    res = cp.run_campaign(
        2,
        SEED,
        tmp_path / "raise",
        safety="on",
        dynamics="off",
        workers=0,
        runner=_raising_runner,
        physics="mujoco",
        progress=False,
        plots=False,
    )
    assert [r["physics"]["status"] for r in res.records] == ["not run", "not run"]
    ph = res.summary["settings"]["on-kinematic"]["physics"]
    assert ph["not_run"] == ph["checked"] == 2 and ph["replayed"] == 0
    assert "physics: replayed/no motion/not run/err" in cp.format_summary(res.summary)
    # a runner that cannot do the check is refused before anything runs
    with pytest.raises(InvalidInputError, match="'physics' keyword"):
        cp.run_campaign(
            1, SEED, tmp_path / "plain", workers=0, runner=_plain_runner, physics="mujoco"
        )
    assert not (tmp_path / "plain").exists()
    with pytest.raises(InvalidInputError, match="physics must be one of"):
        cp.run_campaign(1, SEED, tmp_path / "bad", workers=0, physics="bullet")
    # a physics-off campaign has no physics fields, rows or figure
    t = cp.MissionTask(SEED, 10, "on-kinematic", cp.generate_mission, cp.run_mission_spec)
    rec = cp.evaluate_mission(t)
    assert rec["physics"] is None and rec["physics_wall"] is None
    assert "physics" not in cp.summarize([rec])["settings"]["on-kinematic"]
    assert "physics:" not in cp.format_summary(cp.summarize([rec]))
