"""One scene as a campaign task: the same files as escort run, and every ending a record."""

from __future__ import annotations

import json

import numpy as np
import pytest

from escort.campaign import worker
from escort.campaign.worker import SceneTask, run_scene
from escort.sim.runner import run
from escort.sim.scenario import load_scenario

SCENE = """
[scenario]
duration = {duration}
[follower]
robot = "kr16"
base = {{ position = [0.0, 0.0, 0.0] }}
initial = {{ q_deg = [0.0, -80.0, 100.0, 0.0, 30.0, 0.0] }}
[reference]
kind = "static"
pose = {{ position = [0.0, 1.2, 1.0], rpy_deg = [0.0, 0.0, 180.0] }}
[[obstacles]]
name = "ball"
shape = {{ kind = "sphere", radius = 0.1 }}
motion = {{ kind = "linear", position = [{x}, 1.2, 1.0], velocity = [-0.6, 0.0, 0.0] }}
[avoidance]
whole_robot = true
eta = 0.02
rho0 = 0.25
self_collision = true
[output]
log_rate_hz = 40.0
"""


def test_a_kept_run_is_the_run_escort_run_writes(tmp_path):
    text = SCENE.format(duration=0.3, x=0.7)
    runs = tmp_path / "runs"
    runs.mkdir()
    record = run_scene(SceneTask("ball", text, keep="always", runs_dir=str(runs)))
    assert record["status"] == "ok", record
    path = tmp_path / "ball.toml"
    path.write_text(text)
    direct = run(load_scenario(path), out_dir=tmp_path / "direct")
    kept = runs / "ball"
    timing = ("control_step_us", "real_time_factor", "wall_time_s")
    a = json.loads((kept / "summary.json").read_text())
    b = json.loads((direct.run_dir / "summary.json").read_text())
    assert {k: v for k, v in a.items() if k not in timing} == {
        k: v for k, v in b.items() if k not in timing
    }
    assert {k: v for k, v in record["summary"].items() if k not in timing} == {
        k: v for k, v in b.items() if k not in timing
    }
    la, lb = np.load(kept / "log.npz"), np.load(direct.run_dir / "log.npz")
    assert sorted(la.files) == sorted(lb.files)
    for key in lb.files:
        if key != "control_step_us":
            np.testing.assert_array_equal(la[key], lb[key], err_msg=key)
    assert (kept / "report.html").is_file()
    assert (kept / "scenario.toml").read_text() == text


def test_a_scene_that_outlives_its_timeout_is_killed_and_recorded():
    record = run_scene(SceneTask("slow", SCENE.format(duration=30.0, x=0.9), timeout_s=1.0))
    assert record["status"] == "timeout"
    assert record["wall_s"] < 10.0
    assert "1 s of wall time" in record["error"]


def test_a_scene_escort_refuses_is_a_loader_rejection():
    record = run_scene(SceneTask("touching", SCENE.format(duration=0.2, x=0.0)))
    assert record["status"] == "rejected"
    assert record["categories"] == ["loader rejection"]
    assert "start in contact" in record["error"]
    assert "and ball at" in record["error"]


def test_a_scene_that_raises_is_a_crash_with_its_traceback():
    task = SceneTask("bad", SCENE.format(duration=0.2, x=0.9), files={"no/such/dir.csv": "x"})
    record = run_scene(task)
    assert record["status"] == "crashed"
    assert "FileNotFoundError" in record["error"]


@pytest.mark.parametrize("status", ["ok"])
def test_records_are_plain_json(status):
    record = run_scene(SceneTask("json", SCENE.format(duration=0.1, x=0.9), params={"a": 1}))
    assert record["status"] == status
    assert record["params"] == {"a": 1}
    json.dumps(record, allow_nan=False)


def test_the_worker_loads_the_kernels_once_before_its_first_fork(monkeypatch):
    """escort.compiled.warm runs in the worker's own process once, whatever the scenes."""
    from escort import compiled

    calls = []
    monkeypatch.setattr(worker, "_warmed", False)
    monkeypatch.setattr(compiled, "warm", lambda: calls.append(1) or 0.0)
    worker._warm_once()
    worker._warm_once()
    assert calls == [1]
    assert worker._warmed


def test_warm_loads_the_kernels_of_a_typical_run():
    from escort import compiled
    from escort.control import _barrier_kernels, _follower_kernels
    from escort.geometry.estimator import kernels

    compiled.warm()
    for fn in (
        _follower_kernels.task_space_command,
        kernels.measure,
        _barrier_kernels.other_body_terms,
    ):
        assert fn.signatures, fn
