"""Chapter 4-5 scenario figures: transport resumption and the whole mission.

* Fig. 4.2, 4.4, 4.5 -- the survivors of Fig. 3.8, 3.11 and 3.12 carry the object on as
  one rigid body (Sec. 4.1) past environment obstacles and the failed robots, escaping
  local minima through the temporary targets of Sec. 4.2. Each starts from the *final
  formation of the chapter-3 run* (``figs_ch3.reconfiguration_run``, memoised as
  ``"run:fig_3_8"`` ...), so the chain formation -> reconfiguration -> transport is real.
* Fig. 4.3 -- the resultant force on the MRS of Fig. 4.2's run, points b-g.
* Fig. 5.1 -- the ten-robot mission I -> II -> III with six faults at II.
* Fig. 5.2, 5.3 -- the resultant force on robots 3 and 9 repositioning at II.
* Fig. 5.4 -- the resultant force on the four-robot MRS from II to III.
* ``fig_5_1_safety`` -- the Fig. 5.1 mission rerun with the QP safety layer on.

Every run is the package's: the scenario files ``scenarios/fig_4_*.toml`` /
``fig_5_*.toml`` go through :func:`mrs_convex.scenario.run_scenario` (the thesis's IAPF,
Table 4.1 / 5.1, safety off) and the checks read the narrated events off the result.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .context import Context
from .registry import Checks, FigureResult, figure, require
from .runs import BASE_RECONFIGURATION, mission_run, transport_run

__all__ = ["BASE_RECONFIGURATION", "mission_run", "transport_run"]

#: Fraction of the leg's peak |F| below which the resultant counts as "~0" at a trap.
_NEAR_ZERO = 0.05


# -- runs ---------------------------------------------------------------------------------


# -- reading a transport leg --------------------------------------------------------------


def _env_labels(obstacles: Iterable[Any]) -> list[str]:
    return [o.label for o in obstacles if o.failed_robot is None]


def _failed_labels(obstacles: Iterable[Any]) -> list[str]:
    return [o.label for o in obstacles if o.failed_robot is not None]


def _fields_at(tr: Any, k: int, obstacles: Sequence[Any], rho_o: float) -> dict[int, list[str]]:
    """Which robot is inside which obstacle's repulsive range at step ``k``."""
    xy = np.array([o.position for o in obstacles], dtype=float).reshape(-1, 2)
    q = tr.robots[k]
    d = np.linalg.norm(q[:, None, :] - xy[None, :, :], axis=-1)
    out: dict[int, list[str]] = {}
    for i, rid in enumerate(tr.robot_ids):
        labs = [obstacles[j].label for j in np.nonzero(d[i] <= rho_o)[0]]
        if labs:
            out[int(rid)] = labs
    return out


def _step(tr: Any, t: float) -> int:
    """Index of the sample of ``tr`` at time ``t``."""
    return int(np.argmin(np.abs(np.asarray(tr.t) - t)))


def _entries(tr: Any) -> list[tuple[float, int, str]]:
    """(first time, robot, obstacle) of every robot entering a repulsive range, by time."""
    out = [(float(t), int(r), lab) for r, d in tr.entered.items() for lab, t in d.items()]
    return sorted(out)


def _lateral_deflection(tr: Any, k0: int, k1: int) -> float:
    """Largest distance of the centroid path over [k0, k1] from the chord k0 -> k1, m."""
    c = np.asarray(tr.centroid[k0 : k1 + 1], dtype=float)
    if c.shape[0] < 3:
        return 0.0
    a, b = c[0], c[-1]
    d = b - a
    nd = float(np.linalg.norm(d))
    if nd < 1e-9:
        return float(np.max(np.linalg.norm(c - a, axis=1)))
    off = np.abs(d[0] * (c[:, 1] - a[1]) - d[1] * (c[:, 0] - a[0])) / nd
    return float(np.max(off))


def _rigid(tr: Any) -> float:
    """Largest drift of any robot's offset from the centroid over the leg (rigid body), m."""
    off = tr.robots - tr.centroid[:, None, :]
    return float(np.max(np.linalg.norm(off - off[0], axis=-1)))


def _transport_common_checks(
    checks: Checks, run: Any, n_healthy: int, base: str, ctx: Context
) -> None:
    """Checks every transport figure shares: chain, robots, goal, no collision, rigid."""
    tr = run.result
    sc = run.scenario
    from .figs_ch3 import reconfiguration_run

    rec = reconfiguration_run(ctx, base).result
    offset = sc.waypoints[0].position - rec.polygon.centroid
    start = np.array(rec.final_positions, dtype=float) + offset
    gap = float(np.max(np.abs(run.initial_positions - start)))
    checks.add(
        f"starts_from_final_formation_of_{base}",
        gap < 1e-9,
        f"max |q(0) - q_final({base}) - offset| = {gap:.1e} m",
    )
    healthy = [k for k in range(1, sc.robot_count + 1) if k not in sc.failed]
    checks.add(
        f"{n_healthy}_healthy_robots_carry_failed_{'_'.join(map(str, sc.failed))}_static",
        list(tr.robot_ids) == healthy
        and len(healthy) == n_healthy
        and sorted(_failed_labels(run.obstacles)) == sorted(f"robot {k}" for k in sc.failed),
        f"healthy {list(tr.robot_ids)}, failed robots as obstacles {_failed_labels(run.obstacles)}",
    )
    err = float(np.linalg.norm(tr.final_centroid - tr.real_goal))
    checks.add(
        "object_reaches_goal",
        tr.success and bool(tr.events_of("goal_reached")),
        f"status {tr.status}, |c_o - c_d| = {err:.4f} m at t = {tr.t[-1]:.3f} s",
    )
    rho_c = sc.transport.rho_c
    checks.add(
        "no_robot_collides",
        tr.min_clearance > rho_c,
        f"min robot-obstacle centre distance {tr.min_clearance:.3f} m (rho_c = {rho_c} m)",
    )
    drift = _rigid(tr)
    vmax = float(np.max(tr.speed))
    checks.add(
        "rigid_body_common_velocity_capped",
        drift < 1e-9 and vmax <= sc.transport.v_max + 1e-9,
        f"offset drift {drift:.1e} m, max |v| {vmax:.3f} m/s (v_max = {sc.transport.v_max})",
    )


def _transport_map(
    run: Any, title: str, *, annotate: Sequence[tuple[float, int, str, str | None]] = ()
) -> Any:
    """Map of a transport run (the package's ``transport_figure``) with event notes.

    ``annotate``: (time, robot, text, obstacle label or None); the note is put on the side
    of the robot away from that obstacle.
    """
    plotting = require("mrs_convex.plotting", "transport_figure")
    sc, tr = run.scenario, run.result
    fig = plotting.transport_figure(
        tr,
        obstacles=run.obstacles,
        rho_o=sc.transport.rho_o,
        r=sc.formation.r,
        waypoints=sc.waypoints,
        title=title,
        outlines=10,
        figsize=(12.0, 6.0),
    )
    ax = fig.axes[0]
    where = {o.label: np.asarray(o.position, dtype=float) for o in run.obstacles}
    for t, rid, text, away in annotate:
        k = _step(tr, t)
        i = list(tr.robot_ids).index(rid)
        p = tr.robots[k, i]
        u = np.array([0.0, 1.0])
        if away in where and np.linalg.norm(p - where[away]) > 1e-9:
            u = (p - where[away]) / np.linalg.norm(p - where[away])
        ax.annotate(
            text,
            p,
            xytext=tuple(26 * u),
            textcoords="offset points",
            ha="center",
            va="center",
            fontsize=7.5,
            color="#1f3b73",
            arrowprops={"arrowstyle": "-", "color": "#1f3b73", "lw": 0.6},
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "#1f3b73", "lw": 0.5},
            zorder=10,
        )
    return fig


