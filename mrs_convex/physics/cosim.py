"""Co-simulation: the stages' controllers read the object's pose from MuJoCo every step.

The kinematic kernel (:func:`mrs_convex.sim.simulate`) asks a *state source* for the
state at every step and hands it the command it applied
(:class:`~mrs_convex.sim.loop.StateSource`). :class:`CoSimulation` is one MuJoCo world
(a :class:`~mrs_convex.physics.model.SlabScene`) carried through every stage of a run;
its two factories give the stages their state sources:

* :meth:`CoSimulation.transport_source` (ch. 4): the stage's robots are SUPPORT and move
  with the commanded common velocity, ``q <- q + u dt`` (the deadbeat servo lands each
  robot body on that path, a constant velocity over the step, as the kinematic model
  integrates it); every other robot of the world is LOWERED and stands still (a failed
  robot is lowered once transport resumes, as the replay model has it). The object is
  the free slab: ``state()`` returns the robots' positions and the object's *measured*
  centroid c_o and yaw.
* :meth:`CoSimulation.mover_source` (Sec. 3.3-3.6): the mover is SLIDE (it moves under
  the object without friction while still supporting, as the thesis has it), the other
  listed robots SUPPORT and still (robots that failed now keep supporting until the
  transport resumes), unlisted robots LOWERED. The object is at rest, its pose measured.

How the robots' spots follow the object
    Pure: the robots move rigidly with the one common velocity the controller (and the
    safety filter) chose; no per-robot correction is added. The loop is closed through
    the *measured* pose: Eq. 4.1 attracts the measured c_o to the goal, each robot's
    spot at the goal (rho_att of Eq. 4.2) is ``q_i + (c_d - c_o)`` with c_o measured, so
    the targets follow the object when it slips, and a leg succeeds only when the
    measured c_o is within ``goal_tol`` of the goal. Why pure: a per-robot correction
    would move robots with velocities the safety filter never checked (its transport
    rows certify one common velocity against obstacles and the object's acceleration),
    and the slip it would correct is millimetres under acceleration-limited motion while
    the supports' balance margin is decimetres (PHYSICS.md); a slip large enough to
    matter is reported (and a fall ends the stage: :class:`FallMonitor`).

Per step (one row per kinematic step of every stage, at the stage's times) the world
records the measured c_o, the c_o the rigid model assumes, and from the engine:

slip
    |c_o measured - c_o assumed|, m, where c_o assumed is the measured c_o at the start
    of the stage plus the common displacement of the carrying robots since then (zero
    in repositioning: the object should not move). The controller never sees the
    assumed value; it is the kinematic model's claim, kept to show what physics changed.
tilt, yaw, drop, lost
    As :mod:`mrs_convex.physics.replay` defines them (degrees; m; supports whose top is
    more than ``contact_tol`` below the object or outside its footprint).
fell
    Tilt above ``fall_tilt`` or drop above ``fall_drop`` (:class:`ReplayThresholds`).

The verdict (:meth:`CoSimReport.verdict`) uses the replay's thresholds: ``"holds"``
(slip <= 1 cm, tilt <= 0.5 deg, no fall), ``"slips"``, ``"tilts"`` or ``"fell"``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..events import Failure, RobotId
from ..exceptions import InvalidInputError, MrsConvexError
from ..geometry import ConvexPolygon, as_points, hull_margin
from ..params import DynamicsParams
from ..sim.loop import State
from ..sim.monitors import Monitor
from ..util import jsonable
from .model import PhysicsSettings, SlabScene, require_mujoco
from .record import LOWERED, SLIDE, SUPPORT
from .replay import ReplayThresholds

__all__ = [
    "CoSimReport",
    "CoSimulation",
    "FallMonitor",
    "MoverSource",
    "TransportSource",
    "co_simulation",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: A stage's robots must be where the world has them (m): the kinematic record and the
#: engine agree to the servo's precision, so a larger gap is a caller's mistake.
_POSITION_TOL = 1e-6


def co_simulation(physics: Any, *, r: float = 0.1, **kwargs: Any) -> CoSimulation | None:
    """The world a ``physics=`` keyword asks for: ``None`` for ``"none"``.

    ``"mujoco"`` builds a :class:`CoSimulation` (``r`` and ``kwargs`` are passed on);
    a :class:`CoSimulation` is returned as it is.

    Raises
    ------
    DependencyError
        ``"mujoco"`` without MuJoCo installed (before anything runs).
    InvalidInputError
        Any other value.
    """
    if physics is None or physics == "none":
        return None
    if isinstance(physics, CoSimulation):
        return physics
    if physics == "mujoco":
        return CoSimulation(r=r, **kwargs)
    raise InvalidInputError(
        f"physics must be 'none', 'mujoco' or a physics.CoSimulation, got {physics!r}"
    )


@dataclass
class _Rows:
    t: list[float] = field(default_factory=list)
    stage: list[int] = field(default_factory=list)
    measured: list[FloatArray] = field(default_factory=list)
    assumed: list[FloatArray] = field(default_factory=list)
    slip: list[float] = field(default_factory=list)
    tilt: list[float] = field(default_factory=list)
    yaw: list[float] = field(default_factory=list)
    drop: list[float] = field(default_factory=list)
    lost: list[int] = field(default_factory=list)
    fell: list[bool] = field(default_factory=list)


class CoSimulation:
    """One MuJoCo world carried through the stages of a run (see the module docstring).

    Parameters
    ----------
    r
        Radius of the robots' supporting tops, m (Table 2.1).
    dynamics, settings, thresholds
        :class:`~mrs_convex.params.DynamicsParams` (object mass, centre-of-mass height,
        friction), :class:`PhysicsSettings`, :class:`ReplayThresholds` (defaults if
        ``None``).

    The scene is built by :meth:`start` (the object and every robot of the run, all
    SUPPORT, at rest) or, for a single stage, by the first source a stage asks for.

    Raises
    ------
    DependencyError
        MuJoCo is not installed.
    """

    def __init__(
        self,
        *,
        r: float = 0.1,
        dynamics: DynamicsParams | None = None,
        settings: PhysicsSettings | None = None,
        thresholds: ReplayThresholds | None = None,
    ) -> None:
        self._mujoco = require_mujoco()
        self.r = r
        self.dynamics = DynamicsParams() if dynamics is None else dynamics
        self.settings = PhysicsSettings() if settings is None else settings
        self.thresholds = ReplayThresholds() if thresholds is None else thresholds
        if not isinstance(self.thresholds, ReplayThresholds):
            raise InvalidInputError(f"thresholds must be a ReplayThresholds, got {thresholds!r}")
        self.scene: SlabScene | None = None
        self.robot_ids: tuple[int, ...] = ()
        self.q = np.zeros((0, 2))
        self.rows = _Rows()
        self.stages: list[tuple[str, int]] = []  # (label, first row)
        self._index: dict[int, int] = {}
        self._com_rest = self.settings.top_height + self.dynamics.com_height
        self._cos_fall = math.cos(math.radians(self.thresholds.fall_tilt))
        self.fallen = False
        self.fall_margin = math.inf
        self._last: tuple[FloatArray, float] | None = None  # (c_o, yaw) of the last record

    # -- building -----------------------------------------------------------------------
    @property
    def started(self) -> bool:
        """Whether the scene exists."""
        return self.scene is not None

    def start(
        self, polygon: ConvexPolygon, positions: ArrayLike, robot_ids: Sequence[int] | None = None
    ) -> None:
        """Build the scene: the object over its centroid on ``positions`` (all SUPPORT).

        Raises
        ------
        MrsConvexError
            The world was started already.
        """
        if self.scene is not None:
            raise MrsConvexError("CoSimulation.start: the world was started already")
        q = as_points(positions, "positions", allow_empty=False)
        ids = tuple(range(1, q.shape[0] + 1)) if robot_ids is None else tuple(robot_ids)
        if len(ids) != q.shape[0] or len(set(ids)) != len(ids):
            raise InvalidInputError(f"robot_ids {list(ids)} do not match {q.shape[0]} robots")
        self.scene = SlabScene(polygon, q.shape[0], self.r, self.dynamics, self.settings)
        self.robot_ids = ids
        self._index = {k: i for i, k in enumerate(ids)}
        self.q = q.copy()
        self.scene.reset(polygon.centroid, q, np.full(q.shape[0], SUPPORT, dtype=np.int8))

    def _rows_of(self, robot_ids: Sequence[int], positions: FloatArray) -> NDArray[np.intp]:
        missing = [k for k in robot_ids if k not in self._index]
        if missing:
            raise InvalidInputError(f"robots {missing} are not in the co-simulated world")
        rows = np.array([self._index[k] for k in robot_ids], dtype=np.intp)
        gap = float(np.max(np.linalg.norm(self.q[rows] - positions, axis=1)))
        if gap > _POSITION_TOL:
            raise InvalidInputError(
                f"the stage's robots are {gap:.3g} m from where the co-simulated world has "
                "them (a stage must start where the previous one ended)"
            )
        return rows

    # -- measuring ----------------------------------------------------------------------
    def _pose(self) -> tuple[FloatArray, float, float, float]:
        assert self.scene is not None
        pos, rot = self.scene.object_pose()
        tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(rot[2, 2])))))
        yaw = math.atan2(float(rot[1, 0]), float(rot[0, 0]))
        drop = self._com_rest - float(self.scene.data.xipos[self.scene.object_body][2])
        return pos[:2].copy(), yaw, tilt, drop

    def _record(self, t: float, assumed: FloatArray, expected: NDArray[np.bool_]) -> None:
        assert self.scene is not None
        c, yaw, tilt, drop = self._pose()
        self._last = (c, yaw)
        gap, inside = self.scene.support_gaps()
        th = self.thresholds
        lost = int(np.sum(expected & ((gap > th.contact_tol) | ~inside)))
        fell = math.cos(math.radians(tilt)) < self._cos_fall or drop > th.fall_drop
        r = self.rows
        r.t.append(float(t))
        r.stage.append(len(self.stages) - 1)
        r.measured.append(c)
        r.assumed.append(np.array(assumed, dtype=float))
        r.slip.append(float(np.hypot(*(c - assumed))))
        r.tilt.append(tilt)
        r.yaw.append(math.degrees(yaw))
        r.drop.append(drop)
        r.lost.append(lost)
        r.fell.append(bool(fell))
        self.fallen = self.fallen or bool(fell)
        # the fall monitor's value, m: both terms are zero at the replay's fall thresholds
        self.fall_margin = min(
            th.fall_drop - drop, th.fall_drop * (th.fall_tilt - tilt) / th.fall_tilt
        )

    def measured_state(self, rows: NDArray[np.intp]) -> State:
        """The robots ``rows`` as the world has them and the object's measured c_o, yaw.

        ``heading`` here is the yaw since the world started (rad); a stage's source
        reports it since the stage started.

        The pose is the one recorded after the engine's last step (nothing moved since).
        """
        c, yaw = self._pose()[:2] if self._last is None else self._last
        return State(self.q[rows].copy(), c.copy(), yaw)

    def _step(self, q_to: FloatArray, state: NDArray[np.int8], dt: float) -> None:
        assert self.scene is not None
        steps = max(1, round(dt / self.settings.timestep))
        self.scene.advance(self.q, q_to, state, steps)
        self.q = q_to

    # -- the stages' sources -------------------------------------------------------------
    def transport_source(
        self,
        polygon: ConvexPolygon,
        positions: ArrayLike,
        robot_ids: Sequence[int],
        t0: float,
        label: str = "transport",
    ) -> TransportSource:
        """The state source of a transport leg (module docstring); starts the world if needed."""
        q = as_points(positions, "positions", allow_empty=False)
        if self.scene is None:
            self.start(polygon, q, robot_ids)
        return TransportSource(self, self._rows_of(robot_ids, q), float(t0), label)

    def mover_source(
        self,
        polygon: ConvexPolygon,
        positions: ArrayLike,
        row: int,
        robot_ids: Sequence[int],
        t0: float,
        label: str | None = None,
    ) -> MoverSource:
        """The state source of one repositioning move (module docstring)."""
        q = as_points(positions, "positions", allow_empty=False)
        if self.scene is None:
            self.start(polygon, q, robot_ids)
        rows = self._rows_of(robot_ids, q)
        name = label or f"reposition robot {list(robot_ids)[row]}"
        return MoverSource(self, rows, int(row), float(t0), name)

    def check_start(
        self, polygon: ConvexPolygon, positions: ArrayLike, robot_ids: Sequence[int], t: float
    ) -> Failure | None:
        """Whether a stage can start from the measured object: a failure record, or ``None``.

        The rigid model keeps the formation fixed under the object; in the engine the
        object slips against the robots, so the next stage may find a robot no longer
        under the (measured) object -- e.g. a robot of an Eq. 2.8 formation on the
        boundary after a few millimetres of slip -- or c_o outside the supports' hull.
        The kinematic stages reject such a start as bad input; a co-simulated run
        reports it as what happened: failure ``"left_object"`` or ``"tipped"``.
        """
        q = as_points(positions, "positions", allow_empty=False)
        ids = list(robot_ids)
        d = np.min(polygon.signed_distances(q), axis=1)
        if np.any(d < -1e-9):
            i = int(np.argmin(d))
            return Failure(
                "left_object",
                t,
                ids[i],
                (),
                f"co-simulated: the object slipped against the formation; robot {ids[i]} "
                f"is {-d[i] * 1000:.1f} mm outside the measured object, so the next stage "
                "cannot start",
            )
        depth = hull_margin(polygon.centroid, q)
        if depth < -1e-9:
            return Failure(
                "tipped",
                t,
                None,
                (),
                f"co-simulated: the measured c_o is {-depth * 1000:.1f} mm outside the "
                "supports' hull, so the next stage cannot start",
            )
        return None

    def monitors(self) -> tuple[Monitor, ...]:
        """The monitors a co-simulated stage adds: :class:`FallMonitor`."""
        return (FallMonitor(self),)

    # -- the record ---------------------------------------------------------------------
    def report(self) -> CoSimReport:
        """Everything recorded so far, with the verdict."""
        r = self.rows
        t = np.asarray(r.t, dtype=float)
        stages = []
        for i, (label, first) in enumerate(self.stages):
            last = self.stages[i + 1][1] if i + 1 < len(self.stages) else len(r.t)
            stages.append((label, first, last))
        return CoSimReport(
            t=t,
            stage=np.asarray(r.stage, dtype=int),
            stage_labels=tuple(s[0] for s in stages),
            stage_spans=tuple((s[1], s[2]) for s in stages),
            measured=np.asarray(r.measured, dtype=float).reshape(-1, 2),
            assumed=np.asarray(r.assumed, dtype=float).reshape(-1, 2),
            slip=np.asarray(r.slip, dtype=float),
            tilt=np.asarray(r.tilt, dtype=float),
            yaw=np.asarray(r.yaw, dtype=float),
            drop=np.asarray(r.drop, dtype=float),
            lost=np.asarray(r.lost, dtype=int),
            fell=np.asarray(r.fell, dtype=bool),
            thresholds=self.thresholds,
            dynamics=self.dynamics,
            settings=self.settings,
            physics_steps=0 if self.scene is None else self.scene.steps,
            mujoco_version=str(self._mujoco.__version__),
        )


class _Source:
    """Shared part of the two sources: the world, its rows, the stage's record."""

    def __init__(self, world: CoSimulation, rows: NDArray[np.intp], t0: float, label: str):
        self.world = world
        self.rows = rows
        self.t = t0
        n = world.q.shape[0]
        self.states = np.full(n, LOWERED, dtype=np.int8)
        self.states[rows] = SUPPORT
        self.expected = self.states != LOWERED
        world.stages.append((label, len(world.rows.t)))
        start = world.measured_state(rows)
        self.c_start = start.centroid
        self.yaw_start = start.heading
        self.shift = np.zeros(2)
        world._record(t0, self.c_start, self.expected)

    def state(self) -> State:
        """The measured state; ``heading`` is the object's yaw since the stage started.

        (The stage's polygon is the object at its start, so its rotation is measured
        from there: ``TransportResult.polygon_at`` turns the polygon by it.)
        """
        st = self.world.measured_state(self.rows)
        turn = math.remainder(st.heading - self.yaw_start, math.tau)
        return State(st.positions, st.centroid, turn)


