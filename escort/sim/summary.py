"""The summary of a run, ``summary.json`` (docs/log-format.md), from every control step.

:class:`RunStats` keeps the per-step values the summary needs at the full control rate,
whatever the log rate; :func:`summarize` turns them into the documented dictionary. Every
clearance figure is the exact judge's, never the controller's estimate; the estimator's
error against the judge is reported beside them.
"""

from __future__ import annotations

import math

import numpy as np

from escort import compiled
from escort.control.avoidance import AvoidanceOutput
from escort.control.cbf_qp import FALLBACK, SOLVED
from escort.sensing.contacts import Sensed
from escort.sensing.sight import Sight
from escort.sensing.world import World
from escort.sim import _summary_kernels as kernels
from escort.sim.loop import Simulation, Step
from escort.sim.view_stats import ViewStats, view_summary

__all__ = ["RunStats", "summarize", "summarize_errors"]


def summarize_errors(t: np.ndarray, values: np.ndarray, last: float = 1.0) -> tuple[float, float]:
    """(RMS over all steps, mean over the last ``last`` seconds) of per-step values."""
    if len(values) == 0:
        return float("nan"), float("nan")
    rms = float(np.sqrt(np.mean(values**2)))
    final = float(np.mean(values[t >= t[-1] - last + 1e-12]))
    return rms, final


class RunStats:
    """Per-step values kept at the full control rate for the summary, whatever the log rate."""

    def __init__(
        self, n_steps: int, nq: int, avoidance: bool, camera: bool = False, push: bool = False
    ) -> None:
        self.position_error = np.zeros((n_steps, 3))  # e [m]
        self.orientation_error = np.zeros(n_steps)  # geodesic angle [rad]
        self.step_us = np.zeros(n_steps)  # control computation [µs]
        self.tau = np.zeros((n_steps, nq))  # applied follower torque [N m]
        self.saturated = np.zeros(n_steps, dtype=bool)
        self.avoidance = avoidance
        if avoidance:
            self.min_clearance = np.full(n_steps, np.inf)  # exact, pairs that can change [m]
            self.static_clearance = np.full(n_steps, np.inf)  # exact, pairs that cannot [m]
            self.min_any = np.full(n_steps, np.inf)  # exact, every judged pair [m]
            self.projected_error = np.zeros((n_steps, 3))  # P e [m]
            self.repulsion = np.zeros(n_steps)  # |W| [m/s^2, rad/s^2]
            self.estimator_errors: list[np.ndarray] = []  # |estimated - exact| of active pairs
        self.qp_status = np.zeros(n_steps, dtype=np.int8)  # the barrier QP's (cbf_qp)
        self.barrier_slack = np.zeros(n_steps)  # its largest slack
        self.barrier_qp = False
        #: the camera's per-step values (escort.sim.view_stats), with a [camera]
        self.view = ViewStats(n_steps, push) if camera else None
        self.nan_steps = 0
        self.done = 0  # steps completed
        self._fast = compiled.active()  # the avoidance record in kernels (_summary_kernels)
        self._columns: np.ndarray | None = None  # the judge's columns the estimator measures

    def add(
        self,
        k: int,
        sim: Simulation,
        step: Step,
        clearance: np.ndarray | None,
        us: float,
        sight: Sight | None = None,
    ) -> None:
        """Record step ``k`` (its exact ``clearance``, control time ``us`` [µs] and the
        camera's ``sight``)."""
        error = step.error
        if self.view is not None and sight is not None and sim.camera is not None:
            reference_camera = sim.camera.camera.pose(step.nominal_reference.T)
            push = None if step.clear_view is None else step.clear_view.W
            self.view.add(k, sight, reference_camera[:3, 3], push)
        self.position_error[k] = error.e
        if error.orientation is not None:
            self.orientation_error[k] = error.orientation.angle
        self.step_us[k] = us
        self.tau[k] = step.tau
        self.saturated[k] = step.saturated.any()
        if step.barrier is not None:
            self.barrier_qp = True
            self.qp_status[k] = step.barrier.status
            self.barrier_slack[k] = step.barrier.slack
        avoidance, sensed, world = step.avoidance, step.sensed, sim.world
        if avoidance is None or sensed is None or world is None or clearance is None:
            return
        Kf = sim.follower.n_capsules
        if self._fast:
            self._add_avoidance(k, sim, avoidance, sensed, world, error.e, clearance, Kf)
            return
        if clearance.size and sim.avoidance is not None:
            static = sim.avoidance.judge.static
            self.min_clearance[k] = np.where(static, np.inf, clearance).min()
            self.static_clearance[k] = np.where(static, clearance, np.inf).min()
            self.min_any[k] = clearance.min()
        self.projected_error[k] = avoidance.projector @ error.e
        W = avoidance.W
        self.repulsion[k] = math.sqrt(float(W @ W))
        if sensed.active.any():
            self.estimator_errors.append(_estimator_error(world, Kf, sensed, clearance))

    def _add_avoidance(
        self,
        k: int,
        sim: Simulation,
        avoidance: AvoidanceOutput,
        sensed: Sensed,
        world: World,
        e: np.ndarray,
        clearance: np.ndarray,
        Kf: int,
    ) -> None:
        """The avoidance part of :meth:`add` on the compiled path: the same record."""
        if self._columns is None:
            self._columns = np.array(_estimator_columns(world, clearance.shape[1]), dtype=np.int64)
        rows = clearance[:Kf] if world.bodies.whole_robot else clearance[Kf:]
        assert sim.avoidance is not None  # the world is the avoidance's
        static = sim.avoidance.judge.static
        dynamic, fixed, every, active, errors = kernels.avoidance_record(
            clearance, static, rows, self._columns, sensed.active, sensed.pairs.distance
        )
        if clearance.size:
            self.min_clearance[k], self.static_clearance[k], self.min_any[k] = dynamic, fixed, every
        self.projected_error[k] = avoidance.projector @ e
        W = avoidance.W
        self.repulsion[k] = math.sqrt(float(W @ W))
        if active:
            self.estimator_errors.append(errors)


