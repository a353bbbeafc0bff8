"""Any serial-chain URDF as an escort :class:`~escort.robots.model.Robot` through pinocchio.

The chain is the path from the root to the end-effector frame; every other joint (gripper
fingers, say) is locked at its neutral value. Collision capsules come from the URDF's
``<collision>`` cylinders and capsules where a link has them (a cylinder of radius r and
length L becomes the capsule whose segment is the cylinder's axis); links without them get
a capsule of ``capsule_radius`` between successive joint origins (the last one ends at the
end-effector frame). Inverse kinematics is numerical (damped least squares with restarts).
"""

from __future__ import annotations

import importlib.metadata
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from escort.errors import ModelError
from escort.robots import checks
from escort.robots.model import CapsuleSpec, Robot

_MIN_SEGMENT = 1e-3  # [m] shorter joint-to-joint segments are merged into the next one


def example_robot_data_path(relative: str) -> Path:
    """Path of a file shipped by the ``example-robot-data`` package (``robots/...``)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:  # pragma: no cover
        raise ModelError("the example-robot-data package is not installed") from exc
    path = Path(str(dist.locate_file(f"cmeel.prefix/share/example-robot-data/robots/{relative}")))
    if not path.exists():
        raise ModelError(f"example-robot-data has no file {relative!r} (looked at {path})")
    return path


def _origin(element: ET.Element | None) -> pin.SE3:
    if element is None:
        return pin.SE3.Identity()
    xyz = np.array([float(v) for v in element.get("xyz", "0 0 0").split()])
    rpy = [float(v) for v in element.get("rpy", "0 0 0").split()]
    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), xyz)


def _collision_segments(path: Path) -> dict[str, list[tuple[np.ndarray, np.ndarray, float]]]:
    """Per link name: (p0, p1, radius) of its collision cylinders/capsules, link frame."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ModelError(f"{path}: not valid XML ({exc})") from exc
    out: dict[str, list[tuple[np.ndarray, np.ndarray, float]]] = {}
    for link in root.iter("link"):
        for col in link.iter("collision"):
            geom = col.find("geometry")
            if geom is None:
                continue
            shape = geom.find("cylinder")
            if shape is None:
                shape = geom.find("capsule")
            if shape is None:
                continue
            try:
                radius = float(shape.get("radius", "nan"))
                length = float(shape.get("length", "nan"))
                if not (np.isfinite(radius) and np.isfinite(length)):
                    raise ValueError("missing")
            except (TypeError, ValueError) as exc:
                raise ModelError(
                    f"{path}: link {link.get('name')!r}: a collision {shape.tag} needs numeric "
                    "'radius' and 'length'"
                ) from exc
            M = _origin(col.find("origin"))
            half = np.array([0.0, 0.0, 0.5 * length])
            out.setdefault(str(link.get("name")), []).append((M.act(-half), M.act(half), radius))
    return out


def from_urdf(
    path: str | Path,
    ee_frame: str | None = None,
    *,
    capsule_radius: float = 0.05,
    base: np.ndarray | pin.SE3 | None = None,
    name: str | None = None,
    home: np.ndarray | None = None,
) -> Robot:
    """Load a serial-chain robot from a URDF file.

    ``ee_frame`` defaults to the model's last frame (``tool0`` for the UR5,
    ``panda_hand_tcp`` for the Panda). ``capsule_radius`` [m] (finite, >= 0) is used for
    links whose URDF has no collision cylinder or capsule; ``base`` is the world pose of the
    root, ``home`` (nq,) a rest configuration [rad]. Raises :class:`ModelError` naming the
    file or the argument.
    """
    if not isinstance(path, str | Path):
        raise ModelError(f"from_urdf: path must be a str or Path, got {path!r}")
    if ee_frame is not None:
        checks.name(ee_frame, "from_urdf: ee_frame")
    if name is not None:
        checks.name(name, "from_urdf: name")
    capsule_radius = checks.finite_scalar(
        capsule_radius, "from_urdf: capsule_radius", non_negative=True
    )
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"{path}: no such URDF file")
    try:
        full = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"{path}: pinocchio could not read it ({exc})") from exc
    if ee_frame is None:
        ee_frame = full.frames[len(full.frames) - 1].name
    if not full.existFrame(ee_frame):
        raise ModelError(f"{path}: no frame named {ee_frame!r}")
    chain = set(full.supports[full.frames[full.getFrameId(ee_frame)].parentJoint])
    to_lock = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, to_lock, pin.neutral(full)) if to_lock else full
    model.name = name or path.stem
    capsules = _capsules(model, ee_frame, _collision_segments(path), capsule_radius)
    return Robot(
        model.name,
        model,
        ee_frame,
        capsules,
        base=base,
        home=home,
        description=f"URDF {path.name}",
    )


def _capsules(
    model: pin.Model,
    ee_frame: str,
    segments: dict[str, list[tuple[np.ndarray, np.ndarray, float]]],
    default_radius: float,
) -> list[CapsuleSpec]:
    data = model.createData()
    q0 = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q0)
    specs: list[CapsuleSpec] = []
    covered: set[int] = set()
    for frame in model.frames:
        if frame.type != pin.FrameType.BODY or frame.name not in segments:
            continue
        joint = frame.parentJoint
        if joint == 0:
            continue  # the fixed base does not move; it is not a collision body here
        for i, (p0, p1, radius) in enumerate(segments[frame.name]):
            specs.append(
                CapsuleSpec(
                    f"{frame.name}:{i}",
                    joint,
                    frame.placement.act(p0),
                    frame.placement.act(p1),
                    radius,
                )
            )
            covered.add(joint)
    # Joint-to-joint segments for the links without primitives.
    ee = model.getFrameId(ee_frame)
    origins = [data.oMi[j].translation.copy() for j in range(1, model.njoints)]
    origins.append(data.oMf[ee].translation.copy())
    for j in range(1, model.njoints):
        a, b = origins[j - 1], origins[j]  # joint j's origin to the next one (or the tool)
        if j in covered or np.linalg.norm(b - a) < _MIN_SEGMENT:
            continue
        oMi = data.oMi[j]
        specs.append(CapsuleSpec(model.names[j], j, oMi.actInv(a), oMi.actInv(b), default_radius))
    if not specs:
        raise ModelError(f"model {model.name!r}: no collision capsule could be built")
    return specs
