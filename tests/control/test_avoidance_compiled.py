"""The compiled avoidance law and fields against the reference (escort.compiled): random
states, contacts and fields, both paths, every output to 1e-10 relative."""

from __future__ import annotations

import numpy as np
import pytest

from escort import compiled
from escort.control import _repulsion_kernels as rk
from escort.control.avoidance import Avoidance, AvoidanceOutput
from escort.control.inverse import DampedInverse
from escort.control.orientation import OrientationError
from escort.control.repulsion import DistanceField, RepulsiveField, TimeToCollisionField
from escort.control.tracking import TrackingError
from escort.robots import kr16, planar_elbow
from escort.sensing.contacts import Contacts
from escort.spatial import exp_so3

TOL = 1e-10


def fields() -> dict[str, RepulsiveField]:
    guard = DistanceField(0.002, 0.05)
    return {
        "distance": DistanceField(0.02, 0.25),
        "distance-capped": DistanceField(0.02, 0.25, max_force=40.0),
        "ttc-implicit": TimeToCollisionField(0.02, 1.0, dt=1e-3, max_force=30.0, guard=guard),
        "ttc-implicit-uncapped": TimeToCollisionField(0.05, 0.5, dt=1e-3, reach=0.3),
        "ttc-explicit": TimeToCollisionField(0.02, 1.0, guard=guard, reach=0.25),
        "ttc-explicit-capped": TimeToCollisionField(0.02, 1.0, max_force=20.0),
    }


def assert_same(fast: object, ref: object, what: str, of: float = 0.0) -> None:
    """``fast`` equals ``ref`` to TOL relative to max(1, |ref|, ``of``): ``of`` the size of
    the vector ``ref`` is a part of, whose rounding it carries."""
    if ref is None:
        assert fast is None, what
        return
    if isinstance(ref, float | int | tuple) and not isinstance(ref, np.ndarray):
        assert fast == ref, what
        return
    a, b = np.asarray(ref, dtype=float), np.asarray(fast, dtype=float)
    assert a.shape == b.shape, f"{what}: {b.shape} != {a.shape}"
    assert np.array_equal(np.isfinite(a), np.isfinite(b)), what
    finite = np.isfinite(a)
    if finite.any():
        scale = max(1.0, float(np.max(np.abs(a[finite]))), of)
        err = float(np.max(np.abs(a[finite] - b[finite])))
        assert err <= TOL * scale, f"{what}: {err:.3g} > {TOL:g} x {scale:.3g}"


def assert_outputs(fast: AvoidanceOutput, ref: AvoidanceOutput, what: str) -> None:
    """Every output; W_p and W_o (in extra_position and extra_orientation) are parts of one
    product W = J^-T tau, so they carry its rounding: relative to |W| (W_o can be 1e-6 of
    W_p near a contact, and the two paths' damped inverses differ in their last bits)."""
    W = float(np.max(np.abs(ref.W))) if np.isfinite(ref.W).all() else 0.0
    for name in AvoidanceOutput._fields:
        of = W if name in ("extra_position", "extra_orientation", "W") else 0.0
        assert_same(getattr(fast, name), getattr(ref, name), f"{what}: {name}", of)