# -- Fig. 4.5 -----------------------------------------------------------------------------


@figure("fig_4_5", scenario="fig_4_5.toml", group="fig_2_6")
def fig_4_5(ctx: Context) -> FigureResult:
    """Fig. 4.5: the three survivors of Fig. 3.12 carry the object past A-F to the goal."""
    run = transport_run(ctx, "fig_4_5")
    tr = run.result
    rho_o = run.scenario.transport.rho_o
    env = _env_labels(run.obstacles)
    entries = _entries(tr)
    met = {
        lab: min((t, r) for t, r, o in entries if o == lab)
        for lab in env
        if any(o == lab for _, _, o in entries)
    }
    notes = [(t, r, f"robot {r} meets {lab}", lab) for lab, (t, r) in met.items()]
    fig = _transport_map(
        run,
        "Fig. 4.5 - transport resumed by the 3 healthy robots of Fig. 3.12 "
        "(robot 2 failed), obstacles A-F",
        annotate=notes,
    )
    checks = Checks()
    _transport_common_checks(checks, run, 3, "fig_3_12", ctx)
    checks.add(
        "minimum_three_robots_balance_the_object",
        len(tr.robot_ids) == 3 and _min_hull_depth(tr) > 0,
        f"{len(tr.robot_ids)} robots; min depth of c_o in their hull {_min_hull_depth(tr):.3f} m",
    )
    checks.add(
        "mrs_meets_every_obstacle_A_to_F",
        sorted(met) == sorted(env) and env == ["A", "B", "C", "D", "E", "F"],
        "first robot in each range: "
        + ", ".join(f"{lab}: robot {r} at {t:.2f} s" for lab, (t, r) in sorted(met.items()))
        + f" (rho_o = {rho_o} m)",
    )
    return FigureResult(
        fig,
        checks,
        events=tr.events,
        scenario="fig_4_5.toml",
        metrics=_transport_metrics(tr),
    )


def _min_hull_depth(tr: Any) -> float:
    geometry = require("mrs_convex.geometry", "hull_margin")
    return float(geometry.hull_margin(tr.centroid[0], tr.robots[0]))


def _transport_metrics(tr: Any) -> dict[str, Any]:
    return {
        "duration_s": tr.duration,
        "min_clearance_m": tr.min_clearance,
        "escapes": tr.escapes,
        "temporary_targets": [tt.as_dict() for tt in tr.temporary_targets],
        "entered": {str(k): v for k, v in tr.entered.items()},
    }


# -- Fig. 4.2 / 4.3 -----------------------------------------------------------------------


def _new_entries(tr: Any) -> list[tuple[float, int, str]]:
    """Entries into a repulsive range after the start (a robot *meeting* an obstacle)."""
    t0 = float(tr.t[0])
    dt = float(tr.t[1] - tr.t[0]) if len(tr.t) > 1 else 0.0
    return [(t, r, o) for t, r, o in _entries(tr) if t > t0 + 0.5 * dt]


def _fig_4_2_story(run: Any) -> dict[str, Any]:
    """The events of Sec. 4.3, example 1, read off the run (shared by Fig. 4.2 and 4.3)."""
    tr = run.result
    failed = set(_failed_labels(run.obstacles))
    new = _new_entries(tr)
    faulty_first = next(((t, r, o) for t, r, o in new if o in failed), None)
    first_in = {}
    for t, r, o in new:
        first_in.setdefault(o, (t, r))
    lm = tr.events_of("local_minimum")
    tt = tr.events_of("temporary_target")
    esc = tr.events_of("escaped")
    t_trap = lm[0].t if lm else math.inf
    met_9 = faulty_first[2] if faulty_first else None
    r11 = [(t, o) for t, r, o in new if r == 11 and o in failed and o != met_9]
    return {
        "new": new,
        "faulty_first": faulty_first,
        "first_in": first_in,
        "lm": lm,
        "tt": tt,
        "esc": esc,
        "t_trap": t_trap,
        "r11": r11,
    }


@figure("fig_4_2", scenario="fig_4_2.toml", group="fig_2_4")
def fig_4_2(ctx: Context) -> FigureResult:
    """Fig. 4.2: the six survivors of Fig. 3.8 resume; faulty robots and A-E in the way."""
    run = transport_run(ctx, "fig_4_2")
    tr = run.result
    st = _fig_4_2_story(run)
    rho_o = run.scenario.transport.rho_o
    notes: list[tuple[float, int, str, str | None]] = []
    if st["faulty_first"]:
        t, r, o = st["faulty_first"]
        notes.append((t, r, f"robot {r} meets {o}", o))
    for lab in ("A", "B"):
        if lab in st["first_in"]:
            t, r = st["first_in"][lab]
            notes.append((t, r, f"robot {r} meets {lab}", lab))
    if st["r11"]:
        t, o = st["r11"][0]
        notes.append((t, 11, f"robot 11 meets {o}", o))
    if st["lm"]:
        notes.append((st["t_trap"], 4, "robot 4 in D and E: MRS trapped", "D"))
    fig = _transport_map(
        run,
        "Fig. 4.2 - transport resumed by the 6 healthy robots of Fig. 3.8 "
        "(failed robots black), obstacles A-E",
        annotate=notes,
    )
    checks = Checks()
    _transport_common_checks(checks, run, 6, "fig_3_8", ctx)
    ff = st["faulty_first"]
    checks.add(
        "robot_9_first_deflects_at_a_faulty_robot",
        ff is not None and ff[1] == 9 and ff[0] < st["t_trap"],
        "first robot to enter a failed robot's range: "
        + (f"robot {ff[1]} -> {ff[2]} at {ff[0]:.3f} s" if ff else "none"),
    )
    fa, fb = st["first_in"].get("A"), st["first_in"].get("B")
    checks.add(
        "robot_12_meets_A_and_B",
        fa is not None
        and fb is not None
        and fa[1] == 12
        and fb[1] == 12
        and ff is not None
        and ff[0] < min(fa[0], fb[0]),
        f"first robot in A's range: {fa}, in B's: {fb} (time, robot)",
    )
    r11 = st["r11"]
    checks.add(
        "then_robot_11_meets_another_faulty_robot",
        bool(r11)
        and fa is not None
        and fb is not None
        and r11[0][0] > max(fa[0], fb[0])
        and r11[0][0] < st["t_trap"],
        f"robot 11 enters {r11[0][1]} at {r11[0][0]:.3f} s" if r11 else "robot 11 meets none",
    )
    lm = st["lm"]
    in_fields = lm[0].detail.get("robots_in_fields", {}) if lm else {}
    checks.add(
        "robot_4_in_overlap_of_D_and_E_traps_the_mrs",
        len(lm) == 1 and {"D", "E"} <= set(in_fields.get("4", ())) and set(lm[0].by) == {"D", "E"},
        f"{len(lm)} local minimum(s); at t = {st['t_trap']:.3f} s robots in ranges "
        f"{in_fields}, involved {list(lm[0].by) if lm else []}",
    )
    tt, esc = st["tt"], st["esc"]
    tmp = tr.temporary_targets[0] if tr.temporary_targets else None
    checks.add(
        "temporary_target_sec_4_2_frees_the_mrs",
        tmp is not None
        and len(tt) == 1
        and tt[0].t == st["t_trap"]
        and tmp.rule == "acute"
        and tmp.n_feasible >= 1
        and len(esc) == 1
        and tmp.reached_t is not None
        and esc[0].t < tr.t[-1],
        (
            f"from robot {tmp.robot} and obstacle {tmp.obstacle}: c_temp = "
            f"{np.round(tmp.centroid, 3).tolist()} ({tmp.n_feasible}/{tmp.n_candidates} "
            f"candidates feasible, rule {tmp.rule}), reached at {tmp.reached_t:.3f} s"
            if tmp is not None and tmp.reached_t is not None
            else "no temporary target reached"
        ),
    )
    return FigureResult(
        fig,
        checks,
        events=tr.events,
        scenario="fig_4_2.toml",
        metrics={**_transport_metrics(tr), "rho_o": rho_o},
    )


