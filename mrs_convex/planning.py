"""Exact free space and a complete shortest-path planner among discs (beyond the thesis).

The thesis's escape rules (Sec. 3.4 for one robot, Sec. 4.2 for the MRS) are local: they
try two candidate temporary targets next to the obstacles involved in one trap. This
module answers the global question instead: *is there a collision-free way from here to
the target, and if so which one is shortest?* It returns either a plan (waypoints to use
as successive temporary targets) or a proof that no path exists (the obstacles, and the
container boundary, that enclose the start or the goal).

Free space, exactly
-------------------
Everything the IAPF avoids is a disc of centre distance ``rho_c`` (``IAPFParams.rho_c``,
the collision range of Eq. 3.8; a collision is ``|q - q_obs| < rho_c``, as the run's
invariant checks it). So

* **one repositioning robot** (Sec. 3.3-3.6): F = K \\ U_j D(o_j, rho_c), with K the
  object shrunk by the boundary margin, ``{p : n_k . p >= e_k + margin}`` (Eq. 2.7-2.8,
  :meth:`ConvexPolygon.shrunk`), intersected, when the other supports do not balance the
  object alone, with the two half-planes of the balance cone of Sec. 3.5
  (:func:`geometry.balance_halfplanes`): still a convex set. The discs are the
  environment obstacles, the failed robots and the robots standing still.
* **the MRS translating rigidly** (ch. 4): robot i sits at ``q_i = c + (q_i - c)``; it
  collides with obstacle o when ``|c + (q_i - c) - o| < rho_c``, i.e. when the centroid c
  lies in the disc of radius rho_c centred at ``o - (q_i - c)``. The configuration-space
  obstacles of the centroid are the union of these n m discs (a Minkowski difference of
  a disc and a point: exact for translation, no approximation). The ground is open, so
  there is no container unless the caller gives one.

:class:`FreeSpace` stores this geometry (hard radii and half-planes);
:func:`robot_free_space` and :func:`transport_free_space` build it.

A complete planner
------------------
:func:`plan_path` inflates the discs by ``PlannerParams.clearance`` and the half-planes by
``PlannerParams.boundary_clearance`` and builds the *tangent graph*: the start s and goal
g, the tangent points of the 4 bitangents of every pair of discs and of the 2 tangents
from s and g to every disc, a straight edge for every tangent segment that is free, and
an arc edge between consecutive tangent points of one circle whose arc is free. Dijkstra
(:func:`scipy.sparse.csgraph.dijkstra`) finds the shortest graph path.

*Completeness and optimality.* If s and g lie in one component of the closed free space F,
a shortest path exists and is a taut string: where it does not touch ∂F it is straight;
where it touches a circle it follows the circle (a geodesic bends only toward an
obstacle, and a disc is convex toward the path). It never bends at ∂K or at a point where
two circles or a circle and ∂K meet: F is convex there (the free angle is below pi, the
complement of two overlapping discs, or a half-plane and the complement of a disc), and
a path bending at a convex corner can be shortened. So the shortest path alternates
straight segments, each tangent to the circles at its ends (or ending at s or g), and
arcs of free circle portions between such tangent points: every piece is an edge or a
chain of edges of the graph. Conversely every graph edge lies in F (segments are checked
against every disc; segments between points of the convex set K stay in K; arcs are
checked against the angular intervals other discs and the half-planes cut out of their
circle). Hence the graph has a path iff s and g are connected in F, and its shortest
path is the shortest path in F. The planner tries the full clearance first, then
``min_clearance`` (a path may exist only through a gap narrower than the full margin).

Two exact reductions keep it fast. A disc with ``|c - s| + |c - g| - 2 r > L0`` cannot
meet the ellipse ``{x : |x - s| + |x - g| <= L0}`` that contains every path of length
``<= L0``, so the graph is built for the other discs; a path found of length ``<= L0``
is then the shortest of the whole problem, a longer one enlarges ``L0`` (:func:`_solve`).
A disc whose inflated radius would swallow s or g is shrunk to just below their distance
(never more than ``100 tol`` below its collision radius), so a robot trapped inside the
clearance band still has a start in the free space.

Waypoints for a potential-field follower
----------------------------------------
A follower heads to each waypoint in turn (a temporary target, Sec. 3.4). Straight pieces
give their end point; an arc of radius r on the inflated circle is split into pieces whose
chords deviate from the arc by at most the sagitta ``s = r (1 - cos(dtheta / 2))``. A point
of a chord lies between the chord and the arc, on a radius within ``s`` of the arc, and
the arc is at least ``r_j`` from every centre j: so every chord keeps ``clearance - s``
(``PlannerParams.sagitta``, by default half the clearance) beyond every collision range.
Chords between points of the convex container stay inside it. On a disc shrunk for a
start or goal inside its clearance band there is no room for inscribed chords; the arc is
then circumscribed (vertices at ``r / cos(theta / 2)``, every chord tangent to the circle,
so it keeps the start's own clearance), unless a vertex would leave the container or
enter another disc. ``max_step`` further splits
long pieces (the IAPF repulsion of Eq. 3.9 scales with rho_att^n, so short legs are
followed closely).

Saying why there is no way
--------------------------
When the graph has no path, :func:`plan_path` looks for a *separating wall*: a closed
curve made of obstacle material that winds a different number of times around s and
around g (then every path from s to g crosses it: the winding number of a closed curve
is constant on each component of its complement). Two discs whose centre distance is
below r_i + r_j overlap and the segment between their centres lies in their union; a
disc that crosses a container line reaches the outside E of the container, where the
curve closes along the boundary. The curves tried are the fundamental cycles of the
overlap graph (discs, plus E as one node, with one edge per container line a disc
crosses) over a BFS spanning forest. They are complete: the union of the discs is
homotopy equivalent to its nerve (the nerve theorem for convex sets, realised by the
straight segments between centres), whose first homology is generated by those cycles,
and by Alexander duality two points of the complement lie in one component iff every
cycle of the obstacle set winds equally around them; the loop around K itself winds once
around both s and g and separates nothing. So a wall is found exactly when the free space
is disconnected between s and g; it names the enclosing obstacles ("no path: the target
is enclosed by B, C, E"). The wall is built strictly inside the obstacles (discs shrunk
and the container pushed out by ``10 tol``), so it is a proof for the planner's tolerant
free space too. If the graph has no path and no wall separates s from g, the status is
``"failed"``: discs overlapping by between ``2 tol`` and ``20 tol`` block the planner but
are not linked by the proof; "failed" is never a false "no path".
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError
from .geometry import ConvexPolygon, Obstacle, as_point, as_points, balance_halfplanes

__all__ = [
    "FreeSpace",
    "PathPiece",
    "Plan",
    "PlannerParams",
    "Wall",
    "WaypointFollower",
    "pinch_exit",
    "plan_path",
    "plan_robot_escape",
    "plan_transport_escape",
    "robot_free_space",
    "separating_wall",
    "transport_free_space",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_TWO_PI = 2.0 * math.pi
#: Most pieces one arc is split into (a relaxed disc next to the start may need many).
_MAX_ARC_PIECES = 512


# ---------------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PlannerParams:
    """Margins and tolerances of :func:`plan_path` (beyond the thesis).

    Attributes
    ----------
    clearance
        Extra centre distance beyond each disc's collision radius (rho_c) that the planned
        path keeps, m.
    min_clearance
        Fallback clearance when no path keeps ``clearance`` (0 < min_clearance <=
        clearance), m. "No path" is proved for discs inflated by this much.
    boundary_clearance
        Extra inward distance from each container half-plane (object edge, balance cone)
        beyond the free space's own margin, m.
    min_boundary_clearance
        Fallback of ``boundary_clearance`` (0 <= min <= boundary_clearance), m.
    sagitta
        Largest gap between an arc and the chords of its waypoints, m; ``None`` = half the
        clearance in use. Must stay below ``min_clearance``: chords then keep
        ``clearance - sagitta`` beyond every collision range.
    max_step
        Split every straight piece and chord longer than this, m (``None``: no limit).
    tol
        Geometric tolerance of the free-space tests, m.
    """

    clearance: float = 0.05
    min_clearance: float = 0.005
    boundary_clearance: float = 0.1
    min_boundary_clearance: float = 0.0
    sagitta: float | None = None
    max_step: float | None = None
    tol: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("clearance", "min_clearance", "tol"):
            v = getattr(self, name)
            if not _is_num(v) or not v > 0:
                raise InvalidInputError(f"PlannerParams.{name} must be a number > 0, got {v!r}")
        for name in ("boundary_clearance", "min_boundary_clearance"):
            v = getattr(self, name)
            if not _is_num(v) or v < 0:
                raise InvalidInputError(f"PlannerParams.{name} must be a number >= 0, got {v!r}")
        if self.min_clearance > self.clearance:
            raise InvalidInputError(
                f"PlannerParams.min_clearance ({self.min_clearance}) must not exceed "
                f"clearance ({self.clearance})"
            )
        if self.min_boundary_clearance > self.boundary_clearance:
            raise InvalidInputError(
                f"PlannerParams.min_boundary_clearance ({self.min_boundary_clearance}) must "
                f"not exceed boundary_clearance ({self.boundary_clearance})"
            )
        if self.sagitta is not None and (
            not _is_num(self.sagitta) or not 0 < self.sagitta < self.min_clearance
        ):
            raise InvalidInputError(
                f"PlannerParams.sagitta must be in (0, min_clearance = {self.min_clearance}), "
                f"got {self.sagitta!r}"
            )
        if self.max_step is not None and (not _is_num(self.max_step) or not self.max_step > 0):
            raise InvalidInputError(
                f"PlannerParams.max_step must be a number > 0 or None, got {self.max_step!r}"
            )


def _is_num(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, int | float) and math.isfinite(v)


# ---------------------------------------------------------------------------------------
# Free space
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """A convex container (half-planes) minus discs: where a point may be.

    ``F = {p : n_k . p >= e_k for every k, |p - c_j| >= r_j for every j}``; no half-planes
    means the whole plane (transport on open ground).

    Attributes
    ----------
    centres
        (m, 2) disc centres, m.
    radii
        (m,) collision radii (rho_c), m.
    labels
        (m,) disc names (``"C"``, ``"robot 4"``, ``"C (robot 3)"`` in c-space).
    normals, offsets
        (k, 2) unit inward normals and (k,) offsets of the container half-planes.
    bound_labels
        (k,) names of the half-planes (``"object edge 2"``, ``"balance cone"``).
    frame
        What the point is: ``"robot"`` (a robot's position) or ``"centroid"`` (the
        object's centroid during rigid transport); used in messages.
    """

    centres: FloatArray
    radii: FloatArray
    labels: tuple[str, ...]
    normals: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    offsets: FloatArray = field(default_factory=lambda: np.zeros(0))
    bound_labels: tuple[str, ...] = ()
    frame: str = "robot"

    def __post_init__(self) -> None:
        c = as_points(self.centres, "FreeSpace.centres")
        r = np.asarray(self.radii, dtype=float).reshape(-1)
        if r.shape[0] != c.shape[0]:
            raise InvalidInputError(f"FreeSpace: {r.shape[0]} radii for {c.shape[0]} disc centres")
        if not np.all(np.isfinite(r)) or np.any(r <= 0):
            raise InvalidInputError(f"FreeSpace.radii must be finite and > 0, got {r.tolist()}")
        labels = tuple(str(x) for x in self.labels)
        if len(labels) != c.shape[0]:
            raise InvalidInputError(f"FreeSpace: {len(labels)} labels for {c.shape[0]} discs")
        n = as_points(self.normals, "FreeSpace.normals")
        e = np.asarray(self.offsets, dtype=float).reshape(-1)
        if e.shape[0] != n.shape[0] or not np.all(np.isfinite(e)):
            raise InvalidInputError(
                f"FreeSpace: {e.shape[0]} offsets for {n.shape[0]} half-plane normals"
            )
        if n.shape[0]:
            nn = np.linalg.norm(n, axis=1)
            if np.any(np.abs(nn - 1.0) > 1e-9):
                raise InvalidInputError("FreeSpace.normals must be unit vectors")
        blabels = tuple(str(x) for x in self.bound_labels) or tuple(
            f"half-plane {k}" for k in range(n.shape[0])
        )
        if len(blabels) != n.shape[0]:
            raise InvalidInputError(
                f"FreeSpace: {len(blabels)} bound labels for {n.shape[0]} half-planes"
            )
        if self.frame not in ("robot", "centroid"):
            raise InvalidInputError(
                f"FreeSpace.frame must be 'robot' or 'centroid', got {self.frame!r}"
            )
        for name, val in (("centres", c), ("radii", r), ("normals", n), ("offsets", e)):
            val = val.copy()
            val.setflags(write=False)
            object.__setattr__(self, name, val)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "bound_labels", blabels)
        if n.shape[0]:
            # A bounded container is required (the walls close along its boundary).
            _halfplane_polygon(n, e, _scene_scale(c, r, np.zeros((0, 2))))

    @property
    def n_discs(self) -> int:
        """Number of discs."""
        return int(self.centres.shape[0])

    @property
    def bounded(self) -> bool:
        """Whether a container bounds the free space."""
        return bool(self.normals.shape[0])

    def disc_clearance(self, points: ArrayLike) -> FloatArray:
        """(p, m) ``|p - c_j| - r_j`` for each point and disc, m (>= 0: clear of the disc)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return np.linalg.norm(p[:, None, :] - self.centres[None, :, :], axis=-1) - self.radii

    def bound_clearance(self, points: ArrayLike) -> FloatArray:
        """(p, k) ``n_k . p - e_k`` for each point and half-plane, m (>= 0: inside)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return p @ self.normals.T - self.offsets

    def clearance(self, points: ArrayLike) -> FloatArray:
        """(p,) signed distance-like margin of each point: >= 0 exactly in the free space.

        The minimum of ``|p - c_j| - r_j`` over discs and ``n_k . p - e_k`` over
        half-planes (``inf`` when there is neither).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.full(p.shape[0], math.inf)
        if self.n_discs:
            out = np.minimum(out, np.min(self.disc_clearance(p), axis=1))
        if self.bounded:
            out = np.minimum(out, np.min(self.bound_clearance(p), axis=1))
        return out

    def contains(self, points: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
        """(p,) whether each point lies in the free space (within ``tol``)."""
        return self.clearance(points) >= -tol

    def segment_clearance(self, a: ArrayLike, b: ArrayLike) -> float:
        """Smallest margin along the segment a-b (exact for discs and half-planes), m."""
        pa, pb = as_point(a, "a"), as_point(b, "b")
        best = math.inf
        if self.n_discs:
            d = _seg_point_dist(pa[None, :], pb[None, :], self.centres)[0]
            best = min(best, float(np.min(d - self.radii)))
        if self.bounded:
            best = min(best, float(np.min(self.bound_clearance(np.vstack([pa, pb])))))
        return best


def _obstacle_input(
    obstacles: Sequence[Obstacle] | ArrayLike, labels: Sequence[str] | None, what: str
) -> tuple[FloatArray, list[str]]:
    """Centres and labels from a list of Obstacle or an (m, 2) array (+ labels)."""
    if isinstance(obstacles, list | tuple) and obstacles and isinstance(obstacles[0], Obstacle):
        if not all(isinstance(o, Obstacle) for o in obstacles):
            raise InvalidInputError(f"{what}: mix of Obstacle and other entries")
        pos = np.array([o.position for o in obstacles], dtype=float)
        lab = [o.label for o in obstacles] if labels is None else [str(x) for x in labels]
    else:
        pos = as_points(obstacles, what)
        lab = (
            [f"obstacle {j}" for j in range(pos.shape[0])]
            if labels is None
            else [str(x) for x in labels]
        )
    if len(lab) != pos.shape[0]:
        raise InvalidInputError(f"{what}: {len(lab)} labels for {pos.shape[0]} obstacles")
    return pos.reshape(-1, 2), lab


def _check_radius(value: float, name: str) -> float:
    if not _is_num(value) or not value > 0:
        raise InvalidInputError(f"{name} must be a number > 0, got {value!r}")
    return float(value)


def robot_free_space(
    polygon: ConvexPolygon,
    obstacles: Sequence[Obstacle] | ArrayLike,
    labels: Sequence[str] | None = None,
    *,
    rho_c: float,
    boundary_margin: float = 0.0,
    supports: ArrayLike | None = None,
    centroid: ArrayLike | None = None,
    balance_margin: float = 0.0,
) -> FreeSpace:
    """Free space of one repositioning robot (Sec. 3.3-3.6, Eq. 2.8, 3.8).

    ``F = K_margin ∩ cone \\ U_j D(o_j, rho_c)``: the object shrunk by ``boundary_margin``
    (the run fails when a robot leaves the object, i.e. margin 0), intersected with the
    balance cone of Sec. 3.5 when ``supports`` do not balance the object alone, minus a
    disc of radius ``rho_c`` around every obstacle, failed robot and waiting robot.

    Parameters
    ----------
    polygon
        The object.
    obstacles
        Everything the robot avoids: a list of ``Obstacle`` or an (m, 2) array of centres
        (with ``labels``), m.
    labels
        Names of the obstacles (default: the Obstacle labels, or ``"obstacle j"``).
    rho_c
        Collision range, ``IAPFParams.rho_c``, m.
    boundary_margin
        Inward distance kept from every object edge, m (0: the object itself).
    supports
        (s, 2) the other supporting robots (failed ones included); adds the two
        half-planes of :func:`geometry.balance_halfplanes` when they do not hold c_o.
    centroid
        c_o (default ``polygon.centroid``).
    balance_margin
        Depth of c_o kept inside the support hull (margin of the cone), m.
    """
    if not isinstance(polygon, ConvexPolygon):
        raise InvalidInputError(f"polygon must be a ConvexPolygon, got {type(polygon).__name__}")
    rho = _check_radius(rho_c, "rho_c")
    if not _is_num(boundary_margin) or boundary_margin < 0:
        raise InvalidInputError(f"boundary_margin must be a number >= 0, got {boundary_margin!r}")
    pos, lab = _obstacle_input(obstacles, labels, "obstacles")
    normals, offsets = polygon.shrunk(float(boundary_margin))
    n_list = [np.asarray(normals)]
    e_list = [np.asarray(offsets)]
    blabels = [f"object edge {k}" for k in range(polygon.k)]
    if supports is not None:
        c_o = polygon.centroid if centroid is None else as_point(centroid, "centroid")
        cone = balance_halfplanes(
            c_o, supports, margin=float(balance_margin), reach=polygon.diameter
        )
        if cone is not None:
            n_list.append(cone[0])
            e_list.append(cone[1])
            blabels += ["balance cone", "balance cone"]
    return FreeSpace(
        centres=pos,
        radii=np.full(pos.shape[0], rho),
        labels=tuple(lab),
        normals=np.vstack(n_list),
        offsets=np.concatenate(e_list),
        bound_labels=tuple(blabels),
        frame="robot",
    )


def transport_free_space(
    centroid: ArrayLike,
    robots: ArrayLike,
    obstacles: Sequence[Obstacle] | ArrayLike,
    labels: Sequence[str] | None = None,
    *,
    rho_c: float,
    robot_ids: Sequence[int] | None = None,
    container: ConvexPolygon | None = None,
    container_margin: float = 0.0,
) -> FreeSpace:
    """Configuration space of the object's centroid while the MRS translates (ch. 4).

    Robot i keeps its offset ``q_i - c`` from the centroid c; it collides with obstacle o
    iff ``|c + (q_i - c) - o| < rho_c``, i.e. iff c lies in the disc of radius ``rho_c``
    centred at ``o - (q_i - c)``. The union of these n m discs is the exact c-space
    obstacle for translation (Eq. 4.1-4.3 move every robot by the same velocity).

    Parameters
    ----------
    centroid
        Current centroid c (2,), m.
    robots
        (n, 2) current positions of the healthy (carrying) robots, m.
    obstacles
        Environment obstacles and failed robots (list of Obstacle or (m, 2) centres).
    labels
        Obstacle names (default from the Obstacle objects, or ``"obstacle j"``).
    rho_c
        Collision range, m.
    robot_ids
        Thesis numbers of the robots (default 1..n); the discs are labelled
        ``"C (robot 3)"``: obstacle C as seen by robot 3.
    container
        A convex region the centroid must stay in (none by default: open ground).
    container_margin
        Inward margin of ``container``, m.
    """
    c = as_point(centroid, "centroid")
    q = as_points(robots, "robots", allow_empty=False)
    rho = _check_radius(rho_c, "rho_c")
    pos, lab = _obstacle_input(obstacles, labels, "obstacles")
    ids = list(range(1, q.shape[0] + 1)) if robot_ids is None else list(robot_ids)
    if len(ids) != q.shape[0]:
        raise InvalidInputError(f"robot_ids has {len(ids)} entries for {q.shape[0]} robots")
    offs = q - c  # (n, 2) robot offsets from the centroid
    centres = (pos[None, :, :] - offs[:, None, :]).reshape(-1, 2)
    dlabels = tuple(
        f"{lab[j]} (robot {ids[i]})" for i in range(q.shape[0]) for j in range(len(lab))
    )
    if container is None:
        normals, offsets, blabels = np.zeros((0, 2)), np.zeros(0), ()
    else:
        if not isinstance(container, ConvexPolygon):
            raise InvalidInputError(
                f"container must be a ConvexPolygon or None, got {type(container).__name__}"
            )
        if not _is_num(container_margin) or container_margin < 0:
            raise InvalidInputError(
                f"container_margin must be a number >= 0, got {container_margin!r}"
            )
        normals, offsets = container.shrunk(float(container_margin))
        blabels = tuple(f"container edge {k}" for k in range(container.k))
    return FreeSpace(
        centres=centres,
        radii=np.full(centres.shape[0], rho),
        labels=dlabels,
        normals=np.asarray(normals),
        offsets=np.asarray(offsets),
        bound_labels=blabels,
        frame="centroid",
    )


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PathPiece:
    """One piece of a planned path: a straight segment or an arc of an inflated circle.

    Attributes
    ----------
    kind
        ``"segment"`` or ``"arc"``.
    start, end
        (2,) end points, m.
    length
        Length, m.
    disc
        Label of the disc an arc follows (``None`` for a segment).
    centre, radius
        Circle of an arc (``None`` for a segment), m.
    theta0, dtheta
        Polar angle of ``start`` about ``centre`` and the signed swept angle, rad.
    """

    kind: Literal["segment", "arc"]
    start: FloatArray
    end: FloatArray
    length: float
    disc: str | None = None
    centre: FloatArray | None = None
    radius: float | None = None
    theta0: float | None = None
    dtheta: float | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "start": self.start.tolist(),
            "end": self.end.tolist(),
            "length": self.length,
        }
        if self.kind == "arc":
            assert self.centre is not None
            out.update(
                disc=self.disc,
                centre=self.centre.tolist(),
                radius=self.radius,
                theta0=self.theta0,
                dtheta=self.dtheta,
            )
        return out


@dataclass(frozen=True)
class Wall:
    """A closed curve of obstacle material that separates the start from the goal.

    Attributes
    ----------
    discs
        Labels of the discs of the wall, in order around it.
    bounds
        Labels of the container half-planes the wall closes along (empty when the discs
        alone form a closed ring).
    polygon
        (k, 2) the curve (centres, contact points, container boundary), m.
    winding_start, winding_goal
        Winding numbers of the curve around the start and the goal (they differ).
    encloses
        ``"goal"`` or ``"start"`` when a ring of discs encloses one of them alone;
        ``"separates"`` when the wall runs along the container boundary (or rings nest).
    """

    discs: tuple[str, ...]
    bounds: tuple[str, ...]
    polygon: FloatArray
    winding_start: int
    winding_goal: int
    encloses: Literal["start", "goal", "separates"]

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "discs": list(self.discs),
            "bounds": list(self.bounds),
            "polygon": self.polygon.tolist(),
            "winding_start": self.winding_start,
            "winding_goal": self.winding_goal,
            "encloses": self.encloses,
        }


