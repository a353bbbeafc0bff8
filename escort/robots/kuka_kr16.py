"""The thesis's KUKA KR16: DH table 3.1, assumed inertias, URDF limits, analytic IK (3.2).

Dimensions (m) are the kr16_2 joint origins of ROS-Industrial's ``kuka_kr16_support``
(``kr16_2_macro.xacro``) and its OPW parameter file: d1 = 0.675, a1 = 0.260, a2 = 0.680,
a3 = 0.035, d4 = 0.670, d6 = 0.158 (to the flange). With these, the thesis's joint angles
equal the URDF's (same signs and zeros; checked in ``tests/robot/test_kr16.py``), so the
URDF's joint limits apply unchanged. The thesis's base frame b is the URDF ``base_link``
turned by +90 degrees about z (the arm points along +y_b at q = 0), and its flange frame
(table 3.1, row 6) is the URDF ``tool0`` turned by 180 degrees about the tool axis.

Inertial parameters are assumed (KUKA does not publish them): the link masses of the ARTE
toolbox's KR16_2 split, each link a uniform solid matching its collision capsule, centered
on the link line (3.3.1). See docs/robots.md.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from escort.robots.dh import DHRow, JointLimits, build_dh_model
from escort.robots.ik import Branch, IKSolution
from escort.robots.model import CapsuleSpec, Robot

# Dimensions [m] (kuka_kr16_support, kr16_2).
D1, A1, A2, A3, D4, D6 = 0.675, 0.260, 0.680, 0.035, 0.670, 0.158

#: Table 3.1 exactly as printed: (offset, d, a, alpha); row 0 is the fixed base rotation.
DH_TABLE = (
    DHRow(np.pi / 2, 0.0, 0.0, np.pi, joint=False),
    DHRow(0.0, -D1, A1, np.pi / 2),
    DHRow(0.0, 0.0, A2, 0.0),
    DHRow(np.pi / 2, 0.0, A3, -np.pi / 2),
    DHRow(0.0, -D4, 0.0, np.pi / 2),
    DHRow(0.0, 0.0, 0.0, -np.pi / 2),
    DHRow(np.pi, -D6, 0.0, np.pi),
)

JOINT_NAMES = ("A1", "A2", "A3", "A4", "A5", "A6")
_deg = np.deg2rad
#: Joint limits of the kr16_2 URDF [rad] and rated speeds [rad/s].
LOWER = _deg([-185.0, -155.0, -130.0, -350.0, -130.0, -350.0])
UPPER = _deg([185.0, 35.0, 154.0, 350.0, 130.0, 350.0])
VELOCITY = _deg([156.0, 156.0, 156.0, 330.0, 330.0, 615.0])

#: Time [s] to reach the rated joint speed from rest, in the torque estimate below.
ACCELERATION_TIME = 0.3
#: Least torque [N m] of the wrist joints A4-A6: the rated 16 kg payload's static moment at
#: 0.1 m, 15.7 N m, with a quarter of margin.
WRIST_TORQUE_FLOOR = 20.0
#: Joint torque limits [N m]: an estimate, since KUKA publishes none. Hold the arm anywhere
#: within the limits and reach the rated speed from rest in ACCELERATION_TIME:
#: max_q |G_i(q)| + max_q M_ii(q) VELOCITY_i / ACCELERATION_TIME, at least WRIST_TORQUE_FLOOR
#: at the wrist (:func:`torque_estimate`; docs/robots.md), rounded to 1 N m.
EFFORT = (1745.0, 2231.0, 546.0, 20.0, 20.0, 20.0)

#: Link masses [kg] (ARTE toolbox KR16_2 split, 235 kg in all).
MASSES = (94.0, 47.0, 35.25, 23.5, 23.5, 11.75)

#: KUKA's home position (A2 = -90 deg, A3 = +90 deg): upper arm up, forearm level.
#: Note q5 = 0 there, a wrist singularity (det J = 0, eq. 3.37).
HOME = _deg([0.0, -90.0, 90.0, 0.0, 0.0, 0.0])

# Collision capsules, given in the world frame at q = 0 (the pose of figure 3.2: the arm
# stretched along +y_b). At q = 0 the joint origins are o1 = (0, a1, d1) (A2),
# o2 = (0, a1 + a2, d1) (A3), o4 = (0, a1 + a2 + d4, d1 - a3) (wrist center), flange at
# o4 + (0, d6, 0). Radii are estimates from the KR16 outline drawing (docs/robots.md).
_Y2, _Y4, _Z4 = A1 + A2, A1 + A2 + D4, D1 - A3
CAPSULES_AT_ZERO = (
    # name, carrying joint (1-based), p0, p1, radius
    ("column", 1, (0.0, 0.0, 0.30), (0.0, 0.0, D1), 0.22),
    ("upper_arm", 2, (0.0, A1, D1), (0.0, _Y2, D1), 0.13),
    ("forearm", 3, (0.0, _Y2 - 0.12, _Z4), (0.0, _Y4 - 0.13, _Z4), 0.11),
    ("wrist", 5, (-0.07, _Y4, _Z4), (0.07, _Y4, _Z4), 0.085),
    ("flange", 6, (0.0, _Y4, _Z4), (0.0, _Y4 + D6, _Z4), 0.06),
)
#: The eight branches of the analytic IK (3.2.1, 3.2.2): arm x elbow x wrist.
BRANCHES = tuple(
    Branch(arm, elbow, wrist)
    for arm in ("right", "left")
    for elbow in ("up", "down")
    for wrist in ("noflip", "flip")
)
#: Non-adjacent capsule pairs that can touch (self collision, section 6.11).
SELF_COLLISION_PAIRS = ((0, 2), (0, 3), (0, 4), (1, 3), (1, 4))


def _solid_capsule(mass: float, p0: np.ndarray, p1: np.ndarray, radius: float) -> pin.Inertia:
    """Spatial inertia (world axes, about the world origin) of a uniform solid capsule."""
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    local = pin.Inertia.FromCapsule(mass, radius, length)  # axis z, centered at the origin
    z = axis / length
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return pin.SE3(R, 0.5 * (p0 + p1)).act(local)


def _link_solids() -> list[tuple[float, np.ndarray, np.ndarray, float]]:
    """(mass, p0, p1, radius) of the solid standing for each link, world frame at q = 0.

    Links 1, 2, 5 and 6 are their capsules. The forearm capsule spans links 3 and 4 (A4
    turns the front part about the forearm axis): link 3 is its rear half, link 4 its
    front half.
    """
    caps = {name: (np.array(p0), np.array(p1), r) for name, _, p0, p1, r in CAPSULES_AT_ZERO}
    f0, f1, fr = caps["forearm"]
    mid = 0.5 * (f0 + f1)
    return [
        (MASSES[0], *caps["column"]),
        (MASSES[1], *caps["upper_arm"]),
        (MASSES[2], f0, mid, fr),
        (MASSES[3], mid, f1, fr),
        (MASSES[4], *caps["wrist"]),
        (MASSES[5], *caps["flange"]),
    ]


def build_model() -> pin.Model:
    """The KR16 as a pinocchio model with its base frame b at the world origin."""
    limits = JointLimits(LOWER, UPPER, VELOCITY, np.array(EFFORT))
    model = build_dh_model(DH_TABLE, limits, joint_names=JOINT_NAMES, ee_frame="flange")
    model.name = "kr16"
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(6))
    for j, (mass, p0, p1, radius) in enumerate(_link_solids(), start=1):
        inertia_world = _solid_capsule(mass, p0, p1, radius)
        model.appendBodyToJoint(j, data.oMi[j].actInv(inertia_world), pin.SE3.Identity())
    return model


def torque_estimate(robot: Robot, samples: int = 2000, seed: int = 0) -> np.ndarray:
    """The torque estimate of :data:`EFFORT` [N m] for ``robot``: maxima over ``samples``
    random configurations within its limits (joint ranges wider than a turn taken as one
    turn) of the gravity torque and the inertia's diagonal (``seed`` fixes the draw)."""
    rng = np.random.default_rng(seed)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    gravity, inertia = np.zeros(robot.nq), np.zeros(robot.nq)
    for q in rng.uniform(lo, hi, size=(samples, robot.nq)):
        gravity = np.maximum(gravity, np.abs(robot.gravity(q)))
        inertia = np.maximum(inertia, np.diag(robot.mass_matrix(q)))
    tau = gravity + inertia * robot.velocity_limit / ACCELERATION_TIME
    tau[3:] = np.maximum(tau[3:], WRIST_TORQUE_FLOOR)
    return tau


