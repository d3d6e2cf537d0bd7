"""Events that the simulated stages report (the narrative of the thesis figures).

One flat record type serves repositioning (ch. 3), transport (ch. 4) and the mission
(ch. 5), so that logs, plots, ``events.json`` and tests read them the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from .exceptions import InvalidInputError

__all__ = ["EVENT_KINDS", "FAILURE_KINDS", "Event", "Failure", "RobotId"]

#: A robot's thesis number (1-based), or ``"mrs"`` for the whole system in transport.
RobotId = int | Literal["mrs"]

#: Every kind of event, with what it means.
EVENT_KINDS: dict[str, str] = {
    "fault": "a robot failed for good and became an obstacle",
    "local_minimum": "the local-minimum condition held (Sec. 3.6); 'by' names the obstacles",
    "temporary_target": "a temporary target was chosen (Sec. 3.4 / 4.2); detail has it",
    "escaped": "the reaching-temporary-target condition held: back to the real target",
    "plan": "the escape planner found a path: its waypoints become temporary targets",
    "reached": "the reaching-final-target condition held for a robot",
    "deferred": "a robot's repositioning was infeasible for balance now (Sec. 3.5-3.6)",
    "goal_reached": "the object's centroid reached a waypoint / the goal",
    "formation": "a (new) optimal formation was solved (Eq. 2.12 / 3.2)",
    "assignment": "spots were assigned by the Hungarian method (Eq. 3.3-3.4)",
    "safety_relaxed": "the safety QP was infeasible and its balance margin was relaxed",
    "safety_hold": "the safety QP was infeasible even relaxed: the robot(s) held still",
    "safety_brake": "the dynamic safety QP had no verified command: the robot(s) braked",
    "goal_blocked": "a robot's spot at the next waypoint lies in an obstacle's collision "
    "range: the survivors re-form before the leg (beyond the thesis)",
    "failure": "a stage could not complete; detail has the reason",
    "transition_start": "robots failed on the move: survivors reposition while the object moves",
    "reposition_start": "a survivor starts repositioning under the moving object (on the move)",
    "pause_fallback": "on the move was refused (the survivors alone cannot hold the object): pause",
    "transition_end": "every survivor is on its new spot: the transport goes on (on the move)",
    "finish_at_rest": "on the move, the object stopped at its waypoint first: the survivors "
    "left reposition under the still object (Sec. 3.5-3.6)",
}


@dataclass(frozen=True)
class Event:
    """One thing that happened during a simulated stage.

    Attributes
    ----------
    kind
        One of :data:`EVENT_KINDS`.
    robot
        Thesis number of the robot (1-based), or ``"mrs"``.
    t
        Simulated time, s (from the start of the stage or mission, as the log says).
    by
        Labels of the obstacles involved (``"A"``, ``"robot 4"``, ...).
    detail
        Extra data (a temporary target's coordinates, a failure reason, ...), JSON-able.
    """

    kind: str
    robot: RobotId
    t: float
    by: tuple[str, ...] = ()
    detail: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise InvalidInputError(
                f"unknown event kind {self.kind!r}; known: {sorted(EVENT_KINDS)}"
            )

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form: ``{"kind", "robot", "t", "by", ...detail}``."""
        return {
            "kind": self.kind,
            "robot": self.robot,
            "t": round(float(self.t), 6),
            "by": list(self.by),
            **({"detail": self.detail} if self.detail else {}),
        }


#: Every kind of stage failure, with what it means. The campaign counts failures by kind.
FAILURE_KINDS: dict[str, str] = {
    "collision": "a robot came closer than rho_c to an obstacle, failed robot or robot",
    "left_object": "a robot left the object (inward boundary distance below zero)",
    "tipped": "the object's centroid left the support polygon",
    "trapped": "a local minimum after the escape budget (motion.max_escapes) was spent",
    "no_escape": "a local minimum with no usable temporary target (Sec. 3.4 / 4.2)",
    "no_path": "the planner proved that no collision-free path to the target exists",
    "plan_failed": "the planned escape could not be followed (or planning failed)",
    "time_limit": "a stage did not finish within motion.max_time",
    "queue_stuck": "no waiting robot can reposition (Sec. 3.6)",
    "at_goal": "on the move, the object stopped at its waypoint before every survivor was "
    "on its spot (the rest is done under the still object)",
    "infeasible": "the reconfiguration has no feasible formation or spot",
    "too_few_robots": "fewer than 3 survivors (Sec. 3.1: n - m >= 3)",
    "mission_time_limit": "the mission's own time limit was reached",
    "goal_missed": "the mission ended away from its last waypoint",
    "object_fell": "co-simulated in MuJoCo, the object fell off its supports",
}


@dataclass(frozen=True)
class Failure:
    """Why a stage (or a mission) could not complete: a record, not a sentence.

    Attributes
    ----------
    kind
        One of :data:`FAILURE_KINDS`.
    t
        Simulated time of the failure, s.
    robot
        The robot responsible (thesis number), ``"mrs"``, or ``None``.
    obstacles
        Labels of the obstacles involved (``"A"``, ``"robot 4"``, ...).
    message
        The human-readable reason (what ``failure`` strings used to carry alone).
    stage
        Where it happened, for a mission (``"transport I -> II"``, ...), else ``""``.
    """

    kind: str
    t: float
    robot: RobotId | None
    obstacles: tuple[str, ...] = ()
    message: str = ""
    stage: str = ""

    def __post_init__(self) -> None:
        if self.kind not in FAILURE_KINDS:
            raise InvalidInputError(
                f"unknown failure kind {self.kind!r}; known: {sorted(FAILURE_KINDS)}"
            )

    def __str__(self) -> str:
        return self.message

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form: ``{"kind", "t", "robot", "obstacles", "message", "stage"}``."""
        return {
            "kind": self.kind,
            "t": round(float(self.t), 6),
            "robot": self.robot,
            "obstacles": list(self.obstacles),
            "message": self.message,
            "stage": self.stage,
        }

    def event(self) -> Event:
        """The ``failure`` event that reports it."""
        robot: RobotId = "mrs" if self.robot is None else self.robot
        detail = {"reason": self.message, "kind": self.kind}
        return Event("failure", robot, self.t, self.obstacles, detail)
