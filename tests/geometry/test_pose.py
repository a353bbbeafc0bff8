"""Rotation parsing and the small SE(3) helpers."""

from __future__ import annotations

import numpy as np
import pytest

from escort.errors import ShapeError
from escort.geometry.pose import (
    as_point,
    as_rotation,
    exp_so3,
    pose_matrix,
    quaternion_matrix,
    rot_z,
    rotation_between,
    skew,
)


def test_exp_so3_is_orthonormal_and_matches_quaternions(rng):
    for _ in range(50):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-3, 3)
        R = exp_so3(axis * angle)
        assert R @ R.T == pytest.approx(np.eye(3))
        assert np.linalg.det(R) == pytest.approx(1.0)
        q = np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])
        assert quaternion_matrix(q) == pytest.approx(R)
        assert R @ axis == pytest.approx(axis)
    assert exp_so3([1e-10, 0, 0]) == pytest.approx(np.eye(3) + skew([1e-10, 0, 0]), abs=1e-20)
    assert rot_z(0.5) == pytest.approx(exp_so3([0, 0, 0.5]))


def test_skew_is_the_cross_product(rng):
    w, v = rng.normal(size=(2, 4, 3))
    assert np.einsum("kij,kj->ki", skew(w), v) == pytest.approx(np.cross(w, v))


def test_rotation_between(rng):
    for a, b in [rng.normal(size=(2, 3)) for _ in range(20)] + [
        (np.array([0, 0, 1.0]), np.array([0, 0, -1.0])),
        (np.array([1.0, 0, 0]), np.array([2.0, 0, 0])),
    ]:
        R = rotation_between(a, b)
        assert R @ (a / np.linalg.norm(a)) == pytest.approx(b / np.linalg.norm(b))
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_as_rotation_formats_and_errors():
    assert as_rotation(None) == pytest.approx(np.eye(3))
    assert as_rotation([0.2]) == pytest.approx(rot_z(0.2))
    noisy = rot_z(0.3) + 1e-8
    assert np.linalg.det(as_rotation(noisy.tolist())) == pytest.approx(1.0)
    for bad, match in [([[2, 0, 0], [0, 1, 0], [0, 0, 1]], "not a rotation"),
                       ([1, 2], "rotation"), ("x", "rotation"), ([0, 0, 0, 0], "non-zero"),
                       (float("nan"), "finite")]:  # fmt: skip
        with pytest.raises(ShapeError, match=match):
            as_rotation(bad, "rotation")
    with pytest.raises(ShapeError, match="center"):
        as_point([1, 2, 3, 4], "center")
    assert pose_matrix(np.eye(3), [1, 2, 3])[:3, 3] == pytest.approx([1, 2, 3])
