"""Scenario files: TOML read with tomllib, validated with pydantic, turned into objects.

``load_scenario(path)`` returns a :class:`Scenario`; every problem with the file raises a
:class:`~escort.errors.ScenarioError` whose message names the file, the field path and the
line (for syntax errors, tomllib's line and column; for bad values, the line where the field
or its enclosing table is written). The format is documented in docs/scenarios.md.
"""

from __future__ import annotations

import difflib
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from escort.errors import ScenarioError
from escort.sim import schema

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The shipped scenarios: package data of escort (``escort/scenarios/``), found through
#: importlib.resources so that an installed wheel has them too.
SCENARIO_ROOT = Path(str(resources.files("escort"))) / "scenarios"

#: Folders of :data:`SCENARIO_ROOT`, in the order ``escort list`` shows them.
SCENARIO_FOLDERS = ("thesis", "examples", "regression", "clear-view")

#: The scenario ``escort run`` runs without an argument.
FLAGSHIP = "7.5-moving-spheres-elbow-up"


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario files by stem, folder by folder (:data:`SCENARIO_FOLDERS`)."""
    found: dict[str, Path] = {}
    for folder in SCENARIO_FOLDERS:
        for path in sorted((SCENARIO_ROOT / folder).glob("*.toml")):
            found.setdefault(path.stem, path)
    return found


def find_scenario(name: str | Path | None = None) -> Path:
    """A scenario file from a path or a shipped scenario's name (None: the flagship)."""
    name = FLAGSHIP if name is None else name
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"{path}: no such scenario file")
        return path
    shipped = shipped_scenarios()
    if str(name) in shipped:
        return shipped[str(name)]
    raise ScenarioError(f"no scenario file or shipped scenario named {name!r} (see 'escort list')")


# ---- locating a field in the TOML source -----------------------------------------------------

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\.\"' ]+?)\s*=")


def _split_key(key: str) -> list[str]:
    return [part.strip().strip("\"'") for part in key.split(".")]


def locate(source: str, path: Sequence[str | int]) -> int | None:
    """Best line number (1-based) in ``source`` for the field ``path`` (keys and list indices).

    Scans table headers (``[a.b]``, ``[[a]]`` with their occurrence index) and ``key =``
    lines, and returns the line of the longest prefix of ``path`` found; inline tables are
    searched for the remaining key names on that line.
    """
    table: list[str | int] = []
    counts: dict[tuple, int] = {}
    best: tuple[int, int] | None = None  # (matched length, line)
    target = list(path)

    def consider(keys: list[str | int], line: int, text: str) -> None:
        nonlocal best
        n = 0
        while n < min(len(keys), len(target)) and keys[n] == target[n]:
            n += 1
        # a header deeper than the path still locates it ([a.b] for "a": "a" starts there)
        if n == 0 or (n < len(keys) and n < len(target)):
            return
        # inline table: look for deeper key names on the same line
        for extra in target[n:]:
            if isinstance(extra, str) and re.search(rf"\b{re.escape(extra)}\s*=", text):
                n += 1
            else:
                break
        if best is None or n > best[0]:
            best = (n, line)

    for number, text in enumerate(source.splitlines(), start=1):
        stripped = text.split("#", 1)[0] if '"' not in text else text
        header = _HEADER.match(stripped)
        if header:
            keys: list[str | int] = list(_split_key(header.group(2)))
            if header.group(1) == "[[":
                base = tuple(keys)
                index = counts.get(base, 0)
                counts[base] = index + 1
                keys = [*keys, index]
            table = keys
            consider(table, number, "")
            continue
        match = _KEY.match(stripped)
        if match:
            consider([*table, *_split_key(match.group(1))], number, stripped[match.end() :])
    return None if best is None else best[1]


def _child(node: Any, part: str | int) -> tuple[bool, Any]:
    """(found, value) of key or index ``part`` of a parsed TOML ``node``."""
    if isinstance(node, dict) and isinstance(part, str) and part in node:
        return True, node[part]
    if isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node):
        return True, node[part]
    return False, None


