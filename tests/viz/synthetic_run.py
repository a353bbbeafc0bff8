"""A synthetic run directory that conforms to ``docs/log-format.md``, for the report tests.

The simulator is not needed: two real robots (``escort.robots.kr16`` or ``planar_elbow``)
follow smooth joint trajectories, their tool poses and capsules come from forward
kinematics, and the obstacle quantities (clearance, witness points, repulsion) are computed
with simple closed forms (capsule against half-space and sphere exactly, against boxes,
superellipses and the leader's capsules by sampling the capsule's segment). The numbers are
plausible, not a controller's output; the shapes, keys and units are exactly the contract's.

``write_synthetic_run(path)`` writes ``scenario.toml``, ``scene.json``, ``log.npz`` and
``summary.json`` (each under a temporary name, then renamed, like the recorder).
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pinocchio as pin

from escort.robots import kr16, planar_elbow

RHO0 = 0.3


# ---------------------------------------------------------------------------- small helpers
def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _quat(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) of a rotation matrix."""
    return np.asarray(pin.Quaternion(R).coeffs(), dtype=float).copy()


def _continuous(quats: np.ndarray) -> np.ndarray:
    """Flip signs so that consecutive quaternions (T, 4) stay on one hemisphere."""
    out = quats.copy()
    for i in range(1, len(out)):
        if out[i] @ out[i - 1] < 0.0:
            out[i] = -out[i]
    return out


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) in (x, y, z, w) order."""
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (ZYX) angles of rotation matrices (..., 3, 3), eq. (3.45)."""
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def _segment_point(a, b, p):
    """Closest points on segments a-b (..., 3) to points p (..., 3) and their parameters."""
    u = b - a
    uu = np.maximum(np.sum(u * u, axis=-1), 1e-18)
    s = np.clip(np.sum((p - a) * u, axis=-1) / uu, 0.0, 1.0)
    return a + s[..., None] * u


def _unit(v, fallback):
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.where(n > 1e-12, n, 1.0), fallback)


# ------------------------------------------------------------------- capsule vs obstacle
def _vs_halfspace(seg, r, normal, offset):
    """Capsules (T, K, 2, 3) of radii r (K,) against the half-space n.x < offset."""
    n = np.asarray(normal, dtype=float)
    h = seg @ n - offset  # (T, K, 2)
    i = np.argmin(h, axis=-1)
    p = np.take_along_axis(seg, i[..., None, None].repeat(3, -1), axis=2)[:, :, 0]
    hmin = np.min(h, axis=-1)
    d = hmin - r
    robot_pt = p - r[:, None] * n
    obst_pt = p - hmin[..., None] * n
    return d, robot_pt, obst_pt


def _vs_sphere(seg, r, center, radius):
    """Capsules (T, K, 2, 3) against spheres with centers (T, 3)."""
    c = center[:, None, :]
    p = _segment_point(seg[:, :, 0], seg[:, :, 1], c)
    v = _unit(c - p, np.array([1.0, 0.0, 0.0]))
    d = np.linalg.norm(c - p, axis=-1) - r - radius
    return d, p + r[..., None] * v, c - radius * v


def _sample_segments(seg, n=13):
    s = np.linspace(0.0, 1.0, n)
    return seg[:, :, None, 0] + s[None, None, :, None] * (seg[:, :, None, 1] - seg[:, :, None, 0])


def _vs_points_fn(seg, r, closest_fn):
    """Capsule against a convex set given by its closest-point map, by sampling the axis."""
    pts = _sample_segments(seg)  # (T, K, S, 3)
    q = closest_fn(pts)  # closest set points (T, K, S, 3)
    dist = np.linalg.norm(pts - q, axis=-1)
    i = np.argmin(dist, axis=-1)  # (T, K)
    take = i[..., None, None].repeat(3, -1)
    p = np.take_along_axis(pts, take, axis=2)[:, :, 0]
    qq = np.take_along_axis(q, take, axis=2)[:, :, 0]
    dmin = np.take_along_axis(dist, i[..., None], axis=2)[..., 0]
    v = _unit(qq - p, np.array([0.0, 0.0, 1.0]))
    return dmin - r, p + r[..., None] * v, qq


def _box_closest(pos, R, half):
    """Closest-point map of boxes posed by pos (T, 3), R (T, 3, 3) with half extents."""

    def fn(pts):
        local = np.einsum("tji,tksj->tksi", R, pts - pos[:, None, None, :])
        clamped = np.clip(local, -half, half)
        return np.einsum("tij,tksj->tksi", R, clamped) + pos[:, None, None, :]

    return fn


