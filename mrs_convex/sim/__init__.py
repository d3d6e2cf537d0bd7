"""The simulation kernel every stage runs on.

* :mod:`.loop` -- :func:`simulate`: the time step, the step limit, ``t_stop``, the
  safety-filter call, safety events, recording; state sources (:class:`MoverState`,
  :class:`RigidBodyState`) integrate the command;
* :mod:`.escape` -- :class:`EscapePolicy`: local minimum, temporary target, escaped,
  budget and their events;
* :mod:`.monitors` -- :class:`Clearance`, :class:`Boundary`, :class:`Balance`: a value
  per step and a violation record;
* :mod:`.trajectory` -- :class:`Trajectory`: one record for every stage.
"""

from __future__ import annotations

from .escape import DisplacementStall, EscapeChoice, EscapePolicy, ProgressStall
from .loop import Command, MoverState, RigidBodyState, State, simulate, step_limit
from .monitors import Balance, Boundary, Clearance, Monitor
from .trajectory import (
    RUN_STATUSES,
    SAFETY_STATUSES,
    TemporaryTarget,
    Trajectory,
    Violation,
)

__all__ = [
    "RUN_STATUSES",
    "SAFETY_STATUSES",
    "Balance",
    "Boundary",
    "Clearance",
    "Command",
    "DisplacementStall",
    "EscapeChoice",
    "EscapePolicy",
    "Monitor",
    "MoverState",
    "ProgressStall",
    "RigidBodyState",
    "State",
    "TemporaryTarget",
    "Trajectory",
    "Violation",
    "simulate",
    "step_limit",
]
