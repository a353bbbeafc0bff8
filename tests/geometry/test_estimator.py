"""The distance estimator against coal and closed forms: accuracy, degenerate cases, tracking,
composites, planar scenes, rates, broad phase, masks and the two step rules."""

from __future__ import annotations

import numpy as np
import pytest
from finite_difference import derivative

from escort.errors import ShapeError
from escort.geometry import (
    Box,
    Capsule,
    Cylinder,
    DistanceEstimator,
    Ellipsoid,
    ExactDistance,
    HalfSpace,
    Intersection,
    Linear,
    Obstacle,
    Oscillating,
    PairGrid,
    Sphere,
    Static,
    Superellipse,
    Superellipsoid,
    Union,
    closest_points,
)
from escort.spatial import exp_so3

from ._helpers import golden as _golden
from ._helpers import point_ellipsoid_distance

PRIMITIVES = {
    "sphere": lambda r: Sphere([0.0, 0.0, 0.0], r.uniform(0.1, 0.4)),
    "halfspace": lambda r: HalfSpace([0.0, 0.0, 1.0], r.uniform(-0.2, 0.2)),
    "box": lambda r: Box([0.0, 0.0, 0.0], r.uniform(0.05, 0.4, 3)),
    "ellipsoid": lambda r: Ellipsoid([0.0, 0.0, 0.0], r.uniform(0.08, 0.4, 3)),
    "capsule": lambda r: Capsule([0.0, 0.0, -0.2], [0.0, 0.1, 0.2], r.uniform(0.03, 0.2)),
    "cylinder": lambda r: Cylinder([0.0, 0.0, 0.0], r.uniform(0.05, 0.3), r.uniform(0.05, 0.4)),
}


