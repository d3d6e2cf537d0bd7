"""The motion record that the physics replay executes.

One small, self-contained description of *what the robots did*, independent of which
stage (or which future simulation kernel) produced it:

* ``t`` -- (T,) sample times, s, strictly increasing;
* ``robots`` -- (T, n, 2) the horizontal position of every robot at each sample, m;
* ``state`` -- (T, n) what each robot's top does over the interval that *starts* at the
  sample (:data:`SUPPORT`, :data:`SLIDE`, :data:`LOWERED`, see below);
* ``carried`` -- (T, 2) where the formation carries the object's centroid c_o (the
  kinematic model's object pose: the object translates rigidly with the robots), m;
* ``polygon`` -- the object at ``t[0]`` (its centroid is ``carried[0]``);
* ``stages`` -- the stages that make up the record (:class:`StageSpan`), consecutive
  stages sharing their boundary sample.

Robot states (what the package's kinematic model assumes, made physical):

``SUPPORT``
    The robot's top is raised under the object and grips it through friction (μ): it
    carries load and drags the object horizontally. Healthy robots during transport;
    waiting survivors and failed robots during a reconfiguration (thesis Sec. 3.3: a
    failed robot stays where it stopped, still supporting; the balance test of Sec. 3.5
    uses the hull of all supports, failed ones included).
``SLIDE``
    The robot's top is raised and carries load but without friction: the robot moves
    under the object without pushing it (thesis Sec. 3.3-3.6: the repositioning robot
    "keeps supporting" while it moves to its new spot).
``LOWERED``
    The top is lowered out of contact. A failed robot once the transport resumes: the
    kinematic model leaves it behind as an obstacle (``Obstacle("robot k", ...)``), it no
    longer supports (the transport stage checks the hull of the healthy robots only).

The adapters from today's stage results live in :mod:`mrs_convex.physics.adapters`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidInputError
from ..geometry import ConvexPolygon

__all__ = ["LOWERED", "SLIDE", "STATE_NAMES", "SUPPORT", "MotionRecord", "StageSpan"]

FloatArray = NDArray[np.float64]

#: Robot state codes of :attr:`MotionRecord.state`.
LOWERED, SUPPORT, SLIDE = 0, 1, 2
#: Human-readable names of the state codes.
STATE_NAMES: dict[int, str] = {LOWERED: "lowered", SUPPORT: "support", SLIDE: "slide"}

StageKind = Literal["transport", "reconfiguration", "transition", "motion"]


@dataclass(frozen=True)
class StageSpan:
    """One stage of a record: samples ``start`` .. ``end`` (both included).

    Attributes
    ----------
    kind
        ``"transport"``, ``"reconfiguration"``, ``"transition"`` (on the move) or
        ``"motion"`` (a hand-made record).
    label
        What to call it in reports (``"transport I -> II"``, ``"reconfiguration at
        waypoint II"``).
    start, end
        First and last sample index; the next stage starts at this stage's ``end``.
    """

    kind: str
    label: str
    start: int
    end: int


@dataclass(frozen=True, eq=False)
class MotionRecord:
    """Times, robot positions and states, and the carried object: what a replay runs.

    Attributes
    ----------
    t
        (T,) sample times, s, strictly increasing, T >= 2.
    robot_ids
        Thesis numbers of the robots, in column order.
    robots
        (T, n, 2) robot positions, m.
    state
        (T, n) int state codes (:data:`SUPPORT`, :data:`SLIDE`, :data:`LOWERED`); the
        state at sample k holds over the interval (t[k], t[k+1]].
    carried
        (T, 2) the object's centroid as the formation carries it, m.
    polygon
        The object at ``t[0]``; ``polygon.centroid`` equals ``carried[0]``.
    stages
        The stages (:class:`StageSpan`), covering samples 0 .. T-1 in order.
    r
        Robot radius, m (the supporting top; ``FormationParams.r``).
    """

    t: FloatArray
    robot_ids: tuple[int, ...]
    robots: FloatArray
    state: NDArray[np.int8]
    carried: FloatArray
    polygon: ConvexPolygon
    stages: tuple[StageSpan, ...]
    r: float = 0.1

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.shape[0] < 2 or not np.all(np.isfinite(t)):
            raise InvalidInputError(
                f"MotionRecord.t must be a finite 1-D array of at least 2 times, got shape "
                f"{t.shape}"
            )
        if np.any(np.diff(t) <= 0):
            k = int(np.argmin(np.diff(t)))
            raise InvalidInputError(
                f"MotionRecord.t must increase strictly; t[{k}] = {t[k]} >= t[{k + 1}] = {t[k + 1]}"
            )
        T = t.shape[0]
        ids = tuple(int(i) for i in self.robot_ids)
        n = len(ids)
        if n == 0 or len(set(ids)) != n:
            raise InvalidInputError(f"MotionRecord.robot_ids must be unique and non-empty: {ids}")
        q = np.asarray(self.robots, dtype=float)
        if q.shape != (T, n, 2) or not np.all(np.isfinite(q)):
            raise InvalidInputError(
                f"MotionRecord.robots must be a finite ({T}, {n}, 2) array, got shape {q.shape}"
            )
        s = np.asarray(self.state)
        if s.shape != (T, n) or not np.all(np.isin(s, (LOWERED, SUPPORT, SLIDE))):
            raise InvalidInputError(
                f"MotionRecord.state must be a ({T}, {n}) array of codes "
                f"{sorted(STATE_NAMES)} ({', '.join(STATE_NAMES.values())}), got shape {s.shape}"
            )
        c = np.asarray(self.carried, dtype=float)
        if c.shape != (T, 2) or not np.all(np.isfinite(c)):
            raise InvalidInputError(
                f"MotionRecord.carried must be a finite ({T}, 2) array, got shape {c.shape}"
            )
        if not isinstance(self.polygon, ConvexPolygon):
            raise InvalidInputError(
                f"MotionRecord.polygon must be a geometry.ConvexPolygon, got {self.polygon!r}"
            )
        if np.linalg.norm(self.polygon.centroid - c[0]) > 1e-6 * max(1.0, self.polygon.diameter):
            raise InvalidInputError(
                f"MotionRecord.polygon's centroid {self.polygon.centroid.tolist()} is not "
                f"carried[0] = {c[0].tolist()}"
            )
        r = self.r
        if isinstance(r, bool) or not isinstance(r, int | float) or not np.isfinite(r) or r <= 0:
            raise InvalidInputError(f"MotionRecord.r (robot radius) must be > 0, got {r!r}")
        spans = tuple(self.stages)
        if not spans or spans[0].start != 0 or spans[-1].end != T - 1:
            raise InvalidInputError(
                f"MotionRecord.stages must cover samples 0 .. {T - 1}, got {spans}"
            )
        for a, b in itertools.pairwise(spans):
            if b.start != a.end:
                raise InvalidInputError(
                    f"MotionRecord.stages: {b.label!r} starts at sample {b.start}, not where "
                    f"{a.label!r} ends ({a.end})"
                )
        for sp in spans:
            if not 0 <= sp.start < sp.end <= T - 1:
                raise InvalidInputError(f"MotionRecord.stages: empty or bad span {sp}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "robot_ids", ids)
        object.__setattr__(self, "robots", q)
        object.__setattr__(self, "state", s.astype(np.int8))
        object.__setattr__(self, "carried", c)
        object.__setattr__(self, "stages", spans)
        object.__setattr__(self, "r", float(r))

    @classmethod
    def single(
        cls,
        t: ArrayLike,
        robots: ArrayLike,
        polygon: ConvexPolygon,
        *,
        state: ArrayLike | int = SUPPORT,
        carried: ArrayLike | None = None,
        robot_ids: tuple[int, ...] | None = None,
        r: float = 0.1,
        label: str = "motion",
    ) -> MotionRecord:
        """A one-stage record, e.g. a hand-made path.

        ``carried`` defaults to the object moving rigidly with the robots' mean
        (``polygon.centroid + mean(robots[k]) - mean(robots[0])``): right for a rigid
        formation, where every robot moves by the same displacement.
        """
        q = np.asarray(robots, dtype=float)
        if q.ndim != 3 or q.shape[2] != 2:
            raise InvalidInputError(f"robots must have shape (T, n, 2), got {q.shape}")
        T, n = q.shape[:2]
        s = np.broadcast_to(np.asarray(state, dtype=np.int8), (T, n)).copy()
        if carried is None:
            shift = q.mean(axis=1) - q[0].mean(axis=0)
            carried = polygon.centroid + shift
        ids = tuple(range(1, n + 1)) if robot_ids is None else tuple(robot_ids)
        return cls(
            np.asarray(t, dtype=float),
            ids,
            q,
            s,
            np.asarray(carried, dtype=float),
            polygon,
            (StageSpan("motion", label, 0, T - 1),),
            r,
        )

    @property
    def n(self) -> int:
        """Number of robots."""
        return len(self.robot_ids)

    @property
    def duration(self) -> float:
        """Length of the record, s."""
        return float(self.t[-1] - self.t[0])

    def polygon_at(self, k: int) -> ConvexPolygon:
        """The object where the formation carries it at sample ``k``."""
        return self.polygon.translated(self.carried[k] - self.carried[0])
