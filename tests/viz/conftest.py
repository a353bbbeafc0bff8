"""Fixtures of the report tests: synthetic run directories (see synthetic_run.py)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from synthetic_run import write_synthetic_run


@pytest.fixture(scope="session")
def run3d(tmp_path_factory) -> Path:
    """A 3 s KR16 run in a room with a moving ball, a crate and a union-shaped lamp."""
    return write_synthetic_run(tmp_path_factory.mktemp("run3d"))


@pytest.fixture(scope="session")
def run_planar(tmp_path_factory) -> Path:
    """A 3 s planar-elbow run with a wall, a swinging box and a superellipse."""
    return write_synthetic_run(tmp_path_factory.mktemp("planar"), planar=True)


@pytest.fixture(scope="session")
def run_free(tmp_path_factory) -> Path:
    """A 2 s KR16 run without obstacles: the log has no avoidance keys."""
    return write_synthetic_run(tmp_path_factory.mktemp("free"), duration=2.0, obstacles=False)


@pytest.fixture(scope="session")
def reports(run3d, run_planar, run_free) -> dict[str, tuple[Path, float]]:
    """write_report on each synthetic run once: {name: (report path, seconds it took)}."""
    from escort.viz.report import write_report

    out = {}
    for name, run in (("3d", run3d), ("planar", run_planar), ("free", run_free)):
        t0 = time.perf_counter()
        path = write_report(run)
        out[name] = (path, time.perf_counter() - t0)
    return out


@pytest.fixture(scope="session")
def real_report(tmp_path_factory) -> Path:
    """The report of a real 2 s run of the flagship (7.5): escort.viz never imports the
    simulator; this test fixture does, to check the report on what the runner really writes."""
    from escort.sim.runner import run
    from escort.sim.scenario import FLAGSHIP, load_scenario
    from escort.viz.report import write_report

    out = tmp_path_factory.mktemp("real") / FLAGSHIP
    run(load_scenario(FLAGSHIP), out_dir=out, duration=2.0)
    return write_report(out)  # the report, though, must work on what the runner wrote
