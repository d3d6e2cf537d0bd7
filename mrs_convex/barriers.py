r"""The safety filter's constraints, one small class per family (pink's barrier pattern).

A :class:`Barrier` declares a vector of barrier values :math:`h(q) \ge 0` (m) and their
Jacobian with respect to the filter's decision vector of velocities :math:`x`; the base
class turns them into the discrete-time control-barrier rows

.. math:: J x \ge -\tfrac{\gamma}{\Delta t}\, h(q),

which make :math:`h(q + x\,\Delta t) \ge (1 - \gamma)\, h(q)` exact for a linear
:math:`h` and sufficient for a convex one (:math:`h(q + x\Delta t) \ge h(q) + \Delta t\,
J x` by convexity). The filter stacks the rows of every family it composes
(:class:`~mrs_convex.safety.SafetyFilter`): ``filter_mover`` = keep-in + obstacle
clearance + balance cone, ``filter_transport`` = obstacle clearance on the common
velocity, ``filter_movers`` = keep-in + obstacle clearance + pair clearance.

Decision vectors: one robot's command (2,), the common transport velocity (2,) (every
robot's Jacobian lands in the same two columns: ``common=True``), or n stacked commands
(2n,) (robot i owns columns 2i, 2i+1).

Rows that the speed box :math:`|x_c| \le v_{max}` already implies are dropped before the
solve: with :math:`\|J_r\|_1 \le \sqrt2` (one robot, unit normal) a row holds for every
box point when :math:`h \ge \sqrt2\, v_{max} \Delta t / \gamma` (``h_max``); pair rows
(two unit blocks) need twice that (``box_factor = 2``).

With bounded acceleration (:class:`~mrs_convex.params.DynamicsParams`) the decision
vector is the next velocity and three more families join: :class:`AccelerationPolygon`
(friction, drive), :class:`ZmpLimit` (tipping) and :class:`BrakingBarrier`, which turns
any of the barriers above into its braking-aware form (derivation in its docstring).

Where a new barrier goes: a subclass here with ``compute_barrier``, ``compute_jacobian``
and ``label`` (or a :class:`RowFamily` with ``qp_rows`` for a limit that is not a
barrier); the filter method that needs it adds it to its list.
"""

from __future__ import annotations

import abc
import bisect
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from .geometry import ConvexPolygon, pair_distances

