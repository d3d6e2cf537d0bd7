"""Benchmark driver: ``mrs-convex bench formation|safety|plan|sim|all``.

:func:`run` collects rows from the benchmarks of each kind and returns a report
``{"kind", "sizes", "instances", "quick", "seed", "rows", "notes", "environment"}``;
:func:`format_table` renders it as a text table and :func:`plot_report` as a log-log
plot of median time against robot count (one line per method).

Benchmarks:

* ``formation`` -- :func:`mrs_convex.bench.formation.bench_formation`;
* ``safety`` -- ``mrs_convex.bench.safety.bench_safety(sizes, instances, quick)``, if that
  module exists (it is optional: when it is missing, the report says so in ``notes``);
* ``plan`` -- :func:`mrs_convex.bench.plan.bench_plan`: the escape planner's time per call
  (``sizes`` are obstacle counts there, default 10 and 50);
* ``sim`` -- :func:`mrs_convex.bench.sim.bench_sim`: one kernel step split into its
  phases and the real-time factor, robots x obstacles, filter on and off (not in
  ``all``: it is its own question).

Rows are dicts with at least ``kind``, ``method``, ``backend``, ``n``, ``time`` (a dict
with ``median``, ``min``, ``max``, ``iqr``), ``ratio`` (same form), ``feasible_rate``
(or ``verified_rate``), ``failures`` and optionally ``skipped``. Unknown keys are kept in
the JSON and ignored by the table.
"""

from __future__ import annotations

import importlib
import logging
import platform
from collections.abc import Sequence
from typing import Any

from ..exceptions import InvalidInputError

__all__ = ["KINDS", "format_table", "plot_report", "run"]

log = logging.getLogger(__name__)

KINDS = ("formation", "safety", "plan", "sim", "all")

_KNOWN_CVXPY_QP = ("CLARABEL", "OSQP", "SCS", "ECOS", "PIQP", "PROXQP", "DAQP")
_KNOWN_QPSOLVERS = (
    "daqp", "quadprog", "osqp", "clarabel", "proxqp", "piqp", "highs", "scs", "ecos",
)  # fmt: skip


def _missing_solver_notes() -> list[str]:
    from ..formation.scp import available_backends

    avail = available_backends()
    notes = []
    for s in _KNOWN_CVXPY_QP:
        if s not in avail["cvxpy"]:
            notes.append(f"cvxpy:{s} not installed: skipped")
    for s in _KNOWN_QPSOLVERS:
        if s not in avail["qpsolvers"]:
            notes.append(f"qpsolvers:{s} not installed: skipped")
    return notes


def _environment() -> dict[str, Any]:
    env: dict[str, Any] = {"python": platform.python_version(), "machine": platform.machine()}
    for mod in ("numpy", "scipy", "cvxpy", "qpsolvers"):
        try:
            env[mod] = importlib.import_module(mod).__version__
        except (ImportError, AttributeError):
            env[mod] = None
    return env