def _capsule_specs(model: pin.Model) -> list[CapsuleSpec]:
    data = model.createData()
    pin.forwardKinematics(model, data, np.zeros(6))
    specs = []
    for name, joint, p0, p1, radius in CAPSULES_AT_ZERO:
        oMi = data.oMi[joint]
        specs.append(
            CapsuleSpec(
                name,
                joint,
                oMi.actInv(np.array(p0, dtype=float)),
                oMi.actInv(np.array(p1, dtype=float)),
                radius,
            )
        )
    return specs


def kr16(base: np.ndarray | pin.SE3 | None = None) -> Robot:
    """The thesis's KUKA KR16 (table 3.1) with its base frame b at ``base`` in the world.

    ``base=None`` puts b at the world origin, so ``fk(q)`` is T_b^6 of eq. (3.2); a base
    that is not a finite homogeneous matrix with a proper rotation raises ModelError.
    """
    model = build_model()
    return Robot(
        "kr16",
        model,
        "flange",
        _capsule_specs(model),
        base=base,
        ik=analytic_ik,
        branches=BRANCHES,
        home=HOME,
        self_collision_pairs=SELF_COLLISION_PAIRS,
        description="KUKA KR16 (thesis table 3.1; kr16_2 dimensions)",
    )


# ---- analytic inverse kinematics (section 3.2) --------------------------------------------

