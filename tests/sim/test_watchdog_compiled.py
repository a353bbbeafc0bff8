"""The watchdog's fast path (one kernel passes a state, escort.compiled) against its
reference: the same verdict, the same message and the same exemptions, step after step."""

from __future__ import annotations

import numpy as np
import pytest

from escort import compiled
from escort.errors import SimulationError
from escort.robots import kr16
from escort.sim.watchdog import DIVERGED_SPEED2, LIMIT_MARGIN, Watchdog


def verdict(watchdog: Watchdog, q: np.ndarray, dq: np.ndarray) -> str:
    try:
        watchdog.check(q, dq, 0.5, 500)
    except SimulationError as exc:
        return str(exc)
    return ""


def states(robot, rng):
    lo, hi, speed = robot.lower, robot.upper, robot.velocity_limit
    mid = 0.5 * (lo + hi)
    yield mid, np.zeros(robot.nq)
    for _ in range(200):
        q = rng.uniform(lo - 0.05, hi + 0.05)
        dq = rng.uniform(-2.2, 2.2, robot.nq) * speed
        yield q, dq
    for bad in (np.nan, np.inf, -np.inf):
        q = mid.copy()
        q[2] = bad
        yield q, np.zeros(robot.nq)
        yield mid, np.full(robot.nq, bad)
    yield mid, np.full(robot.nq, np.sqrt(DIVERGED_SPEED2 / robot.nq))  # on the threshold
    yield mid, np.full(robot.nq, 1.0001 * np.sqrt(DIVERGED_SPEED2 / robot.nq))
    yield mid, 1.9999 * speed  # just under the over-speed factor
    yield hi + 0.999 * LIMIT_MARGIN, np.zeros(robot.nq)  # within the margin
    yield lo - 1.001 * LIMIT_MARGIN, np.zeros(robot.nq)


@pytest.mark.parametrize("start", ["inside", "outside"])
def test_both_paths_give_the_same_verdicts(start):
    robot = kr16()
    q0 = 0.5 * (robot.lower + robot.upper)
    if start == "outside":  # two joints exempt until they are back inside
        q0[[1, 4]] = robot.upper[[1, 4]] + 0.2
    fast = Watchdog(robot, q0)
    with compiled.reference_path():
        reference = Watchdog(robot, q0)
    assert fast._fast
    assert not reference._fast
    rng = np.random.default_rng(11)
    verdicts = []
    for q, dq in states(robot, rng):
        expected = verdict(reference, q, dq)
        assert verdict(fast, q, dq) == expected
        assert np.array_equal(fast.exempt, reference.exempt)
        verdicts.append(expected)
    assert "" in verdicts
    assert any("left its limits" in v for v in verdicts)
    assert any("control lost" in v for v in verdicts)
    assert any("non-finite" in v for v in verdicts)
    assert any("diverging" in v for v in verdicts)
