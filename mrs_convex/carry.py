r"""The no-slip acceleration bound of an object carried by frictional supports while
frictionless ones (movers) slide under it, with the yaw moment (issue 16).

The model (:mod:`mrs_convex.onthemove`)
--------------------------------------
A rigid object of mass m, centre of mass at height h above the supports, over c (the
origin: every position here is relative to c), translates with horizontal acceleration
a. The carriers C (positions p_i) move with it and act on it by a normal force
n_i m g and a horizontal friction force f_i with :math:`\|f_i\| \le \mu\, n_i\, m g`
(point contacts: MuJoCo's ``condim = 3``, no torsional friction). The movers M slide
without friction: a normal force only, at a position p_j in a box B_j (every position
the mover reaches before the bound is renewed). The normalised loads n >= 0 sum to 1
and reproduce the zero-moment point, :math:`\sum_i n_i p_i = z = -(h/g)\, a`; with
more than three supports they are statically indeterminate. A pure translation needs

.. math::
    \sum_{i\in C} f_i = m\, a, \qquad \sum_{i\in C} p_i \times f_i = 0,
    \qquad \|f_i\| \le \mu\, n_i\, m g,

the second the yaw moment about the centre of mass (the normal forces make none).
With :math:`\varphi_i = f_i / (\mu m g)` the accelerations the loads n allow are
:math:`\mu g\, A(n)`,
:math:`A(n) = \{\sum_C \varphi_i : \sum_C p_i \times \varphi_i = 0,\
\|\varphi_i\| \le n_i\}`: convex and symmetric about 0 (a linear image of a product
of discs cut by a subspace). Today's bound (:func:`~mrs_convex.onthemove.mover_load_bound`,
worst case) is the disc of radius :math:`\sum_C n_i`, i.e. the moment row dropped.

The capacity of one load distribution
-------------------------------------
The filter keeps a in the regular N-gon of radius :math:`\eta \mu g \phi` with vertices
at the angles 2 pi (j + 1/2) / N (:class:`~mrs_convex.barriers.AccelerationPolygon`);
A(n) is convex, so the N-gon lies in :math:`\mu g A(n)` iff its vertices do, i.e. iff
:math:`\eta\phi \le r(n) = \min_j \rho(n, u_j)` with the radial function
:math:`\rho(n, u) = \max\{s : s u \in A(n)\}`. Lagrange duality (multipliers w of
:math:`\sum\varphi_i = s u` and tau of the moment row; strong duality: a feasible,
compact conic problem) gives

.. math::
    \rho(n, u) = \min_{w^\top u = 1,\ \tau} \sum_{i \in C} n_i\, \|w - \tau\, p_i^\perp\|
    = \min_{t,\tau} \sum_{i\in C} n_i\, \|u + t\, u^\perp - \tau\, p_i^\perp\|,
    \qquad p^\perp = (-p_y, p_x),

the dissipation of a virtual rigid slip (velocity w - tau p^perp at p); t = tau = 0
gives :math:`\sum_C n_i`, so :math:`r(n) \le \sum_C n_i` with equality when the
moment does not bind. The function is jointly convex in (t, tau): its partial minimum
over t is convex in tau, and :func:`moment_free_capacity` solves both by bisection on
the sign of a subgradient (brackets from :math:`\|\cdot\| \ge |1 - \tau x_i|` and
:math:`\ge |t - \tau y_i|`, (x_i, y_i) the coordinates of :math:`p_i^\perp` along
(u, u^perp); precision about 1e-7, checked against an LP in the tests).

Which load distribution: the worst case
---------------------------------------
r is concave in n (if phi, phi' are feasible for n, n', their convex combination is
feasible for the combined loads). The loads range over the polytope
:math:`N = \{n \ge 0 : \sum n_i = 1,\ \sum n_i p_i \in Z,\ p_j \in B_j\}`, Z the
K-gon circumscribing the ZMP disc; a mover in its box is a load on the box's four
corners (the box is their convex hull). The minimum of the concave r over N is at a
vertex, which has at most three loaded supports: a vertex of Z in the triangle of
three supports, the crossing of an edge of Z by the segment of two supports, or one
support inside Z (:func:`load_vertices`). ``carry_bound(..., loads="worst")`` is
:math:`\min_{\text{vertices}} r(n) \le 1 - \lambda^*`: sound for every admissible
load distribution. It is 0 as soon as one carrier and a mover can hold the object
alone (their segment crosses Z: a lone carrier cannot push without turning it), which
a formation with a robot opposite the mover always allows: under static
indeterminacy the transition could not run in most formations.

The compliant load model (what the controller uses)
---------------------------------------------------
The supports are equal vertical springs at equal heights under a rigid object: the
object deflects in a plane, so a loaded support carries
:math:`n_i = \max(0, \alpha + \beta^\top p_i)`, the KKT point of
:math:`\min \sum n_i^2` over the admissible loads (:func:`compliant_loads`). MuJoCo's
soft contacts (one solref for every contact, robot tops at one height) load the
supports this way up to per-contact weights; the replays of the missions that slipped
without the moment row (issue 16: 30, 47, 63) hold with it (README, "Reconfiguration
on the move"). For a fixed active set n is affine in z, so r(n(z)) is concave in z
and its minimum over Z is at a vertex of Z; the mover's box is sampled at its corners
(the loads are not affine in the mover's position: a sampled, not a proven, minimum).
``carry_bound(..., loads="compliant")`` is the minimum of r over those 8 x 4 rows
(4^m for m <= 2 movers, every mover at the same corner beyond); a ZMP outside the hull
of the sampled supports is skipped (the filter's ZMP rows keep z inside the hull).

The ZMP disc
------------
Under :math:`\|a\| \le \eta\mu g \phi` the ZMP is within :math:`\rho_z \phi` of c
(rho_z = h eta mu), and F(r) = carry_bound for the ZMP radius r is non-increasing in
r. :func:`acceleration_bound` returns a phi with phi <= F(rho_z phi) (so its own ZMPs
are covered) and phi <= 1 - lambda*: phi(t) = min(t, F(rho_z t)) is sound for every t,
and it takes the best of t = 1 - lambda* and one secant step toward t = F(rho_z t).
The ZMP's direction is not used (z = -(h/g) a lies along -a, where proportional
friction makes no moment): conservative.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .barriers import polygon_directions
from .exceptions import InvalidInputError

__all__ = [
    "acceleration_bound",
    "carry_bound",
    "compliant_loads",
    "load_vertices",
    "moment_free_capacity",
    "zmp_polygon",
]

FloatArray = NDArray[np.float64]

#: Sides of the K-gon circumscribing the ZMP disc (as onthemove.ZMP_SIDES).
ZMP_SIDES = 8
_EPS = 1e-12
#: Feasibility tolerance of a vertex (barycentric / segment parameters), dimensionless.
_FEAS = 1e-9
#: Bisection steps of the outer (tau) and inner (t) minimisations of :func:`_radial`.
_BISECT_TAU = 26
_BISECT_T = 20


def zmp_polygon(rho_z: float, sides: int = ZMP_SIDES) -> FloatArray:
    """(sides, 2) vertices of the K-gon ``c_k . z <= rho_z`` (``polygon_directions``).

    The K-gon circumscribes the disc of radius ``rho_z`` about the origin; its vertices
    are at the angles 2 pi (k + 1/2) / K, radius rho_z / cos(pi / K), counter-clockwise.
    """
    if not (math.isfinite(rho_z) and rho_z >= 0.0):
        raise InvalidInputError(f"rho_z must be a finite number >= 0, got {rho_z!r}")
    ang = 2.0 * np.pi * (np.arange(sides) + 0.5) / sides
    r = rho_z / math.cos(math.pi / sides)
    return r * np.column_stack([np.cos(ang), np.sin(ang)])


def _supports(
    carriers: FloatArray, boxes: Sequence[tuple[FloatArray, FloatArray]]
) -> tuple[FloatArray, int]:
    pts = [np.asarray(carriers, dtype=float).reshape(-1, 2)]
    for lo, hi in boxes:
        lo = np.asarray(lo, dtype=float).reshape(2)
        hi = np.asarray(hi, dtype=float).reshape(2)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi >= lo)):
            raise InvalidInputError(f"a mover's box must be finite with hi >= lo, got {lo}, {hi}")
        pts.append(np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]))
    return np.vstack(pts), pts[0].shape[0]


def load_vertices(
    carriers: FloatArray,
    boxes: Sequence[tuple[FloatArray, FloatArray]],
    rho_z: float,
    sides: int = ZMP_SIDES,
) -> FloatArray:
    r"""The carriers' loads at every vertex of the load polytope N (module docstring).

    Parameters
    ----------
    carriers
        (s, 2) carrier positions relative to c, m.
    boxes
        Per mover, (lo, hi) corners of the box its position stays in (relative), m.
    rho_z
        Radius of the ZMP disc about c, m (Z circumscribes it with ``sides`` sides).

    Returns
    -------
    ndarray
        (V, s) the carriers' normalised loads at the vertices (rows unique to 1e-12; a
        row sums to 1 minus the movers' share). (0, s) when N is empty (the supports
        cannot hold every ZMP of Z).
    """
    q, s = _supports(carriers, boxes)
    if s == 0:
        return np.zeros((0, 0))
    zv = zmp_polygon(rho_z, sides)
    dirs = polygon_directions(sides)
    a_n = q.shape[0]
    rows: list[FloatArray] = []
    # one support inside Z
    inside = np.all(q @ dirs.T <= rho_z + _FEAS, axis=1)
    for a in np.flatnonzero(inside):
        n = np.zeros(a_n)
        n[a] = 1.0
        rows.append(n[None, :])
    # the segment of two supports crossing an edge of Z
    if a_n >= 2:
        pa, pb = (np.array(x) for x in zip(*itertools.combinations(range(a_n), 2), strict=True))
        e0, e1 = zv, np.roll(zv, -1, axis=0)
        qa, dq = q[pa][:, None, :], (q[pb] - q[pa])[:, None, :]  # (P, 1, 2)
        de = (e1 - e0)[None, :, :]  # (1, K, 2)
        den = dq[..., 0] * de[..., 1] - dq[..., 1] * de[..., 0]  # cross(dq, de)
        w = e0[None, :, :] - qa
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (w[..., 0] * de[..., 1] - w[..., 1] * de[..., 0]) / den
            u = (w[..., 0] * dq[..., 1] - w[..., 1] * dq[..., 0]) / den
        ok = (np.abs(den) > _EPS) & (t >= -_FEAS) & (t <= 1 + _FEAS) & (u >= -_FEAS)
        ok &= u <= 1 + _FEAS
        ip, _ = np.nonzero(ok)
        if ip.size:
            tt = np.clip(t[ok], 0.0, 1.0)
            n = np.zeros((ip.size, a_n))
            n[np.arange(ip.size), pa[ip]] = 1.0 - tt
            n[np.arange(ip.size), pb[ip]] += tt
            rows.append(n)
    # a vertex of Z in the triangle of three supports
    if a_n >= 3:
        tri = np.array(list(itertools.combinations(range(a_n), 3)))
        a0, b0, c0 = q[tri[:, 0]], q[tri[:, 1]], q[tri[:, 2]]
        area = (b0[:, 0] - a0[:, 0]) * (c0[:, 1] - a0[:, 1]) - (b0[:, 1] - a0[:, 1]) * (
            c0[:, 0] - a0[:, 0]
        )
        good = np.abs(area) > _EPS
        tri, a0, b0, c0, area = tri[good], a0[good], b0[good], c0[good], area[good]

        def cross(p: FloatArray, r: FloatArray, z: FloatArray) -> FloatArray:
            return (r[:, None, 0] - p[:, None, 0]) * (z[None, :, 1] - p[:, None, 1]) - (
                r[:, None, 1] - p[:, None, 1]
            ) * (z[None, :, 0] - p[:, None, 0])

        la = cross(b0, c0, zv) / area[:, None]  # weight of a0: area(z, b, c) / area
        lb = cross(c0, a0, zv) / area[:, None]
        lc = 1.0 - la - lb
        ok = (la >= -_FEAS) & (lb >= -_FEAS) & (lc >= -_FEAS)
        it, ik = np.nonzero(ok)
        if it.size:
            w3 = np.clip(np.stack([la[it, ik], lb[it, ik], lc[it, ik]], axis=1), 0.0, None)
            w3 /= w3.sum(axis=1, keepdims=True)
            n = np.zeros((it.size, a_n))
            for col in range(3):
                np.add.at(n, (np.arange(it.size), tri[it, col]), w3[:, col])
            rows.append(n)
    if not rows:
        return np.zeros((0, s))
    loads = np.vstack(rows)[:, :s]
    return np.unique(np.round(loads, 12), axis=0)


def polygon_vertex_directions(sides: int) -> FloatArray:
    """(sides // 2, 2) unit directions of half the vertices of the filter's friction polygon.

    :class:`~mrs_convex.barriers.AccelerationPolygon` has facet normals at 2 pi j / N, so
    its vertices are at 2 pi (j + 1/2) / N; the polygon is symmetric (N even), so half of
    them (and their opposites, by the symmetry of A(n)) are all the vertices.
    """
    if not (isinstance(sides, int | np.integer) and 4 <= sides <= 64 and sides % 2 == 0):
        raise InvalidInputError(f"sides must be an even integer from 4 to 64, got {sides!r}")
    ang = 2.0 * np.pi * (np.arange(sides // 2) + 0.5) / sides
    return np.column_stack([np.cos(ang), np.sin(ang)])


def _bisect(f_slope: Any, lo: FloatArray, hi: FloatArray, steps: int) -> FloatArray:
    """Minimiser of a convex function per row by bisection on the sign of its slope."""
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        up = f_slope(mid) > 0.0
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    return 0.5 * (lo + hi)


def _frame_brackets(
    p: FloatArray, n: FloatArray, u: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The coordinates (x, y) of p_i^perp in the frame (u, u^perp), (E, k) each, and the
    bisection brackets |tau| <= T, |t| <= t_max of :func:`_radial_general`, (E,) each.

    Brackets: the minimum is <= S = sum n (t = tau = 0), each term is >= |1 - tau x_i|
    and >= |t - tau y_i|, so |tau| <= 2 S / X (X = sum n |x|) and |t| <= (S + T Y) / S.
    """
    uperp = np.column_stack([-u[:, 1], u[:, 0]])
    pp = np.stack([-p[..., 1], p[..., 0]], axis=-1)  # p^perp
    x = np.einsum("ekj,ej->ek", pp, u)
    y = np.einsum("ekj,ej->ek", pp, uperp)
    s_sum = n.sum(axis=1)
    xs = (n * np.abs(x)).sum(axis=1)
    ys = (n * np.abs(y)).sum(axis=1)
    big = np.where(xs > _EPS, 2.0 * s_sum / np.maximum(xs, _EPS), 1.0) * (1.0 + 1e-9)
    tbig = np.where(s_sum > _EPS, (s_sum + big * ys) / np.maximum(s_sum, _EPS), 1.0) + 1e-9
    return x, y, big, tbig


def _radial(p: FloatArray, n: FloatArray, u: FloatArray) -> FloatArray:
    r""":func:`_radial_general`, the same floating-point operations in a cheaper layout.

    The nested bisection spends its time in numpy's per-call overhead on (E, k) arrays
    with k <= 3 loaded carriers, most of it in the reduction over k (``sum(axis=1)`` of
    a short inner axis). Here the per-carrier arrays are (k, E) and the sum over k is
    additions in index order from +0.0, which is what numpy's reduction does for fewer
    than 8 terms (its pairwise summation starts at 8; ``tests/test_hot_paths.py`` checks
    the two agree bit for bit, signed zeros included). Every other element is computed by the same
    operation on the same operands. The masks of the general code are dropped when
    they cannot act: r = hypot(a, b) is 0 only if a = b = 0, so with no a = 0 (a
    depends on tau only, checked per evaluation) both ``np.where`` pick the quotient.
    With 8 or more columns (never in a formation's loaded vertices) it is the general
    code.
    """
    k = n.shape[1]
    if k >= 8 or k == 0:
        return _radial_general(p, n, u)
    x, y, big, tbig = _frame_brackets(p, n, u)
    xt, yt, nt = x.T.copy(), y.T.copy(), n.T.copy()  # (k, E)

    def colsum(q: FloatArray) -> FloatArray:
        s = 0.0 + q[0]  # numpy's sum starts from +0.0 (an all -0.0 row sums to +0.0)
        for j in range(1, k):
            s += q[j]
        return s

    def quotient(num: FloatArray, r: FloatArray, exact: bool) -> FloatArray:
        if exact:  # r > 0 everywhere: the general code's masks select num / r
            return num / r
        return np.where(r > 0.0, num / np.where(r > 0.0, r, 1.0), 0.0)

    def inner_t(tau: FloatArray) -> tuple[FloatArray, FloatArray, bool]:
        a = 1.0 - tau * xt
        c = -tau * yt
        exact = bool(a.all())
        lo, hi = -tbig, tbig.copy()
        for _ in range(_BISECT_T):
            mid = 0.5 * (lo + hi)
            b = mid + c
            q = quotient(b, np.hypot(a, b), exact)
            up = colsum(nt * q) > 0.0
            hi = np.where(up, mid, hi)
            lo = np.where(up, lo, mid)
        return 0.5 * (lo + hi), a, exact

    lo, hi = -big, big.copy()
    for _ in range(_BISECT_TAU):
        mid = 0.5 * (lo + hi)
        t, a, exact = inner_t(mid)
        b = t - mid * yt
        g = -(a * xt + b * yt)
        up = colsum(nt * quotient(g, np.hypot(a, b), exact)) > 0.0
        hi = np.where(up, mid, hi)
        lo = np.where(up, lo, mid)
    tau = 0.5 * (lo + hi)
    t, _, _ = inner_t(tau)
    return colsum(nt * np.hypot(1.0 - tau * xt, t - tau * yt))


def _radial_general(p: FloatArray, n: FloatArray, u: FloatArray) -> FloatArray:
    r"""min over (t, tau) of sum_i n_i |u + t u^perp - tau p_i^perp|, per row (E rows).

    ``p`` (E, k, 2), ``n`` (E, k), ``u`` (E, 2). In the frame (u, u^perp) the term i is
    :math:`\|(1 - \tau x_i,\ t - \tau y_i)\|` with :math:`(x_i, y_i)` the coordinates of
    :math:`p_i^\perp`; jointly convex in (t, tau), so the partial minimum over t is
    convex in tau (its slope is the tau-derivative at the inner minimiser): nested
    bisection, each on the sign of a subgradient.
    """
    x, y, big, tbig = _frame_brackets(p, n, u)

    def inner_t(tau: FloatArray) -> FloatArray:
        a = 1.0 - tau[:, None] * x
        c = -tau[:, None] * y

        def slope(t: FloatArray) -> FloatArray:
            b = t[:, None] + c
            r = np.hypot(a, b)
            return (n * np.where(r > 0.0, b / np.where(r > 0.0, r, 1.0), 0.0)).sum(axis=1)

        return _bisect(slope, -tbig, tbig.copy(), _BISECT_T)

    def slope_tau(tau: FloatArray) -> FloatArray:
        t = inner_t(tau)
        a = 1.0 - tau[:, None] * x
        b = t[:, None] - tau[:, None] * y
        r = np.hypot(a, b)
        g = -(a * x + b * y)
        return (n * np.where(r > 0.0, g / np.where(r > 0.0, r, 1.0), 0.0)).sum(axis=1)

    tau = _bisect(slope_tau, -big, big.copy(), _BISECT_TAU)
    t = inner_t(tau)
    return (n * np.hypot(1.0 - tau[:, None] * x, t[:, None] - tau[:, None] * y)).sum(axis=1)


def moment_free_capacity(positions: FloatArray, loads: FloatArray, sides: int = 16) -> FloatArray:
    r"""The capacity r(n) of each load row (module docstring), in units of mu g.

    Parameters
    ----------
    positions
        (k, 2) carrier positions relative to the centre of mass, or (V, k, 2) per row, m.
    loads
        (V, k) normalised normal loads of those carriers (>= 0).
    sides
        N of the friction polygon the filter keeps the acceleration in (even).

    Returns
    -------
    ndarray
        (V,) r: the regular N-gon of radius mu g r with vertices at 2 pi (j + 1/2) / N
        (the filter's :class:`~mrs_convex.barriers.AccelerationPolygon`) lies in
        mu g A(n), so every acceleration the filter allows at that radius has friction
        forces in the Coulomb discs mu n_i m g giving m a and no yaw moment about the
        centre of mass. r <= sum n (today's value) and >= the disc capacity R(n).
    """
    n = np.asarray(loads, dtype=float)
    if n.ndim != 2 or np.any(n < -_FEAS) or not np.all(np.isfinite(n)):
        raise InvalidInputError("loads must be a finite (V, k) array of numbers >= 0")
    n = np.maximum(n, 0.0)
    p = np.asarray(positions, dtype=float)
    if p.ndim == 2:
        p = np.broadcast_to(p, (n.shape[0], *p.shape))
    if p.shape != (*n.shape, 2) or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"positions must be (k, 2) or (V, k, 2) for loads {n.shape}")
    dirs = polygon_vertex_directions(sides)
    v, m = n.shape[0], dirs.shape[0]
    if v == 0:
        return np.zeros(0)
    rows = np.repeat(np.arange(v), m)
    r = _radial(p[rows], n[rows], np.tile(dirs, (v, 1))).reshape(v, m).min(axis=1)
    return np.clip(np.minimum(r, n.sum(axis=1)), 0.0, None)


