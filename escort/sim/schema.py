"""The scenario file schema (TOML, validated with pydantic). Field docs: docs/scenarios.md.

Every model forbids unknown keys and non-finite floats; kinds are tagged unions on ``kind``
so an unknown kind is reported with the list of known ones.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt, model_validator

from escort.control.follower import POSTURE_KD, POSTURE_KP
from escort.control.inverse import EXTRA, REGION
from escort.control.limits import BRAKING_TIME
from escort.geometry.ranges import DEFAULT_RANGE
from escort.spatial import quaternion_matrix, rpy_matrix


class Strict(BaseModel):
    # strict: no strings or booleans where numbers go (ints are fine for floats)
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True, strict=True)


Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Vec4 = Annotated[list[float], Field(min_length=4, max_length=4)]
_Positive = Annotated[float, Field(gt=0)]
_NonNegative = Annotated[float, Field(ge=0)]
#: A per-joint value: one number for every joint, or one per joint (checked against the
#: robot's joint count when the run is built).
Gain = _Positive | list[_Positive]
NonNegativeGain = _NonNegative | list[_NonNegative]


class PoseSpec(Strict):
    """A pose: ``position`` [m] and an orientation as ``rpy_deg`` (3.44) or ``quaternion``."""

    position: Vec3 = [0.0, 0.0, 0.0]
    rpy_deg: Vec3 | None = None
    quaternion: Vec4 | None = Field(default=None, description="x, y, z, w; unit norm")

    @model_validator(mode="after")
    def _one_orientation(self) -> PoseSpec:
        if self.rpy_deg is not None and self.quaternion is not None:
            raise ValueError("give either rpy_deg or quaternion, not both")
        if self.quaternion is not None and abs(np.linalg.norm(self.quaternion) - 1.0) > 1e-6:
            raise ValueError("quaternion must have unit norm")
        return self

    def matrix(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = self.position
        if self.rpy_deg is not None:
            T[:3, :3] = rpy_matrix(np.deg2rad(self.rpy_deg))
        elif self.quaternion is not None:
            T[:3, :3] = quaternion_matrix(np.asarray(self.quaternion))
        return T


class InitialSpec(Strict):
    """Start configuration: exactly one of ``q`` [rad], ``q_deg`` [deg] or ``branch``.

    ``branch`` (e.g. ``"elbow_up"``, ``"right/up/noflip"``) picks the IK solution of the
    initial tool pose on that branch. ``offset_deg`` is added to the result (to start off
    the reference).
    """

    q: list[float] | None = None
    q_deg: list[float] | None = None
    branch: str | None = None
    offset_deg: list[float] | None = None

    @model_validator(mode="after")
    def _exactly_one(self) -> InitialSpec:
        given = [k for k in ("q", "q_deg", "branch") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of q, q_deg or branch")
        return self


# ---- leader ------------------------------------------------------------------------------


class OrientationSpec(Strict):
    """Tool orientation of a periodic trajectory: rpy_deg + wobble_deg sin(2 pi wobble_hz t)."""

    rpy_deg: Vec3 = [0.0, 0.0, 0.0]
    wobble_deg: Vec3 = [0.0, 0.0, 0.0]
    wobble_hz: float = Field(default=0.0, ge=0.0)


class WaypointsSpec(Strict):
    kind: Literal["waypoints"]
    times: list[float]
    positions: list[Vec3]
    rpy_deg: Vec3 | list[Vec3] = [0.0, 0.0, 0.0]


class CircleSpec(Strict):
    kind: Literal["circle"]
    center: Vec3
    radius: PositiveFloat
    period: PositiveFloat
    normal: Vec3 = [0.0, 0.0, 1.0]
    start_angle_deg: float = 0.0
    orientation: OrientationSpec = OrientationSpec()
    ramp: float = Field(default=1.0, ge=0.0)


class LissajousSpec(Strict):
    kind: Literal["lissajous"]
    center: Vec3
    amplitude: Vec3
    frequency_hz: Vec3
    phase_deg: Vec3 = [0.0, 0.0, 0.0]
    orientation: OrientationSpec = OrientationSpec()
    ramp: float = Field(default=1.0, ge=0.0)


class CsvSpec(Strict):
    kind: Literal["csv"]
    path: str = Field(description="relative to the scenario file")


class StaticPoseSpec(Strict):
    """A reference standing still at ``pose`` (for scenarios without a leader robot)."""

    kind: Literal["static"]
    pose: PoseSpec


TrajectorySpec = Annotated[
    WaypointsSpec | CircleSpec | LissajousSpec | CsvSpec, Field(discriminator="kind")
]
ReferenceTrajectorySpec = Annotated[
    WaypointsSpec | CircleSpec | LissajousSpec | CsvSpec | StaticPoseSpec,
    Field(discriminator="kind"),
]


class LeaderControllerSpec(Strict):
    """The leader's joint PD with gravity compensation (chapter 7).

    ``kp`` [N m/rad], ``kd`` [N m s/rad]: scalars or one per joint; when omitted they follow
    from ``natural_frequency`` [rad/s] and ``damping_ratio`` (docs/scenarios.md).
    """

    kind: Literal["pd"] = "pd"
    kp: Gain | None = None
    kd: Gain | None = None
    natural_frequency: PositiveFloat = 6.0
    damping_ratio: PositiveFloat = 0.5


class RobotSpec(Strict):
    robot: str = Field(description="a name from escort.robots.ROBOTS")
    base: PoseSpec = PoseSpec()
    initial: InitialSpec
    friction: NonNegativeGain | None = Field(
        default=None, description="viscous, N m s/rad per joint"
    )
    torque_limits: Gain | Literal[False] | None = Field(
        default=None,
        description="N m per joint (default: the robot model's; false: none)",
    )


class LeaderSpec(RobotSpec):
    trajectory: TrajectorySpec
    controller: LeaderControllerSpec = LeaderControllerSpec()
    ik_rate_hz: PositiveFloat = 200.0


# ---- follower ----------------------------------------------------------------------------


class LimitsSpec(Strict):
    """The follower law's joint limits (escort.control.limits)."""

    joint_limits: bool = Field(
        default=True,
        description="no joint moves towards a limit faster than it can stop at it",
    )
    speed_limits: bool = Field(default=True, description="no joint faster than its rated speed")
    braking_time: PositiveFloat = Field(
        default=BRAKING_TIME, description="s to reach or shed the rated speed"
    )
    joint_limit_field: bool = Field(
        default=False, description="the thesis's joint-limit field (6.96)-(6.97) as well"
    )
    joint_limit_eta: PositiveFloat = Field(default=1.0, description="the field's gain, rad^3/s^2")
    joint_limit_rho0_deg: PositiveFloat = Field(default=10.0, description="its range, deg")


