"""``fig_5_1_onthemove``: the Fig. 5.1 mission reconfigured on the move vs paused.

Beyond the thesis (Sec. 6.2, "reconfiguration ... without mission suspension"; issue 16).
Every run here has the package's dynamic motion model and the QP safety layer on (as
``fig_5_1_physics``'s dynamics-aware leg), and each mission runs twice through the package
(:func:`paper_repro.runs.mode_run`): ``reconfigure = "pause"`` (the thesis's sequence: a
fault brakes the object to rest, the survivors reposition one by one under it, the leg
resumes) and ``reconfigure = "on_the_move"`` (:mod:`mrs_convex.onthemove`: the failed
robots lower at once and the survivors take their new spots while the object keeps
moving).

Two missions:

* **Fig. 5.1 as the thesis has it** (``scenarios/fig_5_1_safety.toml``: robots 1, 4, 5,
  6, 7, 8 fail at II). The object arrives at II at rest, and the survivors 2, 3, 9, 10 all
  stand in the object's lower half: their support hull misses the centroid, so only the
  failed robots' support keeps the object balanced while they reposition. On the move the
  failed robots lower at once; it falls back to the pause (event ``pause_fallback``) and
  both runs are the same mission. The transport is rigid, so the survivors stand where
  they stood at II relative to the object all along I -> II: the same faults at any time
  mid-leg fall back the same way. The figure says so and checks it.
* **The variant** (``scenarios/fig_5_1_onthemove.toml``): the same object, robots,
  obstacles, waypoints and parameters; six robots still fail at once, but mid-leg (t =
  1.5 s on I -> II) and robot 3 fails instead of robot 7, so that the survivors 2, 7, 9,
  10 hold the object's ZMP disc and the transition can run. This is the comparison.

Checks: both modes reach III in both missions; every margin of every run is non-negative
(clearance from obstacles, failed robots and each other against the distance the safety
layer keeps, boundary, balance; on the move also each transition's friction, ZMP and
drive reserves); the Fig. 5.1 survivors' hull misses c_o and its on-the-move run falls
back to the pause run (or, should it ever run a transition, is faster than the pause); in
the variant every fault runs a transition, the object's speed stays above ``STOPPED``
from the fault to the end of the transition (except within ``goal_tol`` of the waypoint,
where the leg brings it to rest), and the mission takes less time on the move
than paused.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from . import draw
from .context import Context
from .registry import Checks, FigureResult, figure, require
from .runs import mode_run

#: The Fig. 5.1 mission (safety on) and its on-the-move variant (scenario file stems).
LITERAL = "fig_5_1_safety"
VARIANT = "fig_5_1_onthemove"

#: Below this speed the object counts as stopped (m/s): a 2 ms step moves it < 2 um.
STOPPED = 1e-3

#: Margins may dip below 0 by this much (numerical noise of the QP and the monitors).
MARGIN_TOL = 1e-9

_PAUSE = "#6d6d6d"
_MOVE = "#1565c0"
_TRANSITION = "#ef6c00"
_FAULT = "#c62828"


# -- reading a mission ---------------------------------------------------------------------


def _speed(mission: Any) -> tuple[np.ndarray, np.ndarray]:
    """(t, |v|) of the object over the mission, from its centroid, stage by stage.

    Transport legs and transitions log the centroid per step: the speed of step k is
    |c_{k+1} - c_k| / (t_{k+1} - t_k), given at both ends of the step (so a step's speed
    is drawn flat over it). A reconfiguration (the pause) holds the object still: speed 0
    from its start to its end.
    """
    ts: list[np.ndarray] = []
    vs: list[np.ndarray] = []
    for s in mission.stages:
        res = s.result
        if s.kind in ("transport", "transition"):
            t = np.asarray(res.t, dtype=float)
            c = np.asarray(res.centroid, dtype=float)
            if t.size < 2:
                continue
            dt = np.diff(t)
            ok = dt > 0
            v = np.linalg.norm(np.diff(c, axis=0), axis=1)[ok] / dt[ok]
            t0, t1 = t[:-1][ok], t[1:][ok]
            ts.append(np.column_stack((t0, t1)).ravel())
            vs.append(np.repeat(v, 2))
        elif s.kind == "reconfiguration":
            ts.append(np.array([s.t0, s.t1], dtype=float))
            vs.append(np.zeros(2))
    if not ts:
        return np.zeros(0), np.zeros(0)
    t = np.concatenate(ts)
    v = np.concatenate(vs)
    order = np.argsort(t, kind="stable")
    return t[order], v[order]


def _transitions(mission: Any) -> list[Any]:
    return [s for s in mission.stages if s.kind == "transition"]


def _fault_times(mission: Any) -> list[float]:
    return sorted({round(float(e.t), 9) for e in mission.events if e.kind == "fault"})


def _fallbacks(mission: Any) -> list[Any]:
    return [e for e in mission.events if e.kind == "pause_fallback"]


def _min_speed_off_goal(tr: Any) -> tuple[float, float]:
    """The smallest speed of the object in transition ``tr`` away from its waypoints.

    The speed of step k is |c_{k+1} - c_k| / dt; steps that start within the motion's
    ``goal_tol`` of a waypoint of the transition (where it brings the object to rest, as a
    leg does, before it goes on to the next one) are left out. Returns (that speed in
    m/s, or inf if no step is left, and ``goal_tol`` in m).
    """
    t = np.asarray(tr.t, dtype=float)
    c = np.asarray(tr.centroid, dtype=float)
    tol = float(tr.params["motion"]["goal_tol"])
    if t.size < 2:
        return math.inf, tol
    v = np.linalg.norm(np.diff(c, axis=0), axis=1) / np.diff(t)
    gap = np.linalg.norm(c[:-1, None, :] - tr.goals[None, :, :], axis=2).min(axis=1)
    away = gap > tol
    return (float(v[away].min()) if away.any() else math.inf), tol


def _margins(run: Any) -> dict[str, float]:
    """The mission's smallest margins (>= 0 is safe), m or fractions.

    ``clearance``: the closest centre distance to an obstacle, a failed robot or (on the
    move) another survivor minus the distance the safety layer keeps; ``boundary`` /
    ``balance``: the mission's own minima (:class:`~mrs_convex.mission.MissionResult`);
    per transition also the friction, ZMP and drive reserves
    (``TransitionResult.margin_arrays``, the designed limits eta mu g phi, the ZMP disc and
    the drive polygon).
    """
    m = run.result
    sc = run.scenario
    keep = float(sc.safety.clearance or sc.transport.rho_c)
    out = {
        "clearance": float(m.min_clearance) - keep,
        "boundary": float(m.min_boundary_margin),
        "balance": float(m.min_balance_margin),
    }
    for s in _transitions(m):
        for name, arr in s.result.margin_arrays().items():
            a = np.asarray(arr, dtype=float)
            a = a[np.isfinite(a)]
            if a.size and name not in ("clearance", "robot_clearance", "boundary", "balance"):
                out[name] = min(out.get(name, math.inf), float(a.min()))
    return out


# -- drawing -------------------------------------------------------------------------------


def _paths(ax: Any, run: Any, color: str, title: str) -> None:
    """The mission from above: obstacles, c_o's path, the robots' paths, failed robots."""
    m = run.result
    sc = run.scenario
    r = float(sc.formation.r)
    env = [o for o in m.obstacles if o.failed_robot is None]
    draw.draw_obstacles(
        ax,
        np.array([o.position for o in env]).reshape(-1, 2),
        [o.label for o in env],
        radius=r,
        rho_c=float(sc.transport.rho_c),
    )
    ax.add_patch(Polygon(m.polygon.vertices, closed=True, fill=False, ec="0.45", lw=1.0, ls="--"))
    ax.add_patch(Polygon(m.final_polygon.vertices, closed=True, fill=False, ec="0.25", lw=1.3))
    first_c = first_t = first_p = True
    here = np.asarray(m.polygon.centroid, dtype=float)
    for s in m.stages:
        res = s.result
        if s.kind in ("transport", "transition"):
            c = np.asarray(res.centroid, dtype=float)
            q = np.asarray(res.robots, dtype=float)
            for i in range(q.shape[1]):
                ax.plot(q[:, i, 0], q[:, i, 1], "-", lw=0.6, color=color, alpha=0.45)
            moving = s.kind == "transition"
            lab = None
            if moving and first_t:
                lab, first_t = "$c_o$ during a transition (on the move)", False
            elif not moving and first_c:
                lab, first_c = "path of $c_o$", False
            ax.plot(
                c[:, 0],
                c[:, 1],
                "-",
                lw=3.0 if moving else 1.8,
                color=_TRANSITION if moving else color,
                label=lab,
                zorder=4,
            )
            here = c[-1]
        elif s.kind == "reconfiguration":
            for mv in res.moves.values() if isinstance(res.moves, dict) else res.moves:
                p = np.asarray(mv.path, dtype=float)
                ax.plot(p[:, 0], p[:, 1], "-", lw=1.1, color=_FAULT, alpha=0.8)
            ax.plot(*here, "o", ms=9, mfc="none", mec=_FAULT, mew=2.0, zorder=6,
                    label="object at rest: survivors reposition" if first_p else None)  # fmt: skip
            first_p = False
    draw.draw_robots(ax, m.initial_positions, list(m.robot_ids), radius=r, fontsize=5, label=None)
    failed = [o for o in m.failed_obstacles]
    if failed:
        xy = np.array([o.position for o in failed])
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            "kx",
            ms=7,
            mew=2.0,
            zorder=6,
            label="failed robot (where it failed)",
        )
        for o in failed:
            ax.annotate(str(o.failed_robot), o.position + np.array([0.15, 0.12]), fontsize=7)
    draw.draw_robots(
        ax, m.final_positions, list(m.survivors), radius=r, fontsize=5, label="survivor (end)"
    )
    for w in m.waypoints:
        ax.plot(*w.position, "k+", ms=11, mew=1.6, zorder=7)
        ax.annotate(w.label, w.position + np.array([0.3, -0.5]), fontsize=11, weight="bold")
    draw.finish_axes(ax, title)
    ax.legend(loc="lower right", fontsize=7, framealpha=0.9)


def _speed_panel(ax: Any, runs: dict[str, Any], title: str, legend: str = "upper left") -> None:
    """The object's speed over the mission, both modes; faults and transitions marked."""
    for mode, color, ls, name in (
        ("pause", _PAUSE, "-", "pause"),
        ("on_the_move", _MOVE, "-", "on the move"),
    ):
        m = runs[mode].result
        t, v = _speed(m)
        ax.plot(t, v, ls, lw=1.4 if mode == "pause" else 1.1, color=color,
                label=f"{name}: III at t = {m.t_end:.2f} s")  # fmt: skip
    pause = [(s.t0, s.t1) for s in runs["pause"].result.stages if s.kind == "reconfiguration"]
    for k, (a, b) in enumerate(pause):
        lab = "pause: object still, survivors reposition" if k == 0 else None
        ax.axvspan(a, b, fc="none", ec=_PAUSE, hatch="///", lw=0.0, alpha=0.5, label=lab)
    mm = runs["on_the_move"].result
    tm, vm = _speed(mm)
    for k, s in enumerate(_transitions(mm)):
        ax.axvspan(s.t0, s.t1, color=_TRANSITION, alpha=0.22, lw=0,
                   label="on the move: transition" if k == 0 else None)  # fmt: skip
        sel = np.flatnonzero((tm >= s.t0 - 1e-9) & (tm <= s.t1 + 1e-9))
        if sel.size:
            j = sel[np.argmin(vm[sel])]
            ax.plot(tm[j], vm[j], "v", ms=7, color=_TRANSITION, mec="k", zorder=5)
            ax.annotate(f"slowest in the transition:\n{vm[j]:.3f} m/s at t = {tm[j]:.2f} s",
                        (tm[j], vm[j]), xytext=(6, 28), textcoords="offset points", fontsize=7,
                        arrowprops={"arrowstyle": "-", "lw": 0.6},
                        bbox={"fc": "white", "ec": "none", "alpha": 0.8})  # fmt: skip
    for k, tf in enumerate(_fault_times(mm)):  # the fault's time (the pause logs it at rest)
        ax.axvline(tf, color=_FAULT, lw=1.0, ls="--", label="fault" if k == 0 else None)
    ax.set_xlabel("mission time t (s)")
    ax.set_ylabel("object speed $|v|$ (m/s)")
    ax.set_ylim(bottom=0.0)
    ax.set_xlim(left=0.0)
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)
    ax.legend(loc=legend, fontsize=7, framealpha=0.9)


