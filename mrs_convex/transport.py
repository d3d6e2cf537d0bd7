"""Rigid-body transport of the object by the healthy robots, thesis ch. 4.

After the reconfiguration (ch. 3) the healthy robots carry the object on as one rigid
body (Sec. 4.1): every robot is a "steering wheel" and all move with one common
velocity, the resultant IAPF force at the object's centroid (Eq. 4.1-4.3, computed by
:func:`mrs_convex.iapf.transport_forces`), capped at ``v_max``. The object translates
with the robots. Environment obstacles are lower than the robots (Sec. 3.3): they and
the failed robots collide with the robots, never with the object, so only robot-obstacle
centre distances matter.

When the MRS is trapped at a local minimum of its field it takes a *temporary target for
the whole MRS* found by the four steps of Sec. 4.2 (:func:`mrs_temporary_target`):

1. involved obstacles: every obstacle with some robot inside its repulsive range rho_o;
2. candidates: for every robot and every involved obstacle whose range it is in, the two
   points P = Q_o +- rho_o u of Eq. 3.12, u perpendicular to the robot's direction to its
   target (Eq. 3.13); since the robots move together, a robot's point maps to the
   object's centroid as c_temp = c_o + (P - q_i);
3. feasible: the candidates for which *every* robot, moved by P - q_i, lies outside the
   repulsive ranges of all involved obstacles;
4. best: the feasible candidate whose direction from c_o makes the largest acute angle
   with the direction to the real target.

The leg is run by :func:`transport`; its record is a :class:`TransportResult`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .events import Event, Failure
from .exceptions import InvalidInputError
from .geometry import ConvexPolygon, Obstacle, as_point, as_points, hull_margin, obstacle_array
from .iapf import (
    _transport_forces,
    as_point_fast,
    as_points_fast,
    candidate_targets,
)
from .params import DynamicsParams, IAPFParams, MotionParams, SafetyParams
from .sim.escape import EscapeChoice, EscapePolicy, planned_leg
from .sim.loop import Command, RigidBodyState, State, simulate
from .sim.monitors import Clearance
from .sim.trajectory import RunStatus, TemporaryTarget, Trajectory, Violation
from .util import check_obstacles, check_robot_ids, check_time, check_type, jsonable, obstacle_dict

if TYPE_CHECKING:
    from .physics.cosim import CoSimulation

__all__ = [
    "RigidBodyController",
    "TransportCandidate",
    "TransportEscape",
    "TransportResult",
    "TransportTargetChoice",
    "mrs_temporary_target",
    "transport",
]

logger = logging.getLogger(__name__)

#: Slack of the collision check, m: the safety filter holds a robot exactly on the
#: barrier ||q - o|| = rho_c, which floating point then reports ~1e-16 m inside.
_COLLISION_TOL = 1e-9

FloatArray = NDArray[np.float64]

_SQRT2 = math.sqrt(2.0)

#: Relative tolerance on "outside the repulsive range": the candidate P of Eq. 3.12 lies
#: exactly on the range of the obstacle it was built from.
_RANGE_TOL = 1e-9


# ---------------------------------------------------------------------------------------
# Sec. 4.2: the temporary target of the whole MRS
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TransportCandidate:
    """One candidate temporary target of the MRS (Sec. 4.2, steps 2-3).

    Attributes
    ----------
    robot
        Thesis number of the robot the candidate was built from.
    obstacle
        Label of the involved obstacle it was built from.
    point
        P of Eq. 3.12, the robot's own temporary position (2,), m.
    centroid
        P mapped to the object's centroid, c_o + (P - q_i) (2,), m.
    angle
        Angle between c_temp - c_o and the direction to the real target, rad (pi when the
        candidate does not move the centroid).
    margin
        Smallest distance of a moved robot to an involved obstacle minus rho_o, m
        (>= 0 for a feasible candidate; how far it is from feasible otherwise).
    feasible
        Step 3: every moved robot is outside every involved obstacle's repulsive range,
        no moved robot is inside any obstacle's collision range, and the centroid moves
        by more than ``temp_tol``.
    """

    robot: int
    obstacle: str
    point: FloatArray
    centroid: FloatArray
    angle: float
    margin: float
    feasible: bool

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "robot": self.robot,
            "obstacle": self.obstacle,
            "point": [float(x) for x in self.point],
            "centroid": [float(x) for x in self.centroid],
            "angle_deg": math.degrees(self.angle),
            "margin": float(self.margin),
            "feasible": bool(self.feasible),
        }


#: How the best candidate was picked: "acute" (the thesis rule), "obtuse" (no feasible
#: candidate is acute: the feasible one closest to the target direction), "infeasible"
#: (no candidate is feasible: the one that intrudes least into the involved ranges).
SelectionRule = Literal["acute", "obtuse", "infeasible"]


@dataclass(frozen=True)
class TransportTargetChoice:
    """The outcome of the four steps of Sec. 4.2.

    Attributes
    ----------
    involved
        Step 1: labels of the involved obstacles, in the order of ``obstacles``.
    in_fields
        Which robots are in which involved obstacle's range: thesis number -> labels.
    candidates
        Steps 2-3: every candidate, with its feasibility.
    best
        Step 4: the chosen candidate, or ``None`` when there is no candidate at all (no
        robot is inside any repulsive range).
    rule
        How ``best`` was chosen (see :data:`SelectionRule`), or ``None``.
    """

    involved: tuple[str, ...]
    in_fields: dict[int, tuple[str, ...]]
    candidates: tuple[TransportCandidate, ...]
    best: TransportCandidate | None
    rule: SelectionRule | None

    @property
    def n_feasible(self) -> int:
        """Number of feasible candidates (step 3)."""
        return sum(c.feasible for c in self.candidates)


def _angle(v: FloatArray, ref: FloatArray) -> float:
    """Angle between ``v`` and unit vector ``ref``, rad (pi for a null ``v``)."""
    nv = float(np.linalg.norm(v))
    if nv <= 1e-12:
        return math.pi
    return math.acos(max(-1.0, min(1.0, float(v @ ref) / nv)))


def mrs_temporary_target(
    centroid: ArrayLike,
    real_goal: ArrayLike,
    robots: ArrayLike,
    obstacles: Sequence[Obstacle],
    params: IAPFParams,
    *,
    active_goal: ArrayLike | None = None,
    robot_ids: Sequence[int] | None = None,
    min_move: float = 0.0,
) -> TransportTargetChoice:
    """Temporary target of the whole MRS at a local minimum: the four steps of Sec. 4.2.

    Step 2 uses Eq. 3.12-3.13 per robot and per involved obstacle whose repulsive range
    that robot is in:

    .. math::
        P_{1,2} = Q_o \\pm \\rho_o \\hat{u}, \\qquad
        \\hat{u} = \\frac{\\overrightarrow{Q_h Q_d}}{\\|\\overrightarrow{Q_h Q_d}\\|}
        \\begin{bmatrix} 0 & 1 \\\\ -1 & 0 \\end{bmatrix}

    where Q_d, the robot's target, is its spot in the formation at the active goal, so
    that Q_h Q_d is the same vector c_d - c_o for every robot. A candidate P of robot i
    moves the MRS by P - q_i, so it maps to the centroid as c_o + (P - q_i) (step 3 of
    the thesis: "one temporary target position of one robot can map to all other
    robots").

    Step 3 keeps the candidates for which every moved robot is outside the repulsive
    range of every involved obstacle (the thesis rule). Two checks are added: no moved
    robot may be inside the collision range rho_c of *any* obstacle (arriving there is
    a collision), and the centroid must move by more than ``min_move`` (a candidate that
    is already reached frees nothing).

    Step 4 takes the feasible candidate whose direction from c_o makes the largest acute
    angle with the direction to the real target (the largest deviation that still makes
    progress). Fallbacks, which the thesis does not cover: if no feasible candidate is
    acute, the feasible one with the smallest angle (rule ``"obtuse"``); if none is
    feasible, the candidate with the largest ``margin`` (least intrusion into the
    involved ranges), ties broken by the step-4 rule (rule ``"infeasible"``). Ties keep
    the first candidate in robot, obstacle, then P1-before-P2 order.

    Parameters
    ----------
    centroid
        Current object centroid c_o (2,), m.
    real_goal
        The real target of the centroid (2,), m: the reference direction of step 4.
    robots
        (n, 2) healthy robot positions, m.
    obstacles
        Environment obstacles and failed robots.
    params
        ``rho_o`` and ``rho_c`` are used (Table 4.1).
    active_goal
        The target the MRS is heading to (the real one, or a temporary one when it is
        trapped again on the way); it sets u of Eq. 3.13. Defaults to ``real_goal``.
    robot_ids
        Thesis numbers of the rows of ``robots`` (default 1..n).
    min_move
        Candidates moving the centroid by ``min_move`` or less are infeasible, m.

    Returns
    -------
    TransportTargetChoice
    """
    c = as_point(centroid, "centroid")
    goal = as_point(real_goal, "real_goal")
    act = goal if active_goal is None else as_point(active_goal, "active_goal")
    q = as_points(robots, "robots", allow_empty=False)
    ids = list(range(1, q.shape[0] + 1)) if robot_ids is None else [int(i) for i in robot_ids]
    if len(ids) != q.shape[0]:
        raise InvalidInputError(f"robot_ids has {len(ids)} entries for {q.shape[0]} robots")
    obs = list(obstacles)
    labels = [o.label for o in obs]
    xy = obstacle_array(obs)
    rho_o, rho_c = params.rho_o, params.rho_c

    # Step 1: involved obstacles (some robot within rho_o).
    if xy.shape[0]:
        dist = np.linalg.norm(q[:, None, :] - xy[None, :, :], axis=-1)  # (n, m)
    else:
        dist = np.zeros((q.shape[0], 0))
    in_range = dist <= rho_o
    involved_idx = [j for j in range(len(obs)) if bool(np.any(in_range[:, j]))]
    involved = tuple(labels[j] for j in involved_idx)
    in_fields = {
        ids[i]: tuple(labels[j] for j in involved_idx if in_range[i, j])
        for i in range(q.shape[0])
        if np.any(in_range[i, involved_idx])
    }
    if not involved_idx:
        return TransportTargetChoice(involved, in_fields, (), None, None)

    # Step 2: Eq. 3.12-3.13 for every (robot, involved obstacle in its range). Each
    # robot's target is its spot at the active goal, so Q_h Q_d = active - c for all.
    heading = act - c
    if float(np.linalg.norm(heading)) <= 1e-9:  # at the active goal: the real direction
        heading = goal - c
    if float(np.linalg.norm(heading)) <= 1e-9:
        heading = np.array([1.0, 0.0])
    to_goal = goal - c
    ref = to_goal / max(float(np.linalg.norm(to_goal)), 1e-12)
    inv_xy = xy[involved_idx]

    candidates: list[TransportCandidate] = []
    for i in range(q.shape[0]):
        for j in involved_idx:
            if not in_range[i, j]:
                continue
            for p in candidate_targets(q[i], q[i] + heading, xy[j], rho_o):  # Eq. 3.12
                shift = p - q[i]
                moved = q + shift
                # Step 3: every moved robot outside all involved ranges.
                d_inv = np.linalg.norm(moved[:, None, :] - inv_xy[None, :, :], axis=-1)
                margin = float(np.min(d_inv)) - rho_o
                d_all = np.linalg.norm(moved[:, None, :] - xy[None, :, :], axis=-1)
                feasible = (
                    margin >= -_RANGE_TOL * rho_o
                    and float(np.min(d_all)) > rho_c
                    and float(np.linalg.norm(shift)) > min_move
                )
                candidates.append(
                    TransportCandidate(
                        robot=ids[i],
                        obstacle=labels[j],
                        point=p,
                        centroid=c + shift,
                        angle=_angle(shift, ref),
                        margin=margin,
                        feasible=feasible,
                    )
                )

    # Step 4: the largest acute angle with the direction to the real target.
    feasible = [cand for cand in candidates if cand.feasible]
    acute = [cand for cand in feasible if cand.angle < math.pi / 2]
    best: TransportCandidate
    rule: SelectionRule
    if acute:
        best, rule = max(acute, key=lambda cand: cand.angle), "acute"
    elif feasible:
        best, rule = min(feasible, key=lambda cand: cand.angle), "obtuse"
    else:

        def score(cand: TransportCandidate) -> tuple[float, float]:
            a = cand.angle
            return (round(cand.margin, 9), a if a < math.pi / 2 else -a)

        best, rule = max(candidates, key=score), "infeasible"
    return TransportTargetChoice(involved, in_fields, tuple(candidates), best, rule)


# ---------------------------------------------------------------------------------------
# The transport leg
# ---------------------------------------------------------------------------------------
#: The temporary-target record of a leg (one record for both stages since issue 11):
#: ``centroid`` is the centroid's temporary target, ``point`` P of Eq. 3.12.
TransportEscape = TemporaryTarget


@dataclass
class TransportResult:
    """Record of one rigid-body transport leg (ch. 4).

    Per-step arrays share the first axis T: row k is the state at mission time
    ``t0 + k dt``, the forces there and the command integrated from it. The last row is
    the state in which the leg ended (goal reached, stopped or failed); its command is
    zero. The object at step k is :meth:`polygon_at`.

    Attributes
    ----------
    robot_ids
        Thesis numbers of the robots, in row order.
    t
        (T,) mission times, s.
    centroid
        (T, 2) object centroid c_o, m.
    robots
        (T, n, 2) robot positions, m.
    att
        (T, 2) attraction at the centroid, Eq. 4.1, m/s.
    rep
        (T, n, 2) obstacle repulsion on each robot, Eq. 4.2, m/s.
    total
        (T, 2) resultant F_object, Eq. 4.3 (before the speed cap), m/s.
    command
        (T, 2) the common velocity actually applied (capped, then safety-filtered), m/s.
    magnitude
        (T,) |F_object| (uncapped), the curve of Fig. 4.3 / 5.4, m/s.
    speed
        (T,) |command|, m/s.
    goal
        (T, 2) the active goal of the centroid (temporary or real), m.
    clearance
        (T,) smallest robot-obstacle centre distance at each step (inf without
        obstacles), m.
    events
        What happened (robot ``"mrs"``): local_minimum, temporary_target, escaped,
        goal_reached, safety_relaxed, safety_hold, failure.
    temporary_targets
        The temporary targets taken, in order.
    status
        ``"reached"`` (the goal), ``"stopped"`` (paused at ``t_stop``; not a failure) or
        ``"failed"``.
    failure
        Why the leg failed, or ``None``.
    min_clearance
        Smallest robot-obstacle centre distance over the run, m.
    entered
        Per robot (thesis number): obstacle label -> first mission time the robot was
        inside that obstacle's repulsive range rho_o (t0 if it started inside).
    real_goal
        The real target of the centroid (2,), m.
    polygon0
        The object at the start of the leg.
    escapes
        Number of temporary targets taken.
    safety_changed, safety_correction, safety_qp_time, safety_status
        (T,) per step when the safety filter ran (else ``None``): whether it changed
        the command, |u - u_nom| (m/s), QP time (s) and its status
        (:data:`mrs_convex.sim.SAFETY_STATUSES`: ``"off"`` on the last row, where no
        command is filtered).
    clearance_margin
        (T,) ``clearance`` minus the collision range kept (``SafetyParams.clearance``
        or rho_c), m.
    """

    robot_ids: tuple[int, ...]
    t: FloatArray
    centroid: FloatArray
    robots: FloatArray
    att: FloatArray
    rep: FloatArray
    total: FloatArray
    command: FloatArray
    magnitude: FloatArray
    speed: FloatArray
    goal: FloatArray
    clearance: FloatArray
    events: list[Event]
    temporary_targets: list[TemporaryTarget]
    status: RunStatus
    failure: str | None
    min_clearance: float
    entered: dict[int, dict[str, float]]
    real_goal: FloatArray
    polygon0: ConvexPolygon
    escapes: int
    clearance_margin: FloatArray
    safety_changed: NDArray[np.bool_] | None = None
    safety_correction: FloatArray | None = None
    safety_qp_time: FloatArray | None = None
    safety_status: list[str] | None = None
    params: dict[str, Any] = field(default_factory=dict)
    obstacles: list[Obstacle] = field(default_factory=list)
    failure_record: Failure | None = None
    trajectory: Trajectory | None = field(default=None, repr=False)

    @classmethod
    def from_trajectory(
        cls,
        traj: Trajectory,
        *,
        polygon0: ConvexPolygon,
        real_goal: FloatArray,
        obstacles: Sequence[Obstacle],
        keep: float,
        rho_o: float,
        params: dict[str, Any],
    ) -> TransportResult:
        """The leg's record, from the kernel's :class:`~mrs_convex.sim.Trajectory`."""
        n = len(traj.robot_ids)
        clearance = traj.values["clearance"]
        filtered = traj.filtered
        status = list(traj.safety_status)
        return cls(
            robot_ids=traj.robot_ids,
            t=traj.t,
            centroid=traj.centroid,
            robots=traj.positions,
            att=traj.forces["att"],
            rep=traj.forces["rep"].reshape(-1, n, 2),
            total=traj.total,
            command=traj.command,
            magnitude=traj.magnitude,
            speed=np.linalg.norm(traj.command, axis=1),
            goal=traj.goal,
            clearance=clearance,
            events=traj.events,
            temporary_targets=traj.temporary_targets,
            status=traj.status,
            failure=None if traj.failure is None else traj.failure.message,
            min_clearance=float(np.min(clearance)),
            entered=_entered(traj, obstacles, rho_o),
            real_goal=np.array(real_goal, dtype=float),
            polygon0=polygon0,
            escapes=traj.escapes,
            clearance_margin=clearance - keep,
            safety_changed=traj.safety_changed if filtered else None,
            safety_correction=traj.safety_correction if filtered else None,
            safety_qp_time=traj.safety_qp_time if filtered else None,
            safety_status=status if filtered else None,
            params=params,
            obstacles=list(obstacles),
            failure_record=traj.failure,
            trajectory=traj,
        )

    @property
    def success(self) -> bool:
        """True when the object's centroid reached the goal."""
        return self.status == "reached"

    @property
    def stopped(self) -> bool:
        """True when the leg paused at ``t_stop`` (a fault happened mid-leg)."""
        return self.status == "stopped"

    @property
    def positions(self) -> FloatArray:
        """(T, n, 2) the kernel's name for ``robots`` (:class:`~mrs_convex.sim.Trajectory`)."""
        return self.robots

    @property
    def final_robots(self) -> FloatArray:
        """(n, 2) robot positions at the end of the leg, m."""
        return self.robots[-1].copy()

    @property
    def final_centroid(self) -> FloatArray:
        """(2,) object centroid at the end of the leg, m."""
        return self.centroid[-1].copy()

    @property
    def final_polygon(self) -> ConvexPolygon:
        """The object at the end of the leg (the start polygon, translated)."""
        return self.polygon_at(-1)

    @property
    def duration(self) -> float:
        """Simulated length of the leg, s."""
        return float(self.t[-1] - self.t[0])

    def polygon_at(self, k: int) -> ConvexPolygon:
        """The object at step ``k``: the start polygon moved to centroid ``k``.

        Kinematic: translated (``centroid[0]`` is ``polygon0``'s centroid, the heading
        is 0). Co-simulated: the centroid is the measured one and the polygon is also
        turned about it by the measured heading psi_k (the trajectory's ``heading``, the
        object's rotation since the leg's start): o_j(k) = c_o(k) + R(psi_k) (o_j - c_o(0)).
        """
        shift = self.centroid[k] - self.polygon0.centroid
        psi = 0.0 if self.trajectory is None else float(self.trajectory.heading[k])
        if psi == 0.0:
            return self.polygon0.translated(shift)
        c, s = math.cos(psi), math.sin(psi)
        rot = np.array([[c, -s], [s, c]])
        rel = self.polygon0.vertices - self.polygon0.centroid
        return ConvexPolygon(rel @ rot.T + self.centroid[k])

    def events_of(self, kind: str) -> list[Event]:
        """The events of one kind, in order."""
        return [e for e in self.events if e.kind == kind]

    def violations(self, tol: float = 1e-9) -> list[Violation]:
        """The clearance monitor's violation episodes (:meth:`Trajectory.violations`)."""
        return [] if self.trajectory is None else self.trajectory.violations(tol)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (every array as nested lists, full resolution)."""
        out: dict[str, Any] = {
            "robot_ids": list(self.robot_ids),
            "status": self.status,
            "success": self.success,
            "failure": self.failure,
            "escapes": self.escapes,
            "min_clearance": self.min_clearance,
            "real_goal": self.real_goal,
            "polygon0": self.polygon0.vertices,
            "final_polygon": self.final_polygon.vertices,
            "final_robots": self.final_robots,
            "entered": {str(k): v for k, v in self.entered.items()},
            "events": [e.as_dict() for e in self.events],
            "temporary_targets": [tt.as_dict() for tt in self.temporary_targets],
            "params": self.params,
            "obstacles": [obstacle_dict(o) for o in self.obstacles],
            "failure_record": None
            if self.failure_record is None
            else self.failure_record.as_dict(),
        }
        for name in (
            "t",
            "centroid",
            "robots",
            "att",
            "rep",
            "total",
            "command",
            "magnitude",
            "speed",
            "goal",
            "clearance",
            "clearance_margin",
            "safety_changed",
            "safety_correction",
            "safety_qp_time",
            "safety_status",
        ):
            out[name] = getattr(self, name)
        return jsonable(out)


def _entered(
    traj: Trajectory, obstacles: Sequence[Obstacle], rho_o: float
) -> dict[int, dict[str, float]]:
    """Per robot: obstacle label -> first time it was within rho_o (from the positions)."""
    out: dict[int, dict[str, float]] = {i: {} for i in traj.robot_ids}
    xy = obstacle_array(list(obstacles))
    if not xy.shape[0] or not traj.steps:
        return out
    first = np.full((len(traj.robot_ids), xy.shape[0]), -1, dtype=np.intp)
    chunk = 4096
    for k0 in range(0, traj.steps, chunk):
        q = traj.positions[k0 : k0 + chunk]  # (T', n, 2)
        d = np.linalg.norm(q[:, :, None, :] - xy[None, None, :, :], axis=-1)  # (T', n, m)
        inside = d <= rho_o
        hit = np.any(inside, axis=0) & (first < 0)
        if np.any(hit):
            k_first = np.argmax(inside, axis=0) + k0
            first[hit] = k_first[hit]
    labels = [o.label for o in obstacles]
    for i, j in zip(*np.nonzero(first >= 0), strict=True):
        out[traj.robot_ids[i]][labels[j]] = float(traj.t[first[i, j]])
    return out


def transport(
    polygon: ConvexPolygon,
    robots: ArrayLike,
    goal: ArrayLike,
    obstacles: Sequence[Obstacle] = (),
    *,
    iapf: IAPFParams | None = None,
    motion: MotionParams | None = None,
    safety: SafetyParams | None = None,
    robot_ids: Sequence[int] | None = None,
    t0: float = 0.0,
    t_stop: float | None = None,
    dynamics: DynamicsParams | None = None,
    physics: CoSimulation | None = None,
    v0: ArrayLike | None = None,
    brake_at_stop: bool = True,
) -> TransportResult:
    """Carry the object as one rigid body to ``goal`` (thesis ch. 4).

    The leg runs on the simulation kernel (:func:`mrs_convex.sim.simulate` with a
    :class:`RigidBodyController`, a :class:`~mrs_convex.sim.RigidBodyState`, the
    clearance monitor and the ``"displacement"`` stall rule). Every step (explicit Euler,
    ``motion.dt``):

    1. F_object = k_att (c_d - c_o) + sum_i F_rep,h_i(q_h_i), Eq. 4.1-4.3, with rho_att
       of Eq. 4.2 measured from each robot to its own spot at the active goal
       (:func:`mrs_convex.iapf.transport_forces`);
    2. the common velocity is F_object capped at v_max ("This force provides the
       velocity command for the MRS", Sec. 4.1), then, when ``safety`` is enabled,
       passed through :meth:`mrs_convex.safety.SafetyFilter.filter_transport`;
    3. all robots and the object translate by ``v dt``.

    Conditions checked at every step, in this order:

    * reaching the final target: |c_o - goal| <= ``motion.goal_tol`` -> ``goal_reached``;
    * reaching the temporary target: |c_o - c_temp| <= ``motion.temp_tol`` -> ``escaped``
      (naming the involved obstacles) and the real goal is restored;
    * collision: a robot closer than rho_c to an obstacle centre -> failure;
    * local minimum (Sec. 3.6 applied to the MRS), away from the real goal: either
      |F_object| < ``motion.force_tol`` or the centroid stalled (moved less than
      ``motion.stall_dist`` over ``motion.stall_time``, window-averaged); with some
      robot inside a repulsive range it raises ``local_minimum`` and
      :func:`mrs_temporary_target` picks a temporary target (``temporary_target``; it
      acts from the next step), also when the MRS is trapped again on the way to a
      temporary target. More than
      ``motion.max_escapes`` temporary targets, a trap with no robot in any repulsive
      range, or a leg longer than ``motion.max_time`` fail the leg;
    * ``t_stop``: the leg pauses (status ``"stopped"``), it does not fail.

    Parameters
    ----------
    polygon
        The object at its current place.
    robots
        (n, 2) positions of the healthy robots under it, n >= 3 (Sec. 4.1: n - m >= 3), m.
    goal
        Target c_d of the object's centroid (2,), m.
    obstacles
        Environment obstacles and failed robots (``geometry.Obstacle``), unique labels.
    iapf
        IAPF parameters; default Table 4.1 (:meth:`IAPFParams.transport`).
    motion
        Time step and conditions; default :class:`MotionParams()`.
    safety
        QP safety layer settings; ``None`` or ``enabled=False`` runs the thesis's IAPF.
    robot_ids
        Thesis numbers of the rows of ``robots`` (default 1..n).
    t0
        Mission time at the start of the leg, s.
    t_stop
        Mission time at which the leg pauses (a fault happens), s; ``None`` for none.
        A dynamic leg brakes to rest from there before it pauses.
    dynamics
        ``None`` or disabled (default here, the thesis's stage): the kinematic model.
        Enabled :class:`~mrs_convex.params.DynamicsParams`: the MRS has velocity state,
        starts and ends the leg at rest, and every step keeps ``|a| <= eta mu g``, the
        drive limit and the ZMP inside the support hull (:mod:`mrs_convex.sim.dynamics`;
        through the filter's dynamic rows when ``safety`` is enabled). ``run_mission`` and
        ``run_scenario`` default to dynamics on.
    physics
        ``None`` (the rigid body of Sec. 4.1, Euler) or a
        :class:`~mrs_convex.physics.cosim.CoSimulation`: the leg runs on its MuJoCo state
        source (the controller reads the measured c_o every step) and a fall of the
        object ends the leg (failure ``"object_fell"``).
    v0
        Dynamic legs: the MRS's velocity at the start (default rest), m/s -- a leg that
        goes on after an on-the-move reconfiguration (:mod:`mrs_convex.onthemove`).
    brake_at_stop
        Dynamic legs: brake to rest from ``t_stop`` (default) or stop there in motion
        (``False``: an on-the-move reconfiguration takes over the velocity).

    Returns
    -------
    TransportResult

    Raises
    ------
    InvalidInputError
        A robot outside the object, a non-finite goal, fewer than 3 robots, robots that
        do not hold the centroid in their convex hull, coinciding robots, a robot
        starting inside an obstacle's collision range, bad parameters or ids.
    """
    if not isinstance(polygon, ConvexPolygon):
        raise InvalidInputError(f"polygon must be a geometry.ConvexPolygon, got {polygon!r}")
    q0 = as_points(robots, "robots", allow_empty=False)
    n = q0.shape[0]
    if n < 3:
        raise InvalidInputError(
            f"robots: at least 3 healthy robots are needed to balance the object "
            f"(Sec. 4.1, n - m >= 3), got {n}"
        )
    ids = check_robot_ids(robot_ids, n)
    c_goal = as_point(goal, "goal")
    obs = check_obstacles(obstacles)
    iapf = IAPFParams.transport() if iapf is None else iapf
    motion = MotionParams() if motion is None else motion
    check_type(iapf, IAPFParams, "iapf")
    check_type(motion, MotionParams, "motion")
    check_type(safety, SafetyParams, "safety")
    check_type(dynamics, DynamicsParams, "dynamics")
    t0 = check_time(t0, "t0")  # type: ignore[assignment]
    t_stop = check_time(t_stop, "t_stop", minimum=t0, optional=True)

    inside = polygon.contains(q0)
    if not np.all(inside):
        k = int(np.argmin(inside))
        raise InvalidInputError(
            f"robots: robot {ids[k]} at {q0[k].tolist()} is outside the object "
            f"(boundary distance {float(polygon.boundary_distance(q0[k])):.4g} m)"
        )
    gaps = np.linalg.norm(q0[:, None, :] - q0[None, :, :], axis=-1) + np.eye(n)
    if np.min(gaps) <= 1e-9:
        a, b = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        raise InvalidInputError(
            f"robots: robots {ids[a]} and {ids[b]} coincide at {q0[a].tolist()}"
        )
    c0 = polygon.centroid.copy()
    if hull_margin(c0, q0) < -1e-9:
        raise InvalidInputError(
            f"robots: the robots do not hold the object's centroid {c0.tolist()} inside their "
            "convex hull, so they cannot balance it"
        )
    xy = obstacle_array(obs)
    labels = [o.label for o in obs]
    if xy.shape[0]:
        d0 = np.linalg.norm(q0[:, None, :] - xy[None, :, :], axis=-1)
        if np.min(d0) < iapf.rho_c:
            i, j = np.unravel_index(int(np.argmin(d0)), d0.shape)
            raise InvalidInputError(
                f"robots: robot {ids[i]} starts {d0[i, j]:.4g} m from obstacle {labels[j]!r}, "
                f"inside its collision range rho_c = {iapf.rho_c} m"
            )

    use_safety = safety is not None and safety.enabled
    filt = None
    if use_safety:
        from .safety import SafetyFilter  # lazy: qpsolvers is loaded only when needed

        filt = SafetyFilter(safety, iapf, motion.dt)
    keep = iapf.rho_c if safety is None or safety.clearance is None else safety.clearance

    ctrl = RigidBodyController(ids, obs, iapf, motion, keep=keep)
    # Boundary and balance are invariant under the rigid translation of Sec. 4.1: only the
    # clearance is monitored (the mission measures the others at the start).
    clearance_monitor = Clearance(xy, labels, range(n), ids, iapf.rho_c, tol=_COLLISION_TOL)
    source: Any = RigidBodyState(q0, c0)
    monitors: tuple[Any, ...] = (clearance_monitor,)
    if physics is not None:  # co-simulation: the object's pose is measured in MuJoCo
        source = physics.transport_source(polygon, q0, ids, float(t0))
        monitors += physics.monitors()
    traj = simulate(
        ctrl,
        source,
        motion,
        c_goal,
        safety=filt,
        monitors=monitors,
        escape=EscapePolicy(ctrl, c_goal, motion, stall="displacement"),
        t0=float(t0),
        t_stop=t_stop,
        dynamics=dynamics,
        v0=None if v0 is None else as_point(v0, "v0"),
        brake_at_stop=brake_at_stop,
    )
    result = TransportResult.from_trajectory(
        traj,
        polygon0=polygon,
        real_goal=c_goal,
        obstacles=obs,
        keep=keep,
        rho_o=iapf.rho_o,
        params={
            "iapf": iapf.as_dict(),
            "motion": motion.as_dict(),
            "safety": None if safety is None else safety.as_dict(),
            "dynamics": None if dynamics is None else dynamics.as_dict(),
            "v0": None if v0 is None else [float(x) for x in as_point(v0, "v0")],
        },
    )
    logger.info(
        "transport: %s after %.3f s, %d escape(s), min clearance %.3f m",
        result.status,
        result.duration,
        result.escapes,
        result.min_clearance,
    )
    return result


class RigidBodyController:
    """The MRS as one rigid body (Sec. 4.1): one common velocity, the Sec. 4.2 escape.

    The desired velocity is F_object of Eq. 4.3 (:func:`iapf.transport_forces`) capped at
    v_max; the filter is :meth:`SafetyFilter.filter_transport`; a temporary target is
    chosen by :func:`mrs_temporary_target`. Implements ``sim.Controller`` and
    ``sim.escape.TargetChooser``.
    """

    robot = "mrs"
    carries_object = True

    def __init__(
        self,
        robot_ids: Sequence[int],
        obstacles: Sequence[Obstacle],
        iapf: IAPFParams,
        motion: MotionParams,
        *,
        keep: float | None = None,
    ) -> None:
        self.robot_ids = tuple(robot_ids)
        #: Centre distance the planned escape keeps (the safety filter's clearance, or rho_c).
        self.keep = iapf.rho_c if keep is None else max(float(keep), iapf.rho_c)
        self.obstacles = list(obstacles)
        self.labels = [o.label for o in self.obstacles]
        self.xy = obstacle_array(self.obstacles)
        self.iapf = iapf
        self.motion = motion
        #: (nearest robot-obstacle distance, robot positions) of the last evaluation
        self._far: tuple[float, FloatArray] | None = None

    def point(self, state: State) -> FloatArray:
        return state.centroid

    def command(self, state: State, goal: FloatArray) -> Command:
        # Eq. 4.2 is zero while every robot stays beyond rho_o of every obstacle. A robot
        # that moved by at most s since the pairs were last evaluated (nearest centre
        # distance d) is at least d - s from every obstacle, s <= sqrt 2 max |dq|: when
        # d - s > rho_o (+ 1e-6 m for the clipping and the rounding) the pairs are
        # skipped -- the forces are those of the full evaluation, exactly.
        q = state.positions
        ref = self._far
        far = False
        if ref is not None and ref[1].shape == q.shape:
            far = ref[0] - _SQRT2 * float(np.abs(q - ref[1]).max()) > self.iapf.rho_o + 1e-6
        # = transport_forces(c, goal, q, xy, iapf): the obstacles were checked at construction
        c = as_point_fast(state.centroid, "centroid")
        goal = as_point_fast(goal, "goal")
        q = as_points_fast(q, "robots")
        if far:
            f = _transport_forces(c, goal, q, self.xy, self.iapf, out_of_range=True)
        else:
            f = _transport_forces(c, goal, q, self.xy, self.iapf)
            self._far = None if f.nearest is None else (f.nearest, q.copy())
        return Command(f.command, f.total, {"att": f.att, "rep": f.rep})

    def filter(self, safety: Any, state: State, nominal: FloatArray, **dynamic: Any) -> Any:
        if dynamic:  # velocity state: no slip, ZMP (needs c_o), drive, braking rows
            return safety.filter_transport(
                state.positions, nominal, self.xy, centroid=state.centroid, **dynamic
            )
        return safety.filter_transport(state.positions, nominal, self.xy)

    def reached_event(self, t: float, state: State, error: float, escapes: int) -> Event:
        return Event(
            "goal_reached", "mrs", t, (), {"centroid": state.centroid.tolist(), "error": error}
        )

    def failure_message(self, kind: str, state: State, escapes: int, reason: str | None) -> str:
        if kind == "time_limit":
            return f"time limit: the goal was not reached in max_time = {self.motion.max_time} s"
        if kind == "trapped":
            return (
                f"trapped: local minimum after {escapes} temporary targets "
                f"(max_escapes = {self.motion.max_escapes})"
            )
        return "trapped with no robot inside any repulsive range (nothing to escape)"

    # -- the planned escape (sim.escape.PlanningChooser, beyond the thesis) ---------------
    subject = "the MRS"

    @property
    def trap_radius(self) -> float:
        """Two traps of the centroid within rho_o sharing an obstacle are one trap."""
        return self.iapf.rho_o

    def plan(self, state: State, real_goal: FloatArray, refine: int = 0) -> Any:
        """Shortest path of the centroid (:func:`planning.plan_transport_escape`).

        The configuration-space obstacles of the rigidly translating MRS: a disc of
        radius rho_c (the safety filter's clearance when it is larger) at ``o - (q_i - c)``
        for every robot i and obstacle o (exact for translation). Long legs are split at
        rho_o (see ``MoverController.plan``).
        """
        from .planning import PlannerParams, plan_transport_escape  # scipy.sparse: lazily

        return plan_transport_escape(
            state.centroid,
            real_goal,
            state.positions,
            self.xy,
            self.labels,
            rho_c=self.keep,
            robot_ids=self.robot_ids,
            params=PlannerParams(
                max_step=planned_leg(self.iapf.rho_o, self.motion.temp_tol, refine)
            ),
        )

    # -- Sec. 4.2 (sim.escape.TargetChooser) ------------------------------------------------
    def _in_range(self, state: State) -> NDArray[np.bool_]:
        if not self.xy.shape[0]:
            return np.zeros((state.positions.shape[0], 0), dtype=bool)
        q = state.positions
        dist = np.linalg.norm(q[:, None, :] - self.xy[None, :, :], axis=-1)
        return dist <= self.iapf.rho_o

    def involved(self, state: State) -> tuple[str, ...]:
        """Step 1: the obstacles with some robot inside their repulsive range rho_o."""
        hit = np.any(self._in_range(state), axis=0)
        return tuple(self.labels[j] for j in np.flatnonzero(hit))

    def trap_detail(self, state: State, force: float, heading_temporary: bool) -> dict[str, Any]:
        inr = self._in_range(state)
        fields = {
            str(self.robot_ids[i]): [self.labels[j] for j in np.flatnonzero(inr[i])]
            for i in range(inr.shape[0])
            if np.any(inr[i])
        }
        return {"force": force, "centroid": state.centroid.tolist(), "robots_in_fields": fields}

    def choose(
        self,
        state: State,
        real_goal: FloatArray,
        active_goal: FloatArray,
        used: Sequence[TemporaryTarget],
    ) -> EscapeChoice:
        choice = mrs_temporary_target(
            state.centroid,
            real_goal,
            state.positions,
            self.obstacles,
            self.iapf,
            active_goal=active_goal,
            robot_ids=self.robot_ids,
            min_move=self.motion.temp_tol,
        )
        b = choice.best
        if b is None:
            return EscapeChoice(None, reason="no robot inside any repulsive range")
        if choice.rule != "acute":
            logger.warning("transport: temporary target chosen by fallback rule %r", choice.rule)
        return EscapeChoice(
            target=b.centroid.copy(),
            robot=b.robot,
            obstacle=b.obstacle,
            source_point=b.point.copy(),
            involved=choice.involved,
            rule=choice.rule or "",
            n_candidates=len(choice.candidates),
            n_feasible=choice.n_feasible,
            detail={"centroid": b.centroid.tolist()},
            event_by=(b.obstacle,),
            event_detail={
                "centroid_target": b.centroid.tolist(),
                "robot": b.robot,
                "obstacle": b.obstacle,
                "point": b.point.tolist(),
                "angle_deg": math.degrees(b.angle),
                "rule": choice.rule,
                "candidates": len(choice.candidates),
                "feasible": choice.n_feasible,
            },
        )

    def escaped_detail(self, state: State, temp: TemporaryTarget) -> dict[str, Any]:
        return {"temporary_target": temp.target.tolist(), "centroid": state.centroid.tolist()}
