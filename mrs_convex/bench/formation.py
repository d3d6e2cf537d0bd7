"""Formation benchmark: SLSQP vs SCP backends on the same seeded random instances.

Methods compared (all in one process, same instances):

* ``slsqp x1`` -- scipy SLSQP single start (the thesis's SQP);
* ``slsqp x30`` -- SLSQP with 30 starts (the quality baseline);
* ``scp x1 <backend>`` -- SCP single start, for every installed cvxpy solver that takes
  the QP (``cvxpy:CLARABEL``, ``cvxpy:OSQP``, ...) and every installed qpsolvers backend
  (``qpsolvers:daqp``, ...);
* ``scp quality`` -- :func:`~mrs_convex.formation.solve_formation` defaults;
* ``ipopt x30`` -- the independent peer: 30-start IPOPT through CasADi on the exact NLP
  (:mod:`.ipopt_peer`), when CasADi is installed (extra ``mrs_convex[ipopt]``), up to
  :data:`IPOPT_MAX_N` robots;
* ``global`` -- ``method="global"`` (SCIP, extra ``mrs_convex[global]``) up to
  :data:`GLOBAL_MAX_N` robots, 60 s per instance: the certified optimum.

Per method and size the row has: median and spread (min, max, IQR) of wall time, the
split build / solve / overhead, iterations, the objective ratio to the best objective any
method found on that instance, the feasibility rate by the independent residual, and the
failures with their reasons. Where the global mode closed its gap (<= 1e-6) the row has
``ratio_certified`` (objective / certified optimum); where the IPOPT peer ran,
``ratio_ipopt`` (objective / best of 30-start IPOPT). The single-start SCP rows also say
how often SCP and SLSQP from the same start reach the same objective
(``same_start_vs_slsqp``). Missing solvers are skipped with a note.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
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
#: Largest size for the global reference (SCIP closes n <= 6 within a minute here).
GLOBAL_MAX_N = 6
GLOBAL_TIME_LIMIT = 60.0
#: Largest size for the 30-start IPOPT peer (about 1-2 min per instance at n = 50).
IPOPT_MAX_N = 50
#: Relative objective difference below which two methods count as reaching the same optimum.
SAME_TOL = 1e-6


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
    from .ipopt_peer import casadi_available

    if casadi_available():
        methods.append(("ipopt x30", {"peer": "ipopt", "starts": 30}))
    from ..formation.global_opt import scip_available

    if scip_available() and not quick:
        methods.append(("global", {"method": "global", "time_limit": GLOBAL_TIME_LIMIT}))
    return methods


def _skip_reason(name: str, n: int) -> str | None:
    if name == "global" and n > GLOBAL_MAX_N:
        return f"skipped for n > {GLOBAL_MAX_N} (SCIP does not close the gap in a minute)"
    if name.startswith("ipopt") and n > IPOPT_MAX_N:
        return f"skipped for n > {IPOPT_MAX_N} (time budget)"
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
    only: Sequence[str] | None = None,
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
    only
        Keep only the methods whose name starts with one of these (e.g.
        ``["scp quality", "ipopt"]``).

    Returns
    -------
    list of dict
        Rows with ``kind="formation"``, ``method``, ``backend``, ``n``, ``instances``,
        ``time`` (stats), ``build``, ``solve``, ``overhead`` (medians, s),
        ``iterations`` (median), ``ratio`` (stats of objective / best on the instance),
        ``ratio_ge_0999`` (fraction of instances with ratio >= 0.999), ``feasible_rate``,
        ``failures`` (list of reasons), ``skipped`` (reason or None) and ``objectives``
        (per instance, None where the method failed); with the references also
        ``ratio_certified``, ``ratio_ipopt``, ``same_start_vs_slsqp`` (module docstring).
    """
    sizes = tuple(sizes) if sizes else (QUICK_SIZES if quick else DEFAULT_SIZES)
    if instances is None:
        instances = 2 if quick else 10
    methods = methods if methods is not None else formation_methods(quick)
    if only:
        methods = [m for m in methods if any(m[0].startswith(p) for p in only)]
        if not methods:
            raise InvalidInputError(
                f"no formation method matches {list(only)}; known: "
                + ", ".join(name for name, _ in formation_methods(quick))
            )
    params = FormationParams()
    _warm_up(methods)
    rows: list[dict[str, Any]] = []
    for n in sizes:
        polys = [random_instance(n, seed + i, params=params) for i in range(instances)]
        problems = [FormationProblem.create(p, n, params=params) for p in polys]
        raw: dict[str, list[dict[str, Any]]] = {}
        active = []
        for name, kwargs in methods:
            skip = _skip_reason(name, n)
            if skip is not None:
                raw[name] = []
                rows.append(_empty_row(name, kwargs, n, instances, skip))
            else:
                raw[name] = []
                active.append((name, kwargs))
        # Instances outer, methods inner: a change of the machine's load during the run
        # (other jobs) then affects every method alike, so time ratios stay fair.
        for i, poly in enumerate(polys):
            if progress:
                progress(f"n={n} instance {i}")
            for name, kwargs in active:
                raw[name].append(_run_method(poly, n, params, problems[i], i, kwargs))
        best = []
        for i in range(instances):
            vals = [
                r[i]["objective"] for r in raw.values() if len(r) == instances and r[i].get("ok")
            ]
            best.append(max(vals) if vals else math.nan)
        cert = _certified(raw.get("global"), instances)
        peer = _reference(raw.get("ipopt x30"), instances)
        for name, kwargs in methods:
            runs = raw[name]
            if not runs:
                continue
            ok = [(i, r) for i, r in enumerate(runs) if r.get("ok")]
            ratios = [r["objective"] / best[i] for i, r in ok if math.isfinite(best[i])]
            r_cert = [r["objective"] / cert[i] for i, r in ok if math.isfinite(cert[i])]
            r_peer = [r["objective"] / peer[i] for i, r in ok if math.isfinite(peer[i])]
            times = [r["time"] for _, r in ok]
            extra: dict[str, Any] = {}
            if r_cert:
                extra["ratio_certified"] = _stats(r_cert)
                extra["certified_instances"] = len(r_cert)
            if r_peer:
                extra["ratio_ipopt"] = _stats(r_peer)
                extra["ratio_ipopt_ge_0999"] = float(np.mean([x >= 0.999 for x in r_peer]))
            if name.startswith("scp x1") and raw.get("slsqp x1"):
                extra["same_start_vs_slsqp"] = _agreement(runs, raw["slsqp x1"])
            if name == "global":
                gaps = [r["gap"] for _, r in ok if r.get("gap") is not None]
                extra["gap"] = _stats(gaps)
                closed = [g <= SAME_TOL for g in gaps]
                extra["closed_rate"] = float(np.mean(closed)) if gaps else None
            extra["objectives"] = [r.get("objective") if r.get("ok") else None for r in runs]
            rows.append(
                {
                    **extra,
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


def _run_method(
    poly: ConvexPolygon,
    n: int,
    params: FormationParams,
    problem: FormationProblem,
    i: int,
    kwargs: dict[str, Any],
) -> dict[str, Any]:
    """One (method, instance) of the benchmark as a raw record."""
    if kwargs.get("peer") == "ipopt":
        return _run_ipopt(problem, i, int(kwargs.get("starts", 30)))
    t0 = time.perf_counter()
    try:
        res = solve_formation(poly, n, params=params, seed=0, **kwargs)
    except MrsConvexError as exc:
        return {"ok": False, "reason": f"instance {i}: {exc}".splitlines()[0]}
    wall = time.perf_counter() - t0
    viol = problem.max_violation(res.positions)
    return {
        "ok": viol <= VERIFY_TOL,
        "reason": None if viol <= VERIFY_TOL else f"instance {i}: residual {viol:.2g}",
        "objective": res.objective,
        "time": wall,
        "build": res.times["build"],
        "solve": res.times["solve"],
        "iterations": res.iterations,
        "backend": res.backend,
        "bound": res.bound,
        "gap": res.gap,
    }


def _run_ipopt(problem: FormationProblem, i: int, starts: int) -> dict[str, Any]:
    """One instance of the IPOPT peer, in the row format of the other methods."""
    from .ipopt_peer import ipopt_multistart

    t0 = time.perf_counter()
    try:
        peer = ipopt_multistart(problem, starts=starts, seed=0)
    except Exception as exc:  # CasADi raises RuntimeError and friends
        return {"ok": False, "reason": f"instance {i}: IPOPT raised {exc}".splitlines()[0]}
    wall = time.perf_counter() - t0
    if peer.positions is None:
        return {"ok": False, "reason": f"instance {i}: no verified IPOPT answer"}
    return {
        "ok": True,
        "reason": None,
        "objective": peer.objective,
        "time": wall,
        "build": wall - peer.solve_time,
        "solve": peer.solve_time,
        "iterations": peer.iterations,
        "backend": "casadi:ipopt",
    }


def _certified(runs: list[dict[str, Any]] | None, instances: int) -> list[float]:
    """Per instance the certified optimum (global bound with gap <= SAME_TOL), else nan."""
    out = [math.nan] * instances
    for i, r in enumerate(runs or []):
        if r.get("ok") and r.get("gap") is not None and r["gap"] <= SAME_TOL:
            out[i] = float(r["bound"])
    return out


def _reference(runs: list[dict[str, Any]] | None, instances: int) -> list[float]:
    out = [math.nan] * instances
    for i, r in enumerate(runs or []):
        if r.get("ok"):
            out[i] = float(r["objective"])
    return out


def _agreement(scp: list[dict[str, Any]], slsqp: list[dict[str, Any]]) -> dict[str, Any]:
    """How often single-start SCP and SLSQP (same first start) reach the same objective.

    ``agree``: fraction of instances within :data:`SAME_TOL` relative; ``scp_higher`` /
    ``slsqp_higher``: counts of the others; ``diff``: stats of the relative difference
    ``|f_scp - f_slsqp| / max`` on the instances where they differ.
    """
    pairs = [
        (a["objective"], b["objective"])
        for a, b in zip(scp, slsqp, strict=False)
        if a.get("ok") and b.get("ok")
    ]
    rel = [abs(a - b) / max(abs(a), abs(b), 1e-300) for a, b in pairs]
    differ = [(a, b, d) for (a, b), d in zip(pairs, rel, strict=True) if d > SAME_TOL]
    return {
        "instances": len(pairs),
        "agree": (len(pairs) - len(differ)) / len(pairs) if pairs else None,
        "scp_higher": sum(a > b for a, b, _ in differ),
        "slsqp_higher": sum(b > a for a, b, _ in differ),
        "diff": _stats([d for _, _, d in differ]),
    }


def _warm_up(methods: list[tuple[str, dict[str, Any]]]) -> None:
    """Import every backend and solve one tiny instance, so no timing includes imports."""
    poly = ConvexPolygon([[0, 0], [3, 0], [3, 3], [0, 3]])
    for _, kwargs in methods:
        if "peer" in kwargs or kwargs.get("method") == "global":
            continue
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
