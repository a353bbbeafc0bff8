"""escort.spatial: rotation parsing, roll-pitch-yaw, quaternions and moving frames."""

from __future__ import annotations

import finite_difference as fd
import numpy as np
import pinocchio as pin
import pytest

from escort.errors import ShapeError
from escort.geometry import Box
from escort.spatial import (
    MovingFrame,
    as_point,
    as_rotation,
    cross,
    cross3,
    exp_so3,
    log_so3,
    pose_matrix,
    quaternion_matrices,
    quaternion_matrix,
    quaternions_from_matrices,
    rot_z,
    rpy,
    rpy_matrix,
    rpy_of_matrices,
    skew,
    skew3,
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


def test_rpy_is_the_thesis_zyx_order_and_pinocchios_reversed(rng):
    for _ in range(50):
        Phi = rng.uniform([-3, -1.5, -3], [3, 1.5, 3])
        R = rpy_matrix(Phi)
        np.testing.assert_allclose(
            R, rot_z(Phi[0]) @ exp_so3([0, Phi[1], 0]) @ exp_so3([Phi[2], 0, 0]), atol=1e-14
        )
        np.testing.assert_allclose(R, pin.rpy.rpyToMatrix(Phi[2], Phi[1], Phi[0]), atol=1e-14)
        np.testing.assert_allclose(rpy(R), Phi, atol=1e-12)
    Rs = np.array([rpy_matrix(p) for p in rng.uniform(-1.5, 1.5, (20, 3))])
    np.testing.assert_allclose(rpy_of_matrices(Rs), [rpy(R) for R in Rs], atol=1e-14)


def test_quaternions_round_trip_and_match_pinocchio(rng):
    Rs = np.array([exp_so3(rng.normal(size=3)) for _ in range(40)] + [np.diag([1.0, -1, -1]),
                   np.diag([-1.0, 1, -1]), np.diag([-1.0, -1, 1]), np.eye(3)])  # fmt: skip
    q = quaternions_from_matrices(Rs)
    np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(quaternion_matrices(q), Rs, atol=1e-14)
    for R, qi in zip(Rs, q, strict=True):
        ref = pin.Quaternion(R).coeffs()  # (x, y, z, w)
        assert min(np.abs(qi - ref).max(), np.abs(qi + ref).max()) < 1e-14
    np.testing.assert_allclose(quaternion_matrices(np.zeros(4)), np.eye(3))


def test_log_inverts_exp(rng):
    for _ in range(20):
        w = rng.normal(size=3)
        w *= rng.uniform(0, 3) / np.linalg.norm(w)
        np.testing.assert_allclose(log_so3(exp_so3(w)), w, atol=1e-12)


def test_hot_path_helpers_match_numpy(rng):
    a, b = rng.normal(size=(2, 3))
    np.testing.assert_allclose(cross3(a, b), np.cross(a, b), atol=1e-15)
    np.testing.assert_allclose(skew3(a) @ b, np.cross(a, b), atol=1e-15)
    A, B = rng.normal(size=(2, 5, 4, 3))
    np.testing.assert_allclose(cross(A, B), np.cross(A, B), atol=1e-14)


def test_moving_frame_point_motion_is_the_derivative_of_its_position(rng):
    """A frame turning at constant domega: the rigid point's velocity and acceleration are
    the finite differences of its position (and of its velocity)."""
    x0, v0, a0 = rng.normal(size=(3, 3))
    w0, dw = rng.normal(size=(2, 3))
    r_local = rng.normal(size=3)
    # R(t) = exp([w0 t + dw t^2 / 2]) only for parallel w0, dw: keep them parallel
    dw = 0.7 * w0

    def frame(t):
        R = exp_so3(w0 * t + 0.5 * dw * t * t)
        return MovingFrame(x0 + v0 * t + 0.5 * a0 * t * t, R, v0 + a0 * t, w0 + dw * t, a0, dw)

    t = 0.3
    f = frame(t)
    r = f.R @ r_local
    p, v, a = f.rigid_point(r)
    np.testing.assert_allclose(p, f.transform(r_local), atol=1e-14)
    np.testing.assert_allclose(
        v, fd.derivative(lambda s: frame(s).transform(r_local), t), atol=1e-7
    )
    np.testing.assert_allclose(v, f.point_velocity(p), atol=1e-14)
    np.testing.assert_allclose(a, f.point_acceleration(p), atol=1e-13)
    np.testing.assert_allclose(
        a, fd.derivative(lambda s: frame(s).rigid_point(frame(s).R @ r_local)[1], t), atol=1e-6
    )
    np.testing.assert_allclose(f.T, pose_matrix(f.R, f.x))
    assert f.twist.shape == f.acceleration.shape == (6,)
    still = MovingFrame.static(f.T)
    assert not still.v.any()
    assert not still.domega.any()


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


@pytest.mark.parametrize("scale", [2.0, 1.0 + 5e-6])  # 5e-6: inside allclose's relative slack
def test_a_scaled_rotation_is_refused_in_one_line_naming_the_tolerance(scale):
    with pytest.raises(ShapeError) as info:
        Box(rotation=scale * np.eye(3))
    message = str(info.value)
    assert "\n" not in message, message
    assert "rotation is not a rotation matrix (R R^T = I within 1e-06, det +1)" in message
