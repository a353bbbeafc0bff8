"""Clear view, measured: does a clear viewpoint exist, and did the camera have one?

``python -m escort.experiments.clear_view [NAME ...] [--rate 10] [--out runs/clear-view]``
runs the shipped ``clear-view`` scenes (each with the line-of-sight term on, ``NAME``, and
off, ``NAME-off``) and prints one markdown table: the clear-view fraction, the longest
occlusion and the RMS viewpoint error with and without the term, the smallest collision
clearance, and the same fractions over the samples where a clear viewpoint exists.

**Does a clear viewpoint exist?** (:class:`ViewpointSearch`) At a time t, with the leader
where the run's log has it, a viewpoint is a camera position c = p + s u on the look-at
sphere around the first target p: u within ``max_angle_deg`` of the nominal viewing
direction, s within ``band`` of the nominal standoff, on a grid (``angle_step_deg``,
``standoff_step``), the camera looking at p (the look-at frame, x horizontal). It is *clear
and collision-free* when the follower can stand there: an inverse-kinematics solution
within the joint limits whose capsules clear every obstacle, every leader capsule and each
other (its self pairs), and from which every target's line of sight is clear
(:class:`~escort.sensing.sight.SightLines`, so the follower's own links count at that
configuration). Candidates are tried nearest the nominal camera position first, so the first
that passes is also the smallest deviation any controller needed to see the target then (on
the grid; dynamics can only add to it). Reachability in time is not asked: this is an
instantaneous, static criterion.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from escort.control.objective import LookAt, look_frame
from escort.errors import ControlError
from escort.geometry.segment import segment_segment
from escort.sensing.judge import ClearanceJudge
from escort.sim.build import Parts, build
from escort.sim.runner import Result, run
from escort.sim.scenario import SCENARIO_ROOT, load_scenario

__all__ = ["SCENES", "Oracle", "Viewpoint", "ViewpointSearch", "main", "oracle"]

#: The shipped clear-view scenes (each also ships as ``<name>-off``, the term off).
SCENES = ("ball-crossing", "pillar", "forearm", "flagship-clear-view", "no-clear-viewpoint")


class Viewpoint(NamedTuple):
    """A clear, collision-free viewpoint: the camera position ``camera`` (3,) [m], the
    viewing direction ``direction`` (3,) (from the target to the camera), the ``standoff``
    [m], the follower's configuration ``q`` and the ``deviation`` [m] from the nominal
    camera position."""

    camera: np.ndarray
    direction: np.ndarray
    standoff: float
    q: np.ndarray
    deviation: float


def _perpendicular(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(u, a)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(u, e1)


class ViewpointSearch:
    """Clear, collision-free viewpoints of a run's scene (module docstring).

    ``parts`` the built run (:func:`~escort.sim.build.build`; needs a leader, a look_at
    objective and a ``[camera]``); ``band`` [m] the standoff band's half width;
    ``max_angle_deg`` the largest angle between a viewing direction and the nominal one;
    ``angle_step_deg``, ``standoff_step`` [m] the grid.
    """

    def __init__(
        self,
        parts: Parts,
        *,
        band: float = 0.2,
        max_angle_deg: float = 45.0,
        angle_step_deg: float = 3.0,
        standoff_step: float = 0.1,
    ) -> None:
        if parts.leader is None or parts.camera is None:
            raise ValueError("the viewpoint search needs a leader and a [camera]")
        objective = parts.leader.objective
        if not isinstance(objective, LookAt):
            raise ValueError("the viewpoint search needs a look_at objective")
        self.parts, self.objective = parts, objective
        self.lines = parts.camera.lines
        self.follower, self.leader = parts.follower, parts.leader.robot
        obstacles = [] if parts.avoidance is None else parts.avoidance.world.environment
        self.judge = (
            parts.avoidance.judge
            if parts.avoidance is not None
            else ClearanceJudge(self.follower, parts.q0_follower, obstacles, self.leader)
        )
        pairs = np.array(self.follower.self_collision_pairs, dtype=int).reshape(-1, 2)
        self.self_pairs = pairs
        self.self_gap = self.follower.capsule_radii[pairs].sum(axis=1) if len(pairs) else None
        offsets = np.arange(-band, band + 1e-9, standoff_step)
        angles = np.deg2rad(np.arange(0.0, max_angle_deg + 1e-9, angle_step_deg))
        # (angle, azimuth) on the cap; azimuths spaced about one angle step apart on its ring
        cap = [(0.0, 0.0)]
        for a in angles[1:]:
            n = max(6, math.ceil(2.0 * math.pi * math.sin(a) / np.deg2rad(angle_step_deg)))
            cap.extend((float(a), 2.0 * math.pi * k / n) for k in range(n))
        self.cap = np.array(cap)  # (N, 2)
        self.offsets = offsets

    def nominal_direction(self, T_leader_tool: np.ndarray) -> np.ndarray:
        """The objective's viewing direction (world axes) for the leader's tool pose."""
        d = self.objective.direction
        return T_leader_tool[:3, :3] @ d if self.objective.frame == "tool" else d

    def candidates(self, p: np.ndarray, u0: np.ndarray) -> list[tuple[float, np.ndarray, float]]:
        """(deviation [m], direction, standoff) of every grid viewpoint, nearest first."""
        s0 = self.objective.standoff
        e1, e2 = _perpendicular(u0)
        a, b = self.cap[:, 0:1], self.cap[:, 1:2]
        U = np.cos(a) * u0 + np.sin(a) * (np.cos(b) * e1 + np.sin(b) * e2)  # (N, 3)
        c0 = p + s0 * u0
        out: list[tuple[float, np.ndarray, float]] = []
        for ds in self.offsets:
            s = s0 + float(ds)
            if s <= 0.0:
                continue
            C = p + s * U
            dev = np.linalg.norm(C - c0, axis=1)
            out.extend((float(dev[k]), U[k], s) for k in range(len(U)))
        out.sort(key=lambda x: x[0])
        return out

    def nearest(self, t: float, q_leader: np.ndarray) -> Viewpoint | None:
        """The clear, collision-free viewpoint nearest the nominal one at time ``t`` [s]
        with the leader at ``q_leader`` (None: there is none on the grid)."""
        leader_caps = self.leader.capsules(q_leader)
        T_l = self.leader.fk(q_leader)
        # the targets at q_leader (any follower configuration measures them alike)
        sight = self.lines.measure(
            t, self.follower.fk(self.follower.home), self.follower.home, q_leader
        )
        p = sight.targets[0]
        u0 = self.nominal_direction(T_l)
        mount = self.lines.camera.mount
        up = self.objective.up
        zero = np.zeros(3)
        for deviation, u, s in self.candidates(p, u0):
            try:
                R_look, _, _ = look_frame(-u, zero, zero, up)
            except ControlError:  # a direction parallel to up has no look-at frame
                continue
            T_camera = np.eye(4)
            T_camera[:3, :3], T_camera[:3, 3] = R_look, p + s * u
            T_tool = T_camera @ np.linalg.inv(mount)
            for solution in self.follower.ik_solutions(T_tool, within_limits=True):
                if self._valid(t, solution.q, T_tool, q_leader, leader_caps):
                    return Viewpoint(p + s * u, u, s, solution.q, deviation)
        return None

    def _valid(
        self,
        t: float,
        q: np.ndarray,
        T_tool: np.ndarray,
        q_leader: np.ndarray,
        leader_caps: np.ndarray,
    ) -> bool:
        caps = self.follower.capsules(q)
        if not (self.judge(t, caps, leader_caps) > 0.0).all():
            return False
        if self.self_gap is not None:
            a, b = self.self_pairs[:, 0], self.self_pairs[:, 1]
            d = segment_segment(caps[a, 0], caps[a, 1], caps[b, 0], caps[b, 1]).distance
            if not (d > self.self_gap).all():
                return False
        sight = self.lines.measure(t, T_tool, q, q_leader)
        return sight.all_clear and sight.all_in_view


class Oracle(NamedTuple):
    """The viewpoint search over a run's leader motion at ``times`` (S,) [s] and the
    log's ``rows`` (S,): ``exists`` (S,) bool, ``needed`` (S,) [m] the smallest deviation
    from the nominal camera position that saw every target (0 where none exists)."""

    times: np.ndarray
    rows: np.ndarray
    exists: np.ndarray
    needed: np.ndarray

    def clear_where_possible(self, result: Result) -> float:
        """The fraction of the time with a clear viewpoint during which ``result``'s line
        of sight was clear: its log's every row (the control rate, where the log keeps
        every step), each sample's answer held until the next sample. Sampling the line of
        sight at the search's rate instead would miscount an occlusion by up to a sample on
        either side (0.1 s at 10 Hz, 0.6 % of a 16 s run)."""
        clear: np.ndarray = np.all(result.log["line_of_sight_clear"], axis=1)
        held = self.held(len(clear))
        return float(clear[held].mean()) if held.any() else float("nan")

    def held(self, n_rows: int) -> np.ndarray:
        """(n_rows,) bool: :attr:`exists` of the latest sample at or before each log row."""
        latest = np.searchsorted(self.rows, np.arange(n_rows), side="right") - 1
        return self.exists[latest]

    @property
    def rms_needed(self) -> float:
        """RMS [m] over the samples with a clear viewpoint of the smallest deviations
        needed: a lower bound for the RMS viewpoint error of any controller that keeps the
        view clear there (on the grid, beside its own tracking lag); NaN without any."""
        if not self.exists.any():
            return float("nan")
        return float(np.sqrt(np.mean(self.needed[self.exists] ** 2)))


def oracle(
    parts: Parts, result: Result, rate_hz: float = 10.0, max_angle_deg: float = 45.0
) -> Oracle:
    """The :class:`Oracle` of a run of ``parts`` (the leader's motion in its log), sampled
    at ``rate_hz``, within ``max_angle_deg`` of the nominal viewing direction. The leader
    does not depend on the follower: runs of one scene with the term on and off share it."""
    search = ViewpointSearch(parts, max_angle_deg=max_angle_deg)
    t = result.log["t"]
    every = max(1, round(1.0 / (rate_hz * (t[1] - t[0])))) if len(t) > 1 else 1
    rows = np.arange(0, len(t), every)
    exists = np.zeros(len(rows), dtype=bool)
    needed = np.zeros(len(rows))
    for i, k in enumerate(rows.tolist()):
        best = search.nearest(float(t[k]), result.log["leader_q"][k])
        exists[i] = best is not None
        needed[i] = 0.0 if best is None else best.deviation
    return Oracle(t[rows], rows, exists, needed)


def _number(value: float, spec: str) -> str:
    """``value`` formatted by ``spec``, or "-" for NaN (nothing to measure)."""
    return "-" if value != value else format(value, spec)


def _row(name: str, on: Result, off: Result, found: Oracle) -> str:
    s_on, s_off = on.summary, off.summary
    cells = [
        name,
        f"{s_off['clear_view_fraction']:.4f}",
        f"{s_on['clear_view_fraction']:.4f}",
        f"{found.exists.mean():.3f}",
        _number(found.clear_where_possible(off), ".4f"),
        _number(found.clear_where_possible(on), ".4f"),
        f"{s_off['longest_occlusion_s']:.3f}",
        f"{s_on['longest_occlusion_s']:.3f}",
        f"{1e3 * s_off['rms_viewpoint_error_m']:.1f}",
        f"{1e3 * s_on['rms_viewpoint_error_m']:.1f}",
        _number(1e3 * found.rms_needed, ".1f"),
        f"{1e3 * s_off['min_clearance_m']:.1f}",
        f"{1e3 * s_on['min_clearance_m']:.1f}",
        f"{s_off['collision_steps']} / {s_on['collision_steps']}",
    ]
    return "| " + " | ".join(cells) + " |"


HEADER = (
    "| scene | clear (off) | clear (on) | viewpoint exists | clear where one exists (off) "
    "| clear where one exists (on) | longest occlusion off [s] | on [s] "
    "| RMS viewpoint error off [mm] | on [mm] | smallest deviation needed, RMS [mm] "
    "| min clearance off [mm] | on [mm] | collision steps off / on |\n"
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=list(SCENES))
    parser.add_argument("--rate", type=float, default=10.0, help="oracle samples per second")
    parser.add_argument("--out", type=Path, default=None, help="write the runs here")
    args = parser.parse_args(argv)
    lines = [HEADER]
    for name in args.names:
        results = {}
        for variant in (name, f"{name}-off"):
            scenario = load_scenario(SCENARIO_ROOT / "clear-view" / f"{variant}.toml")
            out = False if args.out is None else args.out / variant
            result = run(scenario, out_dir=out, force=True)
            results[variant] = (build(scenario), result)
        (parts_on, on), (parts, off) = results[name], results[f"{name}-off"]
        law = None if parts_on.camera is None else parts_on.camera.law
        angle = 45.0 if law is None else float(np.rad2deg(law.max_angle))
        lines.append(_row(name, on, off, oracle(parts, off, args.rate, angle)))
        print(lines[-1], flush=True)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
