"""One QP backend registry for the formation SCP and the safety filter.

Every backend has one canonical name ``"<family>:<solver>"``:

* ``"direct:daqp"`` -- DAQP called directly on preallocated dense arrays
  (:mod:`.daqp_direct`; the safety filter's default);
* ``"qpsolvers:<name>"`` -- any installed qpsolvers backend through
  :func:`qpsolvers.solve_qp` (:mod:`.qpsolvers_`; ``qpsolvers:daqp`` is the formation
  SCP's default);
* ``"cvxpy:<SOLVER>"`` -- a cvxpy Parameter problem per shape (:mod:`.cvxpy_`).

As in qpsolvers (``solve_function[name] = ...`` guarded by a try-import), a family is
registered with a lookup of its installed solvers that tries the import, and
:func:`make_backend` builds the one named. A backend is an object with ``name``,
``family``, ``solver``, ``dense`` (which matrix kind it wants) and
``solve(QPProblem) -> QPSolution``; it raises :class:`~mrs_convex.exceptions.SolverError`
when the solver itself fails and returns ``found=False`` when it finds no answer.

Short forms (:func:`resolve_backend`): ``"cvxpy"`` = ``cvxpy:CLARABEL``,
``"qpsolvers"`` = ``qpsolvers:daqp``, ``"direct"`` = ``direct:daqp``, and a bare solver
name is the qpsolvers backend of that name if installed, else the cvxpy one (so
``"daqp"`` is ``qpsolvers:daqp`` everywhere). The old ``"family/solver"`` spelling of the
safety filter is still read, with a :class:`DeprecationWarning`. An unknown or
uninstalled name raises :class:`~mrs_convex.exceptions.InvalidInputError` listing what
is installed.

Where a new backend goes: one module here with a class like :class:`.daqp_direct.DaqpDirect`
and one :func:`register_family` call below.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from ..exceptions import InvalidInputError
from .problem import QPProblem, QPSolution

__all__ = [
    "QPBackend",
    "QPProblem",
    "QPSolution",
    "available_backends",
    "backend_names",
    "make_backend",
    "register_family",
    "resolve_backend",
    "solve_qp",
]


class QPBackend(Protocol):
    """What :func:`make_backend` returns."""

    name: str
    family: str
    solver: str
    dense: bool

    def solve(self, problem: QPProblem) -> QPSolution:  # pragma: no cover - protocol
        ...


@dataclass(frozen=True)
class _Family:
    name: str
    installed: Callable[[], tuple[str, ...]]
    factory: Callable[[str, dict[str, Any] | None], QPBackend]
    case: str  # "lower" or "upper": how solver names are spelled in this family
    default: str


_FAMILIES: dict[str, _Family] = {}


def register_family(
    name: str,
    installed: Callable[[], tuple[str, ...]],
    factory: Callable[[str, dict[str, Any] | None], QPBackend],
    *,
    case: str = "lower",
    default: str,
) -> None:
    """Register a backend family (``installed`` is called lazily, once, and may import)."""
    _FAMILIES[name] = _Family(name, functools.cache(installed), factory, case, default)


def _direct_installed() -> tuple[str, ...]:
    try:
        import daqp  # noqa: F401
    except ImportError:  # pragma: no cover - daqp is a dependency
        return ()
    return ("daqp",)


def _direct_factory(solver: str, settings: dict[str, Any] | None) -> QPBackend:
    from .daqp_direct import DaqpDirect

    return DaqpDirect(solver, settings)


def _qpsolvers_installed() -> tuple[str, ...]:
    from .qpsolvers_ import installed

    return installed()


def _qpsolvers_factory(solver: str, settings: dict[str, Any] | None) -> QPBackend:
    from .qpsolvers_ import QpsolversBackend

    return QpsolversBackend(solver, settings)


def _cvxpy_installed() -> tuple[str, ...]:
    from .cvxpy_ import installed

    return installed()


def _cvxpy_factory(solver: str, settings: dict[str, Any] | None) -> QPBackend:
    from .cvxpy_ import CvxpyBackend

    return CvxpyBackend(solver, settings)


register_family("direct", _direct_installed, _direct_factory, default="daqp")
register_family("qpsolvers", _qpsolvers_installed, _qpsolvers_factory, default="daqp")
register_family("cvxpy", _cvxpy_installed, _cvxpy_factory, case="upper", default="CLARABEL")


def available_backends(families: tuple[str, ...] | None = None) -> dict[str, list[str]]:
    """Installed solvers per family: ``{"direct": [...], "qpsolvers": [...], "cvxpy": [...]}``.

    ``families`` limits the lookup (``("qpsolvers",)`` avoids importing cvxpy).
    """
    names = tuple(_FAMILIES) if families is None else families
    return {f: list(_FAMILIES[f].installed()) for f in names if f in _FAMILIES}


def backend_names(families: tuple[str, ...] | None = None) -> list[str]:
    """Canonical names of every installed backend (``"direct:daqp"``, ...)."""
    return [f"{fam}:{s}" for fam, solvers in available_backends(families).items() for s in solvers]


def _installed_list(families: tuple[str, ...]) -> str:
    return ", ".join(backend_names(families)) or "none"


def resolve_backend(name: str, *, families: tuple[str, ...] | None = None) -> tuple[str, str]:
    """Parse a backend name into ``(family, solver)`` (module docstring for the forms).

    Parameters
    ----------
    name
        ``"family:solver"`` or a short form.
    families
        The families the caller can use (default: every registered one).

    Raises
    ------
    InvalidInputError
        Malformed name, unknown family, or a solver that is not installed; the message
        lists the installed backends.
    """
    fams = tuple(_FAMILIES) if families is None else families
    if not isinstance(name, str) or not name.strip():
        raise InvalidInputError(f"backend must be a string like 'qpsolvers:daqp', got {name!r}")
    text = name.strip()
    if "/" in text and ":" not in text:
        new = text.replace("/", ":", 1)
        warnings.warn(
            f"backend name {name!r} uses the old 'family/solver' spelling; write {new!r}",
            DeprecationWarning,
            stacklevel=3,
        )
        text = new
    if ":" in text:
        family, solver = (t.strip() for t in text.split(":", 1))
        family = family.lower()
    elif text.lower() in fams:
        family = text.lower()
        solver = _FAMILIES[family].default
    else:
        family = solver = ""
        for fam in ("qpsolvers", "cvxpy"):
            if fam not in fams:
                continue
            spelled = text.upper() if _FAMILIES[fam].case == "upper" else text.lower()
            if spelled in _FAMILIES[fam].installed():
                family, solver = fam, spelled
                break
        if not family:
            raise InvalidInputError(f"unknown backend {name!r}; installed: {_installed_list(fams)}")
    if family not in fams:
        quoted = ", ".join(repr(f) for f in fams)
        raise InvalidInputError(
            f"backend family must be one of {quoted}, got {family!r} in {name!r}"
        )
    fam = _FAMILIES[family]
    solver = solver.upper() if fam.case == "upper" else solver.lower()
    if solver not in fam.installed():
        raise InvalidInputError(
            f"backend {name!r}: solver {solver!r} is not installed for {family}; "
            f"installed: {list(fam.installed())}"
        )
    return family, solver


def make_backend(
    name: str,
    settings: dict[str, Any] | None = None,
    *,
    families: tuple[str, ...] | None = None,
) -> QPBackend:
    """Build the backend ``name`` (resolved by :func:`resolve_backend`).

    ``settings`` go to the solver (``None``: the family's defaults, tight enough for a
    1e-6 verification).
    """
    family, solver = resolve_backend(name, families=families)
    return _FAMILIES[family].factory(solver, settings)


@functools.lru_cache(maxsize=16)
def _cached_backend(name: str) -> QPBackend:
    return make_backend(name)


def solve_qp(problem: QPProblem, backend: str = "direct:daqp") -> QPSolution:
    """Solve one problem with the backend ``backend`` (kept between calls, default settings).

    Consumers that solve many QPs hold their own :func:`make_backend` object instead.
    The kept backends own buffers: call this from one thread (a thread of its own needs
    its own :func:`make_backend`).
    """
    problem.check()
    return _cached_backend(backend).solve(problem)
