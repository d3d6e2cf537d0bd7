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
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..events import Event, Failure, RobotId
from ..iapf import StallDetector, local_minimum_condition, reaching_target_condition
from ..params import MotionParams
from .trajectory import TemporaryTarget

__all__ = [
    "DisplacementStall",
    "EscapeChoice",
    "EscapePolicy",
    "ProgressStall",
    "StallRule",
    "TargetChooser",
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
        # = w[half:].mean(axis=0) - w[:half].mean(axis=0), without np.mean's overhead
        shift = np.add.reduce(w[half:], axis=0) / half - np.add.reduce(w[:half], axis=0) / half
        return float(np.linalg.norm(shift)) < self.limit

    def reset(self) -> None:
        self._next = 0
        self._count = 0


#: The stall rules by name.
STALL_RULES: dict[str, type[ProgressStall] | type[DisplacementStall]] = {
    "progress": ProgressStall,
    "displacement": DisplacementStall,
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
        ``"progress"`` or ``"displacement"`` (see the module docstring), or a rule.
    """

    def __init__(
        self,
        chooser: TargetChooser,
        goal: FloatArray,
        motion: MotionParams,
        *,
        stall: str | StallRule = "progress",
    ) -> None:
        self.chooser = chooser
        self.goal = np.array(goal, dtype=float)
        self.motion = motion
        self.stall: StallRule = STALL_RULES[stall](motion) if isinstance(stall, str) else stall
        self.active = self.goal.copy()
        self.temp: TemporaryTarget | None = None
        self.targets: list[TemporaryTarget] = []

    @property
    def escapes(self) -> int:
        """Temporary targets taken so far."""
        return len(self.targets)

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
        if self.escapes >= self.motion.max_escapes:
            msg = self.chooser.failure_message("trapped", state, self.escapes, None)
            return False, Failure("trapped", t, robot, by, msg)
        choice = self.chooser.choose(state, self.goal, self.active, self.targets)
        if choice.target is None:
            msg = self.chooser.failure_message("no_escape", state, self.escapes, choice.reason)
            return False, Failure("no_escape", t, robot, by, msg)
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


def _who(robot: RobotId) -> str:
    return "the MRS" if robot == "mrs" else f"robot {robot}"
