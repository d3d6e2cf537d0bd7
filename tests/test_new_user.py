"""Defects found by using the package as a new user would (issue 14, items 3-7)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mrs_convex import InvalidInputError, MotionParams, ScenarioError
from mrs_convex.cli import MANIFEST, build_parser, main
from mrs_convex.params import DEFAULT_MAX_STEPS, FormationParams
from mrs_convex.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def _scenario(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


TRANSPORT = """
name = "typo"
kind = "transport"
[object]
vertices = [[-1.5, -1.0], [1.5, -1.0], [1.5, 1.0], [-1.5, 1.0]]
[robots]
count = 4
[[waypoints]]
position = [0, 0]
[[waypoints]]
position = [1, 0]
"""


# -- 3. a typo in dt -------------------------------------------------------------------------


def test_a_step_budget_above_the_limit_is_refused_naming_dt_max_time_and_steps():
    with pytest.raises(InvalidInputError) as info:
        MotionParams(dt=1e-9)
    msg = str(info.value)
    assert "dt = 1e-09" in msg and "max_time = 30" in msg
    assert "30,000,000,000" in msg and "max_steps = 1,000,000" in msg
    assert DEFAULT_MAX_STEPS == 1_000_000
    # at the limit is fine; one step more is not; raising the limit explicitly is allowed
    assert MotionParams(dt=3e-5, max_time=30.0).max_steps == DEFAULT_MAX_STEPS
    with pytest.raises(InvalidInputError, match="1,000,001"):
        MotionParams(dt=1e-3, max_time=1000.001)
    assert MotionParams(dt=1e-9, max_time=30.0, max_steps=3 * 10**10).dt == 1e-9
    with pytest.raises(InvalidInputError, match="max_steps"):
        MotionParams(max_steps=0)
    with pytest.raises(InvalidInputError, match="max_steps"):
        MotionParams().replace(max_time=1e6)


def test_a_scenario_with_a_dt_typo_is_refused_before_anything_runs(tmp_path, capsys):
    path = _scenario(tmp_path, TRANSPORT + "[motion]\ndt = 1e-9\n")
    with pytest.raises(ScenarioError, match=r"\[motion\].*30,000,000,000"):
        load_scenario(path)
    out = tmp_path / "out"
    assert main(["simulate", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "dt = 1e-09" in err and "max_steps" in err and "Traceback" not in err
    assert not out.exists()
    # the limit is raised explicitly in the file: accepted (not run here)
    raised = _scenario(tmp_path, TRANSPORT + "[motion]\ndt = 1e-9\nmax_steps = 30000000000\n")
    assert load_scenario(raised).motion.max_steps == 3 * 10**10


def test_the_mission_time_limit_has_a_step_budget_too():
    from mrs_convex import ConvexPolygon
    from mrs_convex.mission import run_mission

    poly = ConvexPolygon([[-1.5, -1.0], [1.5, -1.0], [1.5, 1.0], [-1.5, 1.0]])
    with pytest.raises(InvalidInputError, match=r"mission max_time = 1e\+06 s .* 500,000,000"):
        run_mission(poly, [[0, 0], [1, 0]], n_robots=3, max_time=1e6, dynamics=None)


# -- 4. bench without a kind ---------------------------------------------------------------


def test_bench_kind_defaults_to_all():
    assert build_parser().parse_args(["bench", "--quick"]).kind == "all"
    assert build_parser().parse_args(["bench", "safety"]).kind == "safety"


def test_bench_campaign_memory_reports_peak_memory(tmp_path, capsys):
    out = tmp_path / "mem.json"
    assert main(["bench", "campaign-memory", "--sizes", "50,400", "--json", str(out)]) == 0
    table = capsys.readouterr().out
    assert "heap peak MB" in table
    report = json.loads(out.read_text())
    rows = report["rows"]
    assert [r["missions"] for r in rows] == [50, 400]
    for r in rows:
        assert 0 < r["heap_peak"] < 64 * 2**20 and r["rss_peak"] >= r["rss_start"] > 0
        assert r["task_list"] > 0


# -- 5. reconfiguration scenario: the mission's margin rule ---------------------------------

RECONF = """
name = "issue14-reconfiguration"
kind = "reconfiguration"
[object]
vertices = [[-3.1, -2.2], [2.9, -2.5], [3.8, 0.9], [1.0, 3.1], [-2.9, 2.2]]
[robots]
count = 7
failed = [3]
"""


def test_new_formation_margin_is_one_rule():
    base = FormationParams()
    assert base.margin == 0.0  # the initial formation: Eq. 2.8 exactly
    assert base.for_reconfiguration().margin == base.r == 0.1
    assert FormationParams(margin=0.25).for_reconfiguration().margin == 0.25
    assert FormationParams(margin=0.05, r=0.2).for_reconfiguration().margin == 0.2


def test_reconfiguration_scenario_without_formation_table_succeeds(tmp_path, capsys):
    path = _scenario(tmp_path, RECONF)
    out = tmp_path / "o"
    rc = main(["simulate", str(path), "--out", str(out), "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "SUCCESS" in text
    import numpy as np

    log = json.loads((out / "log.json").read_text())
    spots = np.asarray(log["result"]["spots"], dtype=float)
    assert spots.shape == (6, 2)
    # every new spot keeps a body radius r = 0.1 m inside the object (margin 0 put them
    # on the boundary, where the edge field stopped the robots short)
    poly = load_scenario(path).polygon
    assert float(np.min(poly.boundary_distance(spots))) >= 0.1 - 1e-6


# -- 6. simulate --out holds one run -------------------------------------------------------


def test_simulate_into_the_same_dir_replaces_the_previous_run(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["simulate", str(EXAMPLES / "formation.toml"), "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    first = set(os.listdir(out))
    assert {"formation.png", "log.json", "summary.txt", MANIFEST} <= first
    assert main(["simulate", str(EXAMPLES / "transport.toml"), "--out", str(out),
                 "--no-progress"]) == 0  # fmt: skip
    second = set(os.listdir(out))
    assert "formation.png" not in second  # the first run's figure is gone
    assert "transport.png" in second
    manifest = json.loads((out / MANIFEST).read_text())
    assert set(manifest["files"]) | {MANIFEST} == second
    assert manifest["scenario"].endswith("transport.toml")
    assert json.loads((out / "log.json").read_text())["kind"] == "transport"
    capsys.readouterr()


def test_simulate_refuses_a_foreign_non_empty_dir_without_force(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my own file")
    argv = ["simulate", str(EXAMPLES / "formation.toml"), "--out", str(out), "--no-progress"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "not empty" in err and "--force" in err
    assert os.listdir(out) == ["notes.txt"]
    assert main([*argv, "--force"]) == 0
    assert (out / "notes.txt").read_text() == "my own file"  # never removed
    assert "notes.txt" not in json.loads((out / MANIFEST).read_text())["files"]
    # a manifest naming a path outside DIR never removes it
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    (out / MANIFEST).write_text(json.dumps({"files": ["../victim.txt", str(victim)]}))
    assert main(argv) == 0
    assert victim.read_text() == "keep"
    capsys.readouterr()


# -- 7. the library does not print -------------------------------------------------------------

WARN = """
import json, logging, sys
{setup}
from mrs_convex import campaign
path = sys.argv[1]
with open(path, "w") as fh:
    fh.write(json.dumps({{"index": 0, "safety": "on"}}) + "\\n" + '{{"index": 1, "saf')