class TransportSource(_Source):
    """A transport leg in MuJoCo (``sim.StateSource``): robots follow the common velocity."""

    def advance(self, command: FloatArray, dt: float) -> None:
        """Move the stage's robots by ``command dt`` (constant velocity), step the engine."""
        u = np.asarray(command, dtype=float).reshape(2)
        w = self.world
        q_to = w.q.copy()
        q_to[self.rows] += u * dt
        w._step(q_to, self.states, dt)
        self.t += dt
        self.shift = self.shift + u * dt
        w._record(self.t, self.c_start + self.shift, self.expected)


class MoverSource(_Source):
    """One repositioning move in MuJoCo: the mover SLIDEs, the others SUPPORT and stand."""

    def __init__(
        self, world: CoSimulation, rows: NDArray[np.intp], row: int, t0: float, label: str
    ) -> None:
        super().__init__(world, rows, t0, label)
        self.mover = int(rows[row])
        self.states[self.mover] = SLIDE

    def advance(self, command: FloatArray, dt: float) -> None:
        """Move the mover by ``command dt`` (its row of the world), step the engine."""
        u = np.asarray(command, dtype=float).reshape(2)
        w = self.world
        q_to = w.q.copy()
        q_to[self.mover] += u * dt
        w._step(q_to, self.states, dt)
        self.t += dt
        w._record(self.t, self.c_start, self.expected)


