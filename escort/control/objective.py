"""The synchronization objective: where the follower's tool should be, given the leader's.

An objective maps the leader's measured tool motion (a :class:`MovingFrame`: pose, twist
J dq and acceleration J ddq + Jdot dq, all from the leader's state) to the follower's
reference x_d, R_d with its velocity and acceleration (6.2). Every kind derives the
reference's derivatives analytically from the leader tool's, so no numerical
differentiation (and no filter lag) enters the loop; ``tests/control/test_objective.py``
checks each against finite differences of the reference pose along a leader motion.

Kinds (registered in :data:`OBJECTIVES` by name):

- ``mirror``: the follower's tool relative to its own base tracks the leader's tool
  relative to the leader's base, T_d = B_f B_l^-1 T_l O, with an optional tool-frame
  offset O;
- ``offset``: the follower's tool is the leader's tool composed with a fixed transform,
  T_d = T_l O (a camera behind and above the tool, say);
- ``look_at``: a camera at ``standoff`` metres from the leader's tool point, along a unit
  ``direction`` fixed in the world or in the leader's tool frame, its optical axis (tool z)
  pointing at the tool point and its x axis kept horizontal (perpendicular to ``up``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from escort.errors import ControlError
from escort.spatial import MovingFrame, cross3, skew3


def _inverse(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _vee(A: np.ndarray) -> np.ndarray:
    """The vector of the skew-symmetric part of A: vee(0.5 (A - A^T))."""
    return 0.5 * np.array([A[2, 1] - A[1, 2], A[0, 2] - A[2, 0], A[1, 0] - A[0, 1]])


def look_frame(
    z: np.ndarray, dz: np.ndarray, ddz: np.ndarray, up: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The camera frame R = [x, y, z] with optical axis the unit vector ``z`` and x = z x up
    normalized (horizontal), y = z x x, with its world angular velocity and acceleration
    (omega, domega) from z's first and second time derivatives ``dz``, ``ddz``:
    omega = vee(R' R^T), domega = vee((R'' - [omega]x^2 R) R^T). Raises
    :class:`ControlError` when z is parallel to ``up`` (the roll is undefined)."""
    # x = n(c) with c = z x up; derivatives of the normalization n(c) = c / |c|
    c, dc, ddc = cross3(z, up), cross3(dz, up), cross3(ddz, up)
    norm = float(np.linalg.norm(c))
    if norm < 1e-9:
        raise ControlError("look_at: the optical axis is parallel to 'up'; roll undefined")
    x = c / norm
    P = np.eye(3) - np.outer(x, x)
    dx = P @ dc / norm
    dnorm = float(x @ dc)
    dP = -(np.outer(dx, x) + np.outer(x, dx))
    ddx = (dP @ dc + P @ ddc) / norm - (P @ dc) * dnorm / norm**2
    y = cross3(z, x)
    dy = cross3(dz, x) + cross3(z, dx)
    ddy = cross3(ddz, x) + 2.0 * cross3(dz, dx) + cross3(z, ddx)
    R = np.column_stack([x, y, z])
    dR = np.column_stack([dx, dy, dz])
    ddR = np.column_stack([ddx, ddy, ddz])
    omega = _vee(dR @ R.T)
    W = skew3(omega)
    domega = _vee((ddR - W @ W @ R) @ R.T)
    return R, omega, domega


class Objective(ABC):
    """Maps the leader's tool motion to the follower's reference (6.2)."""

    kind: ClassVar[str]

    @abstractmethod
    def reference(self, leader_tool: MovingFrame) -> MovingFrame:
        """The follower's reference for the leader's current tool motion."""

    def pose(self, T_leader: np.ndarray) -> np.ndarray:
        """The reference pose alone, for a leader tool pose (4, 4)."""
        return self.reference(MovingFrame.static(T_leader)).T


