"""The data of the report's 3-D replay: a run decimated to a display rate, packed compactly.

:func:`replay_payload` returns ``(meta, blob)``: ``meta`` is JSON-ready (scene, robots,
obstacle render items, array directory) and ``blob`` holds every per-frame array as
little-endian float32 (meshes' faces as uint32), concatenated, then byte-shuffled (all
first bytes of the floats, then all second bytes, ...) and deflated. The page inflates it
with the browser's own ``DecompressionStream`` and un-shuffles it: a 60 s run at 1 kHz
becomes 1800 frames at 30 Hz and about a megabyte.
"""

from __future__ import annotations

import math
import zlib
from typing import Any

import numpy as np

from escort.geometry.ranges import DEFAULT_RANGE
from escort.viz.data import RunData, decimation_indices
from escort.viz.palette import COLORS, DISTANCE_STOPS, obstacle_style
from escort.viz.shapes import render_items, scene_shapes

__all__ = ["DISPLAY_RATE_HZ", "MAX_FRAMES", "MAX_LINES", "REPLAY_COLORS", "replay_payload"]

#: Frames per simulated second in the replay.
DISPLAY_RATE_HZ = 30.0
#: Upper bound on replay frames (long runs get a lower display rate).
MAX_FRAMES = 3600
#: Closest-point lines drawn at most (the pairs that come closest during the run).
MAX_LINES = 24
#: The series colours the 3-D view draws with (escort.viz.palette, the figures' own).
REPLAY_COLORS = ("reference", "leader", "follower", "collision", "sight_clear", "sight_blocked")


class _Packer:
    """Concatenates arrays into one buffer and records where each one is."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.offset = 0
        self.directory: dict[str, dict[str, Any]] = {}

    def add(self, name: str, array: np.ndarray, dtype: str = "f32") -> None:
        np_dtype = {"f32": "<f4", "u32": "<u4"}[dtype]
        arr = np.ascontiguousarray(np.asarray(array), dtype=np_dtype)
        raw = arr.tobytes()
        self.directory[name] = {
            "offset": self.offset,
            "length": int(arr.size),
            "shape": list(arr.shape),
            "dtype": dtype,
        }
        self.parts.append(raw)
        self.offset += len(raw)

    def blob(self) -> bytes:
        raw = np.frombuffer(b"".join(self.parts), dtype=np.uint8)
        shuffled = raw.reshape(-1, 4).T.copy().tobytes() if raw.size else b""
        return zlib.compress(shuffled, 6)


def _pose7(pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
    return np.concatenate([pos, quat], axis=-1)


def _scene_bounds(run: RunData, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = []
    for key in ("follower_capsules", "leader_capsules"):
        if run.has(key):
            pts.append(run.log[key][idx].reshape(-1, 3))
    for key in ("reference_position", "follower_position"):
        if run.has(key):
            pts.append(run.log[key][idx])
    pos = run.log["obstacle_position"][idx] if run.has("obstacle_position") else None
    for j, built in enumerate(scene_shapes(run)):
        if built.shape is None or pos is None or j >= pos.shape[1]:
            continue
        c, r = built.shape.bounding_sphere()
        if math.isfinite(r) and r < 10.0:
            pts.append(pos[:, j] + c - r)
            pts.append(pos[:, j] + c + r)
    allp = np.concatenate(pts) if pts else np.zeros((1, 3))
    return allp.min(axis=0), allp.max(axis=0)


def _selected_pairs(distance: np.ndarray, rho0: float) -> list[tuple[int, int]]:
    """The (body, pair) indices whose closest-point line the replay draws (NaN, beyond the
    sensing range, counts as far)."""
    closest = np.where(np.isnan(distance), np.inf, distance).min(axis=0)  # (B, Q)
    order = np.argsort(closest, axis=None)
    pairs = []
    for flat in order[:MAX_LINES]:
        k, p = np.unravel_index(flat, closest.shape)
        if closest[k, p] < 2.0 * rho0:
            pairs.append((int(k), int(p)))
    return pairs


def _robots(run: RunData, idx: np.ndarray, pk: _Packer) -> dict[str, dict[str, Any]]:
    """Both robots' capsules per frame (packed) and their names, radii and lengths (meta)."""
    robots = {}
    for role in ("follower", "leader"):
        key = f"{role}_capsules"
        if not run.has(key):
            continue
        caps = run.log[key][idx]
        pk.add(f"{role}_capsules", caps)
        scene = run.robot_scene(role)
        radii = scene.get("capsule_radii") or [0.05] * caps.shape[1]
        names = scene.get("capsule_names") or [f"capsule {k}" for k in range(caps.shape[1])]
        robots[role] = {
            "kind": scene.get("kind", role),
            "radii": [float(r) for r in radii],
            "names": [str(n) for n in names],
            "lengths": np.linalg.norm(caps[0, :, 1] - caps[0, :, 0], axis=-1).tolist(),
        }
    return robots


