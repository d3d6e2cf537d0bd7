"""Events that the simulated stages report (the narrative of the thesis figures).

One flat record type serves repositioning (ch. 3), transport (ch. 4) and the mission
(ch. 5), so that logs, plots, ``events.json`` and tests read them the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

from .exceptions import InvalidInputError

__all__ = ["EVENT_KINDS", "Event", "RobotId"]

#: A robot's thesis number (1-based), or ``"mrs"`` for the whole system in transport.
RobotId = int | Literal["mrs"]

#: Every kind of event, with what it means.
EVENT_KINDS: dict[str, str] = {
    "fault": "a robot failed for good and became an obstacle",
    "local_minimum": "the local-minimum condition held (Sec. 3.6); 'by' names the obstacles",
    "temporary_target": "a temporary target was chosen (Sec. 3.4 / 4.2); detail has it",
    "escaped": "the reaching-temporary-target condition held: back to the real target",
    "reached": "the reaching-final-target condition held for a robot",
    "deferred": "a robot's repositioning was infeasible for balance now (Sec. 3.5-3.6)",
    "goal_reached": "the object's centroid reached a waypoint / the goal",
    "formation": "a (new) optimal formation was solved (Eq. 2.12 / 3.2)",
    "assignment": "spots were assigned by the Hungarian method (Eq. 3.3-3.4)",
    "safety_relaxed": "the safety QP was infeasible and its balance margin was relaxed",
    "safety_hold": "the safety QP was infeasible even relaxed: the robot(s) held still",
    "failure": "a stage could not complete; detail has the reason",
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
