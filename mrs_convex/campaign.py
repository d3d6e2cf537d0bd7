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
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import math
import os
import re
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import InvalidInputError, MrsConvexError
from .fileio import write_atomic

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
    "load_records",
    "mission_metrics",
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

#: File names inside the campaign directory.
RESULTS_FILE = "results.jsonl"
SUMMARY_FILE = "summary.json"

#: How long to wait for a Dask scheduler to answer.
DASK_CONNECT_TIMEOUT = "10s"

#: Record fields that depend on the machine, not on the mission (left out of comparisons).
NONDETERMINISTIC_FIELDS = frozenset({"wall_time", "worker"})

#: A mission runner: (mission spec, safety on?) -> metrics mapping (see :func:`evaluate_mission`).
MissionRunner = Callable[[Mapping[str, Any], bool], Mapping[str, Any]]
#: A mission generator: (seed, index) -> mission spec (a JSON-able dict).
MissionGenerator = Callable[[int, int], dict[str, Any]]


class CampaignError(MrsConvexError, RuntimeError):
    """A campaign could not run: missing Dask extra, unreachable scheduler, unusable DIR."""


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
    """

    seed: int
    index: int
    safety: str
    generator: MissionGenerator
    runner: MissionRunner
    log_level: int | None = logging.ERROR


#: Metric fields a runner may return, with the value used when it does not.
_METRIC_DEFAULTS: dict[str, Any] = {
    "success": False,
    "failure": None,
    "min_clearance": None,
    "min_boundary": None,
    "min_balance": None,
    "collision_steps": 0,
    "outside_steps": 0,
    "balance_loss_steps": 0,
    "formation_failures": 0,
    "steps": 0,
    "sim_time": None,
    "safety_interventions": 0,
    "events": {},
}


def _clean(value: Any) -> Any:
    """JSON-able, deterministic form: numpy scalars to Python, non-finite floats to None."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        return round(v, 10) if math.isfinite(v) else None
    return value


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
    :mod:`mrs_convex.formation` counts as a formation-solve failure) and ``wall_time`` (s).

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
        record.update(_spec_summary(spec))
        out = task.runner(spec, task.safety == "on")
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
    * ``safety_interventions``: steps at which the safety filter changed the command.

    The minima are margins, m: ``min_clearance`` is the smallest centre distance minus
    rho_c (< 0: a collision), ``min_boundary`` the smallest inward boundary distance,
    ``min_balance`` the smallest depth of the centroid in the support hull. A violation
    is a margin below ``-MARGIN_TOL``.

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

    steps = collisions = outside = balance = interventions = 0
    clear, bound, bal = [math.inf], [math.inf], [math.inf]
    rho = {
        "reconfiguration": float(result.params["reposition"]["rho_c"]),
        "transport": float(result.params["transport"]["rho_c"]),
    }
    for stage in result.stages:
        res = stage.result
        if stage.kind == "reconfiguration":
            for move in res.moves.values():
                c = np.asarray(move.clearance, dtype=float) - rho["reconfiguration"]
                b = np.asarray(move.boundary, dtype=float)
                h = np.asarray(move.balance, dtype=float)
                steps += c.size
                collisions += int(np.sum(c < -MARGIN_TOL))
                outside += int(np.sum(b < -MARGIN_TOL))
                balance += int(np.sum(h < -MARGIN_TOL))
                interventions += int(np.sum(np.asarray(move.safety_changed, dtype=bool)))
                for arr, acc in ((c, clear), (b, bound), (h, bal)):
                    if arr.size:
                        acc.append(float(np.min(arr)))
            bound.append(float(res.min_boundary_margin))
            bal.append(float(res.min_balance_margin))
        elif stage.kind == "transport":
            c = np.asarray(res.clearance, dtype=float) - rho["transport"]
            n_t = c.size
            steps += n_t
            collisions += int(np.sum(c < -MARGIN_TOL))
            if res.safety_changed is not None:
                interventions += int(np.sum(np.asarray(res.safety_changed, dtype=bool)))
            # a rigid translation: boundary distances and the support hull's depth are
            # those of the first step at every step
            q0 = np.asarray(res.robots[0], dtype=float)
            b0 = float(np.min(res.polygon0.boundary_distance(q0)))
            h0 = float(hull_margin(res.polygon0.centroid, q0))
            outside += n_t if b0 < -MARGIN_TOL else 0
            balance += n_t if h0 < -MARGIN_TOL else 0
            if n_t:
                clear.append(float(np.min(c)))
            bound.append(b0)
            bal.append(h0)
    # the configurations measured by the mission itself (start, after faults)
    bound.append(float(result.min_boundary_margin))
    bal.append(float(result.min_balance_margin))
    events = Counter(e.kind for e in result.events)
    return {
        "success": bool(result.success),
        "failure": result.failure,
        "min_clearance": min(clear),
        "min_boundary": min(bound),
        "min_balance": min(bal),
        "collision_steps": collisions,
        "outside_steps": outside,
        "balance_loss_steps": balance,
        "steps": steps,
        "sim_time": float(result.t_end),
        "safety_interventions": interventions,
        "events": dict(sorted(events.items())),
    }


