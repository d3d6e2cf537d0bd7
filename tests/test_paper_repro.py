"""The paper_repro framework and the figures computed from geometry and force laws.

Runs the builders through the module API into a temporary folder and asserts that every
narrated check holds, that events.json / report.md have their documented form, and that
the command line selects figures and rejects unknown names.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace

import numpy as np
import pytest

from paper_repro import FigureResult, NotBuilt, all_specs, resolve_names, run_figures
from paper_repro.__main__ import main
from paper_repro.registry import REPORTED_EVENT_KINDS, THESIS_FIGURES, FigureSpec

#: The figures of this part of the reproduction (geometry, force laws, formations).
COMPUTED = [
    "fig_1_1",
    "fig_2_1",
    "fig_2_2",
    "fig_2_3",
    "fig_2_4",
    "fig_2_5",
    "fig_2_6",
    "fig_3_1",
    "fig_3_4",
    "fig_3_7",
    "fig_4_1",
]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    summary = run_figures(resolve_names(COMPUTED), out, progress=False)
    return summary, out


def test_registry_has_every_thesis_figure_in_order():
    keys = [s.key for s in all_specs()]
    assert keys[: len(THESIS_FIGURES)] == list(THESIS_FIGURES)
    assert len(THESIS_FIGURES) == 28
    assert {"fig_1_1", "fig_3_12", "fig_5_4"} <= set(keys)
    for key in COMPUTED:
        assert next(s for s in all_specs() if s.key == key).builder is not None, key


def test_computed_figures_build_and_every_check_holds(built):
    summary, out = built
    assert summary.ok, summary.failed
    for key in COMPUTED:
        e = summary.entries[key]
        assert e["status"] == "built", (key, e["reason"])
        assert e["checks"] and all(e["checks"].values()), (key, e["check_details"])
        assert e["passed"] is True
        png = out / f"{key}.png"
        assert png.stat().st_size > 10_000
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(out.glob(".*.tmp")), "atomic writes left temporary files"


def test_events_json_schema(built):
    _, out = built
    data = json.loads((out / "events.json").read_text())
    assert set(COMPUTED) <= set(data)
    for key, e in data.items():
        assert re.fullmatch(r"fig_\d_\d+(_\w+)?", key)
        assert isinstance(e["events"], list)
        for ev in e["events"]:
            assert set(ev) == {"kind", "robot", "t", "by"}
            assert ev["kind"] in REPORTED_EVENT_KINDS
            assert ev["robot"] == "mrs" or isinstance(ev["robot"], int)
            assert isinstance(ev["by"], list)
        assert all(isinstance(v, bool) for v in e["checks"].values())
        assert e["passed"] == (
            e["status"] == "built" and bool(e["checks"]) and all(e["checks"].values())
        )
    # scenario figures name their TOML file, which exists and loads through the package
    from mrs_convex.scenario import load_scenario
    from paper_repro.context import SCENARIOS_DIR

    for key in COMPUTED:
        scen = data[key]["scenario"]
        if key in ("fig_1_1", "fig_3_7"):
            assert scen is None  # diagrams: no data
        else:
            assert scen == f"{key}.toml"
            load_scenario(SCENARIOS_DIR / scen)


def test_report_lists_every_figure_with_image_and_checks(built):
    summary, out = built
    text = (out / "report.md").read_text()
    for key in COMPUTED:
        assert f"## {key}" in text
        assert f"![{key}]({key}.png)" in text
        for name in summary.entries[key]["checks"]:
            assert f"`{name}`" in text
    assert f"{len(COMPUTED)} / {len(COMPUTED)} figures reproduced" in text


def test_formation_checks_use_the_solver_independent_residual(built):
    summary, _ = built
    for key, n in (("fig_2_4", 12), ("fig_2_5", 6), ("fig_2_6", 4)):
        checks = summary.entries[key]["checks"]
        assert set(checks) >= {
            "all_robots_inside",
            "centroids_coincide",
            "pairwise_at_least_d_r",
            "solver_residual_check",
        }
        assert f"{n} robots" in summary.entries[key]["check_details"]["object_and_team_size"]


def test_only_builds_just_that_figure_and_keeps_other_entries(tmp_path, capsys):
    assert main(["--only", "fig_2_3", "--out", str(tmp_path), "--no-progress"]) == 0
    assert [p.name for p in tmp_path.glob("*.png")] == ["fig_2_3.png"]
    assert main(["--only", "3.1,4_1", "--out", str(tmp_path), "--no-progress"]) == 0
    assert sorted(p.name for p in tmp_path.glob("*.png")) == [
        "fig_2_3.png",
        "fig_3_1.png",
        "fig_4_1.png",
    ]
    data = json.loads((tmp_path / "events.json").read_text())
    assert set(data) == {"fig_2_3", "fig_3_1", "fig_4_1"}  # earlier entry kept
    assert "total" in capsys.readouterr().out


def test_unknown_only_name_is_a_usage_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--only", "fig_9_9", "--out", str(tmp_path)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unknown figure(s) 'fig_9_9'" in err and "fig_3_12" in err
    assert not (tmp_path / "events.json").exists()


def test_not_built_and_broken_builders_fail_the_run(tmp_path):
    def missing(ctx):
        raise NotBuilt("mrs_convex.nothing is not available yet")

    def broken(ctx):
        raise RuntimeError("boom")

    specs = [
        FigureSpec("fig_5_2", "t", missing),
        FigureSpec("fig_5_3", "t", broken),
        FigureSpec("fig_5_4", "t", None),
    ]
    summary = run_figures(specs, tmp_path, progress=False)
    assert not summary.ok and summary.failed == ["fig_5_2", "fig_5_3", "fig_5_4"]
    e = summary.entries
    assert e["fig_5_2"]["reason"] == "mrs_convex.nothing is not available yet"
    assert e["fig_5_3"]["reason"] == "error: RuntimeError: boom"
    assert e["fig_5_4"]["reason"].startswith("no builder registered")
    assert all(x["status"] == "not built" and x["passed"] is False for x in e.values())
    assert not list(tmp_path.glob("*.png"))
    assert "not built: mrs_convex.nothing" in (tmp_path / "report.md").read_text()


def test_a_failed_check_is_reported_and_fails_the_run(tmp_path):
    from paper_repro.draw import new_figure
    from paper_repro.registry import Checks

    def wrong(ctx):
        fig, _ = new_figure()
        c = Checks()
        c.add("holds", True)
        c.add("does_not_hold", False, "measured 1.0")
        return FigureResult(fig, c, events=[{"kind": "reached", "robot": 2, "t": 1.0}])

    summary = run_figures([FigureSpec("fig_5_2", "t", wrong)], tmp_path, progress=False)
    e = summary.entries["fig_5_2"]
    assert e["status"] == "built" and e["passed"] is False and not summary.ok
    assert e["events"] == [{"kind": "reached", "robot": 2, "t": 1.0, "by": []}]
    assert "| `does_not_hold` | ❌ | measured 1.0 |" in (tmp_path / "report.md").read_text()


def test_fig_2_2_check_catches_a_wrong_distance_function(tmp_path, monkeypatch):
    import mrs_convex.geometry as geometry

    true = geometry.edge_distance
    monkeypatch.setattr(geometry, "edge_distance", lambda a, b, c: 1.01 * true(a, b, c))
    e = run_figures(resolve_names(["fig_2_2"]), tmp_path, progress=False).entries["fig_2_2"]
    assert e["checks"]["drawn_d_ce_is_library_edge_distance"] is False
    assert e["passed"] is False


def test_fig_3_1_check_catches_a_wrong_force_law(tmp_path, monkeypatch):
    import mrs_convex.iapf as iapf

    true = iapf.robot_forces

    def flipped(*args, **kwargs):
        f = true(*args, **kwargs)
        e1 = -f.rep_e1  # pushing toward the edge instead of toward c_o
        total = f.total - 2 * f.rep_e1
        return replace(f, rep_e1=e1, total=total, command=iapf.cap_speed(total, 10.0))

    monkeypatch.setattr(iapf, "robot_forces", flipped)
    e = run_figures(resolve_names(["fig_3_1"]), tmp_path, progress=False).entries["fig_3_1"]
    assert e["checks"]["rep_e1_matches_equation"] is False
    assert e["checks"]["arrows_sum_to_resultant"] is True  # the sum is still consistent
    assert np.isclose(e["metrics"]["magnitudes"]["rep_e1"], 14.3385, atol=1e-3)


def test_parallel_run_matches_sequential_checks(tmp_path):
    specs = resolve_names(["fig_2_3", "fig_3_7", "fig_4_1"])
    par = run_figures(specs, tmp_path, progress=False, jobs=2)
    assert par.ok and list(par.entries) == ["fig_2_3", "fig_3_7", "fig_4_1"]
    for key, e in par.entries.items():
        assert e["passed"] and (tmp_path / f"{key}.png").is_file()
