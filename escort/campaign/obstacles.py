"""The obstacles of a generated scene: shapes, motions, aims, and the envelope's checks.

:func:`draw_obstacles` draws 0-10 (feasible) obstacles of every shape kind of the envelope
(primitives, unions, intersections, superellipsoids, walls, floor, ceiling) moving in every
motion kind (static, translating, circling, oscillating, following waypoints, rotating in
place, swinging) at speeds up to the envelope's; a share of the moving ones is aimed at the
segment between the leader's tool and the follower's reference, at the reference or through
one of the follower's links, passing there at a chosen time. Each candidate is checked
against the envelope with the exact (coal) judge before it is kept: clear of the follower at
the start (by the braking distance for moving ones), never within the keep-out of the
follower's fixed capsules, and (feasible) static ones clear of the planned reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from escort.campaign.envelope import Envelope
from escort.campaign.layout import Rejected, Table
from escort.geometry import Obstacle
from escort.geometry.motion import Motion
from escort.geometry.tables import motion_from_table, shape_from_table
from escort.robots.model import Robot
from escort.sensing.judge import ClearanceJudge, fixed_capsules
from escort.spatial import frame_with_z, log_so3

__all__ = ["Plan", "base_capsules", "draw_obstacles"]

#: Rate [Hz] at which obstacle motions are sampled for the checks.
CHECK_RATE_HZ = 20.0

#: Least start clearance [m] of a static obstacle from the follower.
STATIC_START_CLEARANCE = 0.05

#: Fastest spin [rad/s] of a rotating obstacle (a turn per second).
MAX_SPIN = 2 * math.pi

#: Tries to draw one obstacle inside the envelope before the scene is redrawn.
TRIES = 30


@dataclass
class Plan:
    """What obstacles are placed against: the follower and its start ``q0``, its planned
    configurations ``q_plan`` (n, nq) at ``times`` (n,) [s], the planned ``reference``
    (n, 3) and ``leader_tool`` (n, 3) positions [m], the leader's start capsules (Kl, 2, 3),
    the sensing range [m], the follower tool's escape acceleration [m/s^2] and the run's
    duration [s]."""

    follower: Robot
    q0: np.ndarray
    times: np.ndarray
    q_plan: np.ndarray
    reference: np.ndarray
    leader_tool: np.ndarray
    leader_capsules: np.ndarray
    sensing_range: float
    escape_acceleration: float
    duration: float


def base_capsules(robot: Robot) -> np.ndarray:
    """(K,) bool: the follower's capsules that cannot get out of the way: moved by no joint
    or by the first alone (about the base's vertical axis): the KR16's and the Panda's
    columns, the UR5's shoulder. The envelope keeps obstacles and the leader away from
    them, and never aims at them."""
    return fixed_capsules(robot) | (robot.capsule_support.sum(axis=1) <= 1)


def _vec(v: Sequence[float] | np.ndarray) -> list[float]:
    return [float(x) for x in v]


def _rotation_deg(rng: np.random.Generator) -> list[float]:
    """A random rotation as a rotation vector in degrees (shape tables' ``rotation_deg``)."""
    axis = rng.normal(size=3)
    return _vec(axis / np.linalg.norm(axis) * rng.uniform(0.0, 180.0))


def _primitive(
    rng: np.random.Generator, kind: str, r: float, center: np.ndarray | None = None
) -> Table:
    """A primitive shape table of bounding radius about ``r`` [m]."""
    c: Table = {} if center is None else {"center": _vec(center)}
    if kind == "sphere":
        return {"kind": "sphere", **c, "radius": r}
    if kind == "box":
        h = rng.uniform(0.3, 1.0, 3) * r / math.sqrt(3)
        return {"kind": "box", **c, "half_extents": _vec(h), "rotation_deg": _rotation_deg(rng)}
    if kind == "ellipsoid":
        return {"kind": "ellipsoid", **c, "radii": _vec(rng.uniform(0.3, 1.0, 3) * r)}
    if kind == "cylinder":
        radius, half = rng.uniform(0.3, 0.7) * r, rng.uniform(0.3, 0.7) * r
        return {
            "kind": "cylinder",
            **c,
            "radius": radius,
            "half_length": half,
            "rotation_deg": _rotation_deg(rng),
        }
    if kind == "capsule":
        u = rng.normal(size=3)
        u *= rng.uniform(0.3, 0.7) * r / np.linalg.norm(u)
        base = np.zeros(3) if center is None else np.asarray(center)
        return {
            "kind": "capsule",
            "p0": _vec(base - u),
            "p1": _vec(base + u),
            "radius": rng.uniform(0.2, 0.3) * r,
        }
    if kind == "superellipsoid":
        return {
            "kind": "superellipsoid",
            **c,
            "radii": _vec(rng.uniform(0.3, 1.0, 3) * r / 1.2),
            "exponent": float(rng.uniform(2.5, 10.0)),
            "rotation_deg": _rotation_deg(rng),
        }
    raise ValueError(f"no primitive {kind!r}")


_PRIMITIVES = ("sphere", "box", "ellipsoid", "cylinder", "capsule", "superellipsoid")


def _shape(rng: np.random.Generator, kind: str, r: float) -> Table:
    """A bounded shape table of kind ``kind`` (a primitive, a union or an intersection)."""
    if kind == "union":
        n = int(rng.integers(2, 4))
        return {
            "kind": "union",
            "shapes": [
                _primitive(
                    rng, str(rng.choice(_PRIMITIVES)), 0.6 * r, rng.uniform(-0.4, 0.4, 3) * r
                )
                for _ in range(n)
            ],
        }
    if kind == "intersection":
        pair = [("box", "sphere"), ("cylinder", "box"), ("sphere", "sphere"), ("ellipsoid", "box")]
        a, b = pair[int(rng.integers(len(pair)))]
        first = _primitive(rng, a, r)
        second = _primitive(rng, b, r * rng.uniform(0.8, 1.1), rng.uniform(-0.2, 0.2, 3) * r)
        return {"kind": "intersection", "shapes": [first, second]}
    return _primitive(rng, kind, r)


# ---- motions --------------------------------------------------------------------------------


def _anchor(table: Table, shift: np.ndarray) -> Table:
    """The motion table translated by ``shift`` [m] (its position, centre, pivot or points)."""
    out = dict(table)
    for key in ("position", "center", "pivot"):
        if key in out:
            out[key] = _vec(np.asarray(out[key]) + shift)
    if "points" in out:
        out["points"] = [_vec(np.asarray(p) + shift) for p in out["points"]]
    return out


def _motion(
    rng: np.random.Generator, kind: str, speed: float, radius: float, duration: float
) -> Table:
    """A motion table about the origin whose frame origin moves at about ``speed`` [m/s]
    (rotations counted at the shape's bounding ``radius`` [m])."""
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    if kind == "static":
        return {"kind": "static", "position": [0.0, 0.0, 0.0]}
    if kind == "linear":  # translating, a fifth of the speed budget spent tumbling
        return {
            "kind": "linear",
            "position": [0.0, 0.0, 0.0],
            "velocity": _vec(u * 0.8 * speed),
            "angular_velocity": _vec(frame_with_z(u)[:, 0] * min(0.2 * speed / radius, MAX_SPIN)),
        }
    if kind == "rotating":  # in place, at most a turn per second
        return {
            "kind": "linear",
            "position": [0.0, 0.0, 0.0],
            "velocity": [0.0, 0.0, 0.0],
            "angular_velocity": _vec(u * min(speed / radius, MAX_SPIN)),
        }
    if kind == "circular":  # a spinning frame's far points move at w (r + radius)
        r = float(rng.uniform(0.15, 0.5))
        spin = bool(rng.uniform() < 0.5)
        return {
            "kind": "circular",
            "center": [0.0, 0.0, 0.0],
            "radius": r,
            "angular_speed": speed / (r + radius) if spin else speed / r,
            "axis": _vec(u),
            "phase": float(rng.uniform(-math.pi, math.pi)),
            "spin": spin,
        }
    if kind == "oscillating":
        a = float(rng.uniform(0.1, 0.4))
        return {
            "kind": "oscillating",
            "center": [0.0, 0.0, 0.0],
            "amplitude": _vec(u * a),
            "frequency": speed / (2 * math.pi * a),
            "phase": float(rng.uniform(-math.pi, math.pi)),
        }
    if kind == "waypoints":
        n = int(rng.integers(3, 5))
        times = np.sort(rng.uniform(0.0, duration, n))
        times[0], times[-1] = 0.0, duration
        points = [rng.normal(size=3) * 0.3 for _ in range(n)]
        return {"kind": "waypoints", "points": [_vec(p) for p in points], "times": _vec(times)}
    if kind == "swing":
        amplitude = float(rng.uniform(0.3, 1.0))
        length = float(rng.uniform(0.3, 0.8))
        b = rng.uniform(-math.pi, math.pi)
        return {  # a pendulum about a horizontal axis: points peak at 2 pi f A (L + radius)
            "kind": "swing",
            "pivot": [0.0, 0.0, 0.0],
            "offset": [0.0, 0.0, -length],
            "axis": [math.cos(b), math.sin(b), 0.0],
            "amplitude": amplitude,
            "frequency": speed / (2 * math.pi * amplitude * (length + radius)),
        }
    raise ValueError(f"no motion {kind!r}")


def _peak_speed(motion: Motion, radius: float, duration: float) -> float:
    """Largest speed [m/s] of a point within ``radius`` [m] of the frame origin over the run."""
    best = 0.0
    for t in np.arange(0.0, duration + 1e-9, 0.01):
        st = motion.state(float(t))
        best = max(best, float(np.linalg.norm(st.v) + np.linalg.norm(st.omega) * radius))
    return best


def _scaled_waypoints(
    table: Table,
    motion_factory: Callable[[Table], Motion],
    speed: float,
    radius: float,
    duration: float,
) -> Table:
    """Waypoints scaled about their first point so that the peak speed is ``speed``."""
    peak = _peak_speed(motion_factory(table), radius, duration)
    if peak <= 0:
        return table
    first = np.asarray(table["points"][0])
    k = speed / peak
    return table | {"points": [_vec(first + k * (np.asarray(p) - first)) for p in table["points"]]}


# ---- targets -----------------------------------------------------------------------------


def _target(rng: np.random.Generator, plan: Plan, which: str, k: int) -> np.ndarray:
    """The point [m] an aimed obstacle passes through at plan sample ``k``."""
    if which == "reference":
        return plan.reference[k]
    if which == "segment":
        s = rng.uniform(0.2, 0.8)
        return (1 - s) * plan.leader_tool[k] + s * plan.reference[k]
    caps = plan.follower.capsules(plan.q_plan[k])
    movable = np.flatnonzero(~base_capsules(plan.follower))
    a, b = caps[int(rng.choice(movable))]
    return a + rng.uniform() * (b - a)


# ---- checks --------------------------------------------------------------------------------


def _clearances(plan: Plan, obstacle: Obstacle, ignore: list[int]) -> tuple[float, float]:
    """(start clearance from the follower [m], least clearance of its base capsules over the
    run [m]) of one obstacle, by the exact judge."""
    judge = ClearanceJudge(
        plan.follower, plan.q0, [obstacle], None, ignore={0: ignore} if ignore else None
    )
    caps = plan.follower.capsules(plan.q0)
    start = float(judge(0.0, caps).min())
    fixed = base_capsules(plan.follower)
    fixed[ignore] = False
    if not fixed.any():
        return start, math.inf
    worst = math.inf
    if obstacle.motion.moving:
        for t in np.arange(0.0, plan.duration + 1e-9, 1.0 / CHECK_RATE_HZ):
            worst = min(worst, float(judge(float(t), caps)[fixed].min()))
    else:
        worst = float(judge(0.0, caps)[fixed].min())
    return start, worst


def _reference_clearance(plan: Plan, obstacle: Obstacle) -> float:
    """Least clearance [m] of the planned reference point from a static obstacle."""
    judge = ClearanceJudge(plan.follower, plan.q0, [obstacle], None, tool_radius=0.05)
    caps = plan.follower.capsules(plan.q0)
    return min(float(judge(0.0, caps, None, x)[-1, 0]) for x in plan.reference)


def _check(env: Envelope, plan: Plan, obstacle: Obstacle, speed: float, ignore: list[int]) -> None:
    start, fixed = _clearances(plan, obstacle, ignore)
    need = STATIC_START_CLEARANCE
    if speed > 0 and env.braking:
        need = speed**2 / (2 * plan.escape_acceleration) + env.braking_margin_m
    if start < need:
        raise Rejected("obstacle too close at the start", f"{start:.3f} < {need:.3f} m")
    if fixed < env.keepout_m:
        raise Rejected("obstacle sweeps the base", f"{fixed:.3f} < {env.keepout_m} m")
    clear = env.static_clearance_m
    if speed == 0 and clear is not None and _reference_clearance(plan, obstacle) < clear:
        raise Rejected("static obstacle on the reference")


# ---- surfaces ------------------------------------------------------------------------------


def _scene_points(plan: Plan) -> np.ndarray:
    """Points a wall or ceiling must stay clear of: both robots' start capsules, the planned
    follower capsules and the reference (the capsule radii added as 0.25 m)."""
    pts = [plan.leader_capsules.reshape(-1, 3), plan.reference, plan.leader_tool]
    pts += [plan.follower.capsules(q).reshape(-1, 3) for q in plan.q_plan]
    return np.concatenate(pts)


def _surface(rng: np.random.Generator, kind: str, plan: Plan) -> tuple[Table, list[str]]:
    """(shape table, ignored follower capsules) of a floor, ceiling or wall."""
    if kind == "floor":
        caps = plan.follower.capsules(plan.q0)
        low = caps[:, :, 2].min(axis=1) - plan.follower.capsule_radii
        fixed = fixed_capsules(plan.follower)
        ignore = [plan.follower.capsule_names[k] for k in np.flatnonzero(fixed & (low < 0.02))]
        return {"kind": "halfspace", "normal": [0.0, 0.0, 1.0], "offset": 0.0}, ignore
    points = _scene_points(plan)
    margin = float(rng.uniform(0.15, 0.6)) + 0.25
    if kind == "ceiling":
        top = float(points[:, 2].max()) + margin
        return {"kind": "halfspace", "normal": [0.0, 0.0, -1.0], "offset": -top}, []
    a = rng.uniform(-math.pi, math.pi)
    w = np.array([math.cos(a), math.sin(a), 0.0])
    c = float((points @ w).max()) + margin
    return {"kind": "halfspace", "normal": _vec(-w), "offset": -c}, []


# ---- stress structures ---------------------------------------------------------------------


def _trap(rng: np.random.Generator, plan: Plan, k: int) -> tuple[Table, Table]:
    """A U of three thin boxes about the reference at sample k, open towards the follower."""
    p = plan.reference[k]
    x = _away_from_base(plan, p)  # from the follower's base to the trap
    R = np.column_stack([x, np.cross([0.0, 0.0, 1.0], x), [0.0, 0.0, 1.0]])
    width, depth, wall = rng.uniform(0.18, 0.3), rng.uniform(0.2, 0.3), 0.03
    boxes = [
        {
            "kind": "box",
            "center": [depth / 2 + wall, 0.0, 0.0],
            "half_extents": [wall, width / 2 + wall, depth / 2],
        },
        {
            "kind": "box",
            "center": [0.0, width / 2 + wall, 0.0],
            "half_extents": [depth / 2, wall, depth / 2],
        },
        {
            "kind": "box",
            "center": [0.0, -width / 2 - wall, 0.0],
            "half_extents": [depth / 2, wall, depth / 2],
        },
    ]
    motion = {"kind": "static", "position": _vec(p), "rotation_deg": _vec(np.rad2deg(_rotvec(R)))}
    return {"kind": "union", "shapes": boxes}, motion


def _away_from_base(plan: Plan, p: np.ndarray) -> np.ndarray:
    """The horizontal unit vector from the follower's base towards ``p`` (x above it)."""
    out = p - plan.follower.capsules(plan.q0)[0, 0]
    out[2] = 0.0
    norm = float(np.linalg.norm(out))
    return out / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])


