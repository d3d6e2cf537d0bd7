"""The whole mission of chapter 5: waypoints, faults, reconfiguration and transport.

A mission carries the object's centroid c_o through waypoints I, II, III, ... (Sec. 5.1).
It runs the stages of the thesis in order:

1. the initial optimal formation at the first waypoint (Eq. 2.12, Table 2.1), unless the
   robots' positions are given;
2. a rigid-body transport leg to the next waypoint (Eq. 4.1-4.3, Sec. 4.2, Table 4.1 with
   k_att = 15);
3. when robots fail -- on arrival at a waypoint, or at a mission time, which pauses the
   leg (``transport(..., t_stop=t)``) -- the failed robots become obstacles labelled
   ``"robot k"``, and the survivors reconfigure: new optimal formation (Eq. 3.2), Hungarian
   reassignment (Eq. 3.3-3.4) and one-by-one IAPF repositioning that keeps the object
   balanced (Sec. 3.3-3.6, Table 3.1 with k_att = 6);
4. the transport resumes toward the same waypoint.

With ``reconfigure="on_the_move"`` (beyond the thesis, Sec. 6.2; dynamics on) a fault
that is not at the last waypoint does not pause the object: the failed robots lower and
stay in the world, and the survivors take their new spots while the object keeps moving
(:mod:`mrs_convex.onthemove`, a ``"transition"`` stage); the leg then goes on with the
object's velocity. ``"pause"`` (the default) is the thesis's pause-reconfigure-resume.

The mission succeeds when the centroid reaches the last waypoint within ``goal_tol``
(default ``2 * motion.goal_tol``). It fails, with the reason in
:attr:`MissionResult.failure`, when a transport leg is trapped beyond its time limit or
escape budget, a reconfiguration is infeasible, or fewer than three robots survive
(Sec. 3.1: n - m >= 3).

Mission times are continuous across stages: every event carries the mission time.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .events import Event, Failure
from .exceptions import InfeasibleError, InvalidInputError
from .geometry import ConvexPolygon, Obstacle, as_point, as_points, hull_margin, obstacle_array
from .params import (
    RECONFIGURE_MODES,
    DynamicsParams,
    FormationParams,
    IAPFParams,
    MotionParams,
    SafetyParams,
    check_step_budget,
)
from .util import check_obstacles, check_type, finite_or_none, obstacle_dict

if TYPE_CHECKING:
    from .reposition import ReconfigurationResult
    from .transport import TransportResult

__all__ = [
    "PACKAGE_DYNAMICS",
    "PACKAGE_SAFETY",
    "Fault",
    "MissionResult",
    "MissionStage",
    "Waypoint",
    "run_mission",
]

logger = logging.getLogger(__name__)

#: The package's default safety layer for whole missions: on (the thesis's IAPF alone:
#: ``safety=None``).
PACKAGE_SAFETY = SafetyParams()
#: The package's default motion model for whole missions: velocity state with the
#: friction, ZMP and drive limits (the thesis's kinematic model: ``dynamics=None``).
PACKAGE_DYNAMICS = DynamicsParams()

FloatArray = NDArray[np.float64]

#: Stage kinds of a mission, in the order they can occur.
STAGE_KINDS = ("formation", "reconfiguration", "transition", "transport")


@dataclass(frozen=True)
class Waypoint:
    """A point the object's centroid must pass through (Sec. 5.1: I, II, III).

    Attributes
    ----------
    label
        Name shown in plots and events (``"I"``, ``"II"``, ...).
    position
        Target of the centroid c_d (2,), m.
    """

    label: str
    position: FloatArray = field(repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label:
            raise InvalidInputError(
                f"waypoint label must be a non-empty string, got {self.label!r}"
            )
        pos = as_point(self.position, f"waypoint {self.label!r} position")
        pos.setflags(write=False)
        object.__setattr__(self, "position", pos)

    def __repr__(self) -> str:
        return f"Waypoint({self.label!r}, {self.position.tolist()})"


@dataclass(frozen=True)
class Fault:
    """Robots that fail for good (Sec. 3.1), at a waypoint or at a mission time.

    Attributes
    ----------
    robots
        Thesis numbers (1-based) of the robots that fail together.
    at_waypoint
        Index of the waypoint (0 = the start) on whose arrival the robots fail.
    at_time
        Mission time, s, at which the robots fail; a transport leg under way pauses
        there. A time that falls inside a reconfiguration takes effect when that
        reconfiguration ends. Exactly one of ``at_waypoint`` and ``at_time`` is given.
    """

    robots: tuple[int, ...]
    at_waypoint: int | None = None
    at_time: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.robots, int | np.integer):
            robots: tuple[Any, ...] = (self.robots,)
        elif isinstance(self.robots, str | bytes) or not isinstance(
            self.robots, Sequence | np.ndarray
        ):
            raise InvalidInputError(
                f"fault robots must be robot numbers >= 1 (1-based), got {self.robots!r}"
            )
        else:
            robots = tuple(self.robots)
        for k in robots:
            if isinstance(k, bool) or not isinstance(k, int | np.integer) or k < 1:
                raise InvalidInputError(
                    f"fault robots must be robot numbers >= 1 (1-based), got {self.robots!r}"
                )
        if not robots:
            raise InvalidInputError("a fault must name at least one robot")
        if len(set(robots)) != len(robots):
            raise InvalidInputError(f"fault names a robot twice: {list(robots)}")
        object.__setattr__(self, "robots", tuple(int(k) for k in robots))
        if (self.at_waypoint is None) == (self.at_time is None):
            raise InvalidInputError(
                f"a fault needs exactly one of at_waypoint and at_time, got "
                f"at_waypoint={self.at_waypoint!r}, at_time={self.at_time!r}"
            )
        if self.at_waypoint is not None and (
            isinstance(self.at_waypoint, bool)
            or not isinstance(self.at_waypoint, int | np.integer)
            or self.at_waypoint < 0
        ):
            raise InvalidInputError(
                f"fault at_waypoint must be a waypoint index >= 0, got {self.at_waypoint!r}"
            )
        if self.at_time is not None and (
            isinstance(self.at_time, bool)
            or not isinstance(self.at_time, int | float)
            or not math.isfinite(self.at_time)
            or self.at_time < 0
        ):
            raise InvalidInputError(
                f"fault at_time must be a finite time >= 0 s, got {self.at_time!r}"
            )

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        out: dict[str, Any] = {"robots": list(self.robots)}
        if self.at_waypoint is not None:
            out["at_waypoint"] = int(self.at_waypoint)
        else:
            out["at_time"] = float(self.at_time)  # type: ignore[arg-type]
        return out


@dataclass
class MissionStage:
    """One stage of a mission, in execution order.

    Attributes
    ----------
    kind
        ``"formation"``, ``"reconfiguration"`` or ``"transport"``.
    leg
        Index of the waypoint the mission is heading to (0 before departure).
    t0, t1
        Mission times at which the stage started and ended, s.
    result
        The stage's own result: ``FormationResult``, ``ReconfigurationResult`` or
        ``TransportResult``.
    robot_ids
        The robots that took part (thesis numbers).
    where
        Where a reconfiguration happened (``"waypoint II"``, ``"t = 1.500 s"``), else "".
    """

    kind: str
    leg: int
    t0: float
    t1: float
    result: Any
    robot_ids: tuple[int, ...]
    where: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (the stage result's own ``to_dict()`` under ``"result"``)."""
        return {
            "kind": self.kind,
            "leg": self.leg,
            "t0": round(self.t0, 6),
            "t1": round(self.t1, 6),
            "robot_ids": list(self.robot_ids),
            "where": self.where,
            "result": self.result.to_dict(),
        }


