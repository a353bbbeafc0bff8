"""Running a scenario: the control loop with its log and summary, and the run directory.

``run(scenario)`` simulates (:func:`simulate`: the :class:`~escort.sim.loop.Simulation`
stepped, judged and logged at every control step, with a progress bar for long runs),
writes the run directory (unless ``out_dir=False``) and returns a :class:`Result`. Ctrl-C
ends the run cleanly: the log and summary of what was simulated are still written. A
non-finite, diverging, over-speed or out-of-limits state stops the run, says where, and keeps
the log (:mod:`escort.sim.watchdog`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeRemainingColumn

from escort import run_dir as files
from escort.errors import SimulationError
from escort.sim import log as run_log
from escort.sim.loop import Simulation
from escort.sim.scenario import Scenario
from escort.sim.scene import scene_description
from escort.sim.summary import RunStats, summarize
from escort.sim.watchdog import DIVERGED_SPEED2, Watchdog

__all__ = ["DIVERGED_SPEED2", "Result", "Simulation", "run", "simulate", "write_files"]

_NOTHING_JUDGED = np.zeros((0, 0))


@dataclass
class Result:
    """A finished (or interrupted) run: its directory, summary and log arrays."""

    scenario: Scenario
    summary: dict
    log: dict[str, np.ndarray]
    run_dir: Path | None = None
    interrupted: bool = False
    stop_reason: str = ""
    scene: dict = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)


class _Progress:
    """A rich progress bar that appears only for runs longer than about a second; it stays
    on the terminal where the run ended (100 % for a complete run)."""

    def __init__(self, total: int, label: str, console: Console | None, enabled: bool) -> None:
        self.total, self.label = total, label
        self.console = console or Console(stderr=True)
        self.enabled = enabled and self.console.is_terminal
        self.bar: Progress | None = None
        self.task: TaskID | None = None
        self.start = time.perf_counter()

    def update(self, done: int, t: float) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            elapsed = time.perf_counter() - self.start
            if elapsed < 0.3 or elapsed / max(done, 1) * self.total < 1.0:
                return
            self.bar = Progress(
                TextColumn("[bold]{task.description}"),
                BarColumn(),
                TextColumn("{task.percentage:>3.0f}%  t = {task.fields[t]:.2f} s"),
                TimeRemainingColumn(),
                console=self.console,
            )
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=self.total, t=0.0)
        if self.task is not None:
            self.bar.update(self.task, completed=done, t=t, refresh=done >= self.total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def simulate(
    scenario: Scenario,
    *,
    quiet: bool = True,
    console: Console | None = None,
) -> Result:
    """Run the control loop in memory; see :func:`run` for the on-disk version."""
    sim = Simulation(scenario)
    n_steps = sim.n_steps
    log_rate = scenario.spec.output.log_rate_hz
    log_every = 1 if log_rate is None else max(1, round(1.0 / (log_rate * sim.dt)))
    n_samples = (n_steps - 1) // log_every + 2  # every log_every-th step, plus the last
    recorder, fields = run_log.recorder(run_log.Layout.of(sim), n_samples)
    camera = sim.camera
    stats = RunStats(
        n_steps + 1,
        sim.follower.nq,
        sim.world is not None,
        camera=camera is not None,
        push=camera is not None and camera.law is not None,
    )
    progress = _Progress(n_steps + 1, scenario.name, console, not quiet)
    watchdog = Watchdog(sim.follower, sim.q_f)
    stop_reason = ""
    wall_start = time.perf_counter()
    try:
        for k in range(n_steps + 1):
            tic = time.perf_counter()
            step = sim.step(k)
            us = (time.perf_counter() - tic) * 1e6
            t = step.t
            if not math.isfinite(float(step.tau @ step.tau)):
                stats.nan_steps += 1
                raise SimulationError(f"non-finite follower torque at t = {t:.4f} s (step {k})")
            clearance = sim.judge(step)
            sight = sim.see(step)
            stats.add(k, sim, step, clearance, us, sight)
            if k % log_every == 0 or k == n_steps:
                world = sim.world
                obstacles = [] if world is None else [o.state(t) for o in world.environment]
                judged = _NOTHING_JUDGED if clearance is None else clearance
                sample = run_log.Sample(sim, k, step, judged, obstacles, us, sight)
                recorder.append(run_log.row(fields, sample))
            stats.done = k + 1
            if k == n_steps:
                progress.update(k + 1, t)  # every step done: the bar ends at 100 %
                break
            with np.errstate(over="ignore", invalid="ignore"):  # the watchdog judges
                sim.advance(step)
            try:
                watchdog.check(sim.q_f, sim.dq_f, t + sim.dt, k)
            except SimulationError:
                if not np.all(np.isfinite(sim.dq_f)) or not np.all(np.isfinite(sim.q_f)):
                    stats.nan_steps += 1
                raise
            if k % 200 == 0:
                progress.update(k + 1, t)
    except KeyboardInterrupt:
        stop_reason = "interrupted (Ctrl-C)"
    except SimulationError as exc:
        stop_reason = str(exc)
    finally:
        progress.close()
    wall = time.perf_counter() - wall_start
    log = run_log.finish(recorder.trimmed())
    summary = summarize(sim, stats, log, wall, stop_reason)
    return Result(
        scenario,
        summary,
        log,
        interrupted=bool(stop_reason),
        stop_reason=stop_reason,
        scene=scene_description(sim),
    )


def default_run_dir(scenario: Scenario) -> Path:
    return Path("runs") / scenario.path.stem


def write_files(result: Result, directory: Path) -> None:
    """The files of a run (docs/log-format.md) into ``directory``: the scenario as run, the
    scene, the log and the summary."""
    files.write_atomic(directory / "scenario.toml", result.scenario.source.text)
    files.save_json(directory / "scene.json", result.scene)
    files.save_npz(directory / "log.npz", result.log)
    files.save_json(directory / "summary.json", result.summary)


def marker(result: Result) -> dict:
    """What the run directory's marker records (docs/log-format.md)."""
    from escort import __version__

    return {
        "escort": __version__,
        "scenario": result.scenario.name,
        "stop_reason": result.stop_reason,
    }


def run(
    scenario: Scenario,
    *,
    out_dir: Path | str | bool | None = None,
    force: bool = False,
    duration: float | None = None,
    seed: int | None = None,
    quiet: bool = True,
    console: Console | None = None,
) -> Result:
    """Simulate ``scenario`` and write its run directory (``out_dir``; default
    ``runs/<scenario-stem>/``; ``False`` writes nothing) under the contract of
    :mod:`escort.run_dir` (checked before the first step; ``force`` replaces a directory
    escort did not write). ``duration`` [s] and ``seed`` override the file's values (the
    scenario written to the run directory carries them).
    """
    if duration is not None or seed is not None:
        scenario = scenario.with_overrides(duration=duration, seed=seed)
    if out_dir is False:
        return simulate(scenario, quiet=quiet, console=console)
    path = default_run_dir(scenario) if out_dir is None or out_dir is True else Path(out_dir)
    directory = files.RunDirectory(path, force=force)
    directory.check()
    with directory.locked():
        result = simulate(scenario, quiet=quiet, console=console)
        written = directory.write(
            lambda d: write_files(result, d), complete=not result.interrupted, marker=marker(result)
        )
    result.run_dir = written
    result.files = sorted(written.iterdir())
    return result
