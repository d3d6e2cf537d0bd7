"""Improved Artificial Potential Field: the force laws of Eq. 3.5-3.11 and 4.1-4.3.

Every component is returned separately so it can be logged and plotted (Fig. 3.1, 4.1).
Forces are velocity commands (Eq. 3.11: "This force provides the velocity command"), so
their unit is m/s; :func:`cap_speed` applies v_max.

Conventions: ``obstacles`` is an (m, 2) array of centres (environment obstacles, failed
robots, and -- during repositioning -- the other robots); distances are centre distances.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidInputError
from .geometry import ConvexPolygon, as_point, as_points, edge_slack, pair_distances
from .params import IAPFParams, MotionParams

__all__ = [
    "RobotForces",
    "StallDetector",
    "TemporaryTargetChoice",
    "TransportForces",
    "attractive_force",
    "candidate_targets",
    "cap_speed",
    "choose_temporary_target",
    "edge_repulsion",
    "involved_obstacles",
    "local_minimum_condition",
    "obstacle_repulsion",
    "perpendicular_direction",
    "reaching_target_condition",
    "robot_forces",
    "transport_forces",
]

FloatArray = NDArray[np.float64]

#: Distances below this are treated as this (avoids 1/0 at contact), m.
_MIN_DIST = 1e-6


def as_point_fast(value: ArrayLike, name: str) -> FloatArray:
    """:func:`~mrs_convex.geometry.as_point`, with a fast path (no copy, no conversion) for
    what the hot loops pass: a finite float64 (2,) array."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.shape == (2,)
        and math.isfinite(value[0])
        and math.isfinite(value[1])
    ):
        return value
    return as_point(value, name)


def as_points_fast(value: ArrayLike, name: str, *, allow_empty: bool = True) -> FloatArray:
    """:func:`~mrs_convex.geometry.as_points`, with a fast path for a finite float64
    (m, 2) array."""
    if (
        type(value) is np.ndarray
        and value.dtype == np.float64
        and value.ndim == 2
        and value.shape[1] == 2
        and (value.shape[0] > 0 or allow_empty)
        and np.isfinite(value).all()
    ):
        return value
    return as_points(value, name, allow_empty=allow_empty)


def _norm(v: FloatArray) -> float:
    """``float(np.linalg.norm(v))`` of a float vector: ``sqrt(v . v)``, numpy's own
    operations for a 1-D array (``x.dot(x)``, then the correctly rounded square root)
    without its dispatch overhead."""
    if v.ndim == 1 and v.dtype == np.float64:
        return math.sqrt(v.dot(v))
    return float(np.linalg.norm(v))


def cap_speed(force: ArrayLike, v_max: float) -> FloatArray:
    """Scale ``force`` (a velocity command) down to norm ``v_max`` if it is faster."""
    f = np.asarray(force, dtype=float)
    norm = _norm(f)
    return f * (v_max / norm) if norm > v_max else f.copy()


def attractive_force(q: ArrayLike, goal: ArrayLike, k_att: float) -> FloatArray:
    """Attractive force of the target, Eq. 3.6 (and Eq. 4.1 at the object's centroid).

    .. math:: F_{att} = k_{att} (q_d - q)
    """
    return k_att * (np.asarray(goal, dtype=float) - np.asarray(q, dtype=float))


def _goal_terms(q: FloatArray, goal: FloatArray, n: float) -> tuple[float, FloatArray, float]:
    """rho_att, unit(q_d - q) and rho_att^(n-1) (0 at the goal)."""
    diff = goal - q
    rho_att = _norm(diff)
    if rho_att <= _MIN_DIST:
        return rho_att, np.zeros(2), 0.0
    return rho_att, diff / rho_att, rho_att ** (n - 1.0)


