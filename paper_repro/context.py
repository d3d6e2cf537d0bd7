"""What a figure builder gets: where the scenario files are, and a cache shared in one run.

Formations are reused across chapters (Fig. 3.8 starts from Fig. 2.4's formation, Fig.
4.2 from Fig. 3.8's end, ...). :meth:`Context.memo` computes each shared result once per
run, whichever figure asks first, so ``--only fig_4_2`` still works on its own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from .registry import NotBuilt, require

__all__ = ["SCENARIOS_DIR", "Context"]

#: The scenario files of the figures, in the package's TOML format.
SCENARIOS_DIR = Path(__file__).resolve().parent / "scenarios"

T = TypeVar("T")


@dataclass
class Context:
    """Run-wide state handed to every builder.

    Attributes
    ----------
    out_dir
        Folder the figures are written to (builders normally need not touch it).
    scenarios_dir
        Folder of the ``fig_X_Y.toml`` scenario files.
    """

    out_dir: Path
    scenarios_dir: Path = SCENARIOS_DIR
    _memo: dict[str, Any] = field(default_factory=dict, repr=False)

    def memo(self, key: str, compute: Callable[[], T]) -> T:
        """``compute()`` once per run under ``key``; later calls return the same object."""
        if key not in self._memo:
            self._memo[key] = compute()
        return self._memo[key]

    def scenario_path(self, name: str) -> Path:
        """Path of scenario ``name`` (``"fig_2_4"`` or ``"fig_2_4.toml"``); must exist."""
        fname = name if name.endswith(".toml") else f"{name}.toml"
        path = self.scenarios_dir / fname
        if not path.is_file():
            raise NotBuilt(f"scenario file {path.name} is missing from {self.scenarios_dir}")
        return path

    def load_scenario(self, name: str) -> Any:
        """Load scenario ``name`` through the package's loader (memoised per run).

        Raises
        ------
        NotBuilt
            If :mod:`mrs_convex.scenario` has not landed or the file is missing.
        """
        mod = require("mrs_convex.scenario", "load_scenario")
        path = self.scenario_path(name)
        return self.memo(f"scenario:{path.name}", lambda: mod.load_scenario(path))
