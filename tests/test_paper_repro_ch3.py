"""The chapter 3 scenario figures (Fig. 3.2, 3.3, 3.5, 3.6, 3.8-3.12) of paper_repro.

Runs the builders through the module API into a temporary folder (one run, so the
formations of Fig. 2.4-2.6 and the reconfiguration runs are computed once) and asserts
that every narrated check holds, that events.json records the narrative, and that the
reconfiguration runs shared with chapter 4 keep their documented memo keys and shape.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from paper_repro import resolve_names, run_figures
from paper_repro.context import Context

CH3 = [
    "fig_3_2",
    "fig_3_3",
    "fig_3_5",
    "fig_3_6",
    "fig_3_8",
    "fig_3_9",
    "fig_3_10",
    "fig_3_11",
    "fig_3_12",
]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro_ch3")
    summary = run_figures(resolve_names(CH3), out, progress=False)
    return summary, out


def test_every_ch3_figure_builds_and_every_check_holds(built):
    summary, out = built
    for key in CH3:
        e = summary.entries[key]
        assert e["status"] == "built", (key, e["reason"])
        failed = {k: e["check_details"][k] for k, ok in e["checks"].items() if not ok}
        assert e["checks"] and not failed, (key, failed)
        assert e["passed"] is True
        assert (out / f"{key}.png").stat().st_size > 10_000
    assert summary.ok, summary.failed


def _events(entry, kind, robot=None):
    return [e for e in entry["events"] if e["kind"] == kind and robot in (None, e["robot"])]


def test_events_json_carries_the_narrative(built):
    _, out = built
    data = json.loads((out / "events.json").read_text())
    e38 = data["fig_3_8"]
    assert e38["order"] == [2, 4, 7, 9, 11, 12]
    assert e38["travel"]["7"] < 0.05 and e38["travel"]["12"] < 0.05
    assert sorted(e["robot"] for e in _events(e38, "fault")) == [1, 3, 5, 6, 8, 10]
    assert _events(e38, "local_minimum", 4)[0]["by"] == ["C"]
    assert {"A", "B"} <= set(_events(e38, "local_minimum", 11)[0]["by"])
    assert not _events(e38, "local_minimum", 2) and not _events(e38, "local_minimum", 9)
    e312 = data["fig_3_12"]
    assert e312["order"] == [3, 4, 1]
    first = _events(e312, "deferred")[0]
    assert first["robot"] == 1 and "robot 4" in first["by"]
    e311 = data["fig_3_11"]
    assert "B" in _events(e311, "local_minimum", 1)[0]["by"]
    assert not _events(e311, "local_minimum", 6)
    for key in ("fig_3_2", "fig_3_3"):
        kinds = [e["kind"] for e in data[key]["events"] if e["robot"] == 1]
        assert kinds[:2] == ["local_minimum", "temporary_target"], (key, kinds)


def test_reconfiguration_runs_are_shared_under_documented_memo_keys(tmp_path):
    from paper_repro.figs_ch3 import reconfiguration_run

    ctx = Context(out_dir=Path(tmp_path))
    for key, n, failed in (("fig_3_12", 4, (2,)),):
        run = reconfiguration_run(ctx, key)
        assert ctx.memo(f"run:{key}", lambda: None) is run  # the documented key
        res = run.result
        assert res.final_positions.shape == (n, 2) and tuple(res.failed) == failed
        assert list(res.robot_ids) == list(range(1, n + 1))
        assert [o.failed_robot for o in res.failed_obstacles] == list(failed)
        # the start is the chapter-2 formation (memoised under its own key)
        form = ctx.memo("formation:fig_2_6", lambda: None)
        np.testing.assert_allclose(res.start_positions, form.formation.positions)
