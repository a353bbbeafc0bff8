"""The escort command line end to end (subprocesses, as a user runs it)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from escort.sim.scenario import SCENARIO_ROOT

SCENARIO_71 = SCENARIO_ROOT / "thesis" / "7.1-no-obstacles.toml"


def escort(*args, cwd=None):
    # BROWSER=true: 'escort open' must not start a real browser in the tests
    env = {**os.environ, "BROWSER": "true"}
    return subprocess.run(
        [sys.executable, "-m", "escort.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        env=env,
    )


@pytest.mark.parametrize(
    "command", [[], ["info"], ["run"], ["compare"], ["list"], ["report"], ["open"]]
)
def test_help_on_every_command(command):
    result = escort(*command, "--help")
    assert result.returncode == 0
    assert "usage: escort" in result.stdout


def test_run_end_to_end(tmp_path):
    out = tmp_path / "run71"
    result = escort("run", SCENARIO_71, "--duration", "0.3", "--out", out, "--quiet", "--no-report")
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 301
    assert summary["nan_steps"] == 0


def test_compare_end_to_end(tmp_path):
    """Two scenarios, every law: the table, CSV, markdown and page; a row that cannot apply
    (the barrier QP around the joint-space law) says so; the runs are kept."""
    out = tmp_path / "cmp"
    result = escort(
        "compare", "5.9-elbow-wall-task-space", "5.9-elbow-wall-joint-space",
        "--duration", "0.2", "--out", out, "--quiet",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    rows = (out / "compare.csv").read_text().splitlines()
    assert rows[0].startswith("scenario,method,collisions [steps],min clearance [mm]")
    assert len(rows) == 1 + 2 * 3
    assert any(",cbf_qp,n/a (joint_space law)" in row for row in rows)
    page = (out / "compare.html").read_text()
    assert "velocity_damper" in page
    assert "<script" not in page  # self-contained: nothing to load or run
    assert "| 5.9-elbow-wall-task-space | cbf_qp | 0 |" in (out / "compare.md").read_text()
    summary = json.loads(
        (out / "5.9-elbow-wall-task-space" / "cbf_qp" / "summary.json").read_text()
    )
    assert summary["qp_fallback_steps"] == 0
    assert "avoidance laws compared" in result.stdout
    bad = escort(
        "compare", "7.1-no-obstacles", "--methods", "field,potential", "--out", tmp_path / "x"
    )
    assert bad.returncode == 2
    assert "unknown method 'potential'" in bad.stderr


def test_run_by_shipped_name_into_default_directory(tmp_path):
    result = escort("run", "7.1-no-obstacles", "--duration", "0.1", "--no-report", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "runs" / "7.1-no-obstacles" / "log.npz").is_file()
    assert "final_position_error_m" in result.stdout


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[scenario]\nduration = = 1\n", "TOML syntax error"),
        ("[scenario]\nduration = -1.0\n", "scenario.duration"),
        (
            SCENARIO_71.read_text().replace('kind = "mirror"', 'kind = "copy"'),
            "unknown kind 'copy'",
        ),
    ],
)
def test_bad_scenario_exits_2_with_one_or_two_lines(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    result = escort("run", path, "--quiet")
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert expected in result.stderr
    assert str(path) in result.stderr.replace("\n", "")
    assert 1 <= len(result.stderr.strip().splitlines()) <= 2


def test_unknown_scenario_name_exits_2():
    result = escort("run", "no-such-scenario")
    assert result.returncode == 2
    assert "escort list" in result.stderr


def test_list_and_info():
    listing = escort("list")
    assert listing.returncode == 0
    assert "7.1-no-obstacles" in listing.stdout
    info = escort("info", "--samples", "200")
    assert info.returncode == 0
    for name in ("kr16", "planar_elbow", "ur5", "panda"):
        assert name in info.stdout
    assert "KR16 home pose" in info.stdout


def test_run_help_mentions_the_flagship():
    assert "7.5-moving-spheres-elbow-up" in escort("run", "--help").stdout.replace("\n", " ")


def test_run_writes_a_report_and_report_rebuilds_it(tmp_path):
    out = tmp_path / "with-report"
    result = escort("run", SCENARIO_71, "--duration", "0.3", "--out", out)
    assert result.returncode == 0, result.stderr
    assert (out / "report.html").is_file()
    assert "file://" in result.stdout
    (out / "report.html").unlink()
    rebuilt = escort("report", out)
    assert rebuilt.returncode == 0, rebuilt.stderr
    assert (out / "report.html").is_file()
    opened = escort("open", out)
    assert opened.returncode == 0
    assert "file://" in opened.stdout


def test_report_of_a_non_run_directory_exits_2(tmp_path):
    result = escort("report", tmp_path)
    assert result.returncode == 2
    assert "not a run directory" in result.stderr


def test_cli_module_is_the_console_script():
    import tomllib

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert project["project"]["scripts"]["escort"] == "escort.cli:main"
