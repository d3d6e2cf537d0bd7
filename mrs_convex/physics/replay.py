"""Replay a logged mission or stage in MuJoCo and judge it: slip, tilt, lost contacts, falls.

:func:`replay` builds the scene of :mod:`mrs_convex.physics.model` for the record's
object and robots, lets the object settle on the robots at the first sample, then drives
the robots through every logged interval (a constant velocity over each interval, as the
kinematic model integrates it) and measures after each one:

slip
    Horizontal distance between the object's frame origin (its centroid c_o, on the
    bottom face) and where the formation carries it (the logged c_o), m. The kinematic
    model assumes 0: the object moves rigidly with the robots.
yaw
    Rotation of the object about the vertical, degrees (the formation does not rotate).
tilt
    Angle between the object's normal and the vertical, degrees.
drop
    How far the object's centre of mass is below its resting height, m.
lost contacts
    Robots that should support (state SUPPORT or SLIDE over the interval) whose top is
    more than ``contact_tol`` (1 mm) below the object's bottom face, or no longer under
    its footprint. (The engine's own contact list, ``contact``, also drops a support
    that a micrometre bounce separates for one step; the gap does not.)
fell
    The object fell: tilt above ``fall_tilt`` (10 deg) or drop above ``fall_drop``
    (5 cm). A fallen object is not replayed further (see ``each_stage``).

Verdict (:class:`ReplayThresholds`): the motion *holds* when, over every stage, the slip
stays <= 1 cm, the tilt <= 0.5 deg, and the object never falls. PHYSICS.md (beside the
checkout) explains these numbers: the thesis's instant velocity steps slip on the first
step and fall within about 0.1 s; the same paths with |a| <= 2.5-4 m/s^2 slip 5-8 mm.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidInputError
from ..fileio import write_atomic
from ..params import DynamicsParams
from .adapters import motion_record
from .model import PhysicsSettings, SlabScene, quat_to_mat, require_mujoco
from .record import LOWERED, STATE_NAMES, MotionRecord

__all__ = ["ReplayReport", "ReplayThresholds", "StageReport", "replay", "write_report"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, kw_only=True)
class ReplayThresholds:
    """What a replay accepts (verdict) and what counts as a fall.

    Attributes
    ----------
    slip
        Largest accepted slip of the object against the formation, m (1 cm).
    tilt
        Largest accepted tilt, degrees (0.5 deg).
    fall_tilt
        A tilt above this is a fall, degrees.
    fall_drop
        A drop of the centre of mass below its resting height above this is a fall, m.
    contact_tol
        A support whose top is farther than this below the object's bottom face has lost
        contact, m.
    """

    slip: float = 0.01
    tilt: float = 0.5
    fall_tilt: float = 10.0
    fall_drop: float = 0.05
    contact_tol: float = 0.001

    def __post_init__(self) -> None:
        for name in ("slip", "tilt", "fall_tilt", "fall_drop", "contact_tol"):
            v = getattr(self, name)
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or (v <= 0)
            ):
                raise InvalidInputError(f"ReplayThresholds.{name} must be > 0, got {v!r}")
        if self.fall_tilt < self.tilt:
            raise InvalidInputError(
                f"ReplayThresholds.fall_tilt ({self.fall_tilt}) must be >= tilt ({self.tilt})"
            )

    def as_dict(self) -> dict[str, Any]:
        """Plain dictionary (for logs)."""
        return dataclasses.asdict(self)


def _first(t: FloatArray, mask: NDArray[np.bool_]) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _fin(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


@dataclass
class StageReport:
    """The replay of one stage.

    Attributes
    ----------
    kind, label
        From the record's :class:`~mrs_convex.physics.record.StageSpan`.
    start, end
        Sample range (both included).
    t0, t1
        Times of the first and last sample, s.
    ran
        Whether the stage was replayed (not after a fall, unless ``each_stage``).
    restarted
        The stage started from the logged pose at rest (first stage, or ``each_stage``).
    max_slip, max_tilt, max_yaw, max_drop
        Largest slip (m), tilt (deg), |yaw| (deg) and drop (m) over the stage (NaN if not
        ran).
    t_slip, t_tilt, t_fall
        First time the slip / tilt exceeded its threshold, and the time of the fall, s.
    fell
        The object fell during the stage.
    lost_robots
        Robots that lost contact at some sample while they should support.
    max_lost
        Most robots out of contact at one sample.
    holds
        Replayed, slip and tilt within the thresholds, no fall.
    """

    kind: str
    label: str
    start: int
    end: int
    t0: float
    t1: float
    ran: bool = False
    restarted: bool = False
    max_slip: float = math.nan
    max_tilt: float = math.nan
    max_yaw: float = math.nan
    max_drop: float = math.nan
    t_slip: float | None = None
    t_tilt: float | None = None
    t_fall: float | None = None
    fell: bool = False
    lost_robots: tuple[int, ...] = ()
    max_lost: int = 0
    holds: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (NaN as None)."""
        out = dataclasses.asdict(self)
        for k in ("max_slip", "max_tilt", "max_yaw", "max_drop"):
            out[k] = _fin(out[k])
        out["lost_robots"] = list(self.lost_robots)
        return out


