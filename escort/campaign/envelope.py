"""The envelopes of the scene families: what a generated scene may contain (docs/campaign.md).

An :class:`Envelope` is the set of scenes a family draws from: robots, distances, the
leader's motions and the objectives, the obstacles (how many, which shapes and motions, how
fast, how many aimed at what) and the physical conditions the generator enforces so that a
collision or a divergence inside the envelope is the controller's failure, not physics.
:data:`FAMILIES` holds the two shipped ones, ``feasible`` and ``stress``; a campaign file
(escort.campaign.spec) may override any field.
"""

from __future__ import annotations

from typing import Annotated, Literal, get_args

from pydantic import BaseModel, ConfigDict, Field, model_validator

__all__ = [
    "FAMILIES",
    "MOTION_KINDS",
    "SHAPE_KINDS",
    "TARGETS",
    "Envelope",
]

RobotName = Literal["kr16", "ur5", "panda"]
TrajectoryKind = Literal["waypoints", "circle", "lissajous", "csv"]
ObjectiveKind = Literal["mirror", "offset", "look_at"]
FieldKind = Literal["distance", "ttc"]
ShapeKind = Literal[
    "sphere",
    "box",
    "ellipsoid",
    "cylinder",
    "capsule",
    "union",
    "intersection",
    "superellipsoid",
    "wall",
    "floor",
    "ceiling",
]
MotionKind = Literal[
    "static", "linear", "circular", "oscillating", "waypoints", "rotating", "swing"
]
Target = Literal["segment", "reference", "link"]
Method = Literal["field", "cbf_qp", "velocity_damper"]

SHAPE_KINDS: tuple[ShapeKind, ...] = get_args(ShapeKind)
MOTION_KINDS: tuple[MotionKind, ...] = get_args(MotionKind)
TARGETS: tuple[Target, ...] = get_args(Target)

#: [low, high] (a TOML array of two numbers).
Range = Annotated[list[float], Field(min_length=2, max_length=2)]
IntRange = Annotated[list[int], Field(min_length=2, max_length=2)]


class Envelope(BaseModel):
    """The parameters of a scene family (units in the names: m, m/s, m/s^2, s)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)

    followers: list[RobotName] = Field(default=["kr16", "ur5", "panda"], min_length=1)
    leaders: list[RobotName] = Field(default=["kr16", "ur5", "panda"], min_length=1)
    base_distance_m: Range = [1.2, 1.8]
    trajectories: list[TrajectoryKind] = Field(
        default=["waypoints", "circle", "lissajous", "csv"], min_length=1
    )
    leader_speed_mps: float = Field(default=0.6, gt=0, description="peak tool speed of the plan")
    objectives: list[ObjectiveKind] = Field(default=["mirror", "offset", "look_at"], min_length=1)
    fields: list[FieldKind] = Field(default=["distance", "ttc"], min_length=1)
    obstacles: IntRange = [0, 10]
    shapes: list[ShapeKind] = Field(default=list(SHAPE_KINDS), min_length=1)
    motions: list[MotionKind] = Field(default=list(MOTION_KINDS), min_length=1)
    obstacle_radius_m: Range = [0.04, 0.2]
    max_speed_mps: float = Field(default=1.5, gt=0)
    aimed_fraction: float = Field(default=0.5, ge=0, le=1)
    targets: list[Target] = Field(default=list(TARGETS), min_length=1)
    keepout_m: float = Field(
        default=0.1,
        ge=0,
        description="obstacles and the leader never come this close to the "
        "follower's capsules that cannot move (its base column)",
    )
    braking: bool = Field(
        default=True,
        description="each moving obstacle's speed v satisfies v^2 / (2 a) + braking_margin_m "
        "<= the sensing range, a the follower tool's escape acceleration at the start, and "
        "starts at least that far from the follower",
    )
    braking_margin_m: float = Field(default=0.05, ge=0)
    min_escape_acceleration: float = Field(
        default=5.0,
        ge=0,
        description="least escape acceleration of the follower's tool at the "
        "start [m/s^2] (physics.escape_acceleration)",
    )
    static_clearance_m: float | None = Field(
        default=0.1,
        description="static obstacles keep this far from the follower's planned reference "
        "(None: references may lie inside obstacles)",
    )
    reference_inside: float = Field(
        default=0.0, ge=0, le=1, description="chance of an obstacle placed on the reference path"
    )
    trap: float = Field(default=0.0, ge=0, le=1, description="chance of a U-shaped trap")
    passage: float = Field(default=0.0, ge=0, le=1, description="chance of a narrow passage")
    torque_limits: bool = True
    method: Method = Field(
        default="field",
        description="the avoidance law of every scene: the thesis's fields, the barrier QP "
        "(cbf_qp) or its velocity-damper variant; the law draws nothing, so the same seed "
        "gives the same scenes for each law, to compare scene by scene",
    )
    camera: bool = Field(
        default=True,
        description="the follower carries a camera ([camera], its defaults) in the look_at "
        "and offset scenes, whose tool looks at the leader's tool: its line of sight is "
        "measured (docs/clear-view.md)",
    )
    clear_view: bool = Field(
        default=False,
        description="that camera's line-of-sight term on ([camera.clear_view]); needs "
        "camera and method = field",
    )

    @model_validator(mode="after")
    def _ranges(self) -> Envelope:
        for name in ("base_distance_m", "obstacle_radius_m", "obstacles"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name}: needs 0 <= low <= high, got [{lo}, {hi}]")
        if self.clear_view and not self.camera:
            raise ValueError("clear_view: needs camera = true")
        if self.clear_view and self.method != "field":
            raise ValueError("clear_view: the line-of-sight term runs with method = 'field' only")
        return self


FAMILIES: dict[str, Envelope] = {
    "feasible": Envelope(),
    "stress": Envelope(
        obstacles=[5, 20],
        max_speed_mps=4.0,
        braking=False,
        static_clearance_m=None,
        reference_inside=0.4,
        trap=0.3,
        passage=0.3,
        aimed_fraction=0.7,
    ),
}
