"""Chapter 3 scenario figures: local minima, the balance test, and the three reconfigurations.

* Fig. 3.2, 3.3 -- the two kinds of IAPF local minimum of Sec. 3.4 (one obstacle on the
  path; two overlapping fields), from a run of the package's repositioning loop.
* Fig. 3.5, 3.6 -- the balance test of Sec. 3.5 (Eq. 3.14, triangles, "others alone").
* Fig. 3.8-3.10 -- reconfiguration of the six survivors of Fig. 2.4's formation, and the
  resultant force on robots 4 and 11 with the points a-e of the text.
* Fig. 3.11 -- the four survivors of Fig. 2.5's formation, boundary field and obstacle B.
* Fig. 3.12 -- the three survivors of Fig. 2.6's formation, the order 3-4-1.

Every figure runs its ``scenarios/fig_3_*.toml`` through :func:`mrs_convex.scenario.run_scenario`
(the thesis's IAPF, Table 3.1, safety off) and checks the narrated events on the result.

The reconfiguration runs are shared with chapter 4 (Fig. 4.2, 4.4, 4.5 start from their
final positions): :func:`reconfiguration_run` memoises them as ``"run:fig_3_8"``,
``"run:fig_3_11"`` and ``"run:fig_3_12"`` (a :class:`mrs_convex.scenario.ScenarioRun`
whose ``result`` is the ``ReconfigurationResult``). They start from the memoised
formations of Fig. 2.4-2.6, so each figure is in the group of its chapter-2 figure
(``group="fig_2_4"``, ...): a parallel run builds them in one worker and solves each
formation once.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .context import Context
from .registry import Checks, FigureResult, figure, require
from .runs import BASE_FORMATION, formation_run, reconfiguration_run, scenario_run

__all__ = ["BASE_FORMATION", "reconfiguration_run"]

_FORCE_COLOR = "#1f3b73"


# -- runs ---------------------------------------------------------------------------------


def _index(move: Any, t: float) -> int:
    """Sample of ``move`` at time ``t`` (events carry the sample time)."""
    k = int(np.argmin(np.abs(np.asarray(move.times) - t)))
    return k


def _first(res: Any, kind: str, robot: int) -> Any:
    evs = res.events_of(kind, robot)
    return evs[0] if evs else None


def _env(run: Any) -> list[Any]:
    return [o for o in run.obstacles if o.failed_robot is None]


def _segment_offset(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(parameter along a->b, distance from the line) of point p."""
    d = b - a
    t = float(np.dot(p - a, d) / np.dot(d, d))
    off = float(abs(d[0] * (p - a)[1] - d[1] * (p - a)[0]) / np.linalg.norm(d))
    return t, off


def _travel(res: Any) -> dict[int, float]:
    return {int(k): float(v) for k, v in res.travel.items()}


def _map_axes(ax: Any, poly: Any, title: str, *, margin: float = 0.35) -> None:
    lo = poly.vertices.min(axis=0) - margin
    hi = poly.vertices.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.25)
    ax.set_title(title, fontsize=10)


def _legend(ax: Any, **kw: Any) -> None:
    handles, labels = ax.get_legend_handles_labels()
    seen: dict[str, Any] = {}
    for h, lab in zip(handles, labels, strict=True):
        if lab and not lab.startswith("_") and lab not in seen:
            seen[lab] = h
    opts = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "fontsize": 8}
    opts.update(kw)
    ax.legend(list(seen.values()), list(seen), **opts)


# -- Fig. 3.2 / 3.3: local minima ----------------------------------------------------------


def _local_minimum_figure(ctx: Context, key: str, letter: str) -> tuple[Any, Any, dict]:
    """Shared drawing of Fig. 3.2/3.3; returns (figure, run, measured values)."""
    plotting = require("mrs_convex.plotting", "draw_force_magnitude", "draw_obstacles")
    iapf = require("mrs_convex.iapf", "robot_forces")
    run = scenario_run(ctx, key, None)
    sc, res = run.scenario, run.result
    mover = int(res.executed_order[0]) if res.executed_order else 1
    move = res.moves[mover]
    lm = _first(res, "local_minimum", mover)
    tt = _first(res, "temporary_target", mover)
    poly, par = sc.polygon, sc.reposition
    env = _env(run)
    k_b = _index(move, lm.t) if lm is not None else len(move.times) - 1
    q_b = move.path[k_b]
    target = res.targets[mover]
    # what the robot avoids while it moves: environment obstacles and every other robot
    others = [j for j in res.robot_ids if j != mover]
    ids = list(res.robot_ids)
    obs_pos = np.array(
        [o.position for o in env] + [res.start_positions[ids.index(j)] for j in others]
    )
    obs_lab = [o.label for o in env] + [f"robot {j}" for j in others]
    f_b = iapf.robot_forces(q_b, target, poly, obs_pos, par)

    fig, (ax, axf) = plotting.new_figure(1, 2, figsize=(11.5, 5.4), width_ratios=[1.3, 1.0])
    plotting.draw_object(ax, poly)
    plotting.draw_obstacles(ax, env, rho_o=par.rho_o, rho_c=par.rho_c)
    fail = [int(k) for k in res.failed]
    if fail:
        plotting.draw_failed_robots(
            ax, [res.start_positions[ids.index(k)] for k in fail], fail, rho_o=par.rho_o
        )
    wait = [j for j in others if j not in fail]
    plotting.draw_robots(
        ax, [res.start_positions[ids.index(j)] for j in wait], wait, label="waiting robot"
    )
    plotting.draw_robots(ax, [move.start], [mover], label=f"robot {mover} (start)")
    p = move.path
    ax.plot(p[: k_b + 1, 0], p[: k_b + 1, 1], color="tab:blue", lw=2.0, label="IAPF path")
    ax.plot(
        p[k_b:, 0],
        p[k_b:, 1],
        color="tab:blue",
        lw=1.0,
        ls="--",
        alpha=0.45,
        label="escape via temporary target (Sec. 3.4)",
    )
    if tt is not None:
        plotting.draw_temporary_targets(ax, [tt.detail["point"]])
    ax.plot(*target, marker="*", ms=15, color="tab:green", ls="none", label="target $Q_d$")
    ax.plot(
        [move.start[0], target[0]],
        [move.start[1], target[1]],
        ls=":",
        color="tab:green",
        lw=1.2,
        label="segment robot $\\to$ target",
    )
    ax.plot(
        *q_b, marker="o", ms=9, mfc="none", mec="#c62828", mew=2.0, ls="none", label="stall point"
    )
    scale = 0.06
    for vec, col, lab in (
        (f_b.att, "tab:green", "$F_{att}$ at the stall"),
        (f_b.rep_o, "tab:red", "$F_{rep,o}$ at the stall"),
        (f_b.rep_e, "tab:purple", "$F_{rep,e}$ at the stall"),
    ):
        if float(np.linalg.norm(vec)) > 1e-6:
            ax.annotate(
                "",
                q_b + scale * vec,
                q_b,
                arrowprops={"arrowstyle": "-|>", "color": col, "lw": 2.0},
                zorder=9,
            )
            ax.plot([], [], color=col, lw=2.0, label=lab)
    ax.annotate(
        f"local minimum\n$|F|$ = {np.linalg.norm(f_b.total):.3f} m/s",
        q_b,
        xytext=(-75, -55),
        textcoords="offset points",
        fontsize=9,
        color="#c62828",
        arrowprops={"arrowstyle": "-", "color": "#c62828", "lw": 0.8},
    )
    plotting.draw_centroids(ax, poly)
    _map_axes(ax, poly, f"Fig. 3.{2 if letter == 'a' else 3} - IAPF local minimum ({letter})")
    _legend(ax, loc="upper left", bbox_to_anchor=(0.0, -0.12), ncol=3)

    upto = max(k_b + 1, 2)
    ev = [e for e in res.events if e.robot == mover and e.kind == "local_minimum"][:1]
    plotting.draw_force_magnitude(
        axf, move.times[:upto], move.force_magnitude[:upto], events=ev, log=True
    )
    axf.axhline(sc.motion.force_tol, color="#c62828", ls=":", lw=1.0)
    axf.annotate(
        "force_tol (local-minimum condition)",
        (move.times[0], sc.motion.force_tol),
        xytext=(4, 4),
        textcoords="offset points",
        fontsize=8,
        color="#c62828",
    )
    axf.set_title(f"resultant force on robot {mover} until it stalls", fontsize=10)
    _legend(axf, loc="upper right", bbox_to_anchor=(1.0, 1.0))
    measured = {
        "mover": mover,
        "lm": lm,
        "tt": tt,
        "k_b": k_b,
        "q_b": q_b,
        "forces": f_b,
        "obs_labels": obs_lab,
        "target": target,
        "env": env,
    }
    return fig, run, measured


