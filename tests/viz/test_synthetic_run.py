"""The synthetic run directory honours the contract of docs/log-format.md."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

CONTRACT = Path(__file__).resolve().parents[2] / "docs" / "log-format.md"


def _contract_keys() -> tuple[set[str], set[str]]:
    """(log keys, summary keys) named in the tables of docs/log-format.md."""
    text = CONTRACT.read_text(encoding="utf-8")
    log_part = text.split("## `log.npz`")[1].split("## `scene.json`")[0]
    summary_part = text.split("## `summary.json`")[1]
    log_keys = set()
    for row in re.findall(r"^\| (`[^|]+`) \|", log_part, flags=re.M):
        log_keys.update(re.findall(r"`([a-z_]+)`", row))
    summary_keys = set(re.findall(r"^\| `([a-z_]+)` \|", summary_part, flags=re.M))
    summary_keys |= set(re.findall(r"`([a-z_]+)` \(", summary_part))
    summary_keys |= set(re.findall(r"`([a-z_]+_m|max_repulsive_force)`", summary_part))
    return log_keys, summary_keys


@pytest.mark.skipif(not CONTRACT.is_file(), reason="docs/log-format.md is not in this tree")
def test_log_keys_are_the_contracts(run3d, run_free):
    log_keys, summary_keys = _contract_keys()
    assert "clearance" in log_keys
    assert "follower_tau_saturated" in log_keys
    with np.load(run3d / "log.npz") as log:
        assert set(log.files) == log_keys
    with np.load(run_free / "log.npz") as log:
        from escort.viz.data import AVOIDANCE_KEYS

        assert set(log.files) == log_keys - set(AVOIDANCE_KEYS)
    summary = json.loads((run3d / "summary.json").read_text())
    assert summary_keys <= set(summary), summary_keys - set(summary)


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