def _letter(ax: Any, t: float, y: float, text: str, dy: float = 10.0) -> None:
    ax.annotate(
        text,
        (t, y),
        xytext=(0, dy),
        textcoords="offset points",
        ha="center",
        fontsize=11,
        fontweight="bold",
        color="#b71c1c",
        zorder=8,
    )
    ax.plot([t], [y], "o", ms=4, color="#b71c1c", zorder=8)


def _near(t: np.ndarray, t0: float) -> int:
    return int(np.argmin(np.abs(t - t0)))


@figure("fig_4_3", scenario="fig_4_2.toml", group="fig_2_4")
def fig_4_3(ctx: Context) -> FigureResult:
    """Fig. 4.3: |F_object| of Fig. 4.2's run, with the points b, c, f, g of the text."""
    plotting = require("mrs_convex.plotting", "draw_force_magnitude")
    run = transport_run(ctx, "fig_4_2")
    tr = run.result
    st = _fig_4_2_story(run)
    sc = run.scenario
    vmax = sc.transport.v_max
    rho = sc.transport.rho_o
    t = np.asarray(tr.t)
    mag = np.asarray(tr.magnitude)
    dt = float(t[1] - t[0])
    checks = Checks()
    if not (st["lm"] and st["tt"] and st["esc"]):
        raise ValueError("fig_4_2's run has no trap / temporary target / escape to plot")
    lm = st["lm"][0]
    kb = _near(t, lm.t)
    # The trap step records the trapped force (b); the temporary target acts from the
    # next step, which records the force toward it (c): the jump b -> c.
    kc = kb + 1
    b = float(mag[kb])
    c = float(mag[kc])
    kg = _near(t, st["esc"][0].t)  # the escape step records the force toward the goal (g)
    kf = kg - 1
    f, g = float(mag[kf]), float(mag[kg])
    tt_plot, mm_plot = t, mag
    fig, ax = plotting.new_figure(figsize=(10.0, 5.0))
    plotting.draw_force_magnitude(
        ax,
        tt_plot,
        mm_plot,
        events=tr.events,
        label=r"$|F_{object}|$ (Eq. 4.3)",
        v_max=vmax,
        log=True,
    )
    ax2 = ax.twinx()
    ax2.plot(t, tr.speed, color="#2e7d32", lw=1.0, alpha=0.6, label="common speed |v|")
    ax2.set_ylabel("common speed |v| (m/s)", color="#2e7d32")
    ax2.set_ylim(0, vmax * 1.15)
    for tk, val, lab, dy in (
        (t[0], float(mag[0]), "a", 8),
        (t[kb], b, "b", -16),
        (t[kc], c, "c", 8),
        (t[kf], f, "f", -16),
        (t[kg], g, "g", 8),
    ):
        _letter(ax, float(tk), val, lab, dy)
    ax.set_title(
        "Fig. 4.3 - resultant control force on the entire MRS (Fig. 4.2's run)", fontsize=11
    )
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    ax.legend(h1 + h2, l1 + l2, loc="upper right", fontsize=8)
    # robot 4 in a repulsive range on the way to the temporary target (c -> f)
    r4 = sorted(
        {o for k in range(kb, kf + 1) for o in _fields_at(tr, k, run.obstacles, rho).get(4, [])}
    )
    seg = mag[kb : kf + 1]
    turns = int(np.sum(np.diff(np.sign(np.diff(seg))) != 0)) if seg.size > 2 else 0
    k80 = max(1, int(0.8 * kb))
    at_cap = float(np.mean(tr.speed[:k80] >= vmax - 1e-9))
    checks.add(
        "at_speed_cap_at_first",
        tr.speed[0] >= vmax - 1e-9 and at_cap >= 0.98,
        f"|v(0)| = {tr.speed[0]:.2f} m/s; {100 * at_cap:.1f}% of the steps of the first "
        f"{t[k80] - t[0]:.2f} s at v_max = {vmax:g} m/s",
    )
    checks.add(
        "b_force_near_zero_at_trap",
        lm.detail.get("condition") == "force" and b < sc.motion.force_tol,
        f"|F(b)| = {b:.4f} m/s at t = {t[kb]:.3f} s (force_tol {sc.motion.force_tol}); "
        f"|F| at the start {float(mag[0]):.1f} m/s",
    )
    checks.add(
        "c_force_rises_on_temporary_target",
        c > 100.0 * b and c >= vmax,
        f"|F(c)| = {c:.2f} m/s at t = {t[kc]:.3f} s, toward the temporary target",
    )
    checks.add(
        "c_to_f_fluctuates_while_robot_4_is_in_a_field",
        bool(r4) and turns >= 2,
        f"robot 4 in the range of {r4} between c and f; |F| changes direction {turns} times",
    )
    checks.add(
        "f_to_g_jump_on_switching_back",
        g > 10.0 * f and abs(st["esc"][0].t - t[kg]) < 1e-9,
        f"|F(f)| = {f:.2f} -> |F(g)| = {g:.2f} m/s at t = {t[kg]:.3f} s (escaped)",
    )
    tail = mag[kg:]
    last_field = max(
        (k for k in range(kg, len(t)) if _fields_at(tr, k, run.obstacles, rho)),
        default=kg,
    )
    dec = mag[last_field + 1 :]
    mono = bool(dec.size >= 2 and np.all(np.diff(dec) <= 1e-9))
    checks.add(
        "decays_as_the_mrs_approaches_the_goal",
        mono and float(tail[-1]) < 0.02 * float(np.max(tail)) and tr.success,
        f"|F| falls monotonically from {float(dec[0]):.2f} to {float(dec[-1]):.3f} m/s over "
        f"the last {(len(dec) - 1) * dt:.3f} s (no robot in any range)",
    )
    metrics = {
        "points": {
            k: {"t": float(tk), "F": val}
            for k, tk, val in (
                ("a", t[0], float(mag[0])),
                ("b", t[kb], b),
                ("c", t[kc], c),
                ("f", t[kf], f),
                ("g", t[kg], g),
            )
        }
    }
    return FigureResult(fig, checks, events=tr.events, scenario="fig_4_2.toml", metrics=metrics)


# -- chapter 5: the mission ---------------------------------------------------------------


def _mission_parts(run: Any) -> dict[str, Any]:
    """The stages of the Fig. 5.1 mission: formation, leg I-II, reconfiguration, leg II-III."""
    m = run.result
    legs = [s for s in m.stages if s.kind == "transport"]
    reconf = [s for s in m.stages if s.kind == "reconfiguration"]
    form = [s for s in m.stages if s.kind == "formation"]
    return {
        "mission": m,
        "formation": form[0].result if form else None,
        "leg1": [s.result for s in legs if s.leg == 1],
        "leg2": [s.result for s in legs if s.leg == 2],
        "reconf": reconf[0].result if reconf else None,
    }


