"""Time series in memory -> ``log.npz``; summary metrics -> ``summary.json`` (docs/log-format.md).

The recorder preallocates one row per logged sample, so recording a sample is one
concatenation and one write. Per-step scalars that feed the summary (error norms,
control time) are kept at the full control rate whatever the log rate.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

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

    def append(self, parts) -> None:
        self.buffer[self.n] = np.concatenate(parts)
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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomic(path: Path, write) -> None:
    """Call ``write(tmp_path)`` then rename the temporary file to ``path``.

    The file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_log(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write ``log.npz`` atomically (uncompressed: fast to write and to memory-map)."""

    def write(tmp: Path) -> None:
        with tmp.open("wb") as fh:
            np.savez(fh, **arrays)

    write_atomic(path, write)


def save_json(path: Path, data: dict) -> None:
    write_atomic(
        path, lambda tmp: tmp.write_text(json.dumps(data, indent=2, default=_jsonable) + "\n")
    )


def save_text(path: Path, text: str) -> None:
    write_atomic(path, lambda tmp: tmp.write_text(text))


def _jsonable(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value)}")


def summarize_errors(t: np.ndarray, values: np.ndarray, last: float = 1.0) -> tuple[float, float]:
    """(RMS over all steps, mean over the last ``last`` seconds) of per-step values."""
    if len(values) == 0:
        return float("nan"), float("nan")
    rms = float(np.sqrt(np.mean(values**2)))
    final = float(np.mean(values[t >= t[-1] - last + 1e-12]))
    return rms, final
