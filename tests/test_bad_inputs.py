"""A catalogue of bad inputs to the command line: every one exits 2 before anything is
simulated or written, with one line that names the file and field (or the flag), no
traceback, and an earlier run directory left byte for byte as it was."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import pytest

from escort.cli import main
from escort.errors import RunDirError
from escort.run_dir import RunDirectory
from escort.sim.scenario import find_scenario

BASE = find_scenario("7.1-no-obstacles").read_text()
PLANAR = find_scenario("5.9-elbow-wall-task-space").read_text()


def edit(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


FOLLOWER = '[follower]\nrobot = "kr16"\n'
BALL = (
    '\n[[obstacles]]\nname = "ball"\n'
    'shape = { kind = "sphere", center = [5.0, 5.0, 5.0], radius = 0.1 }\n'
)
FOLLOWER_BASE = "base = { position = [3.0, 0.0, 0.0] }"

#: (case, scenario text, what the message must contain)
SCENARIOS = [
    ("empty file", "", "scenario: missing"),
    ("TOML syntax", "[scenario]\nduration = = 1\n", "TOML syntax error"),
    ("negative duration", edit(BASE, "duration = 20.0", "duration = -1.0"), "scenario.duration"),
    ("duration as text", edit(BASE, "duration = 20.0", 'duration = "20"'), "scenario.duration"),
    ("NaN duration", edit(BASE, "duration = 20.0", "duration = nan"), "scenario.duration"),
    ("zero dt", edit(BASE, "dt = 0.001", "dt = 0.0"), "scenario.dt"),
    ("dt above duration", edit(BASE, "dt = 0.001", "dt = 30.0"), "scenario.dt"),
    ("typo in a key", edit(BASE, "duration = 20.0", "durration = 20.0"), "scenario.durration"),
    ("typo in a table", edit(BASE, "[follower]\n", "[folower]\n"), "did you mean 'follower'"),
    (
        "typo in a sub-table",
        edit(BASE, "[follower.controller]", "[folower.controller]"),
        "line 4",  # the line of [folower.controller]; checked more precisely below
    ),
    ("unknown objective", edit(BASE, 'kind = "mirror"', 'kind = "copy"'), "objective.kind"),
    ("unknown robot", edit(BASE, FOLLOWER, '[follower]\nrobot = "kr61"\n'), "follower.robot"),
    (
        "two initial configurations",
        edit(
            BASE,
            'initial = { branch = "right/up/noflip", offset',
            'initial = { q_deg = [0, 0, 0, 0, 0, 0], branch = "right/up/noflip", offset',
        ),
        "follower.initial",
    ),
    (
        "short q_deg",
        edit(
            BASE,
            'initial = { branch = "right/up/noflip", offset_deg = [5.0, -5.0, 5.0, 10.0, -10.0, '
            "10.0] }",
            "initial = { q_deg = [0.0, 10.0] }",
        ),
        "follower.initial.q_deg",
    ),
    (
        "short offset_deg",
        edit(BASE, "offset_deg = [5.0, -5.0, 5.0, 10.0, -10.0, 10.0]", "offset_deg = [5.0]"),
        "follower.initial.offset_deg",
    ),
    (
        "torque limits of the wrong length",
        edit(BASE, FOLLOWER, FOLLOWER + "torque_limits = [100.0, 200.0]\n"),
        "follower.torque_limits",
    ),
    (
        "negative torque limit",
        edit(BASE, FOLLOWER, FOLLOWER + "torque_limits = -100\n"),
        "follower.torque_limits",
    ),
    (
        "negative friction",
        edit(BASE, FOLLOWER, FOLLOWER + "friction = [-1.0, 0, 0, 0, 0, 0]\n"),
        "follower.friction",
    ),
    ("zero gain", edit(BASE, "kp = 100.0      # 1/s^2", "kp = 0.0"), "follower.controller.kp"),
    (
        "unknown controller",
        edit(BASE, 'kind = "task_space"', 'kind = "task"'),
        "follower.controller.kind",
    ),
    ("unknown shape", BASE + BALL.replace('"sphere"', '"sphre"'), "obstacles[0].shape.kind"),
    ("shape kind a number", BASE + BALL.replace('"sphere"', "3"), "obstacles[0].shape.kind"),
    ("shape typo", BASE + BALL.replace("radius", "radus"), "obstacles[0].shape.radus"),
    ("negative radius", BASE + BALL.replace("radius = 0.1", "radius = -0.1"), "obstacles[0].shape"),
    (
        "motion typo",
        BASE + BALL + 'motion = { kind = "circular", angular_sped = 1.0 }\n',
        "obstacles[0].motion.angular_sped",
    ),
    (
        "unknown motion",
        BASE + BALL + 'motion = { kind = "teleport" }\n',
        "obstacles[0].motion.kind",
    ),
    ("ignore typo", BASE + BALL + 'ignore = ["colum"]\n', "obstacles[0].ignore[0]"),
    (
        "union without shapes",
        BASE + '\n[[obstacles]]\nshape = { kind = "union" }\n',
        "obstacles[0].shape",
    ),
    ("unknown field", BASE + BALL + '\n[avoidance]\nfield = "ttcx"\n', "avoidance.field"),
    ("negative rho0", BASE + BALL + "\n[avoidance]\nrho0 = -0.3\n", "avoidance.rho0"),
    (
        "leader links without a leader",
        edit(PLANAR, "[avoidance]\n", "[avoidance]\nleader_links = true\n"),
        "avoidance.leader_links",
    ),
    (
        "a ball through the follower at the start",
        BASE + BALL.replace("[5.0, 5.0, 5.0]", "[3.0, 0.0, 0.5]"),
        "start in contact",
    ),
    (
        "bases 0.2 m apart",
        edit(BASE, FOLLOWER_BASE, "base = { position = [0.2, 0.0, 0.0] }"),
        "start in contact",
    ),
    (
        "q5 at 300 deg",
        edit(BASE, "-10.0, 10.0] }", "300.0, 10.0] }"),
        "outside the joint limits",
    ),
    (
        "waypoints of unequal lengths",
        edit(
            BASE,
            'kind = "lissajous"\ncenter = [0.0, 1.3, 1.0]',
            'kind = "waypoints"\ntimes = [0.0, 1.0]\npositions = [[0.0, 1.3, 1.0]]\n'
            "center = [0.0, 1.3, 1.0]",
        ),
        "leader.trajectory",
    ),
    (
        "a trajectory file that is not there",
        edit(
            BASE,
            'kind = "lissajous"\ncenter = [0.0, 1.3, 1.0]            # m, in front of the leader\n'
            "amplitude = [0.35, 0.2, 0.3]        # m\nfrequency_hz = [0.1, 0.13, 0.17]\n"
            "orientation = { rpy_deg = [0.0, 0.0, -90.0], wobble_deg = [0.0, 20.0, 0.0], "
            "wobble_hz = 0.11 }\nramp = 1.0                          # s, smooth start",
            'kind = "csv"\npath = "no-such-file.csv"',
        ),
        "leader.trajectory",
    ),
    ("negative log rate", BASE + "\n[output]\nlog_rate_hz = -5.0\n", "output.log_rate_hz"),
    (
        "look_at without standoff",
        edit(BASE, 'kind = "mirror"', 'kind = "look_at"\ndirection = [0, 0, 1]'),
        "objective.standoff",
    ),
    (
        "two-angle rpy",
        edit(BASE, FOLLOWER_BASE, "base = { position = [3.0, 0.0, 0.0], rpy_deg = [0.0, 1.0] }"),
        "follower.base.rpy_deg",
    ),
    (
        "non-unit quaternion",
        edit(BASE, FOLLOWER_BASE, "base = { position = [3.0, 0, 0], quaternion = [0, 0, 0, 2] }"),
        "follower.base",
    ),
    (
        "unknown branch",
        edit(
            BASE,
            'initial = { branch = "right/up/noflip", offset',
            'initial = { branch = "xyz", offset',
        ),
        "follower.initial.branch",
    ),
]


def files_of(directory: Path) -> dict[str, str]:
    """Every file below ``directory`` (relative path -> sha256): what 'unchanged' means."""
    return {
        str(p.relative_to(directory)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(directory.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def earlier(tmp_path_factory):
    """A complete earlier run, its files recorded."""
    path = tmp_path_factory.mktemp("earlier") / "run"
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--out", str(path), "--quiet"]
    assert main([*argv, "--no-report"]) == 0
    return path, files_of(path)


def exits_2_with(capsys, argv, *expected):
    """Run the CLI in-process: exit status 2, one line, naming what is expected."""
    status = _main(argv)
    err = capsys.readouterr().err
    assert status == 2, err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for text in expected:
        assert text in err, err
    return err


def _main(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:  # argparse's own usage errors
        return int(exc.code or 0)


@pytest.mark.parametrize(("case", "text", "expected"), SCENARIOS, ids=[c for c, _, _ in SCENARIOS])
def test_a_bad_scenario_file(case, text, expected, tmp_path, capsys, earlier):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    run_dir, before = earlier
    err = exits_2_with(capsys, ["run", str(path), "--out", str(run_dir), "--quiet"], expected)
    if case != "TOML syntax":  # every other message starts with the file (and usually a line)
        assert err.startswith(f"escort: {path}"), err
    assert files_of(run_dir) == before
    assert not [p for p in run_dir.parent.iterdir() if p.name != run_dir.name]  # no staging


@pytest.mark.parametrize(
    ("case", "needle", "expected"),
    [
        ("torque limits of the wrong length", "torque_limits = [", "follower.torque_limits"),
        (
            "a ball through the follower at the start",
            'initial = { branch = "right/up/noflip", off',
            "start in contact",
        ),
    ],
    ids=["built", "pre-flight"],
)
def test_overridden_runs_cite_the_line_of_the_file(case, needle, expected, tmp_path, capsys):
    """--duration and --seed rewrite the scenario's text (a header line, a seed line added
    where the file has none): the messages still cite the lines of the file the user has."""
    text = edit(dict((c, t) for c, t, _ in SCENARIOS)[case], "seed = 0\n", "")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = next(n for n, t in enumerate(text.splitlines(), 1) if t.startswith(needle))
    for flags in ([], ["--duration", "0.05"], ["--duration", "0.05", "--seed", "3"]):
        err = exits_2_with(capsys, ["run", str(path), "--quiet", *flags], expected)
        assert err.startswith(f"escort: {path}, line {line}: "), (flags, err)


def test_a_sub_table_typo_points_at_its_line(tmp_path, capsys):
    text = edit(BASE, "[follower.controller]", "[folower.controller]")
    path = tmp_path / "bad.toml"
    path.write_text(text)
    line = text.splitlines().index("[folower.controller]") + 1
    exits_2_with(capsys, ["run", str(path), "--quiet"], f"line {line}: folower: unknown key")


def test_binary_and_latin_1_files_name_the_line_and_column(tmp_path, capsys):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00garbage\x80\n")
    exits_2_with(capsys, ["run", str(binary)], "line 1, column 1: not UTF-8")
    latin = tmp_path / "latin1.toml"
    latin.write_bytes('[scenario]\nname = "café"\nduration = 1.0\n'.encode("latin-1"))
    exits_2_with(capsys, ["run", str(latin)], "line 2, column 12: not UTF-8")


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["--duration", "-1"], "--duration"),
        (["--duration", "nan"], "--duration"),
        (["--duration", "0"], "--duration"),
        (["--seed", "abc"], "--seed"),
        (["--log-level"], "unrecognized arguments"),
    ],
)
def test_a_bad_flag_names_the_flag(flags, expected, capsys, earlier):
    run_dir, before = earlier
    exits_2_with(capsys, ["run", "7.1-no-obstacles", "--out", str(run_dir), *flags], expected)
    assert files_of(run_dir) == before


def test_unknown_scenarios_name_the_way_out(tmp_path, capsys):
    exits_2_with(capsys, ["run", "no-such-scenario"], "escort list")
    exits_2_with(capsys, ["run", str(tmp_path / "missing.toml")], "no such scenario file")


def test_run_directories_escort_did_not_write_are_refused(tmp_path, capsys, earlier):
    mine = tmp_path / "my-files"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--quiet", "--no-report"]
    exits_2_with(capsys, [*argv, "--out", str(mine)], str(mine), "escort did not write")
    assert files_of(mine) == {"thesis.tex": hashlib.sha256(b"precious").hexdigest()}
    a_file = tmp_path / "notes.txt"
    a_file.write_text("notes")
    exits_2_with(capsys, [*argv, "--out", str(a_file)], "not a directory")
    assert a_file.read_text() == "notes"
    exits_2_with(capsys, [*argv, "--out", str(a_file / "run")], "cannot write", "not a directory")
    exits_2_with(capsys, [*argv, "--out", str(a_file / "a" / "run")], "not a directory")
    exits_2_with(capsys, [*argv, "--out", "/proc/escort-run"], "cannot write")
    cwd = os.getcwd()
    try:
        os.chdir(mine)
        exits_2_with(capsys, [*argv, "--out", "."], "current directory")
    finally:
        os.chdir(cwd)
    assert files_of(mine) == {"thesis.tex": hashlib.sha256(b"precious").hexdigest()}
    assert files_of(earlier[0]) == earlier[1]


def test_files_added_to_a_run_directory_are_not_replaced(tmp_path, capsys):
    path = tmp_path / "run"
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--quiet", "--no-report"]
    assert main([*argv, "--out", str(path)]) == 0
    (path / "report.html").write_text("<html>")  # what escort report adds is escort's own
    (path / "figures").mkdir()
    (path / "figures" / "tracking.png").write_bytes(b"png")
    assert main([*argv, "--out", str(path)]) == 0
    (path / "notes.md").write_text("my analysis")
    before = files_of(path)
    exits_2_with(capsys, [*argv, "--out", str(path)], str(path), "(notes.md)", "--force")
    assert files_of(path) == before


def test_a_stopped_run_beside_a_complete_one_never_replaces_a_file(tmp_path, capsys):
    path = tmp_path / "run"
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--quiet", "--no-report"]
    assert main([*argv, "--out", str(path)]) == 0
    (tmp_path / "run.incomplete").write_text("mine")
    directory = RunDirectory(path)
    with pytest.raises(
        RunDirError, match=r"run\.incomplete: .*the run is in .*run\.incomplete\.new-"
    ):
        directory.write(lambda d: (d / "log.npz").write_text("partial"), complete=False)
    assert (tmp_path / "run.incomplete").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_second_run_into_a_directory_in_use_is_refused_at_once(capsys, earlier):
    run_dir, before = earlier
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--out", str(run_dir), "--quiet"]
    with RunDirectory(run_dir).locked():
        exits_2_with(capsys, argv, "another escort run")
    assert files_of(run_dir) == before


@pytest.mark.parametrize(
    ("damage", "expected"),
    [
        (lambda d: (d / "log.npz").write_bytes((d / "log.npz").read_bytes()[:5000]), "truncated"),
        (lambda d: (d / "log.npz").write_bytes(os.urandom(20000)), "not an escort log"),
        (lambda d: (d / "log.npz").unlink(), "no log.npz"),
        (lambda d: (d / "summary.json").write_text("{not json"), "summary.json"),
        (lambda d: (d / "scene.json").write_text("[1, 2]"), "scene.json"),
    ],
)
def test_a_damaged_run_directory_is_reported_in_one_line(damage, expected, tmp_path, capsys):
    path = tmp_path / "run"
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--out", str(path), "--quiet"]
    assert main([*argv, "--no-report"]) == 0
    damage(path)
    exits_2_with(capsys, ["report", str(path)], expected)


def test_a_run_directory_the_report_cannot_be_written_into_is_named(tmp_path, capsys, monkeypatch):
    path = tmp_path / "run"
    argv = ["run", "7.1-no-obstacles", "--duration", "0.05", "--out", str(path), "--quiet"]
    assert main([*argv, "--no-report"]) == 0

    def refused(prefix="", dir=None, **_):  # what a read-only run directory does
        raise PermissionError(13, "Permission denied", f"{dir}/{prefix}x1y2z3")

    monkeypatch.setattr("escort.viz.report.tempfile.mkdtemp", refused)
    err = exits_2_with(capsys, ["report", str(path)], "cannot write its report")
    assert err == f"escort: {path}: cannot write its report: Permission denied\n"