def _estimator_columns(world: World, n_columns: int) -> list[int]:
    """The judge's columns the controller measures, in its column order: the obstacles,
    then the leader's capsules when the judge has them."""
    M = world.n_obstacles
    cols = list(range(M))
    if world.Kl and n_columns > M:
        cols += [M + k for k in range(world.Kl)]
    return cols


def _estimator_error(world: World, Kf: int, sensed: Sensed, clearance: np.ndarray) -> np.ndarray:
    """|measured - exact| of the pairs the controller measured within range, pair by pair (the
    tool sphere's row of the judge for end-effector-only avoidance)."""
    rows = clearance[:Kf] if world.bodies.whole_robot else clearance[Kf:]
    cols = _estimator_columns(world, rows.shape[1])
    active = sensed.active[:, : len(cols)] & np.isfinite(rows[:, cols])
    est = sensed.pairs.distance[:, : len(cols)][active]
    return np.abs(est - rows[:, cols][active])


def summarize(sim: Simulation, stats: RunStats, log: dict, wall: float, stop_reason: str) -> dict:
    """summary.json (docs/log-format.md)."""
    n = stats.done
    t = np.arange(n) * sim.dt
    sim_time = float(t[-1]) if n else 0.0
    rms_p, final_p = summarize_errors(t, np.linalg.norm(stats.position_error[:n], axis=1))
    rms_o, final_o = summarize_errors(t, stats.orientation_error[:n])
    step_us = stats.step_us[:n]
    det = np.abs(log["det_j"]) if "det_j" in log else np.zeros(0)
    manipulability = log["manipulability"]
    return (
        {
            "scenario": sim.scenario.name,
            "steps": int(n),
            "duration_s": sim_time,
            "dt_s": float(sim.dt),
            "interrupted": bool(stop_reason),
            "stop_reason": stop_reason,
            "nan_steps": int(stats.nan_steps),
            "rms_position_error_m": rms_p,
            "final_position_error_m": final_p,
            "rms_orientation_error_rad": rms_o,
            "final_orientation_error_rad": final_o,
            "max_torque_nm": float(np.max(np.abs(stats.tau[:n]))) if n else float("nan"),
            "rms_torque_nm": float(np.sqrt(np.mean(stats.tau[:n] ** 2))) if n else float("nan"),
            "saturated_steps": int(np.count_nonzero(stats.saturated[:n])),
            "min_det_j": float(np.min(det)) if len(det) else None,
            "min_manipulability": float(np.min(manipulability)) if len(manipulability) else None,
            "control_step_us": {
                "median": float(np.median(step_us)) if n else float("nan"),
                "p99": float(np.percentile(step_us, 99)) if n else float("nan"),
            },
            "real_time_factor": sim_time / wall if wall > 0 else float("nan"),
            "wall_time_s": float(wall),
        }
        | _start_summary(sim)
        | (_avoidance_summary(stats, t) if stats.avoidance else {})
        | (_barrier_summary(stats, n) if stats.barrier_qp else {})
        | (view_summary(stats.view, n, sim.dt) if stats.view is not None else {})
    )


def _barrier_summary(stats: RunStats, n: int) -> dict:
    """What the barrier QP (``[avoidance] method = "cbf_qp"``) did over the run."""
    status = stats.qp_status[:n]
    return {
        "barrier_slack_steps": int(np.count_nonzero(stats.barrier_slack[:n] > 0.0)),
        "qp_solved_steps": int(np.count_nonzero(status == SOLVED)),
        "qp_fallback_steps": int(np.count_nonzero(status == FALLBACK)),
    }


def _start_summary(sim: Simulation) -> dict:
    """What the run was allowed to start with (escort.sim.preflight), if anything."""
    out = {}
    if sim.start.contacts:
        out["initial_contacts"] = list(sim.start.contacts)
    if sim.start.outside_limits:
        out["initial_outside_limits"] = list(sim.start.outside_limits)
    return out


def _avoidance_summary(stats: RunStats, t: np.ndarray) -> dict:
    n = len(t)
    clearance = stats.min_clearance[:n]
    static = stats.static_clearance[:n]
    projected = np.linalg.norm(stats.projected_error[:n], axis=1)
    rms_pp, final_pp = summarize_errors(t, projected)
    errors = np.concatenate(stats.estimator_errors) if stats.estimator_errors else np.zeros(0)
    return {
        "min_clearance_m": float(clearance.min()) if n else float("nan"),
        "static_min_clearance_m": float(static.min()) if n and np.isfinite(static).any() else None,
        "collision_steps": int(np.count_nonzero(stats.min_any[:n] <= 0.0)),
        "estimator_error_m": {
            "median": float(np.median(errors)) if len(errors) else 0.0,
            "p99": float(np.percentile(errors, 99)) if len(errors) else 0.0,
            "max": float(errors.max()) if len(errors) else 0.0,
        },
        "rms_projected_position_error_m": rms_pp,
        "final_projected_position_error_m": final_pp,
        "max_repulsive_force": float(stats.repulsion[:n].max()) if n else 0.0,
    }
