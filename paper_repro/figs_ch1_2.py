"""Chapter 1-2 figures: the framework diagram, the geometry of Sec. 2.2, the formations.

* Fig. 1.1 -- the four stages, drawn from the package's own stage functions.
* Fig. 2.1-2.3 -- geometry of the formation problem, computed by the package.
* Fig. 2.4-2.6 -- optimal formations (Eq. 2.12) of the scenario files.
"""

from __future__ import annotations

import ast
import importlib
import inspect
import itertools
import textwrap

import numpy as np
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Polygon
from matplotlib.path import Path as MplPath

from .common import check_formation, formation_run, shoelace
from .context import Context
from .draw import COLORS, arrow, draw_object, draw_robots, finish_axes, new_figure
from .registry import Checks, FigureResult, figure, require

#: The thesis's four stages (Sec. 1.2) and the package function that performs each.
STAGES: tuple[tuple[str, str, str, str], ...] = (
    ("Stage 1", "Optimal formation", "Eq. 2.12 / 3.2", "mrs_convex.formation:solve_formation"),
    ("Stage 2", "Hungarian reassignment", "Eq. 3.3-3.4", "mrs_convex.assignment:assign_targets"),
    (
        "Stage 3",
        "IAPF repositioning with\ncooperative balance",
        "Sec. 3.3-3.6",
        "mrs_convex.reposition:reconfigure",
    ),
    ("Stage 4", "Transport resumption", "Eq. 4.1-4.3, Sec. 4.2", "mrs_convex.transport:transport"),
)


def _resolve(target: str) -> object | None:
    mod, _, name = target.partition(":")
    try:
        return getattr(importlib.import_module(mod), name, None)
    except ImportError:
        return None


def _called_names(target: str) -> set[str]:
    """Names of the functions called in the source of ``target`` (``module:function``)."""
    func = _resolve(target)
    if func is None:
        return set()
    tree = ast.parse(textwrap.dedent(inspect.getsource(func)))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            out.add(f.id if isinstance(f, ast.Name) else getattr(f, "attr", ""))
    return out


def _summary(func: object | None) -> str:
    doc = inspect.getdoc(func) if func is not None else None
    return (
        doc.split("\n\n")[0].replace("\n", " ").replace("``", "") if doc else "(not available yet)"
    )


@figure("fig_1_1")
def fig_1_1(ctx: Context) -> FigureResult:
    """Fig. 1.1: overview of the four stages, one box per package stage function."""
    fig, ax = new_figure(11.0, 4.6)
    ax.set_xlim(0, 22)
    ax.set_ylim(0.4, 8.9)
    ax.axis("off")
    checks = Checks()
    funcs = [_resolve(t) for *_, t in STAGES]
    xs = [2.6, 8.2, 13.8, 19.4]
    y = 5.2
    for (stage, title, ref, target), func, x in zip(STAGES, funcs, xs, strict=True):
        ax.add_patch(
            FancyBboxPatch(
                (x - 2.2, y - 2.6),
                4.4,
                5.2,
                boxstyle="round,pad=0.05,rounding_size=0.4",
                fc="#e6eef7" if func is not None else "#f7e6e6",
                ec="#35608a",
                lw=1.5,
            )
        )
        ax.text(x, y + 2.05, stage, ha="center", fontsize=11, fontweight="bold")
        ax.text(x, y + 1.05, title, ha="center", va="center", fontsize=10)
        ax.text(x, y - 0.05, ref, ha="center", fontsize=8.5, style="italic")
        mod, _, name = target.partition(":")
        ax.text(
            x,
            y - 0.75,
            f"{mod}.\n{name}()",
            ha="center",
            va="top",
            fontsize=7.5,
            family="monospace",
            color="#35608a",
        )
        doc = textwrap.fill(_summary(func), 32)
        ax.text(x, y - 1.75, "\n".join(doc.splitlines()[:4]), ha="center", va="top", fontsize=6.5)
        checks.add(
            f"stage_{stage[-1]}_function_exists",
            callable(func),
            f"{target.replace(':', '.')}" + ("" if callable(func) else " missing"),
        )
    for a, b in itertools.pairwise(xs):
        ax.add_patch(
            FancyArrowPatch(
                (a + 2.45, y), (b - 2.45, y), arrowstyle="-|>", mutation_scale=18, lw=1.6
            )
        )
    # the fault loop: transport -> (severe faults: pause) -> stage 1 again
    ax.add_patch(
        FancyArrowPatch(
            (xs[3], y - 2.65),
            (xs[0], y - 2.65),
            connectionstyle="bar,fraction=-0.06",
            arrowstyle="-|>",
            mutation_scale=18,
            lw=1.4,
            color="firebrick",
        )
    )
    ax.text(
        (xs[0] + xs[3]) / 2,
        0.95,
        "severe faults detected: transport pauses, failed robots become static obstacles,\n"
        "a new optimal formation is computed for the healthy robots",
        ha="center",
        fontsize=8.5,
        color="firebrick",
    )
    ax.text(
        xs[0] - 2.2,
        y + 3.2,
        "Start: all robots in the initial optimal formation (Stage 1) carry the object",
        fontsize=9,
    )
    ax.set_title("Fig. 1.1 - severe fault accommodation in MRS transportation", fontsize=11)
    calls = (
        _called_names("mrs_convex.mission:run_mission")
        | _called_names("mrs_convex.mission:_MissionRun")  # the stage sequence
        | _called_names("mrs_convex.reposition:reconfigure")
    )
    names = [t.partition(":")[2] for *_, t in STAGES]
    chained = all(n in calls for n in names)
    checks.add(
        "mission_chains_the_stages",
        chained,
        "run_mission / reconfigure call "
        + ", ".join(f"{n}{'' if n in calls else ' (NOT)'}" for n in names),
    )
    return FigureResult(fig, checks)


