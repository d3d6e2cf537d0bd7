"""The ``mrs-convex`` command line.

Structure: one ``_add_<name>(subparsers)`` function per subcommand registers its parser
and sets ``func=cmd_<name>``; :data:`SUBCOMMANDS` lists them in display order. To add a
subcommand, write ``_add_simulate`` / ``cmd_simulate`` and append ``_add_simulate`` to
:data:`SUBCOMMANDS`. Every ``cmd_*`` returns an exit code. Errors of the package
(:class:`~mrs_convex.exceptions.MrsConvexError`) and unreadable files end the program
with a one-line message on stderr and exit code 2 (see :func:`main`).

Output files are written atomically with :func:`write_atomic` / :func:`save_figure_atomic`
(temporary file in the same directory, then rename), so a failure never leaves a
half-written file behind.

Subcommands
-----------
``solve OBJECT --robots N``
    Optimal formation (thesis Eq. 2.12, or Eq. 3.2 with ``--faulty``).
``bench [formation|safety|plan|all|campaign-memory]``
    Backend comparison (see :mod:`mrs_convex.bench`); the kind defaults to ``all``.
``simulate SCENARIO.toml --out DIR [--animate] [--safety on|off] [--dynamics on|off]
[--escape MODE] [--physics none|mujoco] [--force]``
    Run a scenario file (mission or one stage): log, figures, GIF, summary. DIR holds
    one run (``DIR/manifest.json`` lists what was written; the next run removes it).
``physics LOG.json --out DIR [--mass KG] [--h M] [--mu MU] [--each-stage]``
    Replay a simulate log in MuJoCo (optional extra ``physics``): slip, tilt, falls.
``campaign --missions N --out DIR [--workers K | --scheduler ADDRESS] [--physics mujoco]``
    Monte Carlo fault campaign, streamed to ``DIR/results.jsonl`` (resumable); with
    ``--physics mujoco`` every mission is also replayed in MuJoCo (slips, tilts, falls).
    ``--escape thesis|planned`` (both commands) sets ``MotionParams.escape``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from . import fileio
from .exceptions import CliError, InvalidInputError, MrsConvexError

__all__ = ["SUBCOMMANDS", "build_parser", "load_object", "main", "write_atomic"]

log = logging.getLogger(__name__)


# -- helpers shared by the subcommands ---------------------------------------------------
def write_atomic(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and an atomic rename.

    Parameters
    ----------
    path
        Destination file; its directory must exist.
    data
        Text (written as UTF-8) or bytes.

    Returns
    -------
    Path
        The destination path.
    """
    dest = Path(path)
    directory = dest.parent if str(dest.parent) else Path(".")
    if not directory.is_dir():
        raise CliError(f"cannot write {dest}: directory {directory} does not exist")
    return fileio.write_atomic(dest, data)


def _check_figure_format(path: str | os.PathLike[str]) -> str:
    """The matplotlib format named by ``path``'s suffix, or a :class:`CliError` listing them."""
    from matplotlib.backend_bases import FigureCanvasBase

    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    formats = FigureCanvasBase.get_supported_filetypes()
    if fmt not in formats:
        raise CliError(
            f"cannot draw {path}: unknown figure format {fmt!r} (use one of "
            f"{', '.join(sorted(formats))})"
        )
    return fmt


def save_figure_atomic(fig: Any, path: str | os.PathLike[str], **kwargs: Any) -> Path:
    """Save a matplotlib figure atomically (format from the suffix of ``path``)."""
    import io

    dest = Path(path)
    fmt = _check_figure_format(dest)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, **kwargs)
    return write_atomic(dest, buf.getvalue())


def _parse_point(text: str) -> tuple[float, float]:
    parts = text.replace(";", ",").split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, y = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), got {text!r}") from None
    return x, y


def _parse_int_list(text: str) -> list[int]:
    try:
        values = [int(p) for p in text.split(",") if p.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated integers, got {text!r}"
        ) from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"expected positive integers, got {text!r}")
    return values


