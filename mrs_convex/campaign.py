"""Monte Carlo fault campaigns: many random missions, in a process pool or on a Dask cluster.

A campaign draws ``n`` random missions -- a random convex object, 4-12 robots, a random set
of robots failing for good at the fault waypoint (usually leaving at least three survivors,
sometimes fewer, which must fail cleanly), random obstacles and random waypoints -- and runs
each of them with the QP safety layer on, off, or both. Every mission is a pure function of
``(seed, index)``: :func:`generate_mission` draws it from
``numpy.random.default_rng([seed, index])``, so any single mission can be regenerated,
written out as a scenario file and rerun alone.

Results stream to ``DIR/results.jsonl`` (one JSON object per ``(index, safety)`` pair,
flushed as each mission ends), so an interrupted campaign keeps what it finished and a
rerun with the same arguments resumes where it stopped. :func:`summarize` aggregates the
records per safety setting (success rate, collisions, robots outside the object, balance
losses, minimum margins, formation failures, wall time) and :func:`plot_campaign` draws
histograms of the margins and the success rate by robot count.

Execution backends:

* local: :class:`concurrent.futures.ProcessPoolExecutor` with ``workers`` processes
  (``workers=0`` runs in the calling process, for debugging);
* Dask: ``scheduler="tcp://host:port"`` (or a ready :class:`dask.distributed.Client`)
  submits the same tasks to an existing cluster. Dask is imported lazily; without the
  ``dask`` extra a :class:`CampaignError` says how to install it.

A mission that raises is recorded with ``status="error"`` and its exception type and
message -- never lost, never fatal to the campaign.

Physics check (``physics="mujoco"``, optional extra ``physics``): each worker replays the
mission it just ran in MuJoCo (:func:`physics_metrics`, from the result in memory), the
record gets a ``physics`` entry (verdict, max slip and tilt, fall, first slip time, lost
supports) and the summary counts slips over 1 cm, tilts over 0.5 deg and falls per
setting. Without MuJoCo, :func:`run_campaign` raises
:class:`~mrs_convex.exceptions.DependencyError` before any mission runs.
"""

from __future__ import annotations

import concurrent.futures as cf
import functools
import json
import logging
import math
import os
import re
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import CampaignError, InvalidInputError, MrsConvexError
from .fileio import write_atomic
from .params import ESCAPE_MODES
from .util import jsonable

__all__ = [
    "DEFAULT_DISTRIBUTION",
    "SAFETY_SETTINGS",
    "CampaignError",
    "CampaignResult",
    "MissionDistribution",
    "MissionTask",
    "evaluate_mission",
    "failure_class",
    "format_summary",
    "generate_mission",
    "iter_records",
    "load_records",
    "mission_metrics",
    "physics_metrics",
    "plot_campaign",
    "run_campaign",
    "run_mission_spec",
    "scenario_toml",
    "summarize",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Values of the ``safety`` argument and the settings each one runs.
SAFETY_SETTINGS: dict[str, tuple[str, ...]] = {
    "on": ("on",),
    "off": ("off",),
    "both": ("on", "off"),
}

#: Values of the ``dynamics`` argument and the label suffixes each one runs: a setting
#: ``"on"`` / ``"off"`` is the safety layer with the dynamic motion model (the package's
#: default), ``"on-kinematic"`` / ``"off-kinematic"`` the same with the thesis's
#: kinematic model (instant velocity), on the same missions.
DYNAMICS_SETTINGS: dict[str, tuple[str, ...]] = {
    "on": ("",),
    "off": ("-kinematic",),
    "both": ("", "-kinematic"),
}

#: Values of the ``reconfigure`` argument and the label suffixes each one runs: a setting
#: ``"on-move"`` is ``"on"`` with ``[mission] reconfigure = "on_the_move"`` (issue 16,
#: :mod:`mrs_convex.onthemove`; dynamic settings only).
RECONFIGURE_SETTINGS: dict[str, tuple[str, ...]] = {
    "pause": ("",),
    "on_the_move": ("-move",),
    "both": ("", "-move"),
}

#: Every setting label, in table order.
ALL_SETTINGS = ("on", "off", "on-kinematic", "off-kinematic", "on-move", "off-move")


def _setting(label: str) -> tuple[bool, bool]:
    """(safety on, dynamics on) of a setting label."""
    parts = label.split("-")
    return parts[0] == "on", "kinematic" not in parts


def _moves(label: str) -> bool:
    """Whether a setting reconfigures on the move."""
    return "move" in label.split("-")


#: File names inside the campaign directory.
RESULTS_FILE = "results.jsonl"
SUMMARY_FILE = "summary.json"

#: How long to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = "10s"

#: Process pools in a row that may die before one finishes a mission (then: CampaignError).
POOL_RESTART_LIMIT = 5

#: Fewest missions kept in flight on a Dask cluster (default ``max_in_flight``).
DASK_MIN_IN_FLIGHT = 16

#: How often (s) the Dask backend re-reads the cluster's thread count to size the window.
DASK_RESIZE_INTERVAL = 30.0

#: Record fields that depend on the machine, not on the mission (left out of comparisons).
NONDETERMINISTIC_FIELDS = frozenset({"wall_time", "worker", "physics_wall"})

#: Values of the ``physics`` argument: no physics check, or a MuJoCo replay of every mission.
PHYSICS_ENGINES = ("none", "mujoco")

#: A mission runner: (mission spec, safety on?) -> metrics mapping (see :func:`evaluate_mission`).
MissionRunner = Callable[[Mapping[str, Any], bool], Mapping[str, Any]]
#: A mission generator: (seed, index) -> mission spec (a JSON-able dict).
MissionGenerator = Callable[[int, int], dict[str, Any]]


# ---------------------------------------------------------------------------------------
# Random missions
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class MissionDistribution:
    """The distribution :func:`generate_mission` draws missions from.

    Attributes
    ----------
    robots
        Inclusive range of the robot count n.
    vertices
        Inclusive range of the object's vertex count (before the convex hull).
    area_per_robot, area_base
        The object's area is ``area_base + area_per_robot * n`` times a factor drawn in
        ``area_jitter``, m^2 (room for the formation of Eq. 2.12 with d_r = 0.6 m and for
        the one-by-one repositioning).
    area_jitter
        Range of the random area factor.
    leg
        Range of the length of each transport leg, m.
    turn
        Largest heading change between consecutive legs, rad.
    obstacles
        Inclusive range of the number of environment obstacles.
    obstacle_offset
        Largest lateral distance of an obstacle from the path, as a fraction of the
        object's circumradius.
    p_few_survivors
        Probability that a fault leaves fewer than three survivors (the mission must
        then fail cleanly, Sec. 3.1).
    p_fault_at_start
        Probability that the robots fail at the start (waypoint I) instead of at II.
    dt
        Integration step of the missions, s.
    max_time
        Time limit of each stage (``MotionParams.max_time``), s.
    formation_starts
        Starts of the multi-start formation solver (``None``: the solver's default).
    margin
        Range of ``FormationParams.margin``: inward distance of every spot from the
        object's edges, m. With 0 (Eq. 2.8 exactly) the spots lie on the edges, inside
        the edges' repulsive range rho_e = 0.2 m, and repositioning robots get trapped
        short of them in most missions.
    """

    robots: tuple[int, int] = (4, 12)
    vertices: tuple[int, int] = (4, 8)
    area_per_robot: float = 0.9
    area_base: float = 2.0
    area_jitter: tuple[float, float] = (0.9, 1.3)
    leg: tuple[float, float] = (3.0, 6.0)
    turn: float = math.pi / 3
    obstacles: tuple[int, int] = (0, 4)
    obstacle_offset: float = 1.0
    p_few_survivors: float = 0.1
    p_fault_at_start: float = 0.1
    dt: float = 0.004
    max_time: float = 10.0
    formation_starts: int | None = None
    margin: tuple[float, float] = (0.1, 0.25)

    def __post_init__(self) -> None:
        for name in ("robots", "vertices", "obstacles"):
            lo, hi = getattr(self, name)
            if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo <= hi):
                raise InvalidInputError(f"MissionDistribution.{name} must be 0 <= lo <= hi ints")
        if self.robots[0] < 3 or self.vertices[0] < 3:
            raise InvalidInputError("MissionDistribution needs >= 3 robots and >= 3 vertices")
        for name in ("area_per_robot", "dt", "max_time", "obstacle_offset"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InvalidInputError(f"MissionDistribution.{name} must be > 0, got {v!r}")
        lo, hi = self.margin
        if not (0 <= lo <= hi and math.isfinite(hi)):
            raise InvalidInputError(
                f"MissionDistribution.margin must be 0 <= lo <= hi, got {self.margin}"
            )
        for name in ("p_few_survivors", "p_fault_at_start"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0 <= v <= 1):
                raise InvalidInputError(f"MissionDistribution.{name} must be in [0, 1], got {v!r}")
        from .params import DEFAULT_MAX_STEPS, check_step_budget

        check_step_budget(self.max_time, self.dt, DEFAULT_MAX_STEPS, "MissionDistribution.max_time")


DEFAULT_DISTRIBUTION = MissionDistribution()

_LABELS = "ABCDEFGHJKLMNOPQRSTUVWXYZ"


def _random_object(rng: np.random.Generator, dist: MissionDistribution, n: int) -> FloatArray:
    """Vertices (k, 2) of a random convex polygon with its centroid at the origin."""
    from .geometry import ConvexPolygon, convex_hull

    while True:
        k = int(rng.integers(dist.vertices[0], dist.vertices[1] + 1))
        # angles with a minimum gap, radii jittered, then stretched and rotated
        gaps = rng.uniform(0.5, 1.5, size=k)
        angles = np.cumsum(gaps) / np.sum(gaps) * 2 * math.pi + rng.uniform(0, 2 * math.pi)
        radii = rng.uniform(0.8, 1.0, size=k)
        pts = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
        pts[:, 1] *= rng.uniform(0.55, 1.0)
        phi = rng.uniform(0, 2 * math.pi)
        rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
        pts = pts @ rot.T
        hull = pts[convex_hull(pts)]
        if hull.shape[0] < 3:
            continue
        try:
            poly = ConvexPolygon(hull)
        except InvalidInputError:
            continue
        area = (dist.area_base + dist.area_per_robot * n) * rng.uniform(*dist.area_jitter)
        scaled = (poly.vertices - poly.centroid) * math.sqrt(area / poly.area)
        try:
            poly = ConvexPolygon(scaled)
        except InvalidInputError:
            continue
        return poly.vertices - poly.centroid


def generate_mission(
    seed: int, index: int, distribution: MissionDistribution | None = None
) -> dict[str, Any]:
    """Draw mission ``index`` of the campaign ``seed`` (ch. 5's mission, randomised).

    The draw uses ``numpy.random.default_rng([seed, index])`` only, so it is reproducible
    from ``(seed, index)`` on any machine and in any order.

    A mission: a random convex object (4-8 vertices, area growing with n) with its
    centroid on waypoint I; n robots in the optimal formation (Eq. 2.12); two transport
    legs I -> II -> III with random lengths and headings; random obstacles near the path
    but clear of the object's footprint at the waypoints; and one fault of random robots
    at waypoint II (sometimes at I), leaving at least three survivors (Sec. 3.1) -- or,
    with probability ``p_few_survivors``, fewer, which the mission must report as a
    clean failure.

    Parameters
    ----------
    seed, index
        Integers >= 0.
    distribution
        What to draw from; default :data:`DEFAULT_DISTRIBUTION`.

    Returns
    -------
    dict
        ``{"scenario": {...}, "campaign": {...}}``: ``scenario`` is a scenario document
        (:meth:`mrs_convex.scenario.Scenario.from_dict`, or a TOML file through
        :func:`scenario_toml` for ``mrs-convex simulate``); ``campaign`` describes the
        draw (``n_robots``, ``n_failed``, ``n_survivors``, ``n_obstacles``,
        ``expected_failure``).
    """
    seed = _check_int("seed", seed, 0)
    index = _check_int("index", index, 0)
    dist = distribution or DEFAULT_DISTRIBUTION
    if not isinstance(dist, MissionDistribution):
        raise InvalidInputError(
            f"distribution must be a MissionDistribution, got {type(dist).__name__}"
        )
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(dist.robots[0], dist.robots[1] + 1))
    verts = _random_object(rng, dist, n)
    circum = float(np.max(np.linalg.norm(verts, axis=1)))

    # waypoints: I at the origin, then two legs with a bounded turn
    heading = rng.uniform(0, 2 * math.pi)
    wps = [np.zeros(2)]
    for leg in range(2):
        if leg:
            heading += rng.uniform(-dist.turn, dist.turn)
        length = rng.uniform(*dist.leg)
        wps.append(wps[-1] + length * np.array([math.cos(heading), math.sin(heading)]))

    # obstacles near the path, clear of the object's footprint at every waypoint (so the
    # formations at I and II never start on an obstacle)
    clear = 0.35  # > rho_c = 0.3 of Table 3.1 / 4.1
    n_obs = int(rng.integers(dist.obstacles[0], dist.obstacles[1] + 1))
    obstacles: list[dict[str, Any]] = []
    for _ in range(n_obs):
        for _attempt in range(50):
            leg = int(rng.integers(0, 2))
            a, b = wps[leg], wps[leg + 1]
            along = rng.uniform(0.2, 0.8)
            d = b - a
            normal = np.array([-d[1], d[0]]) / float(np.linalg.norm(d))
            lateral = rng.uniform(-dist.obstacle_offset, dist.obstacle_offset) * circum
            pos = a + along * d + lateral * normal
            if min(float(np.linalg.norm(pos - w)) for w in wps) < circum + clear:
                continue
            if any(np.linalg.norm(pos - np.asarray(o["position"])) < 0.6 for o in obstacles):
                continue
            obstacles.append(
                {
                    "label": _LABELS[len(obstacles) % len(_LABELS)]
                    + ("" if len(obstacles) < len(_LABELS) else str(len(obstacles))),
                    "position": pos.tolist(),
                    "radius": 0.1,
                }
            )
            break

    # the fault
    if rng.random() < dist.p_few_survivors:
        survivors = int(rng.integers(1, min(3, n)))  # 1 or 2
    else:
        survivors = int(rng.integers(3, n))  # 3 .. n-1: at least one robot fails
    n_failed = n - survivors
    failed = sorted(int(k) for k in rng.choice(np.arange(1, n + 1), size=n_failed, replace=False))
    at = "I" if rng.random() < dist.p_fault_at_start else "II"
    labels = ("I", "II", "III")
    motion: dict[str, Any] = {"dt": dist.dt, "max_time": dist.max_time}
    m_margin = round(float(rng.uniform(*dist.margin)), 4)
    formation: dict[str, Any] = {"seed": int(rng.integers(0, 2**31 - 1)), "margin": m_margin}
    if dist.formation_starts is not None:
        formation["starts"] = int(dist.formation_starts)
    scenario = {
        "name": f"campaign-{seed}-{index}",
        "description": (
            f"Monte Carlo mission {index} of campaign seed {seed}: {n} robots, robots "
            f"{failed} fail at {at}, {len(obstacles)} obstacles"
        ),
        "kind": "mission",
        "safety": True,
        "object": {"vertices": verts.tolist()},
        "robots": {"count": n},
        "obstacles": obstacles,
        "waypoints": [
            {"label": lab, "position": w.tolist()} for lab, w in zip(labels, wps, strict=True)
        ],
        "faults": [{"robots": failed, "at_waypoint": at}],
        "formation": formation,
        "motion": motion,
    }
    return {
        "scenario": scenario,
        "campaign": {
            "seed": seed,
            "index": index,
            "n_robots": n,
            "n_failed": n_failed,
            "n_survivors": survivors,
            "n_obstacles": len(obstacles),
            "expected_failure": survivors < 3,
        },
    }


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InvalidInputError(f"cannot write a non-finite number {value!r} to TOML")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise InvalidInputError(f"cannot write {type(value).__name__} {value!r} to TOML")


