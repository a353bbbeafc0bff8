"""Input checks of every public geometry entry point (escort/geometry/checks.py).

A catalogue of bad inputs per entry point, each raising ShapeError with a message naming the
argument; and properties: finite inputs of the right shape never raise (and give finite
results), the same inputs with one NaN or infinity always raise ShapeError.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from escort.errors import ShapeError
from escort.geometry import (
    Box,
    Capsule,
    Circular,
    ConvexPairEstimator,
    Cylinder,
    DistanceEstimator,
    Ellipsoid,
    ExactDistance,
    HalfSpace,
    Intersection,
    Linear,
    LinkMotion,
    Obstacle,
    Oscillating,
    Sphere,
    Static,
    Superellipse,
    Superellipsoid,
    Swing,
    Union,
    Waypoints,
    closest_points,
    point_segment,
    segment_box,
    segment_segment,
)
from escort.geometry.checks import ROTATION_TOLERANCE, as_rotation_matrix

NAN, INF = float("nan"), float("inf")
ROT = [0.3, -0.5, 0.8]
NOT_ORTHONORMAL = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0 + 1e-3]]
POSE_NOT_RIGID = np.diag([1.0, 1.0, 1.0 + 1e-3, 1.0])
SEG = np.array([[[0.5, 0.0, 0.0], [0.5, 0.3, 0.1]], [[-0.5, 0.2, 0.0], [-0.4, 0.2, 0.6]]])


def _with(a, index, value):
    out = np.array(a, dtype=float)
    out[index] = value
    return out


def _ball():
    return Obstacle(Sphere([0.0, 0.0, 0.0], 0.2), Static([0.0, 0.0, 1.0]), name="ball")


def _estimator():
    return DistanceEstimator([Sphere([0, 0, 0], 0.2), Box([0, 1, 0], [0.1, 0.2, 0.3])], 2)


def _exact():
    return ExactDistance([Sphere([0, 0, 0], 0.2)])


# ------------------------------------------------------------------------- the catalogue
# (entry point, call with one bad argument, the message must name it)
CATALOGUE = [
    # shape constructors
    ("Sphere", lambda: Sphere([0, 0, 0], NAN), r"Sphere: radius"),
    ("Sphere", lambda: Sphere([0, 0, 0], INF), r"Sphere: radius"),
    ("Sphere", lambda: Sphere([0, NAN, 0], 1.0), r"Sphere: center"),
    ("Ellipsoid", lambda: Ellipsoid([0, 0, 0], [1.0, -0.5, 1.0]), r"Ellipsoid: radii"),
    ("Ellipsoid", lambda: Ellipsoid([0, 0, 0], [1.0, NAN, 1.0]), r"Ellipsoid: radii"),
    ("Ellipsoid", lambda: Ellipsoid([0, 0, 0], [1, 1, 1], [0, NAN, 0]), r"Ellipsoid: rotation"),
    ("Ellipsoid", lambda: Ellipsoid([0, 0, 0], [1, 1, 1], NOT_ORTHONORMAL), r"Ellipsoid: rotat"),
    ("Box", lambda: Box([0, 0, 0], [0.1, INF, 0.1]), r"Box: half_extents"),
    ("Box", lambda: Box([0, 0, 0, 0], [0.1, 0.1, 0.1]), r"Box: center"),
    ("Box", lambda: Box([0, 0, 0], [0.1, 0.1, 0.1], [1, 0, 0, NAN]), r"Box: rotation"),
    ("HalfSpace", lambda: HalfSpace([NAN, 0, 1], 0.0), r"HalfSpace: normal"),
    ("HalfSpace", lambda: HalfSpace([0, 0, 1], INF), r"HalfSpace: offset"),
    ("Cylinder", lambda: Cylinder([0, 0, 0], -0.1, 0.2), r"Cylinder: radius"),
    ("Cylinder", lambda: Cylinder([0, 0, 0], 0.1, NAN), r"Cylinder: half_length"),
    ("Capsule", lambda: Capsule([0, 0, NAN], [0, 0, 1], 0.1), r"Capsule: p0"),
    ("Capsule", lambda: Capsule([0, 0, 0], [0, 0, 1], 0.0), r"Capsule: radius"),
    ("Superellipsoid", lambda: Superellipsoid([0, 0, 0], [1, 1, 1], NAN), r"Superellipsoid: exp"),
    ("Superellipsoid", lambda: Superellipsoid([0, 0, 0], [1, -1, 1]), r"Superellipsoid: radii"),
    ("Superellipse", lambda: Superellipse([0, 0], [1.0, INF]), r"Superellipse: radii"),
    ("Intersection", lambda: Intersection(Sphere([0, 0, 0], 1.0), 3.0), r"shapes\[1\]"),
    ("Union", lambda: Union(), r"union: shapes"),
    # shape queries: x must be finite points (..., 3) (or (..., 2) for planar shapes)
    ("Shape.value", lambda: Sphere([0, 0, 0], 1.0).value([NAN, 0, 0]), r"Sphere.value: x"),
    ("Shape.value", lambda: Box([0, 0, 0], [1, 1, 1]).value([INF, 0, 0]), r"Box.value: x"),
    ("Shape.value", lambda: Ellipsoid([0, 0, 0], [1, 1, 1]).value(np.zeros(4)), r"\(\.\.\., 3\)"),
    ("Shape.value", lambda: Sphere([0, 0, 0], 1.0).value([0.0, 1.0]), r"x .*3-D shape"),
    ("Shape.value", lambda: Sphere([0, 0, 0], 1.0).value("a"), r"Sphere.value: x"),
    ("Shape.gradient", lambda: Cylinder().gradient([[0, 0, 0], [0, NAN, 0]]), r"gradient: x"),
    (
        "Shape.value_and_gradient",
        lambda: Capsule().value_and_gradient([0, 0, -INF]),
        r"value_and_gradient: x",
    ),
    ("Shape.hessian", lambda: Superellipsoid().hessian([NAN, 0, 0]), r"hessian: x"),
    ("Shape.normal", lambda: HalfSpace().normal([0, 0, NAN]), r"HalfSpace.normal: x"),
    ("Shape.contains", lambda: Union(Sphere(), Box()).contains([NAN, 0, 0]), r"contains: x"),
    ("Shape.value", lambda: Sphere([0, 0], 1.0).value([NAN, 0.0]), r"Sphere.value: x"),
    # obstacles: t finite, x finite points
    ("Obstacle.value", lambda: _ball().value(0.0, [NAN, 0, 0]), r"'ball'.value: x"),
    ("Obstacle.value", lambda: _ball().value(NAN, [0, 0, 0]), r"'ball'.value: t"),
    ("Obstacle.gradient", lambda: _ball().gradient(0.0, np.zeros((2, 4))), r"gradient: x"),
    (
        "Obstacle.value_and_gradient",
        lambda: _ball().value_and_gradient(INF, [0, 0, 0]),
        r"value_and_gradient: t",
    ),
    ("Obstacle.normal", lambda: _ball().normal(0.0, [0, INF, 0]), r"'ball'.normal: x"),
    ("Obstacle.value_rate", lambda: _ball().value_rate(0.0, [0, 0, NAN]), r"value_rate: x"),
    ("Obstacle.point_velocity", lambda: _ball().point_velocity(0.0, 1.0), r"point_velocity: x"),
    ("Obstacle.to_local", lambda: _ball().to_local(0.0, [NAN, 0]), r"to_local: x"),
    ("Obstacle.state", lambda: _ball().state(NAN), r"'ball'.state: t"),
    # motions
    ("Static", lambda: Static([0, NAN, 0]), r"Static: position"),
    ("Static", lambda: Static([0, 0, 0], NOT_ORTHONORMAL), r"Static: rotation"),
    ("Linear", lambda: Linear([0, 0, 0], [INF, 0, 0]), r"Linear: velocity"),
    ("Circular", lambda: Circular([0, 0, 0], -1.0), r"Circular: radius"),
    ("Oscillating", lambda: Oscillating([0, 0, 0], [0.1, 0, 0], NAN), r"Oscillating: frequency"),
    ("Waypoints", lambda: Waypoints([[0, 0, 0], [1, NAN, 0]], [0, 1]), r"Waypoints: points"),
    ("Swing", lambda: Swing(amplitude=INF), r"Swing: amplitude"),
    ("LinkMotion.set_state", lambda: LinkMotion().set_state(POSE_NOT_RIGID), r"LinkMotion: pose"),
    (
        "LinkMotion.set_state",
        lambda: LinkMotion().set_state(np.eye(4), [0, 0, NAN, 0, 0, 0]),
        r"LinkMotion: twist",
    ),
    (
        "LinkMotion.set_state",
        lambda: LinkMotion().set_state(np.eye(4), None, np.zeros(5)),
        r"LinkMotion: accel",
    ),
    # closest points
    ("closest_points", lambda: closest_points(Sphere(), [NAN, 0, 0], [1, 0, 0]), r"p0"),
    ("closest_points", lambda: closest_points(Box(), [2, 0, 0], [2, INF, 0]), r"p1"),
    ("closest_points", lambda: closest_points(Box(), [2, 0, 0], [2, 1]), r"p0 and p1"),
    (
        "closest_points",
        lambda: closest_points(Box(), np.zeros((2, 3)), np.ones((3, 3))),
        r"broadcast",
    ),
    ("closest_points", lambda: closest_points(Sphere(), [2, 0, 0], [3, 0, 0], NAN), r"radius"),
    ("closest_points", lambda: closest_points(Sphere(), [2, 0, 0], [3, 0, 0], -0.1), r"radius"),
    ("closest_points", lambda: closest_points("ball", [2, 0, 0], [3, 0, 0]), r"points: shape"),
    # the estimator
    (
        "DistanceEstimator",
        lambda: DistanceEstimator([Sphere()], 2, sensing_range=INF),
        r"sensing_range",
    ),
    ("DistanceEstimator", lambda: DistanceEstimator([Sphere()], 2, k1=NAN), r"k1"),
    ("DistanceEstimator", lambda: DistanceEstimator([Sphere()], 2, iterations="a"), r"iterat"),
    ("DistanceEstimator", lambda: DistanceEstimator([Sphere()], 2, robot_radii=NAN), r"radii"),
    (
        "DistanceEstimator.update",
        lambda: _estimator().update(0.0, _with(SEG, (1, 0, 2), NAN)),
        r"update: segments .*\(2, 2, 3\) or \(2, 2, 2\)",
    ),
    (
        "DistanceEstimator.update",
        lambda: _estimator().update(0.0, np.zeros((3, 2, 3))),
        r"update: segments .*\(2, 2, 3\)",
    ),
    ("DistanceEstimator.update", lambda: _estimator().update(0.0, SEG[:, :, :1]), r"segments"),
    (
        "DistanceEstimator.update",
        lambda: _estimator().update(0.0, SEG, _with(SEG, 0, INF)),
        r"update: segment_velocities",
    ),
    (
        "DistanceEstimator.update",
        lambda: _estimator().update(0.0, SEG, np.zeros((2, 3))),
        r"update: segment_velocities",
    ),
    ("DistanceEstimator.update", lambda: _estimator().update(NAN, SEG), r"update: t"),
    ("DistanceEstimator.update", lambda: _estimator().update(0.0, SEG, dt=-1e-3), r"update: dt"),
    (
        "DistanceEstimator.update",
        lambda: _estimator().update(0.0, SEG, pair_mask=np.ones(2)),
        r"pair_mask",
    ),
    # coal
    (
        "ExactDistance",
        lambda: ExactDistance([Sphere()], sensing_range=NAN),
        r"ExactDistance: sensing_range",
    ),
    (
        "ExactDistance.distances",
        lambda: _exact().distances(0.0, _with(SEG, (0, 1, 1), NAN)),
        r"distances: segments",
    ),
    ("ExactDistance.distances", lambda: _exact().distances(0.0, SEG[0]), r"distances: segments"),
    ("ExactDistance.distances", lambda: _exact().distances(INF, SEG), r"distances: t"),
    ("ExactDistance.distances", lambda: _exact().distances(0.0, SEG, [0.1, -0.1]), r"radii"),
    ("ExactDistance.distances", lambda: _exact().distances(0.0, SEG, [0.1, 0.1, 0.1]), r"radii"),
    (
        "ExactDistance.update",
        lambda: _exact().update(0.0, SEG, _with(SEG, 0, NAN)),
        r"update: segment_velocities",
    ),
    (
        "ExactDistance.update",
        lambda: _exact().update(0.0, SEG, pair_mask=np.ones((3, 1))),
        r"update: pair_mask",
    ),
    # closed forms
    (
        "point_segment",
        lambda: point_segment([NAN, 0, 0], [0, 0, 0], [1, 0, 0]),
        r"point_segment: x",
    ),
    (
        "segment_segment",
        lambda: segment_segment([0, 0, 0], [1, 0, 0], [0, 1, 0], [INF, 1, 0]),
        r"segment_segment: b1",
    ),
    (
        "segment_segment",
        lambda: segment_segment(np.zeros((2, 3)), np.ones((3, 3)), [0, 1, 0], [1, 1, 0]),
        r"broadcast",
    ),
    ("segment_box", lambda: segment_box([0, 0, NAN], [1, 0, 0], [0.1, 0.1, 0.1]), r"box: a0"),
    ("segment_box", lambda: segment_box([0, 0, 0], [1, 0, 0], [0.1, -0.1, 0.1]), r"box: h"),
    # two convex shapes
    ("ConvexPairEstimator", lambda: ConvexPairEstimator(Sphere(), Box(), k1=-1.0), r"k1"),
    (
        "ConvexPairEstimator.update",
        lambda: ConvexPairEstimator(Sphere(), Box()).update(POSE_NOT_RIGID),
        r"pose_a rotation",
    ),
    (
        "ConvexPairEstimator.update",
        lambda: ConvexPairEstimator(Sphere(), Box()).update(None, (np.eye(3), [0, NAN, 0])),
        r"pose_b position",
    ),
]


@pytest.mark.parametrize(
    ("call", "names"),
    [
        pytest.param(call, names, id=f"{entry}-{i}")
        for i, (entry, call, names) in enumerate(CATALOGUE)
    ],
)
def test_bad_input_raises_shape_error_naming_the_argument(call, names):
    with pytest.raises(ShapeError, match=names):
        call()


def test_messages_state_the_expected_shape():
    with pytest.raises(
        ShapeError, match=r"x must be points of shape \(\.\.\., 3\) or \(\.\.\., 2\)"
    ):
        Sphere([0, 0], 1.0).value(np.zeros((5, 4)))
    with pytest.raises(ShapeError, match=r"with finite entries, got NaN or inf"):
        Box().gradient([[0.0, 0.0, 0.0], [NAN, 0.0, 0.0]])


def test_rotation_matrices_are_checked_to_the_stated_tolerance():
    """R R^T = I within ROTATION_TOLERANCE (1e-6, as escort.spatial.as_rotation's atol)."""
    c, s = np.cos(0.3), np.sin(0.3)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    scale = 1.0 + 0.4 * ROTATION_TOLERANCE  # R R^T - I = 0.8 tol on the diagonal
    np.testing.assert_array_equal(as_rotation_matrix(R * scale, "R"), R * scale)  # as given
    with pytest.raises(ShapeError, match="R is not a rotation matrix"):
        as_rotation_matrix(R * (1.0 + ROTATION_TOLERANCE), "R")  # 2 tol
    with pytest.raises(ShapeError, match="not a rotation matrix"):
        as_rotation_matrix(np.diag([1.0, 1.0, -1.0]), "R")  # a reflection
    with pytest.raises(ShapeError, match=r"\(3, 3\)"):
        as_rotation_matrix(np.eye(4), "R")


def test_the_control_loop_path_skips_the_checks_and_agrees():
    """update(checked=False) is the same computation without the finiteness checks."""
    a, b = _estimator(), _estimator()
    vel = np.full(SEG.shape, 0.1)
    for i in range(3):
        ca = a.update(1e-3 * i, SEG, vel)
        cb = b.update(1e-3 * i, SEG, vel, checked=False)
        for f in ("distance", "d_dot", "robot_point", "obstacle_point", "normal"):
            np.testing.assert_array_equal(getattr(ca, f), getattr(cb, f))
    with pytest.raises(ShapeError, match="segments"):  # the shape is still checked
        b.update(0.0, np.zeros((3, 2, 3)), checked=False)


# ------------------------------------------------------------------------- properties
# Points within 10 m (the scenes' scale), subnormals included; one is then made non-finite.
coords = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
non_finite = st.sampled_from([NAN, INF, -INF])

SHAPES_3D = {
    "sphere": Sphere([0.1, -0.2, 0.3], 0.4),
    "ellipsoid": Ellipsoid([0.1, 0.2, -0.1], [0.3, 0.5, 0.2], ROT),
    "box": Box([0.1, 0.0, 0.2], [0.3, 0.4, 0.5], ROT),
    "box_squared": Box([0.0, 0.0, 0.0], [0.3, 0.4, 0.5], ROT, form="squared"),
    "halfspace": HalfSpace([0.0, 0.6, 0.8], 0.2),
    "cylinder": Cylinder([0.0, 0.1, 0.0], 0.3, 0.4, ROT),
    "capsule": Capsule([0.0, 0.0, -0.2], [0.1, 0.2, 0.3], 0.1),
    "superellipsoid": Superellipsoid([0.0, 0.0, 0.1], [0.4, 0.3, 0.5], 4.0, ROT),
    "union": Union(Box([0, 0, 0], [0.5, 0.1, 0.1]), Box([0, 0, 0], [0.1, 0.5, 0.1])),
    "intersection": Intersection(Sphere([0, 0, 0], 0.5), HalfSpace([0, 0, 1], 0.1)),
}
SHAPES_2D = {
    "circle": Sphere([0.2, -0.1], 0.5),
    "ellipse": Ellipsoid([0.2, -0.1], [0.5, 0.2], 0.4),
    "rectangle": Box([0.0, 0.1], [0.3, 0.2], 0.3),
    "superellipse": Superellipse([0.0, 0.0], [0.5, 0.2], 6.0),
    "stadium": Capsule([0.0, 0.0], [0.5, 0.2], 0.1),
}
METHODS = ["value", "gradient", "value_and_gradient", "hessian", "normal", "contains"]
SLOW = settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _finite_results(out):
    for part in out if isinstance(out, tuple) else (out,):
        assert np.all(np.isfinite(part))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    ("shape", "dim"),
    [pytest.param(s, 3, id=k) for k, s in SHAPES_3D.items()]
    + [pytest.param(s, d, id=f"{k}-{d}d") for k, s in SHAPES_2D.items() for d in (2, 3)],
)
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_shape_queries_take_every_finite_point_and_refuse_the_rest(shape, dim, method, data):
    x = data.draw(arrays(float, st.tuples(st.integers(1, 4), st.just(dim)), elements=coords))
    _finite_results(getattr(shape, method)(x))
    bad = _with(
        x,
        data.draw(st.tuples(st.integers(0, len(x) - 1), st.integers(0, dim - 1))),
        data.draw(non_finite),
    )
    with pytest.raises(ShapeError, match=f"{type(shape).__name__}.{method}: x"):
        getattr(shape, method)(bad)


