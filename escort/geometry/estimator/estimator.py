"""The distance estimator: every (robot segment, obstacle) pair measured once per control step.

:class:`DistanceEstimator` lays the obstacles' pieces out in columns
(:mod:`~escort.geometry.estimator.columns`), measures each group of columns with one batch
(closed forms or the thesis's descent, :mod:`~escort.geometry.estimator.batch`), gathers the
columns back to obstacles and adds the distance rates. It returns a dense
:class:`~escort.geometry.pair_grid.PairGrid`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from escort import compiled
from escort.errors import ShapeError
from escort.geometry.base import Shape
from escort.geometry.checks import as_count, as_positive, as_segments, as_time
from escort.geometry.estimator.awake import AwakeColumns
from escort.geometry.estimator.batch import Batch, BatchInput
from escort.geometry.estimator.boxes import BoxBatch
from escort.geometry.estimator.broad_phase import SLEEP_HYSTERESIS, BroadPhase
from escort.geometry.estimator.canonical import descent_pieces
from escort.geometry.estimator.capsules import CapsuleBatch
from escort.geometry.estimator.columns import ColumnBuffers, ColumnKind, ColumnLayout
from escort.geometry.estimator.descent_batch import DescentBatch
from escort.geometry.estimator.frames import ObstacleFrames
from escort.geometry.estimator.halfspaces import HalfSpaceBatch
from escort.geometry.estimator.kernels import (
    BOTH,
    CAPSULE,
    COLUMNS,
    FINISH,
    HALFSPACE,
    HAS_MASK,
    HAS_VELOCITY,
    MOVING,
    OTHER,
    SPIN,
    pack_plan,
)
from escort.geometry.estimator.kernels import measure as _measure_kernel
from escort.geometry.estimator.params import DescentParams
from escort.geometry.estimator.segments import SegmentBatch
from escort.geometry.fast_ops import dot
from escort.geometry.obstacle import Obstacle, as_obstacles
from escort.geometry.pair_grid import PairGrid
from escort.geometry.ranges import DEFAULT_RANGE
from escort.geometry.shapes import Box, Capsule, HalfSpace, Primitive, Sphere

__all__ = ["AwakeGrid", "DistanceEstimator"]

_BATCHES: dict[str, type[Batch]] = {
    "halfspace": HalfSpaceBatch,
    "capsule": CapsuleBatch,
    "box": BoxBatch,
}


class DistanceEstimator:
    """Closest points between K robot capsules and M obstacles, updated once per step.

    Args:
        obstacles: :class:`Obstacle` s (a bare :class:`Shape` is a static obstacle).
        n_segments: K, the number of robot capsules (segments).
        robot_radii: capsule radii [m], a float or (K,).
        sensing_range: [m] pairs farther apart are inactive (the sensing range; by default
            the distance field's influence distance rho0 of 5.1).
        step: descent step rule, ``"newton"`` (default: variable step, no chatter, quadratic
            convergence; one iteration per 1 kHz step tracks to well under a millimetre) or
            ``"sliding"`` (the thesis's fixed-gain Euler step; chatters by ~K h).
        iterations: descent iterations (sub-steps) per update.
        k1, k2: [m/s] the gains of (4.15) for ``"sliding"`` (the boundary and the sliding
            speed). The ``"newton"`` rule caps each step at ``step_cap`` times the obstacle's
            size (bounding radius) instead.
        project: report the descent point Newton-projected onto the boundary (the final
            projection; default True).
        step_cap: trust-region radius of a ``"newton"`` step, relative to the obstacle size.
        damping: Levenberg-Marquardt term of the ``"newton"`` metric (dimensionless).
        closed_form: ``True`` (default): closed forms for half-spaces, spheres and capsules;
            ``"all"``: for boxes too; ``False``: every bounded obstacle through the descent.
        pair_mask: (K, M) bool, False for pairs never to report as active (e.g. the robot's
            base column against the floor it stands on); can be overridden per update.
        broad_phase: let obstacles far beyond the sensing range sleep
            (:mod:`~escort.geometry.estimator.broad_phase`): not measured, their motion not
            read, their pairs reported +inf with NaN witnesses and rates, until they may have
            come back within ``wake_distance``. Pairs within the sensing range are measured
            as without it (closed forms: the same bits). Off by default (every pair of the
            grid measured); the controller's sensing turns it on
            (:class:`~escort.sensing.environment.EstimatorSensor`).
        wake_distance: [m] the bounding-sphere distance within which an obstacle is awake
            (default twice the sensing range; at least the sensing range).

    Attributes:
        params: the :class:`~escort.geometry.estimator.params.DescentParams`.
        layout: the :class:`~escort.geometry.estimator.columns.ColumnLayout`.
        batches: one :class:`~escort.geometry.estimator.batch.Batch` per column group.
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle | Shape],
        n_segments: int,
        robot_radii: ArrayLike = 0.0,
        sensing_range: float = DEFAULT_RANGE,
        *,
        step: str = "newton",
        iterations: int = 1,
        k1: float = 2.0,
        k2: float = 2.0,
        project: bool = True,
        step_cap: float = 0.5,
        damping: float = 1e-9,
        closed_form: bool | str = True,
        pair_mask: ArrayLike | None = None,
        broad_phase: bool = False,
        wake_distance: float | None = None,
    ):
        owner = "DistanceEstimator"
        obs = as_obstacles(obstacles, owner)
        self.obstacles: list[Obstacle] = obs
        K = self.K = as_count(n_segments, f"{owner}: n_segments")
        self.M = len(obs)
        self.radii = _radii(robot_radii, K)
        self.sensing_range = as_positive(sensing_range, f"{owner}: sensing_range")
        self.params = DescentParams(step, iterations, k1, k2, project, step_cap, damping).checked(
            owner
        )
        if closed_form not in (True, False, "all"):
            raise ShapeError(
                f"{owner}: closed_form must be True, False or 'all', got {closed_form!r}"
            )
        self.closed_form = closed_form
        self.pair_mask = self._check_mask(pair_mask)
        self.layout = ColumnLayout(obs, self._classify)
        self.batches: list[Batch] = [
            self._batch(g.group[0], g.columns, g.shapes, g.static) for g in self.layout.groups
        ]
        self.frames = ObstacleFrames(obs, self.layout)
        # The fast path (escort.compiled): the closed forms, the gather and the rates in one
        # kernel; the other batches (the descent, boxes in closed form) compute themselves
        # (descent_kernels, box_kernels) between its two stages.
        self._fast = compiled.active()
        if self._fast:
            self._columns_plan()
        self._t_prev: float | None = None
        self.broad_phase: BroadPhase | None = None
        #: the obstacles measured at the last update (int array), None: all of them
        self.measured: np.ndarray | None = None
        if not isinstance(broad_phase, bool):
            raise ShapeError(f"{owner}: broad_phase must be True or False, got {broad_phase!r}")
        if broad_phase:
            wake = 2.0 * self.sensing_range if wake_distance is None else wake_distance
            wake = as_positive(wake, f"{owner}: wake_distance")
            if wake < self.sensing_range:
                raise ShapeError(
                    f"{owner}: wake_distance must be at least the sensing range "
                    f"({self.sensing_range} m), got {wake}"
                )
            bp = BroadPhase(obs, K, self.radii, wake, wake + SLEEP_HYSTERESIS * self.sensing_range)
            if len(bp.sleepers):
                self.broad_phase = bp
                self._awake = AwakeColumns(
                    self.layout,
                    self.batches,
                    lambda g, cols, shapes, static: self._batch(
                        self.layout.groups[g].group[0], cols, shapes, static
                    ),
                )
                self._persistent = _asleep_grid(K, self.M)
                self._slept: list[np.ndarray] = []
                self._moving = [o.motion.moving for o in obs]
                self._all_moving = [m for m in range(self.M) if self._moving[m]]
                self._wake_all()

    @property
    def names(self) -> list[str]:
        """The obstacles' names, in column order."""
        return [o.name for o in self.obstacles]

    # ------------------------------------------------------------------ construction
    def _check_mask(self, pair_mask: ArrayLike | None) -> np.ndarray | None:
        if pair_mask is None:
            return None
        m = np.asarray(pair_mask, dtype=bool)
        if m.shape != (self.K, self.M):
            raise ShapeError(
                f"DistanceEstimator: pair_mask must have shape ({self.K}, {self.M}), got {m.shape}"
            )
        return None if m.all() else m

    def _method(self, shape: Shape) -> str:
        if isinstance(shape, HalfSpace):
            return "halfspace"
        if self.closed_form:
            if isinstance(shape, Sphere) or (isinstance(shape, Capsule) and shape.dim == 3):
                return "capsule"
            if isinstance(shape, Box) and self.closed_form == "all":
                return "box"
        return "descent"

    def method(self, m: int) -> str:
        """How obstacle ``m`` (or each piece of a union, comma-separated) is measured."""
        return ",".join(sorted({self._method(p) for p in self.obstacles[m].shape.pieces()}))

    def _classify(self, piece: Shape) -> ColumnKind:
        """The batch of a piece: its method; descent pieces split into smooth ones (one piece)
        and R-function ones, which step differently, and each kind of primitive (or each
        composite) is evaluated by one call."""
        method = self._method(piece)
        if method != "descent":
            return ColumnKind((method,), (), method == "box")
        smooth = descent_pieces(piece, self.params.newton) == 1
        if isinstance(piece, Primitive):
            return ColumnKind((method, smooth), piece.batch_key, True)
        return ColumnKind((method, smooth), ("composite", id(piece)), False)

    def _batch(self, method: str, columns: slice, shapes: list[Shape], static: bool) -> Batch:
        if method == "descent":
            return DescentBatch(columns, shapes, static, self.params)
        return _BATCHES[method](columns, shapes, static)

    def _columns_plan(self) -> None:
        """The fast path's description of the columns: each one's kind and parameters (in its
        obstacle's frame), and the gather of the whole layout."""
        C = self.layout.n_columns
        kind = np.full(C, OTHER, dtype=np.int64)
        param = np.zeros((C, 7))
        for b in self.batches:
            if isinstance(b, HalfSpaceBatch):
                kind[b.columns] = HALFSPACE
                param[b.columns, 0:3] = b.normal
                param[b.columns, 3] = b.offset
            elif isinstance(b, CapsuleBatch):
                kind[b.columns] = CAPSULE
                param[b.columns, 0:3] = b.start
                param[b.columns, 3:6] = b.end
                param[b.columns, 6] = b.radius
        self._kind, self._param = kind, param
        layout = self.layout
        first, unions = layout._first, layout._unions
        self._whole_plan = _plan(
            np.arange(C, dtype=np.int64), kind, first, unions, np.arange(self.M), self.batches
        )
        self._awake_plan: _FastPlan | None = None
        self._no_mask = np.zeros((1, 1), dtype=bool)
        self._no_velocity = np.zeros((1, 2, 3))

    def reset(self) -> None:
        """Forget the warm start (the next update starts every descent from scratch) and
        wake every obstacle."""
        for b in self.batches:
            b.reset()
        self._t_prev = None
        self.frames.reset()
        if self.broad_phase is not None:
            self.broad_phase.reset()
            self._awake.reset()
            self._persistent = _asleep_grid(self.K, self.M)
            self._slept.clear()
            self._wake_all()
        self.measured = None

    def _wake_all(self) -> None:
        """The broad phase's bookkeeping with every obstacle awake."""
        self._whole = True  # every group measured by its whole batch
        self._awake_moving = list(self._all_moving)
        self._awake_moving_columns = self.frames.columns_of(self._awake_moving)
        self.measured = None

    # ------------------------------------------------------------------ the step
    def update(
        self,
        t: float,
        segments: ArrayLike,
        segment_velocities: ArrayLike | None = None,
        dt: float | None = None,
        pair_mask: ArrayLike | None = None,
        *,
        checked: bool = True,
    ) -> PairGrid:
        """Closest points at time ``t`` [s] for ``segments`` (K, 2, 3) [m].

        ``segment_velocities`` (K, 2, 3) [m/s] are the endpoint velocities (default zero);
        ``dt`` [s] is the step since the last update (only the ``"sliding"`` rule uses it;
        default: the time since the last call, or 1 ms); ``pair_mask`` (K, M) overrides the
        constructor's for this update. Planar robots may pass (K, 2, 2) (z = 0).

        Non-finite or wrong-shaped input raises :class:`ShapeError` naming the argument.
        ``checked=False`` skips the finiteness checks: the control loop's path (escort.sim),
        for segments from a robot model it has checked once.
        """
        seg, mask, dt = self._prepare(t, segments, segment_velocities, dt, pair_mask, checked)
        if self.broad_phase is not None:
            idx, grid = self._update_awake(t, seg, segment_velocities, dt, mask)
            self._slept.clear()  # (the dense grid shows them: +inf, NaN)
            return grid if idx is None else self._dense(idx, grid, mask)
        spin = self.frames.at(t) if self.frames.moving else False
        return self._measure_all(t, seg, segment_velocities, dt, mask, spin)

    def update_awake(
        self,
        t: float,
        segments: ArrayLike,
        segment_velocities: ArrayLike | None = None,
        dt: float | None = None,
        pair_mask: ArrayLike | None = None,
        *,
        checked: bool = True,
    ) -> AwakeGrid:
        """:meth:`update` without the asleep obstacles' columns: the awake obstacles'
        indices (None: every obstacle, ``grid`` then dense), their (K, n) ``grid``, and the
        obstacles that fell asleep since the last call (their columns are to be read as +inf
        with NaN witnesses from now on). Without the broad phase, :meth:`update` as
        ``AwakeGrid(None, grid, [])``. The control loop's path: no dense copies of the
        asleep columns."""
        if self.broad_phase is None:
            return AwakeGrid(
                None,
                self.update(t, segments, segment_velocities, dt, pair_mask, checked=checked),
                _NO_OBSTACLES,
            )
        seg, mask, dt = self._prepare(t, segments, segment_velocities, dt, pair_mask, checked)
        idx, grid = self._update_awake(t, seg, segment_velocities, dt, mask)
        slept = np.concatenate(self._slept) if self._slept else _NO_OBSTACLES
        self._slept.clear()
        return AwakeGrid(idx, grid, slept)

    def _dense(self, idx: np.ndarray, grid: PairGrid, mask: np.ndarray | None) -> PairGrid:
        """The awake obstacles' grid written into the kept (K, M) one; fresh copies of it."""
        kept = self._persistent
        kept.distance[:, idx] = grid.distance
        kept.segment_param[:, idx] = grid.segment_param
        kept.robot_point[:, idx] = grid.robot_point
        kept.obstacle_point[:, idx] = grid.obstacle_point
        kept.normal[:, idx] = grid.normal
        kept.d_dot[:, idx] = grid.d_dot
        out = kept.distance.copy()
        active = out <= self.sensing_range
        if mask is not None:
            active &= mask
        return PairGrid(
            out,
            kept.d_dot.copy(),
            kept.segment_param.copy(),
            kept.robot_point.copy(),
            kept.obstacle_point.copy(),
            kept.normal.copy(),
            active,
            out < 0.0,
            self.radii,
        )

    def _prepare(
        self,
        t: float,
        segments: ArrayLike,
        segment_velocities: ArrayLike | None,
        dt: float | None,
        pair_mask: ArrayLike | None,
        checked: bool,
    ) -> tuple[np.ndarray, np.ndarray | None, float]:
        """The checked segments (K, 2, 3), this update's pair mask and step."""
        if checked:
            seg = as_segments(segments, "DistanceEstimator.update", self.K)
            self._check_step(t, segment_velocities, dt)
        else:
            seg = np.asarray(segments, dtype=float)
            if seg.shape != (self.K, 2, 3) and seg.shape != (self.K, 2, 2):
                raise ShapeError(f"segments must have shape ({self.K}, 2, 3), got {seg.shape}")
        if seg.shape[-1] == 2:  # planar robot: z = 0
            seg = np.concatenate([seg, np.zeros((self.K, 2, 1))], axis=-1)
        if dt is None:
            dt = (t - self._t_prev) if (self._t_prev is not None and t > self._t_prev) else 1e-3
        self._t_prev = t
        mask = self.pair_mask if pair_mask is None else self._check_mask(pair_mask)
        return seg, mask, float(dt)

    def _update_awake(
        self,
        t: float,
        seg: np.ndarray,
        segment_velocities: ArrayLike | None,
        dt: float,
        mask: np.ndarray | None,
    ) -> tuple[np.ndarray | None, PairGrid]:
        """The update with the broad phase: only the awake obstacles are read and measured.
        Returns their indices (None: all) and their (K, n) grid."""
        bp = self.broad_phase
        assert bp is not None
        frames, layout = self.frames, self.layout
        checked = bp.due(t, seg)
        read, read_columns = self._awake_moving, self._awake_moving_columns
        if len(checked):
            extra = [
                m for m in bp.sleepers[checked].tolist() if self._moving[m] and not bp.awake[m]
            ]
            if extra:
                read = read + extra
                read_columns = frames.columns_of(read)
        spin = frames.at(t, read, read_columns) if read else frames.spin
        if len(checked):
            woke, slept = bp.settle(t, checked, seg, frames.rotation, frames.position, dt)
            if len(slept):
                _write_asleep(self._persistent, slept)
                self._slept.append(slept)
            if len(woke) or len(slept):
                self._awake_moving = [m for m in self._all_moving if bp.awake[m]]
                self._awake_moving_columns = frames.columns_of(self._awake_moving)
                if bp.awake.all():
                    self.measured = None
                else:
                    self._awake.rebuild(bp.awake)
                    self.measured = self._awake.measured
        idx = self.measured
        if idx is None:  # everything awake: the plain update
            if not self._whole:
                self._awake.use_whole()
                self._whole = True
            return None, self._measure_all(t, seg, segment_velocities, dt, mask, spin)
        self._whole = False
        plan = self._awake
        if self._fast:
            return idx, self._measure_fast(
                self._awake_fast_plan(idx), seg, segment_velocities, dt, mask, spin
            )
        cols = plan.columns
        inputs = BatchInput(
            SegmentBatch.of(seg, self.radii),
            frames.column_rotation[cols],
            frames.column_origin[cols],
            None if mask is None else mask[:, layout.owner[cols]],
            self.sensing_range,
            float(dt),
            ColumnBuffers.empty(self.K, len(cols)),
        )
        for batch in plan.batches:
            batch.compute(inputs)
        dist, s, P, Q, N = plan.gather(inputs.out)
        d_dot = self._distance_rate(s, Q, N, segment_velocities, spin, idx)
        active = dist <= self.sensing_range
        if mask is not None:
            active &= mask[:, idx]
        return idx, PairGrid(dist, d_dot, s, P, Q, N, active, dist < 0.0, self.radii)

    def _measure_all(
        self,
        t: float,
        seg: np.ndarray,
        segment_velocities: ArrayLike | None,
        dt: float,
        mask: np.ndarray | None,
        spin: bool,
    ) -> PairGrid:
        """Every obstacle measured by its group's whole batch (the update without a broad
        phase, frames already read)."""
        if self._fast:
            return self._measure_fast(self._whole_plan, seg, segment_velocities, dt, mask, spin)
        layout = self.layout
        inputs = BatchInput(
            SegmentBatch.of(seg, self.radii),
            self.frames.column_rotation,
            self.frames.column_origin,
            layout.column_mask(mask),
            self.sensing_range,
            float(dt),
            ColumnBuffers.empty(self.K, layout.n_columns),
        )
        for batch in self.batches:
            batch.compute(inputs)
        dist, s, P, Q, N = layout.gather(inputs.out)
        d_dot = self._distance_rate(s, Q, N, segment_velocities, spin)
        active = dist <= self.sensing_range
        if mask is not None:
            active &= mask
        return PairGrid(dist, d_dot, s, P, Q, N, active, dist < 0.0, self.radii)

    def _awake_fast_plan(self, idx: np.ndarray) -> _FastPlan:
        """The fast path's plan of the awake columns (made again when they change)."""
        plan, fp = self._awake, self._awake_plan
        if fp is None or fp.source is not plan.columns:
            fp = self._awake_plan = _plan(
                plan.columns, self._kind, plan._first, plan._unions, idx, plan.batches
            )
        return fp

    def _measure_fast(
        self,
        plan: _FastPlan,
        seg: np.ndarray,
        segment_velocities: ArrayLike | None,
        dt: float,
        mask: np.ndarray | None,
        spin: bool,
    ) -> PairGrid:
        """The fast path of :meth:`_measure_all` (and of the broad phase's awake update) for
        the columns of ``plan``: one kernel call, two around the reference batches if any."""
        K, n, frames = self.K, plan.n_out, self.frames
        flags = MOVING if frames.moving else 0
        if spin:
            flags |= SPIN
        if segment_velocities is None:
            sv = self._no_velocity
        else:
            sv = np.asarray(segment_velocities, dtype=float)
            if sv.shape[-1] == 2:
                sv = np.concatenate([sv, np.zeros((*sv.shape[:-1], 1))], axis=-1)
            sv = np.ascontiguousarray(sv)
            flags |= HAS_VELOCITY
        if mask is None:
            m = self._no_mask
        else:
            m = np.ascontiguousarray(mask)
            flags |= HAS_MASK
        d, s = np.empty((K, n)), np.empty((K, n))
        P, Q, N = np.empty((K, n, 3)), np.empty((K, n, 3)), np.empty((K, n, 3))
        d_dot = np.empty((K, n))
        active, pen = np.empty((K, n), dtype=bool), np.empty((K, n), dtype=bool)
        if plan.identity and not plan.reference:  # columns are obstacles: no copies
            cb = ColumnBuffers(d, s, P, Q, N)
        else:
            cb = ColumnBuffers.empty(K, len(plan.columns))
        seg = np.ascontiguousarray(seg)
        args = (
            seg,
            self.radii,
            sv,
            plan.packed,
            self._param,
            frames.column_rotation,
            frames.column_origin,
            *cb,
            frames.motion,
            m,
            self.sensing_range,
            d,
            d_dot,
            s,
            P,
            Q,
            N,
            active,
            pen,
        )
        if plan.reference:
            _measure_kernel(flags | COLUMNS, *args)
            if plan.whole:  # as _measure_all hands its batches
                R, p, cm = (
                    frames.column_rotation,
                    frames.column_origin,
                    self.layout.column_mask(mask),
                )
            else:  # as _update_awake does
                cols = plan.columns
                R, p = frames.column_rotation[cols], frames.column_origin[cols]
                cm = None if mask is None else mask[:, self.layout.owner[cols]]
            inputs = BatchInput(
                SegmentBatch.of(seg, self.radii), R, p, cm, self.sensing_range, float(dt), cb
            )
            for batch in plan.reference:
                batch.compute(inputs)
            _measure_kernel(flags | FINISH, *args)
        else:
            _measure_kernel(flags | BOTH, *args)
        return PairGrid(d, d_dot, s, P, Q, N, active, pen, self.radii)

    def _check_step(self, t: float, segment_velocities: ArrayLike | None, dt: float | None) -> None:
        owner = "DistanceEstimator.update"
        as_time(t, owner)
        if segment_velocities is not None:
            as_segments(segment_velocities, owner, self.K, "segment_velocities", "m/s")
        if dt is not None:
            try:
                ok = math.isfinite(float(dt)) and float(dt) > 0.0
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ShapeError(f"{owner}: dt must be a positive finite time [s], got {dt!r}")

    def _distance_rate(
        self,
        s: np.ndarray,
        Q: np.ndarray,
        N: np.ndarray,
        segment_velocities: ArrayLike | None,
        spin: bool,
        obstacles: np.ndarray | None = None,
    ) -> np.ndarray:
        """(K, M) [m/s]: (robot point velocity - obstacle point velocity) . normal (of the
        ``obstacles`` only, (K, n), when given)."""
        rel = None
        if segment_velocities is not None:
            sv = np.asarray(segment_velocities, dtype=float)
            if sv.shape[-1] == 2:
                sv = np.concatenate([sv, np.zeros((*sv.shape[:-1], 1))], axis=-1)
            v0 = sv[:, 0]
            rel = v0[:, None, :] + s[..., None] * (sv[:, 1] - v0)[:, None, :]
        if self.frames.moving:
            vo = self.frames.point_velocity(Q, spin, obstacles)
            rel = -vo if rel is None else rel - vo
        return np.zeros(s.shape) if rel is None else dot(rel, N)

    # ------------------------------------------------------------------ one-off queries
    def converge(
        self, t: float, segments: ArrayLike, max_iterations: int = 200, tol: float = 1e-12
    ) -> PairGrid:
        """Repeat :meth:`update` at a fixed time until the points stop moving (``tol`` [m])."""
        c = self.update(t, segments, dt=1e-3)
        for _ in range(max_iterations - 1):
            c2 = self.update(t, segments, dt=1e-3)
            change = max(
                float(np.max(np.abs(c2.robot_point - c.robot_point), initial=0.0)),
                float(np.max(np.abs(c2.obstacle_point - c.obstacle_point), initial=0.0)),
            )
            c = c2
            if change <= tol:
                break
        return c