def _stall_checks(checks: Checks, run: Any, m: dict) -> None:
    """The checks Fig. 3.2 and 3.3 share: |F| ~ 0 away from the target, forces cancel."""
    sc, res = run.scenario, run.result
    move = res.moves[m["mover"]]
    f_b = m["forces"]
    mag = float(np.linalg.norm(f_b.total))
    logged = float(move.force_magnitude[m["k_b"]])
    checks.add(
        "resultant_near_zero_at_stall",
        m["lm"] is not None and logged < sc.motion.force_tol and abs(mag - logged) < 1e-9,
        f"|F| = {logged:.4f} m/s at t = {move.times[m['k_b']]:.3f} s (force_tol = "
        f"{sc.motion.force_tol}); recomputed {mag:.4f}",
    )
    dist = float(np.linalg.norm(m["target"] - m["q_b"]))
    checks.add(
        "stall_far_from_target",
        dist > 0.5,
        f"distance to the target at the stall {dist:.3f} m",
    )
    att = float(np.linalg.norm(f_b.att))
    rep = float(np.linalg.norm(f_b.rep_o))
    checks.add(
        "attraction_cancelled_by_repulsion",
        att > 20 * max(mag, 1e-12) and rep > 20 * max(mag, 1e-12),
        f"|F_att| = {att:.2f}, |F_rep,o| = {rep:.2f}, |F| = {mag:.4f} m/s",
    )
    k = m["k_b"]
    win = max(1, round(0.01 / sc.motion.dt))
    moved = float(np.linalg.norm(move.path[k] - move.path[max(0, k - win)]))
    top = float(np.max(np.linalg.norm(move.command[: k + 1], axis=1)))
    speed = moved / (win * sc.motion.dt)
    checks.add(
        "robot_stalls",
        speed < 0.1 and top > 10 * speed,
        f"speed {speed:.3f} m/s over the last {win * sc.motion.dt:.2f} s before the stall "
        f"(top speed before: {top:.2f} m/s)",
    )


@figure("fig_3_2", scenario="fig_3_2.toml")
def fig_3_2(ctx: Context) -> FigureResult:
    """Fig. 3.2: local minimum (a) -- an obstacle right on the segment robot -> target."""
    fig, run, m = _local_minimum_figure(ctx, "fig_3_2", "a")
    res = run.result
    checks = Checks()
    a = m["env"][0]
    t, off = _segment_offset(a.position, res.moves[m["mover"]].start, m["target"])
    checks.add(
        "obstacle_on_segment_robot_target",
        0.0 < t < 1.0 and off < 1e-9,
        f"obstacle {a.label} at {t:.2f} of the segment, {off:.1e} m off it",
    )
    lm = m["lm"]
    checks.add(
        "trapped_by_A_alone",
        lm is not None and tuple(lm.by) == (a.label,),
        f"local_minimum by {None if lm is None else list(lm.by)}",
    )
    tq, _ = _segment_offset(m["q_b"], res.moves[m["mover"]].start, m["target"])
    checks.add(
        "stall_in_front_of_obstacle",
        tq < t and float(np.linalg.norm(m["q_b"] - a.position)) <= run.scenario.reposition.rho_o,
        f"stall at {tq:.2f} of the segment (obstacle at {t:.2f}), "
        f"{np.linalg.norm(m['q_b'] - a.position):.3f} m from {a.label}",
    )
    _stall_checks(checks, run, m)
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario="fig_3_2.toml",
        metrics={
            "stall_point": m["q_b"],
            "stall_force": float(np.linalg.norm(m["forces"].total)),
            "t_stall": None if lm is None else lm.t,
        },
    )


@figure("fig_3_3", scenario="fig_3_3.toml")
def fig_3_3(ctx: Context) -> FigureResult:
    """Fig. 3.3: local minimum (b) -- overlapping fields of two obstacles."""
    fig, run, m = _local_minimum_figure(ctx, "fig_3_3", "b")
    res, par = run.result, run.scenario.reposition
    start = res.moves[m["mover"]].start
    env = m["env"]
    checks = Checks()
    offs = [_segment_offset(o.position, start, m["target"]) for o in env]
    d = m["target"] - start
    sides = [np.sign(d[0] * (o.position - start)[1] - d[1] * (o.position - start)[0]) for o in env]
    checks.add(
        "two_obstacles_beside_the_path",
        len(env) == 2
        and all(0 < t < 1 and off > par.rho_c for t, off in offs)
        and sides[0] != sides[1],
        "; ".join(
            f"{o.label}: {t:.2f} along, {off:.2f} m off"
            for o, (t, off) in zip(env, offs, strict=True)
        ),
    )
    gap = float(np.linalg.norm(env[0].position - env[1].position)) if len(env) == 2 else 0.0
    checks.add(
        "repulsive_fields_overlap",
        0 < gap < 2 * par.rho_o,
        f"|A - B| = {gap:.2f} m < 2 rho_o = {2 * par.rho_o} m",
    )
    lm = m["lm"]
    labels = {o.label for o in env}
    checks.add(
        "trapped_by_A_and_B",
        lm is not None and set(lm.by) == labels,
        f"local_minimum by {None if lm is None else list(lm.by)}",
    )
    f_b = m["forces"]
    per = np.linalg.norm(f_b.rep_o1 + f_b.rep_o2, axis=1)
    both = [float(per[m["obs_labels"].index(lab)]) for lab in sorted(labels)]
    checks.add(
        "both_fields_push_at_stall",
        min(both) > 1.0,
        "|F_rep| of "
        + ", ".join(f"{lab}: {v:.2f}" for lab, v in zip(sorted(labels), both, strict=True)),
    )
    _stall_checks(checks, run, m)
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario="fig_3_3.toml",
        metrics={
            "stall_point": m["q_b"],
            "stall_force": float(np.linalg.norm(f_b.total)),
            "t_stall": None if lm is None else lm.t,
        },
    )


