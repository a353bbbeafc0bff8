"""Shortest distances between robot capsules and obstacles, once per control step.

:class:`DistanceEstimator` measures every (robot segment, obstacle) pair at once and returns
a dense :class:`~escort.geometry.pair_grid.PairGrid`. Pairs are batched by obstacle kind,
with no Python loop over pairs:

=====================================  ===============================================
obstacle (or union piece)              method
=====================================  ===============================================
HalfSpace                              closed form: the lower endpoint (exact)
Sphere, Capsule, planar circle         closed form: segment-segment (exact)
Box, Ellipsoid, Cylinder,              the thesis's steepest-descent system (4.12)-(4.18),
Superellipsoid/-ellipse, planar        warm-started from the previous step (4.5), one
Capsule (stadium), Intersection, any   iteration per update; see :mod:`escort.geometry.descent`
other Shape
Union                                  each convex piece on its own, then the closest
=====================================  ===============================================

``closed_form="all"`` measures boxes in closed form too (exact, endpoints and faces, see
:func:`~escort.geometry.segment.segment_box`); ``closed_form=False`` sends every obstacle but
half-spaces through the descent (the thesis's method for everything). With the ``"newton"``
step, boxes and cylinders are measured through their exact signed distances (one smooth
piece each); R-function composites keep their pieces (the rows of J_beta, (4.25)). All the
shapes of the descent share one batch (one per smooth / piecewise kind), so each update costs
a fixed number of numpy calls whatever the number of pairs. The descent state (psi) is kept
in each obstacle's own frame, so it follows the obstacle's motion for free; only the robot's
motion has to be tracked.

Broad phase: a pair whose bounding-sphere distance exceeds the sensing range is inactive; a descent
batch whose pairs are all inactive is not iterated at all (its state is frozen and restarted
when it comes near), and the inactive pairs of an iterated batch ride along at the marginal
cost of one more array element. With ``broad_phase=True`` (the controller's sensing) an
obstacle beyond twice the sensing range sleeps: neither measured nor read until, by its
motion's speed bound and the robot's odometer, it may have come back
(:mod:`~escort.geometry.estimator.broad_phase`); the awake obstacles are measured by
batches of their subsets (:mod:`~escort.geometry.estimator.awake`), with the same results
within range.

The modules, one concept each:

- :mod:`~escort.geometry.estimator.estimator`: :class:`DistanceEstimator`, the update loop;
- :mod:`~escort.geometry.estimator.closest`: :func:`closest_points`, :class:`Closest`;
- :mod:`~escort.geometry.estimator.params`: :class:`DescentParams`, the step rule's constants;
- :mod:`~escort.geometry.estimator.columns`: the column layout and :class:`ColumnBuffers`;
- :mod:`~escort.geometry.estimator.frames`: the obstacles' and columns' world frames;
- :mod:`~escort.geometry.estimator.segments`: :class:`SegmentBatch`, the robot's segments;
- :mod:`~escort.geometry.estimator.batch`: the :class:`Batch` interface and its input;
- :mod:`~escort.geometry.estimator.halfspaces`, :mod:`~escort.geometry.estimator.capsules`,
  :mod:`~escort.geometry.estimator.boxes`: the closed forms;
- :mod:`~escort.geometry.estimator.descent_batch` and
  :mod:`~escort.geometry.estimator.canonical`: the descent and its shapes' evaluation;
- :mod:`~escort.geometry.estimator.broad_phase` and
  :mod:`~escort.geometry.estimator.awake`: the sleeping obstacles and the awake columns;
- :mod:`~escort.geometry.estimator.kernels`: the fast path (:mod:`escort.compiled`): the
  closed forms, the gather and the rates of an update in one compiled call, around the
  batches below;
- :mod:`~escort.geometry.estimator.descent_kernels`: a descent batch's update in one
  compiled call (``"newton"``, one iteration, smooth primitives; the rare cases and every
  other descent left to the reference);
- :mod:`~escort.geometry.estimator.box_kernels`: the closed-form boxes, compiled.
"""

from escort.geometry.estimator.batch import Batch, BatchInput
from escort.geometry.estimator.closest import Closest, closest_points
from escort.geometry.estimator.columns import ColumnBuffers, ColumnLayout
from escort.geometry.estimator.estimator import DistanceEstimator
from escort.geometry.estimator.params import STEP_RULES, DescentParams
from escort.geometry.estimator.segments import SegmentBatch

__all__ = [
    "STEP_RULES",
    "Batch",
    "BatchInput",
    "Closest",
    "ColumnBuffers",
    "ColumnLayout",
    "DescentParams",
    "DistanceEstimator",
    "SegmentBatch",
    "closest_points",
]
