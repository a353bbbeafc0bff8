"""The thesis's dynamic steepest-descent closest-point system (4.9)-(4.18), on arrays.

A point psi (in the shape's canonical frame) descends onto the boundary Z = 0 (the K1 term,
(4.10)-(4.11)) and slides along it towards the segment (the K2 term, (4.13)-(4.14)); the
segment point p(psi) is in closed form (4.12). With the erratum of (4.10)/(4.15) corrected (the
boundary term descends) the continuous system reads

    psi_dot = K2 S(n) F / |S(n) F| - K1 sign(Z) n,    F = o_i + p(psi) (o_{i+1} - o_i) - psi,

with the conventions (4.16)-(4.17) (a zero vector is not normalized). Two discrete step rules:

``"sliding"``
    Explicit Euler of that system with step h: the thesis as written. Sliding mode: psi
    chatters about the equilibrium with an amplitude of about K h (1 mm for K = 1 m/s at 1 kHz),
    and converges no faster than K h per step.

``"newton"`` (default)
    The same two directions with *variable step lengths* (the idea of section 4.5). The
    boundary term is the Newton projection -Z grad Z / |grad Z|^2 (the length that zeroes the
    linearized Z). The sliding term is the Riemannian Newton step of f(psi) = |p(psi) - psi|^2/2
    on the boundary: solve (S (Q + lambda Hess Z) S + (I - S)) t = S F, with S = S(n) (1.5),
    Q = I - u u^T / |u|^2 (the Hessian of f while p is inside the segment, I at an end) and
    lambda = grad Z . F / |grad Z|^2. It is the thesis's K2 direction preconditioned by the
    curvature: the step vanishes at the equilibrium (no chatter) and converges quadratically.
    Every step is capped (a trust region, the counterpart of the gains' speed limit). The
    projection comes first and the slide starts from the projected point.

    Shapes that are R-function intersections (boxes, cylinders, :class:`Intersection`) are
    handled piece by piece (the rows of J_beta, (4.25)): the projection is onto all pieces
    that are active or violated at once, and the slide runs in the tangent space of the
    pieces with positive multipliers, so that edges and corners, where grad Z jumps, are
    reached exactly instead of chattered around.

All functions broadcast over leading dimensions (pairs); parameters broadcast against them.
A shape's "pieces" are ``(b (..., n), G (..., n, 3), H (..., n, 3, 3) or None)``. ``inv_uu``
is 1 / |U|^2 (0 for a zero-length segment), computed once per update.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from escort.geometry.base import TINY_GRADIENT, Evaluation
from escort.geometry.fast_ops import dot, matvec
from escort.geometry.rfunctions import r_combine

__all__ = [
    "UNIT_X",
    "Measure",
    "Projection",
    "at_segment",
    "default_start",
    "far_side",
    "inside_depth",
    "measure",
    "newton_slide",
    "newton_step",
    "project",
    "segment_point",
    "sliding_step",
    "top_normal",
]

#: A per-pair parameter broadcasting against the pairs (a cap, a level [m]) or one number.
Scalars = np.ndarray | float

#: The local x axis: the fallback direction where a normal is undefined.
UNIT_X = np.array([1.0, 0.0, 0.0])
_EY = np.array([0.0, 1.0, 0.0])
_I3 = np.eye(3)
# cos of the angle between F and the normal beyond which psi is on the far side (150 deg): wider
# angles would also catch the back of a thin shape's rim next to the closest point.
FAR_COS = 0.866
#: Pieces whose first-order signed distance is above -ACTIVE_TOL [m] are active.
ACTIVE_TOL = 1e-8


_dot = dot


def _unit(v: np.ndarray, fallback: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    n2 = _dot(v, v)
    ok = n2 > 1e-60
    out = v / np.sqrt(np.where(ok, n2, 1.0))[..., None]
    return np.where(ok[..., None], out, fallback), ok


def _capped(step: np.ndarray, cap: Scalars) -> np.ndarray:
    ln = np.sqrt(_dot(step, step))
    return step * np.minimum(1.0, cap / (ln + 1e-300))[..., None]


def inverse_length2(U: np.ndarray) -> np.ndarray:
    """1 / |U|^2, or 0 for a zero-length segment (then p(psi) is its single point)."""
    uu = _dot(U, U)
    return np.where(uu > 1e-24, 1.0 / np.where(uu > 1e-24, uu, 1.0), 0.0)


def segment_point(
    psi: np.ndarray, A: np.ndarray, U: np.ndarray, inv_uu: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4.12): ``(s_raw, s, P)``, the unsaturated and saturated parameter of the segment point
    P = A + s U closest to psi."""
    s_raw = _dot(U, psi - A) * inv_uu
    s = np.minimum(np.maximum(s_raw, 0.0), 1.0)
    return s_raw, s, A + s[..., None] * U


