"""Motions: pose, twist and acceleration are analytic and agree with finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from finite_difference import derivative

from escort.errors import ShapeError
from escort.geometry import (
    MOTIONS,
    Circular,
    Linear,
    LinkMotion,
    Oscillating,
    Static,
    Swing,
    Waypoints,
)
from escort.spatial import exp_so3, pose_matrix


def _vee(S):
    return np.array([S[2, 1] - S[1, 2], S[0, 2] - S[2, 0], S[1, 0] - S[0, 1]]) / 2.0


def _link_provider(t):
    R = exp_so3(np.array([0.3 * np.sin(t), 0.2 * t, 0.1]))
    p = np.array([np.cos(t), np.sin(2 * t), 0.5 * t])
    # Its twist and acceleration by finite differences, as a simulator would supply them.
    v = derivative(lambda s: np.array([np.cos(s), np.sin(2 * s), 0.5 * s]), t)
    return pose_matrix(R, p), np.concatenate([v, np.zeros(3)]), np.zeros(6)


MOTION_CASES = {
    "static": Static([0.1, 0.2, 0.3], [0.1, 0.2, 0.3]),
    "linear": Linear([0.1, 0.2, 0.3], [1.0, -0.5, 0.2], None, [0.2, -0.4, 0.9], t0=0.3),
    "circular": Circular([0.5, 0.0, 1.0], 0.3, 2.0, [0.2, 0.1, 1.0], phase=0.4),
    "circular_spin": Circular([0.5, 0.0, 1.0], 0.3, -1.5, [0.0, 1.0, 0.0], 0.1, [0, 0, 1], True),
    "oscillating": Oscillating([0.0, 0.1, 0.2], [0.2, 0.0, -0.1], 0.7, phase=0.5),
    "swing": Swing([0.1, 0.2, 1.0], [0.0, -0.6, 0.0], [1.0, 0.0, 0.2], 0.4, 0.6, 0.3, [0, 0, 0.5]),
    "waypoints": Waypoints(
        [[0, 0, 0], [1, 0.5, 0], [1.5, 1.0, 0.5], [0.5, 0.2, 0.1]], [0.0, 1.0, 1.7, 3.0]
    ),
}


@pytest.mark.parametrize("name", sorted(MOTION_CASES))
@pytest.mark.parametrize("t", [0.13, 0.9, 1.35, 2.2])
def test_rates_match_finite_differences(name, t):
    m = MOTION_CASES[name]
    st = m.state(t)
    assert st.v == pytest.approx(derivative(lambda s: m.state(s).x, t), abs=1e-7)
    assert st.a == pytest.approx(derivative(lambda s: m.state(s).v, t), abs=1e-6)
    Rdot = derivative(lambda s: m.state(s).R, t)
    assert st.omega == pytest.approx(_vee(Rdot @ st.R.T), abs=1e-7)
    assert st.domega == pytest.approx(derivative(lambda s: m.state(s).omega, t), abs=1e-6)
    assert np.allclose(st.R @ st.R.T, np.eye(3))
    # The rigid-body point velocity of a frame-fixed point.
    x_loc = np.array([0.3, -0.2, 0.5])
    pv = derivative(lambda s: m.state(s).transform(x_loc), t)
    assert st.point_velocity(st.transform(x_loc)) == pytest.approx(pv, abs=1e-6)
    pa = derivative(lambda s: m.state(s).point_velocity(m.state(s).transform(x_loc)), t)
    assert st.point_acceleration(st.transform(x_loc)) == pytest.approx(pa, abs=1e-5)
    assert st.T.shape == (4, 4)
    assert st.twist.shape == (6,)
    assert st.acceleration.shape == (6,)


POSITION_CASES = {
    **MOTION_CASES,
    "linear_no_spin": Linear([0.1, 0.2, 0.3], [1.0, -0.5, 0.2], [0.3, 0.0, 0.1], t0=0.3),
    "circular_about_x": Circular([0.5, 0.0, 1.0], 0.3, 2.0, [1.0, 0.0, 0.0], phase=0.4),
}


@pytest.mark.parametrize("name", sorted(POSITION_CASES))
def test_position_is_the_state_s_origin_and_turns_says_whether_the_rotation_moves(name):
    """What the clearance judge reads of a motion: position(t) gives exactly the floats of
    state(t).x, and a motion that says it does not turn keeps one rotation."""
    m = POSITION_CASES[name]
    times = [-0.4, 0.0, 0.13, 0.9, 1.35, 2.2, 3.7, 11.0]
    for t in times:
        assert m.position(t) == tuple(m.state(t).x.tolist()), t
    rotations = [m.state(t).R for t in times]
    constant = all(np.array_equal(R, rotations[0]) for R in rotations)
    assert constant == (not m.turns)


def test_waypoints_pass_through_and_rest_at_the_ends():
    pts = np.array([[0, 0, 0], [1, 0.5, 0], [1.5, 1.0, 0.5], [0.5, 0.2, 0.1]], float)
    times = [0.0, 1.0, 1.7, 3.0]
    m = Waypoints(pts, times)
    for p, t in zip(pts, times, strict=True):
        assert m.state(t).x == pytest.approx(p)
    assert m.state(0.0).v == pytest.approx(np.zeros(3))
    assert m.state(3.0 - 1e-9).v == pytest.approx(np.zeros(3), abs=1e-6)
    assert m.state(-1.0).x == pytest.approx(pts[0])
    assert m.state(5.0).x == pytest.approx(pts[-1])
    # C2 inside: the acceleration is continuous at the knots.
    for t in times[1:-1]:
        assert m.state(t - 1e-9).a == pytest.approx(m.state(t + 1e-9).a, abs=1e-5)
    planar = Waypoints([[0, 0], [1, 1]], [0, 1])
    assert planar.state(0.5).x[2] == 0.0


def test_circular_stays_on_its_circle():
    m = Circular([0.5, 0.0, 1.0], 0.3, 2.0, [0.0, 0.0, 1.0])
    for t in np.linspace(0, 3, 7):
        p = m.state(t).x
        assert np.linalg.norm(p - [0.5, 0, 1]) == pytest.approx(0.3)
        assert p[2] == pytest.approx(1.0)
    assert m.state(0.0).x == pytest.approx([0.8, 0.0, 1.0])  # phase 0 on world x


def test_link_motion_provider_and_set_state():
    m = LinkMotion(_link_provider)
    st = m.state(0.7)
    T, tw, _ = _link_provider(0.7)
    assert st.T == pytest.approx(T)
    assert st.twist == pytest.approx(tw)
    fed = LinkMotion()
    with pytest.raises(ShapeError, match="no state yet"):
        fed.state(0.0)
    fed.set_state(T, tw)
    assert fed.state(123.0).T == pytest.approx(T)
    assert fed.state(0.0).acceleration == pytest.approx(np.zeros(6))
    with pytest.raises(ShapeError, match="LinkMotion: pose"):
        fed.set_state(np.eye(3))
    with pytest.raises(ShapeError, match="LinkMotion: provider"):
        LinkMotion(provider=3)


def test_registry():
    assert {"static", "linear", "circular", "oscillating", "waypoints", "swing", "link"} <= set(
        MOTIONS
    )
    assert MOTIONS["linear"](**{"position": [0, 0, 0], "velocity": [1, 0, 0]}).state(2.0).x[
        0
    ] == pytest.approx(2.0)
    assert not MOTIONS["static"]().moving
    assert MOTIONS["circular"]().moving


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Static([0, 0]), None),
        (lambda: Static([0, 0, 0, 0]), "Static: position"),
        (lambda: Linear(velocity=[1, 0]), None),
        (lambda: Linear(velocity="fast"), "Linear: velocity"),
        (lambda: Circular(radius=-1.0), "Circular: radius"),
        (lambda: Circular(axis=[0, 0, 0]), "Circular: axis"),
        (lambda: Oscillating(frequency=-1.0), "Oscillating: frequency"),
        (lambda: Oscillating(phase=float("inf")), "Oscillating: phase"),
        (lambda: Waypoints([[0, 0, 0]], [0.0]), "Waypoints: points"),
        (lambda: Waypoints([[0, 0, 0], [1, 0, 0]], [0.0, 0.0]), "Waypoints: times"),
        (lambda: Waypoints([[0, 0, 0], [1, 0, 0]], [0.0]), "Waypoints: times"),
        (lambda: Static(rotation=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]), "Static: rotation"),
    ],
)
def test_bad_parameters(build, match):
    if match is None:
        build()  # planar positions are fine
    else:
        with pytest.raises(ShapeError, match=match):
            build()
