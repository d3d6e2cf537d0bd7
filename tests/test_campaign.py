"""Monte Carlo campaigns: executors, streaming, resume, aggregation, and real missions."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

from mrs_convex import InvalidInputError
from mrs_convex import campaign as cp

# -- an injectable, deterministic fake mission (module level: it pickles by reference) ----


def fake_generator(seed: int, index: int) -> dict:
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(4, 13))
    survivors = int(rng.integers(1, n))
    return {
        "campaign": {
            "n_robots": n,
            "n_failed": n - survivors,
            "n_survivors": survivors,
            "n_obstacles": int(rng.integers(0, 4)),
            "expected_failure": survivors < 3,
        },
        "x": float(rng.random()),
        "margin": float(rng.normal(0.2, 0.1)),
    }


def fake_runner(spec: dict, safety: bool) -> dict:
    x = spec["x"]
    if x < 0.15:
        raise RuntimeError(f"boom at x={x:.3f}")
    feasible = not spec["campaign"]["expected_failure"]
    shift = 0.0 if safety else -0.15
    margin = spec["margin"] + shift
    return {
        "success": feasible and x > 0.3,
        "failure": None if feasible and x > 0.3 else "trapped",
        "min_clearance": margin,
        "min_boundary": margin / 2,
        "min_balance": float("inf") if x > 0.95 else margin / 3,
        "collision_steps": 0 if margin >= 0 else 3,
        "outside_steps": 0,
        "balance_loss_steps": 0 if safety else int(x * 10),
        "steps": 100,
        "events": {"reached": 2},
    }


def interrupting_runner(spec: dict, safety: bool) -> dict:
    if spec["x"] > 0.6:
        raise KeyboardInterrupt
    return fake_runner(spec, safety)


def deterministic(records):
    return [{k: v for k, v in r.items() if k not in cp.NONDETERMINISTIC_FIELDS} for r in records]


FAKE = {"generator": fake_generator, "runner": fake_runner, "progress": False, "plots": False}


def test_pool_and_inprocess_agree_and_errors_are_recorded(tmp_path):
    a = cp.run_campaign(12, 3, tmp_path / "a", safety="both", workers=2, **FAKE)
    b = cp.run_campaign(12, 3, tmp_path / "b", safety="both", workers=0, **FAKE)
    assert a.ran == b.ran == 24
    assert deterministic(a.records) == deterministic(b.records)
    assert [(r["safety"], r["index"]) for r in a.records] == [
        (s, i) for s in ("on", "off") for i in range(12)
    ]
    errors = [r for r in a.records if r["status"] == "error"]
    expect = [i for i in range(12) if fake_generator(3, i)["x"] < 0.15]
    assert expect, "the seed must produce at least one raising mission"
    assert sorted({r["index"] for r in errors}) == expect
    for r in errors:
        assert r["error"]["type"] == "RuntimeError"
        assert r["error"]["message"].startswith("boom at x=")
        assert r["error"]["package_error"] is False
    # every line on disk is one record, and inf became null (JSON has no inf)
    lines = (tmp_path / "a" / cp.RESULTS_FILE).read_text().splitlines()
    assert len(lines) == 24
    for line in lines:
        json.loads(line)
    assert "Infinity" not in "".join(lines)
    summary = json.loads((tmp_path / "a" / cp.SUMMARY_FILE).read_text())
    assert summary["settings"]["on"]["error"] == len(expect)


def test_resume_skips_done_pairs_and_cuts_a_torn_line(tmp_path):
    out = tmp_path / "c"
    full = cp.run_campaign(8, 11, tmp_path / "ref", safety="on", workers=0, **FAKE)
    cp.run_campaign(8, 11, out, safety="on", workers=0, **FAKE)
    path = out / cp.RESULTS_FILE
    lines = path.read_text().splitlines()
    # keep three records and half of a fourth, as if killed while writing
    path.write_text("\n".join(lines[:3]) + "\n" + lines[3][: len(lines[3]) // 2])
    assert len(cp.load_records(out)) == 3
    again = cp.run_campaign(8, 11, out, safety="on", workers=0, **FAKE)
    assert (again.ran, again.skipped) == (5, 3)
    assert deterministic(again.records) == deterministic(full.records)
    assert len(path.read_text().splitlines()) == 8
    # nothing left to do: a third run runs nothing
    third = cp.run_campaign(8, 11, out, safety="on", workers=0, **FAKE)
    assert (third.ran, third.skipped) == (0, 8)
    # extending the campaign and adding the other setting only runs the new pairs
    more = cp.run_campaign(10, 11, out, safety="both", workers=0, **FAKE)
    assert (more.ran, more.skipped) == (12, 8)


def test_interrupted_campaign_keeps_finished_missions(tmp_path):
    out = tmp_path / "i"
    kw = {**FAKE, "runner": interrupting_runner}
    with pytest.raises(KeyboardInterrupt):
        cp.run_campaign(20, 5, out, safety="on", workers=0, **kw)
    kept = cp.load_records(out)
    first_stop = next(i for i in range(20) if fake_generator(5, i)["x"] > 0.6)
    assert first_stop > 0
    assert sorted(r["index"] for r in kept) == list(range(first_stop))
    done = cp.run_campaign(20, 5, out, safety="on", workers=0, **FAKE)
    assert done.skipped == first_stop and done.ran == 20 - first_stop


def test_resume_refuses_another_seed(tmp_path):
    cp.run_campaign(3, 1, tmp_path, safety="on", workers=0, **FAKE)
    with pytest.raises(InvalidInputError, match="seed"):
        cp.run_campaign(3, 2, tmp_path, safety="on", workers=0, **FAKE)
    fresh = cp.run_campaign(3, 2, tmp_path, safety="on", workers=0, resume=False, **FAKE)
    assert fresh.ran == 3


def test_corrupt_middle_line_is_an_error(tmp_path):
    cp.run_campaign(4, 1, tmp_path, safety="on", workers=0, **FAKE)
    path = tmp_path / cp.RESULTS_FILE
    lines = path.read_text().splitlines()
    lines[1] = "{not json"
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(InvalidInputError, match="line 2"):
        cp.load_records(path)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_missions": 0}, "n_missions"),
        ({"n_missions": 2.5}, "n_missions"),
        ({"seed": -1}, "seed"),
        ({"safety": "maybe"}, "safety"),
        ({"workers": -2}, "workers"),
        ({"workers": True}, "workers"),
        ({"scheduler": ""}, "scheduler"),
        ({"scheduler": 42}, "scheduler"),
    ],
)
def test_bad_arguments_name_themselves(tmp_path, kwargs, name):
    args = {"n_missions": 2, "seed": 0, **kwargs}
    with pytest.raises(InvalidInputError, match=name):
        cp.run_campaign(args.pop("n_missions"), args.pop("seed"), tmp_path, **args, **FAKE)


def test_out_dir_that_is_a_file(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(cp.CampaignError, match="directory"):
        cp.run_campaign(2, 0, f, **FAKE)


def test_missing_dask_extra_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)
    with pytest.raises(cp.CampaignError, match=r"mrs_convex\[dask\]"):
        cp.run_campaign(2, 0, tmp_path, scheduler="tcp://127.0.0.1:1", **FAKE)
    assert not (tmp_path / cp.RESULTS_FILE).exists()


def test_unreachable_scheduler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setattr(cp, "DASK_CONNECT_TIMEOUT", "1s")
    with pytest.raises(cp.CampaignError, match="cannot connect"):
        cp.run_campaign(2, 0, tmp_path, scheduler="tcp://127.0.0.1:9", **FAKE)


def test_summary_counts_by_hand():
    def rec(i, safety, status, **kw):
        base = {
            "index": i,
            "safety": safety,
            "seed": 0,
            "n_robots": 4 + i % 2,
            "expected_failure": False,
            "status": status,
            "success": status == "success",
            "failure": None if status == "success" else "trapped: leg",
            "min_clearance": 0.1,
            "min_boundary": 0.05,
            "min_balance": 0.2,
            "collision_steps": 0,
            "outside_steps": 0,
            "balance_loss_steps": 0,
            "formation_failures": 0,
            "safety_interventions": 0,
            "error": None,
            "wall_time": 1.0,
        }
        base.update(kw)
        return base

    records = [
        rec(0, "on", "success"),
        rec(1, "on", "failure", collision_steps=4, min_clearance=-0.02),
        rec(
            2,
            "on",
            "error",
            error={"type": "SolverError", "package_error": True},
            formation_failures=1,
        ),
        rec(3, "on", "failure", expected_failure=True),
        rec(0, "off", "success", balance_loss_steps=7, min_balance=-0.1, outside_steps=2),
    ]
    s = cp.summarize(records)["settings"]
    on, off = s["on"], s["off"]
    assert (on["missions"], on["success"], on["failure"], on["error"]) == (4, 1, 2, 1)
    assert on["success_rate"] == pytest.approx(0.25)
    assert on["feasible_missions"] == 3
    assert on["feasible_success_rate"] == pytest.approx(1 / 3)
    assert on["expected_failures"] == {"missions": 1, "failed_cleanly": 1, "succeeded": 0}
    assert on["collisions"] == {"missions": 1, "steps": 4}
    assert on["min_clearance"]["min"] == pytest.approx(-0.02)
    assert on["formation_failures"] == {"missions": 1, "total": 1}
    assert on["error_types"] == {"SolverError": 1}
    assert on["failure_reasons"] == {"trapped": 2}
    assert on["success_by_robots"] == {
        "4": {"missions": 2, "success": 1, "rate": 0.5},
        "5": {"missions": 2, "success": 0, "rate": 0.0},
    }
    assert on["wall_time"]["total"] == pytest.approx(4.0)
    assert off["balance_losses"] == {"missions": 1, "steps": 7}
    assert off["outside_object"] == {"missions": 1, "steps": 2}
    assert off["min_balance"]["min"] == pytest.approx(-0.1)
    table = cp.format_summary({"settings": s})
    assert "safety on" in table and "safety off" in table
    assert "1/4" in table  # collisions on: 1 mission, 4 steps


def test_plots_are_written(tmp_path):
    res = cp.run_campaign(
        10,
        2,
        tmp_path,
        safety="both",
        workers=0,
        progress=False,
        generator=fake_generator,
        runner=fake_runner,
        plots=True,
    )
    assert sorted(p.name for p in res.plots) == ["margins.png", "success_by_robots.png"]
    for p in res.plots:
        assert p.stat().st_size > 1000