def _passage(rng: np.random.Generator, plan: Plan, k: int) -> tuple[Table, Table]:
    """Two boxes across the reference path at sample k leaving a slit 1.2-3 tool widths."""
    p = plan.reference[k]
    j = min(k + 1, len(plan.reference) - 1)
    along = plan.reference[j] - plan.reference[max(k - 1, 0)]
    along = along / np.linalg.norm(along) if np.linalg.norm(along) > 1e-6 else np.array([1.0, 0, 0])
    R = frame_with_z(along)
    tool = 2 * float(plan.follower.capsule_radii[-1])
    gap = tool * rng.uniform(1.2, 3.0)
    half = [0.15, 0.15, 0.03]
    boxes = [
        {"kind": "box", "center": [gap / 2 + 0.15, 0.0, 0.0], "half_extents": half},
        {"kind": "box", "center": [-gap / 2 - 0.15, 0.0, 0.0], "half_extents": half},
    ]
    motion = {"kind": "static", "position": _vec(p), "rotation_deg": _vec(np.rad2deg(_rotvec(R)))}
    return {"kind": "union", "shapes": boxes}, motion


def _rotvec(R: np.ndarray) -> np.ndarray:
    return log_so3(R)


# ---- one obstacle ------------------------------------------------------------------------


def _candidate(
    rng: np.random.Generator, env: Envelope, plan: Plan, kind: str, vmax: float
) -> tuple[Table, float, str, str]:
    """One candidate obstacle, not yet checked: (its ``[[obstacles]]`` table without the
    name, its peak speed [m/s], what it is aimed at or "none", its motion kind)."""
    low, high = env.obstacle_radius_m
    radius = float(rng.uniform(low, high))
    shape = _shape(rng, kind, radius)
    bound = float(shape_from_table(shape, "shape").bounding_sphere()[1])
    motion_kind = str(rng.choice(env.motions))
    speed = 0.0 if motion_kind == "static" else float(rng.uniform(0.2, 1.0)) * vmax
    table = _motion(rng, motion_kind, speed, bound, plan.duration)
    if motion_kind == "waypoints":
        table = _scaled_waypoints(
            table, lambda m: motion_from_table(m, "motion"), speed, bound, plan.duration
        )
    if motion_kind != "static":  # what the envelope bounds: the fastest point, measured
        speed = _peak_speed(motion_from_table(table, "motion"), bound, plan.duration)
        if speed > vmax * (1 + 1e-9):
            raise Rejected("obstacle too fast", f"{speed:.3f} > {vmax:.3f} m/s")
    aim = "none"
    k = int(rng.integers(len(plan.times) // 4, max(len(plan.times) - 2, len(plan.times) // 4 + 1)))
    if motion_kind not in ("static", "rotating", "swing") and rng.uniform() < env.aimed_fraction:
        aim = str(rng.choice(env.targets))
        target = _target(rng, plan, aim, k)
    else:
        target = plan.reference[k] + rng.normal(size=3) * 0.4
    at = motion_from_table(table, "motion").state(float(plan.times[k])).x
    table = _anchor(table, target - at)
    return {"shape": shape, "motion": table}, speed, aim, motion_kind


def draw_obstacles(
    rng: np.random.Generator, env: Envelope, plan: Plan
) -> tuple[list[Table], dict[str, Any]]:
    """The scene's ``[[obstacles]]`` tables and their parameters for the results table."""
    n = int(rng.integers(env.obstacles[0], env.obstacles[1] + 1))
    vmax = env.max_speed_mps
    if env.braking:
        room = plan.sensing_range - env.braking_margin_m
        vmax = min(vmax, math.sqrt(max(2 * plan.escape_acceleration * room, 0.0)))
    out: list[Table] = []
    kinds: list[str] = []
    motions: list[str] = []
    aims: list[str] = []
    speeds: list[float] = []
    surfaces_left = {"floor": 1, "ceiling": 1, "wall": 3}
    for i in range(n):
        kind = str(rng.choice(env.shapes))
        for _ in range(TRIES):
            try:
                table, speed, aim, motion_kind, kind = _one(
                    rng, env, plan, kind, vmax, surfaces_left
                )
                break
            except Rejected:
                continue
        else:
            raise Rejected("no obstacle fits", kind)
        table = {"name": f"{kind} {i}", **table}
        out.append(table)
        kinds.append(kind)
        motions.append(motion_kind)
        aims.append(aim)
        speeds.append(speed)
    structures, structure_speeds = _stress(rng, env, plan)
    out += structures
    speeds += structure_speeds
    params = {
        "n_obstacles": len(out),
        "structures": ";".join(o["name"] for o in structures),
        "n_moving": sum(s > 0 for s in speeds),
        "n_aimed": sum(a != "none" for a in aims),
        "max_obstacle_speed_mps": max(speeds, default=0.0),
        "shapes": ";".join(kinds),
        "motions": ";".join(motions),
        "aims": ";".join(aims),
    }
    return out, params


def _one(
    rng: np.random.Generator,
    env: Envelope,
    plan: Plan,
    kind: str,
    vmax: float,
    surfaces_left: dict[str, int],
) -> tuple[Table, float, str, str, str]:
    """One checked obstacle: (table, speed [m/s], aim, motion kind, shape kind); a floor,
    ceiling or wall only while ``surfaces_left`` has one of its kind (it counts them)."""
    if kind in surfaces_left:
        if surfaces_left[kind] <= 0:
            kind = "sphere"  # at most one floor and ceiling, three walls
        else:
            shape, ignore = _surface(rng, kind, plan)
            obstacle = Obstacle(shape_from_table(shape, "shape"), name=kind)
            idx = [plan.follower.capsule_names.index(c) for c in ignore]
            _check(env, plan, obstacle, 0.0, idx)
            surfaces_left[kind] -= 1
            surface: Table = {"shape": shape} | ({"ignore": ignore} if ignore else {})
            return surface, 0.0, "none", "static", kind
    table, speed, aim, motion_kind = _candidate(rng, env, plan, kind, vmax)
    obstacle = Obstacle(
        shape_from_table(table["shape"], "shape"), motion_from_table(table["motion"], "motion")
    )
    _check(env, plan, obstacle, speed, [])
    return table, speed, aim, motion_kind, kind


#: Distances [m] from which a stress structure that cannot stand in place from the start
#: may glide in (the nearest whose start is clear of the follower and whose speed is in the
#: envelope).
ARRIVAL_DISTANCES = (0.6, 1.0, 1.5, 2.0)


def _structure(rng: np.random.Generator, name: str, plan: Plan, k: int) -> tuple[Table, Table]:
    """(shape, motion) tables of a stress structure about the reference at sample k."""
    if name == "reference inside":
        kind = str(rng.choice(("sphere", "box", "ellipsoid")))
        shape = _primitive(rng, kind, float(rng.uniform(0.08, 0.2)))
        return shape, {"kind": "static", "position": _vec(plan.reference[k])}
    if name == "U trap":
        return _trap(rng, plan, k)
    return _passage(rng, plan, k)


def _arriving(
    env: Envelope, plan: Plan, k: int, shape: Table, motion: Table
) -> tuple[Table, float] | None:
    """The structure ``shape`` gliding into its place ``motion`` (static) by plan sample k
    from beyond it (away from the follower's base), over the nearest of
    :data:`ARRIVAL_DISTANCES` whose start passes the envelope's check; (motion, its peak
    speed [m/s]), or None if none does or it would be faster than the envelope allows."""
    t_k = float(plan.times[k])
    if t_k <= 0.0:
        return None
    final = np.asarray(motion["position"], float)
    away = _away_from_base(plan, final)
    body = shape_from_table(shape, "shape")
    radius = float(body.bounding_sphere()[1])
    for distance in ARRIVAL_DISTANCES:
        glide = {
            "kind": "waypoints",
            "points": [_vec(final + distance * away), _vec(final)],
            "times": [0.0, t_k],
            "rotation_deg": motion.get("rotation_deg", [0.0, 0.0, 0.0]),
        }
        moving = motion_from_table(glide, "motion")
        speed = _peak_speed(moving, radius, plan.duration)
        if speed > env.max_speed_mps:
            return None  # the farther starts are faster still
        try:
            _check(env, plan, Obstacle(body, moving), speed, [])
        except Rejected:
            continue
        return glide, speed
    return None


def _stress(rng: np.random.Generator, env: Envelope, plan: Plan) -> tuple[list[Table], list[float]]:
    """The stress family's structures: a reference inside an obstacle, a U trap, a slit,
    each with its chance, about the reference at one random sample of the last two thirds
    of the run: standing there from the start where the follower starts clear of it, else
    gliding in from beyond by that time (:func:`_arriving`; the reference stays close to
    where it starts, so most do); the tables and their peak speeds [m/s]. A structure that
    can do neither is left out."""
    kept: list[Table] = []
    speeds: list[float] = []
    k = int(rng.integers(len(plan.times) // 3, len(plan.times) - 1))
    for name, chance in (
        ("reference inside", env.reference_inside),
        ("U trap", env.trap),
        ("narrow passage", env.passage),
    ):
        if not rng.uniform() < chance:
            continue
        shape, motion = _structure(rng, name, plan, k)
        obstacle = Obstacle(shape_from_table(shape, "shape"), motion_from_table(motion, "motion"))
        speed = 0.0
        try:
            _check(env, plan, obstacle, 0.0, [])
        except Rejected:
            arriving = _arriving(env, plan, k, shape, motion)
            if arriving is None:
                continue
            motion, speed = arriving
        kept.append({"name": name, "shape": shape, "motion": motion})
        speeds.append(speed)
    return kept, speeds
