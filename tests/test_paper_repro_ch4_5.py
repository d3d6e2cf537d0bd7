"""The chapter 4-5 scenario figures (transport resumption, the mission, the safety rerun).

Runs the builders through the paper_repro API into a temporary folder (one run, shared
memoised results) and asserts that every narrated check of every figure holds.
"""

from __future__ import annotations

import json

import pytest

from paper_repro import resolve_names, run_figures
from paper_repro.registry import REPORTED_EVENT_KINDS

#: The figures of this part of the reproduction.
CH4_5 = [
    "fig_4_2",
    "fig_4_3",
    "fig_4_4",
    "fig_4_5",
    "fig_5_1",
    "fig_5_2",
    "fig_5_3",
    "fig_5_4",
    "fig_5_1_safety",
]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro_ch4_5")
    summary = run_figures(resolve_names(CH4_5), out, progress=False)
    return summary, out


@pytest.mark.parametrize("key", CH4_5)
def test_figure_is_built_and_every_check_holds(built, key):
    summary, out = built
    e = summary.entries[key]
    assert e["status"] == "built", (key, e["reason"])
    assert e["checks"], key
    failed = {k: e["check_details"][k] for k, ok in e["checks"].items() if not ok}
    assert not failed, (key, failed)
    assert e["passed"] is True
    assert (out / f"{key}.png").stat().st_size > 10_000


def test_events_json_reports_the_narrated_events(built):
    _, out = built
    data = json.loads((out / "events.json").read_text())
    for key in CH4_5:
        for ev in data[key]["events"]:
            assert ev["kind"] in REPORTED_EVENT_KINDS
            assert ev["robot"] == "mrs" or isinstance(ev["robot"], int)
    kinds = {ev["kind"] for ev in data["fig_4_2"]["events"]}
    assert {"local_minimum", "temporary_target", "escaped", "goal_reached"} <= kinds
    m = data["fig_5_1"]
    assert sorted(e["robot"] for e in m["events"] if e["kind"] == "fault") == [1, 4, 5, 6, 7, 8]
    by3 = [e["by"] for e in m["events"] if e["kind"] == "local_minimum" and e["robot"] == 3]
    by9 = [e["by"] for e in m["events"] if e["kind"] == "local_minimum" and e["robot"] == 9]
    assert by3 == [["F"]]
    assert len(by9) == 1 and {"E", "robot 4"} <= set(by9[0])
    assert m["order"] == [2, 3, 9, 10]


def test_transport_figures_start_where_chapter_3_ended(built):
    summary, _ = built
    for key, base in (("fig_4_2", "fig_3_8"), ("fig_4_4", "fig_3_11"), ("fig_4_5", "fig_3_12")):
        assert summary.entries[key]["checks"][f"starts_from_final_formation_of_{base}"]
