"""Kernels of the per-step robot snapshot (:meth:`escort.robots.model.Robot.evaluate`).

The fast path's arithmetic after pinocchio's own calls: placing the collision capsules from
the joints' world placements, the end-effector twist J dq, and the capsule end points'
velocities (:meth:`escort.robots.model.Kinematics.capsule_velocities`). The same
mathematics as the reference's numpy (one call each instead of a dozen numpy calls); the
sums run in index order, so they agree with the reference's BLAS products to rounding.
"""

from __future__ import annotations

import numpy as np

from escort.compiled import kernel


@kernel
def snapshot(
    placements: np.ndarray,
    joints: np.ndarray,
    local: np.ndarray,
    J: np.ndarray,
    dq: np.ndarray,
    joint_jacobians: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(capsules (K, 2, 3) [m], v = J dq (6,), a copy of the joint Jacobians (6, nv)).

    ``placements`` (njoints, 12): the joints' world placements, rotation column by column
    then translation (:func:`escort.robots.memory.se3_vector_view` of ``Data.oMi``);
    ``joints`` (K,) the joint carrying each capsule; ``local`` (K, 2, 3) its segment's end
    points in that joint's frame [m]: p_world = R p + t (the reference's H[:3] @ [p; 1]).
    """
    K = joints.shape[0]
    capsules = np.empty((K, 2, 3))
    for k in range(K):
        row = placements[joints[k]]
        for e in range(2):
            p0, p1, p2 = local[k, e, 0], local[k, e, 1], local[k, e, 2]
            for i in range(3):
                capsules[k, e, i] = row[i] * p0 + row[3 + i] * p1 + row[6 + i] * p2 + row[9 + i]
    rows, n = J.shape
    v = np.zeros(rows)
    for r in range(rows):
        acc = 0.0
        for c in range(n):
            acc += J[r, c] * dq[c]
        v[r] = acc
    copy = np.empty(joint_jacobians.shape)
    for r in range(joint_jacobians.shape[0]):
        for c in range(joint_jacobians.shape[1]):
            copy[r, c] = joint_jacobians[r, c]
    return capsules, v, copy


@kernel
def capsule_velocities(
    joint_jacobians: np.ndarray, dq: np.ndarray, support: np.ndarray, capsules: np.ndarray
) -> np.ndarray:
    """World velocities (K, 2, 3) [m/s] of the capsule end points ``capsules`` (K, 2, 3).

    The twist of capsule k, [v_O; omega] at the world origin, is the sum of the joint
    Jacobian's (6, nv) columns times dq over the joints supporting it (``support`` (K, nv)
    bool); an end point p moves at v_O + omega x p.
    """
    K, n = support.shape
    out = np.empty((K, 2, 3))
    twist = np.zeros(6)
    for k in range(K):
        twist[:] = 0.0
        for c in range(n):
            if support[k, c]:
                for r in range(6):
                    twist[r] += joint_jacobians[r, c] * dq[c]
        w0, w1, w2 = twist[3], twist[4], twist[5]
        for e in range(2):
            p0, p1, p2 = capsules[k, e, 0], capsules[k, e, 1], capsules[k, e, 2]
            out[k, e, 0] = twist[0] + (w1 * p2 - w2 * p1)
            out[k, e, 1] = twist[1] + (w2 * p0 - w0 * p2)
            out[k, e, 2] = twist[2] + (w0 * p1 - w1 * p0)
    return out