# -- Fig. 3.5 / 3.6: the balance test of Sec. 3.5 ------------------------------------------


def _clip(poly: np.ndarray, a: np.ndarray, b: np.ndarray, side: float) -> np.ndarray:
    """Part of convex polygon ``poly`` where ``side * Eq. 3.14 sign`` w.r.t. line a-b is >= 0."""

    def s(p: np.ndarray) -> float:
        return side * ((b[1] - a[1]) * p[0] + (a[0] - b[0]) * p[1] + (b[0] * a[1] - a[0] * b[1]))

    out: list[np.ndarray] = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        sp, sq = s(p), s(q)
        if sp >= 0:
            out.append(p)
        if sp * sq < 0:
            out.append(p + (q - p) * (sp / (sp - sq)))
    return np.array(out).reshape(-1, 2)


def _eq_3_14(p: np.ndarray, prev: np.ndarray, nxt: np.ndarray) -> float:
    """Eq. 3.14 written out (the neighbours q_{i-1} = prev, q_{i+1} = nxt)."""
    (x, y), (xp, yp), (xn, yn) = p, prev, nxt
    return float((yn - yp) * x + (xp - xn) * y + (xn * yp - xp * yn))


def _in_triangle(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
    """Barycentric point-in-triangle test (closed)."""
    m = np.array([b - a, c - a]).T
    u, v = np.linalg.solve(m, p - a)
    return bool(u >= 0 and v >= 0 and u + v <= 1)


def _balance_figure(ctx: Context, key: str, number: str, letter: str) -> tuple[Any, Checks, dict]:
    plotting = require("mrs_convex.plotting", "draw_object", "draw_robots")
    balance = require("mrs_convex.balance", "reposition_feasible")
    geometry = require("mrs_convex.geometry", "convex_hull", "hull_margin")
    run = scenario_run(ctx, key, None)
    sc, res = run.scenario, run.result
    poly = sc.polygon
    c_o = poly.centroid
    ids = list(res.robot_ids)
    mover = int(res.planned_order[0])
    i = ids.index(mover)
    q = res.start_positions
    cur, tgt = q[i], res.targets[mover]
    rest = [j for j in range(len(ids)) if j != i]
    others = q[rest]
    labels = [f"robot {ids[j]}" for j in rest]
    dec = balance.reposition_feasible(c_o, cur, tgt, others, labels=labels)
    nb = dec.neighbours
    prev, nxt = (others[nb[0]], others[nb[1]]) if nb is not None else (others[0], others[1])
    nb_ids = [ids[rest[j]] for j in nb] if nb is not None else []

    fig, ax = plotting.new_figure(figsize=(9.6, 6.2))
    plotting.draw_object(ax, poly, face=None)
    verts = poly.vertices
    for side, col, name in (
        (1.0, "#dbe9f6", "region of the current position"),
        (-1.0, "#f6e7d2", "other region"),
    ):
        part = _clip(verts, prev, nxt, side * np.sign(_eq_3_14(cur, prev, nxt)))
        if len(part) >= 3:
            from matplotlib.patches import Polygon

            ax.add_patch(Polygon(part, closed=True, fc=col, ec="none", zorder=0.5, label=name))
    d = nxt - prev
    far = 3.0 * float(np.max(np.ptp(verts, axis=0)))
    line = np.array([prev - far * d / np.linalg.norm(d), nxt + far * d / np.linalg.norm(d)])
    seg = _clip_line(line, verts)
    ax.plot(
        seg[:, 0],
        seg[:, 1],
        color="#6a1b9a",
        lw=1.6,
        ls="-.",
        label=f"split line through robots {nb_ids[0]} and {nb_ids[1]}" if nb_ids else "split line",
    )
    from matplotlib.patches import Polygon

    if dec.case != "others_alone":
        for a, hatch, lab in (
            (prev, "///", f"triangle (robot {nb_ids[0]}, $q_i$, $q_{{d_i}}$)"),
            (nxt, "\\\\\\", f"triangle (robot {nb_ids[1]}, $q_i$, $q_{{d_i}}$)"),
        ):
            ax.add_patch(
                Polygon(
                    np.array([a, cur, tgt]),
                    closed=True,
                    fill=False,
                    hatch=hatch,
                    ec="#2e7d32",
                    lw=1.0,
                    zorder=2,
                    label=lab,
                )
            )
    hull_all = q[geometry.convex_hull(q)]
    ax.plot(
        *np.vstack([hull_all, hull_all[:1]]).T,
        color="#1565c0",
        lw=1.0,
        ls="--",
        label="support polygon (all robots)",
    )
    if dec.case == "others_alone":
        h = others[geometry.convex_hull(others)]
        ax.add_patch(
            Polygon(
                h,
                closed=True,
                fc="#c8e6c9",
                ec="#2e7d32",
                lw=1.2,
                alpha=0.55,
                zorder=0.8,
                label="others' support polygon",
            )
        )
    fail = [int(k) for k in res.failed]
    plotting.draw_failed_robots(ax, [q[ids.index(k)] for k in fail], fail)
    wait = [k for k in ids if k not in fail and k != mover]
    plotting.draw_robots(ax, [q[ids.index(k)] for k in wait], wait, label="healthy robot")
    plotting.draw_robots(ax, [cur], [mover], label=f"robot {mover}: current position $q_i$")
    plotting.draw_robots(
        ax, [tgt], [mover], alpha=0.45, label=f"robot {mover}: new position $q_{{d_i}}$"
    )
    mv = res.moves.get(mover)
    if mv is not None:
        ax.plot(
            mv.path[:, 0],
            mv.path[:, 1],
            color="tab:blue",
            lw=1.2,
            label=f"robot {mover}'s IAPF path",
        )
    plotting.draw_centroids(ax, poly)
    for p, txt, off in ((cur, "$q_i$", (10, -14)), (tgt, "$q_{d_i}$", (10, 8))):
        ax.annotate(txt, p, xytext=off, textcoords="offset points", fontsize=11)
    ax.annotate(
        "$c_o$", c_o, xytext=(6, -14), textcoords="offset points", fontsize=11, color="#c62828"
    )
    verdict = "feasible" if dec.feasible else "infeasible"
    _map_axes(
        ax,
        poly,
        f"Fig. 3.{number} - keeping the object balanced ({letter}): "
        f"robot {mover} {verdict} ({dec.case.replace('_', ' ')})",
        margin=0.25,
    )
    _legend(ax)

    checks = Checks()
    s_rob = _eq_3_14(cur, prev, nxt)
    s_tar = _eq_3_14(tgt, prev, nxt)
    checks.add(
        "sign_test_eq_3_14_matches_package",
        dec.sign_rob is not None
        and abs(s_rob - dec.sign_rob) < 1e-9
        and abs(s_tar - dec.sign_tar) < 1e-9,
        f"sign_rob = {s_rob:.4f}, sign_tar = {s_tar:.4f} m^2 "
        f"(package {dec.sign_rob}, {dec.sign_tar})",
    )
    tri = (_in_triangle(c_o, prev, cur, tgt), _in_triangle(c_o, nxt, cur, tgt))
    others_depth = geometry.hull_margin(c_o, others)
    moved_ok = mv is not None and mv.reached and res.success and res.min_balance_margin >= 0.0
    checks.add(
        f"robot_{mover}_moves_with_object_balanced",
        moved_ok,
        f"reached {bool(mv is not None and mv.reached)}, min depth of c_o in the support polygon "
        f"{res.min_balance_margin:.3f} m over the run",
    )
    info = {
        "decision": dec.to_dict(labels),
        "neighbours": nb_ids,
        "s_rob": s_rob,
        "s_tar": s_tar,
        "in_triangles": tri,
        "others_depth": others_depth,
        "run": res,
    }
    return fig, checks, info


def _clip_line(seg: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """The part of segment ``seg`` (2, 2) inside the CCW convex polygon ``verts``."""
    a, b = seg
    lo, hi = 0.0, 1.0
    for j in range(len(verts)):
        v, w = verts[j], verts[(j + 1) % len(verts)]
        e = w - v
        f0 = e[0] * (a - v)[1] - e[1] * (a - v)[0]
        df = e[0] * (b - a)[1] - e[1] * (b - a)[0]
        if abs(df) < 1e-15:
            if f0 < 0:
                return seg[:0]
            continue
        t = -f0 / df
        if df > 0:
            lo = max(lo, t)
        else:
            hi = min(hi, t)
    return np.array([a + lo * (b - a), a + hi * (b - a)])


@figure("fig_3_5", scenario="fig_3_5.toml")
def fig_3_5(ctx: Context) -> FigureResult:
    """Fig. 3.5: same region, c_o outside both triangles -> feasible (Sec. 3.5)."""
    fig, checks, info = _balance_figure(ctx, "fig_3_5", "5", "a")
    dec = info["decision"]
    checks.add(
        "line_through_neighbours_splits_object",
        len(info["neighbours"]) == 2,
        f"neighbours of the mover in the support polygon: robots {info['neighbours']}",
    )
    checks.add(
        "current_and_new_position_same_side",
        info["s_rob"] * info["s_tar"] > 0,
        f"sign_rob * sign_tar = {info['s_rob'] * info['s_tar']:.4f} > 0",
    )
    checks.add(
        "c_o_outside_both_triangles",
        not any(info["in_triangles"]),
        "c_o in triangles (q_(i-1), q_i, q_di), (q_(i+1), q_i, q_di): "
        f"{list(info['in_triangles'])}",
    )
    checks.add(
        "package_decides_feasible_same_side",
        dec["feasible"] and dec["case"] == "same_side",
        f"reposition_feasible: feasible={dec['feasible']}, case={dec['case']}",
    )
    return _balance_result(fig, checks, info, "fig_3_5")


@figure("fig_3_6", scenario="fig_3_6.toml")
def fig_3_6(ctx: Context) -> FigureResult:
    """Fig. 3.6: different regions, but the other robots balance alone -> feasible."""
    geometry = require("mrs_convex.geometry", "convex_hull")
    fig, checks, info = _balance_figure(ctx, "fig_3_6", "6", "b")
    dec, res = info["decision"], info["run"]
    ids = list(res.robot_ids)
    mover = int(res.planned_order[0])
    rest = [k for k in ids if k != mover]
    others = res.start_positions[[ids.index(k) for k in rest]]
    hull_ids = [rest[j] for j in geometry.convex_hull(others)]
    checks.add(
        "current_and_new_position_different_sides",
        info["s_rob"] * info["s_tar"] < 0,
        f"sign_rob = {info['s_rob']:.4f}, sign_tar = {info['s_tar']:.4f} m^2",
    )
    failed_in = [k for k in res.failed if k in hull_ids]
    checks.add(
        "others_incl_failed_balance_alone",
        info["others_depth"] > 0 and bool(failed_in),
        f"c_o {info['others_depth']:.3f} m inside the polygon of robots {hull_ids} "
        f"(failed robot(s) {failed_in} among its vertices)",
    )
    checks.add(
        "package_decides_feasible_others_alone",
        dec["feasible"] and dec["case"] == "others_alone",
        f"reposition_feasible: feasible={dec['feasible']}, case={dec['case']}",
    )
    return _balance_result(fig, checks, info, "fig_3_6")


def _balance_result(fig: Any, checks: Checks, info: dict[str, Any], key: str) -> FigureResult:
    """The record of Fig. 3.5 / 3.6: the run's events, order, travel and the decision."""
    res = info["run"]
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario=f"{key}.toml",
        metrics={"decision": info["decision"], "others_depth": info["others_depth"]},
    )


# -- Fig. 3.8, 3.11, 3.12: the reconfigurations --------------------------------------------


def _reconf_map(run: Any, title: str, *, figsize: tuple[float, float] = (9.0, 7.0)) -> Any:
    """The package's reconfiguration figure of ``run`` (failed robots black, ranges, paths)."""
    plotting = require("mrs_convex.plotting", "reconfiguration_figure")
    sc = run.scenario
    fig = plotting.reconfiguration_figure(
        run.result,
        run.polygon,
        obstacles=run.obstacles,
        rho_o=sc.reposition.rho_o,
        r=sc.formation.r,
        title=title,
        figsize=figsize,
    )
    ax = fig.axes[0]
    res = run.result
    ids = list(res.robot_ids)
    for k in res.survivors:
        ax.annotate(
            str(k),
            res.start_positions[ids.index(k)],
            ha="center",
            va="center",
            fontsize=7,
            color="0.35",
            zorder=6,
        )
    return fig


def _balanced_throughout(res: Any, step: int = 10) -> float:
    """Min depth of c_o in the support polygon, recomputed from the logged paths, m."""
    geometry = require("mrs_convex.geometry", "hull_margin")
    ids = list(res.robot_ids)
    current = {k: res.start_positions[ids.index(k)].copy() for k in ids}
    c_o = res.polygon.centroid
    worst = geometry.hull_margin(c_o, np.array(list(current.values())))
    for k in res.executed_order:
        mv = res.moves[k]
        others = np.array([current[j] for j in ids if j != k])
        for p in mv.path[::step]:
            worst = min(worst, geometry.hull_margin(c_o, np.vstack([others, p])))
        worst = min(worst, geometry.hull_margin(c_o, np.vstack([others, mv.path[-1]])))
        current[k] = mv.path[-1].copy()
    return float(worst)


def _inside_throughout(res: Any) -> float:
    """Min inward distance of any moving robot to the object boundary, from the paths, m."""
    return float(
        min(np.min(res.polygon.boundary_distance(mv.path)) for mv in res.moves.values())
        if res.moves
        else np.inf
    )


def _common_reconf_checks(checks: Checks, ctx: Context, key: str, run: Any) -> None:
    res = run.result
    base = BASE_FORMATION[key]
    form = formation_run(ctx, base)
    q0 = np.asarray(form.formation.positions, dtype=float)
    same = res.start_positions.shape == q0.shape and np.allclose(res.start_positions, q0)
    checks.add(
        f"starts_from_{base}_formation",
        same,
        f"start = the {q0.shape[0]}-robot optimal formation of {base} (same object)",
    )
    checks.add(
        "all_survivors_reach_targets",
        res.success and all(res.moves[k].reached for k in res.survivors if k in res.moves),
        f"success={res.success}, failure={res.failure}",
    )
    depth = _balanced_throughout(res)
    checks.add(
        "object_balanced_throughout",
        res.min_balance_margin >= 0.0 and depth >= 0.0,
        f"min depth of c_o in the support polygon {res.min_balance_margin:.3f} m "
        f"(recomputed from the paths {depth:.3f} m)",
    )


@figure("fig_3_12", scenario="fig_3_12.toml", group="fig_2_6")
def fig_3_12(ctx: Context) -> FigureResult:
    """Fig. 3.12: robot 2 of Fig. 2.6's formation fails; queue 1-3-4 runs as 3-4-1."""
    from matplotlib.patches import Polygon

    run = reconfiguration_run(ctx, "fig_3_12")
    sc, res = run.scenario, run.result
    ids = list(res.robot_ids)
    q0 = res.start_positions
    c_o = res.polygon.centroid
    explicit = sc.targets is not None
    title = "Fig. 3.12 - reconfiguration of the 3 survivors of Fig. 2.6 (robot 2 failed)"
    if explicit:
        title += "\nexplicit targets (a feasible point of Eq. 3.2)"
    else:
        title += "\nthe solver's new optimal formation (Eq. 3.2)"
    title += f"; order {'-'.join(map(str, res.executed_order))}"
    fig = _reconf_map(run, title, figsize=(9.0, 6.4))
    ax = fig.axes[0]
    q1, q4, t1 = q0[ids.index(1)], q0[ids.index(4)], res.targets[1]
    ax.add_patch(
        Polygon(
            np.array([q4, q1, t1]),
            closed=True,
            fc="#f8bbd0",
            ec="#ad1457",
            lw=1.2,
            alpha=0.5,
            zorder=1.5,
            label="triangle (robot 4, $q_1$, $q_{d_1}$): robot 1 deferred",
        )
    )
    for k in res.survivors:
        ax.annotate(
            f"target {k}",
            res.targets[k],
            xytext=(8, -12),
            textcoords="offset points",
            fontsize=8,
            color="0.25",
        )
    _legend(ax)

    checks = Checks()
    _common_reconf_checks(checks, ctx, "fig_3_12", run)
    checks.add("robot_2_failed", tuple(res.failed) == (2,), f"failed {list(res.failed)}")
    checks.add(
        "queue_1_3_4", tuple(res.planned_order) == (1, 3, 4), f"queue {list(res.planned_order)}"
    )
    deferred = res.events_of("deferred")
    first_move = min((mv.t_start for mv in res.moves.values()), default=np.inf)
    d1 = deferred[0] if deferred else None
    checks.add(
        "robot_1_infeasible_first",
        d1 is not None
        and d1.robot == 1
        and d1.t <= first_move
        and d1.detail.get("case") == "triangle"
        and "robot 4" in d1.by,
        "first deferral: "
        + ("none" if d1 is None else f"robot {d1.robot} ({d1.detail.get('case')}, by {d1.by})"),
    )
    tri = _in_triangle(c_o, q4, q1, t1)
    checks.add(
        "c_o_inside_triangle_robot_4_q1_target1",
        tri,
        f"c_o {np.round(c_o, 4).tolist()} in triangle q4 {np.round(q4, 3).tolist()}, "
        f"q1 {np.round(q1, 3).tolist()}, q_d1 {np.round(t1, 3).tolist()}: {tri}",
    )
    q2 = q0[ids.index(2)]
    s_rob, s_tar = _eq_3_14(q1, q4, q2), _eq_3_14(t1, q4, q2)
    checks.add(
        "robot_1_current_and_target_same_side",
        s_rob * s_tar > 0,
        f"Eq. 3.14 w.r.t. the line through robots 4 and 2: {s_rob:.4f}, {s_tar:.4f} m^2",
    )
    checks.add(
        "executed_order_3_4_1",
        tuple(res.executed_order) == (3, 4, 1),
        f"order {list(res.executed_order)}",
    )
    if explicit:
        tg = np.array([res.targets[k] for k in res.survivors])
        fpar = sc.formation
        inside = float(np.min(res.polygon.boundary_distance(tg)))
        dd = np.linalg.norm(tg[:, None] - tg[None], axis=-1)
        pair = float(np.min(dd[np.triu_indices(len(tg), 1)]))
        to_f = float(np.min(np.linalg.norm(tg - q2, axis=1)))
        gap = float(np.linalg.norm(tg.mean(axis=0) - c_o))
        checks.add(
            "explicit_targets_feasible_for_eq_3_2",
            inside >= fpar.margin - 1e-9 and pair >= fpar.d_r and to_f >= fpar.d_r and gap < 1e-4,
            f"boundary margin {inside:.3f} m, pairwise {pair:.3f} m, to robot 2 {to_f:.3f} m "
            f"(d_r = {fpar.d_r}), |c_r - c_o| = {gap:.1e} m",
        )
    else:
        ok, detail = _eq_3_2_point(res, sc.formation)
        checks.add(
            "three_survivors_new_optimal_formation",
            ok and len(res.survivors) == 3 and res.formation.get("status") == "optimal",
            detail + f"; solver status {res.formation.get('status')}",
        )
        ok, detail = _hungarian_is_optimal(res)
        checks.add("hungarian_assignment_minimal", ok, detail)
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario="fig_3_12.toml",
        metrics={
            "targets": {k: v for k, v in res.targets.items()},
            "targets_explicit": explicit,
            "min_balance_margin": res.min_balance_margin,
            "deferral": None if d1 is None else d1.detail,
        },
    )


