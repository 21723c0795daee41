"""The MMO-700's MuJoCo model: the packaged URDF attached to a scene spec (`add_robot`) with
a servo actuator per joint, its names (`mj_name`, ``robot/`` prefix), contact bits and the drives'
parameters (`DriveParams`). The drive model and its sources are described in
`proact.sim.robot_sim`, whose `SimRobot` drives the robot; it re-exports these names.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from proact.errors import InputError
from proact.robot.model import Q_ARM_NOMINAL
from proact.robot.urdf import ARM_JOINTS, BASE_JOINTS, EE_FRAME, N_ARM, N_U, URDF_PATH
from proact.sim.scene import CONTACT_OBJECT, CONTACT_STATIC, FLOOR_NAME

__all__ = [
    "BASE_BODY",
    "CONTACT_FLOOR",
    "CONTACT_ROBOT",
    "EE_BODY",
    "ROBOT_PARTS",
    "ROBOT_PREFIX",
    "SERVO_PREFIX",
    "U_JOINTS",
    "DriveParams",
    "add_robot",
    "mj_name",
    "robot_spec",
    "servo_gains",
]

Array = NDArray[np.float64]

#: The joints in the order of the command ``u``: the six arm joints, then the base (x, y, yaw).
U_JOINTS: tuple[str, ...] = ARM_JOINTS + BASE_JOINTS
#: Prefix of the robot's names in the scene (attaching with an empty prefix makes MuJoCo print a
#: warning at every compile): the joint ``base_x_joint`` is ``robot/base_x_joint`` there.
ROBOT_PREFIX = "robot/"
EE_BODY = ROBOT_PREFIX + EE_FRAME  # the URDF keeps every fixed link as a body (fusestatic="false")
BASE_BODY = ROBOT_PREFIX + "mobile_base_link"
#: Contact type bits added to the scene's (CONTACT_OBJECT = 1, CONTACT_STATIC = 2).
CONTACT_ROBOT = 4
CONTACT_FLOOR = 8
_ARM_ROOT = "base_link"  # the UR10e's base link: it and everything below it is gravity compensated
#: What a robot geom belongs to (`SimRobot.geom_part`): the base (moved by the base joints only)
#: or the arm.
ROBOT_PARTS = ("base", "arm")
SERVO_PREFIX = "servo_"


@dataclass(frozen=True)
class DriveParams:
    """How the robot executes velocity commands (values per component of ``u``; see the module
    docstring for the equations and the sources).

    Attributes:
        time_constant: first-order lag :math:`\\tau` (s) of each reference velocity (9,).
        accel_limit: acceleration limits (9,): rad/s² for the arm and the yaw; for ``v_x, v_y``
            the same number (m/s²) bounds the norm of the planar acceleration.
        base_speed_limit: ``(v_xy, omega)``: m/s per planar axis and rad/s (the arm's come from
            the URDF via `RobotModel`).
        arm_bandwidth_hz, base_bandwidth_hz: servo bandwidth :math:`\\omega / 2\\pi` (Hz).
        damping_ratio: servo damping ratio :math:`\\zeta`.
        armature: reflected rotor inertia added to each arm joint (kg m²).
        tracking_leash: the largest reference-to-joint following error kept (arm rad, base m, yaw
            rad): ``(arm, base_xy, base_yaw)``.
    """

    time_constant: tuple[float, ...] = (0.03,) * 6 + (0.08, 0.08, 0.08)
    accel_limit: tuple[float, ...] = (10.0, 10.0, 15.0, 25.0, 25.0, 25.0, 1.0, 1.0, 2.0)
    base_speed_limit: tuple[float, float] = (0.8, 1.5)
    arm_bandwidth_hz: float = 25.0
    base_bandwidth_hz: float = 8.0
    damping_ratio: float = 1.0
    armature: float = 0.1
    tracking_leash: tuple[float, float, float] = (0.1, 0.05, 0.1)

    def __post_init__(self) -> None:
        for name, n in (
            ("time_constant", N_U),
            ("accel_limit", N_U),
            ("base_speed_limit", 2),
            ("tracking_leash", 3),
        ):
            values = tuple(float(v) for v in np.asarray(getattr(self, name), dtype=float).ravel())
            if len(values) != n or not all(math.isfinite(v) and v > 0 for v in values):
                raise InputError(
                    f"DriveParams.{name}: expected {n} positive finite numbers, got {values}"
                )
            object.__setattr__(self, name, values)
        if self.accel_limit[6] != self.accel_limit[7]:
            raise InputError(
                "DriveParams.accel_limit: v_x and v_y share one planar limit, "
                f"got {self.accel_limit[6:8]}"
            )
        for name in ("arm_bandwidth_hz", "base_bandwidth_hz", "damping_ratio", "armature"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0):
                raise InputError(
                    f"DriveParams.{name}: expected a positive finite number, got {value!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def robot_spec(urdf_path: str, armature: float) -> mujoco.MjSpec:
    """The URDF as an MjSpec with PROACT's contact bits, arm gravity compensation and armature."""
    spec = mujoco.MjSpec.from_file(urdf_path)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = CONTACT_ROBOT, CONTACT_STATIC
    arm_root = spec.body(_ARM_ROOT)
    if arm_root is None:
        raise InputError(
            f"{urdf_path}: no body {_ARM_ROOT!r} (the UR10e base) in the robot description"
        )
    for body in [arm_root, *arm_root.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
        body.gravcomp = 1.0
    for name in ARM_JOINTS:
        spec.joint(name).armature = armature
    return spec


@functools.cache
def servo_gains(
    urdf_path: str, armature: float, arm_hz: float, base_hz: float, zeta: float
) -> tuple[Array, Array, Array]:
    """``(kp, kv, M_diag)`` (9,) in `U_JOINTS` order from the joint-space inertia at the nominal
    posture (the robot alone: the object is not part of its tree)."""
    model = robot_spec(urdf_path, armature).compile()
    data = mujoco.MjData(model)
    for name, q in zip(ARM_JOINTS, Q_ARM_NOMINAL, strict=True):
        data.qpos[model.joint(name).qposadr[0]] = q
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    dofs = [int(model.joint(name).dofadr[0]) for name in U_JOINTS]
    m_diag = np.diag(M)[dofs].copy()
    omega = np.array([2 * math.pi * arm_hz] * N_ARM + [2 * math.pi * base_hz] * 3)
    kp = m_diag * omega**2
    kv = 2.0 * zeta * m_diag * omega
    return kp, kv, m_diag


def add_robot(
    spec: mujoco.MjSpec, drive: DriveParams | None = None, urdf_path: str | None = None
) -> None:
    """Attach the MMO-700 (packaged URDF unless `urdf_path`) to the scene `spec`, with a servo
    actuator ``servo_<joint>`` per joint (see the module docstring).

    The robot's names are the URDF's with `ROBOT_PREFIX`: ``robot/base_x_joint``, ``robot/ee_link``
    (`mj_name`).
    The floor is retyped ``CONTACT_FLOOR`` so that robot geoms do not collide with it.
    """
    drive = drive or DriveParams()
    path = str(urdf_path or URDF_PATH)
    floor = spec.geom(FLOOR_NAME)
    if floor is not None:
        floor.contype, floor.conaffinity = CONTACT_FLOOR, CONTACT_OBJECT
    robot = robot_spec(path, drive.armature)
    kp, kv, _ = servo_gains(
        path, drive.armature, drive.arm_bandwidth_hz, drive.base_bandwidth_hz, drive.damping_ratio
    )
    frame = spec.worldbody.add_frame()
    spec.attach(robot, frame=frame, prefix=ROBOT_PREFIX)
    for j, name in enumerate(U_JOINTS):
        act = spec.add_actuator()
        act.name = SERVO_PREFIX + name
        act.target = ROBOT_PREFIX + name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm[0] = kp[j]
        act.biasprm[0], act.biasprm[1], act.biasprm[2] = 0.0, -kp[j], -kv[j]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def mj_name(name: str) -> str:
    """The MuJoCo name of the robot's joint/body/geom `name` (URDF name) in a scene."""
    return ROBOT_PREFIX + name
