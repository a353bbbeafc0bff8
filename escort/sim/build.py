"""From a validated scenario to the objects of a run: every scenario-to-object function.

:func:`build` returns the :class:`Parts` of a run (robots, plants, the leader and its
objective or the reference, the follower's law, the world it senses, the avoidance law and
the exact judge); :class:`~escort.sim.loop.Simulation` steps them. Every error a component
raises (a :class:`~escort.errors.ControlError`, :class:`~escort.errors.ShapeError`,
:class:`~escort.errors.ModelError`) becomes a :class:`~escort.errors.ScenarioError` naming
the scenario file, the field and its line.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers

from escort.control.avoidance import Avoidance
from escort.control.barriers import CollisionBarriers
from escort.control.cbf_qp import BarrierSettings, CbfQpController
from escort.control.clear_view import ClearView
from escort.control.follower import FollowerController, TaskSpaceController
from escort.control.inverse import DampedInverse
from escort.control.joint_space import JointSpaceController
from escort.control.leader import Leader
from escort.control.limits import JointEnvelope, JointLimits
from escort.control.objective import LookAt, Mirror, Objective, Offset
from escort.control.repulsion import (
    DistanceField,
    JointLimitField,
    RepulsiveField,
    TimeToCollisionField,
)
from escort.control.trajectory import (
    Circle,
    CsvTrajectory,
    Lissajous,
    Orientation,
    StaticReference,
    Trajectory,
    TrajectoryReference,
    WaypointTrajectory,
)
from escort.errors import ControlError, EscortError, ModelError
from escort.geometry import ExactDistance, Obstacle
from escort.geometry.tables import TableError, motion_from_table, shape_from_table
from escort.robots import ROBOTS
from escort.robots.model import Robot
from escort.sensing.bodies import FollowerBodies
from escort.sensing.judge import ClearanceJudge
from escort.sensing.sight import Camera, SightLines, Target
from escort.sensing.world import World
from escort.sim import schema
from escort.sim.plant import Plant
from escort.sim.scenario import Scenario

__all__ = [
    "AvoidanceParts",
    "CameraParts",
    "LeaderParts",
    "Parts",
    "build",
    "build_camera",
    "build_leader",
    "build_objective",
    "build_obstacles",
    "build_robot",
    "build_trajectory",
    "initial_configuration",
]


# ---- robots, the leader and the reference --------------------------------------------------


def build_robot(scenario: Scenario, role: str) -> Robot:
    """The ``[leader]`` or ``[follower]`` robot on its base."""
    spec = getattr(scenario.spec, role)
    try:
        robot = ROBOTS[spec.robot](base=spec.base.matrix())
    except EscortError as exc:
        raise scenario.fail([role, "robot"], str(exc)) from exc
    robot.ik_seed = scenario.spec.scenario.seed
    return robot


def build_trajectory(scenario: Scenario, spec: Any, where: list) -> Trajectory:
    """A trajectory from its table (``[leader.trajectory]`` or ``[reference]``)."""
    try:
        if isinstance(spec, schema.WaypointsSpec):
            return WaypointTrajectory(spec.times, spec.positions, spec.rpy_deg)
        if isinstance(spec, schema.CircleSpec):
            o = spec.orientation
            return Circle(
                spec.center,
                spec.radius,
                spec.period,
                spec.normal,
                spec.start_angle_deg,
                Orientation(o.rpy_deg, o.wobble_deg, o.wobble_hz),
                spec.ramp,
            )
        if isinstance(spec, schema.LissajousSpec):
            o = spec.orientation
            return Lissajous(
                spec.center,
                spec.amplitude,
                spec.frequency_hz,
                spec.phase_deg,
                Orientation(o.rpy_deg, o.wobble_deg, o.wobble_hz),
                spec.ramp,
            )
        if isinstance(spec, schema.CsvSpec):
            return CsvTrajectory((scenario.path.parent / spec.path).resolve())
    except ControlError as exc:
        raise scenario.fail(where, str(exc)) from exc
    raise scenario.fail(where, f"trajectory kind {spec.kind!r} cannot be built here")


def initial_configuration(
    scenario: Scenario, role: str, robot: Robot, tool_pose: np.ndarray | None
) -> np.ndarray:
    """Start angles from ``[role.initial]``: given angles, or IK of ``tool_pose`` on a branch."""
    spec = getattr(scenario.spec, role).initial
    where = [role, "initial"]
    if spec.q is not None or spec.q_deg is not None:
        q = np.asarray(spec.q if spec.q is not None else np.deg2rad(spec.q_deg), dtype=float)
        if q.shape != (robot.nq,):
            key = "q" if spec.q is not None else "q_deg"
            raise scenario.fail(
                [*where, key], f"needs {robot.nq} values for {robot.name}, got {len(q)}"
            )
    else:
        if tool_pose is None:
            raise scenario.fail([*where, "branch"], "no initial tool pose to solve for")
        try:
            robot.check_branch(spec.branch)  # an unknown label is not "no solution"
        except ModelError as exc:
            raise scenario.fail([*where, "branch"], str(exc)) from exc
        sols = [
            s
            for s in robot.ik_solutions(tool_pose, within_limits=True)
            if s.branch.matches(spec.branch)
        ]
        if not sols:
            raise scenario.fail(
                [*where, "branch"],
                f"no IK solution of the initial tool pose on branch {spec.branch!r} within limits "
                f"(position {np.round(tool_pose[:3, 3], 3).tolist()} m)",
            )
        q = sols[0].q
    if spec.offset_deg is not None:
        if len(spec.offset_deg) != robot.nq:
            raise scenario.fail([*where, "offset_deg"], f"needs {robot.nq} values")
        q = q + np.deg2rad(spec.offset_deg)
    return q


def build_leader(
    scenario: Scenario, spec: schema.LeaderSpec, robot: Robot, duration: float
) -> Leader:
    """The leader of ``[leader]``: its trajectory through IK and its joint PD (chapter 7)."""
    trajectory = build_trajectory(scenario, spec.trajectory, ["leader", "trajectory"])
    start = trajectory.sample(0.0) if trajectory.space == "task" else None
    if trajectory.space == "joint" and spec.initial.branch is not None:
        raise scenario.fail(["leader", "initial", "branch"], "a joint trajectory needs initial q")
    q0 = initial_configuration(scenario, "leader", robot, start)
    c = spec.controller
    try:
        return Leader(
            robot,
            trajectory,
            q0,
            duration=duration,
            dt=scenario.spec.scenario.dt,
            kp=c.kp,
            kd=c.kd,
            natural_frequency=c.natural_frequency,
            damping_ratio=c.damping_ratio,
            ik_rate_hz=spec.ik_rate_hz,
        )
    except ControlError as exc:
        raise scenario.fail(["leader", "trajectory"], str(exc)) from exc


def build_objective(
    scenario: Scenario, spec: schema.ObjectiveSpec | None, leader: Robot, follower: Robot
) -> Objective:
    """The synchronization ``[objective]``: where the follower's tool should be."""
    if spec is None:
        raise scenario.fail(["objective"], "missing (a scenario with a leader needs one)")
    if isinstance(spec, schema.MirrorSpec):
        return Mirror(leader.base.homogeneous, follower.base.homogeneous, spec.offset.matrix())
    if isinstance(spec, schema.OffsetSpec):
        return Offset(spec.offset.matrix())
    try:
        return LookAt(spec.standoff, np.asarray(spec.direction), spec.frame, np.asarray(spec.up))
    except ControlError as exc:
        raise scenario.fail(["objective"], str(exc)) from exc


