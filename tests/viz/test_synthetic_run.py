"""The synthetic run directory honours the contract of docs/log-format.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from escort.sim.log import Layout, documented_shapes

CONTRACT = Path(__file__).resolve().parents[2] / "docs" / "log-format.md"


def _layout(run_dir: Path) -> Layout:
    """The sizes of a run directory's log (escort.sim.log.Layout) from its scene."""
    scene = json.loads((run_dir / "scene.json").read_text())
    follower, leader = scene["robots"]["follower"], scene["robots"]["leader"]
    with np.load(run_dir / "log.npz") as log:
        nf, nl = log["follower_q"].shape[1], log["leader_q"].shape[1]
        nt = 2 if scene["planar"] else 6
    Kf, Kl, M = (
        len(follower["capsule_radii"]),
        len(leader["capsule_radii"]),
        len(scene["obstacles"]),
    )
    world = M > 0
    return Layout(
        nf, Kf, nt, nl=nl, Kl=Kl, M=M, Ke=Kf if world else 0, Pm=M + Kl if world else 0,
        Pj=M + Kl if world else 0, leader=True, world=world,
    )  # fmt: skip


def test_the_synthetic_logs_are_the_simulator_s_log(run3d, run_free):
    """Keys and per-sample shapes: exactly those of escort.sim.log's table (the simulator's
    own log), for a run with obstacles and one without."""
    for run_dir in (run3d, run_free):
        expected = documented_shapes(_layout(run_dir))
        with np.load(run_dir / "log.npz") as log:
            if not _layout(run_dir).world:  # the synthetic free run keeps empty obstacle arrays
                expected |= {"obstacle_position": (0, 3), "obstacle_quaternion": (0, 4)}
            assert set(log.files) == set(expected)
            for key, shape in expected.items():
                assert log[key].shape[1:] == shape, key
    summary = json.loads((run3d / "summary.json").read_text())
    documented = (CONTRACT.read_text().split("## `summary.json`")[1]).split("\n")
    keys = {line.split("`")[1] for line in documented if line.startswith("| `")}
    assert set(summary) <= keys, set(summary) - keys
    optional = {"initial_contacts", "initial_outside_limits"}  # an opted-in unsafe start
    optional |= {"barrier_slack_steps", "qp_solved_steps", "qp_fallback_steps"}  # cbf_qp only
    camera = CONTRACT.read_text().split("Added by a `[camera]`")[1].split("\n")
    camera_keys = {line.split("`")[1] for line in camera if line.startswith("| `")}
    assert "clear_view_fraction" in camera_keys  # the synthetic runs have no camera
    assert keys - set(summary) - camera_keys <= optional


def test_shapes_and_units(run3d):
    scene = json.loads((run3d / "scene.json").read_text())
    Kf = len(scene["robots"]["follower"]["capsule_radii"])
    Kl = len(scene["robots"]["leader"]["capsule_radii"])
    M = len(scene["obstacles"])
    with np.load(run3d / "log.npz") as log:
        T = len(log["t"])
        assert T == 3001
        np.testing.assert_allclose(np.diff(log["t"]), scene["dt"])
        expect = {
            "leader_q": (T, 6),
            "follower_tau_saturated": (T, 6),
            "reference_velocity": (T, 6),
            "follower_capsules": (T, Kf, 2, 3),
            "leader_capsules": (T, Kl, 2, 3),
            "obstacle_position": (T, M, 3),
            "obstacle_quaternion": (T, M, 4),
            "clearance": (T, Kf, M + Kl),
            "closest_robot_point": (T, Kf, M + Kl, 3),
            "active_contacts": (T,),
        }
        for key, shape in expect.items():
            assert log[key].shape == shape, key
        assert log["follower_tau_saturated"].dtype == bool
        for key in ("leader_quaternion", "reference_quaternion", "follower_quaternion"):
            np.testing.assert_allclose(np.linalg.norm(log[key], axis=1), 1.0, atol=1e-9)
            # continuous in time (no sign flips)
            assert np.all(np.sum(log[key][1:] * log[key][:-1], axis=1) > 0.9)
        # the tool pose is the last capsule's far end region: within a metre of it
        gap = np.linalg.norm(log["follower_position"] - log["follower_capsules"][:, -1, 1], axis=1)
        assert gap.max() < 0.5
        # witness points are a clearance apart (exact for the closed forms)
        d = np.linalg.norm(log["closest_robot_point"] - log["closest_obstacle_point"], axis=-1)
        np.testing.assert_allclose(d[..., :5], np.abs(log["clearance"][..., :5]), atol=1e-9)


def test_planar_run_stays_in_the_plane(run_planar):
    scene = json.loads((run_planar / "scene.json").read_text())
    assert scene["planar"] is True
    with np.load(run_planar / "log.npz") as log:
        for key in ("follower_capsules", "leader_capsules", "follower_position"):
            np.testing.assert_allclose(log[key][..., 2], 0.0, atol=1e-12)
        assert log["follower_q"].shape[1] == 2
