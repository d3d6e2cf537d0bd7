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

import dataclasses
import math
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from .context import Context
from .registry import Checks, FigureResult, NotBuilt, figure, require

__all__ = ["BASE_RECONFIGURATION", "mission_run", "transport_run"]

#: The chapter-3 reconfiguration whose final formation each transport figure starts from.
BASE_RECONFIGURATION: dict[str, str] = {
    "fig_4_2": "fig_3_8",
    "fig_4_4": "fig_3_11",
    "fig_4_5": "fig_3_12",
}

#: Fraction of the leg's peak |F| below which the resultant counts as "~0" at a trap.
_NEAR_ZERO = 0.05


# -- runs ---------------------------------------------------------------------------------


def transport_run(ctx: Context, key: str) -> Any:
    """The transport run of figure ``key`` (memoised as ``"run:<key>"``).

    The scenario file gives the object (that of the chapter-3 figure), the robot count,
    the failed robots, the obstacles, the waypoints and Table 4.1; the robots' positions
    are the final positions of the chapter-3 reconfiguration
    (:data:`BASE_RECONFIGURATION`), taken from its memoised run.

    Returns
    -------
    mrs_convex.scenario.ScenarioRun
        ``.result`` is the ``TransportResult``; ``.obstacles`` the environment obstacles
        followed by the failed robots.
    """
    scenario = require("mrs_convex.scenario", "run_scenario")
    require("mrs_convex.transport", "transport")
    sc = ctx.load_scenario(key)
    if sc.kind != "transport":
        raise ValueError(f"{key}.toml: expected kind = 'transport', got {sc.kind!r}")
    base = BASE_RECONFIGURATION[key]

    def compute() -> Any:
        try:
            from .figs_ch3 import reconfiguration_run
        except ImportError as exc:  # pragma: no cover - the chapter-3 module is missing
            raise NotBuilt(f"the chapter-3 runs are not available ({exc})") from exc
        rec = reconfiguration_run(ctx, base).result
        if not rec.success:
            raise NotBuilt(f"the {base} reconfiguration did not complete: {rec.failure}")
        n = len(rec.robot_ids)
        same = sc.polygon.k == rec.polygon.k and np.allclose(
            sc.polygon.vertices, rec.polygon.vertices
        )
        if not same or sc.robot_count != n or set(sc.failed) != set(rec.failed):
            raise ValueError(
                f"{key}.toml must use the object, robot count and failed robots of "
                f"{base}.toml (it starts from that run's final formation)"
            )
        if list(rec.robot_ids) != list(range(1, n + 1)):
            raise ValueError(f"{base}: robot rows are not 1..{n}: {rec.robot_ids}")
        q = np.array(rec.final_positions, dtype=float)
        return scenario.run_scenario(dataclasses.replace(sc, robots=q, n_robots=None))

    return ctx.memo(f"run:{key}", compute)


def mission_run(ctx: Context, key: str = "fig_5_1", *, safety: bool | None = None) -> Any:
    """The mission of scenario ``key`` (memoised as ``"run:<key>"``, or ``"run:<key>:safe"``).

    ``safety=True`` reruns the same file with the QP safety layer on.
    """
    scenario = require("mrs_convex.scenario", "run_scenario")
    require("mrs_convex.mission", "run_mission")
    sc = ctx.load_scenario(key)
    if sc.kind != "mission":
        raise ValueError(f"{key}.toml: expected kind = 'mission', got {sc.kind!r}")
    memo_key = f"run:{key}" + (":safe" if safety else "")
    return ctx.memo(memo_key, lambda: scenario.run_scenario(sc, safety=safety))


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


@figure("fig_4_5", scenario="fig_4_5.toml")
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


@figure("fig_4_2", scenario="fig_4_2.toml", group="fig_4_2")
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


@figure("fig_4_3", scenario="fig_4_2.toml", group="fig_4_2")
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
    # At the trap step the leg records the force toward the temporary target it has just
    # switched to (c); the trapped force there (b) is the one the local-minimum condition
    # measured, carried by the event. Both are drawn at t_b (the jump b -> c).
    b = float(lm.detail["force"])
    c = float(mag[kb])
    kg = _near(t, st["esc"][0].t)  # the escape step records the force toward the goal (g)
    kf = kg - 1
    f, g = float(mag[kf]), float(mag[kg])
    tt_plot = np.concatenate([t[: kb + 1], t[kb:]])
    mm_plot = np.concatenate([mag[:kb], [b], mag[kb:]])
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
        (t[kb], c, "c", 8),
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
        f"|F(c)| = {c:.2f} m/s at t = {t[kb]:.3f} s, toward the temporary target",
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
                ("c", t[kb], c),
                ("f", t[kf], f),
                ("g", t[kg], g),
            )
        }
    }
    return FigureResult(fig, checks, events=tr.events, scenario="fig_4_2.toml", metrics=metrics)
