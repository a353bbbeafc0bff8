"""The control loop on scenario 7.1: convergence, determinism, logs, interruption."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from escort.sim import runner
from escort.sim.scenario import SCENARIO_ROOT, load_scenario

SCENARIO_71 = SCENARIO_ROOT / "thesis" / "7.1-no-obstacles.toml"
DOCS = Path(__file__).resolve().parents[2] / "docs" / "log-format.md"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "7.1"
    return runner.run(load_scenario(SCENARIO_71), out_dir=out, duration=1.5)


@pytest.mark.slow
def test_scenario_71_converges_through_singular_passages():
    """Thesis 7.1: final position error < 1 mm, orientation < 1 mrad; det J dips."""
    result = runner.run(load_scenario(SCENARIO_71), out_dir=False)
    s = result.summary
    assert s["nan_steps"] == 0
    assert not s["interrupted"]
    assert s["final_position_error_m"] < 1e-3
    assert s["final_orientation_error_rad"] < 1e-3
    det = result.log["det_j"]
    assert det.min() < 0.25 * np.median(np.abs(det))  # the singular passages show in det J
    # the follower started off the reference and converged
    e = np.linalg.norm(result.log["position_error"], axis=1)
    assert e[0] > 0.05
    assert e[-1] < 1e-3


def test_same_scenario_and_seed_give_identical_logs():
    scenario = load_scenario(SCENARIO_71)
    a = runner.run(scenario, out_dir=False, duration=0.3, seed=3)
    b = runner.run(scenario, out_dir=False, duration=0.3, seed=3)
    assert a.log.keys() == b.log.keys()
    for key in a.log:
        if key != "control_step_us":  # wall-clock timing is the one non-deterministic field
            np.testing.assert_array_equal(a.log[key], b.log[key], err_msg=key)


def test_run_directory_has_documented_files_and_keys(short_run):
    run_dir = short_run.run_dir
    names = {p.name for p in run_dir.iterdir()}
    assert {"log.npz", "summary.json", "scenario.toml", "scene.json"} <= names
    assert [n for n in names if n.startswith(".")] == [".escort-run"]  # nothing temporary
    marker = json.loads((run_dir / ".escort-run").read_text())
    assert marker["complete"] is True
    assert marker["scenario"] == "7.1-no-obstacles"
    assert not [n for n in {p.name for p in run_dir.parent.iterdir()} if n.startswith(".")]
    assert "duration = 1.5" in (run_dir / "scenario.toml").read_text()
    log = np.load(run_dir / "log.npz")
    documented = set(re.findall(r"^\| `([a-z_]+)`", DOCS.read_text(), flags=re.M))
    documented |= {
        k
        for line in DOCS.read_text().splitlines()
        for k in re.findall(r"`([a-z_]+)`, `([a-z_]+)`", line)[0:1]
        for k in k
    }
    base_keys = {k for k in log.files}
    missing = {k for k in base_keys if k not in DOCS.read_text()}
    assert not missing, f"log keys not documented in docs/log-format.md: {missing}"
    T = len(log["t"])
    assert log["follower_capsules"].shape == (T, 5, 2, 3)
    assert log["leader_capsules"].shape == (T, 5, 2, 3)
    assert log["follower_quaternion"].shape == (T, 4)
    np.testing.assert_allclose(np.linalg.norm(log["follower_quaternion"], axis=1), 1.0, atol=1e-12)
    summary = json.loads((run_dir / "summary.json").read_text())
    for key in (
        "steps",
        "duration_s",
        "nan_steps",
        "rms_position_error_m",
        "final_position_error_m",
        "rms_orientation_error_rad",
        "final_orientation_error_rad",
        "max_torque_nm",
        "control_step_us",
        "real_time_factor",
    ):
        assert key in summary, key
        assert key in DOCS.read_text(), key
    assert summary["steps"] == 1501
    assert set(summary["control_step_us"]) == {"median", "p99"}
    scene = json.loads((run_dir / "scene.json").read_text())
    assert scene["robots"]["follower"]["capsule_radii"] == pytest.approx(
        [0.22, 0.13, 0.11, 0.085, 0.06]
    )


def test_logged_quantities_are_consistent(short_run):
    log = short_run.log
    np.testing.assert_allclose(
        log["position_error"], log["follower_position"] - log["reference_position"], atol=1e-15
    )
    # the quaternions are continuous in time (no sign flips between samples)
    for key in ("follower_quaternion", "reference_quaternion", "leader_quaternion"):
        q = log[key]
        assert np.all(np.sum(q[1:] * q[:-1], axis=1) > 0), key
    # pose and joint state agree: FK of the logged q is the logged position
    from escort.robots import kr16

    follower = kr16(np.array(short_run.scene["robots"]["follower"]["base"]))
    for i in (0, len(log["t"]) // 2, -1):
        np.testing.assert_allclose(
            follower.fk(log["follower_q"][i])[:3, 3], log["follower_position"][i], atol=1e-12
        )


def test_log_rate_decimates(tmp_path):
    text = SCENARIO_71.read_text() + "\n[output]\nlog_rate_hz = 100.0\n"
    path = tmp_path / "decimated.toml"
    path.write_text(text)
    result = runner.run(load_scenario(path), out_dir=False, duration=0.5)
    t = result.log["t"]
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-12)
    assert t[-1] == pytest.approx(0.5)
    assert result.summary["steps"] == 501  # the summary still covers every step


def test_ctrl_c_keeps_what_was_simulated(tmp_path, monkeypatch):
    original = runner.Simulation.step

    def interrupting(self, k):
        if k == 150:
            raise KeyboardInterrupt
        return original(self, k)

    monkeypatch.setattr(runner.Simulation, "step", interrupting)
    result = runner.run(load_scenario(SCENARIO_71), out_dir=tmp_path / "cut", duration=1.0)
    assert result.interrupted
    assert result.summary["steps"] == 150
    assert len(np.load(tmp_path / "cut" / "log.npz")["t"]) == 150
    assert json.loads((tmp_path / "cut" / "summary.json").read_text())["interrupted"] is True


def test_non_finite_state_stops_and_says_where(tmp_path, monkeypatch):
    original = runner.Simulation.advance

    def nan_after(self, step):
        original(self, step)
        nan_after.calls += 1
        if nan_after.calls == 40:
            self.dq_f = self.dq_f * np.nan

    nan_after.calls = 0
    monkeypatch.setattr(runner.Simulation, "advance", nan_after)
    result = runner.run(load_scenario(SCENARIO_71), out_dir=tmp_path / "nan", duration=1.0)
    assert result.interrupted
    assert "non-finite" in result.stop_reason
    assert "t = 0.0390 s" in result.stop_reason
    assert result.summary["nan_steps"] == 1
    assert np.all(np.isfinite(np.load(tmp_path / "nan" / "log.npz")["follower_q"]))


def test_the_progress_bar_ends_at_100_percent(monkeypatch):
    """The last update is every step done (it stopped at 96 % when updates came only every
    200 steps), and the bar stays on the terminal showing it."""
    import io

    from rich.console import Console

    calls = []

    class Recorder(runner._Progress):
        def update(self, done, t):
            calls.append((done, self.total))
            super().update(done, t)

    monkeypatch.setattr(runner, "_Progress", Recorder)
    runner.run(load_scenario(SCENARIO_71), out_dir=False, duration=0.45, quiet=False)
    assert calls[-1][0] == calls[-1][1] == 451

    out = io.StringIO()
    bar = runner._Progress(451, "7.1", Console(file=out, force_terminal=True, width=100), True)
    bar.start -= 10.0  # as if 10 s had passed: long enough for a bar
    for done in (201, 401, 451):
        bar.update(done, done * 1e-3)
    bar.close()
    assert "100%" in out.getvalue()
    assert "t = 0.45 s" in out.getvalue()