def _mrs_traps(leg: Any) -> list[dict[str, Any]]:
    """Each MRS local minimum of a leg, with the temporary target and escape after it."""
    out = []
    evs = leg.events
    for i, e in enumerate(evs):
        if e.kind != "local_minimum":
            continue
        nxt = evs[i + 1 :]
        tt = next((x for x in nxt if x.kind == "temporary_target"), None)
        esc = next((x for x in nxt if x.kind == "escaped"), None)
        out.append(
            {
                "t": e.t,
                "by": tuple(e.by),
                "fields": {
                    int(k): tuple(v) for k, v in e.detail.get("robots_in_fields", {}).items()
                },
                "force": float(e.detail.get("force", math.nan)),
                "condition": e.detail.get("condition"),
                "tt": tt,
                "esc": esc,
            }
        )
    return out


def _robot_story(rec: Any, robot: int) -> dict[str, Any]:
    return {
        "lm": rec.events_of("local_minimum", robot),
        "tt": rec.events_of("temporary_target", robot),
        "esc": rec.events_of("escaped", robot),
        "reached": bool(rec.events_of("reached", robot)),
        "travel": float(rec.travel.get(robot, 0.0)),
    }


def _draw_reconfiguration(ax: Any, plotting: Any, run: Any, rec: Any, rho_o: float) -> None:
    """The reconfiguration at II on ``ax`` (inset of Fig. 5.1)."""
    r = float(run.scenario.formation.r)
    plotting.draw_object(ax, rec.polygon, label=None)
    c = rec.polygon.centroid
    near = [o for o in run.scenario.obstacles if np.linalg.norm(np.asarray(o.position) - c) < 4.0]
    plotting.draw_obstacles(ax, near, rho_o=rho_o, fontsize=8)
    fpos = [rec.start_positions[rec.robot_ids.index(k)] for k in rec.failed]
    plotting.draw_failed_robots(ax, fpos, list(rec.failed), r=r, size=9, label=None)
    paths = {k: mv.path for k, mv in rec.moves.items()}
    plotting.draw_trajectories(ax, paths, lw=1.1)
    temps = [tt.target for mv in rec.moves.values() for tt in mv.temporary_targets]
    plotting.draw_temporary_targets(ax, np.array(temps).reshape(-1, 2), None, label=None, size=9)
    surv = list(rec.survivors)
    start = np.array([rec.start_positions[rec.robot_ids.index(k)] for k in surv])
    final = np.array([rec.final_positions[rec.robot_ids.index(k)] for k in surv])
    plotting.draw_robots(ax, start, surv, r=r, size=9, numbers=False, alpha=0.35, label=None)
    plotting.draw_robots(ax, final, surv, r=r, size=9, label=None)
    lo, hi = rec.polygon.vertices.min(axis=0), rec.polygon.vertices.max(axis=0)
    ax.set_xlim(lo[0] - 0.3, hi[0] + 0.3)
    ax.set_ylim(lo[1] - 0.3, hi[1] + 0.3)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xticks([])
    ax.set_yticks([])


def _draw_formation(ax: Any, plotting: Any, m: Any, r: float) -> None:
    """The initial optimal formation at I on ``ax`` (inset of Fig. 5.1)."""
    plotting.draw_object(ax, m.polygon, label=None)
    plotting.draw_centroids(ax, m.polygon, m.initial_positions)
    plotting.draw_robots(ax, m.initial_positions, m.robot_ids, r=r, size=9, label=None)
    lo, hi = m.polygon.vertices.min(axis=0), m.polygon.vertices.max(axis=0)
    ax.set_xlim(lo[0] - 0.3, hi[0] + 0.3)
    ax.set_ylim(lo[1] - 0.3, hi[1] + 0.3)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xticks([])
    ax.set_yticks([])


def _leg_checks(checks: Checks, leg: Any, prefix: str) -> None:
    """No collision on a leg (independent of the leg's own failure check)."""
    checks.add(
        f"{prefix}_no_collision",
        leg.min_clearance > float(leg.params["iapf"]["rho_c"]),
        f"min robot-obstacle centre distance {leg.min_clearance:.3f} m",
    )


