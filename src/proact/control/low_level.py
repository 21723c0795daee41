"""The 500 Hz low-level tick (paper §IV-B): wrench filter → admittance → kinematics → whole-body QP.

One `LowLevelController.tick` call turns the measured EE wrench and the nominal EE twist into the
robot command `u = [q̇_1..q̇_6, v_x, v_y, ω_z]` (base velocity in the base frame).

Walls: the QP keeps the base footprint off them (`proact.control.obstacles.WallObstacles`) and, by
default (`QPParams.obstacle_parts`), the arm's links and the grasped half of the carried object
too (`proact.control.obstacles.CapsuleObstacles`): the arm's capsules come from the robot model,
the object's from `set_carried_object` (the grasp and the box size, given by the caller at the
start of a trial: `proact.control.transport.TransportController.reset`).

Safety contract: `tick` never raises. Non-finite input, a kinematics error, an infeasible QP or a
solver failure all give a zero-velocity command with a `reason`, and the reason is logged (rate
limited, so a persistent fault does not flood the log at 500 Hz).

Speed: the tick checks its inputs once (shapes, and finite with moderate magnitudes, in one pass)
and then calls the admittance's and the robot model's private fast paths, which skip re-checking
what is then known and give the same result as the public, validating entry points
(`AdmittanceLayer.update`, `RobotModel.kinematics`); the QP is always called through
`WholeBodyQP.solve`, whose checks are cheap. Inputs that fail the one-pass check (a wrong shape, a
non-finite or astronomically large value) go the validating way, which names the culprit.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

from proact.control.admittance import AdmittanceLayer, AdmittanceParams
from proact.control.obstacles import CapsuleHalfPlanes, CapsuleObstacles
from proact.control.params import QPParams
from proact.control.qp import WholeBodyQP
from proact.control.qp_terms import QPInputs
from proact.robot.capsules import Capsules
from proact.robot.model import RobotModel

log = logging.getLogger(__name__)

ZERO_U = np.zeros(9)
#: Inputs whose absolute values add up to at most this take the fast path: no check downstream
#: can overflow on them.
_FAST_INPUT_BOUND = 1e300


@dataclass(frozen=True)
class Command:
    """One tick's output. `u` is what the robot must execute; `ok` is False for a safety stop."""

    u: np.ndarray
    ok: bool
    status: str
    reason: str = ""
    alpha: float = 0.0
    twist_ee_target: np.ndarray = field(default_factory=lambda: np.zeros(6))
    compute_time_s: float = 0.0


def _checked_inputs(
    q_arm: np.ndarray, base_pose: np.ndarray, wrench_ee: object, twist_ee_nominal: object
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]] | None:
    """(wrench, nominal, pose) if all four inputs have their shapes and are finite with
    magnitudes adding up to at most `_FAST_INPUT_BOUND`, else None. Never raises."""
    try:
        wrench = np.asarray(wrench_ee, dtype=float)
        nominal = np.asarray(twist_ee_nominal, dtype=float)
    except Exception:  # left to the input-by-input checks, which report it in the right order
        return None
    if not (
        q_arm.shape == (6,)
        and base_pose.shape == (3,)
        and wrench.shape == (6,)
        and nominal.shape == (6,)
    ):
        return None
    x, y, yaw = base_pose.tolist()
    # one pass: NaN and inf make the sum non-finite (the comparison False), and it bounds every
    # magnitude
    size = (
        sum(map(abs, q_arm.tolist()))
        + abs(x)
        + abs(y)
        + abs(yaw)
        + sum(map(abs, wrench.tolist()))
        + sum(map(abs, nominal.tolist()))
    )
    return (wrench, nominal, (x, y, yaw)) if size <= _FAST_INPUT_BOUND else None


#: Name of the carried object's capsule (`grasped_half_capsule`).
OBJECT_CAPSULE_NAME = "object_robot_half"