def scenario_toml(scenario: Mapping[str, Any]) -> str:
    """A scenario document (as :func:`generate_mission` makes) as TOML text.

    Supports what scenario files use: scalars, arrays of numbers, tables of those, and
    arrays of such tables (``[[obstacles]]``, ``[[waypoints]]``, ``[[faults]]``).
    ``tomllib.loads`` of the text gives back ``scenario``.
    """
    head: list[str] = []
    tables: list[str] = []
    for key, value in scenario.items():
        if isinstance(value, Mapping):
            body = "\n".join(f"{k} = {_toml_value(v)}" for k, v in value.items())
            tables.append(f"[{key}]\n{body}\n" if body else f"[{key}]\n")
        elif isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            for item in value:
                body = "\n".join(f"{k} = {_toml_value(v)}" for k, v in item.items())
                tables.append(f"[[{key}]]\n{body}\n")
        elif isinstance(value, list) and not value:
            continue  # an empty array of tables: leave the key out
        else:
            head.append(f"{key} = {_toml_value(value)}")
    return "\n".join(head) + "\n\n" + "\n".join(tables)


# ---------------------------------------------------------------------------------------
# One mission
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionTask:
    """Everything a worker needs to run one ``(index, safety)`` pair.

    Attributes
    ----------
    seed, index
        The campaign seed and the mission index; the mission is drawn from both alone.
    safety
        ``"on"`` or ``"off"``.
    generator
        ``(seed, index) -> spec``; module-level, so it pickles by reference.
    runner
        ``(spec, safety_enabled) -> metrics``; module-level, so it pickles by reference.
    log_level
        Level of the ``mrs_convex`` loggers while the mission runs (default ERROR: a
        failed mission's warnings are in its record, not on the terminal); ``None``
        leaves logging alone.
    physics
        ``"none"`` or ``"mujoco"``: with ``"mujoco"`` the runner is called with
        ``physics="mujoco"`` and replays the mission in MuJoCo right after it runs
        (:func:`physics_metrics`).
    escape
        ``"thesis"`` or ``"planned"``: written into the mission's ``[motion] escape``
        before it runs (``MotionParams.escape``); ``None`` keeps the spec's (the package
        default, ``"planned"``).
    """

    seed: int
    index: int
    safety: str
    generator: MissionGenerator
    runner: MissionRunner
    log_level: int | None = logging.ERROR
    physics: str = "none"
    escape: str | None = None


#: Metric fields a runner may return, with the value used when it does not.
_METRIC_DEFAULTS: dict[str, Any] = {
    "success": False,
    "failure": None,
    "failure_kind": None,
    "failure_stage": None,
    "min_clearance": None,
    "min_boundary": None,
    "min_balance": None,
    "collision_steps": 0,
    "outside_steps": 0,
    "balance_loss_steps": 0,
    "friction_steps": 0,
    "zmp_steps": 0,
    "drive_steps": 0,
    "formation_failures": 0,
    "steps": 0,
    "sim_time": None,
    "safety_interventions": 0,
    "events": {},
    "physics": None,
    "physics_wall": None,
}


def _clean(value: Any) -> Any:
    """JSON-able, deterministic form: numpy scalars to Python, non-finite floats to None."""
    return jsonable(value, digits=10)


def _spec_summary(spec: Mapping[str, Any]) -> dict[str, Any]:
    """The descriptive fields of a spec that a record repeats (for aggregation)."""
    meta = spec.get("campaign", {}) if isinstance(spec, Mapping) else {}
    return {
        "n_robots": meta.get("n_robots"),
        "n_failed": meta.get("n_failed"),
        "n_survivors": meta.get("n_survivors"),
        "n_obstacles": meta.get("n_obstacles"),
        "expected_failure": bool(meta.get("expected_failure", False)),
    }


def _error_origin(exc: BaseException) -> str:
    """``module:function`` of the innermost frame of this package that the error crossed."""
    origin = ""
    for frame in traceback.extract_tb(exc.__traceback__):
        name = frame.filename.replace(os.sep, "/")
        if "/mrs_convex/" in name:
            mod = name[name.rindex("/mrs_convex/") + 1 : -3].replace("/", ".")
            origin = f"{mod.removesuffix('.__init__')}:{frame.name}"
    return origin


def evaluate_mission(task: MissionTask) -> dict[str, Any]:
    """Run one ``(index, safety)`` pair and return its record; never raises for the mission.

    The record has ``index``, ``safety``, ``seed``, the mission's size (``n_robots``,
    ``n_failed``, ``n_survivors``, ``n_obstacles``, ``expected_failure``), ``status``
    (``"success"``, ``"failure"`` -- the mission reported ``success=False`` -- or
    ``"error"`` -- the generator or runner raised), the runner's metrics (``success``,
    ``failure``, ``min_clearance``, ``min_boundary``, ``min_balance``, ``collision_steps``,
    ``outside_steps``, ``balance_loss_steps``, ``formation_failures``, ``steps``,
    ``sim_time``, ``safety_interventions``, ``events``), ``error`` (``{"type", "message",
    "package_error", "origin"}`` or ``None``; ``origin`` is the innermost ``module:function``
    of this package the exception came through, and an error from
    :mod:`mrs_convex.formation` counts as a formation-solve failure) and ``wall_time`` (s,
    the physics check included). With ``task.physics != "none"`` it also has ``physics``
    (the entry of :func:`physics_metrics`; status ``"not run"`` for a mission that raised)
    and ``physics_wall`` (s); otherwise both are ``None``.

    Parameters
    ----------
    task
        The pair to run.

    Returns
    -------
    dict
        A JSON-able record (non-finite floats become ``None``).
    """
    pkg_logger = logging.getLogger("mrs_convex")
    saved_level = pkg_logger.level
    if task.log_level is not None:
        pkg_logger.setLevel(task.log_level)
    try:
        return _evaluate(task)
    finally:
        pkg_logger.setLevel(saved_level)


def _evaluate(task: MissionTask) -> dict[str, Any]:
    t0 = time.perf_counter()
    record: dict[str, Any] = {"index": task.index, "safety": task.safety, "seed": task.seed}
    metrics = dict(_METRIC_DEFAULTS)
    error: dict[str, Any] | None = None
    try:
        spec = task.generator(task.seed, task.index)
        if task.escape is not None and isinstance(spec.get("scenario"), dict):
            spec["scenario"].setdefault("motion", {})["escape"] = task.escape
        if _moves(task.safety) and isinstance(spec.get("scenario"), dict):
            spec["scenario"].setdefault("mission", {})["reconfigure"] = "on_the_move"
        record.update(_spec_summary(spec))
        if task.physics == "none":
            safe, dyn = _setting(task.safety)
            out = task.runner(spec, safe) if dyn else task.runner(spec, safe, dynamics=False)
        else:  # the runner replays the mission it ran (physics_metrics), in this worker
            safe, dyn = _setting(task.safety)
            extra = {} if dyn else {"dynamics": False}
            out = task.runner(spec, safe, physics=task.physics, **extra)
            if not isinstance(out.get("physics"), Mapping):
                raise InvalidInputError(
                    f"mission runner was asked for physics={task.physics!r} but returned "
                    "no 'physics' metrics (see mrs_convex.campaign.physics_metrics)"
                )
        unknown = sorted(set(out) - set(_METRIC_DEFAULTS))
        if unknown:
            raise InvalidInputError(f"mission runner returned unknown metric(s) {unknown}")
        metrics.update(out)
        status = "success" if metrics["success"] else "failure"
    except Exception as exc:  # a mission that raises is recorded, never lost
        status = "error"
        origin = _error_origin(exc)
        error = {
            "type": type(exc).__name__,
            "message": str(exc),
            "package_error": isinstance(exc, MrsConvexError),
            "origin": origin,
        }
        metrics["failure"] = f"{type(exc).__name__}: {exc}"
        if origin.startswith("mrs_convex.formation"):
            metrics["formation_failures"] = 1
        if task.physics != "none":  # nothing ran that a replay could check
            metrics["physics"] = _physics_entry(task.physics, "not run")
        logger.debug(
            "mission %d (safety %s) raised:\n%s", task.index, task.safety, traceback.format_exc()
        )
    for key in ("n_robots", "n_failed", "n_survivors", "n_obstacles", "expected_failure"):
        record.setdefault(key, None if key != "expected_failure" else False)
    record["status"] = status
    record.update(metrics)
    record["error"] = error
    record["wall_time"] = time.perf_counter() - t0
    record["worker"] = os.getpid()
    return _clean(record)


