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

Where a new barrier goes: a subclass here with ``compute_barrier``, ``compute_jacobian``
and ``label``; the filter method that needs it adds it to its list.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from .geometry import ConvexPolygon

__all__ = [
    "BalanceCone",
    "Barrier",
    "KeepIn",
    "ObstacleClearance",
    "PairClearance",
    "RowFamily",
    "Rows",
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
        keep = np.flatnonzero(h < self.box_factor * h_max)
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
        if points.shape[0] == 1:
            self.diff = points[0] - obstacles
        else:
            self.diff = (points[:, None, :] - obstacles[None, :, :]).reshape(-1, 2)
        self.dist = np.sqrt(np.einsum("ij,ij->i", self.diff, self.diff))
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
        self.dist = np.sqrt(np.einsum("ij,ij->i", self.diff, self.diff))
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
    starts = np.cumsum([0] + [r.count for r in blocks])
    tight = None
    if any(r.tight is not None for r in blocks):
        tight = np.concatenate(
            [r.tight if r.tight is not None else np.zeros(r.count) for r in blocks]
        )
        if not tight.any():
            tight = None

    def label(i: int) -> str:
        k = int(np.searchsorted(starts, i, side="right")) - 1
        return blocks[k].label(i - int(starts[k]))

    return Rows(
        np.concatenate([r.A for r in blocks]),
        np.concatenate([r.b for r in blocks]),
        np.concatenate([r.h for r in blocks]),
        label,
        tight,
    )