PlanStatus = Literal["path", "no_path", "failed"]


@dataclass(frozen=True)
class Plan:
    """Outcome of :func:`plan_path`.

    Attributes
    ----------
    status
        ``"path"``: ``waypoints`` lead to the goal; ``"no_path"``: proved (``wall`` or a
        goal inside an obstacle); ``"failed"``: the planner found no path and could not
        prove that none exists (numerical tolerance), never a false "no path".
    start, goal
        (2,) the query, m.
    waypoints
        (k, 2) successive temporary targets, start excluded, goal last (empty unless
        ``status == "path"``), m.
    pieces
        The geometric path: segments and arcs of the inflated discs.
    length
        Length of the geometric path, m (``inf`` without a path).
    passes
        Labels of the discs the path goes around, in order.
    clearance, boundary_clearance
        The margins (beyond rho_c and the container) of the pass that decided, m.
    blocking
        Labels of the obstacles that enclose the start or goal (``no_path``).
    bounds
        Labels of the container half-planes that close the wall (``no_path``).
    encloses
        ``"goal"``, ``"start"`` or ``"separates"`` (``no_path``), else ``None``.
    wall
        The separating wall, when one proves ``no_path``.
    reason
        A sentence saying why there is no path, or why planning failed.
    frame
        ``"robot"`` or ``"centroid"`` (see :class:`FreeSpace`).
    stats
        Graph size and timings: ``nodes``, ``edges``, ``discs``, ``passes``, ``time`` (s).
    """

    status: PlanStatus
    start: FloatArray
    goal: FloatArray
    waypoints: FloatArray
    pieces: tuple[PathPiece, ...]
    length: float
    passes: tuple[str, ...]
    clearance: float
    boundary_clearance: float
    blocking: tuple[str, ...] = ()
    bounds: tuple[str, ...] = ()
    encloses: Literal["start", "goal", "separates"] | None = None
    wall: Wall | None = None
    reason: str | None = None
    frame: str = "robot"
    stats: dict[str, Any] = field(default_factory=dict)

    @property
    def found(self) -> bool:
        """Whether a path was found."""
        return self.status == "path"

    def explain(self, subject: str | None = None) -> str:
        """One sentence for a failure record or a log line.

        ``subject`` names who moves, e.g. ``"robot 3"`` gives "no path: robot 3's target
        is enclosed by B, C, E"; without it, "the target" / "the goal".
        """
        if self.status == "path":
            around = f" around {', '.join(self.passes)}" if self.passes else ""
            return f"path of {self.length:.3f} m with {len(self.waypoints)} waypoint(s){around}"
        if self.status == "failed":
            return f"planner failed: {self.reason}"
        own = f"{subject}'s " if subject else "the "
        tgt = "target" if self.frame == "robot" else "goal"
        start = "position" if self.frame == "robot" else "start"
        if self.wall is None:
            if self.blocking:
                return (
                    f"no path: {own}{tgt} lies inside the collision range of "
                    f"{', '.join(self.blocking)}"
                )
            return f"no path: {own}{tgt} lies beyond {', '.join(self.bounds)}"
        names = ", ".join(sorted(set(self.blocking)))
        if self.encloses == "goal":
            return f"no path: {own}{tgt} is enclosed by {names}"
        if self.encloses == "start":
            return f"no path: {own}{start} is enclosed by {names}"
        border = " and the " + _bounds_phrase(self.bounds) if self.bounds else ""
        return f"no path: {names}{border} separate {own}{start} from its {tgt}"

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (for events and failure records)."""
        return {
            "status": self.status,
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "waypoints": self.waypoints.tolist(),
            "pieces": [p.as_dict() for p in self.pieces],
            "length": self.length if math.isfinite(self.length) else None,
            "passes": list(self.passes),
            "clearance": self.clearance,
            "boundary_clearance": self.boundary_clearance,
            "blocking": list(self.blocking),
            "bounds": list(self.bounds),
            "encloses": self.encloses,
            "wall": None if self.wall is None else self.wall.as_dict(),
            "reason": self.reason,
            "frame": self.frame,
            "stats": dict(self.stats),
        }


def _bounds_phrase(bounds: tuple[str, ...]) -> str:
    kinds = []
    if any(b.startswith("object edge") for b in bounds):
        kinds.append("object boundary")
    if any(b.startswith("container edge") for b in bounds):
        kinds.append("container boundary")
    if "balance cone" in bounds:
        kinds.append("balance cone")
    other = [b for b in bounds if not b.startswith(("object edge", "container edge", "balance"))]
    kinds += sorted(set(other))
    return " and the ".join(kinds) if kinds else "boundary"


class WaypointFollower:
    """Hands out a plan's waypoints as successive temporary targets (Sec. 3.4, 3.6).

    The reaching-temporary-target condition of Sec. 3.6 with tolerance ``tol`` (e.g.
    ``MotionParams.temp_tol``) moves on to the next waypoint; the last one is the real
    target, which the caller's own reaching-final-target condition (``goal_tol``) ends.

    Parameters
    ----------
    waypoints
        (k, 2) ``Plan.waypoints`` (k >= 1), m.
    tol
        Distance at which a waypoint counts as reached, m.

    Examples
    --------
    >>> f = WaypointFollower([[1.0, 0.0], [2.0, 0.0]], tol=0.05)
    >>> f.target([0.98, 0.0]).tolist(), f.index
    ([2.0, 0.0], 1)
    """

    def __init__(self, waypoints: ArrayLike, tol: float) -> None:
        self.waypoints = as_points(waypoints, "waypoints", allow_empty=False)
        if not _is_num(tol) or tol <= 0:
            raise InvalidInputError(f"tol must be a number > 0, got {tol!r}")
        self.tol = float(tol)
        self.index = 0

    @property
    def on_last(self) -> bool:
        """Whether the current target is the last waypoint (the real target)."""
        return self.index == self.waypoints.shape[0] - 1

    def target(self, q: ArrayLike) -> FloatArray:
        """The temporary target for a robot (or centroid) at ``q``, advancing past every
        waypoint already within ``tol`` (never past the last)."""
        p = as_point(q, "q")
        while not self.on_last and float(np.linalg.norm(self.waypoints[self.index] - p)) <= (
            self.tol
        ):
            self.index += 1
        return self.waypoints[self.index].copy()


# ---------------------------------------------------------------------------------------
# Small geometry kernels (vectorised)
# ---------------------------------------------------------------------------------------


def _perp(v: FloatArray) -> FloatArray:
    """Rotate 2-D vectors by +90 degrees."""
    return np.stack([-v[..., 1], v[..., 0]], axis=-1)


def _seg_point_dist(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    """(S, m) distance from each point c_j to each segment a_s-b_s."""
    ab = b - a  # (S, 2)
    L2 = np.einsum("ij,ij->i", ab, ab)
    L2 = np.where(L2 > 0, L2, 1.0)
    ac = c[None, :, :] - a[:, None, :]  # (S, m, 2)
    t = np.clip(np.einsum("smk,sk->sm", ac, ab) / L2[:, None], 0.0, 1.0)
    diff = ac - t[:, :, None] * ab[:, None, :]
    return np.sqrt(np.einsum("smk,smk->sm", diff, diff))


def _scene_scale(c: FloatArray, r: FloatArray, pts: FloatArray) -> float:
    allp = np.vstack([c + r[:, None], c - r[:, None], pts]) if c.size else pts
    if allp.size == 0:
        return 1.0
    return float(max(1.0, np.max(np.abs(allp))))


def _halfplane_polygon(normals: FloatArray, offsets: FloatArray, scale: float) -> FloatArray:
    """Vertices (ccw) of ``{p : N p >= e}``, which must be bounded and non-empty.

    Clips a large box (side ``2e4 * scale`` plus the offsets) by each half-plane
    (Sutherland-Hodgman on a convex polygon).
    """
    big = 1e4 * (scale + (float(np.max(np.abs(offsets))) if offsets.size else 0.0))
    poly = np.array([[-big, -big], [big, -big], [big, big], [-big, big]], dtype=float)
    for n, e in zip(normals, offsets, strict=True):
        if poly.shape[0] == 0:
            break
        s = poly @ n - e
        out: list[FloatArray] = []
        k = poly.shape[0]
        for i in range(k):
            j = (i + 1) % k
            if s[i] >= 0:
                out.append(poly[i])
            if (s[i] >= 0) != (s[j] >= 0):
                t = s[i] / (s[i] - s[j])
                out.append(poly[i] + t * (poly[j] - poly[i]))
        poly = np.array(out, dtype=float).reshape(-1, 2)
    if poly.shape[0] < 3:
        raise InvalidInputError("the container half-planes leave no region (empty container)")
    if np.max(np.abs(poly)) >= 0.999 * big:
        raise InvalidInputError("the container half-planes do not bound a region")
    return poly


def _winding(poly: FloatArray, pts: FloatArray) -> IntArray:
    """Winding numbers of the closed polygon ``poly`` around each point (Sunday 2001)."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    px = pts[:, 0][:, None]
    py = pts[:, 1][:, None]
    ay, by = a[:, 1][None, :], b[:, 1][None, :]
    cross = (b[:, 0] - a[:, 0])[None, :] * (py - ay) - (px - a[:, 0][None, :]) * (by - ay)
    up = (ay <= py) & (by > py) & (cross > 0)
    down = (ay > py) & (by <= py) & (cross < 0)
    return (np.sum(up, axis=1) - np.sum(down, axis=1)).astype(np.intp)


