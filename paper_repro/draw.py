"""Small drawing helpers shared by the figure builders (thesis look: object, robots, ranges).

Builders draw on a :class:`matplotlib.figure.Figure` created by :func:`new_figure`
(no pyplot state). Robots are numbered with their thesis numbers; failed robots are
black; obstacles are grey discs with their repulsive range dashed.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch, Polygon

__all__ = [
    "COLORS",
    "arrow",
    "draw_object",
    "draw_obstacles",
    "draw_robots",
    "finish_axes",
    "flow_box",
    "flow_link",
    "new_figure",
]

#: One colour per force component (the same in every force figure).
COLORS: dict[str, str] = {
    "att": "tab:green",
    "rep_o1": "tab:red",
    "rep_o2": "tab:orange",
    "rep_e1": "tab:purple",
    "rep_e2": "tab:pink",
    "total": "tab:blue",
    "object": "#d9e6f2",
    "object_edge": "#35608a",
    "robot": "#f2c14e",
    "failed": "black",
    "obstacle": "#8c8c8c",
}


def new_figure(width: float = 7.0, height: float = 5.5, ncols: int = 1) -> tuple[Figure, Any]:
    """A pyplot-free figure with ``ncols`` axes (constrained layout)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    axes = fig.subplots(1, ncols)
    return fig, axes


def finish_axes(
    ax: Axes, title: str | None = None, *, equal: bool = True, pad: float = 0.3
) -> None:
    """Equal aspect, a little room around the data, grid, labels in metres."""
    if equal:
        # fixed limits (set before this call) keep the box; free ones adapt the data limits
        fixed = not (ax.get_autoscalex_on() and ax.get_autoscaley_on())
        ax.set_aspect("equal", adjustable="box" if fixed else "datalim")
    ax.margins(pad / 5)
    ax.grid(True, lw=0.3, alpha=0.5)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    if title:
        ax.set_title(title, fontsize=10)


def draw_object(
    ax: Axes,
    vertices: np.ndarray,
    *,
    label: str | None = "object",
    vertex_labels: bool = False,
    vertex_prefix: str = "o",
    alpha: float = 1.0,
) -> None:
    """The object polygon, optionally with its vertices labelled o_1..o_k (CCW)."""
    ax.add_patch(
        Polygon(
            vertices,
            closed=True,
            fc=COLORS["object"],
            ec=COLORS["object_edge"],
            lw=1.5,
            alpha=alpha,
            label=label,
            zorder=1,
        )
    )
    if vertex_labels:
        c = vertices.mean(axis=0)
        for j, v in enumerate(vertices, start=1):
            d = v - c
            off = 0.18 * d / max(np.linalg.norm(d), 1e-9)
            ax.plot(*v, "o", ms=3, color=COLORS["object_edge"], zorder=3)
            ax.annotate(
                f"${vertex_prefix}_{{{j}}}$",
                v + off,
                ha="center",
                va="center",
                fontsize=9,
                color=COLORS["object_edge"],
            )


def draw_robots(
    ax: Axes,
    positions: np.ndarray,
    numbers: Sequence[int],
    *,
    radius: float = 0.1,
    failed: Iterable[int] = (),
    label: str | None = "robot",
    fontsize: float = 8,
    prefix: str = "",
    zorder: float = 5,
) -> None:
    """Robots as discs of radius ``radius`` numbered with their thesis numbers.

    Failed robots (thesis numbers in ``failed``) are black with white numbers.
    """
    failed = set(failed)
    first_ok = first_bad = True
    for q, k in zip(np.asarray(positions, dtype=float), numbers, strict=True):
        bad = k in failed
        lab = None
        if bad and first_bad:
            lab, first_bad = "failed robot", False
        elif not bad and first_ok:
            lab, first_ok = label, False
        ax.add_patch(
            Circle(
                q,
                radius,
                fc=COLORS["failed"] if bad else COLORS["robot"],
                ec="black",
                lw=0.8,
                zorder=zorder,
                label=lab,
            )
        )
        ax.annotate(
            f"{prefix}{k}",
            q,
            ha="center",
            va="center",
            fontsize=fontsize,
            color="white" if bad else "black",
            zorder=zorder + 1,
            fontweight="bold",
        )