class FallMonitor(Monitor):
    """Fatal: the co-simulated object fell (tilt > ``fall_tilt`` or drop > ``fall_drop``).

    The value is the engine's last measurement, ``min(fall_drop - drop, fall_drop
    (fall_tilt - tilt) / fall_tilt)`` m, zero at either fall threshold; limit 0.
    """

    name = "physics_fall"
    kind = "object_fell"

    def __init__(self, world: CoSimulation) -> None:
        super().__init__(0.0, fatal=True, tol=0.0)
        self.world = world

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        return float(self.world.fall_margin)

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[RobotId | None, tuple[str, ...], str]:
        r = self.world.rows
        when = "" if t is None else f" at t = {t:.3f} s"
        return (
            None,
            (),
            f"the object fell in MuJoCo{when} (tilt {r.tilt[-1]:.1f} deg, drop "
            f"{r.drop[-1] * 100:.1f} cm, slip {r.slip[-1] * 1000:.0f} mm from where the "
            "rigid model carries it)",
        )


@dataclass
class CoSimReport:
    """The co-simulation's per-step record and verdict (:meth:`CoSimulation.report`).

    Arrays share the first axis R (one row per kinematic step of every stage, a stage's
    first row at its start). ``measured`` is c_o as the controller saw it, ``assumed``
    where the rigid model would have carried it; ``slip`` is their distance (m),
    ``tilt``/``yaw`` deg, ``drop`` m, ``lost`` the number of supports lost, ``fell``.
    """

    t: FloatArray
    stage: NDArray[np.int_]
    stage_labels: tuple[str, ...]
    stage_spans: tuple[tuple[int, int], ...]
    measured: FloatArray
    assumed: FloatArray
    slip: FloatArray
    tilt: FloatArray
    yaw: FloatArray
    drop: FloatArray
    lost: NDArray[np.int_]
    fell: NDArray[np.bool_]
    thresholds: ReplayThresholds
    dynamics: DynamicsParams
    settings: PhysicsSettings
    physics_steps: int
    mujoco_version: str

    @property
    def max_slip(self) -> float:
        """Largest slip, m (0 with no rows)."""
        return float(np.max(self.slip)) if self.slip.size else 0.0

    @property
    def max_tilt(self) -> float:
        """Largest tilt, deg."""
        return float(np.max(self.tilt)) if self.tilt.size else 0.0

    @property
    def fell_at(self) -> float | None:
        """Time of the first fallen row, s, or ``None``."""
        k = np.flatnonzero(self.fell)
        return float(self.t[k[0]]) if k.size else None

    @property
    def verdict(self) -> str:
        """``"fell"``, ``"slips"`` (> 1 cm), ``"tilts"`` (> 0.5 deg) or ``"holds"``."""
        th = self.thresholds
        if self.fell_at is not None:
            return "fell"
        if self.max_slip > th.slip:
            return "slips"
        if self.max_tilt > th.tilt:
            return "tilts"
        return "holds"

    def stage_rows(self) -> list[dict[str, Any]]:
        """Per stage: label, times, largest slip (m) and tilt (deg), supports lost, fall."""
        out = []
        for label, (a, b) in zip(self.stage_labels, self.stage_spans, strict=True):
            if b <= a:
                continue
            sl = slice(a, b)
            k = np.flatnonzero(self.fell[sl])
            out.append(
                {
                    "stage": label,
                    "t0": float(self.t[a]),
                    "t1": float(self.t[b - 1]),
                    "max_slip": float(np.max(self.slip[sl])),
                    "max_tilt": float(np.max(self.tilt[sl])),
                    "max_lost": int(np.max(self.lost[sl])),
                    "fell_at": float(self.t[a + k[0]]) if k.size else None,
                }
            )
        return out

    def summary(self) -> str:
        """A few lines: the verdict and the per-stage table."""
        th = self.thresholds
        lines = [
            f"co-simulated in MuJoCo {self.mujoco_version}: {self.verdict} (slip "
            f"{self.max_slip * 1e3:.1f} mm, tilt {self.max_tilt:.3f} deg"
            + ("" if self.fell_at is None else f", fell at t = {self.fell_at:.3f} s")
            + f"; thresholds slip {th.slip * 1e3:g} mm, tilt {th.tilt:g} deg, no fall)",
        ]
        for row in self.stage_rows():
            fall = "" if row["fell_at"] is None else f"  FELL at {row['fell_at']:.3f} s"
            lines.append(
                f"  {row['stage']:<34} {row['t0']:8.3f} {row['t1']:8.3f} s  slip "
                f"{row['max_slip'] * 1e3:8.2f} mm  tilt {row['max_tilt']:7.3f} deg{fall}"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (per-step arrays at full resolution)."""
        return jsonable(
            {
                "mode": "mujoco",
                "verdict": self.verdict,
                "max_slip": self.max_slip,
                "max_tilt": self.max_tilt,
                "fell_at": self.fell_at,
                "stages": self.stage_rows(),
                "thresholds": self.thresholds.as_dict(),
                "dynamics": self.dynamics.as_dict(),
                "settings": self.settings.as_dict(),
                "physics_steps": self.physics_steps,
                "mujoco_version": self.mujoco_version,
                "t": self.t,
                "stage": self.stage,
                "centroid_measured": self.measured,
                "centroid_assumed": self.assumed,
                "slip": self.slip,
                "tilt": self.tilt,
                "yaw": self.yaw,
                "drop": self.drop,
                "lost": self.lost,
            }
        )