def build_reference(scenario: Scenario) -> StaticReference | TrajectoryReference:
    """The follower's ``[reference]`` of a scenario without a leader."""
    spec = scenario.spec.reference
    if isinstance(spec, schema.StaticPoseSpec):
        return StaticReference(spec.pose.matrix())
    trajectory = build_trajectory(scenario, spec, ["reference"])
    if trajectory.space != "task":
        raise scenario.fail(["reference"], "a follower reference must be task-space")
    return TrajectoryReference(trajectory)


def build_plant(scenario: Scenario, role: str, robot: Robot) -> Plant:
    """The rigid-body plant of the ``role`` robot (integrator, friction, torque limits)."""
    robot_spec = getattr(scenario.spec, role)
    run = scenario.spec.scenario
    for key in ("friction", "torque_limits"):
        value = getattr(robot_spec, key)
        if isinstance(value, list) and len(value) != robot.nq:
            raise scenario.fail(
                [role, key],
                f"needs one value or {robot.nq} (one per joint of {robot.name}), got {len(value)}",
            )
    return Plant(
        robot,
        integrator=run.integrator,
        substeps=run.plant_substeps,
        friction=robot_spec.friction,
        torque_limits=np.inf if robot_spec.torque_limits is False else robot_spec.torque_limits,
    )