def _scene(kind, rng, M=20, K=50, spread=1.2):
    """M randomly posed obstacles of one kind and K random robot capsules: K*M pairs."""
    obstacles = []
    for _ in range(M):
        R = exp_so3(rng.normal(size=3) * 2.0)
        obstacles.append(Obstacle(PRIMITIVES[kind](rng), Static(rng.uniform(-0.5, 0.5, 3), R)))
    a = rng.uniform(-spread, spread, size=(K, 3))
    b = a + rng.normal(size=(K, 3)) * 0.4
    b[: K // 10] = a[: K // 10]  # some points
    radii = rng.uniform(0.0, 0.05, K)
    return obstacles, np.stack([a, b], axis=1), radii


def _oracle(obstacles, seg, radii):
    return ExactDistance(obstacles, gjk_tolerance=1e-11).distances(0.0, seg, radii)


@pytest.mark.parametrize("closed_form", [True, False], ids=["closed", "descent"])
@pytest.mark.parametrize("kind", sorted(PRIMITIVES))
def test_matches_coal_on_1000_random_poses(kind, closed_form, rng):
    obstacles, seg, radii = _scene(kind, rng)
    est = DistanceEstimator(obstacles, len(seg), radii, sensing_range=10.0, closed_form=closed_form)
    c = est.converge(0.0, seg, max_iterations=300)
    ex = _oracle(obstacles, seg, radii)
    assert isinstance(c, PairGrid)
    assert c.distance.shape == (50, 20)
    for f in (c.distance, c.d_dot, c.segment_param, c.robot_point, c.obstacle_point, c.normal):
        assert np.all(np.isfinite(f))
    clear = ex.distance > 1e-6
    assert clear.sum() > 300
    err = np.abs(c.distance - ex.distance)[clear]
    assert err.max() < 1e-6, f"max error {err.max():.2e}"
    # Witness points are consistent: d = |p2 - p1| with the robot point on the capsule surface.
    gap = np.linalg.norm(c.robot_surface_point() - c.obstacle_point, axis=-1)
    assert gap[clear] == pytest.approx(c.distance[clear], abs=1e-9)
    assert np.allclose(np.linalg.norm(c.normal, axis=-1), 1.0)
    axis = c.robot_point - c.obstacle_point
    assert np.all(np.sum(axis * c.normal, axis=-1)[clear] > 0)  # from obstacle to robot
    assert np.all((c.segment_param >= 0) & (c.segment_param <= 1))
    P = seg[:, None, 0] + c.segment_param[..., None] * (seg[:, None, 1] - seg[:, None, 0])
    assert c.robot_point == pytest.approx(P)
    # The obstacle point is on the obstacle's surface.
    for m, ob in enumerate(obstacles):
        b, g = ob.value_and_gradient(0.0, c.obstacle_point[:, m])
        sd = b / np.linalg.norm(g, axis=-1)
        assert np.abs(sd[clear[:, m]]).max() < 1e-7
    # Penetration agrees with coal wherever coal is clear of zero.
    sure = np.abs(ex.distance) > 1e-6
    assert np.all(c.penetrating[sure] == (ex.distance[sure] < 0))


def _degenerate_segments(shape):
    """Zero-length, through the centre, parallel to a face, touching, penetrating."""
    c, r = shape.bounding_sphere()
    if not np.isfinite(r):
        c, r = np.array([0.0, 0.0, -0.3]), 0.5
    e = np.eye(3)
    up = e[2] if isinstance(shape, HalfSpace) else e[0]
    segs = [
        [c + 3 * r * up, c + 3 * r * up],  # a point outside
        [c, c],  # a point at the centre
        [c - 2 * r * e[0], c + 2 * r * e[0]],  # through the centre
        [c - 2 * r * e[1], c + 2 * r * e[1]],
        [c + 2 * r * (e[2] - e[0]), c + 2 * r * (e[2] + e[0])],  # parallel to a face
        [c + 0.1 * (e[1] + e[2] - e[0]), c + 0.1 * (e[0] - e[1]) + 0.05 * e[2]],  # inside
    ]
    top = c + r * e[2]
    for _ in range(60):  # Newton steps to a boundary point above the centre
        b = shape.value(top)
        top = top - (b / max(np.linalg.norm(shape.gradient(top)), 1e-9)) * e[2]
    segs.append([top - 0.2 * e[0], top + 0.2 * e[0]])  # touching
    segs.append([top, top + 0.3 * e[2]])  # touching with an end
    return np.array(segs, dtype=float)


ALL_SHAPES = {
    "sphere": Sphere([0.1, 0, 0], 0.3),
    "halfspace": HalfSpace([0, 0, 1], 0.0),
    "box": Box([0, 0.1, 0], [0.3, 0.2, 0.25], [0.2, 0.1, 0.0]),
    "ellipsoid": Ellipsoid([0, 0, 0.1], [0.3, 0.2, 0.25], [0.2, 0.1, 0.0]),
    "capsule": Capsule([0, 0, -0.2], [0, 0, 0.2], 0.1),
    "cylinder": Cylinder([0, 0, 0], 0.2, 0.3),
    "superellipsoid": Superellipsoid([0, 0, 0], [0.3, 0.2, 0.25], 6.0),
    "intersection": Intersection(Sphere([0, 0, 0], 0.3), Box([0.1, 0, 0], [0.25, 0.25, 0.25])),
    "union": Union(Sphere([0, 0, 0], 0.2), Box([0.3, 0, 0], [0.2, 0.1, 0.1])),
    "rectangle": Box([0.0, 0.0], [0.3, 0.2], 0.3),
    "stadium": Capsule([0.0, 0.0], [0.3, 0.1], 0.1),
}


@pytest.mark.parametrize("closed_form", [True, False], ids=["closed", "descent"])
@pytest.mark.parametrize("name", sorted(ALL_SHAPES))
@pytest.mark.parametrize("step", ["newton", "sliding"])
def test_degenerate_cases_never_nan(name, closed_form, step):
    shape = ALL_SHAPES[name]
    seg = _degenerate_segments(shape)
    est = DistanceEstimator(
        [shape], len(seg), 0.02, sensing_range=5.0, closed_form=closed_form, step=step
    )
    vel = np.ones_like(seg)
    for _ in range(30):
        c = est.update(0.0, seg, vel)
        for f in (c.distance, c.d_dot, c.segment_param, c.robot_point, c.obstacle_point):
            assert np.all(np.isfinite(f))
        assert np.allclose(np.linalg.norm(c.normal, axis=-1), 1.0)
    # Inside and through-the-centre segments penetrate; the outside point does not.
    assert not c.penetrating[0, 0]
    assert c.penetrating[1, 0]
    assert c.penetrating[2, 0]
    assert c.penetrating[5, 0]
    assert c.distance[1, 0] < 0


@pytest.mark.parametrize(
    ("shape", "closed_form"),
    [
        (Sphere([0, 0, 0], 0.2), True),
        (Sphere([0, 0, 0], 0.2), False),
        (Ellipsoid([0, 0, 0], [0.2, 0.3, 0.15], [0.3, 0.2, 0.1]), False),
        (Cylinder([0, 0, 0], 0.2, 0.3, [0.3, 0.2, 0.1]), False),
        (Box([0, 0, 0], [0.2, 0.3, 0.15], [0.3, 0.2, 0.1]), False),
    ],
    ids=["sphere", "sphere-descent", "ellipsoid", "cylinder", "box-descent"],
)
def test_tracks_an_obstacle_moving_at_1_m_per_s(shape, closed_form):
    """At 1 kHz, warm-started, one iteration per step: error below 1 mm after 50 ms."""
    seg = np.array([[[0.0, -0.5, 0.0], [0.0, 0.5, 0.3]]])
    ob = Obstacle(shape, Linear([-0.6, 0.0, 0.55], [1.0, 0.0, 0.0]))
    est = DistanceEstimator([ob], 1, 0.05, sensing_range=1.0, closed_form=closed_form)
    exact = ExactDistance([ob], gjk_tolerance=1e-10)
    errors = []
    for i in range(1201):
        t = i * 1e-3
        c = est.update(t, seg, dt=1e-3)
        if t >= 0.05:
            errors.append(abs(c.distance[0, 0] - exact.distances(t, seg, 0.05).distance[0, 0]))
    assert max(errors) < 1e-3
    assert np.median(errors) < 1e-5


def test_boxes_in_closed_form_too(rng):
    """``closed_form="all"``: boxes by the exact segment-box closed form, equal to coal."""
    obstacles, seg, radii = _scene("box", rng)
    est = DistanceEstimator(obstacles, len(seg), radii, sensing_range=10.0, closed_form="all")
    assert est.method(0) == "box"
    c = est.update(0.0, seg)  # exact at once: no iterations
    ex = _oracle(obstacles, seg, radii)
    clear = ex.distance > 1e-6
    assert np.abs(c.distance - ex.distance)[clear].max() < 1e-9
    assert DistanceEstimator(obstacles, 1, 0.0).method(0) == "descent"


def test_composite_finds_the_right_piece(rng):
    """A non-convex union: the estimator measures each convex piece and keeps the closest,
    whatever piece its start was near; coal's minimum over the pieces is the reference."""
    union = Union(
        Sphere([0.0, 0.0, 0.0], 0.2),
        Ellipsoid([0.5, 0.0, 0.0], [0.25, 0.1, 0.1], [0.0, 0.0, 0.4]),
        Box([0.0, 0.5, 0.0], [0.1, 0.2, 0.1]),
        Cylinder([0.0, 0.0, 0.6], 0.1, 0.2),
    )
    obstacles = [Obstacle(union, Static(rng.uniform(-0.3, 0.3, 3), exp_so3(rng.normal(size=3))))
                 for _ in range(5)]  # fmt: skip
    a = rng.uniform(-1.5, 1.5, size=(200, 3))
    seg = np.stack([a, a + rng.normal(size=(200, 3)) * 0.3], axis=1)
    for closed_form in (True, False):
        est = DistanceEstimator(obstacles, 200, 0.0, sensing_range=10.0, closed_form=closed_form)
        c = est.converge(0.0, seg)
        ex = _oracle(obstacles, seg, np.zeros(200))
        clear = ex.distance > 1e-6
        assert np.abs(c.distance - ex.distance)[clear].max() < 1e-6


def test_the_unit_square_of_example_1_by_descent_equals_the_box(rng):
    square = Intersection(Box([0, 0], [0.5, 10.0]), Box([0, 0], [10.0, 0.5]))
    a = rng.uniform(-1.5, 1.5, size=(300, 2))
    b = a + rng.normal(size=(300, 2)) * 0.5
    d_desc = closest_points(square, a, b).distance
    d_box = closest_points(Box([0, 0], [0.5, 0.5]), a, b).distance
    clear = d_box > 1e-9
    assert d_desc[clear] == pytest.approx(d_box[clear], abs=1e-6)


def _planar_reference(shape, a, b, n=40000):
    """Distance from planar segments to a dense sampling of a 2-D boundary."""
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    d = np.stack([np.cos(th), np.sin(th)], axis=1)
    c = shape.center[:2]
    lo, hi = np.zeros(n), np.full(n, 5.0)
    for _ in range(50):  # ray bisection
        mid = 0.5 * (lo + hi)
        out = shape.value(c + mid[:, None] * d) > 0
        hi, lo = np.where(out, mid, hi), np.where(out, lo, mid)
    pts = c + hi[:, None] * d
    u = b - a
    s = np.clip(((pts[None] - a[:, None]) @ u[:, :, None])[..., 0] / np.sum(u * u, -1)[:, None],
                0, 1)  # fmt: skip
    q = a[:, None] + s[..., None] * u[:, None]
    return np.linalg.norm(q - pts[None], axis=-1).min(axis=1)


def test_planar_robot_near_2d_shapes(rng):
    """A planar robot (z = 0) near a 2-D box, wall, circle and superellipse gets correct
    distances and in-plane normals (planar shapes are prisms along z)."""
    box = Box([0.3, 0.2], [0.4, 0.15], 0.5)
    wall = HalfSpace([1.0, 0.0], -1.0)  # the obstacle is x < -1
    circle = Sphere([-0.3, 0.8], 0.25)
    superellipse = Superellipse([0.0, -0.9], [0.6, 0.15], 4.0, 0.2)
    obs = [box, wall, circle, superellipse]
    a = rng.uniform(-1.5, 1.5, size=(30, 2))
    b = a + rng.normal(size=(30, 2)) * 0.4
    seg2 = np.stack([a, b], axis=1)
    est = DistanceEstimator(obs, 30, 0.0, sensing_range=10.0)
    c = est.converge(0.0, seg2)  # (K, 2, 2) planar segments are accepted
    assert np.all(c.normal[..., 2] == 0.0)
    assert np.all(c.robot_point[..., 2] == 0.0)
    assert np.all(c.obstacle_point[..., 2] == 0.0)
    seg3 = np.concatenate([seg2, np.zeros((30, 2, 1))], axis=-1)
    ex = ExactDistance([box, wall, circle]).distances(0.0, seg3, 0.0)
    clear = ex.distance > 1e-6
    assert c.distance[:, :3][clear] == pytest.approx(ex.distance[clear], abs=1e-6)
    ref = _planar_reference(superellipse, a, b, n=4000)
    ok = ref > 1e-3
    assert c.distance[ok, 3] == pytest.approx(ref[ok], abs=2e-4)  # the sampling's resolution
    assert np.all(c.distance[ok, 3] <= ref[ok] + 1e-9)  # and never above the sampled boundary
    # The descent alone (no closed forms) agrees in the plane too.
    est_d = DistanceEstimator(obs, 30, 0.0, sensing_range=10.0, closed_form=False)
    cd = est_d.converge(0.0, seg2)
    assert cd.distance[:, :3][clear] == pytest.approx(ex.distance[clear], abs=1e-6)
    assert np.all(cd.normal[..., 2] == 0.0)


@pytest.mark.parametrize("closed_form", [True, False], ids=["closed", "descent"])
@pytest.mark.parametrize("kind", ["box", "ellipsoid", "capsule", "sphere"])
def test_d_dot_is_the_rate_of_the_distance(kind, closed_form):
    rng = np.random.default_rng(7)
    shape = PRIMITIVES[kind](rng)
    motion = Linear([0.6, 0.1, 0.2], [-0.3, 0.2, 0.1], [0.3, 0.2, 0.1], [0.4, -0.3, 0.6])
    ob = Obstacle(shape, motion)
    a0, a1 = np.array([0.0, -0.3, 0.0]), np.array([0.1, 0.4, 0.2])
    va, vb = np.array([0.1, 0.2, -0.1]), np.array([-0.2, 0.0, 0.3])

    def seg(t):
        return np.array([[a0 + va * t, a1 + vb * t]])

    def dist(t):
        e = DistanceEstimator([ob], 1, 0.01, sensing_range=10.0, closed_form=closed_form)
        return e.converge(t, seg(t)).distance[0, 0]

    for t in (0.1, 0.5):
        e = DistanceEstimator([ob], 1, 0.01, sensing_range=10.0, closed_form=closed_form)
        e.converge(t, seg(t))
        c = e.update(t, seg(t), np.array([[va, vb]]))
        assert c.distance[0, 0] > 0.01
        assert c.d_dot[0, 0] == pytest.approx(derivative(dist, t, h=1e-5, order=2), abs=1e-5)


def test_broad_phase_far_pairs_are_inactive_lower_bounds():
    far = Obstacle(Ellipsoid([0, 0, 0], [0.2, 0.1, 0.1]), Static([5.0, 0.0, 0.0]))
    near = Obstacle(Ellipsoid([0, 0, 0], [0.2, 0.1, 0.1]), Static([0.5, 0.0, 0.0]))
    seg = np.array([[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]])
    est = DistanceEstimator([far], 1, 0.02, sensing_range=0.5)
    c = est.update(0.0, seg)
    true = ExactDistance([far]).distances(0.0, seg, 0.02).distance
    assert not c.active[0, 0]
    assert c.distance[0, 0] > 0.5
    assert c.distance[0, 0] <= true[0, 0]
    assert est.batches[0].fresh.all()  # not iterated: its state waits
    both = DistanceEstimator([far, near], 1, 0.02, sensing_range=0.5)
    c = both.converge(0.0, seg)
    assert c.active.tolist() == [[False, True]]


def test_keeps_tracking_when_an_obstacle_comes_near():
    ob = Obstacle(Ellipsoid([0, 0, 0], [0.2, 0.15, 0.1], [0.2, 0.3, 0.1]),
                  Linear([3.0, 0.1, 0.2], [-1.0, 0.0, 0.0]))  # fmt: skip
    seg = np.array([[[0.0, -0.3, 0.0], [0.0, 0.3, 0.0]]])
    est = DistanceEstimator([ob], 1, 0.03, sensing_range=0.3)
    exact = ExactDistance([ob])
    skipped = False
    for i in range(2900):
        t = i * 1e-3
        c = est.update(t, seg, dt=1e-3)
        d = exact.distances(t, seg, 0.03).distance[0, 0]
        if est.batches[0].fresh.all():  # the broad phase skipped the pair: a lower bound
            skipped = True
            assert c.distance[0, 0] <= d + 1e-12
            assert not c.active[0, 0]
        if not c.active[0, 0]:
            assert d > 0.3 - 1e-3  # never misses a pair within rho0
        elif d > 0 and d < 0.25:
            assert abs(c.distance[0, 0] - d) < 1e-3
    assert skipped


def test_pair_mask_and_contacts_helpers():
    floor = HalfSpace([0, 0, 1], 0.0)
    ball = Sphere([0.5, 0, 0.5], 0.1)
    seg = np.array([[[0, 0, 0], [0, 0, 0.3]], [[0, 0, 0.3], [0.3, 0, 0.5]]], float)
    mask = np.array([[False, True], [True, True]])
    est = DistanceEstimator([floor, ball], 2, [0.05, 0.04], sensing_range=1.0, pair_mask=mask)
    c = est.update(0.0, seg)
    assert c.active.tolist() == [[False, True], [True, True]]
    assert c.penetrating[0, 0]  # the base column stands in the floor
    assert c.segment_index.tolist() == [[0, 0], [1, 1]]
    surf = c.robot_surface_point()
    assert surf[1, 0, 2] == pytest.approx(0.3 - 0.04)
    c2 = est.update(0.0, seg, pair_mask=np.ones((2, 2), bool))
    assert c2.active[0, 0]
    assert est.names == ["halfspace0", "sphere1"]
    assert est.method(0) == "halfspace"
    assert est.method(1) == "capsule"
    with pytest.raises(ShapeError, match="pair_mask"):
        est.update(0.0, seg, pair_mask=np.ones((3, 2), bool))


def test_sliding_rule_chatters_and_newton_does_not():
    """The thesis's fixed-gain Euler step (4.15) settles within about K h of the distance and
    keeps moving by about K h per step; the variable (Newton) step converges to rounding."""
    shape = Ellipsoid([0, 0, 0], [0.3, 0.2, 0.25], [0.2, 0.1, 0.3])
    seg = np.array([[[0.6, -0.3, 0.1], [0.5, 0.4, 0.3]]])
    d_true = ExactDistance([shape], gjk_tolerance=1e-12).distances(0.0, seg, 0.0).distance[0, 0]
    k, h = 1.0, 1e-3
    raw = DistanceEstimator([shape], 1, 0.0, sensing_range=5.0, step="sliding", k1=k, k2=k,
                            project=False)  # fmt: skip
    proj = DistanceEstimator([shape], 1, 0.0, sensing_range=5.0, step="sliding", k1=k, k2=k)
    new = DistanceEstimator([shape], 1, 0.0, sensing_range=5.0)
    d_raw, d_proj, moves = [], [], []
    prev = None
    for _ in range(2000):
        c = raw.update(0.0, seg, dt=h)
        d_raw.append(c.distance[0, 0])
        d_proj.append(proj.update(0.0, seg, dt=h).distance[0, 0])
        psi = raw.batches[0].psi.copy()
        if prev is not None:
            moves.append(np.linalg.norm(psi - prev))
        prev = psi
        cn = new.update(0.0, seg, dt=h)
    err_raw = np.abs(np.array(d_raw[-200:]) - d_true)
    assert err_raw.max() < 3 * k * h
    assert np.median(moves[-200:]) > 0.5 * k * h
    assert np.abs(np.array(d_proj[-200:]) - d_true).max() < 3 * k * h
    assert abs(cn.distance[0, 0] - d_true) < 1e-9


def test_closest_points_one_off_queries(rng):
    box = Box([0, 0, 0], [0.5, 0.4, 0.3])
    a = rng.uniform(1, 2, size=(4, 5, 3))
    res = closest_points(box, a, a + 0.1, radius=0.05)
    assert res.distance.shape == (4, 5)
    assert res.robot_point.shape == (4, 5, 3)
    one = closest_points(Sphere([0, 0, 0], 1.0), [2.0, 0, 0], [2.0, 0, 0])
    assert float(one.distance) == pytest.approx(1.0)
    assert one.obstacle_point == pytest.approx([1.0, 0, 0])
    assert one.normal == pytest.approx([1, 0, 0])
    planar = closest_points(Box([0, 0], [0.5, 0.5]), [[1.0, 0.0]], [[1.0, 1.0]])
    assert planar.robot_point.shape == (1, 2)
    assert float(planar.distance[0]) == pytest.approx(0.5)
    moving = Obstacle(Sphere([0, 0, 0], 0.5), Oscillating([0, 0, 0], [1, 0, 0], 1.0))
    assert float(closest_points(moving, [3.0, 0, 0], [3.0, 0, 0]).distance) == pytest.approx(2.5)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_segments": 0}, "n_segments"),
        ({"robot_radii": [0.1, 0.2, 0.3]}, "robot_radii"),
        ({"robot_radii": -0.1}, "robot_radii"),
        ({"sensing_range": 0.0}, "sensing_range"),
        ({"step": "armijo"}, "step"),
        ({"iterations": 0}, "iterations"),
        ({"k1": -1.0}, "k1"),
        ({"pair_mask": np.ones((1, 1), bool)}, "pair_mask"),
        ({"closed_form": "boxes"}, "closed_form"),
    ],
)
def test_validation(kwargs, match):
    args = {"obstacles": [Sphere([0, 0, 0], 1.0)], "n_segments": 2}
    args.update(kwargs)
    with pytest.raises(ShapeError, match=match):
        DistanceEstimator(**args)


