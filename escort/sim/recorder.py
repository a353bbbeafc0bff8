"""Time series in memory -> ``log.npz``; summary metrics -> ``summary.json`` (docs/log-format.md).

The recorder preallocates one row per logged sample, so recording a sample is one
concatenation and one write. Per-step scalars that feed the summary (error norms,
control time) are kept at the full control rate whatever the log rate.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np


class Recorder:
    """Preallocated log rows; ``fields`` maps key -> per-sample shape.

    Samples are stored as rows of one float buffer (one write per sample); ``trimmed()``
    returns per-key views reshaped to ``(n, *shape)``, booleans for ``bool_fields``.
    ``append(parts)`` takes one 1-D array or sequence per field, in field order.
    """

    def __init__(
        self, n_samples: int, fields: dict[str, tuple[int, ...]], bool_fields: Iterable[str] = ()
    ):
        self.fields = dict(fields)
        self.bools = set(bool_fields)
        self.slices: dict[str, slice] = {}
        offset = 0
        for key, shape in self.fields.items():
            size = int(np.prod(shape, dtype=int))
            self.slices[key] = slice(offset, offset + size)
            offset += size
        self.buffer = np.zeros((n_samples, offset))
        self.n = 0

    def append(self, parts: list) -> None:
        np.concatenate(parts, out=self.buffer[self.n])  # straight into the row
        self.n += 1

    def trimmed(self) -> dict[str, np.ndarray]:
        """Per-key arrays (n, *shape) of the samples recorded so far."""
        rows = self.buffer[: self.n]
        out = {}
        for key, shape in self.fields.items():
            column = rows[:, self.slices[key]].reshape(self.n, *shape)
            out[key] = column.astype(bool) if key in self.bools else column.copy()
        return out


def continuous_quaternions(q: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions have q_k . q_{k-1} >= 0."""
    if len(q) < 2:
        return q
    q = q.copy()
    dots = np.sum(q[1:] * q[:-1], axis=-1)
    flips = np.cumsum(dots < 0, axis=0) % 2  # parity of sign changes so far
    sign = np.concatenate([np.ones((1, *flips.shape[1:])), 1.0 - 2.0 * flips], axis=0)
    return q * sign[..., None]