def _radii(robot_radii: ArrayLike, K: int) -> np.ndarray:
    try:
        radii = np.broadcast_to(np.asarray(robot_radii, dtype=float), (K,)).copy()
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"DistanceEstimator: robot_radii must be a float or ({K},), got {robot_radii!r}"
        ) from exc
    if np.any(radii < 0.0) or not np.all(np.isfinite(radii)):
        raise ShapeError(
            f"DistanceEstimator: robot_radii must be finite and >= 0 [m], got {robot_radii!r}"
        )
    return radii


_NO_OBSTACLES = np.zeros(0, dtype=np.int_)


class _FastPlan(NamedTuple):
    """The fast path's plan of an update: the columns measured and how they gather."""

    source: np.ndarray  # the columns array it was made from (a new one: a new plan)
    columns: np.ndarray  # (n,) int64 layout columns, in the order of the column buffers
    packed: np.ndarray  # the kernel's plan (kernels.pack_plan)
    n_out: int  # the obstacles of the output
    identity: bool  # one column per obstacle, in order
    whole: bool  # every column of the layout (the update without sleepers)
    reference: list[Batch]  # the batches left to the reference path (not closed forms)


def _plan(
    columns: np.ndarray,
    kind: np.ndarray,
    first: np.ndarray,
    unions: dict[int, np.ndarray],
    obstacle: np.ndarray,
    batches: list[Batch],
) -> _FastPlan:
    """The plan of the layout columns ``columns`` (of ``kind``) whose output obstacle i reads
    column ``first[i]`` or, a union, the closest of ``unions[i]`` (closest_pieces'
    arguments)."""
    members: list[int] = []
    ptr = [0]
    for i, j in enumerate(first.tolist()):
        members.extend(unions[i].tolist() if i in unions else [j])
        ptr.append(len(members))
    cols = np.ascontiguousarray(columns, dtype=np.int64)
    return _FastPlan(
        columns,
        cols,
        pack_plan(cols, kind, np.array(members, dtype=np.int64), np.array(ptr), obstacle),
        len(obstacle),
        not unions and bool(np.array_equal(first, np.arange(len(columns)))),
        len(cols) == len(kind) and bool(np.array_equal(cols, np.arange(len(kind)))),
        [b for b in batches if not isinstance(b, HalfSpaceBatch | CapsuleBatch)],
    )


class AwakeGrid(NamedTuple):
    """What :meth:`DistanceEstimator.update_awake` returns."""

    measured: np.ndarray | None  # (n,) int the awake obstacles (None: all, grid dense)
    grid: PairGrid  # their (K, n) pairs
    fell_asleep: np.ndarray  # int, obstacles asleep since the last call (+inf, NaN)


class _Grid(NamedTuple):
    """The broad phase's per-obstacle results, kept between updates."""

    distance: np.ndarray
    segment_param: np.ndarray
    robot_point: np.ndarray
    obstacle_point: np.ndarray
    normal: np.ndarray
    d_dot: np.ndarray


def _asleep_grid(K: int, M: int) -> _Grid:
    """What asleep pairs report: distance +inf, witnesses, normals and rates NaN."""
    return _Grid(
        np.full((K, M), np.inf),
        np.full((K, M), np.nan),
        np.full((K, M, 3), np.nan),
        np.full((K, M, 3), np.nan),
        np.full((K, M, 3), np.nan),
        np.full((K, M), np.nan),
    )


def _write_asleep(grid: _Grid, obstacles: np.ndarray) -> None:
    grid.distance[:, obstacles] = np.inf
    for a in grid[1:]:
        a[:, obstacles] = np.nan
