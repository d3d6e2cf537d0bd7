"""Figures and animations of formations, reconfigurations, transport legs and missions.

Reusable drawing functions (``draw_*``, each on a given matplotlib ``Axes``) and figure
builders (``*_figure``) for the thesis's figures: the object and formation with numbered
robots, c_o and c_r (Fig. 2.1, 2.4-2.6); obstacles with their dashed repulsive ranges
rho_o and labels, failed robots as black circles (Fig. 3.8, 3.11, 3.12); trajectories and
temporary targets (Fig. 3.8, 4.2, 5.1); the resultant-force magnitude |F| against time
with event markers (Fig. 3.9, 3.10, 4.3, 5.2-5.4).

matplotlib is imported lazily, and figures are built on the Agg canvas directly (no
``pyplot`` state), so this module works headless and never changes a caller's backend.
Nothing in the library imports this module.
"""

from __future__ import annotations

import io
import itertools
import logging
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .events import Event
from .exceptions import InvalidInputError
from .fileio import atomic_path, write_atomic
from .geometry import ConvexPolygon, Obstacle, angular_order

__all__ = [
    "animate_run",
    "draw_centroids",
    "draw_failed_robots",
    "draw_force_magnitude",
    "draw_object",
    "draw_obstacles",
    "draw_robots",
    "draw_temporary_targets",
    "draw_trajectories",
    "draw_waypoints",
    "force_figures",
    "formation_figure",
    "mission_figure",
    "new_figure",
    "reconfiguration_figure",
    "run_figures",
    "save_figure",
    "transport_figure",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# A palette that reads well on a projector.
OBJECT_FACE = "#e8eef5"
OBJECT_EDGE = "#3b5b7a"
OBSTACLE_FACE = "#d9534f"
RANGE_EDGE = "#d9534f"
FAILED_FACE = "black"
TEMP_COLOR = "#f0ad4e"
WAYPOINT_COLOR = "#2e7d32"
C_O_COLOR = "#c62828"
C_R_COLOR = "#1565c0"

#: Event kinds marked on force plots, with (marker, colour, legend text).
EVENT_STYLE: dict[str, tuple[str, str, str]] = {
    "local_minimum": ("v", "#c62828", "local minimum"),
    "temporary_target": ("*", TEMP_COLOR, "temporary target"),
    "escaped": ("^", "#2e7d32", "back to real target"),
    "reached": ("o", "#1565c0", "reached"),
    "goal_reached": ("o", "#1565c0", "goal reached"),
    "fault": ("X", "black", "fault"),
    "deferred": ("s", "#6a1b9a", "deferred (balance)"),
}


def _robot_color(k: int) -> str:
    palette = (
        "#1f77b4",
        "#ff7f0e",
        "#2ca02c",
        "#9467bd",
        "#8c564b",
        "#e377c2",
        "#17becf",
        "#bcbd22",
        "#7f7f7f",
        "#d62728",
    )
    return palette[(int(k) - 1) % len(palette)]


# -- figures ------------------------------------------------------------------------------


def new_figure(
    nrows: int = 1, ncols: int = 1, *, figsize: tuple[float, float] = (8.0, 6.0), **kw: Any
) -> tuple[Any, Any]:
    """A matplotlib ``Figure`` on the Agg canvas and its axes (no pyplot state).

    Returns
    -------
    fig, axes
        ``axes`` is one ``Axes`` for a 1 x 1 grid, else an array of them.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=True, **kw)
    return fig, axes


def save_figure(fig: Any, path: str | os.PathLike[str], *, dpi: int = 150) -> Path:
    """Save ``fig`` atomically (temporary file in the same directory, then rename).

    The format follows the suffix of ``path`` (``.png``, ``.pdf``, ``.svg``).
    """
    dest = Path(path)
    buf = io.BytesIO()
    # bbox_inches="tight": legends placed outside the axes are never clipped.
    fig.savefig(
        buf,
        format=dest.suffix.lstrip(".").lower() or "png",
        dpi=dpi,
        bbox_inches="tight",
        pad_inches=0.12,
    )
    write_atomic(dest, buf.getvalue())
    return dest


# -- drawing primitives -------------------------------------------------------------------


def draw_object(
    ax: Any,
    polygon: ConvexPolygon,
    *,
    face: str | None = OBJECT_FACE,
    edge: str = OBJECT_EDGE,
    lw: float = 1.8,
    alpha: float = 1.0,
    label: str | None = "object",
    vertex_labels: bool = False,
    zorder: float = 1,
) -> None:
    """The object polygon (Sec. 2.1): filled, outlined, optionally with o_j labels."""
    from matplotlib.patches import Polygon

    v = polygon.vertices
    ax.add_patch(
        Polygon(
            v,
            closed=True,
            facecolor=face if face is not None else "none",
            edgecolor=edge,
            lw=lw,
            alpha=alpha,
            label=label,
            zorder=zorder,
        )
    )
    if vertex_labels:
        c = polygon.centroid
        for j, p in enumerate(v, start=1):
            d = p - c
            d = d / max(float(np.linalg.norm(d)), 1e-12)
            ax.annotate(
                f"$o_{{{j}}}$",
                p,
                xytext=(10 * d[0], 10 * d[1]),
                textcoords="offset points",
                ha="center",
                va="center",
                fontsize=9,
                color=edge,
            )
    ax.update_datalim(v)


def _discs(
    ax: Any,
    q: FloatArray,
    ids: Sequence[int],
    colors: Sequence[str],
    *,
    r: float,
    size: float | None,
    numbers: bool,
    fontsize: float | None,
    label: str | None,
    zorder: float,
    alpha: float,
    text_color: str = "white",
) -> None:
    """Numbered discs: true radius ``r`` (``size=None``) or ``size``-point markers."""
    from matplotlib.patches import Circle

    if q.shape[0] == 0:
        return
    if size is None:
        for i, (p, col) in enumerate(zip(q, colors, strict=True)):
            ax.add_patch(
                Circle(
                    p,
                    r,
                    facecolor=col,
                    edgecolor="white",
                    lw=0.8,
                    zorder=zorder,
                    alpha=alpha,
                    label=label if i == 0 else None,
                )
            )
        fs = fontsize or 8
    else:
        ax.scatter(
            q[:, 0],
            q[:, 1],
            s=size**2,
            c=list(colors),
            edgecolors="white",
            linewidths=0.8,
            zorder=zorder,
            alpha=alpha,
            label=label,
        )
        fs = fontsize or max(5.0, 0.55 * size)
    if numbers:
        for k, p in zip(ids, q, strict=True):
            ax.annotate(
                str(k),
                p,
                ha="center",
                va="center",
                fontsize=fs,
                color=text_color,
                fontweight="bold",
                zorder=zorder + 0.1,
            )
    ax.update_datalim(np.vstack([q - r, q + r]))


def draw_robots(
    ax: Any,
    positions: ArrayLike,
    robot_ids: Sequence[int] | None = None,
    *,
    r: float = 0.1,
    size: float | None = 14.0,
    numbers: bool = True,
    color: str | None = None,
    label: str | None = "healthy robot",
    fontsize: float | None = None,
    zorder: float = 5,
    alpha: float = 1.0,
) -> None:
    """Healthy robots, numbered with their thesis numbers, each in its own colour.

    ``size`` is the marker diameter in points (readable at any zoom); ``size=None``
    draws discs of the true robot radius ``r`` (m) instead.
    """
    q = np.asarray(positions, dtype=float).reshape(-1, 2)
    ids = list(robot_ids) if robot_ids is not None else list(range(1, q.shape[0] + 1))
    colors = [color or _robot_color(k) for k in ids]
    _discs(
        ax,
        q,
        ids,
        colors,
        r=r,
        size=size,
        numbers=numbers,
        fontsize=fontsize,
        label=label,
        zorder=zorder,
        alpha=alpha,
    )


def draw_failed_robots(
    ax: Any,
    positions: ArrayLike,
    robot_ids: Sequence[int],
    *,
    r: float = 0.1,
    size: float | None = 14.0,
    rho_o: float | None = None,
    label: str | None = "failed robot",
    fontsize: float | None = None,
    zorder: float = 5,
) -> None:
    """Failed robots as black discs with white numbers (Fig. 3.8), ranges dashed."""
    from matplotlib.patches import Circle

    q = np.asarray(positions, dtype=float).reshape(-1, 2)
    ids = [int(k) for k in robot_ids]
    _discs(
        ax,
        q,
        ids,
        [FAILED_FACE] * len(ids),
        r=r,
        size=size,
        numbers=True,
        fontsize=fontsize,
        label=label,
        zorder=zorder,
        alpha=1.0,
    )
    if rho_o is not None:
        for i, p in enumerate(q):
            lab = "range of a failed robot" if i == 0 else None
            ax.add_patch(
                Circle(
                    p,
                    rho_o,
                    fill=False,
                    ls=(0, (3, 3)),
                    lw=0.8,
                    edgecolor="0.3",
                    zorder=2,
                    label=lab,
                )
            )
            ax.update_datalim(np.vstack([p - rho_o, p + rho_o]))


def draw_obstacles(
    ax: Any,
    obstacles: Iterable[Obstacle],
    *,
    rho_o: float | None = None,
    rho_c: float | None = None,
    labels: bool = True,
    fontsize: float = 10,
    failed_size: float | None = 14.0,
    failed_fontsize: float | None = None,
) -> None:
    """Obstacles (discs), their repulsive ranges rho_o dashed and their labels.

    Failed robots (``Obstacle.failed_robot`` set) are drawn black with their number, as
    in the thesis; environment obstacles red with their label beside them.
    """
    from matplotlib.patches import Circle

    env = [o for o in obstacles if o.failed_robot is None]
    failed = [o for o in obstacles if o.failed_robot is not None]
    for i, o in enumerate(env):
        p = o.position
        ax.add_patch(
            Circle(
                p,
                max(o.radius, 1e-3),
                facecolor=OBSTACLE_FACE,
                edgecolor="#7f1d1d",
                lw=0.8,
                zorder=4,
                label="obstacle" if i == 0 else None,
            )
        )
        ax.plot(
            [p[0]],
            [p[1]],
            marker="o",
            ms=5,
            color=OBSTACLE_FACE,
            mec="#7f1d1d",
            mew=0.8,
            ls="none",
            zorder=4,
        )
        if rho_o is not None:
            ax.add_patch(
                Circle(
                    p,
                    rho_o,
                    fill=False,
                    ls=(0, (4, 3)),
                    lw=0.9,
                    edgecolor=RANGE_EDGE,
                    zorder=2,
                    label=(r"repulsive range $\rho_o$" if i == 0 else None),
                )
            )
        if rho_c is not None:
            ax.add_patch(
                Circle(p, rho_c, fill=False, ls=":", lw=0.7, edgecolor="#7f1d1d", zorder=2)
            )
        if labels:
            off = max(o.radius, 0.05)
            ax.annotate(
                o.label,
                p + np.array([off, off]) * 0.75,
                xytext=(3, 3),
                textcoords="offset points",
                fontsize=fontsize,
                fontweight="bold",
                color="#7f1d1d",
                zorder=6,
            )
        ax.update_datalim(np.vstack([p - (rho_o or o.radius), p + (rho_o or o.radius)]))
    if failed:
        draw_failed_robots(
            ax,
            [o.position for o in failed],
            [int(o.failed_robot) for o in failed],  # type: ignore[arg-type]
            r=max(failed[0].radius, 1e-3),
            size=failed_size,
            rho_o=rho_o,
            fontsize=failed_fontsize,
        )


def draw_centroids(
    ax: Any,
    polygon: ConvexPolygon,
    positions: ArrayLike | None = None,
    *,
    formation_polygon: bool = True,
) -> None:
    """c_o (object centroid) and, with robots, c_r and the formation polygon (Fig. 2.1)."""
    c = polygon.centroid
    ax.plot(
        [c[0]],
        [c[1]],
        marker="x",
        ms=9,
        mew=2.2,
        color=C_O_COLOR,
        ls="none",
        label="$c_o$",
        zorder=7,
    )
    if positions is None:
        return
    q = np.asarray(positions, dtype=float).reshape(-1, 2)
    if q.shape[0] == 0:
        return
    cr = q.mean(axis=0)
    ax.plot(
        [cr[0]],
        [cr[1]],
        marker="+",
        ms=12,
        mew=1.8,
        color=C_R_COLOR,
        ls="none",
        label="$c_r$",
        zorder=7,
    )
    if formation_polygon and q.shape[0] >= 3:
        order = angular_order(q, c)
        f = np.vstack([q[order], q[order[:1]]])
        ax.plot(
            f[:, 0],
            f[:, 1],
            ls="--",
            lw=1.0,
            color=C_R_COLOR,
            alpha=0.6,
            label="formation polygon",
            zorder=3,
        )


def draw_trajectories(
    ax: Any,
    paths: Mapping[int, ArrayLike],
    *,
    lw: float = 1.3,
    alpha: float = 0.9,
    arrows: bool = True,
    label_first: str | None = None,
) -> None:
    """Paths of robots: ``{robot number: (T, 2) array}``, in each robot's colour."""
    first = True
    for k, path in paths.items():
        p = np.asarray(path, dtype=float).reshape(-1, 2)
        if p.shape[0] < 2 or float(np.max(np.ptp(p, axis=0))) < 1e-9:
            continue
        ax.plot(
            p[:, 0],
            p[:, 1],
            color=_robot_color(k),
            lw=lw,
            alpha=alpha,
            zorder=3,
            label=label_first if first else None,
        )
        first = False
        if arrows:
            s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
            i = int(np.searchsorted(s, 0.55 * s[-1]))
            i = min(max(i, 1), p.shape[0] - 1)
            ax.annotate(
                "",
                p[i],
                xytext=p[i - 1],
                arrowprops={"arrowstyle": "-|>", "color": _robot_color(k), "lw": lw},
                zorder=3,
            )
        ax.update_datalim(p)


def draw_temporary_targets(
    ax: Any,
    points: ArrayLike,
    labels: Sequence[str] | None = None,
    *,
    label: str | None = "temporary target",
    size: float = 13,
) -> None:
    """Temporary targets (Sec. 3.4, 4.2) as stars, optionally annotated."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if p.shape[0] == 0:
        return
    ax.plot(
        p[:, 0],
        p[:, 1],
        marker="*",
        ms=size,
        color=TEMP_COLOR,
        mec="#8a5a00",
        mew=0.8,
        ls="none",
        label=label,
        zorder=8,
    )
    if labels:
        for q, text in zip(p, labels, strict=False):
            ax.annotate(
                text,
                q,
                xytext=(6, -10),
                textcoords="offset points",
                fontsize=8,
                color="#8a5a00",
                zorder=8,
            )
    ax.update_datalim(p)


def draw_waypoints(ax: Any, waypoints: Sequence[Any], *, fontsize: float = 14) -> None:
    """Waypoints (``mission.Waypoint``) as labelled diamonds (I, II, III of Fig. 5.1)."""
    for i, w in enumerate(waypoints):
        p = np.asarray(w.position, dtype=float)
        ax.plot(
            [p[0]],
            [p[1]],
            marker="D",
            ms=8,
            color=WAYPOINT_COLOR,
            mec="white",
            ls="none",
            zorder=9,
            label="waypoint" if i == 0 else None,
        )
        ax.annotate(
            w.label,
            p,
            xytext=(0, 12),
            textcoords="offset points",
            ha="center",
            fontsize=fontsize,
            fontweight="bold",
            color=WAYPOINT_COLOR,
            zorder=9,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
        )
        ax.update_datalim(p[None, :])


def draw_force_magnitude(
    ax: Any,
    t: ArrayLike,
    magnitude: ArrayLike,
    *,
    events: Iterable[Event] = (),
    label: str | None = None,
    color: str = "#1f3b73",
    v_max: float | None = None,
    annotate: bool = True,
    log: bool | None = None,
) -> None:
    """|F| against time (Fig. 3.9, 3.10, 4.3, 5.2-5.4), with event markers on the curve.

    ``log`` chooses a logarithmic |F| axis; by default it is used when the curve spans a
    wide range (the uncapped transport force near obstacles), so that drops to ~0 at
    local minima and the level of the speed cap v_max stay visible together.
    """
    tt = np.asarray(t, dtype=float).reshape(-1)
    mm = np.asarray(magnitude, dtype=float).reshape(-1)
    ok = np.isfinite(tt)  # NaN entries separate the parts of a paused leg
    ax.plot(tt, mm, color=color, lw=1.5, label=label, zorder=3)
    if v_max is not None:
        ax.axhline(v_max, color="0.5", ls=":", lw=1.0, zorder=1)
        ax.annotate(
            r"$v_{max}$",
            (tt[0] if tt.size else 0.0, v_max),
            xytext=(2, 3),
            textcoords="offset points",
            fontsize=8,
            color="0.4",
        )
    used: set[str] = set()
    for e in events:
        style = EVENT_STYLE.get(e.kind)
        if style is None or tt.size == 0:
            continue
        if not (tt[0] - 1e-9 <= e.t <= tt[-1] + 1e-9):
            continue
        y = float(np.interp(e.t, tt[ok], mm[ok]))
        marker, col, text = style
        ax.plot(
            [e.t],
            [y],
            marker=marker,
            ms=9 if marker != "*" else 13,
            color=col,
            mec="white",
            mew=0.7,
            ls="none",
            zorder=5,
            label=text if e.kind not in used else None,
        )
        used.add(e.kind)
        if annotate and e.by and e.kind == "local_minimum":
            ax.annotate(
                "trap: " + ", ".join(e.by),
                (e.t, y),
                xytext=(4, 10),
                textcoords="offset points",
                fontsize=8,
                color=col,
            )
    ax.set_xlabel("time $t$ (s)")
    ax.set_ylabel("resultant force $|F|$ (m/s)")
    ax.grid(True, alpha=0.3)
    finite = mm[np.isfinite(mm)]
    top = float(np.max(finite)) if finite.size else 1.0
    if log is None:
        log = _wide_range(finite)
    if log:
        ax.set_yscale("log")
        ax.set_ylim(
            max(float(np.min(finite[finite > 0])) if np.any(finite > 0) else 1e-3, 1e-3) * 0.5,
            top * 2.0,
        )
    else:
        ax.set_ylim(0, top * 1.08 if top > 0 else 1.0)
    if tt.size:
        span = float(tt[-1] - tt[0]) or 1e-3
        ax.set_xlim(tt[0] - 0.015 * span, tt[-1] + 0.015 * span)


def _wide_range(values: ArrayLike) -> bool:
    """Whether a |F| curve needs a logarithmic axis (spikes far above its typical level)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return False
    top, typical = float(np.max(v)), float(np.median(v))
    return top > 50.0 * max(typical, 1e-9) or top > 1e3


def _finish_map(
    ax: Any,
    title: str | None,
    *,
    legend: bool = True,
    pad: float = 0.08,
    limits: tuple[float, float, float, float] | None = None,
    fit_width: float | None = None,
) -> None:
    """Equal aspect, padded limits (nothing clipped), labels, legend outside the axes.

    ``fit_width`` (inches) resizes the figure so the map fills it without blank bands.
    """
    if limits is None:
        ax.autoscale_view()
        x0, x1 = ax.get_xlim()
        y0, y1 = ax.get_ylim()
    else:
        x0, x1, y0, y1 = limits
    dx, dy = (x1 - x0) * pad, (y1 - y0) * pad
    ax.set_xlim(x0 - dx, x1 + dx)
    ax.set_ylim(y0 - dy, y1 + dy)
    ax.set_aspect("equal", adjustable="box")
    if fit_width is not None:
        w_axes = fit_width - (2.6 if legend else 1.0)
        ratio = (y1 - y0 + 2 * dy) / max(x1 - x0 + 2 * dx, 1e-9)
        height = min(max(w_axes * ratio + 1.1, 3.6), 11.0)
        ax.figure.set_size_inches(fit_width, height)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.25)
    if title:
        ax.set_title(title)
    if legend:
        _legend(ax)


