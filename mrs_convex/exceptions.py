"""The package's exception tree.

Every error the package raises on purpose derives from :class:`MrsConvexError`.
Bad input raises :class:`InvalidInputError`, which is also a :class:`ValueError`,
so ``except ValueError`` keeps working for callers that do not know the package.

::

    MrsConvexError
     +-- InvalidInputError (ValueError)     malformed polygon, array shape, parameter, scenario
     |    +-- ScenarioError                 a scenario file: names the key, value and expectation
     +-- InfeasibleError (ValueError)       the problem has no solution (too many robots, ...)
     +-- SolverError (RuntimeError)         a numerical backend failed or returned a wrong answer
     +-- MissionError (RuntimeError)        a simulated mission could not complete
     +-- DependencyError (ImportError)      an optional dependency (an extra) is not installed
     +-- CampaignError (RuntimeError)       a campaign could not run (Dask, scheduler, DIR)
     +-- CliError                           a user-facing command-line error (exit code 2)

Every exception class of the package lives here (other modules import them).
"""

from __future__ import annotations

__all__ = [
    "CampaignError",
    "CliError",
    "DependencyError",
    "InfeasibleError",
    "InvalidInputError",
    "MissionError",
    "MrsConvexError",
    "ScenarioError",
    "SolverError",
]


class MrsConvexError(Exception):
    """Base class of every error raised by :mod:`mrs_convex`."""


class InvalidInputError(MrsConvexError, ValueError):
    """An argument is malformed: wrong shape, non-finite, out of range, non-convex, ..."""


class ScenarioError(InvalidInputError):
    """A scenario file is malformed.

    Parameters
    ----------
    message
        What is wrong, naming the key, the bad value and what was expected.
    key
        Dotted path of the offending key (e.g. ``"obstacles[2].radius"``), if any.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class InfeasibleError(MrsConvexError, ValueError):
    """The requested problem has no feasible solution (e.g. too many robots for the object)."""


class SolverError(MrsConvexError, RuntimeError):
    """A numerical backend failed, or returned an answer that does not verify.

    Parameters
    ----------
    message
        Human-readable description.
    backend
        Name of the backend (e.g. ``"cvxpy:CLARABEL"``, ``"direct:daqp"``).
    """

    def __init__(self, message: str, backend: str | None = None) -> None:
        super().__init__(f"[{backend}] {message}" if backend else message)
        self.backend = backend


class MissionError(MrsConvexError, RuntimeError):
    """A simulated stage or mission could not complete (trapped, infeasible order, ...)."""


class DependencyError(MrsConvexError, ImportError):
    """An optional part of the package needs a dependency that is not installed.

    Parameters
    ----------
    message
        What is missing, naming the package, the extra that provides it and the command
        that installs it (e.g. ``pip install "mrs_convex[physics]"``).
    extra
        Name of the optional extra (``"physics"``), if any.
    """

    def __init__(self, message: str, extra: str | None = None) -> None:
        super().__init__(message)
        self.extra = extra


class CampaignError(MrsConvexError, RuntimeError):
    """A campaign could not run: missing Dask extra, unreachable scheduler, unusable DIR."""


class CliError(MrsConvexError):
    """A user-facing error of the command line (``mrs-convex`` exits with code 2)."""
