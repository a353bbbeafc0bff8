"""Numpy views onto pinocchio's own memory, for the per-step reads of the fast path.

Reading a pinocchio vector element by element through its Python binding costs about a
microsecond an element (``data.oMi[j].homogeneous`` builds a new array each time); a view
built once reads all of them for the price of one numpy operation. A view is checked
against the binding's own values when it is built and is handed out only then; otherwise
``None`` and the caller keeps the binding's way (the same numbers, slower).

A view aliases memory the owning object (a ``pinocchio.Model`` or ``Data``) holds: keep the
owner alive as long as the view, and never let a pickled copy carry the view (it would be a
detached copy of the numbers).
"""

from __future__ import annotations

import ctypes
from typing import Any

import numpy as np

__all__ = ["motion_vector_view", "se3_vector_view"]


def se3_vector_view(placements: Any, n: int) -> np.ndarray | None:
    """A writable (n, 12) view of a pinocchio ``StdVec_SE3`` (``Model.jointPlacements``,
    ``Data.oMi``, ``Data.oMf``), each row the rotation column by column, then the
    translation (Eigen's layout of an SE3): ``row.reshape(4, 3).T`` is the top (3, 4) of
    the homogeneous matrix. None when the binding does not map it that way. Checked by
    writing through it and reading back through the binding; the placements are left as
    they were."""
    if n == 0:
        return None
    try:
        rotations = [placements[i].rotation.__array_interface__["data"][0] for i in range(n)]
        translations = [placements[i].translation.__array_interface__["data"][0] for i in range(n)]
    except (AttributeError, KeyError, TypeError):
        return None
    stride = rotations[1] - rotations[0] if n > 1 else 96
    if stride < 96 or any(
        r != rotations[0] + i * stride or t != r + 72
        for i, (r, t) in enumerate(zip(rotations, translations, strict=True))
    ):
        return None
    memory = (ctypes.c_char * (stride * (n - 1) + 96)).from_address(rotations[0])
    view = np.ndarray((n, 12), dtype=np.float64, buffer=memoryview(memory), strides=(stride, 8))
    saved = view.copy()
    view[...] = np.arange(12 * n, dtype=float).reshape(n, 12) + 0.5
    mapped = all(
        np.array_equal(placements[i].rotation.T.ravel(), view[i, :9])
        and np.array_equal(placements[i].translation, view[i, 9:])
        for i in range(n)
    )
    view[...] = saved
    return view if mapped else None


def motion_vector_view(motions: Any, n: int) -> np.ndarray | None:
    """A read-only (n, 6) view of a pinocchio ``StdVec_Motion`` (``Data.v``, ``Data.a``),
    each row [linear; angular] as the binding's ``vector`` gives it, or None when the
    binding does not map it that way. Checked by writing through it and reading back
    through the binding; the motions are left as they were."""
    if n == 0:
        return None
    try:
        vectors = [motions[i].vector for i in range(n)]
        addresses = [v.__array_interface__["data"][0] for v in vectors]
    except (AttributeError, KeyError, TypeError):
        return None
    stride = addresses[1] - addresses[0] if n > 1 else 48
    if (
        stride < 48
        or any(v.flags.owndata or v.shape != (6,) for v in vectors)
        or any(a != addresses[0] + i * stride for i, a in enumerate(addresses))
    ):
        return None
    memory = (ctypes.c_char * (stride * (n - 1) + 48)).from_address(addresses[0])
    view = np.ndarray((n, 6), dtype=np.float64, buffer=memoryview(memory), strides=(stride, 8))
    saved = view.copy()
    view[...] = np.arange(6 * n, dtype=float).reshape(n, 6) + 0.5
    mapped = all(np.array_equal(motions[i].vector, view[i]) for i in range(n))
    view[...] = saved
    if not mapped:
        return None
    view.flags.writeable = False
    return view
