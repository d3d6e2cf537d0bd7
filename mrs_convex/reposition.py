"""One-by-one repositioning of the healthy robots after severe faults (thesis Sec. 3.1-3.7).

:func:`reconfigure` runs the whole fault-accommodation stage of chapter 3 (Fig. 3.7):

1. the failed robots become static obstacles that keep supporting the object
   (``Obstacle(f"robot {k}", q_k, failed_robot=k)``, Sec. 3.3);
2. a new optimal formation for the survivors (Eq. 3.2, ``formation.solve_formation`` with
   the failed robots as ``faulty`` and the survivors' current positions as ``initial``),
   unless explicit ``targets=`` spots are given;
3. the Hungarian reassignment of spots (Eq. 3.3-3.4, :func:`assignment.assign_targets`);
4. the queue of Sec. 3.6 (default: survivors in increasing thesis number). For the robot
   whose turn it is, the balance test of Sec. 3.5 (:func:`balance.reposition_feasible`,
   neighbours in the support polygon of every robot under the object, failed ones
   included) decides whether it may move now; if not it is *deferred* and the next one
   tries. Beyond the thesis, a robot is also deferred while another robot stands within
   the collision range ``rho_c`` of its target (it would have to collide to arrive);
5. the mover follows the IAPF (Eq. 3.6, 3.9, 3.10, 3.11) with explicit Euler at
   ``motion.dt``, avoiding the environment obstacles, the failed robots and the waiting
   survivors (all of them obstacles of Eq. 3.8, labelled ``"robot k"``). The conditions of
   Sec. 3.6 drive it: the *local-minimum condition* (``iapf.local_minimum_condition``, or a
   stall over ``motion.stall_time``) triggers the four steps of Sec. 3.4
   (``iapf.choose_temporary_target``); the *reaching-temporary-target condition*
   (``motion.temp_tol``) restores the real target; the *reaching-final-target condition*
   (``motion.goal_tol``) ends the move and the next robot in the queue starts. The move
   runs on the simulation kernel (:func:`mrs_convex.sim.simulate` with a
   :class:`MoverController`, a :class:`~mrs_convex.sim.MoverState`, the clearance,
   boundary and balance monitors and the ``"progress"`` stall rule).

With ``motion.escape = "planned"`` (beyond the thesis) a robot whose target the planner
proves unreachable behind a wall that holds a survivor still waiting to move is deferred
too (the waiting robot's move may open the way), and a trapped robot escapes by the
planner's waypoints (:mod:`mrs_convex.sim.escape`).

When ``safety`` is given and enabled, every IAPF command goes through
``safety.SafetyFilter.filter_mover`` (with the other supports, so the balance cone is
enforced); without it the thesis's IAPF runs exactly. The filter's status is logged per
step; a ``"relaxed"`` or ``"hold"`` episode raises a ``safety_relaxed`` / ``safety_hold``
event. A held robot stands still, so the stall form of the local-minimum condition fires
after ``motion.stall_time`` and a temporary target is tried.

Unless ``formation`` is given, the new formation keeps the robot radius from the
boundary (``FormationParams(margin=r)``): spots on the boundary itself cannot be reached
under Eq. 3.10 (see :func:`reconfigure`).

At every step the run measures, beyond the thesis, the mover's clearance (centre distance
to every obstacle, failed robot and other robot), its inward distance to the object
boundary and the depth of c_o inside the convex hull of all supporting robots. A
collision (clearance below ``rho_c``), a robot leaving the object, or the object tipping
(depth below zero) ends the run with ``success=False`` and a ``failure`` event, as do a
stuck queue, a trapped robot without a feasible temporary target, more than
``motion.max_escapes`` escapes, or ``motion.max_time`` exceeded.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .assignment import Assignment, assign_targets
from .balance import RepositionQueue, reposition_feasible
from .events import Event, Failure
from .exceptions import InfeasibleError, InvalidInputError, SolverError
from .geometry import ConvexPolygon, Obstacle, as_points, hull_margin
from .iapf import (
    _robot_forces,
    as_point_fast,
    as_points_fast,
    cap_speed,
    choose_temporary_target,
    involved_obstacles,
)
from .params import DynamicsParams, FormationParams, IAPFParams, MotionParams, SafetyParams
from .sim.escape import EscapeChoice, EscapePolicy, planned_leg
from .sim.loop import Command, MoverState, State, simulate
from .sim.monitors import Balance, Boundary, Clearance
from .sim.trajectory import TemporaryTarget, Trajectory, Violation
from .util import (
    check_obstacles,
    check_robot_ids,
    check_robot_number,
    check_time,
    check_type,
    finite_or_none,
    obstacle_dict,
)

__all__ = ["MoverController", "ReconfigurationResult", "RobotMove", "reconfigure"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Slack of the invariant checks (collision, boundary, balance), m.
_CHECK_TOL = 1e-9


@dataclass
class RobotMove:
    """The repositioning of one healthy robot: every step of its IAPF run.

    Sample ``k`` is the state at ``times[k]`` and the forces and command computed there
    (the command is integrated to give sample ``k + 1``). Force components are m/s.
    The kernel's record is :attr:`trajectory`; ``times`` / ``path`` are this stage's
    names for its ``t`` / ``positions[:, row]`` (``t`` and ``positions`` work here too).

    Attributes
    ----------
    robot
        Thesis number.
    start, target
        (2,) position when the move began, and the assigned spot, m.
    times
        (k,) simulated times, s.
    path
        (k, 2) positions, m.
    goal
        (k, 2) the active goal: the target or a temporary target (Sec. 3.4), m.
    att, rep_o, rep_e, total
        (k, 2) F_att (Eq. 3.6), the sum over obstacles of F_rep.o1 + F_rep.o2 (Eq. 3.9),
        F_rep.e1 + F_rep.e2 (Eq. 3.10) and the resultant (Eq. 3.11, before the cap).
    nominal
        (k, 2) the IAPF command (``total`` capped at v_max).
    command
        (k, 2) the command integrated (``nominal``, or the safety filter's output).
    clearance, boundary, balance
        (k,) centre distance to the nearest obstacle / failed / other robot, inward
        distance to the object boundary, depth of c_o in the support hull, m.
    safety_changed, safety_correction, safety_qp_time
        (k,) per-step safety-filter record (False / 0 without a filter).
    safety_status
        Per-step filter status (``"off"`` where no filter ran).
    temporary_targets
        One :class:`~mrs_convex.sim.TemporaryTarget` per temporary target taken (``target``
        is the point, ``rule`` the level ``"thesis"`` / ``"relaxed"``).
    reached
        The reaching-final-target condition held.
    robot_ids
        Thesis numbers of the rows of ``positions``.
    positions
        (k, n, 2) every robot under the object at every step (the mover's row is
        ``path``; the others stand still while it moves), m.
    failure_record
        Why the move failed (:class:`~mrs_convex.events.Failure`), or ``None``.
    trajectory
        The kernel's record of the move.
    """

    robot: int
    start: FloatArray
    target: FloatArray
    times: FloatArray
    path: FloatArray
    goal: FloatArray
    att: FloatArray
    rep_o: FloatArray
    rep_e: FloatArray
    total: FloatArray
    nominal: FloatArray
    command: FloatArray
    clearance: FloatArray
    boundary: FloatArray
    balance: FloatArray
    safety_changed: NDArray[np.bool_]
    safety_correction: FloatArray
    safety_qp_time: FloatArray
    safety_status: list[str]
    temporary_targets: list[TemporaryTarget] = field(default_factory=list)
    reached: bool = False
    robot_ids: tuple[int, ...] = ()
    positions: FloatArray | None = None
    failure_record: Failure | None = None
    trajectory: Trajectory | None = field(default=None, repr=False)

    @classmethod
    def from_trajectory(
        cls, traj: Trajectory, row: int, start: FloatArray, target: FloatArray
    ) -> RobotMove:
        """The move's record from the kernel's :class:`~mrs_convex.sim.Trajectory`."""
        return cls(
            robot=int(traj.robot),  # type: ignore[arg-type]
            start=np.array(start, dtype=float),
            target=np.array(target, dtype=float),
            times=traj.t,
            path=traj.positions[:, row, :],
            goal=traj.goal,
            att=traj.forces["att"],
            rep_o=traj.forces["rep_o"],
            rep_e=traj.forces["rep_e"],
            total=traj.total,
            nominal=traj.nominal,
            command=traj.command,
            clearance=traj.values["clearance"],
            boundary=traj.values["boundary"],
            balance=traj.values["balance"],
            safety_changed=traj.safety_changed,
            safety_correction=traj.safety_correction,
            safety_qp_time=traj.safety_qp_time,
            safety_status=list(traj.safety_status),
            temporary_targets=list(traj.temporary_targets),
            reached=traj.success,
            robot_ids=traj.robot_ids,
            positions=traj.positions,
            failure_record=traj.failure,
            trajectory=traj,
        )

    @property
    def failure(self) -> str | None:
        """Why the move failed, or ``None``."""
        return None if self.failure_record is None else self.failure_record.message

    @property
    def status(self) -> str:
        """``"reached"`` or ``"failed"`` (:data:`mrs_convex.sim.RUN_STATUSES`)."""
        return "reached" if self.reached else "failed"

    @property
    def success(self) -> bool:
        """True when the robot reached its spot (``reached``)."""
        return self.reached

    @property
    def t(self) -> FloatArray:
        """(k,) the kernel's name for ``times`` (:class:`~mrs_convex.sim.Trajectory`), s."""
        return self.times

    @property
    def force_magnitude(self) -> FloatArray:
        """(k,) |F|, the resultant force plotted in Fig. 3.9-3.10, m/s."""
        return np.linalg.norm(self.total, axis=1)

    @property
    def travel(self) -> float:
        """Length of the travelled path, m."""
        if self.path.shape[0] < 2:
            return 0.0
        return float(np.sum(np.linalg.norm(np.diff(self.path, axis=0), axis=1)))

    @property
    def t_start(self) -> float:
        """Time of the first sample, s."""
        return float(self.times[0])

    @property
    def t_end(self) -> float:
        """Time of the last sample, s."""
        return float(self.times[-1])

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-able form (per-step arrays only when ``arrays``)."""
        out: dict[str, Any] = {
            "robot": self.robot,
            "start": self.start.tolist(),
            "target": self.target.tolist(),
            "t_start": self.t_start,
            "t_end": self.t_end,
            "steps": int(self.times.shape[0]),
            "travel": self.travel,
            "reached": self.reached,
            "temporary_targets": [tt.as_dict() for tt in self.temporary_targets],
            "min_clearance": finite_or_none(float(np.min(self.clearance))),
            "min_boundary": float(np.min(self.boundary)),
            "min_balance": finite_or_none(float(np.min(self.balance))),
            "failure": self.failure,
            "failure_record": None
            if self.failure_record is None
            else self.failure_record.as_dict(),
            "robot_ids": list(self.robot_ids),
        }
        if arrays:
            for name in (
                "times",
                "path",
                "goal",
                "att",
                "rep_o",
                "rep_e",
                "total",
                "nominal",
                "command",
                "boundary",
                "safety_changed",
                "safety_correction",
                "safety_qp_time",
            ):
                out[name] = np.asarray(getattr(self, name)).tolist()
            out["clearance"] = [finite_or_none(x) for x in self.clearance]
            out["balance"] = [finite_or_none(x) for x in self.balance]
            out["force_magnitude"] = self.force_magnitude.tolist()
            out["safety_status"] = list(self.safety_status)
            if self.positions is not None:
                out["positions"] = self.positions.tolist()
        return out


@dataclass
class ReconfigurationResult:
    """Outcome of :func:`reconfigure` (thesis ch. 3).

    Attributes
    ----------
    polygon
        The object.
    robot_ids
        Thesis numbers of the rows of ``start_positions`` / ``final_positions``.
    failed
        Thesis numbers of the robots that failed (static supports and obstacles).
    survivors
        Thesis numbers of the healthy robots, in row order.
    start_positions, final_positions
        (n, 2) every robot under the object before and after, m.
    spots
        (s, 2) the new formation (Eq. 3.2), m.
    targets
        Thesis number -> assigned spot (2,), m.
    assignment
        The Hungarian assignment (rows = ``survivors``).
    formation
        ``FormationResult.to_dict()`` of the solve, or ``{"given": True}`` for explicit
        targets.
    planned_order, executed_order
        Queue order, and the order in which robots actually moved (deferrals change it):
        ``executed_order == tuple(moves)``. A failed run's last entry is the robot whose
        move failed (its :class:`RobotMove` has ``reached == False`` and the failure).
    moves
        Thesis number -> :class:`RobotMove`, one per robot that moved, in executed order.
    events
        The narrative (fault, formation, assignment, deferred, local_minimum,
        temporary_target, escaped, reached, safety_*, failure).
    travel
        Thesis number -> travelled path length, m (0 for robots that never moved).
    success, failure
        Whether every survivor reached its spot, and why not.
    min_clearance, min_boundary_margin, min_balance_margin
        Minima over the run (initial configuration included) of the movers' clearance,
        of every robot's inward distance to the boundary, and of c_o's depth in the
        support hull, m.
    t0, t_end
        Start and end time, s.
    failed_obstacles
        The failed robots as obstacles ``Obstacle(f"robot {k}", q_k, r, failed_robot=k)``
        (for the transport stage that follows).
    failure_record
        The failure as a record (kind, t, robot, obstacles, message), or ``None``.
    obstacles
        The environment obstacles the stage ran with.
    params
        The parameters it ran with (formation, iapf, motion, safety), as dictionaries.
    """

    polygon: ConvexPolygon
    robot_ids: tuple[int, ...]
    failed: tuple[int, ...]
    survivors: tuple[int, ...]
    start_positions: FloatArray
    final_positions: FloatArray
    spots: FloatArray
    targets: dict[int, FloatArray]
    assignment: Assignment
    formation: dict[str, Any]
    planned_order: tuple[int, ...]
    executed_order: tuple[int, ...]
    moves: dict[int, RobotMove]
    events: list[Event]
    travel: dict[int, float]
    success: bool
    failure: str | None
    min_clearance: float
    min_boundary_margin: float
    min_balance_margin: float
    t0: float
    t_end: float
    failed_obstacles: list[Obstacle] = field(default_factory=list)
    failure_record: Failure | None = None
    obstacles: list[Obstacle] = field(default_factory=list)
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        """``"reached"`` (every survivor on its spot) or ``"failed"``."""
        return "reached" if self.success else "failed"

    def violations(self, tol: float = 1e-9) -> list[Violation]:
        """Every monitor's violation episodes over the moves, in time order
        (:meth:`mrs_convex.sim.Trajectory.violations`)."""
        out = [
            v
            for m in self.moves.values()
            if m.trajectory is not None
            for v in m.trajectory.violations(tol)
        ]
        return sorted(out, key=lambda v: v.t_start)

    def events_of(self, kind: str, robot: int | None = None) -> list[Event]:
        """Events of one kind (optionally of one robot)."""
        return [e for e in self.events if e.kind == kind and (robot is None or e.robot == robot)]

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-able form (per-step arrays of the moves only when ``arrays``)."""
        return {
            "object": {
                "vertices": self.polygon.vertices.tolist(),
                "centroid": self.polygon.centroid.tolist(),
            },
            "robot_ids": list(self.robot_ids),
            "failed": list(self.failed),
            "survivors": list(self.survivors),
            "start_positions": self.start_positions.tolist(),
            "final_positions": self.final_positions.tolist(),
            "spots": self.spots.tolist(),
            "targets": {str(k): v.tolist() for k, v in self.targets.items()},
            "assignment": self.assignment.to_dict(),
            "formation": self.formation,
            "planned_order": list(self.planned_order),
            "executed_order": list(self.executed_order),
            "moves": {str(k): m.to_dict(arrays) for k, m in self.moves.items()},
            "events": [e.as_dict() for e in self.events],
            "travel": {str(k): float(v) for k, v in self.travel.items()},
            "success": self.success,
            "status": self.status,
            "failure": self.failure,
            "min_clearance": finite_or_none(self.min_clearance),
            "min_boundary_margin": finite_or_none(self.min_boundary_margin),
            "min_balance_margin": finite_or_none(self.min_balance_margin),
            "t0": float(self.t0),
            "t_end": float(self.t_end),
            "failed_obstacles": [
                {"label": o.label, "position": o.position.tolist(), "radius": o.radius}
                for o in self.failed_obstacles
            ],
            "failure_record": None
            if self.failure_record is None
            else self.failure_record.as_dict(),
            "obstacles": [obstacle_dict(o) for o in self.obstacles],
            "params": self.params,
        }


# -- input checks ------------------------------------------------------------------------


def _as_list(value: Any, what: str) -> list[Any]:
    """``list(value)`` for a sequence of things (not a string, mapping or array row)."""
    if value is None or isinstance(value, str | bytes | Mapping):
        raise InvalidInputError(f"{what} must be a sequence, got {value!r}")
    try:
        return list(value)
    except TypeError as exc:
        raise InvalidInputError(f"{what} must be a sequence, got {value!r}") from exc


def _check_inputs(
    polygon: ConvexPolygon,
    positions: ArrayLike,
    failed: Sequence[int] | int,
    obstacles: Sequence[Obstacle] | None,
    robot_ids: Sequence[int] | None,
    iapf: IAPFParams,
) -> tuple[FloatArray, list[int], list[int], list[int], list[Obstacle]]:
    if not isinstance(polygon, ConvexPolygon):
        raise InvalidInputError(f"polygon must be a ConvexPolygon, got {type(polygon).__name__}")
    q = as_points(positions, "positions", allow_empty=False)
    n = q.shape[0]
    ids = list(check_robot_ids(robot_ids, n))
    if isinstance(failed, int | np.integer) and not isinstance(failed, bool):
        fl = [int(failed)]
    else:
        fl = [check_robot_number(k, "failed entry") for k in _as_list(failed, "failed")]
    for k in fl:
        if k not in ids:
            raise InvalidInputError(f"failed robot {k} does not exist; robots are {ids}")
    if len(set(fl)) != len(fl):
        raise InvalidInputError(f"failed lists a robot twice: {fl}")
    survivors = [k for k in ids if k not in fl]
    if len(survivors) < 3:
        raise InfeasibleError(
            f"only {len(survivors)} healthy robot(s) {survivors} remain after the faults of "
            f"{fl}; at least 3 are needed to balance the object (Sec. 3.1, n - m >= 3)"
        )
    obs = check_obstacles(obstacles, reserved=[f"robot {k}" for k in ids])
    inside = np.asarray(polygon.contains(q), dtype=bool)
    if not np.all(inside):
        k = ids[int(np.flatnonzero(~inside)[0])]
        raise InvalidInputError(
            f"robot {k} at {q[ids.index(k)].tolist()} is not under the object (Eq. 2.8)"
        )
    for k in survivors:
        p = q[ids.index(k)]
        for o in obs:
            d = float(np.linalg.norm(p - o.position))
            if d < iapf.rho_c:
                raise InvalidInputError(
                    f"obstacle {o.label!r} at {o.position.tolist()} overlaps the start of "
                    f"robot {k} at {p.tolist()}: centre distance {d:.4f} m < rho_c = "
                    f"{iapf.rho_c} m"
                )
        for j in ids:
            if j != k and float(np.linalg.norm(p - q[ids.index(j)])) < iapf.rho_c:
                raise InvalidInputError(
                    f"robots {k} and {j} start closer than rho_c = {iapf.rho_c} m"
                )
    depth = hull_margin(polygon.centroid, q)
    if depth < -_CHECK_TOL:
        raise InvalidInputError(
            f"the robots do not balance the object at the start: the centroid lies "
            f"{-depth:.4f} m outside their convex hull"
        )
    return q, ids, fl, survivors, obs


# -- the run -----------------------------------------------------------------------------


class MoverController:
    """One repositioning robot under the IAPF (Sec. 3.3-3.4): a ``sim.Controller``.

    The desired velocity is Eq. 3.11 (:func:`iapf.robot_forces`: attraction Eq. 3.6,
    obstacle repulsion Eq. 3.9, edge repulsion Eq. 3.10) capped at v_max; the filter is
    :meth:`SafetyFilter.filter_mover` with the other supports (balance cone); a trapped
    robot picks a temporary target by the four steps of Sec. 3.4
    (:func:`iapf.choose_temporary_target`, never one it used before). Implements
    ``sim.escape.TargetChooser``.

    Parameters
    ----------
    robot, row
        The mover's thesis number and its row in the team's positions.
    robot_ids
        Thesis numbers of the team's rows.
    target
        Its spot (2,), m.
    polygon
        The object.
    obstacles, labels
        (m, 2) centres of everything it avoids (environment obstacles, then the other
        robots) and their labels.
    supports
        (s, 2) the other robots under the object (failed ones included), m.
    iapf, motion
        Table 3.1 and the thresholds.
    """

    def __init__(
        self,
        robot: int,
        row: int,
        robot_ids: Sequence[int],
        target: FloatArray,
        polygon: ConvexPolygon,
        obstacles: FloatArray,
        labels: Sequence[str],
        supports: FloatArray,
        iapf: IAPFParams,
        motion: MotionParams,
        *,
        keep: float | None = None,
    ) -> None:
        #: The mover slides under the object: drive limit only (no friction / ZMP).
        self.carries_object = False
        self.robot = robot
        #: Centre distance the planned escape keeps (the safety filter's clearance, or rho_c).
        self.keep = iapf.rho_c if keep is None else max(float(keep), iapf.rho_c)
        self.row = row
        self.robot_ids = tuple(robot_ids)
        self.target = np.array(target, dtype=float)
        self.polygon = polygon
        self.c_o = polygon.centroid
        self.obs = as_points_fast(obstacles, "obstacles")
        self.labels = list(labels)
        self.supports = supports
        self.iapf = iapf
        self.motion = motion
        self._setup: tuple[Any, Any] | None = None  # (filter, its MoverSetup)

    def point(self, state: State) -> FloatArray:
        return state.positions[self.row]

    def command(self, state: State, goal: FloatArray) -> Command:
        # = robot_forces(q, goal, polygon, obs, iapf, c_o) without re-validating the
        # obstacles (checked once, here at construction) or building RobotForces
        q = as_point_fast(state.positions[self.row], "robot position")
        goal = as_point_fast(goal, "target")
        att, _, _, s1, s2, e1, e2, total = _robot_forces(
            q, goal, self.polygon, self.obs, self.iapf, self.c_o
        )
        forces = {"att": att, "rep_o": s1 + s2, "rep_e": e1 + e2}
        return Command(cap_speed(total, self.iapf.v_max), total, forces)

    def filter(self, safety: Any, state: State, nominal: FloatArray, **dynamic: Any) -> Any:
        # = safety.filter_mover(q, nominal, polygon, obs, supports): the fixed part (the
        # clearance set, the balance half-planes) is prepared once per move and filter
        if self._setup is None or self._setup[0] is not safety:
            self._setup = (safety, safety.mover_setup(self.polygon, self.obs, self.supports))
        q = state.positions[self.row]
        return safety.filter_mover_setup(self._setup[1], q, nominal, **dynamic)

    def reached_event(self, t: float, state: State, error: float, escapes: int) -> Event:
        q = state.positions[self.row]
        logger.info("robot %d reached its target at t=%.3f s", self.robot, t)
        return Event(
            "reached",
            self.robot,
            t,
            detail={"position": q.tolist(), "error": error, "escapes": escapes},
        )

    def failure_message(self, kind: str, state: State, escapes: int, reason: str | None) -> str:
        q = state.positions[self.row]
        where = np.round(q, 4).tolist()
        if kind == "time_limit":
            d = float(np.linalg.norm(self.target - q))
            return (
                f"robot {self.robot} did not reach its target within motion.max_time = "
                f"{self.motion.max_time} s (distance left {d:.4f} m)"
            )
        if kind == "trapped":
            return (
                f"robot {self.robot} trapped again at {where} after {escapes} temporary "
                "targets (motion.max_escapes)"
            )
        msg = f"robot {self.robot} trapped at {where}: {reason}"
        edge_t = float(self.polygon.boundary_distance(self.target))
        if not self.involved(state) and edge_t < self.iapf.rho_e:
            msg += (
                f"; its target lies {edge_t:.4f} m from the object boundary, inside the edge "
                f"field (rho_e = {self.iapf.rho_e} m), where Eq. 3.10 holds the robot back: "
                "solve the formation with a boundary margin (FormationParams.margin, e.g. "
                "the robot radius)"
            )
        return msg

    # -- the planned escape (sim.escape.PlanningChooser, beyond the thesis) ---------------
    @property
    def subject(self) -> str:
        return f"robot {self.robot}"

    @property
    def trap_radius(self) -> float:
        """Two traps within the repulsive range rho_o sharing an obstacle are one trap."""
        return self.iapf.rho_o

    def plan(self, state: State, real_goal: FloatArray, refine: int = 0) -> Any:
        """Shortest collision-free path to the target (:func:`planning.plan_robot_escape`).

        Free space: the object (the boundary monitor's limit) minus the discs of radius
        rho_c (the safety filter's clearance when it is larger) around the environment
        obstacles, the failed and the waiting robots, inside the balance cone of Sec. 3.5
        when the other supports do not hold c_o alone. Long legs are split at rho_o: the
        repulsion of Eq. 3.9 scales with rho_att^n, so a near waypoint keeps the field's
        saddle points away.
        """
        from .planning import PlannerParams, plan_robot_escape  # scipy.sparse: lazily

        return plan_robot_escape(
            state.positions[self.row],
            real_goal,
            self.polygon,
            self.obs,
            self.labels,
            rho_c=self.keep,
            params=PlannerParams(
                max_step=planned_leg(self.iapf.rho_o, self.motion.temp_tol, refine)
            ),
            supports=self.supports,
            centroid=self.c_o,
        )

    # -- Sec. 3.4 (sim.escape.TargetChooser) ------------------------------------------------
    def involved(self, state: State) -> tuple[str, ...]:
        """Step 1: the obstacles whose repulsive range holds the robot, nearest first."""
        inv = involved_obstacles(state.positions[self.row], self.obs, self.iapf.rho_o)
        return tuple(self.labels[j] for j in inv)

    def trap_detail(self, state: State, force: float, heading_temporary: bool) -> dict[str, Any]:
        return {
            "position": state.positions[self.row].tolist(),
            "force": force,
            "heading_to": "temporary" if heading_temporary else "target",
        }

    def choose(
        self,
        state: State,
        real_goal: FloatArray,
        active_goal: FloatArray,
        used: Sequence[TemporaryTarget],
    ) -> EscapeChoice:
        q = state.positions[self.row]
        choice = choose_temporary_target(
            q,
            real_goal,
            self.polygon,
            self.obs,
            self.iapf,
            centroid=self.c_o,
            exclude=np.array([tt.target for tt in used]).reshape(-1, 2),
            exclude_radius=self.motion.temp_tol,
        )
        if choice.target is None:
            return EscapeChoice(None, reason=str(choice.reason))
        by = tuple(self.labels[j] for j in choice.involved)
        src = self.labels[int(choice.source[choice.chosen])]  # type: ignore[index]
        info = {
            "point": choice.target.tolist(),
            "level": choice.level,
            "from_obstacle": src,
            "involved": list(by),
            "candidates": choice.candidates.tolist(),
            "feasible": [bool(b) for b in choice.feasible],
        }
        return EscapeChoice(
            target=choice.target.copy(),
            robot=self.robot,
            obstacle=src,
            source_point=choice.target.copy(),
            involved=by,
            rule=str(choice.level),
            n_candidates=int(choice.candidates.shape[0]),
            n_feasible=int(np.count_nonzero(choice.feasible)),
            detail=info,
            event_by=by,
            event_detail=info,
        )

    def escaped_detail(self, state: State, temp: TemporaryTarget) -> dict[str, Any]:
        return {"position": state.positions[self.row].tolist(), "temporary": temp.target.tolist()}


def _stall_rule(dynamics: DynamicsParams | None) -> str:
    """The stall rule of a repositioning: ``"progress"`` (Sec. 3.6, the kinematic model)
    or ``"settling"`` with velocity state (:class:`~mrs_convex.sim.escape.SettlingStall`)."""
    return "settling" if dynamics is not None and dynamics.enabled else "progress"


def _move_robot(
    robot: int,
    row: int,
    positions: FloatArray,
    robot_ids: Sequence[int],
    target: FloatArray,
    polygon: ConvexPolygon,
    obs: FloatArray,
    obs_labels: list[str],
    supports: FloatArray,
    iapf: IAPFParams,
    motion: MotionParams,
    safety_filter: Any,
    t_start: float,
    dynamics: DynamicsParams | None = None,
    *,
    physics: Any = None,
) -> RobotMove:
    """Simulate one robot's IAPF repositioning (Sec. 3.3-3.6) on the kernel.

    With ``physics`` (a :class:`~mrs_convex.physics.cosim.CoSimulation`) the move runs on
    its MuJoCo state source: the mover slides without friction, the object is measured.
    """
    keep = getattr(safety_filter, "rho", None)  # the filter's barrier radius
    ctrl = MoverController(
        robot, row, robot_ids, target, polygon, obs, obs_labels, supports, iapf, motion, keep=keep
    )
    rows = [row]
    monitors: tuple[Any, ...] = (
        Clearance(obs, obs_labels, rows, robot_ids, iapf.rho_c, tol=_CHECK_TOL),
        Boundary(polygon, rows, robot_ids, tol=_CHECK_TOL),
        Balance(supports, rows, robot_ids, tol=_CHECK_TOL),
    )
    source: Any = MoverState(positions, row, polygon.centroid)
    if physics is not None:  # co-simulation: the object's pose is measured in MuJoCo
        source = physics.mover_source(polygon, positions, row, robot_ids, t_start)
        monitors += physics.monitors()
    traj = simulate(
        ctrl,
        source,
        motion,
        target,
        safety=safety_filter,
        monitors=monitors,
        # with velocity state a turning robot makes no progress but moves: "settling"
        escape=EscapePolicy(ctrl, target, motion, stall=_stall_rule(dynamics)),
        t0=t_start,
        dynamics=dynamics,
    )
    return RobotMove.from_trajectory(traj, row, positions[row], target)


def reconfigure(
    polygon: ConvexPolygon,
    positions: ArrayLike,
    failed: Sequence[int] | int,
    obstacles: Sequence[Obstacle] | None = (),
    *,
    formation: FormationParams | None = None,
    iapf: IAPFParams | None = None,
    motion: MotionParams | None = None,
    safety: SafetyParams | None = None,
    queue: Sequence[int] | None = None,
    targets: ArrayLike | None = None,
    formation_kwargs: Mapping[str, Any] | None = None,
    robot_ids: Sequence[int] | None = None,
    t0: float = 0.0,
    dynamics: DynamicsParams | None = None,
    physics: Any = None,
    avoid: ArrayLike | None = None,
) -> ReconfigurationResult:
    """Accommodate severe faults: new formation, reassignment, one-by-one repositioning.

    Sec. 3.1 (Eq. 3.2), Sec. 3.2 (Eq. 3.3-3.4), Sec. 3.3-3.6 (Eq. 3.5-3.14), Fig. 3.7.

    Parameters
    ----------
    polygon
        The object (its centroid c_o, Eq. 2.4, must be inside the robots' hull).
    positions
        (n, 2) every robot currently under the object, m.
    failed
        Thesis numbers of the robots that failed now. They stay as static supports and
        become obstacles ``"robot k"``.
    obstacles
        Environment obstacles (``geometry.Obstacle``), e.g. ``A``, ``B``, or robots that
        failed earlier.
    formation
        Table 2.1 parameters of the new formation (Eq. 3.2). The default is Table 2.1 with
        ``margin = r`` (0.1 m): spots exactly on the boundary (``margin = 0``, Eq. 2.8)
        cannot be reached under the IAPF, whose edge repulsion (Eq. 3.10) grows as
        ``1/rho_e'`` there and stops a robot about 0.14 m short (measured with Table 3.1:
        targets 0.04 m or more inside the boundary are reached within ``goal_tol``).
    iapf
        Table 3.1 (default ``IAPFParams()``).
    motion
        Time step and the thresholds of Sec. 3.6 (default ``MotionParams()``).
    safety
        QP safety layer on the IAPF commands; ``None`` or ``enabled=False`` runs the
        thesis's IAPF exactly.
    queue
        Repositioning order of the survivors (thesis numbers); default increasing number.
    targets
        (s, 2) explicit spots of the new formation instead of solving Eq. 3.2 (they are
        still assigned by the Hungarian method).
    formation_kwargs
        Passed on to ``formation.solve_formation`` (``method``, ``backend``, ``starts``,
        ``seed``, ...).
    robot_ids
        Thesis numbers of the rows of ``positions`` (default 1..n).
    t0
        Time of the faults, s: event times continue from it.
    dynamics
        ``None`` or disabled (default here, the thesis's stage): the kinematic model.
        Enabled :class:`~mrs_convex.params.DynamicsParams`: each mover has velocity state,
        starts and ends at rest and keeps its drive limit (and, with ``safety``, the
        braking-aware keep-in, clearance and balance rows); :mod:`mrs_convex.sim.dynamics`.
    physics
        ``None`` (kinematic) or a :class:`~mrs_convex.physics.cosim.CoSimulation`: every
        move runs on its MuJoCo state source (the mover SLIDEs, the other robots --
        the failed ones too -- SUPPORT; the object's pose is measured; a fall ends the
        move with failure ``"object_fell"``).
    avoid
        (k, 2) further points that the spots of the new formation keep at least d_r
        from, in the object's current frame: Eq. 3.1 with these points as fixed
        obstacles (beyond the thesis). :func:`mrs_convex.mission.run_mission` passes the
        obstacles and failed robots that will lie under the object at the next
        waypoint, moved into the object's current frame (``o - (c_goal - c_o)``), so
        that the formation can stand at that waypoint. Ignored with ``targets``.

    Returns
    -------
    ReconfigurationResult
        ``success=False`` with a ``failure`` reason if the stage could not complete.

    Raises
    ------
    InvalidInputError
        Malformed input: a failed robot that does not exist, a robot outside the object,
        an obstacle within ``rho_c`` of a survivor's start, an unbalanced start, a queue
        that is not a permutation of the survivors, bad ``targets``.
    InfeasibleError
        Fewer than 3 survivors (Sec. 3.1), or a spot within ``rho_c`` of an obstacle.
    SolverError
        The formation solver or the safety filter failed.
    """
    if formation is None:
        # A body radius inside the object: with margin 0 the optimal spots lie on the
        # boundary, where the edge field of Eq. 3.10 stops the robots ~0.14 m short.
        formation = FormationParams().for_reconfiguration()  # margin = r, as in a mission
    iapf = IAPFParams() if iapf is None else iapf
    motion = MotionParams() if motion is None else motion
    check_type(formation, FormationParams, "formation")
    check_type(iapf, IAPFParams, "iapf")
    check_type(motion, MotionParams, "motion")
    check_type(dynamics, DynamicsParams, "dynamics")
    check_type(safety, SafetyParams, "safety")
    t0 = check_time(t0, "t0")  # type: ignore[assignment]
    q0, ids, fl, survivors, env = _check_inputs(
        polygon, positions, failed, obstacles, robot_ids, iapf
    )
    q = q0.copy()
    c_o = polygon.centroid
    t = float(t0)
    events: list[Event] = []
    for k in fl:
        events.append(Event("fault", k, t, detail={"position": q[ids.index(k)].tolist()}))
    failed_obs = [
        Obstacle(f"robot {k}", q[ids.index(k)].copy(), formation.r, failed_robot=k) for k in fl
    ]
    surv_rows = [ids.index(k) for k in survivors]
    s_pos = q[surv_rows]
    f_pos = q[[ids.index(k) for k in fl]] if fl else np.zeros((0, 2))

    # -- new optimal formation, Eq. 3.2 ---------------------------------------------------
    if targets is not None:
        spots = as_points(targets, "targets", allow_empty=False)
        if spots.shape[0] != len(survivors):
            raise InvalidInputError(
                f"targets has {spots.shape[0]} spots for {len(survivors)} survivors {survivors}"
            )
        inside = np.asarray(polygon.contains(spots), dtype=bool)
        if not np.all(inside):
            j = int(np.flatnonzero(~inside)[0])
            raise InvalidInputError(f"targets spot {j} {spots[j].tolist()} is outside the object")
        form_info: dict[str, Any] = {"given": True}
    else:
        from .formation import solve_formation  # the solver stack is imported lazily

        if formation_kwargs is not None and not isinstance(formation_kwargs, Mapping):
            raise InvalidInputError(
                f"formation_kwargs must be a mapping, got {type(formation_kwargs).__name__}"
            )
        kwargs = dict(formation_kwargs or {})
        for bad in ("faulty", "params", "initial"):
            if bad in kwargs:
                raise InvalidInputError(
                    f"formation_kwargs must not set {bad!r}: reconfigure passes it"
                )
        unknown = sorted(set(kwargs) - {"method", "backend", "starts", "seed"})
        if unknown:
            raise InvalidInputError(
                f"formation_kwargs: unknown key(s) {unknown}; allowed: method, backend, "
                "starts, seed"
            )
        keep_off = f_pos
        if avoid is not None:
            keep_off = np.vstack([f_pos, as_points(avoid, "avoid")])
        fres = solve_formation(
            polygon,
            len(survivors),
            faulty=keep_off if keep_off.shape[0] else None,
            params=formation,
            initial=s_pos,
            **kwargs,
        )
        spots = np.asarray(fres.positions, dtype=float)
        form_info = fres.to_dict()
    events.append(
        Event(
            "formation",
            "mrs",
            t,
            detail={"spots": spots.tolist(), "survivors": list(survivors), **_small(form_info)},
        )
    )
    for o in env:
        d = np.linalg.norm(spots - o.position, axis=1)
        if np.any(d < iapf.rho_c):
            j = int(np.argmin(d))
            raise InfeasibleError(
                f"spot {spots[j].tolist()} of the new formation lies {d[j]:.4f} m from obstacle "
                f"{o.label!r} (< rho_c = {iapf.rho_c} m): no robot can stand there"
            )

    # -- Hungarian reassignment, Eq. 3.3-3.4 ----------------------------------------------
    asg = assign_targets(s_pos, spots)
    tgt = {k: asg.targets[i].copy() for i, k in enumerate(survivors)}
    events.append(
        Event(
            "assignment",
            "mrs",
            t,
            detail={
                "targets": {str(k): v.tolist() for k, v in tgt.items()},
                "total_distance": asg.total,
            },
        )
    )

    # -- the queue, Sec. 3.6 ---------------------------------------------------------------
    order = (
        sorted(survivors)
        if queue is None
        else [check_robot_number(r, "queue entry") for r in _as_list(queue, "queue")]
    )
    if sorted(order) != sorted(survivors):
        raise InvalidInputError(
            f"queue {order} must be a permutation of the survivors {sorted(survivors)}"
        )
    rq = RepositionQueue(order)
    # Beyond the thesis: with the planned escape the balance test of Sec. 3.5 asks first
    # whether the other supports hold c_o alone (balance.reposition_feasible).
    planned = motion.escape == "planned"

    safety_filter = None
    if safety is not None and safety.enabled:
        try:
            from .safety import SafetyFilter
        except ImportError as exc:  # pragma: no cover - the module ships with the package
            raise SolverError("the safety filter is not available", backend="safety") from exc
        safety_filter = SafetyFilter(safety, iapf, motion.dt)

    env_pos = np.array([o.position for o in env], dtype=float).reshape(-1, 2)
    moves: dict[int, RobotMove] = {}
    record: Failure | None = None
    min_clear = _initial_clearance(q, ids, survivors, env_pos)
    min_bound = float(np.min(polygon.boundary_distance(q)))
    min_bal = hull_margin(c_o, q)
    while (robot := rq.current()) is not None:
        i = ids.index(robot)
        others_rows = [j for j in range(len(ids)) if j != i]
        others = q[others_rows]
        other_labels = [f"robot {ids[j]}" for j in others_rows]
        blocker = _target_blocker(tgt[robot], others, other_labels, iapf.rho_c)
        decision = reposition_feasible(
            c_o, q[i], tgt[robot], others, labels=other_labels, others_first=planned
        )
        if blocker is not None or not decision.feasible:
            reason = decision.reason if not decision.feasible else None
            if reason is None:
                reason = f"its target is occupied by {blocker} (within rho_c = {iapf.rho_c} m)"
            nb = (
                ()
                if decision.neighbours is None
                else tuple(other_labels[j] for j in decision.neighbours)
            )
            events.append(
                Event(
                    "deferred",
                    robot,
                    t,
                    by=nb if blocker is None else (blocker,),
                    detail={**decision.to_dict(other_labels), "reason": reason},
                )
            )
            logger.info("robot %d deferred: %s", robot, reason)
            rq.defer(robot, reason)
            continue
        obs = np.vstack([env_pos, others])
        obs_labels = [o.label for o in env] + other_labels
        if motion.escape == "planned":
            why = _walled_in_by_waiting(
                robot,
                q[i],
                tgt[robot],
                polygon,
                obs,
                obs_labels,
                others,
                c_o,
                rq,
                iapf,
                safety_filter,
            )
            if why is not None:
                reason, by = why
                events.append(Event("deferred", robot, t, by=by, detail={"reason": reason}))
                logger.info("robot %d deferred: %s", robot, reason)
                rq.defer(robot, reason)
                continue
        move = _move_robot(
            robot,
            i,
            q,
            ids,
            tgt[robot],
            polygon,
            obs,
            obs_labels,
            others,
            iapf,
            motion,
            safety_filter,
            t,
            dynamics,
            physics=physics,
        )
        events.extend(move.trajectory.events)  # type: ignore[union-attr]
        moves[robot] = move
        q[i] = move.path[-1]
        min_clear = min(min_clear, float(np.min(move.clearance)))
        min_bound = min(min_bound, float(np.min(move.boundary)))
        min_bal = min(min_bal, float(np.min(move.balance)))
        t = move.t_end
        if move.failure_record is not None:
            record = move.failure_record
            break
        rq.moved(robot)
    if record is None and not rq.finished:
        blocked = rq.blocked()
        message = "no waiting robot can reposition (Sec. 3.6): " + "; ".join(
            f"robot {r}: {why}" for r, why in blocked.items()
        )
        record = Failure("queue_stuck", t, next(iter(blocked), rq.pending[0]), (), message)
        events.append(record.event())
    if record is not None:
        logger.warning("reconfiguration failed: %s", record.message)
    failure = None if record is None else record.message
    travel = {k: (moves[k].travel if k in moves else 0.0) for k in survivors}
    return ReconfigurationResult(
        polygon=polygon,
        robot_ids=tuple(ids),
        failed=tuple(fl),
        survivors=tuple(survivors),
        start_positions=q0,
        final_positions=q,
        spots=spots,
        targets=tgt,
        assignment=asg,
        formation=form_info,
        planned_order=rq.planned,
        executed_order=tuple(moves),
        moves=moves,
        events=events,
        travel=travel,
        success=failure is None,
        failure=failure,
        min_clearance=min_clear,
        min_boundary_margin=min_bound,
        min_balance_margin=min_bal,
        t0=float(t0),
        t_end=t,
        failed_obstacles=failed_obs,
        failure_record=record,
        obstacles=list(env),
        params={
            "formation": formation.as_dict(),
            "iapf": iapf.as_dict(),
            "motion": motion.as_dict(),
            "safety": None if safety is None else safety.as_dict(),
            "dynamics": None if dynamics is None else dynamics.as_dict(),
        },
    )


def _walled_in_by_waiting(
    robot: int,
    q: FloatArray,
    target: FloatArray,
    polygon: ConvexPolygon,
    obs: FloatArray,
    labels: list[str],
    supports: FloatArray,
    c_o: FloatArray,
    rq: RepositionQueue,
    iapf: IAPFParams,
    safety_filter: Any,
) -> tuple[str, tuple[str, ...]] | None:
    """Why ``robot`` should wait: robots still to move wall it off from its target.

    Beyond the thesis (``motion.escape = "planned"``). The robot moves inside one
    connected component of its free space (:func:`planning.plan_robot_escape`: the object
    minus the collision discs of everything standing still); if the planner proves that
    its target lies in another one and the wall holds a survivor that is still waiting
    to move, the robot is deferred (Sec. 3.6's queue) instead of failing "no path"
    after a trap: that survivor's move may open the way. Returns ``(reason, by)`` or
    ``None``.
    """
    from .planning import plan_robot_escape  # scipy.sparse: lazily

    keep = getattr(safety_filter, "rho", None)
    rho = iapf.rho_c if keep is None else max(float(keep), iapf.rho_c)
    try:
        plan = plan_robot_escape(
            q, target, polygon, obs, labels, rho_c=rho, supports=supports, centroid=c_o
        )
    except InvalidInputError:  # a start inside a clearance band the planner refuses
        return None
    if plan.status != "no_path":
        return None
    waiting = {f"robot {k}" for k in rq.pending if k != robot}
    by = tuple(b for b in plan.blocking if b in waiting)
    if not by:
        return None
    return f"{plan.explain(f'robot {robot}')}; {', '.join(by)} still to move", by


def _small(info: dict[str, Any]) -> dict[str, Any]:
    """Scalar entries of a formation result dict (for the event detail)."""
    return {k: v for k, v in info.items() if isinstance(v, str | int | float | bool) or v is None}


def _initial_clearance(
    q: FloatArray, ids: list[int], survivors: list[int], env_pos: FloatArray
) -> float:
    """Smallest centre distance from a survivor to an obstacle or another robot, m."""
    best = math.inf
    for k in survivors:
        i = ids.index(k)
        d = np.linalg.norm(np.delete(q, i, axis=0) - q[i], axis=1)
        if env_pos.shape[0]:
            d = np.concatenate([d, np.linalg.norm(env_pos - q[i], axis=1)])
        if d.size:
            best = min(best, float(np.min(d)))
    return best


def _target_blocker(
    target: FloatArray, others: FloatArray, labels: list[str], rho_c: float
) -> str | None:
    """Label of a robot standing within rho_c of ``target`` (or None)."""
    d = np.linalg.norm(others - target, axis=1)
    j = int(np.argmin(d))
    return labels[j] if d[j] < rho_c else None