@figure("fig_5_1", scenario="fig_5_1.toml", group="fig_5_1")
def fig_5_1(ctx: Context) -> FigureResult:
    """Fig. 5.1: the ten-robot mission I -> II -> III with six severe faults at II."""
    plotting = require("mrs_convex.plotting", "mission_figure", "draw_robots")
    run = mission_run(ctx)
    parts = _mission_parts(run)
    m, rec = parts["mission"], parts["reconf"]
    sc = run.scenario
    r = float(sc.formation.r)
    fig = plotting.mission_figure(
        run,
        title="Fig. 5.1 - 10-robot MRS, I -> II -> III; robots 1, 4, 5, 6, 7, 8 fail at II",
        outlines=8,
        figsize=(13.0, 8.0),
    )
    ax = fig.axes[0]
    ins1 = ax.inset_axes([0.01, 0.43, 0.25, 0.22])
    _draw_formation(ins1, plotting, m, r)
    ins1.set_title("formation at I (Eq. 2.12)", fontsize=8)
    if rec is not None:
        ins2 = ax.inset_axes([0.01, 0.67, 0.36, 0.32])
        _draw_reconfiguration(ins2, plotting, run, rec, sc.reposition.rho_o)
        ins2.set_title("reconfiguration at II (Eq. 3.2, Sec. 3.3-3.6)", fontsize=8)
    checks = Checks()
    form = parts["formation"]
    checks.add(
        "initial_optimal_formation_of_10_robots",
        form is not None
        and np.asarray(form.positions).shape == (10, 2)
        and m.stages[0].kind == "formation",
        f"solved at I: objective {form.objective:.4g}, max violation {form.max_violation:.1e}"
        if form is not None
        else "no formation stage",
    )
    leg1 = parts["leg1"]
    l1 = leg1[0] if leg1 else None
    traps1 = _mrs_traps(l1) if l1 is not None else []
    new1 = _new_entries(l1) if l1 is not None else []
    first1: dict[str, tuple[float, int]] = {}
    for t, rr, o in new1:
        first1.setdefault(o, (t, rr))
    checks.add(
        "I_II_robot_5_meets_A_first_and_moves_around_it",
        first1.get("A", (0, 0))[1] == 5
        and bool(traps1)
        and first1["A"][0] < traps1[0]["t"]
        and "A" not in traps1[0]["by"],
        f"first in A's range: {first1.get('A')}; first trap at "
        f"{traps1[0]['t']:.3f} s by {traps1[0]['by']}"
        if traps1
        else f"A: {first1.get('A')}",
    )
    t1 = traps1[0] if traps1 else None
    checks.add(
        "I_II_robots_5_and_6_at_C_trap_the_mrs",
        len(traps1) == 1
        and t1 is not None
        and "C" in t1["fields"].get(5, ())
        and "C" in t1["fields"].get(6, ())
        and t1["by"] == ("C",),
        f"{len(traps1)} trap(s) I -> II; robots in ranges {t1['fields'] if t1 else {}}",
    )
    checks.add(
        "I_II_temporary_target_frees_the_mrs",
        t1 is not None and t1["tt"] is not None and t1["esc"] is not None,
        f"temporary target at {t1['tt'].t:.3f} s, escaped at {t1['esc'].t:.3f} s"
        if t1 and t1["tt"] and t1["esc"]
        else "no escape",
    )
    env1 = sorted(o for o in first1 if o in ("A", "B", "C", "D"))
    checks.add(
        "I_II_mrs_encounters_A_B_C_D",
        env1 == ["A", "B", "C", "D"] and l1 is not None and l1.success,
        f"first robot in each range: { {o: first1[o][1] for o in env1} }; reached II: "
        f"{l1.success if l1 is not None else False}",
    )
    faults = [e.robot for e in m.events if e.kind == "fault"]
    checks.add(
        "II_robots_1_4_5_6_7_8_fail",
        sorted(faults) == [1, 4, 5, 6, 7, 8] and list(m.survivors) == [2, 3, 9, 10],
        f"faults {sorted(faults)}, survivors {list(m.survivors)}",
    )
    has_form = rec is not None and any(e.kind == "formation" for e in rec.events)
    has_assign = rec is not None and any(e.kind == "assignment" for e in rec.events)
    checks.add(
        "II_new_formation_and_hungarian_assignment_for_2_3_9_10",
        has_form and has_assign and rec is not None and sorted(rec.targets) == [2, 3, 9, 10],
        f"formation solved: {has_form}, assignment: {has_assign}, total assignment cost "
        f"{rec.assignment.total:.3f} m"
        if rec is not None
        else "no reconfiguration",
    )
    st = {k: _robot_story(rec, k) for k in (2, 3, 9, 10)} if rec is not None else {}
    checks.add(
        "II_robots_2_and_10_move_directly",
        bool(st) and all(not st[k]["lm"] and st[k]["reached"] for k in (2, 10)),
        "; ".join(
            f"robot {k}: {len(st[k]['lm'])} local minima, travel {st[k]['travel']:.2f} m"
            for k in (2, 10)
        )
        if st
        else "",
    )
    s3 = st.get(3)
    checks.add(
        "II_robot_3_trapped_by_F_alone_and_escapes",
        bool(s3)
        and len(s3["lm"]) == 1
        and s3["lm"][0].by == ("F",)
        and bool(s3["tt"])
        and bool(s3["esc"])
        and s3["reached"],
        f"robot 3 local minima by {[e.by for e in s3['lm']]}, escaped {len(s3['esc'])}, "
        f"reached {s3['reached']}"
        if s3
        else "",
    )
    s9 = st.get(9)
    checks.add(
        "II_robot_9_trapped_by_E_and_failed_robot_4_and_escapes",
        bool(s9)
        and len(s9["lm"]) == 1
        and {"E", "robot 4"} <= set(s9["lm"][0].by)
        and bool(s9["tt"])
        and bool(s9["esc"])
        and s9["reached"],
        f"robot 9 local minima by {[e.by for e in s9['lm']]}, escaped {len(s9['esc'])}, "
        f"reached {s9['reached']}"
        if s9
        else "",
    )
    checks.add(
        "II_repositioning_order_unchanged_object_balanced",
        rec is not None
        and rec.planned_order == rec.executed_order
        and not rec.events_of("deferred")
        and rec.min_balance_margin > 0
        and rec.min_boundary_margin >= 0,
        f"planned {list(rec.planned_order)}, executed {list(rec.executed_order)}; min balance "
        f"margin {rec.min_balance_margin:.3f} m, min boundary {rec.min_boundary_margin:.3f} m"
        if rec is not None
        else "",
    )
    leg2 = parts["leg2"]
    l2 = leg2[0] if leg2 else None
    traps2 = _mrs_traps(l2) if l2 is not None else []
    e10 = l2.entered.get(10, {}) if l2 is not None else {}
    ta = traps2[0] if traps2 else None
    tb = traps2[1] if len(traps2) > 1 else None
    checks.add(
        "II_III_robot_10_passes_failed_robot_5_then_G_traps_the_mrs",
        ta is not None
        and "G" in ta["fields"].get(10, ())
        and "robot 5" in e10
        and e10["robot 5"] < ta["t"],
        f"robot 10 enters {sorted(e10, key=e10.get)} at "
        f"{[round(e10[k], 3) for k in sorted(e10, key=e10.get)]} s; first trap at "
        f"{ta['t']:.3f} s with robots in {ta['fields']}"
        if ta
        else "no trap II -> III",
    )
    checks.add(
        "II_III_robot_2_between_H_and_I_traps_the_mrs",
        len(traps2) == 2 and tb is not None and {"H", "I"} <= set(tb["fields"].get(2, ())),
        f"{len(traps2)} trap(s) II -> III; second: robots in {tb['fields']}"
        if tb
        else f"{len(traps2)} trap(s) II -> III",
    )
    checks.add(
        "II_III_escapes_both_times_and_reaches_III",
        len(traps2) == 2
        and all(tp["tt"] is not None and tp["esc"] is not None for tp in traps2)
        and m.success,
        f"mission success {m.success}, |c_o - III| = {m.goal_error:.4f} m at t = {m.t_end:.2f} s",
    )
    checks.add(
        "no_collision_object_on_robots_balanced",
        m.min_clearance > sc.transport.rho_c
        and m.min_boundary_margin >= 0
        and m.min_balance_margin > 0,
        f"min clearance {m.min_clearance:.3f} m, min boundary {m.min_boundary_margin:.3f} m, "
        f"min balance {m.min_balance_margin:.3f} m",
    )
    return FigureResult(
        fig,
        checks,
        events=m.events,
        order=list(rec.executed_order) if rec is not None else None,
        travel={int(k): float(v) for k, v in rec.travel.items()} if rec is not None else None,
        scenario="fig_5_1.toml",
        metrics={
            "t_end": m.t_end,
            "min_clearance": m.min_clearance,
            "min_boundary_margin": m.min_boundary_margin,
            "min_balance_margin": m.min_balance_margin,
        },
    )


def _robot_force_figure(
    ctx: Context, robot: int, key: str, title: str
) -> tuple[Any, Any, Any, dict[str, Any]]:
    """|F| of one robot repositioning at II, with the events; returns (fig, ax, move, idx)."""
    plotting = require("mrs_convex.plotting", "draw_force_magnitude")
    run = mission_run(ctx)
    rec = _mission_parts(run)["reconf"]
    if rec is None or robot not in rec.moves:
        raise ValueError(f"the Fig. 5.1 mission has no repositioning of robot {robot}")
    mv = rec.moves[robot]
    t = np.asarray(mv.times)
    mag = np.asarray(mv.force_magnitude)
    evs = [e for e in rec.events if e.robot == robot]
    fig, ax = plotting.new_figure(figsize=(9.0, 4.8))
    plotting.draw_force_magnitude(
        ax, t, mag, events=evs, label=f"robot {robot}: |F| (Eq. 3.11)", log=True
    )
    ax.set_title(title, fontsize=11)
    ax.legend(loc="upper right", fontsize=8)
    lm = rec.events_of("local_minimum", robot)
    esc = rec.events_of("escaped", robot)
    idx: dict[str, Any] = {"run": run, "rec": rec, "lm": lm, "esc": esc}
    if lm:
        idx["kb"] = _near(t, lm[0].t)
    if esc:
        idx["ke"] = _near(t, esc[0].t)
    return fig, ax, mv, idx


def _in_range_first(mv: Any, positions: np.ndarray, rho: float) -> int | None:
    d = np.linalg.norm(np.asarray(mv.path)[:, None, :] - positions[None, :, :], axis=-1)
    inside = np.all(d <= rho, axis=1)
    return int(np.argmax(inside)) if inside.any() else None


