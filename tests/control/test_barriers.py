"""Collision barriers (escort.control.barriers) against pinocchio and finite differences.

The barrier's second derivative is modelled as h'' = A ddq + b: the material points'
relative normal acceleration n^T (a_c - a_o) plus the witnesses' sliding (the normal's rate
and the Coriolis acceleration of a witness sliding along a turning axis), exact where the
other body is a sphere, a capsule, a leader capsule or a follower capsule. Along simulated
trajectories of the flagship scene (balls, walls, the leader's links, self pairs) and at
random fast states of a Panda next to turning spheres and capsules, the finite-difference
h'' equals the model; at a turning face, the part the model leaves out is its closed form.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from finite_difference import derivative

from escort.control.barriers import (
    KIND_LEADER,
    KIND_OBSTACLE,
    KIND_SELF,
    CollisionBarriers,
    body_motion,
    point_accelerations,
)
from escort.geometry import Obstacle
from escort.geometry.tables import motion_from_table, shape_from_table
from escort.robots import kr16, panda, planar_elbow
from escort.sensing.bodies import FollowerBodies
from escort.sensing.coal_pairs import SELF_KEY, SELF_OTHER_SIDE
from escort.sensing.world import World
from escort.sim.loop import Simulation
from escort.sim.scenario import SCENARIO_ROOT, load_scenario

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
FLAGSHIP = SCENARIO_ROOT / "thesis" / "7.5-moving-spheres-elbow-up.toml"


@pytest.mark.parametrize("make", [kr16, panda])
def test_point_accelerations_are_pinocchios_classical_frame_accelerations(rng, make):
    """A point fixed on each capsule's body: the classical acceleration from the bodies'
    spatial accelerations equals getFrameClassicalAcceleration of a frame placed there."""
    robot = make()
    model = robot.model.copy()
    q = rng.uniform(np.maximum(robot.lower, -2), np.minimum(robot.upper, 2))
    dq, ddq = rng.uniform(-1.5, 1.5, robot.nq), rng.uniform(-3, 3, robot.nq)
    local = rng.uniform(-0.2, 0.2, (robot.n_capsules, 3))
    frames = []
    for k, joint in enumerate(robot.capsule_joints.tolist()):
        frame = pin.Frame(f"probe{k}", joint, pin.SE3(np.eye(3), local[k]), pin.FrameType.OP_FRAME)
        frames.append(model.addFrame(frame))
    data = model.createData()
    pin.forwardKinematics(model, data, q, dq, ddq)
    expected, points = [], []
    for f in frames:
        points.append(pin.updateFramePlacement(model, data, f).translation.copy())
        expected.append(pin.getFrameClassicalAcceleration(model, data, f, LWA).linear)
    _, V, A = body_motion(robot, robot.model.createData(), q, dq, ddq)
    got = point_accelerations(V, A, np.arange(robot.n_capsules), np.array(points))
    np.testing.assert_allclose(got, np.array(expected), atol=1e-10)


def test_bias_acceleration_is_the_derivative_of_the_point_velocity(rng):
    """Jdot_c dq (ddq = 0) by finite differences of J_c(q) dq along q + s dq."""
    robot = kr16()
    q, dq = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
    k = 3
    local = np.array([0.05, -0.02, 0.1])

    def point(s):
        pin.forwardKinematics(robot.model, robot.data, q + s * dq)
        return robot.data.oMi[int(robot.capsule_joints[k])].act(local)

    def velocity(s):
        return robot.point_jacobian(q + s * dq, k, point(s)) @ dq

    _, V, A = body_motion(robot, robot.model.createData(), q, dq)
    got = point_accelerations(V, A, np.array([k]), point(0.0)[None])[0]
    np.testing.assert_allclose(got, derivative(velocity, 0.0, h=1e-5), atol=1e-8)


# ---- along simulated trajectories --------------------------------------------------------

EPS = 1e-4  # [s] the finite-difference step of the local motion


def flagship(duration: float) -> Simulation:
    """The flagship with coal for every pair (stateless, so it can be re-evaluated at
    perturbed states) and a sensing range that reaches the walls and the leader's links."""
    text = FLAGSHIP.read_text().replace(
        "whole_robot = true", 'whole_robot = true\nbackend = "exact"\nsensing_range = 0.7'
    )
    return Simulation(load_scenario(FLAGSHIP, text=text).with_overrides(duration=duration))