class RigidObjective(Objective):
    """T_d = A T_l O for constant world transform A and tool-frame transform O."""

    def __init__(self, world: np.ndarray, tool: np.ndarray) -> None:
        self.world = np.asarray(world, dtype=float)
        self.tool = np.asarray(tool, dtype=float)
        # Skipping multiplications by identities keeps the common cases cheap.
        self._turns = not np.array_equal(self.world[:3, :3], np.eye(3))
        self._tool_turns = not np.array_equal(self.tool[:3, :3], np.eye(3))
        self._tool_moves = bool(np.any(self.tool[:3, 3]))

    def reference(self, leader_tool: MovingFrame) -> MovingFrame:
        RA, pA = self.world[:3, :3], self.world[:3, 3]
        if self._tool_moves:
            r = leader_tool.R @ self.tool[:3, 3]  # tool offset in world axes
            x, v, a = leader_tool.rigid_point(r)
        else:
            x, v, a = leader_tool.x, leader_tool.v, leader_tool.a
        R = leader_tool.R @ self.tool[:3, :3] if self._tool_turns else leader_tool.R
        if not self._turns:
            return MovingFrame(x + pA, R, v, leader_tool.omega, a, leader_tool.domega)
        return MovingFrame(
            x=RA @ x + pA,
            R=RA @ R,
            v=RA @ v,
            omega=RA @ leader_tool.omega,
            a=RA @ a,
            domega=RA @ leader_tool.domega,
        )


class Mirror(RigidObjective):
    """T_d = B_f B_l^-1 T_l O: the leader's tool relative to its base, replayed on the follower."""

    kind = "mirror"

    def __init__(
        self,
        leader_base: np.ndarray,
        follower_base: np.ndarray,
        offset: np.ndarray | None = None,
    ) -> None:
        world = np.asarray(follower_base, dtype=float) @ _inverse(np.asarray(leader_base, float))
        super().__init__(world, np.eye(4) if offset is None else offset)


class Offset(RigidObjective):
    """T_d = T_l O: a fixed transform O from the leader's tool frame."""

    kind = "offset"

    def __init__(self, offset: np.ndarray) -> None:
        super().__init__(np.eye(4), offset)


class LookAt(Objective):
    """A camera ``standoff`` [m] from the leader's tool point, looking at it.

    ``direction`` (3,) points from the tool point to the camera, in world axes
    (``frame="world"``) or the leader's tool axes (``frame="tool"``); ``up`` (3,) fixes the
    roll: the camera's x axis is z x up normalized (horizontal), y = z x x.
    """

    kind = "look_at"

    def __init__(
        self,
        standoff: float,
        direction: np.ndarray,
        frame: str = "world",
        up: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 1.0),
    ) -> None:
        if not standoff > 0:
            raise ControlError(f"look_at: standoff must be positive, got {standoff}")
        if frame not in ("world", "tool"):
            raise ControlError(f"look_at: frame must be 'world' or 'tool', got {frame!r}")
        d = np.asarray(direction, dtype=float)
        u = np.asarray(up, dtype=float)
        if np.linalg.norm(d) < 1e-9 or np.linalg.norm(u) < 1e-9:
            raise ControlError("look_at: direction and up must be nonzero vectors")
        self.standoff = float(standoff)
        self.direction = d / np.linalg.norm(d)
        self.frame = frame
        self.up = u / np.linalg.norm(u)
        self._fixed = None
        if frame == "world":  # the camera only translates: one orientation for all times
            z = -self.direction
            c = cross3(z, self.up)
            if np.linalg.norm(c) < 1e-9:
                raise ControlError("look_at: the optical axis is parallel to 'up'; roll undefined")
            x = c / np.linalg.norm(c)
            self._fixed = np.column_stack([x, cross3(z, x), z])
            self._offset = self.standoff * self.direction

    def reference(self, leader_tool: MovingFrame) -> MovingFrame:
        if self._fixed is not None:
            z = np.zeros(3)
            return MovingFrame(
                leader_tool.x + self._offset, self._fixed, leader_tool.v, z, leader_tool.a, z
            )
        s, up = self.standoff, self.up
        w, dw = leader_tool.omega, leader_tool.domega
        if self.frame == "tool":
            u = leader_tool.R @ self.direction
            du = cross3(w, u)
            ddu = cross3(dw, u) + cross3(w, du)
        else:
            u, du, ddu = self.direction, np.zeros(3), np.zeros(3)
        R, omega, domega = look_frame(-u, -du, -ddu, up)
        return MovingFrame(
            x=leader_tool.x + s * u,
            R=R,
            v=leader_tool.v + s * du,
            omega=omega,
            a=leader_tool.a + s * ddu,
            domega=domega,
        )


OBJECTIVES: dict[str, type[Objective]] = {"mirror": Mirror, "offset": Offset, "look_at": LookAt}
