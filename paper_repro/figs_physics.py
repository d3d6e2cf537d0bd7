"""``fig_5_1_physics``: the first leg of Fig. 5.1 replayed in MuJoCo, both timings.

Beyond the thesis (its figures stay as it has them). The leg I -> II of the Fig. 5.1
mission (``scenarios/fig_5_1.toml``, :func:`paper_repro.runs.first_leg_run`) runs twice
through the package:

* **thesis timing** -- the thesis's kinematic model and IAPF exactly as in Fig. 5.1
  (safety off): every command applied at once, 0 -> 10 m/s in one 2 ms step;
* **dynamics-aware timing** -- the package's dynamic model (``DynamicsParams()``:
  velocity state, |a| <= eta mu g, ZMP inside the support hull, drive limit) with the QP
  safety layer on, as in ``fig_5_1_safety``. (With the safety layer off, as in Fig. 5.1,
  the acceleration-limited team cannot stop for the IAPF's repulsion in time and robot 6
  enters obstacle A's collision range at t = 1.07 s, so the leg does not reach II; the
  safety layer's braking-aware barriers are what makes bounded acceleration safe.)

Each leg is replayed in MuJoCo (:func:`mrs_convex.physics.replay`, the package's slab
model: 20 kg, centre of mass 0.15 m above the robot tops, mu = 0.5, the same
``DynamicsParams`` the dynamic model limits the motion with). The checks: the thesis
timing slips over 1 cm within its first steps and the slab falls before II; the
dynamics-aware leg reaches II and holds (slip < 1 cm, tilt < 0.5 deg, no fall, no
support lost) with its acceleration within eta mu g.

Needs MuJoCo: without it the figure is *not built*, naming
``pip install "mrs_convex[physics]"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from . import draw
from .context import Context
from .registry import Checks, FigureResult, NotBuilt, figure, require
from .runs import first_leg_run

#: The figure's thresholds are the replay's (ReplayThresholds): slip 1 cm, tilt 0.5 deg.
_FIRST_STEPS = 5  # "within its first steps": the first slip over 1 cm by step 5 (10 ms)

#: Accelerations below this are drawn as none (a constant velocity, to rounding), m/s^2.
_A_FLOOR = 1e-2

_THESIS = "#c62828"
_DYNAMIC = "#1565c0"


def _leg(run: Any) -> Any:
    """The first transport stage of a mission run (``TransportResult``), or ``None``."""
    return next((s.result for s in run.result.stages if s.kind == "transport"), None)


def _acceleration(tr: Any) -> tuple[np.ndarray, np.ndarray]:
    """(times, |a|) of the robots' common motion, from rest: a_k = (v_k - v_{k-1}) / dt_k.

    v_k is the mean robot displacement of step k over its length (the velocity the
    kinematic model applies over the step), v_{-1} = 0 (the team starts at rest); a_k is
    given at the end of step k.
    """
    q = np.asarray(tr.robots, dtype=float).mean(axis=1)
    t = np.asarray(tr.t, dtype=float)
    dts = np.diff(t)
    v = np.vstack((np.zeros((1, 2)), np.diff(q, axis=0) / dts[:, None]))
    a = np.diff(v, axis=0) / dts[:, None]
    return t[1:], np.linalg.norm(a, axis=1)


def _top_view(ax: Any, run: Any, tr: Any, rep: Any, k: int, color: str, title: str) -> None:
    """The leg from above: obstacles, the formation's and the slab's c_o, both at sample k."""
    sc = run.scenario
    obstacles = [o for o in run.obstacles if not o.label.startswith("robot")]
    draw.draw_obstacles(
        ax,
        np.array([o.position for o in obstacles]),
        [o.label for o in obstacles],
        radius=float(sc.formation.r),
        rho_c=float(sc.transport.rho_c),
    )
    for w in sc.waypoints[:2]:
        ax.plot(*w.position, "k+", ms=10, mew=1.5, zorder=7)
        ax.annotate(
            w.label, np.asarray(w.position) + np.array([0.25, -0.45]), fontsize=10, weight="bold"
        )
    rec = rep.record
    ran = rep.ran
    ax.plot(*rec.carried.T, "--", color="0.35", lw=1.2, label="formation's $c_o$ (rigid model)")
    ax.plot(*rep.position[ran, :2].T, "-", color=color, lw=1.8, label="slab's $c_o$ in MuJoCo")
    form = rec.polygon_at(k).vertices
    ax.add_patch(
        Polygon(
            form,
            closed=True,
            fill=False,
            ec="0.2",
            ls="--",
            lw=1.4,
            zorder=3,
            label="formation's object (where it should be)",
        )
    )
    slab = rep.slab_polygon(k)
    ax.add_patch(
        Polygon(
            slab,
            closed=True,
            fc=color,
            ec=color,
            alpha=0.25,
            lw=1.4,
            zorder=3,
            label="slab in MuJoCo",
        )
    )
    q = rec.robots[k]
    draw.draw_robots(ax, q, list(rec.robot_ids), radius=rec.r, fontsize=6, label="robot")
    draw.finish_axes(ax, title)
    ax.legend(loc="upper left", fontsize=7, framealpha=0.9)


def _extent(run: Any, reps: tuple[Any, ...], ks: tuple[int, ...]) -> tuple[float, ...]:
    """Common x/y limits of the top views: both waypoints, both paths, every polygon drawn."""
    pts = [np.array([w.position for w in run.scenario.waypoints[:2]])]
    for rep, k in zip(reps, ks, strict=True):
        pts += [rep.record.carried, rep.position[rep.ran, :2], rep.slab_polygon(k)]
        pts += [rep.record.polygon.vertices, rep.record.polygon_at(k).vertices]
    p = np.vstack(pts)
    lo, hi = p.min(axis=0) - 0.6, p.max(axis=0) + 0.6
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def _not_ran(x: np.ndarray, ran: np.ndarray) -> np.ndarray:
    y = np.array(x, dtype=float)
    y[~ran] = np.nan
    return y


@figure("fig_5_1_physics", scenario="fig_5_1.toml", group="fig_5_1_physics", cost=15.0)
def fig_5_1_physics(ctx: Context) -> FigureResult:
    """The first leg of Fig. 5.1 in MuJoCo: thesis timing vs dynamics-aware timing."""
    physics = require("mrs_convex.physics", "replay", "require_mujoco")
    exceptions = require("mrs_convex.exceptions", "DependencyError")
    params = require("mrs_convex.params", "DynamicsParams")
    try:
        physics.require_mujoco()
    except exceptions.DependencyError as exc:
        raise NotBuilt(f"{exc}") from exc
    thesis = first_leg_run(ctx, "fig_5_1", dynamics=False)
    dynamic = first_leg_run(ctx, "fig_5_1", dynamics=True, safety=True)
    tr_k, tr_d = _leg(thesis), _leg(dynamic)
    if tr_k is None or tr_d is None:
        raise NotBuilt("a first leg has no transport stage (the mission stopped at I)")
    dyn = params.DynamicsParams()
    rep_k = ctx.memo("replay:fig_5_1_physics:thesis", lambda: physics.replay(tr_k, dynamics=dyn))
    rep_d = ctx.memo("replay:fig_5_1_physics:dynamic", lambda: physics.replay(tr_d, dynamics=dyn))
    th = rep_k.thresholds
    t0 = float(tr_k.t[0])
    dt = float(np.min(np.diff(tr_k.t)))
    sk, sd = rep_k.stages[0], rep_d.stages[0]
    k_last = int(np.flatnonzero(rep_k.ran)[-1])
    d_last = int(np.flatnonzero(rep_d.ran)[-1])
    mu_g = dyn.mu * 9.81
    limit = dyn.eta * mu_g
    ta_k, a_k = _acceleration(tr_k)
    ta_d, a_d = _acceleration(tr_d)

    fig = Figure(figsize=(15.0, 10.0), layout="constrained")
    grid = fig.add_gridspec(2, 3, height_ratios=[1.35, 1.0])
    ax_k = fig.add_subplot(grid[0, 0])
    ax_d = fig.add_subplot(grid[0, 1])
    box = _extent(thesis, (rep_k, rep_d), (k_last, d_last))
    for ax in (ax_k, ax_d):
        ax.set_xlim(box[0], box[1])
        ax.set_ylim(box[2], box[3])
    ax_tab = fig.add_subplot(grid[0, 2])
    ax_a = fig.add_subplot(grid[1, 0])
    ax_s = fig.add_subplot(grid[1, 1], sharex=ax_a)
    ax_t = fig.add_subplot(grid[1, 2], sharex=ax_a)
    fall_txt = f"falls at t = {rep_k.fell_at:.3f} s" if rep_k.fell_at is not None else "no fall"
    _top_view(
        ax_k,
        thesis,
        tr_k,
        rep_k,
        k_last,
        _THESIS,
        f"thesis timing (kinematic, safety off): {fall_txt}\n"
        f"slab and formation at t = {rep_k.t[k_last]:.3f} s",
    )
    _top_view(
        ax_d,
        dynamic,
        tr_d,
        rep_d,
        d_last,
        _DYNAMIC,
        f"dynamics-aware timing (safety on): reaches II at t = {rep_d.t[d_last]:.2f} s\n"
        f"slab {rep_d.slip[d_last] * 1e3:.2f} mm from where the formation carries it",
    )
    # time series (time since the leg's start, log axes: both the first step and the end)
    for ax, color, tt, a in ((ax_a, _THESIS, ta_k, a_k), (ax_a, _DYNAMIC, ta_d, a_d)):
        ok = a > _A_FLOOR  # constant-velocity steps (|a| ~ 1e-10, rounding) left out
        ax.plot(tt[ok] - t0, a[ok], ".", ms=2, color=color)
    ax_a.axhline(mu_g, color="k", lw=1.0, ls="--", label=rf"$\mu g$ = {mu_g:.2f} m/s$^2$")
    ax_a.axhline(limit, color="0.4", lw=1.0, ls=":", label=rf"$\eta\mu g$ = {limit:.2f} m/s$^2$")
    ax_a.set_yscale("log")
    ax_a.set_ylim(_A_FLOOR, max(float(a_k.max()), limit) * 3)
    ax_a.set_ylabel("formation's acceleration |a| (m/s$^2$)")
    ax_a.set_title("commanded motion: acceleration of the formation", fontsize=10)
    for ax, key, thr, unit, scale in (
        (ax_s, "slip", th.slip, "m", 1.0),
        (ax_t, "tilt", th.tilt, "deg", 1.0),
    ):
        for rep, color, name in (
            (rep_k, _THESIS, "thesis timing"),
            (rep_d, _DYNAMIC, "dynamics-aware"),
        ):
            y = _not_ran(getattr(rep, key), rep.ran) * scale
            t = rep.t - float(rep.t[0])
            pos = np.isfinite(y) & (y > 0)
            ax.plot(t[pos], y[pos], "-", lw=1.2, color=color, label=name)
            if rep.fell_at is not None:
                ax.axvline(rep.fell_at - float(rep.t[0]), color=color, lw=0.8, ls="-.")
        ax.axhline(thr, color="k", lw=1.0, ls="--", label=f"threshold {thr:g} {unit}")
        ax.set_yscale("log")
    ax_s.set_ylabel("slip: slab's $c_o$ - formation's $c_o$ (m)")
    ax_s.set_title("slip of the slab against the formation", fontsize=10)
    ax_t.set_ylabel("tilt of the slab (deg)")
    ax_t.set_title("tilt of the slab (dash-dot: the slab falls)", fontsize=10)
    for ax in (ax_a, ax_s, ax_t):
        ax.set_xscale("log")
        ax.set_xlim(dt * 0.8, max(float(tr_d.t[-1] - tr_d.t[0]), float(tr_k.t[-1] - t0)) * 1.2)
        ax.set_xlabel("time since leaving I (s, log)")
        ax.grid(True, which="both", alpha=0.25)
    ax_a.plot([], [], ".", color=_THESIS, label="thesis timing")
    ax_a.plot([], [], ".", color=_DYNAMIC, label="dynamics-aware")
    for ax in (ax_a, ax_s, ax_t):
        ax.legend(loc="best", fontsize=7, framealpha=0.9)

    checks = Checks()
    same_start = np.allclose(tr_k.robots[0], tr_d.robots[0]) and np.allclose(
        tr_k.polygon0.vertices, tr_d.polygon0.vertices
    )
    checks.add(
        "same_leg_same_start_both_timings",
        same_start
        and np.allclose(tr_k.real_goal, tr_d.real_goal)
        and [o.label for o in thesis.obstacles] == [o.label for o in dynamic.obstacles],
        f"both from the formation solved at I to II = {np.round(tr_d.real_goal, 3).tolist()}",
    )
    checks.add(
        "thesis_timing_slips_over_1cm_in_its_first_steps",
        sk.t_slip is not None and sk.t_slip - t0 <= _FIRST_STEPS * dt + 1e-9,
        f"first slip > {th.slip * 1e3:g} mm at t = {sk.t_slip} s (step "
        f"{round(((sk.t_slip or math.nan) - t0) / dt)}); max |a| {a_k.max():.0f} m/s^2",
    )
    checks.add(
        "thesis_timing_slab_falls_before_II",
        rep_k.fell_at is not None and rep_k.fell_at < float(tr_k.t[-1]),
        f"fell at t = {rep_k.fell_at or math.nan:.3f} s of a {tr_k.t[-1] - t0:.2f} s leg; slip "
        f"{sk.max_slip:.2f} m, tilt {sk.max_tilt:.1f} deg; supports lost {list(sk.lost_robots)}",
    )
    checks.add(
        "dynamic_leg_reaches_II",
        bool(tr_d.success),
        f"success {tr_d.success} ({tr_d.failure}); {tr_d.t[-1] - tr_d.t[0]:.2f} s",
    )
    checks.add(
        "dynamic_acceleration_within_eta_mu_g",
        float(a_d.max()) <= limit * (1 + 1e-6),
        f"max |a| {a_d.max():.3f} m/s^2 <= eta mu g = {limit:.3f} (thesis timing: "
        f"{a_k.max():.0f} m/s^2)",
    )
    checks.add(
        "dynamic_slip_below_1cm",
        sd.ran and sd.max_slip < th.slip,
        f"max slip {sd.max_slip * 1e3:.3f} mm",
    )
    checks.add(
        "dynamic_tilt_below_0_5deg",
        sd.ran and sd.max_tilt < th.tilt,
        f"max tilt {sd.max_tilt:.4f} deg",
    )
    gap_d = rep_d.gap[d_last]
    checks.add(
        "dynamic_no_fall_no_support_lost_slab_ends_on_the_formation",
        sd.ran
        and not sd.fell
        and not sd.lost_robots
        and d_last == len(rep_d.t) - 1
        and bool(np.all(gap_d <= th.contact_tol)),
        f"replayed to the end; supports lost {list(sd.lost_robots)}; final slab c_o "
        f"{rep_d.slip[d_last] * 1e3:.3f} mm from the formation's, largest support gap "
        f"{gap_d.max() * 1e3:.3f} mm",
    )
    rows = [
        ("", "thesis timing", "dynamics-aware"),
        ("motion model", "kinematic", "dynamic"),
        ("safety layer", "off", "on"),
        ("leg time (s)", f"{tr_k.t[-1] - t0:.2f}", f"{tr_d.t[-1] - tr_d.t[0]:.2f}"),
        ("max |a| (m/s²)", f"{a_k.max():.0f}", f"{a_d.max():.2f}"),
        ("max speed (m/s)", f"{np.max(tr_k.speed):.2f}", f"{np.max(tr_d.speed):.2f}"),
        (
            "first slip > 1 cm",
            f"{sk.t_slip:.3f} s" if sk.t_slip is not None else "never",
            f"{sd.t_slip:.3f} s" if sd.t_slip is not None else "never",
        ),
        ("max slip", f"{sk.max_slip:.2f} m", f"{sd.max_slip * 1e3:.3f} mm"),
        ("max tilt (deg)", f"{sk.max_tilt:.2f}", f"{sd.max_tilt:.4f}"),
        ("supports lost", str(len(sk.lost_robots)), str(len(sd.lost_robots))),
        ("fell", fall_txt, "no" if not sd.fell else f"at {sd.t_fall:.3f} s"),
        ("verdict", "fails" if not rep_k.holds else "holds", "holds" if rep_d.holds else "fails"),
    ]
    ax_tab.axis("off")
    table = ax_tab.table(
        cellText=rows, loc="center", cellLoc="center", colWidths=[0.36, 0.32, 0.32]
    )
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    table.scale(1.0, 1.6)
    for (r, c), cell in table.get_celld().items():
        if r == 0 or c == 0:
            cell.set_text_props(weight="bold")
        if r > 0 and c == 1:
            cell.set_text_props(color=_THESIS)
        if r > 0 and c == 2:
            cell.set_text_props(color=_DYNAMIC)
    ax_tab.set_title(
        f"MuJoCo replay: {dyn.object_mass:g} kg slab, h = {dyn.com_height:g} m, "
        f"$\\mu$ = {dyn.mu:g};\nholds = slip ≤ {th.slip * 1e2:g} cm, tilt ≤ {th.tilt:g}°, no fall",
        fontsize=10,
    )
    fig.suptitle(
        "Fig. 5.1, leg I -> II in MuJoCo: the thesis's timing (0 -> 10 m/s in one 2 ms step) "
        "vs the dynamics-aware timing",
        fontsize=12,
    )
    metrics = {
        "thesis": {
            "leg_time": float(tr_k.t[-1] - t0),
            "max_accel": float(a_k.max()),
            "t_slip": sk.t_slip,
            "max_slip": sk.max_slip,
            "max_tilt": sk.max_tilt,
            "fell_at": rep_k.fell_at,
            "lost_robots": list(sk.lost_robots),
            "replay_wall": rep_k.wall,
        },
        "dynamic": {
            "leg_time": float(tr_d.t[-1] - tr_d.t[0]),
            "max_accel": float(a_d.max()),
            "max_slip": sd.max_slip,
            "max_tilt": sd.max_tilt,
            "final_slip": float(rep_d.slip[d_last]),
            "fell": sd.fell,
            "success": bool(tr_d.success),
            "replay_wall": rep_d.wall,
        },
        "mujoco": rep_d.mujoco_version,
    }
    return FigureResult(
        fig, checks, events=list(tr_d.events), scenario="fig_5_1.toml", metrics=metrics
    )
