"""``mrs-convex campaign --scheduler ADDRESS`` against a real, separately started Dask cluster.

The test does what a user does: start ``dask scheduler`` and ``dask worker`` as their own
processes on 127.0.0.1, run the command line (its own process too) against the address,
and compare every mission's record with the local process pool's. The cluster processes
are started in their own process groups and killed by group id in a finalizer, also
when the test fails.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mrs_convex import campaign as cp

pytest.importorskip("distributed")  # the dask extra is part of .[test]: runs in CI

ROOT = Path(__file__).resolve().parents[1]


def _env() -> dict[str, str]:
    """This checkout's package first on the path (workers unpickle tasks by reference)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("DASK_SCHEDULER_ADDRESS", None)
    return env


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for_port(port: int, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"dask scheduler exited with code {proc.returncode}")
        with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), 0.2):
            return
        time.sleep(0.1)
    raise RuntimeError(f"dask scheduler did not listen on port {port} within {timeout} s")


def _kill_group(proc: subprocess.Popen) -> None:
    """SIGTERM the process group of ``proc`` (its own session), then SIGKILL if needed."""
    if proc.poll() is not None:
        return
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)  # start_new_session: pgid == pid
        try:
            proc.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            continue


@pytest.fixture
def dask_cluster(request, tmp_path):
    """A ``dask scheduler`` and a ``dask worker`` (2 processes x 1 thread), as processes."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    logs = tmp_path / "cluster-logs"
    logs.mkdir()
    procs: list[subprocess.Popen] = []

    def stop() -> None:
        for proc in reversed(procs):
            _kill_group(proc)

    request.addfinalizer(stop)  # registered before anything starts: runs on any failure

    def start(args: list[str], name: str) -> subprocess.Popen:
        proc = subprocess.Popen(
            [sys.executable, "-m", *args],
            env=_env(),
            cwd=tmp_path,
            stdout=(logs / f"{name}.out").open("wb"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        procs.append(proc)
        return proc

    scheduler = start(
        [
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--no-dashboard",
        ],
        "scheduler",
    )
    _wait_for_port(port, scheduler, 30.0)
    start(
        [
            "distributed.cli.dask_worker",
            address,
            "--nworkers",
            "2",
            "--nthreads",
            "1",
            "--no-dashboard",
            "--local-directory",
            str(tmp_path / "dask-worker-space"),
        ],
        "worker",
    )
    return {"address": address, "procs": procs, "logs": logs}


def test_cli_campaign_on_a_standalone_cluster_gives_the_pool_results(dask_cluster, tmp_path):
    pool = cp.run_campaign(
        3, 7, tmp_path / "pool", safety="on", workers=2, progress=False, plots=False
    )
    out = tmp_path / "dask"
    cmd = [
        sys.executable,
        "-m",
        "mrs_convex.cli",
        "campaign",
        "--missions",
        "3",
        "--seed",
        "7",
        "--safety",
        "on",
        "--scheduler",
        dask_cluster["address"],
        "--out",
        str(out),
        "--no-progress",
        "--no-plots",
    ]
    run = subprocess.run(cmd, env=_env(), cwd=tmp_path, capture_output=True, text=True, timeout=120)
    logs = "\n".join(p.read_text(errors="replace") for p in dask_cluster["logs"].iterdir())
    assert run.returncode == 0, f"{run.stdout}\n{run.stderr}\n--- cluster ---\n{logs}"
    assert "Traceback" not in run.stderr
    assert "ran 3, resumed 0" in run.stdout
    got = sorted(cp.load_records(out), key=lambda r: r["index"])
    want = sorted(pool.records, key=lambda r: r["index"])

    def det(rs):
        return [{k: v for k, v in r.items() if k not in cp.NONDETERMINISTIC_FIELDS} for r in rs]

    assert det(got) == det(want)
    assert len(got) == 3
    # the missions ran in the worker processes started above (their process group)
    assert all(p.poll() is None for p in dask_cluster["procs"]), "cluster died during the run"
    worker_group = dask_cluster["procs"][1].pid
    assert {os.getpgid(r["worker"]) for r in got} == {worker_group}