def compliant_loads(points: FloatArray, z: FloatArray, iters: int = 30) -> FloatArray:
    r"""The loads of a rigid object on equal vertical springs at equal heights.

    A rigid slab on springs of one stiffness deflects in a plane, so a loaded support
    carries :math:`n_i = \max(0, \alpha + \beta^\top p_i)`: the KKT conditions of
    :math:`\min \sum_i n_i^2` s.t. :math:`n \ge 0,\ \sum_i n_i = 1,\ \sum_i n_i p_i = z`
    (the minimum-norm statically admissible loads). Solved per row by the semismooth
    Newton iteration on the active set (a support whose plane value is <= 0 lifts off).

    Parameters
    ----------
    points
        (V, k, 2) support positions per row, m.
    z
        (V, 2) ZMP per row, m.

    Returns
    -------
    ndarray
        (V, k) loads; a row of NaN when z is outside the hull of its supports (no
        admissible loads).
    """
    p = np.asarray(points, dtype=float)
    z = np.asarray(z, dtype=float)
    v, k = p.shape[0], p.shape[1]
    ph = np.concatenate([np.ones((v, k, 1)), p], axis=2)  # (V, k, 3): rows (1, p_i)
    rhs = np.concatenate([np.ones((v, 1)), z], axis=1)  # (V, 3)
    act = np.ones((v, k), dtype=bool)
    n = np.full((v, k), np.nan)
    for _ in range(iters):
        pa = ph * act[:, :, None]
        m = np.einsum("vki,vkj->vij", pa, pa)  # sum over the active supports of (1,p)(1,p)^T
        m += 1e-12 * np.eye(3)
        coef = np.linalg.solve(m, rhs[:, :, None])[:, :, 0]  # (alpha, beta)
        plane = np.einsum("vki,vi->vk", ph, coef)
        new = plane > 0.0
        n = np.where(new, plane, 0.0)
        if np.array_equal(new, act):
            break
        act = new
    ok = (np.abs(n.sum(axis=1) - 1.0) < 1e-6) & (
        np.linalg.norm(np.einsum("vk,vkj->vj", n, p) - z, axis=1) < 1e-6
    )
    n[~ok] = np.nan
    return n


