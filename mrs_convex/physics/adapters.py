"""Adapters: today's stage results and logs -> :class:`~mrs_convex.physics.record.MotionRecord`.

This is the only module of :mod:`mrs_convex.physics` that knows the layout of the stage
results; when the simulation kernel's unified trajectory lands, one adapter for it
replaces most of this file and nothing else changes.

Accepted sources (:func:`motion_record`):

* a path to the ``log.json`` that ``mrs-convex simulate ... --out DIR`` writes, or that
  JSON already loaded (``ScenarioRun.to_dict()``; kinds mission, transport,
  reconfiguration);
* a :class:`~mrs_convex.mission.MissionResult`, :class:`~mrs_convex.transport.TransportResult`,
  :class:`~mrs_convex.reposition.ReconfigurationResult`,
  :class:`~mrs_convex.scenario.TransportLegs` or :class:`~mrs_convex.scenario.ScenarioRun`,
  or their ``to_dict()``;
* a :class:`MotionRecord` (returned as is).

What each stage becomes (robot states of :mod:`mrs_convex.physics.record`):

* transport: every robot of the leg SUPPORTs; the object is carried with the logged
  centroid; robots of the mission that failed earlier are LOWERED where they were left;
* reconfiguration: every robot under the object SUPPORTs (failed ones included, Sec. 3.3),
  except the one that is moving, which SLIDEs (carries load, no friction) from the first
  to the last sample of its move; the object is carried at rest;
* transition (reconfiguration on the move, :mod:`mrs_convex.onthemove`): the survivors
  SUPPORT and move with the logged object, except the robot repositioning, which SLIDEs
  from its ``t_start`` to its ``t_end``; the failed robots are LOWERED where they failed
  (the object passes over them).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidInputError
from ..geometry import ConvexPolygon
from .record import LOWERED, SLIDE, SUPPORT, MotionRecord, StageSpan

__all__ = ["motion_record"]

FloatArray = NDArray[np.float64]

_HINT = (
    "the log was written by another version of mrs_convex or without per-step arrays; "
    "rerun `mrs-convex simulate SCENARIO.toml --out DIR` and replay DIR/log.json"
)
_TIME_TOL = 1e-9


def _need(d: Any, key: str, where: str, what: str) -> Any:
    if not isinstance(d, Mapping):
        raise InvalidInputError(f"{where}: expected a JSON object with '{key}' ({what}); {_HINT}")
    if key not in d or d[key] is None:
        raise InvalidInputError(f"{where}: missing '{key}' ({what}); {_HINT}")
    return d[key]


def _array(value: Any, shape: tuple[int | None, ...], where: str, key: str) -> FloatArray:
    """``value`` as a finite float array of the given shape (None = any length)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    ok = (
        arr is not None
        and arr.ndim == len(shape)
        and all(s is None or s == a for s, a in zip(shape, arr.shape, strict=True))
    )
    if not ok or not np.all(np.isfinite(arr)):  # type: ignore[arg-type]
        want = " x ".join("N" if s is None else str(s) for s in shape)
        got = "ragged or non-numeric" if arr is None else f"shape {arr.shape}"
        raise InvalidInputError(
            f"{where}: '{key}' must be a finite {want} array of numbers, got {got}; {_HINT}"
        )
    return arr  # type: ignore[return-value]


def _ids(value: Any, where: str, key: str = "robot_ids") -> tuple[int, ...]:
    if not isinstance(value, list | tuple) or not all(
        isinstance(v, int) and not isinstance(v, bool) for v in value
    ):
        raise InvalidInputError(f"{where}: '{key}' must be a list of robot numbers; {_HINT}")
    return tuple(int(v) for v in value)


def _polygon(vertices: Any, where: str, key: str) -> ConvexPolygon:
    v = _array(vertices, (None, 2), where, key)
    try:
        return ConvexPolygon(v)
    except InvalidInputError as exc:
        raise InvalidInputError(f"{where}: '{key}' is not a convex polygon: {exc}") from exc