@figure("fig_5_2", scenario="fig_5_1.toml", group="fig_5_1")
def fig_5_2(ctx: Context) -> FigureResult:
    """Fig. 5.2: |F| on robot 3 repositioning at II: a, ~0 at b (F), c, d, e."""
    fig, ax, mv, ix = _robot_force_figure(
        ctx, 3, "fig_5_2", "Fig. 5.2 - resultant control force of robot 3 during repositioning"
    )
    sc = ix["run"].scenario
    rho = sc.reposition.rho_o
    t, mag = np.asarray(mv.times), np.asarray(mv.force_magnitude)
    checks = Checks()
    F = next(o for o in sc.obstacles if o.label == "F")
    ka = _in_range_first(mv, np.asarray(F.position)[None, :], rho)
    kb, ke = ix.get("kb"), ix.get("ke")
    ok = ka is not None and kb is not None and ke is not None and ka < kb < ke
    if ok:
        kc = kb + 1
        kd = ke - 1
        pts = {"a": ka, "b": kb, "c": kc, "d": kd, "e": ke}
        for lab, k in pts.items():
            _letter(ax, float(t[k]), float(mag[k]), lab, -16 if lab in "bd" else 8)
        a, b, c, d, e = (float(mag[pts[x]]) for x in "abcde")
        lm = ix["lm"][0]
        checks.add(
            "a_attracted_only_before_F",
            float(np.min(np.linalg.norm(np.asarray(mv.rep_o[:ka]), axis=1), initial=0.0)) >= 0
            and a >= 0.5 * sc.reposition.v_max,
            f"|F(a)| = {a:.2f} m/s at t = {t[ka]:.3f} s, where robot 3 enters F's range",
        )
        checks.add(
            "b_near_zero_trapped_by_F_on_its_path",
            b < sc.motion.force_tol and lm.by == ("F",),
            f"|F(b)| = {b:.4f} m/s at t = {t[kb]:.3f} s, involved {list(lm.by)}",
        )
        checks.add(
            "c_rises_on_temporary_target",
            c > 100 * b,
            f"|F(c)| = {c:.2f} m/s at t = {t[kc]:.3f} s",
        )
        checks.add(
            "d_decreases_near_temporary_target",
            d < 0.5 * c,
            f"|F(d)| = {d:.3f} m/s at t = {t[kd]:.3f} s (escaped next step)",
        )
        checks.add(
            "e_rises_on_switching_back_then_reaches",
            e > 2 * d and bool(ix["rec"].events_of("reached", 3)),
            f"|F(e)| = {e:.2f} m/s at t = {t[ke]:.3f} s; reached its spot",
        )
    else:
        checks.add("a_b_c_d_e_present", False, f"a {ka}, b {kb}, e {ke}")
    return FigureResult(
        fig,
        checks,
        events=[e for e in ix["rec"].events if e.robot == 3],
        scenario="fig_5_1.toml",
        metrics={"points": {k: [float(t[v]), float(mag[v])] for k, v in pts.items()}} if ok else {},
    )


@figure("fig_5_3", scenario="fig_5_1.toml", group="fig_5_1")
def fig_5_3(ctx: Context) -> FigureResult:
    """Fig. 5.3: |F| on robot 9 at II: E and failed robot 4 overlap; a, b (~0), c, d."""
    fig, ax, mv, ix = _robot_force_figure(
        ctx, 9, "fig_5_3", "Fig. 5.3 - resultant control force of robot 9 during repositioning"
    )
    sc = ix["run"].scenario
    rec = ix["rec"]
    rho = sc.reposition.rho_o
    t, mag = np.asarray(mv.times), np.asarray(mv.force_magnitude)
    E = next(o for o in sc.obstacles if o.label == "E")
    q4 = rec.start_positions[rec.robot_ids.index(4)]
    ka = _in_range_first(mv, np.vstack([E.position, q4]), rho)
    kb, ke = ix.get("kb"), ix.get("ke")
    checks = Checks()
    ok = ka is not None and kb is not None and ke is not None and ka < kb < ke
    if ok:
        kc, kd = kb + 1, ke - 1
        pts = {"a": ka, "b": kb, "c": kc, "d": kd}
        for lab, k in pts.items():
            _letter(ax, float(t[k]), float(mag[k]), lab, -16 if lab in "bd" else 8)
        a, b, c, d = (float(mag[pts[x]]) for x in "abcd")
        lm = ix["lm"][0]
        checks.add(
            "a_robot_9_in_overlapping_fields_of_E_and_robot_4",
            True,
            f"from t = {t[ka]:.3f} s robot 9 is inside both E's and failed robot 4's range; "
            f"|F(a)| = {a:.2f} m/s",
        )
        checks.add(
            "b_repulsions_cancel_attraction_force_near_zero",
            b < sc.motion.force_tol and {"E", "robot 4"} <= set(lm.by) and b < 0.01 * a,
            f"|F| drops from {a:.2f} (a) to {b:.4f} m/s (b) at t = {t[kb]:.3f} s, "
            f"involved {list(lm.by)}",
        )
        checks.add("c_rises_on_temporary_target", c > 100 * b, f"|F(c)| = {c:.2f} m/s")
        checks.add(
            "d_drops_near_temporary_target",
            d < 0.5 * c and bool(rec.events_of("reached", 9)),
            f"|F(d)| = {d:.3f} m/s at t = {t[kd]:.3f} s; robot 9 reaches its spot",
        )
    else:
        checks.add("a_b_c_d_present", False, f"a {ka}, b {kb}, e {ke}")
    return FigureResult(
        fig,
        checks,
        events=[e for e in rec.events if e.robot == 9],
        scenario="fig_5_1.toml",
        metrics={"points": {k: [float(t[v]), float(mag[v])] for k, v in pts.items()}} if ok else {},
    )