def carry_bound(
    carriers: FloatArray,
    boxes: Sequence[tuple[FloatArray, FloatArray]],
    rho_z: float,
    loads: str = "worst",
    sides: int = 16,
    cap: float = 1.0,
) -> float:
    r"""phi_c: the no-slip, no-yaw acceleration bound is ``eta mu g phi_c`` (module doc).

    Parameters
    ----------
    carriers
        (s, 2) carrier positions relative to c_o, m.
    boxes
        Per mover, (lo, hi) corners of the box its position stays in (relative), m.
    rho_z
        Radius of the disc of ZMPs about c_o, m (the K-gon circumscribes it).
    loads
        ``"worst"``: every admissible load distribution (the vertices of N, sound under
        static indeterminacy). ``"compliant"``: the loads of :func:`compliant_loads`
        (equal stiffness, equal heights) with the ZMP at the vertices of Z and each
        mover at its box's corners (module docstring, "The compliant load model").
    sides
        N of the filter's friction polygon (``DynamicsParams.polygon_sides``).
    cap
        The result is min(phi_c, cap) (the caller's other bound, e.g. 1 - lambda*).

    Returns
    -------
    float
        min(phi_c, cap) in [0, 1]: phi_c is 0 when no load distribution holds every
        ZMP of Z, or (worst case) a vertex leaves a lone carrier off c. With
        ``"worst"``, phi_c <= 1 - lambda* of :func:`~mrs_convex.onthemove.mover_load_bound`.
    """
    return _rows_bound(_bound_rows(carriers, boxes, rho_z, loads), sides, cap)


