"""One copy of each small helper the stages share (imports only exceptions, geometry).

* :func:`jsonable` -- the JSON sanitiser of every log: numpy to Python, tuples to lists,
  non-finite floats to ``None`` (optionally rounded);
* :func:`finite_or_none` -- a float, or ``None`` when it is not finite;
* validators that raise :class:`~mrs_convex.exceptions.InvalidInputError` naming the
  argument and the value: :func:`check_robot_ids`, :func:`check_robot_number`,
  :func:`check_obstacles`, :func:`check_time`, :func:`check_type`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .exceptions import InvalidInputError
from .geometry import Obstacle

__all__ = [
    "check_obstacles",
    "check_robot_ids",
    "check_robot_number",
    "check_time",
    "check_type",
    "finite_or_none",
    "jsonable",
    "obstacle_dict",
]


def finite_or_none(x: Any) -> float | None:
    """``float(x)`` when finite, else ``None`` (JSON has no inf / nan)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def jsonable(value: Any, *, digits: int | None = None) -> Any:
    """A JSON-able copy of ``value``.

    Mappings get string keys, tuples / lists / arrays become lists, numpy scalars become
    Python scalars, non-finite floats become ``None``; objects with ``as_dict()`` or
    ``to_dict()`` are converted through it. ``digits`` rounds floats (campaign records
    use 10 so that they are byte-for-byte reproducible).
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v, digits=digits) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        if value.dtype.kind == "f" and digits is None and value.size and np.all(np.isfinite(value)):
            return value.tolist()  # the common case, without a Python-level walk
        return jsonable(value.tolist(), digits=digits)
    if isinstance(value, list | tuple):
        return [jsonable(v, digits=digits) for v in value]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        if not math.isfinite(v):
            return None
        return round(v, digits) if digits is not None else v
    for name in ("as_dict", "to_dict"):
        method = getattr(type(value), name, None)
        if callable(method):
            return jsonable(method(value), digits=digits)
    return value


def obstacle_dict(o: Any) -> dict[str, Any]:
    """JSON-able form of a ``geometry.Obstacle``: label, position, radius (, failed_robot)."""
    out: dict[str, Any] = {
        "label": o.label,
        "position": [float(x) for x in o.position],
        "radius": float(o.radius),
    }
    if o.failed_robot is not None:
        out["failed_robot"] = int(o.failed_robot)
    return out


def check_robot_number(value: Any, what: str) -> int:
    """A robot's thesis number (an int >= 1; bools refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise InvalidInputError(f"{what} must be a robot number (int >= 1), got {value!r}")
    return int(value)


def check_robot_ids(robot_ids: Any, n: int, what: str = "robot_ids") -> tuple[int, ...]:
    """Thesis numbers of ``n`` rows: distinct ints >= 1 (default ``1..n`` for ``None``)."""
    if robot_ids is None:
        return tuple(range(1, n + 1))
    if isinstance(robot_ids, str | bytes | Mapping):
        raise InvalidInputError(f"{what} must be a sequence of robot numbers, got {robot_ids!r}")
    try:
        ids = list(robot_ids)
    except TypeError as exc:
        raise InvalidInputError(
            f"{what} must be a sequence of robot numbers, got {robot_ids!r}"
        ) from exc
    for i in ids:
        if isinstance(i, bool) or not isinstance(i, int | np.integer) or i < 1:
            raise InvalidInputError(
                f"{what} must be thesis numbers (ints >= 1), got {i!r} in {ids}"
            )
    out = tuple(int(i) for i in ids)
    if len(out) != n:
        raise InvalidInputError(f"{what} has {len(out)} entries for {n} robots: {list(out)}")
    if len(set(out)) != n:
        raise InvalidInputError(f"{what} must be distinct, got {list(out)}")
    return out


def check_obstacles(
    obstacles: Any, what: str = "obstacles", *, reserved: Sequence[str] = ()
) -> list[Any]:
    """A list of ``geometry.Obstacle`` with unique labels (none of them in ``reserved``)."""
    if obstacles is None:
        return []
    if isinstance(obstacles, str | bytes | Mapping):
        raise InvalidInputError(
            f"{what} must be a sequence of geometry.Obstacle, got {obstacles!r}"
        )
    try:
        obs = list(obstacles)
    except TypeError as exc:
        raise InvalidInputError(
            f"{what} must be a sequence of geometry.Obstacle, got {obstacles!r}"
        ) from exc
    for k, o in enumerate(obs):
        if not isinstance(o, Obstacle):
            raise InvalidInputError(f"{what}[{k}] must be a geometry.Obstacle, got {o!r}")
    labels = [o.label for o in obs] + list(reserved)
    dup = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dup:
        raise InvalidInputError(
            f"{what}: labels must be unique (and must not collide with a robot's label "
            f"{list(reserved)[:3]}...); repeated: {dup}"
            if reserved
            else f"{what}: labels must be unique; repeated: {dup}"
        )
    return obs


def check_time(
    value: Any, what: str, *, minimum: float | None = None, optional: bool = False
) -> float | None:
    """A finite time in s (>= ``minimum`` when given); ``None`` allowed when ``optional``."""
    if value is None and optional:
        return None
    if (
        isinstance(value, bool)
        or not isinstance(value, int | float | np.integer | np.floating)
        or not math.isfinite(float(value))
        or (minimum is not None and float(value) < minimum)
    ):
        bound = "" if minimum is None else f" >= {minimum:g}"
        none = "None or " if optional else ""
        raise InvalidInputError(f"{what} must be {none}a finite time{bound} s, got {value!r}")
    return float(value)


def check_type(value: Any, cls: type, what: str, *, optional: bool = True) -> None:
    """Raise unless ``value`` is a ``cls`` (or ``None`` when ``optional``)."""
    if value is None and optional:
        return
    if not isinstance(value, cls):
        none = " or None" if optional else ""
        raise InvalidInputError(
            f"{what} must be a {cls.__name__}{none}, got {type(value).__name__} {value!r}"
        )