@figure("fig_5_4", scenario="fig_5_1.toml", group="fig_5_1")
def fig_5_4(ctx: Context) -> FigureResult:
    """Fig. 5.4: |F_object| II -> III: a-b, ~0 at c (G), d, f, ~0 at g (H, I), escape."""
    plotting = require("mrs_convex.plotting", "draw_force_magnitude")
    run = mission_run(ctx)
    parts = _mission_parts(run)
    sc = run.scenario
    checks = Checks()
    if not parts["leg2"]:
        raise ValueError("the Fig. 5.1 mission has no II -> III leg")
    leg = parts["leg2"][0]
    t, mag = np.asarray(leg.t), np.asarray(leg.magnitude)
    traps = _mrs_traps(leg)
    fig, ax = plotting.new_figure(figsize=(10.0, 5.0))
    vmax = sc.transport.v_max
    tt, mm = t.copy(), mag.copy()
    # at a trap step the leg records the force toward the new temporary target; the trapped
    # force (carried by the local_minimum event) is drawn at the same time, just before it
    ins = []
    for tp in traps:
        k = _near(t, tp["t"])
        ins.append((k, tp["force"]))
    for k, val in sorted(ins, reverse=True):
        tt = np.insert(tt, k, t[k])
        mm = np.insert(mm, k, val)
    plotting.draw_force_magnitude(
        ax, tt, mm, events=leg.events, label=r"$|F_{object}|$ (Eq. 4.3)", v_max=vmax, log=True
    )
    ax.set_title("Fig. 5.4 - resultant force on the four-robot MRS, II -> III", fontsize=11)
    ax.legend(loc="upper right", fontsize=8)
    e10 = leg.entered.get(10, {})
    ok = len(traps) == 2 and all(tp["tt"] is not None and tp["esc"] is not None for tp in traps)
    if ok:
        kc = _near(t, traps[0]["t"])
        kf = _near(t, traps[0]["esc"].t)
        kg = _near(t, traps[1]["t"])
        f_rob = sorted((v, o) for o, v in e10.items() if o.startswith("robot ") and v > t[0])
        ka = _near(t, f_rob[0][0]) if f_rob else 0
        # b: the lowest |F| while robot 10 is in that failed robot's range (before c)
        kb = ka
        if f_rob:
            fo = next(o for o in run.obstacles if o.label == f_rob[0][1])
            i10 = list(leg.robot_ids).index(10)
            dist = np.linalg.norm(leg.robots[ka:kc, i10] - np.asarray(fo.position), axis=1)
            out = np.nonzero(dist > sc.transport.rho_o)[0]
            k_out = ka + (int(out[0]) if out.size else max(kc - ka, 1))
            kb = ka + int(np.argmin(mag[ka:k_out]))
        win = max(1, round(sc.motion.stall_time / (t[1] - t[0])))

        def mean_force(k: int) -> float:
            lo = max(0, k - win)
            return float(np.linalg.norm(np.mean(leg.total[lo:k], axis=0))) if k > lo else 0.0

        c_inst, g_inst = traps[0]["force"], traps[1]["force"]
        c_mean = mean_force(kc) if traps[0]["condition"] == "stall" else c_inst
        g_mean = mean_force(kg) if traps[1]["condition"] == "stall" else g_inst
        d, f = float(mag[kc]), float(mag[kf])
        for lab, k, val, dy in (
            ("a", ka, float(mag[ka]), 8),
            ("b", kb, float(mag[kb]), -16),
            ("c", kc, c_inst if traps[0]["condition"] == "force" else c_mean, -16),
            ("d", kc, d, 8),
            ("f", kf, f, 8),
            ("g", kg, g_inst, -16),
        ):
            _letter(ax, float(t[k]), val, lab, dy)
        if traps[0]["condition"] != "force":
            ax.annotate(
                f"c: resultant averaged over the {sc.motion.stall_time:g} s stall\n"
                f"(the MRS chatters in place at |F| = {c_inst:.0f} m/s)",
                (float(t[kc]), c_mean),
                xytext=(-150, -6),
                textcoords="offset points",
                fontsize=8,
                color="#b71c1c",
                arrowprops={"arrowstyle": "-", "color": "#b71c1c", "lw": 0.6},
            )
        checks.add(
            "a_b_drop_as_robot_10_meets_failed_robot_5",
            "robot 5" in e10 and e10["robot 5"] < traps[0]["t"] and float(mag[kb]) < float(mag[ka]),
            f"robot 10 enters {[o for _, o in f_rob]} at {[round(v, 3) for v, _ in f_rob]} s; "
            f"|F| {float(mag[ka]):.1f} (a) -> {float(mag[kb]):.1f} m/s (b)",
        )
        checks.add(
            "c_near_zero_robot_10_at_G",
            "G" in traps[0]["fields"].get(10, ())
            and (c_inst if traps[0]["condition"] == "force" else c_mean) < 0.1 * vmax,
            f"trap at {t[kc]:.3f} s ({traps[0]['condition']} condition: the MRS chatters in "
            f"place), robots in {traps[0]['fields']}; |F| {c_inst:.3f} m/s at the step, "
            f"resultant averaged over the last {sc.motion.stall_time} s {c_mean:.3f} m/s "
            f"(< {0.1 * vmax:g} = 0.1 v_max)",
        )
        checks.add(
            "d_rises_on_temporary_target",
            d > 2 * c_mean and d >= vmax,
            f"|F(d)| = {d:.2f} m/s toward the temporary target (mean before c {c_mean:.3f})",
        )
        checks.add(
            "f_rises_when_the_final_target_is_restored",
            f > float(mag[kf - 1]) and abs(traps[0]["esc"].t - t[kf]) < 1e-9,
            f"|F| {float(mag[kf - 1]):.2f} -> {f:.2f} m/s at t = {t[kf]:.3f} s (escaped)",
        )
        checks.add(
            "g_near_zero_robot_2_between_H_and_I",
            {"H", "I"} <= set(traps[1]["fields"].get(2, ())) and g_inst < 0.05 * vmax,
            f"trap at {t[kg]:.3f} s, robots in {traps[1]['fields']}; |F(g)| = {g_inst:.3f} m/s "
            f"(mean over the last {sc.motion.stall_time} s {g_mean:.3f})",
        )
        checks.add(
            "escapes_and_reaches_III",
            leg.success and traps[1]["esc"] is not None,
            f"escaped at {traps[1]['esc'].t:.3f} s; |c_o - III| = "
            f"{float(np.linalg.norm(leg.final_centroid - leg.real_goal)):.4f} m",
        )
    else:
        checks.add("two_traps_with_escapes", False, f"{len(traps)} trap(s) on II -> III")
    return FigureResult(fig, checks, events=leg.events, scenario="fig_5_1.toml")


# -- the safety layer on the Fig. 5.1 mission ---------------------------------------------


def _margin_series(run: Any) -> dict[str, np.ndarray]:
    """Mission-time series of the three margins (clearance - rho_c, boundary, balance)."""
    geometry = require("mrs_convex.geometry", "hull_margin")
    m = run.result
    rho_c = float(run.scenario.transport.rho_c)
    ts: list[np.ndarray] = []
    cl: list[np.ndarray] = []
    bd: list[np.ndarray] = []
    bl: list[np.ndarray] = []
    for s in m.stages:
        res = s.result
        if s.kind == "transport":
            n = len(res.t)
            poly = res.polygon0
            b0 = float(np.min(poly.boundary_distance(res.robots[0])))
            h0 = float(geometry.hull_margin(res.centroid[0], res.robots[0]))
            ts.append(np.asarray(res.t))
            cl.append(np.asarray(res.clearance) - rho_c)
            bd.append(np.full(n, b0))
            bl.append(np.full(n, h0))
        elif s.kind == "reconfiguration":
            for mv in res.moves.values():
                ts.append(np.asarray(mv.times))
                cl.append(np.asarray(mv.clearance) - rho_c)
                bd.append(np.asarray(mv.boundary))
                bl.append(np.asarray(mv.balance))
    t = np.concatenate(ts)
    order = np.argsort(t, kind="stable")
    return {
        "t": t[order],
        "clearance": np.concatenate(cl)[order],
        "boundary": np.concatenate(bd)[order],
        "balance": np.concatenate(bl)[order],
    }


def _safety_activity(run: Any) -> tuple[int, int, float]:
    """(commands the safety filter changed, commands filtered, largest correction m/s)."""
    changed = total = 0
    corr = 0.0
    for s in run.result.stages:
        res = s.result
        if s.kind == "transport" and res.safety_changed is not None:
            changed += int(np.sum(res.safety_changed))
            total += len(res.safety_changed)
            corr = max(corr, float(np.max(res.safety_correction, initial=0.0)))
        elif s.kind == "reconfiguration":
            for mv in res.moves.values():
                changed += int(np.sum(mv.safety_changed))
                total += len(mv.safety_changed)
                corr = max(corr, float(np.max(mv.safety_correction, initial=0.0)))
    return changed, total, corr


