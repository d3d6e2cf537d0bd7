"""The escape policy: local minima, temporary targets and their events (Sec. 3.4-3.6, 4.2).

:class:`EscapePolicy` owns what the thesis's two stages share:

* the *local-minimum condition* of Sec. 3.6 -- the resultant force below
  ``motion.force_tol`` away from the active goal (``iapf.local_minimum_condition``), or
  a stall (a :class:`StallRule`);
* the *temporary target* (one :class:`~mrs_convex.sim.trajectory.TemporaryTarget`
  record per target taken) and the active goal;
* the *reaching-temporary-target condition* (``motion.temp_tol``), after which the real
  goal is restored (``escaped``);
* the escape budget ``motion.max_escapes``;
* the events ``local_minimum``, ``temporary_target`` and ``escaped`` (each naming the
  obstacles involved) and the failures ``trapped`` and ``no_escape``.

The controller supplies what is stage-specific (:class:`TargetChooser`): which obstacles
are involved, and how a target is chosen -- the four steps of Sec. 3.4 for one robot,
those of Sec. 4.2 for the whole MRS.

Planned escape (``motion.escape == "planned"``, beyond the thesis)
-----------------------------------------------------------------
The thesis's rules are local, so they can give up (no feasible candidate), cycle between
two traps, or spend the budget while a way around is open. In ``"planned"`` mode the
policy keeps the thesis's rule for a first trap and calls the controller's complete
planner (:meth:`TargetChooser.plan`, :mod:`mrs_convex.planning`) when

* the thesis's rule has no usable candidate;
* a trap *repeats*: it lies within ``chooser.trap_radius`` (the repulsive range rho_o)
  of an earlier trap of this run and shares an involved obstacle with it (the memory of
  traps, :attr:`EscapePolicy.traps`) -- the signature of a cycle;
* the budget ``motion.max_escapes`` of thesis temporary targets is spent;
* the point is trapped again while it follows a plan (the plan is recomputed from here,
  its legs halved each time: the repulsion of Eq. 3.9 scales with rho_att^n).

A plan's waypoints (start excluded, goal last) become successive temporary targets
(``rule = "planned"``, one :class:`TemporaryTarget` each): reaching one (the same
reaching-temporary-target condition, ``motion.temp_tol``) hands out the next; reaching
the last temporary one restores the real goal (``escaped``). Each plan raises a ``plan``
event (waypoints, length, the obstacles it passes). A plan that proves no path exists
ends the run with a failure of kind ``"no_path"`` naming the enclosing obstacles
(``Plan.explain``); a planner that can neither find nor refute a path, or more than
``max(1, motion.max_escapes)`` plans, end it with ``"plan_failed"``. A plan that is
one straight leg to the goal while the point already heads for it cannot help (the trap
is the field's, e.g. a target inside the edge field of Eq. 3.10): the thesis's rule and
its failures decide then. The targets are
positions: the controller's command law (and the safety filter on every command) moves
the point toward them whatever its dynamics.

Two stall rules exist, for a reason. A single robot in a steep repulsive field under
explicit Euler settles into a period-2 oscillation *across* its trap; measuring progress
toward the goal (:class:`ProgressStall`, the robot got no closer than it had been by
``stall_dist`` within ``stall_time``) catches it. The MRS carries every robot's
repulsion at once and can creep sideways along a wall of obstacles while making no net
headway, and it can chatter on the barrier of the safety filter;
:class:`DisplacementStall` compares the mean position of the two halves of the window,
which is blind to the chatter and catches the creep only when it stops. Both are fed at
every step of the run while the goal is unchanged, and reset when it changes.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..events import Event, Failure, RobotId
from ..exceptions import InvalidInputError
from ..iapf import StallDetector, local_minimum_condition, reaching_target_condition
from ..params import MotionParams
from .trajectory import TemporaryTarget

__all__ = [
    "DisplacementStall",
    "EscapeChoice",
    "EscapePolicy",
    "PlanningChooser",
    "ProgressStall",
    "SettlingStall",
    "StallRule",
    "TargetChooser",
    "planned_leg",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


class StallRule(Protocol):
    """``update(point, goal) -> stalled`` at every step; ``reset()`` when the goal changes."""

    def update(self, point: FloatArray, goal: FloatArray) -> bool: ...

    def reset(self) -> None: ...


class ProgressStall:
    """No progress toward the goal: ``iapf.StallDetector`` (repositioning, Sec. 3.6)."""

    name = "progress"

    def __init__(self, motion: MotionParams) -> None:
        self._det = StallDetector(motion)

    def update(self, point: FloatArray, goal: FloatArray) -> bool:
        return self._det.update(point, goal)

    def reset(self) -> None:
        self._det.reset()


class DisplacementStall:
    """No net displacement over a window (transport, Sec. 4.2).

    Over the last ``stall_time`` the point is stalled when the mean of its positions in
    the second half of the window lies less than ``stall_dist / 2`` from the mean of the
    first half: for a uniform motion, "moved less than ``stall_dist`` in
    ``stall_time``"; the averaging makes it blind to a chattering oscillation.
    """

    name = "displacement"

    def __init__(self, motion: MotionParams) -> None:
        self.half = max(1, round(0.5 * motion.stall_time / motion.dt))
        self.limit = 0.5 * motion.stall_dist
        self.size = 2 * self.half
        # Each point is written twice, at i and i + size, so the window (oldest first) is
        # always the contiguous view buf[next : next + size]: no per-step copy.
        self._buf = np.zeros((2 * self.size, 2))
        self._next = 0
        self._count = 0

    def update(self, point: FloatArray, goal: FloatArray) -> bool:
        size, half = self.size, self.half
        i = self._next
        self._buf[i] = point
        self._buf[i + size] = point
        self._next = (i + 1) % size
        self._count = min(self._count + 1, size)
        if self._count < size:
            return False
        w = self._buf[self._next : self._next + size]
        # = w[half:].mean(axis=0) - w[:half].mean(axis=0), without np.mean's overhead: both
        # halves summed in one call (each sum accumulates its rows in order, as before)
        means = np.add.reduce(w.reshape(2, half, 2), axis=1) / half
        shift = means[1] - means[0]
        return math.sqrt(shift.dot(shift)) < self.limit  # |shift| (= np.linalg.norm)

    def reset(self) -> None:
        self._next = 0
        self._count = 0


class SettlingStall:
    """No progress *and* no net displacement (a repositioning robot with velocity state).

    With bounded acceleration a robot cannot turn at once: one that moves away from its
    goal (the edge field of Eq. 3.10 pushing it off a spot near the boundary, an
    overshoot) brakes and turns for up to ``|v| / a_b`` seconds, and one whose field
    rotates circles its target at a constant distance for a while; in both it makes no
    progress toward the goal (:class:`ProgressStall` fires) while it plainly moves. A
    trap is where it also stops moving on average, so this rule needs both: the
    progress test and the displacement test of :class:`DisplacementStall` (the means of
    the two halves of the window closer than ``stall_dist / 2``, blind to chatter across
    the trap). The kinematic model keeps :class:`ProgressStall` alone (Sec. 3.6).
    """

    name = "settling"

    def __init__(self, motion: MotionParams) -> None:
        self._progress = ProgressStall(motion)
        self._displacement = DisplacementStall(motion)

    def update(self, point: FloatArray, goal: FloatArray) -> bool:
        no_progress = self._progress.update(point, goal)
        still = self._displacement.update(point, goal)
        return no_progress and still

    def reset(self) -> None:
        self._progress.reset()
        self._displacement.reset()


#: The stall rules by name.
STALL_RULES: dict[str, type[ProgressStall] | type[DisplacementStall] | type[SettlingStall]] = {
    "progress": ProgressStall,
    "displacement": DisplacementStall,
    "settling": SettlingStall,
}


@dataclass(frozen=True)
class EscapeChoice:
    """What a :class:`TargetChooser` found (Sec. 3.4 steps 1-4, or Sec. 4.2).

    ``target is None`` means nothing usable (``reason`` says why). Otherwise the fields
    fill the :class:`TemporaryTarget` record and its ``temporary_target`` event.
    """

    target: FloatArray | None
    reason: str | None = None
    robot: int = 0
    obstacle: str = ""
    source_point: FloatArray | None = None
    involved: tuple[str, ...] = ()
    rule: str = ""
    n_candidates: int = 0
    n_feasible: int = 0
    detail: dict[str, Any] = field(default_factory=dict)
    event_by: tuple[str, ...] = ()
    event_detail: dict[str, Any] = field(default_factory=dict)


class TargetChooser(Protocol):
    """The stage-specific part of escaping, supplied by the controller."""

    robot: RobotId

    def point(self, state: Any) -> FloatArray:
        """The controlled point (the mover, or the object's centroid), m."""
        ...

    def involved(self, state: Any) -> tuple[str, ...]:
        """Labels of the obstacles whose repulsive range holds a robot (step 1)."""
        ...

    def trap_detail(self, state: Any, force: float, heading_temporary: bool) -> dict[str, Any]:
        """Detail of the ``local_minimum`` event."""
        ...

    def choose(
        self,
        state: Any,
        real_goal: FloatArray,
        active_goal: FloatArray,
        used: Sequence[TemporaryTarget],
    ) -> EscapeChoice:
        """A temporary target (steps 2-4)."""
        ...

    def escaped_detail(self, state: Any, temp: TemporaryTarget) -> dict[str, Any]:
        """Detail of the ``escaped`` event."""
        ...

    def failure_message(self, kind: str, state: Any, escapes: int, reason: str | None) -> str:
        """The sentence of a ``trapped`` / ``no_escape`` failure."""
        ...


class PlanningChooser(TargetChooser, Protocol):
    """A :class:`TargetChooser` that can also plan globally (``motion.escape = "planned"``)."""

    #: Who moves, for the failure sentence ("robot 3", "the MRS").
    subject: str
    #: Two traps closer than this (and sharing an obstacle) are the same trap, m.
    trap_radius: float

    def plan(self, state: Any, real_goal: FloatArray, refine: int = 0) -> Any:
        """A :class:`mrs_convex.planning.Plan` from the controlled point to ``real_goal``.

        ``refine`` counts the plans in a row that ended in a trap on the plan: the legs
        are then ``2**refine`` times shorter (no shorter than ``2 motion.temp_tol``).
        """
        ...


class EscapePolicy:
    """Local minimum -> temporary target -> escaped, within a budget (module docstring).

    Parameters
    ----------
    chooser
        The controller's stage-specific part.
    goal
        The real goal of the controlled point (2,), m.
    motion
        ``force_tol``, ``goal_tol``, ``temp_tol``, ``stall_*`` and ``max_escapes``.
    stall
        ``"progress"``, ``"displacement"`` or ``"settling"`` (see the module docstring
        and :class:`SettlingStall`), or a rule.
    mode
        ``"thesis"`` or ``"planned"``; default ``motion.escape``. ``"planned"`` needs a
        chooser with a ``plan`` method (else it acts as ``"thesis"``).
    """

    def __init__(
        self,
        chooser: TargetChooser,
        goal: FloatArray,
        motion: MotionParams,
        *,
        stall: str | StallRule = "progress",
        mode: str | None = None,
    ) -> None:
        self.mode = getattr(motion, "escape", "thesis") if mode is None else mode
        if self.mode not in ("thesis", "planned"):
            raise InvalidInputError(f"escape mode must be 'thesis' or 'planned', got {mode!r}")
        self.can_plan = self.mode == "planned" and callable(getattr(chooser, "plan", None))
        self.chooser = chooser
        self.goal = np.array(goal, dtype=float)
        self.motion = motion
        self.stall: StallRule = STALL_RULES[stall](motion) if isinstance(stall, str) else stall
        self.active = self.goal.copy()
        self.temp: TemporaryTarget | None = None
        self.targets: list[TemporaryTarget] = []
        #: Temporary targets chosen by the thesis's rule (the ``max_escapes`` budget).
        self.n_rule = 0
        #: The memory of traps: (point, involved obstacles) of every trap so far.
        self.traps: list[tuple[FloatArray, frozenset[str]]] = []
        #: Plans computed so far (:class:`mrs_convex.planning.Plan`).
        self.plans: list[Any] = []
        self._wps: FloatArray | None = None  # the plan being followed
        self._k = 0  # index of its current waypoint
        self._refine = 0  # consecutive plans after a trap on a plan

    @property
    def escapes(self) -> int:
        """Temporary targets taken so far (the thesis's and the plans' waypoints)."""
        return len(self.targets)

    @property
    def following(self) -> bool:
        """Whether the active goal is a waypoint of a plan."""
        return self._wps is not None

    def check_escaped(self, t: float, state: Any, events: list[Event]) -> bool:
        """Reaching-temporary-target condition (Sec. 3.6): restore the real goal."""
        temp = self.temp
        if temp is None:
            return False
        point = self.chooser.point(state)
        if not reaching_target_condition(point, temp.target, self.motion.temp_tol):
            return False
        done = replace(temp, reached_t=t)
        self.targets[-1] = done
        if self._wps is not None:
            wps = self._wps
            k = self._k + 1
            # skip waypoints already within reach (never the last one: it is the goal)
            while k < wps.shape[0] - 1 and reaching_target_condition(
                point, wps[k], self.motion.temp_tol
            ):
                k += 1
            if k < wps.shape[0] - 1:
                self._take_waypoint(t, k, temp.involved)
                return True
            self._wps = None
        events.append(
            Event(
                "escaped",
                self.chooser.robot,
                t,
                temp.involved,
                self.chooser.escaped_detail(state, done),
            )
        )
        logger.info("%s reached its temporary target at t=%.3f s", _who(self.chooser.robot), t)
        self.temp, self.active = None, self.goal.copy()
        self.stall.reset()
        return True

    def check_trapped(
        self, t: float, state: Any, total: FloatArray, events: list[Event]
    ) -> tuple[bool, Failure | None]:
        """Local-minimum condition; on a trap take a temporary target or fail.

        Returns ``(new_goal, failure)``: ``new_goal`` is True when :attr:`active` changed.
        """
        point = self.chooser.point(state)
        stalled = self.stall.update(point, self.active)
        tol = self.motion.temp_tol if self.temp is not None else self.motion.goal_tol
        by_force = local_minimum_condition(total, point, self.active, self.motion, tol=tol)
        if not (by_force or stalled):
            return False, None
        force = float(np.linalg.norm(total))
        by = self.chooser.involved(state)
        robot = self.chooser.robot
        events.append(
            Event(
                "local_minimum",
                robot,
                t,
                by,
                {
                    **self.chooser.trap_detail(state, force, self.temp is not None),
                    "condition": "force" if by_force else "stall",
                },
            )
        )
        logger.info("%s trapped at t=%.3f s (|F| = %.3g) by %s", _who(robot), t, force, by)
        repeat = self._repeats(point, by)
        self.traps.append((np.array(point, dtype=float), frozenset(by)))
        if self.can_plan:
            why = None
            if self._wps is not None:
                why = "trapped on the plan"
            elif repeat:
                why = "trap repeats"
            elif self.n_rule >= self.motion.max_escapes:
                why = "escape budget spent"
            if why is not None:
                planned = self._plan(t, state, by, why, events)
                if planned is not None:
                    return planned
        if self.n_rule >= self.motion.max_escapes:
            msg = self.chooser.failure_message("trapped", state, self.escapes, None)
            return False, Failure("trapped", t, robot, by, msg)
        choice = self.chooser.choose(state, self.goal, self.active, self.targets)
        if choice.target is None:
            if self.can_plan:
                planned = self._plan(t, state, by, f"thesis rule: {choice.reason}", events)
                if planned is not None:
                    return planned
            msg = self.chooser.failure_message("no_escape", state, self.escapes, choice.reason)
            return False, Failure("no_escape", t, robot, by, msg)
        self.n_rule += 1
        tt = TemporaryTarget(
            t=t,
            target=np.array(choice.target, dtype=float),
            robot=choice.robot,
            obstacle=choice.obstacle,
            source_point=np.array(
                choice.target if choice.source_point is None else choice.source_point, dtype=float
            ),
            involved=choice.involved,
            rule=choice.rule,
            n_candidates=choice.n_candidates,
            n_feasible=choice.n_feasible,
            detail=choice.detail,
        )
        self.targets.append(tt)
        self.temp = tt
        self.active = tt.target.copy()
        self.stall.reset()
        events.append(Event("temporary_target", robot, t, choice.event_by, choice.event_detail))
        return True, None

    # -- the planned escape (module docstring) ---------------------------------------------
    def _repeats(self, point: FloatArray, by: tuple[str, ...]) -> bool:
        """Whether a trap at ``point`` held by ``by`` repeats an earlier one."""
        radius = float(getattr(self.chooser, "trap_radius", 0.0))
        if not self.traps or not by or radius <= 0:
            return False
        now = set(by)
        return any(
            float(np.linalg.norm(point - p)) <= radius and bool(now & o) for p, o in self.traps
        )

    def _plan(
        self, t: float, state: Any, by: tuple[str, ...], why: str, events: list[Event]
    ) -> tuple[bool, Failure | None] | None:
        """Run the planner at a trap: follow its waypoints, or fail with its reason.

        ``None`` when planning cannot help: the straight way to the goal is free and the
        point already heads for the goal (the trap is the field's, not the obstacles'
        geometry, e.g. a target inside the edge field of Eq. 3.10); the thesis's rule
        and its failures then decide.
        """
        chooser: Any = self.chooser
        robot = chooser.robot
        subject = str(getattr(chooser, "subject", _who(robot)))
        budget = max(1, self.motion.max_escapes)
        if len(self.plans) >= budget:
            msg = (
                f"{subject} trapped again after {len(self.plans)} planned escape(s) "
                f"(at most max(1, motion.max_escapes) = {budget}; last: {why})"
            )
            return False, Failure("plan_failed", t, robot, by, msg)
        # Trapped again on a plan: the next plan's legs are halved (down to 2 temp_tol). The
        # repulsion of Eq. 3.9 carries a factor rho_att^n, so a nearer waypoint leaves
        # mostly the goal-directed terms of the field (and a command the filter accepts).
        self._refine = self._refine + 1 if why == "trapped on the plan" else 0
        plan = chooser.plan(state, self.goal, refine=self._refine)
        self.plans.append(plan)
        logger.info("%s: %s (%s)", subject, plan.explain(subject), why)
        if plan.status == "no_path":
            blocking = tuple(plan.blocking) or by
            return False, Failure("no_path", t, robot, blocking, plan.explain(subject))
        if plan.status != "path":
            return False, Failure("plan_failed", t, robot, by, f"{subject}: {plan.explain()}")
        wps = np.asarray(plan.waypoints, dtype=float).reshape(-1, 2)
        if wps.shape[0] <= 1 and self.temp is None and self._wps is None:
            return None  # the straight way to the goal is free, and the point heads for it
        events.append(
            Event(
                "plan",
                robot,
                t,
                tuple(plan.passes),
                {
                    "why": why,
                    "waypoints": wps.tolist(),
                    "length": float(plan.length),
                    "passes": list(plan.passes),
                    "clearance": float(plan.clearance),
                    "time": float(plan.stats.get("time", 0.0)),
                    "plan": len(self.plans),
                },
            )
        )
        self.stall.reset()
        if wps.shape[0] <= 1:  # the goal is the next waypoint
            self._wps, self.temp, self.active = None, None, self.goal.copy()
            return True, None
        self._wps = wps
        self._take_waypoint(t, 0, by)
        return True, None

    def _take_waypoint(self, t: float, k: int, involved: tuple[str, ...]) -> None:
        """Make waypoint ``k`` of the plan being followed the temporary target."""
        assert self._wps is not None
        self._k = k
        wp = self._wps[k].copy()
        plan = self.plans[-1]
        robot = self.chooser.robot
        tt = TemporaryTarget(
            t=t,
            target=wp,
            robot=robot if isinstance(robot, int) else 0,
            obstacle=plan.passes[0] if plan.passes else "",
            source_point=wp.copy(),
            involved=involved,
            rule="planned",
            n_candidates=int(self._wps.shape[0]),
            n_feasible=int(self._wps.shape[0]),
            detail={"plan": len(self.plans), "waypoint": k, "length": float(plan.length)},
        )
        self.targets.append(tt)
        self.temp = tt
        self.active = wp
        self.stall.reset()


def planned_leg(rho_o: float, temp_tol: float, refine: int = 0) -> float:
    """Longest leg of a planned escape (``PlannerParams.max_step``), m.

    rho_o (a leg no longer than the repulsive range), halved ``refine`` times (the plans
    in a row that ended in a trap on the plan), never below ``2 temp_tol`` (a shorter
    waypoint would count as reached at once).
    """
    return max(float(rho_o) / 2.0 ** max(0, int(refine)), 2.0 * float(temp_tol))


def _who(robot: RobotId) -> str:
    return "the MRS" if robot == "mrs" else f"robot {robot}"