def _bound_rows(
    carriers: FloatArray,
    boxes: Sequence[tuple[FloatArray, FloatArray]],
    rho_z: float,
    loads: str,
) -> tuple[FloatArray, FloatArray] | None:
    """The load rows :func:`carry_bound` takes the capacity of: (V, k) loads and
    (V, k, 2) positions of the loaded carriers; None when there is no carrier."""
    car = np.asarray(carriers, dtype=float).reshape(-1, 2)
    s = car.shape[0]
    if s == 0:
        return None
    if loads == "worst":
        n_all = load_vertices(car, boxes, rho_z)
        pos_all = np.broadcast_to(car, (n_all.shape[0], s, 2))
    elif loads == "compliant":
        n_all, pos_all = _compliant_rows(car, boxes, rho_z)
    else:
        raise InvalidInputError(f"loads must be 'worst' or 'compliant', got {loads!r}")
    held = ~np.any(np.isnan(n_all), axis=1)  # a ZMP outside the supports' hull: the
    n_all, pos_all = n_all[held], pos_all[held]  # filter's ZMP rows exclude it
    if n_all.shape[0] == 0:
        return n_all, pos_all
    # rows by increasing carrier share: the smallest shares give a low running minimum
    order = np.argsort(n_all.sum(axis=1))
    n_all, pos_all = n_all[order], pos_all[order]
    # only the loaded carriers of each row matter (<= 3 at a vertex)
    k = max(1, int((n_all > 0).sum(axis=1).max()))
    idx = np.argsort(~(n_all > 0), axis=1, kind="stable")[:, :k]
    n = np.take_along_axis(n_all, idx, axis=1)
    pos = np.take_along_axis(pos_all, idx[:, :, None], axis=1)
    return n, pos