# ---- obstacles ---------------------------------------------------------------------------------


def build_obstacles(scenario: Scenario) -> list[Obstacle]:
    """Obstacles from the scenario's ``[[obstacles]]`` list (shape and motion tables read by
    :func:`~escort.geometry.shape_from_table` and :func:`~escort.geometry.motion_from_table`)."""
    out = []
    for i, spec in enumerate(scenario.spec.obstacles):
        name = spec.name or f"obstacle{i}"
        try:
            shape = shape_from_table(spec.shape, f"obstacles[{i}].shape")
        except TableError as exc:
            raise scenario.fail(["obstacles", i, "shape", *exc.path], exc.reason) from exc
        try:
            motion = motion_from_table(spec.motion, f"obstacles[{i}].motion")
        except TableError as exc:
            raise scenario.fail(["obstacles", i, "motion", *exc.path], exc.reason) from exc
        out.append(Obstacle(shape, motion, name=name))
    return out


def ignored_pairs(scenario: Scenario, follower: Robot) -> dict[int, list[int]]:
    """{obstacle index: follower capsules that may touch it} from the obstacles' ``ignore``."""
    names = list(follower.capsule_names)
    out = {}
    for j, spec in enumerate(scenario.spec.obstacles):
        for i, name in enumerate(spec.ignore):
            if name not in names:
                raise scenario.fail(
                    ["obstacles", j, "ignore", i],
                    f"unknown follower capsule {name!r} (capsules: {', '.join(names)})",
                )
        if spec.ignore:
            out[j] = [names.index(n) for n in spec.ignore]
    return out


def sensing_range(av: schema.AvoidanceSpec) -> float:
    """``[avoidance] sensing_range``, by default rho0; the velocity damper's default reaches
    at least its influence distance d_i (NEO's pairs all enter its QP)."""
    if av.sensing_range is not None:
        return av.sensing_range
    if av.method == "cbf_qp" and av.constraint == "velocity_damper":
        return max(av.rho0, av.damper_influence)
    return av.rho0


def build_world(
    scenario: Scenario,
    follower: Robot,
    q0: np.ndarray,
    obstacles: list[Obstacle],
    leader: Robot | None,
) -> tuple[World, ClearanceJudge]:
    """What the follower's controller senses (``[avoidance]``), and the exact judge."""
    av = scenario.spec.avoidance or schema.AvoidanceSpec()
    if av.leader_links and leader is None:
        raise scenario.fail(["avoidance", "leader_links"], "the scenario has no leader")
    ignore = ignored_pairs(scenario, follower)
    bodies = FollowerBodies(follower, av.whole_robot, av.ee_radius)
    try:
        world = World(
            bodies,
            obstacles,
            sensing_range=sensing_range(av),
            leader=leader if av.leader_links else None,
            self_collision=av.self_collision,
            backend=av.backend,
            estimator_options=av.estimator,
            ignore=ignore,
        )
        judge = ClearanceJudge(
            follower,
            q0,
            obstacles,
            leader,
            tool_radius=None if av.whole_robot else bodies.tool_radius,
            ignore=ignore,
        )
    except EscortError as exc:
        raise scenario.fail(["avoidance"], str(exc)) from exc
    return world, judge