def default_start(
    A: np.ndarray,
    U: np.ndarray,
    inv_uu: np.ndarray,
    center: np.ndarray,
    radius: Scalars,
    mask: np.ndarray,
) -> np.ndarray:
    """A start psi0 on the bounding sphere, on the side of the segment (section 4.3.1).

    ``center`` (.., 3) and ``radius`` (..) of the bounding sphere in the canonical frame and
    ``mask`` (.., 3) its metric ((1, 1, 0) for planar prisms: a bounding cylinder along z).
    """
    Um = U * mask
    um = _dot(Um, Um)
    inv_m = np.where(um > 1e-24, 1.0 / np.where(um > 1e-24, um, 1.0), 0.0)
    _, s, _ = segment_point(center * mask, A * mask, Um, inv_m)
    P = A + s[..., None] * U
    d = (P - center) * mask
    # The centre lies on the segment: any direction perpendicular to it will do.
    planar = mask[..., 2:] == 0.0
    helper = np.where(np.abs(U[..., :1]) < 0.9 * np.sqrt(_dot(U, U))[..., None], UNIT_X, _EY)
    perp = np.where(
        planar, np.stack([-U[..., 1], U[..., 0], 0.0 * U[..., 2]], axis=-1), np.cross(U, helper)
    )
    fb, _ = _unit(perp, UNIT_X)
    dirn, _ = _unit(d, fb)
    start = center + np.asarray(radius)[..., None] * dirn
    # Planar prisms: keep the segment's height so that a planar scene stays in its plane.
    return np.where(mask == 0.0, P, start)


def normal(pieces: Evaluation) -> np.ndarray:
    """Unit outward normal grad Z / |grad Z| from the pieces (x axis where it vanishes)."""
    b, G, _ = pieces
    g = G[..., 0, :] if b.shape[-1] == 1 else r_combine(b, G)[1]
    gg = _dot(g, g)
    ok = gg > TINY_GRADIENT**2
    return np.where(ok[..., None], g / np.sqrt(np.where(ok, gg, 1.0))[..., None], UNIT_X)


def _max_last(x: np.ndarray) -> np.ndarray:
    """max over the (short) last axis; two columns without the reduction machinery."""
    if x.shape[-1] == 2:
        return np.maximum(x[..., 0], x[..., 1])
    return np.max(x, axis=-1)