def _clean_path(raw: Any, loc: Sequence[str | int]) -> list[str | int]:
    """Drop pydantic's union-tag and function-name entries that are not keys of the data."""
    out: list[str | int] = []
    node = raw
    for part in loc:
        found, child = _child(node, part)
        if found:
            out.append(part)
            node = child
        elif isinstance(part, str) and (
            "[" in part or "-" in part or (isinstance(node, dict) and part == node.get("kind"))
        ):
            continue  # a union member's name ('constrained-float', 'list[...]') or tag
        else:  # a missing or unknown key
            out.append(part)
            node = None
    return out


def _dotted(path: Sequence[str | int]) -> str:
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


def _message(error: Mapping[str, Any]) -> str:
    kind = error["type"]
    if kind == "missing":
        return "missing (required)"
    if kind == "extra_forbidden":
        key = error["loc"][-1] if error["loc"] else ""
        close = difflib.get_close_matches(str(key), schema.field_names(), n=1, cutoff=0.75)
        return "unknown key" + (f" (did you mean {close[0]!r}?)" if close else "")
    if kind == "union_tag_invalid":
        ctx = error.get("ctx", {})
        return f"unknown kind {ctx.get('tag')!r} (expected one of {ctx.get('expected_tags')})"
    if kind == "union_tag_not_found":
        return "missing 'kind'"
    if kind == "finite_number":
        return "must be a finite number (not NaN or inf)"
    msg = error["msg"]
    return msg[len("Value error, ") :] if msg.startswith("Value error, ") else msg


class ScenarioFile:
    """The source of a scenario: path, text and parsed data, for error messages."""

    def __init__(self, path: Path, text: str, data: dict, *, lines: str | None = None) -> None:
        self.path = path
        self.text = text
        self.data = data
        #: the text whose lines messages cite: the file's own, also when ``text`` carries
        #: command-line overrides (:meth:`Scenario.with_overrides` adds a header line)
        self.lines = text if lines is None else lines

    def error(self, path: Sequence[str | int], message: str) -> ScenarioError:
        line = locate(self.lines, path) if path else None
        where = f"{self.path}" + (f", line {line}" if line else "")
        return ScenarioError(f"{where}: {_dotted(path)}: {message}")

    def where(self, path: Sequence[str | int]) -> str:
        """``"(line N) "`` of a field, or nothing when it has no line."""
        line = locate(self.lines, path) if path else None
        return f"(line {line}) " if line else ""


def _decode(path: Path, raw: bytes) -> str:
    """UTF-8 text of a scenario file, or an error naming the line and column of the first
    byte that is not UTF-8 (binary files, Latin-1)."""
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        column = exc.start - (raw.rfind(b"\n", 0, exc.start) + 1) + 1
        byte = raw[exc.start]
        raise ScenarioError(
            f"{path}, line {line}, column {column}: not UTF-8 text (byte 0x{byte:02x}); "
            "a scenario file is TOML in UTF-8"
        ) from None


#: Problems of a file beyond the first that its error message lists.
MORE_PROBLEMS = 4


def _problem(source: ScenarioFile, error: Mapping[str, Any]) -> tuple[list[str | int], str]:
    """(field path, message) of one pydantic error."""
    loc = _clean_path(source.data, error["loc"])
    if error["type"] == "union_tag_invalid":
        loc = [*loc, "kind"]  # point at the kind itself
    return loc, _message(error)


def _read(path: Path, text: str | None = None, lines: str | None = None) -> ScenarioFile:
    if text is None:
        try:
            raw = path.read_bytes()
        except FileNotFoundError as exc:
            raise ScenarioError(f"{path}: no such scenario file") from exc
        except OSError as exc:
            raise ScenarioError(f"{path}: cannot read it: {exc.strerror or exc}") from exc
        text = _decode(path, raw)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: TOML syntax error: {exc}") from exc
    return ScenarioFile(path, text, data, lines=lines)


