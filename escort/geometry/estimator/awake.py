"""The awake obstacles' columns, laid out compactly for the broad phase's updates.

While some obstacles sleep (:mod:`~escort.geometry.estimator.broad_phase`), the estimator
measures only the awake ones' columns: each column group's awake columns are given to a
batch of that subset, and the subsets of all groups are laid side by side in one compact
column axis, so that an update costs the awake columns only, with no per-update work on the
asleep ones. :class:`AwakeColumns` builds that layout when the awake set changes (rarely: an
obstacle crossing the wake distance) and keeps a batch per subset it has seen; a descent
batch taking over from another takes its warm start for the pairs both measure
(:meth:`~escort.geometry.estimator.descent_batch.DescentBatch.adopt`), the others start
fresh.

A closed-form batch measures every pair on its own, element by element, so a pair gets the
same bits in a subset's batch as in the whole group's
(:func:`~escort.geometry.estimator.capsules.outer_dot`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from escort.geometry.base import Shape
from escort.geometry.estimator.batch import Batch
from escort.geometry.estimator.columns import ColumnBuffers, ColumnLayout, closest_pieces
from escort.geometry.estimator.descent_batch import DescentBatch

__all__ = ["AwakeColumns"]

#: Batches kept per column group for its awake subsets (cleared when full).
MAX_SUBSETS = 16

#: ``make(group_index, columns, shapes, static) -> Batch``.
BatchFactory = Callable[[int, slice, list[Shape], bool], Batch]


class AwakeColumns:
    """The compact layout of the awake obstacles' columns (module docstring).

    Attributes:
        columns: (n,) int, the layout columns of the compact axis, group by group.
        measured: (m,) int, the awake obstacles, in the order of their first compact column.
        batches: the batches of the compact axis (each with its slice of it).
        identity: one compact column per awake obstacle (no union to gather).
    """

    def __init__(self, layout: ColumnLayout, batches: list[Batch], make: BatchFactory):
        self.layout, self.whole, self._make = layout, batches, make
        self._subsets: list[dict[bytes, Batch]] = [{} for _ in batches]
        self.current: list[tuple[Batch | None, bytes | None]] = [(b, None) for b in batches]
        self.columns = np.zeros(0, dtype=np.int_)
        self.measured = np.zeros(0, dtype=np.int_)
        self.batches: list[Batch] = []
        self.identity = True

    def reset(self) -> None:
        """The whole batches current again (every warm start forgotten by the caller)."""
        self.current = [(b, None) for b in self.whole]
        for subsets in self._subsets:
            for b in subsets.values():
                b.reset()

    def use_whole(self) -> None:
        """Every group measured by its whole batch (every obstacle awake), taking over the
        warm start of the subset batches in use."""
        for g, batch in enumerate(self.whole):
            self._switch(g, batch, None, None)

    def rebuild(self, awake: np.ndarray) -> None:
        """The compact layout of the ``awake`` (M,) obstacles."""
        layout = self.layout
        column_awake = awake[layout.owner]
        batches, columns, offset = [], [], 0
        for g, group in enumerate(layout.groups):
            a = column_awake[group.columns]
            if not a.any():  # whatever wakes next starts fresh
                self.current[g] = (None, None)
                continue
            sel = np.flatnonzero(a)
            batch = self._subset(g, sel)
            batch.columns = slice(offset, offset + len(sel))
            batches.append(batch)
            columns.append(sel + group.columns.start)
            offset += len(sel)
        self.batches = batches
        self.columns = np.concatenate(columns) if columns else np.zeros(0, dtype=np.int_)
        owners = layout.owner[self.columns]
        measured, first = np.unique(owners, return_index=True)
        order = np.argsort(first)
        self.measured, self._first = measured[order], first[order]
        self.identity = len(self.measured) == len(self.columns)
        self._unions = {}
        if not self.identity:
            for i, m in enumerate(self.measured.tolist()):
                js = np.flatnonzero(owners == m)
                if len(js) > 1:
                    self._unions[i] = js

    def gather(self, out: ColumnBuffers) -> ColumnBuffers:
        """Compact per-column results as per-obstacle ones (a union keeps its closest piece),
        in the order of :attr:`measured`."""
        if self.identity:
            return out
        return closest_pieces(out, self._first, self._unions)

    def _subset(self, g: int, sel: np.ndarray) -> Batch:
        """Group ``g``'s batch of its columns ``sel``, made current (kept per subset)."""
        key = sel.tobytes()
        batch, current_key = self.current[g]
        if batch is not None and current_key == key:
            return batch
        subsets = self._subsets[g]
        made = subsets.get(key)
        if made is None:
            whole = self.whole[g]
            made = self._make(g, slice(0, len(sel)), [whole.shapes[i] for i in sel], whole.static)
            if len(subsets) >= MAX_SUBSETS:
                subsets.clear()
            subsets[key] = made
        self._switch(g, made, sel, key)
        return made

    def _switch(self, g: int, batch: Batch, sel: np.ndarray | None, key: bytes | None) -> None:
        """Make ``batch`` (of group ``g``'s columns ``sel``; None: all) current, handing over
        the warm start of the pairs it shares with the current one."""
        old, old_key = self.current[g]
        if old is batch:
            return
        if isinstance(batch, DescentBatch):
            if isinstance(old, DescentBatch):
                n = len(self.whole[g].shapes)
                mine = np.arange(n) if sel is None else sel
                theirs = np.arange(n) if old_key is None else np.frombuffer(old_key, np.int_)
                _, i_mine, i_theirs = np.intersect1d(mine, theirs, return_indices=True)
                batch.adopt(old, i_mine, i_theirs)
            else:  # the group had nothing awake: every pair starts fresh
                batch.reset()
        self.current[g] = (batch, key)