def grasped_half_capsule(
    T_ee_obj: np.ndarray, object_size: tuple[float, float, float]
) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """The grasped half of a carried box as one capsule in ``ee`` coordinates.

    The box (size ``(a, b, c)`` m along the object's x, y, z, centred on the object frame) is held
    at the grasp `T_ee_obj` (4, 4). Its robot-side half is the half with the EE: x between 0 and
    ``±a/2`` on the EE's side, in plan view a rectangle. The capsule is that rectangle's centre line
    ``(0, 0) → (±a/2, 0)`` with radius ``b/2``, at the grasp's height in the object (the carry
    height; walls are vertical, so only the plan view matters). It contains the rectangle and is
    exact along its two long sides and at the end face's corners; beyond that it adds two
    half-discs of radius b/2: one in front of the end face, where the robot's cup and wrist are,
    and one at x = 0, inside the person's half of the box (when b <= a). One capsule rather than
    the outline's three edges: the per-tick geometry costs per capsule.

    Returns ``(names, start_ee (1, 3), end_ee (1, 3), radius (1,))``. Raises ValueError for a
    non-finite grasp or a non-positive size.
    """
    T = np.asarray(T_ee_obj, dtype=float)
    size = np.asarray(object_size, dtype=float).reshape(-1)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(
            "T_ee_obj: expected a finite (4, 4) transform, got "
            f"{T.tolist() if T.size <= 16 else T.shape}"
        )
    if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size <= 0.0):
        raise ValueError(
            f"object_size: expected three positive box dimensions in m, got {size.tolist()}"
        )
    a, b, c = (float(v) for v in size)
    R, t = T[:3, :3], T[:3, 3]
    ee_in_obj = -R.T @ t  # the EE's position in the object frame
    side = 1.0 if ee_in_obj[0] >= 0.0 else -1.0
    z = min(max(float(ee_in_obj[2]), -0.5 * c), 0.5 * c)
    start_obj = np.array([[0.0, 0.0, z]])
    end_obj = np.array([[side * 0.5 * a, 0.0, z]])
    return (OBJECT_CAPSULE_NAME,), start_obj @ R.T + t, end_obj @ R.T + t, np.array([0.5 * b])


class _RateLimitedLog:
    """Logs each distinct reason at most once per `period_s` (a fault can persist for many
    ticks)."""

    def __init__(self, period_s: float = 1.0) -> None:
        self.period_s = period_s
        self._last: dict[str, float] = {}

    def warn(self, reason: str) -> None:
        now = time.monotonic()
        key = reason.split(":", 1)[0]
        if now - self._last.get(key, -math.inf) >= self.period_s:
            self._last[key] = now
            log.warning("zero-velocity command: %s", reason)


