"""Independent references for the KR16: a plain product of the DH matrices of table 3.1,
the thesis's closed forms (3.3)-(3.6), (3.9), (3.37), and the kr16_2 URDF joint table.

Nothing here uses pinocchio or escort: these are the oracles the model is tested against.
"""

from __future__ import annotations

import numpy as np

D1, A1, A2, A3, D4, D6 = 0.675, 0.260, 0.680, 0.035, 0.670, 0.158

# (offset, d, a, alpha) of table 3.1, row 0 first (no joint variable).
TABLE = [
    (np.pi / 2, 0.0, 0.0, np.pi),
    (0.0, -D1, A1, np.pi / 2),
    (0.0, 0.0, A2, 0.0),
    (np.pi / 2, 0.0, A3, -np.pi / 2),
    (0.0, -D4, 0.0, np.pi / 2),
    (0.0, 0.0, 0.0, -np.pi / 2),
    (np.pi, -D6, 0.0, np.pi),
]


def dh(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha), eq. (3.1), written out."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def frames(q: np.ndarray) -> list[np.ndarray]:
    """T_b^0, T_b^1, ..., T_b^6 by multiplying the DH matrices in order (3.2)."""
    off, d, a, alpha = TABLE[0]
    T = dh(off, d, a, alpha)
    out = [T]
    for qi, (off, d, a, alpha) in zip(q, TABLE[1:], strict=True):
        T = T @ dh(qi + off, d, a, alpha)
        out.append(T)
    return out


def fk(q: np.ndarray) -> np.ndarray:
    return frames(q)[-1]


def thesis_fk(q: np.ndarray, erratum_34: bool = True) -> np.ndarray:
    """The printed closed form (3.3)-(3.6); ``erratum_34`` fixes T_2's third element."""
    s1, s4, s5, s6 = np.sin(q[[0, 3, 4, 5]])
    c1, c4, c5, c6 = np.cos(q[[0, 3, 4, 5]])
    c2 = np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    T1 = [
        -c6 * (c5 * (c1 * s4 - s23 * c4 * s1) - c23 * s1 * s5) - s6 * (c1 * c4 + s23 * s1 * s4),
        s6 * (c4 * s1 - s23 * c1 * s4) + c6 * (c5 * (s1 * s4 + s23 * c1 * c4) + c23 * c1 * s5),
        -c6 * (s23 * s5 - c23 * c4 * c5) - c23 * s4 * s6,
    ]
    t23 = (
        c23 * s4 * c6 - s6 * (s23 * s5 - c23 * c4 * c5)
        if erratum_34
        else (s23 * s5 - c23 * c4 * c5)
    )
    T2 = [
        c6 * (c1 * c4 + s23 * s1 * s4) - s6 * (c5 * (c1 * s4 - s23 * c4 * s1) - c23 * s1 * s5),
        s6 * (c5 * (s1 * s4 + s23 * c1 * c4) + c23 * c1 * s5) - c6 * (c4 * s1 - s23 * c1 * s4),
        t23,
    ]
    T3 = [
        s5 * (c1 * s4 - s23 * c4 * s1) + c23 * c5 * s1,
        c23 * c1 * c5 - s5 * (s1 * s4 + s23 * c1 * c4),
        -s23 * c5 - c23 * c4 * s5,
    ]
    reach = A1 + D4 * c23 - A3 * s23 + A2 * c2
    T4 = [
        s1 * reach + D6 * (s5 * (c1 * s4 - s23 * c4 * s1) + c23 * c5 * s1),
        c1 * reach - D6 * (s5 * (s1 * s4 + s23 * c1 * c4) - c23 * c1 * c5),
        D1 - A3 * c23 - D4 * s23 - A2 * np.sin(q[1]) - D6 * (s23 * c5 + c23 * c4 * s5),
    ]
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = T1, T2, T3, T4
    return T


def thesis_wrist_center(q: np.ndarray) -> np.ndarray:
    """Eq. (3.9)."""
    s1, c1 = np.sin(q[0]), np.cos(q[0])
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    reach = A1 + A2 * c2 + c23 * D4 - A3 * s23
    return np.array([s1 * reach, c1 * reach, D1 - A3 * c23 - A2 * s2 - D4 * s23])


def thesis_det_j(q: np.ndarray) -> float:
    """Eq. (3.37)."""
    c2, c3, s3 = np.cos(q[1]), np.cos(q[2]), np.sin(q[2])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    return A2 * np.sin(q[4]) * (A3 * c3 + D4 * s3) * (A1 + D4 * c23 - A3 * s23 + A2 * c2)


# The kr16_2 URDF of kuka_kr16_support (kr16_2_macro.xacro): joint origin xyz, axis.
URDF_JOINTS = [
    ((0.0, 0.0, 0.675), (0.0, 0.0, -1.0)),
    ((0.26, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.68, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.67, 0.0, -0.035), (-1.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
    ((0.0, 0.0, 0.0), (-1.0, 0.0, 0.0)),
]


def _axis_angle(axis, angle) -> np.ndarray:
    k = np.asarray(axis, dtype=float)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    T = np.eye(4)
    T[:3, :3] = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    return T


def urdf_tool0(q: np.ndarray) -> np.ndarray:
    """Pose of the URDF's tool0 ($FLANGE) in its base_link, by the joint table above."""
    T = np.eye(4)
    for (xyz, axis), qi in zip(URDF_JOINTS, q, strict=True):
        step = np.eye(4)
        step[:3, 3] = xyz
        T = T @ step @ _axis_angle(axis, qi)
    tool = np.eye(4)
    tool[:3, 3] = (0.158, 0.0, 0.0)
    tool[:3, :3] = _axis_angle((0.0, 1.0, 0.0), np.pi / 2)[:3, :3]  # rpy = (0, 90 deg, 0)
    return T @ tool