def _mark_traps(ax: Any, res: Any) -> None:
    """Circle every local-minimum point and say who trapped whom."""
    first = True
    for e in res.events_of("local_minimum"):
        p = np.asarray(e.detail["position"], dtype=float)
        ax.plot(
            *p,
            marker="o",
            ms=13,
            mfc="none",
            mec="#c62828",
            mew=1.8,
            ls="none",
            zorder=9,
            label="local minimum" if first else None,
        )
        first = False
        ax.annotate(
            f"robot {e.robot} trapped\nby {', '.join(e.by)}",
            p,
            xytext=(12, -22),
            textcoords="offset points",
            fontsize=8,
            color="#c62828",
            zorder=9,
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
        )


def _eq_3_2_point(res: Any, fpar: Any) -> tuple[bool, str]:
    """Whether the new spots satisfy the constraints of Eq. 3.2 (recomputed here)."""
    spots = np.asarray(res.spots, dtype=float)
    ids = list(res.robot_ids)
    failed = np.array([res.start_positions[ids.index(k)] for k in res.failed]).reshape(-1, 2)
    inside = float(np.min(res.polygon.boundary_distance(spots)))
    dd = np.linalg.norm(spots[:, None] - spots[None], axis=-1)
    pair = float(np.min(dd[np.triu_indices(len(spots), 1)]))
    to_f = float(np.min(np.linalg.norm(spots[:, None] - failed[None], axis=-1)))
    gap = float(np.linalg.norm(spots.mean(axis=0) - res.polygon.centroid))
    ok = inside >= fpar.margin - 1e-6 and pair >= fpar.d_r - 1e-6 and to_f >= fpar.d_r - 1e-6
    ok = ok and gap < 1e-6
    return ok, (
        f"{len(spots)} spots: boundary margin {inside:.3f} m, pairwise {pair:.3f} m, to failed "
        f"{to_f:.3f} m (d_r = {fpar.d_r}), |c_r - c_o| = {gap:.1e} m"
    )


