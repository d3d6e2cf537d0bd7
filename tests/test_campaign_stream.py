"""Campaigns stream: lazy tasks, a bounded number in flight, Ctrl-C stops at once.

``mrs-convex campaign --missions 100000000`` used to build the whole task list before the
first mission (a ``MemoryError`` under a 3 GB address-space limit); here it runs real
missions under a 2 GB limit, is interrupted like Ctrl-C, and resumes without rerunning
what it finished.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from test_campaign import FAKE, deterministic, fake_generator, fake_runner

from mrs_convex import campaign as cp

ROOT = Path(__file__).resolve().parents[1]
HUGE = 100_000_000  # 10^8 tasks as a list: > 20 GB of MissionTask objects
LIMIT = 2 * 2**30  # RLIMIT_AS of the campaign process (its pool worker inherits it)


def _limited() -> None:  # runs in the child before exec
    import resource

    resource.setrlimit(resource.RLIMIT_AS, (LIMIT, LIMIT))


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    # a predictable address space on any machine: one BLAS thread, few malloc arenas
    env["OPENBLAS_NUM_THREADS"] = env["OMP_NUM_THREADS"] = env["MALLOC_ARENA_MAX"] = "1"
    return env


def _lines(path: Path) -> int:
    if not path.exists():
        return 0
    return path.read_bytes().count(b"\n")


@pytest.fixture
def launch(request):
    """Start ``mrs-convex campaign`` in its own process group; kill the group at the end."""
    procs: list[subprocess.Popen] = []

    def stop() -> None:
        for p in procs:
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=10)

    request.addfinalizer(stop)

    def start(out: Path) -> subprocess.Popen:
        cmd = [sys.executable, "-m", "mrs_convex.cli", "campaign", "--missions", str(HUGE)]
        cmd += ["--seed", "1", "--workers", "1", "--safety", "on", "--out", str(out)]
        cmd += ["--no-progress", "--no-plots"]
        p = subprocess.Popen(
            cmd,
            env=_env(),
            preexec_fn=_limited,
            start_new_session=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        procs.append(p)
        return p

    return start


def _run_until(p: subprocess.Popen, results: Path, lines: int, timeout: float = 90.0) -> None:
    """Wait for ``lines`` records, then interrupt the process group like Ctrl-C."""
    deadline = time.monotonic() + timeout
    while _lines(results) < lines:
        if p.poll() is not None:
            out, err = p.communicate()
            pytest.fail(f"campaign exited early with {p.returncode}:\n{out}\n{err}")
        if time.monotonic() > deadline:
            pytest.fail(f"fewer than {lines} records after {timeout} s")
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGINT)


def test_huge_campaign_starts_under_a_memory_limit_and_stops_on_ctrl_c(tmp_path, launch):
    out = tmp_path / "huge"
    results = out / cp.RESULTS_FILE
    p = launch(out)
    _run_until(p, results, 2)
    t0 = time.monotonic()
    stdout, stderr = p.communicate(timeout=30)
    stopped = time.monotonic() - t0
    assert p.returncode == 130, f"{stdout}\n{stderr}"
    assert "interrupted" in stderr and "resume" in stderr
    assert "Traceback" not in stderr and "MemoryError" not in stderr
    assert stopped < 10, f"took {stopped:.1f} s to stop"  # workers are terminated, not awaited
    first = [json.loads(line) for line in results.read_text().splitlines()]  # whole lines
    assert len(first) >= 2
    assert [r["index"] for r in first] == list(range(len(first)))  # index order, one worker
    assert all(r["status"] in ("success", "failure") for r in first), first
    # the same command resumes: the next missions run, none of the finished ones again
    p = launch(out)
    _run_until(p, results, len(first) + 1)
    _, stderr = p.communicate(timeout=30)
    assert p.returncode == 130 and "Traceback" not in stderr
    again = cp.load_records(out)
    assert [r["index"] for r in again] == list(range(len(again)))
    assert len(again) > len(first)
    assert again[: len(first)] == first


def _counted(tasks, state):
    for t in tasks:
        state["drawn"] += 1
        yield t


@pytest.mark.parametrize(("workers", "limit"), [(2, 3), (1, 1)])
def test_pool_keeps_at_most_max_in_flight_tasks(workers, limit):
    settings = ("on", "off")
    done = {s: cp.np.zeros(0, dtype=cp.np.int64) for s in settings}
    state = {"drawn": 0}
    tasks = cp._pending_tasks(3, 10, settings, done, fake_generator, fake_runner, None)
    got = []
    for rec in cp._iter_local(_counted(tasks, state), workers, limit):
        got.append(rec)
        # every record was yielded after at most `limit` tasks were taken from the stream
        assert state["drawn"] - (len(got) - 1) <= limit
    assert state["drawn"] == len(got) == 20
    assert sorted((r["index"], r["safety"]) for r in got) == sorted(
        (i, s) for i in range(10) for s in settings
    )


def test_pending_tasks_skip_done_pairs_lazily():
    done = {"on": cp.np.array([0, 1, 5], dtype=cp.np.int64), "off": cp.np.array([1])}
    tasks = cp._pending_tasks(0, HUGE, ("on", "off"), done, fake_generator, fake_runner, None)
    first = [(t.index, t.safety) for t in (next(tasks) for _ in range(8))]
    expect = [(0, "off"), (2, "on"), (2, "off"), (3, "on"), (3, "off"), (4, "on")]
    assert first == [*expect, (4, "off"), (5, "off")]


def test_dask_backend_bounds_futures_and_needs_no_default_client():
    distributed = pytest.importorskip("dask.distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, processes=False, threads_per_worker=2, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster, set_as_default=False) as client,
    ):
        with pytest.raises(ValueError, match="No clients found"):
            distributed.default_client()  # nothing in this process is the default
        settings = ("on",)
        done = {"on": cp.np.zeros(0, dtype=cp.np.int64)}
        state = {"drawn": 0}
        tasks = cp._pending_tasks(3, 12, settings, done, fake_generator, fake_runner, None)
        got = []
        for rec in cp._iter_dask(_counted(tasks, state), client, False, 4):
            got.append(rec)
            assert state["drawn"] - (len(got) - 1) <= 4
    assert sorted(r["index"] for r in got) == list(range(12))
    local = [cp.evaluate_mission(cp.MissionTask(3, i, "on", fake_generator, fake_runner, None))
             for i in range(12)]  # fmt: skip
    assert deterministic(sorted(got, key=lambda r: r["index"])) == deterministic(local)


def test_summary_streams_the_file_and_matches_summarize(tmp_path):
    res = cp.run_campaign(30, 2, tmp_path, safety="both", workers=0, **FAKE)
    recs = cp.load_records(tmp_path)
    assert res.summary["settings"] == cp.summarize(recs)["settings"]
    assert res.summary["settings"] == cp.summarize(cp.iter_records(tmp_path))["settings"]
    order = ("on", "off")
    assert res.records == sorted(recs, key=lambda r: (order.index(r["safety"]), r["index"]))
    # a later line for a pair replaces the earlier one (as a rerun after a dead worker)
    ok = next(r for r in recs if r["status"] == "success" and r["safety"] == "on")
    with (tmp_path / cp.RESULTS_FILE).open("a") as fh:
        fh.write(json.dumps({**ok, "status": "failure", "success": False}) + "\n")
    again = cp.run_campaign(30, 2, tmp_path, safety="both", workers=0, **FAKE)
    assert (again.ran, again.skipped) == (0, 60)
    on, before = again.summary["settings"]["on"], res.summary["settings"]["on"]
    assert on["missions"] == before["missions"] == 30
    assert (on["success"], on["failure"]) == (before["success"] - 1, before["failure"] + 1)
    assert again.summary["settings"] == cp.summarize(cp.load_records(tmp_path))["settings"]


def test_run_campaign_with_a_scheduler_address_and_no_client_in_the_process(tmp_path):
    """The issue's API reproducer: ``scheduler=<LocalCluster>.scheduler_address``."""
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(
        n_workers=1, processes=False, threads_per_worker=2, dashboard_address=None
    ) as cluster:
        res = cp.run_campaign(
            8, 3, tmp_path / "d", safety="both", scheduler=cluster.scheduler_address, **FAKE
        )
    ref = cp.run_campaign(8, 3, tmp_path / "l", safety="both", workers=0, **FAKE)
    assert res.ran == 16 and res.summary["campaign"]["backend"] == "dask"
    assert deterministic(res.records) == deterministic(ref.records)
    assert res.summary["settings"] == {
        s: {**v, "wall_time": res.summary["settings"][s]["wall_time"]}
        for s, v in ref.summary["settings"].items()
    }
