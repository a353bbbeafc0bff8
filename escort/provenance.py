"""Which code produced a result: a digest of escort's own source.

A campaign is resumable, so its records may be written by several versions of escort (a
rerun after an edit, a remote worker with another checkout). The package version does not
change with every edit, so each record carries :func:`source_digest`: a SHA-256 over the
relative path and bytes of every file of the installed ``escort`` package (Python sources and
the shipped scenarios, robots and data; caches left out), the same for an editable checkout
and a wheel of the same tree. Two records with the same digest come from the same code.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

__all__ = ["source_digest"]

#: Hex digits kept: 12 (48 bits) tell apart far more versions than a project makes.
DIGEST_LENGTH = 12

_SKIPPED_DIRS = frozenset({"__pycache__"})
_SKIPPED_SUFFIXES = (".pyc", ".pyo")


def _package_files(root: Path) -> list[Path]:
    return sorted(
        p
        for p in root.rglob("*")
        if p.is_file()
        and not _SKIPPED_DIRS.intersection(p.relative_to(root).parts)
        and not p.name.endswith(_SKIPPED_SUFFIXES)
    )


def digest_of(root: Path) -> str:
    """The digest of the files under ``root`` (module docstring), ``DIGEST_LENGTH`` hex digits."""
    h = hashlib.sha256()
    for path in _package_files(root):
        rel = path.relative_to(root).as_posix().encode()
        data = path.read_bytes()
        h.update(len(rel).to_bytes(8, "little") + rel)
        h.update(len(data).to_bytes(8, "little") + data)
    return h.hexdigest()[:DIGEST_LENGTH]


@functools.cache
def source_digest() -> str:
    """The digest of the escort package this process imported (computed once per process)."""
    return digest_of(Path(__file__).resolve().parent)