def _hungarian_is_optimal(res: Any) -> tuple[bool, str]:
    """The assignment's total distance vs every permutation (Eq. 3.3-3.4, brute force)."""
    import itertools

    ids = list(res.robot_ids)
    cur = np.array([res.start_positions[ids.index(k)] for k in res.survivors])
    spots = np.asarray(res.spots, dtype=float)
    cost = np.linalg.norm(cur[:, None] - spots[None], axis=-1)
    best = min(
        float(sum(cost[i, p[i]] for i in range(len(p))))
        for p in itertools.permutations(range(len(spots)))
    )
    total = float(sum(np.linalg.norm(res.targets[k] - cur[i]) for i, k in enumerate(res.survivors)))
    return abs(total - best) < 1e-9, f"assigned total {total:.4f} m, best permutation {best:.4f} m"


def _trap_story(res: Any, robot: int) -> dict[str, Any]:
    """The events of one robot's escape, in order."""
    kinds = [e.kind for e in res.events if e.robot == robot]
    return {
        "kinds": kinds,
        "lm": res.events_of("local_minimum", robot),
        "tt": res.events_of("temporary_target", robot),
        "esc": res.events_of("escaped", robot),
        "reached": bool(res.events_of("reached", robot)),
    }


def _survivors_map(
    ctx: Context, key: str, run: Any, fig_no: str, form: str, figsize: tuple[float, float]
) -> tuple[Any, Checks]:
    """Map of Fig. 3.8 / 3.11 (failed robots, order, traps) and the shared checks."""
    res = run.result
    title = (
        f"Fig. {fig_no} - reconfiguration of the {len(res.survivors)} survivors of "
        f"Fig. {form}'s formation\nrobots {', '.join(map(str, res.failed))} failed; "
        f"order {'-'.join(map(str, res.executed_order))}"
    )
    fig = _reconf_map(run, title, figsize=figsize)
    ax = fig.axes[0]
    _mark_traps(ax, res)
    _legend(ax)
    checks = Checks()
    _common_reconf_checks(checks, ctx, key, run)
    return fig, checks


