"""A Denavit-Hartenberg table as a pinocchio model (thesis section 3.1, eq. 3.1).

Each row ``i`` gives T_i^{i+1} = Rot_z(q_i + offset_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i).
Because rotations about one axis commute, Rot_z(q + offset) = Rot_z(offset) Rot_z(q), so a
row becomes a revolute joint about its local z axis placed at

    (fixed part of the previous row) * Rot_z(offset_i),

and the fixed part Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i) moves into the next joint's
placement. A fixed leading row (the thesis's row 0, T_b^0) becomes part of the first joint's
placement. The model also gets one frame per DH frame (``dh0``...``dhN``), so frame i of
the thesis is ``model.getFrameId(f"dh{i}")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from escort import spatial
from escort.errors import ModelError


@dataclass(frozen=True)
class DHRow:
    """One row of a DH table: joint offset [rad], d [m], a [m], alpha [rad].

    ``joint=False`` marks a fixed row (no joint variable), like row 0 of table 3.1.
    """

    offset: float
    d: float
    a: float
    alpha: float
    joint: bool = True


def dh_fixed(row: DHRow) -> pin.SE3:
    """Trans_z(d) Trans_x(a) Rot_x(alpha): the part of eq. (3.1) after the joint rotation."""
    c, s = np.cos(row.alpha), np.sin(row.alpha)
    R = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return pin.SE3(R, np.array([row.a, 0.0, row.d]))


def rot_z(angle: float) -> pin.SE3:
    """Rot_z(angle) (:func:`escort.spatial.rot_z`) as SE3."""
    return pin.SE3(spatial.rot_z(angle), np.zeros(3))


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits: position [rad], velocity [rad/s], effort [N m] (inf = none)."""

    lower: Sequence[float] | np.ndarray
    upper: Sequence[float] | np.ndarray
    velocity: Sequence[float] | np.ndarray
    effort: Sequence[float] | np.ndarray


def build_dh_model(
    rows: Sequence[DHRow],
    limits: JointLimits,
    inertias: Sequence[pin.Inertia] | None = None,
    *,
    joint_names: Sequence[str] | None = None,
    ee_frame: str = "flange",
    gravity: Sequence[float] = (0.0, 0.0, -9.81),
) -> pin.Model:
    """Build a pinocchio model of a serial revolute chain from its DH table.

    ``inertias[i]`` is link i's spatial inertia expressed in DH frame i (the frame after
    row i), as the thesis does for its mass centers (3.3.1). The end-effector frame
    ``ee_frame`` is the last DH frame.
    """
    rows = list(rows)
    joint_rows = [r for r in rows if r.joint]
    n = len(joint_rows)
    if n == 0:
        raise ModelError("a DH table needs at least one joint row")
    if any(not r.joint for r in rows[1:]) or (rows[0].joint is False and len(rows) == 1):
        raise ModelError("only the first DH row may be fixed")
    names = list(joint_names) if joint_names else [f"joint{i + 1}" for i in range(n)]
    if len(names) != n:
        raise ModelError(f"{len(names)} joint names for {n} joints")
    for key in ("lower", "upper", "velocity", "effort"):
        if len(getattr(limits, key)) != n:
            raise ModelError(f"joint limits {key!r} must have {n} entries")
    if inertias is not None and len(inertias) != n:
        raise ModelError(f"{len(inertias)} inertias for {n} links")

    model = pin.Model()
    model.name = "dh_chain"
    model.gravity = pin.Motion(np.array([*gravity, 0.0, 0.0, 0.0]))
    placement = pin.SE3.Identity()
    start = 0
    if not rows[0].joint:
        placement = rot_z(rows[0].offset) * dh_fixed(rows[0])
        start = 1
    model.addFrame(pin.Frame("dh0", 0, 0, placement, pin.FrameType.OP_FRAME))
    parent = 0
    parent_frame = 0
    for i, row in enumerate(rows[start:]):
        joint_placement = placement * rot_z(row.offset)
        jid = model.addJoint(
            parent,
            pin.JointModelRZ(),
            joint_placement,
            names[i],
            np.array([limits.effort[i]], dtype=float),
            np.array([limits.velocity[i]], dtype=float),
            np.array([limits.lower[i]], dtype=float),
            np.array([limits.upper[i]], dtype=float),
        )
        fixed = dh_fixed(row)
        joint_frame = model.addJointFrame(jid, parent_frame)
        if inertias is not None:
            model.appendBodyToJoint(jid, fixed.act(inertias[i]), pin.SE3.Identity())
        parent_frame = model.addFrame(
            pin.Frame(f"dh{i + 1}", jid, joint_frame, fixed, pin.FrameType.OP_FRAME)
        )
        parent = jid
        placement = fixed
    last = model.getFrameId(f"dh{n}")
    model.addFrame(
        pin.Frame(ee_frame, parent, last, model.frames[last].placement, pin.FrameType.OP_FRAME)
    )
    return model