class TaskSpaceSpec(LimitsSpec):
    """Task-space controller (6.20): scalar gains kp, kd (position), kpo, kdo (orientation)."""

    kind: Literal["task_space"] = "task_space"
    kp: PositiveFloat = 100.0
    kd: PositiveFloat = 20.0
    kpo: PositiveFloat = 100.0
    kdo: PositiveFloat = 20.0
    damping: float = Field(
        default=1e-3, ge=0.0, description="damping factor k of J^T (J J^T + k^2 I)^-1"
    )
    singular_region: float = Field(
        default=REGION, ge=0.0, description="smallest singular value below which damping grows"
    )
    singular_damping: float = Field(
        default=EXTRA, ge=0.0, description="largest extra damping factor at a singularity"
    )
    posture_kp: float = Field(
        default=POSTURE_KP, ge=0.0, description="1/s^2, the posture term the task leaves free"
    )
    posture_kd: float = Field(
        default=POSTURE_KD, ge=0.0, description="1/s, the joint damping the task leaves free"
    )
    contact_fit: bool = Field(
        default=True,
        description="a command that does not fit the limits keeps the pushing contacts' "
        "accelerations first (escort.control.effort.fit_command)",
    )
    gamma: bool = Field(default=False, description="the curvature feed-forward term (6.47)")
    gamma_acceleration: bool = Field(
        default=False, description="include the second-derivative term of gamma (6.4.1)"
    )


class JointSpaceSpec(LimitsSpec):
    """The joint-space baseline of section 5.9 (5.21)/(5.23)."""

    kind: Literal["joint_space"]
    kp: PositiveFloat = 100.0
    kd: PositiveFloat = 20.0
    projected_reference: bool = False
    projection_margin: float = Field(default=0.05, ge=0.0)


FollowerControllerSpec = Annotated[TaskSpaceSpec | JointSpaceSpec, Field(discriminator="kind")]


class FollowerSpec(RobotSpec):
    controller: FollowerControllerSpec = TaskSpaceSpec()


# ---- objective ---------------------------------------------------------------------------


class MirrorSpec(Strict):
    kind: Literal["mirror"]
    offset: PoseSpec = PoseSpec()


class OffsetSpec(Strict):
    kind: Literal["offset"]
    offset: PoseSpec


