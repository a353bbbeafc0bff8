"""Kernels of the per-step robot snapshot (:meth:`escort.robots.model.Robot.evaluate`).

The fast path's arithmetic after pinocchio's own forward pass: the end-effector frame's
pose, Jacobian, twist and Jdot dq, the collision capsules from the joints' world placements,
and the capsule end points' velocities
(:meth:`escort.robots.model.Kinematics.capsule_velocities`). The same mathematics as
pinocchio's frame queries and the reference's numpy, one call instead of a dozen; sums run
in index order, so they agree with the reference to rounding.
"""

from __future__ import annotations

import numpy as np

from escort.compiled import kernel


@kernel
def snapshot(
    placements: np.ndarray,
    joints: np.ndarray,
    local: np.ndarray,
    dq: np.ndarray,
    joint_jacobians: np.ndarray,
    velocities: np.ndarray,
    accelerations: np.ndarray,
    frame_joint: int,
    frame_placement: np.ndarray,
    frame_support: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(T (4, 4), J (6, nv), v = J dq (6,), Jdot dq (6,), capsules (K, 2, 3) [m], a copy of
    the joint Jacobians (6, nv)) from pinocchio's forward pass (with ddq = 0).

    ``placements`` (njoints, 12): the joints' world placements, rotation column by column
    then translation (:func:`escort.robots.memory.se3_vector_view` of ``Data.oMi``);
    ``velocities``, ``accelerations`` (njoints, 6): the joints' spatial velocities and
    accelerations in their own frames (``Data.v``, ``Data.a``); ``joint_jacobians`` (6, nv)
    ``Data.J``. The end-effector frame sits on joint ``frame_joint`` at ``frame_placement``
    (4, 4) and moves with the joints ``frame_support`` (nv,) bool. As pinocchio computes
    them: T = oMi fMi; J's columns v_O - p x omega (world axes at the frame origin p, zero
    for the joints not supporting it), eq. (3.30); Jdot dq the frame's classical
    acceleration a + omega x v in its own frame, turned to world axes, eq. (5.8). Capsule
    end points p_world = R p + t (the reference's H[:3] @ [p; 1]).
    """
    row = placements[frame_joint]
    T = np.zeros((4, 4))
    fR, fp = frame_placement[:3, :3], frame_placement[:3, 3]
    for r in range(3):
        for c in range(3):
            T[r, c] = row[r] * fR[0, c] + row[3 + r] * fR[1, c] + row[6 + r] * fR[2, c]
        T[r, 3] = (row[r] * fp[0] + row[3 + r] * fp[1] + row[6 + r] * fp[2]) + row[9 + r]
    T[3, 3] = 1.0
    p0, p1, p2 = T[0, 3], T[1, 3], T[2, 3]
    nv = dq.shape[0]
    J = np.zeros((6, nv))
    v = np.zeros(6)
    for c in range(nv):
        if frame_support[c]:
            w0, w1, w2 = joint_jacobians[3, c], joint_jacobians[4, c], joint_jacobians[5, c]
            J[0, c] = joint_jacobians[0, c] - (p1 * w2 - p2 * w1)
            J[1, c] = joint_jacobians[1, c] - (p2 * w0 - p0 * w2)
            J[2, c] = joint_jacobians[2, c] - (p0 * w1 - p1 * w0)
            J[3, c], J[4, c], J[5, c] = w0, w1, w2
        for r in range(6):  # J dq, summed in column order
            v[r] += J[r, c] * dq[c]
    # the frame's velocity and acceleration in its own frame: fMi^-1 applied to the joint's
    local_motion = np.zeros((2, 6))
    for m in range(2):
        src = velocities[frame_joint] if m == 0 else accelerations[frame_joint]
        o0, o1, o2 = src[3], src[4], src[5]
        l0 = src[0] - (fp[1] * o2 - fp[2] * o1)
        l1 = src[1] - (fp[2] * o0 - fp[0] * o2)
        l2 = src[2] - (fp[0] * o1 - fp[1] * o0)
        for r in range(3):
            local_motion[m, r] = fR[0, r] * l0 + fR[1, r] * l1 + fR[2, r] * l2
            local_motion[m, 3 + r] = fR[0, r] * o0 + fR[1, r] * o1 + fR[2, r] * o2
    vl, vw, al, aw = (
        local_motion[0, :3],
        local_motion[0, 3:],
        local_motion[1, :3],
        local_motion[1, 3:],
    )
    c0 = al[0] + (vw[1] * vl[2] - vw[2] * vl[1])
    c1 = al[1] + (vw[2] * vl[0] - vw[0] * vl[2])
    c2 = al[2] + (vw[0] * vl[1] - vw[1] * vl[0])
    jdot_dq = np.zeros(6)
    for r in range(3):
        jdot_dq[r] = T[r, 0] * c0 + T[r, 1] * c1 + T[r, 2] * c2
        jdot_dq[3 + r] = T[r, 0] * aw[0] + T[r, 1] * aw[1] + T[r, 2] * aw[2]
    K = joints.shape[0]
    capsules = np.empty((K, 2, 3))
    for k in range(K):
        row = placements[joints[k]]
        for e in range(2):
            q0, q1, q2 = local[k, e, 0], local[k, e, 1], local[k, e, 2]
            for i in range(3):
                capsules[k, e, i] = row[i] * q0 + row[3 + i] * q1 + row[6 + i] * q2 + row[9 + i]
    return T, J, v, jdot_dq, capsules, joint_jacobians.copy()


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
