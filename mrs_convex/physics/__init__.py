"""Physics check of the package's motion in MuJoCo (optional extra ``physics``).

The package's balance and safety claims are made in its own kinematic world: the object
moves rigidly with the robots and never slips, tips or falls. This subpackage replays a
logged mission or stage in a real rigid-body engine (MuJoCo, CPU) and reports what a real
team would see: the object's slip against the formation, its tilt, which supports lose
contact, and whether it falls, with a verdict against documented thresholds (slip 1 cm,
tilt 0.5 deg, no fall).

Install: ``pip install "mrs_convex[physics]"`` (MuJoCo >= 3.1). Importing this package
works without MuJoCo; building a scene or replaying raises
:class:`~mrs_convex.exceptions.DependencyError` naming the install command.

* :mod:`.record` -- :class:`MotionRecord`: times, robot positions, robot states (SUPPORT /
  SLIDE / LOWERED), the carried object; what a replay runs.
* :mod:`.adapters` -- :func:`motion_record`: today's logs and results -> a record.
* :mod:`.model` -- :class:`SlabScene`: the MJCF model (convex-mesh slab, heavy robots on
  slide joints driven by a deadbeat force servo) and :class:`PhysicsSettings`; the
  object's mass, centre-of-mass height and friction are the package's
  :class:`~mrs_convex.params.DynamicsParams` (the same the safety filter limits).
* :mod:`.replay` -- :func:`replay` -> :class:`ReplayReport`; :func:`write_report`.
* :mod:`.plots` -- :func:`replay_figure`.

Example::

    from mrs_convex.physics import replay
    report = replay("out/mission/log.json")
    print(report.summary())
"""

from __future__ import annotations

from .adapters import motion_record
from .model import (
    INSTALL_HINT,
    PhysicsSettings,
    SlabScene,
    require_mujoco,
    slab_inertia,
)
from .plots import replay_figure, save_replay_figure
from .record import LOWERED, SLIDE, STATE_NAMES, SUPPORT, MotionRecord, StageSpan
from .replay import ReplayReport, ReplayThresholds, StageReport, replay, write_report

__all__ = [
    "INSTALL_HINT",
    "LOWERED",
    "SLIDE",
    "STATE_NAMES",
    "SUPPORT",
    "MotionRecord",
    "PhysicsSettings",
    "ReplayReport",
    "ReplayThresholds",
    "SlabScene",
    "StageReport",
    "StageSpan",
    "motion_record",
    "replay",
    "replay_figure",
    "require_mujoco",
    "save_replay_figure",
    "slab_inertia",
    "write_report",
]
