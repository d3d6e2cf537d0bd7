"""Run figure builders, save their PNGs, and write ``events.json`` and ``report.md``.

Everything lands in the output folder atomically: each file is written beside its final
name and moved into place with :func:`os.replace`, so a reader never sees half a file.
A run of some figures (``--only``) updates their entries of an existing ``events.json``
and keeps the others, so the report always covers every figure.
"""

from __future__ import annotations

import json
import logging
import sys
import time
import traceback
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from mrs_convex.fileio import atomic_path, write_atomic
from mrs_convex.util import jsonable

from .context import Context
from .registry import REPORTED_EVENT_KINDS, FigureResult, FigureSpec, NotBuilt, all_specs

__all__ = ["RunSummary", "event_dict", "run_figures", "schedule", "write_atomic"]

log = logging.getLogger(__name__)

#: Resolution of the saved PNGs.
DPI = 110


@dataclass
class RunSummary:
    """Outcome of one run.

    Attributes
    ----------
    entries
        ``{key: events.json entry}`` of the figures run now.
    total_time
        Wall time of the run, s.
    out_dir
        Where everything was written.
    """

    entries: dict[str, dict[str, Any]] = field(default_factory=dict)
    total_time: float = 0.0
    out_dir: Path = Path()

    @property
    def failed(self) -> list[str]:
        """Keys of the figures run now that were not built or whose checks failed."""
        return [k for k, e in self.entries.items() if not e["passed"]]

    @property
    def ok(self) -> bool:
        """True when every figure run now was built and all its checks held."""
        return not self.failed


def _jsonable(value: Any) -> Any:
    """The package's JSON sanitiser, floats to 6 digits (the report's resolution)."""
    return jsonable(value, digits=6)


def event_dict(event: Any) -> dict[str, Any]:
    """``{"kind", "robot", "t", "by"}`` of an :class:`~mrs_convex.events.Event` or dict."""
    if isinstance(event, dict):
        kind, robot, t, by = event["kind"], event["robot"], event["t"], event.get("by", ())
    else:
        kind, robot, t, by = event.kind, event.robot, event.t, event.by
    if isinstance(robot, np.integer):
        robot = int(robot)
    return {"kind": str(kind), "robot": robot, "t": round(float(t), 4), "by": list(by)}


def _save_png(result: FigureResult, path: Path) -> None:
    fig = result.figure
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format="png", dpi=DPI)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def _build_one(spec: FigureSpec, ctx: Context) -> dict[str, Any]:
    entry = _failed_entry(spec, None)
    t0 = time.perf_counter()
    try:
        if spec.builder is None:
            raise NotBuilt("no builder registered (its stage is not reproduced yet)")
        result = spec.builder(ctx)
        if not isinstance(result, FigureResult):
            raise TypeError(f"builder returned {type(result).__name__}, not FigureResult")
        image = ctx.out_dir / f"{spec.key}.png"
        _save_png(result, image)
    except NotBuilt as exc:
        entry["reason"] = str(exc)
    except Exception as exc:  # a broken builder is reported, and fails the run
        log.error("building %s failed:\n%s", spec.key, traceback.format_exc())
        entry["reason"] = f"error: {type(exc).__name__}: {exc}"
    else:
        entry["status"] = "built"
        entry["image"] = image.name
        entry["scenario"] = result.scenario or spec.scenario
        entry["events"] = [
            event_dict(e)
            for e in result.events
            if (e["kind"] if isinstance(e, dict) else e.kind) in REPORTED_EVENT_KINDS
        ]
        entry["checks"] = result.checks.as_bools()
        entry["check_details"] = result.checks.details
        entry["passed"] = result.checks.passed
        if result.order is not None:
            entry["order"] = [int(i) for i in result.order]
        if result.travel is not None:
            entry["travel"] = {str(int(k)): round(float(v), 4) for k, v in result.travel.items()}
        if result.metrics:
            entry["metrics"] = _jsonable(result.metrics)
    entry["time_s"] = round(time.perf_counter() - t0, 3)
    return entry


def _load_previous(path: Path) -> dict[str, dict[str, Any]]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _build_group(specs: list[FigureSpec], out_dir: str) -> list[tuple[str, dict[str, Any]]]:
    """Build one group of figures in this process (a worker of a parallel run)."""
    import matplotlib

    matplotlib.use("Agg")
    ctx = Context(out_dir=Path(out_dir))
    return [(spec.key, _build_one(spec, ctx)) for spec in specs]


def schedule(groups: list[list[FigureSpec]]) -> list[list[FigureSpec]]:
    """The groups in the order a parallel run starts them: largest total cost first.

    Longest first keeps the workers busy (a long build started last would run alone);
    :attr:`FigureSpec.cost` is 1 per figure unless a builder says it is longer. Ties
    keep their order (the sort is stable).
    """
    return sorted(groups, key=lambda g: sum(s.cost for s in g), reverse=True)


def _groups(specs: list[FigureSpec]) -> list[list[FigureSpec]]:
    groups: dict[str, list[FigureSpec]] = {}
    for spec in specs:
        groups.setdefault(spec.group_key, []).append(spec)
    return list(groups.values())