def _obstacles(run: RunData, idx: np.ndarray, pk: _Packer, resolution: int) -> list[dict[str, Any]]:
    """Each obstacle's render items (meshes packed) and pose: in meta when it stays put,
    packed per frame when it moves. One escort.geometry cannot build carries its ``error``
    and no items."""
    obstacles = []
    pos = run.log["obstacle_position"] if run.has("obstacle_position") else None
    quat = run.log["obstacle_quaternion"] if run.has("obstacle_quaternion") else None
    for j, (o, built) in enumerate(zip(run.obstacles, scene_shapes(run), strict=True)):
        entry: dict[str, Any] = {
            "name": str(o.get("name", f"obstacle {j}")),
            "kind": o.get("shape", {}).get("kind", "?"),
            "color": obstacle_style(j).color,
            "items": [],
            "moving": False,
        }
        if built.shape is None:
            entry["error"] = built.error
        else:
            for m, item in enumerate(render_items(built.shape, resolution=resolution)):
                if item["type"] == "mesh":
                    pk.add(f"mesh{j}_{m}_v", item.pop("vertices"))
                    pk.add(f"mesh{j}_{m}_f", item.pop("faces"), "u32")
                    item["mesh"] = f"mesh{j}_{m}"
                entry["items"].append(item)
        if pos is not None and quat is not None and j < pos.shape[1]:
            p, q = pos[idx, j], quat[idx, j]
            if np.ptp(p, axis=0).max() > 1e-9 or np.ptp(q, axis=0).max() > 1e-9:
                entry["moving"] = True
                pk.add(f"obstacle{j}_pose", _pose7(p, q))
            entry["pose"] = _pose7(p[0], q[0]).tolist()
        else:
            entry["pose"] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        obstacles.append(entry)
    return obstacles


def _lines(run: RunData, idx: np.ndarray, pk: _Packer, rho0: float) -> list[dict[str, str]]:
    """The closest-point lines that come within 2 rho0 (packed per frame) and their names."""
    w = run.witness() if run.has_avoidance else None
    if w is None:
        return []
    pairs = _selected_pairs(w.distance, rho0)
    if not pairs:
        return []
    ks, ps = np.array(pairs).T
    pk.add("line_distance", w.distance[idx][:, ks, ps])
    pk.add("line_robot", w.robot_point[idx][:, ks, ps])
    pk.add("line_obstacle", w.obstacle_point[idx][:, ks, ps])
    return [{"capsule": w.bodies[k], "obstacle": w.pairs[p]} for k, p in pairs]


def _camera(run: RunData, idx: np.ndarray, pk: _Packer) -> dict[str, Any] | None:
    """The camera's pose, targets and lines of sight per frame (packed) and its field of
    view (meta), for the sight lines, the frustum and the camera view; None without one."""
    if not run.has_camera or not run.has("camera_position", "camera_quaternion"):
        return None
    spec = run.scene.get("camera", {})
    pk.add(
        "camera_pose", _pose7(run.log["camera_position"][idx], run.log["camera_quaternion"][idx])
    )
    pk.add("target_position", run.log["target_position"][idx])
    pk.add("sight_clear", run.log["line_of_sight_clear"][idx].astype(float))
    clearance = run.line_of_sight_clearance()[idx]
    pk.add("sight_clearance", np.where(np.isfinite(clearance), clearance, 1e3))
    return {
        "targets": int(run.log["target_position"].shape[1]),
        "horizontal_fov_deg": float(spec.get("horizontal_fov_deg", 60.0)),
        "vertical_fov_deg": float(spec.get("vertical_fov_deg", 45.0)),
        "near": float(spec.get("near", 0.05)),
        "far": float(spec.get("far", 3.0)),
        "clear_view": bool(spec.get("clear_view", False)),
    }


def replay_payload(
    run: RunData, *, rate_hz: float = DISPLAY_RATE_HZ, resolution: int = 40
) -> tuple[dict[str, Any], bytes]:
    """Frames of ``run`` at ``rate_hz`` (at most :data:`MAX_FRAMES`) for the page.

    Returns the JSON-ready ``meta`` and the deflated, byte-shuffled float32 ``blob``.
    """
    t = run.t
    idx = decimation_indices(t, rate_hz, max_points=MAX_FRAMES)
    pk = _Packer()
    pk.add("t", t[idx])
    robots = _robots(run, idx, pk)
    for role in ("reference", "follower", "leader"):
        if run.has(f"{role}_position", f"{role}_quaternion"):
            pose = _pose7(run.log[f"{role}_position"][idx], run.log[f"{role}_quaternion"][idx])
            pk.add(f"{role}_pose", pose)
    obstacles = _obstacles(run, idx, pk, resolution)
    rho0 = run.rho0 or DEFAULT_RANGE
    lines = _lines(run, idx, pk, rho0)
    if run.has_avoidance:
        pk.add("min_clearance", run.min_clearance()[idx])
    if run.has("position_error"):
        pk.add("error_norm", np.linalg.norm(run.log["position_error"][idx], axis=1))
    camera = _camera(run, idx, pk)

    lo, hi = _scene_bounds(run, idx)
    meta = {
        "scenario": run.name,
        "planar": run.planar,
        "frames": len(idx),
        "rate_hz": float(rate_hz)
        if len(idx) < 2
        else float((len(idx) - 1) / max(float(t[idx[-1]] - t[idx[0]]), 1e-9)),
        "duration": float(t[-1] - t[0]) if len(t) else 0.0,
        "rho0": rho0,
        "bounds": [lo.tolist(), hi.tolist()],
        "robots": robots,
        "obstacles": obstacles,
        "lines": lines,
        "camera": camera,
        "colors": {name: COLORS[name] for name in REPLAY_COLORS},
        "distance_stops": [[f, color] for f, color in DISTANCE_STOPS],
        "arrays": pk.directory,
        "encoding": "deflate+shuffle4",
    }
    return meta, pk.blob()
