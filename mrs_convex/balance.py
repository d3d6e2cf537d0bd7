"""Keeping the object balanced while the healthy robots reposition one by one (Sec. 3.5-3.6).

The object is balanced while its centroid c_o lies inside the support polygon: the convex
hull of every robot under it -- the failed robots (static supports) and the healthy
ones. A moving robot changes only the two edges of the support polygon at its vertex, so
its feasibility is decided against the line through its two *neighbours in the support
polygon* (:func:`reposition_feasible`):

* **same region** (Eq. 3.14: ``sign_rob`` and ``sign_tar`` equal and non-zero): feasible iff
  c_o is outside both triangles formed by the mover's current and new positions with each
  neighbour (Fig. 3.5; Fig. 3.12 is the infeasible case);
* **on the split line** (``sign_rob = sign_tar = 0``): feasible;
* **different regions**: feasible iff the other robots, failed ones included, balance the
  object alone (Fig. 3.6);
* a mover that is not a vertex of the support polygon does not shape it: the others
  balance the object alone, so it is feasible.

The thesis's test is sufficient for the straight move: if c_o is outside both triangles,
it lies in the triangle (neighbour, neighbour, new position), so it stays covered, and the
set of balanced mover positions is convex (:func:`geometry.balance_halfplanes`), so the
whole straight segment is balanced. The decision also reports the exact depths of c_o in
the support hull before and after the move (``margin_before``, ``margin_after``).

:class:`RepositionQueue` is the queue of Sec. 3.6: when the robot at the head cannot move,
the next one tries; a deferred robot retries after others moved; the queue is *stuck*
when every waiting robot was found infeasible since the last move (the failure the
thesis says can happen). :func:`plan_order` runs the queue with straight moves (no IAPF)
to predict the executed order.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError
from .geometry import as_point, as_points, convex_hull, hull_margin
from .util import finite_or_none

__all__ = [
    "BalanceDecision",
    "QueuePlan",
    "RepositionQueue",
    "monotone_chain",
    "plan_order",
    "reposition_feasible",
    "split_line_sign",
    "support_margin",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

#: Which branch of Sec. 3.5 decided.
BalanceCase = Literal[
    "no_move", "interior", "same_side", "triangle", "on_line", "others_alone", "different_sides"
]


def split_line_sign(point: ArrayLike, prev: ArrayLike, nxt: ArrayLike) -> float:
    """Eq. 3.14: the side of ``point`` w.r.t. the line through the mover's neighbours.

    .. math::
        \\text{sign} = (y_{i+1} - y_{i-1}) x + (x_{i-1} - x_{i+1}) y
                       + (x_{i+1} y_{i-1} - x_{i-1} y_{i+1})

    (Eq. 2.7 with the neighbours ``prev`` = q_{i-1} and ``nxt`` = q_{i+1}). Two points are
    in the same region when their values have the same sign. The value is twice the
    signed area of the triangle (point, q_{i+1}, q_{i-1}), m^2.
    """
    x, y = as_point(point, "point")
    xp, yp = as_point(prev, "prev")
    xn, yn = as_point(nxt, "nxt")
    return float((yn - yp) * x + (xp - xn) * y + (xn * yp - xp * yn))


def monotone_chain(pts: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """Convex hull of sorted, distinct ``(x, y)`` float pairs, counter-clockwise.

    Andrew's monotone chain on plain floats (collinear points dropped): the per-step
    hulls of :func:`support_margin` and the balance monitor have a handful of points, where
    this is several times faster than :func:`geometry.convex_hull` on arrays.
    """

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0.0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0.0:
            upper.pop()
        upper.append(p)
    return lower[:-1] + upper[:-1]


def support_margin(point: ArrayLike, supports: ArrayLike) -> float:
    """Depth of ``point`` (c_o) in the convex hull of ``supports``: the balance margin, m.

    The same quantity as :func:`geometry.hull_margin` (positive: distance to the hull
    boundary from inside; negative: minus the distance to the hull), computed with plain
    floats for the per-step check of the repositioning loop (a handful of points, called
    thousands of times). Degenerate hulls fall back to :func:`geometry.hull_margin`.
    """
    c = as_point(point, "point")
    pts = sorted({(float(x), float(y)) for x, y in as_points(supports, "supports")})
    if len(pts) < 3:
        return hull_margin(c, supports)

    hull = monotone_chain(pts)
    if len(hull) < 3:
        return hull_margin(c, supports)
    cx, cy = float(c[0]), float(c[1])
    inside = math.inf
    outside = math.inf
    for k in range(len(hull)):
        ax, ay = hull[k]
        bx, by = hull[(k + 1) % len(hull)]
        ex, ey = bx - ax, by - ay
        ln2 = ex * ex + ey * ey
        ln = math.sqrt(ln2)
        inside = min(inside, (ex * (cy - ay) - ey * (cx - ax)) / ln)
        t = min(1.0, max(0.0, ((cx - ax) * ex + (cy - ay) * ey) / ln2))
        outside = min(outside, math.hypot(cx - ax - t * ex, cy - ay - t * ey))
    return inside if inside >= 0.0 else -outside


def _in_triangle(p: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray, tol: float) -> bool:
    """Closed point-in-triangle test (tolerance ``tol`` in metres)."""

    def cross(o: FloatArray, u: FloatArray, v: FloatArray) -> float:
        return float((u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0]))

    area2 = cross(a, b, c)
    scale = max(float(np.linalg.norm(b - a)), float(np.linalg.norm(c - b)), 1e-300)
    if abs(area2) <= tol * scale:  # degenerate: a segment
        return bool(-hull_margin(p, np.array([a, b, c])) <= tol)
    s = np.sign(area2)
    d1 = s * cross(a, b, p) / float(np.linalg.norm(b - a))
    d2 = s * cross(b, c, p) / float(np.linalg.norm(c - b))
    d3 = s * cross(c, a, p) / max(float(np.linalg.norm(a - c)), 1e-300)
    return bool(min(d1, d2, d3) >= -tol)


@dataclass(frozen=True)
class BalanceDecision:
    """Whether one healthy robot may reposition now (Sec. 3.5).

    Attributes
    ----------
    feasible
        The decision.
    case
        The branch that decided: ``"no_move"`` (already at the target), ``"interior"``
        (the mover is no vertex of the support polygon), ``"same_side"`` (feasible, Fig.
        3.5), ``"triangle"`` (same region but c_o inside a triangle, Fig. 3.12),
        ``"on_line"`` (both on the split line), ``"others_alone"`` (different regions, the
        others balance alone, Fig. 3.6; with ``others_first`` in any regions),
        ``"different_sides"`` (different regions and the others cannot).
    reason
        Human-readable reason when infeasible, else ``None``.
    sign_rob, sign_tar
        Eq. 3.14 values of the current and the new position (``None`` for ``no_move`` /
        ``interior``), m^2.
    neighbours
        Indices (into ``supports_others``) of the neighbours q_{i-1}, q_{i+1}, or ``None``.
    in_triangle
        Whether c_o is inside the triangle (q_{i-1}, q_i, q_di) and (q_{i+1}, q_i, q_di).
    others_margin
        Depth of c_o in the hull of the other supports alone, m (negative: they cannot
        balance the object alone).
    margin_before, margin_after
        Exact depth of c_o in the support hull with the mover at its current / new
        position, m.
    """

    feasible: bool
    case: BalanceCase
    reason: str | None
    sign_rob: float | None
    sign_tar: float | None
    neighbours: tuple[int, int] | None
    in_triangle: tuple[bool, bool] | None
    others_margin: float
    margin_before: float
    margin_after: float

    def to_dict(self, labels: Sequence[Any] | None = None) -> dict[str, Any]:
        """JSON-able form; ``labels`` name the other supports (indices otherwise)."""
        nb = None
        if self.neighbours is not None:
            nb = [labels[j] if labels is not None else j for j in self.neighbours]
        return {
            "feasible": self.feasible,
            "case": self.case,
            "reason": self.reason,
            "sign_rob": self.sign_rob,
            "sign_tar": self.sign_tar,
            "neighbours": nb,
            "in_triangle": None if self.in_triangle is None else list(self.in_triangle),
            "others_margin": finite_or_none(self.others_margin),
            "margin_before": finite_or_none(self.margin_before),
            "margin_after": finite_or_none(self.margin_after),
        }


def reposition_feasible(
    centroid: ArrayLike,
    mover_current: ArrayLike,
    mover_target: ArrayLike,
    supports_others: ArrayLike,
    *,
    margin: float = 0.0,
    tol: float = 1e-9,
    labels: Sequence[Any] | None = None,
    others_first: bool = False,
) -> BalanceDecision:
    """The feasibility test of Sec. 3.5 for one healthy robot (Eq. 3.14 + triangle test).

    Parameters
    ----------
    centroid
        The object's centroid c_o (2,), m.
    mover_current, mover_target
        The mover's current position q_i and its target q_di (2,), m.
    supports_others
        (s, 2) every other robot under the object: the failed ones (static supports) and
        the other healthy ones at their current positions, m.
    margin
        Depth the others must hold c_o at to "balance the object alone", m (0 = the
        thesis: inside their hull).
    tol
        Length tolerance of the sign and triangle tests, m.
    labels
        Names of the other supports (for the reason text), e.g. ``"robot 4"``.
    others_first
        Beyond the thesis's wording (``motion.escape = "planned"``): apply the second
        condition of Sec. 3.5 -- the MRS, failed robots included, keeps the object
        balanced without the mover -- first, whatever the regions (case
        ``"others_alone"``). It is sufficient on its own: while c_o lies in the hull of
        the other supports it lies in the hull of every set that contains them, wherever
        the mover is. The thesis states it only for current and target positions in
        different regions, so with both in one region and c_o inside a triangle the
        thesis's test defers a robot whose move cannot tip the object (campaign mission
        677 of seed 2026: robots 1, 2 and the failed 4, 5 hold c_o 0.39 m deep, robot 3
        is deferred for good, ``queue_stuck``). Default ``False``: the thesis's order.

    Returns
    -------
    BalanceDecision

    Raises
    ------
    InvalidInputError
        If an array is malformed or there are fewer than 2 other supports.
    """
    c = as_point(centroid, "centroid")
    q = as_point(mover_current, "mover_current")
    qd = as_point(mover_target, "mover_target")
    others = as_points(supports_others, "supports_others", allow_empty=False)
    if others.shape[0] < 2:
        raise InvalidInputError(
            f"supports_others must hold at least 2 robots (with the mover, 3 balance the "
            f"object), got {others.shape[0]}"
        )
    if labels is not None and len(labels) != others.shape[0]:
        raise InvalidInputError(
            f"labels has {len(labels)} names for {others.shape[0]} supports_others"
        )

    def name(j: int) -> str:
        return str(labels[j]) if labels is not None else f"support {j}"

    others_margin = hull_margin(c, others)
    before = hull_margin(c, np.vstack([others, q]))
    after = hull_margin(c, np.vstack([others, qd]))
    common = {"others_margin": others_margin, "margin_before": before, "margin_after": after}

    if float(np.linalg.norm(qd - q)) <= tol:
        return BalanceDecision(True, "no_move", None, None, None, None, None, **common)
    if others_first and others_margin >= margin:
        return BalanceDecision(True, "others_alone", None, None, None, None, None, **common)

    everyone = np.vstack([others, q])
    hull = [int(i) for i in convex_hull(everyone)]
    me = others.shape[0]
    if me not in hull:
        # Not a vertex of the support polygon: conv(others) = conv(all), the others
        # balance the object alone and the mover is free.
        ok = others_margin >= margin
        return BalanceDecision(
            ok,
            "interior",
            None if ok else "the support polygon does not hold the object's centroid",
            None,
            None,
            None,
            None,
            **common,
        )
    pos = hull.index(me)
    i_prev, i_next = hull[pos - 1], hull[(pos + 1) % len(hull)]
    a, b = others[i_prev], others[i_next]
    scale = max(float(np.linalg.norm(b - a)), 1e-300)
    s_rob = split_line_sign(q, a, b)
    s_tar = split_line_sign(qd, a, b)
    z_rob = abs(s_rob) <= tol * scale
    z_tar = abs(s_tar) <= tol * scale
    nb = (i_prev, i_next)
    if z_rob and z_tar:
        return BalanceDecision(True, "on_line", None, s_rob, s_tar, nb, None, **common)
    if not z_rob and not z_tar and np.sign(s_rob) == np.sign(s_tar):
        tri = (_in_triangle(c, a, q, qd, tol), _in_triangle(c, b, q, qd, tol))
        if any(tri):
            who = name(i_prev) if tri[0] else name(i_next)
            return BalanceDecision(
                False,
                "triangle",
                f"c_o lies inside the triangle of {who} with the mover's current and "
                "target positions (Sec. 3.5)",
                s_rob,
                s_tar,
                nb,
                tri,
                **common,
            )
        return BalanceDecision(True, "same_side", None, s_rob, s_tar, nb, tri, **common)
    # Different regions (or one of the two on the line): the others must balance alone.
    if others_margin >= margin:
        return BalanceDecision(True, "others_alone", None, s_rob, s_tar, nb, None, **common)
    return BalanceDecision(
        False,
        "different_sides",
        f"current and target positions lie on different sides of the line through "
        f"{name(i_prev)} and {name(i_next)}, and the other robots cannot balance the object "
        f"alone (depth {others_margin:.4f} m) (Sec. 3.5)",
        s_rob,
        s_tar,
        nb,
        None,
        **common,
    )


class RepositionQueue:
    """The repositioning queue of Sec. 3.6.

    Robots are tried in the queue order. A robot that cannot move now is *deferred* and
    the next waiting robot tries; after the last one the queue wraps around, so deferred
    robots retry once others have moved ("any robot that may not be able to reposition
    itself given the current MRS formation may be able to do so after the other robots
    reposition themselves"). The queue is *stuck* when every waiting robot has been
    deferred since the last move: nothing will change any more.

    Parameters
    ----------
    order
        Thesis numbers of the healthy robots, in queue order (unique).

    Examples
    --------
    >>> q = RepositionQueue([1, 3, 4])
    >>> q.current()
    1
    >>> q.defer(1, "c_o in a triangle"); q.current()
    3
    >>> q.moved(3); q.moved(4); q.current()
    1
    """

    def __init__(self, order: Sequence[int]) -> None:
        ids = list(order)
        for r in ids:
            if isinstance(r, bool) or not isinstance(r, int | np.integer):
                raise InvalidInputError(f"queue entries must be robot numbers, got {r!r}")
        if len(set(ids)) != len(ids):
            raise InvalidInputError(f"queue has repeated robots: {ids}")
        self.planned: tuple[int, ...] = tuple(int(r) for r in ids)
        self.pending: list[int] = list(self.planned)
        self.executed: list[int] = []
        self.deferrals: list[tuple[int, str]] = []
        self._cursor = 0
        self._deferred_since_move: dict[int, str] = {}

    @property
    def finished(self) -> bool:
        """All robots have moved."""
        return not self.pending

    @property
    def stuck(self) -> bool:
        """Every waiting robot was deferred since the last move."""
        return bool(self.pending) and all(r in self._deferred_since_move for r in self.pending)

    def current(self) -> int | None:
        """The robot whose turn it is, or ``None`` when finished or stuck."""
        if self.finished or self.stuck:
            return None
        return self.pending[self._cursor % len(self.pending)]

    def moved(self, robot: int) -> None:
        """``robot`` has repositioned: drop it and give the turn to the next one."""
        if robot not in self.pending:
            raise InvalidInputError(f"robot {robot} is not waiting in the queue {self.pending}")
        i = self.pending.index(robot)
        self.pending.pop(i)
        self.executed.append(robot)
        self._deferred_since_move.clear()
        if self.pending:
            self._cursor = i % len(self.pending)

    def defer(self, robot: int, reason: str) -> None:
        """``robot`` cannot move now (``reason``): the next waiting robot tries."""
        if robot not in self.pending:
            raise InvalidInputError(f"robot {robot} is not waiting in the queue {self.pending}")
        self._deferred_since_move[robot] = reason
        self.deferrals.append((robot, reason))
        self._cursor = (self.pending.index(robot) + 1) % len(self.pending)

    def blocked(self) -> dict[int, str]:
        """Why each robot deferred since the last move is waiting."""
        return dict(self._deferred_since_move)


@dataclass(frozen=True)
class QueuePlan:
    """Predicted outcome of the queue with straight moves (:func:`plan_order`).

    Attributes
    ----------
    planned, executed
        Queue order and the order in which robots moved (thesis numbers).
    deferrals
        ``(robot, reason)`` for every deferral, in order.
    decisions
        ``(robot, BalanceDecision)`` of every check, in order.
    success
        All robots moved.
    failure
        Why not, or ``None``.
    """

    planned: tuple[int, ...]
    executed: tuple[int, ...]
    deferrals: tuple[tuple[int, str], ...]
    decisions: tuple[tuple[int, BalanceDecision], ...] = field(repr=False)
    success: bool
    failure: str | None


def plan_order(
    centroid: ArrayLike,
    current: ArrayLike,
    targets: ArrayLike,
    static_supports: ArrayLike,
    *,
    robot_ids: Sequence[int] | None = None,
    order: Sequence[int] | None = None,
    margin: float = 0.0,
) -> QueuePlan:
    """Run the Sec. 3.6 queue with each robot jumping straight to its target.

    Parameters
    ----------
    centroid
        c_o (2,), m.
    current, targets
        (n, 2) current and target positions of the healthy robots, m.
    static_supports
        (m, 2) the failed robots (static supports), m.
    robot_ids
        Thesis numbers of the rows (default 1..n).
    order
        Queue order (default: increasing thesis number).
    margin
        See :func:`reposition_feasible`.
    """
    c = as_point(centroid, "centroid")
    q = as_points(current, "current", allow_empty=False).copy()
    qd = as_points(targets, "targets", allow_empty=False)
    fixed = as_points(static_supports, "static_supports")
    if qd.shape != q.shape:
        raise InvalidInputError(f"targets has shape {qd.shape}, current has {q.shape}")
    ids = list(range(1, q.shape[0] + 1)) if robot_ids is None else [int(r) for r in robot_ids]
    if len(ids) != q.shape[0]:
        raise InvalidInputError(f"robot_ids has {len(ids)} entries for {q.shape[0]} robots")
    queue = RepositionQueue(sorted(ids) if order is None else order)
    if sorted(queue.planned) != sorted(ids):
        raise InvalidInputError(f"order {list(queue.planned)} is not a permutation of {ids}")
    decisions: list[tuple[int, BalanceDecision]] = []
    while (robot := queue.current()) is not None:
        i = ids.index(robot)
        rest = [j for j in range(len(ids)) if j != i]
        others = np.vstack([q[rest], fixed])
        labels = [f"robot {ids[j]}" for j in rest] + [f"static {k}" for k in range(len(fixed))]
        d = reposition_feasible(c, q[i], qd[i], others, margin=margin, labels=labels)
        decisions.append((robot, d))
        if d.feasible:
            q[i] = qd[i]
            queue.moved(robot)
        else:
            queue.defer(robot, d.reason or d.case)
    failure = None
    if not queue.finished:
        failure = "no waiting robot can reposition: " + "; ".join(
            f"robot {r}: {why}" for r, why in queue.blocked().items()
        )
    return QueuePlan(
        queue.planned,
        tuple(queue.executed),
        tuple(queue.deferrals),
        tuple(decisions),
        queue.finished,
        failure,
    )
