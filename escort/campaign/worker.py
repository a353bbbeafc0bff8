"""One scene of a campaign, run from its text: the Dask task, isolated and timed out.

:func:`run_scene` takes a :class:`SceneTask` (the scenario text, the files beside it, its
parameters) and returns a small JSON-able record (escort.campaign.outcome): whatever
happens, a record, never an exception. The scene runs in a forked child process (POSIX),
so a scene that hangs is killed at ``timeout_s`` (status ``timeout``) and one that crashes
the interpreter is recorded as ``crashed`` with its exit signal, while the worker goes on.

The child loads the scenario with escort's public loader (a refusal is ``rejected``), runs
it with :func:`escort.sim.runner.simulate` logging every control step (the outcome's
metrics need them), and, when the scene failed or ``keep`` says so, writes its run
directory (log at the scene's own rate, summary, scene, report) into ``runs_dir`` under
escort's run-directory contract (escort.run_dir): the same files ``escort run FILE``
writes, since the simulation is deterministic.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import select
import signal
import socket
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from escort.robots.model import Robot
    from escort.sim.runner import Result
    from escort.sim.scenario import Scenario

__all__ = ["SceneTask", "decimate", "run_scene", "with_log_rate"]

#: Summary keys that measure the machine, not the simulation: left out when results are
#: compared across runs (escort.campaign.results).
TIMING_KEYS = ("control_step_us", "real_time_factor", "wall_time_s")


@dataclass(frozen=True)
class SceneTask:
    """What a worker needs for one scene: its file ``stem``, scenario ``text`` and extra
    ``files`` (name -> text, e.g. a CSV trajectory), its ``params``, the ``timeout_s`` [s]
    of its wall time, ``keep`` (``"failures"``, ``"always"`` or ``"never"``: when to write
    its run directory) and ``runs_dir``, where run directories go (it must exist where the
    worker runs)."""

    stem: str
    text: str
    files: dict[str, str] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    timeout_s: float = 600.0
    keep: str = "failures"
    runs_dir: str | None = None


def with_log_rate(text: str, rate_hz: float) -> str:
    """The scenario text with ``[output] log_rate_hz = rate_hz`` (set, or added)."""
    from escort.sim.scenario import locate

    lines = text.splitlines()
    entry = f"log_rate_hz = {float(rate_hz)!r}"
    line, header = locate(text, ["output", "log_rate_hz"]), locate(text, ["output"])
    if line is not None and line != header:
        lines[line - 1] = entry
    elif header is not None:
        lines.insert(header, entry)
    else:
        lines += ["", "[output]", entry]
    return "\n".join(lines) + "\n"


def decimate(
    log: dict[str, np.ndarray], dt: float, log_every: int, n_steps: int
) -> dict[str, np.ndarray]:
    """The samples of a log taken at every step that a run logging every ``log_every``-th
    step keeps (steps k with k % log_every == 0, and the last step n_steps)."""
    k = np.round(log["t"] / dt).astype(int)
    keep = (k % log_every == 0) | (k == n_steps)
    return {key: value[keep] for key, value in log.items()}


def _log_every(scenario: Scenario) -> int:
    rate = scenario.spec.output.log_rate_hz
    dt = scenario.spec.scenario.dt
    return 1 if rate is None else max(1, round(1.0 / (rate * dt)))


def _as_written(result: Result, original: Scenario) -> Result:
    """The result as ``escort run`` of the original scenario writes it: its log at the
    file's rate, and the summary's two log-derived minima over those samples."""
    dt = original.spec.scenario.dt
    n_steps = round(original.spec.scenario.duration / dt)
    log = decimate(result.log, dt, _log_every(original), n_steps)
    summary = dict(result.summary)
    if "det_j" in log and summary.get("min_det_j") is not None:
        summary["min_det_j"] = float(np.min(np.abs(log["det_j"])))
    if len(log.get("manipulability", ())):
        summary["min_manipulability"] = float(np.min(log["manipulability"]))
    return dataclasses.replace(result, scenario=original, log=log, summary=summary)


def _write_run(result: Result, target: Path) -> str:
    """The run directory of ``result`` (escort's contract), with its report."""
    from escort.run_dir import RunDirectory
    from escort.sim.runner import marker, write_files
    from escort.viz.report import write_report

    directory = RunDirectory(target, force=False)
    directory.check()

    def fill(staging: Path) -> None:
        write_files(result, staging)
        write_report(staging, shown_as=str(target))

    with directory.locked():
        written = directory.write(fill, complete=not result.interrupted, marker=marker(result))
    return str(written)


def _rated_speed(follower: Robot) -> np.ndarray | None:
    v = np.asarray(follower.velocity_limit, float)
    return v if np.all(np.isfinite(v) & (v > 0)) else None


def _simulate(task: SceneTask, directory: Path) -> dict[str, Any]:
    """The child's work: load, simulate at every step, classify, keep the run if asked."""
    from escort.campaign.outcome import outcome
    from escort.errors import ScenarioError
    from escort.sim.runner import simulate
    from escort.sim.scenario import load_scenario

    for name, content in task.files.items():
        (directory / name).write_text(content)
    path = directory / f"{task.stem}.toml"
    path.write_text(task.text)
    try:  # simulate() raises ScenarioError only before its first step (build, pre-flight)
        original = load_scenario(path)
        dense = load_scenario(path, text=with_log_rate(task.text, 1.0 / original.spec.scenario.dt))
        result = simulate(dense)
    except ScenarioError as exc:
        return {"status": "rejected", "categories": ["loader rejection"], "error": str(exc)}
    sim_follower = _follower(dense)
    av = dense.spec.avoidance
    record = outcome(
        result,
        self_pairs=sim_follower.self_collision_pairs,
        rated_speed=_rated_speed(sim_follower),
        repulsion_cap=None if av is None else av.max_force,
    )
    written = _as_written(result, original)
    record["summary"] = written.summary
    record["stop_reason"] = result.stop_reason
    failed = record["status"] != "ok"
    if task.keep == "always" or (task.keep == "failures" and failed):
        record["run_dir"] = _keep(task, written)
    return record


def _follower(scenario: Scenario) -> Robot:
    from escort.sim.build import build_robot

    return build_robot(scenario, "follower")


def _keep(task: SceneTask, result: Result) -> str | None:
    """Write the run directory if ``runs_dir`` is visible here; its path, or None."""
    if task.runs_dir is None or not Path(task.runs_dir).is_dir():
        return None
    return _write_run(result, Path(task.runs_dir) / task.stem)


def _jsonable(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value)}")


