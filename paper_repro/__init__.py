"""Reproduction of every figure of the thesis: ``python -m paper_repro``.

The package :mod:`mrs_convex` computes; this package only sets up each figure's
scenario (``scenarios/fig_X_Y.toml``), calls the package's stages, draws the result and
checks that the run shows the events the thesis narrates (``shared/FIGURES.md``).

* :mod:`paper_repro.registry` -- the figure slots, :func:`~paper_repro.registry.figure`
  (register a builder), :class:`~paper_repro.registry.FigureResult`,
  :class:`~paper_repro.registry.Checks`, :class:`~paper_repro.registry.NotBuilt`.
* :mod:`paper_repro.context` -- :class:`~paper_repro.context.Context` handed to builders.
* :mod:`paper_repro.runner` -- :func:`~paper_repro.runner.run_figures`: PNGs,
  ``events.json``, ``report.md``.
* ``figs_*.py`` -- the builders, by chapter (discovered automatically).

See ``paper_repro/README.md`` for how to add a figure.
"""

from __future__ import annotations

from .context import Context
from .registry import (
    Checks,
    FigureResult,
    NotBuilt,
    all_specs,
    figure,
    require,
    resolve_names,
)
from .runner import RunSummary, run_figures

__all__ = [
    "Checks",
    "Context",
    "FigureResult",
    "NotBuilt",
    "RunSummary",
    "all_specs",
    "figure",
    "require",
    "resolve_names",
    "run_figures",
]