def barriers_of(sim: Simulation, witness_sliding: bool = True) -> CollisionBarriers:
    w = sim.world
    return CollisionBarriers(
        sim.follower,
        w.bodies.radii,
        whole_robot=True,
        obstacles=w.environment,
        n_columns=w.n_columns,
        leader=sim.leader.robot,
        witness_sliding=witness_sliding,
    )


class LocalMotion:
    """Both robots on q + s dq + s^2/2 ddq (their accelerations this step), the obstacles at
    t + s: what the finite differences differentiate."""

    def __init__(self, sim, step, ddq):
        self.sim, self.t = sim, step.t
        self.f = (sim.q_f, sim.dq_f, ddq)
        self.l = (sim.q_l, sim.dq_l, step.leader.ddq)

    def contacts(self, s):
        def at(robot, q, dq, a, dynamics=True):
            return robot.kinematics(q + s * dq + 0.5 * s * s * a, dq + s * a, dynamics=dynamics)

        kin = at(self.sim.follower, *self.f)
        kin_l = at(self.sim.leader.robot, *self.l, dynamics=False)
        return self.sim.world.sense(self.t + s, kin, kin_l).contacts


def material_points(sim, t, kin, kin_l, contacts, j):
    """(c1, v1, omega1, c2, v2, omega2) of contact j at time t: the follower's axis point and
    the other body's point whose material acceleration the model uses (an obstacle's
    witness, a leader capsule's axis point, the other follower capsule's axis point), their
    material velocities [m/s] and the two bodies' angular velocities [rad/s]."""
    w = sim.world
    n, p, d = contacts.normal[j], contacts.point[j], contacts.distance[j]
    radii = w.bodies.radii
    cap = int(contacts.capsule[j])
    c1 = p + radii[cap] * n
    v1 = kin.point_jacobians(np.array([cap]), c1[None])[0] @ kin.dq
    w1 = ((kin.joint_jacobians * kin.dq) @ sim.follower.capsule_support.T)[3:, cap]
    key = int(contacts.key[j])
    if key >= SELF_KEY:
        b = int(np.flatnonzero(contacts.key == key + SELF_OTHER_SIDE)[0])
        cb = int(contacts.capsule[b])
        c2 = contacts.point[b] + radii[cb] * contacts.normal[b]
        v2 = kin.point_jacobians(np.array([cb]), c2[None])[0] @ kin.dq
        w2 = ((kin.joint_jacobians * kin.dq) @ sim.follower.capsule_support.T)[3:, cb]
        return c1, v1, w1, c2, v2, w2
    column = key % (w.n_columns + 1)
    if column < w.n_obstacles:
        c2 = p - d * n
        state = w.environment[column].state(t)
        return c1, v1, w1, c2, state.point_velocity(c2), state.omega
    lk = column - w.n_obstacles
    leader = sim.leader.robot
    c2 = p - d * n - leader.capsule_radii[lk] * n
    v2 = kin_l.point_jacobians(np.array([lk]), c2[None])[0] @ kin_l.dq
    w2 = ((kin_l.joint_jacobians * kin_l.dq) @ leader.capsule_support.T)[3:, lk]
    return c1, v1, w1, c2, v2, w2


