"""Projections onto obstacle tangent spaces and the feed-forward gamma (6.2, 6.4, 6.8-6.10).

With the contact normal n (unit, pointing out of the obstacle), the projected error is
e_perp = S(n) e (6.11), S(n) = I - n n^T (1.3)-(1.5). With several contacts the free
directions are the intersection of the tangent planes (6.10); escort uses the orthogonal
projector onto the complement of span{n_1, ..., n_m},

    P = I - N (N^T N)^+ N^T,

which equals S(n_w) S(n_f) of (6.94) when the normals are orthogonal (a corner of a room)
and stays a symmetric projector when they are not. P = I away from obstacles.

gamma (6.47)/(6.54) makes the tangential coordinates e_m = E^T e of the error follow the
linear system e_m'' = -kp e_m - kd e_m' although the tangent space turns. Written with a
tangent basis E carried along by minimal rotation (E' has no component in the tangent
space, P E' = 0), E' = P' E and E'' = (P'' + P'^2) E, so (6.46) becomes basis-free:

    gamma = -P [ (P'' + P' P') e + P' (2 e' + kd e) ],

which for one normal expands to (:func:`gamma_single`)

    gamma = (2 n^T e' + kd n^T e) n'  +  [(n^T e) S(n) n'' + (n'^T e) n'].

The bracket, (P'' + P'^2) e, is the part that needs the normal's second derivative, hence
the robot's current acceleration (the algebraic loop of 6.4.1); it is optional.
"""

from __future__ import annotations

import numpy as np


def S(n: np.ndarray) -> np.ndarray:
    """S(n) = I - n n^T for unit n (1.5); the zero matrix's complement I for n = 0."""
    n = np.asarray(n, dtype=float)
    return np.eye(len(n)) - np.outer(n, n)


def free_space_projector(normals: np.ndarray, dim: int = 3, tol: float = 1e-9) -> np.ndarray:
    """P (dim, dim): projector onto the intersection of the tangent planes of ``normals`` (m, dim).

    Parallel normals count once (two walls facing each other remove one direction, 6.10);
    three independent ones leave P = 0 (a corner: the projected space is {0}).
    """
    normals = np.asarray(normals, dtype=float).reshape(-1, dim)
    if len(normals) == 0:
        return np.eye(dim)
    if len(normals) == 1:  # the common case, without an SVD
        n = normals[0]
        nn = float(n @ n)
        return np.eye(dim) - np.outer(n, n) / nn if nn > tol else np.eye(dim)
    # orthonormal basis of span{n_i} from the SVD; singular values below tol are dropped
    _, sigma, vt = np.linalg.svd(normals, full_matrices=False)
    basis = vt[sigma > tol * max(1.0, sigma.max())]
    return np.eye(dim) - basis.T @ basis


def gamma(
    P: np.ndarray,
    P_dot: np.ndarray,
    P_ddot: np.ndarray | None,
    e: np.ndarray,
    e_dot: np.ndarray,
    kd: float,
) -> np.ndarray:
    """The feed-forward gamma (6.47) from the free-space projector and its rates.

    gamma = -P [ (P'' + P' P') e + P' (2 e' + kd e) ]; with ``P_ddot=None`` the
    acceleration term (P'' + P'^2) e is left out (as the thesis does in 7.3 and 7.5).
    gamma is tangent (P gamma = gamma) and zero when P is constant (planar obstacles).
    """
    inner = P_dot @ (2.0 * e_dot + kd * e)
    if P_ddot is not None:
        inner = inner + (P_ddot + P_dot @ P_dot) @ e
    return -P @ inner


def gamma_single(
    n: np.ndarray,
    n_dot: np.ndarray,
    n_ddot: np.ndarray | None,
    e: np.ndarray,
    e_dot: np.ndarray,
    kd: float,
) -> np.ndarray:
    """:func:`gamma` for one unit normal n(t), written out.

    gamma = (2 n^T e' + kd n^T e) n' + [(n^T e) S(n) n'' + (n'^T e) n'], the bracket only
    with ``n_ddot`` given.
    """
    out = (2.0 * (n @ e_dot) + kd * (n @ e)) * n_dot
    if n_ddot is not None:
        out = out + (n @ e) * (S(n) @ n_ddot) + (n_dot @ e) * n_dot
    return out


class ProjectorHistory:
    """Backward differences of a projector over control steps, for P' and P''.

    ``update(P, key)`` stores P for this step and returns (P', P'') from the last three
    steps (second-order one-sided differences), or zeros until three samples with the same
    ``key`` (the set of active contacts) are available: when contacts appear or vanish P
    jumps, and differentiating the jump would inject an impulse. Only already measured
    states enter, so no current acceleration is used (no algebraic loop, 6.4.1); the cost is
    a lag of one step in P''.
    """

    def __init__(self, dt: float, dim: int = 3) -> None:
        self.dt = float(dt)
        self.dim = dim
        self.history: list[np.ndarray] = []
        self.key: object = None

    def update(self, P: np.ndarray, key: object = None) -> tuple[np.ndarray, np.ndarray]:
        if key != self.key:
            self.history = []
            self.key = key
        self.history.append(P)
        if len(self.history) > 3:
            self.history.pop(0)
        if len(self.history) < 3:
            z = np.zeros((self.dim, self.dim))
            return z, z
        P2, P1, P0 = self.history
        h = self.dt
        return (3.0 * P0 - 4.0 * P1 + P2) / (2.0 * h), (P0 - 2.0 * P1 + P2) / (h * h)
