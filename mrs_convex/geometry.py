"""Planar geometry of the object, the robots and the obstacles (thesis Sec. 2.1-2.2, 3.5).

Nothing here imports another module of the package except the exceptions: every other
stage builds on this one.

* :class:`ConvexPolygon` -- the object: validated, stored counter-clockwise, with its
  area (Eq. 2.5), centroid (Eq. 2.4), half-plane matrix M (Eq. 2.7, 2.9), signed edge
  distances and containment (Eq. 2.8).
* :class:`Obstacle` -- a labelled disc (environment obstacle or failed robot).
* :func:`convex_hull`, :func:`hull_margin` -- the support polygon of the robots and how
  deep a point (the object's centroid) lies inside it.
* :func:`balance_halfplanes` -- where one moving robot may go so that the object stays
  balanced: two half-planes (the cone of DESIGN.md, Sec. 3.5 made exact).
* :func:`angular_order`, :func:`edge_distance` -- the formation polygon of Eq. 2.1-2.3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError

__all__ = [
    "ConvexPolygon",
    "Obstacle",
    "angular_order",
    "as_point",
    "as_points",
    "balance_halfplanes",
    "convex_hull",
    "edge_distance",
    "hull_margin",
]

FloatArray = NDArray[np.float64]

#: Relative tolerance used for collinearity / repeated-vertex tests.
_REL_TOL = 1e-9


def as_point(value: ArrayLike, name: str = "point") -> FloatArray:
    """Validate one 2-D point and return it as a float array of shape (2,).

    Raises
    ------
    InvalidInputError
        If ``value`` is not two finite numbers.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be two numbers (x, y), got {value!r}") from exc
    if arr.shape != (2,):
        raise InvalidInputError(f"{name} must have shape (2,), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def as_points(value: ArrayLike, name: str = "points", *, allow_empty: bool = True) -> FloatArray:
    """Validate an array of 2-D points and return it as a float array of shape (m, 2).

    Raises
    ------
    InvalidInputError
        If ``value`` is not an (m, 2) array of finite numbers.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be an (m, 2) array of numbers") from exc
    if arr.size == 0 and allow_empty:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInputError(f"{name} must have shape (m, 2), got shape {arr.shape}")
    if arr.shape[0] == 0 and not allow_empty:
        raise InvalidInputError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InvalidInputError(f"{name} must be finite; row {bad[0]} is {arr[bad[0]].tolist()}")
    return arr


#: The last :func:`pair_distances` evaluation: (points bytes, shape, obstacles bytes,
#: diff, dist). One entry, replaced as a whole (safe to read from several threads).
_PAIRS: tuple[bytes, tuple[int, ...], bytes, FloatArray, FloatArray] | None = None


def pair_distances(points: FloatArray, obstacles: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Differences and centre distances of points to obstacles (hot loops; unchecked).

    For (n, 2) ``points``: ``diff = points[:, None, :] - obstacles[None, :, :]`` (n, m, 2)
    and ``dist = sqrt(diff . diff)`` (n, m); for one (2,) point: ``diff = point -
    obstacles`` (m, 2) and ``dist`` (m,). ``np.vecdot`` sums the two squares as
    ``np.linalg.norm`` and ``einsum`` do (the same values).

    One step of the simulation asks for the same pairs up to three times (the clearance
    monitor, the IAPF repulsion, the safety filter's clearance rows): the last answer is
    kept, keyed by the *values* of both arrays (a changed or new array with other values
    is evaluated afresh), and returned read-only.
    """
    global _PAIRS
    pk, ok = points.tobytes(), obstacles.tobytes()
    hit = _PAIRS
    if hit is not None and hit[0] == pk and hit[2] == ok and hit[1] == points.shape:
        return hit[3], hit[4]
    if points.ndim == 1:
        diff = points - obstacles
    else:
        diff = points[:, None, :] - obstacles[None, :, :]
    dist = np.sqrt(np.vecdot(diff, diff))
    diff.setflags(write=False)
    dist.setflags(write=False)
    _PAIRS = (pk, points.shape, ok, diff, dist)
    return diff, dist


#: The last :func:`edge_slack` evaluation: (point bytes, polygon, slack).
_EDGES: tuple[bytes, ConvexPolygon, FloatArray] | None = None


def edge_slack(point: FloatArray, polygon: ConvexPolygon) -> FloatArray:
    """(1, k) inward signed distances ``point @ N.T - e`` of one (2,) point to the edge
    lines of ``polygon`` (hot loops; unchecked): its minimum is
    ``polygon.boundary_distance(point)``.

    The edge field (Eq. 3.10), the boundary monitor and the keep-in rows of one step ask
    for the same point: the last answer is kept (keyed by the point's values and the
    polygon object, which is immutable) and returned read-only.
    """
    global _EDGES
    pk = point.tobytes()
    hit = _EDGES
    if hit is not None and hit[1] is polygon and hit[0] == pk:
        return hit[2]
    slack = point[None, :] @ polygon.inward_normals.T - polygon.offsets
    slack.setflags(write=False)
    _EDGES = (pk, polygon, slack)
    return slack


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """z-component of the cross product of 2-D vectors (broadcasting)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


class ConvexPolygon:
    """The transported object: a convex polygon, stored counter-clockwise.

    Parameters
    ----------
    vertices
        (k, 2) vertex coordinates in metres, k >= 3, in clockwise or counter-clockwise
        order (clockwise input is reversed). Vertices must be distinct and no three
        consecutive vertices collinear.

    Raises
    ------
    InvalidInputError
        If there are fewer than 3 vertices, a non-finite or repeated vertex, collinear
        consecutive vertices, zero area, or the polygon is not convex (or self-intersects).

    Examples
    --------
    >>> square = ConvexPolygon([[0, 0], [2, 0], [2, 2], [0, 2]])
    >>> square.area, square.centroid.tolist()
    (4.0, [1.0, 1.0])
    """

    __slots__ = ("__dict__", "_vertices")

    def __init__(self, vertices: ArrayLike) -> None:
        v = as_points(vertices, "polygon vertices", allow_empty=False)
        k = v.shape[0]
        if k < 3:
            raise InvalidInputError(f"a polygon needs at least 3 vertices, got {k}")
        scale = float(np.max(np.ptp(v, axis=0)))
        if scale == 0.0:
            raise InvalidInputError("polygon vertices are all the same point (zero area)")
        nxt = np.roll(v, -1, axis=0)
        edge_len = np.linalg.norm(nxt - v, axis=1)
        if np.any(edge_len <= _REL_TOL * scale):
            j = int(np.argmin(edge_len))
            raise InvalidInputError(
                f"polygon has repeated vertices: vertex {j} and {(j + 1) % k} are both "
                f"{v[j].tolist()}"
            )
        # Signed area (Surveyor's formula, Eq. 2.5 without the absolute value).
        signed2 = float(np.sum(_cross(v, nxt)))
        if abs(signed2) <= _REL_TOL * scale * scale:
            sv = np.linalg.svd(v - v.mean(axis=0), compute_uv=False)
            if sv[-1] <= _REL_TOL * scale:
                raise InvalidInputError("polygon has zero area (all vertices collinear)")
            raise InvalidInputError("polygon is not convex: its boundary crosses itself")
        if signed2 < 0:
            v = v[::-1].copy()
            nxt = np.roll(v, -1, axis=0)
        prv = np.roll(v, 1, axis=0)
        turn = _cross(v - prv, nxt - v)
        tol = _REL_TOL * scale * scale
        if np.any(np.abs(turn) <= tol):
            j = int(np.argmin(np.abs(turn)))
            raise InvalidInputError(
                f"polygon vertex {j} {v[j].tolist()} is collinear with its neighbours; remove it"
            )
        if np.any(turn < 0):
            j = int(np.argmin(turn))
            raise InvalidInputError(
                f"polygon is not convex: it turns the wrong way at vertex {j} {v[j].tolist()}"
            )
        # All left turns but winding more than once = self-intersecting star.
        angles = np.arctan2(_cross(v - prv, nxt - v), np.einsum("ij,ij->i", v - prv, nxt - v))
        if abs(float(np.sum(angles)) - 2 * math.pi) > 1e-6:
            raise InvalidInputError("polygon is not convex: its boundary winds more than once")
        v.setflags(write=False)
        self._vertices = v

    # -- basic data -----------------------------------------------------------------
    @property
    def vertices(self) -> FloatArray:
        """(k, 2) vertices, counter-clockwise (read-only view)."""
        return self._vertices

    @property
    def k(self) -> int:
        """Number of vertices."""
        return int(self._vertices.shape[0])

    def __len__(self) -> int:
        return self.k

    def __repr__(self) -> str:
        return f"ConvexPolygon(k={self.k}, area={self.area:.4g}, centroid={self.centroid.tolist()})"

    @cached_property
    def area(self) -> float:
        """Area A, Eq. 2.5 (Surveyor's formula), m^2."""
        v = self._vertices
        return 0.5 * abs(float(np.sum(_cross(v, np.roll(v, -1, axis=0)))))

    @cached_property
    def centroid(self) -> FloatArray:
        """Centroid c_o of the (uniform) object, Eq. 2.4, m."""
        v = self._vertices
        nxt = np.roll(v, -1, axis=0)
        cr = _cross(v, nxt)
        c = np.sum((v + nxt) * cr[:, None], axis=0) / (6.0 * self.area)
        c.setflags(write=False)
        return c

    @cached_property
    def halfplanes(self) -> FloatArray:
        """Half-plane matrix M (k, 3) of Eq. 2.7/2.9: rows (a_j, b_j, c_j).

        A point p is inside (Eq. 2.8) iff ``M @ [p_x, p_y, 1] <= 0`` row-wise.
        """
        v = self._vertices
        nxt = np.roll(v, -1, axis=0)
        a = nxt[:, 1] - v[:, 1]
        b = v[:, 0] - nxt[:, 0]
        c = nxt[:, 0] * v[:, 1] - v[:, 0] * nxt[:, 1]
        m = np.column_stack([a, b, c])
        m.setflags(write=False)
        return m

    @cached_property
    def inward_normals(self) -> FloatArray:
        """(k, 2) unit inward normals n_j of the edges O_j O_{j+1}."""
        m = self.halfplanes
        nrm = -m[:, :2] / np.linalg.norm(m[:, :2], axis=1, keepdims=True)
        nrm.setflags(write=False)
        return nrm

    @cached_property
    def offsets(self) -> FloatArray:
        """(k,) offsets e_j such that the inward signed distance is ``n_j . p - e_j``."""
        m = self.halfplanes
        e = m[:, 2] / np.linalg.norm(m[:, :2], axis=1)
        e.setflags(write=False)
        return e

    @cached_property
    def diameter(self) -> float:
        """Largest distance between two vertices, m."""
        v = self._vertices
        return float(np.max(np.linalg.norm(v[:, None, :] - v[None, :, :], axis=-1)))

    @cached_property
    def inradius(self) -> float:
        """Radius of the largest inscribed disc (Chebyshev radius), m.

        Solved as a small linear program: max t s.t. n_j . x - e_j >= t.
        """
        from scipy.optimize import linprog

        k = self.k
        a_ub = np.column_stack([-self.inward_normals, np.ones(k)])
        b_ub = -self.offsets
        res = linprog(
            c=[0.0, 0.0, -1.0], A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * 3, method="highs"
        )
        return float(res.x[2]) if res.status == 0 else 0.0

    # -- queries --------------------------------------------------------------------
    def signed_distances(self, points: ArrayLike) -> FloatArray:
        """Inward signed distance of each point to each edge line.

        Parameters
        ----------
        points
            (m, 2) or (2,) points, m.

        Returns
        -------
        ndarray
            (m, k) (or (k,) for one point): positive inside, 0 on the edge line,
            negative beyond it. Equals ``-(M @ [p, 1]) / ||(a_j, b_j)||`` (Eq. 2.7).
        """
        p = np.asarray(points, dtype=float)
        single = p.ndim == 1
        p = as_point(p)[None, :] if single else as_points(p)
        d = p @ self.inward_normals.T - self.offsets
        return d[0] if single else d

    def boundary_distance(self, points: ArrayLike) -> FloatArray | float:
        """Distance from each point to the nearest edge, rho_rep.e of Eq. 3.10 (m).

        Positive inside the polygon (the distance to the boundary), negative outside (for
        a point outside, minus the largest violation of an edge line).
        """
        d = self.signed_distances(points)
        return float(np.min(d)) if d.ndim == 1 else np.min(d, axis=1)

    def nearest_edge(self, point: ArrayLike) -> int:
        """Index j of the edge O_j O_{j+1} nearest to ``point`` (inside the polygon)."""
        return int(np.argmin(self.signed_distances(as_point(point))))

    def contains(self, points: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_] | bool:
        """Whether points lie inside, at least ``margin`` from every edge (Eq. 2.8).

        A small absolute tolerance (1e-9 m) accepts points exactly on the boundary.
        """
        d = self.signed_distances(points)
        ok = d >= margin - 1e-9
        return bool(np.all(ok)) if d.ndim == 1 else np.all(ok, axis=1)

    def translated(self, offset: ArrayLike) -> ConvexPolygon:
        """The same polygon moved by ``offset`` (m)."""
        off = as_point(offset, "offset")
        return ConvexPolygon(self._vertices + off)

    def placed_at(self, centroid: ArrayLike) -> ConvexPolygon:
        """The same polygon translated so that its centroid is ``centroid``."""
        return self.translated(as_point(centroid, "centroid") - self.centroid)

    def shrunk(self, margin: float) -> tuple[FloatArray, FloatArray]:
        """Half-planes ``N p >= e + margin`` of the polygon eroded by ``margin``.

        Returns
        -------
        normals, offsets
            (k, 2) inward unit normals and (k,) offsets including the margin.
        """
        return self.inward_normals, self.offsets + margin


@dataclass(frozen=True)
class Obstacle:
    """A static disc: an environment obstacle or a failed robot (Eq. 3.1, 3.8).

    Attributes
    ----------
    label
        Name shown in plots and events (``"A"``, ``"robot 4"``, ...).
    position
        Centre (2,), m.
    radius
        Physical radius, m (drawing only: the IAPF uses centre distances with
        ``rho_o`` and ``rho_c``).
    failed_robot
        Thesis number of the failed robot this obstacle is, or ``None``.
    """

    label: str
    position: FloatArray = field(repr=False)
    radius: float = 0.1
    failed_robot: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label:
            raise InvalidInputError(
                f"obstacle label must be a non-empty string, got {self.label!r}"
            )
        pos = as_point(self.position, f"obstacle {self.label!r} position")
        pos.setflags(write=False)
        object.__setattr__(self, "position", pos)
        if not (isinstance(self.radius, int | float) and math.isfinite(self.radius)) or (
            self.radius < 0
        ):
            raise InvalidInputError(
                f"obstacle {self.label!r} radius must be a finite number >= 0, got {self.radius!r}"
            )

    def __repr__(self) -> str:
        return f"Obstacle({self.label!r}, {self.position.tolist()}, r={self.radius})"


def obstacle_array(obstacles: list[Obstacle] | tuple[Obstacle, ...]) -> FloatArray:
    """(m, 2) centres of a list of obstacles (empty (0, 2) for none)."""
    if not obstacles:
        return np.zeros((0, 2))
    return np.array([o.position for o in obstacles], dtype=float)


def angular_order(points: ArrayLike, center: ArrayLike) -> NDArray[np.intp]:
    """Indices that sort ``points`` counter-clockwise by angle about ``center``.

    This is the order in which consecutive robots Q_i, Q_{i+1} form the edges of the
    formation polygon in Eq. 2.1-2.3.
    """
    p = as_points(points)
    c = as_point(center, "center")
    d = p - c
    return np.argsort(np.arctan2(d[:, 1], d[:, 0]), kind="stable")


def edge_distance(a: ArrayLike, b: ArrayLike, c: ArrayLike) -> FloatArray:
    """d_ce of Eq. 2.2-2.3: distance from ``c`` to the line through ``a`` and ``b``.

    ``a``, ``b`` may be (m, 2) arrays (one edge per row); ``c`` is one point.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    c = np.asarray(c, dtype=float)
    ab = b - a
    return np.abs(_cross(ab, c - a)) / np.linalg.norm(ab, axis=-1)


def convex_hull(points: ArrayLike) -> NDArray[np.intp]:
    """Indices of the convex-hull vertices of ``points``, counter-clockwise.

    Andrew's monotone chain; collinear boundary points are dropped. Returns fewer than
    three indices when the points are collinear (or fewer than three).
    """
    p = as_points(points)
    m = p.shape[0]
    if m <= 1:
        return np.arange(m)
    order = np.lexsort((p[:, 1], p[:, 0]))
    scale = max(float(np.max(np.ptp(p, axis=0))), 1e-300)
    tol = 1e-12 * scale * scale

    def chain(idx: NDArray[np.intp]) -> list[int]:
        out: list[int] = []
        for i in idx:
            while len(out) >= 2 and _cross(p[out[-1]] - p[out[-2]], p[i] - p[out[-2]]) <= tol:
                out.pop()
            out.append(int(i))
        return out

    lower = chain(order)
    upper = chain(order[::-1])
    hull = lower[:-1] + upper[:-1]
    # Remove duplicates (all points equal, or collinear sets returning both ends twice).
    # (np.allclose's test, rtol=1e-5 and atol=1e-8, on Python floats: 50x faster)
    pts = p.tolist()
    seen: list[int] = []
    for i in hull:
        xi, yi = pts[i]
        if not any(
            abs(xi - pts[j][0]) <= 1e-8 + 1e-5 * abs(pts[j][0])
            and abs(yi - pts[j][1]) <= 1e-8 + 1e-5 * abs(pts[j][1])
            for j in seen
        ):
            seen.append(i)
    return np.asarray(seen, dtype=np.intp)


def hull_margin(point: ArrayLike, supports: ArrayLike) -> float:
    """Signed depth of ``point`` inside the convex hull of ``supports`` (m).

    Positive: the distance from the point to the hull boundary (the object is balanced
    with that margin). Negative: minus the distance from the point to the hull (the
    object tips). Degenerate hulls (fewer than three non-collinear supports) have no
    interior, so the result is minus the distance to the segment or point.
    """
    c = as_point(point, "point")
    s = as_points(supports, "supports")
    if s.shape[0] == 0:
        return -math.inf
    idx = convex_hull(s)
    h = s[idx]
    if h.shape[0] >= 3:
        nxt = np.roll(h, -1, axis=0)
        e = nxt - h
        inside = _cross(e, c - h) / np.linalg.norm(e, axis=1)
        if np.all(inside >= 0):
            return float(np.min(inside))
        return -_distance_to_polyline(c, np.vstack([h, h[:1]]))
    if h.shape[0] == 2:
        return -_distance_to_polyline(c, h)
    return -float(np.linalg.norm(c - h[0]))


def _distance_to_polyline(c: FloatArray, pts: FloatArray) -> float:
    a = pts[:-1]
    b = pts[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", c - a, ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
    proj = a + t[:, None] * ab
    return float(np.min(np.linalg.norm(proj - c, axis=1)))


def balance_halfplanes(
    center: ArrayLike,
    supports: ArrayLike,
    *,
    margin: float = 0.0,
    reach: float | None = None,
) -> tuple[FloatArray, FloatArray] | None:
    """Where one moving robot may stand so that the object stays balanced (Sec. 3.5).

    Let S be the other supporting robots (failed ones included) and c the object's
    centroid. If c lies inside conv(S), the mover is free and
    ``None`` is returned: conv(S + {p}) contains conv(S), so the mover cannot tip the
    object (the depth stays >= that of conv(S), which may be below ``margin``).
    Otherwise c lies in conv(S + {p}) exactly when p lies in the
    cone with apex c spanned by the directions c - s, s in conv(S): an angle below 180
    degrees bounded by the two tangents from c to conv(S), i.e. two half-planes.

    Parameters
    ----------
    center
        The object's centroid c_o (2,), m.
    supports
        (m, 2) the other supporting robots, m.
    margin
        Required depth of c inside the new support hull, m. Each half-plane is tightened
        by ``margin * reach / |c - s_t|`` (s_t its tangent vertex), which guarantees the
        depth for every p within ``reach`` of s_t.
    reach
        Upper bound on |p - s_t| (e.g. the object's diameter); defaults to
        ``4 * max |c - s|``.

    Returns
    -------
    (normals, offsets) or None
        ``normals`` (2, 2), ``offsets`` (2,): balanced iff ``normals @ p >= offsets``.
        ``None`` when the mover is free. If S has a single point, the cone degenerates
        to a ray; the two returned half-planes then describe that ray (only reachable
        with zero margin).
    """
    c = as_point(center, "center")
    s = as_points(supports, "supports", allow_empty=False)
    if hull_margin(c, s) >= 0.0:
        # conv(S + {p}) contains conv(S): wherever the mover goes, the depth of c is at
        # least hull_margin(c, S) >= 0, so the mover cannot tip the object.
        return None
    d = c - s  # directions from the supports through c
    dn = np.linalg.norm(d, axis=1)
    if np.min(dn) <= 1e-12:
        # c on a support point (hull_margin rounded a hair below 0): c stays in
        # conv(S + {p}) wherever the mover goes, as in the branch above
        return None
    u = d / dn[:, None]  # dn > 0: c outside conv(S) is no support point
    # c is outside conv(S), so every u lies in an open half-plane and their mean
    # direction lies inside the cone: angles about it do not wrap.
    ref = np.sum(u, axis=0)
    ref = ref / np.linalg.norm(ref)
    ang = np.arctan2(_cross(np.broadcast_to(ref, u.shape), u), u @ ref)
    i_lo = int(np.argmin(ang))  # most clockwise ray
    i_hi = int(np.argmax(ang))  # most counter-clockwise ray
    reach_val = float(reach) if reach is not None else 4.0 * float(np.max(dn))
    normals = np.empty((2, 2))
    offsets = np.empty(2)
    # Ray lo: the cone lies counter-clockwise of it -> normal = rot90(u_lo).
    # Ray hi: the cone lies clockwise of it -> normal = -rot90(u_hi).
    for row, (i, sgn) in enumerate(((i_lo, 1.0), (i_hi, -1.0))):
        n = sgn * np.array([-u[i, 1], u[i, 0]])
        normals[row] = n
        offsets[row] = n @ c + margin * reach_val / dn[i]
    return normals, offsets
