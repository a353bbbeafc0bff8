"""The obstacles' world frames at the time of an update, and those of the estimator's columns.

An obstacle's frame moves with its :class:`~escort.geometry.motion.Motion`; a column's frame
is its piece's canonical frame (centre and rotation within the obstacle's frame) carried
along. Static obstacles are read once; moving ones once per new time, copying only the arrays
their motion did not hand back unchanged.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from escort.geometry.estimator.columns import ColumnLayout
from escort.geometry.fast_ops import matvec
from escort.geometry.obstacle import Obstacle
from escort.spatial import MovingFrame

__all__ = ["ObstacleFrames"]


class ObstacleFrames:
    """World poses and twists of M obstacles, and the world frames of the C columns.

    Attributes:
        rotation: (M, 3, 3) obstacle frames' world rotations.
        position: (M, 3) [m] their origins.
        velocity: (M, 3) [m/s] their origins' velocities.
        angular_velocity: (M, 3) [rad/s] world axes.
        column_rotation: (C, 3, 3) the columns' frames (world rotation).
        column_origin: (C, 3) [m] the columns' frame origins.
        moving: indices of the obstacles whose motion moves.
        spin: whether any obstacle turns (angular velocity not zero) at the last time.
    """

    def __init__(self, obstacles: Sequence[Obstacle], layout: ColumnLayout):
        M = len(obstacles)
        self._obstacles = obstacles
        self._owner = layout.owner
        self._identity = layout.identity
        self._piece_rotation, self._piece_center = layout.piece_rotation, layout.piece_center
        self.moving = [m for m, o in enumerate(obstacles) if o.motion.moving]
        self.rotation = np.tile(np.eye(3), (M, 1, 1))
        #: (3, M, 3) position, velocity and angular velocity in one buffer (the fast path
        #: hands it to its kernel as one argument); the three attributes are views of it.
        self.motion = np.zeros((3, M, 3))
        self.position, self.velocity, self.angular_velocity = self.motion
        for m, o in enumerate(obstacles):
            if not o.motion.moving:
                st = o.state(0.0)
                self.rotation[m], self.position[m] = st.R, st.x
        # Every column's frame is its obstacle's (no piece placed off its obstacle's origin).
        self._trivial = bool(
            np.all(self._piece_rotation == np.eye(3)) and not np.any(self._piece_center)
        )
        self._time: float | None = None
        self._last: list[MovingFrame | None] = [None] * M
        self.spin = False
        # The columns of each obstacle (a union has several), to refresh only those that move.
        owner = self._owner
        self._columns_of = [np.flatnonzero(owner == m) for m in range(M)]
        self._moving_columns = self.columns_of(self.moving)
        self._refresh_columns(None)

    def reset(self) -> None:
        """Read the moving obstacles' states again at the next :meth:`at`, whatever the time."""
        self._time = None

    def columns_of(self, obstacles: Sequence[int] | np.ndarray) -> np.ndarray:
        """The columns (int array) of the given obstacles, in their order."""
        if not len(obstacles):
            return np.zeros(0, dtype=np.int_)
        return np.concatenate([self._columns_of[m] for m in obstacles])

    def _refresh_columns(self, columns: np.ndarray | None) -> None:
        """The world frames of ``columns`` (None: all) from their obstacles' frames."""
        if self._trivial and self._identity:  # views: moving obstacles update them in place
            self.column_rotation, self.column_origin = self.rotation, self.position
            return
        if columns is None:
            owner = self._owner
            R = self.rotation[owner]
            if self._trivial:
                self.column_rotation, self.column_origin = R, self.position[owner]
            else:
                self.column_rotation = np.matmul(R, self._piece_rotation)
                self.column_origin = self.position[owner] + matvec(R, self._piece_center)
            return
        if not len(columns):
            return
        owner = self._owner[columns]
        R = self.rotation[owner]
        if self._trivial:
            self.column_rotation[columns] = R
            self.column_origin[columns] = self.position[owner]
        else:
            self.column_rotation[columns] = np.matmul(R, self._piece_rotation[columns])
            self.column_origin[columns] = self.position[owner] + matvec(
                R, self._piece_center[columns]
            )

    def at(
        self, t: float, which: Sequence[int] | None = None, columns: np.ndarray | None = None
    ) -> bool:
        """The obstacles' states at ``t`` [s]; returns :attr:`spin` (for the velocities).

        ``which``: the moving obstacles to read (the broad phase's awake ones; None: every
        moving obstacle, once per new time), ``columns`` their columns
        (:meth:`columns_of`). The others keep their last state.
        """
        if which is not None or self._time != t:
            last = self._last
            turned = False
            for m in self.moving if which is None else which:
                st = self._obstacles[m].motion.state(t)
                prev = last[m]
                # Motions hand back the same array objects for what does not change (a
                # constant rotation, a zero spin): copy only what did.
                if prev is None or st.R is not prev.R:
                    self.rotation[m] = st.R
                self.position[m] = st.x
                if prev is None or st.v is not prev.v:
                    self.velocity[m] = st.v
                if prev is None or st.omega is not prev.omega:
                    self.angular_velocity[m] = st.omega
                    turned = True
                last[m] = st
            if which is None:
                columns = self._moving_columns
            elif columns is None:
                columns = self.columns_of(which)
            self._refresh_columns(columns)
            self._time = t if which is None else None
            if turned:  # (no angular velocity written: the spin of the last time stands)
                self.spin = bool(self.angular_velocity.any())
        return self.spin

    def point_velocity(
        self, points: np.ndarray, spin: bool, obstacles: np.ndarray | None = None
    ) -> np.ndarray:
        """Velocities [m/s] of the obstacles' material points at world ``points`` (K, M, 3):
        v + omega x (x - p), or v (M, 3) alone when nothing spins; ``obstacles``: the
        obstacles of the columns of ``points`` when not all (K, n, 3)."""
        v, p, w = self.velocity, self.position, self.angular_velocity
        if obstacles is not None:
            v, p, w = v[obstacles], p[obstacles], w[obstacles]
        if not spin:
            return v
        r = points - p
        wxr = np.empty(r.shape)
        wxr[..., 0] = w[:, 1] * r[..., 2] - w[:, 2] * r[..., 1]
        wxr[..., 1] = w[:, 2] * r[..., 0] - w[:, 0] * r[..., 2]
        wxr[..., 2] = w[:, 0] * r[..., 1] - w[:, 1] * r[..., 0]
        return v + wxr