# ---- the follower's law and its avoidance -------------------------------------------------------


def build_field(av: schema.AvoidanceSpec, dt: float) -> RepulsiveField:
    """The repulsive field of ``[avoidance] field``: distance (5.1) or time to collision (5.4),
    the latter discretized for the control step ``dt`` [s] and guarded (docs/control.md)."""
    if av.field == "distance":
        return DistanceField(av.eta, av.rho0, max_force=av.max_force)
    guard = DistanceField(av.guard_eta, av.guard_rho0) if av.ttc_guard else None
    return TimeToCollisionField(
        av.eta,
        av.t0,
        max_force=av.max_force,
        dt=dt,
        discretization=av.discretization,
        guard=guard,
        reach=av.rho0 if av.sensing_range is None else av.sensing_range,
    )


def build_inverse(scenario: Scenario, follower: Robot) -> DampedInverse:
    """The follower's singularity-robust inverse (``[follower.controller]`` damping keys; the
    joint-space law maps its avoidance with the default one), shared by its two laws."""
    c = scenario.spec.follower.controller
    rows = 2 if follower.planar else 6
    try:
        if isinstance(c, schema.TaskSpaceSpec):
            return DampedInverse(c.damping, c.singular_region, c.singular_damping, rows=rows)
        return DampedInverse(rows=rows)
    except ControlError as exc:
        raise scenario.fail(["follower", "controller"], str(exc)) from exc


def build_avoidance(
    scenario: Scenario, follower: Robot, av: schema.AvoidanceSpec, inverse: DampedInverse
) -> Avoidance:
    """The avoidance law of ``[avoidance]`` for the follower's law of ``[follower.controller]``,
    mapping through the follower law's ``inverse``."""
    c = scenario.spec.follower.controller
    task = isinstance(c, schema.TaskSpaceSpec)
    if isinstance(c, schema.TaskSpaceSpec):
        kdo, use_gamma, gamma_acceleration = c.kdo, c.gamma, c.gamma_acceleration
    else:  # the joint-space law (5.21): no gamma, no orientation loop
        kdo, use_gamma, gamma_acceleration = c.kd, False, False
    return Avoidance(
        build_field(av, scenario.spec.scenario.dt),
        whole_robot=av.whole_robot,
        kd=c.kd,
        kdo=kdo,
        dt=scenario.spec.scenario.dt,
        inverse=inverse,
        use_gamma=use_gamma,
        gamma_acceleration=gamma_acceleration,
        planar=follower.planar,
        orientation_loop=task,
    )


def build_barrier_qp(
    scenario: Scenario,
    follower: Robot,
    plant: Plant,
    world: World,
    leader: Robot | None,
    av: schema.AvoidanceSpec,
) -> CbfQpController:
    """The barrier QP of ``[avoidance] method = "cbf_qp"`` (escort.control.cbf_qp) around the
    task-space law of ``[follower.controller]``."""
    spec = scenario.spec.follower.controller
    if not isinstance(spec, schema.TaskSpaceSpec):
        raise scenario.fail(
            ["avoidance", "method"], "cbf_qp tracks the task-space law: needs kind = task_space"
        )
    # the task law unlimited: the QP holds the torque and joint limits itself
    unlimited = np.full(follower.nq, np.inf)
    task = build_controller(scenario, follower, [], unlimited, build_inverse(scenario, follower))
    assert isinstance(task, TaskSpaceController)
    if av.damper_influence <= av.damper_stop:
        raise scenario.fail(
            ["avoidance", "damper_stop"],
            f"must be below damper_influence ({av.damper_influence} m), got {av.damper_stop} m",
        )
    if av.qp_solver not in qpsolvers.available_solvers:
        raise scenario.fail(
            ["avoidance", "qp_solver"],
            f"{av.qp_solver!r} is not installed (installed: "
            f"{', '.join(qpsolvers.available_solvers)})",
        )
    try:
        settings = BarrierSettings(
            constraint=av.constraint,
            rates=(av.barrier_rates[0], av.barrier_rates[1]),
            damper_influence=av.damper_influence,
            damper_stop=av.damper_stop,
            damper_gain=av.damper_gain,
            slack_weight=av.slack_weight,
            limit_slack_weight=av.limit_slack_weight,
            solver=av.qp_solver,
        )
    except ControlError as exc:
        raise scenario.fail(["avoidance", "method"], str(exc)) from exc
    barriers = CollisionBarriers(
        follower,
        world.bodies.radii,
        whole_robot=world.bodies.whole_robot,
        obstacles=world.environment,
        n_columns=world.n_columns,
        leader=leader if world.Kl else None,
        safety_distance=av.safety_distance,
    )
    return CbfQpController(
        task,
        follower,
        torque_limits=plant.torque_limits,
        dt=scenario.spec.scenario.dt,
        barriers=barriers,
        settings=settings,
    )