class LookAtSpec(Strict):
    kind: Literal["look_at"]
    standoff: PositiveFloat
    direction: Vec3
    frame: Literal["world", "tool"] = "world"
    up: Vec3 = [0.0, 0.0, 1.0]


ObjectiveSpec = Annotated[MirrorSpec | OffsetSpec | LookAtSpec, Field(discriminator="kind")]


# ---- obstacles and avoidance --------------------------------------------------------------


class ObstacleSpec(Strict):
    """One obstacle: a shape (``kind`` + parameters, its own frame) and how it moves."""

    name: str | None = None
    shape: dict[str, Any]
    motion: dict[str, Any] = Field(default_factory=lambda: {"kind": "static"})
    ignore: list[str] = Field(
        default_factory=list,
        description="follower capsules that may touch this obstacle (a base on its floor)",
    )


#: [avoidance] keys that moved to [follower.controller] (the follower law's limits).
MOVED_TO_CONTROLLER = {
    "joint_limits": "joint_limit_field",
    "joint_limit_eta": "joint_limit_eta",
    "joint_limit_rho0_deg": "joint_limit_rho0_deg",
}


class AvoidanceSpec(Strict):
    """Repulsive fields and what they act on (chapters 5-6)."""

    @model_validator(mode="before")
    @classmethod
    def _moved_keys(cls, data: Any) -> Any:
        moved = [k for k in MOVED_TO_CONTROLLER if isinstance(data, dict) and k in data]
        if moved:
            new = ", ".join(MOVED_TO_CONTROLLER[k] for k in moved)
            raise ValueError(
                f"{', '.join(moved)} moved to [follower.controller] as {new} (the follower "
                "law keeps the joint limits, and they are on by default): docs/scenarios.md"
            )
        return data

    field: Literal["distance", "ttc"] = "distance"
    eta: PositiveFloat = 1.0
    rho0: PositiveFloat = Field(
        default=DEFAULT_RANGE, description="influence distance of the distance field (5.1), m"
    )
    sensing_range: PositiveFloat | None = Field(
        default=None,
        description="pairs closer than this become contacts, m (default: rho0)",
    )
    t0: PositiveFloat = 1.0
    discretization: Literal["implicit", "explicit"] = Field(
        default="implicit",
        description="the TTC field at the closing rate it leaves at the end of the step, or "
        "(5.4) at the step's start as printed",
    )
    ttc_guard: bool = Field(
        default=True,
        description="the TTC field is max((5.4), a short-range distance field (5.1)): 5.3's "
        "force growing without bound near contact (false: (5.4) alone, as the thesis)",
    )
    guard_rho0: PositiveFloat = Field(default=0.05, description="the guard's range, m")
    guard_eta: PositiveFloat = Field(default=7e-5, description="the guard's gain, m^4/s^2")
    max_force: PositiveFloat | None = Field(
        default=1000.0,
        description="cap on the repulsive acceleration a robot point gets, m/s^2 (keeps "
        "discrete steps finite); the commanded cap is this over the pair's mobility",
    )
    whole_robot: bool = False
    ee_radius: PositiveFloat | None = Field(
        default=None, description="radius of the end-effector sphere, m (default: last capsule's)"
    )
    leader_links: bool = False
    self_collision: bool = False
    backend: Literal["estimator", "exact"] = "estimator"
    estimator: dict[str, Any] = Field(default_factory=dict)
    # the law: the thesis's fields, or the control-barrier-function QP (escort.control.cbf_qp)
    method: Literal["field", "cbf_qp"] = "field"
    constraint: Literal["second_order", "velocity_damper"] = "second_order"
    safety_distance: _NonNegative = Field(
        default=0.02, description="d_safe of the barriers h = d - d_safe, m"
    )
    barrier_rates: Annotated[list[_Positive], Field(min_length=2, max_length=2)] = Field(
        default=[10.0, 10.0], description="a1, a2 of h'' + (a1 + a2) h' + a1 a2 h >= 0, 1/s"
    )
    damper_influence: PositiveFloat = Field(default=0.3, description="NEO's d_i, m")
    damper_stop: _NonNegative = Field(default=0.05, description="NEO's d_s, m")
    damper_gain: PositiveFloat = Field(default=1.0, description="NEO's xi, m/s")
    slack_weight: PositiveFloat = 1e3
    limit_slack_weight: PositiveFloat = 1e5
    qp_solver: Literal["daqp", "proxqp", "quadprog"] = "daqp"


# ---- the camera and its line of sight ----------------------------------------------------


