"""Benchmark of the physics replay: ``mrs-convex bench physics``.

Times :func:`mrs_convex.physics.replay` on seeded transport legs, per robot count n: a
regular 12-gon slab (circumradius 0.45 n m, as :func:`mrs_convex.bench.sim.sim_case`)
on n robots in a ring, carried ``length`` metres along a cycloidal (rest-to-rest)
profile with peak acceleration 2.5 m/s^2, sampled every 2 ms as the kinematic kernel
logs it. Per case:

* ``wall`` and ``cpu`` -- the whole replay (scene build, settling, stepping, measuring), s;
* ``per_step`` -- wall time per physics step (0.5 ms of simulated time), µs;
* ``engine`` -- wall time per step of MuJoCo alone on the same scene (``mj_step`` with
  ``nstep``, robots at rest under the slab): the floor a replay can reach, µs;
* ``overhead`` -- ``per_step / engine``: what the replay adds to the engine's own step
  (set points, recording, measuring);
* ``realtime`` -- simulated seconds per wall second.

Benchmark, not a test: times depend on the machine and its load (give ``--json`` to keep
the numbers; the ratio ``overhead`` is the comparable one).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..exceptions import InvalidInputError
from ..geometry import ConvexPolygon

__all__ = ["DEFAULT_ROBOTS", "bench_physics", "format_physics", "physics_case"]

DEFAULT_ROBOTS = (4, 8, 12)
_DT = 0.002  # s, the kernel's logging step
_A_PEAK = 2.5  # m/s^2, within eta mu g (PHYSICS.md: holds)


def physics_case(n: int, length: float = 10.0) -> Any:
    """A one-stage :class:`~mrs_convex.physics.record.MotionRecord`: n robots carry a slab.

    The leg is the cycloid x(t) = L (t / T - sin(2 pi t / T) / (2 pi)) with T chosen so
    that the peak acceleration 2 pi L / T^2 is 2.5 m/s^2 (rest to rest).
    """
    from ..physics import MotionRecord

    if n < 3 or not math.isfinite(length) or length <= 0:
        raise InvalidInputError(
            f"a physics case needs n >= 3 robots and length > 0, got {n}, {length}"
        )
    big_r = 0.45 * max(n, 4)
    ang = np.linspace(0.0, 2 * math.pi, 12, endpoint=False)
    poly = ConvexPolygon(np.c_[big_r * np.cos(ang), big_r * np.sin(ang)])
    phi = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    ring = 0.6 * big_r * np.c_[np.cos(phi), np.sin(phi)]
    duration = math.sqrt(2 * math.pi * length / _A_PEAK)
    t = np.arange(0.0, duration + 1e-12, _DT)
    s = t / duration
    x = length * (s - np.sin(2 * math.pi * s) / (2 * math.pi))
    robots = ring[None, :, :] + np.c_[x, np.zeros_like(x)][:, None, :]
    return MotionRecord.single(t, robots, poly, label=f"cycloid {length:g} m, n = {n}")


def bench_physics(
    sizes: Sequence[int] | None = None, *, quick: bool = False, length: float | None = None
) -> dict[str, Any]:
    """Replay each case once and time it (module docstring); returns the report."""
    from ..physics import SlabScene, replay, require_mujoco

    mujoco = require_mujoco()
    ns = tuple(sizes) if sizes else ((4, 8) if quick else DEFAULT_ROBOTS)
    leg = length if length is not None else (2.0 if quick else 10.0)
    rows = []
    for n in ns:
        rec = physics_case(int(n), leg)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        rep = replay(rec)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        scene = SlabScene(rec.polygon, rec.n, rec.r)
        scene.reset(rec.carried[0], rec.robots[0], rec.state[0])
        scene.data.ctrl[:] = scene.servo_targets(rec.robots[0], rec.robots[0], rec.state[0], 1)[0]
        k = 4000 if quick else 20000
        e0 = time.perf_counter()
        mujoco.mj_step(scene.model, scene.data, nstep=k)
        engine = (time.perf_counter() - e0) / k
        per_step = wall / rep.physics_steps
        rows.append(
            {
                "kind": "physics",
                "n": int(n),
                "samples": int(rec.t.shape[0]),
                "physics_steps": int(rep.physics_steps),
                "simulated": float(rec.duration),
                "wall": wall,
                "cpu": cpu,
                "per_step_us": per_step * 1e6,
                "engine_us": engine * 1e6,
                "overhead": per_step / engine,
                "realtime": float(rec.duration) / wall,
                "verdict": rep.verdict,
                "max_slip_mm": rep.max_slip * 1e3,
            }
        )
    return {
        "kind": "physics",
        "sizes": list(ns),
        "length": leg,
        "quick": quick,
        "rows": rows,
        "mujoco": str(mujoco.__version__),
        "load": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


def format_physics(report: dict[str, Any]) -> str:
    """The report as a text table."""
    lines = [
        f"physics replay (MuJoCo {report['mujoco']}), cycloidal leg {report['length']:g} m, "
        f"load average {report['load']:.1f}"
        if report.get("load") is not None
        else "",
        f"{'n':>4} {'samples':>8} {'steps':>8} {'sim s':>7} {'wall s':>7} {'cpu s':>7} "
        f"{'us/step':>8} {'engine':>8} {'overhead':>8} {'x real':>7}  verdict",
    ]
    for r in report["rows"]:
        lines.append(
            f"{r['n']:4d} {r['samples']:8d} {r['physics_steps']:8d} {r['simulated']:7.2f} "
            f"{r['wall']:7.2f} {r['cpu']:7.2f} {r['per_step_us']:8.1f} {r['engine_us']:8.1f} "
            f"{r['overhead']:8.2f} {r['realtime']:7.2f}  {r['verdict']} "
            f"(slip {r['max_slip_mm']:.2f} mm)"
        )
    return "\n".join(line for line in lines if line)
