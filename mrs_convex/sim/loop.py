"""The simulation loop every stage runs: :func:`simulate`.

One step, at ``t = t0 + k dt``::

    state    = source.state()                      # the state source (Euler now, a
                                                   #   physics engine later)
    values   = [m.measure(state) for m in monitors]
    reached? -> status "reached"                   # reaching-final-target (Sec. 3.6)
    escaped? -> the real goal is restored          # reaching-temporary-target
    cmd      = controller.command(state, goal)     # forces and the nominal command
    fatal monitor below its limit -> failure       # collision, left the object, tipped
    trapped? -> temporary target (from the next step on) or failure   # escape.py
    t >= t_stop -> status "stopped"; k >= step limit -> failure "time_limit"
    u        = filter(cmd.nominal)                 # the safety QP, when configured
    record the row; stop, or source.advance(u, dt)

**Kinematic or dynamic.** Without ``dynamics`` (the thesis's kinematic model) the
command is applied at once, whatever the previous one was. With enabled
``DynamicsParams`` (:mod:`mrs_convex.sim.dynamics`) the robots have velocity state
``v`` (the last applied command; a run starts at rest): the desired velocity is capped by
the braking envelope, the filter gets ``v_prev=v, dynamics=...`` (or, with the filter
off, :meth:`MotionModel.limit` scales the acceleration into the friction / drive / ZMP
limits), "reached" also needs ``|v| <= a_b dt`` (rest), and every step records the
acceleration, friction use, ZMP margin and drive use (``Trajectory.dynamics``) and the
motion monitors (``friction_reserve``, ``zmp_margin``, ``drive_reserve``).

The controller returns a *desired velocity*; the loop applies the filter's answer and
hands it to the state source, which integrates it. :class:`MoverState` and
:class:`RigidBodyState` integrate with explicit Euler; a later source (velocity state,
acceleration limits, a physics engine supplying the object pose) implements the same
two methods, ``state()`` and ``advance(command, dt)``.

The step limit is ``ceil(max_time / dt - 1e-9)`` steps (the ``1e-9`` keeps a
``max_time`` that is a whole number of steps from gaining one through rounding). A
safety event (``safety_relaxed`` / ``safety_hold``) is raised when the filter's status
changes to ``"relaxed"``, ``"hold"`` or ``"brake"``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..events import Event, Failure, RobotId
from ..iapf import reaching_target_condition
from ..params import DynamicsParams, MotionParams, check_step_budget
from .dynamics import MotionModel
from .escape import EscapePolicy
from .monitors import DriveReserve, FrictionReserve, Monitor, MotionMonitor, ZmpMargin
from .trajectory import Trajectory

__all__ = [
    "PHASES",
    "Command",
    "Controller",
    "MoverState",
    "RigidBodyState",
    "State",
    "StateSource",
    "simulate",
    "step_limit",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class State:
    """The team at one instant.

    Attributes
    ----------
    positions
        (n, 2) every robot's position, m.
    centroid
        (2,) the object's centroid c_o, m.
    heading
        The object's rotation from its start pose, rad (0 for the thesis's translating
        object; a physics engine's state source reports the yaw it simulates).
    """

    positions: FloatArray
    centroid: FloatArray
    heading: float = 0.0


class StateSource(Protocol):
    """Where the state comes from and how a command changes it (the integrator hook)."""

    def state(self) -> State: ...

    def advance(self, command: FloatArray, dt: float) -> None: ...


class MoverState:
    """One robot (row ``row``) moves with velocity ``command``; the others stand still.

    Explicit Euler: ``q <- q + dt u``. The object does not move.
    """

    def __init__(self, positions: FloatArray, row: int, centroid: FloatArray) -> None:
        self.base = np.array(positions, dtype=float)
        self.row = int(row)
        self.q = self.base[self.row].copy()
        self.centroid = np.array(centroid, dtype=float)

    def state(self) -> State:
        pos = self.base.copy()
        pos[self.row] = self.q
        return State(pos, self.centroid)

    def advance(self, command: FloatArray, dt: float) -> None:
        self.q = self.q + dt * command


class RigidBodyState:
    """The robots and the object translate together with one velocity (Sec. 4.1).

    Explicit Euler on the centroid: ``c <- c + u dt``; robot i is ``c + offset_i``.
    """

    def __init__(self, positions: FloatArray, centroid: FloatArray) -> None:
        self.c = np.array(centroid, dtype=float)
        self.offsets = np.array(positions, dtype=float) - self.c

    def state(self) -> State:
        return State(self.c + self.offsets, self.c.copy())

    def advance(self, command: FloatArray, dt: float) -> None:
        self.c = self.c + command * dt


@dataclass(frozen=True)
class Command:
    """What a controller computed at one state.

    Attributes
    ----------
    nominal
        The desired velocity (the IAPF force capped at v_max), m/s.
    total
        The resultant force before the cap (its norm is the local-minimum test), m/s.
    forces
        Every force component, by name (recorded per step), m/s.
    """

    nominal: FloatArray
    total: FloatArray
    forces: dict[str, FloatArray] = field(default_factory=dict)


class Controller(Protocol):
    """A stage's controller: the desired velocity, the filter call, its events.

    A controller that escapes local minima also implements
    :class:`~mrs_convex.sim.escape.TargetChooser`.
    """

    robot: RobotId
    robot_ids: tuple[int, ...]
    #: The command moves the object (transport: friction and ZMP limits apply).
    carries_object: bool

    def point(self, state: State) -> FloatArray:
        """The controlled point whose goal is ``goal`` (2,), m."""
        ...

    def command(self, state: State, goal: FloatArray) -> Command:
        """Forces and the desired velocity toward ``goal``."""
        ...

    def filter(self, safety: Any, state: State, nominal: FloatArray, **dynamic: Any) -> Any:
        """Pass ``nominal`` through the safety filter; return its ``SafetyResult``.

        In a dynamic run ``dynamic`` holds ``v_prev`` (the velocity state) and
        ``dynamics`` (the ``DynamicsParams``), to be passed on to the filter method.
        """
        ...

    def reached_event(self, t: float, state: State, error: float, escapes: int) -> Event:
        """The event that reports arrival."""
        ...

    def failure_message(self, kind: str, state: State, escapes: int, reason: str | None) -> str:
        """The sentence of a failure of ``kind`` (``"time_limit"``, ``"trapped"``, ...)."""
        ...


def step_limit(motion: MotionParams) -> int:
    """Number of steps a run may take before it fails on ``motion.max_time``.

    ``ceil(max_time / dt - 1e-9)`` (:func:`params.check_step_budget`, the one rule that
    ``MotionParams`` also checks against ``max_steps``): a ``max_time`` that is a whole
    number of steps (up to rounding of the division) gives exactly that many steps,
    T = limit + 1 rows.
    """
    return check_step_budget(motion.max_time, motion.dt, motion.max_steps, "motion.max_time")


class _Recorder:
    """Per-step lists, turned into arrays once at the end."""

    def __init__(self, monitors: Sequence[Monitor]) -> None:
        self.t: list[float] = []
        self.positions: list[FloatArray] = []
        self.centroid: list[FloatArray] = []
        self.heading: list[float] = []
        self.goal: list[FloatArray] = []
        self.nominal: list[FloatArray] = []
        self.command: list[FloatArray] = []
        self.total: list[FloatArray] = []
        self.forces: dict[str, list[FloatArray]] = {}
        self.values: dict[str, list[float]] = {m.name: [] for m in monitors}
        self.changed: list[bool] = []
        self.correction: list[float] = []
        self.qp_time: list[float] = []
        self.status: list[str] = []
        self.dyn: list[tuple[float, float, float, float]] = []


def simulate(
    controller: Controller,
    source: StateSource,
    motion: MotionParams,
    goal: FloatArray,
    *,
    safety: Any = None,
    monitors: Sequence[Monitor] = (),
    escape: EscapePolicy | None = None,
    t0: float = 0.0,
    t_stop: float | None = None,
    profile: dict[str, float] | None = None,
    dynamics: DynamicsParams | None = None,
    v0: FloatArray | None = None,
    brake_at_stop: bool = True,
) -> Trajectory:
    """Run ``controller`` on ``source`` until the goal, ``t_stop``, a failure or the limit.

    Parameters
    ----------
    controller
        The stage's controller (:class:`Controller`).
    source
        The state source and integrator (:class:`StateSource`).
    motion
        ``dt``, ``goal_tol``, ``max_time`` (and the escape thresholds).
    goal
        The real goal of ``controller.point`` (2,), m.
    safety
        A ``safety.SafetyFilter`` (or ``None``): every nominal command of a step that
        does not end the run goes through ``controller.filter``.
    monitors
        :class:`~mrs_convex.sim.monitors.Monitor` objects, measured at every step.
    escape
        The :class:`~mrs_convex.sim.escape.EscapePolicy`, or ``None`` (no local-minimum
        handling: the goal never changes).
    t0
        Time of the first row, s.
    t_stop
        Time at which the run pauses (status ``"stopped"``), s, or ``None``.
    profile
        When given, wall time (s) is added to it per phase of the step: ``state``,
        ``monitors``, ``forces``, ``escape``, ``filter``, ``recording`` (per-step appends
        and the final arrays) and ``integrate`` (``mrs-convex bench sim`` reads it).
    dynamics
        ``None`` or disabled: the kinematic model (Sec. 3.3 / 4.1, any velocity at once).
        Enabled :class:`~mrs_convex.params.DynamicsParams`: velocity state and limits
        (:mod:`mrs_convex.sim.dynamics`); ``controller.carries_object`` says whether the
        friction and ZMP limits apply.
    v0
        Dynamic runs: the velocity state at the first row (default rest), m/s; a run that
        continues a motion (a leg after an on-the-move reconfiguration) starts from it.
    brake_at_stop
        Dynamic runs: brake to rest from ``t_stop`` before pausing (default); ``False``
        stops the run at ``t_stop`` in motion (an on-the-move reconfiguration takes over
        the velocity state: the last row's state, moving at ``command[-2]``).

    Returns
    -------
    Trajectory
    """
    dt = motion.dt
    real_goal = np.array(goal, dtype=float)
    max_steps = step_limit(motion)
    events: list[Event] = []
    rec = _Recorder(monitors)
    status: str | None = None
    failure: Failure | None = None
    prev_safety = "ok"
    robot = controller.robot
    zero: FloatArray | None = None
    prof = profile
    clock = time.perf_counter
    model: MotionModel | None = None
    motion_monitors: tuple[MotionMonitor, ...] = ()
    if dynamics is not None and dynamics.enabled:
        carries = bool(getattr(controller, "carries_object", False))
        model = MotionModel(dynamics, dt, carries=carries)
        mm: list[MotionMonitor] = [DriveReserve(robot)]
        if carries:
            mm = [FrictionReserve(robot, dynamics.eta), ZmpMargin(robot), *mm]
        motion_monitors = tuple(mm)
        for m in motion_monitors:
            rec.values[m.name] = []
    # the velocity state (dynamic runs), m/s
    velocity: FloatArray | None = None if v0 is None else np.array(v0, dtype=float)
    if prof is not None:
        for key in PHASES:
            prof.setdefault(key, 0.0)
        tp = clock()
    k = 0
    while True:
        t = t0 + k * dt
        state = source.state()
        point = controller.point(state)
        if prof is not None:
            tp = _lap(prof, "state", tp)
        values = [m.measure(state.positions, state.centroid) for m in monitors]
        if prof is not None:
            tp = _lap(prof, "monitors", tp)
        # -- reaching final / temporary target (Sec. 3.6); at rest when dynamic -----------
        arrived = reaching_target_condition(point, real_goal, motion.goal_tol)
        if arrived and (model is None or velocity is None or _speed(velocity) <= model.rest_speed):
            status = "reached"
        elif escape is not None:
            escape.check_escaped(t, state, events)
        active = escape.active if escape is not None else real_goal
        if prof is not None:
            tp = _lap(prof, "escape", tp)
        cmd = controller.command(state, active)
        if prof is not None:
            tp = _lap(prof, "forces", tp)
        # -- invariants: a fatal monitor below its limit ends the run ------------------------
        if status is None:
            failure = _fatal(monitors, values, state, t)
        # A dynamic run pauses at t_stop only at rest: until then it brakes (desired
        # velocity zero, through the filter or the limiter) and skips the stall tests.
        pausing = t_stop is not None and t >= t_stop - 1e-12
        braking = (
            pausing
            and brake_at_stop
            and model is not None
            and velocity is not None
            and _speed(velocity) > model.rest_speed
        )
        # -- local minimum (Sec. 3.6, 3.4 / 4.2) ----------------------------------------------
        # (A dynamic run at its goal but not yet at rest is settling, not trapped.)
        if (
            status is None
            and failure is None
            and escape is not None
            and not braking
            and not arrived
        ):
            # A new temporary target acts from the next step: this row keeps the trapped
            # forces and their command (point b of Fig. 3.9 / 4.3; c is the next row).
            _, failure = escape.check_trapped(t, state, cmd.total, events)
        if prof is not None:
            tp = _lap(prof, "escape", tp)
        if status is None and failure is None and pausing and not braking:
            status = "stopped"
        if status is None and failure is None and k >= max_steps:
            msg = controller.failure_message("time_limit", state, _n(escape), None)
            failure = Failure("time_limit", t, robot, (), msg)
        ended = status is not None or failure is not None
        # -- the safety filter ------------------------------------------------------------
        nominal = cmd.nominal
        if model is not None:
            if velocity is None:
                velocity = np.zeros_like(np.asarray(nominal, dtype=float))  # from rest
            if braking:
                nominal = np.zeros_like(velocity)
            else:
                nominal = model.envelope(nominal, float(np.linalg.norm(active - point)))
                nominal = model.follow(nominal, point, active)
        command = nominal
        s_changed, s_corr, s_time, s_status = False, 0.0, 0.0, "off"
        if model is not None and safety is None and not ended:
            command = model.limit(velocity, nominal, state.positions, state.centroid)
        if safety is not None and not ended:
            dyn_kw: dict[str, Any] = {}
            if model is not None:
                dyn_kw = {"v_prev": velocity, "dynamics": dynamics}
            res = controller.filter(safety, state, nominal, **dyn_kw)
            command = np.asarray(res.command, dtype=float)
            s_changed, s_corr, s_time, s_status = (
                bool(res.changed),
                float(res.correction),
                float(res.qp_time),
                str(res.status),
            )
            if s_status != "ok" and s_status != prev_safety:
                kind = _SAFETY_EVENTS.get(s_status, "safety_relaxed")
                events.append(Event(kind, robot, t, (), {"reason": res.reason or ""}))
                logger.info("%s: safety %s at t=%.3f s: %s", robot, s_status, t, res.reason)
            prev_safety = s_status
        if prof is not None:
            tp = _lap(prof, "filter", tp)
        if ended:  # the row that ends the run: nothing is integrated from it
            if zero is None:
                zero = np.zeros_like(np.asarray(nominal, dtype=float))
            command = zero
        # -- record -----------------------------------------------------------------------
        rec.t.append(t)
        rec.positions.append(state.positions)
        rec.centroid.append(state.centroid)
        rec.heading.append(state.heading)
        rec.goal.append(np.array(active, dtype=float))
        rec.nominal.append(nominal)
        rec.command.append(command)
        rec.total.append(cmd.total)
        for name, value in cmd.forces.items():
            rec.forces.setdefault(name, []).append(value)
        for m, v in zip(monitors, values, strict=True):
            rec.values[m.name].append(v)
        if model is not None:
            # A failed run's last row integrates nothing: its sample holds the velocity
            # (so does a run stopped in motion, which hands its velocity on).
            held = failure is not None or (status == "stopped" and not brake_at_stop)
            applied = velocity if held else command
            sample = model.measure(velocity, applied, state.positions, state.centroid)
            rec.dyn.append(sample)
            for mon in motion_monitors:
                rec.values[mon.name].append(mon.from_sample(sample))
        rec.changed.append(s_changed)
        rec.correction.append(s_corr)
        rec.qp_time.append(s_time)
        rec.status.append(s_status)
        if prof is not None:
            tp = _lap(prof, "recording", tp)
        if failure is not None:
            status = "failed"
            events.append(failure.event())
            logger.warning("%s failed at t=%.3f s: %s", robot, t, failure.message)
            break
        if status == "reached":
            err = float(np.linalg.norm(real_goal - point))
            events.append(controller.reached_event(t, state, err, _n(escape)))
            break
        if status is not None:
            break
        source.advance(command, dt)
        if model is not None:
            velocity = np.asarray(command, dtype=float)
        if prof is not None:
            tp = _lap(prof, "integrate", tp)
        k += 1
    if prof is not None:
        tp = clock()
    all_monitors = (*monitors, *motion_monitors)
    traj = _trajectory(controller, rec, all_monitors, events, escape, status, failure, safety)
    if prof is not None:
        _lap(prof, "recording", tp)
    return traj


#: The event raised when the filter's status changes to it.
_SAFETY_EVENTS = {"relaxed": "safety_relaxed", "hold": "safety_hold", "brake": "safety_brake"}

#: The phases of a step that ``simulate(..., profile=...)`` times.
PHASES = ("state", "monitors", "escape", "forces", "filter", "recording", "integrate")


def _lap(prof: dict[str, float], key: str, since: float) -> float:
    now = time.perf_counter()
    prof[key] += now - since
    return now


def _speed(v: FloatArray) -> float:
    return float(np.sqrt(np.dot(v.ravel(), v.ravel())))


def _n(escape: EscapePolicy | None) -> int:
    return 0 if escape is None else escape.escapes


def _fatal(
    monitors: Sequence[Monitor], values: Sequence[float], state: State, t: float
) -> Failure | None:
    """The first fatal monitor below ``limit - tol``, as a failure record."""
    for m, v in zip(monitors, values, strict=True):
        if m.fatal and v < m.limit - m.tol:
            robot, obstacles, message = m.explain(state.positions, state.centroid, t)
            return Failure(m.kind, t, robot, obstacles, message)
    return None


def _trajectory(
    controller: Controller,
    rec: _Recorder,
    monitors: Sequence[Monitor],
    events: list[Event],
    escape: EscapePolicy | None,
    status: str | None,
    failure: Failure | None,
    safety: Any,
) -> Trajectory:
    def arr(x: list[Any]) -> FloatArray:
        return np.asarray(x, dtype=float)

    return Trajectory(
        robot=controller.robot,
        robot_ids=tuple(controller.robot_ids),
        t=arr(rec.t),
        positions=arr(rec.positions),
        centroid=arr(rec.centroid),
        heading=arr(rec.heading),
        goal=arr(rec.goal),
        nominal=arr(rec.nominal),
        command=arr(rec.command),
        total=arr(rec.total),
        forces={k: arr(v) for k, v in rec.forces.items()},
        values={k: arr(v) for k, v in rec.values.items()},
        limits={m.name: m.limit for m in monitors},
        safety_changed=np.asarray(rec.changed, dtype=bool),
        safety_correction=arr(rec.correction),
        safety_qp_time=arr(rec.qp_time),
        safety_status=rec.status,
        events=events,
        temporary_targets=[] if escape is None else list(escape.targets),
        status=status,  # type: ignore[arg-type]
        failure=failure,
        filtered=safety is not None,
        monitors=tuple(monitors),
        dynamics=_dynamics_arrays(rec.dyn),
    )


def _dynamics_arrays(samples: list[tuple[float, float, float, float]]) -> dict[str, FloatArray]:
    """The per-step motion log of a dynamic run (empty for a kinematic one)."""
    if not samples:
        return {}
    a = np.asarray(samples, dtype=float)
    return {
        "accel": a[:, 0],
        "friction_use": a[:, 1],
        "zmp_margin": a[:, 2],
        "drive_use": a[:, 3],
    }
