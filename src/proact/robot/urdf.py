"""The robot description: joint and frame names, and what the packaged URDF
(``description/mmo700_ur10e.urdf``, made by ``description/generate_urdf.py``) gives the model,
parsed once per file (`_load`): the Pinocchio model, joint limits, the base footprint, the
suction-cup offset and the arm's wall capsules. A URDF that does not fit raises `ConfigError`.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from proact.errors import ConfigError
from proact.robot.capsules import Capsules, _readonly

__all__ = [
    "ARM_JOINTS",
    "ARM_WALL_COLLISIONS",
    "BASE_JOINTS",
    "EE_FRAME",
    "N_ARM",
    "N_U",
    "TOOL0_FRAME",
    "URDF_PATH",
]

Array = NDArray[np.float64]

#: The UR10e joints, base to wrist, in the order of ``q_arm`` and of ``u[:6]``.
ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
#: The planar base joints (world x, world y, yaw), the order of ``base_pose``.
BASE_JOINTS: tuple[str, ...] = ("base_x_joint", "base_y_joint", "base_yaw_joint")
N_ARM = 6
N_U = 9
EE_FRAME = "ee_link"
TOOL0_FRAME = "tool0"
BASE_LINK = "mobile_base_link"
FOOTPRINT_COLLISION = "base_body"
URDF_PATH = Path(str(resources.files("proact.robot").joinpath("description", "mmo700_ur10e.urdf")))

#: The arm's collision primitives (URDF collision names) that the QP keeps off the walls, each
#: as its bounding capsule. The rest of the arm cannot reach a wall before the footprint does:
#: ``ur_base`` and ``shoulder`` are vertical cylinders on the pan axis, inside the footprint in
#: plan view at any joint angle; ``wrist_3`` and ``suction_cup`` lie inside the capsule of
#: ``vg10_body`` (both checked in tests/test_wall_safety.py).
ARM_WALL_COLLISIONS: tuple[str, ...] = ("upper_arm", "forearm", "wrist_1", "wrist_2", "vg10_body")


def _origin(origin: ET.Element | None) -> tuple[list[float], list[float]]:
    """An ``<origin>`` element's ``xyz`` and ``rpy`` (zeros where it or they are absent)."""
    xyz = [
        float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()
    ]
    rpy = [
        float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split()
    ]
    return xyz, rpy


def _rpy_matrix(rpy: list[float]) -> Array:
    return np.asarray(pin.rpy.rpyToMatrix(*rpy), dtype=float)


def _bounding_capsule(geometry: ET.Element, where: str) -> tuple[Array, Array, float]:
    """The capsule (segment ends in the geometry's frame, radius) that contains a URDF primitive:
    a cylinder's axis with its radius; a box's longest axis with its cross-section's half
    diagonal; a sphere's centre with its radius."""
    cylinder, box, sphere = geometry.find("cylinder"), geometry.find("box"), geometry.find("sphere")
    if cylinder is not None:
        r, length = float(cylinder.get("radius", "nan")), float(cylinder.get("length", "nan"))
        half = np.array([0.0, 0.0, 0.5 * length])
        return -half, half, r
    if box is not None:
        size = np.array([float(v) for v in box.get("size", "").split()])
        if size.shape != (3,):
            raise ConfigError(f"{where}: bad box size {box.get('size')!r}")
        axis = int(np.argmax(size))
        half = np.zeros(3)
        half[axis] = 0.5 * size[axis]
        return -half, half, float(0.5 * np.linalg.norm(np.delete(size, axis)))
    if sphere is not None:
        return np.zeros(3), np.zeros(3), float(sphere.get("radius", "nan"))
    raise ConfigError(f"{where}: only cylinder, box and sphere collisions can be wall capsules")


def _capsules_from_urdf(
    root: ET.Element, model: pin.Model, names: tuple[str, ...], path: Path
) -> Capsules:
    """The bounding capsules of the URDF collisions `names`, in the frames of the joints that move
    them."""
    found: dict[str, tuple[str, Array, Array, float]] = {}
    for link in root.iter("link"):
        for collision in link.iter("collision"):
            name = collision.get("name")
            if name not in names:
                continue
            where = f"{path}: collision {name!r} of link {link.get('name')!r}"
            geometry = collision.find("geometry")
            if geometry is None:
                raise ConfigError(f"{where}: no geometry")
            a, b, r = _bounding_capsule(geometry, where)
            origin = collision.find("origin")
            xyz, rpy = _origin(origin)
            frame = model.frames[model.getFrameId(link.get("name"))]
            # collision frame in the joint frame: (link in joint) * (collision in link)
            R = frame.placement.rotation @ _rpy_matrix(rpy)
            t = frame.placement.rotation @ np.array(xyz) + frame.placement.translation
            found[name] = (model.names[frame.parentJoint], R @ a + t, R @ b + t, r)
    missing = [n for n in names if n not in found]
    if missing:
        raise ConfigError(f"{path}: collision(s) {missing} not found")
    return Capsules(
        names,
        tuple(found[n][0] for n in names),
        np.array([found[n][1] for n in names]),
        np.array([found[n][2] for n in names]),
        np.array([found[n][3] for n in names]),
    )


