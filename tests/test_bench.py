"""``mrs-convex bench``: the quick formation benchmark runs and reports every field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mrs_convex import bench
from mrs_convex.cli import main


def test_bench_formation_quick_json_and_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_json = tmp_path / "bench.json"
    out_png = tmp_path / "bench.png"
    # --quick with smaller sizes / one instance keeps the test short (no timing asserted)
    rc = main(["bench", "formation", "--quick", "--sizes", "3,5", "--instances", "1",
               "--json", str(out_json), "--plot", str(out_png)])  # fmt: skip
    assert rc == 0
    table = capsys.readouterr().out
    assert "scp quality" in table and "slsqp x30" in table
    report = json.loads(out_json.read_text())
    assert report["kind"] == "formation" and report["quick"] is True
    rows = report["rows"]
    methods = {r["method"] for r in rows}
    assert {"slsqp x1", "slsqp x30", "scp quality", "scp x1 qpsolvers:daqp"} <= methods
    assert any(m.startswith("scp x1 cvxpy:") for m in methods)
    assert {r["n"] for r in rows} == {3, 5}
    keys = ("method", "backend", "n", "time", "build", "solve", "overhead", "iterations")
    keys += ("ratio", "ratio_ge_0999", "feasible_rate", "failures")
    for r in rows:
        for key in keys:
            assert key in r, key
        assert set(r["time"]) == {"median", "min", "max", "iqr"}
        assert r["feasible_rate"] == 1.0
        assert 0 < r["ratio"]["min"] <= r["ratio"]["max"] <= 1.0 + 1e-12
        assert r["time"]["min"] <= r["time"]["median"] <= r["time"]["max"]
    # the best objective on each instance is attained by some method
    for n in (3, 5):
        assert max(r["ratio"]["max"] for r in rows if r["n"] == n) == pytest.approx(1.0)
    assert out_png.read_bytes()[:4] == b"\x89PNG"


def test_bench_safety_is_optional_and_kinds_checked() -> None:
    with pytest.raises(ValueError, match="bench kind must be one of"):
        bench.run("everything")
    with pytest.raises(ValueError, match="instances must be positive"):
        bench.run("formation", instances=0)
    report = {"kind": "safety", "rows": [], "notes": ["x"]}
    assert "note: x" in bench.format_table(report)


def test_bench_renders_foreign_rows() -> None:
    # rows of another benchmark (e.g. bench.safety) share the table and plot machinery
    row = {"kind": "safety", "method": "daqp", "backend": "qpsolvers:daqp", "n": 8,
           "time": {"median": 1e-4, "min": 5e-5, "max": 2e-4, "iqr": 1e-5},
           "ratio": {"median": 1.0, "min": 1.0, "max": 1.0, "iqr": 0.0},
           "verified_rate": 1.0, "failures": []}  # fmt: skip
    report = {"kind": "safety", "rows": [row, {**row, "n": 16}], "notes": []}
    text = bench.format_table(report)
    assert "safety" in text and "0.10" in text  # 1e-4 s shown as 0.10 ms
    fig = bench.plot_report(report)
    assert len(fig.axes[0].lines) == 1


def test_bench_formation_references_certified_ipopt_and_agreement() -> None:
    # issue 17: the global reference (ratio to the certified optimum), the IPOPT peer
    # and issue 14.9: how often SCP and SLSQP from the same start agree
    report = bench.run(
        "formation", sizes=[4], instances=2,
        methods=["slsqp x1", "scp x1 qpsolvers:daqp", "scp quality", "ipopt", "global"],
    )  # fmt: skip
    table = bench.format_table(report)
    assert "to certified optimum" in table and "same start as slsqp x1" in table
    rows = {r["method"]: r for r in report["rows"]}
    assert set(rows) == {"slsqp x1", "scp x1 qpsolvers:daqp", "scp quality", "ipopt x30", "global"}
    glob = rows["global"]
    assert glob["closed_rate"] == 1.0 and glob["gap"]["max"] <= 1e-6
    for r in rows.values():
        assert r["certified_instances"] == 2
        assert r["ratio_certified"]["max"] <= 1.0 + 1e-6
        assert r["ratio_ipopt"]["min"] > 0.5
    assert rows["scp quality"]["ratio_certified"]["min"] >= 1.0 - 1e-6
    agree = rows["scp x1 qpsolvers:daqp"]["same_start_vs_slsqp"]
    assert agree["instances"] == 2 and 0.0 <= agree["agree"] <= 1.0
    assert agree["scp_higher"] + agree["slsqp_higher"] == round(2 * (1 - agree["agree"]))
    with pytest.raises(ValueError, match="no formation method matches"):
        bench.run("formation", sizes=[4], instances=1, methods=["nonsense"])


def test_bench_physics_times_a_replay_against_the_engine(tmp_path) -> None:
    pytest.importorskip("mujoco")
    from mrs_convex.bench.physics import bench_physics, format_physics, physics_case

    rec = physics_case(4, 0.5)
    # a cycloid: from rest to rest, peak acceleration 2.5 m/s^2
    x = rec.robots[:, 0, 0]
    a = np.diff(x, 2) / 0.002**2
    assert np.max(np.abs(a)) == pytest.approx(2.5, rel=0.01)
    assert x[1] - x[0] < 1e-6 and x[-1] - x[-2] < 1e-5
    report = bench_physics([4], length=0.5)
    (row,) = report["rows"]
    assert row["verdict"] == "holds" and row["max_slip_mm"] < 10
    assert row["physics_steps"] >= 4 * (row["samples"] - 1)
    assert row["engine_us"] > 0 and row["overhead"] > 0 and row["wall"] > 0
    assert "overhead" in format_physics(report)
