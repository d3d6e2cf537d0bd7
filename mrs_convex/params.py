"""Parameter sets of the thesis tables, as frozen keyword-only dataclasses.

The defaults are the thesis values:

* :class:`FormationParams` -- Table 2.1 (d_r, w, r), plus a boundary margin (0 as in Eq. 2.8).
* :class:`IAPFParams` -- Table 3.1 (repositioning); :meth:`IAPFParams.transport` gives
  Table 4.1 (k_att = 15 for the rigid-body transport stage).
* :class:`MotionParams` -- what the thesis leaves unstated: the time step and the
  thresholds of the local-minimum, reaching-temporary-target and reaching-final-target
  conditions (Sec. 3.6), and time limits.
* :class:`SafetyParams` -- the QP safety layer (beyond the thesis).
* :class:`DynamicsParams` -- friction, tipping and drive limits of the motion (beyond the
  thesis).

All lengths are in metres, speeds in m/s, times in seconds. Every field is validated on
construction; a bad value raises :class:`~mrs_convex.exceptions.InvalidInputError`
naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, Self

from .exceptions import InvalidInputError

__all__ = [
    "DEFAULT_MAX_STEPS",
    "ESCAPE_MODES",
    "RECONFIGURE_MODES",
    "DynamicsParams",
    "FormationParams",
    "IAPFParams",
    "MotionParams",
    "SafetyParams",
    "check_step_budget",
]

#: Default of :attr:`MotionParams.max_steps`: the most explicit-Euler steps one time
#: limit may ask for (a stage's ``max_time``, or the mission's). The defaults ask for
#: 15 000 (30 s / 2 ms); a typo such as ``dt = 1e-9`` would ask for 3 x 10^10 and run
#: for days, so it is refused unless the limit is raised explicitly.
DEFAULT_MAX_STEPS = 1_000_000

#: How a mission reconfigures after a fault (``run_mission(..., reconfigure=)``): the
#: thesis's pause-reconfigure-resume (the default) or on the move
#: (:mod:`mrs_convex.onthemove`, beyond the thesis: its Sec. 6.2 future work).
RECONFIGURE_MODES = ("pause", "on_the_move")


def check_step_budget(max_time: float, dt: float, max_steps: int, what: str) -> int:
    """Steps ``ceil(max_time / dt)`` of a time limit; refuse more than ``max_steps``.

    Parameters
    ----------
    max_time, dt
        The time limit and the integration step, s (both > 0).
    max_steps
        The largest step count allowed (:attr:`MotionParams.max_steps`).
    what
        Names the limit in the error (``"MotionParams.max_time"``, ``"mission max_time"``).

    Returns
    -------
    int
        The step count.

    Raises
    ------
    InvalidInputError
        If the count exceeds ``max_steps``; the message names dt, max_time, the count
        and how to raise the limit.
    """
    steps = math.ceil(max_time / dt - 1e-9)
    if steps > max_steps:
        raise InvalidInputError(
            f"{what} = {max_time:g} s with dt = {dt:g} s asks for {steps:,} integration "
            f"steps, more than max_steps = {max_steps:,}; check dt and max_time, or raise "
            f"the limit explicitly (MotionParams(max_steps=...), [motion] max_steps in a "
            f"scenario file)"
        )
    return steps


def _check_positive(obj: Any, *names: str, allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InvalidInputError(f"{type(obj).__name__}.{name} must be a number, got {value!r}")
        if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            bound = ">= 0" if allow_zero else "> 0"
            raise InvalidInputError(
                f"{type(obj).__name__}.{name} must be finite and {bound}, got {value!r}"
            )


class _Params:
    """Mixin: ``replace`` with validation and a plain-dict view."""

    def replace(self, **changes: Any) -> Self:
        """Return a copy with ``changes`` applied (unknown names raise InvalidInputError)."""
        known = {f.name for f in fields(self)}  # type: ignore[arg-type]
        unknown = sorted(set(changes) - known)
        if unknown:
            raise InvalidInputError(
                f"unknown {type(self).__name__} field(s) {unknown}; known: {sorted(known)}"
            )
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a plain dictionary (for logs and JSON)."""
        return dataclasses.asdict(self)  # type: ignore[call-overload]