def run_mission_spec(spec: Mapping[str, Any], safety: bool) -> dict[str, Any]:
    """The default campaign runner: run a :func:`generate_mission` spec, return metrics.

    Parameters
    ----------
    spec
        ``{"scenario": {...}, ...}``; the scenario document is validated by
        :meth:`mrs_convex.scenario.Scenario.from_dict` and run by
        :func:`mrs_convex.scenario.run_scenario`.
    safety
        Run with the QP safety layer on (``True``) or off.

    Returns
    -------
    dict
        :func:`mission_metrics` of the mission.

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
    scenario = Scenario.from_dict(spec["scenario"])
    run = run_scenario(scenario, safety=bool(safety))
    return mission_metrics(run.result)


def _default_generator_runner() -> tuple[MissionGenerator, MissionRunner]:
    return generate_mission, run_mission_spec


# ---------------------------------------------------------------------------------------
# Streaming to disk, resuming
# ---------------------------------------------------------------------------------------


def load_records(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Read a ``results.jsonl`` file; a torn last line (an interrupted write) is ignored.

    Parameters
    ----------
    path
        The JSON-lines file, or the campaign directory holding ``results.jsonl``.

    Returns
    -------
    list of dict
        The records, in file order; a later record for the same ``(index, safety)``
        replaces an earlier one.

    Raises
    ------
    InvalidInputError
        If a line other than the last is not a JSON object with ``index`` and ``safety``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / RESULTS_FILE
    if not p.exists():
        return []
    lines = p.read_text(encoding="utf-8").splitlines()
    records: dict[tuple[int, str], dict[str, Any]] = {}
    for lineno, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            key = (int(rec["index"]), str(rec["safety"]))
        except (ValueError, KeyError, TypeError) as exc:
            if lineno == len(lines):
                logger.warning("%s: ignoring a torn last line (interrupted write)", p)
                continue
            raise InvalidInputError(
                f"{p}: line {lineno} is not a campaign record ({exc}); remove it or use a new DIR"
            ) from exc
        records[key] = rec
    return list(records.values())


def _open_results(path: Path) -> Any:
    """Open ``results.jsonl`` for appending, first cutting a torn last line (no newline)."""
    if path.exists():
        with path.open("rb+") as fh:
            data = fh.read()
            if data and not data.endswith(b"\n"):
                cut = data.rfind(b"\n") + 1
                fh.seek(cut)
                fh.truncate()
    return path.open("a", encoding="utf-8")


# ---------------------------------------------------------------------------------------
# Executors
# ---------------------------------------------------------------------------------------


def _iter_local(tasks: Sequence[MissionTask], workers: int) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` as they finish, from a process pool (or in-process if 0)."""
    if workers == 0:
        for task in tasks:
            yield evaluate_mission(task)
        return
    pool = cf.ProcessPoolExecutor(max_workers=workers)
    try:
        futures = {pool.submit(evaluate_mission, t): t for t in tasks}
        for fut in cf.as_completed(futures):
            yield _result_or_error(futures[fut], fut)
    finally:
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


