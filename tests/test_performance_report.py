"""``make bench``'s writer of docs/performance.md (benchmarks/performance_report.py)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "performance_report", ROOT / "benchmarks" / "performance_report.py"
)
assert _spec is not None
assert _spec.loader is not None
report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(report)


def test_the_section_goes_after_the_introduction_then_is_replaced(tmp_path: Path) -> None:
    doc = tmp_path / "performance.md"
    doc.write_text("# Performance\n\nIntro.\n\n## Hand-written\n\nKept.\n")
    report.write_section(doc, "first\n")
    text = doc.read_text()
    assert text.index("Intro.") < text.index("first") < text.index("## Hand-written")
    report.write_section(doc, "second\n")
    text = doc.read_text()
    assert "first" not in text
    assert text.count(report.BEGIN) == 1
    assert text.count(report.END) == 1
    assert "second" in text
    assert text.endswith("## Hand-written\n\nKept.\n")


def test_the_doc_has_one_generated_section() -> None:
    text = (ROOT / "docs" / "performance.md").read_text()
    assert text.count(report.BEGIN) == text.count(report.END) <= 1