def positions(sim, contacts, j):
    """The two points of :func:`material_points` from a contact's data alone."""
    w = sim.world
    n, p, d = contacts.normal[j], contacts.point[j], contacts.distance[j]
    c1 = p + w.bodies.radii[int(contacts.capsule[j])] * n
    key = int(contacts.key[j])
    if key >= SELF_KEY:
        b = int(np.flatnonzero(contacts.key == key + SELF_OTHER_SIDE)[0])
        return c1, contacts.point[b] + w.bodies.radii[int(contacts.capsule[b])] * contacts.normal[b]
    column = key % (w.n_columns + 1)
    if column < w.n_obstacles:
        return c1, p - d * n
    return c1, p - d * n - sim.leader.robot.capsule_radii[column - w.n_obstacles] * n


def test_barrier_derivatives_along_a_simulated_trajectory():
    """At states of a simulated flagship run, for every barrier (balls, walls, leader links,
    self pairs): h' is the derivative of h, and h'' is the model A ddq + b, witness sliding
    included (module docstring), by central differences of the exact distances along the
    local motion. The sliding part, measured on its own from finite differences of the
    normals and witnesses, is large enough here for the comparison to see it."""
    sim = flagship(duration=3.0)
    barriers = barriers_of(sim)
    material_only = barriers_of(sim, witness_sliding=False)
    seen = {KIND_OBSTACLE: 0, KIND_LEADER: 0, KIND_SELF: 0}
    walls = 0
    largest = 0.0
    worst = {"h_dot": 0.0, "h_ddot": 0.0, "sliding": 0.0, "wall": 0.0}
    for k in range(sim.n_steps):
        step = sim.step(k)
        contacts = step.sensed.contacts
        if k % 61 == 0 and len(contacts.distance):
            ddq = sim.follower_plant.acceleration(sim.q_f, sim.dq_f, step.tau)
            rows = barriers.rows(step.t, step.kin, contacts, step.leader)
            model = rows.A @ ddq + rows.b
            plain = material_only.rows(step.t, step.kin, contacts, step.leader)
            material = plain.A @ ddq + plain.b
            motion = LocalMotion(sim, step, ddq)
            around = [motion.contacts(s) for s in (-EPS, 0.0, EPS)]
            kin = step.kin
            for j in range(len(contacts.key)):
                key = int(contacts.key[j])
                if key >= SELF_KEY + SELF_OTHER_SIDE:
                    continue  # the b side of a self pair: the same barrier as its a side
                at = [np.flatnonzero(c.key == key) for c in around]
                if any(len(i) != 1 for i in at):
                    continue  # the pair left the range within EPS
                i = rows.of_contact[j]
                d = np.array([c.distance[a[0]] for c, a in zip(around, at, strict=True)])
                h_dot_fd = (d[2] - d[0]) / (2 * EPS)
                h_ddot_fd = (d[2] - 2 * d[1] + d[0]) / EPS**2
                n_dot = (around[2].normal[at[2][0]] - around[0].normal[at[0][0]]) / (2 * EPS)
                ends = [positions(sim, c, a[0]) for c, a in zip(around, at, strict=True)]
                c1_dot = (ends[2][0] - ends[0][0]) / (2 * EPS)
                c2_dot = (ends[2][1] - ends[0][1]) / (2 * EPS)
                _, v1, w1, _, v2, w2 = material_points(
                    sim, step.t, kin, step.leader.kin, contacts, j
                )
                n = contacts.normal[j]
                neglected = (
                    n_dot @ (v1 - v2)
                    + n @ np.cross(w1, c1_dot - v1)
                    - n @ np.cross(w2, c2_dot - v2)
                )
                worst["h_dot"] = max(worst["h_dot"], abs(rows.h_dot[i] - h_dot_fd))
                worst["h_ddot"] = max(worst["h_ddot"], abs(h_ddot_fd - model[i]))
                worst["sliding"] = max(worst["sliding"], abs(h_ddot_fd - material[i] - neglected))
                seen[int(rows.kind[i])] += 1
                largest = max(largest, abs(neglected))
                column = key % (sim.world.n_columns + 1)
                if key < SELF_KEY and column >= 2 and column < sim.world.n_obstacles:
                    walls += 1  # a static half-space: nothing is neglected
                    worst["wall"] = max(worst["wall"], abs(h_ddot_fd - model[i]))
        sim.advance(step)
    assert all(count > 10 for count in seen.values()), seen
    assert walls > 10
    # central differences with EPS = 1e-4 s: truncation O(EPS^2), rounding ~1e-16 / EPS^2
    assert worst["h_dot"] < 1e-7, worst
    assert worst["h_ddot"] < 1e-5, worst
    assert worst["sliding"] < 1e-5, worst  # the two measurements of the sliding agree
    assert worst["wall"] < 1e-6, worst
    # what the sliding adds here, against which the 1e-5 above is measured
    assert largest > 1e-2, largest


