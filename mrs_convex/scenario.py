"""Scenario files (TOML) -> typed, validated objects, and running them.

A scenario file describes one simulated run: the object, the robots, the obstacles and
what to run -- the whole mission of chapter 5, or a single stage (an optimal formation,
Sec. 2.3; a reconfiguration, Sec. 3.7; a transport, Sec. 4.3). The complete format is in
the README (``## Scenario files``); in short::

    name = "demo"
    kind = "mission"            # "formation" | "reconfiguration" | "transport" | "mission"
    safety = true               # or a [safety] table of SafetyParams fields
    dynamics = true             # or a [dynamics] table of DynamicsParams fields

    [object]
    vertices = [[0, 0], [4, 0], [4, 3], [0, 3]]

    [robots]
    count = 6                   # optimal formation (Eq. 2.12) ... or positions = [[x, y], ...]

    [[obstacles]]
    label = "A"
    position = [7, 1.5]

    [[waypoints]]
    label = "I"
    position = [2, 1.5]
    [[waypoints]]
    label = "II"
    position = [12, 1.5]

    [[faults]]
    robots = [2, 5]
    at_waypoint = "II"          # a label or an index; or at_time = 1.5 (s)

    [transport]                 # parameter overrides by thesis name, per stage
    k_att = 15

Every problem raises :class:`~mrs_convex.exceptions.ScenarioError` whose ``key`` is the
dotted path of the offending key and whose message names the bad value and what was
expected. Unknown keys are errors.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import tomllib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import InvalidInputError, ScenarioError
from .geometry import ConvexPolygon, Obstacle
from .mission import Fault, Waypoint
from .params import DynamicsParams, FormationParams, IAPFParams, MotionParams, SafetyParams

__all__ = ["SCENARIO_KINDS", "Scenario", "ScenarioRun", "load_scenario", "run_scenario"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: What a scenario can run, and what it means.
SCENARIO_KINDS: dict[str, str] = {
    "formation": "the optimal formation of robots.count robots (Eq. 2.12, Sec. 2.3)",
    "reconfiguration": "robots.failed fail; the survivors reconfigure (Sec. 3.1-3.7)",
    "transport": "the MRS carries the object through the waypoints (ch. 4)",
    "mission": "formation, transport legs, faults and reconfigurations (ch. 5)",
}

_TOP_KEYS = (
    "name",
    "description",
    "kind",
    "safety",
    "dynamics",
    "object",
    "robots",
    "obstacles",
    "waypoints",
    "faults",
    "formation",
    "reposition",
    "transport",
    "motion",
    "mission",
)
_SOLVER_KEYS = {"method": str, "backend": str, "starts": int, "seed": int}
_ROMAN = ("I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X", "XI", "XII")


# -- typed readers (each raises ScenarioError naming the key) ------------------------------


def _type_name(value: Any) -> str:
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "an array",
        dict: "a table",
    }.get(type(value), type(value).__name__)


def _fail(key: str, value: Any, expected: str) -> ScenarioError:
    shown = repr(value)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    return ScenarioError(f"{key}: expected {expected}, got {shown} ({_type_name(value)})", key)


def _table(data: Mapping[str, Any], key: str, allowed: tuple[str, ...] | set[str]) -> None:
    if not isinstance(data, dict):
        raise _fail(key, data, "a table")
    unknown = sorted(str(k) for k in set(data) - set(allowed))
    if unknown:
        name = f"{key}.{unknown[0]}" if key else unknown[0]
        raise ScenarioError(
            f"unknown key {name!r}; allowed {'in [' + key + ']' if key else 'at the top'}: "
            f"{', '.join(sorted(allowed))}",
            name,
        )


def _number(value: Any, key: str, *, minimum: float | None = None, strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(key, value, "a finite number")
    if minimum is not None and (value < minimum or (strict and value == minimum)):
        raise _fail(key, value, f"a number {'>' if strict else '>='} {minimum:g}")
    return float(value)


def _integer(value: Any, key: str, *, minimum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(key, value, "an integer")
    if minimum is not None and value < minimum:
        raise _fail(key, value, f"an integer >= {minimum}")
    return int(value)


def _string(value: Any, key: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _fail(key, value, "a non-empty string")
    return value


def _point(value: Any, key: str) -> FloatArray:
    if (
        not isinstance(value, list)
        or len(value) != 2
        or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
        or not all(math.isfinite(v) for v in value)
    ):
        raise _fail(key, value, "a point [x, y] of two finite numbers (m)")
    return np.array(value, dtype=float)


def _points(value: Any, key: str, *, min_len: int = 0) -> FloatArray:
    if not isinstance(value, list):
        raise _fail(key, value, "an array of points [[x, y], ...]")
    pts = [_point(p, f"{key}[{i}]") for i, p in enumerate(value)]
    if len(pts) < min_len:
        raise _fail(key, value, f"at least {min_len} points [[x, y], ...]")
    return np.array(pts, dtype=float).reshape(-1, 2)


def _robot_list(value: Any, key: str) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list) or not value:
        raise _fail(key, value, "a non-empty array of robot numbers (1-based)")
    ids = tuple(_integer(v, f"{key}[{i}]", minimum=1) for i, v in enumerate(value))
    if len(set(ids)) != len(ids):
        raise _fail(key, value, "robot numbers without repeats")
    return ids


#: ``[object]`` keys that are properties of the carried object -> ``DynamicsParams`` field.
_OBJECT_DYNAMICS = {"mass": "object_mass", "com_height": "com_height", "mu": "mu"}


def _object_dynamics(obj: Mapping[str, Any], raw: Any, dynamics: Any) -> Any:
    """Apply ``[object] mass / com_height / mu`` to the ``DynamicsParams``.

    They describe the object (its mass, the height h of its centre of mass above the
    robot tops, the friction coefficient mu between robot tops and object), so they may
    sit in ``[object]`` as well as in ``[dynamics]`` (``object_mass``, ``com_height``,
    ``mu``). Given in both with different values is an error naming both keys. With
    ``dynamics = false`` they are kept (logged; ``--dynamics on`` uses them).
    """
    overrides: dict[str, float] = {}
    table = raw if isinstance(raw, Mapping) else {}
    for key, name in _OBJECT_DYNAMICS.items():
        if key not in obj:
            continue
        value = _number(obj[key], f"object.{key}", minimum=0.0, strict=True)
        if name in table and float(table[name]) != value:
            raise ScenarioError(
                f"object.{key} = {value:g} conflicts with dynamics.{name} = "
                f"{table[name]!r}: give it in one place",
                f"object.{key}",
            )
        overrides[name] = value
    if not overrides:
        return dynamics
    try:
        return dynamics.replace(**overrides)
    except InvalidInputError as exc:
        keys = ", ".join(f"object.{k}" for k in _OBJECT_DYNAMICS if k in obj)
        raise ScenarioError(f"{keys}: {exc}", "object") from exc


def _params(
    cls: type, data: Any, key: str, base: Any, extra: Mapping[str, type] | None = None
) -> tuple[Any, dict[str, Any]]:
    """Build a parameter dataclass from ``data`` (thesis names), plus extra options."""
    names = {f.name: f for f in dataclasses.fields(cls)}
    extra = dict(extra or {})
    _table(data, key, set(names) | set(extra))
    overrides: dict[str, Any] = {}
    options: dict[str, Any] = {}
    for name, value in data.items():
        sub = f"{key}.{name}"
        if name in extra:
            kind = extra[name]
            if kind is int:
                options[name] = _integer(value, sub, minimum=0)
            elif kind is str:
                options[name] = _string(value, sub)
            else:
                options[name] = value
            continue
        default = getattr(base, name)
        field_type = str(names[name].type)
        if value is None and "None" in field_type:
            overrides[name] = None  # optional fields (SafetyParams.clearance) in a dict
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise _fail(sub, value, "true or false")
            overrides[name] = value
        elif isinstance(default, str):
            overrides[name] = _string(value, sub)
        elif isinstance(default, int):  # max_escapes, max_steps
            overrides[name] = _integer(value, sub, minimum=0)
        else:
            overrides[name] = _number(value, sub)
    try:
        return base.replace(**overrides), options
    except InvalidInputError as exc:
        raise ScenarioError(f"[{key}]: {exc}", key) from exc


# -- the scenario -------------------------------------------------------------------------


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: what :func:`run_scenario` runs and ``simulate`` draws.

    Attributes
    ----------
    name, description
        Free text (the name defaults to the file's stem).
    kind
        One of :data:`SCENARIO_KINDS`.
    polygon
        The object as written in the file (a mission or transport places it, with the
        robots, on the first waypoint).
    n_robots
        Robot count of an optimal initial formation, or ``None``.
    robots
        Explicit (n, 2) robot positions, or ``None``.
    failed
        Robots already failed when the stage starts (reconfiguration: they trigger it;
        transport: they are obstacles left where they stand).
    obstacles
        Environment obstacles.
    waypoints
        The centroid's path (transport and mission), start first.
    faults
        The mission's faults.
    formation, formation_kwargs
        Table 2.1 parameters and solver options (``method``, ``backend``, ``starts``,
        ``seed``) of every formation solved. A new formation (Eq. 3.2: kind
        ``reconfiguration`` or a mission's faults) keeps at least ``r`` from the boundary
        (:meth:`FormationParams.for_reconfiguration`), the initial one ``margin`` as given.
    reposition
        IAPF parameters of repositioning (Table 3.1 defaults, k_att = 6).
    queue, targets
        Optional fixed repositioning queue (robot numbers) and explicit targets (one
        row per survivor, in ascending robot order) of a reconfiguration scenario.
    transport
        IAPF parameters of transport (Table 4.1 defaults, k_att = 15).
    motion, safety
        Time step and Sec. 3.6 conditions; the safety layer.
    goal_tol, max_time
        Mission success tolerance (m) and overall time limit (s), or ``None``.
    source
        The file the scenario came from, if any.
    """

    name: str
    kind: str
    polygon: ConvexPolygon
    n_robots: int | None = None
    robots: FloatArray | None = None
    failed: tuple[int, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    waypoints: tuple[Waypoint, ...] = ()
    faults: tuple[Fault, ...] = ()
    formation: FormationParams = field(default_factory=FormationParams)
    formation_kwargs: dict[str, Any] = field(default_factory=dict)
    reposition: IAPFParams = field(default_factory=IAPFParams)
    queue: tuple[int, ...] | None = None
    targets: FloatArray | None = None
    transport: IAPFParams = field(default_factory=IAPFParams.transport)
    motion: MotionParams = field(default_factory=MotionParams)
    safety: SafetyParams = field(default_factory=SafetyParams)
    dynamics: DynamicsParams = field(default_factory=DynamicsParams)
    goal_tol: float | None = None
    max_time: float | None = None
    description: str = ""
    source: str | None = None
    reconfigure: str = "pause"

    @property
    def robot_count(self) -> int:
        """Number of robots n (healthy and failed)."""
        return int(self.n_robots) if self.robots is None else int(self.robots.shape[0])

    def with_dynamics(self, enabled: bool) -> Scenario:
        """The same scenario with the dynamic motion model on or off (off: the thesis's)."""
        return dataclasses.replace(self, dynamics=self.dynamics.replace(enabled=bool(enabled)))

    def with_safety(self, enabled: bool) -> Scenario:
        """The same scenario with the safety layer switched on or off."""
        return dataclasses.replace(self, safety=self.safety.replace(enabled=bool(enabled)))

    # -- parsing ------------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str | None = None) -> Scenario:
        """Validate a parsed scenario (the TOML document as a dict).

        Raises
        ------
        ScenarioError
            Naming the key, the bad value and what was expected.
        """
        _table(data, "", _TOP_KEYS)
        stem = Path(source).stem if source else "scenario"
        name = _string(data.get("name", stem), "name")
        description = data.get("description", "")
        if not isinstance(description, str):
            raise _fail("description", description, "a string")
        kind = data.get("kind", "mission")
        if not isinstance(kind, str) or kind not in SCENARIO_KINDS:
            raise _fail("kind", kind, f"one of {', '.join(repr(k) for k in SCENARIO_KINDS)}")

        # object
        if "object" not in data:
            raise ScenarioError("missing table [object] (with vertices = [[x, y], ...])", "object")
        obj = data["object"]
        _table(obj, "object", ("vertices", *_OBJECT_DYNAMICS))
        if "vertices" not in obj:
            raise ScenarioError("missing key 'object.vertices' = [[x, y], ...]", "object.vertices")
        verts = _points(obj["vertices"], "object.vertices", min_len=3)
        try:
            polygon = ConvexPolygon(verts)
        except InvalidInputError as exc:
            raise ScenarioError(
                f"object.vertices: expected a convex polygon, but {exc}", "object.vertices"
            ) from exc

        # parameters
        formation, fkw = _params(
            FormationParams,
            data.get("formation", {}),
            "formation",
            FormationParams(),
            _SOLVER_KEYS,
        )
        reposition, ropts = _params(
            IAPFParams,
            data.get("reposition", {}),
            "reposition",
            IAPFParams(),
            {"queue": list, "targets": list},
        )
        transport, _ = _params(
            IAPFParams, data.get("transport", {}), "transport", IAPFParams.transport()
        )
        motion, _ = _params(MotionParams, data.get("motion", {}), "motion", MotionParams())
        raw_safety = data.get("safety", True)
        if isinstance(raw_safety, bool):
            safety = SafetyParams(enabled=raw_safety)
        elif isinstance(raw_safety, dict):
            safety, _ = _params(SafetyParams, raw_safety, "safety", SafetyParams())
        else:
            raise _fail("safety", raw_safety, "true, false or a [safety] table")
        raw_dynamics = data.get("dynamics", True)
        if isinstance(raw_dynamics, bool):
            dynamics = DynamicsParams(enabled=raw_dynamics)
        elif isinstance(raw_dynamics, dict):
            # a [dynamics] table turns the model on unless it says enabled = false
            dynamics, _ = _params(DynamicsParams, raw_dynamics, "dynamics", DynamicsParams())
        else:
            raise _fail("dynamics", raw_dynamics, "true, false or a [dynamics] table")
        dynamics = _object_dynamics(obj, raw_dynamics, dynamics)
        mission = data.get("mission", {})
        _table(mission, "mission", ("goal_tol", "max_time", "reconfigure"))
        reconfigure = mission.get("reconfigure", "pause")
        if reconfigure not in ("pause", "on_the_move"):
            raise _fail("mission.reconfigure", reconfigure, '"pause" or "on_the_move"')
        if reconfigure == "on_the_move" and not dynamics.enabled:
            raise _fail(
                "mission.reconfigure", reconfigure, '"pause" (on the move needs dynamics on)'
            )
        goal_tol = (
            _number(mission["goal_tol"], "mission.goal_tol", minimum=0, strict=True)
            if "goal_tol" in mission
            else None
        )
        max_time = (
            _number(mission["max_time"], "mission.max_time", minimum=0, strict=True)
            if "max_time" in mission
            else None
        )

        # robots
        if "robots" not in data:
            raise ScenarioError(
                "missing table [robots] (with count = N or positions = [[x, y], ...])", "robots"
            )
        rob = data["robots"]
        _table(rob, "robots", ("count", "positions", "failed"))
        if ("count" in rob) == ("positions" in rob):
            raise ScenarioError(
                "robots: expected exactly one of 'count' (optimal formation) and 'positions'"
                f", got {sorted(k for k in rob if k in ('count', 'positions')) or 'neither'}",
                "robots",
            )
        n_robots: int | None = None
        robots: FloatArray | None = None
        if "count" in rob:
            n_robots = _integer(rob["count"], "robots.count", minimum=3)
        else:
            robots = _points(rob["positions"], "robots.positions", min_len=3)
            inside = np.atleast_1d(polygon.contains(robots))
            if not np.all(inside):
                i = int(np.argmin(inside))
                raise ScenarioError(
                    f"robots.positions[{i}]: expected a point under the object, got "
                    f"{robots[i].tolist()} (outside object.vertices)",
                    f"robots.positions[{i}]",
                )
        n = n_robots if n_robots is not None else int(robots.shape[0])  # type: ignore[union-attr]
        failed: tuple[int, ...] = ()
        if "failed" in rob:
            failed = _robot_list(rob["failed"], "robots.failed")
            for i, k in enumerate(failed):
                if k > n:
                    raise ScenarioError(
                        f"robots.failed[{i}]: robot {k} does not exist (robots are 1..{n})",
                        f"robots.failed[{i}]",
                    )

        # obstacles
        obstacles = _read_obstacles(data.get("obstacles", []))
        # waypoints
        waypoints = _read_waypoints(data.get("waypoints", []))
        faults = _read_faults(data.get("faults", []), n, waypoints)

        # what each kind needs, and what it does not use
        queue = targets = None
        if "queue" in ropts:
            queue = _robot_list(ropts["queue"], "reposition.queue")
        if "targets" in ropts:
            targets = _points(ropts["targets"], "reposition.targets", min_len=1)
        _check_kind(kind, n_robots, failed, waypoints, faults, queue, targets, n)
        return cls(
            name=name,
            kind=kind,
            polygon=polygon,
            n_robots=n_robots,
            robots=robots,
            failed=failed,
            obstacles=obstacles,
            waypoints=waypoints,
            faults=faults,
            formation=formation,
            formation_kwargs=fkw,
            reposition=reposition,
            queue=queue,
            targets=targets,
            transport=transport,
            motion=motion,
            safety=safety,
            dynamics=dynamics,
            goal_tol=goal_tol,
            max_time=max_time,
            description=description,
            source=source,
            reconfigure=reconfigure,
        )

    def to_dict(self) -> dict[str, Any]:
        """The scenario in the file's own structure (JSON-able; for logs)."""
        out: dict[str, Any] = {
            "name": self.name,
            "kind": self.kind,
            "description": self.description,
            "object": {"vertices": self.polygon.vertices.tolist()},
            "robots": (
                {"count": self.n_robots}
                if self.robots is None
                else {"positions": self.robots.tolist()}
            ),
            "obstacles": [
                {"label": o.label, "position": o.position.tolist(), "radius": o.radius}
                for o in self.obstacles
            ],
            "waypoints": [
                {"label": w.label, "position": w.position.tolist()} for w in self.waypoints
            ],
            "faults": [f.as_dict() for f in self.faults],
            "formation": {**self.formation.as_dict(), **self.formation_kwargs},
            "reposition": self.reposition.as_dict(),
            "transport": self.transport.as_dict(),
            "motion": self.motion.as_dict(),
            "safety": self.safety.as_dict(),
            "dynamics": self.dynamics.as_dict(),
        }
        if self.failed:
            out["robots"]["failed"] = list(self.failed)
        if self.queue is not None:
            out["reposition"]["queue"] = list(self.queue)
        if self.targets is not None:
            out["reposition"]["targets"] = self.targets.tolist()
        mission = {k: v for k, v in (("goal_tol", self.goal_tol), ("max_time", self.max_time)) if v}
        if self.reconfigure != "pause":
            mission["reconfigure"] = self.reconfigure
        if mission:
            out["mission"] = mission
        return out


def _read_obstacles(raw: Any) -> tuple[Obstacle, ...]:
    if not isinstance(raw, list):
        raise _fail("obstacles", raw, "an array of tables [[obstacles]]")
    out: list[Obstacle] = []
    for i, item in enumerate(raw):
        key = f"obstacles[{i}]"
        _table(item, key, ("label", "position", "radius"))
        for req in ("label", "position"):
            if req not in item:
                raise ScenarioError(f"missing key '{key}.{req}'", f"{key}.{req}")
        label = _string(item["label"], f"{key}.label")
        if label.lower().startswith("robot "):
            raise _fail(f"{key}.label", label, "a label not of the form 'robot k' (reserved)")
        if any(o.label == label for o in out):
            raise _fail(f"{key}.label", label, "a label not used by another obstacle")
        pos = _point(item["position"], f"{key}.position")
        radius = _number(item.get("radius", 0.1), f"{key}.radius", minimum=0)
        out.append(Obstacle(label, pos, radius))
    return tuple(out)


def _read_waypoints(raw: Any) -> tuple[Waypoint, ...]:
    if not isinstance(raw, list):
        raise _fail("waypoints", raw, "an array of tables [[waypoints]]")
    out: list[Waypoint] = []
    for i, item in enumerate(raw):
        key = f"waypoints[{i}]"
        _table(item, key, ("label", "position"))
        if "position" not in item:
            raise ScenarioError(f"missing key '{key}.position'", f"{key}.position")
        default = _ROMAN[i] if i < len(_ROMAN) else str(i + 1)
        label = _string(item.get("label", default), f"{key}.label")
        if any(w.label == label for w in out):
            raise _fail(f"{key}.label", label, "a label not used by another waypoint")
        out.append(Waypoint(label, _point(item["position"], f"{key}.position")))
    return tuple(out)


def _read_faults(raw: Any, n: int, waypoints: tuple[Waypoint, ...]) -> tuple[Fault, ...]:
    if not isinstance(raw, list):
        raise _fail("faults", raw, "an array of tables [[faults]]")
    out: list[Fault] = []
    seen: dict[int, int] = {}
    labels = [w.label for w in waypoints]
    for i, item in enumerate(raw):
        key = f"faults[{i}]"
        _table(item, key, ("robots", "at_waypoint", "at_time"))
        if "robots" not in item:
            raise ScenarioError(f"missing key '{key}.robots' = [k, ...]", f"{key}.robots")
        ids = _robot_list(item["robots"], f"{key}.robots")
        for j, k in enumerate(ids):
            if k > n:
                raise ScenarioError(
                    f"{key}.robots[{j}]: robot {k} does not exist (robots are 1..{n})",
                    f"{key}.robots[{j}]",
                )
            if k in seen:
                raise ScenarioError(
                    f"{key}.robots[{j}]: robot {k} already fails in faults[{seen[k]}]",
                    f"{key}.robots[{j}]",
                )
            seen[k] = i
        has_w, has_t = "at_waypoint" in item, "at_time" in item
        if has_w == has_t:
            raise ScenarioError(
                f"{key}: expected exactly one of 'at_waypoint' (label or index) and "
                f"'at_time' (s), got {'both' if has_w else 'neither'}",
                key,
            )
        if has_w:
            wkey = f"{key}.at_waypoint"
            value = item["at_waypoint"]
            if isinstance(value, str):
                if value not in labels:
                    raise _fail(wkey, value, f"a waypoint label ({', '.join(labels) or 'none'})")
                index = labels.index(value)
            else:
                index = _integer(value, wkey, minimum=0)
                if index >= len(waypoints):
                    raise _fail(wkey, value, f"a waypoint index 0..{len(waypoints) - 1}")
            out.append(Fault(ids, at_waypoint=index))
        else:
            out.append(Fault(ids, at_time=_number(item["at_time"], f"{key}.at_time", minimum=0)))
    return tuple(out)


def _check_kind(
    kind: str,
    n_robots: int | None,
    failed: tuple[int, ...],
    waypoints: tuple[Waypoint, ...],
    faults: tuple[Fault, ...],
    queue: tuple[int, ...] | None,
    targets: FloatArray | None,
    n: int,
) -> None:
    def unused(key: str) -> ScenarioError:
        return ScenarioError(f"{key}: not used by kind = {kind!r}; remove it", key)

    if kind in ("formation", "reconfiguration") and waypoints:
        raise unused("waypoints")
    if kind != "mission" and faults:
        raise unused("faults")
    if kind != "reconfiguration":
        if queue is not None:
            raise unused("reposition.queue")
        if targets is not None:
            raise unused("reposition.targets")
    if kind == "formation":
        if n_robots is None:
            raise ScenarioError(
                "robots.count: kind = 'formation' solves for robot positions; give "
                "robots.count, not robots.positions",
                "robots.count",
            )
        if failed:
            raise unused("robots.failed")
    if kind == "mission" and failed:
        raise ScenarioError(
            "robots.failed: a mission's faults go in [[faults]] (at_waypoint = 0 for "
            "robots failed at the start)",
            "robots.failed",
        )
    if kind == "reconfiguration":
        if not failed:
            raise ScenarioError(
                "robots.failed: kind = 'reconfiguration' needs the failed robots, "
                "e.g. failed = [2]",
                "robots.failed",
            )
        survivors = [k for k in range(1, n + 1) if k not in failed]
        if queue is not None:
            if sorted(queue) != survivors:
                raise ScenarioError(
                    f"reposition.queue: expected an order of the surviving robots "
                    f"{survivors}, got {list(queue)}",
                    "reposition.queue",
                )
        if targets is not None and targets.shape[0] != len(survivors):
            raise ScenarioError(
                f"reposition.targets: expected one target per surviving robot "
                f"({len(survivors)} for robots {survivors}), got {targets.shape[0]}",
                "reposition.targets",
            )
    if kind in ("transport", "mission") and len(waypoints) < 2:
        raise ScenarioError(
            f"waypoints: kind = {kind!r} needs at least 2 [[waypoints]] (the start and a "
            f"goal), got {len(waypoints)}",
            "waypoints",
        )
    if kind == "transport" and n - len(failed) < 3:
        raise ScenarioError(
            f"robots.failed: a transport needs at least 3 healthy robots, got {n - len(failed)}",
            "robots.failed",
        )
    if kind == "reconfiguration" and n - len(failed) < 3:
        raise ScenarioError(
            f"robots.failed: at least 3 robots must survive (Sec. 3.1), got {n - len(failed)}",
            "robots.failed",
        )


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario file (TOML).

    Raises
    ------
    ScenarioError
        If the file cannot be read, is not valid TOML, or any key is malformed (the
        error's ``key`` names it).
    """
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {p}: {exc.strerror or exc}") from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"scenario file {p} is not valid TOML: {exc}") from exc
    try:
        return Scenario.from_dict(data, source=str(p))
    except ScenarioError as exc:
        raise ScenarioError(f"{p.name}: {exc}", exc.key) from exc


# -- running ------------------------------------------------------------------------------


@dataclass
class ScenarioRun:
    """The outcome of :func:`run_scenario`.

    Attributes
    ----------
    scenario
        What was run.
    result
        The stage's result: ``FormationResult``, ``ReconfigurationResult``,
        ``TransportResult`` or ``MissionResult``.
    polygon
        The object where the run started.
    initial_positions
        (n, 2) all robots at the start, m.
    formation
        The initial optimal formation, when one was solved (``robots.count``).
    obstacles
        Everything the robots avoided: environment obstacles, then failed robots.
    physics
        The :class:`~mrs_convex.physics.cosim.CoSimReport` of a co-simulated run
        (``run_scenario(..., physics="mujoco")``), else ``None``.
    """

    scenario: Scenario
    result: Any
    polygon: ConvexPolygon
    initial_positions: FloatArray
    formation: Any = None
    obstacles: tuple[Obstacle, ...] = ()
    physics: Any = None

    @property
    def success(self) -> bool:
        """Whether the stage or mission succeeded (a formation always does)."""
        return bool(getattr(self.result, "success", True))

    @property
    def failure(self) -> str | None:
        """The failure reason, or ``None``."""
        return getattr(self.result, "failure", None)

    def to_dict(self) -> dict[str, Any]:
        """The JSON log that ``simulate`` writes."""
        return {
            "scenario": self.scenario.to_dict(),
            "kind": self.scenario.kind,
            "success": self.success,
            "failure": self.failure,
            "object": {"vertices": self.polygon.vertices.tolist()},
            "initial_positions": self.initial_positions.tolist(),
            "initial_formation": None if self.formation is None else self.formation.to_dict(),
            "physics": None if self.physics is None else self.physics.to_dict(),
            "obstacles": [
                {
                    "label": o.label,
                    "position": o.position.tolist(),
                    "radius": o.radius,
                    **({"failed_robot": o.failed_robot} if o.failed_robot is not None else {}),
                }
                for o in self.obstacles
            ],
            "result": self.result.to_dict(),
        }


def run_scenario(
    scenario: Scenario,
    *,
    safety: bool | None = None,
    progress: Callable[[str], None] | None = None,
    dynamics: bool | None = None,
    physics: Any = "none",
) -> ScenarioRun:
    """Run what the scenario describes (its ``kind``).

    Parameters
    ----------
    scenario
        A validated scenario.
    safety
        Override the scenario's safety switch (``None`` keeps it).
    progress
        Called with a short description as each stage starts.
    dynamics
        Override the scenario's motion model: ``True`` velocity state with the friction,
        ZMP and drive limits (the file's default), ``False`` the thesis's kinematic model
        (``None`` keeps the file's).
    physics
        ``"none"`` (kinematic) or ``"mujoco"``: co-simulation, every stage reads the
        object's pose from one MuJoCo world (:mod:`mrs_convex.physics.cosim`); the run's
        ``physics`` is the report. Without MuJoCo: ``DependencyError`` before anything runs.
    """
    from .formation import solve_formation

    if safety is not None:
        scenario = scenario.with_safety(safety)
    if dynamics is not None:
        scenario = scenario.with_dynamics(dynamics)
    sc = scenario
    world = None
    if not (isinstance(physics, str) and physics == "none"):
        from .physics.cosim import co_simulation

        if sc.kind == "formation":
            raise InvalidInputError(
                "physics: a formation scenario has no motion to co-simulate (use physics 'none')"
            )
        world = co_simulation(physics, r=sc.formation.r)
    fkw = dict(sc.formation_kwargs)

    def note(text: str) -> None:
        logger.info(text)
        if progress is not None:
            progress(text)

    if sc.kind == "mission":
        from .mission import run_mission

        res = run_mission(
            sc.polygon,
            sc.waypoints,
            n_robots=sc.n_robots,
            robots=sc.robots,
            faults=sc.faults,
            obstacles=sc.obstacles,
            formation=sc.formation,
            reposition=sc.reposition,
            transport_params=sc.transport,
            motion=sc.motion,
            safety=sc.safety,
            formation_kwargs=fkw,
            goal_tol=sc.goal_tol,
            max_time=sc.max_time,
            progress=progress,
            dynamics=sc.dynamics,
            physics="none" if world is None else world,
            reconfigure=sc.reconfigure,
        )
        form = res.stages[0].result if res.stages and res.stages[0].kind == "formation" else None
        return ScenarioRun(
            sc,
            res,
            res.polygon,
            res.initial_positions,
            form,
            tuple(sc.obstacles) + tuple(res.failed_obstacles),
            res.physics,
        )

    polygon = sc.polygon
    form = None
    if sc.robots is None:
        note(f"formation of {sc.n_robots} robots")
        form = solve_formation(polygon, int(sc.n_robots), params=sc.formation, **fkw)
        q = np.array(form.positions, dtype=float)
    else:
        q = sc.robots.copy()
    if sc.kind == "formation":
        return ScenarioRun(sc, form, polygon, q, form, tuple(sc.obstacles))

    if sc.kind == "reconfiguration":
        from .reposition import reconfigure

        note(f"reconfiguration: robots {list(sc.failed)} failed")
        res = reconfigure(
            polygon,
            q,
            list(sc.failed),
            sc.obstacles,
            formation=sc.formation.for_reconfiguration(),  # the mission's rule
            iapf=sc.reposition,
            motion=sc.motion,
            safety=sc.safety,
            queue=list(sc.queue) if sc.queue is not None else None,
            targets=sc.targets,
            formation_kwargs=fkw or None,
            robot_ids=list(range(1, q.shape[0] + 1)),
            dynamics=sc.dynamics,
            physics=world,
        )
        failed_obs = tuple(
            Obstacle(f"robot {k}", q[k - 1], sc.formation.r, failed_robot=k) for k in sc.failed
        )
        return ScenarioRun(
            sc,
            res,
            polygon,
            q,
            form,
            tuple(sc.obstacles) + failed_obs,
            None if world is None else world.report(),
        )

    # transport: the MRS (object + robots) is placed on the first waypoint.
    from .transport import transport

    offset = sc.waypoints[0].position - polygon.centroid
    polygon = polygon.translated(offset)
    q = q + offset
    failed_obs = tuple(
        Obstacle(f"robot {k}", q[k - 1], sc.formation.r, failed_robot=k) for k in sc.failed
    )
    ids = [k for k in range(1, q.shape[0] + 1) if k not in sc.failed]
    rows = [k - 1 for k in ids]
    obstacles = tuple(sc.obstacles) + failed_obs
    legs = []
    poly, robots, t = polygon, q[rows], 0.0
    for i in range(1, len(sc.waypoints)):
        note(f"transport {sc.waypoints[i - 1].label} -> {sc.waypoints[i].label}")
        tr = transport(
            poly,
            robots,
            sc.waypoints[i].position,
            obstacles,
            iapf=sc.transport,
            motion=sc.motion,
            safety=sc.safety,
            robot_ids=ids,
            t0=t,
            dynamics=sc.dynamics,
            physics=world,
        )
        legs.append(tr)
        poly, robots = tr.final_polygon, np.array(tr.final_robots, dtype=float)
        t = float(np.asarray(tr.t).reshape(-1)[-1]) if np.size(tr.t) else t
        if not tr.success:
            break
    result = legs[0] if len(legs) == 1 else TransportLegs(tuple(legs), tuple(sc.waypoints))
    report = None if world is None else world.report()
    return ScenarioRun(sc, result, polygon, q, form, obstacles, report)


@dataclass
class TransportLegs:
    """Several transport legs run back to back (a transport scenario with > 2 waypoints)."""

    legs: tuple[Any, ...]
    waypoints: tuple[Waypoint, ...]

    @property
    def success(self) -> bool:
        """All legs ran and the last one reached its goal."""
        return len(self.legs) == len(self.waypoints) - 1 and all(leg.success for leg in self.legs)

    @property
    def failure(self) -> str | None:
        """The first leg's failure, or ``None``."""
        for leg in self.legs:
            if not leg.success:
                return leg.failure
        return None

    @property
    def events(self) -> list[Any]:
        """All legs' events."""
        return [e for leg in self.legs for e in leg.events]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "success": self.success,
            "failure": self.failure,
            "waypoints": [
                {"label": w.label, "position": w.position.tolist()} for w in self.waypoints
            ],
            "legs": [leg.to_dict() for leg in self.legs],
        }