# ---------------------------------------------------------------------------------------
# The tangent graph and its shortest path
# ---------------------------------------------------------------------------------------


@dataclass
class _Geo:
    """Effective (inflated, relaxed) geometry of one planning pass."""

    centres: FloatArray
    radii: FloatArray
    hard: FloatArray
    index: IntArray  # row of each disc in the FreeSpace
    normals: FloatArray
    offsets: FloatArray
    bidx: IntArray  # row of each half-plane in the FreeSpace
    kdtree: Any = None  # scipy.spatial.cKDTree of the centres, built on first use


def _effective(
    space: FreeSpace, s: FloatArray, g: FloatArray, clear: float, bclear: float, tol: float
) -> _Geo:
    """Inflate discs by ``clear`` and half-planes by ``bclear``, relaxed to keep s, g free.

    A disc whose inflated radius would swallow s or g is shrunk to just below their
    distance (never below its collision radius, which s and g respect); a half-plane's
    margin likewise. Coincident discs are merged (their circles would hide each other).
    """
    kappa = 1e2 * tol
    c, r = space.centres, space.radii
    if c.shape[0]:
        ds = np.linalg.norm(c - s, axis=1)
        dg = np.linalg.norm(c - g, axis=1)
        reff = np.minimum(r + clear, np.minimum(ds, dg) - kappa)
        reff = np.maximum(reff, np.minimum(r, np.minimum(ds, dg) - kappa))
        reff = np.maximum(reff, 0.5 * r)
        # merge coincident discs (same centre and radius)
        key = np.round(np.column_stack([c, reff]) / (10 * tol)).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        keep = np.sort(first)
    else:
        reff = np.zeros(0)
        keep = np.zeros(0, dtype=np.intp)
    if space.bounded:
        sd = np.minimum(space.bound_clearance(s)[0], space.bound_clearance(g)[0])
        extra = np.clip(np.minimum(bclear, sd - kappa), 0.0, None)
        e = space.offsets + extra
    else:
        e = space.offsets.copy()
    return _Geo(
        centres=c[keep],
        radii=reff[keep],
        hard=r[keep],
        index=keep.astype(np.intp),
        normals=space.normals,
        offsets=e,
        bidx=np.arange(space.normals.shape[0], dtype=np.intp),
    )