def _rows_bound(rows: tuple[FloatArray, FloatArray] | None, sides: int, cap: float) -> float:
    """:func:`carry_bound` of the rows of :func:`_bound_rows`."""
    if rows is None or rows[0].shape[0] == 0:
        return 0.0
    n, pos = rows
    r = moment_free_capacity(pos, n, sides)
    return float(min(1.0, cap, r.min()))


def _holds(rows: tuple[FloatArray, FloatArray] | None, sides: int, level: float) -> bool:
    r"""Whether ``_rows_bound(rows, sides, 1.0) >= level`` is certain without the bisection.

    A sufficient condition (False says nothing). ``moment_free_capacity`` returns, per
    load row, min(sum n, min over the directions u of the value r~ that :func:`_radial`
    computes), clipped at 0. r~ is the objective
    :math:`\sum_i n_i \|(1 - \tau x_i,\ t - \tau y_i)\|` evaluated in floating point at
    the bisection's last (t, tau), |tau| <= ``big`` = 2 S / X (S = sum n, X = sum n |x|).
    Each term is >= its first coordinate, so in exact arithmetic r~ >= G(tau) >=
    min G, :math:`G(\tau) = \sum_i n_i |1 - \tau x_i|`: convex, piecewise linear, its
    minimum at a kink tau = 1 / x_j or (no kink) anywhere, e.g. tau = 0. The rounding
    of r~ (1 - tau x_i, hypot within an ulp, the products and the sum of nonnegative
    terms) lowers it by at most ~1e-15 (S + |tau| X) <= 4e-15 S, and the evaluation of
    G at the rounded kinks here errs by ~1e-15 (G + S); the test keeps a margin of 1e-10
    (and a relative 1e-12) above both. Then every row's value is >= level, and so is
    their minimum min(1, r.min()) when level <= 1.
    """
    if rows is None or rows[0].shape[0] == 0 or not (0.0 <= level <= 1.0):
        return False
    n, pos = rows
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(pos))) or np.any(n < -_FEAS):
        return False  # moment_free_capacity raises: the general path says so
    try:
        dirs = polygon_vertex_directions(sides)
    except InvalidInputError:
        return False
    n = np.maximum(n, 0.0)
    s_sum = n.sum(axis=1)  # moment_free_capacity's cap of each row, the same sum
    if not (np.all(s_sum >= level) and np.all(s_sum <= 2.0)):
        return False
    v, m = n.shape[0], dirs.shape[0]
    rows_i = np.repeat(np.arange(v), m)
    p, w, u = pos[rows_i], n[rows_i], np.tile(dirs, (v, 1))
    pp = np.stack([-p[..., 1], p[..., 0]], axis=-1)  # p^perp, as _radial
    x = np.einsum("ekj,ej->ek", pp, u)
    with np.errstate(divide="ignore", over="ignore"):
        kinks = np.where(x != 0.0, 1.0 / np.where(x != 0.0, x, 1.0), 0.0)
    taus = np.concatenate([np.zeros((x.shape[0], 1)), kinks], axis=1)  # (E, k + 1)
    with np.errstate(over="ignore", invalid="ignore"):
        g = (w[:, None, :] * np.abs(1.0 - taus[:, :, None] * x[:, None, :])).sum(axis=2)
    low = g.min(axis=1)
    return bool(np.all(low * (1.0 - 1e-12) >= level + 1e-10))


