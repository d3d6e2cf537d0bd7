"""Figures and the GIF: they draw what the run logged, and files are written atomically."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mrs_convex import plotting
from mrs_convex.geometry import ConvexPolygon
from mrs_convex.scenario import ScenarioRun, load_scenario, run_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def run() -> ScenarioRun:
    return run_scenario(load_scenario(EXAMPLES / "small_mission.toml"), safety=False)


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def test_plotting_imports_matplotlib_lazily() -> None:
    code = (
        "import sys, mrs_convex.plotting, mrs_convex.scenario; "
        "print('matplotlib' in sys.modules, 'cvxpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_run_figures_of_a_mission(run: ScenarioRun, tmp_path: Path) -> None:
    figs = plotting.run_figures(run)
    assert set(figs) == {
        "formation",
        "mission",
        "reconfiguration_t_0_400_s",
        "forces_reposition_t_0_400_s",
        "forces_transport",
    }
    from PIL import Image

    for stem, fig in figs.items():
        path = plotting.save_figure(fig, tmp_path / f"{stem}.png", dpi=60)
        with Image.open(path) as im:
            assert im.format == "PNG" and min(im.size) > 100
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{s}.png" for s in figs)


def test_mission_figure_shows_waypoints_obstacles_and_the_failed_robot(run: ScenarioRun) -> None:
    fig = plotting.mission_figure(run)
    (ax,) = fig.axes
    texts = _texts(ax)
    assert {"I", "II", "A"} <= set(texts)
    assert ax.get_aspect() == 1.0
    # robot 2 failed: a black marker at its failure position, numbered 2
    pos = run.result.failed_obstacles[0].position
    black = [
        c
        for c in ax.collections
        if len(c.get_offsets())
        and np.allclose(c.get_facecolor()[0][:3], 0.0)
        and np.any(np.all(np.isclose(np.asarray(c.get_offsets()), pos), axis=1))
    ]
    assert black, "failed robot not drawn black at its position"
    labels = ax.get_legend().get_texts()
    assert {"failed robot", "waypoint", "obstacle"} <= {t.get_text() for t in labels}
    # every robot of the start formation is numbered
    assert {str(k) for k in run.result.robot_ids} <= set(texts)


def test_transport_force_plot_is_the_logged_magnitude(run: ScenarioRun) -> None:
    figs = plotting.force_figures(run)
    ax = figs["forces_transport"].axes[0]
    legs = [s.result for s in run.result.stages if s.kind == "transport"]
    line = ax.get_lines()[0]
    y = np.concatenate([leg.magnitude for leg in legs])
    x = np.concatenate([leg.t for leg in legs])
    # leg I -> II was paused by the fault: both parts are on one panel
    ok = np.isfinite(line.get_xdata())
    np.testing.assert_allclose(line.get_ydata()[ok], y)
    np.testing.assert_allclose(line.get_xdata()[ok], x)
    assert np.count_nonzero(~ok) == len(legs) - 1  # a gap where the leg was paused
    # the fault is marked
    assert "fault" in {t.get_text() for t in ax.get_legend().get_texts()}


def test_force_magnitude_marks_events_on_the_curve() -> None:
    from mrs_convex.events import Event

    _fig, ax = plotting.new_figure()
    t = np.linspace(0, 1, 11)
    mag = 10 * (1 - t)
    ev = [Event("local_minimum", 3, 0.5, by=("A",)), Event("escaped", 3, 2.0)]
    plotting.draw_force_magnitude(ax, t, mag, events=ev)
    marks = [ln for ln in ax.get_lines() if ln.get_label() == "local minimum"]
    assert len(marks) == 1
    assert marks[0].get_ydata()[0] == pytest.approx(5.0)  # on the curve at t = 0.5
    assert not [ln for ln in ax.get_lines() if ln.get_label() == "back to real target"]
    assert "trap: A" in _texts(ax)


def test_formation_figure_numbers_robots_and_marks_centroids() -> None:
    poly = ConvexPolygon([[0, 0], [4, 0], [4, 3], [0, 3]])
    q = np.array([[1, 1], [3, 1], [3, 2], [1, 2]], dtype=float)
    fig = plotting.formation_figure(poly, q)
    (ax,) = fig.axes
    assert {"1", "2", "3", "4"} <= set(_texts(ax))
    c_o = next(ln for ln in ax.get_lines() if ln.get_label() == "$c_o$")
    assert (c_o.get_xdata()[0], c_o.get_ydata()[0]) == pytest.approx((2.0, 1.5))
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    assert x0 < 0 and x1 > 4 and y0 < 0 and y1 > 3  # nothing clipped


def test_animation_frames_follow_the_run(run: ScenarioRun, tmp_path: Path) -> None:
    from PIL import Image

    path = plotting.animate_run(run, tmp_path / "a.gif", max_frames=12, dpi=50)
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]  # no temporary file left
    with Image.open(path) as im:
        assert im.n_frames == 12
        frames = []
        for i in (0, 11):
            im.seek(i)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
    assert np.abs(frames[0] - frames[1]).mean() > 0.5  # the object moved