def _iter_dask(tasks: Sequence[MissionTask], client: Any, owned: bool) -> Iterator[dict[str, Any]]:
    """Records of ``tasks`` as they finish on a Dask cluster (closes ``client`` if owned)."""
    from dask.distributed import as_completed

    try:
        futures = {}
        for t in tasks:
            fut = client.submit(
                evaluate_mission, t, pure=False, key=f"mrs-mission-{t.seed}-{t.index}-{t.safety}"
            )
            futures[fut.key] = (t, fut)
        for fut in as_completed([f for _, f in futures.values()]):
            yield _result_or_error(futures[fut.key][0], fut)
            fut.release()
    finally:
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
    records
        Every record of the campaign (resumed and new), sorted by ``(safety, index)``.
    summary
        :func:`summarize` of ``records``.
    ran, skipped
        How many ``(index, safety)`` pairs ran now, and how many were already on disk.
    plots
        Paths of the figures written (empty with ``plots=False``).
    """

    out_dir: Path
    records: list[dict[str, Any]]
    summary: dict[str, Any]
    ran: int
    skipped: int
    plots: list[Path] = field(default_factory=list)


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
) -> CampaignResult:
    """Run a Monte Carlo fault campaign (ch. 5's mission, randomised) and aggregate it.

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
        Address of an existing Dask scheduler, or a :class:`dask.distributed.Client`.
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

    Returns
    -------
    CampaignResult

    Raises
    ------
    InvalidInputError
        On a bad argument (naming it), or a corrupt results file.
    CampaignError
        If Dask is needed but missing, or the scheduler cannot be reached.
    """
    n_missions = _check_int("n_missions", n_missions, 1)
    seed = _check_int("seed", seed, 0)
    if safety not in SAFETY_SETTINGS:
        raise InvalidInputError(f"safety must be one of {sorted(SAFETY_SETTINGS)}, got {safety!r}")
    if workers is None:
        workers = os.cpu_count() or 1
    workers = _check_int("workers", workers, 0)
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
    previous = load_records(results_path)
    seeds_on_disk = {int(r.get("seed", seed)) for r in previous}
    if seeds_on_disk - {seed}:
        raise InvalidInputError(
            f"{results_path} holds a campaign with seed(s) {sorted(seeds_on_disk)}, not "
            f"{seed}; use another out_dir or resume=False"
        )
    done = {
        (int(r["index"]), str(r["safety"]))
        for r in previous
        if not (r.get("error") or {}).get("infrastructure")
    }
    settings = SAFETY_SETTINGS[safety]
    tasks = [
        MissionTask(seed, i, s, generator, runner, logging.ERROR if quiet else None)
        for s in settings
        for i in range(n_missions)
        if (i, s) not in done
    ]
    skipped = len(settings) * n_missions - len(tasks)
    if skipped:
        logger.info("resuming %s: %d mission(s) already done", results_path, skipped)

    new: list[dict[str, Any]] = []
    if tasks:
        if scheduler is not None:  # connect first: no results file for an unusable cluster
            stream = _iter_dask(tasks, *_dask_client(scheduler))
        else:
            stream = _iter_local(tasks, workers)
        bar = _progress(len(tasks), progress)
        try:
            with _open_results(results_path) as fh:
                for rec in stream:
                    fh.write(json.dumps(rec, sort_keys=True) + "\n")
                    fh.flush()
                    new.append(rec)
                    bar.update(1)
                    if rec["status"] == "error":
                        bar.write(
                            f"mission {rec['index']} (safety {rec['safety']}): "
                            f"{rec['error']['type']}: {rec['error']['message']}"
                        )
        finally:
            bar.close()
    wanted = {(i, s) for s in settings for i in range(n_missions)}
    records = [r for r in load_records(results_path) if (r["index"], r["safety"]) in wanted]
    records.sort(key=lambda r: (settings.index(r["safety"]), r["index"]))
    summary = summarize(records)
    summary["campaign"] = {
        "n_missions": n_missions,
        "seed": seed,
        "safety": list(settings),
        "backend": "dask" if scheduler is not None else f"process pool ({workers} workers)",
        "ran": len(new),
        "skipped": skipped,
    }
    write_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2, sort_keys=True) + "\n")
    figures = plot_campaign(records, out) if plots and records else []
    return CampaignResult(out, records, summary, len(new), skipped, figures)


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


def failure_class(reason: str | None) -> str:
    """A failure reason without its numbers and robot lists, for counting alike failures.

    ``"transport II -> III failed: trapped: local minimum after 10 temporary targets"``
    becomes ``"transport II -> III failed: trapped"``; robot lists become ``[..]`` and
    numbers ``#``.
    """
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


def _summarize_setting(rs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    n = len(rs)
    status = Counter(r["status"] for r in rs)
    feasible = [r for r in rs if not r.get("expected_failure")]
    expected = [r for r in rs if r.get("expected_failure")]
    wall = [r["wall_time"] for r in rs if r.get("wall_time") is not None]

    def count(key: str) -> dict[str, int]:
        return {
            "missions": sum(1 for r in rs if (r.get(key) or 0) > 0),
            "steps": int(sum(r.get(key) or 0 for r in rs)),
        }

    by_robots: dict[str, dict[str, Any]] = {}
    for nr in sorted({r["n_robots"] for r in rs if r.get("n_robots") is not None}):
        group = [r for r in rs if r.get("n_robots") == nr]
        ok = sum(1 for r in group if r["status"] == "success")
        by_robots[str(nr)] = {"missions": len(group), "success": ok, "rate": ok / len(group)}
    reasons = Counter(failure_class(r["failure"]) for r in rs if r["status"] == "failure")

    return {
        "missions": n,
        "success": status.get("success", 0),
        "failure": status.get("failure", 0),
        "error": status.get("error", 0),
        "success_rate": status.get("success", 0) / n if n else None,
        "feasible_missions": len(feasible),
        "feasible_success_rate": (
            sum(1 for r in feasible if r["status"] == "success") / len(feasible)
            if feasible
            else None
        ),
        "expected_failures": {
            "missions": len(expected),
            "failed_cleanly": sum(
                1
                for r in expected
                if r["status"] == "failure"
                or (r["status"] == "error" and (r.get("error") or {}).get("package_error"))
            ),
            "succeeded": sum(1 for r in expected if r["status"] == "success"),
        },
        "collisions": count("collision_steps"),
        "outside_object": count("outside_steps"),
        "balance_losses": count("balance_loss_steps"),
        "formation_failures": {
            "missions": sum(1 for r in rs if (r.get("formation_failures") or 0) > 0),
            "total": int(sum(r.get("formation_failures") or 0 for r in rs)),
        },
        "safety_interventions": int(sum(r.get("safety_interventions") or 0 for r in rs)),
        "min_clearance": _stats([r.get("min_clearance") for r in rs]),
        "min_boundary": _stats([r.get("min_boundary") for r in rs]),
        "min_balance": _stats([r.get("min_balance") for r in rs]),
        "failure_reasons": dict(reasons.most_common()),
        "error_types": dict(
            Counter((r.get("error") or {}).get("type") for r in rs if r["status"] == "error")
        ),
        "wall_time": {
            "total": float(sum(wall)),
            "mean": float(np.mean(wall)) if wall else None,
            "median": float(np.median(wall)) if wall else None,
            "max": float(max(wall)) if wall else None,
        },
        "success_by_robots": by_robots,
    }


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

    Parameters
    ----------
    records
        Records as written by :func:`evaluate_mission`.

    Returns
    -------
    dict
        ``{"settings": {"on": {...}, "off": {...}}}`` (JSON-able).
    """
    rs = list(records)
    order = [s for s in ("on", "off") if any(r["safety"] == s for r in rs)]
    return {"settings": {s: _summarize_setting([r for r in rs if r["safety"] == s]) for s in order}}


def _fmt(value: Any, spec: str = ".3f") -> str:
    return "-" if value is None else format(value + 0.0, spec)  # + 0.0: no "-0.0000"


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
    width = max(len(r[0]) for r in rows)
    cols = [f"safety {n}" for n in names]
    colw = max([len(c) for c in cols] + [12])
    lines = [" " * width + "  " + "  ".join(c.rjust(colw) for c in cols)]
    for label, get in rows:
        lines.append(
            label.ljust(width) + "  " + "  ".join(get(settings[n]).rjust(colw) for n in names)
        )
    return "\n".join(lines)


def plot_campaign(
    records: Sequence[Mapping[str, Any]], out_dir: str | os.PathLike[str]
) -> list[Path]:
    """Histograms of the minimum margins and success rate by robot count, as PNG files.

    Parameters
    ----------
    records
        Campaign records.
    out_dir
        Directory for ``margins.png`` and ``success_by_robots.png``.

    Returns
    -------
    list of Path
        The files written.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    settings = [s for s in ("on", "off") if any(r["safety"] == s for r in records)]
    colors = {"on": "tab:blue", "off": "tab:orange"}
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
        data = {
            s: [r[key] for r in records if r["safety"] == s and r.get(key) is not None]
            for s in settings
        }
        allv = [v for vs in data.values() for v in vs]
        if allv:
            lo, hi = min(allv), max(allv)
            bins = np.linspace(lo, hi if hi > lo else lo + 1e-3, 31)
            for s in settings:
                if data[s]:
                    ax.hist(data[s], bins=bins, alpha=0.55, color=colors[s], label=f"safety {s}")
        ax.axvline(0.0, color="k", lw=0.8, ls="--")
        ax.set_title(title, fontsize=9)
        ax.set_ylabel("missions")
        ax.legend(fontsize=8)
    fig.tight_layout()
    paths.append(out / "margins.png")
    _save_figure(fig, paths[-1])
    plt.close(fig)

    summary = summarize(records)["settings"]
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    width = 0.8 / max(len(settings), 1)
    for j, s in enumerate(settings):
        groups = summary[s]["success_by_robots"]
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
    return paths