# ---- the scenario object ------------------------------------------------------------------


@dataclass
class Scenario:
    """A validated scenario file. ``spec`` is the pydantic model; ``build()`` makes objects."""

    spec: schema.ScenarioSpec
    source: ScenarioFile

    @property
    def path(self) -> Path:
        return self.source.path

    @property
    def name(self) -> str:
        return self.spec.scenario.name or self.path.stem

    @property
    def description(self) -> str:
        return self.spec.scenario.description.strip()

    def with_overrides(self, *, duration: float | None = None, seed: int | None = None) -> Scenario:
        """The same scenario with ``[scenario] duration``/``seed`` replaced (text and spec);
        the text starts with a comment saying what was overridden (the scenario.toml of a run
        directory is this text)."""
        text = self.source.text
        changed = []
        for key, value in (("duration", duration), ("seed", seed)):
            if value is not None:
                old = getattr(self.spec.scenario, key)
                text = set_scenario_value(text, key, value)
                changed.append(f"{key} = {value} (the file says {old})")
        if changed:
            header = f"# escort: run with command-line overrides: {'; '.join(changed)}\n"
            text = header + text
        return _validate(_read(self.path, text, lines=self.source.lines))

    def fail(self, path: Sequence[str | int], message: str) -> ScenarioError:
        return self.source.error(path, message)


def set_scenario_value(text: str, key: str, value: float | int) -> str:
    """Replace (or add) ``key = value`` in the ``[scenario]`` table of a scenario's text."""
    lines = text.splitlines()
    literal = repr(float(value)) if isinstance(value, float) else str(int(value))
    line = locate(text, ["scenario", key])
    header = locate(text, ["scenario"])
    if line is not None and line != header:
        old = lines[line - 1]
        comment = "  #" + old.split("#", 1)[1] if "#" in old else ""
        lines[line - 1] = f"{key} = {literal}{comment}"
    elif header is not None:
        lines.insert(header, f"{key} = {literal}")
    else:
        lines[:0] = ["[scenario]", f"{key} = {literal}"]
    return "\n".join(lines) + "\n"


def load_scenario(path: str | Path, *, text: str | None = None) -> Scenario:
    """Read and validate a scenario file, given by its path or a shipped scenario's name
    (``load_scenario("7.2-room-distance")``; ``escort list`` shows them), or ``text`` as if
    it were that file."""
    path = Path(path) if text is not None else find_scenario(path)
    return _validate(_read(path, text))


def _validate(source: ScenarioFile) -> Scenario:
    try:
        spec = schema.ScenarioSpec.model_validate(source.data)
    except ValidationError as exc:
        errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")  # typos first
        problems: list[tuple[list[str | int], str]] = []
        for error in errors:  # a union reports every member's complaint: keep the first
            loc, message = _problem(source, error)
            if all(loc != seen for seen, _ in problems):
                problems.append((loc, message))
        (loc, message), rest = problems[0], problems[1 : 1 + MORE_PROBLEMS]
        also = "; ".join(f"{source.where(p)}{_dotted(p)}: {m}" for p, m in rest)
        hidden = len(problems) - 1 - len(rest)
        if also:
            message += f"; also {also}" + (f" (and {hidden} more)" if hidden else "")
        raise source.error(loc, message) from None
    scenario = Scenario(spec, source)
    _check_names(scenario)
    return scenario


def _check_names(scenario: Scenario) -> None:
    from escort.robots import ROBOTS

    spec = scenario.spec
    for role in ("leader", "follower"):
        robot = getattr(spec, role)
        if robot is not None and robot.robot not in ROBOTS:
            raise scenario.fail(
                [role, "robot"],
                f"unknown robot {robot.robot!r} (known: {', '.join(sorted(ROBOTS))})",
            )


__all__ = [
    "FLAGSHIP",
    "SCENARIO_ROOT",
    "Scenario",
    "ScenarioFile",
    "find_scenario",
    "load_scenario",
    "locate",
    "shipped_scenarios",
]
