"""The registry of figure builders: which thesis figures exist, and who builds each.

Every thesis figure of ``shared/FIGURES.md`` has a slot in :data:`THESIS_FIGURES`, in the
thesis's order. A chapter module (``paper_repro/figs_*.py``, discovered automatically)
fills a slot with :func:`figure`::

    @figure("fig_3_12", scenario="fig_3_12.toml")
    def build(ctx: Context) -> FigureResult:
        ...

A slot nobody filled is reported as ``not built: no builder registered``; a builder
that cannot run because a package stage is missing raises :class:`NotBuilt` (see
:func:`require`). Neither is ever drawn as if it had been reproduced.
"""

from __future__ import annotations

import importlib
import pkgutil
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.figure import Figure

    from mrs_convex.events import Event

    from .context import Context

__all__ = [
    "EXTRA_FIGURES",
    "REPORTED_EVENT_KINDS",
    "THESIS_FIGURES",
    "Checks",
    "FigureResult",
    "FigureSpec",
    "NotBuilt",
    "all_specs",
    "figure",
    "require",
    "resolve_names",
]

#: The 28 thesis figures: key -> caption (thesis wording, shortened).
THESIS_FIGURES: dict[str, str] = {
    "fig_1_1": "Overview of the strategies for severe fault accommodation in MRS transportation",
    "fig_2_1": "Multi-robot transportation system",
    "fig_2_2": "Euclidean distance d_ce_i",
    "fig_2_3": "Interior of a convex polygon with CCW orientation on the left half plane",
    "fig_2_4": "Initial optimal formation: 12 robots, object with 15 vertices (a)",
    "fig_2_5": "Initial optimal formation: 6 robots, object with 7 vertices (b)",
    "fig_2_6": "Initial optimal formation: 4 robots, object with 6 vertices (c)",
    "fig_3_1": "Potential forces on a robot in the IAPF potential field",
    "fig_3_2": "IAPF local minimum (a)",
    "fig_3_3": "IAPF local minimum (b)",
    "fig_3_4": "Candidate temporary targets, P_1 and P_2",
    "fig_3_5": "Repositioning a healthy robot while keeping the object balanced (a)",
    "fig_3_6": "Repositioning a healthy robot while keeping the object balanced (b)",
    "fig_3_7": "Flow chart of one-by-one repositioning keeping the object balanced",
    "fig_3_8": "Formation reconfiguration for the remaining six healthy robots of twelve (a)",
    "fig_3_9": "The resultant control force on robot 4",
    "fig_3_10": "The resultant control force on robot 11",
    "fig_3_11": "Formation reconfiguration for the remaining four healthy robots of six (b)",
    "fig_3_12": "Formation reconfiguration for the remaining three healthy robots of four (c)",
    "fig_4_1": "Resultant forces on an MRS in an IAPF potential field",
    "fig_4_2": "Transportation resumption for the remaining six healthy robots (a)",
    "fig_4_3": "The resultant control force on the entire MRS",
    "fig_4_4": "Transportation resumption for the remaining four healthy robots (b)",
    "fig_4_5": "Transportation resumption for the remaining three healthy robots (c)",
    "fig_5_1": "10-robot MRS mission I -> II -> III with six severe faults at II",
    "fig_5_2": "The resultant control force of robot 3 during repositioning",
    "fig_5_3": "The resultant control force of robot 9 during repositioning",
    "fig_5_4": "Resultant force on the four-robot MRS from location II to location III",
}

#: Figures beyond the thesis, built by the same command.
EXTRA_FIGURES: dict[str, str] = {
    "fig_5_1_safety": "Fig. 5.1 mission with the QP safety layer on: margins compared",
    "fig_5_1_physics": "Fig. 5.1 leg I -> II in MuJoCo: thesis timing vs dynamics-aware timing",
    "fig_5_1_onthemove": "Fig. 5.1 mission reconfigured on the move vs paused (dynamics on)",
}

#: Event kinds that ``events.json`` reports (the narrative ones, FIGURES.md).
REPORTED_EVENT_KINDS: tuple[str, ...] = (
    "fault",
    "local_minimum",
    "temporary_target",
    "escaped",
    "reached",
    "deferred",
    "goal_reached",
)


class NotBuilt(Exception):
    """A builder cannot build its figure (a package stage is missing); the reason is shown."""


def require(module: str, *names: str) -> Any:
    """Import ``module`` (and return it), or raise :class:`NotBuilt` saying what is missing.

    Parameters
    ----------
    module
        Dotted module name, e.g. ``"mrs_convex.formation"``.
    names
        Attributes that must exist in it, e.g. ``"solve_formation"``.
    """
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        raise NotBuilt(f"{module} is not available yet ({exc})") from exc
    missing = [n for n in names if not hasattr(mod, n)]
    if missing:
        raise NotBuilt(f"{module} has no {', '.join(missing)} yet")
    return mod


class Checks:
    """Named boolean checks computed from a run, each with a short measured detail.

    Examples
    --------
    >>> c = Checks()
    >>> c.add("all_inside", True, "min depth 0.12 m")
    >>> c.as_bools(), c.passed
    ({'all_inside': True}, True)
    """

    def __init__(self) -> None:
        self._ok: dict[str, bool] = {}
        self._detail: dict[str, str] = {}

    def add(self, name: str, ok: Any, detail: str = "") -> bool:
        """Record check ``name`` (any truthy value -> True); returns the boolean."""
        if name in self._ok:
            raise ValueError(f"check {name!r} recorded twice")
        self._ok[name] = bool(ok)
        self._detail[name] = detail
        return self._ok[name]

    def as_bools(self) -> dict[str, bool]:
        """The checks as ``{name: bool}`` (the events.json form)."""
        return dict(self._ok)

    @property
    def details(self) -> dict[str, str]:
        """``{name: measured detail}`` (shown in the report)."""
        return dict(self._detail)

    @property
    def passed(self) -> bool:
        """True when there is at least one check and all hold."""
        return bool(self._ok) and all(self._ok.values())

    def __len__(self) -> int:
        return len(self._ok)