class _Builder:
    """Concatenates stage segments into one record over a fixed set of robots."""

    def __init__(self, robot_ids: Sequence[int], start: FloatArray, r: float) -> None:
        self.ids = tuple(robot_ids)
        self.col = {k: i for i, k in enumerate(self.ids)}
        self.last = np.array(start, dtype=float)  # last known position of every robot
        self.t: list[float] = []
        self.q: list[FloatArray] = []
        self.s: list[NDArray[np.int8]] = []
        self.c: list[FloatArray] = []
        self.spans: list[StageSpan] = []
        self.polygon: ConvexPolygon | None = None
        self.r = r

    def add(
        self,
        kind: str,
        label: str,
        t: FloatArray,
        ids: Sequence[int],
        q: FloatArray,
        state: NDArray[np.int8],
        carried: FloatArray,
        polygon: ConvexPolygon,
        where: str,
    ) -> None:
        """Append one stage: ``q`` (T, m, 2) and ``state`` (T, m) of robots ``ids``."""
        unknown = [k for k in ids if k not in self.col]
        if unknown:
            raise InvalidInputError(f"{where}: robots {unknown} are not among {list(self.ids)}")
        cols = [self.col[k] for k in ids]
        if self.polygon is None:
            self.polygon = polygon.placed_at(carried[0])
        else:
            ref = self.polygon.vertices - self.polygon.centroid
            own = polygon.vertices - polygon.centroid
            scale = max(1.0, self.polygon.diameter)
            if own.shape != ref.shape or np.max(np.abs(own - ref)) > 1e-6 * scale:
                raise InvalidInputError(
                    f"{where}: the object differs from the first stage's object (a replay "
                    "carries one rigid object); the stages do not belong to one run"
                )
        T = t.shape[0]
        full_q = np.repeat(self.last[None], T, axis=0)
        full_q[:, cols] = q
        full_s = np.full((T, len(self.ids)), LOWERED, dtype=np.int8)
        full_s[:, cols] = state
        first = 0
        if self.t:
            gap = float(t[0]) - self.t[-1]
            if gap < -_TIME_TOL:
                raise InvalidInputError(
                    f"{where}: starts at t = {t[0]:.6g} s, before the previous stage ended "
                    f"(t = {self.t[-1]:.6g} s)"
                )
            if gap <= _TIME_TOL:  # shared boundary sample: the new stage's state from here
                self.q[-1], self.s[-1], self.c[-1] = full_q[0], full_s[0], carried[0]
                first = 1
        start = len(self.t) - 1 if first else len(self.t)
        self.t.extend(float(x) for x in t[first:])
        self.q.extend(full_q[first:])
        self.s.extend(full_s[first:])
        self.c.extend(carried[first:])
        end = len(self.t) - 1
        if end > start:  # a stage without an interval adds no span (nothing to replay)
            self.spans.append(StageSpan(kind, label, start, end))
        self.last = full_q[-1].copy()

    def record(self, where: str) -> MotionRecord:
        if len(self.t) < 2 or not self.spans or self.polygon is None:
            raise InvalidInputError(f"{where}: nothing moves in this log (no stage with 2 samples)")
        # stages without an interval were skipped: stretch the spans over the gaps
        spans = list(self.spans)
        spans[0] = StageSpan(spans[0].kind, spans[0].label, 0, spans[0].end)
        for i in range(1, len(spans)):
            if spans[i].start != spans[i - 1].end:
                spans[i] = StageSpan(spans[i].kind, spans[i].label, spans[i - 1].end, spans[i].end)
        return MotionRecord(
            np.array(self.t),
            self.ids,
            np.array(self.q),
            np.array(self.s),
            np.array(self.c),
            self.polygon,
            tuple(spans),
            self.r,
        )


# -- one stage each -------------------------------------------------------------------------


def _per_step(
    d: Mapping[str, Any], where: str, object_what: str
) -> tuple[FloatArray, tuple[int, ...], FloatArray, FloatArray, ConvexPolygon]:
    """``t``, ``robot_ids``, ``robots`` (T, n, 2), ``centroid`` (T, 2) and ``polygon0`` of a
    stage logged step by step (a transport leg, an on-the-move transition)."""
    t = _array(_need(d, "t", where, "per-step times"), (None,), where, "t")
    T = t.shape[0]
    ids = _ids(_need(d, "robot_ids", where, "robot numbers"), where)
    q = _array(
        _need(d, "robots", where, "per-step robot positions"), (T, len(ids), 2), where, "robots"
    )
    c = _array(_need(d, "centroid", where, "per-step object centroid"), (T, 2), where, "centroid")
    poly = _polygon(_need(d, "polygon0", where, object_what), where, "polygon0")
    return t, ids, q, c, poly


