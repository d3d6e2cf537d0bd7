"""Reassignment of the healthy robots to the spots of the new formation (thesis Sec. 3.2).

The cost of sending healthy robot ``h_i`` to spot ``P_{h_i'}`` is the Euclidean distance
between them (Eq. 3.3); the cost matrix C (Eq. 3.4) has one row per robot and one column
per spot, and the assignment minimising the total travelled distance is found by the
Hungarian method. The thesis lists its four steps (row reduction, column reduction,
covering the zeros with the fewest lines, modifying the matrix by the smallest uncovered
element and repeating); :func:`scipy.optimize.linear_sum_assignment` solves the same
linear assignment problem exactly (a shortest-augmenting-path variant of the Hungarian
method), so its answer is the thesis's optimal assignment -- with ties broken possibly
differently.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import linear_sum_assignment

from .exceptions import InvalidInputError
from .geometry import as_points

__all__ = ["Assignment", "assign_targets", "cost_matrix"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def cost_matrix(current: ArrayLike, spots: ArrayLike) -> FloatArray:
    """Distance cost matrix C of Eq. 3.3-3.4.

    .. math:: c_{h_i h_{i'}} = \\| \\overrightarrow{Q_{h_i} P_{h_{i'}}} \\|

    Parameters
    ----------
    current
        (n, 2) current positions of the healthy robots (rows of C), m.
    spots
        (k, 2) positions of the new formation (columns of C), m.

    Returns
    -------
    ndarray
        (n, k) matrix of Euclidean distances, m.
    """
    q = as_points(current, "current", allow_empty=False)
    p = as_points(spots, "spots", allow_empty=False)
    return np.linalg.norm(q[:, None, :] - p[None, :, :], axis=-1)


@dataclass(frozen=True)
class Assignment:
    """Result of the Hungarian reassignment (Sec. 3.2).

    Attributes
    ----------
    targets
        (n, 2): row i is the spot assigned to the robot in row i of ``current``, m.
    spot_of
        (n,) int: index (row of ``spots``) of the spot assigned to robot row i.
    cost
        (n, n) cost matrix C of Eq. 3.4, m.
    total
        Total travelled distance of the assignment, sum of the chosen entries of C, m.
    """

    targets: FloatArray
    spot_of: NDArray[np.intp]
    cost: FloatArray
    total: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form."""
        return {
            "targets": self.targets.tolist(),
            "spot_of": [int(j) for j in self.spot_of],
            "cost": self.cost.tolist(),
            "total": float(self.total),
        }


def assign_targets(current: ArrayLike, spots: ArrayLike) -> Assignment:
    """Assign each healthy robot a unique spot minimising the total distance (Eq. 3.3-3.4).

    Parameters
    ----------
    current
        (n, 2) current positions of the healthy robots, m.
    spots
        (n, 2) spots of the new optimal formation (Eq. 3.2), m. There must be exactly
        one spot per robot.

    Returns
    -------
    Assignment
        ``targets[i]`` is robot row i's new spot; ``total`` the minimal total distance.

    Raises
    ------
    InvalidInputError
        If the arrays are malformed, or the numbers of robots and spots differ.

    Examples
    --------
    >>> a = assign_targets([[0, 0], [1, 0]], [[1.1, 0], [0.1, 0]])
    >>> a.spot_of.tolist(), round(a.total, 6)
    ([1, 0], 0.2)
    """
    q = as_points(current, "current", allow_empty=False)
    p = as_points(spots, "spots", allow_empty=False)
    if q.shape[0] != p.shape[0]:
        raise InvalidInputError(
            f"assign_targets needs one spot per robot: got {q.shape[0]} robots (current) "
            f"and {p.shape[0]} spots"
        )
    cost = cost_matrix(q, p)
    if not np.all(np.isfinite(cost)):
        raise InvalidInputError(
            "current and spots are too far apart: their distances overflow to inf"
        )
    rows, cols = linear_sum_assignment(cost)  # rows == arange(n) for a square matrix
    spot_of = np.empty(q.shape[0], dtype=np.intp)
    spot_of[rows] = cols
    total = float(cost[rows, cols].sum())
    logger.debug("Hungarian assignment %s, total distance %.4f m", spot_of.tolist(), total)
    return Assignment(targets=p[spot_of].copy(), spot_of=spot_of, cost=cost, total=total)
