"""The descent's shapes evaluated together, each in its canonical frame.

The shapes of a descent batch fall into *kinds*: runs of primitives of one
:attr:`~escort.geometry.shapes.Primitive.batch_key` (one stacked call of their
:meth:`~escort.geometry.shapes.Primitive.canonical_pieces` each), or single composites (an
R-function :class:`~escort.geometry.rfunctions.Intersection`, evaluated in its own frame by
:meth:`~escort.geometry.base.Shape.evaluate_pieces`). Every kind returns its pieces: the
rows of J_beta of (4.25), one for a smooth shape. With the ``"newton"`` step a primitive that
has an exact signed distance (a box) is evaluated by it, as one smooth piece.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from escort.geometry.base import Evaluation, Shape
from escort.geometry.shapes import Primitive

__all__ = ["DescentShapes", "Evaluator", "canonical_evaluator", "descent_pieces"]

#: Pieces at points z (..., Mg, 3) of the canonical frames, derivatives up to ``order``.
Evaluator = Callable[[np.ndarray, int], Evaluation]


def canonical_evaluator(key: tuple, params: dict[str, np.ndarray], smooth: bool) -> Evaluator:
    """The batched evaluation of a kind of primitive (``key``: its batch key, ``params``: the
    stacked parameters) as pieces; with ``smooth`` its exact signed distance instead when it
    has one (a box: one smooth piece for the Newton step)."""
    cls: type[Primitive] = key[0]
    if smooth and cls.has_canonical_sdf:

        def sdf(z: np.ndarray, order: int) -> Evaluation:
            b, g, h = cls.canonical_sdf(key, params, z, order)
            return b[..., None], g[..., None, :], None if h is None else h[..., None, :, :]

        return sdf
    return lambda z, order: cls.canonical_pieces(key, params, z, order)


def descent_pieces(piece: Shape, smooth: bool) -> int:
    """How many pieces the descent sees for ``piece`` (1: a smooth shape)."""
    if isinstance(piece, Primitive):
        fn = canonical_evaluator(piece.batch_key, Primitive.stack_parameters([piece]), smooth)
        return fn(np.zeros((1, 3)), 1)[0].shape[-1]
    return piece.evaluate_pieces(np.zeros((1, 3)), 1)[0].shape[-1]


def _batch_key(shape: Shape) -> tuple | None:
    return shape.batch_key if isinstance(shape, Primitive) else None


class Kind(NamedTuple):
    """Adjacent shapes evaluated by one call."""

    columns: slice  # its slice of the batch's shapes
    evaluate: Evaluator
    n_pieces: int


class DescentShapes:
    """The shapes of a descent batch as one evaluation of their pieces.

    Attributes:
        evaluate: pieces at points z (..., Mg, 3), each in its shape's canonical frame
            (:data:`Evaluator`), padded to :attr:`n_pieces` with inert pieces (beta = -1, zero
            gradient: never active) when the kinds differ.
        n_pieces: the most pieces of any shape.
        bound_center: (Mg, 3) [m] bounding-sphere centres in the canonical frames.
        bound_radius: (Mg,) [m] their radii (inf: unbounded).
    """

    def __init__(self, shapes: Sequence[Shape], smooth: bool):
        kinds, bounds, start = [], [], 0
        while start < len(shapes):
            first = shapes[start]
            stop = start + 1
            if isinstance(first, Primitive):
                key = first.batch_key
                while stop < len(shapes) and _batch_key(shapes[stop]) == key:
                    stop += 1
                run = [s for s in shapes[start:stop] if isinstance(s, Primitive)]
                fn = canonical_evaluator(key, Primitive.stack_parameters(run), smooth)
                bounds += [x.canonical_bound() for x in run]
            else:  # a composite: evaluated in its own frame
                fn = first.evaluate_pieces
                bounds.append(first.bounding_sphere())
            n_pieces = fn(np.zeros((stop - start, 3)), 1)[0].shape[-1]
            kinds.append(Kind(slice(start, stop), fn, n_pieces))
            start = stop
        self.kinds = kinds
        self.n_pieces = max(k.n_pieces for k in kinds)
        self.evaluate: Evaluator = kinds[0].evaluate if len(kinds) == 1 else self._evaluate_kinds
        self.bound_center = np.array([c for c, _ in bounds])
        self.bound_radius = np.array([r for _, r in bounds])
        self.reset()

    def reset(self) -> None:
        """Drop the buffers of :meth:`_evaluate_kinds`."""
        self._buffers: dict[tuple, list] = {}

    def _evaluate_kinds(self, z: np.ndarray, order: int) -> Evaluation:
        """All kinds' pieces in shared arrays (z: (..., Mg, 3)), padded with inert pieces.
        Two buffer sets alternate per shape, so the pieces kept from the previous evaluation
        stay valid for one more."""
        key = (z.shape, order)
        sets = self._buffers.get(key)
        if sets is None:
            lead, n = z.shape[:-1], self.n_pieces

            def one_set() -> list:
                H = np.zeros((*lead, n, 3, 3)) if order >= 2 else None
                return [np.full((*lead, n), -1.0), np.zeros((*lead, n, 3)), H]

            sets = [one_set(), one_set(), 0]
            self._buffers[key] = sets
        k = sets[2] = 1 - sets[2]
        b, G, H = sets[k]
        for kind in self.kinds:
            sl, n = kind.columns, kind.n_pieces
            bk, Gk, Hk = kind.evaluate(z[..., sl, :], order)
            b[..., sl, :n] = bk
            G[..., sl, :n, :] = Gk
            if H is not None:
                H[..., sl, :n, :, :] = Hk
        return b, G, H
