"""The log of a run, ``log.npz``: one table of every key, its shape, unit, meaning and getter.

:data:`FIELDS` is the single description of the log. The recorder reads it to lay out one
float row per sample and to fill it (each field's ``get``); :func:`finish` turns the raw
samples into the documented arrays (rotation matrices become continuous (x, y, z, w)
quaternions, the task Jacobians det J and cond J); docs/log-format.md documents the same
keys, units and meanings, and a test holds the two equal; the report's synthetic run is
checked against it too (:func:`documented_shapes`).

Shapes are per sample, in terms of the :class:`Layout` of the run: ``nf``/``nl`` the
follower's and leader's joints, ``Kf``/``Kl`` their capsules, ``M`` obstacles, ``Ke`` the
follower bodies the controller measures, ``Pm`` its measured columns (obstacles, then leader
capsules when they are obstacles), ``Pj`` the judge's columns (obstacles, then every leader
capsule), ``nt`` the task-space rows, ``Nt`` the camera's targets and ``Ps`` the bodies its
lines of sight are measured against (obstacles, leader capsules, follower capsules).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from escort.robots.measures import jacobian_determinant, manipulability
from escort.sim.recorder import Recorder, continuous_quaternions
from escort.spatial import quaternions_from_matrices

__all__ = [
    "FIELDS",
    "Field",
    "Layout",
    "LoggedKey",
    "Sample",
    "documented_shapes",
    "finish",
    "logged_keys",
    "recorder",
]


class Layout(NamedTuple):
    """The sizes that shape a run's log (module docstring)."""

    nf: int
    Kf: int
    nt: int
    nl: int = 0
    Kl: int = 0
    M: int = 0
    Ke: int = 0
    Pm: int = 0
    Pj: int = 0
    leader: bool = False
    world: bool = False
    tool: bool = False
    barrier: bool = False
    Nt: int = 0
    Ps: int = 0
    camera: bool = False
    clear_view: bool = False

    @classmethod
    def of(cls, sim: Any) -> Layout:
        """The layout of a :class:`~escort.sim.loop.Simulation`."""
        f = sim.follower
        out = cls(f.nq, f.n_capsules, len(f.task_rows))
        if sim.leader is not None:
            lr = sim.leader.robot
            out = out._replace(leader=True, nl=lr.nq, Kl=lr.n_capsules)
        if sim.avoidance is not None:
            world = sim.avoidance.world
            out = out._replace(
                world=True,
                M=world.n_obstacles,
                Ke=world.bodies.K,
                Pm=world.n_columns,
                Pj=sim.avoidance.judge.n_columns,
                tool=sim.avoidance.judge.tool_row,
                barrier=sim.avoidance.filter is not None,
            )
        camera = getattr(sim, "camera", None)
        if camera is not None:
            out = out._replace(
                camera=True,
                Nt=camera.lines.Nt,
                Ps=camera.lines.n_columns,
                clear_view=camera.law is not None,
            )
        return out


class Sample(NamedTuple):
    """What a logged sample is made of: the simulation, the step's index ``k`` and the step,
    the exact clearance (an empty array without obstacles), the obstacles' states at t,
    the wall time of the control computation [us] and the camera's lines of sight (None
    without a camera)."""

    sim: Any
    k: int
    step: Any
    clearance: np.ndarray
    obstacles: list
    us: float
    sight: Any = None


_ZERO3 = np.zeros(3)


def _orientation(s: Sample) -> np.ndarray:
    o = s.step.error.orientation
    return _ZERO3 if o is None else o.Phi


def _measured_distance(s: Sample) -> np.ndarray:
    d = s.step.sensed.pairs.distance
    return np.where(np.isfinite(d), d, np.nan).ravel()


@dataclass(frozen=True)
class Field:
    """One log key. ``shape(layout)`` per sample; ``get(sample)`` its values (flattened into
    the row); ``group``: ``"run"`` (always), ``"leader"``, ``"world"`` (obstacles or
    ``[avoidance]``), ``"tool"`` or ``"barrier"`` (``method = "cbf_qp"``); ``unit`` and
    ``meaning`` as docs/log-format.md shows them. A ``_rotation`` key is recorded as
    matrices and logged as ``_quaternion`` (T, 4); ``task_jacobian`` is logged as ``det_j``
    and ``cond_j``; ``boolean`` keys as bools."""

    key: str
    shape: Callable[[Layout], tuple[int, ...]]
    get: Callable[[Sample], Any]
    unit: str
    meaning: str
    group: str = "run"
    boolean: bool = False