_PHI = np.arctan2(A3, D4)  # angle of the forearm's elbow offset (q3' = q3 + atan(a3/d4), 3.16)
_DELTA = np.hypot(A3, D4)  # elbow-to-wrist-center distance
_WRIST_SINGULAR = 1e-10  # |sin q5| below this is the wrist singularity q5 = 0 (3.27)
_AXIS_SINGULAR = 1e-10  # wrist center this close [m] to the A1 axis is the shoulder singularity


def _arm_rotation(q1: float, q2: float, q3: float) -> np.ndarray:
    """R_b^3: orientation of DH frame 3 in the base frame (rows 0-3 of table 3.1).

    Rot_x(pi/2) Rot_z(t) Rot_x(-pi/2) = Rot_y(-t), so with t = q2 + q3 + pi/2 the product
    R_b^0 Rot_z(q1) Rot_x(pi/2) Rot_z(q2) Rot_z(q3 + pi/2) Rot_x(-pi/2) is
    R_b^0 Rot_z(q1) Rot_y(-t), with R_b^0 = Rot_z(pi/2) Rot_x(pi) (row 0).
    """
    s1, c1 = math.sin(q1), math.cos(q1)
    t = q2 + q3 + 0.5 * math.pi
    st, ct = math.sin(t), math.cos(t)
    return np.array([[s1 * ct, c1, -s1 * st], [c1 * ct, -s1, -c1 * st], [-st, 0.0, -ct]])


_FLIP_XZ = np.array([-1.0, 1.0, -1.0])  # right-multiplying by Rot_y(pi) = Rot_z(pi) Rot_x(pi)