@figure("fig_3_8", scenario="fig_3_8.toml", group="fig_2_4")
def fig_3_8(ctx: Context) -> FigureResult:
    """Fig. 3.8: the six survivors of Fig. 2.4's formation reconfigure around A, B, C."""
    run = reconfiguration_run(ctx, "fig_3_8")
    sc, res = run.scenario, run.result
    par = sc.reposition
    fig, checks = _survivors_map(ctx, "fig_3_8", run, "3.8", "2.4", (9.6, 7.4))
    ids = list(res.robot_ids)
    still = all(
        np.allclose(res.final_positions[ids.index(k)], res.start_positions[ids.index(k)])
        for k in res.failed
    )
    checks.add(
        "robots_1_3_5_6_8_10_fail_and_stay",
        tuple(res.failed) == (1, 3, 5, 6, 8, 10) and still,
        f"failed {list(res.failed)}, static supports: {still}",
    )
    env = _env(run)
    sizes = {o.label: o.radius for o in env}
    checks.add(
        "obstacles_A_B_C_robot_size",
        sorted(sizes) == ["A", "B", "C"] and all(v == sc.formation.r for v in sizes.values()),
        f"radii {sizes} (robot radius r = {sc.formation.r} m)",
    )
    ok, detail = _eq_3_2_point(res, sc.formation)
    checks.add(
        "six_survivors_new_optimal_formation",
        ok and len(res.survivors) == 6 and res.formation.get("status") == "optimal",
        detail + f"; solver status {res.formation.get('status')}",
    )
    ok, detail = _hungarian_is_optimal(res)
    checks.add("hungarian_assignment_minimal", ok, detail)
    tr = _travel(res)
    checks.add(
        "robots_7_12_travel_below_5cm",
        tr.get(7, 1.0) < 0.05 and tr.get(12, 1.0) < 0.05,
        f"travel 7: {tr.get(7, float('nan')):.3f} m, 12: {tr.get(12, float('nan')):.3f} m",
    )
    direct = {k: _trap_story(res, k) for k in (2, 9)}
    checks.add(
        "robots_2_9_reach_without_local_minimum",
        all(s["reached"] and not s["lm"] for s in direct.values())
        and tr.get(2, 0) > 0.05
        and tr.get(9, 0) > 0.05,
        "; ".join(
            f"robot {k}: reached {s['reached']}, local minima {len(s['lm'])}, travel "
            f"{tr.get(k, float('nan')):.2f} m"
            for k, s in direct.items()
        ),
    )
    s4 = _trap_story(res, 4)
    c = next((o for o in env if o.label == "C"), None)
    off = np.inf
    if s4["lm"] and c is not None:
        p = np.asarray(s4["lm"][0].detail["position"])
        _, off = _segment_offset(c.position, p, res.targets[4])
    checks.add(
        "robot_4_trapped_by_C_alone",
        bool(s4["lm"]) and tuple(s4["lm"][0].by) == ("C",) and off < 1e-3,
        f"local minima by {[list(e.by) for e in s4['lm']]}; C {off:.1e} m off the line "
        "from the trap to the target (as Fig. 3.2)",
    )
    checks.add(
        "robot_4_escapes_via_temporary_target",
        s4["kinds"][:4] == ["local_minimum", "temporary_target", "escaped", "reached"]
        or (s4["tt"] and s4["esc"] and s4["reached"]),
        f"robot 4 events {s4['kinds']}",
    )
    s11 = _trap_story(res, 11)
    checks.add(
        "robot_11_trapped_by_A_and_B",
        bool(s11["lm"]) and {"A", "B"} <= set(s11["lm"][0].by),
        f"local minima by {[list(e.by) for e in s11['lm']]} (as Fig. 3.3)",
    )
    checks.add(
        "robot_11_escapes_and_reaches",
        bool(s11["tt"]) and bool(s11["esc"]) and s11["reached"],
        f"robot 11 events {s11['kinds']}",
    )
    checks.add(
        "no_collision_no_robot_leaves_object",
        res.min_clearance >= par.rho_c and res.min_boundary_margin >= 0.0,
        f"min clearance {res.min_clearance:.3f} m (rho_c = {par.rho_c}), min boundary margin "
        f"{res.min_boundary_margin:.3f} m",
    )
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=tr,
        scenario="fig_3_8.toml",
        metrics={
            "targets": {k: v for k, v in res.targets.items()},
            "temporary_targets": {
                k: [tt.as_dict() for tt in mv.temporary_targets] for k, mv in res.moves.items()
            },
            "min_clearance": res.min_clearance,
            "min_boundary_margin": res.min_boundary_margin,
            "min_balance_margin": res.min_balance_margin,
        },
    )


# -- Fig. 3.9 / 3.10: the resultant force with the points a-e ------------------------------