@figure("fig_2_1", scenario="fig_2_1.toml")
def fig_2_1(ctx: Context) -> FigureResult:
    """Fig. 2.1: object o_j, robots q_i, c_o and c_r in a global frame."""
    run = formation_run(ctx, "fig_2_1")
    poly, q = run.polygon, np.asarray(run.formation.positions, dtype=float)
    v = poly.vertices
    c_o, c_r = poly.centroid, q.mean(axis=0)
    fig, ax = new_figure(9.0, 5.6)
    draw_object(ax, v, vertex_labels=True)
    draw_robots(ax, q, range(1, len(q) + 1), radius=run.scenario.formation.r, prefix="")
    for i, p in enumerate(q, start=1):
        ax.annotate(f"$q_{{{i}}}$", p + np.array([0.13, -0.2]), fontsize=9)
    ax.plot(*c_o, "x", ms=11, mew=2.2, color="tab:red", label="$c_o$ object centroid (Eq. 2.4)")
    ax.plot(*c_r, "+", ms=15, mew=1.5, color="tab:blue", label="$c_r$ formation centroid")
    ax.annotate("$c_o = c_r$", c_o + np.array([0.12, 0.12]), fontsize=10)
    # the global frame
    o = np.zeros(2)
    arrow(ax, o, [0.8, 0], color="black", lw=1.4)
    arrow(ax, o, [0, 0.8], color="black", lw=1.4)
    ax.annotate("$X$", (0.85, -0.1), fontsize=10)
    ax.annotate("$Y$", (-0.15, 0.85), fontsize=10)
    ax.annotate("$O$", (-0.25, -0.25), fontsize=10)
    arrow(ax, o, c_o, color="tab:red", lw=1.0, label=r"$\vec{O C_o}$")
    arrow(ax, o, q[0], color="tab:gray", lw=1.0, label=r"$\vec{O Q_1}$")
    ax.set_xlim(-0.6, max(v[:, 0].max(), q[:, 0].max()) + 0.6)
    ax.set_ylim(-0.6, max(v[:, 1].max(), q[:, 1].max()) + 0.6)
    finish_axes(ax, f"Fig. 2.1 - MRS transporting an object ({poly.k} vertices, {len(q)} robots)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)

    checks = Checks()
    area, c_indep = shoelace(v)
    checks.add("vertices_ccw", area > 0, f"signed area {area:.4f} m^2 > 0 (o_1..o_{poly.k} CCW)")
    err = float(np.linalg.norm(c_indep - c_o))
    checks.add("c_o_is_eq_2_4", err < 1e-9, f"|c_o - Eq. 2.4 recomputed| = {err:.1e} m")
    check_formation(checks, run, len(q), poly.k)
    return FigureResult(fig, checks, scenario="fig_2_1.toml", metrics={"c_o": c_o, "c_r": c_r})


@figure("fig_2_2", scenario="fig_2_2.toml")
def fig_2_2(ctx: Context) -> FigureResult:
    """Fig. 2.2: d_ce_i from c_o to edge Q_i Q_{i+1}, and the parallelogram of Eq. 2.2."""
    from mrs_convex.geometry import angular_order, edge_distance

    run = formation_run(ctx, "fig_2_2")
    poly, q = run.polygon, np.asarray(run.formation.positions, dtype=float)
    c_o = poly.centroid
    order = angular_order(q, c_o)
    a_all, b_all = q[order], np.roll(q[order], -1, axis=0)
    d_lib = edge_distance(a_all, b_all, c_o)  # the library's distance (Eq. 2.3)

    fig, ax = new_figure(10.0, 5.8)
    draw_object(ax, poly.vertices, alpha=0.6)
    ax.add_patch(
        Polygon(
            q[order],
            closed=True,
            fill=False,
            ls="--",
            ec="tab:blue",
            lw=1.2,
            label="formation polygon (angular order)",
        )
    )
    checks = Checks()
    drawn, par_ratio, foot_err = [], [], []
    hi = 0  # highlighted edge: Q_i = the first robot in angular order
    for e, (a, b) in enumerate(zip(a_all, b_all, strict=True)):
        ab = b - a
        t = float(np.dot(c_o - a, ab) / np.dot(ab, ab))
        foot = a + t * ab
        drawn.append(float(np.linalg.norm(c_o - foot)))
        corners = np.array([a, b, b + (c_o - a), c_o])
        par_area = abs(shoelace(corners)[0])
        par_ratio.append(par_area / float(np.linalg.norm(ab)))
        foot_err.append(abs(float(np.cross(np.append(ab, 0), np.append(foot - a, 0))[2])))
        ls, lw, col = ("-", 2.0, "tab:red") if e == hi else (":", 1.0, "tab:gray")
        ax.plot(
            [c_o[0], foot[0]],
            [c_o[1], foot[1]],
            ls=ls,
            lw=lw,
            color=col,
            label="$d_{ce_i}$ (perpendicular from $C_o$)" if e == hi else None,
        )
        if e == hi:
            ax.add_patch(
                Polygon(
                    corners,
                    closed=True,
                    fc="tab:orange",
                    alpha=0.25,
                    ec="tab:orange",
                    lw=1.2,
                    label="parallelogram of Eq. 2.2",
                )
            )
            ext = np.array([a - 0.25 * ab, b + 0.25 * ab])
            ax.plot(ext[:, 0], ext[:, 1], color="tab:blue", lw=0.8)
            arrow(ax, a, ab, color="tab:blue", lw=1.8, label=r"$\vec{Q_i Q_{i+1}}$")
            arrow(ax, a, c_o - a, color="tab:green", lw=1.8, label=r"$\vec{Q_i C_o}$")
            mid = (c_o + foot) / 2
            ax.annotate(
                f"$d_{{ce_i}}$ = {drawn[-1]:.3f} m",
                mid + np.array([0.08, 0.05]),
                fontsize=9,
                color="tab:red",
            )
            ax.plot(*foot, "s", ms=4, color="tab:red")
            ia, ib = int(order[0]) + 1, int(order[1 % len(order)]) + 1
            ax.annotate(f"$Q_i$ (robot {ia})", a + np.array([0.12, -0.28]), fontsize=9)
            ax.annotate(f"$Q_{{i+1}}$ (robot {ib})", b + np.array([0.12, 0.12]), fontsize=9)
    draw_robots(ax, q, range(1, len(q) + 1), radius=run.scenario.formation.r)
    ax.plot(*c_o, "x", ms=10, mew=2, color="black", label="$C_o$ object centroid")
    ax.annotate("$C_o$", c_o + np.array([-0.3, 0.1]), fontsize=10)
    finish_axes(ax, r"Fig. 2.2 - $d_{ce_i}\,\|Q_iQ_{i+1}\| = \|Q_iQ_{i+1} \times Q_iC_o\|$")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)

    drawn_a, lib_a, ratio_a = np.array(drawn), np.asarray(d_lib), np.array(par_ratio)
    err_lib = float(np.max(np.abs(drawn_a - lib_a)))
    err_par = float(np.max(np.abs(ratio_a - drawn_a)))
    checks.add(
        "drawn_d_ce_is_library_edge_distance",
        err_lib < 1e-9,
        f"max |drawn - geometry.edge_distance| = {err_lib:.1e} m over {len(q)} edges",
    )
    checks.add(
        "d_ce_is_parallelogram_area_over_base",
        err_par < 1e-9,
        f"max |area/base - d_ce| = {err_par:.1e} m (Eq. 2.2-2.3)",
    )
    checks.add(
        "perpendicular_foot_on_edge_line",
        max(foot_err) < 1e-9,
        f"max |cross| = {max(foot_err):.1e}",
    )
    from mrs_convex.formation.problem import formation_objective

    w = run.scenario.formation.w
    obj = float(np.sum(drawn_a) + w * np.sum(np.sum((q - c_o) ** 2, axis=1)))
    lib_obj = formation_objective(q, c_o, w)
    checks.add(
        "objective_eq_2_1_from_drawn_distances",
        abs(obj - lib_obj) < 1e-8,
        f"sum d_ce + w sum d_cq^2 = {obj:.5f} (library {lib_obj:.5f})",
    )
    check_formation(checks, run, len(q), poly.k)
    return FigureResult(
        fig, checks, scenario="fig_2_2.toml", metrics={"d_ce": drawn_a, "objective": obj}
    )