def obstacle_repulsion(
    q: ArrayLike, goal: ArrayLike, obstacles: ArrayLike, params: IAPFParams
) -> tuple[FloatArray, FloatArray]:
    """Obstacle repulsion of Eq. 3.9 (identical to Eq. 4.2), per obstacle.

    .. math::
        F_{rep.o1} = k_{rep.o} (1/\\rho - 1/\\rho_o) \\frac{\\rho_{att}^n}{\\rho^2}
                     \\frac{q - q_{obs}}{\\rho}, \\qquad
        F_{rep.o2} = \\frac{n}{2} k_{rep.o} (1/\\rho - 1/\\rho_o)^2 \\rho_{att}^{n-1}
                     \\frac{q_d - q}{\\rho_{att}}

    for :math:`\\rho = \\|q - q_{obs}\\| \\le \\rho_o` (Eq. 3.8), zero beyond.

    Parameters
    ----------
    q, goal
        Robot position and its (possibly temporary) target, m.
    obstacles
        (m, 2) obstacle centres, m.
    params
        ``k_rep_o``, ``rho_o`` and ``n`` are used.

    Returns
    -------
    rep_o1, rep_o2
        (m, 2) each: the component pushing away from each obstacle, and the component
        guiding toward the target. Rows of obstacles out of range are zero.
    """
    q = np.asarray(q, dtype=float)
    goal = np.asarray(goal, dtype=float)
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 2)
    o1, o2 = _repulsion(q[None, :], (goal - q)[None, :], obs, params)
    return o1[0], o2[0]


def _repulsion(
    Q: FloatArray, to_goal: FloatArray, obs: FloatArray, params: IAPFParams
) -> tuple[FloatArray, FloatArray]:
    """Eq. 3.9 / 4.2 for n robots x m obstacles at once: (n, m, 2) each
    (:func:`_repulsion_rho` without the distance)."""
    o1, o2, _ = _repulsion_rho(Q, to_goal, obs, params)
    return o1, o2


def _repulsion_rho(
    Q: FloatArray, to_goal: FloatArray, obs: FloatArray, params: IAPFParams
) -> tuple[FloatArray, FloatArray, float]:
    """Eq. 3.9 / 4.2 for n robots x m obstacles at once: (n, m, 2) each, and the smallest
    centre distance (clipped at ``_MIN_DIST``; ``inf`` without pairs), m.

    ``to_goal`` (n, 2) is q_d - q of each robot. Every robot-obstacle pair is evaluated
    in one pass of array operations and the pairs out of range (rho > rho_o) are zeroed,
    so there is no Python loop over obstacles or robots. The floating-point operations
    are those of the one-robot formula in the same order (rho_att by a dot product, its
    powers by ``float ** float``), so the values are identical to a per-robot loop.
    """
    n, m = Q.shape[0], obs.shape[0]
    if m == 0 or n == 0:
        z = np.zeros((n, m, 2))
        return z, z.copy(), math.inf
    # delta = Q[:, None, :] - obs[None, :, :] and np.linalg.norm(delta, axis=-1): the same
    # two-term sums, shared with the step's clearance monitor and filter rows
    delta, dist = pair_distances(Q, obs)
    rho = np.maximum(dist, _MIN_DIST)
    rho_min = float(rho.min())
    if rho_min > params.rho_o:  # = not (rho <= rho_o).any(): every pair out of range
        z = np.zeros((n, m, 2))
        return z, z.copy(), rho_min
    inside = rho <= params.rho_o
    # rho_att, unit(q_d - q), rho_att^n and rho_att^(n-1) per robot (_goal_terms)
    rho_att = np.sqrt(np.vecdot(to_goal, to_goal))  # = np.linalg.norm of each row
    ra = rho_att.tolist()
    pw = params.n
    rho_att_n = np.array([r**pw for r in ra])
    if min(ra) > _MIN_DIST:
        u_goal = to_goal / rho_att[:, None]
        rho_att_n1 = np.array([r ** (pw - 1.0) for r in ra])
    else:  # a robot at its target: no direction, Eq. 3.9's second term vanishes
        far = rho_att > _MIN_DIST
        u_goal = np.where(far[:, None], to_goal / np.where(far, rho_att, 1.0)[:, None], 0.0)
        rho_att_n1 = np.array([r ** (pw - 1.0) if r > _MIN_DIST else 0.0 for r in ra])
    # out of range (rho > rho_o): gap := 0 zeroes both components of the pair
    gap = np.where(inside, 1.0 / rho - 1.0 / params.rho_o, 0.0)
    o1 = (params.k_rep_o * gap * rho_att_n[:, None] / rho**2)[..., None] * delta / rho[..., None]
    c2 = 0.5 * params.n * params.k_rep_o * gap**2 * rho_att_n1[:, None]
    o2 = c2[..., None] * u_goal[:, None, :]
    return o1, o2, rho_min