def _force_points(res: Any, robot: int, motion: Any) -> dict[str, Any]:
    """Samples b, c, d, e of the text on robot's |F| series (from its events)."""
    mv = res.moves[robot]
    mag = mv.force_magnitude
    lm = _first(res, "local_minimum", robot)
    esc = _first(res, "escaped", robot)
    pts: dict[str, Any] = {"mv": mv, "mag": mag}
    if lm is None or esc is None:
        return pts
    kb = _index(mv, lm.t)
    ke = _index(mv, esc.t)
    pts.update(b=kb, c=kb + 1, d=ke - 1, e=ke, end=len(mag) - 1, lm=lm, esc=esc)
    return pts


def _force_figure(
    run: Any, robot: int, number: str, points: dict[str, Any], extra: dict[str, int]
) -> Any:
    plotting = require("mrs_convex.plotting", "draw_force_magnitude")
    res = run.result
    mv, mag = points["mv"], points["mag"]
    fig, ax = plotting.new_figure(figsize=(8.6, 4.8))
    evs = [e for e in res.events if e.robot == robot]
    plotting.draw_force_magnitude(ax, mv.times, mag, events=evs, log=True, label=f"robot {robot}")
    marks = {**extra, **{k: points[k] for k in ("b", "c", "d", "e") if k in points}}
    for name, k in sorted(marks.items()):
        ax.annotate(
            name,
            (mv.times[k], mag[k]),
            xytext={"b": (0, -16), "d": (-12, -4)}.get(name, (0, 12)),
            textcoords="offset points",
            ha="center",
            fontsize=12,
            fontweight="bold",
            color="#6a1b9a",
        )
        ax.plot(mv.times[k], mag[k], "o", ms=4, color="#6a1b9a", zorder=6)
    ax.axhline(run.scenario.motion.force_tol, color="#c62828", ls=":", lw=1.0)
    ax.set_title(
        f"Fig. 3.{number} - the resultant control force on robot {robot} (log scale)", fontsize=10
    )
    _legend(ax, loc="upper right", bbox_to_anchor=(1.0, 1.0))
    return fig


def _escape_checks(checks: Checks, run: Any, robot: int, pts: dict[str, Any]) -> None:
    """Points b-e and the final decay, shared by Fig. 3.9 and 3.10."""
    tol = run.scenario.motion.force_tol
    if "b" not in pts:
        checks.add(f"robot_{robot}_trap_and_escape_recorded", False, "no local minimum/escape")
        return
    mag, mv = pts["mag"], pts["mv"]
    b, c, d, e, end = (float(mag[pts[k]]) for k in ("b", "c", "d", "e", "end"))
    checks.add(
        "b_force_near_zero_at_trap",
        b < tol,
        f"|F|_b = {b:.4f} m/s < force_tol = {tol} at t = {mv.times[pts['b']]:.3f} s "
        f"(trapped by {', '.join(pts['lm'].by)})",
    )
    tt_point = np.asarray(mv.temporary_targets[0].target) if mv.temporary_targets else None
    on_temp = tt_point is not None and bool(np.allclose(mv.goal[pts["c"]], tt_point))
    checks.add(
        "c_jump_on_temporary_target",
        on_temp and c > 10 * b,
        f"|F|_c = {c:.3f} m/s = {c / max(b, 1e-12):.0f} x |F|_b, heading to the temporary target",
    )
    checks.add(
        "d_force_falls_near_temporary_target",
        d < c and float(np.linalg.norm(mv.path[pts["d"]] - tt_point)) < 0.1,
        f"|F|_d = {d:.3f} m/s < |F|_c, "
        f"{np.linalg.norm(mv.path[pts['d']] - tt_point):.3f} m from the temporary target",
    )
    back = bool(np.allclose(mv.goal[pts["e"]], mv.target))
    checks.add(
        "e_jump_on_switching_back",
        back and e > 2 * d,
        f"|F|_e = {e:.3f} m/s = {e / max(d, 1e-12):.1f} x |F|_d, heading to the real target again",
    )
    tail = mag[pts["e"] :]
    drops = float(np.mean(np.diff(tail) <= 1e-9)) if tail.size > 1 else 0.0
    checks.add(
        "decay_at_target",
        end < 0.1 * e and drops > 0.9 and res_reached(run, robot),
        f"|F| at arrival {end:.3f} m/s ({end / max(e, 1e-12):.3f} x |F|_e); "
        f"{100 * drops:.0f}% of the steps after e decrease",
    )


def res_reached(run: Any, robot: int) -> bool:
    """Whether ``robot`` reached its final target in ``run``."""
    return bool(run.result.events_of("reached", robot))


@figure("fig_3_9", scenario="fig_3_8.toml", group="fig_2_4")
def fig_3_9(ctx: Context) -> FigureResult:
    """Fig. 3.9: |F| on robot 4 of Fig. 3.8, with the points a-e of the text."""
    run = reconfiguration_run(ctx, "fig_3_8")
    res, par = run.result, run.scenario.reposition
    pts = _force_points(res, 4, run.scenario.motion)
    mv, mag = pts["mv"], pts["mag"]
    c_obs = next(o for o in _env(run) if o.label == "C")
    dist_c = np.linalg.norm(mv.path - c_obs.position, axis=1)
    k_in = int(np.argmax(dist_c <= par.rho_o)) if np.any(dist_c <= par.rho_o) else len(mag) - 1
    # the start lies in the edge field (margin r < rho_e): |F| starts high there; point a
    # is the maximum the force grows to after the robot leaves it, before C's field
    out_e = np.flatnonzero(mv.boundary > par.rho_e)
    k_e = int(out_e[0]) if out_e.size else 0
    k_a = k_e + int(np.argmax(mag[k_e : k_in + 1])) if k_e <= k_in else k_in
    fig = _force_figure(run, 4, "9", pts, {"a": k_a})
    ax = fig.axes[0]
    ax.axvline(mv.times[k_in], color="0.5", ls="--", lw=0.8)
    ax.annotate(
        "enters C's field",
        (mv.times[k_in], ax.get_ylim()[1]),
        xytext=(3, -12),
        textcoords="offset points",
        fontsize=8,
        color="0.35",
    )
    checks = Checks()
    checks.add(
        "a_rise_to_maximum_before_C_field",
        k_e < k_a < k_in and mag[k_a] > mag[k_e],
        f"|F| grows from {mag[k_e]:.2f} (t = {mv.times[k_e]:.3f} s, out of the edge field; "
        f"{mag[0]:.0f} m/s at the start, 0.1 m from the boundary) to {mag[k_a]:.2f} m/s at "
        f"t = {mv.times[k_a]:.3f} s; enters C's range at t = {mv.times[k_in]:.3f} s",
    )
    lm = pts.get("lm")
    checks.add(
        "b_inside_C_field",
        lm is not None and "C" in lm.by and dist_c[pts["b"]] <= par.rho_o,
        f"at b {dist_c[pts['b']]:.3f} m from C" if lm is not None else "no trap",
    )
    _escape_checks(checks, run, 4, pts)
    return FigureResult(
        fig,
        checks,
        events=[e for e in res.events if e.robot == 4],
        scenario="fig_3_8.toml",
        metrics={
            k: {"t": float(mv.times[pts[k]]), "F": float(mag[pts[k]])}
            for k in ("b", "c", "d", "e")
            if k in pts
        }
        | {"a": {"t": float(mv.times[k_a]), "F": float(mag[k_a])}},
    )


