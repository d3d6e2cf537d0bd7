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
obstacles).

Motion monitors (dynamic runs, :mod:`mrs_convex.sim.dynamics`) read the step's applied
acceleration instead of the state; the loop feeds them through :meth:`MotionMonitor.
from_sample` and records them like the others (never fatal: the filter or the limiter
already enforces them; a value below the limit is a violation record):

* :class:`FrictionReserve` -- ``eta - |a| / (mu g)``, limit 0 (the object would slide
  beyond the designed friction use eta);
* :class:`ZmpMargin` -- depth of the zero-moment point ``c_o - (h/g) a`` in the support
  hull, m, limit 0 (the object tips below);
* :class:`DriveReserve` -- ``1 - |a| / a_drive``, limit 0 (beyond the drives).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..balance import monotone_chain, support_margin
from ..events import RobotId
from ..exceptions import InvalidInputError
from ..geometry import ConvexPolygon, as_points, edge_slack, pair_distances

__all__ = [
    "Balance",
    "Boundary",
    "Clearance",
    "DriveReserve",
    "FrictionReserve",
    "Monitor",
    "MotionMonitor",
    "ZmpMargin",
]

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
        #: every row, in order (transport): positions[rows] is positions itself
        self._all = bool(np.array_equal(self.rows, np.arange(self.rows.size)))
        self._one = int(self.rows[0]) if self.rows.size == 1 else None

    def _dist(self, positions: FloatArray) -> FloatArray:
        full = self._all and positions.shape[0] == self.rows.size
        q = positions if full else positions[self.rows]
        # = np.linalg.norm(q[:, None, :] - obstacles[None, :, :], axis=-1), shared with the
        # step's forces and filter rows
        return pair_distances(q, self.obstacles)[1]

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        if self.obstacles.shape[0] == 0:
            return math.inf
        if self._one is not None:  # one mover: the (m,) distances of _dist, fewer calls
            return float(pair_distances(positions[self._one], self.obstacles)[1].min())
        return float(self._dist(positions).min())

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
        self._nt = polygon.inward_normals.T  # ConvexPolygon.signed_distances, unvalidated
        self._off = polygon.offsets

    def _distances(self, positions: FloatArray, centroid: FloatArray) -> FloatArray:
        q = positions[self.rows]
        shift = centroid - self.c0
        if np.any(shift != 0.0):
            q = q - shift  # the object translated by `shift`: measure in its start frame
        return np.atleast_1d(np.asarray(self.polygon.boundary_distance(q), dtype=float))

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        if self.rows.size == 1:  # one mover: polygon.boundary_distance(q), same operations
            shift = centroid - self.c0
            q = positions[self.rows[0]]
            if shift[0] != 0.0 or shift[1] != 0.0:
                q = q - shift
            return float(edge_slack(q, self.polygon).min())  # q @ N.T - e, shared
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
        self._hull: _FixedHull | None = None
        self._c: tuple[float, float] | None = None

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        if self.rows.size == 1:
            c = (float(centroid[0]), float(centroid[1]))
            if self._c != c:  # the hull of the fixed supports, measured from c, once
                self._hull, self._c = _FixedHull.build(self.supports, c), c
            if self._hull is not None:
                q = positions[self.rows[0]]
                return self._hull.depth_with(float(q[0]), float(q[1]))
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


class MotionMonitor(Monitor):
    """A monitor of the step's motion (acceleration), not of the state (never fatal).

    ``from_sample((|a|, friction use, ZMP margin, drive use))`` is its value at a step;
    :meth:`explain` names the controlled robot(s) and the limit.
    """

    kind = "dynamics"
    index = 0
    what = "motion"

    def __init__(self, robot: RobotId, limit: float = 0.0) -> None:
        super().__init__(limit, fatal=False, tol=1e-9)
        self.robot = robot

    def from_sample(self, sample: tuple[float, float, float, float]) -> float:
        """The monitored value from :meth:`MotionModel.measure`'s tuple."""
        raise NotImplementedError

    def measure(self, positions: FloatArray, centroid: FloatArray) -> float:
        raise InvalidInputError(f"{self.name} measures a step's acceleration: use from_sample")

    def explain(
        self, positions: FloatArray, centroid: FloatArray, t: float | None = None
    ) -> tuple[RobotId | None, tuple[str, ...], str]:
        who = "the MRS" if self.robot == "mrs" else f"robot {self.robot}"
        return self.robot, (), f"{who} exceeded the {self.what} limit{_at(t)}"


