"""The figure of a physics replay: slip, tilt and lost contacts against time.

Built with the package's plotting conventions (:func:`mrs_convex.plotting.new_figure`: an
Agg figure without pyplot state; :func:`mrs_convex.plotting.save_figure`: atomic write).
matplotlib is imported only when a figure is drawn.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .replay import ReplayReport

__all__ = ["replay_figure", "save_replay_figure"]

_STAGE_FACE = {"transport": "#e3f2fd", "reconfiguration": "#fff3e0", "motion": "#f1f8e9"}
_FLOOR = {"slip": 1e-2, "tilt": 1e-4}  # log axes: mm and degrees below these are drawn here


def _stages(ax: Any, report: ReplayReport, labels: bool) -> None:
    t = report.t
    for s in report.stages:
        ax.axvspan(t[s.start], t[s.end], color=_STAGE_FACE.get(s.kind, "#f5f5f5"), zorder=0, lw=0)
        if labels:
            ax.annotate(
                s.label + ("" if s.ran else " (not replayed)"),
                (0.5 * (t[s.start] + t[s.end]), 1.0),
                xycoords=("data", "axes fraction"),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=8,
                color="0.35",
            )
    for s in report.stages:
        if s.t_fall is not None:
            ax.axvline(s.t_fall, color="#c62828", lw=1.2, ls="-", zorder=4)


def replay_figure(report: ReplayReport) -> Any:
    """Three stacked panels over time: slip (mm), tilt (deg), robots out of contact.

    Slip and tilt use logarithmic axes (a holding replay stays in the 0.01-10 mm range, a
    falling one reaches metres) with the thresholds dashed; stages are shaded (transport
    blue, reconfiguration orange) and each fall is a red vertical line. Values below
    0.01 mm and 1e-4 deg are drawn at those floors.
    """
    from matplotlib.ticker import NullFormatter

    from ..plotting import new_figure

    th = report.thresholds
    fig, axes = new_figure(3, 1, figsize=(9.0, 7.0), sharex=True)
    t = report.t
    ok = report.ran
    series = (
        ("slip", report.slip * 1e3, th.slip * 1e3, "slip against the formation (mm)"),
        ("tilt", report.tilt, th.tilt, "tilt (deg)"),
    )
    for ax, (key, values, limit, ylabel) in zip(axes[:2], series, strict=True):
        _stages(ax, report, labels=ax is axes[0])
        v = np.where(ok, np.maximum(values, _FLOOR[key]), np.nan)
        ax.plot(t, v, color="#1f3b73", lw=1.3, zorder=3)
        ax.axhline(limit, color="#c62828", ls="--", lw=1.0, zorder=2, label=f"threshold {limit:g}")
        ax.set_yscale("log")
        ax.yaxis.set_minor_formatter(NullFormatter())  # minor labels cost seconds of layout
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3, which="major")
        ax.legend(loc="lower right", fontsize=8)
    ax = axes[2]
    _stages(ax, report, labels=False)
    ax.step(t, np.where(ok, report.n_lost, np.nan), where="post", color="#6a1b9a", lw=1.3, zorder=3)
    ax.set_ylabel("supports out of contact")
    ax.set_ylim(-0.3, max(1, report.record.n) + 0.3)
    ax.set_xlabel("time $t$ (s)")
    ax.grid(True, alpha=0.3)
    if t.size:
        span = float(t[-1] - t[0]) or 1e-3
        ax.set_xlim(t[0] - 0.01 * span, t[-1] + 0.01 * span)
    verdict = "holds" if report.holds else "fails"
    dyn = report.dynamics
    fig.suptitle(
        f"MuJoCo replay: {verdict} (m = {dyn.object_mass:g} kg, "
        f"h = {dyn.com_height:g} m, μ = {dyn.mu:g})",
        fontsize=11,
    )
    return fig


def save_replay_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = 130) -> Path:
    """Save the figure atomically (:func:`mrs_convex.plotting.save_figure`)."""
    from ..plotting import save_figure

    return save_figure(fig, path, dpi=dpi)