# ---------------------------------------------------------------------------------------
# The real mission runner and its metrics
# ---------------------------------------------------------------------------------------

#: Numerical slack of the violation counts, m: a margin below ``-MARGIN_TOL`` is a
#: violation (the safety QP's answers are verified to 1e-6 m/s, i.e. ~1e-8 m a step).
MARGIN_TOL = 1e-6


def mission_metrics(result: Any) -> dict[str, Any]:
    """Per-step safety metrics of a :class:`~mrs_convex.mission.MissionResult`.

    Counted over every integration step of every stage:

    * ``collision_steps``: a robot centre closer than rho_c to an obstacle, a failed
      robot or (while repositioning) another robot;
    * ``outside_steps``: a robot's inward distance to the object boundary below 0;
    * ``balance_loss_steps``: the object's centroid outside the convex hull of the
      supporting robots (failed ones included while they still hold the object);
    * ``safety_interventions``: steps at which the safety filter changed the command;
    * ``friction_steps``, ``zmp_steps``, ``drive_steps``: steps whose acceleration
      exceeds mu g (transport), puts the zero-moment point outside the support hull
      (transport) or exceeds the drive limit (:func:`mrs_convex.sim.dynamics.limit_steps`,
      the same rule for the kinematic and the dynamic motion model; limits of
      ``result.params["dynamics"]``, or the defaults for a kinematic mission).

    The minima are margins, m: ``min_clearance`` is the smallest centre distance minus
    rho_c (< 0: a collision), ``min_boundary`` the smallest inward boundary distance,
    ``min_balance`` the smallest depth of the centroid in the support hull. A violation
    is a margin below ``-MARGIN_TOL``.

    The counts and minima of a move or a leg are read from the kernel's one record, its
    :class:`~mrs_convex.sim.Trajectory` (``violations(MARGIN_TOL)`` episodes and
    ``min_margin`` of the ``clearance``, ``boundary`` and ``balance`` monitors, whose
    limits are rho_c, 0 and 0); a stage result without a trajectory is measured from its
    per-step arrays. A transport leg has no boundary or balance monitor: a rigid
    translation keeps the first step's boundary distance and hull depth.

    Parameters
    ----------
    result
        The mission's result.

    Returns
    -------
    dict
        The metric fields of a campaign record.
    """
    from .geometry import hull_margin
    from .params import DynamicsParams, MotionParams
    from .sim.dynamics import limit_steps

    steps = collisions = outside = balance = interventions = 0
    raw_dyn = result.params.get("dynamics") if isinstance(result.params, Mapping) else None
    dyn = DynamicsParams(**{**(raw_dyn or {}), "enabled": True})
    dt = float((result.params.get("motion") or {}).get("dt", MotionParams().dt))
    over = {"friction_steps": 0, "zmp_steps": 0, "drive_steps": 0}

    def count(traj: Any, carries: bool, v0: Any = None) -> None:
        if traj is None:
            return
        for key, value in limit_steps(traj, dyn, dt, carries=carries, v0=v0).items():
            over[key] += value

    clear, bound, bal = [math.inf], [math.inf], [math.inf]
    rho = {
        "reconfiguration": float(result.params["reposition"]["rho_c"]),
        "transport": float(result.params["transport"]["rho_c"]),
    }
    for stage in result.stages:
        res = stage.result
        if stage.kind == "reconfiguration":
            for move in res.moves.values():
                traj = getattr(move, "trajectory", None)
                if traj is not None:  # the kernel's monitors: one record (sim.Trajectory)
                    n_bad = _violation_steps(traj)
                    steps += traj.steps
                    collisions += n_bad.get("clearance", 0)
                    outside += n_bad.get("boundary", 0)
                    balance += n_bad.get("balance", 0)
                    if traj.steps:
                        clear.append(traj.min_margin("clearance"))
                        bound.append(traj.min_margin("boundary"))
                        bal.append(traj.min_margin("balance"))
                else:  # a result without the kernel's record: its per-step arrays
                    c = np.asarray(move.clearance, dtype=float) - rho["reconfiguration"]
                    b = np.asarray(move.boundary, dtype=float)
                    h = np.asarray(move.balance, dtype=float)
                    steps += c.size
                    collisions += int(np.sum(c < -MARGIN_TOL))
                    outside += int(np.sum(b < -MARGIN_TOL))
                    balance += int(np.sum(h < -MARGIN_TOL))
                    for arr, acc in ((c, clear), (b, bound), (h, bal)):
                        if arr.size:
                            acc.append(float(np.min(arr)))
                interventions += int(np.sum(np.asarray(move.safety_changed, dtype=bool)))
                count(traj, False)
            bound.append(float(res.min_boundary_margin))
            bal.append(float(res.min_balance_margin))
        elif stage.kind == "transport":
            traj = getattr(res, "trajectory", None)
            if traj is not None:
                n_t = traj.steps
                collisions += _violation_steps(traj).get("clearance", 0)
                if n_t:
                    clear.append(traj.min_margin("clearance"))
            else:
                c = np.asarray(res.clearance, dtype=float) - rho["transport"]
                n_t = c.size
                collisions += int(np.sum(c < -MARGIN_TOL))
                if n_t:
                    clear.append(float(np.min(c)))
            steps += n_t
            if res.safety_changed is not None:
                interventions += int(np.sum(np.asarray(res.safety_changed, dtype=bool)))
            v0 = (getattr(res, "params", None) or {}).get("v0")  # a leg that starts moving
            count(traj, True, v0)
            # a rigid translation: boundary distances and the support hull's depth are
            # those of the first step at every step (the leg has no boundary / balance
            # monitor)
            q0 = np.asarray(res.robots[0], dtype=float)
            b0 = float(np.min(res.polygon0.boundary_distance(q0)))
            h0 = float(hull_margin(res.polygon0.centroid, q0))
            outside += n_t if b0 < -MARGIN_TOL else 0
            balance += n_t if h0 < -MARGIN_TOL else 0
            bound.append(b0)
            bal.append(h0)
        elif stage.kind == "transition":  # on the move (mrs_convex.onthemove)
            tr = res.trajectory
            vals = tr.values
            c = np.minimum(vals["clearance"], vals["robot_clearance"]) - rho["reconfiguration"]
            b = np.asarray(vals["boundary"], dtype=float)
            h = np.asarray(vals["balance"], dtype=float)
            steps += c.size
            collisions += int(np.sum(c < -MARGIN_TOL))
            outside += int(np.sum(b < -MARGIN_TOL))
            balance += int(np.sum(h < -MARGIN_TOL))
            interventions += int(np.sum(np.asarray(tr.safety_changed, dtype=bool)))
            margins = res.margin_arrays()  # against the designed limits (eta mu g phi)
            over["friction_steps"] += int(np.sum(margins["friction_reserve"] < -MARGIN_TOL))
            over["zmp_steps"] += int(np.sum(margins["zmp_margin"] < -MARGIN_TOL))
            over["drive_steps"] += int(np.sum(margins["drive_reserve"] < -MARGIN_TOL))
            for arr, acc in ((c, clear), (b, bound), (h, bal)):
                if arr.size:
                    acc.append(float(np.min(arr)))
    # the configurations measured by the mission itself (start, after faults)
    bound.append(float(result.min_boundary_margin))
    bal.append(float(result.min_balance_margin))
    events = Counter(e.kind for e in result.events)
    record = getattr(result, "failure_record", None)  # None for stand-in results too
    return {
        "success": bool(result.success),
        "failure": result.failure,
        "failure_kind": None if record is None else record.kind,
        "failure_stage": None if record is None else record.stage,
        "min_clearance": min(clear),
        "min_boundary": min(bound),
        "min_balance": min(bal),
        "collision_steps": collisions,
        "outside_steps": outside,
        "balance_loss_steps": balance,
        "steps": steps,
        "sim_time": float(result.t_end),
        "safety_interventions": interventions,
        **over,
        "events": dict(sorted(events.items())),
    }


def _violation_steps(traj: Any) -> dict[str, int]:
    """Steps below ``-MARGIN_TOL`` per monitor, from ``Trajectory.violations`` episodes."""
    out: dict[str, int] = {}
    for v in traj.violations(MARGIN_TOL):
        out[v.monitor] = out.get(v.monitor, 0) + v.steps
    return out


def _physics_entry(engine: str, status: str, **values: Any) -> dict[str, Any]:
    """A record's ``physics`` entry with every key (``None`` where there is no value)."""
    entry: dict[str, Any] = {
        "engine": engine,
        "status": status,
        "holds": None,
        "verdict": None,
        "max_slip": None,
        "max_tilt": None,
        "fell": None,
        "fell_at": None,
        "t_slip": None,
        "t_tilt": None,
        "lost_robots": [],
        "max_lost": None,
        "stages": None,
        "stages_replayed": None,
        "samples": None,
        "physics_steps": None,
        "error": None,
    }
    entry.update(values)
    return entry


def _first_time(times: Iterable[float | None]) -> float | None:
    found = [t for t in times if t is not None]
    return min(found) if found else None


def physics_metrics(run: Any, engine: str = "mujoco") -> dict[str, Any]:
    """Replay a mission that just ran in MuJoCo and return its campaign physics fields.

    The replay is :func:`mrs_convex.physics.replay` with its defaults (object 20 kg, centre
    of mass 0.15 m above the robot tops, mu = 0.5; smooth interpolation; one continuous run
    that stops at a fall) of the mission's own result -- the same motion ``mrs-convex
    physics`` replays from the ``log.json`` of the exported mission. The verdict uses
    :class:`~mrs_convex.physics.ReplayThresholds`: slip <= 1 cm, tilt <= 0.5 deg, no fall.

    Parameters
    ----------
    run
        The :class:`~mrs_convex.scenario.ScenarioRun` (or its ``MissionResult``).
    engine
        ``"mujoco"`` (the only engine).

    Returns
    -------
    dict
        ``{"physics": entry, "physics_wall": s}``. ``entry["status"]`` is ``"replayed"``;
        ``"no motion"`` (the mission stopped before any stage moved, e.g. fewer than three
        survivors at waypoint I); or ``"error"`` (the replay raised: ``entry["error"]`` has
        its ``type`` and ``message``, and ``infrastructure: true`` when MuJoCo is missing in
        this worker -- a resume reruns those). A replayed entry has ``holds``, ``verdict``,
        ``max_slip`` (m: the largest horizontal distance between the object's centroid and
        where the formation carries it), ``max_tilt`` (deg), ``fell`` and ``fell_at`` (s),
        ``t_slip`` / ``t_tilt`` (first time over the 1 cm / 0.5 deg threshold, s, or
        ``None``), ``lost_robots`` (robots that lost contact while they should support)
        and ``max_lost`` (most at one sample), ``stages`` / ``stages_replayed`` (the later
        stages are not replayed after a fall), ``samples`` and ``physics_steps``.
        ``physics_wall`` is the wall time of the check (adapter and replay), s.

    Raises
    ------
    InvalidInputError
        If ``engine`` is not ``"mujoco"``.
    """
    if engine != "mujoco":
        raise InvalidInputError(f"physics engine must be 'mujoco', got {engine!r}")
    t0 = time.perf_counter()
    result = getattr(run, "result", run)
    stages = getattr(result, "stages", None)
    if stages is not None and not any(st.kind in ("transport", "reconfiguration") for st in stages):
        return {"physics": _physics_entry(engine, "no motion"), "physics_wall": 0.0}
    from .exceptions import DependencyError
    from .physics import replay

    try:
        rep = replay(run)
    except Exception as exc:  # the mission's own outcome stands; the check is recorded
        logger.debug("physics replay raised:\n%s", traceback.format_exc())
        error = {
            "type": type(exc).__name__,
            "message": str(exc),
            "package_error": isinstance(exc, MrsConvexError),
            "infrastructure": isinstance(exc, DependencyError),
        }
        entry = _physics_entry(engine, "error", error=error)
    else:
        ran = [s for s in rep.stages if s.ran]
        entry = _physics_entry(
            engine,
            "replayed",
            holds=rep.holds,
            verdict=rep.verdict,
            max_slip=rep.max_slip,
            max_tilt=rep.max_tilt,
            fell=rep.fell_at is not None,
            fell_at=rep.fell_at,
            t_slip=_first_time(s.t_slip for s in ran),
            t_tilt=_first_time(s.t_tilt for s in ran),
            lost_robots=sorted({k for s in ran for k in s.lost_robots}),
            max_lost=max((s.max_lost for s in ran), default=0),
            stages=len(rep.stages),
            stages_replayed=len(ran),
            samples=int(rep.t.shape[0]),
            physics_steps=rep.physics_steps,
        )
    return {"physics": entry, "physics_wall": time.perf_counter() - t0}


