r"""Kinematics of the MMO-700 (omnidirectional base + UR10e + VG10 suction cup) with Pinocchio.

The packaged URDF (``description/mmo700_ur10e.urdf``) is parsed once per process. The model's
configuration is :math:`q = (x, y, \psi, q_1, \dots, q_6)`: the base pose in the world (m, m,
rad), then the six arm joints (rad). Its velocity has the same layout, with the base part
:math:`(\dot x, \dot y, \dot\psi)` in the **world** frame.

The controller's command is :math:`u = (\dot q_1, \dots, \dot q_6, v_x, v_y, \omega_z)` with the
base velocity in the **base** frame (``docs/conventions.md``). :meth:`RobotModel.kinematics`
returns :math:`J \in \mathbb{R}^{6\times 9}` with

.. math:: \xi^{ee} = J\,u, \qquad \xi^{ee} = (T^{-1}\dot T)^\vee = (v, \omega)

the end-effector **body** twist (linear, angular) in ``ee`` coordinates. Pinocchio's LOCAL frame
Jacobian :math:`J_L` gives the arm columns directly; its base columns act on world-frame
velocities, so the translational ones are post-multiplied by the base→world rotation
:math:`R(\psi)`: :math:`J_{[v_x, v_y]} = J_{L,[\dot x, \dot y]}\,R(\psi)`, and
:math:`\omega_z = \dot\psi`. (Equivalently the base columns are :math:`\mathrm{Ad}(T_{ee}^{base})`
applied to the base's body twists, so :math:`J` does not depend on the base pose at all.)

**Capsules** (`Capsules`) are robot parts as segments fixed in a joint's frame with a radius,
for the QP's wall rows beyond the base footprint (`proact.control.obstacles.CapsuleObstacles`):
the arm's collision geometry (`RobotModel.arm_capsules`, each URDF collision primitive of
`ARM_WALL_COLLISIONS` inside its bounding capsule) and whatever the EE carries
(`RobotModel.ee_capsules`). :meth:`RobotModel.capsule_kinematics` gives their end points in the
world and the planar Jacobians :math:`J_P \in \mathbb{R}^{2\times 9}`,
:math:`\dot p^{xy}_P = J_P u`: for a point at :math:`r = R_{world,j}\,p_j` from joint
:math:`j`'s origin (world axes),
:math:`v_P = v_j + \omega_j \times r = (J^{lwa}_{v} - [r]_\times J^{lwa}_{\omega})\,\dot q` with
Pinocchio's LOCAL_WORLD_ALIGNED joint Jacobian, mapped to :math:`u` by the same base-velocity
map as the EE Jacobian, first two rows kept. (Computed as :math:`v_O + \omega \times p` from the
world-frame joint Jacobian of the EE Jacobian's forward pass, the same velocity:
`_capsule_points`.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from proact.geometry.lie import planar_pose_matrix
from proact.robot.capsules import CapsuleKinematics, Capsules, _readonly
from proact.robot.urdf import (
    ARM_JOINTS,
    N_ARM,
    N_U,
    URDF_PATH,
    _load,
)

__all__ = [
    "Q_ARM_NOMINAL",
    "RobotModel",
    "RobotState",
]

Array = NDArray[np.float64]

#: Nominal carrying posture (rad), the QP's posture target: the ee sits at (1.00, 0.00, 0.95) m in
#: the base frame, 0.5 m ahead of the base's front edge, the cup facing forward horizontally
#: (ee z = base x, ee y = up), elbow up, all singular values of the arm Jacobian >= 0.32 (see
#: docs/robot.md; found by least squares on this model, rounded; checked in the tests).
Q_ARM_NOMINAL = (1.277, -1.202, 2.105, -0.903, 1.277, 0.0)


def _vector(name: str, value: ArrayLike, n: int) -> Array:
    arr = np.array(value, dtype=float).reshape(-1) if np.ndim(value) <= 1 else None
    if arr is None or arr.shape != (n,):
        raise ValueError(f"{name}: expected a vector of {n} numbers, got shape {np.shape(value)}")
    # a finite sum means finite entries; only a non-finite one (or an overflow) needs the full look
    if not math.isfinite(sum(arr.tolist())) and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains non-finite values {arr}")
    return arr


@dataclass(frozen=True, eq=False)
class RobotState:
    """Arm joint positions ``q_arm`` (6,) [rad] and base pose ``base_pose`` = (x, y, yaw) in the
    world [m, m, rad]. Stored as read-only float copies."""

    q_arm: Array
    base_pose: Array

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_arm", _readonly(_vector("q_arm", self.q_arm, N_ARM)))
        object.__setattr__(self, "base_pose", _readonly(_vector("base_pose", self.base_pose, 3)))


#: A joint placement in `_placements` order: its rotation column by column, then its translation.
_PLACEMENT = 12


def _live_views(model: pin.Model, data: pin.Data) -> tuple[Array | None, Array | None]:
    """Live read-only views of a forward pass's results in `data`, or None where this Pinocchio does
    not keep them so: the joint placements ``data.oMi`` as (njoints, 12) (`_PLACEMENT` per joint;
    one array of (rotation, column-major; translation) records, checked on the addresses) and the
    world-frame joint Jacobian ``data.J``. Both checked on the values of a forward pass."""
    J: Array | None = data.J
    first = data.oMi[0].rotation
    base = first.__array_interface__["data"][0]
    size = _PLACEMENT * first.itemsize
    placements: Array | None = np.lib.stride_tricks.as_strided(
        first, shape=(model.njoints, _PLACEMENT), strides=(size, 8), writeable=False
    )
    for j in range(model.njoints):
        R, t = data.oMi[j].rotation, data.oMi[j].translation
        if (
            R.dtype != np.float64
            or R.strides != (8, 24)
            or t.strides != (8,)
            or R.__array_interface__["data"][0] != base + size * j
            or t.__array_interface__["data"][0] != base + size * j + 9 * 8
        ):
            placements = None
            break
    # a configuration moving every joint
    pin.computeJointJacobians(model, data, np.linspace(0.3, 1.1, model.nq))
    if placements is not None and not np.array_equal(
        placements, _placement_copy(data, model.njoints)
    ):
        placements = None
    if not (isinstance(J, np.ndarray) and np.array_equal(J, data.J) and np.any(J)):
        J = None
    return placements, J


def _placement_copy(data: pin.Data, njoints: int) -> Array:
    """``data.oMi`` as (njoints, 12), read joint by joint (where `_live_views` finds no view)."""
    return np.array(
        [
            np.concatenate((data.oMi[j].rotation.ravel(order="F"), data.oMi[j].translation))
            for j in range(njoints)
        ]
    )


class _ResolvedCapsules:
    """`Capsules` resolved against a model for the per-tick kinematics
    (`RobotModel._capsule_points`).

    End points are taken capsule by capsule: e = 2c is capsule c's start, 2c + 1 its end. A point
    p = R_j o + t_j fixed at o in joint j's frame is linear in the joint placements, and so are
    the rows L(p) (2, 6) of its planar velocity v_P = v_O + ω × p (world frame, v_O the joint
    twists' velocity at the world origin): x row [1, 0, 0, 0, z, -y], y row [0, 1, 0, -z, 0, x].
    So one product of `map` with the placements (njoints x 12, `_live_views`) gives every
    point (2m, 3) and L (4m, 6); the planar Jacobians are L times the world-frame joint Jacobian
    in u, where `mask` keeps only the columns of the joints that move each point. The buffers are
    rewritten by every call.
    """

    def __init__(self, model: pin.Model, capsules: Capsules, u_pattern: NDArray[np.bool_]) -> None:
        ids = []
        for name in capsules.joints:
            if not model.existJointName(name):
                raise ValueError(f"Capsules: no joint {name!r} in the robot model")
            ids.append(model.getJointId(name))
        self.capsules = capsules
        self.m = m = len(capsules)
        n_e = 2 * m
        joints = np.repeat(ids, 2)
        offsets = np.stack((capsules.start, capsules.end), axis=1).reshape(n_e, 3)
        # position[e, i] = Σ_k R_j[i, k] o_k + t_j[i], R_j[i, k] at 3k + i and t_j[i] at 9 + i of
        # joint j's record
        position = np.zeros((n_e, 3, model.njoints, _PLACEMENT))
        for e, (j, o) in enumerate(zip(joints.tolist(), offsets, strict=True)):
            for i in range(3):
                position[e, i, j, i:9:3] = o
                position[e, i, j, 9 + i] = 1.0
        position = position.reshape(3 * n_e, -1)
        x, y, z = position[0::3], position[1::3], position[2::3]
        lever = np.zeros((n_e, 2, 6, position.shape[1]))
        lever[:, 0, 4], lever[:, 0, 5], lever[:, 1, 3], lever[:, 1, 5] = z, -y, -z, x
        self.map = np.vstack(
            (position, lever.reshape(-1, position.shape[1]))
        )  # (3·2m + 4m·6, njoints·12)
        constant = np.zeros((n_e, 2, 6))
        constant[:, 0, 0] = constant[:, 1, 1] = 1.0
        self.constant = np.concatenate((np.zeros(3 * n_e), constant.ravel()))
        self.values = np.empty(self.map.shape[0])
        self.position = self.values[: 3 * n_e].reshape(n_e, 3)
        self.lever = self.values[3 * n_e :].reshape(2 * n_e, 6)
        # the u columns that move each point: those of the joints supporting its joint (the base's
        # always)
        mask = np.zeros((n_e, 2, N_U))
        for e, j in enumerate(joints.tolist()):
            support = np.zeros(model.nv, dtype=bool)
            for k in list(model.supports[j])[1:]:
                support[model.idx_vs[k] : model.idx_vs[k] + model.nvs[k]] = True
            moved = u_pattern[support].any(axis=0)
            if np.any(moved & u_pattern[~support].any(axis=0)):
                raise ValueError(
                    f"Capsules: a command component moves joint {model.names[j]!r} only in part"
                )
            mask[e] = moved
        self.mask = mask.reshape(2 * n_e, N_U)
        self.jacobian = np.empty((2 * n_e, N_U))


def _se2_step(base_pose: Array, v_x: float, v_y: float, omega: float, dt: float) -> Array:
    r"""Base pose after moving for ``dt`` s at the constant base-frame velocity (v_x, v_y, ω):
    the SE(2) exponential, :math:`p^+ = p + R(\psi)\,V(\omega\Delta t)\,(v_x, v_y)\Delta t`."""
    x, y, yaw = base_pose
    dtheta = omega * dt
    if abs(dtheta) < 1e-6:  # series of sin(θ)/θ and (1 - cos θ)/θ
        a, b = 1.0 - dtheta**2 / 6.0, dtheta / 2.0 - dtheta**3 / 24.0
    else:
        a, b = math.sin(dtheta) / dtheta, (1.0 - math.cos(dtheta)) / dtheta
    dx_base = (a * v_x - b * v_y) * dt
    dy_base = (b * v_x + a * v_y) * dt
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + c * dx_base - s * dy_base, y + s * dx_base + c * dy_base, yaw + dtheta])


class RobotModel:
    """The MMO-700's kinematics: end-effector pose and the whole-body Jacobian for ``u``.

    ``urdf_path`` defaults to the packaged description; each path is parsed once per process and
    shared, while every instance has its own Pinocchio ``Data`` (instances are not thread-safe).
    """

    ARM_JOINTS = ARM_JOINTS
    n_arm = N_ARM
    n_u = N_U

    def __init__(self, urdf_path: str | Path | None = None) -> None:
        self._urdf_path = Path(urdf_path) if urdf_path is not None else URDF_PATH
        self._desc = _load(str(self._urdf_path.resolve()))
        self._model = self._desc.model
        self._data = self._model.createData()
        self._q = np.zeros(N_U)
        # Pinocchio velocity (ẋ, ẏ, ψ̇, q̇_arm) = M u; the base-rotation entries are set per call.
        self._u_from_v = np.zeros((N_U, N_U))
        self._u_from_v[3:, :N_ARM] = np.eye(N_ARM)
        self._u_from_v[2, 8] = 1.0
        # which Pinocchio velocity components each u component drives (the yaw-dependent entries
        # too)
        self._u_pattern = self._u_from_v != 0.0
        self._u_pattern[:2, 6:8] = True
        self._q_arm_nominal = _readonly(np.array(Q_ARM_NOMINAL))
        # live views of the forward pass's results (the capsules' kinematics read them,
        # `_capsule_points`)
        self._placements, self._J_world = _live_views(self._model, self._data)

    # --- constants from the URDF ------------------------------------------------------------------
    @property
    def urdf_path(self) -> Path:
        return self._urdf_path

    @property
    def q_arm_lower(self) -> Array:
        """Arm joint position lower limits (6,) [rad]."""
        return self._desc.q_arm_lower

    @property
    def q_arm_upper(self) -> Array:
        """Arm joint position upper limits (6,) [rad]."""
        return self._desc.q_arm_upper

    @property
    def qdot_arm_max(self) -> Array:
        """Arm joint speed limits (6,) [rad/s]."""
        return self._desc.qdot_arm_max

    @property
    def footprint_base(self) -> Array:
        """The base outline (N, 2) in the base frame [m], counter-clockwise."""
        return self._desc.footprint_base

    @property
    def T_tool0_ee(self) -> Array:
        """The suction-cup offset: the ``ee`` frame in ``tool0`` (4, 4)."""
        return self._desc.T_tool0_ee

    @property
    def q_arm_nominal(self) -> Array:
        """The nominal carrying posture (6,) [rad], the QP's posture target."""
        return self._q_arm_nominal

    @property
    def arm_capsules(self) -> Capsules:
        """The bounding capsules of the arm's collisions `ARM_WALL_COLLISIONS` (joint frames, m)."""
        return self._desc.arm_capsules

    @property
    def ee_joint(self) -> str:
        """The joint the ``ee`` frame is fixed to (what the EE carries moves with it)."""
        return self._model.names[self._model.frames[self._desc.ee_frame].parentJoint]

    def ee_capsules(
        self, names: tuple[str, ...], start_ee: ArrayLike, end_ee: ArrayLike, radius: ArrayLike
    ) -> Capsules:
        """Capsules given in ``ee`` coordinates (m), e.g. the carried object's edges, fixed to the
        EE's joint."""
        start = np.asarray(start_ee, dtype=float).reshape(-1, 3)
        end = np.asarray(end_ee, dtype=float).reshape(-1, 3)
        T = self._desc.T_joint_ee
        R, t = T[:3, :3], T[:3, 3]
        return Capsules(
            tuple(names),
            (self.ee_joint,) * len(names),
            start @ R.T + t,
            end @ R.T + t,
            np.asarray(radius, dtype=float),
        )

    # --- kinematics -------------------------------------------------------------------------------
    def _set_q(self, q_arm: ArrayLike, base_pose: ArrayLike) -> Array:
        # Explicit shape check: numpy would broadcast a scalar or a (1,) array silently.
        if np.shape(q_arm) != (N_ARM,) or np.shape(base_pose) != (3,):
            raise ValueError(
                "q_arm must have shape (6,) and base_pose (3,), got "
                f"{np.shape(q_arm)} and {np.shape(base_pose)}"
            )
        q = self._q
        q[:3] = base_pose
        q[3:] = q_arm
        if not math.isfinite(q.sum()):  # NaN and inf propagate through the sum
            raise ValueError(f"non-finite configuration: q_arm={q[3:]}, base_pose={q[:3]}")
        return q

    def kinematics(self, q_arm: ArrayLike, base_pose: ArrayLike) -> tuple[Array, Array]:
        r"""``(T_world_ee (4, 4), J (6, 9))`` for arm joints ``q_arm`` [rad] and ``base_pose``
        (x, y, yaw) [m, m, rad], in one forward pass.

        ``J`` maps :math:`u = (\dot q_{1..6}, v_x, v_y, \omega_z)` (rad/s; m/s in the base frame;
        rad/s) to the ee body twist (linear m/s, angular rad/s) in ee coordinates.
        """
        q = self._set_q(q_arm, base_pose)
        model, data, desc = self._model, self._data, self._desc
        pin.computeJointJacobians(model, data, q)  # also the forward kinematics (data.oMi)
        J_local = pin.getFrameJacobian(model, data, desc.ee_frame, pin.LOCAL)
        T_world_ee = pin.updateFramePlacement(model, data, desc.ee_frame).homogeneous
        # J = J_local @ M: M moves the arm columns first and turns the base columns by R(ψ)
        # (one matmul is several times faster than assembling columns in numpy).
        return T_world_ee, J_local @ self._base_map(q[2])

    def _base_map(self, yaw: float) -> Array:
        """M with Pinocchio's velocity (ẋ, ẏ, ψ̇, q̇_arm) = M u at base yaw `yaw` (rewritten in
        place)."""
        c, s = math.cos(yaw), math.sin(yaw)
        M = self._u_from_v
        M[0, 6] = c  # v_x along base x = (cos ψ, sin ψ) in the world
        M[1, 6] = s
        M[0, 7] = -s  # v_y along base y = (-sin ψ, cos ψ)
        M[1, 7] = c
        return M

    def capsule_kinematics(
        self, capsules: Capsules, q_arm: ArrayLike, base_pose: ArrayLike
    ) -> CapsuleKinematics:
        r"""World end points and planar Jacobians (u ↦ ṗ_xy) of `capsules` for arm joints `q_arm`
        [rad] and `base_pose` (x, y, yaw) [m, m, rad] (see the module docstring)."""
        if not isinstance(capsules, Capsules):
            raise ValueError(f"capsules: expected Capsules, got {type(capsules).__name__}")
        resolved = self._resolve_capsules(capsules)
        q = self._set_q(q_arm, base_pose)
        pin.computeJointJacobians(self._model, self._data, q)
        self._base_map(q[2])
        return self._capsule_kinematics(resolved)

    def _resolve_capsules(self, capsules: Capsules) -> _ResolvedCapsules:
        """`capsules` prepared for `_capsule_points` (joint names checked; once per set)."""
        return _ResolvedCapsules(self._model, capsules, self._u_pattern)

    def _capsule_kinematics(self, resolved: _ResolvedCapsules) -> CapsuleKinematics:
        """`capsule_kinematics` from the joint placements and Jacobians already in this model's
        data, and the base map M of the same configuration (after `kinematics` or `_jacobian`)."""
        position, J = self._capsule_points(resolved)
        return CapsuleKinematics(
            position[0::2].copy(), position[1::2].copy(), J[:, :2].copy(), J[:, 2:].copy()
        )

    def _capsule_points(self, resolved: _ResolvedCapsules) -> tuple[Array, Array]:
        r"""All capsule end points, capsule by capsule (start, end): world positions (2m, 3) and
        planar Jacobians in u (m, 4, 9), rows (start x, start y, end x, end y) per capsule.

        From the forward pass already in this model's data (`kinematics` or `_jacobian` at the same
        configuration, which leave the joint placements, the world-frame joint Jacobian and the
        base map M): for a point p (world) on joint j, :math:`J_P = (J_v + L(p) J_\omega)\,M`
        restricted to the columns of the joints that move j, with :math:`L(p)\,\omega` the planar
        part of :math:`\omega \times p` (`_ResolvedCapsules`). Four numpy calls for all points;
        the arrays are `resolved`'s buffers, rewritten by the next call.
        """
        placements, J_world = self._placements, self._J_world
        if placements is None:
            placements = _placement_copy(self._data, self._model.njoints)
        if J_world is None:
            J_world = self._data.J
        values = np.dot(resolved.map, placements.ravel(), out=resolved.values)
        values += resolved.constant
        J = np.dot(
            resolved.lever, np.dot(J_world, self._u_from_v), out=resolved.jacobian
        )  # (4m, 9)
        np.multiply(J, resolved.mask, out=J)
        return resolved.position, J.reshape(resolved.m, 4, N_U)

    def _jacobian(self, q_arm: Array, base_pose: Array) -> Array:
        """The ``J`` of :meth:`kinematics` for float arrays (6,) and (3,) already checked to be
        finite with a finite sum (the 500 Hz tick's fast path): no checks, no ee pose."""
        q = self._q
        q[:3] = base_pose
        q[3:] = q_arm
        model, data = self._model, self._data
        pin.computeJointJacobians(model, data, q)
        J_local = pin.getFrameJacobian(model, data, self._desc.ee_frame, pin.LOCAL)
        return J_local @ self._base_map(q[2])

    def ee_pose(self, q_arm: ArrayLike, base_pose: ArrayLike) -> Array:
        """``T_world_ee`` (4, 4) for arm joints ``q_arm`` [rad] and ``base_pose`` (x, y, yaw)."""
        q = self._set_q(q_arm, base_pose)
        pin.forwardKinematics(self._model, self._data, q)
        return pin.updateFramePlacement(self._model, self._data, self._desc.ee_frame).homogeneous

    def arm_jacobian(self, q_arm: ArrayLike) -> Array:
        """The arm block ``J[:, :6]`` (6, 6) of :meth:`kinematics` (independent of the base
        pose)."""
        return self.kinematics(q_arm, (0.0, 0.0, 0.0))[1][:, :N_ARM]

    @staticmethod
    def base_matrix(base_pose: ArrayLike) -> Array:
        """``T_world_base`` (4, 4) for ``base_pose`` = (x, y, yaw) [m, m, rad]; the base frame is
        on the floor (z = 0) under the base centre."""
        x, y, yaw = _vector("base_pose", base_pose, 3)
        return planar_pose_matrix(x, y, yaw)

    @staticmethod
    def integrate(state: RobotState, u: ArrayLike, dt: float) -> RobotState:
        r"""The state after applying the command ``u`` (9,) for ``dt`` seconds.

        Arm: :math:`q^+ = q + \dot q\,\Delta t`. Base: the body velocity (v_x, v_y, ω_z) in the
        base frame held constant over the step (exact SE(2) exponential), so the translation is
        rotated into the world along the way. No limits are applied.
        """
        u_arr = _vector("u", u, N_U)
        if not (math.isfinite(dt) and dt >= 0.0):
            raise ValueError(f"dt: expected a finite non-negative duration in s, got {dt}")
        q_arm = state.q_arm + u_arr[:N_ARM] * dt
        base_pose = _se2_step(state.base_pose, u_arr[6], u_arr[7], u_arr[8], dt)
        return RobotState(q_arm=q_arm, base_pose=base_pose)
