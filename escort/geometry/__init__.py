"""What an obstacle is and how far away it is (thesis chapter 4).

- Implicit shapes beta(x) (4.1) with exact gradients: :class:`Sphere`, :class:`Ellipsoid`,
  :class:`Box`, :class:`HalfSpace`, :class:`Cylinder`, :class:`Capsule`,
  :class:`Superellipsoid`, :class:`Superellipse`; composed by the R-functions
  :class:`Intersection` (Z1, 4.5) and :class:`Union` (Z2, 4.6). Registered in :data:`SHAPES`;
  :func:`shape_from_table` builds one from a scenario file's (or scene.json's) shape table.
- Motions of a shape frame with analytic rates: :class:`Static`, :class:`Linear`,
  :class:`Circular`, :class:`Oscillating`, :class:`Waypoints`, :class:`Swing`,
  :class:`LinkMotion`;
  registered in :data:`MOTIONS`. An :class:`Obstacle` is a shape carried by a motion.
- :class:`DistanceEstimator`: robot capsules to obstacles once per control step (closed forms
  and the thesis's warm-started steepest descent (4.12)-(4.18)), returning a dense
  :class:`PairGrid` of every (segment, obstacle) pair;
  :func:`closest_points` for one-off queries; :func:`closest_points_convex` for two convex
  shapes (4.32)-(4.35).
- :class:`ExactDistance`: the same through coal (GJK), the oracle and an alternative backend
  (its :meth:`~ExactDistance.update` returns the same :class:`PairGrid`).
- Every public entry point checks its input (:mod:`escort.geometry.checks`): non-finite or
  wrong-shaped arguments raise :class:`~escort.errors.ShapeError` naming them.

See docs/geometry.md.
"""

from escort.geometry.base import SHAPES, Shape
from escort.geometry.convex_pair import ClosestPair, ConvexPairEstimator, closest_points_convex
from escort.geometry.estimator import Closest, DescentParams, DistanceEstimator, closest_points
from escort.geometry.exact import ExactDistance, ExactResult, to_coal
from escort.geometry.motion import (
    MOTIONS,
    Circular,
    Linear,
    LinkMotion,
    Motion,
    Oscillating,
    Static,
    Swing,
    Waypoints,
)
from escort.geometry.obstacle import Obstacle
from escort.geometry.pair_grid import PairGrid
from escort.geometry.rfunctions import Intersection, Union
from escort.geometry.segment import point_segment, segment_box, segment_segment
from escort.geometry.shapes import (
    Box,
    Capsule,
    Cylinder,
    Ellipsoid,
    HalfSpace,
    Sphere,
    Superellipse,
    Superellipsoid,
)
from escort.geometry.tables import TableError, motion_from_table, shape_from_table

__all__ = [
    "MOTIONS",
    "SHAPES",
    "Box",
    "Capsule",
    "Circular",
    "Closest",
    "ClosestPair",
    "ConvexPairEstimator",
    "Cylinder",
    "DescentParams",
    "DistanceEstimator",
    "Ellipsoid",
    "ExactDistance",
    "ExactResult",
    "HalfSpace",
    "Intersection",
    "Linear",
    "LinkMotion",
    "Motion",
    "Obstacle",
    "Oscillating",
    "PairGrid",
    "Shape",
    "Sphere",
    "Static",
    "Superellipse",
    "Superellipsoid",
    "Swing",
    "TableError",
    "Union",
    "Waypoints",
    "closest_points",
    "closest_points_convex",
    "motion_from_table",
    "point_segment",
    "segment_box",
    "segment_segment",
    "shape_from_table",
    "to_coal",
]