def _transport(b: _Builder, d: Mapping[str, Any], label: str, where: str) -> None:
    t, ids, q, c, poly = _per_step(d, where, "the object at the start of the leg")
    state = np.full((t.shape[0], len(ids)), SUPPORT, dtype=np.int8)
    b.add("transport", label, t, ids, q, state, c, poly, where)


def _reconfiguration(b: _Builder, d: Mapping[str, Any], label: str, where: str) -> None:
    ids = _ids(_need(d, "robot_ids", where, "robot numbers"), where)
    n = len(ids)
    start = _array(
        _need(d, "start_positions", where, "robot positions at the start"),
        (n, 2),
        where,
        "start_positions",
    )
    obj = _need(d, "object", where, "the object")
    poly = _polygon(_need(obj, "vertices", where, "object vertices"), where, "object.vertices")
    moves = _need(d, "moves", where, "per-robot moves")
    if not isinstance(moves, Mapping):
        raise InvalidInputError(f"{where}: 'moves' must map robot numbers to moves; {_HINT}")
    t0 = float(_need(d, "t0", where, "start time"))
    t1 = float(_need(d, "t_end", where, "end time"))
    paths: list[tuple[int, FloatArray, FloatArray]] = []
    stamps = [np.array([t0, t1])]
    for key, m in moves.items():
        w = f"{where}, move of robot {key}"
        robot = int(_need(m, "robot", w, "robot number"))
        if robot not in ids:
            raise InvalidInputError(f"{w}: robot {robot} is not among {list(ids)}")
        times = _array(_need(m, "times", w, "per-step times"), (None,), w, "times")
        path = _array(_need(m, "path", w, "per-step positions"), (times.shape[0], 2), w, "path")
        if times.shape[0] == 0:
            continue
        paths.append((ids.index(robot), times, path))
        stamps.append(times)
    t = np.unique(np.round(np.concatenate(stamps), 9))
    T = t.shape[0]
    q = np.repeat(start[None], T, axis=0)
    state = np.full((T, n), SUPPORT, dtype=np.int8)
    for col, times, path in paths:
        ts, te = float(times[0]), float(times[-1])
        during = (t >= ts - _TIME_TOL) & (t <= te + _TIME_TOL)
        q[during, col, 0] = np.interp(t[during], times, path[:, 0])
        q[during, col, 1] = np.interp(t[during], times, path[:, 1])
        q[t > te + _TIME_TOL, col] = path[-1]
        if times.shape[0] > 1:  # moving: carries load without friction (Sec. 3.3)
            state[(t >= ts - _TIME_TOL) & (t < te - _TIME_TOL), col] = SLIDE
    c = np.repeat(poly.centroid[None], T, axis=0)
    b.add("reconfiguration", label, t, ids, q, state, c, poly, where)


def _transition(b: _Builder, d: Mapping[str, Any], label: str, where: str) -> None:
    t, ids, q, c, poly = _per_step(d, where, "the object at the fault")
    T = t.shape[0]
    moves = _need(d, "moves", where, "who moved when")
    if not isinstance(moves, list):
        raise InvalidInputError(f"{where}: 'moves' must be a list; {_HINT}")
    state = np.full((T, len(ids)), SUPPORT, dtype=np.int8)
    for m in moves:
        w = f"{where}, move of robot {m.get('robot') if isinstance(m, Mapping) else '?'}"
        robot = int(_need(m, "robot", w, "robot number"))
        if robot not in ids:
            raise InvalidInputError(f"{w}: robot {robot} is not among {list(ids)}")
        ts = float(_need(m, "t_start", w, "start time"))
        te = m.get("t_end")
        te = float(t[-1]) if te is None else float(te)
        state[(t >= ts - _TIME_TOL) & (t < te - _TIME_TOL), ids.index(robot)] = SLIDE
    b.add("transition", label, t, ids, q, state, c, poly, where)


# -- whole runs ---------------------------------------------------------------------------


