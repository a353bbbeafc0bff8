"""escort.provenance: the source digest that tells apart the code behind two results."""

from __future__ import annotations

import escort
from escort.provenance import DIGEST_LENGTH, digest_of, source_digest


def _tree(root):
    (root / "pkg").mkdir(parents=True)
    (root / "pkg" / "a.py").write_text("x = 1\n")
    (root / "pkg" / "data.toml").write_text("[a]\n")
    return root / "pkg"


def test_the_digest_follows_every_byte_and_every_name(tmp_path):
    pkg = _tree(tmp_path)
    first = digest_of(pkg)
    assert len(first) == DIGEST_LENGTH
    assert int(first, 16) >= 0
    (pkg / "a.py").write_text("x = 2\n")
    edited = digest_of(pkg)
    assert edited != first
    (pkg / "a.py").rename(pkg / "b.py")
    assert digest_of(pkg) != edited  # same bytes, another name
    (pkg / "b.py").rename(pkg / "a.py")
    (pkg / "a.py").write_text("x = 1\n")
    assert digest_of(pkg) == first


def test_caches_do_not_change_the_digest(tmp_path):
    pkg = _tree(tmp_path)
    first = digest_of(pkg)
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0\1")
    (pkg / "stray.pyc").write_bytes(b"\0")
    assert digest_of(pkg) == first


def test_the_process_digest_is_the_installed_package_s():
    from pathlib import Path

    assert source_digest() == digest_of(Path(escort.__file__).resolve().parent)