def _clean(value: object) -> object:
    """JSON without NaN or inf (they become null)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def _child(task: SceneTask, fd: int) -> None:
    """In the forked child: run, write the record as JSON to ``fd``, exit."""
    try:
        with tempfile.TemporaryDirectory(prefix="escort-campaign-") as tmp:
            record = _simulate(task, Path(tmp))
    except BaseException:  # everything becomes a record
        record = {"status": "crashed", "categories": ["crash"], "error": traceback.format_exc()}
    data = json.dumps(_clean(json.loads(json.dumps(record, default=_jsonable)))).encode()
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]
    os.close(fd)


def _wait(pid: int, fd: int, timeout_s: float) -> tuple[bytes, int | None, bool]:
    """Read the child's output until EOF or the deadline; (data, exit status, timed out)."""
    chunks: list[bytes] = []
    deadline = time.monotonic() + timeout_s
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            return b"".join(chunks), None, True
        ready, _, _ = select.select([fd], [], [], min(remaining, 1.0))
        if ready:
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    _, status = os.waitpid(pid, 0)
    return b"".join(chunks), status, False


_warmed = False


def _warm_once() -> None:
    """Load the compiled kernels in this process before its first fork (escort.compiled.warm):
    every child inherits them instead of loading them from disk (0.2-0.4 s a scene). A
    failure here only means the children load them themselves."""
    global _warmed
    if _warmed:
        return
    _warmed = True
    try:
        from escort import compiled

        compiled.warm()
    except Exception:  # the scene's own run reports any real problem
        pass


def run_scene(task: SceneTask) -> dict[str, Any]:
    """Run one scene (module docstring): the record, with ``stem``, ``params``, ``host``,
    ``code`` (escort.provenance.source_digest of the worker's escort) and ``wall_s`` [s]."""
    from escort.provenance import source_digest

    _warm_once()
    start = time.perf_counter()
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        os.close(read_fd)
        try:
            _child(task, write_fd)
        finally:
            os._exit(0)
    os.close(write_fd)
    try:
        data, status, timed_out = _wait(pid, read_fd, task.timeout_s)
    finally:
        os.close(read_fd)
    if timed_out:
        record = {
            "status": "timeout",
            "categories": ["timeout"],
            "error": f"killed after {task.timeout_s:g} s of wall time",
        }
    else:
        try:
            record = json.loads(data)
        except ValueError:
            how = "no record"
            if status is not None and os.WIFSIGNALED(status):
                how = f"signal {os.WTERMSIG(status)}"
            record = {"status": "crashed", "categories": ["crash"], "error": f"worker child: {how}"}
    return {
        "stem": task.stem,
        "params": task.params,
        **record,
        "host": socket.gethostname(),
        "code": source_digest(),
        "wall_s": time.perf_counter() - start,
    }
