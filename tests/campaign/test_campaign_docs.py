"""docs/campaign.md against the code: every envelope field, campaign-file key, command-line
option, scene parameter, record key and metric of a campaign is documented."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np
import pytest

from escort.campaign.commands import add_parser
from escort.campaign.envelope import Envelope
from escort.campaign.spec import _CampaignTable

DOC = (Path(__file__).resolve().parents[2] / "docs" / "campaign.md").read_text()


def _documented(name: str) -> bool:
    return f"`{name}`" in DOC or re.search(rf"^{re.escape(name)} = ", DOC, re.M) is not None


@pytest.mark.parametrize("name", sorted(Envelope.model_fields))
def test_every_envelope_field_is_in_the_envelope_table(name):
    assert re.search(rf"^\| [^|]*`{name}`", DOC, re.M), f"envelope field {name!r}"


@pytest.mark.parametrize("name", sorted(_CampaignTable.model_fields))
def test_every_campaign_file_key_is_in_the_example(name):
    assert _documented(name), f"[campaign] key {name!r}"


def _options() -> dict[str, list[str]]:
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers())
    campaign = parser._subparsers._group_actions[0].choices["campaign"]
    out = {}
    for name, sub in campaign._subparsers._group_actions[0].choices.items():
        out[name] = [s for a in sub._actions for s in a.option_strings if s.startswith("--")]
    return out


@pytest.mark.parametrize("command", ["run", "report", "generate"])
def test_every_option_of_every_command_is_in_the_synopsis(command):
    synopsis = DOC[: DOC.index("## The scene families")]
    lines = [x for x in synopsis.splitlines() if f"escort campaign {command}" in x]
    assert lines, f"escort campaign {command} has no synopsis"
    block = synopsis[synopsis.index(lines[0]) :]
    block = block[: block.index("escort campaign", len(f"escort campaign {command}"))]
    for option in _options()[command]:
        if option != "--help":
            assert option in block, f"escort campaign {command} {option}"


def test_every_scene_parameter_record_key_and_metric_is_documented():
    from test_outcome import _outcome, _run  # the synthetic run of test_outcome.py

    from escort.campaign.envelope import FAMILIES
    from escort.campaign.generator import generate_scene

    scene = generate_scene(FAMILIES["feasible"], "feasible", 5, 0, 0.3)
    for key in scene.params:
        assert _documented(key), f"scene parameter {key!r}"
    record = _outcome(_run())
    for key in record["metrics"]:
        assert _documented(key), f"metric {key!r}"
    for key in ("stem", "params", "status", "categories", "metrics", "summary", "stop_reason"):
        assert _documented(key), f"record key {key!r}"
    for key in ("error", "host", "wall_s", "run_dir"):
        assert _documented(key), f"record key {key!r}"
    assert np.isfinite(record["metrics"]["recovery_time_s"])