class FrictionReserve(MotionMonitor):
    """``eta - |a| / (mu g)``: the friction use left before the designed limit."""

    name = "friction_reserve"
    what = "friction (|a| <= eta mu g)"

    def __init__(self, robot: RobotId, eta: float) -> None:
        super().__init__(robot)
        self.eta = float(eta)

    def from_sample(self, sample: tuple[float, float, float, float]) -> float:
        return self.eta - sample[1]


class ZmpMargin(MotionMonitor):
    """Depth of the zero-moment point in the support hull, m (transport)."""

    name = "zmp_margin"
    what = "tipping (ZMP inside the support hull)"

    def from_sample(self, sample: tuple[float, float, float, float]) -> float:
        return sample[2]


class DriveReserve(MotionMonitor):
    """``1 - |a| / a_drive``: the drive authority left."""

    name = "drive_reserve"
    what = "drive acceleration"

    def from_sample(self, sample: tuple[float, float, float, float]) -> float:
        return 1.0 - sample[3]


def _at(t: float | None) -> str:
    return "" if t is None else f" at t={t:.3f} s"


class _FixedHull:
    """conv(S + {q}) for fixed supports S and one moving point q, measured from c.

    The value is :func:`balance.support_margin` ``(c, S + [q])`` (the same per-edge
    expressions in the same floating-point operations), without rebuilding the hull each
    step: the hull H of S (counter-clockwise, collinear points dropped) and each edge's
    inward distance of c are computed once; at each step the edges of H that q sees
    (q strictly to their right) form one chain, which conv(S + {q}) replaces by the two
    edges H[i0] -> q -> H[i1 + 1]. A q that sees no edge lies in conv(S): the depth is
    that of H.
    """

    def __init__(self, hull: list[tuple[float, float]], c: tuple[float, float]) -> None:
        self.c = c
        self.h = hull
        k = len(hull)
        self.inside = [_edge_inside(hull[i], hull[(i + 1) % k], c) for i in range(k)]
        self.outside = [_edge_outside(hull[i], hull[(i + 1) % k], c) for i in range(k)]
        self.depth = _depth(self.inside, self.outside)

    @classmethod
    def build(cls, supports: FloatArray, c: tuple[float, float]) -> _FixedHull | None:
        pts = sorted({(float(x), float(y)) for x, y in supports})
        if len(pts) < 3:
            return None
        hull = monotone_chain(pts)
        return cls(hull, c) if len(hull) >= 3 else None

    def depth_with(self, qx: float, qy: float) -> float:
        h, k = self.h, len(self.h)
        # edges i (h[i] -> h[i+1]) that q sees: q strictly to their right (plain floats:
        # k is a handful, numpy's per-call cost would dominate)
        seen = [
            (h[(i + 1) % k][0] - h[i][0]) * (qy - h[i][1])
            - (h[(i + 1) % k][1] - h[i][1]) * (qx - h[i][0])
            < 0.0
            for i in range(k)
        ]
        if not any(seen):
            return self.depth
        starts = [i for i in range(k) if seen[i] and not seen[i - 1]]
        ends = [i for i in range(k) if seen[i] and not seen[(i + 1) % k]]
        if len(starts) != 1 or len(ends) != 1:  # pragma: no cover - not convex position
            return math.nan
        a, b, q = h[starts[0]], h[(ends[0] + 1) % k], (qx, qy)
        inside = [self.inside[i] for i in range(k) if not seen[i]]
        inside += [_edge_inside(a, q, self.c), _edge_inside(q, b, self.c)]
        if min(inside) >= 0.0:
            return min(inside)
        outside = [self.outside[i] for i in range(k) if not seen[i]]
        outside += [_edge_outside(a, q, self.c), _edge_outside(q, b, self.c)]
        return _depth(inside, outside)


def _edge_inside(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    ex, ey = b[0] - a[0], b[1] - a[1]
    return (ex * (c[1] - a[1]) - ey * (c[0] - a[0])) / math.sqrt(ex * ex + ey * ey)


def _edge_outside(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    ex, ey = b[0] - a[0], b[1] - a[1]
    ln2 = ex * ex + ey * ey
    t = min(1.0, max(0.0, ((c[0] - a[0]) * ex + (c[1] - a[1]) * ey) / ln2))
    return math.hypot(c[0] - a[0] - t * ex, c[1] - a[1] - t * ey)


def _depth(inside: list[float], outside: list[float]) -> float:
    m = min(inside)
    return m if m >= 0.0 else -min(outside)