__all__ = [
    "AccelerationPolygon",
    "BalanceCone",
    "Barrier",
    "Braking",
    "BrakingBarrier",
    "KeepIn",
    "ObstacleClearance",
    "PairClearance",
    "RowFamily",
    "Rows",
    "ZmpLimit",
    "polygon_directions",
    "stack_rows",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Centre distances below this have no direction (robot on top of an obstacle), m.
MIN_DIST = 1e-12
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


@dataclass
class Rows:
    """Constraint rows ``A x >= b`` of one step, with what each row is.

    Attributes
    ----------
    A, b
        (r, nv) and (r,).
    h
        (r,) value of each row's barrier (or limit margin) at the current state; a
        negative value names the row in a hold/brake reason.
    label
        Row index -> a name for reasons.
    tight
        (r,) coefficient of the balance-margin slack column, or ``None``.
    """

    A: FloatArray
    b: FloatArray
    h: FloatArray
    label: Callable[[int], str] = field(default=lambda r: f"row {r}")
    tight: FloatArray | None = None

    @property
    def count(self) -> int:
        """Number of rows."""
        return int(self.b.shape[0])


class RowFamily(abc.ABC):
    """Anything that gives QP rows for the filter's decision vector."""

    #: Short name of the family (for reasons and tables).
    kind: ClassVar[str] = ""

    @abc.abstractmethod
    def qp_rows(self, nv: int, rate: float, h_max: float) -> Rows:
        """Rows ``A x >= b`` on the (nv,) decision vector.

        Parameters
        ----------
        nv
            Length of the decision vector.
        rate
            gamma / dt, 1/s.
        h_max
            Barrier value above which a single-robot unit row is implied by the box, m.
        """


class Barrier(RowFamily):
    r"""A vector of barriers :math:`h(q) \ge 0` and their Jacobian (module docstring).

    Subclasses compute ``h`` once at construction (a barrier is a snapshot of one state)
    and give the Jacobian of selected rows.
    """

    #: Rows with ``h >= box_factor * h_max`` are implied by the speed box.
    box_factor: ClassVar[float] = 1.0
    #: Whether :class:`BrakingBarrier` may use the direction-aware bound of the braking
    #: path's cost (``False``: the plain linear bound only; see BrakingBarrier).
    direction_aware: ClassVar[bool] = True

    @abc.abstractmethod
    def compute_barrier(self) -> FloatArray:
        """(m,) barrier values at the current state, m."""

    @abc.abstractmethod
    def compute_jacobian(self, rows: IntArray, nv: int) -> FloatArray:
        """(len(rows), nv) Jacobian of the selected barriers w.r.t. the decision vector."""

    @abc.abstractmethod
    def label(self, row: int) -> str:
        """Name of barrier ``row`` for reasons."""

    def slack(self, rows: IntArray, rate: float) -> FloatArray | None:
        """Coefficients of a margin slack column (``None``: the family has no slack)."""
        return None

    def qp_rows(self, nv: int, rate: float, h_max: float) -> Rows:
        """``J x >= -rate * h`` for every barrier the box does not imply."""
        h = self.compute_barrier()
        keep = (h < self.box_factor * h_max).nonzero()[0]  # = np.flatnonzero (h is 1-D)
        if not keep.size:
            return Rows(_EMPTY.reshape(0, nv), _EMPTY, _EMPTY)
        hk = h[keep]
        return Rows(
            self.compute_jacobian(keep, nv),
            -rate * hk,
            hk,
            lambda i: self.label(int(keep[i])),
            self.slack(keep, rate),
        )


def _place(rows: int, nv: int, robot: IntArray, coef: FloatArray, common: bool) -> FloatArray:
    """Jacobian rows with ``coef`` (k, 2) in the two columns of each row's robot."""
    if common or nv == 2:
        return coef
    A = np.zeros((rows, nv))
    flat = A.reshape(-1)
    base = np.arange(rows) * nv + 2 * robot
    flat[base] = coef[:, 0]
    flat[base + 1] = coef[:, 1]
    return A


class KeepIn(Barrier):
    r"""Every moving robot stays inside the object with a margin (Eq. 2.8).

    :math:`h_{ij} = n_j^\top q_i - e_j - m_b` for robot i and edge j (``ConvexPolygon``
    inward unit normals :math:`n_j`, offsets :math:`e_j`); linear, so the row is exact.

    Parameters
    ----------
    points
        (n, 2) robot positions, m.
    polygon
        The object.
    margin
        Inward distance kept from every edge, m.
    single
        Label rows ``"edge j"`` (one mover) instead of ``"robot row i edge j"``.
    """

    kind = "keep-in"

    def __init__(
        self, points: FloatArray, polygon: ConvexPolygon, margin: float, *, single: bool = False
    ) -> None:
        self.points = points
        self.normals = polygon.inward_normals
        self.k = self.normals.shape[0]
        #: (n, k) signed distance of each robot to each edge line, m.
        self.edge = points @ self.normals.T - polygon.offsets
        self._h = (self.edge - margin).ravel()
        self.single = single

    @property
    def boundary(self) -> float:
        """Smallest inward distance of a robot to an edge, m."""
        return float(self.edge.min())

    def compute_barrier(self) -> FloatArray:
        return self._h

    def compute_jacobian(self, rows: IntArray, nv: int) -> FloatArray:
        return _place(rows.size, nv, rows // self.k, self.normals[rows % self.k], False)

    def label(self, row: int) -> str:
        if self.single:
            return f"edge {row}"
        return f"robot row {row // self.k} edge {row % self.k}"


class ObstacleClearance(Barrier):
    r"""Every robot keeps a centre distance :math:`\rho` from every obstacle.

    :math:`h_{io} = \|q_i - o\| - \rho`, convex in :math:`q_i`; Jacobian
    :math:`g_{io}^\top = (q_i - o)^\top / \|q_i - o\|`. Obstacles (environment
    obstacles, failed robots, waiting robots) are constants.

    Parameters
    ----------
    points
        (n, 2) robot positions, m.
    obstacles
        (m, 2) centres to clear, m.
    rho
        Clearance, m.
    common
        The decision vector is one velocity shared by every robot (transport).
    single
        Label rows ``"clearance of point [x, y]"`` (one mover).
    """

    kind = "clearance"

    def __init__(
        self,
        points: FloatArray,
        obstacles: FloatArray,
        rho: float,
        *,
        common: bool = False,
        single: bool = False,
    ) -> None:
        self.points = points
        self.obstacles = obstacles
        self.m = obstacles.shape[0]
        # points[0] - obstacles (one robot) or every robot-obstacle difference, and the
        # centre distances (read-only, shared with the step's monitor and forces)
        diff, dist = pair_distances(points[0] if points.shape[0] == 1 else points, obstacles)
        self.diff = diff.reshape(-1, 2)
        self.dist = dist.reshape(-1)
        self._h = self.dist - rho
        self.common = common
        self.single = single

    @property
    def clearance(self) -> float:
        """Smallest centre distance, m (``inf`` without obstacles)."""
        return float(self.dist.min()) if self.dist.size else np.inf

    def compute_barrier(self) -> FloatArray:
        return self._h

    def compute_jacobian(self, rows: IntArray, nv: int) -> FloatArray:
        g = self.diff[rows] / np.maximum(self.dist[rows], MIN_DIST)[:, None]
        return _place(rows.size, nv, rows // max(self.m, 1), g, self.common)

    def label(self, row: int) -> str:
        if self.single:
            return f"clearance of point {self.obstacles[row].tolist()}"
        return f"robot row {row // self.m} clear of obstacle {row % self.m}"


class PairClearance(Barrier):
    r"""Two moving robots i < j keep a centre distance :math:`\rho`.

    :math:`h_{ij} = \|q_i - q_j\| - \rho` (convex); the row is
    :math:`g_{ij}^\top (u_i - u_j) \ge -\frac{\gamma}{\Delta t} h_{ij}`,
    :math:`g_{ij} = (q_i - q_j)/\|q_i - q_j\|`: two unit blocks (``box_factor = 2``).

    Parameters
    ----------
    points
        (n, 2) robot positions, m.
    rho
        Clearance, m.
    pairs
        ``np.triu_indices(n, 1)`` (cached by the caller).
    """

    kind = "pair clearance"
    box_factor = 2.0

    def __init__(self, points: FloatArray, rho: float, pairs: tuple[IntArray, IntArray]) -> None:
        self.ii, self.jj = pairs
        self.diff = points[self.ii] - points[self.jj]
        self.dist = np.sqrt(np.vecdot(self.diff, self.diff))
        self._h = self.dist - rho

    @property
    def clearance(self) -> float:
        """Smallest distance between two robots, m (``inf`` for one robot)."""
        return float(self.dist.min()) if self.dist.size else np.inf

    def compute_barrier(self) -> FloatArray:
        return self._h

    def compute_jacobian(self, rows: IntArray, nv: int) -> FloatArray:
        k = rows.size
        g = self.diff[rows] / np.maximum(self.dist[rows], MIN_DIST)[:, None]
        A = np.zeros((k, nv))
        flat = A.reshape(-1)
        base = np.arange(k) * nv
        pi, pj = 2 * self.ii[rows], 2 * self.jj[rows]
        flat[base + pi] = g[:, 0]
        flat[base + pi + 1] = g[:, 1]
        flat[base + pj] = -g[:, 0]
        flat[base + pj + 1] = -g[:, 1]
        return A

    def label(self, row: int) -> str:
        return f"robot rows {int(self.ii[row])} and {int(self.jj[row])} apart"


class BalanceCone(Barrier):
    r"""One mover keeps the object balanced (Sec. 3.5 made exact).

    The mover must stay in the cone :math:`N p \ge c` of
    :func:`~mrs_convex.geometry.balance_halfplanes` (two unit-normal half-planes, offsets
    :math:`c = N c_o + t` with the margin tightening :math:`t \ge 0`):
    :math:`h = N q - c`, linear, rows exact. When the strict QP is infeasible the filter
    may give up a fraction :math:`\sigma \in [0, 1]` of the tightening: the slack column
    of a row is :math:`\frac{\gamma}{\Delta t} t_i` (:meth:`slack`).

    Parameters
    ----------
    q
        (2,) the mover, m.
    normals, offsets, tight
        (2, 2), (2,), (2,) the half-planes with margin and their tightening.
    """

    kind = "balance"

    def __init__(
        self, q: FloatArray, normals: FloatArray, offsets: FloatArray, tight: FloatArray
    ) -> None:
        self.normals = normals
        self.tight = tight
        self._h = normals @ q - offsets

    @property
    def margin(self) -> float:
        """Signed distance of the mover to the cone with zero margin, m."""
        return float(np.min(self._h + self.tight))

    def compute_barrier(self) -> FloatArray:
        return self._h

    def compute_jacobian(self, rows: IntArray, nv: int) -> FloatArray:
        return self.normals[rows]

    def label(self, row: int) -> str:
        return f"balance half-plane {row}"

    def slack(self, rows: IntArray, rate: float) -> FloatArray | None:
        return rate * self.tight[rows]


def stack_rows(blocks: Sequence[Rows], nv: int) -> Rows:
    """One :class:`Rows` from several, in order (labels and slack columns follow)."""
    blocks = [r for r in blocks if r.count]
    if not blocks:
        return Rows(np.zeros((0, nv)), np.zeros(0), np.zeros(0))
    if len(blocks) == 1:
        one = blocks[0]
        if one.tight is not None and not one.tight.any():
            one.tight = None
        return one
    starts = [0]
    for r in blocks:
        starts.append(starts[-1] + r.count)
    tight = None
    if any(r.tight is not None for r in blocks):
        tight = np.concatenate(
            [r.tight if r.tight is not None else np.zeros(r.count) for r in blocks]
        )
        if not tight.any():
            tight = None

    def label(i: int) -> str:
        k = bisect.bisect_right(starts, i) - 1
        return blocks[k].label(i - starts[k])

    return Rows(
        np.concatenate([r.A for r in blocks]),
        np.concatenate([r.b for r in blocks]),
        np.concatenate([r.h for r in blocks]),
        label,
        tight,
    )


# --------------------------------------------------------------------------------------
# dynamic rows (issue 12): all linear in the next velocity u_k, a = (u_k - u_{k-1}) / dt
# --------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=16)
def polygon_directions(sides: int) -> FloatArray:
    """(sides, 2) unit facet normals ``c_j = (cos 2 pi j / N, sin 2 pi j / N)`` (read-only)."""
    ang = 2.0 * np.pi * np.arange(sides) / sides
    dirs = np.column_stack([np.cos(ang), np.sin(ang)])
    dirs.setflags(write=False)
    return dirs


@functools.lru_cache(maxsize=64)
def _polygon_matrix(n: int, nv: int, sides: int) -> FloatArray:
    """Rows ``-c_j`` of every robot's facets in its columns (read-only, cached)."""
    coef = np.tile(-polygon_directions(sides), (n, 1))
    A = _place(n * sides, nv, np.repeat(np.arange(n), sides), coef, nv == 2)
    A.setflags(write=False)
    return A


class AccelerationPolygon(RowFamily):
    r"""``\|a_i\| \le R`` as the regular N-gon inscribed in the disc, for every robot.

    The polygon with vertices on the circle of radius :math:`R` has facets
    :math:`c_j^\top a \le R\cos(\pi/N)` (:func:`polygon_directions`); with
    :math:`a_i = (u_i - v_i)/\Delta t` each facet is the row

    .. math:: -c_j^\top u_i \ge -c_j^\top v_i - \Delta t\, R \cos(\pi / N).

    Every point of the polygon has :math:`\|a\| \le R`, and every direction keeps at
    least :math:`R \cos(\pi/N)` (the inradius): braking at that rate is always allowed.

    Parameters
    ----------
    v_prev
        (n, 2) previous velocities (n = 1 for one mover or the common transport velocity).
    limit
        R, m/s^2.
    sides
        N.
    dt
        Time step, s.
    name
        ``"friction"`` (the object on the robots, Coulomb: ``R = eta mu g``) or
        ``"drive"``.
    """

    kind = "acceleration"

    def __init__(self, v_prev: FloatArray, limit: float, sides: int, dt: float, name: str) -> None:
        self.v_prev = v_prev
        self.limit = float(limit)
        self.sides = int(sides)
        self.dt = float(dt)
        self.name = name
        self.inradius = self.limit * float(np.cos(np.pi / self.sides))
        self.dirs = polygon_directions(self.sides)

    def qp_rows(self, nv: int, rate: float, h_max: float) -> Rows:
        n, N = self.v_prev.shape[0], self.sides
        rows = n * N
        A = _polygon_matrix(n, nv, N)
        slack = self.dt * self.inradius
        b = -(self.v_prev @ self.dirs.T).ravel() - slack
        h = np.full(rows, slack)  # margin of each facet at u = v_prev, m/s

        def label(i: int) -> str:
            who = f"robot row {i // N} " if n > 1 else ""
            return f"{who}{self.name} limit facet {i % N}"

        return Rows(A, b, h, label)


class ZmpLimit(RowFamily):
    r"""No tipping: the zero-moment point stays inside the support hull (transport).

    Under a horizontal acceleration :math:`a` the object's effective support point is
    the ZMP :math:`z = c_o - (h/g)\, a` (PHYSICS.md: MuJoCo's tipping thresholds agree
    within +0 to +1.5 %). For each edge e of the support hull with inward unit normal
    :math:`n_e`, offset :math:`e_e` and depth :math:`d_e = n_e^\top c_o - e_e` of the
    centroid, :math:`n_e^\top z - e_e \ge \delta` reads
    :math:`n_e^\top a \le (g/h)(d_e - \delta)`, i.e. the row

    .. math:: -n_e^\top u \ge -n_e^\top v - \Delta t\, \tfrac{g}{h} (d_e - \delta).

    Parameters
    ----------
    v_prev
        (2,) previous common velocity, m/s.
    normals, depth
        (k, 2) inward unit normals of the hull edges and (k,) depths ``d_e`` of c_o, m.
    com_height, gravity, margin, dt
        h (m), g (m/s^2), delta (m), dt (s).
    """

    kind = "zmp"

    def __init__(
        self,
        v_prev: FloatArray,
        normals: FloatArray,
        depth: FloatArray,
        com_height: float,
        gravity: float,
        margin: float,
        dt: float,
    ) -> None:
        self.v_prev = v_prev
        self.normals = normals
        self.depth = depth
        self.ratio = gravity / com_height  # g / h, 1/s^2
        self.margin = margin
        self.dt = dt
        #: Largest deceleration allowed in every direction, ``(g/h) min_e (d_e - delta)``.
        self.braking_limit = self.ratio * (float(depth.min()) - margin)

    def zmp_margin(self, accel: FloatArray) -> float:
        """``min_e d_e - (h/g) n_e^T a``: the ZMP's depth in the hull under ``accel``, m."""
        return float((self.depth - (self.normals @ accel) / self.ratio).min())

    def qp_rows(self, nv: int, rate: float, h_max: float) -> Rows:
        lim = self.ratio * (self.depth - self.margin)
        return Rows(
            -self.normals,
            -(self.normals @ self.v_prev) - self.dt * lim,
            self.depth - self.margin,
            lambda i: f"tipping (ZMP) at support-hull edge {i}",
        )


@dataclass
class Braking:
    """The braking model of one step, shared by every :class:`BrakingBarrier`.

    Attributes
    ----------
    v_prev
        (n, 2) previous velocities of the robots of the decision vector (n = 1 for one
        mover or the common transport velocity), m/s.
    a_brake
        a_b, m/s^2.
    r
        Largest velocity change one step allows, ``dt * R``, m/s.
    dt
        Time step, s.
    v_cap
        Upper bound on any robot's speed after the step, m/s (pruning).
    """

    v_prev: FloatArray
    a_brake: float
    r: float
    dt: float
    v_cap: float

    def __post_init__(self) -> None:
        speed = np.sqrt(np.vecdot(self.v_prev, self.v_prev))
        #: per robot: |v_i|, m/s
        self.speed = speed
        s = min(float(speed.max()) + self.r, self.v_cap)
        #: a row whose h exceeds this (per unit weight) holds for every allowed u, m
        self.h_cap = (self.dt * s + s * s / (2.0 * self.a_brake)) * (1.0 + 1e-12)
        #: per robot: (r^2 - |v|^2) / (2 a_b dt), the constant of L_i / dt
        self.const = (self.r * self.r - speed * speed) / (2.0 * self.a_brake * self.dt)
        #: 1 / (a_b dt), the coefficient of v_i^T u_i in L_i / dt
        self.gain = 1.0 / (self.a_brake * self.dt)
        #: per robot: 2 a_b L_i at the braking command u_b = v (1 - a_b dt / |v|)^+, (m/s)^2
        after = np.maximum(speed - self.a_brake * self.dt, 0.0)
        self.lin_at_brake = 2.0 * speed * after - speed * speed + self.r * self.r


class BrakingBarrier(RowFamily):
    r"""A barrier made braking-aware: accept ``u`` only if braking from the next state
    keeps it non-negative (second-order, for bounded acceleration).

    **Policy.** From the next state :math:`(q^+ = q + \Delta t\, u,\ u)` every robot
    brakes along :math:`-\hat u_i` at a constant :math:`a_b` (an acceleration every
    acceleration row allows in every direction: the inradius of the polygons and the ZMP
    braking limit): velocities :math:`u_i(1 - k a_b \Delta t / \|u_i\|)^+`, k = 1, 2, ...

    **Stopping distance (discrete).** With :math:`s = \|u_i\|`, :math:`\delta = a_b
    \Delta t`, the robot travels :math:`\Delta t \sum_{k \ge 1} (s - k\delta)^+ \le
    \int_0^{s/\delta} (s - x\delta)\,\Delta t\, dx = s^2 / (2 a_b) =: D(u_i)` (a
    decreasing function's right Riemann sum is below its integral), on the segment
    :math:`[q_i^+,\ q_i^+ + D\,\hat u_i]`.

    **Barrier along the path.** For a barrier h linear or convex in the positions,
    :math:`h(p) \ge h(q) + J (p - q)` for every p (the tangent plane at the *current*
    state is a global lower bound). On the braking path :math:`p_i - q_i = \Delta t\, u_i
    + \lambda_i \hat u_i`, :math:`0 \le \lambda_i \le D(u_i)`, so with :math:`w_i =
    \|J_i\|` (the norm of robot i's block of the row)

    .. math:: h(p) \ge h(q) + \Delta t\, J u - \textstyle\sum_i w_i D(u_i).

    **Linear in u.** :math:`D` is convex; around the previous velocity :math:`v_i`,
    :math:`\|u_i\|^2 = \|v_i\|^2 + 2 v_i^\top (u_i - v_i) + \|u_i - v_i\|^2` and the
    acceleration rows bound :math:`\|u_i - v_i\| \le r = \Delta t\, R` (the polygons are
    inscribed in the disc of radius R), so :math:`D(u_i) \le L_i(u_i) = (2 v_i^\top u_i -
    \|v_i\|^2 + r^2) / (2 a_b)`, exactly linear. The row (divided by dt, so in m/s) is

    .. math::

        J u - \sum_i \frac{w_i}{a_b \Delta t}\, v_i^\top u_i \ \ge\ -\frac{h(q)}{\Delta t}
        + \sum_i w_i \frac{r^2 - \|v_i\|^2}{2 a_b \Delta t},

    and any u satisfying it (and the acceleration rows) leaves a braking trajectory on
    which h stays non-negative; in particular :math:`h(q^+) \ge 0`.

    **Direction-aware form (beyond the bound above).** That bound charges the whole
    stopping distance against h whatever the direction of motion, so a robot moving
    along or away from a barrier at speed s needs :math:`h \ge s^2 / (2 a_b)` (with
    a_b = 2.9 m/s^2 and h = 1 cm: at most 0.24 m/s). The tangent plane is linear in
    every :math:`\lambda_i`, so its minimum over :math:`0 \le \lambda_i \le D(u_i)`
    is exactly :math:`h(q) + \Delta t\, J u - \sum_i p_i(u_i) / (2 a_b)` with
    :math:`p_i(u_i) = \|u_i\| \max(0, -J_i u_i)` (only the approaching part of the
    path costs). On the disc :math:`\|u_i - v_i\| \le r` the constant
    :math:`P_i = (\|v_i\| + r) \max(0, w_i r - J_i v_i)` bounds :math:`p_i` from above
    (:math:`\|u_i\| \le \|v_i\| + r` and :math:`-J_i u_i \le w_i r - J_i v_i`), so
    the row :math:`J u \ge -h/\Delta t + \sum_i P_i / (2 a_b \Delta t)` is valid too.
    Per row and robot the filter keeps the term that is smaller *at the braking
    command* :math:`u_{b,i} = v_i (1 - a_b \Delta t / \|v_i\|)^+`: :math:`P_i` when
    :math:`P_i \le w_i (2 v_i^\top u_{b,i} - \|v_i\|^2 + r^2)`, the linear
    :math:`w_i L_i` otherwise. Both are valid upper bounds of the path's cost, so the
    row stays safe; the braking command satisfies the chosen row whenever it satisfies
    the linear one, so the recursive feasibility above (and the brake policy) is kept.
    Moving away (:math:`J_i v_i \ge w_i r`) costs nothing; passing an obstacle
    tangentially at speed s costs about :math:`s r / (2 a_b)` (half a step of travel)
    instead of :math:`s^2 / (2 a_b)`.

    **Recursive feasibility.** If the last accepted command satisfied the row, braking
    (:math:`u' = u (1 - \delta/s)`) satisfies the next one: :math:`h(q^+) + \Delta t\,
    J' u' - L(u') \ge D(u) - D(u') - \Delta t\, s' - \epsilon = a_b \Delta t^2/2 -
    \epsilon` with :math:`\epsilon = (r^2 - \delta^2)/(2 a_b)`, non-negative when
    :math:`a_b \ge R/\sqrt2` (true for N >= 4 facets unless the ZMP limit is the
    smaller one). When no command satisfies every row, the filter brakes along this
    certified path (status ``"brake"``).

    Parameters
    ----------
    base
        The barrier (keep-in, clearance, pair clearance, balance) in its usual form.
    brake
        The braking model of the step (:class:`Braking`), shared by every barrier.
    """

    kind = "braking"

    def __init__(self, base: Barrier, brake: Braking) -> None:
        self.base = base
        self.brake = brake

    def qp_rows(self, nv: int, rate: float, h_max: float) -> Rows:
        base, m = self.base, self.brake
        h = base.compute_barrier()
        keep = np.flatnonzero(h < base.box_factor * m.h_cap)
        if not keep.size:
            return Rows(_EMPTY.reshape(0, nv), _EMPTY, _EMPTY)
        hk = h[keep]
        J = base.compute_jacobian(keep, nv)
        n = m.v_prev.shape[0]
        Jb = J.reshape(keep.size, n, 2)
        w = np.sqrt(np.einsum("rik,rik->ri", Jb, Jb))  # (k, n) block norms
        # the direction-aware term P_i (class docstring) where it is the smaller at u_b
        jv = np.einsum("rik,ik->ri", Jb, m.v_prev)  # J_i v_i, (k, n)
        p_const = (m.speed + m.r)[None, :] * np.maximum(w * m.r - jv, 0.0)
        use_p = p_const <= w * m.lin_at_brake[None, :]
        if not base.direction_aware:  # the plain form only (Barrier.direction_aware)
            use_p[:] = False
        coef = np.where(use_p, 0.0, w * m.gain)
        A = (Jb - coef[:, :, None] * m.v_prev[None]).reshape(keep.size, nv)
        const = np.where(use_p, p_const / (2.0 * m.a_brake * m.dt), w * m.const[None, :])
        b = -hk / m.dt + const.sum(axis=1)
        tight = base.slack(keep, 1.0 / m.dt)
        return Rows(A, b, hk, lambda i: f"braking {base.label(int(keep[i]))}", tight)