class TargetSpec(Strict):
    """A point the camera must see: ``offset`` [m] in the axes of ``frame`` ("tool": the
    leader's tool frame; "world"; or a frame of the leader's model)."""

    frame: str = "tool"
    offset: Vec3 = [0.0, 0.0, 0.0]


class ClearViewSpec(Strict):
    """The line-of-sight avoidance term (escort.control.clear_view)."""

    enabled: bool = True
    eta: PositiveFloat = Field(default=0.005, description="sight field gain (5.1), m^4/s^2")
    rho0: PositiveFloat = Field(default=0.15, description="sight field influence distance, m")
    max_force: PositiveFloat = Field(
        default=100.0, description="cap on each sight pair's commanded push, m/s^2"
    )
    max_depth: PositiveFloat = Field(
        default=0.1, description="depth through an occluder at which the push fades out, m"
    )
    priority: bool = Field(
        default=True,
        description="project the push so that it never closes a pushing collision pair",
    )
    give_way: bool = Field(
        default=True,
        description="push aside, across a moving occluder's motion, rather than ahead of it",
    )
    aim: bool = Field(
        default=True,
        description="the orientation reference looks at the target from the camera's position",
    )
    max_angle_deg: float = Field(
        default=45.0,
        gt=0.0,
        le=180.0,
        description="viewing freedom: the term lets go beyond this angle from the nominal view",
    )


class CameraSpec(Strict):
    """The follower's camera: its mount in the tool frame, field of view, range, targets."""

    mount: PoseSpec = PoseSpec()
    horizontal_fov_deg: float = Field(default=60.0, gt=0.0, lt=180.0)
    vertical_fov_deg: float = Field(default=45.0, gt=0.0, lt=180.0)
    near: float = Field(default=0.05, ge=0.0)
    far: PositiveFloat = 3.0
    camera_margin: float = Field(default=0.02, ge=0.0)
    target_margin: float = Field(default=0.02, ge=0.0)
    targets: list[TargetSpec] = Field(default_factory=lambda: [TargetSpec()], min_length=1)
    clear_view: ClearViewSpec | None = None

    @model_validator(mode="after")
    def _range(self) -> CameraSpec:
        if self.near >= self.far:
            raise ValueError("near must be smaller than far")
        return self


# ---- the whole file ----------------------------------------------------------------------


class RunSpec(Strict):
    name: str | None = None
    description: str = ""
    duration: PositiveFloat
    dt: PositiveFloat = 0.001
    plant_substeps: PositiveInt = 1
    integrator: Literal["rk4", "semi_implicit_euler"] = "rk4"
    seed: int = 0
    allow_initial_contact: bool = Field(
        default=False,
        description="start even if the follower touches an obstacle, the leader or itself",
    )
    allow_initial_outside_limits: bool = Field(
        default=False, description="start even if a robot's joint is outside its limits"
    )


class OutputSpec(Strict):
    log_rate_hz: PositiveFloat | None = Field(
        default=None, description="samples per second in log.npz; default every control step"
    )
    report: bool = True


class ScenarioSpec(Strict):
    scenario: RunSpec
    leader: LeaderSpec | None = None
    reference: ReferenceTrajectorySpec | None = None
    follower: FollowerSpec
    objective: ObjectiveSpec | None = None
    obstacles: list[ObstacleSpec] = []
    avoidance: AvoidanceSpec | None = None
    camera: CameraSpec | None = None
    output: OutputSpec = OutputSpec()

    @model_validator(mode="after")
    def _reference_source(self) -> ScenarioSpec:
        if self.leader is not None and self.reference is not None:
            raise ValueError(
                "give either a [leader] (with an [objective]) or a [reference], not both"
            )
        if self.leader is None and self.reference is None:
            raise ValueError("missing section: [leader] (with [objective]) or [reference]")
        if self.leader is not None and self.objective is None:
            raise ValueError("missing section: [objective] (how the follower tracks the leader)")
        return self


def field_names() -> list[str]:
    """Every key the scenario format knows (for "did you mean" hints)."""
    names: set[str] = set()

    def walk(model: Any) -> None:
        for name, info in model.model_fields.items():
            names.add(name)
            for arg in _model_types(info.annotation):
                walk(arg)

    walk(ScenarioSpec)
    return sorted(names)


def _model_types(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models inside a field's annotation (unions, lists, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out: list[type[BaseModel]] = []
    for arg in getattr(annotation, "__args__", ()) or ():
        out.extend(_model_types(arg))
    return out