@dataclass(frozen=True, kw_only=True)
class FormationParams(_Params):
    """Parameters of the optimal formation, Eq. 2.12 and 3.2 (Table 2.1).

    Attributes
    ----------
    d_r
        Minimum distance between two robots, and between a robot and a faulty robot
        (Eq. 2.10, 3.1), m.
    w
        Weight factor omega of the sum of squared distances in Eq. 2.1.
    r
        Robot radius, m (used for drawing, and as a natural boundary margin).
    margin
        Inward distance every robot keeps from the object boundary, m. 0 reproduces
        Eq. 2.8 exactly; ``r`` keeps whole robot bodies under the object.
    """

    d_r: float = 0.6
    w: float = 0.5
    r: float = 0.1
    margin: float = 0.0

    def __post_init__(self) -> None:
        _check_positive(self, "d_r", "r")
        _check_positive(self, "w", "margin", allow_zero=True)

    def for_reconfiguration(self) -> FormationParams:
        """The parameters of a new formation (Eq. 3.2): ``margin`` raised to at least ``r``.

        The one rule for the reconfiguration stage, used by :func:`run_mission`,
        scenario files (``kind = "reconfiguration"`` and ``"mission"``) and the default of
        :func:`~mrs_convex.reposition.reconfigure`: a spot on the boundary (``margin = 0``,
        Eq. 2.8) cannot be reached under the IAPF, whose edge repulsion (Eq. 3.10) grows
        as ``1/rho_e'`` there and stops a robot short of it, so the new spots keep a body
        radius inside the object. A larger ``margin`` is kept as given. (An explicit
        ``formation=`` passed to ``reconfigure`` itself is used as given.)
        """
        return self if self.margin >= self.r else self.replace(margin=self.r)


@dataclass(frozen=True, kw_only=True)
class IAPFParams(_Params):
    """Improved Artificial Potential Field parameters, Eq. 3.5-3.11 and 4.1-4.3.

    Defaults are Table 3.1 (repositioning); :meth:`transport` returns Table 4.1.

    Attributes
    ----------
    k_att
        Constant of the attractive potential, Eq. 3.5-3.6 / 4.1.
    k_rep_o
        Constant of the obstacle repulsive potential, Eq. 3.7-3.9 / 4.2.
    rho_o
        Range of the obstacle repulsive potential, m.
    rho_c
        Obstacle collision range (centre distance), m.
    k_rep_e
        Constant of the object-edge repulsive potential, Eq. 3.10.
    rho_e
        Range of the object-edge repulsive potential, m.
    n
        IAPF exponent (positive).
    v_max
        Speed cap of a robot, m/s; the resultant force is the velocity command (Eq. 3.11).
    """

    k_att: float = 6.0
    k_rep_o: float = 1.0
    rho_o: float = 0.8
    rho_c: float = 0.3
    k_rep_e: float = 0.5
    rho_e: float = 0.2
    n: float = 2.0
    v_max: float = 10.0

    def __post_init__(self) -> None:
        _check_positive(self, "k_att", "rho_o", "rho_c", "rho_e", "n", "v_max")
        _check_positive(self, "k_rep_o", "k_rep_e", allow_zero=True)
        if self.rho_c >= self.rho_o:
            raise InvalidInputError(
                f"IAPFParams.rho_c ({self.rho_c}) must be smaller than rho_o ({self.rho_o}):"
                " the collision range lies inside the repulsive range"
            )

    @classmethod
    def transport(cls, **overrides: Any) -> IAPFParams:
        """Table 4.1: the parameters of the rigid-body transport stage (k_att = 15)."""
        return cls(**{"k_att": 15.0, **overrides})


#: The escape modes of :attr:`MotionParams.escape`.
ESCAPE_MODES = ("thesis", "planned")