def _wrap(angle: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def _elbow_is_up(u: float, w: float, q2: float) -> bool:
    """Whether the elbow lies above the shoulder-to-wrist line in the arm plane.

    Arm-plane coordinates: ``u`` horizontal (along the arm's facing direction), ``w``
    downwards (w = d1 - z), origin at the A2 axis; the elbow is at a2 (cos q2, sin q2).
    """
    ex, ew = A2 * np.cos(q2), A2 * np.sin(q2)
    norm = np.hypot(u, w)
    if norm < 1e-12:
        return ew < 0.0
    lu, lw = u / norm, w / norm
    # Component of the elbow perpendicular to the line, along the in-plane "up" direction.
    up_u, up_w = 0.0 - (-lw) * lu, -1.0 - (-lw) * lw
    side = ex * up_u + ew * up_w
    if abs(side) < 1e-12 * A2:  # line vertical or elbow on the line: decide by the bend
        return ex * lw - ew * lu > 0.0
    return side > 0.0


def analytic_ik(robot: Robot, T_world: np.ndarray, q_near: np.ndarray | None) -> list[IKSolution]:
    """All solutions of the KR16 inverse kinematics by kinematic decoupling (3.2).

    Wrist center (3.8); q1 from its horizontal position (3.10)-(3.11), two branches (arm
    right/left); q2, q3 from the planar two-link problem in the arm plane (3.13)-(3.16),
    two branches (elbow up/down); q4, q5, q6 from R_3^6 = R_3^T R (3.21)-(3.26), two
    branches (wrist flip). Singular cases as in 3.2.3: the wrist center on the A1 axis
    keeps q1 of ``q_near`` (0 without it); q5 = 0 keeps q4 of ``q_near``. Unreachable poses
    give an empty list; arm triples are dropped where the planar problem has no solution.
    """
    T = robot.base.actInv(pin.SE3(T_world[:3, :3], T_world[:3, 3])).homogeneous
    R = T[:3, :3]
    xc, yc, zc = (T[:3, 3] - D6 * R[:, 2]).tolist()  # wrist center (3.8)
    if math.hypot(xc, yc) < _AXIS_SINGULAR:
        q1_first = 0.0 if q_near is None else float(q_near[0])
    else:
        q1_first = math.atan2(xc, yc)
    solutions: list[IKSolution] = []
    for arm, q1 in (("right", _wrap(q1_first)), ("left", _wrap(q1_first + math.pi))):
        rho = xc * math.sin(q1) + yc * math.cos(q1)
        u, w = rho - A1, D1 - zc
        c_beta = (u * u + w * w - A2 * A2 - _DELTA * _DELTA) / (2.0 * A2 * _DELTA)
        if abs(c_beta) > 1.0 + 1e-12:
            continue
        beta0 = math.acos(min(1.0, max(-1.0, c_beta)))
        for beta in (beta0, -beta0) if beta0 > 0.0 else (beta0,):
            q3 = _wrap(beta - _PHI)
            bend = math.atan2(_DELTA * math.sin(beta), A2 + _DELTA * math.cos(beta))
            q2 = _wrap(math.atan2(w, u) - bend)
            elbow = "up" if _elbow_is_up(u, w, q2) else "down"
            # W = R_3^T R Rot_y(pi) = Rot_z(q4) Rot_y(-q5) Rot_z(q6), from (3.21)-(3.22)
            W = ((_arm_rotation(q1, q2, q3).T @ R) * _FLIP_XZ).tolist()
            for q4, q5, q6, wrist in _wrist_solutions(W, q_near):
                q = np.array([q1, q2, q3, _wrap(q4), q5, _wrap(q6)])
                solutions.append(IKSolution(q, Branch(arm, elbow, wrist)))
    return solutions


def _wrist_solutions(W: list[list[float]], q_near: np.ndarray | None) -> list[tuple]:
    """(q4, q5, q6, label) with Rot_z(q4) Rot_y(-q5) Rot_z(q6) = W (3.22)-(3.28)."""
    c5 = W[2][2]
    s5_abs = math.hypot(W[0][2], W[1][2])  # |sin q5|, accurate near the singularity
    if s5_abs < _WRIST_SINGULAR:
        q4 = 0.0 if q_near is None else float(q_near[3])
        if c5 > 0.0:  # q5 = 0: only q4 + q6 is determined (3.27)
            return [(q4, 0.0, math.atan2(W[1][0], W[0][0]) - q4, "noflip")]
        # q5 = pi: W = Rot_z(q4 - q6) Rot_y(pi)
        return [(q4, math.pi, q4 + math.atan2(W[1][0], -W[0][0]), "noflip")]
    # q4 from the third column; q6 so that the combination the pose is most sensitive to
    # comes from the 2x2 block, which is accurate there: W00 + W11 = (1 + c5) cos(q4 + q6),
    # W10 - W01 = (1 + c5) sin(q4 + q6), W11 - W00 = (1 - c5) cos(q4 - q6),
    # -(W10 + W01) = (1 - c5) sin(q4 - q6). (Dividing by sin q5 near q5 = 0 or pi would not be.)
    if c5 >= 0.0:
        total = math.atan2(W[1][0] - W[0][1], W[0][0] + W[1][1])
    else:
        difference = math.atan2(-(W[1][0] + W[0][1]), W[1][1] - W[0][0])
    out = []
    for sign, label in ((1.0, "noflip"), (-1.0, "flip")):
        q4 = math.atan2(-sign * W[1][2], -sign * W[0][2])
        q6 = total - q4 if c5 >= 0.0 else q4 - difference
        out.append((q4, math.atan2(sign * s5_abs, c5), q6, label))
    return out