def _mission(d: Mapping[str, Any], r: float, where: str) -> MotionRecord:
    ids = _ids(_need(d, "robot_ids", where, "robot numbers"), where)
    q0 = _array(
        _need(d, "initial_positions", where, "robot positions at the start"),
        (len(ids), 2),
        where,
        "initial_positions",
    )
    stages = _need(d, "stages", where, "the stages")
    if not isinstance(stages, list):
        raise InvalidInputError(f"{where}: 'stages' must be a list; {_HINT}")
    wps = [
        w.get("label", str(i))
        for i, w in enumerate(d.get("waypoints") or [])
        if isinstance(w, Mapping)
    ]
    b = _Builder(ids, q0, r)
    seen: dict[str, int] = {}
    for i, st in enumerate(stages):
        w = f"{where}, stage {i}"
        kind = _need(st, "kind", w, "stage kind")
        res = _need(st, "result", w, "the stage's result")
        leg = int(st.get("leg", 0))
        if kind == "transport":
            name = (
                f"transport {wps[leg - 1]} -> {wps[leg]}"
                if 0 < leg < len(wps)
                else f"transport leg {leg}"
            )
            seen[name] = seen.get(name, 0) + 1
            if seen[name] > 1:  # the leg resumed after a fault paused it
                name = f"{name} (part {seen[name]})"
            _transport(b, res, name, f"{w} ({name})")
        elif kind == "reconfiguration":
            name = f"reconfiguration at {st.get('where') or f'leg {leg}'}"
            _reconfiguration(b, res, name, f"{w} ({name})")
        elif kind == "transition":
            name = f"transition at {st.get('where') or f'leg {leg}'}"
            _transition(b, res, name, f"{w} ({name})")
        elif kind != "formation":
            raise InvalidInputError(f"{w}: unknown stage kind {kind!r}; {_HINT}")
    return b.record(where)


def _legs(d: Mapping[str, Any], r: float, where: str) -> MotionRecord:
    legs = _need(d, "legs", where, "the transport legs")
    if not isinstance(legs, list) or not legs:
        raise InvalidInputError(f"{where}: 'legs' must be a non-empty list; {_HINT}")
    wps = [
        w.get("label", str(i))
        for i, w in enumerate(d.get("waypoints") or [])
        if isinstance(w, Mapping)
    ]
    first = legs[0]
    ids = _ids(_need(first, "robot_ids", f"{where}, leg 1", "robot numbers"), f"{where}, leg 1")
    q = _array(
        _need(first, "robots", f"{where}, leg 1", "per-step robot positions"),
        (None, len(ids), 2),
        f"{where}, leg 1",
        "robots",
    )
    b = _Builder(ids, q[0], r)
    for i, leg in enumerate(legs, start=1):
        name = f"transport {wps[i - 1]} -> {wps[i]}" if i < len(wps) else f"transport leg {i}"
        _transport(b, leg, name, f"{where}, leg {i}")
    return b.record(where)


def _single_transport(
    d: Mapping[str, Any], r: float, where: str, label: str = "transport"
) -> MotionRecord:
    ids = _ids(_need(d, "robot_ids", where, "robot numbers"), where)
    q = _array(
        _need(d, "robots", where, "per-step robot positions"), (None, len(ids), 2), where, "robots"
    )
    b = _Builder(ids, q[0], r)
    _transport(b, d, label, where)
    return b.record(where)


def _single_reconfiguration(d: Mapping[str, Any], r: float, where: str) -> MotionRecord:
    ids = _ids(_need(d, "robot_ids", where, "robot numbers"), where)
    q0 = _array(
        _need(d, "start_positions", where, "robot positions at the start"),
        (len(ids), 2),
        where,
        "start_positions",
    )
    b = _Builder(ids, q0, r)
    _reconfiguration(b, d, "reconfiguration", where)
    return b.record(where)


def _radius(d: Mapping[str, Any]) -> float | None:
    """The robot radius r (FormationParams.r) recorded in a log, if any."""
    for path in (("scenario", "formation", "r"), ("params", "formation", "r")):
        node: Any = d
        for key in path:
            node = node.get(key) if isinstance(node, Mapping) else None
        if isinstance(node, int | float) and not isinstance(node, bool) and node > 0:
            return float(node)
    return None