def load_object(path: str | os.PathLike[str]) -> Any:
    """Read an object polygon from a JSON or TOML file.

    JSON: ``{"vertices": [[x, y], ...]}``; TOML: ``vertices = [[x, y], ...]``. The
    format follows the suffix (``.json`` / ``.toml``).

    Returns
    -------
    ConvexPolygon
        The validated polygon.

    Raises
    ------
    CliError
        If the file cannot be read or parsed, or holds no valid convex polygon.
    """
    from .geometry import ConvexPolygon

    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise CliError(f"cannot read object file {p}: {exc.strerror or exc}") from exc
    suffix = p.suffix.lower()
    try:
        if suffix == ".toml":
            data = tomllib.loads(raw.decode("utf-8"))
        elif suffix == ".json":
            data = json.loads(raw.decode("utf-8"))
        else:
            raise CliError(f"object file {p} must end in .json or .toml")
    except (UnicodeDecodeError, json.JSONDecodeError, tomllib.TOMLDecodeError) as exc:
        raise CliError(f"object file {p} is not valid {suffix[1:].upper()}: {exc}") from exc
    if not isinstance(data, dict) or "vertices" not in data:
        raise CliError(f"object file {p} must define 'vertices' = [[x, y], ...]")
    try:
        return ConvexPolygon(data["vertices"])
    except InvalidInputError as exc:
        raise CliError(f"object file {p}: {exc}") from exc