@pytest.mark.parametrize("method", ["value", "gradient", "normal", "value_rate"])
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_obstacle_fields_take_every_finite_input_and_refuse_the_rest(method, data):
    ob = Obstacle(Box([0, 0, 0], [0.2, 0.3, 0.1]), Circular([0, 0, 0.5], 0.3, 1.0, spin=True))
    t = data.draw(st.floats(-100.0, 100.0))
    x = data.draw(arrays(float, st.tuples(st.integers(1, 3), st.just(3)), elements=coords))
    _finite_results(getattr(ob, method)(t, x))
    with pytest.raises(ShapeError, match=f"{method}: t"):
        getattr(ob, method)(data.draw(non_finite), x)
    with pytest.raises(ShapeError, match=f"{method}: x"):
        getattr(ob, method)(t, _with(x, (0, data.draw(st.integers(0, 2))), data.draw(non_finite)))


def _segments(K, dim=3):
    return arrays(float, (K, 2, dim), elements=coords)


@pytest.mark.parametrize("closed_form", [True, False], ids=["closed", "descent"])
@SLOW
@given(data=st.data())
def test_estimator_update_takes_every_finite_input_and_refuses_the_rest(closed_form, data):
    obstacles = [
        SHAPES_3D[k]
        for k in (
            "sphere",
            "box",
            "ellipsoid",
            "halfspace",
            "union",
            "cylinder",
            "capsule",
            "intersection",
        )
    ]
    est = DistanceEstimator(
        obstacles, 3, [0.0, 0.05, 0.1], sensing_range=1.0, closed_form=closed_form
    )
    for i in range(3):  # the warm start carries over from one random pose to the next
        seg, vel = data.draw(_segments(3)), data.draw(_segments(3))
        c = est.update(1e-3 * i, seg, vel)
        for f in ("distance", "d_dot", "segment_param", "robot_point", "obstacle_point", "normal"):
            assert np.all(np.isfinite(getattr(c, f))), f
    index = data.draw(st.tuples(st.integers(0, 2), st.integers(0, 1), st.integers(0, 2)))
    with pytest.raises(ShapeError, match="update: segments"):
        est.update(0.01, _with(seg, index, data.draw(non_finite)), vel)
    with pytest.raises(ShapeError, match="update: segment_velocities"):
        est.update(0.01, seg, _with(vel, index, data.draw(non_finite)))


@SLOW
@given(data=st.data())
def test_closest_points_takes_every_finite_point_and_refuses_the_rest(data):
    shape = SHAPES_3D[data.draw(st.sampled_from(["box", "ellipsoid", "cylinder", "union"]))]
    p0, p1 = (data.draw(arrays(float, (2, 3), elements=coords)) for _ in range(2))
    _finite_results(tuple(closest_points(shape, p0, p1, max_iterations=30)[:5]))
    with pytest.raises(ShapeError, match="closest_points: p1"):
        closest_points(
            shape, p0, _with(p1, (1, data.draw(st.integers(0, 2))), data.draw(non_finite))
        )


@SLOW
@given(data=st.data())
def test_exact_distances_take_every_finite_input_and_refuse_the_rest(data):
    ex = ExactDistance([SHAPES_3D[k] for k in ("sphere", "box", "cylinder", "halfspace")])
    seg = data.draw(_segments(2))
    _finite_results(tuple(ex.distances(0.0, seg, 0.05)))
    with pytest.raises(ShapeError, match="distances: segments"):
        ex.distances(0.0, _with(seg, (1, 1, data.draw(st.integers(0, 2))), data.draw(non_finite)))