@figure("fig_2_3", scenario="fig_2_3.toml")
def fig_2_3(ctx: Context) -> FigureResult:
    """Fig. 2.3: CCW polygon, interior left of each O_j O_{j+1}; signs of Eq. 2.7."""
    run = formation_run(ctx, "fig_2_3")
    poly, q = run.polygon, np.asarray(run.formation.positions, dtype=float)
    v = poly.vertices
    m = poly.halfplanes  # rows (a_j, b_j, c_j), Eq. 2.7/2.9
    k = poly.k
    lo, hi = v.min(axis=0) - 0.7, v.max(axis=0) + 0.7
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 31), np.linspace(lo[1], hi[1], 31))
    samples = np.column_stack([gx.ravel(), gy.ravel()])
    vals = np.column_stack([samples, np.ones(len(samples))]) @ m.T  # (s, k)
    inside_eq28 = np.all(vals <= 0, axis=1)
    inside_path = MplPath(np.vstack([v, v[:1]]), closed=True).contains_points(samples)
    boundary = np.abs(poly.boundary_distance(samples)) < 1e-3

    fig, ax = new_figure(9.6, 6.0)
    # left half-plane of edge O_1 O_2, shaded
    a, b = v[0], v[1]
    d = (b - a) / np.linalg.norm(b - a)
    n_left = np.array([-d[1], d[0]])
    big = 20.0
    half = np.array(
        [a - big * d, b + big * d, b + big * d + big * n_left, a - big * d + big * n_left]
    )
    ax.add_patch(
        Polygon(
            half,
            closed=True,
            fc="tab:green",
            alpha=0.08,
            ec="none",
            label=r"left of $\vec{O_1O_2}$: $a_1x+b_1y+c_1<0$",
        )
    )
    ax.plot(*np.array([a - big * d, b + big * d]).T, color="tab:green", lw=0.8, ls="--")
    draw_object(ax, v, vertex_labels=True, vertex_prefix="O", alpha=0.7)
    for j in range(k):
        p0, p1 = v[j], v[(j + 1) % k]
        arrow(ax, p0 + 0.1 * (p1 - p0), 0.8 * (p1 - p0), color=COLORS["object_edge"], lw=1.6)
        mid = (p0 + p1) / 2
        dj = (p1 - p0) / np.linalg.norm(p1 - p0)
        nl = np.array([-dj[1], dj[0]])
        for sign, side, col in (("\u2212", 1.0, "tab:green"), ("+", -1.0, "tab:red")):
            ax.annotate(
                sign,
                mid + side * 0.26 * nl,
                ha="center",
                va="center",
                fontsize=11,
                color=col,
                fontweight="bold",
                bbox={"boxstyle": "circle,pad=0.15", "fc": "white", "ec": col, "lw": 0.8},
            )
    ok = samples[inside_eq28]
    bad = samples[~inside_eq28]
    ax.plot(
        ok[:, 0], ok[:, 1], ".", ms=2.5, color="tab:green", label=r"$M\,[p;1] \preceq 0$ (Eq. 2.8)"
    )
    ax.plot(
        bad[:, 0],
        bad[:, 1],
        ".",
        ms=1.5,
        color="tab:red",
        alpha=0.35,
        label="some row of $M\\,[p;1] > 0$",
    )
    draw_robots(ax, q, range(1, len(q) + 1), radius=run.scenario.formation.r)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    finish_axes(ax, "Fig. 2.3 - CCW polygon: interior on the left of every $\\vec{O_jO_{j+1}}$")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)

    checks = Checks()
    area, _ = shoelace(v)
    checks.add("stored_ccw", area > 0, f"signed area {area:.4f} m^2 > 0")
    rev = type(poly)(v[::-1])
    checks.add(
        "cw_input_is_reversed_to_ccw",
        np.allclose(rev.halfplanes, m) or np.allclose(shoelace(rev.vertices)[0], area),
        "ConvexPolygon(CW vertices) stores CCW",
    )
    nxt = np.roll(v, -1, axis=0)
    m_indep = np.column_stack(
        [nxt[:, 1] - v[:, 1], v[:, 0] - nxt[:, 0], nxt[:, 0] * v[:, 1] - v[:, 0] * nxt[:, 1]]
    )
    checks.add(
        "halfplanes_are_eq_2_7",
        np.allclose(m, m_indep, atol=1e-12),
        "rows (a_j, b_j, c_j) = (y_{j+1}-y_j, x_j-x_{j+1}, x_{j+1}y_j-x_jy_{j+1})",
    )
    interior = inside_path & ~boundary
    exterior = ~inside_path & ~boundary
    checks.add(
        "interior_samples_satisfy_Mv_le_0",
        bool(np.all(inside_eq28[interior])),
        f"{int(interior.sum())} interior samples (matplotlib point-in-polygon), all M v <= 0",
    )
    checks.add(
        "exterior_samples_violate_a_row",
        not bool(np.any(inside_eq28[exterior])),
        f"{int(exterior.sum())} exterior samples, each with some row > 0",
    )
    left_neg = []
    for j in range(k):
        p0, p1 = v[j], v[(j + 1) % k]
        mid = (p0 + p1) / 2
        dj = p1 - p0
        nl = np.array([-dj[1], dj[0]]) / np.linalg.norm(dj)
        row = m[j]
        left_neg.append(
            row @ np.append(mid + 0.05 * nl, 1) < 0 < row @ np.append(mid - 0.05 * nl, 1)
        )
    checks.add(
        "left_of_each_edge_is_negative",
        all(left_neg),
        f"{sum(left_neg)}/{k} edges: left of O_jO_j+1 < 0 < right",
    )
    qv = np.column_stack([q, np.ones(len(q))]) @ m.T
    checks.add(
        "robots_on_left_of_every_edge",
        bool(np.all(qv <= 1e-9)),
        f"max (M v) over {len(q)} robots = {float(qv.max()):.3f}",
    )
    return FigureResult(fig, checks, scenario="fig_2_3.toml")