@dataclass
class ReplayReport:
    """Per-step measurements of a replay, per-stage summaries and the verdict.

    Per-step arrays share the first axis with ``record.t``; samples that were not
    simulated (after a fall) hold NaN (floats) or False (flags) and ``ran`` is False.

    Attributes
    ----------
    record
        What was replayed.
    slip, yaw, tilt, drop
        (T,) m, deg, deg, m (see the module docstring).
    contact
        (T, n) each robot's top touches the object (MuJoCo's contact list).
    gap
        (T, n) distance from each robot's top to the object's bottom face, m.
    lost
        (T, n) the robot should support, but its gap exceeds ``contact_tol`` or it is
        outside the object's footprint.
    fell
        (T,) the object has fallen (since the last restart).
    ran
        (T,) the sample was simulated.
    position, quaternion
        (T, 3) the object frame's origin (c_o on its bottom face), m, and (T, 4) its
        orientation (w, x, y, z): where the slab is (:meth:`slab_polygon`).
    stages
        One :class:`StageReport` per stage.
    thresholds, dynamics, settings
        What the replay used.
    each_stage
        Every stage restarted from its logged pose at rest.
    interpolation
        ``"smooth"`` or ``"linear"`` (see :func:`replay`).
    wall
        Wall-clock time of the replay, s.
    physics_steps
        MuJoCo steps taken (settling included).
    mujoco_version
        The engine's version.
    """

    record: MotionRecord
    slip: FloatArray
    yaw: FloatArray
    tilt: FloatArray
    drop: FloatArray
    contact: NDArray[np.bool_]
    gap: FloatArray
    lost: NDArray[np.bool_]
    fell: NDArray[np.bool_]
    ran: NDArray[np.bool_]
    position: FloatArray
    quaternion: FloatArray
    stages: list[StageReport]
    thresholds: ReplayThresholds
    dynamics: DynamicsParams
    settings: PhysicsSettings
    each_stage: bool = False
    interpolation: str = "smooth"
    wall: float = 0.0
    physics_steps: int = 0
    mujoco_version: str = ""
    problems: list[str] = field(default_factory=list)

    @property
    def t(self) -> FloatArray:
        """(T,) sample times, s."""
        return self.record.t

    @property
    def holds(self) -> bool:
        """Every stage was replayed and stayed within the thresholds without a fall."""
        return not self.problems

    @property
    def verdict(self) -> str:
        """``"holds"`` or ``"fails: "`` and the problems, one sentence."""
        return "holds" if self.holds else "fails: " + "; ".join(self.problems)

    @property
    def max_slip(self) -> float:
        """Largest slip over the replayed samples, m."""
        return float(np.nanmax(self.slip)) if np.any(self.ran) else math.nan

    @property
    def max_tilt(self) -> float:
        """Largest tilt over the replayed samples, deg."""
        return float(np.nanmax(self.tilt)) if np.any(self.ran) else math.nan

    @property
    def n_lost(self) -> NDArray[np.int_]:
        """(T,) robots out of contact while they should support."""
        return self.lost.sum(axis=1)

    @property
    def fell_at(self) -> float | None:
        """Time of the first fall, s, or ``None``."""
        return _first(self.t, self.fell)

    def slab_polygon(self, k: int) -> FloatArray:
        """(m, 2) the slab's footprint at sample ``k``: its bottom face seen from above.

        The record's polygon (vertices relative to c_o) rotated by the engine's
        orientation and placed at its position, projected on the ground. NaN if the
        sample was not simulated.
        """
        rel = self.record.polygon.vertices - self.record.polygon.centroid
        if not self.ran[k]:
            return np.full(rel.shape, np.nan)
        rot = quat_to_mat(self.quaternion[k])
        world = np.c_[rel, np.zeros(len(rel))] @ rot.T + self.position[k]
        return world[:, :2]

    def to_dict(self, arrays: bool = True) -> dict[str, Any]:
        """JSON-able form; per-step arrays (NaN as None) when ``arrays``."""
        rec = self.record
        out: dict[str, Any] = {
            "verdict": self.verdict,
            "holds": self.holds,
            "problems": list(self.problems),
            "max_slip": _fin(self.max_slip),
            "max_tilt": _fin(self.max_tilt),
            "fell_at": self.fell_at,
            "thresholds": self.thresholds.as_dict(),
            "dynamics": self.dynamics.as_dict(),
            "settings": self.settings.as_dict(),
            "each_stage": self.each_stage,
            "interpolation": self.interpolation,
            "robot_ids": list(rec.robot_ids),
            "robot_radius": rec.r,
            "object": {"vertices": rec.polygon.vertices.tolist()},
            "stages": [s.to_dict() for s in self.stages],
            "wall": self.wall,
            "physics_steps": self.physics_steps,
            "mujoco_version": self.mujoco_version,
            "states": dict(STATE_NAMES),
        }
        if arrays:

            def clean(a: FloatArray) -> list[float | None]:
                return [None if not math.isfinite(x) else float(x) for x in a]

            out["t"] = rec.t.tolist()
            out["slip"] = clean(self.slip)
            out["yaw"] = clean(self.yaw)
            out["tilt"] = clean(self.tilt)
            out["drop"] = clean(self.drop)
            out["position"] = [clean(row) for row in self.position]
            out["quaternion"] = [clean(row) for row in self.quaternion]
            out["n_lost"] = self.n_lost.tolist()
            out["lost"] = self.lost.astype(int).tolist()
            out["fell"] = self.fell.tolist()
            out["ran"] = self.ran.tolist()
            out["state"] = rec.state.tolist()
        return out

    def summary(self) -> str:
        """A few lines for a terminal: verdict, model, one line per stage."""
        rec, th, dyn = self.record, self.thresholds, self.dynamics
        lines = [
            f"physics replay (MuJoCo {self.mujoco_version}): "
            + ("HOLDS" if self.holds else "FAILS"),
            f"  object {dyn.object_mass:g} kg, centre of mass {dyn.com_height:g} m above the "
            f"robot tops, mu = {dyn.mu:g}; {rec.n} robots, r = {rec.r:g} m",
            f"  thresholds: slip <= {th.slip * 1e3:g} mm, tilt <= {th.tilt:g} deg, no fall "
            f"(fall: tilt > {th.fall_tilt:g} deg or drop > {th.fall_drop * 1e2:g} cm)",
            f"  {'stage':<34} {'t0':>8} {'t1':>8} {'slip mm':>9} {'tilt deg':>9} "
            f"{'lost':>5}  result",
        ]
        for s in self.stages:
            if not s.ran:
                lines.append(
                    f"  {s.label:<34} {s.t0:8.3f} {s.t1:8.3f} {'-':>9} {'-':>9} {'-':>5}  "
                    "not replayed (the object had fallen)"
                )
                continue
            notes = []
            if s.fell:
                notes.append(f"FELL at {s.t_fall:.3f} s")
            if s.t_slip is not None:
                notes.append(f"slip > {th.slip * 1e3:g} mm at {s.t_slip:.3f} s")
            if s.t_tilt is not None:
                notes.append(f"tilt > {th.tilt:g} deg at {s.t_tilt:.3f} s")
            result = "holds" if s.holds else ", ".join(notes)
            lines.append(
                f"  {s.label:<34} {s.t0:8.3f} {s.t1:8.3f} {s.max_slip * 1e3:9.2f} "
                f"{s.max_tilt:9.3f} {s.max_lost:5d}  {result}"
            )
        lines.append(
            f"  wall {self.wall:.2f} s, {self.physics_steps:,} physics steps of "
            f"{self.settings.timestep * 1e3:g} ms"
            + (", each stage from its logged pose" if self.each_stage else "")
        )
        return "\n".join(lines)