def _time_panel(ax: Any, runs: dict[str, dict[str, Any]]) -> None:
    """Mission time of each run (bars), with the on-the-move / pause ratio."""
    labels, times, colors = [], [], []
    for name, pair in runs.items():
        for mode, color in (("pause", _PAUSE), ("on_the_move", _MOVE)):
            m = pair[mode].result
            fell_back = mode == "on_the_move" and not _transitions(m)
            labels.append(
                f"{name}\n{'pause' if mode == 'pause' else 'on the move'}"
                + ("\n(fell back)" if fell_back else "")
            )
            times.append(float(m.t_end))
            colors.append(color)
    y = np.arange(len(times))[::-1]
    ax.barh(y, times, color=colors, alpha=0.85)
    for yy, tt in zip(y, times, strict=True):
        ax.annotate(f"{tt:.2f} s", (tt, yy), xytext=(4, 0), textcoords="offset points",
                    va="center", fontsize=8)  # fmt: skip
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("mission time to III (s)")
    ax.set_xlim(0, max(times) * 1.25)
    ax.grid(True, axis="x", alpha=0.3)
    lines = []
    for name, pair in runs.items():
        tp, tm = float(pair["pause"].result.t_end), float(pair["on_the_move"].result.t_end)
        lines.append(f"{name}: on the move / pause = {tm / tp:.2f}")
    ax.set_title("mission time\n" + "\n".join(lines), fontsize=9)


