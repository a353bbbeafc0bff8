"""The singularity-robust inverse of the end-effector Jacobian, shared by the follower law
and the avoidance law of one step.

Chapter 7 replaces J^-1 by the damped least-squares inverse

    J^# = J^T (J J^T + mu I)^-1,        mu = k^2 + lambda^2(sigma),

with k the constant damping factor ("damping constant 1e-3": escort reads it as k, so
k^2 = 1e-6, docs/errata.md). A constant k bounds the gain sigma / (sigma^2 + k^2) of the
direction whose singular value sigma vanishes only by 1 / (2 k) = 500: near the KR16's wrist
singularity (sigma_min = 0.46 |sin q5|) a tracking error along that direction asks for
hundreds of rad/s^2 per m/s^2, and the run diverges. So escort adds, by default, the
variable damping of Nakamura and Hanafusa (1986) in the form of Chiaverini (1997):

    lambda^2 = lambda_max^2 (1 - (sigma_min / epsilon)^2)   if sigma_min < epsilon, else 0,

which leaves J^# exactly the constant-damping inverse wherever sigma_min >= epsilon
(``region``) and bounds the gain by 1 / (2 lambda) near a singularity (``extra`` is
lambda_max). The same inverse maps the avoidance's joint forces to the end effector,
J^-T tau = (J J^T + mu I)^-1 J tau (5.33), so the law and the avoidance agree on what is
reachable.

What the damped inverse gives up is the motion along the lost direction: J^# J differs from
the identity there. :meth:`DampedFactor.null_space` is I - J^# J applied to a vector; the
follower law uses it for the joint-space damping and posture terms that keep the self-motion
of a redundant robot, and the lost direction of a singular one, from drifting.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from escort import compiled
from escort.control import _inverse_kernels
from escort.errors import ControlError
from escort.robots.model import Kinematics

__all__ = ["EXTRA", "REGION", "DampedFactor", "DampedInverse", "singular_damping"]

#: Default epsilon: sigma_min below which the damping grows (about q5 = 6 deg on the KR16).
REGION = 0.05
#: Default lambda_max: the extra damping factor at sigma_min = 0 (gain <= 1 / (2 lambda)).
EXTRA = 0.05


def singular_damping(sigma2_min: float, region: float, extra: float) -> float:
    """lambda^2 of the variable damping for the smallest eigenvalue ``sigma2_min`` of J J^T
    (sigma_min squared): extra^2 (1 - sigma_min^2 / region^2) inside ``region``, else 0."""
    if region <= 0.0 or extra <= 0.0 or sigma2_min >= region * region:
        return 0.0
    return extra * extra * (1.0 - max(sigma2_min, 0.0) / (region * region))


class DampedFactor(NamedTuple):
    """The damped inverse of one evaluated Jacobian ``J`` (rows, nq).

    ``gram_inverse`` is (J J^T + mu I)^-1 (rows, rows); ``mu`` = k^2 + lambda^2; ``extra2``
    = lambda^2, zero away from singular configurations.
    """

    J: np.ndarray
    gram_inverse: np.ndarray
    mu: float
    extra2: float

    def solve(self, b: np.ndarray) -> np.ndarray:
        """J^# b: joint accelerations (nq,) or (nq, k) for task accelerations (rows,) or
        (rows, k)."""
        return self.J.T @ (self.gram_inverse @ b)

    def transpose_solve(self, tau: np.ndarray) -> np.ndarray:
        """J^-T tau = (J J^T + mu I)^-1 J tau: the end-effector wrench (rows,) or (rows, k)
        equivalent to joint forces ``tau`` (5.33)."""
        return self.gram_inverse @ (self.J @ tau)

    def null_space(self, v: np.ndarray) -> np.ndarray:
        """(I - J^# J) v (nq,): the part of a joint vector the task does not see. For a
        square J away from singularities it is mu (J^T J + mu I)^-1 v, about 1e-6 |v|."""
        return v - self.solve(self.J @ v)


class DampedInverse:
    """J^# for the end-effector Jacobian rows of each evaluated state (module docstring).

    ``damping`` k [-], ``region`` epsilon [-], ``extra`` lambda_max [-]; ``rows`` 6, or 2
    for the position rows of a planar robot. :meth:`factor` is computed once per evaluated
    state and shared by everyone who holds this object (the follower and avoidance laws of
    one run): the last state's factor is kept. Built on the compiled fast path
    (:mod:`escort.compiled`), :meth:`of` runs :mod:`escort.control._inverse_kernels`.
    """

    def __init__(
        self,
        damping: float = 1e-3,
        region: float = REGION,
        extra: float = EXTRA,
        *,
        rows: int = 6,
    ) -> None:
        for name, value in (("damping", damping), ("singular_region", region)):
            if not np.isfinite(value) or value < 0:
                raise ControlError(f"{name} must be >= 0 and finite, got {value}")
        if not np.isfinite(extra) or extra < 0:
            raise ControlError(f"singular_damping must be >= 0 and finite, got {extra}")
        self.damping, self.region, self.extra = float(damping), float(region), float(extra)
        self.rows = int(rows)
        self._identity = np.eye(self.rows)
        self._kin: Kinematics | None = None
        self._factor: DampedFactor | None = None
        self._fast = compiled.active()

    @property
    def variable(self) -> bool:
        """Whether the damping grows near singularities."""
        return self.region > 0.0 and self.extra > 0.0

    def factor(self, kin: Kinematics) -> DampedFactor:
        """The damped inverse of ``kin``'s Jacobian (its first ``rows`` rows)."""
        if kin is self._kin and self._factor is not None:
            return self._factor
        factor = self.of(kin.J[: self.rows])
        self._kin, self._factor = kin, factor
        return factor

    def of(self, J: np.ndarray) -> DampedFactor:
        """The damped inverse of a Jacobian ``J`` (rows, nq) (not cached)."""
        if self._fast:
            fast = self._of_fast(J)
            if fast is not None:
                return fast
        gram = J @ J.T
        extra2 = 0.0
        if self.variable:
            extra2 = singular_damping(float(np.linalg.eigvalsh(gram)[0]), self.region, self.extra)
        mu = self.damping * self.damping + extra2
        return DampedFactor(J, np.linalg.inv(gram + mu * self._identity), mu, extra2)

    def _of_fast(self, J: np.ndarray) -> DampedFactor | None:
        """:meth:`of` by the compiled kernel (:mod:`escort.control._inverse_kernels`); None
        where J J^T + mu I has no Cholesky factor (no damping and J singular to rounding:
        the reference's ``inv`` decides, and raises where it does)."""
        region, extra = (self.region, self.extra) if self.variable else (0.0, 0.0)
        rows = len(J)
        gram, L, X = np.empty((rows, rows)), np.empty((rows, rows)), np.empty((rows, rows))
        kernel, args = _inverse_kernels.damped_factor, (self.damping, region, extra)
        mu, extra2, status = kernel(J, *args, np.nan, gram, L, X)
        if status == _inverse_kernels.NEEDS_EIGENVALUE:  # inside the damping's region
            sigma2_min = float(np.linalg.eigvalsh(gram)[0])
            mu, extra2, status = kernel(J, *args, sigma2_min, gram, L, X)
        return DampedFactor(J, X, mu, extra2) if status == _inverse_kernels.DONE else None
