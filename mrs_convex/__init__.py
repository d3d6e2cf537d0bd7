"""mrs_convex: severe-fault accommodation in multi-robot transportation.

Robots carry a rigid convex polygonal object from below. The package solves the optimal
formation (thesis Eq. 2.12, 3.2) by sequential convex programming, reassigns spots with
the Hungarian method (Eq. 3.3-3.4), repositions survivors one by one with the Improved
Artificial Potential Field (Eq. 3.5-3.11) while keeping the object balanced (Sec. 3.5-3.6),
carries the object on as one rigid body (Eq. 4.1-4.3), and filters every velocity
command through a QP safety layer.

Public names are imported lazily, so ``import mrs_convex`` stays fast and loads cvxpy,
qpsolvers or matplotlib only when a stage that needs them is used.

The package logs through :mod:`logging` (logger ``"mrs_convex"`` and its children) and
prints nothing itself: configure logging (e.g. ``logging.basicConfig()``) to see its
warnings.
"""

from __future__ import annotations

import importlib
import logging
import sys
import types
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# A library does not print: without a logging configuration in the application, the
# package's warnings go nowhere (not to Python's last-resort stderr handler). The
# ``mrs-convex`` command line configures its own handler (``-v`` for more).
logging.getLogger(__name__).addHandler(logging.NullHandler())

# public name -> submodule that defines it
_EXPORTS: dict[str, str] = {
    "MrsConvexError": "exceptions",
    "InvalidInputError": "exceptions",
    "ScenarioError": "exceptions",
    "InfeasibleError": "exceptions",
    "SolverError": "exceptions",
    "MissionError": "exceptions",
    "DependencyError": "exceptions",
    "ConvexPolygon": "geometry",
    "Obstacle": "geometry",
    "FormationParams": "params",
    "IAPFParams": "params",
    "MotionParams": "params",
    "SafetyParams": "params",
    "DynamicsParams": "params",
    "Event": "events",
    "solve_formation": "formation",
    "FormationResult": "formation",
    "robot_forces": "iapf",
    "transport_forces": "iapf",
    "choose_temporary_target": "iapf",
    "assign_targets": "assignment",
    "Assignment": "assignment",
    "reposition_feasible": "balance",
    "BalanceDecision": "balance",
    "RepositionQueue": "balance",
    "plan_order": "balance",
    "reconfigure": "reposition",
    "ReconfigurationResult": "reposition",
    "RobotMove": "reposition",
    "transport": "transport",
    "TransportResult": "transport",
    "mrs_temporary_target": "transport",
    "SafetyFilter": "safety",
    "SafetyResult": "safety",
    "run_campaign": "campaign",
    "generate_mission": "campaign",
    "CampaignError": "exceptions",
    "CliError": "exceptions",
    "CampaignResult": "campaign",
    "run_mission": "mission",
    "MissionResult": "mission",
    "MissionStage": "mission",
    "Waypoint": "mission",
    "Fault": "mission",
    "load_scenario": "scenario",
    "run_scenario": "scenario",
    "Scenario": "scenario",
    "ScenarioRun": "scenario",
}

__all__ = ["__version__", *sorted(_EXPORTS)]

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from .assignment import Assignment, assign_targets
    from .balance import BalanceDecision, RepositionQueue, plan_order, reposition_feasible
    from .events import Event
    from .exceptions import (
        CampaignError,
        CliError,
        DependencyError,
        InfeasibleError,
        InvalidInputError,
        MissionError,
        MrsConvexError,
        ScenarioError,
        SolverError,
    )
    from .formation import FormationResult, solve_formation
    from .geometry import ConvexPolygon, Obstacle
    from .iapf import choose_temporary_target, robot_forces, transport_forces
    from .params import DynamicsParams, FormationParams, IAPFParams, MotionParams, SafetyParams
    from .reposition import ReconfigurationResult, RobotMove, reconfigure
    from .safety import SafetyFilter, SafetyResult
    from .transport import TransportResult, mrs_temporary_target, transport


class _Package(types.ModuleType):
    """The package module, keeping exported functions ahead of same-named submodules.

    ``mrs_convex.transport`` is both a submodule and the function it exports. Python's
    import system binds a submodule onto its package after the submodule's first import,
    which would turn ``mrs_convex.transport`` from the function into the module as soon as
    any stage imported it (so ``mc.transport(...)`` depended on call order). Here the
    package keeps the exported object instead; the module stays in ``sys.modules``
    (``from mrs_convex.transport import TransportResult`` works as usual).
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if (
            isinstance(value, types.ModuleType)
            and _EXPORTS.get(name) == name
            and value.__name__ == f"{__name__}.{name}"
        ):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'mrs_convex' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
