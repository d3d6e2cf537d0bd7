"""Benchmark of the simulation kernel: ``mrs-convex bench sim``.

One step of :func:`mrs_convex.sim.simulate` is timed, split into its phases
(:data:`mrs_convex.sim.loop.PHASES`: state, monitors, escape, forces, filter, recording,
integrate), for the two controllers every mission runs:

* ``transport`` -- :class:`~mrs_convex.transport.RigidBodyController`: n robots carry
  the object through m obstacles (Eq. 4.1-4.3, ``SafetyFilter.filter_transport``);
* ``reposition`` -- :class:`~mrs_convex.reposition.MoverController`: one of n robots
  moves to its spot past m obstacles and the n - 1 others (Eq. 3.11,
  ``SafetyFilter.filter_mover``), with the clearance, boundary and balance monitors.

Each (n, m) uses the same seeded cases with the safety filter on and off. A case runs
``steps`` steps (``t_stop``) unless it ends earlier; the time per step is the total over
all cases divided by their steps. The real-time factor is ``dt`` over the time per step
(simulated seconds per wall second).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import InvalidInputError
from ..geometry import ConvexPolygon, Obstacle
from ..params import IAPFParams, MotionParams, SafetyParams
from ..sim import Balance, Boundary, Clearance, EscapePolicy, MoverState, RigidBodyState
from ..sim.loop import PHASES, simulate

__all__ = ["DEFAULT_OBSTACLES", "DEFAULT_ROBOTS", "STAGES", "bench_sim", "sim_case"]

DEFAULT_ROBOTS = (4, 8, 12, 20)
DEFAULT_OBSTACLES = (5, 10, 20)
STAGES = ("transport", "reposition")


def sim_case(n: int, m: int, seed: int) -> dict[str, Any]:
    """A seeded case: an object, n robots in a ring under it, m obstacles, a goal.

    The object is a regular 12-gon of circumradius ``0.45 n`` m (n robots on a ring of
    radius ``0.6 R`` keep >= rho_c apart); obstacles are spread over the 12 m ahead of it,
    none within 1 m of the robots' start; the transport goal lies beyond them.
    """
    if n < 3 or m < 0:
        raise InvalidInputError(
            f"a sim case needs n >= 3 robots and m >= 0 obstacles, got {n}, {m}"
        )
    rng = np.random.default_rng([seed, n, m])
    big_r = 0.45 * max(n, 4)
    ang = np.linspace(0.0, 2 * math.pi, 12, endpoint=False)
    poly = ConvexPolygon(np.c_[big_r * np.cos(ang), big_r * np.sin(ang)])
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False) + rng.uniform(0, 0.3)
    robots = 0.6 * big_r * np.c_[np.cos(phi), np.sin(phi)]
    obstacles: list[Obstacle] = []
    while len(obstacles) < m:
        p = np.array([rng.uniform(-big_r, big_r + 12.0), rng.uniform(-big_r - 2.0, big_r + 2.0)])
        if np.min(np.linalg.norm(robots - p, axis=1)) > 1.0:
            obstacles.append(Obstacle(f"O{len(obstacles) + 1}", p))
    goal = np.array([big_r + 14.0, rng.uniform(-1.0, 1.0)])
    return {"polygon": poly, "robots": robots, "obstacles": obstacles, "goal": goal}


def _run_transport(case: dict[str, Any], motion: MotionParams, filt: Any, prof: dict) -> int:
    from ..geometry import obstacle_array
    from ..transport import RigidBodyController

    q, obs = case["robots"], case["obstacles"]
    n = q.shape[0]
    ids = tuple(range(1, n + 1))
    iapf = IAPFParams.transport()
    ctrl = RigidBodyController(ids, obs, iapf, motion)
    mon = Clearance(obstacle_array(obs), [o.label for o in obs], range(n), ids, iapf.rho_c)
    traj = simulate(
        ctrl,
        RigidBodyState(q, case["polygon"].centroid),
        motion,
        case["goal"],
        safety=filt,
        monitors=(mon,),
        escape=EscapePolicy(ctrl, case["goal"], motion, stall="displacement"),
        t_stop=motion.max_time,
        profile=prof,
    )
    return traj.steps


def _run_reposition(case: dict[str, Any], motion: MotionParams, filt: Any, prof: dict) -> int:
    from ..reposition import MoverController

    poly, q, obs = case["polygon"], case["robots"], case["obstacles"]
    n = q.shape[0]
    ids = tuple(range(1, n + 1))
    iapf = IAPFParams()
    others = q[1:]
    env = np.array([o.position for o in obs]).reshape(-1, 2)
    xy = np.vstack([env, others])
    labels = [o.label for o in obs] + [f"robot {k}" for k in ids[1:]]
    target = -0.5 * q[0]  # across the object, past the centre
    ctrl = MoverController(1, 0, ids, target, poly, xy, labels, others, iapf, motion)
    monitors = (
        Clearance(xy, labels, [0], ids, iapf.rho_c),
        Boundary(poly, [0], ids),
        Balance(others, [0], ids),
    )
    traj = simulate(
        ctrl,
        MoverState(q, 0, poly.centroid),
        motion,
        target,
        safety=filt,
        monitors=monitors,
        escape=EscapePolicy(ctrl, target, motion, stall="progress"),
        t_stop=motion.max_time,
        profile=prof,
    )
    return traj.steps


def bench_sim(
    robots: Sequence[int] | None = None,
    obstacles: Sequence[int] | None = None,
    *,
    cases: int | None = None,
    steps: int | None = None,
    quick: bool = False,
    seed: int = 0,
    stages: Sequence[str] = STAGES,
) -> list[dict[str, Any]]:
    """Time one kernel step per phase at every (robots, obstacles), filter on and off.

    Parameters
    ----------
    robots, obstacles
        Team sizes and obstacle counts (default 4, 8, 12, 20 x 5, 10, 20).
    cases
        Seeded cases per size (default 3; quick 1).
    steps
        Steps per case at most (default 500; quick 150).
    quick
        Small run.
    seed
        Seed of the cases.
    stages
        ``"transport"`` and/or ``"reposition"``.

    Returns
    -------
    list of dict
        One row per (stage, n, m, filter): ``time`` (median per-step time over the
        cases, s), ``phases`` (s per step), ``steps``, ``rtf`` (real-time factor).
    """
    ns = list(robots) if robots else ([4, 8] if quick else list(DEFAULT_ROBOTS))
    ms = list(obstacles) if obstacles else ([5] if quick else list(DEFAULT_OBSTACLES))
    n_cases = int(cases) if cases else (1 if quick else 3)
    n_steps = int(steps) if steps else (150 if quick else 500)
    for name in stages:
        if name not in STAGES:
            raise InvalidInputError(f"unknown sim bench stage {name!r}; known: {STAGES}")
    if n_cases < 1 or n_steps < 1:
        raise InvalidInputError(f"cases and steps must be positive, got {n_cases}, {n_steps}")
    motion = MotionParams()
    motion = motion.replace(max_time=n_steps * motion.dt)
    runners = {"transport": _run_transport, "reposition": _run_reposition}
    from ..safety import SafetyFilter

    rows: list[dict[str, Any]] = []
    for stage in stages:
        iapf = IAPFParams.transport() if stage == "transport" else IAPFParams()
        for n in ns:
            for m in ms:
                insts = [sim_case(n, m, seed + k) for k in range(n_cases)]
                for on in (True, False):
                    filt = SafetyFilter(SafetyParams(), iapf, motion.dt) if on else None
                    runners[stage](insts[0], motion.replace(max_time=10 * motion.dt), filt, {})
                    per_case: list[float] = []
                    phases = dict.fromkeys(PHASES, 0.0)
                    total_steps = 0
                    cpu = 0.0
                    for inst in insts:
                        prof: dict[str, float] = {}
                        t0, c0 = time.perf_counter(), time.process_time()
                        k = runners[stage](inst, motion, filt, prof)
                        wall = time.perf_counter() - t0
                        cpu += time.process_time() - c0
                        per_case.append(wall / k)
                        total_steps += k
                        for key in PHASES:
                            phases[key] += prof.get(key, 0.0)
                    t_step = float(np.median(per_case))
                    rows.append(
                        {
                            "kind": "sim",
                            "method": f"{stage} filter {'on' if on else 'off'}",
                            "backend": "daqp" if on else "-",
                            "stage": stage,
                            "filter": on,
                            "n": n,
                            "m": m,
                            "steps": total_steps,
                            "time": {"median": t_step, "min": min(per_case), "max": max(per_case)},
                            "cpu": cpu / total_steps,
                            "phases": {k: v / total_steps for k, v in phases.items()},
                            "rtf": motion.dt / t_step,
                            "rtf_cpu": motion.dt / max(cpu / total_steps, 1e-12),
                        }
                    )
    return rows


def format_sim_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Text table: one line per row, per-step times in microseconds.

    ``step us`` is the median wall time of a step over the cases, ``cpu us`` the process
    CPU time per step (less sensitive to a loaded machine); the phase columns are wall
    time per step; RTF = dt / step time (simulated seconds per second).
    """
    head = (
        f"{'stage':<11}{'filter':>6}{'n':>4}{'m':>4}{'steps':>7}{'step us':>9}{'cpu us':>8}"
        + "".join(f"{k[:9]:>10}" for k in PHASES)
        + f"{'RTF':>8}{'RTF cpu':>8}"
    )
    out = [head, "-" * len(head)]
    for r in rows:
        ph = r["phases"]
        out.append(
            f"{r['stage']:<11}{'on' if r['filter'] else 'off':>6}{r['n']:>4}{r['m']:>4}"
            f"{r['steps']:>7}{1e6 * r['time']['median']:>9.1f}{1e6 * r['cpu']:>8.1f}"
            + "".join(f"{1e6 * ph[k]:>10.1f}" for k in PHASES)
            + f"{r['rtf']:>8.1f}{r['rtf_cpu']:>8.1f}"
        )
    return out