def _legend(ax: Any, **kw: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    seen: dict[str, Any] = {}
    for h, lab in zip(handles, labels, strict=True):
        if lab and not lab.startswith("_") and lab not in seen:
            seen[lab] = h
    if seen:
        opts = {
            "loc": "upper left",
            "bbox_to_anchor": (1.01, 1.0),
            "fontsize": 8,
            "framealpha": 0.9,
            "borderaxespad": 0.0,
        }
        opts.update(kw)
        ax.legend(list(seen.values()), list(seen), **opts)


# -- figure builders ----------------------------------------------------------------------


def formation_figure(
    polygon: ConvexPolygon,
    positions: ArrayLike,
    *,
    robot_ids: Sequence[int] | None = None,
    obstacles: Sequence[Obstacle] = (),
    rho_o: float | None = None,
    r: float = 0.1,
    title: str | None = None,
    vertex_labels: bool = True,
    figsize: tuple[float, float] = (7.5, 6.0),
) -> Any:
    """Object and formation: robots numbered, c_o, c_r, formation polygon (Fig. 2.4-2.6)."""
    fig, ax = new_figure(figsize=figsize)
    draw_object(ax, polygon, vertex_labels=vertex_labels)
    draw_obstacles(ax, obstacles, rho_o=rho_o)
    q = np.asarray(positions, dtype=float)
    draw_centroids(ax, polygon, q)
    draw_robots(ax, q, robot_ids, r=r, label="robot")
    _finish_map(ax, title or f"optimal formation of {q.shape[0]} robots", fit_width=figsize[0])
    return fig


def _stage_r(run_or_params: Any) -> float:
    return float(getattr(getattr(run_or_params, "formation", None), "r", 0.1) or 0.1)


def reconfiguration_figure(
    result: Any,
    polygon: ConvexPolygon,
    *,
    obstacles: Sequence[Obstacle] = (),
    rho_o: float | None = 0.8,
    r: float = 0.1,
    title: str | None = None,
    figsize: tuple[float, float] = (8.0, 6.5),
) -> Any:
    """A reconfiguration (Fig. 3.8, 3.11, 3.12): failed robots black, start positions faint,
    repositioning paths, temporary targets, final formation numbered, c_o and c_r."""
    fig, ax = new_figure(figsize=figsize)
    draw_object(ax, polygon)
    env = [o for o in obstacles if o.failed_robot is None]
    draw_obstacles(ax, env, rho_o=rho_o)
    failed_ids = list(_attr(result, "failed", ()))
    fpos = _failed_positions(result, obstacles)
    if fpos:
        draw_failed_robots(ax, list(fpos.values()), list(fpos), r=r, rho_o=rho_o)
    ids, start, final = _reconf_positions(result)
    moved = [k for k in ids if k not in failed_ids]
    draw_robots(ax, start, ids, r=r, numbers=False, alpha=0.35, label="start position")
    draw_trajectories(ax, _reconf_paths(result))
    draw_temporary_targets(ax, *_reconf_temps(result))
    draw_centroids(ax, polygon, final)
    draw_robots(ax, final, moved, r=r, label="new formation")
    order = list(_attr(result, "executed_order", ()))
    default = f"reconfiguration: robots {failed_ids} failed"
    if order:
        default += f"; order {'-'.join(str(k) for k in order)}"
    lo = polygon.vertices.min(axis=0)
    hi = polygon.vertices.max(axis=0)
    m = max(rho_o or 0.0, 0.08 * float(np.max(hi - lo)))
    limits = (lo[0] - m, hi[0] + m, lo[1] - m, hi[1] + m)
    _finish_map(ax, title or default, limits=limits, pad=0.02, fit_width=figsize[0])
    return fig


def transport_figure(
    result: Any,
    *,
    obstacles: Sequence[Obstacle] = (),
    rho_o: float | None = 0.8,
    r: float = 0.1,
    waypoints: Sequence[Any] = (),
    title: str | None = None,
    outlines: int = 8,
    figsize: tuple[float, float] = (11.0, 6.0),
) -> Any:
    """A transport run (Fig. 4.2, 4.4, 4.5): object outline along the path, robot paths,
    obstacles and failed robots with ranges, temporary targets."""
    legs = list(getattr(result, "legs", None) or [result])
    fig, ax = new_figure(figsize=figsize)
    draw_obstacles(ax, obstacles, rho_o=rho_o)
    _draw_legs(ax, legs, outlines=outlines)
    first, last = legs[0], legs[-1]
    draw_object(ax, first.polygon_at(0), label="object (start)", zorder=1.5, alpha=0.9)
    draw_object(ax, last.final_polygon, face=None, label="object (end)", lw=2.0, zorder=1.6)
    draw_robots(ax, first.robots[0], first.robot_ids, r=r)
    draw_robots(ax, last.final_robots, last.robot_ids, r=r, label=None)
    draw_waypoints(ax, waypoints)
    ok = all(leg.success for leg in legs)
    _finish_map(
        ax, title or f"transport: {'goal reached' if ok else 'failed'}", fit_width=figsize[0]
    )
    return fig


def _draw_legs(ax: Any, legs: Sequence[Any], *, outlines: int = 8) -> None:
    from matplotlib.patches import Polygon

    temps: list[FloatArray] = []
    tlabels: list[str] = []
    for n_leg, leg in enumerate(legs):
        c = np.asarray(leg.centroid, dtype=float)
        ax.plot(
            c[:, 0],
            c[:, 1],
            color=C_O_COLOR,
            lw=1.6,
            alpha=0.9,
            zorder=3,
            label="path of $c_o$" if n_leg == 0 else None,
        )
        paths = {k: leg.robots[:, i, :] for i, k in enumerate(leg.robot_ids)}
        draw_trajectories(ax, paths, lw=0.8, alpha=0.55, arrows=False)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
        if s[-1] > 1e-6 and outlines > 0:
            for frac in np.linspace(0, 1, outlines + 2)[1:-1]:
                k = int(np.searchsorted(s, frac * s[-1]))
                k = min(k, c.shape[0] - 1)
                v = leg.polygon_at(k).vertices
                ax.add_patch(
                    Polygon(
                        v,
                        closed=True,
                        fill=False,
                        edgecolor=OBJECT_EDGE,
                        lw=0.7,
                        alpha=0.35,
                        zorder=1.2,
                    )
                )
        for tt in leg.temporary_targets:
            temps.append(np.asarray(tt.centroid, dtype=float))
            tlabels.append(f"T{len(temps)}")
        ax.update_datalim(c)
    if temps:
        draw_temporary_targets(ax, np.array(temps), tlabels, label="temporary target of $c_o$")


def mission_figure(
    run: Any,
    *,
    rho_o: float | None = None,
    title: str | None = None,
    outlines: int = 6,
    figsize: tuple[float, float] = (13.0, 7.0),
) -> Any:
    """The whole mission (Fig. 5.1): waypoints, the object outline along the path, the
    robots numbered at the start, failed robots black, obstacles labelled with dashed
    ranges, temporary targets, and each reconfiguration's final formation.

    Parameters
    ----------
    run
        A ``scenario.ScenarioRun`` of kind ``"mission"``, or a ``MissionResult``.
    """
    mission = getattr(run, "result", run)
    params = mission.params
    r = float(params["formation"]["r"])
    rho = float(params["transport"]["rho_o"]) if rho_o is None else rho_o
    fig, ax = new_figure(figsize=figsize)
    draw_obstacles(ax, mission.obstacles, rho_o=rho)
    legs = [s.result for s in mission.stages if s.kind in ("transport", "transition")]
    _draw_legs(ax, legs, outlines=outlines)
    draw_object(ax, mission.polygon, label="object (start)", zorder=1.5, alpha=0.9)
    draw_robots(ax, mission.initial_positions, mission.robot_ids, r=r, size=10)
    for stage in mission.stages:
        if stage.kind != "reconfiguration":
            continue
        res = stage.result
        poly = _attr(res, "polygon", None)
        if poly is not None:
            draw_object(ax, poly, face=OBJECT_FACE, alpha=0.8, label=None, zorder=1.4)
        draw_trajectories(ax, _reconf_paths(res), lw=1.4, arrows=True)
        temps, _ = _reconf_temps(res)
        draw_temporary_targets(ax, temps, None, label="temporary target of a robot", size=10)
        ids, _, final = _reconf_positions(res)
        failed_now = set(_attr(res, "failed", ()))
        keep = [i for i, k in enumerate(ids) if k not in failed_now]
        draw_robots(ax, final[keep], [ids[i] for i in keep], r=r, size=10, label=None)
    draw_object(ax, mission.final_polygon, face=None, lw=2.0, label="object (end)", zorder=1.6)
    draw_robots(ax, mission.final_positions, mission.survivors, r=r, size=10, label=None)
    draw_obstacles(ax, mission.failed_obstacles, rho_o=rho, failed_size=10)
    draw_waypoints(ax, mission.waypoints)
    status = "success" if mission.success else "FAILED"
    default = (
        f"mission {' -> '.join(w.label for w in mission.waypoints)}: {status}, "
        f"t = {mission.t_end:.2f} s, failed robots {list(mission.failed) or 'none'}"
    )
    _finish_map(ax, title or default, pad=0.04, fit_width=figsize[0])
    return fig


def force_figures(run: Any) -> dict[str, Any]:
    """Resultant-force plots of a run, by file stem.

    * ``forces_reposition_<where>``: |F| against time for each robot that moved in a
      reconfiguration (Fig. 3.9-3.10, 5.2-5.3), one panel per robot;
    * ``forces_transport``: |F_object| of the MRS on every transport leg against mission
      time (Fig. 4.3, 5.4), one panel per leg.
    """
    result = getattr(run, "result", run)
    out: dict[str, Any] = {}
    reconfs: list[tuple[str, Any]] = []
    legs: list[tuple[str, Any]] = []
    if hasattr(result, "stages"):  # a mission
        wps = result.waypoints
        for s in result.stages:
            if s.kind == "reconfiguration":
                reconfs.append((_where(s, wps), s.result))
            elif s.kind == "transport":
                legs.append((f"{wps[s.leg - 1].label} -> {wps[s.leg].label}", s.result))
    elif hasattr(result, "legs"):
        wps = result.waypoints
        legs = [(f"{wps[i].label} -> {wps[i + 1].label}", leg) for i, leg in enumerate(result.legs)]
    elif hasattr(result, "magnitude") and hasattr(result, "centroid"):
        legs = [("transport", result)]
    elif hasattr(result, "moves"):
        reconfs = [("reconfiguration", result)]
    used: dict[str, int] = {}
    for where, res in reconfs:
        series = _reconf_force_series(res)
        if not series:
            continue
        stem = "forces_reposition" + ("" if where == "reconfiguration" else f"_{_slug(where)}")
        used[stem] = used.get(stem, 0) + 1
        if used[stem] > 1:
            stem += f"_{used[stem]}"
        n = len(series)
        fig, axes = new_figure(n, 1, figsize=(8.0, 2.3 * n + 0.6), sharex=False)
        axes = np.atleast_1d(axes)
        for ax, (k, t, mag, evs) in zip(axes, series, strict=True):
            draw_force_magnitude(ax, t, mag, events=evs, color=_robot_color(k), label=f"robot {k}")
            ax.set_title(f"robot {k}", fontsize=10, loc="left")
            _legend(ax, loc="upper right", bbox_to_anchor=None, fontsize=7)
        fig.suptitle(f"resultant force while repositioning ({where})")
        out[stem] = fig
    if legs:
        # Group sub-legs (a leg paused by a fault) by their label.
        groups: dict[str, list[Any]] = {}
        for name, leg in legs:
            groups.setdefault(name, []).append(leg)
        n = len(groups)
        fig, axes = new_figure(n, 1, figsize=(9.0, 2.6 * n + 0.6))
        axes = np.atleast_1d(axes)
        fault_events = [e for e in getattr(result, "events", []) if e.kind == "fault"]
        # one |F| scale for all panels: logarithmic if any leg spans a wide range
        log = any(_wide_range(np.concatenate([p.magnitude for p in ps])) for ps in groups.values())
        for ax, (name, parts) in zip(axes, groups.items(), strict=True):
            # parts of a leg paused by a fault: a gap (NaN) and a shaded pause between them
            t = np.concatenate([np.append(p.t, np.nan) for p in parts])[:-1]
            mag = np.concatenate([np.append(p.magnitude, np.nan) for p in parts])[:-1]
            for a_part, b_part in itertools.pairwise(parts):
                ax.axvspan(
                    float(a_part.t[-1]),
                    float(b_part.t[0]),
                    color="0.85",
                    zorder=0,
                    label="paused: reconfiguration",
                )
            evs = [e for p in parts for e in p.events] + fault_events
            vmax = parts[0].params.get("iapf", {}).get("v_max") if parts[0].params else None
            draw_force_magnitude(ax, t, mag, events=evs, label="MRS", v_max=vmax, log=log)
            ax.set_title(f"leg {name}", fontsize=10, loc="left")
            _legend(ax, loc="upper right", bbox_to_anchor=None, fontsize=7)
        fig.suptitle("resultant force on the MRS (Eq. 4.3)")
        out["forces_transport"] = fig
    return out


def run_figures(run: Any) -> dict[str, Any]:
    """Every figure of a ``scenario.ScenarioRun``, by file stem (what ``simulate`` saves)."""
    sc = run.scenario
    r = sc.formation.r
    out: dict[str, Any] = {}
    if run.formation is not None:
        out["formation"] = formation_figure(
            run.polygon if sc.kind != "mission" else run.result.polygon,
            run.formation.positions if sc.kind != "mission" else run.initial_positions,
            r=r,
            title=f"initial optimal formation, objective {run.formation.objective:.4g}",
        )
    if sc.kind == "mission":
        out["mission"] = mission_figure(run)
        wps = run.result.waypoints
        for s in run.result.stages:
            if s.kind == "reconfiguration":
                obs = tuple(run.result.obstacles) + tuple(
                    o for o in run.result.failed_obstacles if o.failed_robot in s.result.failed
                )
                where = _where(s, wps)
                out[f"reconfiguration_{_slug(where)}"] = reconfiguration_figure(
                    s.result,
                    _attr(s.result, "polygon", run.result.polygon),
                    obstacles=obs,
                    rho_o=sc.reposition.rho_o,
                    r=r,
                    title=f"reconfiguration at {where}",
                )
    elif sc.kind == "reconfiguration":
        out["reconfiguration"] = reconfiguration_figure(
            run.result, run.polygon, obstacles=run.obstacles, rho_o=sc.reposition.rho_o, r=r
        )
    elif sc.kind == "transport":
        out["transport"] = transport_figure(
            run.result,
            obstacles=run.obstacles,
            rho_o=sc.transport.rho_o,
            r=r,
            waypoints=sc.waypoints,
        )
    out.update(force_figures(run))
    return out


def _where(stage: Any, waypoints: Sequence[Any]) -> str:
    if getattr(stage, "where", ""):
        return str(stage.where)
    return f"waypoint {waypoints[stage.leg].label}" if stage.leg < len(waypoints) else "fault"


def _slug(text: str) -> str:
    keep = "".join(ch if ch.isalnum() else "_" for ch in text.replace("waypoint ", ""))
    return "_".join(p for p in keep.split("_") if p) or "x"


# -- reconfiguration results (reposition.ReconfigurationResult) ---------------------------


def _attr(obj: Any, name: str, default: Any) -> Any:
    value = getattr(obj, name, default)
    return default if value is None else value


def _failed_positions(result: Any, obstacles: Sequence[Obstacle]) -> dict[int, FloatArray]:
    out: dict[int, FloatArray] = {}
    for o in obstacles:
        if o.failed_robot is not None:
            out[int(o.failed_robot)] = np.asarray(o.position, dtype=float)
    ids = list(_attr(result, "robot_ids", ()))
    start = _attr(result, "start_positions", None)
    for k in _attr(result, "failed", ()):
        if int(k) not in out and start is not None and k in ids:
            out[int(k)] = np.asarray(start, dtype=float)[ids.index(k)]
    return out


def _reconf_positions(result: Any) -> tuple[list[int], FloatArray, FloatArray]:
    """(survivor ids, their start positions, their final positions)."""
    ids = [int(k) for k in _attr(result, "robot_ids", ())]
    failed = {int(k) for k in _attr(result, "failed", ())}
    start = np.asarray(_attr(result, "start_positions", np.zeros((0, 2))), dtype=float)
    final = np.asarray(_attr(result, "final_positions", np.zeros((0, 2))), dtype=float)
    surv = [k for k in ids if k not in failed]
    if start.shape[0] == len(ids) and len(ids) != len(surv):
        start = start[[ids.index(k) for k in surv]]
    if final.shape[0] == len(ids) and len(ids) != len(surv):
        final = final[[ids.index(k) for k in surv]]
    return surv, start, final


def _moves(result: Any) -> list[Any]:
    """The ``RobotMove`` records of a reconfiguration, in executed order."""
    moves = _attr(result, "moves", {})
    return list(moves.values()) if isinstance(moves, Mapping) else list(moves)


def _reconf_paths(result: Any) -> dict[int, FloatArray]:
    return {int(mv.robot): np.asarray(mv.path, dtype=float) for mv in _moves(result)}


def _reconf_temps(result: Any) -> tuple[FloatArray, list[str]]:
    pts: list[FloatArray] = []
    labels: list[str] = []
    for mv in _moves(result):
        for tt in _attr(mv, "temporary_targets", ()):
            p = tt["point"] if isinstance(tt, Mapping) else getattr(tt, "point", tt)
            pts.append(np.asarray(p, dtype=float))
            labels.append(f"T{len(pts)} (robot {int(mv.robot)})")
    return (np.array(pts).reshape(-1, 2), labels)


def _reconf_force_series(result: Any) -> list[tuple[int, FloatArray, FloatArray, list[Event]]]:
    out = []
    for mv in _moves(result):
        t = np.asarray(mv.times, dtype=float)
        mag = np.asarray(mv.force_magnitude, dtype=float)
        if t.size < 2:
            continue
        k = int(mv.robot)
        evs = [e for e in _attr(result, "events", ()) if e.robot == k]
        out.append((k, t, mag, evs))
    return out


# -- animation ----------------------------------------------------------------------------


def _mission_timeline(run: Any) -> list[tuple[float, Any, Any]]:
    """(t, stage, step index) samples across the run, in time order."""
    result = getattr(run, "result", run)
    items: list[tuple[float, Any, Any]] = []
    if hasattr(result, "stages"):
        stages = [(s.kind, s.result) for s in result.stages if s.kind != "formation"]
    elif hasattr(result, "legs"):
        stages = [("transport", leg) for leg in result.legs]
    elif hasattr(result, "moves"):
        stages = [("reconfiguration", result)]
    else:
        stages = [("transport", result)]
    for kind, res in stages:
        if kind in ("transport", "transition"):  # a transition: the object moves on
            for k, t in enumerate(np.asarray(res.t)):
                items.append((float(t), res, ("transport", k)))
        else:
            for m, mv in enumerate(_moves(res)):
                for k, t in enumerate(np.asarray(mv.times)):
                    items.append((float(t), res, ("move", m, k)))
    return items


def animate_run(
    run: Any,
    path: str | os.PathLike[str],
    *,
    fps: int = 12,
    max_frames: int = 160,
    dpi: int = 100,
    figsize: tuple[float, float] = (10.0, 5.6),
    marker: float = 11.0,
) -> Path:
    """Write a GIF of the run, atomically (matplotlib renders, pillow writes the GIF).

    Frames are sampled uniformly in *simulation step* over the stages (so slow
    repositioning and fast transport both get frames), at most ``max_frames``. Each
    frame shows the object, the obstacles with their ranges, the failed robots (from
    their fault on), the healthy robots numbered (``marker``-point discs), the trail of
    c_o, the active temporary target and a caption with the mission time and stage.
    The static background is rendered once and the moving artists are blitted on it.
    """
    from matplotlib.patches import Circle, Polygon
    from PIL import Image

    if fps <= 0:
        raise InvalidInputError(f"fps must be positive, got {fps}")
    result = getattr(run, "result", run)
    sc = getattr(run, "scenario", None)
    r = sc.formation.r if sc is not None else 0.1
    rho = sc.transport.rho_o if sc is not None else 0.8
    obstacles = tuple(getattr(run, "obstacles", ()) or getattr(result, "obstacles", ()))
    env = [o for o in obstacles if o.failed_robot is None]
    fail_obs = list(getattr(result, "failed_obstacles", ())) or [
        o for o in obstacles if o.failed_robot is not None
    ]
    timeline = _mission_timeline(run)
    if not timeline:
        raise InvalidInputError("nothing to animate: the run has no simulated steps")
    n_frames = min(max_frames, len(timeline))
    picks = np.unique(np.linspace(0, len(timeline) - 1, n_frames).round().astype(int))
    states = [_frame_state(timeline[i][1], timeline[i][2], r) for i in picks]

    # Static background: obstacles, waypoints, grid and axes, rendered once.
    fig, ax = new_figure(figsize=figsize)
    fig.set_dpi(dpi)
    draw_obstacles(ax, env, rho_o=rho)
    waypoints = getattr(result, "waypoints", None) or (sc.waypoints if sc else ())
    draw_waypoints(ax, waypoints, fontsize=12)
    pts = [st[0].vertices for st in states] + [o.position[None, :] for o in fail_obs]
    ax.update_datalim(np.vstack(pts))
    _finish_map(ax, None, legend=False, pad=0.05, fit_width=figsize[0])

    # Moving artists (animated: drawn only by blitting).
    poly_patch = Polygon(
        states[0][0].vertices,
        closed=True,
        facecolor=OBJECT_FACE,
        edgecolor=OBJECT_EDGE,
        lw=1.8,
        alpha=0.55,  # blitted on top of the background: keep what lies below visible
        zorder=1.5,
        animated=True,
    )
    ax.add_patch(poly_patch)
    (trail,) = ax.plot([], [], color=C_O_COLOR, lw=1.4, zorder=3, animated=True)
    (temp_mark,) = ax.plot(
        [],
        [],
        marker="*",
        ms=14,
        color=TEMP_COLOR,
        mec="#8a5a00",
        ls="none",
        zorder=8,
        animated=True,
    )
    caption = ax.text(
        0.01,
        0.99,
        "",
        transform=ax.transAxes,
        va="top",
        ha="left",
        fontsize=10,
        bbox={"fc": "white", "ec": "0.7", "alpha": 0.9},
        zorder=10,
        animated=True,
    )
    failed_marks = []
    for o in fail_obs:
        ring = Circle(
            o.position,
            rho,
            fill=False,
            ls=(0, (3, 3)),
            lw=0.6,
            edgecolor="0.4",
            zorder=2,
            animated=True,
        )
        ax.add_patch(ring)
        disc = ax.scatter(
            [o.position[0]],
            [o.position[1]],
            s=marker**2,
            c="black",
            edgecolors="white",
            linewidths=0.6,
            zorder=5,
            animated=True,
        )
        num = ax.text(
            *o.position,
            str(o.failed_robot),
            ha="center",
            va="center",
            fontsize=0.55 * marker,
            color="white",
            fontweight="bold",
            zorder=5.1,
            animated=True,
        )
        failed_marks.append((int(o.failed_robot), (ring, disc, num)))
    n_max = max(len(st[1]) for st in states)
    robots_sc = ax.scatter(
        np.zeros(n_max),
        np.zeros(n_max),
        s=marker**2,
        c=["w"] * n_max,
        edgecolors="white",
        linewidths=0.6,
        zorder=6,
        animated=True,
    )
    numbers = [
        ax.text(
            0,
            0,
            "",
            ha="center",
            va="center",
            fontsize=0.55 * marker,
            color="white",
            fontweight="bold",
            zorder=6.1,
            animated=True,
        )
        for _ in range(n_max)
    ]
    fault_times = {int(e.robot): e.t for e in getattr(result, "events", []) if e.kind == "fault"}
    canvas = fig.canvas
    canvas.draw()
    fig.set_layout_engine("none")  # the layout is fixed now: no re-layout per frame
    background = canvas.copy_from_bbox(fig.bbox)

    frames: list[Any] = []
    palette: Any = None
    trail_pts: list[FloatArray] = []
    last = -1
    for idx, (poly, ids, q, temp, text) in zip(picks, states, strict=True):
        for j in range(last + 1, idx + 1):
            _, res_j, key_j = timeline[j]
            if key_j[0] == "transport":
                trail_pts.append(np.asarray(res_j.centroid[key_j[1]], dtype=float))
        last = idx
        t = timeline[idx][0]
        canvas.restore_region(background)
        poly_patch.set_xy(poly.vertices)
        ax.draw_artist(poly_patch)
        if trail_pts:
            tp = np.array(trail_pts)
            trail.set_data(tp[:, 0], tp[:, 1])
            ax.draw_artist(trail)
        for k, arts in failed_marks:
            if not fault_times or fault_times.get(k, math.inf) <= t + 1e-9:
                for a in arts:
                    ax.draw_artist(a)
        qa = np.asarray(q, dtype=float).reshape(-1, 2)
        robots_sc.set_offsets(qa)
        robots_sc.set_facecolor([_robot_color(k) for k in ids])
        ax.draw_artist(robots_sc)
        for num, k, p in zip(numbers, ids, qa, strict=False):
            num.set_position((p[0], p[1]))
            num.set_text(str(k))
            ax.draw_artist(num)
        if temp is not None:
            temp_mark.set_data([temp[0]], [temp[1]])
            ax.draw_artist(temp_mark)
        caption.set_text(f"t = {t:6.2f} s   {text}")
        ax.draw_artist(caption)
        w, h = canvas.get_width_height()
        img = Image.frombuffer("RGBA", (w, h), bytes(canvas.buffer_rgba()), "raw", "RGBA", 0, 1)
        rgb = img.convert("RGB")
        if palette is None:  # one palette for all frames: fast and flicker-free
            palette = rgb.quantize(colors=160, method=Image.Quantize.MEDIANCUT)
        frames.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))

    dest = Path(path)
    with atomic_path(dest) as tmp:
        frames[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=frames[1:],
            duration=max(round(1000 / fps), 20),
            loop=0,
        )
    return dest