@dataclass(frozen=True)
class _Description:
    """What the URDF says, parsed once: the Pinocchio model and the derived constants."""

    model: pin.Model
    ee_frame: int
    q_arm_lower: Array
    q_arm_upper: Array
    qdot_arm_max: Array
    footprint_base: Array
    T_tool0_ee: Array
    arm_capsules: Capsules
    T_joint_ee: Array


def _footprint_from_urdf(root: ET.Element, path: Path) -> Array:
    """The base body's collision box (link ``mobile_base_link``, collision ``base_body``) as a
    counter-clockwise (4, 2) polygon in the base frame [m]."""
    for link in root.iter("link"):
        if link.get("name") != BASE_LINK:
            continue
        for collision in link.iter("collision"):
            if collision.get("name") != FOOTPRINT_COLLISION:
                continue
            box = collision.find("geometry/box")
            origin = collision.find("origin")
            if box is None:
                raise ConfigError(
                    f"{path}: collision {FOOTPRINT_COLLISION!r} of {BASE_LINK!r} is not a box"
                )
            size = [float(v) for v in box.get("size", "").split()]
            xyz, rpy = _origin(origin)
            if len(size) != 3 or min(size) <= 0.0 or len(xyz) != 3:
                raise ConfigError(
                    f"{path}: collision {FOOTPRINT_COLLISION!r}: bad box size {size} or origin "
                    f"{xyz}"
                )
            if any(abs(a) > 1e-12 for a in rpy):
                raise ConfigError(
                    f"{path}: collision {FOOTPRINT_COLLISION!r}: rotated box (rpy {rpy}) "
                    "unsupported"
                )
            hx, hy = size[0] / 2, size[1] / 2
            corners = np.array([[hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
            return corners + np.array(xyz[:2])
    raise ConfigError(f"{path}: no box collision {FOOTPRINT_COLLISION!r} on link {BASE_LINK!r}")


@functools.cache
def _load(path_str: str) -> _Description:
    path = Path(path_str)
    if not path.is_file():
        raise FileNotFoundError(f"robot description not found: {path}")
    text = path.read_text(encoding="utf-8")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(f"{path}: not valid XML: {exc}") from exc
    model = pin.buildModelFromXML(text)
    expected = BASE_JOINTS + ARM_JOINTS
    names = tuple(model.names[1:])
    if names != expected or model.nq != N_U or model.nv != N_U:
        raise ConfigError(
            f"{path}: expected joints {expected} with nq = nv = {N_U}, got {names} "
            f"(nq={model.nq}, nv={model.nv})"
        )
    for name in (EE_FRAME, TOOL0_FRAME):
        if not model.existFrame(name):
            raise ConfigError(f"{path}: frame {name!r} missing")
    ee_frame = model.getFrameId(EE_FRAME)
    tool0 = model.frames[model.getFrameId(TOOL0_FRAME)]
    ee = model.frames[ee_frame]
    if tool0.parentJoint != ee.parentJoint:
        raise ConfigError(
            f"{path}: {EE_FRAME!r} and {TOOL0_FRAME!r} must hang on the same joint (a fixed offset)"
        )
    arm = slice(3, 3 + N_ARM)
    return _Description(
        model=model,
        ee_frame=ee_frame,
        q_arm_lower=_readonly(model.lowerPositionLimit[arm]),
        q_arm_upper=_readonly(model.upperPositionLimit[arm]),
        qdot_arm_max=_readonly(model.velocityLimit[arm]),
        footprint_base=_readonly(_footprint_from_urdf(root, path)),
        T_tool0_ee=_readonly((tool0.placement.inverse() * ee.placement).homogeneous),
        arm_capsules=_capsules_from_urdf(root, model, ARM_WALL_COLLISIONS, path),
        T_joint_ee=_readonly(ee.placement.homogeneous),
    )
