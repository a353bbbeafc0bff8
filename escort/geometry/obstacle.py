"""An obstacle: a shape (in its own frame) carried by a motion (the frame's world pose in time).

The world implicit function of a posed shape is beta_w(x, t) = beta(R(t)^T (x - p(t))), its
gradient R grad beta, and, because the obstacle moves, it has a time derivative at a fixed
world point: d beta_w / dt = -grad beta_w . (v + omega x (x - p)).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from escort.errors import ShapeError
from escort.geometry.base import Shape
from escort.geometry.checks import as_points, as_time
from escort.geometry.motion import Motion, Static
from escort.spatial import MovingFrame

__all__ = ["Obstacle"]


class Obstacle:
    """``shape`` placed in the world by ``motion`` (default: :class:`Static` at the origin).

    Methods take the time ``t`` [s] and world points ``x`` ``(..., 3)`` (or ``(..., 2)`` in a
    planar scene, read as z = 0), finite: anything else raises :class:`ShapeError` naming the
    argument and the shape expected.
    """

    def __init__(self, shape: Shape, motion: Motion | None = None, name: str | None = None):
        if not isinstance(shape, Shape):
            raise ShapeError(f"Obstacle: shape must be a Shape, got {shape!r}")
        if motion is None:
            motion = Static()
        if not isinstance(motion, Motion):
            raise ShapeError(f"Obstacle: motion must be a Motion, got {motion!r}")
        self.shape = shape
        self.motion = motion
        self.name = str(name) if name is not None else shape.kind

    def state(self, t: float) -> MovingFrame:
        """Pose, twist and acceleration of the shape frame at ``t``."""
        return self.motion.state(as_time(t, f"Obstacle {self.name!r}.state"))

    # ------------------------------------------------------------------ world-frame fields
    def _world(self, t: float, x: ArrayLike, method: str) -> tuple[MovingFrame, np.ndarray, bool]:
        """The frame's state at t, the checked points as ``(..., 3)`` and whether they were
        given as ``(..., 2)``."""
        owner = f"Obstacle {self.name!r}.{method}"
        st = self.motion.state(as_time(t, owner))
        x = as_points(x, owner)
        if x.shape[-1] == 2:
            return st, np.concatenate([x, np.zeros((*x.shape[:-1], 1))], axis=-1), True
        return st, x, False

    def to_local(self, t: float, x: ArrayLike) -> np.ndarray:
        """Shape-frame coordinates R^T (x - p) of world points ``x``."""
        st, x3, _ = self._world(t, x, "to_local")
        return (x3 - st.x) @ st.R

    def value(self, t: float, x: ArrayLike) -> np.ndarray:
        """beta(R^T (x - p)) at world points."""
        st, x3, _ = self._world(t, x, "value")
        return self.shape.evaluate((x3 - st.x) @ st.R, 1)[0]

    def value_and_gradient(self, t: float, x: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(beta, world gradient R grad beta)."""
        st, x3, planar = self._world(t, x, "value_and_gradient")
        b, g = self._value_and_gradient(st, x3)
        return b, (g[..., :2] if planar else g)

    def gradient(self, t: float, x: ArrayLike) -> np.ndarray:
        """World gradient of beta."""
        st, x3, planar = self._world(t, x, "gradient")
        g = self._value_and_gradient(st, x3)[1]
        return g[..., :2] if planar else g

    def normal(self, t: float, x: ArrayLike) -> np.ndarray:
        """Unit outward normal at world points (never NaN; see :meth:`Shape.normal`)."""
        st, x3, planar = self._world(t, x, "normal")
        n = self.shape.normal((x3 - st.x) @ st.R) @ st.R.T
        return n[..., :2] if planar else n

    def value_rate(self, t: float, x: ArrayLike) -> np.ndarray:
        """d beta_w / dt at fixed world points [beta units / s]: -grad beta_w . v_point."""
        st, x3, _ = self._world(t, x, "value_rate")
        _, g = self._value_and_gradient(st, x3)
        return -np.sum(g * st.point_velocity(x3), axis=-1)

    def point_velocity(self, t: float, x: ArrayLike) -> np.ndarray:
        """Velocity [m/s] of the obstacle's material point at world ``x``."""
        st, x3, planar = self._world(t, x, "point_velocity")
        v = st.point_velocity(x3)
        return v[..., :2] if planar else v

    def _value_and_gradient(self, st: MovingFrame, x3: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        b, g, _ = self.shape.evaluate((x3 - st.x) @ st.R, 1)
        return b, g @ st.R.T

    def __repr__(self) -> str:
        return f"Obstacle({self.shape!r}, {type(self.motion).__name__}, name={self.name!r})"


def as_obstacles(items: Iterable[Obstacle | Shape], owner: str) -> list[Obstacle]:
    """``items`` as :class:`Obstacle` s: a bare :class:`Shape` becomes a static obstacle named
    after its kind and index; anything else raises :class:`ShapeError` naming ``owner``."""
    out = []
    for i, o in enumerate(items):
        if isinstance(o, Shape):
            o = Obstacle(o, Static(), name=f"{o.kind}{i}")
        if not isinstance(o, Obstacle):
            raise ShapeError(f"{owner}: obstacles[{i}] must be an Obstacle or a Shape, got {o!r}")
        out.append(o)
    return out