def random_contacts(rng: np.random.Generator, kin, P: int, tool_share: float = 0.2) -> Contacts:
    K = kin.robot.n_capsules
    capsule = rng.integers(0, K, P)
    capsule[rng.random(P) < tool_share] = -1
    normal = rng.normal(size=(P, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    point = kin.capsules[np.maximum(capsule, 0), 0] + rng.normal(0.0, 0.1, (P, 3))
    distance = rng.choice([rng.uniform(-0.02, 0.3), 0.0, 1e-4, 0.26], P, p=[0.7, 0.1, 0.1, 0.1])
    distance = np.where(rng.random(P) < 0.7, rng.uniform(-0.02, 0.3, P), distance)
    d_dot = np.where(rng.random(P) < 0.8, rng.normal(0.0, 0.5, P), 0.0)
    return Contacts(distance, d_dot, normal, point, capsule, rng.integers(0, 99, P))


def twins(field: RepulsiveField, **kwargs) -> tuple[Avoidance, Avoidance]:
    fast = Avoidance(field, kd=16.0, kdo=16.0, dt=1e-3, inverse=DampedInverse(), **kwargs)
    with compiled.reference_path():
        ref = Avoidance(field, kd=16.0, kdo=16.0, dt=1e-3, inverse=DampedInverse(), **kwargs)
    assert fast._params is not None
    assert ref._params is None
    return fast, ref


@pytest.mark.parametrize("name", list(fields()))
@pytest.mark.parametrize("whole_robot", [True, False])
def test_the_kernel_computes_what_the_reference_computes(rng, name, whole_robot):
    field = fields()[name]
    robot = kr16()
    fast, ref = twins(field, whole_robot=whole_robot)
    for trial in range(60):
        q = rng.uniform(-2.0, 2.0, 6)
        if trial % 10 == 1:
            q[4] = 0.0  # the wrist singularity: the variable damping is on
        kin = robot.kinematics(q, rng.normal(0.0, 1.0, 6))
        R_d = kin.R @ exp_so3(rng.normal(0.0, 0.3, 3))
        error = TrackingError(
            rng.normal(0.0, 0.05, 3),
            rng.normal(0.0, 0.2, 3),
            OrientationError(kin.R, kin.v[3:], R_d, rng.normal(0.0, 0.3, 3)),
        )
        P = [0, 1, 2, 3, 5, 9][trial % 6]
        c = random_contacts(rng, kin, P, tool_share=0.0 if trial % 4 == 0 else 0.3)
        ddq = rng.normal(0.0, 5.0, 6)
        out_fast = fast.compute(kin, c, error, nominal=lambda ddq=ddq: ddq)
        out_ref = ref.compute(kin, c, error, nominal=lambda ddq=ddq: ddq)
        assert_outputs(out_fast, out_ref, f"{name} trial {trial} P={P}")
        # without the nominal acceleration, and without an orientation error
        plain = TrackingError(error.e, error.e_dot, None)
        assert_outputs(fast.compute(kin, c, plain), ref.compute(kin, c, plain), f"{name} {trial}")


def test_edge_cases_agree(rng):
    """Contacts on the base capsule (no joint moves them), zero normals, a contact exactly at
    zero distance and one beyond the field, at a singular wrist, with gamma on."""
    robot = kr16()
    q = np.array([0.0, -1.2, 1.0, 0.0, 0.0, 0.0])
    kin = robot.kinematics(q, np.zeros(6))
    error = TrackingError(np.full(3, 0.01), np.zeros(3), None)
    normal = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    c = Contacts(
        np.array([0.05, 0.1, 0.0, 0.3]),
        np.array([-0.1, 0.0, 0.0, -1.0]),
        normal,
        kin.capsules[[0, 1, 2, 3], 1],
        np.array([0, 1, -1, 3]),
        np.arange(4),
    )
    for name, field in fields().items():
        for whole in (True, False):
            fast, ref = twins(field, whole_robot=whole, use_gamma=True, gamma_acceleration=True)
            for k in range(4):  # gamma's history fills up
                kin_k = robot.kinematics(q + 0.01 * k, np.full(6, 0.1))
                ori = OrientationError(kin_k.R, kin_k.v[3:], kin.R, np.zeros(3))
                err = TrackingError(error.e, error.e_dot, ori)
                for sub in (c, c._replace(normal=normal[[2, 2, 2, 3]])):
                    assert_outputs(
                        fast.compute(kin_k, sub, err, nominal=lambda: np.ones(6)),
                        ref.compute(kin_k, sub, err, nominal=lambda: np.ones(6)),
                        f"{name} whole={whole} step {k}",
                    )


def test_a_planar_robot_agrees(rng):
    robot = planar_elbow()
    for field in fields().values():
        fast = Avoidance(field, whole_robot=True, kd=10, kdo=10, dt=1e-3, planar=True)
        with compiled.reference_path():
            ref = Avoidance(field, whole_robot=True, kd=10, kdo=10, dt=1e-3, planar=True)
        for _ in range(20):
            kin = robot.kinematics(rng.uniform(-2, 2, 2), rng.normal(0, 1, 2))
            c = random_contacts(rng, kin, int(rng.integers(0, 4)))
            c = c._replace(normal=c.normal * [1.0, 1.0, 0.0], point=c.point * [1.0, 1.0, 0.0])
            err = TrackingError(np.zeros(3), np.zeros(3), None)
            assert_outputs(fast.compute(kin, c, err), ref.compute(kin, c, err), "planar")


def test_a_field_the_kernels_do_not_know_takes_the_reference():
    class Doubled(DistanceField):
        def magnitude(self, d, d_dot):
            return 2.0 * super().magnitude(d, d_dot)

    assert Doubled(0.02, 0.25).kernel_params() is None
    assert Avoidance(Doubled(0.02, 0.25), whole_robot=True, kd=1, kdo=1, dt=1e-3)._params is None


@pytest.mark.parametrize("name", list(fields()))
def test_the_field_kernel_equals_the_field(rng, name):
    """field_magnitudes against RepulsiveField.__call__ on pairs near and in contact, closing
    and separating, fast and still, with and without closing accelerations."""
    field = fields()[name]
    params = field.kernel_params()
    assert params is not None
    n = 400
    d = np.concatenate(
        [rng.uniform(-0.05, 0.4, n - 8), [0.0, -0.0, 1e-300, 1e-12, 0.25, 0.3, 1e-3, 0.0]]
    )
    d_dot = np.where(rng.random(n) < 0.85, rng.normal(0.0, 1.0, n), 0.0)
    d_dot[-3:] = [-1e6, 1e6, -1e3]
    mobility = rng.choice([1.0, 0.1, 0.005, 0.0], n)
    closing = rng.normal(0.0, 20.0, n)
    for use_closing in (True, False):
        out = np.empty(n)
        rk.field_magnitudes(params, d, d_dot, mobility, closing, use_closing, out)
        expected = field(d, d_dot, mobility, closing if use_closing else None)
        assert_same(out, expected, f"{name} closing={use_closing}")
