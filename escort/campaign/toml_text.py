"""Deterministic TOML text for generated scenario files: the same data give the same bytes.

Floats are written rounded to :data:`DIGITS` decimals (so a file reads back to exactly the
values a run uses, and is stable across platforms), nested tables inline, lists of tables as
``[[name]]`` arrays, and tables named in ``subtables`` as their own ``[a.b]`` headers.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["DIGITS", "number", "toml_document", "value"]

#: Decimals kept in written floats: 0.1 um for lengths, 1e-6 deg for angles.
DIGITS = 7


def number(x: float) -> str:
    """A finite float rounded to :data:`DIGITS` decimals, as TOML (never ``-0.0``)."""
    if not math.isfinite(x):
        raise ValueError(f"TOML scenario files hold finite numbers only, got {x!r}")
    r = round(float(x), DIGITS) + 0.0
    text = repr(r)
    return text if any(c in text for c in ".en") else text + ".0"


def _string(s: str) -> str:
    escaped = s.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def value(v: Any) -> str:
    """One TOML value: bool, int, float, string, list or inline table."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return number(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, Mapping):
        inner = ", ".join(f"{k} = {value(x)}" for k, x in v.items())
        return "{ " + inner + " }" if inner else "{}"
    if isinstance(v, Iterable):
        return "[" + ", ".join(value(x) for x in v) + "]"
    raise TypeError(f"no TOML form for {type(v).__name__}: {v!r}")


def _table(name: str, body: Mapping[str, Any], subtables: Iterable[str]) -> list[str]:
    nested = [k for k in body if f"{name}.{k}" in subtables and isinstance(body[k], Mapping)]
    lines = [f"[{name}]"]
    lines += [f"{k} = {value(v)}" for k, v in body.items() if k not in nested]
    for k in nested:
        lines += ["", *_table(f"{name}.{k}", body[k], subtables)]
    return lines


def toml_document(
    data: Mapping[str, Any], *, header: str = "", subtables: Iterable[str] = ()
) -> str:
    """The TOML text of ``data``: top-level tables in order (a list of tables becomes an
    array of tables), preceded by ``header`` as ``#`` comment lines."""
    subtables = set(subtables)
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for name, body in data.items():
        if isinstance(body, Mapping):
            lines += ["", *_table(name, body, subtables)]
        elif isinstance(body, list) and all(isinstance(b, Mapping) for b in body):
            for item in body:
                lines += ["", f"[[{name}]]"]
                lines += [f"{k} = {value(v)}" for k, v in item.items()]
        else:
            raise TypeError(f"top-level {name!r} must be a table or a list of tables")
    return "\n".join(lines).lstrip("\n") + "\n"