# -- solve -----------------------------------------------------------------------------
def _add_solve(sub: Any) -> None:
    p = sub.add_parser(
        "solve",
        help="optimal formation of N robots under an object (Eq. 2.12 / 3.2)",
        description="Solve the optimal formation (thesis Eq. 2.12; with --faulty, Eq. 3.2).",
    )
    p.add_argument("object", help="object file: JSON {'vertices': [[x,y],...]} or TOML")
    p.add_argument("--robots", "-n", type=int, required=True, help="number of (healthy) robots")
    p.add_argument(
        "--faulty",
        type=_parse_point,
        action="append",
        default=[],
        metavar="X,Y",
        help=(
            "position of a faulty robot (repeatable), Eq. 3.1; the solve keeps --margin as "
            "given (the reconfiguration stage raises it to r, see README)"
        ),
    )
    p.add_argument("--method", default="scp", choices=["scp", "slsqp"], help="solver method")
    p.add_argument(
        "--backend",
        default=None,
        help="e.g. qpsolvers:daqp (default), cvxpy:CLARABEL, qpsolvers:osqp",
    )
    p.add_argument("--starts", type=int, default=None, help="number of starts (default: quality)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    p.add_argument("--d-r", type=float, default=None, help="minimum robot distance d_r, m")
    p.add_argument("--w", type=float, default=None, help="weight factor omega of Eq. 2.1")
    p.add_argument("--margin", type=float, default=None, help="inward boundary margin, m")
    p.add_argument("--plot", default=None, metavar="OUT.png", help="draw the formation")
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the result as JSON")
    p.set_defaults(func=cmd_solve)


def cmd_solve(args: argparse.Namespace) -> int:
    """Run ``mrs-convex solve``: print the formation, objective, violation and times."""
    from .formation import solve_formation
    from .params import FormationParams

    polygon = load_object(args.object)
    overrides = {
        k: v
        for k, v in (("d_r", args.d_r), ("w", args.w), ("margin", args.margin))
        if v is not None
    }
    params = FormationParams(**overrides)
    faulty = args.faulty or None
    if args.plot:
        _check_figure_format(args.plot)  # before the solve, not after
    result = solve_formation(
        polygon,
        args.robots,
        faulty=faulty,
        params=params,
        method=args.method,
        backend=args.backend,
        starts=args.starts,
        seed=args.seed,
    )
    out = sys.stdout
    out.write(f"object: {polygon.k} vertices, area {polygon.area:.4g} m^2, ")
    out.write(f"centroid c_o = ({polygon.centroid[0]:.6g}, {polygon.centroid[1]:.6g})\n")
    out.write(f"method {result.method} / backend {result.backend}, winning start {result.start}\n")
    out.write("robot          x            y\n")
    for i, (x, y) in enumerate(result.positions, start=1):
        out.write(f"{i:5d} {x:12.6f} {y:12.6f}\n")
    out.write(f"objective (Eq. 2.1, maximised): {result.objective:.9g}\n")
    out.write(f"max constraint violation: {result.max_violation:.3g} m\n")
    t = result.times
    out.write(
        f"iterations {result.iterations}, status {result.status}; times: build {t['build']:.4f} s,"
        f" solve {t['solve']:.4f} s, total {t['total']:.4f} s\n"
    )
    if args.json:
        payload = result.to_dict()
        payload["object"] = {"vertices": polygon.vertices.tolist()}
        write_atomic(args.json, json.dumps(payload, indent=2) + "\n")
        out.write(f"wrote {args.json}\n")
    if args.plot:
        _plot_formation(polygon, result, faulty, args.plot)
        out.write(f"wrote {args.plot}\n")
    return 0


def _plot_formation(polygon: Any, result: Any, faulty: Any, path: str) -> None:
    """Object, robots numbered 1..n, c_o and the formation polygon (angular order)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from .geometry import angular_order

    q = result.positions
    c = polygon.centroid
    fig, ax = plt.subplots(figsize=(6, 6))
    try:
        v = np.vstack([polygon.vertices, polygon.vertices[:1]])
        ax.fill(v[:, 0], v[:, 1], color="0.92", zorder=0)
        ax.plot(v[:, 0], v[:, 1], color="0.3", lw=1.5, label="object")
        order = angular_order(q, c)
        f = np.vstack([q[order], q[order[:1]]])
        ax.plot(f[:, 0], f[:, 1], "--", color="tab:blue", lw=1, label="formation polygon")
        ax.scatter(q[:, 0], q[:, 1], s=60, color="tab:blue", zorder=3, label="robots")
        for i, (x, y) in enumerate(q, start=1):
            ax.annotate(str(i), (x, y), xytext=(4, 4), textcoords="offset points", fontsize=8)
        if faulty:
            fq = np.asarray(faulty, dtype=float)
            ax.scatter(fq[:, 0], fq[:, 1], s=60, color="black", zorder=3, label="faulty")
        ax.scatter([c[0]], [c[1]], marker="x", s=80, color="tab:red", zorder=4, label="$c_o$")
        ax.set_aspect("equal")
        ax.set_title(f"n = {len(q)}, objective {result.objective:.4g}")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
        save_figure_atomic(fig, path, dpi=120, bbox_inches="tight")
    finally:
        plt.close(fig)


# -- bench -----------------------------------------------------------------------------
def _add_bench(sub: Any) -> None:
    p = sub.add_parser(
        "bench",
        help="compare solvers and backends on seeded random instances",
        description="Benchmark (not a test): time, quality and feasibility per method and size.",
    )
    p.add_argument(
        "kind",
        nargs="?",
        default="all",
        choices=["formation", "safety", "plan", "sim", "all", "campaign-memory", "physics"],
        help="what to benchmark (default: all = formation, safety and plan); campaign-memory: "
        "peak memory of a campaign at 10^3 and 10^5 trivial missions; physics: the MuJoCo "
        "replay's time per physics step against the engine's own (needs the physics extra)",
    )
    p.add_argument(
        "--sizes",
        type=_parse_int_list,
        default=None,
        help="robot counts, e.g. 4,12 (plan: obstacle counts; campaign-memory: mission "
        "counts, e.g. 1000,100000)",
    )
    p.add_argument(
        "--obstacles", type=_parse_int_list, default=None, help="sim: obstacle counts, e.g. 5,20"
    )
    p.add_argument("--instances", type=int, default=None, help="random instances per size")
    p.add_argument("--quick", action="store_true", help="small run (under a minute)")
    p.add_argument("--seed", type=int, default=0, help="seed of the instances")
    p.add_argument(
        "--methods",
        type=lambda t: [m.strip() for m in t.split(",") if m.strip()],
        default=None,
        help="formation methods by name prefix, e.g. 'scp quality,ipopt,global'",
    )
    p.add_argument("--json", default=None, metavar="OUT.json", help="write the rows as JSON")
    p.add_argument("--plot", default=None, metavar="OUT.png", help="log-log time vs robots")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    """Run ``mrs-convex bench``: table on screen, optional JSON and plot."""
    from . import bench

    if args.instances is not None and args.instances <= 0:
        raise CliError(f"--instances must be positive, got {args.instances}")
    if args.kind in ("campaign-memory", "physics"):  # their own runner, table and JSON only
        if args.kind == "campaign-memory":
            from .bench.campaign_memory import bench_campaign_memory as run
            from .bench.campaign_memory import format_campaign_memory as fmt
        else:
            from .bench.physics import bench_physics as run
            from .bench.physics import format_physics as fmt
        if args.plot:
            raise CliError(f"--plot is not available for {args.kind} (use --json)")
        report = run(args.sizes, quick=args.quick)
        sys.stdout.write(fmt(report) + "\n")
        if args.json:
            write_atomic(args.json, json.dumps(report, indent=2) + "\n")
            sys.stdout.write(f"wrote {args.json}\n")
        return 0
    report = bench.run(
        args.kind,
        sizes=args.sizes,
        instances=args.instances,
        quick=args.quick,
        seed=args.seed,
        obstacles=args.obstacles,
        methods=args.methods,
    )
    sys.stdout.write(bench.format_table(report) + "\n")
    if args.json:
        write_atomic(args.json, json.dumps(report, indent=2) + "\n")
        sys.stdout.write(f"wrote {args.json}\n")
    if args.plot:
        fig = bench.plot_report(report)
        try:
            save_figure_atomic(fig, args.plot, dpi=120)
        finally:
            import matplotlib.pyplot as plt

            plt.close(fig)
        sys.stdout.write(f"wrote {args.plot}\n")
    return 0


# -- campaign --------------------------------------------------------------------------
def _add_campaign(sub: Any) -> None:
    p = sub.add_parser(
        "campaign",
        help="Monte Carlo fault campaign: many random missions, safety layer on/off",
        description=(
            "Run N random missions (random convex object, 4-12 robots, random faults, "
            "obstacles and waypoints), each reproducible from (seed, index), in a local "
            "process pool or on a Dask cluster; results stream to DIR/results.jsonl "
            "(a rerun resumes), summary.json, a table and plots go into DIR."
        ),
    )
    p.add_argument("--missions", "-n", type=int, default=None, help="number of missions")
    p.add_argument("--seed", type=int, default=0, help="campaign seed (default 0)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--workers", type=int, default=None, help="local processes (default: all cores)"
    )
    where.add_argument(
        "--scheduler", default=None, metavar="ADDRESS", help="Dask scheduler, tcp://host:port"
    )
    p.add_argument("--safety", choices=["on", "off", "both"], default="both")
    p.add_argument(
        "--escape",
        choices=["thesis", "planned"],
        default=None,
        help="escape at a trap for every mission (default: planned, the package default); "
        "use one DIR per setting",
    )
    p.add_argument(
        "--dynamics",
        choices=["on", "off", "both"],
        default="on",
        help="motion model: on (default) = velocity state with friction / ZMP / drive "
        "limits; off = the thesis's kinematic model (settings '<safety>-kinematic'); both = "
        "side by side on the same missions",
    )
    p.add_argument(
        "--reconfigure",
        choices=["pause", "on_the_move", "both"],
        default="pause",
        help="after a fault: pause (default, the thesis's pause-reconfigure-resume); "
        "on_the_move = the survivors reposition while the object moves (settings "
        "'<safety>-move'); both = side by side on the same missions",
    )
    p.add_argument(
        "--mid-leg",
        action="store_true",
        help="draw each mission's fault at a mission time in [1, 3] s (mid-leg) instead of "
        "at a waypoint (campaign.generate_mid_leg_mission)",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="campaign directory")
    p.add_argument("--fresh", action="store_true", help="discard DIR/results.jsonl, no resume")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--max-in-flight",
        type=int,
        default=None,
        metavar="K",
        help="most missions submitted at once (default: 2 per worker; on Dask 2 per "
        "worker thread, at least 16)",
    )
    p.add_argument(
        "--export",
        type=int,
        default=None,
        metavar="INDEX",
        help="write mission INDEX as DIR/mission-SEED-INDEX.toml (for simulate) and exit",
    )
    p.add_argument(
        "--physics",
        choices=["none", "mujoco"],
        default="none",
        help="mujoco: replay every mission in MuJoCo in its worker and count slips over "
        '1 cm, tilts over 0.5 deg and falls (needs pip install "mrs_convex[physics]"); '
        "default none",
    )
    p.set_defaults(func=cmd_campaign)


def cmd_campaign(args: argparse.Namespace) -> int:
    """Run ``mrs-convex campaign``: stream the missions, print the summary table."""
    from . import campaign

    out = Path(args.out)
    if args.export is not None:
        gen = campaign.generate_mid_leg_mission if args.mid_leg else campaign.generate_mission
        spec = gen(args.seed, args.export)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"mission-{args.seed}-{args.export}.toml"
        write_atomic(path, campaign.scenario_toml(spec["scenario"]))
        sys.stdout.write(f"wrote {path} (rerun: mrs-convex simulate {path})\n")
        return 0
    if args.missions is None:
        raise CliError("--missions N is required (unless --export INDEX)")
    try:
        result = campaign.run_campaign(
            args.missions,
            args.seed,
            out,
            safety=args.safety,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.no_progress,
            plots=not args.no_plots,
            resume=not args.fresh,
            quiet=args.verbose == 0,
            max_in_flight=args.max_in_flight,
            physics=args.physics,
            escape=args.escape,
            dynamics=args.dynamics,
            reconfigure=args.reconfigure,
            generator=campaign.generate_mid_leg_mission if args.mid_leg else None,
        )
    except KeyboardInterrupt:
        sys.stderr.write(
            f"mrs-convex campaign: interrupted; the finished missions are in "
            f"{out / campaign.RESULTS_FILE} (rerun the same command to resume)\n"
        )
        return 130
    sys.stdout.write(campaign.format_summary(result.summary) + "\n")
    sys.stdout.write(
        f"ran {result.ran}, resumed {result.skipped}; wrote {out / campaign.RESULTS_FILE}, "
        f"{out / campaign.SUMMARY_FILE}" + "".join(f", {p}" for p in result.plots) + "\n"
    )
    return 0


# -- simulate ----------------------------------------------------------------------------
def _add_simulate(sub: Any) -> None:
    p = sub.add_parser(
        "simulate",
        help="run a scenario file (mission, or one stage): log, plots, optional GIF",
        description=(
            "Run a scenario file (see the README, 'Scenario files'): the whole mission of "
            "ch. 5, or a single stage (formation, reconfiguration, transport). Writes "
            "DIR/log.json, the figures (PNG) and, with --animate, DIR/animation.gif; "
            "prints a summary. The scenario is validated before DIR is created: a bad file "
            "writes nothing. DIR holds one run: the files an earlier simulate wrote there "
            f"(listed in DIR/{MANIFEST}) are replaced or removed; a non-empty DIR without "
            "that manifest is refused unless --force (its files are then kept). "
            "Exit code 0 on success, 1 if the run failed, 2 on bad input."
        ),
    )
    p.add_argument("scenario", help="scenario file (TOML)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--animate", action="store_true", help="also write DIR/animation.gif")
    p.add_argument(
        "--safety",
        choices=["on", "off"],
        default=None,
        help="QP safety layer (default: the scenario's 'safety', itself on by default); "
        "off runs the thesis's IAPF exactly",
    )
    p.add_argument(
        "--escape",
        choices=["thesis", "planned"],
        default=None,
        help="escape at a trap (default: the scenario's [motion] escape, itself planned): "
        "thesis = the local rule of Sec. 3.4 / 4.2 alone; planned = that rule, and the "
        "complete planner when it fails, a trap repeats or the budget is spent",
    )
    p.add_argument(
        "--dynamics",
        choices=["on", "off"],
        default=None,
        help="motion model (default: the scenario's 'dynamics', itself on by default): on = "
        "velocity state, rest to rest, friction / ZMP / drive limits; off = the thesis's "
        "kinematic model (any velocity at once)",
    )
    p.add_argument(
        "--reconfigure",
        choices=["pause", "on_the_move"],
        default=None,
        help="after a fault (missions; default: the scenario's [mission] reconfigure, itself "
        "pause): pause = the thesis's pause-reconfigure-resume; on_the_move = the survivors "
        "take their new spots while the object keeps moving (needs dynamics on)",
    )
    p.add_argument(
        "--physics",
        choices=["none", "mujoco"],
        default="none",
        help="mujoco: co-simulate, the controllers read the object's pose from MuJoCo every "
        'step (needs pip install "mrs_convex[physics]"); log.json gets the per-step slip, '
        "tilt and the verdict (default: none, the kinematic model)",
    )
    p.add_argument(
        "--mass",
        type=float,
        default=None,
        help="the object's mass, kg (default: the file's [object] mass or [dynamics] "
        "object_mass, else 20)",
    )
    p.add_argument(
        "--com-height",
        type=float,
        default=None,
        help="height h of the object's centre of mass above the robot tops, m (default: "
        "the file's, else 0.15)",
    )
    p.add_argument(
        "--mu",
        type=float,
        default=None,
        help="friction coefficient robot tops / object (default: the file's, else 0.5)",
    )
    p.add_argument(
        "--drive-accel",
        type=float,
        default=None,
        help="the robots' drive acceleration limit, m/s^2 (default: the file's [dynamics] "
        "drive_accel, else 3.0)",
    )
    p.add_argument(
        "--eta",
        type=float,
        default=None,
        help="safety factor on friction, |a| <= eta mu g, in (0, 1] (default: the file's, "
        "else 0.75)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--force",
        action="store_true",
        help=f"write into a non-empty DIR that has no {MANIFEST} (its files are kept)",
    )
    p.add_argument("--fps", type=int, default=12, help="frames per second of the GIF")
    p.add_argument("--frames", type=int, default=160, help="most frames in the GIF")
    p.set_defaults(func=cmd_simulate)


def _json_clean(value: Any) -> Any:
    """JSON-able form of a log: numpy to Python, non-finite floats to None."""
    from .util import jsonable

    return jsonable(value)


def _expected_stages(scenario: Any) -> int:
    if scenario.kind == "formation":
        return 1
    n = 1 if scenario.robots is None else 0
    if scenario.kind == "reconfiguration":
        return n + 1
    legs = max(len(scenario.waypoints) - 1, 1)
    if scenario.kind == "transport":
        return n + legs
    timed = sum(1 for f in scenario.faults if f.at_time is not None)
    return n + legs + len(scenario.faults) + timed


def _summary(run: Any, wall: float, written: Sequence[Path]) -> str:
    """The one-screen summary of ``simulate``."""
    import math
    from collections import Counter

    sc, res = run.scenario, run.result
    lines = []
    status = "SUCCESS" if run.success else "FAILED"
    t_end = getattr(res, "t_end", None)
    if t_end is None and getattr(res, "legs", None):
        t_end = float(res.legs[-1].t[-1])
    if t_end is None and hasattr(res, "t"):
        t_end = float(res.t[-1])
    sim = f", {t_end:.3f} s simulated" if t_end is not None else ""
    safety = "on" if sc.safety.enabled else "off"
    dyn = "on" if sc.dynamics.enabled else "off"
    lines.append(
        f"scenario {sc.name!r} (kind {sc.kind}): {status}{sim}, wall {wall:.1f} s, safety {safety}"
        f", dynamics {dyn}"
    )
    if run.failure:
        lines.append(f"  failure: {run.failure}")
    if getattr(run, "physics", None) is not None:
        lines.append("  " + run.physics.summary().replace("\n", "\n  "))
    if sc.kind == "mission":
        lines.append(
            f"  centroid {res.goal_error:.4f} m from {res.waypoints[-1].label} "
            f"(tolerance {res.goal_tol:g} m); failed robots {list(res.failed) or 'none'}, "
            f"survivors {list(res.survivors)}"
        )
    if sc.kind == "formation":
        f = run.formation
        lines.append(f"  objective {f.objective:.6g}, max violation {f.max_violation:.2g} m")

    def fmt(x: Any) -> str:
        return "n/a" if x is None or not math.isfinite(float(x)) else f"{float(x):.4f} m"

    margins = [
        (name, getattr(res, attr, None))
        for name, attr in (
            ("min clearance", "min_clearance"),
            ("min boundary margin", "min_boundary_margin"),
            ("min balance margin", "min_balance_margin"),
        )
    ]
    if getattr(res, "legs", None):
        margins = [("min clearance", min(leg.min_clearance for leg in res.legs))]
    shown = [f"{name} {fmt(v)}" for name, v in margins if v is not None]
    if shown:
        lines.append("  margins: " + ", ".join(shown))
    events = list(getattr(res, "events", []) or [])
    if events:
        counts = Counter(e.kind for e in events)
        lines.append("  events: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
        key = [
            e
            for e in events
            if e.kind in ("fault", "local_minimum", "temporary_target", "deferred", "failure")
            or (e.kind == "goal_reached")
        ]
        for e in key[:12]:
            by = f" by {', '.join(e.by)}" if e.by else ""
            who = "MRS" if e.robot == "mrs" else f"robot {e.robot}"
            extra = ""
            if e.kind == "failure":
                extra = f": {e.detail.get('reason', '')}"[:90]
            lines.append(f"    t = {e.t:8.3f} s  {e.kind:<16} {who}{by}{extra}")
        if len(key) > 12:
            lines.append(f"    ... {len(key) - 12} more in log.json")
    lines.append("  wrote " + ", ".join(str(p) for p in written))
    return "\n".join(lines)


#: The list of files ``simulate`` wrote into its DIR (so the next run can remove them).
MANIFEST = "manifest.json"


def _previous_outputs(out: Path, force: bool) -> list[str]:
    """Files an earlier ``simulate`` wrote into ``out`` (from its manifest), for removal.

    A DIR that does not exist or is empty has none. A non-empty DIR without a readable
    manifest holds files the package did not list: refused unless ``force`` (then they
    are kept). Only plain file names are taken from a manifest (never a path).
    """
    if not out.exists() or not any(out.iterdir()):
        return []
    try:
        data = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        names = data["files"]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise TypeError("'files' is not a list of names")
    except (OSError, ValueError, KeyError, TypeError) as exc:
        if force:
            return []
        raise CliError(
            f"--out {out} is not empty and holds no {MANIFEST} of an earlier simulate "
            f"({type(exc).__name__}): choose an empty or new DIR, or pass --force to write "
            "beside its files"
        ) from None
    return [n for n in names if n and n == Path(n).name and n not in (".", "..", MANIFEST)]


def _check_output_dir(out: Path) -> None:
    """Refuse an ``--out`` DIR that cannot be written, before any work is done.

    A writable DIR (or parent, for a new DIR) is probed with a temporary file, which is
    removed at once: permission bits alone do not say (root, read-only mounts, /proc).
    """
    import tempfile

    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a directory")
    probe_dir = out if out.exists() else out.parent
    if not probe_dir.is_dir():
        raise CliError(f"--out {out}: parent directory {out.parent} does not exist")
    try:
        with tempfile.TemporaryFile(dir=probe_dir):
            pass
    except OSError as exc:
        raise CliError(f"--out {out}: cannot write in {probe_dir} ({exc.strerror})") from None


def _add_to_manifest(out: Path, names: Sequence[str]) -> None:
    """List ``names`` in DIR's simulate manifest, if there is one (so the next run removes them)."""
    try:
        data = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        files = data["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return
    if isinstance(files, list):
        data["files"] = sorted(set(files) | set(names))
        write_atomic(out / MANIFEST, json.dumps(data, indent=2) + "\n")


def _write_manifest(out: Path, names: Sequence[str], scenario: Any) -> None:
    payload = {"written_by": "mrs-convex simulate", "scenario": scenario, "files": list(names)}
    write_atomic(out / MANIFEST, json.dumps(payload, indent=2) + "\n")


def _object_overrides(scenario: Any, args: argparse.Namespace) -> Any:
    """The scenario with ``--mass``, ``--com-height``, ``--mu``, ``--drive-accel`` and
    ``--eta`` applied to its dynamics (they override the file's ``[object]`` /
    ``[dynamics]`` values; issue 12 item 1)."""
    import dataclasses

    from .exceptions import InvalidInputError

    pairs = (
        ("object_mass", args.mass),
        ("com_height", args.com_height),
        ("mu", args.mu),
        ("drive_accel", args.drive_accel),
        ("eta", args.eta),
    )
    changes = {k: v for k, v in pairs if v is not None}
    if not changes:
        return scenario
    try:
        dyn = scenario.dynamics.replace(**changes)
    except InvalidInputError as exc:
        raise CliError(f"--mass / --com-height / --mu / --drive-accel / --eta: {exc}") from exc
    return dataclasses.replace(scenario, dynamics=dyn)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run ``mrs-convex simulate``: validate, run, then write the log, plots and GIF."""
    import time

    from .scenario import load_scenario, run_scenario

    scenario = load_scenario(args.scenario)  # ScenarioError -> exit 2, nothing written
    if args.escape is not None:
        import dataclasses

        scenario = dataclasses.replace(scenario, motion=scenario.motion.replace(escape=args.escape))
    scenario = _object_overrides(scenario, args)  # --mass, --com-height, --mu, --drive-accel, --eta
    if args.reconfigure is not None:
        import dataclasses

        scenario = dataclasses.replace(scenario, reconfigure=args.reconfigure)
    if args.physics == "mujoco":
        from .physics import require_mujoco

        require_mujoco()  # DependencyError -> exit 2, nothing written
        if scenario.kind == "formation":
            raise CliError("--physics mujoco: a formation scenario has no motion to co-simulate")
    if args.animate and (args.fps <= 0 or args.frames < 2):
        raise CliError(f"--fps must be > 0 and --frames >= 2, got {args.fps} and {args.frames}")
    if args.animate and scenario.kind == "formation":
        raise CliError(
            "--animate: a formation scenario has no motion to animate (drop --animate; "
            "the formation is drawn in DIR/formation.png)"
        )
    out = Path(args.out)
    _check_output_dir(out)
    previous = _previous_outputs(out, args.force)  # refused before the run, not after
    safety = None if args.safety is None else args.safety == "on"
    dynamics = None if args.dynamics is None else args.dynamics == "on"
    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(
            total=_expected_stages(scenario),
            file=sys.stderr,
            unit="stage",
            desc=scenario.name,
            leave=False,
        )

    calls = [0]

    def progress(text: str) -> None:
        if bar is not None:
            if calls[0]:
                bar.update(1)  # the previous stage ended
            calls[0] += 1
            bar.set_postfix_str(text, refresh=True)

    wall0 = time.perf_counter()
    try:
        run = run_scenario(
            scenario, safety=safety, progress=progress, dynamics=dynamics, physics=args.physics
        )
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str("plots", refresh=True)
        from . import plotting

        figures = plotting.run_figures(run)
    finally:
        if bar is not None:
            bar.close()
    out.mkdir(exist_ok=True)
    # DIR holds one run: the manifest lists old and new files while they are written
    # (an interrupted write leaves every file listed), then only the new ones.
    planned = ["log.json", *(f"{stem}.png" for stem in figures)]
    planned += ["animation.gif"] if args.animate else []
    planned.append("summary.txt")
    _write_manifest(out, sorted(set(previous) | set(planned)), str(args.scenario))
    written = [write_atomic(out / "log.json", json.dumps(_json_clean(run.to_dict())) + "\n")]
    for stem, fig in figures.items():
        written.append(plotting.save_figure(fig, out / f"{stem}.png", dpi=150))
    if args.animate:
        written.append(
            plotting.animate_run(run, out / "animation.gif", fps=args.fps, max_frames=args.frames)
        )
    wall = time.perf_counter() - wall0
    text = _summary(run, wall, written)
    write_atomic(out / "summary.txt", text + "\n")
    for name in sorted(set(previous) - set(planned)):
        stale = out / name
        if stale.is_file() or stale.is_symlink():
            stale.unlink()
            log.info("removed %s (written by the previous simulate into %s)", stale, out)
    _write_manifest(out, planned, str(args.scenario))
    sys.stdout.write(text + "\n")
    return 0 if run.success else 1


# -- physics ---------------------------------------------------------------------------
def _add_physics(sub: Any) -> None:
    p = sub.add_parser(
        "physics",
        help="replay a simulate log in MuJoCo: slip, tilt, lost supports, falls",
        description=(
            "Replay DIR/log.json of `mrs-convex simulate` (a mission, transport or "
            "reconfiguration) in the MuJoCo rigid-body engine and judge it: slip of the "
            "object against the formation <= 1 cm, tilt <= 0.5 deg, no fall. Writes "
            "OUT/physics.json (per step), OUT/physics.txt and OUT/physics.png. Needs the "
            'optional extra: pip install "mrs_convex[physics]". Exit code 0 if the motion '
            "holds, 1 if not, 2 on bad input."
        ),
    )
    p.add_argument("log", help="log.json written by `mrs-convex simulate ... --out DIR`")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--mass", type=float, default=None, help="object mass, kg (default 20)")
    p.add_argument(
        "--h", type=float, default=None, help="centre-of-mass height above the tops, m (0.15)"
    )
    p.add_argument("--mu", type=float, default=None, help="friction coefficient (default 0.5)")
    p.add_argument("--r", type=float, default=None, help="robot radius, m (default: the log's)")
    p.add_argument(
        "--each-stage",
        action="store_true",
        help="start every stage from its logged pose at rest (judge each stage alone)",
    )
    p.add_argument(
        "--interpolation",
        choices=["smooth", "linear"],
        default="smooth",
        help="robot motion between samples: continuous velocity (default) or velocity steps",
    )
    p.add_argument("--no-plots", action="store_true", help="skip physics.png")
    p.set_defaults(func=cmd_physics)


def cmd_physics(args: argparse.Namespace) -> int:
    """Run ``mrs-convex physics``: replay, print the summary, write the report files."""
    from . import physics
    from .params import DynamicsParams

    physics.require_mujoco()  # DependencyError (exit 2) before anything is written
    out = Path(args.out)
    _check_output_dir(out)
    overrides = {
        k: v
        for k, v in (("object_mass", args.mass), ("com_height", args.h), ("mu", args.mu))
        if v is not None
    }
    dynamics = DynamicsParams(**overrides)
    record = physics.motion_record(args.log, r=args.r)  # bad log -> exit 2, nothing written
    report = physics.replay(
        record,
        dynamics=dynamics,
        each_stage=args.each_stage,
        interpolation=args.interpolation,
    )
    out.mkdir(exist_ok=True)
    written = physics.write_report(report, out, plots=not args.no_plots)
    # Written into a simulate DIR: listed in its manifest, so that DIR still holds one run.
    _add_to_manifest(out, [Path(p).name for p in written])
    sys.stdout.write(report.summary() + "\n")
    sys.stdout.write("  wrote " + ", ".join(str(p) for p in written) + "\n")
    return 0 if report.holds else 1


# -- entry point ---------------------------------------------------------------------------
#: Subcommand registrars, in display order. Append yours (``_add_simulate``, ...).
SUBCOMMANDS: list[Callable[[Any], None]] = [
    _add_solve,
    _add_bench,
    _add_campaign,
    _add_simulate,
    _add_physics,
]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="mrs-convex",
        description="Severe-fault accommodation in multi-robot transportation (C. Wang).",
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more logging")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in SUBCOMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``mrs-convex``; returns the exit code (2 on a user-facing error)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        sys.stderr.write(f"mrs-convex {args.command}: interrupted\n")
        return 130
    except (CliError, MrsConvexError, OSError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        sys.stderr.write(f"mrs-convex {args.command}: error: {msg}\n")
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