@dataclass
class MissionResult:
    """Everything that happened during a mission (ch. 5).

    Attributes
    ----------
    polygon
        The object at the start (centroid on the first waypoint).
    waypoints
        The waypoints, start first.
    obstacles
        The environment obstacles (failed robots are in :attr:`failed_obstacles`).
    robot_ids
        All robots' thesis numbers, 1..n.
    initial_positions
        (n, 2) the robots at the start, m.
    stages
        The stage results in execution order.
    events
        Every event of every stage, with mission times, in time order.
    success
        Whether the centroid reached the last waypoint within ``goal_tol``.
    failure
        Why the mission failed, or ``None``.
    t_end
        Mission time at the end, s.
    final_polygon
        The object where the mission ended.
    final_positions
        Positions of the surviving robots at the end, rows in :attr:`survivors` order.
    survivors
        Thesis numbers of the robots still healthy at the end.
    failed
        Thesis numbers of the failed robots, in failure order.
    failed_obstacles
        The failed robots as obstacles (``Obstacle("robot k", ..., failed_robot=k)``).
    goal_error
        Distance from the final centroid to the last waypoint, m.
    goal_tol
        Tolerance used for success, m.
    min_clearance
        Smallest centre distance between a healthy robot and an obstacle or failed
        robot over the whole mission, m (``inf`` if there was none to measure).
    min_boundary_margin
        Smallest inward distance from a healthy robot to an object edge, m (negative
        means a robot left the object).
    min_balance_margin
        Smallest depth of c_o in the convex hull of the supporting robots, m.
    params
        The parameters used, as plain dictionaries (for the log).
    unapplied_faults
        Faults that never took effect (their time or waypoint was never reached).
    failure_record
        The failure as a record (:class:`~mrs_convex.events.Failure`: kind, t, robot,
        obstacles, message, stage), or ``None``; ``failure`` is its message.
    """

    polygon: ConvexPolygon
    waypoints: tuple[Waypoint, ...]
    obstacles: tuple[Obstacle, ...]
    robot_ids: tuple[int, ...]
    initial_positions: FloatArray
    stages: list[MissionStage]
    events: list[Event]
    success: bool
    failure: str | None
    t_end: float
    final_polygon: ConvexPolygon
    final_positions: FloatArray
    survivors: tuple[int, ...]
    failed: tuple[int, ...]
    failed_obstacles: tuple[Obstacle, ...]
    goal_error: float
    goal_tol: float
    min_clearance: float
    min_boundary_margin: float
    min_balance_margin: float
    params: dict[str, Any]
    unapplied_faults: tuple[Fault, ...] = ()
    failure_record: Failure | None = None
    physics: Any = None  # physics.cosim.CoSimReport of a co-simulated mission

    @property
    def status(self) -> str:
        """``"reached"`` (the last waypoint, within ``goal_tol``) or ``"failed"``."""
        return "reached" if self.success else "failed"

    def violations(self, tol: float = 1e-9) -> list[Any]:
        """Every safety monitor's violation episodes over every stage, in time order
        (``sim.Violation`` records: monitor, times, worst margin, robot, obstacles; a
        transition's run-ending monitors, stuck queue / stall / at its goal, are not
        safety margins and are left out, :meth:`TransitionResult.violations`)."""
        out = [v for st in self.stages if st.kind != "formation" for v in st.result.violations(tol)]
        return sorted(out, key=lambda v: v.t_start)

    def stages_of(self, kind: str) -> list[MissionStage]:
        """The stages of one kind, in order."""
        return [s for s in self.stages if s.kind == kind]

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form of the whole mission (the log that ``simulate`` writes)."""
        return {
            "kind": "mission",
            "success": self.success,
            "status": self.status,
            "failure": self.failure,
            "t_end": round(self.t_end, 6),
            "goal_error": finite_or_none(self.goal_error),
            "goal_tol": self.goal_tol,
            "object": {"vertices": self.polygon.vertices.tolist()},
            "waypoints": [
                {"label": w.label, "position": w.position.tolist()} for w in self.waypoints
            ],
            "obstacles": [obstacle_dict(o) for o in self.obstacles],
            "robot_ids": list(self.robot_ids),
            "initial_positions": self.initial_positions.tolist(),
            "survivors": list(self.survivors),
            "failed": list(self.failed),
            "failed_obstacles": [obstacle_dict(o) for o in self.failed_obstacles],
            "final_centroid": self.final_polygon.centroid.tolist(),
            "final_positions": self.final_positions.tolist(),
            "margins": {
                "min_clearance": finite_or_none(self.min_clearance),
                "min_boundary_margin": finite_or_none(self.min_boundary_margin),
                "min_balance_margin": finite_or_none(self.min_balance_margin),
            },
            "unapplied_faults": [f.as_dict() for f in self.unapplied_faults],
            "failure_record": None
            if self.failure_record is None
            else self.failure_record.as_dict(),
            "params": self.params,
            "events": [e.as_dict() for e in self.events],
            "stages": [s.to_dict() for s in self.stages],
            "physics": None if self.physics is None else self.physics.to_dict(),
        }


# -- validation -------------------------------------------------------------------------


def _as_waypoints(waypoints: Sequence[Waypoint | ArrayLike]) -> tuple[Waypoint, ...]:
    out: list[Waypoint] = []
    roman = ("I", "II", "III", "IV", "V", "VI", "VII", "VIII", "IX", "X")
    for i, w in enumerate(waypoints):
        if isinstance(w, Waypoint):
            out.append(w)
        else:
            label = roman[i] if i < len(roman) else str(i + 1)
            out.append(Waypoint(label, as_point(w, f"waypoints[{i}]")))
    if len(out) < 2:
        raise InvalidInputError(
            f"a mission needs at least 2 waypoints (the start and a goal), got {len(out)}"
        )
    labels = [w.label for w in out]
    if len(set(labels)) != len(labels):
        raise InvalidInputError(f"waypoint labels must be unique, got {labels}")
    return tuple(out)


def _check_faults(faults: Sequence[Fault], n: int, n_waypoints: int) -> tuple[Fault, ...]:
    seen: dict[int, int] = {}
    for i, f in enumerate(faults):
        if not isinstance(f, Fault):
            raise InvalidInputError(f"faults[{i}] must be a Fault, got {type(f).__name__}")
        for k in f.robots:
            if k > n:
                raise InvalidInputError(
                    f"faults[{i}] names robot {k}, but the mission has robots 1..{n}"
                )
            if k in seen:
                raise InvalidInputError(
                    f"robot {k} fails twice: in faults[{seen[k]}] and faults[{i}]"
                )
            seen[k] = i
        if f.at_waypoint is not None and f.at_waypoint >= n_waypoints:
            raise InvalidInputError(
                f"faults[{i}].at_waypoint = {f.at_waypoint}, but the waypoints are "
                f"0..{n_waypoints - 1}"
            )
    return tuple(faults)


# -- margins ----------------------------------------------------------------------------


@dataclass
class _Margins:
    clearance: float = math.inf
    boundary: float = math.inf
    balance: float = math.inf

    def update(self, result: Any) -> None:
        for name, attr in (
            ("clearance", "min_clearance"),
            ("boundary", "min_boundary_margin"),
            ("balance", "min_balance_margin"),
        ):
            value = getattr(result, attr, None)
            if value is not None and math.isfinite(float(value)):
                setattr(self, name, min(getattr(self, name), float(value)))

    def measure(
        self,
        polygon: ConvexPolygon,
        robots: FloatArray,
        obstacles: Sequence[Obstacle],
        supports: FloatArray | None = None,
    ) -> None:
        """Measure the margins of one static configuration."""
        if robots.shape[0]:
            self.boundary = min(self.boundary, float(np.min(polygon.boundary_distance(robots))))
            if obstacles:
                centres = np.array([o.position for o in obstacles])
                d = np.linalg.norm(robots[:, None, :] - centres[None, :, :], axis=-1)
                self.clearance = min(self.clearance, float(np.min(d)))
        sup = robots if supports is None else supports
        if sup.shape[0]:
            self.balance = min(self.balance, hull_margin(polygon.centroid, sup))


# -- the mission ------------------------------------------------------------------------


def run_mission(
    polygon: ConvexPolygon,
    waypoints: Sequence[Waypoint | ArrayLike],
    *,
    n_robots: int | None = None,
    robots: ArrayLike | None = None,
    faults: Sequence[Fault] = (),
    obstacles: Sequence[Obstacle] = (),
    formation: FormationParams | None = None,
    reposition: IAPFParams | None = None,
    transport_params: IAPFParams | None = None,
    motion: MotionParams | None = None,
    safety: SafetyParams | None = PACKAGE_SAFETY,
    formation_kwargs: Mapping[str, Any] | None = None,
    goal_tol: float | None = None,
    max_time: float | None = None,
    progress: Callable[[str], None] | None = None,
    dynamics: DynamicsParams | None = PACKAGE_DYNAMICS,
    physics: Any = "none",
    reconfigure: str = "pause",
) -> MissionResult:
    """Run the whole mission of chapter 5: formation, transport legs, faults, reconfiguration.

    Parameters
    ----------
    polygon
        The object. The whole MRS (object and, if given, ``robots``) is translated so
        that the object's centroid lies on the first waypoint.
    waypoints
        The centroid's path: the start, then each waypoint in order (at least two).
        ``Waypoint`` objects, or plain (2,) points (labelled I, II, III, ...).
    n_robots
        Number of robots: their initial formation is the optimal one of Eq. 2.12.
    robots
        Or explicit (n, 2) initial positions, in the frame of ``polygon`` as given
        (they move with it to the first waypoint); robot i is row i - 1.
    faults
        :class:`Fault` records (robot numbers 1..n, each failing at most once).
    obstacles
        Environment obstacles (labels unique).
    formation
        Table 2.1 parameters of the initial and new formations (Eq. 2.12, 3.2). The new
        formations keep at least the robot radius ``r`` from the boundary (``margin`` is
        raised to ``r`` for them if smaller): a spot on the boundary cannot be reached
        against the edge repulsion of Eq. 3.10, which grows without bound there (see
        :func:`~mrs_convex.reposition.reconfigure`). The initial formation uses
        ``margin`` as given (0 reproduces Eq. 2.8).
    reposition
        IAPF parameters of the reconfiguration; default Table 3.1 (k_att = 6).
    transport_params
        IAPF parameters of the transport legs; default Table 4.1
        (:meth:`IAPFParams.transport`, k_att = 15).
    motion
        Time step and the conditions of Sec. 3.6 (shared by all stages).
    safety
        QP safety layer; default :data:`PACKAGE_SAFETY` (``SafetyParams()``, on). ``None``
        or ``enabled=False`` runs the thesis's IAPF exactly.
    formation_kwargs
        Extra keyword arguments of ``solve_formation`` (``method``, ``backend``,
        ``starts``, ``seed``).
    dynamics
        The motion model of every repositioning and transport leg; default
        :data:`PACKAGE_DYNAMICS` (``DynamicsParams()``, on). ``None`` or disabled for the
        thesis's kinematic model (instant velocity), enabled
        :class:`~mrs_convex.params.DynamicsParams` for velocity state, rest to rest, and
        the friction / ZMP / drive limits (:mod:`mrs_convex.sim.dynamics`).
    goal_tol
        Success tolerance on the final centroid, m; default ``2 * motion.goal_tol``.
    max_time
        Time limit of the whole mission, s; default none (each leg has
        ``motion.max_time``).
    progress
        Called with a short description as each stage starts (for progress bars).
    physics
        ``"none"`` (default: the kinematic model), ``"mujoco"`` or a fresh
        :class:`~mrs_convex.physics.cosim.CoSimulation`: co-simulation, every stage runs
        on a MuJoCo state source of one world (the controllers read the object's measured
        pose every step; failed robots are lowered once transport resumes); the result's
        ``physics`` is the :class:`~mrs_convex.physics.cosim.CoSimReport`.
    reconfigure
        ``"pause"`` (default; the thesis's and paper_repro's): a fault pauses the leg
        (the object brakes to rest), the survivors reposition one by one, the leg
        resumes. ``"on_the_move"`` (needs ``dynamics``; no co-simulation): a fault that is
        not at the last waypoint starts a transition in which the survivors reposition
        under the moving object (:func:`mrs_convex.onthemove.transition`); when the
        survivors alone cannot hold the object's ZMP disc without the failed robots, or
        a survivor lies in a failed robot's sweep within the braking distance, the
        object brakes and the pause runs instead (a ``pause_fallback`` event). The
        transition's QP is its controller, so it runs with the safety filter's rows even
        when ``safety`` is off (``SafetyParams()`` then).

    Returns
    -------
    MissionResult
        With ``success`` and, on failure, the ``failure`` reason.

    Raises
    ------
    InvalidInputError
        Malformed input (fault of a robot that does not exist, robots outside the
        object, both or neither of ``n_robots`` and ``robots``, ...).
    """
    # The stage modules load cvxpy / qpsolvers: import them only when a mission runs, so
    # that the input types above stay cheap to import (scenario files use them).
    from .formation import solve_formation
    from .onthemove import transition
    from .reposition import reconfigure as reconfigure_stage
    from .transport import transport

    if not isinstance(polygon, ConvexPolygon):
        raise InvalidInputError(f"polygon must be a ConvexPolygon, got {type(polygon).__name__}")
    for name, value in (("waypoints", waypoints), ("faults", faults), ("obstacles", obstacles)):
        if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
            raise InvalidInputError(f"{name} must be a sequence, got {value!r}")
    check_type(motion, MotionParams, "motion")
    check_type(formation, FormationParams, "formation")
    check_type(reposition, IAPFParams, "reposition")
    check_type(transport_params, IAPFParams, "transport_params")
    check_type(safety, SafetyParams, "safety")
    check_type(dynamics, DynamicsParams, "dynamics")
    if reconfigure not in RECONFIGURE_MODES:
        raise InvalidInputError(
            f"reconfigure must be one of {list(RECONFIGURE_MODES)}, got {reconfigure!r}"
        )
    if reconfigure == "on_the_move" and (dynamics is None or not dynamics.enabled):
        raise InvalidInputError(
            "reconfigure = 'on_the_move' needs the dynamic motion model (dynamics on): its "
            "no-slip bound uses the load of the robots that move with the object"
        )
    if reconfigure == "on_the_move" and not (isinstance(physics, str) and physics == "none"):
        raise InvalidInputError(
            "reconfigure = 'on_the_move' is not co-simulated yet: use physics='none' (and "
            "replay the log in MuJoCo)"
        )
    if progress is not None and not callable(progress):
        raise InvalidInputError(f"progress must be a callable or None, got {progress!r}")
    if formation_kwargs is not None and not isinstance(formation_kwargs, Mapping):
        raise InvalidInputError(f"formation_kwargs must be a mapping, got {formation_kwargs!r}")
    unknown = sorted(set(formation_kwargs or {}) - {"method", "backend", "starts", "seed"})
    if unknown:
        raise InvalidInputError(
            f"formation_kwargs: unknown key(s) {unknown}; allowed: method, backend, starts, seed"
        )
    if goal_tol is not None and (
        isinstance(goal_tol, bool) or not isinstance(goal_tol, int | float)
    ):
        raise InvalidInputError(f"goal_tol must be a finite number > 0 m, got {goal_tol!r}")
    wps = _as_waypoints(waypoints)
    obs = tuple(check_obstacles(obstacles))
    motion = motion or MotionParams()
    formation = formation or FormationParams()
    # Spots of a new formation must be reachable under the edge field (Eq. 3.10).
    reformation = formation.for_reconfiguration()
    reposition = reposition or IAPFParams()
    transport_params = transport_params or IAPFParams.transport()
    safety = safety if safety is not None else SafetyParams(enabled=False)
    fkw = dict(formation_kwargs or {})
    tol = 2.0 * motion.goal_tol if goal_tol is None else float(goal_tol)
    if not math.isfinite(tol) or tol <= 0:
        raise InvalidInputError(f"goal_tol must be a finite number > 0 m, got {goal_tol!r}")
    if max_time is not None and not (
        isinstance(max_time, int | float) and math.isfinite(max_time) and max_time > 0
    ):
        raise InvalidInputError(f"max_time must be a finite time > 0 s, got {max_time!r}")
    if max_time is not None:  # the mission's step budget (each stage's: MotionParams)
        check_step_budget(max_time, motion.dt, motion.max_steps, "mission max_time")
    world = None
    if not (isinstance(physics, str) and physics == "none"):
        from .physics.cosim import co_simulation  # DependencyError before anything runs

        world = co_simulation(physics, r=formation.r)

    offset = wps[0].position - polygon.centroid
    poly = polygon.translated(offset)
    if (n_robots is None) == (robots is None):
        raise InvalidInputError("give exactly one of n_robots (optimal formation) and robots")
    stages: list[MissionStage] = []
    events: list[Event] = []

    def notify(text: str) -> None:
        logger.info(text)
        if progress is not None:
            progress(text)

    if robots is not None:
        q = as_points(robots, "robots", allow_empty=False) + offset
        n = q.shape[0]
        if n < 3:
            raise InvalidInputError(f"robots must have at least 3 rows (Sec. 3.1), got {n}")
        inside = np.atleast_1d(poly.contains(q))
        if not np.all(inside):
            bad = int(np.argmin(inside)) + 1
            raise InvalidInputError(f"robot {bad} at {q[bad - 1].tolist()} is not under the object")
    else:
        if (
            isinstance(n_robots, bool)
            or not isinstance(n_robots, int | np.integer)
            or (n_robots < 3)
        ):
            raise InvalidInputError(f"n_robots must be an integer >= 3, got {n_robots!r}")
        n = int(n_robots)
        notify(f"formation of {n} robots at {wps[0].label}")
        fres = solve_formation(poly, n, params=formation, **fkw)
        q = np.array(fres.positions, dtype=float)
        stages.append(MissionStage("formation", 0, 0.0, 0.0, fres, tuple(range(1, n + 1))))
        events.append(
            Event("formation", "mrs", 0.0, detail={"n_robots": n, "objective": fres.objective})
        )
    fault_list = _check_faults(faults, n, len(wps))
    team = _Team(q=q.copy(), ids=list(range(1, n + 1)), polygon=poly)
    initial = q.copy()
    if world is not None:
        world.start(poly, q, team.ids)
    params_log = {
        "formation": formation.as_dict(),
        "formation_kwargs": {k: v for k, v in fkw.items() if _plain(v)},
        "reposition": reposition.as_dict(),
        "transport": transport_params.as_dict(),
        "motion": motion.as_dict(),
        "safety": safety.as_dict(),
        "dynamics": None if dynamics is None else dynamics.as_dict(),
        "goal_tol": tol,
        "max_time": max_time,
        "reconfigure": reconfigure,
    }
    run = _MissionRun(
        team=team,
        waypoints=wps,
        obstacles=obs,
        faults=fault_list,
        stages=stages,
        events=events,
        notify=notify,
        reconfigure=partial(
            reconfigure_stage,
            formation=reformation,
            iapf=reposition,
            motion=motion,
            safety=safety,
            formation_kwargs=fkw or None,
            dynamics=dynamics,
            physics=world,
        ),
        transport=partial(
            transport,
            iapf=transport_params,
            motion=motion,
            safety=safety,
            dynamics=dynamics,
            physics=world,
        ),
        robot_radius=formation.r,
        max_time=max_time,
        physics=world,
        goal_rule=None
        if motion.escape != "planned"
        else (
            max(transport_params.rho_c, safety.clearance or 0.0),
            reformation.d_r,
        ),
        mode=reconfigure,
        on_the_move=partial(
            transition,
            formation=formation,
            formation_kwargs=fkw or None,
            reposition=reposition,
            transport_iapf=transport_params,
            motion=motion,
            safety=safety if safety.enabled else SafetyParams(),
            dynamics=dynamics,
        ),
    )
    run.margins.measure(team.polygon, team.q, obs)
    record = run.execute()

    goal_error = float(np.linalg.norm(team.polygon.centroid - wps[-1].position))
    success = record is None and run.reached_last and goal_error <= tol
    if record is None and not success:
        record = Failure(
            "goal_missed",
            team.t,
            None,
            (),
            f"the centroid ended {goal_error:.4f} m from waypoint {wps[-1].label} "
            f"(tolerance {tol:g} m)",
        )
    if record is not None:
        events.append(
            Event(
                "failure",
                "mrs",
                team.t,
                record.obstacles,
                {"reason": record.message, "kind": record.kind},
            )
        )
        logger.warning("mission failed: %s", record.message)
    events.sort(key=lambda e: e.t)
    used = {k for f in fault_list for k in f.robots if k in team.failed}
    unapplied = tuple(f for f in fault_list if not set(f.robots) & used)
    return MissionResult(
        polygon=polygon.translated(offset),
        waypoints=wps,
        obstacles=obs,
        robot_ids=tuple(range(1, n + 1)),
        initial_positions=initial,
        stages=stages,
        events=events,
        success=success,
        failure=None if record is None else record.message,
        t_end=team.t,
        final_polygon=team.polygon,
        final_positions=team.q,
        survivors=tuple(team.ids),
        failed=tuple(team.failed),
        failed_obstacles=tuple(team.failed_obs),
        goal_error=goal_error,
        goal_tol=tol,
        min_clearance=run.margins.clearance,
        min_boundary_margin=run.margins.boundary,
        min_balance_margin=run.margins.balance,
        params=params_log,
        unapplied_faults=unapplied,
        failure_record=record,
        physics=None if world is None else world.report(),
    )


@dataclass
class _Team:
    """The MRS between stages: the healthy robots, where they are, the failed ones.

    Attributes
    ----------
    q
        (n, 2) healthy robots' positions, rows in ``ids`` order, m.
    ids
        Their thesis numbers.
    polygon
        The object where it is now.
    t
        Mission time, s.
    failed, failed_obs
        The failed robots (failure order) and their obstacles ``"robot k"``.
    """

    q: FloatArray
    ids: list[int]
    polygon: ConvexPolygon
    t: float = 0.0
    failed: list[int] = field(default_factory=list)
    failed_obs: list[Obstacle] = field(default_factory=list)

    def position(self, k: int) -> FloatArray:
        """Current position of healthy robot ``k``."""
        return self.q[self.ids.index(k)]

    def keep(self, survivors: Sequence[int], q: FloatArray | None = None) -> None:
        """Keep only ``survivors`` (with new positions ``q`` in their order, if given)."""
        if q is None:
            q = self.q[[self.ids.index(k) for k in survivors]]
        self.q, self.ids = np.array(q, dtype=float), list(survivors)

    def bury(self, robots: Sequence[int], radius: float) -> None:
        """Robots ``robots`` failed for good: they become obstacles ``"robot k"``."""
        for k in robots:
            self.failed.append(k)
            self.failed_obs.append(
                Obstacle(f"robot {k}", self.position(k).copy(), radius, failed_robot=k)
            )


@dataclass
class _MissionRun:
    """The stage sequence of chapter 5 over one :class:`_Team` (no closures)."""

    team: _Team
    waypoints: tuple[Waypoint, ...]
    obstacles: tuple[Obstacle, ...]
    faults: tuple[Fault, ...]
    stages: list[MissionStage]
    events: list[Event]
    notify: Callable[[str], None]
    reconfigure: Callable[..., Any]  # reposition.reconfigure with the mission's parameters
    transport: Callable[..., Any]  # transport.transport with the mission's parameters
    robot_radius: float
    max_time: float | None
    physics: Any = None  # physics.cosim.CoSimulation of a co-simulated mission
    mode: str = "pause"  # RECONFIGURE_MODES
    on_the_move: Callable[..., Any] | None = None  # onthemove.transition with the parameters
    margins: _Margins = field(default_factory=lambda: _Margins())
    reached_last: bool = False
    goal_fixed: dict[tuple[int, tuple[int, ...]], bool] = field(default_factory=dict)
    #: The blocked-goal rule (``motion.escape == "planned"``): ``(keep, d_r)`` -- the
    #: transport's collision range (rho_c, or the filter's clearance when larger) and the
    #: formation's d_r -- or ``None`` (the thesis's mission).
    goal_rule: tuple[float, float] | None = None
    #: the object's velocity between stages (on the move: legs do not stop at faults), m/s
    velocity: FloatArray = field(default_factory=lambda: np.zeros(2))
    #: the last waypoint whose leg is done early: an on-the-move transition reached and
    #: left it, or a braking leg (``_brake_to_rest``) stopped on it; ``transport_leg``
    #: skips the legs up to it
    passed: int = 0

    def __post_init__(self) -> None:
        self.pending_time = sorted(
            (f for f in self.faults if f.at_time is not None),
            key=lambda f: float(f.at_time),  # type: ignore[arg-type]
        )
        self.by_waypoint: dict[int, list[Fault]] = {}
        for f in self.faults:
            if f.at_waypoint is not None:
                self.by_waypoint.setdefault(int(f.at_waypoint), []).append(f)

    def _all_obstacles(self) -> tuple[Obstacle, ...]:
        return tuple(self.obstacles) + tuple(self.team.failed_obs)

    def _fault_events(self, robots: Sequence[int]) -> None:
        for k in robots:
            pos = self.team.position(k).tolist()
            self.events.append(Event("fault", k, self.team.t, detail={"position": pos}))

    def fail_robots(
        self, robots: Sequence[int], leg: int, where: str, heading: int | None = None
    ) -> Failure | None:
        """Apply a fault and reconfigure (Sec. 3.1-3.6); a failure record or ``None``.

        ``heading``: the waypoint the object is heading to (on the move), or ``None``.
        """
        team = self.team
        newly = [k for k in robots if k in team.ids]
        if not newly:
            return None
        survivors = [k for k in team.ids if k not in newly]
        if self.mode == "on_the_move" and heading is not None and len(survivors) >= 3:
            done = self._on_the_move(newly, survivors, heading, where, leg)
            if done is not False:
                return done  # type: ignore[return-value]
            why = self._brake_to_rest(heading)
            if why is not None:
                return why
        if len(survivors) < 3:
            self._fault_events(newly)
            team.bury(newly, self.robot_radius)
            team.keep(survivors)
            return Failure(
                "too_few_robots",
                team.t,
                None,
                (),
                f"fewer than 3 survivors after robots {newly} failed at {where}: "
                f"{len(survivors)} left (Sec. 3.1 needs n - m >= 3)",
                stage=f"fault at {where}",
            )
        self.notify(f"reconfiguration at {where}: robots {newly} failed")
        slipped = self._slipped("reconfiguration", where)
        if slipped is not None:
            self._fault_events(newly)
            team.bury(newly, self.robot_radius)
            team.keep(survivors)
            return slipped
        try:
            res = self.reconfigure(
                team.polygon,
                team.q,
                newly,
                self._all_obstacles(),
                robot_ids=list(team.ids),
                t0=team.t,
            )
        except InfeasibleError as exc:
            self._fault_events(newly)
            team.bury(newly, self.robot_radius)
            team.keep(survivors)
            return Failure(
                "infeasible",
                team.t,
                None,
                (),
                f"reconfiguration at {where} is infeasible: {exc}",
                stage=f"reconfiguration at {where}",
            )
        return self._record_reconfiguration(res, leg, where, survivors, newly)

    def _record_reconfiguration(
        self,
        res: ReconfigurationResult,
        leg: int,
        where: str,
        survivors: list[int],
        newly: Sequence[int] = (),
    ) -> Failure | None:
        """Append a reconfiguration's stage, events and margins; the robots ``newly``
        failed become obstacles and the survivors stand where it left them."""
        team = self.team
        t1 = _end_time(res, team.t)
        self.stages.append(
            MissionStage("reconfiguration", leg, team.t, t1, res, tuple(team.ids), where)
        )
        self.events.extend(res.events)
        self.margins.update(res)
        team.bury(newly, self.robot_radius)
        team.keep(survivors, _survivor_positions(res, team.ids, survivors))
        team.t = t1
        if not res.success:
            return _reconfiguration_failed(res, where, t1)
        return None

    def _on_the_move(
        self, newly: list[int], survivors: list[int], heading: int, where: str, leg: int
    ) -> Failure | bool | None:
        """The on-the-move transition (:mod:`.onthemove`); ``False``: refused (pause).

        A transition that stalls (kind ``trapped``: no progress in
        ``onthemove.STALL_TIME``) or whose queue is stuck (kind ``queue_stuck``: no waiting
        survivor may move on the move, e.g. it would carry almost all the load; every
        survivor then carries) brakes to rest and the survivors finish under the still
        object, as the pause does (event ``pause_fallback``). One whose object stops at
        its waypoint first (kind ``at_goal``) finishes the same way (event
        ``finish_at_rest``): the object would wait there anyway.
        """
        from .onthemove import (
            brake_path,
            brake_room,
            can_hold,
            start_rate,
            sweep_conflict,
            zmp_radius,
        )

        team = self.team
        dyn = self.on_the_move.keywords["dynamics"]  # type: ignore[union-attr]
        rel = team.q[[team.ids.index(k) for k in survivors]] - team.polygon.centroid
        frel = team.q[[team.ids.index(k) for k in newly]] - team.polygon.centroid
        radius = zmp_radius(dyn) + dyn.zmp_margin
        # the object's slowest braking on the move: a quarter of the drive's inradius.
        # Not needed for safety any more (a move starts only when straight braking at its
        # rate clears, onthemove._brakes_in_time), but a survivor in a failed robot's
        # sweep predicts a transition that stalls: without this test (campaign seed 2026
        # mid-leg, 23 missions) more transitions ran and the time on the move was 0.985 x
        # pause instead of 0.93 x (mission 2: 14.48 s instead of the pause's 11.96 s).
        a_slow = 0.25 * dyn.drive_accel * math.cos(math.pi / dyn.polygon_sides)
        rho = float(self.on_the_move.keywords["reposition"].rho_c) + 0.05  # type: ignore[union-attr]
        conflict = sweep_conflict(rel, frel, self.velocity, rho, a_slow, survivors)
        # the transition's first steps brake at its start rate: straight braking from the
        # fault must stay clear of every world-fixed obstacle and failed robot (the
        # filter's clearance)
        kw = self.on_the_move.keywords  # type: ignore[union-attr]
        motion, safety = kw["motion"], kw["safety"]
        keep = float(safety.clearance if safety.clearance is not None else kw["reposition"].rho_c)
        env = obstacle_array(list(self._all_obstacles()))
        world = np.vstack([env.reshape(-1, 2), frel + team.polygon.centroid])
        a0 = start_rate(rel, dyn, safety.verify_tol / motion.dt)
        room = brake_room(rel + team.polygon.centroid, world, self.velocity, keep)
        sp = float(np.linalg.norm(self.velocity))
        r = motion.dt * (dyn.drive_accel + dyn.friction_accel)
        reason = None
        if not can_hold(rel, radius):
            reason = (
                f"the survivors alone do not hold the ZMP disc (radius {radius:.3f} m) about "
                f"the centroid without robots {newly}"
            )
        elif conflict is not None:
            reason = (
                f"robot {conflict[0]} lies in the sweep of failed robot {newly[conflict[1]]} "
                "within the braking distance: it would collide on the move"
            )
        elif room is not None and brake_path(sp, a0, motion.dt, r) > room[0]:
            reason = (
                f"robot {survivors[room[1]]} could not stop at the transition's rate "
                f"({a0:.3f} m/s^2) clear of an obstacle: it would collide on the move"
            )
        if reason is not None:
            self.events.append(
                Event(
                    "pause_fallback",
                    "mrs",
                    team.t,
                    by=tuple(f"robot {k}" for k in newly),
                    detail={"reason": reason, "where": where},
                )
            )
            logger.info("on the move refused at %s: pausing", where)
            return False
        self.notify(f"on-the-move reconfiguration at {where}: robots {newly} failed")
        # the object may go on past waypoints during the transition (it stops at each, as
        # a leg does) unless a fault waits there or at a later time (they act between
        # stages, at the waypoint they name)
        then = []
        if not self.pending_time:
            for j in range(heading, len(self.waypoints) - 1):
                if self.by_waypoint.get(j):
                    break
                then.append(self.waypoints[j + 1].position)
        res = self.on_the_move(  # type: ignore[misc]
            team.polygon,
            team.q,
            list(team.ids),
            newly,
            self.waypoints[heading].position,
            self._all_obstacles(),
            v0=self.velocity,
            t0=team.t,
            then=then,
        )
        t1 = _end_time(res, team.t)
        self.stages.append(
            MissionStage("transition", heading, team.t, t1, res, tuple(survivors), where)
        )
        passed = iter(self.waypoints[heading : heading + res.waypoints_passed])
        self.events.extend(
            replace(e, detail={"waypoint": next(passed).label, **e.detail})
            if e.kind == "goal_reached"
            else e
            for e in res.events
        )
        if res.waypoints_passed:  # the legs to those waypoints are done
            self.passed = heading + res.waypoints_passed - 1
            heading += res.waypoints_passed
        self.margins.update(res)
        team.bury(newly, self.robot_radius)
        team.keep(survivors, res.final_robots)
        team.polygon = res.final_polygon
        team.t = t1
        self.velocity = np.array(res.final_velocity, dtype=float)
        rec = res.failure_record
        if (
            not res.success
            and rec is not None
            and rec.kind in ("trapped", "queue_stuck", "at_goal")
        ):
            if rec.kind == "at_goal":  # the object waits at its waypoint anyway
                kind = "finish_at_rest"
                reason = f"{res.failure} (waypoint {self.waypoints[heading].label})"
                # at rest: |v| <= a_b dt, the kernel's stop (no braking leg)
                self.velocity = np.zeros(2)
            else:
                what = "stalled" if rec.kind == "trapped" else "could not go on"
                kind, reason = "pause_fallback", f"the transition {what}: {res.failure}"
            self.events.append(
                Event(
                    kind,
                    "mrs",
                    team.t,
                    by=tuple(f"robot {k}" for k in newly),
                    detail={"reason": reason, "where": where},
                )
            )
            why = self._brake_to_rest(heading)
            if why is not None:
                return why
            # the still object's stage belongs to the leg the object is on now: past a
            # waypoint, or at rest at the waypoint it headed to (MissionStage.leg)
            moved_on = res.waypoints_passed > 0 or rec.kind == "at_goal"
            return self._reposition_still(survivors, heading if moved_on else leg, where)
        if not res.success:
            return _wrap(
                res.failure_record,
                f"on-the-move reconfiguration at {where} failed: {res.failure}",
                f"transition at {where}",
                t1,
            )
        return None

    def _reposition_still(self, survivors: list[int], leg: int, where: str) -> Failure | None:
        """The survivors reposition under the still object (Sec. 3.5-3.6, no new fault).

        The formation keeps d_r (Eq. 3.1) from the obstacles and failed robots under the
        object. If a spot then lies within the collision range rho_c of one beside it
        (the transition stopped the object next to it: campaign seed 2026 mid-leg
        missions 20, 64 and 99 on main 2f611f8 failed so where the pause succeeds),
        Eq. 3.2 is solved once more keeping d_r also from every point
        within rho_c of the edges (``boundary_distance > -rho_c``: outside, minus an edge
        line's violation, at most the Euclidean distance, so no such point is missed).
        """
        team = self.team
        obs = self._all_obstacles()
        xy = obstacle_array(list(obs)).reshape(-1, 2)
        rho_c = float(self.reconfigure.keywords["iapf"].rho_c)  # type: ignore[union-attr]
        depth = np.asarray(team.polygon.boundary_distance(xy)) if xy.size else np.zeros(0)
        under, near = xy[depth >= -1e-9], xy[depth > -rho_c]
        for avoid in (under, near):
            try:
                res = self.reconfigure(
                    team.polygon, team.q, [], obs, robot_ids=list(team.ids), t0=team.t,
                    avoid=avoid if avoid.shape[0] else None,
                )  # fmt: skip
                break
            except InfeasibleError as exc:
                why = exc
                if avoid.shape[0] == near.shape[0]:  # nothing more to keep off
                    return Failure(
                        "infeasible",
                        team.t,
                        None,
                        (),
                        f"reconfiguration at {where} (after the transition, under the still "
                        f"object) is infeasible: {why}",
                        stage=f"reconfiguration at {where}",
                    )
        return self._record_reconfiguration(res, leg, where, survivors)

    def _record_leg(self, team: _Team, leg: int, tr: TransportResult) -> float:
        """Append a transport leg's stage, events and margins; move the team to its end."""
        t1 = _end_time(tr, team.t)
        self.stages.append(MissionStage("transport", leg, team.t, t1, tr, tuple(team.ids)))
        self.events.extend(tr.events)
        self.margins.update(tr)
        team.polygon = tr.final_polygon
        team.q = np.array(tr.final_robots, dtype=float)
        team.t = t1
        return t1

    def _brake_to_rest(self, heading: int) -> Failure | None:
        """Before a pause from motion: a leg that only brakes to rest (dynamics)."""
        if float(np.linalg.norm(self.velocity)) == 0.0:
            return None
        team = self.team
        tr = self.transport(
            team.polygon,
            team.q,
            self.waypoints[heading].position,
            self._all_obstacles(),
            robot_ids=list(team.ids),
            t0=team.t,
            t_stop=team.t,
            v0=self.velocity,
        )
        t1 = self._record_leg(team, heading, tr)
        self.velocity = np.zeros(2)
        if tr.success:  # it reached its waypoint while braking (event goal_reached): the
            # leg is done, and running it once more would report that waypoint twice
            self.passed = max(self.passed, heading)
        if tr.success or _paused(tr):
            return None
        return _wrap(tr.failure_record, f"braking failed: {tr.failure}", "transport", t1)

    def _slipped(self, stage: str, where: str | None = None) -> Failure | None:
        """Co-simulated: can the next stage start from the measured object (or ``None``)."""
        if self.physics is None:
            return None
        team = self.team
        why = self.physics.check_start(team.polygon, team.q, team.ids, team.t)
        if why is None:
            return None
        label = stage if where is None else f"{stage} at {where}"
        return replace(why, stage=label)

    def apply_time_faults(self, leg: int, heading: int | None = None) -> Failure | None:
        """Faults whose time has come (a time inside a stage acts when it ends)."""
        while self.pending_time and float(self.pending_time[0].at_time) <= self.team.t + 1e-12:  # type: ignore[arg-type]
            f = self.pending_time.pop(0)
            why = self.fail_robots(f.robots, leg, f"t = {float(f.at_time):.3f} s", heading)  # type: ignore[arg-type]
            if why:
                return why
        return None

    def _time_limit(self, leg: int) -> Failure:
        return Failure(
            "mission_time_limit",
            self.team.t,
            None,
            (),
            f"mission time limit {self.max_time:g} s reached before waypoint "
            f"{self.waypoints[leg].label}",
        )

    # -- the blocked goal (beyond the thesis, ``motion.escape = "planned"``) ----------------
    def clear_goal(self, leg: int) -> Failure | None:
        """Re-form under the still object when the formation cannot stand at the goal.

        The rigid MRS reaches centroid c_d only if every robot's spot there,
        ``c_d + (q_i - c_o)``, keeps the collision range ``keep`` from every obstacle and
        failed robot: c_d must lie outside every configuration-space disc of
        :func:`mrs_convex.planning.transport_free_space`. A robot that failed at the
        previous waypoint stays where it failed, so when the next waypoint is nearer than
        the object's size it may stand where a survivor's spot will be: no path to the
        goal exists for this formation (the planner proves it at the end of the leg:
        ``no_path``, "the MRS's goal lies inside the collision range of robot 9 (robot 6)").

        The rule: before the leg, the survivors reconfigure once more under the still
        object, as in Sec. 3.1-3.6 -- a new formation of Eq. 3.2 in which the obstacles
        and failed robots that will lie under the object at the goal are further fixed
        obstacles of Eq. 3.1, moved into the object's current frame (``o - (c_d - c_o)``,
        those within d_r of the object), with the failed robots standing under the
        object now as static supports and obstacles (Eq. 3.1 again); the Hungarian
        reassignment (Eq. 3.3-3.4); the balance-keeping queue (Sec. 3.5-3.6). Every spot
        then keeps d_r >= keep from those points at the goal, so the goal is free. A
        ``goal_blocked`` event names the blocking discs; the stage is a
        ``"reconfiguration"`` whose ``where`` says ``"... for waypoint III (goal
        blocked)"``; its failure is the mission's. A goal still blocked after that
        reconfiguration (or one that its formation cannot keep off) fails the leg with
        kind ``no_path``. Returns ``None`` when the goal is free (or was freed).
        """
        assert self.goal_rule is not None
        keep, d_r = self.goal_rule
        team, wp = self.team, self.waypoints[leg]
        name = f"transport {self.waypoints[leg - 1].label} -> {wp.label}"
        blocked = _goal_blockers(team, wp.position, self._all_obstacles(), keep)
        if not blocked:
            return None
        formation = (leg, tuple(team.ids))  # one re-formation per leg and formation
        if self.goal_fixed.get(formation, False):
            return Failure(
                "no_path",
                team.t,
                "mrs",
                tuple(blocked),
                f"no path: the MRS's goal {wp.label} lies inside the collision range of "
                f"{', '.join(blocked)} also after the reconfiguration for it",
                stage=name,
            )
        self.goal_fixed[formation] = True
        why = self._brake_to_rest(leg)  # on the move: re-form under a still object
        if why is not None:
            return why
        c = team.polygon.centroid
        shift = wp.position - c
        standing = [o for o in team.failed_obs if bool(team.polygon.contains(o.position))]
        under = {o.label for o in standing}
        others = [o for o in self._all_obstacles() if o.label not in under]
        ghosts = np.array([o.position - shift for o in self._all_obstacles()]).reshape(-1, 2)
        ghosts = ghosts[np.asarray(team.polygon.boundary_distance(ghosts)) > -d_r]
        prev = self.waypoints[leg - 1]
        at_prev = float(np.linalg.norm(c - prev.position)) <= keep
        here = f"waypoint {prev.label}" if at_prev else f"t = {team.t:.3f} s"
        where = f"{here} for waypoint {wp.label} (goal blocked)"
        self.events.append(
            Event(
                "goal_blocked",
                "mrs",
                team.t,
                tuple(blocked),
                {
                    "waypoint": wp.label,
                    "goal": wp.position.tolist(),
                    "keep": keep,
                    "avoid": ghosts.tolist(),
                    "reason": f"at waypoint {wp.label} a robot would stand within {keep:g} m "
                    f"of {', '.join(blocked)}",
                },
            )
        )
        self.notify(f"reconfiguration at {where}")
        slipped = self._slipped("reconfiguration", where)
        if slipped is not None:
            return slipped
        ids = list(team.ids) + [int(o.failed_robot) for o in standing]  # type: ignore[arg-type]
        q = np.vstack([team.q] + [o.position[None, :] for o in standing])
        try:
            res = self.reconfigure(
                team.polygon,
                q,
                ids[len(team.ids) :],
                others,
                robot_ids=ids,
                t0=team.t,
                avoid=ghosts,
            )
        except InfeasibleError as exc:
            return Failure(
                "no_path",
                team.t,
                "mrs",
                tuple(blocked),
                f"no path: the MRS's goal {wp.label} is blocked by {', '.join(blocked)} and "
                f"no new formation keeps off them there: {exc}",
                stage=f"reconfiguration at {where}",
            )
        t1 = _end_time(res, team.t)
        self.stages.append(
            MissionStage(
                "reconfiguration",
                leg - 1 if at_prev else leg,
                team.t,
                t1,
                res,
                tuple(team.ids),
                where,
            )
        )
        self.events.extend(e for e in res.events if e.kind != "fault")  # failed earlier
        self.margins.update(res)
        team.keep(list(team.ids), _survivor_positions(res, ids, team.ids))
        team.t = t1
        if not res.success:
            return _reconfiguration_failed(res, where, t1)
        return self.clear_goal(leg)

    def transport_leg(self, leg: int) -> Failure | None:
        """Carry the object to waypoint ``leg``, pausing for timed faults (ch. 4); a leg
        already done (``passed``: a transition went past its waypoint, or a braking leg
        stopped on it) is skipped."""
        team, wps, max_time = self.team, self.waypoints, self.max_time
        name = f"transport {wps[leg - 1].label} -> {wps[leg].label}"
        while True:
            if leg <= self.passed:  # a transition went on past this waypoint
                return None
            if max_time is not None and team.t >= max_time:
                return self._time_limit(leg)
            t_stop = float(self.pending_time[0].at_time) if self.pending_time else None  # type: ignore[arg-type]
            if max_time is not None:
                t_stop = max_time if t_stop is None else min(t_stop, max_time)
            if self.goal_rule is not None:
                why = self.clear_goal(leg)
                if why is not None:
                    return why
                if leg <= self.passed:  # clear_goal braked onto the waypoint
                    return None
            self.notify(name)
            slipped = self._slipped(name)
            if slipped is not None:
                return slipped
            moving = self.mode == "on_the_move"
            tr = self.transport(
                team.polygon,
                team.q,
                wps[leg].position,
                self._all_obstacles(),
                robot_ids=list(team.ids),
                t0=team.t,
                t_stop=t_stop,
                **({"v0": self.velocity, "brake_at_stop": False} if moving else {}),
            )
            if moving:  # the velocity state at the last row (a stopped leg moves on)
                cmd = np.asarray(tr.command, dtype=float)
                self.velocity = (
                    cmd[-2].copy()
                    if tr.stopped and cmd.shape[0] >= 2
                    else (self.velocity if tr.stopped else np.zeros(2))
                )
            self._record_leg(team, leg, tr)
            if tr.success:
                if not _has_goal_event(tr):
                    self.events.append(
                        Event(
                            "goal_reached",
                            "mrs",
                            team.t,
                            detail={
                                "waypoint": wps[leg].label,
                                "centroid": team.polygon.centroid.tolist(),
                            },
                        )
                    )
                return None
            if _paused(tr):
                why = self.apply_time_faults(leg, heading=leg)
                if why is not None:
                    return why
                if max_time is not None and team.t >= max_time - 1e-12:
                    return self._time_limit(leg)
                continue
            return _wrap(tr.failure_record, f"{name} failed: {tr.failure}", name, team.t)

    def execute(self) -> Failure | None:
        """The stage sequence: faults at the start, then each leg and its faults."""
        wps = self.waypoints
        failure = self.fail_robots(
            [k for f in self.by_waypoint.get(0, []) for k in f.robots],
            0,
            f"waypoint {wps[0].label}",
            1,
        )
        if failure is None:
            failure = self.apply_time_faults(0, 1)
        for leg in range(1, len(wps)):
            if failure is not None:
                break
            failure = self.transport_leg(leg)
            nxt = leg + 1 if leg + 1 < len(wps) else None
            if failure is None:
                failure = self.fail_robots(
                    [k for f in self.by_waypoint.get(leg, []) for k in f.robots],
                    leg,
                    f"waypoint {wps[leg].label}",
                    nxt,
                )
            if failure is None:
                failure = self.apply_time_faults(leg, nxt)
            if failure is None and leg == len(wps) - 1:
                self.reached_last = True
        return failure


def _goal_blockers(
    team: _Team, goal: FloatArray, obstacles: Sequence[Obstacle], keep: float
) -> list[str]:
    """Configuration-space discs ``"robot 9 (robot 6)"`` that hold the goal centroid.

    Robot i stands at ``goal + (q_i - c_o)`` when the centroid is at ``goal``; it is
    closer than ``keep`` to obstacle o exactly when ``goal`` lies in the disc of radius
    ``keep`` at ``o - (q_i - c_o)`` (:func:`mrs_convex.planning.transport_free_space`).
    """
    if not obstacles:
        return []
    spots = goal + (team.q - team.polygon.centroid)
    xy = np.array([o.position for o in obstacles])
    d = np.linalg.norm(spots[:, None, :] - xy[None, :, :], axis=-1)
    rows, cols = np.nonzero(d < keep)
    return [f"{obstacles[j].label} (robot {team.ids[i]})" for i, j in zip(rows, cols, strict=True)]


def _wrap(inner: Failure | None, message: str, stage: str, t: float) -> Failure:
    """A stage's failure record, restated for the mission (its message says where)."""
    if inner is None:
        return Failure("infeasible", t, None, (), message, stage=stage)
    return Failure(inner.kind, inner.t, inner.robot, inner.obstacles, message, stage=stage)


def _plain(v: Any) -> bool:
    return v is None or isinstance(v, str | int | float | bool | list | tuple)


def _reconfiguration_failed(res: Any, where: str, t1: float) -> Failure:
    """The mission's failure record for a reconfiguration at ``where`` that failed."""
    return _wrap(
        res.failure_record,
        f"reconfiguration at {where} failed: {res.failure}",
        f"reconfiguration at {where}",
        t1,
    )


def _end_time(result: Any, t0: float) -> float:
    t = getattr(result, "t", None)
    if t is not None and np.size(t):
        return float(np.asarray(t).reshape(-1)[-1])
    return float(getattr(result, "t_end", t0))


def _has_goal_event(result: Any) -> bool:
    return any(e.kind == "goal_reached" for e in result.events)


def _paused(result: Any) -> bool:
    return bool(getattr(result, "stopped", False))


def _survivor_positions(res: Any, ids: Sequence[int], survivors: Sequence[int]) -> FloatArray:
    final = np.array(res.final_positions, dtype=float)
    if final.shape[0] == len(survivors):
        return final
    rows = [list(ids).index(k) for k in survivors]
    return final[rows]