def run_mission_spec(
    spec: Mapping[str, Any], safety: bool, *, physics: str = "none", dynamics: bool = True
) -> dict[str, Any]:
    """The default campaign runner: run a :func:`generate_mission` spec, return metrics.

    Parameters
    ----------
    spec
        ``{"scenario": {...}, ...}``; the scenario document is validated by
        :meth:`mrs_convex.scenario.Scenario.from_dict` and run by
        :func:`mrs_convex.scenario.run_scenario`.
    safety
        Run with the QP safety layer on (``True``) or off.
    physics
        ``"none"``, or ``"mujoco"``: also replay the mission in MuJoCo
        (:func:`physics_metrics`) right after it ran, from its result in memory.
    dynamics
        The dynamic motion model (default) or the thesis's kinematic one (``False``).

    Returns
    -------
    dict
        :func:`mission_metrics` of the mission (and :func:`physics_metrics`).

    Raises
    ------
    ScenarioError
        If the scenario document is malformed.
    MrsConvexError
        Whatever the mission raises (recorded by :func:`evaluate_mission`).
    """
    from .scenario import Scenario, run_scenario

    if not isinstance(spec, Mapping) or "scenario" not in spec:
        raise InvalidInputError("spec must be a mapping with a 'scenario' document")
    if physics not in PHYSICS_ENGINES:
        raise InvalidInputError(f"physics must be one of {PHYSICS_ENGINES}, got {physics!r}")
    scenario = Scenario.from_dict(spec["scenario"])
    run = run_scenario(scenario, safety=bool(safety), dynamics=bool(dynamics))
    metrics = mission_metrics(run.result)
    if physics != "none":
        metrics.update(physics_metrics(run, physics))
    return metrics


def _default_generator_runner() -> tuple[MissionGenerator, MissionRunner]:
    return generate_mission, run_mission_spec


# ---------------------------------------------------------------------------------------
# Streaming to disk, resuming
# ---------------------------------------------------------------------------------------


def _parse_line(line: str, lineno: int, last: bool, path: Path) -> dict[str, Any] | None:
    """One line of ``results.jsonl`` as a record; ``None`` for a blank or torn last line."""
    if not line.strip():
        return None
    try:
        rec = json.loads(line)
        int(rec["index"]), str(rec["safety"])
    except (ValueError, KeyError, TypeError) as exc:
        if last:
            logger.warning("%s: ignoring a torn last line (interrupted write)", path)
            return None
        raise InvalidInputError(
            f"{path}: line {lineno} is not a campaign record ({exc}); remove it or use a new DIR"
        ) from exc
    return rec


def _results_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    return p / RESULTS_FILE if p.is_dir() else p


def iter_records(path: str | os.PathLike[str]) -> Iterator[dict[str, Any]]:
    """Stream the lines of a ``results.jsonl`` file as records, in file order.

    Reads one line at a time (memory does not grow with the file). Unlike
    :func:`load_records`, a pair that was rerun (a dead worker's record, then the
    mission's) appears once per line here.

    Parameters
    ----------
    path
        The JSON-lines file, or the campaign directory holding ``results.jsonl``.

    Yields
    ------
    dict
        One record per non-blank line; a torn last line (an interrupted write) is skipped.

    Raises
    ------
    InvalidInputError
        If a line other than the last is not a JSON object with ``index`` and ``safety``.
    """
    p = _results_path(path)
    if not p.exists():
        return
    with p.open(encoding="utf-8") as fh:
        prev: str | None = None
        lineno = 0
        for lineno, line in enumerate(fh, start=1):
            if prev is not None:
                rec = _parse_line(prev, lineno - 1, False, p)
                if rec is not None:
                    yield rec
            prev = line
        if prev is not None:
            rec = _parse_line(prev, lineno, True, p)
            if rec is not None:
                yield rec


