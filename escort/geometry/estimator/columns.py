"""The estimator's columns: one per convex piece of an obstacle, grouped by how it is measured.

A union has one column per piece (:meth:`Shape.pieces`); every other obstacle has one. The
columns are ordered so that each group (all half-spaces, all spheres and capsules, the descent
shapes...) is one slice, and within a descent group the primitives of one kind are adjacent
(one stacked evaluation each). :class:`ColumnLayout` is that order and the way back from
columns to obstacles (a union keeps its closest piece); :class:`ColumnBuffers` are what the
batches write per column.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from typing import NamedTuple

import numpy as np

from escort.geometry.base import Shape
from escort.geometry.obstacle import Obstacle
from escort.geometry.shapes import Primitive

__all__ = ["ColumnBuffers", "ColumnGroup", "ColumnKind", "ColumnLayout"]


class ColumnBuffers(NamedTuple):
    """The closest points of every (segment, column) pair (or, gathered, per obstacle)."""

    distance: np.ndarray  # (K, C) [m] surface to surface, the capsule radius included
    segment_param: np.ndarray  # (K, C) s in [0, 1] of the robot point p0 + s (p1 - p0)
    robot_point: np.ndarray  # (K, C, 3) [m] on the segment axis
    obstacle_point: np.ndarray  # (K, C, 3) [m] on the obstacle's surface
    normal: np.ndarray  # (K, C, 3) unit, from the obstacle towards the robot

    @classmethod
    def empty(cls, K: int, C: int) -> ColumnBuffers:
        """Uninitialized buffers for K segments and C columns (every batch fills its slice)."""
        return cls(
            np.empty((K, C)),
            np.empty((K, C)),
            np.empty((K, C, 3)),
            np.empty((K, C, 3)),
            np.empty((K, C, 3)),
        )

    def write(
        self,
        columns: slice,
        distance: np.ndarray,
        segment_param: np.ndarray,
        robot_point: np.ndarray,
        obstacle_point: np.ndarray,
        normal: np.ndarray,
    ) -> None:
        """Fill the slice ``columns`` (a batch's) of every buffer."""
        self.distance[:, columns] = distance
        self.segment_param[:, columns] = segment_param
        self.robot_point[:, columns] = robot_point
        self.obstacle_point[:, columns] = obstacle_point
        self.normal[:, columns] = normal


class ColumnKind(NamedTuple):
    """How the estimator measures one piece (the answer of its classifier)."""

    group: tuple  # the batch it joins, e.g. ("halfspace",) or ("descent", smooth)
    sub: Hashable  # within the group, pieces of equal ``sub`` are adjacent (one stacked call)
    piece_frame: bool  # the batch works in the piece's canonical frame (centre, rotation)


class ColumnGroup(NamedTuple):
    """The columns of one batch."""

    group: tuple  # the ColumnKind.group shared by its pieces
    columns: slice  # its slice of the column axis
    shapes: list[Shape]  # its pieces, in column order
    static: bool  # no obstacle of the group moves


class ColumnLayout:
    """The column order of a list of obstacles and the way back to one column per obstacle.

    Attributes:
        owner: (C,) int, the obstacle of each column.
        n_columns: C.
        groups: the :class:`ColumnGroup` s, in column order.
        piece_rotation: (C, 3, 3) rotation of each column's frame in its obstacle's frame.
        piece_center: (C, 3) [m] origin of each column's frame in its obstacle's frame.
        identity: one column per obstacle, in obstacle order (nothing to gather).
    """

    def __init__(self, obstacles: Sequence[Obstacle], classify: Callable[[Shape], ColumnKind]):
        cols: list[tuple[ColumnKind, int, Shape]] = []  # (kind, owner, piece)
        for m, o in enumerate(obstacles):
            cols.extend((classify(piece), m, piece) for piece in o.shape.pieces())
        groups: list[tuple] = []
        subs: list[Hashable] = []
        for kind, _, _ in cols:
            if kind.group not in groups:
                groups.append(kind.group)
            if kind.sub not in subs:
                subs.append(kind.sub)
        cols.sort(key=lambda c: (groups.index(c[0].group), subs.index(c[0].sub)))
        self.owner = np.array([m for _, m, _ in cols], dtype=np.int_)
        self.n_columns = len(cols)
        frames = [
            _piece_frame(p) if k.piece_frame else (np.eye(3), np.zeros(3)) for k, _, p in cols
        ]
        self.piece_rotation = np.array([R for R, _ in frames]).reshape(-1, 3, 3)
        self.piece_center = np.array([c for _, c in frames]).reshape(-1, 3)
        self.groups: list[ColumnGroup] = []
        start = 0
        for group in groups:
            members = [c for c in cols if c[0].group == group]
            static = not any(obstacles[m].motion.moving for _, m, _ in members)
            columns = slice(start, start + len(members))
            self.groups.append(ColumnGroup(group, columns, [p for _, _, p in members], static))
            start += len(members)
        self._gather_plan(len(obstacles))

    def _gather_plan(self, M: int) -> None:
        """The first column of each obstacle, and the unions' columns to reduce."""
        first = np.full(M, -1)
        multi: dict[int, list[int]] = {}
        for j, m in enumerate(self.owner):
            if first[m] < 0:
                first[m] = j
            else:
                multi.setdefault(int(m), [int(first[m])]).append(j)
        self._first = first
        self._unions = {m: np.array(js) for m, js in multi.items()}
        self.identity = bool(np.array_equal(first, np.arange(M))) and not multi

    def column_mask(self, mask: np.ndarray | None) -> np.ndarray | None:
        """A (K, M) obstacle mask as a (K, C) column mask."""
        return None if mask is None else (mask if self.identity else mask[:, self.owner])

    def gather(self, columns: ColumnBuffers) -> ColumnBuffers:
        """Per-column results as per-obstacle ones: a union keeps its closest piece."""
        if self.identity:
            return columns
        return closest_pieces(columns, self._first, self._unions)


def closest_pieces(
    columns: ColumnBuffers, first: np.ndarray, unions: dict[int, np.ndarray]
) -> ColumnBuffers:
    """Per-column results as per-obstacle ones: obstacle m reads its column ``first[m]``,
    and a union (``unions[m]``: its columns) the one of its pieces closest to each row."""
    out = ColumnBuffers(*(a[:, first] for a in columns))
    rows = np.arange(columns.distance.shape[0])
    for m, js in unions.items():
        j = js[np.argmin(columns.distance[:, js], axis=1)]
        for v, w in zip(out, columns, strict=True):
            v[:, m] = w[rows, j]
    return out


def _piece_frame(piece: Shape) -> tuple[np.ndarray, np.ndarray]:
    """A primitive's canonical frame (rotation, centre) in its shape's frame."""
    assert isinstance(piece, Primitive)  # (ColumnKind.piece_frame is for primitives)
    return piece.rotation, piece.center
