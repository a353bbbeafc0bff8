"""The avoidance law's mapping (:meth:`escort.control.avoidance.Avoidance.compute`) as one
numba kernel (the fast path).

One call does what the reference does in some fifty numpy calls: the contacts' point
Jacobians (3.32), their normal rows J_p^T n and mobilities through the damped inverse, their
closing accelerations, the field (:mod:`escort.control._repulsion_kernels`), the mapped sum
W = J^-T sum_p J_p^T F_p n_p (5.33) or the end effector's W_p = sum F n (5.19), the projector
and normal, the contact rows and demands of the contact fit, and F_o = B^-1 R^T W_o (5.34).
gamma and beta (6.47, 6.93), which keep a history of projectors, stay with the reference's
Python code. Frames: world axes throughout, as in the reference.
"""

from __future__ import annotations

import math

import numpy as np

from escort.compiled import helper, kernel
from escort.control._repulsion_kernels import field_magnitudes


@helper
def point_jacobians(
    Jj: np.ndarray,
    support: np.ndarray,
    J: np.ndarray,
    capsule: np.ndarray,
    point: np.ndarray,
) -> np.ndarray:
    """(P, 3, nq) Jacobians of the contact points (3.32): column j is v_j + omega_j x p
    (from the world joint Jacobian ``Jj`` (6, nq)) for the joints that move the point's
    capsule (``support`` (K, nq)), zero for the others; the tool point's rows J[:3] of the
    end-effector Jacobian for contacts on no capsule (capsule -1)."""
    P, nq = len(capsule), J.shape[1]
    Jp = np.empty((P, 3, nq))
    for p in range(P):
        c = capsule[p]
        if c < 0:
            for i in range(3):
                for j in range(nq):
                    Jp[p, i, j] = J[i, j]
            continue
        x, y, z = point[p, 0], point[p, 1], point[p, 2]
        for j in range(nq):
            if support[c, j]:
                w0, w1, w2 = Jj[3, j], Jj[4, j], Jj[5, j]
                Jp[p, 0, j] = Jj[0, j] + (w1 * z - w2 * y)
                Jp[p, 1, j] = Jj[1, j] + (w2 * x - w0 * z)
                Jp[p, 2, j] = Jj[2, j] + (w0 * y - w1 * x)
            else:
                Jp[p, 0, j] = 0.0
                Jp[p, 1, j] = 0.0
                Jp[p, 2, j] = 0.0
    return Jp


@helper
def _transpose_solve(Jr: np.ndarray, G: np.ndarray, tau: np.ndarray, out: np.ndarray) -> None:
    """out[:rows] = (J J^T + mu I)^-1 J tau (5.33), with ``G`` the damped Gram inverse."""
    rows, nq = Jr.shape
    u = np.zeros(rows)
    for i in range(rows):
        s = 0.0
        for j in range(nq):
            s += Jr[i, j] * tau[j]
        u[i] = s
    for i in range(rows):
        s = 0.0
        for k in range(rows):
            s += G[i, k] * u[k]
        out[i] = s