assert len(campaign.load_records(path)) == 1  # logs a warning about the torn last line
"""


@pytest.mark.parametrize("configured", [False, True])
def test_package_warnings_reach_stderr_only_when_logging_is_configured(tmp_path, configured):
    setup = "logging.basicConfig()" if configured else ""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    run = subprocess.run(
        [sys.executable, "-c", WARN.format(setup=setup), str(tmp_path / "r.jsonl")],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
    )
    assert run.returncode == 0, run.stderr
    if configured:
        assert "torn last line" in run.stderr  # the warning exists and is logged
    else:
        assert run.stderr == ""


# -- found by a second new-user trial --------------------------------------------------------


def test_animate_on_a_formation_scenario_is_refused_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "anim"
    argv = ["simulate", str(EXAMPLES / "formation.toml"), "--out", str(out), "--animate",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    assert "no motion to animate" in capsys.readouterr().err
    assert not out.exists()


def test_simulate_refuses_an_unwritable_out_before_the_run(capsys):
    argv = ["simulate", str(EXAMPLES / "transport.toml"), "--out", "/proc/mrs_convex_nope",
            "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "cannot write in /proc" in err and "Traceback" not in err


def test_solve_refuses_an_unknown_plot_format_before_solving(tmp_path, capsys):
    obj = tmp_path / "tri.json"
    obj.write_text(json.dumps({"vertices": [[0, 0], [4, 0], [0, 4]]}))
    plot = tmp_path / "out.txt"
    assert main(["solve", str(obj), "--robots", "4", "--plot", str(plot)]) == 2
    captured = capsys.readouterr()
    assert "unknown figure format 'txt'" in captured.err and "png" in captured.err
    assert "objective" not in captured.out  # refused before the solve
    assert not plot.exists()


def test_physics_files_written_into_a_simulate_dir_are_listed_and_replaced(tmp_path, capsys):
    pytest.importorskip("mujoco")
    out = tmp_path / "run"
    base = ["--out", str(out), "--no-progress"]
    assert main(["simulate", str(EXAMPLES / "transport.toml"), *base]) == 0
    main(["physics", str(out / "log.json"), "--out", str(out), "--no-plots"])
    listed = set(json.loads((out / MANIFEST).read_text())["files"])
    assert {"physics.json", "physics.txt"} <= listed
    assert main(["simulate", str(EXAMPLES / "formation.toml"), *base]) == 0
    left = set(os.listdir(out))
    assert "physics.json" not in left and "physics.txt" not in left
    capsys.readouterr()