def _working_set(
    b: np.ndarray, G: np.ndarray, gn2: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    gn2 = dot(G, G) if gn2 is None else gn2
    okp = gn2 > TINY_GRADIENT**2
    sd = np.where(okp, b / np.sqrt(np.where(okp, gn2, 1.0)), -np.inf)
    top = sd >= _max_last(sd)[..., None]
    return okp & ((sd >= -ACTIVE_TOL) | top), okp & top


def _gram(Gw: np.ndarray, W: np.ndarray) -> np.ndarray:
    n = W.shape[-1]
    eye = np.eye(n)
    return Gw @ np.swapaxes(Gw, -1, -2) + eye * (~W)[..., None, :] + 1e-14 * eye


def _gram_solve(Gw: np.ndarray, W: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """(Gw Gw^T + diag(not W) + eps I)^-1 rhs for rhs (..., n, k); closed form for two pieces
    (a cylinder: side and caps), LAPACK otherwise."""
    if W.shape[-1] != 2:
        return np.linalg.solve(_gram(Gw, W), rhs)
    g0, g1 = Gw[..., 0, :], Gw[..., 1, :]
    a = (dot(g0, g0) + (~W[..., 0] + 1e-14))[..., None]
    d = (dot(g1, g1) + (~W[..., 1] + 1e-14))[..., None]
    b = dot(g0, g1)[..., None]
    inv_det = 1.0 / (a * d - b * b)
    r0, r1 = rhs[..., 0, :], rhs[..., 1, :]
    out = np.empty(rhs.shape)
    out[..., 0, :] = (d * r0 - b * r1) * inv_det
    out[..., 1, :] = (a * r1 - b * r0) * inv_det
    return out


class Projection(NamedTuple):
    """psi projected onto the boundary, with what the slide reuses."""

    psi_p: np.ndarray  # (..., 3) psi after the (capped) Newton projection
    n: np.ndarray  # (..., 3) unit outward normal at psi (zero where grad Z vanishes)
    off: np.ndarray  # (...,) first-order signed distance of psi from the boundary [m]
    aux: tuple
    landed: np.ndarray | None = None  # (...,) bool: the projection reached the boundary


class Measure(NamedTuple):
    """psi projected onto the boundary and its segment point, with what the slide reuses."""

    psi_p: np.ndarray  # (..., 3) psi after the (capped) Newton projection
    s_raw: np.ndarray  # (...,) unsaturated segment parameter of psi_p (4.12)
    s: np.ndarray  # (...,) saturated
    P: np.ndarray  # (..., 3) the segment point p(psi_p)
    F: np.ndarray  # (..., 3) P - psi_p (4.13)
    n: np.ndarray  # (..., 3) unit outward normal at psi (zero where grad Z vanishes)
    off: np.ndarray  # (...,) first-order signed distance of psi from the boundary [m]
    aux: tuple
    landed: np.ndarray | None = None  # (...,) bool: the projection reached the boundary


def _projection_step(
    b: np.ndarray,
    g: np.ndarray,
    gg: np.ndarray,
    inv_gn: np.ndarray,
    H: np.ndarray | None,
    n: np.ndarray,
    cap: Scalars,
    level: Scalars,
) -> tuple[np.ndarray, np.ndarray]:
    """The move of psi onto the level set at signed distance ``level`` along -grad beta.

    First order it is Newton's -beta grad / |grad|^2. With the Hessian it takes the root of
    the quadratic model beta - tau |g|^2 + tau^2 g.Hg / 2 along the line (exact for spheres
    and ellipsoids): far from a thin ellipsoid the first-order step overshoots through it and
    the projection would never settle. Without a root (a point beside a thin ellipsoid, the
    line passes it by) it takes the closest point of the model's zero set instead
    (:func:`_curved_projection`). Capped at ``cap``. Returns the move and whether it landed
    (a root along the line within the cap): where it did not, the slide waits for the next
    step, which starts from the projected point with its own normal.
    """
    target = b - level / inv_gn  # beta at the offset, first order
    root = True
    if H is None:
        tau = target / np.maximum(gg, TINY_GRADIENT**2)
    else:  # (no root: the curved projection below replaces the step)
        disc = gg * gg - 2.0 * target * dot(g, matvec(H, g))
        root = disc >= 0.0
        tau = (target + target) / (gg + np.sqrt(np.maximum(disc, 0.0)) + 1e-300)
    length = tau / inv_gn  # signed length along n
    alen = np.abs(length)
    step = (length * np.maximum(-1.0, -cap / (alen + 1e-300)))[..., None] * n
    if H is not None and not np.all(root):
        # Still not landed: the slide needs the normal at the projected point, next step.
        miss = ~np.broadcast_to(root, b.shape)
        step = np.array(step)
        cap_m = np.broadcast_to(cap, b.shape)[miss]
        step[miss] = _curved_projection(target[miss], g[miss], H[miss], cap_m)
    return step, root & (alen <= cap)


def _curved_projection(
    target: np.ndarray, g: np.ndarray, H: np.ndarray, cap: Scalars, iterations: int = 12
) -> np.ndarray:
    """The closest point of the quadratic model's zero set where the line along -grad misses
    it (a point beside a thin ellipsoid): delta = -nu (I + nu H)^-1 g with the multiplier nu
    solving the secular equation f(nu) = target - sum gt^2 nu (1 + nu w / 2) / (1 + nu w)^2 = 0
    in the eigenbasis (w, V) of H (convexified). f decreases and is convex, so Newton from
    nu = 0 climbs to the root without overshoot (or, without a root, towards the model's
    minimum). Exact for ellipsoids and spheres. Rows are the (few) missed pairs; returns the
    capped step."""
    w, V = np.linalg.eigh(H)
    w = np.maximum(w, 0.0)
    gt = np.einsum("...ji,...j->...i", V, g)
    gt2 = gt * gt
    nu = np.zeros_like(target)
    for _ in range(iterations):
        u = 1.0 + nu[..., None] * w
        f = target - np.sum(gt2 * nu[..., None] * (1.0 + 0.5 * nu[..., None] * w) / u**2, -1)
        df = np.sum(gt2 / u**3, axis=-1)  # -f'
        nu = nu + f / np.maximum(df, 1e-300)
    delta = matvec(V, -nu[..., None] * gt / (1.0 + nu[..., None] * w))
    return _capped(delta, cap)


def project(
    psi: np.ndarray, pieces: Evaluation, cap: Scalars, project: bool = True, level: Scalars = 0.0
) -> Projection:
    """The K1 half of a step: Newton projection of psi onto the (active pieces') boundary.
    It does not depend on the segment, so the projection of a step serves the next too.

    A smooth piece is projected onto its first-order offset at signed distance ``level`` [m]
    (a tiny positive number): the offset of a convex shape is smooth even where the shape
    has an edge (a cylinder's rim), so the slide never sits on a kink of grad beta. The
    caller takes ``level`` back along the distance vector when it reports the point.
    """
    b, G, H = pieces
    if b.shape[-1] == 1:
        g = G[..., 0, :]
        gg = _dot(g, g)
        # Where grad Z vanishes (g == 0 exactly) n = 0 and the projection does nothing.
        inv_gn = 1.0 / np.sqrt(np.maximum(gg, TINY_GRADIENT**2))
        n = g * inv_gn[..., None]
        off = b[..., 0] * inv_gn  # first-order signed distance to the boundary
        landed = None
        if project:
            step, landed = _projection_step(b[..., 0], g, gg, inv_gn, None if H is None
                                            else H[..., 0, :, :], n, cap, level)  # fmt: skip
            psi = psi + step
        aux: tuple = (g, inv_gn)
    else:
        gn2 = dot(G, G)
        W, top = _working_set(b, G, gn2)
        if (np.sum(W, axis=-1) == 1).all():
            # One active piece everywhere (a face, a cylinder's side or cap): the smooth step
            # on that piece; the slide's ratio test still watches the others.
            if b.shape[-1] == 2:
                g = np.where(W[..., 0, None], G[..., 0, :], G[..., 1, :])
                b1 = np.where(W[..., 0], b[..., 0], b[..., 1])
                H1 = (
                    None
                    if H is None
                    else np.where(W[..., 0, None, None], H[..., 0, :, :], H[..., 1, :, :])
                )
            else:
                g = np.sum(G * W[..., None], axis=-2)
                b1 = np.sum(b * W, axis=-1)
                H1 = None if H is None else np.sum(H * W[..., None, None], axis=-3)
            gg = dot(g, g)
            inv_gn = 1.0 / np.sqrt(np.maximum(gg, TINY_GRADIENT**2))
            n = g * inv_gn[..., None]
            off = b1 * inv_gn
            landed = None
            if project:
                step, landed = _projection_step(b1, g, gg, inv_gn, H1, n, cap, level)
                psi = psi + step
            return Projection(psi, n, off, ("one", g, inv_gn, H1, W), landed)
        Gw = G * W[..., None]
        inv_gn = 1.0 / np.sqrt(np.maximum(gn2, TINY_GRADIENT**2))
        off = _max_last(np.where(W, b * inv_gn, -np.inf))
        if project:
            y = _gram_solve(Gw, W, (b * W)[..., None])[..., 0]
            psi = psi - _capped(np.sum(y[..., None] * Gw, axis=-2), cap)
        # The normal: the mean of the active pieces' unit normals (an edge's bisector).
        nsum = np.sum(Gw * inv_gn[..., None], axis=-2)
        n = nsum / np.sqrt(np.maximum(dot(nsum, nsum), 1e-300))[..., None]
        aux = (W, top, Gw)
        landed = None
    return Projection(psi, n, off, aux, landed)


def at_segment(pr: Projection, A: np.ndarray, U: np.ndarray, inv_uu: np.ndarray) -> Measure:
    """The segment point (4.12) of a projected psi and the distance vector F (4.13)."""
    s_raw, s, P = segment_point(pr.psi_p, A, U, inv_uu)
    return Measure(pr.psi_p, s_raw, s, P, P - pr.psi_p, pr.n, pr.off, pr.aux, pr.landed)


def measure(
    psi: np.ndarray,
    pieces: Evaluation,
    A: np.ndarray,
    U: np.ndarray,
    inv_uu: np.ndarray,
    cap: Scalars,
    project_: bool = True,
    level: Scalars = 0.0,
) -> Measure:
    """:func:`project` then :func:`at_segment`."""
    return at_segment(project(psi, pieces, cap, project_, level), A, U, inv_uu)


def _solve(Hs: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.solve(Hs, rhs)
    except np.linalg.LinAlgError:  # exactly singular metric somewhere: plain gradient steps
        return rhs


def newton_slide(
    m: Measure,
    pieces: Evaluation,
    psi: np.ndarray,
    U: np.ndarray,
    inv_uu: np.ndarray,
    cap: Scalars,
    mu: float = 1e-9,
    convex: bool = True,
) -> np.ndarray:
    """The K2 half of a ``"newton"`` step: the capped Riemannian Newton step t (module
    docstring) from ``m.psi_p`` along the boundary; ``psi`` is the point before projection.
    Zero where the projection did not land on the boundary (``m.landed``): the slide's model
    holds on the boundary only, and off it (a point beside a thin ellipsoid's rim, projected
    along a gradient that passes it by) it would walk away from the shape."""
    t = _newton_slide(m, pieces, psi, U, inv_uu, cap, mu, convex)
    if m.landed is not None and not np.all(m.landed):
        t = t * m.landed[..., None]
    return t


def _newton_slide(
    m: Measure,
    pieces: Evaluation,
    psi: np.ndarray,
    U: np.ndarray,
    inv_uu: np.ndarray,
    cap: Scalars,
    mu: float,
    convex: bool,
) -> np.ndarray:
    b, G, H = pieces
    F = m.F
    w = ((m.s_raw > 0.0) & (m.s_raw < 1.0)) * inv_uu
    M = (1.0 + mu) * _I3 - U[..., :, None] * (U * w[..., None])[..., None, :]
    if b.shape[-1] == 1:
        return _slide_one(m, m.aux[1], H[..., 0, :, :] if H is not None else None, M, cap, convex)
    if isinstance(m.aux[0], str):  # one active piece
        _, _, inv_gn, H1, W = m.aux
        t = _slide_one(m, inv_gn, H1, M, cap, convex)
        b_lin = b + dot(G, (m.psi_p - psi)[..., None, :])
        return t * _ratio(G, t, b_lin, W)[..., None]
    W, top, Gw = m.aux
    GF = dot(Gw, F[..., None, :])
    lam = _gram_solve(Gw, W, GF[..., None])[..., 0]
    W2 = W & (lam > 0.0)
    W2 = np.where(np.any(W2, axis=-1, keepdims=True), W2, top)
    Gw2 = G * W2[..., None]
    rhs = np.concatenate([Gw2, dot(Gw2, F[..., None, :])[..., None]], axis=-1)
    X = _gram_solve(Gw2, W2, rhs)
    S = _I3 - np.swapaxes(Gw2, -1, -2) @ X[..., :3]
    if H is not None:
        lam2 = np.maximum(X[..., 3], 0.0) * W2
        M = M + np.einsum("...i,...ijk->...jk", lam2, H)
    SF = matvec(S, F)
    t = _solve(S @ M @ S + (_I3 - S), SF[..., None])[..., 0]
    t = _capped(np.where((_dot(t, SF) > 0.0)[..., None], t, SF), cap)
    # Ratio test of active-set methods: stop where the step would cross the boundary of a
    # piece outside the working set (e.g. slide across a cylinder's cap onto its rim, not
    # past it). If a piece just dropped (negative multiplier) blocks the Newton step, take
    # the projected gradient instead, which leaves that piece inwards.
    b_lin = b + dot(G, (m.psi_p - psi)[..., None, :])
    alpha_n = _ratio(G, t, b_lin, W2)
    use_n = alpha_n >= 0.1
    if use_n.all():
        return t * alpha_n[..., None]
    t_g = _capped(SF, cap)
    alpha_g = _ratio(G, t_g, b_lin, W2)
    return np.where(use_n[..., None], t * alpha_n[..., None], t_g * alpha_g[..., None])


def _slide_one(
    m: Measure, inv_gn: np.ndarray, H: np.ndarray | None, M: np.ndarray, cap: Scalars, convex: bool
) -> np.ndarray:
    """The Riemannian Newton slide on one smooth piece (1 / |grad|, Hessian H or None)."""
    F, n = m.F, m.n
    Fn = _dot(n, F)
    SF = F - Fn[..., None] * n
    if H is not None:
        M = M + np.abs(Fn * inv_gn)[..., None, None] * H
    # t = argmin over the tangent plane: M t = SF - nu n with n . t = 0 (Schur complement).
    X = _solve(M, np.stack([SF, n], axis=-1))
    x, y = X[..., 0], X[..., 1]
    t = x - (_dot(n, x) / (_dot(n, y) + 1e-300))[..., None] * y
    if not convex:
        t = np.where((_dot(t, SF) > 0.0)[..., None], t, SF)
    return _capped(t, cap)


def newton_step(
    psi: np.ndarray,
    pieces: Evaluation,
    A: np.ndarray,
    U: np.ndarray,
    inv_uu: np.ndarray,
    cap: Scalars,
    mu: float = 1e-9,
    convex: bool = True,
    level: Scalars = 0.0,
) -> np.ndarray:
    """One full ``"newton"`` iteration (projection, then slide): returns the new psi."""
    cap = np.asarray(cap)
    m = measure(psi, pieces, A, U, inv_uu, cap, level=level)
    return m.psi_p + newton_slide(m, pieces, psi, U, inv_uu, cap, mu, convex)


def _ratio(G: np.ndarray, t: np.ndarray, b_lin: np.ndarray, W2: np.ndarray) -> np.ndarray:
    """Largest fraction in [0, 1] of the step t keeping the pieces outside W2 non-positive."""
    Gt = dot(G, t[..., None, :])
    slack = np.maximum(-b_lin, 0.0)
    # Blocked within the step (ratio < 1); the others give 1, as the final min would, and are
    # not divided (a tiny Gt would overflow).
    block = (Gt > 0.0) & ~W2 & (b_lin < ACTIVE_TOL) & (slack < Gt)
    ratio = slack / np.where(block, Gt, 1.0)
    return np.minimum(-_max_last(-np.where(block, ratio, 1.0)), 1.0)


def sliding_step(
    psi: np.ndarray,
    pieces: Evaluation,
    A: np.ndarray,
    U: np.ndarray,
    inv_uu: np.ndarray,
    h: float,
    k1: float,
    k2: float,
) -> np.ndarray:
    """One explicit-Euler step of the thesis's system (4.15) (descending; 4.16-4.17)."""
    b, G, _ = pieces
    z = b[..., 0] if b.shape[-1] == 1 else r_combine(b, G)[0]
    n = normal(pieces)
    _, _, P = segment_point(psi, A, U, inv_uu)
    F = P - psi
    Ft = F - _dot(F, n)[..., None] * n
    dir_t, _ = _unit(Ft, 0.0)
    dir_n = -np.sign(z)[..., None] * n
    return psi + h * (k2 * dir_t + k1 * dir_n)


def far_side(pieces: Evaluation, F: np.ndarray, settle: np.ndarray) -> np.ndarray:
    """True where psi sits on the far side of the shape from the segment: psi is on the
    boundary (within ``settle`` [m], first order) and F makes an angle of more than 150 degrees
    with the normal of every active piece (the unstable equilibrium of section 4.3.1 and its
    neighbourhood). The estimator restarts such pairs."""
    b, G, _ = pieces
    fn = np.sqrt(_dot(F, F))
    if b.shape[-1] == 1:
        g = G[..., 0, :]
        gn = np.sqrt(_dot(g, g))
        return (np.abs(b[..., 0]) <= settle * gn) & (_dot(g, F) < -FAR_COS * gn * fn)
    W, _ = _working_set(b, G)
    gn = np.sqrt(dot(G, G))
    on = np.all((np.abs(b) <= settle[..., None] * gn) | ~W, axis=-1)
    behind = dot(G, F[..., None, :]) < -FAR_COS * gn * fn[..., None]
    return on & np.all(behind | ~W, axis=-1) & np.any(W, axis=-1)


def top_normal(pieces: Evaluation) -> np.ndarray:
    """Unit gradient of the most active piece (the nearest boundary from inside)."""
    b, G, _ = pieces
    gn2 = dot(G, G)
    okp = gn2 > TINY_GRADIENT**2
    gn = np.sqrt(np.where(okp, gn2, 1.0))
    sd = np.where(okp, b / gn, -np.inf)
    k = np.argmax(sd, axis=-1)
    g = np.take_along_axis(G / gn[..., None], k[..., None, None], axis=-2)[..., 0, :]
    ok = np.take_along_axis(okp, k[..., None], axis=-1)[..., 0]
    return np.where(ok[..., None], g, UNIT_X)


def inside_depth(pieces: Evaluation) -> tuple[np.ndarray, np.ndarray]:
    """(inside, depth): Z < 0 and the first-order depth min_i (-beta_i / |grad beta_i|)."""
    b, G, _ = pieces
    if b.shape[-1] == 1:
        b0 = b[..., 0]
        gg = _dot(G[..., 0, :], G[..., 0, :])
        ok = gg > TINY_GRADIENT**2
        return b0 < 0.0, np.where(ok, np.maximum(-b0, 0.0) / np.sqrt(np.where(ok, gg, 1.0)), 0.0)
    gn2 = dot(G, G)
    okp = gn2 > TINY_GRADIENT**2
    sd = np.where(okp, b / np.sqrt(np.where(okp, gn2, 1.0)), -np.inf)
    worst = np.max(sd, axis=-1)
    depth = np.where(np.isfinite(worst), np.maximum(-worst, 0.0), 0.0)
    return np.max(b, axis=-1) < 0.0, depth