def reference_projection(
    obstacles: list[Obstacle], margin: float
) -> Callable[[np.ndarray, float], np.ndarray] | None:
    """x_d, t -> x_d moved out of every obstacle to ``margin`` [m] along its normal (5.23)."""
    if not obstacles:
        return None
    exact = ExactDistance(obstacles)

    def project(x: np.ndarray, t: float) -> np.ndarray:
        for _ in range(3):  # a few passes settle corners of several obstacles
            result = exact.distances(t, np.stack([x, x])[None], 0.0)
            d, n = result.distance[0], result.normal[0]
            push = np.maximum(margin - d, 0.0)
            if not push.any():
                break
            x = x + (push[:, None] * n).sum(axis=0)
        return x

    return project


def build_limits(scenario: Scenario, follower: Robot) -> JointLimits | None:
    """The follower law's joint limits of ``[follower.controller]``: the velocity envelope
    and the optional (6.97) field (:mod:`escort.control.limits`), the field capped as the
    obstacles' fields are."""
    spec = scenario.spec.follower.controller
    envelope = None
    if spec.joint_limits or spec.speed_limits:
        envelope = JointEnvelope(
            follower.lower,
            follower.upper,
            follower.velocity_limit,
            positions=spec.joint_limits,
            speeds=spec.speed_limits,
            braking_time=spec.braking_time,
        )
    field = None
    if spec.joint_limit_field:
        av = scenario.spec.avoidance
        field = JointLimitField(
            follower.lower,
            follower.upper,
            spec.joint_limit_eta,
            np.deg2rad(spec.joint_limit_rho0_deg),
            max_force=schema.AvoidanceSpec().max_force if av is None else av.max_force,
        )
    if envelope is None and field is None:
        return None
    return JointLimits(envelope, field)


def build_controller(
    scenario: Scenario,
    follower: Robot,
    obstacles: list[Obstacle],
    torque_limits: np.ndarray,
    inverse: DampedInverse,
) -> FollowerController:
    """The follower's law of ``[follower.controller]`` for the plant's ``torque_limits``,
    with the damped ``inverse`` of :func:`build_inverse`."""
    spec = scenario.spec.follower.controller
    try:
        if isinstance(spec, schema.TaskSpaceSpec):
            return TaskSpaceController(
                spec.kp,
                spec.kd,
                spec.kpo,
                spec.kdo,
                inverse=inverse,
                posture_kp=spec.posture_kp,
                posture_kd=spec.posture_kd,
                limits=build_limits(scenario, follower),
                planar=follower.planar,
                torque_limits=torque_limits,
                contact_fit=spec.contact_fit,
            )
        project = None
        if spec.projected_reference:
            project = reference_projection(obstacles, spec.projection_margin)
        return JointSpaceController(
            follower,
            spec.kp,
            spec.kd,
            project=project,
            limits=build_limits(scenario, follower),
            torque_limits=torque_limits,
        )
    except ControlError as exc:
        raise scenario.fail(["follower", "controller"], str(exc)) from exc


