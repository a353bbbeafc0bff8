"""The thesis's steepest-descent estimator over every descent shape of a scene, warm-started.

For each (segment, shape) pair a point psi, kept in the shape's canonical frame (so it follows
the shape's motion for free), is projected onto the boundary and slides along it towards the
segment (4.12)-(4.18); the kernel is :mod:`escort.geometry.descent`, the step rules and the
per-pair trust radius are described in docs/geometry.md ("The descent"). One iteration per
update (``iterations`` sub-steps) tracks the closest points from the previous step (4.5).

Around the kernel this batch keeps the warm start, starts new pairs on the bounding sphere on
the segment's side (section 4.3.1), restarts points found on the far side of a convex piece,
skips the whole batch while every pair is beyond the sensing range (reporting the
bounding-sphere lower bound), and estimates the depth when the segment axis enters the
shape.
"""

from __future__ import annotations

from typing import cast

import numpy as np

from escort import compiled
from escort.geometry import descent
from escort.geometry.base import Evaluation, Shape
from escort.geometry.estimator import descent_kernels as dk
from escort.geometry.estimator.batch import Batch, BatchInput
from escort.geometry.estimator.canonical import DescentShapes
from escort.geometry.estimator.params import DescentParams
from escort.geometry.fast_ops import dot, matvec, vecmat
from escort.geometry.shapes import Box, Capsule, Cylinder, Ellipsoid, Primitive, Sphere

__all__ = ["DescentBatch"]


#: Depth [m] inside the sensing range beyond which the next step skips the broad phase: a
#: batch that deep inside its range cannot leave it within one control step (5 cm in 1 ms is
#: 50 m/s), so the broad phase would only confirm that it is near.
NEAR_HYSTERESIS = 0.05


def _canonical_row(shape: Primitive) -> np.ndarray | None:
    """A primitive's row of descent_kernels.update's ``prm``: its canonical parameters and
    kind (the run is set by the caller), None for a kind the kernel does not evaluate."""
    cls, a, row = type(shape), shape._arr, np.zeros(16)
    if cls is Sphere or cls is Ellipsoid:
        row[14] = dk.QUADRIC
        row[0:3] = a["w"] if cls is Sphere else a["inv_a2"]
        row[3] = a["r2"] if cls is Sphere else 1.0
        row[4:13] = np.asarray(a["H"]).ravel()
    elif cls is Box:
        row[14] = dk.BOX
        row[0:3], row[3] = a["h"], shape.dim
    elif cls is Cylinder:
        row[14] = dk.CYLINDER
        row[0], row[1] = a["r"], a["h"]
    elif cls is Capsule:
        row[14] = dk.CAPSULE
        row[0:3], row[3:6], row[6], row[7] = a["p0"], a["u"], a["uu"], a["r"]
        row[8:11], row[11:14] = a["perp"], a["w"]
    else:
        return None
    return row


