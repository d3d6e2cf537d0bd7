"""paper_repro's ``fig_5_1_physics``: the first leg of Fig. 5.1 in MuJoCo, both timings.

Builds the figure through the paper_repro API (real MuJoCo, no mock) and asserts every
check: the thesis's timing slips over 1 cm in its first steps and the slab falls before
II; the dynamics-aware leg reaches II and holds. Without MuJoCo the figure is reported
as not built, naming the install command.
"""

from __future__ import annotations

import json
import sys

import pytest

from paper_repro import resolve_names, run_figures
from paper_repro.registry import EXTRA_FIGURES, THESIS_FIGURES, all_specs

KEY = "fig_5_1_physics"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro_physics")
    summary = run_figures(resolve_names([KEY]), out, progress=False)
    return summary, out


def test_the_figure_is_an_extra_after_the_thesis_figures():
    keys = [s.key for s in all_specs()]
    assert KEY in EXTRA_FIGURES and KEY not in THESIS_FIGURES
    assert keys.index(KEY) >= len(THESIS_FIGURES)
    assert next(s for s in all_specs() if s.key == KEY).builder is not None


def test_every_check_holds_and_the_numbers_say_why(built):
    summary, out = built
    e = summary.entries[KEY]
    assert e["status"] == "built", e["reason"]
    failed = {k: e["check_details"][k] for k, ok in e["checks"].items() if not ok}
    assert not failed, failed
    assert e["passed"] is True and len(e["checks"]) >= 8
    m = e["metrics"]
    # the thesis's first step is 0 -> 10 m/s in 2 ms: slip over 1 cm at once, then a fall
    assert m["thesis"]["t_slip"] <= 0.01 and m["thesis"]["fell_at"] < m["thesis"]["leg_time"]
    assert m["thesis"]["max_accel"] > 100 * 9.81 * 0.5
    # the dynamic leg: within eta mu g, reaches II, slip well under 1 cm
    assert m["dynamic"]["success"] and not m["dynamic"]["fell"]
    assert m["dynamic"]["max_accel"] <= 0.75 * 0.5 * 9.81 + 1e-6
    assert m["dynamic"]["max_slip"] < 0.01
    assert (out / f"{KEY}.png").stat().st_size > 50_000
    data = json.loads((out / "events.json").read_text())
    assert data[KEY]["passed"] is True


def test_without_mujoco_the_figure_is_not_built_and_says_how_to_install(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # what an install without the extra sees
    summary = run_figures(resolve_names([KEY]), tmp_path, progress=False)
    e = summary.entries[KEY]
    assert e["status"] == "not built" and not summary.ok
    assert 'pip install "mrs_convex[physics]"' in e["reason"]