@figure("fig_3_10", scenario="fig_3_8.toml", group="fig_2_4")
def fig_3_10(ctx: Context) -> FigureResult:
    """Fig. 3.10: |F| on robot 11 of Fig. 3.8: fluctuating decrease to ~0, c, d, e."""
    run = reconfiguration_run(ctx, "fig_3_8")
    res, par = run.result, run.scenario.reposition
    pts = _force_points(res, 11, run.scenario.motion)
    mv, mag = pts["mv"], pts["mag"]
    ab = np.array([o.position for o in _env(run) if o.label in ("A", "B")])
    near = np.min(np.linalg.norm(mv.path[:, None] - ab[None], axis=-1), axis=1)
    k_in = int(np.argmax(near <= par.rho_o)) if np.any(near <= par.rho_o) else 0
    fig = _force_figure(run, 11, "10", pts, {})
    checks = Checks()
    kb = pts.get("b", len(mag) - 1)
    seg = mag[k_in : kb + 1]
    turns = int(np.sum(np.diff(np.sign(np.diff(seg))) != 0)) if seg.size > 2 else 0
    checks.add(
        "fluctuating_decrease_to_b",
        turns >= 2 and seg.size > 2 and seg[-1] < 0.01 * seg[0],
        f"in the fields of A/B from t = {mv.times[k_in]:.3f} s: {turns} turns of |F| on its way "
        f"from {seg[0]:.2f} to {seg[-1]:.4f} m/s",
    )
    lm = pts.get("lm")
    checks.add(
        "b_trapped_by_A_and_B",
        lm is not None and {"A", "B"} <= set(lm.by),
        f"trapped by {[] if lm is None else list(lm.by)}",
    )
    _escape_checks(checks, run, 11, pts)
    return FigureResult(
        fig,
        checks,
        events=[e for e in res.events if e.robot == 11],
        scenario="fig_3_8.toml",
        metrics={
            k: {"t": float(mv.times[pts[k]]), "F": float(mag[pts[k]])}
            for k in ("b", "c", "d", "e")
            if k in pts
        },
    )


@figure("fig_3_11", scenario="fig_3_11.toml", group="fig_2_5")
def fig_3_11(ctx: Context) -> FigureResult:
    """Fig. 3.11: the four survivors of Fig. 2.5's formation; boundary field, A and B."""
    run = reconfiguration_run(ctx, "fig_3_11")
    sc, res = run.scenario, run.result
    par, poly = sc.reposition, res.polygon
    fig, checks = _survivors_map(ctx, "fig_3_11", run, "3.11", "2.5", (9.2, 6.8))
    checks.add("robots_3_4_fail", tuple(res.failed) == (3, 4), f"failed {list(res.failed)}")
    env = {o.label: o for o in _env(run)}
    checks.add(
        "obstacles_A_B_robot_size",
        sorted(env) == ["A", "B"] and all(o.radius == sc.formation.r for o in env.values()),
        f"radii { {k: o.radius for k, o in env.items()} } (r = {sc.formation.r} m)",
    )
    ok, detail = _eq_3_2_point(res, sc.formation)
    checks.add("four_survivors_new_optimal_formation", ok and len(res.survivors) == 4, detail)
    ok, detail = _hungarian_is_optimal(res)
    checks.add("hungarian_assignment_minimal", ok, detail)
    a, b = env.get("A"), env.get("B")
    bd_a = float(poly.boundary_distance(a.position)) if a is not None else np.inf
    checks.add(
        "A_close_to_boundary",
        bd_a <= 0.3,
        f"A is {bd_a:.3f} m inside the boundary (its range rho_o = {par.rho_o} m crosses it)",
    )
    m6 = res.moves.get(6)
    if m6 is not None and a is not None:
        d6 = np.linalg.norm(m6.path - a.position, axis=1)
        in_a = d6 <= par.rho_o
        bd6 = m6.boundary[in_a] if in_a.any() else np.array([np.nan])
        checks.add(
            "robot_6_passes_A_inside_boundary_without_trap",
            bool(in_a.any())
            and not res.events_of("local_minimum", 6)
            and m6.reached
            and float(np.min(bd6)) > 0.0
            and float(np.median(bd6)) <= par.rho_e,
            f"closest to A {d6.min():.3f} m; in A's field {int(in_a.sum())} steps, 0 < boundary "
            f"distance {np.min(bd6):.3f}-{np.max(bd6):.3f} m (median {np.median(bd6):.3f} m, "
            f"edge field rho_e = {par.rho_e} m); local minima "
            f"{len(res.events_of('local_minimum', 6))}",
        )
    else:
        checks.add("robot_6_passes_A_inside_boundary_without_trap", False, "robot 6 or A missing")
    m1 = res.moves.get(1)
    s1 = _trap_story(res, 1)
    if m1 is not None and b is not None:
        d1 = np.linalg.norm(m1.path - b.position, axis=1)
        k_in = int(np.argmax(d1 <= par.rho_o)) if np.any(d1 <= par.rho_o) else -1
        checks.add(
            "robot_1_in_boundary_field_when_in_B_field",
            k_in >= 0 and m1.boundary[k_in] <= par.rho_e,
            f"first sample in B's field t = {m1.times[k_in]:.3f} s, {m1.boundary[k_in]:.3f} m "
            f"from the boundary (rho_e = {par.rho_e} m)",
        )
        lm = s1["lm"][0] if s1["lm"] else None
        k_b = _index(m1, lm.t) if lm is not None else -1
        checks.add(
            "robot_1_trapped_by_B_in_boundary_field",
            lm is not None
            and "B" in lm.by
            and m1.boundary[k_b] <= par.rho_e
            and float(np.linalg.norm(m1.rep_e[k_b])) > 0,
            "no trap"
            if lm is None
            else f"trapped by {list(lm.by)} ({lm.detail.get('condition')}, |F| = "
            f"{lm.detail.get('force', float('nan')):.3f} m/s) {m1.boundary[k_b]:.3f} m from the "
            f"boundary, |F_rep,e| = {np.linalg.norm(m1.rep_e[k_b]):.3f} m/s",
        )
    else:
        checks.add("robot_1_in_boundary_field_when_in_B_field", False, "robot 1 or B missing")
        checks.add("robot_1_trapped_by_B_in_boundary_field", False, "robot 1 or B missing")
    checks.add(
        "robot_1_escapes_via_temporary_target",
        bool(s1["tt"]) and bool(s1["esc"]) and s1["reached"],
        f"robot 1 events {s1['kinds']}",
    )
    inside = _inside_throughout(res)
    checks.add(
        "no_robot_leaves_object",
        inside >= 0.0 and res.min_boundary_margin >= 0.0,
        f"min inward distance to the boundary along every path {inside:.3f} m",
    )
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario="fig_3_11.toml",
        metrics={
            "targets": {k: v for k, v in res.targets.items()},
            "temporary_targets": {
                k: [tt.as_dict() for tt in mv.temporary_targets] for k, mv in res.moves.items()
            },
            "min_boundary_margin": res.min_boundary_margin,
            "min_balance_margin": res.min_balance_margin,
        },
    )
