"""Agreement of two computations of the same outputs (the compiled path against the
reference, escort.compiled): every number, found by walking NamedTuples, objects, lists and
arrays, to 1e-10 relative to the size of the quantity (at least 1, so that quantities near
zero are held to 1e-10 absolute); non-finite entries must be the same. Timings (names
ending in ``_us``) are not outputs."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

TOL = 1e-10


def numeric_leaves(value: object, path: str = "step") -> Iterator[tuple[str, np.ndarray]]:
    """Every number in a step's output, by its attribute path (callables are skipped)."""
    if value is None or (callable(value) and not isinstance(value, np.ndarray)):
        return
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fiub":
            yield path, np.asarray(value, dtype=float)
        return
    if isinstance(value, bool | int | float | np.number):
        yield path, np.asarray(float(value))
        return
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # NamedTuple
        for name in value._fields:
            yield from numeric_leaves(getattr(value, name), f"{path}.{name}")
        return
    if isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from numeric_leaves(item, f"{path}[{i}]")
        return
    if hasattr(value, "__dict__") or hasattr(value, "__slots__"):
        names = list(getattr(value, "__dict__", {})) or list(getattr(value, "__slots__", ()))
        for name in names:
            if not name.startswith("_"):
                yield from numeric_leaves(getattr(value, name, None), f"{path}.{name}")


def disagreements(
    fast: object, reference: object, conditioning: dict[str, float] | None = None
) -> list[str]:
    """The outputs where the two differ by more than :data:`TOL` (relative), times the
    ``conditioning`` given for an output: the condition number of an output that amplifies
    its inputs' rounding (a direction normalized from a small difference of large terms)."""
    out = []
    ref_leaves = dict(numeric_leaves(reference))
    fast_leaves = dict(numeric_leaves(fast))
    if ref_leaves.keys() != fast_leaves.keys():
        out.append(f"different outputs: {sorted(ref_leaves.keys() ^ fast_leaves.keys())}")
    for key in ref_leaves.keys() & fast_leaves.keys():
        if key.endswith("_us"):
            continue
        a, b = ref_leaves[key], fast_leaves[key]
        if a.shape != b.shape:
            out.append(f"{key}: shape {b.shape} != {a.shape}")
            continue
        finite = np.isfinite(a)
        if not np.array_equal(finite, np.isfinite(b)) or not np.array_equal(
            a[~finite], b[~finite], equal_nan=True
        ):
            out.append(f"{key}: non-finite entries differ")
            continue
        if not finite.any():
            continue
        scale = max(1.0, float(np.max(np.abs(a[finite]))))
        scale *= (conditioning or {}).get(key, 1.0)
        err = float(np.max(np.abs(a[finite] - b[finite])))
        if err > TOL * scale:
            out.append(f"{key}: {err:.3g} > {TOL:g} x {scale:.3g}")
    return sorted(out)