def run_figures(
    specs: list[FigureSpec] | None = None,
    out_dir: Path | str = "paper_repro/out",
    *,
    progress: bool = True,
    jobs: int = 1,
) -> RunSummary:
    """Build ``specs`` (default: every figure) into ``out_dir``; write events.json, report.md.

    Parameters
    ----------
    specs
        Figures to build, from :func:`~paper_repro.registry.all_specs` or
        :func:`~paper_repro.registry.resolve_names`.
    out_dir
        Output folder (created if missing).
    progress
        Show a tqdm progress bar on stderr.
    jobs
        Worker processes. 1 builds everything here, in order; more builds the figure
        groups (:attr:`FigureSpec.group_key`) in a process pool.
    """
    import matplotlib

    matplotlib.use("Agg")
    from tqdm import tqdm

    specs = all_specs() if specs is None else specs
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = RunSummary(out_dir=out)
    t0 = time.perf_counter()
    built: dict[str, dict[str, Any]] = {}
    bar = tqdm(
        total=len(specs), file=sys.stderr, disable=not progress, unit="fig", dynamic_ncols=True
    )
    groups = _groups(specs)
    if jobs <= 1 or len(groups) <= 1:
        ctx = Context(out_dir=out)
        for spec in specs:
            bar.set_postfix_str(spec.key)
            built[spec.key] = _build_one(spec, ctx)
            bar.update(1)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
        groups = schedule(groups)
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context(method)) as pool:
            futures = {pool.submit(_build_group, g, str(out)): g for g in groups}
            for fut in as_completed(futures):
                group = futures[fut]
                try:
                    done = fut.result()
                except Exception as exc:  # the worker died: report every figure of it
                    done = [
                        (s.key, _failed_entry(s, f"error: worker failed: {exc!r}")) for s in group
                    ]
                for key, entry in done:
                    built[key] = entry
                bar.set_postfix_str(group[-1].key)
                bar.update(len(group))
    bar.close()
    summary.entries = {s.key: built[s.key] for s in specs}
    summary.total_time = time.perf_counter() - t0

    known = [s.key for s in all_specs()]
    merged = {k: v for k, v in _load_previous(out / "events.json").items() if k in known}
    merged.update(summary.entries)
    merged = {k: merged[k] for k in known if k in merged}
    write_atomic(out / "events.json", json.dumps(merged, indent=1) + "\n")
    write_atomic(out / "report.md", render_report(merged, summary))
    return summary


def _failed_entry(spec: FigureSpec, reason: str | None) -> dict[str, Any]:
    return {
        "title": spec.title,
        "status": "not built",
        "reason": reason,
        "image": None,
        "scenario": spec.scenario,
        "events": [],
        "checks": {},
        "check_details": {},
        "passed": False,
        "time_s": 0.0,
        "built_at": datetime.now(UTC).strftime("%Y-%m-%d %H:%M:%S UTC"),
    }


def _mark(ok: bool) -> str:
    return "✅" if ok else "❌"


def render_report(entries: dict[str, dict[str, Any]], summary: RunSummary) -> str:
    """The Markdown report: a summary table, then every figure with image and checks."""
    n = len(entries)
    passed = [k for k, e in entries.items() if e["passed"]]
    not_built = [k for k, e in entries.items() if e["status"] != "built"]
    check_failed = [k for k, e in entries.items() if e["status"] == "built" and not e["passed"]]
    lines = [
        "# Thesis figures reproduced by `python -m paper_repro`",
        "",
        f"**{len(passed)} / {n} figures reproduced** (built, and every narrated check held); "
        f"{len(check_failed)} built with a failed check; {len(not_built)} not built.",
        "",
        f"Last run: {len(summary.entries)} figure(s) in {summary.total_time:.1f} s "
        f"(entries of figures not in the last run come from earlier runs: see *built at*).",
        "The thesis's IAPF runs as written (safety layer off) except where a figure says so.",
        "",
        "| figure | status | checks | time (s) |",
        "|---|---|---|---|",
    ]
    for key, e in entries.items():
        if e["status"] == "built":
            ok = sum(e["checks"].values())
            status = f"{_mark(e['passed'])} {'reproduced' if e['passed'] else 'check failed'}"
            checks = f"{ok}/{len(e['checks'])}"
        else:
            status, checks = f"❌ not built: {e['reason']}", "-"
        lines.append(f"| [{key}](#{key}) | {status} | {checks} | {e['time_s']:.2f} |")
    lines.append("")
    for key, e in entries.items():
        lines += [f"## {key}", "", f"*{e['title']}*", ""]
        if e["status"] != "built":
            lines += [f"**not built**: {e['reason']}", ""]
            continue
        lines += [f"![{key}]({e['image']})", ""]
        scen = e.get("scenario")
        if scen:
            lines.append(f"- scenario: `paper_repro/scenarios/{scen}`")
        else:
            lines.append("- scenario: none (diagram drawn from the package's stage names)")
        lines.append(f"- built in {e['time_s']:.2f} s at {e['built_at']}")
        if "order" in e:
            lines.append(f"- executed order: {'-'.join(map(str, e['order']))}")
        if "travel" in e:
            trav = ", ".join(f"{k}: {v:.3f} m" for k, v in e["travel"].items())
            lines.append(f"- travel: {trav}")
        if e["events"]:
            evs = "; ".join(
                f"{ev['kind']} {ev['robot']} @{ev['t']:.2f}s"
                + (f" by {'+'.join(ev['by'])}" if ev["by"] else "")
                for ev in e["events"]
            )
            lines.append(f"- events: {evs}")
        lines += ["", "| check | held | measured |", "|---|---|---|"]
        for name, ok in e["checks"].items():
            detail = e["check_details"].get(name, "").replace("|", "\\|")
            lines.append(f"| `{name}` | {_mark(ok)} | {detail} |")
        lines.append("")
    return "\n".join(lines)
