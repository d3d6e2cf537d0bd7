"""paper_repro's ``fig_5_1_onthemove``: the Fig. 5.1 mission paused vs on the move.

Builds the figure through the paper_repro API (the package's real missions, dynamics and
safety on) and asserts every check and the properties behind them: as the thesis has it
on the move falls back to the pause; in the variant the transition runs, the object never
stops during it, and the mission is faster than paused.
"""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from paper_repro import resolve_names, run_figures
from paper_repro.context import Context
from paper_repro.figs_onthemove import _speed
from paper_repro.registry import EXTRA_FIGURES, THESIS_FIGURES, FigureSpec, all_specs
from paper_repro.runner import schedule
from paper_repro.runs import mode_run

KEY = "fig_5_1_onthemove"


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro_onthemove")
    summary = run_figures(resolve_names([KEY]), out, progress=False)
    return summary, out


def test_the_figure_is_an_extra_in_its_own_group_scheduled_first():
    keys = [s.key for s in all_specs()]
    assert KEY in EXTRA_FIGURES and KEY not in THESIS_FIGURES
    assert keys.index(KEY) >= len(THESIS_FIGURES)
    spec = next(s for s in all_specs() if s.key == KEY)
    assert spec.builder is not None and spec.group_key == KEY
    groups = [
        [s for s in all_specs() if s.group_key == g] for g in {s.group_key for s in all_specs()}
    ]
    assert schedule(groups)[0] == [spec]  # the longest build starts first


def test_schedule_orders_by_total_cost_and_keeps_ties():
    a, b, c = (FigureSpec(k, k) for k in ("a", "b", "c"))
    heavy = FigureSpec("h", "h", cost=5.0)
    assert schedule([[a], [b, c], [heavy]]) == [[heavy], [b, c], [a]]
    assert schedule([[a], [b]]) == [[a], [b]]


def test_every_check_holds_and_the_runs_say_why(built):
    summary, out = built
    e = summary.entries[KEY]
    assert e["status"] == "built", e["reason"]
    failed = {k: e["check_details"][k] for k, ok in e["checks"].items() if not ok}
    assert not failed, failed
    assert e["passed"] is True and len(e["checks"]) >= 12
    m = e["metrics"]
    lit, var = m["Fig. 5.1"], m["variant"]
    # the thesis's faults at II: on the move falls back, the two runs are one mission
    assert lit["on_the_move"]["pause_fallbacks"] and not lit["on_the_move"]["transitions"]
    assert lit["on_the_move"]["t_end"] == pytest.approx(lit["pause"]["t_end"])
    # the variant: one transition, no fallback, the object never stops in it, faster
    move = var["on_the_move"]
    assert len(move["transitions"]) == 1 and not move["pause_fallbacks"]
    assert min(move["min_speed_in_transitions"]) > 1e-3
    assert move["t_end"] < var["pause"]["t_end"]
    for mode in ("pause", "on_the_move"):
        assert all(v >= -1e-9 for v in var[mode]["margins"].values()), var[mode]["margins"]
    assert {"friction_reserve", "zmp_margin", "drive_reserve"} <= set(move["margins"])
    assert (out / f"{KEY}.png").stat().st_size > 50_000
    data = json.loads((out / "events.json").read_text())
    assert data[KEY]["passed"] is True and data[KEY]["scenario"] == "fig_5_1_onthemove.toml"


def test_speed_series_reads_each_stage_kind():
    """Transport / transition from the centroid per step; a reconfiguration holds still."""
    t = np.array([0.0, 0.5, 1.0])
    leg = SimpleNamespace(t=t, centroid=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]]))
    moving = SimpleNamespace(t=t + 3.0, centroid=np.array([[1.0, 2.0], [1.0, 2.5], [1.0, 3.0]]))
    mission = SimpleNamespace(
        stages=[
            SimpleNamespace(kind="formation", result=None, t0=0.0, t1=0.0),
            SimpleNamespace(kind="transport", result=leg, t0=0.0, t1=1.0),
            SimpleNamespace(kind="reconfiguration", result=None, t0=1.0, t1=3.0),
            SimpleNamespace(kind="transition", result=moving, t0=3.0, t1=4.0),
        ]
    )
    ts, vs = _speed(mission)
    # each step's speed at both of its ends (flat over the step), time-ordered
    assert ts.tolist() == [0.0, 0.5, 0.5, 1.0, 1.0, 3.0, 3.0, 3.5, 3.5, 4.0]
    assert vs.tolist() == [2.0, 2.0, 4.0, 4.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]


def test_mode_run_refuses_an_unknown_mode(tmp_path):
    with pytest.raises(ValueError, match="pause"):
        mode_run(Context(out_dir=tmp_path), "fig_5_1_onthemove", "stop")