@dataclass(frozen=True, kw_only=True)
class MotionParams(_Params):
    """Integration step and the conditions of Sec. 3.6 that the thesis leaves unquantified.

    Attributes
    ----------
    dt
        Fixed explicit-Euler time step, s (a robot at v_max moves v_max * dt per step).
    goal_tol
        Reaching-final-target condition: distance to the target below which a robot
        (or the object's centroid, in transport) has arrived, m.
    temp_tol
        Reaching-temporary-target condition: distance below which the temporary target
        is dropped and the real target restored, m.
    force_tol
        Local-minimum condition: the resultant force (m/s) below which a robot that is
        farther than ``goal_tol`` from its target is trapped.
    stall_time
        Local-minimum condition, second form: a robot that moved less than
        ``stall_dist`` over the last ``stall_time`` seconds while away from its target is
        trapped too (catches slow limit cycles that never drive the force to zero), s.
        In repositioning (``iapf.StallDetector``) "moved" is measured as progress toward
        the goal, so a period-2 Euler oscillation at a trap counts as a stall.
    stall_dist
        See ``stall_time``, m.
    max_time
        Time limit of one robot's repositioning, or of one transport leg, s.
    max_escapes
        How many temporary targets one robot (or the MRS, on one leg) may take before
        the stage fails as trapped.
    max_steps
        Step budget: the most steps ``ceil(max_time / dt)`` one time limit may ask for
        (each robot's repositioning and each transport leg; the mission's ``max_time``
        too, see :func:`check_step_budget`). Default :data:`DEFAULT_MAX_STEPS` (10^6);
        more is refused on construction unless ``max_steps`` is raised explicitly.
    escape
        What happens at a trap (beyond the thesis). ``"thesis"``: the local rule of
        Sec. 3.4 (one robot) / Sec. 4.2 (the MRS) alone, within ``max_escapes``.
        ``"planned"`` (the default): the thesis's rule first, and the complete planner of
        :mod:`mrs_convex.planning` when that rule has no usable candidate, when a trap
        repeats (the same obstacles, within their repulsive range of an earlier trap) or
        when ``max_escapes`` is spent; its waypoints become successive temporary targets,
        and a proof that no path exists fails the stage with kind ``"no_path"``
        (:class:`mrs_convex.sim.escape.EscapePolicy`). paper_repro's thesis figures use
        ``"thesis"``.
    """

    dt: float = 0.002
    goal_tol: float = 0.01
    temp_tol: float = 0.05
    force_tol: float = 0.05
    stall_time: float = 0.3
    stall_dist: float = 0.005
    max_time: float = 30.0
    max_escapes: int = 10
    max_steps: int = DEFAULT_MAX_STEPS
    escape: str = "planned"

    def __post_init__(self) -> None:
        if self.escape not in ESCAPE_MODES:
            raise InvalidInputError(
                f"MotionParams.escape must be one of {list(ESCAPE_MODES)}, got {self.escape!r}"
            )
        _check_positive(
            self,
            "dt",
            "goal_tol",
            "temp_tol",
            "force_tol",
            "stall_time",
            "stall_dist",
            "max_time",
        )
        if (
            isinstance(self.max_escapes, bool)
            or not isinstance(self.max_escapes, int)
            or (self.max_escapes < 0)
        ):
            raise InvalidInputError(
                f"MotionParams.max_escapes must be an integer >= 0, got {self.max_escapes!r}"
            )
        if (
            isinstance(self.max_steps, bool)
            or not isinstance(self.max_steps, int)
            or self.max_steps < 1
        ):
            raise InvalidInputError(
                f"MotionParams.max_steps must be an integer >= 1, got {self.max_steps!r}"
            )
        check_step_budget(self.max_time, self.dt, self.max_steps, "MotionParams.max_time")


@dataclass(frozen=True, kw_only=True)
class SafetyParams(_Params):
    """QP safety layer on the IAPF velocity commands (beyond the thesis).

    Discrete-time barrier conditions ``h(q + u dt) >= (1 - gamma) h(q)`` linearised
    conservatively (exact for the linear barriers), so a command accepted by the filter
    keeps every barrier non-negative at the next step.

    Attributes
    ----------
    enabled
        Filter on (default for ``simulate`` and campaigns) or off (the thesis's IAPF).
    gamma
        Barrier decay rate per step, in (0, 1].
    boundary_margin
        Inward distance a moving robot keeps from every object edge, m.
    clearance
        Centre distance kept from obstacles, failed robots and other robots, m.
        ``None`` uses the IAPF collision range ``rho_c``.
    balance_margin
        Distance the object's centroid keeps inside the support hull while a robot moves, m.
    backend
        QP backend, a name of the package's registry (:mod:`mrs_convex.qp`):
        ``"direct:daqp"`` by default (DAQP called directly, chosen by measurement),
        ``"qpsolvers:<name>"`` or ``"cvxpy[:<SOLVER>]"``.
    fallback
        Backend that re-solves a QP whose answer failed verification (``None``: none;
        default ``"direct:daqp"``).
    verify_tol
        Largest violation of a constraint row or speed bound accepted in a backend's
        answer, m/s (rows have unit normals; one step then errs by ``verify_tol * dt`` m).
    slack_weight
        Penalty on the balance-margin slack when the strict QP is infeasible, (m/s)^2.
    """

    enabled: bool = True
    gamma: float = 0.5
    boundary_margin: float = 0.0
    clearance: float | None = None
    balance_margin: float = 0.02
    backend: str = "direct:daqp"
    fallback: str | None = "direct:daqp"
    verify_tol: float = 1e-6
    slack_weight: float = 1e4

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise InvalidInputError(f"SafetyParams.enabled must be a bool, got {self.enabled!r}")
        _check_positive(self, "gamma")
        if self.gamma > 1:
            raise InvalidInputError(f"SafetyParams.gamma must be in (0, 1], got {self.gamma!r}")
        _check_positive(self, "boundary_margin", "balance_margin", allow_zero=True)
        if self.clearance is not None:
            _check_positive(self, "clearance")
        if not isinstance(self.backend, str) or not self.backend:
            raise InvalidInputError(
                f"SafetyParams.backend must be a backend name, got {self.backend!r}"
            )
        if self.fallback is not None and (not isinstance(self.fallback, str) or not self.fallback):
            raise InvalidInputError(
                f"SafetyParams.fallback must be a backend name or None, got {self.fallback!r}"
            )
        _check_positive(self, "verify_tol", "slack_weight")