def _measure(
    scene: SlabScene,
    rec: MotionRecord,
    qpos: FloatArray,
    sl: slice,
    th: ReplayThresholds,
    com_rest: float,
    slip: FloatArray,
    yaw: FloatArray,
    tilt: FloatArray,
    drop: FloatArray,
    gap: FloatArray,
    lost: NDArray[np.bool_],
) -> None:
    """Fill the per-sample measurements of the samples ``sl`` from their engine states.

    ``qpos`` (K, nq) holds the state after each sample (free joint first: position,
    quaternion; then the robots' x, y, z); the arrays are written in place. A sample's
    supports are the robots not LOWERED over the interval that ends there (at a stage's
    first sample: the interval that starts there).
    """
    pos = qpos[:, 0:3]
    rot = quat_to_mat(qpos[:, 3:7])
    carried = rec.carried[sl]
    slip[sl] = np.hypot(pos[:, 0] - carried[:, 0], pos[:, 1] - carried[:, 1])
    tilt[sl] = np.degrees(np.arccos(np.clip(rot[:, 2, 2], -1.0, 1.0)))
    yaw[sl] = np.degrees(np.arctan2(rot[:, 1, 0], rot[:, 0, 0]))
    drop[sl] = com_rest - (pos[:, 2] + rot[:, 2, 2] * scene.dynamics.com_height)
    robots = qpos[:, scene.joint_slice].reshape(-1, scene.n, 3)
    g, inside = scene.gaps_of(pos, rot, robots)
    gap[sl] = g
    idx = np.arange(sl.start, sl.stop)
    expected = rec.state[np.maximum(idx - 1, sl.start)] != LOWERED
    lost[sl] = expected & ((g > th.contact_tol) | ~inside)