def draw_obstacles(
    ax: Axes,
    positions: np.ndarray,
    labels: Sequence[str],
    *,
    radius: float = 0.1,
    rho_o: float | None = None,
    rho_c: float | None = None,
) -> None:
    """Obstacles as grey discs with labels; ``rho_o`` range dashed, ``rho_c`` dotted."""
    for i, (p, lab) in enumerate(zip(np.asarray(positions, dtype=float), labels, strict=True)):
        ax.add_patch(
            Circle(
                p,
                radius,
                fc=COLORS["obstacle"],
                ec="black",
                lw=0.8,
                zorder=4,
                label="obstacle" if i == 0 else None,
            )
        )
        ax.annotate(lab, p + np.array([radius, radius]) * 1.2, fontsize=9, zorder=6)
        if rho_o is not None:
            ax.add_patch(
                Circle(
                    p,
                    rho_o,
                    fill=False,
                    ls="--",
                    lw=0.8,
                    ec="dimgray",
                    zorder=2,
                    label=r"repulsive range $\rho_o$" if i == 0 else None,
                )
            )
        if rho_c is not None:
            ax.add_patch(
                Circle(
                    p,
                    rho_c,
                    fill=False,
                    ls=":",
                    lw=0.8,
                    ec="firebrick",
                    zorder=2,
                    label=r"collision range $\rho_c$" if i == 0 else None,
                )
            )


def arrow(
    ax: Axes,
    origin: np.ndarray,
    vector: np.ndarray,
    *,
    color: str,
    label: str | None = None,
    lw: float = 2.0,
    zorder: float = 7,
) -> FancyArrowPatch:
    """A data-space arrow from ``origin`` to ``origin + vector``."""
    o = np.asarray(origin, dtype=float)
    v = np.asarray(vector, dtype=float)
    patch = FancyArrowPatch(
        tuple(o),
        tuple(o + v),
        arrowstyle="-|>",
        mutation_scale=14,
        color=color,
        lw=lw,
        zorder=zorder,
        label=label,
        shrinkA=0,
        shrinkB=0,
    )
    ax.add_patch(patch)
    return patch


def flow_box(
    ax: Axes,
    xy: tuple[float, float],
    text: str,
    *,
    width: float = 3.2,
    height: float = 0.7,
    kind: str = "process",
    fontsize: float = 8.5,
) -> dict[str, tuple[float, float]]:
    """A flow-chart node centred at ``xy``; ``kind`` is process, decision or terminal.

    Returns the anchor points ``{"top", "bottom", "left", "right", "center"}``.
    """
    x, y = xy
    w, h = width, height
    if kind == "decision":
        pts = [(x, y + h / 2), (x + w / 2, y), (x, y - h / 2), (x - w / 2, y)]
        ax.add_patch(Polygon(pts, closed=True, fc="#fff4d6", ec="#9a6b00", lw=1.2))
    else:
        style = "round,pad=0.02,rounding_size=0.3" if kind == "terminal" else "square,pad=0.02"
        fc = "#e3f1e3" if kind == "terminal" else "#e6eef7"
        ax.add_patch(
            FancyBboxPatch(
                (x - w / 2, y - h / 2), w, h, boxstyle=style, fc=fc, ec="#35608a", lw=1.2
            )
        )
    ax.text(x, y, text, ha="center", va="center", fontsize=fontsize, wrap=False)
    return {
        "top": (x, y + h / 2),
        "bottom": (x, y - h / 2),
        "left": (x - w / 2, y),
        "right": (x + w / 2, y),
        "center": (x, y),
    }


def flow_link(
    ax: Axes,
    points: Sequence[tuple[float, float]],
    *,
    label: str | None = None,
    label_at: int = 0,
    label_offset: tuple[float, float] = (0.08, 0.08),
    color: str = "#333333",
) -> None:
    """A polyline arrow through ``points`` (last segment has the head), optional label."""
    pts = [np.asarray(p, dtype=float) for p in points]
    for a, b in itertools.pairwise(pts[:-1]):
        ax.plot([a[0], b[0]], [a[1], b[1]], color=color, lw=1.1)
    ax.add_patch(
        FancyArrowPatch(
            tuple(pts[-2]),
            tuple(pts[-1]),
            arrowstyle="-|>",
            mutation_scale=12,
            color=color,
            lw=1.1,
            shrinkA=0,
            shrinkB=0,
        )
    )
    if label:
        a, b = pts[label_at], pts[label_at + 1]
        m = (a + b) / 2
        ax.text(
            m[0] + label_offset[0],
            m[1] + label_offset[1],
            label,
            fontsize=8,
            color=color,
            ha="left",
            va="bottom",
        )