# ---- the camera --------------------------------------------------------------------------------


@dataclass
class CameraParts:
    """The follower's camera (``[camera]``): its ``spec``, the :class:`Camera`, the exact
    ``lines`` of sight and the line-of-sight term ``law`` (None: measured only), with
    ``aim`` (the orientation reference looks at the first target)."""

    spec: schema.CameraSpec
    camera: Camera
    lines: SightLines
    law: ClearView | None = None
    aim: bool = False


def build_camera(
    scenario: Scenario,
    follower: Robot,
    leader: Robot | None,
    obstacles: list[Obstacle],
    avoidance: Avoidance | None,
    inverse: DampedInverse | None = None,
) -> CameraParts:
    """The ``[camera]`` of the follower, its lines of sight and the line-of-sight term
    (mapping through the follower law's ``inverse``)."""
    spec = scenario.spec.camera
    assert spec is not None
    try:
        camera = Camera(
            spec.mount.matrix(),
            horizontal_fov=np.deg2rad(spec.horizontal_fov_deg),
            vertical_fov=np.deg2rad(spec.vertical_fov_deg),
            near=spec.near,
            far=spec.far,
            camera_margin=spec.camera_margin,
            target_margin=spec.target_margin,
        )
        targets = [Target(t.frame, (t.offset[0], t.offset[1], t.offset[2])) for t in spec.targets]
        lines = SightLines(camera, targets, follower, leader, obstacles)
    except EscortError as exc:
        raise scenario.fail(["camera"], str(exc)) from exc
    cv = spec.clear_view
    if cv is None or not cv.enabled:
        return CameraParts(spec, camera, lines)
    if avoidance is None:
        raise scenario.fail(
            ["camera", "clear_view"],
            "the line-of-sight term needs collision avoidance ([avoidance] or [[obstacles]]): "
            "no collision comes before a clear view",
        )
    controller = scenario.spec.follower.controller
    if not isinstance(controller, schema.TaskSpaceSpec):
        raise scenario.fail(
            ["camera", "clear_view"], "the line-of-sight term needs the task-space follower law"
        )
    objective = scenario.spec.objective
    if cv.aim:
        if not isinstance(objective, schema.LookAtSpec):
            raise scenario.fail(["camera", "clear_view", "aim"], "aim needs a look_at [objective]")
        if spec.targets[0].frame not in ("tool", "world"):
            raise scenario.fail(
                ["camera", "targets", 0, "frame"],
                "aim looks at the first target, which must be on the leader's tool or in the world",
            )
    limits = build_limits(scenario, follower)
    try:
        law = ClearView(
            DistanceField(cv.eta, cv.rho0, max_force=cv.max_force),
            camera_offset=camera.mount[:3, 3],
            camera_rotation=camera.mount[:3, :3],
            inverse=inverse,
            priority=cv.priority,
            joint_limits=None if limits is None else limits.field,
            up=np.asarray(objective.up) if isinstance(objective, schema.LookAtSpec) else None,
            max_depth=cv.max_depth,
            give_way=cv.give_way,
            max_angle=np.deg2rad(cv.max_angle_deg),
        )
    except ControlError as exc:
        raise scenario.fail(["camera", "clear_view"], str(exc)) from exc
    return CameraParts(spec, camera, lines, law, aim=cv.aim)


# ---- everything ------------------------------------------------------------------------------


@dataclass
class LeaderParts:
    """The leader of a run: its ``robot``, its ``law`` (trajectory through IK and joint PD),
    its ``plant`` and the ``objective`` mapping its tool to the follower's reference."""

    robot: Robot
    law: Leader
    plant: Plant
    objective: Objective


@dataclass
class AvoidanceParts:
    """Obstacle avoidance in a run: the ``[avoidance]`` ``spec``, the ``world`` the
    follower's controller senses, the avoidance ``law`` (the fields; None with
    ``method = "cbf_qp"``), the exact ``judge``, and the barrier QP ``filter`` that is the
    avoidance and the follower law in one (``method = "cbf_qp"``; None with the fields)."""

    spec: schema.AvoidanceSpec
    world: World
    law: Avoidance | None
    judge: ClearanceJudge
    filter: CbfQpController | None = None