def test_bad_inputs():
    with pytest.raises(ShapeError, match="obstacles"):
        DistanceEstimator(["ball"], 1)
    est = DistanceEstimator([Sphere([0, 0, 0], 1.0)], 2)
    with pytest.raises(ShapeError, match="segments"):
        est.update(0.0, np.zeros((3, 2, 3)))


def test_ellipsoid_against_an_independent_reference(rng):
    """coal's GJK leaves ~1e-7 on ellipsoids; an exact 1-D reference shows the estimator is
    right to ~1e-10."""
    shape = Ellipsoid([0, 0, 0], [0.1, 0.3, 0.35])
    a = rng.uniform(-1.2, 1.2, size=(300, 3))
    b = a + rng.normal(size=(300, 3)) * 0.5
    res = closest_points(shape, a, b)
    _, ref = _golden(lambda s: point_ellipsoid_distance(a + np.asarray(s)[..., None] * (b - a),
                                                           shape.radii), n_iter=120)  # fmt: skip
    clear = ref > 1e-6
    assert clear.sum() > 200
    assert res.distance[clear] == pytest.approx(ref[clear], abs=1e-9)


@pytest.mark.parametrize("step", ["newton", "sliding"])
def test_sub_steps_and_reset(step):
    shape = Ellipsoid([0, 0, 0], [0.3, 0.2, 0.25], [0.2, 0.1, 0.3])
    seg = np.array([[[0.6, -0.3, 0.1], [0.5, 0.4, 0.3]]])
    d_true = closest_points(shape, seg[:, 0], seg[:, 1]).distance[0]
    one = DistanceEstimator([shape], 1, sensing_range=5.0, step=step)
    three = DistanceEstimator([shape], 1, sensing_range=5.0, step=step, iterations=3)
    for _ in range(4):
        d1 = one.update(0.0, seg, dt=1e-3).distance[0, 0]
        d3 = three.update(0.0, seg, dt=1e-3).distance[0, 0]
    assert abs(d3 - d_true) <= abs(d1 - d_true) + 1e-12
    three.reset()
    assert three.batches[0].psi is None
    assert np.isfinite(three.update(0.0, seg).distance).all()


@pytest.mark.parametrize("radii", [[0.4, 0.4, 0.01], [0.5, 0.02, 0.02], [0.3, 0.2, 0.005]])
def test_thin_ellipsoids_converge(radii, rng):
    """A pancake or needle: a first-order projection from far away overshoots through it and
    never settles; the second-order one lands on the boundary (exact for ellipsoids)."""
    a = np.array(radii)
    x = rng.normal(size=(300, 3))
    x = x / np.linalg.norm(x, axis=-1, keepdims=True) * rng.uniform(0.6, 1.5, (300, 1))
    got = closest_points(Ellipsoid([0.0, 0.0, 0.0], a), x, x)
    assert np.all(np.isfinite(got.distance))
    np.testing.assert_allclose(got.distance, point_ellipsoid_distance(x, a), atol=1e-6)
    gap = np.linalg.norm(got.robot_point - got.obstacle_point, axis=-1)
    np.testing.assert_allclose(gap, got.distance, atol=1e-9)
