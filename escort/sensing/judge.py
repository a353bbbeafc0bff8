"""The exact clearance judge: what a run is judged on, independent of what the controller used.

:class:`ClearanceJudge` measures, with coal and independently of the distance backend the
controller reads, the exact distance between every follower capsule and every obstacle and
leader capsule at every control step: the ``clearance`` of the log and the
``min_clearance_m`` / ``collision_steps`` of the summary.
"""

from __future__ import annotations

import math

import coal
import numpy as np

from escort.errors import EscortError, ScenarioError
from escort.geometry import Obstacle
from escort.geometry.exact import to_coal
from escort.robots.model import Robot
from escort.spatial import frame_with_z

__all__ = ["ClearanceJudge", "place_capsule"]


def place_capsule(tf: coal.Transform3s, a: list[float], b: list[float]) -> None:
    """Set a coal transform centered between a and b with its z axis along b - a (plain
    floats: a handful of capsules per step makes numpy's per-call cost dominate)."""
    ux, uy, uz = b[0] - a[0], b[1] - a[1], b[2] - a[2]
    L = math.sqrt(ux * ux + uy * uy + uz * uz)
    z = (ux / L, uy / L, uz / L) if L > 1e-12 else (0.0, 0.0, 1.0)
    tf.setRotation(frame_with_z(z))
    tf.setTranslation(np.array([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]))


def fixed_capsules(robot: Robot, samples: int = 8, tol: float = 1e-9) -> np.ndarray:
    """(K,) bool: the capsules whose place in the world does not depend on the joints (on the
    base, or on the axis of every joint that carries them, as the KR16's column on A1).

    Found numerically: their end points stay put (to ``tol`` [m]) over ``samples`` random
    configurations within the limits (a fixed seed, so the answer is deterministic)."""
    rng = np.random.default_rng(0)
    lo, hi = np.maximum(robot.lower, -np.pi), np.minimum(robot.upper, np.pi)
    reference = robot.capsules(robot.home)
    fixed = np.ones(robot.n_capsules, dtype=bool)
    for _ in range(samples):
        moved = np.abs(robot.capsules(rng.uniform(lo, hi)) - reference).max(axis=(1, 2))
        fixed &= moved <= tol
    return fixed


def _capsules(robot: Robot, q: np.ndarray) -> list[coal.Capsule]:
    """coal capsules of a robot's collision capsules (their lengths are rigid)."""
    caps = robot.capsules(q)
    return [
        coal.Capsule(float(r), float(np.linalg.norm(c[1] - c[0])))
        for c, r in zip(caps, robot.capsule_radii, strict=True)
    ]


