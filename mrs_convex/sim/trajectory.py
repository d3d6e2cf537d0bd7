"""One record for every simulated stage: :class:`Trajectory`.

Row ``k`` of every per-step array is the state at ``t[k] = t0 + k dt``, what was
computed there (forces, nominal and filtered command, monitor values, the filter's
trace) and the command integrated from it to give row ``k + 1``. The last row is the
state in which the run ended (goal reached, stopped or failed); its command is zero.

Per-step arrays, with T rows:

========================  ===============  ==================================================
name                      shape            meaning
========================  ===============  ==================================================
``t``                     (T,)             simulated time, s
``positions``             (T, n, 2)        every robot of the team (rows = ``robot_ids``), m
``centroid``              (T, 2)           the object's centroid c_o, m
``heading``               (T,)             the object's rotation from its start, rad
``goal``                  (T, 2)           the active goal (real or temporary), m
``nominal``               (T, d)           the controller's command (IAPF, capped), m/s
``command``               (T, d)           the command integrated (filtered), m/s
``total``                 (T, 2)           the resultant force before the cap, m/s
``forces[name]``          (T, ...)         every force component (stage-specific names), m/s
``values[name]``          (T,)             each monitor's measured value, m
``safety_changed``        (T,) bool        the filter changed the command
``safety_correction``     (T,)             ``|command - nominal|``, m/s
``safety_qp_time``        (T,)             QP time, s
``safety_status``         (T,) str         :data:`SAFETY_STATUSES`
``dynamics[name]``        (T,)             dynamic runs: ``accel`` (m/s^2), ``friction_use``,
                                           ``zmp_margin`` (m), ``drive_use``
========================  ===============  ==================================================

``margin(name) = values[name] - limits[name]`` (>= 0 is safe); :meth:`min_margin` and
:meth:`violations` answer the questions a campaign asks, the way qpsolvers' ``Solution``
answers ``primal_residual()``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..events import Event, Failure, RobotId
from ..exceptions import InvalidInputError
from ..util import jsonable

__all__ = [
    "RUN_STATUSES",
    "SAFETY_STATUSES",
    "RunStatus",
    "TemporaryTarget",
    "Trajectory",
    "Violation",
]

FloatArray = NDArray[np.float64]

#: How a run ended.
RunStatus = Literal["reached", "stopped", "failed"]
RUN_STATUSES: dict[str, str] = {
    "reached": "the controlled point reached its goal (success)",
    "stopped": "paused at t_stop (a fault happens): not a failure",
    "failed": "the run could not complete; ``failure`` says why",
}

#: The one vocabulary of the filter's per-step status.
SAFETY_STATUSES: dict[str, str] = {
    "off": "no filter ran at this step (none configured, or the step ended the run)",
    "ok": "the strict QP was solved",
    "relaxed": "the strict QP was infeasible; its balance margin was relaxed",
    "hold": "infeasible even relaxed: the robot(s) held still",
    "brake": "dynamic rows only: no verified command, the robot(s) braked at the limit",
}


@dataclass(frozen=True)
class TemporaryTarget:
    """A temporary target taken to escape a local minimum (Sec. 3.4 robot, Sec. 4.2 MRS).

    Attributes
    ----------
    t
        Time it was chosen, s.
    target
        The temporary goal of the controlled point (the mover's position, or the object's
        centroid in transport) (2,), m.
    robot
        Thesis number of the robot whose candidate P (Eq. 3.12) it came from.
    obstacle
        Label of the involved obstacle the candidate was built from.
    source_point
        P of Eq. 3.12 (2,), m: for a mover the target itself; for the MRS the robot's own
        temporary position (``target = c_o + P - q_i``).
    involved
        Labels of the involved obstacles at the local minimum (step 1).
    rule
        How it was chosen: ``"thesis"`` / ``"relaxed"`` (Sec. 3.4), ``"acute"`` /
        ``"obtuse"`` / ``"infeasible"`` (Sec. 4.2).
    n_candidates, n_feasible
        How many candidates steps 2 and 3 produced.
    reached_t
        Time the reaching-temporary-target condition held, or ``None``.
    detail
        Stage-specific extras (the candidate list, ...), JSON-able.
    """

    t: float
    target: FloatArray
    robot: int
    obstacle: str
    source_point: FloatArray
    involved: tuple[str, ...]
    rule: str
    n_candidates: int
    n_feasible: int
    reached_t: float | None = None
    detail: dict[str, Any] = field(default_factory=dict)

    # Names of the former transport record (``TransportEscape``).
    @property
    def centroid(self) -> FloatArray:
        """The temporary target of the centroid (transport's name for ``target``)."""
        return self.target

    @property
    def point(self) -> FloatArray:
        """P of Eq. 3.12 (``source_point``)."""
        return self.source_point

    @property
    def level(self) -> str:
        """Sec. 3.4's name for ``rule`` (``"thesis"`` or ``"relaxed"``)."""
        return self.rule

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form.

        Keys: ``t, target, robot, obstacle, point (= P), involved, rule, n_candidates,
        n_feasible, reached_t`` and the stage's ``detail`` keys (transport adds
        ``centroid``; repositioning ``level, from_obstacle, candidates, feasible``).
        """
        out: dict[str, Any] = {
            "t": float(self.t),
            "target": [float(x) for x in self.target],
            "robot": self.robot,
            "obstacle": self.obstacle,
            "point": [float(x) for x in self.source_point],
            "involved": list(self.involved),
            "rule": self.rule,
            "n_candidates": int(self.n_candidates),
            "n_feasible": int(self.n_feasible),
            "reached_t": None if self.reached_t is None else float(self.reached_t),
        }
        out.update(jsonable(self.detail))
        return out


@dataclass(frozen=True)
class Violation:
    """One episode in which a monitor's margin stayed below ``-tol``.

    Attributes
    ----------
    monitor
        The monitor's name (``"clearance"``, ``"boundary"``, ``"balance"``).
    t_start, t_end
        First and last time of the episode, s.
    steps
        Number of steps in the episode.
    worst
        The smallest margin in the episode (< -tol), m.
    t_worst
        When it occurred, s.
    robot
        The robot responsible at the worst step (or ``None``).
    obstacles
        Labels of what it violated against at the worst step.
    message
        A sentence for logs.
    """

    monitor: str
    t_start: float
    t_end: float
    steps: int
    worst: float
    t_worst: float
    robot: RobotId | None
    obstacles: tuple[str, ...]
    message: str

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "monitor": self.monitor,
            "t_start": float(self.t_start),
            "t_end": float(self.t_end),
            "steps": int(self.steps),
            "worst": float(self.worst),
            "t_worst": float(self.t_worst),
            "robot": self.robot,
            "obstacles": list(self.obstacles),
            "message": self.message,
        }


@dataclass
class Trajectory:
    """Everything one run of :func:`mrs_convex.sim.simulate` did (module docstring).

    Attributes
    ----------
    robot
        Who the run's events name (a thesis number, or ``"mrs"``).
    robot_ids
        Thesis numbers of the rows of ``positions``.
    t, positions, centroid, heading, goal, nominal, command, total, forces, values
        Per-step arrays (module docstring).
    limits
        Each monitor's limit: ``margin(name) = values[name] - limits[name]``.
    safety_changed, safety_correction, safety_qp_time, safety_status
        The filter's per-step trace (``"off"`` where no filter ran).
    events
        What happened, in order.
    temporary_targets
        The temporary targets taken, in order.
    status
        :data:`RUN_STATUSES`.
    failure
        The failure record, or ``None``.
    filtered
        Whether a safety filter was configured.
    monitors
        The monitor objects (not serialised); :meth:`violations` asks them who was
        responsible at a violating step.
    """

    robot: RobotId
    robot_ids: tuple[int, ...]
    t: FloatArray
    positions: FloatArray
    centroid: FloatArray
    heading: FloatArray
    goal: FloatArray
    nominal: FloatArray
    command: FloatArray
    total: FloatArray
    forces: dict[str, FloatArray]
    values: dict[str, FloatArray]
    limits: dict[str, float]
    safety_changed: NDArray[np.bool_]
    safety_correction: FloatArray
    safety_qp_time: FloatArray
    safety_status: list[str]
    events: list[Event]
    temporary_targets: list[TemporaryTarget]
    status: RunStatus
    failure: Failure | None
    filtered: bool
    monitors: tuple[Any, ...] = field(default=(), repr=False)
    #: Per-step motion log of a dynamic run (``accel`` m/s^2, ``friction_use``
    #: |a|/(mu g), ``zmp_margin`` m, ``drive_use`` |a|/a_drive); empty when kinematic.
    dynamics: dict[str, FloatArray] = field(default_factory=dict)

    # -- simple views --------------------------------------------------------------------
    @property
    def success(self) -> bool:
        """True when the goal was reached (``status == "reached"``)."""
        return self.status == "reached"

    @property
    def steps(self) -> int:
        """Number of recorded rows T."""
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Simulated length, s."""
        return float(self.t[-1] - self.t[0]) if self.t.size else 0.0

    @property
    def magnitude(self) -> FloatArray:
        """(T,) |total|, the force magnitude of Fig. 3.9-3.10 / 4.3 / 5.4, m/s."""
        return np.linalg.norm(self.total, axis=1)

    @property
    def escapes(self) -> int:
        """Number of temporary targets taken."""
        return len(self.temporary_targets)

    def events_of(self, kind: str) -> list[Event]:
        """The events of one kind, in order."""
        return [e for e in self.events if e.kind == kind]

    # -- margins -------------------------------------------------------------------------
    def margin(self, name: str) -> FloatArray:
        """(T,) ``values[name] - limits[name]``, m (>= 0 is safe)."""
        if name not in self.values:
            raise InvalidInputError(
                f"no monitor {name!r} in this trajectory; monitors: {sorted(self.values)}"
            )
        return self.values[name] - self.limits[name]

    def min_margin(self, name: str) -> float:
        """Smallest margin of monitor ``name`` over the run, m (``inf`` if never finite)."""
        m = self.margin(name)
        return float(np.min(m)) if m.size else math.inf

    def violations(self, tol: float = 1e-9) -> list[Violation]:
        """Episodes in which a monitor's margin fell below ``-tol``, in time order.

        Consecutive violating steps form one episode; the monitor names the robot and
        the obstacles at the episode's worst step.
        """
        out: list[Violation] = []
        for mon in self.monitors:
            m = self.margin(mon.name)
            bad = m < -tol
            if not np.any(bad):
                continue
            idx = np.flatnonzero(bad)
            splits = np.flatnonzero(np.diff(idx) > 1) + 1
            for run in np.split(idx, splits):
                k = int(run[np.argmin(m[run])])
                robot, obstacles, message = mon.explain(
                    self.positions[k], self.centroid[k], float(self.t[k])
                )
                out.append(
                    Violation(
                        monitor=mon.name,
                        t_start=float(self.t[run[0]]),
                        t_end=float(self.t[run[-1]]),
                        steps=int(run.size),
                        worst=float(m[k]),
                        t_worst=float(self.t[k]),
                        robot=robot,
                        obstacles=obstacles,
                        message=message,
                    )
                )
        out.sort(key=lambda v: v.t_start)
        return out

    # -- serialisation -------------------------------------------------------------------
    def arrays(self) -> dict[str, Any]:
        """Every per-step array by its name (``forces.*`` and ``values.*`` flattened)."""
        out: dict[str, Any] = {
            "t": self.t,
            "positions": self.positions,
            "centroid": self.centroid,
            "heading": self.heading,
            "goal": self.goal,
            "nominal": self.nominal,
            "command": self.command,
            "total": self.total,
            "magnitude": self.magnitude,
            "safety_changed": self.safety_changed,
            "safety_correction": self.safety_correction,
            "safety_qp_time": self.safety_qp_time,
            "safety_status": np.asarray(self.safety_status, dtype=object),
        }
        out.update({f"forces.{k}": v for k, v in self.forces.items()})
        out.update({f"values.{k}": v for k, v in self.values.items()})
        out.update({f"dynamics.{k}": v for k, v in self.dynamics.items()})
        return out

    def summary(self) -> dict[str, Any]:
        """Scalars: status, failure, steps, duration, escapes, minimum margins."""
        return {
            "robot": self.robot,
            "status": self.status,
            "success": self.success,
            "failure": None if self.failure is None else self.failure.as_dict(),
            "steps": self.steps,
            "t0": float(self.t[0]) if self.t.size else None,
            "t_end": float(self.t[-1]) if self.t.size else None,
            "escapes": self.escapes,
            "filtered": self.filtered,
            "min_margins": {k: self.min_margin(k) for k in self.values},
            "limits": dict(self.limits),
        }

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-able form: :meth:`summary`, events, temporary targets, and (when
        ``arrays``) every per-step array under its name (non-finite numbers as null)."""
        out = self.summary()
        out["robot_ids"] = list(self.robot_ids)
        out["events"] = [e.as_dict() for e in self.events]
        out["temporary_targets"] = [tt.as_dict() for tt in self.temporary_targets]
        if arrays:
            out["arrays"] = {
                k: (list(v) if k == "safety_status" else v) for k, v in self.arrays().items()
            }
        return jsonable(out)
