"""Half-spaces in closed form: a segment's closest point to a plane is its lower endpoint."""

from __future__ import annotations

from typing import cast

import numpy as np

from escort.geometry.base import Shape
from escort.geometry.estimator.batch import Batch, BatchInput
from escort.geometry.fast_ops import dot, matvec
from escort.geometry.shapes import HalfSpace

__all__ = ["HalfSpaceBatch"]


class HalfSpaceBatch(Batch):
    """Exact: the lower endpoint of each segment (the midpoint if level) against each plane."""

    def __init__(self, columns: slice, shapes: list[Shape], static: bool):
        super().__init__(columns, shapes, static)
        planes = cast("list[HalfSpace]", shapes)
        self.normal = np.array([s.unit_normal for s in planes])  # (Mh, 3) in obstacle frames
        self.offset = np.array([s.offset for s in planes])  # (Mh,) [m]
        self._world: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def compute(self, inputs: BatchInput) -> None:
        if self._world is None or not self.static:
            R, p = inputs.rotation[self.columns], inputs.origin[self.columns]
            n = matvec(R, self.normal)  # (Mh, 3) world
            self._world = (n, self.offset + dot(n, p), n.T.copy())
        normal, offset, normal_t = self._world
        seg = inputs.segments
        K = seg.n_segments
        h = seg.endpoints @ normal_t - offset  # (2K, Mh) signed distances of both endpoints
        h0, h1 = h[:K], h[K:]
        s = 0.5 + 0.5 * np.sign(h0 - h1)  # the lower end (the middle when level)
        h = np.minimum(h0, h1)
        P = seg.start[:, None, :] + s[..., None] * seg.axis[:, None, :]
        inputs.out.write(
            self.columns, h - seg.radius[:, None], s, P, P - h[..., None] * normal, normal
        )