def _compliant_rows(
    car: FloatArray, boxes: Sequence[tuple[FloatArray, FloatArray]], rho_z: float
) -> tuple[FloatArray, FloatArray]:
    """Carrier loads (V, s) and positions (V, s, 2) of the compliant model's samples."""
    s = car.shape[0]
    samples = []
    for lo, hi in boxes:
        lo = np.asarray(lo, dtype=float).reshape(2)
        hi = np.asarray(hi, dtype=float).reshape(2)
        samples.append(np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]]))
    if len(samples) <= 2:
        combos = list(itertools.product(*[range(4)] * len(samples)))
    else:  # every mover at the same corner (4 rows, not 4^m)
        combos = [(c,) * len(samples) for c in range(4)]
    zv = zmp_polygon(rho_z)
    rows_p, rows_z = [], []
    for combo in combos:
        movers = np.array([samples[j][c] for j, c in enumerate(combo)]).reshape(-1, 2)
        pts = np.vstack([car, movers])
        for z in zv:
            rows_p.append(pts)
            rows_z.append(z)
    pts_all = np.array(rows_p)
    n = compliant_loads(pts_all, np.array(rows_z))
    return n[:, :s], pts_all[:, :s, :]


def acceleration_bound(
    carriers: FloatArray,
    boxes: Sequence[tuple[FloatArray, FloatArray]],
    rho_z: float,
    loads: str = "compliant",
    sides: int = 16,
    cap: float = 1.0,
) -> float:
    r"""phi with ``|a| <= eta mu g phi`` free of slip and yaw, the ZMP disc scaled by phi.

    Under ``|a| <= eta mu g phi`` the ZMP stays within rho_z phi of c (rho_z = h eta mu),
    so with F(r) = :func:`carry_bound` for the ZMP radius r (non-increasing in r: a
    larger disc holds more load distributions), any t gives the sound value
    phi(t) = min(t, F(rho_z t)): if F(rho_z t) >= t the ZMPs of phi = t are within the
    disc the bound was computed for; else phi = F(rho_z t) < t, whose ZMPs are within
    rho_z t. phi(t) is largest where t = F(rho_z t); this takes t = cap, then the secant
    step between t = cap and t = F(rho_z cap) (three evaluations at most) and returns
    the largest sound value.

    Parameters
    ----------
    carriers, boxes, loads, sides
        As :func:`carry_bound`.
    rho_z
        ZMP radius at phi = 1, m (``onthemove.zmp_radius``: h eta mu).
    cap
        The other bound (1 - lambda*): the result is <= cap.

    Returns
    -------
    float
        phi in [0, cap].
    """

    def f(t: float) -> float:
        return carry_bound(carriers, boxes, rho_z * t, loads, sides, cap=1.0)

    t1 = float(cap)
    rows = _bound_rows(carriers, boxes, rho_z * t1, loads)
    if _holds(rows, sides, t1):  # f(t1) >= t1 for certain: its value cannot matter
        return t1
    f1 = _rows_bound(rows, sides, 1.0)  # = f(t1)
    if f1 >= t1:
        return t1
    best = f1  # sound: phi(t1)
    f2 = f(f1)  # >= f1 (a smaller disc)
    if f2 <= f1 + 1e-6:
        return best
    # secant root of g(t) = F(rho_z t) - t between t = f1 (g >= 0) and t = cap (g < 0)
    g1, g2 = f2 - f1, f1 - t1
    t3 = f1 + (t1 - f1) * g1 / (g1 - g2)
    return max(best, min(t3, f(t3)))