def load_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Read a ``results.jsonl`` file; a torn last line (an interrupted write) is ignored.

    Parameters
    ----------
    path
        The JSON-lines file, or the campaign directory holding ``results.jsonl``.

    Returns
    -------
    list of dict
        The records in file order of each pair's last line: a later record for the same
        ``(index, safety)`` replaces an earlier one. (The whole file is held in memory:
        for a large campaign use :func:`iter_records` or the summary.)

    Raises
    ------
    InvalidInputError
        If a line other than the last is not a JSON object with ``index`` and ``safety``.
    """
    records: dict[tuple[int, str], dict[str, Any]] = {}
    for rec in iter_records(path):
        key = (int(rec["index"]), str(rec["safety"]))
        records.pop(key, None)  # a pair sits where its last record is (as the summary reads)
        records[key] = rec
    return list(records.values())


def _is_final(rec: Mapping[str, Any], physics: str = "none") -> bool:
    """Whether a record settles its pair, or a resume must rerun it.

    A dead worker's record does not settle it. With a physics check asked for
    (``physics != "none"``), neither does a record without a ``physics`` entry (written by
    a campaign without the check) nor one whose check could not run in its worker
    (``infrastructure``: MuJoCo missing there): the mission is run again with the check,
    and the new line replaces the old one (the last line of a pair is the one that counts).
    """
    if (rec.get("error") or {}).get("infrastructure"):
        return False
    if physics == "none":
        return True
    entry = rec.get("physics")
    if not isinstance(entry, Mapping):
        return False
    return not (entry.get("error") or {}).get("infrastructure")


@dataclass
class _Ledger:
    """What ``results.jsonl`` holds, in a few bytes per line (one streaming pass).

    ``done[s]`` are the sorted indices of setting ``s`` whose last record is final;
    ``keep[j]`` says whether line ``j`` (counting records only) is the last record of its
    pair -- the one :func:`load_records` keeps; ``seeds`` are the campaign seeds seen.
    """

    done: dict[str, NDArray[np.int64]]
    keep: NDArray[np.bool_]
    seeds: set[int]

    @classmethod
    def scan(cls, path: Path, physics: str = "none") -> _Ledger:
        import array

        codes = {s: k for k, s in enumerate(ALL_SETTINGS)}
        index, setting, final = array.array("q"), array.array("b"), array.array("b")
        seeds: set[int] = set()
        for rec in iter_records(path):
            index.append(int(rec["index"]))
            setting.append(codes.get(str(rec["safety"]), -1))
            final.append(_is_final(rec, physics))
            if rec.get("seed") is not None:
                seeds.add(int(rec["seed"]))
        idx = np.frombuffer(index, dtype=np.int64) if index else np.zeros(0, np.int64)
        code = np.frombuffer(setting, dtype=np.int8) if setting else np.zeros(0, np.int8)
        fin = np.frombuffer(final, dtype=np.int8).astype(bool) if final else np.zeros(0, bool)
        keep = np.zeros(idx.size, dtype=bool)
        done: dict[str, NDArray[np.int64]] = {}
        if idx.size:
            # one integer per (index, setting): codes -1 .. len - 1 shifted to 0 .. len
            key = idx * (len(ALL_SETTINGS) + 1) + (code.astype(np.int64) + 1)
            _, first_rev = np.unique(key[::-1], return_index=True)
            keep[idx.size - 1 - first_rev] = True  # the last line of each pair
        for s, k in codes.items():
            sel = keep & (code == k) & fin
            done[s] = np.sort(idx[sel])
        return cls(done, keep, seeds)


def _open_results(path: Path) -> Any:
    """Open ``results.jsonl`` for appending, first cutting a torn last line (no newline)."""
    if path.exists():
        with path.open("rb+") as fh:
            size = fh.seek(0, os.SEEK_END)
            if size:
                # find the last newline by reading backwards in blocks (the file may be huge)
                pos, cut = size, 0
                fh.seek(size - 1)
                if fh.read(1) != b"\n":
                    while pos > 0:
                        start = max(0, pos - 65536)
                        fh.seek(start)
                        block = fh.read(pos - start)
                        nl = block.rfind(b"\n")
                        if nl >= 0:
                            cut = start + nl + 1
                            break
                        pos = start
                    fh.seek(cut)
                    fh.truncate()
    return path.open("a", encoding="utf-8")


# ---------------------------------------------------------------------------------------
# Tasks and executors: a lazy task stream, a bounded number of missions in flight
# ---------------------------------------------------------------------------------------


def generate_mid_leg_mission(
    seed: int, index: int, distribution: MissionDistribution | None = None
) -> dict[str, Any]:
    """:func:`generate_mission` with the fault mid-leg: at a time instead of a waypoint.

    The fault of the drawn mission (at waypoint II, sometimes I) happens at a mission time
    drawn uniformly in [1, 3] s from ``default_rng([seed, index, 16])`` instead (issue
    16: mid-leg faults). A time after the first leg's end acts on arrival at II.
    """
    spec = generate_mission(seed, index, distribution)
    rng = np.random.default_rng([seed, index, 16])
    t = round(float(rng.uniform(1.0, 3.0)), 3)
    for f in spec["scenario"].get("faults", []):
        f.pop("at_waypoint", None)
        f["at_time"] = t
    spec.setdefault("campaign", {})["fault_time"] = t
    return spec


def _pending_tasks(
    seed: int,
    n_missions: int,
    settings: Sequence[str],
    done: Mapping[str, NDArray[np.int64]],
    generator: MissionGenerator,
    runner: MissionRunner,
    log_level: int | None,
    physics: str = "none",
    escape: str | None = None,
) -> Iterator[MissionTask]:
    """The ``(index, safety)`` pairs still to run, generated one at a time.

    Index-major (mission 0 with every setting, then mission 1, ...), so an interrupted
    ``safety="both"`` campaign holds both settings of the missions it finished. ``done[s]``
    (sorted) is walked alongside the indices: O(1) memory beyond it.
    """
    pos = dict.fromkeys(settings, 0)
    for i in range(n_missions):
        for s in settings:
            d, p = done[s], pos[s]
            while p < d.size and d[p] < i:
                p += 1
            pos[s] = p
            if p < d.size and d[p] == i:
                continue
            yield MissionTask(seed, i, s, generator, runner, log_level, physics, escape)


def _take(tasks: Iterator[MissionTask], k: int) -> list[MissionTask]:
    """Up to ``k`` next tasks of the stream."""
    out = []
    for _ in range(k):
        t = next(tasks, None)
        if t is None:
            break
        out.append(t)
    return out


def _ignore_sigint() -> None:
    """Pool-worker initializer: Ctrl-C is the parent's to handle (it stops the workers)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _iter_local(
    tasks: Iterator[MissionTask], workers: int, max_in_flight: int | None = None
) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` as they finish, from a process pool (or in-process if 0).

    At most ``max_in_flight`` (default ``2 * workers``) tasks are submitted at a time;
    each finished one is replaced by the next of the stream. A worker that dies (killed,
    out of memory) breaks the pool: the missions it held are recorded as infrastructure
    errors (rerun on resume) and a fresh pool takes the rest -- unless
    :data:`POOL_RESTART_LIMIT` pools in a row die without finishing a mission, which
    raises :class:`CampaignError`. If the stream is abandoned (Ctrl-C, an error while
    writing), queued tasks are cancelled and the workers terminated at once: their
    running missions are not recorded, and a resume reruns them.
    """
    if workers == 0:
        for task in tasks:
            yield evaluate_mission(task)
        return
    limit = max_in_flight or 2 * workers

    def new_pool() -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(max_workers=workers, initializer=_ignore_sigint)

    pool = new_pool()
    pending: dict[cf.Future[dict[str, Any]], MissionTask] = {}
    dead_pools = 0  # pools in a row that died without finishing a mission
    try:
        while True:
            for t in _take(tasks, limit - len(pending)):
                try:
                    fut = pool.submit(evaluate_mission, t)
                except BrokenProcessPool:  # its futures already hold the error
                    dead_pools += 1
                    if dead_pools >= POOL_RESTART_LIMIT:
                        raise CampaignError(
                            f"{dead_pools} process pools in a row lost their workers "
                            "before finishing a mission; see the error records in "
                            f"{RESULTS_FILE}"
                        ) from None
                    pool.shutdown(wait=True)
                    pool = new_pool()
                    fut = pool.submit(evaluate_mission, t)
                pending[fut] = t
            if not pending:
                return
            finished, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                rec = _result_or_error(pending.pop(fut), fut)
                if not (rec.get("error") or {}).get("infrastructure"):
                    dead_pools = 0
                yield rec
    finally:
        if pending:  # abandoned: do not wait for the running missions
            for fut in pending:
                fut.cancel()
            stop = getattr(pool, "terminate_workers", None)  # Python >= 3.14
            if stop is not None:
                stop()
            else:
                for proc in list((getattr(pool, "_processes", None) or {}).values()):
                    proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)


def _result_or_error(task: MissionTask, fut: Any) -> dict[str, Any]:
    """The record of a finished future, or an error record if the worker itself died."""
    try:
        return fut.result()
    except Exception as exc:  # worker crash, pickling failure, cancelled cluster task...
        return _clean(
            {
                "index": task.index,
                "safety": task.safety,
                "seed": task.seed,
                **{k: None for k in ("n_robots", "n_failed", "n_survivors", "n_obstacles")},
                "expected_failure": False,
                "status": "error",
                **_METRIC_DEFAULTS,
                "failure": f"{type(exc).__name__}: {exc}",
                "error": {
                    "type": type(exc).__name__,
                    "message": str(exc),
                    "package_error": isinstance(exc, MrsConvexError),
                    "origin": "",
                    "infrastructure": True,  # the worker, not the mission: rerun on resume
                },
                "wall_time": None,
                "worker": None,
            }
        )


def _dask_client(scheduler: Any) -> tuple[Any, bool]:
    """A Dask client for ``scheduler`` (address or Client) and whether we own it."""
    try:
        from dask import distributed
    except ImportError as exc:
        raise CampaignError(
            "running a campaign on a Dask cluster needs dask.distributed: "
            'pip install "mrs_convex[dask]"'
        ) from exc
    if isinstance(scheduler, distributed.Client):
        return scheduler, False
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise InvalidInputError(
            f"scheduler must be a Dask scheduler address (e.g. 'tcp://127.0.0.1:8786') or a "
            f"dask.distributed.Client, got {scheduler!r}"
        )
    try:
        return distributed.Client(
            scheduler, timeout=DASK_CONNECT_TIMEOUT, set_as_default=False
        ), True
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise CampaignError(
            f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}"
        ) from exc


def _dask_limit(client: Any, max_in_flight: int | None) -> int:
    """Tasks in flight on a cluster: ``max_in_flight``, else 2 per worker thread (>= 16)."""
    if max_in_flight:
        return max_in_flight
    try:
        threads = sum(client.nthreads().values())
    except Exception:  # an answer-less scheduler: the floor
        threads = 0
    return max(2 * threads, DASK_MIN_IN_FLIGHT)


def _iter_dask(
    tasks: Iterator[MissionTask], client: Any, owned: bool, max_in_flight: int | None = None
) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` as they finish on a Dask cluster (closes ``client`` if owned).

    A bounded number of futures is held (see :func:`_dask_limit`, re-read every
    :data:`DASK_RESIZE_INTERVAL` seconds so a cluster that grows gets more work); each
    finished one is released and replaced by the next task. ``as_completed`` is bound to
    this client's event loop: the client is not made the process default (a library must
    not change its caller's default client).
    """
    from dask.distributed import as_completed

    pending: dict[str, tuple[MissionTask, Any]] = {}
    done_iter = as_completed(loop=client.loop)

    def submit(batch: list[MissionTask]) -> None:
        for t in batch:
            fut = client.submit(
                evaluate_mission, t, pure=False, key=f"mrs-mission-{t.seed}-{t.index}-{t.safety}"
            )
            pending[fut.key] = (t, fut)
            done_iter.add(fut)

    try:
        limit, checked = _dask_limit(client, max_in_flight), time.monotonic()
        submit(_take(tasks, limit))
        for fut in done_iter:
            task, _ = pending.pop(fut.key)
            yield _result_or_error(task, fut)
            fut.release()
            if max_in_flight is None and time.monotonic() - checked > DASK_RESIZE_INTERVAL:
                limit, checked = _dask_limit(client, None), time.monotonic()
            submit(_take(tasks, limit - len(pending)))
    finally:
        if pending:  # abandoned: cancel what is queued or running on the cluster
            try:
                client.cancel([f for _, f in pending.values()])
            except Exception as exc:  # the cluster is already gone: nothing to cancel
                logger.debug("cancelling %d Dask tasks failed: %s", len(pending), exc)
        if owned:
            client.close()


# ---------------------------------------------------------------------------------------
# The campaign
# ---------------------------------------------------------------------------------------


@dataclass
class CampaignResult:
    """What :func:`run_campaign` returns.

    Attributes
    ----------
    out_dir
        The campaign directory (``results.jsonl``, ``summary.json``, plots).
    summary
        :func:`summarize` of the campaign's records (aggregated while streaming the file).
    ran, skipped
        How many ``(index, safety)`` pairs ran now, and how many were already on disk.
    plots
        Paths of the figures written (empty with ``plots=False``).
    n_missions, settings
        The campaign's size and safety settings (which records :attr:`records` selects).
    """

    out_dir: Path
    summary: dict[str, Any]
    ran: int
    skipped: int
    plots: list[Path] = field(default_factory=list)
    n_missions: int = 0
    settings: tuple[str, ...] = ("on", "off")

    @functools.cached_property
    def records(self) -> list[dict[str, Any]]:
        """Every record of the campaign (resumed and new), sorted by ``(safety, index)``.

        Read from ``results.jsonl`` on first access (not held by :func:`run_campaign`,
        whose memory does not grow with the number of missions): for a very large
        campaign prefer :attr:`summary` or :func:`iter_records`.
        """
        settings = self.settings
        records = [
            r
            for r in load_records(self.out_dir / RESULTS_FILE)
            if r["safety"] in settings and int(r["index"]) < self.n_missions
        ]
        records.sort(key=lambda r: (settings.index(r["safety"]), r["index"]))
        return records


def _check_int(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def run_campaign(
    n_missions: int,
    seed: int,
    out_dir: str | os.PathLike[str],
    *,
    safety: str = "both",
    workers: int | None = None,
    scheduler: Any = None,
    generator: MissionGenerator | None = None,
    runner: MissionRunner | None = None,
    progress: bool = True,
    plots: bool = True,
    resume: bool = True,
    quiet: bool = True,
    max_in_flight: int | None = None,
    physics: str = "none",
    escape: str | None = None,
    dynamics: str = "on",
    reconfigure: str = "pause",
) -> CampaignResult:
    """Run a Monte Carlo fault campaign (ch. 5's mission, randomised) and aggregate it.

    The campaign streams: the ``(index, safety)`` pairs are generated one at a time
    (index-major: every setting of mission 0, then of mission 1, ...), at most
    ``max_in_flight`` of them are submitted to the executor at once, each record is
    appended to ``results.jsonl`` as its mission ends, and the summary is aggregated by
    reading that file line by line. Memory therefore does not grow with ``n_missions``
    (a few bytes per finished mission remain: the resume ledger and the margin values
    behind the summary's percentiles; see ``mrs-convex bench campaign-memory``).

    Parameters
    ----------
    n_missions
        Number of missions (indices ``0 .. n_missions - 1``), >= 1.
    seed
        Campaign seed, an integer >= 0; mission ``i`` depends on ``(seed, i)`` only.
    out_dir
        Directory for ``results.jsonl``, ``summary.json`` and the plots (created).
    safety
        ``"on"``, ``"off"`` or ``"both"``: the QP safety layer setting(s) to run each
        mission with.
    workers
        Local process-pool size (default: ``os.cpu_count()``); 0 runs in this process.
        Ignored with ``scheduler``.
    scheduler
        Address of an existing Dask scheduler (``"tcp://host:port"``), or a
        :class:`dask.distributed.Client`. An address gets a client of its own, closed at
        the end and never made the process's default client.
    generator
        ``(seed, index) -> spec``; default :func:`mrs_convex.campaign.generate_mission`.
        Must be a module-level function (it is pickled by reference).
    runner
        ``(spec, safety_enabled) -> metrics``; default
        :func:`mrs_convex.campaign.run_mission_spec`. Module-level, as ``generator``.
    progress
        Show a tqdm progress bar on stderr.
    plots
        Write the figures of :func:`plot_campaign` into ``out_dir``.
    resume
        Skip ``(index, safety)`` pairs already in ``out_dir/results.jsonl`` (default);
        ``False`` starts the file afresh. Pairs whose worker died (an ``error`` with
        ``infrastructure: true``, e.g. a killed process) are run again.
    quiet
        Keep the missions' own log messages below ERROR quiet (their outcome is in the
        records); ``False`` leaves the logging configuration alone.
    max_in_flight
        Most missions submitted at once (queued or running). Default: ``2 * workers`` for
        the process pool; on Dask, twice the cluster's worker threads, at least
        :data:`DASK_MIN_IN_FLIGHT`, re-read every :data:`DASK_RESIZE_INTERVAL` s.
    physics
        ``"none"`` (default) or ``"mujoco"``: replay every mission in MuJoCo inside its
        worker right after it runs (:func:`physics_metrics`; no log files), record the
        verdict and its numbers in the record's ``physics`` entry and count slips over
        1 cm, tilts over 0.5 deg and falls per setting in the summary. A custom
        ``runner`` must then accept a ``physics`` keyword and return those metrics. On
        resume, a record without a physics entry (from a campaign run without the check)
        is rerun with it, and its new line replaces the old one.
    escape
        ``"thesis"`` or ``"planned"`` (``MotionParams.escape``) for every mission;
        ``None`` (default) keeps the missions' own (the package default ``"planned"``).
        Resume does not tell settings apart: use one ``out_dir`` per escape mode.
    dynamics
        ``"on"`` (default: velocity state and the friction / ZMP / drive limits,
        :mod:`mrs_convex.sim.dynamics`), ``"off"`` (the thesis's kinematic model; settings
        ``"on-kinematic"`` / ``"off-kinematic"``) or ``"both"`` (side by side on the same
        missions). A custom ``runner`` gets ``dynamics=False`` for a kinematic setting.
    reconfigure
        ``"pause"`` (default, the thesis's), ``"on_the_move"`` (settings ``"<safety>-move"``,
        ``[mission] reconfigure = "on_the_move"``, :mod:`mrs_convex.onthemove`) or
        ``"both"``; on the move needs the dynamic model (not with ``dynamics="off"``; with
        ``"both"`` only the dynamic settings get a ``-move`` twin).

    Returns
    -------
    CampaignResult

    Raises
    ------
    InvalidInputError
        On a bad argument (naming it), or a corrupt results file.
    CampaignError
        If Dask is needed but missing, or the scheduler cannot be reached.
    DependencyError
        With ``physics="mujoco"``, if MuJoCo is not installed here or on a Dask worker
        (``pip install "mrs_convex[physics]"``); raised before any mission runs.
    KeyboardInterrupt
        On Ctrl-C: the records written so far stay in ``results.jsonl`` (whole lines),
        queued missions are cancelled and the pool's workers stopped at once; a rerun
        with the same arguments resumes.
    """
    n_missions = _check_int("n_missions", n_missions, 1)
    seed = _check_int("seed", seed, 0)
    if safety not in SAFETY_SETTINGS:
        raise InvalidInputError(f"safety must be one of {sorted(SAFETY_SETTINGS)}, got {safety!r}")
    if dynamics not in DYNAMICS_SETTINGS:
        raise InvalidInputError(
            f"dynamics must be one of {sorted(DYNAMICS_SETTINGS)}, got {dynamics!r}"
        )
    if reconfigure not in RECONFIGURE_SETTINGS:
        raise InvalidInputError(
            f"reconfigure must be one of {sorted(RECONFIGURE_SETTINGS)}, got {reconfigure!r}"
        )
    if reconfigure == "on_the_move" and dynamics == "off":
        raise InvalidInputError(
            "reconfigure='on_the_move' needs the dynamic motion model (dynamics 'on' or 'both')"
        )
    if workers is None:
        workers = os.cpu_count() or 1
    workers = _check_int("workers", workers, 0)
    if max_in_flight is not None:
        max_in_flight = _check_int("max_in_flight", max_in_flight, 1)
    if escape is not None and escape not in ESCAPE_MODES:
        raise InvalidInputError(f"escape must be one of {list(ESCAPE_MODES)}, got {escape!r}")
    physics_info = _physics_setup(physics, runner)  # DependencyError before any mission
    if generator is None or runner is None:
        defaults = _default_generator_runner()
        generator = generator or defaults[0]
        runner = runner or defaults[1]
    if not callable(generator) or not callable(runner):
        raise InvalidInputError("generator and runner must be callables")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CampaignError(f"cannot create the campaign directory {str(out)!r}: {exc}") from exc
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"out_dir {str(out)!r} is not a directory")
    results_path = out / RESULTS_FILE
    if not resume and results_path.exists():
        results_path.unlink()
    ledger = _Ledger.scan(results_path, physics)
    if ledger.seeds - {seed}:
        raise InvalidInputError(
            f"{results_path} holds a campaign with seed(s) {sorted(ledger.seeds)}, not "
            f"{seed}; use another out_dir or resume=False"
        )
    settings = tuple(
        s + d + m
        for m in RECONFIGURE_SETTINGS[reconfigure]
        for d in DYNAMICS_SETTINGS[dynamics]
        for s in SAFETY_SETTINGS[safety]
        if not (m and d)  # on the move: dynamic settings only
    )
    skipped = sum(int(np.count_nonzero(ledger.done[s] < n_missions)) for s in settings)
    todo = len(settings) * n_missions - skipped
    if skipped:
        logger.info("resuming %s: %d mission(s) already done", results_path, skipped)

    ran = 0
    if todo:
        tasks = _pending_tasks(
            seed,
            n_missions,
            settings,
            ledger.done,
            generator,
            runner,
            logging.ERROR if quiet else None,
            physics,
            escape,
        )
        del ledger
        stream: Iterator[dict[str, Any]]
        if scheduler is not None:  # connect first: no results file for an unusable cluster
            client, owned = _dask_client(scheduler)
            if physics != "none":
                _check_cluster_physics(client, owned)
            stream = _iter_dask(tasks, client, owned, max_in_flight)
        else:
            stream = _iter_local(tasks, workers, max_in_flight)
        bar = _progress(todo, progress)
        try:
            with _open_results(results_path) as fh:
                for rec in stream:
                    fh.write(json.dumps(rec, sort_keys=True) + "\n")
                    fh.flush()
                    ran += 1
                    bar.update(1)
                    if rec["status"] == "error":
                        bar.write(
                            f"mission {rec['index']} (safety {rec['safety']}): "
                            f"{rec['error']['type']}: {rec['error']['message']}"
                        )
        finally:
            stream.close()  # an abandoned stream stops its workers now, not at exit
            bar.close()
    stats = _summarize_file(results_path, n_missions, settings)
    summary = {"settings": {s: st.result() for s, st in stats.items()}}
    summary["campaign"] = {
        "n_missions": n_missions,
        "seed": seed,
        "safety": list(settings),
        "escape": escape,
        "backend": "dask" if scheduler is not None else f"process pool ({workers} workers)",
        "ran": ran,
        "skipped": skipped,
        "physics": physics_info,
    }
    write_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2, sort_keys=True) + "\n")
    figures = _plot_stats(stats, out) if plots and stats else []
    return CampaignResult(out, summary, ran, skipped, figures, n_missions, settings)


def _physics_setup(physics: Any, runner: MissionRunner | None) -> dict[str, Any]:
    """Check the ``physics`` argument (and MuJoCo); the summary's description of the check."""
    if physics not in PHYSICS_ENGINES:
        raise InvalidInputError(f"physics must be one of {PHYSICS_ENGINES}, got {physics!r}")
    if physics == "none":
        return {"engine": "none"}
    import inspect

    from .params import DynamicsParams
    from .physics import ReplayThresholds, require_mujoco

    mujoco = require_mujoco()  # DependencyError naming pip install "mrs_convex[physics]"
    if runner is not None:
        try:
            params = inspect.signature(runner).parameters.values()
        except (TypeError, ValueError):  # a builtin without a signature: let it try
            params = None
        if params is not None and not any(
            p.name == "physics" or p.kind is inspect.Parameter.VAR_KEYWORD for p in params
        ):
            raise InvalidInputError(
                f"physics={physics!r} needs a runner that accepts a 'physics' keyword and "
                "returns mrs_convex.campaign.physics_metrics(...) of its mission; "
                f"{getattr(runner, '__name__', runner)!r} does not"
            )
    return {
        "engine": physics,
        "mujoco_version": str(mujoco.__version__),
        "thresholds": ReplayThresholds().as_dict(),
        "dynamics": DynamicsParams().as_dict(),
        "interpolation": "smooth",
    }


def _physics_probe() -> str | None:
    """Run on every Dask worker: ``None`` if MuJoCo imports there, else the error message."""
    try:
        from .physics import require_mujoco

        require_mujoco()
    except MrsConvexError as exc:
        return str(exc)
    return None


def _check_cluster_physics(client: Any, owned: bool) -> None:
    """Raise :class:`DependencyError` if a Dask worker cannot run the MuJoCo check."""
    from .exceptions import DependencyError

    try:
        answers = client.run(_physics_probe)
    except Exception as exc:
        if owned:
            client.close()
        raise CampaignError(
            f"cannot ask the Dask workers whether MuJoCo is installed: {exc}"
        ) from exc
    bad = {str(w): msg for w, msg in answers.items() if msg}
    if bad:
        if owned:
            client.close()
        first = next(iter(bad.values()))
        raise DependencyError(
            f"{len(bad)} of {len(answers)} Dask worker(s) cannot run the physics check "
            f"(e.g. {next(iter(bad))}): {first}",
            extra="physics",
        )


def _summarize_file(
    path: Path, n_missions: int, settings: Sequence[str]
) -> dict[str, _SettingStats]:
    """Aggregate the campaign's records in ``path`` in two streaming passes.

    The first pass (:class:`_Ledger`) finds the last record of each pair, the second
    aggregates those with ``index < n_missions`` and a safety setting in ``settings``
    -- the records :func:`load_records` would keep, without holding them.
    """
    keep = _Ledger.scan(path).keep
    stats = {s: _SettingStats() for s in ALL_SETTINGS if s in settings}
    for j, rec in enumerate(iter_records(path)):
        if j < keep.size and keep[j] and int(rec["index"]) < n_missions:
            st = stats.get(str(rec["safety"]))
            if st is not None:
                st.add(rec)
    return {s: st for s, st in stats.items() if st.n}


def _save_figure(fig: Any, path: Path) -> None:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    write_atomic(path, buf.getvalue())


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def write(self, s: str) -> None:
        logger.warning("%s", s)

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool) -> Any:
    if not enabled:
        return _NoBar()
    import sys

    from tqdm import tqdm

    return tqdm(total=total, file=sys.stderr, unit="mission", desc="campaign", dynamic_ncols=True)