@dataclass(frozen=True, kw_only=True)
class DynamicsParams(_Params):
    """Physical limits of the motion (beyond the thesis, Sec. 6.2's future work).

    Used by the safety filter's dynamic rows (``SafetyFilter.filter_*(..., v_prev=...,
    dynamics=...)``): every command is a next velocity ``u_k`` whose acceleration
    ``a = (u_k - u_{k-1}) / dt`` neither slides the object (friction), tips it (zero-moment
    point) nor exceeds the drives, and from which braking at the limit keeps every
    barrier non-negative. The object's mass cancels from the friction and tipping
    conditions (both are ratios of forces); it is recorded for logs and for replays in a
    physics engine (``../shared/PHYSICS.md``, measured with MuJoCo 4.0.1).

    Attributes
    ----------
    enabled
        Dynamic rows on (the filter then needs the previous velocity) or off (the
        thesis's kinematic model: any velocity at once).
    object_mass
        Mass of the carried object, kg (default 20 kg, the PHYSICS.md replays).
    com_height
        Height h of the object's centre of mass above the robot tops, m (default 0.15 m).
    mu
        Friction coefficient between robot tops and object (default 0.5).
    eta
        Safety factor on friction: ``|a| <= eta * mu * g``. Default 0.75: with 2 ms
        velocity steps MuJoCo replays keep slip below 1 cm only for
        ``|a| <= 3.8-3.9 m/s^2 ~ 0.78 mu g`` (PHYSICS.md), while smooth accelerations
        hold up to ``mu g``; 0.75 leaves room for the step discretisation.
    drive_accel
        Largest acceleration a robot's drive gives, m/s^2 (default 3.0; the replays at
        ``|a| <= 2.5-4 m/s^2`` held the object with 5-8 mm of slip).
    zmp_margin
        Distance delta the zero-moment point ``c_o - (h/g) a`` keeps inside the support
        hull, m (default 0.02 m, like ``SafetyParams.balance_margin``).
    polygon_sides
        Facets of the polygons inscribed in the acceleration discs (friction, drive);
        at least 4 (braking-aware barriers need ``cos(pi / sides) >= 1/sqrt(2)``, see
        :mod:`mrs_convex.barriers`), at most 64. Default 16 (facet at 0.981 of the
        radius).
    gravity
        g, m/s^2.
    """

    enabled: bool = True
    object_mass: float = 20.0
    com_height: float = 0.15
    mu: float = 0.5
    eta: float = 0.75
    drive_accel: float = 3.0
    zmp_margin: float = 0.02
    polygon_sides: int = 16
    gravity: float = 9.81

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise InvalidInputError(f"DynamicsParams.enabled must be a bool, got {self.enabled!r}")
        _check_positive(self, "object_mass", "com_height", "mu", "eta", "drive_accel", "gravity")
        _check_positive(self, "zmp_margin", allow_zero=True)
        if self.eta > 1:
            raise InvalidInputError(f"DynamicsParams.eta must be in (0, 1], got {self.eta!r}")
        sides = self.polygon_sides
        if isinstance(sides, bool) or not isinstance(sides, int) or not 4 <= sides <= 64:
            raise InvalidInputError(
                f"DynamicsParams.polygon_sides must be an integer from 4 to 64, got {sides!r}"
            )

    @property
    def friction_accel(self) -> float:
        """``eta * mu * g``: the largest acceleration the filter lets the object feel, m/s^2."""
        return self.eta * self.mu * self.gravity