def test_the_neglected_part_against_a_rotating_face_is_its_closed_form(rng):
    """The tool sphere near a face of a box turning at omega: the model's error is exactly
    2 n'^T v_rel - (d + r) |n'|^2 with n' = omega x n (docs/control.md), the part the model
    leaves out; finite differences of coal's distance along the local motion measure it."""
    robot = planar_elbow()
    box = Obstacle(
        shape_from_table({"kind": "box", "half_extents": [0.2, 0.15, 0.3]}),
        motion_from_table(
            {"kind": "linear", "position": [1.5, 1.25, 0.0], "angular_velocity": [0, 0, 0.6]}
        ),
    )
    world = World(
        FollowerBodies(robot, whole_robot=False, tool_radius=0.05),
        [box],
        sensing_range=0.5,
        backend="exact",
    )
    barriers = CollisionBarriers(
        robot, world.bodies.radii, whole_robot=False, obstacles=[box], n_columns=1
    )
    checked = 0
    for _ in range(10):
        q = np.deg2rad([60.0, -60.0]) + rng.uniform(-0.05, 0.05, 2)  # 0.2 m under the face
        dq, ddq = rng.uniform(-0.5, 0.5, 2), rng.uniform(-2.0, 2.0, 2)
        t = rng.uniform(0.0, 0.2)  # the face turns by up to 0.12 rad: its witness stays inside
        kin = robot.kinematics(q, dq)
        contacts = world.sense(t, kin, None).contacts
        if len(contacts.distance) != 1:
            continue
        rows = barriers.rows(t, kin, contacts)

        def distance(s, q=q, dq=dq, ddq=ddq, t=t):
            moved = robot.kinematics(q + s * dq + 0.5 * s * s * ddq, dq + s * ddq)
            return world.sense(t + s, moved, None).contacts.distance[0]

        d = [distance(s) for s in (-EPS, 0.0, EPS)]
        h_ddot = (d[2] - 2 * d[1] + d[0]) / EPS**2
        n, r = contacts.normal[0], world.bodies.radii[0]
        state = box.state(t)
        witness = contacts.point[0] - contacts.distance[0] * n
        v_rel = kin.v[:3] - state.point_velocity(witness)
        n_dot = np.cross(state.omega, n)
        left_out = 2 * n_dot @ v_rel - (contacts.distance[0] + r) * n_dot @ n_dot
        assert h_ddot - (rows.A @ ddq + rows.b)[0] == pytest.approx(left_out, abs=1e-5)
        assert contacts.distance[0] > 0.05
        checked += 1
    assert checked >= 5


