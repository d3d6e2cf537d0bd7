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
whose ``result`` is the ``ReconfigurationResult``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .common import formation_run
from .context import Context
from .registry import Checks, FigureResult, figure, require

__all__ = ["BASE_FORMATION", "reconfiguration_run"]

#: Which chapter-2 formation each reconfiguration starts from (``robots.count`` in the file).
BASE_FORMATION: dict[str, str] = {
    "fig_3_8": "fig_2_4",
    "fig_3_11": "fig_2_5",
    "fig_3_12": "fig_2_6",
}

_FORCE_COLOR = "#1f3b73"


# -- runs ---------------------------------------------------------------------------------


def reconfiguration_run(ctx: Context, key: str) -> Any:
    """The run of reconfiguration scenario ``key`` (memoised as ``"run:<key>"``).

    For the figures of :data:`BASE_FORMATION` the file says ``robots.count = n`` on the
    object of the chapter-2 figure; the start is that figure's optimal formation, taken
    from its (memoised) solve so that both figures show the same robots. Anything else
    runs as written.

    Returns
    -------
    mrs_convex.scenario.ScenarioRun
        ``.result`` is the ``ReconfigurationResult`` (``final_positions`` row i = robot
        i + 1, ``failed``, ``failed_obstacles``, ``moves``, ``events``, ...), ``.obstacles``
        the environment obstacles followed by the failed robots.
    """
    scenario = require("mrs_convex.scenario", "run_scenario")
    require("mrs_convex.reposition", "reconfigure")
    sc = ctx.load_scenario(key)
    if sc.kind != "reconfiguration":
        raise ValueError(f"{key}.toml: expected kind = 'reconfiguration', got {sc.kind!r}")

    def compute() -> Any:
        s = sc
        base = BASE_FORMATION.get(key)
        if base is not None and sc.robots is None:
            form = formation_run(ctx, base)
            same = form.polygon.k == sc.polygon.k and np.allclose(
                form.polygon.vertices, sc.polygon.vertices
            )
            if not same or form.scenario.n_robots != sc.n_robots:
                raise ValueError(
                    f"{key}.toml must use the object and robot count of {base}.toml "
                    "(it starts from that formation)"
                )
            q = np.array(form.formation.positions, dtype=float)
            s = dataclasses.replace(sc, robots=q, n_robots=None)
        return scenario.run_scenario(s)

    return ctx.memo(f"run:{key}", compute)


def _simple_run(ctx: Context, key: str) -> Any:
    scenario = require("mrs_convex.scenario", "run_scenario")
    require("mrs_convex.reposition", "reconfigure")
    sc = ctx.load_scenario(key)
    return ctx.memo(f"run:{key}", lambda: scenario.run_scenario(sc))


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
    run = _simple_run(ctx, key)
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
    sides = [
        np.sign(np.cross(m["target"] - start, o.position - start))  # type: ignore[arg-type]
        for o in env
    ]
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
    run = _simple_run(ctx, key)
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
    dec, res = info["decision"], info["run"]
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
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario="fig_3_5.toml",
        metrics={"decision": dec, "others_depth": info["others_depth"]},
    )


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
    return FigureResult(
        fig,
        checks,
        events=res.events,
        order=list(res.executed_order),
        travel=_travel(res),
        scenario="fig_3_6.toml",
        metrics={"decision": dec, "others_depth": info["others_depth"]},
    )
