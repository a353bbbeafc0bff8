"""The compiled fast path of the control step: one switch and one decorator.

The control step spends most of its time in the price of a numpy or Python call (about a
microsecond each, hundreds per step), not in arithmetic. Its hot stages therefore have a
second implementation: numba kernels (nopython, compiled on their first call and cached on
disk beside their module, docs/performance.md). The readable numpy implementation stays the
reference and the one source of truth for the mathematics; tests run both paths on the same
states and require them to agree to 1e-10 (tests/test_compiled.py).

Which path a stage takes is decided when the stage is built, by :func:`active`:

- ``ESCORT_COMPILED=0`` in the environment turns the fast path off for the whole process
  (any other value, or none, leaves it on);
- :func:`reference_path` turns it off inside a ``with`` block (what the agreement tests use
  to build a reference twin of a simulation).

Kernels are written with :data:`kernel` (``numba.njit`` with caching on and the numpy error
model, no fastmath, so that they compute what the reference computes, in the same order
where it matters).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar, cast

import numba

__all__ = ["active", "helper", "kernel", "reference_path"]

F = TypeVar("F", bound=Callable[..., Any])

_ENV = "ESCORT_COMPILED"
_off_depth = 0


def active() -> bool:
    """Whether a stage built now takes the compiled fast path."""
    return _off_depth == 0 and os.environ.get(_ENV, "1").strip() != "0"


@contextmanager
def reference_path() -> Iterator[None]:
    """Build stages on the readable reference path inside the block (nestable)."""
    global _off_depth
    _off_depth += 1
    try:
        yield
    finally:
        _off_depth -= 1


def kernel(fn: F) -> F:
    """Compile ``fn`` as a cached nopython kernel (lazily, at its first call)."""
    return cast(F, numba.njit(cache=True, error_model="numpy", fastmath=False)(fn))


def helper(fn: F) -> F:
    """A kernel's helper, inlined into every kernel that calls it (numba's IR inlining)
    rather than compiled as a function of its own: the cold start pays for one compilation
    per kernel, not one per helper and signature."""
    return cast(F, numba.njit(inline="always", error_model="numpy", fastmath=False)(fn))


#: what :func:`warm` runs: the flagship (whole robot, leader links, self pairs, balls,
#: walls) with the field law and with the barrier QP, and a UR5 and a Panda follower
WARM_SCENES = (
    ("7.5-moving-spheres-elbow-up", "field"),
    ("7.5-moving-spheres-elbow-up", "cbf_qp"),
    ("ur5-saturated-ttc", "field"),
    ("panda-escape-at-rated-speed", "field"),
)


def warm() -> float:
    """Load (or compile, with an empty cache) the kernels a typical run calls, by running a
    few steps of :data:`WARM_SCENES` in this process; returns the seconds it took. A process
    that forks a run per scene (a campaign worker) calls it once before its first fork, so
    that its children inherit the machine code instead of loading it from disk each."""
    import time

    from escort.experiments.compare import with_method
    from escort.sim.runner import simulate
    from escort.sim.scenario import load_scenario

    start = time.perf_counter()
    if active():
        for name, method in WARM_SCENES:
            scenario = with_method(load_scenario(name), method)
            if not isinstance(scenario, str):
                simulate(scenario.with_overrides(duration=0.01))
    return time.perf_counter() - start