@dataclass
class _Graph:
    n_nodes: int
    pos: FloatArray  # (N, 2)
    circle: IntArray  # (N,) -1 for s / g
    angle: FloatArray  # (N,)
    u: IntArray
    v: IntArray
    w: FloatArray
    arc: NDArray[np.bool_]
    dtheta: FloatArray  # signed angle from u to v along the arc


def _tree(geo: _Geo) -> Any:
    """A k-d tree of the disc centres (built once per pass)."""
    if geo.kdtree is None:
        from scipy.spatial import cKDTree

        geo.kdtree = cKDTree(geo.centres)
    return geo.kdtree


def _point_free(p: FloatArray, own: IntArray, geo: _Geo, tol: float) -> NDArray[np.bool_]:
    """Whether each point (on circle ``own``, -1 for none) is outside every other disc and
    inside every half-plane (within ``tol``).

    The discs near a point are found with a k-d tree: only discs whose centre lies within
    the largest radius can contain it; ``k`` grows until no such disc is left unseen.
    """
    ok = np.ones(p.shape[0], dtype=bool)
    if geo.normals.shape[0] and p.shape[0]:
        ok &= np.all(p @ geo.normals.T - geo.offsets >= -tol, axis=1)
    m = geo.centres.shape[0]
    if m == 0 or p.shape[0] == 0:
        return ok
    tree = _tree(geo)
    rmax = float(np.max(geo.radii))
    k = min(m, 4)
    todo = np.flatnonzero(ok)
    while todo.size:
        d, j = tree.query(p[todo], k=k, distance_upper_bound=rmax)
        d = d.reshape(todo.size, k)
        j = j.reshape(todo.size, k)
        valid = j < m
        jj = np.where(valid, j, 0)
        inside = valid & (d < geo.radii[jj] - tol) & (jj != own[todo][:, None])
        ok[todo] &= ~np.any(inside, axis=1)
        if k >= m:
            break
        # a point whose k-th neighbour lies within rmax may have more discs around it
        todo = todo[np.isfinite(d[:, -1]) & ok[todo]]
        k = min(m, 4 * k)
    return ok


def _pairs_hit(
    a: FloatArray, b: FloatArray, rows: IntArray, cols: IntArray, geo: _Geo, tol: float
) -> NDArray[np.bool_]:
    """For pairs (segment rows[i], disc cols[i]): does the segment enter the disc?"""
    aa = a[rows]
    ab = b[rows] - aa
    L2 = np.einsum("ij,ij->i", ab, ab)
    L2 = np.where(L2 > 0, L2, 1.0)
    ac = geo.centres[cols] - aa
    t = np.clip(np.einsum("ij,ij->i", ac, ab) / L2, 0.0, 1.0)
    diff = ac - t[:, None] * ab
    r = np.maximum(geo.radii[cols] - tol, 0.0)
    return np.einsum("ij,ij->i", diff, diff) < r * r