# ---------------------------------------------------------------------------------------
# Aggregation, table, plots
# ---------------------------------------------------------------------------------------


def failure_class(record: Mapping[str, Any] | str | None) -> str:
    """The class of a failure, for counting alike failures.

    A campaign record that carries the mission's failure record (``failure_kind``, one of
    :data:`mrs_convex.events.FAILURE_KINDS`, and ``failure_stage``) is classified by
    kind: ``"transport: trapped"``, ``"reconfiguration: collision"``,
    ``"mission: goal_missed"`` (the stage's kind, without its waypoints).

    A bare reason (or an older record without ``failure_kind``) falls back to its text
    without numbers and robot lists:
    ``"transport II -> III failed: trapped: local minimum after 10 temporary targets"``
    becomes ``"transport II -> III failed: trapped"`` (lists ``[..]``, numbers ``#``).
    """
    if isinstance(record, Mapping):
        kind = record.get("failure_kind")
        if kind:
            stage = str(record.get("failure_stage") or "mission").split(" ")[0]
            return f"{stage}: {kind}"
        reason = record.get("failure")
    else:
        reason = record
    if not reason:
        return "(none)"
    text = re.sub(r"\[[^\]]*\]", "[..]", str(reason))
    text = re.sub(r"(?<![A-Za-z])[-+]?\d+(\.\d+)?(e[-+]?\d+)?", "#", text)
    return ":".join(text.split(":")[:2]).strip()[:100]