def _formation_figure(ctx: Context, key: str, n: int, k: int, letter: str) -> FigureResult:
    plotting = require("mrs_convex.plotting", "formation_figure")
    run = formation_run(ctx, key)
    poly, res = run.polygon, run.formation
    q = np.asarray(res.positions, dtype=float)
    fp = run.scenario.formation
    fig = plotting.formation_figure(
        poly,
        q,
        r=fp.r,
        title=f"Fig. {key[4:].replace('_', '.')} - optimal formation of {n} robots, {k} vertices "
        f"({letter})\nEq. 2.1 objective {res.objective:.3f}; d_r = {fp.d_r} m, w = {fp.w}, "
        f"margin {fp.margin} m; {res.method}/{res.backend}",
    )
    checks = Checks()
    check_formation(checks, run, n, k)
    return FigureResult(
        fig,
        checks,
        scenario=f"{key}.toml",
        metrics={
            "objective": float(res.objective),
            "max_violation": float(res.max_violation),
            "start": res.start,
            "solve_time_s": float(res.times.get("total", 0.0)),
        },
    )


@figure("fig_2_4", scenario="fig_2_4.toml")
def fig_2_4(ctx: Context) -> FigureResult:
    """Fig. 2.4: 12 robots under an object with 15 vertices."""
    return _formation_figure(ctx, "fig_2_4", 12, 15, "a")


@figure("fig_2_5", scenario="fig_2_5.toml")
def fig_2_5(ctx: Context) -> FigureResult:
    """Fig. 2.5: 6 robots under an object with 7 vertices."""
    return _formation_figure(ctx, "fig_2_5", 6, 7, "b")


@figure("fig_2_6", scenario="fig_2_6.toml")
def fig_2_6(ctx: Context) -> FigureResult:
    """Fig. 2.6: 4 robots under an object with 6 vertices."""
    return _formation_figure(ctx, "fig_2_6", 4, 6, "c")