def edge_repulsion(
    q: ArrayLike,
    goal: ArrayLike,
    polygon: ConvexPolygon,
    params: IAPFParams,
    centroid: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Object-edge repulsion of Eq. 3.10 (nearest edge only).

    .. math::
        F_{rep.e1} = k_{rep.e} (1/\\rho_e' - 1/\\rho_e) \\frac{\\rho_{att}^n}{\\rho_e'^2}
                     \\frac{c_o - q}{\\|c_o - q\\|}, \\qquad
        F_{rep.e2} = \\frac{n}{2} k_{rep.e} (1/\\rho_e' - 1/\\rho_e)^2 \\rho_{att}^{n-1}
                     \\frac{q_d - q}{\\rho_{att}}

    with :math:`\\rho_e'` the distance to the closest edge (Eq. 2.3), active for
    :math:`\\rho_e' \\le \\rho_e`. As the thesis writes it, e1 points toward the object's
    centroid c_o, not along the edge normal.

    Parameters
    ----------
    q, goal
        Robot position and its (possibly temporary) target, m.
    polygon
        The object (in the same frame as ``q``).
    params
        ``k_rep_e``, ``rho_e`` and ``n`` are used.
    centroid
        c_o; defaults to ``polygon.centroid``.

    Returns
    -------
    rep_e1, rep_e2
        (2,) each; zero when the robot is farther than ``rho_e`` from every edge.
    """
    q = np.asarray(q, dtype=float)
    goal = np.asarray(goal, dtype=float)
    # = polygon.boundary_distance(q) (same arithmetic, without re-validating q)
    rho = float(edge_slack(q, polygon).min())
    if rho > params.rho_e:
        return np.zeros(2), np.zeros(2)
    rho = max(rho, _MIN_DIST)  # on or beyond the boundary: the strongest push
    c_o = polygon.centroid if centroid is None else np.asarray(centroid, dtype=float)
    to_c = c_o - q
    dist_c = _norm(to_c)
    u_c = to_c / dist_c if dist_c > _MIN_DIST else np.zeros(2)
    rho_att, u_goal, rho_att_n1 = _goal_terms(q, goal, params.n)
    gap = 1.0 / rho - 1.0 / params.rho_e
    e1 = params.k_rep_e * gap * rho_att**params.n / rho**2 * u_c
    e2 = 0.5 * params.n * params.k_rep_e * gap**2 * rho_att_n1 * u_goal
    return e1, e2


@dataclass(frozen=True)
class RobotForces:
    """All IAPF components on one robot (Eq. 3.6, 3.9, 3.10, 3.11), m/s.

    Attributes
    ----------
    att
        Attractive force (2,), Eq. 3.6.
    rep_o1, rep_o2
        (m, 2) obstacle components, one row per obstacle (zero out of range), Eq. 3.9.
    rep_e1, rep_e2
        (2,) nearest-edge components, Eq. 3.10.
    total
        Resultant (2,), Eq. 3.11, before the speed cap.
    command
        ``total`` capped at v_max: the velocity command.
    """

    att: FloatArray
    rep_o1: FloatArray
    rep_o2: FloatArray
    rep_e1: FloatArray
    rep_e2: FloatArray
    total: FloatArray
    command: FloatArray

    @property
    def rep_o(self) -> FloatArray:
        """Sum of all obstacle repulsion (2,)."""
        return self.rep_o1.sum(axis=0) + self.rep_o2.sum(axis=0)

    @property
    def rep_e(self) -> FloatArray:
        """Edge repulsion (2,)."""
        return self.rep_e1 + self.rep_e2

    @property
    def magnitude(self) -> float:
        """|F|, the resultant force magnitude plotted in Fig. 3.9-3.10, 5.2-5.3."""
        return float(np.linalg.norm(self.total))


def robot_forces(
    q: ArrayLike,
    goal: ArrayLike,
    polygon: ConvexPolygon,
    obstacles: ArrayLike,
    params: IAPFParams,
    centroid: ArrayLike | None = None,
) -> RobotForces:
    """Resultant IAPF force on one repositioning robot, Eq. 3.11.

    .. math:: F = F_{att} + \\sum_o (F_{rep.o1} + F_{rep.o2}) + F_{rep.e1} + F_{rep.e2}

    Parameters
    ----------
    q
        Robot position (2,), m.
    goal
        Its target -- the real one or a temporary one (Sec. 3.4) -- (2,), m.
    polygon
        The object, in the same frame.
    obstacles
        (m, 2) centres of everything the robot must avoid, m.
    params
        Table 3.1 by default.
    centroid
        c_o; defaults to ``polygon.centroid``.
    """
    q = as_point_fast(q, "robot position")
    goal = as_point_fast(goal, "target")
    obs = as_points_fast(obstacles, "obstacles")
    c_o = polygon.centroid if centroid is None else np.asarray(centroid, dtype=float)
    att, o1, o2, _, _, e1, e2, total = _robot_forces(q, goal, polygon, obs, params, c_o)
    return RobotForces(att, o1, o2, e1, e2, total, cap_speed(total, params.v_max))


def _robot_forces(
    q: FloatArray,
    goal: FloatArray,
    polygon: ConvexPolygon,
    obs: FloatArray,
    params: IAPFParams,
    c_o: FloatArray,
) -> tuple[
    FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray
]:
    """Unchecked core of :func:`robot_forces` (finite float64 (2,) ``q``, ``goal``, ``c_o``
    and (m, 2) ``obs``), the repositioning step's hot path.

    Returns ``att, rep_o1, rep_o2, sum rep_o1, sum rep_o2, rep_e1, rep_e2, total``
    (Eq. 3.6, 3.9, 3.10, 3.11). Eq. 3.9 is :func:`_repulsion_rho` for one robot written
    with (m,) arrays and plain floats for the robot's own terms: the same floating-point
    operations in the same order (``tests/test_iapf.py`` checks it bit for bit), fewer
    numpy calls.
    """
    to_goal = goal - q
    att = params.k_att * to_goal  # = attractive_force(q, goal, k_att), Eq. 3.6
    m = obs.shape[0]
    if m:
        delta, dist = pair_distances(q, obs)  # q - obs and its row norms
        rho = np.maximum(dist, _MIN_DIST)
    if m == 0 or float(rho.min()) > params.rho_o:  # no obstacle in range: Eq. 3.9 is zero
        o1 = np.zeros((m, 2))
        o2 = np.zeros((m, 2))
    else:
        pw = params.n
        rho_att = math.sqrt(to_goal.dot(to_goal))  # = np.sqrt(np.vecdot(...)) of one row
        rho_att_n = rho_att**pw
        if rho_att > _MIN_DIST:
            u_goal = to_goal / rho_att
            rho_att_n1 = rho_att ** (pw - 1.0)
        else:  # at its target: no direction, Eq. 3.9's second term vanishes
            u_goal = np.zeros(2)
            rho_att_n1 = 0.0
        gap = np.where(rho <= params.rho_o, 1.0 / rho - 1.0 / params.rho_o, 0.0)
        o1 = (params.k_rep_o * gap * rho_att_n / rho**2)[:, None] * delta / rho[:, None]
        o2 = (0.5 * params.n * params.k_rep_o * gap**2 * rho_att_n1)[:, None] * u_goal
    e1, e2 = edge_repulsion(q, goal, polygon, params, c_o)
    s1 = o1.sum(axis=0)
    s2 = o2.sum(axis=0)
    total = att + s1 + s2 + e1 + e2
    return att, o1, o2, s1, s2, e1, e2, total


@dataclass(frozen=True)
class TransportForces:
    """All IAPF components on the MRS as one rigid body (Eq. 4.1-4.3), m/s.

    Attributes
    ----------
    att
        Attraction at the object's centroid (2,), Eq. 4.1.
    rep_o1, rep_o2
        (n, m, 2): component of obstacle j on robot i, Eq. 4.2.
    rep
        (n, 2) total repulsion on each robot.
    total
        Resultant at the centroid (2,), Eq. 4.3, before the speed cap.
    command
        The common velocity of all robots: ``total`` capped at v_max.
    """

    att: FloatArray
    rep_o1: FloatArray
    rep_o2: FloatArray
    rep: FloatArray
    total: FloatArray
    command: FloatArray
    #: Smallest robot-obstacle centre distance (clipped at 1e-6 m), m; ``None`` when the
    #: pairs were not evaluated (all proved out of range).
    nearest: float | None = None

    @property
    def magnitude(self) -> float:
        """|F_object|, plotted in Fig. 4.3 and 5.4."""
        return float(np.linalg.norm(self.total))


def transport_forces(
    centroid: ArrayLike,
    goal: ArrayLike,
    robots: ArrayLike,
    obstacles: ArrayLike,
    params: IAPFParams,
) -> TransportForces:
    """Resultant force on the MRS carrying the object as one rigid body, Eq. 4.1-4.3.

    .. math:: F_{object} = k_{att} (c_d - c_o) + \\sum_i F_{rep,h_i}(q_{h_i})

    Each robot's own target (for rho_att in Eq. 4.2) is its spot in the formation at the
    goal, ``q_i + (c_d - c_o)``: the MRS translates rigidly.

    Parameters
    ----------
    centroid
        Current object centroid c_o (2,), m.
    goal
        Target of the centroid c_d (the real goal or a temporary one, Sec. 4.2), m.
    robots
        (n, 2) positions of the healthy robots, m.
    obstacles
        (m, 2) environment obstacles and failed robots, m.
    params
        Table 4.1 by default (:meth:`IAPFParams.transport`).
    """
    c = as_point_fast(centroid, "centroid")
    c_d = as_point_fast(goal, "goal")
    q = as_points_fast(robots, "robots")
    obs = as_points_fast(obstacles, "obstacles")
    return _transport_forces(c, c_d, q, obs, params)


def _transport_forces(
    c: FloatArray,
    c_d: FloatArray,
    q: FloatArray,
    obs: FloatArray,
    params: IAPFParams,
    *,
    out_of_range: bool = False,
) -> TransportForces:
    """Unchecked core of :func:`transport_forces` (finite float arrays of the right shapes).

    ``out_of_range=True`` is the caller's proof that every robot is farther than rho_o
    from every obstacle (``RigidBodyController`` bounds the distances of a rigid
    translation): Eq. 4.2 is then zero for every pair, and the pairs are not evaluated.
    The result is the one the full evaluation gives (its zero rows, ``att + 0``).
    """
    shift = c_d - c
    att = params.k_att * shift  # = attractive_force(c, c_d, k_att), Eq. 4.1
    if out_of_range:
        n, m = q.shape[0], obs.shape[0]
        o1, o2 = np.zeros((n, m, 2)), np.zeros((n, m, 2))
        rep = np.zeros((n, 2))
        total = att + 0.0  # = att + rep.sum(axis=0)
        return TransportForces(att, o1, o2, rep, total, cap_speed(total, params.v_max))
    # each robot's target is q_i + shift (computed as such: (q_i + shift) - q_i)
    o1, o2, rho_min = _repulsion_rho(q, (q + shift) - q, obs, params)
    rep = o1.sum(axis=1) + o2.sum(axis=1)
    total = att + rep.sum(axis=0)
    return TransportForces(att, o1, o2, rep, total, cap_speed(total, params.v_max), nearest=rho_min)


# ---------------------------------------------------------------------------------------
# Sec. 3.4 / 3.6: local minima and temporary targets
# ---------------------------------------------------------------------------------------


def local_minimum_condition(
    force: ArrayLike,
    q: ArrayLike,
    goal: ArrayLike,
    motion: MotionParams,
    *,
    tol: float | None = None,
) -> bool:
    """The "local minimum condition" of Sec. 3.6 (first form).

    A robot is trapped when it has not reached its target but the resultant force on it
    (Eq. 3.11) is close to zero:

    .. math:: \\|F(q)\\| < \\text{force\\_tol} \\quad\\text{and}\\quad \\|q_d - q\\| > \\text{tol}

    The thesis gives no numbers; ``motion.force_tol`` (m/s, the force is a velocity
    command) is the threshold on the force, and ``tol`` (default ``motion.goal_tol``) the
    distance below which the robot counts as arrived. Near a target free of repulsion the
    force is ``k_att * |q_d - q|``, so ``force_tol / k_att`` should stay below ``tol``
    (with Table 3.1, 0.05 / 6 = 0.0083 m < goal_tol = 0.01 m): an arriving robot is never
    mistaken for a trapped one.

    Parameters
    ----------
    force
        Resultant force F (2,), before the speed cap, m/s.
    q, goal
        Robot position and the target it is heading to, m.
    motion
        ``force_tol`` and ``goal_tol`` are used.
    tol
        Arrival distance, m; defaults to ``motion.goal_tol`` (use ``motion.temp_tol``
        while heading to a temporary target).
    """
    if not _norm(np.asarray(force, dtype=float)) < motion.force_tol:
        return False  # the usual case: the distance is not needed
    dist = _norm(np.asarray(goal, dtype=float) - np.asarray(q, dtype=float))
    arrive = motion.goal_tol if tol is None else float(tol)
    return bool(dist > arrive)


def reaching_target_condition(q: ArrayLike, goal: ArrayLike, tol: float) -> bool:
    """The "reaching temporary target" / "reaching final target" conditions of Sec. 3.6.

    True when the robot is closer than ``tol`` to the goal: ``motion.temp_tol`` for a
    temporary target (the robot has escaped the local minimum, the temporary target
    disappears and the real one is restored), ``motion.goal_tol`` for the final target
    (the robot has finished repositioning; the next robot in the queue starts).
    """
    d = _norm(np.asarray(goal, dtype=float) - np.asarray(q, dtype=float))
    return d <= tol


class StallDetector:
    """The local-minimum condition, second form (``MotionParams.stall_time/stall_dist``).

    Explicit Euler on a stiff repulsive field can settle into a limit cycle around a
    local minimum instead of driving the force to zero (measured: with ``dt = 0.02`` s a
    robot trapped as in Fig. 3.2 jumps back and forth by ``v_max * dt = 0.2`` m forever,
    its force never below 10 m/s). The robot then makes no progress. This detector
    reports a stall when, over the last ``stall_time`` seconds, the robot got no closer to
    its goal than it had been before by at least ``stall_dist``:

    .. math:: \\min_{window} \\|q_d - q\\| > \\min_{before} \\|q_d - q\\| - \\text{stall\\_dist}

    A robot standing still stalls too. A free robot never does before arriving: near a
    target its speed ``k_att * d`` exceeds ``stall_dist / stall_time`` unless
    ``d < stall_dist / (k_att * stall_time)`` (0.0028 m with the defaults, below
    ``goal_tol``). The window needs ``stall_time`` of samples; call :meth:`reset` whenever
    the goal changes.

    Parameters
    ----------
    motion
        ``dt``, ``stall_time`` and ``stall_dist`` are used.
    """

    def __init__(self, motion: MotionParams) -> None:
        self._window = max(1, round(motion.stall_time / motion.dt))
        self._dist = motion.stall_dist
        self._hist: deque[float] = deque()
        self._best_before = math.inf
        # (sample number, distance) with increasing distances: the window's minimum is
        # the first entry (a sliding-window minimum, O(1) a step instead of O(window))
        self._mins: deque[tuple[int, float]] = deque()
        self._k = 0

    def reset(self) -> None:
        """Forget the history (call when the goal changes)."""
        self._hist.clear()
        self._mins.clear()
        self._best_before = math.inf

    def update(self, q: ArrayLike, goal: ArrayLike) -> bool:
        """Record position ``q`` heading to ``goal``; True if the robot stalled."""
        d = _norm(np.asarray(goal, dtype=float) - np.asarray(q, dtype=float))
        k = self._k
        self._k = k + 1
        hist, mins = self._hist, self._mins
        hist.append(d)
        while mins and mins[-1][1] >= d:
            mins.pop()
        mins.append((k, d))
        if len(hist) <= self._window:
            return False
        self._best_before = min(self._best_before, hist.popleft())
        while mins[0][0] <= k - self._window:  # samples that left the window
            mins.popleft()
        return bool(mins[0][1] > self._best_before - self._dist)  # min over the window


def involved_obstacles(q: ArrayLike, obstacles: ArrayLike, rho_o: float) -> NDArray[np.intp]:
    """Step 1 of Sec. 3.4: the obstacles whose repulsive range contains the robot.

    Returns the indices j with :math:`\\|q - q_{obs,j}\\| \\le \\rho_o` (Eq. 3.8), sorted
    by distance (nearest first).
    """
    p = as_point(q, "robot position")
    obs = as_points(obstacles, "obstacles")
    if obs.shape[0] == 0:
        return np.zeros(0, dtype=np.intp)
    d = np.linalg.norm(obs - p, axis=1)
    idx = np.flatnonzero(d <= rho_o)
    return idx[np.argsort(d[idx], kind="stable")].astype(np.intp)


def perpendicular_direction(q: ArrayLike, goal: ArrayLike) -> NDArray[np.float64]:
    """The unit vector u of Eq. 3.13, perpendicular to the robot-to-target direction.

    .. math:: \\hat u = \\frac{\\overrightarrow{Q_h Q_d}}{\\|\\overrightarrow{Q_h Q_d}\\|}
              \\begin{bmatrix} 0 & 1 \\\\ -1 & 0 \\end{bmatrix}

    (a row vector times the matrix: ``(dx, dy) -> (-dy, dx)``, the direction turned
    90 degrees counter-clockwise).

    Raises
    ------
    InvalidInputError
        If the robot is at its target (the direction is undefined).
    """
    d = as_point(goal, "target") - as_point(q, "robot position")
    norm = float(np.linalg.norm(d))
    if norm <= _MIN_DIST:
        raise InvalidInputError(
            f"the direction to the target is undefined: the robot is at its target {d.tolist()}"
        )
    return (d / norm) @ np.array([[0.0, 1.0], [-1.0, 0.0]])


def candidate_targets(
    q: ArrayLike, goal: ArrayLike, obstacle: ArrayLike, rho_o: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Step 2 of Sec. 3.4: candidate temporary targets P1, P2 of one obstacle (Eq. 3.12).

    .. math:: P_1 = Q_o + \\rho_o \\hat u, \\qquad P_2 = Q_o - \\rho_o \\hat u

    the two ends of the diameter of the obstacle's repulsive range perpendicular to the
    line from the robot to its target (``u`` from :func:`perpendicular_direction`).
    """
    u = perpendicular_direction(q, goal)
    c = as_point(obstacle, "obstacle position")
    return c + rho_o * u, c - rho_o * u


#: Level of a chosen temporary target: the thesis rule, or the documented relaxation.
TargetLevel = Literal["thesis", "relaxed"]


@dataclass(frozen=True)
class TemporaryTargetChoice:
    """Outcome of the four steps of Sec. 3.4 (and the relaxation used when they fail).

    Attributes
    ----------
    target
        The chosen temporary target (2,), or ``None`` if no candidate is usable.
    level
        ``"thesis"``: Step 3 as written (inside the object, outside every repulsive
        range); ``"relaxed"``: no thesis-feasible candidate existed, the target is inside
        the object and outside every collision range ``rho_c``; ``None``: nothing usable.
    involved
        Indices of the involved obstacles (Step 1), nearest first.
    candidates
        (2k, 2) P1, P2 of each involved obstacle, in the order of ``involved``.
    source
        (2k,) index of the obstacle each candidate comes from.
    feasible
        (2k,) Step 3 (thesis) feasibility of each candidate.
    relaxed
        (2k,) relaxed feasibility (inside the object, clear of every ``rho_c``).
    chosen
        Index of the chosen candidate in ``candidates``, or ``None``.
    reason
        Why nothing was chosen, or ``None``.
    """

    target: NDArray[np.float64] | None
    level: TargetLevel | None
    involved: NDArray[np.intp]
    candidates: NDArray[np.float64]
    source: NDArray[np.intp]
    feasible: NDArray[np.bool_]
    relaxed: NDArray[np.bool_]
    chosen: int | None
    reason: str | None

    def to_dict(self, labels: list[str] | tuple[str, ...] | None = None) -> dict[str, Any]:
        """JSON-able form; ``labels`` name the obstacles (indices otherwise)."""

        def name(j: int) -> str | int:
            return labels[j] if labels is not None else int(j)

        return {
            "target": None if self.target is None else self.target.tolist(),
            "level": self.level,
            "involved": [name(int(j)) for j in self.involved],
            "candidates": self.candidates.tolist(),
            "source": [name(int(j)) for j in self.source],
            "feasible": [bool(b) for b in self.feasible],
            "relaxed": [bool(b) for b in self.relaxed],
            "chosen": self.chosen,
            "reason": self.reason,
        }


def choose_temporary_target(
    q: ArrayLike,
    goal: ArrayLike,
    polygon: ConvexPolygon,
    obstacles: ArrayLike,
    params: IAPFParams,
    *,
    centroid: ArrayLike | None = None,
    tol: float = 1e-9,
    exclude: ArrayLike | None = None,
    exclude_radius: float = 0.0,
) -> TemporaryTargetChoice:
    """The four steps of Sec. 3.4 that pick a temporary target to escape a local minimum.

    1. *Involved obstacles*: every obstacle with the robot in its repulsive range
       (:func:`involved_obstacles`).
    2. *Candidates*: P1, P2 of each involved obstacle (Eq. 3.12-3.13,
       :func:`candidate_targets`).
    3. *Feasible candidates*: inside the object (Eq. 2.8) and outside the repulsive range
       of every obstacle, ``|P - q_obs| >= rho_o`` (a candidate lies exactly on the range
       of its own obstacle, so the comparison allows ``tol``).
    4. *Best*: the feasible candidate closest to the object's centroid c_o.

    The thesis does not say what happens when Step 3 leaves nothing (likely when several
    obstacles, failed robots and waiting robots crowd the object). Then the rule is
    relaxed to "inside the object and outside every *collision* range" (``|P - q_obs| >
    rho_c``), again choosing the candidate closest to c_o (``level == "relaxed"``). If even
    that leaves nothing, or no obstacle is involved, ``target`` is ``None`` and ``reason``
    says why; the caller reports the failure.

    Parameters
    ----------
    q
        The trapped robot's position (2,), m.
    goal
        Its real target (defines u, Eq. 3.13), m.
    polygon
        The object.
    obstacles
        (m, 2) centres of everything the robot avoids, m.
    params
        ``rho_o`` and ``rho_c`` are used.
    centroid
        c_o; defaults to ``polygon.centroid``.
    tol
        Slack of the range comparisons, m.
    exclude, exclude_radius
        (e, 2) points (e.g. temporary targets this robot already used) whose
        ``exclude_radius``-neighbourhood no candidate may take (beyond the thesis: a
        robot trapped again after an escape does not head back to the same point).
    """
    p = as_point(q, "robot position")
    g = as_point(goal, "target")
    obs = as_points(obstacles, "obstacles")
    c_o = polygon.centroid if centroid is None else as_point(centroid, "centroid")
    involved = involved_obstacles(p, obs, params.rho_o)
    empty_b = np.zeros(0, dtype=bool)
    if involved.size == 0:
        return TemporaryTargetChoice(
            None,
            None,
            involved,
            np.zeros((0, 2)),
            np.zeros(0, dtype=np.intp),
            empty_b,
            empty_b,
            None,
            f"no obstacle within rho_o = {params.rho_o} m of the robot: the local minimum "
            "is not caused by an obstacle, Sec. 3.4 has no candidate",
        )
    if float(np.linalg.norm(g - p)) <= _MIN_DIST:
        raise InvalidInputError("choose_temporary_target: the robot is already at its target")
    # Eq. 3.12 for every involved obstacle at once (u of Eq. 3.13 is the same for all):
    # rows 2k, 2k + 1 are P1, P2 of obstacle involved[k], as candidate_targets gives them
    u = perpendicular_direction(p, g)
    cands = np.empty((2 * involved.size, 2))
    cands[0::2] = obs[involved] + params.rho_o * u
    cands[1::2] = obs[involved] - params.rho_o * u
    source = np.repeat(involved, 2).astype(np.intp)
    inside = np.asarray(polygon.contains(cands), dtype=bool)
    dmin = np.min(np.linalg.norm(cands[:, None, :] - obs[None, :, :], axis=-1), axis=1)
    feasible = inside & (dmin >= params.rho_o - tol)
    relaxed = inside & (dmin > params.rho_c + tol)
    if exclude is not None:
        ex = as_points(exclude, "exclude")
        if ex.shape[0]:
            dex = np.min(np.linalg.norm(cands[:, None, :] - ex[None, :, :], axis=-1), axis=1)
            fresh = dex > exclude_radius
            feasible &= fresh
            relaxed &= fresh
    to_c = np.linalg.norm(cands - c_o, axis=1)
    for level, mask in (("thesis", feasible), ("relaxed", relaxed)):
        if np.any(mask):
            chosen = int(np.flatnonzero(mask)[np.argmin(to_c[mask])])
            return TemporaryTargetChoice(
                cands[chosen].copy(),
                level,  # type: ignore[arg-type]
                involved,
                cands,
                source,
                feasible,
                relaxed,
                chosen,
                None,
            )
    n_in = int(np.count_nonzero(inside))
    return TemporaryTargetChoice(
        None,
        None,
        involved,
        cands,
        source,
        feasible,
        relaxed,
        None,
        f"no feasible temporary target: of {cands.shape[0]} candidates, {n_in} lie inside the "
        f"object and none of those is clear of every collision range rho_c = {params.rho_c} m",
    )