@dataclass
class FigureResult:
    """What a builder returns: the figure and the record of what its run showed.

    Attributes
    ----------
    figure
        The matplotlib figure (saved as ``<key>.png`` by the runner, then closed).
    checks
        The narrated events / geometry of FIGURES.md column 3, as named booleans.
    events
        Events of the run (:class:`mrs_convex.events.Event` or dicts with ``kind``,
        ``robot``, ``t``, ``by``); only :data:`REPORTED_EVENT_KINDS` go to events.json.
    order
        Executed repositioning order (thesis numbers), for repositioning figures.
    travel
        Distance moved per robot, ``{thesis number: metres}``, for repositioning figures.
    scenario
        Scenario file name under ``paper_repro/scenarios/`` that the figure read.
    metrics
        Extra measured numbers worth reporting (JSON-able).
    """

    figure: Figure
    checks: Checks = field(default_factory=Checks)
    events: list[Event | dict[str, Any]] = field(default_factory=list)
    order: list[int] | None = None
    travel: dict[int, float] | None = None
    scenario: str | None = None
    metrics: dict[str, Any] = field(default_factory=dict)


Builder = Callable[["Context"], FigureResult]


@dataclass(frozen=True)
class FigureSpec:
    """One figure slot: its key, caption and builder (``None`` until registered).

    ``group`` names the figures that share memoised results (``Context.memo``): with
    ``--jobs`` > 1 a group is built in one worker process, in thesis order. ``cost`` is
    a scheduling hint only (a figure's build time in units of a typical figure's, about
    1 s): the groups with the largest total cost start first.
    """

    key: str
    title: str
    builder: Builder | None = None
    module: str | None = None
    scenario: str | None = None
    group: str | None = None
    cost: float = 1.0

    @property
    def group_key(self) -> str:
        """The group this figure is built in (its own key when it shares nothing)."""
        return self.group or self.key


_BUILDERS: dict[str, FigureSpec] = {}
_DISCOVERED = False


def figure(
    key: str, *, scenario: str | None = None, group: str | None = None, cost: float = 1.0
) -> Callable[[Builder], Builder]:
    """Decorator registering ``builder`` for figure ``key`` (a key of the thesis list).

    Parameters
    ----------
    key
        ``"fig_<chapter>_<number>"``, a key of :data:`THESIS_FIGURES` or
        :data:`EXTRA_FIGURES`.
    scenario
        The scenario file the builder reads (for the report), if any.
    group
        Figures that reuse each other's results through ``Context.memo`` (e.g. Fig. 3.8,
        3.9, 3.10 and 4.2 all start from the Fig. 3.8 run) name the same group, so that
        parallel runs build them in one process and compute the shared result once.
    cost
        Scheduling hint for parallel runs: the build time relative to a typical figure
        (default 1); the groups with the largest total cost start first, so that a long
        build does not start last. It changes nothing a figure shows.
    """
    titles = {**THESIS_FIGURES, **EXTRA_FIGURES}
    if key not in titles:
        raise ValueError(f"unknown figure key {key!r}; add it to THESIS_FIGURES or EXTRA_FIGURES")

    def register(builder: Builder) -> Builder:
        if key in _BUILDERS and _BUILDERS[key].builder is not builder:
            other = _BUILDERS[key].module
            raise ValueError(f"figure {key!r} already has a builder (in {other})")
        _BUILDERS[key] = FigureSpec(
            key, titles[key], builder, builder.__module__, scenario, group, float(cost)
        )
        return builder

    return register


def discover() -> None:
    """Import every ``paper_repro.figs_*`` module so that their builders register."""
    global _DISCOVERED
    if _DISCOVERED:
        return
    from . import __path__ as pkg_path

    for info in sorted(pkgutil.iter_modules(pkg_path), key=lambda m: m.name):
        if info.name.startswith("figs_"):
            importlib.import_module(f"{__package__}.{info.name}")
    _DISCOVERED = True


def all_specs() -> list[FigureSpec]:
    """Every figure slot in thesis order (then the extras), registered or not."""
    discover()
    titles = {**THESIS_FIGURES, **EXTRA_FIGURES}
    return [_BUILDERS.get(k, FigureSpec(k, t)) for k, t in titles.items()]


def resolve_names(names: Iterable[str]) -> list[FigureSpec]:
    """The specs named by ``names`` (``fig_3_12``, ``3_12``, ``3.12``; commas allowed).

    Raises
    ------
    ValueError
        Naming the unknown figure(s) and listing the known keys.
    """
    specs = {s.key: s for s in all_specs()}
    wanted: list[str] = []
    unknown: list[str] = []
    for raw in names:
        for part in str(raw).split(","):
            name = part.strip()
            if not name:
                continue
            key = name if name.startswith("fig_") else "fig_" + name.replace(".", "_")
            key = key.removesuffix(".png")
            if key not in specs:
                unknown.append(name)
            elif key not in wanted:
                wanted.append(key)
    if unknown:
        raise ValueError(
            f"unknown figure(s) {', '.join(map(repr, unknown))}; known: {', '.join(specs)}"
        )
    order = list(specs)
    return [specs[k] for k in sorted(wanted, key=order.index)]
