"""Improved Artificial Potential Field: the force laws of Eq. 3.5-3.11 and 4.1-4.3.

Every component is returned separately so it can be logged and plotted (Fig. 3.1, 4.1).
Forces are velocity commands (Eq. 3.11: "This force provides the velocity command"), so
their unit is m/s; :func:`cap_speed` applies v_max.

Conventions: ``obstacles`` is an (m, 2) array of centres (environment obstacles, failed
robots, and -- during repositioning -- the other robots); distances are centre distances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .geometry import ConvexPolygon, as_point, as_points
from .params import IAPFParams

__all__ = [
    "RobotForces",
    "TransportForces",
    "attractive_force",
    "cap_speed",
    "edge_repulsion",
    "obstacle_repulsion",
    "robot_forces",
    "transport_forces",
]

FloatArray = NDArray[np.float64]

#: Distances below this are treated as this (avoids 1/0 at contact), m.
_MIN_DIST = 1e-6


def cap_speed(force: ArrayLike, v_max: float) -> FloatArray:
    """Scale ``force`` (a velocity command) down to norm ``v_max`` if it is faster."""
    f = np.asarray(force, dtype=float)
    norm = float(np.linalg.norm(f))
    return f * (v_max / norm) if norm > v_max else f.copy()


def attractive_force(q: ArrayLike, goal: ArrayLike, k_att: float) -> FloatArray:
    """Attractive force of the target, Eq. 3.6 (and Eq. 4.1 at the object's centroid).

    .. math:: F_{att} = k_{att} (q_d - q)
    """
    return k_att * (np.asarray(goal, dtype=float) - np.asarray(q, dtype=float))


def _goal_terms(q: FloatArray, goal: FloatArray, n: float) -> tuple[float, FloatArray, float]:
    """rho_att, unit(q_d - q) and rho_att^(n-1) (0 at the goal)."""
    diff = goal - q
    rho_att = float(np.linalg.norm(diff))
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
    o1 = np.zeros_like(obs)
    o2 = np.zeros_like(obs)
    if obs.shape[0] == 0:
        return o1, o2
    delta = q - obs
    rho = np.maximum(np.linalg.norm(delta, axis=1), _MIN_DIST)
    inside = rho <= params.rho_o
    if not np.any(inside):
        return o1, o2
    rho_att, u_goal, rho_att_n1 = _goal_terms(q, goal, params.n)
    gap = 1.0 / rho[inside] - 1.0 / params.rho_o
    rho_att_n = rho_att**params.n
    o1[inside] = (
        (params.k_rep_o * gap * rho_att_n / rho[inside] ** 2)[:, None]
        * delta[inside]
        / rho[inside][:, None]
    )
    o2[inside] = (0.5 * params.n * params.k_rep_o * gap**2 * rho_att_n1)[:, None] * u_goal
    return o1, o2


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
    rho = float(polygon.boundary_distance(q))
    if rho > params.rho_e:
        return np.zeros(2), np.zeros(2)
    rho = max(rho, _MIN_DIST)  # on or beyond the boundary: the strongest push
    c_o = polygon.centroid if centroid is None else np.asarray(centroid, dtype=float)
    to_c = c_o - q
    dist_c = float(np.linalg.norm(to_c))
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
    q = as_point(q, "robot position")
    goal = as_point(goal, "target")
    obs = as_points(obstacles, "obstacles")
    att = attractive_force(q, goal, params.k_att)
    o1, o2 = obstacle_repulsion(q, goal, obs, params)
    e1, e2 = edge_repulsion(q, goal, polygon, params, centroid)
    total = att + o1.sum(axis=0) + o2.sum(axis=0) + e1 + e2
    return RobotForces(att, o1, o2, e1, e2, total, cap_speed(total, params.v_max))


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
    c = as_point(centroid, "centroid")
    c_d = as_point(goal, "goal")
    q = as_points(robots, "robots")
    obs = as_points(obstacles, "obstacles")
    shift = c_d - c
    att = attractive_force(c, c_d, params.k_att)
    n, m = q.shape[0], obs.shape[0]
    o1 = np.zeros((n, m, 2))
    o2 = np.zeros((n, m, 2))
    for i in range(n):
        o1[i], o2[i] = obstacle_repulsion(q[i], q[i] + shift, obs, params)
    rep = o1.sum(axis=1) + o2.sum(axis=1)
    total = att + rep.sum(axis=0)
    return TransportForces(att, o1, o2, rep, total, cap_speed(total, params.v_max))