def _segment_closest(a, b):
    """Closest-point map of segments a-b (T, 3) (a leader capsule's axis)."""

    def fn(pts):
        return _segment_point(a[:, None, None, :], b[:, None, None, :], pts)

    return fn


def _superellipse_closest(pos, R, radii, exponent, n=240):
    """Closest-point map of a planar superellipse by sampling its boundary."""
    th = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    e = 2.0 / exponent
    local = np.stack(
        [radii[0] * np.sign(c) * np.abs(c) ** e, radii[1] * np.sign(s) * np.abs(s) ** e, 0 * c], -1
    )

    def fn(pts):
        out = np.empty_like(pts)
        for a in range(0, len(pts), 200):  # chunks of samples keep the memory small
            b = a + 200
            world = np.einsum("tij,nj->tni", R[a:b], local) + pos[a:b, None, :]  # (t, n, 3)
            d = np.sum((pts[a:b, :, :, None, :] - world[:, None, None, :, :]) ** 2, axis=-1)
            i = np.argmin(d, axis=-1)  # (t, K, S)
            out[a:b] = np.take_along_axis(world[:, None, None], i[..., None, None], axis=3)[
                ..., 0, :
            ]
        return out

    return fn


# ------------------------------------------------------------------------------ the motion
def _kr16_motion(t):
    q0 = np.deg2rad([0.0, -80.0, 95.0, 0.0, 40.0, 0.0])
    amp = np.deg2rad([35.0, 15.0, 20.0, 30.0, 25.0, 40.0])
    w = np.array([0.7, 0.9, 1.1, 1.3, 0.8, 1.0])
    ph = np.array([0.0, 0.5, 1.0, 0.2, 0.8, 0.3])
    return q0 + amp * np.sin(w * t[:, None] + ph), amp * w * np.cos(w * t[:, None] + ph)


def _planar_motion(t):
    q0 = np.array([0.5, -1.2])
    amp = np.array([0.6, 0.5])
    w = np.array([0.9, 1.4])
    return q0 + amp * np.sin(w * t[:, None]), amp * w * np.cos(w * t[:, None])


def _obstacles_3d(t):
    """Scene entries and poses (T, M, 3), (T, M, 4) of the 3-D room."""
    T = len(t)
    scene = [
        {"name": "floor", "shape": {"kind": "halfspace", "normal": [0, 0, 1], "offset": 0.0}},
        {"name": "wall_back", "shape": {"kind": "halfspace", "normal": [1, 0, 0], "offset": -1.2}},
        {"name": "wall_left", "shape": {"kind": "halfspace", "normal": [0, -1, 0], "offset": -1.6}},
        {"name": "wall_right", "shape": {"kind": "halfspace", "normal": [0, 1, 0], "offset": -1.6}},
        {"name": "ball", "shape": {"kind": "sphere", "radius": 0.15}},
        {"name": "crate", "shape": {"kind": "box", "half_extents": [0.25, 0.2, 0.3]}},
        {
            "name": "lamp",
            "shape": {
                "kind": "union",
                "shapes": [
                    {"kind": "box", "half_extents": [0.06, 0.06, 0.25]},
                    {"kind": "sphere", "center": [0.0, 0.0, 0.3], "radius": 0.12},
                ],
            },
        },
    ]
    M = len(scene)
    pos = np.zeros((T, M, 3))
    quat = np.zeros((T, M, 4))
    quat[..., 3] = 1.0
    pos[:, 4] = np.stack([0.9 + 0.2 * np.sin(0.6 * t), 0.6 * np.cos(0.5 * t), 1.6 - 0.25 * t], -1)
    pos[:, 4, 2] = np.maximum(pos[:, 4, 2], 0.5)
    pos[:, 5] = [0.8, -1.0, 0.3]
    quat[:, 5] = _quat(_rot_z(0.4))
    pos[:, 6] = [-0.6, 1.1, 0.25]
    for entry, moving in zip(scene, [False] * 4 + [True, False, False], strict=True):
        entry["moving"] = moving
    return scene, pos, quat