def run(
    kind: str = "formation",
    *,
    sizes: Sequence[int] | None = None,
    instances: int | None = None,
    quick: bool = False,
    seed: int = 0,
    obstacles: Sequence[int] | None = None,
    methods: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run the benchmark(s) of ``kind`` and return the report (JSON-able).

    Parameters
    ----------
    kind
        ``"formation"``, ``"safety"``, ``"plan"`` or ``"all"``.
    sizes
        Robot counts; ``None`` = each benchmark's default.
    instances
        Seeded random instances per size; ``None`` = each benchmark's default.
    quick
        Small, fast run (the formation part finishes in well under a minute).
    seed
        Seed of the formation (and sim) instances.
    obstacles
        Obstacle counts of the ``sim`` benchmark (default 5, 10, 20).
    methods
        Formation methods to run, by name prefix (e.g. ``["scp quality", "ipopt"]``);
        ``None`` = all.

    Raises
    ------
    InvalidInputError
        Unknown ``kind``, or non-positive sizes / instances.
    """
    if kind not in KINDS:
        raise InvalidInputError(f"bench kind must be one of {KINDS}, got {kind!r}")
    if sizes is not None and (not sizes or any(int(s) < 1 for s in sizes)):
        raise InvalidInputError(f"sizes must be positive robot counts, got {sizes!r}")
    if instances is not None and int(instances) < 1:
        raise InvalidInputError(f"instances must be positive, got {instances!r}")
    rows: list[dict[str, Any]] = []
    notes: list[str] = []
    if kind in ("formation", "all"):
        from .formation import bench_formation

        notes += _missing_solver_notes()
        rows += bench_formation(
            list(sizes) if sizes else None,
            instances,
            quick,
            seed=seed,
            progress=lambda msg: log.info("bench formation: %s", msg),
            only=methods,
        )
    if kind in ("safety", "all"):
        try:
            safety = importlib.import_module(".safety", __name__)
        except ModuleNotFoundError as exc:
            if exc.name != f"{__name__}.safety":
                raise
            notes.append("safety benchmark not available (mrs_convex.bench.safety missing)")
        else:
            for row in safety.bench_safety(list(sizes) if sizes else None, instances, quick):
                rows.append({"kind": "safety", **row})
    if kind in ("plan", "all"):
        from .plan import bench_plan

        # for "all", sizes are robot counts of the other benchmarks: plan keeps its own
        rows += bench_plan(list(sizes) if sizes and kind == "plan" else None, instances, quick)
    if kind == "sim":
        from .sim import bench_sim

        rows += bench_sim(sizes, obstacles, cases=instances, quick=quick, seed=seed)
    for row in rows:
        if row.get("skipped"):
            notes.append(f"{row.get('kind')} {row['method']} n={row['n']}: {row['skipped']}")
    return {
        "kind": kind,
        "sizes": list(sizes) if sizes else None,
        "instances": instances,
        "quick": bool(quick),
        "seed": seed,
        "rows": rows,
        "notes": notes,
        "environment": _environment(),
    }


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return format(x, spec)
    return str(x)


def _ms(x: Any) -> str:
    return "-" if x is None else f"{1e3 * float(x):.2f}"


def format_table(report: dict[str, Any]) -> str:
    """Text table of a report: one line per (kind, method, n); one section per kind.

    Formation rows show time split, iterations, objective ratio to the best found and
    feasibility; safety rows show the time per filter step against the raw backend
    solve of the same QP (``step/raw``) and against a plain ``qpsolvers.solve_qp`` call
    (``step/api``), the fast-path rate and the verified rate.
    """
    lines: list[str] = []
    formation = [r for r in report["rows"] if r.get("kind") not in ("safety", "plan", "sim")]
    safety = [r for r in report["rows"] if r.get("kind") == "safety"]
    plan = [r for r in report["rows"] if r.get("kind") == "plan"]
    sim = [r for r in report["rows"] if r.get("kind") == "sim"]
    if sim:
        from .sim import format_sim_table

        lines += format_sim_table(sim)
    if formation:
        lines += _formation_table(formation)
        lines += _formation_references(formation)
    if safety:
        lines += ([""] if lines else []) + _safety_table(safety)
    if plan:
        lines += ([""] if lines else []) + _plan_table(plan)
    for r in report["rows"]:
        for reason in (r.get("failures") or [])[:3]:
            lines.append(f"  failure {r['method']} n={r['n']}: {reason}")
    for note in report.get("notes", []):
        lines.append(f"  note: {note}")
    return "\n".join(lines)


def _formation_table(rows: list[dict[str, Any]]) -> list[str]:
    head = (
        f"{'kind':9} {'method':30} {'n':>4} {'med ms':>9} {'min':>8} {'max':>9} "
        f"{'build':>8} {'solve':>8} {'ovh':>8} {'iter':>5} {'ratio':>7} {'min r':>7} "
        f"{'>=.999':>6} {'feas':>5} {'fail':>4}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        t = r.get("time") or {}
        ratio = r.get("ratio") or {}
        feas = r.get("feasible_rate", r.get("verified_rate"))
        if r.get("skipped"):
            lines.append(f"{r.get('kind', ''):9} {r['method'][:30]:30} {r['n']:>4}  skipped")
            continue
        lines.append(
            f"{r.get('kind', ''):9} {r['method'][:30]:30} {r['n']:>4} {_ms(t.get('median')):>9} "
            f"{_ms(t.get('min')):>8} {_ms(t.get('max')):>9} {_ms(r.get('build')):>8} "
            f"{_ms(r.get('solve')):>8} {_ms(r.get('overhead')):>8} "
            f"{_fmt(r.get('iterations'), '.0f'):>5} {_fmt(ratio.get('median'), '.5f'):>7} "
            f"{_fmt(ratio.get('min'), '.4f'):>7} {_fmt(r.get('ratio_ge_0999'), '.2f'):>6} "
            f"{_fmt(feas, '.2f'):>5} {len(r.get('failures') or []):>4}"
        )
    return lines


def _formation_references(rows: list[dict[str, Any]]) -> list[str]:
    """Ratios to the certified optimum and to the IPOPT peer; SCP vs SLSQP agreement."""
    lines: list[str] = []
    for r in rows:
        if r.get("skipped"):
            continue
        parts = []
        rc = r.get("ratio_certified")
        if rc:
            parts.append(
                f"to certified optimum ({r.get('certified_instances')} inst.) median "
                f"{_fmt(rc.get('median'), '.7f')} min {_fmt(rc.get('min'), '.7f')}"
            )
        rp = r.get("ratio_ipopt")
        if rp:
            parts.append(
                f"to ipopt x30 median {_fmt(rp.get('median'), '.5f')} min "
                f"{_fmt(rp.get('min'), '.5f')} >=.999 {_fmt(r.get('ratio_ipopt_ge_0999'), '.2f')}"
            )
        if r.get("gap"):
            parts.append(
                f"gap max {_fmt(r['gap'].get('max'), '.1e')}, closed "
                f"{_fmt(r.get('closed_rate'), '.2f')}"
            )
        ag = r.get("same_start_vs_slsqp")
        if ag and ag.get("instances"):
            d = ag.get("diff") or {}
            parts.append(
                f"same start as slsqp x1: equal on {_fmt(ag.get('agree'), '.2f')} of "
                f"{ag['instances']}, else scp higher {ag['scp_higher']} / slsqp higher "
                f"{ag['slsqp_higher']}, rel. diff median {_fmt(d.get('median'), '.2g')} max "
                f"{_fmt(d.get('max'), '.2g')}"
            )
        if parts:
            lines.append(f"  {r['method']} n={r['n']}: " + "; ".join(parts))
    return lines


def _safety_table(rows: list[dict[str, Any]]) -> list[str]:
    head = (
        f"{'kind':9} {'method':30} {'n':>4} {'step ms':>9} {'min':>8} {'max':>9} "
        f"{'raw ms':>8} {'step/raw':>8} {'api ms':>8} {'step/api':>8} {'fast':>5} "
        f"{'verif':>5} {'fail':>4}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        t = r.get("time") or {}
        ratio = r.get("ratio") or {}
        if r.get("skipped"):
            lines.append(f"{'safety':9} {r['method'][:30]:30} {r['n']:>4}  skipped")
            continue
        lines.append(
            f"{'safety':9} {r['method'][:30]:30} {r['n']:>4} {_ms(t.get('median')):>9} "
            f"{_ms(t.get('min')):>8} {_ms(t.get('max')):>9} {_ms(r.get('solve')):>8} "
            f"{_fmt(ratio.get('median'), '.2f'):>8} {_ms(r.get('api_solve')):>8} "
            f"{_fmt(r.get('ratio_api'), '.2f'):>8} {_fmt(r.get('fast_rate'), '.2f'):>5} "
            f"{_fmt(r.get('verified_rate', r.get('feasible_rate')), '.2f'):>5} "
            f"{len(r.get('failures') or []):>4}"
        )
    return lines


def _plan_table(rows: list[dict[str, Any]]) -> list[str]:
    head = (
        f"{'kind':9} {'method':12} {'obst':>5} {'discs':>6} {'med ms':>9} {'min':>8} "
        f"{'max':>9} {'nodes':>7} {'edges':>7} {'len/dist':>8} {'path':>5} {'none':>5} "
        f"{'fail':>4}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        t = r.get("time") or {}
        st = r.get("status") or {}
        lines.append(
            f"{'plan':9} {r['method'][:12]:12} {r['n']:>5} {r.get('discs', 0):>6} "
            f"{_ms(t.get('median')):>9} {_ms(t.get('min')):>8} {_ms(t.get('max')):>9} "
            f"{_fmt(r.get('nodes'), '.0f'):>7} {_fmt(r.get('edges'), '.0f'):>7} "
            f"{_fmt(r.get('length_ratio'), '.3f'):>8} {st.get('path', 0):>5} "
            f"{st.get('no_path', 0):>5} {st.get('failed', 0):>4}"
        )
    return lines


def plot_report(report: dict[str, Any]) -> Any:
    """Log-log plot of median wall time against robot count, one line per method.

    Returns the matplotlib Figure (Agg backend; matplotlib is imported here).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[tuple[str, str], list[tuple[int, float]]] = {}
    for r in report["rows"]:
        med = (r.get("time") or {}).get("median")
        if med is None or r.get("skipped"):
            continue
        method = r["method"] + (f" m={r['m']}" if "m" in r else "")
        series.setdefault((r.get("kind", ""), method), []).append((int(r["n"]), float(med)))
    fig, ax = plt.subplots(figsize=(8, 5.5))
    for (kind, method), pts in sorted(series.items()):
        pts.sort()
        xs, ys = zip(*pts, strict=True)
        style = "-o" if "quality" in method or "x30" in method else "--."
        ax.plot(xs, ys, style, label=f"{kind}: {method}", lw=1.2, ms=4)
    ax.set_xscale("log")
    ax.set_yscale("log")
    sizes = sorted({x for pts in series.values() for x, _ in pts})
    if sizes:
        from matplotlib.ticker import NullFormatter, ScalarFormatter

        ax.set_xticks(sizes)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("robots n")
    ax.set_ylabel("median wall time per solve (s)")
    ax.set_title(f"mrs-convex bench {report['kind']}")
    ax.grid(True, which="both", alpha=0.3)
    if series:
        ax.legend(fontsize=6, loc="upper left", ncol=2)
    fig.tight_layout()
    return fig