def _frame_state(res: Any, key: tuple, r: float) -> tuple[ConvexPolygon, list[int], Any, Any, str]:
    """(object, robot ids, positions, active temporary target or None, caption)."""
    if key[0] == "transport":
        k = key[1]
        goal = np.asarray(res.goal[k], dtype=float)
        c_goal = np.asarray(res.real_goal, dtype=float)
        temp = goal if float(np.linalg.norm(goal - c_goal)) > 1e-9 else None
        caption = "transport" + (" (temporary target)" if temp is not None else "")
        if getattr(res, "stage_kind", "") == "transition":
            # no temporary targets on the move: a row's goal that is not the last one is
            # a waypoint the object goes on past (``TransitionResult.goal_steps``)
            temp, caption = None, "reconfiguration on the move"
        return res.polygon_at(k), list(res.robot_ids), res.robots[k], temp, caption
    _, m, k = key
    moves = _moves(res)
    mv = moves[m]
    ids, start, _ = _reconf_positions(res)
    q = start.copy()
    # robots that already moved sit at the end of their (last) move
    for prev in moves[:m]:
        i = ids.index(int(prev.robot))
        q[i] = np.asarray(prev.path, dtype=float)[-1]
    i = ids.index(int(mv.robot))
    q[i] = np.asarray(mv.path, dtype=float)[k]
    goal = getattr(mv, "goal", None)
    temp = None
    if goal is not None:
        g = np.asarray(goal, dtype=float)
        if g.ndim == 2:
            tgt = np.asarray(getattr(mv, "target", g[-1]), dtype=float)
            temp = g[k] if float(np.linalg.norm(g[k] - tgt)) > 1e-9 else None
    poly = _attr(res, "polygon", None)
    return poly, ids, q, temp, f"repositioning robot {int(mv.robot)}"


def _isfinite(x: float) -> bool:
    return isinstance(x, float) and math.isfinite(x)