def _obstacles_planar(t):
    T = len(t)
    scene = [
        {"name": "wall", "shape": {"kind": "halfspace", "normal": [0, 1], "offset": -1.1}},
        {
            "name": "hanging_box",
            "shape": {"kind": "box", "center": [0, 0], "half_extents": [0.3, 0.15]},
        },
        {
            "name": "superellipse",
            "shape": {"kind": "superellipse", "radii": [0.6, 0.15], "exponent": 4.0},
        },
    ]
    pos = np.zeros((T, 3, 3))
    quat = np.zeros((T, 3, 4))
    quat[..., 3] = 1.0
    pos[:, 1] = np.stack([0.9 + 0.3 * np.sin(0.8 * t), 1.5 + 0.1 * np.cos(0.8 * t), 0 * t], -1)
    quat[:, 1] = np.array([_quat(_rot_z(a)) for a in 0.4 * np.sin(1.1 * t)])
    pos[:, 2] = [-0.8, 1.1, 0.0]
    quat[:, 2] = _quat(_rot_z(0.3))
    for entry, moving in zip(scene, [False, True, False], strict=True):
        entry["moving"] = moving
    return scene, pos, quat


def _pairs(scene, pos, quat, fcaps, fradii, lcaps, lradii, planar):
    """clearance (T, Kf, P), witness points (T, Kf, P, 3) for obstacles then leader capsules."""
    Rm = _quat_matrix(quat)  # (T, M, 3, 3)
    results = []
    for j, entry in enumerate(scene):
        shape = entry["shape"]
        kind = shape["kind"]
        Rj = Rm[:, j]
        if kind == "halfspace":
            n = np.zeros(3)
            n[: len(shape["normal"])] = shape["normal"]
            results.append(_vs_halfspace(fcaps, fradii, n, shape["offset"]))
        elif kind == "sphere":
            results.append(_vs_sphere(fcaps, fradii, pos[:, j], shape["radius"]))
        elif kind == "box":
            half = np.zeros(3) + 10.0
            half[: len(shape["half_extents"])] = shape["half_extents"]
            results.append(_vs_points_fn(fcaps, fradii, _box_closest(pos[:, j], Rj, half)))
        elif kind == "superellipse":
            fn = _superellipse_closest(pos[:, j], Rj, shape["radii"], shape["exponent"])
            results.append(_vs_points_fn(fcaps, fradii, fn))
        elif kind == "union":  # box leg and sphere lamp shade: the closest of the two
            leg, shade = shape["shapes"]
            a = _vs_points_fn(
                fcaps, fradii, _box_closest(pos[:, j], Rj, np.array(leg["half_extents"]))
            )
            c = pos[:, j] + np.einsum("tij,j->ti", Rj, shade["center"])
            b = _vs_sphere(fcaps, fradii, c, shade["radius"])
            pick = a[0] <= b[0]
            results.append(
                tuple(
                    np.where(pick[..., None] if x.ndim == 3 else pick, x, y)
                    for x, y in zip(a, b, strict=True)
                )
            )
        else:  # pragma: no cover - the fixture only builds the kinds above
            raise ValueError(kind)
    for k in range(lcaps.shape[1]):
        fn = _segment_closest(lcaps[:, k, 0], lcaps[:, k, 1])
        d, rp, op = _vs_points_fn(fcaps, fradii, fn)
        v = _unit(rp - op, np.array([1.0, 0.0, 0.0]))
        results.append((d - lradii[k], rp, op + lradii[k] * v))
    clearance = np.stack([r[0] for r in results], axis=2)
    robot_pt = np.stack([r[1] for r in results], axis=2)
    obst_pt = np.stack([r[2] for r in results], axis=2)
    if planar:
        robot_pt[..., 2] = 0.0
        obst_pt[..., 2] = 0.0
    return clearance, robot_pt, obst_pt


# ------------------------------------------------------------------------------ the writer
def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    write(tmp)
    os.replace(tmp, path)