def _segments_free(
    a: FloatArray, b: FloatArray, geo: _Geo, tol: float, chunk: int = 2_000_000
) -> NDArray[np.bool_]:
    """Whether each segment a_s-b_s keeps ``r_j - tol`` from every centre (exact).

    Two phases with the same exact test: first against the 3 discs nearest to points
    along the segment (the midpoint, then 2 and 4 more points on the survivors: this
    rejects most blocked segments cheaply), then the survivors against every disc that
    reaches their bounding box.
    """
    ok = np.ones(a.shape[0], dtype=bool)
    m = geo.centres.shape[0]
    if m == 0 or a.shape[0] == 0:
        return ok
    if m > 16 and a.shape[0] > 64:
        tree = _tree(geo)
        # cascade: the midpoint first, then more points along the survivors
        for ts in ((0.5,), (0.25, 0.75), (0.125, 0.375, 0.625, 0.875)):
            idx = np.flatnonzero(ok)
            if idx.size == 0:
                break
            tt = np.asarray(ts)
            ai, bi = a[idx], b[idx]
            samples = (ai[:, None, :] + tt[None, :, None] * (bi - ai)[:, None, :]).reshape(-1, 2)
            _, j = tree.query(samples, k=3)
            cols = j.reshape(idx.size, -1)
            rows = np.repeat(idx, cols.shape[1])
            hit = _pairs_hit(a, b, rows, cols.ravel(), geo, tol)
            ok[rows[hit]] = False
    cand = np.flatnonzero(ok)
    lo_box = np.minimum(a, b)
    hi_box = np.maximum(a, b)
    step = max(1, chunk // m)
    for lo in range(0, cand.size, step):
        idx = cand[lo : lo + step]
        near = np.all(
            (geo.centres[None, :, :] > lo_box[idx, None, :] - geo.radii[None, :, None])
            & (geo.centres[None, :, :] < hi_box[idx, None, :] + geo.radii[None, :, None]),
            axis=-1,
        )
        rr, cols = np.nonzero(near)
        if rr.size == 0:
            continue
        hit = _pairs_hit(a, b, idx[rr], cols, geo, tol)
        ok[idx[rr[hit]]] = False
    return ok


def _build_graph(geo: _Geo, s: FloatArray, g: FloatArray, tol: float) -> _Graph:
    """The tangent graph of s, g and the inflated discs (see the module docstring)."""
    C, R = geo.centres, geo.radii
    m = C.shape[0]
    # -- dead circles: inside another disc, or outside a half-plane ----------------------
    dead = np.zeros(m, dtype=bool)
    if m:
        D = np.linalg.norm(C[:, None, :] - C[None, :, :], axis=-1)
        np.fill_diagonal(D, np.inf)
        dead |= np.any(D + R[:, None] <= R[None, :] + tol, axis=1)
        if geo.normals.shape[0]:
            a_hp = (geo.offsets[None, :] - C @ geo.normals.T) / R[:, None]  # (m, k)
            dead |= np.any(a_hp >= 1.0 - 1e-12, axis=1)
    seg_a: list[FloatArray] = []
    seg_b: list[FloatArray] = []
    cir_a: list[IntArray] = []
    cir_b: list[IntArray] = []
    # -- tangents from s and g ----------------------------------------------------------
    for node, p in ((0, s), (1, g)):
        if m == 0:
            break
        dv = p - C
        d = np.linalg.norm(dv, axis=1)
        ok = (d > R) & ~dead
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            continue
        u = dv[idx] / d[idx, None]
        ca = R[idx] / d[idx]
        sa = np.sqrt(np.clip(1.0 - ca * ca, 0.0, None))
        for sign in (1.0, -1.0):
            nvec = u * ca[:, None] + sign * _perp(u) * sa[:, None]
            t = C[idx] + R[idx, None] * nvec
            seg_a.append(np.broadcast_to(p, t.shape).copy())
            seg_b.append(t)
            cir_a.append(np.full(idx.size, -1 - node, dtype=np.intp))
            cir_b.append(idx.astype(np.intp))
    # -- bitangents ---------------------------------------------------------------------
    if m >= 2:
        pi, pj = np.triu_indices(m, 1)
        live = ~(dead[pi] | dead[pj])
        pi, pj = pi[live], pj[live]
        dv = C[pj] - C[pi]
        d = np.linalg.norm(dv, axis=1)
        v = dv / d[:, None]
        vp = _perp(v)
        for inner in (False, True):
            cos_phi = ((R[pi] + R[pj]) if inner else (R[pi] - R[pj])) / d
            ok = np.abs(cos_phi) < 1.0 - 1e-12
            ii, jj = pi[ok], pj[ok]
            cp = cos_phi[ok]
            sp = np.sqrt(1.0 - cp * cp)
            for sign in (1.0, -1.0):
                nvec = v[ok] * cp[:, None] + sign * vp[ok] * sp[:, None]
                ta = C[ii] + R[ii, None] * nvec
                tb = C[jj] + (-1.0 if inner else 1.0) * R[jj, None] * nvec
                seg_a.append(ta)
                seg_b.append(tb)
                cir_a.append(ii.astype(np.intp))
                cir_b.append(jj.astype(np.intp))
    if seg_a:
        A = np.vstack(seg_a)
        B = np.vstack(seg_b)
        ca_ = np.concatenate(cir_a)
        cb_ = np.concatenate(cir_b)
    else:
        A = B = np.zeros((0, 2))
        ca_ = cb_ = np.zeros(0, dtype=np.intp)
    # endpoint tests first (cheap), then the segment test on the survivors
    okA = np.where(ca_ < 0, True, _point_free(A, np.maximum(ca_, -1), geo, tol))
    okB = _point_free(B, cb_, geo, tol)
    keep = okA & okB
    A, B, ca_, cb_ = A[keep], B[keep], ca_[keep], cb_[keep]
    keep = _segments_free(A, B, geo, tol)
    A, B, ca_, cb_ = A[keep], B[keep], ca_[keep], cb_[keep]
    # -- nodes: 0 = s, 1 = g, then every surviving tangent point -------------------------
    n_tan_a = int(np.count_nonzero(ca_ >= 0))
    idx_a = np.where(ca_ >= 0)[0]
    ns = A.shape[0]
    node_a = np.empty(ns, dtype=np.intp)
    node_a[ca_ == -1] = 0
    node_a[ca_ == -2] = 1
    node_a[idx_a] = 2 + np.arange(n_tan_a)
    node_b = 2 + n_tan_a + np.arange(ns)
    n_nodes = 2 + n_tan_a + ns
    pos = np.vstack([s[None, :], g[None, :], A[idx_a], B])
    circle = np.concatenate([[-1, -1], ca_[idx_a], cb_]).astype(np.intp)
    angle = np.zeros(n_nodes)
    on = circle >= 0
    rel = pos[on] - C[circle[on]]
    angle[on] = np.mod(np.arctan2(rel[:, 1], rel[:, 0]), _TWO_PI)
    seg_len = np.linalg.norm(B - A, axis=1)
    u_list = [node_a]
    v_list = [node_b]
    w_list = [seg_len]
    arc_list = [np.zeros(ns, dtype=bool)]
    dth_list = [np.zeros(ns)]
    # direct segment s-g
    if _segments_free(s[None, :], g[None, :], geo, tol)[0]:
        u_list.append(np.array([0], dtype=np.intp))
        v_list.append(np.array([1], dtype=np.intp))
        w_list.append(np.array([float(np.linalg.norm(g - s))]))
        arc_list.append(np.zeros(1, dtype=bool))
        dth_list.append(np.zeros(1))
    # -- arcs: consecutive nodes of one circle with no blocked interval between ----------
    bar_c: list[IntArray] = []
    bar_t: list[FloatArray] = []
    if m >= 2:
        bi, bj = np.nonzero(
            (D < R[:, None] + R[None, :] - 2 * tol) & (D > np.abs(R[:, None] - R[None, :]))
        )
        rel = C[bj] - C[bi]
        bar_c.append(bi.astype(np.intp))
        bar_t.append(np.mod(np.arctan2(rel[:, 1], rel[:, 0]), _TWO_PI))
    if m and geo.normals.shape[0]:
        ii, kk = np.nonzero((a_hp > -1.0) & (a_hp < 1.0))
        nk = -geo.normals[kk]
        bar_c.append(ii.astype(np.intp))
        bar_t.append(np.mod(np.arctan2(nk[:, 1], nk[:, 0]), _TWO_PI))
    nodes_on = np.flatnonzero(on)
    all_c = np.concatenate([circle[nodes_on], *bar_c]) if bar_c else circle[nodes_on]
    all_t = np.concatenate([angle[nodes_on], *bar_t]) if bar_t else angle[nodes_on]
    all_id = np.concatenate([nodes_on, -np.ones(sum(x.size for x in bar_c), dtype=np.intp)]).astype(
        np.intp
    )
    if all_c.size:
        order = np.lexsort((all_t, all_c))
        sc, st, sid = all_c[order], all_t[order], all_id[order]
        # next element within the same circle, cyclically
        starts = np.flatnonzero(np.r_[True, sc[1:] != sc[:-1]])
        ends = np.r_[starts[1:], sc.size]
        nxt = np.arange(1, sc.size + 1)
        nxt[ends - 1] = starts
        dth = st[nxt] - st
        dth[ends - 1] += _TWO_PI
        pair = (sid >= 0) & (sid[nxt] >= 0) & (nxt != np.arange(sc.size))
        au, av = sid[pair], sid[nxt][pair]
        ad = dth[pair]
        u_list.append(au)
        v_list.append(av)
        w_list.append(R[sc[pair]] * ad)
        arc_list.append(np.ones(au.size, dtype=bool))
        dth_list.append(ad)
    return _Graph(
        n_nodes=n_nodes,
        pos=pos,
        circle=circle,
        angle=angle,
        u=np.concatenate(u_list),
        v=np.concatenate(v_list),
        w=np.concatenate(w_list),
        arc=np.concatenate(arc_list),
        dtheta=np.concatenate(dth_list),
    )


def _shortest(graph: _Graph) -> tuple[float, list[int], list[int]] | None:
    """Dijkstra from node 0 (s) to node 1 (g); (length, nodes, edge indices) or None."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    ne = graph.u.size
    if ne == 0:
        return None
    # both directions; for parallel edges keep the lightest (csr would add them up)
    uu = np.concatenate([graph.u, graph.v])
    vv = np.concatenate([graph.v, graph.u])
    ww = np.maximum(np.concatenate([graph.w, graph.w]), 1e-300)
    eid = np.concatenate([np.arange(ne), np.arange(ne)])
    order = np.lexsort((ww, vv, uu))
    uu, vv, ww, eid = uu[order], vv[order], ww[order], eid[order]
    first = np.r_[True, (uu[1:] != uu[:-1]) | (vv[1:] != vv[:-1])]
    uu, vv, ww, eid = uu[first], vv[first], ww[first], eid[first]
    mat = csr_matrix((ww, (uu, vv)), shape=(graph.n_nodes, graph.n_nodes))
    dist, pred = dijkstra(mat, directed=True, indices=0, return_predecessors=True)
    if not math.isfinite(float(dist[1])):
        return None
    nodes = [1]
    while nodes[-1] != 0:
        nodes.append(int(pred[nodes[-1]]))
    nodes.reverse()
    key = uu.astype(np.int64) * graph.n_nodes + vv
    edges = []
    for a, b in itertools.pairwise(nodes):
        k = int(np.searchsorted(key, a * graph.n_nodes + b))
        edges.append(int(eid[k]))
    return float(dist[1]), nodes, edges


def _subset(geo: _Geo, mask: NDArray[np.bool_]) -> _Geo:
    return _Geo(
        centres=geo.centres[mask],
        radii=geo.radii[mask],
        hard=geo.hard[mask],
        index=geo.index[mask],
        normals=geo.normals,
        offsets=geo.offsets,
        bidx=geo.bidx,
    )


def _solve(
    geo: _Geo, s: FloatArray, g: FloatArray, tol: float
) -> tuple[tuple[float, list[int], list[int]] | None, _Graph, _Geo, int, int]:
    """Shortest path with the discs pruned to an ellipse around s and g (exact).

    Every point x of a path of length L from s to g has ``|x - s| + |x - g| <= L``: the
    path lies in the ellipse E(L) with foci s, g. A disc with ``|c - s| + |c - g| - 2 r >
    L0`` cannot meet E(L0). So the graph is built for the discs that may meet E(L0) only;
    a path found of length L <= L0 misses every other disc and is the shortest of the
    full problem (more discs never shorten it). A longer one enlarges L0 and repeats. No
    path among a subset of the discs means none among all of them (removing obstacles
    only adds free space), and a wall of the subset is a wall of the whole.

    Returns (found, graph, geometry used, nodes built, edges built).
    """
    m = geo.centres.shape[0]
    lower = (
        np.linalg.norm(geo.centres - s, axis=1)
        + np.linalg.norm(geo.centres - g, axis=1)
        - 2 * geo.radii
    )
    limit = 1.25 * float(np.linalg.norm(g - s)) + (4.0 * float(np.max(geo.radii)) if m else 0)
    nodes = edges = 0
    while True:
        mask = lower <= limit
        full = bool(np.all(mask))
        sub = geo if full else _subset(geo, mask)
        graph = _build_graph(sub, s, g, tol)
        nodes += graph.n_nodes
        edges += int(graph.u.size)
        found = _shortest(graph)
        if found is None or full or found[0] <= limit:
            return found, graph, sub, nodes, edges
        limit = max(found[0], 1.5 * limit)


def _pieces(
    graph: _Graph, geo: _Geo, space: FreeSpace, nodes: list[int], edges: list[int]
) -> list[PathPiece]:
    out: list[PathPiece] = []
    for a, b, e in zip(nodes[:-1], nodes[1:], edges, strict=True):
        pa, pb = graph.pos[a], graph.pos[b]
        if graph.arc[e]:
            ci = int(graph.circle[a])
            dth = float(graph.dtheta[e]) * (1.0 if graph.u[e] == a else -1.0)
            r = float(geo.radii[ci])
            if abs(dth) * r <= 1e-12:
                continue
            prev = out[-1] if out else None
            if (
                prev is not None
                and prev.kind == "arc"
                and prev.disc == space.labels[int(geo.index[ci])]
                and prev.dtheta is not None
                and prev.dtheta * dth > 0
            ):
                # consecutive arc edges of one circle, same sense: one arc piece
                out[-1] = PathPiece(
                    "arc",
                    prev.start,
                    pb.copy(),
                    prev.length + abs(dth) * r,
                    disc=prev.disc,
                    centre=prev.centre,
                    radius=prev.radius,
                    theta0=prev.theta0,
                    dtheta=prev.dtheta + dth,
                )
                continue
            out.append(
                PathPiece(
                    "arc",
                    pa.copy(),
                    pb.copy(),
                    abs(dth) * r,
                    disc=space.labels[int(geo.index[ci])],
                    centre=geo.centres[ci].copy(),
                    radius=r,
                    theta0=float(graph.angle[a]),
                    dtheta=dth,
                )
            )
        else:
            length = float(np.linalg.norm(pb - pa))
            if length <= 1e-12:
                continue
            out.append(PathPiece("segment", pa.copy(), pb.copy(), length))
    return out


def _circumscribed(
    pc: PathPiece,
    r: float,
    overshoot: float,
    max_step: float | None,
    geo: _Geo,
    space: FreeSpace,
    row: int,
) -> list[FloatArray] | None:
    """Waypoints of an arc as a circumscribed polyline (every chord tangent to the circle).

    With k pieces of angle theta the vertices lie at radius ``r / cos(theta / 2)``, on
    the tangents at the ends of each piece, so every chord keeps distance ``>= r`` from the
    centre. The vertices overshoot the arc by ``r (1 / cos(theta / 2) - 1) <= overshoot``;
    None if a vertex would leave the container or enter another disc's collision range
    (the caller then uses inscribed chords).
    """
    assert pc.centre is not None and pc.theta0 is not None and pc.dtheta is not None
    half = math.acos(r / (r + overshoot))
    k = max(1, math.ceil(abs(pc.dtheta) / (2.0 * half)))
    if max_step is not None:
        k = max(k, math.ceil(abs(pc.dtheta) * r / max_step))
    k = min(k, _MAX_ARC_PIECES)
    th = pc.dtheta / k
    rv = r / math.cos(th / 2)
    ang = pc.theta0 + th * (np.arange(k) + 0.5)
    verts = pc.centre + rv * np.column_stack([np.cos(ang), np.sin(ang)])
    if geo.normals.shape[0] and np.any(verts @ geo.normals.T - geo.offsets < 0):
        return None
    others = np.ones(space.n_discs, dtype=bool)
    others[int(geo.index[row])] = False
    if np.any(others) and np.min(space.disc_clearance(verts)[:, others]) < 0:
        return None
    return [*verts, pc.end.copy()]


def _waypoints(
    pieces: list[PathPiece], geo: _Geo, space: FreeSpace, sagitta: float, max_step: float | None
) -> FloatArray:
    """Temporary targets along the pieces: chords within ``sagitta`` of each arc."""
    label_row = {space.labels[int(j)]: k for k, j in enumerate(geo.index)}
    pts: list[FloatArray] = []
    for pc in pieces:
        if pc.kind == "segment":
            k = 1 if max_step is None else max(1, math.ceil(pc.length / max_step))
            for i in range(1, k + 1):
                pts.append(pc.start + (pc.end - pc.start) * (i / k))
            continue
        assert pc.centre is not None and pc.radius is not None and pc.dtheta is not None
        assert pc.theta0 is not None and pc.disc is not None
        r = pc.radius
        row = label_row[pc.disc]
        # (r - hard) is the disc's clearance, r = hard + clear unless relaxed; the
        # rounding of (hard + clear) - hard must not make a full disc look relaxed
        if r - float(geo.hard[row]) < 2 * sagitta - 1e-12 * max(1.0, r):
            # a relaxed disc (s or g inside its clearance band): too little room for
            # inscribed chords; circumscribe instead (chords tangent to the circle)
            outer = _circumscribed(pc, r, sagitta, max_step, geo, space, row)
            if outer is not None:
                pts += outer
                continue
        half = math.acos(max(-1.0, 1.0 - sagitta / r)) if sagitta < r else math.pi / 2
        k = max(1, math.ceil(abs(pc.dtheta) / (2.0 * half)))
        if max_step is not None:
            k = max(k, math.ceil(2 * r * math.sin(abs(pc.dtheta) / 2) / max_step))
        k = min(k, _MAX_ARC_PIECES)
        for i in range(1, k + 1):
            th = pc.theta0 + pc.dtheta * (i / k)
            pts.append(pc.centre + r * np.array([math.cos(th), math.sin(th)]))
        pts[-1] = pc.end.copy()
    if not pts:
        return np.zeros((0, 2))
    arr = np.array(pts, dtype=float)
    keep = np.r_[True, np.linalg.norm(np.diff(arr, axis=0), axis=1) > 1e-9]
    return arr[keep]


# ---------------------------------------------------------------------------------------
# Separating walls (the proof that there is no path)
# ---------------------------------------------------------------------------------------


def separating_wall(
    space: FreeSpace,
    start: ArrayLike,
    goal: ArrayLike,
    *,
    clearance: float = 0.0,
    boundary_clearance: float = 0.0,
    tol: float = 1e-9,
) -> Wall | None:
    """A closed curve of obstacle material separating ``start`` from ``goal``, or None.

    The obstacles are the discs inflated by ``clearance`` (relaxed around the start and
    goal as in :func:`plan_path`) and the outside of the container with its half-planes
    moved in by ``boundary_clearance``. The curve is a fundamental cycle of the overlap
    graph (discs i, j linked when ``|c_i - c_j| < r_i + r_j``; a disc linked to the
    outside E for every container line it crosses), realised by the segments between
    centres, a radius from a centre to a point beyond the crossed line, and the container
    boundary (pushed out by a tolerance) between two such points. Returned when its
    winding numbers about start and goal differ: then every path from start to goal
    crosses it. None means the free space connects them (see the module docstring).
    """
    s = as_point(start, "start")
    g = as_point(goal, "goal")
    geo = _effective(space, s, g, float(clearance), float(boundary_clearance), tol)
    return _wall(geo, space, s, g, tol)


def _wall(geo: _Geo, space: FreeSpace, s: FloatArray, g: FloatArray, tol: float) -> Wall | None:
    tc = 10.0 * tol  # certificate tolerance: strictly inside the tolerant obstacles
    C, R = geo.centres, geo.radii
    m = C.shape[0]
    if m == 0:
        return None
    rho = R - tc
    # -- overlap graph ------------------------------------------------------------------
    eu: list[int] = []
    ev: list[int] = []
    ec: list[int] = []  # contact half-plane for edges to E (-1 for disc-disc)
    D = np.linalg.norm(C[:, None, :] - C[None, :, :], axis=-1)
    li, lj = np.nonzero(np.triu(D < rho[:, None] + rho[None, :], 1))
    eu += li.tolist()
    ev += lj.tolist()
    ec += [-1] * li.size
    E = m  # the outside of the container
    contact: dict[int, FloatArray] = {}
    poly: FloatArray | None = None
    if geo.normals.shape[0]:
        e_out = geo.offsets - tc  # closing curve: the container pushed out by tc
        poly = _halfplane_polygon(geo.normals, e_out, _scene_scale(C, R, np.vstack([s, g])))
        depth = C @ geo.normals.T - e_out[None, :]  # (m, k) signed distance of centres
        ii, kk = np.nonzero(depth < rho[:, None] - tc)
        for i, k in zip(ii.tolist(), kk.tolist(), strict=True):
            contact[len(eu)] = C[i] - rho[i] * geo.normals[k]
            eu.append(i)
            ev.append(E)
            ec.append(k)
    n_nodes = m + 1
    adj: list[list[tuple[int, int]]] = [[] for _ in range(n_nodes)]
    for k, (a, b) in enumerate(zip(eu, ev, strict=True)):
        adj[a].append((b, k))
        adj[b].append((a, k))
    # -- BFS spanning forest ----------------------------------------------------------
    parent = [-1] * n_nodes
    pedge = [-1] * n_nodes
    depth_n = [-1] * n_nodes
    tree = set()
    for root in [E, *range(m)] if contact else range(m):
        if depth_n[root] >= 0:
            continue
        depth_n[root] = 0
        dq = deque([root])
        while dq:
            x = dq.popleft()
            for y, k in adj[x]:
                if depth_n[y] < 0:
                    depth_n[y] = depth_n[x] + 1
                    parent[y], pedge[y] = x, k
                    tree.add(k)
                    dq.append(y)
    pts = np.vstack([s, g])
    best: Wall | None = None
    best_key: tuple[int, int] | None = None
    for k in range(len(eu)):
        if k in tree:
            continue
        cyc_nodes, cyc_edges = _fundamental_cycle(eu[k], ev[k], k, parent, pedge, depth_n)
        curve, bounds = _realise(cyc_nodes, cyc_edges, C, E, contact, ec, poly, geo)
        w = _winding(curve, pts)
        if w[0] == w[1]:
            continue
        discs = [n for n in cyc_nodes if n != E]
        key = (1 if bounds else 0, len(discs))
        if best_key is None or key < best_key:
            labels = tuple(space.labels[int(geo.index[n])] for n in discs)
            blabels = tuple(dict.fromkeys(space.bound_labels[int(geo.bidx[b])] for b in bounds))
            if bounds:
                enc: Literal["start", "goal", "separates"] = "separates"
            elif w[0] == 0:
                enc = "goal"
            elif w[1] == 0:
                enc = "start"
            else:
                enc = "separates"
            best = Wall(labels, blabels, curve, int(w[0]), int(w[1]), enc)
            best_key = key
    return best


def _fundamental_cycle(
    a: int, b: int, k: int, parent: list[int], pedge: list[int], depth: list[int]
) -> tuple[list[int], list[int]]:
    """Nodes n_0..n_{L-1} and edges e_i (n_i -> n_{i+1}, cyclically) of the cycle of edge k."""
    pa, ea = [a], []
    pb, eb = [b], []
    x, y = a, b
    while depth[x] > depth[y]:
        ea.append(pedge[x])
        x = parent[x]
        pa.append(x)
    while depth[y] > depth[x]:
        eb.append(pedge[y])
        y = parent[y]
        pb.append(y)
    while x != y:
        ea.append(pedge[x])
        x = parent[x]
        pa.append(x)
        eb.append(pedge[y])
        y = parent[y]
        pb.append(y)
    # a -> ... -> lca (pa), lca -> ... -> b (reverse pb), then b -> a via edge k
    nodes = pa + pb[-2::-1]
    edges = ea + eb[::-1] + [k]
    return nodes, edges


def _realise(
    nodes: list[int],
    edges: list[int],
    C: FloatArray,
    E: int,
    contact: dict[int, FloatArray],
    ec: list[int],
    poly: FloatArray | None,
    geo: _Geo,
) -> tuple[FloatArray, list[int]]:
    """The closed curve of a graph cycle, and the half-planes it uses."""
    L = len(nodes)
    # rotate so that the cycle starts at a disc
    r0 = next(i for i, n in enumerate(nodes) if n != E)
    nodes = nodes[r0:] + nodes[:r0]
    edges = edges[r0:] + edges[:r0]
    curve: list[FloatArray] = [C[nodes[0]]]
    bounds: list[int] = []
    for i in range(L):
        nxt = nodes[(i + 1) % L]
        e = edges[i]
        if nxt == E:
            p = contact[e]
            curve += [p, _project(poly, p)]  # type: ignore[arg-type]
            bounds.append(ec[e])
        elif nodes[i] == E:
            p = contact[e]
            q = _project(poly, p)  # type: ignore[arg-type]
            curve += _boundary_walk(poly, curve[-1], q)  # type: ignore[arg-type]
            curve += [q, p, C[nxt]]
            bounds.append(ec[e])
        elif i + 1 < L:
            curve.append(C[nxt])
    return np.array(curve, dtype=float), bounds


def _project(poly: FloatArray, p: FloatArray) -> FloatArray:
    """Nearest point of the convex polygon's boundary to p."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    proj = a + t[:, None] * ab
    return proj[int(np.argmin(np.linalg.norm(proj - p, axis=1)))]


def _boundary_walk(poly: FloatArray, p: FloatArray, q: FloatArray) -> list[FloatArray]:
    """Vertices of the polygon boundary passed walking counter-clockwise from p to q."""
    k = poly.shape[0]

    def locate(x: FloatArray) -> float:
        a = poly
        b = np.roll(poly, -1, axis=0)
        ab = b - a
        t = np.clip(np.einsum("ij,ij->i", x - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        d = np.linalg.norm(a + t[:, None] * ab - x, axis=1)
        j = int(np.argmin(d))
        return j + float(t[j])

    sp, sq = locate(p), locate(q)
    if sq < sp:
        sq += k
    out = []
    j = math.floor(sp) + 1
    while j <= sq:
        out.append(poly[j % k])
        j += 1
    return out


# ---------------------------------------------------------------------------------------
# The planner
# ---------------------------------------------------------------------------------------


def plan_path(
    space: FreeSpace,
    start: ArrayLike,
    goal: ArrayLike,
    params: PlannerParams | None = None,
) -> Plan:
    """Shortest collision-free path from ``start`` to ``goal``, or a proof that none exists.

    The tangent graph of the discs inflated by ``params.clearance`` (and the container
    moved in by ``params.boundary_clearance``) is searched with Dijkstra; if it has no
    path, the search is repeated with ``min_clearance`` / ``min_boundary_clearance``; if
    that has none either, :func:`separating_wall` proves the free space disconnected
    (``status="no_path"``), or the plan says ``"failed"``. Completeness, optimality and
    the waypoint rule are derived in the module docstring.

    Parameters
    ----------
    space
        The free space (:func:`robot_free_space`, :func:`transport_free_space`).
    start
        Where the robot (or centroid) is (2,), m. It must be free (clear of every
        collision range and inside the container, within ``params.tol``).
    goal
        Where it should go (2,), m. A goal inside a collision range or outside the
        container gives ``status="no_path"`` naming the obstacle.
    params
        Margins and tolerances (default :class:`PlannerParams`).

    Returns
    -------
    Plan

    Raises
    ------
    InvalidInputError
        If ``space`` is not a FreeSpace, or the start is not free.
    """
    t0 = time.perf_counter()
    if not isinstance(space, FreeSpace):
        raise InvalidInputError(f"space must be a FreeSpace, got {type(space).__name__}")
    params = PlannerParams() if params is None else params
    if not isinstance(params, PlannerParams):
        raise InvalidInputError(f"params must be PlannerParams, got {type(params).__name__}")
    s = as_point(start, "start")
    g = as_point(goal, "goal")
    tol = params.tol
    what = "robot" if space.frame == "robot" else "centroid"
    # -- the start must be free; a blocked goal is a (trivial) proof of no path ---------
    if space.n_discs:
        dc = space.disc_clearance(s)[0]
        j = int(np.argmin(dc))
        if dc[j] < -tol:
            raise InvalidInputError(
                f"the start {s.tolist()} is not free: it lies {-dc[j]:.4g} m inside the "
                f"collision range of {space.labels[j]}"
            )
    if space.bounded:
        bc = space.bound_clearance(s)[0]
        k = int(np.argmin(bc))
        if bc[k] < -tol:
            raise InvalidInputError(
                f"the start {s.tolist()} is not free: it lies {-bc[k]:.4g} m beyond "
                f"{space.bound_labels[k]}"
            )
    empty = np.zeros((0, 2))

    def result(status: PlanStatus, clear: float, bclear: float, **kw: Any) -> Plan:
        stats = dict(kw.pop("stats", {}))
        stats.update(discs=space.n_discs, time=time.perf_counter() - t0)
        base: dict[str, Any] = dict(waypoints=empty, pieces=(), length=math.inf, passes=())
        base.update(kw)
        return Plan(
            status=status,
            start=s.copy(),
            goal=g.copy(),
            clearance=clear,
            boundary_clearance=bclear,
            frame=space.frame,
            stats=stats,
            **base,
        )

    if space.n_discs:
        dg = space.disc_clearance(g)[0]
        j = int(np.argmin(dg))
        if dg[j] < -tol:
            return result(
                "no_path",
                0.0,
                0.0,
                blocking=(space.labels[j],),
                encloses="goal",
                reason=(
                    f"the goal {np.round(g, 4).tolist()} lies inside the collision range of "
                    f"{space.labels[j]} ({-dg[j]:.4f} m deep)"
                    + (
                        f": the {what} cannot stand there"
                        if space.frame == "robot"
                        else ": a robot would stand there"
                    )
                ),
            )
    if space.bounded:
        bg = space.bound_clearance(g)[0]
        k = int(np.argmin(bg))
        if bg[k] < -tol:
            return result(
                "no_path",
                0.0,
                0.0,
                bounds=(space.bound_labels[k],),
                encloses="goal",
                reason=(
                    f"the goal {np.round(g, 4).tolist()} lies {-bg[k]:.4f} m beyond "
                    f"{space.bound_labels[k]}"
                ),
            )
    if float(np.linalg.norm(g - s)) <= tol:
        return result(
            "path",
            params.clearance,
            params.boundary_clearance,
            waypoints=g[None, :].copy(),
            length=0.0,
        )
    exit_point = pinch_exit(space, s, params)
    if exit_point is not None:
        return _backed_off(space, s, exit_point, g, params)
    passes_try = [(params.clearance, params.boundary_clearance)]
    if (params.min_clearance, params.min_boundary_clearance) != passes_try[0]:
        passes_try.append((params.min_clearance, params.min_boundary_clearance))
    nodes_total = edges_total = 0
    geo: _Geo | None = None
    for attempt, (clear, bclear) in enumerate(passes_try, start=1):
        geo = _effective(space, s, g, clear, bclear, tol)
        found, graph, geo, n_nodes, n_edges = _solve(geo, s, g, tol)
        nodes_total += n_nodes
        edges_total += n_edges
        if found is None:
            logger.debug("plan: no path with clearance %.4g m (pass %d)", clear, attempt)
            continue
        length, nodes, edges = found
        pieces = _pieces(graph, geo, space, nodes, edges)
        sag = params.sagitta if params.sagitta is not None else 0.5 * clear
        sag = min(sag, 0.5 * clear)
        wps = _waypoints(pieces, geo, space, sag, params.max_step)
        passes = []
        for pc in pieces:
            if pc.kind == "arc" and (not passes or passes[-1] != pc.disc):
                passes.append(pc.disc)
        logger.debug("plan: %.3f m, %d waypoints, around %s", length, len(wps), passes)
        return result(
            "path",
            clear,
            bclear,
            waypoints=wps,
            pieces=tuple(pieces),
            length=length,
            passes=tuple(p for p in passes if p is not None),
            stats={"nodes": nodes_total, "edges": edges_total, "passes": attempt},
        )
    assert geo is not None
    clear, bclear = passes_try[-1]
    wall = _wall(geo, space, s, g, tol)
    stats = {"nodes": nodes_total, "edges": edges_total, "passes": len(passes_try)}
    if wall is not None:
        reason = (
            f"no way for the {what} that keeps {clear:g} m beyond the collision ranges: "
            f"{', '.join(wall.discs)}"
            + (f" and {', '.join(wall.bounds)}" if wall.bounds else "")
            + " form a closed wall between the start and the goal"
        )
        return result(
            "no_path",
            clear,
            bclear,
            blocking=wall.discs,
            bounds=wall.bounds,
            encloses=wall.encloses,
            wall=wall,
            reason=reason,
            stats=stats,
        )
    return result(
        "failed",
        clear,
        bclear,
        reason=(
            "the tangent graph has no path from the start to the goal, but no wall of "
            "obstacles separates them (a passage within the numerical tolerance "
            f"tol = {tol:g} m?)"
        ),
        stats=stats,
    )


#: A start is pinched when its best exit direction keeps less than this first-order rate
#: (cosine) from every near disc: a free wedge narrower than about 2 x 5.7 degrees.
_PINCH_RATE = 0.1
#: A best exit rate down to minus this still counts (discs exactly tangent: the common
#: tangent leaves both at second order; the exit segment is checked exactly).
_PINCH_SLACK = 1e-6


def pinch_exit(
    space: FreeSpace, start: ArrayLike, params: PlannerParams | None = None
) -> FloatArray | None:
    """A backed-off point for a start pinched between discs, or ``None`` (beyond the thesis).

    A point that lies within ``params.clearance`` of two or more discs whose outward
    normals nearly oppose each other (two robots on the barrier of one obstacle from
    opposite sides, or a robot between two obstacles) has free directions only in a thin
    wedge around their common tangent. A velocity filter that keeps every clearance
    non-decreasing to first order (the control barrier rows ``g_i . v >= -gamma h_i`` of
    :mod:`mrs_convex.safety`, with ``h_i`` ~ 0) then admits almost nothing, and a plan
    that leaves along the wrong side of the tangent is held for good (campaign mission
    715 of seed 2026). The exit: the unit direction d that maximises
    ``min_i g_i . d`` over the near discs (g_i the outward unit normal of disc i at the
    start; the optimum of this max-min on the circle lies at some g_i or where two rates
    are equal, d perpendicular to g_i - g_j), when that best rate is below 0.1 (a pinch), and
    the nearest point ``start + s d`` at which every disc keeps ``params.clearance``
    (``s`` up to four collision radii, the segment free and inside the container). Moving
    along d increases every near clearance at first order, so the filter accepts it;
    the plan then starts from that point (:func:`plan_path`).

    Parameters
    ----------
    space
        The free space.
    start
        The trapped point (2,), m.
    params
        Planner margins (default :class:`PlannerParams`).

    Returns
    -------
    numpy.ndarray or None
        The exit point (2,), or ``None`` when the start is not pinched or no exit
        keeps the clearance.
    """
    params = PlannerParams() if params is None else params
    s = as_point(start, "start")
    if space.n_discs < 2:
        return None
    dc = space.disc_clearance(s)[0]
    near = np.flatnonzero(dc < params.clearance)
    if near.shape[0] < 2:
        return None
    g = s - space.centres[near]
    norm = np.linalg.norm(g, axis=1)
    if np.any(norm <= params.tol):
        return None
    g = g / norm[:, None]
    # max_d min_i g_i . d on the unit circle: at some g_i, or where two rates are equal
    # (d perpendicular to g_i - g_j)
    i, j = np.triu_indices(g.shape[0], 1)
    diff = g[i] - g[j]
    keep = np.linalg.norm(diff, axis=1) > params.tol
    perp = _perp(diff[keep])
    perp = perp / np.linalg.norm(perp, axis=1)[:, None]
    dirs = np.vstack([g, perp, -perp])
    rate = np.min(dirs @ g.T, axis=1)
    best = int(np.argmax(rate))
    if not -_PINCH_SLACK < rate[best] < _PINCH_RATE:
        return None  # a wide free wedge (no pinch), or no direction leaves every disc
    d = dirs[best]
    reach = 4.0 * float(np.max(space.radii))
    for step in np.linspace(reach / 64.0, reach, 64):
        p = s + step * d
        if float(np.min(space.disc_clearance(p))) < params.clearance:
            continue
        if space.bounded and float(np.min(space.bound_clearance(p))) < 0.0:
            return None
        if space.segment_clearance(s, p) < -params.tol:
            return None  # every later p's segment contains this one: it cannot clear
        return p
    return None


def _backed_off(
    space: FreeSpace, s: FloatArray, exit_point: FloatArray, g: FloatArray, params: PlannerParams
) -> Plan:
    """The plan from a pinched start: the straight exit (:func:`pinch_exit`), then the
    shortest path from the exit point. The exit segment is free, so the exit lies in the
    start's component of F: a proof of no path from the exit is one from the start."""
    sub = plan_path(space, exit_point, g, params)
    stats = {**sub.stats, "backoff": exit_point.tolist()}
    if sub.status != "path":
        return replace(sub, start=s.copy(), stats=stats)
    first = PathPiece("segment", s.copy(), exit_point.copy(), float(np.linalg.norm(exit_point - s)))
    return replace(
        sub,
        start=s.copy(),
        waypoints=np.vstack([exit_point[None, :], sub.waypoints]),
        pieces=(first, *sub.pieces),
        length=sub.length + first.length,
        stats=stats,
    )


# ---------------------------------------------------------------------------------------
# Escape helpers: the situation at a trap -> a plan
# ---------------------------------------------------------------------------------------


def plan_robot_escape(
    q: ArrayLike,
    target: ArrayLike,
    polygon: ConvexPolygon,
    obstacles: ArrayLike,
    labels: Sequence[str],
    *,
    rho_c: float,
    params: PlannerParams | None = None,
    boundary_margin: float = 0.0,
    supports: ArrayLike | None = None,
    centroid: ArrayLike | None = None,
    balance_margin: float = 0.0,
) -> Plan:
    """Plan a trapped repositioning robot's way to its target (Sec. 3.4, made global).

    The situation of ``reposition._move_robot`` at a local minimum: the robot at ``q``,
    its real ``target``, the object, the (m, 2) centres of everything it avoids
    (environment obstacles, failed robots, the robots standing still) and their labels.
    ``plan.waypoints`` are the successive temporary targets; ``plan.explain("robot 3")``
    is the failure sentence when ``plan.status != "path"``.

    Parameters
    ----------
    q, target
        Robot position and its real target (2,), m.
    polygon
        The object.
    obstacles, labels
        (m, 2) centres and their names.
    rho_c
        ``IAPFParams.rho_c``, m.
    params
        Planner margins.
    boundary_margin, supports, centroid, balance_margin
        See :func:`robot_free_space` (pass ``supports`` to keep the path inside the
        balance cone of Sec. 3.5).
    """
    space = robot_free_space(
        polygon,
        obstacles,
        labels,
        rho_c=rho_c,
        boundary_margin=boundary_margin,
        supports=supports,
        centroid=centroid,
        balance_margin=balance_margin,
    )
    return plan_path(space, q, target, params)


def plan_transport_escape(
    centroid: ArrayLike,
    goal: ArrayLike,
    robots: ArrayLike,
    obstacles: ArrayLike,
    labels: Sequence[str],
    *,
    rho_c: float,
    robot_ids: Sequence[int] | None = None,
    params: PlannerParams | None = None,
    container: ConvexPolygon | None = None,
) -> Plan:
    """Plan the rigid MRS's way to its goal when transport is trapped (Sec. 4.2, global).

    The situation of ``transport.transport`` at a local minimum: the centroid, the goal of
    the centroid, the (n, 2) carrying robots, the (m, 2) obstacles and failed robots and
    their labels. ``plan.waypoints`` are successive temporary targets *of the centroid*
    (each robot follows at its fixed offset).
    """
    space = transport_free_space(
        centroid,
        robots,
        obstacles,
        labels,
        rho_c=rho_c,
        robot_ids=robot_ids,
        container=container,
    )
    return plan_path(space, centroid, goal, params)
