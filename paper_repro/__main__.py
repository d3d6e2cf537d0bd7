"""``python -m paper_repro``: regenerate the thesis figures.

Exit status: 0 when every selected figure was built *and* every one of its narrated
checks held; 1 when any figure was not built or any check failed (the summary and
``report.md`` say which); 2 for a usage error (e.g. an unknown ``--only`` name).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from .registry import all_specs, resolve_names
from .runner import run_figures

DEFAULT_OUT = Path(__file__).resolve().parent / "out"


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    p = argparse.ArgumentParser(
        prog="python -m paper_repro",
        description="Regenerate the thesis figures into OUT (fig_<chapter>_<n>.png), "
        "with events.json and report.md.",
        epilog="Exit status: 0 all selected figures built and all checks held; "
        "1 a figure was not built or a check failed; 2 usage error.",
    )
    p.add_argument(
        "--only",
        action="append",
        metavar="FIG",
        help="build only these figures (fig_3_12, 3_12 or 3.12); repeatable or comma list",
    )
    p.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default: {DEFAULT_OUT})"
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=min(2, os.cpu_count() or 1),
        metavar="N",
        help="worker processes (default: %(default)s); figures sharing results stay together",
    )
    p.add_argument("--list", action="store_true", help="list the figures and their builders")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.list:
        for spec in all_specs():
            where = spec.module or "no builder registered"
            group = f"[group {spec.group}]" if spec.group else ""
            print(f"{spec.key:16s} {where:28s} {spec.scenario or '-':18s} {group} {spec.title}")
        return 0
    try:
        specs = resolve_names(args.only) if args.only else all_specs()
    except ValueError as exc:
        parser.error(str(exc))  # exits with status 2
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    summary = run_figures(specs, args.out, progress=not args.no_progress, jobs=args.jobs)
    width = max(len(k) for k in summary.entries)
    for key, e in summary.entries.items():
        if e["status"] != "built":
            line = f"NOT BUILT  {e['reason']}"
        else:
            n_ok = sum(e["checks"].values())
            verdict = "ok        " if e["passed"] else "CHECK FAIL"
            bad = [k for k, v in e["checks"].items() if not v]
            line = f"{verdict} {n_ok}/{len(e['checks'])} checks" + (
                f" (failed: {', '.join(bad)})" if bad else ""
            )
        print(f"{key:{width}s}  {e['time_s']:6.2f} s  {line}")
    n_ok = len(summary.entries) - len(summary.failed)
    print(
        f"{n_ok}/{len(summary.entries)} figures reproduced; total {summary.total_time:.1f} s; "
        f"report: {summary.out_dir / 'report.md'}"
    )
    return 0 if summary.ok else 1


if __name__ == "__main__":
    sys.exit(main())
