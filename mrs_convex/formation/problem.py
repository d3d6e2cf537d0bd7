"""The optimal-formation problem of thesis Sec. 2.2 / 3.1: data, objective, residuals, result.

The problem (Eq. 2.12, and Eq. 3.2 with faulty robots) is

.. math::

    \\max_{q}\\; f(q) = \\sum_i d_{ce_i} + \\omega \\sum_i d_{cq_i}^2

subject to the half-planes of the object (Eq. 2.8, optionally moved inward by
``FormationParams.margin``), the pairwise distances ``||q_a - q_b|| >= d_r`` (Eq. 2.10),
the distances to the fixed faulty robots ``||q_i - q_sf_j|| >= d_r`` (Eq. 3.1) and the
centroid equality ``mean(q) = c_o`` (Eq. 2.11). The edges of the formation polygon join
consecutive robots in angular order about ``c_o`` (Eq. 2.2-2.3).

This module is independent of every solver: :func:`formation_objective` and
:func:`constraint_residuals` re-evaluate any positions from scratch, and every solver's
answer is checked with them before it is returned.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InfeasibleError, InvalidInputError
from ..geometry import ConvexPolygon, as_points
from ..params import FormationParams

__all__ = [
    "FormationProblem",
    "FormationResult",
    "constraint_residuals",
    "formation_objective",
    "formation_order",
    "objective_gradient",
    "packing_bound",
]

FloatArray = NDArray[np.float64]

#: Absolute tolerance (m) of the independent residual check on a returned formation.
VERIFY_TOL = 1e-6


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _order(q: FloatArray, c: FloatArray) -> NDArray[np.intp]:
    """Unchecked core of :func:`formation_order`."""
    rel = q - c
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    r2 = np.vecdot(rel, rel)
    # np.lexsort: the last key is the primary one.
    return np.lexsort((q[:, 1], q[:, 0], r2, ang))


def formation_order(positions: ArrayLike, centroid: ArrayLike) -> NDArray[np.intp]:
    """The angular order of the robots about c_o that defines the edges of Eq. 2.2-2.3.

    Robots are sorted counter-clockwise by ``atan2`` of ``q_i - c_o`` (angles in
    (-pi, pi]). Robots on one ray from c_o (equal angles) are taken nearer first (by
    ``||q_i - c_o||``), then by x, then by y: the order, and so the formation polygon
    and Eq. 2.1, depend on the set of positions only, never on the order of the rows
    (with a stable sort on the angle alone they did: issue 14, item 8).

    Returns
    -------
    ndarray of int
        Row indices in that order.
    """
    q = as_points(positions, "positions")
    c = np.asarray(centroid, dtype=float)
    return _order(q, c)


def formation_objective(positions: ArrayLike, centroid: ArrayLike, w: float) -> float:
    """Value of Eq. 2.1 being maximised: ``sum d_ce + w * sum d_cq^2``.

    Parameters
    ----------
    positions
        (n, 2) robot positions, m.
    centroid
        Object centroid c_o (Eq. 2.4), m.
    w
        Weight factor omega (Table 2.1).

    Returns
    -------
    float
        ``sum_i d_ce_i`` (Eq. 2.3, edges Q_i Q_{i+1} of the formation polygon taken in
        the angular order of the robots about c_o, :func:`formation_order`: robots on
        one ray from c_o nearer first) plus ``w * sum_i d_cq_i^2``
        (Eq. 2.6). A degenerate edge (two coincident robots) contributes its distance
        to c_o.
    """
    q = np.asarray(positions, dtype=float)
    c = np.asarray(centroid, dtype=float)
    order = _order(q, c)
    a = q[order]
    b = np.roll(a, -1, axis=0)
    u = b - a
    length = np.linalg.norm(u, axis=1)
    s = np.abs(_cross(u, c - a))
    safe = length > 1e-15
    dce = np.where(safe, s / np.where(safe, length, 1.0), np.linalg.norm(c - a, axis=1))
    dcq2 = np.sum((a - c) ** 2, axis=1)  # in the sorted order: exactly row-order free
    return float(np.sum(dce) + w * np.sum(dcq2))


def objective_gradient(
    positions: ArrayLike, centroid: ArrayLike, w: float
) -> tuple[float, FloatArray]:
    """Eq. 2.1 value and its gradient with respect to the (n, 2) positions.

    The gradient is that of the smooth piece selected by the current angular order and
    the current signs of the cross products of Eq. 2.2 (the objective is piecewise
    smooth; solvers must accept or reject steps on the true objective).

    Returns
    -------
    value, gradient
        The objective (equal to :func:`formation_objective` up to round-off) and an
        (n, 2) array.
    """
    q = np.asarray(positions, dtype=float)
    c = np.asarray(centroid, dtype=float)
    return _value_and_gradient(q, c, float(w))


def _value_and_gradient(q: FloatArray, c: FloatArray, w: float) -> tuple[float, FloatArray]:
    """Unchecked core of :func:`objective_gradient` (hot loop of the solvers).

    Written with few numpy calls (n is small: their overhead is the cost), the same
    floating-point operations as term by term: ``c - a`` serves the cross product of
    Eq. 2.2 and ds/db, and the swapped-and-negated columns give ds/da, ds/db
    (``-(x - y) == y - x`` exactly in IEEE arithmetic).
    """
    n = q.shape[0]
    rel = q - c
    # _order(q, c), reusing rel: the angular order, ties by distance (formation_order)
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    r2 = np.vecdot(rel, rel)
    order = np.lexsort((q[:, 1], q[:, 0], r2, ang))
    nxt = order[_next_index(n)]  # = np.roll(order, -1)
    a = q[order]
    b = q[nxt]
    u = b - a
    length = np.maximum(np.sqrt(np.vecdot(u, u)), 1e-12)
    ca = c - a  # (c_x - a_x, c_y - a_y)
    s = u[:, 0] * ca[:, 1] - u[:, 1] * ca[:, 0]  # Eq. 2.2 cross product
    dce = np.abs(s) / length  # Eq. 2.3
    inv = 1.0 / length
    # ds/da = (b_y - c_y, c_x - b_x), ds/db = (c_y - a_y, a_x - c_x)
    ds_da = (b - c)[:, ::-1] * _SWAP_SIGN
    ds_db = ca[:, ::-1] * _SWAP_SIGN
    dl = (dce * inv * inv)[:, None] * u
    coef = (np.where(s < 0, -1.0, 1.0) * inv)[:, None]
    grad = np.zeros((n, 2))
    grad[order] += coef * ds_da + dl
    grad[nxt] += coef * ds_db - dl
    grad += 2.0 * w * rel  # d/dq of w * d_cq^2, Eq. 2.6
    value = float(dce.sum() + w * np.einsum("ij,ij->", rel, rel))
    return value, grad


#: (1, -1): ``v[:, ::-1] * _SWAP_SIGN`` is ``(v_y, -v_x)``.
_SWAP_SIGN = np.array([1.0, -1.0])
_SWAP_SIGN.setflags(write=False)


@functools.lru_cache(maxsize=256)
def _upper_pairs(n: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.triu_indices(n, 1)``, cached and read-only."""
    ia, ib = np.triu_indices(n, 1)
    ia.setflags(write=False)
    ib.setflags(write=False)
    return ia, ib


