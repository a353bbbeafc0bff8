"""Shapes and motions from tables: a scenario file's obstacle and scene.json's copy of it.

A shape table is ``{kind = "...", ...constructor parameters}`` with the kinds of
:data:`escort.geometry.SHAPES` and the parameters of their constructors, in the shape's own
frame (docs/scenarios.md, docs/geometry.md). ``union`` and ``intersection`` take only
``shapes``, a non-empty list of shape tables, combined by the R-functions Z2 (4.6) and Z1
(4.5). A motion table is the same with the kinds of :data:`escort.geometry.MOTIONS`
(default ``static``; ``link`` is the simulator's own). A parameter whose name ends in
``_deg`` is in degrees and stands for the parameter without the suffix, in radians
(``rotation_deg = 90`` is ``rotation = pi / 2``).

:func:`shape_from_table` and :func:`motion_from_table` are the one reader of such tables, so
that the shapes the report draws from scene.json are the shapes the simulator measured. Their
errors are :class:`TableError` s, which carry the path of the field at fault within the
table, so that a scenario file's error can point at its line.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from escort.errors import ShapeError
from escort.geometry.base import SHAPES, Shape
from escort.geometry.motion import MOTIONS, Motion

__all__ = ["TableError", "motion_from_table", "shape_from_table"]

_COMPOSITES = ("union", "intersection")
_DEG = "_deg"


def dotted(path: Sequence[str | int]) -> str:
    """``["shapes", 1, "radius"]`` as ``shapes[1].radius``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


class TableError(ShapeError):
    """A shape or motion table is wrong: ``path`` is the field at fault within the table
    (keys and list indices), ``reason`` what is wrong with it; the message reads
    ``<where><path>: <reason>``."""

    def __init__(self, where: str, path: Sequence[str | int], reason: str) -> None:
        self.path = list(path)
        self.reason = reason
        field = dotted(path)
        location = where + ("." if where and field and not field.startswith("[") else "") + field
        super().__init__(f"{location}: {reason}" if location else reason)


def _parameter_names(cls: Callable[..., Any]) -> list[str]:
    return [
        p.name
        for p in inspect.signature(cls).parameters.values()
        if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)
    ]


def _parameters(
    cls: Callable[..., Any], kind: str, table: Mapping[str, Any], where: str, path: list
) -> dict[str, Any]:
    """The constructor's keyword arguments: names checked, ``*_deg`` values in radians."""
    known = _parameter_names(cls)
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key == "kind":
            continue
        name = key[: -len(_DEG)] if key.endswith(_DEG) else key
        if name not in known:
            reason = f"not a parameter of {kind!r} (known: {', '.join(known)})"
            raise TableError(where, [*path, key], reason)
        if name in out:
            raise TableError(where, [*path, key], f"give {name!r} or {name + _DEG!r}, not both")
        if name == key:
            out[name] = value
            continue
        try:
            degrees = np.asarray(value, dtype=float)
        except (TypeError, ValueError) as exc:
            reason = f"must be a number or numbers, got {value!r}"
            raise TableError(where, [*path, key], reason) from exc
        out[name] = np.deg2rad(degrees).tolist()
    return out


def _construct(cls: Callable[..., Any], params: dict, where: str, path: list) -> Any:
    try:
        return cls(**params)
    except (ShapeError, TypeError) as exc:
        raise TableError(where, path, str(exc)) from exc


def _kind(
    spec: Any,
    known: Mapping[str, Any],
    what: str,
    where: str,
    path: list,
    default: str | None = None,
) -> str:
    if not isinstance(spec, Mapping):
        raise TableError(where, path, f"a {what} is a table {{kind = ..., ...}}, got {spec!r}")
    if "kind" not in spec and default is None:
        raise TableError(where, path, "missing 'kind'")
    kind = spec.get("kind", default)
    if not isinstance(kind, str) or kind not in known:
        reason = f"unknown {what} {kind!r} (known: {', '.join(sorted(known))})"
        raise TableError(where, [*path, "kind"], reason)
    return kind


def shape_from_table(
    spec: Mapping[str, Any], where: str = "shape", _path: Sequence[str | int] = ()
) -> Shape:
    """The :class:`~escort.geometry.Shape` a shape table describes (see the module docstring).

    ``where`` names the table in its file (``"obstacles[2].shape"``). Every error is a
    :class:`TableError` whose message starts with the path of the field at fault:
    ``obstacles[2].shape.kind: unknown shape 'sphre' (known: ...)``,
    ``obstacles[2].shape.shapes[1].radus: not a parameter of 'sphere' (known: center,
    radius)``, ``obstacles[2].shape: Sphere: radius must be a positive finite number, got -1``.
    """
    path = list(_path)
    kind = _kind(spec, SHAPES, "shape", where, path)
    cls = SHAPES[kind]
    if kind in _COMPOSITES:
        children = spec.get("shapes")
        if set(spec) != {"kind", "shapes"} or not isinstance(children, list) or not children:
            raise TableError(where, path, f"{kind!r} takes only 'shapes', a list of shape tables")
        return cls(
            *(shape_from_table(c, where, [*path, "shapes", i]) for i, c in enumerate(children))
        )
    return _construct(cls, _parameters(cls, kind, spec, where, path), where, path)


#: Motions a table may name (``link`` is fed by the simulator, not written in files).
TABLE_MOTIONS = {k: v for k, v in MOTIONS.items() if k != "link"}


def motion_from_table(spec: Mapping[str, Any], where: str = "motion") -> Motion:
    """The :class:`~escort.geometry.Motion` a motion table describes (``kind`` defaults to
    ``static``); errors as :func:`shape_from_table`'s."""
    kind = _kind(spec, TABLE_MOTIONS, "motion", where, [], default="static")
    cls = TABLE_MOTIONS[kind]
    return _construct(cls, _parameters(cls, kind, spec, where, []), where, [])
