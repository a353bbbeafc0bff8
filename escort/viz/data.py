"""Reading a run directory (``docs/log-format.md``) for figures and the report.

:func:`load_run` reads ``log.npz``, ``scene.json``, ``summary.json`` and ``scenario.toml``
into a :class:`RunData`. Arrays are loaded lazily, key by key, so a figure that needs only
``t`` and ``det_j`` never reads the (large) witness-point arrays of a 60 s run.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np

from escort.errors import EscortError
from escort.spatial import quaternion_matrices, rpy_of_matrices

__all__ = [
    "AVOIDANCE_KEYS",
    "RunData",
    "Witness",
    "decimation_indices",
    "load_run",
    "rpy",
]

T = TypeVar("T")

#: Keys the log has only when obstacle avoidance ran (docs/log-format.md).
AVOIDANCE_KEYS = (
    "clearance",
    "estimated_distance",
    "closest_robot_point",
    "closest_obstacle_point",
    "repulsive_force",
    "projected_position_error",
    "contact_normal",
    "active_contacts",
)


def _unreadable(exc: BaseException) -> str:
    """Why a log cannot be read, in words (numpy's pickle hint is no help for a log)."""
    if isinstance(exc, zipfile.BadZipFile):
        return f"not a readable .npz archive (truncated or damaged: {exc})"
    if isinstance(exc, ValueError) and "pickle" in str(exc):
        return "not an escort log (numpy cannot read it as arrays)"
    return f"cannot read it ({exc})"


class _LazyLog(Mapping[str, np.ndarray]):
    """``log.npz`` as a read-only mapping that loads (and caches) each array on first use."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self._npz = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise EscortError(f"{path}: {_unreadable(exc)}") from exc
        if not hasattr(self._npz, "files"):  # a bare .npy array, not an archive of them
            raise EscortError(f"{path}: not an escort log (one array, not a .npz archive)")
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, key: str) -> np.ndarray:
        if key not in self._cache:
            if key not in self._npz.files:
                raise KeyError(key)
            try:
                self._cache[key] = self._npz[key]
            except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
                raise EscortError(f"{self.path}: array {key!r}: {_unreadable(exc)}") from exc
        return self._cache[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._npz.files)

    def __len__(self) -> int:
        return len(self._npz.files)

    def __contains__(self, key: object) -> bool:
        return key in self._npz.files

    def close(self) -> None:
        self._npz.close()


@dataclass(frozen=True)
class Witness:
    """Closest-point pairs: distance (T, B, Q) [m], robot and obstacle points (T, B, Q, 3)."""

    distance: np.ndarray
    robot_point: np.ndarray
    obstacle_point: np.ndarray
    bodies: list[str]
    pairs: list[str]


@dataclass
class RunData:
    """One run directory: the log (a mapping of arrays), the scene, the summary.

    ``log`` maps the keys of ``docs/log-format.md`` to arrays; ``scene`` and ``summary``
    are the parsed JSON documents; ``scenario_text`` is ``scenario.toml`` (or ``""``).
    """

    path: Path
    log: Mapping[str, np.ndarray]
    scene: dict[str, Any]
    summary: dict[str, Any]
    scenario_text: str = ""
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    # ---- conveniences ---------------------------------------------------------------
    @property
    def name(self) -> str:
        return str(self.scene.get("scenario") or self.summary.get("scenario") or self.path.name)

    @property
    def description(self) -> str:
        return str(self.scene.get("description", ""))

    @property
    def planar(self) -> bool:
        return bool(self.scene.get("planar", False))

    @property
    def t(self) -> np.ndarray:
        return self.log["t"]

    @property
    def rho0(self) -> float | None:
        value = self.scene.get("rho0")
        return None if value is None else float(value)

    @property
    def has_avoidance(self) -> bool:
        """Whether the log carries the obstacle-avoidance keys (with at least one pair)."""
        return "clearance" in self.log and self.log["clearance"].size > 0

    @property
    def obstacles(self) -> list[dict[str, Any]]:
        return list(self.scene.get("obstacles", []))

    def robot_scene(self, role: str) -> dict[str, Any]:
        return dict(self.scene.get("robots", {}).get(role, {}))

    def judged_clearance(self) -> np.ndarray:
        """(T, B, P) [m] the exact clearance of every judged body that can come near (the
        follower's capsules, and the tool sphere when only the end effector avoids) to every
        pair; +inf where the distance cannot change (scene.json ``static_pairs``: a capsule
        fixed to the base against a static obstacle)."""
        return self.cached("judged_clearance", self._judged_clearance)

    def _judged_clearance(self) -> np.ndarray:
        c = np.array(self.log["clearance"], dtype=float)
        for k, j in self.scene.get("static_pairs", []):
            if k < c.shape[1] and j < c.shape[2]:
                c[:, k, j] = np.inf
        if "tool_clearance" in self.log:
            c = np.concatenate([c, self.log["tool_clearance"][:, None, :]], axis=1)
        return c

    def min_clearance(self) -> np.ndarray:
        """(T,) [m] the headline clearance: the minimum of :meth:`judged_clearance`."""
        return self.cached("min_clearance", lambda: self.judged_clearance().min(axis=(1, 2)))

    def pair_names(self) -> list[str]:
        """Names of the pair axis P: the obstacles, then the leader's capsules."""
        names = [str(o.get("name", f"obstacle {j}")) for j, o in enumerate(self.obstacles)]
        leader = self.robot_scene("leader").get("capsule_names", [])
        names += [f"leader {n}" for n in leader]
        if self.has_avoidance:
            P = self.log["clearance"].shape[2]
            names = (names + [f"pair {j}" for j in range(len(names), P)])[:P]
        return names

    def witness(self) -> Witness | None:
        """The closest-point lines of the log: ``Witness`` or None without witness points.

        The witness arrays are (T, B, Q, 3) over the controller's bodies B (every follower
        capsule, or one tool sphere when only the end effector avoids) and pairs Q. Their
        distances come from ``clearance`` when its shape matches, else from
        ``estimated_distance``, else from the points themselves.
        """
        if not self.has("closest_robot_point", "closest_obstacle_point"):
            return None
        return self.cached("witness", self._witness)

    def _witness(self) -> Witness | None:
        rp = self.log["closest_robot_point"]
        op = self.log["closest_obstacle_point"]
        if rp.ndim != 4 or rp.shape != op.shape or rp.shape[1] * rp.shape[2] == 0:
            return None
        shape = rp.shape[:3]
        if self.has("clearance") and self.log["clearance"].shape == shape:
            d = self.log["clearance"]
        elif self.has("estimated_distance") and self.log["estimated_distance"].shape == shape:
            d = self.log["estimated_distance"]
        else:
            d = np.linalg.norm(rp - op, axis=-1)
        caps = list(self.robot_scene("follower").get("capsule_names", []))
        B = shape[1]
        bodies = (
            caps if len(caps) == B else (["tool"] if B == 1 else [f"body {k}" for k in range(B)])
        )
        pairs = self.pair_names()
        pairs = (pairs + [f"pair {j}" for j in range(len(pairs), shape[2])])[: shape[2]]
        return Witness(d, rp, op, bodies, pairs)

    @property
    def has_camera(self) -> bool:
        """Whether the run had a ``[camera]`` (its lines of sight are in the log)."""
        return "line_of_sight_clearance" in self.log

    def line_of_sight_clearance(self) -> np.ndarray:
        """(T, Nt) [m] each target's line-of-sight clearance: the minimum over the bodies
        (+inf when nothing is left to occlude)."""
        return self.cached(
            "line_of_sight_clearance", lambda: self.log["line_of_sight_clearance"].min(axis=2)
        )

    def has(self, *keys: str) -> bool:
        return all(k in self.log for k in keys)

    def cached(self, key: str, compute: Callable[[], T]) -> T:
        """Memoize a derived quantity (rotation matrices, angles) shared by several figures."""
        if key not in self._cache:
            self._cache[key] = compute()
        return cast(T, self._cache[key])


def _read_json(path: Path) -> dict[str, Any]:
    """A JSON object file as a dict; ``{}`` when the file is absent."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except json.JSONDecodeError as exc:
        raise EscortError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise EscortError(f"{path}: not a JSON object (got {type(data).__name__})")
    return data


def load_run(run_dir: str | os.PathLike[str]) -> RunData:
    """Read a run directory written by ``escort run`` (see ``docs/log-format.md``).

    Raises :class:`~escort.errors.EscortError` when the directory or its ``log.npz`` is
    missing or unreadable; ``scene.json``, ``summary.json`` and ``scenario.toml`` are
    optional (empty when absent).
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise EscortError(f"{path}: not a run directory")
    log_path = path / "log.npz"
    if not log_path.is_file():
        raise EscortError(f"{path}: no log.npz (is this a run directory written by escort run?)")
    log = _LazyLog(log_path)
    if "t" not in log:
        raise EscortError(f"{log_path}: the log has no time axis 't'")
    scenario = path / "scenario.toml"
    text = scenario.read_text(encoding="utf-8") if scenario.is_file() else ""
    return RunData(
        path=path,
        log=log,
        scene=_read_json(path / "scene.json"),
        summary=_read_json(path / "summary.json"),
        scenario_text=text,
    )


# ---------------------------------------------------------------------------- helpers
def decimation_indices(
    t: np.ndarray, rate_hz: float | None = None, *, max_points: int | None = None
) -> np.ndarray:
    """Indices of samples at most ``rate_hz`` apart in time and/or at most ``max_points``.

    Always keeps the first and the last sample.
    """
    n = len(t)
    if n == 0:
        return np.zeros(0, dtype=int)
    step = 1
    if rate_hz is not None and n > 1:
        dt = max(float(t[-1] - t[0]) / (n - 1), 1e-12)
        step = max(step, int(np.floor(1.0 / (rate_hz * dt) + 1e-9)))
    if max_points is not None and n > max_points:
        step = max(step, int(np.ceil(n / max_points)))
    idx = np.arange(0, n, step)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def rpy(q: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw angles (..., 3) [rad] of quaternions (..., 4) (x, y, z, w), in the
    thesis's order (phi, theta, psi) of eq. (3.44) (:func:`escort.spatial.rpy`), unwrapped
    along the first axis so that plots are continuous."""
    out = rpy_of_matrices(quaternion_matrices(q))
    return np.unwrap(out, axis=0) if out.ndim > 1 and len(out) > 1 else out