def _stats(values: Sequence[float]) -> dict[str, float | None]:
    """min / 5th percentile / median / max of the finite values (None when there are none)."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if v.size == 0:
        return {"min": None, "p5": None, "median": None, "max": None}
    return _clean(
        {
            "min": float(v.min()),
            "p5": float(np.percentile(v, 5)),
            "median": float(np.median(v)),
            "max": float(v.max()),
        }
    )


#: Status of a record's physics entry -> its counter in the summary (others: "errors").
_PHYSICS_STATUS = {"replayed": "replayed", "no motion": "no_motion", "not run": "not_run"}


class _SettingStats:
    """Running aggregate of one safety setting's records (what :func:`summarize` reports).

    Counts are kept as integers; the four per-mission values behind the percentiles
    (three minimum margins, the wall time) as ``array('d')``: 32 bytes per mission
    instead of the ~2 kB of a record.
    """

    _COUNTED = (
        "collision_steps",
        "outside_steps",
        "balance_loss_steps",
        "friction_steps",
        "zmp_steps",
        "drive_steps",
    )
    _MARGINS = ("min_clearance", "min_boundary", "min_balance")

    def __init__(self) -> None:
        import array

        self.n = 0
        self.status: Counter[str] = Counter()
        self.feasible = self.feasible_success = 0
        self.expected = self.expected_clean = self.expected_success = 0
        self.counted = {k: [0, 0] for k in self._COUNTED}  # [missions, steps]
        self.formation = [0, 0]  # [missions, total]
        self.interventions = 0
        self.mission_time = array.array("d")  # simulated time of each successful mission, s
        self.margins = {k: array.array("d") for k in self._MARGINS}
        self.wall = array.array("d")
        self.by_robots: dict[int, list[int]] = {}  # n -> [missions, successes]
        self.reasons: Counter[str] = Counter()
        self.error_types: Counter[Any] = Counter()
        # the physics check (records with a ``physics`` entry only)
        self.physics: Counter[str] = Counter()
        self.physics_slip = array.array("d")  # max slip of each replayed mission, m
        self.physics_tilt = array.array("d")  # max tilt, deg
        self.physics_wall = array.array("d")
        # on-the-move settings: what the faults did (transitions, see _transition_counts)
        self.moves: Counter[str] = Counter()
        # the physics counts of on-the-move missions, by what their faults did
        self.physics_moves: dict[str, Counter[str]] = {}
        self.physics_moves_slip: dict[str, float] = {}  # largest max slip of each, m

    def _add_physics(self, e: Mapping[str, Any], wall: Any, move: str | None = None) -> None:
        """Count one record's physics entry (see :func:`physics_metrics`).

        ``move``: ``"transition"`` / ``"fallback"`` for a mission that reconfigured on the
        move (:func:`_move_kind`), also counted in :attr:`physics_moves`; ``None`` otherwise.
        """
        c = self.physics
        c["checked"] += 1
        status = _PHYSICS_STATUS.get(str(e.get("status")), "errors")
        c[status] += 1
        if status == "replayed":
            verdict = {
                "holds": bool(e.get("holds")),
                "slips": e.get("t_slip") is not None,  # max slip > ReplayThresholds.slip
                "tilts": e.get("t_tilt") is not None,  # max tilt > ReplayThresholds.tilt
                "falls": bool(e.get("fell")),
                "lost_support": bool(e.get("lost_robots")),
            }
            for key, hit in verdict.items():
                c[key] += hit
            if move is not None:
                m = self.physics_moves.setdefault(move, Counter())
                m["replayed"] += 1
                for key, hit in verdict.items():
                    m[key] += hit
                if e.get("max_slip") is not None:
                    old = self.physics_moves_slip.get(move, 0.0)
                    self.physics_moves_slip[move] = max(old, float(e["max_slip"]))
            if e.get("max_slip") is not None:
                self.physics_slip.append(float(e["max_slip"]))
            if e.get("max_tilt") is not None:
                self.physics_tilt.append(float(e["max_tilt"]))
        if wall is not None:
            self.physics_wall.append(float(wall))

    def add(self, r: Mapping[str, Any]) -> None:
        """Count one record."""
        status = r["status"]
        self.n += 1
        self.status[status] += 1
        if r.get("expected_failure"):
            self.expected += 1
            err = r.get("error") or {}
            if status == "failure" or (status == "error" and err.get("package_error")):
                self.expected_clean += 1
            self.expected_success += status == "success"
        else:
            self.feasible += 1
            self.feasible_success += status == "success"
        for key in self._COUNTED:
            v = r.get(key) or 0
            self.counted[key][0] += v > 0
            self.counted[key][1] += int(v)
        f = r.get("formation_failures") or 0
        self.formation[0] += f > 0
        self.formation[1] += int(f)
        self.interventions += int(r.get("safety_interventions") or 0)
        if status == "success" and r.get("sim_time") is not None:
            self.mission_time.append(float(r["sim_time"]))
        for key in self._MARGINS:
            if r.get(key) is not None:
                self.margins[key].append(float(r[key]))
        if r.get("wall_time") is not None:
            self.wall.append(float(r["wall_time"]))
        if r.get("n_robots") is not None:
            g = self.by_robots.setdefault(int(r["n_robots"]), [0, 0])
            g[0] += 1
            g[1] += status == "success"
        if status == "failure":
            self.reasons[failure_class(r)] += 1
        if status == "error":
            self.error_types[(r.get("error") or {}).get("type")] += 1
        if _moves(str(r.get("safety", ""))):
            self.moves[_transition_outcome(r)] += 1
        entry = r.get("physics")
        if isinstance(entry, Mapping):
            self._add_physics(entry, r.get("physics_wall"), _move_kind(r))

    def result(self) -> dict[str, Any]:
        """The setting's summary (see :func:`summarize`)."""
        n, status, wall = self.n, self.status, np.asarray(self.wall, dtype=float)
        out = {
            "missions": n,
            "success": status.get("success", 0),
            "failure": status.get("failure", 0),
            "error": status.get("error", 0),
            "success_rate": status.get("success", 0) / n if n else None,
            "feasible_missions": self.feasible,
            "feasible_success_rate": (
                self.feasible_success / self.feasible if self.feasible else None
            ),
            "expected_failures": {
                "missions": self.expected,
                "failed_cleanly": self.expected_clean,
                "succeeded": self.expected_success,
            },
            "collisions": self._count("collision_steps"),
            "outside_object": self._count("outside_steps"),
            "balance_losses": self._count("balance_loss_steps"),
            "friction_over": self._count("friction_steps"),
            "zmp_over": self._count("zmp_steps"),
            "drive_over": self._count("drive_steps"),
            "mission_time_mean": (
                float(np.mean(self.mission_time)) if len(self.mission_time) else None
            ),
            "formation_failures": {"missions": self.formation[0], "total": self.formation[1]},
            "safety_interventions": self.interventions,
            "min_clearance": _stats(self.margins["min_clearance"]),
            "min_boundary": _stats(self.margins["min_boundary"]),
            "min_balance": _stats(self.margins["min_balance"]),
            "failure_reasons": dict(self.reasons.most_common()),
            "error_types": dict(self.error_types),
            "wall_time": {
                "total": float(sum(self.wall)),
                "mean": float(np.mean(wall)) if wall.size else None,
                "median": float(np.median(wall)) if wall.size else None,
                "max": float(wall.max()) if wall.size else None,
            },
            "success_by_robots": {
                str(k): {"missions": m, "success": ok, "rate": ok / m}
                for k, (m, ok) in sorted(self.by_robots.items())
            },
        }
        if self.moves:
            out["transitions"] = {k: int(self.moves[k]) for k in TRANSITION_OUTCOMES}
        if self.physics["checked"]:
            out["physics"] = self._physics_result()
        return out

    def _physics_result(self) -> dict[str, Any]:
        c, pw = self.physics, np.asarray(self.physics_wall, dtype=float)
        return {
            **{
                k: int(c[k])
                for k in (
                    "checked",
                    "replayed",
                    "no_motion",
                    "not_run",
                    "errors",
                    "holds",
                    "slips",
                    "tilts",
                    "falls",
                    "lost_support",
                )
            },
            "max_slip": _stats(self.physics_slip),
            "max_tilt": _stats(self.physics_tilt),
            "wall_time": {
                "total": float(pw.sum()),
                "mean": float(pw.mean()) if pw.size else None,
            },
            **(
                {
                    "on_the_move": {
                        kind: {
                            **{
                                k: int(m[k])
                                for k in ("replayed", "holds", "slips", "tilts", "falls",
                                          "lost_support")
                            },
                            "max_slip": self.physics_moves_slip.get(kind),
                        }
                        for kind, m in sorted(self.physics_moves.items())
                    }
                }
                if self.physics_moves
                else {}
            ),
        }  # fmt: skip

    def _count(self, key: str) -> dict[str, int]:
        missions, steps = self.counted[key]
        return {"missions": int(missions), "steps": int(steps)}


#: What the faults of an on-the-move record did (:func:`_transition_outcome`).
TRANSITION_OUTCOMES = ("on_the_move", "at_rest", "fell_back", "refused", "none")


def _transition_outcome(r: Mapping[str, Any]) -> str:
    """One of :data:`TRANSITION_OUTCOMES`, from a record's event counts.

    ``"on_the_move"``: a transition started and ended on the move (no fallback, no finish
    at rest); ``"at_rest"``: it ended at rest at its last waypoint and the robots left
    finished under the still object (``finish_at_rest``); ``"fell_back"``: it started,
    then stalled or its queue stuck (``pause_fallback``); ``"refused"``: on the move was
    refused at the fault (``pause_fallback`` only); ``"none"``: no fault tried (e.g.
    fewer than three survivors).
    """
    events = r.get("events") or {}
    if events.get("transition_start"):
        if events.get("pause_fallback"):
            return "fell_back"
        return "at_rest" if events.get("finish_at_rest") else "on_the_move"
    return "refused" if events.get("pause_fallback") else "none"


def _move_kind(r: Mapping[str, Any]) -> str | None:
    """What an on-the-move record's faults did: ``"transition"``, ``"fallback"`` or ``None``.

    ``"transition"``: at least one fault ran the on-the-move transition (an event
    ``transition_start``); ``"fallback"``: every on-the-move attempt fell back to the pause
    (``pause_fallback`` events only); ``None``: a record of a pause setting, or one whose
    faults never tried (e.g. fewer than three survivors, or a fault at the last waypoint).
    """
    if not _moves(str(r.get("safety", ""))):
        return None
    events = r.get("events") or {}
    if events.get("transition_start"):
        return "transition"
    if events.get("pause_fallback"):
        return "fallback"
    return None


def _accumulate(records: Iterable[Mapping[str, Any]]) -> dict[str, _SettingStats]:
    """Per-setting aggregates of ``records``, in the order on, off (present ones only)."""
    stats = {s: _SettingStats() for s in ALL_SETTINGS}
    for r in records:
        st = stats.get(r["safety"])
        if st is not None:
            st.add(r)
    return {s: st for s, st in stats.items() if st.n}


