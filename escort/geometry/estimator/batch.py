"""A batch: obstacle columns of one kind, measured together with no loop over pairs.

Each update hands every batch the same :class:`BatchInput` (the robot's segments, the
columns' world frames, the pair mask, the output buffers); a batch writes its slice of the
buffers. The kinds: :mod:`~escort.geometry.estimator.halfspaces`,
:mod:`~escort.geometry.estimator.capsules`, :mod:`~escort.geometry.estimator.boxes` (closed
forms) and :mod:`~escort.geometry.estimator.descent_batch` (the thesis's descent).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from escort.geometry.base import Shape
from escort.geometry.estimator.columns import ColumnBuffers
from escort.geometry.estimator.segments import SegmentBatch

__all__ = ["Batch", "BatchInput"]


class BatchInput(NamedTuple):
    """What one update shares between its batches (column order, world frame)."""

    segments: SegmentBatch  # the robot's K segments
    rotation: np.ndarray  # (C, 3, 3) world rotation of each column's (canonical) frame
    origin: np.ndarray  # (C, 3) [m] world origin of each column's frame
    mask: np.ndarray | None  # (K, C) bool, False: never active; None: every pair may be
    sensing_range: float  # [m] pairs farther apart are inactive
    dt: float  # [s] since the last update (the "sliding" rule's step)
    out: ColumnBuffers  # (K, C) buffers every batch writes its slice of


class Batch(ABC):
    """Obstacle columns measured together; writes its slice of the column buffers.

    Attributes:
        columns: its slice of the column axis.
        shapes: its pieces (one per column), each in its column's frame.
        static: none of its obstacles moves (world-frame data may be cached).
    """

    def __init__(self, columns: slice, shapes: list[Shape], static: bool):
        self.columns = columns
        self.shapes = shapes
        self.static = static

    def reset(self) -> None:  # noqa: B027 (the closed forms keep no state to forget)
        """Forget any warm start."""

    @abstractmethod
    def compute(self, inputs: BatchInput) -> None:
        """Measure every (segment, column) pair of the batch into ``inputs.out``."""