@functools.lru_cache(maxsize=256)
def _next_index(n: int) -> NDArray[np.intp]:
    """``[1, 2, ..., n - 1, 0]``: ``order[_next_index(n)] == np.roll(order, -1)``."""
    idx = np.roll(np.arange(n), -1)
    idx.setflags(write=False)
    return idx


def packing_bound(polygon: ConvexPolygon, d_r: float, margin: float = 0.0) -> int:
    """Largest n for which n points at mutual distance >= d_r can fit in the object.

    Oler's inequality for a convex domain K: ``n <= 2 A / (sqrt(3) d^2) + P / (2 d) + 1``
    with area A and perimeter P of K. K is the object eroded by ``margin``; its area and
    perimeter are bounded by the object's (the bound stays valid, only looser).

    Returns
    -------
    int
        An upper bound on the number of robots that Eq. 2.8 and 2.10 admit together.
    """
    v = polygon.vertices
    perimeter = float(np.sum(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)))
    area = polygon.area
    del margin  # the eroded polygon lies inside the object: A and P only decrease
    bound = 2.0 * area / (math.sqrt(3.0) * d_r * d_r) + perimeter / (2.0 * d_r) + 1.0
    return math.floor(bound + 1e-9)


@dataclass(frozen=True)
class FormationProblem:
    """One instance of Eq. 2.12 (``faulty`` empty) or Eq. 3.2.

    Build it with :meth:`create`, which validates every argument.

    Attributes
    ----------
    polygon
        The object (counter-clockwise convex polygon).
    n
        Number of robots to place (healthy robots, for Eq. 3.2).
    faulty
        (m, 2) fixed positions of faulty robots (Eq. 3.1), m.
    params
        :class:`~mrs_convex.params.FormationParams` (d_r, w, margin).
    """

    polygon: ConvexPolygon
    n: int
    faulty: FloatArray
    params: FormationParams
    normals: FloatArray = field(repr=False)
    offsets: FloatArray = field(repr=False)

    @classmethod
    def create(
        cls,
        polygon: ConvexPolygon | ArrayLike,
        n_robots: int,
        *,
        faulty: ArrayLike | None = None,
        params: FormationParams | None = None,
    ) -> FormationProblem:
        """Validate the inputs and run the cheap a-priori feasibility checks.

        Raises
        ------
        InvalidInputError
            Bad polygon, robot count type or a count below 1, faulty-array shape or
            params type.
        InfeasibleError
            1 or 2 robots; the margin leaves no room; more robots than the packing
            bound (:func:`packing_bound`) admits at d_r; faulty robots leave no room for
            the centroid constraint.
        """
        if not isinstance(polygon, ConvexPolygon):
            polygon = ConvexPolygon(polygon)
        if isinstance(n_robots, bool) or not isinstance(n_robots, int | np.integer):
            raise InvalidInputError(f"n_robots must be an integer, got {n_robots!r}")
        n = int(n_robots)
        if params is None:
            params = FormationParams()
        elif not isinstance(params, FormationParams):
            raise InvalidInputError(
                f"params must be a FormationParams, got {type(params).__name__}"
            )
        f = np.zeros((0, 2)) if faulty is None else as_points(faulty, "faulty")
        size = _size_text(polygon)
        if n < 1:
            raise InvalidInputError(f"n_robots must be a positive integer, got {n}")
        if n < 3:
            raise InfeasibleError(
                f"n_robots = {n}: at least 3 robots are needed to balance the object "
                f"(thesis Sec. 3.1, n - m >= 3); d_r = {params.d_r} m, object {size}"
            )
        if params.margin >= polygon.inradius - 1e-12:
            raise InfeasibleError(
                f"margin = {params.margin} m leaves no room inside the object (inradius "
                f"{polygon.inradius:.4g} m) for n = {n} robots at d_r = {params.d_r} m; "
                f"object {size}"
            )
        bound = packing_bound(polygon, params.d_r, params.margin)
        if n > bound:
            raise InfeasibleError(
                f"too many robots: n = {n} robots at mutual distance d_r = {params.d_r} m "
                f"cannot fit in the object ({size}); at most {bound} fit (Oler's bound)"
            )
        normals, offsets = polygon.shrunk(params.margin)
        if f.shape[0]:
            # Faulty robots inside the object occupy room: n + (those inside, mutually
            # >= d_r apart) must still respect the packing bound.
            inside = f[polygon.contains(f, margin=-params.d_r)]
            if inside.shape[0] and n + _separated_count(inside, params.d_r) > bound:
                raise InfeasibleError(
                    f"faulty robots leave no room: n = {n} healthy robots plus "
                    f"{inside.shape[0]} faulty ones at d_r = {params.d_r} m exceed the "
                    f"{bound} that fit in the object ({size})"
                )
        return cls(polygon, n, f, params, normals, offsets)

    @property
    def centroid(self) -> FloatArray:
        """c_o, Eq. 2.4."""
        return self.polygon.centroid

    @property
    def size_text(self) -> str:
        """Short description of the object's size for error messages."""
        return _size_text(self.polygon)

    def objective(self, positions: ArrayLike) -> float:
        """Eq. 2.1 value (maximised) at ``positions``."""
        return formation_objective(positions, self.centroid, self.params.w)

    def residuals(self, positions: ArrayLike) -> dict[str, float]:
        """Constraint violations at ``positions`` (see :func:`constraint_residuals`)."""
        return constraint_residuals(positions, self)

    def max_violation(self, positions: ArrayLike) -> float:
        """Largest constraint violation at ``positions``, m (0 when feasible)."""
        return max(self.residuals(positions).values())