def test_a_turning_capsule_at_spheres_and_capsules_is_modelled_exactly(rng):
    """A Panda at up to 3 rad/s per joint (its wrist capsules turn fast, their witnesses slide
    along them) next to a static sphere, a spinning and moving sphere and a turning capsule
    obstacle: h'' = A ddq + b by central differences of coal's distances along the local
    motion, for every barrier (self pairs too). The sliding terms, of either sign, are what
    the material points' model alone misses: here by more than 0.1 m/s^2 downwards at some
    pairs, the direction in which a barrier would let the follower in."""
    robot = panda()
    lo, hi = np.maximum(robot.lower, -2.5), np.minimum(robot.upper, 2.5)
    checked, kinks, below = 0, 0, 0.0
    for _ in range(40):
        q = rng.uniform(lo, hi)
        dq, ddq = rng.uniform(-3, 3, robot.nq), rng.uniform(-5, 5, robot.nq)
        caps = robot.capsules(q)
        near = [int(k) for k in rng.choice(robot.n_capsules, 3, replace=False)]
        radii = robot.capsule_radii

        def beside(k, clearance, caps=caps, radii=radii):
            """A point at ``clearance`` [m] from the middle of capsule k's axis, across it."""
            mid, axis = caps[k].mean(axis=0), caps[k][1] - caps[k][0]
            side = np.cross(axis, rng.normal(size=3))
            return mid + (radii[k] + clearance) * side / np.linalg.norm(side)

        def linear(position, spin):
            velocity = rng.uniform(-0.5, 0.5, 3).tolist()
            table = {"kind": "linear", "position": list(position), "velocity": velocity}
            return motion_from_table({**table, "angular_velocity": list(spin)})

        obstacles = [
            Obstacle(
                shape_from_table({"kind": "sphere", "radius": 0.05}),
                motion_from_table({"position": beside(near[0], 0.12).tolist()}),
            ),
            Obstacle(
                shape_from_table({"kind": "sphere", "radius": 0.04, "center": [0.01, 0, 0]}),
                linear(beside(near[1], 0.1), rng.uniform(-4, 4, 3)),
            ),
            Obstacle(
                shape_from_table(
                    {"kind": "capsule", "p0": [0, 0, -0.15], "p1": [0, 0, 0.15], "radius": 0.03}
                ),
                linear(beside(near[2], 0.1), rng.uniform(-3, 3, 3)),
            ),
        ]
        world = World(
            FollowerBodies(robot, whole_robot=True), obstacles, sensing_range=0.3, backend="exact"
        )
        n_columns = world.n_columns
        barriers, material = (
            CollisionBarriers(
                robot,
                world.bodies.radii,
                whole_robot=True,
                obstacles=obstacles,
                n_columns=n_columns,
                witness_sliding=sliding,
            )
            for sliding in (True, False)
        )
        kin = robot.kinematics(q, dq)
        contacts = world.sense(0.0, kin, None).contacts
        if not len(contacts.distance):
            continue
        rows = barriers.rows(0.0, kin, contacts)
        model = rows.A @ ddq + rows.b
        plain = material.rows(0.0, kin, contacts)
        steps = (-2 * EPS, -EPS, EPS, 2 * EPS)
        around = [
            world.sense(
                s, robot.kinematics(q + s * dq + 0.5 * s * s * ddq, dq + s * ddq), None
            ).contacts
            for s in steps
        ]
        for j, key in enumerate(contacts.key.tolist()):
            if key >= SELF_KEY + SELF_OTHER_SIDE or contacts.distance[j] <= 0.0:
                continue
            at = [np.flatnonzero(c.key == key) for c in around]
            if any(len(i) != 1 for i in at):
                continue  # the pair left the range within 2 EPS
            d = {s: c.distance[a[0]] for s, c, a in zip(steps, around, at, strict=True)}
            d[0.0] = contacts.distance[j]
            h_ddot = [(d[h] - 2 * d[0.0] + d[-h]) / h**2 for h in (EPS, 2 * EPS)]
            if abs(h_ddot[0] - h_ddot[1]) > 1e-3:
                kinks += 1  # a witness changes feature within 2 EPS: d is not smooth there
                continue
            i = rows.of_contact[j]
            assert h_ddot[0] == pytest.approx(model[i], abs=1e-4), (key, h_ddot, model[i])
            below = min(below, model[i] - (plain.A @ ddq + plain.b)[i])
            checked += 1
    assert checked >= 40
    assert kinks <= checked // 10
    assert below < -0.1