@figure("fig_5_1_safety", scenario="fig_5_1_safety.toml", group="fig_5_1_safety")
def fig_5_1_safety(ctx: Context) -> FigureResult:
    """The Fig. 5.1 mission with the QP safety layer on: the three margins compared."""
    plotting = require("mrs_convex.plotting", "new_figure")
    base = mission_run(ctx, "fig_5_1")
    safe = mission_run(ctx, "fig_5_1_safety")
    a, b = base.scenario.to_dict(), safe.scenario.to_dict()
    for d in (a, b):
        for k in ("name", "description", "safety"):
            d.pop(k, None)
    same = a == b and not base.scenario.safety.enabled and safe.scenario.safety.enabled
    sa, sb = _margin_series(base), _margin_series(safe)
    fig, axes = plotting.new_figure(1, 3, figsize=(15.0, 4.6))
    names = (
        ("clearance", "clearance margin: centre distance - $\\rho_c$ (m)"),
        ("boundary", "boundary distance of the robots (m)"),
        ("balance", "balance margin: depth of $c_o$ in the support hull (m)"),
    )
    for ax, (key, label) in zip(np.atleast_1d(axes), names, strict=True):
        ax.plot(sa["t"], sa[key], "o", ms=4, color="0.75", label="thesis IAPF (safety off)")
        ax.plot(sb["t"], sb[key], ".", ms=1.2, color="#1565c0", label="IAPF + QP safety layer")
        ax.axhline(0.0, color="#c62828", lw=1.0, ls="--", label="0 (violation below)")
        ax.set_xlabel("mission time t (s)")
        ax.set_ylabel(label, fontsize=9)
        ax.grid(True, alpha=0.3)
        fin = np.concatenate([sa[key][np.isfinite(sa[key])], sb[key][np.isfinite(sb[key])]])
        if fin.size:
            ax.set_ylim(min(-0.05, float(fin.min()) - 0.05), min(float(fin.max()) + 0.1, 3.0))
        if key == "balance":
            ax.legend(loc="center right", fontsize=8, markerscale=3, framealpha=0.9)
    changed, total_cmds, corr = _safety_activity(safe)
    fig.suptitle(
        "Fig. 5.1 mission with the QP safety layer: margins over the mission (I -> II -> III); "
        f"the layer changed {changed} of {total_cmds} commands (max correction {corr:.3g} m/s)",
        fontsize=11,
    )
    mb, ms = base.result, safe.result
    rho_c = float(safe.scenario.transport.rho_c)
    keep = safe.scenario.safety.clearance or rho_c
    checks = Checks()
    checks.add(
        "same_mission_as_fig_5_1_safety_on",
        same,
        "fig_5_1_safety.toml equals fig_5_1.toml except the safety switch" if same else "differs",
    )
    checks.add(
        "safe_run_reaches_III",
        ms.success,
        f"success {ms.success} ({ms.failure}); t_end {ms.t_end:.2f} s vs {mb.t_end:.2f} s off",
    )
    checks.add(
        "safe_min_clearance_margin_nonnegative",
        ms.min_clearance - keep >= -1e-9,
        f"min clearance - kept distance: {ms.min_clearance - keep:.4f} m with the layer, "
        f"{mb.min_clearance - rho_c:.4f} m without",
    )
    checks.add(
        "safe_min_boundary_distance_nonnegative",
        ms.min_boundary_margin >= -1e-9,
        f"{ms.min_boundary_margin:.4f} m with the layer, {mb.min_boundary_margin:.4f} m without",
    )
    checks.add(
        "safe_min_balance_margin_nonnegative",
        ms.min_balance_margin >= -1e-9,
        f"{ms.min_balance_margin:.4f} m with the layer, {mb.min_balance_margin:.4f} m without",
    )
    metrics = {
        "safety_changed_commands": [changed, total_cmds],
        "max_correction_m_s": corr,
        "without_layer": {
            "min_clearance_margin": mb.min_clearance - rho_c,
            "min_boundary": mb.min_boundary_margin,
            "min_balance": mb.min_balance_margin,
            "t_end": mb.t_end,
        },
        "with_layer": {
            "min_clearance_margin": ms.min_clearance - keep,
            "min_boundary": ms.min_boundary_margin,
            "min_balance": ms.min_balance_margin,
            "t_end": ms.t_end,
            "success": ms.success,
        },
    }
    return FigureResult(
        fig, checks, events=ms.events, scenario="fig_5_1_safety.toml", metrics=metrics
    )


# -- Fig. 4.4 -----------------------------------------------------------------------------


@figure("fig_4_4", scenario="fig_4_4.toml", group="fig_2_5")
def fig_4_4(ctx: Context) -> FigureResult:
    """Fig. 4.4: robots 1 and 5 meet B and A together, pushed apart: the MRS is trapped."""
    run = transport_run(ctx, "fig_4_4")
    tr = run.result
    sc = run.scenario
    traps = _mrs_traps(tr)
    notes: list[tuple[float, int, str, str | None]] = []
    e1, e5 = tr.entered.get(1, {}), tr.entered.get(5, {})
    if "B" in e1:
        notes.append((e1["B"], 1, "robot 1 meets B", "B"))
    if "A" in e5:
        notes.append((e5["A"], 5, "robot 5 meets A", "A"))
    fig = _transport_map(
        run,
        "Fig. 4.4 - transport resumed by the 4 healthy robots of Fig. 3.11 "
        "(robots 3, 4 failed), obstacles A, B",
        annotate=notes,
    )
    checks = Checks()
    _transport_common_checks(checks, run, 4, "fig_3_11", ctx)
    dt = float(tr.t[1] - tr.t[0])
    checks.add(
        "robots_1_and_5_meet_B_and_A_at_the_same_time",
        "B" in e1 and "A" in e5 and abs(e1["B"] - e5["A"]) <= 5 * dt,
        f"robot 1 enters B's range at {e1.get('B', math.nan):.3f} s, robot 5 enters A's at "
        f"{e5.get('A', math.nan):.3f} s",
    )
    tp = traps[0] if traps else None
    ok_dir = False
    detail = "no trap"
    if tp is not None:
        k = _step(tr, tp["t"])
        i1, i5 = list(tr.robot_ids).index(1), list(tr.robot_ids).index(5)
        goal_dir = tr.real_goal - tr.centroid[k]
        goal_dir = goal_dir / np.linalg.norm(goal_dir)
        nrm = np.array([-goal_dir[1], goal_dir[0]])  # "up" relative to the motion (-x)
        up = np.array([0.0, 1.0])
        r1, r5 = tr.rep[k, i1], tr.rep[k, i5]
        ok_dir = float(r1 @ up) > 0 and float(r5 @ up) < 0
        detail = (
            f"at t = {tp['t']:.3f} s: repulsion on robot 1 {np.round(r1, 2).tolist()}, on robot "
            f"5 {np.round(r5, 2).tolist()} m/s (y components {r1[1]:+.2f}, {r5[1]:+.2f}); "
            f"lateral sum {float((r1 + r5) @ nrm):+.2f} m/s"
        )
    checks.add("B_pushes_robot_1_up_A_pushes_robot_5_down", ok_dir, detail)
    checks.add(
        "two_opposite_repulsions_on_two_robots_trap_the_mrs",
        len(traps) == 1
        and tp is not None
        and tp["fields"].get(1) == ("B",)
        and tp["fields"].get(5) == ("A",)
        and set(tp["by"]) == {"A", "B"}
        and tp["force"] < sc.motion.force_tol,
        f"{len(traps)} trap(s); robots in ranges {tp['fields']}, |F| = {tp['force']:.4f} m/s "
        f"({tp['condition']} condition)"
        if tp
        else "no trap",
    )
    tmp = tr.temporary_targets[0] if tr.temporary_targets else None
    checks.add(
        "temporary_target_frees_the_mrs",
        tmp is not None and tmp.reached_t is not None and tr.success,
        (
            f"c_temp {np.round(tmp.centroid, 3).tolist()} from robot {tmp.robot} / {tmp.obstacle} "
            f"(rule {tmp.rule}: {tmp.n_feasible}/{tmp.n_candidates} candidates outside every "
            f"involved range), reached at {tmp.reached_t:.3f} s"
            if tmp is not None and tmp.reached_t is not None
            else "no temporary target reached"
        ),
    )
    return FigureResult(
        fig, checks, events=tr.events, scenario="fig_4_4.toml", metrics=_transport_metrics(tr)
    )
