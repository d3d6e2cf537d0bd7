"""Monitors: a measured value per step and a violation record (beyond the thesis).

A monitor reads the team's state -- ``positions`` (n, 2) of every robot and the object's
``centroid`` (2,) -- and returns one number, m. Its margin is ``value - limit``
(>= 0 is safe). The loop records the value of every monitor at every step; a *fatal*
monitor whose margin falls below ``-tol`` ends the run with a :class:`Failure` of the
monitor's kind. :meth:`Trajectory.violations` asks the same objects who was responsible.

* :class:`Clearance` -- centre distance from the moving robots to fixed obstacle
  centres (environment obstacles, failed robots, waiting robots), limit rho_c (Eq. 3.8's
  collision range): kind ``"collision"``;
* :class:`Boundary` -- inward distance from the moving robots to the object's edges
  (Eq. 2.8 keeps them under the object), limit 0: kind ``"left_object"``;
* :class:`Balance` -- depth of c_o inside the convex hull of the supports (fixed supports
  plus the moving robots), limit 0 (the object tips below): kind ``"tipped"``.

Every measurement is one numpy expression over robots x obstacles (no Python loop over
obstacles). Later monitors (acceleration, friction, ZMP) go in this file, one class each.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..balance import support_margin
from ..events import RobotId
from ..geometry import ConvexPolygon, as_points

__all__ = ["Balance", "Boundary", "Clearance", "Monitor"]

FloatArray = NDArray[np.float64]


class Monitor:
    """Base class: ``measure(positions, centroid) -> float`` and ``explain``.

    Attributes
    ----------
    name
        Key of the value in :attr:`Trajectory.values`.
    limit
        The value below which the state is unsafe, m.
    kind
        Failure kind of a violation (:data:`mrs_convex.events.FAILURE_KINDS`).
    fatal
        A violation ends the run.
    tol
        Slack of the fatal test: the run fails when ``value < limit - tol``.
    """

    name = "monitor"
    kind = "collision"

    def __init__(self, limit: float, *, fatal: bool = True, tol: float = 1e-9) -> None:
        self.limit = float(limit)
        self.fatal = bool(fatal)
        self.tol = float(tol)

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        """The monitored value at one state, m."""
        raise NotImplementedError

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[RobotId | None, tuple[str, ...], str]:
        """(robot, obstacles involved, message) at a violating state (at time ``t``)."""
        raise NotImplementedError


class Clearance(Monitor):
    """Smallest centre distance from the moving robots to fixed obstacle centres.

    Parameters
    ----------
    obstacles
        (m, 2) centres, m.
    labels
        Their labels.
    rows
        Rows of ``positions`` that move (and must keep clear).
    robot_ids
        Thesis numbers of all rows.
    limit
        The collision range rho_c, m.
    """

    name = "clearance"
    kind = "collision"

    def __init__(
        self,
        obstacles: ArrayLike,
        labels: Sequence[str],
        rows: Sequence[int],
        robot_ids: Sequence[int],
        limit: float,
        *,
        fatal: bool = True,
        tol: float = 1e-9,
    ) -> None:
        super().__init__(limit, fatal=fatal, tol=tol)
        self.obstacles = as_points(obstacles, "obstacles")
        self.labels = list(labels)
        self.rows = np.asarray(rows, dtype=np.intp)
        self.robot_ids = list(robot_ids)

    def _dist(self, positions: FloatArray) -> FloatArray:
        q = positions[self.rows]
        return np.linalg.norm(q[:, None, :] - self.obstacles[None, :, :], axis=-1)

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        if self.obstacles.shape[0] == 0:
            return math.inf
        return float(np.min(self._dist(positions)))

    def nearest(self, positions: FloatArray) -> tuple[int, int, float]:
        """(row index into ``rows``, obstacle index, distance) of the closest pair."""
        d = self._dist(positions)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        return int(i), int(j), float(d[i, j])

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[RobotId | None, tuple[str, ...], str]:
        if self.obstacles.shape[0] == 0:
            return None, (), "no obstacles"
        i, j, d = self.nearest(positions)
        robot = self.robot_ids[int(self.rows[i])]
        return (
            robot,
            (self.labels[j],),
            f"collision: robot {robot} collided with {self.labels[j]}{_at(t)}: centre "
            f"distance {d:.4f} m < rho_c = {self.limit:g} m",
        )


class Boundary(Monitor):
    """Smallest inward distance from the moving robots to the object's edges, m.

    ``polygon`` is the object at the start; it translates with ``centroid`` (the first
    centroid measured is its own).
    """

    name = "boundary"
    kind = "left_object"

    def __init__(
        self,
        polygon: ConvexPolygon,
        rows: Sequence[int],
        robot_ids: Sequence[int],
        *,
        limit: float = 0.0,
        fatal: bool = True,
        tol: float = 1e-9,
    ) -> None:
        super().__init__(limit, fatal=fatal, tol=tol)
        self.polygon = polygon
        self.c0 = polygon.centroid.copy()
        self.rows = np.asarray(rows, dtype=np.intp)
        self.robot_ids = list(robot_ids)

    def _distances(self, positions: FloatArray, centroid: FloatArray) -> FloatArray:
        q = positions[self.rows]
        shift = centroid - self.c0
        if np.any(shift != 0.0):
            q = q - shift  # the object translated by `shift`: measure in its start frame
        return np.atleast_1d(np.asarray(self.polygon.boundary_distance(q), dtype=float))

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        if self.rows.size == 1:  # the common case: one mover, the exact former call
            shift = centroid - self.c0
            q = positions[self.rows[0]]
            if np.any(shift != 0.0):
                q = q - shift
            return float(self.polygon.boundary_distance(q))
        return float(np.min(self._distances(positions, centroid)))

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[RobotId | None, tuple[str, ...], str]:
        d = self._distances(positions, centroid)
        i = int(np.argmin(d))
        robot = self.robot_ids[int(self.rows[i])]
        return (
            robot,
            (),
            f"robot {robot} left the object{_at(t)} ({-d[i]:.4f} m beyond the boundary)",
        )


class Balance(Monitor):
    """Depth of c_o inside the convex hull of the supports, m (negative: the object tips).

    ``supports`` are the fixed supports (the robots that do not move, failed ones
    included); the moving rows of ``positions`` are appended after them, so the hull is
    ``conv(supports + movers)`` (Sec. 3.5).
    """

    name = "balance"
    kind = "tipped"

    def __init__(
        self,
        supports: ArrayLike,
        rows: Sequence[int],
        robot_ids: Sequence[int],
        *,
        limit: float = 0.0,
        fatal: bool = True,
        tol: float = 1e-9,
    ) -> None:
        super().__init__(limit, fatal=fatal, tol=tol)
        self.supports = as_points(supports, "supports")
        self.rows = np.asarray(rows, dtype=np.intp)
        self.robot_ids = list(robot_ids)

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        return support_margin(centroid, np.vstack([self.supports, positions[self.rows]]))

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[RobotId | None, tuple[str, ...], str]:
        depth = self.measure(positions, centroid)
        movers = [self.robot_ids[int(r)] for r in self.rows]
        robot: RobotId | None = movers[0] if len(movers) == 1 else None
        who = f"robot {movers[0]}" if len(movers) == 1 else f"robots {movers}"
        return (
            robot,
            (),
            f"the object tipped{_at(t)} while {who} moved: its centroid lies {-depth:.4f} m "
            "outside the support polygon",
        )


def _at(t: float | None) -> str:
    return "" if t is None else f" at t={t:.3f} s"