def _f(
    key: str,
    shape: Callable[[Layout], tuple],
    get: Callable[[Sample], Any],
    unit: str,
    meaning: str,
    group: str = "run",
    boolean: bool = False,
) -> Field:
    return Field(key, shape, get, unit, meaning, group, boolean)


#: Every field of ``log.npz``, in row order.
FIELDS: tuple[Field, ...] = (
    _f("t", lambda L: (), lambda s: (s.step.t,), "s", "time of the sample"),
    _f("follower_q", lambda L: (L.nf,), lambda s: s.step.kin.q, "rad", "follower joint angles"),
    _f("follower_dq", lambda L: (L.nf,), lambda s: s.step.kin.dq, "rad/s", "follower joint rates"),
    _f(
        "follower_tau",
        lambda L: (L.nf,),
        lambda s: s.step.tau,
        "N m",
        "follower joint torques applied (after saturation)",
    ),
    _f(
        "follower_tau_saturated",
        lambda L: (L.nf,),
        lambda s: s.step.saturated,
        "bool",
        "torque limit active for that joint",
        boolean=True,
    ),
    _f(
        "reference_position",
        lambda L: (3,),
        lambda s: s.step.reference.x,
        "m",
        "the follower's reference x_d (6.2)",
    ),
    _f(
        "reference_rotation",
        lambda L: (3, 3),
        lambda s: s.step.reference.R.ravel(),
        "-",
        "the follower's reference R_d (6.2)",
    ),
    _f(
        "reference_velocity",
        lambda L: (6,),
        lambda s: (s.step.reference.v, s.step.reference.omega),
        "m/s, rad/s",
        "[xdot_d; omega_d]",
    ),
    _f(
        "reference_acceleration",
        lambda L: (6,),
        lambda s: (s.step.reference.a, s.step.reference.domega),
        "m/s^2, rad/s^2",
        "[xddot_d; omegadot_d]",
    ),
    _f(
        "follower_position", lambda L: (3,), lambda s: s.step.kin.x, "m", "follower tool position x"
    ),
    _f(
        "follower_rotation",
        lambda L: (3, 3),
        lambda s: s.step.kin.R.ravel(),
        "-",
        "follower tool orientation R",
    ),
    _f(
        "follower_velocity",
        lambda L: (6,),
        lambda s: s.step.kin.v,
        "m/s, rad/s",
        "follower tool twist J dq",
    ),
    _f("position_error", lambda L: (3,), lambda s: s.step.error.e, "m", "e = x - x_d (5.11)"),
    _f(
        "orientation_error",
        lambda L: (3,),
        _orientation,
        "rad",
        "Phi_e, roll-pitch-yaw (phi, theta, psi) of R^T R_d (5.13), (6.22)-(6.24)",
    ),
    _f(
        "orientation_error_angle",
        lambda L: (),
        lambda s: (0.0 if s.step.error.orientation is None else s.step.error.orientation.angle,),
        "rad",
        "geodesic angle of R^T R_d",
    ),
    _f(
        "task_jacobian",
        lambda L: (L.nt, L.nf),
        lambda s: s.step.kin.J[: s.sim.follower.task_rows.size].ravel(),
        "-",
        "the follower's task Jacobian (logged as det_j and cond_j)",
    ),
    _f(
        "follower_capsules",
        lambda L: (L.Kf, 2, 3),
        lambda s: s.step.kin.capsules.ravel(),
        "m",
        "follower capsule segment end points",
    ),
    _f(
        "control_step_us",
        lambda L: (),
        lambda s: (s.us,),
        "µs",
        "wall time of the control computation of that step",
    ),
    _f(
        "leader_q",
        lambda L: (L.nl,),
        lambda s: s.step.leader.kin.q,
        "rad",
        "leader joint angles",
        "leader",
    ),
    _f(
        "leader_dq",
        lambda L: (L.nl,),
        lambda s: s.step.leader.kin.dq,
        "rad/s",
        "leader joint rates",
        "leader",
    ),
    _f(
        "leader_tau",
        lambda L: (L.nl,),
        lambda s: s.step.leader.tau,
        "N m",
        "leader joint torques applied",
        "leader",
    ),
    _f(
        "leader_q_desired",
        lambda L: (L.nl,),
        lambda s: s.sim.leader.law.desired(s.k)[0],
        "rad",
        "leader's desired joints (its trajectory through IK)",
        "leader",
    ),
    _f(
        "leader_position",
        lambda L: (3,),
        lambda s: s.step.leader.kin.x,
        "m",
        "leader tool (end-effector frame) position",
        "leader",
    ),
    _f(
        "leader_rotation",
        lambda L: (3, 3),
        lambda s: s.step.leader.kin.R.ravel(),
        "-",
        "leader tool orientation",
        "leader",
    ),
    _f(
        "leader_capsules",
        lambda L: (L.Kl, 2, 3),
        lambda s: s.step.leader.kin.capsules.ravel(),
        "m",
        "leader capsule segment end points",
        "leader",
    ),
    _f(
        "obstacle_position",
        lambda L: (L.M, 3),
        lambda s: np.array([o.x for o in s.obstacles]).ravel(),
        "m",
        "position of each obstacle's shape frame",
        "world",
    ),
    _f(
        "obstacle_rotation",
        lambda L: (L.M, 3, 3),
        lambda s: np.array([o.R for o in s.obstacles]).ravel(),
        "-",
        "orientation of each obstacle's shape frame",
        "world",
    ),
    _f(
        "clearance",
        lambda L: (L.Kf, L.Pj),
        lambda s: s.clearance[: s.sim.follower.n_capsules].ravel(),
        "m",
        "exact surface-to-surface distance (coal), negative on penetration; +inf for pairs "
        "declared `ignore`",
        "world",
    ),
    _f(
        "tool_clearance",
        lambda L: (L.Pj,),
        lambda s: s.clearance[s.sim.follower.n_capsules],
        "m",
        "exact distance (coal) of the tool sphere (end-effector-only avoidance) to every "
        "obstacle and leader capsule",
        "tool",
    ),
    _f(
        "repulsive_force",
        lambda L: (6,),
        lambda s: s.step.avoidance.W,
        "m/s^2, rad/s^2",
        "[W_p; W_o], the repulsion mapped to the end effector (5.33)",
        "world",
    ),
    _f(
        "projected_position_error",
        lambda L: (3,),
        lambda s: s.step.avoidance.projector @ s.step.error.e,
        "m",
        "P e: e projected on the free directions (6.11), (6.94)",
        "world",
    ),
    _f(
        "contact_normal",
        lambda L: (3,),
        lambda s: s.step.avoidance.normal,
        "-",
        "n = W_p / \\|W_p\\| (zero away from obstacles)",
        "world",
    ),
    _f(
        "active_contacts",
        lambda L: (),
        lambda s: (float(np.count_nonzero(s.step.avoidance.force)),),
        "-",
        "number of contacts pushing at that sample",
        "world",
    ),
    _f(
        "barrier_count",
        lambda L: (),
        lambda s: (float(s.step.barrier.barriers),),
        "-",
        "collision barriers in the barrier QP (pairs within the sensing range)",
        "barrier",
    ),
    _f(
        "barrier_active",
        lambda L: (),
        lambda s: (float(s.step.barrier.active),),
        "-",
        "constraints active at the QP's solution (positive multiplier)",
        "barrier",
    ),
    _f(
        "barrier_min_h",
        lambda L: (),
        lambda s: (s.step.barrier.min_h,),
        "m",
        "smallest barrier value h = d - d_safe (NaN without barriers)",
        "barrier",
    ),
    _f(
        "barrier_slack",
        lambda L: (),
        lambda s: (s.step.barrier.slack,),
        "m/s^2, rad/s^2",
        "largest slack of the QP's barriers and joint limits (0: every constraint held)",
        "barrier",
    ),
    _f(
        "qp_status",
        lambda L: (),
        lambda s: (float(s.step.barrier.status),),
        "-",
        "0: the thesis's ddq met every constraint (no solve), 1: solved, 2: solver failed, "
        "braking action applied",
        "barrier",
    ),
    _f(
        "qp_solve_us",
        lambda L: (),
        lambda s: (s.step.barrier.solve_us,),
        "µs",
        "wall time of the QP solver in that step (0 when it was not called)",
        "barrier",
    ),
    _f(
        "estimated_distance",
        lambda L: (L.Ke, L.Pm),
        _measured_distance,
        "m",
        "the distance the controller used (estimator, or coal for leader and self pairs); "
        "NaN beyond the sensing range",
        "world",
    ),
    _f(
        "closest_robot_point",
        lambda L: (L.Ke, L.Pm, 3),
        lambda s: s.step.sensed.pairs.robot_point.ravel(),
        "m",
        "the controller's witness point on the robot body's surface (NaN for an obstacle the "
        "estimator's broad phase let sleep: beyond twice the sensing range, not measured)",
        "world",
    ),
    _f(
        "closest_obstacle_point",
        lambda L: (L.Ke, L.Pm, 3),
        lambda s: s.step.sensed.pairs.obstacle_point.ravel(),
        "m",
        "its witness point on the obstacle's surface (NaN likewise)",
        "world",
    ),
    _f(
        "camera_position",
        lambda L: (3,),
        lambda s: s.sight.camera[:3, 3],
        "m",
        "the camera's position (the follower's tool pose times the mount)",
        "camera",
    ),
    _f(
        "camera_rotation",
        lambda L: (3, 3),
        lambda s: s.sight.camera[:3, :3].ravel(),
        "-",
        "the camera's orientation (z the optical axis, x the image's horizontal axis)",
        "camera",
    ),
    _f(
        "reference_camera_position",
        lambda L: (3,),
        lambda s: (
            s.step.nominal_reference.T[:3, :3] @ s.sim.camera.camera.mount[:3, 3]
            + s.step.nominal_reference.x
        ),
        "m",
        "the nominal viewpoint: the camera's position at the objective's reference pose",
        "camera",
    ),
    _f(
        "target_position",
        lambda L: (L.Nt, 3),
        lambda s: s.sight.targets.ravel(),
        "m",
        "each target point the camera must see",
        "camera",
    ),
    _f(
        "line_of_sight_clearance",
        lambda L: (L.Nt, L.Ps),
        lambda s: s.sight.clearance.ravel(),
        "m",
        "exact distance (coal) from each target's sight segment to each obstacle, leader "
        "capsule and follower capsule, negative where it passes through; +inf for the "
        "bodies left out (the camera's mount, the target's own end) and when nothing is left "
        "to occlude",
        "camera",
    ),
    _f(
        "line_of_sight_clear",
        lambda L: (L.Nt,),
        lambda s: s.sight.clear,
        "bool",
        "every clearance of the target's sight segment is positive",
        "camera",
        boolean=True,
    ),
    _f(
        "target_in_view",
        lambda L: (L.Nt,),
        lambda s: s.sight.in_view,
        "bool",
        "the target is inside the field of view and the near-far range",
        "camera",
        boolean=True,
    ),
    _f(
        "view_angle",
        lambda L: (L.Nt,),
        lambda s: s.sight.view_angle,
        "rad",
        "angle between the optical axis and the ray from the camera to the target",
        "camera",
    ),
    _f(
        "view_distance",
        lambda L: (L.Nt,),
        lambda s: s.sight.view_distance,
        "m",
        "distance from the camera to the target",
        "camera",
    ),
    _f(
        "reference_view_feasible",
        lambda L: (),
        lambda s: (bool(s.sight.reference_feasible),),
        "bool",
        "the nominal viewpoint (the camera at the objective's reference pose) saw every target "
        "clear of every obstacle and leader capsule and stood outside them",
        "camera",
        boolean=True,
    ),
    _f(
        "line_of_sight_push",
        lambda L: (6,),
        lambda s: s.step.clear_view.W,
        "m/s^2, rad/s^2",
        "the line-of-sight term mapped to the end effector (5.33), after the priority projection",
        "clear_view",
    ),
    _f(
        "line_of_sight_push_free",
        lambda L: (6,),
        lambda s: s.step.clear_view.W_free,
        "m/s^2, rad/s^2",
        "the same before the priority projection",
        "clear_view",
    ),
    _f(
        "line_of_sight_holding",
        lambda L: (),
        lambda s: (s.step.clear_view.holding,),
        "bool",
        "the line-of-sight term holds the line (false: it has let go beyond max_angle_deg)",
        "clear_view",
        boolean=True,
    ),
)


