"""Repulsive fields (5.1), (5.4), (6.97) and the 1-D responses of section 6.6.2."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from escort.control.repulsion import (
    DistanceField,
    JointLimitField,
    TimeToCollisionField,
    distance_equilibrium,
)
from escort.errors import ControlError

finite = st.floats(-10, 10)


def test_distance_field_formula_and_support():
    f = DistanceField(eta=0.02, rho0=0.3)
    d = np.array([0.05, 0.1, 0.2, 0.3, 0.31, 2.0])
    expected = np.where(d <= 0.3, 0.02 * (1 / d - 1 / 0.3) / d**2, 0.0)
    np.testing.assert_allclose(f(d, np.zeros_like(d)), expected)
    assert f(np.array(0.3), np.array(0.0)) == 0.0  # continuous at rho0
    F = f(np.linspace(0.01, 0.3, 50), np.zeros(50))
    assert np.all(np.diff(F) < 0)  # grows as the obstacle nears


@given(finite, finite)
def test_fields_are_finite_and_non_negative_everywhere(d, d_dot):
    for field in (DistanceField(1.0, 0.3), TimeToCollisionField(1.0, 0.5)):
        F = field(np.array(d), np.array(d_dot))
        assert np.isfinite(F)
        assert F >= 0


def test_ttc_field_5_4():
    f = TimeToCollisionField(eta=0.5, t0=1.0)
    d = np.full(5, 0.2)
    d_dot = np.array([0.1, 0.0, -0.1, -0.2, -1.0])  # receding, still, approaching slowly..fast
    Tc = -d / np.where(d_dot == 0, np.nan, d_dot)
    F = f(d, d_dot)
    assert F[0] == 0.0
    assert F[1] == 0.0
    assert F[2] == 0.0  # T_c = 2 s > T0
    for i in (3, 4):
        assert F[i] == pytest.approx(0.5 * (1 / Tc[i] - 1 / 1.0) / Tc[i] ** 2)
    assert F[4] > F[3]
    # bounded as d_dot -> 0 from below: no NaN, tends to 0
    tiny = f(np.full(3, 0.2), np.array([-1e-12, -1e-300, -0.0]))
    np.testing.assert_array_equal(tiny, 0.0)


def test_penetration_and_caps_give_finite_numbers():
    f = DistanceField(1.0, 0.3, max_force=500.0)
    F = f(np.array([-0.1, 0.0, 1e-9]), np.zeros(3))
    np.testing.assert_array_equal(F, 500.0)
    uncapped = DistanceField(1.0, 0.3)(np.array([-0.1]), np.zeros(1))
    assert np.isfinite(uncapped).all()
    assert uncapped[0] > 1e8


def test_bad_field_parameters():
    with pytest.raises(ControlError, match="rho0"):
        DistanceField(1.0, -0.3)
    with pytest.raises(ControlError, match="eta"):
        TimeToCollisionField(0.0, 1.0)


def test_joint_limit_field_pushes_away_from_the_limits():
    """(6.97) with the signs that repel (the printed ones attract, docs/errata.md)."""
    field = JointLimitField(np.array([-1.0, -1.0]), np.array([1.0, 1.0]), eta=0.1, rho0=0.2)
    u = field(np.array([-0.95, 0.95]))
    assert u[0] > 0
    assert u[1] < 0
    np.testing.assert_array_equal(field(np.array([0.0, 0.5])), 0.0)
    assert np.isfinite(field(np.array([-1.5, 1.5]))).all()  # beyond the limits: finite


def simulate_1d(field, kp, kd, gap, dt=1e-4, T=6.0, x0=-0.5):
    """The scalar system of 6.6.2: wall at x = 0 (obstacle x > 0), reference at x_d = gap > 0.

    x'' = -kp (x - x_d) - kd x' - F(d, d_dot), d = -x, from rest at x0 < 0.
    """
    x, v = x0, 0.0
    xs, vs = [], []
    for _ in range(int(T / dt)):
        d, d_dot = -x, -v
        F = float(field(np.array(d), np.array(d_dot)))
        a = -kp * (x - gap) - kd * v - F
        v += dt * a
        x += dt * v
        xs.append(x)
        vs.append(v)
    return np.array(xs), np.array(vs)


def test_distance_field_settles_at_the_root_of_6_61():
    """The collision-free equilibrium of the distance field is the root of (6.61)."""
    field, kp, kd, gap = DistanceField(eta=0.002, rho0=0.3), 10.0, 8.0, 0.2
    x, _v = simulate_1d(field, kp, kd, gap)
    d_root = distance_equilibrium(field, kp, gap)
    assert abs(-x[-1] - d_root) < 1e-4
    assert np.all(x < 0)  # never reaches the wall
    # kp e = F at the root
    assert kp * (d_root + gap) == pytest.approx(
        float(field(np.array(d_root), np.array(0.0))), rel=1e-9
    )


def test_ttc_field_approaches_the_wall_with_vanishing_speed():
    """6.6.2: with the time-to-collision field the error tends to the wall, d_dot -> 0."""
    field, kp, kd, gap = TimeToCollisionField(eta=0.05, t0=0.5), 10.0, 8.0, 0.2
    x, v = simulate_1d(field, kp, kd, gap, T=8.0)
    assert np.all(x < 0)
    d_root = distance_equilibrium(DistanceField(eta=0.002, rho0=0.3), kp, gap)
    assert -x[-1] < 0.01 < d_root  # far closer to the wall than the distance field settles
    assert abs(v[-1]) < 1e-3  # and arriving with vanishing speed


# ---- the time-to-collision field at the control rate (docs/control.md) ------------------------


@given(
    st.floats(1e-6, 0.3),
    st.floats(-5.0, 1.0),
    st.floats(0.01, 1.0),
    st.floats(-100.0, 100.0),
)
def test_the_implicit_ttc_force_is_the_field_at_the_closing_rate_it_leaves(d, d_dot, mu, a):
    """F = F_5.4(d, d_dot + dt (a + mu F)): the fixed point backward Euler asks for, and zero
    exactly where the step leaves the pair closing no faster than 1/T0."""
    dt, eta, t0 = 1e-3, 0.5, 1.0
    implicit = TimeToCollisionField(eta, t0, dt=dt)
    explicit = TimeToCollisionField(eta, t0)  # no step: (5.4) as printed
    F = float(implicit(np.array(d), np.array(d_dot), np.array(mu), np.array(a)))
    after = d_dot + dt * (a + mu * F)
    expected = float(explicit(np.array(d), np.array(after)))
    assert F == pytest.approx(expected, rel=1e-9, abs=1e-9)
    if -(d_dot + dt * a) / d <= 1.0 / t0:
        assert F == 0.0


def test_the_implicit_ttc_field_holds_a_steady_push_off_the_wall():
    """A point pushed into a wall at 25 m/s^2: explicit (5.4) at 1 kHz switches on and off
    every few steps; the implicit field stays on, and d shrinks geometrically, never to zero
    within the run (the discrete 'collides at t = infinity')."""
    dt, push = 1e-3, -25.0

    def run(field, steps=3000):
        d, v, switches, on = 0.05, -0.2, 0, False
        ds = []
        for _ in range(steps):
            F = float(field(np.array(d), np.array(v), None, np.array(push)))
            switches += (F > 0) != on
            on = F > 0
            v += dt * (push + F)
            d += dt * v
            ds.append(d)
        return np.array(ds), switches

    ds, switches = run(TimeToCollisionField(0.5, 1.0, dt=dt))
    assert switches == 1
    assert ds.min() > 0.0
    assert np.all(np.diff(ds[500:]) < 0)  # still closing, ever more slowly
    _, switches_explicit = run(TimeToCollisionField(0.5, 1.0))
    assert switches_explicit > 100


def test_penetration_is_pushed_out_with_the_cap_and_the_cap_scales_with_mobility():
    """(5.4) has no value for d <= 0; a pair there is pushed out with the cap (the old rule gave
    4 eta / T0^3 = 2 m/s^2 to a pair not deepening), and the cap limits the acceleration the
    point gets: over a mobility of 0.1 the commanded cap is ten times larger."""
    f = TimeToCollisionField(0.5, 1.0, dt=1e-3, max_force=1000.0)
    F = f(np.array([-1e-3, -1e-3]), np.array([0.0, 0.1]), np.array([1.0, 0.1]))
    np.testing.assert_allclose(F, [1000.0, 10000.0])
    d = DistanceField(1.0, 0.3, max_force=1000.0)
    np.testing.assert_allclose(d(np.array([1e-4]), np.zeros(1), np.array([0.05])), 20000.0)


def test_the_guard_grows_without_bound_where_5_4_gives_nothing():
    """A pair 2 mm away moving tangentially (d_dot = 0): (5.4) is zero, the guarded field is
    the short-range distance field's (5.3: the force grows without bound near contact)."""
    guard = DistanceField(7e-5, 0.05)
    f = TimeToCollisionField(0.5, 1.0, dt=1e-3, guard=guard)
    d = np.array([0.002, 0.01, 0.04, 0.06])
    F = f(d, np.zeros(4))
    np.testing.assert_allclose(F, guard(d, np.zeros(4)))
    assert F[0] > 10.0 * F[1] > 0.0
    assert F[3] == 0.0
    assert TimeToCollisionField(0.5, 1.0, dt=1e-3)(d, np.zeros(4)).max() == 0.0


def test_the_ttc_part_fades_in_at_the_edge_of_the_sensing_range():
    f = TimeToCollisionField(0.5, 1.0, dt=1e-3, reach=0.2)
    d = np.array([0.1, 0.15, 0.175, 0.2])
    F = f(d, np.full(4, -1.0), None, np.zeros(4))
    plain = TimeToCollisionField(0.5, 1.0, dt=1e-3)(d, np.full(4, -1.0), None, np.zeros(4))
    assert F[0] == plain[0]
    assert F[1] == plain[1]  # inside 0.75 of the reach: untouched
    assert 0.0 < F[2] < plain[2]
    assert F[3] == 0.0