def replay(
    source: Any,
    *,
    dynamics: DynamicsParams | None = None,
    settings: PhysicsSettings | None = None,
    thresholds: ReplayThresholds | None = None,
    r: float | None = None,
    each_stage: bool = False,
    interpolation: str = "smooth",
) -> ReplayReport:
    """Run a logged mission or stage in MuJoCo and report slip, tilt, contacts and falls.

    Parameters
    ----------
    source
        ``log.json`` path, its JSON, a result object (``MissionResult``,
        ``TransportResult``, ``ReconfigurationResult``, ``TransportLegs``,
        ``ScenarioRun``) or its ``to_dict()``, or a :class:`MotionRecord`
        (:func:`~mrs_convex.physics.adapters.motion_record`).
    dynamics
        Mass, centre-of-mass height h and friction μ of the object (default 20 kg,
        0.15 m, 0.5).
    settings
        Engine settings (:class:`PhysicsSettings`).
    thresholds
        Verdict thresholds (:class:`ReplayThresholds`: slip 1 cm, tilt 0.5 deg, no fall).
    r
        Robot radius, m (default: the log's, else 0.1 m).
    each_stage
        Start every stage from its logged pose at rest (judges each stage on its own).
        Default: one continuous run; after a fall the later stages are not replayed.
    interpolation
        How the robots move between logged samples. ``"smooth"`` (default): through
        every logged position at its time with a continuous velocity -- a cubic Hermite
        segment per interval whose node velocity is the derivative of the parabola
        through the three neighbouring samples, (dt_k u_{k-1} + dt_{k-1} u_k) /
        (dt_{k-1} + dt_k) with u the logged step velocities, and 0 where a run starts
        and at the last sample. It is exact for constant accelerations, and an
        acceleration of the log (Δv / dt) reaches the object as that acceleration.
        ``"linear"``: the kinematic model literally, a constant velocity per step; every
        velocity change is then an impulse the engine spreads over one physics step
        (Δv / 0.5 ms), and the slip it causes depends on the physics time step.

    Returns
    -------
    ReplayReport

    Raises
    ------
    DependencyError
        MuJoCo is not installed (``pip install "mrs_convex[physics]"``).
    InvalidInputError
        The source is not a usable log (the message names the missing field).
    """
    mujoco = require_mujoco()
    rec = motion_record(source, r=r)
    dyn = DynamicsParams() if dynamics is None else dynamics
    cfg = PhysicsSettings() if settings is None else settings
    th = ReplayThresholds() if thresholds is None else thresholds
    if not isinstance(th, ReplayThresholds):
        raise InvalidInputError(f"thresholds must be a ReplayThresholds, got {thresholds!r}")
    if interpolation not in ("smooth", "linear"):
        raise InvalidInputError(
            f"interpolation must be 'smooth' or 'linear', got {interpolation!r}"
        )
    wall0 = time.perf_counter()
    scene = SlabScene(rec.polygon, rec.n, rec.r, dyn, cfg)
    T, n = rec.t.shape[0], rec.n
    slip = np.full(T, np.nan)
    yaw = np.full(T, np.nan)
    tilt = np.full(T, np.nan)
    drop = np.full(T, np.nan)
    contact = np.zeros((T, n), dtype=bool)
    gap = np.full((T, n), np.nan)
    lost = np.zeros((T, n), dtype=bool)
    fell = np.zeros(T, dtype=bool)
    ran = np.zeros(T, dtype=bool)
    h_step = cfg.timestep
    com_rest = cfg.top_height + dyn.com_height
    cos_fall = math.cos(math.radians(th.fall_tilt))
    h = dyn.com_height
    qpos = np.full((T, scene.model.nq), np.nan)  # the engine's state at every sample
    data = scene.data

    def sample(k: int) -> bool:
        """Keep sample k's state and contacts; True if the object has fallen."""
        qp = data.qpos
        qpos[k] = qp
        contact[k] = scene.touching()
        ran[k] = True
        qx, qy = qp[4], qp[5]
        r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
        fallen = r22 < cos_fall or com_rest - (qp[2] + r22 * h) > th.fall_drop
        fell[k] = fallen
        return bool(fallen)

    # node velocities of the smooth interpolation (see the docstring)
    dts = np.diff(rec.t)
    u = np.diff(rec.robots, axis=0) / dts[:, None, None]
    nodes = np.zeros_like(rec.robots)
    w_prev, w_next = dts[1:, None, None], dts[:-1, None, None]
    nodes[1:-1] = (w_prev * u[:-1] + w_next * u[1:]) / (w_prev + w_next)
    smooth = interpolation == "smooth"
    steps_of = np.maximum(1, np.rint(dts / h_step).astype(np.int64))
    # changes[k]: the state of interval k + 1 differs from that of interval k
    changes = np.any(rec.state[1:-1] != rec.state[:-2], axis=1)

    reports: list[StageReport] = []
    fallen = False
    for i, sp in enumerate(rec.stages):
        rep = StageReport(
            sp.kind, sp.label, sp.start, sp.end, float(rec.t[sp.start]), float(rec.t[sp.end])
        )
        reports.append(rep)
        restart = i == 0 or each_stage
        if fallen and not restart:
            continue
        if restart:
            scene.reset(rec.carried[sp.start], rec.robots[sp.start], rec.state[sp.start])
            fallen = False
        rep.ran, rep.restarted = True, restart
        fallen = sample(sp.start)
        last = sp.start
        # runs of intervals in one robot state, each driven in one vectorised pass
        cuts = [
            sp.start,
            *(int(c) for c in np.flatnonzero(changes[sp.start : sp.end - 1]) + sp.start + 1),
            sp.end,
        ]
        for k, e in itertools.pairwise(cuts):
            if fallen:
                break
            ks = np.arange(k, e)
            v_from = v_to = None
            if smooth:
                v_from = nodes[ks].copy()
                if k == sp.start and restart:
                    v_from[0] = 0.0
                v_to = nodes[ks + 1]
            scene.set_state(rec.state[k])
            targets = scene.servo_targets(
                rec.robots[ks],
                rec.robots[ks + 1],
                rec.state[k],
                steps_of[ks],
                v_from=v_from,
                v_to=v_to,
                durations=dts[ks] if smooth else None,
            )
            marks = np.cumsum(steps_of[ks])
            done: list[int] = []

            def on_mark(j: int, ks: NDArray[np.int_] = ks, done: list[int] = done) -> bool:
                done.append(int(ks[j]) + 1)
                return sample(int(ks[j]) + 1)

            scene.drive(targets, marks, on_mark)
            last = done[-1]
            fallen = bool(fell[last])
        sl = slice(sp.start, last + 1)
        _measure(scene, rec, qpos[sl], sl, th, com_rest, slip, yaw, tilt, drop, gap, lost)
        tt = rec.t[sl]
        rep.max_slip = float(np.max(slip[sl]))
        rep.max_tilt = float(np.max(tilt[sl]))
        rep.max_yaw = float(np.max(np.abs(yaw[sl])))
        rep.max_drop = float(np.max(drop[sl]))
        rep.t_slip = _first(tt, slip[sl] > th.slip)
        rep.t_tilt = _first(tt, tilt[sl] > th.tilt)
        rep.t_fall = _first(tt, fell[sl])
        rep.fell = rep.t_fall is not None
        lost_any = np.any(lost[sl], axis=0)
        rep.lost_robots = tuple(rec.robot_ids[j] for j in np.flatnonzero(lost_any))
        rep.max_lost = int(np.max(lost[sl].sum(axis=1)))
        rep.holds = rep.t_slip is None and rep.t_tilt is None and not rep.fell

    problems: list[str] = []
    for rep in reports:
        if not rep.ran:
            problems.append(f"{rep.label} not replayed (the object had fallen)")
            continue
        if rep.fell:
            problems.append(f"{rep.label}: the object fell at t = {rep.t_fall:.3f} s")
        if rep.t_slip is not None:
            problems.append(
                f"{rep.label}: slip {rep.max_slip * 1e3:.1f} mm > {th.slip * 1e3:g} mm "
                f"(first at t = {rep.t_slip:.3f} s)"
            )
        if rep.t_tilt is not None:
            problems.append(
                f"{rep.label}: tilt {rep.max_tilt:.2f} deg > {th.tilt:g} deg "
                f"(first at t = {rep.t_tilt:.3f} s)"
            )
    wall = time.perf_counter() - wall0
    report = ReplayReport(
        record=rec,
        slip=slip,
        yaw=yaw,
        tilt=tilt,
        drop=drop,
        contact=contact,
        gap=gap,
        lost=lost,
        fell=fell,
        ran=ran,
        position=qpos[:, 0:3].copy(),
        quaternion=qpos[:, 3:7].copy(),
        stages=reports,
        thresholds=th,
        dynamics=dyn,
        settings=cfg,
        each_stage=each_stage,
        interpolation=interpolation,
        wall=wall,
        physics_steps=scene.steps,
        mujoco_version=str(mujoco.__version__),
        problems=problems,
    )
    logger.info("physics replay: %s (%.2f s wall)", report.verdict, wall)
    return report


def write_report(
    report: ReplayReport, out: str | os.PathLike[str], *, plots: bool = True
) -> list[Path]:
    """Write ``physics.json``, ``physics.txt`` and (with ``plots``) ``physics.png`` into ``out``.

    Every file is written atomically (:mod:`mrs_convex.fileio`); ``out`` must exist.
    """
    import json

    d = Path(out)
    if not d.is_dir():
        raise InvalidInputError(f"output directory {d} does not exist")
    written = [
        write_atomic(d / "physics.json", json.dumps(report.to_dict()) + "\n"),
        write_atomic(d / "physics.txt", report.summary() + "\n"),
    ]
    if plots:
        from .plots import replay_figure, save_replay_figure

        fig = replay_figure(report)
        written.append(save_replay_figure(fig, d / "physics.png"))
    return written