def fields_of(layout: Layout) -> list[Field]:
    """The fields a run of this layout logs, in row order."""
    present = {
        "run": True,
        "leader": layout.leader,
        "world": layout.world,
        "tool": layout.tool,
        "barrier": layout.barrier,
        "camera": layout.camera,
        "clear_view": layout.clear_view,
    }
    groups = {group for group, on in present.items() if on}
    measured = {"estimated_distance", "closest_robot_point", "closest_obstacle_point"}
    return [f for f in FIELDS if f.group in groups and not (f.key in measured and layout.Pm == 0)]


def recorder(layout: Layout, n_samples: int) -> tuple[Recorder, list[Field]]:
    """A :class:`Recorder` for ``n_samples`` samples of a run of this layout, and its fields."""
    fields = fields_of(layout)
    return (
        Recorder(
            n_samples,
            {f.key: f.shape(layout) for f in fields},
            bool_fields=[f.key for f in fields if f.boolean],
        ),
        fields,
    )


def row(fields: list[Field], sample: Sample) -> list:
    """One sample's values, field by field (the recorder concatenates them)."""
    parts: list = []
    for f in fields:
        value = f.get(sample)
        if isinstance(value, tuple) and value and isinstance(value[0], np.ndarray):
            parts.extend(value)
        else:
            parts.append(value)
    return parts