class DescentBatch(Batch):
    """The thesis's steepest-descent estimator over all descent shapes (warm-started).

    Attributes:
        psi: (K, Mg, 3) [m] the descent points in the shapes' canonical frames (None before
            the first update or after :meth:`reset`).
        fresh: (K, Mg) bool, pairs to (re)start from the bounding sphere at the next update.
        pieces: the pieces at psi, kept from the last evaluation for the next update.
    """

    def __init__(self, columns: slice, shapes: list[Shape], static: bool, params: DescentParams):
        super().__init__(columns, shapes, static)
        self.params = params
        self._newton, self._order = params.newton, params.order  # (read every update)
        self.evaluator = DescentShapes(shapes, smooth=params.newton)
        self.n_pieces = self.evaluator.n_pieces
        # Bounding metric: (1, 1, 0) for planar prisms (a bounding cylinder along z).
        self.metric = np.array([[1.0, 1.0, 0.0] if s.dim == 2 else [1.0, 1.0, 1.0] for s in shapes])
        self.planar = bool(np.any(self.metric[:, 2] == 0.0))
        rb = self.evaluator.bound_radius
        finite = np.isfinite(rb)
        self.bound_center = self.evaluator.bound_center  # (Mg, 3) [m] canonical frames
        self.bound_radius = np.where(finite, rb, 0.0)  # (Mg,) [m] (0: unbounded)
        self.bounded = finite
        self.size = np.where(finite, rb, 1.0)  # characteristic length [m] for the caps
        self.cap = params.step_cap * self.size  # (Mg,) [m] trust-radius ceiling
        # The offset the slide runs on (descent.measure). Larger levels (rounding edges and
        # corners) were tried and left 1e-6..5e-5 m cycles at boxes' rims; keep it negligible.
        self.level = 1e-8 * self.size  # (Mg,) [m]
        self._level = self.level if self.n_pieces == 1 else 0.0  # R-function pieces: none
        self.convex = all(s.convex for s in shapes)
        # The fast path (escort.compiled): one kernel per update where it knows the shapes.
        self._fast = compiled.active() and self._fast_plan()
        self.reset()

    def _fast_plan(self) -> bool:
        """The compiled update's description of the batch (descent_kernels.update), if it
        computes this batch: the ``"newton"`` rule, one iteration, primitives that are one
        smooth piece each (spheres, ellipsoids, boxes, cylinders, capsules). Otherwise
        False (the reference update)."""
        prm = self.params
        if not prm.newton or prm.iterations != 1 or self.n_pieces != 1:
            return False
        if not all(isinstance(s, Primitive) for s in self.shapes):
            return False
        rows = []
        for run, kd in enumerate(self.evaluator.kinds):
            for s in self.shapes[kd.columns]:
                row = _canonical_row(cast("Primitive", s))
                if row is None:
                    return False
                row[15] = run
                rows.append(row)
        shapes = self.shapes
        Mg = len(shapes)
        geo = np.zeros((Mg, 12))
        geo[:, 0:3] = self.bound_center
        geo[:, 3] = self.bound_radius
        geo[:, 4] = self.bounded
        geo[:, 5:8] = self.metric
        geo[:, 8] = self.cap
        geo[:, 9] = self.level
        geo[:, 10] = prm.damping
        geo[:, 11] = self.convex
        self._prm, self._geo = np.array(rows), geo
        self._no_mask = np.ones((1, 1), dtype=bool)
        return True

    def reset(self) -> None:
        self.psi: np.ndarray | None = None
        self.pieces: Evaluation | None = None
        self.fresh: np.ndarray | None = None
        self._buf: np.ndarray | None = None
        self._near_prev = False
        self._reseed = False
        self.evaluator.reset()

    def adopt(self, other: DescentBatch, mine: np.ndarray, theirs: np.ndarray) -> None:
        """Take over ``other``'s warm start where the two batches share columns (my columns
        ``mine`` are its ``theirs``; the broad phase moves pairs between the batches of a
        column group's awake subsets); every other pair starts fresh, from the bounding
        sphere. The pieces at psi are evaluated again at the next update (the same numbers
        the other batch kept: the evaluation is point by point)."""
        self.reset()
        if other.psi is None:
            return
        self._allocate(other.psi.shape[0])
        assert self.psi is not None
        assert self.fresh is not None
        self.psi[:, mine] = other.psi[:, theirs]
        assert other.fresh is not None
        self.fresh[:, mine] = other.fresh[:, theirs]
        self._radius[:, mine] = other._radius[:, theirs]
        self._last_step[:, mine] = other._last_step[:, theirs]
        self._last_len[:, mine] = other._last_len[:, theirs]
        self._near_prev = other._near_prev
        self._reseed = True

    def _allocate(self, K: int) -> None:
        """The per-pair state for K segments, every pair fresh."""
        shape = (K, len(self.shapes))
        self.psi = np.zeros((*shape, 3))
        self.fresh = np.ones(shape, dtype=bool)
        self._radius = np.broadcast_to(self.cap, shape).copy()  # (K, Mg) [m] trust radii
        self._last_step = np.zeros_like(self.psi)  # (K, Mg, 3) [m] the last slide
        self._last_len = np.full(shape, np.inf)  # (K, Mg) [m] its length (inf: none to judge)
        self._near_prev = False

    # ------------------------------------------------------------------ the update
    def compute(self, inputs: BatchInput) -> None:
        if self._fast:
            self._compute_fast(inputs)
        else:
            self._compute(inputs)

    def _compute_fast(self, inputs: BatchInput) -> None:
        """:meth:`_compute` in one kernel call (descent_kernels.update), the same state
        carried; the cases the kernel leaves to the reference run :meth:`_compute`."""
        cols, seg = self.columns, inputs.segments
        K, Mg = seg.n_segments, len(self.shapes)
        if self.psi is None:
            self._allocate(K)
        assert self.psi is not None
        assert self.fresh is not None
        flags = 0 if self._near_prev else 1
        if self._reseed or self.fresh.any():
            flags |= 2
        if self.planar:
            flags |= 4
        mask = self._no_mask
        if inputs.mask is not None:
            mask = np.ascontiguousarray(inputs.mask[:, cols])
            flags |= 8
        if self.pieces is None:  # (restarted: every pair is evaluated again)
            pb, pG, pH = np.zeros((K, Mg)), np.zeros((K, Mg, 3)), np.zeros((K, Mg, 3, 3))
        else:
            b, G, H = self.pieces
            assert H is not None
            pb = np.ascontiguousarray(b[..., 0])
            pG = np.ascontiguousarray(G[..., 0, :])
            pH = np.ascontiguousarray(H[..., 0, :, :])
        n_psi, n_b = np.empty((K, Mg, 3)), np.empty((K, Mg, 1))
        n_G, n_H = np.empty((K, Mg, 1, 3)), np.empty((K, Mg, 1, 3, 3))
        n_fresh, n_radius = np.empty((K, Mg), dtype=bool), np.empty((K, Mg))
        n_last_step, n_last_len = np.empty((K, Mg, 3)), np.empty((K, Mg))
        out = inputs.out
        status, near = dk.update(
            self._prm,
            self._geo,
            flags,
            seg.start,
            seg.axis,
            seg.inv_len2,
            seg.radius,
            inputs.rotation[cols],
            inputs.origin[cols],
            mask,
            inputs.sensing_range,
            self.psi,
            pb,
            pG,
            pH,
            self.fresh,
            self._radius,
            self._last_step,
            self._last_len,
            n_psi,
            n_b[..., 0],
            n_G[..., 0, :],
            n_H[..., 0, :, :],
            n_fresh,
            n_radius,
            n_last_step,
            n_last_len,
            cols.start or 0,
            out.distance,
            out.segment_param,
            out.robot_point,
            out.obstacle_point,
            out.normal,
        )
        if status == dk.FALLBACK:
            self._compute(inputs)
        elif status == dk.FAR:
            self.fresh[:] = True
        else:
            self.psi, self.pieces, self.fresh = n_psi, (n_b, n_G, n_H), n_fresh
            self._radius, self._last_step, self._last_len = n_radius, n_last_step, n_last_len
            self._near_prev = near
            self._reseed = False

    def _compute(self, inputs: BatchInput) -> None:
        """The reference update."""
        cols, seg = self.columns, inputs.segments
        R, p = inputs.rotation[cols], inputs.origin[cols]
        A = vecmat(seg.start[:, None, :] - p, R)  # (K, Mg, 3) canonical frames
        U = vecmat(seg.axis[:, None, :], R)
        inv_uu = seg.inv_len2[:, None]
        if self.psi is None:
            self._allocate(seg.n_segments)
        # Broad phase, skipped while the batch was clearly near at the previous step.
        if not self._near_prev and self._all_far(inputs, A, U, R, p):
            return
        assert self.fresh is not None
        if self._reseed or self.fresh.any():
            self._restart(A, U, inv_uu)
        prm, cap = self.params, self.cap
        psi, pieces = self.psi, self.pieces
        assert psi is not None
        assert pieces is not None
        for _ in range(prm.iterations - 1):
            m = (
                descent.measure(psi, pieces, A, U, inv_uu, cap, level=self._level)
                if self._newton
                else None
            )
            psi = self._advance(m, pieces, psi, A, U, inv_uu, inputs.dt)
            pieces = self._split(self.evaluator.evaluate(self._stack(psi, psi), self._order))[0]
        # Measure (project psi, find its segment point), then step for the next update.
        m = descent.measure(
            psi, pieces, A, U, inv_uu, cap, prm.project or self._newton, self._level
        )
        psi_next = self._advance(m, pieces, psi, A, U, inv_uu, inputs.dt)
        nxt, at_segment = self._split(
            self.evaluator.evaluate(self._stack(psi_next, m.P), self._order)
        )
        self.psi, self.pieces = psi_next, nxt
        self._report(inputs, m, pieces, at_segment, A, U, R, p)

    def _advance(
        self,
        m: descent.Measure | None,
        pieces: Evaluation,
        psi: np.ndarray,
        A: np.ndarray,
        U: np.ndarray,
        inv_uu: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """psi after one (sub-)step: the Newton slide from the measured ``m`` (``"newton"``),
        or the thesis's Euler step of (4.15) with h = dt / iterations (``"sliding"``)."""
        prm = self.params
        if self._newton:
            assert m is not None
            return m.psi_p + self._slide(m, pieces, psi, U, inv_uu)
        return descent.sliding_step(psi, pieces, A, U, inv_uu, dt / prm.iterations, prm.k1, prm.k2)

    def _report(
        self,
        inputs: BatchInput,
        m: descent.Measure,
        pieces: Evaluation,
        at_segment: Evaluation,
        A: np.ndarray,
        U: np.ndarray,
        R: np.ndarray,
        p: np.ndarray,
    ) -> None:
        """Write the measured points (back from the offset level onto the surface), with the
        penetration estimate where the axis touches or enters the shape, and mark the pairs
        found on the far side for a restart."""
        F, s, psi_r = m.F, m.s, m.psi_p
        dF = np.sqrt(dot(F, F))
        N = F / (dF + 1e-300)[..., None]
        if self._newton and self.n_pieces == 1:  # along F: exact for a signed-distance offset
            psi_r = psi_r - self.level[..., None] * N
            dF = dF + self.level
        b_at = at_segment[0]  # beta's pieces at the segment point
        inside = b_at.max(axis=-1) < 0.0 if b_at.shape[-1] > 1 else b_at[..., 0] < 0.0
        dist_axis = dF
        touch = inside | (dF <= 1e-9 + 3.0 * self._level)  # (on the offset: within its thickness)
        if touch.any():
            _, depth = descent.inside_depth(at_segment)
            dist_axis = np.where(inside, -depth, dF)
            N = np.where((dF > 1e-12)[..., None] & ~inside[..., None], N, m.n)
            N = np.where((dot(N, N) > 0.5)[..., None], N, descent.UNIT_X)
            s, psi_r, N, dist_axis = self._penetration(A, U, s, psi_r, N, dist_axis, touch)
        # psi on the far side of a convex piece (an unstable equilibrium): start again. Not
        # where the projection did not land (F is then measured from off the boundary).
        if (dot(m.n, F) < -descent.FAR_COS * dF).any():
            far = descent.far_side(pieces, F, 0.05 * self.cap) & ~touch
            fresh = self.fresh
            assert fresh is not None  # (allocated)
            fresh |= far if m.landed is None else far & m.landed
        seg = inputs.segments
        dist = dist_axis - seg.radius[:, None]
        self._near_prev = bool(dist.min() < inputs.sensing_range - NEAR_HYSTERESIS)
        Q = matvec(R, psi_r) + p
        Pw = seg.start[:, None, :] + s[..., None] * seg.axis[:, None, :]
        inputs.out.write(self.columns, dist, s, Pw, Q, matvec(R, N))

    # ------------------------------------------------------------------ starts and the broad phase
    def _restart(self, A: np.ndarray, U: np.ndarray, inv_uu: np.ndarray) -> None:
        """Fresh pairs start on the bounding sphere on the segment's side (section 4.3.1)."""
        fresh, previous = self.fresh, self.psi
        assert fresh is not None  # (allocated)
        assert previous is not None
        psi0 = descent.default_start(
            A, U, inv_uu, self.bound_center, self.bound_radius, self.metric
        )
        psi = self.psi = np.where(fresh[..., None], psi0, previous)
        self.pieces = self._split(self.evaluator.evaluate(self._stack(psi, psi), self._order))[0]
        self._radius = np.where(fresh, self.cap, self._radius)
        self._last_step = np.where(fresh[..., None], 0.0, self._last_step)
        self._last_len = np.where(fresh, np.inf, self._last_len)
        fresh[:] = False
        self._reseed = False

    def _broad_phase(
        self, inputs: BatchInput, A: np.ndarray, U: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Bounding-sphere (planar: cylinder) distance of every pair, minus the radii:
        ``(s, vector, distance, lower bound)`` of the axis point nearest the centre."""
        m = self.metric
        if self.planar:
            Um = U * m
            um = dot(Um, Um)
            inv_m = np.where(um > 1e-24, 1.0 / np.where(um > 1e-24, um, 1.0), 0.0)
        else:
            Um, inv_m = U, inputs.segments.inv_len2[:, None]
        s_c = np.minimum(np.maximum(dot(Um, self.bound_center - A) * inv_m, 0.0), 1.0)
        dvec = (A + s_c[..., None] * U - self.bound_center) * m
        dc = np.sqrt(dot(dvec, dvec))
        lower = (
            np.where(self.bounded, dc - self.bound_radius, -np.inf)
            - inputs.segments.radius[:, None]
        )
        return s_c, dvec, dc, lower

    def _all_far(
        self, inputs: BatchInput, A: np.ndarray, U: np.ndarray, R: np.ndarray, p: np.ndarray
    ) -> bool:
        """Whether every unmasked pair is beyond the sensing range by its bounding sphere; if so
        the batch reports that lower bound and its state waits (restarted when it comes near)."""
        s_c, dvec, dc, lower = self._broad_phase(inputs, A, U)
        near = lower <= inputs.sensing_range
        if inputs.mask is not None:
            near &= inputs.mask[:, self.columns]
        if near.any():
            return False
        self._write_lower_bound(inputs, A, U, s_c, dvec, dc, lower, R, p)
        assert self.fresh is not None  # (allocated)
        self.fresh[:] = True
        return True

    def _write_lower_bound(
        self,
        inputs: BatchInput,
        A: np.ndarray,
        U: np.ndarray,
        s_c: np.ndarray,
        dvec: np.ndarray,
        dc: np.ndarray,
        lower: np.ndarray,
        R: np.ndarray,
        p: np.ndarray,
    ) -> None:
        """Far pairs: the bounding-sphere distance (a lower bound) and its points."""
        ok = dc > 1e-12
        dirn = np.where(
            ok[..., None], dvec / np.where(ok, dc, 1.0)[..., None], np.array([1.0, 0.0, 0.0])
        )
        Pc = A + s_c[..., None] * U
        Qc = np.where(
            self.metric == 0.0, Pc, self.bound_center + self.bound_radius[..., None] * dirn
        )
        seg = inputs.segments
        Pw = seg.start[:, None, :] + s_c[..., None] * seg.axis[:, None, :]
        dist = np.where(np.isfinite(lower), lower, np.inf)
        inputs.out.write(self.columns, dist, s_c, Pw, matvec(R, Qc) + p, matvec(R, dirn))

    # ------------------------------------------------------------------ the slide
    def _slide(
        self,
        m: descent.Measure,
        pieces: Evaluation,
        psi: np.ndarray,
        U: np.ndarray,
        inv_uu: np.ndarray,
    ) -> np.ndarray:
        """The Newton slide within a per-pair trust radius. The radius halves when the last
        step left the boundary outwards by more than a quarter of its length (the surface
        curves away within the step: a thin ellipsoid; a step that went inwards crossed an
        edge and is the projection's business) or reversed the step before it (an overshoot,
        e.g. across a capsule's cylinder-to-hemisphere seam), and doubles back up to the cap
        when the step used at least half of it and stayed within 5 % of the surface. A pair
        whose projection did not land does not slide (descent.newton_slide); a last length of
        inf then makes the next step's checks neutral."""
        tl = self._last_len
        dev = m.off - self._level  # how far the last step left the offset surface
        grow = (np.abs(dev) < 0.05 * tl) & (tl >= 0.5 * self._radius) & np.isfinite(tl)
        radius = np.where(
            dev > np.maximum(0.25 * tl, 1e-9),  # tl is inf right after a start
            np.minimum(self._radius, 0.5 * tl),
            np.where(grow, np.minimum(2.0 * self._radius, self.cap), self._radius),
        )
        radius = np.maximum(radius, 1e-6 * self.cap)
        t = descent.newton_slide(
            m, pieces, psi, U, inv_uu, radius, self.params.damping, self.convex
        )
        rev = dot(t, self._last_step) < 0.0
        t_len = np.sqrt(dot(t, t))
        if m.landed is None or np.all(m.landed):
            self._radius = np.where(rev, 0.5 * radius, radius)
            self._last_step = t
            self._last_len = t_len
        else:  # not landed: keep the radius this step's checks set, no step to judge next
            ok = m.landed
            self._radius = np.where(ok & rev, 0.5 * radius, radius)
            self._last_step = np.where(ok[..., None], t, self._last_step)
            self._last_len = np.where(ok, t_len, np.inf)
        return t

    # ------------------------------------------------------------------ helpers
    def _stack(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """x and y in one (2, ...) buffer (one evaluation for both)."""
        buf = self._buf
        if buf is None or buf.shape[1:] != x.shape:
            buf = self._buf = np.empty((2, *x.shape))
        buf[0] = x
        buf[1] = y
        return buf

    @staticmethod
    def _split(pieces: Evaluation) -> tuple[Evaluation, Evaluation]:
        b, G, H = pieces
        return (
            (b[0], G[0], None if H is None else H[0]),
            (b[1], G[1], None if H is None else H[1]),
        )

    def _penetration(
        self,
        A: np.ndarray,
        U: np.ndarray,
        s: np.ndarray,
        psi_r: np.ndarray,
        N: np.ndarray,
        dist_axis: np.ndarray,
        touch: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The axis touches or enters the shape: sample the segment (its ends, the crossing
        and points on either side of it) and report the deepest sample, its depth (first
        order) and the normal of the nearest boundary piece there."""
        S = np.stack(
            [
                np.zeros_like(s),
                np.ones_like(s),
                s,
                0.5 * s,
                0.5 * (s + 1.0),
                0.25 * s,
                0.75 * s + 0.25,
                0.75 * s,
                0.25 * s + 0.75,
            ]
        )
        pts = A + S[..., None] * U
        pieces = self.evaluator.evaluate(pts, 1)
        ins, dep = descent.inside_depth(pieces)
        dep = np.where(ins, dep, -1.0)
        k = np.argmax(dep, axis=0)[None]
        best = np.take_along_axis(dep, k, axis=0)[0]
        pen = touch & (best >= 0.0)
        s_b = np.take_along_axis(S, k, axis=0)[0]
        x_b = A + s_b[..., None] * U
        nb = np.take_along_axis(descent.top_normal(pieces), k[..., None], axis=0)[0]
        q_b = x_b + np.maximum(best, 0.0)[..., None] * nb
        return (
            np.where(pen, s_b, s),
            np.where(pen[..., None], q_b, psi_r),
            np.where(pen[..., None], nb, N),
            np.where(pen, -np.maximum(best, 0.0), dist_axis),
        )