class ClearanceJudge:
    """Exact capsule distances (coal) from the follower to every obstacle and leader capsule.

    Built once with the follower's capsule lengths and radii (rigid), the environment's
    obstacles and, optionally, the leader's capsules; each call places the coal objects and
    returns the (Kf [+1], M + Kl) surface distances [m], negative on penetration. With
    ``tool_radius`` the tool sphere (a capsule of zero length at the tool point) is an extra
    last row. Pairs in ``ignore`` ({obstacle: [capsule, ...]}) are not judged (+inf).
    ``static`` (Kf [+1], M + Kl) marks the pairs whose distance cannot change (a capsule
    fixed to the base and a static obstacle: a base column standing on its floor).
    Superellipsoids and intersections are judged on conservative polytopes (lower bounds,
    within 1 mm: escort.geometry.mesh); planar shapes coal cannot represent make
    construction fail with a clear message.
    """

    def __init__(
        self,
        follower: Robot,
        q0: np.ndarray,
        obstacles: list[Obstacle],
        leader: Robot | None,
        tool_radius: float | None = None,
        ignore: dict[int, list[int]] | None = None,
    ):
        self.caps = _capsules(follower, q0)
        self.tool_row = tool_radius is not None
        if tool_radius is not None:
            self.caps.append(coal.Capsule(float(tool_radius), 0.0))
        self.cap_tf = [coal.Transform3s() for _ in self.caps]
        self.obstacles = obstacles
        self.pieces = []  # (column, geometry, R0, p0, obstacle)
        for j, o in enumerate(obstacles):
            try:
                parts = to_coal(o.shape)
            except EscortError as exc:
                raise ScenarioError(
                    f"obstacle {o.name!r}: the exact clearance needs coal shapes: {exc}"
                ) from exc
            for geom, R0, p0 in parts:
                self.pieces.append((j, geom, np.asarray(R0, float), np.asarray(p0, float), o))
        self.piece_tf = [coal.Transform3s() for _ in self.pieces]
        self.moving = [o.motion.moving for *_, o in self.pieces]
        for i in range(len(self.pieces)):
            if not self.moving[i]:
                self._place_piece(i, 0.0)
        self.M = len(obstacles)
        self.leader_caps = [] if leader is None else _capsules(leader, leader.home)
        self.leader_tf = [coal.Transform3s() for _ in self.leader_caps]
        self.fns = [
            [coal.ComputeDistance(cap, g) for _, g, *_ in self.pieces]
            + [coal.ComputeDistance(cap, lc) for lc in self.leader_caps]
            for cap in self.caps
        ]
        self.columns = [j for j, *_ in self.pieces] + [
            self.M + k for k in range(len(self.leader_caps))
        ]
        self.n_columns = self.M + len(self.leader_caps)
        self.skip = {(k, j) for j, caps_ in (ignore or {}).items() for k in caps_}
        # pairs whose distance cannot change: a fixed capsule and a static obstacle
        self.static = np.zeros((len(self.caps), self.n_columns), dtype=bool)
        static_obstacles = [not o.motion.moving for o in obstacles]
        self.static[: follower.n_capsules, : self.M] = np.outer(
            fixed_capsules(follower), static_obstacles
        )
        self.req = coal.DistanceRequest()
        self.req.enable_signed_distance = True
        self.res = coal.DistanceResult()

    def _place_piece(self, i: int, t: float) -> None:
        _, _, R0, p0, o = self.pieces[i]
        st = o.state(t)
        self.piece_tf[i].setRotation(st.R @ R0)
        self.piece_tf[i].setTranslation(st.R @ p0 + st.x)

    @staticmethod
    def _place(tfs: list[coal.Transform3s], segments: np.ndarray) -> None:
        for tf, (a, b) in zip(tfs, segments.tolist(), strict=True):
            place_capsule(tf, a, b)

    def __call__(
        self,
        t: float,
        segments: np.ndarray,
        leader_segments: np.ndarray | None = None,
        tool_point: np.ndarray | None = None,
    ) -> np.ndarray:
        """(K [+1], M + Kl) exact distances [m] at time ``t`` [s] for the follower's capsule
        ``segments`` (K, 2, 3), the leader's (Kl, 2, 3) and the ``tool_point`` (3,)."""
        if self.tool_row and tool_point is not None:
            segments = np.concatenate([segments, np.stack([tool_point, tool_point])[None]])
        self._place(self.cap_tf, segments)
        for i in range(len(self.pieces)):
            if self.moving[i]:
                self._place_piece(i, t)
        if self.leader_caps and leader_segments is not None:
            self._place(self.leader_tf, leader_segments)
        others = self.piece_tf + self.leader_tf
        out = np.full((len(self.caps), self.n_columns), math.inf)
        req, res = self.req, self.res
        cols = self.columns
        skip = self.skip
        for k, tf in enumerate(self.cap_tf):
            row = out[k]
            for fn, col, other in zip(self.fns[k], cols, others, strict=True):
                if skip and (k, col) in skip:
                    continue
                res.clear()  # coal's GJK shapes keep a penetration result across calls
                d = fn(tf, other, req, res)
                if d < row[col]:
                    row[col] = d
        return out