def _size_text(polygon: ConvexPolygon) -> str:
    return (
        f"area {polygon.area:.4g} m^2, diameter {polygon.diameter:.4g} m, "
        f"inradius {polygon.inradius:.4g} m"
    )


def _separated_count(points: FloatArray, d_r: float) -> int:
    """Greedy count of points that are mutually >= d_r apart (a lower bound of the room taken)."""
    kept: list[FloatArray] = []
    for p in points:
        if all(np.linalg.norm(p - k) >= d_r - 1e-9 for k in kept):
            kept.append(p)
    return len(kept)


def constraint_residuals(positions: ArrayLike, problem: FormationProblem) -> dict[str, float]:
    """Independent check of every constraint of Eq. 2.12 / 3.2 at ``positions``.

    Parameters
    ----------
    positions
        (n, 2) robot positions, m.
    problem
        The instance.

    Returns
    -------
    dict
        Non-negative violations in metres: ``boundary`` (Eq. 2.8 with the margin: how far
        the worst robot lies outside the eroded object), ``pairwise`` (Eq. 2.10:
        ``d_r - min ||q_a - q_b||``), ``faulty`` (Eq. 3.1) and ``centroid``
        (Eq. 2.11: ``||mean(q) - c_o||``). All 0 for a feasible formation.

    Raises
    ------
    InvalidInputError
        If ``positions`` is not an (n, 2) finite array with the problem's n.
    """
    q = as_points(positions, "positions")
    if q.shape[0] != problem.n:
        raise InvalidInputError(f"positions must have {problem.n} rows, got {q.shape[0]}")
    d_r = problem.params.d_r
    slack = q @ problem.normals.T - problem.offsets
    boundary = max(0.0, -float(np.min(slack)))
    if problem.n > 1:
        ia, ib = _upper_pairs(problem.n)  # the pairs a < b (np.triu_indices(n, 1))
        diff = q[ia] - q[ib]
        dist = np.sqrt(np.sum(diff * diff, axis=-1))
        pairwise = max(0.0, d_r - float(np.min(dist)))
    else:
        pairwise = 0.0
    if problem.faulty.shape[0]:
        df = np.linalg.norm(q[:, None, :] - problem.faulty[None, :, :], axis=-1)
        faulty = max(0.0, d_r - float(np.min(df)))
    else:
        faulty = 0.0
    centroid = float(np.linalg.norm(q.mean(axis=0) - problem.centroid))
    return {"boundary": boundary, "pairwise": pairwise, "faulty": faulty, "centroid": centroid}


