"""The documentation against the code: every log key, summary key, scene key and scenario
field that escort writes or reads is documented (docs/log-format.md, docs/scenarios.md), with
the log's shapes and units as escort.sim.log's table has them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from escort.experiments.compare import with_method
from escort.sim import schema
from escort.sim.log import Layout, logged_keys
from escort.sim.runner import run
from escort.sim.scenario import load_scenario

DOCS = Path(__file__).resolve().parents[1] / "docs"
LOG_FORMAT = (DOCS / "log-format.md").read_text()
SCENARIOS = (DOCS / "scenarios.md").read_text()


def section(text: str, title: str) -> str:
    """The part of a markdown page under the ``## title`` heading."""
    start = text.index(f"\n## {title}\n")
    end = text.find("\n## ", start + 1)
    return text[start : None if end < 0 else end]


def rows(text: str) -> dict[str, list[str]]:
    """Markdown table rows keyed by their first cell's `key`: the other cells."""
    out = {}
    for line in text.splitlines():
        match = re.match(r"^\| `([a-z_]+)` \|(.*)\|\s*$", line)
        if match:
            out[match.group(1)] = [c.strip() for c in match.group(2).split("|")]
    return out


def test_every_log_key_is_documented_with_its_shape_and_unit():
    symbolic = Layout(
        nf="nf", Kf="Kf", nt="nf", nl="nl", Kl="Kl", M="M", Ke="Ke", Pm="Pm", Pj="Pj",
        leader=True, world=True, tool=True, barrier=True,
        Nt="Nt", Ps="Ps", camera=True, clear_view=True,
    )  # fmt: skip
    documented = rows(section(LOG_FORMAT, "`log.npz`"))
    for key in logged_keys(symbolic):
        assert key.key in documented, f"log key {key.key!r} is not in docs/log-format.md"
        shape = "(" + ", ".join(["T", *map(str, key.shape)]) + ")" if key.shape else "(T,)"
        assert documented[key.key][:2] == [shape, key.unit], key.key


@pytest.fixture(
    scope="module",
    params=[
        "7.5-moving-spheres-elbow-up",
        "7.2-room-ttc",
        "6.7-elbow-hanging-box",
        "cbf_qp",
        "ball-crossing",
    ],
)
def real_run(request, tmp_path_factory):
    name = request.param
    scenario = load_scenario("7.2-room-distance" if name == "cbf_qp" else name)
    if name == "cbf_qp":  # the barrier QP's keys, against a wall from the start
        scenario = with_method(scenario, "cbf_qp")
    return run(scenario, out_dir=tmp_path_factory.mktemp("run") / name, duration=0.2)


def test_what_a_real_run_writes_is_documented(real_run):
    logged, summarized = (
        rows(section(LOG_FORMAT, "`log.npz`")),
        rows(section(LOG_FORMAT, "`summary.json`")),
    )
    for key in real_run.log:
        assert key in logged, f"log key {key!r} is not in docs/log-format.md"
    for key in real_run.summary:
        assert key in summarized, f"summary key {key!r} is not in docs/log-format.md"
    scene = json.loads((real_run.run_dir / "scene.json").read_text())
    for key in scene:
        assert f'"{key}"' in LOG_FORMAT, f"scene.json key {key!r} is not in docs/log-format.md"
    for key in scene["robots"]["follower"]:
        assert f'"{key}"' in LOG_FORMAT, f"scene.json robot key {key!r} is not documented"
    for key in scene.get("camera", {}):
        assert f"`{key}`" in LOG_FORMAT, f"scene.json camera key {key!r} is not documented"
    marker = json.loads((real_run.run_dir / ".escort-run").read_text())
    for key in marker:
        assert f"`{key}`" in LOG_FORMAT, f"marker key {key!r} is not documented"


def test_every_scenario_field_is_documented():
    """A field appears in backticks, alone, as a table (`[avoidance]`, `[[obstacles]]`) or
    with its value (`gamma = true`)."""

    def documented(name: str) -> bool:
        return re.search(rf"`\[{{0,2}}{name}\]{{0,2}}( = [^`]*)?`", SCENARIOS) is not None

    missing = [name for name in schema.field_names() if not documented(name)]
    assert not missing, f"scenario fields not in docs/scenarios.md: {missing}"


def test_docstrings_and_docs_cite_only_files_of_the_repository():
    """Every ``*.md`` file a module, a test or a page names (a path, ``docs/robots.md``, or a
    capitalized name, ``README.md``) is in the repository."""
    root = DOCS.parent
    texts = [*root.glob("escort/**/*.py"), *root.glob("tests/**/*.py"), *DOCS.glob("*.md")]
    texts.append(root / "README.md")
    missing = set()
    for path in texts:
        for cited in re.findall(
            r"[A-Za-z0-9_.-]*/[A-Za-z0-9_./-]*\.md\b|\b[A-Z][A-Z_]*\.md\b", path.read_text()
        ):
            name = cited.removeprefix("./").removeprefix("../")
            found = (root / name).is_file() or (path.parent / cited).is_file()
            if not found and not (DOCS / name).is_file():
                missing.add(f"{path.relative_to(root)}: {cited}")
    assert not missing, sorted(missing)