# -- the figure ----------------------------------------------------------------------------


def _same_but_faults(a: Any, b: Any) -> bool:
    """The two scenarios are the same mission except name, description, faults, mode."""
    da, db = a.to_dict(), b.to_dict()
    for d in (da, db):
        for k in ("name", "description", "faults"):
            d.pop(k, None)
        if isinstance(d.get("mission"), dict):
            d["mission"].pop("reconfigure", None)
            if not d["mission"]:
                d.pop("mission")
    return da == db


@figure(
    "fig_5_1_onthemove", scenario="fig_5_1_onthemove.toml", group="fig_5_1_onthemove", cost=40.0
)
def fig_5_1_onthemove(ctx: Context) -> FigureResult:
    """The Fig. 5.1 mission reconfigured on the move vs paused (dynamics and safety on)."""
    require("mrs_convex.onthemove", "transition")
    geometry = require("mrs_convex.geometry", "hull_margin")
    runs = {
        name: {mode: mode_run(ctx, key, mode) for mode in ("pause", "on_the_move")}
        for name, key in (("Fig. 5.1", LITERAL), ("variant", VARIANT))
    }
    lit, var = runs["Fig. 5.1"], runs["variant"]
    lp, lm = lit["pause"].result, lit["on_the_move"].result
    vp, vm = var["pause"].result, var["on_the_move"].result
    lit_fb, var_fb = _fallbacks(lm), _fallbacks(vm)
    lit_tr, var_tr = _transitions(lm), _transitions(vm)

    fig = Figure(figsize=(17.0, 11.5), layout="constrained")
    grid = fig.add_gridspec(2, 3, height_ratios=[1.45, 1.0], width_ratios=[1.0, 1.0, 0.8])
    ax_p = fig.add_subplot(grid[0, 0])
    ax_m = fig.add_subplot(grid[0, 1])
    ax_t = fig.add_subplot(grid[0, 2])
    ax_sv = fig.add_subplot(grid[1, 0:2])
    ax_sl = fig.add_subplot(grid[1, 2])
    v_faults = ", ".join(
        f"robots {list(f.robots)} at t = {float(f.at_time):g} s"
        if f.at_time is not None
        else f"robots {list(f.robots)} at waypoint {f.at_waypoint}"
        for f in var["pause"].scenario.faults
    )
    _paths(ax_p, var["pause"], _PAUSE, f"variant, pause: III at t = {vp.t_end:.2f} s")
    _paths(
        ax_m,
        var["on_the_move"],
        _MOVE,
        f"variant, on the move: III at t = {vm.t_end:.2f} s "
        f"({len(var_tr)} transition(s), {len(var_fb)} fallback(s))",
    )
    _speed_panel(ax_sv, var, f"variant ({v_faults}): the object's speed")
    note = "Fig. 5.1 as in the thesis (six faults at II)"
    if lit_fb and not lit_tr:
        note += (
            ":\non the move falls back to the pause at II (pause_fallback):\n"
            + _wrap(str(lit_fb[0].detail.get("reason", "")), 60)
            + "\nso both runs are the same mission (curves coincide)"
        )
    _speed_panel(ax_sl, lit, note, legend="upper right")
    _time_panel(ax_t, runs)
    six_l = {k for f in lit["pause"].scenario.faults for k in f.robots}
    six_v = {k for f in var["pause"].scenario.faults for k in f.robots}
    swap = ", ".join(
        f"robot {a} instead of {b}"
        for a, b in zip(sorted(six_v - six_l), sorted(six_l - six_v), strict=False)
    )
    fig.suptitle(
        "Fig. 5.1 mission: reconfiguration on the move vs the thesis's pause (dynamics and QP "
        f"safety layer on). Top, bottom left: the variant {VARIANT}.toml (the same object, "
        f"robots, obstacles and waypoints;\n{v_faults}: {swap}). "
        "Bottom right: Fig. 5.1 as the thesis has it (six faults at II)"
        + (
            ": on the move falls back to the pause there (the survivors alone cannot balance "
            "the object)"
            if lit_fb and not lit_tr
            else ""
        ),
        fontsize=11,
    )

    checks = Checks()
    sc_l, sc_v = lit["pause"].scenario, var["pause"].scenario
    six_v = [set(f.robots) for f in sc_v.faults]
    checks.add(
        "variant_is_fig_5_1_with_six_faults_at_once_mid_leg",
        _same_but_faults(sc_l, sc_v)
        and len(six_v) == 1
        and len(six_v[0]) == len(six_l) == 6
        and len(six_v[0] & six_l) == 5
        and sc_v.faults[0].at_time is not None,
        f"{VARIANT}.toml = {LITERAL}.toml except the faults: {v_faults} (thesis: robots "
        f"{sorted(six_l)} at II)",
    )
    # why Fig. 5.1 cannot go on the move: its survivors' hull (rigid on I -> II) misses c_o
    surv = list(lp.survivors)
    q0 = np.asarray(lp.initial_positions, dtype=float)
    rows = [list(lp.robot_ids).index(k) for k in surv]
    depth = float(geometry.hull_margin(lp.polygon.centroid, q0[rows]))
    checks.add(
        "fig_5_1_survivors_alone_do_not_hold_the_centroid",
        depth < 0.0,
        f"depth of c_o in the hull of robots {surv} (rigid on I -> II): {depth:.3f} m",
    )
    for name, pair in runs.items():
        for mode, run in pair.items():
            m = run.result
            tag = f"{'fig_5_1' if name == 'Fig. 5.1' else 'variant'}_{mode}"
            want = sorted(set(m.robot_ids) - {k for f in run.scenario.faults for k in f.robots})
            checks.add(
                f"{tag}_reaches_III",
                m.success and sorted(m.survivors) == want,
                f"success {m.success} ({m.failure}); t_end {m.t_end:.2f} s; survivors "
                f"{list(m.survivors)}",
            )
            mg = _margins(run)
            worst = min(mg, key=lambda k: mg[k])
            checks.add(
                f"{tag}_every_margin_nonnegative",
                all(val >= -MARGIN_TOL for val in mg.values()),
                ", ".join(f"{k} {v:.4g}" for k, v in mg.items()) + f" (smallest: {worst})",
            )
    # Fig. 5.1 as the thesis has it: on the move falls back (then it is the pause) or runs
    if lit_tr:
        checks.add(
            "fig_5_1_on_the_move_faster_than_pause",
            lm.t_end < lp.t_end,
            f"ran {len(lit_tr)} transition(s): {lm.t_end:.2f} s vs pause {lp.t_end:.2f} s",
        )
    else:
        same = [s.kind for s in lm.stages] == [s.kind for s in lp.stages] and math.isclose(
            lm.t_end, lp.t_end, abs_tol=1e-6
        )
        checks.add(
            "fig_5_1_on_the_move_falls_back_to_the_pause_run",
            bool(lit_fb) and same,
            f"{len(lit_fb)} pause_fallback event(s) "
            f"({lit_fb[0].detail.get('reason') if lit_fb else '-'}); "
            f"stages {[s.kind for s in lm.stages]}, t_end {lm.t_end:.2f} s = pause "
            f"{lp.t_end:.2f} s",
        )
    # the variant: the transitions run, the object never stops, on the move is faster
    n_faults = len(sc_v.faults)
    checks.add(
        "variant_on_the_move_runs_a_transition_at_every_fault",
        len(var_tr) == n_faults and not var_fb,
        f"{len(var_tr)} transition(s) for {n_faults} fault(s), {len(var_fb)} fallback(s)"
        + (f": {var_fb[0].detail.get('reason')}" if var_fb else ""),
    )
    lows = [(s.t0, s.t1, *_min_speed_off_goal(s.result)) for s in var_tr]
    checks.add(
        "variant_object_never_stops_from_a_fault_to_the_end_of_its_transition",
        bool(lows) and all(lo > STOPPED for _, _, lo, _ in lows),
        "; ".join(
            f"{a:.2f}-{b:.2f} s: min |v| {lo:.3f} m/s farther than {tol} m from the waypoint"
            for a, b, lo, tol in lows
        )
        or "no transition",
    )
    checks.add(
        "variant_on_the_move_faster_than_pause",
        bool(var_tr) and vm.t_end < vp.t_end,
        f"{vm.t_end:.2f} s on the move vs {vp.t_end:.2f} s paused ({vm.t_end / vp.t_end:.2f}x)",
    )
    metrics = {
        name: {
            mode: {
                "t_end": float(run.result.t_end),
                "success": bool(run.result.success),
                "transitions": [
                    [float(s.t0), float(s.t1), list(s.result.failed)]
                    for s in _transitions(run.result)
                ],
                "pause_fallbacks": [
                    [float(e.t), str(e.detail.get("reason"))] for e in _fallbacks(run.result)
                ],
                "margins": _margins(run),
            }
            for mode, run in pair.items()
        }
        for name, pair in runs.items()
    }
    metrics["variant"]["on_the_move"]["min_speed_in_transitions"] = [lo for *_, lo in lows]
    return FigureResult(
        fig, checks, events=list(vm.events), scenario="fig_5_1_onthemove.toml", metrics=metrics
    )


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))