def summarize(records: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Aggregate campaign records per safety setting.

    For each setting: mission counts by status and the success rate (overall, and over
    the missions that leave at least three survivors); how the deliberately infeasible
    missions ended; collisions (steps with a robot centre within ``rho_c`` of an obstacle
    or failed robot), robots outside the object (steps with a boundary distance < 0) and
    balance losses (instants with the centroid outside the support hull), each as the
    number of missions concerned and the total number of steps; formation-solve failures;
    statistics of the minimum clearance, boundary and balance margins (m); failure reasons;
    error types; wall time (s); and the success rate by robot count.

    Records with a physics check (:func:`physics_metrics`) add ``physics``: how many were
    ``checked``, ``replayed``, had ``no_motion``, were ``not_run`` (the mission raised) or
    whose replay raised (``errors``); of the replayed ones, how many ``holds`` (slip <= 1
    cm, tilt <= 0.5 deg, no fall), ``slips`` (max slip > 1 cm), ``tilts`` (max tilt > 0.5
    deg), ``falls`` and ``lost_support`` (a robot lost contact while it should support);
    statistics of the max slip (m) and max tilt (deg); and the physics wall time (s). An
    on-the-move setting (``"on-move"``, ``"off-move"``) adds ``physics["on_the_move"]``:
    the same verdict counts (``replayed``, ``holds``, ``slips``, ``tilts``, ``falls``,
    ``lost_support``) and the largest ``max_slip`` (m), for the missions in which a
    transition ran (``"transition"``: an event ``transition_start``) and for those whose
    every attempt fell back to the pause (``"fallback"``: ``pause_fallback`` only); a
    mission whose faults never tried (fewer than three survivors, a fault at the last
    waypoint) is in neither.

    An on-the-move setting also has ``transitions``: how many records ran their transition
    on the move, ended it at rest at the last waypoint, fell back after starting, were
    refused at the fault, or never tried (:data:`TRANSITION_OUTCOMES`). With a pause
    setting and its on-the-move twin (``"on"`` and ``"on-move"``) the summary adds
    ``time_ratio["on-move / on"]``: the mission time on the move over the pause's, per
    mission that both finished with at least three survivors, as ``n``, ``median``,
    ``p25``, ``p75`` and the count ``at_most_0_8``, over the missions where a transition
    started (``transition``) and over all of them (``all``).

    The records are consumed one at a time (any iterable, e.g. :func:`iter_records`).

    Parameters
    ----------
    records
        Records as written by :func:`evaluate_mission`.

    Returns
    -------
    dict
        ``{"settings": {"on": {...}, "off": {...}}}`` and, for paired modes,
        ``"time_ratio"`` (JSON-able).
    """
    pairs: dict[str, dict[int, tuple[float, bool]]] = {}
    stats = _accumulate(_paired(records, pairs))
    out: dict[str, Any] = {"settings": {s: st.result() for s, st in stats.items()}}
    ratios = _time_ratios(pairs)
    if ratios:
        out["time_ratio"] = ratios
    return out


def _paired(
    records: Iterable[Mapping[str, Any]], pairs: dict[str, dict[int, tuple[float, bool]]]
) -> Iterator[Mapping[str, Any]]:
    """Pass ``records`` through, keeping (sim_time, transition started) of every success
    with at least three survivors per setting and index (16 bytes a mission)."""
    for r in records:
        if r.get("success") and (r.get("n_survivors") or 0) >= 3 and r.get("sim_time"):
            started = bool((r.get("events") or {}).get("transition_start"))
            pairs.setdefault(r["safety"], {})[int(r["index"])] = (float(r["sim_time"]), started)
        yield r


def _time_ratios(pairs: Mapping[str, Mapping[int, tuple[float, bool]]]) -> dict[str, Any]:
    """Per pause setting with an on-the-move twin (``"on"`` / ``"on-move"``): the mission
    time on the move over the pause's, on the missions both finished with >= 3 survivors
    (issue 16's measure): over those where a transition started and over all of them."""
    out: dict[str, Any] = {}
    for base in ("on", "off"):
        pause, move = pairs.get(base), pairs.get(f"{base}-move")
        if not pause or not move:
            continue
        both = sorted(set(pause) & set(move))
        q = np.array([move[i][0] / pause[i][0] for i in both])
        tr = np.array([move[i][1] for i in both], dtype=bool)

        def stats(x: FloatArray) -> dict[str, Any]:
            if not x.size:
                return {"n": 0, "median": None, "p25": None, "p75": None, "at_most_0_8": 0}
            p25, med, p75 = (float(v) for v in np.percentile(x, [25, 50, 75]))
            return {
                "n": int(x.size),
                "median": med,
                "p25": p25,
                "p75": p75,
                "at_most_0_8": int(np.sum(x <= 0.8)),
            }

        out[f"{base}-move / {base}"] = {"transition": stats(q[tr]), "all": stats(q)}
    return out


def _fmt(value: Any, spec: str = ".3f") -> str:
    return "-" if value is None else format(value + 0.0, spec)  # + 0.0: no "-0.0000"


_NONE = {"missions": "-", "steps": "-"}


def format_summary(summary: Mapping[str, Any]) -> str:
    """The summary as a plain-text table, one column per safety setting."""
    settings = summary.get("settings", {})
    names = list(settings)
    rows: list[tuple[str, Callable[[Mapping[str, Any]], str]]] = [
        ("missions", lambda s: str(s["missions"])),
        ("success rate", lambda s: _fmt(s["success_rate"])),
        ("success rate (>= 3 survivors)", lambda s: _fmt(s["feasible_success_rate"])),
        ("success / failure / error", lambda s: f"{s['success']}/{s['failure']}/{s['error']}"),
        (
            "< 3 survivors: failed cleanly",
            lambda s: (
                f"{s['expected_failures']['failed_cleanly']}/{s['expected_failures']['missions']}"
            ),
        ),
        ("collisions (missions/steps)", lambda s: "{missions}/{steps}".format(**s["collisions"])),
        (
            "robot outside object (missions/steps)",
            lambda s: "{missions}/{steps}".format(**s["outside_object"]),
        ),
        (
            "balance lost (missions/instants)",
            lambda s: "{missions}/{steps}".format(**s["balance_losses"]),
        ),
        (
            "|a| > mu g (missions/steps)",
            lambda s: "{missions}/{steps}".format(**s.get("friction_over", _NONE)),
        ),
        (
            "ZMP outside support (missions/steps)",
            lambda s: "{missions}/{steps}".format(**s.get("zmp_over", _NONE)),
        ),
        (
            "|a| > drive limit (missions/steps)",
            lambda s: "{missions}/{steps}".format(**s.get("drive_over", _NONE)),
        ),
        (
            "mean mission time (successes) [s]",
            lambda s: _fmt(s.get("mission_time_mean"), ".2f"),
        ),
        ("formation solve failures", lambda s: str(s["formation_failures"]["total"])),
        ("min clearance - rho_c [m]", lambda s: _fmt(s["min_clearance"]["min"], "+.4f")),
        ("min boundary distance [m]", lambda s: _fmt(s["min_boundary"]["min"], "+.4f")),
        ("min balance margin [m]", lambda s: _fmt(s["min_balance"]["min"], "+.4f")),
        ("safety interventions (steps)", lambda s: str(s["safety_interventions"])),
        (
            "wall time total / mean [s]",
            lambda s: "{:.1f} / {:.3f}".format(
                s["wall_time"]["total"], s["wall_time"]["mean"] or 0.0
            ),
        ),
    ]
    if any("physics" in settings[n] for n in names):

        def phys(get: Callable[[Mapping[str, Any]], str]) -> Callable[[Mapping[str, Any]], str]:
            return lambda s: get(s["physics"]) if "physics" in s else "-"

        rows += [
            (
                "physics: replayed/no motion/not run/err",
                phys(lambda p: f"{p['replayed']}/{p['no_motion']}/{p['not_run']}/{p['errors']}"),
            ),
            ("physics: holds (missions)", phys(lambda p: str(p["holds"]))),
            ("physics: slip > 1 cm (missions)", phys(lambda p: str(p["slips"]))),
            ("physics: tilt > 0.5 deg (missions)", phys(lambda p: str(p["tilts"]))),
            ("physics: fell (missions)", phys(lambda p: str(p["falls"]))),
            ("physics: lost a support (missions)", phys(lambda p: str(p["lost_support"]))),
            (
                "physics: median max slip [mm]",
                phys(
                    lambda p: _fmt(
                        None if p["max_slip"]["median"] is None else 1e3 * p["max_slip"]["median"],
                        ".1f",
                    )
                ),
            ),
            (
                "physics: median max tilt [deg]",
                phys(lambda p: _fmt(p["max_tilt"]["median"], ".2f")),
            ),
            (
                "physics wall total / mean [s]",
                phys(
                    lambda p: "{:.1f} / {:.3f}".format(
                        p["wall_time"]["total"], p["wall_time"]["mean"] or 0.0
                    )
                ),
            ),
        ]
        if any("on_the_move" in settings[n].get("physics", {}) for n in names):

            def moved(kind: str) -> Callable[[Mapping[str, Any]], str]:
                def get(p: Mapping[str, Any]) -> str:
                    m = p.get("on_the_move", {}).get(kind)
                    if m is None:
                        return "-"
                    slip = "-" if m["max_slip"] is None else f"{1e3 * m['max_slip']:.1f}"
                    return (
                        f"{m['holds']}/{m['replayed']} {m['slips']}/{m['tilts']}/{m['falls']} "
                        f"{slip}"
                    )

                return phys(get)

            rows += [
                ("physics on the move: held/replayed s/t/f max mm", lambda s: ""),
                ("  missions with a transition", moved("transition")),
                ("  missions that fell back to the pause", moved("fallback")),
            ]
    if any("transitions" in settings[n] for n in names):

        def moves(s: Mapping[str, Any]) -> str:
            t = s.get("transitions")
            if t is None:
                return "-"
            return "/".join(str(t[k]) for k in TRANSITION_OUTCOMES[:4])

        rows.append(("on the move: moving/at rest/fell back/refused", moves))
    width = max(len(r[0]) for r in rows)
    cols = [f"safety {n}" for n in names]
    colw = max([len(c) for c in cols] + [12])
    lines = [" " * width + "  " + "  ".join(c.rjust(colw) for c in cols)]
    for label, get in rows:
        lines.append(
            label.ljust(width) + "  " + "  ".join(get(settings[n]).rjust(colw) for n in names)
        )
    for pair, r in summary.get("time_ratio", {}).items():
        tr, every = r["transition"], r["all"]
        lines.append(
            f"mission time {pair} (both succeeded, >= 3 survivors): median "
            f"{_fmt(tr['median'])} where a transition started (n = {tr['n']}, quartiles "
            f"{_fmt(tr['p25'])} / {_fmt(tr['p75'])}, {tr['at_most_0_8']} <= 0.8); "
            f"{_fmt(every['median'])} over every mission (n = {every['n']})"
        )
    return "\n".join(lines)


def plot_campaign(
    records: Iterable[Mapping[str, Any]], out_dir: str | os.PathLike[str]
) -> list[Path]:
    """Histograms of the minimum margins and success rate by robot count, as PNG files.

    With physics checks in the records, also ``physics.png``: histograms of each
    replayed mission's max slip and max tilt (log scale, the 1 cm / 0.5 deg thresholds
    marked) and the missions that slipped, tilted, fell or held, per setting.

    Parameters
    ----------
    records
        Campaign records (consumed one at a time).
    out_dir
        Directory for ``margins.png``, ``success_by_robots.png`` (and ``physics.png``).

    Returns
    -------
    list of Path
        The files written.
    """
    return _plot_stats(_accumulate(records), Path(out_dir))


def _plot_stats(stats: Mapping[str, _SettingStats], out: Path) -> list[Path]:
    """The figures of :func:`plot_campaign` from per-setting aggregates."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    settings = list(stats)
    colors = {
        "on": "tab:blue",
        "off": "tab:orange",
        "on-kinematic": "tab:green",
        "on-move": "tab:purple",
        "off-move": "tab:brown",
        "off-kinematic": "tab:red",
    }
    paths: list[Path] = []

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, key, title in zip(
        axes,
        ("min_clearance", "min_boundary", "min_balance"),
        (
            "min clearance to obstacles - rho_c [m]",
            "min robot distance inside object [m]",
            "min balance margin [m]",
        ),
        strict=True,
    ):
        data = {s: np.asarray(stats[s].margins[key], dtype=float) for s in settings}
        allv = [v for v in data.values() if v.size]
        if allv:
            lo = min(float(v.min()) for v in allv)
            hi = max(float(v.max()) for v in allv)
            bins = np.linspace(lo, hi if hi > lo else lo + 1e-3, 31)
            for s in settings:
                if data[s].size:
                    ax.hist(data[s], bins=bins, alpha=0.55, color=colors[s], label=f"safety {s}")
        ax.axvline(0.0, color="k", lw=0.8, ls="--")
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("missions")
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "margins.png")
    _save_figure(fig, paths[-1])
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    width = 0.8 / max(len(settings), 1)
    for j, s in enumerate(settings):
        groups = stats[s].result()["success_by_robots"]
        xs = np.array([int(k) for k in groups], dtype=float)
        ax.bar(
            xs + (j - (len(settings) - 1) / 2) * width,
            [g["rate"] for g in groups.values()],
            width=width,
            color=colors[s],
            label=f"safety {s}",
        )
    ax.set_xlabel("robots")
    ax.set_ylabel("success rate")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "success_by_robots.png")
    _save_figure(fig, paths[-1])
    plt.close(fig)
    if any(stats[s].physics["checked"] for s in settings):
        paths.append(_plot_physics(stats, out, colors))
    return paths


def _plot_physics(stats: Mapping[str, _SettingStats], out: Path, colors: Mapping[str, str]) -> Path:
    """``physics.png``: max slip / max tilt histograms and the physics counts per setting."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter

    from .physics import ReplayThresholds

    th = ReplayThresholds()
    settings = [s for s in stats if stats[s].physics["checked"]]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, attr, limit, scale, unit, title in (
        (axes[0], "physics_slip", th.slip * 1e3, 1e3, "mm", "max slip of the object [mm]"),
        (axes[1], "physics_tilt", th.tilt, 1.0, "deg", "max tilt of the object [deg]"),
    ):
        data = {s: np.asarray(getattr(stats[s], attr), dtype=float) * scale for s in settings}
        allv = np.concatenate([v for v in data.values()] + [np.zeros(0)])
        allv = allv[allv > 0]
        if allv.size:
            lo, hi = min(float(allv.min()), limit) / 2, max(float(allv.max()), limit) * 2
            bins = np.geomspace(lo, hi, 31)
            for s in settings:
                v = np.clip(data[s], lo, None)
                if v.size:
                    ax.hist(v, bins=bins, alpha=0.55, color=colors[s], label=f"safety {s}")
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())  # no overlapping minor labels
        ax.axvline(limit, color="k", lw=0.8, ls="--", label=f"threshold {limit:g} {unit}")
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("replayed missions")
        ax.legend(fontsize=8)
    ax = axes[2]
    keys = ("holds", "slips", "tilts", "falls", "lost_support")
    labels = ("holds", "slip > 1 cm", "tilt > 0.5°", "fell", "lost support")
    width = 0.8 / max(len(settings), 1)
    xs = np.arange(len(keys), dtype=float)
    for j, s in enumerate(settings):
        c = stats[s].physics
        ax.bar(
            xs + (j - (len(settings) - 1) / 2) * width,
            [c[k] for k in keys],
            width=width,
            color=colors[s],
            label=f"safety {s} ({c['replayed']} replayed)",
        )
    ax.set_xticks(xs, labels, fontsize=8)
    ax.set_ylabel("missions")
    ax.set_title("MuJoCo replay of every mission", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "physics.png"
    _save_figure(fig, path)
    plt.close(fig)
    return path
