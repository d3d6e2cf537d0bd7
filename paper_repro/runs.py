"""The runs every figure draws from: one builder, memoised per reproduction.

Each figure's scenario file is loaded, its kind checked, and run through the package
(:func:`mrs_convex.scenario.run_scenario`) once per reproduction (``ctx.memo``). Runs
that continue another figure's run start from its end:

* a reconfiguration of :data:`BASE_FORMATION` starts from that chapter-2 figure's
  optimal formation (the file says ``robots.count = n`` on the same object);
* a transport of :data:`BASE_RECONFIGURATION` starts from that chapter-3 figure's final
  positions (the file gives the same object, robot count and failed robots).

The chapter modules keep the figure-specific drawing and checks; :mod:`paper_repro.common`
re-exports :func:`formation_run` for them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .context import Context
from .registry import NotBuilt, require

__all__ = [
    "BASE_FORMATION",
    "BASE_RECONFIGURATION",
    "first_leg_run",
    "formation_run",
    "mission_run",
    "mode_run",
    "reconfiguration_run",
    "scenario_run",
    "transport_run",
]

#: Which chapter-2 formation each reconfiguration starts from (``robots.count`` in the file).
BASE_FORMATION: dict[str, str] = {
    "fig_3_8": "fig_2_4",
    "fig_3_11": "fig_2_5",
    "fig_3_12": "fig_2_6",
}

#: The chapter-3 reconfiguration whose final formation each transport figure starts from.
BASE_RECONFIGURATION: dict[str, str] = {
    "fig_4_2": "fig_3_8",
    "fig_4_4": "fig_3_11",
    "fig_4_5": "fig_3_12",
}

_STAGE_MODULE = {
    "formation": ("mrs_convex.formation", "solve_formation"),
    "reconfiguration": ("mrs_convex.reposition", "reconfigure"),
    "transport": ("mrs_convex.transport", "transport"),
    "mission": ("mrs_convex.mission", "run_mission"),
}


def scenario_run(
    ctx: Context,
    key: str,
    kind: str | None,
    *,
    start: Any = None,
    safety: bool | None = None,
    memo_key: str | None = None,
    dynamics: bool = False,
    reconfigure: str | None = None,
) -> Any:
    """Run scenario ``key`` (of ``kind``; ``None``: any) once per reproduction.

    Parameters
    ----------
    ctx
        The reproduction's context (scenario files, memo).
    key
        Scenario file stem (``"fig_3_8"``).
    kind
        The kind the file must declare, or ``None``.
    start
        A callable ``scenario -> (n, 2) positions`` giving the robots' start (it runs
        inside the memoised computation), or ``None`` for the file's own start.
    safety
        Override of the file's safety switch (``None`` keeps it).
    memo_key
        Memo key; default ``"run:<key>"``.
    dynamics
        The motion model: ``False`` (default) the thesis's kinematic model, ``True`` the
        package's dynamic one (velocity state, friction / ZMP / drive limits).
    reconfigure
        A mission's ``[mission] reconfigure`` (``"pause"`` or ``"on_the_move"``) instead
        of the file's (``None`` keeps it).

    Returns
    -------
    mrs_convex.scenario.ScenarioRun
    """
    scenario = require("mrs_convex.scenario", "run_scenario")
    if kind is not None:
        require(*_STAGE_MODULE[kind])
    sc = ctx.load_scenario(key)
    if kind is not None and sc.kind != kind:
        raise ValueError(f"{key}.toml: expected kind = {kind!r}, got {sc.kind!r}")

    def compute() -> Any:
        s = sc
        if start is not None:
            q = start(sc)
            if q is not None:
                s = dataclasses.replace(sc, robots=np.asarray(q, dtype=float), n_robots=None)
        if reconfigure is not None:
            s = dataclasses.replace(s, reconfigure=reconfigure)
        # The motion model explicitly (the thesis's kinematic one unless asked): the
        # package's default is the dynamic one.
        return scenario.run_scenario(s, safety=safety, dynamics=dynamics)

    return ctx.memo(memo_key or f"run:{key}", compute)


def formation_run(ctx: Context, name: str) -> Any:
    """Run the formation scenario ``name`` (memoised as ``"formation:<name>"``).

    ``.formation`` is the ``FormationResult`` (row i = robot i + 1), ``.polygon`` the
    object.
    """
    return scenario_run(ctx, name, "formation", memo_key=f"formation:{name}")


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

    def from_formation(sc: Any) -> Any:
        base = BASE_FORMATION.get(key)
        if base is None or sc.robots is not None:
            return None
        form = formation_run(ctx, base)
        same = form.polygon.k == sc.polygon.k and np.allclose(
            form.polygon.vertices, sc.polygon.vertices
        )
        if not same or form.scenario.n_robots != sc.n_robots:
            raise ValueError(
                f"{key}.toml must use the object and robot count of {base}.toml "
                "(it starts from that formation)"
            )
        return np.array(form.formation.positions, dtype=float)

    return scenario_run(ctx, key, "reconfiguration", start=from_formation)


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
    base = BASE_RECONFIGURATION[key]

    def from_reconfiguration(sc: Any) -> Any:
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
        return np.array(rec.final_positions, dtype=float)

    return scenario_run(ctx, key, "transport", start=from_reconfiguration)


def mission_run(ctx: Context, key: str = "fig_5_1", *, safety: bool | None = None) -> Any:
    """The mission of scenario ``key`` (memoised as ``"run:<key>"``, or ``"run:<key>:safe"``).

    ``safety`` overrides the file's safety switch (``None`` keeps it).
    """
    memo_key = f"run:{key}" + (":safe" if safety else "")
    return scenario_run(ctx, key, "mission", safety=safety, memo_key=memo_key)


def mode_run(ctx: Context, key: str, reconfigure: str) -> Any:
    """Mission ``key`` with dynamics and the safety layer on, reconfiguring ``reconfigure``.

    ``reconfigure`` is ``"pause"`` (the thesis's pause-reconfigure-resume) or
    ``"on_the_move"`` (:mod:`mrs_convex.onthemove`; it needs the dynamic model). Memoised
    as ``"run:<key>:dynamic:safe:<reconfigure>"``.

    Returns
    -------
    mrs_convex.scenario.ScenarioRun
        ``.result`` is the ``MissionResult``.
    """
    if reconfigure not in ("pause", "on_the_move"):
        raise ValueError(f"reconfigure must be 'pause' or 'on_the_move', got {reconfigure!r}")
    return scenario_run(
        ctx,
        key,
        "mission",
        safety=True,
        dynamics=True,
        reconfigure=reconfigure,
        memo_key=f"run:{key}:dynamic:safe:{reconfigure}",
    )


def first_leg_run(ctx: Context, key: str, *, dynamics: bool, safety: bool | None = None) -> Any:
    """The first transport leg of mission ``key``, alone (memoised).

    The mission file with its waypoints cut after the second one and without the faults
    that happen later (a fault at the first waypoint stays), run through
    :func:`mrs_convex.scenario.run_scenario` with the motion model ``dynamics`` (``False``
    the thesis's kinematic timing, ``True`` the package's dynamic one) and ``safety``
    (``None`` keeps the file's switch). The leg is the mission's first leg: everything
    before the second waypoint is the same. Memoised as ``"leg1:<key>:<kinematic |
    dynamic>:<safety>"``.

    Returns
    -------
    mrs_convex.scenario.ScenarioRun
        ``.result`` is the ``MissionResult``; its first ``"transport"`` stage is the leg.
    """
    scenario = require("mrs_convex.scenario", "run_scenario")
    require(*_STAGE_MODULE["mission"])
    sc = ctx.load_scenario(key)
    if sc.kind != "mission" or len(sc.waypoints) < 2:
        raise ValueError(f"{key}.toml: expected a mission with >= 2 waypoints")
    mode = "dynamic" if dynamics else "kinematic"
    memo_key = f"leg1:{key}:{mode}:{safety}"

    def compute() -> Any:
        faults = tuple(f for f in sc.faults if f.at_waypoint == 0)
        leg = dataclasses.replace(sc, waypoints=tuple(sc.waypoints[:2]), faults=faults)
        return scenario.run_scenario(leg, safety=safety, dynamics=dynamics)

    return ctx.memo(memo_key, compute)