def _from_dict(d: Mapping[str, Any], r: float | None, where: str) -> MotionRecord:
    found = _radius(d)
    if r is None:
        r = found if found is not None else 0.1
    if "scenario" in d and "result" in d:  # the log of `mrs-convex simulate`
        kind = d.get("kind")
        res = d["result"]
        if kind == "formation":
            raise InvalidInputError(
                f"{where}: a formation log has no motion to replay (kinds with motion: "
                "mission, transport, reconfiguration)"
            )
        if not isinstance(res, Mapping):
            raise InvalidInputError(f"{where}: 'result' must be a JSON object; {_HINT}")
        if kind == "transport" and "legs" not in res:
            wps = [
                w.get("label", str(i))
                for i, w in enumerate((d.get("scenario") or {}).get("waypoints") or [])
                if isinstance(w, Mapping)
            ]
            label = f"transport {wps[0]} -> {wps[1]}" if len(wps) >= 2 else "transport"
            return _single_transport(res, r, f"{where} (transport)", label)
        if kind in ("mission", "transport", "reconfiguration"):
            return _from_dict(res, r, f"{where} ({kind})")
        raise InvalidInputError(f"{where}: unknown log kind {kind!r}; {_HINT}")
    if d.get("kind") == "mission" or "stages" in d:
        return _mission(d, r, where)
    if "legs" in d:
        return _legs(d, r, where)
    if "moves" in d or "start_positions" in d:
        return _single_reconfiguration(d, r, where)
    if "polygon0" in d or "centroid" in d:
        return _single_transport(d, r, where)
    if {"index", "seed", "safety"} <= set(d):  # one line of a campaign's results.jsonl
        raise InvalidInputError(
            f"{where}: a campaign result (mission {d['index']}, seed {d['seed']}) holds no "
            "per-step motion; export the mission with `mrs-convex campaign --seed "
            f"{d['seed']} --export {d['index']} --out DIR`, run it with `mrs-convex "
            "simulate`, and replay that log.json (or run the campaign with `--physics "
            "mujoco`: every mission replayed in its worker)"
        )
    keys = sorted(str(k) for k in d)[:12]
    raise InvalidInputError(
        f"{where}: not a log of mrs_convex (expected the log.json of `mrs-convex simulate`, "
        f"or the to_dict() of a mission, transport or reconfiguration result); keys {keys}"
    )


def motion_record(source: Any, *, r: float | None = None) -> MotionRecord:
    """Build the :class:`MotionRecord` of a logged mission or stage.

    Parameters
    ----------
    source
        A path to ``log.json``, its parsed JSON, a stage or mission result object (or its
        ``to_dict()``), a ``ScenarioRun``, or a :class:`MotionRecord`.
    r
        Robot radius (the supporting top), m. Default: the log's ``formation.r``, else
        ``FormationParams().r`` (0.1 m).

    Returns
    -------
    MotionRecord

    Raises
    ------
    InvalidInputError
        The file cannot be read or parsed, or a field the replay needs is missing or
        malformed (the message names the stage and the field).
    """
    if isinstance(source, MotionRecord):
        return source
    if isinstance(source, str | os.PathLike):
        path = Path(source)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise InvalidInputError(f"cannot read log {path}: {exc.strerror or exc}") from exc
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InvalidInputError(f"log {path} is not valid JSON: {exc}") from exc
        if not isinstance(data, Mapping):
            raise InvalidInputError(
                f"log {path}: expected a JSON object, got {type(data).__name__}"
            )
        return _from_dict(data, r, str(path))
    if isinstance(source, Mapping):
        return _from_dict(source, r, "log")
    from ..mission import MissionResult
    from ..reposition import ReconfigurationResult
    from ..scenario import ScenarioRun, TransportLegs
    from ..transport import TransportResult

    if isinstance(source, ScenarioRun | MissionResult | TransportLegs | TransportResult):
        return _from_dict(source.to_dict(), r, type(source).__name__)
    if isinstance(source, ReconfigurationResult):
        return _from_dict(source.to_dict(arrays=True), r, "ReconfigurationResult")
    raise InvalidInputError(
        "source must be a log path, a log dict, a MissionResult, TransportResult, "
        f"ReconfigurationResult, TransportLegs, ScenarioRun or MotionRecord; got "
        f"{type(source).__name__}"
    )
