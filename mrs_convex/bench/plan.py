"""Escape-planner benchmark: time per :func:`mrs_convex.planning.plan_path` call.

Two situations, each at several obstacle counts m (default 10 and 50), on seeded random
instances:

* ``robot`` -- one repositioning robot under the object of issue 15 (the hexagon
  ``[[5.2, 0.3], [2.4, 4.5], [-2.6, 4.2], [-5, -0.2], [-2.3, -4.4], [2.7, -4.1]]``): m
  obstacles placed uniformly inside it plus 5 robots standing still (discs of rho_c =
  0.3 m), a random free start on the left (x in [-4.5, -2.5]) and target on the right
  (x in [2.5, 4.5]), so that the path crosses the field;
* ``transport`` -- the rigid MRS of 5 robots (the issue's formation) on open ground: the
  configuration space of the centroid has 5 m discs; m obstacles uniform in a 30 m x
  24 m field, the goal 20 m ahead.

Per row: median / min / max / IQR of the wall time of one call (``time``, after one
warm-up call that pays the imports), how many calls ended ``path`` / ``no_path`` /
``failed``, the median graph size, and the median ratio of the path length to the
straight distance. Nothing here asserts a time: this is a measurement.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..geometry import ConvexPolygon
from ..params import IAPFParams
from ..planning import FreeSpace, plan_path, robot_free_space, transport_free_space

__all__ = ["DEFAULT_SIZES", "bench_plan", "plan_instance"]

log = logging.getLogger(__name__)

DEFAULT_SIZES = (10, 50)
OBJECT = [[5.2, 0.3], [2.4, 4.5], [-2.6, 4.2], [-5, -0.2], [-2.3, -4.4], [2.7, -4.1]]
ROBOTS = [[0.0, 3.2], [0.5, 0.5], [-3.0, -2.0], [0.0, -3.2], [3.0, -2.0]]
METHODS = ("robot", "transport")


def _free_point(
    space: FreeSpace, rng: np.random.Generator, lo: Sequence[float], hi: Sequence[float]
) -> np.ndarray:
    for _ in range(10_000):
        p = rng.uniform(lo, hi)
        if space.clearance(p)[0] > 0.05:
            return p
    raise RuntimeError("no free point found (the instance is too crowded)")


def plan_instance(method: str, m: int, seed: int) -> tuple[FreeSpace, np.ndarray, np.ndarray]:
    """A seeded random planning query: (free space, start, goal)."""
    rng = np.random.default_rng([seed, m, METHODS.index(method)])
    rho_c = IAPFParams().rho_c
    if method == "robot":
        poly = ConvexPolygon(OBJECT)
        obs: list[np.ndarray] = []
        while len(obs) < m:
            p = rng.uniform([-5.0, -4.4], [5.2, 4.5])
            if poly.contains(p, margin=rho_c):
                obs.append(p)
        waiting = np.array(ROBOTS) + rng.uniform(-0.2, 0.2, (len(ROBOTS), 2))
        centres = np.vstack([np.array(obs).reshape(-1, 2), waiting])
        space = robot_free_space(poly, centres, rho_c=rho_c)
        # start on the left, target on the right: the path crosses the obstacle field
        s = _free_point(space, rng, [-4.5, -2.0], [-2.5, 2.0])
        g = _free_point(space, rng, [2.5, -2.0], [4.5, 2.0])
        return space, s, g
    if method == "transport":
        q = np.array(ROBOTS)
        c = q.mean(axis=0)
        for _ in range(1000):
            obstacles = rng.uniform([-2.0, -12.0], [28.0, 12.0], (m, 2))
            space = transport_free_space(c, q, obstacles, rho_c=rho_c)
            if space.clearance(c)[0] > 0.05:
                break
        g = _free_point(space, rng, [c[0] + 19.0, c[1] - 1.0], [c[0] + 21.0, c[1] + 1.0])
        return space, c, g
    raise ValueError(f"unknown plan benchmark method {method!r}; known: {METHODS}")


def _stats(values: Sequence[float]) -> dict[str, float]:
    v = np.asarray(values, dtype=float)
    q1, q3 = np.percentile(v, [25, 75])
    return {
        "median": float(np.median(v)),
        "min": float(np.min(v)),
        "max": float(np.max(v)),
        "iqr": float(q3 - q1),
    }


def bench_plan(
    sizes: Sequence[int] | None = None,
    instances: int | None = None,
    quick: bool = False,
    *,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Time :func:`plan_path` per call for each method and obstacle count.

    Parameters
    ----------
    sizes
        Obstacle counts m (default 10 and 50).
    instances
        Random queries per (method, m); default 20 (5 with ``quick``).
    quick
        Fewer instances.
    seed
        Seed of the instances.

    Returns
    -------
    list of dict
        One row per (method, m): ``kind="plan"``, ``method``, ``backend``
        (``"numpy/scipy"``), ``n`` (= m), ``discs``, ``time``, ``status`` counts,
        ``nodes``, ``edges``, ``length_ratio``, ``failures``.
    """
    sizes = list(sizes) if sizes else list(DEFAULT_SIZES)
    count = instances if instances is not None else (5 if quick else 20)
    rows: list[dict[str, Any]] = []
    for method in METHODS:
        for m in sizes:
            times: list[float] = []
            status = {"path": 0, "no_path": 0, "failed": 0}
            nodes: list[int] = []
            edges: list[int] = []
            ratio: list[float] = []
            failures: list[str] = []
            discs = 0
            for k in range(count):
                space, s, g = plan_instance(method, int(m), seed + k)
                discs = space.n_discs
                if not times and k == 0:
                    plan_path(space, s, g)  # warm-up: imports and caches
                t0 = time.perf_counter()
                plan = plan_path(space, s, g)
                times.append(time.perf_counter() - t0)
                status[plan.status] += 1
                nodes.append(int(plan.stats.get("nodes", 0)))
                edges.append(int(plan.stats.get("edges", 0)))
                if plan.found:
                    ratio.append(plan.length / max(float(np.linalg.norm(g - s)), 1e-12))
                if plan.status == "failed":
                    failures.append(str(plan.reason))
            log.info("bench plan %s m=%d: median %.2f ms", method, m, 1e3 * np.median(times))
            rows.append(
                {
                    "kind": "plan",
                    "method": method,
                    "backend": "numpy/scipy",
                    "n": int(m),
                    "discs": discs,
                    "instances": count,
                    "time": _stats(times),
                    "status": status,
                    "nodes": float(np.median(nodes)),
                    "edges": float(np.median(edges)),
                    "length_ratio": float(np.median(ratio)) if ratio else None,
                    "failures": failures,
                }
            )
    return rows