def synthetic_log(
    duration: float = 3.0,
    dt: float = 0.001,
    *,
    planar: bool = False,
    obstacles: bool = True,
    log_every: int = 1,
):
    """The arrays of ``log.npz``, ``scene.json`` and ``summary.json`` of a synthetic run."""
    steps = round(duration / dt)
    idx = np.unique(np.r_[np.arange(0, steps + 1, log_every), steps])
    t = idx * dt
    T = len(t)
    if planar:
        leader = planar_elbow(base=_pose(_rot_z(np.pi), [2.6, 0.0, 0.0]))
        follower = planar_elbow()
        motion = _planar_motion
        kind = "planar_elbow"
    else:
        leader = kr16(base=_pose(_rot_z(np.pi), [2.4, 0.3, 0.0]))
        follower = kr16()
        motion = _kr16_motion
        kind = "kr16"
    ql, dql = motion(t)
    qf, dqf = motion(t - 0.08)
    qf = qf + 0.02 * np.sin(3.0 * t)[:, None]
    qr, _ = motion(t - 0.05)

    def evaluate(robot, q, dq, *, jac=False):
        pos, quat, caps, tau = [], [], [], []
        vel, det, cond = [], [], []
        for qi, dqi in zip(q, dq, strict=True):
            Tm = robot.fk(qi)
            pos.append(Tm[:3, 3].copy())
            quat.append(_quat(Tm[:3, :3]))
            caps.append(robot.capsules(qi))
            tau.append(robot.gravity(qi) + 5.0 * dqi)
            if jac:
                J = robot.jacobian(qi)[robot.task_rows]
                vel.append(robot.jacobian(qi) @ dqi)
                Jp = J[:2, :2] if robot.planar else J
                det.append(np.linalg.det(Jp))
                cond.append(np.linalg.cond(J))
        out = {
            "position": np.array(pos),
            "quaternion": _continuous(np.array(quat)),
            "capsules": np.array(caps),
            "tau": np.array(tau),
        }
        if jac:
            out.update(velocity=np.array(vel), det=np.array(det), cond=np.array(cond))
        return out

    L = evaluate(leader, ql, dql)
    F = evaluate(follower, qf, dqf, jac=True)
    Rref = [follower.fk(q) for q in qr]
    ref_pos = np.array([Tm[:3, 3] for Tm in Rref])
    ref_R = np.array([Tm[:3, :3] for Tm in Rref])
    ref_quat = _continuous(np.array([_quat(R) for R in ref_R]))
    fol_R = _quat_matrix(F["quaternion"])
    ref_vel = np.gradient(np.concatenate([ref_pos, _rpy(ref_R)], axis=1), t, axis=0)
    ref_acc = np.gradient(ref_vel, t, axis=0)
    err_R = np.einsum("tji,tjk->tik", fol_R, ref_R)  # R^T R_d
    angle = np.arccos(np.clip((np.trace(err_R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    e = F["position"] - ref_pos
    limit = 0.95 * np.max(np.abs(F["tau"]), axis=0)  # peaks saturate
    tau_f = np.clip(F["tau"], -0.97 * limit, 0.97 * limit)
    rng = np.random.default_rng(7)
    log = {
        "t": t,
        "leader_q": ql,
        "leader_dq": dql,
        "leader_tau": L["tau"],
        "leader_q_desired": motion(t + 0.03)[0],
        "follower_q": qf,
        "follower_dq": dqf,
        "follower_tau": tau_f,
        "follower_tau_saturated": np.abs(F["tau"]) >= 0.97 * limit,
        "leader_position": L["position"],
        "leader_quaternion": L["quaternion"],
        "reference_position": ref_pos,
        "reference_quaternion": ref_quat,
        "reference_velocity": ref_vel,
        "reference_acceleration": ref_acc,
        "follower_position": F["position"],
        "follower_quaternion": F["quaternion"],
        "follower_velocity": F["velocity"],
        "position_error": e,
        "orientation_error": _rpy(err_R),
        "orientation_error_angle": angle,
        "det_j": F["det"],
        "manipulability": np.abs(F["det"]),  # square task Jacobians: |det J|
        "cond_j": F["cond"],
        "follower_capsules": F["capsules"],
        "leader_capsules": L["capsules"],
        "control_step_us": 40.0 + 5.0 * rng.random(T),
    }
    scene_obstacles = []
    if obstacles:
        scene_obstacles, opos, oquat = (_obstacles_planar if planar else _obstacles_3d)(t)
        log["obstacle_position"], log["obstacle_quaternion"] = opos, oquat
        clearance, rp, op = _pairs(
            scene_obstacles,
            opos,
            oquat,
            F["capsules"],
            follower.capsule_radii,
            L["capsules"],
            leader.capsule_radii,
            planar,
        )
        lag = np.r_[np.zeros(5, dtype=int), np.arange(T - 5)]
        active = clearance < RHO0
        dsafe = np.maximum(clearance, 0.02)
        mag = np.where(active, (1.0 / dsafe - 1.0 / RHO0) / dsafe**2, 0.0) * 1e-3  # (T, K, P)
        direction = _unit(rp - op, np.array([0.0, 0.0, 1.0]))
        Wp = np.sum(mag[..., None] * direction, axis=(1, 2))
        n = _unit(Wp, np.zeros(3))
        proj = e - np.sum(e * n, axis=-1, keepdims=True) * n
        log.update(
            clearance=clearance,
            estimated_distance=clearance[lag] + 1e-3,
            closest_robot_point=rp,
            closest_obstacle_point=op,
            repulsive_force=np.concatenate([Wp, 0.1 * Wp[:, ::-1]], axis=1),
            projected_position_error=proj,
            contact_normal=n,
            active_contacts=np.sum(active, axis=(1, 2)),
        )
    else:
        M = 0
        log["obstacle_position"] = np.zeros((T, M, 3))
        log["obstacle_quaternion"] = np.zeros((T, M, 4))
    if planar:
        for key in ("follower_capsules", "leader_capsules"):
            log[key][..., 2] = 0.0

    name = "synthetic-planar" if planar else "synthetic-kr16-room"
    scene = {
        "scenario": name,
        "description": (
            "A synthetic run written by tests/viz/synthetic_run.py: two "
            f"{kind} robots with smooth joint motion"
            + (", a room, a moving ball, a crate and a lamp" if obstacles and not planar else "")
            + (", a wall, a swinging box and a superellipse" if obstacles and planar else "")
            + "."
        ),
        "planar": planar,
        "dt": dt,
        "robots": {
            role: {
                "kind": kind,
                "base": robot.base.homogeneous.tolist(),
                "capsule_names": list(robot.capsule_names),
                "capsule_radii": robot.capsule_radii.tolist(),
                # what the follower's torques were clipped at (null: unlimited), as the runner
                "torque_limits": (0.97 * limit).tolist() if role == "follower" else None,
            }
            for role, robot in (("leader", leader), ("follower", follower))
        },
        "obstacles": scene_obstacles,
        "rho0": RHO0,
    }
    en = np.linalg.norm(e, axis=1)
    last = t >= t[-1] - 1.0
    summary = {
        "scenario": name,
        "steps": steps,
        "duration_s": float(t[-1]),
        "dt_s": dt,
        "interrupted": False,
        "stop_reason": "",
        "nan_steps": 0,
        "rms_position_error_m": float(np.sqrt(np.mean(en**2))),
        "final_position_error_m": float(np.mean(en[last])),
        "rms_orientation_error_rad": float(np.sqrt(np.mean(angle**2))),
        "final_orientation_error_rad": float(np.mean(angle[last])),
        "max_torque_nm": float(np.max(np.abs(tau_f))),
        "rms_torque_nm": float(np.sqrt(np.mean(tau_f**2))),
        "saturated_steps": int(np.sum(np.any(log["follower_tau_saturated"], axis=1))),
        "min_det_j": float(np.min(np.abs(F["det"]))),
        "min_manipulability": float(np.min(np.abs(F["det"]))),
        "control_step_us": {"median": 42.5, "p99": 44.9},
        "real_time_factor": 3.2,
        "wall_time_s": float(t[-1]) / 3.2,
    }
    if obstacles:
        pn = np.linalg.norm(log["projected_position_error"], axis=1)
        summary.update(
            min_clearance_m=float(np.min(log["clearance"])),
            static_min_clearance_m=None,
            collision_steps=int(np.sum(np.any(log["clearance"] <= 0.0, axis=(1, 2)))),
            estimator_error_m={"median": 0.001, "p99": 0.004, "max": 0.009},
            rms_projected_position_error_m=float(np.sqrt(np.mean(pn**2))),
            final_projected_position_error_m=float(np.mean(pn[last])),
            max_repulsive_force=float(
                np.max(np.linalg.norm(log["repulsive_force"][:, :3], axis=1))
            ),
        )
    return log, scene, summary


def write_synthetic_run(
    path: Path,
    duration: float = 3.0,
    dt: float = 0.001,
    *,
    planar: bool = False,
    obstacles: bool = True,
    log_every: int = 1,
) -> Path:
    """Write a run directory at ``path`` (created) and return it."""
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    log, scene, summary = synthetic_log(
        duration, dt, planar=planar, obstacles=obstacles, log_every=log_every
    )
    toml = (
        f"# {scene['scenario']}: synthetic (tests/viz/synthetic_run.py)\n"
        f'name = "{scene["scenario"]}"\n'
        f'description = "{scene["description"]}"\n'
        f"duration = {duration}\ndt = {dt}\n"
    )
    _atomic_write(path / "scenario.toml", lambda p: p.write_text(toml))
    _atomic_write(path / "scene.json", lambda p: p.write_text(json.dumps(scene, indent=2)))
    _atomic_write(path / "summary.json", lambda p: p.write_text(json.dumps(summary, indent=2)))

    def save(p: Path) -> None:
        with open(p, "wb") as fh:
            np.savez(fh, **log)

    _atomic_write(path / "log.npz", save)
    return path
