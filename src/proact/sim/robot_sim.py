r"""The MMO-700 in the MuJoCo world: velocity-commanded joints with the lag and acceleration limits
of a UR10e and an omnidirectional base.

`add_robot` attaches the packaged URDF (``proact.robot``) to a scene spec
(`proact.sim.scene.build_scene_spec`): all nine joints (planar base x, y, yaw and the six UR10e
joints), the link masses, the collision primitives, under the name prefix ``robot/``
(`mj_name`); `SimRobot` drives it. The model building lives in `proact.sim.robot_spec`, the wall
distances in `proact.sim.wall_proximity`; this module re-exports their public names.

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

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from proact.rates import CONTROL_DT
from proact.robot.urdf import ARM_JOINTS, N_ARM, N_U, URDF_PATH
from proact.sim.robot_spec import (
    BASE_BODY,
    CONTACT_ROBOT,
    EE_BODY,
    SERVO_PREFIX,
    U_JOINTS,
    DriveParams,
    mj_name,
    servo_gains,
)
from proact.sim.wall_proximity import WallProximity

__all__ = ["SimRobot"]

Array = NDArray[np.float64]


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
        _, kv, m_diag = servo_gains(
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
