"""Formation benchmark: SLSQP vs SCP backends on the same seeded random instances.

Methods compared (all in one process, same instances):

* ``slsqp x1`` -- scipy SLSQP single start (the thesis's SQP);
* ``slsqp x30`` -- SLSQP with 30 starts (the quality baseline);
* ``scp x1 <backend>`` -- SCP single start, for every installed cvxpy solver that takes
  the QP (``cvxpy:CLARABEL``, ``cvxpy:OSQP``, ...) and every installed qpsolvers backend
  (``qpsolvers:daqp``, ...);
* ``scp quality`` -- :func:`~mrs_convex.formation.solve_formation` defaults.

Per method and size the row has: median and spread (min, max, IQR) of wall time, the
split build / solve / overhead, iterations, the objective ratio to the best objective any
method found on that instance, the feasibility rate by the independent residual, and the
failures with their reasons. Missing solvers are skipped with a note.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from ..exceptions import InvalidInputError, MrsConvexError
from ..formation import solve_formation
from ..formation.problem import VERIFY_TOL, FormationProblem
from ..geometry import ConvexPolygon, convex_hull
from ..params import FormationParams

__all__ = ["bench_formation", "formation_methods", "random_instance"]

log = logging.getLogger(__name__)

DEFAULT_SIZES = (4, 12, 20, 50, 100)
QUICK_SIZES = (4, 12)
#: Sizes above this skip the 30-start SLSQP baseline and (above ``SLSQP_MAX_N``) SLSQP.
SLSQP30_MAX_N = 20
SLSQP_MAX_N = 50
#: Sizes above this skip the single-start cvxpy / slow qpsolvers backends (time budget).
ALL_BACKENDS_MAX_N = 20


def random_instance(
    n_robots: int, seed: int, *, params: FormationParams | None = None
) -> ConvexPolygon:
    """A seeded random convex object with room for ``n_robots`` robots at d_r.

    The hull of 8-20 random points on a random ellipse, scaled so that its area is
    1.2 to 2.5 times ``n_robots * d_r^2`` (a tight but feasible packing; n = 100 gives a
    large object), centred at a random point.
    """
    params = params or FormationParams()
    rng = np.random.default_rng([n_robots, seed])
    k = int(rng.integers(8, 21))
    for _ in range(100):
        ang = np.sort(rng.uniform(0, 2 * np.pi, size=k))
        ax = rng.uniform(0.6, 1.0, size=2)
        rad = rng.uniform(0.85, 1.0, size=k)
        pts = np.column_stack([ax[0] * rad * np.cos(ang), ax[1] * rad * np.sin(ang)])
        hull = pts[convex_hull(pts)]
        if hull.shape[0] < 3:
            continue
        try:
            poly = ConvexPolygon(hull)
        except MrsConvexError:
            continue
        target = rng.uniform(1.2, 2.5) * n_robots * params.d_r**2
        v = (poly.vertices - poly.centroid) * math.sqrt(target / poly.area)
        v = v + rng.uniform(-5, 5, size=2)
        return ConvexPolygon(v)
    raise InvalidInputError(  # pragma: no cover
        f"could not draw a random polygon for {n_robots} robots"
    )


def _cvxpy_qp_solvers() -> list[str]:
    from ..formation.scp import available_backends

    return [f"cvxpy:{s}" for s in available_backends()["cvxpy"]]


def _qpsolvers_backends() -> list[str]:
    from ..formation.scp import available_backends

    return [f"qpsolvers:{s}" for s in available_backends()["qpsolvers"]]


def formation_methods(quick: bool = False) -> list[tuple[str, dict[str, Any]]]:
    """``(name, solve_formation keyword arguments)`` of every benchmarked method."""
    methods: list[tuple[str, dict[str, Any]]] = [
        ("slsqp x1", {"method": "slsqp", "starts": 1}),
        ("slsqp x30", {"method": "slsqp", "starts": 30}),
    ]
    backends = _qpsolvers_backends() + _cvxpy_qp_solvers()
    if quick:
        keep = {"qpsolvers:daqp", "qpsolvers:piqp", "cvxpy:CLARABEL"}
        backends = [b for b in backends if b in keep]
    for b in backends:
        methods.append((f"scp x1 {b}", {"method": "scp", "backend": b, "starts": 1}))
    methods.append(("scp quality", {"method": "scp"}))
    return methods


def _skip_reason(name: str, n: int) -> str | None:
    if name == "slsqp x30" and n > SLSQP30_MAX_N:
        return f"skipped for n > {SLSQP30_MAX_N} (time budget)"
    if name.startswith("slsqp") and n > SLSQP_MAX_N:
        return f"skipped for n > {SLSQP_MAX_N} (time budget)"
    if name.startswith("scp x1") and n > ALL_BACKENDS_MAX_N:
        fast = ("qpsolvers:daqp", "qpsolvers:piqp", "qpsolvers:clarabel", "cvxpy:CLARABEL")
        if not name.endswith(fast):
            return f"skipped for n > {ALL_BACKENDS_MAX_N} (time budget)"
    return None


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "min": None, "max": None, "iqr": None}
    arr = np.asarray(values, dtype=float)
    q1, q3 = np.percentile(arr, [25, 75])
    return {
        "median": float(np.median(arr)),
        "min": float(arr.min()),
        "max": float(arr.max()),
        "iqr": float(q3 - q1),
    }


def bench_formation(
    sizes: list[int] | tuple[int, ...] | None = None,
    instances: int | None = None,
    quick: bool = False,
    *,
    seed: int = 0,
    methods: list[tuple[str, dict[str, Any]]] | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run the formation benchmark and return one row per (method, size).

    Parameters
    ----------
    sizes
        Robot counts (default 4, 12, 20, 50, 100; ``quick``: 4, 12).
    instances
        Random instances per size (default 10; ``quick``: 2).
    quick
        Small run: sizes 4 and 12, 2 instances, backends daqp, piqp and cvxpy CLARABEL
        only (about 15 s on an idle 2-core machine).
    seed
        Seed of the instances (``random_instance(n, seed + i)``).
    methods
        Override the method list (see :func:`formation_methods`).
    progress
        Called with a short message per (method, size).

    Returns
    -------
    list of dict
        Rows with ``kind="formation"``, ``method``, ``backend``, ``n``, ``instances``,
        ``time`` (stats), ``build``, ``solve``, ``overhead`` (medians, s),
        ``iterations`` (median), ``ratio`` (stats of objective / best on the instance),
        ``ratio_ge_0999`` (fraction of instances with ratio >= 0.999), ``feasible_rate``,
        ``failures`` (list of reasons) and ``skipped`` (reason or None).
    """
    sizes = tuple(sizes) if sizes else (QUICK_SIZES if quick else DEFAULT_SIZES)
    if instances is None:
        instances = 2 if quick else 10
    methods = methods if methods is not None else formation_methods(quick)
    params = FormationParams()
    _warm_up(methods)
    rows: list[dict[str, Any]] = []
    for n in sizes:
        polys = [random_instance(n, seed + i, params=params) for i in range(instances)]
        problems = [FormationProblem.create(p, n, params=params) for p in polys]
        raw: dict[str, list[dict[str, Any]]] = {}
        for name, kwargs in methods:
            skip = _skip_reason(name, n)
            if skip is not None:
                raw[name] = []
                rows.append(_empty_row(name, kwargs, n, instances, skip))
                continue
            if progress:
                progress(f"n={n} {name}")
            runs = []
            for i, poly in enumerate(polys):
                t0 = time.perf_counter()
                try:
                    res = solve_formation(poly, n, params=params, seed=0, **kwargs)
                except MrsConvexError as exc:
                    runs.append({"ok": False, "reason": f"instance {i}: {exc}".splitlines()[0]})
                    continue
                wall = time.perf_counter() - t0
                viol = problems[i].max_violation(res.positions)
                runs.append(
                    {
                        "ok": viol <= VERIFY_TOL,
                        "reason": None
                        if viol <= VERIFY_TOL
                        else f"instance {i}: residual {viol:.2g}",
                        "objective": res.objective,
                        "time": wall,
                        "build": res.times["build"],
                        "solve": res.times["solve"],
                        "iterations": res.iterations,
                        "backend": res.backend,
                    }
                )
            raw[name] = runs
        best = []
        for i in range(instances):
            vals = [
                r[i]["objective"] for r in raw.values() if len(r) == instances and r[i].get("ok")
            ]
            best.append(max(vals) if vals else math.nan)
        for name, kwargs in methods:
            runs = raw[name]
            if not runs:
                continue
            ok = [(i, r) for i, r in enumerate(runs) if r.get("ok")]
            ratios = [r["objective"] / best[i] for i, r in ok if math.isfinite(best[i])]
            times = [r["time"] for _, r in ok]
            rows.append(
                {
                    "kind": "formation",
                    "method": name,
                    "backend": kwargs.get("backend") or (ok[0][1]["backend"] if ok else None),
                    "n": n,
                    "instances": instances,
                    "time": _stats(times),
                    "build": _median([r["build"] for _, r in ok]),
                    "solve": _median([r["solve"] for _, r in ok]),
                    "overhead": _median([r["time"] - r["build"] - r["solve"] for _, r in ok]),
                    "iterations": _median([r["iterations"] for _, r in ok]),
                    "ratio": _stats(ratios),
                    "ratio_ge_0999": (
                        float(np.mean([x >= 0.999 for x in ratios])) if ratios else None
                    ),
                    "feasible_rate": len(ok) / instances,
                    "failures": [r["reason"] for r in runs if not r.get("ok")],
                    "skipped": None,
                }
            )
    return rows


def _warm_up(methods: list[tuple[str, dict[str, Any]]]) -> None:
    """Import every backend and solve one tiny instance, so no timing includes imports."""
    poly = ConvexPolygon([[0, 0], [3, 0], [3, 3], [0, 3]])
    for _, kwargs in methods:
        try:
            solve_formation(poly, 4, **{**kwargs, "starts": 1})
        except MrsConvexError as exc:
            log.warning("warm-up of %s failed: %s", kwargs, exc)


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def _empty_row(
    name: str, kwargs: dict[str, Any], n: int, instances: int, reason: str
) -> dict[str, Any]:
    return {
        "kind": "formation",
        "method": name,
        "backend": kwargs.get("backend"),
        "n": n,
        "instances": instances,
        "time": _stats([]),
        "build": None,
        "solve": None,
        "overhead": None,
        "iterations": None,
        "ratio": _stats([]),
        "ratio_ge_0999": None,
        "feasible_rate": None,
        "failures": [],
        "skipped": reason,
    }
