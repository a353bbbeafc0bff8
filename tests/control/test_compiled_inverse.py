"""The damped inverse's compiled fast path against its reference (escort.compiled, issue 13).

:class:`~escort.control.inverse.DampedInverse` built on both paths, fed the same Jacobians
with singular values from zero up (inside and outside the variable damping's region, on
its edge), for the 6-row and the planar 2-row task: J J^T + mu I's inverse, mu and
lambda^2 agree to 1e-10 relative to max(1, |x|).
"""

from __future__ import annotations

import numpy as np
import pytest
from compiled_helpers import agree

from escort import compiled
from escort.control.inverse import DampedInverse
from escort.robots import kr16

pytestmark = pytest.mark.skipif(not compiled.active(), reason="ESCORT_COMPILED=0")


def with_singular_values(rng: np.random.Generator, J: np.ndarray) -> np.ndarray:
    """J with its smallest singular values moved to anywhere in [0, 1] (log-uniform)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    k = rng.integers(0, 3)
    for i in range(len(s) - k, len(s)):
        s[i] = 0.0 if rng.random() < 0.15 else 10.0 ** rng.uniform(-9, 0)
    return U @ np.diag(s) @ Vt


@pytest.mark.parametrize(
    ("damping", "region", "extra"), [(1e-3, 0.05, 0.05), (1e-3, 0.1, 0.2), (0.02, 0.0, 0.05)]
)
@pytest.mark.parametrize("shape", [(6, 6), (6, 7), (2, 2), (2, 3)])
def test_the_damped_inverse_agrees(shape, damping, region, extra):
    rng = np.random.default_rng(hash((shape, damping, region)) % 2**32)
    fast = DampedInverse(damping, region, extra, rows=shape[0])
    with compiled.reference_path():
        reference = DampedInverse(damping, region, extra, rows=shape[0])
    assert fast._fast
    assert not reference._fast
    damped = 0
    for _ in range(300):
        J = with_singular_values(rng, rng.normal(scale=rng.uniform(0.1, 2.0), size=shape))
        a, b = fast.of(J), reference.of(J)
        assert a.J is J
        agree(a.gram_inverse, b.gram_inverse, "gram_inverse")
        agree(a.mu, b.mu, "mu")
        agree(a.extra2, b.extra2, "extra2")
        assert (a.extra2 == 0.0) == (b.extra2 == 0.0) or abs(b.extra2) < 1e-15
        damped += b.extra2 > 0.0
        v = rng.normal(size=shape[1])
        agree(a.null_space(v), b.null_space(v), "null_space")
    assert region == 0.0 or damped > 30


def test_the_damped_inverse_agrees_across_the_damping_region():
    """sigma_min swept through epsilon: lambda^2 is continuous there, and both paths
    decide alike (the fast one by a Cholesky factor, the reference by eigvalsh)."""
    rng = np.random.default_rng(5)
    fast = DampedInverse()
    with compiled.reference_path():
        reference = DampedInverse()
    U, _, Vt = np.linalg.svd(rng.normal(size=(6, 7)), full_matrices=False)
    for sigma_min in np.concatenate(
        [np.linspace(0.0, 0.1, 201), 0.05 * (1 + 1e-15 * np.arange(-5, 6))]
    ):
        s = np.array([1.3, 1.0, 0.8, 0.5, 0.3, sigma_min])
        J = U @ np.diag(s) @ Vt
        a, b = fast.of(J), reference.of(J)
        agree(a.gram_inverse, b.gram_inverse, "gram_inverse")
        agree(a.extra2, b.extra2, "extra2")


def test_a_singular_gram_matrix_raises_on_both_paths():
    """No damping at all and a rank-deficient J: numpy's inv raises, so does the kernel."""
    J = np.zeros((6, 6))
    J[:5, :5] = np.eye(5)
    fast = DampedInverse(0.0, 0.0)
    with compiled.reference_path():
        reference = DampedInverse(0.0, 0.0)
    for inverse in (fast, reference):
        with pytest.raises(np.linalg.LinAlgError):
            inverse.of(J)


def test_the_factor_is_cached_per_state_on_the_fast_path():
    robot = kr16()
    kin = robot.kinematics(np.array([0.2, -0.9, 1.1, 0.3, 0.9, 0.1]), np.zeros(6))
    inverse = DampedInverse()
    assert inverse.factor(kin) is inverse.factor(kin)
