"""Boxes in closed form (``closed_form="all"``): the exact segment-box distance in each box's
frame (:func:`~escort.geometry.segment.segment_box`)."""

from __future__ import annotations

from typing import cast

import numpy as np

from escort import compiled
from escort.geometry.base import PRISM_HALF_LENGTH, Shape
from escort.geometry.estimator.batch import Batch, BatchInput
from escort.geometry.estimator.box_kernels import segment_boxes
from escort.geometry.fast_ops import matvec, vecmat
from escort.geometry.segment import segment_box
from escort.geometry.shapes import Box

__all__ = ["BoxBatch"]


class BoxBatch(Batch):
    """Exact segment-box in each box frame (the column frame is the box's canonical one)."""

    def __init__(self, columns: slice, shapes: list[Shape], static: bool):
        super().__init__(columns, shapes, static)
        h = []
        for s in cast("list[Box]", shapes):
            hh = np.zeros(3)
            hh[: s.dim] = s.half_extents
            if s.dim == 2:
                hh[2] = PRISM_HALF_LENGTH
            h.append(hh)
        self.half_extents = np.array(h)  # (Mb, 3) [m]; planar: a long prism
        self._fast = compiled.active()  # (escort.compiled: box_kernels.segment_boxes)

    def compute(self, inputs: BatchInput) -> None:
        R, p = inputs.rotation[self.columns], inputs.origin[self.columns]
        seg = inputs.segments
        if self._fast:
            out = inputs.out
            if segment_boxes(
                seg.start,
                seg.end,
                seg.axis,
                seg.radius,
                R,
                p,
                self.half_extents,
                self.columns.start or 0,
                out.distance,
                out.segment_param,
                out.robot_point,
                out.obstacle_point,
                out.normal,
            ):
                return  # (else a segment touches or enters a box: the reference's)
        A = vecmat(seg.start[:, None, :] - p, R)  # (K, Mb, 3) box frame
        B = vecmat(seg.end[:, None, :] - p, R)
        bc = segment_box(A, B, self.half_extents, checked=False)
        Q = matvec(R, bc.q) + p
        N = matvec(R, bc.normal)
        P = seg.start[:, None, :] + bc.s[..., None] * seg.axis[:, None, :]
        inputs.out.write(self.columns, bc.distance - seg.radius[:, None], bc.s, P, Q, N)