@dataclass
class Parts:
    """The objects of one run, built from its scenario (:func:`build`).

    ``leader`` (with a leader) or ``reference`` (the follower's reference trajectory,
    without one); ``avoidance`` with obstacles or ``[avoidance]``; ``camera`` with
    ``[camera]``.
    """

    scenario: Scenario
    dt: float
    n_steps: int
    follower: Robot
    follower_plant: Plant
    q0_follower: np.ndarray
    controller: FollowerController
    leader: LeaderParts | None = None
    reference: StaticReference | TrajectoryReference | None = None
    avoidance: AvoidanceParts | None = None
    camera: CameraParts | None = None


#: Most control steps of one run: 2.8 h at 1 kHz. The leader's plan is sampled at every step
#: and the log kept in memory, so a longer run would fail on memory after a long wait.
MAX_STEPS = 10_000_000


def build(scenario: Scenario) -> Parts:
    """Every object of a run of ``scenario``."""
    spec = scenario.spec
    dt, duration = spec.scenario.dt, spec.scenario.duration
    if not duration / dt <= MAX_STEPS:
        raise scenario.fail(
            ["scenario", "duration"],
            f"{duration:g} s at dt = {dt:g} s is more than {MAX_STEPS:,} control steps "
            "(the leader's plan and the log are held in memory); split the run",
        )
    n_steps = round(duration / dt)
    if dt > duration:
        raise scenario.fail(["scenario", "dt"], f"the control step ({dt} s) is longer than the run")
    follower = build_robot(scenario, "follower")
    leader = reference = None
    if spec.leader is not None:
        robot = build_robot(scenario, "leader")
        leader = LeaderParts(
            robot,
            build_leader(scenario, spec.leader, robot, duration),
            build_plant(scenario, "leader", robot),
            build_objective(scenario, spec.objective, robot, follower),
        )
        first_pose = leader.objective.pose(robot.fk(leader.law.q0))
    else:
        reference = build_reference(scenario)
        first_pose = reference.at(0.0).T
    q0 = initial_configuration(scenario, "follower", follower, first_pose)
    obstacles: list[Obstacle] = []
    avoidance = None
    inverse = build_inverse(scenario, follower)
    plant = build_plant(scenario, "follower", follower)
    controller = None
    if spec.obstacles or spec.avoidance is not None:
        av = spec.avoidance or schema.AvoidanceSpec()
        obstacles = build_obstacles(scenario)
        leader_robot = None if leader is None else leader.robot
        world, judge = build_world(scenario, follower, q0, obstacles, leader_robot)
        if av.method == "cbf_qp":
            qp = build_barrier_qp(scenario, follower, plant, world, leader_robot, av)
            avoidance = AvoidanceParts(av, world, None, judge, filter=qp)
            controller = qp
        else:
            law = build_avoidance(scenario, follower, av, inverse)
            avoidance = AvoidanceParts(av, world, law, judge)
    camera = None
    if spec.camera is not None:
        cv = spec.camera.clear_view
        if cv is not None and cv.enabled and avoidance is not None and avoidance.law is None:
            raise scenario.fail(
                ["camera", "clear_view"],
                'the line-of-sight term adds to the field law; with method = "cbf_qp" the QP is '
                "the whole law (measure the view with clear_view off)",
            )
        camera = build_camera(
            scenario,
            follower,
            None if leader is None else leader.robot,
            obstacles,
            None if avoidance is None else avoidance.law,
            inverse,
        )
    return Parts(
        scenario=scenario,
        dt=dt,
        n_steps=n_steps,
        follower=follower,
        follower_plant=plant,
        q0_follower=q0,
        controller=controller
        or build_controller(scenario, follower, obstacles, plant.torque_limits, inverse),
        leader=leader,
        reference=reference,
        avoidance=avoidance,
        camera=camera,
    )
