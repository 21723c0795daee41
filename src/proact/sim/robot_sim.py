r"""The MMO-700 in the MuJoCo world: velocity-commanded joints with the lag and acceleration limits
of a UR10e and an omnidirectional base.

`add_robot` attaches the packaged URDF (``proact.robot``) to a scene spec
(`proact.sim.scene.build_scene_spec`): all nine joints (planar base x, y, yaw and the six UR10e
joints), the link masses, the collision primitives, under the name prefix ``robot/``
(`mj_name`); `SimRobot` drives it.

**What a velocity command does.** A real UR10e (``speedj``) and the MPO-700's omnidirectional
drive do not jump to a commanded velocity: their controllers ramp towards it. Per component
:math:`i` of :math:`u = (\dot q_{1..6}, v_x, v_y, \omega_z)` (base velocity in the base frame),
the drive's reference velocity :math:`r` follows the (speed-clipped) command with a first-order
lag and an acceleration limit, updated at the control rate (500 Hz, the UR10e's):

.. math:: \Delta r_i = \mathrm{clip}\big((u_i - r_i)(1 - e^{-\Delta t/\tau_i}),\;
          \pm a_{\max,i}\Delta t\big),

with the base's planar acceleration limited by norm, :math:`\lVert(\Delta r_x, \Delta r_y)\rVert
\le a_{\max,xy}\Delta t`. The reference velocity is integrated into a joint-space reference
trajectory :math:`(q^{ref}, \dot q^{ref}, \ddot q^{ref})` (base: the body velocity rotated into the
world by the reference yaw), and every joint tracks it with a stiff servo, a MuJoCo ``general``
actuator with affine bias,

.. math:: \tau_j = k_{p,j}(q^{ref}_j - q_j) + k_{v,j}(\dot q^{ref}_j - \dot q_j)
          + M_{jj}\,\ddot q^{ref}_j,

saturated at the URDF effort limits (UR10e 330/330/150/56/56/56 N·m; base 1000 N, 1000 N·m).
:math:`k_p = M_{jj}\omega^2`, :math:`k_v = 2\zeta M_{jj}\omega` with :math:`M_{jj}` the joint-space
inertia at the nominal posture, servo bandwidth :math:`\omega` (``DriveParams``) and
:math:`\zeta = 1`. The servo is stiff, so the joints move as the reference does (checked in the
tests); what the controller sees is the documented lag and acceleration limit. The reference is
kept within ``tracking_leash`` of the measured joint (a bounded following error, as a real drive's
anti-windup does), so a blocked robot does not build up an unbounded push.

**Gravity.** The arm bodies carry MuJoCo gravity compensation (``gravcomp = 1``), as the UR
controller compensates its own weight with its dynamic model; the servo holds whatever the arm
carries beyond that (the object's share of weight). The base joints are horizontal, so gravity
does no work on them; its vertical load goes into the joint constraints.

**Contacts.** Robot geoms collide with the walls only (contact type ``CONTACT_ROBOT``, affinity
``CONTACT_STATIC``): not with the object (the suction cup touches it through `proact.sim.grasp`),
not with themselves, and not with the floor (the floor is retyped ``CONTACT_FLOOR``, which the
object still collides with). `SimRobot.wall_contacts` reports robot-wall contacts
(`SimRobot.wall_contact_points` with the wall and the contact point, and `SimRobot.geom_part` says
whether a geom belongs to the ``base``, which the arm joints do not move — platform, cabinet, the
UR10e's base — or to the ``arm``, the links below the first arm joint and the gripper);
`SimRobot.gate_wall_contacts` keeps contact bits only on geoms near a wall (the physics is the same,
the narrow phase far from walls is skipped).

Parameter sources (the assumptions are marked; see ``docs/simulator.md``):

- UR10e speed limits 120°/s (pan, lift), 180°/s (elbow, wrists) and effort limits from the URDF
  (``docs/robot.md``); lag :math:`\tau` = 30 ms and acceleration limits 10/10/15/25/25/25 rad/s²
  are assumptions in the range of the UR e-Series' ``speedj`` behaviour (UR publishes no joint
  acceleration limit); armature 0.1 kg m² per joint as in MuJoCo Menagerie's UR10e model; servo
  25 Hz (joint stiffness 1e5 N·m/rad at the shoulder to 2.6e3 at wrist 3, of the order of a
  harmonic drive's compliance; stable with MuJoCo's explicit actuator damping at 1 ms).
- Base: speed limits 0.8 m/s per axis and 1.5 rad/s (the paper, §V, and the URDF); lag 80 ms
  (the drive modules must swivel their wheels) and acceleration limits 1.0 m/s², 2.0 rad/s² are
  assumptions; Neobotix's own navigation configuration for the MPO-700 (``neo_mpo_700-2``,
  ``navigation.yaml``) plans with 0.25 m/s² and 0.8 rad/s², a comfort setting below the hardware.
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.rates import CONTROL_DT
from proact.robot.model import (
    ARM_JOINTS,
    BASE_JOINTS,
    EE_FRAME,
    N_ARM,
    N_U,
    Q_ARM_NOMINAL,
    URDF_PATH,
)
from proact.sim.scene import CONTACT_OBJECT, CONTACT_STATIC, FLOOR_NAME

__all__ = [
    "BASE_BODY",
    "CONTACT_FLOOR",
    "CONTACT_ROBOT",
    "EE_BODY",
    "ROBOT_PARTS",
    "ROBOT_PREFIX",
    "U_JOINTS",
    "DriveParams",
    "SimRobot",
    "WallProximity",
    "add_robot",
    "mj_name",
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
                raise ValueError(
                    f"DriveParams.{name}: expected {n} positive finite numbers, got {values}"
                )
            object.__setattr__(self, name, values)
        if self.accel_limit[6] != self.accel_limit[7]:
            raise ValueError(
                "DriveParams.accel_limit: v_x and v_y share one planar limit, "
                f"got {self.accel_limit[6:8]}"
            )
        for name in ("arm_bandwidth_hz", "base_bandwidth_hz", "damping_ratio", "armature"):
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0):
                raise ValueError(
                    f"DriveParams.{name}: expected a positive finite number, got {value!r}"
                )

    def to_dict(self) -> dict[str, Any]:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def _robot_spec(urdf_path: str, armature: float) -> mujoco.MjSpec:
    """The URDF as an MjSpec with PROACT's contact bits, arm gravity compensation and armature."""
    spec = mujoco.MjSpec.from_file(urdf_path)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity = CONTACT_ROBOT, CONTACT_STATIC
    arm_root = spec.body(_ARM_ROOT)
    if arm_root is None:
        raise ValueError(
            f"{urdf_path}: no body {_ARM_ROOT!r} (the UR10e base) in the robot description"
        )
    for body in [arm_root, *arm_root.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
        body.gravcomp = 1.0
    for name in ARM_JOINTS:
        spec.joint(name).armature = armature
    return spec


@functools.cache
def _servo_gains(
    urdf_path: str, armature: float, arm_hz: float, base_hz: float, zeta: float
) -> tuple[Array, Array, Array]:
    """``(kp, kv, M_diag)`` (9,) in `U_JOINTS` order from the joint-space inertia at the nominal
    posture (the robot alone: the object is not part of its tree)."""
    model = _robot_spec(urdf_path, armature).compile()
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
    robot = _robot_spec(path, drive.armature)
    kp, kv, _ = _servo_gains(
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


class WallProximity:
    """Distances (m) from plan-view points to the nearest of fixed wall segments ``(N, 2, 2)``.

    The same geometry as `proact.sim.scene.circle_wall_clearance` with the walls' arrays prepared
    once, for the per-tick checks of the episode (a few µs instead of tens).
    """

    def __init__(self, walls: ArrayLike) -> None:
        seg = np.asarray(walls, dtype=float).reshape(-1, 2, 2)
        self.n = seg.shape[0]
        self._a = seg[:, 0, :]
        self._ab = seg[:, 1, :] - seg[:, 0, :]
        len2 = np.einsum("ij,ij->i", self._ab, self._ab)
        self._inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)
        self._ax, self._ay = self._a[:, 0].copy(), self._a[:, 1].copy()
        self._bx, self._by = self._ab[:, 0].copy(), self._ab[:, 1].copy()
        self._rows = list(
            zip(
                *(
                    v.tolist()
                    for v in (
                        self._a[:, 0],
                        self._a[:, 1],
                        self._ab[:, 0],
                        self._ab[:, 1],
                        self._inv_len2,
                    )
                ),
                strict=True,
            )
        )

    def distances(self, points: ArrayLike) -> Array:
        """Distance of each point ``(K, 2)`` to the nearest wall, (K,) (inf without walls)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if self.n == 0:
            return np.full(p.shape[0], np.inf)
        px = p[:, 0:1] - self._ax  # (K, W); elementwise ops: einsum costs more at this size
        py = p[:, 1:2] - self._ay
        t = (px * self._bx + py * self._by) * self._inv_len2
        np.clip(t, 0.0, 1.0, out=t)
        px -= t * self._bx
        py -= t * self._by
        px *= px
        py *= py
        px += py
        return np.sqrt(px.min(axis=1))

    def distance(self, x: float, y: float) -> float:
        """Distance of one point to the nearest wall (plain floats)."""
        best = math.inf
        for ax, ay, bx, by, inv in self._rows:
            px, py = x - ax, y - ay
            t = (px * bx + py * by) * inv
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            dx, dy = px - t * bx, py - t * by
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
        return math.sqrt(best)

    def touching(
        self, x: float, y: float, radius: float
    ) -> list[tuple[int, float, tuple[float, float]]]:
        """The walls closer than `radius` (m) to the point: ``(segment index, distance, closest
        point on the segment)``, nearest first (empty if none)."""
        hits = []
        r2 = radius * radius
        for i, (ax, ay, bx, by, inv) in enumerate(self._rows):
            px, py = x - ax, y - ay
            t = (px * bx + py * by) * inv
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            dx, dy = px - t * bx, py - t * by
            d2 = dx * dx + dy * dy
            if d2 < r2:
                hits.append((i, math.sqrt(d2), (ax + t * bx, ay + t * by)))
        hits.sort(key=lambda h: (h[1], h[0]))
        return hits


class SimRobot:
    """The robot inside a compiled scene: command intake, the drives' reference, joint readout,
    wall contacts.

    Args:
        model, data: the compiled MuJoCo model (built with `add_robot`) and its data.
        qdot_arm_max: arm speed limits (6,) rad/s (`RobotModel.qdot_arm_max`).
        drive: the drive parameters used in `add_robot`.
        control_dt: the command period (s), 2 ms.
        urdf_path: the description used in `add_robot` (default the packaged one).

    The per-tick methods work on Python floats (numpy's per-call overhead on 9-vectors costs more
    than the arithmetic at 500 Hz).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        qdot_arm_max: ArrayLike,
        drive: DriveParams | None = None,
        control_dt: float = CONTROL_DT,
        urdf_path: str | None = None,
    ) -> None:
        self.model, self.data = model, data
        self.drive = drive or DriveParams()
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise ValueError(f"control_dt: expected a positive period in s, got {control_dt!r}")
        self.control_dt = float(control_dt)
        qpos_adr, dof_adr, act_ids = [], [], []
        for name in U_JOINTS:
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, mj_name(name))
            aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, SERVO_PREFIX + name)
            if jid < 0 or aid < 0:
                raise ValueError(
                    f"model has no robot joint/servo {name!r}: build the scene with add_robot()"
                )
            qpos_adr.append(int(model.jnt_qposadr[jid]))
            dof_adr.append(int(model.jnt_dofadr[jid]))
            act_ids.append(aid)
        self._qpos_idx = np.array(qpos_adr)
        self._dof_idx = np.array(dof_adr)
        self._act_idx = np.array(act_ids)
        # the URDF's joint order is base (x, y, yaw) then arm: one contiguous block in qpos/qvel
        q_lo, v_lo = qpos_adr[6], dof_adr[6]
        if qpos_adr != [q_lo + 3 + i for i in range(6)] + [q_lo, q_lo + 1, q_lo + 2] or dof_adr != [
            v_lo + 3 + i for i in range(6)
        ] + [v_lo, v_lo + 1, v_lo + 2]:
            raise ValueError(
                "robot joints are not one contiguous block (base x, y, yaw, then the arm)"
            )
        self._qpos_block = data.qpos[q_lo : q_lo + N_U]  # views: (x, y, yaw, q_1..q_6)
        self._qvel_block = data.qvel[v_lo : v_lo + N_U]
        self._ctrl_contiguous = act_ids == list(range(act_ids[0], act_ids[0] + N_U))
        self._ctrl_view = (
            data.ctrl[act_ids[0] : act_ids[0] + N_U] if self._ctrl_contiguous else None
        )
        self.base_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY)
        self.ee_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, EE_BODY)
        if self.base_body < 0 or self.ee_body < 0:
            raise ValueError(f"model has no body {BASE_BODY!r} / {EE_BODY!r}")
        self._robot_geom_ids = np.array(
            [g for g in range(model.ngeom) if model.geom_contype[g] & CONTACT_ROBOT]
        )
        self.robot_geoms = frozenset(self._robot_geom_ids.tolist())
        arm_bodies = {
            int(model.jnt_bodyid[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, mj_name(n))])
            for n in ARM_JOINTS
        }
        #: robot geom id -> "base" | "arm" (`ROBOT_PARTS`): "arm" if an arm joint moves its body
        self.geom_part: dict[int, str] = {}
        for g in self.robot_geoms:
            b = int(model.geom_bodyid[g])
            while b > 0 and b not in arm_bodies:
                b = int(model.body_parentid[b])
            self.geom_part[g] = "arm" if b in arm_bodies else "base"
        self._geom_contype = model.geom_contype[self._robot_geom_ids].copy()
        self._geom_conaffinity = model.geom_conaffinity[self._robot_geom_ids].copy()
        self._geom_rbound = model.geom_rbound[self._robot_geom_ids].copy()
        d = self.drive
        _, kv, m_diag = _servo_gains(
            str(urdf_path or URDF_PATH),
            d.armature,
            d.arm_bandwidth_hz,
            d.base_bandwidth_hz,
            d.damping_ratio,
        )
        kp = model.actuator_gainprm[self._act_idx, 0].copy()
        self._kv_over_kp = (kv / kp).tolist()
        self._m_over_kp = (m_diag / kp).tolist()
        arm_max = np.asarray(qdot_arm_max, dtype=float).reshape(-1)
        if arm_max.shape != (N_ARM,) or not np.all(arm_max > 0):
            raise ValueError(f"qdot_arm_max: expected 6 positive speeds (rad/s), got {arm_max}")
        v_xy, w_max = d.base_speed_limit
        self.u_max = np.concatenate([arm_max, [v_xy, v_xy, w_max]])
        self._u_max = self.u_max.tolist()
        self._lag_gain = (1.0 - np.exp(-self.control_dt / np.asarray(d.time_constant))).tolist()
        self._dv_max = (np.asarray(d.accel_limit) * self.control_dt).tolist()
        self._leash = (
            [d.tracking_leash[0]] * N_ARM + [d.tracking_leash[1]] * 2 + [d.tracking_leash[2]]
        )
        jnt_range = np.array(
            [
                model.jnt_range[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, mj_name(n))]
                for n in ARM_JOINTS
            ]
        )
        self._q_arm_lo, self._q_arm_hi = jnt_range[:, 0].tolist(), jnt_range[:, 1].tolist()
        self._u = [0.0] * N_U  # the clipped command
        self.received = [0.0] * N_U  # the command as received (before clipping)
        self._r = [0.0] * N_U  # reference velocity in u coordinates (base: base frame)
        self._q_ref = [0.0] * N_U  # joint-space reference (U_JOINTS order; base: world x, y, yaw)
        self._qd_ref = [0.0] * N_U
        self._qdd_ref = [0.0] * N_U
        self._ctrl0 = [0.0] * N_U
        self.saturated = False
        self.gated_geoms = 0
        self._gate_near: NDArray[np.bool_] | None = None  # the mask last written to the model

    # ----------------------------------------------------------------------------- state

    def place(self, q_arm: ArrayLike, base_pose: ArrayLike) -> None:
        """Put the robot at rest at ``q_arm`` (6,) rad and ``base_pose`` (x, y, yaw); the drives'
        reference starts there with zero velocity. Call `mujoco.mj_forward` afterwards."""
        q = np.concatenate(
            [
                np.asarray(q_arm, dtype=float).reshape(-1),
                np.asarray(base_pose, dtype=float).reshape(-1),
            ]
        )
        if q.shape != (N_U,) or not np.all(np.isfinite(q)):
            raise ValueError(f"place: expected q_arm (6,) and base_pose (3,) finite, got {q}")
        self.data.qpos[self._qpos_idx] = q
        self.data.qvel[self._dof_idx] = 0.0
        self._q_ref = q.tolist()
        self._qd_ref = [0.0] * N_U
        self._qdd_ref = [0.0] * N_U
        self._r = [0.0] * N_U
        self._u = [0.0] * N_U
        self.saturated = False
        self._prepare_servo()
        self.write_servo(self.control_dt)

    def joint_positions(self) -> Array:
        """``(q_1..q_6, x, y, yaw)`` (9,) now (rad, m, rad)."""
        return self.data.qpos[self._qpos_idx]

    def joint_velocities(self) -> Array:
        """``(q̇_1..q̇_6, ẋ, ẏ, ψ̇)`` (9,) now; the base part in the world frame."""
        return self.data.qvel[self._dof_idx]

    def base_twist_body(self) -> tuple[float, float, float]:
        """The base's body velocity ``(v_x, v_y, ω_z)`` now (m/s in the base frame, rad/s)."""
        x_dot, y_dot, yaw_dot = self._qvel_block[:3].tolist()
        yaw = float(self._qpos_block[2])
        c, s = math.cos(yaw), math.sin(yaw)
        return c * x_dot + s * y_dot, -s * x_dot + c * y_dot, yaw_dot

    @property
    def reference_velocity(self) -> Array:
        """The drives' reference velocity (9,) in ``u`` coordinates (base in the base frame)."""
        return np.array(self._r)

    @property
    def reference_position(self) -> Array:
        """The joint-space reference (9,) in `U_JOINTS` order (base: world x, y, yaw)."""
        return np.array(self._q_ref)

    @property
    def command(self) -> Array:
        """The command being executed (9,), after clipping to the speed limits."""
        return np.array(self._u)

    # ----------------------------------------------------------------------------- commands

    def set_command(self, u: ArrayLike) -> bool:
        """Take the velocity command ``u`` (9,) for the next control period; components beyond
        the speed limits are clipped. Returns True if any component was clipped."""
        if isinstance(u, np.ndarray) and u.shape == (N_U,) and u.dtype.kind == "f":
            values = u.tolist()
        else:
            try:
                values = [float(v) for v in np.asarray(u, dtype=float).reshape(-1)]
            except (TypeError, ValueError):
                raise ValueError(f"u: expected 9 numbers, got {u!r}") from None
            if len(values) != N_U or np.ndim(u) != 1:
                raise ValueError(
                    "u: expected shape (9,) = [qdot_1..qdot_6, v_x, v_y, omega_z], "
                    f"got {np.shape(u)}"
                )
        out = []
        clipped = False
        for v, vmax in zip(values, self._u_max, strict=True):
            if v > vmax:
                v, clipped = vmax, True
            elif v < -vmax:
                v, clipped = -vmax, True
            elif v != v:  # NaN (an infinite value was clipped above; reject it too)
                raise ValueError(f"u: non-finite command {values}")
            out.append(v)
        if clipped and not all(math.isfinite(v) for v in values):
            raise ValueError(f"u: non-finite command {values}")
        self._u = out
        self.received = values
        self.saturated = clipped
        return clipped

    def advance_reference(self) -> None:
        """One control period of the drives' reference: lag, acceleration limit, integration.

        The arm reference is held inside the joint range (a UR10e stops at its limits); the
        reference stays within ``tracking_leash`` of the measured joints.
        """
        dt = self.control_dt
        half = 0.5 * dt
        u, r_old, lag, dv_max = self._u, self._r, self._lag_gain, self._dv_max
        r = []
        for i in range(N_U):
            dv = (u[i] - r_old[i]) * lag[i]
            lim = dv_max[i]
            r.append(r_old[i] + (lim if dv > lim else -lim if dv < -lim else dv))
        dvx, dvy = r[6] - r_old[6], r[7] - r_old[7]
        planar = math.sqrt(dvx * dvx + dvy * dvy)
        if planar > dv_max[6]:  # the base's planar acceleration is limited by norm
            k = dv_max[6] / planar
            r[6] = r_old[6] + k * dvx
            r[7] = r_old[7] + k * dvy
        qd_old, q_ref = self._qd_ref, self._q_ref
        # base: body velocity rotated into the world at the mid-step reference yaw
        yaw_mid = q_ref[8] + half * r[8]
        c, s = math.cos(yaw_mid), math.sin(yaw_mid)
        qd = [*r[:N_ARM], c * r[6] - s * r[7], s * r[6] + c * r[7], r[8]]
        qb = self._qpos_block.tolist()  # measured (x, y, yaw, q_1..q_6)
        q = qb[3:] + qb[:3]
        lo, hi, leash = self._q_arm_lo, self._q_arm_hi, self._leash
        for i in range(N_U):
            # arm: trapezoidal integration, held inside the joint range; base: rectangle rule
            if i < N_ARM:
                x = q_ref[i] + (qd_old[i] + qd[i]) * half
                if x < lo[i] or x > hi[i]:
                    x = lo[i] if x < lo[i] else hi[i]
                    r[i] = qd[i] = 0.0
            else:
                x = q_ref[i] + qd[i] * dt
            e = leash[i]  # bounded following error
            q_ref[i] = q[i] + e if x > q[i] + e else q[i] - e if x < q[i] - e else x
        self._r = r
        inv_dt = 1.0 / dt
        self._qdd_ref = [(qd[i] - qd_old[i]) * inv_dt for i in range(N_U)]
        self._qd_ref = qd
        self._prepare_servo()

    def _prepare_servo(self) -> None:
        # ctrl(t + since) = q_ref(t + dt) + q̇_ref (since - dt) + (k_v/k_p) q̇_ref + (M/k_p) q̈_ref
        q, qd, qdd = self._q_ref, self._qd_ref, self._qdd_ref
        kvkp, mkp, dt = self._kv_over_kp, self._m_over_kp, self.control_dt
        self._ctrl0 = [q[i] + (kvkp[i] - dt) * qd[i] + mkp[i] * qdd[i] for i in range(N_U)]

    def write_servo(self, since_tick: float) -> None:
        """Servo targets for a physics step `since_tick` s after the start of the control period
        (the affine actuators then apply the servo law of the module docstring)."""
        c0, qd = self._ctrl0, self._qd_ref
        ctrl = [c0[i] + qd[i] * since_tick for i in range(N_U)]
        if self._ctrl_view is not None:
            self._ctrl_view[:] = ctrl
        else:
            self.data.ctrl[self._act_idx] = ctrl

    # ----------------------------------------------------------------------------- contacts

    def gate_wall_contacts(self, walls: WallProximity, margin: float) -> int:
        """Enable wall contacts only for robot geoms whose bounding sphere comes within `margin`
        (m) of a wall segment (plan view); returns how many are enabled.

        The narrow phase of a robot geom against a room-sized wall box costs microseconds even
        when they are metres apart (the walls' bounding spheres contain the robot); contacts of a
        geom farther than its bounding radius plus `margin` from every wall cannot occur before
        the next gating, so the physics is unchanged. Call it often enough that no geom moves
        `margin` in between.
        """
        centres = self.data.geom_xpos[self._robot_geom_ids, :2]
        near = walls.distances(centres) - self._geom_rbound < margin
        if self._gate_near is None or not np.array_equal(near, self._gate_near):
            # the model's flags change only where the gating does (it alone writes them)
            m = self.model
            m.geom_contype[self._robot_geom_ids] = np.where(near, self._geom_contype, 0)
            m.geom_conaffinity[self._robot_geom_ids] = np.where(near, self._geom_conaffinity, 0)
            self._gate_near = near
            self.gated_geoms = int(near.sum())
        return self.gated_geoms

    def wall_contacts(self, wall_geoms: frozenset[int]) -> list[str]:
        """Names of robot geoms touching a wall in the last physics step (empty if none)."""
        d = self.data
        if d.ncon == 0:
            return []
        hits = []
        robot = self.robot_geoms
        for g1, g2 in d.contact.geom[: d.ncon].tolist():
            if g1 in robot and g2 in wall_geoms:
                hits.append(mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g1))
            elif g2 in robot and g1 in wall_geoms:
                hits.append(mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, g2))
        return hits

    def wall_contact_points(
        self, wall_geoms: frozenset[int] | dict[int, int]
    ) -> list[tuple[int, int, tuple[float, float, float]]]:
        """Robot-wall contacts of the last physics step: ``(robot geom id, wall geom id, contact
        point)`` per MuJoCo contact, the point in world coordinates (m); `geom_part` maps the
        robot geom to base or arm."""
        d = self.data
        n = d.ncon
        if n == 0:
            return []
        out = []
        robot = self.robot_geoms
        for k, (g1, g2) in enumerate(d.contact.geom[:n].tolist()):
            if g1 in robot and g2 in wall_geoms:
                g, w = g1, g2
            elif g2 in robot and g1 in wall_geoms:
                g, w = g2, g1
            else:
                continue
            x, y, z = d.contact.pos[k].tolist()
            out.append((g, w, (x, y, z)))
        return out
