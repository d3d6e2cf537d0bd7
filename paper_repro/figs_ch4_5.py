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