@dataclass
class FormationResult:
    """An optimal formation and how it was found.

    Attributes
    ----------
    positions
        (n, 2) robot positions, m (row i = robot i + 1).
    objective
        Eq. 2.1 value being maximised (positive), at ``positions``.
    max_violation
        Largest constraint violation by the independent residual check, m.
    iterations
        Iterations of the winning start (SCP steps, or SLSQP iterations).
    status
        ``"optimal"`` (converged), ``"max_iter"`` (iteration limit, still feasible),
        ``"backend_failed: <reason>"`` (SCP: the backend stopped answering after feasibility
        was restored; the verified iterate is returned) or SLSQP's message.
    method
        ``"scp"``, ``"slsqp"`` or ``"global"``.
    backend
        ``"qpsolvers:<solver>"``, ``"cvxpy:<SOLVER>"``, ``"scipy:SLSQP"`` or
        ``"pyscipopt:SCIP"``.
    start
        Label of the winning start (``"initial"``, ``"shape(...)"``, ``"circle(...)"``,
        ``"rings"``, ``"random(k)"``).
    times
        Seconds: ``build`` (model build / compile), ``solve`` (inside the solver),
        ``total`` (wall time of the call).
    residuals
        The per-constraint violations behind ``max_violation``.
    starts
        Per-start summary: label, objective (or None), iterations, status.
    bound
        ``method="global"`` only: certified upper bound on Eq. 2.1 over every feasible
        formation (SCIP's dual bound); ``None`` for the local methods.
    gap
        ``method="global"`` only: ``(bound - objective) / objective`` (0 = proven
        globally optimal, up to SCIP's 1e-9 feasibility tolerance); ``None`` otherwise.
    """

    positions: FloatArray
    objective: float
    max_violation: float
    iterations: int
    status: str
    method: str
    backend: str
    start: str
    times: dict[str, float]
    residuals: dict[str, float] = field(default_factory=dict)
    starts: list[dict[str, Any]] = field(default_factory=list)
    bound: float | None = None
    gap: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able view of the result (``bound`` and ``gap`` only when set)."""
        extra = {}
        if self.bound is not None:
            extra = {"bound": float(self.bound), "gap": float(self.gap or 0.0)}
        return {
            "positions": np.asarray(self.positions).tolist(),
            "objective": float(self.objective),
            "max_violation": float(self.max_violation),
            "iterations": int(self.iterations),
            "status": self.status,
            "method": self.method,
            "backend": self.backend,
            "start": self.start,
            "times": {k: float(v) for k, v in self.times.items()},
            "residuals": {k: float(v) for k, v in self.residuals.items()},
            "starts": list(self.starts),
            **extra,
        }


# -- starting formations -------------------------------------------------------------------
def _boundary_points(vertices: FloatArray, m: int, phase: float) -> FloatArray:
    """``m`` points equally spaced by arc length along a closed polygon, shifted by ``phase``.

    ``phase`` is a fraction of the spacing (0 <= phase < 1).
    """
    nxt = np.roll(vertices, -1, axis=0)
    seg = np.linalg.norm(nxt - vertices, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    s = (np.arange(m) + phase) * total / m
    j = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    t = ((s - cum[j]) / seg[j])[:, None]
    return vertices[j] * (1 - t) + nxt[j] * t


def _scaled(problem: FormationProblem, scale: float) -> FloatArray:
    c = problem.centroid
    return c + scale * (problem.polygon.vertices - c)


def _clearance_at_centroid(problem: FormationProblem) -> float:
    """Radius of the largest disc about c_o inside the eroded object, m."""
    return float(np.min(problem.centroid @ problem.normals.T - problem.offsets))


def ring_start(problem: FormationProblem) -> FloatArray:
    """Robots on nested scaled copies of the object, spaced about d_r apart (for large n).

    The outer ring sits d_r / 2 inside the (eroded) boundary; each further ring is d_r
    closer to c_o, until all robots are placed. The last, partial ring is evenly spread.
    """
    n = problem.n
    d_r = problem.params.d_r
    h = problem.centroid @ problem.normals.T - problem.offsets  # distance c_o -> edges
    hmin = float(np.min(h))
    pts: list[FloatArray] = []
    left = n
    depth = 0.5 * d_r
    ring = 0
    while left > 0:
        scale = max(1.0 - depth / max(hmin, 1e-12), 0.0)
        verts = _scaled(problem, scale)
        nxt = np.roll(verts, -1, axis=0)
        perimeter = float(np.sum(np.linalg.norm(nxt - verts, axis=1)))
        fit = int(perimeter // (1.05 * d_r)) if scale > 0 else 1
        m = left if fit >= left or fit <= 0 else fit
        m = max(1, min(m, left))
        if m == 1:
            pts.append(problem.centroid[None, :].copy())
        else:
            pts.append(_boundary_points(verts, m, 0.5 * (ring % 2)))
        left -= m
        depth += d_r
        ring += 1
    return np.vstack(pts)[:n]


def random_start(problem: FormationProblem, rng: np.random.Generator) -> FloatArray:
    """``n`` points drawn uniformly in the eroded object (rejection sampling)."""
    v = problem.polygon.vertices
    lo, hi = v.min(axis=0), v.max(axis=0)
    out = np.zeros((0, 2))
    for _ in range(1000):
        cand = rng.uniform(lo, hi, size=(4 * problem.n + 8, 2))
        ok = np.all(cand @ problem.normals.T - problem.offsets >= 0, axis=1)
        out = np.vstack([out, cand[ok]])
        if out.shape[0] >= problem.n:
            return out[: problem.n]
    return np.repeat(problem.centroid[None, :], problem.n, axis=0)  # pragma: no cover


#: Above this many robots the start set is the large-team one (:func:`large_team_starts`);
#: up to it the start set, and so every formation of up to 20 robots, is unchanged.
LARGE_TEAM_N = 20


def hex_start(
    problem: FormationProblem, angle: float, offset: tuple[float, float]
) -> FloatArray | None:
    """n points of a hexagonal lattice clipped to the object, boundary first.

    The lattice (spacing ``a``, rotated by ``angle``, shifted by ``offset`` in units of
    ``a``, about c_o) is the densest packing at mutual distance ``a``; ``a`` is the
    largest spacing (bisection, at least d_r when the object has room) for which n
    lattice points lie in the eroded object. Of the lattice points inside, the n
    farthest from c_o are kept (Eq. 2.1 rewards distance from c_o), so the start is a
    full outer layer and a packed interior. ``None`` if no spacing >= 0.5 d_r fits n.
    """
    n = problem.n
    d_r = problem.params.d_r
    c = problem.centroid
    rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
    basis = rot @ np.array([[1.0, 0.5], [0.0, math.sqrt(3.0) / 2.0]])
    radius = float(np.max(np.linalg.norm(problem.polygon.vertices - c, axis=1)))

    def inside(a: float) -> FloatArray:
        m = math.ceil(radius / (a * math.sqrt(3.0) / 2.0)) + 2
        ij = np.stack(np.meshgrid(np.arange(-m, m + 1), np.arange(-m, m + 1)), -1).reshape(-1, 2)
        pts = c + a * ((ij + np.asarray(offset)) @ basis.T)
        ok = np.all(pts @ problem.normals.T - problem.offsets >= 1e-9, axis=1)
        return pts[ok]

    lo, hi = 0.5 * d_r, 2.0 * radius + d_r
    if inside(lo).shape[0] < n:
        return None
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if inside(mid).shape[0] >= n:
            lo = mid
        else:
            hi = mid
    pts = inside(lo)
    far = np.argsort(-np.linalg.norm(pts - c, axis=1), kind="stable")[:n]
    return pts[far]


def large_team_starts(
    problem: FormationProblem, count: int, seed: int = 0
) -> list[tuple[str, FloatArray]]:
    """Start set for more than :data:`LARGE_TEAM_N` robots: rings, hexagonal packings, random.

    For large teams one ring of robots along the boundary (the ``shape``/``circle``
    starts of :func:`structured_starts`) usually cannot hold n at d_r, and restoring
    feasibility from it fails (measured: 7 of the 12 starts at n = 50). Instead: the nested
    ``rings`` (:func:`ring_start`), hexagonal packings (:func:`hex_start`) at four lattice
    rotations and two offsets, boundary first, and random formations from ``seed``,
    interleaved one structured, one random.
    """
    structured: list[tuple[str, FloatArray]] = [("rings", ring_start(problem))]
    for k in range(8):
        angle = (k % 4) * math.pi / 12.0  # 0, 15, 30, 45 degrees (the lattice has 60-fold)
        offset = (0.0, 0.0) if k < 4 else (0.5, 1.0 / 3.0)
        q = hex_start(problem, angle, offset)
        if q is not None:
            structured.append((f"hex(angle={math.degrees(angle):.0f}, offset={offset})", q))
    rng = np.random.default_rng(seed)
    out: list[tuple[str, FloatArray]] = []
    k_random = 0
    for i in range(count):
        if i % 2 == 0 and structured:
            out.append(structured.pop(0))
        else:
            out.append((f"random({k_random})", random_start(problem, rng)))
            k_random += 1
    return out


def structured_starts(
    problem: FormationProblem, count: int, seed: int = 0
) -> list[tuple[str, FloatArray]]:
    """Deterministic multi-start set: shapes, circles, rings, then random formations.

    The structured starts are rotated (phase-shifted along the boundary) and scaled copies
    of the object's shape about c_o and circles about c_o; ``rings`` fills nested copies
    at d_r spacing (placed first when one ring of the object's shape cannot hold n). The
    rest are uniform random formations from ``numpy.random.default_rng(seed)``.

    Above :data:`LARGE_TEAM_N` robots the set is :func:`large_team_starts`.

    Returns
    -------
    list of (label, (n, 2) array)
        Exactly ``count`` starts (they need not be feasible: every solver restores
        feasibility first).
    """
    n = problem.n
    if n > LARGE_TEAM_N:
        return large_team_starts(problem, count, seed)
    c = problem.centroid
    rad = _clearance_at_centroid(problem)
    v = problem.polygon.vertices
    perimeter = float(np.sum(np.linalg.norm(np.roll(v, -1, axis=0) - v, axis=1)))
    crowded = perimeter * 0.9 < n * problem.params.d_r
    structured: list[tuple[str, FloatArray]] = []
    if crowded:
        structured.append(("rings", ring_start(problem)))
    scales = [0.9, 0.75, 0.97, 0.6]
    phases = [0.0, 0.5, 0.25, 0.75]
    for s, ph in zip(scales, phases, strict=True):
        structured.append(
            (f"shape(scale={s}, phase={ph})", _boundary_points(_scaled(problem, s), n, ph))
        )
        ang = 2 * np.pi * (np.arange(n) + ph) / n
        circ = c + s * rad * np.column_stack([np.cos(ang), np.sin(ang)])
        structured.append((f"circle(radius={s}*{rad:.3g}, phase={ph})", circ))
    if not crowded:
        structured.insert(4, ("rings", ring_start(problem)))
    rng = np.random.default_rng(seed)
    out: list[tuple[str, FloatArray]] = []
    k_random = 0
    for i in range(count):
        # interleave: two structured starts, then one random, while structured ones last
        if i % 3 != 2 and structured:
            out.append(structured.pop(0))
        else:
            out.append((f"random({k_random})", random_start(problem, rng)))
            k_random += 1
    return out
