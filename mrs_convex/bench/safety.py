"""Safety-filter benchmark: time per filter step against the raw backend solve time.

For every filter form (``mover`` = :meth:`SafetyFilter.filter_mover`, ``transport``,
``movers`` = n robots at once), every backend of :func:`default_backends` (DAQP direct,
every installed qpsolvers backend, the cvxpy parameter problem with CLARABEL) and
every size n, the same seeded instances are filtered twice:

* ``qp`` -- fast path off: every step builds, solves and verifies the QP;
* ``filter`` -- fast path on, as the stage loops run it: a command that already satisfies
  every row is returned without a solve (``fast_rate`` says how often);
* ``dynamics`` -- fast path on, with the dynamic rows of
  :class:`~mrs_convex.params.DynamicsParams` (defaults): the friction / drive polygons,
  the ZMP rows (transport, the robots' hull around the octagon's centroid) and the
  braking-aware barriers, from a previous velocity of up to 0.1 m/s in a random
  direction (the IAPF-like commands are far beyond the acceleration limits, so nearly
  every step solves). Its independent check: every acceleration within the disc (up to
  the filter's ``verify_tol / dt``), every true barrier non-negative after the step.

An instance is a state with n robots under an octagon, 10 obstacles placed just outside
the clearance of some robots (so clearance rows bind), robots on a jittered grid (pairwise
rows bind in ``movers``), and IAPF-like commands of random direction and speed up to
v_max. Per row: median / min / max / IQR of the wall time of one filter step
(``time``), the raw backend call time alone (``solve``), ``overhead`` = median of
step - solve over the steps that solved, their per-step ratio (``ratio``), the wall time
of a plain ``qpsolvers.solve_qp`` call on the same QP with prebuilt dense matrices
(``api_solve``; ``qp`` mode, not for cvxpy),
``ratio_api`` = median step / median ``api_solve``, the rows passed to the solver, the
fraction of steps that returned a command (``feasible_rate``), the fraction of those whose
command passed an independent check of the true nonlinear barriers after one Euler step
(``verified_rate``), the largest deviation from the DAQP answer (``max_dev``) and the
failures with their reasons. Time assertions live nowhere: this is a measurement.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import qp
from ..exceptions import InvalidInputError, MrsConvexError
from ..geometry import ConvexPolygon, balance_halfplanes
from ..params import DynamicsParams, IAPFParams, MotionParams, SafetyParams
from ..safety import SafetyFilter, SafetyResult

__all__ = ["DEFAULT_SIZES", "bench_safety", "default_backends", "safety_instance"]

log = logging.getLogger(__name__)

DEFAULT_SIZES = (4, 12, 50)
QUICK_SIZES = (4, 12)
N_OBSTACLES = 10
METHODS = ("mover", "transport", "movers")
MODES = ("qp", "filter", "dynamics")
#: The dynamic rows the ``dynamics`` mode runs with.
DYNAMICS = DynamicsParams()
#: Tolerance of the independent after-step barrier check, m.
CHECK_TOL = 1e-8


def safety_instance(n: int, seed: int, *, method: str = "movers") -> dict[str, Any]:
    """A seeded random filter state with ``n`` robots and 10 obstacles.

    Robots on a jittered grid of pitch 0.42 m (pairwise barrier 0.12 m at rest) under a
    regular octagon large enough for them; each obstacle is placed 0.005-0.05 m outside
    the clearance of a robot (robot 0 for ``method="mover"``), away from all others.
    Commands have a random direction and a speed of 0.3-1.0 v_max.
    """
    rng = np.random.default_rng([n, seed, METHODS.index(method)])
    rho = IAPFParams().rho_c
    v_max = IAPFParams().v_max
    side = math.ceil(math.sqrt(n))
    pitch = 0.42
    grid = np.array([(i % side, i // side) for i in range(n)], float) * pitch
    grid -= grid.mean(axis=0)
    robots = grid + rng.uniform(-0.02, 0.02, size=(n, 2))
    radius = 0.5 * pitch * side * math.sqrt(2) + 0.45
    ang = np.pi / 8 + 2 * np.pi * np.arange(8) / 8
    polygon = ConvexPolygon(np.column_stack([np.cos(ang), np.sin(ang)]) * radius)
    obstacles: list[np.ndarray] = []
    tries = 0
    while len(obstacles) < N_OBSTACLES and tries < 10_000:
        tries += 1
        i = 0 if method == "mover" else int(rng.integers(n))
        a = rng.uniform(0, 2 * np.pi)
        o = robots[i] + (rho + rng.uniform(0.005, 0.05)) * np.array([np.cos(a), np.sin(a)])
        if np.min(np.linalg.norm(robots - o, axis=1)) > rho + 0.004:
            obstacles.append(o)
    a = rng.uniform(0, 2 * np.pi, n)
    speed = rng.uniform(0.3, 1.0, n) * v_max
    commands = np.column_stack([np.cos(a), np.sin(a)]) * speed[:, None]
    b = rng.uniform(0, 2 * np.pi, n)
    v_prev = np.column_stack([np.cos(b), np.sin(b)]) * rng.uniform(0.0, 0.1, n)[:, None]
    return {
        "polygon": polygon,
        "robots": robots,
        "obstacles": np.array(obstacles).reshape(-1, 2),
        "commands": commands,
        "v_prev": v_prev,
    }


def _call(
    filt: SafetyFilter, method: str, inst: dict[str, Any], dyn: DynamicsParams | None = None
) -> SafetyResult:
    R, obs, U, poly = inst["robots"], inst["obstacles"], inst["commands"], inst["polygon"]
    V = inst["v_prev"]
    if method == "mover":
        sup = R[1:] if R.shape[0] > 1 else None
        if dyn is None:
            return filt.filter_mover(R[0], U[0], poly, obs, sup)
        return filt.filter_mover(R[0], U[0], poly, obs, sup, v_prev=V[0], dynamics=dyn)
    if method == "transport":
        if dyn is None:
            return filt.filter_transport(R, U[0], obs)
        return filt.filter_transport(
            R, U[0], obs, v_prev=V[0], dynamics=dyn, centroid=poly.centroid
        )
    if dyn is None:
        return filt.filter_movers(R, U, poly, obs)
    return filt.filter_movers(R, U, poly, obs, V_prev=V, dynamics=dyn)


def _check_dynamics(
    res: SafetyResult, method: str, inst: dict[str, Any], filt: SafetyFilter, dyn: DynamicsParams
) -> bool:
    """Independent check of a dynamic step: accelerations in the disc, true barriers >= 0."""
    R, obs, poly, V = inst["robots"], inst["obstacles"], inst["polygon"], inst["v_prev"]
    cmd = np.asarray(res.command, float)
    if method == "transport":
        movers, U, Vp, others = (
            R,
            np.broadcast_to(cmd, R.shape),
            np.broadcast_to(V[0], R.shape),
            obs,
        )
        limit = min(dyn.friction_accel, dyn.drive_accel)
    elif method == "mover":
        movers, U, Vp, others = R[:1], cmd[None, :], V[:1], np.concatenate([obs, R[1:]])
        limit = dyn.drive_accel
    else:
        movers, U, Vp, others = R, cmd, V, obs
        limit = dyn.drive_accel
    acc = np.linalg.norm(U - Vp, axis=1) / filt.dt
    # the filter accepts rows violated by verify_tol (m/s): dt * that in acceleration
    acc_tol = limit * 1e-9 + filt.safety.verify_tol / filt.dt
    ok = bool(np.all(np.isfinite(cmd)) and np.all(acc <= limit + acc_tol))
    nxt = movers + filt.dt * U
    if others.shape[0]:
        d = np.linalg.norm(nxt[:, None] - others[None], axis=-1) - filt.rho
        ok &= bool(d.min() >= -CHECK_TOL)
    if method != "transport":
        ok &= bool(poly.signed_distances(nxt).min() - filt.safety.boundary_margin >= -CHECK_TOL)
    return ok


def _check(res: SafetyResult, method: str, inst: dict[str, Any], filt: SafetyFilter) -> bool:
    """Independent check: every true barrier decays at most by (1 - gamma) in one step."""
    g, dt, rho = filt.safety.gamma, filt.dt, filt.rho
    R, obs, poly = inst["robots"], inst["obstacles"], inst["polygon"]
    cmd = np.asarray(res.command, float)
    if not np.all(np.isfinite(cmd)) or np.max(np.abs(cmd)) > filt.v_max + 1e-6:
        return False

    def decays(h0: np.ndarray, h1: np.ndarray) -> bool:
        return bool(np.all(h1 >= (1 - g) * h0 - CHECK_TOL))

    if method == "transport":
        movers, U, others = R, np.broadcast_to(cmd, R.shape), obs
    elif method == "mover":
        movers, U = R[:1], cmd[None, :]
        others = np.concatenate([obs, R[1:]])
    else:
        movers, U, others = R, cmd, obs
    nxt = movers + dt * U
    ok = True
    if others.shape[0]:
        h0 = np.linalg.norm(movers[:, None] - others[None], axis=-1) - rho
        h1 = np.linalg.norm(nxt[:, None] - others[None], axis=-1) - rho
        ok &= decays(h0, h1)
    if method != "transport":
        m = filt.safety.boundary_margin
        ok &= decays(poly.signed_distances(movers) - m, poly.signed_distances(nxt) - m)
    if method == "movers" and movers.shape[0] > 1:
        iu = np.triu_indices(movers.shape[0], 1)
        h0 = np.linalg.norm(movers[iu[0]] - movers[iu[1]], axis=1) - rho
        h1 = np.linalg.norm(nxt[iu[0]] - nxt[iu[1]], axis=1) - rho
        ok &= decays(h0, h1)
    if method == "mover" and R.shape[0] > 1 and res.status == "ok":
        hp = balance_halfplanes(
            poly.centroid, R[1:], margin=filt.safety.balance_margin, reach=poly.diameter
        )
        if hp is not None:
            N, b = hp
            ok &= decays(N @ movers[0] - b, N @ nxt[0] - b)
    return bool(ok)


def _short(backend: str) -> str:
    """Table label of a backend: ``daqp`` (direct), ``qps/<name>``, ``cvxpy:<SOLVER>``."""
    return backend.replace("direct:", "").replace("qpsolvers:", "qps/")


def _api_solver(backend: str) -> str | None:
    """The qpsolvers name of a backend (``None`` for cvxpy: no plain-API equivalent)."""
    family, solver = qp.resolve_backend(backend)
    return None if family == "cvxpy" else solver


def _time_api(solver: str, problem: qp.QPProblem) -> float:
    """Wall time of ``qpsolvers.solve_qp`` on the same QP (prebuilt matrices, dense)."""
    import warnings

    import qpsolvers

    p = problem.dense()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        qpsolvers.solve_qp(p.P, p.q, p.G, p.h, lb=p.lb, ub=p.ub, solver=solver)
        return time.perf_counter() - t0


def default_backends() -> list[str]:
    """``direct:daqp``, every installed qpsolvers backend and ``cvxpy:CLARABEL``."""
    avail = qp.available_backends()
    names = [f"direct:{s}" for s in avail.get("direct", [])]
    names += [f"qpsolvers:{s}" for s in avail.get("qpsolvers", [])]
    if "CLARABEL" in avail.get("cvxpy", []):
        names.append("cvxpy:CLARABEL")
    return names


def _stats(values: Sequence[float]) -> dict[str, float] | None:
    if not values:
        return None
    a = np.asarray(values, float)
    q1, q3 = np.percentile(a, [25, 75])
    return {
        "median": float(np.median(a)),
        "min": float(a.min()),
        "max": float(a.max()),
        "iqr": float(q3 - q1),
    }


def bench_safety(
    sizes: Sequence[int] | None = None,
    instances: int | None = None,
    quick: bool = False,
    *,
    methods: Sequence[str] = METHODS,
    backends: Sequence[str] | None = None,
    repeats: int | None = None,
    seed: int = 0,
    modes: Sequence[str] = MODES,
) -> list[dict[str, Any]]:
    """Time the safety filter per step against the raw backend solve, for every backend.

    Parameters
    ----------
    sizes
        Robot counts n (default 4, 12, 50; quick: 4, 12).
    instances
        Seeded states per size (default 20; quick: 5).
    quick
        Small run (a few seconds).
    methods
        Filter forms: ``"mover"``, ``"transport"``, ``"movers"``.
    backends
        Backend names of :mod:`mrs_convex.qp` (default: :func:`default_backends`).
    repeats
        Timed calls per instance (after one warm-up call; default 5, quick 2).
    seed
        Seed of the instances.
    modes
        ``"qp"``, ``"filter"``, ``"dynamics"`` (module docstring).

    Returns
    -------
    list of dict
        One row per (method, backend, mode, n); see the module docstring.
    """
    sizes = tuple(sizes) if sizes else (QUICK_SIZES if quick else DEFAULT_SIZES)
    n_inst = int(instances) if instances else (5 if quick else 20)
    reps = int(repeats) if repeats else (2 if quick else 5)
    names = list(backends) if backends else default_backends()
    dt = MotionParams().dt
    iapf = IAPFParams()
    rows: list[dict[str, Any]] = []
    for method in methods:
        if method not in METHODS:
            raise InvalidInputError(f"unknown safety bench method {method!r}; known: {METHODS}")
    for mode in modes:
        if mode not in MODES:
            raise InvalidInputError(f"unknown safety bench mode {mode!r}; known: {MODES}")
    for method in methods:
        for n in sizes:
            insts = [safety_instance(n, seed + k, method=method) for k in range(n_inst)]
            ref_filter = SafetyFilter(SafetyParams(), iapf, dt, fast_path=False)
            reference = [_call(ref_filter, method, inst).command for inst in insts]
            dyn_ref = [_call(ref_filter, method, inst, DYNAMICS).command for inst in insts]
            for backend in names:
                for mode in modes:
                    ref = dyn_ref if mode == "dynamics" else reference
                    rows.append(_bench_one(method, backend, mode, n, insts, ref, iapf, dt, reps))
                    log.info(
                        "safety %s %s %s n=%d: %.3g ms", method, backend, mode, n,
                        1e3 * (rows[-1]["time"] or {}).get("median", math.nan),
                    )  # fmt: skip
    return rows


def _bench_one(
    method: str,
    backend: str,
    mode: str,
    n: int,
    insts: list[dict[str, Any]],
    reference: list[np.ndarray],
    iapf: IAPFParams,
    dt: float,
    reps: int,
) -> dict[str, Any]:
    row: dict[str, Any] = {
        "method": f"{method} {mode} {_short(backend)}",
        "filter": method,
        "mode": mode,
        "backend": backend,
        "n": n,
    }
    try:
        filt = SafetyFilter(
            SafetyParams(backend=backend, fallback=None), iapf, dt, fast_path=(mode != "qp")
        )
    except MrsConvexError as exc:
        row["skipped"] = str(exc)
        return row
    api_solver = _api_solver(backend)
    api: list[float] = []
    steps: list[float] = []
    solves: list[float] = []
    ratios: list[float] = []
    overheads: list[float] = []
    n_rows: list[int] = []
    failures: list[str] = []
    answered = verified = fast = total = 0
    max_dev = 0.0
    for inst, ref in zip(insts, reference, strict=True):
        try:
            dyn = DYNAMICS if mode == "dynamics" else None
            _call(filt, method, inst, dyn)  # warm-up: builds per-shape caches (cvxpy problems)
            for _ in range(reps):
                t0 = time.perf_counter()
                res = _call(filt, method, inst, dyn)
                step = time.perf_counter() - t0
                total += 1
                steps.append(step)
                n_rows.append(res.n_rows)
                if res.fast_path:
                    fast += 1
                elif res.solve_time > 0:
                    solves.append(res.solve_time)
                    ratios.append(step / res.solve_time)
                    overheads.append(step - res.solve_time)
                if res.status in ("hold", "brake"):
                    if len(failures) < 10:
                        failures.append(f"{res.status}: {res.reason}")
                    continue
                answered += 1
                ok = (
                    _check_dynamics(res, method, inst, filt, DYNAMICS)
                    if dyn is not None
                    else _check(res, method, inst, filt)
                )
                if ok:
                    verified += 1
                elif len(failures) < 10:
                    failures.append("command fails the independent barrier check")
                max_dev = max(max_dev, float(np.max(np.abs(res.command - ref))))
            if api_solver is not None and filt._last_qp is not None and mode == "qp":
                api.append(_time_api(api_solver, filt._last_qp))
        except MrsConvexError as exc:
            failures.append(f"{type(exc).__name__}: {exc}")
    st, sv, sa = _stats(steps), _stats(solves), _stats(api)
    row.update(
        {
            "time": st,
            "solve": sv["median"] if sv else None,
            "solve_stats": sv,
            "overhead": float(np.median(overheads)) if overheads else None,
            "ratio": _stats(ratios),
            "api_solve": sa["median"] if sa else None,
            "ratio_api": (st["median"] / sa["median"]) if st and sa else None,
            "rows": float(np.median(n_rows)) if n_rows else None,
            "steps": total,
            "fast_rate": fast / total if total else None,
            "feasible_rate": answered / total if total else None,
            "verified_rate": verified / answered if answered else None,
            "max_dev": max_dev,
            "failures": failures,
        }
    )
    return row