def finish(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Turn the recorded samples into the documented log (docs/log-format.md).

    Rotation matrices become (x, y, z, w) quaternions, continuous in time; the task
    Jacobians give det J and the condition number (2-norm, one batched SVD).
    """
    out = {}
    for key, value in arrays.items():
        if key.endswith("_rotation"):
            quats = quaternions_from_matrices(value)
            out[key.replace("_rotation", "_quaternion")] = continuous_quaternions(quats)
        elif key == "task_jacobian":
            out |= _jacobian_measures(value)
        else:
            out[key] = value
    return out


def _jacobian_measures(J: np.ndarray) -> dict[str, Any]:
    """det J (square task Jacobians only, (3.37)), the manipulability sqrt(det(J J^T)) and
    the condition number (2-norm, one batched SVD) of the logged Jacobians (T, nt, nf)."""
    out = {"manipulability": manipulability(J) if len(J) else np.zeros(0)}
    if J.shape[1] == J.shape[2]:
        out["det_j"] = jacobian_determinant(J) if len(J) else np.zeros(0)
    if len(J):
        sv = np.linalg.svd(J, compute_uv=False)
        out["cond_j"] = sv[:, 0] / np.maximum(sv[:, -1], 1e-300)
    else:
        out["cond_j"] = np.zeros(0)
    return out


class LoggedKey(NamedTuple):
    """A key of ``log.npz`` as documented: per-sample ``shape``, ``unit``, ``meaning`` and
    the ``group`` of runs that have it (``run``: every run; ``leader``; ``world``: obstacles
    or ``[avoidance]``; ``tool``: end-effector-only avoidance; ``barrier``: the barrier QP,
    ``[avoidance] method = "cbf_qp"``; ``camera``: a ``[camera]``; ``clear_view``: its
    line-of-sight term on)."""

    key: str
    shape: tuple
    unit: str
    meaning: str
    group: str


def logged_keys(layout: Layout) -> list[LoggedKey]:
    """The keys of ``log.npz`` of a run of this layout, after :func:`finish`."""
    out = []
    for f in fields_of(layout):
        shape = f.shape(layout)
        if f.key.endswith("_rotation"):
            key = f.key.replace("_rotation", "_quaternion")
            meaning = f"{f.meaning}, as a unit quaternion (x, y, z, w), continuous in time"
            out.append(LoggedKey(key, (*shape[:-2], 4), "-", meaning, f.group))
        elif f.key == "task_jacobian":
            if layout.nt == layout.nf:
                out.append(LoggedKey("det_j", (), "-", _DET_J, f.group))
            out.append(LoggedKey("manipulability", (), "-", _MANIPULABILITY, f.group))
            out.append(LoggedKey("cond_j", (), "-", _COND_J, f.group))
        else:
            out.append(LoggedKey(f.key, shape, f.unit, f.meaning, f.group))
    return out


_DET_J = "det J of the follower's task Jacobian (3.37), square task Jacobians only"
_MANIPULABILITY = "sqrt(det(J J^T)) of the follower's task Jacobian (any shape)"
_COND_J = "condition number (2-norm) of the follower's task Jacobian"


def documented_shapes(layout: Layout) -> dict[str, tuple[int, ...]]:
    """The keys of ``log.npz`` of a run of this layout and their per-sample shapes."""
    return {k.key: k.shape for k in logged_keys(layout)}
