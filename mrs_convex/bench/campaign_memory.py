"""Benchmark: peak memory of a campaign against its number of missions.

``mrs-convex bench campaign-memory`` runs :func:`mrs_convex.campaign.run_campaign` with a
trivial injected mission (:func:`trivial_generator`, :func:`trivial_runner`: no
simulation, so 10^5 missions take seconds) at each size, every size in a fresh Python
process, and reports

* ``heap_peak``: the peak of Python allocations during ``run_campaign``
  (:mod:`tracemalloc`), bytes;
* ``rss_peak`` and ``rss_start``: the process's peak resident set size
  (``getrusage``) and its size just before the run, bytes;
* ``per_mission``: ``heap_peak / missions``, bytes;
* ``task_list``: for comparison, the allocations of the ``MissionTask`` list the
  campaign built up front before it streamed (measured for the same size, not run).

A campaign whose memory is flat in the number of missions has ``heap_peak`` nearly
constant: what remains per finished mission is the resume ledger (10 bytes per line of
``results.jsonl``) and the four values behind the summary's percentiles (32 bytes).
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from typing import Any

from ..exceptions import InvalidInputError

__all__ = [
    "bench_campaign_memory",
    "format_campaign_memory",
    "measure",
    "trivial_generator",
    "trivial_runner",
]

log = logging.getLogger(__name__)

DEFAULT_SIZES = (1_000, 100_000)
QUICK_SIZES = (1_000, 10_000)


def trivial_generator(seed: int, index: int) -> dict[str, Any]:
    """A mission spec without a mission: its campaign fields only (deterministic)."""
    n = 4 + (seed + index) % 9
    return {
        "campaign": {
            "n_robots": n,
            "n_failed": 1,
            "n_survivors": n - 1,
            "n_obstacles": index % 4,
            "expected_failure": False,
        }
    }


def trivial_runner(spec: dict[str, Any], safety: bool) -> dict[str, Any]:
    """Metrics of a mission that was not simulated (shaped like the real runner's)."""
    n = int(spec["campaign"]["n_robots"])
    return {
        "success": n % 5 != 0,
        "failure": None if n % 5 else "trapped: local minimum",
        "min_clearance": 0.05 * n,
        "min_boundary": 0.01 * n,
        "min_balance": 0.02 * n,
        "steps": 1000 + n,
        "sim_time": 4.0,
        "events": {"reached": 2},
    }


def measure(n_missions: int, workers: int = 0) -> dict[str, Any]:
    """Run one trivial campaign of ``n_missions`` in this process and measure it.

    Parameters
    ----------
    n_missions
        Number of missions (safety ``"on"`` only).
    workers
        Process-pool size (0: in this process, which is what ``heap_peak`` sees).

    Returns
    -------
    dict
        ``missions``, ``heap_peak``, ``rss_start``, ``rss_peak``, ``per_mission``,
        ``task_list`` (bytes) and ``wall`` (s).
    """
    import resource
    import time
    import tracemalloc

    from .. import campaign

    def rss() -> int:  # ru_maxrss is in kB on Linux
        return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024

    with tempfile.TemporaryDirectory(prefix="mrs-campaign-memory-") as tmp:
        rss_start = rss()
        tracemalloc.start()
        t0 = time.perf_counter()
        result = campaign.run_campaign(
            n_missions,
            0,
            tmp,
            safety="on",
            workers=workers,
            generator=trivial_generator,
            runner=trivial_runner,
            progress=False,
            plots=False,
        )
        wall = time.perf_counter() - t0
        _, heap_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rss_peak = rss()
        if result.ran != n_missions:
            raise RuntimeError(f"campaign ran {result.ran} of {n_missions} missions")
    # what the pre-streaming code allocated before the first mission: the task list
    tracemalloc.start()
    tasks = [
        campaign.MissionTask(0, i, "on", trivial_generator, trivial_runner)
        for i in range(n_missions)
    ]
    _, task_list = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    del tasks
    return {
        "missions": n_missions,
        "heap_peak": heap_peak,
        "rss_start": rss_start,
        "rss_peak": rss_peak,
        "per_mission": heap_peak / n_missions,
        "task_list": task_list,
        "wall": wall,
    }


def bench_campaign_memory(
    sizes: Sequence[int] | None = None, quick: bool = False, workers: int = 0
) -> dict[str, Any]:
    """Measure :func:`measure` at each size, each in a fresh Python process.

    Parameters
    ----------
    sizes
        Mission counts; default 10^3 and 10^5 (``quick``: 10^3 and 10^4).
    quick
        Smaller default sizes.
    workers
        Process-pool size of the measured campaigns (0: in-process).

    Returns
    -------
    dict
        ``{"kind": "campaign-memory", "rows": [...], "environment": {...}}``.
    """
    sizes = list(sizes) if sizes else list(QUICK_SIZES if quick else DEFAULT_SIZES)
    if any(int(n) < 1 for n in sizes):
        raise InvalidInputError(f"sizes must be positive mission counts, got {sizes!r}")
    rows = []
    for n in sizes:
        log.info("bench campaign-memory: %d missions", n)
        code = (
            "import json, sys\n"
            "from mrs_convex.bench.campaign_memory import measure\n"
            f"sys.stdout.write(json.dumps(measure({int(n)}, {int(workers)})))\n"
        )
        run = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=False
        )
        if run.returncode != 0:
            raise RuntimeError(f"campaign-memory child ({n} missions) failed:\n{run.stderr}")
        rows.append(json.loads(run.stdout.strip().splitlines()[-1]))
    import platform

    return {
        "kind": "campaign-memory",
        "sizes": sizes,
        "workers": workers,
        "rows": rows,
        "environment": {"python": platform.python_version(), "machine": platform.machine()},
    }


def format_campaign_memory(report: dict[str, Any]) -> str:
    """The report as a text table (MB = 2^20 bytes)."""

    def mb(x: float) -> str:
        return f"{x / 2**20:.1f}"

    head = (
        f"{'missions':>10} {'heap peak MB':>13} {'B/mission':>10} {'RSS start MB':>13} "
        f"{'RSS peak MB':>12} {'task list MB':>13} {'wall s':>8}"
    )
    lines = [head, "-" * len(head)]
    for r in report["rows"]:
        lines.append(
            f"{r['missions']:>10} {mb(r['heap_peak']):>13} {r['per_mission']:>10.1f} "
            f"{mb(r['rss_start']):>13} {mb(r['rss_peak']):>12} {mb(r['task_list']):>13} "
            f"{r['wall']:>8.2f}"
        )
    lines.append(
        "  heap peak: Python allocations during run_campaign (tracemalloc); task list: "
        "what the pre-streaming campaign allocated before its first mission"
    )
    return "\n".join(lines)
