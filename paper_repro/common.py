"""Helpers shared by the figure builders: formations from scenario files and their checks."""

from __future__ import annotations

from typing import Any

import numpy as np

from .registry import Checks
from .runs import formation_run

__all__ = ["check_formation", "formation_run", "shoelace"]


def shoelace(vertices: np.ndarray) -> tuple[float, np.ndarray]:
    """Signed area (Eq. 2.5 without |.|) and centroid (Eq. 2.4), written out independently."""
    v = np.asarray(vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    x1, y1 = np.roll(x, -1), np.roll(y, -1)
    cross = x * y1 - x1 * y
    a = 0.5 * float(np.sum(cross))
    c = np.array([np.sum((x + x1) * cross), np.sum((y + y1) * cross)]) / (6.0 * a)
    return a, c


def check_formation(checks: Checks, run: Any, n_robots: int, k_vertices: int) -> None:
    """The checks of Fig. 2.4-2.6, recomputed here from the positions (not the solver's word).

    * the object has ``k_vertices`` vertices and there are ``n_robots`` robots;
    * every robot is inside: ``M [q; 1] <= 0`` row-wise (Eq. 2.8, with the file's margin);
    * ``c_r = c_o`` (Eq. 2.11) to 1e-6 m;
    * every pair at least ``d_r`` apart (Eq. 2.10) to 1e-6 m;
    * the solver's independent residual check agrees (``max_violation <= 1e-6``).
    """
    poly = run.polygon
    res = run.formation
    params = run.scenario.formation
    q = np.asarray(res.positions, dtype=float)
    checks.add(
        "object_and_team_size",
        poly.k == k_vertices and q.shape == (n_robots, 2),
        f"{poly.k} vertices, {q.shape[0]} robots",
    )
    m = poly.halfplanes
    norms = np.linalg.norm(m[:, :2], axis=1)
    vals = (np.column_stack([q, np.ones(len(q))]) @ m.T) / norms  # signed, <= 0 inside
    worst = float(vals.max())
    checks.add(
        "all_robots_inside",
        worst <= -params.margin + 1e-6,
        f"max_j (M v)_j / |(a_j, b_j)| = {worst:.4f} m (<= {-params.margin:g})",
    )
    c_o = poly.centroid
    c_r = q.mean(axis=0)
    gap = float(np.linalg.norm(c_r - c_o))
    checks.add("centroids_coincide", gap <= 1e-6, f"|c_r - c_o| = {gap:.2e} m")
    d = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)
    dmin = float(np.min(d[np.triu_indices(len(q), 1)]))
    checks.add(
        "pairwise_at_least_d_r",
        dmin >= params.d_r - 1e-6,
        f"min pairwise distance {dmin:.4f} m (d_r = {params.d_r} m)",
    )
    checks.add(
        "solver_residual_check",
        float(res.max_violation) <= 1e-6,
        f"max_violation {float(res.max_violation):.2e} ({res.method}/{res.backend}, "
        f"start {res.start}, status {res.status})",
    )