class LowLevelController:
    """Admittance layer + whole-body QP at Δt = 2 ms, shared by every controller (paper §V-B).

    `walls` are the workspace segments in the world frame, (N, 2, 2) in metres. With
    `QPParams.obstacle_parts` (default) the arm's capsules are kept off them from the start; the
    carried object's once `set_carried_object` has been called (`reset` keeps it: the grasp is a
    property of the trial, set by the caller after `reset`).
    """

    def __init__(
        self,
        robot: RobotModel | None = None,
        walls: np.ndarray | None = None,
        admittance: AdmittanceParams | None = None,
        qp: QPParams | None = None,
        solver: str | None = None,
    ) -> None:
        self.robot = robot if robot is not None else RobotModel()
        self.walls = (
            np.zeros((0, 2, 2))
            if walls is None
            else np.asarray(walls, dtype=float).reshape(-1, 2, 2)
        )
        self.admittance = AdmittanceLayer(admittance or AdmittanceParams())
        qp_params = qp or QPParams()
        self.qp = (
            WholeBodyQP(qp_params) if solver is None else WholeBodyQP(qp_params, solver=solver)
        )
        self.u_prev = ZERO_U.copy()
        self.events: list[tuple[int, str]] = []  # (tick index, reason) of every safety stop
        self.n_ticks = 0
        self._log = _RateLimitedLog()
        self._parts = qp_params.obstacle_parts
        self._part_near_distance = qp_params.near_distance
        self._object_capsules = Capsules.empty()
        self._capsule_walls: np.ndarray | None = None
        self._capsule_obstacles: CapsuleObstacles | None = None
        self._set_capsules()

    # --- robot parts kept off the walls -----------------------------------------------------------
    @property
    def capsules(self) -> Capsules:
        """The robot parts the QP keeps off the walls beyond the footprint (none with
        `obstacle_parts` off)."""
        return self._capsules

    def set_carried_object(
        self, T_ee_obj: np.ndarray, object_size: tuple[float, float, float]
    ) -> None:
        """Keep the grasped half of the carried box (`grasped_half_capsule`) off the walls too.

        `T_ee_obj` (4, 4) is the grasp, `object_size` the box's (x, y, z) dimensions in m. Ignored
        with `QPParams.obstacle_parts` off. Raises ValueError for a bad grasp or size (called at the
        start of a trial, not in the tick)."""
        names, start, end, radius = grasped_half_capsule(T_ee_obj, object_size)
        # the grasp yields under the partner's load: the box moves in the cup by more than the
        # rows' margin allows for (`QPParams.obstacle_object_margin`)
        radius = radius + self.qp.params.obstacle_object_margin
        self._object_capsules = self.robot.ee_capsules(names, start, end, radius)
        self._set_capsules()

    def clear_carried_object(self) -> None:
        """Nothing carried: only the arm's capsules (and the footprint) are kept off the walls."""
        self._object_capsules = Capsules.empty()
        self._set_capsules()

    def _set_capsules(self) -> None:
        if self._parts:
            self._capsules = Capsules.join(self.robot.arm_capsules, self._object_capsules)
        else:
            self._capsules = Capsules.empty()
        self._resolved = (
            self.robot._resolve_capsules(self._capsules) if len(self._capsules) else None
        )
        # the rows keep each part the safety margin off the walls, as the footprint's (read-only:
        # the geometry then knows the radii unchanged from one tick to the next, `CapsuleObstacles`)
        self._row_radius = self._capsules.radius + self.qp.params.obstacle_margin
        self._row_radius.setflags(write=False)

    def _capsule_geometry(self) -> CapsuleObstacles | None:
        """The walls' geometry for the capsule rows, rebuilt if `walls` was replaced; None when the
        walls are not finite (then the QP stops every tick on the footprint's walls anyway)."""
        if self._capsule_walls is not self.walls:
            self._capsule_walls = self.walls
            finite = bool(np.all(np.isfinite(self.walls)))
            self._capsule_obstacles = (
                CapsuleObstacles(self.walls, self._part_near_distance) if finite else None
            )
        return self._capsule_obstacles

    def capsule_halfplanes(self, q_arm: np.ndarray, base_pose: np.ndarray) -> CapsuleHalfPlanes:
        """The QP's robot-part rows at arm joints `q_arm` (rad) and base pose (x, y, yaw) (m, rad),
        through the validating entry points (`RobotModel.capsule_kinematics`). Raises for bad
        input."""
        geometry = self._capsule_geometry()
        if self._resolved is None or geometry is None:
            return CapsuleHalfPlanes.empty()
        kin = self.robot.capsule_kinematics(self._capsules, q_arm, base_pose)
        return geometry.halfplanes(kin, self._row_radius, np.asarray(base_pose, dtype=float)[:2])

    def _capsule_rows(self, x: float, y: float) -> CapsuleHalfPlanes:
        """`capsule_halfplanes` for the tick's fast path, right after `RobotModel._jacobian` at the
        same configuration."""
        geometry = self._capsule_geometry()
        if self._resolved is None or geometry is None:
            return CapsuleHalfPlanes.empty()
        position, J = self.robot._capsule_points(self._resolved)
        return geometry._halfplanes(position, J, self._row_radius, x, y)

    def reset(self) -> None:
        """Start of a trial: admittance state and command history to zero (the F/T sensor is zeroed
        by the caller)."""
        self.admittance.reset()
        self.u_prev = ZERO_U.copy()
        self.events.clear()
        self.n_ticks = 0

    def tick(
        self,
        q_arm: np.ndarray,
        base_pose: np.ndarray,
        wrench_ee: np.ndarray,
        twist_ee_nominal: np.ndarray,
    ) -> Command:
        """One 2 ms cycle. Inputs: arm joint positions (rad), base (x, y, yaw) in the world (m,
        rad), raw EE wrench (N, N·m) in the EE frame, nominal EE body twist (m/s, rad/s)."""
        start = time.perf_counter()
        self.n_ticks += 1
        try:
            q_arm = np.asarray(q_arm, dtype=float)
            base_pose = np.asarray(base_pose, dtype=float)
            checked = _checked_inputs(q_arm, base_pose, wrench_ee, twist_ee_nominal)
            if checked is not None and self._layers_are_stock():
                wrench, nominal, pose = checked
                twist_ee_target = self.admittance._update(wrench, nominal)
                jacobian = self.robot._jacobian(q_arm, base_pose)
                capsules = self._capsule_rows(pose[0], pose[1])
                result = self.qp.solve(
                    QPInputs(
                        jacobian,
                        twist_ee_target,
                        self.u_prev,
                        q_arm,
                        self.robot.q_arm_nominal,
                        self.walls,
                        capsules,
                        base_pose,
                        self.robot.footprint_base,
                    )
                )
                return self._command(result, twist_ee_target, start)
            # something is off: check input by input, in order, to name the first culprit
            for name, value, size in (
                ("q_arm", q_arm, 6),
                ("base_pose", base_pose, 3),
                ("wrench_ee", wrench_ee, 6),
                ("twist_ee_nominal", twist_ee_nominal, 6),
            ):
                value = np.asarray(value, dtype=float)
                if value.shape != (size,):
                    return self._stop(
                        "bad_input", f"{name} has shape {value.shape}, expected ({size},)", start
                    )
                if not np.all(np.isfinite(value)):
                    return self._stop("non_finite_input", f"{name} is not finite: {value}", start)
            twist_ee_target = self.admittance.update(wrench_ee, twist_ee_nominal)
            _, jacobian = self.robot.kinematics(q_arm, base_pose)
            result = self.qp.solve(
                QPInputs(
                    jacobian,
                    twist_ee_target,
                    self.u_prev,
                    q_arm,
                    self.robot.q_arm_nominal,
                    self.walls,
                    self.capsule_halfplanes(q_arm, base_pose),
                    base_pose,
                    self.robot.footprint_base,
                )
            )
        except Exception as exc:  # the tick must never raise: anything unexpected is a safety stop
            return self._stop("exception", f"{type(exc).__name__}: {exc}", start)
        return self._command(result, twist_ee_target, start)

    def _layers_are_stock(self) -> bool:
        """True if the layers' public entry points are the stock ones, so their fast paths give the
        same result (a subclass or stand-in that overrides one is called the public way)."""
        return (
            type(self.admittance).update is AdmittanceLayer.update
            and type(self.robot).kinematics is RobotModel.kinematics
            and type(self.robot).capsule_kinematics is RobotModel.capsule_kinematics
        )

    def _command(self, result, twist_ee_target: np.ndarray, start: float) -> Command:
        if result.status != "ok":
            return self._stop(result.status, result.reason, start)
        self.u_prev = result.u
        return Command(
            u=result.u,
            ok=True,
            status="ok",
            alpha=float(result.alpha),
            twist_ee_target=twist_ee_target,
            compute_time_s=time.perf_counter() - start,
        )

    def _stop(self, status: str, reason: str, start: float) -> Command:
        message = f"{status}: {reason}"
        self._log.warn(message)
        self.events.append((self.n_ticks, message))
        self.u_prev = ZERO_U.copy()  # the robot executes zero, so smoothing starts from zero
        return Command(
            u=ZERO_U.copy(),
            ok=False,
            status=status,
            reason=reason,
            compute_time_s=time.perf_counter() - start,
        )