@helper
def _normal_rows(Jp: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(P, nq) J_p^T n of each contact."""
    P, nq = Jp.shape[0], Jp.shape[2]
    rows = np.empty((P, nq))
    for p in range(P):
        for j in range(nq):
            rows[p, j] = (
                Jp[p, 0, j] * normal[p, 0] + Jp[p, 1, j] * normal[p, 1] + Jp[p, 2, j] * normal[p, 2]
            )
    return rows


@helper
def _closing(
    J: np.ndarray,
    Jp: np.ndarray,
    ddq: np.ndarray,
    jdot_dq: np.ndarray,
    normal: np.ndarray,
    capsule: np.ndarray,
    whole_robot: bool,
) -> np.ndarray:
    """(P,) d_ddot of each pair under ``ddq`` without repulsion: n^T (J ddq + Jdot dq) for
    the tool point, n^T J_p ddq for points on capsules (Avoidance._closing)."""
    P, nq = len(capsule), J.shape[1]
    tool = np.empty(3)
    for i in range(3):
        s = 0.0
        for j in range(nq):
            s += J[i, j] * ddq[j]
        tool[i] = s + jdot_dq[i]
    closing = np.empty(P)
    for p in range(P):
        s = 0.0
        for i in range(3):
            if whole_robot and capsule[p] >= 0:
                a = 0.0
                for j in range(nq):
                    a += Jp[p, i, j] * ddq[j]
            else:
                a = tool[i]
            s += a * normal[p, i]
        closing[p] = s
    return closing


@helper
def _orientation_force(W: np.ndarray, Phi: np.ndarray, R: np.ndarray) -> np.ndarray:
    """F_o = B(Phi_e)^-1 R^T W_o (5.34), B^-1 written out as OrientationError does."""
    v0 = R[0, 0] * W[3] + R[1, 0] * W[4] + R[2, 0] * W[5]
    v1 = R[0, 1] * W[3] + R[1, 1] * W[4] + R[2, 1] * W[5]
    v2 = R[0, 2] * W[3] + R[1, 2] * W[4] + R[2, 2] * W[5]
    cf, sf = math.cos(Phi[0]), math.sin(Phi[0])
    ct, st = math.cos(Phi[1]), math.sin(Phi[1])
    first = (cf * v0 + sf * v1) / ct
    F_o = np.empty(3)
    F_o[0] = st * first + v2
    F_o[1] = -sf * v0 + cf * v1
    F_o[2] = first
    return F_o


@helper
def _push(
    J: np.ndarray,
    Jp: np.ndarray,
    normal_rows: np.ndarray,
    normal: np.ndarray,
    F: np.ndarray,
    mobility: np.ndarray,
    whole_robot: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(W (6,), joint force (nq,), contact rows, demands) of the pushing contacts (F > 0):
    the whole robot's joint force sum_p J_p^T F_p n_p (W is the caller's, 5.33), or the end
    effector's W_p = sum F n (5.19) with joint force J_v^T W_p."""
    P, nq = len(F), J.shape[1]
    n_push = 0
    for p in range(P):
        n_push += F[p] > 0.0
    rows = np.empty((n_push, nq))
    demand = np.empty(n_push)
    W = np.zeros(6)
    joint_force = np.zeros(nq)
    k = 0
    for p in range(P):
        if not F[p] > 0.0:
            continue
        if whole_robot:
            for i in range(3):
                f = F[p] * normal[p, i]
                for j in range(nq):
                    joint_force[j] += Jp[p, i, j] * f
            for j in range(nq):
                rows[k, j] = normal_rows[p, j]
        else:
            for i in range(3):
                W[i] += F[p] * normal[p, i]
            for j in range(nq):
                rows[k, j] = (
                    normal[p, 0] * J[0, j] + normal[p, 1] * J[1, j] + normal[p, 2] * J[2, j]
                )
        demand[k] = F[p] * mobility[p]
        k += 1
    if not whole_robot and W[0] * W[0] + W[1] * W[1] + W[2] * W[2] > 0.0:  # J_v^T W_p
        for j in range(nq):
            joint_force[j] = J[0, j] * W[0] + J[1, j] * W[1] + J[2, j] * W[2]
    return W, joint_force, rows, demand


@helper
def _normal_and_projector(
    W: np.ndarray, normal: np.ndarray, whole_robot: bool
) -> tuple[np.ndarray, np.ndarray]:
    """n = W_p / |W_p| (zero for W_p = 0) and the projector: I - n n^T for the whole robot
    (6.89), the free-space projector of the one contact normal for the end effector (6.11;
    I without contacts, left to the caller for several)."""
    n = np.zeros(3)
    norm = math.sqrt(W[0] * W[0] + W[1] * W[1] + W[2] * W[2])
    if norm > 0.0:
        for i in range(3):
            n[i] = W[i] / norm
    projector = np.zeros((3, 3))
    for i in range(3):
        projector[i, i] = 1.0
    u = n
    nn = 1.0
    if not whole_robot:
        if len(normal) != 1:
            return n, projector
        u = normal[0]
        nn = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
        if not nn > 1e-9:
            return n, projector
    for i in range(3):
        for j in range(3):
            projector[i, j] -= u[i] * u[j] / nn
    return n, projector


@kernel
def finish(
    W: np.ndarray,
    normal: np.ndarray,
    whole_robot: bool,
    orientation: bool,
    Phi: np.ndarray,
    R: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(W_p, n, projector, F_o) from the mapped repulsion W (6,): the terms after (5.33)."""
    n, projector = _normal_and_projector(W, normal, whole_robot)
    F_o = _orientation_force(W, Phi, R) if orientation else np.zeros(3)
    W_p = np.empty(3)
    for i in range(3):
        W_p[i] = W[i]
    return W_p, n, projector, F_o


@kernel
def avoidance_terms(
    Jj: np.ndarray,
    support: np.ndarray,
    J: np.ndarray,
    Jr: np.ndarray,
    G: np.ndarray,
    distance: np.ndarray,
    d_dot: np.ndarray,
    normal: np.ndarray,
    point: np.ndarray,
    capsule: np.ndarray,
    fp: np.ndarray,
    ddq: np.ndarray,
    jdot_dq: np.ndarray,
    use_closing: bool,
    whole_robot: bool,
    orientation: bool,
    Phi: np.ndarray,
    R: np.ndarray,
) -> tuple[
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
    np.ndarray,
]:
    """The avoidance terms of one step (Avoidance.compute without gamma and beta).

    ``Jj`` (6, nq) the world joint Jacobian, ``support`` (K, nq) the joints moving each
    capsule, ``J`` (6, nq) the end-effector Jacobian, ``Jr`` (rows, nq) and ``G`` (rows,
    rows) the damped inverse's J and (J J^T + mu I)^-1 (whole robot with contacts only);
    the contacts' ``distance``, ``d_dot``, ``normal``, ``point``, ``capsule``; ``fp`` the
    field's parameters; ``ddq`` (nq,) the follower law's nominal acceleration and ``jdot_dq``
    (6,) for the closing accelerations (``use_closing``); ``orientation``: map W_o to F_o
    with the orientation error's ``Phi`` (3,) and the tool's ``R`` (3, 3).

    Returns (W (6,), joint force (nq,), F (P,), contact rows (K, nq), contact demands (K,))
    and :func:`finish`'s (W_p, n, projector, F_o). For the whole robot with pushing contacts
    W is left to the caller, W[:rows] = J^-T joint force through the damped inverse's own
    (numpy) product, then :func:`finish`: its six components come out of one product whose
    rounding is relative to the largest, and W_o is far smaller than W_p near contact, so
    only the same product reproduces W_o to 1e-10 of itself. For the end effector with two
    or more contacts the projector is left to the caller too (the reference's SVD).
    """
    P, nq = len(distance), J.shape[1]
    mobility = np.empty(P)
    for p in range(P):
        mobility[p] = 1.0
    Jp = np.empty((0, 3, nq))
    normal_rows = np.empty((0, nq))
    if whole_robot:
        Jp = point_jacobians(Jj, support, J, capsule, point)
        normal_rows = _normal_rows(Jp, normal)
        v = np.empty(Jr.shape[0])
        for p in range(P):
            _transpose_solve(Jr, G, normal_rows[p], v)
            m = 0.0
            for i in range(len(v)):
                m += v[i] * v[i]
            mobility[p] = m
    closing = np.zeros(P)
    if use_closing and P:
        closing = _closing(J, Jp, ddq, jdot_dq, normal, capsule, whole_robot)
    F = np.empty(P)
    field_magnitudes(fp, distance, d_dot, mobility, closing, use_closing, F)
    W, joint_force, rows, demand = _push(J, Jp, normal_rows, normal, F, mobility, whole_robot)
    W_p, n, projector, F_o = finish(W, normal, whole_robot, orientation, Phi, R)
    return W, joint_force, F, rows, demand, W_p, n, projector, F_o
